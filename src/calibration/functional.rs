//! Functional calibration of the arm model from propulsion trials (see the module docs of
//! [`super`]): [`functional()`], the landmark check [`has_landmarks`] and the [`sphere_fit`].

use super::CalibrationError;
use crate::anthro::arm_urdf::{self, ArmModelParams, MarkerDef, MarkerOffsets};
use crate::anthro::deleva::{self, Segment};
use crate::anthro::subject_model::Calibrated;
use crate::ik::thorax::{ISB_THORAX_MARKERS, THORAX_FRAME, to_thorax_frame};
use crate::ik::trial::{IkTotals, map_markers, marker_label, solve_series};
use crate::ik::{IkOptions, IkSolver};
use crate::model::Model;
use crate::series::{Channel, ChannelKind, Samples, TimeSeries};
use crate::signal::window::median;
use crate::types::Side;
use nalgebra::{Matrix4, Vector3, Vector4};
use serde_json::json;
use std::collections::BTreeMap;

type V3 = Vector3<f64>;

/// An estimate needs at least this many frames with its markers.
pub const MIN_FRAMES: usize = 50;
/// A sphere fit of the elbow centre is accepted when its median |distance − radius| is below
/// this, m.
pub const SPHERE_MAX_RESIDUAL_M: f64 = 0.010;
/// ... and its radius within these multiples of de Leva's upper arm.
pub const SPHERE_RADIUS_PLAUSIBLE: (f64, f64) = (0.5, 1.5);

/// A cluster marker whose placement in one trial is farther than this from the estimate over
/// all trials is reported in the notes, m.
pub const CLUSTER_DISAGREE_M: f64 = 0.02;

/// The thorax-fixed markers: fixed at their mean thorax-frame positions, weight 0.
const THORAX_FIXED: [&str; 6] = ["IJ", "PX", "C7", "T8", "RAC", "LAC"];

/// One trial given to [`functional()`].
#[derive(Debug, Clone, Copy)]
pub struct CalibrationTrial<'a> {
    pub name: &'a str,
    /// Markers in the lab (m), e.g. the preprocess output.
    pub series: &'a TimeSeries,
    /// Model marker name -> recording label, where they differ.
    pub labels: &'a BTreeMap<String, String>,
}

/// Settings of [`functional()`].
#[derive(Debug, Clone)]
pub struct FunctionalOptions<'a> {
    /// Recording labels of IJ, PX, C7, T8 (the thorax frame; `[ik] thorax_markers`).
    pub thorax_markers: [&'a str; 4],
    /// Cluster markers the model does not know, by link (`[model.clusters]`).
    pub clusters: &'a BTreeMap<String, Vec<String>>,
    /// The first (landmarks-only) IK pass.
    pub ik: IkOptions,
}

/// The recording label of a model marker: the map's, else the thorax label for IJ..T8, else
/// the name itself.
fn label_of<'a>(name: &'a str, labels: &'a BTreeMap<String, String>, thorax: &[&'a str; 4]) -> &'a str {
    if let Some(l) = labels.get(name) {
        return l;
    }
    match ISB_THORAX_MARKERS.iter().position(|t| *t == name) {
        Some(k) => thorax[k],
        None => name,
    }
}

fn point_channel<'a>(ts: &'a TimeSeries, label: &str) -> Option<&'a [[f64; 3]]> {
    let find = |exact: bool| {
        ts.channels.iter().find_map(|c| match &c.samples {
            Samples::Point(v) if (exact && c.name == label) || (!exact && marker_label(&c.name) == label) => {
                Some(v.as_slice())
            }
            _ => None,
        })
    };
    find(true).or_else(|| find(false))
}

/// The model names of the markers a trial lacks for functional calibration: IJ, PX, C7, T8,
/// and on at least one side LE, ME, RS, US and M3 (or M2 and M5). Empty when it has them all.
pub fn has_landmarks(ts: &TimeSeries, labels: &BTreeMap<String, String>, thorax: [&str; 4]) -> Vec<String> {
    let has = |n: &str| point_channel(ts, label_of(n, labels, &thorax)).is_some();
    let mut missing: Vec<String> = ISB_THORAX_MARKERS.iter().filter(|n| !has(n)).map(|n| n.to_string()).collect();
    let side_missing = |side: Side| -> Vec<String> {
        let p = side.prefix();
        let mut v: Vec<String> =
            ["LE", "ME", "RS", "US"].iter().map(|b| format!("{p}{b}")).filter(|n| !has(n)).collect();
        let (m3, m2, m5) = (format!("{p}M3"), format!("{p}M2"), format!("{p}M5"));
        if !(has(&m3) || (has(&m2) && has(&m5))) {
            v.push(format!("{m3} (or {m2} and {m5})"));
        }
        v
    };
    let (r, l) = (side_missing(Side::Right), side_missing(Side::Left));
    if !r.is_empty() && !l.is_empty() {
        missing.extend(r);
        missing.extend(l);
    }
    missing
}

/// Least-squares sphere through points (|p − c|² = r², linear in c and r² − |c|²): centre,
/// radius and the median |distance − radius| (m). None for fewer than 4 points or a degenerate
/// (coplanar) set.
pub fn sphere_fit(pts: &[V3]) -> Option<(V3, f64, f64)> {
    if pts.len() < 4 {
        return None;
    }
    // Centred on the mean for conditioning.
    let m = pts.iter().sum::<V3>() / pts.len() as f64;
    let mut a = Matrix4::<f64>::zeros();
    let mut b = Vector4::<f64>::zeros();
    for p in pts {
        let d = p - m;
        let row = Vector4::new(2.0 * d.x, 2.0 * d.y, 2.0 * d.z, 1.0);
        a += row * row.transpose();
        b += row * d.norm_squared();
    }
    let x = a.lu().solve(&b)?;
    let c = V3::new(x[0], x[1], x[2]);
    let r = (x[3] + c.norm_squared()).sqrt();
    if !(r.is_finite() && c.iter().all(|v| v.is_finite())) {
        return None;
    }
    let res = median(pts.iter().map(|p| ((p - m - c).norm() - r).abs()).collect());
    Some((c + m, r, res))
}

/// Median and median absolute deviation.
fn median_mad(v: Vec<f64>) -> (f64, f64) {
    let m = median(v.clone());
    (m, median(v.iter().map(|x| (x - m).abs()).collect()))
}

fn median3(v: &[V3]) -> V3 {
    V3::new(
        median(v.iter().map(|p| p.x).collect()),
        median(v.iter().map(|p| p.y).collect()),
        median(v.iter().map(|p| p.z).collect()),
    )
}

fn def(name: &str, link: &str, o: V3, weight: f64) -> MarkerDef {
    MarkerDef { name: name.into(), link: link.into(), offset: [o.x + 0.0, o.y + 0.0, o.z + 0.0], weight }
}

fn mm(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// The arm model with its marker sidecar, as the model stage writes them.
pub fn model_of(p: &ArmModelParams, o: &MarkerOffsets) -> Result<Model, CalibrationError> {
    let urdf = arm_urdf::arms_urdf(p)?;
    let mut model = crate::model::urdf::load_str(&urdf, "calibration.urdf")?;
    let toml = arm_urdf::arms_markers_toml(p, o)?;
    let specs = crate::model::markers::parse_markers(toml.as_bytes(), "calibration.markers.toml")?;
    model.set_markers(&specs)?;
    Ok(model)
}

/// The trial's markers in the thorax frame, channels renamed to the model's names (`names`;
/// those the recording lacks are left out).
fn canonical(
    t: &CalibrationTrial,
    names: &[String],
    thorax: [&str; 4],
) -> Result<(TimeSeries, usize), CalibrationError> {
    let th =
        to_thorax_frame(t.series, thorax).map_err(|source| CalibrationError::Ik { trial: t.name.into(), source })?;
    let without: usize = th.meta.get("thorax_frame.frames_without").and_then(|v| v.parse().ok()).unwrap_or(0);
    let mut out = TimeSeries::new(t.name, th.rate_hz, th.start_s, th.len);
    out.frame = th.frame.clone();
    for n in names {
        if let Some(v) = point_channel(&th, label_of(n, t.labels, &thorax)) {
            out.push(Channel::point(n.clone(), ChannelKind::Marker, "m", "m", v.to_vec()));
        }
    }
    Ok((out, th.len - without))
}

/// The pooled frames of all trials, by model name (None where missing).
struct Pool {
    len: usize,
    pts: BTreeMap<String, Vec<Option<V3>>>,
}

impl Pool {
    fn new(series: &[TimeSeries]) -> Pool {
        let len = series.iter().map(|s| s.len).sum();
        let mut pts: BTreeMap<String, Vec<Option<V3>>> = BTreeMap::new();
        let mut off = 0;
        for s in series {
            for c in &s.channels {
                if let Samples::Point(v) = &c.samples {
                    let col = pts.entry(c.name.clone()).or_insert_with(|| vec![None; len]);
                    for (i, p) in v.iter().enumerate() {
                        col[off + i] = p.iter().all(|x| x.is_finite()).then(|| V3::from(*p));
                    }
                }
            }
            off += s.len;
        }
        Pool { len, pts }
    }
    fn at(&self, name: &str, i: usize) -> Option<V3> {
        self.pts.get(name).and_then(|v| v[i])
    }
    fn present(&self, name: &str) -> Vec<V3> {
        self.pts.get(name).map(|v| v.iter().flatten().copied().collect()).unwrap_or_default()
    }
    fn mid(&self, a: &str, b: &str, i: usize) -> Option<V3> {
        Some((self.at(a, i)? + self.at(b, i)?) * 0.5)
    }
}

/// What was measured on one side.
#[derive(Default)]
struct SideEst {
    shoulder: Option<V3>,
    upper: Option<f64>,
    fore: Option<f64>,
    hand: Option<f64>,
    elbow_w: Option<f64>,
    wrist_w: Option<f64>,
    /// With M3: (across, along) of M2 and M5 from M3 in the hand frame; without: M2–M5 distance.
    m2: Option<(f64, f64)>,
    m5: Option<(f64, f64)>,
    breadth: Option<f64>,
    has_m3: bool,
}

/// Functional calibration of the model `start` (the subject's de Leva model with the `[model]`
/// settings; lengths set there are kept) from `trials`, pooled: see the module docs of
/// [`super`]. The result's model has its thorax at the origin with identity orientation: its
/// world is the thorax frame, so the IK must run with `[ik] frame = "thorax"`.
pub fn functional(
    start: &ArmModelParams,
    trials: &[CalibrationTrial],
    opts: &FunctionalOptions,
) -> Result<Calibrated, CalibrationError> {
    if trials.is_empty() {
        return Err(CalibrationError::NoTrials);
    }
    let thorax = opts.thorax_markers;
    let clusters: Vec<(String, String)> =
        opts.clusters.iter().flat_map(|(link, ns)| ns.iter().map(move |n| (n.clone(), link.clone()))).collect();
    let mut names = arm_urdf::known_marker_names();
    names.extend(clusters.iter().map(|(n, _)| n.clone()));
    let mut series = Vec::new();
    let mut with_frame = 0;
    let mut notes = Vec::new();
    for t in trials {
        let missing = has_landmarks(t.series, t.labels, thorax);
        if !missing.is_empty() {
            return Err(CalibrationError::MissingLandmarks { trial: t.name.into(), missing });
        }
        let (c, n) = canonical(t, &names, thorax)?;
        notes.push(format!("functional calibration: trial {}: {} frames, {n} with a thorax frame", t.name, c.len));
        with_frame += n;
        series.push(c);
    }
    let pool = Pool::new(&series);
    let need = |what: &str, frames: usize| {
        if frames < MIN_FRAMES {
            Err(CalibrationError::TooFewFrames { what: what.into(), frames, need: MIN_FRAMES })
        } else {
            Ok(())
        }
    };
    need("thorax frame", with_frame)?;

    let mut p = start.clone();
    p.thorax_position_m = [0.0; 3];
    p.thorax_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut o = MarkerOffsets::default();
    let mut sources: BTreeMap<String, String> = BTreeMap::new();
    let mut est = serde_json::Map::new();
    let mut markers_json = serde_json::Map::new();
    est.insert("frames".into(), json!(pool.len));
    est.insert("frames_with_thorax_frame".into(), json!(with_frame));

    // Thorax markers: mean thorax-frame position, weight 0.
    let mut means: BTreeMap<&str, V3> = BTreeMap::new();
    for n in THORAX_FIXED {
        let v = pool.present(n);
        if v.len() < MIN_FRAMES {
            notes.push(format!("{n}: in {} frames only; kept at its default placement", v.len()));
            continue;
        }
        let m = v.iter().sum::<V3>() / v.len() as f64;
        let spread = (v.iter().map(|x| (x - m).norm_squared()).sum::<f64>() / v.len() as f64).sqrt();
        means.insert(n, m);
        o.insert(def(n, "thorax", m, 0.0));
        let src = "mean thorax-frame position (weight 0: fixed to the thorax, reported only)";
        sources.insert(n.into(), src.into());
        markers_json.insert(
            n.into(),
            json!({"link": "thorax", "offset_m": [mm(m.x), mm(m.y), mm(m.z)], "weight": 0.0, "source": src,
                   "spread_m": mm(spread), "spread": "RMS distance from the mean", "frames": v.len()}),
        );
    }

    // Per side: joint centres, lengths, breadths.
    let dl = |s: Segment| deleva::length_m(p.sex, s, p.height_m);
    let mut sides: Vec<(Side, SideEst)> = Vec::new();
    for side in [Side::Right, Side::Left] {
        let px = side.prefix();
        let n = |b: &str| format!("{px}{b}");
        let (le, me, rs, us, m2, m3, m5) = (n("LE"), n("ME"), n("RS"), n("US"), n("M2"), n("M3"), n("M5"));
        let sfx = side.suffix();
        let mut s = SideEst { has_m3: pool.present(&m3).len() >= MIN_FRAMES, ..Default::default() };
        let ejc: Vec<Option<V3>> = (0..pool.len).map(|i| pool.mid(&le, &me, i)).collect();
        let wjc: Vec<Option<V3>> = (0..pool.len).map(|i| pool.mid(&rs, &us, i)).collect();
        let end: Vec<Option<V3>> =
            (0..pool.len).map(|i| if s.has_m3 { pool.at(&m3, i) } else { pool.mid(&m2, &m5, i) }).collect();
        let e_pts: Vec<V3> = ejc.iter().flatten().copied().collect();
        if e_pts.len() < MIN_FRAMES {
            notes.push(format!("{side:?} arm: elbow centre in {} frames only; not calibrated", e_pts.len()));
            sides.push((side, s));
            continue;
        }
        // Shoulder centre.
        let lu_dl = dl(Segment::UpperArm);
        let fit = sphere_fit(&e_pts);
        let ok = fit.is_some_and(|(_, r, res)| {
            r > SPHERE_RADIUS_PLAUSIBLE.0 * lu_dl
                && r < SPHERE_RADIUS_PLAUSIBLE.1 * lu_dl
                && res < SPHERE_MAX_RESIDUAL_M
        });
        let gh = match (fit, ok) {
            (Some((c, r, res)), true) => {
                est.insert(
                    format!("shoulder_centre{sfx}"),
                    json!({"m": [mm(c.x), mm(c.y), mm(c.z)], "source": format!("sphere fit of the elbow centre (mid {le}, {me}) in the thorax frame"),
                           "radius_m": mm(r), "spread_m": mm(res), "spread": "median |distance - radius| of the elbow centre", "frames": e_pts.len()}),
                );
                c
            }
            _ => {
                let why = match fit {
                    Some((_, r, res)) => format!("radius {:.0} mm, residual {:.1} mm", r * 1e3, res * 1e3),
                    None => "degenerate".into(),
                };
                let (ac, other) = match side {
                    Side::Right => (means.get("RAC"), means.get("LAC")),
                    Side::Left => (means.get("LAC"), means.get("RAC")),
                };
                let (c, src) = match (ac, other) {
                    (Some(a), Some(b)) => (
                        a - V3::y() * p.shoulder_drop_frac * (a - b).norm(),
                        format!("acromion rule ({} x acromion distance below {px}AC)", p.shoulder_drop_frac),
                    ),
                    _ => (V3::from(start.shoulder(side)), "default (anatomical estimate)".to_string()),
                };
                notes.push(format!("{side:?} shoulder centre: sphere fit rejected ({why}); {src}"));
                est.insert(
                    format!("shoulder_centre{sfx}"),
                    json!({"m": [mm(c.x), mm(c.y), mm(c.z)], "source": src, "rejected_sphere_fit": why}),
                );
                c
            }
        };
        s.shoulder = Some(gh);
        let dist = |a: &[Option<V3>], b: &dyn Fn(usize) -> Option<V3>| -> Vec<f64> {
            a.iter().enumerate().filter_map(|(i, x)| Some((x.as_ref()? - b(i)?).norm())).collect()
        };
        let mut length = |key: &str, v: Vec<f64>, src: String| -> Option<f64> {
            if v.len() < MIN_FRAMES {
                notes.push(format!("{key}{sfx}: {} frames only; not measured", v.len()));
                return None;
            }
            let n = v.len();
            let (m, mad) = median_mad(v);
            est.insert(
                format!("{key}{sfx}"),
                json!({"m": mm(m), "source": src, "spread_m": mm(mad), "spread": "median absolute deviation over frames", "frames": n}),
            );
            Some(m)
        };
        s.upper = length("upper_arm", dist(&ejc, &|_| Some(gh)), "median shoulder centre to elbow centre".into());
        s.fore =
            length("forearm", dist(&wjc, &|i| ejc[i]), format!("median elbow centre to wrist centre (mid {rs}, {us})"));
        let end_name = if s.has_m3 { m3.clone() } else { format!("mid({m2}, {m5})") };
        s.hand = length("hand", dist(&end, &|i| wjc[i]), format!("median wrist centre to {end_name}"));
        let pair = |a: &str, b: &str| -> Vec<f64> {
            (0..pool.len).filter_map(|i| Some((pool.at(a, i)? - pool.at(b, i)?).norm())).collect()
        };
        s.elbow_w = length("elbow_breadth", pair(&le, &me), format!("median {le}-{me} distance"));
        s.wrist_w = length("wrist_breadth", pair(&rs, &us), format!("median {rs}-{us} distance"));
        if s.has_m3 {
            for (mk, slot) in [(&m2, 0), (&m5, 1)] {
                let (mut across, mut along) = (Vec::new(), Vec::new());
                for (i, w) in wjc.iter().enumerate() {
                    let (Some(w), Some(c), Some(x)) = (*w, pool.at(&m3, i), pool.at(mk, i)) else { continue };
                    // Hand frame (static_refine's convention): Y from the grip point (M3) to the
                    // wrist centre; the metacarpal's distance from that axis is "across".
                    let y = (w - c).normalize();
                    let d = x - c;
                    let a = d.dot(&y);
                    along.push(a);
                    across.push((d - y * a).norm());
                }
                if across.len() >= MIN_FRAMES {
                    let n = across.len();
                    let ((ac, ac_mad), (al, al_mad)) = (median_mad(across), median_mad(along));
                    est.insert(
                        format!("{mk}_from_{m3}"),
                        json!({"across_m": mm(ac), "along_m": mm(al), "spread_m": [mm(ac_mad), mm(al_mad)],
                               "spread": "median absolute deviation over frames", "frames": n,
                               "source": format!("{mk} - {m3} in the hand frame (Y from {m3} to the wrist centre)")}),
                    );
                    if slot == 0 {
                        s.m2 = Some((ac, al));
                    } else {
                        s.m5 = Some((ac, al));
                    }
                }
            }
        } else {
            s.breadth = length("hand_breadth", pair(&m2, &m5), format!("median {m2}-{m5} distance"));
        }
        sides.push((side, s));
    }
    // Lengths: the two sides averaged; a length given in [model] wins.
    let avg = |f: &dyn Fn(&SideEst) -> Option<f64>| -> Option<f64> {
        let v: Vec<f64> = sides.iter().filter_map(|(_, s)| f(s)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let (ua, fa, ha) = (avg(&|s| s.upper), avg(&|s| s.fore), avg(&|s| s.hand));
    if ua.is_none() || fa.is_none() || ha.is_none() {
        return Err(CalibrationError::TooFewFrames {
            what: "segment lengths (elbow, wrist centres and the hand's metacarpals on one arm at least)".into(),
            frames: 0,
            need: MIN_FRAMES,
        });
    }
    p.upper_arm_length_m = start.upper_arm_length_m.or(ua);
    p.forearm_length_m = start.forearm_length_m.or(fa);
    p.hand_length_m = start.hand_length_m.or(ha);
    for (key, configured) in
        [("upper_arm", start.upper_arm_length_m), ("forearm", start.forearm_length_m), ("hand", start.hand_length_m)]
    {
        if configured.is_some() {
            notes.push(format!("{key} length: the configured value is kept (the measured one is in the report)"));
        }
    }
    est.insert(
        "lengths".into(),
        json!({"upper_arm_m": p.upper_arm().length_m, "forearm_m": p.forearm().length_m, "hand_m": p.hand().length_m,
               "source": "the two sides' medians averaged (the model is symmetric); a [model] length wins"}),
    );
    if let Some(w) = avg(&|s| s.elbow_w) {
        p.elbow_width_m = w;
    }
    if let Some(w) = avg(&|s| s.wrist_w) {
        p.wrist_width_m = w;
    }
    if let Some(w) = avg(&|s| s.breadth) {
        p.hand_breadth_m = w;
    }
    for (side, s) in &sides {
        if let Some(gh) = s.shoulder {
            match side {
                Side::Right => p.shoulder_r_m = [gh.x, gh.y, gh.z],
                Side::Left => p.shoulder_l_m = [gh.x, gh.y, gh.z],
            }
        }
    }
    p.validate()?;

    // Landmark placements about the model's joint centres.
    let (lu, lf, lh) = (p.upper_arm().length_m, p.forearm().length_m, p.hand().length_m);
    let lw = p.landmark_weight;
    let mut place = |o: &mut MarkerOffsets, name: String, link: String, off: V3, src: String| {
        markers_json.insert(
            name.clone(),
            json!({"link": link, "offset_m": [mm(off.x), mm(off.y), mm(off.z)], "weight": lw, "source": src}),
        );
        sources.insert(name.clone(), src);
        o.insert(def(&name, &link, off, lw));
    };
    for (side, s) in &sides {
        let (px, sx, k) = (side.prefix(), side.suffix(), side.lateral_sign());
        if let Some(w) = s.elbow_w {
            let src = format!("elbow centre (0, -upper arm, 0) ± half the {px}LE-{px}ME breadth");
            place(&mut o, format!("{px}LE"), format!("humerus{sx}"), V3::new(0.0, -lu, k * 0.5 * w), src.clone());
            place(&mut o, format!("{px}ME"), format!("humerus{sx}"), V3::new(0.0, -lu, -k * 0.5 * w), src);
        }
        if let Some(w) = s.wrist_w {
            let src = format!("wrist centre (0, -forearm, 0) ± half the {px}RS-{px}US breadth (radial forward)");
            place(&mut o, format!("{px}RS"), format!("radius{sx}"), V3::new(0.5 * w, -lf, 0.0), src.clone());
            place(&mut o, format!("{px}US"), format!("radius{sx}"), V3::new(-0.5 * w, -lf, 0.0), src);
        }
        if s.has_m3 {
            let g = p.grip(*side);
            place(&mut o, format!("{px}M3"), format!("hand{sx}"), V3::from(g), "the grip point (0, -hand, 0)".into());
            if let Some((ac, al)) = s.m2 {
                let src = format!("measured from {px}M3 in the hand frame (radial side)");
                place(&mut o, format!("{px}M2"), format!("hand{sx}"), V3::new(ac, -lh + al, 0.0), src);
            }
            if let Some((ac, al)) = s.m5 {
                let src = format!("measured from {px}M3 in the hand frame (ulnar side)");
                place(&mut o, format!("{px}M5"), format!("hand{sx}"), V3::new(-ac, -lh + al, 0.0), src);
            }
        } else if let Some(b) = s.breadth {
            let src = format!("grip point ± half the {px}M2-{px}M5 breadth");
            place(&mut o, format!("{px}M2"), format!("hand{sx}"), V3::new(0.5 * b, -lh, 0.0), src.clone());
            place(&mut o, format!("{px}M5"), format!("hand{sx}"), V3::new(-0.5 * b, -lh, 0.0), src);
        }
    }

    // Cluster markers: the model's own (UA*, FA*) that the recording has, and the configured ones.
    let mut to_place: Vec<(String, String)> = arm_urdf::marker_set()
        .into_iter()
        .filter(|(n, _)| arm_urdf::is_cluster(n) && pool.present(n).len() >= MIN_FRAMES)
        .collect();
    to_place.extend(clusters.iter().cloned());
    if !to_place.is_empty() {
        // Pass 1: the bony landmarks only (the model's clusters at weight 0, configured ones absent).
        let mut o1 = o.clone();
        for (n, _) in arm_urdf::marker_set().iter().filter(|(n, _)| arm_urdf::is_cluster(n)) {
            if let Some(mut d) = arm_urdf::default_marker(&p, n) {
                d.weight = 0.0;
                o1.insert(d);
            }
        }
        let model = model_of(&p, &o1)?;
        // Per marker, per trial: the bone-frame positions.
        let mut per: BTreeMap<String, Vec<Vec<V3>>> = BTreeMap::new();
        let mut data = crate::dynamics::Data::new(&model);
        let links: BTreeMap<&str, usize> =
            to_place.iter().filter_map(|(_, l)| Some((l.as_str(), model.frame_index(l)?))).collect();
        let mut lm_rms = Vec::new();
        let lm_idx: Vec<usize> = model
            .markers()
            .iter()
            .enumerate()
            .filter(|(_, m)| m.link != "thorax" && !arm_urdf::is_cluster(&m.name) && m.weight > 0.0)
            .map(|(k, _)| k)
            .collect();
        for (ti, (t, ts)) in trials.iter().zip(&series).enumerate() {
            let map = map_markers(&model, ts, &BTreeMap::new());
            let mut solver = IkSolver::new(&model, opts.ik);
            let mut totals = IkTotals::default();
            let out = solve_series(&mut solver, ts, &map, &mut totals)
                .map_err(|source| CalibrationError::Ik { trial: t.name.into(), source })?;
            let qcols: Vec<&[f64]> = model
                .joints()
                .iter()
                .map(|j| match out.channel(&format!("q.{}", j.name)).map(|c| &c.samples) {
                    Some(Samples::Scalar(v)) => v.as_slice(),
                    _ => &[][..],
                })
                .collect();
            let res: Vec<&[f64]> = lm_idx
                .iter()
                .map(|&k| match out.channel(&format!("residual.{}", model.markers()[k].name)).map(|c| &c.samples) {
                    Some(Samples::Scalar(v)) => v.as_slice(),
                    _ => &[][..],
                })
                .collect();
            let mut q = vec![0.0; model.nq()];
            for i in 0..ts.len {
                let r: Vec<f64> = res.iter().filter_map(|c| c.get(i).copied()).filter(|x| x.is_finite()).collect();
                if !r.is_empty() {
                    lm_rms.push((r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt());
                }
                for (j, c) in qcols.iter().enumerate() {
                    q[j] = c.get(i).copied().unwrap_or(f64::NAN);
                }
                crate::dynamics::kinematics::frames_forward_kinematics(&model, &mut data, &q)?;
                for (n, link) in &to_place {
                    let Some(&f) = links.get(link.as_str()) else { continue };
                    let pl = &data.o_mf[f];
                    if !pl.translation.iter().chain(pl.rotation.iter()).all(|v| v.is_finite()) {
                        continue;
                    }
                    let Some(x) = ts.channel(n).and_then(|c| match &c.samples {
                        Samples::Point(v) => v.get(i).filter(|p| p.iter().all(|c| c.is_finite())).map(|p| V3::from(*p)),
                        Samples::Scalar(_) => None,
                    }) else {
                        continue;
                    };
                    let e = per.entry(n.clone()).or_insert_with(|| vec![Vec::new(); trials.len()]);
                    e[ti].push(pl.rotation.transpose() * (x - pl.translation));
                }
            }
        }
        est.insert("first_pass_landmark_rms_median_m".into(), json!(mm(median(lm_rms))));
        let cw = p.cluster_weight;
        for (n, link) in &to_place {
            let by_trial = per.get(n).map(Vec::as_slice).unwrap_or(&[]);
            let v: Vec<V3> = by_trial.iter().flatten().copied().collect();
            if v.len() < MIN_FRAMES {
                notes.push(format!("cluster marker {n}: {} frames with a pose of {link}; not placed", v.len()));
                continue;
            }
            // Each trial's median, then the median over the trials: one trial with swapped or
            // moved markers does not drag the others' placement.
            let medians: Vec<(usize, V3)> = by_trial
                .iter()
                .enumerate()
                .filter(|(_, f)| f.len() >= MIN_FRAMES / 5)
                .map(|(i, f)| (i, median3(f)))
                .collect();
            let m = median3(&medians.iter().map(|(_, m)| *m).collect::<Vec<_>>());
            let spread = median(v.iter().map(|x| (x - m).norm()).collect());
            let mut per_trial = serde_json::Map::new();
            for (i, t) in &medians {
                per_trial.insert(trials[*i].name.to_string(), json!([mm(t.x), mm(t.y), mm(t.z)]));
                let d = (t - m).norm();
                if medians.len() > 1 && d > CLUSTER_DISAGREE_M {
                    notes.push(format!(
                        "cluster marker {n}: in trial {} it sits {:.0} mm from its placement in the other trials \
                         (labels swapped, or the marker moved between sessions?)",
                        trials[*i].name,
                        d * 1e3
                    ));
                }
            }
            let src = if medians.len() > 1 {
                format!(
                    "median over the trials of the median position in {link} over a first IK pass on the bony landmarks"
                )
            } else {
                format!("median position in {link} over a first IK pass on the bony landmarks")
            };
            markers_json.insert(
                n.clone(),
                json!({"link": link, "offset_m": [mm(m.x), mm(m.y), mm(m.z)], "weight": cw, "source": src,
                       "spread_m": mm(spread), "spread": "median distance from the estimate in the bone frame", "frames": v.len(),
                       "per_trial_m": per_trial}),
            );
            sources.insert(n.clone(), src);
            o.insert(def(n, link, m, cw));
        }
    }
    est.insert("markers".into(), serde_json::Value::Object(markers_json));
    // A last check that the result builds.
    model_of(&p, &o)?;
    Ok(Calibrated {
        trials: trials.iter().map(|t| t.name.to_string()).collect(),
        params: p,
        offsets: o,
        marker_sources: sources,
        estimates: serde_json::Value::Object(est),
        notes,
        world_frame: THORAX_FRAME.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Sex;

    fn close(a: V3, b: V3, tol: f64) -> bool {
        (a - b).norm() < tol
    }

    #[test]
    fn sphere_fit_recovers_a_known_sphere_from_a_cap() {
        // Points on a 40° cap of a sphere of radius 0.31 m about (0.1, -0.05, 0.2), in rings.
        let c = V3::new(0.1, -0.05, 0.2);
        let mut pts = Vec::new();
        for i in 0..20 {
            let polar = (5.0 + 2.0 * i as f64).to_radians();
            for j in 0..12 {
                let az = (30.0 * j as f64).to_radians();
                pts.push(c + V3::new(polar.sin() * az.cos(), -polar.cos(), polar.sin() * az.sin()) * 0.31);
            }
        }
        let (cc, r, res) = sphere_fit(&pts).unwrap();
        assert!(close(cc, c, 1e-9) && (r - 0.31).abs() < 1e-9 && res < 1e-9, "{cc:?} {r} {res}");
        assert!(sphere_fit(&pts[..3]).is_none());
    }

    /// Truth: a model with known lengths, breadths, shoulder centres and cluster placements.
    fn truth() -> (ArmModelParams, MarkerOffsets) {
        let mut p = ArmModelParams::new(Sex::Male, 1.80, 75.0);
        p.upper_arm_length_m = Some(0.30);
        p.forearm_length_m = Some(0.26);
        p.hand_length_m = Some(0.09);
        let mut o = MarkerOffsets::default();
        for side in [Side::Right, Side::Left] {
            let (px, sx, k) = (side.prefix(), side.suffix(), side.lateral_sign());
            let mut put = |n: &str, link: &str, off: [f64; 3], w: f64| {
                o.insert(MarkerDef { name: format!("{px}{n}"), link: format!("{link}{sx}"), offset: off, weight: w })
            };
            put("LE", "humerus", [0.0, -0.30, k * 0.04], 1.0);
            put("ME", "humerus", [0.0, -0.30, -k * 0.04], 1.0);
            put("RS", "radius", [0.03, -0.26, 0.0], 1.0);
            put("US", "radius", [-0.03, -0.26, 0.0], 1.0);
            put("M3", "hand", [0.0, -0.09, 0.0], 1.0);
            put("M5", "hand", [-0.035, -0.09 + 0.015, 0.0], 1.0);
            put("AS", "humerus", [0.03, -0.12, k * 0.05], 0.5);
            put("PS", "humerus", [-0.02, -0.13, k * 0.055], 0.5);
            put("AI", "humerus", [0.03, -0.22, k * 0.045], 0.5);
            put("PI", "humerus", [-0.02, -0.23, k * 0.05], 0.5);
        }
        (p, o)
    }

    /// Lab markers of the truth model moving through postures while the thorax travels and turns.
    fn lab_series(frames: usize) -> TimeSeries {
        let (p, o) = truth();
        let model = model_of(&p, &o).unwrap();
        let mut data = crate::dynamics::Data::new(&model);
        let mut pts: Vec<Vec<[f64; 3]>> = vec![Vec::with_capacity(frames); model.markers().len()];
        for f in 0..frames {
            let t = f as f64 / 100.0;
            let q: Vec<f64> = model
                .joints()
                .iter()
                .map(|j| {
                    let base = j.name.trim_end_matches("_r").trim_end_matches("_l");
                    let l = if j.name.ends_with("_l") { 0.3 } else { 0.0 };
                    (match base {
                        "shoulder_elv_plane" => 40.0 + 30.0 * (1.3 * t + l).sin(),
                        "shoulder_elv" => 45.0 + 25.0 * (2.1 * t + l).sin(),
                        "shoulder_rot" => 15.0 * (0.7 * t).sin(),
                        "elbow_flex" => 60.0 + 30.0 * (3.0 * t + l).sin(),
                        "pro_sup" => 20.0 * (1.7 * t).sin(),
                        "wrist_flex" => 15.0 * (2.3 * t).sin(),
                        _ => 5.0 * (1.1 * t).sin(),
                    })
                    .to_radians()
                })
                .collect();
            crate::dynamics::kinematics::frames_forward_kinematics(&model, &mut data, &q).unwrap();
            // Thorax in the lab: travelling along X, turning about Y, leaning forward.
            let (yaw, lean) = (0.3 * (0.5 * t).sin(), 0.25 + 0.05 * (1.9 * t).sin());
            let r = nalgebra::Rotation3::from_euler_angles(0.0, yaw, -lean);
            let tr = V3::new(0.8 * t, 1.0, 0.1 * t);
            for (k, x) in data.marker_world.iter().enumerate() {
                let lab = r * x + tr;
                pts[k].push([lab.x, lab.y, lab.z]);
            }
        }
        let mut ts = TimeSeries::new("truth", 100.0, 0.0, frames);
        for (k, m) in model.markers().iter().enumerate() {
            // The lab calls the 3rd metacarpal R3M / L3M.
            let label = match m.name.as_str() {
                "RM3" => "S1:R3M".to_string(),
                "LM3" => "S1:L3M".to_string(),
                n => format!("S1:{n}"),
            };
            let mut v = std::mem::take(&mut pts[k]);
            // A few frames without IJ: no thorax frame there.
            if m.name == "IJ" {
                for p in v.iter_mut().skip(10).take(5) {
                    *p = [f64::NAN; 3];
                }
            }
            ts.push(Channel::point(label, ChannelKind::Marker, "m", "mm", v));
        }
        ts
    }

    #[test]
    fn recovers_the_truth_model_from_movement_alone() {
        let ts = lab_series(400);
        let labels: BTreeMap<String, String> =
            [("RM3", "R3M"), ("LM3", "L3M")].iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
        let clusters: BTreeMap<String, Vec<String>> = [Side::Right, Side::Left]
            .iter()
            .map(|s| {
                (
                    format!("humerus{}", s.suffix()),
                    ["AS", "PS", "AI", "PI"].iter().map(|c| format!("{}{c}", s.prefix())).collect(),
                )
            })
            .collect();
        let opts =
            FunctionalOptions { thorax_markers: ISB_THORAX_MARKERS, clusters: &clusters, ik: IkOptions::default() };
        // The start model: another subject's de Leva lengths; everything must come from the data.
        let start = ArmModelParams::new(Sex::Female, 1.60, 55.0);
        let c = functional(&start, &[CalibrationTrial { name: "t", series: &ts, labels: &labels }], &opts).unwrap();
        let (tp, to) = truth();
        let p = &c.params;
        for (got, want) in [
            (p.upper_arm().length_m, 0.30),
            (p.forearm().length_m, 0.26),
            (p.hand().length_m, 0.09),
            (p.elbow_width_m, 0.08),
            (p.wrist_width_m, 0.06),
        ] {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        for side in [Side::Right, Side::Left] {
            assert!(close(V3::from(p.shoulder(side)), V3::from(tp.shoulder(side)), 1e-6), "{side:?}");
        }
        assert_eq!(p.thorax_position_m, [0.0; 3]);
        // Every placement of the truth (landmarks and clusters) is recovered.
        for m in to.markers.values() {
            let got = c.offsets.get(&m.name).unwrap_or_else(|| panic!("{} not placed", m.name));
            assert_eq!(got.link, m.link, "{}", m.name);
            let tol = if m.name.ends_with('S') || m.name.ends_with('I') { 1e-4 } else { 1e-6 };
            assert!(
                close(V3::from(got.offset), V3::from(m.offset), tol),
                "{}: {:?} vs {:?}",
                m.name,
                got.offset,
                m.offset
            );
            assert!(c.marker_sources.contains_key(&m.name), "{}", m.name);
        }
        // Thorax markers at their thorax-frame position, weight 0, with a zero spread.
        let ij = c.offsets.get("PX").unwrap();
        let want = arm_urdf::default_marker(&tp, "PX").unwrap();
        assert!(close(V3::from(ij.offset), V3::from(want.offset), 1e-9) && ij.weight == 0.0);
        let e = &c.estimates;
        assert_eq!(e["frames"], 400);
        assert_eq!(e["frames_with_thorax_frame"], 395);
        assert!(e["shoulder_centre_r"]["source"].as_str().unwrap().contains("sphere fit"));
        assert!(e["shoulder_centre_l"]["spread_m"].as_f64().unwrap() < 1e-6);
        assert!(e["markers"]["RAS"]["spread_m"].as_f64().unwrap() < 1e-4);
        assert_eq!(c.world_frame, THORAX_FRAME);

        // Three trials, the longest with RAS and RPS swapped (more than half of all frames): the
        // placements are still the truth's (the median over the trials, not over the pooled
        // frames), and the notes name the odd trial.
        let mut swapped = lab_series(900);
        for ch in swapped.channels.iter_mut() {
            ch.name = match ch.name.as_str() {
                "S1:RAS" => "S1:RPS".into(),
                "S1:RPS" => "S1:RAS".into(),
                n => n.into(),
            };
        }
        let three = [
            CalibrationTrial { name: "t1", series: &ts, labels: &labels },
            CalibrationTrial { name: "odd", series: &swapped, labels: &labels },
            CalibrationTrial { name: "t3", series: &ts, labels: &labels },
        ];
        let c3 = functional(&start, &three, &opts).unwrap();
        for n in ["RAS", "RPS"] {
            let (got, want) = (c3.offsets.get(n).unwrap(), to.get(n).unwrap());
            assert!(close(V3::from(got.offset), V3::from(want.offset), 1e-4), "{n}: {:?}", got.offset);
            assert!(
                c3.notes.iter().any(|x| x.contains(&format!("cluster marker {n}: in trial odd"))),
                "{:?}",
                c3.notes
            );
        }
        assert!(!c3.notes.iter().any(|x| x.contains("in trial t1") || x.contains("RAI")), "{:?}", c3.notes);

        // A trial without the elbow landmarks on both sides is refused, naming them.
        let mut bad = ts.clone();
        bad.channels.retain(|ch| !ch.name.ends_with("LE"));
        let err =
            functional(&start, &[CalibrationTrial { name: "b", series: &bad, labels: &labels }], &opts).unwrap_err();
        assert!(err.to_string().contains("RLE") && err.to_string().contains("LLE"), "{err}");
    }
}
