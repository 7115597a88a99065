//! Real-coded genetic algorithm on the unit hypercube, as the paper searches its controller
//! parameters (population 30): tournament selection, SBX (Deb & Agrawal 1995, bounded form of
//! Deb & Beyer 2001) or BLX-α crossover, polynomial (Deb & Goyal 1996, bounded) or Gaussian
//! mutation, and elitism (the best `elites` individuals pass unchanged).
//!
//! The algorithm is an explicit state ([`GaState`]) advanced one generation at a time, so a run can
//! be checkpointed and resumed exactly. Every random draw of generation g comes from ChaCha8
//! seeded with `seed` on stream g ([`super::generation_rng`]): the offspring of a generation depend
//! only on the seed, the generation number and the population, never on the thread count (the
//! caller evaluates a batch in any order; results are matched by index).
//!
//! Ties in fitness are broken by index (a stable sort), so the ranking is deterministic too.

use crate::settings::SettingError;
use serde::{Deserialize, Serialize};

/// Crossover operator.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Crossover {
    /// Simulated binary crossover with distribution index `sbx_eta`.
    #[default]
    Sbx,
    /// Blend crossover BLX-α with `blend_alpha`.
    Blend,
}

/// Mutation operator.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mutation {
    /// Bounded polynomial mutation with distribution index `mutation_eta`.
    #[default]
    Polynomial,
    /// Gaussian noise of SD `gaussian_sigma` (unit-cube units), clipped to the bounds.
    Gaussian,
}

/// The `[optimize.ga]` section.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GaConfig {
    /// Individuals per generation (default 30, the paper's).
    pub population: usize,
    /// Generations after the initial one (default 100).
    pub generations: usize,
    /// Tournament size (default 2).
    pub tournament: usize,
    pub crossover: Crossover,
    /// Probability that a selected pair is crossed (default 0.9).
    pub crossover_prob: f64,
    /// SBX distribution index (default 15).
    pub sbx_eta: f64,
    /// BLX-α (default 0.5).
    pub blend_alpha: f64,
    pub mutation: Mutation,
    /// Per-gene mutation probability; 0 = 1/d (default 0).
    pub mutation_prob: f64,
    /// Polynomial mutation distribution index (default 20).
    pub mutation_eta: f64,
    /// Gaussian mutation SD in unit-cube units (default 0.05).
    pub gaussian_sigma: f64,
    /// Best individuals copied unchanged into the next generation (default 2).
    pub elites: usize,
    /// Stop rule (for either algorithm, on its history): stop once the best-so-far improved by
    /// less than `stop_rel_improvement` (relative) over the last `stop_window` generations, but
    /// not before `stop_min_generations`; `generations` stays the cap. 0 = off (default 0).
    pub stop_window: usize,
    /// Relative improvement over the window below which the search stops (default 0.005).
    pub stop_rel_improvement: f64,
    /// Generations before the stop rule applies (default 30).
    pub stop_min_generations: usize,
}

impl Default for GaConfig {
    fn default() -> Self {
        GaConfig {
            population: 30,
            generations: 100,
            tournament: 2,
            crossover: Crossover::Sbx,
            crossover_prob: 0.9,
            sbx_eta: 15.0,
            blend_alpha: 0.5,
            mutation: Mutation::Polynomial,
            mutation_prob: 0.0,
            mutation_eta: 20.0,
            gaussian_sigma: 0.05,
            elites: 2,
            stop_window: 0,
            stop_rel_improvement: 0.005,
            stop_min_generations: 30,
        }
    }
}

impl GaConfig {
    /// Checks the `[optimize.ga]` section; the error's key is the full pipeline.toml key.
    pub fn validate(&self) -> Result<(), SettingError> {
        let bad = |k: &str, message: String| Err(SettingError::new(format!("optimize.ga.{k}"), message));
        if !(2..=100_000).contains(&self.population) {
            return bad("population", format!("{} must be within 2..100000", self.population));
        }
        if self.generations > 1_000_000 {
            return bad("generations", format!("{} must be <= 1000000", self.generations));
        }
        if self.tournament < 1 || self.tournament > self.population {
            return bad(
                "tournament",
                format!("{} must be within 1..population ({})", self.tournament, self.population),
            );
        }
        if self.elites >= self.population {
            return bad("elites", format!("{} must be < population ({})", self.elites, self.population));
        }
        for (k, v) in [
            ("crossover_prob", self.crossover_prob),
            ("mutation_prob", self.mutation_prob),
            ("stop_rel_improvement", self.stop_rel_improvement),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(k, format!("{v} must be within 0..1"));
            }
        }
        for (k, v) in [
            ("sbx_eta", self.sbx_eta),
            ("mutation_eta", self.mutation_eta),
            ("blend_alpha", self.blend_alpha),
            ("gaussian_sigma", self.gaussian_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("{v} must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// The population after a generation was evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaState {
    /// Generations completed after the initial one.
    pub generation: usize,
    pub population: Vec<Vec<f64>>,
    pub fitness: Vec<f64>,
    /// Objective evaluations so far (elites are not re-evaluated).
    pub evaluations: usize,
}

/// Indices of `fitness` from best (lowest) to worst; NaN last; ties by index.
pub fn ranking(fitness: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..fitness.len()).collect();
    idx.sort_by(|&a, &b| fitness[a].total_cmp(&fitness[b]).then(a.cmp(&b)));
    idx
}

impl GaState {
    /// The evaluated initial population.
    pub fn new(population: Vec<Vec<f64>>, fitness: Vec<f64>) -> Self {
        let evaluations = fitness.len();
        GaState { generation: 0, population, fitness, evaluations }
    }

    /// Index of the best individual.
    pub fn best(&self) -> usize {
        ranking(&self.fitness).first().copied().unwrap_or(0)
    }

    /// The offspring of the next generation, the elites (copied) first. Returns the candidates and
    /// how many leading ones are elites (their fitness is known: `self.fitness` in rank order).
    pub fn offspring(&self, cfg: &GaConfig, seed: u64) -> (Vec<Vec<f64>>, Vec<f64>) {
        use rand::RngExt;
        let mut rng = super::generation_rng(seed, self.generation as u64 + 1);
        let d = self.population.first().map_or(0, Vec::len);
        let n = cfg.population;
        let rank = ranking(&self.fitness);
        let elites = cfg.elites.min(rank.len());
        let mut next: Vec<Vec<f64>> = rank[..elites].iter().map(|&i| self.population[i].clone()).collect();
        let elite_fitness: Vec<f64> = rank[..elites].iter().map(|&i| self.fitness[i]).collect();
        let pm = if cfg.mutation_prob > 0.0 { cfg.mutation_prob } else { 1.0 / d.max(1) as f64 };
        let tournament = |rng: &mut rand_chacha::ChaCha8Rng| {
            let mut best = rng.random_range(0..self.population.len());
            for _ in 1..cfg.tournament {
                let c = rng.random_range(0..self.population.len());
                if self.fitness[c].total_cmp(&self.fitness[best]).then(c.cmp(&best)).is_lt() {
                    best = c;
                }
            }
            best
        };
        while next.len() < n {
            let (a, b) = (tournament(&mut rng), tournament(&mut rng));
            let (mut c1, mut c2) = (self.population[a].clone(), self.population[b].clone());
            if rng.random::<f64>() < cfg.crossover_prob {
                match cfg.crossover {
                    Crossover::Sbx => sbx(&mut c1, &mut c2, cfg.sbx_eta, &mut rng),
                    Crossover::Blend => blend(&mut c1, &mut c2, cfg.blend_alpha, &mut rng),
                }
            }
            for c in [&mut c1, &mut c2] {
                match cfg.mutation {
                    Mutation::Polynomial => polynomial_mutation(c, pm, cfg.mutation_eta, &mut rng),
                    Mutation::Gaussian => gaussian_mutation(c, pm, cfg.gaussian_sigma, &mut rng),
                }
            }
            next.push(c1);
            if next.len() < n {
                next.push(c2);
            }
        }
        (next, elite_fitness)
    }

    /// Replaces the population by the evaluated offspring (`fitness` for every candidate; the
    /// elites' entries are theirs), counting `new_evaluations`.
    pub fn advance(&mut self, population: Vec<Vec<f64>>, fitness: Vec<f64>, new_evaluations: usize) {
        self.population = population;
        self.fitness = fitness;
        self.generation += 1;
        self.evaluations += new_evaluations;
    }
}

/// Bounded SBX on [0, 1] per gene with probability 1/2 (Deb & Beyer 2001).
pub fn sbx(c1: &mut [f64], c2: &mut [f64], eta: f64, rng: &mut impl rand::Rng) {
    use rand::RngExt;
    for i in 0..c1.len().min(c2.len()) {
        if rng.random::<f64>() > 0.5 {
            continue;
        }
        let (x1, x2) = (c1[i].min(c2[i]), c1[i].max(c2[i]));
        if x2 - x1 < 1e-14 {
            continue;
        }
        let u = rng.random::<f64>();
        let child = |beta: f64| {
            let alpha = 2.0 - beta.powf(-(eta + 1.0));
            if u <= 1.0 / alpha {
                (u * alpha).powf(1.0 / (eta + 1.0))
            } else {
                (1.0 / (2.0 - u * alpha)).powf(1.0 / (eta + 1.0))
            }
        };
        // Spread factors limited by the lower (0) and the upper (1) bound.
        let beta_lo = 1.0 + 2.0 * x1 / (x2 - x1);
        let beta_hi = 1.0 + 2.0 * (1.0 - x2) / (x2 - x1);
        let y1 = 0.5 * ((x1 + x2) - child(beta_lo) * (x2 - x1));
        let y2 = 0.5 * ((x1 + x2) + child(beta_hi) * (x2 - x1));
        let (y1, y2) = (y1.clamp(0.0, 1.0), y2.clamp(0.0, 1.0));
        if rng.random::<f64>() < 0.5 {
            (c1[i], c2[i]) = (y2, y1);
        } else {
            (c1[i], c2[i]) = (y1, y2);
        }
    }
}

/// BLX-α: each child gene uniform in [min − α I, max + α I], I = |x1 − x2|, clipped to [0, 1].
pub fn blend(c1: &mut [f64], c2: &mut [f64], alpha: f64, rng: &mut impl rand::Rng) {
    use rand::RngExt;
    for i in 0..c1.len().min(c2.len()) {
        let (lo, hi) = (c1[i].min(c2[i]), c1[i].max(c2[i]));
        let w = hi - lo;
        let (a, b) = (lo - alpha * w, hi + alpha * w);
        c1[i] = (a + rng.random::<f64>() * (b - a)).clamp(0.0, 1.0);
        c2[i] = (a + rng.random::<f64>() * (b - a)).clamp(0.0, 1.0);
    }
}

/// Bounded polynomial mutation on [0, 1] (Deb & Goyal 1996, as in NSGA-II), each gene with
/// probability `pm`.
pub fn polynomial_mutation(c: &mut [f64], pm: f64, eta: f64, rng: &mut impl rand::Rng) {
    use rand::RngExt;
    for x in c.iter_mut() {
        if rng.random::<f64>() >= pm {
            continue;
        }
        let (d1, d2) = (*x, 1.0 - *x);
        let u = rng.random::<f64>();
        let p = 1.0 / (eta + 1.0);
        let dq = if u < 0.5 {
            let v = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1).powf(eta + 1.0);
            v.powf(p) - 1.0
        } else {
            let v = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2).powf(eta + 1.0);
            1.0 - v.powf(p)
        };
        *x = (*x + dq).clamp(0.0, 1.0);
    }
}

/// Gaussian mutation: each gene with probability `pm` gets N(0, σ²), clipped to [0, 1].
pub fn gaussian_mutation(c: &mut [f64], pm: f64, sigma: f64, rng: &mut impl rand::Rng) {
    use rand::RngExt;
    for x in c.iter_mut() {
        if rng.random::<f64>() < pm {
            let z: f64 = rng.sample(rand_distr::StandardNormal);
            *x = (*x + sigma * z).clamp(0.0, 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::generation_rng;

    /// Runs the GA on `f` (serial evaluation) and returns the final state.
    fn run(cfg: &GaConfig, d: usize, seed: u64, f: impl Fn(&[f64]) -> f64) -> GaState {
        use rand::RngExt;
        let mut rng = generation_rng(seed, 0);
        let pop: Vec<Vec<f64>> = (0..cfg.population).map(|_| (0..d).map(|_| rng.random::<f64>()).collect()).collect();
        let fit = pop.iter().map(|x| f(x)).collect();
        let mut s = GaState::new(pop, fit);
        for _ in 0..cfg.generations {
            let (cand, elite_fit) = s.offspring(cfg, seed);
            let mut fit = elite_fit.clone();
            fit.extend(cand[elite_fit.len()..].iter().map(|x| f(x)));
            let new = cand.len() - elite_fit.len();
            s.advance(cand, fit, new);
        }
        s
    }

    /// Sphere centred at 0.3 in 10-D: the GA gets within 1e-3 of the optimum in 200 generations,
    /// the best fitness never worsens (elitism), and the same seed gives the same result.
    #[test]
    fn ga_minimises_a_shifted_sphere_monotonically_and_reproducibly() {
        let f = |x: &[f64]| x.iter().map(|v| (v - 0.3).powi(2)).sum::<f64>();
        let cfg = GaConfig { generations: 200, ..Default::default() };
        let s = run(&cfg, 10, 7, f);
        let best = s.fitness[s.best()];
        assert!(best < 1e-3, "best {best}");
        assert_eq!(s.evaluations, 30 + 200 * 28);
        let again = run(&cfg, 10, 7, f);
        assert_eq!(again, s);
        let other = run(&cfg, 10, 8, f);
        assert_ne!(other.population, s.population);
        // Monotone best: rerun generation by generation.
        let mut last = f64::INFINITY;
        for g in [0, 1, 5, 20, 50] {
            let c = GaConfig { generations: g, ..cfg.clone() };
            let b = run(&c, 10, 7, f);
            let v = b.fitness[b.best()];
            assert!(v <= last);
            last = v;
        }
        // Blend crossover + Gaussian mutation also converge.
        let c = GaConfig { crossover: Crossover::Blend, mutation: Mutation::Gaussian, ..cfg };
        let b = run(&c, 10, 7, f);
        assert!(b.fitness[b.best()] < 1e-2, "{}", b.fitness[b.best()]);
    }

    /// SBX is mean-preserving for each gene pair when no bound is near (children symmetric about
    /// the parents' midpoint), and polynomial mutation keeps genes inside [0, 1].
    #[test]
    fn operators_respect_their_invariants() {
        let mut rng = generation_rng(1, 1);
        for _ in 0..1000 {
            let mut a = vec![0.45, 0.2, 0.9];
            let mut b = vec![0.55, 0.25, 0.95];
            sbx(&mut a, &mut b, 15.0, &mut rng);
            assert!((a[0] + b[0] - 1.0).abs() < 1e-12 || a[0] == 0.0 || b[0] == 1.0);
            let mut c = vec![0.0, 1.0, 0.5];
            polynomial_mutation(&mut c, 1.0, 20.0, &mut rng);
            assert!(c.iter().all(|v| (0.0..=1.0).contains(v)));
        }
        assert_eq!(ranking(&[3.0, f64::NAN, 1.0, 1.0]), vec![2, 3, 0, 1]);
    }
}
