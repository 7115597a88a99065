//! The `[optimize]` section of pipeline.toml: the scenarios to run (`scenarios`, the
//! `[optimize.scenario.<name>]` sections: [`super::scenario`]), the algorithms, the seed, the
//! horizon, the start, and the tables of each part (`[optimize.ga]`, `[optimize.cmaes]`,
//! `[optimize.objective]`, `[optimize.genes]`).

use super::Algorithm;
use super::cmaes::CmaesConfig;
use super::ga::GaConfig;
use super::genome::GeneConfig;
use super::problem::ObjectiveConfig;
use super::scenario::ScenarioConfig;
use crate::settings::SettingError;
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;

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

impl Init {
    pub fn name(self) -> &'static str {
        match self {
            Init::HandTuned => "hand_tuned",
            Init::Random => "random",
        }
    }
}

/// `init = "random"` or `init = ["hand_tuned", "random"]`.
pub(super) fn one_or_many<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Init>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(Init),
        Many(Vec<Init>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(i) => vec![i],
        OneOrMany::Many(v) => v,
    })
}

/// The `[optimize]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizeConfig {
    /// Scenarios to run, in order (default ["paper", "measured"]); each writes
    /// derived/<s>/optimize/<name>/ ([`super::scenario`]).
    pub scenarios: Vec<String>,
    /// `[optimize.scenario.<name>]` sections (over the built-ins of the same name).
    pub scenario: BTreeMap<String, ScenarioConfig>,
    /// Algorithms to run, in order (default ["ga"]); the best result of all is kept.
    pub algorithms: Vec<Algorithm>,
    /// Seed of every random draw (default 1), recorded in the outputs.
    pub seed: u64,
    /// Simulated time per evaluation, s (default 1.0, the paper's).
    pub horizon_s: f64,
    /// Length of the replay of the best parameters, s (default 3.0).
    pub replay_s: f64,
    /// Start lever angle (both sides, at rest), rad (default −0.28; propel's convention,
    /// positive = handle forward).
    pub start_lever_rad: f64,
    /// Wheel rate at the start, rad/s (default 0: the chair at rest; the `measured` scenario
    /// starts at the experiment's 2 rad/s).
    pub start_wheel_rate_rad_s: f64,
    /// Start points of the search, each run as its own search per algorithm and reported:
    /// `"hand_tuned"`, `"random"` or a list of both (default ["hand_tuned"]).
    #[serde(deserialize_with = "one_or_many")]
    pub init: Vec<Init>,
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
            scenarios: vec!["paper".into(), "measured".into()],
            scenario: BTreeMap::new(),
            algorithms: vec![Algorithm::Ga],
            seed: 1,
            horizon_s: 1.0,
            replay_s: 3.0,
            start_lever_rad: -0.28,
            start_wheel_rate_rad_s: 0.0,
            init: vec![Init::HandTuned],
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
        if !(self.start_wheel_rate_rad_s.is_finite() && (0.0..=20.0).contains(&self.start_wheel_rate_rad_s)) {
            return Err(SettingError::new(
                "optimize.start_wheel_rate_rad_s",
                format!("{} must be within 0..20 rad/s", self.start_wheel_rate_rad_s),
            ));
        }
        if self.init.is_empty() {
            return Err(SettingError::new("optimize.init", "must name at least one of \"hand_tuned\", \"random\""));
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
