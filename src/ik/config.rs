//! The `[ik]` section of pipeline.toml: the solver's settings ([`IkOptions`]), marker weights and
//! labels, and the frame the markers are fitted in.

use super::IkOptions;
use crate::settings::SettingError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The `[ik]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    /// LM iterations per frame from the previous frame's solution (default 50).
    pub max_iterations: usize,
    /// LM iterations per starting posture on the first frame and after flagged frames (default 200).
    pub first_frame_iterations: usize,
    /// Convergence: largest joint step below this, rad (default 1e-8).
    pub tolerance_rad: f64,
    /// An arm needs at least this many present markers in a frame, else the frame is flagged
    /// and its angles are NaN (default 3).
    pub min_markers_per_arm: usize,
    /// Keep the angles within the model's joint limits (default true).
    pub respect_limits: bool,
    /// Per-marker weights overriding the marker file's, by model marker name (dimensionless,
    /// >= 0; 0 drops a marker). Default: none.
    pub marker_weights: BTreeMap<String, f64>,
    /// Recording label for a model marker when they differ (model name -> label). Default: none.
    pub marker_labels: BTreeMap<String, String>,
    /// Frame the markers are fitted in: "lab" (default: the model's thorax is where the static
    /// trial put it) or "thorax" (every frame re-expressed in the ISB thorax frame built from
    /// `thorax_markers`, for subjects whose trunk moves through the lab; the model's thorax must
    /// then sit at the origin with identity orientation).
    pub frame: IkFrame,
    /// IJ, PX, C7, T8 labels for `frame = "thorax"` (default ["IJ", "PX", "C7", "T8"]).
    pub thorax_markers: [String; 4],
}

/// `[ik] frame`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum IkFrame {
    #[default]
    Lab,
    Thorax,
}

impl Default for IkConfig {
    fn default() -> Self {
        let o = IkOptions::default();
        IkConfig {
            max_iterations: o.max_iterations,
            first_frame_iterations: o.first_frame_iterations,
            tolerance_rad: o.tolerance_rad,
            min_markers_per_arm: o.min_markers_per_chain,
            respect_limits: o.respect_limits,
            marker_weights: BTreeMap::new(),
            marker_labels: BTreeMap::new(),
            frame: IkFrame::Lab,
            thorax_markers: super::thorax::ISB_THORAX_MARKERS.map(String::from),
        }
    }
}

impl IkConfig {
    /// Checks the section; the message names the key.
    pub fn validate(&self) -> Result<(), SettingError> {
        if self.max_iterations == 0 || self.max_iterations > 10_000 {
            return Err(SettingError::new(
                "ik.max_iterations",
                format!("{} must be within 1..10000", self.max_iterations),
            ));
        }
        if self.first_frame_iterations == 0 || self.first_frame_iterations > 100_000 {
            return Err(SettingError::new(
                "ik.first_frame_iterations",
                format!("{} must be within 1..100000", self.first_frame_iterations),
            ));
        }
        if !(self.tolerance_rad > 0.0 && self.tolerance_rad < 1.0) {
            return Err(SettingError::new(
                "ik.tolerance_rad",
                format!("{} must be within 0..1 (exclusive)", self.tolerance_rad),
            ));
        }
        if self.min_markers_per_arm == 0 {
            return Err(SettingError::new("ik.min_markers_per_arm", "must be >= 1"));
        }
        for (k, w) in &self.marker_weights {
            if !(w.is_finite() && *w >= 0.0) {
                return Err(SettingError::new(
                    format!("ik.marker_weights.{k}"),
                    format!("{w} must be finite and >= 0"),
                ));
            }
        }
        Ok(())
    }

    pub fn options(&self) -> IkOptions {
        IkOptions {
            max_iterations: self.max_iterations,
            first_frame_iterations: self.first_frame_iterations,
            tolerance_rad: self.tolerance_rad,
            min_markers_per_chain: self.min_markers_per_arm,
            respect_limits: self.respect_limits,
        }
    }
}
