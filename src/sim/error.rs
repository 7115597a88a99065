//! [`SimError`]: why a simulation cannot be set up or did not finish. Variants carry the facts
//! (the field, joint, frame or oscillator concerned, the value, the time of a divergence); the
//! errors of lower layers (URDF, dynamics, the arm model, a config value) are wrapped as their
//! sources. Phase names in messages are `push` / `recovery` (the [`super::controller`] keys).

use crate::anthro::AnthroError;
use crate::dynamics::DynamicsError;
use crate::model::urdf::UrdfError;
use crate::settings::SettingError;

/// An error of the simulator ([`super::plant`], [`super::controller`], [`super::matsuoka`],
/// [`super::run`], [`super::chair`]).
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value out of range (e.g. a [`super::plant::PlantParams`] field: key
    /// `plant.<field>`).
    #[error(transparent)]
    Setting(#[from] SettingError),
    /// The arm model cannot be built.
    #[error(transparent)]
    Anthro(#[from] AnthroError),
    /// The model file cannot be loaded.
    #[error(transparent)]
    Urdf(#[from] UrdfError),
    /// The model cannot be rebuilt (`during`: what was being done).
    #[error("{during}: {source}")]
    Model { during: &'static str, source: crate::model::ModelError },
    /// A dynamics algorithm refused its arguments (`during`: what was being computed).
    #[error("{during}: {source}")]
    Dynamics { during: &'static str, source: DynamicsError },

    // --- oscillators and controller ---
    /// An oscillator parameter outside its domain.
    #[error("oscillator parameter {field} = {value}: expected {expected}")]
    Oscillator { field: &'static str, value: f64, expected: &'static str },
    /// Oscillator `index` of a bank is invalid.
    #[error("oscillator {index}: {source}")]
    BankOscillator { index: usize, source: Box<SimError> },
    /// An oscillator bank built with unequal numbers of parameter sets and states.
    #[error("oscillator bank: {params} parameter sets but {states} initial states; expected equal counts")]
    BankLength { params: usize, states: usize },
    /// An oscillator index past the end of the bank.
    #[error("oscillator index {index} out of range; the bank has {len} oscillators")]
    OscillatorIndex { index: usize, len: usize },
    /// A phase's oscillator `index` is invalid (`phase`: `push` or `recovery`).
    #[error("{phase}.oscillators[{index}]: {source}")]
    PhaseOscillator { phase: &'static str, index: usize, source: Box<SimError> },
    /// A phase's per-joint list (`oscillators`, `k`, `c`, `p`) of the wrong length.
    #[error("{phase}.{field} has {len} entries, the model has {joints} joints")]
    PhaseLength { phase: &'static str, field: &'static str, len: usize, joints: usize },
    /// A phase's feedback coefficient that is not finite.
    #[error("{phase}.{field}[{index}] = {value} must be finite")]
    PhaseValue { phase: &'static str, field: &'static str, index: usize, value: f64 },
    /// `gain` or `limits` of the wrong length.
    #[error("gain has {gain} and limits {limits} entries, the model has {joints} joints")]
    ControllerLength { gain: usize, limits: usize, joints: usize },
    /// Torque limits of joint `index` (N·m) not finite or min > max.
    #[error("limits[{index}] = {limits:?} must be finite with min <= max")]
    TorqueLimits { index: usize, limits: [f64; 2] },
    /// A gain that is not finite.
    #[error("gain[{index}] = {value} must be finite")]
    Gain { index: usize, value: f64 },
    /// Lever-angle switch thresholds (rad) not finite or not ordered.
    #[error("switch: push_at_rad = {push_at_rad} must be below recovery_at_rad = {recovery_at_rad} (both finite)")]
    SwitchOrder { push_at_rad: f64, recovery_at_rad: f64 },
    /// A clutch switch threshold (rad) that is not finite.
    #[error("switch: push_at_rad = {push_at_rad} must be finite")]
    SwitchAngle { push_at_rad: f64 },

    // --- plant ---
    /// A frame the plant needs is not in the model.
    #[error("plant: the model has no frame '{frame}'")]
    MissingFrame { frame: String },
    /// A grip frame that does not move with a joint.
    #[error("plant: grip frame '{frame}' is fixed to the world")]
    FixedGripFrame { frame: String },
    /// A joint the chair placement needs is not in the model.
    #[error("the model has no joint {joint}")]
    MissingJoint { joint: &'static str },
    /// A start-posture guess of the wrong length.
    #[error("plant: q_guess has {got} entries, the model needs {expected}")]
    GuessLength { got: usize, expected: usize },
    /// Non-finite lever angles or start-posture guess.
    #[error("plant: lever angles and q_guess must be finite")]
    NonFiniteStart,
    /// The grip Jacobian of `frame` is singular during the start-posture IK.
    #[error("plant: singular grip Jacobian for '{frame}'")]
    SingularGrip { frame: String },
    /// The grips cannot reach the handles (residuals in m, right and left).
    #[error(
        "plant: the grips cannot reach the handles at lever angles {lever_angles:?} rad \
         (residuals {:.3e} m, {:.3e} m)",
        .residuals[0],
        .residuals[1]
    )]
    Unreachable { lever_angles: [f64; 2], residuals: [f64; 2] },
    /// Plant parameters cannot be turned into a TOML table (to apply overrides).
    #[error("plant parameters: {0}")]
    PlantTable(#[from] toml::ser::Error),
    /// An override table of plant parameters that does not parse (`origin`: its file and table).
    #[error("{origin}: {source}")]
    PlantOverride { origin: String, source: toml::de::Error },

    // --- simulation ---
    /// The simulation left the valid state space at time `t_s` (s): a non-finite state, a hand
    /// off its handle or a joint far past its limit ([`super::run::DivergenceCause`]).
    #[error("simulation diverged at t = {t_s:.3} s: {cause}")]
    Diverged { t_s: f64, cause: super::run::DivergenceCause },

    // --- presets ---
    /// A controller preset name that does not exist.
    #[error("unknown controller preset {preset:?} (hand_tuned)")]
    UnknownPreset { preset: String },
}
