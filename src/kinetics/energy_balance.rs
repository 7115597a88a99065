//! The work–energy balance of one arm over time windows (e.g. the pushes of a handrim trial):
//! [`arm_work`] gives, per window, the work done by the arm's joints `∫ Σ τ q̇ dt` and the change
//! of the arm's mechanical energy (kinetic + potential, [`crate::dynamics::energy`]); for an arm
//! whose only external load is on the hand, `joint work − ΔE` is the work the hand did on what
//! it pushes, to be compared with the work done on the wheel, [`rim_work`] (`∫ Mz ω dt` from the
//! instrumented wheel itself, both about the same hub axis: independent of the sign conventions).
//!
//! The identity holds in the model's world with its (fixed) gravity: if that world is not
//! inertial (a thorax frame moving with a chair), the fictitious forces of its motion are not in
//! the model, and the balance measures how much they matter too.
//!
//! Integrals are trapezoidal over the samples inside a window; a window with a missing
//! (non-finite) sample gives NaN figures and `complete = false`.

use super::KineticsError;
use crate::dynamics::{Data, kinetic_energy, potential_energy};
use crate::model::Model;
use crate::series::TimeSeries;
use serde::Serialize;

/// The figures of one window, J (times in s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmWork {
    pub start_s: f64,
    pub end_s: f64,
    /// Samples in the window.
    pub frames: usize,
    /// `∫ Σ τ_j q̇_j dt` over the arm's joints.
    pub joint_work_j: f64,
    /// Change of the arm's kinetic energy, end − start.
    pub delta_kinetic_j: f64,
    /// Change of the arm's potential energy, end − start.
    pub delta_potential_j: f64,
    /// Every sample finite.
    pub complete: bool,
}

impl ArmWork {
    /// ΔT + ΔV.
    pub fn delta_energy_j(&self) -> f64 {
        self.delta_kinetic_j + self.delta_potential_j
    }
    /// Joint work − ΔE: the work the arm did on its surroundings through the hand.
    pub fn work_on_load_j(&self) -> f64 {
        self.joint_work_j - self.delta_energy_j()
    }
}

/// Sample range `[a, b]` of a window on a time base (None when fewer than two samples).
fn window_range(start_s: f64, rate_hz: f64, len: usize, t0: f64, t1: f64) -> Option<(usize, usize)> {
    let a = ((t0 - start_s) * rate_hz - 1e-9).ceil().max(0.0) as usize;
    let b = ((t1 - start_s) * rate_hz + 1e-9).floor();
    if b < 0.0 {
        return None;
    }
    let b = (b as usize).min(len.saturating_sub(1));
    (b > a).then_some((a, b))
}

/// The joints of the kinematic tree that carries frame `frame` (e.g. `grip_r`: the right arm).
fn arm_joints(model: &Model, frame: &str) -> Result<Vec<usize>, KineticsError> {
    let f = model.frame_index(frame).ok_or_else(|| KineticsError::NoArmFrame(frame.to_string()))?;
    let joints = model.joints();
    let root = |mut k: usize| {
        for _ in 0..=joints.len() {
            match joints.get(k).and_then(|j| j.parent) {
                Some(p) => k = p,
                None => break,
            }
        }
        k
    };
    let leaf = model.frames().get(f).and_then(|fr| fr.parent).ok_or_else(|| KineticsError::NoArmFrame(frame.into()))?;
    let r = root(leaf);
    Ok((0..joints.len()).filter(|&j| root(j) == r).collect())
}

/// Per window `(t0, t1)` (s): the work of the joints of the arm that carries `frame` and the
/// change of its mechanical energy, from an id output (`tau.<joint>`, `q.<joint>`,
/// `qd.<joint>` of every model joint, as [`super::inverse_dynamics`] writes them). The other
/// arm is held still (its kinetic energy 0, its potential energy constant), so the energies
/// are those of this arm only. Windows outside the series give `frames = 0`, NaN figures.
pub fn arm_work(
    model: &Model,
    id: &TimeSeries,
    frame: &str,
    windows: &[(f64, f64)],
) -> Result<Vec<ArmWork>, KineticsError> {
    let arm = arm_joints(model, frame)?;
    let nq = model.nq();
    let names: Vec<String> = model.joint_names().map(str::to_string).collect();
    let col = |p: &str, j: usize| -> Result<&[f64], KineticsError> {
        let name = format!("{p}.{}", names[j]);
        match id.scalar(&name) {
            Some(v) if v.len() == id.len => Ok(v),
            _ => Err(KineticsError::NoChannel { what: "energy balance", name }),
        }
    };
    let mut q = Vec::new();
    let mut qd = Vec::new();
    let mut tau = Vec::new();
    for &j in &arm {
        q.push(col("q", j)?);
        qd.push(col("qd", j)?);
        tau.push(col("tau", j)?);
    }
    let mut data = Data::new(model);
    let (mut qb, mut qdb) = (vec![0.0; nq], vec![0.0; nq]);
    let dt = 1.0 / id.rate_hz;
    let mut out = Vec::with_capacity(windows.len());
    for &(t0, t1) in windows {
        let Some((a, b)) = window_range(id.start_s, id.rate_hz, id.len, t0, t1) else {
            out.push(ArmWork {
                start_s: t0,
                end_s: t1,
                frames: 0,
                joint_work_j: f64::NAN,
                delta_kinetic_j: f64::NAN,
                delta_potential_j: f64::NAN,
                complete: false,
            });
            continue;
        };
        let power = |i: usize| (0..arm.len()).map(|k| tau[k][i] * qd[k][i]).sum::<f64>();
        let mut work = 0.0;
        for i in a..b {
            work += 0.5 * (power(i) + power(i + 1)) * dt;
        }
        let mut energy = |i: usize| -> Result<(f64, f64), KineticsError> {
            for (k, &j) in arm.iter().enumerate() {
                qb[j] = q[k][i];
                qdb[j] = qd[k][i];
            }
            let t = kinetic_energy(model, &mut data, &qb, &qdb)?;
            let v = potential_energy(model, &mut data, &qb)?;
            Ok((t, v))
        };
        let (ta, va) = energy(a)?;
        let (tb, vb) = energy(b)?;
        let (dk, dv) = (tb - ta, vb - va);
        let complete = work.is_finite() && dk.is_finite() && dv.is_finite();
        out.push(ArmWork {
            start_s: t0,
            end_s: t1,
            frames: b - a + 1,
            joint_work_j: if complete { work } else { f64::NAN },
            delta_kinetic_j: if complete { dk } else { f64::NAN },
            delta_potential_j: if complete { dv } else { f64::NAN },
            complete,
        });
    }
    Ok(out)
}

/// Per window `(t0, t1)` (s): the work done on a wheel, `∫ Mz ω dt` (J), with `mz` (N·m) and the
/// (unwrapped) wheel angle `angle` (rad) about the same axis, sampled at `rate_hz` from
/// `start_s`; ω by central differences (one-sided at the ends). NaN when a sample in the window
/// is missing or the window holds fewer than two samples.
pub fn rim_work(mz: &[f64], angle: &[f64], rate_hz: f64, start_s: f64, windows: &[(f64, f64)]) -> Vec<f64> {
    let n = mz.len().min(angle.len());
    let omega = |i: usize| -> f64 {
        if n < 2 {
            return f64::NAN;
        }
        let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n - 1));
        (angle[hi] - angle[lo]) * rate_hz / (hi - lo) as f64
    };
    windows
        .iter()
        .map(|&(t0, t1)| match window_range(start_s, rate_hz, n, t0, t1) {
            Some((a, b)) => (a..b).map(|i| 0.5 * (mz[i] * omega(i) + mz[i + 1] * omega(i + 1)) / rate_hz).sum(),
            None => f64::NAN,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinetics::inverse_dynamics::test_support::*;
    use crate::kinetics::inverse_dynamics::{IdConfig, inverse_dynamics};
    use std::f64::consts::PI;

    #[test]
    fn rim_work_of_a_constant_moment_is_moment_times_angle() {
        // Mz = −10 N·m while the angle falls by 2 rad over 1 s (the right-wheel signs): +20 J.
        let rate = 100.0;
        let angle: Vec<f64> = (0..=200).map(|i| -2.0 * i as f64 / rate).collect();
        let mz = vec![-10.0; angle.len()];
        let w = rim_work(&mz, &angle, rate, 0.0, &[(0.5, 1.5), (3.0, 4.0)]);
        assert!((w[0] - 20.0).abs() < 1e-9, "{w:?}");
        assert!(w[1].is_nan());
    }

    #[test]
    fn a_free_pendulum_does_no_net_work() {
        // One pendulum swinging freely under gravity (prescribed as the exact small-angle
        // motion is not needed: whatever q(t), joint work = ΔE when nothing else acts).
        let (m, l) = (2.0, 0.4);
        let model = two_pendulums(m, l);
        let q = q_series(400, 200.0, |t| [0.6 * (2.0 * PI * 0.8 * t).sin(), 0.2 * t]);
        let cfg = IdConfig { cutoff_hz: 0.0, ..IdConfig::default() };
        let (id, _) = inverse_dynamics(&model, &q, None, None, &cfg).unwrap();
        let w = arm_work(&model, &id, "grip_r", &[(0.2, 1.6)]).unwrap();
        let w = w[0];
        assert!(w.complete && w.frames == 281, "{w:?}");
        // ΔV = m g l (cos q0 − cos q1) by hand; joint work equals ΔE within the trapezoid error.
        let (q0, q1) = (0.6 * (2.0 * PI * 0.8 * 0.2f64).sin(), 0.6 * (2.0 * PI * 0.8 * 1.6f64).sin());
        let dv = m * 9.81 * l * (q0.cos() - q1.cos());
        assert!((w.delta_potential_j - dv).abs() < 1e-9, "{w:?} vs {dv}");
        assert!(w.work_on_load_j().abs() < 0.01 * w.joint_work_j.abs().max(0.1), "{w:?}");
        // The left arm (moving too) is not in the right arm's figures: its own window differs.
        let wl = arm_work(&model, &id, "grip_l", &[(0.2, 1.6)]).unwrap()[0];
        assert!((wl.delta_kinetic_j - w.delta_kinetic_j).abs() > 1e-6);
        assert!(arm_work(&model, &id, "nope", &[(0.0, 1.0)]).is_err());
    }
}
