//! `report`: the subject's figures and tables in reports/<subject>/ (first part of issue 7).
//!
//! Figures (SVG + PNG, [`crate::report::plot`] style), from the stage outputs:
//! * `figures/lever_angle`: lever angle over the normalised cycle, measured mean ± SD against the
//!   simulated mean (the paper's Fig. 5), from derived/<s>/validate/curves.parquet (degrees);
//! * `figures/convergence`: best-so-far criterion against objective evaluations for every
//!   algorithm (GA vs CMA-ES), from derived/<s>/optimize/convergence.parquet;
//! * `figures/joint_<joint>`: the measured joint angle over the normalised cycle, both arms as
//!   mean ± SD (the paper's Fig. 3), from the ik and cycles outputs (degrees);
//! * `figures/tuning`: the criterion per lever length of the tune sweep (each gear ratio / pivot
//!   combination its own line), the recommended setting named, from derived/<s>/tune/settings.parquet.
//!
//! Tables (CSV copies): `tables/validation.csv`, `tables/tune_settings.csv`,
//! `tables/torque_envelopes.csv`. Pages: `report.md` and a self-contained `index.html` (no
//! scripts, no network; figures by relative path) with the key numbers of the optimisation, the
//! validation and the recommendation.

use super::{Outputs, Plan, Stage, StageCtx, StageError};
use crate::report::plot::{LineFigure, Series, Width};
use crate::tables::Table;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub struct ReportStage;

pub const NAME: &str = "report";
const VERSION: u32 = 2;

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

/// reports/<subject>/.
pub fn report_dir(ctx: &StageCtx) -> PathBuf {
    ctx.cfg.reports_dir().join(&ctx.subject.id)
}

fn inputs(ctx: &StageCtx) -> [PathBuf; 7] {
    [
        ctx.out_path("validate", "curves.parquet"),
        ctx.out_path("validate", "validation.csv"),
        ctx.out_path("optimize", "convergence.parquet"),
        ctx.out_path("optimize", "summary.json"),
        ctx.out_path("tune", "settings.parquet"),
        ctx.out_path("tune", "recommendation.json"),
        ctx.out_path("envelopes", "summary.csv"),
    ]
}

fn read_table(p: &Path) -> Result<Table, StageError> {
    Table::read_parquet(p).map_err(|e| err(format!("{}: {e}", p.display())))
}

fn column(t: &Table, p: &Path, name: &str) -> Result<Vec<f64>, StageError> {
    t.floats(name).ok_or_else(|| err(format!("{}: no numeric column {name}", p.display())))
}

fn read_json(p: &Path) -> Result<serde_json::Value, StageError> {
    let b = std::fs::read(p).map_err(|e| err(format!("{}: {e}", p.display())))?;
    serde_json::from_slice(&b).map_err(|e| err(format!("{}: {e}", p.display())))
}

/// Writes a figure through `out` (both files committed with the stage).
fn figure(out: &mut Outputs, fig: &LineFigure, stem: &Path) -> Result<Vec<PathBuf>, StageError> {
    // Drafts in a scratch folder whose name carries the temporary tag, so a killed run's
    // leftovers are swept ([`crate::atomic::sweep_temporaries`]).
    let tmp_dir = crate::atomic::temp_path(&stem.with_extension("figdraft"));
    let name = stem.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    let written = fig.write(&tmp_dir.join(&name)).map_err(err)?;
    let mut targets = Vec::new();
    for w in written {
        let ext = w.extension().map(|e| e.to_os_string()).unwrap_or_default();
        let target = stem.with_extension(ext);
        let bytes = std::fs::read(&w).map_err(|e| err(format!("{}: {e}", w.display())))?;
        out.write_bytes(target.clone(), &bytes)?;
        targets.push(target);
    }
    std::fs::remove_dir_all(&tmp_dir).ok();
    Ok(targets)
}

/// The distinct items in order of first appearance (the lines of a figure, in table order).
fn unique_in_order<T: PartialEq>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for x in items {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// Propulsion trials with markers (they have joint angles and cycles).
fn joint_trials<'a>(ctx: &StageCtx<'a>) -> Vec<&'a crate::config::Trial> {
    super::cycles::propulsion_trials(ctx).filter(|t| t.markers.is_some()).collect()
}

/// The joints of one arm in model order, by base name (without `_r` / `_l`).
const JOINTS: [&str; 7] =
    ["shoulder_elv_plane", "shoulder_elv", "shoulder_rot", "elbow_flex", "pro_sup", "wrist_flex", "wrist_dev"];

/// Mean and SD (sample, NaN-skipping) per point over the rows of `curves`.
fn mean_sd_curves(curves: &[Vec<f64>], n: usize) -> (Vec<f64>, Vec<f64>) {
    (0..n)
        .map(|k| {
            let v: Vec<f64> = curves.iter().filter_map(|c| c.get(k).copied()).filter(|x| x.is_finite()).collect();
            crate::tables::mean_sd(&v)
        })
        .unzip()
}

/// Joint-angle figures (the paper's Fig. 3): per joint, both arms as mean ± SD over the
/// subject's cycles, time-normalised push onset to next push onset on 101 points, in degrees.
fn joint_figures(ctx: &StageCtx, out: &mut Outputs, dir: &Path) -> Result<Vec<PathBuf>, StageError> {
    const N: usize = 101;
    let mut curves: Vec<[Vec<Vec<f64>>; 2]> = vec![[Vec::new(), Vec::new()]; JOINTS.len()];
    for t in joint_trials(ctx) {
        let ik_p = ctx.out_path("ik", &format!("{}.parquet", t.name));
        let ts = crate::parquet_io::read_timeseries(&ik_p).map_err(|e| err(format!("{}: {e}", ik_p.display())))?;
        let cyc_p = super::cycles::cycles_path(ctx, &t.name);
        let cyc = read_table(&cyc_p)?;
        let (t0, t1) = (column(&cyc, &cyc_p, "push_onset_s")?, column(&cyc, &cyc_p, "end_s")?);
        for (j, base) in JOINTS.iter().enumerate() {
            for (side, sfx) in ["_r", "_l"].iter().enumerate() {
                let Some(ch) = ts.channel(&format!("q.{base}{sfx}")) else { continue };
                let crate::series::Samples::Scalar(q) = &ch.samples else { continue };
                for (a, b) in t0.iter().zip(&t1) {
                    let c = crate::cycles::stats::normalise_inclusive(q, ts.rate_hz, ts.start_s, *a, *b, N);
                    curves[j][side].push(c.into_iter().map(f64::to_degrees).collect());
                }
            }
        }
    }
    let pct: Vec<f64> = (0..N).map(|k| 100.0 * k as f64 / (N - 1) as f64).collect();
    let mut written = Vec::new();
    for (j, base) in JOINTS.iter().enumerate() {
        let mut series = Vec::new();
        for (side, label) in ["right arm", "left arm"].iter().enumerate() {
            if curves[j][side].is_empty() {
                continue;
            }
            let (m, sd) = mean_sd_curves(&curves[j][side], N);
            let mut s = Series::line(
                format!("{label} (mean ± SD, {} cycles)", curves[j][side].len()),
                pct.clone(),
                m.clone(),
                side + 1,
            );
            s.band = Some((
                m.iter().zip(&sd).map(|(a, b)| a - b).collect(),
                m.iter().zip(&sd).map(|(a, b)| a + b).collect(),
            ));
            s.dashed = side == 1;
            series.push(s);
        }
        if series.is_empty() {
            continue;
        }
        let fig = LineFigure {
            title: format!("{}: {}", ctx.subject.id, base.replace('_', " ")),
            x_label: "cycle (%)".into(),
            y_label: "joint angle (°)".into(),
            series,
            width: Width::Single,
            log_y: false,
        };
        written.extend(figure(out, &fig, &dir.join("figures").join(format!("joint_{base}")))?);
    }
    Ok(written)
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
        let mut files = inputs(ctx).to_vec();
        for t in joint_trials(ctx) {
            files.push(ctx.out_path("ik", &format!("{}.parquet", t.name)));
            files.push(super::cycles::cycles_path(ctx, &t.name));
        }
        Ok(Plan { inputs: files, config: json!({"subject": ctx.subject.id}) })
    }

    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError> {
        let [curves_p, validation_p, conv_p, opt_summary_p, settings_p, rec_p, env_p] = inputs(ctx);
        let dir = report_dir(ctx);
        let id = &ctx.subject.id;

        // Fig. 5: lever angle, measured mean ± SD vs simulated.
        let c = read_table(&curves_p)?;
        let pct = column(&c, &curves_p, "percent")?;
        let deg = |v: Vec<f64>| v.into_iter().map(f64::to_degrees).collect::<Vec<f64>>();
        let (mm, ms, sm) = (
            deg(column(&c, &curves_p, "measured_mean_rad")?),
            deg(column(&c, &curves_p, "measured_sd_rad")?),
            deg(column(&c, &curves_p, "simulated_mean_rad")?),
        );
        let mut measured = Series::line("measured (mean ± SD)", pct.clone(), mm.clone(), 0);
        measured.band =
            Some((mm.iter().zip(&ms).map(|(m, s)| m - s).collect(), mm.iter().zip(&ms).map(|(m, s)| m + s).collect()));
        let mut simulated = Series::line("simulated", pct, sm, 2);
        simulated.dashed = true;
        let mut series = vec![measured];
        if simulated.y.iter().any(|v| v.is_finite()) {
            series.push(simulated);
        }
        let lever = LineFigure {
            title: format!("{id}: lever angle over the cycle"),
            x_label: "cycle (%)".into(),
            y_label: "lever angle (°)".into(),
            series,
            width: Width::Single,
            log_y: false,
        };
        let mut figs = figure(out, &lever, &dir.join("figures").join("lever_angle"))?;

        // Optimizer convergence, GA vs CMA-ES.
        let t = read_table(&conv_p)?;
        let algs = t.texts("algorithm").ok_or_else(|| err(format!("{}: no algorithm column", conv_p.display())))?;
        let (ev, best) = (column(&t, &conv_p, "evaluations")?, column(&t, &conv_p, "best_so_far")?);
        let names = unique_in_order(algs.iter());
        let conv_series: Vec<Series> = names
            .iter()
            .enumerate()
            .map(|(k, a)| {
                let idx: Vec<usize> = (0..algs.len()).filter(|&i| algs[i] == **a).collect();
                Series::line(
                    a.to_uppercase().replace("CMAES", "CMA-ES"),
                    idx.iter().map(|&i| ev[i]).collect(),
                    idx.iter().map(|&i| best[i]).collect(),
                    k + 1,
                )
            })
            .collect();
        let conv = LineFigure {
            title: format!("{id}: optimizer convergence"),
            x_label: "objective evaluations".into(),
            y_label: "best I (J/m)".into(),
            series: conv_series,
            width: Width::Single,
            log_y: false,
        };
        figs.extend(figure(out, &conv, &dir.join("figures").join("convergence"))?);

        // Tuning curve.
        let s = read_table(&settings_p)?;
        let (len, crit) = (column(&s, &settings_p, "lever_length_m")?, column(&s, &settings_p, "criterion")?);
        let (gear, dx, dy) = (
            column(&s, &settings_p, "gear_ratio")?,
            column(&s, &settings_p, "pivot_dx_m")?,
            column(&s, &settings_p, "pivot_dy_m")?,
        );
        let combos = unique_in_order((0..len.len()).map(|i| (gear[i], dx[i], dy[i])));
        let tune_series: Vec<Series> = combos
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let mut idx: Vec<usize> = (0..len.len()).filter(|&i| (gear[i], dx[i], dy[i]) == *c).collect();
                idx.sort_by(|&a, &b| len[a].total_cmp(&len[b]));
                let mut ser = Series::line(
                    format!("G {:.2}, pivot {:+.0}/{:+.0} mm", c.0, 1e3 * c.1, 1e3 * c.2),
                    idx.iter().map(|&i| len[i]).collect(),
                    idx.iter().map(|&i| crit[i]).collect(),
                    k + 1,
                );
                ser.points = true;
                ser
            })
            .collect();
        let rec = read_json(&rec_p)?;
        let rec_text = match rec["setting"]["lever_length_m"].as_f64() {
            Some(l) => format!(
                "recommended: lever {:.3} m, G {:.2} (I = {:.1} J/m)",
                l,
                rec["setting"]["gear_ratio"].as_f64().unwrap_or(f64::NAN),
                rec["criterion"].as_f64().unwrap_or(f64::NAN)
            ),
            None => "no setting propelled the chair".to_string(),
        };
        let tune = LineFigure {
            title: format!("{id}: {rec_text}"),
            x_label: "lever length (m)".into(),
            y_label: "I (J/m)".into(),
            series: tune_series,
            width: Width::Single,
            log_y: false,
        };
        figs.extend(figure(out, &tune, &dir.join("figures").join("tuning"))?);
        let joint_figs = joint_figures(ctx, out, &dir)?;

        // Tables.
        let mut tables = Vec::new();
        for (src, name) in [
            (&validation_p, "validation.csv"),
            (&settings_p.with_extension("csv"), "tune_settings.csv"),
            (&env_p, "torque_envelopes.csv"),
        ] {
            let b = std::fs::read(src).map_err(|e| err(format!("{}: {e}", src.display())))?;
            let target = dir.join("tables").join(name);
            out.write_bytes(target.clone(), &b)?;
            tables.push(target);
        }

        // Pages.
        let opt = read_json(&opt_summary_p)?;
        let f = |v: &serde_json::Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.1}"));
        let best_alg = opt["best_algorithm"].as_str().unwrap_or("?");
        let best_i = opt["algorithms"]
            .as_array()
            .and_then(|a| a.iter().find(|x| x["algorithm"] == best_alg))
            .map_or(serde_json::Value::Null, |x| x["best_fitness"].clone());
        let facts = [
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
        ];
        let rel = |p: &Path| p.strip_prefix(&dir).unwrap_or(p).to_string_lossy().replace('\\', "/");
        let mut captions: Vec<String> = vec![
            "Lever angle over the normalised cycle: measured mean ± SD (band) and the simulated motion (dashed)."
                .into(),
            "Best criterion so far against objective evaluations, per algorithm.".into(),
            "Criterion per lever length of the tuning sweep.".into(),
        ];
        for p in joint_figs.iter().filter(|p| p.extension().is_some_and(|e| e == "svg")) {
            let j = p
                .file_stem()
                .map(|s| s.to_string_lossy().trim_start_matches("joint_").replace('_', " "))
                .unwrap_or_default();
            captions.push(format!("Measured {j} angle over the normalised cycle, both arms, mean ± SD (IK)."));
        }
        figs.extend(joint_figs);
        let svgs: Vec<&PathBuf> = figs.iter().filter(|p| p.extension().is_some_and(|e| e == "svg")).collect();
        let mut md = format!("# {id}: lever propulsion report\n\n");
        for fact in &facts {
            let _ = writeln!(md, "- {fact}");
        }
        md.push('\n');
        for (svg, cap) in svgs.iter().zip(&captions) {
            let _ = writeln!(md, "![{cap}]({})\n\n*{cap}*\n", rel(svg));
        }
        md.push_str("## Tables\n\n");
        for t in &tables {
            let _ = writeln!(md, "- [{}]({})", rel(t), rel(t));
        }
        let esc = |s: &str| s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
        let mut html = format!(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{0}: lever propulsion report</title>\n\
             <style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;}}figure{{margin:1.5em 0;}}\
             img{{max-width:100%;}}</style></head><body>\n<h1>{0}: lever propulsion report</h1>\n<ul>\n",
            esc(id)
        );
        for fact in &facts {
            let _ = writeln!(html, "<li>{}</li>", esc(fact));
        }
        html.push_str("</ul>\n");
        for (svg, cap) in svgs.iter().zip(&captions) {
            let _ = writeln!(
                html,
                "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                esc(&rel(svg)),
                esc(cap),
                esc(cap)
            );
        }
        html.push_str("<h2>Tables</h2>\n<ul>\n");
        for t in &tables {
            let _ = writeln!(html, "<li><a href=\"{0}\">{0}</a></li>", esc(&rel(t)));
        }
        html.push_str("</ul>\n</body></html>\n");
        out.write_bytes(dir.join("report.md"), md.as_bytes())?;
        out.write_bytes(dir.join("index.html"), html.as_bytes())?;
        Ok(format!("{} figures, {} tables -> {}", svgs.len(), tables.len(), dir.display()))
    }
}
