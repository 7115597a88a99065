//! The subject report's figures (SVG + PNG, one style: [`crate::report::plot`],
//! [`crate::report::range`]), each from the outputs of the stage that made its data.

use crate::paper;
use crate::report::ReportConfig;
use crate::report::ReportError;
use crate::report::page::Figure;
use crate::report::plot::{LineFigure, Series, Width};
use crate::report::range::{Interval, RangeFigure, RangeSeries, paper_table1_series};
use crate::series::TimeSeries;
use crate::stages::outputs::{cycles, envelopes, ik, optimize, preprocess, report::figure, tune, validate};
use crate::stages::{Inputs, Outputs, StageCtx, StageError};
use crate::tables::Table;
use std::path::{Path, PathBuf};

pub(super) fn read_table(p: &Path) -> Result<Table, StageError> {
    Ok(Table::read_parquet(p)?)
}

pub(super) fn column(t: &Table, p: &Path, name: &str) -> Result<Vec<f64>, StageError> {
    t.floats(name).ok_or_else(|| StageError::content(p, format!("no numeric column {name}")))
}

pub(super) fn read_json(p: &Path) -> Result<serde_json::Value, StageError> {
    let b = std::fs::read(p).map_err(|e| StageError::io(p, e))?;
    serde_json::from_slice(&b).map_err(|e| StageError::encode(p, e))
}

/// Draws a figure and registers its files with `out`; returns the SVG's path.
pub(super) fn commit(
    out: &mut Outputs,
    stem: &Path,
    draw: impl FnOnce(&Path) -> Result<Vec<PathBuf>, ReportError>,
) -> Result<PathBuf, StageError> {
    let files = crate::report::draft_figure(stem, draw)?;
    for (target, bytes) in &files {
        out.write_bytes(target.clone(), bytes)?;
    }
    Ok(stem.with_extension("svg"))
}

/// Draws a line figure with `caption` and registers its files.
///
/// Empty series, the report's rule (here and in the group report): a series without a finite
/// point is dropped from its figure and named in the caption ("Not drawn, no finite values: …"),
/// so the other series are still shown and the page says what is missing; a figure left with no
/// data series (none, or only reference lines such as the paper's values) is refused by the
/// writer ([`ReportError::NoData`]), and the stage fails with that error rather than show a
/// blank figure. Figures whose data may legitimately be absent (no lever trial, no joint angles
/// of an arm, no cycles) are skipped before they get here.
fn line(
    out: &mut Outputs,
    cfg: &ReportConfig,
    mut fig: LineFigure,
    stem: &Path,
    caption: String,
) -> Result<Figure, StageError> {
    let dropped = fig.drop_empty_series();
    let svg = commit(out, stem, |s| fig.write_scaled(s, cfg.png_scale))?;
    Ok(Figure { svg, caption }.noting_dropped(&dropped))
}

/// Draws a range figure with `caption` and registers its files; empty series as [`line`].
fn range(out: &mut Outputs, mut fig: RangeFigure, stem: &Path, caption: String) -> Result<Figure, StageError> {
    let dropped = fig.drop_empty_series();
    let svg = commit(out, stem, |s| fig.write(s))?;
    Ok(Figure { svg, caption }.noting_dropped(&dropped))
}

/// The distinct items in order of first appearance (the lines of a figure, in table order).
pub(super) fn unique_in_order<T: PartialEq>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for x in items {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// The joints of one arm in model order, by base name (without `_r` / `_l`).
const JOINTS: [&str; 7] = crate::anthro::arm_urdf::ARM_JOINTS;

/// Mean and SD (sample, NaN-skipping) per point over the rows of `curves`.
fn mean_sd_curves(curves: &[Vec<f64>], n: usize) -> (Vec<f64>, Vec<f64>) {
    (0..n)
        .map(|k| {
            let v: Vec<f64> = curves.iter().filter_map(|c| c.get(k).copied()).filter(|x| x.is_finite()).collect();
            crate::tables::mean_sd(&v)
        })
        .unzip()
}

fn band(m: &[f64], sd: &[f64], k: f64) -> (Vec<f64>, Vec<f64>) {
    (m.iter().zip(sd).map(|(a, b)| a - k * b).collect(), m.iter().zip(sd).map(|(a, b)| a + k * b).collect())
}

fn pm_label(k: f64) -> String {
    if (k - 1.0).abs() < 1e-12 { "± SD".into() } else { format!("± {k} SD") }
}

/// Lever angle over the normalised cycle, measured mean ± k·SD against the simulated mean (the
/// paper's Fig. 5), from derived/<s>/validate/curves.parquet; degrees.
pub(super) fn lever_angle(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Figure, StageError> {
    let p = inputs.path(validate::curves(ctx))?;
    let c = read_table(&p)?;
    let pct = column(&c, &p, "percent")?;
    let deg = |v: Vec<f64>| v.into_iter().map(f64::to_degrees).collect::<Vec<f64>>();
    let (mm, ms, sm) = (
        deg(column(&c, &p, "measured_mean_rad")?),
        deg(column(&c, &p, "measured_sd_rad")?),
        deg(column(&c, &p, "simulated_mean_rad")?),
    );
    let mut measured = Series::line(format!("measured (mean {})", pm_label(cfg.band_sd)), pct.clone(), mm.clone(), 0);
    measured.band = Some(band(&mm, &ms, cfg.band_sd));
    let mut simulated = Series::line("simulated", pct, sm, 2);
    simulated.dashed = true;
    let has_measured = mm.iter().any(|v| v.is_finite());
    // A lever trial may be absent (then the caption says so); the simulated curve must be
    // there: without a simulated cycle it is dropped and the caption names it (see [`line`]).
    let mut series = if has_measured { vec![measured] } else { Vec::new() };
    series.push(simulated);
    let fig = LineFigure {
        title: format!("{}: lever angle over the cycle", ctx.subject.id),
        x_label: "cycle (%)".into(),
        y_label: "lever angle (°)".into(),
        series,
        width: Width::Single,
        log_y: false,
    };
    line(
        out,
        cfg,
        fig,
        &figure(ctx, "lever_angle"),
        if has_measured {
            format!(
                "Lever angle over the normalised cycle (push onset to push onset): measured mean {} (band) and the \
                 simulated best motion (dashed).",
                pm_label(cfg.band_sd)
            )
        } else {
            "Lever angle of the simulated best motion over its normalised cycle (dashed); the subject has no \
             measured lever trial to compare with."
                .into()
        },
    )
}

/// Best-so-far criterion against objective evaluations per scenario, algorithm and start, from
/// derived/<s>/optimize/<scenario>/convergence.parquet.
pub(super) fn convergence(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Figure, StageError> {
    let mut series: Vec<Series> = Vec::new();
    for sc in &ctx.cfg.optimize.scenarios {
        let p = inputs.path(optimize::convergence(ctx, sc))?;
        let t = read_table(&p)?;
        let algs = t.texts("algorithm").ok_or_else(|| StageError::content(&p, "no algorithm column"))?;
        let starts = t.texts("start").ok_or_else(|| StageError::content(&p, "no start column"))?;
        let (ev, best) = (column(&t, &p, "evaluations")?, column(&t, &p, "best_so_far")?);
        let keys: Vec<(String, String)> = (0..algs.len()).map(|i| (algs[i].clone(), starts[i].clone())).collect();
        for (a, st) in unique_in_order(keys.iter()) {
            let idx: Vec<usize> = (0..keys.len()).filter(|&i| keys[i].0 == *a && keys[i].1 == *st).collect();
            let k = series.len() + 1;
            let mut s = Series::line(
                format!("{sc}: {} from {}", a.to_uppercase().replace("CMAES", "CMA-ES"), st.replace('_', "-")),
                idx.iter().map(|&i| ev[i]).collect(),
                idx.iter().map(|&i| best[i]).collect(),
                k,
            );
            s.dashed = st == "random";
            series.push(s);
        }
    }
    let fig = LineFigure {
        title: format!("{}: optimizer convergence", ctx.subject.id),
        x_label: "objective evaluations".into(),
        y_label: "best fitness (J/m)".into(),
        series,
        width: Width::Double,
        log_y: true,
    };
    line(
        out,
        cfg,
        fig,
        &figure(ctx, "convergence"),
        "Optimizer convergence per scenario: best fitness so far (energy per distance with the scenario's \
                  terms, J/m; failures rank above the penalty, 1e5) against objective evaluations, per algorithm \
                  and start (solid: around the hand-tuned set; dashed: uniform random in the gene bounds)."
            .into(),
    )
}

/// The lever angle over time in the paper's sign (degrees, positive = backward): every
/// scenario's best motion over its replay, the first measured lever trial over as long a window
/// from its first push onset, and the paper's Fig. 5 range (dashed).
pub(super) fn lever_time(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Figure, StageError> {
    let mut sims: Vec<(String, TimeSeries)> = Vec::new();
    for sc in &ctx.cfg.optimize.scenarios {
        let p = inputs.path(optimize::best_motion(ctx, sc))?;
        sims.push((format!("simulated, {sc} scenario"), crate::parquet_io::read_channels(&p, &["lever_angle_r"])?));
    }
    let refs: Vec<(String, &TimeSeries)> = sims.iter().map(|(l, t)| (l.clone(), t)).collect();
    let title = format!("{}: lever angle over time", ctx.subject.id);
    let mut fig = crate::report::lever_time::paper_scenario_figure(&refs, &title)
        .ok_or_else(|| StageError::content(&figure(ctx, "lever_time"), "no simulated lever angle"))?;
    let t_end = fig.series.first().and_then(|s| s.x.last().copied()).unwrap_or(3.0);
    let mut measured_note = String::from("The subject has no measured lever trial.");
    if let Some(t) = ctx.subject.lever_trials().next() {
        let pp = inputs.path(preprocess::series(ctx, &t.name))?;
        let pre = crate::parquet_io::read_channels(&pp, &["lever_angle"])?;
        let ct = read_table(&inputs.path(cycles::cycles(ctx, &t.name))?)?;
        let onset = ct.floats("push_onset_s").and_then(|v| v.iter().copied().find(|x| x.is_finite()));
        if let (Some(a), Some(t0)) = (pre.scalar("lever_angle"), onset) {
            let (x, y): (Vec<f64>, Vec<f64>) = (0..a.len())
                .map(|i| (pre.start_s + i as f64 / pre.rate_hz - t0, a[i]))
                .filter(|(x, _)| (0.0..=t_end).contains(x))
                .map(|(x, v)| (x, crate::paper::paper_lever_deg(v)))
                .unzip();
            if !x.is_empty() {
                fig.series.insert(0, Series::line(format!("measured, {}", t.name), x, y, 0));
                measured_note =
                    format!("Measured: trial {} from its first push onset ({t0:.2} s into the recording).", t.name);
            }
        }
    }
    line(
        out,
        cfg,
        fig,
        &figure(ctx, "lever_time"),
        format!(
            "The paper's Fig. 5 reproduced: lever angle over time in the paper's sign (degrees, positive = handle \
             tilted backward, towards the user; propel's internal angle is the opposite), the best motion of \
             every scenario replayed from its start posture, beside the paper's simulated range (−5° to 55°, \
             dashed). {measured_note}"
        ),
    )
}

/// The tuning figure: the objective (mean ± SD over replicates) over the grid's varying
/// dimensions: a curve with error bars for one dimension (one line per combination of the others
/// for three or more), a heat map for two; the current chair and the recommended setting marked.
/// Settings that failed a requirement in a replicate are drawn apart, at their criterion I (mean
/// ± SD). Returns the figure (None when no setting has a finite value to draw) and the verdict's
/// text (with the interval against the current chair).
pub(super) fn tuning(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<(Option<Figure>, String), StageError> {
    use crate::optim::tune::DIMENSIONS;
    use crate::report::heatmap::{HeatMap, Outline};
    use crate::report::plot::Marker;
    let p = inputs.path(tune::settings(ctx))?;
    let s = read_table(&p)?;
    let dims: Vec<Vec<f64>> = DIMENSIONS.iter().map(|(k, _)| column(&s, &p, k)).collect::<Result<_, _>>()?;
    let (mean, sd) = (column(&s, &p, "objective_mean")?, column(&s, &p, "objective_sd")?);
    let (i_mean, i_sd) = (column(&s, &p, "criterion_mean")?, column(&s, &p, "criterion_sd")?);
    let (valid, current, recommended) =
        (column(&s, &p, "valid")?, column(&s, &p, "current")?, column(&s, &p, "recommended")?);
    let n = mean.len();
    let shown = |i: usize| if valid[i] == 1.0 { mean[i] } else { f64::NAN };
    // Where a setting's marker goes: its objective when valid, else its criterion I.
    let at = |i: usize| if valid[i] == 1.0 { mean[i] } else { i_mean[i] };
    let varying: Vec<usize> =
        (0..DIMENSIONS.len()).filter(|&d| unique_in_order(dims[d].iter().map(|v| v.to_bits())).len() > 1).collect();
    let rec = read_json(&inputs.path(tune::recommendation(ctx))?)?;
    let verdict = rec["verdict_text"].as_str().unwrap_or("no verdict").to_string();
    let interval = match (rec["difference"]["objective"]["diff"].as_f64(), rec["best"]["index"].as_u64()) {
        (Some(d), Some(b)) => format!(
            "; setting {b} vs current: {d:+.1} J/m, {:.1} % interval [{:+.1}, {:+.1}]",
            100.0 * rec["adjusted_confidence"].as_f64().unwrap_or(f64::NAN),
            rec["difference"]["objective"]["lo"].as_f64().unwrap_or(f64::NAN),
            rec["difference"]["objective"]["hi"].as_f64().unwrap_or(f64::NAN)
        ),
        _ => String::new(),
    };
    let text = format!("{verdict}{interval}");
    if !(0..n).any(|i| at(i).is_finite()) || (varying.len() == 2 && !(0..n).any(|i| shown(i).is_finite())) {
        return Ok((None, text));
    }
    let budget = &rec["budget"];
    let caption = format!(
        "Virtual fitting under the {} scenario: the optimizer's objective (J/m: the criterion I plus the \
         scenario's speed terms) of each chair setting re-optimised {} times ({} evaluations per search, the same \
         for every setting, the current chair included); mean ± SD over the replicates. Settings whose motion \
         failed a requirement (distance, cycles) in a replicate are not compared: drawn in orange at their \
         criterion I (heat map: grey). Square / black outline: the current chair; triangle / \
         vermilion outline: the recommended setting. Verdict: {verdict}{interval}.",
        rec["scenario"].as_str().unwrap_or("?"),
        budget["replicates"],
        budget["evaluations_per_search"],
    );
    let stem = figure(ctx, "tuning");
    let title = format!("{}: {}", ctx.subject.id, short_verdict(&rec));
    let drawn = if varying.len() == 2 {
        let (dx, dy) = (varying[0], varying[1]);
        let mut xs =
            unique_in_order(dims[dx].iter().map(|v| v.to_bits())).into_iter().map(f64::from_bits).collect::<Vec<_>>();
        let mut ys =
            unique_in_order(dims[dy].iter().map(|v| v.to_bits())).into_iter().map(f64::from_bits).collect::<Vec<_>>();
        xs.sort_by(f64::total_cmp);
        ys.sort_by(f64::total_cmp);
        let mut z = vec![vec![f64::NAN; xs.len()]; ys.len()];
        let mut text = vec![vec![String::new(); xs.len()]; ys.len()];
        let mut outlines = Vec::new();
        for i in 0..n {
            let (Some(c), Some(r)) =
                (xs.iter().position(|v| *v == dims[dx][i]), ys.iter().position(|v| *v == dims[dy][i]))
            else {
                continue;
            };
            z[r][c] = shown(i);
            text[r][c] = if valid[i] == 1.0 { format!("{:.0}±{:.0}", mean[i], sd[i]) } else { "failed".into() };
            if current[i] == 1.0 {
                outlines.push((c, r, Outline::Current));
            }
            if recommended[i] == 1.0 {
                outlines.push((c, r, Outline::Recommended));
            }
        }
        let map = HeatMap {
            title,
            x_label: DIMENSIONS[dx].1.into(),
            y_label: DIMENSIONS[dy].1.into(),
            z_label: "objective (J/m)".into(),
            x: xs,
            y: ys,
            z,
            text,
            outlines,
            width: Width::Single,
        };
        Figure { svg: commit(out, &stem, |st| map.write_scaled(st, cfg.png_scale))?, caption }
    } else {
        // x: the first varying dimension (lever length when none varies); one line per
        // combination of the others.
        let dx = varying.first().copied().unwrap_or(0);
        let others: Vec<usize> = varying.iter().copied().filter(|&d| d != dx).collect();
        let key = |i: usize| others.iter().map(|&d| dims[d][i].to_bits()).collect::<Vec<u64>>();
        let combos = unique_in_order((0..n).map(key));
        let mut series: Vec<Series> = combos
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let mut idx: Vec<usize> = (0..n).filter(|&i| key(i) == *c).collect();
                idx.sort_by(|&a, &b| dims[dx][a].total_cmp(&dims[dx][b]));
                let label = if others.is_empty() {
                    "mean ± SD over replicates".to_string()
                } else {
                    others
                        .iter()
                        .map(|&d| format!("{} {}", DIMENSIONS[d].0, dims[d][idx[0]]))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let mut ser = Series::line(
                    label,
                    idx.iter().map(|&i| dims[dx][i]).collect(),
                    idx.iter().map(|&i| shown(i)).collect(),
                    k + 1,
                );
                ser.points = true;
                ser.error = Some(idx.iter().map(|&i| sd[i]).collect());
                ser
            })
            .collect();
        let failed: Vec<usize> = (0..n).filter(|&i| valid[i] != 1.0).collect();
        if !failed.is_empty() {
            let mut f = Series::markers(
                "failed a requirement (its I)",
                failed.iter().map(|&i| dims[dx][i]).collect(),
                failed.iter().map(|&i| i_mean[i]).collect(),
                6,
                Marker::Circle,
            );
            f.error = Some(failed.iter().map(|&i| i_sd[i]).collect());
            series.push(f);
        }
        for (flag, label, marker, colour) in
            [(&current, "current chair", Marker::Square, 0), (&recommended, "recommended", Marker::Triangle, 2)]
        {
            let idx: Vec<usize> = (0..n).filter(|&i| flag[i] == 1.0).collect();
            if !idx.is_empty() {
                series.push(Series::markers(
                    label,
                    idx.iter().map(|&i| dims[dx][i]).collect(),
                    idx.iter().map(|&i| at(i)).collect(),
                    colour,
                    marker,
                ));
            }
        }
        let fig = LineFigure {
            title,
            x_label: DIMENSIONS[dx].1.into(),
            y_label: "objective (J/m)".into(),
            series,
            width: Width::Single,
            log_y: false,
        };
        line(out, cfg, fig, &stem, caption)?
    };
    Ok((Some(drawn), text))
}

/// The verdict in a few words for a figure title.
fn short_verdict(rec: &serde_json::Value) -> String {
    match rec["verdict"]["verdict"].as_str() {
        Some("better") | Some("current_invalid") => {
            let s = &rec["setting"];
            format!(
                "recommended lever {:.3} m, G {:.2}",
                s["lever_length_m"].as_f64().unwrap_or(f64::NAN),
                s["gear_ratio"].as_f64().unwrap_or(f64::NAN)
            )
        }
        Some("no_better") => "no setting better than the current chair".into(),
        _ => "no setting propels the chair".into(),
    }
}

/// Joint-angle figures (the paper's Fig. 3): per joint, both arms as mean ± k·SD over the subject's
/// cycles, time-normalised push onset to next push onset, in degrees.
pub(super) fn joint_angles(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Vec<Figure>, StageError> {
    let n = cfg.curve_points;
    let mut curves: Vec<[Vec<Vec<f64>>; 2]> = vec![[Vec::new(), Vec::new()]; JOINTS.len()];
    for t in ctx.subject.marker_trials() {
        let ik_p = inputs.path(ik::angles(ctx, &t.name))?;
        let ts = crate::parquet_io::read_timeseries(&ik_p)?;
        let cyc_p = inputs.path(cycles::cycles(ctx, &t.name))?;
        let cyc = read_table(&cyc_p)?;
        let (t0, t1) = (column(&cyc, &cyc_p, "push_onset_s")?, column(&cyc, &cyc_p, "end_s")?);
        for (j, base) in JOINTS.iter().enumerate() {
            for side in crate::types::Side::BOTH {
                let Some(q) = ts.scalar(&format!("q.{base}{}", side.suffix())) else { continue };
                let side = side.index();
                for (a, b) in t0.iter().zip(&t1) {
                    let c = crate::cycles::stats::normalise_inclusive(q, ts.rate_hz, ts.start_s, *a, *b, n);
                    curves[j][side].push(c.into_iter().map(f64::to_degrees).collect());
                }
            }
        }
    }
    let pct: Vec<f64> = (0..n).map(|k| 100.0 * k as f64 / (n - 1) as f64).collect();
    let mut figs = Vec::new();
    for (j, base) in JOINTS.iter().enumerate() {
        let mut series = Vec::new();
        for (side, label) in ["right arm", "left arm"].iter().enumerate() {
            if curves[j][side].is_empty() {
                continue;
            }
            let (m, sd) = mean_sd_curves(&curves[j][side], n);
            let mut s = Series::line(
                format!("{label} (mean {}, {} cycles)", pm_label(cfg.band_sd), curves[j][side].len()),
                pct.clone(),
                m.clone(),
                side + 1,
            );
            s.band = Some(band(&m, &sd, cfg.band_sd));
            s.dashed = side == 1;
            series.push(s);
        }
        if series.is_empty() {
            continue;
        }
        let name = base.replace('_', " ");
        let fig = LineFigure {
            title: format!("{}: {name}", ctx.subject.id),
            x_label: "cycle (%)".into(),
            y_label: "joint angle (°)".into(),
            series,
            width: Width::Single,
            log_y: false,
        };
        figs.push(line(
            out,
            cfg,
            fig,
            &figure(ctx, &format!("joint_{base}")),
            format!("Measured {name} angle (IK) over the normalised cycle, both arms, mean {}.", pm_label(cfg.band_sd)),
        )?);
    }
    Ok(figs)
}

/// Torque ranges per joint against the paper's Table 1: per arm the mean over cycles of each
/// cycle's minimum and maximum torque (bar), ± k·SD whiskers, from derived/<s>/envelopes/
/// summary.parquet; the paper's mean ± SD over its subjects beside. Two figures (shoulder;
/// elbow, forearm and wrist) so the small distal torques stay readable.
pub(super) fn torque_ranges(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Vec<Figure>, StageError> {
    let p = inputs.path(envelopes::summary(ctx))?;
    let t = read_table(&p)?;
    let joints = t.texts("joint").ok_or_else(|| StageError::content(&p, "no joint column"))?.to_vec();
    let (lo, lo_sd, hi, hi_sd) = (
        column(&t, &p, "mean_tau_min_nm")?,
        column(&t, &p, "sd_tau_min_nm")?,
        column(&t, &p, "mean_tau_max_nm")?,
        column(&t, &p, "sd_tau_max_nm")?,
    );
    let k = cfg.band_sd;
    let row = |j: &str| joints.iter().position(|x| x == j);
    let mut figs = Vec::new();
    for (stem, part, rows) in
        [("torque_ranges_shoulder", "shoulder", 0..3), ("torque_ranges_distal", "elbow, forearm and wrist", 3..7)]
    {
        let paper = &paper::TABLE1[rows];
        let mut series = Vec::new();
        for (s, (sfx, label)) in [("_r", "right arm"), ("_l", "left arm")].iter().enumerate() {
            let intervals: Vec<Interval> = paper
                .iter()
                .enumerate()
                .filter_map(|(c, pr)| {
                    row(&format!("{}{sfx}", pr.joint)).map(|i| Interval {
                        category: c,
                        lo: lo[i],
                        hi: hi[i],
                        lo_err: k * lo_sd[i],
                        hi_err: k * hi_sd[i],
                    })
                })
                .collect();
            if !intervals.is_empty() {
                series.push(RangeSeries { label: format!("{label} (mean {})", pm_label(k)), colour: s + 1, intervals });
            }
        }
        if series.is_empty() {
            continue;
        }
        series.push(paper_table1_series(paper, "paper Table 1 (mean ± SD)"));
        let fig = RangeFigure {
            title: format!("{}: joint torque range, {part}", ctx.subject.id),
            x_label: "joint torque (N·m)".into(),
            categories: paper.iter().map(|pr| pr.paper_joint.to_string()).collect(),
            series,
            references: Vec::new(),
            width: Width::Double,
            png_scale: cfg.png_scale,
        };
        figs.push(range(
            out,
            fig,
            &figure(ctx, stem),
            format!(
                "Range of joint torque, {part}: per arm the mean over cycles of each cycle's minimum and maximum \
                 (bar) with {} whiskers, beside the paper's Table 1 (mean ± SD over its 5 subjects; its signs are \
                 not defined, compare widths).",
                pm_label(k).trim_start_matches("± ")
            ),
        )?);
    }
    Ok(figs)
}

/// Cycle time and push share per cycle (each trial its own line of points) against the paper's
/// 0.9 s and 47.4 %, from derived/<s>/cycles/<trial>.cycles.parquet.
pub(super) fn cycle_stats(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Vec<Figure>, StageError> {
    let mut per_trial = Vec::new();
    for t in ctx.subject.propulsion_trials() {
        let p = inputs.path(cycles::cycles(ctx, &t.name))?;
        let c = read_table(&p)?;
        per_trial.push((t.name.clone(), column(&c, &p, "cycle_time_s")?, column(&c, &p, "push_percent")?));
    }
    let paper = |m: &str| paper::cycle_value(m).unwrap_or(f64::NAN);
    let mut figs = Vec::new();
    for (stem, metric, y_label, unit, pick) in [
        ("cycle_time", "cycle_time_s", "cycle time (s)", "s", 0usize),
        ("push_share", "push_percent", "push phase (% of cycle)", "%", 1),
    ] {
        let mut series: Vec<Series> = per_trial
            .iter()
            .enumerate()
            .map(|(k, (name, ct, pp))| {
                let y = if pick == 0 { ct.clone() } else { pp.clone() };
                let mut s = Series::line(name.clone(), (1..=y.len()).map(|i| i as f64).collect(), y, k + 1);
                s.points = true;
                s
            })
            .collect();
        let n_max = per_trial.iter().map(|t| t.1.len()).max().unwrap_or(0);
        let reference = paper(metric);
        if n_max > 0 && reference.is_finite() {
            series.push(Series::reference(
                format!("paper ({reference} {unit})"),
                vec![1.0, n_max as f64],
                vec![reference; 2],
                0,
            ));
        }
        if per_trial.iter().all(|t| t.1.is_empty()) {
            continue;
        }
        let fig = LineFigure {
            title: format!("{}: {}", ctx.subject.id, y_label.split(" (").next().unwrap_or(y_label)),
            x_label: "cycle number".into(),
            y_label: y_label.into(),
            series,
            width: Width::Single,
            log_y: false,
        };
        figs.push(line(
            out,
            cfg,
            fig,
            &figure(ctx, stem),
            format!(
                "{} per detected cycle, each trial its own line, against the paper's mean ({reference} {unit}, dashed).",
                y_label.split(" (").next().unwrap_or(y_label).replace("push phase", "Push phase share")
            )
            .replace("cycle time", "Cycle time"),
        )?);
    }
    Ok(figs)
}

/// Unit and axis label of a curves-table column from its name's suffix (`_n`, `_nm`, `_m`,
/// `_rad_s`, `_rad`), and the factor to the shown unit (radians are shown in degrees).
fn curve_axis(column: &str) -> Option<(String, f64)> {
    let (stem, unit, k) = if let Some(s) = column.strip_suffix("_rad_s") {
        (s, "rad/s", 1.0)
    } else if let Some(s) = column.strip_suffix("_rad") {
        (s, "°", 180.0 / std::f64::consts::PI)
    } else if let Some(s) = column.strip_suffix("_nm") {
        (s, "N·m", 1.0)
    } else if let Some(s) = column.strip_suffix("_n") {
        (s, "N", 1.0)
    } else if let Some(s) = column.strip_suffix("_m") {
        (s, "m", 1.0)
    } else {
        return None;
    };
    Some((format!("{} ({unit})", stem.replace('_', " ")), k))
}

/// The measured signals of every trial not on the lever (SmartWheel |F| and propulsive moment, or
/// the marker-only contact trace) over the normalised cycle, mean ± k·SD over the trial's cycles,
/// one figure per trial and signal, from derived/<s>/cycles/<trial>.curves.parquet. The lever's
/// cycle curve is the lever-angle figure (with the simulation); the tangential force of a
/// SmartWheel trial is its moment over the handrim radius and is not drawn twice.
pub(super) fn cycle_curves(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Vec<Figure>, StageError> {
    let mut figs = Vec::new();
    for t in ctx.subject.propulsion_trials().filter(|t| t.interface != crate::types::Interface::Lever) {
        let p = inputs.path(cycles::curves(ctx, &t.name))?;
        let c = read_table(&p)?;
        let cyc = column(&c, &p, "cycle")?;
        let pct = column(&c, &p, "percent")?;
        let ids = unique_in_order(cyc.iter().map(|v| *v as i64));
        let n = cyc.iter().filter(|v| **v as i64 == ids.first().copied().unwrap_or(0)).count();
        if ids.is_empty() || n == 0 {
            continue;
        }
        let x: Vec<f64> = pct.iter().take(n).copied().collect();
        let names: Vec<String> = c.names().into_iter().map(str::to_string).collect();
        for name in names {
            if matches!(name.as_str(), "cycle" | "percent" | "tangential_force_n") {
                continue;
            }
            let Some((y_label, k)) = curve_axis(&name) else { continue };
            let v = column(&c, &p, &name)?;
            let curves: Vec<Vec<f64>> = v.chunks(n).map(|ch| ch.iter().map(|y| y * k).collect()).collect();
            let (m, sd) = mean_sd_curves(&curves, n);
            if !m.iter().any(|y| y.is_finite()) {
                continue;
            }
            let mut s = Series::line(
                format!("{} cycles (mean {})", curves.len(), pm_label(cfg.band_sd)),
                x.clone(),
                m.clone(),
                1,
            );
            s.band = Some(band(&m, &sd, cfg.band_sd));
            let what = y_label.split(" (").next().unwrap_or(&y_label).to_string();
            let fig = LineFigure {
                title: format!("{} {}: {what} over the cycle", ctx.subject.id, t.name),
                x_label: "cycle (%)".into(),
                y_label: y_label.clone(),
                series: vec![s],
                width: Width::Single,
                log_y: false,
            };
            figs.push(line(
                out,
                cfg,
                fig,
                &figure(ctx, &format!("cycle_{}_{name}", t.name)),
                format!(
                    "Trial {}: {what} over the normalised cycle (push onset to push onset), mean {} over {} cycles.",
                    t.name,
                    pm_label(cfg.band_sd),
                    curves.len()
                ),
            )?);
        }
    }
    Ok(figs)
}

/// Marker residuals per marker: the RMS distance between measured and model marker over the
/// solved frames (mm), one bar per trial, from derived/<s>/ik/<trial>.report.json.
pub(super) fn marker_residuals(
    ctx: &StageCtx,
    cfg: &ReportConfig,
    out: &mut Outputs,
    inputs: &Inputs,
) -> Result<Option<Figure>, StageError> {
    let mut names: Vec<String> = Vec::new();
    let mut per_trial: Vec<(String, Vec<(String, f64)>)> = Vec::new();
    for t in ctx.subject.marker_trials() {
        let r = read_json(&inputs.path(ik::report(ctx, &t.name))?)?;
        let mut v = Vec::new();
        if let Some(m) = r["markers"].as_object() {
            for (name, x) in m {
                if let Some(rms) = x["rms_residual_m"].as_f64() {
                    if !names.contains(name) {
                        names.push(name.clone());
                    }
                    v.push((name.clone(), 1e3 * rms));
                }
            }
        }
        per_trial.push((t.name.clone(), v));
    }
    if names.is_empty() {
        return Ok(None);
    }
    // Right-arm markers first, then left, then the rest (ISB naming: leading R / L), each sorted.
    let key = |n: &str| {
        (
            if n.starts_with('R') {
                0
            } else if n.starts_with('L') {
                1
            } else {
                2
            },
            n.to_string(),
        )
    };
    names.sort_by_key(|n| key(n));
    let series: Vec<RangeSeries> = per_trial
        .iter()
        .enumerate()
        .map(|(k, (trial, v))| RangeSeries {
            label: trial.clone(),
            colour: k + 1,
            intervals: v
                .iter()
                .filter_map(|(n, mm)| {
                    names.iter().position(|x| x == n).map(|c| Interval {
                        category: c,
                        lo: 0.0,
                        hi: *mm,
                        lo_err: f64::NAN,
                        hi_err: f64::NAN,
                    })
                })
                .collect(),
        })
        .collect();
    let fig = RangeFigure {
        title: format!("{}: IK marker residuals", ctx.subject.id),
        x_label: "RMS residual (mm)".into(),
        categories: names,
        series,
        references: Vec::new(),
        width: Width::Single,
        png_scale: cfg.png_scale,
    };
    range(
        out,
        fig,
        &figure(ctx, "marker_residuals"),
        "Inverse kinematics: RMS distance between each measured marker and its model marker over the \
                  frames where it was seen (mm), per trial."
            .into(),
    )
    .map(Some)
}
