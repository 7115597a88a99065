//! Named simulation conditions ("scenarios") of the controller search: each is a set of
//! overrides over `[simulate.plant]` and `[optimize]` plus the source of the joint-torque limits,
//! chosen per optimize run by `[optimize] scenarios = [...]` and reported by name
//! (derived/<s>/optimize/<scenario>/).
//!
//! Two are built in (a `[optimize.scenario.<name>]` section of the same name is laid over the
//! built-in, key by key; any other name needs its own section):
//!
//! * `paper`: the conditions of the paper's Fig. 5 (section IV: its simulation "did not consider
//!   the driving resistance and the speed limitation"): no slope, no rolling resistance, no target
//!   speed, the 1:1 clutch of its constraints (1)-(2), the wheel at rest at the start, a 1.0 s
//!   horizon, the paper's GA setting (population 30; a cap of 200 generations with the stop rule,
//!   since at the paper's 100 the search is still falling) and its fixed ±25 / ±20 / ±10 N·m
//!   limits, the levers starting at −0.5 rad (29° backward in the paper's sign, inside its
//!   −5°…55°). One completed push/recovery cycle is required in
//!   the horizon (`min_cycles = 1`: the paper's 0.6 s motion completes one cycle in its 1.0 s;
//!   2 would cap the mean cycle at 0.5 s, since the start counts as an onset and two cycles need
//!   the third onset by the end of the horizon), and a periodicity term asks the posture at the
//!   second push onset to repeat the first's, which is what the cycle count stood in for (a motion
//!   that keeps cycling after the horizon). The search starts both from the hand-tuned set and
//!   uniformly at random in the gene bounds.
//! * `measured`: the experiment's conditions (the paper's section II.A): the 6° slope of the
//!   simulator's wheel resistance with rolling resistance, the chair rolling at the 2 rad/s target
//!   speed shown to the subjects at the start, and the mean wheel speed over the horizon held to
//!   it by a penalty (`target_wheel_rate_rad_s`, `wheel_rate_weight`); a 2.0 s horizon (more than
//!   two measured 0.9 s cycles) and the torque limits from the subject's own measured envelopes
//!   (`limits = "envelopes"`: the data flow the project exists for); the chair's gear ratio is the
//!   one of `[simulate.plant]` (the subject's chair). Two completed cycles are required; inside
//!   2.0 s that caps the mean cycle at 1.0 s, above the measured 0.9 s. Searched from the
//!   hand-tuned set.
//!
//! Units as in the sections the keys belong to (SI; `slope_deg` in degrees as its name says).

use super::config::OptimizeConfig;
use crate::kinetics::envelopes::LimitSource;
use crate::settings::SettingError;
use serde::{Deserialize, Serialize};

/// A `[optimize.scenario.<name>]` section: overrides of `[simulate.plant]` (`plant`), the
/// torque-limit source (`limits`, else `[envelopes] limits`) and any keys of `[optimize]` (the
/// rest of the section, laid over `[optimize]` table by table: `horizon_s = 2.0`,
/// `objective = { min_cycles = 2 }`, `ga = { generations = 200 }`, ...).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ScenarioConfig {
    /// One line for the reports.
    #[serde(default)]
    pub description: Option<String>,
    /// Keys of `[simulate.plant]` (the plant parameters) for this scenario.
    #[serde(default)]
    pub plant: toml::Table,
    /// Where the joint-torque limits come from (default: `[envelopes] limits`).
    #[serde(default)]
    pub limits: Option<LimitSource>,
    /// Keys of `[optimize]` for this scenario.
    #[serde(flatten)]
    pub optimize: toml::Table,
}

/// A scenario resolved against the config: the `[optimize]` settings it runs with, its plant
/// overrides (over `[simulate.plant]`) and limit source.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub plant: toml::Table,
    pub limits: LimitSource,
    /// `[optimize]` with the scenario's keys laid over it (its `scenarios`/`scenario` emptied).
    pub optimize: OptimizeConfig,
}

/// Names of the built-in scenarios.
pub const BUILTIN: [&str; 2] = ["paper", "measured"];

fn table(text: &str) -> toml::Table {
    // The built-in texts below are constants of this file, parsed by its tests.
    text.parse::<toml::Table>().unwrap_or_default()
}

/// The built-in scenario `name` (see the module docs), None for another name.
pub fn builtin(name: &str) -> Option<ScenarioConfig> {
    let (description, plant, limits, optimize) = match name {
        "paper" => (
            "the paper's Fig. 5 conditions: no driving resistance or speed limit, 1.0 s horizon, GA of 30, \
             fixed ±25/±20/±10 N·m limits",
            "slope_deg = 0.0\nrolling_coeff = 0.0\ngear_ratio = 1.0",
            LimitSource::Fixed,
            PAPER,
        ),
        "measured" => (
            "the experiment's conditions: 6° slope, 2 rad/s target wheel speed, 2.0 s horizon, the subject's \
             measured torque envelopes as limits",
            "slope_deg = 6.0",
            LimitSource::Envelopes,
            MEASURED,
        ),
        _ => return None,
    };
    Some(ScenarioConfig {
        description: Some(description.into()),
        plant: table(plant),
        limits: Some(limits),
        optimize: table(optimize),
    })
}

const PAPER: &str = r#"
horizon_s = 1.0
start_lever_rad = -0.5
start_wheel_rate_rad_s = 0.0
init = ["hand_tuned", "random"]
[objective]
min_cycles = 1
periodicity_weight = 20.0
speed_weight = 0.0
wheel_rate_weight = 0.0
target_wheel_rate_rad_s = 0.0
[ga]
population = 30
generations = 200
stop_window = 20
stop_rel_improvement = 0.005
"#;

const MEASURED: &str = r#"
horizon_s = 2.0
start_wheel_rate_rad_s = 2.0
init = ["hand_tuned"]
[objective]
min_cycles = 2
target_wheel_rate_rad_s = 2.0
wheel_rate_weight = 200.0
[ga]
generations = 150
stop_window = 20
stop_rel_improvement = 0.005
"#;

/// `over` laid onto `base`: tables merged key by key (recursively), any other value replaced.
pub fn overlay(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => overlay(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl OptimizeConfig {
    /// The scenario `name` resolved against this `[optimize]` section and the default limit
    /// source `limits` (`[envelopes] limits`): the built-in (if any) with the section of that name
    /// over it. Errors (keyed `optimize.scenario.<name>`) for an unknown name or keys that do not
    /// fit `[optimize]`.
    pub fn scenario(&self, name: &str, limits: LimitSource) -> Result<Scenario, SettingError> {
        let key = format!("optimize.scenario.{name}");
        let user = self.scenario.get(name);
        let mut sc = match (builtin(name), user) {
            (None, None) => {
                return Err(SettingError::new(
                    &key,
                    format!(
                        "no such scenario: built in are {}; define others as [optimize.scenario.<name>] sections",
                        BUILTIN.join(", ")
                    ),
                ));
            }
            (Some(b), _) => b,
            (None, Some(_)) => ScenarioConfig::default(),
        };
        if let Some(u) = user {
            if u.description.is_some() {
                sc.description = u.description.clone();
            }
            overlay(&mut sc.plant, &u.plant);
            if u.limits.is_some() {
                sc.limits = u.limits;
            }
            overlay(&mut sc.optimize, &u.optimize);
        }
        for k in ["scenario", "scenarios"] {
            if sc.optimize.contains_key(k) {
                return Err(SettingError::new(&key, format!("`{k}` cannot be set inside a scenario")));
            }
        }
        let mut base = self.clone();
        base.scenario.clear();
        base.scenarios.clear();
        let mut t = toml::Table::try_from(&base).map_err(|e| SettingError::new(&key, e.to_string()))?;
        overlay(&mut t, &sc.optimize);
        let optimize: OptimizeConfig =
            t.try_into().map_err(|e: toml::de::Error| SettingError::new(&key, e.message()))?;
        optimize.validate().map_err(|e| SettingError::new(format!("{key} ({})", e.key), e.message))?;
        Ok(Scenario {
            name: name.to_string(),
            description: sc.description.unwrap_or_else(|| format!("scenario {name}")),
            plant: sc.plant,
            limits: sc.limits.unwrap_or(limits),
            optimize,
        })
    }

    /// Every scenario of `scenarios`, resolved ([`OptimizeConfig::scenario`]), in order. Errors
    /// for an empty list, a name listed twice or one that does not resolve.
    pub fn scenario_list(&self, limits: LimitSource) -> Result<Vec<Scenario>, SettingError> {
        if self.scenarios.is_empty() {
            return Err(SettingError::new("optimize.scenarios", "must name at least one scenario"));
        }
        let mut out: Vec<Scenario> = Vec::with_capacity(self.scenarios.len());
        for n in &self.scenarios {
            if out.iter().any(|s| &s.name == n) {
                return Err(SettingError::new("optimize.scenarios", format!("'{n}' is listed twice")));
            }
            if n.is_empty() || !n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(SettingError::new(
                    "optimize.scenarios",
                    format!("'{n}': a scenario name is a folder name (letters, digits, '_', '-')"),
                ));
            }
            out.push(self.scenario(n, limits)?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_resolve_to_their_documented_conditions() {
        let cfg = OptimizeConfig::default();
        let p = cfg.scenario("paper", LimitSource::Envelopes).unwrap();
        assert_eq!(p.plant.get("slope_deg").and_then(|v| v.as_float()), Some(0.0));
        assert_eq!(p.plant.get("rolling_coeff").and_then(|v| v.as_float()), Some(0.0));
        assert_eq!(p.limits, LimitSource::Fixed);
        assert_eq!(p.optimize.horizon_s, 1.0);
        assert_eq!(p.optimize.objective.min_cycles, 1);
        assert_eq!(p.optimize.ga.population, 30);
        assert_eq!(p.optimize.init.len(), 2);
        let m = cfg.scenario("measured", LimitSource::Fixed).unwrap();
        assert_eq!(m.limits, LimitSource::Envelopes);
        assert_eq!(m.optimize.objective.target_wheel_rate_rad_s, 2.0);
        assert_eq!(m.optimize.start_wheel_rate_rad_s, 2.0);
        assert!(m.optimize.horizon_s >= 2.0 * 0.9, "two measured cycles fit");
    }

    #[test]
    fn sections_lay_over_builtins_and_define_new_scenarios() {
        let text = r#"
            scenarios = ["paper", "steep"]
            [ga]
            tournament = 3
            [scenario.paper]
            ga = { population = 12 }
            plant = { dt_s = 0.0005 }
            [scenario.steep]
            description = "an 8 degree ramp"
            plant = { slope_deg = 8.0 }
            horizon_s = 1.5
        "#;
        let cfg: OptimizeConfig = toml::from_str(text).unwrap();
        let l = cfg.scenario_list(LimitSource::Fixed).unwrap();
        assert_eq!(l[0].optimize.ga.population, 12);
        assert_eq!(l[0].optimize.ga.tournament, 3, "[optimize.ga] stays under the override");
        assert_eq!(l[0].optimize.ga.generations, 200, "the built-in's cap over [optimize.ga]");
        assert_eq!(l[0].plant.get("slope_deg").and_then(|v| v.as_float()), Some(0.0), "built-in kept");
        assert!(l[0].plant.contains_key("dt_s"));
        assert_eq!(l[1].description, "an 8 degree ramp");
        assert_eq!(l[1].optimize.horizon_s, 1.5);
        assert_eq!(l[1].limits, LimitSource::Fixed);
        let bad: OptimizeConfig = toml::from_str("scenarios = [\"nope\"]").unwrap();
        let e = bad.scenario_list(LimitSource::Fixed).unwrap_err();
        assert_eq!(e.key, "optimize.scenario.nope");
        let typo: OptimizeConfig = toml::from_str("[scenario.paper]\nhorizon = 2.0").unwrap();
        let e = typo.scenario("paper", LimitSource::Fixed).unwrap_err();
        assert!(e.message.contains("horizon"), "{e}");
        let twice: OptimizeConfig = toml::from_str("scenarios = [\"paper\", \"paper\"]").unwrap();
        assert!(twice.scenario_list(LimitSource::Fixed).is_err());
    }

    /// The sign reading of docs/lever-sign.md, checked on the geometry: in the paper's seating
    /// (the paper's mean subject, 1.71 m, its 0.375 m lever; the chair of src/sim/chair.rs) both
    /// hands reach the handles across the paper's range read as positive = backward
    /// (propel θ from −55° to +5°), and cannot at 55° forward.
    #[test]
    fn the_papers_range_is_reachable_only_read_as_backward() {
        use crate::paper::propel_lever_rad;
        use crate::sim::plant::Plant;
        let (model, params) = crate::sim::chair::sample_seating(1.710, 57.6, 0.375).unwrap();
        let mut plant = Plant::new(&model, params).unwrap();
        let guess = crate::sim::run::posture_guess(&model);
        for paper_deg in [-5.0, 10.0, 25.0, 40.0, 55.0] {
            let th = propel_lever_rad(paper_deg);
            assert!(plant.initial_state([th; 2], &guess).is_ok(), "paper {paper_deg}° (propel θ = {th:.2} rad)");
        }
        let forward = plant.initial_state([55f64.to_radians(); 2], &guess);
        assert!(matches!(forward, Err(crate::sim::SimError::Unreachable { .. })), "{forward:?}");
    }
}
