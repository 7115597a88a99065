//! Per-cycle measures of a motion (measured or simulated) and the comparison rows; see the
//! module docs of [`super`].

use super::ValidationError;
use crate::cycles::lever::{LeverRule, lever_cycles};
use crate::cycles::stats::normalise_inclusive;
use crate::series::{Samples, TimeSeries};
use crate::signal::window::range_over;
use crate::tables::{Table, mean_sd};
use crate::types::Side;

/// Metadata key of a simulated trajectory holding its lever length (m): the optimize stage
/// writes it into its best motion, [`lever_length`] reads it.
pub const LEVER_LENGTH_META: &str = "optimize.lever_length_m";

/// A uniformly sampled signal: `values` at `rate_hz` (Hz) from `start_s` (s).
#[derive(Debug, Clone, Copy)]
pub struct Signal<'a> {
    pub values: &'a [f64],
    pub rate_hz: f64,
    pub start_s: f64,
}

/// One complete cycle, s: push onset, recovery onset, end (= next push onset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub push_onset_s: f64,
    pub recovery_onset_s: f64,
    pub end_s: f64,
}

impl Window {
    /// Cycle time, s.
    pub fn cycle_time_s(&self) -> f64 {
        self.end_s - self.push_onset_s
    }
    /// Push time as a share of the cycle time, %.
    pub fn push_percent(&self) -> f64 {
        100.0 * (self.recovery_onset_s - self.push_onset_s) / self.cycle_time_s()
    }
}

/// Per-cycle measures of one motion (measured or simulated), SI units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Motion {
    /// The complete cycles.
    pub windows: Vec<Window>,
    /// Lever angle (min, max) per cycle, rad.
    pub lever_range: Vec<(f64, f64)>,
    /// Lever angle per cycle on the curve points (0..100 %, both ends), rad.
    pub lever_curves: Vec<Vec<f64>>,
    /// Per joint (name without `q.`), (min, max) angle per cycle, rad.
    pub angles: Vec<(String, Vec<(f64, f64)>)>,
    /// Per joint (name without `tau.`), (min, max) torque per cycle, N·m.
    pub torques: Vec<(String, Vec<(f64, f64)>)>,
}

fn merge_joints(into: &mut Vec<(String, Vec<(f64, f64)>)>, from: Vec<(String, Vec<(f64, f64)>)>) {
    for (j, v) in from {
        match into.iter_mut().find(|(k, _)| *k == j) {
            Some((_, w)) => w.extend(v),
            None => into.push((j, v)),
        }
    }
}

impl Motion {
    /// Appends another trial's cycles (joints merged by name).
    pub fn append(&mut self, other: Motion) {
        self.windows.extend(other.windows);
        self.lever_range.extend(other.lever_range);
        self.lever_curves.extend(other.lever_curves);
        merge_joints(&mut self.angles, other.angles);
        merge_joints(&mut self.torques, other.torques);
    }
}

/// The cycle windows of a cycles table (`push_onset_s`, `recovery_onset_s`, `end_s`: a
/// `<trial>.cycles` table of the cycles stage).
pub fn windows_from_table(t: &Table) -> Result<Vec<Window>, ValidationError> {
    let col = |n: &'static str| t.floats(n).ok_or(ValidationError::NoColumn(n));
    let (on, rec, end) = (col("push_onset_s")?, col("recovery_onset_s")?, col("end_s")?);
    Ok(on
        .iter()
        .zip(&rec)
        .zip(&end)
        .map(|((a, b), c)| Window { push_onset_s: *a, recovery_onset_s: *b, end_s: *c })
        .collect())
}

/// Per-cycle measures over `windows`: lever min/max ([`range_over`], the samples with
/// onset <= t <= end), lever curves (`curves` when given, one per window, else
/// [`normalise_inclusive`] of `lever` on `n_points`), joint angle and torque min/max.
pub fn measure(
    windows: &[Window],
    lever: Signal,
    curves: Option<Vec<Vec<f64>>>,
    angles: &[(String, Signal)],
    torques: &[(String, Signal)],
    n_points: usize,
) -> Motion {
    let range = |s: &Signal, w: &Window| range_over(s.values, s.rate_hz, s.start_s, w.push_onset_s, w.end_s);
    let joints = |list: &[(String, Signal)]| -> Vec<(String, Vec<(f64, f64)>)> {
        list.iter().map(|(j, s)| (j.clone(), windows.iter().map(|w| range(s, w)).collect())).collect()
    };
    let lever_curves = match curves {
        Some(c) if c.len() == windows.len() => c,
        _ => windows
            .iter()
            .map(|w| normalise_inclusive(lever.values, lever.rate_hz, lever.start_s, w.push_onset_s, w.end_s, n_points))
            .collect(),
    };
    Motion {
        windows: windows.to_vec(),
        lever_range: windows.iter().map(|w| range(&lever, w)).collect(),
        lever_curves,
        angles: joints(angles),
        torques: joints(torques),
    }
}

/// The simulated cycles of a trajectory and what was dropped.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SimCycles {
    /// Complete cycles after the start-up.
    pub windows: Vec<Window>,
    /// Pushes the lever rule found (complete or not).
    pub found: usize,
    /// Complete cycles dropped as the start-up (push before `skip_initial_s`).
    pub dropped_startup: usize,
    /// Cycles without an end or starting at the first sample, plus the rule's edge/gap drops.
    pub dropped_edge: usize,
}

/// Whether every sample from the one at or before `t0_s` to the one at or after `t1_s` is finite.
fn span_finite(s: &Signal, t0_s: f64, t1_s: f64) -> bool {
    let u0 = ((t0_s - s.start_s) * s.rate_hz + 1e-9).floor();
    let u1 = ((t1_s - s.start_s) * s.rate_hz - 1e-9).ceil();
    if !(u0.is_finite() && u1.is_finite()) || u0 < 0.0 || u1 < u0 {
        return false;
    }
    s.values.get(u0 as usize..=u1 as usize).is_some_and(|w| w.iter().all(|v| v.is_finite()))
}

/// Cycles of a lever trace by the lever rule: `angle` (rad) and the tangential handle force
/// `tangential_n` (N, positive driving), on one clock. Complete cycles whose push starts earlier
/// than `skip_initial_s` (s) after the first sample are dropped as the start-up.
pub fn lever_windows(angle: Signal, tangential_n: &[f64], rule: &LeverRule, skip_initial_s: f64) -> SimCycles {
    let found = lever_cycles(angle.values, tangential_n, angle.rate_hz, angle.start_s, rule);
    let mut out = SimCycles {
        found: found.cycles.len(),
        dropped_edge: found.dropped_edge + found.dropped_gap,
        ..Default::default()
    };
    for c in &found.cycles {
        let Some(end) = c.end_s else {
            out.dropped_edge += 1;
            continue;
        };
        if c.push_start_s <= angle.start_s + 0.5 / angle.rate_hz || !span_finite(&angle, c.push_start_s, end) {
            out.dropped_edge += 1;
            continue;
        }
        if c.push_start_s < angle.start_s + skip_initial_s {
            out.dropped_startup += 1;
            continue;
        }
        out.windows.push(Window { push_onset_s: c.push_start_s, recovery_onset_s: c.recovery_start_s, end_s: end });
    }
    out
}

/// Scalar channels `<prefix><joint>` of a series as (joint, signal).
pub fn prefixed<'a>(ts: &'a TimeSeries, prefix: &str) -> Vec<(String, Signal<'a>)> {
    ts.channels
        .iter()
        .filter_map(|c| match (&c.samples, c.name.strip_prefix(prefix)) {
            (Samples::Scalar(v), Some(j)) => {
                Some((j.to_string(), Signal { values: v.as_slice(), rate_hz: ts.rate_hz, start_s: ts.start_s }))
            }
            _ => None,
        })
        .collect()
}

/// The simulated lever length (m): the trajectory's [`LEVER_LENGTH_META`], else `fallback_m`.
/// Returns the length and its source; an unreadable or implausible value is an error.
pub fn lever_length(ts: &TimeSeries, fallback_m: f64) -> Result<(f64, &'static str), ValidationError> {
    match ts.meta.get(LEVER_LENGTH_META) {
        None => Ok((fallback_m, "subject.handle_distance_m")),
        Some(s) => match s.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 && v <= 2.0 => Ok((v, LEVER_LENGTH_META)),
            _ => Err(ValidationError::LeverLengthMeta(s.clone())),
        },
    }
}

/// The simulated motion: cycles by the lever rule on `lever_angle_<side>` and `clutch_torque_<side>
/// / lever_length_m`, then [`measure`] with every `q.<joint>` and `tau.<joint>`.
pub fn simulated_motion(
    ts: &TimeSeries,
    side: Side,
    lever_length_m: f64,
    rule: &LeverRule,
    skip_initial_s: f64,
    n_points: usize,
) -> Result<(Motion, SimCycles), ValidationError> {
    let (an, cn) = (format!("lever_angle_{}", side.letter()), format!("clutch_torque_{}", side.letter()));
    let angle = ts.scalar(&an).ok_or(ValidationError::NoChannel(an))?;
    let torque = ts.scalar(&cn).ok_or(ValidationError::NoChannel(cn))?;
    if !(lever_length_m.is_finite() && lever_length_m > 0.0) {
        return Err(ValidationError::LeverLength(lever_length_m));
    }
    let force: Vec<f64> = torque.iter().map(|t| t / lever_length_m).collect();
    let lever = Signal { values: angle, rate_hz: ts.rate_hz, start_s: ts.start_s };
    let sc = lever_windows(lever, &force, rule, skip_initial_s);
    let m = measure(&sc.windows, lever, None, &prefixed(ts, "q."), &prefixed(ts, "tau."), n_points);
    Ok((m, sc))
}

/// One joint's measured torque envelope, N·m (a row of the envelopes summary).
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeStat {
    pub joint: String,
    pub mean_min_nm: f64,
    pub sd_min_nm: f64,
    pub mean_max_nm: f64,
    pub sd_max_nm: f64,
}

/// The rows of an envelopes summary table (missing columns give NaN).
pub fn envelope_stats(t: &Table) -> Vec<EnvelopeStat> {
    let names = t.texts("joint").unwrap_or(&[]);
    let col = |c: &str| t.floats(c).unwrap_or_default();
    let (a, b, c, d) = (col("mean_tau_min_nm"), col("sd_tau_min_nm"), col("mean_tau_max_nm"), col("sd_tau_max_nm"));
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    names
        .iter()
        .enumerate()
        .map(|(i, j)| EnvelopeStat {
            joint: j.clone(),
            mean_min_nm: at(&a, i),
            sd_min_nm: at(&b, i),
            mean_max_nm: at(&c, i),
            sd_max_nm: at(&d, i),
        })
        .collect()
}

/// Shape agreement of two curves over 0..100 % of the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeMetrics {
    /// Root mean square of a − b (units of the curves).
    pub rmse: f64,
    /// The same after removing each curve's own mean.
    pub rmse_centred: f64,
    /// Pearson correlation (dimensionless; the same for centred curves).
    pub correlation: f64,
}

/// [`ShapeMetrics`] of curves `a` and `b` sampled at `percent` (increasing), means taken as
/// trapezoidal integrals over `percent` divided by its span. All NaN when the lengths differ,
/// there are fewer than 2 points, a value is not finite or `percent` does not increase; the
/// correlation is NaN when a curve is constant.
pub fn shape_metrics(percent: &[f64], a: &[f64], b: &[f64]) -> ShapeMetrics {
    let nan = ShapeMetrics { rmse: f64::NAN, rmse_centred: f64::NAN, correlation: f64::NAN };
    let n = percent.len();
    if n < 2 || a.len() != n || b.len() != n || a.iter().chain(b).chain(percent).any(|v| !v.is_finite()) {
        return nan;
    }
    if percent.windows(2).any(|w| w[1] <= w[0]) {
        return nan;
    }
    // Trapezoid weights.
    let w: Vec<f64> = (0..n)
        .map(|k| {
            let left = if k > 0 { percent[k] - percent[k - 1] } else { 0.0 };
            let right = if k + 1 < n { percent[k + 1] - percent[k] } else { 0.0 };
            0.5 * (left + right)
        })
        .collect();
    let sw: f64 = w.iter().sum();
    let mean = |f: &dyn Fn(usize) -> f64| (0..n).map(|k| w[k] * f(k)).sum::<f64>() / sw;
    let (ma, mb) = (mean(&|k| a[k]), mean(&|k| b[k]));
    let rmse = mean(&|k| (a[k] - b[k]).powi(2)).sqrt();
    let rmse_centred = mean(&|k| ((a[k] - ma) - (b[k] - mb)).powi(2)).sqrt();
    let cov = mean(&|k| (a[k] - ma) * (b[k] - mb));
    let (va, vb) = (mean(&|k| (a[k] - ma).powi(2)), mean(&|k| (b[k] - mb).powi(2)));
    let correlation = if va > 0.0 && vb > 0.0 { (cov / (va * vb).sqrt()).clamp(-1.0, 1.0) } else { f64::NAN };
    ShapeMetrics { rmse, rmse_centred, correlation }
}

/// The curve grid: `n_points` percentages 0..100, both ends included.
pub fn percent_grid(n_points: usize) -> Vec<f64> {
    let d = n_points.saturating_sub(1).max(1) as f64;
    (0..n_points).map(|k| 100.0 * k as f64 / d).collect()
}

/// Pointwise mean and SD over the curves of the same length `n_points` (the finite values at each
/// point; NaN where none).
pub fn mean_curve(curves: &[Vec<f64>], n_points: usize) -> (Vec<f64>, Vec<f64>) {
    (0..n_points)
        .map(|k| {
            let v: Vec<f64> = curves.iter().filter(|c| c.len() == n_points).filter_map(|c| c.get(k).copied()).collect();
            mean_sd(&v)
        })
        .unzip()
}

/// One comparison row; see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub metric: String,
    /// "1", "s", "%", "rad", "N·m".
    pub unit: &'static str,
    pub measured: f64,
    pub measured_sd: f64,
    pub simulated: f64,
    pub simulated_sd: f64,
    /// simulated − measured; for the shape rows the metric's value.
    pub difference: f64,
    /// tau rows: the simulated value lies within the measured envelope ± k SD.
    pub within: Option<bool>,
}

/// A comparison row of measured and simulated (mean, SD); the difference is simulated − measured.
pub(crate) fn row(metric: impl Into<String>, unit: &'static str, m: (f64, f64), s: (f64, f64)) -> Row {
    Row {
        metric: metric.into(),
        unit,
        measured: m.0,
        measured_sd: m.1,
        simulated: s.0,
        simulated_sd: s.1,
        difference: s.0 - m.0,
        within: None,
    }
}

fn shape_row(metric: &str, unit: &'static str, v: f64) -> Row {
    Row { difference: v, ..row(metric, unit, (f64::NAN, f64::NAN), (f64::NAN, f64::NAN)) }
}

fn ms(v: impl Iterator<Item = f64>) -> (f64, f64) {
    mean_sd(&v.collect::<Vec<f64>>())
}

/// Joint names of both lists, first-seen order.
fn union<'a>(a: impl Iterator<Item = &'a str>, b: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for j in a.chain(b) {
        if !out.iter().any(|x| x == j) {
            out.push(j.to_string());
        }
    }
    out
}

fn joint_stats(list: &[(String, Vec<(f64, f64)>)], j: &str) -> [(f64, f64); 3] {
    match list.iter().find(|(k, _)| k == j) {
        None => [(f64::NAN, f64::NAN); 3],
        Some((_, v)) => {
            let ok = || v.iter().filter(|(a, b)| a.is_finite() && b.is_finite());
            [ms(ok().map(|p| p.0)), ms(ok().map(|p| p.1)), ms(ok().map(|p| p.1 - p.0))]
        }
    }
}

/// The comparison rows of a measured and a simulated motion (see the module docs); `envelope`
/// is the measured torque envelope, `sd_factor` the k of `within`, `n_points` the curve points.
pub fn comparison_rows(
    measured: &Motion,
    simulated: &Motion,
    envelope: &[EnvelopeStat],
    sd_factor: f64,
    n_points: usize,
) -> Vec<Row> {
    let nan2 = (f64::NAN, f64::NAN);
    let mut rows = Vec::new();
    let (nm, ns) = (measured.windows.len() as f64, simulated.windows.len() as f64);
    rows.push(row("cycles_found", "1", (nm, f64::NAN), (ns, f64::NAN)));
    for (name, unit, f) in
        [("cycle_time_s", "s", Window::cycle_time_s as fn(&Window) -> f64), ("push_percent", "%", Window::push_percent)]
    {
        rows.push(row(name, unit, ms(measured.windows.iter().map(f)), ms(simulated.windows.iter().map(f))));
    }
    let lever = |m: &Motion| {
        let ok = || m.lever_range.iter().filter(|(a, b)| a.is_finite() && b.is_finite());
        [ms(ok().map(|p| p.0)), ms(ok().map(|p| p.1)), ms(ok().map(|p| p.1 - p.0))]
    };
    let (lm, ls) = (lever(measured), lever(simulated));
    for (k, name) in ["lever_angle_min", "lever_angle_max", "lever_angle_range"].iter().enumerate() {
        rows.push(row(*name, "rad", lm[k], ls[k]));
    }
    let grid = percent_grid(n_points);
    let (cm, _) = mean_curve(&measured.lever_curves, n_points);
    let (cs, _) = mean_curve(&simulated.lever_curves, n_points);
    let sh = shape_metrics(&grid, &cm, &cs);
    rows.push(shape_row("lever_shape_rmse_rad", "rad", sh.rmse));
    rows.push(shape_row("lever_shape_rmse_centred_rad", "rad", sh.rmse_centred));
    rows.push(shape_row("lever_shape_correlation", "1", sh.correlation));
    let joints =
        union(measured.angles.iter().map(|(j, _)| j.as_str()), simulated.angles.iter().map(|(j, _)| j.as_str()));
    for j in &joints {
        let (a, b) = (joint_stats(&measured.angles, j), joint_stats(&simulated.angles, j));
        for (k, p) in ["q_min", "q_max", "q_range"].iter().enumerate() {
            rows.push(row(format!("{p}.{j}"), "rad", a[k], b[k]));
        }
    }
    let joints = union(envelope.iter().map(|e| e.joint.as_str()), simulated.torques.iter().map(|(j, _)| j.as_str()));
    let sd0 = |v: f64| if v.is_finite() { v } else { 0.0 };
    for j in &joints {
        let e = envelope.iter().find(|e| e.joint == *j);
        let (emin, emax) = e.map_or((nan2, nan2), |e| ((e.mean_min_nm, e.sd_min_nm), (e.mean_max_nm, e.sd_max_nm)));
        let s = joint_stats(&simulated.torques, j);
        let lo_ok = (s[0].0.is_finite() && emin.0.is_finite()).then(|| s[0].0 >= emin.0 - sd_factor * sd0(emin.1));
        let hi_ok = (s[1].0.is_finite() && emax.0.is_finite()).then(|| s[1].0 <= emax.0 + sd_factor * sd0(emax.1));
        rows.push(Row { within: lo_ok, ..row(format!("tau_min.{j}"), "N·m", emin, s[0]) });
        rows.push(Row { within: hi_ok, ..row(format!("tau_max.{j}"), "N·m", emax, s[1]) });
        let both = match (lo_ok, hi_ok) {
            (Some(a), Some(b)) => Some(a && b),
            _ => None,
        };
        rows.push(Row { within: both, ..row(format!("tau_range.{j}"), "N·m", (emax.0 - emin.0, f64::NAN), s[2]) });
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind};
    use crate::validation::tables::{curves_table, validation_markdown, validation_table};
    use crate::validation::tests_support::hand_tuned_motion;
    use std::f64::consts::PI;

    fn col(ts: &TimeSeries, name: &str) -> Vec<f64> {
        ts.scalar(name).unwrap().to_vec()
    }

    /// The lever rule on the simulated lever angle and clutch torque / L finds the pushes the
    /// controller made. The `phase` channel is the controller's state: it enters the push when the
    /// lever swings back past −0.17 rad, before the lever turns round at its rearmost angle (where
    /// the rule puts the push onset), and the recovery at +0.17 rad, where the lever turns round
    /// almost at once. So each detected push lies in one phase push interval: its onset at most 8
    /// samples after the phase rise and within 1 sample of that interval's rearmost lever sample,
    /// its recovery onset within 2 samples of the phase fall; the clutch engages 0 to 5 samples
    /// after the onset (once the lever's forward rate has caught up with the still rolling wheel;
    /// the force sign makes a push a push); every complete phase cycle after the start-up is
    /// detected.
    #[test]
    fn simulated_pushes_match_the_phase_channel() {
        let ts = hand_tuned_motion(1.71, 57.6, 0.375, 3.0);
        assert_eq!(ts.rate_hz, 100.0);
        let (len, src) = lever_length(&ts, 0.5).unwrap();
        assert_eq!((len, src), (0.375, LEVER_LENGTH_META));
        let rule = LeverRule::default();
        let (m, sc) = simulated_motion(&ts, Side::Right, len, &rule, 0.5, 101).unwrap();
        let (phase, lever, clutch) = (col(&ts, "phase"), col(&ts, "lever_angle_r"), col(&ts, "clutch_r"));
        let dt = 1.0 / ts.rate_hz;
        let t = |i: usize| ts.start_s + i as f64 * dt;
        let rises: Vec<usize> = (1..phase.len()).filter(|&i| phase[i] == 1.0 && phase[i - 1] == 0.0).collect();
        let falls: Vec<usize> = (1..phase.len()).filter(|&i| phase[i] == 0.0 && phase[i - 1] == 1.0).collect();
        let pushes: Vec<(usize, usize)> =
            rises.iter().filter_map(|&r| falls.iter().find(|&&f| f > r).map(|&f| (r, f))).collect();
        eprintln!("phase pushes {:?}\nsim {sc:?}", pushes.iter().map(|p| (t(p.0), t(p.1))).collect::<Vec<_>>());
        assert!(sc.windows.len() >= 5, "{sc:?}");
        for w in &sc.windows {
            assert!(w.push_onset_s >= 0.5);
            let &(r, f) = pushes
                .iter()
                .find(|(r, f)| w.push_onset_s >= t(*r) - dt && w.push_onset_s <= t(*f))
                .unwrap_or_else(|| panic!("{w:?} is in no phase push interval"));
            let lag = w.push_onset_s - t(r);
            let rear = (r..=f).min_by(|&a, &b| lever[a].total_cmp(&lever[b])).unwrap();
            let engaged = (r..clutch.len()).find(|&i| clutch[i] == 1.0).unwrap();
            eprintln!(
                "onset {:.3} s: {:.1} samples after the phase rise, {:.2} from the rearmost sample, clutch at {:.1}; \
                 recovery {:.2} samples from the phase fall",
                w.push_onset_s,
                lag / dt,
                (w.push_onset_s - t(rear)) / dt,
                (t(engaged) - w.push_onset_s) / dt,
                (w.recovery_onset_s - t(f)) / dt
            );
            assert!(lag <= 8.0 * dt, "{w:?}: onset {lag} s after the phase rise");
            assert!((w.push_onset_s - t(rear)).abs() <= dt + 1e-9, "{w:?} vs rearmost {}", t(rear));
            assert!((w.recovery_onset_s - t(f)).abs() <= 2.0 * dt + 1e-9, "{w:?} vs phase fall {}", t(f));
            let d = t(engaged) - w.push_onset_s;
            assert!(d >= -1e-9 && d <= 5.0 * dt + 1e-9, "{w:?} vs clutch {}", t(engaged));
        }
        // Every phase cycle starting after the start-up and followed by another is detected.
        let complete = rises.windows(2).filter(|p| t(p[0]) >= 0.5).count();
        assert!(sc.windows.len() >= complete, "{} detected, {complete} phase cycles", sc.windows.len());
        // The motion's per-cycle measures are filled.
        assert_eq!(m.lever_curves.len(), sc.windows.len());
        assert!(m.angles.iter().any(|(j, _)| j == "elbow_flex_r"));
        assert!(m.torques.iter().all(|(_, v)| v.len() == sc.windows.len()));
    }

    /// sin(2π u) against sin(2π u + φ) over one cycle: RMSE √(1 − cos φ), correlation cos φ
    /// (the trapezoidal mean of a trigonometric polynomial over a full period is exact).
    #[test]
    fn shape_metrics_of_shifted_sines() {
        let grid = percent_grid(101);
        for phi in [0.0, 0.3, PI / 2.0, 2.0] {
            let a: Vec<f64> = grid.iter().map(|p| (2.0 * PI * p / 100.0).sin()).collect();
            let b: Vec<f64> = grid.iter().map(|p| (2.0 * PI * p / 100.0 + phi).sin()).collect();
            let s = shape_metrics(&grid, &a, &b);
            assert!((s.rmse - (1.0 - phi.cos()).sqrt()).abs() < 1e-12, "{phi}: {s:?}");
            assert!((s.correlation - phi.cos()).abs() < 1e-12, "{phi}: {s:?}");
            assert!((s.rmse_centred - s.rmse).abs() < 1e-12); // both means are 0
            // An offset changes the RMSE but neither the centred RMSE nor r.
            let c: Vec<f64> = b.iter().map(|v| v + 0.5).collect();
            let s2 = shape_metrics(&grid, &a, &c);
            assert!((s2.rmse - (1.0 - phi.cos() + 0.25).sqrt()).abs() < 1e-12, "{s2:?}");
            assert!((s2.rmse_centred - s.rmse_centred).abs() < 1e-12 && (s2.correlation - s.correlation).abs() < 1e-12);
        }
        let g = percent_grid(3);
        assert!(shape_metrics(&g, &[0.0, 1.0, f64::NAN], &[0.0, 1.0, 2.0]).rmse.is_nan());
        assert!(shape_metrics(&g, &[1.0; 3], &[0.0, 1.0, 2.0]).correlation.is_nan());
        assert!(shape_metrics(&g, &[1.0; 2], &[1.0; 2]).rmse.is_nan());
    }

    /// A signal from a function of time, `n` samples at `rate` Hz from 0 s.
    fn sampled(f: impl Fn(f64) -> f64, rate: f64, n: usize) -> Vec<f64> {
        (0..n).map(|i| f(i as f64 / rate)).collect()
    }

    /// Measured: cycles of 1 s from 0.5 s, push 40 %, lever 0.1 − 0.4 cos 2π u (u = cycle
    /// fraction: −0.3 .. +0.5 rad), elbow angle 1 ± 0.25 rad. Simulated: cycles of 0.8 s
    /// from 0.2 s, push 50 %, lever between −0.1 and +0.3 rad, elbow 1.2 ± 0.1 rad, elbow torque
    /// between −4 and 6 N·m. Envelope: min −5 ± 0.5, max 5 ± 0.5 N·m.
    #[test]
    fn comparison_of_known_ranges() {
        let rate = 200.0;
        let lever_m = sampled(|t| 0.1 - 0.4 * (2.0 * PI * (t - 0.5)).cos(), rate, 1200);
        let elbow_m = sampled(|t| 1.0 + 0.25 * (2.0 * PI * (t - 0.5)).sin(), rate, 1200);
        let wm: Vec<Window> = (0..4)
            .map(|k| {
                let t0 = 0.5 + k as f64;
                Window { push_onset_s: t0, recovery_onset_s: t0 + 0.4, end_s: t0 + 1.0 }
            })
            .collect();
        fn sig(v: &[f64]) -> Signal<'_> {
            Signal { values: v, rate_hz: 200.0, start_s: 0.0 }
        }
        let mm = measure(&wm, sig(&lever_m), None, &[("elbow_flex_r".into(), sig(&elbow_m))], &[], 101);
        let w = 2.0 * PI / 0.8;
        let lever_s = sampled(|t| 0.1 - 0.2 * (w * (t - 0.2)).cos(), rate, 800);
        let elbow_s = sampled(|t| 1.2 + 0.1 * (w * (t - 0.2)).sin(), rate, 800);
        let tau_s = sampled(|t| 1.0 + 5.0 * (w * (t - 0.2)).sin(), rate, 800);
        let ws: Vec<Window> = (0..4)
            .map(|k| {
                let t0 = 0.2 + 0.8 * k as f64;
                Window { push_onset_s: t0, recovery_onset_s: t0 + 0.4, end_s: t0 + 0.8 }
            })
            .collect();
        let sm = measure(
            &ws,
            sig(&lever_s),
            None,
            &[("elbow_flex_r".into(), sig(&elbow_s))],
            &[("elbow_flex_r".into(), sig(&tau_s)), ("wrist_dev_r".into(), sig(&tau_s))],
            101,
        );
        let env = vec![
            EnvelopeStat {
                joint: "elbow_flex_r".into(),
                mean_min_nm: -5.0,
                sd_min_nm: 0.5,
                mean_max_nm: 5.0,
                sd_max_nm: 0.5,
            },
            EnvelopeStat {
                joint: "shoulder_rot_r".into(),
                mean_min_nm: -1.0,
                sd_min_nm: f64::NAN,
                mean_max_nm: 1.0,
                sd_max_nm: 0.1,
            },
        ];
        let rows = comparison_rows(&mm, &sm, &env, 1.0, 101);
        let get = |m: &str| rows.iter().find(|r| r.metric == m).unwrap_or_else(|| panic!("no row {m}"));
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        let r = get("cycles_found");
        assert_eq!((r.measured, r.simulated, r.difference), (4.0, 4.0, 0.0));
        let r = get("cycle_time_s");
        assert!(
            close(r.measured, 1.0) && close(r.simulated, 0.8) && close(r.difference, -0.2) && r.measured_sd < 1e-12
        );
        let r = get("push_percent");
        assert!(close(r.measured, 40.0) && close(r.simulated, 50.0) && close(r.difference, 10.0));
        // The extremes fall on samples (cycle start and middle on the 200 Hz grid).
        let r = get("lever_angle_min");
        assert!(close(r.measured, -0.3) && close(r.simulated, -0.1), "{r:?}");
        let r = get("lever_angle_max");
        assert!(close(r.measured, 0.5) && close(r.simulated, 0.3), "{r:?}");
        let r = get("lever_angle_range");
        assert!(close(r.measured, 0.8) && close(r.simulated, 0.4) && close(r.difference, -0.4), "{r:?}");
        let r = get("q_range.elbow_flex_r");
        assert!(close(r.measured, 0.5) && close(r.simulated, 0.2), "{r:?}");
        let r = get("q_min.elbow_flex_r");
        assert!(close(r.measured, 0.75) && close(r.simulated, 1.1), "{r:?}");
        // Shapes: both are −cos over the cycle, amplitudes 0.4 and 0.2, means 0.1:
        // RMSE = 0.2 / √2, r = 1 (to the linear interpolation of 160 samples onto 101 points).
        let r = get("lever_shape_rmse_rad");
        assert!(r.measured.is_nan() && (r.difference - 0.2 / 2f64.sqrt()).abs() < 1e-4, "{r:?}");
        assert!((get("lever_shape_correlation").difference - 1.0).abs() < 1e-6);
        // Torque: simulated −4 .. 6 against −5 ± 0.5 .. 5 ± 0.5: min inside, max outside.
        let (lo, hi, rg) = (get("tau_min.elbow_flex_r"), get("tau_max.elbow_flex_r"), get("tau_range.elbow_flex_r"));
        assert!(close(lo.simulated, -4.0) && close(hi.simulated, 6.0) && close(rg.simulated, 10.0), "{lo:?} {hi:?}");
        assert_eq!((lo.measured, lo.measured_sd, hi.measured), (-5.0, 0.5, 5.0));
        assert_eq!((lo.within, hi.within, rg.within), (Some(true), Some(false), Some(false)));
        assert!(close(rg.measured, 10.0));
        // A joint only in the envelope and one only in the simulation: NaN and no verdict.
        let r = get("tau_max.shoulder_rot_r");
        assert!(r.simulated.is_nan() && r.within.is_none() && r.measured == 1.0);
        assert!(get("tau_min.wrist_dev_r").measured.is_nan() && get("tau_min.wrist_dev_r").within.is_none());
        // Tables.
        let t = validation_table("v", &rows).unwrap();
        assert_eq!(t.n_rows(), rows.len());
        assert_eq!(
            t.names(),
            ["metric", "unit", "measured", "measured_sd", "simulated", "simulated_sd", "difference", "within"]
        );
        let md = validation_markdown("v", &t, &[]);
        assert!(md.contains("| lever_angle_range | ° | 45.8 ± 0.0 | 22.9 ± 0.0 | -22.9 |  |"), "{md}");
        assert!(md.contains("| tau_max.elbow_flex_r | N·m | 5.00 ± 0.50 | 6.00 ± 0.00 | 1.00 | no |"), "{md}");
        let c = curves_table("c", &mm, &sm, 101).unwrap();
        let (p, a, b) = (
            c.floats("percent").unwrap(),
            c.floats("measured_mean_rad").unwrap(),
            c.floats("simulated_mean_rad").unwrap(),
        );
        assert_eq!((p[0], p[100]), (0.0, 100.0));
        assert!(close(a[0], -0.3) && close(a[50], 0.5) && close(b[50], 0.3));
        assert!(c.floats("measured_sd_rad").unwrap().iter().all(|v| v.abs() < 1e-9));
    }

    /// A lever that never moves (or moves without load) gives no cycle: NaN values,
    /// `cycles_found` 0, no error.
    #[test]
    fn no_cycle_gives_nan_rows() {
        let n = 300;
        let mut ts = TimeSeries::new("simulation", 100.0, 0.0, n);
        let a = sampled(|t| 0.3 * (2.0 * PI * t).sin(), 100.0, n);
        ts.push(Channel::scalar("lever_angle_r", ChannelKind::Angle, "rad", "rad", a));
        ts.push(Channel::scalar("clutch_torque_r", ChannelKind::Moment, "N·m", "N·m", vec![0.0; n]));
        ts.push(Channel::scalar("q.elbow_flex_r", ChannelKind::Angle, "rad", "rad", vec![1.0; n]));
        ts.push(Channel::scalar("tau.elbow_flex_r", ChannelKind::Moment, "N·m", "N·m", vec![2.0; n]));
        let (len, src) = lever_length(&ts, 0.4).unwrap();
        assert_eq!((len, src), (0.4, "subject.handle_distance_m"));
        let (sim, sc) = simulated_motion(&ts, Side::Right, len, &LeverRule::default(), 0.5, 101).unwrap();
        assert!(sc.windows.is_empty() && sc.found == 0, "{sc:?}");
        let mut meas = Motion::default();
        meas.windows.push(Window { push_onset_s: 0.0, recovery_onset_s: 0.5, end_s: 1.0 });
        let rows = comparison_rows(&meas, &sim, &[], 1.0, 101);
        let get = |m: &str| rows.iter().find(|r| r.metric == m).unwrap();
        assert_eq!(get("cycles_found").simulated, 0.0);
        for m in ["cycle_time_s", "push_percent", "lever_angle_range", "q_range.elbow_flex_r", "tau_max.elbow_flex_r"] {
            assert!(get(m).simulated.is_nan() && get(m).difference.is_nan(), "{m}");
        }
        assert!(get("lever_shape_correlation").difference.is_nan());
        assert!(
            curves_table("c", &meas, &sim, 101)
                .unwrap()
                .floats("simulated_mean_rad")
                .unwrap()
                .iter()
                .all(|v| v.is_nan())
        );
        // Missing channels and a bad lever length are errors naming them.
        assert!(
            simulated_motion(&ts, Side::Left, len, &LeverRule::default(), 0.5, 101)
                .unwrap_err()
                .to_string()
                .contains("lever_angle_l")
        );
        ts.meta.insert(LEVER_LENGTH_META.into(), "x".into());
        assert!(lever_length(&ts, 0.4).unwrap_err().to_string().contains(LEVER_LENGTH_META));
    }
}
