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
//! F_res = (m_user + m_chair) g (sin 6° + C_rr cos 6°), with m_chair = [`CHAIR_MASS_KG`](crate::sim::chair::CHAIR_MASS_KG) = 15 kg,
//! C_rr = [`ROLLING_COEFF`](crate::sim::chair::ROLLING_COEFF) = 0.01, g = 9.81; wheel-ground speed v = ω r (r = 0.3 m); energy per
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
