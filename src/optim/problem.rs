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
//! (J/m per (m/s)², off when the weight is 0) and `periodicity_weight` · the RMS difference (rad)
//! between the joint angles at the last two push onsets (a periodic gait repeats its posture).
//!
//! The cost in the numerator is selectable: `work_per_distance` (the paper's ∫Σ|τθ̇|dt / D),
//! `positive_work_per_distance` (∫Σ max(0, τθ̇) dt / D) or `torque_squared_per_distance`
//! (∫Στ²dt / D, N²·m²·s/m).
//!
//! An evaluation builds its own plant and controller (a few small allocations per simulation, none
//! per step) so evaluations are independent: the result depends only on the unit vector, never on
//! which thread ran it or what ran before.

use super::genome::Genome;
use crate::model::Model;
use crate::settings::SettingError;
use crate::sim::controller::{Controller, ControllerParams, LeverSense, Phase};
use crate::sim::metrics::EffortMeter;
use crate::sim::plant::{Plant, PlantParams, PlantState};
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
    /// Completed push/recovery cycles required (default 1).
    pub min_cycles: usize,
    /// Fitness of a failure, in the cost's unit (default 1e5).
    pub penalty: f64,
    /// Target mean speed, m/s (used when `speed_weight` > 0).
    pub target_speed_m_s: f64,
    /// Weight of the squared speed error (default 0: off).
    pub speed_weight: f64,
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
    pub diverged: bool,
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

    /// Simulates `params` over the horizon and scores it (see the module docs).
    pub fn evaluate_params(&self, params: ControllerParams) -> Evaluation {
        let mut e = Evaluation {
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
            diverged: true,
        };
        let (Ok(mut plant), Ok(mut ctrl)) =
            (Plant::new(self.model, self.plant.clone()), Controller::new(self.model, params))
        else {
            return e;
        };
        let mut state = self.start.clone();
        let n = self.model.nq();
        let dt = plant.params().dt_s;
        let steps = (self.horizon_s / dt).round() as usize;
        let mut meter = EffortMeter::new();
        let mut tau = vec![0.0; n];
        let mut engaged = [false; 2];
        let mut last_phase = ctrl.phase();
        let mut onsets = [0.0f64; MAX_ONSETS];
        let mut n_onsets = 0usize;
        let mut q_prev_onset = vec![f64::NAN; n];
        let mut q_last_onset = vec![f64::NAN; n];
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..=steps {
            let sense = LeverSense { angle: state.lever_angle, engaged };
            let Ok(t) = ctrl.step(&state.q, &state.qd, &sense, dt) else { return e };
            tau.copy_from_slice(t);
            let phase = ctrl.phase();
            // Push onsets, the start counted when the run starts in a push (the start posture has
            // the levers at the back, at rest: the start of a cycle).
            if phase == Phase::Push && (last_phase == Phase::Recovery || k == 0) {
                if n_onsets < MAX_ONSETS {
                    onsets[n_onsets] = state.t;
                }
                n_onsets += 1;
                std::mem::swap(&mut q_prev_onset, &mut q_last_onset);
                q_last_onset.copy_from_slice(&state.q);
            }
            last_phase = phase;
            meter.add(state.t, &tau, &state.qd, state.distance);
            lo = lo.min(state.lever_angle[0]);
            hi = hi.max(state.lever_angle[0]);
            if k < steps {
                engaged = plant.step(&mut state, &tau).clutch_engaged;
                if !(state.q.iter().all(|v| v.is_finite()) && state.distance.is_finite()) {
                    return e;
                }
            }
        }
        e.diverged = false;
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
        }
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
}
