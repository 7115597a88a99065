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

use super::{Outputs, Plan, Stage, StageCtx, StageError, ingest};
use crate::config::{CutoffMethod, GapFillMethod, PreprocessConfig, Trial};
use crate::parquet_io::{SeriesWriter, read_header, read_rows};
use crate::series::{Channel, ChannelKind, Event, Samples, TimeSeries};
use crate::signal::{butterworth, gapfill, resample, residual};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

pub struct Preprocess;

pub const NAME: &str = "preprocess";
/// Output seconds per chunk.
pub const CHUNK_S: f64 = 120.0;
/// Margin read on each side of a chunk, s.
pub const PAD_S: f64 = 5.0;

pub fn output_path(ctx: &StageCtx, trial: &str) -> std::path::PathBuf {
    ctx.out_path(NAME, &format!("{trial}.parquet"))
}

impl Stage for Preprocess {
    fn name(&self) -> &'static str {
        NAME
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[ingest::NAME]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = Vec::new();
        let mut trials = Vec::new();
        for t in &ctx.subject.trials {
            if t.markers.is_some() {
                inputs.push(ingest::markers_path(ctx, &t.name));
            }
            if t.forces.is_some() {
                inputs.push(ingest::forces_path(ctx, &t.name));
            }
            trials.push(json!({"name": t.name, "sync_offset_s": t.sync_offset_s, "sync_event": t.sync_event}));
        }
        Ok(Plan { inputs, config: json!({"preprocess": ctx.cfg.preprocess, "trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError> {
        let pp = &ctx.cfg.preprocess;
        let mut rows = 0;
        for t in &ctx.subject.trials {
            let m = t.markers.as_ref().map(|_| ingest::markers_path(ctx, &t.name));
            let f = t.forces.as_ref().map(|_| ingest::forces_path(ctx, &t.name));
            let mut report = None;
            out.write(output_path(ctx, &t.name), |tmp| {
                let r = preprocess_trial(m.as_deref(), f.as_deref(), t, pp, tmp)?;
                rows += r.rows;
                report = Some(r);
                Ok(())
            })?;
            let text =
                serde_json::to_vec_pretty(&report.map(|r| r.json)).map_err(|e| StageError::new(e.to_string()))?;
            out.write_bytes(ctx.out_path(NAME, &format!("{}.report.json", t.name)), &text)?;
        }
        Ok(format!("{} trials, {rows} rows", ctx.subject.trials.len()))
    }
}

/// What preprocessing did to one trial.
pub struct TrialReport {
    pub rows: usize,
    pub json: serde_json::Value,
}

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

fn cutoff_for(kind: ChannelKind, pp: &PreprocessConfig) -> f64 {
    match kind {
        ChannelKind::Marker => pp.marker_cutoff_hz,
        ChannelKind::Force | ChannelKind::Moment => pp.force_cutoff_hz,
        ChannelKind::Angle | ChannelKind::AngularVelocity | ChannelKind::Velocity => pp.angle_cutoff_hz,
        ChannelKind::Analog | ChannelKind::Other => 0.0,
    }
}

/// Per-channel processing state kept across chunks (cutoff decided once).
struct ChannelPlan {
    cutoff_hz: f64,
    filled: usize,
    left_missing: usize,
}

/// Whether an event called `name` is the sync event `wanted`: the same name, or the
/// name after a C3D context ("General sync" matches "sync"), ignoring case.
pub fn event_matches(name: &str, wanted: &str) -> bool {
    let n = name.trim().to_ascii_lowercase();
    let w = wanted.trim().to_ascii_lowercase();
    n == w || n.ends_with(&format!(" {w}"))
}

/// Sync offset o (force time + o = marker time) and how it was found.
fn sync_offset(
    trial: &Trial,
    markers: Option<&TimeSeries>,
    forces: Option<&TimeSeries>,
) -> Result<(f64, String), StageError> {
    if let Some(o) = trial.sync_offset_s {
        return Ok((o, format!("sync offset {o} s from the config")));
    }
    if let Some(ev) = &trial.sync_event {
        let find = |ts: Option<&TimeSeries>, what: &str| -> Result<f64, StageError> {
            ts.and_then(|s| s.events.iter().find(|e| event_matches(&e.name, ev)).map(|e| e.time_s)).ok_or_else(|| {
                StageError::new(format!("trial {}: sync event {ev:?} not found in the {what} file", trial.name))
            })
        };
        let tm = find(markers, "marker")?;
        let tf = find(forces, "force")?;
        return Ok((
            tm - tf,
            format!("sync event {ev:?}: marker time {tm} s, force time {tf} s, offset {} s", tm - tf),
        ));
    }
    Ok((0.0, "no sync given: force and marker clocks taken as equal".into()))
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
    let mh = markers.map(read_header).transpose().map_err(err)?;
    let fh = forces.map(read_header).transpose().map_err(err)?;
    let (offset, sync_note) = sync_offset(trial, mh.as_ref(), fh.as_ref())?;
    // The time base: the marker stream's span (or the force stream's), at resample_hz or the source rate.
    let base = mh.as_ref().or(fh.as_ref()).ok_or_else(|| StageError::new("trial has neither markers nor forces"))?;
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
    let mut plans: Vec<Option<ChannelPlan>> = (0..header.channels.len()).map(|_| None).collect();
    let steps = format!(
        "gap fill {:?} up to {} s; zero-lag Butterworth order {} x2 passes (cutoff = -3 dB of the pair) {}; resampled (cubic) to {} Hz from t = {} s",
        pp.gap_fill,
        pp.max_gap_s,
        pp.filter_order,
        match pp.cutoff_method {
            CutoffMethod::Fixed => format!(
                "markers {} Hz, forces {} Hz, angles {} Hz",
                pp.marker_cutoff_hz, pp.force_cutoff_hz, pp.angle_cutoff_hz
            ),
            CutoffMethod::Residual => format!(
                "cutoffs by Winter's residual analysis in {}..{} Hz",
                pp.residual_fc_min_hz, pp.residual_fc_max_hz
            ),
        },
        rate,
        t0
    );
    header.provenance.push(steps);

    let mut writer = SeriesWriter::create(out_path, &header).map_err(err)?;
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
            let src = read_rows(path, s0, s1 - s0).map_err(err)?;
            let src_start = src.start_s + off;
            for ch in &src.channels {
                let plan = plans[ci].get_or_insert_with(|| ChannelPlan {
                    cutoff_hz: choose_cutoff(ch, src.rate_hz, pp),
                    filled: 0,
                    left_missing: 0,
                });
                let processed = process_channel(ch, src.rate_hz, src_start, pp, plan, rate, ta, b - a)?;
                let mut c = header.channels[ci].clone();
                c.samples = processed;
                chunk.push(c);
                ci += 1;
            }
        }
        writer.write_chunk(&chunk).map_err(err)?;
        a = b;
    }
    let rows = writer.finish().map_err(err)?;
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

/// The cutoff of a channel: fixed by kind, or by residual analysis on its first finite run.
fn choose_cutoff(ch: &Channel, rate: f64, pp: &PreprocessConfig) -> f64 {
    let fixed = cutoff_for(ch.kind, pp);
    if fixed <= 0.0 || pp.cutoff_method == CutoffMethod::Fixed {
        return fixed;
    }
    let series: Vec<Vec<f64>> = match &ch.samples {
        Samples::Scalar(v) => vec![v.clone()],
        Samples::Point(p) => (0..3).map(|k| p.iter().map(|q| q[k]).collect()).collect(),
    };
    let mut best: f64 = 0.0;
    for s in series {
        // longest finite run
        let (mut bs, mut bl, mut i) = (0, 0, 0);
        while i < s.len() {
            if s[i].is_finite() {
                let st = i;
                while i < s.len() && s[i].is_finite() {
                    i += 1;
                }
                if i - st > bl {
                    bs = st;
                    bl = i - st;
                }
            } else {
                i += 1;
            }
        }
        let fmax = pp.residual_fc_max_hz.min(0.45 * rate);
        if let Ok(r) = residual::residual_analysis(&s[bs..bs + bl], rate, pp.residual_fc_min_hz, fmax, 0.5)
            && let Some(fc) = r.cutoff_hz
        {
            best = best.max(fc);
        }
    }
    if best > 0.0 { best } else { fixed }
}

#[allow(clippy::too_many_arguments)]
fn process_channel(
    ch: &Channel,
    rate_in: f64,
    start_in: f64,
    pp: &PreprocessConfig,
    plan: &mut ChannelPlan,
    rate_out: f64,
    start_out: f64,
    n_out: usize,
) -> Result<Samples, StageError> {
    let max_gap = (pp.max_gap_s * rate_in).round() as usize;
    let method = match pp.gap_fill {
        GapFillMethod::Cubic => Some(gapfill::GapFill::CubicSpline),
        GapFillMethod::Linear => Some(gapfill::GapFill::Linear),
        GapFillMethod::None => None,
    };
    let filt = |x: &[f64]| -> Result<Vec<f64>, StageError> {
        if plan.cutoff_hz <= 0.0 || plan.cutoff_hz >= 0.5 * rate_in {
            return Ok(x.to_vec());
        }
        butterworth::filtfilt_nan_segments(x, plan.cutoff_hz, rate_in, pp.filter_order, 0).map_err(err)
    };
    let interp = resample::Interp::Cubic;
    match &ch.samples {
        Samples::Scalar(v) => {
            let mut x = v.clone();
            let before = x.iter().filter(|v| !v.is_finite()).count();
            if let Some(m) = method {
                gapfill::fill_gaps(&mut x, max_gap, m);
            }
            let after = x.iter().filter(|v| !v.is_finite()).count();
            plan.filled += before - after;
            let y = filt(&x)?;
            let r = resample::resample_uniform(&y, rate_in, start_in, rate_out, start_out, n_out, interp);
            plan.left_missing += r.iter().filter(|v| !v.is_finite()).count();
            Ok(Samples::Scalar(r))
        }
        Samples::Point(p) => {
            let mut q = p.clone();
            let miss = |q: &[[f64; 3]]| q.iter().filter(|s| !s.iter().all(|c| c.is_finite())).count();
            let before = miss(&q);
            if let Some(m) = method {
                gapfill::fill_gaps_points(&mut q, max_gap, m);
            }
            plan.filled += before - miss(&q);
            let mut outc: Vec<Vec<f64>> = Vec::with_capacity(3);
            for k in 0..3 {
                let x: Vec<f64> =
                    q.iter().map(|s| if s.iter().all(|c| c.is_finite()) { s[k] } else { f64::NAN }).collect();
                let y = filt(&x)?;
                outc.push(resample::resample_uniform(&y, rate_in, start_in, rate_out, start_out, n_out, interp));
            }
            let r: Vec<[f64; 3]> = (0..n_out).map(|i| [outc[0][i], outc[1][i], outc[2][i]]).collect();
            plan.left_missing += miss(&r);
            Ok(Samples::Point(r))
        }
    }
}
