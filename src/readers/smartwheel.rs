//! SmartWheel CSV exports (instrumented wheelchair wheel, one file per wheel).
//!
//! There is no header and no time column: one row per sample, time = row / rate, the rate is not
//! stated in the file (nominal 240 Hz; the caller may give another). Three dialects:
//!
//! * [`Dialect::Comma`]: 24 comma-separated numbers per row (CRLF or LF). This is what the
//!   SmartWheel software writes (Kinetics Toolkit's `timeseries_example.csv`, the fei-nta
//!   `SW*.csv` files).
//! * [`Dialect::CommaTrailing`]: the same with a trailing comma (25 fields, the last one empty).
//! * [`Dialect::Semicolon`]: `;` separators, usually a blank first line, and a 25th column with the
//!   total force |F| in N. A row with a trailing `;` (one more, empty, field) and a row of only the
//!   24 standard columns are accepted in this dialect too (reported in the facts).
//!
//! The dialect is decided by the first non-blank line: `;` anywhere in it means Semicolon, else
//! the field count decides (24: Comma, 25 with an empty last field: CommaTrailing). Every other
//! data row must have the same number of fields. Blank lines (anywhere) are skipped and counted.
//!
//! Decimal separator: always `.`. Decimal commas are not accepted, not even in the semicolon
//! dialect: the reference reader of these files (Kinetics Toolkit `pushrimkinetics.read_file`)
//! parses the `;` files with the default `.` decimal point, so the dialect does not need them, and
//! one number grammar for all dialects avoids silent misreads. A cell such as `1,5` in a `;` file is
//! an error that says so.
//!
//! Columns (0-based): 0 and 1 sample index (starting at 0 or 1); 2 encoder count; 3 wheel angle in
//! degrees wrapping in [0, 360) (unwrapped here, then converted to rad); 4 wheel linear velocity in
//! m/s; 5 always zero; 6-11 raw strain-gauge channels (ADC counts, about 2048 at rest); 12-17 a
//! smoothed copy of 6-11; 18-20 Fx, Fy, Fz in N; 21-23 Mx, My, Mz in N·m; 24 (Semicolon only)
//! |F| in N.
//!
//! Frame: forces and moments are in the SmartWheel's non-rotating hub frame (x forward, y up in
//! the wheel plane, z along the axle). They are kept in that frame and **not** corrected for the
//! side: the signs of Fz, Mz and the velocity differ between a left and a right wheel, and a later
//! stage (which knows the side) makes them comparable. Empty cells are missing samples (NaN).

use crate::readers::ReadError;
use crate::series::{Channel, ChannelKind, Recording, TimeSeries};

/// Nominal SmartWheel sample rate in Hz, used when the caller gives none.
pub const DEFAULT_RATE_HZ: f64 = 240.0;

/// The frame string of the "kinetics" stream.
pub const HUB_FRAME: &str = "SmartWheel hub frame (x forward, y up in the wheel plane, z along the axle)";

const COLUMN_NAMES: [&str; 25] = [
    "index",
    "index",
    "encoder",
    "angle_deg",
    "velocity",
    "zero",
    "strain1",
    "strain2",
    "strain3",
    "strain4",
    "strain5",
    "strain6",
    "smoothed1",
    "smoothed2",
    "smoothed3",
    "smoothed4",
    "smoothed5",
    "smoothed6",
    "Fx",
    "Fy",
    "Fz",
    "Mx",
    "My",
    "Mz",
    "|F|",
];

/// The three SmartWheel CSV dialects (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// 24 comma-separated numbers.
    Comma,
    /// 24 numbers and a trailing comma.
    CommaTrailing,
    /// `;` separators, blank first line, 25th column |F|.
    Semicolon,
}

impl Dialect {
    pub fn describe(self) -> &'static str {
        match self {
            Dialect::Comma => "comma, 24 columns",
            Dialect::CommaTrailing => "comma with trailing comma, 24 columns",
            Dialect::Semicolon => "semicolon",
        }
    }
}

/// A parsed SmartWheel file, values as in the file except the unwrapped angle.
#[derive(Debug, Clone, PartialEq)]
pub struct SmartWheel {
    pub dialect: Dialect,
    /// Number of data rows (samples).
    pub rows: usize,
    /// Column 0 and column 1 (sample index).
    pub index: Vec<f64>,
    pub index_b: Vec<f64>,
    /// Column 2, raw encoder count.
    pub encoder: Vec<f64>,
    /// Column 3, wheel angle in degrees as written (wraps in [0, 360)).
    pub angle_deg_wrapped: Vec<f64>,
    /// Column 3 unwrapped, in rad (NaN where the cell is missing).
    pub angle_rad_unwrapped: Vec<f64>,
    /// Wraps found while unwrapping: +1 per 360 -> 0 step (angle increasing), and the opposite.
    pub wraps_up: usize,
    pub wraps_down: usize,
    /// Column 4, wheel linear velocity in m/s.
    pub velocity: Vec<f64>,
    /// Column 5 (always zero in known files).
    pub zero: Vec<f64>,
    /// Columns 6-11, raw strain channels in ADC counts.
    pub raw: Vec<[f64; 6]>,
    /// Columns 12-17, the smoothed copies.
    pub smoothed: Vec<[f64; 6]>,
    /// Columns 18-20, Fx Fy Fz in N (hub frame).
    pub forces: Vec<[f64; 3]>,
    /// Columns 21-23, Mx My Mz in N·m (hub frame).
    pub moments: Vec<[f64; 3]>,
    /// Column 24 (Semicolon dialect), |F| in N as written.
    pub total_force_file: Option<Vec<f64>>,
    /// Fields per row as found (24, 25 or 26).
    pub fields_per_row: usize,
    /// Whether rows end with an empty field (trailing separator).
    pub trailing_separator: bool,
    /// Blank lines before the first data row, and in total.
    pub leading_blank_lines: usize,
    pub blank_lines: usize,
    /// Empty cells (missing samples, NaN).
    pub missing_cells: usize,
    /// "CRLF", "LF", "mixed" or "none".
    pub line_endings: String,
}

fn split_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split_inclusive('\n').enumerate().map(|(i, raw)| {
        let body = raw.strip_suffix('\n').unwrap_or(raw);
        (i + 1, body.strip_suffix('\r').unwrap_or(body))
    })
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

/// Unwraps an angle in degrees (steps larger than 180° are taken as wraps) and converts it to rad.
/// Missing samples stay NaN and do not break the unwrapping. Returns (rad, wraps up, wraps down).
fn unwrap_deg(deg: &[f64]) -> (Vec<f64>, usize, usize) {
    let mut out = Vec::with_capacity(deg.len());
    let (mut offset, mut up, mut down) = (0.0f64, 0usize, 0usize);
    let mut prev: Option<f64> = None;
    for &a in deg {
        if !a.is_finite() {
            out.push(f64::NAN);
            continue;
        }
        if let Some(p) = prev {
            // Several turns between two samples cannot be seen; one wrap per step at most is
            // the physical case (a wheel turns far less than half a turn in 1/240 s).
            let d = a - p;
            if d < -180.0 {
                offset += 360.0;
                up += 1;
            } else if d > 180.0 {
                offset -= 360.0;
                down += 1;
            }
        }
        prev = Some(a);
        out.push((a + offset).to_radians());
    }
    (out, up, down)
}

/// Parses a SmartWheel CSV file (any of the three dialects). Units as in the file (N, N·m, m/s,
/// degrees, counts); the unwrapped angle is in rad.
///
/// Errors name the line (and column) of a row with the wrong number of fields, a cell that is not
/// a number, or a first data line that fits no dialect.
pub fn parse(bytes: &[u8], file: &str) -> Result<SmartWheel, ReadError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let text = String::from_utf8_lossy(bytes);
    let mut dialect: Option<(Dialect, usize, bool)> = None;
    let (mut leading_blank, mut blank, mut missing) = (0usize, 0usize, 0usize);
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 25];
    let mut rows = 0usize;
    for (n, line) in split_lines(&text) {
        if line.trim().is_empty() {
            blank += 1;
            if dialect.is_none() {
                leading_blank += 1;
            }
            continue;
        }
        let sep = match dialect {
            Some((Dialect::Semicolon, ..)) => ';',
            Some(_) => ',',
            None if line.contains(';') => ';',
            None => ',',
        };
        let fields: Vec<&str> = line.split(sep).map(str::trim).collect();
        let nf = fields.len();
        let last_empty = fields.last().is_some_and(|s| s.is_empty());
        let (d, expect_n, trailing) = match dialect {
            Some(x) => x,
            None => {
                let x = match (sep, nf, last_empty) {
                    (',', 24, _) => (Dialect::Comma, 24, false),
                    (',', 25, true) => (Dialect::CommaTrailing, 25, true),
                    (';', 24, _) => (Dialect::Semicolon, 24, false),
                    (';', 25, false) => (Dialect::Semicolon, 25, false),
                    (';', 25, true) => (Dialect::Semicolon, 25, true),
                    (';', 26, true) => (Dialect::Semicolon, 26, true),
                    _ => {
                        return Err(ReadError::new(
                            file,
                            format!("line {n}"),
                            format!(
                                "{nf} '{sep}'-separated fields: expected 24 comma-separated numbers, 24 and a \
                                 trailing comma, or ';'-separated rows with a 25th column |F|"
                            ),
                        ));
                    }
                };
                dialect = Some(x);
                x
            }
        };
        if nf != expect_n {
            return Err(ReadError::new(
                file,
                format!("line {n}"),
                format!("{nf} fields, expected {expect_n} like the first data row ({})", d.describe()),
            ));
        }
        let n_values = if trailing {
            if !last_empty {
                return Err(ReadError::new(
                    file,
                    format!("line {n}, column {nf}"),
                    "expected an empty last field (trailing separator) like the first data row",
                ));
            }
            nf - 1
        } else {
            nf
        };
        for (c, s) in fields.iter().take(n_values).enumerate() {
            let v = if s.is_empty() {
                missing += 1;
                f64::NAN
            } else {
                match s.parse::<f64>() {
                    Ok(v) => v,
                    Err(_) => {
                        let name = COLUMN_NAMES.get(c).copied().unwrap_or("?");
                        let hint = if sep == ';' && s.contains(',') && s.replace(',', ".").parse::<f64>().is_ok() {
                            " (decimal commas are not accepted; SmartWheel files use '.')"
                        } else {
                            ""
                        };
                        return Err(ReadError::new(
                            file,
                            format!("line {n}, column {}", c + 1),
                            format!("number expected for {name}, found {s:?}{hint}"),
                        ));
                    }
                }
            };
            if let Some(col) = cols.get_mut(c) {
                col.push(v);
            }
        }
        rows += 1;
    }
    let Some((dialect, fields_per_row, trailing_separator)) = dialect else {
        return Err(ReadError::new(file, "line 1", "no data rows (expected rows of 24 numbers)"));
    };
    let has_total = cols.get(24).is_some_and(|c| c.len() == rows);
    let col = |c: usize| cols.get(c).cloned().unwrap_or_default();
    let get = |c: usize, i: usize| cols.get(c).and_then(|v| v.get(i)).copied().unwrap_or(f64::NAN);
    let group =
        |first: usize| -> Vec<[f64; 6]> { (0..rows).map(|i| std::array::from_fn(|k| get(first + k, i))).collect() };
    let triple =
        |first: usize| -> Vec<[f64; 3]> { (0..rows).map(|i| std::array::from_fn(|k| get(first + k, i))).collect() };
    let angle = col(3);
    let (angle_rad, wraps_up, wraps_down) = unwrap_deg(&angle);
    Ok(SmartWheel {
        dialect,
        rows,
        index: col(0),
        index_b: col(1),
        encoder: col(2),
        angle_deg_wrapped: angle,
        angle_rad_unwrapped: angle_rad,
        wraps_up,
        wraps_down,
        velocity: col(4),
        zero: col(5),
        raw: group(6),
        smoothed: group(12),
        forces: triple(18),
        moments: triple(21),
        total_force_file: if has_total { Some(col(24)) } else { None },
        fields_per_row,
        trailing_separator,
        leading_blank_lines: leading_blank,
        blank_lines: blank,
        missing_cells: missing,
        line_endings: line_endings(&text),
    })
}

fn range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    v.filter(|x| x.is_finite()).fold(None, |acc, x| match acc {
        None => Some((x, x)),
        Some((a, b)) => Some((a.min(x), b.max(x))),
    })
}

fn fmt_range(r: Option<(f64, f64)>, unit: &str) -> String {
    match r {
        Some((a, b)) => format!("{a} .. {b} {unit}"),
        None => "no data".into(),
    }
}

fn build(sw: &SmartWheel, file: &str, rate_hz: f64, rate_source: &str) -> Recording {
    let (rate, rate_source) = if rate_hz.is_finite() && rate_hz > 0.0 {
        (rate_hz, rate_source.to_string())
    } else {
        (DEFAULT_RATE_HZ, format!("default {DEFAULT_RATE_HZ} Hz (the rate given, {rate_hz}, is not a positive number)"))
    };
    let n = sw.rows;
    let mut ts = TimeSeries::new("kinetics", rate, 0.0, n);
    ts.frame = HUB_FRAME.to_string();
    ts.push(Channel::point("force", ChannelKind::Force, "N", "N", sw.forces.clone()));
    ts.push(Channel::point("moment", ChannelKind::Moment, "N·m", "N·m", sw.moments.clone()));
    ts.push(Channel::scalar("wheel_angle", ChannelKind::Angle, "rad", "deg", sw.angle_rad_unwrapped.clone()));
    ts.push(Channel::scalar("wheel_velocity", ChannelKind::Velocity, "m/s", "m/s", sw.velocity.clone()));
    let computed: Vec<f64> = sw.forces.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).collect();
    let total_note = match &sw.total_force_file {
        Some(t) => {
            let dev = t
                .iter()
                .zip(&computed)
                .map(|(a, b)| (a - b).abs())
                .filter(|d| d.is_finite())
                .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
            ts.push(Channel::scalar("total_force", ChannelKind::Force, "N", "N", t.clone()));
            format!(
                "total_force: the file's |F| column (25th) kept; max |file - sqrt(Fx²+Fy²+Fz²)| = {}",
                dev.map_or("n/a".to_string(), |d| format!("{d} N"))
            )
        }
        None => {
            ts.push(Channel::scalar("total_force", ChannelKind::Force, "N", "N", computed));
            "total_force computed as sqrt(Fx²+Fy²+Fz²)".to_string()
        }
    };
    for k in 0..6 {
        let v = sw.raw.iter().map(|r| r[k]).collect();
        ts.push(Channel::scalar(format!("strain{}", k + 1), ChannelKind::Analog, "count", "count", v));
    }
    ts.provenance.push(format!("read {file} (SmartWheel CSV, {})", sw.dialect.describe()));
    ts.provenance.push(format!("time = row / {rate} Hz ({rate_source})"));
    ts.provenance.push("wheel angle (column 3, degrees wrapping at 360) unwrapped and converted to rad".into());
    ts.provenance.push(format!("frame: {HUB_FRAME}; kept as in the file, not mapped to ISB"));
    ts.provenance.push(
        "side-dependent signs (Fz, Mz, velocity differ between left and right wheels) NOT corrected here; a later \
         stage does"
            .into(),
    );
    ts.provenance.push(total_note.clone());
    ts.meta.insert("format".into(), "smartwheel_csv".into());
    ts.meta.insert("dialect".into(), format!("{:?}", sw.dialect));
    ts.meta.insert("rate_source".into(), rate_source.clone());
    ts.meta.insert("side_signs".into(), "not corrected".into());

    let mut facts: Vec<(String, String)> = Vec::new();
    let mut fact = |k: &str, v: String| facts.push((k.to_string(), v));
    fact("format", "SmartWheel CSV".into());
    fact("dialect", format!("{:?} ({}; {} fields per row)", sw.dialect, sw.dialect.describe(), sw.fields_per_row));
    if sw.dialect == Dialect::Semicolon {
        fact(
            "semicolon details",
            format!(
                "|F| column {}, trailing ';' {}",
                if sw.total_force_file.is_some() { "present" } else { "absent" },
                if sw.trailing_separator { "yes" } else { "no" }
            ),
        );
    }
    fact("rows", n.to_string());
    fact("rate", format!("{rate} Hz ({rate_source})"));
    fact("duration", format!("{} s (last sample at {} s)", n as f64 / rate, ts.duration_s()));
    let start = sw.index.first().copied().unwrap_or(f64::NAN);
    let gaps = sw.index.windows(2).filter(|w| w[1] - w[0] != 1.0).count();
    fact(
        "index start",
        format!("{start}{}", if gaps > 0 { format!(" ({gaps} steps other than +1)") } else { String::new() }),
    );
    let turns = {
        let f = sw.angle_rad_unwrapped.iter().copied().find(|v| v.is_finite());
        let l = sw.angle_rad_unwrapped.iter().rev().copied().find(|v| v.is_finite());
        match (f, l) {
            (Some(a), Some(b)) => (b - a) / std::f64::consts::TAU,
            _ => f64::NAN,
        }
    };
    fact("angle unwrap", format!("{} wraps up, {} wraps down, net {turns:.3} turns", sw.wraps_up, sw.wraps_down));
    for (k, name) in ["Fx", "Fy", "Fz"].iter().enumerate() {
        fact(&format!("{name} range"), fmt_range(range(sw.forces.iter().map(|f| f[k])), "N"));
    }
    for (k, name) in ["Mx", "My", "Mz"].iter().enumerate() {
        fact(&format!("{name} range"), fmt_range(range(sw.moments.iter().map(|f| f[k])), "N·m"));
    }
    fact("velocity range", fmt_range(range(sw.velocity.iter().copied()), "m/s"));
    fact("total force", total_note);
    let nonzero = sw.zero.iter().filter(|v| **v != 0.0 && v.is_finite()).count();
    if nonzero > 0 {
        fact("column 5", format!("{nonzero} non-zero values (expected all zero)"));
    }
    if sw.missing_cells > 0 {
        fact("missing cells", sw.missing_cells.to_string());
    }
    if sw.blank_lines > 0 {
        fact("blank lines", format!("{} ({} before the data)", sw.blank_lines, sw.leading_blank_lines));
    }
    fact("line endings", sw.line_endings.clone());
    fact("frame", format!("{HUB_FRAME}; side-dependent signs not corrected"));
    Recording { format: "smartwheel_csv".into(), source: file.to_string(), facts, streams: vec![ts] }
}

/// Converts a parsed file to a [`Recording`] with one stream `"kinetics"` sampled at `rate_hz`
/// (Hz; a non-positive or non-finite rate falls back to 240 Hz and says so): `force` (N) and
/// `moment` (N·m) as 3-vectors in the SmartWheel hub frame, `wheel_angle` (rad, unwrapped),
/// `wheel_velocity` (m/s), `total_force` (N; the file's |F| column when present, else computed)
/// and the raw strain channels `strain1`..`strain6` (ADC counts). Time starts at 0 s.
pub fn to_recording(sw: &SmartWheel, file: &str, rate_hz: f64) -> Recording {
    build(sw, file, rate_hz, "given by the caller")
}

/// Parses and converts in one step. `rate_hz` in Hz; None means the nominal 240 Hz (the files do
/// not state their rate).
pub fn read(bytes: &[u8], file: &str, rate_hz: Option<f64>) -> Result<Recording, ReadError> {
    if let Some(r) = rate_hz
        && !(r.is_finite() && r > 0.0)
    {
        return Err(ReadError::new(file, "", format!("SmartWheel rate {r} Hz is not a positive number")));
    }
    let sw = parse(bytes, file)?;
    Ok(match rate_hz {
        Some(r) => build(&sw, file, r, "given by the caller"),
        None => build(&sw, file, DEFAULT_RATE_HZ, "SmartWheel nominal rate, not stated in the file"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::Samples;

    /// Builds a row of 24 values: index i, angle a (deg), forces f, moment mz; other columns fixed.
    fn row(i: usize, a: f64, f: [f64; 3], mz: f64) -> Vec<String> {
        let mut v: Vec<String> =
            vec![i.to_string(), i.to_string(), "100".into(), a.to_string(), "1.5".into(), "0".into()];
        v.extend((0..6).map(|k| (2048 + k).to_string()));
        v.extend((0..6).map(|k| (2000 + k).to_string()));
        v.extend(f.iter().map(|x| x.to_string()));
        v.extend(["0.5".to_string(), "-0.25".to_string(), mz.to_string()]);
        v
    }

    fn sample_rows() -> Vec<Vec<String>> {
        vec![
            row(0, 350.0, [3.0, 4.0, 0.0], 1.0),
            row(1, 10.0, [0.0, -6.0, 8.0], 2.0),
            row(2, 30.0, [1.0, 2.0, 2.0], 3.0),
        ]
    }

    fn angles_ok(sw: &SmartWheel) {
        let want = [350.0f64, 370.0, 390.0].map(f64::to_radians);
        for (a, b) in sw.angle_rad_unwrapped.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert_eq!((sw.wraps_up, sw.wraps_down), (1, 0));
    }

    #[test]
    fn dialect_a_comma() {
        let text: String = sample_rows().iter().map(|r| r.join(",") + "\r\n").collect();
        let sw = parse(text.as_bytes(), "a.csv").unwrap();
        assert_eq!(sw.dialect, Dialect::Comma);
        assert_eq!(sw.rows, 3);
        assert_eq!(sw.line_endings, "CRLF");
        assert_eq!(sw.forces[1], [0.0, -6.0, 8.0]);
        assert_eq!(sw.moments[2], [0.5, -0.25, 3.0]);
        assert_eq!(sw.raw[0], [2048.0, 2049.0, 2050.0, 2051.0, 2052.0, 2053.0]);
        assert_eq!(sw.smoothed[0][5], 2005.0);
        assert!(sw.total_force_file.is_none());
        angles_ok(&sw);
        let r = to_recording(&sw, "a.csv", 100.0);
        let s = r.stream("kinetics").unwrap();
        assert_eq!((s.rate_hz, s.len, s.time(2)), (100.0, 3, 0.02));
        assert_eq!(s.frame, HUB_FRAME);
        assert_eq!(s.channel("total_force").unwrap().samples, Samples::Scalar(vec![5.0, 10.0, 3.0]));
        assert_eq!(s.channel("strain2").unwrap().samples, Samples::Scalar(vec![2049.0; 3]));
        assert_eq!(s.channel("wheel_velocity").unwrap().samples, Samples::Scalar(vec![1.5; 3]));
        assert!(s.provenance.iter().any(|p| p.contains("NOT corrected")));
        let r = read(text.as_bytes(), "a.csv", None).unwrap();
        assert_eq!(r.streams[0].rate_hz, 240.0);
        assert!(r.facts.iter().any(|(k, v)| k == "rate" && v.contains("nominal")));
    }

    #[test]
    fn dialect_b_trailing_comma() {
        let text: String = sample_rows().iter().map(|r| r.join(",") + ",\n").collect();
        let sw = parse(text.as_bytes(), "b.csv").unwrap();
        assert_eq!(sw.dialect, Dialect::CommaTrailing);
        assert_eq!((sw.rows, sw.fields_per_row, sw.line_endings.as_str()), (3, 25, "LF"));
        assert_eq!(sw.forces[0], [3.0, 4.0, 0.0]);
        assert_eq!(sw.moments[1][2], 2.0);
        angles_ok(&sw);
        // a row without the trailing comma is an error naming its line
        let mut bad = text.clone();
        bad.push_str(&(row(3, 40.0, [0.0; 3], 0.0).join(",") + "\n"));
        let e = parse(bad.as_bytes(), "b.csv").unwrap_err();
        assert_eq!(e.at, "line 4");
    }

    #[test]
    fn dialect_c_semicolon_with_total_force() {
        let mut text = String::from("\r\n");
        for (r, ft) in sample_rows().iter().zip(["5.01", "9.99", "3"]) {
            text.push_str(&(r.join(";") + ";" + ft + "\r\n"));
        }
        let sw = parse(text.as_bytes(), "c.csv").unwrap();
        assert_eq!(sw.dialect, Dialect::Semicolon);
        assert_eq!((sw.rows, sw.leading_blank_lines, sw.fields_per_row), (3, 1, 25));
        assert_eq!(sw.total_force_file, Some(vec![5.01, 9.99, 3.0]));
        assert_eq!(sw.forces[2], [1.0, 2.0, 2.0]);
        angles_ok(&sw);
        let r = to_recording(&sw, "c.csv", 240.0);
        let s = &r.streams[0];
        assert_eq!(s.channel("total_force").unwrap().samples, Samples::Scalar(vec![5.01, 9.99, 3.0]));
        let note = s.provenance.iter().find(|p| p.contains("total_force")).unwrap();
        assert!(note.contains("file's"), "{note}");
        // decimal commas are refused with a hint
        let e = parse(text.replace(";5.01", ";5,01").as_bytes(), "c.csv").unwrap_err();
        assert_eq!(e.at, "line 2, column 25");
        assert!(e.message.contains("decimal comma"), "{}", e.message);
    }

    #[test]
    fn malformed_rows_give_line_numbers() {
        let mut rows = sample_rows();
        rows[1][19] = "abc".into();
        let text: String = rows.iter().map(|r| r.join(",") + "\n").collect();
        let e = parse(text.as_bytes(), "m.csv").unwrap_err();
        assert_eq!(e.at, "line 2, column 20");
        assert!(e.message.contains("Fy"), "{}", e.message);
        let mut rows = sample_rows();
        rows[2].pop();
        let text: String = rows.iter().map(|r| r.join(",") + "\n").collect();
        let e = parse(text.as_bytes(), "m.csv").unwrap_err();
        assert_eq!(e.at, "line 3");
        assert!(parse(b"1,2,3\n", "m.csv").unwrap_err().at == "line 1");
        assert!(parse(b"\n\n", "m.csv").is_err());
        assert!(parse(b"", "m.csv").is_err());
        assert!(read(b"", "m.csv", Some(-1.0)).is_err());
    }

    #[test]
    fn missing_cells_are_nan_and_unwrap_skips_them() {
        let mut rows = sample_rows();
        rows[1][3] = String::new();
        rows[1][18] = String::new();
        let text: String = rows.iter().map(|r| r.join(",") + "\n").collect();
        let sw = parse(text.as_bytes(), "n.csv").unwrap();
        assert_eq!(sw.missing_cells, 2);
        assert!(sw.angle_rad_unwrapped[1].is_nan());
        assert!((sw.angle_rad_unwrapped[2] - 390f64.to_radians()).abs() < 1e-12);
        assert!(sw.forces[1][0].is_nan());
    }

    #[test]
    fn no_panic_on_mutations() {
        let text: String = sample_rows().iter().map(|r| r.join(",") + "\n").collect();
        let b = text.as_bytes();
        for i in 0..b.len() {
            let _ = read(&b[..i], "p.csv", None);
            let mut m = b.to_vec();
            m[i] = b";,\n\r-e\xff"[i % 7];
            let _ = read(&m, "p.csv", Some(100.0));
        }
    }

    fn shared(rel: &str) -> Option<Vec<u8>> {
        std::fs::read(format!("{}/../shared/data/{rel}", env!("CARGO_MANIFEST_DIR"))).ok()
    }

    #[test]
    fn kineticstoolkit_timeseries_example() {
        let Some(b) = shared("kineticstoolkit/timeseries_example.csv") else { return };
        let sw = parse(&b, "timeseries_example.csv").unwrap();
        // README: 15,741 rows, CRLF, index from 1, 65.6 s at 240 Hz.
        assert_eq!((sw.rows, sw.dialect, sw.line_endings.as_str()), (15741, Dialect::Comma, "CRLF"));
        assert_eq!(sw.index[0], 1.0);
        let r = to_recording(&sw, "timeseries_example.csv", 240.0);
        assert!((sw.rows as f64 / r.streams[0].rate_hz - 65.6).abs() < 0.05);
        // Col 2 is a cumulative encoder count at 4096 counts per turn: the unwrapped angle must
        // follow it (angle written with 2 decimals).
        let (e0, a0) = (sw.encoder[0], sw.angle_rad_unwrapped[0]);
        for i in 0..sw.rows {
            let want = a0 + (sw.encoder[i] - e0) * std::f64::consts::TAU / 4096.0;
            assert!((sw.angle_rad_unwrapped[i] - want).abs() < 1e-3, "row {i}");
        }
        // Published: pushes between 8.56 s and 9.93 s (hand-marked) reach |F| >= 45 N with Mz > 0.
        let s = &r.streams[0];
        let Samples::Scalar(tf) = &s.channel("total_force").unwrap().samples else { panic!() };
        let push = (8.6 * 240.0) as usize..(9.9 * 240.0) as usize;
        assert!(tf[push.clone()].iter().cloned().fold(0.0, f64::max) > 45.0);
        assert!(push.clone().map(|i| sw.moments[i][2]).fold(f64::MIN, f64::max) > 0.0);
    }

    #[test]
    fn fei_nta_left_and_right_wheels() {
        let (Some(l), Some(r)) = (
            shared("fei-nta-propulsion/day2/trial-02/SW1-02.csv"),
            shared("fei-nta-propulsion/day2/trial-02/SW2-02.csv"),
        ) else {
            return;
        };
        let l = parse(&l, "SW1-02.csv").unwrap();
        let r = parse(&r, "SW2-02.csv").unwrap();
        for sw in [&l, &r] {
            assert_eq!((sw.dialect, sw.line_endings.as_str(), sw.index[0]), (Dialect::Comma, "LF", 0.0));
            // README: about 6.85 s at 240 Hz.
            assert!((sw.rows as f64 / 240.0 - 6.85).abs() < 0.01, "{}", sw.rows);
            assert!(sw.zero.iter().all(|v| *v == 0.0));
        }
        assert_eq!(l.rows, 1645);
        // README: velocity positive on the left wheel, negative on the right; Mz peaks about
        // +10..+20 N·m (left) and -10..-20 N·m (right) during pushes.
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(mean(&l.velocity) > 0.5 && mean(&r.velocity) < -0.5);
        assert!(l.moments.iter().map(|m| m[2]).fold(f64::MIN, f64::max) > 10.0);
        assert!(r.moments.iter().map(|m| m[2]).fold(f64::MAX, f64::min) < -10.0);
        let rec = to_recording(&r, "SW2-02.csv", 240.0);
        assert_eq!(rec.streams[0].len, r.rows);
    }
}
