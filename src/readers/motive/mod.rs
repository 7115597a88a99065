//! OptiTrack Motive CSV exports (written for format version 1.23; other 1.x versions with the same
//! layout are read too, and the version is reported).
//!
//! Layout handled:
//!
//! * Line 1: `key,value` pairs (`Format Version`, `Take Name`, `Take Notes`, `Capture Frame Rate`,
//!   `Export Frame Rate`, `Capture Start Time`, `Total Frames in Take`, `Total Exported Frames`,
//!   `Rotation Type`, `Length Units`, `Coordinate Space`, ...). Pairs with an empty key are skipped
//!   (some exports pad the line with commas). The order is kept.
//! * One or more blank lines (a line of only commas counts as blank).
//! * Labelled header rows whose first cell is empty and whose second cell names the row: `Type`,
//!   `Name`, `ID` (any order; `Type` and `Name` are required, other labels are kept).
//! * The group row (first two cells empty): `Rotation`, `Position`, `Mean Marker Error`,
//!   `Marker Quality`, ...
//! * The axis row, starting with `Frame`, then the time label (`Time (Seconds)`), then the axis of
//!   each column (`X`, `Y`, `Z`, `W`, or empty for scalar groups such as `Mean Marker Error`).
//!   Header rows may be ragged (the axis row is often one cell short); missing cells are empty.
//! * Data rows: frame number, time in s, then one cell per column. Blank cells are missing data
//!   (NaN); cells absent from a short row are missing too (counted apart). CRLF or LF.
//!   Fields may be quoted (`"C3500"`), with `""` for a quote inside.
//!
//! Columns are grouped into assets: consecutive columns with the same type, name and ID. Asset
//! types: `Marker`, `Rigid Body`, `Rigid Body Marker`, `Bone`, `Bone Marker`; any other type is
//! kept as [`AssetKind::Other`].
//!
//! Conversion ([`to_recording`]): one stream `"markers"`; positions in m (from `Length Units`:
//! Meters, Centimeters, Millimeters; if absent, metres are assumed and this is recorded). Motive's
//! default frame is Y up; its forward axis is configurable in Motive, so the caller passes the axis
//! map; without one, Y-up with X forward is assumed (identity, which is the ISB frame) and that
//! assumption is recorded. Rotations and marker errors are kept as scalar channels in the file's
//! frame (the axis map is not applied to them).

use std::collections::BTreeMap;

use crate::readers::ReadError;
use crate::series::{AxisMap, Channel, ChannelKind, ISB_FRAME, Recording, TimeSeries};

#[cfg(test)]
mod tests;

/// What an asset is, from the `Type` header row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AssetKind {
    Marker,
    RigidBody,
    RigidBodyMarker,
    Bone,
    BoneMarker,
    /// Any other type text, as written.
    Other(String),
}

impl AssetKind {
    fn from_type(t: &str) -> AssetKind {
        match t.trim().to_ascii_lowercase().as_str() {
            "marker" => AssetKind::Marker,
            "rigid body" => AssetKind::RigidBody,
            "rigid body marker" => AssetKind::RigidBodyMarker,
            "bone" => AssetKind::Bone,
            "bone marker" => AssetKind::BoneMarker,
            _ => AssetKind::Other(t.trim().to_string()),
        }
    }
}

/// One data column of an asset.
#[derive(Debug, Clone, PartialEq)]
pub struct AssetColumn {
    /// 0-based column index in the file (0 = Frame, 1 = Time).
    pub index: usize,
    /// Group row text (`Position`, `Rotation`, `Mean Marker Error`, ...).
    pub group: String,
    /// Axis row text (`X`, `Y`, `Z`, `W` or empty).
    pub axis: String,
    /// One value per data row, in the file's units; NaN where the cell is blank or absent.
    pub values: Vec<f64>,
}

/// Consecutive columns with the same type, name and ID.
#[derive(Debug, Clone, PartialEq)]
pub struct Asset {
    pub kind: AssetKind,
    /// `Type` row text as written (`Marker`, `Rigid Body`, ...).
    pub type_name: String,
    pub name: String,
    /// `ID` row text (quotes removed); empty if the file has no ID row.
    pub id: String,
    /// 0-based file column of the first column.
    pub first_column: usize,
    pub columns: Vec<AssetColumn>,
}

impl Asset {
    /// Whether every column of the asset has a value in data row `row`.
    pub fn present(&self, row: usize) -> bool {
        self.columns.iter().all(|c| c.values.get(row).is_some_and(|v| v.is_finite()))
    }
    /// Number of data rows where every column of the asset has a value.
    pub fn n_present_rows(&self) -> usize {
        let n = self.columns.first().map_or(0, |c| c.values.len());
        (0..n).filter(|&r| self.present(r)).count()
    }
    /// First data row (0-based) where every column has a value.
    pub fn first_present(&self) -> Option<usize> {
        let n = self.columns.first().map_or(0, |c| c.values.len());
        (0..n).find(|&r| self.present(r))
    }
    /// Columns of a group (case-insensitive), in file order.
    pub fn group(&self, group: &str) -> Vec<&AssetColumn> {
        self.columns.iter().filter(|c| c.group.eq_ignore_ascii_case(group)).collect()
    }
}

/// A parsed Motive CSV export, values as in the file (file length units, degrees for Euler angles).
#[derive(Debug, Clone, PartialEq)]
pub struct Motive {
    /// Line-1 `key,value` pairs in file order.
    pub metadata: Vec<(String, String)>,
    pub assets: Vec<Asset>,
    /// Frame number of each data row.
    pub frames: Vec<i64>,
    /// Time of each data row in s (the file's `Time (Seconds)` column).
    pub times: Vec<f64>,
    /// Number of columns of the header (Frame and Time included).
    pub n_columns: usize,
    /// Number of lines before the first data row (blank lines included).
    pub n_header_lines: usize,
    /// Labels of the labelled header rows in file order (`Type`, `Name`, `ID`, ...).
    pub header_rows: Vec<String>,
    /// The axis row as written (starts with `Frame`, then the time label).
    pub axis_row: Vec<String>,
    /// Blank cells in data rows (an empty field between separators).
    pub n_blank_cells: usize,
    /// Cells missing because a data row had fewer fields than the header.
    pub n_absent_cells: usize,
    /// Cells holding a non-finite number (`NaN`, `inf`), stored as NaN.
    pub n_nonfinite_cells: usize,
    /// Distinct field counts of the data rows, ascending.
    pub row_field_counts: Vec<usize>,
    /// Blank lines skipped between data rows (trailing ones included).
    pub n_blank_data_lines: usize,
    /// "CRLF", "LF", "mixed" or "none".
    pub line_endings: String,
    /// Frame rate in Hz and where it came from.
    pub rate_hz: f64,
    pub rate_source: String,
    /// Factor from the file's length unit to m, the unit text, and whether it was assumed.
    pub length_to_m: f64,
    pub length_unit: String,
    pub length_unit_assumed: bool,
    /// Places where consecutive frame numbers do not increase by 1.
    pub n_frame_gaps: usize,
}

impl Motive {
    /// Metadata value for a key (exact match), if present.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
    /// Number of data rows.
    pub fn n_rows(&self) -> usize {
        self.frames.len()
    }
    /// The column at 0-based file index `index` (2 or more), if any.
    pub fn column(&self, index: usize) -> Option<(&Asset, &AssetColumn)> {
        self.assets.iter().find_map(|a| a.columns.iter().find(|c| c.index == index).map(|c| (a, c)))
    }
}

/// Splits bytes into lines: (1-based line number, text without terminator, had CR).
fn split_lines(text: &str) -> Vec<(usize, &str, bool)> {
    let mut out = Vec::new();
    if text.is_empty() {
        return out;
    }
    let mut n = 0;
    for raw in text.split_inclusive('\n') {
        n += 1;
        let (body, cr) = match raw.strip_suffix('\n') {
            Some(b) => match b.strip_suffix('\r') {
                Some(bb) => (bb, true),
                None => (b, false),
            },
            None => (raw.strip_suffix('\r').unwrap_or(raw), false),
        };
        out.push((n, body, cr));
    }
    out
}

fn line_endings(text: &str) -> String {
    let n_lf = text.matches('\n').count();
    let n_crlf = text.matches("\r\n").count();
    match (n_lf, n_crlf) {
        (0, _) => "none".into(),
        (a, b) if a == b => "CRLF".into(),
        (_, 0) => "LF".into(),
        _ => "mixed".into(),
    }
}

/// Splits one CSV line on commas, honouring double quotes (`""` inside quotes is a quote).
/// Errors (in `file`, at line `line_no`): an unterminated double quote.
fn split_csv(line: &str, file: &str, line_no: usize) -> Result<Vec<String>, ReadError> {
    if !line.contains('"') {
        return Ok(line.split(',').map(str::to_string).collect());
    }
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut in_quotes = false;
    let mut at_field_start = true;
    while let Some(c) = chars.next() {
        if in_quotes {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    cur.push('"');
                    chars.next();
                } else {
                    in_quotes = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == ',' {
            out.push(std::mem::take(&mut cur));
            at_field_start = true;
            continue;
        } else if c == '"' && at_field_start && cur.trim().is_empty() {
            cur.clear();
            in_quotes = true;
        } else {
            cur.push(c);
        }
        at_field_start = false;
    }
    if in_quotes {
        return Err(ReadError::new(file, format!("line {line_no}"), "unterminated double quote"));
    }
    out.push(cur);
    Ok(out)
}

fn cell(cells: &[String], i: usize) -> &str {
    cells.get(i).map_or("", |s| s.trim())
}

fn parse_rate(m: &[(String, String)], key: &str, file: &str) -> Result<Option<f64>, ReadError> {
    match m.iter().find(|(k, _)| k == key) {
        None => Ok(None),
        Some((_, v)) if v.trim().is_empty() => Ok(None),
        Some((_, v)) => match v.trim().parse::<f64>() {
            Ok(r) if r.is_finite() && r > 0.0 => Ok(Some(r)),
            _ => Err(ReadError::new(file, "line 1", format!("{key} {v:?} is not a positive number (Hz)"))),
        },
    }
}

/// Parses a Motive CSV export. Values stay in the file's units; times in s; rate in Hz.
///
/// Errors (with line and column) on a missing header, a row that is not a data row, a frame or
/// time cell that is not a number, a cell that is neither blank nor a number, unknown length units,
/// or no way to find the frame rate.
pub fn parse(bytes: &[u8], file: &str) -> Result<Motive, ReadError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let text = String::from_utf8_lossy(bytes);
    let lines = split_lines(&text);
    let split = |n: usize, l: &str| split_csv(l, file, n);
    let mut it = lines.iter().peekable();

    // Line 1: key,value pairs.
    let Some(&(n1, l1, _)) = it.next() else {
        return Err(ReadError::new(file, "byte 0", "empty file; expected a Motive CSV header 'Format Version,...'"));
    };
    let c1 = split(n1, l1)?;
    if cell(&c1, 0) != "Format Version" {
        return Err(ReadError::new(
            file,
            format!("line {n1}"),
            format!("expected 'Format Version,<v>,...' key/value pairs, found {:?}", cell(&c1, 0)),
        ));
    }
    let mut metadata = Vec::new();
    for pair in c1.chunks(2) {
        let k = pair.first().map_or("", |s| s.trim());
        let v = pair.get(1).map_or("", |s| s.trim());
        if !k.is_empty() {
            metadata.push((k.to_string(), v.to_string()));
        }
    }

    // Header rows up to and including the axis row.
    let mut labelled: Vec<(String, Vec<String>)> = Vec::new();
    let mut group_row: Option<Vec<String>> = None;
    let mut axis_row: Option<Vec<String>> = None;
    let mut last_line = n1;
    for &(n, l, _) in it.by_ref() {
        last_line = n;
        let cells = split(n, l)?;
        if cells.iter().all(|c| c.trim().is_empty()) {
            continue;
        }
        let (a, b) = (cell(&cells, 0), cell(&cells, 1));
        if a.eq_ignore_ascii_case("frame") {
            axis_row = Some(cells.iter().map(|c| c.trim().to_string()).collect());
            break;
        } else if a.is_empty() && !b.is_empty() {
            labelled.push((b.to_string(), cells.iter().map(|c| c.trim().to_string()).collect()));
        } else if a.is_empty() && b.is_empty() {
            if group_row.is_some() {
                return Err(ReadError::new(file, format!("line {n}"), "second group row (first two cells empty)"));
            }
            group_row = Some(cells.iter().map(|c| c.trim().to_string()).collect());
        } else {
            return Err(ReadError::new(
                file,
                format!("line {n}"),
                format!(
                    "expected a Type/Name/ID row (',Type,...'), the group row (',,...') or the axis row ('Frame,...'), found {a:?}"
                ),
            ));
        }
    }
    let Some(axis_row) = axis_row else {
        return Err(ReadError::new(
            file,
            format!("line {last_line}"),
            "truncated header: no axis row starting with 'Frame' (expected Type, Name, ID, group and Frame/Time rows)",
        ));
    };
    let n_header_lines = last_line;
    let row_of = |label: &str| labelled.iter().find(|(k, _)| k.eq_ignore_ascii_case(label)).map(|(_, r)| r);
    let type_row =
        row_of("Type").ok_or_else(|| ReadError::new(file, format!("line {last_line}"), "no ',Type,...' header row"))?;
    let name_row =
        row_of("Name").ok_or_else(|| ReadError::new(file, format!("line {last_line}"), "no ',Name,...' header row"))?;
    let empty = Vec::new();
    let id_row = row_of("ID").unwrap_or(&empty);
    let group_row = group_row.unwrap_or_default();
    let header_rows: Vec<String> = labelled.iter().map(|(k, _)| k.clone()).collect();

    let g = |r: &Vec<String>, c: usize| r.get(c).cloned().unwrap_or_default();
    let mut n_columns =
        [type_row.len(), name_row.len(), id_row.len(), group_row.len(), axis_row.len()].into_iter().max().unwrap_or(0);
    while n_columns > 2 {
        let c = n_columns - 1;
        if [type_row, name_row, id_row, &group_row, &axis_row].iter().all(|r| g(r, c).is_empty()) {
            n_columns -= 1;
        } else {
            break;
        }
    }
    if n_columns < 2 {
        n_columns = 2;
    }

    // Assets: consecutive columns with the same type, name and ID.
    let mut assets: Vec<Asset> = Vec::new();
    for c in 2..n_columns {
        let (t, nm, id) = (g(type_row, c), g(name_row, c), g(id_row, c));
        let col = AssetColumn { index: c, group: g(&group_row, c), axis: g(&axis_row, c), values: Vec::new() };
        match assets.last_mut() {
            Some(a) if a.type_name == t && a.name == nm && a.id == id => a.columns.push(col),
            _ => assets.push(Asset {
                kind: AssetKind::from_type(&t),
                type_name: t,
                name: nm,
                id,
                first_column: c,
                columns: vec![col],
            }),
        }
    }

    // Data rows.
    let n_data_cols = n_columns - 2;
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); n_data_cols];
    let mut frames = Vec::new();
    let mut times = Vec::new();
    let (mut n_blank, mut n_absent, mut n_nonfinite, mut n_blank_lines) = (0usize, 0usize, 0usize, 0usize);
    let mut counts: Vec<usize> = Vec::new();
    for &(n, l, _) in it {
        let cells = split(n, l)?;
        if cells.iter().all(|c| c.trim().is_empty()) {
            n_blank_lines += 1;
            continue;
        }
        if !counts.contains(&cells.len()) {
            counts.push(cells.len());
        }
        let at = |c: usize| format!("line {n}, column {}", c + 1);
        let fr = cell(&cells, 0);
        let frame = match fr.parse::<i64>() {
            Ok(v) => v,
            Err(_) => match fr.parse::<f64>() {
                Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 => v as i64,
                _ => return Err(ReadError::new(file, at(0), format!("frame number expected, found {fr:?}"))),
            },
        };
        let ts = cell(&cells, 1);
        let time = match ts.parse::<f64>() {
            Ok(v) if v.is_finite() => v,
            _ => return Err(ReadError::new(file, at(1), format!("time in s expected, found {ts:?}"))),
        };
        for (k, col) in cols.iter_mut().enumerate() {
            let c = k + 2;
            let v = match cells.get(c).map(|s| s.trim()) {
                None => {
                    n_absent += 1;
                    f64::NAN
                }
                Some("") => {
                    n_blank += 1;
                    f64::NAN
                }
                Some(s) => match s.parse::<f64>() {
                    Ok(v) if v.is_finite() => v,
                    Ok(_) => {
                        n_nonfinite += 1;
                        f64::NAN
                    }
                    Err(_) => {
                        let (a, ac) = assets
                            .iter()
                            .find_map(|a| a.columns.iter().find(|x| x.index == c).map(|x| (a, x)))
                            .map_or((String::new(), String::new()), |(a, x)| {
                                (a.name.clone(), format!("{} {}", x.group, x.axis))
                            });
                        return Err(ReadError::new(
                            file,
                            at(c),
                            format!("number or blank expected for {a:?} {}, found {s:?}", ac.trim()),
                        ));
                    }
                },
            };
            col.push(v);
        }
        if let Some((c, s)) = cells.iter().enumerate().skip(n_columns).find(|(_, s)| !s.trim().is_empty()) {
            return Err(ReadError::new(
                file,
                at(c),
                format!("row has more fields than the {n_columns} header columns (found {:?})", s.trim()),
            ));
        }
        // Absent cells allocate without consuming input: bound them by the input size.
        if n_absent > bytes.len() {
            return Err(ReadError::new(file, format!("line {n}"), "too many short rows for the header width"));
        }
        frames.push(frame);
        times.push(time);
    }
    counts.sort_unstable();
    let mut it_cols = cols.into_iter();
    for a in &mut assets {
        for c in &mut a.columns {
            c.values = it_cols.next().unwrap_or_default();
        }
    }

    // Rate.
    let (rate_hz, rate_source) = if let Some(r) = parse_rate(&metadata, "Export Frame Rate", file)? {
        (r, "Export Frame Rate".to_string())
    } else if let Some(r) = parse_rate(&metadata, "Capture Frame Rate", file)? {
        (r, "Capture Frame Rate (no Export Frame Rate)".to_string())
    } else {
        let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0 && d.is_finite()).collect();
        d.sort_by(f64::total_cmp);
        match d.get(d.len() / 2) {
            Some(&step) if step > 0.0 => (1.0 / step, "median time step (no frame rate in the header)".to_string()),
            _ => {
                return Err(ReadError::new(
                    file,
                    "line 1",
                    "no Export Frame Rate or Capture Frame Rate, and too few rows to infer the rate",
                ));
            }
        }
    };

    // Length units.
    let (length_to_m, length_unit, length_unit_assumed) = match metadata.iter().find(|(k, _)| k == "Length Units") {
        None => (1.0, "Meters".to_string(), true),
        Some((_, v)) => {
            let f = match v.trim().to_ascii_lowercase().as_str() {
                "meters" | "meter" | "metres" | "m" => 1.0,
                "centimeters" | "centimeter" | "centimetres" | "cm" => 0.01,
                "millimeters" | "millimeter" | "millimetres" | "mm" => 0.001,
                _ => {
                    return Err(ReadError::new(
                        file,
                        "line 1",
                        format!("Length Units {v:?}: expected Meters, Centimeters or Millimeters"),
                    ));
                }
            };
            (f, v.clone(), false)
        }
    };
    let n_frame_gaps = frames.windows(2).filter(|w| w[0].checked_add(1) != Some(w[1])).count();

    Ok(Motive {
        metadata,
        assets,
        frames,
        times,
        n_columns,
        n_header_lines,
        header_rows,
        axis_row,
        n_blank_cells: n_blank,
        n_absent_cells: n_absent,
        n_nonfinite_cells: n_nonfinite,
        row_field_counts: counts,
        n_blank_data_lines: n_blank_lines,
        line_endings: line_endings(&text),
        rate_hz,
        rate_source,
        length_to_m,
        length_unit,
        length_unit_assumed,
        n_frame_gaps,
    })
}

fn unique_name(used: &mut BTreeMap<String, usize>, base: String, id: &str) -> String {
    let n = used.entry(base.clone()).or_insert(0);
    *n += 1;
    if *n == 1 {
        base
    } else if !id.is_empty() {
        format!("{base} [{id}]")
    } else {
        format!("{base} #{n}")
    }
}

/// Converts a parsed export to a [`Recording`] with one stream `"markers"`.
///
/// * Marker, rigid-body-marker, bone-marker assets and the `Position` of rigid bodies and bones:
///   one point channel each (kind Marker, name as in the file), in m, mapped to ISB with `axes`.
///   Without `axes`, Y up and X forward are assumed (identity) and this is recorded.
/// * Rotations: scalar channels of kind Other, kept in the file's frame (the axis map is not
///   applied): quaternions (Rotation Type `Quaternion`, or a `W` column) `<name>.qx/.qy/.qz/.qw`
///   (unit 1), otherwise Euler angles `<name>.rx/.ry/.rz` in
///   rad (converted from the file's degrees; the order is the `Rotation Type`).
/// * `Mean Marker Error` as `<name>.mean_marker_error` in m; `Marker Quality` as
///   `<name>.marker_quality` (unit 1); other groups as `<name>.<group>.<axis>` unchanged.
///
/// Rate: `m.rate_hz` (Export Frame Rate); start time: the first row's time in s.
pub fn to_recording(m: &Motive, file: &str, axes: Option<AxisMap>) -> Recording {
    let n = m.n_rows();
    let start = m.times.first().copied().unwrap_or(0.0);
    let mut ts = TimeSeries::new("markers", m.rate_hz, start, n);
    let map = axes.unwrap_or(AxisMap::IDENTITY);
    let s = m.length_to_m;
    let rot_type = m.meta("Rotation Type").unwrap_or("").to_string();
    let quaternion = rot_type.eq_ignore_ascii_case("quaternion");
    let mut used = BTreeMap::new();
    let mut skipped = Vec::new();
    let (mut any_quat, mut any_euler) = (false, false);
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let deg = std::f64::consts::PI / 180.0;
    for a in &m.assets {
        *counts.entry(a.type_name.clone()).or_insert(0) += 1;
        let mut groups: Vec<String> = Vec::new();
        for c in &a.columns {
            if !groups.iter().any(|g| g.eq_ignore_ascii_case(&c.group)) {
                groups.push(c.group.clone());
            }
        }
        for gname in groups {
            let cols = a.group(&gname);
            let axis = |ax: &str| cols.iter().find(|c| c.axis.eq_ignore_ascii_case(ax)).map(|c| &c.values);
            let lg = gname.to_ascii_lowercase();
            if lg == "position" {
                let (Some(x), Some(y), Some(z)) = (axis("X"), axis("Y"), axis("Z")) else {
                    skipped.push(format!("{} {} (Position lacks X, Y or Z)", a.type_name, a.name));
                    continue;
                };
                let v: Vec<[f64; 3]> = (0..n)
                    .map(|i| {
                        let p = [x.get(i), y.get(i), z.get(i)].map(|v| v.copied().unwrap_or(f64::NAN) * s);
                        if p.iter().all(|c| c.is_finite()) { map.apply(p) } else { [f64::NAN; 3] }
                    })
                    .collect();
                let name = unique_name(&mut used, a.name.clone(), &a.id);
                ts.push(Channel::point(name, ChannelKind::Marker, "m", &m.length_unit, v));
            } else if lg == "rotation" {
                // A W column means a quaternion whatever the header says.
                let is_q = quaternion || axis("W").is_some();
                any_quat |= is_q;
                any_euler |= !is_q;
                for c in &cols {
                    let ax = c.axis.to_ascii_lowercase();
                    let (suffix, unit, src, f) =
                        if is_q { (format!("q{ax}"), "1", "1", 1.0) } else { (format!("r{ax}"), "rad", "deg", deg) };
                    let name = unique_name(&mut used, format!("{}.{suffix}", a.name), &a.id);
                    let v = c.values.iter().map(|v| v * f).collect();
                    ts.push(Channel::scalar(name, ChannelKind::Other, unit, src, v));
                }
            } else {
                for c in &cols {
                    let (base, unit, src, f) = match lg.as_str() {
                        "mean marker error" => ("mean_marker_error".to_string(), "m", m.length_unit.as_str(), s),
                        "marker quality" => ("marker_quality".to_string(), "1", "1", 1.0),
                        _ if c.axis.is_empty() => (gname.clone(), "", "", 1.0),
                        _ => (format!("{gname}.{}", c.axis), "", "", 1.0),
                    };
                    let name = unique_name(&mut used, format!("{}.{base}", a.name), &a.id);
                    let v = c.values.iter().map(|v| v * f).collect();
                    ts.push(Channel::scalar(name, ChannelKind::Other, unit, src, v));
                }
            }
        }
    }
    ts.frame = ISB_FRAME.to_string();
    let axis_note = match axes {
        Some(a) => format!("axes mapped to ISB as given: {}", a.describe()),
        None => "axes assumed: Motive frame taken as Y up, X forward (identity to ISB); Motive's forward axis is \
                 configurable, pass an axis map if the lab differs"
            .to_string(),
    };
    ts.provenance.push(format!(
        "read {file} (OptiTrack Motive CSV, format version {})",
        m.meta("Format Version").unwrap_or("?")
    ));
    ts.provenance.push(format!(
        "positions scaled from {} to m (x{}){}",
        m.length_unit,
        s,
        if m.length_unit_assumed { " (no Length Units in the header: metres assumed)" } else { "" }
    ));
    ts.provenance.push(axis_note.clone());
    if any_quat || any_euler {
        ts.provenance.push(format!(
            "rotations (Rotation Type {}) kept in the file's frame, not axis-mapped{}",
            if rot_type.is_empty() { "not stated" } else { &rot_type },
            if any_euler { "; Euler angles converted deg -> rad" } else { "" }
        ));
    }
    ts.provenance.push(format!("rate {} Hz from {}", m.rate_hz, m.rate_source));
    if !skipped.is_empty() {
        ts.provenance.push(format!("skipped: {}", skipped.join("; ")));
    }
    ts.meta.insert("format".into(), "motive_csv".into());
    for (k, v) in &m.metadata {
        ts.meta.insert(format!("motive.{k}"), v.clone());
    }

    let mut facts: Vec<(String, String)> = Vec::new();
    let mut fact = |k: &str, v: String| facts.push((k.to_string(), v));
    fact("format", "OptiTrack Motive CSV".into());
    fact("format version", m.meta("Format Version").unwrap_or("?").into());
    if m.meta("Format Version") != Some("1.23") {
        fact("version note", "reader written for format version 1.23".into());
    }
    if let Some(t) = m.meta("Take Name") {
        fact("take name", t.into());
    }
    fact("rate", format!("{} Hz ({})", m.rate_hz, m.rate_source));
    if let Some(c) = m.meta("Capture Frame Rate") {
        fact("capture frame rate", c.into());
    }
    fact("rows", n.to_string());
    if let (Some(f0), Some(f1)) = (m.frames.first(), m.frames.last()) {
        fact("frames", format!("{f0}..{f1}"));
    }
    if let (Some(t0), Some(t1)) = (m.times.first(), m.times.last()) {
        fact("time", format!("{t0} s .. {t1} s"));
    }
    fact("duration", format!("{} s", ts.duration_s()));
    if m.n_frame_gaps > 0 {
        fact("frame gaps", format!("{} (rows kept in order, uniform time base assumed)", m.n_frame_gaps));
    }
    fact("length units", format!("{}{}", m.length_unit, if m.length_unit_assumed { " (assumed)" } else { "" }));
    fact("rotation type", if rot_type.is_empty() { "not stated".into() } else { rot_type.clone() });
    fact("coordinate space", m.meta("Coordinate Space").unwrap_or("not stated").into());
    fact("assets", counts.iter().map(|(k, v)| format!("{v} {k}")).collect::<Vec<_>>().join(", "));
    fact("columns", m.n_columns.to_string());
    fact("blank cells", m.n_blank_cells.to_string());
    if m.n_absent_cells > 0 {
        fact("absent cells (short rows)", m.n_absent_cells.to_string());
    }
    if m.n_nonfinite_cells > 0 {
        fact("non-finite cells", m.n_nonfinite_cells.to_string());
    }
    fact("line endings", m.line_endings.clone());
    fact("frame decision", axis_note);
    Recording { format: "motive_csv".into(), source: file.to_string(), facts, streams: vec![ts] }
}

/// Parses and converts in one step ([`parse`] then [`to_recording`]). Positions in m, times in s.
pub fn read(bytes: &[u8], file: &str, axes: Option<AxisMap>) -> Result<Recording, ReadError> {
    let m = parse(bytes, file)?;
    Ok(to_recording(&m, file, axes))
}
