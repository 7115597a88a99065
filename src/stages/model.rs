//! `model`: builds each subject's arm model: de Leva (1996) segment parameters scaled
//! to the subject's height and mass, refined by the static trial when there is one
//! (segment lengths, thorax pose, shoulder centres, marker offsets;
//! [`crate::anthro::subject_model`]).
//!
//! Inputs: the preprocess output of the subject's first trial of kind `static` that
//! has a marker file (derived/<subject>/preprocess/<static>.parquet), whose marker
//! channels are averaged over all frames (NaN frames skipped); nothing when there is
//! no such trial or `[model] use_static_trial = false`. Config: the subject's sex,
//! height, mass and handle distance and the `[model]` section
//! ([`crate::anthro::subject_model::ModelConfig`]).
//!
//! Outputs, in derived/<subject>/model/: `model.urdf` (two 7-DOF arms on a fixed
//! thorax, ISB world, gravity (0, -9.81, 0): [`crate::anthro::arm_urdf`]),
//! `model.markers.toml` (its marker sidecar) and `model.report.json` (where every
//! length came from, the segment parameters, the static markers' means and spreads,
//! every marker's placement and source, and the notes of the refinement).
//!
//! Marker channels are matched by name (`RAC`), or by the part after the last `:` for
//! labels with a subject prefix (`S01:RAC`).

use super::outputs::{model::*, preprocess};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::anthro::subject_model::{Body, MarkerAccumulator, MarkerMean, ModelConfig, build_model};
use crate::config::{Subject, Trial, TrialKind};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

pub struct ModelStage;

/// Rows read per chunk when averaging the static trial (bounded memory).
pub const CHUNK_ROWS: usize = 10_000;

/// The static trial the stage uses: the first of kind `static` with a marker file.
pub fn static_trial<'a>(subject: &'a Subject, mc: &ModelConfig) -> Option<&'a Trial> {
    if !mc.use_static_trial {
        return None;
    }
    subject.trials.iter().find(|t| t.kind == TrialKind::Static && t.markers.is_some())
}

/// Averages the marker channels of a preprocess output, reading [`CHUNK_ROWS`] rows at a time.
pub fn static_means(path: &Path) -> Result<(BTreeMap<String, MarkerMean>, usize), StageError> {
    let header = crate::parquet_io::read_header(path)?;
    let mut acc = MarkerAccumulator::default();
    let mut start = 0;
    while start < header.len {
        let chunk = crate::parquet_io::read_rows(path, start, CHUNK_ROWS)?;
        if chunk.len == 0 {
            break;
        }
        acc.add(&chunk);
        start = start.saturating_add(chunk.len);
    }
    Ok((acc.finish(), acc.rows))
}

impl Stage for ModelStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[preprocess::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mc = &ctx.cfg.model;
        let s = ctx.subject;
        let st = static_trial(s, mc);
        let inputs = st.map(|t| preprocess::series(ctx, &t.name)).into_iter().collect();
        let config = json!({
            "model": mc,
            "subject": {"sex": s.sex, "height_m": s.height_m, "mass_kg": s.mass_kg, "handle_distance_m": s.handle_distance_m},
            "static_trial": st.map(|t| t.name.clone()),
        });
        Ok(Plan { inputs, config })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let mc = &ctx.cfg.model;
        let s = ctx.subject;
        let loaded = match static_trial(s, mc) {
            Some(t) => {
                let (means, rows) = static_means(&inputs.path(preprocess::series(ctx, &t.name))?)?;
                Some((t.name.clone(), means, rows))
            }
            None => None,
        };
        let body = Body {
            id: &s.id,
            sex: s.sex,
            height_m: s.height_m,
            mass_kg: s.mass_kg,
            handle_distance_m: s.handle_distance_m,
        };
        let built = build_model(&body, mc, loaded.as_ref().map(|(n, m, r)| (n.as_str(), m, *r)))?;
        out.write_bytes(urdf(ctx), built.urdf.as_bytes())?;
        out.write_bytes(markers(ctx), built.markers_toml.as_bytes())?;
        out.write_json(report(ctx), &built.report)?;
        Ok(built.summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthro::subject_model::test_support::{known_markers, series};
    use crate::types::Sex;

    fn subject(trials: Vec<Trial>) -> Subject {
        Subject {
            id: "S09".into(),
            sex: Sex::Female,
            height_m: 1.64,
            mass_kg: 58.0,
            handle_distance_m: 0.37,
            age_y: None,
            trials,
        }
    }

    fn static_trial_cfg(name: &str) -> Trial {
        Trial {
            name: name.into(),
            kind: TrialKind::Static,
            interface: crate::types::Interface::Lever,
            markers: Some("raw/S09/static.c3d".into()),
            forces: None,
            force_side: None,
            sync_offset_s: None,
            sync_event: None,
            axes: None,
            offsets_from: None,
        }
    }

    #[test]
    fn static_trial_choice() {
        let mut a = static_trial_cfg("a");
        a.markers = None;
        a.forces = Some("x.csv".into());
        let s = subject(vec![a, static_trial_cfg("b"), static_trial_cfg("c")]);
        assert_eq!(static_trial(&s, &ModelConfig::default()).map(|t| t.name.as_str()), Some("b"));
        let off = ModelConfig { use_static_trial: false, ..Default::default() };
        assert!(static_trial(&s, &off).is_none());
    }

    /// The whole stage through the runner's plan/run/commit, with a Parquet static trial.
    #[test]
    fn stage_writes_its_outputs() {
        let dir = std::env::temp_dir().join(format!("propel_model_stage_{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        let text = r#"
[[subject]]
id = "S09"
sex = "female"
height_m = 1.64
mass_kg = 58.0
handle_distance_m = 0.37

  [[subject.trial]]
  name = "static"
  kind = "static"
  interface = "lever"
  markers = "raw/S09/static.c3d"
"#;
        let cfg = crate::config::Config::from_str_at(text, &dir.join("pipeline.toml"), &dir).unwrap();
        let ctx = StageCtx::new(&cfg, &cfg.subjects[0]);
        let (_, lab) = known_markers([0.3, 0.25, 0.08]);
        let input = preprocess::series(&ctx, "static");
        std::fs::create_dir_all(input.parent().unwrap()).unwrap();
        crate::parquet_io::write_timeseries(&series(&lab, 40), &input).unwrap();
        let plan = ModelStage.plan(&ctx).unwrap();
        assert_eq!(plan.inputs, vec![input]);
        assert_eq!(plan.config["static_trial"], "static");
        let mut out = Outputs::default();
        let summary = ModelStage.run(&ctx, &Inputs::new(&plan), &mut out).unwrap();
        out.commit().unwrap();
        assert!(summary.contains("0.300 m (static trial)"), "{summary}");
        let urdf = std::fs::read_to_string(urdf(&ctx)).unwrap();
        assert!(urdf_rs::read_from_string(&urdf).is_ok());
        assert!(markers(&ctx).is_file());
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(report(&ctx)).unwrap()).unwrap();
        assert_eq!(report["static_frames"], 40);
        assert!((report["lengths"]["hand"]["m"].as_f64().unwrap() - 0.08).abs() < 1e-9);
        std::fs::remove_dir_all(&dir).ok();
    }
}
