//! `optimize`: the controller parameters that minimise energy per distance for one subject in
//! the chair (the paper's section III.C), by GA and/or CMA-ES ([`crate::optim`]), once per
//! scenario of `[optimize] scenarios` ([`crate::optim::scenario`]: `paper`, the conditions of
//! the paper's Fig. 5; `measured`, the experiment's).
//!
//! The problem of a scenario ([`super::problem`], [`crate::optim::setup`]): the subject's model
//! (derived/<s>/model/model.urdf), the plant of [`super::problem::subject_plant`] (the subject's
//! lever length and mass, `[simulate.plant]`, the scenario's `plant` keys), joint-torque limits
//! by the scenario's `limits` (the paper's ±25/±20/±10 N·m, or the subject's measured
//! envelopes), a start posture with both levers at `start_lever_rad` at rest and the wheel at
//! `start_wheel_rate_rad_s`, a horizon of `horizon_s` at the plant's step, and the criterion of
//! [`crate::optim::problem`]. Every algorithm of `algorithms` runs from every start of `init`:
//! around the hand-tuned set ([`crate::sim::run::hand_tuned`], `"hand_tuned"`, the GA's
//! population spread by `init_spread`) and uniformly at random in the gene bounds (`"random"`),
//! each a search with the same seed and budget (CMA-ES: the GA's number of evaluations unless
//! `[optimize.cmaes] max_evaluations` says otherwise), ended by the generation cap or the stop
//! rule of `[optimize.ga]`. The best of all is replayed.
//!
//! After every generation a search is checkpointed to
//! derived/<s>/optimize/<scenario>/checkpoint.<alg>.<start>.json (with a key of the stage
//! version, the config and the model): a killed run resumes there and ends with the result an
//! uninterrupted run gives. The runner removes the checkpoints once the stage is fresh
//! ([`super::Stage::resume_files`]).
//!
//! Outputs in derived/<s>/optimize/<scenario>/:
//! * `convergence.parquet` + `.csv`: one row per search and generation (`algorithm, start, seed,
//!   restart, generation, evaluations, best_so_far, best, mean, worst, sigma`), fitness in the
//!   cost's unit;
//! * `best.json`: the best parameters (gene names, SI values and unit coordinates), the seed, the
//!   algorithm and start that found them and their evaluation over the horizon;
//! * `best.params.toml`: the same as a `pipeline simulate --params` file (plant + controller);
//! * `best_motion.parquet`: the best parameters replayed for `replay_s` (100 Hz; the channels of
//!   [`crate::sim::run::simulate`]; meta `optimize.lever_length_m`, `optimize.scenario`); a replay
//!   that diverges stops there and says so (summary `replay.divergence`);
//! * `summary.json`: per search the final I, evaluations, generations and why it stopped; the
//!   replay's lever range (propel's convention, rad and degrees, and the paper's, degrees:
//!   [`crate::paper::paper_lever_deg`]), cycle time, push share, mean wheel rate, whether it
//!   stalled; the torque limits; the seed; the paper's Fig. 5 values beside.
//!
//! And derived/<s>/optimize/scenarios.json: every scenario's key numbers side by side.

use super::outputs::optimize::{scenarios as scenarios_json, *};
use super::outputs::{envelopes, model};
use super::problem::{problem_config, problem_inputs, scenarios, subject_setup};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::optim::genome::Genome;
use crate::optim::problem::Evaluation;
use crate::optim::scenario::Scenario;
use crate::optim::setup::{Outcome, convergence_table, replay, replay_metrics, run_search, start_points};
use crate::optim::{Algorithm, Init, Search};
use crate::paper::paper_lever_deg;
use crate::sim::controller::ControllerParams;
use crate::sim::plant::PlantParams;
use crate::validation::LEVER_LENGTH_META;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::Path;

pub struct OptimizeStage;

const VERSION: u32 = 4;

/// A `pipeline simulate --params` file for the parameters.
#[derive(Serialize)]
struct ParamsOut<'a> {
    seconds: f64,
    start_lever_rad: f64,
    start_wheel_rate_rad_s: f64,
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

/// One search's outcome with its start.
struct Run {
    init: Init,
    outcome: Outcome,
}

/// The outputs of one scenario; returns its key numbers (for scenarios.json and the message).
fn run_scenario(
    ctx: &StageCtx,
    inputs: &Inputs,
    sc: &Scenario,
    key: &str,
    out: &mut Outputs,
) -> Result<serde_json::Value, StageError> {
    let cfg = &sc.optimize;
    let name = sc.name.as_str();
    let (setup, limits, seating) = subject_setup(ctx, inputs, sc)?;
    let genome = Genome::new(&setup.model, &cfg.genes)?;
    let problem = setup.problem(genome.clone(), cfg);
    let seeds = vec![genome.encode(&setup.hand_tuned)];
    let mut runs: Vec<Run> = Vec::new();
    for &alg in &cfg.algorithms {
        for &init in &cfg.init {
            let start = start_points(cfg, init, &genome, &seeds, cfg.seed);
            let search = Search::new(alg, cfg.seed, cfg.ga.clone(), cfg.cmaes.clone(), start);
            let outcome = run_checkpointed(&problem, search, &checkpoint(ctx, name, alg, init), key)?;
            runs.push(Run { init, outcome });
        }
    }
    // The best over all searches (ties: the first run).
    let bi = (0..runs.len())
        .min_by(|&a, &b| runs[a].outcome.search.best_f.total_cmp(&runs[b].outcome.search.best_f).then(a.cmp(&b)))
        .unwrap_or(0);
    let top = &runs[bi].outcome;
    let top_init = runs[bi].init;
    let params = problem.controller(&top.search.best_x);
    let ga_final = runs
        .iter()
        .filter(|r| r.outcome.search.algorithm == Algorithm::Ga)
        .map(|r| r.outcome.search.best_f)
        .fold(f64::INFINITY, f64::min);
    let labels: Vec<(&str, &str, &Search)> =
        runs.iter().map(|r| (r.outcome.search.algorithm.name(), r.init.name(), &r.outcome.search)).collect();
    let conv = convergence_table(&labels);
    out.write_table(convergence(ctx, name), &conv)?;
    out.write_bytes(convergence_csv(ctx, name), conv.to_csv().as_bytes())?;

    let names = genome.names();
    let values = genome.values(&top.search.best_x);
    let genes: serde_json::Map<String, serde_json::Value> =
        names.iter().zip(&values).map(|(n, v)| (n.clone(), json!(v))).collect();
    let best_json = json!({
        "subject": ctx.subject.id,
        "scenario": name,
        "seed": cfg.seed,
        "algorithm": top.search.algorithm.name(),
        "start": top_init.name(),
        "fitness": top.search.best_f,
        "evaluation": eval_json(&top.best),
        "horizon_s": cfg.horizon_s,
        "genes": genes,
        "unit": top.search.best_x,
        "controller": params,
    });
    out.write_json(best(ctx, name), &best_json)?;
    let pf = ParamsOut {
        seconds: cfg.replay_s,
        start_lever_rad: cfg.start_lever_rad,
        start_wheel_rate_rad_s: cfg.start_wheel_rate_rad_s,
        plant: &setup.plant,
        controller: &params,
    };
    let toml_text = format!(
        "# Best controller of the optimize stage (subject {}, scenario {name}, seed {}, {} from {}); `pipeline \
         simulate --params` file.\n{}",
        ctx.subject.id,
        cfg.seed,
        top.search.algorithm.name(),
        top_init.name(),
        toml::to_string(&pf).map_err(|e| StageError::encode(&best_params(ctx, name), e))?
    );
    out.write_bytes(best_params(ctx, name), toml_text.as_bytes())?;

    // A replay that diverges after the horizon stops there and says so (summary, message); the
    // stage does not fail.
    let r = replay(&setup, &params, cfg.replay_s)?;
    let m = replay_metrics(&r.trajectory);
    let diverged = r.divergence.as_ref().map(|d| format!("; the replay diverged at {:.3} s: {}", d.t_s, d.description));
    let mut ts = r.trajectory;
    ts.meta.insert("optimize.subject".into(), ctx.subject.id.clone());
    ts.meta.insert("optimize.scenario".into(), name.to_string());
    ts.meta.insert("optimize.seed".into(), cfg.seed.to_string());
    ts.meta.insert(LEVER_LENGTH_META.into(), format!("{}", setup.plant.lever_length_m));
    out.write_timeseries(best_motion(ctx, name), &ts)?;

    let searches: Vec<serde_json::Value> = runs
        .iter()
        .map(|r| {
            let o = &r.outcome;
            json!({
                "algorithm": o.search.algorithm.name(),
                "start": r.init.name(),
                "best_fitness": o.search.best_f,
                "initial_best_fitness": o.search.history.first().map(|h| h.best),
                "evaluations": o.search.evaluations(),
                "generations": o.search.history.last().map_or(0, |h| h.generation),
                "stop": o.search.stop_reason(),
                "evaluations_to_reach_ga_final":
                    if ga_final.is_finite() { o.search.evaluations_to_reach(ga_final) } else { None },
                "best_evaluation": eval_json(&o.best),
            })
        })
        .collect();
    let (pmin, pmax) = (paper_lever_deg(m.lever_max_rad), paper_lever_deg(m.lever_min_rad));
    let replay_json = json!({
        "seconds": cfg.replay_s,
        "lever_min_rad": m.lever_min_rad, "lever_max_rad": m.lever_max_rad,
        "lever_min_deg": m.lever_min_rad.to_degrees(), "lever_max_deg": m.lever_max_rad.to_degrees(),
        "paper_lever_min_deg": pmin, "paper_lever_max_deg": pmax,
        "lever_sweep_deg": pmax - pmin,
        "cycle_time_s": m.cycle_time_s,
        "cycles": m.cycles,
        "push_percent": m.push_percent,
        "mean_wheel_rate_rad_s": m.mean_wheel_rate_rad_s,
        "stalled": m.stalled,
        "last_switch_s": m.last_switch_s,
        "distance_m": r.effort.distance_m,
        "work_abs_j": r.effort.work_abs_j,
        "energy_per_distance_j_per_m": r.effort.energy_per_distance(),
        "divergence": r.divergence,
    });
    let summary = json!({
        "subject": ctx.subject.id,
        "scenario": name,
        "description": sc.description,
        "seed": cfg.seed,
        "genes": genome.len(),
        "horizon_s": cfg.horizon_s,
        "plant": setup.plant,
        "objective": cfg.objective,
        "searches": searches,
        "best_algorithm": top.search.algorithm.name(),
        "best_start": top_init.name(),
        "replay": replay_json,
        "lever_convention": "propel: rad, positive = handle forward; paper_*: degrees, positive = handle backward \
                             (crate::paper::paper_lever_deg)",
        "seating": seating.as_deref().unwrap_or("the model as it stands (its thorax placed in this chair)"),
        "torque_limits": limits.iter().map(|l| json!({"joint": l.joint, "min_nm": l.min_nm, "max_nm": l.max_nm, "source": l.source})).collect::<Vec<_>>(),
        "paper": {"lever_range_deg": crate::paper::SIM_LEVER_RANGE_DEG, "cycle_time_s": crate::paper::SIM_CYCLE_TIME_S},
    });
    out.write_json(self::summary(ctx, name), &summary)?;
    let sources: std::collections::BTreeSet<&str> = limits.iter().map(|l| l.source).collect();
    let sources: Vec<&str> = sources.into_iter().collect();
    let message = format!(
        "{name}: {} from {}: I = {:.1} (initial {:.1}) after {} evaluations; replay {pmin:.0}..{pmax:.0} deg \
         (paper sign; paper {:.0}..{:.0}), cycle {:.2} s{}; limits {}",
        top.search.algorithm.name(),
        top_init.name(),
        top.search.best_f,
        top.search.history.first().map_or(f64::NAN, |r| r.best),
        top.search.evaluations(),
        crate::paper::SIM_LEVER_RANGE_DEG[0],
        crate::paper::SIM_LEVER_RANGE_DEG[1],
        m.cycle_time_s,
        if m.stalled { " (stalls)" } else { "" },
        sources.join(", ")
    ) + &diverged.unwrap_or_default()
        + &seating.map(|s| format!("; {s}")).unwrap_or_default();
    Ok(json!({"scenario": name, "description": sc.description, "replay": replay_json,
              "best_fitness": top.search.best_f, "message": message}))
}

impl Stage for OptimizeStage {
    fn resume_files(&self, ctx: &StageCtx) -> Vec<std::path::PathBuf> {
        let names: Vec<String> = ctx.cfg.optimize.scenarios.clone();
        let mut v = Vec::new();
        for n in &names {
            for a in [Algorithm::Ga, Algorithm::Cmaes] {
                for i in [Init::HandTuned, Init::Random] {
                    v.push(checkpoint(ctx, n, a, i));
                }
            }
        }
        v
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
        let sc = scenarios(ctx.cfg)?;
        Ok(Plan { inputs: problem_inputs(ctx, &sc), config: problem_config(ctx, &sc) })
    }

    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let urdf = inputs.path(model::urdf(ctx))?;
        let sc = scenarios(ctx.cfg)?;
        let key = checkpoint_key(&problem_config(ctx, &sc), &urdf)?;
        let mut rows = Vec::new();
        for s in &sc {
            rows.push(run_scenario(ctx, inputs, s, &key, out)?);
        }
        let messages: Vec<String> =
            rows.iter().map(|r| r["message"].as_str().unwrap_or_default().to_string()).collect();
        out.write_json(
            scenarios_json(ctx),
            &json!({"subject": ctx.subject.id, "seed": ctx.cfg.optimize.seed, "scenarios": rows,
                    "paper": {"lever_range_deg": crate::paper::SIM_LEVER_RANGE_DEG, "cycle_time_s": crate::paper::SIM_CYCLE_TIME_S},
                    "lever_convention": "paper_*: degrees, positive = handle backward"}),
        )?;
        Ok(messages.join(" | "))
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
