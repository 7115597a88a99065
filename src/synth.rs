//! The generated sample dataset that ships in raw/ (`pipeline synth`), driven by the
//! subject's 7-DOF two-arm model ([`crate::anthro::arm_urdf`]) with closed-chain inverse
//! kinematics on the lever handles, and written with its ground truth.
//!
//! Everything is drawn from one ChaCha8 RNG seeded by [`SampleOptions::seed`] (recorded in
//! pipeline.toml, the lever CSV and the truth JSON), so the output is byte-for-byte
//! reproducible.
//!
//! # Subjects
//!
//! Drawn from the paper's group (all male): age 23.0 ± 1.4 y, height 171.0 ± 6.7 cm, mass
//! 57.6 ± 4.3 kg, axle-to-handle distance 37.5 ± 2.3 cm (normal, rounded to 0.1 y, 1 mm,
//! 0.1 kg, 1 mm). The generating model is `ArmModelParams::new(Male, height, mass)`: de Leva
//! segment lengths, estimated shoulder centres and landmark widths.
//!
//! # Chair and lever placement (lab = ISB: X forward, Y up, Z right; origin on the floor)
//!
//! The simulator's chair ([`crate::sim::chair`]: its constants, the pivot placement and
//! [`seat_subject`]), so the sample and the simulations share one geometry:
//!
//! * The lever pivot (the lever module's axle) is at (0, [`AXLE_HEIGHT_M`], ±z) with the
//!   drive-wheel axle at the same height (wheel radius [`WHEEL_RADIUS_M`] = 0.3 m); the two
//!   levers swing in the planes z = ±(shoulder half-width + 0.02 m,
//!   [`crate::sim::chair::LEVER_LATERAL_M`]).
//! * Lever length (pivot to handle/grip point) = the subject's handle distance d.
//! * Seat (the paper's procedure): the seat height puts the glenohumeral centre one straight
//!   arm length (upper arm + forearm + hand to the grip point) above the axle height; the
//!   lever module is then moved so that with the upper arm vertical and the elbow at 90° the
//!   hand is at the vertical lever's handle: the shoulder is L_forearm + L_hand behind the
//!   pivot. (The vertical handle is then d above the axle, the 90° posture's grip point
//!   L_forearm + L_hand above it: the elbow is 90° within the few-cm difference.) The thorax
//!   (IJ) follows from the model's shoulder offsets; it does not move.
//!
//! # Lever motion
//!
//! Cycles of 0.9 s (2 % SD) with the push taking 47.4 % (1 % SD, absolute) of each cycle;
//! half-cosine sweeps from [`LEVER_MIN_DEG`] = −16° (push onset) to [`LEVER_MAX_DEG`] = +16°
//! (recovery onset) and back (the interim generator's −15°..+35° is out of reach of the
//! arm with the thorax fixed, and a wider sweep drives the wrist deviation, which follows
//! the lever with the hand fixed to it, past its −25°..35° limits). Push onset = lever at its rearmost.
//!
//! # Hand load (power balance)
//!
//! Resistance of a 6° slope at the target wheel speed ω = 2 rad/s:
//! F_res = (m_user + m_chair) g (sin 6° + C_rr cos 6°), with m_chair = [`CHAIR_MASS_KG`] = 15 kg,
//! C_rr = [`ROLLING_COEFF`] = 0.01, g = 9.81; wheel-ground speed v = ω r (r = 0.3 m); energy per
//! cycle E = F_res v T (T the cycle's period). The two levers share it: each push delivers
//! E / 2. The tangential handle force (lever sensor +y) during the push is a half-sine
//! F_t = F_pk sin(π u), u = push phase 0..1, and the handle speed is d θ̇ with the half-cosine
//! sweep θ̇ = (Δθ / 2)(π / T_push) sin(π u), so the work per push is F_pk d Δθ π / 4 and
//! **F_pk = 2 E / (π d Δθ)** (Δθ = 32° in rad). Besides: a radial force
//! F_x = −(0.15 F_t + 3 N) (the hand presses towards the pivot; 3 N of arm weight), a small
//! lateral F_z = 0.05 F_pk sin(2π u), and hand moments about the grip point
//! (0.2 sin(π u), 0, 0.5 sin(π u)) N·m in the lever frame. Recovery: F_t = −5 sin(π u) N
//! (the hand pulls the free lever back), F_x = −3 N, no moments. The left lever carries the
//! mirror image of the right's load.
//!
//! # Arm motion: closed-chain inverse kinematics
//!
//! Per arm and frame at [`SampleOptions::ik_rate_hz`] (1200 Hz), a Newton / damped least-squares
//! iteration on the arm's 7 joints solves 7 equations: grip-frame position = the handle
//! point (3), grip-frame orientation = the lever's (3; the hand's X axis — M5→M2, the grip
//! axis of the fist — along the handle, which is the lever's upright top end, its axis the
//! lever's long axis turned by [`HANDLE_TILT_DEG`] about the pivot axis; the palm faces medially), and the elbow centre's lateral coordinate
//! z = ±(shoulder z + 0.09 m + 0.015 m sin(2π φ)), φ the cycle phase (the elbow swivel
//! resolving the 7th DOF). Warm-started from the previous frame; each joint is clamped to
//! its URDF limits (shoulder_elv ≥ the 1° margin). The grip-position residual is recorded
//! (< 0.1 mm is asserted by the tests). Joint velocities and accelerations are central
//! differences of the 1200 Hz solution, and the truth is sampled every 10th frame (120 Hz).
//!
//! # Recordings (raw/&lt;subject&gt;/)
//!
//! * `static.c3d`: 2 s in the model's reference posture (q = 0 except shoulder_elv = 3°,
//!   off the gimbal lock at 0), levers parked vertical.
//! * `propulsion.c3d`: the 30 body markers of the model's marker set through forward
//!   kinematics, plus `RLEVER` on the right lever 0.05 m below the handle (0.02 m lateral of
//!   its plane); 120 Hz, mm, ISB axes; 0.5 mm noise on every marker, soft-tissue wobble on
//!   the cluster markers (UA*, FA*: 2-4 mm sinusoids at 2-4 Hz), occlusion gaps (about one
//!   per marker per 3 s, 2..40 frames, so some shorter and some longer than 0.1 s) and an
//!   EVENT `sync` at the sync pulse (marker time).
//! * `propulsion_lever.csv`: the right lever's 6-axis sensor at 100 Hz
//!   ([`crate::readers::lever_force`] format): load in the lever sensor frame (origin on the
//!   lever axis [`SENSOR_BELOW_HANDLE_M`] below the handle, so the moments include the grip
//!   force's lever arm), with 0.5 N / 0.02 N·m noise and a constant offset, the lever angle
//!   and a sync pulse (5 V, 0.2 s, rising at sensor time 1.0 s); the sensor clock starts
//!   [`SYNC_OFFSET_S`] = 0.25 s after the marker clock. Only the right lever has a sensor
//!   (as in the paper); the left load is in the truth only.
//! * `propulsion.truth.parquet` (120 Hz, marker clock): `q.<joint>` (rad), `tau.<joint>`
//!   (N·m, RNEA with the lever's reaction on each hand as an external wrench at the grip
//!   frame; gravity (0, −9.81, 0)), `lever_angle` (rad), `grip_force_r`/`_l` (N, world, the
//!   load the hand applies to the handle); events `push_onset`, `recovery_onset`. Values
//!   are quantised to 2⁻²⁴ rad and 2⁻¹⁶ N·m / N so that Zstd keeps raw/ small.
//! * `propulsion.truth.json`: cycles (push onset, recovery onset, period, push fraction),
//!   their means, the load model numbers, IK residuals; `static.truth.json`: the static
//!   posture and the generating model's segment lengths and geometry.

use crate::anthro::arm_urdf::{self, ArmModelParams, MarkerOffsets};
use crate::dynamics::{self, Data, ExternalWrench};
use crate::model::{Model, markers, urdf};
use crate::readers::c3d::{C3dEvent, C3dWriteSpec, write_c3d};
use crate::readers::lever_force::{LeverForce, write_csv};
use crate::series::{Channel, ChannelKind, Event, TimeSeries};
use crate::sim::chair::{
    AXLE_HEIGHT_M, CHAIR_MASS_KG, G, ROLLING_COEFF, SLOPE_DEG, WHEEL_RADIUS_M, lever_pivots, seat_subject,
};
use crate::types::Sex;
use nalgebra::{DMatrix, Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::json;
use std::f64::consts::PI;
use std::path::Path;

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// What to generate.
#[derive(Debug, Clone)]
pub struct SampleOptions {
    pub seed: u64,
    pub subjects: usize,
    /// Propulsion trial length, s.
    pub duration_s: f64,
    /// Marker (C3D) and truth rate, Hz.
    pub marker_rate_hz: f64,
    /// Lever sensor rate, Hz.
    pub force_rate_hz: f64,
    /// Inverse-kinematics rate, Hz (an integer multiple of the marker rate).
    pub ik_rate_hz: f64,
    /// The pipeline.toml's optimizer budget: the paper's (GA 30 x 100 generations x 1 s, CMA-ES
    /// with the same budget, a 3-length tune sweep) or a quick one for tests.
    pub paper_budget: bool,
}

impl SampleOptions {
    /// The shipped sample: 5 subjects, 20 s trials.
    pub fn shipped() -> Self {
        SampleOptions {
            seed: 20261214,
            subjects: 5,
            duration_s: 20.0,
            marker_rate_hz: 120.0,
            force_rate_hz: 100.0,
            ik_rate_hz: 1200.0,
            paper_budget: true,
        }
    }
    /// For tests: 2 subjects, 4 s trials.
    pub fn small() -> Self {
        SampleOptions { subjects: 2, duration_s: 4.0, paper_budget: false, ..Self::shipped() }
    }
}

/// The lever sensor's zero offset (what it reads unloaded), N and N·m in the sensor frame:
/// added to every reading, and written to pipeline.toml's `[id]` section as the lab's tare
/// record (a real project takes it from an unloaded recording).
pub const LEVER_FORCE_OFFSET_N: [f64; 3] = [2.0, -1.5, 0.8];
pub const LEVER_MOMENT_OFFSET_NM: [f64; 3] = [0.05, -0.03, 0.02];
/// Marker clock = lever-sensor clock + this offset (s).
pub const SYNC_OFFSET_S: f64 = 0.25;
/// Sync pulse rises at this lever-sensor time (s).
pub const SYNC_FORCE_TIME_S: f64 = 1.0;
/// Target wheel speed, rad/s.
pub const WHEEL_SPEED_RAD_S: f64 = 2.0;
/// Lever angle at push onset / recovery onset, degrees.
pub const LEVER_MIN_DEG: f64 = -16.0;
pub const LEVER_MAX_DEG: f64 = 16.0;
/// Sensor origin below the handle on the lever axis, m (RLEVER sits there too).
pub const SENSOR_BELOW_HANDLE_M: f64 = 0.05;
/// The handle's grip axis is the lever's long axis turned this much forward (about the
/// pivot axis), degrees (−3°: 3° backward); keeps the wrist deviation inside its −25°..35°
/// range for the whole group.
pub const HANDLE_TILT_DEG: f64 = -3.0;
/// Shoulder elevation of the static posture, degrees.
pub const STATIC_ELEVATION_DEG: f64 = 3.0;

/// A subject drawn from the paper's group.
#[derive(Debug, Clone)]
pub struct SynthSubject {
    pub id: String,
    pub age_y: f64,
    pub height_m: f64,
    pub mass_kg: f64,
    pub handle_distance_m: f64,
}

fn unit_normal() -> Normal<f64> {
    Normal::new(0.0, 1.0).expect("unit normal")
}

fn draw_subject(rng: &mut ChaCha8Rng, i: usize) -> SynthSubject {
    let n = unit_normal();
    let a = 23.0 + 1.4 * n.sample(rng);
    let h = 1.710 + 0.067 * n.sample(rng);
    let m = 57.6 + 4.3 * n.sample(rng);
    let d = 0.375 + 0.023 * n.sample(rng);
    SynthSubject {
        id: format!("S{:02}", i + 1),
        age_y: (a * 10.0).round() / 10.0,
        height_m: (h * 1000.0).round() / 1000.0,
        mass_kg: (m * 10.0).round() / 10.0,
        handle_distance_m: (d * 1000.0).round() / 1000.0,
    }
}

/// Lever angle (rad) over time: per-cycle period and push fraction, half-cosine sweeps.
struct LeverProgram {
    /// (start time = push onset, period, push fraction) of each cycle.
    cycles: Vec<(f64, f64, f64)>,
    min: f64,
    max: f64,
}

/// Where in its cycle a time is.
struct Phase {
    /// Cycle phase 0..1.
    s: f64,
    /// Phase within the push or the recovery, 0..1.
    u: f64,
    push: bool,
    period: f64,
}

impl LeverProgram {
    fn new(rng: &mut ChaCha8Rng, duration: f64) -> Self {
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
    fn phase(&self, t: f64) -> Phase {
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
    fn angle(&self, t: f64) -> f64 {
        let ph = self.phase(t);
        let span = self.max - self.min;
        let c = 0.5 * (1.0 - (PI * ph.u).cos());
        if ph.push { self.min + span * c } else { self.max - span * c }
    }
}

/// Marker names of the 31-marker set, in file order (the model's 30 plus RLEVER).
pub fn marker_names() -> Vec<String> {
    let mut v: Vec<String> = arm_urdf::marker_set().into_iter().map(|(n, _)| n).collect();
    v.push("RLEVER".into());
    v
}

/// The load the hand applies to the handle (lever sensor frame: force N, and moment N·m
/// about the grip point), without noise.
fn hand_load(prog: &LeverProgram, t: f64, f_peak: f64) -> ([f64; 3], [f64; 3]) {
    let ph = prog.phase(t);
    let sn = (PI * ph.u).sin();
    if ph.push {
        let ft = f_peak * sn;
        ([-(0.15 * ft + 3.0), ft, 0.05 * f_peak * (2.0 * PI * ph.u).sin()], [0.2 * sn, 0.0, 0.5 * sn])
    } else {
        ([-3.0, -5.0 * sn, 0.0], [0.0; 3])
    }
}

/// The subject's generating model and the chair geometry.
struct Setup {
    params: ArmModelParams,
    model: Model,
    /// Right lever pivot (the left is its mirror), m.
    pivot_r: V3,
    lever_len: f64,
    /// |z| of the shoulder centres in the lab, m.
    shoulder_z: f64,
    f_res: f64,
}

/// Lever unit vectors in the lab: (x along the lever, y forward in the swing plane).
fn lever_axes(theta: f64) -> (V3, V3) {
    (V3::new(theta.sin(), theta.cos(), 0.0), V3::new(theta.cos(), -theta.sin(), 0.0))
}

fn mirror(v: V3) -> V3 {
    V3::new(v.x, v.y, -v.z)
}

fn build_setup(sub: &SynthSubject) -> Result<Setup, String> {
    let mut params = ArmModelParams::new(Sex::Male, sub.height_m, sub.mass_kg);
    seat_subject(&mut params);
    let sh = params.shoulder_r_m;
    let text = arm_urdf::arms_urdf(&params).map_err(|e| e.to_string())?;
    let mut model = urdf::load_str(&text, "synth.urdf").map_err(|e| e.to_string())?;
    let mtoml = arm_urdf::arms_markers_toml(&params, &MarkerOffsets::default()).map_err(|e| e.to_string())?;
    let specs = markers::parse_markers(mtoml.as_bytes(), "synth.markers.toml").map_err(|e| e.to_string())?;
    model.set_markers(&specs).map_err(|e| e.to_string())?;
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
struct Arm {
    joints: [usize; 7],
    grip: usize,
    elbow: usize,
    side: f64,
}

fn arm(model: &Model, sfx: &str, side: f64) -> Result<Arm, String> {
    let mut joints = [0; 7];
    for (k, j) in arm_urdf::ARM_JOINTS.iter().enumerate() {
        joints[k] = model.joint_index(&format!("{j}{sfx}")).ok_or_else(|| format!("no joint {j}{sfx}"))?;
    }
    let grip = model.frame_index(&format!("grip{sfx}")).ok_or("no grip frame")?;
    let elbow = model.frame_index(&format!("ulna{sfx}")).ok_or("no ulna frame")?;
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
    ) -> Result<(f64, usize), String> {
        let de = |e: dynamics::DynamicsError| format!("{e:?}");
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
            let dq = dls_step(&jm, &e, lambda2).ok_or("IK: singular normal equations")?;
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

/// Quantises to multiples of 2^-bits (exact binary fractions compress well).
fn quant(x: f64, bits: i32) -> f64 {
    let k = 2f64.powi(bits);
    (x * k).round() / k
}

fn round_to(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

/// The IK solution of a propulsion trial.
struct Motion {
    /// q at every IK frame, from t = -1/ik_rate to duration + 1/ik_rate.
    q: Vec<Vec<f64>>,
    max_residual_m: f64,
    min_shoulder_elv: f64,
    /// Newton iterations over all frames and arms.
    iterations: usize,
}

fn solve_motion(setup: &Setup, prog: &LeverProgram, opts: &SampleOptions, n_ik: usize) -> Result<Motion, String> {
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

fn io_err(p: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", p.display())
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), String> {
    crate::atomic::write_bytes(path, bytes).map_err(|e| io_err(path, e))
}

/// Marker positions (mm, noise, wobble, gaps) from model marker positions (m) per frame.
fn finish_markers(
    rng: &mut ChaCha8Rng,
    clean: &[Vec<V3>],
    names: &[String],
    rate: f64,
    gaps: bool,
) -> Vec<Vec<[f64; 3]>> {
    let noise = Normal::new(0.0, 0.5).expect("noise sd");
    let n = clean.len();
    // Per-marker wobble: amplitude (mm), frequency (Hz), phases.
    let wob: Vec<(f64, f64, [f64; 3])> = names
        .iter()
        .map(|nm| {
            let amp = if arm_urdf::is_cluster(nm) { rng.random_range(2.0..4.0) } else { 0.0 };
            let f = rng.random_range(2.0..4.0);
            (
                amp,
                f,
                [rng.random_range(0.0..2.0 * PI), rng.random_range(0.0..2.0 * PI), rng.random_range(0.0..2.0 * PI)],
            )
        })
        .collect();
    let mut m: Vec<Vec<[f64; 3]>> = vec![Vec::with_capacity(n); names.len()];
    for (i, frame) in clean.iter().enumerate() {
        let t = i as f64 / rate;
        for (k, p) in frame.iter().enumerate() {
            let (amp, f, ph) = wob[k];
            let v: [f64; 3] =
                std::array::from_fn(|c| p[c] * 1e3 + amp * (2.0 * PI * f * t + ph[c]).sin() + noise.sample(rng));
            m[k].push(v);
        }
    }
    if gaps {
        for mk in m.iter_mut() {
            let count = (n as f64 / rate / 3.0).round() as usize;
            for _ in 0..count {
                let len = rng.random_range(2..40usize);
                let s = rng.random_range(0..n.saturating_sub(len).max(1));
                for p in mk.iter_mut().skip(s).take(len) {
                    *p = [f64::NAN; 3];
                }
            }
        }
    }
    m
}

/// Model marker positions (m) at q, in `marker_names()` order without RLEVER.
fn body_markers(model: &Model, data: &mut Data, q: &[f64], idx: &[usize]) -> Result<Vec<V3>, String> {
    dynamics::kinematics::frames_forward_kinematics(model, data, q).map_err(|e| format!("{e:?}"))?;
    Ok(idx.iter().map(|&i| data.marker_world[i]).collect())
}

fn rlever(setup: &Setup, theta: f64) -> V3 {
    setup.pivot_r + lever_axes(theta).0 * (setup.lever_len - SENSOR_BELOW_HANDLE_M) + V3::new(0.0, 0.0, 0.02)
}

/// Writes raw/<subject>/{static.c3d, static.truth.json, propulsion.c3d,
/// propulsion_lever.csv, propulsion.truth.parquet, propulsion.truth.json} and
/// pipeline.toml under `root`.
pub fn write_sample(root: &Path, opts: &SampleOptions) -> Result<(), String> {
    let ratio = opts.ik_rate_hz / opts.marker_rate_hz;
    if !(ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9) {
        return Err(format!(
            "ik_rate_hz {} must be a multiple of marker_rate_hz {}",
            opts.ik_rate_hz, opts.marker_rate_hz
        ));
    }
    let step = ratio.round() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut toml = toml_header(opts.seed);
    toml.push_str(&optimize_sections(opts.paper_budget));
    for i in 0..opts.subjects {
        let sub = draw_subject(&mut rng, i);
        let dir = root.join("raw").join(&sub.id);
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        let setup = build_setup(&sub)?;
        let prog = LeverProgram::new(&mut rng, opts.duration_s);
        write_subject(&mut rng, &dir, &sub, &setup, &prog, opts, step)?;
        toml.push_str(&format!(
            "\n[[subject]]\nid = \"{id}\"\nsex = \"male\"\nage_y = {a}\nheight_m = {h}\nmass_kg = {m}\nhandle_distance_m = {d}\n\n\
             \x20 [[subject.trial]]\n  name = \"static\"\n  kind = \"static\"\n  interface = \"lever\"\n  markers = \"raw/{id}/static.c3d\"\n\n\
             \x20 [[subject.trial]]\n  name = \"propulsion\"\n  kind = \"propulsion\"\n  interface = \"lever\"\n  markers = \"raw/{id}/propulsion.c3d\"\n  \
             forces = \"raw/{id}/propulsion_lever.csv\"\n  force_side = \"right\"\n  sync_event = \"sync\"\n",
            id = sub.id,
            a = sub.age_y,
            h = sub.height_m,
            m = sub.mass_kg,
            d = sub.handle_distance_m
        ));
    }
    let path = root.join("pipeline.toml");
    write_file(&path, toml.as_bytes())
}

/// The `[optimize]` and `[tune]` sections of the sample's pipeline.toml.
fn optimize_sections(paper: bool) -> String {
    let (horizon, replay, pop, gens, levers, tune_gens, min_cycles) =
        if paper { (1.0, 3.0, 30, 100, "[0.33, 0.38, 0.43]", 20, 2) } else { (0.4, 1.0, 8, 3, "[0.33, 0.43]", 2, 1) };
    format!(
        "\n[optimize]\n\
         # Controller search (the paper's section III.C; src/stages/optimize.rs, src/optim/): the GA with the\n\
         # paper's population and horizon, CMA-ES with the same number of evaluations for comparison.\n\
         algorithms = [\"ga\", \"cmaes\"]\n\
         seed = 1\n\
         horizon_s = {horizon:?}             # simulated time per evaluation\n\
         replay_s = {replay:?}              # the best parameters replayed for validation\n\n\
         [optimize.objective]\n\
         # I = W_J / D (the paper's (9)); completed push/recovery cycles required within the horizon.\n\
         # With 1, the 1 s optimum pushes, recovers, starts the next push and then stalls after the\n\
         # horizon; 2 gives a motion that keeps cycling in the replay.\n\
         min_cycles = {min_cycles}\n\n\
         [optimize.ga]\n\
         population = {pop}\n\
         generations = {gens}\n\n\
         [tune]\n\
         # Virtual wheelchair fitting (src/stages/tune.rs): re-optimise per lever length (m).\n\
         lever_length_m = {levers}\n\
         generations = {tune_gens}\n\n\
         [report]\n\
         # Figures, pages, OpenSim exports and the playback file (src/stages/report/); changing these\n\
         # reruns only the report.\n\
         png_scale = 3                # PNG pixels per SVG pixel (SVG: 1 px = 0.25 mm); 3 = about 300 dpi\n\
         curve_points = 101           # points of the time-normalised cycle curves (0-100 %)\n\
         band_sd = 1.0                # bands and whiskers: mean +- band_sd x SD\n\
         playback_hz = 25.0           # frames per second of derived/<subject>/playback.mcap; 0 = none\n\
         opensim_exports = true       # reports/<subject>/exports/*.mot (angles, deg) and *.sto (torques)\n"
    )
}

fn toml_header(seed: u64) -> String {
    format!(
        "# propel project: the generated sample (pipeline synth --seed {seed}; src/synth.rs).\n\
         # Paths are relative to this file. Units are SI (m, s, Hz, kg) unless a key says otherwise.\n\
         # Every key, its unit and default: src/config.rs.\n\n\
         [project]\nname = \"propel sample\"\nderived_dir = \"derived\"   # stage outputs\nreports_dir = \"reports\"\n\n\
         [ingest]\n\
         axes = \"auto\"              # source axes of marker files: auto (what the file says, else ISB), isb, z_up\n\
         smartwheel_rate_hz = 240.0   # SmartWheel files do not state their rate\n\n\
         [preprocess]\n\
         max_gap_s = 0.1              # longest gap filled by interpolation; longer gaps stay NaN\n\
         gap_fill = \"cubic\"         # cubic | linear | none\n\
         filter_order = 2             # Butterworth order per pass (applied forward and backward)\n\
         cutoff_method = \"fixed\"    # fixed | residual (Winter's residual analysis)\n\
         marker_cutoff_hz = 6.0       # -3 dB point of the zero-lag filter (two-pass corrected); 0 = none\n\
         force_cutoff_hz = 10.0\n\
         angle_cutoff_hz = 10.0\n\
         residual_fc_min_hz = 1.0     # search range of the residual analysis\n\
         residual_fc_max_hz = 20.0\n\
         resample_hz = 0.0            # common output rate; 0 = the trial's marker rate\n\n\
         [id]\n\
         # Tare record of the lever sensor (its reading unloaded, sensor frame), subtracted before\n\
         # the inverse dynamics.\n\
         sensor_force_offset_n = [{:?}, {:?}, {:?}]\n\
         sensor_moment_offset_nm = [{:?}, {:?}, {:?}]\n\n\
         [simulate.plant]\n\
         # pipeline simulate: the chair (src/sim/plant.rs has every key, its unit and source).\n\
         dt_s = 0.001                 # integration step (the paper's 0.05 s is its output interval)\n\
         gear_ratio = 1.0             # wheel rate / lever rate with a clutch engaged (paper constraint (2))\n\
         slope_deg = 6.0              # the paper's simulator resistance\n\
         rolling_coeff = 0.01\n\
         wheel_radius_m = 0.3\n",
        LEVER_FORCE_OFFSET_N[0],
        LEVER_FORCE_OFFSET_N[1],
        LEVER_FORCE_OFFSET_N[2],
        LEVER_MOMENT_OFFSET_NM[0],
        LEVER_MOMENT_OFFSET_NM[1],
        LEVER_MOMENT_OFFSET_NM[2]
    )
}

fn write_subject(
    rng: &mut ChaCha8Rng,
    dir: &Path,
    sub: &SynthSubject,
    setup: &Setup,
    prog: &LeverProgram,
    opts: &SampleOptions,
    step: usize,
) -> Result<(), String> {
    let model = &setup.model;
    let names = marker_names();
    let idx: Vec<usize> = names[..names.len() - 1]
        .iter()
        .map(|n| model.marker_index(n).ok_or_else(|| format!("model has no marker {n}")))
        .collect::<Result<_, _>>()?;
    let mut data = Data::new(model);
    let rate = opts.marker_rate_hz;

    // Static trial.
    let mut q_static = vec![0.0; model.nq()];
    for sfx in ["_r", "_l"] {
        let j = model.joint_index(&format!("shoulder_elv{sfx}")).ok_or("no shoulder_elv")?;
        q_static[j] = STATIC_ELEVATION_DEG.to_radians();
    }
    let n_static = (2.0 * rate).round() as usize;
    let mut frame = body_markers(model, &mut data, &q_static, &idx)?;
    frame.push(rlever(setup, 0.0));
    let clean = vec![frame; n_static];
    let pts = finish_markers(rng, &clean, &names, rate, false);
    let spec = C3dWriteSpec::new(names.clone(), rate, n_static);
    let path = dir.join("static.c3d");
    write_file(&path, &write_c3d(&spec, &pts, &[]).map_err(|e| io_err(&path, e))?)?;
    let p = &setup.params;
    let static_truth = json!({
        "generator": format!("propel synth seed {}", opts.seed),
        "subject": {"id": sub.id, "sex": "male", "age_y": sub.age_y, "height_m": sub.height_m,
                    "mass_kg": sub.mass_kg, "handle_distance_m": sub.handle_distance_m},
        "posture": {"q_rad": q_static, "joints": arm_urdf::joint_names(),
                    "note": "model reference posture, shoulder_elv = 3 deg"},
        "model": {"upper_arm_length_m": p.upper_arm().length_m, "forearm_length_m": p.forearm().length_m,
                  "hand_length_m": p.hand().length_m, "thorax_position_m": p.thorax_position_m,
                  "shoulder_r_m": p.shoulder_r_m, "shoulder_l_m": p.shoulder_l_m},
        "chair": {"lever_pivot_r_m": [setup.pivot_r.x, setup.pivot_r.y, setup.pivot_r.z],
                  "lever_pivot_l_m": [setup.pivot_r.x, setup.pivot_r.y, -setup.pivot_r.z],
                  "lever_length_m": setup.lever_len, "axle_height_m": AXLE_HEIGHT_M,
                  "wheel_radius_m": WHEEL_RADIUS_M},
    });
    let path = dir.join("static.truth.json");
    write_file(&path, format!("{:#}\n", static_truth).as_bytes())?;

    // Propulsion: IK at the high rate.
    let n = (opts.duration_s * rate).round() as usize;
    let n_ik = (n - 1) * step + 1;
    let motion = solve_motion(setup, prog, opts, n_ik)?;
    let h = 1.0 / opts.ik_rate_hz;
    let d = setup.lever_len;
    let span = prog.max - prog.min;
    let v = WHEEL_SPEED_RAD_S * WHEEL_RADIUS_M;
    let f_peak_of = |t: f64| {
        let e = setup.f_res * v * prog.phase(t).period;
        2.0 * e / (PI * d * span)
    };
    let arms = [arm(model, "_r", 1.0)?, arm(model, "_l", -1.0)?];
    let nq = model.nq();
    let mut clean = Vec::with_capacity(n);
    let mut q_out = vec![Vec::with_capacity(n); nq];
    let mut tau_out = vec![Vec::with_capacity(n); nq];
    let mut lever = Vec::with_capacity(n);
    let mut grip_f = [Vec::with_capacity(n), Vec::with_capacity(n)];
    for i in 0..n {
        let t = i as f64 / rate;
        let k = i * step + 1;
        let (qm, q0, qp) = (&motion.q[k - 1], &motion.q[k], &motion.q[k + 1]);
        let qd: Vec<f64> = (0..nq).map(|j| (qp[j] - qm[j]) / (2.0 * h)).collect();
        let qdd: Vec<f64> = (0..nq).map(|j| (qp[j] - 2.0 * q0[j] + qm[j]) / (h * h)).collect();
        let theta = prog.angle(t);
        let (lx, ly) = lever_axes(theta);
        let lz = V3::new(0.0, 0.0, -1.0);
        let (f, m) = hand_load(prog, t, f_peak_of(t));
        let fw = lx * f[0] + ly * f[1] + lz * f[2];
        let mw = lx * m[0] + ly * m[1] + lz * m[2];
        let mut wrenches = Vec::with_capacity(2);
        for a in &arms {
            let (fs, ms) = if a.side > 0.0 { (fw, mw) } else { (mirror(fw), V3::new(-mw.x, -mw.y, mw.z)) };
            wrenches.push(ExternalWrench::at_frame(a.grip, -fs, -ms));
            grip_f[if a.side > 0.0 { 0 } else { 1 }].push([quant(fs.x, 16), quant(fs.y, 16), quant(fs.z, 16)]);
        }
        let tau = dynamics::rnea::rnea(model, &mut data, q0, &qd, &qdd, &wrenches).map_err(|e| format!("{e:?}"))?;
        for j in 0..nq {
            q_out[j].push(quant(q0[j], 24));
            tau_out[j].push(quant(tau[j], 16));
        }
        lever.push(quant(theta, 24));
        let mut frame = body_markers(model, &mut data, q0, &idx)?;
        frame.push(rlever(setup, theta));
        clean.push(frame);
    }
    let pts = finish_markers(rng, &clean, &names, rate, true);
    let mut spec = C3dWriteSpec::new(names.clone(), rate, n);
    spec.events.push(C3dEvent {
        context: Some("General".into()),
        label: "sync".into(),
        time_s: SYNC_FORCE_TIME_S + SYNC_OFFSET_S,
    });
    let path = dir.join("propulsion.c3d");
    write_file(&path, &write_c3d(&spec, &pts, &[]).map_err(|e| io_err(&path, e))?)?;

    // Lever sensor (right lever), sensor clock.
    let fnoise = Normal::new(0.0, 0.5).expect("noise sd");
    let mnoise = Normal::new(0.0, 0.02).expect("noise sd");
    let (f_off, m_off) = (LEVER_FORCE_OFFSET_N, LEVER_MOMENT_OFFSET_NM);
    let mut lf = LeverForce { has_lever_angle: true, ..LeverForce::default() };
    let nf = ((opts.duration_s - SYNC_OFFSET_S) * opts.force_rate_hz).floor() as usize;
    for i in 0..nf {
        let tf = i as f64 / opts.force_rate_hz;
        let tm = tf + SYNC_OFFSET_S;
        let (f, m) = hand_load(prog, tm, f_peak_of(tm));
        // Moment about the sensor origin: the grip force acts SENSOR_BELOW_HANDLE_M along +x.
        let r = V3::new(SENSOR_BELOW_HANDLE_M, 0.0, 0.0);
        let ms = V3::from(m) + r.cross(&V3::from(f));
        lf.time.push(round_to(tf, 1e-6));
        lf.force.push([0, 1, 2].map(|c| round_to(f[c] + f_off[c] + fnoise.sample(rng), 0.01)));
        lf.moment.push([0, 1, 2].map(|c| round_to(ms[c] + m_off[c] + mnoise.sample(rng), 1e-4)));
        lf.lever_angle.push(round_to(prog.angle(tm), 1e-6));
        let sync = if (SYNC_FORCE_TIME_S..SYNC_FORCE_TIME_S + 0.2).contains(&tf) { 5.0 } else { 0.0 };
        lf.sync.get_or_insert_with(Vec::new).push(sync);
    }
    lf.meta.push(("sensor".into(), "Nitta IFS-67M25T50-140-ANA (simulated)".into()));
    lf.meta.push(("rate_hz".into(), format!("{}", opts.force_rate_hz)));
    lf.meta.push(("side".into(), "right".into()));
    lf.meta.push(("frame".into(), "lever sensor frame; origin on the lever axis 0.05 m below the handle".into()));
    lf.meta.push(("generator".into(), format!("propel synth seed {}", opts.seed)));
    let path = dir.join("propulsion_lever.csv");
    let mut buf = Vec::new();
    write_csv(&lf, &mut buf).map_err(|e| io_err(&path, e))?;
    write_file(&path, &buf)?;

    // Ground truth.
    let mut ts = TimeSeries::new("truth", rate, 0.0, n);
    let jn = arm_urdf::joint_names();
    for (j, name) in jn.iter().enumerate() {
        ts.push(Channel::scalar(format!("q.{name}"), ChannelKind::Angle, "rad", "rad", std::mem::take(&mut q_out[j])));
    }
    for (j, name) in jn.iter().enumerate() {
        ts.push(Channel::scalar(
            format!("tau.{name}"),
            ChannelKind::Moment,
            "N·m",
            "N·m",
            std::mem::take(&mut tau_out[j]),
        ));
    }
    ts.push(Channel::scalar("lever_angle", ChannelKind::Angle, "rad", "rad", lever));
    let [gr, gl] = grip_f;
    ts.push(Channel::point("grip_force_r", ChannelKind::Force, "N", "N", gr));
    ts.push(Channel::point("grip_force_l", ChannelKind::Force, "N", "N", gl));
    let end = n.saturating_sub(1) as f64 / rate;
    let mut cycles = Vec::new();
    for &(t0, p, f) in &prog.cycles {
        let tr = t0 + f * p;
        if (0.0..=end).contains(&t0) {
            ts.events.push(Event { name: "push_onset".into(), time_s: t0 });
        }
        if (0.0..=end).contains(&tr) {
            ts.events.push(Event { name: "recovery_onset".into(), time_s: tr });
        }
        if t0 >= 0.0 && t0 + p <= end {
            cycles.push(json!({"push_onset_s": t0, "recovery_onset_s": tr, "period_s": p, "push_fraction": f}));
        }
    }
    ts.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    ts.provenance.push(format!("propel synth seed {}: closed-chain IK at {} Hz, RNEA", opts.seed, opts.ik_rate_hz));
    let path = dir.join("propulsion.truth.parquet");
    crate::parquet_io::write_timeseries(&ts, &path).map_err(|e| io_err(&path, e))?;
    let mean = |key: &str| {
        let v: Vec<f64> = cycles.iter().filter_map(|c| c[key].as_f64()).collect();
        if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
    };
    let q_range: Vec<serde_json::Value> = jn
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let (lo, hi) =
                motion.q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), q| (l.min(q[j]), h.max(q[j])));
            json!({"joint": name, "min": lo.to_degrees(), "max": hi.to_degrees()})
        })
        .collect();
    // Work per push from the load model (numerical check of the power balance).
    let mut works = Vec::new();
    for &(t0, p, f) in prog.cycles.iter().filter(|c| c.0 >= 0.0 && c.0 + c.1 <= end) {
        let m = 2000;
        let dt = f * p / m as f64;
        let w: f64 = (0..m)
            .map(|k| {
                let t = t0 + (k as f64 + 0.5) * dt;
                let th_d = (prog.angle(t + 1e-6) - prog.angle(t - 1e-6)) / 2e-6;
                hand_load(prog, t, f_peak_of(t)).0[1] * d * th_d * dt
            })
            .sum();
        works.push(w);
    }
    let truth = json!({
        "generator": format!("propel synth seed {}", opts.seed),
        "subject": sub.id,
        "clock": "marker clock (s); the lever sensor clock = marker clock - 0.25 s",
        "cycles": cycles,
        "mean_period_s": mean("period_s"),
        "mean_push_percent": 100.0 * mean("push_fraction"),
        "lever_min_deg": LEVER_MIN_DEG, "lever_max_deg": LEVER_MAX_DEG,
        "load": {"chair_mass_kg": CHAIR_MASS_KG, "total_mass_kg": sub.mass_kg + CHAIR_MASS_KG,
                 "slope_deg": SLOPE_DEG, "rolling_coefficient": ROLLING_COEFF, "wheel_radius_m": WHEEL_RADIUS_M,
                 "wheel_speed_rad_s": WHEEL_SPEED_RAD_S, "resistance_n": setup.f_res,
                 "power_w": setup.f_res * v,
                 "work_per_push_j": works, "peak_tangential_force_first_cycle_n": f_peak_of(0.0)},
        "ik": {"rate_hz": opts.ik_rate_hz, "max_grip_residual_m": motion.max_residual_m,
               "min_shoulder_elv_rad": motion.min_shoulder_elv,
               "iterations_per_solve": motion.iterations as f64 / (2.0 * motion.q.len() as f64),
               "q_range_deg": q_range},
    });
    let path = dir.join("propulsion.truth.json");
    write_file(&path, format!("{:#}\n", truth).as_bytes())
}
