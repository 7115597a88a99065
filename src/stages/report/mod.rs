//! `report`: the subject's figures, tables, pages, OpenSim exports and playback file.
//!
//! In reports/<subject>/:
//! * `figures/*.svg` + `.png` (`figures.rs`): `lever_angle` (measured mean ± SD vs simulated, the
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
//! `[report]` ([`crate::report::ReportConfig`]) is this stage's config alone, so changing it reruns only this
//! stage (and the group report).

mod figures;
mod playback;

use super::outputs::{cycles, envelopes, id, ik, model, optimize, preprocess, report::*, tune, validate};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::paper;
use crate::report::page::{Page, TextTable};
use figures::{read_json, read_table};
use serde_json::json;
use std::path::PathBuf;

pub struct ReportStage;

const VERSION: u32 = 8;

/// The scenario the report's simulated-motion figures, exports and playback show: the one the
/// validate stage compares with the measured motion (`[validate] scenario`).
pub(super) fn primary_scenario(ctx: &StageCtx) -> String {
    ctx.cfg.validate.scenario.clone()
}

/// Every file the stage reads.
fn input_files(ctx: &StageCtx) -> Vec<PathBuf> {
    let mut v = vec![
        validate::curves(ctx),
        validate::table(ctx),
        validate::table_csv(ctx),
        tune::settings(ctx),
        tune::settings_csv(ctx),
        tune::recommendation(ctx),
        envelopes::summary(ctx),
        envelopes::summary_csv(ctx),
        cycles::stats(ctx),
        cycles::stats_csv(ctx),
        model::urdf(ctx),
        model::osim(ctx),
    ];
    for sc in &ctx.cfg.optimize.scenarios {
        v.push(optimize::convergence(ctx, sc));
        v.push(optimize::summary(ctx, sc));
        v.push(optimize::best_motion(ctx, sc));
    }
    for t in ctx.subject.propulsion_trials() {
        v.push(cycles::cycles(ctx, &t.name));
        if t.interface != crate::types::Interface::Lever {
            v.push(cycles::curves(ctx, &t.name));
        }
    }
    for t in ctx.subject.marker_trials() {
        v.push(ik::angles(ctx, &t.name));
        v.push(ik::report(ctx, &t.name));
        v.push(id::torques(ctx, &t.name));
    }
    // Preprocessed series of marker trials (playback) and lever trials (the lever over time).
    for t in ctx.subject.propulsion_trials() {
        if t.markers.is_some() || t.interface == crate::types::Interface::Lever {
            v.push(preprocess::series(ctx, &t.name));
        }
    }
    v
}

fn copy(out: &mut Outputs, inputs: &Inputs, src: PathBuf, target: PathBuf) -> Result<PathBuf, StageError> {
    let src = inputs.path(src)?;
    let b = std::fs::read(&src).map_err(|e| StageError::io(&src, e))?;
    out.write_bytes(target.clone(), &b)?;
    Ok(target)
}

/// The OpenSim exports of every joint trial and of the simulated best motion.
fn exports(ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<Vec<PathBuf>, StageError> {
    use crate::report::export::{angles_mot, torques_sto};
    let read = |p: PathBuf| -> Result<crate::series::TimeSeries, StageError> {
        Ok(crate::parquet_io::read_timeseries(&inputs.path(p)?)?)
    };
    // The subject's model for OpenSim, beside the motions it moves.
    let mut files = vec![copy(out, inputs, model::osim(ctx), export(ctx, "model.osim"))?];
    let mut put = |out: &mut Outputs, name: String, text: Option<String>| -> Result<(), StageError> {
        if let Some(t) = text {
            let target = export(ctx, &name);
            out.write_bytes(target.clone(), t.as_bytes())?;
            files.push(target);
        }
        Ok(())
    };
    for t in ctx.subject.marker_trials() {
        let ik = read(ik::angles(ctx, &t.name))?;
        put(
            out,
            format!("{}_ik.mot", t.name),
            angles_mot(&format!("{} {} joint angles", ctx.subject.id, t.name), &ik),
        )?;
        let id = read(id::torques(ctx, &t.name))?;
        put(
            out,
            format!("{}_id.sto", t.name),
            torques_sto(&format!("{} {} joint torques", ctx.subject.id, t.name), &id),
        )?;
    }
    let sim = read(optimize::best_motion(ctx, &primary_scenario(ctx)))?;
    put(out, "simulated_ik.mot".into(), angles_mot(&format!("{} simulated joint angles", ctx.subject.id), &sim))?;
    put(out, "simulated_id.sto".into(), torques_sto(&format!("{} simulated joint torques", ctx.subject.id), &sim))?;
    Ok(files)
}

/// Per-marker RMS residuals of every joint trial, from the IK reports (mm).
fn residual_table(ctx: &StageCtx, inputs: &Inputs) -> Result<crate::tables::Table, StageError> {
    let (mut trial, mut marker, mut frames, mut rms, mut weight) = (vec![], vec![], vec![], vec![], vec![]);
    for t in ctx.subject.marker_trials() {
        let r = read_json(&inputs.path(ik::report(ctx, &t.name))?)?;
        for (name, x) in r["markers"].as_object().into_iter().flatten() {
            trial.push(t.name.clone());
            marker.push(name.clone());
            frames.push(x["frames"].as_i64().unwrap_or(0));
            rms.push(1e3 * x["rms_residual_m"].as_f64().unwrap_or(f64::NAN));
            weight.push(x["weight"].as_f64().unwrap_or(f64::NAN));
        }
    }
    let mut tb = crate::tables::Table::new(format!("{}: IK residual per marker (mm)", ctx.subject.id));
    tb.add_text("trial", trial)?;
    tb.add_text("marker", marker)?;
    tb.add_int("frames", frames)?;
    tb.add_float("rms_residual_mm", rms)?;
    tb.add_float("weight", weight)?;
    Ok(tb)
}

/// The validation rows worth a line on the page: (metric, measured, simulated), display units.
fn validation_rows(ctx: &StageCtx, inputs: &Inputs) -> Result<Vec<Vec<String>>, StageError> {
    let t = read_table(&inputs.path(validate::table(ctx))?)?;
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

/// The measured cycles per trial (and over all trials): cycles, cycle time, push share, peak |F|
/// and peak propulsive moment (mean ± SD over cycles), from derived/<s>/cycles/stats.parquet.
fn cycle_rows(ctx: &StageCtx, inputs: &Inputs) -> Result<Vec<Vec<String>>, StageError> {
    let t = read_table(&inputs.path(cycles::stats(ctx))?)?;
    let Some(trials) = t.texts("trial") else { return Ok(Vec::new()) };
    let col = |c: &str| t.floats(c).unwrap_or_else(|| vec![f64::NAN; trials.len()]);
    let n = col("n_cycles");
    let pairs = [("cycle_time_s", 2), ("push_percent", 1), ("peak_total_force_n", 1), ("peak_moment_nm", 1)]
        .map(|(k, d)| (col(&format!("mean_{k}")), col(&format!("sd_{k}")), d));
    Ok(trials
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let mut row = vec![name.clone(), if n[i].is_finite() { format!("{}", n[i]) } else { "–".into() }];
            row.extend(pairs.iter().map(|(m, s, d)| crate::tables::fmt_pm(m[i], s[i], *d)));
            row
        })
        .collect())
}

impl Stage for ReportStage {
    fn name(&self) -> &'static str {
        STAGE
    }

    fn version(&self) -> u32 {
        VERSION
    }

    fn upstream(&self) -> &'static [&'static str] {
        &[validate::STAGE, tune::STAGE]
    }

    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        Ok(Plan {
            inputs: input_files(ctx),
            config: json!({"subject": ctx.subject.id, "report": ctx.cfg.report,
                           "scenarios": ctx.cfg.optimize.scenarios, "primary": primary_scenario(ctx)}),
        })
    }

    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = &ctx.cfg.report;
        cfg.validate()?;
        let dir = dir(ctx);
        let id = &ctx.subject.id;

        let mut figs = vec![figures::lever_angle(ctx, cfg, out, inputs)?, figures::lever_time(ctx, cfg, out, inputs)?];
        figs.extend(figures::joint_angles(ctx, cfg, out, inputs)?);
        figs.extend(figures::torque_ranges(ctx, cfg, out, inputs)?);
        figs.extend(figures::cycle_stats(ctx, cfg, out, inputs)?);
        figs.extend(figures::cycle_curves(ctx, cfg, out, inputs)?);
        figs.push(figures::convergence(ctx, cfg, out, inputs)?);
        let (tune_fig, rec_text) = figures::tuning(ctx, cfg, out, inputs)?;
        figs.extend(tune_fig);
        figs.extend(figures::marker_residuals(ctx, cfg, out, inputs)?);

        let mut files = vec![
            copy(out, inputs, validate::table_csv(ctx), table(ctx, "validation.csv"))?,
            copy(out, inputs, tune::settings_csv(ctx), table(ctx, "tune_settings.csv"))?,
            copy(out, inputs, envelopes::summary_csv(ctx), table(ctx, "torque_envelopes.csv"))?,
            copy(out, inputs, cycles::stats_csv(ctx), table(ctx, "cycle_stats.csv"))?,
        ];
        let res = residual_table(ctx, inputs)?;
        let residuals = table(ctx, "marker_residuals.csv");
        out.write_bytes(residuals.clone(), res.to_csv().as_bytes())?;
        files.push(residuals);
        if cfg.opensim_exports {
            files.extend(exports(ctx, inputs, out)?);
        }
        let mut playback_note = String::from("no playback file ([report] playback_hz = 0)");
        if cfg.playback_hz > 0.0 {
            let (bytes, counts) = playback::build(ctx, inputs, cfg.playback_hz)?;
            out.write_bytes(playback(ctx), &bytes)?;
            playback_note = format!(
                "Playback for Foxglove: derived/{id}/playback.mcap ({} topics, {} messages, {:.1} MB)",
                counts.len(),
                counts.values().sum::<u64>(),
                bytes.len() as f64 / 1e6
            );
        }

        let opt = read_json(&inputs.path(optimize::summary(ctx, &primary_scenario(ctx)))?)?;
        let f = |v: &serde_json::Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.1}"));
        let best_alg = opt["best_algorithm"].as_str().unwrap_or("?");
        let best_start = opt["best_start"].as_str().unwrap_or("?");
        let best_i = opt["searches"]
            .as_array()
            .and_then(|a| a.iter().find(|x| x["algorithm"] == best_alg && x["start"] == best_start))
            .map_or(serde_json::Value::Null, |x| x["best_fitness"].clone());
        let lever = ctx.subject.lever_trials().next().is_some();
        let mut scenario_facts = Vec::new();
        for sc in &ctx.cfg.optimize.scenarios {
            let o = read_json(&inputs.path(optimize::summary(ctx, sc))?)?;
            let r = &o["replay"];
            let g = |k: &str, d: usize| r[k].as_f64().map_or("–".to_string(), |x| format!("{x:.d$}"));
            scenario_facts.push(
                format!(
                    "{sc} scenario, replayed {} s: lever {}° to {}° (sweep {}°; paper sign, positive = backward; paper \
                 Fig. 5: {}° to {}°), cycle {} s (paper 0.6 s simulated, 0.9 s measured), {} cycles, push {} %, mean \
                 wheel rate {} rad/s{}",
                    r["seconds"],
                    g("paper_lever_min_deg", 0),
                    g("paper_lever_max_deg", 0),
                    g("lever_sweep_deg", 0),
                    paper::SIM_LEVER_RANGE_DEG[0],
                    paper::SIM_LEVER_RANGE_DEG[1],
                    g("cycle_time_s", 2),
                    r["cycles"],
                    g("push_percent", 1),
                    g("mean_wheel_rate_rad_s", 2),
                    if r["stalled"].as_bool() == Some(true) { ", stalls" } else { "" }
                ) + &r["divergence"]["t_s"]
                    .as_f64()
                    .map(|t| {
                        format!(", diverged at {t:.2} s ({})", r["divergence"]["description"].as_str().unwrap_or("?"))
                    })
                    .unwrap_or_default(),
            );
        }
        let page = Page {
            title: format!("{id}: {} propulsion report", if lever { "lever" } else { "handrim" }),
            facts: vec![
                format!(
                    "{} criterion I = {} J/m ({best_alg}, seed {})",
                    if lever { "Best" } else { "Simulated lever chair for this subject: best" },
                    f(&best_i),
                    opt["seed"]
                ),
                scenario_facts.join("; "),
                format!("Tuning: {rec_text}"),
                playback_note,
            ],
            tables: vec![
                TextTable {
                    caption: "Measured cycles (mean ± SD over cycles)".into(),
                    header: [
                        "trial",
                        "cycles",
                        "cycle time (s)",
                        "push (% of cycle)",
                        "peak |F| (N)",
                        "peak moment (N·m)",
                    ]
                    .map(String::from)
                    .to_vec(),
                    rows: cycle_rows(ctx, inputs)?,
                    note: "Full table: tables/cycle_stats.csv.".into(),
                },
                TextTable {
                    caption: "Measured vs simulated motion".into(),
                    header: vec!["metric".into(), "measured".into(), "simulated".into()],
                    rows: if lever { validation_rows(ctx, inputs)? } else { Vec::new() },
                    note: "Full table: tables/validation.csv.".into(),
                },
            ]
            .into_iter()
            .filter(|t| !t.rows.is_empty())
            .collect(),
            figures: figs,
            files,
        };
        out.write_bytes(markdown(ctx), page.markdown(&dir).as_bytes())?;
        out.write_bytes(index(ctx), page.html(&dir).as_bytes())?;
        Ok(format!("{} figures, {} files -> {}", page.figures.len(), page.files.len(), dir.display()))
    }
}
