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
//! `model.markers.toml` (its marker sidecar), `model.osim` (the same model for OpenSim 4:
//! [`crate::model::osim`]) and `model.report.json` (where every
//! length came from, the segment parameters, the static markers' means and spreads,
//! every marker's placement and source, and the notes of the refinement).
//!
//! Marker channels are matched by name (`RAC`), or by the part after the last `:` for
//! labels with a subject prefix (`S01:RAC`).
//!
//! Calibration (`[model] calibration`, [`Calibration::choose`]): "auto" uses the static trial
//! when there is one, else functional calibration ([`crate::calibration`]) when `[ik] frame =
//! "thorax"`, on `[model] calibration_trial` or all the subject's propulsion trials with markers
//! (those with the landmarks; pooled), else de Leva scaling. Functional calibration reads those
//! trials' preprocess outputs (declared inputs), with each trial's marker map (`[ik]
//! marker_labels` and the trial's own) and `[ik] thorax_markers`; the summary then says
//! "functional calibration on <trials>".

use super::outputs::{model::*, preprocess};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::anthro::CalibrationMode;
use crate::anthro::subject_model::{
    Body, BuiltModel, MarkerAccumulator, MarkerMean, ModelConfig, Refinement, build_model_from, initial_params,
};
use crate::calibration::{CalibrationTrial, FunctionalOptions};
use crate::config::{Config, Subject, Trial, TrialKind};
use crate::ik::IkFrame;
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

/// What the model stage calibrates from.
#[derive(Debug, Clone, PartialEq)]
pub enum Calibration<'a> {
    Static(&'a Trial),
    /// Candidate trials (those without the landmarks are skipped in "auto").
    Functional(Vec<&'a Trial>),
    /// De Leva scaling; why.
    None(String),
}

impl<'a> Calibration<'a> {
    /// The choice for a subject (see the module docs).
    pub fn choose(cfg: &'a Config, subject: &'a Subject) -> Calibration<'a> {
        let mc = &cfg.model;
        let functional = || -> Vec<&'a Trial> {
            subject.marker_trials().filter(|t| mc.calibration_trial.as_ref().is_none_or(|n| &t.name == n)).collect()
        };
        match mc.calibration {
            CalibrationMode::None => {
                Calibration::None("model.calibration = \"none\": de Leva lengths, default marker placements".into())
            }
            CalibrationMode::Static => match static_trial(subject, mc) {
                Some(t) => Calibration::Static(t),
                None => Calibration::None("no static trial with markers".into()),
            },
            CalibrationMode::Functional => Calibration::Functional(functional()),
            CalibrationMode::Auto => {
                if let Some(t) = static_trial(subject, mc) {
                    Calibration::Static(t)
                } else if cfg.ik.frame != IkFrame::Thorax {
                    Calibration::None(
                        "no static trial with markers, and [ik] frame is not \"thorax\" (functional calibration \
                         needs it): de Leva lengths, configured thorax pose, default marker placements"
                            .into(),
                    )
                } else {
                    let t = functional();
                    if t.is_empty() {
                        Calibration::None(
                            "no static trial and no propulsion trial with markers: de Leva lengths".into(),
                        )
                    } else {
                        Calibration::Functional(t)
                    }
                }
            }
        }
    }
}

/// The built model as OpenSim `.osim` text ([`crate::model::osim`]): the URDF and its markers
/// loaded as every later stage loads them (ISB gravity), so the two files describe one model.
fn opensim_model(built: &BuiltModel, urdf_path: &Path, subject: &str) -> Result<String, StageError> {
    let file = urdf_path.display().to_string();
    let mut model = crate::model::urdf::load_str(&built.urdf, &file)?;
    let side = crate::model::markers::sidecar_path(urdf_path).display().to_string();
    let specs = crate::model::markers::parse_markers(built.markers_toml.as_bytes(), &side)
        .map_err(crate::model::urdf::UrdfError::Markers)?;
    model.set_markers(&specs).map_err(|m| {
        crate::model::urdf::UrdfError::Markers(crate::readers::ReadError::new(&side, "", m.to_string()))
    })?;
    model.set_gravity(nalgebra::Vector3::from(crate::model::GRAVITY_ISB));
    Ok(crate::model::osim::to_osim(&model, &format!("propel model stage, subject {subject}")))
}

impl Stage for ModelStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        2
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[preprocess::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mc = &ctx.cfg.model;
        let s = ctx.subject;
        let choice = Calibration::choose(ctx.cfg, s);
        let (st, func): (Option<&Trial>, Vec<&Trial>) = match &choice {
            Calibration::Static(t) => (Some(*t), vec![]),
            Calibration::Functional(v) => (None, v.clone()),
            Calibration::None(_) => (None, vec![]),
        };
        let inputs = st.iter().chain(func.iter()).map(|t| preprocess::series(ctx, &t.name)).collect();
        let ik = &ctx.cfg.ik;
        let config = json!({
            "model": mc,
            "subject": {"sex": s.sex, "height_m": s.height_m, "mass_kg": s.mass_kg, "handle_distance_m": s.handle_distance_m},
            "static_trial": st.map(|t| t.name.clone()),
            "functional_trials": func.iter().map(|t| t.name.clone()).collect::<Vec<_>>(),
            "functional": (!func.is_empty()).then(|| json!({
                "thorax_markers": ik.thorax_markers,
                "marker_labels": func.iter().map(|t| ctx.cfg.marker_labels(t)).collect::<Vec<_>>(),
                "ik": {"max_iterations": ik.max_iterations, "first_frame_iterations": ik.first_frame_iterations,
                       "tolerance_rad": ik.tolerance_rad, "min_markers_per_arm": ik.min_markers_per_arm,
                       "respect_limits": ik.respect_limits},
            })),
        });
        Ok(Plan { inputs, config })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let mc = &ctx.cfg.model;
        let s = ctx.subject;
        let body = Body {
            id: &s.id,
            sex: s.sex,
            height_m: s.height_m,
            mass_kg: s.mass_kg,
            handle_distance_m: s.handle_distance_m,
        };
        let built = match Calibration::choose(ctx.cfg, s) {
            Calibration::Static(t) => {
                let (means, rows) = static_means(&inputs.path(preprocess::series(ctx, &t.name))?)?;
                build_model_from(&body, mc, Refinement::Static { trial: &t.name, means: &means, rows })?
            }
            Calibration::None(why) => build_model_from(&body, mc, Refinement::None(why))?,
            Calibration::Functional(trials) => {
                let ik = &ctx.cfg.ik;
                let thorax = [0, 1, 2, 3].map(|k| ik.thorax_markers[k].as_str());
                let mut loaded = Vec::new();
                let mut skipped = Vec::new();
                for t in &trials {
                    let path = inputs.path(preprocess::series(ctx, &t.name))?;
                    let ts = crate::parquet_io::read_timeseries(&path)?;
                    let labels = ctx.cfg.marker_labels(t);
                    let missing = crate::calibration::has_landmarks(&ts, &labels, thorax);
                    if missing.is_empty() {
                        loaded.push((t.name.as_str(), ts, labels));
                    } else {
                        skipped.push((t.name.clone(), missing));
                    }
                }
                if loaded.is_empty() && mc.calibration == CalibrationMode::Auto {
                    let why = format!(
                        "no static trial, and no propulsion trial has the landmarks for functional calibration \
                         ({}): de Leva lengths, default marker placements",
                        skipped.iter().map(|(t, m)| format!("{t}: no {}", m.join(", "))).collect::<Vec<_>>().join("; ")
                    );
                    build_model_from(&body, mc, Refinement::None(why))?
                } else {
                    if let Some((t, missing)) = skipped.first().filter(|_| loaded.is_empty()) {
                        return Err(crate::calibration::CalibrationError::MissingLandmarks {
                            trial: t.clone(),
                            missing: missing.clone(),
                        }
                        .into());
                    }
                    let cal_trials: Vec<CalibrationTrial> =
                        loaded.iter().map(|(n, ts, l)| CalibrationTrial { name: n, series: ts, labels: l }).collect();
                    let opts = FunctionalOptions { thorax_markers: thorax, clusters: &mc.clusters, ik: ik.options() };
                    let start = initial_params(&body, mc);
                    let mut cal = crate::calibration::functional(&start, &cal_trials, &opts)?;
                    for (t, m) in &skipped {
                        cal.notes.push(format!("trial {t} not used for calibration: no {}", m.join(", ")));
                    }
                    build_model_from(&body, mc, Refinement::Functional(Box::new(cal)))?
                }
            }
        };
        let osim_text = opensim_model(&built, &urdf(ctx), &s.id)?;
        out.write_bytes(urdf(ctx), built.urdf.as_bytes())?;
        out.write_bytes(markers(ctx), built.markers_toml.as_bytes())?;
        out.write_bytes(osim(ctx), osim_text.as_bytes())?;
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
            marker_labels: Default::default(),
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

    #[test]
    fn calibration_choice() {
        let text = |model: &str, ik: &str, stat: bool| {
            let mut t = format!(
                "[model]\n{model}\n[ik]\n{ik}\n[[subject]]\nid = \"S\"\nsex = \"male\"\nheight_m = 1.7\nmass_kg = 70.0\nhandle_distance_m = 0.3\n"
            );
            for n in ["a", "b"] {
                t.push_str(&format!("[[subject.trial]]\nname = \"{n}\"\nkind = \"propulsion\"\ninterface = \"handrim\"\nmarkers = \"{n}.trc\"\n"));
            }
            if stat {
                t.push_str("[[subject.trial]]\nname = \"st\"\nkind = \"static\"\ninterface = \"handrim\"\nmarkers = \"st.trc\"\n");
            }
            crate::config::Config::from_str_at(&t, Path::new("p.toml"), Path::new(".")).unwrap()
        };
        let names = |c: &Calibration| match c {
            Calibration::Static(t) => vec![format!("static {}", t.name)],
            Calibration::Functional(v) => v.iter().map(|t| t.name.clone()).collect(),
            Calibration::None(why) => vec![format!("none: {why}")],
        };
        let choose = |c: &crate::config::Config| names(&Calibration::choose(c, &c.subjects[0]));
        // auto: the static trial first, then functional in the thorax frame, else de Leva.
        assert_eq!(choose(&text("", "frame = \"thorax\"", true)), ["static st"]);
        assert_eq!(choose(&text("", "frame = \"thorax\"", false)), ["a", "b"]);
        assert!(choose(&text("", "", false))[0].contains("[ik] frame is not"));
        let c = text("calibration = \"functional\"\ncalibration_trial = \"b\"", "frame = \"thorax\"", true);
        assert_eq!(choose(&c), ["b"]);
        assert!(choose(&text("calibration = \"none\"", "", true))[0].starts_with("none"));
        let plan = ModelStage.plan(&StageCtx::new(&c, &c.subjects[0])).unwrap();
        assert_eq!(plan.config["functional_trials"], json!(["b"]));
        assert_eq!(plan.inputs.len(), 1);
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
