//! The subject's arm model built from the `[model]` section, the subject's body and (when there
//! is one) the static trial: de Leva (1996) segment parameters scaled to the height and mass,
//! refined by the static trial's marker means (segment lengths, thorax pose, shoulder centres,
//! marker offsets; [`super::static_refine`]); the URDF, its marker sidecar and a report of where
//! every length came from ([`build_model`]). The static trial's markers are averaged over its
//! frames by [`MarkerAccumulator`] (chunk by chunk, NaN frames skipped).
//!
//! Marker channels are matched by name (`RAC`), or by the part after the last `:` for labels with
//! a subject prefix (`S01:RAC`).

use super::AnthroError;
use super::arm_urdf::{self, ArmModelParams, MarkerOffsets};
use super::static_refine::{self, StaticMarkers};
use crate::series::{ChannelKind, Samples, TimeSeries};
use crate::settings::{SettingError, check_range};
use crate::types::Sex;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::BTreeMap;

/// The subject as the model needs it (from `[[subject]]`; SI units).
#[derive(Debug, Clone, Copy)]
pub struct Body<'a> {
    pub id: &'a str,
    pub sex: Sex,
    pub height_m: f64,
    pub mass_kg: f64,
    /// Axle-to-handle distance, m (reported).
    pub handle_distance_m: f64,
}

/// The `[model]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Refine the model from the subject's static trial when it has one (default true);
    /// false: de Leva lengths and default marker placements only.
    pub use_static_trial: bool,
    /// Lower limit of shoulder_elv in degrees (default 1.0): the shoulder's plane and
    /// rotation axes coincide at 0 (gimbal lock), the margin keeps solvers off it.
    pub shoulder_elv_margin_deg: f64,
    /// Inverse-kinematics weight of bony-landmark markers (default 1.0).
    pub landmark_weight: f64,
    /// Inverse-kinematics weight of upper-arm and forearm cluster markers (default 0.5).
    pub cluster_weight: f64,
    /// Glenohumeral centre below the acromion marker, as a fraction of the distance
    /// between the two acromion markers (default 0.17, Rab et al. 2002).
    pub shoulder_drop_frac: f64,
    /// Measured (e.g. by tape) shoulder-to-elbow-centre length in m; wins over the
    /// static trial and de Leva. Default: none.
    pub upper_arm_length_m: Option<f64>,
    /// Measured elbow-to-wrist-centre length in m. Default: none.
    pub forearm_length_m: Option<f64>,
    /// Measured wrist-centre-to-metacarpal-head-midpoint length in m. Default: none.
    pub hand_length_m: Option<f64>,
    /// Grip point in the right hand's frame in m (left: mirrored). Default: none = the
    /// metacarpal-head midpoint (0, -hand length, 0).
    pub grip_offset_m: Option<[f64; 3]>,
    /// Thorax origin (IJ) in the lab in m, used when no static trial gives it
    /// (default [0, 0, 0]).
    pub thorax_position_m: [f64; 3],
    /// Thorax orientation in the lab as URDF roll-pitch-yaw in rad, used when no static
    /// trial gives it (default [0, 0, 0]: thorax axes = lab axes).
    pub thorax_rpy_rad: [f64; 3],
    /// A static marker moving more than this (RMS distance from its mean, m) is
    /// reported in the notes (default 0.01).
    pub static_max_spread_m: f64,
    /// How the model is sized from the subject's data (default "auto"): "static" (the static
    /// trial, required), "functional" (no static trial: joint centres, breadths and cluster
    /// offsets from propulsion trials in the thorax frame, `crate::calibration`; needs
    /// `[ik] frame = "thorax"`), "none" (de Leva lengths and default placements), "auto" (the
    /// static trial when there is one, else functional when `[ik] frame = "thorax"` and a
    /// propulsion trial has the landmarks, else none).
    pub calibration: CalibrationMode,
    /// The propulsion trial functional calibration uses (default: none = all the subject's
    /// propulsion trials with markers, pooled).
    pub calibration_trial: Option<String>,
    /// Cluster markers the model does not know, by the link they ride on (`[model.clusters]
    /// humerus_r = ["RAS", "RPS", "RAI", "RPI"]`; names as in the recording unless mapped by
    /// `[ik] marker_labels`). Functional calibration places them from a first IK pass on the
    /// bony landmarks. Default: none.
    pub clusters: BTreeMap<String, Vec<String>>,
}

/// `[model] calibration`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationMode {
    #[default]
    Auto,
    Static,
    Functional,
    None,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            use_static_trial: true,
            shoulder_elv_margin_deg: 1.0,
            landmark_weight: 1.0,
            cluster_weight: 0.5,
            shoulder_drop_frac: arm_urdf::SHOULDER_DROP_FRAC,
            upper_arm_length_m: None,
            forearm_length_m: None,
            hand_length_m: None,
            grip_offset_m: None,
            thorax_position_m: [0.0; 3],
            thorax_rpy_rad: [0.0; 3],
            static_max_spread_m: 0.01,
            calibration: CalibrationMode::Auto,
            calibration_trial: None,
            clusters: BTreeMap::new(),
        }
    }
}

impl ModelConfig {
    /// Checks the section; the message names the key (`model.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let chk = |key: &str, v: f64, lo: f64, hi: f64| check_range(&format!("model.{key}"), v, lo, hi, "");
        chk("shoulder_elv_margin_deg", self.shoulder_elv_margin_deg, 0.0, 45.0)?;
        chk("landmark_weight", self.landmark_weight, 0.0, 1e6)?;
        chk("cluster_weight", self.cluster_weight, 0.0, 1e6)?;
        chk("shoulder_drop_frac", self.shoulder_drop_frac, 0.0, 1.0)?;
        for (k, v) in [
            ("upper_arm_length_m", self.upper_arm_length_m),
            ("forearm_length_m", self.forearm_length_m),
            ("hand_length_m", self.hand_length_m),
        ] {
            if let Some(v) = v {
                chk(k, v, 0.01, 1.0)?;
            }
        }
        for (k, a) in [
            ("grip_offset_m", self.grip_offset_m.unwrap_or([0.0; 3])),
            ("thorax_position_m", self.thorax_position_m),
            ("thorax_rpy_rad", self.thorax_rpy_rad),
        ] {
            for v in a {
                chk(k, v, -1e3, 1e3)?;
            }
        }
        chk("static_max_spread_m", self.static_max_spread_m, 0.0, 1e3)?;
        if self.calibration == CalibrationMode::Static && !self.use_static_trial {
            return Err(SettingError::new(
                "model.calibration",
                "\"static\" contradicts use_static_trial = false (choose one)",
            ));
        }
        if let Some(t) = &self.calibration_trial
            && t.is_empty()
        {
            return Err(SettingError::new("model.calibration_trial", "must name a propulsion trial"));
        }
        let links = arm_urdf::link_names();
        let known = arm_urdf::known_marker_names();
        let mut seen = std::collections::BTreeSet::new();
        for (link, names) in &self.clusters {
            let key = format!("model.clusters.{link}");
            if link == "world" || !links.contains(link) {
                return Err(SettingError::new(
                    key,
                    format!("no link {link:?} in the arm model (e.g. humerus_r, radius_l, hand_r)"),
                ));
            }
            for n in names {
                if n.is_empty() || !n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                    return Err(SettingError::new(key, format!("marker {n:?}: names use only A-Z a-z 0-9 _ -")));
                }
                if known.contains(n) {
                    return Err(SettingError::new(
                        key,
                        format!(
                            "{n} is one of the model's own markers (placed by the model); list only markers it does not know"
                        ),
                    ));
                }
                if !seen.insert(n.clone()) {
                    return Err(SettingError::new(key, format!("marker {n} is listed twice")));
                }
            }
        }
        Ok(())
    }
}

/// R = Rz(yaw) Ry(pitch) Rx(roll), row-major.
fn rpy_matrix(r: [f64; 3]) -> [[f64; 3]; 3] {
    let (sr, cr) = r[0].sin_cos();
    let (sp, cp) = r[1].sin_cos();
    let (sy, cy) = r[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// The arm-model parameters of a subject before any static refinement.
pub fn initial_params(body: &Body, mc: &ModelConfig) -> ArmModelParams {
    let mut p = ArmModelParams::new(body.sex, body.height_m, body.mass_kg);
    p.shoulder_elv_margin_deg = mc.shoulder_elv_margin_deg;
    p.landmark_weight = mc.landmark_weight;
    p.cluster_weight = mc.cluster_weight;
    p.shoulder_drop_frac = mc.shoulder_drop_frac;
    p.upper_arm_length_m = mc.upper_arm_length_m;
    p.forearm_length_m = mc.forearm_length_m;
    p.hand_length_m = mc.hand_length_m;
    p.grip_offset_m = mc.grip_offset_m;
    p.thorax_position_m = mc.thorax_position_m;
    p.thorax_rotation = rpy_matrix(mc.thorax_rpy_rad);
    p
}

/// Mean, RMS spread and frame count of one static marker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarkerMean {
    /// m, lab frame.
    pub mean: [f64; 3],
    /// RMS distance of the samples from the mean, m.
    pub spread_m: f64,
    /// Frames in which the marker was present.
    pub frames: usize,
}

/// Running sums of the marker channels of a series read in chunks.
#[derive(Default)]
pub struct MarkerAccumulator {
    /// name → (reference sample, Σ(x - ref), Σ|x - ref|², count); sums relative to the
    /// first sample keep the spread accurate far from the lab origin.
    sums: BTreeMap<String, ([f64; 3], [f64; 3], f64, usize)>,
    /// Rows seen.
    pub rows: usize,
}

impl MarkerAccumulator {
    /// Adds the marker channels (3-D points of kind marker) of one chunk; samples with
    /// a non-finite coordinate are skipped.
    pub fn add(&mut self, ts: &TimeSeries) {
        self.rows = self.rows.saturating_add(ts.len);
        for ch in &ts.channels {
            let Samples::Point(v) = &ch.samples else { continue };
            if ch.kind != ChannelKind::Marker {
                continue;
            }
            let name = crate::series::marker_label(&ch.name).to_string();
            for p in v.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
                let e = self.sums.entry(name.clone()).or_insert((*p, [0.0; 3], 0.0, 0));
                let d = [p[0] - e.0[0], p[1] - e.0[1], p[2] - e.0[2]];
                for (acc, dk) in e.1.iter_mut().zip(d) {
                    *acc += dk;
                }
                e.2 += d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                e.3 += 1;
            }
        }
    }

    /// Mean and spread of every marker seen in at least one frame.
    pub fn finish(&self) -> BTreeMap<String, MarkerMean> {
        self.sums
            .iter()
            .filter(|(_, s)| s.3 > 0)
            .map(|(n, (r, s, ss, c))| {
                let cf = *c as f64;
                let m = [s[0] / cf, s[1] / cf, s[2] / cf];
                let var = (ss / cf - (m[0] * m[0] + m[1] * m[1] + m[2] * m[2])).max(0.0);
                (
                    n.clone(),
                    MarkerMean { mean: [r[0] + m[0], r[1] + m[1], r[2] + m[2]], spread_m: var.sqrt(), frames: *c },
                )
            })
            .collect()
    }
}

/// Everything the stage produces for one subject, before it is written.
pub struct BuiltModel {
    pub urdf: String,
    pub markers_toml: String,
    pub report: serde_json::Value,
    pub summary: String,
}

/// A model sized by functional calibration (`crate::calibration`), handed to
/// [`build_model_from`]: the parameters and placements it estimated, every estimate with its
/// source and spread (`estimates`, JSON, goes into the report as `calibration`), and notes.
#[derive(Debug, Clone)]
pub struct Calibrated {
    /// Trials the calibration used.
    pub trials: Vec<String>,
    pub params: ArmModelParams,
    pub offsets: MarkerOffsets,
    /// Per marker name: where its placement came from.
    pub marker_sources: BTreeMap<String, String>,
    pub estimates: serde_json::Value,
    pub notes: Vec<String>,
    /// The model's world (the `frame` of the series the calibration fitted: the thorax frame).
    pub world_frame: String,
}

/// What the model is refined from.
pub enum Refinement<'a> {
    /// Nothing: de Leva lengths and default placements; the reason goes into the notes.
    None(String),
    /// The static trial: its name, marker means and frame count.
    Static { trial: &'a str, means: &'a BTreeMap<String, MarkerMean>, rows: usize },
    /// Functional calibration.
    Functional(Box<Calibrated>),
}

/// Builds the model of a subject from its config and (optionally) the static trial's
/// marker means; pure (no I/O), so it is tested directly.
pub fn build_model(
    body: &Body,
    mc: &ModelConfig,
    static_info: Option<(&str, &BTreeMap<String, MarkerMean>, usize)>,
) -> Result<BuiltModel, AnthroError> {
    let r = match static_info {
        Some((trial, means, rows)) => Refinement::Static { trial, means, rows },
        None => Refinement::None(if mc.use_static_trial {
            "no static trial with markers: de Leva lengths, configured thorax pose, default marker placements".into()
        } else {
            "static trial not used (model.use_static_trial = false): de Leva lengths, default marker placements".into()
        }),
    };
    build_model_from(body, mc, r)
}

/// Builds the model of a subject from its config and a [`Refinement`]; pure (no I/O).
pub fn build_model_from(body: &Body, mc: &ModelConfig, refinement: Refinement) -> Result<BuiltModel, AnthroError> {
    mc.validate()?;
    let start = initial_params(body, mc);
    start.validate()?;
    let mut notes: Vec<String> = Vec::new();
    let mut static_info: Option<(&str, &BTreeMap<String, MarkerMean>, usize)> = None;
    let mut calibration: Option<serde_json::Value> = None;
    let mut world_frame = crate::series::ISB_FRAME.to_string();
    let mut marker_sources: BTreeMap<String, String> = BTreeMap::new();
    let (params, offsets, refined_by) = match refinement {
        Refinement::Static { trial, means, rows } => {
            static_info = Some((trial, means, rows));
            let markers: StaticMarkers = means.iter().map(|(n, m)| (n.clone(), m.mean)).collect();
            for (n, m) in means {
                if m.spread_m > mc.static_max_spread_m {
                    notes.push(format!(
                        "static marker {n} moved: RMS {:.1} mm from its mean (limit {:.1} mm)",
                        m.spread_m * 1e3,
                        mc.static_max_spread_m * 1e3
                    ));
                }
            }
            notes.push(format!("static trial {trial}: {rows} frames, {} markers present", means.len()));
            let (p, o, n) = static_refine::refine(&markers, &start)?;
            notes.extend(n);
            (p, o, "static trial".to_string())
        }
        Refinement::Functional(c) => {
            let c = *c;
            notes.extend(c.notes);
            calibration = Some(json!({"method": "functional", "trials": c.trials, "estimates": c.estimates}));
            marker_sources = c.marker_sources;
            world_frame = c.world_frame;
            c.params.validate()?;
            (c.params, c.offsets, format!("functional calibration on {}", c.trials.join(", ")))
        }
        Refinement::None(why) => {
            notes.push(why);
            (start.clone(), MarkerOffsets::default(), String::new())
        }
    };
    let urdf = arm_urdf::arms_urdf(&params)?;
    let markers_toml = arm_urdf::arms_markers_toml(&params, &offsets)?;

    let source = |configured: Option<f64>, refined: Option<f64>| {
        if configured.is_some() {
            "config"
        } else if refined.is_some() {
            refined_by.as_str()
        } else {
            "de Leva (scaled by height)"
        }
    };
    let (ua, fa, hand) = (params.upper_arm(), params.forearm(), params.hand());
    let lengths = json!({
        "upper_arm": {"m": ua.length_m, "source": source(mc.upper_arm_length_m, params.upper_arm_length_m)},
        "forearm": {"m": fa.length_m, "source": source(mc.forearm_length_m, params.forearm_length_m)},
        "hand": {"m": hand.length_m, "source": source(mc.hand_length_m, params.hand_length_m)},
    });
    let mut markers = serde_json::Map::new();
    let set = arm_urdf::marker_set();
    let extra = offsets.markers.keys().filter(|n| !set.iter().any(|(s, _)| s == *n)).cloned();
    let names: Vec<String> = set.iter().map(|(n, _)| n.clone()).chain(extra).collect();
    for name in names {
        let (m, src) = match offsets.get(&name) {
            Some(m) => (m.clone(), marker_sources.get(&name).cloned().unwrap_or_else(|| refined_by.clone())),
            None => match arm_urdf::default_marker(&params, &name) {
                Some(m) => (m, "default (anatomical estimate)".to_string()),
                None => continue,
            },
        };
        markers.insert(name, json!({"link": m.link, "offset_m": m.offset, "weight": m.weight, "source": src}));
    }
    let measured = offsets.markers.len();
    let from = if refined_by.is_empty() { "measured".to_string() } else { format!("from the {refined_by}") };
    let from = from.replace("from the functional", "from functional");
    let summary = format!(
        "upper arm {:.3} m ({}), forearm {:.3} m ({}), hand {:.3} m ({}); {} markers, {measured} {from}",
        ua.length_m,
        source(mc.upper_arm_length_m, params.upper_arm_length_m),
        fa.length_m,
        source(mc.forearm_length_m, params.forearm_length_m),
        hand.length_m,
        source(mc.hand_length_m, params.hand_length_m),
        markers.len()
    );
    let report = json!({
        "subject": body.id,
        "sex": body.sex,
        "height_m": body.height_m,
        "mass_kg": body.mass_kg,
        "handle_distance_m": body.handle_distance_m,
        "static_trial": static_info.map(|s| s.0),
        "static_frames": static_info.map(|s| s.2),
        "world_frame": world_frame,
        "gravity_m_s2": arm_urdf::GRAVITY,
        "joints": arm_urdf::joint_names(),
        "lengths": lengths,
        "segments": {"upper_arm": ua, "forearm": fa, "hand": hand, "thorax (upper trunk, welded)": params.thorax()},
        "segment_source": "de Leva (1996) J Biomech 29(9):1223-1230, Table 4, on the lengths above",
        "params": params,
        "markers": markers,
        "static_markers": static_info.map(|s| s.1),
        "calibration": calibration,
        "notes": notes,
    });
    Ok(BuiltModel { urdf, markers_toml, report, summary })
}

/// Static markers of a known geometry, for the tests here and the model stage's.
#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::series::Channel;

    /// Static markers of a known geometry: the default model of a subject with given
    /// lengths, at q = 0, thorax turned and moved.
    pub(crate) fn known_markers(lengths: [f64; 3]) -> (ArmModelParams, BTreeMap<String, [f64; 3]>) {
        let mut t = ArmModelParams::new(Sex::Female, 1.64, 58.0);
        t.upper_arm_length_m = Some(lengths[0]);
        t.forearm_length_m = Some(lengths[1]);
        t.hand_length_m = Some(lengths[2]);
        t.thorax_position_m = [-0.4, 0.95, 0.01];
        t.thorax_rotation = rpy_matrix([0.02, 0.1, -0.05]);
        let r = t.thorax_rotation;
        let o = t.thorax_position_m;
        let to_lab = |link: &str, off: [f64; 3]| -> [f64; 3] {
            // q = 0: every link frame is parallel to the thorax; link origins are the
            // shoulder, elbow, wrist centres down the thorax -Y axis.
            let side = if link.ends_with("_r") { t.shoulder_r_m } else { t.shoulder_l_m };
            let down = match link.trim_end_matches("_r").trim_end_matches("_l") {
                "thorax" => None,
                "humerus" => Some(0.0),
                "radius" => Some(lengths[0]),
                "hand" => Some(lengths[0] + lengths[1]),
                _ => unreachable!(),
            };
            let local = match down {
                None => off,
                Some(d) => [side[0] + off[0], side[1] - d + off[1], side[2] + off[2]],
            };
            [0, 1, 2].map(|i| o[i] + (0..3).map(|j| r[i][j] * local[j]).sum::<f64>())
        };
        let m = arm_urdf::default_markers(&t)
            .markers
            .values()
            .map(|d| (d.name.clone(), to_lab(&d.link, d.offset)))
            .collect();
        (t, m)
    }

    pub(crate) fn series(markers: &BTreeMap<String, [f64; 3]>, frames: usize) -> TimeSeries {
        let mut ts = TimeSeries::new("trial", 100.0, 0.0, frames);
        for (i, (n, p)) in markers.iter().enumerate() {
            let v: Vec<[f64; 3]> = (0..frames)
                .map(|f| {
                    // Gaps come in frame pairs, so every +/- pair stays complete.
                    if (f / 2 + i) % 7 == 0 {
                        [f64::NAN; 3]
                    } else {
                        // ±1 mm alternating around the true position: the mean is exact.
                        let d = if f % 2 == 0 { 1e-3 } else { -1e-3 };
                        [p[0] + d, p[1] - d, p[2] + d]
                    }
                })
                .collect();
            ts.push(Channel::point(format!("S09:{n}"), ChannelKind::Marker, "m", "mm", v));
        }
        ts
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use super::*;
    use crate::series::Channel;

    fn body() -> Body<'static> {
        Body { id: "S09", sex: Sex::Female, height_m: 1.64, mass_kg: 58.0, handle_distance_m: 0.37 }
    }

    #[test]
    fn accumulator_ignores_nan_and_prefixes() {
        let mut acc = MarkerAccumulator::default();
        let mut ts = TimeSeries::new("trial", 100.0, 0.0, 4);
        ts.push(Channel::point(
            "Sub:RAC",
            ChannelKind::Marker,
            "m",
            "mm",
            vec![[1.0, 2.0, 3.0], [f64::NAN, 0.0, 0.0], [3.0, 2.0, 1.0], [2.0, 5.0, f64::INFINITY]],
        ));
        ts.push(Channel::scalar("angle", ChannelKind::Angle, "rad", "deg", vec![1.0; 4]));
        acc.add(&ts);
        acc.add(&ts);
        let m = acc.finish();
        assert_eq!(m.len(), 1);
        let r = m["RAC"];
        assert_eq!(r.frames, 4);
        assert_eq!(r.mean, [2.0, 2.0, 2.0]);
        // Samples ±(1, 0, -1) about the mean: RMS distance sqrt(2).
        assert!((r.spread_m - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(acc.rows, 8);
        assert_eq!(crate::series::marker_label("a:b:LM5"), "LM5");
        assert_eq!(crate::series::marker_label("RUS"), "RUS");
    }

    #[test]
    fn builds_from_static_markers() {
        let (truth, lab) = known_markers([0.29, 0.245, 0.081]);
        let mut acc = MarkerAccumulator::default();
        acc.add(&series(&lab, 50));
        let means = acc.finish();
        let b = build_model(&body(), &ModelConfig::default(), Some(("static", &means, 50))).unwrap();
        let lengths = &b.report["lengths"];
        for (k, v) in [("upper_arm", 0.29), ("forearm", 0.245), ("hand", 0.081)] {
            assert!((lengths[k]["m"].as_f64().unwrap() - v).abs() < 1e-9, "{k}");
            assert_eq!(lengths[k]["source"], "static trial");
        }
        let robot = urdf_rs::read_from_string(&b.urdf).unwrap();
        let elbow = robot.joints.iter().find(|j| j.name == "elbow_flex_l").unwrap();
        assert!((elbow.origin.xyz[1] + 0.29).abs() < 1e-9);
        let v: toml::Value = toml::from_str(&b.markers_toml).unwrap();
        assert_eq!(v["marker"].as_array().unwrap().len(), 30);
        assert_eq!(b.report["markers"]["RLE"]["source"], "static trial");
        let p: ArmModelParams = serde_json::from_value(b.report["params"].clone()).unwrap();
        assert!((p.shoulder_r_m[2] - truth.shoulder_r_m[2]).abs() < 1e-9);
        assert!(b.summary.contains("0.290 m (static trial)"), "{}", b.summary);
        // Markers moved by 1.7 mm RMS: under the 10 mm limit, no warning.
        assert!(!b.report["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("moved")));
    }

    #[test]
    fn without_static_trial_uses_de_leva_and_config() {
        let mc = ModelConfig { forearm_length_m: Some(0.25), thorax_position_m: [0.0, 1.0, 0.0], ..Default::default() };
        let b = build_model(&body(), &mc, None).unwrap();
        let l = &b.report["lengths"];
        assert_eq!(l["upper_arm"]["source"], "de Leva (scaled by height)");
        let want = crate::anthro::deleva::length_m(Sex::Female, crate::anthro::Segment::UpperArm, 1.64);
        assert!((l["upper_arm"]["m"].as_f64().unwrap() - want).abs() < 1e-12);
        assert_eq!(l["forearm"]["source"], "config");
        assert_eq!(l["forearm"]["m"], 0.25);
        assert!(b.urdf.contains("<origin xyz=\"0 1 0\" rpy=\"0 0 0\"/>"));
        assert_eq!(b.report["markers"]["RLE"]["source"], "default (anatomical estimate)");
        // A bad config value is an error naming the key.
        let mc = ModelConfig { cluster_weight: -1.0, ..Default::default() };
        assert!(build_model(&body(), &mc, None).err().unwrap().to_string().contains("model.cluster_weight"));
    }

    #[test]
    fn config_section_round_trips_and_rejects_unknown_keys() {
        let c: ModelConfig = toml::from_str("cluster_weight = 0.25\nhand_length_m = 0.08\n").unwrap();
        assert_eq!(c.cluster_weight, 0.25);
        assert_eq!(c.hand_length_m, Some(0.08));
        assert!(c.use_static_trial);
        assert!(toml::from_str::<ModelConfig>("cluster_wieght = 0.25\n").is_err());
        let text = toml::to_string(&ModelConfig::default()).unwrap();
        assert_eq!(toml::from_str::<ModelConfig>(&text).unwrap(), ModelConfig::default());
    }
}
