//! `pipeline simulate --subject ID --params FILE [--seconds T]` (a command, not a cached stage):
//! one simulation ([`crate::sim::run::simulate`]) of a subject's model in the chair, with its
//! trajectory and metrics written to derived/<ID>/simulate/.
//!
//! The model is the subject's model stage output (derived/<ID>/model/model.urdf, ISB gravity). The
//! plant starts from the chair ([`super::problem::subject_plant`], [`crate::sim::chair::plant_for_model`]): lever length = the subject's
//! `handle_distance_m`, total mass = the subject's `mass_kg` + 15 kg, pivots at the axle height
//! 0.30 m, x = 0, z = ±(the model's right shoulder centre z + 0.02 m); keys of
//! pipeline.toml's `[simulate.plant]` override these for every run, and the params file's `[plant]`
//! keys override those.
//!
//! Params file (TOML):
//! ```toml
//! seconds = 5.0            # optional; --seconds wins
//! output_rate_hz = 100.0   # optional (default 100 Hz; the plant steps at [plant] dt_s)
//! start_lever_rad = -0.28  # optional start lever angle (both sides), at rest; the posture is
//!                          # the IK from the hand-tuned start's (as the optimize stage's replay)
//! start_wheel_rate_rad_s = 2.0  # optional wheel rate at the start (default 0)
//! [plant]                  # optional overrides, keys of PlantParams (src/sim/plant.rs)
//! gear_ratio = 1.0
//! [controller]
//! preset = "hand_tuned"    # src/sim/run.rs hand_tuned(); or the full ControllerParams instead
//! ```
//! Outputs: `<name>.parquet` (the channels of [`crate::sim::run`]) and `<name>.summary.json` (metrics
//! W_J, D, I = W_J / D, positive work, ∫τ², pushes, clutch engagement, grip error, the parameters),
//! where `<name>` is the params file's stem; written atomically. A run that diverges is not a
//! failure: what was simulated is written (the summary's `divergence` says when and why, with the
//! last valid state) and the message says so.

use super::outputs::{model, simulate::*};
use super::{StageCtx, StageError};
use crate::config::Config;
use crate::settings::SettingError;
use crate::sim::SimError;
use crate::sim::controller::{Controller, ControllerParams};
use crate::sim::plant::Plant;
use crate::sim::run::{hand_tuned, simulate};
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamsFile {
    seconds: Option<f64>,
    output_rate_hz: Option<f64>,
    start_lever_rad: Option<f64>,
    /// Wheel rate at the start, rad/s (default 0: at rest).
    start_wheel_rate_rad_s: Option<f64>,
    #[serde(default)]
    plant: toml::Table,
    controller: ControllerSpec,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum ControllerSpec {
    Preset { preset: String },
    Explicit(Box<ControllerParams>),
}

/// Runs the job; returns a summary line and the paths written.
pub fn run_simulation(
    cfg: &Config,
    subject: &str,
    params_path: &Path,
    seconds: Option<f64>,
) -> Result<String, StageError> {
    let sub = cfg
        .subject(subject)
        .ok_or_else(|| StageError::NoSubject { subject: subject.to_string(), config: cfg.path.clone() })?;
    let ctx = StageCtx::new(cfg, sub);
    let text = std::fs::read_to_string(params_path).map_err(|e| StageError::io(params_path, e))?;
    let file: ParamsFile = toml::from_str(&text).map_err(|e| StageError::encode(params_path, e))?;
    let urdf = model::urdf(&ctx);
    if !urdf.is_file() {
        return Err(StageError::Missing {
            path: urdf,
            hint: format!("run `pipeline run --subject {} --stage model` first", sub.id),
        });
    }
    let model = crate::model::urdf::load_isb_model(&urdf)?;
    let plant_params = super::problem::subject_plant(
        cfg,
        sub,
        &model,
        &[(&file.plant, format!("{} [plant]", params_path.display()))],
    )?;
    let mut plant = Plant::new(&model, plant_params.clone())?;
    let (ctrl_params, mut state) = match file.controller {
        ControllerSpec::Preset { preset } if preset == "hand_tuned" => hand_tuned(&mut plant, &model)?,
        ControllerSpec::Preset { preset } => return Err(SimError::UnknownPreset { preset }.into()),
        // the hand-tuned start posture (lever −0.28 rad), as the optimize stage's set-up has it, so
        // that a `start_lever_rad` below starts from the posture the optimize replay starts from
        ControllerSpec::Explicit(p) => (*p, hand_tuned(&mut plant, &model)?.1),
    };
    if let Some(a) = file.start_lever_rad {
        let q = state.q.clone();
        state = plant.initial_state([a; 2], &q)?;
    }
    if let Some(w) = file.start_wheel_rate_rad_s {
        if !(w.is_finite() && (0.0..=20.0).contains(&w)) {
            return Err(SettingError::new("start_wheel_rate_rad_s", format!("{w} must be within 0..20 rad/s")).into());
        }
        state.wheel_rate = w;
    }
    let secs = seconds.or(file.seconds).unwrap_or(5.0);
    if !(secs > 0.0 && secs <= 3600.0) {
        return Err(SettingError::new("seconds", format!("{secs} must be within 0..3600")).into());
    }
    let rate = file.output_rate_hz.unwrap_or(100.0);
    let every = ((1.0 / rate) / plant_params.dt_s).round().max(1.0) as usize;
    let mut ctrl = Controller::new(&model, ctrl_params.clone())?;
    let r = simulate(&mut plant, &mut ctrl, &mut state, secs, every)?;
    let name = params_path.file_stem().and_then(|s| s.to_str()).unwrap_or("simulation");
    let traj = trajectory(&ctx, name);
    let mut ts = r.trajectory;
    ts.meta.insert("simulate.subject".into(), sub.id.clone());
    ts.meta.insert("simulate.params".into(), params_path.display().to_string());
    let sj = self::summary(&ctx, name);
    let mut summary = r.summary;
    summary["subject"] = serde_json::json!(sub.id);
    summary["plant"] = serde_json::to_value(&plant_params).map_err(|e| StageError::encode(&sj, e))?;
    summary["controller"] = serde_json::to_value(&ctrl_params).map_err(|e| StageError::encode(&sj, e))?;
    let bytes = serde_json::to_vec_pretty(&summary).map_err(|e| StageError::encode(&sj, e))?;
    crate::atomic::write_with(&traj, |tmp| crate::parquet_io::write_timeseries(&ts, tmp)).map_err(|e| match e {
        crate::atomic::AtomicError::Io(source) => StageError::Io { path: traj.clone(), source },
        crate::atomic::AtomicError::Inner(e) => StageError::Parquet(e),
    })?;
    crate::atomic::write_bytes(&sj, &bytes).map_err(|e| StageError::io(&sj, e))?;
    let f = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN);
    let ran = match &r.divergence {
        None => format!("{secs} s"),
        Some(d) => {
            format!("diverged at t = {:.3} s of {secs} s ({}; written up to the last valid step)", d.t_s, d.description)
        }
    };
    Ok(format!(
        "{}: {ran}, distance {:.2} m, W_J {:.1} J, I = {:.1} J/m, {} pushes, max grip error {:.1} mm -> {}",
        sub.id,
        f("distance_m"),
        f("work_abs_j"),
        f("energy_per_distance_j_per_m"),
        summary["pushes_started"],
        1e3 * f("max_grip_error_m"),
        traj.display()
    ))
}
