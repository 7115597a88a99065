//! Conversion of a parsed file to a [`Recording`]: points in m (from POINT:UNITS)
//! and the ISB frame (from POINT:X_SCREEN / Y_SCREEN or the caller's axes), invalid
//! samples as NaN, analog channels in ANALOG:UNITS, events from the EVENT group or
//! the header, unique channel names, and the facts and provenance that say so.
//! [`C3dStream`](super::C3dStream) builds its blocks with the same functions.

use super::frames::PointTrack;
use super::metadata::C3d;
use super::parameters::Parameter;
use crate::series::{AxisMap, Channel, ChannelKind, Event, ISB_FRAME, Recording, Samples, TimeSeries};
use std::collections::BTreeMap;

/// Factor from a length unit to m, or None when unknown.
fn unit_to_m(unit: &str) -> Option<f64> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Some(0.001),
        "cm" | "centimeter" | "centimeters" => Some(0.01),
        "dm" => Some(0.1),
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        _ => None,
    }
}

/// "+X", "-z", "Y" -> (axis index, sign).
fn parse_screen_axis(s: &str) -> Option<(usize, f64)> {
    let s = s.trim();
    let (sign, rest) = match s.as_bytes().first()? {
        b'+' => (1.0, &s[1..]),
        b'-' => (-1.0, &s[1..]),
        _ => (1.0, s),
    };
    let axis = match rest.trim().to_ascii_uppercase().as_str() {
        "X" => 0,
        "Y" => 1,
        "Z" => 2,
        _ => return None,
    };
    Some((axis, sign))
}

/// Unique, non-empty channel names (missing labels become `<prefix><n>`, repeats get `_2`, `_3`, ...).
fn unique_names(labels: &[String], n: usize, prefix: &str) -> (Vec<String>, usize) {
    let mut out: Vec<String> = Vec::with_capacity(n);
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::with_capacity(n);
    let mut next_suffix: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut renamed = 0;
    for i in 0..n {
        let base = labels.get(i).map(|s| s.trim()).filter(|s| !s.is_empty());
        let mut name = match base {
            Some(s) => s.to_string(),
            None => {
                renamed += 1;
                format!("{prefix}{}", i + 1)
            }
        };
        if seen.contains(&name) {
            // Next free suffix for this base name; the counter keeps this linear.
            let k = next_suffix.entry(name.clone()).or_insert(2);
            while seen.contains(&format!("{name}_{k}")) {
                *k += 1;
            }
            name = format!("{name}_{k}");
            *k += 1;
            renamed += 1;
        }
        seen.insert(name.clone());
        out.push(name);
    }
    (out, renamed)
}

/// Converts a parsed file to a [`Recording`]: stream "markers" (points in m, ISB
/// frame, NaN when invalid, rate = point rate, start = (first frame - 1) / rate)
/// with the events, and stream "analog" (values in ANALOG:UNITS) when the file has
/// analog channels. `axes` overrides the axis decision (otherwise POINT:X_SCREEN =
/// forward and POINT:Y_SCREEN = up; without them the data are assumed ISB-like).
pub fn to_recording(c3d: &C3d, file: &str, axes: Option<AxisMap>) -> Recording {
    into_recording(c3d.clone(), file, axes)
}

/// As [`to_recording`], consuming the parsed file (no copy of the samples).
pub fn into_recording(mut c3d: C3d, file: &str, axes: Option<AxisMap>) -> Recording {
    let conv = point_conversion(&c3d, axes);
    let n = c3d.frames_stored;
    let mut n_invalid = 0usize;
    let mut xyz = Vec::with_capacity(c3d.points.len());
    for track in &mut c3d.points {
        let (mut v, k) = convert_track(std::mem::take(track), &conv);
        v.truncate(n);
        n_invalid += k;
        xyz.push(v);
    }
    let analog_len = c3d.analog.first().map_or(0, Vec::len);
    let mut rec = recording_shell(&c3d, file, &conv, n_invalid, analog_len);
    put_samples(&mut rec.streams, xyz, std::mem::take(&mut c3d.analog));
    rec
}

/// How point coordinates are converted to m and the ISB frame, with the notes that say so.
#[derive(Debug, Clone)]
pub(super) struct PointConversion {
    factor: f64,
    unit_note: String,
    /// POINT:UNITS, or "mm" when missing.
    source_unit: String,
    map: AxisMap,
    axis_note: String,
}

/// The unit factor (POINT:UNITS) and the axis map (`axes`, else POINT:X_SCREEN/Y_SCREEN).
pub(super) fn point_conversion(c3d: &C3d, axes: Option<AxisMap>) -> PointConversion {
    // Units.
    let (factor, unit_note) = match c3d.point_units.as_deref() {
        Some(u) => match unit_to_m(u) {
            Some(f) => (f, format!("units: POINT:UNITS '{u}' -> m (x {f})")),
            None => (0.001, format!("units: POINT:UNITS '{u}' not recognised; assumed mm -> m (x 0.001)")),
        },
        None => (0.001, "units: POINT:UNITS missing; assumed mm -> m (x 0.001)".to_string()),
    };
    let source_unit = c3d.point_units.clone().unwrap_or_else(|| "mm".to_string());

    // Axes.
    let xs = c3d.param("POINT:X_SCREEN").and_then(Parameter::first_string);
    let ys = c3d.param("POINT:Y_SCREEN").and_then(Parameter::first_string);
    let (map, axis_note) = match axes {
        Some(m) => (m, format!("axes: given by the caller: {}", m.describe())),
        None => {
            let derived = match (&xs, &ys) {
                (Some(x), Some(y)) => {
                    parse_screen_axis(x).zip(parse_screen_axis(y)).and_then(|(f, u)| AxisMap::from_forward_up(f, u))
                }
                _ => None,
            };
            match derived {
                Some(m) => (
                    m,
                    format!(
                        "axes: from POINT:X_SCREEN '{}' (forward) and POINT:Y_SCREEN '{}' (up): {}",
                        xs.as_deref().unwrap_or(""),
                        ys.as_deref().unwrap_or(""),
                        m.describe()
                    ),
                ),
                None => {
                    let why = match (&xs, &ys) {
                        (Some(x), Some(y)) => format!("POINT:X_SCREEN '{x}' / Y_SCREEN '{y}' not usable"),
                        _ => "no POINT:X_SCREEN/Y_SCREEN".to_string(),
                    };
                    (
                        AxisMap::IDENTITY,
                        format!(
                            "axes: assumed already ISB-like (X forward, Y up) ({why}): {}",
                            AxisMap::IDENTITY.describe()
                        ),
                    )
                }
            }
        }
    };

    PointConversion { factor, unit_note, source_unit, map, axis_note }
}

/// Whether a decoded point sample is valid: 4th word >= 0 and finite coordinates.
pub(super) fn sample_valid(residual: Option<&f32>, p: &[f64; 3]) -> bool {
    residual.is_some_and(|&r| r >= 0.0) && p.iter().all(|c| c.is_finite())
}

/// One track's samples in m and the ISB frame, NaN where invalid, and the number of invalid samples.
pub(super) fn convert_track(track: PointTrack, conv: &PointConversion) -> (Vec<[f64; 3]>, usize) {
    let (factor, map) = (conv.factor, conv.map);
    let mut n_invalid = 0usize;
    let mut xyz = track.xyz;
    for (i, p) in xyz.iter_mut().enumerate() {
        if sample_valid(track.residual.get(i), p) {
            *p = map.apply([p[0] * factor, p[1] * factor, p[2] * factor]);
        } else {
            n_invalid += 1;
            *p = [f64::NAN; 3];
        }
    }
    (xyz, n_invalid)
}

/// Moves converted samples into the channels of `streams` ("markers", then "analog"
/// when present); analog channels are padded with NaN to the stream length.
pub(super) fn put_samples(streams: &mut [TimeSeries], xyz: Vec<Vec<[f64; 3]>>, analog: Vec<Vec<f64>>) {
    if let Some(m) = streams.first_mut() {
        for (ch, v) in m.channels.iter_mut().zip(xyz) {
            ch.samples = Samples::Point(v);
        }
    }
    if let Some(a) = streams.get_mut(1) {
        let len = a.len;
        for (ch, mut v) in a.channels.iter_mut().zip(analog) {
            v.resize(len, f64::NAN);
            ch.samples = Samples::Scalar(v);
        }
    }
}

/// The [`Recording`] of `c3d` without samples: facts, provenance, events, meta and the
/// channels (names, kinds, units) with empty samples; "markers" has `frames_stored`
/// samples and "analog" `analog_len`. `n_invalid` is the number of invalid point samples.
pub(super) fn recording_shell(
    c3d: &C3d,
    file: &str,
    conv: &PointConversion,
    n_invalid: usize,
    analog_len: usize,
) -> Recording {
    let rate = c3d.point_rate;
    let start_s = if rate > 0.0 { f64::from(c3d.first_frame.max(1) - 1) / rate } else { 0.0 };
    let n = c3d.frames_stored;
    let PointConversion { factor, unit_note, source_unit, map, axis_note } = conv.clone();
    let n_points = c3d.points.len();
    let n_analog = c3d.analog.len();
    let mut facts: Vec<(String, String)> = Vec::new();
    let mut fact = |k: &str, v: String| facts.push((k.to_string(), v));
    fact("format", "C3D".into());
    fact("processor", c3d.processor.describe().into());
    fact("storage", format!("{} (POINT:SCALE {})", c3d.storage.as_str(), c3d.point_scale));
    fact("point count", n_points.to_string());
    fact("point rate", format!("{rate} Hz"));
    fact("frames stored", n.to_string());
    fact("frames declared", c3d.frames_declared.to_string());
    fact("first frame (header)", c3d.header.first_frame.to_string());
    fact("last frame (header)", c3d.header.last_frame.to_string());
    fact("source units", format!("{} ({unit_note})", c3d.point_units.as_deref().unwrap_or("missing")));
    fact("frame decision", axis_note.clone());
    fact("analog channels", n_analog.to_string());
    fact("analog rate", format!("{} Hz", c3d.analog_rate));
    fact("analog samples per frame", c3d.analog_samples_per_frame.to_string());
    let (events, event_source) = if !c3d.events.is_empty() {
        let ev: Vec<Event> = c3d
            .events
            .iter()
            .map(|e| Event {
                name: format!("{} {}", e.context.as_deref().unwrap_or(""), e.label).trim().to_string(),
                time_s: e.time_s,
            })
            .collect();
        (ev, "EVENT group")
    } else {
        let ev: Vec<Event> =
            c3d.header.events.iter().map(|e| Event { name: e.label.trim().to_string(), time_s: e.time_s }).collect();
        (ev, "header event block")
    };
    fact("events", format!("{} ({event_source})", events.len()));
    let fp = match &c3d.force_platforms {
        Some(f) => {
            format!("{} (types {:?}, CAL_MATRIX {})", f.used, f.types, if f.has_cal_matrix { "yes" } else { "no" })
        }
        None => "none (no FORCE_PLATFORM group)".into(),
    };
    fact("force platforms", fp);
    if let Some(f) = c3d.force_platforms.as_ref().filter(|f| f.has_cal_matrix) {
        fact("force platform CAL_MATRIX", cal_matrix_text(f));
    }
    fact("parameter groups", c3d.group_names().join(", "));
    if !c3d.warnings.is_empty() {
        fact("warnings", c3d.warnings.join("; "));
    }

    let (names, renamed) = unique_names(&c3d.point_labels, n_points, "Point");
    let source_line = format!(
        "read {file}: C3D, {}, {} storage, {n_points} points, {n} frames at {rate} Hz (header frames {}-{})",
        c3d.processor.describe(),
        c3d.storage.as_str(),
        c3d.header.first_frame,
        c3d.header.last_frame
    );
    let mut markers = TimeSeries::new("markers", rate, start_s, n);
    markers.frame = ISB_FRAME.to_string();
    markers.provenance.push(source_line.clone());
    markers.provenance.push(unit_note);
    markers.provenance.push(axis_note);
    // Channels are added without samples (TimeSeries::push checks lengths).
    for name in names {
        markers.channels.push(Channel::point(name, ChannelKind::Marker, "m", &source_unit, Vec::new()));
    }
    markers.provenance.push(format!(
        "invalid samples (4th word < 0 or non-finite coordinates) set to NaN: {n_invalid} of {}",
        n_points * n
    ));
    if renamed > 0 {
        markers.provenance.push(format!("{renamed} point labels missing or duplicated; renamed"));
    }
    markers.provenance.push(format!("events from the {event_source}: {}", events.len()));
    markers.events = events;
    markers.meta.insert("source_format".into(), "C3D".into());
    markers.meta.insert("processor".into(), c3d.processor.as_str().into());
    markers.meta.insert("storage".into(), c3d.storage.as_str().into());
    markers.meta.insert("source_units".into(), source_unit.clone());
    markers.meta.insert("unit_factor".into(), factor.to_string());
    markers.meta.insert("axis_map".into(), map.describe());
    markers.meta.insert("first_frame".into(), c3d.first_frame.to_string());
    let mut meta_extra: BTreeMap<String, String> = BTreeMap::new();
    for (i, d) in c3d.point_descriptions.iter().enumerate() {
        if !d.is_empty() {
            meta_extra
                .insert(format!("description:{}", markers.channels.get(i).map_or("", |c| c.name.as_str())), d.clone());
        }
    }
    markers.meta.extend(meta_extra);

    let mut streams = vec![markers];
    if n_analog > 0 {
        let mut analog = TimeSeries::new("analog", c3d.analog_rate, start_s, analog_len);
        analog.provenance.push(source_line);
        analog.provenance.push(format!(
            "analog: {n_analog} channels at {} Hz ({} per frame), value = (raw - OFFSET) x SCALE x GEN_SCALE ({}), units as in ANALOG:UNITS",
            c3d.analog_rate,
            c3d.analog_samples_per_frame,
            c3d.analog_gen_scale.unwrap_or(1.0)
        ));
        let (anames, arenamed) = unique_names(&c3d.analog_labels, n_analog, "Analog");
        if arenamed > 0 {
            analog.provenance.push(format!("{arenamed} analog labels missing or duplicated; renamed"));
        }
        for (i, name) in anames.into_iter().enumerate() {
            let unit = c3d.analog_units.get(i).map(|u| u.trim().to_string()).unwrap_or_default();
            analog.channels.push(Channel::scalar(name, ChannelKind::Analog, &unit, &unit, Vec::new()));
        }
        analog.meta.insert("source_format".into(), "C3D".into());
        streams.push(analog);
    }
    Recording { format: "C3D".into(), source: file.to_string(), facts, streams }
}

/// FORCE_PLATFORM:CAL_MATRIX for `inspect`: its dimensions, then each plate's
/// matrix row by row (`dims[0]` rows of `dims[1]` values, stored column-major).
fn cal_matrix_text(f: &super::ForcePlatformInfo) -> String {
    let dims: Vec<String> = f.cal_matrix_dims.iter().map(usize::to_string).collect();
    let mut s = format!("dims [{}], {} values", dims.join(", "), f.cal_matrix.len());
    let (rows, cols) = match f.cal_matrix_dims.as_slice() {
        [r, c, ..] => (*r, *c),
        _ => return s,
    };
    let mut plate = 0;
    while let Some(m) = f.cal_matrix_of(plate) {
        let text: Vec<String> = (0..rows)
            .map(|r| {
                (0..cols)
                    .map(|c| m.get(c * rows + r).map_or(String::new(), f64::to_string))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect();
        s.push_str(&format!("; plate {}: [{}]", plate + 1, text.join("; ")));
        plate += 1;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::c3d::tests::int_file;
    use crate::readers::c3d::{Processor, parse};

    #[test]
    fn recording_converts_units_axes_and_time() {
        let c = parse(&int_file(Processor::Intel), "t.c3d").unwrap();
        let r = to_recording(&c, "t.c3d", None);
        let m = r.stream("markers").unwrap();
        assert_eq!((m.rate_hz, m.start_s, m.len), (50.0, 0.0, 3));
        // X_SCREEN +X (forward), Y_SCREEN +Z (up): ISB = (X, Z, -Y); mm -> m.
        let p = match &m.channel("L1").unwrap().samples {
            crate::series::Samples::Point(v) => v[2],
            _ => unreachable!(),
        };
        assert_eq!(p, [0.010, -0.015, -0.010]);
        assert_eq!(m.channel("L1").unwrap().unit, "m");
        assert_eq!(m.channel("R 2").unwrap().n_missing(), 1);
        assert!(m.provenance.iter().any(|l| l.contains("X_isb = +X_src, Y_isb = +Z_src, Z_isb = -Y_src")));
        let a = r.stream("analog").unwrap();
        assert_eq!((a.rate_hz, a.len), (100.0, 6));
        assert_eq!(a.channels[0].unit, "V");
        // Caller-supplied axes win; absent screen axes are "assumed".
        let r2 = to_recording(&c, "t.c3d", Some(AxisMap::IDENTITY));
        assert!(r2.streams[0].provenance.iter().any(|l| l.contains("given by the caller")));
    }

    #[test]
    fn channel_names_are_unique_and_linear_time() {
        let labels = vec!["A".to_string(), String::new(), "A".into(), "A_2".into(), "A".into()];
        let (n, renamed) = unique_names(&labels, 6, "Point");
        assert_eq!(n, ["A", "Point2", "A_2", "A_2_2", "A_3", "Point6"]);
        assert_eq!(renamed, 5);
        let many = vec!["*".to_string(); 65535];
        let t = std::time::Instant::now();
        let (n, _) = unique_names(&many, 65535, "P");
        assert_eq!(n[65534], "*_65535");
        assert!(t.elapsed().as_secs() < 5);
    }
}
