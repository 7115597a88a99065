//! `tune` (also `pipeline tune --subject ID`): virtual wheelchair fitting
//! ([`crate::optim::tune`]). Every chair setting of the `[tune]` grid (lever length × gear ratio ×
//! pivot position × seat height; the subject's own chair always among them) is re-optimised
//! `replicates` times per start kind with the same budget, under the `[tune] scenario` (default
//! `measured`: its plant, objective, torque limits, horizon and genes), and compared with the
//! current chair: a setting is recommended only when its interval against the current chair lies
//! below zero; otherwise the output says that no setting is better at this budget.
//!
//! The budget (settings × replicates × starts × evaluations per search) is printed when the stage
//! starts and recorded in recommendation.json.
//!
//! Outputs in derived/<s>/tune/:
//! * `settings.parquet` + `.csv` + `.md`: one row per setting: `setting`, the five dimensions
//!   (`lever_length_m, gear_ratio, pivot_dx_m, pivot_dy_m, seat_dy_m`), `current`, `replicates`,
//!   `valid_replicates`, `valid`, `objective_{mean,sd,best}` and `criterion_{mean,sd,best}` over
//!   the replicates, `objective_diff{,_lo,_hi}` and `criterion_diff{,_lo,_hi}` (this setting minus
//!   the current chair, Welch interval at the adjusted level), `positive_work_j_per_m,
//!   torque_squared_per_m, peak_torque_ratio, cycle_time_s, push_fraction, lever_range_rad,
//!   mean_wheel_rate_rad_s, distance_m` (means over replicates), `evaluations`, `recommended`;
//! * `runs.parquet` + `.csv`: one row per search (setting, replicate, start, seed, evaluations,
//!   objective, criterion, ...);
//! * `convergence.parquet` + `.csv`: the optimize stage's columns, `algorithm` = `setting<i>`,
//!   `start` = `<start>.r<replicate>`;
//! * `recommendation.json`: the verdict (`better`, `no_better`, `current_invalid`, `none_valid`)
//!   and its sentence, the recommended setting (or null), the best and current settings with
//!   their spreads, the differences with their intervals, the levels, the budget and the seed.

use super::outputs::tune::*;
use super::problem::{problem_config, problem_inputs, scenario_named, subject_setup};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::optim::Search;
use crate::optim::setup::convergence_table;
use crate::optim::tune::{Verdict, apply, runs_table, settings_table, sweep};
use serde_json::json;

pub struct TuneStage;

const VERSION: u32 = 3;

impl Stage for TuneStage {
    fn name(&self) -> &'static str {
        STAGE
    }

    fn version(&self) -> u32 {
        VERSION
    }

    fn upstream(&self) -> &'static [&'static str] {
        &[super::outputs::model::STAGE, super::outputs::envelopes::STAGE]
    }

    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        ctx.cfg.tune.validate()?;
        let sc = scenario_named(ctx.cfg, &ctx.cfg.tune.scenario, "tune.scenario")?;
        let sc = std::slice::from_ref(&sc);
        let inputs = problem_inputs(ctx, sc);
        let mut config = problem_config(ctx, sc);
        config["tune"] = json!(ctx.cfg.tune);
        Ok(Plan { inputs, config })
    }

    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let t = &ctx.cfg.tune;
        let sc = scenario_named(ctx.cfg, &t.scenario, "tune.scenario")?;
        let (base, limits, _) = subject_setup(ctx, inputs, &sc)?;
        let limits: Vec<[f64; 2]> = limits.iter().map(|l| [l.min_nm, l.max_nm]).collect();
        let (grid, _) = crate::optim::tune::settings(t, &base.plant);
        let planned = crate::optim::tune::Budget::of(t, &sc.optimize, grid.len());
        eprintln!("{}: tune ({} scenario): {}", ctx.subject.id, sc.name, planned.describe());
        let result = sweep(t, &sc.optimize, &base, &limits, &apply)?;
        let rec = result.recommend(&sc.optimize.objective, t.confidence);
        let table = settings_table(&rec);
        out.write_table(settings(ctx), &table)?;
        out.write_bytes(settings_csv(ctx), table.to_csv().as_bytes())?;
        out.write_bytes(settings_md(ctx), table.to_markdown(4).as_bytes())?;
        let runs = runs_table(&result);
        out.write_table(super::outputs::tune::runs(ctx), &runs)?;
        out.write_bytes(runs_csv(ctx), runs.to_csv().as_bytes())?;
        let labels: Vec<(String, String)> = result
            .runs
            .iter()
            .map(|r| (format!("setting{}", r.setting), format!("{}.r{}", r.start.name(), r.replicate)))
            .collect();
        let searches: Vec<(&str, &str, &Search)> =
            labels.iter().zip(&result.runs).map(|((a, b), r)| (a.as_str(), b.as_str(), &r.search)).collect();
        let conv = convergence_table(&searches);
        out.write_table(convergence(ctx), &conv)?;
        out.write_bytes(convergence_csv(ctx), conv.to_csv().as_bytes())?;

        let c = result.current;
        let best = match rec.verdict {
            Verdict::Better { setting } | Verdict::CurrentInvalid { setting } | Verdict::NoBetter { best: setting } => {
                Some(setting)
            }
            Verdict::NoneValid => None,
        };
        let spread = |i: usize| {
            let s = &rec.summaries[i];
            json!({"index": i, "setting": s.setting, "objective": s.objective, "criterion": s.criterion,
                   "valid_replicates": s.valid_replicates, "replicates": s.replicates})
        };
        let sentence = rec.verdict.sentence(&result.settings);
        let recommended = rec.verdict.recommended();
        let rec_json = json!({
            "subject": ctx.subject.id,
            "scenario": sc.name,
            "cost": sc.optimize.objective.cost,
            "ranked_by": "the optimizer's objective (the criterion I plus the scenario's speed and periodicity terms), \
                          mean over replicates",
            "verdict": rec.verdict,
            "verdict_text": sentence,
            "recommended": recommended,
            "setting": recommended.map(|i| result.settings[i]),
            "current": spread(c),
            "best": best.map(spread),
            "difference": best.filter(|&b| b != c).map(|b| json!({
                "objective": rec.summaries[b].objective_vs_current,
                "criterion": rec.summaries[b].criterion_vs_current,
            })),
            "interval": "Welch's t interval of the difference of means (unequal variances), two-sided",
            "confidence": rec.confidence,
            "adjusted_confidence": rec.adjusted_confidence,
            "comparisons": rec.comparisons,
            "budget": result.budget,
            "algorithm": t.algorithm,
            "init": t.init,
            "seed": t.seed,
        });
        out.write_json(recommendation(ctx), &rec_json)?;
        let diff = best.filter(|&b| b != c).and_then(|b| rec.summaries[b].objective_vs_current);
        Ok(match diff {
            Some(d) => format!(
                "{} settings x {} replicates ({} evaluations); {sentence}; best vs current {:+.1} [{:+.1}, {:+.1}]",
                result.settings.len(),
                t.replicates,
                result.budget.total_evaluations,
                d.diff,
                d.lo,
                d.hi
            ),
            None => format!(
                "{} settings x {} replicates ({} evaluations); {sentence}",
                result.settings.len(),
                t.replicates,
                result.budget.total_evaluations
            ),
        })
    }
}
