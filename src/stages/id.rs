//! `id`: joint torques by inverse dynamics ([`crate::kinetics::inverse_dynamics`]: RNEA with the
//! measured lever load at the hands) for every propulsion trial with a marker file.
//!
//! Inputs: the subject's model (derived/<s>/model/model.urdf, ISB gravity), the trial's joint
//! angles (derived/<s>/ik/<trial>.parquet) and, when the trial has a force file and
//! `[id] external_load = "measured"`, its preprocess output (derived/<s>/preprocess/<trial>.parquet:
//! `force`, `moment`, `lever_angle` on the marker time base after sync). The trial is read and
//! solved in chunks of [`CHUNK_ROWS`] rows with [`PAD_S`] margins (bounded memory), reading only
//! the channels it uses.
//!
//! Outputs, in derived/<s>/id/: `<trial>.parquet` (the channels of
//! [`crate::kinetics::inverse_dynamics`], stream "id") and `<trial>.report.json` (load source per
//! side, NaN frames, per-joint torque range, chunks).

use super::outputs::{
    id::{STAGE, report, torques},
    ik, model, preprocess,
};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError, TrialContext};
use crate::config::Trial;
use crate::kinetics::inverse_dynamics::{ExternalLoad, IdConfig, inverse_dynamics, minmax};
use crate::model::Model;
use crate::series::{Channel, Samples, TimeSeries};
use crate::types::Side;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

pub struct IdStage;

fn uses_loads(t: &Trial, cfg: &IdConfig) -> bool {
    t.forces.is_some() && cfg.external_load == ExternalLoad::Measured
}

impl Stage for IdStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        2
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[preprocess::STAGE, model::STAGE, ik::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let cfg = &ctx.cfg.id;
        let mut inputs = vec![model::urdf(ctx)];
        let sidecar = model::markers(ctx);
        if sidecar.is_file() {
            inputs.push(sidecar);
        }
        let mut trials = Vec::new();
        for t in ctx.subject.marker_trials() {
            inputs.push(ik::angles(ctx, &t.name));
            if uses_loads(t, cfg) {
                inputs.push(preprocess::series(ctx, &t.name));
            }
            trials.push(json!({"name": t.name, "force_side": t.force_side, "forces": t.forces.is_some()}));
        }
        Ok(Plan { inputs, config: json!({"id": cfg, "trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = &ctx.cfg.id;
        let model = crate::model::urdf::load_isb_model(&inputs.path(model::urdf(ctx))?)?;
        let (mut trials, mut frames, mut nan) = (0usize, 0usize, 0usize);
        for t in ctx.subject.marker_trials() {
            let loads = if uses_loads(t, cfg) { Some(inputs.path(preprocess::series(ctx, &t.name))?) } else { None };
            let tmp = out.reserve(torques(ctx, &t.name))?;
            let meta = [("id.subject", ctx.subject.id.as_str()), ("id.trial", t.name.as_str())];
            let angles = inputs.path(ik::angles(ctx, &t.name))?;
            let mut r = inverse_dynamics_file(&model, &angles, loads.as_deref(), t.force_side, cfg, &meta, &tmp)
                .in_trial(&t.name)?;
            r["subject"] = json!(ctx.subject.id);
            r["trial"] = json!(t.name);
            frames += r["frames"].as_u64().unwrap_or(0) as usize;
            nan += r["frames_with_nan_torques"].as_u64().unwrap_or(0) as usize;
            trials += 1;
            out.write_json(report(ctx, &t.name), &r)?;
        }
        Ok(format!("{trials} trials, {frames} frames, {nan} with NaN torques"))
    }
}

/// Output rows per chunk of [`inverse_dynamics_file`].
pub const CHUNK_ROWS: usize = 12_000;
/// Margin read on each side of a chunk (s): the angle filter's transients die out well within it.
pub const PAD_S: f64 = 5.0;

/// [`inverse_dynamics`] of an ik output file (and the preprocess file with the lever loads)
/// into `out_path`, in chunks of [`CHUNK_ROWS`] rows with [`PAD_S`] margins, reading only the
/// channels it uses, so memory does not grow with the trial's length. A trial shorter than one
/// chunk is computed in one piece. `meta` entries are added to the output's metadata. Returns the
/// report (totals over the chunks).
pub fn inverse_dynamics_file(
    model: &Model,
    ik: &Path,
    loads: Option<&Path>,
    force_side: Option<Side>,
    cfg: &IdConfig,
    meta: &[(&str, &str)],
    out_path: &Path,
) -> Result<serde_json::Value, StageError> {
    let header = crate::parquet_io::read_header(ik)?;
    let n = header.len;
    let pad = (PAD_S * header.rate_hz).ceil() as usize;
    let q_names: Vec<String> = model.joint_names().map(|j| format!("q.{j}")).collect();
    let q_refs: Vec<&str> = q_names.iter().map(String::as_str).collect();
    let load_names = ["force", "moment", "lever_angle"];
    let mut writer: Option<crate::parquet_io::SeriesWriter> = None;
    let mut report = serde_json::Value::Null;
    let (mut nan_total, mut start) = (0u64, 0usize);
    let mut joint_range: BTreeMap<String, (f64, f64, u64)> = BTreeMap::new();
    let mut without_load: BTreeMap<String, u64> = BTreeMap::new();
    loop {
        let len = CHUNK_ROWS.min(n - start);
        let a = start.saturating_sub(pad);
        let b = (start + len + pad).min(n);
        let q = crate::parquet_io::read_rows_of(ik, a, b - a, Some(&q_refs))?;
        let l = match loads {
            Some(p) => Some(crate::parquet_io::read_rows_of(p, a, b - a, Some(&load_names))?),
            None => None,
        };
        let (ts, r) = inverse_dynamics(model, &q, l.as_ref(), force_side, cfg)?;
        let mut part = slice_series(&ts, start - a, len);
        for (k, v) in meta {
            part.meta.insert((*k).to_string(), (*v).to_string());
        }
        if writer.is_none() {
            writer = Some(crate::parquet_io::SeriesWriter::create(out_path, &part)?);
        }
        if let Some(w) = writer.as_mut() {
            w.write_chunk(&part)?;
        }
        for ch in &part.channels {
            if let (Some(j), Samples::Scalar(v)) = (ch.name.strip_prefix("tau."), &ch.samples) {
                let (lo, hi, nn) = minmax(v);
                let r = joint_range.entry(j.to_string()).or_insert((f64::INFINITY, f64::NEG_INFINITY, 0));
                *r = (r.0.min(lo.unwrap_or(f64::INFINITY)), r.1.max(hi.unwrap_or(f64::NEG_INFINITY)), r.2 + nn as u64);
            }
        }
        nan_total += count_nan_rows(&part);
        for side in Side::BOTH {
            let missing = match part.channel(&format!("hand_force_{}", side.letter())).map(|c| &c.samples) {
                Some(Samples::Point(v)) => v.iter().filter(|p| !p.iter().all(|x| x.is_finite())).count() as u64,
                _ => 0,
            };
            *without_load.entry(side.name().into()).or_insert(0) += missing;
        }
        if report.is_null() {
            report = r;
        }
        start += len;
        if start >= n {
            break;
        }
    }
    if let Some(w) = writer {
        w.finish()?;
    }
    report["frames"] = json!(n);
    report["start_s"] = json!(header.start_s);
    report["frames_with_nan_torques"] = json!(nan_total);
    report["chunks"] = json!(n.div_ceil(CHUNK_ROWS).max(1));
    for (j, (lo, hi, nn)) in joint_range {
        let f = |v: f64| if v.is_finite() { json!(v) } else { serde_json::Value::Null };
        report["joints"][j] = json!({"tau_min_nm": f(lo), "tau_max_nm": f(hi), "nan_frames": nn});
    }
    for (side, m) in without_load {
        if report["load"][&side].is_object() {
            report["load"][&side]["frames_without_load"] = json!(m);
        }
    }
    Ok(report)
}

/// Rows `from .. from + len` of a series (events, provenance and metadata kept).
fn slice_series(ts: &TimeSeries, from: usize, len: usize) -> TimeSeries {
    let mut out = TimeSeries::new(ts.name.clone(), ts.rate_hz, ts.start_s + from as f64 / ts.rate_hz, len);
    out.events = ts.events.clone();
    out.frame = ts.frame.clone();
    out.provenance = ts.provenance.clone();
    out.meta = ts.meta.clone();
    for ch in &ts.channels {
        let samples = match &ch.samples {
            Samples::Point(v) => Samples::Point(v[from..from + len].to_vec()),
            Samples::Scalar(v) => Samples::Scalar(v[from..from + len].to_vec()),
        };
        out.channels.push(Channel {
            name: ch.name.clone(),
            kind: ch.kind,
            unit: ch.unit.clone(),
            source_unit: ch.source_unit.clone(),
            samples,
        });
    }
    out
}

/// Rows where any `tau.` channel is NaN.
fn count_nan_rows(ts: &TimeSeries) -> u64 {
    (0..ts.len)
        .filter(|&i| {
            ts.channels
                .iter()
                .any(|c| c.name.starts_with("tau.") && matches!(&c.samples, Samples::Scalar(v) if v[i].is_nan()))
        })
        .count() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinetics::inverse_dynamics::test_support::*;
    use crate::model::GRAVITY_ISB;
    use crate::series::ChannelKind;
    use nalgebra::Vector3;
    use std::f64::consts::PI;

    /// The whole stage through plan/run/commit: one trial with lever forces, one without.
    #[test]
    fn stage_writes_its_outputs() {
        let dir = std::env::temp_dir().join(format!("propel_id_stage_{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        let text = r#"
[id]
cutoff_hz = 8.0

[[subject]]
id = "S09"
sex = "female"
height_m = 1.64
mass_kg = 58.0
handle_distance_m = 0.37

  [[subject.trial]]
  name = "push"
  kind = "propulsion"
  interface = "lever"
  markers = "raw/S09/push.c3d"
  forces = "raw/S09/push.csv"
  force_side = "right"

  [[subject.trial]]
  name = "free"
  kind = "propulsion"
  interface = "lever"
  markers = "raw/S09/free.c3d"
"#;
        let cfg = crate::config::Config::from_str_at(text, &dir.join("pipeline.toml"), &dir).unwrap();
        let ctx = StageCtx::new(&cfg, &cfg.subjects[0]);
        // The model: the two pendulums, written as the model stage would.
        let urdf = model::urdf(&ctx);
        std::fs::create_dir_all(urdf.parent().unwrap()).unwrap();
        std::fs::write(&urdf, two_pendulums_urdf(1.0, 0.3)).unwrap();
        assert_eq!(crate::model::urdf::load_isb_model(&urdf).unwrap().gravity(), Vector3::from(GRAVITY_ISB));
        for t in ["push", "free"] {
            let p = ik::angles(&ctx, t);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            crate::parquet_io::write_timeseries(&q_series(100, 100.0, |_| [0.0, 0.0]), &p).unwrap();
        }
        let pre = preprocess::series(&ctx, "push");
        std::fs::create_dir_all(pre.parent().unwrap()).unwrap();
        crate::parquet_io::write_timeseries(&loads_series(100, 100.0, 0.0, [0.0, 10.0, 0.0], [0.0, 0.0, 0.5]), &pre)
            .unwrap();
        let plan = IdStage.plan(&ctx).unwrap();
        assert_eq!(plan.inputs, vec![urdf.clone(), ik::angles(&ctx, "push"), pre, ik::angles(&ctx, "free")]);
        assert_eq!(plan.config["id"]["cutoff_hz"], 8.0);
        let mut out = Outputs::default();
        let summary = IdStage.run(&ctx, &Inputs::new(&plan), &mut out).unwrap();
        out.commit().unwrap();
        assert!(summary.starts_with("2 trials, 200 frames, 0 with NaN"), "{summary}");
        let push = crate::parquet_io::read_timeseries(&torques(&ctx, "push")).unwrap();
        assert!(col(&push, "tau.j_r").iter().all(|t| (t - 3.0).abs() < 1e-9));
        assert_eq!(push.channel("tau.j_r").unwrap().kind, ChannelKind::Moment);
        assert_eq!(push.channel("qd.j_r").unwrap().unit, "rad/s");
        assert_eq!(push.meta["id.trial"], "push");
        let free = crate::parquet_io::read_timeseries(&torques(&ctx, "free")).unwrap();
        assert!(col(&free, "tau.j_r").iter().all(|t| t.abs() < 1e-12));
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(report(&ctx, "free")).unwrap()).unwrap();
        assert!(report["load"]["right"]["source"].as_str().unwrap().contains("no hand-force recording"));
        assert_eq!(report["trial"], "free");
        assert!(report["derivatives"].as_str().unwrap().contains("8 Hz"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn chunked_file_run_equals_the_whole_trial() {
        // 300 s at 120 Hz = 36000 frames: three chunks with 5 s margins vs one call on everything.
        let (m, l) = (1.5, 0.3);
        let model = two_pendulums(m, l);
        let (n, rate) = (36_000, 120.0);
        let q = q_series(n, rate, |t| [0.5 * (2.0 * PI * 1.1 * t).sin(), 0.3 * (2.0 * PI * 0.7 * t).cos()]);
        let loads = loads_series(n, rate, 0.2, [1.0, 20.0, -2.0], [0.1, 0.0, 0.4]);
        let dir = std::env::temp_dir().join(format!("propel-id-chunks-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (qp, lp, op) = (dir.join("ik.parquet"), dir.join("pre.parquet"), dir.join("id.parquet"));
        crate::parquet_io::write_timeseries(&q, &qp).unwrap();
        crate::parquet_io::write_timeseries(&loads, &lp).unwrap();
        let cfg = IdConfig::default();
        let report =
            inverse_dynamics_file(&model, &qp, Some(&lp), Some(Side::Right), &cfg, &[("k", "v")], &op).unwrap();
        assert_eq!(report["chunks"], 3);
        assert_eq!(report["frames"], n);
        let chunked = crate::parquet_io::read_timeseries(&op).unwrap();
        let (whole, _) = inverse_dynamics(&model, &q, Some(&loads), Some(Side::Right), &cfg).unwrap();
        assert_eq!(chunked.len, n);
        assert_eq!(chunked.meta["k"], "v");
        for name in ["tau.j_r", "tau.j_l"] {
            let (a, b) = (col(&chunked, name), col(&whole, name));
            let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(worst < 1e-6, "{name}: chunked differs from whole by {worst} N·m");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
