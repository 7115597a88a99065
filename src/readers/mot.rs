//! OpenSim motion (`.mot`) and storage (`.sto`) tables, and a writer for them.
//!
//! Layout: header lines up to a line `endheader`, then one line of column labels
//! (the first column is time), then one row per time. Header lines are
//! `key=value` (OpenSim: `version=1`, `nRows=`, `nColumns=`, `inDegrees=yes`,
//! version 3: `DataRate=`, `DataType=`, `OpenSimVersion=`) or old SIMM
//! `key value` lines (`name`, `datacolumns`, `datarows`, `range`, `otherdata`);
//! other lines (the table name on line 1 of a version=1 file, free text such as
//! "Units are S.I. units") are kept in [`Mot::header_lines`] only.
//!
//! Quirks handled: header lines with trailing tabs or blanks (trimmed) and
//! header lines in double quotes (`"nColumns=7"`, `"endheader"`, as in OpenSim's
//! test resources; the quotes are removed when the header is parsed); LF/CRLF/CR line ends; cells separated by tabs (cells padded
//! with spaces, as in SIMM-era files, are trimmed) or, when the label line has no
//! tab, by runs of whitespace; a trailing delimiter; empty lines; NaN tokens in
//! any case; short rows (missing cells are NaN) and long rows (extra cells
//! ignored), both counted. `nRows`/`datarows` and `nColumns`/`datacolumns` that
//! disagree with the table are reported, the table wins.
//!
//! The writer [`write_mot`] produces OpenSim's version=1 layout (the same header
//! shape as OpenSim's `gait10dof18musc_ik` test file), which this reader and
//! OpenSim both read.

use crate::readers::ReadError;
use crate::readers::trc::{Tok, classify, split_lines, unique_names};
use crate::series::{Channel, ChannelKind, Recording, TimeSeries};

/// Cells allowed per input byte (plus slack); see the TRC reader.
const CELLS_PER_BYTE: usize = 16;
const CELL_SLACK: usize = 1 << 20;
const MAX_EXAMPLES: usize = 10;
/// SIMM header keywords read as `key value`.
const SIMM_KEYS: [&str; 5] = ["name", "datacolumns", "datarows", "range", "otherdata"];

/// Which file kind (from the file name's extension; `.mot` when unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotKind {
    Mot,
    Sto,
}

/// How the cells of the table are separated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delimiter {
    Tab,
    Whitespace,
}

impl Delimiter {
    pub fn as_str(self) -> &'static str {
        match self {
            Delimiter::Tab => "tab",
            Delimiter::Whitespace => "whitespace",
        }
    }
}

/// An OpenSim table as stored (values in the file's units).
#[derive(Debug, Clone, PartialEq)]
pub struct Mot {
    pub kind: MotKind,
    /// Every line above `endheader`, as written except for trailing tabs and blanks
    /// (line ends removed).
    pub header_lines: Vec<String>,
    /// `key=value` and SIMM `key value` header lines, trimmed and unquoted (see
    /// the module docs), in file order.
    pub header_fields: Vec<(String, String)>,
    /// Table name: the first header line when it is neither `key=value` nor a SIMM
    /// line (version=1 files), or the SIMM `name`.
    pub name: Option<String>,
    /// `inDegrees=yes` → Some(true), `no` → Some(false), absent/other → None.
    pub in_degrees: Option<bool>,
    pub delimiter: Delimiter,
    /// Column labels, trimmed, the time column first (empty labels become `column<k>`).
    pub columns: Vec<String>,
    /// The first column, in s.
    pub time: Vec<f64>,
    /// `data[j]` is column `j` (so `data[0]` equals `time`); NaN where missing.
    pub data: Vec<Vec<f64>>,
    /// 1-based line number of the column labels.
    pub label_line: usize,
    /// 1-based line number of every data row.
    pub row_lines: Vec<usize>,
    /// NaN values in `data` (any cause: NaN token, empty or absent or unparseable cell).
    pub n_nan: usize,
    pub n_nan_tokens: usize,
    /// Empty cells inside a row.
    pub n_blank_cells: usize,
    /// Cells absent because a row is short.
    pub n_absent_cells: usize,
    /// Cells that are neither empty, NaN nor a finite number (stored as NaN).
    pub n_unparseable: usize,
    /// The first few unparseable cells as `line L cell C: 'token'`.
    pub unparseable_examples: Vec<String>,
    /// Rows whose cell count (trailing empty cells dropped) differs from the labels.
    pub n_ragged_rows: usize,
    /// Distinct cell counts of the rows (trailing empty cells dropped), in order of appearance.
    pub row_field_counts: Vec<usize>,
    /// "LF", "CRLF", "CR", "mixed" or "none".
    pub line_endings: String,
}

impl Mot {
    /// Number of data rows.
    pub fn n_rows(&self) -> usize {
        self.time.len()
    }
    /// First value of header field `key` (exact, then ASCII case-insensitive).
    pub fn field(&self, key: &str) -> Option<&str> {
        self.header_fields
            .iter()
            .find(|(k, _)| k == key)
            .or_else(|| self.header_fields.iter().find(|(k, _)| k.eq_ignore_ascii_case(key)))
            .map(|(_, v)| v.as_str())
    }
}

fn split_cells(line: &str, d: Delimiter) -> Vec<&str> {
    let mut v: Vec<&str> = match d {
        Delimiter::Tab => line.split('\t').map(str::trim).collect(),
        Delimiter::Whitespace => line.split_whitespace().collect(),
    };
    while v.last().is_some_and(|c| c.is_empty()) {
        v.pop();
    }
    v
}

/// A header line as parsed: trimmed, and one pair of surrounding double quotes
/// removed (OpenSim's own test files have `"nColumns=7"` and `"endheader"` lines,
/// which OpenSim reads).
fn header_text(line: &str) -> &str {
    let t = line.trim();
    t.strip_prefix('"').and_then(|u| u.strip_suffix('"')).map_or(t, str::trim)
}

/// Parses a `.mot`/`.sto` table. Time in s; other values as in the file.
///
/// Errors (with the line): no `endheader` line, no column labels after it, or a
/// table implausibly large for the input (short rows).
pub fn parse(bytes: &[u8], file: &str) -> Result<Mot, ReadError> {
    let (lines, line_endings) = split_lines(bytes);
    let lower = file.to_ascii_lowercase();
    let kind = if lower.ends_with(".sto") { MotKind::Sto } else { MotKind::Mot };
    let end = lines.iter().position(|l| header_text(l).eq_ignore_ascii_case("endheader")).ok_or_else(|| {
        ReadError::new(file, format!("line {}", lines.len() + 1), "no 'endheader' line: not an OpenSim .mot/.sto table")
    })?;
    let header_lines: Vec<String> = lines.iter().take(end).map(|l| l.trim_end().to_string()).collect();
    let mut header_fields = Vec::new();
    let mut name = None;
    for (i, l) in header_lines.iter().enumerate() {
        let t = header_text(l);
        if let Some((k, v)) = t.split_once('=') {
            if !k.trim().is_empty() {
                header_fields.push((k.trim().to_string(), v.trim().to_string()));
            }
            continue;
        }
        let (k, v) = t.split_once(char::is_whitespace).unwrap_or((t, ""));
        if SIMM_KEYS.contains(&k) && !v.trim().is_empty() {
            header_fields.push((k.to_string(), v.trim().to_string()));
            if k == "name" && name.is_none() {
                name = Some(v.trim().to_string());
            }
        } else if i == 0 && !t.is_empty() {
            name = Some(t.to_string());
        }
    }
    let in_degrees = header_fields.iter().find(|(k, _)| k.eq_ignore_ascii_case("inDegrees")).and_then(|(_, v)| match v
        .to_ascii_lowercase()
        .as_str()
    {
        "yes" | "true" | "1" => Some(true),
        "no" | "false" | "0" => Some(false),
        _ => None,
    });

    let (label_idx, label_text) = lines
        .iter()
        .enumerate()
        .skip(end + 1)
        .find(|(_, l)| !l.trim().is_empty())
        .ok_or_else(|| ReadError::new(file, format!("line {}", end + 2), "no column labels after 'endheader'"))?;
    let delimiter = if label_text.contains('\t') { Delimiter::Tab } else { Delimiter::Whitespace };
    let columns: Vec<String> = split_cells(label_text, delimiter)
        .iter()
        .enumerate()
        .map(|(j, c)| if c.is_empty() { format!("column{}", j + 1) } else { c.to_string() })
        .collect();
    let rows: Vec<(usize, Vec<&str>)> = lines
        .iter()
        .enumerate()
        .skip(label_idx + 1)
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, split_cells(l, delimiter)))
        .collect();
    let nc = columns.len();
    let cell_bound = bytes.len().saturating_mul(CELLS_PER_BYTE).saturating_add(CELL_SLACK);
    if nc.checked_mul(rows.len()).is_none_or(|c| c > cell_bound) {
        return Err(ReadError::new(
            file,
            format!("line {}", label_idx + 1),
            format!("{nc} columns x {} rows is implausibly large for a {}-byte file", rows.len(), bytes.len()),
        ));
    }

    let mut data: Vec<Vec<f64>> = (0..nc).map(|_| Vec::with_capacity(rows.len())).collect();
    let mut row_lines = Vec::with_capacity(rows.len());
    let (mut n_nan, mut n_nan_tokens, mut n_blank_cells, mut n_absent_cells, mut n_unparseable) = (0, 0, 0, 0, 0);
    let mut unparseable_examples = Vec::new();
    let mut n_ragged_rows = 0;
    let mut row_field_counts: Vec<usize> = Vec::new();
    let mut counts_seen = std::collections::HashSet::new();
    for (line_no, rc) in &rows {
        row_lines.push(*line_no);
        if counts_seen.insert(rc.len()) {
            row_field_counts.push(rc.len());
        }
        n_ragged_rows += usize::from(rc.len() != nc);
        for (j, col) in data.iter_mut().enumerate() {
            let v = match rc.get(j).map(|c| (c, classify(c))) {
                None => {
                    n_absent_cells += 1;
                    f64::NAN
                }
                Some((_, Tok::Blank)) => {
                    n_blank_cells += 1;
                    f64::NAN
                }
                Some((_, Tok::Nan)) => {
                    n_nan_tokens += 1;
                    f64::NAN
                }
                Some((_, Tok::Num(v))) => v,
                Some((c, Tok::Bad)) => {
                    n_unparseable += 1;
                    if unparseable_examples.len() < MAX_EXAMPLES {
                        let shown: String = c.chars().take(40).collect();
                        unparseable_examples.push(format!("line {line_no} cell {}: {shown:?}", j + 1));
                    }
                    f64::NAN
                }
            };
            n_nan += usize::from(v.is_nan());
            col.push(v);
        }
    }
    let time = data.first().cloned().unwrap_or_default();
    Ok(Mot {
        kind,
        header_lines,
        header_fields,
        name,
        in_degrees,
        delimiter,
        columns,
        time,
        data,
        label_line: label_idx + 1,
        row_lines,
        n_nan,
        n_nan_tokens,
        n_blank_cells,
        n_absent_cells,
        n_unparseable,
        unparseable_examples,
        n_ragged_rows,
        row_field_counts,
        line_endings: line_endings.to_string(),
    })
}

/// How a column is read: kind, SI unit, source unit, factor source → SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColumnKind {
    pub kind: ChannelKind,
    pub unit: &'static str,
    pub source_unit: &'static str,
    pub factor: f64,
}

const fn ck(kind: ChannelKind, unit: &'static str, source_unit: &'static str, factor: f64) -> ColumnKind {
    ColumnKind { kind, unit, source_unit, factor }
}

/// `f`/`F` + axis letters/digits/underscores (`Fx1`, `f1_1`) and the same for `m`/`M`, `p`/`P`.
fn short_vector_name(lower: &str, lead: char) -> bool {
    let mut ch = lower.chars();
    ch.next() == Some(lead)
        && !ch.as_str().is_empty()
        && ch.as_str().chars().all(|c| matches!(c, 'x' | 'y' | 'z' | '_' | '0'..='9'))
}

fn is_translation(lower: &str) -> bool {
    lower.ends_with("_tx") || lower.ends_with("_ty") || lower.ends_with("_tz")
}

/// Classifies a column by name (simple rules, applied in this order):
/// 0. OpenSim 4 state paths: `.../<coordinate>/value` and `.../<coordinate>/speed`
///    follow rules 4-6 for the coordinate; any other path (`.../activation`) is
///    Other without unit;
/// 1. names containing `moment` (not `momentum`) or `torque`, or `m`/`M` + axis
///    letters/digits (`Mx1`, `m1_1`) → Moment, N·m;
/// 2. `*_force_p?`/`*_px|py|pz` and `p`/`P` + axis/digits (`p1_1`) → centre of
///    pressure: Other, m;
/// 3. names containing `force`, or `f`/`F` + axis letters/digits (`Fx1`, `f1_1`) → Force, N;
/// 4. speeds (`.../speed`, `*_u`, `*_speed`): like the coordinate, as
///    AngularVelocity (rad/s, from deg/s with `inDegrees=yes`) or Velocity (m/s);
/// 5. translations `*_tx`, `*_ty`, `*_tz` → Other, m (OpenSim translations are m);
/// 6. anything else is a rotational coordinate: with `inDegrees=yes` Angle in rad
///    converted from deg, with `inDegrees=no` Angle in rad; without an `inDegrees`
///    key the meaning is unknown: Other, no unit.
///
/// Forces and moments are taken as SI (OpenSim's convention; files do not say).
pub fn column_kind(name: &str, in_degrees: Option<bool>) -> ColumnKind {
    let deg = std::f64::consts::PI / 180.0;
    let lower = name.trim().to_ascii_lowercase();
    // OpenSim 4 state paths first, so that "/forceset/..." is not read as a force.
    let (coord, speed) = if let Some((path, leaf)) = lower.rsplit_once('/') {
        let coord = path.rsplit('/').next().unwrap_or(path);
        match leaf {
            "value" => (coord, false),
            "speed" => (coord, true),
            _ => return ck(ChannelKind::Other, "", "", 1.0),
        }
    } else {
        if (lower.contains("moment") && !lower.contains("momentum"))
            || lower.contains("torque")
            || short_vector_name(&lower, 'm')
        {
            return ck(ChannelKind::Moment, "N·m", "N·m", 1.0);
        }
        if lower.contains("_force_p")
            || (lower.contains("force") && (lower.ends_with("_px") || lower.ends_with("_py") || lower.ends_with("_pz")))
            || short_vector_name(&lower, 'p')
        {
            return ck(ChannelKind::Other, "m", "m", 1.0);
        }
        if lower.contains("force") || short_vector_name(&lower, 'f') {
            return ck(ChannelKind::Force, "N", "N", 1.0);
        }
        match lower.strip_suffix("_u").or_else(|| lower.strip_suffix("_speed")) {
            Some(c) => (c, true),
            None => (lower.as_str(), false),
        }
    };
    match (is_translation(coord), speed, in_degrees) {
        (true, false, _) => ck(ChannelKind::Other, "m", "m", 1.0),
        (true, true, _) => ck(ChannelKind::Velocity, "m/s", "m/s", 1.0),
        (false, false, Some(true)) => ck(ChannelKind::Angle, "rad", "deg", deg),
        (false, false, Some(false)) => ck(ChannelKind::Angle, "rad", "rad", 1.0),
        (false, true, Some(true)) => ck(ChannelKind::AngularVelocity, "rad/s", "deg/s", deg),
        (false, true, Some(false)) => ck(ChannelKind::AngularVelocity, "rad/s", "rad/s", 1.0),
        (false, _, None) => ck(ChannelKind::Other, "", "", 1.0),
    }
}

/// The uniform time base chosen for a table.
#[derive(Debug, Clone, PartialEq)]
pub struct MotTime {
    /// Hz.
    pub rate_hz: f64,
    /// s.
    pub start_s: f64,
    /// Largest |time − grid| in s.
    pub max_dev_s: f64,
    /// Whether the time steps are uniform (deviation <= 1 % of a step).
    pub uniform: bool,
    pub policy: String,
}

/// Picks rate and start: `DataRate` when the time column agrees with it (within
/// half a step), otherwise 1 / median time step. Non-uniform steps are reported,
/// not resampled. Rate in Hz, start in s.
pub fn time_base(mot: &Mot) -> MotTime {
    let t = &mot.time;
    let header_rate = mot.field("DataRate").and_then(|v| v.parse::<f64>().ok()).filter(|r| r.is_finite() && *r > 0.0);
    let first = t.iter().enumerate().find(|(_, v)| v.is_finite()).map(|(i, &v)| (i, v));
    let dev_for = |rate: f64, start: f64| {
        t.iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, v)| (v - (start + i as f64 / rate)).abs())
            .fold(0.0, f64::max)
    };
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).filter(|d| d.is_finite() && *d > 0.0).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps.get(steps.len() / 2).copied();
    let Some((i0, t0)) = first else {
        let rate = header_rate.unwrap_or(1.0);
        return MotTime {
            rate_hz: rate,
            start_s: 0.0,
            max_dev_s: 0.0,
            uniform: true,
            policy: match header_rate {
                Some(r) => format!("no time values; rate = DataRate {r} Hz"),
                None => "no time values and no DataRate: rate unknown, 1 Hz assumed".into(),
            },
        };
    };
    if let Some(r) = header_rate {
        let start = t0 - i0 as f64 / r;
        let dev = dev_for(r, start);
        if dev <= 0.5 / r {
            return MotTime {
                rate_hz: r,
                start_s: start,
                max_dev_s: dev,
                uniform: dev <= 0.01 / r,
                policy: format!("rate = DataRate {r} Hz (time column agrees within {dev:.3e} s)"),
            };
        }
    }
    match median {
        Some(dt) => {
            // 1 / median step; for uniform steps refined from the whole span (the
            // printed times are rounded), then snapped to whole Hz when within
            // 1e-9 or when that grid fits the times to 0.1 % of a step.
            let mut rate = 1.0 / dt;
            let last = t.iter().enumerate().rev().find(|(_, v)| v.is_finite()).map(|(i, &v)| (i, v));
            if let Some((i1, t1)) = last
                && i1 > i0
                && t1 > t0
                && dev_for(rate, t0 - i0 as f64 / rate) <= 0.01 / rate
            {
                rate = (i1 - i0) as f64 / (t1 - t0);
            }
            let k = rate.round();
            if k > 0.0 && ((rate - k).abs() <= 1e-9 * k || dev_for(k, t0 - i0 as f64 / k) <= 1e-3 / k) {
                rate = k;
            }
            let start = t0 - i0 as f64 / rate;
            let dev = dev_for(rate, start);
            let uniform = dev <= 0.01 / rate;
            let mut policy = format!("rate = 1 / median time step ({dt:.6e} s) = {rate} Hz");
            if let Some(r) = header_rate {
                policy.push_str(&format!("; header DataRate {r} Hz disagrees with the time column"));
            }
            if !uniform {
                policy
                    .push_str(&format!("; time steps are not uniform (largest deviation {dev:.4e} s), not resampled"));
            }
            MotTime { rate_hz: rate, start_s: start, max_dev_s: dev, uniform, policy }
        }
        None => {
            let rate = header_rate.unwrap_or(1.0);
            MotTime {
                rate_hz: rate,
                start_s: t0,
                max_dev_s: 0.0,
                uniform: true,
                policy: match header_rate {
                    Some(r) => format!("fewer than 2 increasing times; rate = DataRate {r} Hz"),
                    None => "fewer than 2 increasing times and no DataRate: rate unknown, 1 Hz assumed".into(),
                },
            }
        }
    }
}

/// Converts a table to a [`Recording`] with one stream `"table"`: one scalar
/// channel per column after time, kind/unit from [`column_kind`] (angles in rad,
/// converted from deg when `inDegrees=yes`; translations m; forces N; moments N·m);
/// rate in Hz and start in s from [`time_base`].
pub fn to_recording(mot: &Mot, file: &str) -> Recording {
    let tb = time_base(mot);
    let n = mot.n_rows();
    let mut ts = TimeSeries::new("table", tb.rate_hz, tb.start_s, n);
    let names: Vec<String> = mot.columns.iter().skip(1).cloned().collect();
    let (names, renamed) = unique_names(&names);
    let mut kinds: Vec<(ChannelKind, Vec<String>)> = Vec::new();
    let mut converted = 0;
    for (j, name) in names.iter().enumerate() {
        let k = column_kind(name, mot.in_degrees);
        let col = mot.data.get(j + 1).map(|c| c.as_slice()).unwrap_or(&[]);
        let v: Vec<f64> = (0..n).map(|i| col.get(i).map(|x| x * k.factor).unwrap_or(f64::NAN)).collect();
        converted += usize::from(k.factor != 1.0);
        match kinds.iter_mut().find(|(kk, _)| *kk == k.kind) {
            Some((_, list)) => list.push(name.clone()),
            None => kinds.push((k.kind, vec![name.clone()])),
        }
        ts.push(Channel::scalar(name.clone(), k.kind, k.unit, k.source_unit, v));
    }
    let kind_name = match mot.kind {
        MotKind::Mot => "MOT",
        MotKind::Sto => "STO",
    };
    let version = mot.field("version").unwrap_or("absent").to_string();
    let in_deg = match mot.in_degrees {
        Some(true) => "yes",
        Some(false) => "no",
        None => "absent",
    };
    let time_label = mot.columns.first().cloned().unwrap_or_default();
    ts.provenance.push(format!(
        "read {file}: OpenSim {kind_name} (version {version}, inDegrees {in_deg}), {} columns x {n} rows",
        mot.columns.len()
    ));
    ts.provenance.push(format!("time: {} (from column {time_label:?})", tb.policy));
    if converted > 0 {
        ts.provenance.push(format!("{converted} columns converted deg -> rad (inDegrees=yes)"));
    }
    ts.provenance.push("column kinds by name (moment/torque, COP, force, translation _tx/_ty/_tz, angle)".into());
    if mot.n_nan > 0 {
        ts.provenance.push(format!("{} missing or unparseable cells -> NaN", mot.n_nan));
    }
    if renamed > 0 {
        ts.provenance.push(format!("{renamed} repeated column names made unique with _2, _3, ..."));
    }
    for (k, v) in &mot.header_fields {
        ts.meta.insert(format!("mot.{k}"), v.clone());
    }
    ts.meta.insert("source_format".into(), kind_name.into());

    let declared = |keys: [&str; 2]| {
        keys.iter().find_map(|k| mot.field(k)).map(|v| v.to_string()).unwrap_or_else(|| "absent".into())
    };
    let mut facts: Vec<(String, String)> = vec![
        ("format".into(), kind_name.into()),
        ("file".into(), file.to_string()),
        ("name".into(), mot.name.clone().unwrap_or_else(|| "absent".into())),
        ("version".into(), version),
        ("inDegrees".into(), in_deg.into()),
        ("rows".into(), format!("header {}, table {n}", declared(["nRows", "datarows"]))),
        ("columns".into(), format!("header {}, table {}", declared(["nColumns", "datacolumns"]), mot.columns.len())),
        ("time column".into(), time_label.clone()),
        ("DataRate".into(), mot.field("DataRate").unwrap_or("absent").to_string()),
        ("time".into(), tb.policy.clone()),
        ("rate".into(), format!("{} Hz, start {} s", tb.rate_hz, tb.start_s)),
        ("uniform time".into(), format!("{} (largest deviation {:.3e} s)", tb.uniform, tb.max_dev_s)),
        ("delimiter".into(), mot.delimiter.as_str().into()),
        (
            "cells".into(),
            format!(
                "{} NaN values: {} NaN tokens, {} empty, {} absent (short rows), {} unparseable",
                mot.n_nan, mot.n_nan_tokens, mot.n_blank_cells, mot.n_absent_cells, mot.n_unparseable
            ),
        ),
        ("ragged rows".into(), mot.n_ragged_rows.to_string()),
        ("line endings".into(), mot.line_endings.clone()),
    ];
    if !time_label.eq_ignore_ascii_case("time") {
        facts.push(("time column note".into(), format!("first column {time_label:?} taken as time (s)")));
    }
    for (k, list) in &kinds {
        facts.push((format!("{} columns", k.as_str()), format!("{}: {}", list.len(), list.join(", "))));
    }
    if !mot.unparseable_examples.is_empty() {
        facts.push(("unparseable cells".into(), mot.unparseable_examples.join("; ")));
    }
    Recording { format: kind_name.into(), source: file.to_string(), facts, streams: vec![ts] }
}

/// Parses and converts a table (see [`parse`], [`to_recording`]): angles in rad,
/// translations m, forces N, moments N·m, time s, rate Hz.
pub fn read(bytes: &[u8], file: &str) -> Result<Recording, ReadError> {
    Ok(to_recording(&parse(bytes, file)?, file))
}

/// A number as text that parses back to the same f64 (shortest round-trip form;
/// exponent form for very small or large magnitudes; `NaN`, `inf`, `-inf`).
fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v == 0.0 || (1e-4..1e15).contains(&v.abs()) || v.is_infinite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

fn clean_label(s: &str, fallback: String) -> String {
    let t: String = s.chars().map(|c| if matches!(c, '\t' | '\r' | '\n') { '_' } else { c }).collect();
    let t = t.trim().to_string();
    if t.is_empty() { fallback } else { t }
}

/// Writes an OpenSim version=1 `.mot`/`.sto` table (the layout of OpenSim's IK
/// output): the table `name`, `version=1`, `nRows`, `nColumns` (time included),
/// `inDegrees=yes|no`, a blank line, the "Units are S.I. units" and "Angles are
/// in degrees/radians" lines, a blank line, `endheader`, the tab-separated labels
/// `time <columns...>`, then one row per time. `time` in s; the values are written
/// as given (convert rad → deg yourself when `in_degrees`), with full precision;
/// a column shorter than `time` is padded with NaN. Tabs and line ends in names
/// become `_`.
pub fn write_mot(name: &str, in_degrees: bool, time: &[f64], columns: &[(&str, &[f64])]) -> String {
    let name = clean_label(name, "propel".into());
    let mut out = String::new();
    out.push_str(&format!(
        "{name}\nversion=1\nnRows={}\nnColumns={}\ninDegrees={}\n\n",
        time.len(),
        columns.len() + 1,
        if in_degrees { "yes" } else { "no" }
    ));
    out.push_str("Units are S.I. units (second, meters, Newtons, ...)\n");
    out.push_str(if in_degrees { "Angles are in degrees.\n" } else { "Angles are in radians.\n" });
    out.push_str("\nendheader\ntime");
    for (j, (label, _)) in columns.iter().enumerate() {
        out.push('\t');
        out.push_str(&clean_label(label, format!("column{}", j + 2)));
    }
    out.push('\n');
    for (i, t) in time.iter().enumerate() {
        out.push_str(&fmt_num(*t));
        for (_, values) in columns {
            out.push('\t');
            out.push_str(&fmt_num(values.get(i).copied().unwrap_or(f64::NAN)));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::Samples;

    /// A small IK-style file: CRLF, free text in the header, a NaN token, an empty
    /// cell, a short row.
    const IK: &str = "Coordinates\r\nversion=1\r\nnRows=4\r\nnColumns=4\r\ninDegrees=yes\r\n\r\n\
        Units are S.I. units (second, meters, Newtons, ...)\r\nAngles are in degrees.\r\n\r\nendheader\r\n\
        time\tpelvis_tilt\tpelvis_tx\tknee_angle_r\r\n\
        0.00\t90\t0.5\t-45\r\n0.01\t180\t0.6\tnan\r\n0.02\t\t0.7\t30\r\n0.03\t-90\t0.8\r\n";

    fn scalars(ts: &TimeSeries, name: &str) -> Vec<f64> {
        match &ts.channel(name).unwrap().samples {
            Samples::Scalar(v) => v.clone(),
            Samples::Point(_) => panic!("scalar expected"),
        }
    }

    #[test]
    fn ik_file_header_and_values() {
        let m = parse(IK.as_bytes(), "ik.mot").unwrap();
        assert_eq!(m.kind, MotKind::Mot);
        assert_eq!(m.line_endings, "CRLF");
        assert_eq!(m.header_lines.len(), 9);
        assert_eq!(m.name.as_deref(), Some("Coordinates"));
        let keys: Vec<&str> = m.header_fields.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, ["version", "nRows", "nColumns", "inDegrees"]);
        assert_eq!(m.in_degrees, Some(true));
        assert_eq!(m.columns, ["time", "pelvis_tilt", "pelvis_tx", "knee_angle_r"]);
        assert_eq!(m.time, [0.0, 0.01, 0.02, 0.03]);
        assert_eq!(m.data[1][1], 180.0);
        assert_eq!((m.n_nan, m.n_nan_tokens, m.n_blank_cells, m.n_absent_cells), (3, 1, 1, 1));
        assert_eq!(m.n_ragged_rows, 1);
        assert_eq!(m.row_field_counts, [4, 3]);
    }

    /// Header lines with trailing tabs and blanks (as some exporters write them)
    /// are kept without them; the fields and the table name are unaffected.
    #[test]
    fn header_lines_are_trimmed_of_trailing_tabs() {
        let f = "Coordinates\t\t\nversion=1\t\nnRows=2 \t\nnColumns=2\t\t\ninDegrees=no\t \n\t\n\
            Units are S.I. units\t\nendheader\t\ntime\tq\n0\t1\n0.01\t2\n";
        let m = parse(f.as_bytes(), "t.mot").unwrap();
        assert_eq!(
            m.header_lines,
            ["Coordinates", "version=1", "nRows=2", "nColumns=2", "inDegrees=no", "", "Units are S.I. units"]
        );
        let fields: Vec<(&str, &str)> = m.header_fields.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        assert_eq!(fields, [("version", "1"), ("nRows", "2"), ("nColumns", "2"), ("inDegrees", "no")]);
        assert_eq!((m.name.as_deref(), m.in_degrees), (Some("Coordinates"), Some(false)));
        assert_eq!(m.data[1], [1.0, 2.0]);
    }

    /// OpenSim's test resources have header lines in double quotes
    /// (`"nColumns=7"`, `"endheader"`); OpenSim reads them, so does this reader.
    #[test]
    fn quoted_header_lines_are_read_like_opensim() {
        let f = "\"Coordinates\"\n\"version=1\"\n\"nRows=2\"\n\"nColumns=3\"\n\"inDegrees=yes\"\n\
            \"endheader\"\ntime\tknee_angle_r\tpelvis_tx\n0\t90\t0.5\n0.01\t45\t0.6\n";
        let m = parse(f.as_bytes(), "q.sto").unwrap_or_else(|e| panic!("{e}"));
        let fields: Vec<(&str, &str)> = m.header_fields.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        assert_eq!(fields, [("version", "1"), ("nRows", "2"), ("nColumns", "3"), ("inDegrees", "yes")]);
        assert_eq!((m.name.as_deref(), m.in_degrees), (Some("Coordinates"), Some(true)));
        assert_eq!(m.columns, ["time", "knee_angle_r", "pelvis_tx"]);
        assert_eq!((m.label_line, m.n_rows()), (7, 2));
        let rec = to_recording(&m, "q.sto");
        let ts = rec.stream("table").unwrap();
        assert!((scalars(ts, "knee_angle_r")[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        // A lone quote is not a pair: the line is kept as written.
        assert_eq!(header_text("\"endheader"), "\"endheader");
        assert_eq!(header_text("  \" nRows=2 \"\t"), "nRows=2");
    }

    #[test]
    fn ik_recording_converts_angles_not_translations() {
        let rec = read(IK.as_bytes(), "ik.mot").unwrap();
        let ts = rec.stream("table").unwrap();
        assert_eq!((ts.len, ts.rate_hz, ts.start_s), (4, 100.0, 0.0));
        let tilt = ts.channel("pelvis_tilt").unwrap();
        assert_eq!((tilt.kind, tilt.unit.as_str(), tilt.source_unit.as_str()), (ChannelKind::Angle, "rad", "deg"));
        let v = scalars(ts, "pelvis_tilt");
        assert!((v[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15 && (v[1] - std::f64::consts::PI).abs() < 1e-15);
        assert!(v[2].is_nan());
        let tx = ts.channel("pelvis_tx").unwrap();
        assert_eq!((tx.kind, tx.unit.as_str()), (ChannelKind::Other, "m"));
        assert_eq!(scalars(ts, "pelvis_tx"), [0.5, 0.6, 0.7, 0.8]);
        assert!(scalars(ts, "knee_angle_r")[3].is_nan());
    }

    #[test]
    fn simm_header_and_space_padded_cells() {
        let f = "name grfs.sto\ndatacolumns 4\ndatarows 2\nrange 0.000000 0.500000\nendheader\n\
            \x20     time\t    f1_1\t    p1_1\t    m1_3\t\n\
            \x20  0.0000\t  1.5000\t 900.00\t -868.1\t\n\x20  0.5000\t  2.5000\t 901.00\t -741.5\t\n";
        let m = parse(f.as_bytes(), "grfs.sto").unwrap();
        assert_eq!(m.kind, MotKind::Sto);
        assert_eq!(m.field("datarows"), Some("2"));
        assert_eq!(m.field("range"), Some("0.000000 0.500000"));
        assert_eq!(m.name.as_deref(), Some("grfs.sto"));
        assert_eq!(m.columns, ["time", "f1_1", "p1_1", "m1_3"]);
        assert_eq!(m.row_field_counts, [4]);
        assert_eq!(m.data[3], [-868.1, -741.5]);
        let rec = to_recording(&m, "grfs.sto");
        let ts = &rec.streams[0];
        assert_eq!(ts.rate_hz, 2.0);
        assert_eq!(ts.channel("f1_1").unwrap().kind, ChannelKind::Force);
        assert_eq!(ts.channel("m1_3").unwrap().kind, ChannelKind::Moment);
        assert_eq!(ts.channel("p1_1").unwrap().unit, "m");
    }

    #[test]
    fn column_kinds_follow_the_documented_rules() {
        let k = |n: &str, d| column_kind(n, d).kind;
        assert_eq!(k("Fx1", None), ChannelKind::Force);
        assert_eq!(k("ground_force_vy", None), ChannelKind::Force);
        assert_eq!(k("pelvis_tx_force", Some(false)), ChannelKind::Force);
        assert_eq!(k("hip_flexion_r_moment", Some(false)), ChannelKind::Moment);
        assert_eq!(k("ground_torque_x", None), ChannelKind::Moment);
        assert_eq!(k("Mz2", None), ChannelKind::Moment);
        assert_eq!(column_kind("ground_force_px", None).unit, "m");
        assert_eq!(k("hip_flexion_r", Some(true)), ChannelKind::Angle);
        assert_eq!(k("hip_flexion_r", None), ChannelKind::Other);
        assert_eq!(k("/jointset/hip_r/hip_flexion_r/speed", Some(false)), ChannelKind::AngularVelocity);
        assert_eq!(k("/jointset/ground_pelvis/pelvis_tx/speed", Some(false)), ChannelKind::Velocity);
        assert_eq!(column_kind("/jointset/ground_pelvis/pelvis_ty/value", Some(true)).factor, 1.0);
        assert_eq!(k("/forceset/soleus_r/activation", Some(false)), ChannelKind::Other);
    }

    #[test]
    fn data_rate_disagreeing_with_time_uses_median_step() {
        let f = "DataRate=2000.000000\nDataType=double\nversion=3\nendheader\ntime\tFx1\n0\t1\n0.5\t2\n1.0\t3\n";
        let m = parse(f.as_bytes(), "a.sto").unwrap();
        let tb = time_base(&m);
        assert_eq!(tb.rate_hz, 2.0);
        assert!(tb.policy.contains("disagrees"));
        let f = f.replace("DataRate=2000.000000", "DataRate=2");
        assert!(time_base(&parse(f.as_bytes(), "a.sto").unwrap()).policy.starts_with("rate = DataRate"));
        let nonuni = "endheader\ntime\ta\n0\t1\n0.1\t1\n0.2\t1\n0.35\t1\n";
        let tb = time_base(&parse(nonuni.as_bytes(), "s.sto").unwrap());
        assert!(!tb.uniform && (tb.rate_hz - 10.0).abs() < 1e-9);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse(b"version=1\nnRows=2\ntime\ta\n0\t1\n", "x.mot").unwrap_err();
        assert!(e.message.contains("endheader"), "{e}");
        let e = parse(b"version=1\nendheader\n\n", "x.mot").unwrap_err();
        assert_eq!(e.at, "line 3");
    }

    #[test]
    fn writer_round_trips_through_the_reader() {
        let time = [0.0, 1.0 / 60.0, 2.0 / 60.0];
        let hip = [10.329_959_88, -1.0e-7, f64::NAN];
        let tau = [1.0e20, -12.5, 0.1 + 0.2];
        let text = write_mot("Coordinates", true, &time, &[("hip_flexion_r", &hip), ("hip\tflexion_r_moment", &tau)]);
        let m = parse(text.as_bytes(), "rt.mot").unwrap();
        assert_eq!(m.columns, ["time", "hip_flexion_r", "hip_flexion_r_moment"]);
        assert_eq!(m.field("nRows"), Some("3"));
        assert_eq!(m.field("nColumns"), Some("3"));
        assert_eq!(m.in_degrees, Some(true));
        assert_eq!(m.time, time);
        assert_eq!(m.data[1][..2], hip[..2]);
        assert!(m.data[1][2].is_nan());
        assert_eq!(m.data[2], tau);
        assert_eq!((m.n_ragged_rows, m.n_unparseable), (0, 0));
    }

    #[test]
    fn writer_header_has_the_shape_of_opensim_ik_output() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/conformance/files/mot/opensim/gait10dof18musc_ik_CRLF_line_ending.mot");
        let Ok(b) = std::fs::read(&p) else {
            eprintln!("skipped: {} not available", p.display());
            return;
        };
        let theirs = parse(&b, "gait.mot").unwrap();
        let cols: Vec<&str> = theirs.columns.iter().skip(1).map(|s| s.as_str()).collect();
        let data: Vec<(&str, &[f64])> =
            cols.iter().zip(theirs.data.iter().skip(1)).map(|(c, d)| (*c, d.as_slice())).collect();
        let ours = parse(write_mot("Coordinates", true, &theirs.time, &data).as_bytes(), "ours.mot").unwrap();
        assert_eq!(ours.header_lines, theirs.header_lines);
        assert_eq!(ours.header_fields, theirs.header_fields);
        assert_eq!(ours.columns, theirs.columns);
        assert_eq!(ours.data, theirs.data);
    }

    #[test]
    fn prefixes_and_mutations_never_panic() {
        let bytes = IK.as_bytes();
        for end in 0..=bytes.len() {
            let _ = read(&bytes[..end], "p.mot");
        }
        let mut state: u64 = 0x2545_F491_4F6C_DD1D;
        for _ in 0..2000 {
            let mut b = bytes.to_vec();
            for _ in 0..4 {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let pos = (state >> 33) as usize % b.len();
                let choices = b"\t\r\n0123456789.eE-+Na= endheader";
                b[pos] = choices[(state >> 20) as usize % choices.len()];
            }
            let _ = read(&b, "m.sto");
        }
    }
}
