//! The neural controller of the paper's section III.B: one Matsuoka oscillator per joint
//! ([`super::matsuoka`]), driven by the sensory feedback of equation (8),
//!
//! ```text
//! feed_i = k_i θ_i + c_i θ̇_i + p_i + INV_i(0, 0, θ)
//! ```
//!
//! with INV(0, 0, θ) the joint torques that hold the current posture against gravity (RNEA with zero
//! velocity and acceleration: [`crate::dynamics::rnea::gravity_torques`], N·m), and joint torque
//! τ_i = gain_i · n_i clipped to the joint's limits (the paper's ±25 / ±20 / ±10 N·m or the
//! envelopes stage's values: [`crate::kinetics::envelopes::torque_limits`]).
//!
//! The paper tunes separate parameters for the driving (push) and the recovery phase; here each
//! phase has its own oscillator parameters and (k, c, p) per joint, and the oscillator states carry
//! over when the phase switches. The paper does not say when the phase switches, so the rule is
//! explicit and configurable ([`PhaseSwitch`]):
//! * `LeverAngle`: push once the lever is back at `push_at_rad` or behind it, recovery once it is
//!   forward at `recovery_at_rad` or beyond (hysteresis between the two);
//! * `Clutch`: recovery once no clutch is engaged after at least one was (the lever stopped driving
//!   the wheel), push once the lever is back at `push_at_rad`.
//!
//! The lever angle is that of side 0 (right) unless only the left has one. Units: angles rad,
//! velocities rad/s, torques N·m; `k` in 1/rad, `c` in s/rad, `p` dimensionless like the neuron
//! inputs (the paper adds INV in N·m to the same input, so a neuron unit is effectively N·m).
//! No allocation per step.

use super::SimError;
use super::matsuoka::{OscillatorBank, OscillatorParams};
use crate::dynamics::{Data, DynamicsError, rnea::gravity_torques};
use crate::model::Model;
use serde::{Deserialize, Serialize};

/// Push (driving) or recovery phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Push,
    Recovery,
}

/// When the controller changes phase (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum PhaseSwitch {
    /// Lever-angle thresholds (rad): push at or behind `push_at_rad`, recovery at or beyond
    /// `recovery_at_rad` (`push_at_rad < recovery_at_rad`).
    LeverAngle { push_at_rad: f64, recovery_at_rad: f64 },
    /// Recovery when the clutches disengage after a push; push at or behind `push_at_rad`.
    Clutch { push_at_rad: f64 },
}

impl Default for PhaseSwitch {
    /// The sample's lever sweep, −16° .. +16°.
    fn default() -> Self {
        PhaseSwitch::LeverAngle { push_at_rad: (-16f64).to_radians(), recovery_at_rad: 16f64.to_radians() }
    }
}

/// One phase's parameters, one entry per joint (model q order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseParams {
    pub oscillators: Vec<OscillatorParams>,
    /// Proportional feedback coefficient k (1/rad).
    pub k: Vec<f64>,
    /// Derivative feedback coefficient c (s/rad).
    pub c: Vec<f64>,
    /// Stationary signal p.
    pub p: Vec<f64>,
}

impl PhaseParams {
    /// `n` joints with the given oscillator and zero feedback gains.
    pub fn uniform(n: usize, osc: OscillatorParams) -> Self {
        PhaseParams { oscillators: vec![osc; n], k: vec![0.0; n], c: vec![0.0; n], p: vec![0.0; n] }
    }

    /// Checks the lengths against `n` joints and the numbers; `phase` (`push`, `recovery`) names
    /// the phase in the error.
    fn validate(&self, n: usize, phase: &'static str) -> Result<(), SimError> {
        for (field, len) in
            [("oscillators", self.oscillators.len()), ("k", self.k.len()), ("c", self.c.len()), ("p", self.p.len())]
        {
            if len != n {
                return Err(SimError::PhaseLength { phase, field, len, joints: n });
            }
        }
        for (index, o) in self.oscillators.iter().enumerate() {
            o.validate().map_err(|e| SimError::PhaseOscillator { phase, index, source: Box::new(e) })?;
        }
        for (field, v) in [("k", &self.k), ("c", &self.c), ("p", &self.p)] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(SimError::PhaseValue { phase, field, index, value: v[index] });
            }
        }
        Ok(())
    }
}

/// Everything the controller needs, per joint in model q order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerParams {
    pub push: PhaseParams,
    pub recovery: PhaseParams,
    /// Torque per unit oscillator output (N·m).
    pub gain: Vec<f64>,
    /// Torque limits [min, max] (N·m).
    pub limits: Vec<[f64; 2]>,
    pub switch: PhaseSwitch,
    /// Include INV(0, 0, θ) (gravity compensation) in the feedback (default true: equation (8)).
    #[serde(default = "yes")]
    pub gravity_feedback: bool,
    /// Phase at the start.
    pub start_phase: Phase,
}

fn yes() -> bool {
    true
}

impl ControllerParams {
    /// Checks lengths against `n` joints and the numbers.
    pub fn validate(&self, n: usize) -> Result<(), SimError> {
        self.push.validate(n, "push")?;
        self.recovery.validate(n, "recovery")?;
        if self.gain.len() != n || self.limits.len() != n {
            return Err(SimError::ControllerLength { gain: self.gain.len(), limits: self.limits.len(), joints: n });
        }
        for (index, l) in self.limits.iter().enumerate() {
            if !(l[0].is_finite() && l[1].is_finite() && l[0] <= l[1]) {
                return Err(SimError::TorqueLimits { index, limits: *l });
            }
        }
        if let Some(index) = self.gain.iter().position(|g| !g.is_finite()) {
            return Err(SimError::Gain { index, value: self.gain[index] });
        }
        match self.switch {
            PhaseSwitch::LeverAngle { push_at_rad, recovery_at_rad } => {
                if !push_at_rad.is_finite() || !recovery_at_rad.is_finite() || push_at_rad >= recovery_at_rad {
                    return Err(SimError::SwitchOrder { push_at_rad, recovery_at_rad });
                }
            }
            PhaseSwitch::Clutch { push_at_rad } => {
                if !push_at_rad.is_finite() {
                    return Err(SimError::SwitchAngle { push_at_rad });
                }
            }
        }
        Ok(())
    }
}

/// What the controller sees of the plant at one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeverSense {
    /// Lever angles (rad, from vertical, positive forward), [right, left]; NaN = no lever.
    pub angle: [f64; 2],
    /// Clutch engaged, [right, left].
    pub engaged: [bool; 2],
}

/// The controller state and workspace (allocated once).
#[derive(Debug, Clone)]
pub struct Controller<'m> {
    model: &'m Model,
    params: ControllerParams,
    data: Data,
    bank: OscillatorBank,
    phase: Phase,
    was_engaged: bool,
    feeds: Vec<f64>,
    n_out: Vec<f64>,
    tau: Vec<f64>,
    /// g(q) of the last step (N·m), with gravity feedback.
    g: Vec<f64>,
    switches: usize,
}

impl<'m> Controller<'m> {
    /// A controller for `model` (its gravity is used for INV), oscillators at rest.
    pub fn new(model: &'m Model, params: ControllerParams) -> Result<Self, SimError> {
        let n = model.nq();
        params.validate(n)?;
        let phase = params.start_phase;
        let osc = match phase {
            Phase::Push => params.push.oscillators.clone(),
            Phase::Recovery => params.recovery.oscillators.clone(),
        };
        Ok(Controller {
            model,
            data: Data::new(model),
            bank: OscillatorBank::new(osc)?,
            phase,
            was_engaged: false,
            feeds: vec![0.0; n],
            n_out: vec![0.0; n],
            tau: vec![0.0; n],
            g: vec![0.0; n],
            switches: 0,
            params,
        })
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The model the controller was built for.
    pub fn model(&self) -> &'m Model {
        self.model
    }

    /// Phase changes so far.
    pub fn switches(&self) -> usize {
        self.switches
    }

    pub fn bank(&self) -> &OscillatorBank {
        &self.bank
    }

    /// The joint torques of the last step (N·m, model order; zero before the first), as
    /// [`Controller::step`] returned them.
    pub fn torques(&self) -> &[f64] {
        &self.tau
    }

    /// The feedback inputs of the last step.
    pub fn feeds(&self) -> &[f64] {
        &self.feeds
    }

    /// Applies the phase rule to the sensed levers (may switch phase and oscillator parameters).
    fn update_phase(&mut self, s: &LeverSense) {
        let angle = if s.angle[0].is_finite() { s.angle[0] } else { s.angle[1] };
        let engaged = s.engaged[0] || s.engaged[1];
        let next = match (self.params.switch, self.phase) {
            (PhaseSwitch::LeverAngle { push_at_rad, .. }, Phase::Recovery) if angle <= push_at_rad => Phase::Push,
            (PhaseSwitch::LeverAngle { recovery_at_rad, .. }, Phase::Push) if angle >= recovery_at_rad => {
                Phase::Recovery
            }
            (PhaseSwitch::Clutch { push_at_rad }, Phase::Recovery) if angle <= push_at_rad => Phase::Push,
            (PhaseSwitch::Clutch { .. }, Phase::Push) if self.was_engaged && !engaged => Phase::Recovery,
            (_, p) => p,
        };
        self.was_engaged = if next != self.phase { false } else { self.was_engaged || engaged };
        if next != self.phase {
            self.phase = next;
            self.switches += 1;
            let set = match next {
                Phase::Push => &self.params.push.oscillators,
                Phase::Recovery => &self.params.recovery.oscillators,
            };
            for (i, o) in set.iter().enumerate() {
                // Validated in new(): cannot fail.
                let _ = self.bank.set_params(i, *o);
            }
        }
    }

    /// One control step of `dt` s at joint angles `q` (rad) and rates `qd` (rad/s): phase rule,
    /// feedback (8), oscillators, torques = gain · n clipped to the limits (N·m).
    pub fn step(&mut self, q: &[f64], qd: &[f64], levers: &LeverSense, dt: f64) -> Result<&[f64], DynamicsError> {
        let n = self.model.nq();
        if q.len() != n || qd.len() != n {
            return Err(DynamicsError::Length { what: "q/qd", expected: n, got: q.len().min(qd.len()) });
        }
        if self.params.gravity_feedback {
            let mut g = std::mem::take(&mut self.g);
            g.copy_from_slice(gravity_torques(self.model, &mut self.data, q)?);
            self.step_with_gravity(q, qd, levers, dt, &g);
            self.g = g;
        } else {
            self.step_with_gravity(q, qd, levers, dt, &[]);
        }
        Ok(&self.tau)
    }

    /// Whether the feedback includes the gravity torques g(q) ([`ControllerParams::gravity_feedback`]).
    pub fn uses_gravity(&self) -> bool {
        self.params.gravity_feedback
    }

    /// [`Controller::step`] with the gravity torques `g` = g(q) (N·m) computed by the caller
    /// (the lane batch, [`super::batch`], computes them for all its lanes at once); `g` is
    /// ignored without gravity feedback. Lengths are the caller's to check.
    pub(crate) fn step_with_gravity(&mut self, q: &[f64], qd: &[f64], levers: &LeverSense, dt: f64, g: &[f64]) {
        let n = self.model.nq();
        self.update_phase(levers);
        let ph = match self.phase {
            Phase::Push => &self.params.push,
            Phase::Recovery => &self.params.recovery,
        };
        if self.params.gravity_feedback {
            for i in 0..n {
                self.feeds[i] = ph.k[i] * q[i] + ph.c[i] * qd[i] + ph.p[i] + g[i];
            }
        } else {
            for i in 0..n {
                self.feeds[i] = ph.k[i] * q[i] + ph.c[i] * qd[i] + ph.p[i];
            }
        }
        self.bank.step_all(&self.feeds, dt);
        self.bank.outputs(&mut self.n_out);
        for i in 0..n {
            let [lo, hi] = self.params.limits[i];
            self.tau[i] = (self.params.gain[i] * self.n_out[i]).clamp(lo, hi);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::urdf::load_str;
    use nalgebra::Vector3;

    /// One pendulum: point mass m at l below a pivot about +Z, gravity −Y: g(q) = m g l sin q.
    fn pendulum(m: f64, l: f64) -> Model {
        let text = format!(
            r#"<robot name="p"><link name="base"/>
            <joint name="j" type="revolute"><parent link="base"/><child link="b"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
            <link name="b"><inertial><origin xyz="0 {} 0"/><mass value="{m}"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"#,
            -l
        );
        let mut model = load_str(&text, "p.urdf").unwrap();
        model.set_gravity(Vector3::new(0.0, -9.81, 0.0));
        model
    }

    fn params(osc: OscillatorParams, k: f64, p_push: f64, limit: f64) -> ControllerParams {
        let mut push = PhaseParams::uniform(1, osc);
        push.k[0] = k;
        push.p[0] = p_push;
        let mut recovery = PhaseParams::uniform(1, osc);
        recovery.k[0] = k;
        recovery.p[0] = -p_push;
        ControllerParams {
            push,
            recovery,
            gain: vec![1.0],
            limits: vec![[-limit, limit]],
            switch: PhaseSwitch::LeverAngle { push_at_rad: -0.2, recovery_at_rad: 0.2 },
            gravity_feedback: true,
            start_phase: Phase::Push,
        }
    }

    fn lever(angle: f64) -> LeverSense {
        LeverSense { angle: [angle, f64::NAN], engaged: [false; 2] }
    }

    #[test]
    fn feedback_is_equation_8_with_the_gravity_torque() {
        let (m, l) = (2.0, 0.4);
        let model = pendulum(m, l);
        let mut c =
            Controller::new(&model, params(OscillatorParams::paper_form(0.05, 0.05, 2.0), -3.0, 0.7, 100.0)).unwrap();
        let (q, qd) = (0.3, -0.5);
        c.step(&[q], &[qd], &lever(0.0), 1e-3).unwrap();
        // k θ + c θ̇ + p + m g l sin θ (c = 0).
        let want = -3.0 * q + 0.7 + m * 9.81 * l * q.sin();
        assert!((c.feeds()[0] - want).abs() < 1e-12, "{} vs {want}", c.feeds()[0]);
    }

    #[test]
    fn paper_form_settles_to_its_fixed_point_and_torque_is_clipped() {
        // β = 0: with a constant feed f > 0 the pair settles at u1 = f (y1 = f), u2 = −f − δ f < 0:
        // n = f. Here f = p (q = 0: no gravity torque, k θ = 0), torque = n, clipped at 1.5 N·m.
        let model = pendulum(2.0, 0.4);
        let p = 2.5;
        let mut c =
            Controller::new(&model, params(OscillatorParams::paper_form(0.05, 0.05, 2.0), 0.0, p, 1.5)).unwrap();
        let mut tau = 0.0;
        for _ in 0..5000 {
            tau = c.step(&[0.0], &[0.0], &lever(0.0), 1e-3).unwrap()[0];
        }
        let n = c.bank().states()[0].output();
        assert!((n - p).abs() < 1e-6, "n = {n}, fixed point {p}");
        assert_eq!(tau, 1.5);
    }

    #[test]
    fn lever_angle_rule_switches_with_hysteresis_and_swaps_parameters() {
        let model = pendulum(1.0, 0.3);
        let mut prm = params(OscillatorParams::paper_form(0.05, 0.05, 2.0), 0.0, 1.0, 100.0);
        prm.recovery.oscillators[0] = OscillatorParams::paper_form(0.2, 0.2, 1.5);
        let mut c = Controller::new(&model, prm).unwrap();
        let mut seen = Vec::new();
        for a in [0.0, 0.19, 0.2, 0.1, -0.19, -0.2, 0.0, 0.25] {
            c.step(&[0.0], &[0.0], &lever(a), 1e-3).unwrap();
            seen.push(c.phase());
        }
        use Phase::*;
        assert_eq!(seen, [Push, Push, Recovery, Recovery, Recovery, Push, Push, Recovery]);
        assert_eq!(c.switches(), 3);
        assert_eq!(c.bank().params()[0].tau1_s, 0.2);
    }

    #[test]
    fn clutch_rule_recovers_when_the_clutches_let_go() {
        let model = pendulum(1.0, 0.3);
        let mut prm = params(OscillatorParams::paper_form(0.05, 0.05, 2.0), 0.0, 1.0, 100.0);
        prm.switch = PhaseSwitch::Clutch { push_at_rad: -0.2 };
        let mut c = Controller::new(&model, prm).unwrap();
        let s = |a: f64, e: bool| LeverSense { angle: [a, a], engaged: [e, false] };
        let mut seen = Vec::new();
        for (a, e) in [(0.0, false), (0.05, true), (0.1, true), (0.15, false), (0.0, false), (-0.25, false)] {
            c.step(&[0.0], &[0.0], &s(a, e), 1e-3).unwrap();
            seen.push(c.phase());
        }
        use Phase::*;
        // Free before any engagement stays push; engaged then free -> recovery; back at -0.2 -> push.
        assert_eq!(seen, [Push, Push, Push, Recovery, Recovery, Push]);
    }

    #[test]
    fn rejects_wrong_lengths_and_bad_limits() {
        let model = pendulum(1.0, 0.3);
        let mut prm = params(OscillatorParams::paper_form(0.05, 0.05, 2.0), 0.0, 1.0, 100.0);
        prm.gain = vec![1.0, 2.0];
        let e = Controller::new(&model, prm).unwrap_err();
        assert!(matches!(e, SimError::ControllerLength { gain: 2, limits: 1, joints: 1 }), "{e}");
        assert!(e.to_string().contains("gain"));
        let mut prm = params(OscillatorParams::paper_form(0.05, 0.05, 2.0), 0.0, 1.0, 100.0);
        prm.limits = vec![[1.0, -1.0]];
        assert!(Controller::new(&model, prm).unwrap_err().to_string().contains("limits[0]"));
        let mut prm = params(OscillatorParams::paper_form(0.05, 0.05, 2.0), 0.0, 1.0, 100.0);
        prm.recovery.oscillators[0].delta = -1.0;
        let e = Controller::new(&model, prm).unwrap_err().to_string();
        assert!(e.contains("recovery.oscillators[0]") && e.contains("delta = -1"), "{e}");
    }
}
