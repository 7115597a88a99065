//! `pipeline bench ik`: the anchors' IK workload (../shared/anchors), timed per frame.

use super::{BenchError, io};
use crate::ik::{IkOptions, IkSolver};
use crate::model::markers::MarkerSpec;
use std::path::Path;

/// `pipeline bench ik`: the anchors' IK workload (../shared/anchors/gen_ik_data.py writes
/// `<tag>_markers.csv`, `<tag>_markers.csv.def` and `<tag>_qtrue.csv` into the anchors' work
/// folder): LM per frame, warm start, 5 timed passes over all frames; prints the anchors'
/// RESULT line (median and min ns per frame) with iterations and the RMS joint error.
pub fn bench_ik(urdf: &Path, csv: &Path) -> Result<String, BenchError> {
    let mut model = crate::model::urdf::load_file(urdf)?;
    let def_path = csv.with_extension("csv.def");
    let def = std::fs::read_to_string(&def_path).map_err(io(&def_path))?;
    let mut specs = Vec::new();
    for (i, line) in def.lines().enumerate() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.is_empty() {
            continue;
        }
        let num = |k: usize| -> Result<f64, BenchError> {
            f.get(k).and_then(|v| v.parse().ok()).ok_or_else(|| BenchError::Format {
                path: def_path.clone(),
                message: format!("line {}: expected `name link x y z`", i + 1),
            })
        };
        let off = [num(2)?, num(3)?, num(4)?];
        specs.push(MarkerSpec::new(f[0], f.get(1).copied().unwrap_or(""), off));
    }
    model.set_markers(&specs)?;
    let rows = read_numeric_csv(csv)?;
    let nm = specs.len();
    let frames: Vec<Vec<[f64; 3]>> =
        rows.iter().map(|r| (0..nm).map(|k| [r[1 + 3 * k], r[2 + 3 * k], r[3 + 3 * k]]).collect()).collect();
    if frames.is_empty() || rows.iter().any(|r| r.len() < 1 + 3 * nm) {
        return Err(BenchError::Format {
            path: csv.to_path_buf(),
            message: "expected time + 3 columns per marker of the .def".into(),
        });
    }
    let opts = IkOptions::default();
    let mut times = Vec::new();
    let mut q_sol = vec![vec![0.0; model.nq()]; frames.len()];
    let (mut iters, mut evals) = (0, 0);
    for _ in 0..5 {
        let mut solver = IkSolver::new(&model, opts);
        // The anchor starts its first frame at the middle of the joint ranges.
        let mid: Vec<f64> = model.joints().iter().map(|j| 0.5 * (j.limits.lower + j.limits.upper)).collect();
        solver.set_q(&mid);
        iters = 0;
        evals = 0;
        let t0 = std::time::Instant::now();
        for (f, targets) in frames.iter().enumerate() {
            let s = solver.solve_frame(targets)?;
            iters += s.iterations;
            evals += s.fk_evals;
            q_sol[f].copy_from_slice(solver.q());
        }
        times.push(t0.elapsed().as_nanos() as f64 / frames.len() as f64);
    }
    times.sort_by(f64::total_cmp);
    let qtrue_path = csv.to_string_lossy().replace("_markers.csv", "_qtrue.csv");
    let err = match (std::fs::read_to_string(&qtrue_path), read_numeric_csv(Path::new(&qtrue_path))) {
        (Ok(text), Ok(qt)) => {
            let header: Vec<&str> =
                text.lines().next().unwrap_or("").trim_start_matches('#').split(',').map(str::trim).collect();
            let idx: Vec<Option<usize>> = header.iter().map(|n| model.joint_index(n)).collect();
            let (mut sum, mut n) = (0.0, 0);
            for (f, row) in qt.iter().enumerate().take(q_sol.len()) {
                for (k, j) in idx.iter().enumerate() {
                    if let (Some(j), Some(v)) = (j, row.get(k)) {
                        let e = q_sol[f][*j] - v;
                        sum += e * e;
                        n += 1;
                    }
                }
            }
            if n > 0 { (sum / n as f64).sqrt().to_degrees() } else { -1.0 }
        }
        _ => -1.0,
    };
    let tag = urdf.file_stem().and_then(|s| s.to_str()).unwrap_or("model");
    let nf = frames.len() as f64;
    Ok(format!(
        "RESULT|propel|{tag}|ik_lm_per_frame|{:.1}|{:.1}|ns|LM, {nm} markers, {} frames, warm start, {:.2} it/frame, \
         {:.2} FK evals/frame, joint rms err {err:.3} deg",
        times[times.len() / 2],
        times[0],
        frames.len(),
        iters as f64 / nf,
        evals as f64 / nf
    ))
}

/// Rows of a comma-separated numeric file with one header line.
fn read_numeric_csv(path: &Path) -> Result<Vec<Vec<f64>>, BenchError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let r: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        rows.push(r.map_err(|_| BenchError::Format {
            path: path.to_path_buf(),
            message: format!("line {}: expected numbers", i + 1),
        })?);
    }
    Ok(rows)
}
