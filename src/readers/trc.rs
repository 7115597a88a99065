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
//!   sequence; otherwise the number of names; with no names, the larger of header
//!   `NumMarkers` and the highest marker slot holding a value. Names beyond the
//!   marker count are kept in [`Trc::extra_names`] ("names without coordinates")
//!   and numbers beyond the marker columns are ignored (rows counted in
//!   [`Trc::n_rows_extra_values`]). Markers without a name are called `Marker<k>`.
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

use std::borrow::Cow;
use std::collections::{HashMap, HashSet};

use crate::readers::ReadError;
use crate::series::{AxisMap, Channel, ChannelKind, ISB_FRAME, Recording, TimeSeries};

/// Cells allowed per input byte (plus a fixed slack) before a file is refused as
/// implausible: short rows make missing cells free in the text, so without a
/// bound a tiny file could ask for an enormous marker × row table.
const CELLS_PER_BYTE: usize = 16;
const CELL_SLACK: usize = 1 << 20;
/// How many unparseable cells are quoted in [`Trc::unparseable_examples`].
const MAX_EXAMPLES: usize = 10;

/// A TRC file as stored, values in the file's units (see [`Trc::units`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Trc {
    /// Cells of line 1 (`PathFileType`, `4`, `(X/Y/Z)`, file name, ...), untrimmed.
    pub path_file_type: Vec<String>,
    /// Header keys of line 2 with the values of line 3, trimmed, in file order
    /// (keys that are empty are skipped; a key without a value gets "").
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
    /// `Marker<k>` (1-based) where the name row has too few names.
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

/// Splits text into lines without their line ends. Returns the lines and the
/// line-end style ("LF", "CRLF", "CR", "mixed" or "none"). A UTF-8 BOM is
/// dropped; invalid UTF-8 is replaced. A final line end does not start a line.
pub(crate) fn split_lines(bytes: &[u8]) -> (Vec<Cow<'_, str>>, &'static str) {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let has_lf = bytes.contains(&b'\n');
    let sep = if has_lf { b'\n' } else { b'\r' };
    let mut lines = Vec::new();
    let (mut n_crlf, mut n_lf, mut n_cr) = (0usize, 0usize, 0usize);
    let mut pieces = bytes.split(|&b| b == sep).peekable();
    while let Some(piece) = pieces.next() {
        let last = pieces.peek().is_none();
        if last && piece.is_empty() {
            break;
        }
        let mut line = piece;
        if !last {
            if !has_lf {
                n_cr += 1;
            } else if let Some(stripped) = line.strip_suffix(b"\r") {
                n_crlf += 1;
                line = stripped;
            } else {
                n_lf += 1;
            }
        } else if let Some(stripped) = line.strip_suffix(b"\r") {
            line = stripped;
        }
        lines.push(String::from_utf8_lossy(line));
    }
    let style = match (n_lf > 0, n_crlf > 0, n_cr > 0) {
        (true, false, false) => "LF",
        (false, true, false) => "CRLF",
        (false, false, true) => "CR",
        (false, false, false) => "none",
        _ => "mixed",
    };
    (lines, style)
}

#[derive(Clone, Copy, PartialEq)]
enum Delim {
    Tab,
    Whitespace,
}

fn cells(line: &str, d: Delim) -> Vec<&str> {
    match d {
        Delim::Tab => line.split('\t').collect(),
        Delim::Whitespace => line.split_whitespace().collect(),
    }
}

/// One numeric cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Tok {
    Blank,
    Nan,
    Num(f64),
    Bad,
}

/// Classifies a cell: blank, a NaN token (any case; also `nan(...)`, `1.#QNAN`,
/// `1.#IND`), a finite number, or something else.
pub(crate) fn classify(cell: &str) -> Tok {
    let t = cell.trim();
    if t.is_empty() {
        return Tok::Blank;
    }
    // Rust's parser takes "nan"/"inf"/"infinity" in any case, with a sign.
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => return Tok::Num(v),
        Ok(v) if v.is_nan() => return Tok::Nan,
        Ok(_) => return Tok::Bad,
        Err(_) => {}
    }
    let unsigned = t.strip_prefix(['+', '-']).unwrap_or(t);
    let lower = unsigned.to_ascii_lowercase();
    if (lower.starts_with("nan(") && lower.ends_with(')'))
        || lower.contains(".#qnan")
        || lower.contains(".#ind")
        || lower.contains(".#snan")
    {
        Tok::Nan
    } else {
        Tok::Bad
    }
}

fn parse_frame(s: &str) -> Option<i64> {
    let t = s.trim();
    t.parse::<i64>().ok().or_else(|| {
        let v: f64 = t.parse().ok()?;
        (v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15).then_some(v as i64)
    })
}

fn is_axis_cell(c: &str) -> bool {
    let t = c.trim();
    let mut ch = t.chars();
    matches!(ch.next(), Some('X' | 'Y' | 'Z' | 'x' | 'y' | 'z'))
        && !ch.as_str().is_empty()
        && ch.as_str().bytes().all(|b| b.is_ascii_digit())
}

/// Number of triplets when the non-empty axis cells read `X1 Y1 Z1 .. Xn Yn Zn`.
fn axis_triplets(row: &[&str]) -> Option<usize> {
    let toks: Vec<&str> = row.iter().map(|c| c.trim()).filter(|c| !c.is_empty()).collect();
    if toks.is_empty() || !toks.len().is_multiple_of(3) {
        return None;
    }
    for (i, t) in toks.iter().enumerate() {
        let letter = ['X', 'Y', 'Z'][i % 3];
        let mut ch = t.chars();
        let first = ch.next()?.to_ascii_uppercase();
        let num: usize = ch.as_str().parse().ok()?;
        if first != letter || num != i / 3 + 1 {
            return None;
        }
    }
    Some(toks.len() / 3)
}

/// Factor from a TRC `Units` value to metres.
fn unit_scale(units: &str) -> Option<f64> {
    match units.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Some(1e-3),
        "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => Some(1e-2),
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        _ => None,
    }
}

/// Parses a TRC file. Coordinates stay in the file's units and axes (see
/// [`Trc::units`], [`Trc::unit_scale`]); times in s; rates in Hz.
///
/// Errors (with the line): fewer than 5 header lines, line 1 not starting with
/// `PathFileType`, no or non-positive `DataRate`, no `Units` or units other than
/// mm/cm/m, a non-integer `Frame#`, a table implausibly large for the input, or
/// no parseable coordinate at all where cells hold text.
pub fn parse(bytes: &[u8], file: &str) -> Result<Trc, ReadError> {
    let (lines, line_endings) = split_lines(bytes);
    if lines.len() < 5 {
        return Err(ReadError::new(
            file,
            format!("line {}", lines.len() + 1),
            format!(
                "unexpected end of file: a TRC header has 5 lines (PathFileType, keys, values, names, axes), \
                 this file has {}",
                lines.len()
            ),
        ));
    }
    let line = |i: usize| lines.get(i).map(|l| l.as_ref()).unwrap_or("");
    let first = line(0);
    if !first.trim_start().get(..12).is_some_and(|s| s.eq_ignore_ascii_case("PathFileType")) {
        let shown: String = first.chars().take(40).collect();
        return Err(ReadError::new(file, "line 1", format!("expected 'PathFileType' (TRC header), found {shown:?}")));
    }
    let delim = if line(1).contains('\t') { Delim::Tab } else { Delim::Whitespace };
    let path_file_type: Vec<String> = cells(first, delim).iter().map(|s| s.to_string()).collect();

    let keys = cells(line(1), delim);
    let values = cells(line(2), delim);
    let mut header = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        let k = k.trim();
        if k.is_empty() {
            continue;
        }
        let v = values.get(i).map(|v| v.trim()).unwrap_or("");
        header.push((k.to_string(), v.to_string()));
    }
    let find = |key: &str| header.iter().find(|(k, _)| k.eq_ignore_ascii_case(key)).map(|(_, v)| v.as_str());
    let rate_text = find("DataRate").ok_or_else(|| {
        ReadError::new(file, "line 2", "no DataRate key in the header (expected DataRate, CameraRate, NumFrames, ...)")
    })?;
    let data_rate = match rate_text.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => r,
        _ => {
            return Err(ReadError::new(file, "line 3", format!("DataRate {rate_text:?} is not a positive number")));
        }
    };
    let camera_rate = find("CameraRate").and_then(|v| v.parse::<f64>().ok()).filter(|v| v.is_finite());
    let num_frames_header = find("NumFrames").and_then(|v| v.parse::<usize>().ok());
    let num_markers_header = find("NumMarkers").and_then(|v| v.parse::<usize>().ok());
    let units = find("Units").ok_or_else(|| ReadError::new(file, "line 2", "no Units key in the header"))?.to_string();
    let unit_scale = unit_scale(&units)
        .ok_or_else(|| ReadError::new(file, "line 3", format!("Units {units:?} is not one of mm, cm, m")))?;

    let label_cells = cells(line(3), delim);
    let names: Vec<String> =
        label_cells.iter().skip(2).map(|c| c.trim()).filter(|c| !c.is_empty()).map(str::to_string).collect();

    let axis_cells = cells(line(4), delim);
    let (axis_row, data_start) = if axis_cells.iter().any(|c| is_axis_cell(c)) {
        (Some(axis_cells), 5)
    } else if line(4).trim().is_empty() {
        (None, 5)
    } else {
        (None, 4)
    };
    let axis_n = axis_row.as_deref().and_then(axis_triplets);

    // Data rows as cells, borrowed from the lines.
    let mut rows: Vec<(usize, Vec<&str>)> = Vec::new();
    let mut n_blank_lines = 0;
    for (i, l) in lines.iter().enumerate().skip(data_start) {
        if l.trim().is_empty() {
            n_blank_lines += 1;
            continue;
        }
        rows.push((i + 1, cells(l, delim)));
    }
    let mut max_fields_per_row = 0;
    let mut max_markers_present_in_rows = 0;
    for (_, rc) in &rows {
        max_fields_per_row = max_fields_per_row.max(rc.len());
        if let Some(last) = rc.iter().enumerate().skip(2).rev().find(|(_, c)| !c.trim().is_empty()) {
            max_markers_present_in_rows = max_markers_present_in_rows.max((last.0 - 2) / 3 + 1);
        }
    }

    let (n, marker_count_rule) = match (axis_n, names.len()) {
        (Some(t), _) => (t, format!("{t} coordinate triplets in the axis row (line 5)")),
        (None, k) if k > 0 => (
            k,
            if axis_row.is_some() {
                format!("{k} names (axis row is not a consistent X1 Y1 Z1 .. sequence)")
            } else {
                format!("{k} names (no axis row)")
            },
        ),
        (None, _) => {
            let h = num_markers_header.unwrap_or(0);
            let k = h.max(max_markers_present_in_rows);
            (
                k,
                format!(
                    "{k} = max(header NumMarkers {h}, highest marker slot with values {max_markers_present_in_rows}) (no names)"
                ),
            )
        }
    };
    let cells_needed = n.checked_mul(3).and_then(|c| c.checked_mul(rows.len()));
    let cell_bound = bytes.len().saturating_mul(CELLS_PER_BYTE).saturating_add(CELL_SLACK);
    if n > bytes.len() || cells_needed.is_none_or(|c| c > cell_bound) {
        return Err(ReadError::new(
            file,
            "line 5",
            format!("{n} markers x {} rows is implausibly large for a {}-byte file", rows.len(), bytes.len()),
        ));
    }

    let labels: Vec<String> =
        (0..n).map(|m| names.get(m).cloned().unwrap_or_else(|| format!("Marker{}", m + 1))).collect();
    let extra_names = names.get(n..).map(|s| s.to_vec()).unwrap_or_default();

    let mut points: Vec<Vec<[f64; 3]>> = (0..n).map(|_| Vec::with_capacity(rows.len())).collect();
    let mut frames = Vec::with_capacity(rows.len());
    let mut row_lines = Vec::with_capacity(rows.len());
    let mut times_file = Vec::with_capacity(rows.len());
    let (mut n_blank_cells, mut n_absent_cells, mut n_nan_tokens, mut n_unparseable) = (0, 0, 0, 0);
    let mut unparseable_examples = Vec::new();
    let (mut n_missing_samples, mut n_partial_samples, mut n_numeric) = (0, 0, 0usize);
    let (mut n_ragged_rows, mut n_short_rows, mut n_rows_extra_values, mut n_frames_inferred) = (0, 0, 0, 0);
    let width = 2 + 3 * n;
    for (line_no, rc) in &rows {
        let frame_cell = rc.first().copied().unwrap_or("");
        let frame = if frame_cell.trim().is_empty() {
            n_frames_inferred += 1;
            frames.last().map(|&p: &i64| p.saturating_add(1)).unwrap_or(1)
        } else {
            parse_frame(frame_cell).ok_or_else(|| {
                let shown: String = frame_cell.trim().chars().take(40).collect();
                ReadError::new(file, format!("line {line_no}"), format!("Frame# {shown:?} is not an integer"))
            })?
        };
        frames.push(frame);
        row_lines.push(*line_no);
        times_file.push(match rc.get(1).map(|c| classify(c)) {
            Some(Tok::Num(t)) => t,
            _ => f64::NAN,
        });
        for (m, track) in points.iter_mut().enumerate() {
            let mut xyz = [f64::NAN; 3];
            let mut numeric = 0;
            for (k, slot) in xyz.iter_mut().enumerate() {
                let col = 2 + 3 * m + k;
                match rc.get(col).map(|c| (c, classify(c))) {
                    None => n_absent_cells += 1,
                    Some((_, Tok::Blank)) => n_blank_cells += 1,
                    Some((_, Tok::Nan)) => n_nan_tokens += 1,
                    Some((_, Tok::Num(v))) => {
                        *slot = v;
                        numeric += 1;
                    }
                    Some((c, Tok::Bad)) => {
                        n_unparseable += 1;
                        if unparseable_examples.len() < MAX_EXAMPLES {
                            let shown: String = c.trim().chars().take(40).collect();
                            unparseable_examples.push(format!("line {line_no} cell {}: {shown:?}", col + 1));
                        }
                    }
                }
            }
            n_numeric += numeric;
            if numeric == 3 {
                track.push(xyz);
            } else {
                n_missing_samples += 1;
                if numeric > 0 {
                    n_partial_samples += 1;
                }
                track.push([f64::NAN; 3]);
            }
        }
        let short = rc.len() < width;
        let extra = rc.iter().skip(width).any(|c| !c.trim().is_empty());
        n_short_rows += usize::from(short);
        n_rows_extra_values += usize::from(extra);
        n_ragged_rows += usize::from(short || extra);
    }
    if n_unparseable > 0 && n_numeric == 0 {
        let at = unparseable_examples.first().cloned().unwrap_or_default();
        return Err(ReadError::new(
            file,
            at.split(" cell").next().unwrap_or("").to_string(),
            format!("no coordinate cell is a number ({n_unparseable} unparseable cells, first {at})"),
        ));
    }

    Ok(Trc {
        path_file_type,
        header,
        data_rate,
        camera_rate,
        num_frames_header,
        num_markers_header,
        units,
        unit_scale,
        names,
        label_row_fields: label_cells.len(),
        axis_row: axis_row.map(|r| r.iter().map(|c| c.to_string()).collect()),
        axis_triplets: axis_n,
        labels,
        extra_names,
        marker_count_rule,
        frames,
        row_lines,
        times_file,
        points,
        n_blank_cells,
        n_absent_cells,
        n_nan_tokens,
        n_unparseable,
        unparseable_examples,
        n_missing_samples,
        n_partial_samples,
        n_ragged_rows,
        n_short_rows,
        n_rows_extra_values,
        max_fields_per_row,
        max_markers_present_in_rows,
        n_frames_inferred,
        n_blank_lines,
        line_endings: line_endings.to_string(),
    })
}

/// The uniform time base chosen for a TRC file.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeBase {
    /// Sample rate in Hz.
    pub rate_hz: f64,
    /// Time of sample 0 in s.
    pub start_s: f64,
    /// Number of samples (rows, plus frames missing between them when filled).
    pub len: usize,
    /// Sample index of every data row.
    pub index: Vec<usize>,
    /// The decision, for provenance and facts.
    pub policy: String,
    /// What the frame numbers looked like.
    pub frames_note: String,
    /// Largest |Time column − grid time| in s (0 when there is no Time column).
    pub max_time_dev_s: f64,
}

/// Rounds a rate that is within 1e-9 (relative) of an integer.
fn tidy_rate(r: f64) -> f64 {
    let k = r.round();
    if k > 0.0 && (r - k).abs() <= 1e-9 * r { k } else { r }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// Chooses the time base of a TRC file: `(Frame# - 1) / DataRate` unless the `Time`
/// column contradicts `DataRate` (see the module docs). Rates in Hz, times in s.
pub fn time_base(trc: &Trc) -> TimeBase {
    let r = trc.data_rate;
    let n = trc.frames.len();
    let Some(&f0) = trc.frames.first() else {
        return TimeBase {
            rate_hz: r,
            start_s: 0.0,
            len: 0,
            index: Vec::new(),
            policy: format!("no data rows; rate = DataRate {r} Hz"),
            frames_note: "no data rows".into(),
            max_time_dev_s: 0.0,
        };
    };
    let f_last = trc.frames.last().copied().unwrap_or(f0);
    let mut consecutive = true;
    let mut increasing = true;
    for w in trc.frames.windows(2) {
        let d = i128::from(w[1]) - i128::from(w[0]);
        consecutive &= d == 1;
        increasing &= d >= 1;
    }
    let span = i128::from(f_last) - i128::from(f0) + 1;
    let row_order: Vec<usize> = (0..n).collect();
    let (index, len, frames_note) = if consecutive {
        (row_order.clone(), n, format!("Frame# {f0}..{f_last}, consecutive"))
    } else if increasing && span <= 2 * n as i128 + 16 {
        let idx = trc.frames.iter().map(|&f| (i128::from(f) - i128::from(f0)) as usize).collect();
        let span = span as usize;
        (idx, span, format!("Frame# {f0}..{f_last} with gaps: {} missing frames filled with NaN", span - n))
    } else {
        (
            row_order.clone(),
            n,
            format!("Frame# {f0}..{f_last} not consecutive and increasing; rows taken in file order"),
        )
    };
    let grid = |ix: usize| (f0 as f64 - 1.0 + ix as f64) / r;
    let mut offset: Option<f64> = None;
    let mut max_dev: f64 = 0.0;
    for (t, &ix) in trc.times_file.iter().zip(&index) {
        if !t.is_finite() {
            continue;
        }
        let dev = t - grid(ix);
        match offset {
            None => offset = Some(dev),
            Some(o) => max_dev = max_dev.max((dev - o).abs()),
        }
    }
    let half = 0.5 / r;
    if max_dev <= half + 1e-9 {
        let off = offset.unwrap_or(0.0);
        let (start_s, policy) = if off.abs() <= half {
            (grid(0), format!("t = (Frame# - 1) / DataRate ({r} Hz); the Time column agrees within {max_dev:.3e} s"))
        } else {
            (
                grid(0) + off,
                format!(
                    "rate = DataRate {r} Hz from the frame numbers; the Time column is offset by {off:.6} s from \
                     (Frame# - 1) / DataRate, so the file's first time {:.6} s is kept",
                    grid(0) + off
                ),
            )
        };
        return TimeBase { rate_hz: r, start_s, len, index, policy, frames_note, max_time_dev_s: max_dev };
    }
    // The Time column disagrees with DataRate: take the rate from its median step.
    let steps: Vec<f64> =
        trc.times_file.windows(2).map(|w| w[1] - w[0]).filter(|d| d.is_finite() && *d > 0.0).collect();
    let first_finite = trc.times_file.iter().enumerate().find(|(_, t)| t.is_finite());
    match (median(steps), first_finite) {
        (Some(dt), Some((i0, &t0))) => {
            let rate = tidy_rate(1.0 / dt);
            let start_s = t0 - i0 as f64 / rate;
            let dev = trc
                .times_file
                .iter()
                .enumerate()
                .filter(|(_, t)| t.is_finite())
                .map(|(i, t)| (t - (start_s + i as f64 / rate)).abs())
                .fold(0.0, f64::max);
            TimeBase {
                rate_hz: rate,
                start_s,
                len: n,
                index: row_order,
                policy: format!(
                    "the Time column disagrees with DataRate {r} Hz (off by up to {max_dev:.4} s); rate = 1 / median \
                     Time step = {rate} Hz, start = first Time {t0} s, rows in file order; largest deviation of \
                     the Time column from that grid {dev:.4} s"
                ),
                frames_note,
                max_time_dev_s: dev,
            }
        }
        _ => TimeBase {
            rate_hz: r,
            start_s: grid(0),
            len,
            index,
            policy: format!(
                "the Time column disagrees with DataRate {r} Hz but has no usable step; t = (Frame# - 1) / DataRate"
            ),
            frames_note,
            max_time_dev_s: max_dev,
        },
    }
}

/// Makes channel names unique by appending `_2`, `_3`, ... to repeats (linear
/// time: a set of names taken and the next suffix per name). Returns the names
/// and how many were renamed.
pub(crate) fn unique_names(names: &[String]) -> (Vec<String>, usize) {
    let mut taken: HashSet<String> = names.iter().cloned().collect();
    let mut seen: HashSet<&str> = HashSet::with_capacity(names.len());
    let mut next: HashMap<&str, usize> = HashMap::new();
    let mut out = Vec::with_capacity(names.len());
    let mut renamed = 0;
    for name in names {
        if seen.insert(name.as_str()) {
            out.push(name.clone());
            continue;
        }
        let k = next.entry(name.as_str()).or_insert(2);
        let mut candidate = format!("{name}_{k}");
        while taken.contains(&candidate) {
            *k += 1;
            candidate = format!("{name}_{k}");
        }
        *k += 1;
        taken.insert(candidate.clone());
        renamed += 1;
        out.push(candidate);
    }
    (out, renamed)
}

/// Converts a parsed TRC file to a [`Recording`] with one stream `"markers"`:
/// one [`ChannelKind::Marker`] point channel per marker in m (converted from
/// `Units`), NaN where missing; rate in Hz and start in s from [`time_base`].
///
/// Frame: `axes` (source → ISB) is applied when given; otherwise the file's axes
/// are assumed to be ISB already (Y up, X forward, as in OpenSim and the fei-nta
/// files) and that assumption is recorded.
pub fn to_recording(trc: &Trc, file: &str, axes: Option<AxisMap>) -> Recording {
    let tb = time_base(trc);
    let map = axes.unwrap_or(AxisMap::IDENTITY);
    let s = trc.unit_scale;
    let mut ts = TimeSeries::new("markers", tb.rate_hz, tb.start_s, tb.len);
    let (channel_names, renamed) = unique_names(&trc.labels);
    let mut per_marker_missing = Vec::new();
    for (m, name) in channel_names.iter().enumerate() {
        let mut v = vec![[f64::NAN; 3]; tb.len];
        if let Some(track) = trc.points.get(m) {
            for (p, &ix) in track.iter().zip(&tb.index) {
                if p.iter().all(|c| c.is_finite())
                    && let Some(slot) = v.get_mut(ix)
                {
                    *slot = map.apply([p[0] * s, p[1] * s, p[2] * s]);
                }
            }
        }
        let ch = Channel::point(name.clone(), ChannelKind::Marker, "m", &trc.units, v);
        let missing = ch.n_missing();
        if missing > 0 {
            per_marker_missing.push(format!("{name} {missing}"));
        }
        ts.push(ch);
    }
    ts.frame = ISB_FRAME.to_string();
    let frame_decision = match axes {
        Some(a) if !a.is_identity() => format!("axes mapped to ISB: {}", a.describe()),
        Some(_) => "axes given as identity: file axes are ISB (X forward, Y up, Z right)".to_string(),
        None => "assumed: file axes taken as ISB already (Y up, X forward, Z right, as OpenSim/Motion Analysis \
                 files); no axis change"
            .to_string(),
    };
    let unit_note = if s == 1.0 {
        format!("Units {} (no conversion)", trc.units)
    } else {
        format!("Units {} -> m (x {s})", trc.units)
    };
    let total_samples = trc.n_markers() * trc.n_rows();
    let pft: Vec<&str> = trc.path_file_type.iter().map(|c| c.trim()).filter(|c| !c.is_empty()).collect();
    ts.provenance.push(format!(
        "read {file}: TRC ({}), {} markers x {} rows",
        pft.join(" "),
        trc.n_markers(),
        trc.n_rows()
    ));
    ts.provenance.push(unit_note.clone());
    ts.provenance.push(format!("time: {}", tb.policy));
    ts.provenance.push(format!("frame: {frame_decision}"));
    ts.provenance.push(format!(
        "missing samples (empty cells, NaN tokens, short rows, unparseable cells) -> NaN: {} of {total_samples}",
        trc.n_missing_samples
    ));
    if !trc.extra_names.is_empty() {
        ts.provenance.push(format!("names without coordinates ignored: {}", trc.extra_names.join(", ")));
    }
    if trc.n_rows_extra_values > 0 {
        ts.provenance.push(format!(
            "values beyond the {} marker columns ignored in {} rows",
            trc.n_markers(),
            trc.n_rows_extra_values
        ));
    }
    if renamed > 0 {
        ts.provenance.push(format!("{renamed} repeated marker names made unique with _2, _3, ..."));
    }
    for (k, v) in &trc.header {
        ts.meta.insert(format!("trc.{k}"), v.clone());
    }
    ts.meta.insert("source_format".into(), "TRC".into());
    ts.meta.insert("source_units".into(), trc.units.clone());
    ts.meta.insert("frame_decision".into(), frame_decision.clone());

    let opt = |o: Option<usize>| o.map(|v| v.to_string()).unwrap_or_else(|| "absent".into());
    let mut facts: Vec<(String, String)> = vec![
        ("format".into(), "TRC".into()),
        ("file".into(), file.to_string()),
        ("PathFileType".into(), pft.join(" ")),
        ("DataRate".into(), format!("{} Hz", trc.data_rate)),
        ("CameraRate".into(), trc.camera_rate.map(|r| format!("{r} Hz")).unwrap_or_else(|| "absent".into())),
        (
            "NumFrames".into(),
            format!("header {}, data rows {}, samples {}", opt(trc.num_frames_header), trc.n_rows(), tb.len),
        ),
        (
            "NumMarkers".into(),
            format!(
                "header {}, names {}, axis-row triplets {}, markers used {}",
                opt(trc.num_markers_header),
                trc.names.len(),
                opt(trc.axis_triplets),
                trc.n_markers()
            ),
        ),
        ("marker count rule".into(), trc.marker_count_rule.clone()),
        (
            "names without coordinates".into(),
            if trc.extra_names.is_empty() { "none".into() } else { trc.extra_names.join(", ") },
        ),
        ("Units".into(), unit_note),
        ("time".into(), tb.policy.clone()),
        ("Frame#".into(), tb.frames_note.clone()),
        ("rate".into(), format!("{} Hz, start {} s", tb.rate_hz, tb.start_s)),
        ("frame".into(), frame_decision),
        (
            "missing samples".into(),
            format!(
                "{} of {total_samples} marker samples; {} of {} markers have gaps; {} partial samples",
                trc.n_missing_samples,
                per_marker_missing.len(),
                trc.n_markers(),
                trc.n_partial_samples
            ),
        ),
        (
            "missing per marker".into(),
            if per_marker_missing.is_empty() { "none".into() } else { per_marker_missing.join(", ") },
        ),
        (
            "cells".into(),
            format!(
                "{} empty, {} NaN tokens, {} absent (short rows), {} unparseable",
                trc.n_blank_cells, trc.n_nan_tokens, trc.n_absent_cells, trc.n_unparseable
            ),
        ),
        (
            "ragged rows".into(),
            format!(
                "{} ({} short, {} with values beyond the marker columns); widest row {} cells",
                trc.n_ragged_rows, trc.n_short_rows, trc.n_rows_extra_values, trc.max_fields_per_row
            ),
        ),
        ("line endings".into(), trc.line_endings.clone()),
    ];
    if !trc.unparseable_examples.is_empty() {
        facts.push(("unparseable cells".into(), trc.unparseable_examples.join("; ")));
    }
    if trc.n_frames_inferred > 0 {
        facts.push(("Frame# inferred".into(), format!("{} empty Frame# cells = previous + 1", trc.n_frames_inferred)));
    }
    if trc.n_blank_lines > 0 {
        facts.push(("blank lines skipped".into(), trc.n_blank_lines.to_string()));
    }
    if let Some(orig) = trc.header_value("OrigNumFrames") {
        facts.push(("OrigNumFrames".into(), orig.to_string()));
    }
    Recording { format: "TRC".into(), source: file.to_string(), facts, streams: vec![ts] }
}

/// Parses a TRC file and converts it (see [`parse`] and [`to_recording`]):
/// markers in m, ISB frame, rate in Hz, times in s.
pub fn read(bytes: &[u8], file: &str, axes: Option<AxisMap>) -> Result<Recording, ReadError> {
    let trc = parse(bytes, file)?;
    Ok(to_recording(&trc, file, axes))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-written file: CRLF, trailing tabs, a label with spaces, a blank line
    /// after the axis row, empty cells, NaN tokens in three spellings, scientific
    /// notation, a short row, cm units and a non-integer rate.
    const SMALL: &str = "PathFileType\t4\t(X/Y/Z)\tsmall.trc\t\r\n\
        DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\t\r\n\
        119.5\t119.5\t  4\t2\tcm\t119.5\t1\t9\t\r\n\
        Frame#\tTime\t A b \t\t\tC\t\t\t\r\n\
        \t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\r\n\
        \r\n\
        1\t0.000\t1.5\t2.5\t-3.5\t1E+01\t2e-1\t-3.0E0\t\r\n\
        2\t0.008\t\t2.0\t3.0\tNaN\tnan\tNAN\t\r\n\
        3\t0.017\t4\t5\t6\t7\t8\r\n\
        4\t0.025\t1\t2\t3\t4\t5\t6\t\r\n";

    fn small() -> Trc {
        parse(SMALL.as_bytes(), "small.trc").expect("small TRC parses")
    }

    #[test]
    fn small_file_header_labels_and_counts() {
        let t = small();
        assert_eq!(t.line_endings, "CRLF");
        assert_eq!(t.names, vec!["A b", "C"]);
        assert_eq!(t.labels, vec!["A b", "C"]);
        assert_eq!(t.axis_triplets, Some(2));
        assert_eq!(t.data_rate, 119.5);
        assert_eq!(t.num_frames_header, Some(4));
        assert_eq!(t.header_value("OrigNumFrames"), Some("9"));
        assert_eq!(t.units, "cm");
        assert_eq!(t.frames, vec![1, 2, 3, 4]);
        assert_eq!(t.n_blank_lines, 1);
        // Row 2: one empty cell (marker 1) and three NaN tokens (marker 2);
        // row 3: marker 2 lacks Z (short row).
        assert_eq!(t.n_blank_cells, 1);
        assert_eq!(t.n_nan_tokens, 3);
        assert_eq!(t.n_absent_cells, 1);
        assert_eq!(t.n_missing_samples, 3);
        assert_eq!(t.n_partial_samples, 2);
        assert_eq!(t.n_short_rows, 1);
        assert_eq!(t.n_ragged_rows, 1);
        assert_eq!(t.points[0][0], [1.5, 2.5, -3.5]);
        assert_eq!(t.points[1][0], [10.0, 0.2, -3.0]);
        assert!(t.points[0][1].iter().all(|c| c.is_nan()));
        assert!(t.points[1][2].iter().all(|c| c.is_nan()));
        assert_eq!(t.points[0][2], [4.0, 5.0, 6.0]);
    }

    #[test]
    fn small_file_recording_is_metres_and_frame_time() {
        let rec = read(SMALL.as_bytes(), "small.trc", None).unwrap();
        let ts = rec.stream("markers").unwrap();
        assert_eq!(ts.len, 4);
        assert_eq!(ts.rate_hz, 119.5);
        assert_eq!(ts.start_s, 0.0);
        let a = ts.channel("A b").unwrap();
        assert_eq!(a.unit, "m");
        assert_eq!(a.source_unit, "cm");
        let Samples::Point(p) = &a.samples else { panic!("point channel") };
        assert!((p[0][0] - 0.015).abs() < 1e-15 && (p[0][2] + 0.035).abs() < 1e-15);
        assert_eq!(a.n_missing(), 1);
        assert!(ts.provenance.iter().any(|p| p.contains("assumed")));
        assert!(rec.facts.iter().any(|(k, v)| k == "frame" && v.starts_with("assumed")));
    }

    use crate::series::Samples;

    #[test]
    fn axis_map_is_applied() {
        // Z-up lab with X forward: ISB Y = +Z_src, ISB Z = -Y_src.
        let map = AxisMap::from_forward_up((0, 1.0), (2, 1.0)).unwrap();
        let rec = read(SMALL.as_bytes(), "small.trc", Some(map)).unwrap();
        let Samples::Point(p) = &rec.streams[0].channels[0].samples else { panic!() };
        let want = [0.015, -0.035, -0.025];
        for k in 0..3 {
            assert!((p[0][k] - want[k]).abs() < 1e-15, "{:?}", p[0]);
        }
    }

    #[test]
    fn truncated_header_and_bad_units_are_errors_with_lines() {
        let e = parse(b"PathFileType\t4\t(X/Y/Z)\tBTK\t\nDataRate\tCameraRate\n", "t.trc").unwrap_err();
        assert_eq!(e.at, "line 3");
        assert!(e.message.contains("unexpected end of file"), "{e}");
        let bad = SMALL.replace("\tcm\t", "\tinch\t");
        let e = parse(bad.as_bytes(), "u.trc").unwrap_err();
        assert_eq!(e.at, "line 3");
        assert!(e.message.contains("inch"), "{e}");
        let bad = SMALL.replace("119.5\t119.5", "0\t119.5");
        assert_eq!(parse(bad.as_bytes(), "r.trc").unwrap_err().at, "line 3");
        let bad = SMALL.replace("\r\n3\t", "\r\nthree\t");
        assert_eq!(parse(bad.as_bytes(), "f.trc").unwrap_err().at, "line 9");
        assert_eq!(parse(b"Frame#,Time\n1,2\n3\n4\n5\n", "x.csv").unwrap_err().at, "line 1");
    }

    #[test]
    fn time_column_offset_and_disagreeing_rate() {
        // Time = Frame# / rate: consistent spacing, the file's first time is kept.
        let off = SMALL.replace("0.000\t", "0.00837\t").replace("0.008\t", "0.01674\t");
        let off = off.replace("0.017\t", "0.02510\t").replace("0.025\t", "0.03347\t");
        let tb = time_base(&parse(off.as_bytes(), "o.trc").unwrap());
        assert_eq!(tb.rate_hz, 119.5);
        assert!((tb.start_s - 0.00837).abs() < 1e-12);
        // Rows 0.04 s apart although DataRate says 119.5: the rate comes from the Time column.
        let ds = SMALL.replace("0.008\t", "0.04\t").replace("0.017\t", "0.08\t").replace("0.025\t", "0.12\t");
        let tb = time_base(&parse(ds.as_bytes(), "d.trc").unwrap());
        assert!((tb.rate_hz - 25.0).abs() < 1e-9, "{}", tb.rate_hz);
        assert_eq!(tb.len, 4);
    }

    #[test]
    fn frame_gaps_are_filled_with_nan() {
        let gap = SMALL.replace("\r\n3\t0.017", "\r\n5\t0.0335").replace("\r\n4\t0.025", "\r\n6\t0.0418");
        let rec = read(gap.as_bytes(), "g.trc", None).unwrap();
        let ts = &rec.streams[0];
        assert_eq!(ts.len, 6);
        assert_eq!(ts.channels[0].n_missing(), 3); // row 2 and the two filled frames
    }

    #[test]
    fn more_names_than_triplets() {
        let f = "PathFileType\t4\t(X/Y/Z)\tv.trc\n\
            DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t2\t1\tmm\n\
            Frame#\tTime\tA\t\t\tV_virtual\t\t\t\n\t\tX1\tY1\tZ1\t\n\n\
            1\t0\t1\t2\t3\t\n2\t0.01\t4\t5\t6\t7\t8\t9\t\n";
        let t = parse(f.as_bytes(), "v.trc").unwrap();
        assert_eq!(t.labels, vec!["A"]);
        assert_eq!(t.extra_names, vec!["V_virtual"]);
        assert_eq!(t.n_rows_extra_values, 1);
        assert_eq!(t.max_markers_present_in_rows, 2);
        assert_eq!(t.points[0][1], [4.0, 5.0, 6.0]);
    }

    #[test]
    fn repeated_names_become_unique() {
        let names: Vec<String> = ["a", "a_2", "a", "b", "a"].iter().map(|s| s.to_string()).collect();
        assert_eq!(unique_names(&names), (vec!["a".into(), "a_2".into(), "a_3".into(), "b".into(), "a_4".into()], 2));
        for t in ["NaN", "nan", "-NAN", "nan(ind)", "-1.#IND", "1.#QNAN"] {
            assert_eq!(classify(t), Tok::Nan, "{t}");
        }
        assert_eq!(classify(" -2.73E-01 "), Tok::Num(-0.273));
        assert_eq!((classify("inf"), classify("1,5"), classify(" \t")), (Tok::Bad, Tok::Bad, Tok::Blank));
    }

    #[test]
    fn huge_header_counts_do_not_allocate() {
        let f = "PathFileType\t4\n\
            DataRate\tNumMarkers\tUnits\n100\t999999999999\tmm\nFrame#\tTime\n\n1\t0\n2\t0.01\n";
        assert!(parse(f.as_bytes(), "h.trc").is_err());
    }

    #[test]
    fn prefixes_and_mutations_never_panic() {
        let bytes = SMALL.as_bytes();
        for end in 0..=bytes.len() {
            let _ = read(&bytes[..end], "p.trc", None);
        }
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..2000 {
            let mut b = bytes.to_vec();
            for _ in 0..4 {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let pos = (state >> 33) as usize % b.len();
                let choices = b"\t\r\n0123456789.eE-+NaXYZ ";
                b[pos] = choices[(state >> 20) as usize % choices.len()];
            }
            let _ = read(&b, "m.trc", None);
        }
    }

    fn fei(rel: &str) -> Option<Vec<u8>> {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/fei-nta-propulsion").join(rel);
        match std::fs::read(&p) {
            Ok(b) => Some(b),
            Err(_) => {
                eprintln!("skipped: {} not available", p.display());
                None
            }
        }
    }

    const VIRTUAL: [&str; 6] =
        ["V_mid_elbow_r", "V_mid_elbow_l", "V_mid_wrist_r", "V_mid_wrist_l", "V_mid_trunk_low", "V_mid_trunk_upp"];

    fn point(ts: &TimeSeries, name: &str) -> Vec<[f64; 3]> {
        match &ts.channel(name).unwrap().samples {
            Samples::Point(p) => p.clone(),
            Samples::Scalar(_) => panic!("{name} is not a point channel"),
        }
    }

    fn median_of(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    #[test]
    fn fei_nta_wc2_facts_from_the_dataset_readme() {
        let Some(b) = fei("day2/trial-02/wc2.trc") else { return };
        let t = parse(&b, "wc2.trc").unwrap();
        assert_eq!(t.n_markers(), 28);
        assert_eq!(t.extra_names, VIRTUAL);
        assert_eq!(t.num_markers_header, Some(28));
        let rec = to_recording(&t, "wc2.trc", None);
        let ts = rec.stream("markers").unwrap();
        assert_eq!(ts.len, 1389);
        assert_eq!(ts.rate_hz, 150.0);
        assert_eq!(ts.start_s, 0.0);
        assert!((ts.time(1388) - 1388.0 / 150.0).abs() < 1e-12);
        // README: all 28 markers present in 594 frames, frames 436..1029.
        let full: Vec<usize> = (0..ts.len).filter(|&i| ts.channels.iter().all(|c| c.samples.present(i))).collect();
        assert_eq!(full.len(), 594);
        assert_eq!((full[0] + 1, full[full.len() - 1] + 1), (436, 1029));
        // README: axle markers at Y ~ 300 mm, RW Z ~ +315, LW Z ~ -317, RW-LW 629 mm (median).
        let rw = point(ts, "RW");
        let lw = point(ts, "LW");
        let y: Vec<f64> = rw.iter().filter(|p| p[1].is_finite()).map(|p| p[1]).collect();
        assert!((median_of(y) - 0.300).abs() < 0.02);
        let rz: Vec<f64> = rw.iter().filter(|p| p[2].is_finite()).map(|p| p[2]).collect();
        let lz: Vec<f64> = lw.iter().filter(|p| p[2].is_finite()).map(|p| p[2]).collect();
        assert!((median_of(rz) - 0.315).abs() < 0.03 && (median_of(lz) + 0.317).abs() < 0.03);
        let d: Vec<f64> = rw
            .iter()
            .zip(&lw)
            .filter(|(a, b)| a[0].is_finite() && b[0].is_finite())
            .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
            .collect();
        assert!((median_of(d) - 0.629).abs() < 0.002);
        assert!(rec.facts.iter().any(|(k, v)| k == "names without coordinates" && v.contains("V_mid_trunk_upp")));
    }

    #[test]
    fn fei_nta_day1_files_load_with_28_markers() {
        for k in 1..=4 {
            let Some(b) = fei(&format!("day1/propulsion{k}.trc")) else { return };
            let t = parse(&b, "p.trc").unwrap();
            assert_eq!((t.n_markers(), t.data_rate, t.units.as_str()), (28, 150.0, "mm"), "propulsion{k}");
            assert_eq!(t.extra_names, VIRTUAL);
            assert_eq!(t.num_frames_header, Some(t.n_rows()));
            let tb = time_base(&t);
            assert_eq!((tb.rate_hz, tb.len), (150.0, t.n_rows()));
            if k == 2 {
                // Rows of 93, 96, 99 or 105 cells carry numbers for the virtual markers.
                assert!(t.n_rows_extra_values > 600, "{}", t.n_rows_extra_values);
                assert_eq!(t.max_markers_present_in_rows, 34);
                assert_eq!(t.max_fields_per_row, 105);
            } else {
                assert_eq!(t.n_rows_extra_values, 0);
            }
        }
    }
}
