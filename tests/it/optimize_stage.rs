//! The optimize and tune stages on the small generated sample (quick budget: per scenario GA 8 x 3
//! generations, in the measured scenario CMA-ES with the same budget; horizon 0.4 s (paper) and 0.6 s
//! (measured: the shortest that holds a complete cycle of the searched gaits); tune over 2 lever lengths +
//! the subject's own, 3 replicates of GA 8 x 2 generations each, under the measured scenario), run by the binary
//! with 1 and then 2 worker threads. The shipped test budget must give a verdict: the current chair and at
//! least one other setting valid in every replicate.

use crate::util::{sample_project, text};
use std::path::Path;
use std::process::Command;

fn pipeline_threads(dir: &Path, threads: usize, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .args(args)
        .output()
        .expect("run pipeline")
}

fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let t = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = t.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    (head, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

fn col(head: &[String], name: &str) -> usize {
    head.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {head:?}"))
}

#[test]
fn optimize_and_tune_are_reproducible_across_thread_counts_and_replayable() {
    let d = sample_project("optimize");
    let o = pipeline_threads(&d, 1, &["run", "--subject", "S01", "--stage", "optimize", "--stage", "tune"]);
    assert!(o.status.success(), "{}", text(&o));
    let opt = d.join("derived/S01/optimize/measured");
    let tune = d.join("derived/S01/tune");
    for sc in ["paper", "measured"] {
        for f in [
            "convergence.parquet",
            "convergence.csv",
            "best.json",
            "best.params.toml",
            "best_motion.parquet",
            "summary.json",
        ] {
            assert!(d.join("derived/S01/optimize").join(sc).join(f).is_file(), "{sc}/{f}");
        }
    }
    let scen: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("derived/S01/optimize/scenarios.json")).unwrap()).unwrap();
    let names: Vec<&str> =
        scen["scenarios"].as_array().unwrap().iter().map(|s| s["scenario"].as_str().unwrap()).collect();
    assert_eq!(names, ["paper", "measured"]);
    // The paper scenario ran without resistance, the measured one on the 6° slope from 2 rad/s.
    let ps: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("derived/S01/optimize/paper/summary.json")).unwrap()).unwrap();
    assert_eq!(ps["plant"]["slope_deg"], 0.0);
    assert_eq!(ps["plant"]["rolling_coeff"], 0.0);
    let ms: serde_json::Value = serde_json::from_slice(&std::fs::read(opt.join("summary.json")).unwrap()).unwrap();
    assert_eq!(ms["plant"]["slope_deg"], 6.0);
    assert_eq!(ms["objective"]["target_wheel_rate_rad_s"], 2.0);
    for f in ["settings.parquet", "settings.csv", "settings.md", "runs.csv", "convergence.csv", "recommendation.json"] {
        assert!(tune.join(f).is_file(), "{f}");
    }
    for sc in ["paper", "measured"] {
        let leftovers: Vec<_> = std::fs::read_dir(d.join("derived/S01/optimize").join(sc))
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with("checkpoint"))
            .collect();
        assert!(leftovers.is_empty(), "checkpoints left: {leftovers:?}");
    }

    // Convergence: both algorithms, the best-so-far never rises, the GA's budget is 8 + 3 x (8 - 2).
    let (h, rows) = csv(&opt.join("convergence.csv"));
    let (a, b, e) = (col(&h, "algorithm"), col(&h, "best_so_far"), col(&h, "evaluations"));
    for alg in ["ga", "cmaes"] {
        let r: Vec<&Vec<String>> = rows.iter().filter(|r| r[a] == alg).collect();
        assert!(r.len() >= 2, "{alg}: {} rows", r.len());
        let best: Vec<f64> = r.iter().map(|r| r[b].parse().unwrap()).collect();
        assert!(best.windows(2).all(|w| w[1] <= w[0]), "{alg}: {best:?}");
        if alg == "ga" {
            assert_eq!(r.last().unwrap()[e].parse::<f64>().unwrap(), 26.0);
        }
    }

    // best.params.toml is a `pipeline simulate` params file: replaying it through the simulate
    // job (its own TOML parsing and plant set-up) gives the optimize stage's replay metrics.
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(opt.join("summary.json")).unwrap()).unwrap();
    std::fs::copy(opt.join("best.params.toml"), d.join("best.toml")).unwrap();
    let o = pipeline_threads(&d, 1, &["simulate", "--subject", "S01", "--params", "best.toml"]);
    assert!(o.status.success(), "{}", text(&o));
    let sim: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("derived/S01/simulate/best.summary.json")).unwrap()).unwrap();
    let (d1, d2) = (summary["replay"]["distance_m"].as_f64().unwrap(), sim["distance_m"].as_f64().unwrap());
    assert!((d1 - d2).abs() < 1e-12, "replay {d1} m vs simulate {d2} m");
    let (w1, w2) = (summary["replay"]["work_abs_j"].as_f64().unwrap(), sim["work_abs_j"].as_f64().unwrap());
    assert!((w1 - w2).abs() < 1e-9 * w1.abs().max(1.0), "{w1} vs {w2}");

    // Tune: one row per lever length, the grid's two, then the subject's own chair (not in the
    // grid), each re-optimised with the same budget: 3 replicates x (8 + 2 x (8 - 2)) evaluations.
    let cfg = propel::config::Config::load(&d.join("pipeline.toml")).unwrap();
    let own = cfg.subject("S01").unwrap().handle_distance_m;
    let (h, rows) = csv(&tune.join("settings.csv"));
    assert_eq!(rows.len(), 3);
    let num = |r: &Vec<String>, c: &str| -> f64 { r[col(&h, c)].parse().unwrap() };
    let lengths: Vec<f64> = rows.iter().map(|r| num(r, "lever_length_m")).collect();
    assert_eq!(lengths, vec![0.33, 0.43, own]);
    let current: Vec<f64> = rows.iter().map(|r| num(r, "current")).collect();
    assert_eq!(current, vec![0.0, 0.0, 1.0]);
    let evals: Vec<f64> = rows.iter().map(|r| num(r, "evaluations")).collect();
    assert_eq!(evals, vec![3.0 * 20.0; 3], "equal budgets, the current chair's included");
    // Per setting, the mean and SD of the objective are those of its replicates' results in
    // runs.csv (one search per replicate here), computed here from the rows.
    let (rh, runs) = csv(&tune.join("runs.csv"));
    assert_eq!(runs.len(), 9);
    for (i, r) in rows.iter().enumerate() {
        let v: Vec<f64> = runs
            .iter()
            .filter(|x| x[col(&rh, "setting")] == i.to_string())
            .map(|x| x[col(&rh, "objective")].parse().unwrap())
            .collect();
        assert_eq!(v.len(), 3);
        let m = v.iter().sum::<f64>() / 3.0;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 2.0).sqrt();
        assert!((num(r, "objective_mean") - m).abs() < 1e-9 * m.abs(), "{i}: {v:?}");
        assert!((num(r, "objective_sd") - sd).abs() < 1e-9 * m.abs(), "{i}: {v:?}");
        assert!(num(r, "objective_best") == v.iter().copied().fold(f64::INFINITY, f64::min));
    }
    let seeds: std::collections::BTreeSet<&str> = runs.iter().map(|x| x[col(&rh, "seed")].as_str()).collect();
    assert_eq!(seeds.len(), 9, "every search has its own seed");
    // The verdict: a named setting only with an interval below zero; else no row is recommended.
    let recj: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tune.join("recommendation.json")).unwrap()).unwrap();
    let rec: Vec<bool> = rows.iter().map(|r| r[col(&h, "recommended")] == "1").collect();
    let valid: Vec<bool> = rows.iter().map(|r| r[col(&h, "valid")] == "1").collect();
    let mean: Vec<f64> = rows.iter().map(|r| num(r, "objective_mean")).collect();
    let best = (0..3).filter(|&i| valid[i]).min_by(|&i, &j| mean[i].total_cmp(&mean[j]));
    assert_eq!(recj["budget"]["total_evaluations"], 180, "{recj}");
    // Valid = every replicate propelled the chair and completed a cycle: the current chair and
    // at least one other setting, so there is something to compare.
    let valid_reps: Vec<f64> = rows.iter().map(|r| num(r, "valid_replicates")).collect();
    assert!(valid[2] && valid_reps[2] == 3.0, "the current chair is invalid: {valid_reps:?}\n{recj}");
    assert!(valid[..2].iter().any(|v| *v), "no other setting is valid: {valid_reps:?}\n{recj}");
    for (i, r) in rows.iter().enumerate().filter(|(i, _)| valid[*i]) {
        let (o, c) = (num(r, "objective_mean"), num(r, "criterion_mean"));
        // A valid setting's objective is below the failure penalty (1e5) and at least its
        // criterion I (the speed terms are ≥ 0).
        assert!(o.is_finite() && o < 1e5 && c > 0.0 && o >= c - 1e-9 * c, "{i}: objective {o}, I {c}");
    }
    match recj["verdict"]["verdict"].as_str().unwrap() {
        "better" => {
            let b = best.unwrap();
            assert_eq!(rec.iter().position(|r| *r), Some(b));
            assert!(b != 2 && num(&rows[b], "objective_diff_hi") < 0.0, "{recj}");
        }
        "no_better" => {
            assert!(rec.iter().all(|r| !r), "{recj}");
            let b = best.unwrap();
            assert!(b == 2 || num(&rows[b], "objective_diff_hi") >= 0.0, "{recj}");
            assert_eq!(recj["verdict_text"], "no setting is better than the current chair at this budget");
        }
        v => panic!("verdict {v}: the shipped test budget must give a comparison\n{recj}"),
    }

    // Same seed, 2 threads, everything recomputed: identical bytes.
    let keep: Vec<(std::path::PathBuf, Vec<u8>)> = [
        opt.join("best.json"),
        opt.join("convergence.csv"),
        opt.join("best.params.toml"),
        tune.join("settings.csv"),
        tune.join("runs.csv"),
        tune.join("convergence.csv"),
        tune.join("recommendation.json"),
    ]
    .into_iter()
    .map(|p| {
        let b = std::fs::read(&p).unwrap();
        (p, b)
    })
    .collect();
    let o = pipeline_threads(&d, 2, &["run", "--subject", "S01", "--stage", "tune", "--force", "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    for (p, b) in keep {
        assert!(std::fs::read(&p).unwrap() == b, "{} differs between 1 and 2 threads", p.display());
    }
}
