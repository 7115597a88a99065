//! Marker-only handrim contact detection, for recordings with markers but no pushrim kinetics.
//!
//! The hand (3rd-metacarpal marker) counts as on the handrim at a sample when both hold:
//!
//! * its distance from the wheel-axle marker in the sagittal (X–Y) plane is within
//!   `[min_radius_m, max_radius_m]`;
//! * its angular speed about the axle in that plane (central differences of the unwrapped angle
//!   of hand − axle) matches the wheel's angular speed within `speed_tolerance_rad_s`. The wheel's
//!   angular speed is `−v / wheel_radius_m`, `v` the chair speed along +X from the axle marker's X
//!   coordinate (zero-lag Butterworth low-pass at `cutoff_hz`, then central differences). The
//!   minus sign: in the ISB frame (X forward, Y up, Z right) a wheel rolling forward turns
//!   clockwise seen from +Z, i.e. its angle atan2(y, x) decreases.
//!
//! The hand and axle positions are low-pass filtered at `cutoff_hz` too before the angle is taken
//! (marker noise is strongly amplified by differentiation at 0.3 m from the axle). Runs of contact
//! samples separated by at most `max_gap_s` are merged; contact windows shorter than
//! `min_contact_s` are dropped. A cycle runs from one contact onset to the next; the last contact
//! gives a cycle without an end.
//!
//! The rule comes from the fei-nta-propulsion data notes (0.25–0.36 m, 0.305 m wheel, 1 rad/s).
//! NaN samples (a missing marker) are never in contact, and any NaN inside the central-difference
//! stencil gives NaN speed there.

use super::detect::Cycle;
use crate::signal::butterworth::filtfilt_nan_segments;

/// Parameters of [`handrim_contacts`]. Lengths in m, speeds in rad/s, times in s, `cutoff_hz` in Hz.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct KinematicRule {
    /// Smallest hand–axle distance in the X–Y plane that counts as on the rim (m).
    pub min_radius_m: f64,
    /// Largest hand–axle distance in the X–Y plane that counts as on the rim (m).
    pub max_radius_m: f64,
    /// Rolling radius of the wheel, converting chair speed to wheel angular speed (m).
    pub wheel_radius_m: f64,
    /// Largest |hand angular speed − wheel angular speed| that counts as moving with the rim (rad/s).
    pub speed_tolerance_rad_s: f64,
    /// −3 dB cutoff of the zero-lag 4th-order Butterworth low-pass applied to the marker
    /// coordinates before differentiation (Hz).
    pub cutoff_hz: f64,
    /// Contact runs separated by at most this gap are merged (s).
    pub max_gap_s: f64,
    /// Contact windows shorter than this are dropped (s).
    pub min_contact_s: f64,
}

impl Default for KinematicRule {
    /// The rule of the fei-nta-propulsion notes: 0.25–0.36 m, wheel radius 0.305 m, 1 rad/s,
    /// with a 6 Hz low-pass, gaps up to 0.05 s bridged and contacts of at least 0.1 s.
    fn default() -> Self {
        KinematicRule {
            min_radius_m: 0.25,
            max_radius_m: 0.36,
            wheel_radius_m: 0.305,
            speed_tolerance_rad_s: 1.0,
            cutoff_hz: 6.0,
            max_gap_s: 0.05,
            min_contact_s: 0.1,
        }
    }
}

/// Low-pass (NaN-aware) of one coordinate of a point series.
fn lowpass(p: &[[f64; 3]], k: usize, rule: &KinematicRule, rate_hz: f64) -> Vec<f64> {
    let x: Vec<f64> = p.iter().map(|v| if v.iter().all(|c| c.is_finite()) { v[k] } else { f64::NAN }).collect();
    filtfilt_nan_segments(&x, rule.cutoff_hz, rate_hz, 2, 0).unwrap_or(x)
}

/// Central difference `(x[i+1] − x[i−1]) · rate / 2` of a series given by `f(i)`; NaN at both ends
/// and where a neighbour is NaN.
fn central(n: usize, rate_hz: f64, f: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    (0..n).map(|i| if i == 0 || i + 1 >= n { f64::NAN } else { f(i - 1, i + 1) * rate_hz / 2.0 }).collect()
}

/// Per-sample contact flags of [`handrim_contacts`] (before merging and the minimum duration),
/// with the hand radius (m), hand angular speed and wheel angular speed (rad/s) used.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactTrace {
    /// Whether the sample passes both tests.
    pub on: Vec<bool>,
    /// Hand–axle distance in the X–Y plane, m (after the low-pass).
    pub radius_m: Vec<f64>,
    /// Angular speed of the hand about the axle in the X–Y plane, rad/s (positive counter-clockwise seen from +Z).
    pub hand_rad_s: Vec<f64>,
    /// Wheel angular speed `−v / wheel_radius_m`, rad/s (same sign convention).
    pub wheel_rad_s: Vec<f64>,
}

/// Computes the per-sample contact test (see the module docs). `hand` and `axle` are marker
/// positions in m in the ISB frame, sampled at `rate_hz` (Hz); the output has the length of the
/// shorter one. If the low-pass cannot be designed (`cutoff_hz` not below the Nyquist frequency,
/// or a non-positive rate) the coordinates are used unfiltered.
pub fn contact_trace(hand: &[[f64; 3]], axle: &[[f64; 3]], rate_hz: f64, rule: &KinematicRule) -> ContactTrace {
    let n = hand.len().min(axle.len());
    let (hand, axle) = (&hand[..n], &axle[..n]);
    let ax = lowpass(axle, 0, rule, rate_hz);
    let ay = lowpass(axle, 1, rule, rate_hz);
    let hx = lowpass(hand, 0, rule, rate_hz);
    let hy = lowpass(hand, 1, rule, rate_hz);
    let dx: Vec<f64> = hx.iter().zip(&ax).map(|(h, a)| h - a).collect();
    let dy: Vec<f64> = hy.iter().zip(&ay).map(|(h, a)| h - a).collect();
    let radius_m: Vec<f64> = dx.iter().zip(&dy).map(|(x, y)| x.hypot(*y)).collect();
    let angle: Vec<f64> = dx.iter().zip(&dy).map(|(x, y)| y.atan2(*x)).collect();
    let hand_rad_s = central(n, rate_hz, |a, b| {
        let d = angle[b] - angle[a];
        // Wrap to (−π, π]: two samples apart the hand turns far less than half a turn.
        d - (2.0 * std::f64::consts::PI) * (d / (2.0 * std::f64::consts::PI)).round()
    });
    let wheel_rad_s: Vec<f64> =
        central(n, rate_hz, |a, b| ax[b] - ax[a]).iter().map(|v| -v / rule.wheel_radius_m).collect();
    let on = (0..n)
        .map(|i| {
            let r = radius_m[i];
            r >= rule.min_radius_m
                && r <= rule.max_radius_m
                && (hand_rad_s[i] - wheel_rad_s[i]).abs() <= rule.speed_tolerance_rad_s
        })
        .collect();
    ContactTrace { on, radius_m, hand_rad_s, wheel_rad_s }
}

/// Handrim contact windows and cycles from the hand (3rd-metacarpal) and wheel-axle marker
/// trajectories: positions in m, ISB frame (X forward, Y up, Z right), sampled at `rate_hz` (Hz),
/// first sample at `start_s` (s). Each [`Cycle`] has `push_start_s` = contact onset,
/// `recovery_start_s` = contact end (first sample off the rim), `end_s` = next contact onset
/// (None for the last), and `peak` = the largest wheel angular speed magnitude during the contact
/// (rad/s). An empty list when `rate_hz` is not a positive finite number.
pub fn handrim_contacts(
    hand: &[[f64; 3]],
    axle: &[[f64; 3]],
    rate_hz: f64,
    start_s: f64,
    rule: &KinematicRule,
) -> Vec<Cycle> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Vec::new();
    }
    let tr = contact_trace(hand, axle, rate_hz, rule);
    // Runs (start, end exclusive).
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut i = 0;
    let n = tr.on.len();
    while i < n {
        if tr.on[i] {
            let s = i;
            while i < n && tr.on[i] {
                i += 1;
            }
            match runs.last_mut() {
                Some(last) if (s - last.1) as f64 / rate_hz <= rule.max_gap_s => last.1 = i,
                _ => runs.push((s, i)),
            }
        } else {
            i += 1;
        }
    }
    runs.retain(|&(s, e)| (e - s) as f64 / rate_hz >= rule.min_contact_s);
    let time = |i: usize| start_s + i as f64 / rate_hz;
    runs.iter()
        .enumerate()
        .map(|(k, &(s, e))| Cycle {
            push_start_s: time(s),
            recovery_start_s: time(e),
            end_s: runs.get(k + 1).map(|r| time(r.0)),
            peak: tr.wheel_rad_s.get(s..e).unwrap_or(&[]).iter().map(|v| v.abs()).fold(f64::NAN, f64::max),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::{ReadOptions, read_path};
    use crate::series::Samples;
    use std::path::Path;

    /// Synthetic chair at 1 m/s along +X; the hand rides the rim (r = 0.3 m, turning with the
    /// wheel) from 0.3 to 0.7 s of each 1 s cycle, and is 0.5 m from the axle otherwise.
    #[test]
    fn synthetic_contacts() {
        let rate = 100.0;
        let r_wheel = 0.305;
        let v = 1.0;
        let mut hand = Vec::new();
        let mut axle = Vec::new();
        for i in 0..500 {
            let t = i as f64 / rate;
            let a = [v * t, 0.3, 0.3];
            let ph = t.fract();
            let on = (0.3..0.7).contains(&ph);
            let ang = 1.5 - (v / r_wheel) * (ph - 0.3);
            let h = if on { [a[0] + 0.3 * ang.cos(), a[1] + 0.3 * ang.sin(), 0.35] } else { [a[0], 0.8, 0.35] };
            axle.push(a);
            hand.push(h);
        }
        let rule = KinematicRule { max_gap_s: 0.0, min_contact_s: 0.05, ..Default::default() };
        let c = handrim_contacts(&hand, &axle, rate, 0.0, &rule);
        eprintln!("{c:?}");
        assert_eq!(c.len(), 5);
        for (k, cy) in c.iter().enumerate() {
            assert!((cy.push_start_s - (k as f64 + 0.3)).abs() <= 0.06, "{cy:?}");
            // The hand jumps off the rim at 0.7 s; the low-pass spreads the jump over ~0.1 s.
            assert!((cy.recovery_start_s - (k as f64 + 0.7)).abs() <= 0.12, "{cy:?}");
            assert!((cy.peak - v / r_wheel).abs() < 0.05, "{cy:?}");
        }
        assert!(handrim_contacts(&hand, &axle, 0.0, 0.0, &rule).is_empty());
    }

    #[test]
    fn fei_nta_trial2_right_hand() {
        let p = format!("{}/../shared/data/fei-nta-propulsion/day2/trial-02/wc2.trc", env!("CARGO_MANIFEST_DIR"));
        let p = Path::new(&p);
        if !p.exists() {
            eprintln!("skipped: {} not found", p.display());
            return;
        }
        let rec = read_path(p, &ReadOptions::default()).expect("read wc2.trc");
        let ts = rec.stream("markers").expect("markers");
        let pt = |name: &str| match &ts.channel(name).expect(name).samples {
            Samples::Point(v) => v.clone(),
            Samples::Scalar(_) => panic!("{name} is not a point"),
        };
        let (hand, axle) = (pt("R3M"), pt("RW"));
        let rule = KinematicRule::default();
        let c = handrim_contacts(&hand, &axle, ts.rate_hz, ts.start_s, &rule);
        for cy in &c {
            eprintln!("{cy:?} push {:.3} cycle {:?}", cy.push_s(), cy.cycle_s());
        }
        // Notes: right-hand contact onsets 2.53, 3.53, 4.59, 5.57, 6.53 s (mocap time), contact
        // 0.35 ± 0.05 s per 1.00 s cycle (36.5 %).
        let want = [2.53, 3.53, 4.59, 5.57, 6.53];
        assert_eq!(c.len(), want.len(), "{c:?}");
        for (cy, w) in c.iter().zip(want) {
            assert!((cy.push_start_s - w).abs() <= 0.1, "{cy:?}");
        }
        let cycles: Vec<f64> = c.iter().filter_map(|cy| cy.cycle_s()).collect();
        let mean_cycle = cycles.iter().sum::<f64>() / cycles.len() as f64;
        let mean_push = c.iter().map(|cy| cy.push_s()).sum::<f64>() / c.len() as f64;
        eprintln!(
            "mean cycle {mean_cycle:.4} s, mean contact {mean_push:.4} s ({:.1} %)",
            100.0 * mean_push / mean_cycle
        );
        assert!((mean_cycle - 1.0).abs() <= 0.05, "{mean_cycle}");
        assert!((0.315..=0.415).contains(&(mean_push / mean_cycle)), "{mean_push} / {mean_cycle}");
    }
}
