//! `report`: the subject's figures, tables, pages, OpenSim exports and playback file.
//!
//! In reports/<subject>/:
//! * `figures/*.svg` + `.png` ([`figures`]): `lever_angle` (measured mean ± SD vs simulated, the
//!   paper's Fig. 5), `joint_<joint>` (both arms, mean ± SD over the normalised cycle, Fig. 3),
//!   `torque_ranges_shoulder` / `torque_ranges_distal` (per-cycle torque ranges against the paper's
//!   Table 1), `cycle_time` and `push_share` (per cycle against 0.9 s / 47.4 %), `convergence`
//!   (GA vs CMA-ES), `tuning` (criterion per lever length, recommendation named) and
//!   `marker_residuals` (IK RMS residual per marker);
//! * `tables/*.csv`: validation, tune settings, torque envelopes, cycle statistics, per-marker
//!   residuals;
//! * `exports/<trial>_ik.mot` (joint angles, degrees) and `<trial>_id.sto` (joint torques, N·m),
//!   and `simulated_ik.mot` / `simulated_id.sto` of the optimizer's best motion, for OpenSim
//!   ([`crate::report::export`]);
//! * `report.md` and a self-contained `index.html` ([`crate::report::page`]).
//!
//! And derived/<subject>/playback.mcap ([`playback`]): the measured markers, the model posed by
//! IK, the levers and the simulated motion as Foxglove SceneUpdate messages, with joint-angle
//! channels.
//!
//! `[report]` ([`ReportConfig`]) is this stage's config alone, so changing it reruns only this
//! stage (and the group report).

mod figures;
mod playback;

use super::{Outputs, Plan, Stage, StageCtx, StageError};
use crate::report::page::{Page, TextTable};
use figures::{err, read_json, read_table};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};

pub struct ReportStage;

pub const NAME: &str = "report";
const VERSION: u32 = 3;

/// `[report]`: how the reports are drawn and what they include.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ReportConfig {
    /// PNG pixels per SVG pixel (1 SVG px = 0.25 mm at print size): 3 ≈ 300 dpi. 1..=8.
    pub png_scale: u32,
    /// Points of the time-normalised cycle curves over 0–100 %. 11..=1001.
    pub curve_points: usize,
    /// Half-width of the bands and whiskers, in standard deviations (> 0).
    pub band_sd: f64,
    /// Frames per second of derived/<s>/playback.mcap (0 = no playback file). 0..=240.
    pub playback_hz: f64,
    /// Write the OpenSim .mot/.sto exports.
    pub opensim_exports: bool,
}

impl Default for ReportConfig {
    fn default() -> Self {
        ReportConfig { png_scale: 3, curve_points: 101, band_sd: 1.0, playback_hz: 25.0, opensim_exports: true }
    }
}

impl ReportConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=8).contains(&self.png_scale) {
            return Err(format!("png_scale = {} must be 1..=8", self.png_scale));
        }
        if !(11..=1001).contains(&self.curve_points) {
            return Err(format!("curve_points = {} must be 11..=1001", self.curve_points));
        }
        if !(self.band_sd.is_finite() && self.band_sd > 0.0) {
            return Err(format!("band_sd = {} must be > 0", self.band_sd));
        }
        if !(0.0..=240.0).contains(&self.playback_hz) {
            return Err(format!("playback_hz = {} must be 0..=240 (0 = no playback file)", self.playback_hz));
        }
        Ok(())
    }
}

/// reports/<subject>/.
pub fn report_dir(ctx: &StageCtx) -> PathBuf {
    ctx.cfg.reports_dir().join(&ctx.subject.id)
}

/// derived/<subject>/playback.mcap.
pub fn playback_path(ctx: &StageCtx) -> PathBuf {
    ctx.dir.join("playback.mcap")
}

/// Propulsion trials with markers (they have joint angles, torques and cycles).
fn joint_trials<'a>(ctx: &StageCtx<'a>) -> Vec<&'a crate::config::Trial> {
    super::cycles::propulsion_trials(ctx).filter(|t| t.markers.is_some()).collect()
}

/// Every file the stage reads.
fn input_files(ctx: &StageCtx) -> Vec<PathBuf> {
    let mut v = vec![
        ctx.out_path("validate", "curves.parquet"),
        ctx.out_path("validate", "validation.csv"),
        ctx.out_path("optimize", "convergence.parquet"),
        ctx.out_path("optimize", "summary.json"),
        super::optimize::best_motion_path(ctx),
        ctx.out_path("tune", "settings.parquet"),
        ctx.out_path("tune", "settings.csv"),
        ctx.out_path("tune", "recommendation.json"),
        super::envelopes::summary_path(ctx),
        ctx.out_path("envelopes", "summary.csv"),
        super::cycles::stats_path(ctx),
        super::model::urdf_path(ctx),
    ];
    for t in super::cycles::propulsion_trials(ctx) {
        v.push(super::cycles::cycles_path(ctx, &t.name));
    }
    for t in joint_trials(ctx) {
        v.push(super::ik::output_path(ctx, &t.name));
        v.push(ctx.out_path("ik", &format!("{}.report.json", t.name)));
        v.push(super::id::output_path(ctx, &t.name));
        v.push(super::preprocess::output_path(ctx, &t.name));
    }
    v
}

fn copy(out: &mut Outputs, src: &Path, target: PathBuf) -> Result<PathBuf, StageError> {
    let b = std::fs::read(src).map_err(|e| err(format!("{}: {e}", src.display())))?;
    out.write_bytes(target.clone(), &b)?;
    Ok(target)
}

/// The OpenSim exports of every joint trial and of the simulated best motion.
fn exports(ctx: &StageCtx, out: &mut Outputs, dir: &Path) -> Result<Vec<PathBuf>, StageError> {
    use crate::report::export::{angles_mot, torques_sto};
    let read = |p: &Path| crate::parquet_io::read_timeseries(p).map_err(|e| err(format!("{}: {e}", p.display())));
    let mut files = Vec::new();
    let mut put = |out: &mut Outputs, name: String, text: Option<String>| -> Result<(), StageError> {
        if let Some(t) = text {
            let target = dir.join("exports").join(name);
            out.write_bytes(target.clone(), t.as_bytes())?;
            files.push(target);
        }
        Ok(())
    };
    for t in joint_trials(ctx) {
        let ik = read(&super::ik::output_path(ctx, &t.name))?;
        put(
            out,
            format!("{}_ik.mot", t.name),
            angles_mot(&format!("{} {} joint angles", ctx.subject.id, t.name), &ik),
        )?;
        let id = read(&super::id::output_path(ctx, &t.name))?;
        put(
            out,
            format!("{}_id.sto", t.name),
            torques_sto(&format!("{} {} joint torques", ctx.subject.id, t.name), &id),
        )?;
    }
    let sim = read(&super::optimize::best_motion_path(ctx))?;
    put(out, "simulated_ik.mot".into(), angles_mot(&format!("{} simulated joint angles", ctx.subject.id), &sim))?;
    put(out, "simulated_id.sto".into(), torques_sto(&format!("{} simulated joint torques", ctx.subject.id), &sim))?;
    Ok(files)
}

/// Per-marker RMS residuals of every joint trial, from the IK reports (mm).
fn residual_table(ctx: &StageCtx) -> Result<crate::tables::Table, StageError> {
    let (mut trial, mut marker, mut frames, mut rms, mut weight) = (vec![], vec![], vec![], vec![], vec![]);
    for t in joint_trials(ctx) {
        let r = read_json(&ctx.out_path("ik", &format!("{}.report.json", t.name)))?;
        for (name, x) in r["markers"].as_object().into_iter().flatten() {
            trial.push(t.name.clone());
            marker.push(name.clone());
            frames.push(x["frames"].as_i64().unwrap_or(0));
            rms.push(1e3 * x["rms_residual_m"].as_f64().unwrap_or(f64::NAN));
            weight.push(x["weight"].as_f64().unwrap_or(f64::NAN));
        }
    }
    let mut tb = crate::tables::Table::new(format!("{}: IK residual per marker (mm)", ctx.subject.id));
    tb.add_text("trial", trial).map_err(err)?;
    tb.add_text("marker", marker).map_err(err)?;
    tb.add_int("frames", frames).map_err(err)?;
    tb.add_float("rms_residual_mm", rms).map_err(err)?;
    tb.add_float("weight", weight).map_err(err)?;
    Ok(tb)
}

/// The validation rows worth a line on the page: (metric, measured, simulated), display units.
fn validation_rows(ctx: &StageCtx) -> Result<Vec<Vec<String>>, StageError> {
    let p = ctx.out_path("validate", "validation.parquet");
    if !p.exists() {
        return Ok(Vec::new());
    }
    let t = read_table(&p)?;
    let (Some(m), Some(a), Some(b)) = (t.texts("metric"), t.floats("measured"), t.floats("simulated")) else {
        return Ok(Vec::new());
    };
    let mut rows = Vec::new();
    for (label, key, scale, unit) in [
        ("cycle time", "cycle_time_s", 1.0, "s"),
        ("push share", "push_percent", 1.0, "%"),
        ("lever angle min", "lever_angle_min", 180.0 / std::f64::consts::PI, "°"),
        ("lever angle max", "lever_angle_max", 180.0 / std::f64::consts::PI, "°"),
    ] {
        if let Some(i) = m.iter().position(|x| x == key) {
            let f = |v: f64| if v.is_finite() { format!("{:.2}", v * scale) } else { "–".into() };
            rows.push(vec![format!("{label} ({unit})"), f(a[i]), f(b[i])]);
        }
    }
    Ok(rows)
}

impl Stage for ReportStage {
    fn name(&self) -> &'static str {
        NAME
    }

    fn version(&self) -> u32 {
        VERSION
    }

    fn upstream(&self) -> &'static [&'static str] {
        &["validate", "tune"]
    }

    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        Ok(Plan { inputs: input_files(ctx), config: json!({"subject": ctx.subject.id, "report": ctx.cfg.report}) })
    }

    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = &ctx.cfg.report;
        cfg.validate().map_err(|e| err(format!("[report] {e}")))?;
        let dir = report_dir(ctx);
        let id = &ctx.subject.id;

        let mut figs = vec![figures::lever_angle(ctx, cfg, out, &dir)?];
        figs.extend(figures::joint_angles(ctx, cfg, out, &dir)?);
        figs.extend(figures::torque_ranges(ctx, cfg, out, &dir)?);
        figs.extend(figures::cycle_stats(ctx, cfg, out, &dir)?);
        figs.push(figures::convergence(ctx, cfg, out, &dir)?);
        let (tune_fig, rec_text) = figures::tuning(ctx, cfg, out, &dir)?;
        figs.push(tune_fig);
        figs.extend(figures::marker_residuals(ctx, cfg, out, &dir)?);

        let t = dir.join("tables");
        let mut files = vec![
            copy(out, &ctx.out_path("validate", "validation.csv"), t.join("validation.csv"))?,
            copy(out, &ctx.out_path("tune", "settings.csv"), t.join("tune_settings.csv"))?,
            copy(out, &ctx.out_path("envelopes", "summary.csv"), t.join("torque_envelopes.csv"))?,
            copy(out, &super::cycles::stats_path(ctx).with_extension("csv"), t.join("cycle_stats.csv"))?,
        ];
        let res = residual_table(ctx)?;
        out.write_bytes(t.join("marker_residuals.csv"), res.to_csv().as_bytes())?;
        files.push(t.join("marker_residuals.csv"));
        if cfg.opensim_exports {
            files.extend(exports(ctx, out, &dir)?);
        }
        let mut playback_note = String::from("no playback file ([report] playback_hz = 0)");
        if cfg.playback_hz > 0.0 {
            let (bytes, counts) = playback::build(ctx, cfg.playback_hz)?;
            out.write_bytes(playback_path(ctx), &bytes)?;
            playback_note = format!(
                "Playback for Foxglove: derived/{id}/playback.mcap ({} topics, {} messages, {:.1} MB)",
                counts.len(),
                counts.values().sum::<u64>(),
                bytes.len() as f64 / 1e6
            );
        }

        let opt = read_json(&ctx.out_path("optimize", "summary.json"))?;
        let f = |v: &serde_json::Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.1}"));
        let best_alg = opt["best_algorithm"].as_str().unwrap_or("?");
        let best_i = opt["algorithms"]
            .as_array()
            .and_then(|a| a.iter().find(|x| x["algorithm"] == best_alg))
            .map_or(serde_json::Value::Null, |x| x["best_fitness"].clone());
        let page = Page {
            title: format!("{id}: lever propulsion report"),
            facts: vec![
                format!("Best criterion I = {} J/m ({best_alg}, seed {})", f(&best_i), opt["seed"]),
                format!(
                    "Best motion replayed for {} s: lever {}° to {}°, cycle {} s, {} cycles",
                    opt["replay"]["seconds"],
                    f(&opt["replay"]["lever_min_deg"]),
                    f(&opt["replay"]["lever_max_deg"]),
                    opt["replay"]["cycle_time_s"].as_f64().map_or("–".to_string(), |x| format!("{x:.2}")),
                    opt["replay"]["cycles"]
                ),
                format!("Tuning: {rec_text}"),
                playback_note,
            ],
            tables: vec![TextTable {
                caption: "Measured vs simulated motion".into(),
                header: vec!["metric".into(), "measured".into(), "simulated".into()],
                rows: validation_rows(ctx)?,
                note: "Full table: tables/validation.csv.".into(),
            }]
            .into_iter()
            .filter(|t| !t.rows.is_empty())
            .collect(),
            figures: figs,
            files,
        };
        out.write_bytes(dir.join("report.md"), page.markdown(&dir).as_bytes())?;
        out.write_bytes(dir.join("index.html"), page.html(&dir).as_bytes())?;
        Ok(format!("{} figures, {} files -> {}", page.figures.len(), page.files.len(), dir.display()))
    }
}
