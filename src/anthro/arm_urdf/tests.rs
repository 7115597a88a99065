//! Tests of the arm model ([`super`]): the URDF's structure, frames, axes and inertia
//! against [`super::test_fk`], the marker set and its sidecar, and the parameter checks.

use super::test_fk::{fk, point, rpy};
use super::*;
use nalgebra::{Matrix3, Vector3};

fn robot(p: &ArmModelParams) -> urdf_rs::Robot {
    urdf_rs::read_from_string(&arms_urdf(p).unwrap()).unwrap()
}

fn qmap(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
    pairs.iter().map(|(n, v)| (n.to_string(), *v)).collect()
}

fn rot_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]]
}

#[test]
fn parses_with_14_revolute_joints_in_order() {
    let r = robot(&ArmModelParams::new(Sex::Male, 1.71, 57.6));
    let rev: Vec<&str> = r
        .joints
        .iter()
        .filter(|j| matches!(j.joint_type, urdf_rs::JointType::Revolute))
        .map(|j| j.name.as_str())
        .collect();
    let want = joint_names();
    assert_eq!(rev, want.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(rev[0], "shoulder_elv_plane_r");
    assert_eq!(rev[13], "wrist_dev_l");
    let mut links: Vec<&str> = r.links.iter().map(|l| l.name.as_str()).collect();
    links.sort();
    let mut want_links = link_names();
    want_links.sort();
    assert_eq!(links, want_links.iter().map(String::as_str).collect::<Vec<_>>());
    for n in ["thorax", "humerus_plane_r", "humerus_elv_r", "humerus_r", "ulna_r", "radius_r", "carpal_r"] {
        assert!(links.contains(&n), "{n}");
    }
    for n in ["hand_r", "grip_r", "hand_l", "grip_l"] {
        assert!(links.contains(&n), "{n}");
    }
    // Singularity margin: shoulder_elv lower limit 1 deg, not 0.
    let elv = r.joints.iter().find(|j| j.name == "shoulder_elv_r").unwrap();
    assert!((elv.limit.lower - 1f64.to_radians()).abs() < 1e-15);
    assert!((elv.limit.upper - 150f64.to_radians()).abs() < 1e-15);
}

#[test]
fn arm_length_at_zero_is_sum_of_segments() {
    for (sex, h, m) in [(Sex::Male, 1.71, 57.6), (Sex::Female, 1.62, 55.0)] {
        let mut p = ArmModelParams::new(sex, h, m);
        // A turned, shifted thorax: the arm still hangs along the thorax's -Y.
        p.thorax_position_m = [0.3, 1.1, -0.2];
        p.thorax_rotation = rot_rows(&rpy([0.1, -0.2, 0.3]));
        let poses = fk(&robot(&p), &BTreeMap::new());
        let total = p.upper_arm().length_m + p.forearm().length_m + p.hand().length_m;
        let want_total = deleva::length_m(sex, Segment::UpperArm, h)
            + deleva::length_m(sex, Segment::Forearm, h)
            + deleva::length_m(sex, Segment::Hand, h);
        assert!((total - want_total).abs() < 1e-15);
        let rth = Matrix3::from_fn(|i, j| p.thorax_rotation[i][j]);
        for side in [Side::Right, Side::Left] {
            let sx = side.suffix();
            let sh = poses[&format!("humerus_plane{sx}")].1;
            let grip = poses[&format!("grip{sx}")].1;
            let d = grip - sh;
            assert!((d.norm() - total).abs() < 1e-12, "{sex:?} {side:?}: {} vs {total}", d.norm());
            // Along the thorax's -Y.
            assert!((d + rth.column(1) * total).norm() < 1e-12);
            // Shoulder where the parameters put it.
            let want = Vector3::from(p.thorax_position_m) + rth * Vector3::from(p.shoulder(side));
            assert!((sh - want).norm() < 1e-12);
        }
    }
    // Measured lengths override de Leva's.
    let mut p = ArmModelParams::new(Sex::Male, 1.80, 80.0);
    p.upper_arm_length_m = Some(0.31);
    p.forearm_length_m = Some(0.25);
    p.hand_length_m = Some(0.09);
    let poses = fk(&robot(&p), &BTreeMap::new());
    let d = poses["grip_r"].1 - poses["humerus_r"].1;
    assert!((d.norm() - 0.65).abs() < 1e-12);
}

#[test]
fn masses_are_de_levas() {
    let p = ArmModelParams::new(Sex::Female, 1.68, 62.0);
    let r = robot(&p);
    let mass = |n: &str| r.links.iter().find(|l| l.name == n).unwrap().inertial.mass.value;
    for sx in ["_r", "_l"] {
        assert!((mass(&format!("humerus{sx}")) - 0.0255 * 62.0).abs() < 1e-12);
        assert!((mass(&format!("radius{sx}")) - 0.0138 * 62.0).abs() < 1e-12);
        assert!((mass(&format!("hand{sx}")) - 0.0056 * 62.0).abs() < 1e-12);
        for n in ["humerus_plane", "humerus_elv", "ulna", "carpal", "grip"] {
            assert_eq!(mass(&format!("{n}{sx}")), 0.0);
        }
    }
    assert!((mass("thorax") - 0.1545 * 62.0).abs() < 1e-12);
    let hum = r.links.iter().find(|l| l.name == "humerus_r").unwrap();
    let l = deleva::length_m(Sex::Female, Segment::UpperArm, 1.68);
    assert!((hum.inertial.origin.xyz[1] + 0.5754 * l).abs() < 1e-12);
    assert!((hum.inertial.inertia.iyy - 0.0255 * 62.0 * (0.148 * l).powi(2)).abs() < 1e-15);
}

/// Every joint's axis and sign against the reference arms14.urdf (Z up): with the
/// same segment lengths (de Leva, male 1.71 m, as arms14 was built) and the same q,
/// our link poses relative to the shoulder must be arms14's turned into ISB axes,
/// for both arms and random postures.
#[test]
fn axes_and_signs_match_reference_arms14() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/reference/arms14.urdf");
    let text = std::fs::read_to_string(path).expect("reference arms14.urdf");
    let reference = urdf_rs::read_from_string(&text).unwrap();
    let mut p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
    // arms14's grip point (0, 0.02, -0.06) in r_hand, turned into ISB: (0, -0.06, -0.02).
    p.grip_offset_m = Some([0.0, -0.06, -0.02]);
    let ours = robot(&p);
    // p_ISB = C p_Zup.
    let c = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
    let mut seed: u64 = 12345;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let names = joint_names();
    for _ in 0..20 {
        let mut q = BTreeMap::new();
        let mut qref = BTreeMap::new();
        for (i, n) in names.iter().enumerate() {
            let (lo, hi) = LIMITS_DEG[i % 7];
            let v = (lo + (hi - lo) * rnd()).to_radians();
            q.insert(n.clone(), v);
            let side = if i < 7 { "r_" } else { "l_" };
            qref.insert(format!("{side}{}", ARM_JOINTS[i % 7]), v);
        }
        let a = fk(&ours, &q);
        let b = fk(&reference, &qref);
        for (side, ours_sx, ref_px) in [(Side::Right, "_r", "r_"), (Side::Left, "_l", "l_")] {
            let (_, o_sh) = a[&format!("humerus_plane{ours_sx}")];
            let (_, r_sh) = b[&format!("{ref_px}humerus_plane")];
            for (ol, rl) in [("humerus", "humerus"), ("ulna", "ulna"), ("radius", "forearm"), ("hand", "hand")] {
                let (ro, to) = a[&format!("{ol}{ours_sx}")];
                let (rr, tr) = b[&format!("{ref_px}{rl}")];
                // Positions relative to the shoulder; lengths in arms14 have 6 digits.
                let dp = (to - o_sh) - c * (tr - r_sh);
                assert!(dp.norm() < 2e-6, "{side:?} {ol}: {dp}");
                let dr = ro - c * rr * c.transpose();
                assert!(dr.norm() < 1e-12, "{side:?} {ol}: rotation differs by {}", dr.norm());
            }
            // The grip point (arms14's markers.json grip, mirrored for the left).
            let ref_grip = if side == Side::Right { [0.0, 0.02, -0.06] } else { [0.0, -0.02, -0.06] };
            let g_ours = a[&format!("grip{ours_sx}")].1 - o_sh;
            let g_ref = c * (point(&b, &format!("{ref_px}hand"), ref_grip) - r_sh);
            assert!((g_ours - g_ref).norm() < 2e-6, "{side:?} grip");
        }
    }
}

/// The conventions spelled out (positive angles), in the thorax frame.
#[test]
fn positive_angles_do_what_the_docs_say() {
    let p = ArmModelParams::new(Sex::Male, 1.75, 70.0);
    let r = robot(&p);
    let at = |q: &[(&str, f64)], link: &str, off: [f64; 3]| point(&fk(&r, &qmap(q)), link, off);
    let lf = p.forearm().length_m;
    for (sx, s) in [("_r", 1.0), ("_l", -1.0)] {
        let j = |n: &str| format!("{n}{sx}");
        let base_elbow = at(&[], &j("ulna"), [0.0; 3]);
        // Elevation in plane 0: abduction (elbow moves laterally).
        let e = at(&[(&j("shoulder_elv"), 0.5)], &j("ulna"), [0.0; 3]);
        assert!(s * (e.z - base_elbow.z) > 0.05 && (e.x - base_elbow.x).abs() < 1e-12);
        // Elevation in plane 90 deg: flexion (elbow moves forward).
        let e = at(&[(&j("shoulder_elv_plane"), 90f64.to_radians()), (&j("shoulder_elv"), 0.5)], &j("ulna"), [0.0; 3]);
        assert!(e.x - base_elbow.x > 0.05 && (e.z - base_elbow.z).abs() < 1e-12);
        // Elbow flexion: the wrist moves forward.
        let w = at(&[(&j("elbow_flex"), 0.5)], &j("carpal"), [0.0; 3]);
        assert!(w.x - base_elbow.x > 0.45 * lf);
        // Internal rotation with the elbow at 90 deg: the wrist moves medially.
        let w =
            at(&[(&j("elbow_flex"), std::f64::consts::FRAC_PI_2), (&j("shoulder_rot"), 0.5)], &j("carpal"), [0.0; 3]);
        assert!(s * (w.z - base_elbow.z) < -0.05);
        // Pronation: the thumb side (radial styloid, forward in neutral) turns medially.
        let rs = default_marker(&p, if s > 0.0 { "RRS" } else { "LRS" }).unwrap().offset;
        let a = at(&[(&j("pro_sup"), 0.5)], &j("radius"), rs);
        let b = at(&[], &j("radius"), rs);
        assert!(s * (a.z - b.z) < -0.01);
        // Wrist flexion: the hand moves towards the palm (medially in neutral).
        let g0 = at(&[], &j("grip"), [0.0; 3]);
        let g = at(&[(&j("wrist_flex"), 0.5)], &j("grip"), [0.0; 3]);
        assert!(s * (g.z - g0.z) < -0.02);
        // Radial deviation: the hand moves towards the thumb (forward in neutral).
        let g = at(&[(&j("wrist_dev"), 0.3)], &j("grip"), [0.0; 3]);
        assert!(g.x - g0.x > 0.01);
    }
}

/// The contract with propel's own loader: `crate::model` reads the URDF and the
/// sidecar as written, and its forward kinematics puts every marker where the
/// independent composition above does.
#[test]
fn loads_with_propels_model_loader() {
    let mut p = ArmModelParams::new(Sex::Female, 1.66, 61.0);
    p.thorax_position_m = [-0.4, 1.0, 0.02];
    p.thorax_rotation = rot_rows(&rpy([0.05, 0.1, -0.08]));
    let urdf = arms_urdf(&p).unwrap();
    let mut model = crate::model::urdf::load_str(&urdf, "model.urdf").unwrap();
    let toml_text = arms_markers_toml(&p, &MarkerOffsets::default()).unwrap();
    let specs = crate::model::markers::parse_markers(toml_text.as_bytes(), "model.markers.toml").unwrap();
    model.set_markers(&specs).unwrap();
    let names: Vec<&str> = model.joint_names().collect();
    assert_eq!(names, joint_names().iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(model.markers().len(), 30);
    assert!((model.total_mass() - 2.0 * (0.0255 + 0.0138 + 0.0056) * 61.0).abs() < 1e-12);
    let q: Vec<f64> = (0..14).map(|i| 0.1 + 0.05 * i as f64).collect();
    let mut data = crate::dynamics::Data::new(&model);
    crate::dynamics::kinematics::frames_forward_kinematics(&model, &mut data, &q).unwrap();
    let poses = fk(&urdf_rs::read_from_string(&urdf).unwrap(), &joint_names().into_iter().zip(q).collect());
    let defs = default_markers(&p);
    for (k, m) in model.markers().iter().enumerate() {
        let d = &defs.markers[&m.name];
        let want = point(&poses, &d.link, d.offset);
        assert!((data.marker_world[k] - want).norm() < 1e-12, "{}", m.name);
        assert_eq!(m.weight, d.weight);
    }
}

#[test]
fn rpy_round_trip() {
    for r in [[0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [-2.0, 1.2, 3.0], [0.4, std::f64::consts::FRAC_PI_2, 0.0]] {
        let m = rpy(r);
        let back = rpy(matrix_to_rpy(&rot_rows(&m)));
        assert!((m - back).norm() < 1e-9, "{r:?}");
    }
}

#[test]
fn marker_sidecar_lists_the_lab_set() {
    let p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
    let text = arms_markers_toml(&p, &MarkerOffsets::default()).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let arr = v["marker"].as_array().unwrap();
    // The lab's 31 markers minus the lever marker.
    let mut want: Vec<String> = ["IJ", "PX", "C7", "T8"].iter().map(|s| s.to_string()).collect();
    for side in ["R", "L"] {
        for m in ["AC", "UA1", "UA2", "UA3", "LE", "ME", "FA1", "FA2", "FA3", "RS", "US", "M2", "M5"] {
            want.push(format!("{side}{m}"));
        }
    }
    let names: Vec<&str> = arr.iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(names, want.iter().map(String::as_str).collect::<Vec<_>>());
    let links = link_names();
    for m in arr {
        let t = m.as_table().unwrap();
        let mut keys: Vec<&str> = t.keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(keys, ["link", "name", "offset", "weight"]);
        assert!(links.contains(&m["link"].as_str().unwrap().to_string()));
        let w = m["weight"].as_float().unwrap();
        let n = m["name"].as_str().unwrap();
        assert_eq!(w, if n.contains("UA") || n.contains("FA") { 0.5 } else { 1.0 }, "{n}");
    }
    let get = |n: &str| arr.iter().find(|m| m["name"].as_str() == Some(n)).unwrap();
    assert_eq!(get("RLE")["link"].as_str(), Some("humerus_r"));
    assert_eq!(get("LUS")["link"].as_str(), Some("radius_l"));
    assert_eq!(get("LFA2")["link"].as_str(), Some("radius_l"));
    assert_eq!(get("RM5")["link"].as_str(), Some("hand_r"));
    assert_eq!(get("RAC")["link"].as_str(), Some("thorax"));
    // Epicondyles straddle the elbow centre (0, -L, 0) by the elbow width.
    let off =
        |n: &str| -> Vec<f64> { get(n)["offset"].as_array().unwrap().iter().map(|x| x.as_float().unwrap()).collect() };
    let (le, me) = (off("RLE"), off("RME"));
    let lu = p.upper_arm().length_m;
    assert!((le[1] + lu).abs() < 1e-12 && (me[1] + lu).abs() < 1e-12);
    assert!((le[2] - me[2] - p.elbow_width_m).abs() < 1e-12 && le[2] > 0.0);
    let (lle, lme) = (off("LLE"), off("LME"));
    assert!(lle[2] < 0.0 && (lme[2] - lle[2] - p.elbow_width_m).abs() < 1e-12);
    // An override replaces the default.
    let mut o = MarkerOffsets::default();
    o.insert(MarkerDef { name: "RLE".into(), link: "humerus_r".into(), offset: [0.01, -0.3, 0.04], weight: 2.0 });
    let v: toml::Value = toml::from_str(&arms_markers_toml(&p, &o).unwrap()).unwrap();
    let m = v["marker"].as_array().unwrap().iter().find(|m| m["name"].as_str() == Some("RLE")).unwrap().clone();
    assert_eq!(m["weight"].as_float(), Some(2.0));
    assert_eq!(m["offset"].as_array().unwrap()[1].as_float(), Some(-0.3));
    // Bad overrides are errors, not files.
    o.insert(MarkerDef { name: "RLE".into(), link: "femur_r".into(), offset: [0.0; 3], weight: 1.0 });
    assert!(arms_markers_toml(&p, &o).unwrap_err().to_string().contains("femur_r"));
    o.insert(MarkerDef { name: "RLE".into(), link: "humerus_r".into(), offset: [f64::NAN, 0.0, 0.0], weight: 1.0 });
    assert!(arms_markers_toml(&p, &o).is_err());
}

#[test]
fn default_thorax_landmarks_define_the_thorax_frame() {
    // The ISB construction on the default landmarks gives the identity frame.
    let p = ArmModelParams::new(Sex::Male, 1.60, 60.0);
    let g = |n: &str| Vector3::from(default_marker(&p, n).unwrap().offset);
    let (ij, px, c7, t8) = (g("IJ"), g("PX"), g("C7"), g("T8"));
    let y = ((ij + c7) * 0.5 - (px + t8) * 0.5).normalize();
    let z = (c7 - ij).cross(&((px + t8) * 0.5 - ij)).normalize();
    assert!((y - Vector3::y()).norm() < 1e-15 && (z - Vector3::z()).norm() < 1e-15);
}

#[test]
fn invalid_params_are_errors() {
    let mut p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
    p.thorax_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
    assert!(matches!(arms_urdf(&p).unwrap_err(), AnthroError::NotRotation { .. }));
    let mut p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
    p.forearm_length_m = Some(f64::NAN);
    assert!(arms_urdf(&p).unwrap_err().to_string().contains("forearm_length_m"));
    let mut p = ArmModelParams::new(Sex::Male, f64::INFINITY, 57.6);
    assert!(arms_urdf(&p).is_err());
    p.height_m = 1.7;
    p.shoulder_r_m[0] = f64::NAN;
    assert!(arms_markers_toml(&p, &MarkerOffsets::default()).is_err());
}
