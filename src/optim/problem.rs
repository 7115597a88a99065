//! The optimisation problem of the paper's section III.C: controller parameters (a unit vector,
//! [`super::genome`]) -> a forward simulation of `horizon_s` from a fixed start posture -> the
//! criterion (9), I = W_J / D (J/m), with guards.
//!
//! Guards (all configurable in `[optimize.objective]`) make failures rank below every motion
//! that propels the chair, while still ordering failures among themselves so a search started in
//! a bad region has a slope to follow:
//! * the chair went less than `min_distance_m` forward (stalled, or rolled back): fitness =
//!   `penalty` + `penalty` · (min_distance − D) / min_distance;
//! * fewer than `min_cycles` completed push/recovery cycles (a push that never comes back):
//!   `penalty` / 2 per missing cycle added;
//! * the simulation diverged (non-finite state): 10 · `penalty`.
//!
//! Optional terms added to a valid I: `speed_weight` · (mean speed − `target_speed_m_s`)²
//! (J/m per (m/s)², off when the weight is 0), `wheel_rate_weight` · (mean wheel rate −
//! `target_wheel_rate_rad_s`)² (J/m per (rad/s)²: the experiment's speed display, whose target
//! was a wheel rate) and `periodicity_weight` · the RMS difference (rad)
//! between the joint angles at the last two push onsets (a periodic gait repeats its posture).
//!
//! The cost in the numerator is selectable: `work_per_distance` (the paper's ∫Σ|τθ̇|dt / D),
//! `positive_work_per_distance` (∫Σ max(0, τθ̇) dt / D) or `torque_squared_per_distance`
//! (∫Στ²dt / D, N²·m²·s/m).
//!
//! An evaluation builds its own plant and controller (a few small allocations per simulation, none
//! per step) so evaluations are independent: the result depends only on the unit vector, never on
//! which thread ran it or what ran before. It runs the simulator's one step loop
//! ([`crate::sim::run::run_steps`]) with a lean observer (no trajectory), so its integrals are
//! bit-identical to a recorded simulation's ([`crate::sim::run::simulate`]).

use super::genome::Genome;
use crate::model::Model;
use crate::real::LANES;
use crate::settings::SettingError;
use crate::sim::batch::{ControllerBatch, PlantBatch, run_steps_batch};
use crate::sim::controller::{Controller, ControllerParams, Phase};
use crate::sim::metrics::EffortMeter;
use crate::sim::plant::{Plant, PlantParams, PlantState};
use crate::sim::run::{StepObserver, run_steps, step_count};
use serde::{Deserialize, Serialize};

/// Numerator of the criterion.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Cost {
    /// ∫Σ|τθ̇|dt / D (the paper's (9)), J/m.
    #[default]
    WorkPerDistance,
    /// ∫Σ max(0, τθ̇) dt / D, J/m.
    PositiveWorkPerDistance,
    /// ∫Στ² dt / D, N²·m²·s/m.
    TorqueSquaredPerDistance,
}

/// The `[optimize.objective]` section.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectiveConfig {
    pub cost: Cost,
    /// Least forward distance over the horizon for a valid motion, m (default 0.02).
    pub min_distance_m: f64,
    /// Completed push/recovery cycles required within the horizon (default 1). The start counts
    /// as a push onset, so n cycles need the (n+1)-th onset before the horizon ends: the mean
    /// cycle is then at most horizon / n (2 in a 1 s horizon caps it at 0.5 s). Where the intent
    /// is a motion that keeps cycling, `periodicity_weight` says so without the cap.
    pub min_cycles: usize,
    /// Fitness of a failure, in the cost's unit (default 1e5).
    pub penalty: f64,
    /// Target mean speed, m/s (used when `speed_weight` > 0).
    pub target_speed_m_s: f64,
    /// Weight of the squared speed error (default 0: off).
    pub speed_weight: f64,
    /// Target mean wheel rate over the horizon, rad/s (used when `wheel_rate_weight` > 0).
    pub target_wheel_rate_rad_s: f64,
    /// Weight of the squared wheel-rate error, J/m per (rad/s)² (default 0: off).
    pub wheel_rate_weight: f64,
    /// Weight of the posture difference between the last two push onsets, per rad (default 0: off).
    pub periodicity_weight: f64,
}

impl Default for ObjectiveConfig {
    fn default() -> Self {
        ObjectiveConfig {
            cost: Cost::WorkPerDistance,
            min_distance_m: 0.02,
            min_cycles: 1,
            penalty: 1e5,
            target_speed_m_s: 0.0,
            speed_weight: 0.0,
            target_wheel_rate_rad_s: 0.0,
            wheel_rate_weight: 0.0,
            periodicity_weight: 0.0,
        }
    }
}

impl ObjectiveConfig {
    /// Checks the `[optimize.objective]` section; the error's key is the full pipeline.toml key.
    pub fn validate(&self) -> Result<(), SettingError> {
        let key = |k: &str| format!("optimize.objective.{k}");
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(SettingError::new(key(k), format!("{v} must be >= 0"))) }
        };
        pos("min_distance_m", self.min_distance_m)?;
        pos("target_speed_m_s", self.target_speed_m_s)?;
        pos("speed_weight", self.speed_weight)?;
        pos("periodicity_weight", self.periodicity_weight)?;
        pos("target_wheel_rate_rad_s", self.target_wheel_rate_rad_s)?;
        pos("wheel_rate_weight", self.wheel_rate_weight)?;
        if self.min_distance_m <= 0.0 {
            return Err(SettingError::new(key("min_distance_m"), format!("{} must be > 0 m", self.min_distance_m)));
        }
        if !(self.penalty.is_finite() && self.penalty > 0.0) {
            return Err(SettingError::new(key("penalty"), format!("{} must be > 0", self.penalty)));
        }
        Ok(())
    }
}

/// What one evaluation measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The value minimised (the criterion with guards and penalties).
    pub fitness: f64,
    /// The criterion without guards (NaN when D <= 0), in the cost's unit.
    pub criterion: f64,
    pub distance_m: f64,
    pub work_abs_j: f64,
    pub work_positive_j: f64,
    pub torque_squared: f64,
    /// Completed push/recovery cycles.
    pub cycles: usize,
    /// Lever angle range of the right lever over the horizon, rad.
    pub lever_min_rad: f64,
    pub lever_max_rad: f64,
    /// Mean time between push onsets (the start counts when it is a push), s; NaN without a
    /// completed cycle.
    pub cycle_time_s: f64,
    /// Share of the completed cycles spent in the push phase, 0..1 (NaN without a cycle).
    #[serde(default)]
    pub push_fraction: f64,
    /// Mean wheel rate over the horizon, rad/s.
    #[serde(default)]
    pub mean_wheel_rate_rad_s: f64,
    /// Highest joint torque relative to its limit over the horizon: max over joints and steps of
    /// τ/max (τ ≥ 0) or τ/min (τ < 0); 1 = a joint at its limit (NaN without limits).
    #[serde(default = "nan")]
    pub peak_torque_ratio: f64,
    /// The model joint of `peak_torque_ratio` (None without limits).
    #[serde(default)]
    pub peak_torque_joint: Option<usize>,
    pub diverged: bool,
}

fn nan() -> f64 {
    f64::NAN
}

impl Evaluation {
    /// The motion meets the objective's requirements: it ran to the horizon, went at least
    /// `min_distance_m` forward and completed `min_cycles` cycles (no guard added to its fitness).
    pub fn valid(&self, o: &ObjectiveConfig) -> bool {
        !self.diverged
            && self.distance_m >= o.min_distance_m
            && self.cycles >= o.min_cycles
            && self.fitness.is_finite()
            && self.fitness < o.penalty
    }
}

/// Everything fixed during one optimisation.
pub struct Problem<'m> {
    pub model: &'m Model,
    pub plant: PlantParams,
    pub start: PlantState,
    pub genome: Genome,
    /// Gain, limits, phase rule and start phase (the genes replace the rest).
    pub base: ControllerParams,
    pub horizon_s: f64,
    pub objective: ObjectiveConfig,
}

/// Most push onsets remembered for the cycle time (a 1 s horizon has a handful).
const MAX_ONSETS: usize = 64;

/// The fitness path's observer of the simulation loop ([`run_steps`]): the effort integrals, the
/// push onsets (times and the postures at the last two) and the right lever's range, in fixed
/// storage (nothing allocated per step, no trajectory).
struct FitnessObserver<'l> {
    meter: EffortMeter,
    /// [min, max] torque per model joint (N·m), and the lowest and highest torque per joint so far.
    limits: &'l [[f64; 2]],
    tau_lo: Vec<f64>,
    tau_hi: Vec<f64>,
    last_phase: Phase,
    onsets: [f64; MAX_ONSETS],
    n_onsets: usize,
    q_prev_onset: Vec<f64>,
    q_last_onset: Vec<f64>,
    lever_lo: f64,
    lever_hi: f64,
    /// Time in the push phase since the first onset (pending) and up to the last onset (s).
    push_pending_s: f64,
    push_in_cycles_s: f64,
    last_t: f64,
    wheel_first: f64,
    wheel_last: f64,
}

impl<'l> FitnessObserver<'l> {
    fn new(n: usize, start_phase: Phase, limits: &'l [[f64; 2]]) -> Self {
        FitnessObserver {
            meter: EffortMeter::new(),
            limits,
            tau_lo: vec![f64::INFINITY; n],
            tau_hi: vec![f64::NEG_INFINITY; n],
            last_phase: start_phase,
            onsets: [0.0; MAX_ONSETS],
            n_onsets: 0,
            q_prev_onset: vec![f64::NAN; n],
            q_last_onset: vec![f64::NAN; n],
            lever_lo: f64::INFINITY,
            lever_hi: f64::NEG_INFINITY,
            push_pending_s: 0.0,
            push_in_cycles_s: 0.0,
            last_t: 0.0,
            wheel_first: f64::NAN,
            wheel_last: f64::NAN,
        }
    }
}

impl FitnessObserver<'_> {
    /// The joint and ratio of the highest torque relative to its limit: max over joints of
    /// max(τ_max/max, τ_min/min) (the same as the per-step max of τ/max for τ ≥ 0, τ/min for
    /// τ < 0, for limits min < 0 < max); (None, NaN) without limits.
    fn peak(&self) -> (Option<usize>, f64) {
        let mut best = (None, f64::NAN);
        for (j, [lo, hi]) in self.limits.iter().enumerate().take(self.tau_hi.len()) {
            let r = (self.tau_hi[j] / hi).max(self.tau_lo[j] / lo);
            if r.is_finite() && (best.0.is_none() || r > best.1) {
                best = (Some(j), r);
            }
        }
        best
    }
}

impl StepObserver for FitnessObserver<'_> {
    fn control(&mut self, k: usize, state: &PlantState, tau: &[f64], phase: Phase) {
        // Push time between onsets: the interval since the previous step counts as the phase
        // the controller was in during it.
        if self.n_onsets > 0 && self.last_phase == Phase::Push {
            self.push_pending_s += state.t - self.last_t;
        }
        self.last_t = state.t;
        if k == 0 {
            self.wheel_first = state.wheel_angle;
        }
        self.wheel_last = state.wheel_angle;
        // Push onsets, the start counted when the run starts in a push (the start posture has
        // the levers at the back, at rest: the start of a cycle).
        if phase == Phase::Push && (self.last_phase == Phase::Recovery || k == 0) {
            self.push_in_cycles_s += self.push_pending_s;
            self.push_pending_s = 0.0;
            if self.n_onsets < MAX_ONSETS {
                self.onsets[self.n_onsets] = state.t;
            }
            self.n_onsets += 1;
            std::mem::swap(&mut self.q_prev_onset, &mut self.q_last_onset);
            self.q_last_onset.copy_from_slice(&state.q);
        }
        self.last_phase = phase;
        self.meter.add(state.t, tau, &state.qd, state.distance);
        self.lever_lo = self.lever_lo.min(state.lever_angle[0]);
        self.lever_hi = self.lever_hi.max(state.lever_angle[0]);
        for ((t, lo), hi) in tau.iter().zip(&mut self.tau_lo).zip(&mut self.tau_hi) {
            *lo = lo.min(*t);
            *hi = hi.max(*t);
        }
    }
}

impl Problem<'_> {
    /// The controller of unit vector `u`.
    pub fn controller(&self, u: &[f64]) -> ControllerParams {
        self.genome.decode(u, &self.base)
    }

    /// Simulates unit vector `u` over the horizon and scores it.
    pub fn evaluate(&self, u: &[f64]) -> Evaluation {
        let params = self.controller(u);
        self.evaluate_params(params)
    }

    /// Simulates `params` over the horizon ([`run_steps`], the loop [`crate::sim::run::simulate`]
    /// runs) and scores it (see the module docs). Never fails: invalid parameters, a controller
    /// failure or a divergence give an evaluation with `diverged` set and the divergence fitness.
    pub fn evaluate_params(&self, params: ControllerParams) -> Evaluation {
        let limits = params.limits.clone();
        let (Ok(mut plant), Ok(mut ctrl)) =
            (Plant::new(self.model, self.plant.clone()), Controller::new(self.model, params))
        else {
            return self.failed();
        };
        let mut state = self.start.clone();
        let dt = plant.params().dt_s;
        let steps = step_count(self.horizon_s, dt);
        let mut obs = FitnessObserver::new(self.model.nq(), ctrl.phase(), &limits);
        if run_steps(&mut plant, &mut ctrl, &mut state, steps, &mut obs).is_err() {
            return self.failed();
        }
        self.score(obs, dt)
    }

    /// Evaluates unit vectors `us` as [`Problem::evaluate`] does, [`LANES`] at a time in lockstep
    /// ([`crate::sim::batch`]): the same evaluations bit for bit, in the order of `us`.
    pub fn evaluate_batch(&self, us: &[Vec<f64>]) -> Vec<Evaluation> {
        let mut out = Vec::with_capacity(us.len());
        for chunk in us.chunks(LANES) {
            self.evaluate_lanes(chunk, &mut out);
        }
        out
    }

    /// Up to [`LANES`] evaluations in one batch, appended to `out`.
    fn evaluate_lanes(&self, us: &[Vec<f64>], out: &mut Vec<Evaluation>) {
        let params: Vec<ControllerParams> = us.iter().map(|u| self.controller(u)).collect();
        let limits: Vec<Vec<[f64; 2]>> = params.iter().map(|p| p.limits.clone()).collect();
        let ctrls: Vec<Option<Controller>> = params.into_iter().map(|p| Controller::new(self.model, p).ok()).collect();
        let (Ok(plant), Some(first)) = (Plant::new(self.model, self.plant.clone()), ctrls.iter().flatten().next())
        else {
            out.extend(us.iter().map(|_| self.failed()));
            return;
        };
        let dt = plant.params().dt_s;
        let steps = step_count(self.horizon_s, dt);
        let n = self.model.nq();
        // Lanes without an individual (a short chunk, a controller that failed) repeat the first
        // valid one; their results are dropped.
        let lane = |l: usize| ctrls.get(l).and_then(Option::as_ref).unwrap_or(first);
        let lane_limits = |l: usize| if ctrls.get(l).is_some_and(Option::is_some) { &limits[l][..] } else { &[][..] };
        let mut observers: [FitnessObserver; LANES] =
            std::array::from_fn(|l| FitnessObserver::new(n, lane(l).phase(), lane_limits(l)));
        let mut plant = PlantBatch::new(plant);
        let mut ctrl = ControllerBatch::new(std::array::from_fn(|l| lane(l).clone()));
        let mut states: [PlantState; LANES] = std::array::from_fn(|_| self.start.clone());
        let results = run_steps_batch(&mut plant, &mut ctrl, &mut states, &self.start, steps, &mut observers);
        for (l, (obs, res)) in observers.into_iter().zip(results).enumerate().take(us.len()) {
            out.push(if ctrls[l].is_none() || res.is_err() { self.failed() } else { self.score(obs, dt) });
        }
    }

    /// The evaluation of a simulation that could not be set up or diverged.
    fn failed(&self) -> Evaluation {
        Evaluation {
            fitness: 10.0 * self.objective.penalty,
            criterion: f64::NAN,
            distance_m: 0.0,
            work_abs_j: 0.0,
            work_positive_j: 0.0,
            torque_squared: 0.0,
            cycles: 0,
            lever_min_rad: f64::NAN,
            lever_max_rad: f64::NAN,
            cycle_time_s: f64::NAN,
            push_fraction: f64::NAN,
            mean_wheel_rate_rad_s: 0.0,
            peak_torque_ratio: f64::NAN,
            peak_torque_joint: None,
            diverged: true,
        }
    }

    /// The evaluation of a simulation that ran to the horizon, from its observer (see the module
    /// docs); `dt` the plant step, s.
    fn score(&self, obs: FitnessObserver, dt: f64) -> Evaluation {
        let n = self.model.nq();
        let mut e = self.failed();
        let peak = obs.peak();
        let FitnessObserver {
            meter,
            onsets,
            n_onsets,
            q_prev_onset,
            q_last_onset,
            lever_lo: lo,
            lever_hi: hi,
            push_in_cycles_s,
            wheel_first,
            wheel_last,
            ..
        } = obs;
        e.diverged = false;
        (e.peak_torque_joint, e.peak_torque_ratio) = peak;
        e.distance_m = meter.distance_m;
        e.work_abs_j = meter.work_abs_j;
        e.work_positive_j = meter.work_positive_j;
        e.torque_squared = meter.torque_squared;
        // A cycle is complete when its push started, the recovery followed and the next push began.
        e.cycles = n_onsets.saturating_sub(1);
        e.lever_min_rad = lo;
        e.lever_max_rad = hi;
        let m = n_onsets.min(MAX_ONSETS);
        if m >= 2 {
            e.cycle_time_s = (onsets[m - 1] - onsets[0]) / (m - 1) as f64;
            if n_onsets <= MAX_ONSETS {
                e.push_fraction = push_in_cycles_s / (onsets[m - 1] - onsets[0]);
            }
        }
        let duration = meter.duration_s.max(dt);
        e.mean_wheel_rate_rad_s = (wheel_last - wheel_first) / duration;
        let numerator = match self.objective.cost {
            Cost::WorkPerDistance => e.work_abs_j,
            Cost::PositiveWorkPerDistance => e.work_positive_j,
            Cost::TorqueSquaredPerDistance => e.torque_squared,
        };
        let o = &self.objective;
        if e.distance_m > 0.0 {
            e.criterion = numerator / e.distance_m;
        }
        let missing = o.min_cycles.saturating_sub(e.cycles) as f64;
        let mut f = if e.distance_m >= o.min_distance_m {
            let mut f = e.criterion;
            if o.speed_weight > 0.0 {
                let v = e.distance_m / meter.duration_s.max(dt);
                f += o.speed_weight * (v - o.target_speed_m_s).powi(2);
            }
            if o.wheel_rate_weight > 0.0 {
                f += o.wheel_rate_weight * (e.mean_wheel_rate_rad_s - o.target_wheel_rate_rad_s).powi(2);
            }
            if o.periodicity_weight > 0.0 && n_onsets >= 2 {
                let ss: f64 = q_prev_onset.iter().zip(&q_last_onset).map(|(a, b)| (a - b).powi(2)).sum();
                f += o.periodicity_weight * (ss / n as f64).sqrt();
            }
            f
        } else {
            o.penalty + o.penalty * (o.min_distance_m - e.distance_m) / o.min_distance_m
        };
        if missing > 0.0 {
            f += 0.5 * o.penalty * missing;
        }
        e.fitness = if f.is_finite() { f } else { 10.0 * o.penalty };
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::genome::GeneConfig;
    use crate::sim::chair::sample_seating;
    use crate::sim::run::{hand_tuned, simulate};

    /// The problem's lean loop scores the hand-tuned set exactly as the trajectory-recording
    /// simulation ([`crate::sim::run::simulate`]) measures it (same steps, same integrals).
    #[test]
    fn evaluation_matches_the_recording_simulation() {
        let (model, params) = sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params.clone()).unwrap();
        let (cp, start) = hand_tuned(&mut plant, &model).unwrap();
        let problem = Problem {
            model: &model,
            plant: params,
            start: start.clone(),
            genome: Genome::new(&model, &GeneConfig::default()).unwrap(),
            base: cp.clone(),
            horizon_s: 1.0,
            objective: ObjectiveConfig::default(),
        };
        let e = problem.evaluate_params(cp.clone());
        let mut ctrl = Controller::new(&model, cp).unwrap();
        let mut st = start;
        let r = simulate(&mut plant, &mut ctrl, &mut st, 1.0, 10).unwrap();
        assert!(!e.diverged);
        assert!((e.work_abs_j - r.effort.work_abs_j).abs() < 1e-9 * r.effort.work_abs_j, "{e:?}");
        assert!((e.distance_m - r.effort.distance_m).abs() < 1e-12);
        assert!(e.distance_m > 0.05 && e.cycles >= 1, "{e:?}");
        assert!((e.fitness - r.effort.work_abs_j / r.effort.distance_m).abs() < 1e-9 * e.fitness);
        // The right lever swept past both switch angles of the hand-tuned rule (±0.17 rad).
        assert!(e.lever_min_rad <= -0.17 && e.lever_max_rad >= 0.17, "{e:?}");
        // The peak torque ratio is the largest τ/limit of the recorded torques at every step.
        let mut ctrl = Controller::new(&model, problem.base.clone()).unwrap();
        let mut st = problem.start.clone();
        let r1 = simulate(&mut plant, &mut ctrl, &mut st, 1.0, 1).unwrap();
        let mut want = (0, 0.0f64);
        for (j, name) in model.joint_names().enumerate() {
            let [lo, hi] = problem.base.limits[j];
            for t in r1.trajectory.scalar(&format!("tau.{name}")).unwrap() {
                let ratio = if *t >= 0.0 { t / hi } else { t / lo };
                if ratio > want.1 {
                    want = (j, ratio);
                }
            }
        }
        assert_eq!(e.peak_torque_joint, Some(want.0), "{e:?}");
        assert!((e.peak_torque_ratio - want.1).abs() < 1e-12 && want.1 > 0.05 && want.1 <= 1.0 + 1e-12, "{e:?}");
    }

    /// The fitness path and the recording simulation run the same loop: for the hand-tuned set and
    /// sets around it (some of which fail), a fitness evaluation and a recorded simulation of the
    /// same parameters give bit-identical effort integrals and distance, and fail together (the
    /// uniformly drawn sets include divergences: the recorded simulation reports them as a result,
    /// the fitness ranks them as failures).
    #[test]
    fn fitness_and_recorded_simulation_are_bit_identical() {
        use rand::{RngExt, SeedableRng};
        let (model, params) = sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params.clone()).unwrap();
        let (cp, start) = hand_tuned(&mut plant, &model).unwrap();
        let genome = Genome::new(&model, &GeneConfig::default()).unwrap();
        let problem = Problem {
            model: &model,
            plant: params,
            start: start.clone(),
            genome: genome.clone(),
            base: cp.clone(),
            horizon_s: 0.6,
            objective: ObjectiveConfig::default(),
        };
        let u0 = genome.encode(&cp);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut sets = vec![cp.clone()];
        for spread in [0.02, 0.05, 0.1, 0.5] {
            let u: Vec<f64> = u0.iter().map(|v| v + spread * (rng.random::<f64>() - 0.5)).collect();
            sets.push(problem.controller(&u));
        }
        for _ in 0..4 {
            let u: Vec<f64> = u0.iter().map(|_| rng.random::<f64>()).collect();
            sets.push(problem.controller(&u));
        }
        let (mut ok, mut failed) = (0, 0);
        for p in sets {
            let e = problem.evaluate_params(p.clone());
            let mut ctrl = Controller::new(&model, p).unwrap();
            let mut st = start.clone();
            let r = simulate(&mut plant, &mut ctrl, &mut st, problem.horizon_s, 7).unwrap();
            match &r.divergence {
                None => {
                    assert!(!e.diverged);
                    assert_eq!(e.work_abs_j, r.effort.work_abs_j);
                    assert_eq!(e.work_positive_j, r.effort.work_positive_j);
                    assert_eq!(e.torque_squared, r.effort.torque_squared);
                    assert_eq!(e.distance_m, r.effort.distance_m);
                    ok += 1;
                }
                Some(d) => {
                    // a divergence is a result of the recording simulation: stopped before the end
                    assert!(d.t_s < problem.horizon_s && r.effort.duration_s < problem.horizon_s, "{d:?}");
                    assert!(e.diverged && e.fitness == 10.0 * problem.objective.penalty, "{e:?}");
                    failed += 1;
                }
            }
        }
        eprintln!("{ok} ran, {failed} diverged");
        assert!(ok >= 2 && failed >= 1, "both outcomes should be covered: {ok} ran, {failed} diverged");
    }

    /// A controller that does nothing (all gains ~0, p = 0) lets the chair roll back down the 6°
    /// slope: the guard ranks it as a failure, above the penalty.
    #[test]
    fn a_stalled_chair_is_penalised() {
        let (model, params) = sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params.clone()).unwrap();
        let (mut cp, start) = hand_tuned(&mut plant, &model).unwrap();
        for ph in [&mut cp.push, &mut cp.recovery] {
            ph.p.iter_mut().for_each(|v| *v = 0.0);
            ph.k.iter_mut().for_each(|v| *v = -0.1);
        }
        let problem = Problem {
            model: &model,
            plant: params,
            start,
            genome: Genome::new(&model, &GeneConfig::default()).unwrap(),
            base: cp.clone(),
            horizon_s: 0.5,
            objective: ObjectiveConfig::default(),
        };
        let e = problem.evaluate_params(cp);
        assert!(e.distance_m < 0.02, "{e:?}");
        assert!(e.fitness >= 1e5, "{e:?}");
    }

    /// Every field of an evaluation as bits (NaN-safe equality).
    fn bits(e: &Evaluation) -> Vec<u64> {
        let f = [
            e.fitness,
            e.criterion,
            e.distance_m,
            e.work_abs_j,
            e.work_positive_j,
            e.torque_squared,
            e.lever_min_rad,
            e.lever_max_rad,
            e.cycle_time_s,
            e.push_fraction,
            e.mean_wheel_rate_rad_s,
            e.peak_torque_ratio,
        ];
        let mut v: Vec<u64> = f.iter().map(|x| x.to_bits()).collect();
        v.extend([e.cycles as u64, e.peak_torque_joint.map_or(u64::MAX, |j| j as u64), u64::from(e.diverged)]);
        v
    }

    /// The lane-batch evaluator ([`Problem::evaluate_batch`]) gives every individual the
    /// evaluation the scalar one gives it, bit for bit: 1000 individuals of the searches' genome
    /// (GA and CMA-ES search the same one; half around the hand-tuned set, where most run the
    /// whole horizon, half uniform in the gene box, where many diverge at different steps within
    /// one batch), and 200 of an unmirrored genome with fixed switch angles under the clutch
    /// phase rule and a 5 ms controller rate. The batch sizes (1000 = 250 × 4, 200, and a last
    /// chunk of 3) leave lanes empty too.
    #[test]
    fn batched_evaluations_equal_scalar_ones_bit_for_bit() {
        use crate::sim::controller::PhaseSwitch;
        use rand::{RngExt, SeedableRng};
        let (model, params) = sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params.clone()).unwrap();
        let (cp, start) = hand_tuned(&mut plant, &model).unwrap();
        let mut problem = Problem {
            model: &model,
            plant: params.clone(),
            start,
            genome: Genome::new(&model, &GeneConfig::default()).unwrap(),
            base: cp.clone(),
            horizon_s: 0.3,
            objective: ObjectiveConfig { min_cycles: 1, ..Default::default() },
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        let check = |problem: &Problem, count: usize, rng: &mut rand_chacha::ChaCha8Rng| {
            let seed = problem.genome.encode(&problem.base);
            let us: Vec<Vec<f64>> = (0..count)
                .map(|i| {
                    if i % 2 == 0 {
                        seed.iter().map(|x| (x + rng.random_range(-0.05..0.05)).clamp(0.0, 1.0)).collect()
                    } else {
                        (0..seed.len()).map(|_| rng.random_range(0.0..1.0)).collect()
                    }
                })
                .collect();
            let batched = problem.evaluate_batch(&us);
            assert_eq!(batched.len(), us.len());
            let (mut ran, mut diverged) = (0, 0);
            for (i, (u, b)) in us.iter().zip(&batched).enumerate() {
                let s = problem.evaluate(u);
                assert_eq!(bits(b), bits(&s), "individual {i}: batched {b:?}, scalar {s:?}");
                if s.diverged { diverged += 1 } else { ran += 1 }
            }
            eprintln!("{count} individuals: {ran} ran the horizon, {diverged} failed");
            if count >= 100 {
                assert!(
                    ran > count / 4 && diverged > count / 10,
                    "{ran} ran, {diverged} failed: both kinds are needed"
                );
            }
        };
        check(&problem, 1000, &mut rng);
        check(&problem, 3, &mut rng);
        problem.genome =
            Genome::new(&model, &GeneConfig { mirror_arms: false, optimize_switch: false, ..Default::default() })
                .unwrap();
        problem.base.switch = PhaseSwitch::Clutch { push_at_rad: -0.17 };
        problem.plant = PlantParams { control_dt_s: 0.005, ..params };
        check(&problem, 200, &mut rng);
    }
}
