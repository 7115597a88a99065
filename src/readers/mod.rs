//! Readers for the files labs produce. Every reader parses bytes (no I/O inside,
//! so fuzzing and mutation tests can feed it anything), returns a format-specific
//! raw structure, and converts it to a [`Recording`] in SI units and the ISB frame,
//! recording what it did. Malformed input gives a [`ReadError`] naming the file and
//! the location; no reader panics, hangs or allocates beyond a bound set by the
//! input size.

use std::fmt;

/// A reader error: which file, where in it, and what was expected.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub file: String,
    /// "byte 512", "line 7", "frame 120", "parameter POINT:RATE", or "" when not local.
    pub at: String,
    pub message: String,
}

impl ReadError {
    pub fn new(file: &str, at: impl Into<String>, message: impl Into<String>) -> Self {
        ReadError { file: file.to_string(), at: at.into(), message: message.into() }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.at.is_empty() {
            write!(f, "{}: {}", self.file, self.message)
        } else {
            write!(f, "{}: {}: {}", self.file, self.at, self.message)
        }
    }
}

impl std::error::Error for ReadError {}

pub mod c3d;
pub mod lever_force;
pub mod mot;
pub mod motive;
pub mod smartwheel;
pub mod trc;

use crate::series::{AxisMap, Recording};
use std::path::Path;

/// The file formats propel reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    C3d,
    Trc,
    /// OpenSim .mot or .sto
    Mot,
    MotiveCsv,
    SmartWheelCsv,
    LeverForceCsv,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::C3d => "C3D",
            Format::Trc => "TRC",
            Format::Mot => "OpenSim MOT/STO",
            Format::MotiveCsv => "OptiTrack Motive CSV",
            Format::SmartWheelCsv => "SmartWheel CSV",
            Format::LeverForceCsv => "lever force CSV",
        }
    }
}

/// Reader options that are not in the files themselves.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions {
    /// Source axes of marker files; None = what the file says, else assume ISB.
    pub axes: Option<AxisMap>,
    /// SmartWheel rate in Hz (default 240).
    pub smartwheel_rate_hz: Option<f64>,
}

/// Format from the extension, and for `.csv` from the first bytes: a Motive export
/// starts with "Format Version"; a lever-force file has `#` comment lines or a header
/// row naming `Fx[`; a SmartWheel export is rows of numbers.
pub fn detect(path: &Path, bytes: &[u8]) -> Option<Format> {
    let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
    match ext.as_str() {
        "c3d" => Some(Format::C3d),
        "trc" => Some(Format::Trc),
        "mot" | "sto" => Some(Format::Mot),
        "csv" | "txt" => {
            let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
            let head = String::from_utf8_lossy(&body[..body.len().min(4096)]);
            let first = head.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("");
            if first.starts_with("Format Version") {
                Some(Format::MotiveCsv)
            } else if first.starts_with('#') || first.contains("Fx[") || first.to_ascii_lowercase().starts_with("time")
            {
                Some(Format::LeverForceCsv)
            } else {
                Some(Format::SmartWheelCsv)
            }
        }
        _ => None,
    }
}

/// Reads `bytes` (named `file` in errors) as `format`.
pub fn read_bytes(bytes: &[u8], file: &str, format: Format, opts: &ReadOptions) -> Result<Recording, ReadError> {
    match format {
        Format::C3d => c3d::read(bytes, file, opts.axes),
        Format::Trc => trc::read(bytes, file, opts.axes),
        Format::Mot => mot::read(bytes, file),
        Format::MotiveCsv => motive::read(bytes, file, opts.axes),
        Format::SmartWheelCsv => smartwheel::read(bytes, file, opts.smartwheel_rate_hz),
        Format::LeverForceCsv => lever_force::read(bytes, file),
    }
}

/// Reads a file, detecting its format.
pub fn read_path(path: &Path, opts: &ReadOptions) -> Result<Recording, ReadError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ReadError::new(&file, "", format!("cannot read: {e}")))?;
    let format = detect(path, &bytes)
        .ok_or_else(|| ReadError::new(&file, "", "unknown file type (expected .c3d, .trc, .mot, .sto or .csv)"))?;
    read_bytes(&bytes, &file, format, opts)
}
