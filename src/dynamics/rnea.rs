//! Recursive Newton–Euler algorithm (inverse dynamics), in joint frames (Pinocchio's `rnea`):
//!
//! tau = M(q) qdd + C(q, qd) qd + g(q) − Σ J_pᵀ [f; n]
//!
//! with the optional external wrenches [`ExternalWrench`] applied to the bodies (the lever on
//! the hand). Gravity enters as an upward acceleration of the world (a_world = −g). Also the
//! generalized gravity g(q) (the paper's INV(0, 0, θ)) and the nonlinear effects
//! C(q, qd) qd + g(q). q rad, qd rad/s, qdd rad/s², torques N·m.

use super::kinematics::{axis_dot, compose_world, force_to_parent, joint_placement, motion_to_child};
use super::{Data, DynamicsError, ExternalWrench, Force, Motion, accumulate_wrenches, check_len, check_wrenches};
use crate::model::Model;
use crate::real::{Real, v3};

#[derive(Clone, Copy, PartialEq)]
enum Target {
    Tau,
    Nle,
    Gravity,
}

/// The shared passes; `qd`/`qdd` None mean zero.
fn run<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    qd: Option<&[T]>,
    qdd: Option<&[T]>,
    fext: &[ExternalWrench<T>],
    target: Target,
) {
    let a0 = Motion { lin: -v3::<T>(&model.gravity()), ang: nalgebra::Vector3::zeros() };
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        let (mut v, mut a) = match k.parent {
            Some(p) => {
                let v = if qd.is_some() { motion_to_child(k, &x, sc, &data.v[p]) } else { Motion::zero() };
                (v, motion_to_child(k, &x, sc, &data.a[p]))
            }
            None => (Motion::zero(), motion_to_child(k, &x, sc, &a0)),
        };
        data.li_mi[i] = x;
        data.sc[i] = sc;
        if let Some(qdd) = qdd {
            a.ang += v3::<T>(&k.axis) * qdd[i];
        }
        if let Some(qd) = qd {
            let wq = v3::<T>(&k.axis) * qd[i];
            // a += v ×m (S qd) with S qd = (0, wq); then v += S qd
            a.lin += v.lin.cross(&wq);
            a.ang += v.ang.cross(&wq);
            v.ang += wq;
        }
        let y = &k.body;
        let f = if k.massless {
            Force::zero()
        } else if qd.is_some() {
            let h = y.mul_motion(&v);
            let mut f = y.mul_motion(&a);
            f += v.cross_force(&h);
            f
        } else {
            y.mul_motion(&a)
        };
        data.v[i] = v;
        data.a[i] = a;
        data.f[i] = f;
    }
    if !fext.is_empty() {
        for &i in &model.order {
            let k = &model.kin[i];
            data.o_mi[i] = match k.parent {
                Some(p) => compose_world(k, &data.o_mi[p], &data.li_mi[i], data.sc[i]),
                None => data.li_mi[i],
            };
        }
        accumulate_wrenches(model, data, fext);
        for i in 0..model.nq() {
            let fe = data.fext[i];
            data.f[i] -= fe;
        }
    }
    for &i in model.order.iter().rev() {
        let k = &model.kin[i];
        let fi: Force<T> = data.f[i];
        let t = axis_dot(k, &fi.ang);
        match target {
            Target::Tau => data.tau[i] = t,
            Target::Nle => data.nle[i] = t,
            Target::Gravity => data.g[i] = t,
        }
        if let Some(p) = k.parent {
            let fp = force_to_parent(k, &data.li_mi[i], data.sc[i], &fi);
            data.f[p] += fp;
        }
    }
}

/// Inverse dynamics: the joint torques (N·m) that give accelerations `qdd` (rad/s²) at state
/// (q rad, qd rad/s) under gravity and the external wrenches `fext` (may be empty). Written to
/// `data.tau` and returned. Also fills `li_mi`, `v`, `a`, `f` (and `o_mi`, `fext` when `fext`
/// is not empty).
pub fn rnea<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    fext: &[ExternalWrench],
) -> Result<&'d [f64], DynamicsError> {
    data.check(model)?;
    let n = model.nq();
    check_len("q", q, n)?;
    check_len("qd", qd, n)?;
    check_len("qdd", qdd, n)?;
    check_wrenches(model, fext)?;
    run(model, data, q, Some(qd), Some(qdd), fext, Target::Tau);
    Ok(&data.tau)
}

/// Nonlinear effects C(q, qd) qd + g(q) (N·m) (RNEA with qdd = 0, no external wrench), written
/// to `data.nle` and returned.
pub fn nonlinear_effects<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    check_len("qd", qd, model.nv())?;
    run(model, data, q, Some(qd), None, &[], Target::Nle);
    Ok(&data.nle)
}

/// Generalized gravity g(q) (N·m): the torques that hold the posture q (rad) still, the paper's
/// INV(0, 0, θ). Written to `data.g` and returned.
pub fn gravity_torques<'d, T: Real>(model: &Model, data: &'d mut Data<T>, q: &[T]) -> Result<&'d [T], DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    run(model, data, q, None, None, &[], Target::Gravity);
    Ok(&data.g)
}

/// [`gravity_torques`] on the joint placements that [`super::forward_kinematics`] just computed
/// for the same q (`li_mi`, `sc`): the same torques bit for bit without computing the joint
/// transforms again. Written to `data.g` (also fills `a`, `f`) and returned.
#[inline(always)]
pub fn gravity_after_kinematics<'d, T: Real>(model: &Model, data: &'d mut Data<T>) -> &'d [T] {
    let a0 = Motion { lin: -v3::<T>(&model.gravity()), ang: nalgebra::Vector3::zeros() };
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = (&data.li_mi[i], data.sc[i]);
        let a = match k.parent {
            Some(p) => motion_to_child(k, x, sc, &data.a[p]),
            None => motion_to_child(k, x, sc, &a0),
        };
        data.a[i] = a;
        data.f[i] = if k.massless { Force::zero() } else { k.body.mul_motion(&a) };
    }
    for &i in model.order.iter().rev() {
        let k = &model.kin[i];
        let fi: Force<T> = data.f[i];
        data.g[i] = axis_dot(k, &fi.ang);
        if let Some(p) = k.parent {
            let fp = force_to_parent(k, &data.li_mi[i], data.sc[i], &fi);
            data.f[p] += fp;
        }
    }
    &data.g
}

#[cfg(test)]
mod tests {
    use super::super::test_models::*;
    use super::*;
    use crate::dynamics::{forward_kinematics, point_jacobian};
    use crate::model::urdf::load_str;
    use nalgebra::{DMatrix, Vector3};

    #[test]
    fn single_pendulum() {
        // point mass m on a massless rod l, axis +y, hanging along -z at θ = 0:
        // m l² θ̈ + m g l sin θ = τ
        let (m, l) = (2.0, 0.7);
        let model = load_str(&pendulum(m, l), "p.urdf").unwrap();
        let mut d = Data::new(&model);
        for &th in &[0.0, 0.3, -1.2, 2.5] {
            let g = gravity_torques(&model, &mut d, &[th]).unwrap()[0];
            assert!((g - m * G * l * th.sin()).abs() < 1e-14, "{th}");
            let tau = rnea(&model, &mut d, &[th], &[1.7], &[-0.4], &[]).unwrap()[0];
            assert!((tau - (m * l * l * -0.4 + m * G * l * th.sin())).abs() < 1e-14);
            // velocity alone gives no torque about the pivot
            let nle = nonlinear_effects(&model, &mut d, &[th], &[3.0]).unwrap()[0];
            assert!((nle - m * G * l * th.sin()).abs() < 1e-14);
        }
    }

    #[test]
    fn double_pendulum_against_hand_derived_equations() {
        let (m1, l1, m2, l2) = (1.3, 0.6, 0.8, 0.45);
        let model = load_str(&double_pendulum(m1, l1, m2, l2), "dp.urdf").unwrap();
        let mut d = Data::new(&model);
        for (q, qd, qdd) in [([0.3, -0.9], [1.1, 2.0], [0.5, -1.5]), ([2.0, 1.0], [-3.0, 0.4], [0.0, 0.0])] {
            let (mm, c, g) = double_pendulum_eom(m1, l1, m2, l2, q, qd);
            let tau = rnea(&model, &mut d, &q, &qd, &qdd, &[]).unwrap().to_vec();
            for r in 0..2 {
                let expect = mm[r][0] * qdd[0] + mm[r][1] * qdd[1] + c[r] + g[r];
                assert!((tau[r] - expect).abs() < 1e-13, "row {r}: {} vs {expect}", tau[r]);
            }
            let nle = nonlinear_effects(&model, &mut d, &q, &qd).unwrap().to_vec();
            let gr = gravity_torques(&model, &mut d, &q).unwrap().to_vec();
            for r in 0..2 {
                assert!((nle[r] - (c[r] + g[r])).abs() < 1e-13);
                assert!((gr[r] - g[r]).abs() < 1e-13);
            }
        }
    }

    #[test]
    fn external_wrench_enters_as_jacobian_transpose() {
        // tau(fext) = tau(0) − Jᵀ [f; n] for the Jacobian of the application point
        let (m1, l1, m2, l2) = (1.3, 0.6, 0.8, 0.45);
        let mut model = load_str(&double_pendulum(m1, l1, m2, l2), "dp.urdf").unwrap();
        model.set_gravity(Vector3::new(0.3, -0.2, -9.7));
        let mut d = Data::new(&model);
        let (q, qd, qdd) = ([0.4, 1.2], [0.3, -0.8], [1.0, 2.0]);
        let tau0 = rnea(&model, &mut d, &q, &qd, &qdd, &[]).unwrap().to_vec();
        let frame = model.frame_index("l2").unwrap();
        let w = ExternalWrench {
            frame,
            point: Vector3::new(0.02, -0.01, -0.3),
            force: Vector3::new(3.0, -1.0, 2.0),
            moment: Vector3::new(0.1, 0.5, -0.2),
        };
        let tau1 = rnea(&model, &mut d, &q, &qd, &qdd, &[w]).unwrap().to_vec();
        forward_kinematics(&model, &mut d, &q).unwrap();
        let mut j = DMatrix::zeros(6, 2);
        point_jacobian(&model, &d, frame, &w.point, &mut j).unwrap();
        for c in 0..2 {
            let jt: f64 = (0..3).map(|r| j[(r, c)] * w.force[r] + j[(3 + r, c)] * w.moment[r]).sum();
            assert!((tau1[c] - (tau0[c] - jt)).abs() < 1e-13);
        }
        // a downward force 0.5 g at the second mass = a second mass heavier by 0.5 kg
        let tip = ExternalWrench {
            point: Vector3::new(0.0, 0.0, -l2),
            ..ExternalWrench::at_frame(frame, Vector3::new(0.0, 0.0, -G * 0.5), Vector3::zeros())
        };
        let mut model = load_str(&double_pendulum(m1, l1, m2, l2), "dp.urdf").unwrap();
        let mut d = Data::new(&model);
        let with = rnea(&model, &mut d, &q, &[0.0; 2], &[0.0; 2], &[tip]).unwrap().to_vec();
        model = load_str(&double_pendulum(m1, l1, m2 + 0.5, l2), "dpt.urdf").unwrap();
        let mut d = Data::new(&model);
        let heavier = gravity_torques(&model, &mut d, &q).unwrap().to_vec();
        for c in 0..2 {
            assert!((with[c] - heavier[c]).abs() < 1e-13);
        }
        assert!(rnea(&model, &mut d, &q, &qd, &qdd, &[ExternalWrench { frame: 99, ..tip }]).is_err());
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let model = load_str(&pendulum(1.0, 1.0), "p.urdf").unwrap();
        let mut d = Data::new(&model);
        assert!(matches!(rnea(&model, &mut d, &[0.0], &[0.0, 1.0], &[0.0], &[]), Err(DynamicsError::Length { .. })));
        let other = load_str(&double_pendulum(1.0, 1.0, 1.0, 1.0), "dp.urdf").unwrap();
        assert!(matches!(gravity_torques(&other, &mut d, &[0.0, 0.0]), Err(DynamicsError::DataMismatch { .. })));
    }
}
