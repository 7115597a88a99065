//! The simulated motion against the measured one: per-cycle measures of each ([`metrics`]), their
//! comparison rows, and the tables and Markdown of one subject and of the group ([`tables`]).
//!
//! Simulated cycles are detected with the same rule as measured lever trials
//! ([`crate::cycles::lever::lever_cycles`] with `[cycles.lever]`) on the lever angle of the
//! trial's force side (default right) and the tangential handle force `clutch_torque / L` (N):
//! the clutch torque is ≥ 0 and non-zero only while the lever drives the wheel, the same sign as
//! the measured sensor +y force during a push. Cycles without an end, starting at the first
//! sample, or whose push starts before `skip_initial_s` (the start-up from the start posture)
//! are dropped. The push onset is the lever's rearmost point (as for the measured trials), not
//! the controller's phase switch: the hand-tuned controller enters its push phase at −0.17 rad
//! while the lever still swings back, about 5 samples (0.05 s) earlier; its recovery switch
//! coincides with the rule's recovery onset to about 1 sample (see the tests).
//!
//! Per cycle (push onset to the next push onset): cycle time (s), push % (push onset to recovery
//! onset, of the cycle time), the lever angle's min and max over the samples in the cycle (rad),
//! the time-normalised lever angle on `curve_points` points (0..100 %, both ends included, as the
//! cycles stage's curves), and per joint the angle min/max (rad) and, for the simulation, the
//! torque min/max (N·m). Each metric is then mean ± SD (sample SD) over the cycles.
//!
//! Comparison rows (`validation` table: `metric, unit, measured, measured_sd, simulated,
//! simulated_sd, difference, within`; difference = simulated − measured):
//! `cycles_found`, `cycle_time_s`, `push_percent`, `lever_angle_min/max/range`; the shape rows
//! `lever_shape_rmse_rad` (RMSE between the mean curves), `lever_shape_rmse_centred_rad` (the
//! same after removing each curve's mean over the cycle) and `lever_shape_correlation` (Pearson
//! r; it removes the means by definition, so centred and raw r are the same number): their value
//! is in `difference`, `measured`/`simulated` are NaN. The averages over 0..100 % are
//! trapezoidal integrals over `percent` (each cycle point weighted by the span it covers).
//! Per joint: `q_min.<j>`, `q_max.<j>`, `q_range.<j>` (rad; mean over cycles of the per-cycle
//! min, max, max − min), `tau_min.<j>`, `tau_max.<j>`, `tau_range.<j>` (N·m; measured = the
//! envelope's mean ± SD, its range = mean max − mean min). `within` (tau rows): `yes` when the
//! simulated mean minimum ≥ envelope mean minimum − k·SD (tau_min), the simulated mean maximum ≤
//! envelope mean maximum + k·SD (tau_max), both (tau_range); k = `envelope_sd_factor`, a NaN SD
//! counts as 0; empty when a value is missing.

pub mod metrics;
pub mod tables;

pub use metrics::{
    EnvelopeStat, LEVER_LENGTH_META, Motion, Row, ShapeMetrics, Signal, SimCycles, Window, comparison_rows,
    envelope_stats, lever_length, lever_windows, mean_curve, measure, percent_grid, prefixed, shape_metrics,
    simulated_motion, windows_from_table,
};
pub use tables::{
    curves_from_table, curves_table, group_validation_markdown, group_validation_table, validation_markdown,
    validation_table,
};

use crate::settings::SettingError;
use serde::{Deserialize, Serialize};

/// What can go wrong comparing the motions.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    #[error("no scalar channel {0}")]
    NoChannel(String),
    #[error("no column {0}")]
    NoColumn(&'static str),
    #[error("lever length {0} m must be > 0")]
    LeverLength(f64),
    #[error("metadata {LEVER_LENGTH_META} = {0:?} is not a lever length in 0..2 m")]
    LeverLengthMeta(String),
    #[error(transparent)]
    Table(#[from] crate::tables::TableError),
}

/// The `[validate]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ValidateConfig {
    /// Simulated cycles whose push starts earlier than this after the first sample are the
    /// start-up and dropped, s (default 0.5).
    pub skip_initial_s: f64,
    /// Points per time-normalised cycle, both ends included (default: `cycles.curve_points`,
    /// 101; 2..1001).
    pub curve_points: Option<usize>,
    /// SDs of the measured envelope allowed on each side for `within` (default 1; 0..10).
    pub envelope_sd_factor: f64,
    /// The optimize scenario whose best motion is compared with the measured one (default
    /// "measured": the experiment's conditions; one of `[optimize] scenarios`).
    pub scenario: String,
}

impl Default for ValidateConfig {
    fn default() -> Self {
        ValidateConfig { skip_initial_s: 0.5, curve_points: None, envelope_sd_factor: 1.0, scenario: "measured".into() }
    }
}

impl ValidateConfig {
    /// Checks the section; the message names the key (`validate.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let s = self.skip_initial_s;
        if !(s.is_finite() && (0.0..=3600.0).contains(&s)) {
            return Err(SettingError::new("validate.skip_initial_s", format!("{s} must be within 0..3600 (s)")));
        }
        if let Some(n) = self.curve_points
            && !(2..=1001).contains(&n)
        {
            return Err(SettingError::new("validate.curve_points", format!("{n} must be within 2..1001")));
        }
        let k = self.envelope_sd_factor;
        if !(k.is_finite() && (0.0..=10.0).contains(&k)) {
            return Err(SettingError::new("validate.envelope_sd_factor", format!("{k} must be within 0..10")));
        }
        Ok(())
    }

    /// The curve points in use: `curve_points`, else the cycles stage's.
    pub fn points(&self, cycles_points: usize) -> usize {
        self.curve_points.unwrap_or(cycles_points)
    }
}

/// A simulated motion for the tests here and the validate stage's.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::LEVER_LENGTH_META;
    use crate::series::TimeSeries;
    use crate::sim::chair::sample_seating;
    use crate::sim::controller::Controller;
    use crate::sim::plant::Plant;
    use crate::sim::run::{hand_tuned, simulate};

    /// The hand-tuned controller on the sample seating (lever length `len` m) for `secs` s, at
    /// 100 Hz, with the lever length in the metadata as the optimize stage writes it. On the
    /// position-only grip without passive joint limits (the plant these tests were written on):
    /// with the default rotational grip and limits the hand-tuned gait quickens (cycle 0.23 s,
    /// recoveries of 0.07 s, below [`crate::cycles::lever::LeverRule`]'s 0.1 s minimum, so the
    /// rule merges the pushes).
    pub(crate) fn hand_tuned_motion(height: f64, mass: f64, len: f64, secs: f64) -> TimeSeries {
        let (model, params) = sample_seating(height, mass, len).unwrap();
        let params = crate::sim::plant::PlantParams {
            grip_rot_stiffness_nm_per_rad: 0.0,
            joint_limit_stiffness_nm_per_rad: 0.0,
            ..params
        };
        let mut plant = Plant::new(&model, params).unwrap();
        let (cp, mut state) = hand_tuned(&mut plant, &model).unwrap();
        let mut ctrl = Controller::new(&model, cp).unwrap();
        let r = simulate(&mut plant, &mut ctrl, &mut state, secs, 10).unwrap();
        let mut ts = r.trajectory;
        ts.meta.insert(LEVER_LENGTH_META.into(), format!("{len:?}"));
        ts
    }
}
