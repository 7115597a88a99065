//! Conformance checks for the TRC and MOT/STO readers: the raw structures
//! (`trc::parse`, `mot::parse`) against every field of `expected` (see
//! ../shared/conformance/README.md, "Schema" and "Tolerances"), the third-party
//! anchors, and the converted `Recording` (units, time base, missing samples).

use super::{close, f};
use propel::readers::{mot, trc};
use propel::series::{ChannelKind, Samples};
use serde_json::Value;

/// The TRC fields [`check_trc`] compares (see `super::unknown_fields`).
pub const TRC_FIELDS: &[&str] = &[
    "expected.line_endings",
    "expected.path_file_type_line",
    "expected.header",
    "expected.marker_labels",
    "expected.label_row_field_count",
    "expected.axis_row_first",
    "expected.n_markers_header",
    "expected.n_markers_labels",
    "expected.max_markers_present_in_rows",
    "expected.n_rows",
    "expected.n_frames_header",
    "expected.first_frame",
    "expected.last_frame",
    "expected.first_time",
    "expected.last_time",
    "expected.data_rate",
    "expected.units",
    "expected.n_missing_marker_samples",
    "expected.n_nan_tokens",
    "expected.n_blank_cells",
    "expected.n_ragged_rows",
    "expected.max_fields_per_row",
    "expected.unparseable_tokens",
    "expected.samples",
    "expected.samples[].marker_index",
    "expected.samples[].row_index",
    "expected.samples[].label",
    "expected.samples[].frame",
    "expected.samples[].time",
    "expected.samples[].xyz",
    "expected.sum_present_xyz",
    "third_party",
    "third_party.anchors",
    "third_party.anchors[].kind",
    "third_party.anchors[].path",
    "third_party.anchors[].value",
    "third_party.anchors[].tol",
    "third_party.anchors[].marker",
    "third_party.anchors[].row",
    "third_party.anchors[].axis",
];

/// The MOT/STO fields [`check_mot`] compares.
pub const MOT_FIELDS: &[&str] = &[
    "expected.line_endings",
    "expected.header_lines",
    "expected.header_fields",
    "expected.delimiter",
    "expected.columns",
    "expected.n_columns",
    "expected.n_rows",
    "expected.row_field_counts",
    "expected.first_time",
    "expected.last_time",
    "expected.n_nan",
    "expected.samples",
    "expected.samples[].column_index",
    "expected.samples[].row_index",
    "expected.samples[].column",
    "expected.samples[].time",
    "expected.samples[].value",
    "expected.column_sums",
];

/// Decimal text parsed to f64 on both sides: relative 1e-9.
fn same(a: f64, b: f64) -> bool {
    close(a, b, 1e-12, 1e-9)
}

fn usize_of(v: &Value) -> Option<usize> {
    v.as_u64().and_then(|u| usize::try_from(u).ok())
}

fn strings(v: &Value) -> Option<Vec<String>> {
    v.as_array().map(|a| a.iter().map(|s| s.as_str().unwrap_or_default().to_string()).collect())
}

struct Out(Vec<String>);

impl Out {
    fn count(&mut self, what: &str, got: usize, want: &Value) {
        match usize_of(want) {
            Some(w) if w == got => {}
            Some(w) => self.0.push(format!("{what}: got {got}, expected {w}")),
            None => self.0.push(format!("{what}: expected value {want} is not a count")),
        }
    }
    fn num(&mut self, what: &str, got: f64, want: &Value, ok: fn(f64, f64) -> bool) {
        let w = f(want);
        if !ok(got, w) {
            self.0.push(format!("{what}: got {got}, expected {w}"));
        }
    }
    fn text(&mut self, what: &str, got: &str, want: &Value) {
        if want.as_str() != Some(got) {
            self.0.push(format!("{what}: got {got:?}, expected {want}"));
        }
    }
    fn list(&mut self, what: &str, got: &[String], want: &Value) {
        match strings(want) {
            Some(w) if w == got => {}
            Some(w) => {
                let i = w.iter().zip(got).position(|(a, b)| a != b).unwrap_or(w.len().min(got.len()));
                self.0.push(format!(
                    "{what}: {} items, expected {}; first difference at {i}: got {:?}, expected {:?}",
                    got.len(),
                    w.len(),
                    got.get(i),
                    w.get(i)
                ));
            }
            None => self.0.push(format!("{what}: expected value is not a list")),
        }
    }
    /// Ordered key/value pairs against a JSON object (compared as maps).
    fn fields(&mut self, what: &str, got: &[(String, String)], want: &Value) {
        let Some(obj) = want.as_object() else {
            self.0.push(format!("{what}: expected value is not an object"));
            return;
        };
        if obj.len() != got.len() {
            self.0.push(format!("{what}: got {} keys {got:?}, expected {}", got.len(), obj.len()));
        }
        for (k, v) in obj {
            match got.iter().find(|(gk, _)| gk == k) {
                Some((_, gv)) if v.as_str() == Some(gv.as_str()) => {}
                Some((_, gv)) => self.0.push(format!("{what}[{k}]: got {gv:?}, expected {v}")),
                None => self.0.push(format!("{what}: key {k:?} missing")),
            }
        }
    }
}

/// Checks the TRC reader on one corpus file.
pub fn check_trc(bytes: &[u8], name: &str, entry: &serde_json::Value, expect_error: bool) -> Vec<String> {
    let parsed = trc::parse(bytes, name);
    if expect_error {
        let mut out = Vec::new();
        if let Ok(t) = &parsed {
            out.push(format!("expected an error, parsed {} markers x {} rows", t.n_markers(), t.n_rows()));
        }
        if trc::read(bytes, name, None).is_ok() {
            out.push("expected an error from read()".into());
        }
        return out;
    }
    let t = match parsed {
        Ok(t) => t,
        Err(e) => return vec![format!("parse failed: {e}")],
    };
    let x = &entry["expected"];
    if x.is_null() {
        return vec!["entry has no expected values".into()];
    }
    let mut o = Out(Vec::new());
    o.text("line_endings", &t.line_endings, &x["line_endings"]);
    o.list("path_file_type_line", &t.path_file_type, &x["path_file_type_line"]);
    o.fields("header", &t.header, &x["header"]);
    o.list("marker_labels", &t.names, &x["marker_labels"]);
    o.count("label_row_field_count", t.label_row_fields, &x["label_row_field_count"]);
    if let Some(want) = strings(&x["axis_row_first"]) {
        let got: Vec<String> = t.axis_row.clone().unwrap_or_default().into_iter().take(want.len()).collect();
        if got != want {
            o.0.push(format!("axis_row_first: got {got:?}, expected {want:?}"));
        }
    }
    o.count("n_markers_header", t.num_markers_header.unwrap_or(usize::MAX), &x["n_markers_header"]);
    o.count("n_markers_labels", t.names.len(), &x["n_markers_labels"]);
    o.count("max_markers_present_in_rows", t.max_markers_present_in_rows, &x["max_markers_present_in_rows"]);
    o.count("n_rows", t.n_rows(), &x["n_rows"]);
    o.count("n_frames_header", t.num_frames_header.unwrap_or(usize::MAX), &x["n_frames_header"]);
    let frame_count = |fr: Option<&i64>| fr.and_then(|&v| usize::try_from(v).ok()).unwrap_or(usize::MAX);
    o.count("first_frame", frame_count(t.frames.first()), &x["first_frame"]);
    o.count("last_frame", frame_count(t.frames.last()), &x["last_frame"]);
    o.num("first_time", t.times_file.first().copied().unwrap_or(f64::NAN), &x["first_time"], same);
    o.num("last_time", t.times_file.last().copied().unwrap_or(f64::NAN), &x["last_time"], same);
    o.num("data_rate", t.data_rate, &x["data_rate"], |a, b| close(a, b, 0.0, 1e-6));
    o.text("units", &t.units, &x["units"]);
    o.count("n_missing_marker_samples", t.n_missing_samples, &x["n_missing_marker_samples"]);
    o.count("n_nan_tokens", t.n_nan_tokens, &x["n_nan_tokens"]);
    o.count("n_blank_cells", t.n_blank_cells, &x["n_blank_cells"]);
    o.count("n_ragged_rows", t.n_ragged_rows, &x["n_ragged_rows"]);
    o.count("max_fields_per_row", t.max_fields_per_row, &x["max_fields_per_row"]);
    match x["unparseable_tokens"].as_array() {
        Some(want) => {
            o.count("unparseable tokens", t.n_unparseable, &Value::from(want.len()));
            // The reader quotes the first few (`line L cell C: "tok"`).
            for w in want.iter().take(t.unparseable_examples.len()) {
                let tok = format!("{:?}", w.as_str().unwrap_or_default().trim());
                if !t.unparseable_examples.iter().any(|e| e.ends_with(&tok)) {
                    o.0.push(format!("unparseable token {tok} not among {:?}", t.unparseable_examples));
                }
            }
        }
        None => o.0.push(format!("unparseable_tokens: expected a list, got {}", x["unparseable_tokens"])),
    }

    let sample_of = |m: usize, r: usize| t.points.get(m).and_then(|p| p.get(r)).copied();
    for s in x["samples"].as_array().map(|a| a.as_slice()).unwrap_or_default() {
        let (Some(m), Some(r)) = (usize_of(&s["marker_index"]), usize_of(&s["row_index"])) else {
            o.0.push(format!("sample without indices: {s}"));
            continue;
        };
        let at = format!("sample marker {m} row {r}");
        if t.labels.get(m).map(|l| l.as_str()) != s["label"].as_str() {
            o.0.push(format!("{at}: label {:?}, expected {}", t.labels.get(m), s["label"]));
        }
        o.count(&format!("{at} frame"), frame_count(t.frames.get(r)), &s["frame"]);
        o.num(&format!("{at} time"), t.times_file.get(r).copied().unwrap_or(f64::NAN), &s["time"], same);
        let got = sample_of(m, r);
        match (s["xyz"].as_array(), got) {
            (None, Some(p)) if p.iter().all(|c| c.is_nan()) => {}
            (None, p) => o.0.push(format!("{at}: expected missing, got {p:?}")),
            (Some(w), Some(p)) if w.len() == 3 && (0..3).all(|k| same(p[k], f(&w[k]))) => {}
            (Some(w), p) => o.0.push(format!("{at}: got {p:?}, expected {w:?}")),
        }
    }
    if let Some(want) = x["sum_present_xyz"].as_array() {
        let mut sum = [0.0; 3];
        for p in t.points.iter().flatten().filter(|p| p.iter().all(|c| c.is_finite())) {
            for k in 0..3 {
                sum[k] += p[k];
            }
        }
        for k in 0..3 {
            o.num(&format!("sum_present_xyz[{k}]"), sum[k], &want[k], |a, b| close(a, b, 1e-9, 1e-6));
        }
    }
    trc_anchors(&t, entry, &mut o);
    trc_recording(&t, name, x, &mut o);
    o.0
}

/// BTK / OpenSim test-suite assertions stored with the entry.
fn trc_anchors(t: &trc::Trc, entry: &Value, o: &mut Out) {
    for a in entry["third_party"]["anchors"].as_array().map(|a| a.as_slice()).unwrap_or_default() {
        let m = usize_of(&a["marker"]).unwrap_or(usize::MAX);
        let r = usize_of(&a["row"]).unwrap_or(usize::MAX);
        let p = t.points.get(m).and_then(|v| v.get(r)).copied();
        match a["kind"].as_str().unwrap_or_default() {
            "field" => {
                let tol = f(&a["tol"]).max(0.0);
                let got = match a["path"].as_str().unwrap_or_default() {
                    "first_frame" => t.frames.first().map(|&v| v as f64),
                    "data_rate" => Some(t.data_rate),
                    "n_markers_labels" => Some(t.names.len() as f64),
                    "n_rows" => Some(t.n_rows() as f64),
                    other => {
                        o.0.push(format!("anchor field {other:?} not known to the checker"));
                        continue;
                    }
                };
                if !got.is_some_and(|g| (g - f(&a["value"])).abs() <= tol) {
                    o.0.push(format!("anchor {a}: got {got:?}"));
                }
            }
            "marker" => {
                let axis = usize_of(&a["axis"]).unwrap_or(3);
                let got = p.and_then(|p| p.get(axis).copied()).unwrap_or(f64::NAN);
                if !close(got, f(&a["value"]), f(&a["tol"]).max(0.0), 0.0) {
                    o.0.push(format!("anchor {a}: got {got}"));
                }
            }
            "missing" => {
                if !p.is_some_and(|p| p.iter().all(|c| c.is_nan())) {
                    o.0.push(format!("anchor {a}: got {p:?}"));
                }
            }
            other => o.0.push(format!("anchor kind {other:?} not known to the checker")),
        }
    }
}

/// The converted recording: metres, NaN for missing, a time base that reaches the
/// file's first and last times.
fn trc_recording(t: &trc::Trc, name: &str, x: &Value, o: &mut Out) {
    let rec = trc::to_recording(t, name, None);
    let Some(ts) = rec.stream("markers") else {
        o.0.push("recording has no markers stream".into());
        return;
    };
    if ts.channels.len() != t.n_markers() || ts.len != t.n_rows() {
        o.0.push(format!(
            "recording: {} channels x {}, expected {} x {}",
            ts.channels.len(),
            ts.len,
            t.n_markers(),
            t.n_rows()
        ));
        return;
    }
    let scale = match t.units.as_str() {
        "mm" => 1e-3,
        "cm" => 1e-2,
        "m" => 1.0,
        _ => f64::NAN,
    };
    o.num("recording start_s", ts.start_s, &x["first_time"], same);
    let last = f(&x["last_time"]);
    if ts.len > 0 && !close(ts.time(ts.len - 1), last, 0.5 / ts.rate_hz, 0.0) {
        o.0.push(format!("recording: last sample at {} s, file's last time {last} s", ts.time(ts.len - 1)));
    }
    let mut missing = 0;
    for (m, ch) in ts.channels.iter().enumerate() {
        if ch.unit != "m" || ch.kind != ChannelKind::Marker {
            o.0.push(format!("channel {}: unit {:?}, kind {:?}", ch.name, ch.unit, ch.kind));
        }
        missing += ch.n_missing();
        let Samples::Point(v) = &ch.samples else {
            o.0.push(format!("channel {} is not a point channel", ch.name));
            continue;
        };
        for (r, (got, src)) in v.iter().zip(t.points.get(m).map(|p| p.as_slice()).unwrap_or_default()).enumerate() {
            let ok = if src.iter().all(|c| c.is_finite()) {
                (0..3).all(|k| close(got[k], src[k] * scale, 1e-15, 1e-12))
            } else {
                got.iter().all(|c| c.is_nan())
            };
            if !ok {
                o.0.push(format!("channel {} row {r}: {got:?} from {src:?} {}", ch.name, t.units));
                break;
            }
        }
    }
    o.count("recording missing samples", missing, &x["n_missing_marker_samples"]);
}

/// Checks the MOT/STO reader on one corpus file.
pub fn check_mot(bytes: &[u8], name: &str, entry: &serde_json::Value, expect_error: bool) -> Vec<String> {
    let parsed = mot::parse(bytes, name);
    if expect_error {
        return match parsed {
            Ok(m) => vec![format!("expected an error, parsed {} columns x {} rows", m.columns.len(), m.n_rows())],
            Err(_) => Vec::new(),
        };
    }
    let m = match parsed {
        Ok(m) => m,
        Err(e) => return vec![format!("parse failed: {e}")],
    };
    let x = &entry["expected"];
    if x.is_null() {
        return vec!["entry has no expected values".into()];
    }
    let mut o = Out(Vec::new());
    o.text("line_endings", &m.line_endings, &x["line_endings"]);
    o.list("header_lines", &m.header_lines, &x["header_lines"]);
    o.fields("header_fields", &m.header_fields, &x["header_fields"]);
    o.text("delimiter", m.delimiter.as_str(), &x["delimiter"]);
    o.list("columns", &m.columns, &x["columns"]);
    o.count("n_columns", m.columns.len(), &x["n_columns"]);
    o.count("n_rows", m.n_rows(), &x["n_rows"]);
    if let Some(want) = x["row_field_counts"].as_array() {
        let want: Vec<Option<usize>> = want.iter().map(usize_of).collect();
        let got: Vec<Option<usize>> = m.row_field_counts.iter().map(|&c| Some(c)).collect();
        if got != want {
            o.0.push(format!("row_field_counts: got {got:?}, expected {want:?}"));
        }
    }
    o.num("first_time", m.time.first().copied().unwrap_or(f64::NAN), &x["first_time"], same);
    o.num("last_time", m.time.last().copied().unwrap_or(f64::NAN), &x["last_time"], same);
    o.count("n_nan", m.n_nan, &x["n_nan"]);
    for s in x["samples"].as_array().map(|a| a.as_slice()).unwrap_or_default() {
        let (Some(j), Some(r)) = (usize_of(&s["column_index"]), usize_of(&s["row_index"])) else {
            o.0.push(format!("sample without indices: {s}"));
            continue;
        };
        let at = format!("sample column {j} row {r}");
        if m.columns.get(j).map(|c| c.as_str()) != s["column"].as_str() {
            o.0.push(format!("{at}: column {:?}, expected {}", m.columns.get(j), s["column"]));
        }
        o.num(&format!("{at} time"), m.time.get(r).copied().unwrap_or(f64::NAN), &s["time"], same);
        let got = m.data.get(j).and_then(|c| c.get(r)).copied().unwrap_or(f64::NAN);
        o.num(&format!("{at} value"), got, &s["value"], same);
    }
    if let Some(want) = x["column_sums"].as_array() {
        if want.len() != m.data.len() {
            o.0.push(format!("column_sums: {} columns, expected {}", m.data.len(), want.len()));
        }
        for (j, (col, w)) in m.data.iter().zip(want).enumerate() {
            let sum: f64 = col.iter().filter(|v| !v.is_nan()).sum();
            o.num(&format!("column_sums[{j}]"), sum, w, |a, b| close(a, b, 1e-9, 1e-6));
        }
    }
    mot_recording(&m, name, &mut o);
    o.0
}

/// The converted recording: one channel per non-time column, angle columns
/// converted deg -> rad exactly when the file says inDegrees=yes.
fn mot_recording(m: &mot::Mot, name: &str, o: &mut Out) {
    let rec = mot::to_recording(m, name);
    let Some(ts) = rec.stream("table") else {
        o.0.push("recording has no table stream".into());
        return;
    };
    if ts.channels.len() + 1 != m.columns.len() || ts.len != m.n_rows() {
        o.0.push(format!(
            "recording: {} channels x {}, expected {} x {}",
            ts.channels.len(),
            ts.len,
            m.columns.len() - 1,
            m.n_rows()
        ));
        return;
    }
    if let Some(&t0) = m.time.first()
        && !same(ts.start_s, t0)
    {
        o.0.push(format!("recording start_s {} != first time {t0}", ts.start_s));
    }
    for (j, ch) in ts.channels.iter().enumerate() {
        let deg = ch.kind == ChannelKind::Angle && m.in_degrees == Some(true);
        if deg != (ch.source_unit == "deg") {
            o.0.push(format!(
                "channel {}: kind {:?} source unit {:?} with inDegrees {:?}",
                ch.name, ch.kind, ch.source_unit, m.in_degrees
            ));
        }
        let factor = if deg { std::f64::consts::PI / 180.0 } else { 1.0 };
        let Samples::Scalar(v) = &ch.samples else {
            o.0.push(format!("channel {} is not scalar", ch.name));
            continue;
        };
        let src = m.data.get(j + 1).map(|c| c.as_slice()).unwrap_or_default();
        if src.len() != v.len() {
            o.0.push(format!("channel {}: {} samples from {} values", ch.name, v.len(), src.len()));
            continue;
        }
        let bad =
            v.iter().zip(src).position(|(&g, &s)| !(g.is_nan() && s.is_nan() || close(g, s * factor, 1e-15, 1e-12)));
        if let Some(r) = bad {
            o.0.push(format!("channel {} row {r}: {:?} from {:?}", ch.name, v.get(r), src.get(r)));
        }
    }
    let translations =
        ts.channels.iter().filter(|c| c.name.ends_with("_tx") || c.name.ends_with("_ty") || c.name.ends_with("_tz"));
    for c in translations {
        if c.unit != "m" || c.kind == ChannelKind::Angle {
            o.0.push(format!("translation {}: kind {:?} unit {:?}", c.name, c.kind, c.unit));
        }
    }
}
