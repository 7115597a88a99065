//! `tune` (also `pipeline tune --subject ID`): virtual wheelchair fitting ([`crate::optim::tune`]).
//! For every chair setting
//! of the `[tune]` grid (lever length × gear ratio × pivot position: the cartesian product of the
//! lists; an empty list keeps the subject's value) the controller is re-optimised for that chair
//! (the subject's own chair is added unless `include_current = false`), and the settings are
//! compared by the optimizer's criterion (energy per distance, J/m, by
//! default) and the other costs; the setting with the lowest criterion among those that propel
//! the chair through the required cycles is recommended.
//!
//! Each setting's search is warm-started from its neighbour, the subject's own chair: the GA's
//! initial population holds the optimize stage's best parameters (derived/<s>/optimize/best.json)
//! and the hand-tuned set built for the new chair, the rest spread around the first by
//! `init_spread`. The genes, objective, limits, horizon and GA settings are the `[optimize]` ones,
//! with `generations` from `[tune]`. Settings run in parallel (rayon), each with the seed
//! `seed + index`, so the sweep is reproducible whatever the thread count.
//!
//! Outputs in derived/<s>/tune/: `settings.parquet` + `.csv` + `.md` (one row per setting:
//! `setting, lever_length_m, gear_ratio, pivot_dx_m, pivot_dy_m, criterion, fitness, valid,
//! distance_m, work_abs_j, work_positive_j, torque_squared, cycles, lever_min_rad, lever_max_rad,
//! evaluations, recommended`), `convergence.parquet` + `.csv` (the optimize stage's columns with a
//! `setting` column) and `recommendation.json` (the recommended setting, its criterion and the
//! change against the subject's current lever length when that is in the grid).

use super::outputs::optimize;
use super::outputs::tune::*;
use super::problem::{problem_config, problem_inputs, scenario_named, subject_setup};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::optim::Search;
use crate::optim::setup::convergence_table;
use crate::optim::tune::{is_current, recommend, settings_table, sweep};
use serde_json::json;

pub struct TuneStage;

const VERSION: u32 = 2;

impl Stage for TuneStage {
    fn name(&self) -> &'static str {
        STAGE
    }

    fn version(&self) -> u32 {
        VERSION
    }

    fn upstream(&self) -> &'static [&'static str] {
        &[optimize::STAGE]
    }

    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        ctx.cfg.tune.validate()?;
        let sc = scenario_named(ctx.cfg, &ctx.cfg.tune.scenario, "tune.scenario")?;
        let sc = std::slice::from_ref(&sc);
        let mut inputs = problem_inputs(ctx, sc);
        inputs.insert(1, optimize::best(ctx, &sc[0].name));
        let mut config = problem_config(ctx, sc);
        config["tune"] = json!(ctx.cfg.tune);
        Ok(Plan { inputs, config })
    }

    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let sc = scenario_named(ctx.cfg, &ctx.cfg.tune.scenario, "tune.scenario")?;
        let bp = inputs.path(optimize::best(ctx, &sc.name))?;
        let best_text = std::fs::read_to_string(&bp).map_err(|e| StageError::io(&bp, e))?;
        let best: serde_json::Value = serde_json::from_str(&best_text).map_err(|e| StageError::encode(&bp, e))?;
        let neighbour: Vec<f64> =
            serde_json::from_value(best["unit"].clone()).map_err(|e| StageError::encode(&bp, format!("unit: {e}")))?;
        let (base, limits, _) = subject_setup(ctx, inputs, &sc)?;
        let limits: Vec<[f64; 2]> = limits.iter().map(|l| [l.min_nm, l.max_nm]).collect();
        let results = sweep(&ctx.cfg.tune, &sc.optimize, &base, &limits, &neighbour)?;
        let penalty = sc.optimize.objective.penalty;
        let rec = recommend(&results, penalty);
        let table = settings_table(&results, rec, penalty);
        out.write_table(settings(ctx), &table)?;
        out.write_bytes(settings_csv(ctx), table.to_csv().as_bytes())?;
        out.write_bytes(settings_md(ctx), table.to_markdown(4).as_bytes())?;
        let labels: Vec<String> = (0..results.len()).map(|i| format!("setting{i}")).collect();
        let searches: Vec<(&str, &str, &Search)> = labels
            .iter()
            .map(String::as_str)
            .zip(results.iter().map(|r| &r.search))
            .map(|(l, s)| (l, "warm", s))
            .collect();
        let conv = convergence_table(&searches);
        out.write_table(convergence(ctx), &conv)?;
        out.write_bytes(convergence_csv(ctx), conv.to_csv().as_bytes())?;
        let current = results.iter().position(|r| is_current(&r.setting, &base.plant));
        let rec_json = match rec {
            Some(i) => {
                let r = &results[i];
                let vs = current.map(|c| {
                    let cur = results[c].search.best_f;
                    json!({"setting": c, "criterion": cur, "change_percent": 100.0 * (r.search.best_f - cur) / cur})
                });
                json!({
                    "subject": ctx.subject.id,
                    "recommended": i,
                    "setting": r.setting,
                    "criterion": r.search.best_f,
                    "cost": sc.optimize.objective.cost,
                    "scenario": sc.name,
                    "against_current": vs,
                    "rule": "lowest criterion among settings that propel the chair through the required cycles",
                    "seed": ctx.cfg.tune.seed,
                })
            }
            None => json!({
                "subject": ctx.subject.id,
                "recommended": null,
                "reason": "no setting propelled the chair through the required cycles",
                "seed": ctx.cfg.tune.seed,
            }),
        };
        out.write_json(recommendation(ctx), &rec_json)?;
        Ok(match rec {
            Some(i) => format!(
                "{} settings; recommended lever {:.3} m, G {:.2}: I = {:.1}",
                results.len(),
                results[i].setting.lever_length_m,
                results[i].setting.gear_ratio,
                results[i].search.best_f
            ),
            None => format!("{} settings; none propels the chair", results.len()),
        })
    }
}
