//! `ik`: joint angles of both arms from the markers, frame by frame ([`crate::ik`]: weighted
//! least squares over all markers, Levenberg–Marquardt with analytic Jacobians, warm-started,
//! joint limits kept, missing markers dropped, frames with too few markers flagged as NaN).
//!
//! Inputs: the subject's model (derived/<s>/model/model.urdf + model.markers.toml, whose marker
//! weights are used unless `[ik] marker_weights` overrides them) and the preprocess output of
//! every trial of kind `propulsion` with a marker file. The trial is read and solved in chunks of
//! [`CHUNK_ROWS`] rows (bounded memory for long trials), warm-starting across chunks.
//!
//! Outputs, in derived/<s>/ik/: `<trial>.parquet` (the channels of [`crate::ik::trial`]: `q.<joint>`
//! rad, `ik.rms_m`, `ik.markers`, `ik.iterations`, `ik.status.<chain>`, `residual.<marker>` m; the
//! input's time base and events) and `<trial>.report.json` (per-marker RMS residuals, flagged
//! frames per arm, iterations per frame, options).

use super::outputs::{
    ik::{STAGE, angles, report},
    model, preprocess,
};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::ik::thorax::ThoraxCoverage;
use crate::ik::trial::{IkTotals, map_markers, solve_series};
use crate::ik::{IkConfig, IkError, IkFrame, IkSolver};
use crate::parquet_io::{SeriesWriter, read_header, read_rows};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

pub struct IkStage;

/// Frames read and solved per chunk.
pub const CHUNK_ROWS: usize = 12_000;

impl Stage for IkStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[preprocess::STAGE, model::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = vec![model::urdf(ctx), model::markers(ctx)];
        inputs.extend(ctx.subject.marker_trials().map(|t| preprocess::series(ctx, &t.name)));
        let trials: Vec<&str> = ctx.subject.marker_trials().map(|t| t.name.as_str()).collect();
        let labels: Vec<_> = ctx.subject.marker_trials().map(|t| ctx.cfg.marker_labels(t)).collect();
        Ok(Plan { inputs, config: json!({"ik": ctx.cfg.ik, "trials": trials, "marker_labels": labels}) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = &ctx.cfg.ik;
        cfg.validate()?;
        // The URDF's marker sidecar is loaded with it (a declared input too).
        let _sidecar = inputs.path(model::markers(ctx))?;
        let mdl = crate::model::urdf::load_file(&inputs.path(model::urdf(ctx))?)?;
        let mut frames = 0;
        let mut flagged = 0;
        let mut n_trials = 0;
        let mut why = Vec::new();
        for t in ctx.subject.marker_trials() {
            let input = inputs.path(preprocess::series(ctx, &t.name))?;
            let tmp = out.reserve(angles(ctx, &t.name))?;
            let r = solve_file(&mdl, cfg, &ctx.cfg.marker_labels(t), &input, &tmp)?;
            let reasons: Vec<&str> =
                r["flag_reasons"].as_array().into_iter().flatten().filter_map(|v| v.as_str()).collect();
            if !reasons.is_empty() {
                why.push(format!("{}: {}", t.name, reasons.join("; ")));
            }
            if let Some(h) = r["hint"].as_str() {
                why.push(format!("{}: {h}", t.name));
            }
            frames += r["frames"].as_u64().unwrap_or(0);
            flagged += r["chains"]
                .as_array()
                .map(|a| a.iter().filter_map(|c| c["frames_flagged"].as_u64()).sum::<u64>())
                .unwrap_or(0);
            out.write_json(report(ctx, &t.name), &r)?;
            n_trials += 1;
        }
        let mut summary = format!("{n_trials} trials, {frames} frames, {flagged} arm-frames flagged");
        if !why.is_empty() {
            summary.push_str(" (");
            summary.push_str(&why.join(" | "));
            summary.push(')');
        }
        Ok(summary)
    }
}

/// Solves one preprocessed trial file into `out_path` (Parquet, streamed by chunks); returns the
/// report JSON.
pub fn solve_file(
    mdl: &crate::model::Model,
    cfg: &IkConfig,
    labels: &BTreeMap<String, String>,
    input: &Path,
    out_path: &Path,
) -> Result<serde_json::Value, StageError> {
    let header = read_header(input)?;
    let mut solver = IkSolver::new(mdl, cfg.options());
    for (name, w) in &cfg.marker_weights {
        let k = mdl.marker_index(name).ok_or_else(|| IkError::UnknownWeightedMarker(name.clone()))?;
        solver.set_weight(k, *w);
    }
    let map = map_markers(mdl, &header, labels);
    let thorax_names = [0, 1, 2, 3].map(|k| cfg.thorax_markers[k].as_str());
    let mut coverage = ThoraxCoverage::default();
    let labels: Vec<String> = header.channels.iter().map(|c| c.name.clone()).collect();
    let mut totals = IkTotals::default();
    let mut writer: Option<SeriesWriter> = None;
    let mut start = 0;
    // At least one chunk (an empty trial still gets a file with its columns).
    loop {
        let mut chunk = read_rows(input, start, CHUNK_ROWS)?;
        if cfg.frame == IkFrame::Thorax {
            coverage.merge(&ThoraxCoverage::of(&chunk, thorax_names).map_err(|e| e.in_file(input))?);
            chunk = crate::ik::thorax::to_thorax_frame(&chunk, thorax_names).map_err(|e| e.in_file(input))?;
        }
        let mut res = solve_series(&mut solver, &chunk, &map, &mut totals).map_err(|e| e.in_file(input))?;
        if writer.is_none() {
            let mut h = res.clone();
            h.start_s = header.start_s;
            h.events = header.events.clone();
            h.provenance = header.provenance.clone();
            h.provenance.push(format!(
                "ik: {} markers matched of {}; LM (analytic Jacobians, warm start, limits {}), tolerance {} rad, \
                 >= {} markers per arm",
                map.iter().filter(|m| m.is_some()).count(),
                map.len(),
                if cfg.respect_limits { "kept" } else { "ignored" },
                cfg.tolerance_rad,
                cfg.min_markers_per_arm
            ));
            h.meta = header.meta.clone();
            h.frame = chunk.frame.clone();
            h.meta.insert("ik.model".into(), mdl.name().to_string());
            writer = Some(SeriesWriter::create(out_path, &h)?);
        }
        res.start_s = chunk.start_s;
        if let Some(w) = writer.as_mut() {
            w.write_chunk(&res)?;
        }
        start += chunk.len;
        if chunk.len == 0 || start >= header.len {
            break;
        }
    }
    if let Some(w) = writer {
        w.finish()?;
    }
    let mut report = totals.to_json(&solver, &map, &labels);
    report["input"] = json!(input.display().to_string());
    let thorax = (cfg.frame == IkFrame::Thorax).then_some(&coverage);
    report["flag_reasons"] = json!(totals.flag_reasons(&solver, thorax));
    if let Some(c) = thorax {
        report["thorax_frame"] = json!(c);
    }
    report["hint"] = json!(lab_frame_hint(cfg, &header, &totals));
    Ok(report)
}

/// With `frame = "lab"`: when most arm-frames are flagged or the mean residual is large
/// (> 30 mm) while the recording has the thorax landmarks, the hint that the trunk may move
/// through the lab; None otherwise.
pub fn lab_frame_hint(cfg: &IkConfig, header: &crate::series::TimeSeries, totals: &IkTotals) -> Option<String> {
    if cfg.frame != IkFrame::Lab || totals.frames == 0 {
        return None;
    }
    let has = |n: &str| {
        header.channels.iter().any(|c| {
            matches!(c.samples, crate::series::Samples::Point(_))
                && (c.name == n || crate::series::marker_label(&c.name) == n)
        })
    };
    if !cfg.thorax_markers.iter().all(|n| has(n)) {
        return None;
    }
    let arm_frames = totals.frames * totals.flagged.len().max(1);
    let flagged: usize = totals.flagged.iter().sum();
    let mean_rms = if totals.rms_n > 0 { totals.rms_sum / totals.rms_n as f64 } else { f64::NAN };
    let most = 2 * flagged > arm_frames;
    let huge = mean_rms > 0.03;
    if !(most || huge) {
        return None;
    }
    let what = if most {
        format!("{flagged} of {arm_frames} arm-frames flagged")
    } else {
        format!("mean marker RMS {:.0} mm", mean_rms * 1e3)
    };
    Some(format!(
        "{what} in the lab frame while the recording has the thorax landmarks {}: does the trunk move through \
         the lab? set [ik] frame = \"thorax\"",
        cfg.thorax_markers.join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind, TimeSeries};

    #[test]
    fn lab_frame_hint_when_most_frames_fail_and_thorax_markers_exist() {
        let mut ts = TimeSeries::new("m", 100.0, 0.0, 2);
        for n in ["S1:IJ", "S1:PX", "S1:C7", "S1:T8"] {
            ts.push(Channel::point(n, ChannelKind::Marker, "m", "mm", vec![[0.0; 3]; 2]));
        }
        let totals = IkTotals { frames: 100, flagged: vec![90, 80], rms_n: 20, rms_sum: 0.2, ..Default::default() };
        let lab = IkConfig::default();
        let h = lab_frame_hint(&lab, &ts, &totals).unwrap();
        assert!(h.contains("170 of 200 arm-frames flagged") && h.contains("set [ik] frame = \"thorax\""), "{h}");
        // Few flagged frames but large residuals.
        let big = IkTotals { frames: 100, flagged: vec![0, 0], rms_n: 100, rms_sum: 5.0, ..Default::default() };
        assert!(lab_frame_hint(&lab, &ts, &big).unwrap().contains("mean marker RMS 50 mm"));
        // A good fit, the thorax frame already, or no thorax markers: no hint.
        let good = IkTotals { frames: 100, flagged: vec![3, 4], rms_n: 97, rms_sum: 0.97, ..Default::default() };
        assert!(lab_frame_hint(&lab, &ts, &good).is_none());
        let thorax = IkConfig { frame: IkFrame::Thorax, ..Default::default() };
        assert!(lab_frame_hint(&thorax, &ts, &totals).is_none());
        ts.channels.pop();
        assert!(lab_frame_hint(&lab, &ts, &totals).is_none());
    }
}
