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
//! Output channels (SI): `q.<joint>` (rad), `tau.<joint>` (N·m), `lever_angle_r/_l` (rad),
//! `lever_rate_r/_l` (rad/s), `wheel_angle` (rad), `wheel_rate` (rad/s), `distance` (m),
//! `clutch_r/_l` (1 engaged, 0 free), `clutch_torque_r/_l` (N·m), `grip_force_r/_l` (N, on the
//! hand), `grip_error_r/_l` (m), `phase` (1 push, 0 recovery), `joint_power` (Σ τ θ̇, W).

use super::SimError;
use super::controller::{Controller, ControllerParams, LeverSense, Phase, PhaseParams, PhaseSwitch};
use super::matsuoka::OscillatorParams;
use super::metrics::EffortMeter;
use super::plant::{Plant, PlantState, StepInfo};
use crate::model::Model;
use crate::series::{Channel, ChannelKind, TimeSeries};
use serde_json::json;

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
/// the previous step), then, for k < steps, the plant advances the state by its dt with them.
/// The observer sees every step ([`StepObserver`]). Errors: the controller refusing the state
/// ([`SimError::Dynamics`]) or a diverged state, non-finite joint angles or distance after a
/// plant step ([`SimError::Diverged`], at the state's time). Allocates nothing itself.
pub fn run_steps<O: StepObserver + ?Sized>(
    plant: &mut Plant,
    controller: &mut Controller,
    state: &mut PlantState,
    steps: usize,
    observer: &mut O,
) -> Result<(), SimError> {
    let dt = plant.params().dt_s;
    let mut engaged = [false; 2];
    for k in 0..=steps {
        let sense = LeverSense { angle: state.lever_angle, engaged };
        controller
            .step(&state.q, &state.qd, &sense, dt)
            .map_err(|source| SimError::Dynamics { during: "controller", source })?;
        let (tau, phase) = (controller.torques(), controller.phase());
        observer.control(k, state, tau, phase);
        if k < steps {
            let info = plant.step(state, tau);
            engaged = info.clutch_engaged;
            if !(state.q.iter().all(|v| v.is_finite()) && state.distance.is_finite()) {
                return Err(SimError::Diverged { t_s: state.t });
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
    pub trajectory: TimeSeries,
    pub effort: EffortMeter,
    /// Summary: metrics, phase switches, clutch engagement, worst grip error, pushes.
    pub summary: serde_json::Value,
}

/// Scalar channels of the trajectory besides q and tau, in output order.
const SCALARS: [&str; 15] = [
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
    "phase",
    "joint_power",
];

/// The observer of [`simulate`]: the effort integrals at every step, the trajectory every
/// `every` steps (the state after the step, the step's torques), the summary's counts.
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
    engaged_steps: usize,
    pushes: usize,
    last_phase: Phase,
}

impl Recorder {
    fn new(n: usize, rows: usize, every: usize, start_phase: Phase) -> Self {
        Recorder {
            every,
            q_out: vec![Vec::with_capacity(rows); n],
            tau_out: vec![Vec::with_capacity(rows); n],
            scalars: vec![Vec::with_capacity(rows); SCALARS.len()],
            grip_f: [Vec::with_capacity(rows), Vec::with_capacity(rows)],
            effort: EffortMeter::new(),
            engaged: [false; 2],
            worst_grip: 0.0,
            engaged_steps: 0,
            pushes: 0,
            last_phase: start_phase,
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
    }

    fn stepped(&mut self, k: usize, state: &PlantState, tau: &[f64], phase: Phase, info: Option<&StepInfo>) {
        if let Some(i) = info {
            self.engaged = i.clutch_engaged;
            self.engaged_steps += usize::from(self.engaged[0] || self.engaged[1]);
            self.worst_grip = self.worst_grip.max(i.grip_error[0]).max(i.grip_error[1]);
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
/// steps. Errors as [`run_steps`] (a divergence is [`SimError::Diverged`]).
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
    let mut rec = Recorder::new(n, steps / every + 1, every, controller.phase());
    run_steps(plant, controller, state, steps, &mut rec)?;
    let Recorder { mut q_out, mut tau_out, scalars, grip_f, effort, worst_grip, engaged_steps, pushes, .. } = rec;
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
            n if n.starts_with("lever_angle") || n == "wheel_angle" => (ChannelKind::Angle, "rad"),
            n if n.ends_with("_rate") || n.starts_with("lever_rate") => (ChannelKind::AngularVelocity, "rad/s"),
            n if n.starts_with("clutch_torque") => (ChannelKind::Moment, "N·m"),
            "distance" | "grip_error_r" | "grip_error_l" => (ChannelKind::Other, "m"),
            "joint_power" => (ChannelKind::Other, "W"),
            _ => (ChannelKind::Other, "1"),
        };
        ts.push(Channel::scalar(*name, kind, unit, unit, v));
    }
    let [gr, gl] = grip_f;
    ts.push(Channel::point("grip_force_r", ChannelKind::Force, "N", "N", gr));
    ts.push(Channel::point("grip_force_l", ChannelKind::Force, "N", "N", gl));
    ts.provenance.push(format!("propel simulate: {steps} steps of {dt} s, output every {every} steps"));
    let summary = json!({
        "seconds": seconds,
        "dt_s": dt,
        "distance_m": effort.distance_m,
        "work_abs_j": effort.work_abs_j,
        "work_positive_j": effort.work_positive_j,
        "torque_squared": effort.torque_squared,
        "energy_per_distance_j_per_m": effort.energy_per_distance(),
        "phase_switches": controller.switches(),
        "pushes_started": pushes,
        "clutch_engaged_fraction": engaged_steps as f64 / steps.max(1) as f64,
        "max_grip_error_m": worst_grip,
    });
    Ok(SimResult { trajectory: ts, effort, summary })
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
}
