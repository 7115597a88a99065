//! Threshold-based push/recovery cycle detection with the semantics of Kinetics Toolkit's
//! `ktk.cycles.detect_cycles` (directions "rising", "falling").
//!
//! The signal (e.g. total pushrim force |F| in N, or |Mz| in N·m) is scanned sample by sample with
//! hysteresis: while waiting for a push, the first sample `>= push_threshold` starts a push; during
//! a push, the first sample `<= recovery_threshold` starts the recovery; the next sample
//! `>= push_threshold` ends the cycle and starts the next push. NaN samples satisfy neither test
//! (they never cross), so a gap does not start or end a phase.
//!
//! As in the library, a leading push that starts on the very first sample is dropped (the push was
//! already under way when the recording started), and each candidate cycle is then kept or rejected
//! on its own: push duration, recovery duration (to the next push onset) and push peak must satisfy
//! the [`CycleRule`]. A rejected candidate still ends the cycle before it: a kept cycle ends at the
//! next upward crossing even when the cycle starting there is rejected (on Kinetics Toolkit's
//! wheelchair example the 5th cycle ends at 15.542 s, at a small rejected push). The last push onset
//! with a recovery but no following push gives a cycle without an end (`end_s == None`), with an
//! unbounded recovery duration, as in the library (which then adds no end event).

/// The acceptance rule of [`detect_cycles`]. Thresholds are in the unit of the signal; durations
/// in s. `min_*` bounds are inclusive (`>=`), `max_*` bounds too (`<=`); `None` means unbounded.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct CycleRule {
    /// A push starts at the first sample `>= push_threshold` (signal unit).
    pub push_threshold: f64,
    /// The recovery starts at the first sample `<= recovery_threshold` after the push onset (signal unit).
    pub recovery_threshold: f64,
    /// Minimum push duration in s (push onset to recovery onset).
    pub min_push_s: f64,
    /// Minimum recovery duration in s (recovery onset to the next push onset).
    pub min_recovery_s: f64,
    /// Maximum push duration in s.
    pub max_push_s: Option<f64>,
    /// Maximum recovery duration in s.
    pub max_recovery_s: Option<f64>,
    /// Minimum push peak (largest sample from push onset to recovery onset, both included), signal unit.
    pub min_push_peak: Option<f64>,
    /// Maximum push peak, signal unit.
    pub max_push_peak: Option<f64>,
}

impl CycleRule {
    /// The rule of the Kinetics Toolkit "Working with cycles" tutorial for |F| in N: push at >= 10 N,
    /// recovery at <= 5 N, each phase at least 0.2 s, push peak at least 45 N.
    pub const KTK_TUTORIAL: CycleRule = CycleRule {
        push_threshold: 10.0,
        recovery_threshold: 5.0,
        min_push_s: 0.2,
        min_recovery_s: 0.2,
        max_push_s: None,
        max_recovery_s: None,
        min_push_peak: Some(45.0),
        max_push_peak: None,
    };
}

impl Default for CycleRule {
    /// [`CycleRule::KTK_TUTORIAL`].
    fn default() -> Self {
        CycleRule::KTK_TUTORIAL
    }
}

/// One detected cycle. Times in s on the time base of the signal (`start_s + index / rate_hz`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// Push (contact) onset in s.
    pub push_start_s: f64,
    /// Recovery onset (end of the push) in s.
    pub recovery_start_s: f64,
    /// End of the cycle in s (next push onset); `None` for a final cycle with no following push.
    pub end_s: Option<f64>,
    /// Push peak: for [`detect_cycles`] the largest finite sample of the push (signal unit); other
    /// producers say what they put here.
    pub peak: f64,
}

impl Cycle {
    /// Push duration in s.
    pub fn push_s(&self) -> f64 {
        self.recovery_start_s - self.push_start_s
    }
    /// Cycle duration in s (None without an end).
    pub fn cycle_s(&self) -> Option<f64> {
        self.end_s.map(|e| e - self.push_start_s)
    }
}

fn within(v: f64, min: Option<f64>, max: Option<f64>) -> bool {
    min.is_none_or(|m| v >= m) && max.is_none_or(|m| v <= m)
}

/// Detects push/recovery cycles in `signal` sampled at `rate_hz` (Hz), whose first sample is at
/// `start_s` (s), with the rule `rule` (see the module docs for the exact semantics). Returns the
/// kept cycles in time order; an empty list when `rate_hz` is not a positive finite number or
/// nothing is found. Work is linear in the signal length.
pub fn detect_cycles(signal: &[f64], rate_hz: f64, start_s: f64, rule: &CycleRule) -> Vec<Cycle> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Vec::new();
    }
    // Alternating transitions: push onsets at even positions, recovery onsets at odd positions.
    let mut onsets: Vec<usize> = Vec::new();
    let mut waiting_for_push = true;
    for (i, &v) in signal.iter().enumerate() {
        if waiting_for_push && v >= rule.push_threshold {
            waiting_for_push = false;
            onsets.push(i);
        } else if !waiting_for_push && v <= rule.recovery_threshold {
            waiting_for_push = true;
            onsets.push(i);
        }
    }
    // A push that starts on the first sample was already under way: drop it with its recovery.
    let first = if onsets.first() == Some(&0) { 2 } else { 0 };
    let onsets = onsets.get(first..).unwrap_or(&[]);
    let time = |i: usize| start_s + i as f64 / rate_hz;

    let mut out = Vec::new();
    let mut j = 0;
    while let (Some(&p), Some(&r)) = (onsets.get(j), onsets.get(j + 1)) {
        let next = onsets.get(j + 2).copied();
        j += 2;
        let push_s = (r - p) as f64 / rate_hz;
        let recovery_s = next.map_or(f64::INFINITY, |n| (n - r) as f64 / rate_hz);
        let peak = signal.get(p..=r).unwrap_or(&[]).iter().copied().filter(|v| !v.is_nan()).fold(f64::NAN, f64::max);
        if push_s >= rule.min_push_s
            && within(push_s, None, rule.max_push_s)
            && recovery_s >= rule.min_recovery_s
            && within(recovery_s, None, rule.max_recovery_s)
            && within(peak, rule.min_push_peak, rule.max_push_peak)
        {
            out.push(Cycle { push_start_s: time(p), recovery_start_s: time(r), end_s: next.map(time), peak });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::{ReadOptions, read_path};
    use crate::series::Samples;
    use std::path::Path;

    fn rule(push: f64, rec: f64) -> CycleRule {
        CycleRule {
            push_threshold: push,
            recovery_threshold: rec,
            min_push_s: 0.0,
            min_recovery_s: 0.0,
            max_push_s: None,
            max_recovery_s: None,
            min_push_peak: None,
            max_push_peak: None,
        }
    }

    #[test]
    fn hysteresis_and_onset_indices() {
        // 10 Hz. Push starts at index 2 (>= 10), recovery at 6 (<= 5; 7 at index 5 is inside the band),
        // next push at 9.
        let s = [0.0, 4.0, 10.0, 20.0, 8.0, 7.0, 5.0, 9.0, 2.0, 12.0, 30.0, 1.0];
        let c = detect_cycles(&s, 10.0, 1.0, &rule(10.0, 5.0));
        assert_eq!(c.len(), 2);
        assert!((c[0].push_start_s - 1.2).abs() < 1e-12);
        assert!((c[0].recovery_start_s - 1.6).abs() < 1e-12);
        assert!((c[0].end_s.unwrap() - 1.9).abs() < 1e-12);
        assert_eq!(c[0].peak, 20.0);
        // The last one has no following push.
        assert!((c[1].push_start_s - 1.9).abs() < 1e-12);
        assert!((c[1].recovery_start_s - 2.1).abs() < 1e-12);
        assert_eq!(c[1].end_s, None);
        assert_eq!(c[1].peak, 30.0);
    }

    #[test]
    fn push_on_first_sample_is_dropped_and_nan_never_crosses() {
        let nan = f64::NAN;
        let s = [20.0, 3.0, nan, 15.0, nan, 2.0, 11.0, 0.0];
        let c = detect_cycles(&s, 1.0, 0.0, &rule(10.0, 5.0));
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].push_start_s, c[0].recovery_start_s, c[0].end_s), (3.0, 5.0, Some(6.0)));
        assert_eq!(c[0].peak, 15.0);
        assert_eq!((c[1].push_start_s, c[1].recovery_start_s, c[1].end_s), (6.0, 7.0, None));
        assert!(detect_cycles(&[nan; 5], 1.0, 0.0, &rule(10.0, 5.0)).is_empty());
        assert!(detect_cycles(&s, 0.0, 0.0, &rule(10.0, 5.0)).is_empty());
        assert!(detect_cycles(&s, f64::NAN, 0.0, &rule(10.0, 5.0)).is_empty());
    }

    #[test]
    fn rejected_cycle_still_ends_the_previous_one() {
        // Big push, then a small push (peak 12) rejected by the peak rule, then a big push.
        let s = [0.0, 50.0, 50.0, 0.0, 0.0, 12.0, 0.0, 0.0, 60.0, 0.0];
        let mut r = rule(10.0, 5.0);
        r.min_push_peak = Some(45.0);
        let c = detect_cycles(&s, 1.0, 0.0, &r);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].end_s, Some(5.0));
        assert_eq!(c[1].push_start_s, 8.0);
        // Duration rules, inclusive bounds.
        r.min_push_peak = None;
        r.min_push_s = 2.0;
        r.max_recovery_s = Some(2.0);
        let c = detect_cycles(&s, 1.0, 0.0, &r);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].push_start_s, 1.0);
    }

    fn ktk_total_force() -> Option<Vec<f64>> {
        let p = format!("{}/../shared/data/kineticstoolkit/timeseries_example.csv", env!("CARGO_MANIFEST_DIR"));
        let p = Path::new(&p);
        if !p.exists() {
            eprintln!("skipped: {} not found", p.display());
            return None;
        }
        let rec = read_path(p, &ReadOptions::default()).expect("read timeseries_example.csv");
        let ts = rec.stream("kinetics").expect("kinetics stream");
        let Samples::Point(f) = &ts.channel("force").expect("force").samples else { panic!("force is not a point") };
        assert_eq!(ts.rate_hz, 240.0);
        Some(f.iter().take(5000).map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).collect())
    }

    #[test]
    fn kinetics_toolkit_wheelchair_example() {
        let Some(f) = ktk_total_force() else { return };
        let c = detect_cycles(&f, 240.0, 0.0, &CycleRule::KTK_TUTORIAL);
        for cy in &c {
            eprintln!("{cy:?}");
        }
        // Published: 5 cycles; hand-marked events of the Kinetics Toolkit documentation.
        assert_eq!(c.len(), 5);
        let push = [8.56, 10.50, 11.78, 13.39, 14.86];
        let rec = [9.93, 11.12, 12.33, 13.88, 15.30];
        for (k, cy) in c.iter().enumerate() {
            assert!((cy.push_start_s - push[k]).abs() <= 0.03, "push {k}: {}", cy.push_start_s);
            assert!((cy.recovery_start_s - rec[k]).abs() <= 0.03, "recovery {k}: {}", cy.recovery_start_s);
            assert!(cy.peak >= 45.0);
            if k < 4 {
                assert_eq!(cy.end_s, Some(c[k + 1].push_start_s));
            }
        }
        // The 5th cycle ends at a small rejected push at 15.542 s (README).
        let end = c[4].end_s.expect("5th cycle has an end");
        assert!((end - 15.542).abs() < 0.005, "5th end {end}");
    }
}
