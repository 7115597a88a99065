//! One subject's controller search, as values: the fixed parts of the problem ([`Setup`]: the
//! model, the chair, the start posture, the hand-tuned set under the torque limits), the start
//! points of a search ([`start_points`]), the generation loop ([`run_search`], with a callback
//! after every generation for checkpoints), the replay of the best parameters ([`replay`],
//! [`replay_metrics`]) and the convergence table ([`convergence_table`]).
//!
//! The optimize stage reads the files (model, torque limits, checkpoints) and writes the outputs;
//! the tune stage runs the same set-up and search once per chair setting ([`super::tune`]).

use super::config::{Init, OptimizeConfig};
use super::genome::Genome;
use super::problem::{Evaluation, Problem};
use super::{Search, initial_population};
use crate::model::Model;
use crate::series::TimeSeries;
use crate::sim::SimError;
use crate::sim::controller::{Controller, ControllerParams};
use crate::sim::plant::{Plant, PlantParams, PlantState};
use crate::sim::run::{SimResult, hand_tuned, simulate};
use crate::tables::Table;
use rayon::prelude::*;

/// The fixed parts of one subject's problem.
pub struct Setup {
    pub model: Model,
    pub plant: PlantParams,
    pub start: PlantState,
    /// The hand-tuned set for this plant with the configured torque limits (the base of every
    /// decoded controller and the `hand_tuned` start point).
    pub hand_tuned: ControllerParams,
}

impl Setup {
    /// The set-up of `model` in `plant`: both levers at `start_lever_rad` (rad) at rest, the
    /// wheel turning at `start_wheel_rate_rad_s` (rad/s; the levers' clutches free), the
    /// hand-tuned set for this plant with the joint-torque `limits` ([min, max] N·m per model
    /// joint, in model order).
    pub fn new(
        model: Model,
        plant: PlantParams,
        start_lever_rad: f64,
        start_wheel_rate_rad_s: f64,
        limits: &[[f64; 2]],
    ) -> Result<Setup, SimError> {
        let mut p = Plant::new(&model, plant.clone())?;
        let (mut cp, st) = hand_tuned(&mut p, &model)?;
        let mut start = p.initial_state([start_lever_rad; 2], &st.q)?;
        start.wheel_rate = start_wheel_rate_rad_s;
        cp.limits = limits.to_vec();
        Ok(Setup { model, plant, start, hand_tuned: cp })
    }

    /// The problem of this set-up with `genome`, over `cfg`'s horizon and objective.
    pub fn problem(&self, genome: Genome, cfg: &OptimizeConfig) -> Problem<'_> {
        Problem {
            model: &self.model,
            plant: self.plant.clone(),
            start: self.start.clone(),
            genome,
            base: self.hand_tuned.clone(),
            horizon_s: cfg.horizon_s,
            objective: cfg.objective.clone(),
        }
    }
}

/// One finished search and its best evaluation.
pub struct Outcome {
    pub search: Search,
    pub best: Evaluation,
}

/// How a search evaluates a generation's candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evaluator {
    /// One simulation per candidate ([`Problem::evaluate`]), candidates spread over rayon's pool.
    Scalar,
    /// [`crate::real::LANES`] candidates per simulation batch in lockstep
    /// ([`Problem::evaluate_batch`]), batches spread over rayon's pool: the same fitness values
    /// bit for bit, in less time.
    Batched,
}

impl Evaluator {
    /// The fitness of each candidate, in candidate order (whatever the thread count).
    pub fn fitness(self, problem: &Problem, xs: &[Vec<f64>]) -> Vec<f64> {
        match self {
            Evaluator::Scalar => xs.par_iter().map(|x| problem.evaluate(x).fitness).collect(),
            Evaluator::Batched => {
                let per_batch: Vec<Vec<f64>> = xs
                    .par_chunks(crate::real::LANES)
                    .map(|c| problem.evaluate_batch(c).iter().map(|e| e.fitness).collect())
                    .collect();
                per_batch.concat()
            }
        }
    }
}

/// Runs `search` (new, or resumed from a checkpoint) on `problem` to its end, the candidates of
/// each generation evaluated in parallel by lane batches ([`Evaluator::Batched`]);
/// `after_generation` is called after every generation (e.g. to write a checkpoint) and its
/// error stops the search.
pub fn run_search<E>(
    problem: &Problem,
    search: Search,
    after_generation: impl FnMut(&Search) -> Result<(), E>,
) -> Result<Outcome, E> {
    run_search_with(problem, search, Evaluator::Batched, after_generation)
}

/// [`run_search`] with the evaluator chosen (the scalar one is the reference and the benchmark's
/// baseline).
pub fn run_search_with<E>(
    problem: &Problem,
    mut search: Search,
    evaluator: Evaluator,
    mut after_generation: impl FnMut(&Search) -> Result<(), E>,
) -> Result<Outcome, E> {
    let eval = |xs: &[Vec<f64>]| -> Vec<f64> { evaluator.fitness(problem, xs) };
    while !search.done() {
        search.step(&eval);
        after_generation(&search)?;
    }
    let best = problem.evaluate(&search.best_x);
    Ok(Outcome { search, best })
}

/// The start points of a search: the GA's initial population (or CMA-ES's mean first). With
/// `Init::HandTuned` the population spreads around `seeds[0]` by `init_spread` and holds the
/// other seeds as they are; with `Init::Random` it is uniform in the unit cube (the gene bounds).
pub fn start_points(cfg: &OptimizeConfig, init: Init, genome: &Genome, seeds: &[Vec<f64>], seed: u64) -> Vec<Vec<f64>> {
    let d = genome.len();
    match init {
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

/// The convergence table of several searches (each labelled, with its start and seed): one row
/// per search and generation (`algorithm, start, seed, restart, generation, evaluations,
/// best_so_far, best, mean, worst, sigma`), fitness in the cost's unit.
pub fn convergence_table(searches: &[(&str, &str, &Search)]) -> Table {
    let mut t = Table::new("optimizer convergence");
    let mut alg = Vec::new();
    let mut starts = Vec::new();
    let mut seeds = Vec::new();
    let mut cols: [Vec<f64>; 8] = Default::default();
    for (label, start, s) in searches {
        for r in &s.history {
            alg.push(label.to_string());
            starts.push(start.to_string());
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
    let _ = t.add_text("start", starts);
    let _ = t.add_int("seed", seeds);
    for (n, c) in names.iter().zip(cols) {
        let _ = t.add_float(n, c);
    }
    t
}

/// Replays `params` from the setup's start for `seconds` (100 Hz output).
pub fn replay(setup: &Setup, params: &ControllerParams, seconds: f64) -> Result<SimResult, SimError> {
    let mut plant = Plant::new(&setup.model, setup.plant.clone())?;
    let mut ctrl = Controller::new(&setup.model, params.clone())?;
    let mut state = setup.start.clone();
    let every = ((0.01 / setup.plant.dt_s).round() as usize).max(1);
    simulate(&mut plant, &mut ctrl, &mut state, seconds, every)
}

/// What a replayed trajectory did (SI; propel's lever convention, positive = handle forward).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ReplayMetrics {
    /// Range of the right lever, rad.
    pub lever_min_rad: f64,
    pub lever_max_rad: f64,
    /// Mean time between push onsets, s (the start counts when it is a push; NaN without a
    /// completed cycle).
    pub cycle_time_s: f64,
    /// Completed push/recovery cycles.
    pub cycles: usize,
    /// Share of the completed cycles in the push phase, % (NaN without a cycle).
    pub push_percent: f64,
    /// Mean wheel rate over the trajectory, rad/s.
    pub mean_wheel_rate_rad_s: f64,
    /// Time of the last phase switch (or 0), s, and the trajectory's end, s.
    pub last_switch_s: f64,
    pub end_s: f64,
    /// The motion stopped cycling: no completed cycle, or no phase switch in the last
    /// max(1 s, 2 cycle times) of the trajectory.
    pub stalled: bool,
}

/// Mean wheel rate of a trajectory (channel `wheel_angle`, rad), rad/s: its change over the
/// trajectory's span; NaN without two samples.
pub fn mean_wheel_rate(ts: &TimeSeries) -> f64 {
    let wheel = ts.scalar("wheel_angle").unwrap_or(&[]);
    let span_s = wheel.len().saturating_sub(1) as f64 / ts.rate_hz;
    match (wheel.first(), wheel.last()) {
        (Some(a), Some(b)) if span_s > 0.0 => (b - a) / span_s,
        _ => f64::NAN,
    }
}

/// [`ReplayMetrics`] of a trajectory of [`crate::sim::run::simulate`] (`lever_angle_r`, `phase`,
/// `wheel_angle`).
pub fn replay_metrics(ts: &TimeSeries) -> ReplayMetrics {
    let (lever, phase) = (ts.scalar("lever_angle_r").unwrap_or(&[]), ts.scalar("phase").unwrap_or(&[]));
    let (lo, hi) = lever.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let dt = 1.0 / ts.rate_hz;
    let onsets: Vec<usize> = (0..phase.len()).filter(|&i| phase[i] == 1.0 && (i == 0 || phase[i - 1] == 0.0)).collect();
    let cycles = onsets.len().saturating_sub(1);
    let (mut ct, mut push) = (f64::NAN, f64::NAN);
    if cycles > 0 {
        let (a, b) = (onsets[0], onsets[cycles]);
        ct = (b - a) as f64 * dt / cycles as f64;
        push = 100.0 * phase[a..b].iter().filter(|&&p| p == 1.0).count() as f64 / (b - a) as f64;
    }
    let last_switch = (1..phase.len()).rev().find(|&i| phase[i] != phase[i - 1]).unwrap_or(0);
    let end_s = phase.len().saturating_sub(1) as f64 * dt;
    let last_switch_s = last_switch as f64 * dt;
    let quiet = if ct.is_finite() { (2.0 * ct).max(1.0) } else { 1.0 };
    let stalled = cycles == 0 || end_s - last_switch_s > quiet;
    let mean_wheel = mean_wheel_rate(ts);
    ReplayMetrics {
        lever_min_rad: lo,
        lever_max_rad: hi,
        cycle_time_s: ct,
        cycles,
        push_percent: push,
        mean_wheel_rate_rad_s: mean_wheel,
        last_switch_s,
        end_s,
        stalled,
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::optim::cmaes::CmaesConfig;
    use crate::optim::ga::GaConfig;
    use crate::optim::genome::GeneConfig;
    use crate::optim::problem::ObjectiveConfig;
    use crate::optim::{Algorithm, Search};

    pub(crate) struct Fixture {
        pub(crate) model: Model,
        pub(crate) plant: PlantParams,
        pub(crate) start: PlantState,
        pub(crate) base: ControllerParams,
    }

    pub(crate) fn fixture() -> Fixture {
        let (model, plant) = crate::sim::chair::sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut p = Plant::new(&model, plant.clone()).unwrap();
        let (base, start) = hand_tuned(&mut p, &model).unwrap();
        Fixture { model, plant, start, base }
    }

    pub(crate) fn problem(f: &Fixture, horizon_s: f64) -> Problem<'_> {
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

    pub(crate) fn search(p: &Problem, alg: Algorithm, population: usize, generations: usize) -> Search {
        let ga = GaConfig { population, generations, ..Default::default() };
        let cfg = OptimizeConfig { ga: ga.clone(), ..Default::default() };
        let start = start_points(&cfg, Init::HandTuned, &p.genome, &[p.genome.encode(&p.base)], 11);
        Search::new(alg, 11, ga, CmaesConfig::default(), start)
    }

    /// `run_search` without a callback.
    pub(crate) fn run(p: &Problem, s: Search) -> Outcome {
        run_search(p, s, |_| Ok::<(), ()>(())).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use crate::optim::Algorithm;

    /// Same seed, 1 and 2 worker threads: bit-identical best parameters and histories, for both
    /// algorithms (the candidates are drawn serially; only the evaluations run in parallel).
    #[test]
    fn same_seed_gives_identical_results_on_one_and_two_threads() {
        let f = fixture();
        let p = problem(&f, 0.3);
        for alg in [Algorithm::Ga, Algorithm::Cmaes] {
            let run_on = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| run(&p, search(&p, alg, 6, 2)).search)
            };
            let (a, b) = (run_on(1), run_on(2));
            assert_eq!(a.best_x, b.best_x, "{alg:?}");
            assert_eq!(a.history, b.history, "{alg:?}");
            assert_eq!(a.best_f.to_bits(), b.best_f.to_bits());
        }
    }

    /// The GA improves on the hand-tuned start on the real problem (0.6 s horizon, 10 × 6
    /// generations): the best criterion falls, the best-so-far never rises, and the best motion
    /// still propels the chair through a completed cycle.
    #[test]
    fn ga_improves_on_the_hand_tuned_set() {
        let f = fixture();
        let p = problem(&f, 0.6);
        let out = run(&p, search(&p, Algorithm::Ga, 10, 6));
        let h = &out.search.history;
        let start = p.evaluate(&p.genome.encode(&p.base)).fitness;
        assert!(h[0].best <= start);
        assert!(out.search.best_f < start, "{} vs hand-tuned {start}", out.search.best_f);
        assert!(h.windows(2).all(|w| w[1].best_so_far <= w[0].best_so_far));
        assert!(out.best.cycles >= 1 && out.best.distance_m > 0.02, "{:?}", out.best);
        assert_eq!(out.best.fitness, out.search.best_f);
    }

    /// The fitness path's push share and mean wheel rate agree with the recorded trajectory of the
    /// same parameters, counted sample by sample from its `phase` and `wheel_angle` channels; the
    /// replay metrics of that trajectory agree too.
    #[test]
    fn push_share_and_wheel_rate_match_the_recorded_trajectory() {
        use crate::sim::controller::Controller;
        use crate::sim::plant::Plant;
        let f = fixture();
        let p = problem(&f, 2.0);
        let e = p.evaluate_params(f.base.clone());
        let mut plant = Plant::new(&f.model, f.plant.clone()).unwrap();
        let mut ctrl = Controller::new(&f.model, f.base.clone()).unwrap();
        let mut st = f.start.clone();
        let r = crate::sim::run::simulate(&mut plant, &mut ctrl, &mut st, 2.0, 1).unwrap();
        let phase = r.trajectory.scalar("phase").unwrap();
        let wheel = r.trajectory.scalar("wheel_angle").unwrap();
        // Onsets in the recording: samples are the states after each step, so sample k holds the
        // phase the controller chose at step k.
        let on: Vec<usize> = (0..phase.len()).filter(|&i| phase[i] == 1.0 && (i == 0 || phase[i - 1] == 0.0)).collect();
        assert!(on.len() >= 3, "{e:?}");
        let (a, b) = (on[0], on[on.len() - 1]);
        let share = phase[a..b].iter().filter(|&&v| v == 1.0).count() as f64 / (b - a) as f64;
        assert!((e.push_fraction - share).abs() < 2.0 / (b - a) as f64, "{} vs {share}", e.push_fraction);
        assert!(share > 0.2 && share < 0.8);
        let mean_rate = (wheel[wheel.len() - 1] - f.start.wheel_angle) / 2.0;
        assert!((e.mean_wheel_rate_rad_s - mean_rate).abs() < 0.01 * mean_rate.abs() + 1e-3, "{e:?} vs {mean_rate}");
        let m = super::replay_metrics(&r.trajectory);
        assert!((m.push_percent / 100.0 - share).abs() < 1e-12);
        assert_eq!(m.cycles, on.len() - 1);
        assert!(!m.stalled);
    }
}
