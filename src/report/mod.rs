//! Reports: figure style and writers ([`plot`] lines, [`range`] categorical ranges), pages
//! ([`page`]), playback files ([`playback`]), OpenSim exports ([`export`]) and the `[report]`
//! options ([`config`]). The stages that use them: `stages::report` (per subject) and
//! `stages::group_report`.

pub mod config;
pub mod export;
pub mod heatmap;
pub mod lever_time;
pub mod page;
pub mod playback;
pub mod plot;
pub mod range;

pub use config::ReportConfig;

use std::path::{Path, PathBuf};

/// What can go wrong drawing a figure or writing a playback file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("the shipped font assets/fonts/DejaVuSans.ttf could not be loaded")]
    Font,
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A drawing backend's error on the figure file `path`.
    #[error("{}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
    /// A figure without data to draw (no series, or only reference lines); named by its title.
    #[error("{0}: no finite data to plot")]
    NoData(String),
    /// One series of a figure has no finite point: drawn, it would be a legend entry over
    /// nothing; named by the figure's title and the series' label.
    #[error("{figure}: series \"{series}\" has no finite data to plot")]
    EmptySeries { figure: String, series: String },
    #[error("{0}: no categories to plot")]
    NoCategories(String),
    #[error("{title}: a {w} × {h} px figure at {scale}× exceeds {max} px (too many categories?)")]
    TooLarge { title: String, w: u32, h: u32, scale: u32, max: u32 },
    #[error("playback rate must be > 0 Hz, got {0}")]
    PlaybackRate(f64),
    #[error("playback.mcap: {what}: {source}")]
    Mcap { what: String, source: mcap::McapError },
}

impl ReportError {
    fn draw(path: &Path, e: impl std::fmt::Display) -> ReportError {
        ReportError::Draw { path: path.to_path_buf(), message: e.to_string() }
    }
}

/// Draws a figure through `draw` (which writes `<stem>.svg` / `.png` for the stem it is given)
/// into a scratch folder whose name carries the temporary tag (a killed run's leftovers are swept,
/// [`crate::atomic::sweep_temporaries`]), and returns each file's final path beside `stem` with its
/// bytes, for the caller to commit atomically. The scratch folder is removed.
pub fn draft_figure(
    stem: &Path,
    draw: impl FnOnce(&Path) -> Result<Vec<PathBuf>, ReportError>,
) -> Result<Vec<(PathBuf, Vec<u8>)>, ReportError> {
    let tmp_dir = crate::atomic::temp_path(&stem.with_extension("figdraft"));
    let name = stem.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    let result = draw(&tmp_dir.join(&name)).and_then(|written| {
        written
            .iter()
            .map(|w| {
                let ext = w.extension().map(|e| e.to_os_string()).unwrap_or_default();
                std::fs::read(w)
                    .map(|b| (stem.with_extension(ext), b))
                    .map_err(|source| ReportError::Io { path: w.clone(), source })
            })
            .collect()
    });
    std::fs::remove_dir_all(&tmp_dir).ok();
    result
}
