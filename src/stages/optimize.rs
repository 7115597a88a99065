//! `optimize`: the controller parameters that minimise energy per distance for one subject in
//! the chair (the paper's section III.C), by GA and/or CMA-ES ([`crate::optim`]).
//!
//! The problem: the subject's model (derived/<s>/model/model.urdf), the plant of
//! [`crate::sim::job::subject_plant`] (the subject's lever length and mass, `[simulate.plant]`),
//! joint-torque limits from [`super::envelopes::load_torque_limits`] (the paper's ±25/±20/±10 N·m by
//! default, or the measured envelopes), a start posture with both levers at `start_lever_rad` at rest,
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

use super::{Outputs, Plan, Stage, StageCtx, StageError, envelopes};
use crate::config::{Config, Subject};
use crate::model::Model;
use crate::optim::cmaes::CmaesConfig;
use crate::optim::ga::GaConfig;
use crate::optim::genome::{GeneConfig, Genome};
use crate::optim::problem::{Evaluation, ObjectiveConfig, Problem};
use crate::optim::{Algorithm, Search, initial_population};
use crate::sim::controller::{Controller, ControllerParams};
use crate::sim::plant::{Plant, PlantParams, PlantState};
use crate::tables::Table;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};

pub struct OptimizeStage;

pub const NAME: &str = "optimize";
const VERSION: u32 = 2;

/// Where the search starts.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Around the hand-tuned posture controller.
    #[default]
    HandTuned,
    /// Uniformly in the gene bounds.
    Random,
}

/// The `[optimize]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizeConfig {
    /// Algorithms to run, in order (default ["ga"]); the best result of all is kept.
    pub algorithms: Vec<Algorithm>,
    /// Seed of every random draw (default 1), recorded in the outputs.
    pub seed: u64,
    /// Simulated time per evaluation, s (default 1.0, the paper's).
    pub horizon_s: f64,
    /// Length of the replay of the best parameters, s (default 3.0).
    pub replay_s: f64,
    /// Start lever angle (both sides, at rest), rad (default −0.28).
    pub start_lever_rad: f64,
    pub init: Init,
    /// SD of the initial population around the start point, unit-cube units (default 0.05).
    pub init_spread: f64,
    pub ga: GaConfig,
    pub cmaes: CmaesConfig,
    pub objective: ObjectiveConfig,
    pub genes: GeneConfig,
}

impl Default for OptimizeConfig {
    fn default() -> Self {
        OptimizeConfig {
            algorithms: vec![Algorithm::Ga],
            seed: 1,
            horizon_s: 1.0,
            replay_s: 3.0,
            start_lever_rad: -0.28,
            init: Init::HandTuned,
            init_spread: 0.05,
            ga: GaConfig::default(),
            cmaes: CmaesConfig::default(),
            objective: ObjectiveConfig::default(),
            genes: GeneConfig::default(),
        }
    }
}

impl OptimizeConfig {
    pub fn validate(&self) -> Result<(), String> {
        if self.algorithms.is_empty() {
            return Err("optimize.algorithms must name at least one of \"ga\", \"cmaes\"".into());
        }
        for (k, v, hi) in [("horizon_s", self.horizon_s, 600.0), ("replay_s", self.replay_s, 3600.0)] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(format!("optimize.{k} = {v} must be within 0..{hi} s"));
            }
        }
        if !(self.start_lever_rad.is_finite() && self.start_lever_rad.abs() < 1.5) {
            return Err(format!("optimize.start_lever_rad = {} must be within ±1.5 rad", self.start_lever_rad));
        }
        if !(self.init_spread.is_finite() && (0.0..=1.0).contains(&self.init_spread)) {
            return Err(format!("optimize.init_spread = {} must be within 0..1", self.init_spread));
        }
        self.ga.validate().map_err(|e| e.to_string())?;
        self.cmaes.validate().map_err(|e| e.to_string())?;
        self.objective.validate().map_err(|e| e.to_string())?;
        self.genes.validate().map_err(|e| e.to_string())
    }
}

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

/// derived/<s>/model/model.urdf.
pub fn model_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(super::model::NAME, "model.urdf")
}

/// derived/<s>/optimize/best.json (read by the tune stage).
pub fn best_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(NAME, "best.json")
}

/// Metadata key of best_motion.parquet holding the simulated lever length (m).
pub const LEVER_LENGTH_META: &str = "optimize.lever_length_m";

/// derived/<s>/optimize/best_motion.parquet (read by the validate stage).
pub fn best_motion_path(ctx: &StageCtx) -> PathBuf {
    ctx.out_path(NAME, "best_motion.parquet")
}

/// The config the problem depends on: `[optimize]`, the torque-limit settings, `[simulate.plant]`
/// and the subject's mass and lever length.
pub fn problem_config(ctx: &StageCtx) -> serde_json::Value {
    let e = &ctx.cfg.envelopes;
    json!({
        "optimize": ctx.cfg.optimize,
        "limits": {"source": e.limits, "fixed_limits_nm": e.fixed_limits_nm, "envelope_sd_factor": e.envelope_sd_factor},
        "plant": ctx.cfg.simulate.plant,
        "subject": {"mass_kg": ctx.subject.mass_kg, "handle_distance_m": ctx.subject.handle_distance_m},
    })
}

/// The fixed parts of one subject's problem.
pub struct Setup {
    pub model: Model,
    pub plant: PlantParams,
    pub start: PlantState,
    /// The hand-tuned set for this plant with the configured torque limits (the base of every
    /// decoded controller and the `hand_tuned` start point).
    pub hand_tuned: ControllerParams,
}

/// Builds the subject's setup; `plant_overrides` are applied on top of the subject's plant.
pub fn setup(
    cfg: &Config,
    sub: &Subject,
    model_urdf: &Path,
    plant_overrides: &[(&toml::Table, String)],
) -> Result<Setup, StageError> {
    let model = crate::model::urdf::load_isb_model(model_urdf).map_err(err)?;
    let plant = crate::sim::job::subject_plant(cfg, sub, &model, plant_overrides).map_err(err)?;
    setup_with_plant(cfg, Some(&sub.id), model, plant)
}

/// [`setup`] for an explicit plant.
pub fn setup_with_plant(
    cfg: &Config,
    subject: Option<&str>,
    model: Model,
    plant: PlantParams,
) -> Result<Setup, StageError> {
    let o = &cfg.optimize;
    let (hand_tuned, start) = {
        let mut p = Plant::new(&model, plant.clone()).map_err(err)?;
        let (mut cp, st) = crate::sim::run::hand_tuned(&mut p, &model).map_err(err)?;
        let start = p.initial_state([o.start_lever_rad; 2], &st.q).map_err(err)?;
        let names: Vec<&str> = model.joints().iter().map(|j| j.name.as_str()).collect();
        let limits = envelopes::load_torque_limits(cfg, subject, &names)?;
        cp.limits = limits.iter().map(|l| [l.min_nm, l.max_nm]).collect();
        (cp, start)
    };
    Ok(Setup { model, plant, start, hand_tuned })
}

/// One finished search and its best evaluation.
pub struct Outcome {
    pub search: Search,
    pub best: Evaluation,
}

/// Runs (or resumes from `checkpoint`) one search on `problem`; checkpoints after every generation
/// when a path is given. `key` identifies the problem in the checkpoint.
pub fn run_search(
    problem: &Problem,
    mut search: Search,
    checkpoint: Option<(&Path, &str)>,
) -> Result<Outcome, StageError> {
    if let Some((path, key)) = checkpoint
        && let Ok(text) = std::fs::read_to_string(path)
        && let Ok(saved) = serde_json::from_str::<Checkpoint>(&text)
        && saved.key == key
        && saved.search.algorithm == search.algorithm
        && saved.search.initial == search.initial
    {
        search = saved.search;
    }
    let eval = |xs: &[Vec<f64>]| -> Vec<f64> { xs.par_iter().map(|x| problem.evaluate(x).fitness).collect() };
    while !search.done() {
        search.step(&eval);
        if let Some((path, key)) = checkpoint {
            let c = Checkpoint { key: key.to_string(), search: search.clone() };
            let bytes = serde_json::to_vec(&c).map_err(err)?;
            crate::atomic::write_with(path, |tmp| std::fs::write(tmp, &bytes))
                .map_err(|e| err(format!("{}: {e}", path.display())))?;
        }
    }
    let best = problem.evaluate(&search.best_x);
    Ok(Outcome { search, best })
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    key: String,
    search: Search,
}

/// The start points of a search: the GA's initial population (or CMA-ES's mean first).
pub fn start_points(cfg: &OptimizeConfig, genome: &Genome, seeds: &[Vec<f64>], seed: u64) -> Vec<Vec<f64>> {
    let d = genome.len();
    match cfg.init {
        Init::Random => initial_population(d, cfg.ga.population, None, 0.0, seed),
        Init::HandTuned => {
            let mut pop =
                initial_population(d, cfg.ga.population, seeds.first().map(Vec::as_slice), cfg.init_spread, seed);
            for (slot, s) in pop.iter_mut().zip(seeds).skip(1) {
                *slot = s.clone();
            }
            pop
        }
    }
}

/// The convergence table of several searches (with each search's seed).
pub fn convergence_table(searches: &[(&str, &Search)]) -> Table {
    let mut t = Table::new("optimizer convergence");
    let mut alg = Vec::new();
    let mut seeds = Vec::new();
    let mut cols: [Vec<f64>; 8] = Default::default();
    for (label, s) in searches {
        for r in &s.history {
            alg.push(label.to_string());
            seeds.push(s.seed as i64);
            let v = [
                r.restart as f64,
                r.generation as f64,
                r.evaluations as f64,
                r.best_so_far,
                r.best,
                r.mean,
                r.worst,
                r.sigma.unwrap_or(f64::NAN),
            ];
            for (c, x) in cols.iter_mut().zip(v) {
                c.push(x);
            }
        }
    }
    let names = ["restart", "generation", "evaluations", "best_so_far", "best", "mean", "worst", "sigma"];
    // Columns of equal length by construction: adding them cannot fail.
    let _ = t.add_text("algorithm", alg);
    let _ = t.add_int("seed", seeds);
    for (n, c) in names.iter().zip(cols) {
        let _ = t.add_float(n, c);
    }
    t
}

/// Replays `params` from the setup's start for `seconds` (100 Hz output).
pub fn replay(
    setup: &Setup,
    params: &ControllerParams,
    seconds: f64,
) -> Result<crate::sim::run::SimResult, crate::sim::SimError> {
    let mut plant = Plant::new(&setup.model, setup.plant.clone())?;
    let mut ctrl = Controller::new(&setup.model, params.clone())?;
    let mut state = setup.start.clone();
    let every = ((0.01 / setup.plant.dt_s).round() as usize).max(1);
    crate::sim::run::simulate(&mut plant, &mut ctrl, &mut state, seconds, every)
}

/// Lever range and cycles of a replayed trajectory: (min, max) of the right lever (rad), the mean
/// time between push onsets (s; the start counts when it is a push; NaN without a completed cycle)
/// and the number of completed cycles.
pub fn replay_metrics(ts: &crate::series::TimeSeries) -> (f64, f64, f64, usize) {
    let col = |n: &str| match ts.channel(n).map(|c| &c.samples) {
        Some(crate::series::Samples::Scalar(v)) => v.clone(),
        _ => Vec::new(),
    };
    let (lever, phase) = (col("lever_angle_r"), col("phase"));
    let (lo, hi) = lever.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let dt = 1.0 / ts.rate_hz;
    let onsets: Vec<f64> = (0..phase.len())
        .filter(|&i| phase[i] == 1.0 && (i == 0 || phase[i - 1] == 0.0))
        .map(|i| i as f64 * dt)
        .collect();
    let cycles = onsets.len().saturating_sub(1);
    let ct = if cycles > 0 { (onsets[cycles] - onsets[0]) / cycles as f64 } else { f64::NAN };
    (lo, hi, ct, cycles)
}

/// A `pipeline simulate --params` file for the parameters.
#[derive(Serialize)]
struct ParamsOut<'a> {
    seconds: f64,
    start_lever_rad: f64,
    plant: &'a PlantParams,
    controller: &'a ControllerParams,
}

/// The checkpoint key: stage version, config sections and the model file's bytes.
fn checkpoint_key(config: &serde_json::Value, model_urdf: &Path) -> Result<String, StageError> {
    let bytes = std::fs::read(model_urdf).map_err(|e| err(format!("{}: {e}", model_urdf.display())))?;
    let mut h = blake3::Hasher::new();
    h.update(&VERSION.to_le_bytes());
    h.update(config.to_string().as_bytes());
    h.update(&bytes);
    Ok(h.finalize().to_hex().to_string())
}

fn eval_json(e: &Evaluation) -> serde_json::Value {
    serde_json::to_value(e).unwrap_or_default()
}

/// derived/<s>/optimize/checkpoint.<alg>.json.
pub fn checkpoint_path(ctx: &StageCtx, alg: Algorithm) -> PathBuf {
    ctx.out_path(NAME, &format!("checkpoint.{}.json", alg.name()))
}

impl Stage for OptimizeStage {
    fn resume_files(&self, ctx: &StageCtx) -> Vec<PathBuf> {
        [Algorithm::Ga, Algorithm::Cmaes].into_iter().map(|a| checkpoint_path(ctx, a)).collect()
    }

    fn name(&self) -> &'static str {
        NAME
    }

    fn version(&self) -> u32 {
        VERSION
    }

    fn upstream(&self) -> &'static [&'static str] {
        &["model", "envelopes"]
    }

    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        ctx.cfg.optimize.validate().map_err(err)?;
        let mut inputs = vec![model_path(ctx)];
        if ctx.cfg.envelopes.limits == envelopes::LimitSource::Envelopes {
            inputs.push(envelopes::summary_path(ctx));
        }
        Ok(Plan { inputs, config: problem_config(ctx) })
    }

    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError> {
        let cfg = &ctx.cfg.optimize;
        let urdf = model_path(ctx);
        let setup = setup(ctx.cfg, ctx.subject, &urdf, &[])?;
        let genome = Genome::new(&setup.model, &cfg.genes).map_err(err)?;
        let problem = Problem {
            model: &setup.model,
            plant: setup.plant.clone(),
            start: setup.start.clone(),
            genome: genome.clone(),
            base: setup.hand_tuned.clone(),
            horizon_s: cfg.horizon_s,
            objective: cfg.objective.clone(),
        };
        let key = checkpoint_key(&problem_config(ctx), &urdf)?;
        let seeds = vec![genome.encode(&setup.hand_tuned)];
        let start = start_points(cfg, &genome, &seeds, cfg.seed);
        let mut outcomes: Vec<Outcome> = Vec::new();
        for &alg in &cfg.algorithms {
            let search = Search::new(alg, cfg.seed, cfg.ga.clone(), cfg.cmaes.clone(), start.clone());
            let cp = checkpoint_path(ctx, alg);
            if let Some(d) = cp.parent() {
                std::fs::create_dir_all(d).map_err(|e| err(format!("{}: {e}", d.display())))?;
            }
            outcomes.push(run_search(&problem, search, Some((&cp, &key)))?);
        }
        // The best over all algorithms (ties: the first listed).
        let bi = (0..outcomes.len())
            .min_by(|&a, &b| outcomes[a].search.best_f.total_cmp(&outcomes[b].search.best_f).then(a.cmp(&b)))
            .unwrap_or(0);
        let best = &outcomes[bi];
        let params = problem.controller(&best.search.best_x);
        let ga_final = outcomes.iter().find(|o| o.search.algorithm == Algorithm::Ga).map(|o| o.search.best_f);
        let labels: Vec<(&str, &Search)> = outcomes.iter().map(|o| (o.search.algorithm.name(), &o.search)).collect();
        let conv = convergence_table(&labels);
        let p = ctx.out_path(NAME, "convergence.parquet");
        out.write(p.clone(), |tmp| conv.write_parquet(tmp).map_err(err))?;
        out.write_bytes(p.with_extension("csv"), conv.to_csv().as_bytes())?;

        let names = genome.names();
        let values = genome.values(&best.search.best_x);
        let genes: serde_json::Map<String, serde_json::Value> =
            names.iter().zip(&values).map(|(n, v)| (n.clone(), json!(v))).collect();
        let best_json = json!({
            "subject": ctx.subject.id,
            "seed": cfg.seed,
            "algorithm": best.search.algorithm.name(),
            "fitness": best.search.best_f,
            "evaluation": eval_json(&best.best),
            "horizon_s": cfg.horizon_s,
            "genes": genes,
            "unit": best.search.best_x,
            "controller": params,
        });
        out.write_bytes(best_path(ctx), &serde_json::to_vec_pretty(&best_json).map_err(err)?)?;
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
            best.search.algorithm.name(),
            toml::to_string(&pf).map_err(err)?
        );
        out.write_bytes(ctx.out_path(NAME, "best.params.toml"), toml_text.as_bytes())?;

        let r = replay(&setup, &params, cfg.replay_s).map_err(err)?;
        let (lo, hi, ct, cycles) = replay_metrics(&r.trajectory);
        let mut ts = r.trajectory;
        ts.meta.insert("optimize.subject".into(), ctx.subject.id.clone());
        ts.meta.insert("optimize.seed".into(), cfg.seed.to_string());
        ts.meta.insert(LEVER_LENGTH_META.into(), format!("{}", setup.plant.lever_length_m));
        out.write_timeseries(best_motion_path(ctx), &ts)?;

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
            "best_algorithm": best.search.algorithm.name(),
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
            "paper": {"lever_range_deg": [-5.0, 55.0], "cycle_time_s": 0.6},
        });
        out.write_bytes(ctx.out_path(NAME, "summary.json"), &serde_json::to_vec_pretty(&summary).map_err(err)?)?;
        Ok(format!(
            "{}: I = {:.1} (initial {:.1}) after {} evaluations; replay {:.0}..{:.0} deg, cycle {:.2} s",
            best.search.algorithm.name(),
            best.search.best_f,
            best.search.history.first().map_or(f64::NAN, |r| r.best),
            best.search.evaluations(),
            lo.to_degrees(),
            hi.to_degrees(),
            ct
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::problem::ObjectiveConfig;

    struct Fixture {
        model: Model,
        plant: PlantParams,
        start: PlantState,
        base: ControllerParams,
    }

    fn fixture() -> Fixture {
        let (model, plant) = crate::sim::run::sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut p = Plant::new(&model, plant.clone()).unwrap();
        let (base, start) = crate::sim::run::hand_tuned(&mut p, &model).unwrap();
        Fixture { model, plant, start, base }
    }

    fn problem(f: &Fixture, horizon_s: f64) -> Problem<'_> {
        Problem {
            model: &f.model,
            plant: f.plant.clone(),
            start: f.start.clone(),
            genome: Genome::new(&f.model, &GeneConfig::default()).unwrap(),
            base: f.base.clone(),
            horizon_s,
            objective: ObjectiveConfig::default(),
        }
    }

    fn search(p: &Problem, alg: Algorithm, population: usize, generations: usize) -> Search {
        let ga = GaConfig { population, generations, ..Default::default() };
        let cfg = OptimizeConfig { ga: ga.clone(), ..Default::default() };
        let start = start_points(&cfg, &p.genome, &[p.genome.encode(&p.base)], 11);
        Search::new(alg, 11, ga, CmaesConfig::default(), start)
    }

    /// Same seed, 1 and 2 worker threads: bit-identical best parameters and histories, for both
    /// algorithms (the candidates are drawn serially; only the evaluations run in parallel).
    #[test]
    fn same_seed_gives_identical_results_on_one_and_two_threads() {
        let f = fixture();
        let p = problem(&f, 0.3);
        for alg in [Algorithm::Ga, Algorithm::Cmaes] {
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| run_search(&p, search(&p, alg, 6, 2), None).unwrap().search)
            };
            let (a, b) = (run(1), run(2));
            assert_eq!(a.best_x, b.best_x, "{alg:?}");
            assert_eq!(a.history, b.history, "{alg:?}");
            assert_eq!(a.best_f.to_bits(), b.best_f.to_bits());
        }
    }

    /// A search killed after two generations and resumed from its checkpoint ends exactly where an
    /// uninterrupted one does; a checkpoint with another key is ignored.
    #[test]
    fn resumed_search_equals_an_uninterrupted_one() {
        let f = fixture();
        let p = problem(&f, 0.25);
        let dir = std::env::temp_dir().join(format!("propel-opt-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cp = dir.join("checkpoint.ga.json");
        let full = run_search(&p, search(&p, Algorithm::Ga, 6, 4), None).unwrap().search;
        // The interrupted run: two generations, then its checkpoint as run_search writes it.
        let mut part = search(&p, Algorithm::Ga, 6, 4);
        let eval = |xs: &[Vec<f64>]| -> Vec<f64> { xs.iter().map(|x| p.evaluate(x).fitness).collect() };
        part.step(&eval);
        part.step(&eval);
        let c = Checkpoint { key: "k1".into(), search: part.clone() };
        std::fs::write(&cp, serde_json::to_vec(&c).unwrap()).unwrap();
        let resumed = run_search(&p, search(&p, Algorithm::Ga, 6, 4), Some((&cp, "k1"))).unwrap().search;
        assert_eq!(resumed, full);
        // A stale checkpoint (other key) is not used: the run starts over and still ends the same.
        std::fs::write(&cp, serde_json::to_vec(&Checkpoint { key: "old".into(), search: part }).unwrap()).unwrap();
        let fresh = run_search(&p, search(&p, Algorithm::Ga, 6, 4), Some((&cp, "k1"))).unwrap().search;
        assert_eq!(fresh, full);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The GA improves on the hand-tuned start on the real problem (0.6 s horizon, 10 × 6
    /// generations): the best criterion falls, the best-so-far never rises, and the best motion
    /// still propels the chair through a completed cycle.
    #[test]
    fn ga_improves_on_the_hand_tuned_set() {
        let f = fixture();
        let p = problem(&f, 0.6);
        let out = run_search(&p, search(&p, Algorithm::Ga, 10, 6), None).unwrap();
        let h = &out.search.history;
        let start = p.evaluate(&p.genome.encode(&p.base)).fitness;
        assert!(h[0].best <= start);
        assert!(out.search.best_f < start, "{} vs hand-tuned {start}", out.search.best_f);
        assert!(h.windows(2).all(|w| w[1].best_so_far <= w[0].best_so_far));
        assert!(out.best.cycles >= 1 && out.best.distance_m > 0.02, "{:?}", out.best);
        assert_eq!(out.best.fitness, out.search.best_f);
    }
}
