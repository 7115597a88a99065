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
//! [`seat_subject`](crate::sim::chair::seat_subject)), so the sample and the simulations share one geometry:
//!
//! * The lever pivot (the lever module's axle) is at (0, [`AXLE_HEIGHT_M`](crate::sim::chair::AXLE_HEIGHT_M), ±z) with the
//!   drive-wheel axle at the same height (wheel radius [`WHEEL_RADIUS_M`](crate::sim::chair::WHEEL_RADIUS_M) = 0.3 m); the two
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
//! # Lever motion and the wheel it drives
//!
//! Cycles of 0.9 s (2 % SD) with the push taking 47.4 % (1 % SD, absolute) of each cycle
//! ([`NOMINAL_PERIOD_S`], [`NOMINAL_PUSH_FRACTION`]); the push sweeps from [`LEVER_MIN_DEG`] =
//! −16° (push onset, the lever at its rearmost) to [`LEVER_MAX_DEG`] = +16° (recovery onset) and
//! the recovery back by a half cosine. The sweep stays ±16°: the interim generator's
//! −15°..+35° is out of reach of the arm with the thorax fixed, and a wider sweep drives the
//! wrist deviation, which follows the lever with the hand fixed to it, past its −25°..35°
//! limits. What makes the stroke fit the chair is the gear ratio.
//!
//! **Why not 1:1.** Each lever drives the wheel through a one-way clutch (the simulator's,
//! [`crate::sim::clutch`]): ω_W − G θ̇ ≥ 0 always, with equality while it is engaged; the two
//! levers move together. A ±16° half-cosine push in 0.427 s peaks at θ̇ = 2.06 rad/s, so at
//! G = 1 a wheel at 2 rad/s is reached only around mid-push. And on a 6° slope the free wheel
//! does not hold its speed: it coasts down at α = F_res r / M_eq ≈ 3.6 rad/s²
//! (M_eq = m r² + I_W, [`crate::sim::chair::WHEEL_INERTIA_KGM2`]), losing ≈ 2.2 rad/s in the
//! ≈ 0.6 s per cycle that no lever drives it. A consistent stroke therefore has the wheel speed
//! rise while the clutch is engaged and fall while it is free, about a mean of 2 rad/s.
//!
//! **The stroke.** The sample's chair has G = [`SAMPLE_GEAR_RATIO`](crate::sim::chair::SAMPLE_GEAR_RATIO) = 1.36 (written to the
//! generated pipeline.toml's `[simulate.plant] gear_ratio` and to the truth). With u the push
//! phase (0 at the push onset, 1 at the recovery onset) each push has three parts:
//!
//! 1. u = 0 .. [`ENGAGE_FROM_U`] = 0.10, free: the lever speeds up from rest (a cubic in t,
//!    starting with the recovery's final acceleration) and meets the coasting wheel at
//!    u = 0.10 with the wheel's rate and deceleration (G θ̇ = ω_lo, G θ̈ = −α), so the clutch
//!    engages without impact and at zero torque.
//! 2. u = 0.10 .. [`ENGAGE_TO_U`] = 0.80, engaged: the lever turns with the wheel,
//!    θ̇ = ω_W / G, and the wheel's acceleration is ω̇_W = −α + κ sin πx + λ sin 2πx
//!    (x = 0..1 over the stretch), i.e. the clutches pass the torque
//!    τ_W = M_eq (κ sin πx + λ sin 2πx) / 2 each (zero at both ends).
//! 3. u = 0.80 .. 1, free: the lever slows to rest faster than the wheel coasts (a cubic from
//!    G θ̈ = −α to the recovery's initial acceleration), so the clutch lets go at u = 0.80.
//!
//! The lever angle is C² throughout (closed forms in each part). The steady stroke (the
//! nominal cycle repeated, λ = 0) has κ = π α T / (2 T_e) (the engaged stretch T_e makes up the
//! coasting of the whole period T) and the wheel rate at engagement ω_lo from the ±16° sweep;
//! with G = 1.36 it is ω_lo ≈ 0.92 rad/s, the wheel peaks at ≈ 3.08 rad/s at release and its
//! mean over the cycle is 2.00 rad/s, the target [`WHEEL_SPEED_RAD_S`]. Each drawn cycle keeps
//! the steady engagement: its κ makes the release rate what the coasting until the next
//! engagement (at u = 0.10 of the next cycle's push) takes back down to ω_lo, and its λ makes
//! the push sweep exactly 32°. The cycles' scatter moves each cycle's mean wheel rate by a few
//! per cent (the shipped sample: 1.99-2.01 rad/s per subject over the trial). The truth has
//! the wheel rate (`wheel_rate`), the engagement and release times (events `clutch_engage`,
//! `clutch_release`) and per cycle the rates, energies and engaged push phase.
//!
//! # Hand load (power balance)
//!
//! The hand moves the lever along the prescribed angle, so the tangential handle force (lever
//! sensor +y) F_t and the hand's moment about the pivot axis M_z (lever frame +z) follow from the
//! lever's equation of motion (the simulator's lever, [`crate::sim::plant`]: uniform rod of
//! [`LEVER_MASS_KG`](crate::sim::chair::LEVER_MASS_KG), inertia I_L, centre of mass c):
//! **d F_t + M_z = I_L θ̈ − m_L c g sin θ + G τ_W**, with τ_W = 0 while the clutch is free. So
//! the hand does work on the wheel only while the clutch is engaged; while free it only
//! accelerates and holds the lever (a few N: ramp-up and ramp-down of the push, and in the
//! recovery, where it pulls the free lever back and brakes it at the rearmost angle).
//! Energy: per cycle the two clutches deliver ∫ 2 τ_W ω_W dt = ΔKE_wheel + F_res r ∫ ω_W dt,
//! F_res = (m_user + m_chair) g (sin 6° + C_rr cos 6°) (m_chair = [`CHAIR_MASS_KG`](crate::sim::chair::CHAIR_MASS_KG) = 15 kg,
//! C_rr = [`ROLLING_COEFF`](crate::sim::chair::ROLLING_COEFF) = 0.01, g = 9.81, r = 0.3 m); over a steady cycle ΔKE = 0 and
//! ∫ ω_W dt = 2 rad/s · T, so they deliver **E = F_res r · 2 rad/s · T** (≈ 44 J per 0.9 s for the
//! group mean; each hand E / 2, plus its lever's small change of kinetic and potential energy).
//! The drawn cycles scatter about it by a few per cent, the trial total within 1 %. The
//! engaged force is a single hump peaking near 200 N (196-235 N over the shipped subjects).
//! Besides: a radial force F_x = −(0.15 max(F_t, 0) + 3 N) in the push (the hand presses
//! towards the pivot; 3 N of arm weight), −3 N in the recovery; a small lateral
//! F_z = 0.05 max(F_t, 0) sin(2π u) in the push; hand moments about the grip point
//! (0.2 sin πx, 0, 0.5 sin πx) N·m in the lever frame while engaged (x as above; the +z part
//! is the M_z above), none while free. The left lever carries the mirror image of the right's
//! load.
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
//!   frame; gravity (0, −9.81, 0)), `lever_angle` (rad), `grip_force_r`/`_l` (N, world) and
//!   `grip_moment_r`/`_l` (N·m about the grip point, world): the load the hand applies to the
//!   handle, minus the wrench the RNEA applies to the hand; `wheel_rate` (rad/s); events `push_onset`,
//!   `clutch_engage`, `clutch_release`, `recovery_onset`. Values
//!   are quantised to 2⁻²⁴ rad and 2⁻¹⁶ N·m / N so that Zstd keeps raw/ small.
//! * `propulsion.truth.json`: cycles (push onset, recovery onset, period, push fraction, the
//!   clutch's engaged interval and push phases, the wheel rates at engagement and release and
//!   the cycle's mean, the clutch energy, the hand's work while engaged, the resistance energy
//!   over the cycle and at 2 rad/s), their means, the chair (gear ratio, coasting deceleration,
//!   wheel and lever inertias), the load model numbers, IK residuals; `static.truth.json`: the static
//!   posture and the generating model's segment lengths and geometry.

mod load;
mod motion;
mod writer;

use crate::anthro::arm_urdf;
use motion::{LeverProgram, build_setup};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::path::{Path, PathBuf};
use writer::{optimize_sections, toml_header, write_file, write_subject};

/// What can go wrong generating the sample.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("ik_rate_hz {ik_rate_hz} must be a multiple of marker_rate_hz {marker_rate_hz}")]
    Rates { ik_rate_hz: f64, marker_rate_hz: f64 },
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {source}", path.display())]
    C3d { path: PathBuf, source: crate::readers::c3d::C3dWriteError },
    #[error(transparent)]
    Parquet(#[from] crate::parquet_io::ParquetIoError),
    #[error(transparent)]
    Anthro(#[from] crate::anthro::AnthroError),
    #[error(transparent)]
    Urdf(#[from] crate::model::urdf::UrdfError),
    #[error(transparent)]
    Markers(#[from] crate::readers::ReadError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error("{during}: {source}")]
    Dynamics { during: &'static str, source: crate::dynamics::DynamicsError },
    /// A joint, frame or marker the generator needs is not in the generating model.
    #[error("the generating model has no {0}")]
    Missing(String),
    #[error("closed-chain IK: singular normal equations")]
    Singular,
    /// A drawn cycle cannot be shaped for the chair (clutch torque would turn negative).
    #[error(
        "lever stroke of the cycle at {t0:.3} s: kappa {kappa:.3} rad/s², lambda {lambda:.3} rad/s², \
         wheel rate at engagement {w_lo:.3} rad/s (need kappa > 0, |lambda| <= kappa / 2, rate > 0)"
    )]
    Stroke { t0: f64, kappa: f64, lambda: f64, w_lo: f64 },
}

pub(crate) type V3 = Vector3<f64>;
pub(crate) type M3 = Matrix3<f64>;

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
/// Target wheel speed (the mean over the cycle of the steady stroke), rad/s.
pub const WHEEL_SPEED_RAD_S: f64 = 2.0;
/// Nominal cycle period (s) and push fraction; each cycle draws 2 % (relative) and 1 point
/// (absolute) of normal scatter about them.
pub const NOMINAL_PERIOD_S: f64 = 0.9;
pub const NOMINAL_PUSH_FRACTION: f64 = 0.474;
/// The clutches are engaged from this push phase u (push onset u = 0, recovery onset u = 1)
/// to [`ENGAGE_TO_U`]: the lever turns with the wheel (G θ̇ = ω_W) in between.
pub const ENGAGE_FROM_U: f64 = 0.10;
pub const ENGAGE_TO_U: f64 = 0.80;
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

pub(crate) fn unit_normal() -> Normal<f64> {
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

/// The model the sample's motion, markers and truth torques of `sub` are generated on (seated
/// segment lengths and shoulders, the default marker placements, gravity (0, −9.81, 0)): for
/// checks of the truth by an independent implementation (e.g. OpenSim on its `.osim`).
pub fn generating_model(sub: &SynthSubject) -> Result<crate::model::Model, SynthError> {
    Ok(build_setup(sub)?.model)
}

/// Marker names of the 31-marker set, in file order (the model's 30 plus RLEVER).
pub fn marker_names() -> Vec<String> {
    let mut v: Vec<String> = arm_urdf::marker_set().into_iter().map(|(n, _)| n).collect();
    v.push("RLEVER".into());
    v
}

/// Writes raw/<subject>/{static.c3d, static.truth.json, propulsion.c3d,
/// propulsion_lever.csv, propulsion.truth.parquet, propulsion.truth.json} and
/// pipeline.toml under `root`.
pub fn write_sample(root: &Path, opts: &SampleOptions) -> Result<(), SynthError> {
    let ratio = opts.ik_rate_hz / opts.marker_rate_hz;
    if !(ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9) {
        return Err(SynthError::Rates { ik_rate_hz: opts.ik_rate_hz, marker_rate_hz: opts.marker_rate_hz });
    }
    let step = ratio.round() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut toml = toml_header(opts.seed);
    toml.push_str(&optimize_sections(opts.paper_budget));
    for i in 0..opts.subjects {
        let sub = draw_subject(&mut rng, i);
        let dir = root.join("raw").join(&sub.id);
        std::fs::create_dir_all(&dir).map_err(|source| SynthError::Io { path: dir.clone(), source })?;
        let setup = build_setup(&sub)?;
        let prog = LeverProgram::new(&mut rng, opts.duration_s, setup.drive)?;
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
