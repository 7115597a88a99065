//! `pipeline bench`: measured speed and memory, never asserted in tests.
//!
//! * `bench ingest`: generates a long trial (default 60 min at 240 Hz, 60 markers, C3D
//!   float, with gaps), then runs `pipeline run` (ingest + preprocess) on it in a child
//!   process and reports wall time, frames/s and the child's peak resident memory.
//! * `bench noop`: times `pipeline run` on an up-to-date project (nothing to do).
//! * `bench run`: times a full `pipeline run` from scratch: the project of `--config` (the config
//!   file and the raw files its trials name) copied into a scratch folder with empty derived/
//!   and reports/, `pipeline run --quiet` there in a child process: wall time, the child's peak
//!   RSS and, from the runner's stage-times hook ([`crate::settings::STAGE_TIMES_ENV`]),
//!   each stage's wall time summed over the subjects.
//! * `bench measure`: the measurement stages on the sample's kind of data: one generated
//!   subject (`pipeline synth`, 60 s at 120 Hz), its propulsion trial repeated end to end to
//!   the asked length (markers and lever CSV; the joins are jumps the IK absorbs), then
//!   ingest, preprocess and model untimed and `ik`, `id` each in a child process: wall time,
//!   frames/s, µs per frame and peak RSS.
//! * [`dynamics`] (`bench dynamics`): ns per call of the rigid-body algorithms on a model.
//! * [`ik`] (`bench ik`): the anchors' IK workload, ns per frame.

pub mod dynamics;
pub mod ik;

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A `pipeline` child process that failed (its stderr and stdout).
    #[error("child failed: {output}")]
    Child { output: String },
    /// An input file of a benchmark without what it needs.
    #[error("{}: {message}", path.display())]
    Format { path: PathBuf, message: String },
    /// A benchmark option out of its range.
    #[error("{0}")]
    Usage(String),
    #[error("{}: {source}", path.display())]
    C3d { path: PathBuf, source: C3dWriteError },
    #[error(transparent)]
    Read(#[from] crate::readers::ReadError),
    #[error(transparent)]
    Parquet(#[from] crate::parquet_io::ParquetIoError),
    #[error(transparent)]
    Urdf(#[from] crate::model::urdf::UrdfError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Synth(#[from] crate::synth::SynthError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Optim(#[from] crate::optim::OptimError),
    #[error(transparent)]
    Ik(#[from] crate::ik::IkError),
    #[error(transparent)]
    Kinetics(#[from] crate::kinetics::KineticsError),
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::DynamicsError),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io { path: path.to_path_buf(), source }
}

use crate::readers::c3d::{C3dWriteError, C3dWriteSpec, C3dWriter};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Peak resident set size of this process in kB (Linux /proc), if known.
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// Writes a long synthetic marker trial as C3D, streaming frame by frame.
pub fn write_long_trial(path: &Path, minutes: f64, rate: f64, markers: usize, seed: u64) -> Result<usize, BenchError> {
    let n = (minutes * 60.0 * rate).round() as usize;
    let labels: Vec<String> = (0..markers).map(|i| format!("M{i:02}")).collect();
    let spec = C3dWriteSpec::new(labels, rate, n);
    let file = std::fs::File::create(path).map_err(io(path))?;
    let c3d_err = |source: C3dWriteError| BenchError::C3d { path: path.to_path_buf(), source };
    let mut w = C3dWriter::new(std::io::BufWriter::with_capacity(1 << 20, file), &spec).map_err(c3d_err)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gap_left = vec![0usize; markers];
    let mut frame = vec![[0.0f64; 3]; markers];
    for i in 0..n {
        let t = i as f64 / rate;
        for (k, p) in frame.iter_mut().enumerate() {
            if gap_left[k] == 0 && rng.random_range(0..2000u32) == 0 {
                gap_left[k] = rng.random_range(2..60);
            }
            if gap_left[k] > 0 {
                gap_left[k] -= 1;
                *p = [f64::NAN; 3];
                continue;
            }
            let ph = k as f64 * 0.37;
            let f = 1.0 / 0.9;
            *p = [
                300.0 * (2.0 * std::f64::consts::PI * f * t + ph).sin() + 10.0 * k as f64 + rng.random_range(-0.5..0.5),
                900.0 + 150.0 * (2.0 * std::f64::consts::PI * f * t + 2.0 * ph).cos() + rng.random_range(-0.5..0.5),
                200.0 + 5.0 * k as f64 + rng.random_range(-0.5..0.5),
            ];
        }
        w.write_frame(&frame, &[]).map_err(c3d_err)?;
    }
    let mut out = w.finish().map_err(c3d_err)?;
    out.flush().map_err(io(path))?;
    Ok(n)
}

fn run_child(config: &Path, extra: &[&str]) -> Result<(f64, Option<u64>, String), BenchError> {
    run_child_env(config, extra, &[])
}

/// [`run_child`] with extra environment variables for the child.
fn run_child_env(
    config: &Path,
    extra: &[&str],
    env: &[(&str, &std::ffi::OsStr)],
) -> Result<(f64, Option<u64>, String), BenchError> {
    let exe = std::env::current_exe().map_err(io(Path::new("the current executable")))?;
    let t = Instant::now();
    let exe_name = exe.clone();
    let o = Command::new(exe)
        .arg("--config")
        .arg(config)
        .args(extra)
        .env("PROPEL_REPORT_PEAK_RSS", "1")
        .envs(env.iter().copied())
        .output()
        .map_err(io(&exe_name))?;
    let wall = t.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    if !o.status.success() {
        return Err(BenchError::Child { output: format!("{err}{}", String::from_utf8_lossy(&o.stdout)) });
    }
    let rss = err.lines().find_map(|l| l.strip_prefix("peak_rss_kb=")).and_then(|v| v.trim().parse().ok());
    Ok((wall, rss, err))
}

/// `bench ingest`.
pub fn bench_ingest(dir: &Path, minutes: f64, rate: f64, markers: usize) -> Result<String, BenchError> {
    std::fs::create_dir_all(dir.join("raw")).map_err(io(dir))?;
    let c3d = dir.join("raw/long.c3d");
    let t = Instant::now();
    let n = write_long_trial(&c3d, minutes, rate, markers, 1)?;
    let gen_s = t.elapsed().as_secs_f64();
    let size = std::fs::metadata(&c3d).map(|m| m.len()).unwrap_or(0);
    let cfg = dir.join("pipeline.toml");
    let toml = "[project]\nname = \"bench\"\n\n[preprocess]\nmax_gap_s = 0.1\nmarker_cutoff_hz = 6.0\n\n\
        [[subject]]\nid = \"B01\"\nsex = \"male\"\nheight_m = 1.71\nmass_kg = 57.6\nhandle_distance_m = 0.375\n\n\
        \x20 [[subject.trial]]\n  name = \"long\"\n  kind = \"propulsion\"\n  interface = \"lever\"\n  markers = \"raw/long.c3d\"\n";
    std::fs::write(&cfg, toml).map_err(io(&cfg))?;
    let _ = std::fs::remove_dir_all(dir.join("derived"));
    let (ingest_s, ingest_rss, _) = run_child(&cfg, &["run", "--quiet", "--stage", "ingest"])?;
    let (pre_s, pre_rss, _) = run_child(&cfg, &["run", "--quiet", "--stage", "preprocess"])?;
    let mb = |kb: Option<u64>| kb.map_or("?".to_string(), |k| format!("{:.0} MB", k as f64 / 1024.0));
    Ok(format!(
        "trial: {minutes} min at {rate} Hz, {markers} markers = {n} frames, C3D {:.0} MB (generated in {gen_s:.1} s)\n\
         ingest:     {ingest_s:.2} s, {:.0} frames/s, peak RSS {}\n\
         preprocess: {pre_s:.2} s, {:.0} frames/s, peak RSS {}\n\
         total:      {:.2} s, {:.0} frames/s",
        size as f64 / 1e6,
        n as f64 / ingest_s,
        mb(ingest_rss),
        n as f64 / pre_s,
        mb(pre_rss),
        ingest_s + pre_s,
        n as f64 / (ingest_s + pre_s)
    ))
}

/// `bench measure`.
pub fn bench_measure(dir: &Path, minutes: f64) -> Result<String, BenchError> {
    let dir = &dir.join("measure");
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let opts = crate::synth::SampleOptions { subjects: 1, duration_s: 60.0, ..crate::synth::SampleOptions::shipped() };
    let t = Instant::now();
    crate::synth::write_sample(dir, &opts)?;
    let repeats = minutes.ceil().max(1.0) as usize;
    let raw = dir.join("raw").join("S01");
    if repeats > 1 {
        repeat_trial(&raw, repeats)?;
    }
    let gen_s = t.elapsed().as_secs_f64();
    let cfg = dir.join("pipeline.toml");
    run_child(&cfg, &["run", "--quiet", "--stage", "model"])?;
    let frames = crate::parquet_io::row_count(&dir.join("derived/S01/preprocess/propulsion.parquet"))?;
    let (ik_s, ik_rss, _) = run_child(&cfg, &["run", "--quiet", "--stage", "ik"])?;
    let (id_s, id_rss, _) = run_child(&cfg, &["run", "--quiet", "--stage", "id"])?;
    let mb = |kb: Option<u64>| kb.map_or("?".to_string(), |k| format!("{:.0} MB", k as f64 / 1024.0));
    let n = frames as f64;
    let compute = if repeats == 1 { compute_per_frame(dir)? } else { String::new() };
    Ok(format!(
        "{compute}trial: {:.1} min at 120 Hz = {frames} frames, 31 markers, 14 DOF (generated in {gen_s:.1} s)\n\
         ik: {ik_s:.2} s ({:.1} us/frame incl. I/O and process start), peak RSS {}\n\
         id: {id_s:.2} s ({:.1} us/frame incl. I/O and process start), peak RSS {}\n\
         ik + id: {:.2} s",
        n / 7200.0,
        ik_s / n * 1e6,
        mb(ik_rss),
        id_s / n * 1e6,
        mb(id_rss),
        ik_s + id_s
    ))
}

/// In-process compute time per frame of the IK (all frames, warm start) and of the inverse
/// dynamics (derivatives, hand loads, RNEA) on the bench subject, without file I/O: median of
/// 5 passes, as RESULT lines (`ik_stage_per_frame`, `id_stage_per_frame`, ns).
fn compute_per_frame(dir: &Path) -> Result<String, BenchError> {
    let cfg = crate::config::Config::load(&dir.join("pipeline.toml"))?;
    let d = dir.join("derived/S01");
    let model = crate::model::urdf::load_isb_model(&d.join("model/model.urdf"))?;
    let pre = crate::parquet_io::read_timeseries(&d.join("preprocess/propulsion.parquet"))?;
    let ik = crate::parquet_io::read_timeseries(&d.join("ik/propulsion.parquet"))?;
    let map = crate::ik::trial::map_markers(&model, &pre, &cfg.ik.marker_labels);
    let n = pre.len as f64;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[0])
    };
    let mut t_ik = Vec::new();
    let mut t_id = Vec::new();
    for _ in 0..5 {
        let mut solver = crate::ik::IkSolver::new(&model, cfg.ik.options());
        let mut totals = crate::ik::trial::IkTotals::default();
        let t = Instant::now();
        crate::ik::trial::solve_series(&mut solver, &pre, &map, &mut totals)?;
        t_ik.push(t.elapsed().as_nanos() as f64 / n);
        let t = Instant::now();
        crate::kinetics::inverse_dynamics::inverse_dynamics(
            &model,
            &ik,
            Some(&pre),
            Some(crate::types::Side::Right),
            &cfg.id,
        )?;
        t_id.push(t.elapsed().as_nanos() as f64 / n);
    }
    let (ik_med, ik_min) = median(t_ik);
    let (id_med, id_min) = median(t_id);
    Ok(format!(
        "RESULT|propel|sample_arms14|ik_stage_per_frame|{ik_med:.1}|{ik_min:.1}|ns|solve_series on the preprocessed \
         markers (30 markers, warm start, output channels built), {} frames\n\
         RESULT|propel|sample_arms14|id_stage_per_frame|{id_med:.1}|{id_min:.1}|ns|inverse_dynamics: Butterworth + \
         central differences, lever load to the hands, RNEA with 2 wrenches, output channels, {} frames\n",
        pre.len, pre.len
    ))
}

/// Replaces raw/S01/propulsion.c3d and propulsion_lever.csv by `repeats` copies end to end
/// (C3D streamed frame by frame; the lever times shifted by the trial's length).
fn repeat_trial(raw: &Path, repeats: usize) -> Result<(), BenchError> {
    let c3d = raw.join("propulsion.c3d");
    let rec = crate::readers::read_path(&c3d, &crate::readers::ReadOptions::default())?;
    let ts = rec
        .stream("markers")
        .ok_or_else(|| BenchError::Format { path: c3d.clone(), message: "no markers stream".into() })?;
    let labels: Vec<String> = ts.channels.iter().map(|c| c.name.clone()).collect();
    let pts: Vec<&Vec<[f64; 3]>> = ts
        .channels
        .iter()
        .filter_map(|c| match &c.samples {
            crate::series::Samples::Point(v) => Some(v),
            _ => None,
        })
        .collect();
    let mut spec = C3dWriteSpec::new(labels, ts.rate_hz, ts.len * repeats);
    spec.events = ts
        .events
        .iter()
        .map(|e| crate::readers::c3d::C3dEvent { context: None, label: e.name.clone(), time_s: e.time_s })
        .collect();
    let file = std::fs::File::create(&c3d).map_err(io(&c3d))?;
    let c3d_err = |source: C3dWriteError| BenchError::C3d { path: c3d.clone(), source };
    let mut w = C3dWriter::new(std::io::BufWriter::with_capacity(1 << 20, file), &spec).map_err(c3d_err)?;
    let mut frame = vec![[0.0; 3]; pts.len()];
    for _ in 0..repeats {
        for i in 0..ts.len {
            for (k, p) in pts.iter().enumerate() {
                frame[k] = p[i].map(|v| v * 1000.0);
            }
            w.write_frame(&frame, &[]).map_err(c3d_err)?;
        }
    }
    w.finish().map_err(c3d_err)?.flush().map_err(io(&c3d))?;
    let csv = raw.join("propulsion_lever.csv");
    let bytes = std::fs::read(&csv).map_err(io(&csv))?;
    let one = crate::readers::lever_force::parse(&bytes, &csv.display().to_string())?;
    let period = one.time.len() as f64 * (one.time.get(1).copied().unwrap_or(0.01) - one.time[0]);
    let mut long = one.clone();
    for r in 1..repeats {
        let dt = r as f64 * period;
        long.time.extend(one.time.iter().map(|t| t + dt));
        long.force.extend_from_slice(&one.force);
        long.moment.extend_from_slice(&one.moment);
        long.lever_angle.extend_from_slice(&one.lever_angle);
        if let (Some(l), Some(o)) = (long.sync.as_mut(), one.sync.as_ref()) {
            l.extend(o.iter().map(|_| 0.0));
        }
    }
    let mut buf = Vec::new();
    crate::readers::lever_force::write_csv(&long, &mut buf).map_err(io(&csv))?;
    std::fs::write(&csv, buf).map_err(io(&csv))
}

/// `bench sim`: one full 1 ms step (14 Matsuoka oscillators with the feedback (8) incl. the
/// gravity torques, then the plant: 14-DOF ABA with the grip wrenches (linear and rotational
/// springs), the passive joint-limit torques, 2 levers, clutches and ratchet, the loop's
/// divergence checks) on the sample's seating with the hand-tuned controller, timed over `steps` steps of
/// simulation, 7 repeats from the same start: RESULT line `sim_step` (ns, median and min).
pub fn bench_sim(steps: usize) -> Result<String, BenchError> {
    use crate::sim::{controller, plant, run};
    let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375)?;
    let mut pl = plant::Plant::new(&model, params)?;
    let (cp, start) = run::hand_tuned(&mut pl, &model)?;
    let mut times = Vec::new();
    let mut sink = 0.0;
    for _ in 0..7 {
        let mut ctrl = controller::Controller::new(&model, cp.clone())?;
        let mut st = start.clone();
        let t = Instant::now();
        // The simulation loop itself (no observer): `steps` plant steps, one more control step.
        run::run_steps(&mut pl, &mut ctrl, &mut st, steps.max(1), &mut ())?;
        times.push(t.elapsed().as_nanos() as f64 / steps.max(1) as f64);
        sink += st.distance;
    }
    times.sort_by(f64::total_cmp);
    Ok(format!(
        "RESULT|propel|arms14_lever|sim_step|{:.1}|{:.1}|ns|controller (14 oscillators, feedback with g(q)) + plant \
         (ABA 14 DOF, 2 spring grips with moments, joint-limit springs, 2 levers, clutch/ratchet LCP), semi-implicit Euler 1 ms, {} steps x 7 \
         (distance {:.2} m)",
        times[times.len() / 2],
        times[0],
        steps,
        sink / 7.0
    ))
}

/// `bench sim`, batched: the step of [`bench_sim`] for a lane batch of [`crate::real::LANES`]
/// copies of the hand-tuned simulation ([`crate::sim::batch`]), timed over `steps` steps, 7
/// repeats: RESULT line `sim_step_batched` (ns per individual and step: the batch's step time
/// over the lane count).
pub fn bench_sim_batched(steps: usize) -> Result<String, BenchError> {
    use crate::real::LANES;
    use crate::sim::{batch, controller, plant, run};
    let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375)?;
    let mut pl = plant::Plant::new(&model, params.clone())?;
    let (cp, start) = run::hand_tuned(&mut pl, &model)?;
    let mut pb = batch::PlantBatch::new(plant::Plant::new(&model, params)?);
    let mut times = Vec::new();
    let mut sink = 0.0;
    for _ in 0..7 {
        let c = controller::Controller::new(&model, cp.clone())?;
        let mut cb = batch::ControllerBatch::new(std::array::from_fn(|_| c.clone()));
        let mut st: [plant::PlantState; LANES] = std::array::from_fn(|_| start.clone());
        let mut obs = [(); LANES];
        let t = Instant::now();
        let res = batch::run_steps_batch(&mut pb, &mut cb, &mut st, &start, steps.max(1), &mut obs);
        times.push(t.elapsed().as_nanos() as f64 / (steps.max(1) * LANES) as f64);
        for r in res {
            r?;
        }
        sink += st[0].distance;
    }
    times.sort_by(f64::total_cmp);
    Ok(format!(
        "RESULT|propel|arms14_lever|sim_step_batched|{:.1}|{:.1}|ns|the sim_step of {LANES} individuals in lockstep (lane batch), per \
         individual and step, {} steps x 7 (distance {:.2} m)",
        times[times.len() / 2],
        times[0],
        steps,
        sink / 7.0
    ))
}

/// `bench noop`: median wall time of `pipeline run` with nothing to do.
pub fn bench_noop(config: &Path, repeats: usize) -> Result<String, BenchError> {
    run_child(config, &["run", "--quiet"])?;
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        times.push(run_child(config, &["run", "--quiet"])?.0);
    }
    times.sort_by(f64::total_cmp);
    Ok(format!(
        "no-op `pipeline run` on {}: median {:.3} s, max {:.3} s over {} runs",
        config.display(),
        times[times.len() / 2],
        times[times.len() - 1],
        times.len()
    ))
}

/// One stage's wall time summed over the subjects of a run (`scope` "group" for the group stages).
#[derive(Debug, Clone, PartialEq)]
pub struct StageTotal {
    pub stage: String,
    pub group: bool,
    pub seconds: f64,
    pub count: usize,
}

/// Parses the runner's stage-times file (`subject\tstage\tseconds` lines, see
/// the stage runner) read from `path` into per-stage totals, largest first (ties by
/// name). Errors: a malformed line ([`BenchError::Format`], the line named).
pub fn stage_totals(text: &str, path: &Path) -> Result<Vec<StageTotal>, BenchError> {
    let mut by: std::collections::BTreeMap<(String, bool), (f64, usize)> = Default::default();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let bad = || BenchError::Format {
            path: path.to_path_buf(),
            message: format!("line {}: expected subject<TAB>stage<TAB>seconds, got {line:?}", i + 1),
        };
        let mut f = line.split('\t');
        let (Some(scope), Some(stage), Some(secs), None) = (f.next(), f.next(), f.next(), f.next()) else {
            return Err(bad());
        };
        let secs: f64 = secs.trim().parse().map_err(|_| bad())?;
        if !secs.is_finite() || secs < 0.0 {
            return Err(bad());
        }
        let e = by.entry((stage.to_string(), scope == "group")).or_default();
        e.0 += secs;
        e.1 += 1;
    }
    let mut out: Vec<StageTotal> =
        by.into_iter().map(|((stage, group), (seconds, count))| StageTotal { stage, group, seconds, count }).collect();
    out.sort_by(|a, b| b.seconds.total_cmp(&a.seconds).then_with(|| a.stage.cmp(&b.stage)));
    Ok(out)
}

/// A relative path that stays below its base (no `..`, no root).
fn stays_inside(p: &Path) -> bool {
    p.is_relative()
        && p.components().all(|c| matches!(c, std::path::Component::Normal(_) | std::path::Component::CurDir))
}

/// Copies the project of `config` into `dir`: the config file and the relative files its trials
/// name (absolute ones are read where they are). Returns the copy's config path.
fn copy_project(cfg: &crate::config::Config, dir: &Path) -> Result<PathBuf, BenchError> {
    let usage = |m: String| BenchError::Usage(m);
    for (key, p) in [("derived_dir", &cfg.project.derived_dir), ("reports_dir", &cfg.project.reports_dir)] {
        if !stays_inside(p) || p.as_os_str().is_empty() {
            return Err(usage(format!(
                "bench run: [project] {key} = {:?} must be a folder inside the project",
                p.display()
            )));
        }
    }
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    if canon(dir).is_some() && canon(dir) == canon(&cfg.root) {
        return Err(usage(format!("bench run: --dir {} is the project itself", dir.display())));
    }
    let name = cfg.path.file_name().map_or_else(|| "pipeline.toml".into(), |n| n.to_os_string());
    let to = dir.join(name);
    std::fs::copy(&cfg.path, &to).map_err(io(&cfg.path))?;
    let files = cfg.subjects.iter().flat_map(|s| &s.trials).flat_map(|t| [&t.markers, &t.forces, &t.offsets_from]);
    for p in files.flatten().filter(|p| p.is_relative()) {
        if !stays_inside(p) {
            return Err(usage(format!(
                "bench run: {} is outside the project; give it as an absolute path",
                p.display()
            )));
        }
        let dst = dir.join(p);
        if let Some(parent) = dst.parent() {
            std::fs::create_dir_all(parent).map_err(io(parent))?;
        }
        std::fs::copy(cfg.resolve(p), &dst).map_err(io(&cfg.resolve(p)))?;
    }
    Ok(to)
}

/// `bench run`: `pipeline run --quiet` on a copy of the project of `config` in `dir` with empty
/// derived/ and reports/, `repeats` times (each from scratch): wall time (median, min), the
/// child's peak RSS (the largest) and each stage's wall time summed over the subjects (the
/// median over the repeats), largest first with its share of all stage time. Stage times come
/// from the runner's [`crate::settings::STAGE_TIMES_ENV`] hook. Subjects run in parallel,
/// so the stage times add up to more than the wall time on more than one thread.
pub fn bench_run(config: &Path, dir: &Path, repeats: usize) -> Result<String, BenchError> {
    let cfg = crate::config::Config::load(config)?;
    let cfg_copy = copy_project(&cfg, dir)?;
    let times = dir.join("stage_times.tsv");
    let mut walls = Vec::new();
    let mut rss: Option<u64> = None;
    let mut runs: Vec<Vec<StageTotal>> = Vec::new();
    for _ in 0..repeats.max(1) {
        for d in [&cfg.project.derived_dir, &cfg.project.reports_dir] {
            let d = dir.join(d);
            match std::fs::remove_dir_all(&d) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&d)(e)),
                _ => {}
            }
            std::fs::create_dir_all(&d).map_err(io(&d))?;
        }
        match std::fs::remove_file(&times) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&times)(e)),
            _ => {}
        }
        let env = [(crate::settings::STAGE_TIMES_ENV, times.as_os_str())];
        let (wall, kb, _) = run_child_env(&cfg_copy, &["run", "--quiet"], &env)?;
        walls.push(wall);
        rss = rss.max(kb);
        let text = std::fs::read_to_string(&times).map_err(io(&times))?;
        runs.push(stage_totals(&text, &times)?);
    }
    let totals = median_totals(&runs);
    let stage_sum: f64 = totals.iter().map(|t| t.seconds).sum();
    let mut sorted = walls.clone();
    sorted.sort_by(f64::total_cmp);
    let (med, min) = (sorted[sorted.len() / 2], sorted[0]);
    let threads = rayon::current_num_threads();
    let subjects = cfg.subjects.len();
    let mut out = format!(
        "`pipeline run` on a copy of {} in {} ({subjects} subjects, clean derived/, {threads} threads, {} run(s)):\n\
         wall: median {med:.2} s, min {min:.2} s; peak RSS {}\n\
         stage time summed over subjects: {stage_sum:.2} s ({:.2} x the median wall time)\n\
         {:<20} {:>5} {:>10} {:>7} {:>10}\n",
        config.display(),
        dir.display(),
        walls.len(),
        rss.map_or("?".to_string(), |k| format!("{:.0} MB", k as f64 / 1024.0)),
        stage_sum / med,
        "stage",
        "runs",
        "seconds",
        "share",
        "s per run",
    );
    for t in &totals {
        let name = if t.group { format!("{} (group)", t.stage) } else { t.stage.clone() };
        out.push_str(&format!(
            "{name:<20} {:>5} {:>10.2} {:>6.1}% {:>10.3}\n",
            t.count,
            t.seconds,
            100.0 * t.seconds / stage_sum.max(f64::MIN_POSITIVE),
            t.seconds / t.count.max(1) as f64
        ));
    }
    out.push_str(&format!(
        "RESULT|propel|sample|pipeline_run|{med:.3}|{min:.3}|s|{subjects} subjects, clean derived/, {threads} threads"
    ));
    Ok(out)
}

/// Per stage, the median over the runs of its summed seconds (a stage missing from a run counts
/// 0 s there); the count of the first run that has it. Largest first.
fn median_totals(runs: &[Vec<StageTotal>]) -> Vec<StageTotal> {
    let mut keys: Vec<(String, bool, usize)> = Vec::new();
    for t in runs.iter().flatten() {
        if !keys.iter().any(|k| k.0 == t.stage && k.1 == t.group) {
            keys.push((t.stage.clone(), t.group, t.count));
        }
    }
    let mut out: Vec<StageTotal> = keys
        .into_iter()
        .map(|(stage, group, count)| {
            let mut v: Vec<f64> = runs
                .iter()
                .map(|r| r.iter().find(|t| t.stage == stage && t.group == group).map_or(0.0, |t| t.seconds))
                .collect();
            v.sort_by(f64::total_cmp);
            StageTotal { seconds: v[v.len() / 2], stage, group, count }
        })
        .collect();
    out.sort_by(|a, b| b.seconds.total_cmp(&a.seconds).then_with(|| a.stage.cmp(&b.stage)));
    out
}

/// `bench optimize`: the paper's optimisation setting on the sample's seating (1.71 m, 57.6 kg,
/// lever 0.375 m, 6° slope): `algorithm` ("ga": population 30, `generations` generations, or
/// "cmaes" with the same evaluation budget), 1 s horizon at 1 ms, the paper's torque limits, two
/// completed cycles required (the shipped pipeline.toml's objective), the search started around the
/// hand-tuned set, seed 1. Fitness in parallel on rayon's pool (set
/// RAYON_NUM_THREADS to choose the cores). Prints wall time, evaluations, the criterion before
/// and after, and a RESULT line (`optimize_paper`, s).
pub fn bench_optimize(algorithm: &str, generations: usize, sigma0: f64, diagonal: bool) -> Result<String, BenchError> {
    use crate::optim::{Algorithm, Search, genome, problem};
    use crate::sim::{plant, run};
    let alg = match algorithm {
        "ga" => Algorithm::Ga,
        "cmaes" => Algorithm::Cmaes,
        other => return Err(BenchError::Usage(format!("--algorithm {other:?}: expected ga or cmaes"))),
    };
    let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375)?;
    let mut pl = plant::Plant::new(&model, params.clone())?;
    let (cp, start) = run::hand_tuned(&mut pl, &model)?;
    let g = genome::Genome::new(&model, &genome::GeneConfig::default())?;
    let seed_point = g.encode(&cp);
    let problem = problem::Problem {
        model: &model,
        plant: params,
        start,
        genome: g.clone(),
        base: cp,
        horizon_s: 1.0,
        objective: problem::ObjectiveConfig { min_cycles: 2, ..Default::default() },
    };
    let ga = crate::optim::ga::GaConfig { generations, ..Default::default() };
    let init = crate::optim::initial_population(g.len(), ga.population, Some(&seed_point), 0.05, 1);
    let mut cm = crate::optim::cmaes::CmaesConfig { diagonal, ..Default::default() };
    if sigma0 > 0.0 {
        cm.sigma0 = sigma0.min(1.0);
    }
    // The same search twice: the scalar evaluator (the reference) and the lane batches; the
    // searches must agree bit for bit, so only the time differs.
    use crate::optim::setup::{Evaluator, run_search_with};
    let mut lines = Vec::new();
    let mut walls = Vec::new();
    let mut outcomes = Vec::new();
    for (evaluator, tag) in [(Evaluator::Scalar, "scalar"), (Evaluator::Batched, "batched")] {
        let search = Search::new(alg, 1, ga.clone(), cm.clone(), init.clone());
        let t = Instant::now();
        let out = run_search_with(&problem, search, evaluator, |_| Ok::<(), BenchError>(()))?;
        let wall = t.elapsed().as_secs_f64();
        let evals = out.search.evaluations();
        lines.push(format!(
            "{tag:>7}: {} evaluations of 1.0 s at 1 ms on {} threads: {wall:.2} s wall, {:.0} evaluations/s ({:.2} ms per \
             evaluation per thread)\n\
             RESULT|propel|arms14_lever|optimize_paper_{}{}|{wall:.3}|{wall:.3}|s|paper setting: 30 x {generations} generations x 1 s at 1 ms, {tag} evaluator",
            evals,
            rayon::current_num_threads(),
            evals as f64 / wall,
            1e3 * wall * rayon::current_num_threads() as f64 / evals.max(1) as f64,
            alg.name(),
            if evaluator == Evaluator::Scalar { "_scalar" } else { "" },
        ));
        walls.push(wall);
        outcomes.push(out);
    }
    let (scalar, out) = (&outcomes[0], &outcomes[1]);
    if scalar.search != out.search {
        return Err(BenchError::Usage("the batched search differs from the scalar one (a bug)".into()));
    }
    let h = &out.search.history;
    let milestones: Vec<String> = (0..=10)
        .map(|k| {
            let r = &h[(k * (h.len() - 1)) / 10];
            format!("{}:{:.1}", r.evaluations, r.best_so_far)
        })
        .collect();
    Ok(format!(
        "best so far (evaluations:I): {}\n{} {} genes; I {:.1} -> {:.1} J/m, {} cycles, lever {:.0}..{:.0} deg; both evaluators \
         gave the identical search\n{}\nbatched / scalar time: {:.3}",
        milestones.join(" "),
        alg.name(),
        g.len(),
        h.first().map_or(f64::NAN, |r| r.best),
        out.search.best_f,
        out.best.cycles,
        out.best.lever_min_rad.to_degrees(),
        out.best.lever_max_rad.to_degrees(),
        lines.join("\n"),
        walls[1] / walls[0],
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The runner's stage-times lines add up per stage (subjects summed, group stages apart),
    /// largest first; a malformed line is an error that names it.
    #[test]
    fn stage_times_are_summed_per_stage() {
        let text = "S01\tingest\t0.5\nS02\tingest\t0.25\nS01\tik\t2.0\n\ngroup\tgroup\t1.0\n";
        let t = stage_totals(text, Path::new("t.tsv")).unwrap();
        let row = |s: &str| t.iter().find(|x| x.stage == s).unwrap().clone();
        assert_eq!(t.iter().map(|x| x.stage.as_str()).collect::<Vec<_>>(), ["ik", "group", "ingest"]);
        assert_eq!(row("ingest"), StageTotal { stage: "ingest".into(), group: false, seconds: 0.75, count: 2 });
        assert!(row("group").group && row("group").count == 1);
        let e = stage_totals("S01\tik\n", Path::new("t.tsv")).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
        assert!(stage_totals("S01\tik\tfast\n", Path::new("t.tsv")).is_err());
        let med = median_totals(&[t.clone(), stage_totals("S01\tik\t4.0\n", Path::new("t.tsv")).unwrap(), t]);
        assert_eq!(med[0].seconds, 2.0);
        assert_eq!(med.iter().find(|x| x.stage == "ingest").unwrap().seconds, 0.75);
    }

    /// Only relative paths without `..` are copied into the scratch project.
    #[test]
    fn only_paths_inside_the_project_are_copied() {
        assert!(stays_inside(Path::new("raw/S01/a.c3d")) && stays_inside(Path::new("./derived")));
        assert!(!stays_inside(Path::new("../raw/a.c3d")) && !stays_inside(Path::new("/raw/a.c3d")));
    }
}
