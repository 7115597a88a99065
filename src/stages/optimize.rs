//! `optimize`: the controller parameters that minimise energy per distance for one subject in
//! the chair (the paper's section III.C), by GA and/or CMA-ES ([`crate::optim`]).
//!
//! The problem ([`super::problem`], [`crate::optim::setup`]): the subject's model
//! (derived/<s>/model/model.urdf), the plant of [`super::problem::subject_plant`] (the subject's
//! lever length and mass, `[simulate.plant]`), joint-torque limits by `[envelopes]` (the paper's
//! ±25/±20/±10 N·m by default, or the measured envelopes), a start posture with both levers at
//! `start_lever_rad` at rest,
//! a horizon of `horizon_s` (the paper: 1.0 s) at the plant's step (1 ms), and the criterion of
//! [`crate::optim::problem`]. The search starts from the hand-tuned set
//! ([`crate::sim::run::hand_tuned`], `init = "hand_tuned"`, the GA's population spread around it
//! by `init_spread`) or uniformly at random (`init = "random"`).
//!
//! Each algorithm of `algorithms` runs with the same seed and budget (CMA-ES: the GA's number of
//! evaluations unless `[optimize.cmaes] max_evaluations` says otherwise). After every generation
//! the search is checkpointed to derived/<s>/optimize/checkpoint.<alg>.json (with a key of the
//! stage version, the config and the model): a killed run resumes there and ends with the result
//! an uninterrupted run gives. The runner removes the checkpoints once the stage is fresh
//! ([`super::Stage::resume_files`]).
//!
//! Outputs in derived/<s>/optimize/:
//! * `convergence.parquet` + `.csv`: one row per algorithm and generation (`algorithm, seed, restart,
//!   generation, evaluations, best_so_far, best, mean, worst, sigma`), fitness in the cost's unit;
//! * `best.json`: the best parameters (gene names, SI values and unit coordinates), the seed, the
//!   algorithm that found them and their evaluation over the horizon;
//! * `best.params.toml`: the same as a `pipeline simulate --params` file (plant + controller);
//! * `best_motion.parquet`: the best parameters replayed for `replay_s` (100 Hz; the channels of
//!   [`crate::sim::run::simulate`]; meta `optimize.lever_length_m`);
//! * `summary.json`: per algorithm the final I, evaluations, evaluations to reach the GA's final I;
//!   the replay's lever range (also in degrees), cycle time and distance; the seed.

use super::outputs::optimize::*;
use super::outputs::{envelopes, model};
use super::problem::{problem_config, problem_inputs, subject_setup};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::optim::genome::Genome;
use crate::optim::problem::Evaluation;
use crate::optim::setup::{Outcome, convergence_table, replay, replay_metrics, run_search, start_points};
use crate::optim::{Algorithm, Search};
use crate::sim::controller::ControllerParams;
use crate::sim::plant::PlantParams;
use crate::validation::LEVER_LENGTH_META;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::Path;

pub struct OptimizeStage;

const VERSION: u32 = 3;

/// A `pipeline simulate --params` file for the parameters.
#[derive(Serialize)]
struct ParamsOut<'a> {
    seconds: f64,
    start_lever_rad: f64,
    plant: &'a PlantParams,
    controller: &'a ControllerParams,
}

/// A search saved after a generation, with the key of the problem it belongs to.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    key: String,
    search: Search,
}

/// The checkpoint key: stage version, config sections and the model file's bytes.
fn checkpoint_key(config: &serde_json::Value, model_urdf: &Path) -> Result<String, StageError> {
    let bytes = std::fs::read(model_urdf).map_err(|e| StageError::io(model_urdf, e))?;
    let mut h = blake3::Hasher::new();
    h.update(&VERSION.to_le_bytes());
    h.update(config.to_string().as_bytes());
    h.update(&bytes);
    Ok(h.finalize().to_hex().to_string())
}

/// `search`, or the search saved in the checkpoint at `path` when that one belongs to the same
/// problem (`key`), algorithm and start points (a killed run resumes there).
fn resume(search: Search, path: &Path, key: &str) -> Search {
    match std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str::<Checkpoint>(&t).ok()) {
        Some(saved)
            if saved.key == key
                && saved.search.algorithm == search.algorithm
                && saved.search.initial == search.initial =>
        {
            saved.search
        }
        _ => search,
    }
}

/// Writes `search` as the checkpoint at `path` (atomically).
fn save_checkpoint(path: &Path, key: &str, search: &Search) -> Result<(), StageError> {
    let c = Checkpoint { key: key.to_string(), search: search.clone() };
    let bytes = serde_json::to_vec(&c).map_err(|e| StageError::encode(path, e))?;
    crate::atomic::write_bytes(path, &bytes).map_err(|e| StageError::io(path, e))
}

/// Runs (or resumes) one search on `problem`, checkpointing after every generation.
fn run_checkpointed(
    problem: &crate::optim::problem::Problem,
    search: Search,
    checkpoint: &Path,
    key: &str,
) -> Result<Outcome, StageError> {
    if let Some(d) = checkpoint.parent() {
        std::fs::create_dir_all(d).map_err(|e| StageError::io(d, e))?;
    }
    run_search(problem, resume(search, checkpoint, key), |s| save_checkpoint(checkpoint, key, s))
}

fn eval_json(e: &Evaluation) -> serde_json::Value {
    serde_json::to_value(e).unwrap_or_default()
}

impl Stage for OptimizeStage {
    fn resume_files(&self, ctx: &StageCtx) -> Vec<std::path::PathBuf> {
        [Algorithm::Ga, Algorithm::Cmaes].into_iter().map(|a| checkpoint(ctx, a)).collect()
    }

    fn name(&self) -> &'static str {
        STAGE
    }

    fn version(&self) -> u32 {
        VERSION
    }

    fn upstream(&self) -> &'static [&'static str] {
        &[model::STAGE, envelopes::STAGE]
    }

    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        ctx.cfg.optimize.validate()?;
        Ok(Plan { inputs: problem_inputs(ctx), config: problem_config(ctx) })
    }

    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = &ctx.cfg.optimize;
        let urdf = inputs.path(model::urdf(ctx))?;
        let (setup, limits, seating) = subject_setup(ctx, inputs)?;
        let genome = Genome::new(&setup.model, &cfg.genes)?;
        let problem = setup.problem(genome.clone(), cfg);
        let key = checkpoint_key(&problem_config(ctx), &urdf)?;
        let seeds = vec![genome.encode(&setup.hand_tuned)];
        let start = start_points(cfg, &genome, &seeds, cfg.seed);
        let mut outcomes: Vec<Outcome> = Vec::new();
        for &alg in &cfg.algorithms {
            let search = Search::new(alg, cfg.seed, cfg.ga.clone(), cfg.cmaes.clone(), start.clone());
            outcomes.push(run_checkpointed(&problem, search, &checkpoint(ctx, alg), &key)?);
        }
        // The best over all algorithms (ties: the first listed).
        let bi = (0..outcomes.len())
            .min_by(|&a, &b| outcomes[a].search.best_f.total_cmp(&outcomes[b].search.best_f).then(a.cmp(&b)))
            .unwrap_or(0);
        let top = &outcomes[bi];
        let params = problem.controller(&top.search.best_x);
        let ga_final = outcomes.iter().find(|o| o.search.algorithm == Algorithm::Ga).map(|o| o.search.best_f);
        let labels: Vec<(&str, &Search)> = outcomes.iter().map(|o| (o.search.algorithm.name(), &o.search)).collect();
        let conv = convergence_table(&labels);
        out.write_table(convergence(ctx), &conv)?;
        out.write_bytes(convergence_csv(ctx), conv.to_csv().as_bytes())?;

        let names = genome.names();
        let values = genome.values(&top.search.best_x);
        let genes: serde_json::Map<String, serde_json::Value> =
            names.iter().zip(&values).map(|(n, v)| (n.clone(), json!(v))).collect();
        let best_json = json!({
            "subject": ctx.subject.id,
            "seed": cfg.seed,
            "algorithm": top.search.algorithm.name(),
            "fitness": top.search.best_f,
            "evaluation": eval_json(&top.best),
            "horizon_s": cfg.horizon_s,
            "genes": genes,
            "unit": top.search.best_x,
            "controller": params,
        });
        out.write_json(best(ctx), &best_json)?;
        let pf = ParamsOut {
            seconds: cfg.replay_s,
            start_lever_rad: cfg.start_lever_rad,
            plant: &setup.plant,
            controller: &params,
        };
        let toml_text = format!(
            "# Best controller of the optimize stage (subject {}, seed {}, {}); `pipeline simulate --params` file.\n{}",
            ctx.subject.id,
            cfg.seed,
            top.search.algorithm.name(),
            toml::to_string(&pf).map_err(|e| StageError::encode(&best_params(ctx), e))?
        );
        out.write_bytes(best_params(ctx), toml_text.as_bytes())?;

        let r = replay(&setup, &params, cfg.replay_s)?;
        let (lo, hi, ct, cycles) = replay_metrics(&r.trajectory);
        let mut ts = r.trajectory;
        ts.meta.insert("optimize.subject".into(), ctx.subject.id.clone());
        ts.meta.insert("optimize.seed".into(), cfg.seed.to_string());
        ts.meta.insert(LEVER_LENGTH_META.into(), format!("{}", setup.plant.lever_length_m));
        out.write_timeseries(best_motion(ctx), &ts)?;

        let per_alg: Vec<serde_json::Value> = outcomes
            .iter()
            .map(|o| {
                json!({
                    "algorithm": o.search.algorithm.name(),
                    "best_fitness": o.search.best_f,
                    "initial_best_fitness": o.search.history.first().map(|r| r.best),
                    "evaluations": o.search.evaluations(),
                    "generations": o.search.history.len(),
                    "evaluations_to_reach_ga_final": ga_final.and_then(|g| o.search.evaluations_to_reach(g)),
                    "best_evaluation": eval_json(&o.best),
                })
            })
            .collect();
        let summary = json!({
            "subject": ctx.subject.id,
            "seed": cfg.seed,
            "genes": genome.len(),
            "horizon_s": cfg.horizon_s,
            "algorithms": per_alg,
            "best_algorithm": top.search.algorithm.name(),
            "replay": {
                "seconds": cfg.replay_s,
                "lever_min_rad": lo, "lever_max_rad": hi,
                "lever_min_deg": lo.to_degrees(), "lever_max_deg": hi.to_degrees(),
                "cycle_time_s": ct,
                "cycles": cycles,
                "distance_m": r.effort.distance_m,
                "work_abs_j": r.effort.work_abs_j,
                "energy_per_distance_j_per_m": r.effort.energy_per_distance(),
            },
            "seating": seating.as_deref().unwrap_or("the model as it stands (its thorax placed in this chair)"),
            "torque_limits": limits.iter().map(|l| json!({"joint": l.joint, "min_nm": l.min_nm, "max_nm": l.max_nm, "source": l.source})).collect::<Vec<_>>(),
            "paper": {"lever_range_deg": crate::paper::SIM_LEVER_RANGE_DEG, "cycle_time_s": crate::paper::SIM_CYCLE_TIME_S},
        });
        out.write_json(self::summary(ctx), &summary)?;
        let sources: std::collections::BTreeSet<&str> = limits.iter().map(|l| l.source).collect();
        let sources: Vec<&str> = sources.into_iter().collect();
        Ok(format!(
            "{}: I = {:.1} (initial {:.1}) after {} evaluations; replay {:.0}..{:.0} deg, cycle {:.2} s; torque limits {}",
            top.search.algorithm.name(),
            top.search.best_f,
            top.search.history.first().map_or(f64::NAN, |r| r.best),
            top.search.evaluations(),
            lo.to_degrees(),
            hi.to_degrees(),
            ct,
            sources.join(", ")
        ) + &seating.map(|s| format!("; {s}")).unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::setup::test_support::*;

    /// A search killed after two generations and resumed from its checkpoint ends exactly where an
    /// uninterrupted one does; a checkpoint with another key is ignored.
    #[test]
    fn resumed_search_equals_an_uninterrupted_one() {
        let f = fixture();
        let p = problem(&f, 0.25);
        let dir = std::env::temp_dir().join(format!("propel-opt-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cp = dir.join("checkpoint.ga.json");
        let full = run(&p, search(&p, Algorithm::Ga, 6, 4)).search;
        // The interrupted run: two generations, then its checkpoint as the stage writes it.
        let mut part = search(&p, Algorithm::Ga, 6, 4);
        let eval = |xs: &[Vec<f64>]| -> Vec<f64> { xs.iter().map(|x| p.evaluate(x).fitness).collect() };
        part.step(&eval);
        part.step(&eval);
        save_checkpoint(&cp, "k1", &part).unwrap();
        let resumed = run_checkpointed(&p, search(&p, Algorithm::Ga, 6, 4), &cp, "k1").unwrap().search;
        assert_eq!(resumed, full);
        // A stale checkpoint (other key) is not used: the run starts over and still ends the same.
        save_checkpoint(&cp, "old", &part).unwrap();
        let fresh = run_checkpointed(&p, search(&p, Algorithm::Ga, 6, 4), &cp, "k1").unwrap().search;
        assert_eq!(fresh, full);
        std::fs::remove_dir_all(&dir).ok();
    }
}
