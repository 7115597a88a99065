//! The `pipeline` binary end to end on a generated sample project: caching, status
//! explanations, failure isolation and exit codes.

use crate::util::{data_files, pipeline, sample_project, text};
use std::time::Instant;

#[test]
fn run_caches_and_status_explains_staleness() {
    let dir = sample_project("cli-status");
    let o = pipeline(&dir, &["status"]);
    assert!(text(&o).contains("never run"), "{}", text(&o));

    let o = pipeline(&dir, &["run"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let files = data_files(&dir.join("derived"));
    assert!(files.iter().any(|f| f.ends_with("preprocess/propulsion.parquet")), "{files:?}");

    // Nothing changed: all fresh, nothing re-run, no output rewritten.
    let mtimes = |d: &std::path::Path| -> Vec<std::time::SystemTime> {
        data_files(&d.join("derived"))
            .iter()
            .map(|f| std::fs::metadata(d.join("derived").join(f)).unwrap().modified().unwrap())
            .collect()
    };
    let before = mtimes(&dir);
    let t = Instant::now();
    let o = pipeline(&dir, &["run"]);
    let noop_s = t.elapsed().as_secs_f64();
    assert_eq!(o.status.code(), Some(0));
    assert!(text(&o).contains("everything is fresh"), "{}", text(&o));
    assert_eq!(before, mtimes(&dir));
    println!("no-op run took {noop_s:.3} s (speed is measured by `pipeline bench`, not asserted here)");
    let o = pipeline(&dir, &["status"]);
    let s = text(&o);
    assert!(!s.contains("stale") && s.matches("fresh").count() >= 4, "{s}");

    // Edit one config key: preprocess is stale and says which key; ingest stays fresh.
    let cfg = std::fs::read_to_string(dir.join("pipeline.toml")).unwrap();
    assert!(cfg.contains("marker_cutoff_hz = 6.0"));
    std::fs::write(dir.join("pipeline.toml"), cfg.replace("marker_cutoff_hz = 6.0", "marker_cutoff_hz = 8.0")).unwrap();
    let s = text(&pipeline(&dir, &["status", "--subject", "S01"]));
    assert!(s.contains("preprocess") && s.contains("config preprocess.marker_cutoff_hz: 6.0 -> 8.0"), "{s}");
    assert!(s.lines().any(|l| l.contains("ingest") && l.contains("fresh")), "{s}");

    // Touch an input without changing it: still fresh (content hashes, not mtimes).
    let raw = dir.join("raw/S01/propulsion_lever.csv");
    let bytes = std::fs::read(&raw).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&raw, &bytes).unwrap();
    let s = text(&pipeline(&dir, &["status", "--subject", "S01"]));
    assert!(s.lines().any(|l| l.contains("ingest") && l.contains("fresh")), "{s}");

    // Change the input's content: ingest stale naming the file, preprocess stale upstream.
    let mut changed = bytes.clone();
    changed.extend_from_slice(b"\n");
    std::fs::write(&raw, &changed).unwrap();
    let s = text(&pipeline(&dir, &["status", "--subject", "S01"]));
    assert!(s.contains("input raw/S01/propulsion_lever.csv changed"), "{s}");

    // Re-run: only S01's stages run; S02 untouched for ingest.
    let o = pipeline(&dir, &["run", "--subject", "S01"]);
    let s = text(&o);
    assert_eq!(o.status.code(), Some(0), "{s}");
    assert!(s.contains("S01") && s.contains("ingest") && !s.contains("S02"), "{s}");

    // Removing an output makes its stage stale.
    std::fs::remove_file(dir.join("derived/S01/preprocess/propulsion.parquet")).unwrap();
    let s = text(&pipeline(&dir, &["status", "--subject", "S01"]));
    assert!(s.contains("output derived/S01/preprocess/propulsion.parquet is missing"), "{s}");
}

#[test]
fn one_subject_failing_does_not_stop_the_others() {
    let dir = sample_project("cli-fail");
    // Corrupt S01's marker file: the reader must give an error naming the file.
    std::fs::write(dir.join("raw/S01/propulsion.c3d"), b"not a c3d file at all").unwrap();
    let o = pipeline(&dir, &["run", "--jobs", "2"]);
    let s = text(&o);
    assert_eq!(o.status.code(), Some(1), "{s}");
    assert!(s.contains("S01") && s.contains("FAILED") && s.contains("propulsion.c3d"), "{s}");
    assert!(dir.join("derived/S02/preprocess/propulsion.parquet").exists(), "{s}");
    assert!(!dir.join("derived/S01/ingest/propulsion.markers.parquet").exists());
    let s = text(&pipeline(&dir, &["status"]));
    assert!(s.contains("failed"), "{s}");
}

#[test]
fn usage_and_config_errors_exit_2_with_the_key_and_line() {
    let dir = sample_project("cli-usage");
    let o = pipeline(&dir, &["run", "--stage", "nosuchstage"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = pipeline(&dir, &["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
    let cfg = std::fs::read_to_string(dir.join("pipeline.toml")).unwrap();
    let line = cfg.lines().position(|l| l.starts_with("max_gap_s")).unwrap() + 1;
    std::fs::write(dir.join("pipeline.toml"), cfg.replace("max_gap_s", "max_gap_seconds")).unwrap();
    let o = pipeline(&dir, &["run"]);
    let s = text(&o);
    assert_eq!(o.status.code(), Some(2), "{s}");
    assert!(s.contains("max_gap_seconds") && s.contains(&format!("line {line}")), "{s}");
}

#[test]
fn stage_selection_and_clean() {
    let dir = sample_project("cli-stage");
    let o = pipeline(&dir, &["run", "--stage", "ingest", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(o.stdout.is_empty(), "--quiet prints nothing: {}", text(&o));
    assert!(dir.join("derived/S01/ingest/propulsion.markers.parquet").exists());
    assert!(!dir.join("derived/S01/preprocess").exists());
    let o = pipeline(&dir, &["clean", "--subject", "S01"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(!dir.join("derived/S01").exists() && dir.join("derived/S02").exists());
}
