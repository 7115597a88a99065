//! The example projects of examples/ run through the binary on the real recordings of
//! ../shared/data, each checked against what the data's publishers or READMEs report.
//!
//! Each example's pipeline.toml is used as shipped, except that its relative paths to
//! ../shared are made absolute so the project can run in a scratch folder.

use crate::util::{pipeline, scratch, shared_dir, text};
use propel::tables::Table;
use std::path::{Path, PathBuf};

/// The example's pipeline.toml in a scratch folder (paths to ../shared made absolute), or None
/// when ../shared/data is missing.
fn example_project(name: &str, needs: &str) -> Option<PathBuf> {
    let data = shared_dir().join("data").join(needs);
    if !data.exists() {
        eprintln!("skipped: {} not found (the shared data are not shipped with the repository)", data.display());
        return None;
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join(name).join("pipeline.toml");
    let text = std::fs::read_to_string(&src).unwrap();
    let shared = shared_dir().canonicalize().unwrap();
    let text = text.replace("../../../shared/", &format!("{}/", shared.display()));
    let dir = scratch(&format!("example-{name}"));
    std::fs::write(dir.join("pipeline.toml"), text).unwrap();
    Some(dir)
}

fn floats(t: &Table, c: &str) -> Vec<f64> {
    t.floats(c).unwrap_or_else(|| panic!("no column {c}"))
}

/// The Kinetics Toolkit SmartWheel recording (no markers): every stage runs (none fails, none is
/// skipped as blocked), the cycles agree with the library's published analysis, and the report
/// has the subject's cycle figures and table.
#[test]
fn kineticstoolkit_smartwheel_only_subject_runs_end_to_end() {
    let Some(dir) = example_project("kineticstoolkit", "kineticstoolkit/timeseries_example.csv") else { return };
    let out = pipeline(&dir, &["run"]);
    let log = text(&out);
    eprintln!("{log}");
    assert!(out.status.success(), "pipeline run failed:\n{log}");
    assert!(!log.contains("FAILED") && !log.contains("not run"), "{log}");
    let d = dir.join("derived/K01");
    let stats = Table::read_parquet(&d.join("cycles/stats.parquet")).unwrap();
    let trials = stats.texts("trial").unwrap().to_vec();
    let row = trials.iter().position(|t| t == "overground").unwrap();
    let (n, ct, push) = (
        floats(&stats, "n_cycles")[row],
        floats(&stats, "mean_cycle_time_s")[row],
        floats(&stats, "mean_push_percent")[row],
    );
    eprintln!("Kinetics Toolkit example: {n} cycles, cycle {ct:.3} s, push {push:.1} % (mean over cycles)");
    // The recording starts from a stop and includes stops and braking: cycles of steady propulsion
    // and longer ones. Every push of the 65.6 s file is a cycle, none is lost to offsets: the
    // pushes a person would count are 25-30 (the README: 5 in the first 20.8 s, a push about every
    // 1.2 s in the steady parts).
    assert!((20.0..=30.0).contains(&n), "{n} cycles");
    // The five pushes the library's author marked by hand (README events table): every push onset
    // (a cycle's start or end) and the recoveries of the kept cycles within 0.03 s.
    let cyc = Table::read_parquet(&d.join("cycles/overground.cycles.parquet")).unwrap();
    let mut onsets = floats(&cyc, "push_onset_s");
    onsets.extend(floats(&cyc, "end_s"));
    let recoveries = floats(&cyc, "recovery_onset_s");
    let nearest = |v: &[f64], t: f64| v.iter().map(|x| (x - t).abs()).fold(f64::INFINITY, f64::min);
    for (push_s, recovery_s) in [(8.56, 9.93), (10.50, 11.12), (11.78, 12.33), (13.39, 13.88), (14.86, 15.30)] {
        let (dp, dr) = (nearest(&onsets, push_s), nearest(&recoveries, recovery_s));
        eprintln!("  hand-marked push {push_s} s / recovery {recovery_s} s: detected {dp:.3} s / {dr:.3} s away");
        assert!(dp <= 0.03, "no detected push onset within 0.03 s of the hand-marked {push_s} s ({dp} s)");
        // After the push at 14.86 s |F| stays at 2-3 N, below 2 N for less than the rule's 0.1 s
        // before the next push: that cycle is rejected, so it has no recovery onset here.
        if push_s < 14.0 {
            assert!(dr <= 0.03, "no detected recovery within 0.03 s of the hand-marked {recovery_s} s ({dr} s)");
        }
    }
    // Envelopes are empty and say why; the optimiser used the fixed limits and says so.
    let sum = Table::read_parquet(&d.join("envelopes/summary.parquet")).unwrap();
    assert_eq!(sum.n_rows(), 0);
    assert!(sum.meta["left_out"].contains("overground"), "{:?}", sum.meta);
    let opt: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("optimize/summary.json")).unwrap()).unwrap();
    assert!(opt["torque_limits"].as_array().unwrap().iter().all(|l| l["source"] == "fixed"));
    assert!(opt["seating"].as_str().unwrap().contains("seated by the paper's rule"), "{}", opt["seating"]);
    // The report: cycle figures and the measured-cycles table.
    let r = dir.join("reports/K01");
    for f in
        ["cycle_time.svg", "push_share.svg", "cycle_overground_total_force_n.svg", "cycle_overground_moment_nm.svg"]
    {
        assert!(r.join("figures").join(f).is_file(), "report lacks {f}");
    }
    let md = std::fs::read_to_string(r.join("report.md")).unwrap();
    assert!(md.contains("handrim propulsion report") && md.contains("Measured cycles"), "{md}");
    assert!(dir.join("reports/group/index.html").is_file());
}
