//! `pipeline ik`: IK of any URDF model and marker file on any recording (TRC, C3D, Motive CSV),
//! as OpenSim's IK tool does.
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
use crate::model::markers::{parse_markers, sidecar_path};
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
