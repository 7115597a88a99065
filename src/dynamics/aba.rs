//! Articulated-body algorithm (forward dynamics), in joint frames (Pinocchio's `aba`, LOCAL
//! convention):
//!
//! qdd = M(q)⁻¹ (tau + Σ J_pᵀ [f; n] − C(q, qd) qd − g(q))
//!
//! with the same optional [`ExternalWrench`]es as [`super::rnea()`] (applied to the bodies), so
//! `aba(q, qd, rnea(q, qd, qdd, fext), fext) = qdd`. Three passes, O(n): velocities and bias
//! terms outwards, articulated inertias and bias forces inwards, accelerations outwards.
//! q rad, qd rad/s, tau N·m, qdd rad/s². M must be positive definite (every joint moves some
//! mass, and the shoulder away from its singularity: see [`crate::model`]); near the singular
//! shoulder the result is exact but large.

use super::kinematics::{
    articulated_to_parent, axis_dot, compose_world, force_to_parent, joint_placement, mat_axis, motion_to_child,
};
use super::{
    ArticulatedInertia, Data, DynamicsError, ExternalWrench, Force, Motion, accumulate_wrenches, check_len,
    check_wrenches,
};
use crate::model::{JointKin, Model};
use crate::real::{Real, v3};
use nalgebra::Vector3;

/// Forward dynamics: joint accelerations (rad/s²) for torques `tau` (N·m) at state (q rad,
/// qd rad/s) under gravity and the external wrenches `fext` (may be empty). Written to
/// `data.qdd` and returned. Also fills `li_mi`, `v`, `a`, `c`, `ia`, `f` (bias forces),
/// `u_force`, `d_inv`, `u` (and `o_mi`, `fext` when `fext` is not empty).
pub fn aba<'d, T: Real>(
    model: &Model,
    data: &'d mut Data<T>,
    q: &[T],
    qd: &[T],
    tau: &[T],
    fext: &[ExternalWrench<T>],
) -> Result<&'d [T], DynamicsError> {
    data.check(model)?;
    let n = model.nq();
    check_len("q", q, n)?;
    check_len("qd", qd, n)?;
    check_len("tau", tau, n)?;
    check_wrenches(model, fext)?;
    // pass 1: placements, velocities, velocity-product accelerations, rigid inertias, bias forces
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        let wq = v3::<T>(&k.axis) * qd[i];
        let mut v = match k.parent {
            Some(p) => motion_to_child(k, &x, sc, &data.v[p]),
            None => Motion::zero(),
        };
        // c = v ×m (S qd), S qd = (0, wq); v ×m (0, wq) uses v before or after adding S qd alike
        let c = Motion { lin: v.lin.cross(&wq), ang: v.ang.cross(&wq) };
        v.ang += wq;
        data.li_mi[i] = x;
        data.sc[i] = sc;
        data.v[i] = v;
        data.c[i] = c;
        (data.ia[i], data.f[i]) = rigid_terms(k, &v);
    }
    if !fext.is_empty() {
        for &i in &model.order {
            let k = &model.kin[i];
            data.o_mi[i] = match k.parent {
                Some(p) => compose_world(k, &data.o_mi[p], &data.li_mi[i], data.sc[i]),
                None => data.li_mi[i],
            };
        }
    }
    Ok(passes_2_3(model, data, tau, fext))
}

/// [`aba`] on the placements and velocities that [`super::forward_kinematics_velocity`] just
/// computed for the same (q, qd) (`li_mi`, `sc`, `o_mi`, `v`): the same accelerations bit for
/// bit, without computing the joint transforms again (the simulation's step needs them for the
/// grips first). Lengths are the caller's to check.
#[inline(always)]
pub fn aba_after_kinematics<'d, T: Real>(
    model: &Model,
    data: &'d mut Data<T>,
    qd: &[T],
    tau: &[T],
    fext: &[ExternalWrench<T>],
) -> &'d [T] {
    for &i in &model.order {
        let k = &model.kin[i];
        let wq = v3::<T>(&k.axis) * qd[i];
        let vp = match k.parent {
            Some(p) => motion_to_child(k, &data.li_mi[i], data.sc[i], &data.v[p]),
            None => Motion::zero(),
        };
        data.c[i] = Motion { lin: vp.lin.cross(&wq), ang: vp.ang.cross(&wq) };
        let v = data.v[i];
        (data.ia[i], data.f[i]) = rigid_terms(k, &v);
    }
    passes_2_3(model, data, tau, fext)
}

/// Pass 1's terms of body i at velocity `v`: its rigid inertia as the start of the articulated
/// one, and the bias force v ×f (I v) (zero for a massless body).
#[inline(always)]
fn rigid_terms<T: Real>(k: &JointKin, v: &Motion<T>) -> (ArticulatedInertia<T>, Force<T>) {
    if k.massless {
        (ArticulatedInertia::default(), Force::zero())
    } else {
        (ArticulatedInertia::from_rigid(&k.body), v.cross_force(&k.body.mul_motion(v)))
    }
}

/// The external wrenches (needs `o_mi`), then ABA's passes 2 and 3 (see [`aba`]).
#[inline(always)]
fn passes_2_3<'d, T: Real>(model: &Model, data: &'d mut Data<T>, tau: &[T], fext: &[ExternalWrench<T>]) -> &'d [T] {
    let n = model.nq();
    if !fext.is_empty() {
        accumulate_wrenches(model, data, fext);
        for i in 0..n {
            let fe = data.fext[i];
            data.f[i] -= fe;
        }
    }
    // pass 2: articulated inertias and bias forces, leaves to root
    for &i in model.order.iter().rev() {
        let k = &model.kin[i];
        let ia = &data.ia[i];
        let pa = data.f[i];
        // U = IA S = [b a; c a], D = Sᵀ U, u = tau − Sᵀ p
        let (ul, ua) = (mat_axis(k, &ia.b), mat_axis(k, &ia.c));
        let d_inv = T::one() / axis_dot(k, &ua);
        let u = tau[i] - axis_dot(k, &pa.ang);
        data.u_force[i] = Force { lin: ul, ang: ua };
        data.d_inv[i] = d_inv;
        data.u[i] = u;
        if let Some(p) = k.parent {
            // IA^a = IA − U D⁻¹ Uᵀ, p^a = p + IA^a c + U D⁻¹ u
            let uld = ul * d_inv;
            let uad = ua * d_inv;
            let iaa = ArticulatedInertia {
                a: ia.a - uld * ul.transpose(),
                b: ia.b - uld * ua.transpose(),
                c: ia.c - uad * ua.transpose(),
            };
            let mut pa2 = pa + iaa.mul_motion(&data.c[i]);
            pa2.lin += ul * (d_inv * u);
            pa2.ang += ua * (d_inv * u);
            let (x, sc) = (&data.li_mi[i], data.sc[i]);
            let iap = articulated_to_parent(k, x, sc, &iaa);
            let pap = force_to_parent(k, x, sc, &pa2);
            data.ia[p] += iap;
            data.f[p] += pap;
        }
    }
    // pass 3: accelerations, root to leaves (the world accelerates upwards at −g)
    let a0 = Motion { lin: -v3::<T>(&model.gravity()), ang: Vector3::zeros() };
    for &i in &model.order {
        let k = &model.kin[i];
        let ap = match k.parent {
            Some(p) => data.a[p],
            None => a0,
        };
        let mut a = motion_to_child(k, &data.li_mi[i], data.sc[i], &ap) + data.c[i];
        let uf = &data.u_force[i];
        let qdd = data.d_inv[i] * (data.u[i] - uf.lin.dot(&a.lin) - uf.ang.dot(&a.ang));
        a.ang += v3::<T>(&k.axis) * qdd;
        data.a[i] = a;
        data.qdd[i] = qdd;
    }
    &data.qdd
}

#[cfg(test)]
mod tests {
    use super::super::test_models::*;
    use super::*;
    use crate::dynamics::{crba, nonlinear_effects, rnea};
    use crate::model::urdf::load_str;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn single_pendulum() {
        // θ̈ = (τ − m g l sin θ) / (m l²)
        let (m, l) = (2.0, 0.7);
        let model = load_str(&pendulum(m, l), "p.urdf").unwrap();
        let mut d = Data::new(&model);
        for (th, w, tau) in [(0.3, 1.0, 0.5), (-2.0, -3.0, 0.0), (std::f64::consts::FRAC_PI_2, 0.0, 1.0)] {
            let qdd = aba(&model, &mut d, &[th], &[w], &[tau], &[]).unwrap()[0];
            assert!((qdd - (tau - m * G * l * f64::sin(th)) / (m * l * l)).abs() < 1e-13);
        }
    }

    #[test]
    fn double_pendulum_against_hand_derived_equations() {
        let (m1, l1, m2, l2) = (1.3, 0.6, 0.8, 0.45);
        let model = load_str(&double_pendulum(m1, l1, m2, l2), "dp.urdf").unwrap();
        let mut d = Data::new(&model);
        let (q, qd, tau) = ([0.3, -0.9], [1.1, 2.0], [0.5, -1.5]);
        let (mm, c, g) = double_pendulum_eom(m1, l1, m2, l2, q, qd);
        // solve the 2×2 system M qdd = tau − c − g by Cramer's rule
        let (r0, r1) = (tau[0] - c[0] - g[0], tau[1] - c[1] - g[1]);
        let det = mm[0][0] * mm[1][1] - mm[0][1] * mm[1][0];
        let expect = [(r0 * mm[1][1] - mm[0][1] * r1) / det, (mm[0][0] * r1 - mm[1][0] * r0) / det];
        let qdd = aba(&model, &mut d, &q, &qd, &tau, &[]).unwrap();
        assert!((qdd[0] - expect[0]).abs() < 1e-12 && (qdd[1] - expect[1]).abs() < 1e-12, "{qdd:?} vs {expect:?}");
    }

    /// A 3-D tree with tilted origins, general axes and rotated inertias (two branches).
    pub(crate) const TREE: &str = r#"<robot name="t"><link name="world"/>
      <joint name="w" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 1" rpy="0.3 0 -0.2"/></joint>
      <link name="base"/>
      <joint name="a1" type="revolute"><parent link="base"/><child link="a1l"/><origin xyz="0 0.2 0" rpy="0.1 -0.2 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="a1l"><inertial><origin xyz="0.01 0 -0.1" rpy="0.2 0.1 0"/><mass value="1.2"/><inertia ixx="0.01" iyy="0.02" izz="0.005" ixy="0.001" ixz="0" iyz="0"/></inertial></link>
      <joint name="a2" type="revolute"><parent link="a1l"/><child link="a2l"/><origin xyz="0 0 -0.3"/><axis xyz="0.3 -0.5 0.2"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="a2l"><inertial><origin xyz="0 0.02 -0.12"/><mass value="0.7"/><inertia ixx="0.004" iyy="0.003" izz="0.001" ixy="0" ixz="0" iyz="0.0002"/></inertial></link>
      <joint name="a3" type="revolute"><parent link="a2l"/><child link="a3l"/><origin xyz="0 0 -0.25" rpy="0 0.5 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="a3l"><inertial><origin xyz="0 0 -0.05"/><mass value="0.3"/><inertia ixx="0.0005" iyy="0.0004" izz="0.0002" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="b1" type="revolute"><parent link="base"/><child link="b1l"/><origin xyz="0 -0.2 0"/><axis xyz="-1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="b1l"><inertial><origin xyz="0 0 -0.15"/><mass value="1.1"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="b2" type="revolute"><parent link="b1l"/><child link="b2l"/><origin xyz="0.1 0 -0.25" rpy="0 0.3 0"/><axis xyz="0 -1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="b2l"><inertial><origin xyz="0 0 -0.1"/><mass value="0.6"/><inertia ixx="0.002" iyy="0.002" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"#;

    #[test]
    fn inverse_of_rnea_and_of_the_mass_matrix() {
        let mut model = load_str(TREE, "t.urdf").unwrap();
        model.set_gravity(Vector3::new(0.5, -9.0, 1.0));
        let n = model.nq();
        let mut d = Data::new(&model);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let frame = model.frame_index("a3l").unwrap();
        for _ in 0..20 {
            let q: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            let qd: Vec<f64> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
            let qdd: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
            let w = ExternalWrench {
                frame,
                point: Vector3::new(0.0, 0.01, -0.05),
                force: Vector3::new(rng.random_range(-20.0..20.0), 5.0, -3.0),
                moment: Vector3::new(0.2, rng.random_range(-1.0..1.0), 0.1),
            };
            // ABA ∘ RNEA = identity, with and without an external wrench
            for fext in [&[][..], &[w][..]] {
                let tau = rnea(&model, &mut d, &q, &qd, &qdd, fext).unwrap().to_vec();
                let back = aba(&model, &mut d, &q, &qd, &tau, fext).unwrap();
                for r in 0..n {
                    assert!((back[r] - qdd[r]).abs() < 1e-10 * (1.0 + qdd[r].abs()), "{r}: {} vs {}", back[r], qdd[r]);
                }
            }
            // ABA = M⁻¹ (tau − nle) (independent route: CRBA + Cholesky)
            let tau: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
            let m = crba(&model, &mut d, &q).unwrap().clone();
            let nle = nonlinear_effects(&model, &mut d, &q, &qd).unwrap().to_vec();
            let rhs = nalgebra::DVector::from_iterator(n, (0..n).map(|r| tau[r] - nle[r]));
            let x = m.cholesky().unwrap().solve(&rhs);
            let a = aba(&model, &mut d, &q, &qd, &tau, &[]).unwrap();
            for r in 0..n {
                assert!((a[r] - x[r]).abs() < 1e-10 * (1.0 + x[r].abs()));
            }
        }
    }
}
