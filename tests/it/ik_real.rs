//! Real-data inverse kinematics: the fei-nta wheelchair-propulsion TRC trials
//! (../shared/data/fei-nta-propulsion, one able-bodied subject travelling ~7 m through the lab)
//! through propel's two-arm model, both arms, with the marker mapping of
//! docs/ik_marker_mapping.md, marker RMS residuals reported per file and per marker.
//!
//! The model's thorax is fixed to its world, the subject is not: every trial is first
//! re-expressed in the per-frame ISB thorax frame (propel::ik::thorax). The model is calibrated
//! from the data by the library's functional calibration (propel::calibration::functional;
//! there is no static trial): shoulder centres by a sphere fit of the elbow centre, segment
//! lengths as median joint-centre distances, landmark offsets from the measured breadths, the
//! 4-marker upper-arm clusters placed on the humerus from a first IK pass on the bony landmarks.
//!
//! The first test calibrates per trial through the library; the second runs `pipeline run`
//! (model + ik stages) on a pipeline.toml alone, one calibration pooled over the trials.

use crate::util::{pipeline, scratch, shared_or_skip, text};
use nalgebra::Vector3;
use propel::anthro::arm_urdf::ArmModelParams;
use propel::calibration::functional::model_of;
use propel::calibration::{CalibrationTrial, FunctionalOptions, functional};
use propel::ik::thorax::{ISB_THORAX_MARKERS, THORAX_FRAME, to_thorax_frame};
use propel::ik::trial::{IkTotals, map_markers, solve_series};
use propel::ik::{IkOptions, IkSolver};
use propel::model::Model;
use propel::readers::{ReadOptions, read_path};
use propel::series::{Samples, TimeSeries};
use propel::signal::window::median;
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

/// The marker map (`[ik] marker_labels`: model name -> recording label), for the names that differ.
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

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// The upper-arm clusters as `[model.clusters]` gives them (link -> labels).
fn clusters() -> BTreeMap<String, Vec<String>> {
    [Side::Right, Side::Left]
        .iter()
        .map(|&s| (format!("humerus{}", sx(s)), CLUSTER.iter().map(|c| format!("{}{c}", px(s))).collect()))
        .collect()
}

struct Pass {
    totals: IkTotals,
    out: TimeSeries,
    map: Vec<Option<usize>>,
    chains: Vec<String>,
}

fn run_pass(model: &Model, ts: &TimeSeries) -> Pass {
    let map = map_markers(model, ts, &aliases());
    let mut solver = IkSolver::new(model, IkOptions::default());
    let mut totals = IkTotals::default();
    let out = solve_series(&mut solver, ts, &map, &mut totals).unwrap();
    let chains = solver.chains().iter().map(|c| c.name.clone()).collect();
    Pass { totals, out, map, chains }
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

/// The fei-nta marker map and clusters as the library takes them.
fn options(cl: &BTreeMap<String, Vec<String>>) -> FunctionalOptions<'_> {
    FunctionalOptions { thorax_markers: ISB_THORAX_MARKERS, clusters: cl, ik: IkOptions::default() }
}

#[test]
fn fei_nta_trials_through_ik_for_both_arms() {
    let Some(dir) = shared_or_skip("data/fei-nta-propulsion") else { return };
    let lm_all = landmark_names(None);
    let (labels, cl) = (aliases(), clusters());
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

        // The library's functional calibration on this trial alone (lab-frame markers in).
        let start = ArmModelParams::new(Sex::Male, 1.75, 70.0);
        let trial = CalibrationTrial { name: f, series: lab, labels: &labels };
        let cal = functional(&start, &[trial], &options(&cl)).unwrap();
        for n in &cal.notes {
            eprintln!("  {n}");
        }
        let e = &cal.estimates;
        let g = |k: &str| e[k]["m"].as_f64().unwrap() * 1e3;
        eprintln!(
            "  estimated (mm, R / L): upper arm {:.1} / {:.1}, forearm {:.1} / {:.1}, hand {:.1} / {:.1}, LE-ME {:.1} / \
             {:.1}, RS-US {:.1} / {:.1}; model lengths {:.1}, {:.1}, {:.1}",
            g("upper_arm_r"),
            g("upper_arm_l"),
            g("forearm_r"),
            g("forearm_l"),
            g("hand_r"),
            g("hand_l"),
            g("elbow_breadth_r"),
            g("elbow_breadth_l"),
            g("wrist_breadth_r"),
            g("wrist_breadth_l"),
            cal.params.upper_arm().length_m * 1e3,
            cal.params.forearm().length_m * 1e3,
            cal.params.hand().length_m * 1e3
        );
        for side in [Side::Right, Side::Left] {
            let sc = &e[format!("shoulder_centre{}", sx(side))];
            let res = sc["spread_m"].as_f64().unwrap();
            eprintln!(
                "  {side:?} shoulder centre {} mm (radius {:.1} mm, |residual| median {:.1} mm)",
                sc["m"],
                sc["radius_m"].as_f64().unwrap() * 1e3,
                res * 1e3
            );
            // The elbow centre moves on a sphere about a thorax-fixed point to within a few mm.
            assert!(sc["source"].as_str().unwrap().contains("sphere fit"), "{f}: {sc}");
            assert!(res < 0.003, "{f} {side:?}: sphere fit residual {res} m");
        }
        let lu = cal.params.upper_arm().length_m;
        let cluster: Vec<_> =
            cal.offsets.markers.values().filter(|d| CLUSTER.iter().any(|c| d.name.ends_with(c))).collect();
        assert_eq!(cluster.len(), 8, "{f}: cluster markers placed");
        for d in &cluster {
            eprintln!("  {} at {:.1?} mm in {}: {}", d.name, d.offset.map(|c| c * 1e3), d.link, e["markers"][&d.name]);
            let lateral = if d.link.ends_with("_r") { d.offset[2] } else { -d.offset[2] };
            // On the upper arm: between the shoulder and the elbow, on its lateral side.
            assert!(d.offset[1] < 0.0 && d.offset[1] > -lu && lateral > 0.005, "{f}: {} at {:?}", d.name, d.offset);
        }
        let x_of = |n: &str| cal.offsets.get(n).map(|d| d.offset[0]).unwrap();
        for s in ["R", "L"] {
            let ant =
                x_of(&format!("{s}AS")) > x_of(&format!("{s}PS")) && x_of(&format!("{s}AI")) > x_of(&format!("{s}PI"));
            // propulsion2.trc's left cluster is labelled the other way round (anterior and
            // posterior swapped at both levels): its LAS sits where the other day-1 trials have LPS.
            let swapped = f == "day1/propulsion2.trc" && s == "L";
            assert_eq!(ant, !swapped, "{f}: {s} cluster: anterior labels not anterior (humerus X)");
        }
        let model = model_of(&cal.params, &cal.offsets).unwrap();
        let pass = run_pass(&model, &ts);
        let fr = frame_rms(&pass, &lm_all);
        let fr_c = complete_frame_rms(&pass, &lm_all, &complete);
        let (med, p95) = (median(fr_c.clone()), percentile(fr_c, 0.95));
        eprintln!(
            "  landmark RMS per frame, median {:.1} mm (p95 {:.1}) over solved frames, {:.1} mm (p95 {:.1}) over \
             complete frames; frames flagged {:?}, at the iteration limit {:?} (right, left); {:.1} LM iterations per \
             frame; first pass (landmarks only) median {:.1} mm",
            median(fr.clone()) * 1e3,
            percentile(fr, 0.95) * 1e3,
            med * 1e3,
            p95 * 1e3,
            pass.totals.flagged,
            pass.totals.max_iterations,
            pass.totals.iterations as f64 / pass.totals.frames as f64,
            e["first_pass_landmark_rms_median_m"].as_f64().unwrap() * 1e3
        );
        report_markers("final", &model, &pass);
        // The thorax landmarks (weight 0, fixed at their mean): how rigid the trunk marker set is.
        // A wrong per-frame transform would leave them tens of mm off.
        for n in ["PX", "C7", "T8"] {
            let r = marker_rms_where(&pass, n, &vec![true; ts.len]);
            assert!(r < 0.006, "{f}: {n} moves {:.1} mm RMS in the thorax frame", r * 1e3);
        }
        // Over the complete frames: the median frame within 12 mm. The functional shoulder centre
        // (an effective thoraco-humeral pivot that absorbs the girdle's protraction) removes the
        // tail the acromion rule left at the end of the push (p95 28-34 mm with the rule,
        // docs/ik_marker_mapping.md section 5): p95 within 16 mm. Every landmark within 30 mm RMS.
        assert!(med < 0.012 && p95 < 0.016, "{f}: landmark RMS median {med} p95 {p95} m");
        let mut per_marker = String::new();
        for m in &lm_all {
            let r = marker_rms_where(&pass, m, &complete);
            per_marker.push_str(&format!(" {m}={:.1}", r * 1e3));
            assert!(r < 0.030, "{f}: {m} RMS {:.1} mm over complete frames", r * 1e3);
        }
        eprintln!("  landmark RMS over complete frames, mm:{per_marker}");

        // Per arm: frames solved, elbow flexion range, agreement with the marker geometry, cycle.
        for side in [Side::Right, Side::Left] {
            let x = sx(side);
            let chain = pass.chains.iter().position(|c| c.ends_with(x)).unwrap();
            let status = scalars(&pass.out, &format!("ik.status.{}", pass.chains[chain]));
            let solved = status.iter().filter(|s| **s <= 1.0).count();
            let solved_complete = (0..ts.len).filter(|&i| complete[i] && status[i] <= 1.0).count();
            let flex = scalars(&pass.out, &format!("q.elbow_flex{x}"));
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
    }
}

/// The trials of the `pipeline run` test (propulsion2.trc, with its swapped left-cluster labels,
/// is left to the label check of preprocess).
const RUN_TRIALS: [(&str, &str); 4] = [
    ("p1", "day1/propulsion1.trc"),
    ("p3", "day1/propulsion3.trc"),
    ("p4", "day1/propulsion4.trc"),
    ("wc2", "day2/trial-02/wc2.trc"),
];

/// The project a lab would write for these recordings: its marker names mapped, the thorax
/// frame, functional calibration (no static trial), the upper-arm clusters on the humerus.
fn fei_nta_config(dir: &std::path::Path, calibration: &str) -> String {
    let mut s = format!(
        r#"[model]
calibration = "{calibration}"

[model.clusters]
humerus_r = ["RAS", "RPS", "RAI", "RPI"]
humerus_l = ["LAS", "LPS", "LAI", "LPI"]

[ik]
frame = "thorax"
marker_labels = {{ RM3 = "R3M", RM5 = "R5M", LM3 = "L3M", LM5 = "L5M" }}

[[subject]]
id = "FN"
sex = "male"
height_m = 1.75
mass_kg = 70.0
handle_distance_m = 0.30
"#
    );
    for (name, file) in RUN_TRIALS {
        s.push_str(&format!(
            "\n  [[subject.trial]]\n  name = \"{name}\"\n  kind = \"propulsion\"\n  interface = \"handrim\"\n  markers = \"{}\"\n",
            dir.join(file).display()
        ));
    }
    s
}

#[test]
fn fei_nta_through_pipeline_run_with_functional_calibration() {
    let Some(dir) = shared_or_skip("data/fei-nta-propulsion") else { return };
    let dir = dir.canonicalize().unwrap();
    let proj = scratch("fei_nta_functional");
    // Functional calibration in the lab frame is a config error that says what to set.
    let lab_cfg = fei_nta_config(&dir, "functional").replace("frame = \"thorax\"", "frame = \"lab\"");
    std::fs::write(proj.join("pipeline.toml"), lab_cfg).unwrap();
    let o = pipeline(&proj, &["run", "--stage", "model"]);
    assert!(!o.status.success() && text(&o).contains("[ik] frame = \"thorax\""), "{}", text(&o));

    std::fs::write(proj.join("pipeline.toml"), fei_nta_config(&dir, "functional")).unwrap();
    let o = pipeline(&proj, &["run", "--stage", "ik"]);
    let out = text(&o);
    eprintln!("{out}");
    assert!(o.status.success(), "{out}");
    assert!(out.contains("functional calibration on p1, p3, p4, wc2"), "{out}");
    // Why frames are flagged: the thorax landmarks missing at the edges of the volume.
    assert!(out.contains("no thorax frame in") && out.contains("missing IJ"), "{out}");

    let derived = proj.join("derived/FN");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(derived.join("model/model.report.json")).unwrap()).unwrap();
    let e = &report["calibration"]["estimates"];
    let l = &report["lengths"];
    eprintln!(
        "estimated lengths (m): upper arm {} ({}), forearm {} , hand {}; shoulder centres r {} l {} (m, thorax frame)",
        l["upper_arm"]["m"],
        l["upper_arm"]["source"],
        l["forearm"]["m"],
        l["hand"]["m"],
        e["shoulder_centre_r"]["m"],
        e["shoulder_centre_l"]["m"]
    );
    // Every estimate in the report has its source; the clusters and landmarks are all there.
    for k in ["upper_arm_r", "forearm_l", "hand_r", "elbow_breadth_l", "wrist_breadth_r", "shoulder_centre_l"] {
        assert!(e[k]["source"].is_string() && e[k]["m"].is_number() || e[k]["m"].is_array(), "{k}: {}", e[k]);
    }
    for m in ["RAS", "LPI", "RLE", "LM3", "RM5", "IJ", "T8"] {
        assert!(e["markers"][m]["source"].is_string(), "{m}: {}", e["markers"][m]);
        assert_eq!(report["markers"][m]["source"], e["markers"][m]["source"], "{m}");
    }

    let lm_all = landmark_names(None);
    let thorax = ISB_THORAX_MARKERS;
    for (name, _) in RUN_TRIALS {
        let pre = propel::parquet_io::read_timeseries(&derived.join(format!("preprocess/{name}.parquet"))).unwrap();
        let ik = propel::parquet_io::read_timeseries(&derived.join(format!("ik/{name}.parquet"))).unwrap();
        let present = |label: &str, i: usize| at(&pre, label, i).is_some();
        let has_thorax: Vec<bool> = (0..pre.len).map(|i| thorax.iter().all(|m| present(m, i))).collect();
        let arm_labels = |side: Side| -> Vec<String> {
            ARM_LANDMARKS.iter().chain(CLUSTER.iter()).map(|b| format!("{}{b}", px(side))).collect()
        };
        let eligible = |side: Side| -> Vec<bool> {
            let a = arm_labels(side);
            (0..pre.len).map(|i| has_thorax[i] && a.iter().all(|m| present(m, i))).collect()
        };
        let both: Vec<bool> = {
            let (r, l) = (eligible(Side::Right), eligible(Side::Left));
            r.iter().zip(&l).map(|(a, b)| *a && *b).collect()
        };
        let mut line = format!("{name}:");
        for side in [Side::Right, Side::Left] {
            let el = eligible(side);
            let status = scalars(&ik, &format!("ik.status.shoulder_elv_plane{}", sx(side)));
            let n_el = el.iter().filter(|b| **b).count();
            let solved = (0..ik.len).filter(|&i| el[i] && status[i] <= 1.0).count();
            line.push_str(&format!(" {side:?} arm solved {solved} / {n_el} eligible frames;"));
            assert!(n_el > 300, "{name} {side:?}: only {n_el} eligible frames");
            assert!(solved as f64 >= 0.95 * n_el as f64, "{name} {side:?}: solved {solved} of {n_el}");
        }
        let cols: Vec<&[f64]> = lm_all.iter().map(|m| scalars(&ik, &format!("residual.{m}"))).collect();
        let fr: Vec<f64> = (0..ik.len)
            .filter(|&i| both[i])
            .map(|i| {
                let v: Vec<f64> = cols.iter().map(|c| c[i]).filter(|x| x.is_finite()).collect();
                (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
            })
            .collect();
        let (med, p95) = (median(fr.clone()), percentile(fr, 0.95));
        line.push_str(&format!(" landmark RMS median {:.1} mm, p95 {:.1} mm", med * 1e3, p95 * 1e3));
        eprintln!("{line}");
        assert!(med <= 0.012, "{name}: median landmark RMS {med} m");
    }
}
