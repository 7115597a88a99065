//! Real-data inverse kinematics: the fei-nta wheelchair-propulsion TRC trials
//! (../shared/data/fei-nta-propulsion, one able-bodied subject travelling ~7 m through the lab)
//! through propel's two-arm model, both arms, with the marker mapping of
//! docs/ik_marker_mapping.md, marker RMS residuals reported per file and per marker.
//!
//! The model's thorax is fixed to its world, the subject is not: every trial is first
//! re-expressed in the per-frame ISB thorax frame (propel::ik::thorax). The model is then
//! calibrated per trial from the data (there is no static trial): segment lengths are median
//! joint-centre distances, landmark offsets come from the measured landmark breadths, and the
//! 4-marker upper-arm clusters are placed on the humerus from a first IK pass that uses the bony
//! landmarks only.

use crate::util::shared_dir;
use nalgebra::Vector3;
use propel::anthro::arm_urdf::{ArmModelParams, MarkerDef, MarkerOffsets, arms_markers_toml, arms_urdf};
use propel::ik::thorax::{ISB_THORAX_MARKERS, THORAX_FRAME, to_thorax_frame};
use propel::ik::trial::{IkTotals, map_markers, solve_series};
use propel::ik::{IkOptions, IkSolver};
use propel::model::Model;
use propel::readers::{ReadOptions, read_path};
use propel::series::{Samples, TimeSeries};
use propel::types::{Sex, Side};
use std::collections::BTreeMap;

type V3 = Vector3<f64>;

const FILES: [&str; 5] = [
    "day1/propulsion1.trc",
    "day1/propulsion2.trc",
    "day1/propulsion3.trc",
    "day1/propulsion4.trc",
    "day2/trial-02/wc2.trc",
];

/// Arm landmarks used by the fit, per side (fei-nta labels without the R/L prefix).
const ARM_LANDMARKS: [&str; 6] = ["LE", "ME", "RS", "US", "3M", "5M"];
/// The 4-marker upper-arm cluster.
const CLUSTER: [&str; 4] = ["AS", "PS", "AI", "PI"];

fn px(side: Side) -> &'static str {
    match side {
        Side::Right => "R",
        Side::Left => "L",
    }
}

fn sx(side: Side) -> &'static str {
    match side {
        Side::Right => "_r",
        Side::Left => "_l",
    }
}

/// Model marker name of a fei-nta label (the mapping of docs/ik_marker_mapping.md): the
/// metacarpals are named M3/M5 in the model (R3M -> RM3, R5M -> RM5), everything else keeps its
/// label.
fn model_name(label: &str) -> String {
    match label.as_bytes() {
        [s @ (b'R' | b'L'), d @ (b'3' | b'5'), b'M'] => format!("{}M{}", *s as char, *d as char),
        _ => label.to_string(),
    }
}

/// The alias table for `map_markers` (model name -> recording label), for the names that differ.
fn aliases() -> BTreeMap<String, String> {
    ["R3M", "R5M", "L3M", "L5M"].iter().map(|l| (model_name(l), l.to_string())).collect()
}

fn points<'a>(ts: &'a TimeSeries, name: &str) -> &'a [[f64; 3]] {
    match ts.channel(name).map(|c| &c.samples) {
        Some(Samples::Point(v)) => v,
        _ => panic!("no 3-D channel {name}"),
    }
}

fn scalars<'a>(ts: &'a TimeSeries, name: &str) -> &'a [f64] {
    match ts.channel(name).map(|c| &c.samples) {
        Some(Samples::Scalar(v)) => v,
        _ => panic!("no scalar channel {name}"),
    }
}

fn v3(p: [f64; 3]) -> Option<V3> {
    p.iter().all(|c| c.is_finite()).then(|| V3::from(p))
}

fn at(ts: &TimeSeries, name: &str, i: usize) -> Option<V3> {
    v3(points(ts, name)[i])
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Per-coordinate median of points.
fn median3(v: &[V3]) -> V3 {
    V3::new(
        median(v.iter().map(|p| p.x).collect()),
        median(v.iter().map(|p| p.y).collect()),
        median(v.iter().map(|p| p.z).collect()),
    )
}

/// Per-coordinate mean over the frames where the marker is present.
fn mean_point(ts: &TimeSeries, name: &str) -> V3 {
    let p: Vec<V3> = points(ts, name).iter().filter_map(|p| v3(*p)).collect();
    assert!(!p.is_empty(), "{name} never present");
    p.iter().sum::<V3>() / p.len() as f64
}

/// The model and marker placements estimated from one trial (thorax-frame markers).
pub(crate) struct Calibration {
    pub(crate) params: ArmModelParams,
    pub(crate) offsets: MarkerOffsets,
    pub(crate) notes: Vec<String>,
}

fn def(name: &str, link: &str, offset: V3, weight: f64) -> MarkerDef {
    MarkerDef { name: name.into(), link: link.into(), offset: [offset.x, offset.y, offset.z], weight }
}

/// Segment lengths, shoulder centres and landmark offsets from the data (see
/// docs/ik_marker_mapping.md, "Calibration").
pub(crate) fn calibrate(ts: &TimeSeries) -> Calibration {
    // Height and mass only scale inertia (IK does not use it) and the defaults of markers that
    // fei-nta does not have; every placement used below is measured.
    let mut p = ArmModelParams::new(Sex::Male, 1.75, 70.0);
    let mut o = MarkerOffsets::default();
    let mut notes = Vec::new();
    // The world of the model is the thorax frame.
    p.thorax_position_m = [0.0; 3];
    p.thorax_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    // Thorax markers: fixed to the world, mean thorax-frame position, weight 0 (no unknowns, so
    // they cannot change the fit; weight 0 keeps them out of the frame RMS but their residuals
    // are still reported).
    let (rac, lac) = (mean_point(ts, "RAC"), mean_point(ts, "LAC"));
    for n in ["IJ", "PX", "C7", "T8", "RAC", "LAC"] {
        o.insert(def(n, "thorax", mean_point(ts, n), 0.0));
    }
    // Shoulder centres: the model builder's rule (below the acromion by 17 % of the acromion
    // distance, along the thorax -Y).
    let drop = p.shoulder_drop_frac * (rac - lac).norm();
    let (ghr, ghl) = (rac - V3::y() * drop, lac - V3::y() * drop);
    p.shoulder_r_m = [ghr.x, ghr.y, ghr.z];
    p.shoulder_l_m = [ghl.x, ghl.y, ghl.z];
    notes.push(format!(
        "acromion distance {:.1} mm, drop {:.1} mm; GH r {:.1?} l {:.1?} mm (thorax frame)",
        (rac - lac).norm() * 1e3,
        drop * 1e3,
        (ghr * 1e3).as_slice(),
        (ghl * 1e3).as_slice()
    ));
    struct SideMeas {
        upper: f64,
        fore: f64,
        hand: f64,
        elbow_w: f64,
        wrist_w: f64,
        m5_along: f64,
        m5_perp: f64,
    }
    let mut meas = Vec::new();
    for (side, gh) in [(Side::Right, ghr), (Side::Left, ghl)] {
        let s = px(side);
        let m = |b: &str, i: usize| at(ts, &format!("{s}{b}"), i);
        let (mut up, mut fore, mut hand, mut ew, mut ww, mut along, mut perp) =
            (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
        for i in 0..ts.len {
            let (le, me, rs, us, m3, m5) = (m("LE", i), m("ME", i), m("RS", i), m("US", i), m("3M", i), m("5M", i));
            let ejc = le.zip(me).map(|(a, b)| (a + b) * 0.5);
            let wjc = rs.zip(us).map(|(a, b)| (a + b) * 0.5);
            if let Some(e) = ejc {
                up.push((e - gh).norm());
            }
            if let (Some(a), Some(b)) = (le, me) {
                ew.push((a - b).norm());
            }
            if let (Some(a), Some(b)) = (rs, us) {
                ww.push((a - b).norm());
            }
            if let (Some(e), Some(w)) = (ejc, wjc) {
                fore.push((w - e).norm());
            }
            if let (Some(w), Some(m3)) = (wjc, m3) {
                hand.push((m3 - w).norm());
                if let Some(m5) = m5 {
                    // 5M relative to 3M in the hand frame (static_refine's convention: Y from
                    // the grip point to the wrist centre, X in the metacarpal plane): along
                    // = +Y component, perp = distance from the hand's long axis.
                    let y = (w - m3).normalize();
                    let d = m5 - m3;
                    let a = d.dot(&y);
                    along.push(a);
                    perp.push((d - y * a).norm());
                }
            }
        }
        meas.push(SideMeas {
            upper: median(up),
            fore: median(fore),
            hand: median(hand),
            elbow_w: median(ew),
            wrist_w: median(ww),
            m5_along: median(along),
            m5_perp: median(perp),
        });
    }
    let avg = |f: fn(&SideMeas) -> f64| 0.5 * (f(&meas[0]) + f(&meas[1]));
    p.upper_arm_length_m = Some(avg(|m| m.upper));
    p.forearm_length_m = Some(avg(|m| m.fore));
    p.hand_length_m = Some(avg(|m| m.hand));
    p.elbow_width_m = avg(|m| m.elbow_w);
    p.wrist_width_m = avg(|m| m.wrist_w);
    for (side, m) in [(Side::Right, &meas[0]), (Side::Left, &meas[1])] {
        notes.push(format!(
            "{side:?}: upper arm {:.1}, forearm {:.1}, hand {:.1}, LE-ME {:.1}, RS-US {:.1}, 5M from 3M {:.1} across / \
             {:.1} along (mm)",
            m.upper * 1e3,
            m.fore * 1e3,
            m.hand * 1e3,
            m.elbow_w * 1e3,
            m.wrist_w * 1e3,
            m.m5_perp * 1e3,
            m.m5_along * 1e3
        ));
    }
    let (lu, lf, lh) = (p.upper_arm().length_m, p.forearm().length_m, p.hand().length_m);
    let lw = p.landmark_weight;
    for (side, m) in [(Side::Right, &meas[0]), (Side::Left, &meas[1])] {
        let (s, x, k) = (px(side), sx(side), if side == Side::Right { 1.0 } else { -1.0 });
        // Epicondyles about the elbow centre along the humerus Z (lateral = +Z right, -Z left).
        o.insert(def(&format!("{s}LE"), &format!("humerus{x}"), V3::new(0.0, -lu, k * 0.5 * m.elbow_w), lw));
        o.insert(def(&format!("{s}ME"), &format!("humerus{x}"), V3::new(0.0, -lu, -k * 0.5 * m.elbow_w), lw));
        // Styloids about the wrist centre along the radius X (radial styloid forward in neutral).
        o.insert(def(&format!("{s}RS"), &format!("radius{x}"), V3::new(0.5 * m.wrist_w, -lf, 0.0), lw));
        o.insert(def(&format!("{s}US"), &format!("radius{x}"), V3::new(-0.5 * m.wrist_w, -lf, 0.0), lw));
        // 3rd metacarpal head = the grip point; 5th behind it (ulnar side) and slightly proximal.
        let g = p.grip(side);
        o.insert(def(&format!("{s}M3"), &format!("hand{x}"), V3::from(g), lw));
        o.insert(def(&format!("{s}M5"), &format!("hand{x}"), V3::new(-m.m5_perp, -lh + m.m5_along, 0.0), lw));
    }
    Calibration { params: p, offsets: o, notes }
}

/// The model with the marker sidecar written by the model builder.
pub(crate) fn build_model(c: &Calibration) -> Model {
    let urdf = arms_urdf(&c.params).unwrap();
    let mut model = propel::model::urdf::load_str(&urdf, "fei-nta.urdf").unwrap();
    let toml = arms_markers_toml(&c.params, &c.offsets).unwrap();
    let specs = propel::model::markers::parse_markers(toml.as_bytes(), "fei-nta.markers.toml").unwrap();
    model.set_markers(&specs).unwrap();
    model
}

pub(crate) struct Pass {
    pub(crate) totals: IkTotals,
    pub(crate) out: TimeSeries,
    pub(crate) map: Vec<Option<usize>>,
    pub(crate) chains: Vec<String>,
}

pub(crate) fn run_pass(model: &Model, ts: &TimeSeries) -> Pass {
    let map = map_markers(model, ts, &aliases());
    let mut solver = IkSolver::new(model, IkOptions::default());
    let mut totals = IkTotals::default();
    let out = solve_series(&mut solver, ts, &map, &mut totals).unwrap();
    let chains = solver.chains().iter().map(|c| c.name.clone()).collect();
    Pass { totals, out, map, chains }
}

/// Cluster offsets in the humerus frames of a landmark-only IK (per-coordinate median over the
/// frames where that humerus has a pose and the marker is present), with a line per marker.
pub(crate) fn cluster_offsets(
    model: &Model,
    ts: &TimeSeries,
    pass: &Pass,
    weight: f64,
) -> (Vec<MarkerDef>, Vec<String>) {
    let mut data = propel::dynamics::Data::new(model);
    let mut per: BTreeMap<String, Vec<V3>> = BTreeMap::new();
    let mut spread = Vec::new();
    let qcols: Vec<&[f64]> = model.joints().iter().map(|j| scalars(&pass.out, &format!("q.{}", j.name))).collect();
    let mut q = vec![0.0; model.nq()];
    for i in 0..ts.len {
        for (j, c) in qcols.iter().enumerate() {
            q[j] = c[i];
        }
        propel::dynamics::kinematics::frames_forward_kinematics(model, &mut data, &q).unwrap();
        for side in [Side::Right, Side::Left] {
            let hum = model.frame_index(&format!("humerus{}", sx(side))).unwrap();
            let pl = data.o_mf[hum];
            if !pl.translation.iter().chain(pl.rotation.iter()).all(|v| v.is_finite()) {
                continue;
            }
            for c in CLUSTER {
                let name = format!("{}{c}", px(side));
                if let Some(p) = at(ts, &name, i) {
                    per.entry(name).or_default().push(pl.rotation.transpose() * (p - pl.translation));
                }
            }
        }
    }
    let mut defs = Vec::new();
    for side in [Side::Right, Side::Left] {
        for c in CLUSTER {
            let name = format!("{}{c}", px(side));
            let v = per.get(&name).map(Vec::as_slice).unwrap_or(&[]);
            assert!(v.len() > 100, "{name}: only {} frames to place it", v.len());
            let m = median3(v);
            // How constant the marker is in the bone frame (soft-tissue artefact + IK error).
            let d = median(v.iter().map(|p| (p - m).norm()).collect());
            spread.push(format!(
                "{name} at {:.1?} mm in humerus{} (median distance from it {:.1} mm, {} frames)",
                (m * 1e3).as_slice(),
                sx(side),
                d * 1e3,
                v.len()
            ));
            defs.push(def(&name, &format!("humerus{}", sx(side)), m, weight));
        }
    }
    (defs, spread)
}

/// Per frame: the RMS of the given markers' residuals (m) over those present; NaN when none.
fn frame_rms(pass: &Pass, markers: &[String]) -> Vec<f64> {
    let cols: Vec<&[f64]> = markers.iter().map(|m| scalars(&pass.out, &format!("residual.{m}"))).collect();
    (0..pass.out.len)
        .map(|i| {
            let v: Vec<f64> = cols.iter().map(|c| c[i]).filter(|x| x.is_finite()).collect();
            if v.is_empty() { f64::NAN } else { (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() }
        })
        .collect()
}

/// Elbow angle from the markers alone: 180° minus the angle at the elbow centre between the
/// shoulder centre (the model's, fixed in the thorax) and the wrist centre, rad.
fn geometric_elbow_flexion(ts: &TimeSeries, side: Side, gh: V3, i: usize) -> Option<f64> {
    let s = px(side);
    let e = (at(ts, &format!("{s}LE"), i)? + at(ts, &format!("{s}ME"), i)?) * 0.5;
    let w = (at(ts, &format!("{s}RS"), i)? + at(ts, &format!("{s}US"), i)?) * 0.5;
    Some(std::f64::consts::PI - (gh - e).angle(&(w - e)))
}

/// Lag (s) of the highest autocorrelation of x within [lo, hi] s, and its value; pairs with a
/// NaN are skipped.
fn dominant_period(x: &[f64], rate: f64, lo: f64, hi: f64) -> (f64, f64) {
    let mut best = (f64::NAN, f64::NEG_INFINITY);
    for lag in (lo * rate).round() as usize..=(hi * rate).round() as usize {
        let pairs: Vec<(f64, f64)> = x
            .iter()
            .zip(x.iter().skip(lag))
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| (*a, *b))
            .collect();
        if pairs.len() < 100 {
            continue;
        }
        let n = pairs.len() as f64;
        let (ma, mb) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
        let cov: f64 = pairs.iter().map(|p| (p.0 - ma) * (p.1 - mb)).sum();
        let va: f64 = pairs.iter().map(|p| (p.0 - ma).powi(2)).sum();
        let vb: f64 = pairs.iter().map(|p| (p.1 - mb).powi(2)).sum();
        let r = cov / (va * vb).sqrt();
        if r > best.1 {
            best = (lag as f64 / rate, r);
        }
    }
    best
}

fn landmark_names(side: Option<Side>) -> Vec<String> {
    let sides: Vec<Side> = side.map(|s| vec![s]).unwrap_or_else(|| vec![Side::Right, Side::Left]);
    sides.iter().flat_map(|&s| ARM_LANDMARKS.iter().map(move |b| model_name(&format!("{}{b}", px(s))))).collect()
}

/// Least-squares sphere through points (|p − c|² = r², linear in c and r² − |c|²): centre,
/// radius and the median |distance − r| (m).
fn sphere_fit(pts: &[V3]) -> Option<(V3, f64, f64)> {
    let mut a = nalgebra::Matrix4::<f64>::zeros();
    let mut b = nalgebra::Vector4::<f64>::zeros();
    for p in pts {
        let row = nalgebra::Vector4::new(2.0 * p.x, 2.0 * p.y, 2.0 * p.z, 1.0);
        a += row * row.transpose();
        b += row * p.norm_squared();
    }
    let x = a.lu().solve(&b)?;
    let c = V3::new(x[0], x[1], x[2]);
    let r = (x[3] + c.norm_squared()).sqrt();
    let res = median(pts.iter().map(|p| ((p - c).norm() - r).abs()).collect());
    r.is_finite().then_some((c, r, res))
}

/// RMS residual of one marker over the frames `use_frame` selects (m).
fn marker_rms_where(pass: &Pass, marker: &str, use_frame: &[bool]) -> f64 {
    let r = scalars(&pass.out, &format!("residual.{marker}"));
    let v: Vec<f64> = r.iter().zip(use_frame).filter(|(x, u)| **u && x.is_finite()).map(|(x, _)| x * x).collect();
    if v.is_empty() { f64::NAN } else { (v.iter().sum::<f64>() / v.len() as f64).sqrt() }
}

fn report_markers(what: &str, model: &Model, pass: &Pass) {
    let rms = pass.totals.marker_rms();
    let mut line = format!("  {what} marker RMS, mm (frames):");
    for (k, m) in model.markers().iter().enumerate() {
        if pass.map[k].is_some() {
            line.push_str(&format!(" {}={:.1}({})", m.name, rms[k] * 1e3, pass.totals.n[k]));
        }
    }
    eprintln!("{line}");
}

/// Landmark RMS per frame over the complete frames only.
fn complete_frame_rms(pass: &Pass, markers: &[String], complete: &[bool]) -> Vec<f64> {
    frame_rms(pass, markers).iter().zip(complete).filter(|(_, c)| **c).map(|(v, _)| *v).collect()
}

/// `ts` with every marker of each arm moved by minus its acromion's displacement from the
/// acromion's mean position (a glenohumeral centre that translates with the acromion instead of
/// staying fixed in the thorax); frames without the acromion are NaN for that arm.
fn follow_acromion(ts: &TimeSeries) -> TimeSeries {
    let mut out = ts.clone();
    for side in [Side::Right, Side::Left] {
        let s = px(side);
        let ac = points(ts, &format!("{s}AC")).to_vec();
        let mean = mean_point(ts, &format!("{s}AC"));
        let arm: Vec<String> = ARM_LANDMARKS.iter().chain(CLUSTER.iter()).map(|b| format!("{s}{b}")).collect();
        for c in out.channels.iter_mut().filter(|c| arm.contains(&c.name)) {
            if let Samples::Point(v) = &mut c.samples {
                for (p, a) in v.iter_mut().zip(&ac) {
                    let d = V3::from(*a) - mean;
                    *p = [p[0] - d.x, p[1] - d.y, p[2] - d.z];
                }
            }
        }
    }
    out
}

#[test]
fn fei_nta_trials_through_ik_for_both_arms() {
    let dir = shared_dir().join("data/fei-nta-propulsion");
    if !dir.is_dir() {
        eprintln!("skipped: {} not found (the fei-nta data are not shipped with the repository)", dir.display());
        return;
    }
    let lm_all = landmark_names(None);
    for f in FILES {
        let rec = read_path(&dir.join(f), &ReadOptions::default()).unwrap();
        let lab = rec.stream("markers").unwrap();
        let ts = to_thorax_frame(lab, ISB_THORAX_MARKERS).unwrap();
        assert_eq!(ts.frame, THORAX_FRAME);
        assert_eq!(ts.channels.len(), 28, "{f}");
        assert!(ts.provenance.last().unwrap().contains("thorax frame"), "{f}");
        // Frames with all 28 markers ("complete"): one contiguous stretch per file (README).
        let complete: Vec<bool> = (0..lab.len).map(|i| lab.channels.iter().all(|c| c.samples.present(i))).collect();
        let n_complete = complete.iter().filter(|b| **b).count();
        let n_thorax = (0..ts.len).filter(|&i| ts.channels[0].samples.present(i)).count();
        eprintln!("== {f}: {} frames, {n_complete} complete (all 28 markers), {n_thorax} with a thorax frame", ts.len);

        // The thorax frame in the lab. The chair travels along lab +X with the subject's right at
        // +Z (README), so the thorax X axis must point along lab +X and Z along +Z; the trunk is
        // roughly upright, Y near lab +Y.
        let poses = propel::ik::thorax::thorax_poses(lab, ISB_THORAX_MARKERS).unwrap();
        let axis = |r: usize, c: usize| median(poses.iter().flatten().map(|(m, _)| m[r][c]).collect());
        let (fwd, up, right) = (axis(0, 0), axis(1, 1), axis(2, 2));
        eprintln!(
            "  thorax axes in the lab (median cosines): X.x {fwd:.3}, Y.y {up:.3} (trunk lean {:.0} deg), Z.z {right:.3}",
            up.acos().to_degrees()
        );
        assert!(fwd > 0.9 && up > 0.9 && right > 0.95, "{f}: thorax axes {fwd} {up} {right}");

        // Pass 1: bony landmarks only; the clusters placed on the humerus from it; pass 2: all.
        let cal = calibrate(&ts);
        for n in &cal.notes {
            eprintln!("  {n}");
        }
        let model1 = build_model(&cal);
        let pass1 = run_pass(&model1, &ts);
        let (cluster, spread) = cluster_offsets(&model1, &ts, &pass1, cal.params.cluster_weight);
        for s in &spread {
            eprintln!("  {s}");
        }
        let lu = cal.params.upper_arm().length_m;
        for d in &cluster {
            let lateral = if d.link.ends_with("_r") { d.offset[2] } else { -d.offset[2] };
            // On the upper arm: between the shoulder and the elbow, on its lateral side.
            assert!(d.offset[1] < 0.0 && d.offset[1] > -lu && lateral > 0.005, "{f}: {} at {:?}", d.name, d.offset);
        }
        let x_of = |n: &str| cluster.iter().find(|d| d.name == n).map(|d| d.offset[0]).unwrap();
        for s in ["R", "L"] {
            let ant =
                x_of(&format!("{s}AS")) > x_of(&format!("{s}PS")) && x_of(&format!("{s}AI")) > x_of(&format!("{s}PI"));
            // propulsion2.trc's left cluster is labelled the other way round (anterior and
            // posterior swapped at both levels): its LAS sits where the other day-1 trials have LPS.
            let swapped = f == "day1/propulsion2.trc" && s == "L";
            assert_eq!(ant, !swapped, "{f}: {s} cluster: anterior labels not anterior (humerus X)");
        }
        let mut cal2 = Calibration { params: cal.params.clone(), offsets: cal.offsets.clone(), notes: vec![] };
        for d in cluster {
            cal2.offsets.insert(d);
        }
        let model2 = build_model(&cal2);
        let pass2 = run_pass(&model2, &ts);

        for (what, model, pass) in [("pass 1 (landmarks)", &model1, &pass1), ("pass 2 (+clusters)", &model2, &pass2)] {
            let fr = frame_rms(pass, &lm_all);
            let fr_c = complete_frame_rms(pass, &lm_all, &complete);
            eprintln!(
                "  {what}: landmark RMS per frame, median {:.1} mm (p95 {:.1}) over solved frames, {:.1} mm \
                 (p95 {:.1}) over complete frames; frames flagged {:?}, at the iteration limit {:?} (right, \
                 left); {:.1} LM iterations per frame",
                median(fr.clone()) * 1e3,
                percentile(fr, 0.95) * 1e3,
                median(fr_c.clone()) * 1e3,
                percentile(fr_c, 0.95) * 1e3,
                pass.totals.flagged,
                pass.totals.max_iterations,
                pass.totals.iterations as f64 / pass.totals.frames as f64
            );
            report_markers(what, model, pass);
        }
        // The thorax landmarks (weight 0, fixed at their mean): how rigid the trunk marker set is.
        // A wrong per-frame transform would leave them tens of mm off.
        for n in ["PX", "C7", "T8"] {
            let r = marker_rms_where(&pass2, n, &vec![true; ts.len]);
            assert!(r < 0.006, "{f}: {n} moves {:.1} mm RMS in the thorax frame", r * 1e3);
        }
        // The final fit (pass 2) over the complete frames: the median frame is within 12 mm; the
        // tail (end of the push, arm reaching forward, acromion 25-40 mm from its mean: the
        // shoulder girdle protracts and the model's glenohumeral centre, fixed in the thorax,
        // cannot follow) within 40 mm; every landmark within 30 mm RMS.
        let fr_c = complete_frame_rms(&pass2, &lm_all, &complete);
        let (med, p95) = (median(fr_c.clone()), percentile(fr_c, 0.95));
        assert!(med < 0.012 && p95 < 0.040, "{f}: landmark RMS median {med} p95 {p95} m");
        let mut per_marker = String::new();
        for m in &lm_all {
            let r = marker_rms_where(&pass2, m, &complete);
            per_marker.push_str(&format!(" {m}={:.1}", r * 1e3));
            assert!(r < 0.030, "{f}: {m} RMS {:.1} mm over complete frames", r * 1e3);
        }
        eprintln!("  pass 2 landmark RMS over complete frames, mm:{per_marker}");

        // Per arm: frames solved, elbow flexion range, agreement with the marker geometry, cycle.
        for side in [Side::Right, Side::Left] {
            let x = sx(side);
            let chain = pass2.chains.iter().position(|c| c.ends_with(x)).unwrap();
            let status = scalars(&pass2.out, &format!("ik.status.{}", pass2.chains[chain]));
            let solved = status.iter().filter(|s| **s <= 1.0).count();
            let solved_complete = (0..ts.len).filter(|&i| complete[i] && status[i] <= 1.0).count();
            let flex = scalars(&pass2.out, &format!("q.elbow_flex{x}"));
            let gh = V3::from(cal.params.shoulder(side));
            let diffs: Vec<f64> = (0..ts.len)
                .filter(|&i| complete[i])
                .filter_map(|i| Some((flex[i] - geometric_elbow_flexion(&ts, side, gh, i)?).abs().to_degrees()))
                .collect();
            let flex_c: Vec<f64> = (0..ts.len).filter(|&i| complete[i]).map(|i| flex[i].to_degrees()).collect();
            let (p5, p95) = (percentile(flex_c.clone(), 0.05), percentile(flex_c, 0.95));
            let (dmed, d95) = (median(diffs.clone()), percentile(diffs, 0.95));
            let (period, r) = dominant_period(flex, ts.rate_hz, 0.6, 1.6);
            eprintln!(
                "  {side:?} arm: solved {solved} of {} frames ({solved_complete} of the {n_complete} complete); \
                 elbow flexion p5..p95 {p5:.0}..{p95:.0} deg; |IK - marker geometry| median {dmed:.1} p95 {d95:.1} \
                 deg; autocorrelation peak at {period:.2} s (r = {r:.2})",
                ts.len
            );
            // Six landmarks per arm determine all 7 joints: every complete frame is solved.
            assert_eq!(solved_complete, n_complete, "{f} {side:?}: complete frames not solved");
            // Propulsion flexes and extends the elbow by tens of degrees, never to the limits.
            assert!(p5 > 5.0 && p95 < 120.0 && p95 - p5 > 40.0, "{f} {side:?}: elbow flexion {p5}..{p95} deg");
            // The IK angle against the angle at the elbow centre between the shoulder and wrist
            // centres, computed from the markers without the model.
            assert!(dmed < 6.0 && d95 < 15.0, "{f} {side:?}: IK vs geometric elbow {dmed} / {d95} deg");
            assert!(r > 0.8, "{f} {side:?}: elbow flexion not periodic (r = {r})");
            if f.ends_with("wc2.trc") {
                // README: both hands cycle every 0.99 s, a push every 1.00 s on both wheels.
                assert!((period - 1.0).abs() < 0.1, "{f} {side:?}: period {period} s");
            }
        }

        // Diagnostics of the shoulder, landmarks only (pass 1 settings), complete frames.
        // (a) A functional shoulder centre: a sphere fitted to the elbow centre in the thorax frame.
        let mut cal3 = Calibration { params: cal.params.clone(), offsets: cal.offsets.clone(), notes: vec![] };
        let mut radii = Vec::new();
        for side in [Side::Right, Side::Left] {
            let s = px(side);
            let ejc: Vec<V3> = (0..ts.len)
                .filter_map(|i| Some((at(&ts, &format!("{s}LE"), i)? + at(&ts, &format!("{s}ME"), i)?) * 0.5))
                .collect();
            let (c, r, res) = sphere_fit(&ejc).unwrap();
            let gh = V3::from(cal.params.shoulder(side));
            eprintln!(
                "  {side:?} functional shoulder centre {:.1?} mm (radius {:.1} mm, fit |residual| median {:.1} mm), \
                 {:.1} mm from the acromion-rule centre",
                (c * 1e3).as_slice(),
                r * 1e3,
                res * 1e3,
                (c - gh).norm() * 1e3
            );
            // The elbow centre moves on a sphere about a thorax-fixed point to within a few mm.
            assert!(res < 0.003, "{f} {side:?}: sphere fit residual {res} m");
            radii.push(r);
            match side {
                Side::Right => cal3.params.shoulder_r_m = [c.x, c.y, c.z],
                Side::Left => cal3.params.shoulder_l_m = [c.x, c.y, c.z],
            }
        }
        cal3.params.upper_arm_length_m = Some(0.5 * (radii[0] + radii[1]));
        let lu3 = cal3.params.upper_arm().length_m;
        for n in ["RLE", "RME", "LLE", "LME"] {
            let mut d = cal3.offsets.get(n).unwrap().clone();
            d.offset[1] = -lu3;
            cal3.offsets.insert(d);
        }
        let model3 = build_model(&cal3);
        let pass3 = run_pass(&model3, &ts);
        // (b) The glenohumeral centre translating with the acromion (arm markers shifted back by
        // the acromion's displacement from its mean), acromion rule otherwise.
        let moved = follow_acromion(&ts);
        let cal4 = calibrate(&moved);
        let model4 = build_model(&cal4);
        let pass4 = run_pass(&model4, &moved);
        let stats = |p: &Pass| {
            let v = complete_frame_rms(p, &lm_all, &complete);
            (median(v.clone()), percentile(v, 0.95))
        };
        let (s1, s3, s4) = (stats(&pass1), stats(&pass3), stats(&pass4));
        eprintln!(
            "  landmarks only, complete frames, landmark RMS median / p95 (mm): acromion rule {:.1} / {:.1}; \
             functional centre {:.1} / {:.1}; centre moving with the acromion {:.1} / {:.1}",
            s1.0 * 1e3,
            s1.1 * 1e3,
            s3.0 * 1e3,
            s3.1 * 1e3,
            s4.0 * 1e3,
            s4.1 * 1e3
        );
        report_markers("functional centre", &model3, &pass3);
        report_markers("moving centre", &model4, &pass4);
        // Both shoulder models fit better than the acromion rule: the residual tail above is the
        // shoulder girdle, not the arm.
        assert!(s3.0 < s1.0 && s3.1 < 0.013, "{f}: functional shoulder centre: median {} p95 {} m", s3.0, s3.1);
        assert!(s4.1 < 0.016 && s4.1 < s1.1, "{f}: a centre moving with the acromion leaves p95 {} m", s4.1);
    }
}
