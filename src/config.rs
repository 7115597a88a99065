//! `pipeline.toml`: one section per stage, `[[subject]]` entries with their trials.
//! Unknown keys are rejected; errors name the key and the line. Paths are relative
//! to the config file's folder.
//!
//! Each section's type lives with the code it configures, with every key's unit and default:
//! `[ingest]` and `[project]` here, `[preprocess]` [`crate::preprocess::PreprocessConfig`],
//! `[model]` [`crate::anthro::ModelConfig`], `[ik]` [`crate::ik::IkConfig`], `[id]`
//! [`crate::kinetics::IdConfig`], `[cycles]` [`crate::cycles::CyclesConfig`], `[envelopes]`
//! [`crate::kinetics::EnvelopesConfig`], `[optimize]` [`crate::optim::OptimizeConfig`],
//! `[validate]` [`crate::validation::ValidateConfig`], `[tune]` [`crate::optim::TuneConfig`],
//! `[report]` [`crate::report::ReportConfig`], `[simulate.plant]` the keys of
//! [`crate::sim::plant::PlantParams`]. Each checks itself (`validate()`, a
//! [`crate::settings::SettingError`] naming the key); this module adds the file and the line.
//!
//! ```toml
//! [project]
//! name = "propel sample"
//!
//! [ingest]
//! smartwheel_rate_hz = 240.0
//!
//! [preprocess]
//! max_gap_s = 0.1
//! marker_cutoff_hz = 6.0
//!
//! [[subject]]
//! id = "S01"
//! sex = "male"
//! height_m = 1.71
//! mass_kg = 57.6
//! handle_distance_m = 0.375
//!
//!   [[subject.trial]]
//!   name = "propulsion1"
//!   kind = "propulsion"
//!   interface = "lever"
//!   markers = "raw/S01/propulsion1.c3d"
//!   forces = "raw/S01/propulsion1_lever.csv"
//!   sync_event = "sync"
//!   # marker_labels = { RM5 = "R5M" }   (this trial's labels, merged over [ik] marker_labels)
//! ```
//!
//! Cross-section checks live here: `[model] calibration = "functional"` needs `[ik] frame =
//! "thorax"`, `"static"` a static trial per subject, `calibration_trial` a propulsion trial with
//! markers; marker-map keys must be model marker names (or `[model.clusters]` markers).

use crate::anthro::ModelConfig;
use crate::cycles::CyclesConfig;
use crate::ik::IkConfig;
use crate::kinetics::{EnvelopesConfig, IdConfig};
use crate::optim::{OptimizeConfig, TuneConfig};
use crate::preprocess::PreprocessConfig;
use crate::report::ReportConfig;
use crate::settings::SettingError;
use crate::types::{Interface, Sex, Side};
use crate::validation::ValidateConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A config error; `Display` names the file, the line and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: line {line}: `{key}`: {message}")]
    Invalid { path: String, line: usize, key: String, message: String },
}

/// The `[simulate]` section: `[simulate.plant]` holds plant parameters (keys of
/// `sim::plant::PlantParams`, SI units) that override the subject-derived defaults for every
/// `pipeline simulate` run; a params file's `[plant]` overrides these in turn. Checked when a
/// simulation is built (unknown keys are errors there).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimulateConfig {
    #[serde(default)]
    pub plant: toml::Table,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    #[serde(default)]
    pub project: ProjectConfig,
    #[serde(default)]
    pub ingest: IngestConfig,
    #[serde(default)]
    pub preprocess: PreprocessConfig,
    #[serde(default)]
    pub model: ModelConfig,
    #[serde(default)]
    pub ik: IkConfig,
    #[serde(default)]
    pub id: IdConfig,
    #[serde(default)]
    pub cycles: CyclesConfig,
    #[serde(default)]
    pub envelopes: EnvelopesConfig,
    #[serde(default)]
    pub optimize: OptimizeConfig,
    #[serde(default)]
    pub validate: ValidateConfig,
    #[serde(default)]
    pub tune: TuneConfig,
    #[serde(default)]
    pub report: ReportConfig,
    #[serde(default)]
    pub simulate: SimulateConfig,
    #[serde(default, rename = "subject")]
    pub subjects: Vec<Subject>,
    /// Folder of the config file; paths resolve against it. Not read from the file.
    #[serde(skip)]
    pub root: PathBuf,
    /// The config file itself.
    #[serde(skip)]
    pub path: PathBuf,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ProjectConfig {
    pub name: String,
    /// Stage outputs (Parquet, manifests), relative to the config file.
    pub derived_dir: PathBuf,
    /// Reports, relative to the config file.
    pub reports_dir: PathBuf,
}

impl Default for ProjectConfig {
    fn default() -> Self {
        ProjectConfig { name: "propel".into(), derived_dir: "derived".into(), reports_dir: "reports".into() }
    }
}

/// Source axes of a marker file. `auto` uses what the file says (C3D POINT:X_SCREEN/Y_SCREEN)
/// and otherwise assumes the file is already ISB (Y up, X forward).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Axes {
    #[default]
    Auto,
    /// X forward, Y up, Z right (no rotation).
    Isb,
    /// X forward, Y left, Z up (common in Vicon labs).
    ZUp,
}

impl Axes {
    /// The source-axis conversion (None = what the file says).
    pub fn axis_map(self) -> Option<crate::series::AxisMap> {
        use crate::series::AxisMap;
        match self {
            Axes::Auto => None,
            Axes::Isb => Some(AxisMap::IDENTITY),
            Axes::ZUp => AxisMap::from_forward_up((0, 1.0), (2, 1.0)),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IngestConfig {
    /// Default source axes of marker files (a trial's `axes` overrides it).
    pub axes: Axes,
    /// SmartWheel sample rate in Hz (the files do not state it).
    pub smartwheel_rate_hz: f64,
}

impl Default for IngestConfig {
    fn default() -> Self {
        IngestConfig { axes: Axes::Auto, smartwheel_rate_hz: 240.0 }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Subject {
    pub id: String,
    pub sex: Sex,
    pub height_m: f64,
    pub mass_kg: f64,
    /// Axle-to-handle distance (lever length at the grip), m.
    pub handle_distance_m: f64,
    #[serde(default)]
    pub age_y: Option<f64>,
    #[serde(default, rename = "trial")]
    pub trials: Vec<Trial>,
}

impl Subject {
    /// Trials of kind `propulsion`.
    pub fn propulsion_trials(&self) -> impl Iterator<Item = &Trial> {
        self.trials.iter().filter(|t| t.kind == TrialKind::Propulsion)
    }

    /// Propulsion trials with a marker file: the trials with joint angles and torques.
    pub fn marker_trials(&self) -> impl Iterator<Item = &Trial> {
        self.propulsion_trials().filter(|t| t.markers.is_some())
    }

    /// Propulsion trials on the lever.
    pub fn lever_trials(&self) -> impl Iterator<Item = &Trial> {
        self.propulsion_trials().filter(|t| t.interface == Interface::Lever)
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TrialKind {
    Static,
    Propulsion,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Trial {
    /// Unique within the subject; names the derived files.
    pub name: String,
    pub kind: TrialKind,
    pub interface: Interface,
    /// Marker file (.c3d, .trc, Motive .csv), relative to the config file.
    #[serde(default)]
    pub markers: Option<PathBuf>,
    /// Force file (lever-force CSV, SmartWheel CSV), relative to the config file.
    #[serde(default)]
    pub forces: Option<PathBuf>,
    /// Side of the force file (SmartWheel: which wheel; lever: which lever).
    #[serde(default)]
    pub force_side: Option<Side>,
    /// Marker time = force time + sync_offset_s.
    #[serde(default)]
    pub sync_offset_s: Option<f64>,
    /// Name of an event present in both the marker and the force file; aligns them.
    #[serde(default)]
    pub sync_event: Option<String>,
    /// Source axes of the marker file (overrides `[ingest] axes`).
    #[serde(default)]
    pub axes: Option<Axes>,
    /// SmartWheel baseline for the offsets: a recording of the same wheel turning with no hand
    /// on the rim (relative to the config file). Used by `[preprocess] wheel_offsets = "auto"`
    /// (instead of the trial's own recoveries) and `"baseline"`; a static recording gives a
    /// constant offset only.
    #[serde(default)]
    pub offsets_from: Option<PathBuf>,
    /// Recording labels of this trial's markers where they differ from `[ik] marker_labels`
    /// (model marker name -> label, merged over the project's map; used by the model and ik
    /// stages). Default: none.
    #[serde(default)]
    pub marker_labels: std::collections::BTreeMap<String, String>,
}

impl Config {
    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: p.clone(), source })?;
        let root = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let root = if root.as_os_str().is_empty() { PathBuf::from(".") } else { root };
        Config::from_str_at(&text, path, &root)
    }

    /// Parses config text as if it came from `path` with paths relative to `root`.
    pub fn from_str_at(text: &str, path: &Path, root: &Path) -> Result<Config, ConfigError> {
        let p = path.display().to_string();
        let mut cfg: Config =
            toml::from_str(text).map_err(|e| ConfigError::Parse { path: p.clone(), message: e.to_string() })?;
        cfg.root = root.to_path_buf();
        cfg.path = path.to_path_buf();
        cfg.validate(text)?;
        Ok(cfg)
    }

    /// Absolute (or root-relative) form of a path from the config.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() { p.to_path_buf() } else { self.root.join(p) }
    }

    pub fn derived_dir(&self) -> PathBuf {
        self.resolve(&self.project.derived_dir)
    }

    pub fn reports_dir(&self) -> PathBuf {
        self.resolve(&self.project.reports_dir)
    }

    /// The marker map of a trial (model marker name -> recording label): `[ik] marker_labels`
    /// with the trial's `marker_labels` over it.
    pub fn marker_labels(&self, trial: &Trial) -> std::collections::BTreeMap<String, String> {
        let mut m = self.ik.marker_labels.clone();
        m.extend(trial.marker_labels.iter().map(|(k, v)| (k.clone(), v.clone())));
        m
    }

    pub fn subject(&self, id: &str) -> Option<&Subject> {
        self.subjects.iter().find(|s| s.id == id)
    }

    /// A section's setting error as a config error with the key's line.
    fn invalid(&self, text: &str, e: SettingError) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.display().to_string(),
            line: line_of_key(text, &e.key),
            key: e.key,
            message: e.message,
        }
    }

    fn validate(&self, text: &str) -> Result<(), ConfigError> {
        // The line of the key itself, in its own table (this subject's, this trial's).
        let err = |key: String, message: String| ConfigError::Invalid {
            path: self.path.display().to_string(),
            line: line_of_key(text, &key),
            key,
            message,
        };
        // Marker maps use the model's names (and the configured cluster markers) as keys.
        let mut known = crate::anthro::arm_urdf::known_marker_names();
        known.extend(self.model.clusters.values().flatten().cloned());
        let check_labels = |key: &str, m: &std::collections::BTreeMap<String, String>| -> Result<(), ConfigError> {
            for (name, label) in m {
                if !known.contains(name) {
                    return Err(err(
                        format!("{key}.{name}"),
                        format!(
                            "{name} is not a model marker (keys are the model's names: IJ, PX, C7, T8, RAC, RLE, RME, \
                             RRS, RUS, RM2, RM3, RM5, RUA1..3, RFA1..3 and the L.. ones, or a [model.clusters] marker)"
                        ),
                    ));
                }
                if label.is_empty() {
                    return Err(err(format!("{key}.{name}"), "the recording label is empty".into()));
                }
            }
            Ok(())
        };
        check_labels("ik.marker_labels", &self.ik.marker_labels)?;
        let mut ids = std::collections::BTreeSet::new();
        for (i, s) in self.subjects.iter().enumerate() {
            let k = |f: &str| format!("subject[{i}].{f}");
            if s.id.is_empty() || !s.id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(err(k("id"), "must be non-empty and use only A-Z a-z 0-9 _ -".into()));
            }
            if s.id == "group" {
                return Err(err(k("id"), "\"group\" is reserved (derived/group holds the group tables)".into()));
            }
            if !ids.insert(s.id.clone()) {
                return Err(err(k("id"), format!("subject id {:?} appears twice", s.id)));
            }
            for (name, v, lo, hi) in [
                ("height_m", s.height_m, 0.5, 2.5),
                ("mass_kg", s.mass_kg, 10.0, 300.0),
                ("handle_distance_m", s.handle_distance_m, 0.05, 1.5),
            ] {
                if !(v >= lo && v <= hi) {
                    return Err(err(k(name), format!("{v} is outside the plausible range {lo}..{hi} (SI units)")));
                }
            }
            let mut names = std::collections::BTreeSet::new();
            for (j, t) in s.trials.iter().enumerate() {
                let tk = |f: &str| format!("subject[{i}].trial[{j}].{f}");
                if t.name.is_empty() || !t.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                    return Err(err(tk("name"), "must be non-empty and use only A-Z a-z 0-9 _ -".into()));
                }
                if !names.insert(t.name.clone()) {
                    return Err(err(tk("name"), format!("trial {:?} appears twice in subject {}", t.name, s.id)));
                }
                if t.markers.is_none() && t.forces.is_none() {
                    return Err(err(tk("markers"), "a trial needs a marker file, a force file or both".into()));
                }
                check_labels(&tk("marker_labels"), &t.marker_labels)?;
                if t.sync_offset_s.is_some() && t.sync_event.is_some() {
                    return Err(err(tk("sync_event"), "give sync_offset_s or sync_event, not both".into()));
                }
            }
        }
        for r in [
            self.preprocess.validate(),
            self.model.validate(),
            self.ik.validate(),
            self.id.validate(),
            self.cycles.validate(),
            self.envelopes.validate(),
            self.optimize.validate(),
            self.validate.validate(),
            self.tune.validate(),
            self.report.validate(),
        ] {
            r.map_err(|e| self.invalid(text, e))?;
        }
        self.check_calibration(text)?;
        if self.ingest.smartwheel_rate_hz.is_nan() || self.ingest.smartwheel_rate_hz <= 0.0 {
            return Err(err("ingest.smartwheel_rate_hz".into(), "must be > 0".into()));
        }
        Ok(())
    }
}

impl Config {
    /// The `[model]` calibration against `[ik]` and the subjects: functional calibration fits
    /// in the thorax frame; a static calibration needs a static trial; a calibration trial must
    /// be a propulsion trial with markers of every subject that has marker trials.
    fn check_calibration(&self, text: &str) -> Result<(), ConfigError> {
        use crate::anthro::CalibrationMode;
        use crate::ik::IkFrame;
        let invalid = |key: &str, message: String| self.invalid(text, SettingError::new(key, message));
        let mc = &self.model;
        if mc.calibration == CalibrationMode::Functional && self.ik.frame != IkFrame::Thorax {
            return Err(invalid(
                "model.calibration",
                "\"functional\" calibrates the model in the thorax frame built per frame from the trunk \
                 landmarks: set [ik] frame = \"thorax\" (and [ik] thorax_markers if yours are not IJ, PX, C7, T8)"
                    .into(),
            ));
        }
        for s in &self.subjects {
            if mc.calibration == CalibrationMode::Static
                && !s.trials.iter().any(|t| t.kind == TrialKind::Static && t.markers.is_some())
            {
                return Err(invalid(
                    "model.calibration",
                    format!("\"static\": subject {} has no static trial with a marker file", s.id),
                ));
            }
            if let Some(name) = &mc.calibration_trial
                && s.marker_trials().next().is_some()
                && !s.marker_trials().any(|t| &t.name == name)
            {
                return Err(invalid(
                    "model.calibration_trial",
                    format!("subject {} has no propulsion trial {name:?} with a marker file", s.id),
                ));
            }
        }
        Ok(())
    }
}

/// 1-based line of a key path in config text, looked up in its own table: the key's line when
/// it is written, else the line of the deepest table on its path that is (its `[table]` header,
/// the N-th `[[subject]]`, that subject's M-th `[[subject.trial]]`), else 0. Paths are dotted,
/// an array-of-tables element indexed from 0: `cycles.handrim.push_threshold`,
/// `subject[2].height_m`, `subject[1].trial[1].sync_event`, `ik.marker_labels.RM5`.
fn line_of_key(text: &str, key: &str) -> usize {
    use toml::de::{DeTable, DeValue};
    let Ok(doc) = DeTable::parse(text) else { return 0 };
    let line_at = |pos: usize| text[..pos.min(text.len())].matches('\n').count() + 1;
    let segments: Vec<&str> = key.split('.').collect();
    let mut table: &DeTable = doc.get_ref();
    // Start of the deepest table found so far (its header, or its key in a dotted or inline form).
    let mut deepest: Option<usize> = None;
    for (n, seg) in segments.iter().enumerate() {
        let (name, index) = match seg.strip_suffix(']').and_then(|s| s.split_once('[')) {
            Some((name, i)) => match i.parse::<usize>() {
                Ok(i) => (name, Some(i)),
                Err(_) => (*seg, None),
            },
            None => (*seg, None),
        };
        let Some((k, v)) = table.get_key_value(name) else { break };
        let (start, value) = match index {
            None => (k.span().start, v),
            Some(i) => match v.get_ref().get(i) {
                Some(e) => (e.span().start, e),
                None => break,
            },
        };
        if n + 1 == segments.len() {
            return line_at(start);
        }
        match value.get_ref() {
            DeValue::Table(t) => {
                deepest = Some(start);
                table = t;
            }
            _ => break,
        }
    }
    deepest.map_or(0, line_at)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
[preprocess]
marker_cutoff_hz = 8.0

[[subject]]
id = "S01"
sex = "male"
height_m = 1.71
mass_kg = 57.6
handle_distance_m = 0.375

  [[subject.trial]]
  name = "p1"
  kind = "propulsion"
  interface = "lever"
  markers = "raw/S01/p1.c3d"
"#;

    fn parse(t: &str) -> Result<Config, ConfigError> {
        Config::from_str_at(t, Path::new("cfg/pipeline.toml"), Path::new("cfg"))
    }

    #[test]
    fn parses_and_resolves_paths() {
        let c = parse(OK).unwrap();
        assert_eq!(c.preprocess.marker_cutoff_hz, 8.0);
        assert_eq!(c.preprocess.max_gap_s, 0.1);
        let t = &c.subjects[0].trials[0];
        assert_eq!(c.resolve(t.markers.as_ref().unwrap()), Path::new("cfg/raw/S01/p1.c3d"));
    }

    #[test]
    fn unknown_key_names_key_and_line() {
        let bad = OK.replace("marker_cutoff_hz = 8.0", "marker_cutof_hz = 8.0");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("marker_cutof_hz") && e.contains("line 3"), "{e}");
    }

    #[test]
    fn section_errors_name_the_key_and_its_line() {
        let bad = OK.replace("marker_cutoff_hz = 8.0", "marker_cutoff_hz = 8.0\nfilter_order = 3");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("`preprocess.filter_order`"), "{e}");
        let bad = format!("{OK}\n[cycles.handrim]\nsignal = \"mz\"\nmz_sign_left = 0.5\n");
        let e = parse(&bad).unwrap_err().to_string();
        let line = bad.lines().position(|l| l.starts_with("mz_sign_left")).unwrap() + 1;
        assert!(e.contains(&format!("line {line}")) && e.contains("cycles.handrim.mz_sign_left"), "{e}");
        // A key that is not written (its default fails against another key) names its table.
        let bad = format!("{OK}\n[cycles.handrim]\npush_threshold = 1.0\n");
        let e = parse(&bad).unwrap_err().to_string();
        let line = bad.lines().position(|l| l == "[cycles.handrim]").unwrap() + 1;
        assert!(e.contains(&format!("line {line}")) && e.contains("recovery_threshold"), "{e}");
    }

    #[test]
    fn implausible_value_names_key_and_line() {
        let bad = OK.replace("height_m = 1.71", "height_m = 171");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("subject[0].height_m") && e.contains("line 8"), "{e}");
    }

    /// Three subjects with two trials each, every key written in each of them.
    fn three_subjects() -> String {
        let mut t = String::from("[preprocess]\nmarker_cutoff_hz = 8.0\n");
        for s in 1..=3 {
            t += &format!(
                "\n[[subject]]\nid = \"S0{s}\"\nsex = \"female\"\nheight_m = 1.6{s}\nmass_kg = 6{s}.0\n\
                 handle_distance_m = 0.375\n"
            );
            for k in 1..=2 {
                t += &format!(
                    "\n  [[subject.trial]]\n  name = \"p{k}\"\n  kind = \"propulsion\"\n  interface = \"lever\"\n  \
                     markers = \"raw/S0{s}/p{k}.c3d\"\n  sync_event = \"sync\"\n"
                );
            }
        }
        t
    }

    /// The 1-based line of the `nth` (from 1) line of `t` that starts with `prefix` (trimmed).
    fn nth_line(t: &str, prefix: &str, nth: usize) -> usize {
        t.lines().enumerate().filter(|(_, l)| l.trim_start().starts_with(prefix)).nth(nth - 1).unwrap().0 + 1
    }

    #[test]
    fn errors_name_the_line_in_their_own_subject_and_trial() {
        let ok = three_subjects();
        assert!(parse(&ok).is_ok());
        // Subject 3's height: its own height_m line (49), not subject 1's (7).
        let bad = ok.replace("height_m = 1.63", "height_m = 16.3");
        assert_eq!(nth_line(&bad, "height_m", 3), 49);
        match parse(&bad).unwrap_err() {
            ConfigError::Invalid { line, key, .. } => assert_eq!((line, key.as_str()), (49, "subject[2].height_m")),
            e => panic!("{e}"),
        }
        // Subject 2's trial 2 gives both sync keys: that trial's sync_event line (44), not
        // subject 1's trial 1's (16).
        let mut lines: Vec<String> = ok.lines().map(String::from).collect();
        let at = nth_line(&ok, "sync_event", 4);
        lines.insert(at, "  sync_offset_s = 0.1".into());
        let bad = lines.join("\n");
        assert_eq!(at, 44);
        match parse(&bad).unwrap_err() {
            ConfigError::Invalid { line, key, .. } => {
                assert_eq!((line, key.as_str()), (44, "subject[1].trial[1].sync_event"))
            }
            e => panic!("{e}"),
        }
        // A key that is not written names its own trial's header: subject 3's trial 2 without files.
        let bad = ok.replace("  markers = \"raw/S03/p2.c3d\"\n", "");
        let header = nth_line(&bad, "[[subject.trial]]", 6);
        assert_eq!(header, 60);
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("line 60: `subject[2].trial[1].markers`"), "{e}");
        // Marker maps inside a later trial: the key in that trial's inline table.
        let bad = ok.replace(
            "  markers = \"raw/S02/p1.c3d\"\n",
            "  markers = \"raw/S02/p1.c3d\"\n  marker_labels = { STRN = \"IJ\" }\n",
        );
        let line = nth_line(&bad, "marker_labels", 1);
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains(&format!("line {line}: `subject[1].trial[0].marker_labels.STRN`")), "{e}");
    }

    #[test]
    fn marker_maps_merge_per_trial_and_use_model_names() {
        let t = OK
            .replace("[preprocess]", "[ik]\nmarker_labels = { RM3 = \"R3M\", RM5 = \"R5M\" }\n\n[preprocess]")
            .replace("  name = \"p1\"", "  name = \"p1\"\n  marker_labels = { RM3 = \"R_3M\", IJ = \"STRN\" }");
        let c = parse(&t).unwrap();
        let m = c.marker_labels(&c.subjects[0].trials[0]);
        assert_eq!((m["RM3"].as_str(), m["RM5"].as_str(), m["IJ"].as_str()), ("R_3M", "R5M", "STRN"));
        // A key that is not a model marker (the map written the wrong way round) names the key.
        let bad = t.replace("RM5 = \"R5M\"", "R5M = \"RM5\"");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("ik.marker_labels.R5M") && e.contains("not a model marker"), "{e}");
        let bad = t.replace("IJ = \"STRN\"", "STRN = \"IJ\"");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("subject[0].trial[0].marker_labels.STRN"), "{e}");
        // Cluster markers of [model.clusters] are model names too.
        let ok = bad.replace("[preprocess]", "[model.clusters]\nhumerus_r = [\"STRN\"]\n\n[preprocess]");
        assert!(parse(&ok).is_ok());
    }

    #[test]
    fn functional_calibration_needs_the_thorax_frame_and_its_trial() {
        let f = OK.replace("[preprocess]", "[model]\ncalibration = \"functional\"\n\n[preprocess]");
        let e = parse(&f).unwrap_err().to_string();
        assert!(e.contains("model.calibration") && e.contains("[ik] frame = \"thorax\""), "{e}");
        let f = f.replace("[preprocess]", "[ik]\nframe = \"thorax\"\n\n[preprocess]");
        assert!(parse(&f).is_ok());
        let t = f.replace("calibration = \"functional\"", "calibration = \"functional\"\ncalibration_trial = \"p9\"");
        let e = parse(&t).unwrap_err().to_string();
        assert!(e.contains("model.calibration_trial") && e.contains("\"p9\""), "{e}");
        assert!(parse(&t.replace("\"p9\"", "\"p1\"")).is_ok());
        // "static" needs a static trial.
        let s = OK.replace("[preprocess]", "[model]\ncalibration = \"static\"\n\n[preprocess]");
        let e = parse(&s).unwrap_err().to_string();
        assert!(e.contains("model.calibration") && e.contains("no static trial"), "{e}");
        let e = parse(&OK.replace("[preprocess]", "[model]\ncalibration = \"guess\"\n\n[preprocess]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("guess"), "{e}");
        let e = parse(&OK.replace("[preprocess]", "[model.clusters]\nhumerus = [\"RAS\"]\n\n[preprocess]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("model.clusters.humerus"), "{e}");
    }
}
