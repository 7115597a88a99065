//! The simulation loop ([`run_steps`]): the plant ([`super::plant`]) driven by the controller
//! ([`super::controller`]) at the plant's fixed step, one step at a time, with an observer
//! ([`StepObserver`]) that sees every step. It is the only step loop: [`simulate`] runs it with
//! a recording observer (the effort integrals ([`super::metrics`]) at every step, the trajectory
//! sampled at a configurable output rate, a summary), the optimiser's fitness
//! ([`crate::optim::problem::Problem::evaluate_params`]) with a lean one (integrals, push onsets,
//! lever range; nothing allocated per step), so both measure the same motion bit for bit.
//!
//! Also here: the hand-tuned controller ([`hand_tuned`], [`posture_controller`]) and the start
//! posture guess.
//!
//! Output channels (SI): `q.<joint>` (rad), `tau.<joint>` (N·m, the controller's: the active
//! torques, without the plant's passive joint-limit torques), `lever_angle_r/_l` (rad),
//! `lever_rate_r/_l` (rad/s), `wheel_angle` (rad), `wheel_rate` (rad/s), `distance` (m),
//! `clutch_r/_l` (1 engaged, 0 free), `clutch_torque_r/_l` (N·m), `grip_force_r/_l` (N, on the
//! hand), `grip_error_r/_l` (m), `grip_angle_r/_l` (rotational grip error, rad),
//! `limit_torque_max` (largest |passive joint-limit torque| of the step over all joints, N·m),
//! `phase` (1 push, 0 recovery), `joint_power` (Σ τ θ̇ of the controller's torques, W).
//! Each row is the state after a step with the grip and limit values at that step's start.
//!
//! # Controller rate
//!
//! With [`crate::sim::plant::PlantParams::control_dt_s`] > 0 the controller is stepped only at
//! k = 0, m, 2m, … (m = round(control_dt / dt)) with step width m dt, and its torques are held
//! for the m plant steps in between (a zero-order hold); the default (0) steps it every plant step.
//!
//! # Divergence
//!
//! After every plant step the loop checks the state: every q, q̇, lever angle and rate, the wheel
//! rate and the distance finite; each grip error below [`GRIP_ERROR_BOUND_M`] (the hand on its
//! handle); with the passive joint limits on, no joint beyond a limit by more than
//! [`LIMIT_EXCESS_BOUND_RAD`]. The first check that fails ends the run with
//! [`SimError::Diverged`] (time and [`DivergenceCause`]); [`simulate`] turns that into a result
//! ([`SimResult::divergence`]) with the trajectory up to the last valid step.

use super::SimError;
use super::controller::{Controller, ControllerParams, LeverSense, Phase, PhaseParams, PhaseSwitch};
use super::matsuoka::OscillatorParams;
use super::metrics::EffortMeter;
use super::plant::{Plant, PlantState, StepInfo};
use crate::model::Model;
use crate::series::{Channel, ChannelKind, TimeSeries};
use serde::Serialize;
use serde_json::json;

/// A grip error above this ends a run as diverged, m: the hand has left its handle (the grip
/// spring's force there is k · 0.1 m = 2 kN at the default k, twenty times a hand's load).
pub const GRIP_ERROR_BOUND_M: f64 = 0.1;

/// With the passive joint limits on, a joint past a limit by more than this ends a run as
/// diverged, rad (29°: the limit springs hold the joints within a few degrees of their limits
/// under the paper's torque limits).
pub const LIMIT_EXCESS_BOUND_RAD: f64 = 0.5;

/// Why [`run_steps`] stopped a run (see the module docs); indices are model joint order
/// (`joint`, `index` of `q`/`qd`) or the side (0 right, 1 left).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DivergenceCause {
    /// `quantity` (`q`, `qd`, `lever_angle`, `lever_rate`, `wheel_rate`, `distance`) entry
    /// `index` became NaN or infinite (the first in that order).
    NonFinite { quantity: &'static str, index: usize },
    /// Hand `side` is `error_m` (m) from its handle, beyond [`GRIP_ERROR_BOUND_M`].
    GripError { side: usize, error_m: f64 },
    /// Joint `joint` is `excess_rad` beyond its limit (negative: below the lower one), more than
    /// [`LIMIT_EXCESS_BOUND_RAD`].
    JointPastLimit { joint: usize, excess_rad: f64 },
}

impl std::fmt::Display for DivergenceCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DivergenceCause::NonFinite { quantity, index } => write!(f, "{quantity}[{index}] became non-finite"),
            DivergenceCause::GripError { side, error_m } => {
                write!(f, "grip {} is {:.3} m off its handle", if *side == 0 { "right" } else { "left" }, error_m)
            }
            DivergenceCause::JointPastLimit { joint, excess_rad } => {
                write!(f, "joint {joint} is {:.1}° past its limit", excess_rad.to_degrees())
            }
        }
    }
}

/// The first failed check of the state after a step (see the module docs); `t_before` the time
/// of the state the step started from (the grip errors in `info` are of that state).
pub(crate) fn check_state(
    plant: &Plant,
    state: &PlantState,
    info: &StepInfo,
    t_before: f64,
) -> Option<(f64, DivergenceCause)> {
    let t = state.t;
    let lists: [(&'static str, &[f64]); 6] = [
        ("q", &state.q),
        ("qd", &state.qd),
        ("lever_angle", &state.lever_angle),
        ("lever_rate", &state.lever_rate),
        ("wheel_rate", std::slice::from_ref(&state.wheel_rate)),
        ("distance", std::slice::from_ref(&state.distance)),
    ];
    for (quantity, v) in lists {
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Some((t, DivergenceCause::NonFinite { quantity, index }));
        }
    }
    for (side, e) in info.grip_error.iter().enumerate() {
        // NaN info (a refused step) counts too
        if e.is_nan() || *e > GRIP_ERROR_BOUND_M {
            return Some((t_before, DivergenceCause::GripError { side, error_m: *e }));
        }
    }
    if plant.params().joint_limit_stiffness_nm_per_rad > 0.0 {
        let (lo, hi) = plant.joint_limits();
        for (joint, q) in state.q.iter().enumerate() {
            let excess = if *q > hi[joint] { q - hi[joint] } else { (q - lo[joint]).min(0.0) };
            if excess.abs() > LIMIT_EXCESS_BOUND_RAD {
                return Some((t, DivergenceCause::JointPastLimit { joint, excess_rad: excess }));
            }
        }
    }
    None
}

/// What [`run_steps`] shows its observer of every step k = 0..=steps. Both hooks get the step
/// index, the plant state, the joint torques the controller computed for this step (N·m, model
/// order) and the controller's phase after its phase rule.
pub trait StepObserver {
    /// Step `k`, after the controller, before the plant: `state` is the state the torques were
    /// computed from (time `state.t`).
    fn control(&mut self, k: usize, state: &PlantState, tau: &[f64], phase: Phase);

    /// Step `k` after the plant advanced `state` by dt with `tau`, `info` what the plant did; at
    /// the last index (k = steps) the plant does not step: `info` is None and `state` is as
    /// [`StepObserver::control`] saw it. Not called for a step whose state diverged.
    fn stepped(&mut self, k: usize, state: &PlantState, tau: &[f64], phase: Phase, info: Option<&StepInfo>) {
        let _ = (k, state, tau, phase, info);
    }

    /// Step `k` diverged ([`run_steps`] returns [`SimError::Diverged`] next): `info` is what the
    /// plant computed at the start of that step (grip errors, limit torques of the last valid
    /// state, the one [`StepObserver::control`] saw last).
    fn diverged(&mut self, k: usize, info: &StepInfo) {
        let _ = (k, info);
    }
}

/// Observes nothing (for timing the loop).
impl StepObserver for () {
    fn control(&mut self, _: usize, _: &PlantState, _: &[f64], _: Phase) {}
}

/// Plant steps of `seconds` at the step `dt_s` (both s): round(seconds / dt).
pub fn step_count(seconds: f64, dt_s: f64) -> usize {
    (seconds / dt_s).round() as usize
}

/// The simulation loop, the one every simulation and every fitness evaluation runs: for
/// k = 0..=steps the controller computes the torques from the state (and the clutches engaged in
/// the previous step) at every control step (every step, or every round(control_dt / dt) steps
/// with the torques held in between: see the module docs), then, for k < steps, the plant
/// advances the state by its dt with them. The observer sees every step ([`StepObserver`]).
/// Errors: the controller refusing the state ([`SimError::Dynamics`]) or a diverged state after
/// a plant step ([`SimError::Diverged`] with its time and cause, see the module docs).
/// Allocates nothing itself.
pub fn run_steps<O: StepObserver + ?Sized>(
    plant: &mut Plant,
    controller: &mut Controller,
    state: &mut PlantState,
    steps: usize,
    observer: &mut O,
) -> Result<(), SimError> {
    let dt = plant.params().dt_s;
    let every = plant.params().control_every();
    let control_dt = every as f64 * dt;
    let mut engaged = [false; 2];
    for k in 0..=steps {
        if k % every == 0 {
            let sense = LeverSense { angle: state.lever_angle, engaged };
            controller
                .step(&state.q, &state.qd, &sense, control_dt)
                .map_err(|source| SimError::Dynamics { during: "controller", source })?;
        }
        let (tau, phase) = (controller.torques(), controller.phase());
        observer.control(k, state, tau, phase);
        if k < steps {
            let t_before = state.t;
            let info = plant.step(state, tau);
            engaged = info.clutch_engaged;
            if let Some((t_s, cause)) = check_state(plant, state, &info, t_before) {
                observer.diverged(k, &info);
                return Err(SimError::Diverged { t_s, cause });
            }
            observer.stepped(k, state, tau, phase, Some(&info));
        } else {
            observer.stepped(k, state, tau, phase, None);
        }
    }
    Ok(())
}

/// What [`simulate`] returns.
pub struct SimResult {
    /// The recorded channels, up to the last valid step when the run diverged.
    pub trajectory: TimeSeries,
    /// The effort integrals over the simulated (valid) steps.
    pub effort: EffortMeter,
    /// Summary: metrics, phase switches, clutch engagement, worst grip error, pushes, the
    /// divergence (null when none).
    pub summary: serde_json::Value,
    /// Where and why the run stopped early (None: it ran all its steps).
    pub divergence: Option<Divergence>,
}

/// A run that diverged ([`SimError::Diverged`] turned into a result by [`simulate`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Time of the first invalid state, s.
    pub t_s: f64,
    pub cause: DivergenceCause,
    /// The cause in words, the joint named.
    pub description: String,
    /// The last valid state (the one the diverging step started from).
    pub before: LastState,
}

/// The last valid state of a diverged run, in the numbers that tell why (SI units, index 0
/// right, 1 left; joint angles in the model's limits convention).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LastState {
    /// Time, s.
    pub t_s: f64,
    /// Grip position errors, m, and rotational grip errors, rad.
    pub grip_error_m: [f64; 2],
    pub grip_angle_rad: [f64; 2],
    /// Largest passive joint-limit torque, N·m.
    pub limit_torque_max_nm: f64,
    /// Joints beyond their limits: (name, q − limit rad).
    pub beyond_limits: Vec<(String, f64)>,
    /// Shoulder elevations (rad) of the right and left arm (NaN without such joints): the mass
    /// matrix is singular at 0.
    pub shoulder_elv_rad: [f64; 2],
    /// The fastest joint: (name, q̇ rad/s).
    pub fastest_joint: (String, f64),
    /// Lever rates, rad/s, and wheel rate, rad/s.
    pub lever_rate: [f64; 2],
    pub wheel_rate: f64,
}

/// Scalar channels of the trajectory besides q and tau, in output order.
const SCALARS: [&str; 18] = [
    "lever_angle_r",
    "lever_angle_l",
    "lever_rate_r",
    "lever_rate_l",
    "wheel_angle",
    "wheel_rate",
    "distance",
    "clutch_r",
    "clutch_l",
    "clutch_torque_r",
    "clutch_torque_l",
    "grip_error_r",
    "grip_error_l",
    "grip_angle_r",
    "grip_angle_l",
    "limit_torque_max",
    "phase",
    "joint_power",
];

/// The observer of [`simulate`]: the effort integrals at every step, the trajectory every
/// `every` steps (the state after the step, the step's torques), the summary's counts, and the
/// state each step started from (for a divergence report).
struct Recorder {
    every: usize,
    q_out: Vec<Vec<f64>>,
    tau_out: Vec<Vec<f64>>,
    scalars: Vec<Vec<f64>>,
    grip_f: [Vec<[f64; 3]>; 2],
    effort: EffortMeter,
    /// The clutches of the last plant step.
    engaged: [bool; 2],
    worst_grip: f64,
    worst_grip_angle: f64,
    worst_limit_torque: f64,
    engaged_steps: usize,
    pushes: usize,
    last_phase: Phase,
    /// The state the current step started from.
    last: PlantState,
    /// The plant's info of a diverged step.
    diverged_info: Option<StepInfo>,
}

impl Recorder {
    fn new(n: usize, rows: usize, every: usize, start: &PlantState, start_phase: Phase) -> Self {
        Recorder {
            every,
            q_out: vec![Vec::with_capacity(rows); n],
            tau_out: vec![Vec::with_capacity(rows); n],
            scalars: vec![Vec::with_capacity(rows); SCALARS.len()],
            grip_f: [Vec::with_capacity(rows), Vec::with_capacity(rows)],
            effort: EffortMeter::new(),
            engaged: [false; 2],
            worst_grip: 0.0,
            worst_grip_angle: 0.0,
            worst_limit_torque: 0.0,
            engaged_steps: 0,
            pushes: 0,
            last_phase: start_phase,
            last: start.clone(),
            diverged_info: None,
        }
    }

    /// The report of a divergence at `t_s` for `cause` from the last valid state.
    fn divergence(&self, model: &Model, t_s: f64, cause: DivergenceCause, lower: &[f64], upper: &[f64]) -> Divergence {
        let name = |j: usize| model.joints().get(j).map_or_else(|| format!("#{j}"), |x| x.name.clone());
        let description = match cause {
            DivergenceCause::JointPastLimit { joint, excess_rad } => {
                format!("joint {} is {:.1}° past its limit", name(joint), excess_rad.to_degrees())
            }
            DivergenceCause::NonFinite { quantity: q @ ("q" | "qd"), index } => {
                format!("{q} of joint {} became non-finite", name(index))
            }
            c => c.to_string(),
        };
        let st = &self.last;
        let info = self.diverged_info;
        let beyond_limits =
            st.q.iter()
                .enumerate()
                .filter_map(|(j, q)| {
                    let e = if *q > upper[j] { q - upper[j] } else { (q - lower[j]).min(0.0) };
                    (e != 0.0).then(|| (name(j), e))
                })
                .collect();
        let elv = |sfx: &str| model.joint_index(&format!("shoulder_elv{sfx}")).map_or(f64::NAN, |i| st.q[i]);
        let fastest =
            st.qd.iter().enumerate().fold((0usize, 0.0f64), |b, (j, v)| if v.abs() > b.1.abs() { (j, *v) } else { b });
        Divergence {
            t_s,
            cause,
            description,
            before: LastState {
                t_s: st.t,
                grip_error_m: info.map_or([f64::NAN; 2], |i| i.grip_error),
                grip_angle_rad: info.map_or([f64::NAN; 2], |i| i.grip_angle),
                limit_torque_max_nm: info.map_or(f64::NAN, |i| i.limit_torque_max),
                beyond_limits,
                shoulder_elv_rad: [elv("_r"), elv("_l")],
                fastest_joint: (name(fastest.0), fastest.1),
                lever_rate: st.lever_rate,
                wheel_rate: st.wheel_rate,
            },
        }
    }
}

impl StepObserver for Recorder {
    fn control(&mut self, _k: usize, state: &PlantState, tau: &[f64], phase: Phase) {
        if phase == Phase::Push && self.last_phase == Phase::Recovery {
            self.pushes += 1;
        }
        self.last_phase = phase;
        self.effort.add(state.t, tau, &state.qd, state.distance);
        // copies in place (a derived clone_from would allocate)
        let last = &mut self.last;
        last.t = state.t;
        last.q.copy_from_slice(&state.q);
        last.qd.copy_from_slice(&state.qd);
        last.lever_angle = state.lever_angle;
        last.lever_rate = state.lever_rate;
        last.wheel_angle = state.wheel_angle;
        last.wheel_rate = state.wheel_rate;
        last.distance = state.distance;
    }

    fn diverged(&mut self, _k: usize, info: &StepInfo) {
        self.diverged_info = Some(*info);
    }

    fn stepped(&mut self, k: usize, state: &PlantState, tau: &[f64], phase: Phase, info: Option<&StepInfo>) {
        if let Some(i) = info {
            self.engaged = i.clutch_engaged;
            self.engaged_steps += usize::from(self.engaged[0] || self.engaged[1]);
            self.worst_grip = self.worst_grip.max(i.grip_error[0]).max(i.grip_error[1]);
            self.worst_grip_angle = self.worst_grip_angle.max(i.grip_angle[0]).max(i.grip_angle[1]);
            self.worst_limit_torque = self.worst_limit_torque.max(i.limit_torque_max);
        }
        if !k.is_multiple_of(self.every) {
            return;
        }
        for (j, (q, t)) in state.q.iter().zip(tau).enumerate() {
            self.q_out[j].push(*q);
            self.tau_out[j].push(*t);
        }
        let i = info.copied().unwrap_or(StepInfo {
            clutch_engaged: self.engaged,
            clutch_torque: [0.0; 2],
            ratchet_engaged: false,
            ratchet_torque: 0.0,
            grip_force: [[f64::NAN; 3]; 2],
            grip_error: [f64::NAN; 2],
            grip_angle: [f64::NAN; 2],
            grip_moment: [[f64::NAN; 3]; 2],
            limit_torque_max: f64::NAN,
            limit_joint: None,
        });
        let power: f64 = tau.iter().zip(&state.qd).map(|(a, b)| a * b).sum();
        let vals = [
            state.lever_angle[0],
            state.lever_angle[1],
            state.lever_rate[0],
            state.lever_rate[1],
            state.wheel_angle,
            state.wheel_rate,
            state.distance,
            f64::from(u8::from(i.clutch_engaged[0])),
            f64::from(u8::from(i.clutch_engaged[1])),
            i.clutch_torque[0],
            i.clutch_torque[1],
            i.grip_error[0],
            i.grip_error[1],
            i.grip_angle[0],
            i.grip_angle[1],
            i.limit_torque_max,
            if phase == Phase::Push { 1.0 } else { 0.0 },
            power,
        ];
        for (c, v) in self.scalars.iter_mut().zip(vals) {
            c.push(v);
        }
        self.grip_f[0].push(i.grip_force[0]);
        self.grip_f[1].push(i.grip_force[1]);
    }
}

/// Runs `seconds` of simulation from `state` ([`run_steps`]), sampling every `output_every`
/// steps. A divergence is a result, not an error: the run stops there and the result has the
/// trajectory and integrals up to the last valid step and [`SimResult::divergence`] set (also
/// in the summary, `divergence`). Errors: the controller refusing the state
/// ([`SimError::Dynamics`]).
pub fn simulate(
    plant: &mut Plant,
    controller: &mut Controller,
    state: &mut PlantState,
    seconds: f64,
    output_every: usize,
) -> Result<SimResult, SimError> {
    let model = plant.model();
    let n = model.nq();
    let dt = plant.params().dt_s;
    let steps = step_count(seconds, dt);
    let every = output_every.max(1);
    let mut rec = Recorder::new(n, steps / every + 1, every, state, controller.phase());
    let divergence = match run_steps(plant, controller, state, steps, &mut rec) {
        Ok(()) => None,
        Err(SimError::Diverged { t_s, cause }) => {
            let (lo, hi) = plant.joint_limits();
            Some(rec.divergence(model, t_s, cause, lo, hi))
        }
        Err(e) => return Err(e),
    };
    let Recorder {
        mut q_out,
        mut tau_out,
        scalars,
        grip_f,
        effort,
        worst_grip,
        worst_grip_angle,
        worst_limit_torque,
        engaged_steps,
        pushes,
        ..
    } = rec;
    let len = q_out.first().map_or(scalars[0].len(), Vec::len);
    let mut ts = TimeSeries::new("simulation", 1.0 / (dt * every as f64), 0.0, len);
    for (j, joint) in model.joints().iter().enumerate() {
        let q = std::mem::take(&mut q_out[j]);
        ts.push(Channel::scalar(format!("q.{}", joint.name), ChannelKind::Angle, "rad", "rad", q));
    }
    for (j, joint) in model.joints().iter().enumerate() {
        let t = std::mem::take(&mut tau_out[j]);
        ts.push(Channel::scalar(format!("tau.{}", joint.name), ChannelKind::Moment, "N·m", "N·m", t));
    }
    for (name, v) in SCALARS.iter().zip(scalars) {
        let (kind, unit) = match *name {
            n if n.starts_with("lever_angle") || n == "wheel_angle" || n.starts_with("grip_angle") => {
                (ChannelKind::Angle, "rad")
            }
            n if n.ends_with("_rate") || n.starts_with("lever_rate") => (ChannelKind::AngularVelocity, "rad/s"),
            n if n.starts_with("clutch_torque") || n == "limit_torque_max" => (ChannelKind::Moment, "N·m"),
            "distance" | "grip_error_r" | "grip_error_l" => (ChannelKind::Other, "m"),
            "joint_power" => (ChannelKind::Other, "W"),
            _ => (ChannelKind::Other, "1"),
        };
        ts.push(Channel::scalar(*name, kind, unit, unit, v));
    }
    let [gr, gl] = grip_f;
    ts.push(Channel::point("grip_force_r", ChannelKind::Force, "N", "N", gr));
    ts.push(Channel::point("grip_force_l", ChannelKind::Force, "N", "N", gl));
    let control_dt = plant.params().control_every() as f64 * dt;
    ts.provenance.push(format!(
        "propel simulate: {steps} steps of {dt} s, controller every {control_dt} s, output every {every} steps"
    ));
    if let Some(d) = &divergence {
        ts.provenance
            .push(format!("diverged at t = {:.3} s: {}; recorded up to the last valid step", d.t_s, d.description));
    }
    let summary = json!({
        "seconds": seconds,
        "seconds_simulated": effort.duration_s,
        "dt_s": dt,
        "control_dt_s": control_dt,
        "distance_m": effort.distance_m,
        "work_abs_j": effort.work_abs_j,
        "work_positive_j": effort.work_positive_j,
        "torque_squared": effort.torque_squared,
        "energy_per_distance_j_per_m": effort.energy_per_distance(),
        "phase_switches": controller.switches(),
        "pushes_started": pushes,
        "clutch_engaged_fraction": engaged_steps as f64 / steps.max(1) as f64,
        "max_grip_error_m": worst_grip,
        "max_grip_angle_rad": worst_grip_angle,
        "max_limit_torque_nm": worst_limit_torque,
        "divergence": divergence,
    });
    Ok(SimResult { trajectory: ts, effort, summary, divergence })
}

/// A start posture guess for the IK onto the handles: shoulder elevation 10°, elbow 90°.
pub fn posture_guess(model: &Model) -> Vec<f64> {
    let mut q = vec![0.0; model.nq()];
    for sfx in ["_r", "_l"] {
        for (j, v) in [("shoulder_elv", 10.0f64), ("elbow_flex", 90.0)] {
            if let Some(i) = model.joint_index(&format!("{j}{sfx}")) {
                q[i] = v.to_radians();
            }
        }
    }
    q
}

/// The hand-tuned set: [`posture_controller`] towards the postures at lever ±0.35 rad (±20°),
/// switching at ±0.17 rad, stiffness/damping per joint group (shoulder 60 N·m/rad, 3 N·m·s/rad;
/// elbow 40, 2; pronation 5, 0.1; wrist 3, 0.05), the paper's torque limits (shoulder ±25, elbow and
/// forearm ±20, wrist ±10 N·m), oscillator lag 0.01 s. Returns it with the start state (lever at
/// −0.28 rad, at rest).
pub fn hand_tuned(plant: &mut Plant, model: &Model) -> Result<(ControllerParams, PlantState), SimError> {
    let g = posture_guess(model);
    let front = plant.initial_state([0.35; 2], &g)?.q;
    let back = plant.initial_state([-0.35; 2], &g)?.q;
    let state = plant.initial_state([-0.28; 2], &g)?;
    let n = model.nq();
    let (mut k, mut c, mut lim) = (vec![0.0; n], vec![0.0; n], vec![[0.0; 2]; n]);
    for (i, j) in model.joints().iter().enumerate() {
        let (kk, cc, l) = match j.name.split('_').next().unwrap_or("") {
            "shoulder" => (60.0, 3.0, 25.0),
            "elbow" => (40.0, 2.0, 20.0),
            "pro" => (5.0, 0.1, 20.0),
            _ => (3.0, 0.05, 10.0),
        };
        (k[i], c[i], lim[i]) = (kk, cc, [-l, l]);
    }
    let sw = PhaseSwitch::LeverAngle { push_at_rad: -0.17, recovery_at_rad: 0.17 };
    Ok((posture_controller(&front, &back, &k, &c, &lim, sw, 0.01), state))
}

/// A hand-tuned controller in the paper's form (β = 0, s = 0: each oscillator then follows its
/// feedback with the lag τ, n ≈ feed), with the feedback (8) acting as PD control with gravity
/// compensation towards two postures: the arm at the lever's front (`q_front`, the push target)
/// and at its back (`q_back`, the recovery target): p_i = −k_i θ*_i, k_i = −stiffness_i (N·m/rad),
/// c_i = −damping_i (N·m·s/rad), gain 1 (so INV enters in N·m). Phases switch on the lever angle
/// (`switch`). `limits` per joint [min, max] N·m.
pub fn posture_controller(
    q_front: &[f64],
    q_back: &[f64],
    stiffness: &[f64],
    damping: &[f64],
    limits: &[[f64; 2]],
    switch: PhaseSwitch,
    tau_s: f64,
) -> ControllerParams {
    let n = q_front.len();
    let osc = OscillatorParams::paper_form(tau_s, tau_s, 2.0);
    let phase = |target: &[f64]| {
        let mut p = PhaseParams::uniform(n, osc);
        for i in 0..n {
            p.k[i] = -stiffness[i];
            p.c[i] = -damping[i];
            p.p[i] = stiffness[i] * target[i];
        }
        p
    };
    ControllerParams {
        push: phase(q_front),
        recovery: phase(q_back),
        gain: vec![1.0; n],
        limits: limits.to_vec(),
        switch,
        gravity_feedback: true,
        start_phase: Phase::Push,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hand-tuned set ([`hand_tuned`]) on the sample's seating, 6° slope: at least 3
    /// push/recovery cycles in 5 s with the chair going forward, the lever sweeping past both
    /// switch angles in every cycle, torques within the limits.
    #[test]
    fn hand_tuned_posture_controller_propels_the_chair() {
        let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params).unwrap();
        let (cp, mut state) = hand_tuned(&mut plant, &model).unwrap();
        let lim = cp.limits.clone();
        let th = 0.17;
        let mut ctrl = Controller::new(&model, cp).unwrap();
        let r = simulate(&mut plant, &mut ctrl, &mut state, 5.0, 10).unwrap();
        eprintln!("{}", r.summary);
        assert!(r.summary["pushes_started"].as_u64().unwrap() >= 3, "{}", r.summary);
        assert!(r.effort.distance_m > 0.5, "{}", r.summary);
        // The lever trace: between consecutive push starts it reaches past +th and back to -th.
        let col = |name: &str| match &r.trajectory.channel(name).unwrap().samples {
            crate::series::Samples::Scalar(v) => v.clone(),
            _ => unreachable!(),
        };
        let (lever, phase) = (col("lever_angle_r"), col("phase"));
        let starts: Vec<usize> = (1..phase.len()).filter(|&i| phase[i] == 1.0 && phase[i - 1] == 0.0).collect();
        assert!(starts.len() >= 3);
        for w in starts.windows(2) {
            let seg = &lever[w[0] - 1..w[1]];
            let (lo, hi) = seg.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
            assert!(hi >= th && lo <= -th + 0.01, "cycle {:?}: lever {lo:.3}..{hi:.3} rad", w);
        }
        for (i, j) in model.joints().iter().enumerate() {
            let t = col(&format!("tau.{}", j.name));
            assert!(t.iter().all(|v| *v >= lim[i][0] && *v <= lim[i][1]), "{}", j.name);
        }
    }

    /// Records the torques of every step.
    struct Torques(Vec<Vec<f64>>);
    impl StepObserver for Torques {
        fn control(&mut self, _: usize, _: &PlantState, tau: &[f64], _: Phase) {
            self.0.push(tau.to_vec());
        }
    }

    /// `control_dt_s`: with 0.05 s the torques are constant over each block of 50 plant steps and
    /// change only at block starts; with control_dt = dt the run is bit-identical to the default
    /// (every step); and the held run is a different motion.
    #[test]
    fn control_dt_holds_the_torques_between_updates() {
        let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375).unwrap();
        let steps = 600;
        let run = |control_dt: f64| {
            let p = crate::sim::plant::PlantParams { control_dt_s: control_dt, ..params.clone() };
            let mut plant = Plant::new(&model, p).unwrap();
            let (cp, mut st) = hand_tuned(&mut plant, &model).unwrap();
            let mut ctrl = Controller::new(&model, cp).unwrap();
            let mut obs = Torques(Vec::new());
            run_steps(&mut plant, &mut ctrl, &mut st, steps, &mut obs).unwrap();
            (obs.0, st)
        };
        let (every, end) = run(0.0);
        let (same, end_same) = run(params.dt_s);
        assert_eq!(every, same);
        assert_eq!(end, end_same);
        let (held, end_held) = run(0.05);
        assert_eq!(held.len(), steps + 1);
        let m = 50;
        for (k, t) in held.iter().enumerate() {
            assert_eq!(t, &held[k - k % m], "step {k}");
        }
        let changes: Vec<usize> = (1..held.len()).filter(|&k| held[k] != held[k - 1]).collect();
        eprintln!("control_dt 0.05 s: torques changed at steps {changes:?}");
        assert!(changes.len() >= 10 && changes.iter().all(|k| k % m == 0), "{changes:?}");
        assert!(end_held.q != end.q);
    }

    /// A run that diverges (a grip spring far too stiff for the explicit step: ω dt ≈ 10) is a
    /// result: the trajectory up to the last valid step, all of it finite, the divergence's time
    /// and cause in the result and the summary; the effort integrals stop there.
    #[test]
    fn a_divergence_is_a_result_with_the_trajectory_up_to_it() {
        let (model, mut params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375).unwrap();
        params.grip_stiffness_n_per_m = 1e7;
        let mut plant = Plant::new(&model, params).unwrap();
        let (cp, mut state) = hand_tuned(&mut plant, &model).unwrap();
        let mut ctrl = Controller::new(&model, cp).unwrap();
        let r = simulate(&mut plant, &mut ctrl, &mut state, 1.0, 1).unwrap();
        let d = r.divergence.clone().expect("the stiff grip diverges");
        eprintln!("{d:?}");
        assert!(d.t_s > 0.0 && d.t_s < 0.2, "{d:?}");
        let rows = r.trajectory.len;
        assert!(rows >= 1 && (rows as f64) <= d.t_s / 1e-3 + 1.0, "{rows} rows, diverged at {}", d.t_s);
        for c in &r.trajectory.channels {
            if let crate::series::Samples::Scalar(v) = &c.samples
                && c.name.starts_with("q.")
            {
                assert!(v.iter().all(|x| x.is_finite()), "{}", c.name);
            }
        }
        assert_eq!(r.summary["divergence"]["t_s"].as_f64(), Some(d.t_s));
        assert_eq!(r.summary["divergence"]["description"].as_str(), Some(d.description.as_str()));
        assert!(r.effort.duration_s < d.t_s + 1e-9, "{}", r.effort.duration_s);
        assert!(d.before.t_s < d.t_s + 1e-12 && d.before.grip_error_m.iter().all(|e| e.is_finite()), "{d:?}");
    }

    /// The state checks of the loop: a joint past its limit by more than the bound and a
    /// non-finite rate are named; a state within bounds passes.
    #[test]
    fn state_checks_name_the_cause() {
        let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params).unwrap();
        let (_, st) = hand_tuned(&mut plant, &model).unwrap();
        let mut s = st.clone();
        let info = plant.step(&mut s, &vec![0.0; model.nq()]);
        assert_eq!(check_state(&plant, &s, &info, 0.0), None);
        let elbow = model.joint_index("elbow_flex_l").unwrap();
        let (_, hi) = plant.joint_limits();
        let mut bad = s.clone();
        bad.q[elbow] = hi[elbow] + LIMIT_EXCESS_BOUND_RAD + 0.01;
        match check_state(&plant, &bad, &info, 0.0) {
            Some((_, DivergenceCause::JointPastLimit { joint, excess_rad })) => {
                assert_eq!(joint, elbow);
                assert!((excess_rad - LIMIT_EXCESS_BOUND_RAD - 0.01).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        let mut bad = s.clone();
        bad.qd[3] = f64::NAN;
        assert_eq!(
            check_state(&plant, &bad, &info, 0.0).map(|c| c.1),
            Some(DivergenceCause::NonFinite { quantity: "qd", index: 3 })
        );
    }
}
