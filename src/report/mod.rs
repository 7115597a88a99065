//! Reports (issue 7): figure style and writers ([`plot`] lines, [`range`] categorical ranges),
//! pages ([`page`]), playback files ([`playback`]) and OpenSim exports ([`export`]). The stages
//! that use them: [`crate::stages::report`] (per subject) and [`crate::stages::group_report`].

pub mod export;
pub mod page;
pub mod playback;
pub mod plot;
pub mod range;

use std::path::{Path, PathBuf};

/// Draws a figure through `draw` (which writes `<stem>.svg` / `.png` for the stem it is given)
/// into a scratch folder whose name carries the temporary tag (a killed run's leftovers are swept,
/// [`crate::atomic::sweep_temporaries`]), and returns each file's final path beside `stem` with its
/// bytes, for the caller to commit atomically. The scratch folder is removed.
pub fn draft_figure(
    stem: &Path,
    draw: impl FnOnce(&Path) -> Result<Vec<PathBuf>, String>,
) -> Result<Vec<(PathBuf, Vec<u8>)>, String> {
    let tmp_dir = crate::atomic::temp_path(&stem.with_extension("figdraft"));
    let name = stem.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    let result = draw(&tmp_dir.join(&name)).and_then(|written| {
        written
            .iter()
            .map(|w| {
                let ext = w.extension().map(|e| e.to_os_string()).unwrap_or_default();
                std::fs::read(w).map(|b| (stem.with_extension(ext), b)).map_err(|e| format!("{}: {e}", w.display()))
            })
            .collect()
    });
    std::fs::remove_dir_all(&tmp_dir).ok();
    result
}
