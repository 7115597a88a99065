//! `validate`: per subject, the simulated motion (the optimizer's best controller replayed from
//! the start posture) against the measured one.
//!
//! Inputs, per subject:
//! * simulated: derived/<s>/optimize/best_motion.parquet, the trajectory of
//!   [`crate::sim::run::simulate`] (`lever_angle_r/_l` rad, `clutch_torque_r/_l` N·m at the lever,
//!   `q.<joint>` rad, `tau.<joint>` N·m, ...). The lever length is its metadata key
//!   [`LEVER_LENGTH_META`] (m), else the subject's `handle_distance_m`.
//! * measured, per propulsion trial with a lever interface: the cycles stage's
//!   `<trial>.cycles.parquet` (`push_onset_s`, `recovery_onset_s`, `end_s`) and
//!   `<trial>.curves.parquet` (`cycle`, `percent`, `lever_angle_rad`), the preprocess output's
//!   `lever_angle` (rad), the ik output's `q.<joint>` (rad; trials with markers) and the envelopes
//!   summary (`joint, mean_tau_min_nm, sd_tau_min_nm, mean_tau_max_nm, sd_tau_max_nm`).
//!
//! Simulated cycles are detected with the same rule as measured lever trials
//! ([`crate::cycles::lever::lever_cycles`] with `[cycles.lever]`) on the lever angle of the
//! trial's `force_side` (default right) and the tangential handle force `clutch_torque / L` (N):
//! the clutch torque is ≥ 0 and non-zero only while the lever drives the wheel, the same sign as
//! the measured sensor +y force during a push. Cycles without an end, starting at the first
//! sample, or whose push starts before `skip_initial_s` (the start-up from the start posture)
//! are dropped. Without a complete cycle the stage still succeeds: the simulated values are NaN
//! and `cycles_found` is 0. The push onset is the lever's rearmost point (as for the measured
//! trials), not the controller's phase switch: the hand-tuned controller enters its push phase at
//! −0.17 rad while the lever still swings back, about 5 samples (0.05 s) earlier; its recovery
//! switch coincides with the rule's recovery onset to about 1 sample (see the tests).
//! Measured cycles of several lever trials are pooled.
//!
//! Per cycle (push onset to the next push onset): cycle time (s), push % (push onset to recovery
//! onset, of the cycle time), the lever angle's min and max over the samples in the cycle (rad),
//! the time-normalised lever angle on `curve_points` points (0..100 %, both ends included, as the
//! cycles stage's curves), and per joint the angle min/max (rad) and, for the simulation, the
//! torque min/max (N·m). Each metric is then mean ± SD (sample SD) over the cycles.
//!
//! Comparison rows (`validation` table: `metric, unit, measured, measured_sd, simulated,
//! simulated_sd, difference, within`; difference = simulated − measured):
//! `cycles_found`, `cycle_time_s`, `push_percent`, `lever_angle_min/max/range`; the shape rows
//! `lever_shape_rmse_rad` (RMSE between the mean curves), `lever_shape_rmse_centred_rad` (the
//! same after removing each curve's mean over the cycle) and `lever_shape_correlation` (Pearson
//! r; it removes the means by definition, so centred and raw r are the same number): their value
//! is in `difference`, `measured`/`simulated` are NaN. The averages over 0..100 % are
//! trapezoidal integrals over `percent` (each cycle point weighted by the span it covers).
//! Per joint: `q_min.<j>`, `q_max.<j>`, `q_range.<j>` (rad; mean over cycles of the per-cycle
//! min, max, max − min), `tau_min.<j>`, `tau_max.<j>`, `tau_range.<j>` (N·m; measured = the
//! envelope's mean ± SD, its range = mean max − mean min). `within` (tau rows): `yes` when the
//! simulated mean minimum ≥ envelope mean minimum − k·SD (tau_min), the simulated mean maximum ≤
//! envelope mean maximum + k·SD (tau_max), both (tau_range); k = `envelope_sd_factor`, a NaN SD
//! counts as 0; empty when a value is missing.
//!
//! Outputs in derived/<s>/validate/: `validation.parquet` + `.csv` + `.md` (angles in degrees in
//! the Markdown only, labelled), `curves.parquet` (`percent`, `measured_mean_rad`,
//! `measured_sd_rad`, `simulated_mean_rad`, `simulated_sd_rad`: the mean lever-angle curves) and
//! `summary.json` (the key numbers, SI, NaN as null: cycle counts and drops, cycle time, push %,
//! lever angle min/max/range and its extremes over all cycles, the shape metrics, the lever
//! length and its source, the joints whose simulated torque range leaves the envelope).

use super::{Outputs, Plan, Stage, StageCtx, StageError, cycles, envelopes, ik, preprocess};
use crate::config::Trial;
use crate::cycles::lever::{LeverRule, lever_cycles};
use crate::cycles::stats::normalise_inclusive;
use crate::series::{Samples, TimeSeries};
use crate::tables::{Table, mean_sd};
use crate::types::{Interface, Side};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};

pub struct ValidateStage;

pub const NAME: &str = "validate";
pub use super::optimize::{LEVER_LENGTH_META, best_motion_path};

/// The `[validate]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ValidateConfig {
    /// Simulated cycles whose push starts earlier than this after the first sample are the
    /// start-up and dropped, s (default 0.5).
    pub skip_initial_s: f64,
    /// Points per time-normalised cycle, both ends included (default: `cycles.curve_points`,
    /// 101; 2..1001).
    pub curve_points: Option<usize>,
    /// SDs of the measured envelope allowed on each side for `within` (default 1; 0..10).
    pub envelope_sd_factor: f64,
}

impl Default for ValidateConfig {
    fn default() -> Self {
        ValidateConfig { skip_initial_s: 0.5, curve_points: None, envelope_sd_factor: 1.0 }
    }
}

impl ValidateConfig {
    /// Checks the section; the message names the key (`validate.<key>`).
    pub fn validate(&self) -> Result<(), String> {
        let s = self.skip_initial_s;
        if !(s.is_finite() && (0.0..=3600.0).contains(&s)) {
            return Err(format!("validate.skip_initial_s = {s} must be within 0..3600 (s)"));
        }
        if let Some(n) = self.curve_points
            && !(2..=1001).contains(&n)
        {
            return Err(format!("validate.curve_points = {n} must be within 2..1001"));
        }
        let k = self.envelope_sd_factor;
        if !(k.is_finite() && (0.0..=10.0).contains(&k)) {
            return Err(format!("validate.envelope_sd_factor = {k} must be within 0..10"));
        }
        Ok(())
    }

    /// The curve points in use: `curve_points`, else the cycles stage's.
    pub fn points(&self, cycles_points: usize) -> usize {
        self.curve_points.unwrap_or(cycles_points)
    }
}

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

/// derived/<s>/validate/validation.parquet (`.csv` and `.md` beside it).
pub fn validation_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(NAME, "validation.parquet")
}

/// derived/<s>/validate/curves.parquet.
pub fn curves_out_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(NAME, "curves.parquet")
}

/// derived/<s>/validate/summary.json.
pub fn summary_json_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(NAME, "summary.json")
}

/// The measured trials: kind propulsion with a lever interface.
pub fn lever_trials<'a>(ctx: &StageCtx<'a>) -> Vec<&'a Trial> {
    cycles::propulsion_trials(ctx).filter(|t| t.interface == Interface::Lever).collect()
}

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

/// Per-cycle measures over `windows`: lever min/max ([`envelopes::range_over`], the samples with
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
    let range = |s: &Signal, w: &Window| envelopes::range_over(s.values, s.rate_hz, s.start_s, w.push_onset_s, w.end_s);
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

fn scalar<'a>(ts: &'a TimeSeries, name: &str) -> Option<&'a [f64]> {
    match &ts.channel(name)?.samples {
        Samples::Scalar(v) => Some(v.as_slice()),
        Samples::Point(_) => None,
    }
}

/// Scalar channels `<prefix><joint>` of a series as (joint, signal).
fn prefixed<'a>(ts: &'a TimeSeries, prefix: &str) -> Vec<(String, Signal<'a>)> {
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
pub fn lever_length(ts: &TimeSeries, fallback_m: f64) -> Result<(f64, &'static str), String> {
    match ts.meta.get(LEVER_LENGTH_META) {
        None => Ok((fallback_m, "subject.handle_distance_m")),
        Some(s) => match s.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 && v <= 2.0 => Ok((v, LEVER_LENGTH_META)),
            _ => Err(format!("metadata {LEVER_LENGTH_META} = {s:?} is not a lever length in 0..2 m")),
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
) -> Result<(Motion, SimCycles), String> {
    let sfx = match side {
        Side::Right => "r",
        Side::Left => "l",
    };
    let (an, cn) = (format!("lever_angle_{sfx}"), format!("clutch_torque_{sfx}"));
    let angle = scalar(ts, &an).ok_or_else(|| format!("no scalar channel {an}"))?;
    let torque = scalar(ts, &cn).ok_or_else(|| format!("no scalar channel {cn}"))?;
    if !(lever_length_m.is_finite() && lever_length_m > 0.0) {
        return Err(format!("lever length {lever_length_m} m must be > 0"));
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

fn row(metric: impl Into<String>, unit: &'static str, m: (f64, f64), s: (f64, f64)) -> Row {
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

fn within_text(w: Option<bool>) -> String {
    match w {
        Some(true) => "yes".into(),
        Some(false) => "no".into(),
        None => String::new(),
    }
}

/// The validation table of [`comparison_rows`].
pub fn validation_table(title: &str, rows: &[Row]) -> Result<Table, StageError> {
    let mut t = Table::new(title);
    t.add_text("metric", rows.iter().map(|r| r.metric.clone()).collect()).map_err(err)?;
    t.add_text("unit", rows.iter().map(|r| r.unit.to_string()).collect()).map_err(err)?;
    for (c, f) in [
        ("measured", (|r: &Row| r.measured) as fn(&Row) -> f64),
        ("measured_sd", |r| r.measured_sd),
        ("simulated", |r| r.simulated),
        ("simulated_sd", |r| r.simulated_sd),
        ("difference", |r| r.difference),
    ] {
        t.add_float(c, rows.iter().map(f).collect()).map_err(err)?;
    }
    t.add_text("within", rows.iter().map(|r| within_text(r.within)).collect()).map_err(err)?;
    Ok(t)
}

/// The mean lever-angle curves: `percent`, `measured_mean_rad`, `measured_sd_rad`,
/// `simulated_mean_rad`, `simulated_sd_rad`.
pub fn curves_table(title: &str, measured: &Motion, simulated: &Motion, n_points: usize) -> Result<Table, StageError> {
    let (mm, msd) = mean_curve(&measured.lever_curves, n_points);
    let (sm, ssd) = mean_curve(&simulated.lever_curves, n_points);
    let mut t = Table::new(title);
    t.add_float("percent", percent_grid(n_points)).map_err(err)?;
    for (c, v) in
        [("measured_mean_rad", mm), ("measured_sd_rad", msd), ("simulated_mean_rad", sm), ("simulated_sd_rad", ssd)]
    {
        t.add_float(c, v).map_err(err)?;
    }
    Ok(t)
}

/// A metric's name in the Markdown tables: a `_rad` suffix becomes `_deg` (values shown in °).
fn display_name(metric: &str) -> String {
    match metric.strip_suffix("_rad") {
        Some(base) => format!("{base}_deg"),
        None => metric.to_string(),
    }
    .replace('|', "\\|")
}

/// Display unit and scale of a unit for the Markdown tables (rad shown in degrees).
fn display(unit: &str) -> (&str, f64, usize) {
    match unit {
        "rad" => ("°", 180.0 / std::f64::consts::PI, 1),
        "s" => ("s", 1.0, 3),
        "%" => ("%", 1.0, 1),
        "N·m" => ("N·m", 1.0, 2),
        "1" => ("1", 1.0, 3),
        u => (u, 1.0, 3),
    }
}

fn fmt_pm(m: f64, s: f64, d: usize) -> String {
    match (m.is_finite(), s.is_finite()) {
        (true, true) => format!("{m:.d$} ± {s:.d$}"),
        (true, false) => format!("{m:.d$}"),
        _ => "–".into(),
    }
}

/// One Markdown table row per table row (columns `metric, unit` and for each of `pairs` a
/// (mean column, SD column) shown as mean ± SD, then the plain `extra` columns).
fn markdown_rows(t: &Table, pairs: &[(&str, &str)], extra: &[&str]) -> String {
    let metric = t.texts("metric").unwrap_or(&[]);
    let unit = t.texts("unit").unwrap_or(&[]);
    let cols: Vec<(Vec<f64>, Vec<f64>)> =
        pairs.iter().map(|(m, s)| (t.floats(m).unwrap_or_default(), t.floats(s).unwrap_or_default())).collect();
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    let mut s = String::new();
    for i in 0..t.n_rows() {
        let u = unit.get(i).map_or("", String::as_str);
        let (du, scale, d) = display(u);
        let d = if metric.get(i).is_some_and(|m| m == "cycles_found") { 0 } else { d };
        s.push_str(&format!("| {} | {du} |", display_name(metric.get(i).map_or("", String::as_str))));
        for (m, sd) in &cols {
            s.push_str(&format!(" {} |", fmt_pm(at(m, i) * scale, at(sd, i) * scale, d)));
        }
        for c in extra {
            let v = match t.column(c) {
                Some(crate::tables::ColumnData::Text(v)) => v.get(i).cloned().unwrap_or_default(),
                Some(crate::tables::ColumnData::Int(v)) => v.get(i).map(|x| x.to_string()).unwrap_or_default(),
                Some(crate::tables::ColumnData::Float(v)) => {
                    let x = v.get(i).copied().unwrap_or(f64::NAN) * scale;
                    if x.is_finite() { format!("{x:.d$}") } else { "–".into() }
                }
                None => String::new(),
            };
            s.push_str(&format!(" {v} |"));
        }
        s.push('\n');
    }
    s
}

/// validation.md: the table with angles in degrees (labelled °) and the notes.
pub fn validation_markdown(title: &str, t: &Table, notes: &[String]) -> String {
    let mut s = format!(
        "### {title}\n\nAngles in degrees (°) here (names ending `_rad` shown as `_deg`); SI (rad) in the .parquet and .csv files.\n\n"
    );
    s.push_str("| metric | unit | measured (mean ± SD) | simulated (mean ± SD) | difference | within |\n");
    s.push_str("|---|---|---:|---:|---:|---|\n");
    let metric = t.texts("metric").unwrap_or(&[]);
    let unit = t.texts("unit").unwrap_or(&[]);
    let get = |c: &str| t.floats(c).unwrap_or_default();
    let (m, msd, sm, ssd, df) =
        (get("measured"), get("measured_sd"), get("simulated"), get("simulated_sd"), get("difference"));
    let within = t.texts("within").unwrap_or(&[]);
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    for i in 0..t.n_rows() {
        let name = metric.get(i).map_or("", String::as_str);
        let (du, scale, d) = display(unit.get(i).map_or("", String::as_str));
        let d = if name == "cycles_found" { 0 } else { d };
        s.push_str(&format!(
            "| {} | {du} | {} | {} | {} | {} |\n",
            display_name(name),
            fmt_pm(at(&m, i) * scale, at(&msd, i) * scale, d),
            fmt_pm(at(&sm, i) * scale, at(&ssd, i) * scale, d),
            fmt_pm(at(&df, i) * scale, f64::NAN, d),
            within.get(i).map_or("", String::as_str),
        ));
    }
    s.push_str(
        "\ndifference = simulated − measured. Per cycle (push onset to the next push onset) the minimum, maximum and \
         range (max − min), then mean ± SD over cycles. Shape rows: the value is in `difference`: RMSE between the \
         mean time-normalised lever-angle curves (0–100 %), the same after removing each curve's mean (centred), and \
         Pearson r (identical for centred curves). tau rows: measured = the envelopes stage's mean ± SD; `within` = \
         the simulated mean lies inside the envelope widened by k SD.\n",
    );
    for n in notes {
        s.push_str(&format!("\n{n}\n"));
    }
    s
}

/// The group table over subjects' validation tables (metric order: first seen): per metric
/// `unit`, `n_subjects` (with a finite difference), mean ± SD over subjects of `measured`,
/// `simulated` and `difference`, and `n_within` / `n_judged` (subjects whose `within` is yes /
/// yes or no).
pub fn group_validation_table(subjects: &[(String, Table)]) -> Result<Table, StageError> {
    let mut metrics: Vec<(String, String)> = Vec::new();
    for (_, t) in subjects {
        let (m, u) = (t.texts("metric").unwrap_or(&[]), t.texts("unit").unwrap_or(&[]));
        for (i, name) in m.iter().enumerate() {
            if !metrics.iter().any(|(x, _)| x == name) {
                metrics.push((name.clone(), u.get(i).cloned().unwrap_or_default()));
            }
        }
    }
    let value = |t: &Table, metric: &str, col: &str| -> f64 {
        let row = t.texts("metric").and_then(|v| v.iter().position(|x| x == metric));
        row.and_then(|r| t.floats(col).and_then(|v| v.get(r).copied())).unwrap_or(f64::NAN)
    };
    let within = |t: &Table, metric: &str| -> Option<bool> {
        let row = t.texts("metric").and_then(|v| v.iter().position(|x| x == metric))?;
        match t.texts("within")?.get(row)?.as_str() {
            "yes" => Some(true),
            "no" => Some(false),
            _ => None,
        }
    };
    let mut tab = Table::new("Validation: simulated vs measured, mean ± SD over subjects (SI units)");
    tab.add_text("metric", metrics.iter().map(|m| m.0.clone()).collect()).map_err(err)?;
    tab.add_text("unit", metrics.iter().map(|m| m.1.clone()).collect()).map_err(err)?;
    let n: Vec<i64> = metrics
        .iter()
        .map(|(m, _)| subjects.iter().filter(|(_, t)| value(t, m, "difference").is_finite()).count() as i64)
        .collect();
    tab.add_int("n_subjects", n).map_err(err)?;
    for c in ["measured", "simulated", "difference"] {
        let stats: Vec<(f64, f64)> = metrics
            .iter()
            .map(|(m, _)| mean_sd(&subjects.iter().map(|(_, t)| value(t, m, c)).collect::<Vec<f64>>()))
            .collect();
        tab.add_float(&format!("mean_{c}"), stats.iter().map(|s| s.0).collect()).map_err(err)?;
        tab.add_float(&format!("sd_{c}"), stats.iter().map(|s| s.1).collect()).map_err(err)?;
    }
    let judged: Vec<Vec<bool>> =
        metrics.iter().map(|(m, _)| subjects.iter().filter_map(|(_, t)| within(t, m)).collect()).collect();
    tab.add_int("n_within", judged.iter().map(|v| v.iter().filter(|x| **x).count() as i64).collect()).map_err(err)?;
    tab.add_int("n_judged", judged.iter().map(|v| v.len() as i64).collect()).map_err(err)?;
    Ok(tab)
}

/// Markdown of [`group_validation_table`], angles in degrees (labelled).
pub fn group_validation_markdown(t: &Table, n_subjects: usize) -> String {
    let mut s = format!(
        "### Validation: simulated vs measured, mean ± SD over {n_subjects} subjects\n\n\
         Angles in degrees (°) here (names ending `_rad` shown as `_deg`); SI (rad) in the .parquet and .csv files.\n\n\
         | metric | unit | measured | simulated | difference | n_subjects | within (of judged) |\n\
         |---|---|---:|---:|---:|---:|---:|\n"
    );
    let n = t.floats("n_subjects").unwrap_or_default();
    let (w, j) = (t.floats("n_within").unwrap_or_default(), t.floats("n_judged").unwrap_or_default());
    let body = markdown_rows(
        t,
        &[("mean_measured", "sd_measured"), ("mean_simulated", "sd_simulated"), ("mean_difference", "sd_difference")],
        &[],
    );
    for (i, line) in body.lines().enumerate() {
        let at = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
        let judged = at(&j);
        let wt = if judged > 0.0 { format!("{} / {}", at(&w), judged) } else { String::new() };
        s.push_str(&format!("{line} {} | {wt} |\n", at(&n)));
    }
    s.push_str(
        "\nPer subject: see derived/<subject>/validate/validation.md (difference = simulated − measured; shape rows \
         hold their RMSE or r in `difference`). Then mean ± SD over subjects.\n",
    );
    s
}

/// Reads the measured motion of one lever trial: its cycles, lever angle, curves and (when the
/// trial has markers) its ik joint angles.
fn measured_trial(ctx: &StageCtx, t: &Trial, n_points: usize) -> Result<Motion, StageError> {
    let cp = cycles::cycles_path(ctx, &t.name);
    let ct = Table::read_parquet(&cp).map_err(err)?;
    let col = |n: &str| ct.floats(n).ok_or_else(|| StageError::new(format!("{}: no column {n}", cp.display())));
    let (on, rec, end) = (col("push_onset_s")?, col("recovery_onset_s")?, col("end_s")?);
    let windows: Vec<Window> = on
        .iter()
        .zip(&rec)
        .zip(&end)
        .map(|((a, b), c)| Window { push_onset_s: *a, recovery_onset_s: *b, end_s: *c })
        .collect();
    let pp = preprocess::output_path(ctx, &t.name);
    let pre = cycles::read_channels(&pp, &["lever_angle"])?;
    let angle = scalar(&pre, "lever_angle")
        .ok_or_else(|| StageError::new(format!("trial {}: {} has no lever_angle channel", t.name, pp.display())))?;
    let lever = Signal { values: angle, rate_hz: pre.rate_hz, start_s: pre.start_s };
    let curves = read_curves(&cycles::curves_path(ctx, &t.name), &ct, n_points)?;
    let q = if t.markers.is_some() {
        let ip = ik::output_path(ctx, &t.name);
        let h = crate::parquet_io::read_header(&ip).map_err(err)?;
        let names: Vec<String> =
            h.channels.iter().filter(|c| c.name.starts_with("q.")).map(|c| c.name.clone()).collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        Some(cycles::read_channels(&ip, &refs)?)
    } else {
        None
    };
    let angles = q.as_ref().map(|q| prefixed(q, "q.")).unwrap_or_default();
    Ok(measure(&windows, lever, curves, &angles, &[], n_points))
}

/// The per-cycle `lever_angle_rad` curves of a cycles-stage curves file when they lie on
/// `n_points` points per cycle, one block per row of the cycles table `ct`; None otherwise (the
/// caller then normalises the lever angle itself).
fn read_curves(path: &Path, ct: &Table, n_points: usize) -> Result<Option<Vec<Vec<f64>>>, StageError> {
    let t = Table::read_parquet(path).map_err(err)?;
    let (Some(v), Some(p), Some(c)) = (t.floats("lever_angle_rad"), t.floats("percent"), t.floats("cycle")) else {
        return Ok(None);
    };
    let idx = ct.floats("index").unwrap_or_default();
    if n_points == 0 || v.len() != idx.len().saturating_mul(n_points) {
        return Ok(None);
    }
    let grid = percent_grid(n_points);
    let mut out = Vec::with_capacity(idx.len());
    for (k, i) in idx.iter().enumerate() {
        let r = k * n_points..(k + 1) * n_points;
        let (Some(vv), Some(pp), Some(cc)) = (v.get(r.clone()), p.get(r.clone()), c.get(r)) else { return Ok(None) };
        if cc.iter().any(|x| x != i) || pp.iter().zip(&grid).any(|(a, b)| (a - b).abs() > 1e-9) {
            return Ok(None);
        }
        out.push(vv.to_vec());
    }
    Ok(Some(out))
}

fn side_name(s: Side) -> &'static str {
    match s {
        Side::Right => "right",
        Side::Left => "left",
    }
}

impl Stage for ValidateStage {
    fn name(&self) -> &'static str {
        NAME
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[super::optimize::NAME, cycles::NAME, envelopes::NAME, ik::NAME]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = vec![best_motion_path(ctx), envelopes::summary_path(ctx)];
        let mut trials = Vec::new();
        for t in lever_trials(ctx) {
            inputs.push(cycles::cycles_path(ctx, &t.name));
            inputs.push(cycles::curves_path(ctx, &t.name));
            inputs.push(preprocess::output_path(ctx, &t.name));
            if t.markers.is_some() {
                inputs.push(ik::output_path(ctx, &t.name));
            }
            trials.push(json!({"name": t.name, "force_side": t.force_side, "markers": t.markers.is_some()}));
        }
        let cfg = ctx.cfg;
        Ok(Plan {
            inputs,
            config: json!({
                "validate": cfg.validate,
                "curve_points": cfg.validate.points(cfg.cycles.curve_points),
                "lever_rule": cfg.cycles.lever,
                "handle_distance_m": ctx.subject.handle_distance_m,
                "trials": trials,
            }),
        })
    }
    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = ctx.cfg;
        let vc = &cfg.validate;
        vc.validate().map_err(StageError::new)?;
        let sid = &ctx.subject.id;
        let n_points = vc.points(cfg.cycles.curve_points);
        let trials = lever_trials(ctx);
        let side = trials.first().and_then(|t| t.force_side).unwrap_or(Side::Right);
        let mut measured = Motion::default();
        for t in &trials {
            measured.append(measured_trial(ctx, t, n_points)?);
        }
        let env = envelope_stats(&Table::read_parquet(&envelopes::summary_path(ctx)).map_err(err)?);
        let bp = best_motion_path(ctx);
        let bad = |m: String| StageError::new(format!("{}: {m}", bp.display()));
        let ts = crate::parquet_io::read_timeseries(&bp).map_err(err)?;
        let (len_m, len_src) = lever_length(&ts, ctx.subject.handle_distance_m).map_err(bad)?;
        let (simulated, sc) =
            simulated_motion(&ts, side, len_m, &cfg.cycles.lever.rule(), vc.skip_initial_s, n_points).map_err(bad)?;
        let rows = comparison_rows(&measured, &simulated, &env, vc.envelope_sd_factor, n_points);
        let title = format!("{sid}: simulated vs measured motion");
        let mut table = validation_table(&title, &rows)?;
        table.meta.insert("subject".into(), sid.clone());
        table.meta.insert("lever_length_m".into(), format!("{len_m:?}"));
        let mut notes = vec![format!(
            "Simulated: {} (lever length {len_m} m from {len_src}, {} side); {} complete cycles after the first \
             {} s ({} pushes found, {} start-up cycles and {} incomplete ones dropped). Measured: {} cycles of {} \
             lever trials.",
            bp.strip_prefix(&cfg.root).unwrap_or(&bp).display(),
            side_name(side),
            sc.windows.len(),
            vc.skip_initial_s,
            sc.found,
            sc.dropped_startup,
            sc.dropped_edge,
            measured.windows.len(),
            trials.len()
        )];
        if sc.windows.is_empty() {
            notes
                .push("No complete simulated cycle was found: the simulated values are NaN (cycles_found = 0).".into());
        }
        let vp = validation_path(ctx);
        out.write(vp.clone(), |tmp| table.write_parquet(tmp).map_err(err))?;
        out.write_bytes(vp.with_extension("csv"), table.to_csv().as_bytes())?;
        out.write_bytes(vp.with_extension("md"), validation_markdown(&title, &table, &notes).as_bytes())?;
        let mut curves = curves_table(&format!("{sid}: mean lever-angle curves"), &measured, &simulated, n_points)?;
        curves.meta.insert("subject".into(), sid.clone());
        out.write(curves_out_path(ctx), |tmp| curves.write_parquet(tmp).map_err(err))?;
        let get = |m: &str| rows.iter().find(|r| r.metric == m);
        let pair = |m: &str| {
            get(m).map_or(json!(null), |r| {
                json!({"measured": r.measured, "measured_sd": r.measured_sd, "simulated": r.simulated,
                       "simulated_sd": r.simulated_sd, "difference": r.difference})
            })
        };
        let value = |m: &str| get(m).map_or(f64::NAN, |r| r.difference);
        let ranges: Vec<&Row> = rows.iter().filter(|r| r.metric.starts_with("tau_range.")).collect();
        let outside: Vec<&str> = ranges
            .iter()
            .filter(|r| r.within == Some(false))
            .filter_map(|r| r.metric.strip_prefix("tau_range."))
            .collect();
        let extremes = |m: &Motion| {
            let ok = || m.lever_range.iter().filter(|(a, b)| a.is_finite() && b.is_finite());
            let lo = ok().map(|p| p.0).fold(f64::NAN, f64::min);
            let hi = ok().map(|p| p.1).fold(f64::NAN, f64::max);
            json!([lo, hi])
        };
        let summary = json!({
            "subject": sid,
            "lever_side": side_name(side),
            "lever_length_m": len_m,
            "lever_length_source": len_src,
            "skip_initial_s": vc.skip_initial_s,
            "curve_points": n_points,
            "cycles_found": {"measured": measured.windows.len(), "simulated": sc.windows.len()},
            "simulated_pushes_found": sc.found,
            "simulated_dropped_startup": sc.dropped_startup,
            "simulated_dropped_incomplete": sc.dropped_edge,
            "cycle_time_s": pair("cycle_time_s"),
            "push_percent": pair("push_percent"),
            "lever_angle_min_rad": pair("lever_angle_min"),
            "lever_angle_max_rad": pair("lever_angle_max"),
            "lever_angle_range_rad": pair("lever_angle_range"),
            "lever_angle_extremes_rad": {"measured": extremes(&measured), "simulated": extremes(&simulated)},
            "lever_shape": {
                "rmse_rad": value("lever_shape_rmse_rad"),
                "rmse_centred_rad": value("lever_shape_rmse_centred_rad"),
                "correlation": value("lever_shape_correlation"),
            },
            "torque_within_envelope": {
                "sd_factor": vc.envelope_sd_factor,
                "joints_judged": ranges.iter().filter(|r| r.within.is_some()).count(),
                "joints_within": ranges.iter().filter(|r| r.within == Some(true)).count(),
                "outside": outside,
            },
        });
        let text = serde_json::to_vec_pretty(&summary).map_err(err)?;
        out.write_bytes(summary_json_path(ctx), &text)?;
        let deg =
            |m: &str| get(m).map_or((f64::NAN, f64::NAN), |r| (r.measured.to_degrees(), r.simulated.to_degrees()));
        let (rm, rs) = deg("lever_angle_range");
        let ct = get("cycle_time_s").map_or((f64::NAN, f64::NAN), |r| (r.measured, r.simulated));
        Ok(format!(
            "{} measured / {} simulated cycles; lever range {rm:.1}° / {rs:.1}°, cycle {:.3} / {:.3} s, shape r {:.3}",
            measured.windows.len(),
            sc.windows.len(),
            ct.0,
            ct.1,
            value("lever_shape_correlation")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind};
    use crate::sim::controller::Controller;
    use crate::sim::plant::Plant;
    use crate::sim::run::{hand_tuned, sample_seating, simulate};
    use std::f64::consts::PI;

    /// The hand-tuned controller on the sample seating (lever length `len` m) for `secs` s, at
    /// 100 Hz, with the lever length in the metadata as the optimize stage writes it.
    fn hand_tuned_motion(height: f64, mass: f64, len: f64, secs: f64) -> TimeSeries {
        let (model, params) = sample_seating(height, mass, len).unwrap();
        let mut plant = Plant::new(&model, params).unwrap();
        let (cp, mut state) = hand_tuned(&mut plant, &model).unwrap();
        let mut ctrl = Controller::new(&model, cp).unwrap();
        let r = simulate(&mut plant, &mut ctrl, &mut state, secs, 10).unwrap();
        let mut ts = r.trajectory;
        ts.meta.insert(LEVER_LENGTH_META.into(), format!("{len:?}"));
        ts
    }

    fn col(ts: &TimeSeries, name: &str) -> Vec<f64> {
        scalar(ts, name).unwrap().to_vec()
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
                .contains("lever_angle_l")
        );
        ts.meta.insert(LEVER_LENGTH_META.into(), "x".into());
        assert!(lever_length(&ts, 0.4).unwrap_err().contains(LEVER_LENGTH_META));
    }

    #[test]
    fn config_keys_and_group_table() {
        assert!(ValidateConfig::default().validate().is_ok());
        assert_eq!(ValidateConfig::default().points(51), 51);
        let c: ValidateConfig = toml::from_str("skip_initial_s = 1.0\ncurve_points = 51\n").unwrap();
        assert_eq!((c.skip_initial_s, c.points(101), c.envelope_sd_factor), (1.0, 51, 1.0));
        assert!(toml::from_str::<ValidateConfig>("skip_initial = 1.0\n").is_err());
        let e = ValidateConfig { curve_points: Some(1), ..Default::default() }.validate().unwrap_err();
        assert!(e.contains("validate.curve_points"), "{e}");
        let e = ValidateConfig { skip_initial_s: -1.0, ..Default::default() }.validate().unwrap_err();
        assert!(e.contains("validate.skip_initial_s"), "{e}");
        assert!(ValidateConfig { envelope_sd_factor: f64::NAN, ..Default::default() }.validate().is_err());
        let mk = |ct: f64, within: &str| {
            let rows = vec![
                row("cycle_time_s", "s", (1.0, 0.1), (ct, 0.0)),
                Row {
                    within: match within {
                        "yes" => Some(true),
                        "no" => Some(false),
                        _ => None,
                    },
                    ..row("tau_max.x", "N·m", (5.0, 1.0), (4.0, 0.0))
                },
            ];
            validation_table("v", &rows).unwrap()
        };
        let g = group_validation_table(&[
            ("A".into(), mk(0.8, "yes")),
            ("B".into(), mk(1.0, "no")),
            ("C".into(), mk(f64::NAN, "")),
        ])
        .unwrap();
        assert_eq!(g.texts("metric").unwrap(), &["cycle_time_s", "tau_max.x"]);
        assert_eq!(g.floats("n_subjects").unwrap(), vec![2.0, 3.0]);
        let (m, s) = (g.floats("mean_simulated").unwrap(), g.floats("sd_simulated").unwrap());
        assert!((m[0] - 0.9).abs() < 1e-12 && (s[0] - 0.02f64.sqrt()).abs() < 1e-12);
        assert!((g.floats("mean_difference").unwrap()[0] + 0.1).abs() < 1e-12);
        assert_eq!(g.floats("n_within").unwrap(), vec![0.0, 1.0]);
        assert_eq!(g.floats("n_judged").unwrap(), vec![0.0, 2.0]);
        let md = group_validation_markdown(&g, 3);
        assert!(md.contains("| tau_max.x | N·m | 5.00 ± 0.00 | 4.00 ± 0.00 | -1.00 ± 0.00 | 3 | 1 / 2 |"), "{md}");
    }

    /// The stage through the runner's own execute/evaluate on a small generated sample (the
    /// truth joint angles and torques stand in for the ik and id outputs; the hand-tuned
    /// controller's motion for the optimizer's): it runs, is fresh afterwards, writes its files,
    /// and with a motionless "best motion" still succeeds with cycles_found = 0. The group then
    /// writes its validation table.
    #[test]
    fn stage_runs_on_a_small_sample() {
        use crate::stages::manifest::{Hasher, Manifest};
        use crate::stages::{Action, Freshness, RunOptions, evaluate, execute, group, run_subject};
        let dir = std::env::temp_dir().join(format!("propel-validate-stage-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        crate::synth::write_sample(&dir, &crate::synth::SampleOptions::small()).unwrap();
        let cfg = crate::config::Config::load(&dir.join("pipeline.toml")).unwrap();
        for (k, s) in cfg.subjects.iter().enumerate() {
            let opts = RunOptions { stages: vec!["preprocess".into()], force: false };
            let o = run_subject(&cfg, s, &opts, &|_| {});
            assert!(o.iter().all(|x| matches!(x.action, Action::Ran(_))), "{o:?}");
            let ctx = StageCtx { cfg: &cfg, subject: s, dir: cfg.derived_dir().join(&s.id) };
            let mut manifest = Manifest::load(&ctx.dir);
            let mut hasher = Hasher::new(manifest.known_records());
            let truth = dir.join(format!("raw/{}/propulsion.truth.parquet", s.id));
            for p in [envelopes::id_path(&ctx, "propulsion"), ik::output_path(&ctx, "propulsion")] {
                std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                std::fs::copy(&truth, &p).unwrap();
            }
            for st in [&cycles::CyclesStage as &dyn Stage, &envelopes::EnvelopesStage] {
                let plan = st.plan(&ctx).unwrap();
                let a = execute(st, &ctx, plan, &mut manifest, &mut hasher);
                assert!(matches!(a, Action::Ran(_)), "{}: {a:?}", st.name());
            }
            // Without a best motion the stage cannot run.
            let plan = ValidateStage.plan(&ctx).unwrap();
            assert!(matches!(execute(&ValidateStage, &ctx, plan, &mut manifest, &mut hasher), Action::Failed(_)));
            let bp = best_motion_path(&ctx);
            std::fs::create_dir_all(bp.parent().unwrap()).unwrap();
            let ts = if k == 0 {
                hand_tuned_motion(s.height_m, s.mass_kg, s.handle_distance_m, 3.0)
            } else {
                // A motion without any push.
                let mut ts = hand_tuned_motion(s.height_m, s.mass_kg, s.handle_distance_m, 0.3);
                ts.meta.clear();
                ts
            };
            crate::parquet_io::write_timeseries(&ts, &bp).unwrap();
            let plan = ValidateStage.plan(&ctx).unwrap();
            let a = execute(&ValidateStage, &ctx, plan, &mut manifest, &mut hasher);
            let Action::Ran(summary) = &a else { panic!("{a:?}") };
            eprintln!("{}: {summary}", s.id);
            let f = evaluate(&ValidateStage, &ctx, manifest.stages.get(NAME), &mut hasher).0;
            assert_eq!(f, Freshness::Fresh);
            for f in ["validation.parquet", "validation.csv", "validation.md", "curves.parquet", "summary.json"] {
                assert!(ctx.out_path(NAME, f).exists(), "{f}");
            }
            let j: serde_json::Value =
                serde_json::from_slice(&std::fs::read(summary_json_path(&ctx)).unwrap()).unwrap();
            let t = Table::read_parquet(&validation_path(&ctx)).unwrap();
            let get = |m: &str, c: &str| {
                let i = t.texts("metric").unwrap().iter().position(|x| x == m).unwrap();
                t.floats(c).unwrap()[i]
            };
            let md = std::fs::read_to_string(validation_path(&ctx).with_extension("md")).unwrap();
            eprintln!("{md}\n{j:#}");
            assert!(get("cycles_found", "measured") >= 2.0);
            // The sample's measured sweep: about −16° .. +16°, cycle ≈ 0.9 s.
            assert!((get("lever_angle_range", "measured").to_degrees() - 32.0).abs() < 4.0);
            assert!((get("cycle_time_s", "measured") - 0.9).abs() < 0.2);
            assert!(get("q_range.elbow_flex_r", "measured") > 0.0);
            assert!(get("tau_max.elbow_flex_r", "measured").is_finite());
            if k == 0 {
                assert!(get("cycles_found", "simulated") >= 1.0, "{md}");
                assert!(get("lever_shape_correlation", "difference").is_finite());
                assert_eq!(j["lever_length_source"], LEVER_LENGTH_META);
                assert!(j["torque_within_envelope"]["joints_judged"].as_u64().unwrap() > 0);
            } else {
                assert_eq!(get("cycles_found", "simulated"), 0.0);
                assert!(get("cycle_time_s", "simulated").is_nan());
                assert!(md.contains("No complete simulated cycle"), "{md}");
                assert_eq!(j["cycles_found"]["simulated"], 0);
                assert!(j["cycle_time_s"]["simulated"].is_null());
                assert_eq!(j["lever_length_source"], "subject.handle_distance_m");
            }
            // A config change makes it stale.
            let mut cfg2 = cfg.clone();
            cfg2.validate.skip_initial_s = 1.0;
            let ctx2 = StageCtx { cfg: &cfg2, subject: s, dir: ctx.dir.clone() };
            let f = evaluate(&ValidateStage, &ctx2, manifest.stages.get(NAME), &mut hasher).0;
            assert!(matches!(&f, Freshness::Stale(w) if w.iter().any(|x| x.contains("skip_initial_s"))), "{f:?}");
        }
        let g = group::run_group(&cfg, false).unwrap().unwrap();
        assert!(g.contains("validation with"), "{g}");
        let gd = group::group_dir(&cfg);
        for e in ["parquet", "csv", "md"] {
            assert!(gd.join(format!("validation.{e}")).exists(), "{e}");
        }
        let gt = Table::read_parquet(&gd.join("validation.parquet")).unwrap();
        let i = gt.texts("metric").unwrap().iter().position(|x| x == "cycles_found").unwrap();
        assert_eq!(gt.floats("n_subjects").unwrap()[i], 2.0);
        assert_eq!(group::run_group(&cfg, false).unwrap().as_deref(), Some("group: fresh"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
