//! The sample's lever motion and the arm motion that follows it: the lever program (cycles of
//! 0.9 s, half-cosine sweeps), the subject's generating model in the chair, and the closed-chain
//! inverse kinematics of both arms on the lever handles (see the module docs of [`super`]).

use super::{
    HANDLE_TILT_DEG, LEVER_MAX_DEG, LEVER_MIN_DEG, M3, SampleOptions, SynthError, SynthSubject, V3, unit_normal,
};
use crate::anthro::arm_urdf::{self, ArmModelParams, MarkerOffsets};
use crate::dynamics::{self, Data};
use crate::model::{Model, markers, urdf};
use crate::sim::chair::{CHAIR_MASS_KG, G, ROLLING_COEFF, SLOPE_DEG, lever_pivots, seat_subject};
use crate::types::Sex;
use nalgebra::{DMatrix, Rotation3, UnitQuaternion};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;
use std::f64::consts::PI;

/// Lever angle (rad) over time: per-cycle period and push fraction, half-cosine sweeps.
pub(super) struct LeverProgram {
    /// (start time = push onset, period, push fraction) of each cycle.
    pub(super) cycles: Vec<(f64, f64, f64)>,
    pub(super) min: f64,
    pub(super) max: f64,
}

/// Where in its cycle a time is.
pub(super) struct Phase {
    /// Cycle phase 0..1.
    pub(super) s: f64,
    /// Phase within the push or the recovery, 0..1.
    pub(super) u: f64,
    pub(super) push: bool,
    pub(super) period: f64,
}

impl LeverProgram {
    pub(super) fn new(rng: &mut ChaCha8Rng, duration: f64) -> Self {
        let n = unit_normal();
        let mut cycles = Vec::new();
        let mut t = -0.3;
        while t < duration + 1.0 {
            let period = 0.9 * (1.0 + 0.02 * n.sample(rng));
            let push = 0.474 + 0.01 * n.sample(rng);
            cycles.push((t, period, push));
            t += period;
        }
        LeverProgram { cycles, min: LEVER_MIN_DEG.to_radians(), max: LEVER_MAX_DEG.to_radians() }
    }
    pub(super) fn phase(&self, t: f64) -> Phase {
        let i = self.cycles.partition_point(|c| c.0 <= t).saturating_sub(1);
        let (t0, p, f) = self.cycles[i];
        let s = ((t - t0) / p).clamp(0.0, 1.0);
        if s < f {
            Phase { s, u: s / f, push: true, period: p }
        } else {
            Phase { s, u: (s - f) / (1.0 - f), push: false, period: p }
        }
    }
    /// Lever angle at time t, rad.
    pub(super) fn angle(&self, t: f64) -> f64 {
        let ph = self.phase(t);
        let span = self.max - self.min;
        let c = 0.5 * (1.0 - (PI * ph.u).cos());
        if ph.push { self.min + span * c } else { self.max - span * c }
    }
}

/// The subject's generating model and the chair geometry.
pub(super) struct Setup {
    pub(super) params: ArmModelParams,
    pub(super) model: Model,
    /// Right lever pivot (the left is its mirror), m.
    pub(super) pivot_r: V3,
    pub(super) lever_len: f64,
    /// |z| of the shoulder centres in the lab, m.
    pub(super) shoulder_z: f64,
    pub(super) f_res: f64,
}

/// Lever unit vectors in the lab: (x along the lever, y forward in the swing plane).
pub(super) fn lever_axes(theta: f64) -> (V3, V3) {
    (V3::new(theta.sin(), theta.cos(), 0.0), V3::new(theta.cos(), -theta.sin(), 0.0))
}

pub(super) fn mirror(v: V3) -> V3 {
    V3::new(v.x, v.y, -v.z)
}

pub(super) fn build_setup(sub: &SynthSubject) -> Result<Setup, SynthError> {
    let mut params = ArmModelParams::new(Sex::Male, sub.height_m, sub.mass_kg);
    seat_subject(&mut params);
    let sh = params.shoulder_r_m;
    let text = arm_urdf::arms_urdf(&params)?;
    let mut model = urdf::load_str(&text, "synth.urdf")?;
    let mtoml = arm_urdf::arms_markers_toml(&params, &MarkerOffsets::default())?;
    let specs = markers::parse_markers(mtoml.as_bytes(), "synth.markers.toml")?;
    model.set_markers(&specs)?;
    model.set_gravity(V3::from(arm_urdf::GRAVITY));
    let slope = SLOPE_DEG.to_radians();
    let f_res = (sub.mass_kg + CHAIR_MASS_KG) * G * (slope.sin() + ROLLING_COEFF * slope.cos());
    Ok(Setup {
        params,
        model,
        pivot_r: V3::from(lever_pivots(sh[2])[0]),
        lever_len: sub.handle_distance_m,
        shoulder_z: sh[2],
        f_res,
    })
}

/// One arm's indices for the IK.
pub(super) struct Arm {
    pub(super) joints: [usize; 7],
    pub(super) grip: usize,
    pub(super) elbow: usize,
    pub(super) side: f64,
}

pub(super) fn arm(model: &Model, sfx: &str, side: f64) -> Result<Arm, SynthError> {
    let mut joints = [0; 7];
    for (k, j) in arm_urdf::ARM_JOINTS.iter().enumerate() {
        joints[k] =
            model.joint_index(&format!("{j}{sfx}")).ok_or_else(|| SynthError::Missing(format!("joint {j}{sfx}")))?;
    }
    let grip =
        model.frame_index(&format!("grip{sfx}")).ok_or_else(|| SynthError::Missing(format!("frame grip{sfx}")))?;
    let elbow =
        model.frame_index(&format!("ulna{sfx}")).ok_or_else(|| SynthError::Missing(format!("frame ulna{sfx}")))?;
    Ok(Arm { joints, grip, elbow, side })
}

/// Workspace for the IK.
struct Ik {
    data: Data,
    jac: DMatrix<f64>,
    jel: DMatrix<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Ik {
    fn new(model: &Model) -> Self {
        let n = model.nv();
        Ik {
            data: Data::new(model),
            jac: DMatrix::zeros(6, n),
            jel: DMatrix::zeros(6, n),
            lower: model.joints().iter().map(|j| j.limits.lower).collect(),
            upper: model.joints().iter().map(|j| j.limits.upper).collect(),
        }
    }

    /// Solves one arm in place (q warm start); returns the final grip-position error, m.
    fn solve(
        &mut self,
        model: &Model,
        q: &mut [f64],
        a: &Arm,
        p_t: &V3,
        r_t: &M3,
        elbow_z: f64,
    ) -> Result<(f64, usize), SynthError> {
        let de = |source: dynamics::DynamicsError| SynthError::Dynamics { during: "closed-chain IK", source };
        let mut err_p = f64::INFINITY;
        let mut iters = 0;
        for it in 0..60 {
            iters = it;
            dynamics::kinematics::forward_kinematics(model, &mut self.data, q).map_err(de)?;
            dynamics::kinematics::update_frame_placements(model, &mut self.data).map_err(de)?;
            let g = self.data.o_mf[a.grip];
            let ep = p_t - g.translation;
            let eo =
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_t * g.rotation.transpose()))
                    .scaled_axis();
            let ez = elbow_z - self.data.o_mf[a.elbow].translation.z;
            err_p = ep.norm();
            if err_p < 1e-11 && eo.norm() < 1e-11 && ez.abs() < 1e-11 {
                break;
            }
            dynamics::jacobian::frame_jacobian(model, &self.data, a.grip, &mut self.jac).map_err(de)?;
            dynamics::jacobian::frame_jacobian(model, &self.data, a.elbow, &mut self.jel).map_err(de)?;
            let mut jm = [[0.0f64; 7]; 7];
            for (c, &j) in a.joints.iter().enumerate() {
                for (r, row) in jm.iter_mut().enumerate().take(6) {
                    row[c] = self.jac[(r, j)];
                }
                jm[6][c] = self.jel[(2, j)];
            }
            let e = [ep.x, ep.y, ep.z, eo.x, eo.y, eo.z, ez];
            let lambda2 = 1e-10 + 1e-4 * e.iter().map(|x| x * x).sum::<f64>().min(1.0);
            let dq = dls_step(&jm, &e, lambda2).ok_or(SynthError::Singular)?;
            let scale = (0.3 / dq.iter().fold(0.0f64, |m, x| m.max(x.abs()))).min(1.0);
            for (c, &j) in a.joints.iter().enumerate() {
                q[j] = (q[j] + scale * dq[c]).clamp(self.lower[j], self.upper[j]);
            }
        }
        Ok((err_p, iters))
    }
}

/// Damped least-squares step (JᵀJ + λ²I) dq = Jᵀe for a 7×7 J, by Gaussian elimination
/// with partial pivoting (plain arrays: fast at low optimisation levels).
fn dls_step(j: &[[f64; 7]; 7], e: &[f64; 7], lambda2: f64) -> Option<[f64; 7]> {
    let mut a = [[0.0f64; 8]; 7];
    for r in 0..7 {
        for c in 0..7 {
            let mut s = 0.0;
            for row in j.iter() {
                s += row[r] * row[c];
            }
            a[r][c] = s + if r == c { lambda2 } else { 0.0 };
        }
        a[r][7] = (0..7).map(|k| j[k][r] * e[k]).sum();
    }
    for col in 0..7 {
        let piv = (col..7).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].is_nan() || a[piv][col].abs() <= 1e-300 {
            return None;
        }
        a.swap(col, piv);
        for r in col + 1..7 {
            let f = a[r][col] / a[col][col];
            let pivot_row = a[col];
            for (x, p) in a[r].iter_mut().zip(pivot_row.iter()).skip(col) {
                *x -= f * p;
            }
        }
    }
    let mut x = [0.0; 7];
    for r in (0..7).rev() {
        let s: f64 = (r + 1..7).map(|c| a[r][c] * x[c]).sum();
        x[r] = (a[r][7] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Elbow swivel: lateral offset of the elbow centre from the shoulder centre, m.
fn elbow_offset(s: f64) -> f64 {
    0.09 + 0.015 * (2.0 * PI * s).sin()
}

/// The IK solution of a propulsion trial.
pub(super) struct Motion {
    /// q at every IK frame, from t = -1/ik_rate to duration + 1/ik_rate.
    pub(super) q: Vec<Vec<f64>>,
    pub(super) max_residual_m: f64,
    pub(super) min_shoulder_elv: f64,
    /// Newton iterations over all frames and arms.
    pub(super) iterations: usize,
}

pub(super) fn solve_motion(
    setup: &Setup,
    prog: &LeverProgram,
    opts: &SampleOptions,
    n_ik: usize,
) -> Result<Motion, SynthError> {
    let model = &setup.model;
    let arms = [arm(model, "_r", 1.0)?, arm(model, "_l", -1.0)?];
    let mut ik = Ik::new(model);
    let mut q = vec![0.0; model.nq()];
    for a in &arms {
        q[a.joints[1]] = 10f64.to_radians();
        q[a.joints[3]] = 90f64.to_radians();
    }
    let h = 1.0 / opts.ik_rate_hz;
    let mut out = Vec::with_capacity(n_ik + 2);
    let mut max_res: f64 = 0.0;
    let mut min_elv = f64::INFINITY;
    let mut iters = 0;
    for k in 0..n_ik + 2 {
        let t = (k as f64 - 1.0) * h;
        let theta = prog.angle(t);
        let s = prog.phase(t).s;
        let (lx, _) = lever_axes(theta);
        let r_t =
            Rotation3::from_axis_angle(&V3::z_axis(), PI / 2.0 - theta - HANDLE_TILT_DEG.to_radians()).into_inner();
        for a in &arms {
            let mut p = setup.pivot_r + lx * setup.lever_len;
            if a.side < 0.0 {
                p = mirror(p);
            }
            let ez = a.side * (setup.shoulder_z + elbow_offset(s));
            let (res, it) = ik.solve(model, &mut q, a, &p, &r_t, ez)?;
            iters += it;
            max_res = max_res.max(res);
            min_elv = min_elv.min(q[a.joints[1]]);
        }
        out.push(q.clone());
    }
    Ok(Motion { q: out, max_residual_m: max_res, min_shoulder_elv: min_elv, iterations: iters })
}
