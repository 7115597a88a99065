//! Push/recovery cycles of wheelchair propulsion: pure functions on slices and series (SI units,
//! NaN for missing samples), with no stage wiring.
//!
//! - [`trial`]: the cycles and statistics of one recorded trial by the rule of its interface
//!   (lever, SmartWheel kinetics, markers only), configured by [`config`] (`[cycles]`).
//! - [`detect`]: threshold cycle detection on a kinetic signal (|F| in N, |Mz| in N·m) with the
//!   semantics of Kinetics Toolkit's `cycles.detect_cycles` (hysteresis, per-phase minimum and
//!   maximum durations, push peak bounds; a cycle ends at the next upward crossing even when the
//!   cycle starting there is rejected).
//! - SmartWheel dynamic offsets are removed before this, in preprocess
//!   ([`crate::preprocess::wheel_offsets`]), so the forces the cycles and the inverse dynamics
//!   read are already zeroed.
//! - [`kinematic`]: marker-only handrim contact rule (hand near the rim and turning with the wheel)
//!   for recordings without pushrim kinetics.
//! - [`time_normalise`]: one cycle of a signal resampled on `n_points` points (0 % to 100 %, the
//!   end excluded), linear interpolation.
//!
//! Every function returns the cycle times in s on the time base `start_s + index / rate_hz` of the
//! slice it was given.

pub mod config;
pub mod detect;
pub mod kinematic;
pub mod lever;
pub mod stats;
pub mod trial;

pub use config::{CyclesConfig, HandrimConfig, HandrimSignal, KinematicConfig};
pub use detect::{Cycle, CycleRule, detect_cycles};
pub use kinematic::{ContactTrace, KinematicRule, contact_trace, handrim_contacts};
pub use lever::LeverRule;

/// What can go wrong finding a trial's cycles.
#[derive(Debug, thiserror::Error)]
pub enum CyclesError {
    /// The trial's series lacks a channel its rule needs (named with backticks).
    #[error("no {0} channel")]
    NoChannel(String),
    #[error("{0}: cycle statistics have no `all` row")]
    NoAllRow(String),
    #[error(transparent)]
    Table(#[from] crate::tables::TableError),
}

/// Resamples the part of `signal` (sampled at `rate_hz` Hz, first sample at `start_s` s) between
/// `cycle_start_s` and `cycle_end_s` (s) on `n_points` points at `k / n_points` of the cycle,
/// `k = 0 .. n_points - 1` (0 % to 100 % with the end excluded, as Kinetics Toolkit's
/// `cycles.time_normalize`: the 100 % point is the next cycle's 0 %, so cycles laid end to end do
/// not repeat it). Values are linear interpolations between the two neighbouring samples.
///
/// Returns `n_points` NaN when the cycle touches a NaN sample (any sample from the one at or
/// before `cycle_start_s` to the one at or after `cycle_end_s`), reaches outside the signal, is
/// empty or reversed (`cycle_end_s <= cycle_start_s`), or when a time or the rate is not finite.
pub fn time_normalise(
    signal: &[f64],
    rate_hz: f64,
    start_s: f64,
    cycle_start_s: f64,
    cycle_end_s: f64,
    n_points: usize,
) -> Vec<f64> {
    let nan = vec![f64::NAN; n_points];
    let valid_times = rate_hz.is_finite()
        && rate_hz > 0.0
        && start_s.is_finite()
        && cycle_start_s.is_finite()
        && cycle_end_s.is_finite()
        && cycle_end_s > cycle_start_s;
    if !valid_times || signal.is_empty() {
        return nan;
    }
    // Positions in samples.
    let u0 = (cycle_start_s - start_s) * rate_hz;
    let u1 = (cycle_end_s - start_s) * rate_hz;
    let last = (signal.len() - 1) as f64;
    // Tolerate the rounding of times computed as start + i / rate.
    let eps = 1e-9;
    if u0 < -eps || u1 > last + eps {
        return nan;
    }
    let lo = (u0.max(0.0) + eps).floor().clamp(0.0, last) as usize;
    let hi = (u1 - eps).ceil().clamp(0.0, last) as usize;
    if signal.get(lo..=hi).is_none_or(|s| s.iter().any(|v| !v.is_finite())) {
        return nan;
    }
    (0..n_points)
        .map(|k| {
            let u = (u0 + (u1 - u0) * k as f64 / n_points as f64).clamp(0.0, last);
            let i = (u.floor() as usize).min(signal.len() - 1);
            let f = u - i as f64;
            let a = signal.get(i).copied().unwrap_or(f64::NAN);
            if f <= 0.0 { a } else { a + f * (signal.get(i + 1).copied().unwrap_or(f64::NAN) - a) }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_normalise_linear_ramp_and_nan() {
        // y = 2 t + 1 at 10 Hz from t = 0.5 s: linear interpolation is exact on it.
        let y: Vec<f64> = (0..40).map(|i| 2.0 * (0.5 + i as f64 / 10.0) + 1.0).collect();
        let v = time_normalise(&y, 10.0, 0.5, 1.03, 2.03, 4);
        let want = [3.06, 3.56, 4.06, 4.56];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{v:?}");
        }
        // On samples exactly.
        let v = time_normalise(&y, 10.0, 0.5, 0.5, 4.4, 3);
        assert!((v[0] - 2.0).abs() < 1e-12 && (v[1] - 4.6).abs() < 1e-12 && (v[2] - 7.2).abs() < 1e-12);
        // A NaN inside the cycle, or at the sample just after its end, makes it all NaN; a NaN
        // outside does not.
        let mut z = y.clone();
        z[10] = f64::NAN;
        assert!(time_normalise(&z, 10.0, 0.5, 1.03, 2.03, 4).iter().all(|v| v.is_nan()));
        let mut z = y.clone();
        z[16] = f64::NAN; // t = 2.1 s: the sample after 2.03 s, needed to interpolate the end.
        assert!(time_normalise(&z, 10.0, 0.5, 1.03, 2.03, 4).iter().all(|v| v.is_nan()));
        let mut z = y.clone();
        z[17] = f64::NAN;
        assert!(time_normalise(&z, 10.0, 0.5, 1.03, 2.03, 4).iter().all(|v| v.is_finite()));
        // Outside the signal, reversed, bad rate.
        assert!(time_normalise(&y, 10.0, 0.5, 0.4, 1.0, 5).iter().all(|v| v.is_nan()));
        assert!(time_normalise(&y, 10.0, 0.5, 4.0, 4.5, 5).iter().all(|v| v.is_nan()));
        assert!(time_normalise(&y, 10.0, 0.5, 2.0, 1.0, 5).iter().all(|v| v.is_nan()));
        assert!(time_normalise(&y, 0.0, 0.5, 1.0, 2.0, 5).iter().all(|v| v.is_nan()));
        assert_eq!(time_normalise(&y, 10.0, 0.5, 1.0, 2.0, 0).len(), 0);
        assert_eq!(time_normalise(&[], 10.0, 0.5, 1.0, 2.0, 3).len(), 3);
    }
}
