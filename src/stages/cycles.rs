//! `cycles`: push/recovery cycles and cycle statistics of every propulsion trial.
//!
//! Per trial of kind `propulsion`, from its preprocess output
//! (derived/<subject>/preprocess/<trial>.parquet), one of three rules by the trial's interface and
//! what the file holds:
//!
//! * **lever** trials: [`crate::cycles::lever`] on `lever_angle` (rad) and the tangential force
//!   `force.y` (N, lever sensor frame): a push is the lever moving forward under load (the clutch
//!   drives), from its rearmost to its foremost angle. Section `[cycles.lever]`.
//! * **handrim** trials with SmartWheel kinetics (`force`, `moment` in the hub frame,
//!   `wheel_angle`): the signal is `|F|` (N) or the propulsive moment `Mz·sign` (N·m; the sign by
//!   wheel side, `mz_sign_right`/`mz_sign_left`), detected with [`crate::cycles::detect_cycles`]
//!   (Kinetics Toolkit semantics). With `remove_offsets` the dynamic offsets
//!   `a sin θ + b cos θ + c` of every force and moment component are fitted on the recoveries of
//!   a first detection (shrunk by `offset_margin_s` at both ends) against `wheel_angle`, removed,
//!   and the cycles detected again. The tangential force is `Mz·sign / handrim_radius_m`.
//!   Section `[cycles.handrim]`.
//! * **handrim** trials with markers only: the hand–rim contact rule
//!   [`crate::cycles::kinematic`] on the hand and axle markers of the trial's `force_side`
//!   (default right). Section `[cycles.kinematic]`.
//!
//! Cycles touching a trial edge (no following push, or a push at the first sample, or a push
//! whose rearmost/foremost point lies outside the data) and cycles with a NaN sample of the
//! rule's signals anywhere from push onset to end are dropped and counted (`dropped_edge`,
//! `dropped_gap`).
//!
//! Outputs in derived/<subject>/cycles/:
//! * `<trial>.cycles.parquet` + `.csv`: one row per kept cycle ([`crate::cycles::stats`]):
//!   `index, push_onset_s, recovery_onset_s, end_s, cycle_time_s, push_time_s, push_percent,
//!   recovery_time_s, recovery_percent, push_angle_rad` (lever: lever excursion; SmartWheel: wheel
//!   angle travelled; markers only: NaN), `peak_/mean_tangential_force_n, peak_/mean_total_force_n,
//!   peak_/mean_moment_nm` (during the push; lever moment = sensor Mz about the sensor origin,
//!   SmartWheel = propulsive Mz about the hub; NaN without kinetics), `cadence_cpm` (60 / cycle time).
//! * `<trial>.curves.parquet`: the rule's signals time-normalised per cycle (`cycle`, `percent`
//!   0..100 on `curve_points` points, one column per signal with its unit).
//! * `stats.parquet` + `.csv`: per trial and over all the subject's propulsion trials (`trial =
//!   "all"`): cycle counts, drop counts, `mean_<metric>` and `sd_<metric>` (sample SD).

use super::{Outputs, Plan, Stage, StageCtx, StageError, preprocess};
use crate::config::{Trial, TrialKind};
use crate::cycles::lever::{LeverRule, lever_cycles};
use crate::cycles::stats::{self, CycleSignals, CycleStats, StatsGroup};
use crate::cycles::{Cycle, CycleRule, KinematicRule, contact_trace, detect_cycles, handrim_contacts, remove_offsets};
use crate::parquet_io::read_header;
use crate::series::{Samples, TimeSeries};
use crate::tables::Table;
use crate::types::{Interface, Side};
use polars::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};

pub struct CyclesStage;

pub const NAME: &str = "cycles";

/// The `[cycles]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CyclesConfig {
    /// Lever rule (`[cycles.lever]`).
    pub lever: LeverConfig,
    /// SmartWheel handrim rule (`[cycles.handrim]`).
    pub handrim: HandrimConfig,
    /// Marker-only handrim rule (`[cycles.kinematic]`).
    pub kinematic: KinematicConfig,
    /// Points per time-normalised cycle curve, 0 % and 100 % included (default 101, at most 1001).
    pub curve_points: usize,
}

impl Default for CyclesConfig {
    fn default() -> Self {
        CyclesConfig {
            lever: LeverConfig::default(),
            handrim: HandrimConfig::default(),
            kinematic: KinematicConfig::default(),
            curve_points: 101,
        }
    }
}

/// `[cycles.lever]`: see [`crate::cycles::lever`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LeverConfig {
    /// Lever angular velocity a drive sample needs, rad/s (default 0.1).
    pub min_velocity_rad_s: f64,
    /// Tangential force (lever sensor +y) a drive sample needs, N (default 10).
    pub min_force_n: f64,
    /// Shortest push, s (default 0.1).
    pub min_push_s: f64,
    /// Shortest recovery, s; shorter ones merge the pushes around them (default 0.1).
    pub min_recovery_s: f64,
}

impl Default for LeverConfig {
    fn default() -> Self {
        let r = LeverRule::default();
        LeverConfig {
            min_velocity_rad_s: r.min_velocity_rad_s,
            min_force_n: r.min_force_n,
            min_push_s: r.min_push_s,
            min_recovery_s: r.min_recovery_s,
        }
    }
}

impl LeverConfig {
    pub fn rule(&self) -> LeverRule {
        LeverRule {
            min_velocity_rad_s: self.min_velocity_rad_s,
            min_force_n: self.min_force_n,
            min_push_s: self.min_push_s,
            min_recovery_s: self.min_recovery_s,
        }
    }
}

/// The signal a SmartWheel trial's cycles are detected on.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum HandrimSignal {
    /// `|F|` of the hub force, N.
    TotalForce,
    /// Propulsive moment `Mz · sign`, N·m.
    Mz,
}

/// `[cycles.handrim]`: thresholds in the unit of `signal` (N for `total_force`, N·m for `mz`),
/// durations in s. The defaults are the Kinetics Toolkit tutorial's rule for |F|; for `mz` the
/// fei-nta notes use 2 / 1 N·m, min push 0.1 s, peak >= 5 N·m.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HandrimConfig {
    /// `total_force` (default) or `mz`.
    pub signal: HandrimSignal,
    /// A push starts at the first sample >= this (default 10).
    pub push_threshold: f64,
    /// The recovery starts at the first sample <= this (default 5).
    pub recovery_threshold: f64,
    /// Shortest push, s (default 0.2).
    pub min_push_s: f64,
    /// Shortest recovery, s (default 0.2).
    pub min_recovery_s: f64,
    /// Longest push, s (default none).
    pub max_push_s: Option<f64>,
    /// Longest recovery, s (default none).
    pub max_recovery_s: Option<f64>,
    /// Smallest push peak (default 45).
    pub min_push_peak: Option<f64>,
    /// Largest push peak (default none).
    pub max_push_peak: Option<f64>,
    /// Remove SmartWheel dynamic offsets before the final detection (default true).
    pub remove_offsets: bool,
    /// Recovery samples this close to a push (s) are left out of the offset fit (default 0.05).
    pub offset_margin_s: f64,
    /// Handrim radius converting the propulsive moment to a tangential force, m (default 0.265).
    pub handrim_radius_m: f64,
    /// Sign making a right wheel's Mz positive when pushing forward (default -1).
    pub mz_sign_right: f64,
    /// Sign making a left wheel's Mz positive when pushing forward (default +1).
    pub mz_sign_left: f64,
}

impl Default for HandrimConfig {
    fn default() -> Self {
        let r = CycleRule::KTK_TUTORIAL;
        HandrimConfig {
            signal: HandrimSignal::TotalForce,
            push_threshold: r.push_threshold,
            recovery_threshold: r.recovery_threshold,
            min_push_s: r.min_push_s,
            min_recovery_s: r.min_recovery_s,
            max_push_s: r.max_push_s,
            max_recovery_s: r.max_recovery_s,
            min_push_peak: r.min_push_peak,
            max_push_peak: r.max_push_peak,
            remove_offsets: true,
            offset_margin_s: 0.05,
            handrim_radius_m: 0.265,
            mz_sign_right: -1.0,
            mz_sign_left: 1.0,
        }
    }
}

impl HandrimConfig {
    pub fn rule(&self) -> CycleRule {
        CycleRule {
            push_threshold: self.push_threshold,
            recovery_threshold: self.recovery_threshold,
            min_push_s: self.min_push_s,
            min_recovery_s: self.min_recovery_s,
            max_push_s: self.max_push_s,
            max_recovery_s: self.max_recovery_s,
            min_push_peak: self.min_push_peak,
            max_push_peak: self.max_push_peak,
        }
    }
}

/// `[cycles.kinematic]`: marker names and the contact rule of [`crate::cycles::kinematic`]
/// (lengths m, speeds rad/s, times s, cutoff Hz); defaults from the fei-nta notes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicConfig {
    /// Hand marker (3rd metacarpal head) of the right side (default "R3M").
    pub hand_marker_right: String,
    /// Hand marker of the left side (default "L3M").
    pub hand_marker_left: String,
    /// Wheel-axle marker of the right side (default "RW").
    pub axle_marker_right: String,
    /// Wheel-axle marker of the left side (default "LW").
    pub axle_marker_left: String,
    /// Default 0.25 m.
    pub min_radius_m: f64,
    /// Default 0.36 m.
    pub max_radius_m: f64,
    /// Default 0.305 m.
    pub wheel_radius_m: f64,
    /// Default 1 rad/s.
    pub speed_tolerance_rad_s: f64,
    /// Default 6 Hz.
    pub cutoff_hz: f64,
    /// Default 0.05 s.
    pub max_gap_s: f64,
    /// Default 0.1 s.
    pub min_contact_s: f64,
}

impl Default for KinematicConfig {
    fn default() -> Self {
        let r = KinematicRule::default();
        KinematicConfig {
            hand_marker_right: "R3M".into(),
            hand_marker_left: "L3M".into(),
            axle_marker_right: "RW".into(),
            axle_marker_left: "LW".into(),
            min_radius_m: r.min_radius_m,
            max_radius_m: r.max_radius_m,
            wheel_radius_m: r.wheel_radius_m,
            speed_tolerance_rad_s: r.speed_tolerance_rad_s,
            cutoff_hz: r.cutoff_hz,
            max_gap_s: r.max_gap_s,
            min_contact_s: r.min_contact_s,
        }
    }
}

impl KinematicConfig {
    pub fn rule(&self) -> KinematicRule {
        KinematicRule {
            min_radius_m: self.min_radius_m,
            max_radius_m: self.max_radius_m,
            wheel_radius_m: self.wheel_radius_m,
            speed_tolerance_rad_s: self.speed_tolerance_rad_s,
            cutoff_hz: self.cutoff_hz,
            max_gap_s: self.max_gap_s,
            min_contact_s: self.min_contact_s,
        }
    }
}

fn check(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(format!("cycles.{key} = {v} must be within {lo}..{hi}"))
    }
}

impl CyclesConfig {
    /// Checks the section; the message names the key (`cycles.<table>.<key>`).
    pub fn validate(&self) -> Result<(), String> {
        let l = &self.lever;
        check("lever.min_velocity_rad_s", l.min_velocity_rad_s, 1e-9, 100.0)?;
        check("lever.min_force_n", l.min_force_n, -1e4, 1e4)?;
        check("lever.min_push_s", l.min_push_s, 0.0, 60.0)?;
        check("lever.min_recovery_s", l.min_recovery_s, 0.0, 60.0)?;
        let h = &self.handrim;
        check("handrim.push_threshold", h.push_threshold, -1e6, 1e6)?;
        check("handrim.recovery_threshold", h.recovery_threshold, -1e6, h.push_threshold)?;
        check("handrim.min_push_s", h.min_push_s, 0.0, 60.0)?;
        check("handrim.min_recovery_s", h.min_recovery_s, 0.0, 60.0)?;
        for (k, v) in [
            ("handrim.max_push_s", h.max_push_s),
            ("handrim.max_recovery_s", h.max_recovery_s),
            ("handrim.min_push_peak", h.min_push_peak),
            ("handrim.max_push_peak", h.max_push_peak),
        ] {
            if let Some(v) = v {
                check(k, v, -1e6, 1e6)?;
            }
        }
        check("handrim.offset_margin_s", h.offset_margin_s, 0.0, 10.0)?;
        check("handrim.handrim_radius_m", h.handrim_radius_m, 0.05, 1.0)?;
        for (k, v) in [("handrim.mz_sign_right", h.mz_sign_right), ("handrim.mz_sign_left", h.mz_sign_left)] {
            if v != 1.0 && v != -1.0 {
                return Err(format!("cycles.{k} = {v} must be 1 or -1"));
            }
        }
        let k = &self.kinematic;
        for (key, name) in [
            ("hand_marker_right", &k.hand_marker_right),
            ("hand_marker_left", &k.hand_marker_left),
            ("axle_marker_right", &k.axle_marker_right),
            ("axle_marker_left", &k.axle_marker_left),
        ] {
            if name.is_empty() {
                return Err(format!("cycles.kinematic.{key} must not be empty"));
            }
        }
        check("kinematic.min_radius_m", k.min_radius_m, 0.0, 2.0)?;
        check("kinematic.max_radius_m", k.max_radius_m, k.min_radius_m, 2.0)?;
        check("kinematic.wheel_radius_m", k.wheel_radius_m, 0.05, 1.0)?;
        check("kinematic.speed_tolerance_rad_s", k.speed_tolerance_rad_s, 0.0, 1e3)?;
        check("kinematic.cutoff_hz", k.cutoff_hz, 0.0, 1e4)?;
        check("kinematic.max_gap_s", k.max_gap_s, 0.0, 60.0)?;
        check("kinematic.min_contact_s", k.min_contact_s, 0.0, 60.0)?;
        if !(2..=1001).contains(&self.curve_points) {
            return Err(format!("cycles.curve_points = {} must be within 2..1001", self.curve_points));
        }
        Ok(())
    }
}

/// derived/<subject>/cycles/<trial>.cycles.parquet (the `.csv` beside it has the same rows).
pub fn cycles_path(ctx: &StageCtx, trial: &str) -> PathBuf {
    ctx.out_path(NAME, &format!("{trial}.cycles.parquet"))
}

/// derived/<subject>/cycles/<trial>.curves.parquet.
pub fn curves_path(ctx: &StageCtx, trial: &str) -> PathBuf {
    ctx.out_path(NAME, &format!("{trial}.curves.parquet"))
}

/// derived/<subject>/cycles/stats.parquet (the `.csv` beside it has the same rows).
pub fn stats_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(NAME, "stats.parquet")
}

/// The trials this stage processes: kind `propulsion`.
pub fn propulsion_trials<'a>(ctx: &StageCtx<'a>) -> impl Iterator<Item = &'a Trial> + 'a {
    let subject: &'a crate::config::Subject = ctx.subject;
    subject.trials.iter().filter(|t| t.kind == TrialKind::Propulsion)
}

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

/// Reads only the named channels (those present) of a propel series Parquet file, so a long
/// trial's other columns are never loaded.
pub fn read_channels(path: &Path, names: &[&str]) -> Result<TimeSeries, StageError> {
    let mut ts = read_header(path).map_err(err)?;
    ts.channels.retain(|c| names.contains(&c.name.as_str()));
    let mut cols = Vec::new();
    for ch in &ts.channels {
        match ch.samples {
            Samples::Point(_) => cols.extend(["x", "y", "z"].iter().map(|a| format!("{}.{a}", ch.name))),
            Samples::Scalar(_) => cols.push(ch.name.clone()),
        }
    }
    let p = path.display().to_string();
    if cols.is_empty() {
        for ch in &mut ts.channels {
            ch.samples = Samples::Scalar(Vec::new());
        }
        return Ok(ts);
    }
    let file = std::fs::File::open(path).map_err(|e| StageError::new(format!("{p}: {e}")))?;
    let df =
        ParquetReader::new(file).with_columns(Some(cols)).finish().map_err(|e| StageError::new(format!("{p}: {e}")))?;
    if df.height() != ts.len {
        return Err(StageError::new(format!("{p}: {} rows read, the metadata says {}", df.height(), ts.len)));
    }
    let column = |name: &str| -> Result<Vec<f64>, StageError> {
        let c = df.column(name).map_err(|_| StageError::new(format!("{p}: missing column {name}")))?;
        let f = c.f64().map_err(|_| StageError::new(format!("{p}: column {name} is not Float64")))?;
        Ok(f.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
    };
    for ch in &mut ts.channels {
        ch.samples = match ch.samples {
            Samples::Point(_) => {
                let x = column(&format!("{}.x", ch.name))?;
                let y = column(&format!("{}.y", ch.name))?;
                let z = column(&format!("{}.z", ch.name))?;
                Samples::Point(x.iter().zip(&y).zip(&z).map(|((a, b), c)| [*a, *b, *c]).collect())
            }
            Samples::Scalar(_) => Samples::Scalar(column(&ch.name)?),
        };
    }
    Ok(ts)
}

fn scalar(ts: &TimeSeries, name: &str) -> Option<Vec<f64>> {
    match &ts.channel(name)?.samples {
        Samples::Scalar(v) => Some(v.clone()),
        Samples::Point(_) => None,
    }
}

fn point(ts: &TimeSeries, name: &str) -> Option<Vec<[f64; 3]>> {
    match &ts.channel(name)?.samples {
        Samples::Point(v) => Some(v.clone()),
        Samples::Scalar(_) => None,
    }
}

/// The cycles of one trial and what was dropped.
#[derive(Debug, Clone)]
pub struct TrialCycles {
    pub trial: String,
    /// "lever", "handrim_kinetic" or "handrim_kinematic".
    pub rule: &'static str,
    /// Statistics of the kept cycles, `index` 0.. in time order.
    pub cycles: Vec<CycleStats>,
    pub dropped_edge: usize,
    pub dropped_gap: usize,
    /// Time-normalised curves of the rule's signals.
    pub curves: Table,
    /// What was done (offset fits, ...).
    pub notes: Vec<String>,
}

/// Whether every sample of every signal from the one at or before `t0_s` to the one at or after
/// `t1_s` (s) is finite (and inside the data).
fn span_finite(signals: &[&[f64]], rate_hz: f64, start_s: f64, t0_s: f64, t1_s: f64) -> bool {
    let u0 = ((t0_s - start_s) * rate_hz + 1e-9).floor();
    let u1 = ((t1_s - start_s) * rate_hz - 1e-9).ceil();
    if !(u0.is_finite() && u1.is_finite()) || u0 < 0.0 || u1 < u0 {
        return false;
    }
    let (a, b) = (u0 as usize, u1 as usize);
    signals.iter().all(|s| s.get(a..=b).is_some_and(|w| w.iter().all(|v| v.is_finite())))
}

/// Keeps the complete cycles of `found`, counting the dropped ones.
struct Kept {
    cycles: Vec<(usize, Cycle)>,
    edge: usize,
    gap: usize,
}

fn keep(found: &[Cycle], gap_signals: &[&[f64]], rate_hz: f64, start_s: f64) -> Kept {
    let mut k = Kept { cycles: Vec::new(), edge: 0, gap: 0 };
    for c in found {
        let Some(end) = c.end_s else {
            k.edge += 1;
            continue;
        };
        if c.push_start_s <= start_s + 0.5 / rate_hz {
            k.edge += 1;
            continue;
        }
        if !span_finite(gap_signals, rate_hz, start_s, c.push_start_s, end) {
            k.gap += 1;
            continue;
        }
        k.cycles.push((k.cycles.len(), *c));
    }
    k
}

/// Finds and measures the cycles of one propulsion trial from its preprocess output `path`.
/// `trial` gives the interface and side; errors name the trial, the file and what is missing.
pub fn trial_cycles(path: &Path, trial: &Trial, cfg: &CyclesConfig) -> Result<TrialCycles, StageError> {
    let side = trial.force_side.unwrap_or(Side::Right);
    let kc = &cfg.kinematic;
    let (hand, axle) = match side {
        Side::Right => (kc.hand_marker_right.as_str(), kc.axle_marker_right.as_str()),
        Side::Left => (kc.hand_marker_left.as_str(), kc.axle_marker_left.as_str()),
    };
    let ts = read_channels(path, &["lever_angle", "force", "moment", "wheel_angle", hand, axle])?;
    let (rate, start) = (ts.rate_hz, ts.start_s);
    let missing =
        |what: &str| StageError::new(format!("trial {}: {} has no {what} channel", trial.name, path.display()));
    let mut notes = Vec::new();
    let n_pts = cfg.curve_points;
    let finish = |rule: &'static str,
                  kept: Kept,
                  extra_edge: usize,
                  extra_gap: usize,
                  sig: CycleSignals,
                  curves: &[(&str, &[f64])],
                  notes: Vec<String>|
     -> Result<TrialCycles, StageError> {
        let cycles: Vec<CycleStats> = kept.cycles.iter().filter_map(|(i, c)| stats::cycle_stats(*i, c, &sig)).collect();
        let curves =
            stats::curves_table(&format!("{} cycle curves", trial.name), &kept.cycles, curves, rate, start, n_pts)
                .map_err(err)?;
        Ok(TrialCycles {
            trial: trial.name.clone(),
            rule,
            cycles,
            dropped_edge: kept.edge + extra_edge,
            dropped_gap: kept.gap + extra_gap,
            curves,
            notes,
        })
    };
    match trial.interface {
        Interface::Lever => {
            let angle = scalar(&ts, "lever_angle").ok_or_else(|| missing("`lever_angle`"))?;
            let force = point(&ts, "force").ok_or_else(|| missing("`force`"))?;
            let ft: Vec<f64> = force.iter().map(|f| f[1]).collect();
            let fmag: Vec<f64> = force.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).collect();
            let mz: Option<Vec<f64>> = point(&ts, "moment").map(|m| m.iter().map(|v| v[2]).collect());
            let found = lever_cycles(&angle, &ft, rate, start, &cfg.lever.rule());
            let kept = keep(&found.cycles, &[&angle, &fmag], rate, start);
            let sig = CycleSignals {
                rate_hz: rate,
                start_s: start,
                angle_rad: Some(&angle),
                tangential_n: Some(&ft),
                total_force_n: Some(&fmag),
                moment_nm: mz.as_deref(),
            };
            let mut curves: Vec<(&str, &[f64])> =
                vec![("lever_angle_rad", &angle), ("tangential_force_n", &ft), ("total_force_n", &fmag)];
            if let Some(m) = &mz {
                curves.push(("moment_nm", m));
            }
            finish("lever", kept, found.dropped_edge, found.dropped_gap, sig, &curves, notes)
        }
        Interface::Handrim if ts.channel("moment").is_some() => {
            let hc = &cfg.handrim;
            let mut force = point(&ts, "force").ok_or_else(|| missing("`force`"))?;
            let mut moment = point(&ts, "moment").ok_or_else(|| missing("`moment`"))?;
            let theta = scalar(&ts, "wheel_angle");
            let sign = match side {
                Side::Right => hc.mz_sign_right,
                Side::Left => hc.mz_sign_left,
            };
            let signal = |f: &[[f64; 3]], m: &[[f64; 3]]| -> Vec<f64> {
                match hc.signal {
                    HandrimSignal::TotalForce => {
                        f.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).collect()
                    }
                    HandrimSignal::Mz => m.iter().map(|v| sign * v[2]).collect(),
                }
            };
            let rule = hc.rule();
            if hc.remove_offsets {
                match &theta {
                    None => notes.push("no wheel_angle channel: offsets not removed".into()),
                    Some(th) => {
                        let first = detect_cycles(&signal(&force, &moment), rate, start, &rule);
                        let mut mask = vec![false; force.len()];
                        for c in &first {
                            if let Some(e) = c.end_s {
                                let a =
                                    ((c.recovery_start_s + hc.offset_margin_s - start) * rate).ceil().max(0.0) as usize;
                                let b = ((e - hc.offset_margin_s - start) * rate).floor().max(0.0) as usize;
                                mask.iter_mut().take(b.saturating_add(1)).skip(a).for_each(|m| *m = true);
                            }
                        }
                        let n_mask = mask.iter().filter(|m| **m).count();
                        let mut fixed = 0;
                        for (arr, name) in [(&mut force, "F"), (&mut moment, "M")] {
                            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                                let y: Vec<f64> = arr.iter().map(|v| v[k]).collect();
                                match remove_offsets(&y, th, &mask) {
                                    Some(clean) => {
                                        arr.iter_mut().zip(clean).for_each(|(v, c)| v[k] = c);
                                        fixed += 1;
                                    }
                                    None => {
                                        notes.push(format!("{name}{axis}: offsets could not be fitted (kept as is)"))
                                    }
                                }
                            }
                        }
                        notes.push(format!(
                            "dynamic offsets removed from {fixed} of 6 components, fitted on {n_mask} recovery samples of {} first-pass cycles",
                            first.len()
                        ));
                    }
                }
            }
            let sig_v = signal(&force, &moment);
            let found = detect_cycles(&sig_v, rate, start, &rule);
            let kept = keep(&found, &[&sig_v], rate, start);
            let mprop: Vec<f64> = moment.iter().map(|v| sign * v[2]).collect();
            let ft: Vec<f64> = mprop.iter().map(|m| m / hc.handrim_radius_m).collect();
            let fmag: Vec<f64> = force.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).collect();
            let sig = CycleSignals {
                rate_hz: rate,
                start_s: start,
                angle_rad: theta.as_deref(),
                tangential_n: Some(&ft),
                total_force_n: Some(&fmag),
                moment_nm: Some(&mprop),
            };
            let curves: Vec<(&str, &[f64])> =
                vec![("total_force_n", &fmag), ("moment_nm", &mprop), ("tangential_force_n", &ft)];
            finish("handrim_kinetic", kept, 0, 0, sig, &curves, notes)
        }
        Interface::Handrim => {
            let h = point(&ts, hand).ok_or_else(|| missing(&format!("hand marker `{hand}`")))?;
            let a = point(&ts, axle).ok_or_else(|| missing(&format!("axle marker `{axle}`")))?;
            let rule = kc.rule();
            let found = handrim_contacts(&h, &a, rate, start, &rule);
            let comps: Vec<Vec<f64>> = (0..2)
                .flat_map(|k| [h.iter().map(|p| p[k]).collect::<Vec<f64>>(), a.iter().map(|p| p[k]).collect()])
                .collect();
            let refs: Vec<&[f64]> = comps.iter().map(|v| v.as_slice()).collect();
            let kept = keep(&found, &refs, rate, start);
            let tr = contact_trace(&h, &a, rate, &rule);
            let sig = CycleSignals {
                rate_hz: rate,
                start_s: start,
                angle_rad: None,
                tangential_n: None,
                total_force_n: None,
                moment_nm: None,
            };
            let curves: Vec<(&str, &[f64])> = vec![
                ("hand_radius_m", &tr.radius_m),
                ("hand_speed_rad_s", &tr.hand_rad_s),
                ("wheel_speed_rad_s", &tr.wheel_rad_s),
            ];
            notes.push(format!("marker-only contact rule on {hand} and {axle}"));
            finish("handrim_kinematic", kept, 0, 0, sig, &curves, notes)
        }
    }
}

/// The per-cycle table of one trial, with its subject, trial and rule in the metadata.
pub fn trial_table(subject: &str, tc: &TrialCycles) -> Result<Table, StageError> {
    let mut t = stats::cycles_table(&format!("{subject} {} cycles", tc.trial), &tc.cycles).map_err(err)?;
    t.meta.insert("subject".into(), subject.into());
    t.meta.insert("trial".into(), tc.trial.clone());
    t.meta.insert("rule".into(), tc.rule.into());
    t.meta.insert("dropped_edge".into(), tc.dropped_edge.to_string());
    t.meta.insert("dropped_gap".into(), tc.dropped_gap.to_string());
    t.meta.insert("notes".into(), json!(tc.notes).to_string());
    Ok(t)
}

/// The subject's statistics table: one row per trial and one `all` row over every trial's cycles.
pub fn subject_stats(subject: &str, trials: &[TrialCycles]) -> Result<Table, StageError> {
    let all: Vec<CycleStats> = trials.iter().flat_map(|t| t.cycles.iter().copied()).collect();
    let mut groups: Vec<StatsGroup> = trials
        .iter()
        .map(|t| StatsGroup {
            label: t.trial.clone(),
            cycles: &t.cycles,
            dropped_edge: t.dropped_edge,
            dropped_gap: t.dropped_gap,
        })
        .collect();
    groups.push(StatsGroup {
        label: "all".into(),
        cycles: &all,
        dropped_edge: trials.iter().map(|t| t.dropped_edge).sum(),
        dropped_gap: trials.iter().map(|t| t.dropped_gap).sum(),
    });
    let mut t = stats::stats_table(&format!("{subject} cycle statistics"), &groups).map_err(err)?;
    t.meta.insert("subject".into(), subject.into());
    Ok(t)
}

impl Stage for CyclesStage {
    fn name(&self) -> &'static str {
        NAME
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[preprocess::NAME]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let inputs = propulsion_trials(ctx).map(|t| preprocess::output_path(ctx, &t.name)).collect();
        let trials: Vec<serde_json::Value> = propulsion_trials(ctx)
            .map(|t| json!({"name": t.name, "interface": t.interface, "force_side": t.force_side}))
            .collect();
        Ok(Plan { inputs, config: json!({"cycles": ctx.cfg.cycles, "trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError> {
        let sid = &ctx.subject.id;
        let mut done = Vec::new();
        for t in propulsion_trials(ctx) {
            let tc = trial_cycles(&preprocess::output_path(ctx, &t.name), t, &ctx.cfg.cycles)?;
            let table = trial_table(sid, &tc)?;
            let pq = cycles_path(ctx, &t.name);
            out.write(pq.clone(), |tmp| table.write_parquet(tmp).map_err(err))?;
            out.write_bytes(pq.with_extension("csv"), table.to_csv().as_bytes())?;
            let mut curves = tc.curves.clone();
            curves.meta.insert("subject".into(), sid.clone());
            curves.meta.insert("trial".into(), t.name.clone());
            out.write(curves_path(ctx, &t.name), |tmp| curves.write_parquet(tmp).map_err(err))?;
            done.push(tc);
        }
        let st = subject_stats(sid, &done)?;
        let sp = stats_path(ctx);
        out.write(sp.clone(), |tmp| st.write_parquet(tmp).map_err(err))?;
        out.write_bytes(sp.with_extension("csv"), st.to_csv().as_bytes())?;
        let n: usize = done.iter().map(|t| t.cycles.len()).sum();
        let dropped: usize = done.iter().map(|t| t.dropped_edge + t.dropped_gap).sum();
        let mean = |f: fn(&CycleStats) -> f64| {
            let v: Vec<f64> = done.iter().flat_map(|t| t.cycles.iter().map(f)).collect();
            crate::tables::mean_sd(&v).0
        };
        Ok(format!(
            "{} trials, {n} cycles ({dropped} dropped), cycle {:.3} s, push {:.1} %",
            done.len(),
            mean(|c| c.cycle_time_s),
            mean(|c| c.push_percent)
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::{ReadOptions, read_path};

    fn shared(rel: &str) -> Option<PathBuf> {
        let p = PathBuf::from(format!("{}/../shared/data/{rel}", env!("CARGO_MANIFEST_DIR")));
        if p.exists() {
            Some(p)
        } else {
            eprintln!("skipped: {} not found", p.display());
            None
        }
    }

    fn trial(interface: Interface, side: Side) -> Trial {
        Trial {
            name: "t".into(),
            kind: TrialKind::Propulsion,
            interface,
            markers: None,
            forces: None,
            force_side: Some(side),
            sync_offset_s: None,
            sync_event: None,
            axes: None,
        }
    }

    /// A recording's stream written as a propel Parquet file in a temporary folder.
    fn as_parquet(src: &Path, stream: &str, tag: &str) -> PathBuf {
        let rec = read_path(src, &ReadOptions::default()).expect("read");
        let ts = rec.stream(stream).expect("stream");
        let dir = std::env::temp_dir().join(format!("propel-cycles-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.parquet");
        crate::parquet_io::write_timeseries(ts, &p).unwrap();
        p
    }

    /// fei-nta trial 2, right SmartWheel, |Mz| rule of the data notes: push onsets 0.88, 1.93,
    /// 2.93, 3.87, 4.88 s.
    #[test]
    fn smartwheel_mz_rule_with_offsets() {
        let Some(src) = shared("fei-nta-propulsion/day2/trial-02/SW2-02.csv") else { return };
        let p = as_parquet(&src, "kinetics", "sw");
        let cfg = CyclesConfig {
            handrim: HandrimConfig {
                signal: HandrimSignal::Mz,
                push_threshold: 2.0,
                recovery_threshold: 1.0,
                min_push_s: 0.1,
                min_recovery_s: 0.2,
                min_push_peak: Some(5.0),
                ..HandrimConfig::default()
            },
            ..CyclesConfig::default()
        };
        let tc = trial_cycles(&p, &trial(Interface::Handrim, Side::Right), &cfg).unwrap();
        eprintln!("{:?} {:?}", tc.notes, tc.cycles.iter().map(|c| c.push_onset_s).collect::<Vec<_>>());
        assert_eq!(tc.rule, "handrim_kinetic");
        assert!(tc.notes.iter().any(|n| n.contains("6 of 6")), "{:?}", tc.notes);
        let want = [0.88, 1.93, 2.93, 3.87, 4.88];
        assert!(tc.cycles.len() >= want.len(), "{:?}", tc.cycles);
        for (c, w) in tc.cycles.iter().zip(want) {
            assert!((c.push_onset_s - w).abs() <= 0.03, "{c:?}");
            // Propulsive moment positive on the right wheel after the sign correction.
            assert!(c.peak_moment_nm > 5.0 && c.push_angle_rad > 0.0, "{c:?}");
            assert!((c.cadence_cpm - 60.0 / c.cycle_time_s).abs() < 1e-9);
        }
        assert_eq!(tc.curves.n_rows(), tc.cycles.len() * 101);
        std::fs::remove_dir_all(p.parent().unwrap()).ok();
    }

    /// fei-nta trial 2 markers only (R3M, RW): contact onsets 2.53, 3.53, 4.59, 5.57, 6.53 s.
    #[test]
    fn marker_only_handrim_rule() {
        let Some(src) = shared("fei-nta-propulsion/day2/trial-02/wc2.trc") else { return };
        let p = as_parquet(&src, "markers", "trc");
        let tc = trial_cycles(&p, &trial(Interface::Handrim, Side::Right), &CyclesConfig::default()).unwrap();
        eprintln!("{:?} edge {} gap {}", tc.cycles, tc.dropped_edge, tc.dropped_gap);
        assert_eq!(tc.rule, "handrim_kinematic");
        let want = [2.53, 3.53, 4.59, 5.57, 6.53];
        assert!(!tc.cycles.is_empty());
        for c in &tc.cycles {
            assert!(want.iter().any(|w| (c.push_onset_s - w).abs() <= 0.1), "{c:?}");
            assert!(c.peak_total_force_n.is_nan());
        }
        assert_eq!(tc.curves.n_rows(), tc.cycles.len() * 101);
        // Wrong marker names: an error naming the channel.
        let mut cfg = CyclesConfig::default();
        cfg.kinematic.hand_marker_right = "NOPE".into();
        let e = trial_cycles(&p, &trial(Interface::Handrim, Side::Right), &cfg).unwrap_err();
        assert!(e.0.contains("NOPE"), "{e}");
        // A lever trial on this file lacks its channels.
        let e = trial_cycles(&p, &trial(Interface::Lever, Side::Right), &cfg).unwrap_err();
        assert!(e.0.contains("lever_angle"), "{e}");
        std::fs::remove_dir_all(p.parent().unwrap()).ok();
    }

    /// The three Stage impls through the runner's own execute/evaluate (the stages are not in
    /// `all_stages` yet) on a small generated sample; the truth torques stand in for the id output.
    #[test]
    fn stages_run_and_cache_on_a_small_sample() {
        use crate::stages::manifest::{Hasher, Manifest};
        use crate::stages::{Action, Freshness, RunOptions, envelopes, evaluate, execute, group, run_subject};
        let dir = std::env::temp_dir().join(format!("propel-cycles-stage-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        crate::synth::write_sample(&dir, &crate::synth::SampleOptions::small()).unwrap();
        let cfg = crate::config::Config::load(&dir.join("pipeline.toml")).unwrap();
        for s in &cfg.subjects {
            let opts = RunOptions { stages: vec!["preprocess".into()], force: false };
            let o = run_subject(&cfg, s, &opts, &|_| {});
            assert!(o.iter().all(|x| matches!(x.action, Action::Ran(_))), "{o:?}");
            let ctx = StageCtx { cfg: &cfg, subject: s, dir: cfg.derived_dir().join(&s.id) };
            let mut manifest = Manifest::load(&ctx.dir);
            let mut hasher = Hasher::new(manifest.known_records());
            let plan = CyclesStage.plan(&ctx).unwrap();
            let a = execute(&CyclesStage, &ctx, plan, &mut manifest, &mut hasher);
            let Action::Ran(summary) = &a else { panic!("{a:?}") };
            eprintln!("{}: {summary}", s.id);
            assert!(summary.contains("1 trials") && !summary.contains(" 0 cycles"), "{summary}");
            let f = evaluate(&CyclesStage, &ctx, manifest.stages.get(NAME), &mut hasher).0;
            assert_eq!(f, Freshness::Fresh);
            for f in [
                "propulsion.cycles.parquet",
                "propulsion.cycles.csv",
                "propulsion.curves.parquet",
                "stats.parquet",
                "stats.csv",
            ] {
                assert!(ctx.out_path(NAME, f).exists(), "{f}");
            }
            // Envelopes: without an id output the stage cannot run; with it, it runs and is fresh.
            let plan = envelopes::EnvelopesStage.plan(&ctx).unwrap();
            assert!(matches!(
                execute(&envelopes::EnvelopesStage, &ctx, plan, &mut manifest, &mut hasher),
                Action::Failed(_)
            ));
            let id = envelopes::id_path(&ctx, "propulsion");
            std::fs::create_dir_all(id.parent().unwrap()).unwrap();
            std::fs::copy(dir.join(format!("raw/{}/propulsion.truth.parquet", s.id)), &id).unwrap();
            let plan = envelopes::EnvelopesStage.plan(&ctx).unwrap();
            let a = execute(&envelopes::EnvelopesStage, &ctx, plan, &mut manifest, &mut hasher);
            assert!(matches!(&a, Action::Ran(x) if x.starts_with("14 joints")), "{a:?}");
            let f = evaluate(&envelopes::EnvelopesStage, &ctx, manifest.stages.get(envelopes::NAME), &mut hasher).0;
            assert_eq!(f, Freshness::Fresh);
            let md = std::fs::read_to_string(envelopes::summary_path(&ctx).with_extension("md")).unwrap();
            assert!(md.contains("| elbow_flex_r |"), "{md}");
            // A config change makes cycles stale.
            let mut cfg2 = cfg.clone();
            cfg2.cycles.lever.min_force_n = 20.0;
            let ctx2 = StageCtx { cfg: &cfg2, subject: s, dir: ctx.dir.clone() };
            let f = evaluate(&CyclesStage, &ctx2, manifest.stages.get(NAME), &mut hasher).0;
            assert!(matches!(&f, Freshness::Stale(w) if w.iter().any(|x| x.contains("lever.min_force_n"))), "{f:?}");
        }
        let g = group::run_group(&cfg, false).unwrap().unwrap();
        assert!(g.contains("group of 2") && g.contains("table1 with 14 joints"), "{g}");
        assert_eq!(group::run_group(&cfg, false).unwrap().as_deref(), Some("group: fresh"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn config_validation_names_keys() {
        assert!(CyclesConfig::default().validate().is_ok());
        let mut c = CyclesConfig::default();
        c.lever.min_velocity_rad_s = 0.0;
        assert!(c.validate().unwrap_err().contains("cycles.lever.min_velocity_rad_s"));
        let mut c = CyclesConfig::default();
        c.handrim.recovery_threshold = 20.0;
        assert!(c.validate().unwrap_err().contains("cycles.handrim.recovery_threshold"));
        let mut c = CyclesConfig::default();
        c.handrim.mz_sign_left = 0.5;
        assert!(c.validate().unwrap_err().contains("mz_sign_left"));
        let c: CyclesConfig = toml::from_str("curve_points = 51\n[lever]\nmin_force_n = 20.0\n").unwrap();
        assert_eq!((c.curve_points, c.lever.min_force_n, c.lever.min_push_s), (51, 20.0, 0.1));
        assert!(toml::from_str::<CyclesConfig>("[lever]\nmin_forc_n = 1.0\n").is_err());
    }
}
