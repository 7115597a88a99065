//! Composite rigid-body algorithm: the joint-space mass matrix M(q) (kg·m², n×n, full and
//! symmetric), in joint frames (Pinocchio's `crba`, LOCAL convention, both triangles filled).
//!
//! Backward over the tree: the composite inertia of joint i's subtree (`data.ycrb[i]`, frame i)
//! gives F = Ycrb_i S_i; M[i][i] = S_iᵀ F, and F carried up the chain of ancestors j gives
//! M[j][i] = M[i][j] = S_jᵀ F; then Ycrb_i is added to its parent's. Entries of joints on
//! different branches (the two arms) are zero. q in rad.

use super::kinematics::{axis_dot, force_to_parent, joint_placement, mat_axis, rigid_to_parent};
use super::{Data, DynamicsError, Force, check_len};
use crate::model::Model;
use nalgebra::DMatrix;

/// The mass matrix M(q) for q (rad), written to `data.m` and returned. Also fills `li_mi` and
/// `ycrb`.
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>, DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        data.li_mi[i] = x;
        data.sc[i] = sc;
        data.ycrb[i] = k.body;
    }
    data.m.as_mut_slice().fill(0.0);
    for &i in model.order.iter().rev() {
        let k = &model.kin[i];
        let y = data.ycrb[i];
        // F = Y S with S = (0, axis): [m·0 − h × a; I_o a + h × 0]
        let mut f = Force { lin: k.axis.cross(&y.first_moment), ang: mat_axis(k, &y.inertia) };
        data.m[(i, i)] = axis_dot(k, &f.ang);
        let mut j = i;
        while let Some(p) = model.kin[j].parent {
            f = force_to_parent(&model.kin[j], &data.li_mi[j], data.sc[j], &f);
            let mji = axis_dot(&model.kin[p], &f.ang);
            data.m[(p, i)] = mji;
            data.m[(i, p)] = mji;
            j = p;
        }
        if let Some(p) = k.parent {
            let yp = rigid_to_parent(k, &data.li_mi[i], data.sc[i], &y);
            data.ycrb[p] += yp;
        }
    }
    Ok(&data.m)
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
}
