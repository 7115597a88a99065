//! `pipeline ik`: IK of any URDF model and marker file on any recording (TRC, C3D, Motive CSV),
//! as OpenSim's IK tool does, and `pipeline bench ik` (the anchors' IK workload).
//!
//! Output by extension: `.mot` (OpenSim motion, angles in degrees, `inDegrees=yes`, as OpenSim's IK
//! writes) or `.csv` (SI: `time_s`, one `<joint>_rad` column per joint, `rms_m`, `markers`).
//! Markers are matched by name (or `Subject:Name`), or through `--map MODEL=LABEL` aliases.
//! With `--thorax IJ,PX,C7,T8` every frame is first re-expressed in the ISB thorax frame built
//! from those markers ([`super::thorax`]), for a trunk that moves through the lab.
//! Units: the reader converts the recording to m; the model's world frame must be the recording's
//! frame after the reader's axis conversion (`--axes isb` keeps the file's axes as they are).

use super::trial::{IkTotals, map_markers, solve_series};
use super::{IkError, IkOptions, IkSolver};
use crate::model::markers::{MarkerSpec, parse_markers, sidecar_path};
use crate::readers::{ReadOptions, read_path};
use crate::series::{ChannelKind, Samples};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// What `pipeline ik` was asked for.
pub struct IkFileJob<'a> {
    pub urdf: &'a Path,
    /// Marker file; None = the URDF's sidecar (`<model>.markers.toml`).
    pub markers: Option<&'a Path>,
    pub input: &'a Path,
    pub out: &'a Path,
    pub read: ReadOptions,
    pub options: IkOptions,
    /// Model marker name -> recording label.
    pub aliases: BTreeMap<String, String>,
    /// IJ, PX, C7, T8 labels: fit in the per-frame thorax frame ([`super::thorax`]).
    pub thorax: Option<[String; 4]>,
}

/// Runs IK on a file and writes the result; returns the summary text (per-marker RMS residuals).
pub fn run_ik_file(job: &IkFileJob) -> Result<String, IkError> {
    let text = std::fs::read_to_string(job.urdf).map_err(|source| IkError::Io { path: job.urdf.into(), source })?;
    let mut model = crate::model::urdf::load_str(&text, &job.urdf.display().to_string())?;
    let mpath = job.markers.map(Path::to_path_buf).unwrap_or_else(|| sidecar_path(job.urdf));
    let bytes = std::fs::read(&mpath).map_err(|source| IkError::NoMarkerFile { path: mpath.clone(), source })?;
    let specs = parse_markers(&bytes, &mpath.display().to_string())?;
    model.set_markers(&specs).map_err(|source| IkError::Markers { path: mpath.clone(), source })?;
    let ext = job.out.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if ext != "mot" && ext != "csv" {
        return Err(IkError::OutputKind(job.out.into()));
    }
    let rec = read_path(job.input, &job.read)?;
    let lab = rec
        .streams
        .iter()
        .find(|s| s.channels.iter().any(|c| c.kind == ChannelKind::Marker && matches!(c.samples, Samples::Point(_))))
        .ok_or_else(|| IkError::NoMarkerStream(job.input.into()))?;
    let local;
    let ts = match &job.thorax {
        Some(t) => {
            local = super::thorax::to_thorax_frame(lab, [0, 1, 2, 3].map(|k| t[k].as_str()))
                .map_err(|e| e.in_file(job.input))?;
            &local
        }
        None => lab,
    };
    let map = map_markers(&model, ts, &job.aliases);
    if map.iter().all(Option::is_none) {
        return Err(IkError::NoMarkerMatched { path: job.input.into(), markers: model.markers().len() });
    }
    let mut solver = IkSolver::new(&model, job.options);
    let mut totals = IkTotals::default();
    let res = solve_series(&mut solver, ts, &map, &mut totals)?;
    let times = res.times();
    let joints: Vec<String> = model.joints().iter().map(|j| j.name.clone()).collect();
    let col = |name: &str| match res.channel(name).map(|c| &c.samples) {
        Some(Samples::Scalar(v)) => v.clone(),
        _ => vec![f64::NAN; res.len],
    };
    let text = if ext == "mot" {
        let deg: Vec<Vec<f64>> =
            joints.iter().map(|j| col(&format!("q.{j}")).iter().map(|v| v.to_degrees()).collect()).collect();
        let cols: Vec<(&str, &[f64])> = joints.iter().map(String::as_str).zip(deg.iter().map(Vec::as_slice)).collect();
        crate::readers::mot::write_mot("propel_ik", true, &times, &cols)
    } else {
        let mut s = String::from("time_s");
        for j in &joints {
            let _ = write!(s, ",{j}_rad");
        }
        s.push_str(",rms_m,markers\n");
        let cols: Vec<Vec<f64>> =
            joints.iter().map(|j| col(&format!("q.{j}"))).chain([col("ik.rms_m"), col("ik.markers")]).collect();
        for (i, t) in times.iter().enumerate() {
            let _ = write!(s, "{t}");
            for c in &cols {
                let _ = write!(s, ",{}", c[i]);
            }
            s.push('\n');
        }
        s
    };
    crate::atomic::write_bytes(job.out, text.as_bytes())
        .map_err(|source| IkError::Io { path: job.out.into(), source })?;
    Ok(summary(&solver, &totals, &map, ts, job.out))
}

fn summary(
    solver: &IkSolver,
    totals: &IkTotals,
    map: &[Option<usize>],
    ts: &crate::series::TimeSeries,
    out: &Path,
) -> String {
    let model = solver.model();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} frames, {} of {} model markers matched, {:.2} LM iterations per frame -> {}",
        totals.frames,
        map.iter().filter(|m| m.is_some()).count(),
        map.len(),
        totals.iterations as f64 / totals.frames.max(1) as f64,
        out.display()
    );
    let mean = if totals.rms_n > 0 { totals.rms_sum / totals.rms_n as f64 } else { f64::NAN };
    let _ = writeln!(s, "marker RMS per frame: mean {:.2} mm, max {:.2} mm", mean * 1e3, totals.rms_max * 1e3);
    for (c, ch) in solver.chains().iter().enumerate() {
        let _ = writeln!(
            s,
            "chain {}: {} joints, {} markers, {} frames flagged",
            ch.name,
            ch.joints.len(),
            ch.markers.len(),
            totals.flagged.get(c).copied().unwrap_or(0)
        );
    }
    let _ = writeln!(s, "{:<16} {:<16} {:>8} {:>10}", "marker", "channel", "frames", "RMS (mm)");
    for (k, (m, r)) in model.markers().iter().zip(totals.marker_rms()).enumerate() {
        let ch = map[k].and_then(|c| ts.channels.get(c)).map(|c| c.name.as_str()).unwrap_or("-");
        let _ = writeln!(s, "{:<16} {:<16} {:>8} {:>10.2}", m.name, ch, totals.n[k], r * 1e3);
    }
    s
}

/// `pipeline bench ik`: the anchors' IK workload (../shared/anchors/gen_ik_data.py writes
/// `<tag>_markers.csv`, `<tag>_markers.csv.def` and `<tag>_qtrue.csv` into the anchors' work
/// folder): LM per frame, warm start, 5 timed passes over all frames; prints the anchors'
/// RESULT line (median and min ns per frame) with iterations and the RMS joint error.
pub fn bench_ik(urdf: &Path, csv: &Path) -> Result<String, String> {
    let mut model = crate::model::urdf::load_file(urdf).map_err(|e| e.to_string())?;
    let def_path = csv.with_extension("csv.def");
    let def = std::fs::read_to_string(&def_path).map_err(|e| format!("{}: {e}", def_path.display()))?;
    let mut specs = Vec::new();
    for (i, line) in def.lines().enumerate() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.is_empty() {
            continue;
        }
        let num = |k: usize| -> Result<f64, String> {
            f.get(k)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| format!("{}:{}: expected `name link x y z`", def_path.display(), i + 1))
        };
        let off = [num(2)?, num(3)?, num(4)?];
        specs.push(MarkerSpec::new(f[0], f.get(1).copied().unwrap_or(""), off));
    }
    model.set_markers(&specs).map_err(|e| format!("{}: {e}", def_path.display()))?;
    let rows = read_numeric_csv(csv)?;
    let nm = specs.len();
    let frames: Vec<Vec<[f64; 3]>> =
        rows.iter().map(|r| (0..nm).map(|k| [r[1 + 3 * k], r[2 + 3 * k], r[3 + 3 * k]]).collect()).collect();
    if frames.is_empty() || rows.iter().any(|r| r.len() < 1 + 3 * nm) {
        return Err(format!("{}: expected time + 3 columns per marker of the .def", csv.display()));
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
            let s = solver.solve_frame(targets).map_err(|e| e.to_string())?;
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
fn read_numeric_csv(path: &Path) -> Result<Vec<Vec<f64>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let r: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        rows.push(r.map_err(|_| format!("{}:{}: expected numbers", path.display(), i + 1))?);
    }
    Ok(rows)
}
