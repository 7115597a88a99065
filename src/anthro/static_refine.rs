//! Refines the arm model from a static trial: the mean marker positions (m, ISB lab
//! frame) give the thorax pose, the shoulder, elbow and wrist centres and the grip
//! point, hence the segment lengths, and every marker's offset in its link frame.
//!
//! # What is measured, and how
//!
//! * Thorax frame (ISB, Wu et al. 2005) from IJ, PX, C7, T8: origin IJ; Y from the
//!   midpoint of PX and T8 to the midpoint of IJ and C7; Z perpendicular to the plane
//!   of IJ, C7 and that lower midpoint, pointing right; X = Y × Z (forward).
//! * Shoulder (glenohumeral) centre: the acromion marker moved down the thorax Y axis
//!   by `shoulder_drop_frac` (default 17 %, Rab et al. 2002) × the distance between
//!   the two acromion markers (with one acromion marker missing, × the configured
//!   shoulder width).
//! * Elbow centre: midpoint of the epicondyles LE, ME. Wrist centre: midpoint of the
//!   styloids RS, US. Grip point: midpoint of the metacarpal heads M2, M5 (≈ de Leva's
//!   MET3, the hand's distal endpoint).
//! * Lengths: shoulder-elbow (upper arm), elbow-wrist (forearm), wrist-grip (hand),
//!   per side; the model is symmetric, so the two sides are **averaged** (each side's
//!   value is in the notes). A side whose length is outside 0.5-1.5 × de Leva's for
//!   the subject is rejected as a labelling error (and said so). A length already set
//!   in the input parameters (e.g. measured with a tape, from the config) is kept.
//! * Thorax pose and shoulder centres: measured per side (not symmetrised).
//!
//! # Static posture and marker offsets
//!
//! The static trial is assumed to be the model's q = 0: arms hanging beside the trunk,
//! elbows extended, forearms in neutral rotation (thumbs forward), wrists straight. The
//! offsets are not taken in the thorax frame, though, but in anatomical segment frames
//! built from the same markers, which coincide with the link frames at q = 0:
//! humerus Y from the elbow to the shoulder centre and Z along the epicondyles (LE-ME,
//! pointing right); forearm (radius link) Y from the wrist to the elbow centre and X
//! along the styloids (US→RS, forward in neutral); hand Y from the grip point to the
//! wrist centre and X along the metacarpal heads (M5→M2). So a static posture that is
//! not exactly q = 0 does not bias the offsets where these landmarks are present.
//! Markers that define a joint centre (epicondyles, styloids, metacarpals) are placed
//! relative to that centre at its model position (0, -L, 0), so the model's joint
//! centres are the marker midpoints even when the two sides' lengths differ.
//!
//! # Missing markers
//!
//! A marker is missing when it is absent or not finite. Then: without all four thorax
//! markers the configured thorax pose and shoulder centres are kept; without a joint
//! centre the lengths that need it come from de Leva (or the configured length); a
//! segment frame that cannot be built falls back to the thorax axes (the q = 0
//! assumption); a marker whose offset cannot be measured keeps its default placement
//! ([`super::arm_urdf::default_marker`]). Each fallback is written to the notes.

use super::AnthroError;
use super::arm_urdf::{self, ArmModelParams, MarkerDef, MarkerOffsets};
use super::deleva::{self, Segment};
use crate::types::Side;
use nalgebra::{Matrix3, Vector3};
use std::collections::BTreeMap;

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// A measured length is accepted when within these multiples of de Leva's for the subject.
pub const LENGTH_PLAUSIBLE: (f64, f64) = (0.5, 1.5);

/// Mean positions of one static trial by marker name, m, ISB lab frame.
pub type StaticMarkers = BTreeMap<String, [f64; 3]>;

fn get(m: &StaticMarkers, name: &str) -> Option<V3> {
    m.get(name).filter(|p| p.iter().all(|c| c.is_finite())).map(|p| V3::from(*p))
}

fn mid(a: Option<V3>, b: Option<V3>) -> Option<V3> {
    Some((a? + b?) * 0.5)
}

fn rows(r: &M3) -> [[f64; 3]; 3] {
    [[r[(0, 0)], r[(0, 1)], r[(0, 2)]], [r[(1, 0)], r[(1, 1)], r[(1, 2)]], [r[(2, 0)], r[(2, 1)], r[(2, 2)]]]
}

fn from_rows(r: &[[f64; 3]; 3]) -> M3 {
    M3::from_fn(|i, j| r[i][j])
}

/// The ISB thorax frame (origin IJ, R_lab_thorax) from IJ, PX, C7, T8, or why not.
pub fn thorax_frame(m: &StaticMarkers) -> Result<(V3, M3), AnthroError> {
    let names = ["IJ", "PX", "C7", "T8"];
    let missing: Vec<&'static str> = names.iter().copied().filter(|n| get(m, n).is_none()).collect();
    if !missing.is_empty() {
        return Err(AnthroError::MissingThoraxMarkers { markers: missing });
    }
    let (ij, px, c7, t8) = match (get(m, "IJ"), get(m, "PX"), get(m, "C7"), get(m, "T8")) {
        (Some(a), Some(b), Some(c), Some(d)) => (a, b, c, d),
        _ => return Err(AnthroError::MissingThoraxMarkers { markers: names.to_vec() }),
    };
    let upper = (ij + c7) * 0.5;
    let lower = (px + t8) * 0.5;
    let y = upper - lower;
    let n = (c7 - ij).cross(&(lower - ij));
    if y.norm() < 1e-3 || n.norm() < 1e-6 {
        return Err(AnthroError::DegenerateThorax);
    }
    let y = y.normalize();
    let x = y.cross(&n.normalize()).normalize();
    let z = x.cross(&y);
    Ok((ij, M3::from_columns(&[x, y, z])))
}

/// Which axis a direction hint gives.
#[derive(Clone, Copy)]
enum Hint {
    X,
    Z,
}

/// A segment frame from its longitudinal direction `y` (distal → proximal) and a hint
/// for X or Z, each falling back to the axes of `fallback`; returns the frame and
/// whether each of the two came from markers.
fn segment_frame(y: Option<V3>, hint_axis: Hint, hint: Option<V3>, fallback: &M3) -> (M3, bool, bool) {
    let yv = y.filter(|v| v.norm() > 1e-6).map(|v| v.normalize());
    let y_meas = yv.is_some();
    let yv = yv.unwrap_or_else(|| fallback.column(1).into_owned());
    let col = match hint_axis {
        Hint::X => 0,
        Hint::Z => 2,
    };
    let ortho = |h: V3| {
        let h = h - yv * h.dot(&yv);
        (h.norm() > 1e-6 * (1.0 + h.norm())).then(|| h.normalize())
    };
    let (h, h_meas) = match hint.and_then(ortho) {
        Some(h) => (h, true),
        None => match ortho(fallback.column(col).into_owned()) {
            Some(h) => (h, false),
            None => return (*fallback, false, false),
        },
    };
    let r = match hint_axis {
        Hint::X => M3::from_columns(&[h, yv, h.cross(&yv)]),
        Hint::Z => M3::from_columns(&[yv.cross(&h), yv, h]),
    };
    (r, y_meas, h_meas)
}

/// Joint centres of one side (lab frame).
struct Centres {
    gh: Option<V3>,
    ejc: Option<V3>,
    wjc: Option<V3>,
    mcp: Option<V3>,
}

/// Decides one model length from the two sides' measurements.
fn decide_length(
    what: &str,
    configured: Option<f64>,
    per_side: [(Side, Option<f64>); 2],
    de_leva: f64,
    notes: &mut Vec<String>,
) -> Option<f64> {
    let mut ok = Vec::new();
    let mut said = Vec::new();
    for (side, v) in per_side {
        let sx = side.name();
        match v {
            None => said.push(format!("{sx}: not measurable")),
            Some(l) if l >= LENGTH_PLAUSIBLE.0 * de_leva && l <= LENGTH_PLAUSIBLE.1 * de_leva => {
                said.push(format!("{sx}: {l:.4} m"));
                ok.push(l);
            }
            Some(l) => said.push(format!(
                "{sx}: {l:.4} m REJECTED (outside {}-{} x de Leva's {de_leva:.4} m; mislabelled markers?)",
                LENGTH_PLAUSIBLE.0, LENGTH_PLAUSIBLE.1
            )),
        }
    }
    let measured = if ok.is_empty() { None } else { Some(ok.iter().sum::<f64>() / ok.len() as f64) };
    let detail = said.join(", ");
    match (configured, measured) {
        (Some(c), Some(m)) => {
            notes.push(format!("{what}: kept the configured {c:.4} m; static trial gave {m:.4} m ({detail})"));
            Some(c)
        }
        (Some(c), None) => {
            notes.push(format!("{what}: configured {c:.4} m ({detail})"));
            Some(c)
        }
        (None, Some(m)) => {
            let how = if ok.len() == 2 { "mean of both sides" } else { "one side only" };
            notes.push(format!("{what}: {m:.4} m from the static trial, {how} ({detail})"));
            Some(m)
        }
        (None, None) => {
            notes.push(format!("{what}: de Leva's {de_leva:.4} m (static trial: {detail})"));
            None
        }
    }
}

/// Refines `params` from a static trial's mean marker positions (m, ISB lab frame; see
/// the module docs for the method and fallbacks). Returns the refined parameters, the
/// measured marker placements (markers missing from it keep their defaults) and notes
/// saying where each quantity came from. Fails only when `params` or the result is
/// invalid.
pub fn refine(
    markers: &StaticMarkers,
    params: &ArmModelParams,
) -> Result<(ArmModelParams, MarkerOffsets, Vec<String>), AnthroError> {
    params.validate()?;
    let mut notes = Vec::new();
    let mut p = params.clone();
    notes.push(
        "static posture assumed to be the model's q = 0 (arms hanging, elbows extended, forearms neutral); \
         marker offsets are taken in anatomical segment frames from the static markers"
            .to_string(),
    );

    // Thorax.
    let thorax = match thorax_frame(markers) {
        Ok((o, r)) => {
            let up = r.column(1).dot(&V3::y());
            if up < std::f64::consts::FRAC_1_SQRT_2 {
                notes.push(format!(
                    "thorax: its Y axis is {:.0} deg from the lab's vertical; check the marker labels and the lab axes",
                    up.clamp(-1.0, 1.0).acos().to_degrees()
                ));
            }
            p.thorax_position_m = [o.x, o.y, o.z];
            p.thorax_rotation = rows(&r);
            notes.push(format!("thorax pose from IJ, PX, C7, T8: IJ at [{:.4}, {:.4}, {:.4}] m", o.x, o.y, o.z));
            Some((o, r))
        }
        Err(e) => {
            notes.push(format!("thorax: {e}; kept the configured thorax pose and shoulder centres"));
            None
        }
    };
    let r_fallback = thorax.map(|(_, r)| r).unwrap_or_else(|| from_rows(&params.thorax_rotation));

    // Shoulder centres.
    let (rac, lac) = (get(markers, "RAC"), get(markers, "LAC"));
    if let (Some(a), Some(b), Some((_, r))) = (rac, lac, thorax)
        && (a - b).dot(&r.column(2)) < 0.0
    {
        notes.push("RAC is left of LAC along the thorax Z axis: left and right markers may be swapped".into());
    }
    let drop = match (rac, lac) {
        (Some(a), Some(b)) => params.shoulder_drop_frac * (a - b).norm(),
        _ => params.shoulder_drop_frac * params.shoulder_width_m(),
    };
    let mut centres = Vec::new();
    for side in [Side::Right, Side::Left] {
        let px = side.prefix();
        let g = |n: &str| get(markers, &format!("{px}{n}"));
        let ac = g("AC");
        let gh = match (thorax, ac) {
            (Some((_, r)), Some(ac)) => Some(ac - r.column(1) * drop),
            _ => None,
        };
        match (thorax, gh) {
            (Some((o, r)), Some(gh)) => {
                let s = r.transpose() * (gh - o);
                let v = [s.x, s.y, s.z];
                match side {
                    Side::Right => p.shoulder_r_m = v,
                    Side::Left => p.shoulder_l_m = v,
                }
                notes.push(format!(
                    "{} shoulder centre: {px}AC {drop:.4} m down the thorax Y axis ({} x acromion distance): [{:.4}, {:.4}, {:.4}] m in the thorax frame",
                    side.name(),
                    params.shoulder_drop_frac,
                    v[0],
                    v[1],
                    v[2]
                ));
            }
            _ => notes.push(format!(
                "{} shoulder centre: {}; kept the configured position",
                side.name(),
                if ac.is_none() { format!("{px}AC missing") } else { "no thorax frame".to_string() }
            )),
        }
        centres.push((
            side,
            Centres { gh, ejc: mid(g("LE"), g("ME")), wjc: mid(g("RS"), g("US")), mcp: mid(g("M2"), g("M5")) },
        ));
    }

    // Lengths.
    let dist = |a: Option<V3>, b: Option<V3>| Some((a? - b?).norm());
    let per_side = |f: &dyn Fn(&Centres) -> Option<f64>| -> [(Side, Option<f64>); 2] {
        [(centres[0].0, f(&centres[0].1)), (centres[1].0, f(&centres[1].1))]
    };
    let dl = |s: Segment| deleva::length_m(params.sex, s, params.height_m);
    p.upper_arm_length_m = decide_length(
        "upper arm (shoulder-elbow centre)",
        params.upper_arm_length_m,
        per_side(&|c| dist(c.gh, c.ejc)),
        dl(Segment::UpperArm),
        &mut notes,
    );
    p.forearm_length_m = decide_length(
        "forearm (elbow-wrist centre)",
        params.forearm_length_m,
        per_side(&|c| dist(c.ejc, c.wjc)),
        dl(Segment::Forearm),
        &mut notes,
    );
    p.hand_length_m = decide_length(
        "hand (wrist centre-metacarpal midpoint)",
        params.hand_length_m,
        per_side(&|c| dist(c.wjc, c.mcp)),
        dl(Segment::Hand),
        &mut notes,
    );
    p.validate()?;
    let (lu, lf, lh) = (p.upper_arm().length_m, p.forearm().length_m, p.hand().length_m);

    // Marker offsets.
    let mut offsets = MarkerOffsets::default();
    let mut kept: Vec<String> = Vec::new();
    let mut put = |name: &str, link: String, off: Option<V3>, weight: f64, kept: &mut Vec<String>| match off {
        Some(o) if o.iter().all(|c| c.is_finite()) => {
            offsets.insert(MarkerDef { name: name.to_string(), link, offset: [o.x, o.y, o.z], weight })
        }
        _ => kept.push(name.to_string()),
    };
    let (lw, cw) = (p.landmark_weight, p.cluster_weight);
    let thorax_names = ["IJ", "PX", "C7", "T8", "RAC", "LAC"];
    for n in thorax_names {
        let off = match (thorax, get(markers, n)) {
            (Some((o, r)), Some(x)) => Some(r.transpose() * (x - o)),
            _ => None,
        };
        put(n, "thorax".into(), off, lw, &mut kept);
    }
    for (side, c) in &centres {
        let side = *side;
        let (px, sx, s) = (side.prefix(), side.suffix(), side.lateral_sign());
        let g = |n: &str| get(markers, &format!("{px}{n}"));
        let rel = |r: &M3, p: Option<V3>, o: Option<V3>| Some(r.transpose() * (p? - o?));
        // Relative to a joint centre placed at (0, -len, 0) in the link.
        let rel_end = |r: &M3, p: Option<V3>, centre: Option<V3>, len: f64| {
            rel(r, p, centre).map(|v| v + V3::new(0.0, -len, 0.0))
        };
        let mut frame_note = |what: &str, y_m: bool, h_m: bool, hint: &str| {
            if !(y_m && h_m) {
                let missing = match (y_m, h_m) {
                    (false, false) => format!("longitudinal axis and {hint}"),
                    (false, true) => "longitudinal axis".to_string(),
                    _ => hint.to_string(),
                };
                notes.push(format!("{what}{sx} frame: {missing} not measurable; thorax axes used (q = 0 assumption)"));
            }
        };

        // Humerus.
        let (rh, y_m, h_m) = segment_frame(
            c.gh.and_then(|gh| Some(gh - c.ejc?)),
            Hint::Z,
            g("LE").and_then(|a| Some((a - g("ME")?) * s)),
            &r_fallback,
        );
        frame_note("humerus", y_m, h_m, "epicondyle axis");
        let o_h = c.gh.or_else(|| c.ejc.map(|e| e + rh.column(1) * lu));
        for n in ["UA1", "UA2", "UA3"] {
            put(&format!("{px}{n}"), format!("humerus{sx}"), rel(&rh, g(n), o_h), cw, &mut kept);
        }
        for n in ["LE", "ME"] {
            let off = rel_end(&rh, g(n), c.ejc, lu).or_else(|| rel(&rh, g(n), o_h));
            put(&format!("{px}{n}"), format!("humerus{sx}"), off, lw, &mut kept);
        }

        // Forearm (radius link).
        let (rr, y_m, h_m) = segment_frame(
            c.ejc.and_then(|e| Some(e - c.wjc?)),
            Hint::X,
            g("RS").and_then(|a| Some(a - g("US")?)),
            &r_fallback,
        );
        frame_note("forearm", y_m, h_m, "styloid axis");
        let o_r = c.ejc.or_else(|| c.wjc.map(|w| w + rr.column(1) * lf));
        for n in ["FA1", "FA2", "FA3"] {
            put(&format!("{px}{n}"), format!("radius{sx}"), rel(&rr, g(n), o_r), cw, &mut kept);
        }
        for n in ["RS", "US"] {
            let off = rel_end(&rr, g(n), c.wjc, lf).or_else(|| rel(&rr, g(n), o_r));
            put(&format!("{px}{n}"), format!("radius{sx}"), off, lw, &mut kept);
        }

        // Hand.
        let (rd, y_m, h_m) = segment_frame(
            c.wjc.and_then(|w| Some(w - c.mcp?)),
            Hint::X,
            g("M2").and_then(|a| Some(a - g("M5")?)),
            &r_fallback,
        );
        frame_note("hand", y_m, h_m, "metacarpal axis");
        let o_d = c.wjc.or_else(|| c.mcp.map(|m| m + rd.column(1) * lh));
        for n in ["M2", "M5"] {
            let off = rel_end(&rd, g(n), c.mcp, lh).or_else(|| rel(&rd, g(n), o_d));
            put(&format!("{px}{n}"), format!("hand{sx}"), off, lw, &mut kept);
        }
    }
    if !kept.is_empty() {
        notes.push(format!("markers kept at their default placement (missing or not measurable): {}", kept.join(", ")));
    }
    // Every measured marker must be one of the model's (a cheap consistency check).
    let links = arm_urdf::link_names();
    if let Some(m) = offsets.markers.values().find(|m| !links.contains(&m.link)) {
        return Err(AnthroError::RefinedMarkerLink { marker: m.name.clone(), link: m.link.clone() });
    }
    Ok((p, offsets, notes))
}

#[cfg(test)]
mod tests {
    use super::super::arm_urdf::test_fk::{fk, point, rpy};
    use super::super::arm_urdf::{arms_urdf, default_markers, marker_set};
    use super::*;
    use crate::types::Sex;

    /// Markers of a known model at posture `q` (joint name → rad).
    fn synth_markers(truth: &ArmModelParams, q: &[(&str, f64)]) -> StaticMarkers {
        let robot = urdf_rs::read_from_string(&arms_urdf(truth).unwrap()).unwrap();
        let q: BTreeMap<String, f64> = q.iter().map(|(n, v)| (n.to_string(), *v)).collect();
        let poses = fk(&robot, &q);
        let defs = default_markers(truth);
        defs.markers
            .values()
            .map(|m| {
                let x = point(&poses, &m.link, m.offset);
                (m.name.clone(), [x.x, x.y, x.z])
            })
            .collect()
    }

    fn truth() -> ArmModelParams {
        let mut t = ArmModelParams::new(Sex::Male, 1.78, 72.0);
        t.upper_arm_length_m = Some(0.301);
        t.forearm_length_m = Some(0.262);
        t.hand_length_m = Some(0.0915);
        t.thorax_position_m = [-0.41, 1.02, 0.03];
        let r = rpy([0.05, -0.15, 0.08]);
        t.thorax_rotation = rows(&r);
        t.shoulder_r_m = [-0.045, -0.02, 0.19];
        t.shoulder_l_m = [-0.052, -0.035, -0.185];
        t
    }

    fn close3(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
    }

    fn check_recovery(t: &ArmModelParams, q: &[(&str, f64)]) {
        let markers = synth_markers(t, q);
        let start = ArmModelParams::new(t.sex, t.height_m, t.mass_kg);
        let (p, off, notes) = refine(&markers, &start).unwrap();
        let tol = 1e-9;
        assert!((p.upper_arm_length_m.unwrap() - 0.301).abs() < tol, "{notes:#?}");
        assert!((p.forearm_length_m.unwrap() - 0.262).abs() < tol);
        assert!((p.hand_length_m.unwrap() - 0.0915).abs() < tol);
        assert!(close3(p.thorax_position_m, t.thorax_position_m, tol));
        for i in 0..3 {
            assert!(close3(p.thorax_rotation[i], t.thorax_rotation[i], tol));
        }
        assert!(close3(p.shoulder_r_m, t.shoulder_r_m, tol), "{:?}", p.shoulder_r_m);
        assert!(close3(p.shoulder_l_m, t.shoulder_l_m, tol), "{:?}", p.shoulder_l_m);
        let want = default_markers(t);
        assert_eq!(off.markers.len(), 30, "{notes:#?}");
        for (name, link) in marker_set() {
            let got = &off.markers[&name];
            let w = &want.markers[&name];
            assert_eq!(got.link, link);
            assert!(close3(got.offset, w.offset, tol), "{name}: {:?} vs {:?}", got.offset, w.offset);
            assert_eq!(got.weight, w.weight);
        }
        assert!(!notes.iter().any(|n| n.contains("not measurable") || n.contains("kept")), "{notes:#?}");
    }

    #[test]
    fn recovers_known_geometry_at_q0() {
        check_recovery(&truth(), &[]);
    }

    /// Off q = 0 the anatomical frames still give the link-frame offsets exactly.
    #[test]
    fn recovers_known_geometry_off_q0() {
        let q = [
            ("shoulder_elv_plane_r", 0.4),
            ("shoulder_elv_r", 0.15),
            ("shoulder_rot_r", 0.1),
            ("elbow_flex_r", 0.35),
            ("pro_sup_r", 0.25),
            ("wrist_flex_r", 0.1),
            ("wrist_dev_r", -0.05),
            ("shoulder_elv_plane_l", -0.2),
            ("shoulder_elv_l", 0.1),
            ("shoulder_rot_l", -0.15),
            ("elbow_flex_l", 0.2),
            ("pro_sup_l", -0.3),
            ("wrist_flex_l", -0.1),
            ("wrist_dev_l", 0.08),
        ];
        check_recovery(&truth(), &q);
    }

    #[test]
    fn sides_are_averaged() {
        let a = truth();
        let mut b = truth();
        b.upper_arm_length_m = Some(0.311);
        b.forearm_length_m = Some(0.258);
        b.hand_length_m = Some(0.0935);
        let ma = synth_markers(&a, &[]);
        let mb = synth_markers(&b, &[]);
        // Right arm from a, left arm from b.
        let markers: StaticMarkers =
            ma.iter().map(|(n, x)| (n.clone(), if n.starts_with('L') { mb[n] } else { *x })).collect();
        let (p, off, notes) = refine(&markers, &ArmModelParams::new(Sex::Male, 1.78, 72.0)).unwrap();
        assert!((p.upper_arm_length_m.unwrap() - 0.306).abs() < 1e-9);
        assert!((p.forearm_length_m.unwrap() - 0.260).abs() < 1e-9);
        assert!((p.hand_length_m.unwrap() - 0.0925).abs() < 1e-9);
        assert!(notes.iter().any(|n| n.contains("mean of both sides") && n.contains("0.3010") && n.contains("0.3110")));
        // The epicondyles stay about the model's elbow centre (0, -0.306, 0).
        let le = off.markers["LLE"].offset;
        assert!((le[1] + 0.306).abs() < 1e-9 && (le[2] + 0.5 * a.elbow_width_m).abs() < 1e-9);
    }

    #[test]
    fn missing_markers_fall_back_and_say_so() {
        let t = truth();
        let mut m = synth_markers(&t, &[]);
        m.remove("RME");
        m.insert("LME".into(), [f64::NAN, 0.0, 0.0]);
        let start = ArmModelParams::new(Sex::Male, 1.78, 72.0);
        let (p, off, notes) = refine(&m, &start).unwrap();
        // No elbow centre on either side: upper arm and forearm from de Leva.
        assert_eq!(p.upper_arm_length_m, None);
        assert_eq!(p.forearm_length_m, None);
        assert!((p.hand_length_m.unwrap() - 0.0915).abs() < 1e-9);
        assert!(notes.iter().any(|n| n.starts_with("upper arm") && n.contains("de Leva")), "{notes:#?}");
        assert!(notes.iter().any(|n| n.contains("RME") && n.contains("default placement")));
        assert!(!off.markers.contains_key("RME") && !off.markers.contains_key("LME"));
        assert!(notes.iter().any(|n| n.contains("humerus_r frame") && n.contains("thorax axes")));

        // Without PX there is no thorax frame: configured pose and shoulders kept.
        let mut m = synth_markers(&t, &[]);
        m.remove("PX");
        let (p, off, notes) = refine(&m, &start).unwrap();
        assert_eq!(p.thorax_position_m, start.thorax_position_m);
        assert_eq!(p.shoulder_r_m, start.shoulder_r_m);
        assert!(notes.iter().any(|n| n.contains("thorax: missing PX")), "{notes:#?}");
        assert!(!off.markers.contains_key("IJ") && !off.markers.contains_key("RAC"));
        // Elbow-wrist and wrist-hand distances need no thorax.
        assert!((p.forearm_length_m.unwrap() - 0.262).abs() < 1e-9);

        // Nothing at all: de Leva everywhere, no error.
        let (p, off, notes) = refine(&StaticMarkers::new(), &start).unwrap();
        assert_eq!(p.upper_arm_length_m, None);
        assert!(off.markers.is_empty());
        assert!(notes.iter().any(|n| n.contains("markers kept at their default placement")));
        assert!(arms_urdf(&p).is_ok());
    }

    #[test]
    fn implausible_side_is_rejected() {
        let t = truth();
        let mut m = synth_markers(&t, &[]);
        // Right styloids mislabelled far away.
        for n in ["RRS", "RUS"] {
            let x = m[n];
            m.insert(n.into(), [x[0] + 0.5, x[1] + 0.3, x[2]]);
        }
        let (p, _, notes) = refine(&m, &ArmModelParams::new(Sex::Male, 1.78, 72.0)).unwrap();
        assert!((p.forearm_length_m.unwrap() - 0.262).abs() < 1e-9, "{notes:#?}");
        assert!(notes.iter().any(|n| n.starts_with("forearm") && n.contains("REJECTED") && n.contains("one side")));
    }

    #[test]
    fn configured_length_wins() {
        let t = truth();
        let m = synth_markers(&t, &[]);
        let mut start = ArmModelParams::new(Sex::Male, 1.78, 72.0);
        start.forearm_length_m = Some(0.27);
        let (p, _, notes) = refine(&m, &start).unwrap();
        assert_eq!(p.forearm_length_m, Some(0.27));
        assert!(notes.iter().any(|n| n.contains("kept the configured 0.2700") && n.contains("0.2620")));
    }

    #[test]
    fn thorax_frame_is_isb() {
        // Hand-built landmarks: thorax upright, facing +X.
        let m: StaticMarkers = [
            ("IJ", [0.0, 1.4, 0.0]),
            ("C7", [-0.15, 1.45, 0.0]),
            ("PX", [0.03, 1.22, 0.0]),
            ("T8", [-0.18, 1.24, 0.0]),
        ]
        .iter()
        .map(|(n, p)| (n.to_string(), *p))
        .collect();
        let (o, r) = thorax_frame(&m).unwrap();
        assert_eq!(o, V3::new(0.0, 1.4, 0.0));
        // Y: from (-0.075, 1.23) to (-0.075, 1.425): straight up.
        assert!((r.column(1) - V3::y()).norm() < 1e-12);
        assert!((r.column(2) - V3::z()).norm() < 1e-12);
        assert!((r.column(0) - V3::x()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }
}
