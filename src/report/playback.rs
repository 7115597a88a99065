//! Playback files: an MCAP file (<https://mcap.dev>) of JSON-encoded messages in Foxglove's schemas,
//! so that a trial and its simulation play back in Foxglove's 3-D panel and its joint angles plot.
//!
//! Per [`Source`] (a measured trial, or the optimizer's simulated motion), sampled at the playback
//! rate:
//! * `<topic>/scene` (`foxglove.SceneUpdate`): entity `markers` (the measured markers as spheres,
//!   when the source has them), entity `model` (the arm model posed by the source's joint angles:
//!   lines joint centre to joint centre and to the grip frames, spheres at the joint centres, the
//!   model's virtual markers as small spheres), entity `levers` (each lever pivot to handle). Every
//!   entity lives 1.5 frame periods, so a frame without data (a gap, an arm IK flagged) shows
//!   nothing rather than a stale pose.
//! * `<topic>/joint_angles` (`propel.JointAngles`, schema below): the joint angles in rad by
//!   joint name, `null` where not known, and the lever angles.
//!
//! And once, at the first time: `/tf` (`foxglove.FrameTransform`) placing the `isb` frame (every
//! entity's frame: X forward, Y up, Z right) in Foxglove's Z-up `world` by a +90° rotation about
//! X, so up is up in the viewer.
//!
//! Log and publish times are the source's own times (s → ns, trial time), so a measured trial and
//! the simulation start together. Positions in m, rounded to 0.1 mm (the files stay small; the
//! markers' own noise is larger). The SceneUpdate and FrameTransform schemas are embedded as
//! shipped in assets/foxglove (MIT, from `@foxglove/schemas`).

use super::ReportError;
use crate::dynamics::{Data, forward_kinematics};
use crate::model::Model;
use crate::series::{ChannelKind, Samples, TimeSeries};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Cursor;

/// The JSON Schema of `foxglove.SceneUpdate` (from `@foxglove/schemas` 2.1.0).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../../assets/foxglove/SceneUpdate.json");
/// The JSON Schema of `foxglove.FrameTransform` (from `@foxglove/schemas` 2.1.0).
pub const FRAME_TRANSFORM_SCHEMA: &str = include_str!("../../assets/foxglove/FrameTransform.json");
/// propel's joint-angle message: `timestamp` and `angles_rad` (joint name → rad or null).
pub const JOINT_ANGLES_SCHEMA: &str = r#"{
  "title": "propel.JointAngles",
  "description": "Joint and lever angles at one time, rad, by propel joint name (null = not known)",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999999999 }
      },
      "required": ["sec", "nsec"]
    },
    "angles_rad": {
      "type": "object",
      "additionalProperties": { "type": ["number", "null"] }
    }
  },
  "required": ["timestamp", "angles_rad"]
}"#;

/// The entity frame (ISB axes).
pub const FRAME_ID: &str = "isb";

/// One lever over time: `ends[i]` = [pivot, handle] (m, ISB) and `angle_rad[i]` (rad) at
/// `start_s + i / rate_hz`. `name` is the angle's key in the `joint_angles` messages.
#[derive(Debug, Clone)]
pub struct LeverTrack {
    pub name: String,
    pub angle_rad: Vec<f64>,
    pub rate_hz: f64,
    pub start_s: f64,
    pub ends: Vec<[[f64; 3]; 2]>,
}

/// One thing to play back: its joint angles (channels `q.<joint>` of `model`, rad), optionally
/// its measured markers (Point channels of kind Marker, m, ISB) and its levers.
pub struct Source<'a> {
    /// Topic prefix, e.g. `/measured/propulsion` or `/simulated`.
    pub topic: String,
    pub model: &'a Model,
    pub angles: &'a TimeSeries,
    pub markers: Option<&'a TimeSeries>,
    pub levers: Vec<LeverTrack>,
    /// RGBA (0–1) of the model's lines.
    pub colour: [f64; 4],
}

/// Messages written per topic.
pub type Counts = BTreeMap<String, u64>;

fn r4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

fn time(t_s: f64) -> Value {
    let ns = (t_s.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn colour(c: [f64; 4]) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

fn point(p: [f64; 3]) -> Value {
    json!({"x": r4(p[0]), "y": r4(p[1]), "z": r4(p[2])})
}

fn pose(p: [f64; 3]) -> Value {
    json!({"position": point(p), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}})
}

fn sphere(p: [f64; 3], diameter: f64, c: [f64; 4]) -> Value {
    json!({"pose": pose(p), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": colour(c)})
}

/// A LINE_LIST of `pairs` (each two points), world thickness m.
fn line_list(pairs: &[[[f64; 3]; 2]], thickness: f64, c: [f64; 4]) -> Value {
    let points: Vec<Value> = pairs.iter().flat_map(|p| [point(p[0]), point(p[1])]).collect();
    json!({
        "type": 2, "pose": pose([0.0; 3]), "thickness": thickness, "scale_invariant": false,
        "points": points, "color": colour(c), "colors": [], "indices": []
    })
}

/// A scene entity with every field the schema requires.
fn entity(t_s: f64, id: &str, lifetime_s: f64, spheres: Vec<Value>, lines: Vec<Value>) -> Value {
    json!({
        "timestamp": time(t_s), "frame_id": FRAME_ID, "id": id, "lifetime": time(lifetime_s),
        "frame_locked": false, "metadata": [], "arrows": [], "cubes": [], "spheres": spheres,
        "cylinders": [], "lines": lines, "triangles": [], "texts": [], "models": []
    })
}

/// Index of the sample nearest `t_s` in a series of `len` samples at `rate_hz` from `start_s`.
fn nearest(rate_hz: f64, start_s: f64, len: usize, t_s: f64) -> Option<usize> {
    let k = ((t_s - start_s) * rate_hz).round();
    (k >= 0.0 && (k as usize) < len).then_some(k as usize)
}

const MARKER_COLOUR: [f64; 4] = [0.902, 0.624, 0.0, 1.0];
const VIRTUAL_COLOUR: [f64; 4] = [0.8, 0.475, 0.655, 1.0];
const LEVER_COLOUR: [f64; 4] = [0.2, 0.2, 0.2, 1.0];

/// The model drawn at one pose, m: bones (segment ends), joint centres, virtual markers.
struct Pose {
    bones: Vec<[[f64; 3]; 2]>,
    centres: Vec<[f64; 3]>,
    markers: Vec<[f64; 3]>,
}

/// The model's drawing at `q` (rad, model order), or None when any joint angle is not finite.
fn posed(model: &Model, data: &mut Data, q: &[f64]) -> Option<Pose> {
    if q.iter().any(|v| !v.is_finite()) || forward_kinematics(model, data, q).is_err() {
        return None;
    }
    let at = |j: usize| {
        let t = data.o_mi[j].translation;
        [t.x, t.y, t.z]
    };
    let mut bones = Vec::new();
    let mut roots = Vec::new();
    for (i, j) in model.joints().iter().enumerate() {
        match j.parent {
            Some(p) => bones.push([at(p), at(i)]),
            None => roots.push(at(i)),
        }
    }
    // The shoulder girdle: between the arms' root joints.
    for w in roots.windows(2) {
        bones.push([w[0], w[1]]);
    }
    // Frames away from their joint centre (the grip points, the hand ends).
    for f in model.frames() {
        if let Some(j) = f.parent
            && f.placement.translation.norm() > 0.01
        {
            let p = data.o_mi[j].transform_point(&f.placement.translation);
            bones.push([at(j), [p.x, p.y, p.z]]);
        }
    }
    let centres = (0..model.joints().len()).map(at).collect();
    let virt = model
        .markers()
        .iter()
        .map(|m| {
            let p = match m.joint {
                Some(j) => data.o_mi[j].transform_point(&m.point),
                None => m.point,
            };
            [p.x, p.y, p.z]
        })
        .collect();
    Some(Pose { bones, centres, markers: virt })
}

struct Channels {
    scene: u16,
    angles: u16,
}

/// Builds the playback file: every source sampled at `rate_hz` (> 0) over its angle series' span.
/// Returns the file's bytes and the messages per topic. Errors (with the source's topic) on a
/// rate ≤ 0 or an MCAP write failure.
pub fn playback_mcap(
    sources: &[Source],
    rate_hz: f64,
    metadata: &BTreeMap<String, String>,
) -> Result<(Vec<u8>, Counts), ReportError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(ReportError::PlaybackRate(rate_hz));
    }
    let e = |what: &str, source: mcap::McapError| ReportError::Mcap { what: what.to_string(), source };
    let mut w = mcap::WriteOptions::new().profile("").create(Cursor::new(Vec::new())).map_err(|x| e("create", x))?;
    let scene_schema = w
        .add_schema("foxglove.SceneUpdate", "jsonschema", SCENE_UPDATE_SCHEMA.as_bytes())
        .map_err(|x| e("schema", x))?;
    let tf_schema = w
        .add_schema("foxglove.FrameTransform", "jsonschema", FRAME_TRANSFORM_SCHEMA.as_bytes())
        .map_err(|x| e("schema", x))?;
    let angle_schema =
        w.add_schema("propel.JointAngles", "jsonschema", JOINT_ANGLES_SCHEMA.as_bytes()).map_err(|x| e("schema", x))?;
    let none = BTreeMap::new();
    let tf = w.add_channel(tf_schema, "/tf", "json", &none).map_err(|x| e("channel", x))?;
    let mut counts = Counts::new();
    let mut seq: BTreeMap<u16, u32> = BTreeMap::new();
    let mut write = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, ch: u16, topic: &str, t_s: f64, msg: &Value| {
        let s = seq.entry(ch).or_insert(0);
        *s += 1;
        let ns = (t_s.max(0.0) * 1e9).round() as u64;
        let header = mcap::records::MessageHeader { channel_id: ch, sequence: *s, log_time: ns, publish_time: ns };
        *counts.entry(topic.to_string()).or_insert(0) += 1;
        w.write_to_known_channel(&header, msg.to_string().as_bytes()).map_err(|x| e(topic, x))
    };
    let t_first = sources.iter().map(|s| s.angles.start_s).fold(f64::INFINITY, f64::min);
    let t_first = if t_first.is_finite() { t_first } else { 0.0 };
    // Rx(+90°): ISB (Y up) in Foxglove's Z-up world.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let tf_msg = json!({
        "timestamp": time(t_first), "parent_frame_id": "world", "child_frame_id": FRAME_ID,
        "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": {"x": h, "y": 0.0, "z": 0.0, "w": h}
    });
    write(&mut w, tf, "/tf", t_first, &tf_msg)?;

    let lifetime = 1.5 / rate_hz;
    for src in sources {
        let scene_topic = format!("{}/scene", src.topic);
        let angle_topic = format!("{}/joint_angles", src.topic);
        let ch = Channels {
            scene: w.add_channel(scene_schema, &scene_topic, "json", &none).map_err(|x| e(&scene_topic, x))?,
            angles: w.add_channel(angle_schema, &angle_topic, "json", &none).map_err(|x| e(&angle_topic, x))?,
        };
        let model = src.model;
        let a = src.angles;
        let q_cols: Vec<Option<&[f64]>> = model.joints().iter().map(|j| a.scalar(&format!("q.{}", j.name))).collect();
        let markers: Vec<(&str, &[[f64; 3]])> = src
            .markers
            .map(|m| {
                m.channels
                    .iter()
                    .filter(|c| c.kind == ChannelKind::Marker)
                    .filter_map(|c| match &c.samples {
                        Samples::Point(v) => Some((c.name.as_str(), v.as_slice())),
                        Samples::Scalar(_) => None,
                    })
                    .collect()
            })
            .unwrap_or_default();
        let mut data = Data::new(model);
        let mut q = vec![f64::NAN; model.nq()];
        let n_frames = (a.duration_s() * rate_hz).floor() as usize + 1;
        for k in 0..n_frames {
            let t = a.start_s + k as f64 / rate_hz;
            let Some(i) = nearest(a.rate_hz, a.start_s, a.len, t) else { continue };
            for (qj, col) in q.iter_mut().zip(&q_cols) {
                *qj = col.and_then(|c| c.get(i).copied()).unwrap_or(f64::NAN);
            }
            let mut entities = Vec::new();
            if let (Some(m), false) = (src.markers, markers.is_empty())
                && let Some(mi) = nearest(m.rate_hz, m.start_s, m.len, t)
            {
                let spheres: Vec<Value> = markers
                    .iter()
                    .filter_map(|(_, v)| v.get(mi).filter(|p| p.iter().all(|x| x.is_finite())))
                    .map(|p| sphere(*p, 0.015, MARKER_COLOUR))
                    .collect();
                entities.push(entity(t, "markers", lifetime, spheres, Vec::new()));
            }
            if let Some(pose) = posed(model, &mut data, &q) {
                let mut spheres: Vec<Value> = pose.centres.iter().map(|p| sphere(*p, 0.025, src.colour)).collect();
                spheres.extend(pose.markers.iter().map(|p| sphere(*p, 0.008, VIRTUAL_COLOUR)));
                entities.push(entity(t, "model", lifetime, spheres, vec![line_list(&pose.bones, 0.01, src.colour)]));
            }
            let lever_lines: Vec<[[f64; 3]; 2]> = src
                .levers
                .iter()
                .filter_map(|l| nearest(l.rate_hz, l.start_s, l.ends.len(), t).and_then(|li| l.ends.get(li)))
                .filter(|e| e.iter().flatten().all(|x| x.is_finite()))
                .copied()
                .collect();
            if !lever_lines.is_empty() {
                let pivots = lever_lines.iter().map(|l| sphere(l[0], 0.03, LEVER_COLOUR)).collect();
                entities.push(entity(t, "levers", lifetime, pivots, vec![line_list(&lever_lines, 0.02, LEVER_COLOUR)]));
            }
            let msg = json!({"deletions": [], "entities": entities});
            write(&mut w, ch.scene, &scene_topic, t, &msg)?;
            let mut angles = serde_json::Map::new();
            for (j, v) in model.joints().iter().zip(&q) {
                angles.insert(j.name.clone(), if v.is_finite() { json!(v) } else { Value::Null });
            }
            for l in &src.levers {
                let x = nearest(l.rate_hz, l.start_s, l.angle_rad.len(), t)
                    .and_then(|li| l.angle_rad.get(li).copied())
                    .unwrap_or(f64::NAN);
                angles.insert(l.name.clone(), if x.is_finite() { json!(x) } else { Value::Null });
            }
            let msg = json!({"timestamp": time(t), "angles_rad": angles});
            write(&mut w, ch.angles, &angle_topic, t, &msg)?;
        }
    }
    if !metadata.is_empty() {
        let md = mcap::records::Metadata { name: "propel".into(), metadata: metadata.clone() };
        w.write_metadata(&md).map_err(|x| e("metadata", x))?;
    }
    w.finish().map_err(|x| e("finish", x))?;
    Ok((w.into_inner().into_inner(), counts))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-link planar chain: its posed bone ends are the analytic link-end positions, and the
    /// file reads back with mcap's own reader: the schemas, channels, message counts and JSON.
    #[test]
    fn posed_chain_and_file_read_back() {
        let urdf = r#"<robot name="two">
          <link name="base"/><link name="a"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
          <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
          <link name="tip"/>
          <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 1 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
          <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
          <joint name="t" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0.25 0 0"/></joint>
        </robot>"#;
        let model = crate::model::urdf::load_str(urdf, "two.urdf").unwrap();
        let mut data = Data::new(&model);
        let (q1, q2) = (0.4_f64, -0.9_f64);
        let Pose { bones, centres, .. } = posed(&model, &mut data, &[q1, q2]).unwrap();
        // Elbow at (0, 1, 0) + 0.3 (cos q1, sin q1, 0); tip 0.25 further along q1 + q2.
        let elbow = [0.3 * q1.cos(), 1.0 + 0.3 * q1.sin(), 0.0];
        let tip = [elbow[0] + 0.25 * (q1 + q2).cos(), elbow[1] + 0.25 * (q1 + q2).sin(), 0.0];
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(centres[0], [0.0, 1.0, 0.0]) && close(centres[1], elbow));
        assert!(bones.iter().any(|b| close(b[0], centres[0]) && close(b[1], elbow)));
        assert!(bones.iter().any(|b| close(b[0], elbow) && close(b[1], tip)), "{bones:?}");
        assert!(posed(&model, &mut data, &[f64::NAN, 0.0]).is_none());

        let mut angles = TimeSeries::new("sim", 100.0, 0.0, 101);
        let ramp: Vec<f64> = (0..101).map(|i| i as f64 * 0.01).collect();
        angles.push(crate::series::Channel::scalar("q.j1", ChannelKind::Angle, "rad", "rad", ramp.clone()));
        angles.push(crate::series::Channel::scalar("q.j2", ChannelKind::Angle, "rad", "rad", vec![0.0; 101]));
        let lever = LeverTrack {
            name: "lever_angle_r".into(),
            angle_rad: vec![0.1; 101],
            rate_hz: 100.0,
            start_s: 0.0,
            ends: vec![[[0.0, 0.3, 0.2], [0.0, 0.7, 0.2]]; 101],
        };
        let src = Source {
            topic: "/simulated".into(),
            model: &model,
            angles: &angles,
            markers: None,
            levers: vec![lever],
            colour: [0.0, 0.447, 0.698, 1.0],
        };
        let (bytes, counts) = playback_mcap(&[src], 20.0, &BTreeMap::new()).unwrap();
        // 1 s at 20 Hz: frames at 0, 0.05, ..., 1.0.
        assert_eq!(counts["/simulated/scene"], 21);
        assert_eq!(counts["/simulated/joint_angles"], 21);
        assert_eq!(counts["/tf"], 1);
        let mut n = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            if m.channel.topic == "/simulated/joint_angles" {
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "propel.JointAngles");
                let t = m.log_time as f64 * 1e-9;
                // The ramp q1 = t (rad), sampled at the frame times.
                assert!((v["angles_rad"]["j1"].as_f64().unwrap() - t).abs() < 1e-9, "{v}");
                n += 1;
            }
            if m.channel.topic == "/simulated/scene" {
                assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "jsonschema");
                assert_eq!(v["entities"].as_array().unwrap().len(), 2, "model and levers");
            }
        }
        assert_eq!(n, 21);
        assert!(playback_mcap(&[], 0.0, &BTreeMap::new()).is_err());
    }
}
