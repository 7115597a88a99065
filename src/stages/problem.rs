//! The subject's simulation problem as the stages build it from pipeline.toml: the scenarios
//! ([`scenarios`]: `[optimize] scenarios` resolved, [`crate::optim::scenario`]), the subject's
//! chair ([`subject_plant`]: `[simulate.plant]` over the chair of [`crate::sim::chair`], used by
//! `pipeline simulate`, the optimize and tune stages and the report's playback; a scenario's
//! `plant` keys on top), the config the problem depends on ([`problem_config`], part of the
//! optimize and tune fingerprints), the joint-torque limits ([`torque_limits`]: the fixed ones,
//! or read from the declared envelopes summary) and the set-up ([`subject_setup`]: the model
//! stage's URDF in the subject's chair under one scenario).

use super::outputs::{envelopes, model};
use super::{Inputs, StageCtx, StageError};
use crate::config::{Config, Subject};
use crate::kinetics::envelopes::{LimitSource, TorqueLimit, torque_limits as limits_of};
use crate::model::Model;
use crate::optim::scenario::Scenario;
use crate::optim::setup::Setup;
use crate::sim::SimError;
use crate::sim::chair;
use crate::sim::plant::PlantParams;
use crate::tables::Table;
use serde_json::json;
use std::path::PathBuf;

/// The scenarios of `[optimize] scenarios`, resolved (the limit source defaults to
/// `[envelopes] limits`).
pub fn scenarios(cfg: &Config) -> Result<Vec<Scenario>, StageError> {
    Ok(cfg.optimize.scenario_list(cfg.envelopes.limits)?)
}

/// The scenario `name` of `[optimize] scenarios` (for the stages that use one: validate, tune),
/// or an error naming the setting `key` that asked for it.
pub fn scenario_named(cfg: &Config, name: &str, key: &str) -> Result<Scenario, StageError> {
    let all = scenarios(cfg)?;
    let names: Vec<String> = all.iter().map(|s| s.name.clone()).collect();
    all.into_iter().find(|s| s.name == name).ok_or_else(|| {
        crate::settings::SettingError::new(key, format!("'{name}' is not in [optimize] scenarios {names:?}")).into()
    })
}

/// The config the problem of `scenarios` depends on: each resolved scenario (its `[optimize]`,
/// plant keys and limit source), the torque-limit settings, `[simulate.plant]` and the subject's
/// mass and lever length.
pub fn problem_config(ctx: &StageCtx, scenarios: &[Scenario]) -> serde_json::Value {
    let e = &ctx.cfg.envelopes;
    let sc: Vec<serde_json::Value> = scenarios
        .iter()
        .map(|s| json!({"name": s.name, "optimize": s.optimize, "plant": s.plant, "limits": s.limits}))
        .collect();
    json!({
        "scenarios": sc,
        "limits": {"fixed_limits_nm": e.fixed_limits_nm, "envelope_sd_factor": e.envelope_sd_factor},
        "plant": ctx.cfg.simulate.plant,
        "subject": {"mass_kg": ctx.subject.mass_kg, "handle_distance_m": ctx.subject.handle_distance_m},
    })
}

/// The files the problems of `scenarios` read: the model, and the envelopes summary when the
/// limits of one come from it.
pub fn problem_inputs(ctx: &StageCtx, scenarios: &[Scenario]) -> Vec<PathBuf> {
    let mut inputs = vec![model::urdf(ctx)];
    if scenarios.iter().any(|s| s.limits == LimitSource::Envelopes) {
        inputs.push(envelopes::summary(ctx));
    }
    inputs
}

/// The subject's joint-torque limits (per joint of `joints`, with their source) from `source`:
/// fixed per joint group (`[envelopes] fixed_limits_nm`), or from the subject's envelopes summary
/// (a declared input then; an empty summary gives the fixed limits, marked as such).
pub fn torque_limits(
    ctx: &StageCtx,
    inputs: &Inputs,
    joints: &[&str],
    source: LimitSource,
) -> Result<Vec<TorqueLimit>, StageError> {
    let table = match source {
        LimitSource::Fixed => None,
        LimitSource::Envelopes => Some(Table::read_parquet(&inputs.path(envelopes::summary(ctx))?)?),
    };
    let cfg = crate::kinetics::EnvelopesConfig { limits: source, ..ctx.cfg.envelopes.clone() };
    Ok(limits_of(&cfg, joints, table.as_ref())?)
}

/// The subject's set-up under `scenario`: the model stage's URDF (ISB gravity) in the subject's
/// chair ([`subject_plant`]: `[simulate.plant]` and the scenario's plant keys applied), both
/// levers at the scenario's `start_lever_rad`, the wheel at its `start_wheel_rate_rad_s`, the
/// hand-tuned set under the scenario's torque limits. A model whose grips
/// cannot reach the handles where it stands (its thorax placed in another lab than this chair:
/// de Leva scaling without a static trial, a handrim lab, the thorax frame of a functional
/// calibration) is seated by the paper's rule ([`chair::seat_model`]) and the seating is
/// returned. Returns the set-up, the limits and the seating note.
pub fn subject_setup(
    ctx: &StageCtx,
    inputs: &Inputs,
    scenario: &Scenario,
) -> Result<(Setup, Vec<TorqueLimit>, Option<String>), StageError> {
    let model = crate::model::urdf::load_isb_model(&inputs.path(model::urdf(ctx))?)?;
    let names: Vec<String> = model.joints().iter().map(|j| j.name.clone()).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let limits = torque_limits(ctx, inputs, &names, scenario.limits)?;
    let pairs: Vec<[f64; 2]> = limits.iter().map(|l| [l.min_nm, l.max_nm]).collect();
    let (start, wheel) = (scenario.optimize.start_lever_rad, scenario.optimize.start_wheel_rate_rad_s);
    let origin = format!("{} [optimize.scenario.{}] plant", ctx.cfg.path.display(), scenario.name);
    let extra = [(&scenario.plant, origin)];
    let plant = subject_plant(ctx.cfg, ctx.subject, &model, &extra)?;
    match Setup::new(model.clone(), plant, start, wheel, &pairs) {
        Ok(setup) => Ok((setup, limits, None)),
        Err(SimError::Unreachable { residuals, .. }) => {
            let (seated, d) = chair::seat_model(&model)?;
            let plant = subject_plant(ctx.cfg, ctx.subject, &seated, &extra)?;
            let setup = Setup::new(seated, plant, start, wheel, &pairs)?;
            let note = format!(
                "the model's grips are {:.0} / {:.0} mm from the handles where the model stands: seated by the \
                 paper's rule (moved by [{:.3}, {:.3}, {:.3}] m)",
                residuals[0] * 1e3,
                residuals[1] * 1e3,
                d[0],
                d[1],
                d[2]
            );
            Ok((setup, limits, Some(note)))
        }
        Err(e) => Err(e.into()),
    }
}

/// The plant of `sub` in the chair: [`chair::plant_for_model`] with the
/// subject's mass and lever length, then pipeline.toml's `[simulate.plant]` keys and the keys of
/// each `(table, origin)` of `extra` on top ([`PlantParams::with_overrides`]; errors name the
/// origin).
pub fn subject_plant(
    cfg: &Config,
    sub: &Subject,
    model: &Model,
    extra: &[(&toml::Table, String)],
) -> Result<PlantParams, SimError> {
    let base = format!("{} [simulate.plant]", cfg.path.display());
    let overrides: Vec<(&toml::Table, &str)> = std::iter::once((&cfg.simulate.plant, base.as_str()))
        .chain(extra.iter().map(|(t, origin)| (*t, origin.as_str())))
        .collect();
    chair::plant_for_model(model, sub.mass_kg, sub.handle_distance_m)?.with_overrides(&overrides)
}
