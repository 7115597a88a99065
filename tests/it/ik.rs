//! Inverse kinematics against independent references: marker positions placed with Pinocchio's
//! link placements (../shared/reference/*_dynamics.json) give back Pinocchio's q; and the shipped
//! sample's markers give the generator's joint angles (within 1° RMS).

use crate::util::{pipeline, scratch, shared_or_skip, text};
use propel::ik::{IkOptions, IkSolver};
use propel::model::markers::MarkerSpec;
use std::path::Path;

/// Marker offsets (m, link frame) put on every body segment of the reference arms.
const OFFSETS: [[f64; 3]; 3] = [[0.04, 0.0, 0.0], [0.0, -0.05, 0.0], [0.0, 0.0, 0.03]];
const SEGMENTS: [&str; 4] = ["humerus", "ulna", "forearm", "hand"];

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

#[test]
fn ik_recovers_pinocchio_states_on_the_reference_models() {
    let Some(dir) = shared_or_skip("reference") else { return };
    for name in ["arm7", "arms14", "arms14_tilted"] {
        let refd = json(&dir.join(format!("{name}_dynamics.json")));
        let mut model = propel::model::urdf::load_file(&dir.join(format!("{name}.urdf"))).unwrap();
        let links: Vec<String> = refd["link_frames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .filter(|l| SEGMENTS.iter().any(|s| l.ends_with(&format!("_{s}"))))
            .collect();
        let mut specs = Vec::new();
        for l in &links {
            for (k, o) in OFFSETS.iter().enumerate() {
                specs.push(MarkerSpec::new(&format!("{l}_{k}"), l, *o));
            }
        }
        model.set_markers(&specs).unwrap();
        let names: Vec<String> =
            refd["joint_names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().into()).collect();
        let idx: Vec<usize> = names.iter().map(|n| model.joint_index(n).unwrap()).collect();
        let mut solver = IkSolver::new(&model, IkOptions::default());
        let mut worst: f64 = 0.0;
        let states = refd["states"].as_array().unwrap();
        for (si, st) in states.iter().enumerate() {
            let q: Vec<f64> = st["q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            // Targets from Pinocchio's placements: p = R offset + t.
            let mut targets = Vec::new();
            for l in &links {
                let p = &st["placements"][l.as_str()];
                let r: Vec<f64> = p["rotation"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                let t: Vec<f64> = p["translation"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                for o in OFFSETS {
                    targets.push([0, 1, 2].map(|i| r[3 * i] * o[0] + r[3 * i + 1] * o[1] + r[3 * i + 2] * o[2] + t[i]));
                }
            }
            // Warm start 10° away from the answer in every joint, as from a previous frame
            // (states are independent random draws within the limits).
            let mut start = vec![0.0; model.nq()];
            for (k, &j) in idx.iter().enumerate() {
                let lim = model.joints()[j].limits;
                let s = if k % 2 == 0 { 1.0 } else { -1.0 };
                start[j] = (q[k] + s * 10f64.to_radians()).clamp(lim.lower, lim.upper);
            }
            solver.set_q(&start);
            solver.solve_frame(&targets).unwrap();
            for (k, &j) in idx.iter().enumerate() {
                let e = (solver.q()[j] - q[k]).abs().to_degrees();
                worst = worst.max(e);
                assert!(e < 0.01, "{name} state {si} joint {}: {e:.4} deg", names[k]);
            }
        }
        eprintln!("{name}: {} states, worst joint error {worst:.2e} deg", states.len());
    }
}

/// Per subject and truth channel with `prefix` (`q.`, `tau.`): (subject, joint, RMS error, truth
/// range) of the stage output `stage_file` against the generator's truth, skipping 0.5 s at each
/// end (filter edges) and NaN (flagged) frames.
fn rms_vs_truth(d: &Path, subjects: &[&str], stage_file: &str, prefix: &str) -> Vec<(String, String, f64, f64)> {
    let mut out = Vec::new();
    for s in subjects {
        let ik = propel::parquet_io::read_timeseries(&d.join("derived").join(s).join(stage_file)).unwrap();
        let truth =
            propel::parquet_io::read_timeseries(&d.join("raw").join(s).join("propulsion.truth.parquet")).unwrap();
        assert_eq!(ik.len, truth.len);
        for ch in truth.channels.iter().filter(|c| c.name.starts_with(prefix)) {
            let (propel::series::Samples::Scalar(t), Some(propel::series::Samples::Scalar(g))) =
                (&ch.samples, ik.channel(&ch.name).map(|c| &c.samples))
            else {
                panic!("{s}: no {} in the ik output", ch.name)
            };
            let skip = (0.5 * truth.rate_hz) as usize;
            let (mut sum, mut n) = (0.0, 0);
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in skip..truth.len - skip {
                let e = g[i] - t[i];
                if e.is_finite() {
                    sum += e * e;
                    n += 1;
                    lo = lo.min(t[i]);
                    hi = hi.max(t[i]);
                }
            }
            assert!(n > truth.len * 9 / 10, "{s} {}: only {n} of {} frames", ch.name, truth.len);
            out.push((s.to_string(), ch.name[prefix.len()..].to_string(), (sum / n as f64).sqrt(), hi - lo));
        }
    }
    out
}

/// The whole measurement chain on the shipped sample (`pipeline run --stage envelopes`: ingest,
/// preprocess, model, ik, id, cycles, envelopes) against the generator's truth: joint angles within 1° RMS, joint
/// torques within 1 N·m RMS and 5 % of their range, for every joint of every subject (the cycle
/// figures are checked in cycles_stage.rs); then the standalone `pipeline ik`.
#[test]
fn measurement_chain_on_the_shipped_sample_matches_the_truth() {
    let d = scratch("ik-sample");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(root.join("pipeline.toml"), d.join("pipeline.toml")).unwrap();
    let subjects = ["S01", "S02", "S03", "S04", "S05"];
    for s in subjects {
        let dst = d.join("raw").join(s);
        std::fs::create_dir_all(&dst).unwrap();
        for e in std::fs::read_dir(root.join("raw").join(s)).unwrap().flatten() {
            std::fs::copy(e.path(), dst.join(e.file_name())).unwrap();
        }
    }
    // The measurement stages only (the optimizer's paper budget is for release builds).
    let o = pipeline(&d, &["run", "--stage", "envelopes"]);
    assert!(o.status.success(), "{}", text(&o));
    let rms = rms_vs_truth(&d, &subjects, "ik/propulsion.parquet", "q.");
    assert_eq!(rms.len(), 70);
    let worst = rms.iter().fold(0.0f64, |a, r| a.max(r.2.to_degrees()));
    for (s, j, r, _) in &rms {
        assert!(r.to_degrees() < 1.0, "{s} {j}: IK {:.3} deg RMS from the truth", r.to_degrees());
    }
    eprintln!("IK vs truth on raw/: worst joint RMS {worst:.2} deg over {} joint-trials", rms.len());
    let rms = rms_vs_truth(&d, &subjects, "id/propulsion.parquet", "tau.");
    assert_eq!(rms.len(), 70);
    let (mut worst, mut worst_pct) = (0.0f64, 0.0f64);
    for (s, j, r, range) in &rms {
        worst = worst.max(*r);
        worst_pct = worst_pct.max(100.0 * r / range);
        assert!(*r < 1.0 && *r < 0.05 * range, "{s} {j}: ID {r:.3} N·m RMS from the truth, range {range:.2} N·m");
    }
    eprintln!("ID vs truth on raw/: worst joint RMS {worst:.3} N·m, worst {worst_pct:.1} % of range");

    // The standalone tool on the same model and the raw (unfiltered) C3D, as OpenSim's IK tool
    // would be run: .mot in degrees and .csv in rad, read back by propel's MOT reader.
    let urdf = d.join("derived/S01/model/model.urdf");
    let o = pipeline(
        &d,
        &["ik", "--model", urdf.to_str().unwrap(), "--input", "raw/S01/propulsion.c3d", "--out", "S01.mot"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let summary = text(&o);
    assert!(summary.contains("30 of 30 model markers matched") && summary.contains("RFA1"), "{summary}");
    let mot = propel::readers::mot::parse(&std::fs::read(d.join("S01.mot")).unwrap(), "S01.mot").unwrap();
    assert_eq!(mot.field("inDegrees"), Some("yes"));
    let truth = propel::parquet_io::read_timeseries(&d.join("raw/S01/propulsion.truth.parquet")).unwrap();
    let rec = propel::readers::mot::to_recording(&mot, "S01.mot");
    let ts = &rec.streams[0];
    assert_eq!(ts.len, truth.len);
    for joint in ["elbow_flex_r", "shoulder_elv_l"] {
        // The MOT reader converts degrees to rad.
        let (Some(propel::series::Samples::Scalar(got)), Some(propel::series::Samples::Scalar(want))) =
            (ts.channel(joint).map(|c| &c.samples), truth.channel(&format!("q.{joint}")).map(|c| &c.samples))
        else {
            panic!("no {joint} in the .mot: {:?}", ts.channels.iter().map(|c| &c.name).collect::<Vec<_>>())
        };
        let (mut sum, mut n) = (0.0, 0);
        for (g, w) in got.iter().zip(want) {
            if (g - w).is_finite() {
                sum += (g - w) * (g - w);
                n += 1;
            }
        }
        // Unfiltered markers (0.5 mm noise, 2-4 mm soft-tissue wobble): a looser bound than the
        // stage's, which runs on filtered markers.
        let rms = (sum / n as f64).sqrt().to_degrees();
        assert!(n > truth.len / 2 && rms < 2.0, "pipeline ik {joint}: {rms:.2} deg RMS over {n} frames");
    }
    let o = pipeline(
        &d,
        &["ik", "--model", urdf.to_str().unwrap(), "--input", "raw/S01/propulsion.c3d", "--out", "S01.csv"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let csv = std::fs::read_to_string(d.join("S01.csv")).unwrap();
    assert!(csv.starts_with("time_s,shoulder_elv_plane_r_rad,"), "{}", &csv[..80.min(csv.len())]);
    assert_eq!(csv.lines().count(), truth.len + 1);
    // Bad input: a clear error, exit 1, no output file.
    let o = pipeline(&d, &["ik", "--model", urdf.to_str().unwrap(), "--input", "pipeline.toml", "--out", "x.mot"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(!d.join("x.mot").exists());
}
