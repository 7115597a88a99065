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
    match format {
        "c3d" => c3d::check(&bytes, &name, entry, expect_error),
        "trc" => text::check_trc(&bytes, &name, entry, expect_error),
        "mot" | "sto" => text::check_mot(&bytes, &name, entry, expect_error),
        "motive_csv" => motive::check(&bytes, &name, entry, expect_error),
        other => vec![format!("unknown format {other:?}")],
    }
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
