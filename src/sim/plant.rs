//! The mechanical plant of lever propulsion (the paper's section III.A): the two 7-DOF arms of
//! the subject's [`Model`], two rigid levers on the wheel axle tied to the hands by stiff grip
//! springs (position and orientation), passive joint-limit springs, one one-way clutch per lever
//! and a wheel that carries chair and user against a slope. Forward simulation with a fixed step; joint torques in, motion out.
//!
//! # Frames, units, state
//!
//! SI units, the model's world = the ISB lab/chair frame (X forward, Y up, Z right), gravity
//! from the [`Model`] (propel's arm models use (0, −9.81, 0)). [`PlantState`] holds the arm
//! angles q and rates qd (model order, nq = 14 for two arms), per lever (index 0 right, 1 left)
//! the angle θ_L and rate, the wheel angle θ_W and rate, the time and the distance travelled
//! r θ_W.
//!
//! # Levers
//!
//! Rigid, each pivoting on the wheel axle at [`PlantParams::pivot_m`] in its swing plane
//! z = pivot z (the pivot axis is the lab Z axis), as in the chair ([`super::chair`], which the
//! shipped sample uses too): lever axis x(θ) = (sin θ, cos θ, 0), θ from the vertical, positive =
//! handle forward; handle point p_h = pivot + L x(θ); the handle moves along the tangent
//! e_t = dx/dθ = (cos θ, −sin θ, 0). Inertia I_L about the pivot, mass m_L with its centre of
//! mass on the lever axis c from the pivot (gravity torque m_L c gᵀe_t: an upright lever is an
//! inverted pendulum).
//!
//! # Grip: springs, not a joint
//!
//! The paper uses spring contacts at every contact area (grip included). Here each hand's
//! grip frame (frames `grip_r` / `grip_l` of the arm model) is tied to its lever's handle by
//! a linear and a rotational spring-damper, applied **to the hand** as one [`ExternalWrench`]
//! at the grip frame's origin (force and moment, world axes) in the arm's forward dynamics;
//! the lever receives the opposite wrench.
//!
//! *Position.* The grip origin p_g is tied to the handle point by an isotropic 3-D linear
//! spring-damper, F_hand = −k (p_g − p_h) − c (v_g − v_h); the lever receives −F_hand at the
//! handle, i.e. the torque L e_tᵀ(−F_hand) about its pivot (the radial and lateral components
//! are taken by the pivot bearing). The grip error |p_g − p_h| is reported every step
//! ([`StepInfo::grip_error`]); with k = 2·10⁴ N/m a 100 N hand force costs 5 mm.
//!
//! *Orientation.* A hand that holds a handle can turn about the handle's axis, not about the
//! axes normal to it. The handle axis a_l is the lever's long axis x(θ) (an upright handle, as
//! on the e-arm; [`HandleAxis::Lever`], the default) or the lab Z axis (a crossbar parallel
//! to the pivot, [`HandleAxis::Lateral`]). The hand's own handle axis is a_h = R_grip(q) a_hand,
//! a_hand the unit vector of the grip frame that lies along the handle in the start posture
//! ([`Plant::initial_state`] computes it and stores it in [`PlantState::grip_axis_in_hand`], so
//! every simulation from a state holds the handle as its start posture does). Potential
//! U = k_r (1 − a_h·a_l) = k_r (1 − cos φ) per hand (φ the misalignment angle, reported as
//! [`StepInfo::grip_angle`]); free about a_l by construction (U depends on a_h·a_l only).
//! Moment on the hand τ = −∂U/∂φ = k_r (a_h × a_l) (magnitude k_r sin φ, normal to both axes)
//! plus the damper −c_r (I − a_l a_lᵀ)(ω_hand − ω_lever), ω_lever = −θ̇_L ẑ (θ grows
//! turning the handle forward, a rotation about −Z); the lever gets −τ, i.e. the generalised
//! torque (−τ)·(−ẑ) = τ_z about its pivot (for the lateral axis both terms have no Z component:
//! the crossbar turns freely in the hand as the lever swings). So the wrist and forearm torques
//! carry the grip, and the energy balance holds ([`Plant::energy`] includes U; the damper's
//! power −c_r |(I − a_l a_lᵀ)(ω_hand − ω_lever)|² ≤ 0).
//!
//! *Defaults and the explicit step.* Semi-implicit Euler on a mode ẍ = −ω² x − (c/I) ẋ is
//! stable iff (ω dt)² + 2 c dt / I < 4 (the update matrix has det 1 − c dt / I and trace
//! 2 − c dt / I − ω² dt²). Linear: k = 2·10⁴ N/m and c = 120 N·s/m. The stiffest linear mode is
//! the grip point of the hand against the lever: the hand's effective mass at the grip is
//! 0.1-0.35 kg depending on the direction (lightest when the hand turns about the wrist; de
//! Leva's hand of a 58 kg man is 0.35 kg; the sample arm's grip-point mobility J M⁻¹ Jᵀ peaks at
//! 3.2 kg⁻¹), the lever's along the tangent I_L / L² ≈ 0.33 kg, so the reduced mass is
//! μ ≈ 0.08-0.17 kg, ω = √(k/μ) ≈ 340-500 rad/s and ω dt ≈ 0.5 at 1 ms; c ≈ 2√(k μ) (about
//! critical for that mode, so the contact does not ring) with c dt / μ ≈ 0.7-1.5.
//! Rotational: k_r = 100 N·m/rad and c_r = 0.5 N·m·s/rad. The mode is the hand turning about the
//! grip point against the handle: on the sample arm (1.71 m, 57.6 kg, lever −0.5…0.35 rad) the
//! largest eigenvalue of M⁻¹ J_ωᵀ (I − a_l a_lᵀ) J_ω is 740-760 (kg·m²)⁻¹, an effective inertia
//! of 1.3·10⁻³ kg·m² (the hand and the forearm's roll; the lever's 0.047 kg·m² barely moves):
//! ω = √(k_r / I) ≈ 270 rad/s, ω dt ≈ 0.27, c_r dt / I ≈ 0.4 (ζ ≈ 0.7); a 10 N·m wrist load
//! (the paper's wrist limit) turns the hand 0.1 rad (6°) on the handle. Linear and rotational
//! together: ω = 300-370 rad/s at the stiffest, ω dt < 0.4.
//!
//! # Joint limits: passive springs beyond them
//!
//! Each joint beyond its URDF range [lower, upper] gets a passive torque −k_lim (q − limit)
//! − c_lim q̇, zero within the range (the damper acts only while the joint is beyond), added
//! to the controller's torques inside [`Plant::step`] (the controller's torques, the effort W_J
//! and the `tau` channels stay the active ones; [`StepInfo::limit_torque_max`] reports the
//! passive ones). Potential ½ k_lim (q − limit)² beyond the limit, included in
//! [`Plant::energy`]. Defaults k_lim = 200 N·m/rad, c_lim = 0.5 N·m·s/rad, from the lightest
//! joint: 1/(M⁻¹)_jj of the wrist joints and forearm rotation on the sample arm is
//! 0.9-1.3·10⁻³ kg·m², so ω = √(k_lim (M⁻¹)_jj) ≤ 470 rad/s, ω dt ≤ 0.47 and
//! c_lim dt (M⁻¹)_jj ≤ 0.54 (stable by the criterion above, with the grip's modes added
//! ω dt < 0.7); the heavy joints (shoulder, elbow: 0.02-0.1 kg·m²) are far from it. At the
//! paper's torque limits a limit yields by τ / k_lim: 0.05 rad (3°) at the wrist's 10 N·m,
//! 0.125 rad at the shoulder's 25 N·m. A stiffness of 0 turns the limits off (as before them);
//! a rotational grip stiffness of 0 turns the rotational grip off (position-only, as before).

//! *Why the GA's replays diverged (issue 15).* Without the rotational grip and the limits, the
//! replays of seeds 2 and 3 (sample S01, the paper's conditions) ended in NaN at 1.377 s and
//! 2.067 s. Their last valid states (the grip bound of [`super::run`] trips 8-16 ms earlier,
//! at 1.369 s and 2.051 s) show joints wound through several revolutions (shoulder plane 37-42 rad
//! and wrist deviation up to 24 rad past their limits), shoulder elevation through 0 (−6.9 rad,
//! −0.5 rad: the singular posture crossed), joint rates of 400-6800 rad/s, the hand 0.2-0.3 m
//! off the handle and the chair at 14-17 rad/s on level ground: the hand turned freely about
//! the grip point, the arm followed through the shoulder singularity and the explicit step
//! blew up. With both the rotational grip and the limits on, the GA's own best motions of both
//! seeds replay 3 s without a divergence; either one alone does not stop it.
//!
//! # Clutch, ratchet, wheel
//!
//! Per lever a one-way clutch with gear ratio G: engaged when the lever would otherwise turn
//! the wheel's gear faster than the wheel turns (G θ̇_L > θ̇_W); engaged, lever and wheel move
//! together (G θ̇_L = θ̇_W) and the clutch transmits a torque τ_c ≥ 0 at the lever, i.e.
//! τ_c / G at the wheel (power conservation, G θ̇_L = θ̇_W); free otherwise (τ_c = 0, the lever
//! swings back freely during the recovery). The paper's conditions (1)-(2) (θ̇_L ≤ θ̇_W,
//! θ̇_W ≥ 0) are the case G = 1, the default; its θ̇_L ≥ 0 is read as "only forward lever
//! motion drives", not as a ban on the recovery swing. An anti-rollback ratchet keeps θ̇_W ≥ 0
//! with a reaction ≥ 0. The constraints are solved each step as a velocity-level
//! complementarity problem on (θ̇_L0, θ̇_L1, θ̇_W) by active-set enumeration
//! ([`super::clutch`]): exact to rounding. Engagement is perfectly inelastic (lever and wheel
//! lock at a common geared speed), so it dissipates kinetic energy, as a real clutch does.
//!
//! The wheel is the whole chair + user translating at r θ̇_W: equivalent inertia
//! M_eq = m r² + I_wheels (m = [`PlantParams::total_mass_kg`], user + chair). Resistance at the
//! rim: the slope F_s = m g sin α (conservative: potential m g sin α · r θ_W) and rolling
//! resistance F_rr = C_rr m g cos α as **Coulomb friction**: the full F_rr while the wheel
//! rolls, at rest a static force up to F_rr. Implemented by giving every step the backward
//! impulse F_rr r dt and letting the ratchet's reaction (≥ 0, complementary to θ̇_W ≥ 0) take
//! back whatever would make the wheel roll backwards; so a resting chair stays at rest until
//! the drive exceeds F_s + F_rr, and friction never reverses the motion. As in the paper's
//! simulator the slope is a resistance: the chair frame stays level, and it is treated as
//! inertial for the arms (the chair's accelerations, ≲ 1 m/s², are not fed to the arms), and
//! the arms' mass is both in m (translation) and in the arm model (motion relative to the
//! chair).
//!
//! # Integration
//!
//! Fixed step dt ≤ 1 ms ([`PlantParams::dt_s`]), semi-implicit (symplectic) Euler for all
//! degrees of freedom: at the start of the step the grip forces from the current positions
//! and velocities; the arms' accelerations by ABA with those wrenches and the joint torques;
//! the lever accelerations from the grip and gravity torques; the wheel's from the slope and
//! rolling-resistance impulse; then all velocities are updated, the clutch/ratchet impulses
//! applied to the new velocities (complementarity, see above), and finally the positions
//! advanced with the new velocities. [`Plant::new`] allocates everything; [`Plant::step`]
//! does not allocate.
//!
//! Semi-implicit Euler is first order: in the free-swing test its energy error (max |E − E0|
//! over the peak kinetic energy, which does not depend on the potential energy's datum) is
//! 2.1·10⁻² at 1 ms, 1.1·10⁻² at 0.5 ms and 2.1·10⁻³ at 0.1 ms, a joint-limit spring's onset
//! included (a kink in the force; about 2.5 times less without); it is bounded, not drifting. Explicit integration also bounds the joint-space gains a controller
//! may use: the arm has light modes (forearm rotation and wrist, ~10⁻³ kg·m²; the difference
//! of shoulder plane and rotation at low elevation), so a joint damping D needs D dt / I ≲ 1,
//! and the shoulder must stay off elevation 0, where the mass matrix is singular
//! ([`crate::model`]'s policy): the passive limit spring on `shoulder_elv` (lower limit 1°) pushes
//! back, but yields by the torque over k_lim, so a large elevation torque can still push the arm
//! through 0 (see "Joint limits").

use super::SimError;
use super::chair;
use super::clutch::{ClutchSolution, ClutchSystem};
use crate::anthro::arm_urdf::ArmModelParams;
use crate::dynamics::{self, Data, ExternalWrench};
use crate::model::Model;
use crate::real::{Real, m3, v3};
use crate::settings::SettingError;
use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

type V3 = Vector3<f64>;

/// Everything the plant is built from (SI units; sources on each default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Integration step, s (0 < dt ≤ 0.001). Default 0.001.
    pub dt_s: f64,
    /// Lever pivots (right, left) in the lab, m. Default: the chair ([`super::chair`]):
    /// (0, 0.30, ±(shoulder half-width + 0.02)) for the paper's mean subject (1.710 m).
    pub pivot_m: [[f64; 3]; 2],
    /// Pivot to handle point, m. Default 0.375 (the paper's mean axle-to-handle distance).
    pub lever_length_m: f64,
    /// Lever mass, kg. Default 1.0 (estimate; the e-arm B02 lever is not specified).
    pub lever_mass_kg: f64,
    /// Lever centre of mass on its axis from the pivot, m. Default L / 2 (uniform rod).
    pub lever_com_m: f64,
    /// Lever inertia about its pivot axis, kg·m² (> 0). Default m L² / 3 (uniform rod).
    pub lever_inertia_kgm2: f64,
    /// Grip spring stiffness k, N/m. Default 2·10⁴ (see the module docs).
    pub grip_stiffness_n_per_m: f64,
    /// Grip damping c, N·s/m. Default 120 (≈ critical, see the module docs).
    pub grip_damping_ns_per_m: f64,
    /// Rotational grip stiffness k_r, N·m/rad (the moment k_r sin φ at a misalignment φ of the
    /// hand's handle axis; 0 turns the rotational grip off). Default 100 (see the module docs).
    pub grip_rot_stiffness_nm_per_rad: f64,
    /// Rotational grip damping c_r, N·m·s/rad, on the hand's rotation relative to the lever about
    /// the axes normal to the handle. Default 0.5 (see the module docs).
    pub grip_rot_damping_nms_per_rad: f64,
    /// Which way the handle runs (the axis the hand may turn about freely). Default `lever`.
    pub grip_handle_axis: HandleAxis,
    /// Joint-limit spring stiffness, N·m/rad, acting beyond each joint's URDF [lower, upper]
    /// only (0 turns the passive limits off). Default 200 (see the module docs).
    pub joint_limit_stiffness_nm_per_rad: f64,
    /// Joint-limit damping, N·m·s/rad, acting only while a joint is beyond a limit. Default 0.5.
    pub joint_limit_damping_nms_per_rad: f64,
    /// Controller update interval, s: the controller (oscillators, feedback, phase rule) is
    /// stepped every round(control_dt / dt) plant steps with that step width and its torques
    /// are held in between (the paper's "step width 0.05 s" read as a control rate). 0 (the
    /// default) = every plant step; otherwise a multiple of `dt_s` (within 10⁻⁹ s), ≤ 0.1 s.
    pub control_dt_s: f64,
    /// Grip frames of the arm model (right, left). Default `grip_r`, `grip_l`.
    pub grip_frames: [String; 2],
    /// false: the levers never drive the wheel (for tests and free-swing studies).
    pub clutch_enabled: bool,
    /// Gear ratio G (engaged: G θ̇_L = θ̇_W), > 0. Default 1 (the paper's constraint (2)).
    pub gear_ratio: f64,
    /// Drive-wheel radius r, m. Default 0.30 (the sample's chair).
    pub wheel_radius_m: f64,
    /// User + chair mass m, kg. Default 57.6 + 15 (the paper's group mean + the sample's chair).
    pub total_mass_kg: f64,
    /// Rotational inertia of the wheels about the axle, kg·m². Default 0.25 (estimate: two
    /// 1.4 kg rims as hoops of radius 0.3 m).
    pub wheel_inertia_kgm2: f64,
    /// Slope α, degrees. Default 6 (the paper's simulator setting).
    pub slope_deg: f64,
    /// Rolling-resistance coefficient C_rr. Default 0.01 (the sample's).
    pub rolling_coeff: f64,
    /// Gravity magnitude for the slope and rolling resistance, m/s². Default 9.81.
    pub gravity_m_s2: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        let arm = ArmModelParams::new(crate::types::Sex::Male, 1.710, 57.6);
        PlantParams::for_subject(&arm, 0.375)
    }
}

impl PlantParams {
    /// The chair ([`super::chair`]) for a subject's arm model: pivots on the axle beside the
    /// shoulders ([`chair::lever_pivots`] of the lab z of the right shoulder centre); levers of
    /// `lever_length_m` (m, the subject's handle distance), uniform rods; total mass = the
    /// subject's + [`chair::CHAIR_MASS_KG`]; every other value as documented on the fields.
    pub fn for_subject(arm: &ArmModelParams, lever_length_m: f64) -> PlantParams {
        let r = &arm.thorax_rotation;
        let s = &arm.shoulder_r_m;
        let shoulder_z = arm.thorax_position_m[2] + r[2][0] * s[0] + r[2][1] * s[1] + r[2][2] * s[2];
        let lever_mass = chair::LEVER_MASS_KG;
        let (lever_com_m, lever_inertia_kgm2) = chair::uniform_rod(lever_mass, lever_length_m);
        PlantParams {
            dt_s: 0.001,
            pivot_m: chair::lever_pivots(shoulder_z),
            lever_length_m,
            lever_mass_kg: lever_mass,
            lever_com_m,
            lever_inertia_kgm2,
            grip_stiffness_n_per_m: 2.0e4,
            grip_damping_ns_per_m: 120.0,
            grip_rot_stiffness_nm_per_rad: 100.0,
            grip_rot_damping_nms_per_rad: 0.5,
            grip_handle_axis: HandleAxis::Lever,
            joint_limit_stiffness_nm_per_rad: 200.0,
            joint_limit_damping_nms_per_rad: 0.5,
            control_dt_s: 0.0,
            grip_frames: ["grip_r".into(), "grip_l".into()],
            clutch_enabled: true,
            gear_ratio: 1.0,
            wheel_radius_m: chair::WHEEL_RADIUS_M,
            total_mass_kg: arm.mass_kg + chair::CHAIR_MASS_KG,
            wheel_inertia_kgm2: chair::WHEEL_INERTIA_KGM2,
            slope_deg: chair::SLOPE_DEG,
            rolling_coeff: chair::ROLLING_COEFF,
            gravity_m_s2: chair::G,
        }
    }

    /// These parameters with the keys of each override table on top, in order (each
    /// `(table, origin)`: keys of [`PlantParams`]; `origin` names the file and table in errors;
    /// empty tables are skipped), then validated ([`PlantParams::validate`]).
    pub fn with_overrides(self, overrides: &[(&toml::Table, &str)]) -> Result<PlantParams, SimError> {
        let mut params = self;
        for (table, origin) in overrides {
            if table.is_empty() {
                continue;
            }
            let mut t = toml::Table::try_from(&params)?;
            for (k, v) in table.iter() {
                t.insert(k.clone(), v.clone());
            }
            params = t.try_into().map_err(|source| SimError::PlantOverride { origin: origin.to_string(), source })?;
        }
        params.validate()?;
        Ok(params)
    }

    /// Checks every number; the error's key is `plant.<field>`, its message the value and the
    /// allowed range.
    pub fn validate(&self) -> Result<(), SettingError> {
        let check = |name: &str, v: f64, lo: f64, hi: f64, lo_open: bool| -> Result<(), SettingError> {
            let ok = v.is_finite() && (if lo_open { v > lo } else { v >= lo }) && v <= hi;
            if ok {
                Ok(())
            } else {
                let b = if lo_open { "(" } else { "[" };
                Err(SettingError::new(format!("plant.{name}"), format!("{v} is outside {b}{lo}, {hi}]")))
            }
        };
        check("dt_s", self.dt_s, 0.0, 0.001, true)?;
        for (s, p) in self.pivot_m.iter().enumerate() {
            for (c, v) in p.iter().enumerate() {
                check(&format!("pivot_m[{s}][{c}]"), *v, -10.0, 10.0, false)?;
            }
        }
        check("lever_length_m", self.lever_length_m, 0.0, 2.0, true)?;
        check("lever_mass_kg", self.lever_mass_kg, 0.0, 50.0, false)?;
        check("lever_com_m", self.lever_com_m, -2.0, 2.0, false)?;
        check("lever_inertia_kgm2", self.lever_inertia_kgm2, 0.0, 100.0, true)?;
        let min_inertia = self.lever_mass_kg * self.lever_com_m * self.lever_com_m;
        if self.lever_inertia_kgm2 < min_inertia * (1.0 - 1e-12) {
            return Err(SettingError::new(
                "plant.lever_inertia_kgm2",
                format!("{} is below m c² = {min_inertia} (parallel-axis theorem)", self.lever_inertia_kgm2),
            ));
        }
        check("grip_stiffness_n_per_m", self.grip_stiffness_n_per_m, 0.0, 1e7, false)?;
        check("grip_damping_ns_per_m", self.grip_damping_ns_per_m, 0.0, 1e5, false)?;
        check("grip_rot_stiffness_nm_per_rad", self.grip_rot_stiffness_nm_per_rad, 0.0, 1e4, false)?;
        check("grip_rot_damping_nms_per_rad", self.grip_rot_damping_nms_per_rad, 0.0, 100.0, false)?;
        check("joint_limit_stiffness_nm_per_rad", self.joint_limit_stiffness_nm_per_rad, 0.0, 1e5, false)?;
        check("joint_limit_damping_nms_per_rad", self.joint_limit_damping_nms_per_rad, 0.0, 1e3, false)?;
        check("control_dt_s", self.control_dt_s, 0.0, 0.1, false)?;
        if self.control_dt_s > 0.0 {
            let m = (self.control_dt_s / self.dt_s).round();
            if m < 1.0 || (m * self.dt_s - self.control_dt_s).abs() > 1e-9 {
                return Err(SettingError::new(
                    "plant.control_dt_s",
                    format!("{} is not a multiple of dt_s = {} (or 0 for every step)", self.control_dt_s, self.dt_s),
                ));
            }
        }
        check("gear_ratio", self.gear_ratio, 0.0, 100.0, true)?;
        check("wheel_radius_m", self.wheel_radius_m, 0.0, 2.0, true)?;
        check("total_mass_kg", self.total_mass_kg, 0.0, 1000.0, true)?;
        check("wheel_inertia_kgm2", self.wheel_inertia_kgm2, 0.0, 100.0, false)?;
        check("slope_deg", self.slope_deg, -45.0, 45.0, false)?;
        check("rolling_coeff", self.rolling_coeff, 0.0, 1.0, false)?;
        check("gravity_m_s2", self.gravity_m_s2, 0.0, 100.0, false)?;
        if self.grip_frames[0] == self.grip_frames[1] {
            return Err(SettingError::new(
                "plant.grip_frames",
                format!("both are '{}'; expected two different frames", self.grip_frames[0]),
            ));
        }
        Ok(())
    }
}

impl PlantParams {
    /// Plant steps per controller update: round(control_dt / dt), 1 when `control_dt_s` is 0.
    pub fn control_every(&self) -> usize {
        if self.control_dt_s > 0.0 { ((self.control_dt_s / self.dt_s).round() as usize).max(1) } else { 1 }
    }
}

/// The handle's axis: the direction about which the hand may turn freely on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandleAxis {
    /// Along the lever's long axis x(θ) (an upright handle, as on the e-arm).
    #[default]
    Lever,
    /// The lab Z axis, parallel to the lever pivot (a crossbar).
    Lateral,
}

/// The plant's state (SI units; index 0 right, 1 left).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantState {
    /// Time, s.
    pub t: f64,
    /// Arm joint angles, rad (model order, nq entries).
    pub q: Vec<f64>,
    /// Arm joint rates, rad/s (nq entries).
    pub qd: Vec<f64>,
    /// Lever angles θ_L from the vertical, rad (positive = handle forward).
    pub lever_angle: [f64; 2],
    /// Lever rates, rad/s.
    pub lever_rate: [f64; 2],
    /// Wheel angle θ_W, rad (forward rolling positive).
    pub wheel_angle: f64,
    /// Wheel rate, rad/s (≥ 0).
    pub wheel_rate: f64,
    /// Distance travelled r θ_W, m.
    pub distance: f64,
    /// Per hand, the unit vector of the grip frame (hand axes) that lies along the handle axis in
    /// the start posture ([`Plant::initial_state`]); the rotational grip holds it along the handle.
    /// Zero (the serde default, for states saved before it existed): no rotational grip.
    #[serde(default)]
    pub grip_axis_in_hand: [[f64; 3]; 2],
}

/// What happened in one step (index 0 right, 1 left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The clutch is engaged (lever and wheel locked: G θ̇_L = θ̇_W after the step).
    pub clutch_engaged: [bool; 2],
    /// Torque the lever transmits into its clutch, N·m at the lever (≥ 0; exactly 0 when free);
    /// the wheel receives this / G.
    pub clutch_torque: [f64; 2],
    /// The ratchet holds the wheel (θ̇_W = 0 after the step).
    pub ratchet_engaged: bool,
    /// Ratchet reaction on the wheel, N·m (≥ 0; includes static rolling friction at rest).
    pub ratchet_torque: f64,
    /// Grip spring force on the hand at the start of the step, N, world axes (the lever gets
    /// the opposite).
    pub grip_force: [[f64; 3]; 2],
    /// |p_grip − p_handle| at the start of the step, m.
    pub grip_error: [f64; 2],
    /// Rotational grip error at the start of the step: the angle between the hand's handle axis
    /// and the handle, rad (0 with the rotational grip off).
    pub grip_angle: [f64; 2],
    /// Rotational grip moment on the hand (spring + damper), N·m, world axes (the lever gets
    /// minus its Z component about the pivot).
    pub grip_moment: [[f64; 3]; 2],
    /// Largest |passive joint-limit torque| of the step, N·m (0 when every joint is within its
    /// limits), and the joint (model index) it acts on.
    pub limit_torque_max: f64,
    pub limit_joint: Option<usize>,
}

impl StepInfo {
    pub(crate) fn nan() -> StepInfo {
        StepInfo {
            clutch_engaged: [false; 2],
            clutch_torque: [f64::NAN; 2],
            ratchet_engaged: false,
            ratchet_torque: f64::NAN,
            grip_force: [[f64::NAN; 3]; 2],
            grip_error: [f64::NAN; 2],
            grip_angle: [f64::NAN; 2],
            grip_moment: [[f64::NAN; 3]; 2],
            limit_torque_max: f64::NAN,
            limit_joint: None,
        }
    }
}

/// The plant: a model, its parameters and the preallocated workspace.
#[derive(Debug)]
pub struct Plant<'m> {
    model: &'m Model,
    params: PlantParams,
    data: Data,
    grip: [usize; 2],
    pivot: [V3; 2],
    fext: Vec<ExternalWrench>,
    tau: Vec<f64>,
    /// Joint position limits (rad, model order).
    lower: Vec<f64>,
    upper: Vec<f64>,
    clutch: ClutchSystem,
    /// Slope force m g sin α and rolling resistance m g C_rr cos α at the rim, N.
    slope_force: f64,
    rolling_force: f64,
    jac: DMatrix<f64>,
}

/// Lever axis x(θ) and tangent e_t(θ) in the lab.
fn lever_axes(theta: f64) -> (V3, V3) {
    let (s, c) = theta.sin_cos();
    (V3::new(s, c, 0.0), V3::new(c, -s, 0.0))
}

/// The rotational grip of one hand: a_h the hand's handle axis (world), a_l the handle's axis,
/// w_rel the hand's angular velocity relative to the lever (rad/s, world), k_r, c_r. Returns the
/// moment on the hand (N·m, world), k_r (a_h × a_l) − c_r (I − a_l a_lᵀ) w_rel, and the
/// misalignment angle (rad).
#[inline]
fn grip_rotation_moment(a_h: &V3, a_l: &V3, w_rel: &V3, kr: f64, cr: f64) -> (V3, f64) {
    let cross = a_h.cross(a_l);
    let w_perp = w_rel - a_l * a_l.dot(w_rel);
    (cross * kr - w_perp * cr, cross.norm().atan2(a_h.dot(a_l)))
}

/// The passive limit torque of a joint at q (rad), q̇ (rad/s) against [lower, upper]:
/// −k (q − limit) − c q̇ beyond a limit, 0 within; and the excess q − limit (0 within).
#[inline]
pub fn joint_limit_torque(q: f64, qd: f64, lower: f64, upper: f64, k: f64, c: f64) -> (f64, f64) {
    let excess = if q > upper {
        q - upper
    } else if q < lower {
        q - lower
    } else {
        return (0.0, 0.0);
    };
    (-k * excess - c * qd, excess)
}

/// World position of frame `frame`'s origin from the joint placements in `data.o_mi` (run
/// forward kinematics first), m; over `f64` or a lane batch.
#[inline(always)]
pub(crate) fn frame_origin<T: Real>(model: &Model, data: &Data<T>, frame: usize) -> Vector3<T> {
    let f = &model.frames()[frame];
    let t = v3::<T>(&f.placement.translation);
    match f.parent {
        Some(j) => data.o_mi[j].transform_point(&t),
        None => t,
    }
}

/// World rotation of frame `frame` from the joint placements in `data.o_mi`.
#[inline(always)]
pub(crate) fn frame_rotation<T: Real>(model: &Model, data: &Data<T>, frame: usize) -> Matrix3<T> {
    let f = &model.frames()[frame];
    let r = m3::<T>(&f.placement.rotation);
    match f.parent {
        Some(j) => data.o_mi[j].rotation * r,
        None => r,
    }
}

impl<'m> Plant<'m> {
    /// Validates the parameters, finds the grip frames in `model` (they must move with a joint)
    /// and allocates all workspace.
    pub fn new(model: &'m Model, params: PlantParams) -> Result<Self, SimError> {
        params.validate()?;
        let mut grip = [0usize; 2];
        for (s, name) in params.grip_frames.iter().enumerate() {
            let k = model.frame_index(name).ok_or_else(|| SimError::MissingFrame { frame: name.clone() })?;
            if model.frames()[k].parent.is_none() {
                return Err(SimError::FixedGripFrame { frame: name.clone() });
            }
            grip[s] = k;
        }
        let n = model.nq();
        let pivot = [V3::from(params.pivot_m[0]), V3::from(params.pivot_m[1])];
        let (m, g, r) = (params.total_mass_kg, params.gravity_m_s2, params.wheel_radius_m);
        let alpha = params.slope_deg.to_radians();
        let clutch = ClutchSystem {
            lever_inertia: [params.lever_inertia_kgm2; 2],
            wheel_inertia: m * r * r + params.wheel_inertia_kgm2,
            gear_ratio: params.gear_ratio,
            clutch_enabled: params.clutch_enabled,
        };
        Ok(Plant {
            model,
            data: Data::new(model),
            grip,
            pivot,
            fext: vec![
                ExternalWrench::at_frame(grip[0], V3::zeros(), V3::zeros()),
                ExternalWrench::at_frame(grip[1], V3::zeros(), V3::zeros()),
            ],
            tau: vec![0.0; n],
            lower: model.joints().iter().map(|j| j.limits.lower).collect(),
            upper: model.joints().iter().map(|j| j.limits.upper).collect(),
            clutch,
            slope_force: m * g * alpha.sin(),
            rolling_force: m * g * params.rolling_coeff * alpha.cos(),
            jac: DMatrix::zeros(3, n),
            params,
        })
    }

    /// The parameters the plant was built with.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The arm model.
    pub fn model(&self) -> &'m Model {
        self.model
    }

    /// Equivalent inertia of chair + user + wheels at the wheel, M_eq = m r² + I_wheels, kg·m².
    pub fn wheel_equivalent_inertia(&self) -> f64 {
        self.clutch.wheel_inertia
    }

    /// Slope and rolling-resistance forces at the rim while rolling, N (m g sin α, m g C_rr cos α).
    pub fn resistance_forces(&self) -> (f64, f64) {
        (self.slope_force, self.rolling_force)
    }

    /// Handle point of lever `side` (0 right, 1 left) at angle `theta` (rad), lab m.
    pub fn handle_point(&self, side: usize, theta: f64) -> [f64; 3] {
        let p = self.pivot[side.min(1)] + lever_axes(theta).0 * self.params.lever_length_m;
        [p.x, p.y, p.z]
    }

    /// The handle's axis of lever `side` at angle `theta` (rad), lab unit vector.
    fn handle_axis(&self, theta: f64) -> V3 {
        match self.params.grip_handle_axis {
            HandleAxis::Lever => lever_axes(theta).0,
            HandleAxis::Lateral => V3::z(),
        }
    }

    /// World rotation of grip frame `side` from the joint placements in `data.o_mi`.
    fn grip_rotation(&self, side: usize) -> Matrix3<f64> {
        frame_rotation(self.model, &self.data, self.grip[side])
    }

    /// The joint position limits (rad, model order): (lower, upper).
    pub fn joint_limits(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// World position of grip frame `side`'s origin from the joint placements in `data.o_mi`
    /// (run forward kinematics first), m.
    fn grip_world(&self, side: usize) -> V3 {
        frame_origin(self.model, &self.data, self.grip[side])
    }

    /// The grip frames (right, left) of the model.
    pub(crate) fn grip_frames(&self) -> [usize; 2] {
        self.grip
    }

    /// Advances `state` by one step dt with joint torques `tau` (N·m, model order). Does not
    /// allocate. A state or `tau` whose lengths are not nq (a programming error) is left
    /// unchanged and the returned info is NaN.
    pub fn step(&mut self, state: &mut PlantState, tau: &[f64]) -> StepInfo {
        let model = self.model;
        let n = model.nq();
        if state.q.len() != n || state.qd.len() != n || tau.len() != n {
            return StepInfo::nan();
        }
        self.tau.copy_from_slice(tau);
        // grip springs from the positions and velocities at the start of the step
        if dynamics::forward_kinematics_velocity(model, &mut self.data, &state.q, &state.qd).is_err() {
            return StepInfo::nan();
        }
        let mut info = StepInfo::nan();
        let mut lever_torque = [0.0; 2];
        for (s, torque) in lever_torque.iter_mut().enumerate() {
            // the grip frame's origin from its joint's placement (only these two frames are needed)
            let pg = self.grip_world(s);
            let Ok(vel) = dynamics::frame_velocity_world(model, &self.data, self.grip[s], &V3::zeros()) else {
                return StepInfo::nan();
            };
            let (f_hand, m_hand, t) = self.grip_load(s, state, &pg, &vel, &self.grip_rotation(s), &mut info);
            self.fext[s].force = f_hand;
            self.fext[s].moment = m_hand;
            *torque = t;
        }
        let mut tau = std::mem::take(&mut self.tau);
        self.add_limit_torques(&state.q, &state.qd, &mut tau, &mut info);
        self.tau = tau;
        let Ok(qdd) = dynamics::aba(model, &mut self.data, &state.q, &state.qd, &self.tau, &self.fext) else {
            return StepInfo::nan();
        };
        // (the borrow of self.data ends with the copy)
        for (v, a) in state.qd.iter_mut().zip(qdd) {
            *v += self.params.dt_s * a;
        }
        self.finish_step(state, lever_torque, &mut info, |l, w| self.clutch.solve(l, w));
        info
    }

    /// The clutch/ratchet system of the plant's parameters.
    pub(crate) fn clutch_system(&self) -> ClutchSystem {
        self.clutch
    }

    /// The grip of hand `side` at the start of a step (see the module docs): from the grip
    /// frame's world origin `pg`, its world velocity `vel` and world rotation `r_grip`, the
    /// linear and rotational spring-damper's force and moment on the hand (world axes) and the
    /// lever's generalised torque (grip and lever gravity); records the grip's force, error,
    /// moment and angle in `info`. The one grip computation of [`Plant::step`] and of the lane
    /// batch ([`super::batch`]).
    pub(crate) fn grip_load(
        &self,
        s: usize,
        state: &PlantState,
        pg: &V3,
        vel: &dynamics::Motion,
        r_grip: &Matrix3<f64>,
        info: &mut StepInfo,
    ) -> (V3, V3, f64) {
        let p = &self.params;
        let (k, c, len) = (p.grip_stiffness_n_per_m, p.grip_damping_ns_per_m, p.lever_length_m);
        let (kr, cr) = (p.grip_rot_stiffness_nm_per_rad, p.grip_rot_damping_nms_per_rad);
        let gravity = self.model.gravity();
        let (x, et) = lever_axes(state.lever_angle[s]);
        let ph = self.pivot[s] + x * len;
        let vh = et * (len * state.lever_rate[s]);
        let e = pg - ph;
        let f_hand = -(e * k) - (vel.lin - vh) * c;
        info.grip_force[s] = [f_hand.x, f_hand.y, f_hand.z];
        info.grip_error[s] = e.norm();
        // the rotational grip: the hand's handle axis towards the handle's, a pure moment
        let a_hand = V3::from(state.grip_axis_in_hand[s]);
        let (m_hand, angle) = if kr > 0.0 && a_hand != V3::zeros() {
            let a_h = r_grip * a_hand;
            // the lever turns about −Z as θ grows (x(θ) = (sin θ, cos θ, 0)): ω_lever = −θ̇ ẑ
            let w_rel = vel.ang + V3::z() * state.lever_rate[s];
            grip_rotation_moment(&a_h, &self.handle_axis(state.lever_angle[s]), &w_rel, kr, cr)
        } else {
            (V3::zeros(), 0.0)
        };
        info.grip_moment[s] = [m_hand.x, m_hand.y, m_hand.z];
        info.grip_angle[s] = angle;
        // the lever gets −m_hand; its generalised torque about θ is (−m_hand)·(−ẑ)
        let torque = len * et.dot(&(-f_hand)) + m_hand.z + p.lever_mass_kg * p.lever_com_m * gravity.dot(&et);
        (f_hand, m_hand, torque)
    }

    /// Adds the passive joint-limit torques of (q, qd) to `tau` (N·m) and records the largest in
    /// `info` (see the module docs).
    pub(crate) fn add_limit_torques(&self, q: &[f64], qd: &[f64], tau: &mut [f64], info: &mut StepInfo) {
        info.limit_torque_max = 0.0;
        let p = &self.params;
        let (kl, cl) = (p.joint_limit_stiffness_nm_per_rad, p.joint_limit_damping_nms_per_rad);
        if kl > 0.0 {
            for i in 0..q.len() {
                let (t, _) = joint_limit_torque(q[i], qd[i], self.lower[i], self.upper[i], kl, cl);
                if t != 0.0 {
                    tau[i] += t;
                    if t.abs() > info.limit_torque_max {
                        info.limit_torque_max = t.abs();
                        info.limit_joint = Some(i);
                    }
                }
            }
        }
    }

    /// The rest of a step once the arms' rates are updated (qd += dt qdd): the levers' free
    /// rates from `lever_torque`, the wheel's from the resistance, the clutch/ratchet impulses,
    /// then all positions and the time; records the clutch and ratchet in `info`.
    /// `solve` is the clutch/ratchet solver ([`ClutchSystem::solve`] or its prepared form, the
    /// same numbers).
    pub(crate) fn finish_step(
        &self,
        state: &mut PlantState,
        lever_torque: [f64; 2],
        info: &mut StepInfo,
        solve: impl Fn([f64; 2], f64) -> ClutchSolution,
    ) {
        let p = &self.params;
        let dt = p.dt_s;
        let il = p.lever_inertia_kgm2;
        let lever_free =
            [state.lever_rate[0] + dt * lever_torque[0] / il, state.lever_rate[1] + dt * lever_torque[1] / il];
        let r = p.wheel_radius_m;
        let m_eq = self.clutch.wheel_inertia;
        let wheel_free = state.wheel_rate - dt * (self.slope_force + self.rolling_force) * r / m_eq;
        let sol: ClutchSolution = solve(lever_free, wheel_free);
        state.lever_rate = sol.lever_rate;
        state.wheel_rate = sol.wheel_rate;
        // positions with the new velocities
        for (q, v) in state.q.iter_mut().zip(&state.qd) {
            *q += dt * v;
        }
        for s in 0..2 {
            state.lever_angle[s] += dt * state.lever_rate[s];
        }
        state.wheel_angle += dt * state.wheel_rate;
        state.distance = r * state.wheel_angle;
        state.t += dt;
        let g = p.gear_ratio;
        info.clutch_engaged = sol.engaged;
        info.clutch_torque = [g * sol.clutch_impulse[0] / dt, g * sol.clutch_impulse[1] / dt];
        info.ratchet_engaged = sol.ratchet;
        // the ratchet impulse also cancels the rolling-friction impulse at rest: net reaction
        info.ratchet_torque = sol.ratchet_impulse / dt;
    }

    /// Total mechanical energy of `state`, J: arms kinetic + potential (model gravity, world
    /// origin datum), levers ½ I_L θ̇² − m_L gᵀ(pivot + c x(θ)), grip springs ½ k |p_g − p_h|²
    /// and k_r (|a_hand| − a_h·a_l) (= k_r (1 − cos φ)), joint-limit springs ½ k_lim (q − limit)²
    /// beyond the limits, chair + user + wheels ½ M_eq θ̇_W² + m g sin α · r θ_W (height gained
    /// on the slope). NaN for a state of the wrong size.
    pub fn energy(&mut self, state: &PlantState) -> f64 {
        let model = self.model;
        let Ok(arms) = dynamics::mechanical_energy(model, &mut self.data, &state.q, &state.qd) else {
            return f64::NAN;
        };
        if dynamics::update_frame_placements(model, &mut self.data).is_err() {
            return f64::NAN;
        }
        let p = &self.params;
        let g = model.gravity();
        let mut e = arms;
        for s in 0..2 {
            let (x, _) = lever_axes(state.lever_angle[s]);
            let w = state.lever_rate[s];
            e += 0.5 * p.lever_inertia_kgm2 * w * w - p.lever_mass_kg * g.dot(&(self.pivot[s] + x * p.lever_com_m));
            let d = self.data.o_mf[self.grip[s]].translation - (self.pivot[s] + x * p.lever_length_m);
            e += 0.5 * p.grip_stiffness_n_per_m * d.norm_squared();
            if p.grip_rot_stiffness_nm_per_rad > 0.0 {
                let a_hand = V3::from(state.grip_axis_in_hand[s]);
                let a_h = self.data.o_mf[self.grip[s]].rotation * a_hand;
                e += p.grip_rot_stiffness_nm_per_rad
                    * (a_hand.norm() - a_h.dot(&self.handle_axis(state.lever_angle[s])));
            }
        }
        let kl = p.joint_limit_stiffness_nm_per_rad;
        if kl > 0.0 {
            for (i, q) in state.q.iter().enumerate() {
                let (_, excess) = joint_limit_torque(*q, 0.0, self.lower[i], self.upper[i], kl, 0.0);
                e += 0.5 * kl * excess * excess;
            }
        }
        let w = state.wheel_rate;
        e + 0.5 * self.clutch.wheel_inertia * w * w + self.slope_force * p.wheel_radius_m * state.wheel_angle
    }

    /// A state at rest (t = 0, wheel at 0) with the levers at `lever_angles` (rad) and the arms'
    /// grip frame origins on the handle points: position-only inverse kinematics (damped least
    /// squares, minimal-norm steps from `q_guess` (rad, nq entries), joint limits kept by
    /// clamping) to 10⁻¹⁰ m. Errors when `q_guess` has the wrong length or a handle cannot be
    /// reached (residual > 10⁻⁸ m after 500 iterations).
    pub fn initial_state(&mut self, lever_angles: [f64; 2], q_guess: &[f64]) -> Result<PlantState, SimError> {
        let model = self.model;
        let n = model.nq();
        if q_guess.len() != n {
            return Err(SimError::GuessLength { got: q_guess.len(), expected: n });
        }
        if !lever_angles.iter().chain(q_guess).all(|v| v.is_finite()) {
            return Err(SimError::NonFiniteStart);
        }
        let targets =
            [V3::from(self.handle_point(0, lever_angles[0])), V3::from(self.handle_point(1, lever_angles[1]))];
        let lower: Vec<f64> = model.joints().iter().map(|j| j.limits.lower).collect();
        let upper: Vec<f64> = model.joints().iter().map(|j| j.limits.upper).collect();
        let mut q: Vec<f64> = q_guess.iter().enumerate().map(|(i, v)| v.clamp(lower[i], upper[i])).collect();
        let de = |source| SimError::Dynamics { during: "plant: start posture", source };
        let mut err = [f64::INFINITY; 2];
        for _ in 0..500 {
            dynamics::forward_kinematics(model, &mut self.data, &q).map_err(de)?;
            dynamics::update_frame_placements(model, &mut self.data).map_err(de)?;
            let mut dq = vec![0.0; n];
            for s in 0..2 {
                let e = targets[s] - self.data.o_mf[self.grip[s]].translation;
                err[s] = e.norm();
                dynamics::point_position_jacobian(model, &self.data, self.grip[s], &V3::zeros(), &mut self.jac)
                    .map_err(de)?;
                // (J Jᵀ + λ² E) y = e, dq = Jᵀ y: the minimal-norm damped step
                let jjt: Matrix3<f64> =
                    Matrix3::from_fn(|r, c| (0..n).map(|i| self.jac[(r, i)] * self.jac[(c, i)]).sum());
                let lambda2 = 1e-8 + 1e-3 * err[s].min(0.1);
                let Some(y) = (jjt + Matrix3::identity() * lambda2).cholesky().map(|ch| ch.solve(&e)) else {
                    return Err(SimError::SingularGrip { frame: self.params.grip_frames[s].clone() });
                };
                for (i, d) in dq.iter_mut().enumerate() {
                    *d += (0..3).map(|r| self.jac[(r, i)] * y[r]).sum::<f64>();
                }
            }
            if err[0] < 1e-10 && err[1] < 1e-10 {
                break;
            }
            let big = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let scale = if big > 0.2 { 0.2 / big } else { 1.0 };
            for i in 0..n {
                q[i] = (q[i] + scale * dq[i]).clamp(lower[i], upper[i]);
            }
        }
        if err[0] > 1e-8 || err[1] > 1e-8 {
            return Err(SimError::Unreachable { lever_angles, residuals: err });
        }
        // the hand's axis along the handle in this posture, in the grip frame's axes
        dynamics::forward_kinematics(model, &mut self.data, &q).map_err(de)?;
        let mut grip_axis_in_hand = [[0.0; 3]; 2];
        for (s, a) in grip_axis_in_hand.iter_mut().enumerate() {
            let v = self.grip_rotation(s).tr_mul(&self.handle_axis(lever_angles[s])).normalize();
            *a = [v.x, v.y, v.z];
        }
        Ok(PlantState {
            t: 0.0,
            q,
            qd: vec![0.0; n],
            lever_angle: lever_angles,
            lever_rate: [0.0; 2],
            wheel_angle: 0.0,
            wheel_rate: 0.0,
            distance: 0.0,
            grip_axis_in_hand,
        })
    }
}

#[cfg(test)]
mod tests;
