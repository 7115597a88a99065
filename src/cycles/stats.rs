//! Per-cycle statistics (timing, push angle, force and moment during the push), their mean ± SD,
//! and time-normalised cycle curves, as [`crate::tables::Table`]s.
//!
//! Signals are slices on one uniform time base (`start_s + i / rate_hz`); values at event times
//! are linear interpolations between the neighbouring samples; "during the push" means the samples
//! with push onset <= t <= recovery onset. NaN samples are skipped by peaks and means (the cycles
//! stage drops cycles touching a gap before it gets here).

use super::detect::Cycle;
use crate::tables::{Table, TableError, mean_sd};

/// The signals a cycle's statistics are taken from; any may be absent (the statistic is NaN).
#[derive(Debug, Clone, Copy)]
pub struct CycleSignals<'a> {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Time of sample 0, s.
    pub start_s: f64,
    /// Lever angle or wheel angle, rad (push angle = |angle change| over the push).
    pub angle_rad: Option<&'a [f64]>,
    /// Tangential (propulsive) force on the handle or handrim, N.
    pub tangential_n: Option<&'a [f64]>,
    /// Magnitude of the total force, N.
    pub total_force_n: Option<&'a [f64]>,
    /// Moment, N·m (lever: sensor Mz about the sensor origin; handrim: propulsive Mz).
    pub moment_nm: Option<&'a [f64]>,
}

/// Statistics of one complete cycle. Times in s, angles in rad, forces in N, moments in N·m,
/// percentages of the cycle time, cadence in cycles per minute.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleStats {
    pub index: usize,
    pub push_onset_s: f64,
    pub recovery_onset_s: f64,
    pub end_s: f64,
    pub cycle_time_s: f64,
    pub push_time_s: f64,
    pub push_percent: f64,
    pub recovery_time_s: f64,
    pub recovery_percent: f64,
    pub push_angle_rad: f64,
    pub peak_tangential_force_n: f64,
    pub mean_tangential_force_n: f64,
    pub peak_total_force_n: f64,
    pub mean_total_force_n: f64,
    pub peak_moment_nm: f64,
    pub mean_moment_nm: f64,
    pub cadence_cpm: f64,
}

/// Names (with units) of the numeric statistics, in [`CycleStats::values`] order.
pub const METRICS: [&str; 15] = [
    "cycle_time_s",
    "push_time_s",
    "push_percent",
    "recovery_time_s",
    "recovery_percent",
    "push_angle_rad",
    "peak_tangential_force_n",
    "mean_tangential_force_n",
    "peak_total_force_n",
    "mean_total_force_n",
    "peak_moment_nm",
    "mean_moment_nm",
    "cadence_cpm",
    "push_onset_s",
    "recovery_onset_s",
];

/// How many leading [`METRICS`] are summarised by mean ± SD (the event times are not).
pub const SUMMARISED: usize = 13;

impl CycleStats {
    /// The values in [`METRICS`] order.
    pub fn values(&self) -> [f64; 15] {
        [
            self.cycle_time_s,
            self.push_time_s,
            self.push_percent,
            self.recovery_time_s,
            self.recovery_percent,
            self.push_angle_rad,
            self.peak_tangential_force_n,
            self.mean_tangential_force_n,
            self.peak_total_force_n,
            self.mean_total_force_n,
            self.peak_moment_nm,
            self.mean_moment_nm,
            self.cadence_cpm,
            self.push_onset_s,
            self.recovery_onset_s,
        ]
    }
}

/// Linear interpolation of `x` at time `t_s` (s); NaN outside the samples or next to a NaN.
pub fn value_at(x: &[f64], rate_hz: f64, start_s: f64, t_s: f64) -> f64 {
    let u = (t_s - start_s) * rate_hz;
    if !u.is_finite() || u < -1e-9 || x.is_empty() || u > (x.len() - 1) as f64 + 1e-9 {
        return f64::NAN;
    }
    let u = u.clamp(0.0, (x.len() - 1) as f64);
    let i = u.floor() as usize;
    let f = u - i as f64;
    let a = x.get(i).copied().unwrap_or(f64::NAN);
    if f <= 0.0 { a } else { a + f * (x.get(i + 1).copied().unwrap_or(f64::NAN) - a) }
}

/// Samples of `x` with `t0_s <= t <= t1_s`.
fn window(x: &[f64], rate_hz: f64, start_s: f64, t0_s: f64, t1_s: f64) -> &[f64] {
    let lo = ((t0_s - start_s) * rate_hz - 1e-9).ceil().max(0.0);
    let hi = ((t1_s - start_s) * rate_hz + 1e-9).floor();
    if !(lo.is_finite() && hi.is_finite()) || hi < lo {
        return &[];
    }
    let (lo, hi) = (lo as usize, (hi as usize).saturating_add(1).min(x.len()));
    x.get(lo..hi).unwrap_or(&[])
}

fn peak_mean(x: Option<&[f64]>, s: &CycleSignals, t0: f64, t1: f64) -> (f64, f64) {
    let Some(x) = x else { return (f64::NAN, f64::NAN) };
    let w: Vec<f64> = window(x, s.rate_hz, s.start_s, t0, t1).iter().copied().filter(|v| v.is_finite()).collect();
    if w.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    (w.iter().copied().fold(f64::NEG_INFINITY, f64::max), w.iter().sum::<f64>() / w.len() as f64)
}

/// Statistics of cycle number `index` (0-based); None when the cycle has no end.
pub fn cycle_stats(index: usize, c: &Cycle, s: &CycleSignals) -> Option<CycleStats> {
    let end = c.end_s?;
    let (t0, tr) = (c.push_start_s, c.recovery_start_s);
    let cycle = end - t0;
    let push = tr - t0;
    let rec = end - tr;
    let push_angle = s
        .angle_rad
        .map_or(f64::NAN, |a| (value_at(a, s.rate_hz, s.start_s, tr) - value_at(a, s.rate_hz, s.start_s, t0)).abs());
    let (pt, mt) = peak_mean(s.tangential_n, s, t0, tr);
    let (pf, mf) = peak_mean(s.total_force_n, s, t0, tr);
    let (pm, mm) = peak_mean(s.moment_nm, s, t0, tr);
    Some(CycleStats {
        index,
        push_onset_s: t0,
        recovery_onset_s: tr,
        end_s: end,
        cycle_time_s: cycle,
        push_time_s: push,
        push_percent: 100.0 * push / cycle,
        recovery_time_s: rec,
        recovery_percent: 100.0 * rec / cycle,
        push_angle_rad: push_angle,
        peak_tangential_force_n: pt,
        mean_tangential_force_n: mt,
        peak_total_force_n: pf,
        mean_total_force_n: mf,
        peak_moment_nm: pm,
        mean_moment_nm: mm,
        cadence_cpm: 60.0 / cycle,
    })
}

/// One row per cycle: `index`, `push_onset_s`, `recovery_onset_s`, `end_s`, then the
/// [`METRICS`] up to the cadence.
pub fn cycles_table(title: &str, rows: &[CycleStats]) -> Result<Table, TableError> {
    let mut t = Table::new(title);
    t.add_int("index", rows.iter().map(|r| r.index as i64).collect())?;
    t.add_float("push_onset_s", rows.iter().map(|r| r.push_onset_s).collect())?;
    t.add_float("recovery_onset_s", rows.iter().map(|r| r.recovery_onset_s).collect())?;
    t.add_float("end_s", rows.iter().map(|r| r.end_s).collect())?;
    for (k, name) in METRICS.iter().enumerate().take(SUMMARISED) {
        t.add_float(name, rows.iter().map(|r| r.values()[k]).collect())?;
    }
    Ok(t)
}

/// A group of cycles summarised in one row of [`stats_table`].
#[derive(Debug, Clone)]
pub struct StatsGroup<'a> {
    /// Row label (trial name, or `all`).
    pub label: String,
    pub cycles: &'a [CycleStats],
    /// Cycles dropped at a trial edge / at a gap.
    pub dropped_edge: usize,
    pub dropped_gap: usize,
}

/// One row per group: `trial`, `n_cycles`, `dropped_edge`, `dropped_gap`, then
/// `mean_<metric>` and `sd_<metric>` (sample SD) for the first [`SUMMARISED`] metrics.
pub fn stats_table(title: &str, groups: &[StatsGroup]) -> Result<Table, TableError> {
    let mut t = Table::new(title);
    t.add_text("trial", groups.iter().map(|g| g.label.clone()).collect())?;
    t.add_int("n_cycles", groups.iter().map(|g| g.cycles.len() as i64).collect())?;
    t.add_int("dropped_edge", groups.iter().map(|g| g.dropped_edge as i64).collect())?;
    t.add_int("dropped_gap", groups.iter().map(|g| g.dropped_gap as i64).collect())?;
    for (k, name) in METRICS.iter().enumerate().take(SUMMARISED) {
        let ms: Vec<(f64, f64)> =
            groups.iter().map(|g| mean_sd(&g.cycles.iter().map(|c| c.values()[k]).collect::<Vec<_>>())).collect();
        t.add_float(&format!("mean_{name}"), ms.iter().map(|m| m.0).collect())?;
        t.add_float(&format!("sd_{name}"), ms.iter().map(|m| m.1).collect())?;
    }
    Ok(t)
}

/// `x` between `t0_s` and `t1_s` (s) on `n_points` points at `k / (n_points − 1)` of the span,
/// both ends included (0 % .. 100 %), by linear interpolation; NaN where a point falls outside
/// the samples or next to a NaN. Empty for `n_points` 0; the start value alone for 1.
pub fn normalise_inclusive(x: &[f64], rate_hz: f64, start_s: f64, t0_s: f64, t1_s: f64, n_points: usize) -> Vec<f64> {
    let d = n_points.saturating_sub(1).max(1) as f64;
    (0..n_points).map(|k| value_at(x, rate_hz, start_s, t0_s + (t1_s - t0_s) * k as f64 / d)).collect()
}

/// Time-normalised curves of the named signals (unit in the name), one row per cycle and point:
/// `cycle` (index), `percent` (0 .. 100, `n_points` points, both ends included) and one column per
/// signal. Rows only for cycles with an end.
pub fn curves_table(
    title: &str,
    cycles: &[(usize, Cycle)],
    signals: &[(&str, &[f64])],
    rate_hz: f64,
    start_s: f64,
    n_points: usize,
) -> Result<Table, TableError> {
    let done: Vec<(usize, f64, f64)> =
        cycles.iter().filter_map(|(i, c)| c.end_s.map(|e| (*i, c.push_start_s, e))).collect();
    let d = n_points.saturating_sub(1).max(1) as f64;
    let mut t = Table::new(title);
    t.add_int("cycle", done.iter().flat_map(|c| std::iter::repeat_n(c.0 as i64, n_points)).collect())?;
    t.add_float("percent", done.iter().flat_map(|_| (0..n_points).map(|k| 100.0 * k as f64 / d)).collect())?;
    for (name, x) in signals {
        let v: Vec<f64> =
            done.iter().flat_map(|c| normalise_inclusive(x, rate_hz, start_s, c.1, c.2, n_points)).collect();
        t.add_float(name, v)?;
    }
    Ok(t)
}

/// Group cycle statistics: per metric of [`METRICS`] (the first [`SUMMARISED`]; the metric name
/// carries the unit, e.g. `cycle_time_s`) the mean ± SD over the subjects' means (each subject's
/// stats table's `all` row), `n_subjects` (with a finite value), the paper's value where it gives
/// one ([`crate::paper::CYCLE`]) and one column per subject. `subjects`: (subject, stats table).
pub fn group_cycle_stats(subjects: &[(String, Table)]) -> Result<Table, super::CyclesError> {
    let mut per_subject: Vec<Vec<f64>> = Vec::new();
    for (sid, t) in subjects {
        let row = t
            .texts("trial")
            .and_then(|v| v.iter().position(|x| x == "all"))
            .ok_or_else(|| super::CyclesError::NoAllRow(sid.clone()))?;
        per_subject.push(
            METRICS
                .iter()
                .take(SUMMARISED)
                .map(|m| t.floats(&format!("mean_{m}")).and_then(|v| v.get(row).copied()).unwrap_or(f64::NAN))
                .collect(),
        );
    }
    let metrics: Vec<&str> = METRICS.iter().take(SUMMARISED).copied().collect();
    let ms: Vec<(usize, (f64, f64))> = (0..metrics.len())
        .map(|k| {
            let v: Vec<f64> = per_subject.iter().map(|s| s[k]).collect();
            (v.iter().filter(|x| x.is_finite()).count(), mean_sd(&v))
        })
        .collect();
    let mut t = Table::new("Cycle statistics: mean ± SD over subjects' means (units in the metric names)");
    t.add_text("metric", metrics.iter().map(|m| m.to_string()).collect())?;
    t.add_int("n_subjects", ms.iter().map(|m| m.0 as i64).collect())?;
    t.add_float("mean", ms.iter().map(|m| m.1.0).collect())?;
    t.add_float("sd", ms.iter().map(|m| m.1.1).collect())?;
    t.add_float("paper", metrics.iter().map(|m| crate::paper::cycle_value(m).unwrap_or(f64::NAN)).collect())?;
    for ((sid, _), vals) in subjects.iter().zip(&per_subject) {
        t.add_float(sid, vals.clone())?;
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_cycle_by_hand() {
        // 10 Hz from 1.0 s: angle = 0.1 t rad, force = 10 t N, moment = -t N·m.
        let t: Vec<f64> = (0..40).map(|i| 1.0 + i as f64 / 10.0).collect();
        let a: Vec<f64> = t.iter().map(|x| 0.1 * x).collect();
        let f: Vec<f64> = t.iter().map(|x| 10.0 * x).collect();
        let m: Vec<f64> = t.iter().map(|x| -x).collect();
        let s = CycleSignals {
            rate_hz: 10.0,
            start_s: 1.0,
            angle_rad: Some(&a),
            tangential_n: Some(&f),
            total_force_n: None,
            moment_nm: Some(&m),
        };
        let c = Cycle { push_start_s: 1.25, recovery_start_s: 1.65, end_s: Some(2.25), peak: 0.0 };
        let r = cycle_stats(3, &c, &s).unwrap();
        assert!((r.cycle_time_s - 1.0).abs() < 1e-12 && (r.push_time_s - 0.4).abs() < 1e-12);
        assert!((r.push_percent - 40.0).abs() < 1e-9 && (r.recovery_percent - 60.0).abs() < 1e-9);
        assert!((r.cadence_cpm - 60.0).abs() < 1e-9);
        assert!((r.push_angle_rad - 0.04).abs() < 1e-12);
        // Push samples at 1.3, 1.4, 1.5, 1.6 s.
        assert!((r.peak_tangential_force_n - 16.0).abs() < 1e-9 && (r.mean_tangential_force_n - 14.5).abs() < 1e-9);
        assert!((r.peak_moment_nm + 1.3).abs() < 1e-9 && (r.mean_moment_nm + 1.45).abs() < 1e-9);
        assert!(r.peak_total_force_n.is_nan());
        assert!(cycle_stats(0, &Cycle { end_s: None, ..c }, &s).is_none());
        let tab = cycles_table("c", &[r]).unwrap();
        assert_eq!(&tab.names()[..5], &["index", "push_onset_s", "recovery_onset_s", "end_s", "cycle_time_s"]);
        let st =
            stats_table("s", &[StatsGroup { label: "all".into(), cycles: &[r, r], dropped_edge: 1, dropped_gap: 0 }])
                .unwrap();
        assert_eq!(st.floats("mean_cycle_time_s").unwrap(), vec![1.0]);
        assert_eq!(st.floats("sd_cycle_time_s").unwrap(), vec![0.0]);
        assert_eq!(st.floats("dropped_edge").unwrap(), vec![1.0]);
    }

    #[test]
    fn curves_include_both_ends() {
        let x: Vec<f64> = (0..100).map(|i| i as f64).collect(); // value = sample index, 100 Hz from 0 s
        let c = Cycle { push_start_s: 0.1, recovery_start_s: 0.3, end_s: Some(0.6), peak: 0.0 };
        let v = normalise_inclusive(&x, 100.0, 0.0, 0.1, 0.6, 11);
        assert_eq!(v.len(), 11);
        assert!((v[0] - 10.0).abs() < 1e-9 && (v[10] - 60.0).abs() < 1e-9 && (v[5] - 35.0).abs() < 1e-9);
        let open = Cycle { end_s: None, ..c };
        let t = curves_table("k", &[(0, c), (1, open)], &[("x_n", &x)], 100.0, 0.0, 101).unwrap();
        assert_eq!(t.n_rows(), 101);
        let p = t.floats("percent").unwrap();
        assert_eq!((p[0], p[100]), (0.0, 100.0));
        assert!(value_at(&x, 100.0, 0.0, 1.2).is_nan() && value_at(&x, 100.0, 0.0, -0.1).is_nan());
    }

    #[test]
    fn cycle_stats_over_subject_means() {
        let mk = |ct: f64| {
            let mut t = Table::new("s");
            t.add_text("trial", vec!["p".into(), "all".into()]).unwrap();
            t.add_float("mean_cycle_time_s", vec![99.0, ct]).unwrap();
            t
        };
        let t = group_cycle_stats(&[("A".into(), mk(0.8)), ("B".into(), mk(1.0))]).unwrap();
        assert_eq!(t.texts("metric").unwrap()[0], "cycle_time_s");
        assert!((t.floats("mean").unwrap()[0] - 0.9).abs() < 1e-12);
        assert_eq!(t.floats("paper").unwrap()[0], 0.9);
        assert_eq!(t.floats("A").unwrap()[0], 0.8);
        assert_eq!(t.floats("n_subjects").unwrap()[1], 0.0); // push_time_s absent
    }
}
