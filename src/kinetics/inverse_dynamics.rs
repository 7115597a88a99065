//! Joint torques of a recorded trial by inverse dynamics with the measured load at the hands
//! (the paper's measured-load inverse dynamics): [`inverse_dynamics`] (lever) and
//! [`inverse_dynamics_with`] (lever, handrim or none: [`LoadInput`]), one RNEA loop for all.
//!
//! 1. joint angles `q.<joint>` (rad; one scalar channel per model joint, NaN where IK flagged a
//!    frame);
//! 2. velocities and accelerations by [`super::derivatives`]: zero-lag Butterworth low-pass of the
//!    angles ([`IdConfig::cutoff_hz`], [`IdConfig::filter_order`]), then central differences, each
//!    NaN-free segment on its own. The *filtered* angles enter the dynamics too (the state is
//!    consistent with its derivatives) and are returned;
//! 3. the hand loads by [`super::lever_load`] from the lever sensor series (`force`, `moment` in
//!    the lever sensor frame, `lever_angle`, on the angles' time base), less the sensor's
//!    configured zero offset ([`IdConfig::sensor_force_offset_n`], default none): the measured
//!    lever is the trial's force side (or the force file's `side`); the other hand gets the mirror
//!    image ([`UnmeasuredSide::Mirror`], symmetric bilateral propulsion, the paper's assumption) or
//!    no load ([`UnmeasuredSide::NoLoad`]);
//!    For a handrim trial ([`LoadInput::Handrim`], [`HandrimInput`]) the load comes from the
//!    instrumented wheel by [`super::handrim_load`]: per frame, the SmartWheel's hub-frame force
//!    and moment, the wheel (hub and chair axes in the model's world) and the hand point (a hand
//!    marker, else the model's grip point by forward kinematics) give the hand's load on the rim
//!    at its contact point (the hand point projected on the rim circle); it is moved to the
//!    model's grip point (`M_grip = M_c + (c − grip) × F`), so the RNEA below is the same. The
//!    unmeasured hand gets the mirror image (contact point and load mirrored in the world's
//!    sagittal plane) or nothing, as for the lever;
//! 4. torques by RNEA ([`crate::dynamics::rnea::rnea`]) on the subject's model with the lever's
//!    reaction on each hand, `ExternalWrench::at_frame(grip_r | grip_l, −f, −m)`: the wrench
//!    applied TO the hand is minus the load the hand applies to the handle, at the model's grip
//!    frame.
//!
//! Missing data: a joint's torque at a frame is NaN when any angle, velocity or acceleration of
//! its kinematic tree (one arm on the fixed thorax) or the load on a hand of that tree is NaN at
//! that frame; the other arm keeps its torques. Nothing is interpolated here. Without a load
//! series the torques are those without external load, said in the metadata and the report.
//!
//! Output channels: `tau.<joint>` N·m, `q.<joint>` rad (filtered), `qd.<joint>` rad/s,
//! `qdd.<joint>` rad/s², `hand_force_r`/`_l` N and `hand_moment_r`/`_l` N·m about the model's grip
//! point (world axes, the load the hand applies to the lever or rim; NaN where none is known),
//! for a handrim trial also `hand_point_r`/`_l` (the contact point on the rim, world, m), the
//! angles' events and provenance; and a report (JSON: load source per side, NaN frames,
//! per-joint torque range).

use super::KineticsError;
use super::derivatives::{DerivativeMethod, differentiate};
use super::handrim_load::{HandrimConfig, RimContact, RimGeometry, Wheel, handrim_load};
use super::lever_load::{HandLoad, LeftSensorFrame, LeverGeometry, hand_load};
use crate::dynamics::{Data, ExternalWrench, kinematics::frames_forward_kinematics, rnea::rnea};
use crate::model::Model;
use crate::series::{Channel, ChannelKind, Event, Samples, TimeSeries};
use crate::settings::SettingError;
use crate::types::Side;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::json;

/// Grip frames of the two hands in the model ([`crate::anthro::arm_urdf`]).
pub const GRIP_FRAMES: [(Side, &str); 2] = [(Side::Right, "grip_r"), (Side::Left, "grip_l")];

/// What the hand that has no sensor applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum UnmeasuredSide {
    /// The mirror image of the measured hand's load (symmetric bilateral propulsion).
    #[default]
    #[serde(rename = "mirror")]
    Mirror,
    /// No load on that hand.
    #[serde(rename = "none")]
    NoLoad,
}

/// Which external load enters the dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ExternalLoad {
    /// The lever sensor's load (when the trial has a force file).
    #[default]
    #[serde(rename = "measured")]
    Measured,
    /// None: torques of the free arms (gravity and inertia only).
    #[serde(rename = "none")]
    NoLoad,
}

/// The `[id]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IdConfig {
    /// −3 dB point (Hz) of the zero-lag Butterworth low-pass applied to the joint angles before
    /// differentiation (default 6.0); 0 = no filter.
    pub cutoff_hz: f64,
    /// Butterworth order per pass, even, 2..=32 (default 2: 4th order after both passes).
    pub filter_order: usize,
    /// Load on the hand without a sensor: "mirror" (default: the measured hand's load mirrored,
    /// symmetric bilateral propulsion) or "none".
    pub unmeasured_side: UnmeasuredSide,
    /// Vector from the lever sensor origin to the grip point, m, lever sensor frame
    /// (default [0.05, 0, 0]: 0.05 m along the lever towards the handle).
    pub sensor_to_grip_m: [f64; 3],
    /// "measured" (default: the lever sensor's load) or "none" (no external load).
    pub external_load: ExternalLoad,
    /// Frame of a left lever's sensor: "shared" (default: the lever-force CSV format's frame,
    /// the same right-handed axes as the right lever) or "mirrored" (the right frame's mirror
    /// image; see [`crate::kinetics::lever_load`]).
    pub left_sensor_frame: LeftSensorFrame,
    /// The lever sensor's zero offset: its force reading (N, lever sensor frame) with the lever
    /// unloaded, subtracted from every force sample (default [0, 0, 0]: the readings are taken
    /// as zeroed). For a known constant offset, e.g. from the sensor's zeroing before the trial.
    pub sensor_force_offset_n: [f64; 3],
    /// The sensor's moment reading (N·m, about the sensor origin, lever sensor frame) with the
    /// lever unloaded, subtracted from every moment sample (default [0, 0, 0]).
    pub sensor_moment_offset_nm: [f64; 3],
    /// Handrim (SmartWheel) trials: rim radius, axle and hand markers, the chair frame without
    /// axle markers, the hub-frame conventions per side (`[id.handrim]`, see [`HandrimConfig`]).
    pub handrim: HandrimConfig,
}

impl Default for IdConfig {
    fn default() -> Self {
        IdConfig {
            cutoff_hz: 6.0,
            filter_order: 2,
            unmeasured_side: UnmeasuredSide::Mirror,
            sensor_to_grip_m: [0.05, 0.0, 0.0],
            external_load: ExternalLoad::Measured,
            left_sensor_frame: LeftSensorFrame::Shared,
            sensor_force_offset_n: [0.0; 3],
            sensor_moment_offset_nm: [0.0; 3],
            handrim: HandrimConfig::default(),
        }
    }
}

impl IdConfig {
    /// Checks the section; the message names the key (`id.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        if !(self.cutoff_hz.is_finite() && (0.0..=1e4).contains(&self.cutoff_hz)) {
            return Err(SettingError::new(
                "id.cutoff_hz",
                format!("{} must be 0 (no filter) or a frequency up to 1e4 Hz", self.cutoff_hz),
            ));
        }
        let max = crate::signal::butterworth::MAX_ORDER;
        if !(2..=max).contains(&self.filter_order) || !self.filter_order.is_multiple_of(2) {
            return Err(SettingError::new(
                "id.filter_order",
                format!("{} must be even and within 2..{max}", self.filter_order),
            ));
        }
        if let Some(v) = self.sensor_to_grip_m.iter().find(|v| !(v.is_finite() && v.abs() <= 1.0)) {
            return Err(SettingError::new(
                "id.sensor_to_grip_m",
                format!("component {v} must be finite and within -1..1 m"),
            ));
        }
        for (key, a, lim) in [
            ("sensor_force_offset_n", self.sensor_force_offset_n, 1e4),
            ("sensor_moment_offset_nm", self.sensor_moment_offset_nm, 1e3),
        ] {
            if let Some(v) = a.iter().find(|v| !(v.is_finite() && v.abs() <= lim)) {
                return Err(SettingError::new(
                    format!("id.{key}"),
                    format!("component {v} must be finite and within -{lim}..{lim}"),
                ));
            }
        }
        self.handrim.validate()
    }

    /// The derivative method of this config.
    pub fn derivative_method(&self) -> DerivativeMethod {
        DerivativeMethod { cutoff_hz: self.cutoff_hz, order: self.filter_order }
    }

    /// The lever geometry of this config.
    pub fn lever_geometry(&self) -> LeverGeometry {
        LeverGeometry { sensor_to_grip_m: self.sensor_to_grip_m, left_frame: self.left_sensor_frame }
    }
}

/// Scalar channel `name` of `ts` with `ts.len` samples, else an error naming it (`what`: the
/// series' role).
fn scalar<'a>(ts: &'a TimeSeries, name: &str, what: &'static str) -> Result<&'a [f64], KineticsError> {
    match ts.scalar(name) {
        Some(v) if v.len() == ts.len => Ok(v),
        _ if ts.channel(name).is_some() => {
            Err(KineticsError::WrongChannel { what, name: name.into(), kind: "scalar", len: ts.len })
        }
        _ => Err(KineticsError::NoChannel { what, name: name.into() }),
    }
}

/// 3-D channel `name` of `ts` with `ts.len` samples, else an error naming it.
fn point<'a>(ts: &'a TimeSeries, name: &str, what: &'static str) -> Result<&'a [[f64; 3]], KineticsError> {
    match ts.point(name) {
        Some(v) if v.len() == ts.len => Ok(v),
        _ if ts.channel(name).is_some() => {
            Err(KineticsError::WrongChannel { what, name: name.into(), kind: "3-D", len: ts.len })
        }
        _ => Err(KineticsError::NoChannel { what, name: name.into() }),
    }
}

/// Where each hand's load comes from, for the metadata and report.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    Measured,
    MeasuredRim,
    Mirrored(Side),
    Unmeasured,
    NoRecording,
    Disabled,
}

impl Source {
    fn describe(self, side: Side) -> String {
        match self {
            Source::Measured => format!("measured: {} lever sensor", side.name()),
            Source::MeasuredRim => format!(
                "measured: {} SmartWheel (hub load moved to the hand's contact point on the rim, then to the grip point)",
                side.name()
            ),
            Source::Mirrored(from) => format!(
                "mirror of the measured {} hand's load (id.unmeasured_side = \"mirror\": symmetric bilateral \
                 propulsion assumed)",
                from.name()
            ),
            Source::Unmeasured => "none: no sensor on this lever and id.unmeasured_side = \"none\"".into(),
            Source::NoRecording => "none: the trial has no hand-force recording; torques without external load".into(),
            Source::Disabled => "none: id.external_load = \"none\"; torques without external load".into(),
        }
    }
    fn applied(self) -> bool {
        matches!(self, Source::Measured | Source::MeasuredRim | Source::Mirrored(_))
    }
}

/// Root joint (the tree) of every joint.
fn trees(model: &Model) -> (Vec<usize>, usize) {
    let joints = model.joints();
    let mut root_of = vec![0; joints.len()];
    let mut roots: Vec<usize> = Vec::new();
    let mut tree = vec![0; joints.len()];
    for (i, r) in root_of.iter_mut().enumerate() {
        let mut k = i;
        // Parents form a tree (checked by Model::new); the bound guards the walk anyway.
        for _ in 0..=joints.len() {
            match joints.get(k).and_then(|j| j.parent) {
                Some(p) => k = p,
                None => break,
            }
        }
        *r = k;
    }
    for (i, r) in root_of.iter().enumerate() {
        let id = match roots.iter().position(|x| x == r) {
            Some(p) => p,
            None => {
                roots.push(*r);
                roots.len() - 1
            }
        };
        tree[i] = id;
    }
    (tree, roots.len())
}

pub fn minmax(v: &[f64]) -> (Option<f64>, Option<f64>, usize) {
    let mut lo: Option<f64> = None;
    let mut hi: Option<f64> = None;
    let mut nan = 0;
    for &x in v {
        if x.is_finite() {
            lo = Some(lo.map_or(x, |l| l.min(x)));
            hi = Some(hi.map_or(x, |h| h.max(x)));
        } else {
            nan += 1;
        }
    }
    (lo, hi, nan)
}

/// Inverse dynamics of one trial.
///
/// * `model`: the subject's model, gravity as it should act (see [`crate::model::urdf::load_isb_model`]); it must have
///   the grip frames [`GRIP_FRAMES`] of every hand that gets a load.
/// * `q`: joint angles, one scalar channel `q.<joint>` (rad) per model joint, NaN = missing;
///   its time base (rate, start, length) is the output's.
/// * `loads`: the preprocess output with `force` (N), `moment` (N·m about the sensor origin),
///   both 3-D in the lever sensor frame, and `lever_angle` (rad), on the same time base as `q`;
///   None = the trial has no hand-force recording (torques without external load).
/// * `force_side`: which lever the sensor is on; when None, the `lever.side` (or `side`) entry
///   of `loads.meta` is used.
///
/// Returns the output series (see the module docs) and the report (JSON).
pub fn inverse_dynamics(
    model: &Model,
    q: &TimeSeries,
    loads: Option<&TimeSeries>,
    force_side: Option<Side>,
    cfg: &IdConfig,
) -> Result<(TimeSeries, serde_json::Value), KineticsError> {
    let input = match loads {
        Some(series) => LoadInput::Lever { series, side: force_side },
        None => LoadInput::None,
    };
    inverse_dynamics_with(model, q, input, cfg)
}

/// The hand-load recording of a trial, for [`inverse_dynamics_with`].
#[derive(Debug, Clone, Copy)]
pub enum LoadInput<'a> {
    /// No hand-force recording: torques without external load.
    None,
    /// The lever sensor series (see [`inverse_dynamics`]) and the lever's side (None: the
    /// series' `lever.side`/`side` metadata).
    Lever { series: &'a TimeSeries, side: Option<Side> },
    /// An instrumented wheel, already in the model's world per frame.
    Handrim(&'a HandrimInput),
}

/// One instrumented wheel's recording on the angles' time base (one entry per frame, NaN =
/// missing), everything but the hub-frame load in the model's world (m).
#[derive(Debug, Clone, PartialEq)]
pub struct HandrimInput {
    /// The wheel's side.
    pub side: Side,
    /// Force (N) and moment (N·m about the hub) the hand applies to the rim, hub frame.
    pub force_hub: Vec<[f64; 3]>,
    pub moment_hub: Vec<[f64; 3]>,
    /// Axle centre of this wheel, world, m.
    pub hub: Vec<[f64; 3]>,
    /// Chair axes in the world (columns X forward, Y up, Z right).
    pub axes: Vec<Matrix3<f64>>,
    /// The hand point projected on the rim (a hand marker), world, m; NaN: the model's grip
    /// point of that side (forward kinematics) is used instead.
    pub hand: Vec<[f64; 3]>,
    /// Rim radius and hub-frame convention of this wheel.
    pub geometry: RimGeometry,
}

impl HandrimInput {
    fn check_len(&self, n: usize) -> Result<(), KineticsError> {
        let lens = [
            ("force", self.force_hub.len()),
            ("moment", self.moment_hub.len()),
            ("axle", self.hub.len()),
            ("chair axes", self.axes.len()),
            ("hand point", self.hand.len()),
        ];
        match lens.iter().find(|(_, l)| *l != n) {
            Some((what, l)) => Err(KineticsError::HandrimLength { what, len: *l, frames: n }),
            None => Ok(()),
        }
    }
}

fn finite3(p: &[f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// [`inverse_dynamics`] with the hand loads from any [`LoadInput`]: the same kinematics,
/// RNEA loop, missing-data rule and outputs; a handrim load also writes `hand_point_r`/`_l`.
pub fn inverse_dynamics_with(
    model: &Model,
    q: &TimeSeries,
    input: LoadInput<'_>,
    cfg: &IdConfig,
) -> Result<(TimeSeries, serde_json::Value), KineticsError> {
    cfg.validate()?;
    let n = q.len;
    let nq = model.nq();
    let rate = q.rate_hz;
    let method = cfg.derivative_method();
    let names: Vec<String> = model.joint_names().map(str::to_string).collect();

    // Kinematics: filtered q, qd, qdd per joint.
    let mut qf = Vec::with_capacity(nq);
    let mut qd = Vec::with_capacity(nq);
    let mut qdd = Vec::with_capacity(nq);
    for name in &names {
        let x = scalar(q, &format!("q.{name}"), "joint angles")?;
        let d = differentiate(x, rate, &method)
            .map_err(|source| KineticsError::Derivative { joint: name.clone(), source })?;
        qf.push(d.x);
        qd.push(d.xd);
        qdd.push(d.xdd);
    }

    // Loads per hand.
    let mut notes: Vec<String> = Vec::new();
    let mut sources = [(Side::Right, Source::NoRecording), (Side::Left, Source::NoRecording)];
    let mut hand: [Vec<HandLoad>; 2] = [Vec::new(), Vec::new()];
    // Handrim: the input, the measured hand's index and whether the other one is mirrored.
    let mut rim: Option<(&HandrimInput, usize, Option<usize>)> = None;
    let mut points: [Vec<[f64; 3]>; 2] = [Vec::new(), Vec::new()];
    let loads = match input {
        LoadInput::Lever { series, .. } => Some(series),
        _ => None,
    };
    let force_side = match input {
        LoadInput::Lever { side, .. } => side,
        _ => None,
    };
    match (input, cfg.external_load) {
        (_, ExternalLoad::NoLoad) => {
            sources = [(Side::Right, Source::Disabled), (Side::Left, Source::Disabled)];
        }
        (LoadInput::None, ExternalLoad::Measured) => {}
        (LoadInput::Handrim(h), ExternalLoad::Measured) => {
            h.check_len(n)?;
            let (mi, oi) = if h.side == Side::Right { (0, 1) } else { (1, 0) };
            hand[mi] = vec![HandLoad::NAN; n];
            points[mi] = vec![[f64::NAN; 3]; n];
            sources[mi] = (h.side, Source::MeasuredRim);
            let mirror = match cfg.unmeasured_side {
                UnmeasuredSide::Mirror => {
                    hand[oi] = vec![HandLoad::NAN; n];
                    points[oi] = vec![[f64::NAN; 3]; n];
                    sources[oi] = (h.side.other(), Source::Mirrored(h.side));
                    Some(oi)
                }
                UnmeasuredSide::NoLoad => {
                    sources[oi] = (h.side.other(), Source::Unmeasured);
                    None
                }
            };
            rim = Some((h, mi, mirror));
        }
        (LoadInput::Lever { series: l, .. }, ExternalLoad::Measured) => {
            let same_rate = (l.rate_hz - rate).abs() <= 1e-9 * rate.abs().max(1.0);
            let same_start = (l.start_s - q.start_s).abs() <= 0.5 / rate.abs().max(1e-9);
            if l.len != n || !same_rate || !same_start {
                return Err(KineticsError::TimeBases {
                    loads: (l.len, l.rate_hz, l.start_s),
                    angles: (n, rate, q.start_s),
                });
            }
            let file_side = l.meta.get("lever.side").or_else(|| l.meta.get("side")).and_then(|s| Side::from_name(s));
            let side = match (force_side, file_side) {
                (Some(s), Some(f)) if s != f => {
                    notes.push(format!(
                        "force_side = {} (config) used although the force file says side: {}",
                        s.name(),
                        f.name()
                    ));
                    s
                }
                (Some(s), _) | (None, Some(s)) => s,
                (None, None) => return Err(KineticsError::NoForceSide),
            };
            let f = point(l, "force", "hand loads")?;
            let m = point(l, "moment", "hand loads")?;
            let th = scalar(l, "lever_angle", "hand loads")?;
            let geom = cfg.lever_geometry();
            let (fo, mo) = (cfg.sensor_force_offset_n, cfg.sensor_moment_offset_nm);
            let measured: Vec<HandLoad> = (0..n)
                .map(|i| {
                    let fs = [0, 1, 2].map(|k| f[i][k] - fo[k]);
                    let ms = [0, 1, 2].map(|k| m[i][k] - mo[k]);
                    finite_or_nan(&hand_load(fs, ms, th[i], side, &geom))
                })
                .collect();
            let (mi, oi) = if side == Side::Right { (0, 1) } else { (1, 0) };
            match cfg.unmeasured_side {
                UnmeasuredSide::Mirror => {
                    hand[oi] = measured.iter().map(HandLoad::mirrored).collect();
                    sources[oi] = (side.other(), Source::Mirrored(side));
                }
                UnmeasuredSide::NoLoad => sources[oi] = (side.other(), Source::Unmeasured),
            }
            hand[mi] = measured;
            sources[mi] = (side, Source::Measured);
        }
    }

    // Grip frames and the tree each load acts on.
    let (tree, n_trees) = trees(model);
    let mut applied: Vec<(usize, Option<usize>, usize)> = Vec::new(); // (frame, tree, hand index)
    let mut grip_of: [Option<usize>; 2] = [None, None];
    for (k, (side, src)) in sources.iter().enumerate() {
        if !src.applied() {
            continue;
        }
        let fname = GRIP_FRAMES.iter().find(|g| g.0 == *side).map(|g| g.1).unwrap_or("grip");
        let frame = model
            .frame_index(fname)
            .ok_or_else(|| KineticsError::NoGripFrame { frame: fname.to_string(), side: *side })?;
        let t = model.frames().get(frame).and_then(|f| f.parent).and_then(|j| tree.get(j).copied());
        applied.push((frame, t, k));
        grip_of[k] = Some(frame);
    }

    // Per-frame RNEA: one Data, buffers allocated once.
    let mut data = Data::new(model);
    let (mut qb, mut qdb, mut qddb) = (vec![0.0; nq], vec![0.0; nq], vec![0.0; nq]);
    let mut bad = vec![false; n_trees];
    let mut wrenches: Vec<ExternalWrench> = Vec::with_capacity(applied.len());
    let mut tau: Vec<Vec<f64>> = (0..nq).map(|_| vec![f64::NAN; n]).collect();
    let mut nan_frames = 0usize;
    for i in 0..n {
        bad.fill(false);
        for j in 0..nq {
            let (a, b, c) = (qf[j][i], qd[j][i], qdd[j][i]);
            if a.is_finite() && b.is_finite() && c.is_finite() {
                (qb[j], qdb[j], qddb[j]) = (a, b, c);
            } else {
                (qb[j], qdb[j], qddb[j]) = (0.0, 0.0, 0.0);
                bad[tree[j]] = true;
            }
        }
        if let Some((h, mi, mirror)) = rim {
            // The grip points at this frame's (filtered) angles; the load moved to them.
            frames_forward_kinematics(model, &mut data, &qb)?;
            let grip = |k: usize| grip_of[k].and_then(|f| data.o_mf.get(f)).map(|p| p.translation);
            let (gm, go) = (grip(mi), mirror.and_then(grip));
            let hand_pt = if finite3(&h.hand[i]) { Some(Vector3::from(h.hand[i])) } else { gm };
            let wheel = Wheel { hub: Vector3::from(h.hub[i]), axes: h.axes[i] };
            let rc = match hand_pt {
                Some(p) => handrim_load(h.force_hub[i], h.moment_hub[i], &wheel, h.side, &h.geometry, p),
                None => RimContact::NAN,
            };
            if let (true, Some(g)) = (rc.is_finite(), gm) {
                hand[mi][i] = finite_or_nan(&rc.moment_about(g));
                points[mi][i] = rc.point;
                if let (Some(oi), Some(g)) = (mirror, go) {
                    let m = rc.mirrored();
                    hand[oi][i] = finite_or_nan(&m.moment_about(g));
                    points[oi][i] = m.point;
                }
            }
        }
        wrenches.clear();
        for &(frame, t, k) in &applied {
            let l = hand[k].get(i).copied().unwrap_or(HandLoad::NAN);
            if l.is_finite() {
                wrenches.push(ExternalWrench::at_frame(frame, -Vector3::from(l.force), -Vector3::from(l.moment)));
            } else if let Some(t) = t {
                bad[t] = true;
            }
        }
        let tq = rnea(model, &mut data, &qb, &qdb, &qddb, &wrenches)?;
        let mut any = false;
        for j in 0..nq {
            if bad[tree[j]] {
                any = true;
            } else {
                tau[j][i] = tq[j];
            }
        }
        nan_frames += usize::from(any);
    }

    // Output series.
    let mut out = TimeSeries::new("id", rate, q.start_s, n);
    for (j, name) in names.iter().enumerate() {
        out.push(Channel::scalar(
            format!("tau.{name}"),
            ChannelKind::Moment,
            "N·m",
            "N·m",
            std::mem::take(&mut tau[j]),
        ));
    }
    for (j, name) in names.iter().enumerate() {
        out.push(Channel::scalar(format!("q.{name}"), ChannelKind::Angle, "rad", "rad", std::mem::take(&mut qf[j])));
    }
    for (j, name) in names.iter().enumerate() {
        let v = std::mem::take(&mut qd[j]);
        out.push(Channel::scalar(format!("qd.{name}"), ChannelKind::AngularVelocity, "rad/s", "rad/s", v));
    }
    for (j, name) in names.iter().enumerate() {
        let v = std::mem::take(&mut qdd[j]);
        out.push(Channel::scalar(format!("qdd.{name}"), ChannelKind::Other, "rad/s²", "rad/s²", v));
    }
    let mut load_json = serde_json::Map::new();
    for (k, (side, src)) in sources.iter().enumerate() {
        let (f, m): (Vec<[f64; 3]>, Vec<[f64; 3]>) = if src.applied() {
            hand[k].iter().map(|h| (h.force, h.moment)).unzip()
        } else {
            (vec![[f64::NAN; 3]; n], vec![[f64::NAN; 3]; n])
        };
        let missing = if src.applied() { hand[k].iter().filter(|h| !h.is_finite()).count() } else { n };
        out.push(Channel::point(format!("hand_force_{}", side.letter()), ChannelKind::Force, "N", "N", f));
        out.push(Channel::point(format!("hand_moment_{}", side.letter()), ChannelKind::Moment, "N·m", "N·m", m));
        if rim.is_some() {
            let p = if points[k].len() == n { std::mem::take(&mut points[k]) } else { vec![[f64::NAN; 3]; n] };
            out.push(Channel::point(format!("hand_point_{}", side.letter()), ChannelKind::Other, "m", "m", p));
        }
        let text = src.describe(*side);
        out.meta.insert(format!("id.load_{}", side.name()), text.clone());
        out.provenance.push(format!("id: {} hand load: {text}", side.name()));
        load_json.insert(
            side.name().into(),
            json!({"source": text, "applied": src.applied(), "frames_without_load": missing}),
        );
    }
    let mut events: Vec<Event> = q.events.clone();
    for e in loads.map(|l| l.events.as_slice()).unwrap_or(&[]) {
        if !events.iter().any(|x| x.name == e.name && (x.time_s - e.time_s).abs() < 1e-9) {
            events.push(e.clone());
        }
    }
    events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    out.events = events;
    let mut prov: Vec<String> = q.provenance.iter().map(|p| format!("[q] {p}")).collect();
    prov.push(format!("id: derivatives: {}", method.describe()));
    match rim {
        Some((h, _, _)) => prov.push(format!(
            "id: filtered angles enter the dynamics; RNEA with gravity {:?} m/s², the rim's reaction on the \
             hands: {} SmartWheel hub load (hub axes {}, hub angle {:.1} deg) moved to the contact point on a \
             {} m rim, then to the model's grip frames",
            <[f64; 3]>::from(model.gravity()),
            h.side.name(),
            h.geometry.hub_axes.as_str(),
            h.geometry.hub_angle_rad.to_degrees(),
            h.geometry.radius_m
        )),
        None => prov.push(format!(
            "id: filtered angles enter the dynamics; RNEA with gravity {:?} m/s², lever reaction on the hands at \
             the model's grip frames (sensor-to-grip {:?} m in the lever frame, left sensor frame {})",
            <[f64; 3]>::from(model.gravity()),
            cfg.sensor_to_grip_m,
            cfg.left_sensor_frame.as_str()
        )),
    }
    if sources.iter().any(|(_, s)| *s == Source::Measured) {
        prov.push(format!(
            "id: lever sensor zero offset subtracted: force {:?} N, moment {:?} N·m (lever sensor frame)",
            cfg.sensor_force_offset_n, cfg.sensor_moment_offset_nm
        ));
    }
    prov.push(format!(
        "id: NaN torques where an arm's angle/velocity/acceleration or hand load is missing: {nan_frames} of {n} frames"
    ));
    prov.extend(notes.iter().map(|n| format!("id: note: {n}")));
    prov.append(&mut out.provenance);
    out.provenance = prov;
    out.meta.insert("id.derivatives".into(), method.describe());
    out.meta.insert("id.gravity_m_s2".into(), format!("{:?}", <[f64; 3]>::from(model.gravity())));

    let mut joints = serde_json::Map::new();
    for name in &names {
        let v = match out.channel(&format!("tau.{name}")).map(|c| &c.samples) {
            Some(Samples::Scalar(v)) => v.as_slice(),
            _ => &[],
        };
        let (lo, hi, nan) = minmax(v);
        joints.insert(name.clone(), json!({"tau_min_nm": lo, "tau_max_nm": hi, "nan_frames": nan}));
    }
    let report = json!({
        "frames": n,
        "rate_hz": rate,
        "start_s": q.start_s,
        "derivatives": method.describe(),
        "gravity_m_s2": <[f64; 3]>::from(model.gravity()),
        "load": load_json,
        "frames_with_nan_torques": nan_frames,
        "joints": joints,
        "notes": notes,
        "config": cfg,
    });
    Ok((out, report))
}

fn finite_or_nan(h: &HandLoad) -> HandLoad {
    if h.is_finite() { *h } else { HandLoad::NAN }
}

/// Two pendulum "arms" and their series, for the tests here and the id stage's.
#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::model::GRAVITY_ISB;

    /// Two one-joint "arms" on a fixed base (ISB: Y up), each a point mass m at distance l
    /// below its pivot, swinging about +Z, with a grip frame at the mass.
    pub(crate) fn two_pendulums_urdf(m: f64, l: f64) -> String {
        let arm = |s: &str, z: f64| {
            format!(
                r#"<joint name="j_{s}" type="revolute"><parent link="base"/><child link="link_{s}"/><origin xyz="0 0 {z}"/><axis xyz="0 0 1"/><limit lower="-3.2" upper="3.2" effort="100" velocity="10"/></joint>
  <link name="link_{s}"><inertial><origin xyz="0 {nl} 0"/><mass value="{m}"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="gf_{s}" type="fixed"><parent link="link_{s}"/><child link="grip_{s}"/><origin xyz="0 {nl} 0"/></joint>
  <link name="grip_{s}"/>"#,
                nl = -l
            )
        };
        format!("<robot name=\"p2\"><link name=\"base\"/>\n{}\n{}\n</robot>", arm("r", 0.2), arm("l", -0.2))
    }

    pub(crate) fn two_pendulums(m: f64, l: f64) -> Model {
        let mut model = crate::model::urdf::load_str(&two_pendulums_urdf(m, l), "p2.urdf").unwrap();
        model.set_gravity(Vector3::from(GRAVITY_ISB));
        model
    }

    pub(crate) fn q_series(n: usize, rate: f64, f: impl Fn(f64) -> [f64; 2]) -> TimeSeries {
        let mut ts = TimeSeries::new("ik", rate, 0.0, n);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for i in 0..n {
            let v = f(i as f64 / rate);
            a.push(v[0]);
            b.push(v[1]);
        }
        ts.push(Channel::scalar("q.j_r", ChannelKind::Angle, "rad", "rad", a));
        ts.push(Channel::scalar("q.j_l", ChannelKind::Angle, "rad", "rad", b));
        ts.events.push(Event { name: "sync".into(), time_s: 0.5 });
        ts
    }

    pub(crate) fn col(ts: &TimeSeries, name: &str) -> Vec<f64> {
        match &ts.channel(name).unwrap().samples {
            Samples::Scalar(v) => v.clone(),
            Samples::Point(_) => panic!("{name}"),
        }
    }

    /// A lever series: sensor readings for a known world load at the grip of the right
    /// pendulum, plus the lever angle.
    pub(crate) fn loads_series(n: usize, rate: f64, theta: f64, f_s: [f64; 3], m_s: [f64; 3]) -> TimeSeries {
        let mut ts = TimeSeries::new("trial", rate, 0.0, n);
        ts.push(Channel::point("force", ChannelKind::Force, "N", "N", vec![f_s; n]));
        ts.push(Channel::point("moment", ChannelKind::Moment, "N·m", "N·m", vec![m_s; n]));
        ts.push(Channel::scalar("lever_angle", ChannelKind::Angle, "rad", "rad", vec![theta; n]));
        ts.meta.insert("lever.side".into(), "right".into());
        ts
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use super::*;
    use crate::kinetics::handrim_load::HubAxes;
    use std::f64::consts::PI;

    /// A right SmartWheel's reading (BackwardUpLateral: hub x = −X, y = Y, z = Z, chair =
    /// world) of a world force `f` at the rim point `c` with no couple, about `hub`.
    fn rim_reading(f: Vector3<f64>, c: Vector3<f64>, hub: Vector3<f64>) -> ([f64; 3], [f64; 3]) {
        let m = (c - hub).cross(&f);
        ([-f.x, f.y, f.z], [-m.x, m.y, m.z])
    }

    fn rim_input(n: usize, f: [f64; 3], m: [f64; 3], hub: Vector3<f64>, hand: [f64; 3], r: f64) -> HandrimInput {
        HandrimInput {
            side: Side::Right,
            force_hub: vec![f; n],
            moment_hub: vec![m; n],
            hub: vec![hub.into(); n],
            axes: vec![Matrix3::identity(); n],
            hand: vec![hand; n],
            geometry: RimGeometry { radius_m: r, hub_axes: HubAxes::BackwardUpLateral, hub_angle_rad: 0.0 },
        }
    }

    #[test]
    fn handrim_load_at_the_grip_gives_the_lever_arm_torque() {
        // Pendulums hanging still (q = 0): the right grip at (0, −l, 0.2), the top of a rim of
        // radius R centred below it. A force F = (30, −10, 0) N of the hand on the rim: the load
        // on the hand is −F at the grip, τ = ẑ·((grip − pivot) × F) = F_x·l = 9 N·m (gravity
        // gives no torque at q = 0). The left hand gets the mirror image: the same 9 N·m.
        let (m, l, r) = (1.0, 0.3, 0.27);
        let model = two_pendulums(m, l);
        let q = q_series(50, 100.0, |_| [0.0, 0.0]);
        let grip = Vector3::new(0.0, -l, 0.2);
        let hub = grip - Vector3::new(0.0, r, 0.0);
        let f = Vector3::new(30.0, -10.0, 0.0);
        let (fh, mh) = rim_reading(f, grip, hub);
        // The hand marker 5 cm out and 3 cm lateral of the rim point; then no marker (the
        // model's grip point is projected instead).
        for hand in [[0.0, -l + 0.05, 0.23], [f64::NAN; 3]] {
            let input = rim_input(50, fh, mh, hub, hand, r);
            let (out, report) =
                inverse_dynamics_with(&model, &q, LoadInput::Handrim(&input), &IdConfig::default()).unwrap();
            for t in col(&out, "tau.j_r").iter().chain(col(&out, "tau.j_l").iter()) {
                assert!((t - 9.0).abs() < 1e-9, "{t}");
            }
            assert!(report["load"]["right"]["source"].as_str().unwrap().contains("SmartWheel"));
            assert!(report["load"]["left"]["source"].as_str().unwrap().contains("mirror"));
            let Samples::Point(p) = &out.channel("hand_point_r").unwrap().samples else { panic!() };
            assert!((Vector3::from(p[10]) - grip).norm() < 1e-12);
            let Samples::Point(hf) = &out.channel("hand_force_r").unwrap().samples else { panic!() };
            assert!((Vector3::from(hf[10]) - f).norm() < 1e-9);
        }
        // unmeasured_side = "none": the left arm carries nothing.
        let input = rim_input(50, fh, mh, hub, [f64::NAN; 3], r);
        let cfg = IdConfig { unmeasured_side: UnmeasuredSide::NoLoad, ..IdConfig::default() };
        let (out, _) = inverse_dynamics_with(&model, &q, LoadInput::Handrim(&input), &cfg).unwrap();
        assert!(col(&out, "tau.j_l").iter().all(|t| t.abs() < 1e-12));
        // Wrong lengths are an error naming the channel.
        let short = HandrimInput { hub: vec![hub.into(); 3], ..input };
        let e = inverse_dynamics_with(&model, &q, LoadInput::Handrim(&short), &cfg).unwrap_err();
        assert!(e.to_string().contains("axle has 3 entries"), "{e}");
    }

    #[test]
    fn handrim_contact_away_from_the_grip_is_moved_to_it() {
        // The contact at 60° on a rim centred 0.1 m in front of the pivot; the hand marker on the
        // rim there. τ = ẑ·((c − pivot) × F) + ẑ·M_c (M_c = 0): the moment transfer to the grip
        // must not change it.
        let (m, l, r) = (1.0, 0.3, 0.27);
        let model = two_pendulums(m, l);
        let q = q_series(20, 100.0, |_| [0.0, 0.0]);
        let pivot = Vector3::new(0.0, 0.0, 0.2);
        let hub = Vector3::new(0.1, -0.5, 0.2);
        let a = 60f64.to_radians();
        let c = hub + Vector3::new(r * a.cos(), r * a.sin(), 0.0);
        let f = Vector3::new(25.0, -40.0, 6.0);
        let (fh, mh) = rim_reading(f, c, hub);
        let input = rim_input(20, fh, mh, hub, c.into(), r);
        let (out, _) = inverse_dynamics_with(&model, &q, LoadInput::Handrim(&input), &IdConfig::default()).unwrap();
        let want = (c - pivot).cross(&f).z;
        for t in col(&out, "tau.j_r") {
            assert!((t - want).abs() < 1e-9, "{t} vs {want}");
        }
        // The output moment is about the grip point: M_g = (c − grip) × F.
        let grip = Vector3::new(0.0, -l, 0.2);
        let Samples::Point(hm) = &out.channel("hand_moment_r").unwrap().samples else { panic!() };
        assert!((Vector3::from(hm[5]) - (c - grip).cross(&f)).norm() < 1e-9);
    }

    #[test]
    fn pendulums_match_their_equation_of_motion() {
        // q = A sin(ωt): tau = m l² qdd + m g l sin q (rotation about +Z by q moves the mass
        // (0, −l) to (l sin q, −l cos q): gravity's moment about +Z is −m g l sin q).
        let (m, l, a, w) = (1.5, 0.3, 0.6, 2.0 * PI * 0.8);
        let rate = 1000.0;
        let model = two_pendulums(m, l);
        let q = q_series(3000, rate, |t| [a * (w * t).sin(), -a * (w * t).sin()]);
        let cfg = IdConfig { cutoff_hz: 0.0, ..IdConfig::default() };
        let (out, report) = inverse_dynamics(&model, &q, None, None, &cfg).unwrap();
        let (tr, tl) = (col(&out, "tau.j_r"), col(&out, "tau.j_l"));
        let mut worst: f64 = 0.0;
        for i in 0..out.len {
            let t = i as f64 / rate;
            let (qv, qddv) = (a * (w * t).sin(), -a * w * w * (w * t).sin());
            let want = m * l * l * qddv + m * 9.81 * l * qv.sin();
            worst = worst.max((tr[i] - want).abs()).max((tl[i] + want).abs());
        }
        // Difference error: m l² · h²/12 · A ω⁴ ≈ 4e-6 N·m inside, 11 times that at most at the
        // one-sided ends.
        assert!(worst < 1e-4, "worst {worst}");
        assert_eq!(report["frames_with_nan_torques"], 0);
        assert!(report["load"]["right"]["source"].as_str().unwrap().contains("no hand-force recording"));
        assert!(out.meta["id.load_left"].contains("without external load"));
        assert_eq!(out.events.len(), 1);
        assert!(out.provenance.iter().any(|p| p.contains("central differences")));
    }

    #[test]
    fn static_hand_force_by_hand() {
        // Both pendulums held at q = 0 (mass straight below the pivot, at (0, −l) from it).
        // Right sensor at θ = 0 reads f_s = (0, 10, 0) (x = +Y, y = +X): the hand pushes the
        // handle forward by 10 N (+X); the handle pushes the hand back by −10 N X at the grip
        // (0, −l): moment about +Z = r × F = (0, −l, 0) × (−10, 0, 0) → z = 0·0 − (−l)(−10) = −10 l.
        // Torque to hold = −(that) = +10 l for the right; the mirrored left load (same X
        // force) gives the same. Sensor moment: r × f = (0.05,0,0)×(0,10,0) = (0,0,0.5) (no grip moment).
        let (m, l) = (1.0, 0.4);
        let model = two_pendulums(m, l);
        let n = 50;
        let q = q_series(n, 100.0, |_| [0.0, 0.0]);
        let loads = loads_series(n, 100.0, 0.0, [0.0, 10.0, 0.0], [0.0, 0.0, 0.5]);
        let (out, report) = inverse_dynamics(&model, &q, Some(&loads), None, &IdConfig::default()).unwrap();
        for name in ["tau.j_r", "tau.j_l"] {
            assert!(col(&out, name).iter().all(|t| (t - 10.0 * l).abs() < 1e-9), "{name}");
        }
        assert!(report["load"]["right"]["source"].as_str().unwrap().starts_with("measured"));
        assert!(report["load"]["left"]["source"].as_str().unwrap().contains("mirror"));
        let hf = match &out.channel("hand_force_l").unwrap().samples {
            Samples::Point(v) => v[0],
            _ => panic!(),
        };
        assert!((hf[0] - 10.0).abs() < 1e-12 && hf[1].abs() < 1e-12 && hf[2].abs() < 1e-12, "{hf:?}");
        // Unmeasured side "none": the left arm is free (zero torque at rest hanging down).
        let cfg = IdConfig { unmeasured_side: UnmeasuredSide::NoLoad, ..IdConfig::default() };
        let (out, report) = inverse_dynamics(&model, &q, Some(&loads), Some(Side::Right), &cfg).unwrap();
        assert!(col(&out, "tau.j_l").iter().all(|t| t.abs() < 1e-12));
        assert!(col(&out, "tau.j_r").iter().all(|t| (t - 10.0 * l).abs() < 1e-9));
        assert!(report["load"]["left"]["source"].as_str().unwrap().contains("unmeasured_side = \"none\""));
        // A known sensor zero offset is subtracted before the transformation.
        let (fo, mo) = ([2.0, -1.5, 0.8], [0.05, -0.03, 0.02]);
        let raw = loads_series(n, 100.0, 0.0, [fo[0], 10.0 + fo[1], fo[2]], [mo[0], mo[1], 0.5 + mo[2]]);
        let cfg = IdConfig { sensor_force_offset_n: fo, sensor_moment_offset_nm: mo, ..IdConfig::default() };
        let (out, _) = inverse_dynamics(&model, &q, Some(&raw), None, &cfg).unwrap();
        assert!(col(&out, "tau.j_r").iter().all(|t| (t - 10.0 * l).abs() < 1e-9));
        assert!(out.provenance.iter().any(|p| p.contains("zero offset subtracted: force [2.0, -1.5, 0.8] N")));
        // The config's force_side wins over the file's, with a note.
        let (_, report) = inverse_dynamics(&model, &q, Some(&loads), Some(Side::Left), &IdConfig::default()).unwrap();
        assert!(report["load"]["left"]["source"].as_str().unwrap().starts_with("measured"));
        assert!(report["notes"][0].as_str().unwrap().contains("force file says side: right"), "{report}");
        // external_load = none: both free.
        let cfg = IdConfig { external_load: ExternalLoad::NoLoad, ..IdConfig::default() };
        let (out, _) = inverse_dynamics(&model, &q, Some(&loads), Some(Side::Right), &cfg).unwrap();
        assert!(col(&out, "tau.j_r").iter().all(|t| t.abs() < 1e-12));
        assert!(out.meta["id.load_right"].contains("external_load"));
    }

    #[test]
    fn nan_frames_blank_only_their_arm() {
        let model = two_pendulums(1.0, 0.3);
        let rate = 100.0;
        let mut q = q_series(200, rate, |t| [0.3 * (3.0 * t).sin(), 0.2 * (2.0 * t).cos()]);
        if let Some(Samples::Scalar(v)) = q.channel_mut("q.j_l").map(|c| &mut c.samples) {
            for x in v.iter_mut().skip(100).take(5) {
                *x = f64::NAN;
            }
        }
        let mut loads = loads_series(200, rate, 0.1, [1.0, 20.0, 0.0], [0.0, 0.0, 1.0]);
        if let Some(Samples::Point(v)) = loads.channel_mut("force").map(|c| &mut c.samples) {
            v[30] = [f64::NAN; 3];
        }
        let (out, report) =
            inverse_dynamics(&model, &q, Some(&loads), Some(Side::Right), &IdConfig::default()).unwrap();
        let (tr, tl) = (col(&out, "tau.j_r"), col(&out, "tau.j_l"));
        // Frame 30: the measured load is missing, and so its mirror: both arms NaN.
        assert!(tr[30].is_nan() && tl[30].is_nan());
        // Frames 100..105: only the left arm's angles are missing.
        assert!((100..105).all(|i| tl[i].is_nan() && tr[i].is_finite()));
        assert_eq!(report["frames_with_nan_torques"], 6);
        assert_eq!(report["joints"]["j_l"]["nan_frames"], 6);
        assert_eq!(report["joints"]["j_r"]["nan_frames"], 1);
        // Elsewhere the torques are the RNEA of the written state and loads.
        let mut data = Data::new(&model);
        let (gr, gl) = (model.frame_index("grip_r").unwrap(), model.frame_index("grip_l").unwrap());
        let pt = |name: &str, i: usize| match &out.channel(name).unwrap().samples {
            Samples::Point(v) => Vector3::from(v[i]),
            _ => panic!(),
        };
        for i in [10, 60, 150] {
            let qv = [col(&out, "q.j_r")[i], col(&out, "q.j_l")[i]];
            let qdv = [col(&out, "qd.j_r")[i], col(&out, "qd.j_l")[i]];
            let qddv = [col(&out, "qdd.j_r")[i], col(&out, "qdd.j_l")[i]];
            let w = [
                ExternalWrench::at_frame(gr, -pt("hand_force_r", i), -pt("hand_moment_r", i)),
                ExternalWrench::at_frame(gl, -pt("hand_force_l", i), -pt("hand_moment_l", i)),
            ];
            let t = rnea(&model, &mut data, &qv, &qdv, &qddv, &w).unwrap();
            assert!((t[0] - tr[i]).abs() < 1e-12 && (t[1] - tl[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn input_errors_name_what_is_wrong() {
        let model = two_pendulums(1.0, 0.3);
        let q = q_series(50, 100.0, |_| [0.0, 0.0]);
        let mut bad = q.clone();
        bad.channels.remove(1);
        let e = inverse_dynamics(&model, &bad, None, None, &IdConfig::default()).unwrap_err();
        assert!(e.to_string().contains("q.j_l"), "{e}");
        let mut loads = loads_series(50, 100.0, 0.0, [0.0; 3], [0.0; 3]);
        loads.meta.clear();
        let e = inverse_dynamics(&model, &q, Some(&loads), None, &IdConfig::default()).unwrap_err();
        assert!(e.to_string().contains("force_side"), "{e}");
        let short = loads_series(40, 100.0, 0.0, [0.0; 3], [0.0; 3]);
        let e = inverse_dynamics(&model, &q, Some(&short), Some(Side::Right), &IdConfig::default()).unwrap_err();
        assert!(e.to_string().contains("time bases"), "{e}");
        let cfg = IdConfig { filter_order: 3, ..IdConfig::default() };
        assert!(inverse_dynamics(&model, &q, None, None, &cfg).unwrap_err().to_string().contains("id.filter_order"));
    }

    #[test]
    fn config_section_round_trips_and_rejects_unknown_keys() {
        let c: IdConfig =
            toml::from_str("cutoff_hz = 8.0\nunmeasured_side = \"none\"\nexternal_load = \"none\"\n").unwrap();
        assert_eq!(c.cutoff_hz, 8.0);
        assert_eq!(c.unmeasured_side, UnmeasuredSide::NoLoad);
        assert_eq!(c.external_load, ExternalLoad::NoLoad);
        assert_eq!(c.filter_order, 2);
        assert!(toml::from_str::<IdConfig>("cutof_hz = 8.0\n").is_err());
        assert!(toml::from_str::<IdConfig>("unmeasured_side = \"left\"\n").is_err());
        let text = toml::to_string(&IdConfig::default()).unwrap();
        assert_eq!(toml::from_str::<IdConfig>(&text).unwrap(), IdConfig::default());
        assert!(
            IdConfig { cutoff_hz: -1.0, ..IdConfig::default() }
                .validate()
                .unwrap_err()
                .to_string()
                .contains("id.cutoff_hz")
        );
        let e = IdConfig { sensor_to_grip_m: [f64::NAN, 0.0, 0.0], ..IdConfig::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("id.sensor_to_grip_m"));
    }
}
