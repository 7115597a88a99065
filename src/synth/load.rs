//! The sample's hand load: the load the hand applies to the handle over the cycle, from the
//! lever's equation of motion with the clutch torque of the wheel's (see the module docs of
//! [`super`], "Hand load").

use super::motion::{LeverProgram, Setup};
use std::f64::consts::PI;

/// The hand's torque about the lever pivot, N·m: what the prescribed lever motion needs,
/// I_L θ̈ − m_L c g sin θ (the lever's inertia and weight) plus, while the clutch is engaged,
/// the clutch torque at the lever G τ_W (τ_W the torque one clutch passes to the wheel).
pub(super) fn hand_torque(setup: &Setup, prog: &LeverProgram, t: f64) -> f64 {
    let p = &setup.plant;
    let k = prog.kin(t);
    p.lever_inertia_kgm2 * k.accel - p.lever_mass_kg * p.lever_com_m * p.gravity_m_s2 * k.theta.sin()
        + p.gear_ratio * k.clutch_torque_wheel
}

/// The load the hand applies to the handle (lever sensor frame: force N, and moment N·m
/// about the grip point), without noise. The tangential force (+y) and the moment about the
/// pivot axis (+z) together give [`hand_torque`]: d F_t + M_z.
pub(super) fn hand_load(setup: &Setup, prog: &LeverProgram, t: f64) -> ([f64; 3], [f64; 3]) {
    let ph = prog.phase(t);
    let k = prog.kin(t);
    let tau = hand_torque(setup, prog, t);
    // The wrist's share while the hand drives: moments about the grip point.
    let sx = if k.engaged { (PI * k.x).sin() } else { 0.0 };
    let (mx, mz) = (0.2 * sx, 0.5 * sx);
    let ft = (tau - mz) / setup.lever_len;
    if ph.push {
        let drive = ft.max(0.0);
        ([-(0.15 * drive + 3.0), ft, 0.05 * drive * (2.0 * PI * ph.u).sin()], [mx, 0.0, mz])
    } else {
        ([-3.0, ft, 0.0], [0.0; 3])
    }
}
