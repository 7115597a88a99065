//! Mechanical energy of the moving bodies (J):
//!
//! * kinetic T = Σ_i ½ v_iᵀ I_i v_i from the body velocities (spatial velocity v_i and inertia
//!   I_i in joint frame i), equal to ½ qdᵀ M(q) qd without forming M;
//! * potential V = −Σ_i m_i gᵀ c_i with c_i the world centre of mass of body i (V = 0 for a
//!   body whose centre of mass is at the world origin).
//!
//! Links welded to the world (the thorax) are excluded: they neither move nor change V.

use super::kinematics::{forward_kinematics, joint_placement, motion_to_child};
use super::{Data, DynamicsError, Motion, check_len};
use crate::model::Model;

/// Kinetic energy ½ qdᵀ M(q) qd (J) at (q rad, qd rad/s). Fills `li_mi` and `v`.
pub fn kinetic_energy(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<f64, DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    check_len("qd", qd, model.nv())?;
    let mut t = 0.0;
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        let mut v = match k.parent {
            Some(p) => motion_to_child(k, &x, sc, &data.v[p]),
            None => Motion::zero(),
        };
        v.ang += k.axis * qd[i];
        if !k.massless {
            t += v.dot(&k.body.mul_motion(&v));
        }
        data.li_mi[i] = x;
        data.sc[i] = sc;
        data.v[i] = v;
    }
    Ok(0.5 * t)
}

/// Gravitational potential energy −Σ m gᵀ c (J) at q (rad), gravity from the model. Fills
/// `li_mi`, `o_mi`.
pub fn potential_energy(model: &Model, data: &mut Data, q: &[f64]) -> Result<f64, DynamicsError> {
    forward_kinematics(model, data, q)?;
    let g = model.gravity();
    let mut v = 0.0;
    for i in 0..model.nq() {
        let b = &model.kin[i].body;
        let o = &data.o_mi[i];
        // m c_world = m o + R h
        let mc = o.translation * b.mass + o.rotation * b.first_moment;
        v -= g.dot(&mc);
    }
    Ok(v)
}

/// T + V (J).
pub fn mechanical_energy(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<f64, DynamicsError> {
    Ok(kinetic_energy(model, data, q, qd)? + potential_energy(model, data, q)?)
}

#[cfg(test)]
mod tests {
    use super::super::test_models::*;
    use super::*;
    use crate::dynamics::{aba, crba};
    use crate::model::urdf::load_str;

    #[test]
    fn double_pendulum_energies_by_hand() {
        let (m1, l1, m2, l2) = (1.3, 0.6, 0.8, 0.45);
        let model = load_str(&double_pendulum(m1, l1, m2, l2), "dp.urdf").unwrap();
        let mut d = Data::new(&model);
        for (q, qd) in [([0.3, -0.9], [1.1, 2.0]), ([2.5, 1.0], [-3.0, 0.7])] {
            let (t, v) = double_pendulum_energy(m1, l1, m2, l2, q, qd);
            assert!((kinetic_energy(&model, &mut d, &q, &qd).unwrap() - t).abs() < 1e-14);
            assert!((potential_energy(&model, &mut d, &q).unwrap() - v).abs() < 1e-14);
            // T = ½ qdᵀ M qd
            let m = crba(&model, &mut d, &q).unwrap();
            let tm = 0.5
                * (0..2).flat_map(|r| (0..2).map(move |c| (r, c))).map(|(r, c)| qd[r] * m[(r, c)] * qd[c]).sum::<f64>();
            assert!((tm - t).abs() < 1e-14);
        }
    }

    /// Integrates passive motion (tau = 0) with classical RK4 at a fixed step and returns the
    /// largest |E(t) − E(0)| over the run, relative to max(|E(0)|, max T).
    pub(crate) fn rk4_energy_drift(model: &Model, q0: &[f64], qd0: &[f64], dt: f64, seconds: f64) -> f64 {
        let n = model.nq();
        let mut d = Data::new(model);
        let zero = vec![0.0; n];
        let (mut q, mut qd) = (q0.to_vec(), qd0.to_vec());
        let e0 = mechanical_energy(model, &mut d, &q, &qd).unwrap();
        let mut scale = e0.abs();
        let mut worst: f64 = 0.0;
        let steps = (seconds / dt).round() as usize;
        let (mut kq, mut kv) = (vec![vec![0.0; n]; 4], vec![vec![0.0; n]; 4]);
        let (mut qs, mut vs) = (vec![0.0; n], vec![0.0; n]);
        for _ in 0..steps {
            for s in 0..4 {
                let h = [0.0, 0.5, 0.5, 1.0][s] * dt;
                for r in 0..n {
                    qs[r] = q[r] + if s > 0 { h * kq[s - 1][r] } else { 0.0 };
                    vs[r] = qd[r] + if s > 0 { h * kv[s - 1][r] } else { 0.0 };
                }
                let a = aba(model, &mut d, &qs, &vs, &zero, &[]).unwrap();
                kq[s].copy_from_slice(&vs);
                kv[s].copy_from_slice(a);
            }
            for r in 0..n {
                q[r] += dt / 6.0 * (kq[0][r] + 2.0 * kq[1][r] + 2.0 * kq[2][r] + kq[3][r]);
                qd[r] += dt / 6.0 * (kv[0][r] + 2.0 * kv[1][r] + 2.0 * kv[2][r] + kv[3][r]);
            }
            let t = kinetic_energy(model, &mut d, &q, &qd).unwrap();
            scale = scale.max(t);
            let e = t + potential_energy(model, &mut d, &q).unwrap();
            worst = worst.max((e - e0).abs());
        }
        worst / scale
    }

    #[test]
    fn double_pendulum_conserves_energy() {
        // 10 s of chaotic passive motion, RK4 at 0.1 ms: the drift is far below 1e-6
        let model = load_str(&double_pendulum(1.3, 0.6, 0.8, 0.45), "dp.urdf").unwrap();
        let drift = rk4_energy_drift(&model, &[2.0, -1.0], &[0.0, 3.0], 1e-4, 10.0);
        assert!(drift < 1e-6, "relative energy drift {drift:e}");
    }
}
