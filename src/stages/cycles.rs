//! `cycles`: push/recovery cycles and cycle statistics of every propulsion trial, by
//! [`crate::cycles::trial`] (the lever, SmartWheel or marker-only rule of the trial's interface).
//!
//! Inputs: the preprocess output of every trial of kind `propulsion`
//! (derived/<subject>/preprocess/<trial>.parquet), of which only the channels the rules use are read.
//!
//! Outputs in derived/<subject>/cycles/:
//! * `<trial>.cycles.parquet` + `.csv`: one row per kept cycle ([`crate::cycles::stats`]):
//!   `index, push_onset_s, recovery_onset_s, end_s, cycle_time_s, push_time_s, push_percent,
//!   recovery_time_s, recovery_percent, push_angle_rad` (lever: lever excursion; SmartWheel: wheel
//!   angle travelled; markers only: NaN), `peak_/mean_tangential_force_n, peak_/mean_total_force_n,
//!   peak_/mean_moment_nm` (during the push; lever moment = sensor Mz about the sensor origin,
//!   SmartWheel = propulsive Mz about the hub; NaN without kinetics), `cadence_cpm` (60 / cycle time).
//! * `<trial>.curves.parquet`: the rule's signals time-normalised per cycle (`cycle`, `percent`
//!   0..100 on `curve_points` points, one column per signal with its unit).
//! * `stats.parquet` + `.csv`: per trial and over all the subject's propulsion trials (`trial =
//!   "all"`): cycle counts, drop counts, `mean_<metric>` and `sd_<metric>` (sample SD).

use super::outputs::{cycles::*, preprocess};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError, TrialContext};
use crate::cycles::stats::CycleStats;
use crate::cycles::trial::{channels_used, subject_stats, trial_cycles, trial_table};
use crate::types::Side;
use serde_json::json;

pub struct CyclesStage;

impl Stage for CyclesStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[preprocess::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let inputs = ctx.subject.propulsion_trials().map(|t| preprocess::series(ctx, &t.name)).collect();
        let trials: Vec<serde_json::Value> = ctx
            .subject
            .propulsion_trials()
            .map(|t| json!({"name": t.name, "interface": t.interface, "force_side": t.force_side}))
            .collect();
        Ok(Plan { inputs, config: json!({"cycles": ctx.cfg.cycles, "trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let sid = &ctx.subject.id;
        let cfg = &ctx.cfg.cycles;
        cfg.validate()?;
        let mut done = Vec::new();
        for t in ctx.subject.propulsion_trials() {
            let path = inputs.path(preprocess::series(ctx, &t.name))?;
            let side = t.force_side.unwrap_or(Side::Right);
            let ts = crate::parquet_io::read_channels(&path, &channels_used(side, cfg))?;
            let tc = trial_cycles(&ts, &t.name, t.interface, side, cfg)
                .map_err(|e| StageError::content(&path, e.to_string()))
                .in_trial(&t.name)?;
            let table = trial_table(sid, &tc)?;
            out.write_table(cycles(ctx, &t.name), &table)?;
            out.write_bytes(cycles_csv(ctx, &t.name), table.to_csv().as_bytes())?;
            let mut c = tc.curves.clone();
            c.meta.insert("subject".into(), sid.clone());
            c.meta.insert("trial".into(), t.name.clone());
            out.write_table(curves(ctx, &t.name), &c)?;
            done.push(tc);
        }
        let st = subject_stats(sid, &done)?;
        out.write_table(stats(ctx), &st)?;
        out.write_bytes(stats_csv(ctx), st.to_csv().as_bytes())?;
        let n: usize = done.iter().map(|t| t.cycles.len()).sum();
        let dropped: usize = done.iter().map(|t| t.dropped_edge + t.dropped_gap).sum();
        let mean = |f: fn(&CycleStats) -> f64| {
            let v: Vec<f64> = done.iter().flat_map(|t| t.cycles.iter().map(f)).collect();
            crate::tables::mean_sd(&v).0
        };
        Ok(format!(
            "{} trials, {n} cycles ({dropped} dropped), cycle {:.3} s, push {:.1} %",
            done.len(),
            mean(|c| c.cycle_time_s),
            mean(|c| c.push_percent)
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::outputs::{envelopes, id};
    use crate::stages::runner::{freshness, run_one};
    use crate::stages::{Action, Freshness, RunOptions, envelopes::EnvelopesStage, run_group, run_subject};

    /// The cycles and envelopes stages driven one at a time on a small generated sample; the truth
    /// torques stand in for the id output. Then the group tables and their caching.
    #[test]
    fn stages_run_and_cache_on_a_small_sample() {
        let dir = std::env::temp_dir().join(format!("propel-cycles-stage-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        crate::synth::write_sample(&dir, &crate::synth::SampleOptions::small()).unwrap();
        let cfg = crate::config::Config::load(&dir.join("pipeline.toml")).unwrap();
        for s in &cfg.subjects {
            let opts = RunOptions { stages: vec!["preprocess".into()], force: false };
            let o = run_subject(&cfg, s, &opts, &|_| {});
            assert!(o.iter().all(|x| matches!(x.action, Action::Ran(_))), "{o:?}");
            let ctx = StageCtx::new(&cfg, s);
            let a = run_one(&CyclesStage, &ctx, false);
            let Action::Ran(summary) = &a else { panic!("{a:?}") };
            eprintln!("{}: {summary}", s.id);
            assert!(summary.contains("1 trials") && !summary.contains(" 0 cycles"), "{summary}");
            assert_eq!(freshness(&CyclesStage, &ctx), Freshness::Fresh);
            for f in [
                cycles(&ctx, "propulsion"),
                cycles_csv(&ctx, "propulsion"),
                curves(&ctx, "propulsion"),
                stats(&ctx),
                stats_csv(&ctx),
            ] {
                assert!(f.exists(), "{}", f.display());
            }
            // Envelopes: without an id output the stage cannot run; with it, it runs and is fresh.
            assert!(matches!(run_one(&EnvelopesStage, &ctx, false), Action::Failed(_)));
            let idp = id::torques(&ctx, "propulsion");
            std::fs::create_dir_all(idp.parent().unwrap()).unwrap();
            std::fs::copy(dir.join(format!("raw/{}/propulsion.truth.parquet", s.id)), &idp).unwrap();
            let a = run_one(&EnvelopesStage, &ctx, false);
            assert!(matches!(&a, Action::Ran(x) if x.starts_with("14 joints")), "{a:?}");
            assert_eq!(freshness(&EnvelopesStage, &ctx), Freshness::Fresh);
            let md = std::fs::read_to_string(envelopes::summary_md(&ctx)).unwrap();
            assert!(md.contains("| elbow_flex_r |"), "{md}");
            // A config change makes cycles stale.
            let mut cfg2 = cfg.clone();
            cfg2.cycles.lever.min_force_n = 20.0;
            let ctx2 = StageCtx::new(&cfg2, s);
            let f = freshness(&CyclesStage, &ctx2);
            assert!(matches!(&f, Freshness::Stale(w) if w.iter().any(|x| x.contains("lever.min_force_n"))), "{f:?}");
        }
        let opts = RunOptions { stages: vec!["group".into()], force: false };
        let g = run_group(&cfg, &opts, true);
        let Some(Action::Ran(summary)) = g.first().map(|o| &o.action) else { panic!("{g:?}") };
        assert!(summary.contains("group of 2") && summary.contains("table1 with 14 joints"), "{summary}");
        let g = run_group(&cfg, &opts, true);
        assert_eq!(g.first().map(|o| &o.action), Some(&Action::Skipped), "{g:?}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
