//! `pipeline dynamics --urdf FILE --states IN.csv --out OUT.csv`: rigid-body dynamics of a
//! model for a table of states.
//!
//! Input: a CSV file (separator `,`, or `;` or tab if the header has one; blank lines and lines
//! starting with `#` are skipped). Before the header, a comment `# gravity: gx gy gz` (m/s², in
//! the URDF's world frame; commas allowed) sets gravity; without it the model default
//! (0, 0, -9.81) applies (Z up, as URDFs and the reference models are; propel's ISB models,
//! Y up, need `# gravity: 0 -9.81 0`). The header names the columns; for joint i (q order, i.e. the
//! URDF's `<joint>` order, fixed joints skipped) with URDF name NAME:
//!
//! | quantity | unit | column names accepted | required |
//! | --- | --- | --- | --- |
//! | q | rad | `q<i>`, `q_<NAME>`, `<NAME>` | yes |
//! | qd | rad/s | `qd<i>`, `qd_<NAME>` | no (absent = 0) |
//! | qdd | rad/s² | `qdd<i>`, `qdd_<NAME>` | no |
//! | tau | N·m | `tau<i>`, `tau_<NAME>` | no |
//!
//! plus an optional `time` column (copied through). Other columns are ignored. A group (qd,
//! qdd, tau) must be complete or absent. An empty cell or `NaN` is a missing value: the
//! outputs of that row that depend on it are NaN.
//!
//! Output (written atomically), its columns named by joint (NAME as above) and in the order of
//! the input's q columns (the model's order when they are given by index): `time` (if given), then `rnea.<NAME>` = M qdd + C qd + g (N·m, if qdd given),
//! `aba.<NAME>` = M⁻¹(tau − C qd − g) (rad/s², if tau given), `gravity.<NAME>` = g(q) (N·m), and
//! `m.<ROW NAME>.<COLUMN NAME>` = M(q) row by row (kg·m²). Another library's joint order for the
//! same URDF may differ from propel's (Pinocchio's puts the left arm of arms14 first): a table in
//! that order, its q columns named, is answered in that order and every output names its joint,
//! so nothing is compared by position by accident. Numbers are written so that they read back to the same f64.

use crate::dynamics::{Data, DynamicsError, aba, crba, gravity_torques, rnea};
use crate::model::{Model, urdf};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

/// What can go wrong running `pipeline dynamics`: the file and line at fault and why.
#[derive(Debug, thiserror::Error)]
pub enum StatesError {
    #[error(transparent)]
    Urdf(#[from] urdf::UrdfError),
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// Something wrong with line `line` of the states file `file`.
    #[error("{file}: line {line}: {message}")]
    Line { file: String, line: usize, message: String },
    #[error("{file}: no header row (expected columns q0..q{last})")]
    NoHeader { file: String, last: usize },
    #[error("{file}: line {line}: {source}")]
    Dynamics { file: String, line: usize, source: DynamicsError },
}

fn line_err(file: &str, line: usize, message: impl Into<String>) -> StatesError {
    StatesError::Line { file: file.to_string(), line, message: message.into() }
}

/// Column indices of the input groups.
struct Columns {
    time: Option<usize>,
    q: Vec<usize>,
    qd: Option<Vec<usize>>,
    qdd: Option<Vec<usize>>,
    tau: Option<Vec<usize>>,
    width: usize,
}

fn find_group(
    model: &Model,
    header: &[String],
    file: &str,
    line: usize,
    prefix: &str,
    bare_names: bool,
) -> Result<Option<Vec<usize>>, StatesError> {
    let pos = |name: &str| header.iter().position(|h| h == name);
    let mut found = Vec::with_capacity(model.nq());
    let mut missing = Vec::new();
    for (i, name) in model.joint_names().enumerate() {
        let hit = pos(&format!("{prefix}{i}"))
            .or_else(|| pos(&format!("{prefix}_{name}")))
            .or_else(|| if bare_names { pos(name) } else { None });
        match hit {
            Some(c) => found.push(c),
            None => missing.push(format!("{prefix}{i} ({name})")),
        }
    }
    if missing.is_empty() {
        Ok(Some(found))
    } else if found.is_empty() && !bare_names {
        Ok(None)
    } else {
        Err(line_err(
            file,
            line,
            format!(
                "the {prefix} columns are incomplete: missing {} (expected {prefix}0..{prefix}{} or {prefix}_<joint name>{})",
                missing.join(", "),
                model.nq().saturating_sub(1),
                if bare_names { " or the joint names" } else { "" }
            ),
        ))
    }
}

fn split<'a>(line: &'a str, sep: char) -> impl Iterator<Item = String> + 'a {
    line.split(sep).map(|c| c.trim().trim_matches('"').trim().to_string())
}

fn parse_cell(cell: &str) -> Option<f64> {
    if cell.is_empty() || cell.eq_ignore_ascii_case("nan") {
        return Some(f64::NAN);
    }
    cell.parse::<f64>().ok()
}

/// `# gravity: gx gy gz`: None if the line is not such a comment, Some(None) if malformed.
fn gravity_comment(line: &str) -> Option<Option<nalgebra::Vector3<f64>>> {
    let rest = line.strip_prefix('#')?.trim_start();
    let (key, value) = rest.split_once(':')?;
    if !key.trim().eq_ignore_ascii_case("gravity") {
        return None;
    }
    let v: Vec<f64> = value
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<Vec<f64>>>()
        .unwrap_or_default();
    Some(if v.len() == 3 { Some(nalgebra::Vector3::new(v[0], v[1], v[2])) } else { None })
}

/// Shortest text that reads back to the same f64 (exponent form for very small or large).
fn num(v: f64) -> String {
    let a = v.abs();
    if v != 0.0 && a.is_finite() && !(1e-4..1e15).contains(&a) { format!("{v:e}") } else { format!("{v}") }
}

/// The output columns (see the module docs): named by joint, joints in `order` (q indices).
fn output_header(model: &Model, order: &[usize], time: bool, rnea: bool, aba: bool) -> Vec<String> {
    let names: Vec<&str> = model.joint_names().collect();
    let mut h: Vec<String> = Vec::new();
    if time {
        h.push("time".into());
    }
    for (quantity, given) in [("rnea", rnea), ("aba", aba), ("gravity", true)] {
        if given {
            h.extend(order.iter().map(|&j| format!("{quantity}.{}", names[j])));
        }
    }
    for &r in order {
        h.extend(order.iter().map(|&c| format!("m.{}.{}", names[r], names[c])));
    }
    h
}

/// Runs the dynamics on every row of `states_csv` and writes `out_csv` (see the module docs).
/// Returns a one-line summary.
pub fn run_dynamics(urdf: &Path, states_csv: &Path, out_csv: &Path) -> Result<String, StatesError> {
    let mut model = urdf::load_file(urdf)?;
    let file = states_csv.display().to_string();
    let reader = BufReader::new(
        std::fs::File::open(states_csv).map_err(|source| StatesError::Io { path: states_csv.into(), source })?,
    );
    let mut lines = reader.lines().enumerate();
    let n = model.nq();
    // header
    let (hline, header_text) = loop {
        match lines.next() {
            None => return Err(StatesError::NoHeader { file, last: n.saturating_sub(1) }),
            Some((k, l)) => {
                let l = l.map_err(|e| line_err(&file, k + 1, e.to_string()))?;
                let t = l.trim().trim_start_matches('\u{feff}');
                if let Some(g) = gravity_comment(t) {
                    let g = g.ok_or_else(|| {
                        line_err(&file, k + 1, "expected '# gravity: gx gy gz' (three numbers, m/s²)")
                    })?;
                    model.set_gravity(g);
                    continue;
                }
                if t.is_empty() || t.starts_with('#') {
                    continue;
                }
                break (k + 1, t.to_string());
            }
        }
    };
    let sep = if header_text.contains('\t') {
        '\t'
    } else if header_text.contains(';') {
        ';'
    } else {
        ','
    };
    let header: Vec<String> = split(&header_text, sep).collect();
    let cols = Columns {
        time: header.iter().position(|h| h.eq_ignore_ascii_case("time")),
        q: find_group(&model, &header, &file, hline, "q", true)?.unwrap_or_default(),
        qd: find_group(&model, &header, &file, hline, "qd", false)?,
        qdd: find_group(&model, &header, &file, hline, "qdd", false)?,
        tau: find_group(&model, &header, &file, hline, "tau", false)?,
        width: header.len(),
    };
    // The joints in the order of their q columns in the input.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| cols.q[i]);
    let out_header = output_header(&model, &order, cols.time.is_some(), cols.qdd.is_some(), cols.tau.is_some());
    let mut data = Data::new(&model);
    let (mut q, mut qd, mut qdd, mut tau) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut rows = 0usize;
    let mut cells: Vec<f64> = Vec::with_capacity(cols.width);
    let write = |tmp: &Path| -> Result<(), StatesError> {
        let io = |source: std::io::Error| StatesError::Io { path: out_csv.into(), source };
        let f = std::fs::File::create(tmp).map_err(io)?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(w, "{}", out_header.join(",")).map_err(io)?;
        let mut rec: Vec<String> = Vec::with_capacity(out_header.len());
        for (k, l) in lines {
            let line_no = k + 1;
            let l = l.map_err(|e| line_err(&file, line_no, e.to_string()))?;
            let t = l.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            cells.clear();
            for (c, cell) in split(t, sep).enumerate() {
                if c >= cols.width {
                    if cell.is_empty() {
                        continue;
                    }
                    return Err(line_err(
                        &file,
                        line_no,
                        format!("more fields than the {} header columns", cols.width),
                    ));
                }
                let v = parse_cell(&cell).ok_or_else(|| {
                    let name = header.get(c).map(String::as_str).unwrap_or("");
                    line_err(&file, line_no, format!("column '{name}': '{cell}' is not a number"))
                })?;
                cells.push(v);
            }
            if cells.len() != cols.width {
                return Err(line_err(&file, line_no, format!("{} fields, the header has {}", cells.len(), cols.width)));
            }
            let get = |idx: &[usize], dst: &mut [f64]| {
                for (d, &c) in dst.iter_mut().zip(idx) {
                    *d = cells.get(c).copied().unwrap_or(f64::NAN);
                }
            };
            get(&cols.q, &mut q);
            if let Some(c) = &cols.qd {
                get(c, &mut qd);
            }
            rec.clear();
            if let Some(c) = cols.time {
                rec.push(num(cells.get(c).copied().unwrap_or(f64::NAN)));
            }
            let e = |source: DynamicsError| StatesError::Dynamics { file: file.clone(), line: line_no, source };
            if let Some(c) = &cols.qdd {
                get(c, &mut qdd);
                let t = rnea(&model, &mut data, &q, &qd, &qdd, &[]).map_err(e)?;
                rec.extend(order.iter().map(|&i| num(t[i])));
            }
            if let Some(c) = &cols.tau {
                get(c, &mut tau);
                let a = aba(&model, &mut data, &q, &qd, &tau, &[]).map_err(e)?;
                rec.extend(order.iter().map(|&i| num(a[i])));
            }
            let g = gravity_torques(&model, &mut data, &q).map_err(e)?;
            rec.extend(order.iter().map(|&i| num(g[i])));
            let m = crba(&model, &mut data, &q).map_err(e)?;
            for &r in &order {
                for &c in &order {
                    rec.push(num(m[(r, c)]));
                }
            }
            writeln!(w, "{}", rec.join(",")).map_err(io)?;
            rows += 1;
        }
        w.flush().map_err(io)?;
        Ok(())
    };
    crate::atomic::write_with(out_csv, write).map_err(|e| match e {
        crate::atomic::AtomicError::Io(source) => StatesError::Io { path: out_csv.into(), source },
        crate::atomic::AtomicError::Inner(e) => e,
    })?;
    let mut what = Vec::new();
    if cols.qdd.is_some() {
        what.push("rnea");
    }
    if cols.tau.is_some() {
        what.push("aba");
    }
    what.extend(["gravity", "M"]);
    Ok(format!(
        "dynamics: {rows} states of {} ({n} joints{}, gravity ({}, {}, {})) -> {} ({}){}",
        model.name(),
        if cols.qd.is_none() { ", qd = 0: no qd columns" } else { "" },
        model.gravity().x,
        model.gravity().y,
        model.gravity().z,
        out_csv.display(),
        what.join(", "),
        if cols.qdd.is_none() && cols.tau.is_none() { "; no qdd or tau columns" } else { "" }
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::test_models::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("propel-dyncli-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn pendulum_table() {
        let d = tmp("pend");
        let (m, l) = (2.0, 0.7);
        std::fs::write(d.join("p.urdf"), pendulum(m, l)).unwrap();
        std::fs::write(d.join("s.csv"), "# states\ntime,q_j1,qd0,qdd0,tau0\n0.0,0.5,1.0,2.0,3.0\n0.1,,0,0,0\n")
            .unwrap();
        let s = run_dynamics(&d.join("p.urdf"), &d.join("s.csv"), &d.join("o.csv")).unwrap();
        assert!(s.contains("2 states") && s.contains("rnea, aba, gravity, M"), "{s}");
        let out = std::fs::read_to_string(d.join("o.csv")).unwrap();
        let mut it = out.lines();
        assert_eq!(it.next().unwrap(), "time,rnea.j1,aba.j1,gravity.j1,m.j1.j1");
        let v: Vec<f64> = it.next().unwrap().split(',').map(|c| c.parse().unwrap()).collect();
        let g = m * G * l * 0.5f64.sin();
        assert!((v[1] - (m * l * l * 2.0 + g)).abs() < 1e-13);
        assert!((v[2] - (3.0 - g) / (m * l * l)).abs() < 1e-13);
        assert!((v[3] - g).abs() < 1e-13 && (v[4] - m * l * l).abs() < 1e-13);
        // a missing q gives NaN outputs, not an error
        let v: Vec<f64> = it.next().unwrap().split(',').map(|c| c.parse().unwrap()).collect();
        assert!(v[1].is_nan() && v[3].is_nan());
        // errors name file and line
        std::fs::write(d.join("bad.csv"), "q0,qd0\n0.1,x\n").unwrap();
        let e = run_dynamics(&d.join("p.urdf"), &d.join("bad.csv"), &d.join("o2.csv")).unwrap_err().to_string();
        assert!(e.contains("bad.csv") && e.contains("line 2") && e.contains("'x'"), "{e}");
        std::fs::write(d.join("none.csv"), "a,b\n1,2\n").unwrap();
        let e = run_dynamics(&d.join("p.urdf"), &d.join("none.csv"), &d.join("o3.csv")).unwrap_err().to_string();
        assert!(e.contains("q columns are incomplete"), "{e}");
        std::fs::write(d.join("g.csv"), "# gravity: 0 0\nq0\n0.1\n").unwrap();
        let e = run_dynamics(&d.join("p.urdf"), &d.join("g.csv"), &d.join("o5.csv")).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("gravity"), "{e}");
        // gravity G along +x: the mass at (−l sin θ, 0, −l cos θ) has V = m G l sin θ, so the
        // holding torque is g(θ) = m G l cos θ, m G l at θ = 0
        std::fs::write(d.join("gx.csv"), "# gravity: 9.81, 0, 0\nq0\n0.0\n").unwrap();
        let s = run_dynamics(&d.join("p.urdf"), &d.join("gx.csv"), &d.join("o6.csv")).unwrap();
        assert!(s.contains("no qd columns") && s.contains("gravity (9.81, 0, 0)"), "{s}");
        let out = std::fs::read_to_string(d.join("o6.csv")).unwrap();
        let v: Vec<f64> = out.lines().nth(1).unwrap().split(',').map(|c| c.parse().unwrap()).collect();
        assert!((v[0] - m * G * l).abs() < 1e-13, "{v:?}");
        std::fs::write(d.join("short.csv"), "q0,qd0\n0.1\n").unwrap();
        let e = run_dynamics(&d.join("p.urdf"), &d.join("short.csv"), &d.join("o4.csv")).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("fields"), "{e}");
        assert!(!d.join("o4.csv").exists());
        std::fs::remove_dir_all(&d).ok();
    }
}
