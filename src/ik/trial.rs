//! IK over a recorded series: matching the model's markers to the recording's marker channels,
//! solving frame after frame (warm-started), and the output series and summary.
//!
//! Output channels (one row per input frame, same time base):
//! * `q.<joint>`: joint angle (rad); NaN where the joint's chain was flagged in that frame;
//! * `ik.rms_m`: RMS model-to-measured marker distance over the markers used (m);
//! * `ik.markers`: number of markers used; `ik.iterations`: LM iterations;
//! * `ik.status.<chain>`: per chain (named by its root joint), [`ChainStatus::code`]: 0 solved,
//!   1 iteration limit, 2 too few markers, 3 unobservable;
//! * `residual.<marker>`: that marker's distance to its model position (m); NaN when missing.

use super::{ChainStatus, IkError, IkSolver};
use crate::model::Model;
use crate::series::{Channel, ChannelKind, Samples, TimeSeries};
use serde_json::json;
use std::collections::BTreeMap;

pub use crate::series::marker_label;

/// For each model marker, the index of the input channel it reads (None: not in the recording).
/// A marker matches a 3-D channel named like it, or like `aliases[marker]` (a mapping from model
/// marker names to recording labels), with or without a `Subject:` prefix.
pub fn map_markers(model: &Model, ts: &TimeSeries, aliases: &BTreeMap<String, String>) -> Vec<Option<usize>> {
    model
        .markers()
        .iter()
        .map(|m| {
            let want = aliases.get(&m.name).map(String::as_str).unwrap_or(&m.name);
            ts.channels.iter().position(|c| {
                matches!(c.samples, Samples::Point(_)) && (c.name == want || marker_label(&c.name) == want)
            })
        })
        .collect()
}

/// Running totals over the frames of a trial.
#[derive(Debug, Clone, Default)]
pub struct IkTotals {
    pub frames: usize,
    /// Per chain: frames flagged (too few markers, unobservable) and at the iteration limit.
    pub flagged: Vec<usize>,
    /// Per chain: the flagged frames split by reason (too few markers; unobservable).
    pub too_few: Vec<usize>,
    pub unobservable: Vec<usize>,
    pub max_iterations: Vec<usize>,
    pub iterations: usize,
    pub fk_evals: usize,
    /// Per marker: sum of squared residuals and count of frames with a residual.
    pub sq: Vec<f64>,
    pub n: Vec<usize>,
    pub rms_sum: f64,
    pub rms_n: usize,
    pub rms_max: f64,
}

/// Solves every frame of `ts` (marker channels in m, the model's world frame) with `solver`,
/// continuing from its state (warm start across chunks). `map` from [`map_markers`].
pub fn solve_series(
    solver: &mut IkSolver,
    ts: &TimeSeries,
    map: &[Option<usize>],
    totals: &mut IkTotals,
) -> Result<TimeSeries, IkError> {
    let model = solver.model();
    let nq = model.nq();
    let nm = model.markers().len();
    let nc = solver.chains().len();
    if totals.flagged.len() != nc {
        totals.flagged = vec![0; nc];
        totals.too_few = vec![0; nc];
        totals.unobservable = vec![0; nc];
        totals.max_iterations = vec![0; nc];
        totals.sq = vec![0.0; nm];
        totals.n = vec![0; nm];
    }
    let n = ts.len;
    let mut q_out = vec![Vec::with_capacity(n); nq];
    let mut res_out = vec![Vec::with_capacity(n); nm];
    let mut status_out = vec![Vec::with_capacity(n); nc];
    let (mut rms, mut used, mut iters) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    let mut targets = vec![[f64::NAN; 3]; nm];
    for i in 0..n {
        for (k, ch) in map.iter().enumerate() {
            targets[k] = match ch.and_then(|c| ts.channels.get(c)).map(|c| &c.samples) {
                Some(Samples::Point(v)) => v.get(i).copied().unwrap_or([f64::NAN; 3]),
                _ => [f64::NAN; 3],
            };
        }
        let s = solver.solve_frame(&targets).map_err(|source| IkError::Frame { frame: i, source })?;
        for (c, st) in solver.chain_status().enumerate() {
            status_out[c].push(st.code() as f64);
            if st.flagged() {
                totals.flagged[c] += 1;
                if st == ChainStatus::TooFewMarkers {
                    totals.too_few[c] += 1;
                } else {
                    totals.unobservable[c] += 1;
                }
            } else if st == ChainStatus::MaxIterations {
                totals.max_iterations[c] += 1;
            }
        }
        let q = solver.q();
        for j in 0..nq {
            q_out[j].push(if solver.joint_estimated(j) { q[j] } else { f64::NAN });
        }
        for (k, &r) in solver.residuals().iter().enumerate() {
            res_out[k].push(r);
            if r.is_finite() {
                totals.sq[k] += r * r;
                totals.n[k] += 1;
            }
        }
        rms.push(s.rms_m);
        used.push(s.markers_used as f64);
        iters.push(s.iterations as f64);
        totals.frames += 1;
        totals.iterations += s.iterations;
        totals.fk_evals += s.fk_evals;
        if s.rms_m.is_finite() {
            totals.rms_sum += s.rms_m;
            totals.rms_n += 1;
            totals.rms_max = totals.rms_max.max(s.rms_m);
        }
    }
    let mut out = TimeSeries::new("ik", ts.rate_hz, ts.start_s, n);
    out.frame = ts.frame.clone();
    for (j, joint) in model.joints().iter().enumerate() {
        out.push(Channel::scalar(
            format!("q.{}", joint.name),
            ChannelKind::Angle,
            "rad",
            "rad",
            std::mem::take(&mut q_out[j]),
        ));
    }
    out.push(Channel::scalar("ik.rms_m", ChannelKind::Other, "m", "m", rms));
    out.push(Channel::scalar("ik.markers", ChannelKind::Other, "1", "1", used));
    out.push(Channel::scalar("ik.iterations", ChannelKind::Other, "1", "1", iters));
    for (c, ch) in solver.chains().iter().enumerate() {
        out.push(Channel::scalar(
            format!("ik.status.{}", ch.name),
            ChannelKind::Other,
            "1",
            "1",
            std::mem::take(&mut status_out[c]),
        ));
    }
    for (k, m) in model.markers().iter().enumerate() {
        out.push(Channel::scalar(
            format!("residual.{}", m.name),
            ChannelKind::Other,
            "m",
            "m",
            std::mem::take(&mut res_out[k]),
        ));
    }
    Ok(out)
}

impl IkTotals {
    /// Why frames were flagged, one line per reason: the thorax frame's missing landmarks (when
    /// the markers were fitted in the thorax frame: `thorax`, whose frames without a thorax frame
    /// are flagged on every chain as having no markers), then per chain "fewer than k markers"
    /// and "unobservable" frames. Empty when nothing was flagged.
    pub fn flag_reasons(&self, solver: &IkSolver, thorax: Option<&super::thorax::ThoraxCoverage>) -> Vec<String> {
        let mut out = Vec::new();
        let no_frame = thorax.map_or(0, |t| t.frames_without);
        if let Some(t) = thorax.filter(|t| t.frames_without > 0) {
            out.push(t.describe());
        }
        let k = solver.options().min_markers_per_chain;
        for (c, ch) in solver.chains().iter().enumerate() {
            let few = self.too_few.get(c).copied().unwrap_or(0).saturating_sub(no_frame);
            let unobs = self.unobservable.get(c).copied().unwrap_or(0);
            let mut parts = Vec::new();
            if few > 0 {
                parts.push(format!("fewer than {k} markers in {few} frames"));
            }
            if unobs > 0 {
                parts.push(format!("markers present but not determining every joint in {unobs} frames"));
            }
            if !parts.is_empty() {
                let arm = if ch.name.ends_with("_r") {
                    "right arm: "
                } else if ch.name.ends_with("_l") {
                    "left arm: "
                } else {
                    ""
                };
                out.push(format!("{arm}chain {}: {}", ch.name, parts.join(", ")));
            }
        }
        out
    }

    /// Per-marker RMS residual over the trial (m), NaN for markers never seen.
    pub fn marker_rms(&self) -> Vec<f64> {
        self.sq.iter().zip(&self.n).map(|(s, &n)| if n > 0 { (s / n as f64).sqrt() } else { f64::NAN }).collect()
    }

    /// The summary as JSON (lengths in m).
    pub fn to_json(&self, solver: &IkSolver, map: &[Option<usize>], input_labels: &[String]) -> serde_json::Value {
        let model = solver.model();
        let rms = self.marker_rms();
        let markers: BTreeMap<String, serde_json::Value> = model
            .markers()
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let label = map.get(k).copied().flatten().and_then(|c| input_labels.get(c)).cloned();
                let frames = self.n.get(k).copied().unwrap_or(0);
                (
                    m.name.clone(),
                    json!({"input_channel": label, "weight": m.weight,
                           "rms_residual_m": finite_or_null(rms.get(k).copied().unwrap_or(f64::NAN)),
                           "frames": frames}),
                )
            })
            .collect();
        let chains: Vec<serde_json::Value> = solver
            .chains()
            .iter()
            .enumerate()
            .map(|(c, ch)| {
                json!({"name": ch.name,
                       "joints": ch.joints.iter().map(|&j| model.joints()[j].name.clone()).collect::<Vec<_>>(),
                       "markers": ch.markers.len(),
                       "frames_flagged": self.flagged.get(c),
                       "frames_too_few_markers": self.too_few.get(c),
                       "frames_unobservable": self.unobservable.get(c),
                       "frames_at_iteration_limit": self.max_iterations.get(c)})
            })
            .collect();
        let f = self.frames.max(1) as f64;
        json!({
            "frames": self.frames,
            "mean_rms_m": finite_or_null(if self.rms_n > 0 { self.rms_sum / self.rms_n as f64 } else { f64::NAN }),
            "max_rms_m": finite_or_null(if self.rms_n > 0 { self.rms_max } else { f64::NAN }),
            "iterations_per_frame": self.iterations as f64 / f,
            "fk_evals_per_frame": self.fk_evals as f64 / f,
            "options": {"max_iterations": solver.options().max_iterations,
                        "first_frame_iterations": solver.options().first_frame_iterations,
                        "tolerance_rad": solver.options().tolerance_rad,
                        "min_markers_per_chain": solver.options().min_markers_per_chain,
                        "respect_limits": solver.options().respect_limits},
            "chains": chains,
            "markers": markers,
            "unmatched_markers": model.markers().iter().zip(map).filter(|(_, c)| c.is_none())
                .map(|(m, _)| m.name.clone()).collect::<Vec<_>>(),
        })
    }
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() { json!(v) } else { serde_json::Value::Null }
}
