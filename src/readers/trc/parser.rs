//! Parsing a TRC file into a [`Trc`]: the five header lines (PathFileType, keys and
//! values, names, axis row), the marker count rule, and the data rows with their
//! missing, NaN, absent and unparseable cells counted.

use super::Trc;
use super::text::{Delim, Tok, cells, classify, split_lines};
use crate::readers::ReadError;

/// Cells allowed per input byte (plus a fixed slack) before a file is refused as
/// implausible: short rows make missing cells free in the text, so without a
/// bound a tiny file could ask for an enormous marker × row table.
const CELLS_PER_BYTE: usize = 16;
const CELL_SLACK: usize = 1 << 20;
/// How many unparseable cells are quoted in [`Trc::unparseable_examples`].
const MAX_EXAMPLES: usize = 10;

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

/// Header keys (line 2) with their values (line 3), trimmed. As OpenSim's TRC
/// reader does, both rows are split into whitespace-separated tokens with empty
/// tokens skipped and paired in order, so doubled tabs between the values (OpenSim
/// Moco writes `100.0<TAB><TAB>100.0<TAB><TAB>238...`) or space padding do not
/// shift a value to another key. When the two rows have different token counts
/// (an empty value cell, a value with a blank inside) the cells are paired by
/// position instead; keys that are empty are skipped, a key without a value gets "".
/// Data rows are never split this way: there an empty cell is a missing coordinate.
fn header_pairs(keys_line: &str, values_line: &str, delim: Delim) -> Vec<(String, String)> {
    let keys: Vec<&str> = keys_line.split_whitespace().collect();
    let values: Vec<&str> = values_line.split_whitespace().collect();
    if keys.len() == values.len() {
        return keys.iter().zip(&values).map(|(k, v)| (k.to_string(), v.to_string())).collect();
    }
    let values = cells(values_line, delim);
    cells(keys_line, delim)
        .iter()
        .enumerate()
        .map(|(i, k)| (k.trim(), values.get(i).map_or("", |v| v.trim())))
        .filter(|(k, _)| !k.is_empty())
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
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

    let header = header_pairs(line(1), line(2), delim);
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

    let mut warnings = Vec::new();
    let (n, marker_count_rule) = match (axis_n, names.len()) {
        (_, 0) => {
            // No names: nothing to call the columns, so no markers (names are not invented).
            let h = num_markers_header.map_or_else(|| "absent".to_string(), |h| h.to_string());
            warnings.push(format!(
                "line 4 names no markers: no marker read (header NumMarkers {h}, axis-row triplets {}, \
                 highest marker slot with values {max_markers_present_in_rows})",
                axis_n.map_or_else(|| "none".to_string(), |t| t.to_string())
            ));
            (0, "0 (line 4 names no markers)".to_string())
        }
        (Some(t), _) => (t, format!("{t} coordinate triplets in the axis row (line 5)")),
        (None, k) => (
            k,
            if axis_row.is_some() {
                format!("{k} names (axis row is not a consistent X1 Y1 Z1 .. sequence)")
            } else {
                format!("{k} names (no axis row)")
            },
        ),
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
    if n > names.len() {
        warnings.push(format!(
            "line 4 names {} of {n} markers; markers {}..{n} are called Marker{}..Marker{n}",
            names.len(),
            names.len() + 1,
            names.len() + 1
        ));
    }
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
        warnings,
    })
}
