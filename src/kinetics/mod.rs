//! Joint kinetics of recorded trials.
//!
//! * [`derivatives`]: joint velocities and accelerations from sampled joint angles (zero-lag
//!   Butterworth low-pass, then central differences, every run of finite samples on its own).
//! * [`lever_load`]: the lever sensor's force and moment (lever sensor frame, about the sensor
//!   origin) turned into the load the hand applies to the handle in world (ISB) axes, with the
//!   moment about the grip point; and its mirror image for the other hand.
//! * [`handrim_load`]: an instrumented wheel's (SmartWheel) hub load turned into the load the
//!   hand applies at its contact point on the rim, world axes (`[id.handrim]`).
//! * [`inverse_dynamics`]: joint torques of a trial by RNEA with those hand loads (`[id]`).
//! * [`energy_balance`]: per window, the work of an arm's joints, the change of the arm's
//!   mechanical energy, and the work done on a wheel (∫ Mz ω dt).
//! * [`envelopes`]: per-cycle torque ranges, their summary (the paper's Table 1) and the
//!   optimizer's joint-torque limits (`[envelopes]`).

pub mod derivatives;
pub mod energy_balance;
pub mod envelopes;
pub mod handrim_load;
pub mod inverse_dynamics;
pub mod lever_load;

pub use envelopes::EnvelopesConfig;
pub use inverse_dynamics::IdConfig;

use crate::types::Side;

/// What can go wrong computing joint kinetics.
#[derive(Debug, thiserror::Error)]
pub enum KineticsError {
    #[error("{what}: no channel {name}")]
    NoChannel { what: &'static str, name: String },
    #[error("{what}: channel {name} is not a {kind} channel of {len} samples")]
    WrongChannel { what: &'static str, name: String, kind: &'static str, len: usize },
    #[error("q.{joint}: {source}")]
    Derivative { joint: String, source: crate::signal::butterworth::FilterError },
    /// (samples, rate Hz, start s) of the loads and of the angles.
    #[error(
        "hand loads and joint angles are on different time bases ({} samples at {} Hz from {} s vs {} samples at {} Hz from {} s)",
        loads.0, loads.1, loads.2, angles.0, angles.1, angles.2
    )]
    TimeBases { loads: (usize, f64, f64), angles: (usize, f64, f64) },
    #[error("the trial has hand forces but no force_side, and the force file names no side")]
    NoForceSide,
    #[error("the model has no frame {0} on a moving arm (energy balance)")]
    NoArmFrame(String),
    #[error("handrim input: {what} has {len} entries for {frames} frames")]
    HandrimLength { what: &'static str, len: usize, frames: usize },
    #[error("the model has no frame {frame} to apply the {} hand's load at", side.name())]
    NoGripFrame { frame: String, side: Side },
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::DynamicsError),
    #[error(transparent)]
    Setting(#[from] crate::settings::SettingError),
    #[error(transparent)]
    Table(#[from] crate::tables::TableError),
    #[error("no column {0}")]
    NoColumn(&'static str),
    #[error("joint {0:?} is in no joint group (shoulder/elbow/wrist) of the fixed limits")]
    NoJointGroup(String),
    #[error("limits = \"envelopes\" needs an envelope summary (run the envelopes stage)")]
    NoEnvelope,
    #[error("joint {0:?} is not in the envelope table")]
    NotInEnvelope(String),
    #[error("joint {0:?}: the envelope gives no finite range")]
    NoFiniteRange(String),
}
