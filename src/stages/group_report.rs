//! The group report, reports/group/, built after the group tables ([`super::group`]):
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
//! Cached as record `group_report` in derived/group/manifest.json: inputs are the group tables
//! and the subjects' cycle statistics, config the `[report]` section, so a change of a report
//! option redraws it and nothing else.

use super::StageError;
use super::group::{PAPER_CYCLE, PAPER_TABLE1, PaperRow, cached_step, cell, group_dir, pm};
use crate::config::Config;
use crate::report::page::{Figure, Page, TextTable};
use crate::report::plot::Width;
use crate::report::range::{Interval, RangeFigure, RangeSeries, Reference};
use crate::tables::Table;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Bump when the group report changes.
pub const GROUP_REPORT_VERSION: u32 = 2;
/// Record name in derived/group/manifest.json.
pub const GROUP_REPORT_RECORD: &str = "group_report";

/// reports/group.
pub fn group_report_dir(cfg: &Config) -> PathBuf {
    cfg.reports_dir().join("group")
}

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

fn read(p: &Path) -> Result<Table, StageError> {
    Table::read_parquet(p).map_err(|e| err(format!("{}: {e}", p.display())))
}

/// Writes a range figure atomically beside `stem`; returns the SVG path and every file.
fn write_figure(fig: &RangeFigure, stem: &Path, written: &mut Vec<PathBuf>) -> Result<PathBuf, StageError> {
    for (target, bytes) in crate::report::draft_figure(stem, |s| fig.write(s)).map_err(err)? {
        crate::atomic::write_bytes(&target, &bytes).map_err(|e| err(format!("{}: {e}", target.display())))?;
        written.push(target);
    }
    Ok(stem.with_extension("svg"))
}

/// The paper's Table 1 rows `paper` as a range series in black, category i = `paper[i]`: mean
/// minimum to mean maximum torque with the SDs as whiskers (N·m).
pub(crate) fn paper_table1_series(paper: &[PaperRow], label: &str) -> RangeSeries {
    RangeSeries {
        label: label.into(),
        colour: 0,
        intervals: paper
            .iter()
            .enumerate()
            .map(|(c, pr)| Interval { category: c, lo: pr.2, hi: pr.4, lo_err: pr.3, hi_err: pr.5 })
            .collect(),
    }
}

/// Builds reports/group/ when derived/group/cycle_stats.parquet exists (None otherwise); returns
/// a one-line summary ("group_report: fresh" when nothing changed and `force` is false).
pub fn run_group_report(cfg: &Config, force: bool) -> Result<Option<String>, StageError> {
    let gdir = group_dir(cfg);
    let cs_p = gdir.join("cycle_stats.parquet");
    if cfg.subjects.is_empty() || !cs_p.exists() {
        return Ok(None);
    }
    let t1_p = gdir.join("table1.parquet");
    let val_p = gdir.join("validation.parquet");
    let stats: Vec<(String, PathBuf)> = cfg
        .subjects
        .iter()
        .map(|s| (s.id.clone(), cfg.derived_dir().join(&s.id).join("cycles").join("stats.parquet")))
        .collect();
    let mut sources: Vec<PathBuf> = vec![cs_p.clone()];
    sources.extend([&t1_p, &val_p].into_iter().filter(|p| p.exists()).cloned());
    sources.extend(stats.iter().map(|s| s.1.clone()).filter(|p| p.exists()));
    let dir = group_report_dir(cfg);
    let linked: Vec<String> = cfg
        .subjects
        .iter()
        .filter(|s| cfg.reports_dir().join(&s.id).join("index.html").exists())
        .map(|s| s.id.clone())
        .collect();
    let config = json!({"report": cfg.report, "linked_subjects": linked, "tables": sources.len()});
    let run = || build(cfg, &dir, &cs_p, &t1_p, &val_p, &stats, &linked);
    cached_step(cfg, GROUP_REPORT_RECORD, GROUP_REPORT_VERSION, config, &sources, force, run).map(Some)
}

fn build(
    cfg: &Config,
    dir: &Path,
    cs_p: &Path,
    t1_p: &Path,
    val_p: &Path,
    stats: &[(String, PathBuf)],
    linked: &[String],
) -> Result<(Vec<PathBuf>, String), StageError> {
    crate::atomic::sweep_temporaries(dir);
    crate::atomic::sweep_temporaries(&dir.join("figures"));
    let rc = &cfg.report;
    let mut written = Vec::new();
    let mut figures = Vec::new();
    let mut tables = Vec::new();
    let n_sub = cfg.subjects.len();

    // Table 1.
    if t1_p.exists() {
        let t = read(t1_p)?;
        let mut rows = Vec::new();
        for pr in PAPER_TABLE1.iter() {
            let side = |sfx: &str, c: &str| cell(&t, "joint", &format!("{}{sfx}", pr.1), c);
            let range = |sfx: &str| {
                format!(
                    "{} ~ {}",
                    pm(side(sfx, "mean_tau_min_nm"), side(sfx, "sd_tau_min_nm"), 1),
                    pm(side(sfx, "mean_tau_max_nm"), side(sfx, "sd_tau_max_nm"), 1)
                )
            };
            rows.push(vec![
                format!("{} ({})", pr.0, pr.1),
                format!("{} ~ {}", pm(pr.2, pr.3, 1), pm(pr.4, pr.5, 1)),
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
            let paper = &PAPER_TABLE1[rows];
            let mut series = Vec::new();
            for (k, (sfx, label)) in [("_r", "propel right arm"), ("_l", "propel left arm")].iter().enumerate() {
                let intervals: Vec<Interval> = paper
                    .iter()
                    .enumerate()
                    .map(|(c, pr)| {
                        let v = |col: &str| cell(&t, "joint", &format!("{}{sfx}", pr.1), col);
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
                categories: paper.iter().map(|pr| pr.0.to_string()).collect(),
                series,
                references: Vec::new(),
                width: Width::Double,
                png_scale: rc.png_scale,
            };
            figures.push(Figure {
                svg: write_figure(&fig, &dir.join(format!("figures/{stem}")), &mut written)?,
                caption: format!(
                    "Table 1 reproduced, {part}: mean over subjects of each subject's mean cycle minimum and maximum \
                     torque (bars), whiskers ±{} SD over subjects, beside the paper's mean ± SD.",
                    rc.band_sd
                ),
            });
        }
    }

    // Cycle statistics.
    let cs = read(cs_p)?;
    let mut rows = Vec::new();
    let metrics = cs.texts("metric").unwrap_or(&[]).to_vec();
    for m in &metrics {
        let paper = PAPER_CYCLE.iter().find(|p| p.0 == m).map_or("–".to_string(), |p| format!("{}", p.1));
        let n = cs.column("n_subjects").map(|_| cell(&cs, "metric", m, "n_subjects")).unwrap_or(f64::NAN);
        rows.push(vec![
            m.clone(),
            pm(cell(&cs, "metric", m, "mean"), cell(&cs, "metric", m, "sd"), 3),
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
        stats.iter().map(|(s, p)| (s.clone(), Table::read_parquet(p).ok())).collect();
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
                    cell(t, "trial", "all", &format!("mean_{metric}")),
                    cell(t, "trial", "all", &format!("sd_{metric}")),
                );
                Some(Interval { category: c, lo: m, hi: m, lo_err: rc.band_sd * s, hi_err: rc.band_sd * s })
            })
            .collect();
        cats.push("group".into());
        let (gm, gs) = (cell(&cs, "metric", metric, "mean"), cell(&cs, "metric", metric, "sd"));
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
        let paper = PAPER_CYCLE.iter().find(|p| p.0 == metric).map(|p| p.1);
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
        figures.push(Figure {
            svg: write_figure(&fig, &dir.join(format!("figures/{stem}")), &mut written)?,
            caption: format!(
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
        });
    }

    // Validation.
    if val_p.exists() {
        let v = read(val_p)?;
        let mut rows = Vec::new();
        for (label, key, scale, unit) in [
            ("cycle time", "cycle_time_s", 1.0, "s"),
            ("push share", "push_percent", 1.0, "%"),
            ("lever angle range", "lever_angle_range", 180.0 / std::f64::consts::PI, "°"),
            ("lever shape correlation", "lever_shape_correlation", 1.0, "1"),
        ] {
            let g = |c: &str| cell(&v, "metric", key, c) * scale;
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

    let mut files = Vec::new();
    for src in [cs_p, t1_p, val_p] {
        let csv = src.with_extension("csv");
        if src.exists() && csv.exists() {
            let name = csv.file_name().map(|n| n.to_os_string()).unwrap_or_default();
            let target = dir.join("tables").join(name);
            let b = std::fs::read(&csv).map_err(|e| err(format!("{}: {e}", csv.display())))?;
            crate::atomic::write_bytes(&target, &b).map_err(|e| err(format!("{}: {e}", target.display())))?;
            written.push(target.clone());
            files.push(target);
        }
    }
    files.extend(linked.iter().map(|s| cfg.reports_dir().join(s).join("index.html")));
    let ct = (cell(&cs, "metric", "cycle_time_s", "mean"), cell(&cs, "metric", "cycle_time_s", "sd"));
    let pp = (cell(&cs, "metric", "push_percent", "mean"), cell(&cs, "metric", "push_percent", "sd"));
    let page = Page {
        title: format!("Group report: {n_sub} subjects, lever propulsion"),
        facts: vec![
            format!("Subjects: {}", cfg.subjects.iter().map(|s| s.id.as_str()).collect::<Vec<_>>().join(", ")),
            format!("Cycle time {} s (paper 0.9 s)", pm(ct.0, ct.1, 3)),
            format!("Push phase {} % of the cycle (paper 47.4 %)", pm(pp.0, pp.1, 1)),
        ],
        tables,
        figures,
        files,
    };
    let n_figs = page.figures.len();
    for (name, text) in [("report.md", page.markdown(dir)), ("index.html", page.html(dir))] {
        let p = dir.join(name);
        crate::atomic::write_bytes(&p, text.as_bytes()).map_err(|e| err(format!("{}: {e}", p.display())))?;
        written.push(p);
    }
    Ok((written, format!("group report: {n_figs} figures -> {}", dir.display())))
}
