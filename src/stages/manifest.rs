//! The per-subject manifest (`derived/<subject>/manifest.json`): for every stage its
//! fingerprint parts (stage version, config section, input file hashes), its outputs
//! with their hashes, and whether it succeeded. `status` compares the current state
//! against it to say what is stale and why.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::UNIX_EPOCH;

/// Identity of a file's content, with the (size, mtime) it had when hashed so an
/// unchanged file need not be hashed again (DVC's approach).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct FileRecord {
    pub hash: String,
    pub size: u64,
    pub mtime_ns: u128,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    Ok,
    Failed,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StageRecord {
    pub status: RunStatus,
    pub version: u32,
    /// blake3 over version, config and input hashes.
    pub fingerprint: String,
    pub config: serde_json::Value,
    /// Input paths (relative to the config folder) -> record.
    pub inputs: BTreeMap<String, FileRecord>,
    /// Output paths (relative to the config folder) -> record.
    pub outputs: BTreeMap<String, FileRecord>,
    pub error: Option<String>,
    pub summary: Option<String>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub stages: BTreeMap<String, StageRecord>,
}

impl Manifest {
    pub fn path(subject_dir: &Path) -> PathBuf {
        subject_dir.join("manifest.json")
    }

    /// Loads the manifest; a missing or unreadable one counts as empty (everything re-runs).
    pub fn load(subject_dir: &Path) -> Manifest {
        std::fs::read(Self::path(subject_dir)).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default()
    }

    /// Saves atomically.
    pub fn save(&self, subject_dir: &Path) -> std::io::Result<()> {
        let text = serde_json::to_vec_pretty(self).map_err(std::io::Error::other)?;
        crate::atomic::write_bytes(&Self::path(subject_dir), &text)
    }

    /// Every (size, mtime) -> hash record the manifest knows, for the hash cache.
    pub fn known_records(&self) -> BTreeMap<String, FileRecord> {
        let mut m = BTreeMap::new();
        for r in self.stages.values() {
            for (k, v) in r.inputs.iter().chain(r.outputs.iter()) {
                m.insert(k.clone(), v.clone());
            }
        }
        m
    }
}

/// Hashes files, reusing a known hash when size and mtime are unchanged.
pub struct Hasher {
    known: BTreeMap<String, FileRecord>,
}

impl Hasher {
    pub fn new(known: BTreeMap<String, FileRecord>) -> Self {
        Hasher { known }
    }

    /// Record of the file at `abs` (keyed as `key`), or None if it does not exist.
    pub fn record(&mut self, key: &str, abs: &Path) -> std::io::Result<Option<FileRecord>> {
        let md = match std::fs::metadata(abs) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e),
        };
        let size = md.len();
        let mtime_ns = md.modified().ok().and_then(|t| t.duration_since(UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
        if let Some(k) = self.known.get(key)
            && k.size == size
            && k.mtime_ns == mtime_ns
            && mtime_ns != 0
        {
            return Ok(Some(k.clone()));
        }
        let mut h = blake3::Hasher::new();
        h.update_reader(std::fs::File::open(abs)?)?;
        let rec = FileRecord { hash: h.finalize().to_hex().to_string(), size, mtime_ns };
        self.known.insert(key.to_string(), rec.clone());
        Ok(Some(rec))
    }
}

/// Fingerprint of a stage: blake3 over its version, canonical config JSON and input hashes.
pub fn fingerprint(version: u32, config: &serde_json::Value, inputs: &BTreeMap<String, FileRecord>) -> String {
    let mut h = blake3::Hasher::new();
    h.update(&version.to_le_bytes());
    h.update(config.to_string().as_bytes());
    for (k, v) in inputs {
        h.update(k.as_bytes());
        h.update(b"\0");
        h.update(v.hash.as_bytes());
    }
    h.finalize().to_hex().to_string()
}

/// Dotted keys whose values differ between two config sections, with old -> new.
pub fn config_diff(old: &serde_json::Value, new: &serde_json::Value) -> Vec<String> {
    fn walk(prefix: &str, a: Option<&serde_json::Value>, b: Option<&serde_json::Value>, out: &mut Vec<String>) {
        use serde_json::Value::Object;
        match (a, b) {
            (Some(Object(x)), Some(Object(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&p, x.get(k), y.get(k), out);
                }
            }
            (a, b) if a != b => {
                let show = |v: Option<&serde_json::Value>| v.map_or("(absent)".to_string(), |v| v.to_string());
                out.push(format!("{prefix}: {} -> {}", show(a), show(b)));
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(old), Some(new), &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn config_diff_names_changed_keys() {
        let a = json!({"preprocess": {"marker_cutoff_hz": 6.0, "max_gap_s": 0.1}});
        let b = json!({"preprocess": {"marker_cutoff_hz": 8.0, "max_gap_s": 0.1}});
        assert_eq!(config_diff(&a, &b), vec!["preprocess.marker_cutoff_hz: 6.0 -> 8.0".to_string()]);
        assert!(config_diff(&a, &a).is_empty());
    }

    #[test]
    fn fingerprint_depends_on_every_part() {
        let mut inputs = BTreeMap::new();
        inputs.insert("a".to_string(), FileRecord { hash: "h1".into(), size: 1, mtime_ns: 1 });
        let c = json!({"k": 1});
        let f0 = fingerprint(1, &c, &inputs);
        assert_ne!(f0, fingerprint(2, &c, &inputs));
        assert_ne!(f0, fingerprint(1, &json!({"k": 2}), &inputs));
        let mut i2 = inputs.clone();
        i2.get_mut("a").unwrap().hash = "h2".into();
        assert_ne!(f0, fingerprint(1, &c, &i2));
        // mtime alone does not change the fingerprint (content identity only)
        let mut i3 = inputs.clone();
        i3.get_mut("a").unwrap().mtime_ns = 99;
        assert_eq!(f0, fingerprint(1, &c, &i3));
    }
}
