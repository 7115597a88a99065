//! The `id` stage's inverse dynamics against the shipped sample's ground truth.
//!
//! The truth torques (raw/<s>/propulsion.truth.parquet, `tau.<joint>`) were made by RNEA on the
//! generating model with the exact hand loads and 1200 Hz central-difference derivatives of
//! the exact joint angles. Here the id library function gets the TRUTH angles (as if IK were
//! perfect) and the preprocess output (the noisy, offset, 10 Hz-filtered, synced lever sensor),
//! on the model the model stage built from the static trial, so the comparison isolates the
//! inverse dynamics (derivatives, load transformation, model) from IK errors.

use crate::util::{pipeline, scratch, text};
use propel::kinetics::inverse_dynamics::{IdConfig, inverse_dynamics};
use propel::model::urdf::load_isb_model as load_model;
use propel::series::{Channel, ChannelKind, Samples, TimeSeries};
use propel::types::Side;
use std::path::Path;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        let t = to.join(e.file_name());
        if p.is_dir() {
            copy_dir(&p, &t);
        } else {
            std::fs::copy(&p, &t).unwrap();
        }
    }
}

fn scalar(ts: &TimeSeries, name: &str) -> Vec<f64> {
    match &ts.channel(name).unwrap_or_else(|| panic!("no channel {name}")).samples {
        Samples::Scalar(v) => v.clone(),
        Samples::Point(_) => panic!("{name} is not scalar"),
    }
}

/// The truth's `q.<joint>` channels as an ik-like series.
fn truth_q(truth: &TimeSeries, joints: &[String]) -> TimeSeries {
    let mut q = TimeSeries::new("ik", truth.rate_hz, truth.start_s, truth.len);
    for j in joints {
        q.push(Channel::scalar(format!("q.{j}"), ChannelKind::Angle, "rad", "rad", scalar(truth, &format!("q.{j}"))));
    }
    q.events = truth.events.clone();
    q
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The synthetic lever sensor's constant zero offset, the same for every subject: the tare record
/// the sample's pipeline.toml `[id]` carries, as a lab would know it from zeroing the sensor.
const SYNTH_FORCE_OFFSET_N: [f64; 3] = propel::synth::LEVER_FORCE_OFFSET_N;
const SYNTH_MOMENT_OFFSET_NM: [f64; 3] = propel::synth::LEVER_MOMENT_OFFSET_NM;

/// Per joint: (name, RMS error N·m, max error N·m, truth range N·m) over the frames at least
/// `edge` from both ends where both are finite.
fn torque_errors(out: &TimeSeries, truth: &TimeSeries, joints: &[String], edge: usize) -> Vec<(String, f64, f64, f64)> {
    let n = out.len;
    joints
        .iter()
        .map(|j| {
            let got = scalar(out, &format!("tau.{j}"));
            let want = scalar(truth, &format!("tau.{j}"));
            let (mut se, mut cnt, mut mx) = (0.0, 0usize, 0.0f64);
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in edge..n.saturating_sub(edge) {
                if !(got[i].is_finite() && want[i].is_finite()) {
                    continue;
                }
                let e = got[i] - want[i];
                se += e * e;
                cnt += 1;
                mx = mx.max(e.abs());
                lo = lo.min(want[i]);
                hi = hi.max(want[i]);
            }
            assert!(cnt > n / 2, "{j}: only {cnt} comparable frames");
            (j.clone(), (se / cnt as f64).sqrt(), mx, hi - lo)
        })
        .collect()
}

/// ID from the truth angles and the preprocessed lever sensor vs the truth torques, S01..S05.
///
/// Measured (debug build, this machine): with the sensor's zero offset removed every joint is
/// within 0.14 N·m RMS and 2 % of its range (what is left is the sensor noise and the 10 Hz
/// force filter; the 6 Hz angle filter and the statically refined model add < 0.02 N·m). With
/// the raw, un-zeroed readings (the `[id]` defaults, no tare) the constant offset
/// of 2 N / 0.05 N·m dominates: up to 0.73 N·m RMS (elbow), ~11 % of the small wrist-flexion
/// range, ~5.5 % of shoulder elevation plane. So the 5 % bound is asserted on the zeroed
/// readings and only the 1 N·m bound on the raw ones.
#[test]
fn id_from_truth_angles_matches_truth_torques() {
    let d = scratch("id-stage-truth");
    copy_dir(&root().join("raw"), &d.join("raw"));
    std::fs::copy(root().join("pipeline.toml"), d.join("pipeline.toml")).unwrap();
    let o = pipeline(&d, &["run", "--stage", "model"]);
    assert!(o.status.success(), "{}", text(&o));

    let zeroed = IdConfig {
        sensor_force_offset_n: SYNTH_FORCE_OFFSET_N,
        sensor_moment_offset_nm: SYNTH_MOMENT_OFFSET_NM,
        ..IdConfig::default()
    };
    let mut failures = Vec::new();
    let mut worst = [(0.0f64, 0.0f64); 2];
    for s in ["S01", "S02", "S03", "S04", "S05"] {
        let model = load_model(&d.join("derived").join(s).join("model").join("model.urdf")).unwrap();
        let joints: Vec<String> = model.joint_names().map(str::to_string).collect();
        let truth =
            propel::parquet_io::read_timeseries(&d.join("raw").join(s).join("propulsion.truth.parquet")).unwrap();
        let pre = propel::parquet_io::read_timeseries(
            &d.join("derived").join(s).join("preprocess").join("propulsion.parquet"),
        )
        .unwrap();
        let q = truth_q(&truth, &joints);
        // Exclude the first and last 0.5 s (filter edges; the lever sensor starts 0.25 s in).
        let edge = (0.5 * truth.rate_hz).round() as usize;
        let mut rows = Vec::new();
        for (k, cfg) in [&zeroed, &IdConfig::default()].into_iter().enumerate() {
            let t0 = std::time::Instant::now();
            let (out, report) = inverse_dynamics(&model, &q, Some(&pre), Some(Side::Right), cfg).unwrap();
            if k == 0 {
                let us = t0.elapsed().as_secs_f64() * 1e6 / out.len as f64;
                println!("{s}: {} frames, {us:.1} µs/frame (filters, loads, RNEA)", out.len);
            }
            assert!(report["load"]["right"]["source"].as_str().unwrap().starts_with("measured"));
            assert!(report["load"]["left"]["source"].as_str().unwrap().contains("mirror"));
            assert_eq!(report["frames_with_nan_torques"], 31, "{s}: the sensor's first 30 frames and last one");
            rows.push(torque_errors(&out, &truth, &joints, edge));
        }
        println!("  {:<21} {:>22} {:>22} {:>8}", "joint", "zeroed: rms max N·m", "raw: rms max N·m", "range");
        for (z, r) in rows[0].iter().zip(&rows[1]) {
            let (j, range) = (&z.0, z.3);
            println!(
                "  {j:<21} {:>7.3} {:>6.3} {:>5.1}%  {:>7.3} {:>6.3} {:>5.1}%  {range:>7.3}",
                z.1,
                z.2,
                100.0 * z.1 / range,
                r.1,
                r.2,
                100.0 * r.1 / range
            );
            for (k, e) in [z, r].into_iter().enumerate() {
                worst[k] = (worst[k].0.max(e.1), worst[k].1.max(e.1 / range));
            }
            if z.1 > 1.0 || z.1 > 0.05 * range {
                failures.push(format!(
                    "{s} {j} (zeroed): rms {:.3} N·m, {:.1} % of {range:.3}",
                    z.1,
                    100.0 * z.1 / range
                ));
            }
            if r.1 > 1.0 {
                failures.push(format!("{s} {j} (raw): rms {:.3} N·m", r.1));
            }
        }
    }
    for (k, label) in ["zeroed", "raw"].iter().enumerate() {
        println!("worst {label}: rms {:.3} N·m, rms/range {:.1} %", worst[k].0, 100.0 * worst[k].1);
    }
    assert!(failures.is_empty(), "torque errors over the bounds:\n{}", failures.join("\n"));
}

#[test]
fn trial_without_forces_gets_torques_without_external_load() {
    // The generating model of S01 (from its static truth), the truth angles, no hand forces.
    use propel::anthro::arm_urdf::{ArmModelParams, arms_urdf};
    let dir = root().join("raw").join("S01");
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("static.truth.json")).unwrap()).unwrap();
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let mut p =
        ArmModelParams::new(propel::types::Sex::Male, f(&t["subject"]["height_m"]), f(&t["subject"]["mass_kg"]));
    let th = &t["model"]["thorax_position_m"];
    p.thorax_position_m = [f(&th[0]), f(&th[1]), f(&th[2])];
    let d = scratch("id-stage-noforce");
    let urdf = d.join("model.urdf");
    std::fs::write(&urdf, arms_urdf(&p).unwrap()).unwrap();
    let model = load_model(&urdf).unwrap();
    assert_eq!(<[f64; 3]>::from(model.gravity()), propel::model::GRAVITY_ISB);
    let joints: Vec<String> = model.joint_names().map(str::to_string).collect();
    let truth = propel::parquet_io::read_timeseries(&dir.join("propulsion.truth.parquet")).unwrap();
    let q = truth_q(&truth, &joints);
    let (out, report) = inverse_dynamics(&model, &q, None, None, &IdConfig::default()).unwrap();
    for side in ["right", "left"] {
        let src = report["load"][side]["source"].as_str().unwrap();
        assert!(src.contains("no hand-force recording") && src.contains("without external load"), "{src}");
        assert_eq!(report["load"][side]["applied"], false);
        assert!(out.meta[&format!("id.load_{side}")].contains("without external load"));
    }
    assert!(out.provenance.iter().any(|p| p.contains("without external load")));
    assert_eq!(out.events, truth.events);
    // Torques = RNEA of the written (filtered) state without any external wrench.
    let mut data = propel::dynamics::Data::new(&model);
    let cols = |pre: &str| -> Vec<Vec<f64>> { joints.iter().map(|j| scalar(&out, &format!("{pre}.{j}"))).collect() };
    let (qc, qdc, qddc, tc) = (cols("q"), cols("qd"), cols("qdd"), cols("tau"));
    let truth_tau: Vec<Vec<f64>> = joints.iter().map(|j| scalar(&truth, &format!("tau.{j}"))).collect();
    let mut differs = 0.0f64;
    for i in (0..out.len).step_by(13) {
        let at = |c: &Vec<Vec<f64>>| -> Vec<f64> { c.iter().map(|v| v[i]).collect() };
        let tau = propel::dynamics::rnea::rnea(&model, &mut data, &at(&qc), &at(&qdc), &at(&qddc), &[]).unwrap();
        for (j, name) in joints.iter().enumerate() {
            assert!((tau[j] - tc[j][i]).abs() < 1e-9, "frame {i} {name}: {} vs {}", tau[j], tc[j][i]);
            differs = differs.max((tc[j][i] - truth_tau[j][i]).abs());
        }
    }
    // The truth has the hand loads: without them the torques must differ noticeably.
    assert!(differs > 1.0, "free-arm torques within {differs} N·m of the loaded truth");
    let hf = match &out.channel("hand_force_r").unwrap().samples {
        Samples::Point(v) => v.clone(),
        Samples::Scalar(_) => panic!(),
    };
    assert!(hf.iter().all(|p| p.iter().all(|c| c.is_nan())));
}
