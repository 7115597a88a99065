//! Gathers the subject's playback ([`crate::report::playback`]): one source per joint trial
//! (`/measured/<trial>`: the preprocessed markers, the model posed by the trial's IK angles, the
//! levers) and `/simulated` (the optimizer's best motion, replayed).
//!
//! Levers: drawn from the subject's chair pivots ([`crate::stages::problem::subject_plant`], the chair
//! the simulations use) to the handle at the lever angle. Measured trials have one measured lever
//! angle (`lever_angle`, the instrumented side); both levers are drawn at it, as the inverse
//! dynamics assume a mirror-symmetric push. Trials without a lever angle show no levers.

use crate::report::playback::{Counts, LeverTrack, Source, playback_mcap};
use crate::series::TimeSeries;
use crate::sim::plant::Plant;
use crate::stages::outputs::{ik, model, optimize, preprocess};
use crate::stages::{Inputs, StageCtx, StageError};
use crate::types::Side;
use std::collections::BTreeMap;

/// Both levers' tracks from per-side angle series on one time base (rad).
fn levers(plant: &Plant, rate_hz: f64, start_s: f64, angles: [Option<&[f64]>; 2]) -> Vec<LeverTrack> {
    let pivots = plant.params().pivot_m;
    Side::BOTH
        .iter()
        .map(|s| s.index())
        .filter_map(|side| {
            let a = angles[side]?;
            Some(LeverTrack {
                name: format!("lever_angle_{}", Side::BOTH[side].letter()),
                angle_rad: a.to_vec(),
                rate_hz,
                start_s,
                ends: a.iter().map(|&th| [pivots[side], plant.handle_point(side, th)]).collect(),
            })
        })
        .collect()
}

/// The playback file's bytes and messages per topic, at `rate_hz` frames per second.
pub(super) fn build(ctx: &StageCtx, inputs: &Inputs, rate_hz: f64) -> Result<(Vec<u8>, Counts), StageError> {
    let read = |p| -> Result<TimeSeries, StageError> { Ok(crate::parquet_io::read_timeseries(&inputs.path(p)?)?) };
    let model = crate::model::urdf::load_isb_model(&inputs.path(model::urdf(ctx))?)?;
    let params = crate::stages::problem::subject_plant(ctx.cfg, ctx.subject, &model, &[])?;
    let plant = Plant::new(&model, params)?;
    // The simulated motion is drawn on the model as the simulator seated it (moved by the paper's
    // rule when the measured model stands outside the chair), with that chair's levers.
    let sc = crate::stages::problem::scenario_named(ctx.cfg, &super::primary_scenario(ctx), "validate.scenario")?;
    let (setup, _, _) = crate::stages::problem::subject_setup(ctx, inputs, &sc)?;
    let sim_plant = Plant::new(&setup.model, setup.plant.clone())?;
    let mut series: Vec<(String, TimeSeries, Option<TimeSeries>)> = Vec::new();
    for t in ctx.subject.marker_trials() {
        let ik = read(ik::angles(ctx, &t.name))?;
        let markers = read(preprocess::series(ctx, &t.name))?;
        series.push((format!("/measured/{}", t.name), ik, Some(markers)));
    }
    series.push(("/simulated".into(), read(optimize::best_motion(ctx, &super::primary_scenario(ctx)))?, None));
    let mut sources = Vec::new();
    for (k, (topic, angles, markers)) in series.iter().enumerate() {
        let simulated = markers.is_none();
        let lever_tracks = match markers {
            Some(m) => {
                let a = m.scalar("lever_angle");
                levers(&plant, m.rate_hz, m.start_s, [a, a])
            }
            None => levers(
                &sim_plant,
                angles.rate_hz,
                angles.start_s,
                [angles.scalar("lever_angle_r"), angles.scalar("lever_angle_l")],
            ),
        };
        let colour = if k + 1 == series.len() { [0.835, 0.369, 0.0, 1.0] } else { [0.0, 0.447, 0.698, 1.0] };
        sources.push(Source {
            topic: topic.clone(),
            model: if simulated { &setup.model } else { &model },
            angles,
            markers: markers.as_ref(),
            levers: lever_tracks,
            colour,
        });
    }
    let mut meta = BTreeMap::new();
    meta.insert("subject".to_string(), ctx.subject.id.clone());
    meta.insert("frame".to_string(), "isb: X forward, Y up, Z right (m); /tf places it in a Z-up world".to_string());
    meta.insert("generator".to_string(), format!("propel {}", env!("CARGO_PKG_VERSION")));
    Ok(playback_mcap(&sources, rate_hz, &meta)?)
}
