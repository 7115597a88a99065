//! `validate`: per subject, the simulated motion (the optimizer's best controller replayed from
//! the start posture) against the measured one, by [`crate::validation`].
//!
//! Inputs, per subject:
//! * simulated: derived/<s>/optimize/best_motion.parquet, the trajectory of
//!   [`crate::sim::run::simulate`] (`lever_angle_r/_l` rad, `clutch_torque_r/_l` N·m at the lever,
//!   `q.<joint>` rad, `tau.<joint>` N·m, ...). The lever length is its metadata key
//!   [`crate::validation::LEVER_LENGTH_META`] (m), else the subject's `handle_distance_m`.
//! * measured, per propulsion trial with a lever interface: the cycles stage's
//!   `<trial>.cycles.parquet` (`push_onset_s`, `recovery_onset_s`, `end_s`) and
//!   `<trial>.curves.parquet` (`cycle`, `percent`, `lever_angle_rad`), the preprocess output's
//!   `lever_angle` (rad), the ik output's `q.<joint>` (rad; trials with markers) and the envelopes
//!   summary (`joint, mean_tau_min_nm, sd_tau_min_nm, mean_tau_max_nm, sd_tau_max_nm`). Measured
//!   cycles of several lever trials are pooled. Without a complete simulated cycle the stage still
//!   succeeds: the simulated values are NaN and `cycles_found` is 0.
//!
//! Outputs in derived/<s>/validate/: `validation.parquet` + `.csv` + `.md` (angles in degrees in
//! the Markdown only, labelled), `curves.parquet` (`percent`, `measured_mean_rad`,
//! `measured_sd_rad`, `simulated_mean_rad`, `simulated_sd_rad`: the mean lever-angle curves) and
//! `summary.json` (the key numbers, SI, NaN as null: cycle counts and drops, cycle time, push %,
//! lever angle min/max/range and its extremes over all cycles, the shape metrics, the lever
//! length and its source, the joints whose simulated torque range leaves the envelope).

use super::outputs::{cycles, envelopes, ik, optimize, preprocess, validate::*};
use super::problem::scenario_named;
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError, TrialContext};
use crate::config::Trial;
use crate::tables::Table;
use crate::types::Side;
use crate::validation::{
    Motion, Row, Signal, comparison_rows, curves_from_table, curves_table, envelope_stats, lever_length, measure,
    prefixed, simulated_motion, validation_markdown, validation_table, windows_from_table,
};
use serde_json::json;

pub struct ValidateStage;

/// Reads the measured motion of one lever trial: its cycles, lever angle, curves and (when the
/// trial has markers) its ik joint angles.
fn measured_trial(ctx: &StageCtx, inputs: &Inputs, t: &Trial, n_points: usize) -> Result<Motion, StageError> {
    let cp = inputs.path(cycles::cycles(ctx, &t.name))?;
    let ct = Table::read_parquet(&cp)?;
    let windows = windows_from_table(&ct).map_err(|e| StageError::content(&cp, e.to_string()))?;
    let pp = inputs.path(preprocess::series(ctx, &t.name))?;
    let pre = crate::parquet_io::read_channels(&pp, &["lever_angle"])?;
    let angle = pre.scalar("lever_angle").ok_or_else(|| StageError::content(&pp, "no lever_angle channel"))?;
    let lever = Signal { values: angle, rate_hz: pre.rate_hz, start_s: pre.start_s };
    let curves = curves_from_table(&Table::read_parquet(&inputs.path(cycles::curves(ctx, &t.name))?)?, &ct, n_points);
    let q = if t.markers.is_some() {
        let ip = inputs.path(ik::angles(ctx, &t.name))?;
        let h = crate::parquet_io::read_header(&ip)?;
        let names: Vec<String> =
            h.channels.iter().filter(|c| c.name.starts_with("q.")).map(|c| c.name.clone()).collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        Some(crate::parquet_io::read_channels(&ip, &refs)?)
    } else {
        None
    };
    let angles = q.as_ref().map(|q| prefixed(q, "q.")).unwrap_or_default();
    Ok(measure(&windows, lever, curves, &angles, &[], n_points))
}

impl Stage for ValidateStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        2
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[optimize::STAGE, cycles::STAGE, envelopes::STAGE, ik::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let scenario = scenario_named(ctx.cfg, &ctx.cfg.validate.scenario, "validate.scenario")?.name;
        let mut inputs = vec![optimize::best_motion(ctx, &scenario), envelopes::summary(ctx)];
        let mut trials = Vec::new();
        for t in ctx.subject.lever_trials() {
            inputs.push(cycles::cycles(ctx, &t.name));
            inputs.push(cycles::curves(ctx, &t.name));
            inputs.push(preprocess::series(ctx, &t.name));
            if t.markers.is_some() {
                inputs.push(ik::angles(ctx, &t.name));
            }
            trials.push(json!({"name": t.name, "force_side": t.force_side, "markers": t.markers.is_some()}));
        }
        let cfg = ctx.cfg;
        Ok(Plan {
            inputs,
            config: json!({
                "validate": cfg.validate,
                "curve_points": cfg.validate.points(cfg.cycles.curve_points),
                "lever_rule": cfg.cycles.lever,
                "handle_distance_m": ctx.subject.handle_distance_m,
                "trials": trials,
            }),
        })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = ctx.cfg;
        let vc = &cfg.validate;
        vc.validate()?;
        let sid = &ctx.subject.id;
        let n_points = vc.points(cfg.cycles.curve_points);
        let trials: Vec<&Trial> = ctx.subject.lever_trials().collect();
        let side = trials.first().and_then(|t| t.force_side).unwrap_or(Side::Right);
        let mut measured = Motion::default();
        for t in &trials {
            measured.append(measured_trial(ctx, inputs, t, n_points).in_trial(&t.name)?);
        }
        let env = envelope_stats(&Table::read_parquet(&inputs.path(envelopes::summary(ctx))?)?);
        let scenario = scenario_named(cfg, &vc.scenario, "validate.scenario")?;
        let bp = inputs.path(optimize::best_motion(ctx, &scenario.name))?;
        let bad = |e: crate::validation::ValidationError| StageError::content(&bp, e.to_string());
        let ts = crate::parquet_io::read_timeseries(&bp)?;
        let (len_m, len_src) = lever_length(&ts, ctx.subject.handle_distance_m).map_err(bad)?;
        let (simulated, sc) =
            simulated_motion(&ts, side, len_m, &cfg.cycles.lever, vc.skip_initial_s, n_points).map_err(bad)?;
        let rows = comparison_rows(&measured, &simulated, &env, vc.envelope_sd_factor, n_points);
        let title = format!("{sid}: simulated vs measured motion");
        let mut table = validation_table(&title, &rows)?;
        table.meta.insert("subject".into(), sid.clone());
        table.meta.insert("lever_length_m".into(), format!("{len_m:?}"));
        let mut notes = vec![format!(
            "Simulated: {} (lever length {len_m} m from {len_src}, {} side); {} complete cycles after the first \
             {} s ({} pushes found, {} start-up cycles and {} incomplete ones dropped). Measured: {} cycles of {} \
             lever trials.",
            bp.strip_prefix(&cfg.root).unwrap_or(&bp).display(),
            side.name(),
            sc.windows.len(),
            vc.skip_initial_s,
            sc.found,
            sc.dropped_startup,
            sc.dropped_edge,
            measured.windows.len(),
            trials.len()
        )];
        if sc.windows.is_empty() {
            notes
                .push("No complete simulated cycle was found: the simulated values are NaN (cycles_found = 0).".into());
        }
        out.write_table(self::table(ctx), &table)?;
        out.write_bytes(table_csv(ctx), table.to_csv().as_bytes())?;
        out.write_bytes(table_md(ctx), validation_markdown(&title, &table, &notes).as_bytes())?;
        let mut mean_curves =
            curves_table(&format!("{sid}: mean lever-angle curves"), &measured, &simulated, n_points)?;
        mean_curves.meta.insert("subject".into(), sid.clone());
        out.write_table(curves(ctx), &mean_curves)?;
        let get = |m: &str| rows.iter().find(|r| r.metric == m);
        let pair = |m: &str| {
            get(m).map_or(json!(null), |r| {
                json!({"measured": r.measured, "measured_sd": r.measured_sd, "simulated": r.simulated,
                       "simulated_sd": r.simulated_sd, "difference": r.difference})
            })
        };
        let value = |m: &str| get(m).map_or(f64::NAN, |r| r.difference);
        let ranges: Vec<&Row> = rows.iter().filter(|r| r.metric.starts_with("tau_range.")).collect();
        let outside: Vec<&str> = ranges
            .iter()
            .filter(|r| r.within == Some(false))
            .filter_map(|r| r.metric.strip_prefix("tau_range."))
            .collect();
        let extremes = |m: &Motion| {
            let ok = || m.lever_range.iter().filter(|(a, b)| a.is_finite() && b.is_finite());
            let lo = ok().map(|p| p.0).fold(f64::NAN, f64::min);
            let hi = ok().map(|p| p.1).fold(f64::NAN, f64::max);
            json!([lo, hi])
        };
        let mean_wheel = crate::optim::setup::mean_wheel_rate(&ts);
        let target = scenario.optimize.objective.target_wheel_rate_rad_s;
        let summary = json!({
            "subject": sid,
            "scenario": scenario.name,
            "mean_wheel_rate_rad_s": {"simulated": mean_wheel, "target": if target > 0.0 { json!(target) } else { json!(null) }},
            "lever_side": side.name(),
            "lever_length_m": len_m,
            "lever_length_source": len_src,
            "skip_initial_s": vc.skip_initial_s,
            "curve_points": n_points,
            "cycles_found": {"measured": measured.windows.len(), "simulated": sc.windows.len()},
            "simulated_pushes_found": sc.found,
            "simulated_dropped_startup": sc.dropped_startup,
            "simulated_dropped_incomplete": sc.dropped_edge,
            "cycle_time_s": pair("cycle_time_s"),
            "push_percent": pair("push_percent"),
            "lever_angle_min_rad": pair("lever_angle_min"),
            "lever_angle_max_rad": pair("lever_angle_max"),
            "lever_angle_range_rad": pair("lever_angle_range"),
            "lever_angle_extremes_rad": {"measured": extremes(&measured), "simulated": extremes(&simulated)},
            "lever_shape": {
                "rmse_rad": value("lever_shape_rmse_rad"),
                "rmse_centred_rad": value("lever_shape_rmse_centred_rad"),
                "correlation": value("lever_shape_correlation"),
            },
            "torque_within_envelope": {
                "sd_factor": vc.envelope_sd_factor,
                "joints_judged": ranges.iter().filter(|r| r.within.is_some()).count(),
                "joints_within": ranges.iter().filter(|r| r.within == Some(true)).count(),
                "outside": outside,
            },
        });
        out.write_json(self::summary(ctx), &summary)?;
        let deg =
            |m: &str| get(m).map_or((f64::NAN, f64::NAN), |r| (r.measured.to_degrees(), r.simulated.to_degrees()));
        let (rm, rs) = deg("lever_angle_range");
        let ct = get("cycle_time_s").map_or((f64::NAN, f64::NAN), |r| (r.measured, r.simulated));
        Ok(format!(
            "{} measured / {} simulated cycles; lever range {rm:.1}° / {rs:.1}°, cycle {:.3} / {:.3} s, shape r {:.3}",
            measured.windows.len(),
            sc.windows.len(),
            ct.0,
            ct.1,
            value("lever_shape_correlation")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validation::LEVER_LENGTH_META;

    /// The stage through the runner's own execute/evaluate on a small generated sample (the
    /// truth joint angles and torques stand in for the ik and id outputs; the hand-tuned
    /// controller's motion for the optimizer's): it runs, is fresh afterwards, writes its files,
    /// and with a motionless "best motion" still succeeds with cycles_found = 0. The group then
    /// writes its validation table.
    #[test]
    fn stage_runs_on_a_small_sample() {
        use crate::stages::runner::{freshness, run_one};
        use crate::stages::{Action, Freshness, RunOptions, run_group, run_subject};
        use crate::validation::tests_support::hand_tuned_motion;
        let dir = std::env::temp_dir().join(format!("propel-validate-stage-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        crate::synth::write_sample(&dir, &crate::synth::SampleOptions::small()).unwrap();
        let cfg = crate::config::Config::load(&dir.join("pipeline.toml")).unwrap();
        for (k, s) in cfg.subjects.iter().enumerate() {
            let opts = RunOptions { stages: vec!["preprocess".into()], force: false };
            let o = run_subject(&cfg, s, &opts, &|_| {});
            assert!(o.iter().all(|x| matches!(x.action, Action::Ran(_))), "{o:?}");
            let ctx = StageCtx::new(&cfg, s);
            let truth = dir.join(format!("raw/{}/propulsion.truth.parquet", s.id));
            for p in [crate::stages::outputs::id::torques(&ctx, "propulsion"), ik::angles(&ctx, "propulsion")] {
                std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                std::fs::copy(&truth, &p).unwrap();
            }
            for st in [&crate::stages::cycles::CyclesStage as &dyn Stage, &crate::stages::envelopes::EnvelopesStage] {
                let a = run_one(st, &ctx, false);
                assert!(matches!(a, Action::Ran(_)), "{}: {a:?}", st.name());
            }
            // Without a best motion the stage cannot run.
            assert!(matches!(run_one(&ValidateStage, &ctx, false), Action::Failed(_)));
            let bp = optimize::best_motion(&ctx, "measured");
            std::fs::create_dir_all(bp.parent().unwrap()).unwrap();
            let ts = if k == 0 {
                hand_tuned_motion(s.height_m, s.mass_kg, s.handle_distance_m, 3.0)
            } else {
                // A motion without any push.
                let mut ts = hand_tuned_motion(s.height_m, s.mass_kg, s.handle_distance_m, 0.3);
                ts.meta.clear();
                ts
            };
            crate::parquet_io::write_timeseries(&ts, &bp).unwrap();
            let a = run_one(&ValidateStage, &ctx, false);
            let Action::Ran(summary) = &a else { panic!("{a:?}") };
            eprintln!("{}: {summary}", s.id);
            assert_eq!(freshness(&ValidateStage, &ctx), Freshness::Fresh);
            for f in [table(&ctx), table_csv(&ctx), table_md(&ctx), curves(&ctx), self::summary(&ctx)] {
                assert!(f.exists(), "{}", f.display());
            }
            let j: serde_json::Value = serde_json::from_slice(&std::fs::read(self::summary(&ctx)).unwrap()).unwrap();
            let t = Table::read_parquet(&table(&ctx)).unwrap();
            let get = |m: &str, c: &str| {
                let i = t.texts("metric").unwrap().iter().position(|x| x == m).unwrap();
                t.floats(c).unwrap()[i]
            };
            let md = std::fs::read_to_string(table_md(&ctx)).unwrap();
            eprintln!("{md}\n{j:#}");
            assert!(get("cycles_found", "measured") >= 2.0);
            // The sample's measured sweep: about −16° .. +16°, cycle ≈ 0.9 s.
            assert!((get("lever_angle_range", "measured").to_degrees() - 32.0).abs() < 4.0);
            assert!((get("cycle_time_s", "measured") - 0.9).abs() < 0.2);
            assert!(get("q_range.elbow_flex_r", "measured") > 0.0);
            assert!(get("tau_max.elbow_flex_r", "measured").is_finite());
            if k == 0 {
                assert!(get("cycles_found", "simulated") >= 1.0, "{md}");
                assert!(get("lever_shape_correlation", "difference").is_finite());
                assert_eq!(j["lever_length_source"], LEVER_LENGTH_META);
                assert!(j["torque_within_envelope"]["joints_judged"].as_u64().unwrap() > 0);
            } else {
                assert_eq!(get("cycles_found", "simulated"), 0.0);
                assert!(get("cycle_time_s", "simulated").is_nan());
                assert!(md.contains("No complete simulated cycle"), "{md}");
                assert_eq!(j["cycles_found"]["simulated"], 0);
                assert!(j["cycle_time_s"]["simulated"].is_null());
                assert_eq!(j["lever_length_source"], "subject.handle_distance_m");
            }
            // A config change makes it stale.
            let mut cfg2 = cfg.clone();
            cfg2.validate.skip_initial_s = 1.0;
            let ctx2 = StageCtx::new(&cfg2, s);
            let f = freshness(&ValidateStage, &ctx2);
            assert!(matches!(&f, Freshness::Stale(w) if w.iter().any(|x| x.contains("skip_initial_s"))), "{f:?}");
        }
        let opts = RunOptions { stages: vec!["group".into()], force: false };
        let g = run_group(&cfg, &opts, true);
        let Some(Action::Ran(gs)) = g.first().map(|o| &o.action) else { panic!("{g:?}") };
        assert!(gs.contains("validation with"), "{gs}");
        let gd = crate::stages::outputs::group::dir(&cfg);
        for e in ["parquet", "csv", "md"] {
            assert!(gd.join(format!("validation.{e}")).exists(), "{e}");
        }
        let gt = Table::read_parquet(&gd.join("validation.parquet")).unwrap();
        let i = gt.texts("metric").unwrap().iter().position(|x| x == "cycles_found").unwrap();
        assert_eq!(gt.floats("n_subjects").unwrap()[i], 2.0);
        let g = run_group(&cfg, &opts, true);
        assert_eq!(g.first().map(|o| &o.action), Some(&Action::Skipped), "{g:?}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
