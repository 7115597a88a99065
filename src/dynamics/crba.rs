//! Composite rigid-body algorithm: the joint-space mass matrix M(q) (kg·m², n×n, full and
//! symmetric), in joint frames (Pinocchio's `crba`, LOCAL convention, both triangles filled).
//!
//! Backward over the tree: the composite inertia of joint i's subtree (`data.ycrb[i]`, frame i)
//! gives F_i = Ycrb_i S_i. Every joint c of the subtree has its F_c carried up to frame i by the
//! joints in between, so M[i][c] = M[c][i] = S_iᵀ F_c; then those forces are carried on to the
//! parent's frame and Ycrb_i is added to the parent's. Entries of joints on different branches
//! (the two arms) are zero. q in rad.
//!
//! The model's joint order is depth first, so the subtree of the joint at position p of it is
//! the run of positions p..p + nsub: its forces are one block of `data.fcrb`, carried up together
//! (Pinocchio's `Fcrb`). A joint about ±e_K with no placement rotation (every joint of the arm
//! models) takes a path specialised on K: S_iᵀ F is one component of F, the carry a 2-D rotation,
//! and the linear part of F is carried only while a joint translation lies further up.

use super::kinematics::{axis_dot, force_to_parent, joint_placement, mat_axis, rigid_to_parent, rot_k, rot_sym_k};
use super::{Data, DynamicsError, Force, check_len};
use crate::model::{AxisKind, JointKin, Model, SpatialInertia};
use nalgebra::{DMatrix, Vector3};

/// Per-joint bookkeeping of [`crba`], kept in [`Data`].
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CrbaJoint {
    /// Joints in the subtree (the joint included).
    nsub: usize,
    /// The linear parts f of the forces in this joint's frame are needed: a carry further up
    /// adds t × f (a joint translation) or is a general one. Above the last such joint only the
    /// moments n matter, and f is left stale.
    lin: bool,
}

/// The mass matrix M(q) for q (rad), written to `data.m` and returned. Also fills `li_mi` and
/// `ycrb`.
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>, DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    let n = model.nq();
    // every slice cut to n, so that one bounds check of an index covers them all
    let (kin, order) = (&model.kin[..n], &model.order[..n]);
    let li_mi = &mut data.li_mi[..n];
    let scs = &mut data.sc[..n];
    let ycrb = &mut data.ycrb[..n];
    let sub = &mut data.crba[..n];
    let fcrb = &mut data.fcrb[..n];
    for &i in order {
        let k = &kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        li_mi[i] = x;
        scs[i] = sc;
        ycrb[i] = k.body;
        let lin = match k.parent {
            Some(p) => k.has_translation || k.fast.is_none() || sub[p].lin,
            None => false,
        };
        sub[i] = CrbaJoint { nsub: 1, lin };
    }
    // only the entries of a joint with its ancestors are written below
    let m = data.m.as_mut_slice();
    m.fill(0.0);
    for pos in (0..n).rev() {
        let i = order[pos];
        let k = &kin[i];
        let CrbaJoint { nsub, lin } = sub[i];
        // i's subtree (its children are done): i, then its descendants
        let cols = &order[pos..pos + nsub];
        let fs = &mut fcrb[pos..pos + nsub];
        debug_assert!(cols[1..].iter().all(|&c| kin[c].parent.is_some_and(|p| cols.contains(&p))));
        let (sc, y) = (scs[i], &ycrb[i]);
        match (k.fast, k.kind) {
            (Some(0), AxisKind::Aligned(_, sign)) => aligned_columns::<0>(k, sign, sc, lin, y, m, n, i, cols, fs),
            (Some(1), AxisKind::Aligned(_, sign)) => aligned_columns::<1>(k, sign, sc, lin, y, m, n, i, cols, fs),
            (Some(_), AxisKind::Aligned(_, sign)) => aligned_columns::<2>(k, sign, sc, lin, y, m, n, i, cols, fs),
            _ => {
                fs[0] = Force { lin: k.axis.cross(&y.first_moment), ang: mat_axis(k, &y.inertia) };
                for (&c, f) in cols.iter().zip(fs.iter_mut()) {
                    let mic = axis_dot(k, &f.ang);
                    m[i * n + c] = mic;
                    m[c * n + i] = mic;
                    if k.parent.is_some() {
                        *f = force_to_parent(k, &li_mi[i], sc, f);
                    }
                }
            }
        }
        if let Some(p) = k.parent {
            // the sum in each arm: a composite handed out of a match goes through the stack, and
            // reading it back in other widths than it was written stalls (store forwarding)
            match k.fast {
                Some(0) => ycrb[p] += aligned_to_parent::<0>(k, sc, &ycrb[i]),
                Some(1) => ycrb[p] += aligned_to_parent::<1>(k, sc, &ycrb[i]),
                Some(_) => ycrb[p] += aligned_to_parent::<2>(k, sc, &ycrb[i]),
                None => ycrb[p] += rigid_to_parent(k, &li_mi[i], sc, &ycrb[i]),
            }
            sub[p].nsub += nsub;
        }
    }
    Ok(&data.m)
}

/// Joint i about sign·e_K without placement rotation, with composite inertia `y` and the forces
/// `fs` of its subtree's joints `cols` (i first; F_i is set here): writes M[i][c] = M[c][i] =
/// sign·n_c[K] to `m` (column-major n×n), then carries `fs` to the parent's frame if there is
/// one (n' = R n + t × R f, f' = R f; f only if `lin`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn aligned_columns<const K: usize>(
    k: &JointKin,
    sign: f64,
    sc: [f64; 2],
    lin: bool,
    y: &SpatialInertia,
    m: &mut [f64],
    n: usize,
    i: usize,
    cols: &[usize],
    fs: &mut [Force],
) {
    // F = Y S with S = (0, sign e_K): (−h × sign e_K, sign I e_K)
    fs[0].ang = y.inertia.column(K) * sign;
    if lin {
        let (a, b, h) = ((K + 1) % 3, (K + 2) % 3, &y.first_moment);
        let mut f = Vector3::zeros();
        (f[a], f[b]) = (-h[b] * sign, h[a] * sign);
        fs[0].lin = f;
    }
    let mut entry = |c: usize, f: &Force| {
        let mic = sign * f.ang[K];
        m[i * n + c] = mic;
        m[c * n + i] = mic;
    };
    let (s, co) = (sc[0], sc[1]);
    let pairs = cols.iter().zip(fs.iter_mut());
    match (k.parent, lin, k.has_translation) {
        (None, _, _) => pairs.for_each(|(&c, f)| entry(c, f)),
        (Some(_), false, _) => pairs.for_each(|(&c, f)| {
            entry(c, f);
            f.ang = rot_k::<f64, K>(s, co, &f.ang);
        }),
        (Some(_), true, false) => pairs.for_each(|(&c, f)| {
            entry(c, f);
            f.ang = rot_k::<f64, K>(s, co, &f.ang);
            f.lin = rot_k::<f64, K>(s, co, &f.lin);
        }),
        (Some(_), true, true) => {
            let t = &k.placement.translation;
            pairs.for_each(|(&c, f)| {
                entry(c, f);
                let fl = rot_k::<f64, K>(s, co, &f.lin);
                f.ang = rot_k::<f64, K>(s, co, &f.ang) + t.cross(&fl);
                f.lin = fl;
            })
        }
    }
}

/// [`rigid_to_parent`] for a joint about e_K without placement rotation.
#[inline(always)]
fn aligned_to_parent<const K: usize>(k: &JointKin, sc: [f64; 2], y: &SpatialInertia) -> SpatialInertia {
    let r = SpatialInertia {
        mass: y.mass,
        first_moment: rot_k::<f64, K>(sc[0], sc[1], &y.first_moment),
        inertia: rot_sym_k::<K>(sc[0], sc[1], &y.inertia),
    };
    if k.has_translation { r.shifted(&k.placement.translation) } else { r }
}

#[cfg(test)]
mod tests {
    use super::super::test_models::*;
    use super::*;
    use crate::dynamics::{rnea, test_models};
    use crate::model::urdf::load_str;

    #[test]
    fn single_pendulum_inertia_is_m_l_squared() {
        let (m, l) = (2.0, 0.7);
        let model = load_str(&pendulum(m, l), "p.urdf").unwrap();
        let mut d = Data::new(&model);
        for th in [0.0, 1.0, -2.0] {
            assert!((crba(&model, &mut d, &[th]).unwrap()[(0, 0)] - m * l * l).abs() < 1e-15);
        }
    }

    #[test]
    fn double_pendulum_mass_matrix() {
        let (m1, l1, m2, l2) = (1.3, 0.6, 0.8, 0.45);
        let model = load_str(&double_pendulum(m1, l1, m2, l2), "dp.urdf").unwrap();
        let mut d = Data::new(&model);
        for q in [[0.0, 0.0], [0.3, -0.9], [2.0, 2.9]] {
            let (mm, _, _) = test_models::double_pendulum_eom(m1, l1, m2, l2, q, [0.0; 2]);
            let m = crba(&model, &mut d, &q).unwrap().clone();
            for r in 0..2 {
                for c in 0..2 {
                    assert!((m[(r, c)] - mm[r][c]).abs() < 1e-15, "({r},{c})");
                }
            }
        }
    }

    #[test]
    fn columns_are_rnea_differences() {
        // M e_j = rnea(q, 0, e_j) − g(q), on a branched 3-D model with rotated inertias
        let urdf = r#"<robot name="t"><link name="world"/>
          <joint name="w" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 1" rpy="0.3 0 -0.2"/></joint>
          <link name="base"><inertial><mass value="9"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
          <joint name="a1" type="revolute"><parent link="base"/><child link="a1l"/><origin xyz="0 0.2 0" rpy="0.1 -0.2 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
          <link name="a1l"><inertial><origin xyz="0.01 0 -0.1" rpy="0.2 0.1 0"/><mass value="1.2"/><inertia ixx="0.01" iyy="0.02" izz="0.005" ixy="0.001" ixz="0" iyz="0"/></inertial></link>
          <joint name="a2" type="revolute"><parent link="a1l"/><child link="a2l"/><origin xyz="0 0 -0.3"/><axis xyz="0.3 -0.5 0.2"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
          <link name="a2l"><inertial><origin xyz="0 0.02 -0.12"/><mass value="0.7"/><inertia ixx="0.004" iyy="0.003" izz="0.001" ixy="0" ixz="0" iyz="0.0002"/></inertial></link>
          <joint name="b1" type="revolute"><parent link="base"/><child link="b1l"/><origin xyz="0 -0.2 0"/><axis xyz="-1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
          <link name="b1l"><inertial><origin xyz="0 0 -0.15"/><mass value="1.1"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"#;
        let model = load_str(urdf, "t.urdf").unwrap();
        let n = model.nq();
        let mut d = Data::new(&model);
        let q = [0.4, -1.0, 0.7];
        let m = crba(&model, &mut d, &q).unwrap().clone();
        let g = crate::dynamics::gravity_torques(&model, &mut d, &q).unwrap().to_vec();
        for c in 0..n {
            let mut e = vec![0.0; n];
            e[c] = 1.0;
            let t = rnea(&model, &mut d, &q, &vec![0.0; n], &e, &[]).unwrap();
            for r in 0..n {
                assert!((m[(r, c)] - (t[r] - g[r])).abs() < 1e-15, "({r},{c})");
            }
        }
        // the two branches do not couple
        assert_eq!(m[(0, 2)], 0.0);
        assert_eq!(m[(2, 1)], 0.0);
        assert!(m.clone().cholesky().is_some());
    }

    #[test]
    fn interleaved_tree_with_every_kind_of_joint() {
        // joints declared out of depth-first order (b1, b2 among the a chain's), so q order and
        // the model's joint order differ. The a chain has a general axis with a rotated origin
        // (g), an aligned axis with a rotated origin (r), aligned axes with translations (a0, f2,
        // f3) and without (f1 below g, f2b below f2, whose carries need the linear parts), a
        // rotated inertial frame and massless links
        let limit = r#"<limit lower="-3" upper="3" effort="1" velocity="1"/>"#;
        let joint = |name: &str, parent: &str, origin: &str, axis: &str| {
            format!(
                r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{name}l"/><origin {origin}/><axis xyz="{axis}"/>{limit}</joint>"#
            )
        };
        let body = |name: &str, inertial: &str| format!(r#"<link name="{name}l">{inertial}</link>"#);
        let urdf = [
            r#"<robot name="t"><link name="world"/>
              <joint name="w" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 1" rpy="0.3 0 -0.2"/></joint>
              <link name="base"><inertial><mass value="9"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>"#
                .to_string(),
            joint("a0", "base", r#"xyz="0 0.1 0""#, "0 0 1"),
            body("a0", ""),
            joint("b1", "base", r#"xyz="0 -0.2 0""#, "-1 0 0"),
            body("b1", ""),
            joint("g", "a0l", r#"xyz="0 0 0" rpy="0.1 -0.2 0.3""#, "0.3 -0.5 0.2"),
            body("g", r#"<inertial><origin xyz="0.01 0 -0.1" rpy="0.2 0.1 0"/><mass value="1.2"/><inertia ixx="0.01" iyy="0.02" izz="0.005" ixy="0.001" ixz="0" iyz="0"/></inertial>"#),
            joint("f1", "gl", r#"xyz="0 0 0""#, "0 0 1"),
            body("f1", ""),
            joint("b2", "b1l", r#"xyz="0 0 0""#, "0 0 1"),
            body("b2", r#"<inertial><origin xyz="0 0 -0.15"/><mass value="1.1"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>"#),
            joint("f2", "f1l", r#"xyz="0.02 0 -0.3""#, "1 0 0"),
            body("f2", r#"<inertial><origin xyz="0 0.02 -0.12"/><mass value="0.7"/><inertia ixx="0.004" iyy="0.003" izz="0.001" ixy="0" ixz="0" iyz="0.0002"/></inertial>"#),
            joint("f2b", "f2l", r#"xyz="0 0 0""#, "0 0 1"),
            body("f2b", ""),
            joint("r", "f2bl", r#"xyz="0 0 0" rpy="0 0.3 0""#, "0 1 0"),
            body("r", ""),
            joint("f3", "rl", r#"xyz="0 0 -0.2""#, "0 -1 0"),
            body("f3", r#"<inertial><origin xyz="0 0 -0.05"/><mass value="0.4"/><inertia ixx="0.001" iyy="0.001" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial>"#),
            "</robot>".to_string(),
        ]
        .concat();
        let model = load_str(&urdf, "t.urdf").unwrap();
        let n = model.nq();
        assert_ne!(model.order, (0..n).collect::<Vec<_>>());
        let mut d = Data::new(&model);
        for q in [
            [0.4, -1.0, 0.7, 2.1, -0.3, 1.2, -2.5, 0.8, -1.4],
            [0.0; 9],
            [-2.9, 0.5, 3.0, -1.7, 0.9, -0.1, 0.6, 2.2, -0.7],
        ] {
            let m = crba(&model, &mut d, &q).unwrap().clone();
            let g = crate::dynamics::gravity_torques(&model, &mut d, &q).unwrap().to_vec();
            for c in 0..n {
                let mut e = vec![0.0; n];
                e[c] = 1.0;
                let t = rnea(&model, &mut d, &q, &vec![0.0; n], &e, &[]).unwrap();
                for r in 0..n {
                    assert!((m[(r, c)] - (t[r] - g[r])).abs() < 1e-14, "({r},{c}): {} {}", m[(r, c)], t[r] - g[r]);
                }
            }
            assert_eq!(m, m.transpose());
            // b1, b2 (q indices 1, 4) do not couple with the a chain
            for a in [1, 4] {
                for b in [0, 2, 3, 5, 6, 7, 8] {
                    assert_eq!(m[(a, b)], 0.0, "({a},{b})");
                }
            }
            // what a call leaves in the workspace (here NaNs) does not reach the next one
            let _ = crba(&model, &mut d, &[f64::NAN; 9]);
            assert_eq!(crba(&model, &mut d, &q).unwrap(), &m);
        }
    }
}
