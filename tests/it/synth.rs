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
        // Power balance of the truth: the clutches deliver what the resistance takes over the
        // cycle (the wheel's kinetic energy at the push onsets differs by little).
        for c in t["cycles"].as_array().unwrap() {
            let (e, r) = (c["clutch_energy_j"].as_f64().unwrap(), c["resistance_energy_j"].as_f64().unwrap());
            assert!((e / r - 1.0).abs() < 0.01, "{s}: clutch energy {e} J vs resistance {r} J");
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

/// The chair of a generated sample as a test sees it: the gear ratio from its pipeline.toml and
/// the coasting deceleration of the free wheel from the closed form α = F_res r / (m r² + I_W),
/// F_res = m g (sin 6° + C_rr cos 6°), m = the subject's mass + the chair's.
struct Chair {
    gear: f64,
    alpha: f64,
    f_res: f64,
    radius: f64,
    lever_len: f64,
    tare_fy: f64,
    tare_mz: f64,
}

fn chair_of(dir: &Path, subject: &str) -> Chair {
    use propel::sim::chair::{CHAIR_MASS_KG, G, ROLLING_COEFF, SLOPE_DEG, WHEEL_INERTIA_KGM2, WHEEL_RADIUS_M};
    let cfg: toml::Table = std::fs::read_to_string(dir.join("pipeline.toml")).unwrap().parse().unwrap();
    let gear = cfg["simulate"]["plant"]["gear_ratio"].as_float().unwrap();
    let sub = cfg["subject"].as_array().unwrap().iter().find(|s| s["id"].as_str() == Some(subject)).unwrap();
    let m = sub["mass_kg"].as_float().unwrap() + CHAIR_MASS_KG;
    let a = SLOPE_DEG.to_radians();
    let f_res = m * G * (a.sin() + ROLLING_COEFF * a.cos());
    let r = WHEEL_RADIUS_M;
    let tare = |k: &str, i: usize| cfg["id"][k].as_array().unwrap()[i].as_float().unwrap();
    Chair {
        gear,
        alpha: f_res * r / (m * r * r + WHEEL_INERTIA_KGM2),
        f_res,
        radius: r,
        lever_len: sub["handle_distance_m"].as_float().unwrap(),
        tare_fy: tare("sensor_force_offset_n", 1),
        tare_mz: tare("sensor_moment_offset_nm", 2),
    }
}

/// A one-way clutch driven by a recorded lever angle (rad, `rate` Hz): the wheel coasts at −α
/// unless the geared lever rate G θ̇ (central differences) catches it, then turns with it:
/// ω_{n+1} = max(ω_n − α Δt, G θ̇_{n+1}, 0), from rest. Returns (θ̇, ω, engaged) per sample
/// (engaged: G θ̇ within `tol` rad/s of ω, i.e. the lever holds the wheel up).
fn clutch_model(theta: &[f64], rate: f64, chair: &Chair, tol: f64) -> (Vec<f64>, Vec<f64>, Vec<bool>) {
    let n = theta.len();
    let dt = 1.0 / rate;
    let rate_of = |i: usize| (theta[(i + 1).min(n - 1)] - theta[i.saturating_sub(1)]) / (2.0 * dt);
    let th_d: Vec<f64> = (0..n).map(|i| if i == 0 || i == n - 1 { f64::NAN } else { rate_of(i) }).collect();
    let mut w = vec![0.0; n];
    let mut eng = vec![false; n];
    for i in 1..n {
        let coast = (w[i - 1] - chair.alpha * dt).max(0.0);
        let lever = chair.gear * th_d[i];
        w[i] = if lever.is_finite() { coast.max(lever) } else { coast };
        eng[i] = lever.is_finite() && lever >= w[i] - tol;
    }
    (th_d, w, eng)
}

/// A generated sample (2 subjects, 12 s), once per test binary.
fn generated() -> &'static Path {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let d = scratch("synth-clutch");
        let opts =
            propel::synth::SampleOptions { subjects: 2, duration_s: 12.0, ..propel::synth::SampleOptions::small() };
        propel::synth::write_sample(&d, &opts).unwrap();
        d
    })
}

/// Push windows (onset, recovery onset, next onset) after `skip_s`, from the truth's events.
fn pushes(ts: &propel::series::TimeSeries, skip_s: f64) -> Vec<(f64, f64, f64)> {
    let times = |name: &str| -> Vec<f64> { ts.events.iter().filter(|e| e.name == name).map(|e| e.time_s).collect() };
    let (on, rec) = (times("push_onset"), times("recovery_onset"));
    on.windows(2)
        .filter(|w| w[0] >= skip_s)
        .map(|w| (w[0], *rec.iter().find(|&&r| r > w[0]).unwrap(), w[1]))
        .filter(|p| p.1 < p.2)
        .collect()
}

/// The stroke agrees with the chair's one-way clutch: driven by the truth's lever angle, a clutch
/// of the pipeline.toml's gear ratio on the closed-form coasting wheel is engaged (the geared
/// lever rate reaches the wheel's) from 10 % to 80 % of every push and free outside, the wheel
/// it turns is the truth's `wheel_rate`, and its mean is the 2 rad/s target.
#[test]
fn sample_stroke_keeps_the_one_way_clutch_engaged_from_10_to_80_percent_of_the_push() {
    use propel::series::Samples;
    let dir = generated();
    for s in ["S01", "S02"] {
        let chair = chair_of(dir, s);
        let t = json(&dir.join("raw").join(s).join("propulsion.truth.json"));
        assert_eq!(t["clutch"]["gear_ratio"].as_f64(), Some(chair.gear), "{s}: truth vs pipeline.toml");
        let ts =
            propel::parquet_io::read_timeseries(&dir.join("raw").join(s).join("propulsion.truth.parquet")).unwrap();
        let col = |name: &str| match &ts.channel(name).unwrap().samples {
            Samples::Scalar(v) => v.clone(),
            Samples::Point(_) => panic!("{name} is not scalar"),
        };
        let (theta, wheel_truth) = (col("lever_angle"), col("wheel_rate"));
        let (th_d, w, eng) = clutch_model(&theta, ts.rate_hz, &chair, 0.02);
        let time = |i: usize| i as f64 / ts.rate_hz;
        let ps = pushes(&ts, 1.0);
        assert!(ps.len() >= 10, "{s}: {} pushes", ps.len());
        let (mut wsum, mut tsum) = (0.0, 0.0);
        for &(t0, tr, t1) in &ps {
            let mut engaged_u = Vec::new();
            for i in 0..theta.len() {
                let ti = time(i);
                if ti >= t0 && ti < t1 {
                    assert!(
                        (w[i] - wheel_truth[i]).abs() < 0.03,
                        "{s} t={ti:.3}: wheel {} vs truth {}",
                        w[i],
                        wheel_truth[i]
                    );
                    wsum += w[i];
                    tsum += 1.0;
                }
                if ti < t0 || ti > t1 {
                    continue;
                }
                let u = (ti - t0) / (tr - t0);
                if ti > tr {
                    assert!(!eng[i], "{s} t={ti:.3}: clutch engaged in the recovery");
                } else if (0.13..=0.77).contains(&u) {
                    assert!(eng[i], "{s} t={ti:.3} u={u:.3}: free, G θ̇ {} vs wheel {}", chair.gear * th_d[i], w[i]);
                } else if !(0.07..=0.83).contains(&u) {
                    assert!(!eng[i], "{s} t={ti:.3} u={u:.3}: engaged outside 10..80 % of the push");
                }
                if eng[i] {
                    engaged_u.push(u);
                }
            }
            assert!(!engaged_u.is_empty(), "{s}: push at {t0:.3} s never engages");
        }
        let mean = wsum / tsum;
        assert!((mean / 2.0 - 1.0).abs() < 0.02, "{s}: mean wheel rate {mean} rad/s");
    }
}

/// Energy: the hand's work on the lever while the clutch is engaged (torque about the pivot from
/// the tared sensor, M_z + (d − 0.05 m) F_y, times θ̇ from the sensor's lever angle; both hands,
/// the left is the mirror) is what the 6° slope and the rolling resistance take at 2 rad/s,
/// F_res r · 2 rad/s · T: within 6 % per cycle (the cycles scatter) and 2 % over the trial; and
/// within 2 % of F_res r ∫ω of the clutch model per cycle (the rest: the lever's own kinetic and
/// potential energy, noise). While free the hand only moves the lever: |F_t| < 15 N.
#[test]
fn sample_hand_work_through_the_clutch_pays_the_slope_and_rolling_resistance() {
    let dir = generated();
    for s in ["S01", "S02"] {
        let chair = chair_of(dir, s);
        let text = std::fs::read_to_string(dir.join("raw").join(s).join("propulsion_lever.csv")).unwrap();
        let rows: Vec<Vec<f64>> = text
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("time"))
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        let rate = 1.0 / (rows[1][0] - rows[0][0]);
        let theta: Vec<f64> = rows.iter().map(|r| r[7]).collect();
        let (th_d, w, eng) = clutch_model(&theta, rate, &chair, 0.02);
        let ft: Vec<f64> = rows.iter().map(|r| r[2] - chair.tare_fy).collect();
        let torque: Vec<f64> =
            rows.iter().zip(&ft).map(|(r, f)| r[6] - chair.tare_mz + (chair.lever_len - 0.05) * f).collect();
        let ts =
            propel::parquet_io::read_timeseries(&dir.join("raw").join(s).join("propulsion.truth.parquet")).unwrap();
        let marker_time = |i: usize| rows[i][0] + propel::synth::SYNC_OFFSET_S;
        let (mut work_sum, mut target_sum) = (0.0, 0.0);
        let ps = pushes(&ts, 1.5);
        assert!(ps.len() >= 9, "{s}: {} cycles", ps.len());
        for &(t0, _, t1) in ps.iter().filter(|p| p.2 < marker_time(rows.len() - 2)) {
            let (mut work, mut angle) = (0.0, 0.0);
            for i in 1..rows.len() - 1 {
                let tm = marker_time(i);
                if tm < t0 || tm >= t1 {
                    continue;
                }
                angle += w[i] / rate;
                if eng[i] {
                    work += 2.0 * torque[i] * th_d[i] / rate;
                } else {
                    assert!(ft[i].abs() < 15.0, "{s} t={tm:.2}: {} N on the free lever", ft[i]);
                }
            }
            let target = chair.f_res * chair.radius * 2.0 * (t1 - t0);
            let taken = chair.f_res * chair.radius * angle;
            assert!((work / target - 1.0).abs() < 0.06, "{s} cycle at {t0:.2} s: {work} J vs {target} J at 2 rad/s");
            assert!((work / taken - 1.0).abs() < 0.02, "{s} cycle at {t0:.2} s: {work} J vs {taken} J taken");
            work_sum += work;
            target_sum += target;
        }
        assert!((work_sum / target_sum - 1.0).abs() < 0.02, "{s}: {work_sum} J vs {target_sum} J over the trial");
    }
}
