//! CMA-ES (Hansen & Ostermeier 2001; the settings of Hansen's tutorial, arXiv:1604.00772, with
//! weights for the μ = ⌊λ/2⌋ best) on the unit hypercube, with IPOP restarts (Auger & Hansen
//! 2005): when a run stalls the population doubles (`pop_factor`) and the search restarts with
//! the initial step size from the best point found so far.
//!
//! Default λ = 4 + ⌊3 ln n⌋. Bounds: candidates may leave [0, 1]^n; the objective is evaluated
//! at the nearest point of the box and the squared distance to it is added with weight
//! `boundary_weight` · (1 + |median fitness|) (a projection-and-penalty scheme, Hansen's
//! "boundary handling" in its simplest form), so the distribution is pulled back inside.
//!
//! Stopping a restart (any of): the best fitness of the last 10 + ⌈30 n / λ⌉ generations spans
//! less than `tol_fun`; σ · max(√diag C) < `tol_x`; the condition number of C exceeds 1e14.
//!
//! Like [`super::ga`], the state is explicit and every draw of generation g comes from ChaCha8 on
//! stream g, so runs are reproducible and resumable whatever the thread count.

use crate::settings::SettingError;
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// The `[optimize.cmaes]` section.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CmaesConfig {
    /// Offspring per generation of the first run; 0 = 4 + ⌊3 ln n⌋ (default 0).
    pub lambda: usize,
    /// Initial step size in unit-cube units (default 0.01: every gene moves at once, so the step
    /// per gene is well below the GA's single-gene mutations).
    pub sigma0: f64,
    /// Restarts after the first run (default 4).
    pub restarts: usize,
    /// Population growth per restart (default 2).
    pub pop_factor: f64,
    /// Evaluation budget; 0 = the GA's (population · (generations + 1)) (default 0).
    pub max_evaluations: usize,
    pub tol_fun: f64,
    pub tol_x: f64,
    /// Weight of the squared distance outside the box (default 10).
    pub boundary_weight: f64,
    /// sep-CMA-ES (Ros & Hansen 2008): a diagonal covariance with learning rates × (n + 2)/3, fast
    /// variance learning in high dimension (default true: with the 86 genes of the mirrored
    /// arms the full covariance's rank-one rate c1 ≈ 2/n² learns next to nothing within the GA's
    /// 2830-evaluation budget; `false` gives the full CMA-ES).
    pub diagonal: bool,
}

impl Default for CmaesConfig {
    fn default() -> Self {
        CmaesConfig {
            lambda: 0,
            sigma0: 0.01,
            restarts: 4,
            pop_factor: 2.0,
            max_evaluations: 0,
            tol_fun: 1e-9,
            tol_x: 1e-9,
            boundary_weight: 10.0,
            diagonal: true,
        }
    }
}

impl CmaesConfig {
    /// Checks the `[optimize.cmaes]` section; the error's key is the full pipeline.toml key.
    pub fn validate(&self) -> Result<(), SettingError> {
        let bad = |k: &str, message: String| Err(SettingError::new(format!("optimize.cmaes.{k}"), message));
        if !(self.sigma0.is_finite() && self.sigma0 > 0.0 && self.sigma0 <= 1.0) {
            return bad("sigma0", format!("{} must be within 0..1 (> 0)", self.sigma0));
        }
        if !(self.pop_factor.is_finite() && self.pop_factor >= 1.0) {
            return bad("pop_factor", format!("{} must be >= 1", self.pop_factor));
        }
        if self.lambda == 1 || self.lambda > 100_000 {
            return bad("lambda", format!("{} must be 0 (default) or 2..100000", self.lambda));
        }
        for (k, v) in [("tol_fun", self.tol_fun), ("tol_x", self.tol_x), ("boundary_weight", self.boundary_weight)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("{v} must be finite and >= 0"));
            }
        }
        Ok(())
    }

    /// λ of the first run for dimension n.
    pub fn lambda0(&self, n: usize) -> usize {
        if self.lambda >= 2 { self.lambda } else { 4 + (3.0 * (n.max(1) as f64).ln()).floor() as usize }
    }
}

/// Strategy parameters for (n, λ).
struct Strategy {
    mu: usize,
    weights: Vec<f64>,
    mueff: f64,
    cs: f64,
    ds: f64,
    cc: f64,
    c1: f64,
    cmu: f64,
    chi_n: f64,
}

impl Strategy {
    fn new(n: usize, lambda: usize, diagonal: bool) -> Self {
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu).map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln()).collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let ds = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let (c1, cmu) = if diagonal {
            let f = (nf + 2.0) / 3.0;
            let c1 = (c1 * f).min(0.5);
            (c1, (cmu * f).min(1.0 - c1))
        } else {
            (c1, cmu)
        };
        Strategy { mu, weights, mueff, cs, ds, cc, c1, cmu, chi_n }
    }
}

/// The search state (serialisable for checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmaesState {
    pub n: usize,
    /// Generations over all restarts (the RNG stream).
    pub generation: usize,
    /// Generations of the current run.
    pub run_generation: usize,
    pub restart: usize,
    pub lambda: usize,
    pub mean: Vec<f64>,
    pub sigma: f64,
    /// Covariance C, row-major n × n.
    pub cov: Vec<f64>,
    /// Eigenvectors B (row-major) and the square roots D of the eigenvalues of C.
    pub basis: Vec<f64>,
    pub scales: Vec<f64>,
    pub pc: Vec<f64>,
    pub ps: Vec<f64>,
    pub evaluations: usize,
    /// Best point (inside the box) and its objective value.
    pub best_x: Vec<f64>,
    pub best_f: Option<f64>,
    /// Best fitness of each recent generation of this run (for `tol_fun`).
    pub recent: Vec<f64>,
    /// Why the last run ended ("" while none has).
    pub last_stop: String,
    /// The last run stopped and no restart was left.
    pub exhausted: bool,
}

/// Nearest point of [0, 1]^n.
pub fn clip(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| v.clamp(0.0, 1.0)).collect()
}

impl CmaesState {
    /// A first run from `x0` (clipped into the box) with the configured σ0 and λ.
    pub fn new(cfg: &CmaesConfig, x0: &[f64]) -> Self {
        let n = x0.len();
        let mut s = CmaesState {
            n,
            generation: 0,
            run_generation: 0,
            restart: 0,
            lambda: cfg.lambda0(n),
            mean: clip(x0),
            sigma: cfg.sigma0,
            cov: Vec::new(),
            basis: Vec::new(),
            scales: Vec::new(),
            pc: Vec::new(),
            ps: Vec::new(),
            evaluations: 0,
            best_x: clip(x0),
            best_f: None,
            recent: Vec::new(),
            last_stop: String::new(),
            exhausted: false,
        };
        s.reset_distribution(cfg.sigma0);
        s
    }

    fn reset_distribution(&mut self, sigma0: f64) {
        let n = self.n;
        let eye = DMatrix::<f64>::identity(n, n);
        self.cov = eye.transpose().as_slice().to_vec();
        self.basis = self.cov.clone();
        self.scales = vec![1.0; n];
        self.pc = vec![0.0; n];
        self.ps = vec![0.0; n];
        self.sigma = sigma0;
        self.run_generation = 0;
        self.recent.clear();
    }

    fn mat(&self, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.n, self.n, v)
    }

    /// The λ candidates of the next generation (they may lie outside the box; evaluate them at
    /// [`clip`]).
    pub fn ask(&self, seed: u64) -> Vec<Vec<f64>> {
        use rand::RngExt;
        let mut rng = super::generation_rng(seed ^ 0xC3A5_C85C_97CB_3127, self.generation as u64);
        let b = self.mat(&self.basis);
        let m = DVector::from_column_slice(&self.mean);
        let d = DVector::from_column_slice(&self.scales);
        (0..self.lambda)
            .map(|_| {
                let z = DVector::from_fn(self.n, |_, _| rng.sample::<f64, _>(rand_distr::StandardNormal));
                let y = &b * d.component_mul(&z);
                (&m + self.sigma * y).as_slice().to_vec()
            })
            .collect()
    }

    /// Updates the distribution with the candidates `xs` (as returned by [`CmaesState::ask`]) and
    /// the objective at their clipped points `f_clipped`; restarts when the run stalls (see the
    /// module docs). Returns the penalised fitness of each candidate.
    pub fn tell(&mut self, cfg: &CmaesConfig, xs: &[Vec<f64>], f_clipped: &[f64]) -> Vec<f64> {
        let n = self.n;
        let lam = xs.len().min(f_clipped.len());
        let mut sorted_f: Vec<f64> = f_clipped[..lam].to_vec();
        sorted_f.sort_by(f64::total_cmp);
        let median = sorted_f.get(lam / 2).copied().unwrap_or(0.0);
        let w = cfg.boundary_weight * (1.0 + median.abs());
        let fit: Vec<f64> = (0..lam)
            .map(|i| {
                let out: f64 = xs[i].iter().map(|v| (v - v.clamp(0.0, 1.0)).powi(2)).sum();
                f_clipped[i] + w * out
            })
            .collect();
        for i in 0..lam {
            if self.best_f.is_none_or(|b| f_clipped[i] < b) {
                self.best_f = Some(f_clipped[i]);
                self.best_x = clip(&xs[i]);
            }
        }
        self.evaluations += lam;
        let order = super::ga::ranking(&fit);
        let st = Strategy::new(n, self.lambda.max(2), cfg.diagonal);
        let mean_old = DVector::from_column_slice(&self.mean);
        let mut mean_new = DVector::zeros(n);
        let ys: Vec<DVector<f64>> = order[..st.mu.min(lam)]
            .iter()
            .map(|&i| (DVector::from_column_slice(&xs[i]) - &mean_old) / self.sigma)
            .collect();
        for (y, wi) in ys.iter().zip(&st.weights) {
            mean_new += *wi * (&mean_old + self.sigma * y);
        }
        let yw = (&mean_new - &mean_old) / self.sigma;
        let b = self.mat(&self.basis);
        let dinv = DVector::from_iterator(n, self.scales.iter().map(|d| 1.0 / d));
        let c_inv_sqrt_yw = &b * dinv.component_mul(&(b.transpose() * &yw));
        let mut ps = DVector::from_column_slice(&self.ps);
        ps = (1.0 - st.cs) * ps + (st.cs * (2.0 - st.cs) * st.mueff).sqrt() * c_inv_sqrt_yw;
        let g = (self.run_generation + 1) as f64;
        let ps_norm = ps.norm();
        let hsig = ps_norm / (1.0 - (1.0 - st.cs).powf(2.0 * g)).sqrt() / st.chi_n < 1.4 + 2.0 / (n as f64 + 1.0);
        let h = if hsig { 1.0 } else { 0.0 };
        let mut pc = DVector::from_column_slice(&self.pc);
        pc = (1.0 - st.cc) * pc + h * (st.cc * (2.0 - st.cc) * st.mueff).sqrt() * &yw;
        let c_old = self.mat(&self.cov);
        let delta_h = (1.0 - h) * st.cc * (2.0 - st.cc);
        let mut rank_mu = DMatrix::zeros(n, n);
        for (y, wi) in ys.iter().zip(&st.weights) {
            rank_mu += *wi * y * y.transpose();
        }
        let c = (1.0 - st.c1 - st.cmu) * &c_old + st.c1 * (&pc * pc.transpose() + delta_h * &c_old) + st.cmu * rank_mu;
        // Symmetrise against round-off before the eigendecomposition (sep-CMA: keep the diagonal).
        let c = if cfg.diagonal { DMatrix::from_diagonal(&c.diagonal()) } else { 0.5 * (&c + c.transpose()) };
        self.sigma *= ((st.cs / st.ds) * (ps_norm / st.chi_n - 1.0)).exp();
        self.mean = mean_new.as_slice().to_vec();
        self.ps = ps.as_slice().to_vec();
        self.pc = pc.as_slice().to_vec();
        let eig = SymmetricEigen::new(c.clone());
        let (mut vals, vecs) = (eig.eigenvalues, eig.eigenvectors);
        let max_ev = vals.iter().cloned().fold(0.0f64, f64::max);
        vals.iter_mut().for_each(|v| *v = v.max(1e-300));
        self.cov = c.transpose().as_slice().to_vec();
        self.basis = vecs.transpose().as_slice().to_vec();
        self.scales = vals.iter().map(|v| v.sqrt()).collect();
        self.generation += 1;
        self.run_generation += 1;
        self.recent.push(sorted_f.first().copied().unwrap_or(f64::INFINITY));
        let hist = 10 + (30 * n).div_ceil(self.lambda.max(1));
        if self.recent.len() > hist {
            self.recent.remove(0);
        }
        let min_ev = vals.iter().cloned().fold(f64::INFINITY, f64::min);
        let stop = if self.recent.len() >= hist && {
            let (lo, hi) =
                self.recent.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
            hi - lo < cfg.tol_fun
        } {
            Some("tol_fun")
        } else if self.sigma * c.diagonal().iter().cloned().fold(0.0f64, f64::max).sqrt() < cfg.tol_x {
            Some("tol_x")
        } else if max_ev > 1e14 * min_ev {
            Some("condition")
        } else if !self.sigma.is_finite() || self.mean.iter().any(|v| !v.is_finite()) {
            Some("numerics")
        } else {
            None
        };
        if let Some(why) = stop {
            self.last_stop = why.into();
            if self.restart < cfg.restarts {
                self.restart += 1;
                self.lambda = ((self.lambda as f64) * cfg.pop_factor).round() as usize;
                self.mean = self.best_x.clone();
                self.reset_distribution(cfg.sigma0);
            } else {
                self.exhausted = true;
            }
        }
        fit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs CMA-ES on `f` over at most `budget` evaluations; returns the final state.
    fn run(cfg: &CmaesConfig, x0: &[f64], budget: usize, f: impl Fn(&[f64]) -> f64) -> CmaesState {
        let mut s = CmaesState::new(cfg, x0);
        while s.evaluations < budget && !s.exhausted {
            let xs = s.ask(5);
            let fx: Vec<f64> = xs.iter().map(|x| f(&clip(x))).collect();
            s.tell(cfg, &xs, &fx);
        }
        s
    }

    #[test]
    fn default_population_is_hansens() {
        let c = CmaesConfig::default();
        assert_eq!(c.lambda0(10), 10);
        assert_eq!(c.lambda0(86), 17);
        assert_eq!(c.lambda0(2), 6);
    }

    /// An ellipsoid with condition 1e6 (axis scales 10^(3 i/(n−1))) centred at 0.6 in 10-D: CMA-ES
    /// learns the scaling and reaches 1e-10; a shifted Rosenbrock (y = 4x − 2, optimum x = 0.75)
    /// reaches 1e-8. Both well inside their budgets, same seed => same state.
    #[test]
    fn cmaes_solves_ill_conditioned_and_curved_valleys() {
        let n = 10;
        let ell = |x: &[f64]| {
            x.iter().enumerate().map(|(i, v)| 10f64.powf(6.0 * i as f64 / (n - 1) as f64) * (v - 0.6).powi(2)).sum()
        };
        let cfg = CmaesConfig { restarts: 0, tol_fun: 1e-14, tol_x: 1e-14, diagonal: false, ..Default::default() };
        let s = run(&cfg, &vec![0.3; n], 20_000, ell);
        assert!(s.best_f.unwrap() < 1e-10, "{:?} after {}", s.best_f, s.evaluations);
        let again = run(&cfg, &vec![0.3; n], 20_000, ell);
        assert_eq!(again, s);
        // sep-CMA-ES learns the axis scales of the (separable) ellipsoid faster than the full one.
        let sep = run(&CmaesConfig { diagonal: true, ..cfg.clone() }, &vec![0.3; n], 20_000, ell);
        assert!(sep.best_f.unwrap() < 1e-10, "{:?}", sep.best_f);
        let reach = |c: &CmaesConfig| {
            let mut st = CmaesState::new(c, &vec![0.3; n]);
            while st.best_f.is_none_or(|b| b > 1e-6) && st.evaluations < 20_000 {
                let xs = st.ask(5);
                let fx: Vec<f64> = xs.iter().map(|x| ell(&clip(x))).collect();
                st.tell(c, &xs, &fx);
            }
            st.evaluations
        };
        let (full, diag) = (reach(&cfg), reach(&CmaesConfig { diagonal: true, ..cfg.clone() }));
        assert!(diag < full, "sep {diag} vs full {full} evaluations to 1e-6");
        let rosen = |x: &[f64]| {
            let y: Vec<f64> = x.iter().map(|v| 4.0 * v - 2.0).collect();
            (0..n - 1).map(|i| 100.0 * (y[i + 1] - y[i] * y[i]).powi(2) + (1.0 - y[i]).powi(2)).sum::<f64>()
        };
        let s = run(&CmaesConfig { sigma0: 0.2, ..cfg }, &vec![0.4; n], 40_000, rosen);
        assert!(s.best_f.unwrap() < 1e-8, "{:?} after {}", s.best_f, s.evaluations);
        assert!(s.best_x.iter().all(|v| (v - 0.75).abs() < 1e-3), "{:?}", s.best_x);
    }

    /// The optimum on the boundary (a linear function decreasing towards x = 1 in every gene):
    /// the boundary penalty keeps the search at the box and the best point is the corner.
    #[test]
    fn optimum_on_the_bound_is_found_by_projection() {
        let f = |x: &[f64]| -x.iter().sum::<f64>();
        let s = run(&CmaesConfig::default(), &[0.5; 5], 3000, f);
        assert!(s.best_x.iter().all(|v| *v > 0.999), "{:?}", s.best_x);
    }

    /// Restarts double λ and count; the evaluation count is the sum of the generations' λ.
    #[test]
    fn restarts_grow_the_population() {
        let f = |x: &[f64]| x.iter().map(|v| (v - 0.5).powi(2)).sum::<f64>();
        let cfg = CmaesConfig { restarts: 2, tol_fun: 1e-6, ..Default::default() };
        let s = run(&cfg, &[0.2; 4], 100_000, f);
        assert!(s.exhausted && s.restart == 2, "{} {}", s.restart, s.last_stop);
        assert_eq!(s.lambda, 4 * cfg.lambda0(4));
    }
}
