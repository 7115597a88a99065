//! [`CalibrationError`]: why a functional calibration cannot be made.

/// An error of [`super::functional()`].
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("functional calibration: no trial given")]
    NoTrials,
    /// A trial lacks landmarks the calibration needs (model names, with the label looked for).
    #[error("functional calibration: trial {trial}: no marker {}", .missing.join(", "))]
    MissingLandmarks { trial: String, missing: Vec<String> },
    /// Too few frames in which the markers needed for an estimate are all present.
    #[error("functional calibration: {what}: only {frames} frames with the markers it needs (at least {need})")]
    TooFewFrames { what: String, frames: usize, need: usize },
    #[error("functional calibration: trial {trial}: {source}")]
    Ik { trial: String, source: crate::ik::IkError },
    #[error("functional calibration: {0}")]
    Anthro(#[from] crate::anthro::AnthroError),
    #[error("functional calibration: {0}")]
    Model(#[from] crate::model::ModelError),
    #[error("functional calibration: {0}")]
    Read(#[from] crate::readers::ReadError),
    #[error("functional calibration: {0}")]
    Urdf(#[from] crate::model::urdf::UrdfError),
    #[error("functional calibration: {0}")]
    Dynamics(#[from] crate::dynamics::DynamicsError),
}
