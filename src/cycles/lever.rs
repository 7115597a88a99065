//! Push/recovery cycles of lever propulsion from the lever angle and the hand's tangential load.
//!
//! A lever drive has a one-way clutch: the lever drives the wheel while it swings forward
//! (`θ̇ > 0`, θ = lever angle from vertical, positive = handle forward) under a forward
//! tangential load (lever sensor +y); the hand pulls it back freely in the recovery. So:
//!
//! 1. `θ̇` by central differences of the (already filtered) angle ([`angular_velocity`]).
//! 2. A *drive core* is a maximal run of samples with `θ̇ >= min_velocity_rad_s` **and**
//!    tangential force `>= min_force_n` (NaN fails both tests).
//! 3. Its push onset is refined back to the preceding zero crossing of `θ̇` (the lever at its
//!    rearmost angle), its recovery onset forward to the next zero crossing (the foremost angle),
//!    both interpolated linearly between the two samples around the sign change. Cores of the
//!    same forward sweep (the load dipped under the threshold mid-sweep) share their onset and
//!    are merged.
//! 4. Two pushes separated by a recovery shorter than `min_recovery_s` (a brief backward twitch
//!    during a forward sweep) are merged; then pushes shorter than `min_push_s` (a small forward
//!    wobble) are discarded: they are no pushes and do not end a cycle.
//! 5. A cycle runs from one push onset to the next; the last push gives a cycle without an end.
//!
//! A core whose zero crossing cannot be found because the search reaches the end of the data (or
//! the leading/trailing NaN of a signal that starts late or stops early) counts as an *edge* drop;
//! one whose search meets a NaN inside the data counts as a *gap* drop. Neither gives a cycle, but
//! a push whose onset is known still ends the cycle before it.

use super::detect::Cycle;

/// Parameters of [`lever_cycles`]: velocity in rad/s, force in N, durations in s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeverRule {
    /// A drive sample needs `θ̇ >= min_velocity_rad_s` (rad/s, > 0).
    pub min_velocity_rad_s: f64,
    /// A drive sample needs a tangential force (lever sensor +y) `>= min_force_n` (N).
    pub min_force_n: f64,
    /// Pushes shorter than this (onset to recovery onset, s) are discarded.
    pub min_push_s: f64,
    /// Recoveries shorter than this (s) merge the pushes on both sides.
    pub min_recovery_s: f64,
}

impl Default for LeverRule {
    /// 0.1 rad/s (≈ 6 °/s; the sample's sweeps peak near 2.3 rad/s), 10 N (the hand moves the free
    /// lever with a few N; pushes peak near 200 N), 0.1 s for both phases.
    fn default() -> Self {
        LeverRule { min_velocity_rad_s: 0.1, min_force_n: 10.0, min_push_s: 0.1, min_recovery_s: 0.1 }
    }
}

/// Result of [`lever_cycles`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LeverCycles {
    /// Cycles in time order. `peak` is the largest tangential force of the push (N).
    pub cycles: Vec<Cycle>,
    /// Drive cores whose onset or recovery onset lies beyond the data (trial edge).
    pub dropped_edge: usize,
    /// Drive cores whose onset or recovery onset search met a NaN inside the data.
    pub dropped_gap: usize,
}

/// Angular velocity (rad/s) of `angle` (rad) sampled at `rate_hz` (Hz) by central differences
/// `(θ[i+1] − θ[i−1]) · rate / 2`; NaN at both ends and where a neighbour is NaN. All NaN when
/// the rate is not a positive finite number.
pub fn angular_velocity(angle: &[f64], rate_hz: f64) -> Vec<f64> {
    let n = angle.len();
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return vec![f64::NAN; n];
    }
    (0..n)
        .map(|i| match (i.checked_sub(1).and_then(|a| angle.get(a)), angle.get(i + 1)) {
            (Some(a), Some(b)) => (b - a) * rate_hz / 2.0,
            _ => f64::NAN,
        })
        .collect()
}

/// Where a zero-crossing search ended.
enum Found {
    /// Crossing position in samples (fractional).
    At(f64),
    Edge,
    Gap,
}

/// One push candidate: onset and recovery onset positions (fractional samples).
#[derive(Clone, Copy)]
struct Candidate {
    onset: Option<f64>,
    recovery: Option<f64>,
    peak: f64,
}

/// Push/recovery cycles of a lever from its angle (rad) and the tangential force on the handle
/// (N, lever sensor +y), both sampled at `rate_hz` (Hz) from `start_s` (s); see the module docs
/// for the rule. Times of the result are in s; the slices may differ in length (the shorter one
/// counts). Returns nothing when the rate is not a positive finite number.
pub fn lever_cycles(angle: &[f64], tangential_n: &[f64], rate_hz: f64, start_s: f64, rule: &LeverRule) -> LeverCycles {
    let mut out = LeverCycles::default();
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return out;
    }
    let n = angle.len().min(tangential_n.len());
    let v = angular_velocity(&angle[..n], rate_hz);
    let f = &tangential_n[..n];
    let (Some(first), Some(last)) = (v.iter().position(|x| x.is_finite()), v.iter().rposition(|x| x.is_finite()))
    else {
        return out;
    };
    let vat = |i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    let drive = |i: usize| vat(i) >= rule.min_velocity_rad_s && f.get(i).is_some_and(|&x| x >= rule.min_force_n);
    let classify = |i: usize| if i < first || i > last { Found::Edge } else { Found::Gap };
    let mut cands: Vec<Candidate> = Vec::new();
    let mut i = 0;
    while i < n {
        if !drive(i) {
            i += 1;
            continue;
        }
        let a = i;
        while i < n && drive(i) {
            i += 1;
        }
        let b = i; // exclusive
        // Backward: the last sample with θ̇ <= 0 before the core.
        let mut k = a;
        while k > 0 && vat(k - 1) > 0.0 {
            k -= 1;
        }
        let onset = if k == 0 {
            Found::Edge
        } else if vat(k - 1).is_nan() {
            classify(k - 1)
        } else {
            let (v0, v1) = (vat(k - 1), vat(k));
            let frac = if v1 > v0 { (-v0 / (v1 - v0)).clamp(0.0, 1.0) } else { 1.0 };
            Found::At((k - 1) as f64 + frac)
        };
        // Forward: the first sample with θ̇ <= 0 after the core.
        let mut k = b - 1;
        while k + 1 < n && vat(k + 1) > 0.0 {
            k += 1;
        }
        let recovery = if k + 1 >= n {
            Found::Edge
        } else if vat(k + 1).is_nan() {
            classify(k + 1)
        } else {
            let (v0, v1) = (vat(k), vat(k + 1));
            let frac = if v0 > v1 { (v0 / (v0 - v1)).clamp(0.0, 1.0) } else { 0.0 };
            Found::At(k as f64 + frac)
        };
        let mut incomplete = None;
        let mut pos = |x: Found| match x {
            Found::At(p) => Some(p),
            Found::Edge => {
                incomplete.get_or_insert(true);
                None
            }
            Found::Gap => {
                incomplete.get_or_insert(false);
                None
            }
        };
        let (onset, recovery) = (pos(onset), pos(recovery));
        let lo = onset.map_or(a, |p| p.floor() as usize);
        let hi = recovery.map_or(b, |p| (p.ceil() as usize + 1).min(n));
        let peak = f.get(lo..hi).unwrap_or(&[]).iter().copied().filter(|x| !x.is_nan()).fold(f64::NAN, f64::max);
        let c = Candidate { onset, recovery, peak };
        // A core of the same forward sweep as the previous one: merge.
        if let Some(prev) = cands.last_mut()
            && prev.onset.is_some()
            && prev.onset == c.onset
        {
            prev.recovery = c.recovery;
            prev.peak = prev.peak.max(c.peak);
            continue;
        }
        match incomplete {
            Some(true) => out.dropped_edge += 1,
            Some(false) => out.dropped_gap += 1,
            None => {}
        }
        cands.push(c);
    }
    // Short recoveries merge their neighbours.
    let mut merged: Vec<Candidate> = Vec::new();
    for c in cands {
        if let Some(prev) = merged.last_mut()
            && let (Some(r), Some(o)) = (prev.recovery, c.onset)
            && (o - r) / rate_hz < rule.min_recovery_s
        {
            prev.recovery = c.recovery;
            prev.peak = prev.peak.max(c.peak);
            continue;
        }
        merged.push(c);
    }
    // Short pushes are not pushes.
    merged.retain(|c| match (c.onset, c.recovery) {
        (Some(o), Some(r)) => (r - o) / rate_hz >= rule.min_push_s,
        _ => true,
    });
    let time = |p: f64| start_s + p / rate_hz;
    for (j, c) in merged.iter().enumerate() {
        if let (Some(o), Some(r)) = (c.onset, c.recovery) {
            let end = merged.get(j + 1).and_then(|nx| nx.onset).map(time);
            out.cycles.push(Cycle { push_start_s: time(o), recovery_start_s: time(r), end_s: end, peak: c.peak });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Half-cosine sweeps from −16° (push onset) to +16° (recovery onset) and back, with the
    /// given (onset time, period, push fraction) per cycle; tangential force 120 sin(π u) N
    /// during the push, −5 sin(π u) N during the recovery. Sampled at `rate` Hz from 0 s.
    fn sweeps(cycles: &[(f64, f64, f64)], rate: f64, dur: f64) -> (Vec<f64>, Vec<f64>) {
        let (lo, hi) = ((-16.0f64).to_radians(), 16.0f64.to_radians());
        let n = (dur * rate) as usize;
        let mut a = Vec::new();
        let mut f = Vec::new();
        for i in 0..n {
            let t = i as f64 / rate;
            let k = cycles.partition_point(|c| c.0 <= t).saturating_sub(1);
            let (t0, p, fr) = cycles[k];
            let s = ((t - t0) / p).clamp(0.0, 1.0);
            if s < fr {
                let u = s / fr;
                a.push(lo + (hi - lo) * 0.5 * (1.0 - (PI * u).cos()));
                f.push(120.0 * (PI * u).sin());
            } else {
                let u = (s - fr) / (1.0 - fr);
                a.push(hi - (hi - lo) * 0.5 * (1.0 - (PI * u).cos()));
                f.push(-5.0 * (PI * u).sin());
            }
        }
        (a, f)
    }

    fn program() -> Vec<(f64, f64, f64)> {
        // Starts mid-recovery at t = 0 (cycle from -0.5 s), then varied periods and push fractions.
        let mut v = vec![(-0.5, 0.9, 0.47)];
        let mut t = 0.4;
        for k in 0..8 {
            let p = 0.85 + 0.02 * k as f64;
            let fr = 0.44 + 0.01 * (k % 4) as f64;
            v.push((t, p, fr));
            t += p;
        }
        v
    }

    #[test]
    fn velocity_central_differences() {
        let v = angular_velocity(&[0.0, 1.0, 4.0, 9.0, f64::NAN, 25.0], 10.0);
        assert!(v[0].is_nan() && v[5].is_nan());
        assert_eq!((v[1], v[2]), (20.0, 40.0));
        assert!(v[3].is_nan() && v[4].is_finite() && (v[4] - 80.0).abs() < 1e-12);
        assert!(angular_velocity(&[1.0, 2.0, 3.0], 0.0).iter().all(|x| x.is_nan()));
    }

    #[test]
    fn finds_known_turnarounds() {
        let prog = program();
        for rate in [100.0, 120.0] {
            let (a, f) = sweeps(&prog, rate, 8.3);
            let r = lever_cycles(&a, &f, rate, 0.0, &LeverRule::default());
            // Pushes at 0.4, 1.25, 2.12, ..., 6.77 s; the lever rests after 7.76 s: the last
            // cycle has no end.
            let onsets: Vec<f64> = prog.iter().skip(1).map(|c| c.0).filter(|&t| t < 8.3).collect();
            assert_eq!(r.cycles.len(), onsets.len(), "{r:?}");
            for (k, cy) in r.cycles.iter().enumerate() {
                let (t0, p, fr) = prog[k + 1];
                assert!((cy.push_start_s - t0).abs() < 2e-3, "rate {rate} cycle {k}: {cy:?}");
                assert!((cy.recovery_start_s - (t0 + fr * p)).abs() < 2e-3, "rate {rate} cycle {k}: {cy:?}");
                match cy.end_s {
                    Some(e) => assert!((e - (t0 + p)).abs() < 2e-3),
                    None => assert_eq!(k, r.cycles.len() - 1),
                }
                assert!(cy.peak > 119.0 && cy.peak <= 120.0);
            }
            assert_eq!((r.dropped_edge, r.dropped_gap), (0, 0), "{r:?}");
        }
    }

    #[test]
    fn push_cut_by_the_end_is_an_edge_and_gaps_are_counted() {
        let prog = program();
        let (mut a, f) = sweeps(&prog, 100.0, 7.1); // the push at 6.77 s is still under way at 7.1 s.
        let r = lever_cycles(&a, &f, 100.0, 0.0, &LeverRule::default());
        assert_eq!(r.dropped_edge, 1);
        // Its onset is known: the cycle before it still ends there.
        assert!((r.cycles.last().unwrap().end_s.unwrap() - 6.77).abs() < 2e-3);
        // A NaN at the 3rd push onset (2.12 s): gap. The cycle before it loses its end.
        a[212] = f64::NAN;
        let r2 = lever_cycles(&a, &f, 100.0, 0.0, &LeverRule::default());
        assert_eq!(r2.dropped_gap, 1, "{r2:?}");
        assert_eq!(r2.cycles.len(), r.cycles.len() - 1);
        // Leading NaN (a sensor starting late) that cut a sweep count as an edge.
        let (mut a, f) = sweeps(&prog, 100.0, 3.0);
        a.iter_mut().take(45).for_each(|x| *x = f64::NAN); // to 0.44 s, inside the push from 0.4 s
        let r = lever_cycles(&a, &f, 100.0, 0.0, &LeverRule::default());
        assert_eq!((r.dropped_edge, r.dropped_gap), (1, 0), "{r:?}");
        assert!((r.cycles[0].push_start_s - 1.25).abs() < 2e-3, "{r:?}");
    }

    #[test]
    fn no_load_no_push_and_short_twitches() {
        let prog = program();
        let (a, f) = sweeps(&prog, 100.0, 5.0);
        // Lever swung without load (clutch not driving): nothing.
        let idle: Vec<f64> = f.iter().map(|x| x.min(5.0)).collect();
        assert!(lever_cycles(&a, &idle, 100.0, 0.0, &LeverRule::default()).cycles.is_empty());
        // Load dips under the threshold mid-sweep: still one push per sweep.
        let dip: Vec<f64> = (0..f.len()).map(|i| if (60..63).contains(&i) { 0.0 } else { f[i] }).collect();
        let r = lever_cycles(&a, &dip, 100.0, 0.0, &LeverRule::default());
        assert!(
            (r.cycles[0].push_start_s - 0.4).abs() < 2e-3
                && (r.cycles[0].recovery_start_s - 0.4 - 0.44 * 0.85).abs() < 2e-3
        );
        // A brief backward twitch in a forward sweep (3 samples): merged by min_recovery_s.
        let mut tw = a.clone();
        for (j, i) in (55..58).enumerate() {
            tw[i] = a[54] - 0.002 * (j + 1) as f64;
        }
        let r = lever_cycles(&tw, &f, 100.0, 0.0, &LeverRule::default());
        assert!(
            (r.cycles[0].push_start_s - 0.4).abs() < 2e-3 && (r.cycles[0].end_s.unwrap() - 1.25).abs() < 2e-3,
            "{r:?}"
        );
        // Without the merge the twitch splits the push; the first half (0.4 .. ~0.55 s) is then
        // shorter than a 0.2 s minimum push and is dropped.
        let rule = LeverRule { min_recovery_s: 0.0, min_push_s: 0.2, ..Default::default() };
        let r = lever_cycles(&tw, &f, 100.0, 0.0, &rule);
        assert!(r.cycles[0].push_start_s > 0.5, "{r:?}");
        assert!(lever_cycles(&a, &f, f64::NAN, 0.0, &LeverRule::default()).cycles.is_empty());
        assert!(lever_cycles(&[], &[], 100.0, 0.0, &LeverRule::default()).cycles.is_empty());
    }
}
