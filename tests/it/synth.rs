//! The shipped sample (src/synth/): reproducible byte for byte, readable, small, and its
//! ground truth matches the paper's cycle figures; the model stage recovers the generating
//! model's segment lengths from the static trial.

use crate::util::{data_files, pipeline, sample_project, scratch, text};
use propel::readers::{ReadOptions, read_path};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

const SUBJECTS: [&str; 5] = ["S01", "S02", "S03", "S04", "S05"];

#[test]
fn synth_reproduces_committed_sample_byte_for_byte() {
    let d = scratch("synth-repro");
    propel::synth::write_sample(&d, &propel::synth::SampleOptions::shipped()).unwrap();
    let made = data_files(&d.join("raw"));
    let committed = data_files(&root().join("raw"));
    assert_eq!(made, committed, "file lists differ");
    for f in &made {
        let a = std::fs::read(d.join("raw").join(f)).unwrap();
        let b = std::fs::read(root().join("raw").join(f)).unwrap();
        assert!(a == b, "raw/{} differs from the committed file", f.display());
    }
    let a = std::fs::read(d.join("pipeline.toml")).unwrap();
    let b = std::fs::read(root().join("pipeline.toml")).unwrap();
    assert!(a == b, "pipeline.toml differs from the committed one");
}

#[test]
fn committed_sample_loads_is_small_and_matches_the_paper() {
    let raw = root().join("raw");
    let total: u64 = data_files(&raw).iter().map(|f| std::fs::metadata(raw.join(f)).unwrap().len()).sum();
    assert!(total <= 10 * 1024 * 1024, "raw/ is {total} bytes");
    for s in SUBJECTS {
        let dir = raw.join(s);
        for f in ["static.c3d", "propulsion.c3d", "propulsion_lever.csv"] {
            let rec = read_path(&dir.join(f), &ReadOptions::default()).unwrap_or_else(|e| panic!("{s}/{f}: {e}"));
            assert!(!rec.streams.is_empty(), "{s}/{f}: no streams");
        }
        let ts = propel::parquet_io::read_timeseries(&dir.join("propulsion.truth.parquet")).unwrap();
        assert_eq!(ts.rate_hz, 120.0);
        assert_eq!(ts.len, 2400);
        assert!(ts.channel("tau.shoulder_elv_r").is_some() && ts.channel("q.wrist_dev_l").is_some());
        assert!(ts.events.iter().any(|e| e.name == "push_onset"));
        let t = json(&dir.join("propulsion.truth.json"));
        let period = t["mean_period_s"].as_f64().unwrap();
        let push = t["mean_push_percent"].as_f64().unwrap();
        assert!((period / 0.9 - 1.0).abs() < 0.02, "{s}: mean cycle {period} s");
        assert!((push / 47.4 - 1.0).abs() < 0.02, "{s}: push {push} %");
        let res = t["ik"]["max_grip_residual_m"].as_f64().unwrap();
        assert!(res < 1e-4, "{s}: IK residual {res} m");
        // Power balance: each push delivers half the energy of its cycle.
        let power = t["load"]["power_w"].as_f64().unwrap();
        for (c, w) in t["cycles"].as_array().unwrap().iter().zip(t["load"]["work_per_push_j"].as_array().unwrap()) {
            let e = power * c["period_s"].as_f64().unwrap();
            assert!((w.as_f64().unwrap() / (0.5 * e) - 1.0).abs() < 0.01, "{s}: work {w} vs {e}/2");
        }
    }
}

#[test]
fn model_stage_recovers_generating_lengths() {
    let d = sample_project("synth-model");
    let o = pipeline(&d, &["run", "--stage", "model"]);
    assert!(o.status.success(), "{}", text(&o));
    for s in ["S01", "S02"] {
        let truth = json(&d.join("raw").join(s).join("static.truth.json"));
        let report = json(&d.join("derived").join(s).join("model").join("model.report.json"));
        for (k, t) in [("upper_arm", "upper_arm_length_m"), ("forearm", "forearm_length_m"), ("hand", "hand_length_m")]
        {
            let got = report["lengths"][k]["m"].as_f64().unwrap();
            let want = truth["model"][t].as_f64().unwrap();
            assert!((got - want).abs() < 0.005, "{s} {k}: model stage {got} m, generating model {want} m");
        }
    }
}

#[test]
fn truth_joint_angles_put_the_grips_on_the_handles() {
    // Independent of the generator's own residual: rebuild the generating model from the
    // truth JSON, run forward kinematics on the stored joint angles and compare the grip
    // frames with the handle positions from the stored lever angle.
    use propel::anthro::arm_urdf::{ArmModelParams, arms_urdf, joint_names};
    use propel::series::Samples;
    for s in ["S01", "S04"] {
        let dir = root().join("raw").join(s);
        let t = json(&dir.join("static.truth.json"));
        let f = |v: &serde_json::Value| v.as_f64().unwrap();
        let mut p =
            ArmModelParams::new(propel::types::Sex::Male, f(&t["subject"]["height_m"]), f(&t["subject"]["mass_kg"]));
        let th = &t["model"]["thorax_position_m"];
        p.thorax_position_m = [f(&th[0]), f(&th[1]), f(&th[2])];
        let model = propel::model::urdf::load_str(&arms_urdf(&p).unwrap(), "m.urdf").unwrap();
        let mut data = propel::dynamics::Data::new(&model);
        let pivot = &t["chair"]["lever_pivot_r_m"];
        let (px, py, pz) = (f(&pivot[0]), f(&pivot[1]), f(&pivot[2]));
        let d = f(&t["chair"]["lever_length_m"]);
        let ts = propel::parquet_io::read_timeseries(&dir.join("propulsion.truth.parquet")).unwrap();
        let col = |name: &str| match &ts.channel(name).unwrap().samples {
            Samples::Scalar(v) => v.clone(),
            Samples::Point(_) => panic!("{name} is not scalar"),
        };
        let qs: Vec<Vec<f64>> = joint_names().iter().map(|j| col(&format!("q.{j}"))).collect();
        let lever = col("lever_angle");
        let (gr, gl) = (model.frame_index("grip_r").unwrap(), model.frame_index("grip_l").unwrap());
        let mut worst: f64 = 0.0;
        for i in (0..ts.len).step_by(7) {
            let q: Vec<f64> = qs.iter().map(|c| c[i]).collect();
            propel::dynamics::kinematics::frames_forward_kinematics(&model, &mut data, &q).unwrap();
            let (x, y) = (px + d * lever[i].sin(), py + d * lever[i].cos());
            for (g, z) in [(gr, pz), (gl, -pz)] {
                let o = data.o_mf[g].translation;
                worst = worst.max(((o.x - x).powi(2) + (o.y - y).powi(2) + (o.z - z).powi(2)).sqrt());
            }
        }
        assert!(worst < 1e-4, "{s}: grip {worst} m from the handle");
    }
}
