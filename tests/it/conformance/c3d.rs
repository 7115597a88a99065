//! Conformance checks for the C3D reader against `expected.json` (see the corpus
//! README for the conventions and tolerances).
//!
//! Two documented deviations of the reference data are handled explicitly:
//! - `storage`/`point_scale` of a file with no points and no POINT:SCALE
//!   parameter (Kistler.c3d) are the reference reader's defaults (-1, float),
//!   not facts of the file (its header scale is +1 and its data are int16, which
//!   the analog values confirm). They are not compared for such files.
//! - When EVENT:TIMES is stored 1-D (PiG_Motion-FlatFoot-Full.c3d: dims [24]
//!   for 12 events), the expected event times are the first N raw values, not
//!   minute/second pairs. The checker then compares the raw TIMES values with
//!   the expected ones and checks that the reader's times are 60 x min + sec of
//!   consecutive pairs.

use super::{close, f};
use propel::readers::c3d::{C3d, C3dHeader, parse, parse_header};
use serde_json::Value;
use std::path::Path;

/// The C3D fields [`check`] compares (see `super::unknown_fields`).
pub const FIELDS: &[&str] = &[
    "header",
    "header.parameter_block",
    "header.magic",
    "header.processor",
    "header.processor_byte",
    "header.point_count",
    "header.analog_words_per_frame",
    "header.first_frame",
    "header.last_frame",
    "header.max_interpolation_gap",
    "header.scale",
    "header.data_start_block",
    "header.analog_samples_per_frame",
    "header.frame_rate",
    "header.label_range_key_12345",
    "header.event_label_key_12345",
    "header.event_count",
    "header.events",
    "header.events[].label",
    "header.events[].time",
    "header.events[].display",
    "header_error",
    "twin_check",
    "twin_check.twin",
    "twin_check.same_shape",
    "twin_check.valid_mask_equal",
    "twin_check.labels_equal",
    "twin_check.point_xyz_max_abs_diff",
    "twin_check.residual_max_abs_diff",
    "twin_check.analog_max_abs_diff",
    "expected.processor",
    "expected.storage",
    "expected.point_scale",
    "expected.points",
    "expected.points.count",
    "expected.points.labels",
    "expected.points.rate",
    "expected.points.units",
    "expected.points.frames",
    "expected.points.first_frame",
    "expected.points.last_frame",
    "expected.analog",
    "expected.analog.count",
    "expected.analog.labels",
    "expected.analog.rate",
    "expected.analog.samples_per_channel",
    "expected.analog.samples_per_frame",
    "expected.analog.gen_scale",
    "expected.point_counts",
    "expected.point_counts.n_samples",
    "expected.point_counts.n_residual_negative",
    "expected.point_counts.n_nonfinite_with_nonneg_residual",
    "expected.point_counts.n_valid",
    "expected.point_counts.sum_valid_xyz",
    "expected.point_samples",
    "expected.point_samples[].point_index",
    "expected.point_samples[].frame_index",
    "expected.point_samples[].label",
    "expected.point_samples[].valid",
    "expected.point_samples[].xyz",
    "expected.point_samples[].residual",
    "expected.point_samples[].note",
    "expected.analog_samples",
    "expected.analog_samples[].channel_index",
    "expected.analog_samples[].sample_index",
    "expected.analog_samples[].label",
    "expected.analog_samples[].value",
    "expected.analog_channel_sums",
    "expected.events",
    "expected.events[].label",
    "expected.events[].context",
    "expected.events[].time",
    "expected.header_events",
    "expected.header_events[].label",
    "expected.header_events[].time",
    "expected.header_events[].display",
    "expected.force_platform",
    "expected.force_platform.USED",
    "expected.force_platform.TYPE",
    "expected.force_platform.CHANNEL_shape",
    "expected.force_platform.CHANNEL",
    "expected.force_platform.ORIGIN_plate1",
    "expected.force_platform.CORNERS_plate1",
    "expected.force_platform.has_CAL_MATRIX",
    "expected.parameter_groups",
    "third_party",
    "third_party.anchors",
    "third_party.anchors[].kind",
    "third_party.anchors[].path",
    "third_party.anchors[].value",
    "third_party.anchors[].tol",
    "third_party.anchors[].point",
    "third_party.anchors[].frame",
    "third_party.anchors[].axis",
    "third_party.anchors[].channel",
    "third_party.anchors[].sample",
    "third_party.anchors[].index",
    "third_party.anchors[].label",
    "third_party.anchors[].time",
];

/// The only `point_samples[].note` expected.json writes: the sample is the first
/// valid frame of point 0 (checked as such).
const NOTE_FIRST_VALID: &str = "first valid frame of point 0";

const XYZ_ABS: f64 = 2e-4;
const XYZ_REL: f64 = 1e-6;
const RES_ABS: f64 = 1e-4;
const RES_REL: f64 = 1e-6;
const ANALOG_ABS: f64 = 1e-6;
const ANALOG_REL: f64 = 1e-6;
const SUM_REL: f64 = 1e-6;
const RATE_REL: f64 = 1e-6;

fn opt_str(v: &Value) -> Option<String> {
    v.as_str().map(str::to_string)
}

fn str_list(v: &Value) -> Vec<String> {
    v.as_array().map(|a| a.iter().map(|x| x.as_str().unwrap_or_default().to_string()).collect()).unwrap_or_default()
}

fn num_list(v: &Value) -> Vec<f64> {
    v.as_array().map(|a| a.iter().map(f).collect()).unwrap_or_default()
}

fn cmp_usize(out: &mut Vec<String>, what: &str, mine: usize, exp: &Value) {
    match exp.as_u64() {
        Some(e) if e as usize == mine => {}
        _ => out.push(format!("{what}: got {mine}, expected {exp}")),
    }
}

fn cmp_f64(out: &mut Vec<String>, what: &str, mine: f64, exp: &Value, abs: f64, rel: f64) {
    let e = f(exp);
    if !close(mine, e, abs, rel) {
        out.push(format!("{what}: got {mine}, expected {e}"));
    }
}

fn cmp_list(out: &mut Vec<String>, what: &str, mine: &[f64], exp: &[f64], abs: f64, rel: f64) {
    if mine.len() != exp.len() {
        out.push(format!("{what}: got {} values, expected {}", mine.len(), exp.len()));
        return;
    }
    for (i, (a, b)) in mine.iter().zip(exp).enumerate() {
        if !close(*a, *b, abs, rel) {
            out.push(format!("{what}[{i}]: got {a}, expected {b}"));
        }
    }
}

/// Compares the decoded 512-byte header with `entry["header"]`.
fn check_header(out: &mut Vec<String>, h: &C3dHeader, processor: &str, exp: &Value) {
    let n = |k: &str| exp[k].as_u64().unwrap_or(u64::MAX);
    let pairs: [(&str, u64); 10] = [
        ("parameter_block", u64::from(h.parameter_block)),
        ("magic", u64::from(h.magic)),
        ("processor_byte", u64::from(h.processor_byte)),
        ("point_count", u64::from(h.point_count)),
        ("analog_words_per_frame", u64::from(h.analog_words_per_frame)),
        ("first_frame", u64::from(h.first_frame)),
        ("last_frame", u64::from(h.last_frame)),
        ("max_interpolation_gap", u64::from(h.max_interpolation_gap)),
        ("data_start_block", u64::from(h.data_start_block)),
        ("analog_samples_per_frame", u64::from(h.analog_samples_per_frame)),
    ];
    for (k, mine) in pairs {
        if n(k) != mine {
            out.push(format!("header.{k}: got {mine}, expected {}", exp[k]));
        }
    }
    if exp["processor"].as_str() != Some(processor) {
        out.push(format!("header.processor: got {processor}, expected {}", exp["processor"]));
    }
    cmp_f64(out, "header.scale", f64::from(h.scale), &exp["scale"], 1e-9, 1e-6);
    cmp_f64(out, "header.frame_rate", f64::from(h.frame_rate), &exp["frame_rate"], 1e-9, 1e-6);
    if exp["label_range_key_12345"].as_bool() != Some(h.label_range_key) {
        out.push(format!("header.label_range_key_12345: got {}", h.label_range_key));
    }
    if exp["event_label_key_12345"].as_bool() != Some(h.event_label_key) {
        out.push(format!("header.event_label_key_12345: got {}", h.event_label_key));
    }
    if n("event_count") != u64::from(h.event_count) {
        out.push(format!("header.event_count: got {}, expected {}", h.event_count, exp["event_count"]));
    }
    check_header_events(out, "header.events", h, &exp["events"]);
}

fn check_header_events(out: &mut Vec<String>, what: &str, h: &C3dHeader, exp: &Value) {
    let exp = exp.as_array().cloned().unwrap_or_default();
    if exp.len() != h.events.len() {
        out.push(format!("{what}: got {} events, expected {}", h.events.len(), exp.len()));
        return;
    }
    for (i, (e, m)) in exp.iter().zip(&h.events).enumerate() {
        if e["label"].as_str() != Some(m.label.as_str()) {
            out.push(format!("{what}[{i}].label: got {:?}, expected {}", m.label, e["label"]));
        }
        cmp_f64(out, &format!("{what}[{i}].time"), m.time_s, &e["time"], 1e-6, 1e-6);
        if e["display"].as_u64() != Some(u64::from(m.display)) {
            out.push(format!("{what}[{i}].display: got {}, expected {}", m.display, e["display"]));
        }
    }
}

/// Checks one corpus entry; returns the mismatches (empty = pass). `dir` is the
/// corpus folder (for the Intel twin of a MIPS file).
pub fn check(dir: &Path, bytes: &[u8], name: &str, entry: &Value, expect_error: bool) -> Vec<String> {
    let mut out = Vec::new();
    let header_exp = &entry["header"];
    if !header_exp.is_null() {
        match parse_header(bytes, name) {
            Ok((h, p)) => check_header(&mut out, &h, p.as_str(), header_exp),
            Err(e) => out.push(format!("header expected but parse_header failed: {e}")),
        }
    }
    // The generator could not decode the header: neither may the reader.
    if let Some(why) = entry["header_error"].as_str()
        && let Ok((h, _)) = parse_header(bytes, name)
    {
        out.push(format!("header_error {why:?} expected, but parse_header read {} points", h.point_count));
    }
    let parsed = parse(bytes, name);
    if expect_error {
        if let Ok(c) = parsed {
            out.push(format!(
                "expected an error, but the file parsed ({} points, {} frames)",
                c.point_count(),
                c.frames_stored
            ));
        }
        return out;
    }
    let exp = &entry["expected"];
    if exp.is_null() {
        // Both reference readers fail on this file: only the header is given. A
        // tolerant read must at least agree with the header it read.
        if let Ok(c) = parsed
            && usize::from(c.header.point_count) != c.point_count()
            && c.param("POINT:USED").is_none()
        {
            out.push(format!("tolerant read: {} points but header says {}", c.point_count(), c.header.point_count));
        }
        return out;
    }
    let c = match parsed {
        Ok(c) => c,
        Err(e) => {
            out.push(format!("parse failed: {e}"));
            return out;
        }
    };
    check_parsed(&mut out, &c, exp);
    check_anchors(&mut out, &c, &entry["third_party"]["anchors"]);
    if !entry["twin_check"].is_null() {
        check_twin(&mut out, dir, &c, &entry["twin_check"]);
    }
    out
}

/// BTK test-suite assertions stored with the entry, against the reader.
fn check_anchors(out: &mut Vec<String>, c: &C3d, anchors: &Value) {
    let ix = |a: &Value, k: &str| a[k].as_u64().map_or(usize::MAX, |v| v as usize);
    for a in anchors.as_array().map(Vec::as_slice).unwrap_or_default() {
        let tol = f(&a["tol"]).max(0.0);
        let what = format!("anchor {a}");
        let num = |out: &mut Vec<String>, got: Option<f64>| match got {
            Some(g) if close(g, f(&a["value"]), tol, 0.0) => {}
            g => out.push(format!("{what}: got {g:?}")),
        };
        let text = |out: &mut Vec<String>, got: Option<&String>| {
            if got.map(String::as_str) != a["value"].as_str() {
                out.push(format!("{what}: got {got:?}"));
            }
        };
        match a["kind"].as_str().unwrap_or_default() {
            "field" => {
                let got = match a["path"].as_str().unwrap_or_default() {
                    "points.rate" => c.point_rate,
                    "points.count" => c.point_count() as f64,
                    "points.frames" => c.frames_stored as f64,
                    "analog.rate" => c.analog_rate,
                    "analog.count" => c.analog_count() as f64,
                    "analog.samples_per_channel" => c.analog_samples_per_channel() as f64,
                    "header.max_interpolation_gap" => f64::from(c.header.max_interpolation_gap),
                    other => {
                        out.push(format!("anchor field {other:?} not known to the checker"));
                        continue;
                    }
                };
                num(out, Some(got));
            }
            "fp" => {
                let Some(fp) = &c.force_platforms else {
                    out.push(format!("{what}: no FORCE_PLATFORM group"));
                    continue;
                };
                let ints = |v: &[i32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
                match a["path"].as_str().unwrap_or_default() {
                    "TYPE" => cmp_list(out, &what, &ints(&fp.types), &num_list(&a["value"]), tol, 0.0),
                    "CHANNEL" => cmp_list(out, &what, &ints(&fp.channel), &num_list(&a["value"]), tol, 0.0),
                    "ORIGIN_plate1" => {
                        let o: Vec<f64> = fp.origin.iter().take(3).copied().collect();
                        cmp_list(out, &what, &o, &num_list(&a["value"]), tol, 0.0);
                    }
                    "has_CAL_MATRIX" if a["value"].as_bool() != Some(fp.has_cal_matrix) => {
                        out.push(format!("{what}: got {}", fp.has_cal_matrix));
                    }
                    "has_CAL_MATRIX" => {}
                    other => out.push(format!("anchor fp {other:?} not known to the checker")),
                }
            }
            "label" => text(out, c.point_labels.get(ix(a, "point"))),
            "analog_label" => text(out, c.analog_labels.get(ix(a, "channel"))),
            "point" => {
                let got = c.points.get(ix(a, "point")).and_then(|t| t.xyz.get(ix(a, "frame")));
                num(out, got.and_then(|p| p.get(ix(a, "axis")).copied()));
            }
            "residual" => {
                let got = c.points.get(ix(a, "point")).and_then(|t| t.residual.get(ix(a, "frame")));
                num(out, got.map(|&r| f64::from(r)));
            }
            "analog" => num(out, c.analog.get(ix(a, "channel")).and_then(|ch| ch.get(ix(a, "sample"))).copied()),
            "header_event" => match c.header.events.get(ix(a, "index")) {
                Some(e)
                    if a["label"].as_str() == Some(e.label.as_str()) && close(e.time_s, f(&a["time"]), tol, 0.0) => {}
                e => out.push(format!("{what}: got {e:?}")),
            },
            other => out.push(format!("anchor kind {other:?} not known to the checker")),
        }
    }
}

/// A MIPS file against its Intel twin: the generator found them identical
/// (`same_shape`, `valid_mask_equal`, `labels_equal`, max differences), so the
/// reader must find the same.
fn check_twin(out: &mut Vec<String>, dir: &Path, c: &C3d, exp: &Value) {
    let rel = exp["twin"].as_str().unwrap_or_default();
    let path = dir.join(rel);
    let twin = match std::fs::read(&path)
        .map_err(|e| e.to_string())
        .and_then(|b| parse(&b, &path.display().to_string()).map_err(|e| e.to_string()))
    {
        Ok(t) => t,
        Err(e) => {
            out.push(format!("twin_check: cannot read twin {rel}: {e}"));
            return;
        }
    };
    let same_shape = c.point_count() == twin.point_count()
        && c.frames_stored == twin.frames_stored
        && c.analog_count() == twin.analog_count()
        && c.analog_samples_per_channel() == twin.analog_samples_per_channel();
    let valid_mask_equal = same_shape
        && c.points.iter().zip(&twin.points).all(|(a, b)| (0..a.xyz.len()).all(|i| a.valid(i) == b.valid(i)));
    let labels_equal = c.point_labels == twin.point_labels && c.analog_labels == twin.analog_labels;
    for (key, got) in
        [("same_shape", same_shape), ("valid_mask_equal", valid_mask_equal), ("labels_equal", labels_equal)]
    {
        if exp[key].as_bool() != Some(got) {
            out.push(format!("twin_check.{key}: got {got}, expected {} (twin {rel})", exp[key]));
        }
    }
    if !same_shape {
        return;
    }
    let max_diff = |pairs: &mut dyn Iterator<Item = (f64, f64)>| {
        pairs.filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    };
    let xyz =
        max_diff(
            &mut c.points.iter().zip(&twin.points).flat_map(|(a, b)| {
                a.xyz.iter().zip(&b.xyz).flat_map(|(p, q)| p.iter().copied().zip(q.iter().copied()))
            }),
        );
    let res = max_diff(
        &mut c
            .points
            .iter()
            .zip(&twin.points)
            .flat_map(|(a, b)| a.residual.iter().zip(&b.residual).map(|(&p, &q)| (f64::from(p), f64::from(q)))),
    );
    let analog =
        max_diff(&mut c.analog.iter().zip(&twin.analog).flat_map(|(a, b)| a.iter().copied().zip(b.iter().copied())));
    for (key, got) in [("point_xyz_max_abs_diff", xyz), ("residual_max_abs_diff", res), ("analog_max_abs_diff", analog)]
    {
        if got.is_nan() || got > f(&exp[key]) + 1e-12 {
            out.push(format!("twin_check.{key}: got {got}, expected at most {} (twin {rel})", exp[key]));
        }
    }
}

fn check_parsed(out: &mut Vec<String>, c: &C3d, exp: &Value) {
    // processor / storage / scale
    if exp["processor"].as_str() != Some(c.processor.as_str()) {
        out.push(format!("processor: got {}, expected {}", c.processor.as_str(), exp["processor"]));
    }
    let scale_defined = c.param("POINT:SCALE").is_some() || c.point_count() > 0;
    if scale_defined {
        if exp["storage"].as_str() != Some(c.storage.as_str()) {
            out.push(format!("storage: got {}, expected {}", c.storage.as_str(), exp["storage"]));
        }
        cmp_f64(out, "point_scale", c.point_scale, &exp["point_scale"], 1e-9, 1e-6);
    }

    // points
    let p = &exp["points"];
    cmp_usize(out, "points.count", c.point_count(), &p["count"]);
    if str_list(&p["labels"]) != c.point_labels {
        out.push(format!("points.labels: got {:?}, expected {}", c.point_labels, p["labels"]));
    }
    cmp_f64(out, "points.rate", c.point_rate, &p["rate"], 1e-9, RATE_REL);
    if opt_str(&p["units"]) != c.point_units {
        out.push(format!("points.units: got {:?}, expected {}", c.point_units, p["units"]));
    }
    cmp_usize(out, "points.frames", c.frames_stored, &p["frames"]);
    cmp_usize(out, "points.first_frame", usize::from(c.header.first_frame), &p["first_frame"]);
    cmp_usize(out, "points.last_frame", usize::from(c.header.last_frame), &p["last_frame"]);

    // analog
    let a = &exp["analog"];
    cmp_usize(out, "analog.count", c.analog_count(), &a["count"]);
    if str_list(&a["labels"]) != c.analog_labels {
        out.push(format!("analog.labels: got {:?}, expected {}", c.analog_labels, a["labels"]));
    }
    cmp_f64(out, "analog.rate", c.analog_rate, &a["rate"], 1e-9, RATE_REL);
    cmp_usize(out, "analog.samples_per_channel", c.analog_samples_per_channel(), &a["samples_per_channel"]);
    cmp_usize(out, "analog.samples_per_frame", c.analog_samples_per_frame, &a["samples_per_frame"]);
    match (c.analog_gen_scale, a["gen_scale"].as_f64()) {
        (None, None) => {}
        (Some(m), Some(e)) if close(m, e, 1e-12, 1e-6) => {}
        (m, _) => out.push(format!("analog.gen_scale: got {m:?}, expected {}", a["gen_scale"])),
    }

    check_point_data(out, c, exp);
    check_analog_data(out, c, exp);
    check_events(out, c, &exp["events"]);
    check_header_events(out, "header_events", &c.header, &exp["header_events"]);
    check_force_platform(out, c, &exp["force_platform"]);
    let groups = str_list(&exp["parameter_groups"]);
    if groups != c.group_names() {
        out.push(format!("parameter_groups: got {:?}, expected {groups:?}", c.group_names()));
    }
}

fn check_point_data(out: &mut Vec<String>, c: &C3d, exp: &Value) {
    let pc = &exp["point_counts"];
    let (mut n_neg, mut n_nonfinite, mut n_valid) = (0usize, 0usize, 0usize);
    let mut sum = [0.0f64; 3];
    for t in &c.points {
        for i in 0..t.residual.len() {
            if t.residual[i] < 0.0 {
                n_neg += 1;
            } else if !t.xyz[i].iter().all(|v| v.is_finite()) {
                n_nonfinite += 1;
            }
            if t.valid(i) {
                n_valid += 1;
                for (acc, v) in sum.iter_mut().zip(t.xyz[i]) {
                    *acc += v;
                }
            }
        }
    }
    cmp_usize(out, "point_counts.n_samples", c.point_count() * c.frames_stored, &pc["n_samples"]);
    cmp_usize(out, "point_counts.n_residual_negative", n_neg, &pc["n_residual_negative"]);
    cmp_usize(
        out,
        "point_counts.n_nonfinite_with_nonneg_residual",
        n_nonfinite,
        &pc["n_nonfinite_with_nonneg_residual"],
    );
    cmp_usize(out, "point_counts.n_valid", n_valid, &pc["n_valid"]);
    cmp_list(out, "point_counts.sum_valid_xyz", &sum, &num_list(&pc["sum_valid_xyz"]), 1e-6, SUM_REL);

    for s in exp["point_samples"].as_array().cloned().unwrap_or_default() {
        let pi = s["point_index"].as_u64().unwrap_or(u64::MAX) as usize;
        let fi = s["frame_index"].as_u64().unwrap_or(u64::MAX) as usize;
        let what = format!("point_samples[point {pi}, frame {fi}]");
        let Some(t) = c.points.get(pi) else {
            out.push(format!("{what}: no such point"));
            continue;
        };
        if fi >= t.xyz.len() {
            out.push(format!("{what}: no such frame"));
            continue;
        }
        if let Some(l) = s["label"].as_str()
            && c.point_labels.get(pi).map(String::as_str) != Some(l)
        {
            out.push(format!("{what}: label {:?}, expected {l:?}", c.point_labels.get(pi)));
        }
        match s["note"].as_str() {
            None => {}
            Some(NOTE_FIRST_VALID) => {
                let first = (0..t.xyz.len()).find(|&i| t.valid(i));
                if pi != 0 || first != Some(fi) {
                    out.push(format!("{what}: noted as the first valid frame of point 0, which is {first:?}"));
                }
            }
            Some(other) => out.push(format!("{what}: note {other:?} not known to the checker")),
        }
        let valid = t.valid(fi);
        if s["valid"].as_bool() != Some(valid) {
            out.push(format!("{what}: valid {valid}, expected {}", s["valid"]));
        }
        if s["xyz"].is_null() {
            if valid {
                out.push(format!("{what}: expected an invalid sample, got {:?}", t.xyz[fi]));
            }
        } else {
            cmp_list(out, &format!("{what}.xyz"), &t.xyz[fi], &num_list(&s["xyz"]), XYZ_ABS, XYZ_REL);
        }
        cmp_f64(out, &format!("{what}.residual"), f64::from(t.residual[fi]), &s["residual"], RES_ABS, RES_REL);
    }
}

fn check_analog_data(out: &mut Vec<String>, c: &C3d, exp: &Value) {
    for s in exp["analog_samples"].as_array().cloned().unwrap_or_default() {
        let ci = s["channel_index"].as_u64().unwrap_or(u64::MAX) as usize;
        let si = s["sample_index"].as_u64().unwrap_or(u64::MAX) as usize;
        let what = format!("analog_samples[channel {ci}, sample {si}]");
        let Some(v) = c.analog.get(ci).and_then(|ch| ch.get(si)) else {
            out.push(format!("{what}: no such sample"));
            continue;
        };
        if let Some(l) = s["label"].as_str()
            && c.analog_labels.get(ci).map(String::as_str) != Some(l)
        {
            out.push(format!("{what}: label {:?}, expected {l:?}", c.analog_labels.get(ci)));
        }
        cmp_f64(out, &what, *v, &s["value"], ANALOG_ABS, ANALOG_REL);
    }
    let sums: Vec<f64> = c.analog.iter().map(|ch| ch.iter().sum()).collect();
    cmp_list(out, "analog_channel_sums", &sums, &num_list(&exp["analog_channel_sums"]), 1e-6, SUM_REL);
}

fn check_events(out: &mut Vec<String>, c: &C3d, exp: &Value) {
    if exp.is_null() {
        if c.has_event_group {
            out.push(format!("events: expected no EVENT group, got one with {} events", c.events.len()));
        }
        return;
    }
    let exp = exp.as_array().cloned().unwrap_or_default();
    if exp.len() != c.events.len() {
        out.push(format!("events: got {} events, expected {}", c.events.len(), exp.len()));
        return;
    }
    let times_p = c.param("EVENT:TIMES");
    let one_d = times_p.is_some_and(|p| p.dims.len() == 1);
    let raw = times_p.map(|p| p.f64_values()).unwrap_or_default();
    for (i, (e, m)) in exp.iter().zip(&c.events).enumerate() {
        if e["label"].as_str() != Some(m.label.as_str()) {
            out.push(format!("events[{i}].label: got {:?}, expected {}", m.label, e["label"]));
        }
        if opt_str(&e["context"]) != m.context {
            out.push(format!("events[{i}].context: got {:?}, expected {}", m.context, e["context"]));
        }
        if one_d {
            // Reference data read a 1-D TIMES array element-wise (see the module docs).
            let r = raw.get(i).copied().unwrap_or(f64::NAN);
            cmp_f64(out, &format!("events[{i}].time (raw EVENT:TIMES[{i}])"), r, &e["time"], 1e-6, 1e-6);
            let pair = raw.get(2 * i).zip(raw.get(2 * i + 1)).map_or(f64::NAN, |(m, s)| 60.0 * m + s);
            if !close(m.time_s, pair, 1e-9, 1e-9) {
                out.push(format!("events[{i}].time: got {}, expected 60 x min + sec = {pair}", m.time_s));
            }
        } else {
            cmp_f64(out, &format!("events[{i}].time"), m.time_s, &e["time"], 1e-6, 1e-6);
        }
    }
}

fn check_force_platform(out: &mut Vec<String>, c: &C3d, exp: &Value) {
    let Some(fp) = &c.force_platforms else {
        if !exp.is_null() {
            out.push("force_platform: no FORCE_PLATFORM group read".into());
        }
        return;
    };
    if exp.is_null() {
        out.push("force_platform: expected no FORCE_PLATFORM group".into());
        return;
    }
    cmp_usize(out, "force_platform.USED", fp.used, &exp["USED"]);
    let ints = |v: &[i32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    cmp_list(out, "force_platform.TYPE", &ints(&fp.types), &num_list(&exp["TYPE"]), 0.0, 0.0);
    // The reference gives no shape (null) for an empty CHANNEL array (e.g. dims [6, 0]).
    if !(exp["CHANNEL_shape"].is_null() && fp.channel.is_empty()) {
        let dims: Vec<f64> = fp.channel_dims.iter().map(|&d| d as f64).collect();
        cmp_list(out, "force_platform.CHANNEL_shape", &dims, &num_list(&exp["CHANNEL_shape"]), 0.0, 0.0);
    }
    cmp_list(out, "force_platform.CHANNEL", &ints(&fp.channel), &num_list(&exp["CHANNEL"]), 0.0, 0.0);
    let first = |v: &[f64], n: usize| v.iter().take(n).copied().collect::<Vec<f64>>();
    cmp_list(out, "force_platform.ORIGIN_plate1", &first(&fp.origin, 3), &num_list(&exp["ORIGIN_plate1"]), 1e-9, 1e-6);
    cmp_list(
        out,
        "force_platform.CORNERS_plate1",
        &first(&fp.corners, 12),
        &num_list(&exp["CORNERS_plate1"]),
        1e-9,
        1e-6,
    );
    if exp["has_CAL_MATRIX"].as_bool() != Some(fp.has_cal_matrix) {
        out.push(format!(
            "force_platform.has_CAL_MATRIX: got {}, expected {}",
            fp.has_cal_matrix, exp["has_CAL_MATRIX"]
        ));
    }
    // The reported matrix: all values of the stored dimensions, and a 6 x 6 block
    // for each type-4 plate (the corpus gives presence only, not values).
    let n: usize = fp.cal_matrix_dims.iter().product();
    if (fp.has_cal_matrix && n != fp.cal_matrix.len()) || (!fp.has_cal_matrix && !fp.cal_matrix.is_empty()) {
        out.push(format!(
            "force_platform CAL_MATRIX: {} values for dims {:?} (present: {})",
            fp.cal_matrix.len(),
            fp.cal_matrix_dims,
            fp.has_cal_matrix
        ));
    }
    if fp.has_cal_matrix {
        for (i, _) in fp.types.iter().enumerate().take(fp.used).filter(|(_, t)| **t == 4) {
            if fp.cal_matrix_of(i).map(<[f64]>::len) != Some(36)
                || fp.cal_matrix_dims.get(..2) != Some(&[6usize, 6][..])
            {
                out.push(format!("force_platform CAL_MATRIX: type-4 plate {} has no 6 x 6 block", i + 1));
            }
        }
    }
}
