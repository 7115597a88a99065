//! # Lever force CSV (propel format, version 1)
//!
//! A plain-text table, one sample per row, for a 6-axis force/torque sensor built into the handle
//! of a wheelchair propulsion lever, for example a Nitta IFS-67M25T50-140-ANA sampled at 100 Hz.
//! `propel` reads it with `readers::lever_force` and its synthetic-sample generator writes it.
//!
//! ## Example
//!
//! ```text
//! # sensor: Nitta IFS-67M25T50-140-ANA
//! # serial: 12345
//! # rate_hz: 100
//! # side: right
//! # frame: sensor +Z = lever x, sensor +X = lever y, sensor +Y = lever z
//! # event: start 0.50
//! time[s],Fx[N],Fy[N],Fz[N],Mx[N*m],My[N*m],Mz[N*m],lever_angle[deg],sync[V]
//! 0.00,1.2,35.0,-2.1,0.10,-0.02,0.31,-12.5,0.02
//! 0.01,1.3,36.2,-2.0,0.11,-0.02,0.33,-12.1,0.01
//! ```
//!
//! ## File
//!
//! * Text in UTF-8 (ASCII is fine); a UTF-8 byte-order mark is ignored. Lines end in LF or CRLF.
//! * Blank lines (only spaces or tabs) are ignored anywhere.
//! * Comment lines start with `#` (after optional spaces) and may appear anywhere.
//!
//! ## Metadata comments
//!
//! A comment of the form `# key: value` is metadata: the key is the text between `#` and the first
//! `:`, trimmed and compared without regard to letter case; the value is the rest of the line,
//! trimmed. A comment without `:` is ignored. Keys:
//!
//! | key | value | use |
//! |---|---|---|
//! | `sensor` | text, e.g. `Nitta IFS-67M25T50-140-ANA` | reported |
//! | `serial` | text | reported |
//! | `rate_hz` | positive number, sample rate in Hz | the series rate (else 1 / median time step) |
//! | `side` | `left` or `right` | which lever; reported, used by later stages |
//! | `frame` | text: how the sensor's own axes were mapped to the lever frame below | reported |
//! | `event` | `<name> <time_s>` | a named instant (below); may repeat |
//!
//! In an `event` value the name is everything before the last space-separated token and that token
//! is the time in s, on the clock of the time column (after unit conversion), e.g.
//! `# event: push start 1.25`.
//!
//! Any other key is kept as metadata and reported. A key other than `event` may appear only once.
//!
//! ## Header row
//!
//! The first line that is neither blank nor a comment is the header row. It names the columns, each
//! as `name[unit]` (spaces around the name and unit are allowed; the name is compared without regard
//! to letter case). A cell may be wrapped in double quotes, which are removed; there is no quoting
//! beyond that, so no cell may contain the separator.
//!
//! | column | required | units accepted (converted to) |
//! |---|---|---|
//! | `time` | yes | `s`, `ms` (s) |
//! | `Fx`, `Fy`, `Fz` | yes | `N`, `kN`, `kgf` (N; 1 kgf = 9.80665 N) |
//! | `Mx`, `My`, `Mz` | yes | `N*m`, `N·m`, `Nm`, `N*mm`, `Nmm`, `kgf*m` (N·m) |
//! | `lever_angle` | no (all missing if absent) | `deg`, `rad` (rad) |
//! | `sync` | no | `V`, `1` (kept) |
//!
//! Each column may appear once; the order is free. Other columns are allowed, ignored and listed in
//! the facts. Units are case-sensitive and must be written exactly as in the table.
//!
//! ## Separator and numbers
//!
//! * The separator is found from the header row (spaces and tabs at its ends ignored): a tab if the
//!   header contains one, else `;` if it contains one, else `,`.
//! * Numbers use `.` as decimal point; exponents (`1.5e-3`) are allowed. With the `;` or tab
//!   separator a `,` is accepted as the decimal point too (a cell with one `,` and no `.`), as
//!   spreadsheets in many locales write it. No thousands separators.
//! * Every data row has as many fields as the header. Empty fields at the end of the header or of a
//!   row (from a trailing separator) do not count.
//! * An empty cell, or `NaN` in any letter case, is a missing sample. The `time` cell must be present.
//! * `time` must increase strictly from row to row.
//!
//! ## Time base and rate
//!
//! The rate is `rate_hz` if given, else 1 / the median time step. The time column is not resampled:
//! the series takes the first time as its start and the rate as uniform. The reader reports the
//! largest deviation of a time step from the median step (as a fraction of the step) and, when it is
//! above 1 %, says that the time column is non-uniform and was not resampled. If `rate_hz` and the
//! median step disagree by more than 1 %, this is reported too. A file with a single row needs
//! `rate_hz`.
//!
//! ## Lever sensor frame
//!
//! Forces and moments are written in the **lever sensor frame**, not in the sensor's own axes; the
//! lab maps its sensor axes to this frame before writing (and may describe the mapping in `frame`).
//!
//! * Origin: the sensor's measurement centre (as calibrated by the manufacturer), on the long axis
//!   of the lever.
//! * `x`: along the lever's long axis, from the pivot towards the handle (up when the lever is
//!   vertical).
//! * `y`: perpendicular to `x` in the plane in which the lever swings, pointing the way the handle
//!   moves when `lever_angle` increases (forward, towards the front of the chair, when the lever is
//!   vertical).
//! * `z = x × y`: parallel to the pivot axis, pointing to the chair's **left**, for a left and for a
//!   right lever alike (right-handed frame).
//! * `lever_angle`: angle of the lever from vertical; 0 = lever vertical, positive = handle forward.
//!   It is a right-handed rotation about `+z`.
//!
//! In the chair's ISB frame (X forward, Y up, Z right), with θ = `lever_angle`:
//! `x = (sin θ, cos θ, 0)`, `y = (cos θ, −sin θ, 0)`, `z = (0, 0, −1)`.
//!
//! Sign of the loads: `Fx Fy Fz` is the force that the hand applies to the handle and `Mx My Mz`
//! the moment that the hand applies, about the sensor origin. Pushing the handle forward on a
//! vertical lever gives a positive `Fy`.
//!
//! ## `sync` column
//!
//! An optional trigger signal (volts, or `1` for a unitless 0/1 line). The reader adds an event
//! named `sync` at the first rising edge: the first sample whose value is at or above the threshold
//! half-way between the column's minimum and maximum while the previous sample is below it. The
//! event time is the time of that sample. No event is added if the column is constant.
//!
//! ## What the reader returns
//!
//! One stream `lever` with the channels `force` (N), `moment` (N·m) as 3-vectors in the lever
//! sensor frame, `lever_angle` (rad) and, if present, `sync` (V or 1), the events from the
//! comments plus `sync`, and facts (sensor, side, rate and its source, time-step jitter, unit
//! conversions, ignored columns, missing samples).
//!
//! ## Writing
//!
//! `write_csv` writes the metadata comments (in their order), one `# event:` line per event, and the
//! header `time[s],Fx[N],Fy[N],Fz[N],Mx[N*m],My[N*m],Mz[N*m]` followed by `lever_angle[rad]` (if the
//! data have an angle) and `sync[V]` or `sync[1]` (if present). Values are written in SI with the
//! shortest decimal text that reads back to the same number; missing samples are empty cells.

use crate::readers::ReadError;
use crate::series::{Channel, ChannelKind, Event, Recording, TimeSeries};

#[cfg(test)]
mod tests;

/// The frame string of the "lever" stream.
pub const LEVER_FRAME: &str = "lever sensor frame (x along the lever from pivot to handle, y forward in the swing \
                               plane at lever_angle 0, z = x × y along the pivot axis to the chair's left)";

const KGF: f64 = 9.80665;

/// A parsed lever force file, in SI units (s, N, N·m, rad).
#[derive(Debug, Clone, PartialEq)]
pub struct LeverForce {
    /// `# key: value` comments in file order (keys lower-case; `event` lines are in `events`).
    pub meta: Vec<(String, String)>,
    /// Time of each sample in s (file clock).
    pub time: Vec<f64>,
    /// Force applied by the hand on the handle, N, lever sensor frame.
    pub force: Vec<[f64; 3]>,
    /// Moment applied by the hand about the sensor origin, N·m, lever sensor frame.
    pub moment: Vec<[f64; 3]>,
    /// Lever angle in rad (0 = vertical, positive = handle forward); NaN if the file has none.
    pub lever_angle: Vec<f64>,
    /// Whether the file had a `lever_angle` column.
    pub has_lever_angle: bool,
    /// The `sync` column, as written (V or unitless).
    pub sync: Option<Vec<f64>>,
    /// Unit of `sync`: "V" or "1".
    pub sync_unit: String,
    /// Events from `# event:` comments, in file order (the `sync` edge is added by [`to_recording`]).
    pub events: Vec<Event>,
    /// (column, unit as written) for the columns read, in header order.
    pub units_source: Vec<(String, String)>,
    /// Field separator found from the header: ',', ';' or '\t'.
    pub separator: char,
    /// Number of cells read with a decimal comma.
    pub decimal_commas: usize,
    /// Header names of columns that were ignored.
    pub ignored_columns: Vec<String>,
    /// Missing cells (empty or NaN) in the columns read.
    pub n_missing: usize,
}

impl Default for LeverForce {
    fn default() -> Self {
        LeverForce {
            meta: Vec::new(),
            time: Vec::new(),
            force: Vec::new(),
            moment: Vec::new(),
            lever_angle: Vec::new(),
            has_lever_angle: false,
            sync: None,
            sync_unit: "V".into(),
            events: Vec::new(),
            units_source: Vec::new(),
            separator: ',',
            decimal_commas: 0,
            ignored_columns: Vec::new(),
            n_missing: 0,
        }
    }
}

/// The time base of a file: rate, where it came from, and how regular the time column is.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// Rate in Hz used for the series.
    pub rate_hz: f64,
    pub source: String,
    /// Median time step in s (NaN with fewer than two samples).
    pub median_step_s: f64,
    /// Largest |step - median| / median (0 with fewer than three samples).
    pub max_step_deviation: f64,
    /// Whether the steps deviate from the median by more than 1 %.
    pub non_uniform: bool,
    /// Relative difference between `rate_hz` from the comments and 1 / median step, when both exist.
    pub rate_vs_step: Option<f64>,
}

impl LeverForce {
    /// Metadata value for a (lower-case) key.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.meta.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// Rate and regularity of the time column (see the module docs). None when neither
    /// `rate_hz` nor two increasing time values give a rate.
    pub fn timing(&self) -> Option<Timing> {
        let mut steps: Vec<f64> = self.time.windows(2).map(|w| w[1] - w[0]).filter(|d| d.is_finite()).collect();
        steps.sort_by(f64::total_cmp);
        let median = match steps.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => steps[n / 2],
            n => 0.5 * (steps[n / 2 - 1] + steps[n / 2]),
        };
        let max_dev =
            if median > 0.0 { steps.iter().map(|d| (d - median).abs() / median).fold(0.0, f64::max) } else { 0.0 };
        let given = self.meta("rate_hz").and_then(|v| v.parse::<f64>().ok()).filter(|r| r.is_finite() && *r > 0.0);
        let from_step = (median.is_finite() && median > 0.0).then(|| 1.0 / median);
        let (rate_hz, source) = match (given, from_step) {
            (Some(r), _) => (r, "rate_hz comment".to_string()),
            (None, Some(r)) => (r, "1 / median time step (no rate_hz comment)".to_string()),
            (None, None) => return None,
        };
        let rate_vs_step = match (given, from_step) {
            (Some(g), Some(s)) => Some((g - s).abs() / s),
            _ => None,
        };
        Some(Timing {
            rate_hz,
            source,
            median_step_s: median,
            max_step_deviation: max_dev,
            non_uniform: max_dev > 0.01,
            rate_vs_step,
        })
    }
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Col {
    Time,
    F(usize),
    M(usize),
    Angle,
    Sync,
}

fn unit_factor(col: Col, unit: &str) -> Option<f64> {
    Some(match (col, unit) {
        (Col::Time, "s") => 1.0,
        (Col::Time, "ms") => 1e-3,
        (Col::F(_), "N") => 1.0,
        (Col::F(_), "kN") => 1e3,
        (Col::F(_), "kgf") => KGF,
        (Col::M(_), "N*m" | "N·m" | "Nm") => 1.0,
        (Col::M(_), "N*mm" | "Nmm") => 1e-3,
        (Col::M(_), "kgf*m") => KGF,
        (Col::Angle, "deg") => std::f64::consts::PI / 180.0,
        (Col::Angle, "rad") => 1.0,
        (Col::Sync, "V" | "1") => 1.0,
        _ => return None,
    })
}

fn accepted_units(col: Col) -> &'static str {
    match col {
        Col::Time => "s, ms",
        Col::F(_) => "N, kN, kgf",
        Col::M(_) => "N*m, N·m, Nm, N*mm, Nmm, kgf*m",
        Col::Angle => "deg, rad",
        Col::Sync => "V, 1",
    }
}

fn strip_quotes(s: &str) -> &str {
    let t = s.trim();
    t.strip_prefix('"').and_then(|x| x.strip_suffix('"')).map_or(t, str::trim)
}

/// Splits `name[unit]` into (name, Some(unit)), or (name, None) without brackets.
/// Errors (in `file` at `at`): a '[' without ']', or text after the unit.
fn name_unit(cell: &str, file: &str, at: &str) -> Result<(String, Option<String>), ReadError> {
    let c = strip_quotes(cell);
    match c.find('[') {
        None => Ok((c.to_string(), None)),
        Some(i) => {
            let rest = &c[i + 1..];
            let Some(j) = rest.find(']') else {
                return Err(ReadError::new(file, at, format!("{c:?}: '[' without ']'")));
            };
            if !rest[j + 1..].trim().is_empty() {
                return Err(ReadError::new(file, at, format!("{c:?}: text after the unit")));
            }
            Ok((c[..i].trim().to_string(), Some(rest[..j].trim().to_string())))
        }
    }
}

/// Parses a lever force CSV (format in the module docs). Results in s, N, N·m, rad.
///
/// Errors name the line (and column) of a bad comment value, a header without the required
/// columns or with an unknown unit, a row with the wrong number of fields, a cell that is not a
/// number, a missing or non-increasing time, or a file whose rate cannot be found.
pub fn parse(bytes: &[u8], file: &str) -> Result<LeverForce, ReadError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let text = String::from_utf8_lossy(bytes);
    let mut lf = LeverForce::default();
    let mut header: Option<Vec<Option<(Col, f64)>>> = None;
    let mut n_header_fields = 0usize;
    let mut last_line = 0usize;
    let mut sync_vals: Vec<f64> = Vec::new();
    let mut seen_keys: std::collections::HashSet<String> = std::collections::HashSet::new();
    for (i, raw) in text.split_inclusive('\n').enumerate() {
        let n = i + 1;
        last_line = n;
        let line = raw.strip_suffix('\n').unwrap_or(raw);
        let line = line.strip_suffix('\r').unwrap_or(line);
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(c) = t.strip_prefix('#') {
            let Some((k, v)) = c.split_once(':') else { continue };
            let (k, v) = (k.trim().to_ascii_lowercase(), v.trim().to_string());
            let at = format!("line {n}");
            match k.as_str() {
                "event" => {
                    let (name, time) =
                        v.rsplit_once(char::is_whitespace).map(|(a, b)| (a.trim(), b)).unwrap_or(("", ""));
                    let tv = time.parse::<f64>().ok().filter(|x| x.is_finite());
                    match (name.is_empty(), tv) {
                        (false, Some(time_s)) => lf.events.push(Event { name: name.to_string(), time_s }),
                        _ => {
                            return Err(ReadError::new(
                                file,
                                at,
                                format!("event {v:?}: expected '<name> <time in s>'"),
                            ));
                        }
                    }
                    continue;
                }
                "rate_hz" if !v.parse::<f64>().is_ok_and(|r| r.is_finite() && r > 0.0) => {
                    return Err(ReadError::new(file, at, format!("rate_hz {v:?}: expected a positive number (Hz)")));
                }
                "side" if !matches!(v.to_ascii_lowercase().as_str(), "left" | "right") => {
                    return Err(ReadError::new(file, at, format!("side {v:?}: expected left or right")));
                }
                _ => {}
            }
            if !seen_keys.insert(k.clone()) {
                return Err(ReadError::new(file, at, format!("duplicate key {k:?}")));
            }
            let v = if k == "side" { v.to_ascii_lowercase() } else { v };
            lf.meta.push((k, v));
            continue;
        }
        match &header {
            None => {
                lf.separator = if t.contains('\t') {
                    '\t'
                } else if t.contains(';') {
                    ';'
                } else {
                    ','
                };
                let cells: Vec<&str> = line.split(lf.separator).collect();
                // Empty cells at the end (a trailing separator) do not count.
                n_header_fields = cells.iter().rposition(|c| !strip_quotes(c).is_empty()).map_or(0, |p| p + 1);
                let mut cols = Vec::with_capacity(cells.len());
                let mut seen: Vec<Col> = Vec::new();
                for (ci, cell) in cells.iter().enumerate() {
                    let at = format!("line {n}, column {}", ci + 1);
                    let (name, unit) = name_unit(cell, file, &at)?;
                    let col = match name.to_ascii_lowercase().as_str() {
                        "time" => Col::Time,
                        "fx" => Col::F(0),
                        "fy" => Col::F(1),
                        "fz" => Col::F(2),
                        "mx" => Col::M(0),
                        "my" => Col::M(1),
                        "mz" => Col::M(2),
                        "lever_angle" => Col::Angle,
                        "sync" => Col::Sync,
                        _ => {
                            if !name.is_empty() || unit.is_some() {
                                lf.ignored_columns.push(strip_quotes(cell).to_string());
                            }
                            cols.push(None);
                            continue;
                        }
                    };
                    if seen.contains(&col) {
                        return Err(ReadError::new(file, at, format!("column {name:?} appears twice")));
                    }
                    seen.push(col);
                    let Some(unit) = unit else {
                        return Err(ReadError::new(
                            file,
                            at,
                            format!("{name:?} needs a unit in brackets, e.g. {name}[...] ({})", accepted_units(col)),
                        ));
                    };
                    let Some(fac) = unit_factor(col, &unit) else {
                        return Err(ReadError::new(
                            file,
                            at,
                            format!("unit {unit:?} of {name:?} not accepted (expected {})", accepted_units(col)),
                        ));
                    };
                    if col == Col::Sync {
                        lf.sync_unit = unit.clone();
                    }
                    lf.units_source.push((name, unit));
                    cols.push(Some((col, fac)));
                }
                let names = ["time", "Fx", "Fy", "Fz", "Mx", "My", "Mz"];
                let need = [Col::Time, Col::F(0), Col::F(1), Col::F(2), Col::M(0), Col::M(1), Col::M(2)];
                for (c, nm) in need.iter().zip(names) {
                    if !seen.contains(c) {
                        return Err(ReadError::new(
                            file,
                            format!("line {n}"),
                            format!(
                                "header lacks the {nm} column (required: time[s],Fx[N],Fy[N],Fz[N],Mx[N*m],My[N*m],Mz[N*m])"
                            ),
                        ));
                    }
                }
                lf.has_lever_angle = seen.contains(&Col::Angle);
                if seen.contains(&Col::Sync) {
                    lf.sync = Some(Vec::new());
                }
                header = Some(cols);
            }
            Some(cols) => {
                let cells: Vec<&str> = line.split(lf.separator).collect();
                let ok_len = cells.len() == n_header_fields
                    || cells.get(n_header_fields..).is_some_and(|x| x.iter().all(|c| c.trim().is_empty()));
                if !ok_len {
                    return Err(ReadError::new(
                        file,
                        format!("line {n}"),
                        format!("{} fields, expected {n_header_fields} as in the header", cells.len()),
                    ));
                }
                let (mut time, mut f, mut m, mut a, mut s) =
                    (f64::NAN, [f64::NAN; 3], [f64::NAN; 3], f64::NAN, f64::NAN);
                for (ci, (cell, col)) in cells.iter().zip(cols.iter()).enumerate() {
                    let Some((col, fac)) = *col else { continue };
                    let c = strip_quotes(cell);
                    let v = if c.is_empty() || c.eq_ignore_ascii_case("nan") {
                        lf.n_missing += 1;
                        f64::NAN
                    } else {
                        let comma = lf.separator != ',' && c.matches(',').count() == 1 && !c.contains('.');
                        let parsed = if comma { c.replace(',', ".").parse::<f64>() } else { c.parse::<f64>() };
                        match parsed {
                            Ok(v) if v.is_finite() => {
                                if comma {
                                    lf.decimal_commas += 1;
                                }
                                v * fac
                            }
                            _ => {
                                let idx = cols.iter().take(ci).filter(|c| c.is_some()).count();
                                let name = lf.units_source.get(idx).map_or("?", |(nm, _)| nm.as_str());
                                return Err(ReadError::new(
                                    file,
                                    format!("line {n}, column {} ({name})", ci + 1),
                                    format!("number expected, found {c:?}"),
                                ));
                            }
                        }
                    };
                    match col {
                        Col::Time => time = v,
                        Col::F(k) => f[k] = v,
                        Col::M(k) => m[k] = v,
                        Col::Angle => a = v,
                        Col::Sync => s = v,
                    }
                }
                if !time.is_finite() {
                    return Err(ReadError::new(file, format!("line {n}"), "time cell is empty"));
                }
                if let Some(&prev) = lf.time.last()
                    && time <= prev
                {
                    return Err(ReadError::new(
                        file,
                        format!("line {n}"),
                        format!("time {time} s does not increase (previous row {prev} s)"),
                    ));
                }
                lf.time.push(time);
                lf.force.push(f);
                lf.moment.push(m);
                lf.lever_angle.push(a);
                if lf.sync.is_some() {
                    sync_vals.push(s);
                }
            }
        }
    }
    if header.is_none() {
        return Err(ReadError::new(
            file,
            format!("line {last_line}"),
            "no header row (expected e.g. time[s],Fx[N],Fy[N],Fz[N],Mx[N*m],My[N*m],Mz[N*m])",
        ));
    }
    if lf.time.is_empty() {
        return Err(ReadError::new(file, format!("line {last_line}"), "no data rows after the header"));
    }
    if let Some(s) = lf.sync.as_mut() {
        *s = sync_vals;
    }
    if lf.timing().is_none() {
        return Err(ReadError::new(file, "", "one sample and no '# rate_hz:' comment: the rate cannot be found"));
    }
    Ok(lf)
}

/// First rising edge of `s` through the half-way threshold: index of the first sample at or above
/// it whose predecessor is below it.
fn rising_edge(s: &[f64]) -> Option<(usize, f64)> {
    let (lo, hi) =
        s.iter().filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if hi <= lo {
        return None;
    }
    let thr = 0.5 * (lo + hi);
    s.windows(2).position(|w| w[0] < thr && w[1] >= thr).map(|i| (i + 1, thr))
}

fn range3(v: &[[f64; 3]], k: usize) -> String {
    let (lo, hi) = v
        .iter()
        .map(|x| x[k])
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    if lo <= hi { format!("{lo} .. {hi}") } else { "no data".into() }
}

/// Converts to a [`Recording`] with one stream `"lever"`: `force` (N) and `moment` (N·m) as
/// 3-vectors in the lever sensor frame, `lever_angle` (rad), `sync` (V or 1) when present; events
/// from the comments plus `sync` at the first rising edge (time in s). Rate from `# rate_hz` or
/// the median time step (not resampled; jitter reported); start time = first time in s.
pub fn to_recording(lf: &LeverForce, file: &str) -> Recording {
    let n = lf.time.len();
    let timing = lf.timing();
    let (rate, rate_note) = match &timing {
        Some(t) => (t.rate_hz, t.source.clone()),
        None => (1.0, "unknown (no rate_hz and fewer than two samples): 1 Hz placeholder".to_string()),
    };
    let start = lf.time.first().copied().unwrap_or(0.0);
    let mut ts = TimeSeries::new("lever", rate, start, n);
    ts.frame = LEVER_FRAME.to_string();
    let src = |prefix: char| -> String {
        let mut u: Vec<&str> = Vec::new();
        for (nm, un) in &lf.units_source {
            if nm.len() == 2 && nm.to_ascii_lowercase().starts_with(prefix) && !u.contains(&un.as_str()) {
                u.push(un);
            }
        }
        u.join("/")
    };
    let unit_of =
        |name: &str| lf.units_source.iter().find(|(nm, _)| nm.eq_ignore_ascii_case(name)).map(|(_, u)| u.as_str());
    let pad =
        |v: &Vec<[f64; 3]>| -> Vec<[f64; 3]> { (0..n).map(|i| v.get(i).copied().unwrap_or([f64::NAN; 3])).collect() };
    let pad1 = |v: &Vec<f64>| -> Vec<f64> { (0..n).map(|i| v.get(i).copied().unwrap_or(f64::NAN)).collect() };
    ts.push(Channel::point("force", ChannelKind::Force, "N", &src('f'), pad(&lf.force)));
    ts.push(Channel::point("moment", ChannelKind::Moment, "N·m", &src('m'), pad(&lf.moment)));
    ts.push(Channel::scalar(
        "lever_angle",
        ChannelKind::Angle,
        "rad",
        unit_of("lever_angle").unwrap_or(""),
        pad1(&lf.lever_angle),
    ));
    let mut sync_fact = None;
    if let Some(s) = &lf.sync {
        let s = pad1(s);
        match rising_edge(&s) {
            Some((i, thr)) => {
                let t = lf.time.get(i).copied().unwrap_or(f64::NAN);
                ts.events.push(Event { name: "sync".into(), time_s: t });
                sync_fact = Some(format!("rising edge at {t} s (row {i}, threshold {thr} {})", lf.sync_unit));
            }
            None => sync_fact = Some("no rising edge (constant signal)".into()),
        }
        ts.push(Channel::scalar("sync", ChannelKind::Analog, &lf.sync_unit, &lf.sync_unit, s));
    }
    ts.events.extend(lf.events.iter().cloned());
    ts.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));

    let conversions: Vec<String> = lf
        .units_source
        .iter()
        .filter(|(_, u)| !matches!(u.as_str(), "s" | "N" | "N*m" | "N·m" | "Nm" | "rad" | "V" | "1"))
        .map(|(nm, u)| format!("{nm} {u}"))
        .collect();
    ts.provenance.push(format!("read {file} (lever force CSV)"));
    if !conversions.is_empty() {
        ts.provenance.push(format!("converted to SI (s, N, N·m, rad): {}", conversions.join(", ")));
    }
    ts.provenance.push(format!("rate {rate} Hz from {rate_note}; time column not resampled"));
    ts.provenance.push(format!("frame: {LEVER_FRAME}; not ISB: mapping to the chair needs lever_angle and side"));
    ts.meta.insert("format".into(), "lever_force_csv".into());
    for (k, v) in &lf.meta {
        ts.meta.insert(k.clone(), v.clone());
    }

    let mut facts: Vec<(String, String)> = Vec::new();
    let mut fact = |k: &str, v: String| facts.push((k.to_string(), v));
    fact("format", "lever force CSV".into());
    for key in ["sensor", "serial", "side", "frame"] {
        if let Some(v) = lf.meta(key) {
            fact(key, v.into());
        }
    }
    fact("rows", n.to_string());
    fact("rate", format!("{rate} Hz ({rate_note})"));
    if let Some(t) = &timing {
        fact("median time step", format!("{} s", t.median_step_s));
        fact(
            "time step jitter",
            format!(
                "max deviation {:.3} % of the median step{}",
                100.0 * t.max_step_deviation,
                if t.non_uniform { " (non-uniform beyond 1 %: samples kept as-is, not resampled)" } else { "" }
            ),
        );
        if let Some(d) = t.rate_vs_step
            && d > 0.01
        {
            fact("rate check", format!("rate_hz differs from 1 / median step by {:.2} %", 100.0 * d));
        }
    }
    if let (Some(a), Some(b)) = (lf.time.first(), lf.time.last()) {
        fact("time", format!("{a} s .. {b} s"));
    }
    fact("duration", format!("{} s", ts.duration_s()));
    fact("units", lf.units_source.iter().map(|(a, b)| format!("{a}[{b}]")).collect::<Vec<_>>().join(", "));
    let sep = match lf.separator {
        '\t' => "tab".to_string(),
        c => format!("'{c}'"),
    };
    fact("separator", sep);
    if lf.decimal_commas > 0 {
        fact("decimal commas", lf.decimal_commas.to_string());
    }
    if !lf.ignored_columns.is_empty() {
        fact("ignored columns", lf.ignored_columns.join(", "));
    }
    if lf.n_missing > 0 {
        fact("missing cells", lf.n_missing.to_string());
    }
    if !lf.has_lever_angle {
        fact("lever angle", "no lever_angle column (all missing)".into());
    }
    for (k, nm) in ["Fx", "Fy", "Fz"].iter().enumerate() {
        fact(&format!("{nm} range"), format!("{} N", range3(&lf.force, k)));
    }
    for (k, nm) in ["Mx", "My", "Mz"].iter().enumerate() {
        fact(&format!("{nm} range"), format!("{} N·m", range3(&lf.moment, k)));
    }
    if let Some(s) = sync_fact {
        fact("sync", s);
    }
    fact("events", ts.events.iter().map(|e| format!("{} {} s", e.name, e.time_s)).collect::<Vec<_>>().join(", "));
    fact("frame decision", format!("{LEVER_FRAME}, kept (not ISB)"));
    Recording { format: "lever_force_csv".into(), source: file.to_string(), facts, streams: vec![ts] }
}

/// Parses and converts in one step ([`parse`] then [`to_recording`]); SI units.
pub fn read(bytes: &[u8], file: &str) -> Result<Recording, ReadError> {
    let lf = parse(bytes, file)?;
    Ok(to_recording(&lf, file))
}

fn one_line(s: &str) -> String {
    s.replace(['\r', '\n'], " ")
}

fn num(v: f64) -> String {
    if v.is_finite() { format!("{v}") } else { String::new() }
}

/// Writes `lf` as a lever force CSV in SI units (s, N, N*m, rad; sync in its own unit), with its
/// metadata and events as comments; missing samples as empty cells. Reading the output back gives
/// the same numbers. Rows are as many as `lf.time`; missing force/moment/angle entries are empty.
pub fn write_csv(lf: &LeverForce, w: &mut impl std::io::Write) -> std::io::Result<()> {
    for (k, v) in &lf.meta {
        writeln!(w, "# {}: {}", one_line(k).replace(':', " "), one_line(v))?;
    }
    for e in &lf.events {
        writeln!(w, "# event: {} {}", one_line(&e.name), e.time_s)?;
    }
    let sync_unit = if lf.sync_unit == "1" { "1" } else { "V" };
    write!(w, "time[s],Fx[N],Fy[N],Fz[N],Mx[N*m],My[N*m],Mz[N*m]")?;
    if lf.has_lever_angle {
        write!(w, ",lever_angle[rad]")?;
    }
    if lf.sync.is_some() {
        write!(w, ",sync[{sync_unit}]")?;
    }
    writeln!(w)?;
    let nan3 = [f64::NAN; 3];
    for (i, t) in lf.time.iter().enumerate() {
        let f = lf.force.get(i).unwrap_or(&nan3);
        let m = lf.moment.get(i).unwrap_or(&nan3);
        write!(w, "{},{},{},{},{},{},{}", num(*t), num(f[0]), num(f[1]), num(f[2]), num(m[0]), num(m[1]), num(m[2]))?;
        if lf.has_lever_angle {
            write!(w, ",{}", num(lf.lever_angle.get(i).copied().unwrap_or(f64::NAN)))?;
        }
        if let Some(s) = &lf.sync {
            write!(w, ",{}", num(s.get(i).copied().unwrap_or(f64::NAN)))?;
        }
        writeln!(w)?;
    }
    Ok(())
}
