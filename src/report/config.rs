//! `[report]`: how the reports are drawn and what they include.

use crate::settings::SettingError;
use serde::{Deserialize, Serialize};

/// The `[report]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ReportConfig {
    /// PNG pixels per SVG pixel (1 SVG px = 0.25 mm at print size): 3 ≈ 300 dpi. 1..=8.
    pub png_scale: u32,
    /// Points of the time-normalised cycle curves over 0–100 %. 11..=1001.
    pub curve_points: usize,
    /// Half-width of the bands and whiskers, in standard deviations (> 0).
    pub band_sd: f64,
    /// Frames per second of derived/<s>/playback.mcap (0 = no playback file). 0..=240.
    pub playback_hz: f64,
    /// Write the OpenSim .mot/.sto exports.
    pub opensim_exports: bool,
}

impl Default for ReportConfig {
    fn default() -> Self {
        ReportConfig { png_scale: 3, curve_points: 101, band_sd: 1.0, playback_hz: 25.0, opensim_exports: true }
    }
}

impl ReportConfig {
    /// Checks the section; the error names the key (`report.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        if !(1..=8).contains(&self.png_scale) {
            return Err(SettingError::new("report.png_scale", format!("{} must be 1..=8", self.png_scale)));
        }
        if !(11..=1001).contains(&self.curve_points) {
            return Err(SettingError::new("report.curve_points", format!("{} must be 11..=1001", self.curve_points)));
        }
        if !(self.band_sd.is_finite() && self.band_sd > 0.0) {
            return Err(SettingError::new("report.band_sd", format!("{} must be > 0", self.band_sd)));
        }
        if !(0.0..=240.0).contains(&self.playback_hz) {
            return Err(SettingError::new(
                "report.playback_hz",
                format!("{} must be 0..=240 (0 = no playback file)", self.playback_hz),
            ));
        }
        Ok(())
    }
}
