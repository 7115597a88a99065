//! `ingest`: reads each trial's recordings (markers, forces) into derived Parquet,
//! in SI units and the ISB frame, with what the reader did in the provenance.
//!
//! Outputs per trial, in derived/<subject>/ingest/:
//! `<trial>.markers.parquet` (marker stream), `<trial>.analog.parquet` (C3D analog
//! channels, when present), `<trial>.forces.parquet` (lever sensor or SmartWheel
//! stream), `<trial>.baseline.parquet` (the trial's `offsets_from` SmartWheel recording), and
//! `<trial>.facts.json` (what the readers saw, for reports).

use super::outputs::ingest::{STAGE, analog, baseline, facts, forces, markers};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::config::{Config, Trial};
use crate::readers::{self, ReadOptions};
use crate::series::{AxisMap, Recording};
use serde_json::json;

pub struct Ingest;

/// Source-axis override from the config (None = what the file says).
pub fn axis_map(cfg: &Config, trial: &Trial) -> Option<AxisMap> {
    trial.axes.unwrap_or(cfg.ingest.axes).axis_map()
}

fn facts_json(rec: &Recording) -> serde_json::Value {
    json!({
        "format": rec.format,
        "facts": rec.facts.iter().map(|(k, v)| json!([k, v])).collect::<Vec<_>>(),
        "streams": rec.streams.iter().map(|s| json!({
            "name": s.name, "rate_hz": s.rate_hz, "samples": s.len, "channels": s.channels.len(),
            "events": s.events.len(),
        })).collect::<Vec<_>>(),
    })
}

/// Reads a force file: the recording and its first stream named one of `names` (`missing`: the
/// error when there is none).
fn force_stream(
    path: &std::path::Path,
    opts: &ReadOptions,
    names: &[&str],
    missing: &str,
) -> Result<(crate::series::Recording, crate::series::TimeSeries), StageError> {
    let rec = readers::read_path(path, opts)?;
    let ts = rec
        .streams
        .iter()
        .find(|s| names.contains(&s.name.as_str()))
        .cloned()
        .ok_or_else(|| StageError::content(path, missing))?;
    Ok((rec, ts))
}

impl Stage for Ingest {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = Vec::new();
        let mut trials = Vec::new();
        for t in &ctx.subject.trials {
            inputs.extend(t.markers.iter().map(|p| ctx.cfg.resolve(p)));
            inputs.extend(t.forces.iter().map(|p| ctx.cfg.resolve(p)));
            inputs.extend(t.offsets_from.iter().map(|p| ctx.cfg.resolve(p)));
            trials.push(json!({
                "name": t.name, "markers": t.markers, "forces": t.forces,
                "force_side": t.force_side, "axes": t.axes, "offsets_from": t.offsets_from,
            }));
        }
        Ok(Plan { inputs, config: json!({ "ingest": ctx.cfg.ingest, "trials": trials }) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = ctx.cfg;
        let mut n_files = 0;
        for t in &ctx.subject.trials {
            let opts = ReadOptions { axes: axis_map(cfg, t), smartwheel_rate_hz: Some(cfg.ingest.smartwheel_rate_hz) };
            let mut seen = serde_json::Map::new();
            if let Some(m) = &t.markers {
                let path = inputs.path(cfg.resolve(m))?;
                let is_c3d = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("c3d"));
                let rec = if is_c3d {
                    ingest_c3d_streaming(ctx, t, &path, opts.axes, out)?
                } else {
                    let rec = readers::read_path(&path, &opts)?;
                    let mut m = rec
                        .stream("markers")
                        .cloned()
                        .ok_or_else(|| StageError::content(&path, "no marker data in this file"))?;
                    tag(&mut m, ctx, t);
                    out.write_timeseries(markers(ctx, &t.name), &m)?;
                    if let Some(a) = rec.stream("analog").filter(|a| !a.channels.is_empty()) {
                        let mut a = a.clone();
                        tag(&mut a, ctx, t);
                        out.write_timeseries(analog(ctx, &t.name), &a)?;
                    }
                    rec
                };
                seen.insert("markers".into(), facts_json(&rec));
                n_files += 1;
            }
            if let Some(f) = &t.forces {
                let path = inputs.path(cfg.resolve(f))?;
                let (rec, mut kinetics) =
                    force_stream(&path, &opts, &["lever", "kinetics"], "no force data in this file")?;
                if let Some(side) = t.force_side {
                    kinetics.meta.insert("side".into(), side.name().to_string());
                }
                tag(&mut kinetics, ctx, t);
                out.write_timeseries(forces(ctx, &t.name), &kinetics)?;
                seen.insert("forces".into(), facts_json(&rec));
                n_files += 1;
            }
            if let Some(b) = &t.offsets_from {
                let path = inputs.path(cfg.resolve(b))?;
                let (rec, mut kinetics) =
                    force_stream(&path, &opts, &["kinetics"], "offsets_from: no SmartWheel kinetics in this file")?;
                tag(&mut kinetics, ctx, t);
                out.write_timeseries(baseline(ctx, &t.name), &kinetics)?;
                seen.insert("offsets_from".into(), facts_json(&rec));
                n_files += 1;
            }
            out.write_json(facts(ctx, &t.name), &serde_json::Value::Object(seen))?;
        }
        Ok(format!("{} trials, {n_files} files read", ctx.subject.trials.len()))
    }
}

/// Frames per block when streaming a C3D file (also the Parquet row-group size).
pub const C3D_BLOCK_FRAMES: usize = 32_768;

fn tag(ts: &mut crate::series::TimeSeries, ctx: &StageCtx, t: &Trial) {
    ts.meta.insert("trial".into(), t.name.clone());
    ts.meta.insert("subject".into(), ctx.subject.id.clone());
}

/// Reads a C3D file block by block into the markers (and analog) Parquet outputs, so
/// memory is bounded by the block size whatever the trial length. Returns the
/// recording header (facts, no samples).
fn ingest_c3d_streaming(
    ctx: &StageCtx,
    t: &Trial,
    path: &std::path::Path,
    axes: Option<AxisMap>,
    out: &mut Outputs,
) -> Result<Recording, StageError> {
    use crate::parquet_io::SeriesWriter;
    use crate::readers::c3d::C3dStream;
    let mut stream = C3dStream::open(path)?;
    let header = stream.recording_header(axes);
    let mut mh = header
        .stream("markers")
        .filter(|m| !m.channels.is_empty())
        .cloned()
        .ok_or_else(|| StageError::content(path, "no marker data in this file"))?;
    tag(&mut mh, ctx, t);
    let mut mw = SeriesWriter::create(&out.reserve(markers(ctx, &t.name))?, &mh)?;
    let mut aw = match header.stream("analog").filter(|a| !a.channels.is_empty()) {
        Some(a) => {
            let mut a = a.clone();
            tag(&mut a, ctx, t);
            Some(SeriesWriter::create(&out.reserve(analog(ctx, &t.name))?, &a)?)
        }
        None => None,
    };
    while let Some(block) = stream.next_block(C3D_BLOCK_FRAMES, axes)? {
        for s in block {
            match s.name.as_str() {
                "markers" => mw.write_chunk(&s)?,
                "analog" => {
                    if let Some(w) = aw.as_mut() {
                        w.write_chunk(&s)?;
                    }
                }
                _ => {}
            }
        }
    }
    mw.finish()?;
    if let Some(w) = aw {
        w.finish()?;
    }
    Ok(header)
}
