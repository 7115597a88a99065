//! Reader conformance against ../shared/conformance (or PROPEL_CONFORMANCE_DIR):
//! every file in expected.json is read and its values compared within the
//! tolerances of that corpus's README. Files marked "expect error" must give an
//! error, not a panic.

mod c3d;
mod motive;
mod text;

use serde_json::Value;
use std::path::{Path, PathBuf};

pub fn corpus_dir() -> PathBuf {
    std::env::var_os("PROPEL_CONFORMANCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/conformance"))
}

/// `|a - b| <= abs + rel * |b|`
pub fn close(a: f64, b: f64, abs: f64, rel: f64) -> bool {
    (a - b).abs() <= abs + rel * b.abs()
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Entry fields that describe the corpus, not what a reader returns (see the
/// README, "Schema"): where the file comes from, what it exercises, and the
/// results of the generator's own cross-checks. `sha256` identifies the file;
/// the checker compares `size_bytes` instead (no hash crate in the project).
const INFO: &[&str] = &[
    "file",
    "format",
    "sha256",
    "source",
    "licence",
    "vendor",
    "exercises",
    "notes",
    "status",
    "readers",
    "cross_check",
    "disagreements",
    "expected_from",
    "prefer",
    "known_reader_deviations",
    "third_party_check",
    "header_events_check",
    "third_party.source",
    "third_party.note",
];

/// Fields every format's checker compares.
const COMMON: &[&str] = &["size_bytes", "expect_error", "expected"];

/// Every field of `entry` that is neither in `known` (the paths a checker
/// compares: `expected.points.count`, `expected.point_samples[].xyz`) nor in
/// [`INFO`]/[`COMMON`], as "unknown expected field PATH". A known path with known
/// sub-paths is descended into (objects, and the objects of arrays as `[]`);
/// any other known path is compared whole by its checker (e.g. the TRC `header`
/// map). So a field added to expected.json fails the run until a check for it
/// is written, instead of being skipped.
pub fn unknown_fields(entry: &Value, known: &[&str]) -> Vec<String> {
    let all: Vec<&str> = INFO.iter().chain(COMMON).chain(known).copied().collect();
    let mut out = Vec::new();
    walk(entry, "", &all, &mut out);
    out
}

fn walk(v: &Value, prefix: &str, known: &[&str], out: &mut Vec<String>) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                if !known.contains(&path.as_str()) {
                    out.push(format!("unknown expected field {path:?} (no check compares it)"));
                    continue;
                }
                let (dot, arr) = (format!("{path}."), format!("{path}[]."));
                if known.iter().any(|p| p.starts_with(&dot) || p.starts_with(&arr)) {
                    walk(child, &path, known, out);
                }
            }
        }
        Value::Array(items) => {
            let path = format!("{prefix}[]");
            for item in items.iter().filter(|i| i.is_object()) {
                walk(item, &path, known, out);
            }
        }
        _ => {}
    }
}

/// Checks one corpus entry. Returns the list of mismatches (empty = pass).
fn check_entry(dir: &Path, entry: &Value) -> Vec<String> {
    let rel = entry["file"].as_str().unwrap_or_default();
    let path = dir.join(rel);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) => return vec![format!("cannot read {}: {e}", path.display())],
    };
    let expect_error = entry["expect_error"].as_bool().unwrap_or(false);
    let format = entry["format"].as_str().unwrap_or_default();
    let name = path.display().to_string();
    let (mut out, known) = match format {
        "c3d" => (c3d::check(dir, &bytes, &name, entry, expect_error), c3d::FIELDS),
        "trc" => (text::check_trc(&bytes, &name, entry, expect_error), text::TRC_FIELDS),
        "mot" | "sto" => (text::check_mot(&bytes, &name, entry, expect_error), text::MOT_FIELDS),
        "motive_csv" => (motive::check(&bytes, &name, entry, expect_error), motive::FIELDS),
        other => return vec![format!("unknown format {other:?}")],
    };
    if entry["size_bytes"].as_u64() != Some(bytes.len() as u64) {
        out.push(format!("size_bytes: file has {} bytes, expected {}", bytes.len(), entry["size_bytes"]));
    }
    out.extend(unknown_fields(entry, known));
    out
}

/// The walker reports what it does not know, at every depth, and descends only
/// into fields with known sub-fields.
#[test]
fn conformance_unknown_expected_fields_fail() {
    let entry = serde_json::json!({
        "file": "x", "format": "trc", "size_bytes": 1, "expected": {
            "n_rows": 2, "header": {"AnyKey": "1"}, "samples": [{"time": 0.0, "extra": 1}],
            "new_field": 3
        },
        "new_top": true
    });
    let known = ["expected.n_rows", "expected.header", "expected.samples", "expected.samples[].time"];
    let mut got = unknown_fields(&entry, &known);
    got.sort();
    assert_eq!(
        got,
        [
            "unknown expected field \"expected.new_field\" (no check compares it)",
            "unknown expected field \"expected.samples[].extra\" (no check compares it)",
            "unknown expected field \"new_top\" (no check compares it)",
        ]
    );
}

#[test]
fn conformance_corpus() {
    let dir = corpus_dir();
    let text = std::fs::read_to_string(dir.join("expected.json"))
        .unwrap_or_else(|e| panic!("conformance corpus not found at {}: {e}", dir.display()));
    let doc: Value = serde_json::from_str(&text).expect("expected.json is JSON");
    let files = doc["files"].as_array().expect("files array");
    let mut failed = Vec::new();
    for entry in files {
        let problems = std::panic::catch_unwind(|| check_entry(&dir, entry))
            .unwrap_or_else(|_| vec!["reader panicked".to_string()]);
        if !problems.is_empty() {
            failed.push(format!("{}:\n    {}", entry["file"], problems.join("\n    ")));
        }
    }
    println!("conformance: {} files passed / {} total", files.len() - failed.len(), files.len());
    assert!(failed.is_empty(), "conformance failures:\n{}", failed.join("\n"));
}
