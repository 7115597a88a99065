//! [`IkError`]: what can go wrong fitting a recording, or running `pipeline ik` on a file.

use crate::dynamics::DynamicsError;
use std::path::PathBuf;

/// What can go wrong fitting a recording.
#[derive(Debug, thiserror::Error)]
pub enum IkError {
    #[error("frame {frame}: {source}")]
    Frame { frame: usize, source: DynamicsError },
    #[error("thorax frame: no 3-D marker channel named {name:?} in stream {stream:?}")]
    NoThoraxMarker { name: String, stream: String },
    #[error("thorax frame: channel {0:?} is not 3-D")]
    ThoraxNot3d(String),
    #[error("ik.marker_weights: the model has no marker {0}")]
    UnknownWeightedMarker(String),
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Urdf(#[from] crate::model::urdf::UrdfError),
    #[error(transparent)]
    Read(#[from] crate::readers::ReadError),
    #[error("{}: {source}", path.display())]
    Markers { path: PathBuf, source: crate::model::ModelError },
    #[error("{}: {source} (give --markers)", path.display())]
    NoMarkerFile { path: PathBuf, source: std::io::Error },
    #[error("{}: the output must end in .mot or .csv", .0.display())]
    OutputKind(PathBuf),
    #[error("{}: no marker stream", .0.display())]
    NoMarkerStream(PathBuf),
    #[error("{}: none of the model's {markers} markers is in the recording (names differ? use --map MODEL=LABEL)", path.display())]
    NoMarkerMatched { path: PathBuf, markers: usize },
    /// An error while working on the file `path`.
    #[error("{}: {source}", path.display())]
    In { path: PathBuf, source: Box<IkError> },
}

impl IkError {
    /// This error while working on `path`.
    pub fn in_file(self, path: &std::path::Path) -> IkError {
        IkError::In { path: path.to_path_buf(), source: Box::new(self) }
    }
}
