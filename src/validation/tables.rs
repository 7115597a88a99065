//! The validation tables and their Markdown: one subject's comparison rows, the mean
//! lever-angle curves, the group table over subjects.

use super::ValidationError;
use super::metrics::{Motion, Row, mean_curve, percent_grid};
use crate::tables::{Table, fmt_pm, mean_sd};

fn within_text(w: Option<bool>) -> String {
    match w {
        Some(true) => "yes".into(),
        Some(false) => "no".into(),
        None => String::new(),
    }
}

/// The validation table of [`super::comparison_rows`].
pub fn validation_table(title: &str, rows: &[Row]) -> Result<Table, ValidationError> {
    let mut t = Table::new(title);
    t.add_text("metric", rows.iter().map(|r| r.metric.clone()).collect())?;
    t.add_text("unit", rows.iter().map(|r| r.unit.to_string()).collect())?;
    for (c, f) in [
        ("measured", (|r: &Row| r.measured) as fn(&Row) -> f64),
        ("measured_sd", |r| r.measured_sd),
        ("simulated", |r| r.simulated),
        ("simulated_sd", |r| r.simulated_sd),
        ("difference", |r| r.difference),
    ] {
        t.add_float(c, rows.iter().map(f).collect())?;
    }
    t.add_text("within", rows.iter().map(|r| within_text(r.within)).collect())?;
    Ok(t)
}

/// The mean lever-angle curves: `percent`, `measured_mean_rad`, `measured_sd_rad`,
/// `simulated_mean_rad`, `simulated_sd_rad`.
pub fn curves_table(
    title: &str,
    measured: &Motion,
    simulated: &Motion,
    n_points: usize,
) -> Result<Table, ValidationError> {
    let (mm, msd) = mean_curve(&measured.lever_curves, n_points);
    let (sm, ssd) = mean_curve(&simulated.lever_curves, n_points);
    let mut t = Table::new(title);
    t.add_float("percent", percent_grid(n_points))?;
    for (c, v) in
        [("measured_mean_rad", mm), ("measured_sd_rad", msd), ("simulated_mean_rad", sm), ("simulated_sd_rad", ssd)]
    {
        t.add_float(c, v)?;
    }
    Ok(t)
}

/// A metric's name in the Markdown tables: a `_rad` suffix becomes `_deg` (values shown in °).
fn display_name(metric: &str) -> String {
    match metric.strip_suffix("_rad") {
        Some(base) => format!("{base}_deg"),
        None => metric.to_string(),
    }
    .replace('|', "\\|")
}

/// Display unit and scale of a unit for the Markdown tables (rad shown in degrees).
fn display(unit: &str) -> (&str, f64, usize) {
    match unit {
        "rad" => ("°", 180.0 / std::f64::consts::PI, 1),
        "s" => ("s", 1.0, 3),
        "%" => ("%", 1.0, 1),
        "N·m" => ("N·m", 1.0, 2),
        "1" => ("1", 1.0, 3),
        u => (u, 1.0, 3),
    }
}

/// One Markdown table row per table row (columns `metric, unit` and for each of `pairs` a
/// (mean column, SD column) shown as mean ± SD, then the plain `extra` columns).
fn markdown_rows(t: &Table, pairs: &[(&str, &str)], extra: &[&str]) -> String {
    let metric = t.texts("metric").unwrap_or(&[]);
    let unit = t.texts("unit").unwrap_or(&[]);
    let cols: Vec<(Vec<f64>, Vec<f64>)> =
        pairs.iter().map(|(m, s)| (t.floats(m).unwrap_or_default(), t.floats(s).unwrap_or_default())).collect();
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    let mut s = String::new();
    for i in 0..t.n_rows() {
        let u = unit.get(i).map_or("", String::as_str);
        let (du, scale, d) = display(u);
        let d = if metric.get(i).is_some_and(|m| m == "cycles_found") { 0 } else { d };
        s.push_str(&format!("| {} | {du} |", display_name(metric.get(i).map_or("", String::as_str))));
        for (m, sd) in &cols {
            s.push_str(&format!(" {} |", fmt_pm(at(m, i) * scale, at(sd, i) * scale, d)));
        }
        for c in extra {
            let v = match t.column(c) {
                Some(crate::tables::ColumnData::Text(v)) => v.get(i).cloned().unwrap_or_default(),
                Some(crate::tables::ColumnData::Int(v)) => v.get(i).map(|x| x.to_string()).unwrap_or_default(),
                Some(crate::tables::ColumnData::Float(v)) => {
                    let x = v.get(i).copied().unwrap_or(f64::NAN) * scale;
                    if x.is_finite() { format!("{x:.d$}") } else { "–".into() }
                }
                None => String::new(),
            };
            s.push_str(&format!(" {v} |"));
        }
        s.push('\n');
    }
    s
}

/// validation.md: the table with angles in degrees (labelled °) and the notes.
pub fn validation_markdown(title: &str, t: &Table, notes: &[String]) -> String {
    let mut s = format!(
        "### {title}\n\nAngles in degrees (°) here (names ending `_rad` shown as `_deg`); SI (rad) in the .parquet and .csv files.\n\n"
    );
    s.push_str("| metric | unit | measured (mean ± SD) | simulated (mean ± SD) | difference | within |\n");
    s.push_str("|---|---|---:|---:|---:|---|\n");
    let metric = t.texts("metric").unwrap_or(&[]);
    let unit = t.texts("unit").unwrap_or(&[]);
    let get = |c: &str| t.floats(c).unwrap_or_default();
    let (m, msd, sm, ssd, df) =
        (get("measured"), get("measured_sd"), get("simulated"), get("simulated_sd"), get("difference"));
    let within = t.texts("within").unwrap_or(&[]);
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    for i in 0..t.n_rows() {
        let name = metric.get(i).map_or("", String::as_str);
        let (du, scale, d) = display(unit.get(i).map_or("", String::as_str));
        let d = if name == "cycles_found" { 0 } else { d };
        s.push_str(&format!(
            "| {} | {du} | {} | {} | {} | {} |\n",
            display_name(name),
            fmt_pm(at(&m, i) * scale, at(&msd, i) * scale, d),
            fmt_pm(at(&sm, i) * scale, at(&ssd, i) * scale, d),
            fmt_pm(at(&df, i) * scale, f64::NAN, d),
            within.get(i).map_or("", String::as_str),
        ));
    }
    s.push_str(
        "\ndifference = simulated − measured. Per cycle (push onset to the next push onset) the minimum, maximum and \
         range (max − min), then mean ± SD over cycles. Shape rows: the value is in `difference`: RMSE between the \
         mean time-normalised lever-angle curves (0–100 %), the same after removing each curve's mean (centred), and \
         Pearson r (identical for centred curves). tau rows: measured = the envelopes stage's mean ± SD; `within` = \
         the simulated mean lies inside the envelope widened by k SD.\n",
    );
    for n in notes {
        s.push_str(&format!("\n{n}\n"));
    }
    s
}

/// The group table over subjects' validation tables (metric order: first seen): per metric
/// `unit`, `n_subjects` (with a finite difference), mean ± SD over subjects of `measured`,
/// `simulated` and `difference`, and `n_within` / `n_judged` (subjects whose `within` is yes /
/// yes or no).
pub fn group_validation_table(subjects: &[(String, Table)]) -> Result<Table, ValidationError> {
    let mut metrics: Vec<(String, String)> = Vec::new();
    for (_, t) in subjects {
        let (m, u) = (t.texts("metric").unwrap_or(&[]), t.texts("unit").unwrap_or(&[]));
        for (i, name) in m.iter().enumerate() {
            if !metrics.iter().any(|(x, _)| x == name) {
                metrics.push((name.clone(), u.get(i).cloned().unwrap_or_default()));
            }
        }
    }
    let value = |t: &Table, metric: &str, col: &str| -> f64 {
        let row = t.texts("metric").and_then(|v| v.iter().position(|x| x == metric));
        row.and_then(|r| t.floats(col).and_then(|v| v.get(r).copied())).unwrap_or(f64::NAN)
    };
    let within = |t: &Table, metric: &str| -> Option<bool> {
        let row = t.texts("metric").and_then(|v| v.iter().position(|x| x == metric))?;
        match t.texts("within")?.get(row)?.as_str() {
            "yes" => Some(true),
            "no" => Some(false),
            _ => None,
        }
    };
    let mut tab = Table::new("Validation: simulated vs measured, mean ± SD over subjects (SI units)");
    tab.add_text("metric", metrics.iter().map(|m| m.0.clone()).collect())?;
    tab.add_text("unit", metrics.iter().map(|m| m.1.clone()).collect())?;
    let n: Vec<i64> = metrics
        .iter()
        .map(|(m, _)| subjects.iter().filter(|(_, t)| value(t, m, "difference").is_finite()).count() as i64)
        .collect();
    tab.add_int("n_subjects", n)?;
    for c in ["measured", "simulated", "difference"] {
        let stats: Vec<(f64, f64)> = metrics
            .iter()
            .map(|(m, _)| mean_sd(&subjects.iter().map(|(_, t)| value(t, m, c)).collect::<Vec<f64>>()))
            .collect();
        tab.add_float(&format!("mean_{c}"), stats.iter().map(|s| s.0).collect())?;
        tab.add_float(&format!("sd_{c}"), stats.iter().map(|s| s.1).collect())?;
    }
    let judged: Vec<Vec<bool>> =
        metrics.iter().map(|(m, _)| subjects.iter().filter_map(|(_, t)| within(t, m)).collect()).collect();
    tab.add_int("n_within", judged.iter().map(|v| v.iter().filter(|x| **x).count() as i64).collect())?;
    tab.add_int("n_judged", judged.iter().map(|v| v.len() as i64).collect())?;
    Ok(tab)
}

/// Markdown of [`group_validation_table`], angles in degrees (labelled).
pub fn group_validation_markdown(t: &Table, n_subjects: usize) -> String {
    let mut s = format!(
        "### Validation: simulated vs measured, mean ± SD over {n_subjects} subjects\n\n\
         Angles in degrees (°) here (names ending `_rad` shown as `_deg`); SI (rad) in the .parquet and .csv files.\n\n\
         | metric | unit | measured | simulated | difference | n_subjects | within (of judged) |\n\
         |---|---|---:|---:|---:|---:|---:|\n"
    );
    let n = t.floats("n_subjects").unwrap_or_default();
    let (w, j) = (t.floats("n_within").unwrap_or_default(), t.floats("n_judged").unwrap_or_default());
    let body = markdown_rows(
        t,
        &[("mean_measured", "sd_measured"), ("mean_simulated", "sd_simulated"), ("mean_difference", "sd_difference")],
        &[],
    );
    for (i, line) in body.lines().enumerate() {
        let at = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
        let judged = at(&j);
        let wt = if judged > 0.0 { format!("{} / {}", at(&w), judged) } else { String::new() };
        s.push_str(&format!("{line} {} | {wt} |\n", at(&n)));
    }
    s.push_str(
        "\nPer subject: see derived/<subject>/validate/validation.md (difference = simulated − measured; shape rows \
         hold their RMSE or r in `difference`). Then mean ± SD over subjects.\n",
    );
    s
}

/// The per-cycle `lever_angle_rad` curves of a cycles-stage curves table `t` when they lie on
/// `n_points` points per cycle, one block per row of the cycles table `ct`; None otherwise (the
/// caller then normalises the lever angle itself).
pub fn curves_from_table(t: &Table, ct: &Table, n_points: usize) -> Option<Vec<Vec<f64>>> {
    let (Some(v), Some(p), Some(c)) = (t.floats("lever_angle_rad"), t.floats("percent"), t.floats("cycle")) else {
        return None;
    };
    let idx = ct.floats("index").unwrap_or_default();
    if n_points == 0 || v.len() != idx.len().saturating_mul(n_points) {
        return None;
    }
    let grid = percent_grid(n_points);
    let mut out = Vec::with_capacity(idx.len());
    for (k, i) in idx.iter().enumerate() {
        let r = k * n_points..(k + 1) * n_points;
        let (Some(vv), Some(pp), Some(cc)) = (v.get(r.clone()), p.get(r.clone()), c.get(r)) else { return None };
        if cc.iter().any(|x| x != i) || pp.iter().zip(&grid).any(|(a, b)| (a - b).abs() > 1e-9) {
            return None;
        }
        out.push(vv.to_vec());
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validation::ValidateConfig;
    use crate::validation::metrics::row;

    #[test]
    fn config_keys_and_group_table() {
        assert!(ValidateConfig::default().validate().is_ok());
        assert_eq!(ValidateConfig::default().points(51), 51);
        let c: ValidateConfig = toml::from_str("skip_initial_s = 1.0\ncurve_points = 51\n").unwrap();
        assert_eq!((c.skip_initial_s, c.points(101), c.envelope_sd_factor), (1.0, 51, 1.0));
        assert!(toml::from_str::<ValidateConfig>("skip_initial = 1.0\n").is_err());
        let e = ValidateConfig { curve_points: Some(1), ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("validate.curve_points"), "{e}");
        let e = ValidateConfig { skip_initial_s: -1.0, ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("validate.skip_initial_s"), "{e}");
        assert!(ValidateConfig { envelope_sd_factor: f64::NAN, ..Default::default() }.validate().is_err());
        let mk = |ct: f64, within: &str| {
            let rows = vec![
                row("cycle_time_s", "s", (1.0, 0.1), (ct, 0.0)),
                Row {
                    within: match within {
                        "yes" => Some(true),
                        "no" => Some(false),
                        _ => None,
                    },
                    ..row("tau_max.x", "N·m", (5.0, 1.0), (4.0, 0.0))
                },
            ];
            validation_table("v", &rows).unwrap()
        };
        let g = group_validation_table(&[
            ("A".into(), mk(0.8, "yes")),
            ("B".into(), mk(1.0, "no")),
            ("C".into(), mk(f64::NAN, "")),
        ])
        .unwrap();
        assert_eq!(g.texts("metric").unwrap(), &["cycle_time_s", "tau_max.x"]);
        assert_eq!(g.floats("n_subjects").unwrap(), vec![2.0, 3.0]);
        let (m, s) = (g.floats("mean_simulated").unwrap(), g.floats("sd_simulated").unwrap());
        assert!((m[0] - 0.9).abs() < 1e-12 && (s[0] - 0.02f64.sqrt()).abs() < 1e-12);
        assert!((g.floats("mean_difference").unwrap()[0] + 0.1).abs() < 1e-12);
        assert_eq!(g.floats("n_within").unwrap(), vec![0.0, 1.0]);
        assert_eq!(g.floats("n_judged").unwrap(), vec![0.0, 2.0]);
        let md = group_validation_markdown(&g, 3);
        assert!(md.contains("| tau_max.x | N·m | 5.00 ± 0.00 | 4.00 ± 0.00 | -1.00 ± 0.00 | 3 | 1 / 2 |"), "{md}");
    }
}
