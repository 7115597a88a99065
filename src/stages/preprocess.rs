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
//! Before conditioning, on the raw samples: SmartWheel offsets are fitted on the whole force
//! stream (or its `offsets_from` baseline) and subtracted from every chunk
//! ([`crate::preprocess::wheel_offsets`]); marker label swaps are checked over all the
//! subject's trials first (the consensus needs them all) and, with `fix_label_swaps`, the
//! marker chunks relabelled ([`crate::preprocess::labels`]).
//!
//! Output: derived/<subject>/preprocess/<trial>.parquet (stream "trial": marker
//! channels, then force channels) and <trial>.report.json (gaps filled and left,
//! cutoffs, sync offset, wheel offsets, label check).

use super::outputs::{
    ingest,
    preprocess::{STAGE, report, series},
};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::config::Trial;
use crate::parquet_io::{SeriesWriter, read_channels, read_header, read_rows};
use crate::preprocess::labels::{self, LabelCheckParams, TrialLabelCheck};
use crate::preprocess::wheel_offsets::{self, WheelOffsetsMethod};
use crate::preprocess::{ChannelConditioner, PreprocessConfig, PreprocessError, sync_offset};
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
        2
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
                if t.offsets_from.is_some() && ctx.cfg.preprocess.wheel_offsets != WheelOffsetsMethod::None {
                    inputs.push(ingest::baseline(ctx, &t.name));
                }
            }
            trials.push(json!({
                "name": t.name, "sync_offset_s": t.sync_offset_s, "sync_event": t.sync_event,
                "offsets_from": t.offsets_from,
            }));
        }
        Ok(Plan { inputs, config: json!({"preprocess": ctx.cfg.preprocess, "trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let pp = &ctx.cfg.preprocess;
        let mut rows = 0;
        let mut extras = Vec::new();
        for t in &ctx.subject.trials {
            let m = t.markers.as_ref().map(|_| inputs.path(ingest::markers(ctx, &t.name))).transpose()?;
            let f = t.forces.as_ref().map(|_| inputs.path(ingest::forces(ctx, &t.name))).transpose()?;
            let baseline = match (&f, &t.offsets_from) {
                (Some(_), Some(_)) if pp.wheel_offsets != WheelOffsetsMethod::None => {
                    Some(inputs.path(ingest::baseline(ctx, &t.name))?)
                }
                _ => None,
            };
            extras.push((m, f, TrialExtras { baseline, labels: None }));
        }
        let checks =
            check_labels(ctx.subject.trials.iter().zip(&extras).map(|(t, e)| (t.name.as_str(), e.0.as_deref())), pp)?;
        for (e, c) in extras.iter_mut().zip(checks) {
            e.2.labels = c;
        }
        for (t, (m, f, extra)) in ctx.subject.trials.iter().zip(&extras) {
            let mut trial_report = None;
            out.write(series(ctx, &t.name), |tmp| {
                let r = preprocess_trial(m.as_deref(), f.as_deref(), t, pp, extra, tmp)?;
                rows += r.rows;
                trial_report = Some(r);
                Ok(())
            })?;
            out.write_json(report(ctx, &t.name), &trial_report.map(|r| r.json).unwrap_or_default())?;
        }
        Ok(format!("{} trials, {rows} rows", ctx.subject.trials.len()))
    }
}

/// One trial's label check and the subject's groups it was checked against.
pub type TrialLabels = (TrialLabelCheck, Vec<labels::GroupCheck>);

/// What a trial's processing needs beyond its own files: the `offsets_from` baseline (ingest
/// output) and the subject-wide label check's result for it.
#[derive(Debug, Clone, Default)]
pub struct TrialExtras {
    pub baseline: Option<std::path::PathBuf>,
    pub labels: Option<TrialLabels>,
}

/// The label check of `[preprocess.segment_markers]` over the subject's marker trials (name,
/// ingest marker file), one entry per trial (None without markers or without groups).
pub fn check_labels<'a>(
    trials: impl Iterator<Item = (&'a str, Option<&'a Path>)>,
    pp: &PreprocessConfig,
) -> Result<Vec<Option<TrialLabels>>, StageError> {
    let trials: Vec<(&str, Option<&Path>)> = trials.collect();
    if pp.segment_markers.is_empty() {
        return Ok(trials.iter().map(|_| None).collect());
    }
    let names: Vec<&str> = pp.segment_markers.values().flatten().map(String::as_str).collect();
    let mut series = Vec::new();
    for (n, p) in &trials {
        if let Some(p) = p {
            series.push((*n, read_channels(p, &names)?));
        }
    }
    let named: Vec<(&str, &TimeSeries)> = series.iter().map(|(n, s)| (*n, s)).collect();
    let params = LabelCheckParams { min_gain_mm: pp.label_swap_min_mm, min_run_s: pp.label_swap_min_s };
    let res = labels::check_subject(&named, &pp.segment_markers, &params);
    let mut by_trial = res.trials.into_iter();
    Ok(trials.iter().map(|(_, p)| p.and_then(|_| by_trial.next()).map(|c| (c, res.groups.clone()))).collect())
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
    extras: &TrialExtras,
    out_path: &Path,
) -> Result<TrialReport, StageError> {
    preprocess_trial_chunked(markers, forces, trial, pp, extras, out_path, CHUNK_S, PAD_S)
}

/// [`preprocess_trial`] with a chosen chunk length and margin in s (tests use short
/// chunks to check that chunking does not change the result).
#[allow(clippy::too_many_arguments)]
pub fn preprocess_trial_chunked(
    markers: Option<&Path>,
    forces: Option<&Path>,
    trial: &Trial,
    pp: &PreprocessConfig,
    extras: &TrialExtras,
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
    // (header, clock offset, file, whether it is the marker file)
    let mut sources: Vec<(&TimeSeries, f64, &Path, bool)> = Vec::new();
    if let (Some(h), Some(p)) = (&mh, markers) {
        sources.push((h, 0.0, p, true));
    }
    if let (Some(h), Some(p)) = (&fh, forces) {
        sources.push((h, offset, p, false));
    }
    for (h, off, _, _) in &sources {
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
    let in_trial = |e: PreprocessError| StageError::from(e).in_trial(&trial.name);
    // SmartWheel offsets, fitted on the whole raw force stream (or its baseline).
    let mut wheel_json = json!({"method": "none", "why": "no force file"});
    let mut wheel = None;
    if let (Some(h), Some(p)) = (&fh, forces) {
        wheel_json = if !wheel_offsets::is_smartwheel(h) {
            json!({"method": "none", "why": "not a SmartWheel stream (no wheel_angle, force and moment)"})
        } else if pp.wheel_offsets == WheelOffsetsMethod::None {
            json!({"method": "none", "why": "[preprocess] wheel_offsets = \"none\""})
        } else {
            if pp.wheel_offsets == WheelOffsetsMethod::Baseline && extras.baseline.is_none() {
                return Err(in_trial(wheel_offsets::WheelOffsetsError::NoBaseline.into()));
            }
            let cols = ["force", "moment", "wheel_angle"];
            let ts = read_channels(p, &cols)?;
            let base = extras.baseline.as_deref().map(|b| read_channels(b, &cols)).transpose()?;
            let name = trial.offsets_from.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
            let fit = wheel_offsets::fit_wheel_offsets(
                &ts,
                base.as_ref().map(|b| (b, name.as_str())),
                pp.wheel_offsets_mz_range_nm,
            )
            .map_err(|e| in_trial(e.into()))?;
            match fit {
                Some(w) => {
                    header.provenance.push(w.describe());
                    let j = w.to_json();
                    wheel = Some(w);
                    j
                }
                None => json!({"method": "none", "why": "not a SmartWheel stream"}),
            }
        };
    }
    // Label swaps: reported always, fixed on request.
    let mut label_json = json!(null);
    let mut relabels: &[labels::Relabel] = &[];
    if let Some((check, groups)) = &extras.labels {
        let fixed = pp.fix_label_swaps && !check.relabels.is_empty();
        for s in &check.swaps {
            let line = labels::describe(s);
            header.provenance.push(if fixed {
                format!("{line}: relabelled")
            } else {
                format!("{line}: reported, not fixed")
            });
        }
        if fixed {
            relabels = &check.relabels;
        }
        label_json = json!({
            "suspected_swaps": check.swaps, "fixed": fixed, "relabels": if fixed { json!(check.relabels) } else { json!([]) },
            "distances_mm": check.distances_mm, "groups": groups,
        });
    }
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
        for (h, off, path, is_markers) in &sources {
            // Source rows covering [ta - PAD, tb + PAD] in the source clock.
            let whole = h.len as f64 <= (chunk_s + 2.0 * pad_s) * h.rate_hz;
            let (s0, s1) = if whole {
                (0, h.len)
            } else {
                let first = ((ta - off - pad_s - h.start_s) * h.rate_hz).floor().max(0.0) as usize;
                let last = (((tb - off + pad_s - h.start_s) * h.rate_hz).ceil().max(0.0) as usize + 1).min(h.len);
                (first.min(h.len), last)
            };
            let mut src = read_rows(path, s0, s1 - s0)?;
            if *is_markers {
                labels::apply_relabels(&mut src, s0, relabels);
            } else if let Some(w) = &wheel {
                w.apply(&mut src);
            }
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
            "wheel_offsets": wheel_json, "label_check": label_json,
        }),
    })
}
