//! [`StageError`]: why a stage failed. Domain errors are wrapped as they are (their `Display`
//! names the file, the frame or the key); the stage adds which trial or file it was working on.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// A config value the stage cannot use.
    #[error(transparent)]
    Setting(#[from] crate::settings::SettingError),
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Read(#[from] crate::readers::ReadError),
    #[error(transparent)]
    Parquet(#[from] crate::parquet_io::ParquetIoError),
    #[error(transparent)]
    Table(#[from] crate::tables::TableError),
    #[error(transparent)]
    Urdf(#[from] crate::model::urdf::UrdfError),
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::DynamicsError),
    #[error(transparent)]
    Preprocess(#[from] crate::preprocess::PreprocessError),
    #[error(transparent)]
    Ik(#[from] crate::ik::IkError),
    #[error(transparent)]
    Kinetics(#[from] crate::kinetics::KineticsError),
    #[error(transparent)]
    Cycles(#[from] crate::cycles::CyclesError),
    #[error(transparent)]
    Validation(#[from] crate::validation::ValidationError),
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    #[error(transparent)]
    Anthro(#[from] crate::anthro::AnthroError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Calibration(#[from] crate::calibration::CalibrationError),
    #[error(transparent)]
    Optim(#[from] crate::optim::OptimError),
    #[error("no subject {subject:?} in {}", .config.display())]
    NoSubject { subject: String, config: PathBuf },
    /// A file an earlier step should have written.
    #[error("{} does not exist: {hint}", .path.display())]
    Missing { path: PathBuf, hint: String },
    /// JSON or TOML that could not be encoded or decoded.
    #[error("{}: {message}", path.display())]
    Encode { path: PathBuf, message: String },
    /// An input file that exists but lacks what the stage needs (a column, a channel, a row).
    #[error("{}: {message}", path.display())]
    Content { path: PathBuf, message: String },
    /// The stage read a file its plan did not declare (a bug in the stage: its fingerprint would
    /// not cover that file).
    #[error("{} is not a declared input of this stage", .0.display())]
    Undeclared(PathBuf),
    /// Something went wrong in one trial.
    #[error("trial {trial}: {source}")]
    Trial { trial: String, source: Box<StageError> },
}

impl StageError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> StageError {
        StageError::Io { path: path.to_path_buf(), source }
    }

    /// An input file without what the stage needs.
    pub fn content(path: &Path, message: impl Into<String>) -> StageError {
        StageError::Content { path: path.to_path_buf(), message: message.into() }
    }

    /// A JSON/TOML encoding or decoding failure for `path`.
    pub fn encode(path: &Path, e: impl std::fmt::Display) -> StageError {
        StageError::Encode { path: path.to_path_buf(), message: e.to_string() }
    }

    /// This error inside trial `trial`.
    pub fn in_trial(self, trial: &str) -> StageError {
        StageError::Trial { trial: trial.to_string(), source: Box::new(self) }
    }
}

/// `.in_trial(name)` on results.
pub trait TrialContext<T> {
    fn in_trial(self, trial: &str) -> Result<T, StageError>;
}

impl<T, E: Into<StageError>> TrialContext<T> for Result<T, E> {
    fn in_trial(self, trial: &str) -> Result<T, StageError> {
        self.map_err(|e| e.into().in_trial(trial))
    }
}
