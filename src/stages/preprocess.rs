//! `preprocess`: per trial, fills short gaps (cubic spline), leaves longer gaps NaN,
//! low-pass filters with a zero-lag Butterworth (cutoff per signal kind, corrected for
//! the two passes; or chosen by Winter's residual analysis), resamples markers and
//! forces to one time base and aligns the force clock to the marker clock by the
//! config's sync offset or a sync event.
//!
//! Order per channel: gap fill -> filter (each finite run separately) -> resample
//! (cubic). Filtering before resampling also serves as the anti-alias filter.
//!
//! Long trials are processed in chunks of [`CHUNK_S`] seconds of output, each read
//! with [`PAD_S`] seconds of margin on both sides, so memory stays bounded whatever
//! the trial length. The margin is far longer than the filters' impulse responses
//! (a 2nd-order 1 Hz Butterworth decays below 1e-6 within 3 s) and the interpolation
//! supports, so chunked output equals whole-trial output to rounding; trials shorter
//! than one chunk are processed whole.
//!
//! Output: derived/<subject>/preprocess/<trial>.parquet (stream "trial": marker
//! channels, then force channels) and <trial>.report.json (gaps filled and left,
//! cutoffs, sync offset).

use super::outputs::{
    ingest,
    preprocess::{STAGE, report, series},
};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::config::Trial;
use crate::parquet_io::{SeriesWriter, read_header, read_rows};
use crate::preprocess::{ChannelConditioner, PreprocessConfig, sync_offset};
use crate::series::{Event, TimeSeries};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

pub struct Preprocess;

/// Output seconds per chunk.
pub const CHUNK_S: f64 = 120.0;
/// Margin read on each side of a chunk, s.
pub const PAD_S: f64 = 5.0;

impl Stage for Preprocess {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[ingest::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = Vec::new();
        let mut trials = Vec::new();
        for t in &ctx.subject.trials {
            if t.markers.is_some() {
                inputs.push(ingest::markers(ctx, &t.name));
            }
            if t.forces.is_some() {
                inputs.push(ingest::forces(ctx, &t.name));
            }
            trials.push(json!({"name": t.name, "sync_offset_s": t.sync_offset_s, "sync_event": t.sync_event}));
        }
        Ok(Plan { inputs, config: json!({"preprocess": ctx.cfg.preprocess, "trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let pp = &ctx.cfg.preprocess;
        let mut rows = 0;
        for t in &ctx.subject.trials {
            let m = t.markers.as_ref().map(|_| inputs.path(ingest::markers(ctx, &t.name))).transpose()?;
            let f = t.forces.as_ref().map(|_| inputs.path(ingest::forces(ctx, &t.name))).transpose()?;
            let mut trial_report = None;
            out.write(series(ctx, &t.name), |tmp| {
                let r = preprocess_trial(m.as_deref(), f.as_deref(), t, pp, tmp)?;
                rows += r.rows;
                trial_report = Some(r);
                Ok(())
            })?;
            out.write_json(report(ctx, &t.name), &trial_report.map(|r| r.json).unwrap_or_default())?;
        }
        Ok(format!("{} trials, {rows} rows", ctx.subject.trials.len()))
    }
}

/// What preprocessing did to one trial.
pub struct TrialReport {
    pub rows: usize,
    pub json: serde_json::Value,
}

/// Processes one trial from its ingest files into `out_path` (Parquet, streamed), in
/// chunks of [`CHUNK_S`] seconds.
pub fn preprocess_trial(
    markers: Option<&Path>,
    forces: Option<&Path>,
    trial: &Trial,
    pp: &PreprocessConfig,
    out_path: &Path,
) -> Result<TrialReport, StageError> {
    preprocess_trial_chunked(markers, forces, trial, pp, out_path, CHUNK_S, PAD_S)
}

/// [`preprocess_trial`] with a chosen chunk length and margin in s (tests use short
/// chunks to check that chunking does not change the result).
pub fn preprocess_trial_chunked(
    markers: Option<&Path>,
    forces: Option<&Path>,
    trial: &Trial,
    pp: &PreprocessConfig,
    out_path: &Path,
    chunk_s: f64,
    pad_s: f64,
) -> Result<TrialReport, StageError> {
    let mh = markers.map(read_header).transpose()?;
    let fh = forces.map(read_header).transpose()?;
    let (offset, sync_note) = sync_offset(
        trial.sync_offset_s,
        trial.sync_event.as_deref(),
        mh.as_ref().map(|h| h.events.as_slice()),
        fh.as_ref().map(|h| h.events.as_slice()),
    )
    .map_err(|e| StageError::from(e).in_trial(&trial.name))?;
    // The time base: the marker stream's span (or the force stream's), at resample_hz or the source rate.
    let Some(base) = mh.as_ref().or(fh.as_ref()) else {
        let e =
            crate::settings::SettingError::new("trial.markers", "a trial needs a marker file, a force file or both");
        return Err(StageError::from(e).in_trial(&trial.name));
    };
    let base_offset = if mh.is_some() { 0.0 } else { offset };
    let rate = if pp.resample_hz > 0.0 { pp.resample_hz } else { base.rate_hz };
    let t0 = base.start_s + base_offset;
    let span = base.duration_s();
    let n_out = if base.len == 0 { 0 } else { (span * rate + 1e-9).floor() as usize + 1 };

    let mut header = TimeSeries::new("trial", rate, t0, n_out);
    header.frame = base.frame.clone();
    let mut names_used = std::collections::BTreeSet::new();
    let mut sources: Vec<(&TimeSeries, f64, &Path)> = Vec::new();
    if let (Some(h), Some(p)) = (&mh, markers) {
        sources.push((h, 0.0, p));
    }
    if let (Some(h), Some(p)) = (&fh, forces) {
        sources.push((h, offset, p));
    }
    for (h, off, _) in &sources {
        for ch in &h.channels {
            let mut c = ch.clone();
            if !names_used.insert(c.name.clone()) {
                c.name = format!("{}.{}", h.name, c.name);
                names_used.insert(c.name.clone());
            }
            header.channels.push(c);
        }
        for e in &h.events {
            header.events.push(Event { name: e.name.clone(), time_s: e.time_s + off });
        }
        header.provenance.extend(h.provenance.iter().map(|p| format!("[{}] {p}", h.name)));
        for (k, v) in &h.meta {
            header.meta.insert(format!("{}.{k}", h.name), v.clone());
        }
    }
    header.provenance.push(sync_note.clone());
    let mut plans: Vec<Option<ChannelConditioner>> = (0..header.channels.len()).map(|_| None).collect();
    let steps = pp.describe(rate, t0);
    header.provenance.push(steps);

    let mut writer = SeriesWriter::create(out_path, &header)?;
    let chunk_rows = ((chunk_s * rate) as usize).max(1);
    let mut a = 0;
    while a < n_out {
        let b = (a + chunk_rows).min(n_out);
        let ta = t0 + a as f64 / rate;
        let tb = t0 + (b - 1) as f64 / rate;
        let mut chunk = TimeSeries::new("trial", rate, ta, b - a);
        let mut ci = 0;
        for (h, off, path) in &sources {
            // Source rows covering [ta - PAD, tb + PAD] in the source clock.
            let whole = h.len as f64 <= (chunk_s + 2.0 * pad_s) * h.rate_hz;
            let (s0, s1) = if whole {
                (0, h.len)
            } else {
                let first = ((ta - off - pad_s - h.start_s) * h.rate_hz).floor().max(0.0) as usize;
                let last = (((tb - off + pad_s - h.start_s) * h.rate_hz).ceil().max(0.0) as usize + 1).min(h.len);
                (first.min(h.len), last)
            };
            let src = read_rows(path, s0, s1 - s0)?;
            let src_start = src.start_s + off;
            for ch in &src.channels {
                let plan = plans[ci].get_or_insert_with(|| ChannelConditioner::new(ch, src.rate_hz, pp));
                let processed = plan
                    .condition(ch, src.rate_hz, src_start, pp, rate, ta, b - a)
                    .map_err(|e| StageError::from(e).in_trial(&trial.name))?;
                let mut c = header.channels[ci].clone();
                c.samples = processed;
                chunk.push(c);
                ci += 1;
            }
        }
        writer.write_chunk(&chunk)?;
        a = b;
    }
    let rows = writer.finish()?;
    let channels: BTreeMap<String, serde_json::Value> = header
        .channels
        .iter()
        .zip(&plans)
        .map(|(c, p)| {
            let (fc, filled, left) = p.as_ref().map_or((0.0, 0, 0), |p| (p.cutoff_hz, p.filled, p.left_missing));
            (c.name.clone(), json!({"cutoff_hz": fc, "samples_filled": filled, "samples_left_missing": left}))
        })
        .collect();
    Ok(TrialReport {
        rows,
        json: json!({
            "trial": trial.name, "rate_hz": rate, "start_s": t0, "rows": rows,
            "sync": sync_note, "sync_offset_s": offset, "channels": channels,
        }),
    })
}
