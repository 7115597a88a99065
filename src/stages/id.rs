//! `id`: joint torques by inverse dynamics ([`crate::kinetics::inverse_dynamics`]: RNEA with the
//! measured lever load at the hands) for every propulsion trial with a marker file.
//!
//! Inputs: the subject's model (derived/<s>/model/model.urdf, ISB gravity), the trial's joint
//! angles (derived/<s>/ik/<trial>.parquet) and, when the trial has a force file and
//! `[id] external_load = "measured"`, its preprocess output (derived/<s>/preprocess/<trial>.parquet:
//! `force`, `moment`, `lever_angle` on the marker time base after sync). For a handrim trial
//! (`interface = "handrim"`) the same preprocess file holds the SmartWheel's `force` and `moment`
//! (hub frame, synced) and the markers (lab frame): [`handrim_input`] takes the axle and hand
//! markers of `[id.handrim]` and, with `[ik] frame = "thorax"`, moves them (and the chair axes)
//! into the per-frame thorax frame the angles are in ([`crate::ik::thorax::thorax_poses`]); the
//! domain ([`crate::kinetics::inverse_dynamics::inverse_dynamics_with`]) does the rest. The trial is read and
//! solved in chunks of [`CHUNK_ROWS`] rows with [`PAD_S`] margins (bounded memory), reading only
//! the channels it uses.
//!
//! Outputs, in derived/<s>/id/: `<trial>.parquet` (the channels of
//! [`crate::kinetics::inverse_dynamics`], stream "id") and `<trial>.report.json` (load source per
//! side, NaN frames, per-joint torque range, chunks), and for OpenSim's InverseDynamicsTool with
//! the subject's model.osim: `<trial>.kinematics.mot` (the filtered angles the torques belong to,
//! degrees) and `<trial>.external_loads.mot` + `.xml` (the hand loads applied).

use super::outputs::{
    id::{STAGE, external_loads_mot, external_loads_xml, kinematics_mot, report, torques},
    ik, model, preprocess,
};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError, TrialContext};
use crate::config::Trial;
use crate::ik::config::IkFrame;
use crate::kinetics::KineticsError;
use crate::kinetics::handrim_load::{HandrimConfig, chair_axes};
use crate::kinetics::inverse_dynamics::{
    ExternalLoad, HandrimInput, IdConfig, LoadInput, inverse_dynamics, inverse_dynamics_with, minmax,
};
use crate::model::Model;
use crate::series::{Channel, Samples, TimeSeries, marker_label};
use crate::types::{Interface, Side};
use nalgebra::{Matrix3, Vector3};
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
        4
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
            trials.push(json!({
                "name": t.name, "force_side": t.force_side, "forces": t.forces.is_some(), "interface": t.interface,
            }));
        }
        let ik = &ctx.cfg.ik;
        Ok(Plan {
            inputs,
            config: json!({"id": cfg, "trials": trials, "ik_frame": ik.frame, "thorax_markers": ik.thorax_markers}),
        })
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
            let kind = match t.interface {
                Interface::Lever => LoadKind::Lever,
                Interface::Handrim => LoadKind::Handrim(thorax_markers(ctx)),
            };
            let mut r = inverse_dynamics_file(&model, &angles, loads.as_deref(), kind, t.force_side, cfg, &meta, &tmp)
                .in_trial(&t.name)?;
            r["subject"] = json!(ctx.subject.id);
            r["trial"] = json!(t.name);
            opensim_files(ctx, &model, &t.name, &tmp, out)?;
            frames += r["frames"].as_u64().unwrap_or(0) as usize;
            nan += r["frames_with_nan_torques"].as_u64().unwrap_or(0) as usize;
            trials += 1;
            out.write_json(report(ctx, &t.name), &r)?;
        }
        Ok(format!("{trials} trials, {frames} frames, {nan} with NaN torques"))
    }
}

/// The trial's inverse dynamics as OpenSim's InverseDynamicsTool takes it, beside the torques:
/// the filtered angles (`.kinematics.mot`, the state the torques belong to; run the tool with no
/// further filter) and the hand loads (`.external_loads.mot` + `.xml`, [`crate::report::export`]),
/// for the subject's `model.osim`, both over the longest run of frames where the angles and every
/// known hand load are finite.
fn opensim_files(
    ctx: &StageCtx,
    model: &crate::model::Model,
    trial: &str,
    torques_tmp: &Path,
    out: &mut Outputs,
) -> Result<(), StageError> {
    use crate::report::export::{angles_mot_rows, external_loads, longest_finite_run};
    use crate::series::Samples;
    // Only the channels the files need: the angles and the hand loads.
    let header = crate::parquet_io::read_header(torques_tmp)?;
    let wanted: Vec<&str> = header
        .channels
        .iter()
        .map(|c| c.name.as_str())
        .filter(|n| n.starts_with("q.") || n.starts_with("hand_force_") || n.starts_with("hand_moment_"))
        .collect();
    let ts = crate::parquet_io::read_channels(torques_tmp, &wanted)?;
    // One gap-free run of the angles and of every known hand load (OpenSim stops at a NaN row).
    let mut cols: Vec<&[f64]> = Vec::new();
    let mut split: Vec<Vec<f64>> = Vec::new();
    for c in &ts.channels {
        match &c.samples {
            Samples::Scalar(v) if c.name.starts_with("q.") => cols.push(v),
            Samples::Point(p) if p.iter().any(|x| x[0].is_finite()) => {
                split.extend((0..3).map(|k| p.iter().map(|x| x[k]).collect::<Vec<f64>>()));
            }
            _ => {}
        }
    }
    cols.extend(split.iter().map(Vec::as_slice));
    let rows = longest_finite_run(&cols, ts.len);
    let title = format!("{} {trial} inverse-dynamics kinematics", ctx.subject.id);
    if let Some(mot) = angles_mot_rows(&title, &ts, rows.clone()) {
        out.write_bytes(kinematics_mot(ctx, trial), mot.as_bytes())?;
    }
    let data = external_loads_mot(ctx, trial);
    let datafile = data.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let title = format!("{} {trial} hand loads", ctx.subject.id);
    if let Some(files) = external_loads(&title, &ts, model, &datafile, rows) {
        out.write_bytes(data, files.mot.as_bytes())?;
        out.write_bytes(external_loads_xml(ctx, trial), files.xml.as_bytes())?;
    }
    Ok(())
}

/// The thorax landmarks of `[ik]` when the angles are in the thorax frame, else None.
fn thorax_markers(ctx: &StageCtx) -> Option<[String; 4]> {
    (ctx.cfg.ik.frame == IkFrame::Thorax).then(|| ctx.cfg.ik.thorax_markers.clone())
}

/// What the trial's force file is.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadKind {
    /// A lever sensor (`force`, `moment`, `lever_angle`).
    Lever,
    /// A SmartWheel (`force`, `moment` in the hub frame) with the markers; the thorax landmarks
    /// (IJ, PX, C7, T8 labels) when the angles are in the thorax frame.
    Handrim(Option<[String; 4]>),
}

/// The channel of `header` standing for marker `label` (exactly, or `Subject:label`).
fn marker_channel(header: &TimeSeries, label: &str) -> Option<String> {
    let is_point = |c: &&Channel| matches!(c.samples, Samples::Point(_));
    let chans = || header.channels.iter().filter(is_point);
    chans()
        .find(|c| c.name == label)
        .or_else(|| chans().find(|c| marker_label(&c.name) == label))
        .map(|c| c.name.clone())
}

/// The preprocess channels a handrim trial needs: (force, moment, axle r/l, hand, thorax x4).
struct HandrimChannels {
    axle: [Option<String>; 2],
    hand: Option<String>,
    thorax: Option<[String; 4]>,
}

impl HandrimChannels {
    fn resolve(
        header: &TimeSeries,
        side: Side,
        cfg: &HandrimConfig,
        thorax: &Option<[String; 4]>,
    ) -> Result<Self, StageError> {
        let need = |label: &str, what: &'static str| {
            marker_channel(header, label).ok_or_else(|| KineticsError::NoChannel { what, name: label.to_string() })
        };
        let mut axle = [None, None];
        for (k, s) in [Side::Right, Side::Left].into_iter().enumerate() {
            if let Some(l) = cfg.axle_marker(s) {
                axle[k] = Some(need(l, "id.handrim axle marker")?);
            }
        }
        let hand = cfg.hand_marker(side).map(|l| need(l, "id.handrim hand marker")).transpose()?;
        let thorax = match thorax {
            Some(t) => {
                let mut out = t.clone();
                for (o, l) in out.iter_mut().zip(t) {
                    *o = need(l, "ik.thorax_markers (handrim points into the thorax frame)")?;
                }
                Some(out)
            }
            None => None,
        };
        Ok(HandrimChannels { axle, hand, thorax })
    }

    fn names(&self) -> Vec<String> {
        let mut v = vec!["force".to_string(), "moment".to_string()];
        v.extend(self.axle.iter().flatten().cloned());
        v.extend(self.hand.iter().cloned());
        v.extend(self.thorax.iter().flatten().cloned());
        v
    }
}

/// The handrim input of one wheel from a preprocess series `pre` (SmartWheel `force`/`moment`
/// in the hub frame, markers in the lab frame, m; channel names as resolved): the axle, chair
/// axes and hand point per frame in the model's world. Chair axes: from both axle markers and
/// the lab's up (+Y), else the lab axes; without an axle marker of this side, the configured
/// axle and the world axes. `thorax` = Some: the model's world is the per-frame thorax frame
/// (frames without one are NaN).
fn handrim_input(
    pre: &TimeSeries,
    side: Side,
    cfg: &HandrimConfig,
    ch: &HandrimChannels,
) -> Result<HandrimInput, StageError> {
    let n = pre.len;
    let pts = |name: &str, what: &'static str| -> Result<&[[f64; 3]], KineticsError> {
        match pre.point(name) {
            Some(v) if v.len() == n => Ok(v),
            _ => Err(KineticsError::NoChannel { what, name: name.to_string() }),
        }
    };
    let force = pts("force", "handrim loads")?.to_vec();
    let moment = pts("moment", "handrim loads")?.to_vec();
    let nan = [f64::NAN; 3];
    let axle: Vec<Option<&[[f64; 3]]>> = ch
        .axle
        .iter()
        .map(|a| a.as_deref().map(|a| pts(a, "id.handrim axle marker")).transpose())
        .collect::<Result<_, _>>()?;
    let own = axle[if side == Side::Right { 0 } else { 1 }];
    let hand = ch.hand.as_deref().map(|h| pts(h, "id.handrim hand marker")).transpose()?;
    let poses = match &ch.thorax {
        Some(t) => Some(crate::ik::thorax::thorax_poses(pre, [0, 1, 2, 3].map(|k| t[k].as_str()))?),
        None => None,
    };
    let nan_axes = Matrix3::from_element(f64::NAN);
    let (mut hub, mut axes, mut hand_w) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let Some(own) = own else {
            // No axle marker: the chair frame of the config, already in the model's world.
            hub.push(cfg.axle_m(side));
            axes.push(Matrix3::identity());
            hand_w.push(hand.map_or(nan, |h| to_world(&poses, i, h[i])));
            continue;
        };
        let c = match (axle[0], axle[1]) {
            (Some(r), Some(l)) => {
                chair_axes(Vector3::from(r[i]), Vector3::from(l[i]), Vector3::y()).unwrap_or(nan_axes)
            }
            _ => Matrix3::identity(),
        };
        let c = match &poses {
            Some(p) => match p[i] {
                Some((r, _)) => Matrix3::from_row_slice(&r.concat()).transpose() * c,
                None => nan_axes,
            },
            None => c,
        };
        hub.push(to_world(&poses, i, own[i]));
        axes.push(c);
        hand_w.push(hand.map_or(nan, |h| to_world(&poses, i, h[i])));
    }
    Ok(HandrimInput {
        side,
        force_hub: force,
        moment_hub: moment,
        hub,
        axes,
        hand: hand_w,
        geometry: cfg.geometry(side),
    })
}

/// [`handrim_input`] of a series (the preprocess output of a handrim trial, or any series with
/// those channels): the markers of `cfg` and the `thorax` landmarks (when the angles are in the
/// thorax frame) resolved by label first. Errors name a missing channel.
pub fn handrim_input_of(
    pre: &TimeSeries,
    side: Side,
    cfg: &HandrimConfig,
    thorax: Option<[String; 4]>,
) -> Result<HandrimInput, StageError> {
    let ch = HandrimChannels::resolve(pre, side, cfg, &thorax)?;
    handrim_input(pre, side, cfg, &ch)
}

/// A lab point (m) in the model's world at frame `i`: itself, or its thorax-frame coordinates.
fn to_world(poses: &Option<Vec<Option<crate::ik::thorax::Pose>>>, i: usize, p: [f64; 3]) -> [f64; 3] {
    match poses {
        None => p,
        Some(v) => match v[i] {
            Some((r, o)) => crate::ik::thorax::to_local(&r, o, p),
            None => [f64::NAN; 3],
        },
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
#[allow(clippy::too_many_arguments)]
pub fn inverse_dynamics_file(
    model: &Model,
    ik: &Path,
    loads: Option<&Path>,
    kind: LoadKind,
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
    // The channels to read from the loads file, and for a handrim trial the resolved markers.
    let rim = match (&kind, loads) {
        (LoadKind::Handrim(thorax), Some(p)) => {
            let side = force_side.ok_or(KineticsError::NoForceSide)?;
            let h = crate::parquet_io::read_header(p)?;
            Some((side, HandrimChannels::resolve(&h, side, &cfg.handrim, thorax)?))
        }
        _ => None,
    };
    let load_names: Vec<String> = match &rim {
        Some((_, ch)) => ch.names(),
        None => ["force", "moment", "lever_angle"].map(String::from).to_vec(),
    };
    let load_refs: Vec<&str> = load_names.iter().map(String::as_str).collect();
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
            Some(p) => Some(crate::parquet_io::read_rows_of(p, a, b - a, Some(&load_refs))?),
            None => None,
        };
        let (ts, r) = match (&rim, &l) {
            (Some((side, ch)), Some(l)) => {
                check_time_base(l, &q)?;
                let input = handrim_input(l, *side, &cfg.handrim, ch)?;
                inverse_dynamics_with(model, &q, LoadInput::Handrim(&input), cfg)?
            }
            _ => inverse_dynamics(model, &q, l.as_ref(), force_side, cfg)?,
        };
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

/// The loads on the angles' time base (the check the lever path does in the domain).
fn check_time_base(l: &TimeSeries, q: &TimeSeries) -> Result<(), KineticsError> {
    let rate = q.rate_hz;
    let same_rate = (l.rate_hz - rate).abs() <= 1e-9 * rate.abs().max(1.0);
    let same_start = (l.start_s - q.start_s).abs() <= 0.5 / rate.abs().max(1e-9);
    if l.len != q.len || !same_rate || !same_start {
        return Err(KineticsError::TimeBases {
            loads: (l.len, l.rate_hz, l.start_s),
            angles: (q.len, rate, q.start_s),
        });
    }
    Ok(())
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

    /// A handrim trial through plan/run: the SmartWheel reading of a known rim force at the top
    /// of a rim below the right pendulum's grip (axle markers RW/LW, hand marker R3M, lab frame).
    #[test]
    fn stage_runs_a_handrim_trial() {
        let dir = std::env::temp_dir().join(format!("propel_id_stage_rim_{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        let text = r#"
[[subject]]
id = "S10"
sex = "male"
height_m = 1.80
mass_kg = 75.0
handle_distance_m = 0.37

  [[subject.trial]]
  name = "rim"
  kind = "propulsion"
  interface = "handrim"
  markers = "raw/S10/rim.trc"
  forces = "raw/S10/SW.csv"
  force_side = "right"
"#;
        let cfg = crate::config::Config::from_str_at(text, &dir.join("pipeline.toml"), &dir).unwrap();
        let ctx = StageCtx::new(&cfg, &cfg.subjects[0]);
        let urdf = model::urdf(&ctx);
        std::fs::create_dir_all(urdf.parent().unwrap()).unwrap();
        let (l, r) = (0.3, cfg.id.handrim.rim_radius_m);
        std::fs::write(&urdf, two_pendulums_urdf(1.0, l)).unwrap();
        let p = ik::angles(&ctx, "rim");
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        let n = 60;
        crate::parquet_io::write_timeseries(&q_series(n, 100.0, |_| [0.0, 0.0]), &p).unwrap();
        // Preprocess output: markers (m, lab) and the hub-frame load (right wheel: hub x = −X).
        let mut pre = TimeSeries::new("trial", 100.0, 0.0, n);
        let hub = [0.0, -l - r, 0.2];
        let pt = |name: &str, v: [f64; 3], kind| Channel::point(name, kind, "m", "m", vec![v; n]);
        pre.push(pt("S10:RW", hub, ChannelKind::Marker));
        pre.push(pt("S10:LW", [0.0, -l - r, -0.2], ChannelKind::Marker));
        pre.push(pt("S10:R3M", [0.0, -l + 0.05, 0.23], ChannelKind::Marker));
        pre.push(Channel::point("force", ChannelKind::Force, "N", "N", vec![[-30.0, -10.0, 0.0]; n]));
        pre.push(Channel::point("moment", ChannelKind::Moment, "N·m", "N·m", vec![[0.0, 0.0, -30.0 * r]; n]));
        let pp = preprocess::series(&ctx, "rim");
        std::fs::create_dir_all(pp.parent().unwrap()).unwrap();
        crate::parquet_io::write_timeseries(&pre, &pp).unwrap();
        let plan = IdStage.plan(&ctx).unwrap();
        assert!(plan.inputs.contains(&pp));
        let mut out = Outputs::default();
        IdStage.run(&ctx, &Inputs::new(&plan), &mut out).unwrap();
        out.commit().unwrap();
        let ts = crate::parquet_io::read_timeseries(&torques(&ctx, "rim")).unwrap();
        // τ = F_x · l = 9 N·m on both (the left mirrored).
        assert!(col(&ts, "tau.j_r").iter().chain(col(&ts, "tau.j_l").iter()).all(|t| (t - 9.0).abs() < 1e-9));
        let rep: serde_json::Value = serde_json::from_slice(&std::fs::read(report(&ctx, "rim")).unwrap()).unwrap();
        assert!(rep["load"]["right"]["source"].as_str().unwrap().contains("SmartWheel"), "{rep}");
        // A configured marker that the file lacks is an error that names it.
        let mut cfg2 = cfg.clone();
        cfg2.id.handrim.hand_marker_r = "RXX".into();
        let ctx2 = StageCtx::new(&cfg2, &cfg2.subjects[0]);
        let mut out = Outputs::default();
        let e = IdStage.run(&ctx2, &Inputs::new(&IdStage.plan(&ctx2).unwrap()), &mut out).unwrap_err();
        assert!(e.to_string().contains("RXX"), "{e}");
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
            inverse_dynamics_file(&model, &qp, Some(&lp), LoadKind::Lever, Some(Side::Right), &cfg, &[("k", "v")], &op)
                .unwrap();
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
