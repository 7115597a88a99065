//! Search for controller parameters (the paper's section III.C): the genes ([`genome`]), the
//! objective ([`problem`]), a real-coded GA ([`ga`]) and CMA-ES with IPOP restarts ([`cmaes`]),
//! driven one generation at a time by [`Search`] so a run records every generation, can be
//! checkpointed after each and resumed to the identical result; one subject's set-up, search and
//! replay ([`setup`]), the chair-setting sweep ([`tune`]) and the `[optimize]` section
//! ([`config`]).
//!
//! Determinism: every random draw comes from [`generation_rng`] (ChaCha8, the run's seed, one
//! stream per generation); candidates are generated serially and evaluated as a batch by the
//! caller (in parallel with rayon, results kept in candidate order), so the same seed gives
//! bit-identical results whatever the thread count.
//!
//! Errors: each section's `validate()` returns a [`crate::settings::SettingError`] keyed by its
//! pipeline.toml key (`optimize.ga.population`); what fails beyond a section check is an
//! [`OptimError`]. An evaluation itself never fails: a diverged or invalid simulation is scored
//! ([`problem::Evaluation::diverged`]).

pub mod cmaes;
pub mod config;
pub mod ga;
pub mod genome;
pub mod problem;
pub mod scenario;
pub mod setup;
pub mod tune;

pub use config::{Init, OptimizeConfig};
pub use tune::TuneConfig;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Why a search cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum OptimError {
    /// A section of `[optimize]` does not validate.
    #[error(transparent)]
    Setting(#[from] crate::settings::SettingError),
    /// The chair or the start posture of a set-up cannot be built.
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    /// Warm-start parameters with another gene count than `[optimize.genes]` gives now.
    #[error("the optimize stage's best has {best} genes, [optimize.genes] now gives {genes}: rerun optimize")]
    GeneCount { best: usize, genes: usize },
}

/// The generator of generation `stream` of a run seeded with `seed`.
pub fn generation_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Search algorithm.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    Ga,
    Cmaes,
}

impl Algorithm {
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Ga => "ga",
            Algorithm::Cmaes => "cmaes",
        }
    }
}

/// One generation's statistics (fitness in the objective's unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GenerationRecord {
    /// 0 = the initial population (GA) / the start mean (CMA-ES).
    pub generation: usize,
    /// CMA-ES restart (0 for the GA).
    pub restart: usize,
    /// Objective evaluations so far.
    pub evaluations: usize,
    /// Best fitness seen so far.
    pub best_so_far: f64,
    /// Best, mean and worst fitness of this generation's candidates.
    pub best: f64,
    pub mean: f64,
    pub worst: f64,
    /// CMA-ES step size after the generation (None for the GA).
    pub sigma: Option<f64>,
}

/// A search in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SearchState {
    /// Not started: the initial population or mean is evaluated by the first step.
    Start,
    Ga(ga::GaState),
    Cmaes(Box<cmaes::CmaesState>),
}

/// A search: algorithm, settings, state and history (serialisable as a checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Search {
    pub algorithm: Algorithm,
    pub seed: u64,
    pub ga: ga::GaConfig,
    pub cmaes: cmaes::CmaesConfig,
    /// Evaluation budget (the GA's population · (generations + 1) unless configured).
    pub budget: usize,
    /// The GA's initial population / CMA-ES's start mean (first entry).
    pub initial: Vec<Vec<f64>>,
    pub state: SearchState,
    pub history: Vec<GenerationRecord>,
    pub best_x: Vec<f64>,
    pub best_f: f64,
}

fn stats(f: &[f64]) -> (f64, f64, f64) {
    let best = f.iter().cloned().fold(f64::INFINITY, f64::min);
    let worst = f.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    (best, f.iter().sum::<f64>() / f.len().max(1) as f64, worst)
}

/// Evaluates a batch of unit vectors, results in input order.
pub type BatchEval<'a> = dyn Fn(&[Vec<f64>]) -> Vec<f64> + Sync + 'a;

impl Search {
    /// A new search from `initial` (the GA's population, or CMA-ES's start mean = `initial[0]`).
    pub fn new(
        algorithm: Algorithm,
        seed: u64,
        ga: ga::GaConfig,
        cmaes: cmaes::CmaesConfig,
        initial: Vec<Vec<f64>>,
    ) -> Self {
        let ga_budget = ga.population * (ga.generations + 1);
        let budget = match algorithm {
            Algorithm::Ga => ga_budget,
            Algorithm::Cmaes if cmaes.max_evaluations > 0 => cmaes.max_evaluations,
            Algorithm::Cmaes => ga_budget,
        };
        Search {
            algorithm,
            seed,
            ga,
            cmaes,
            budget,
            initial,
            state: SearchState::Start,
            history: Vec::new(),
            best_x: Vec::new(),
            best_f: f64::INFINITY,
        }
    }

    /// Objective evaluations so far.
    pub fn evaluations(&self) -> usize {
        self.history.last().map_or(0, |r| r.evaluations)
    }

    /// True when the budget (or, for the GA, the generations; for CMA-ES, the restarts) is spent,
    /// or the stop rule holds ([`Search::stalled`]).
    pub fn done(&self) -> bool {
        let spent = match &self.state {
            SearchState::Start => return false,
            SearchState::Ga(s) => s.generation >= self.ga.generations,
            SearchState::Cmaes(s) => s.exhausted || s.evaluations >= self.budget,
        };
        spent || self.stalled()
    }

    /// The stop rule of `[optimize.ga]` (`stop_window`, `stop_rel_improvement`,
    /// `stop_min_generations`): the best-so-far improved by less than the relative amount over the
    /// last window of generations. Always false with `stop_window = 0`.
    pub fn stalled(&self) -> bool {
        let (w, h) = (self.ga.stop_window, &self.history);
        if w == 0 || h.len() <= w.max(self.ga.stop_min_generations) {
            return false;
        }
        let (old, new) = (h[h.len() - 1 - w].best_so_far, h[h.len() - 1].best_so_far);
        old.is_finite() && new.is_finite() && old - new <= self.ga.stop_rel_improvement * old.abs()
    }

    /// Why the search ended (for the reports): the stop rule, the generation cap or the budget.
    pub fn stop_reason(&self) -> String {
        let gens = self.history.last().map_or(0, |r| r.generation);
        if self.stalled() {
            format!(
                "stopped at generation {gens}: best improved by less than {:.2} % over the last {} generations",
                100.0 * self.ga.stop_rel_improvement,
                self.ga.stop_window
            )
        } else {
            match self.algorithm {
                Algorithm::Ga => format!("generation cap ({gens} of {})", self.ga.generations),
                Algorithm::Cmaes => format!("budget or restarts spent after {} evaluations", self.evaluations()),
            }
        }
    }

    fn record(&mut self, generation: usize, restart: usize, evaluations: usize, f: &[f64], sigma: Option<f64>) {
        let (best, mean, worst) = stats(f);
        let best_so_far = self.history.last().map_or(best, |r| r.best_so_far.min(best));
        self.history.push(GenerationRecord { generation, restart, evaluations, best_so_far, best, mean, worst, sigma });
    }

    /// Runs one generation (the first call evaluates the initial population / mean).
    pub fn step(&mut self, eval: &BatchEval) {
        match std::mem::replace(&mut self.state, SearchState::Start) {
            SearchState::Start => match self.algorithm {
                Algorithm::Ga => {
                    let pop = self.initial.clone();
                    let fit = eval(&pop);
                    let s = ga::GaState::new(pop, fit);
                    let b = s.best();
                    self.best_x = s.population[b].clone();
                    self.best_f = s.fitness[b];
                    let f = s.fitness.clone();
                    self.record(0, 0, s.evaluations, &f, None);
                    self.state = SearchState::Ga(s);
                }
                Algorithm::Cmaes => {
                    // Generation 0 evaluates the start mean itself (as the GA's initial population
                    // holds its start point), so both searches start from the same best.
                    let x0 = cmaes::clip(self.initial.first().map_or(&[][..], Vec::as_slice));
                    let f0 = eval(std::slice::from_ref(&x0));
                    let mut s = cmaes::CmaesState::new(&self.cmaes, &x0);
                    s.evaluations = f0.len();
                    s.best_f = f0.first().copied();
                    s.best_x = x0.clone();
                    self.best_x = x0;
                    self.best_f = s.best_f.unwrap_or(f64::INFINITY);
                    self.record(0, 0, s.evaluations, &f0, Some(s.sigma));
                    self.state = SearchState::Cmaes(Box::new(s));
                }
            },
            SearchState::Ga(mut s) => {
                let (cand, elite_fit) = s.offspring(&self.ga, self.seed);
                let k = elite_fit.len();
                let mut fit = elite_fit;
                fit.extend(eval(&cand[k..]));
                let new = cand.len() - k;
                let gen_f: Vec<f64> = fit[k..].to_vec();
                s.advance(cand, fit, new);
                let b = s.best();
                if s.fitness[b] < self.best_f {
                    self.best_f = s.fitness[b];
                    self.best_x = s.population[b].clone();
                }
                let all = s.fitness.clone();
                self.record(s.generation, 0, s.evaluations, if gen_f.is_empty() { &all } else { &gen_f }, None);
                self.state = SearchState::Ga(s);
            }
            SearchState::Cmaes(mut s) => {
                let xs = s.ask(self.seed);
                let clipped: Vec<Vec<f64>> = xs.iter().map(|x| cmaes::clip(x)).collect();
                let f = eval(&clipped);
                let restart = s.restart;
                let generation = s.generation + 1;
                s.tell(&self.cmaes, &xs, &f);
                if let Some(b) = s.best_f
                    && b < self.best_f
                {
                    self.best_f = b;
                    self.best_x = s.best_x.clone();
                }
                let sigma = Some(s.sigma);
                let ev = s.evaluations;
                self.record(generation, restart, ev, &f, sigma);
                self.state = SearchState::Cmaes(s);
            }
        }
    }

    /// Evaluations at which the best-so-far first reached `target` (None if never).
    pub fn evaluations_to_reach(&self, target: f64) -> Option<usize> {
        self.history.iter().find(|r| r.best_so_far <= target).map(|r| r.evaluations)
    }
}

/// The GA's initial population: `seed_point` itself, then points drawn around it with SD `spread`
/// (unit-cube units, clipped), or uniformly when `seed_point` is None.
pub fn initial_population(d: usize, size: usize, seed_point: Option<&[f64]>, spread: f64, seed: u64) -> Vec<Vec<f64>> {
    use rand::RngExt;
    let mut rng = generation_rng(seed, 0);
    (0..size)
        .map(|i| match seed_point {
            Some(p) if i == 0 => p.to_vec(),
            Some(p) => p
                .iter()
                .map(|v| (v + spread * rng.sample::<f64, _>(rand_distr::StandardNormal)).clamp(0.0, 1.0))
                .collect(),
            None => (0..d).map(|_| rng.random::<f64>()).collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every section check names the full pipeline.toml key, the value and the allowed range.
    #[test]
    fn section_checks_name_their_pipeline_toml_keys() {
        let e = ga::GaConfig { population: 1, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.key, "optimize.ga.population");
        assert_eq!(e.to_string(), "optimize.ga.population: 1 must be within 2..100000");
        let e = cmaes::CmaesConfig { sigma0: 2.0, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.key, "optimize.cmaes.sigma0");
        assert!(e.message.contains('2'), "{e}");
        let e = problem::ObjectiveConfig { penalty: -1.0, ..Default::default() }.validate().unwrap_err();
        assert_eq!((e.key.as_str(), e.message.as_str()), ("optimize.objective.penalty", "-1 must be > 0"));
        let mut genes = genome::GeneConfig::default();
        genes.k.hi = 1.0;
        let e = genes.validate().unwrap_err();
        assert_eq!(e.key, "optimize.genes.k");
        assert!(e.message.contains("log scale"), "{e}");
        assert!(genome::GeneConfig::default().validate().is_ok());
    }

    /// A search checkpointed (serde_json) after every generation and resumed from the text gives
    /// the same history and best point as one run straight through, for both algorithms.
    #[test]
    fn checkpointed_search_resumes_to_the_identical_result() {
        let f = |xs: &[Vec<f64>]| -> Vec<f64> {
            xs.iter().map(|x| x.iter().enumerate().map(|(i, v)| (i + 1) as f64 * (v - 0.37).powi(2)).sum()).collect()
        };
        for alg in [Algorithm::Ga, Algorithm::Cmaes] {
            let ga = ga::GaConfig { population: 12, generations: 15, ..Default::default() };
            let init = initial_population(6, 12, Some(&[0.5; 6]), 0.1, 3);
            let mut straight = Search::new(alg, 3, ga.clone(), cmaes::CmaesConfig::default(), init.clone());
            while !straight.done() {
                straight.step(&f);
            }
            let mut resumed = Search::new(alg, 3, ga, cmaes::CmaesConfig::default(), init);
            while !resumed.done() {
                resumed.step(&f);
                let text = serde_json::to_string(&resumed).unwrap();
                resumed = serde_json::from_str(&text).unwrap();
            }
            assert_eq!(straight, resumed, "{alg:?}");
            let first = straight.history[0].best;
            assert!(straight.best_f < 0.5 * first, "{alg:?} {} from {first}", straight.best_f);
            let h = &straight.history;
            assert!(h.windows(2).all(|w| w[1].best_so_far <= w[0].best_so_far));
            assert!(straight.evaluations() >= 12 * 16 - 2 * 15 || alg == Algorithm::Cmaes);
        }
    }

    /// The stop rule: on a function the GA cannot improve (constant) the search ends after
    /// `stop_min_generations` + a window; on one it keeps improving it runs to the generation cap;
    /// with `stop_window = 0` it always runs to the cap.
    #[test]
    fn stop_rule_ends_a_stalled_search_and_not_an_improving_one() {
        let flat = |xs: &[Vec<f64>]| -> Vec<f64> { xs.iter().map(|_| 1.0).collect() };
        let bowl = |xs: &[Vec<f64>]| -> Vec<f64> {
            xs.iter().map(|x| x.iter().map(|v| (v - 0.37).powi(2)).sum::<f64>() + 1e-9).collect()
        };
        let ga = ga::GaConfig {
            population: 12,
            generations: 60,
            stop_window: 5,
            stop_rel_improvement: 0.01,
            stop_min_generations: 10,
            ..Default::default()
        };
        let init = initial_population(6, 12, None, 0.0, 4);
        let run = |ga: ga::GaConfig, f: &BatchEval| {
            let mut s = Search::new(Algorithm::Ga, 4, ga, cmaes::CmaesConfig::default(), init.clone());
            while !s.done() {
                s.step(f);
            }
            s
        };
        let s = run(ga.clone(), &flat);
        assert_eq!(s.history.last().unwrap().generation, 10, "{}", s.stop_reason());
        assert!(s.stop_reason().starts_with("stopped at generation 10"), "{}", s.stop_reason());
        let s = run(ga::GaConfig { stop_window: 0, ..ga.clone() }, &flat);
        assert_eq!(s.history.last().unwrap().generation, 60);
        // A bowl from a uniform start keeps improving by more than 1 % per 5 generations for a while;
        // the search must not stop at the first check, and ends by the rule or the cap.
        let s = run(ga, &bowl);
        let g = s.history.last().unwrap().generation;
        assert!(g > 10, "stopped at {g}: {}", s.stop_reason());
    }
}
