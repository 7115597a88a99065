//! Crash-safe file output: everything is written to a temporary file in the target's
//! folder and renamed over the target only when complete, so a crash or kill never
//! leaves a partial file under a final name.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Marker in the names of temporary files (`.<name>.tmp-<pid>`); `sweep_temporaries`
/// removes leftovers of killed runs.
pub const TMP_TAG: &str = ".tmp-";

/// Temporary path beside `target`.
pub fn temp_path(target: &Path) -> PathBuf {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    target.with_file_name(format!(".{name}{TMP_TAG}{}", std::process::id()))
}

/// Moves a finished temporary file into place (and syncs it to disk first).
pub fn commit(tmp: &Path, target: &Path) -> std::io::Result<()> {
    if let Ok(f) = std::fs::File::open(tmp) {
        f.sync_all().ok();
    }
    std::fs::rename(tmp, target)
}

/// Writes `bytes` to `target` atomically.
pub fn write_bytes(target: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = target.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = temp_path(target);
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = res {
        std::fs::remove_file(&tmp).ok();
        return Err(e);
    }
    std::fs::rename(&tmp, target)
}

/// Writes `target` atomically through a callback that receives the temporary path.
pub fn write_with<E>(target: &Path, f: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), AtomicError<E>> {
    if let Some(dir) = target.parent() {
        std::fs::create_dir_all(dir).map_err(AtomicError::Io)?;
    }
    let tmp = temp_path(target);
    match f(&tmp) {
        Ok(()) => commit(&tmp, target).map_err(AtomicError::Io),
        Err(e) => {
            std::fs::remove_file(&tmp).ok();
            Err(AtomicError::Inner(e))
        }
    }
}

#[derive(Debug)]
pub enum AtomicError<E> {
    Io(std::io::Error),
    Inner(E),
}

impl<E: std::fmt::Display> std::fmt::Display for AtomicError<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AtomicError::Io(e) => write!(f, "{e}"),
            AtomicError::Inner(e) => write!(f, "{e}"),
        }
    }
}

/// Removes temporary files left by killed runs under `dir` (recursively).
pub fn sweep_temporaries(dir: &Path) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    for e in rd.flatten() {
        let p = e.path();
        let tagged = e.file_name().to_string_lossy().contains(TMP_TAG);
        if p.is_dir() && tagged {
            // A scratch folder of a killed run (e.g. the report stage's figure drafts).
            std::fs::remove_dir_all(&p).ok();
        } else if p.is_dir() {
            sweep_temporaries(&p);
        } else if tagged {
            std::fs::remove_file(&p).ok();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tagged files and tagged scratch folders (with whatever they hold) go; everything else stays.
    #[test]
    fn sweep_removes_tagged_files_and_folders_only() {
        let d = std::env::temp_dir().join(format!("propel-sweep-{}", std::process::id()));
        let sub = d.join("figures");
        std::fs::create_dir_all(&sub).unwrap();
        let keep = sub.join("lever.svg");
        std::fs::write(&keep, b"x").unwrap();
        let tmp_file = temp_path(&sub.join("lever.png"));
        std::fs::write(&tmp_file, b"x").unwrap();
        let tmp_dir = temp_path(&sub.join("lever.figdraft"));
        std::fs::create_dir_all(&tmp_dir).unwrap();
        std::fs::write(tmp_dir.join("lever.svg"), b"draft").unwrap();
        sweep_temporaries(&d);
        assert!(keep.is_file());
        assert!(!tmp_file.exists() && !tmp_dir.exists());
        std::fs::remove_dir_all(&d).ok();
    }
}
