//! `pipeline bench`: measured speed and memory, never asserted in tests.
//!
//! * `bench ingest`: generates a long trial (default 60 min at 240 Hz, 60 markers, C3D
//!   float, with gaps), then runs `pipeline run` (ingest + preprocess) on it in a child
//!   process and reports wall time, frames/s and the child's peak resident memory.
//! * `bench noop`: times `pipeline run` on an up-to-date project (nothing to do).

use crate::readers::c3d::{C3dWriteSpec, C3dWriter};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// Peak resident set size of this process in kB (Linux /proc), if known.
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// Writes a long synthetic marker trial as C3D, streaming frame by frame.
pub fn write_long_trial(path: &Path, minutes: f64, rate: f64, markers: usize, seed: u64) -> Result<usize, String> {
    let n = (minutes * 60.0 * rate).round() as usize;
    let labels: Vec<String> = (0..markers).map(|i| format!("M{i:02}")).collect();
    let spec = C3dWriteSpec::new(labels, rate, n);
    let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut w = C3dWriter::new(std::io::BufWriter::with_capacity(1 << 20, file), &spec)?;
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
        w.write_frame(&frame, &[])?;
    }
    let mut out = w.finish()?;
    out.flush().map_err(|e| e.to_string())?;
    Ok(n)
}

fn run_child(config: &Path, extra: &[&str]) -> Result<(f64, Option<u64>, String), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let t = Instant::now();
    let o = Command::new(exe)
        .arg("--config")
        .arg(config)
        .args(extra)
        .env("PROPEL_REPORT_PEAK_RSS", "1")
        .output()
        .map_err(|e| e.to_string())?;
    let wall = t.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    if !o.status.success() {
        return Err(format!("child failed: {err}{}", String::from_utf8_lossy(&o.stdout)));
    }
    let rss = err.lines().find_map(|l| l.strip_prefix("peak_rss_kb=")).and_then(|v| v.trim().parse().ok());
    Ok((wall, rss, err))
}

/// `bench ingest`.
pub fn bench_ingest(dir: &Path, minutes: f64, rate: f64, markers: usize) -> Result<String, String> {
    std::fs::create_dir_all(dir.join("raw")).map_err(|e| e.to_string())?;
    let c3d = dir.join("raw/long.c3d");
    let t = Instant::now();
    let n = write_long_trial(&c3d, minutes, rate, markers, 1)?;
    let gen_s = t.elapsed().as_secs_f64();
    let size = std::fs::metadata(&c3d).map(|m| m.len()).unwrap_or(0);
    let cfg = dir.join("pipeline.toml");
    let toml = "[project]\nname = \"bench\"\n\n[preprocess]\nmax_gap_s = 0.1\nmarker_cutoff_hz = 6.0\n\n\
        [[subject]]\nid = \"B01\"\nsex = \"male\"\nheight_m = 1.71\nmass_kg = 57.6\nhandle_distance_m = 0.375\n\n\
        \x20 [[subject.trial]]\n  name = \"long\"\n  kind = \"propulsion\"\n  interface = \"lever\"\n  markers = \"raw/long.c3d\"\n";
    std::fs::write(&cfg, toml).map_err(|e| e.to_string())?;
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

/// `bench noop`: median wall time of `pipeline run` with nothing to do.
pub fn bench_noop(config: &Path, repeats: usize) -> Result<String, String> {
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
