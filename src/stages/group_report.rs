//! `group_report`: the group report, reports/group/, built after the group tables (a
//! [`GroupStage`] after [`super::group`]):
//!
//! * `figures/table1_shoulder`, `figures/table1_distal`: Table 1 reproduced, per joint and arm
//!   the mean ± SD over subjects of each subject's mean cycle minimum and maximum torque (bars with
//!   SD whiskers), beside the paper's values;
//! * `figures/cycle_time`, `figures/push_share`: per subject the mean ± SD over its cycles and
//!   the group mean ± SD over subjects, against the paper's 0.9 s and 47.4 %;
//! * `tables/{cycle_stats,table1,validation}.csv` (copies of derived/group/);
//! * `report.md` and a self-contained `index.html`: the tables beside the paper's values, the
//!   figures, links to each subject's report that exists.
//!
//! Inputs are the group tables (and their CSVs, copied) and the subjects' cycle statistics; the
//! config is the `[report]` section and which subject reports exist, so a change of a report
//! option redraws it and nothing else.

use super::outputs::{cycles, group, group_report::*, optimize, report, tune, validate};
use super::{GroupCtx, GroupStage, Inputs, Outputs, Plan, Readiness, StageError};
use crate::paper;
use crate::report::lever_time::MeanCycle;
use crate::report::page::{Figure, Page, TextTable};
use crate::report::plot::Width;
use crate::report::range::{Interval, RangeFigure, RangeSeries, Reference, paper_table1_series};
use crate::tables::{Table, fmt_pm as pm};
use serde_json::json;
use std::path::PathBuf;

pub struct GroupReport;

/// Bump when the group report changes.
const VERSION: u32 = 5;

/// Writes a range figure beside `stem` through the outputs, as a page figure with `caption`.
/// Empty series follow the subject report's rule (`stages::report::figures`): dropped and named
/// in the caption; a figure left without data is refused.
fn write_figure(mut fig: RangeFigure, stem: PathBuf, caption: String, out: &mut Outputs) -> Result<Figure, StageError> {
    let dropped = fig.drop_empty_series();
    for (target, bytes) in crate::report::draft_figure(&stem, |s| fig.write(s))? {
        out.write_bytes(target, &bytes)?;
    }
    Ok(Figure { svg: stem.with_extension("svg"), caption }.noting_dropped(&dropped))
}

/// Writes a line figure beside `stem` (PNG at `png_scale`) through the outputs, as a page figure
/// with `caption`; empty series as [`write_figure`].
fn write_line(
    mut fig: crate::report::plot::LineFigure,
    stem: PathBuf,
    png_scale: u32,
    caption: String,
    out: &mut Outputs,
) -> Result<Figure, StageError> {
    let dropped = fig.drop_empty_series();
    for (target, bytes) in crate::report::draft_figure(&stem, |s| fig.write_scaled(s, png_scale))? {
        out.write_bytes(target, &bytes)?;
    }
    Ok(Figure { svg: stem.with_extension("svg"), caption }.noting_dropped(&dropped))
}

/// The files the report reads: the group tables with their CSVs (those that exist; cycle
/// statistics always) and every subject's cycle statistics that exist.
struct Sources {
    tables: Vec<(PathBuf, PathBuf)>,
    stats: Vec<(String, PathBuf)>,
    /// Per subject (that has them): the `paper` scenario's best motion, and the validate stage's
    /// mean curves and summary (the compared scenario).
    fig5: Vec<Fig5Sources>,
    /// Per subject (that has one): the tune stage's recommendation.json.
    tune: Vec<(String, PathBuf)>,
}

struct Fig5Sources {
    subject: String,
    paper_motion: Option<PathBuf>,
    paper_summary: Option<PathBuf>,
    curves: Option<PathBuf>,
    validate_summary: Option<PathBuf>,
}

fn sources(ctx: &GroupCtx) -> Sources {
    let tables = [
        (group::cycle_stats(ctx), group::cycle_stats_csv(ctx)),
        (group::table1(ctx), group::table1_csv(ctx)),
        (group::validation(ctx), group::validation_csv(ctx)),
    ]
    .into_iter()
    .filter(|(p, _)| p.exists())
    .collect();
    let stats = ctx
        .cfg
        .subjects
        .iter()
        .map(|s| (s.id.clone(), cycles::stats(&ctx.subject(s))))
        .filter(|(_, p)| p.exists())
        .collect();
    let has_paper = ctx.cfg.optimize.scenarios.iter().any(|s| s == "paper");
    let some = |p: PathBuf| if p.exists() { Some(p) } else { None };
    let fig5 = ctx
        .cfg
        .subjects
        .iter()
        .map(|s| {
            let c = ctx.subject(s);
            Fig5Sources {
                subject: s.id.clone(),
                paper_motion: if has_paper { some(optimize::best_motion(&c, "paper")) } else { None },
                paper_summary: if has_paper { some(optimize::summary(&c, "paper")) } else { None },
                curves: some(validate::curves(&c)),
                validate_summary: some(validate::summary(&c)),
            }
        })
        .collect();
    let tune = ctx
        .cfg
        .subjects
        .iter()
        .map(|s| (s.id.clone(), tune::recommendation(&ctx.subject(s))))
        .filter(|(_, p)| p.exists())
        .collect();
    Sources { tables, stats, fig5, tune }
}

/// The subjects whose report page exists (linked from the group page).
fn linked(ctx: &GroupCtx) -> Vec<String> {
    ctx.cfg.subjects.iter().filter(|s| report::index(&ctx.subject(s)).exists()).map(|s| s.id.clone()).collect()
}

impl GroupStage for GroupReport {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        VERSION
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[group::STAGE, report::STAGE]
    }
    fn plan(&self, ctx: &GroupCtx) -> Result<Readiness, StageError> {
        if !group::cycle_stats(ctx).exists() {
            return Ok(Readiness::Waiting("no group cycle statistics yet".into()));
        }
        let src = sources(ctx);
        let mut inputs: Vec<PathBuf> = src.tables.iter().map(|(p, _)| p.clone()).collect();
        inputs.extend(src.stats.iter().map(|(_, p)| p.clone()));
        for f in &src.fig5 {
            inputs.extend(
                [&f.paper_motion, &f.paper_summary, &f.curves, &f.validate_summary].into_iter().flatten().cloned(),
            );
        }
        inputs.extend(src.tune.iter().map(|(_, p)| p.clone()));
        let n_sources = inputs.len();
        inputs.extend(src.tables.iter().map(|(_, c)| c.clone()).filter(|c| c.exists()));
        let config = json!({"report": ctx.cfg.report, "linked_subjects": linked(ctx), "tables": n_sources});
        Ok(Readiness::Ready(Plan { inputs, config }))
    }
    fn run(&self, ctx: &GroupCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let src = sources(ctx);
        build(ctx, inputs, &src, &linked(ctx), out)
    }
}

fn build(
    ctx: &GroupCtx,
    inputs: &Inputs,
    src: &Sources,
    linked: &[String],
    out: &mut Outputs,
) -> Result<String, StageError> {
    let cfg = ctx.cfg;
    let dir = dir(cfg);
    let read = |p: PathBuf| -> Result<Table, StageError> { Ok(Table::read_parquet(&inputs.path(p)?)?) };
    let rc = &cfg.report;
    let mut figures = Vec::new();
    let mut tables = Vec::new();
    let n_sub = cfg.subjects.len();

    // Table 1.
    if let Some(t1) = inputs.optional(group::table1(ctx)) {
        let t = read(t1)?;
        let mut rows = Vec::new();
        for pr in paper::TABLE1.iter() {
            let side = |sfx: &str, c: &str| t.cell("joint", &format!("{}{sfx}", pr.joint), c);
            let range = |sfx: &str| {
                format!(
                    "{} ~ {}",
                    pm(side(sfx, "mean_tau_min_nm"), side(sfx, "sd_tau_min_nm"), 1),
                    pm(side(sfx, "mean_tau_max_nm"), side(sfx, "sd_tau_max_nm"), 1)
                )
            };
            rows.push(vec![
                format!("{} ({})", pr.paper_joint, pr.joint),
                format!("{} ~ {}", pm(pr.min_mean_nm, pr.min_sd_nm, 1), pm(pr.max_mean_nm, pr.max_sd_nm, 1)),
                range("_r"),
                range("_l"),
            ]);
        }
        tables.push(TextTable {
            caption: "Table 1: range of joint torque (N·m), mean ± SD over subjects".into(),
            header: vec![
                "joint".into(),
                "paper (5 subjects): min ~ max".into(),
                format!("propel right ({n_sub}): min ~ max"),
                format!("propel left ({n_sub}): min ~ max"),
            ],
            rows,
            note: "Per subject: the mean over cycles of each cycle's minimum and maximum torque; then mean ± SD \
                   over subjects. The paper gives one range per joint without naming the arm and does not state its \
                   sign conventions, so compare widths rather than signs; its shoulder elevation and rotation ranges \
                   exceed its own ±25 N·m simulation limit (see derived/group/table1.md)."
                .into(),
        });
        for (stem, part, rows) in
            [("table1_shoulder", "shoulder", 0..3), ("table1_distal", "elbow, forearm, wrist", 3..7)]
        {
            let paper = &paper::TABLE1[rows];
            let mut series = Vec::new();
            for (k, (sfx, label)) in [("_r", "propel right arm"), ("_l", "propel left arm")].iter().enumerate() {
                let intervals: Vec<Interval> = paper
                    .iter()
                    .enumerate()
                    .map(|(c, pr)| {
                        let v = |col: &str| t.cell("joint", &format!("{}{sfx}", pr.joint), col);
                        Interval {
                            category: c,
                            lo: v("mean_tau_min_nm"),
                            hi: v("mean_tau_max_nm"),
                            lo_err: rc.band_sd * v("sd_tau_min_nm"),
                            hi_err: rc.band_sd * v("sd_tau_max_nm"),
                        }
                    })
                    .collect();
                series.push(RangeSeries { label: format!("{label} ({n_sub} subjects)"), colour: k + 1, intervals });
            }
            series.push(paper_table1_series(paper, "paper Table 1"));
            let fig = RangeFigure {
                title: format!("Joint torque range, {part}: propel vs the paper"),
                x_label: "joint torque (N·m)".into(),
                categories: paper.iter().map(|pr| pr.paper_joint.to_string()).collect(),
                series,
                references: Vec::new(),
                width: Width::Double,
                png_scale: rc.png_scale,
            };
            figures.push(write_figure(
                fig,
                figure(ctx, stem),
                format!(
                    "Table 1 reproduced, {part}: mean over subjects of each subject's mean cycle minimum and maximum \
                     torque (bars), whiskers ±{} SD over subjects, beside the paper's mean ± SD.",
                    rc.band_sd
                ),
                out,
            )?);
        }
    }

    // Cycle statistics.
    let cs = read(group::cycle_stats(ctx))?;
    let mut rows = Vec::new();
    let metrics = cs.texts("metric").unwrap_or(&[]).to_vec();
    for m in &metrics {
        let paper = paper::cycle_value(m).map_or("–".to_string(), |v| format!("{v}"));
        let n = cs.column("n_subjects").map(|_| cs.cell("metric", m, "n_subjects")).unwrap_or(f64::NAN);
        rows.push(vec![
            m.clone(),
            pm(cs.cell("metric", m, "mean"), cs.cell("metric", m, "sd"), 3),
            if n.is_finite() { format!("{n:.0}") } else { "–".into() },
            paper,
        ]);
    }
    tables.push(TextTable {
        caption: "Cycle statistics: mean ± SD over subjects' means, beside the paper".into(),
        header: vec!["metric (unit in the name)".into(), "propel".into(), "subjects".into(), "paper".into()],
        rows,
        note: "The paper: mean driving cycle 0.9 s, push 47.4 %, recovery 52.5 % of the cycle.".into(),
    });
    let subject_stats: Vec<(String, Option<Table>)> =
        src.stats.iter().map(|(s, p)| (s.clone(), read(p.clone()).ok())).collect();
    for (stem, metric, label, unit) in [
        ("cycle_time", "cycle_time_s", "cycle time (s)", "s"),
        ("push_share", "push_percent", "push phase (% of cycle)", "%"),
    ] {
        let mut cats: Vec<String> = subject_stats.iter().map(|(s, _)| s.clone()).collect();
        let mut intervals: Vec<Interval> = subject_stats
            .iter()
            .enumerate()
            .filter_map(|(c, (_, t))| {
                let t = t.as_ref()?;
                let (m, s) = (
                    t.cell("trial", "all", &format!("mean_{metric}")),
                    t.cell("trial", "all", &format!("sd_{metric}")),
                );
                Some(Interval { category: c, lo: m, hi: m, lo_err: rc.band_sd * s, hi_err: rc.band_sd * s })
            })
            .collect();
        cats.push("group".into());
        let (gm, gs) = (cs.cell("metric", metric, "mean"), cs.cell("metric", metric, "sd"));
        let group = RangeSeries {
            label: format!("group (mean ± {} SD over subjects)", rc.band_sd),
            colour: 2,
            intervals: vec![Interval {
                category: cats.len() - 1,
                lo: gm,
                hi: gm,
                lo_err: rc.band_sd * gs,
                hi_err: rc.band_sd * gs,
            }],
        };
        intervals.retain(|i| i.lo.is_finite());
        let paper = paper::cycle_value(metric);
        let fig = RangeFigure {
            title: format!("Group: {}", label.split(" (").next().unwrap_or(label)),
            x_label: label.into(),
            categories: cats,
            series: vec![
                RangeSeries { label: format!("subject (mean ± {} SD over cycles)", rc.band_sd), colour: 1, intervals },
                group,
            ],
            references: paper
                .map(|v| vec![Reference { label: format!("paper ({v} {unit})"), value: v, colour: 0 }])
                .unwrap_or_default(),
            width: Width::Single,
            png_scale: rc.png_scale,
        };
        figures.push(write_figure(
            fig,
            figure(ctx, stem),
            format!(
                "{} per subject (mean ± {} SD over its cycles) and over the group (mean ± {} SD over subjects), \
                 against the paper's mean (dashed).",
                label
                    .split(" (")
                    .next()
                    .unwrap_or(label)
                    .replace("cycle time", "Cycle time")
                    .replace("push phase", "Push phase share"),
                rc.band_sd,
                rc.band_sd
            ),
            out,
        )?);
    }

    // Validation.
    if let Some(vp) = inputs.optional(group::validation(ctx)) {
        let v = read(vp)?;
        let mut rows = Vec::new();
        for (label, key, scale, unit) in [
            ("cycle time", "cycle_time_s", 1.0, "s"),
            ("push share", "push_percent", 1.0, "%"),
            ("lever angle range", "lever_angle_range", 180.0 / std::f64::consts::PI, "°"),
            ("lever shape correlation", "lever_shape_correlation", 1.0, "1"),
        ] {
            let g = |c: &str| v.cell("metric", key, c) * scale;
            rows.push(vec![
                format!("{label} ({unit})"),
                pm(g("mean_measured"), g("sd_measured"), 2),
                pm(g("mean_simulated"), g("sd_simulated"), 2),
                pm(g("mean_difference"), g("sd_difference"), 2),
            ]);
        }
        tables.push(TextTable {
            caption: "Simulated vs measured motion, mean ± SD over subjects".into(),
            header: vec!["metric".into(), "measured".into(), "simulated".into(), "difference".into()],
            rows,
            note: "Full table: tables/validation.csv (derived/group/validation.md explains each metric).".into(),
        });
    }

    let (fig5_figures, fig5_rows) = fig5(ctx, inputs, src, out)?;
    figures.extend(fig5_figures);
    if !fig5_rows.is_empty() {
        tables.push(TextTable {
            caption: "The paper's Fig. 5 and the measured conditions: the simulated motion per subject".into(),
            header: [
                "subject",
                "paper scenario: lever (°, paper sign)",
                "sweep (°)",
                "cycle (s)",
                "measured scenario: wheel rate (rad/s)",
                "cycle (s) sim / meas",
                "push (%) sim / meas",
                "lever shape r",
            ]
            .map(String::from)
            .to_vec(),
            rows: fig5_rows,
            note: format!(
                "Paper Fig. 5: {}° to {}° (sweep 60°), cycle about {} s, without driving resistance. Measured \
                 scenario: the experiment's 6° slope and 2 rad/s target. Lever angles in the paper's sign \
                 (positive = handle tilted backward; docs/lever-sign.md).",
                paper::SIM_LEVER_RANGE_DEG[0],
                paper::SIM_LEVER_RANGE_DEG[1],
                paper::SIM_CYCLE_TIME_S
            ),
        });
    }

    if let Some(t) = tune_table(inputs, src)? {
        tables.push(t);
    }

    let mut files = Vec::new();
    for (_, csv) in &src.tables {
        if let Some(csv) = inputs.optional(csv.clone()) {
            let name = csv.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
            let target = table(ctx, &name);
            let b = std::fs::read(&csv).map_err(|e| StageError::io(&csv, e))?;
            out.write_bytes(target.clone(), &b)?;
            files.push(target);
        }
    }
    files.extend(cfg.subjects.iter().filter(|s| linked.contains(&s.id)).map(|s| report::index(&ctx.subject(s))));
    let ct = (cs.cell("metric", "cycle_time_s", "mean"), cs.cell("metric", "cycle_time_s", "sd"));
    let pp = (cs.cell("metric", "push_percent", "mean"), cs.cell("metric", "push_percent", "sd"));
    let page = Page {
        title: format!("Group report: {n_sub} subjects, lever propulsion"),
        facts: vec![
            format!("Subjects: {}", cfg.subjects.iter().map(|s| s.id.as_str()).collect::<Vec<_>>().join(", ")),
            format!("Cycle time {} s (paper {} s)", pm(ct.0, ct.1, 3), paper::CYCLE[0].1),
            format!("Push phase {} % of the cycle (paper {} %)", pm(pp.0, pp.1, 1), paper::CYCLE[1].1),
        ],
        tables,
        figures,
        files,
    };
    let n_figs = page.figures.len();
    for (name, text) in [("report.md", page.markdown(&dir)), ("index.html", page.html(&dir))] {
        out.write_bytes(self::page(ctx, name), text.as_bytes())?;
    }
    Ok(format!("group report: {n_figs} figures -> {}", dir.display()))
}

/// The virtual-fitting verdict per subject (from each tune stage's recommendation.json): the
/// current chair, the verdict, the best setting and its difference to the current chair with the
/// interval; None when no subject has one.
fn tune_table(inputs: &Inputs, src: &Sources) -> Result<Option<TextTable>, StageError> {
    let mut rows = Vec::new();
    let mut level = f64::NAN;
    for (id, p) in &src.tune {
        let Some(p) = inputs.optional(p.clone()) else { continue };
        let b = std::fs::read(&p).map_err(|e| StageError::io(&p, e))?;
        let r: serde_json::Value = serde_json::from_slice(&b).map_err(|e| StageError::encode(&p, e))?;
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        let chair = |v: &serde_json::Value| {
            format!("lever {:.3} m, G {:.2}", f(&v["setting"]["lever_length_m"]), f(&v["setting"]["gear_ratio"]))
        };
        let d = &r["difference"]["objective"];
        level = f(&r["confidence"]);
        rows.push(vec![
            id.clone(),
            format!(
                "{} ({})",
                chair(&r["current"]),
                pm(f(&r["current"]["objective"]["mean"]), f(&r["current"]["objective"]["sd"]), 1)
            ),
            r["verdict_text"].as_str().unwrap_or("?").to_string(),
            if r["best"].is_null() { "–".into() } else { chair(&r["best"]) },
            if d.is_null() {
                "–".into()
            } else {
                format!(
                    "{:+.1} [{:+.1}, {:+.1}] ({:.1} %)",
                    f(&d["diff"]),
                    f(&d["lo"]),
                    f(&d["hi"]),
                    100.0 * f(&r["adjusted_confidence"])
                )
            },
            format!("{} × {}", r["budget"]["replicates"], r["budget"]["evaluations_per_search"]),
        ]);
    }
    if rows.is_empty() {
        return Ok(None);
    }
    Ok(Some(TextTable {
        caption: "Virtual wheelchair fitting per subject (the tune stage)".into(),
        header: [
            "subject",
            "current chair (objective J/m, mean ± SD)",
            "verdict",
            "best setting",
            "best − current, J/m [interval]",
            "replicates × evaluations",
        ]
        .map(String::from)
        .to_vec(),
        rows,
        note: format!(
            "Every setting, the current chair included, re-optimised with the same budget and independent seeds; \
             Welch's interval of the difference of mean objectives at {:.0} % before the Bonferroni adjustment (in \
             brackets: the adjusted level). A setting is named only when its interval lies below zero.",
            100.0 * level
        ),
    }))
}

/// The Fig. 5 reproduction: the `paper` scenario's lever angle over time per subject beside the
/// paper's range, the compared (`measured`) scenario's simulated mean cycle in time beside the
/// measured mean ± SD, and one table row per subject.
fn fig5(
    ctx: &GroupCtx,
    inputs: &Inputs,
    src: &Sources,
    out: &mut Outputs,
) -> Result<(Vec<Figure>, Vec<Vec<String>>), StageError> {
    use crate::report::lever_time::{measured_scenario_figure, paper_scenario_figure};
    let rc = &ctx.cfg.report;
    let mut figures = Vec::new();
    let mut rows = Vec::new();
    let mut paper_motions: Vec<(String, crate::series::TimeSeries)> = Vec::new();
    let mut simulated: Vec<(String, MeanCycle)> = Vec::new();
    let mut measured: Vec<MeanCycle> = Vec::new();
    let f = |v: f64, d: usize| if v.is_finite() { format!("{v:.d$}") } else { "–".into() };
    for s in &src.fig5 {
        let mut row = vec![s.subject.clone()];
        let opt = |p: &Option<PathBuf>| p.as_ref().and_then(|p| inputs.optional(p.clone()));
        match (opt(&s.paper_motion), opt(&s.paper_summary)) {
            (Some(p), Some(sp)) => {
                let ts = crate::parquet_io::read_channels(&p, &["lever_angle_r"])?;
                let b = std::fs::read(&sp).map_err(|e| StageError::io(&sp, e))?;
                let sum: serde_json::Value = serde_json::from_slice(&b).map_err(|e| StageError::encode(&sp, e))?;
                let r = &sum["replay"];
                let g = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
                row.push(format!("{} to {}", f(g("paper_lever_min_deg"), 0), f(g("paper_lever_max_deg"), 0)));
                row.push(f(g("lever_sweep_deg"), 0));
                row.push(f(g("cycle_time_s"), 2) + if r["stalled"].as_bool() == Some(true) { " (stalls)" } else { "" });
                paper_motions.push((s.subject.clone(), ts));
            }
            _ => row.extend(["–".to_string(), "–".into(), "–".into()]),
        }
        let vs = match s.validate_summary.as_ref().and_then(|p| inputs.optional(p.clone())) {
            Some(p) => {
                let b = std::fs::read(&p).map_err(|e| StageError::io(&p, e))?;
                serde_json::from_slice::<serde_json::Value>(&b).map_err(|e| StageError::encode(&p, e))?
            }
            None => serde_json::Value::Null,
        };
        let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        let ct = (num(&vs["cycle_time_s"]["simulated"]), num(&vs["cycle_time_s"]["measured"]));
        let pp = (num(&vs["push_percent"]["simulated"]), num(&vs["push_percent"]["measured"]));
        row.push(f(num(&vs["mean_wheel_rate_rad_s"]["simulated"]), 2));
        row.push(format!("{} / {}", f(ct.0, 2), f(ct.1, 2)));
        row.push(format!("{} / {}", f(pp.0, 1), f(pp.1, 1)));
        row.push(f(num(&vs["lever_shape"]["correlation"]), 3));
        rows.push(row);
        if let Some(p) = s.curves.as_ref().and_then(|p| inputs.optional(p.clone())) {
            let t = Table::read_parquet(&p)?;
            let col = |c: &str| t.floats(c).map(|v| v.to_vec()).unwrap_or_default();
            let percent = col("percent");
            simulated.push((
                s.subject.clone(),
                MeanCycle {
                    percent: percent.clone(),
                    mean_rad: col("simulated_mean_rad"),
                    sd_rad: col("simulated_sd_rad"),
                    cycle_time_s: ct.0,
                },
            ));
            measured.push(MeanCycle {
                percent,
                mean_rad: col("measured_mean_rad"),
                sd_rad: col("measured_sd_rad"),
                cycle_time_s: ct.1,
            });
        }
    }
    let refs: Vec<(String, &crate::series::TimeSeries)> = paper_motions.iter().map(|(l, t)| (l.clone(), t)).collect();
    if let Some(fig) = paper_scenario_figure(&refs, "Paper scenario: simulated lever angle over time") {
        figures.push(write_line(
            fig,
            figure(ctx, "fig5_paper"),
            rc.png_scale,
            format!(
                "The paper's Fig. 5 reproduced: each subject's best motion of the paper scenario (no driving \
                 resistance, 1.0 s horizon, GA of 30, ±25/±20/±10 N·m) replayed for 3 s, lever angle in the \
                 paper's sign (positive = backward), beside the paper's simulated range {}° to {}° (dashed).",
                paper::SIM_LEVER_RANGE_DEG[0],
                paper::SIM_LEVER_RANGE_DEG[1]
            ),
            out,
        )?);
    }
    // The group's measured mean cycle: the mean over subjects of their mean curves and SDs, on the
    // mean of their cycle times.
    let group_measured = mean_cycles(&measured).map(|mut m| {
        m.sd_rad.iter_mut().for_each(|v| *v *= rc.band_sd);
        m
    });
    if let Some(fig) =
        measured_scenario_figure(&simulated, group_measured.as_ref(), "Measured scenario: one cycle in time")
    {
        figures.push(write_line(
            fig,
            figure(ctx, "fig5_measured"),
            rc.png_scale,
            format!(
                "The measured conditions (6° slope, 2 rad/s target speed, the subjects' own torque envelopes as \
                 limits): each subject's simulated mean cycle in time since push onset (its mean curve over its \
                 replayed cycles on its own mean cycle time), beside the measured mean ± {} SD over subjects \
                 (band) on the measured mean cycle time.",
                rc.band_sd
            ),
            out,
        )?);
    }
    Ok((figures, rows))
}

/// The mean over `cycles` (same grid) of their mean and SD curves and cycle times; None without
/// one that has a finite cycle time.
fn mean_cycles(cycles: &[MeanCycle]) -> Option<MeanCycle> {
    let ok: Vec<&MeanCycle> = cycles
        .iter()
        .filter(|c| c.cycle_time_s.is_finite() && !c.percent.is_empty() && c.percent == cycles[0].percent)
        .collect();
    if ok.is_empty() {
        return None;
    }
    let n = ok[0].percent.len();
    let avg = |get: &dyn Fn(&MeanCycle) -> &Vec<f64>| -> Vec<f64> {
        (0..n)
            .map(|i| {
                let v: Vec<f64> = ok.iter().filter_map(|c| get(c).get(i).copied()).filter(|x| x.is_finite()).collect();
                if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
            })
            .collect()
    };
    Some(MeanCycle {
        percent: ok[0].percent.clone(),
        mean_rad: avg(&|c| &c.mean_rad),
        sd_rad: avg(&|c| &c.sd_rad),
        cycle_time_s: ok.iter().map(|c| c.cycle_time_s).sum::<f64>() / ok.len() as f64,
    })
}
