//! The cycles stage on the shipped sample (raw/ + pipeline.toml copied into a scratch folder)
//! against its ground truth (raw/<s>/propulsion.truth.{json,parquet}); envelopes from the truth
//! torques over the detected cycles against envelopes over the truth events, computed here
//! independently; the group tables and their caching; table formats.

use crate::util::{pipeline, scratch, text};
use propel::config::{Config, TrialKind};
use propel::cycles::trial::{channels_used, trial_cycles};
use propel::kinetics::envelopes;
use propel::parquet_io::read_timeseries;
use propel::stages::outputs::{cycles, group, preprocess};
use propel::stages::{Action, GroupCtx, RunOptions, StageCtx, run_group};
use propel::tables::Table;
use propel::types::Side;
use std::path::Path;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        let q = to.join(e.file_name());
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

/// Independent torque range: min and max of `x` (sampled at `rate` Hz from `t0` s) over the
/// samples in [a, b] s.
fn range(x: &[f64], rate: f64, t0: f64, a: f64, b: f64) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (i, v) in x.iter().enumerate() {
        let t = t0 + i as f64 / rate;
        if t >= a - 1e-9 && t <= b + 1e-9 {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    (lo, hi)
}

#[test]
fn cycles_stage_on_the_shipped_sample() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = scratch("cycles_stage");
    copy_dir(&src.join("raw"), &dir.join("raw"));
    std::fs::copy(src.join("pipeline.toml"), dir.join("pipeline.toml")).unwrap();
    let o = pipeline(&dir, &["run", "--stage", "cycles"]);
    assert!(o.status.success(), "{}", text(&o));
    let cfg = Config::load(&dir.join("pipeline.toml")).unwrap();

    let mut subject_env: Vec<(String, Table)> = Vec::new();
    for s in &cfg.subjects {
        let ctx = StageCtx::new(&cfg, s);
        let t = s.trials.iter().find(|t| t.kind == TrialKind::Propulsion).unwrap();
        let side = t.force_side.unwrap_or(Side::Right);
        let pre =
            propel::parquet_io::read_channels(&preprocess::series(&ctx, &t.name), &channels_used(side, &cfg.cycles))
                .unwrap();
        let tc = trial_cycles(&pre, &t.name, t.interface, side, &cfg.cycles).unwrap();
        let truth: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join(format!("raw/{}/propulsion.truth.json", s.id))).unwrap())
                .unwrap();
        let n = tc.cycles.len() as f64;
        let mean_cycle = tc.cycles.iter().map(|c| c.cycle_time_s).sum::<f64>() / n;
        let mean_push = tc.cycles.iter().map(|c| c.push_percent).sum::<f64>() / n;
        let want_cycle = truth["mean_period_s"].as_f64().unwrap();
        let want_push = truth["mean_push_percent"].as_f64().unwrap();
        let n_truth = truth["cycles"].as_array().unwrap().len();
        eprintln!(
            "{}: {} cycles (truth {n_truth}; dropped edge {} gap {}), cycle {mean_cycle:.4} s (truth {want_cycle:.4}), \
             push {mean_push:.2} % (truth {want_push:.2})",
            s.id,
            tc.cycles.len(),
            tc.dropped_edge,
            tc.dropped_gap
        );
        assert!(tc.cycles.len() + 2 >= n_truth, "{}: {} cycles of {n_truth}", s.id, tc.cycles.len());
        assert!((mean_cycle / want_cycle - 1.0).abs() < 0.01, "{}: cycle {mean_cycle} vs {want_cycle}", s.id);
        // The push share within 0.8 points: the zero-lag 10 Hz angle filter moves the turning points of
        // the sample's stroke (a quick ramp-up from rest and a hard stop after the clutch lets go,
        // against the gentle half-cosine recovery) and lengthens the detected push by ≈ 0.5 points.
        assert!((mean_push - want_push).abs() < 0.8, "{}: push {mean_push} vs {want_push}", s.id);
        // Every detected push onset and recovery onset lies within 0.02 s of a truth event.
        let tts = read_timeseries(&dir.join(format!("raw/{}/propulsion.truth.parquet", s.id))).unwrap();
        let events =
            |name: &str| -> Vec<f64> { tts.events.iter().filter(|e| e.name == name).map(|e| e.time_s).collect() };
        let (pushes, recs) = (events("push_onset"), events("recovery_onset"));
        let nearest = |set: &[f64], t: f64| set.iter().map(|x| (x - t).abs()).fold(f64::INFINITY, f64::min);
        let mut worst: f64 = 0.0;
        let signed = |set: &[f64], t: f64| {
            set.iter().map(|x| t - x).fold(f64::INFINITY, |a, d| if d.abs() < a.abs() { d } else { a })
        };
        let bias_push = tc.cycles.iter().map(|c| signed(&pushes, c.push_onset_s)).sum::<f64>() / n;
        let bias_rec = tc.cycles.iter().map(|c| signed(&recs, c.recovery_onset_s)).sum::<f64>() / n;
        eprintln!("{}: mean signed error: push onset {bias_push:+.4} s, recovery onset {bias_rec:+.4} s", s.id);
        for c in &tc.cycles {
            let d = nearest(&pushes, c.push_onset_s);
            worst = worst.max(d);
            assert!(d <= 0.02, "{}: push onset {} is {d} s from the truth", s.id, c.push_onset_s);
            assert!(nearest(&recs, c.recovery_onset_s) <= 0.02, "{}: recovery onset {}", s.id, c.recovery_onset_s);
            assert!(nearest(&pushes, c.end_s) <= 0.02);
            // The lever sweeps -16..+16 degrees: the push angle is 32 degrees.
            assert!((c.push_angle_rad.to_degrees() - 32.0).abs() < 1.0, "{c:?}");
            assert!(c.peak_tangential_force_n > 50.0 && c.mean_tangential_force_n > 0.0);
        }
        eprintln!("{}: worst push onset error {:.4} s", s.id, worst);

        // The stage wrote the same cycles, CSV beside Parquet, with units in the header.
        let tab = Table::read_parquet(&cycles::cycles(&ctx, &t.name)).unwrap();
        assert_eq!(tab.n_rows(), tc.cycles.len());
        let csv = std::fs::read_to_string(cycles::cycles_csv(&ctx, &t.name)).unwrap();
        assert!(csv.starts_with("index,push_onset_s,recovery_onset_s,end_s,cycle_time_s,push_time_s,push_percent,"));
        assert_eq!(csv.lines().count(), tc.cycles.len() + 1);
        let st = std::fs::read_to_string(cycles::stats_csv(&ctx)).unwrap();
        assert!(st.starts_with("trial,n_cycles,dropped_edge,dropped_gap,mean_cycle_time_s,sd_cycle_time_s,"), "{st}");
        assert!(st.lines().nth(2).unwrap().starts_with("all,"));

        // Envelopes: truth torques over the detected cycles (library) vs over the truth events
        // (computed here).
        let windows: Vec<(usize, f64, f64)> = tc.cycles.iter().map(|c| (c.index, c.push_onset_s, c.end_s)).collect();
        let rows = envelopes::cycle_envelopes(&t.name, &tts, &windows);
        let joints = envelopes::torque_channels(&tts);
        assert_eq!(joints.len(), 14);
        assert_eq!(rows.len(), 14 * windows.len());
        let mut worst_rel: f64 = 0.0;
        for (k, &(_, a, _)) in windows.iter().enumerate() {
            // The truth cycle: from the nearest truth push onset to the next one.
            let i = pushes.iter().enumerate().min_by(|x, y| (x.1 - a).abs().total_cmp(&(y.1 - a).abs())).unwrap().0;
            let (ta, tb) = (pushes[i], pushes[i + 1]);
            for (j, (name, x)) in joints.iter().enumerate() {
                let (lo, hi) = range(x, tts.rate_hz, tts.start_s, ta, tb);
                let r = &rows[k * 14 + j];
                assert_eq!(&r.joint, name);
                let span = (hi - lo).max(1.0);
                let e = ((r.tau_min_nm - lo).abs().max((r.tau_max_nm - hi).abs())) / span;
                worst_rel = worst_rel.max(e);
                assert!(
                    e < 0.05,
                    "{} cycle {k} {name}: [{}, {}] vs truth [{lo}, {hi}]",
                    s.id,
                    r.tau_min_nm,
                    r.tau_max_nm
                );
            }
        }
        eprintln!("{}: worst envelope difference {:.4} of the range", s.id, worst_rel);
        let mut sum = envelopes::summary_table("s", &rows).unwrap();
        sum.meta.insert("subject".into(), s.id.clone());
        // The run stopped at cycles: write the envelope summaries the group tables read.
        let sp = propel::stages::outputs::envelopes::summary(&ctx);
        assert!(!sp.exists());
        sum.write_all(&sp.with_extension(""), Some(2)).unwrap();
        subject_env.push((s.id.clone(), sum));
    }

    // Group tables, cached like a stage.
    let run = |force: bool| {
        let o = run_group(&cfg, &RunOptions { stages: vec!["group".into()], force }, true);
        assert_eq!(o.len(), 1, "{o:?}");
        o[0].action.clone()
    };
    let Action::Ran(summary) = run(false) else { panic!("every subject has outputs") };
    eprintln!("{summary}");
    assert!(summary.contains("table1 with 14 joints"), "{summary}");
    let g = group::dir(&cfg);
    for f in ["cycle_stats.parquet", "cycle_stats.csv", "cycle_stats.md", "table1.parquet", "table1.csv", "table1.md"] {
        assert!(g.join(f).exists(), "{f}");
    }
    let md = std::fs::read_to_string(g.join("table1.md")).unwrap();
    eprintln!("{md}");
    assert!(md.contains("| Elbow flexion | elbow_flex_r | -12.6 ± 1.6 ~ 11.0 ± 1.8 |"), "{md}");
    let csv = std::fs::read_to_string(g.join("table1.csv")).unwrap();
    assert!(csv.starts_with("joint,paper_joint,n_subjects,mean_tau_min_nm,sd_tau_min_nm,mean_tau_max_nm,"), "{csv}");
    let cs = std::fs::read_to_string(g.join("cycle_stats.csv")).unwrap();
    assert!(cs.starts_with("metric,n_subjects,mean,sd,paper,S01,S02,S03,S04,S05\ncycle_time_s,5,"), "{cs}");
    // Group mean of the subjects' elbow minimum = mean of what we computed per subject.
    let t1 = Table::read_parquet(&g.join("table1.parquet")).unwrap();
    let row = t1.texts("joint").unwrap().iter().position(|j| j == "elbow_flex_r").unwrap();
    let per: Vec<f64> = subject_env
        .iter()
        .map(|(_, t)| {
            let r = t.texts("joint").unwrap().iter().position(|j| j == "elbow_flex_r").unwrap();
            t.floats("mean_tau_min_nm").unwrap()[r]
        })
        .collect();
    let want = per.iter().sum::<f64>() / per.len() as f64;
    assert!((t1.floats("mean_tau_min_nm").unwrap()[row] - want).abs() < 1e-9);
    // Fresh on a second call; an input change or force re-runs it.
    assert_eq!(run(false), Action::Skipped);
    assert!(matches!(run(true), Action::Ran(_)));
    assert_eq!(run(false), Action::Skipped);
    let sp = cfg.derived_dir().join("S03/envelopes/summary.parquet");
    let mut t = Table::read_parquet(&sp).unwrap();
    t.title.push_str(" (edited)");
    t.write_parquet(&sp).unwrap();
    assert!(matches!(run(false), Action::Ran(_)));
    // Torque limits: the paper's fixed limits, and from the group envelope.
    let t1 = Table::read_parquet(&group::table1(&GroupCtx::new(&cfg))).unwrap();
    let l = envelopes::torque_limits(&cfg.envelopes, &["shoulder_elv_r", "elbow_flex_l", "wrist_dev_r"], None).unwrap();
    assert_eq!((l[0].max_nm, l[1].max_nm, l[2].min_nm), (25.0, 20.0, -10.0));
    let mut cfg2 = cfg.clone();
    cfg2.envelopes.limits = envelopes::LimitSource::Envelopes;
    let l = envelopes::torque_limits(&cfg2.envelopes, &["elbow_flex_r"], Some(&t1)).unwrap();
    assert!(l[0].min_nm < l[0].max_nm && l[0].source == "envelopes");
    // A subject without cycle statistics: the group waits, writing nothing.
    std::fs::remove_file(cfg.derived_dir().join("S02/cycles/stats.parquet")).unwrap();
    assert!(matches!(run(false), Action::Waiting(_)));
}
