//! The sample's hand load: the load the hand applies to the handle over the cycle, from the
//! power balance of the slope at the target speed (see the module docs of [`super`]).

use super::motion::LeverProgram;
use std::f64::consts::PI;

/// The peak tangential handle force of a push, N: the energy of one cycle E = F_res v T shared by
/// the two levers, delivered by a half-sine force over a half-cosine sweep of `span` rad on a
/// lever of `lever_len` m: F_pk = 2 E / (π d Δθ).
pub(super) fn peak_force(f_res: f64, speed_m_s: f64, period_s: f64, lever_len: f64, span: f64) -> f64 {
    let e = f_res * speed_m_s * period_s;
    2.0 * e / (PI * lever_len * span)
}

/// The load the hand applies to the handle (lever sensor frame: force N, and moment N·m
/// about the grip point), without noise.
pub(super) fn hand_load(prog: &LeverProgram, t: f64, f_peak: f64) -> ([f64; 3], [f64; 3]) {
    let ph = prog.phase(t);
    let sn = (PI * ph.u).sin();
    if ph.push {
        let ft = f_peak * sn;
        ([-(0.15 * ft + 3.0), ft, 0.05 * f_peak * (2.0 * PI * ph.u).sin()], [0.2 * sn, 0.0, 0.5 * sn])
    } else {
        ([-3.0, -5.0 * sn, 0.0], [0.0; 3])
    }
}
