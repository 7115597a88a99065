//! The `[optimize]` section of pipeline.toml: the algorithms, the seed, the horizon, the start,
//! and the tables of each part (`[optimize.ga]`, `[optimize.cmaes]`, `[optimize.objective]`,
//! `[optimize.genes]`).

use super::Algorithm;
use super::cmaes::CmaesConfig;
use super::ga::GaConfig;
use super::genome::GeneConfig;
use super::problem::ObjectiveConfig;
use crate::settings::SettingError;
use serde::{Deserialize, Serialize};

/// Where the search starts.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Around the hand-tuned posture controller.
    #[default]
    HandTuned,
    /// Uniformly in the gene bounds.
    Random,
}

/// The `[optimize]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizeConfig {
    /// Algorithms to run, in order (default ["ga"]); the best result of all is kept.
    pub algorithms: Vec<Algorithm>,
    /// Seed of every random draw (default 1), recorded in the outputs.
    pub seed: u64,
    /// Simulated time per evaluation, s (default 1.0, the paper's).
    pub horizon_s: f64,
    /// Length of the replay of the best parameters, s (default 3.0).
    pub replay_s: f64,
    /// Start lever angle (both sides, at rest), rad (default −0.28).
    pub start_lever_rad: f64,
    pub init: Init,
    /// SD of the initial population around the start point, unit-cube units (default 0.05).
    pub init_spread: f64,
    pub ga: GaConfig,
    pub cmaes: CmaesConfig,
    pub objective: ObjectiveConfig,
    pub genes: GeneConfig,
}

impl Default for OptimizeConfig {
    fn default() -> Self {
        OptimizeConfig {
            algorithms: vec![Algorithm::Ga],
            seed: 1,
            horizon_s: 1.0,
            replay_s: 3.0,
            start_lever_rad: -0.28,
            init: Init::HandTuned,
            init_spread: 0.05,
            ga: GaConfig::default(),
            cmaes: CmaesConfig::default(),
            objective: ObjectiveConfig::default(),
            genes: GeneConfig::default(),
        }
    }
}

impl OptimizeConfig {
    /// Checks the section and its tables; the error names the key (`optimize.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        if self.algorithms.is_empty() {
            return Err(SettingError::new("optimize.algorithms", "must name at least one of \"ga\", \"cmaes\""));
        }
        for (k, v, hi) in [("horizon_s", self.horizon_s, 600.0), ("replay_s", self.replay_s, 3600.0)] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(SettingError::new(format!("optimize.{k}"), format!("{v} must be within 0..{hi} s")));
            }
        }
        if !(self.start_lever_rad.is_finite() && self.start_lever_rad.abs() < 1.5) {
            return Err(SettingError::new(
                "optimize.start_lever_rad",
                format!("{} must be within ±1.5 rad", self.start_lever_rad),
            ));
        }
        if !(self.init_spread.is_finite() && (0.0..=1.0).contains(&self.init_spread)) {
            return Err(SettingError::new("optimize.init_spread", format!("{} must be within 0..1", self.init_spread)));
        }
        self.ga.validate()?;
        self.cmaes.validate()?;
        self.objective.validate()?;
        self.genes.validate()
    }
}
