//! OpenSim / Motion Analysis TRC marker files (`PathFileType 4 (X/Y/Z)`).
//!
//! Layout: line 1 `PathFileType 4 (X/Y/Z) <name>`, line 2 the header keys, line 3
//! their values, line 4 `Frame# Time <name> <empty> <empty> <name> ...`, line 5 the
//! axis row `X1 Y1 Z1 X2 ...`, then (usually after one empty line) one row per
//! frame: frame number, time, and `x y z` per marker, tab-separated.
//!
//! Quirks handled:
//! * LF, CRLF or CR-only line ends, a UTF-8 byte-order mark, non-UTF-8 bytes
//!   (replaced by U+FFFD); header cells padded with spaces or trailing tabs;
//!   non-integer `DataRate`; a whitespace-separated file when line 2 has no tab.
//! * Marker names with spaces (trimmed, inner blanks kept) and a name row spaced
//!   differently from "name, empty, empty": the labels are the non-empty cells of
//!   line 4 after `Frame#` and `Time`, in order, and the data columns of marker
//!   `k` are always cells `2 + 3k .. 2 + 3k + 2` of a row (an axis row shifted by a
//!   cell does not move the data).
//! * Missing samples as empty cells, short rows, or `NaN` tokens in any letter
//!   case (also `nan(ind)`, `1.#QNAN`, `-1.#IND`). A marker sample is missing when
//!   any of its three cells is; cells that are not numbers (or are infinite) also
//!   make the sample missing and are counted and reported. A file in which every
//!   non-empty coordinate cell is unparseable is an error.
//! * More names than coordinate triplets (the fei-nta wheelchair files: header
//!   `NumMarkers 28`, 34 names, axis row `X1..Z28`, some rows carrying numbers for
//!   the 6 extra virtual markers). Policy: the number of markers is the number of
//!   triplets of the axis row when that row is a consistent `X1 Y1 Z1 .. Xn Yn Zn`
//!   sequence; otherwise the number of names. Names beyond the marker count are
//!   kept in [`Trc::extra_names`] ("names without coordinates") and numbers beyond
//!   the marker columns are ignored (rows counted in [`Trc::n_rows_extra_values`]).
//!   Triplets beyond the names are called `Marker<k>`, with a warning.
//! * An empty name row (line 4 has nothing after `Frame#` and `Time`): no
//!   markers and no labels (names are not invented), with a warning that gives
//!   header `NumMarkers` and the marker columns holding values; rows and times
//!   are still read.
//! * Header rows (lines 2 and 3) tokenised as OpenSim does: whitespace-separated,
//!   empty tokens skipped, so doubled tabs between values (OpenSim Moco) are read.
//!   Data rows stay positional (an empty cell is a missing coordinate).
//! * `OrigNumFrames`/`NumFrames`/`NumMarkers` that disagree with the data: the data
//!   win, the header values are reported as facts.
//! * A header shorter than 5 lines (BTK's `Truncated.trc`), a missing or
//!   non-positive `DataRate`, missing or unknown `Units`, and a `Frame#` cell that
//!   is not an integer are errors naming the line.
//!
//! Time policy (see [`to_recording`]): time is computed from the frame numbers and
//! the data rate, `t = (Frame# - 1) / DataRate`, because the `Time` column is often
//! rounded (fei-nta files print 3 decimals). The `Time` column is only checked: if
//! it is offset by a constant (e.g. `Frame# / DataRate`) the file's first time is
//! kept; if its spacing disagrees with `DataRate` (OpenSim's down-sampled
//! `std_walking2_markers.trc`: DataRate 250, rows 0.04 s apart) the rate is taken
//! from the median step of the `Time` column and rows are taken in file order.
//! Frame numbers that increase with gaps (span at most 2 x rows + 16) leave NaN
//! samples in the gaps; frame numbers that repeat or decrease are ignored (rows
//! in file order). Every decision is recorded in provenance and facts.
//!
//! Layout: `text` (lines and cells, shared with the MOT reader), `parser` (the
//! header lines and data rows -> [`Trc`]), `time` ([`time_base`]) and `recording`
//! ([`to_recording`]); this file holds [`Trc`], [`read`] and the re-exports.

mod parser;
mod recording;
mod text;
mod time;

#[cfg(test)]
mod tests;

pub use parser::parse;
pub use recording::to_recording;
pub(crate) use recording::unique_names;
pub(crate) use text::{Tok, classify, split_lines};
pub use time::{TimeBase, time_base};

use crate::readers::ReadError;
use crate::series::{AxisMap, Recording};

/// A TRC file as stored, values in the file's units (see [`Trc::units`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Trc {
    /// Cells of line 1 (`PathFileType`, `4`, `(X/Y/Z)`, file name, ...), untrimmed.
    pub path_file_type: Vec<String>,
    /// Header keys of line 2 with the values of line 3, trimmed, in file order,
    /// paired as OpenSim does (non-empty tokens in order; by position when the two
    /// rows have different token counts, then empty keys are skipped and a key
    /// without a value gets "").
    pub header: Vec<(String, String)>,
    /// `DataRate` in Hz.
    pub data_rate: f64,
    /// `CameraRate` in Hz, when present and numeric.
    pub camera_rate: Option<f64>,
    /// `NumFrames` of the header, when present and an integer.
    pub num_frames_header: Option<usize>,
    /// `NumMarkers` of the header, when present and an integer.
    pub num_markers_header: Option<usize>,
    /// `Units` as written (e.g. "mm").
    pub units: String,
    /// Factor from [`Trc::units`] to metres (0.001 for mm).
    pub unit_scale: f64,
    /// Every name of line 4: the non-empty cells after `Frame#` and `Time`, trimmed.
    pub names: Vec<String>,
    /// Number of cells of line 4.
    pub label_row_fields: usize,
    /// Cells of the axis row (line 5), when the file has one.
    pub axis_row: Option<Vec<String>>,
    /// Number of `Xk Yk Zk` triplets when the axis row is a consistent sequence.
    pub axis_triplets: Option<usize>,
    /// One label per marker (`labels.len()` markers): the names in order,
    /// `Marker<k>` (1-based) where the name row has fewer names than the axis row
    /// has triplets (with a warning). Empty when line 4 names no marker.
    pub labels: Vec<String>,
    /// Names beyond the marker count ("names without coordinates").
    pub extra_names: Vec<String>,
    /// How the marker count was decided.
    pub marker_count_rule: String,
    /// `Frame#` of every data row (blank cells inferred as previous + 1).
    pub frames: Vec<i64>,
    /// 1-based line number of every data row.
    pub row_lines: Vec<usize>,
    /// `Time` column of every data row in s, NaN where blank or unparseable.
    pub times_file: Vec<f64>,
    /// `points[marker][row]`: x, y, z in the file's units and axes, all NaN when missing.
    pub points: Vec<Vec<[f64; 3]>>,
    /// Coordinate cells (of the marker columns) present but empty.
    pub n_blank_cells: usize,
    /// Coordinate cells absent because the row is short.
    pub n_absent_cells: usize,
    /// Coordinate cells holding a NaN token.
    pub n_nan_tokens: usize,
    /// Coordinate cells that are neither empty, NaN, nor a finite number.
    pub n_unparseable: usize,
    /// The first few unparseable cells as `line L cell C: 'token'`.
    pub unparseable_examples: Vec<String>,
    /// Marker samples (marker × row) that are missing.
    pub n_missing_samples: usize,
    /// Missing marker samples that had one or two of their cells numeric.
    pub n_partial_samples: usize,
    /// Rows that are short or carry values beyond the marker columns.
    pub n_ragged_rows: usize,
    /// Rows with fewer cells than `2 + 3 * markers`.
    pub n_short_rows: usize,
    /// Rows with non-empty cells beyond the marker columns.
    pub n_rows_extra_values: usize,
    /// Largest number of cells of a data row.
    pub max_fields_per_row: usize,
    /// Highest marker slot (1-based) with a non-empty coordinate cell in some row
    /// (may exceed the marker count).
    pub max_markers_present_in_rows: usize,
    /// Rows whose `Frame#` cell was empty (inferred).
    pub n_frames_inferred: usize,
    /// Empty lines skipped among the data rows.
    pub n_blank_lines: usize,
    /// "LF", "CRLF", "CR", "mixed" or "none".
    pub line_endings: String,
    /// Irregularities that were tolerated (no marker names, invented names), also
    /// in the recording's `warnings` fact and provenance.
    pub warnings: Vec<String>,
}

impl Trc {
    /// Number of markers (coordinate triplets per row).
    pub fn n_markers(&self) -> usize {
        self.labels.len()
    }
    /// Number of data rows.
    pub fn n_rows(&self) -> usize {
        self.frames.len()
    }
    /// First value of header key `key` (exact match first, then ASCII case-insensitive).
    pub fn header_value(&self, key: &str) -> Option<&str> {
        self.header
            .iter()
            .find(|(k, _)| k == key)
            .or_else(|| self.header.iter().find(|(k, _)| k.eq_ignore_ascii_case(key)))
            .map(|(_, v)| v.as_str())
    }
}

/// Parses a TRC file and converts it (see [`parse`] and [`to_recording`]):
/// markers in m, ISB frame, rate in Hz, times in s.
pub fn read(bytes: &[u8], file: &str, axes: Option<AxisMap>) -> Result<Recording, ReadError> {
    let trc = parse(bytes, file)?;
    Ok(to_recording(&trc, file, axes))
}
