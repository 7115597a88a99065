//! The validate stage through the CLI on a generated sample project (2 subjects, 4 s trials):
//! `pipeline run --stage validate` runs everything upstream (ingest .. envelopes, and optimize
//! with the test sample's quick budget), then validate; the group writes its validation table;
//! a second run does nothing. The measured rows are checked against the cycles stage's own
//! statistics and the sample's ground truth. The simulated side must be there: the test
//! sample's budget (src/synth/writer.rs) is the smallest that gives valid motion, so every
//! compared trial has at least one complete simulated cycle after the start-up, with finite
//! metrics (cycle time, push share, lever range and shape) within physical bounds.

use crate::util::{pipeline, sample_project, text};
use propel::config::Config;
use propel::stages::StageCtx;
use propel::stages::outputs::{cycles, validate};
use propel::tables::Table;
use propel::validation::LEVER_LENGTH_META;

fn value(t: &Table, metric: &str, col: &str) -> f64 {
    let i = t.texts("metric").unwrap().iter().position(|m| m == metric).unwrap_or_else(|| panic!("no row {metric}"));
    t.floats(col).unwrap()[i]
}

#[test]
fn validate_stage_on_a_generated_sample() {
    let dir = sample_project("validate_stage");
    let o = pipeline(&dir, &["run", "--stage", "validate"]);
    assert!(o.status.success(), "{}", text(&o));
    let first = text(&o);
    let cfg = Config::load(&dir.join("pipeline.toml")).unwrap();
    for s in &cfg.subjects {
        let ctx = StageCtx::new(&cfg, s);
        for f in [
            validate::table(&ctx),
            validate::table_csv(&ctx),
            validate::table_md(&ctx),
            validate::curves(&ctx),
            validate::summary(&ctx),
        ] {
            assert!(f.exists(), "{}: {}\n{}", s.id, f.display(), text(&o));
        }
        let t = Table::read_parquet(&validate::table(&ctx)).unwrap();
        let stats = Table::read_parquet(&cycles::stats(&ctx)).unwrap();
        let all = stats.texts("trial").unwrap().iter().position(|x| x == "all").unwrap();
        let stat = |c: &str| stats.floats(c).unwrap()[all];
        // The measured cycles are the cycles stage's: same count, same mean cycle time and push %.
        assert_eq!(value(&t, "cycles_found", "measured"), stat("n_cycles"));
        assert!((value(&t, "cycle_time_s", "measured") - stat("mean_cycle_time_s")).abs() < 1e-12);
        assert!((value(&t, "push_percent", "measured") - stat("mean_push_percent")).abs() < 1e-9);
        // The sample's lever sweeps about −16° .. +16°.
        let truth: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join(format!("raw/{}/propulsion.truth.json", s.id))).unwrap())
                .unwrap();
        let period = truth["mean_period_s"].as_f64().unwrap();
        assert!((value(&t, "cycle_time_s", "measured") / period - 1.0).abs() < 0.02, "{}", s.id);
        assert!((value(&t, "lever_angle_range", "measured").to_degrees() - 32.0).abs() < 4.0);
        assert!(value(&t, "q_range.elbow_flex_r", "measured") > 0.0);
        assert!(value(&t, "tau_max.elbow_flex_r", "measured").is_finite());
        // The simulated side is consistent with its cycle count.
        let n = value(&t, "cycles_found", "simulated");
        let j: serde_json::Value = serde_json::from_slice(&std::fs::read(validate::summary(&ctx)).unwrap()).unwrap();
        assert_eq!(j["cycles_found"]["simulated"].as_f64().unwrap(), n);
        assert_eq!(j["lever_length_source"], LEVER_LENGTH_META);
        assert!((j["lever_length_m"].as_f64().unwrap() - s.handle_distance_m).abs() < 1e-12);
        // A simulated cycle after the start-up, and its metrics finite: a cycle shorter than the
        // replay after the 0.5 s start-up, a push inside the cycle, a lever that moves.
        assert!(n >= 1.0, "{}: {n} simulated cycles", s.id);
        let replay = cfg.optimize.replay_s;
        let ct = value(&t, "cycle_time_s", "simulated");
        assert!(ct > 0.1 && ct < replay - cfg.validate.skip_initial_s, "{}: simulated cycle {ct} s", s.id);
        let push = value(&t, "push_percent", "simulated");
        assert!(push > 0.0 && push < 100.0, "{}: push {push} %", s.id);
        let range = value(&t, "lever_angle_range", "simulated");
        assert!(range.is_finite() && range > 0.0, "{}: lever range {range}", s.id);
        let r = value(&t, "lever_shape_correlation", "difference");
        assert!(r.is_finite() && r.abs() <= 1.0, "{}: r {r}", s.id);
        assert!(value(&t, "lever_shape_rmse_rad", "difference").is_finite(), "{}", s.id);
        assert_eq!(j["cycle_time_s"]["simulated"].as_f64(), Some(ct), "{}", s.id);
        let md = std::fs::read_to_string(validate::table_md(&ctx)).unwrap();
        assert!(md.contains("| lever_angle_range | ° |"), "{md}");
        eprintln!("{}: simulated cycles {n}\n{md}", s.id);
    }
    // The group tables (the CLI builds them after a run that includes envelopes, which validate
    // has upstream); a later envelopes run finds them fresh.
    assert!(first.contains("validation with"), "{first}");
    let o = pipeline(&dir, &["run", "--stage", "envelopes"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("group    group        fresh"), "{}", text(&o));
    let g = Table::read_parquet(&dir.join("derived/group/validation.parquet")).unwrap();
    let i = g.texts("metric").unwrap().iter().position(|m| m == "cycle_time_s").unwrap();
    assert_eq!(g.floats("n_subjects").unwrap().len(), g.n_rows());
    assert!(g.floats("mean_measured").unwrap()[i] > 0.0);
    assert!(dir.join("derived/group/validation.md").exists());
    // Nothing to redo.
    let o = pipeline(&dir, &["run", "--stage", "validate"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = pipeline(&dir, &["status"]);
    let st = text(&o);
    let lines: Vec<&str> = st.lines().filter(|l| l.trim_start().starts_with("validate ")).collect();
    assert_eq!(lines.len(), cfg.subjects.len(), "{st}");
    assert!(lines.iter().all(|l| l.trim_end().ends_with("fresh")), "{st}");
}
