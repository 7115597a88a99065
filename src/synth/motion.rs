//! The sample's lever motion and the arm motion that follows it: the lever program (cycles of
//! 0.9 s; pushes whose middle turns with the wheel through the one-way clutch, half-cosine
//! recoveries) and the wheel it drives, the subject's generating model in the chair, and the closed-chain
//! inverse kinematics of both arms on the lever handles (see the module docs of [`super`]).

use super::{
    ENGAGE_FROM_U, ENGAGE_TO_U, HANDLE_TILT_DEG, LEVER_MAX_DEG, LEVER_MIN_DEG, M3, NOMINAL_PERIOD_S,
    NOMINAL_PUSH_FRACTION, SampleOptions, SynthError, SynthSubject, V3, unit_normal,
};
use crate::anthro::arm_urdf::{self, ArmModelParams, MarkerOffsets};
use crate::dynamics::{self, Data};
use crate::model::{Model, markers, urdf};
use crate::sim::chair::{SAMPLE_GEAR_RATIO, lever_pivots, seat_subject};
use crate::sim::plant::PlantParams;
use crate::types::Sex;
use nalgebra::{DMatrix, Rotation3, UnitQuaternion};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;
use std::f64::consts::PI;

/// One push/recovery cycle of the lever program (see the module docs of [`super`], "Lever
/// motion"): times in s from the push onset, rates in rad/s, accelerations in rad/s².
#[derive(Debug, Clone, Copy)]
pub(super) struct Stroke {
    /// Push onset (s, marker clock), period (s) and push fraction.
    pub(super) t0: f64,
    pub(super) period: f64,
    pub(super) push_frac: f64,
    /// Free ramp-up [0, h), engaged [h, h + te], free ramp-down (h + te, tp]; recovery tr.
    h: f64,
    te: f64,
    td: f64,
    tr: f64,
    /// Ramp-up cubic (rate = m0 τ + c2 τ² + c3 τ³) and ramp-down cubic
    /// (rate = d0 + d1 τ + d2 τ² + d3 τ³), τ from the segment start.
    up: [f64; 3],
    down: [f64; 4],
    /// Wheel rate at engagement (rad/s); clutch-torque coefficients κ, λ (rad/s²):
    /// ω̇_W = −α + κ sin πx + λ sin 2πx, x = (t − t_a) / te.
    pub(super) w_lo: f64,
    pub(super) kappa: f64,
    pub(super) lambda: f64,
    /// Wheel rate at release, rad/s.
    pub(super) w_hi: f64,
    /// Lever angle at engagement and at release, rad.
    theta_a: f64,
    theta_b: f64,
}

/// Lever and wheel at one instant.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kin {
    /// Lever angle (rad), rate (rad/s), acceleration (rad/s²).
    pub(super) theta: f64,
    pub(super) rate: f64,
    pub(super) accel: f64,
    /// Wheel rate, rad/s.
    pub(super) wheel_rate: f64,
    /// The clutches are engaged (G θ̇ = ω_W).
    pub(super) engaged: bool,
    /// Engaged phase x = 0..1 (0 when free).
    pub(super) x: f64,
    /// Torque one clutch passes to the wheel, N·m (≥ 0; 0 when free).
    pub(super) clutch_torque_wheel: f64,
}

/// The chair numbers the lever program needs.
#[derive(Debug, Clone, Copy)]
pub(super) struct Drive {
    /// Gear ratio G (wheel rate = G · lever rate, engaged).
    pub(super) gear: f64,
    /// Coasting deceleration of the free wheel α = F_res r / M_eq, rad/s².
    pub(super) alpha: f64,
    /// Wheel equivalent inertia M_eq = m r² + I_wheels, kg·m².
    pub(super) m_eq: f64,
}

/// Lever angle over time: per-cycle period and push fraction; each push a free ramp-up, an
/// engaged stretch in which the lever turns with the wheel (G θ̇ = ω_W) and a free ramp-down,
/// each recovery a half-cosine sweep back (see the module docs of [`super`], "Lever motion").
pub(super) struct LeverProgram {
    pub(super) cycles: Vec<Stroke>,
    pub(super) min: f64,
    pub(super) max: f64,
    pub(super) drive: Drive,
    /// Wheel rate at every engagement of the steady stroke, rad/s.
    pub(super) w_lo: f64,
}

/// Where in its cycle a time is.
pub(super) struct Phase {
    /// Cycle phase 0..1.
    pub(super) s: f64,
    /// Phase within the push or the recovery, 0..1.
    pub(super) u: f64,
    pub(super) push: bool,
}

/// Cubic Hermite rate segment on [0, h] from (y0, slope m0) to (y1, slope m1): the
/// coefficients (y0, m0, c2, c3) of y0 + m0 τ + c2 τ² + c3 τ³.
fn hermite(y0: f64, m0: f64, y1: f64, m1: f64, h: f64) -> [f64; 4] {
    let c2 = (3.0 * (y1 - y0) / h - 2.0 * m0 - m1) / h;
    let c3 = (2.0 * (y0 - y1) / h + m0 + m1) / (h * h);
    [y0, m0, c2, c3]
}

/// (integral from 0, value, derivative) of the cubic `c` at τ.
fn cubic(c: &[f64; 4], tau: f64) -> (f64, f64, f64) {
    let [a0, a1, a2, a3] = *c;
    (
        tau * (a0 + tau * (a1 / 2.0 + tau * (a2 / 3.0 + tau * a3 / 4.0))),
        a0 + tau * (a1 + tau * (a2 + tau * a3)),
        a1 + tau * (2.0 * a2 + 3.0 * tau * a3),
    )
}

/// Rate swept by a Hermite segment: h (y0 + y1) / 2 + h² (m0 − m1) / 12.
fn hermite_area(y0: f64, m0: f64, y1: f64, m1: f64, h: f64) -> f64 {
    h * (y0 + y1) / 2.0 + h * h * (m0 - m1) / 12.0
}

impl LeverProgram {
    /// Draws the cycles (period 0.9 s ± 2 %, push 47.4 % ± 1 point) and shapes each stroke for
    /// the chair `drive`: the steady stroke (periodic, no λ) fixes the wheel rate at engagement;
    /// each cycle then delivers what the coasting until the next engagement will take, so every
    /// engagement meets the wheel at that rate, and its λ makes the push sweep the full span.
    pub(super) fn new(rng: &mut ChaCha8Rng, duration: f64, drive: Drive) -> Result<Self, SynthError> {
        let n = unit_normal();
        let mut drawn = Vec::new();
        let mut t = -0.3;
        while t < duration + 1.0 {
            let period = NOMINAL_PERIOD_S * (1.0 + 0.02 * n.sample(rng));
            let push = NOMINAL_PUSH_FRACTION + 0.01 * n.sample(rng);
            drawn.push((t, period, push));
            t += period;
        }
        let (min, max) = (LEVER_MIN_DEG.to_radians(), LEVER_MAX_DEG.to_radians());
        let span = max - min;
        let Drive { gear: g, alpha, .. } = drive;
        let (a, b) = (ENGAGE_FROM_U, 1.0 - ENGAGE_TO_U);
        // recovery accelerations at its ends: ∓ (Δ/2) (π / T_r)²
        let rec_acc = |tr: f64| 0.5 * span * (PI / tr).powi(2);
        // Steady stroke of the nominal cycle: κ = π α T / (2 T_e) (the engaged stretch makes up
        // the coasting of the whole cycle), w_lo from the sweep (linear in w_lo).
        let (tn, fnom) = (NOMINAL_PERIOD_S, NOMINAL_PUSH_FRACTION);
        let tp = fnom * tn;
        let (h, td) = (a * tp, b * tp);
        let te = tp - h - td;
        let s = rec_acc(tn - tp);
        let kappa = PI * alpha * tn / (2.0 * te);
        let coef = (h / 2.0 + te + td / 2.0) / g;
        let constant = h * h * (s + alpha / g) / 12.0
            + te / g * (-alpha * te / 2.0 + kappa * te / PI)
            + td * alpha * (tn - te) / (2.0 * g)
            + td * td * (s - alpha / g) / 12.0;
        let w_star = (span - constant) / coef;
        let mut cycles: Vec<Stroke> = Vec::with_capacity(drawn.len());
        for (k, &(t0, period, f)) in drawn.iter().enumerate() {
            let tp = f * period;
            let tr = period - tp;
            let (h, td) = (a * tp, b * tp);
            let te = tp - h - td;
            let s_prev = if k == 0 { rec_acc(tr) } else { rec_acc(cycles[k - 1].tr) };
            let s_own = rec_acc(tr);
            let w_lo = match cycles.last() {
                None => w_star,
                Some(p) => p.w_hi - alpha * ((t0 + h) - (p.t0 + p.h + p.te)),
            };
            let t_b = t0 + h + te;
            let t_a_next = match drawn.get(k + 1) {
                Some(&(t1, p1, f1)) => t1 + a * f1 * p1,
                None => t0 + period + h,
            };
            let w_hi = w_star + alpha * (t_a_next - t_b);
            let kappa = (w_hi - w_lo + alpha * te) * PI / (2.0 * te);
            let sweep0 = hermite_area(0.0, s_prev, w_lo / g, -alpha / g, h)
                + te / g * (w_lo - alpha * te / 2.0 + kappa * te / PI)
                + hermite_area(w_hi / g, -alpha / g, 0.0, -s_own, td);
            let lambda = (span - sweep0) * 2.0 * PI * g / (te * te);
            if !(kappa > 0.0 && lambda.abs() <= 0.5 * kappa && w_lo > 0.0) {
                return Err(SynthError::Stroke { t0, kappa, lambda, w_lo });
            }
            let up = hermite(0.0, s_prev, w_lo / g, -alpha / g, h);
            let down = hermite(w_hi / g, -alpha / g, 0.0, -s_own, td);
            let theta_a = min + cubic(&up, h).0;
            let theta_b = theta_a + te / g * (w_lo - alpha * te / 2.0 + kappa * te / PI + lambda * te / (2.0 * PI));
            cycles.push(Stroke {
                t0,
                period,
                push_frac: f,
                h,
                te,
                td,
                tr,
                up: [up[1], up[2], up[3]],
                down,
                w_lo,
                kappa,
                lambda,
                w_hi,
                theta_a,
                theta_b,
            });
        }
        Ok(LeverProgram { cycles, min, max, drive, w_lo: w_star })
    }

    /// Engagement and release times of a stroke (s): the clutches are engaged in between.
    pub(super) fn engagement(&self, c: &Stroke) -> (f64, f64) {
        (c.t0 + c.h, c.t0 + c.h + c.te)
    }

    fn index(&self, t: f64) -> usize {
        self.cycles.partition_point(|c| c.t0 <= t).saturating_sub(1)
    }

    pub(super) fn phase(&self, t: f64) -> Phase {
        let c = &self.cycles[self.index(t)];
        let (p, f) = (c.period, c.push_frac);
        let s = ((t - c.t0) / p).clamp(0.0, 1.0);
        if s < f { Phase { s, u: s / f, push: true } } else { Phase { s, u: (s - f) / (1.0 - f), push: false } }
    }

    /// Lever angle at time t, rad.
    pub(super) fn angle(&self, t: f64) -> f64 {
        self.kin(t).theta
    }

    /// Lever and wheel at time t.
    pub(super) fn kin(&self, t: f64) -> Kin {
        let c = &self.cycles[self.index(t)];
        let Drive { gear: g, alpha, m_eq } = self.drive;
        let tau = (t - c.t0).clamp(0.0, c.period);
        let tp = c.h + c.te + c.td;
        let free = |theta: f64, rate: f64, accel: f64, wheel_rate: f64| Kin {
            theta,
            rate,
            accel,
            wheel_rate,
            engaged: false,
            x: 0.0,
            clutch_torque_wheel: 0.0,
        };
        let coast = |tau: f64| c.w_hi - alpha * (tau - c.h - c.te);
        if tau < c.h {
            let (th, r, ac) = cubic(&[0.0, c.up[0], c.up[1], c.up[2]], tau);
            free(self.min + th, r, ac, c.w_lo + alpha * (c.h - tau))
        } else if tau <= c.h + c.te {
            let x = (tau - c.h) / c.te;
            let (k, l, te) = (c.kappa, c.lambda, c.te);
            let (sp, cp) = (PI * x).sin_cos();
            let (s2, c2) = (2.0 * PI * x).sin_cos();
            let w = c.w_lo - alpha * te * x + k * te / PI * (1.0 - cp) + l * te / (2.0 * PI) * (1.0 - c2);
            let wd = -alpha + k * sp + l * s2;
            let th = c.theta_a
                + te / g
                    * (c.w_lo * x - alpha * te * x * x / 2.0
                        + k * te / PI * (x - sp / PI)
                        + l * te / (2.0 * PI) * (x - s2 / (2.0 * PI)));
            Kin {
                theta: th,
                rate: w / g,
                accel: wd / g,
                wheel_rate: w,
                engaged: true,
                x,
                clutch_torque_wheel: 0.5 * m_eq * (k * sp + l * s2),
            }
        } else if tau < tp {
            let (th, r, ac) = cubic(&c.down, tau - c.h - c.te);
            free(c.theta_b + th, r, ac, coast(tau))
        } else {
            let span = self.max - self.min;
            let v = (tau - tp) / c.tr;
            let (sv, cv) = (PI * v).sin_cos();
            let th = self.max - 0.5 * span * (1.0 - cv);
            free(th, -0.5 * span * PI / c.tr * sv, -0.5 * span * (PI / c.tr).powi(2) * cv, coast(tau))
        }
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
    /// Slope + rolling resistance at the rim, N.
    pub(super) f_res: f64,
    /// The simulator's chair for this subject ([`PlantParams::for_subject`] with the sample's
    /// gear ratio): lever mass, centre of mass and inertia, wheel inertia.
    pub(super) plant: PlantParams,
    pub(super) drive: Drive,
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
    let plant =
        PlantParams { gear_ratio: SAMPLE_GEAR_RATIO, ..PlantParams::for_subject(&params, sub.handle_distance_m) };
    let slope = plant.slope_deg.to_radians();
    let f_res = plant.total_mass_kg * plant.gravity_m_s2 * (slope.sin() + plant.rolling_coeff * slope.cos());
    let m_eq = plant.total_mass_kg * plant.wheel_radius_m.powi(2) + plant.wheel_inertia_kgm2;
    let drive = Drive { gear: plant.gear_ratio, alpha: f_res * plant.wheel_radius_m / m_eq, m_eq };
    Ok(Setup {
        params,
        model,
        pivot_r: V3::from(lever_pivots(sh[2])[0]),
        lever_len: sub.handle_distance_m,
        shoulder_z: sh[2],
        f_res,
        plant,
        drive,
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
