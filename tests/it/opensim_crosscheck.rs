//! propel against OpenSim 4 (pip `opensim`, the tool this field checks itself against) on the
//! same subject model: the model stage's `model.osim` loaded by OpenSim, and
//!
//! * forward kinematics (every marker), the mass matrix and inverse dynamics at 200 random
//!   in-limit states, ≤ 1e-9 (m; relative to the largest entry);
//! * OpenSim's InverseKinematicsTool on the markers propel's IK solves (the same file, the same
//!   marker weights): per-joint RMS difference ≤ 0.5°, on the sample and on a fei-nta trial;
//! * OpenSim's InverseDynamicsTool with the id stage's kinematics and external loads files:
//!   per-joint RMS difference ≤ 1 % of the joint's torque range;
//! * the sample's truth recomputed by OpenSim on the generating model (markers from the truth
//!   angles, torques from the truth angles and hand forces): the truth is right by an independent
//!   implementation, and the pipeline's IK and ID are measured against it.
//!
//! The Python side is tests/python/opensim_crosscheck.py.

use crate::util::{pipeline, python_with, sample_project, text};
use nalgebra::Vector3;
use propel::dynamics::{Data, crba, forward_kinematics, rnea};
use propel::model::Model;
use propel::model::urdf::{load_file, load_isb_model};
use propel::series::TimeSeries;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/opensim_crosscheck.py")
}

/// Runs the OpenSim script and parses its JSON.
fn opensim(args: &[&Path]) -> Value {
    let py = python_with(&[("opensim", "opensim")]);
    // OpenSim's tools write opensim.log into the working folder: not the checkout.
    let out = Command::new(py)
        .current_dir(env!("CARGO_TARGET_TMPDIR"))
        .arg(script())
        .args(args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "opensim_crosscheck.py failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let json = stdout.lines().rev().find(|l| l.starts_with('{')).expect("JSON line");
    serde_json::from_str(json).expect("JSON")
}

/// The sample project with `stage` and its upstream run for S01.
fn sample_through(name: &str, stage: &str) -> PathBuf {
    let dir = sample_project(name);
    let out = pipeline(&dir, &["run", "--subject", "S01", "--stage", stage, "--quiet"]);
    assert!(out.status.success(), "{}", text(&out));
    dir
}

fn scalar(ts: &TimeSeries, name: &str) -> Vec<f64> {
    ts.scalar(name).unwrap_or_else(|| panic!("no channel {name}")).to_vec()
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect()
}

/// (q, qd, qdd) in the model's joint order (rad, rad/s, rad/s²).
type State = (Vec<f64>, Vec<f64>, Vec<f64>);

/// The states CSV of the script's `states` command: `q.<joint>`, `qd.<joint>`, `qdd.<joint>`.
fn write_states(path: &Path, names: &[String], states: &[State]) {
    let header: Vec<String> =
        ["q.", "qd.", "qdd."].iter().flat_map(|p| names.iter().map(move |j| format!("{p}{j}"))).collect();
    let mut csv = header.join(",") + "\n";
    for (q, qd, qdd) in states {
        let row: Vec<String> = q.iter().chain(qd).chain(qdd).map(|v| format!("{v:?}")).collect();
        csv.push_str(&row.join(","));
        csv.push('\n');
    }
    std::fs::write(path, csv).unwrap();
}

/// FK of every marker, M(q) and RNEA at 200 random states inside the joint limits, propel vs
/// OpenSim on the model stage's .osim of the same subject.
#[test]
fn opensim_fk_mass_matrix_and_inverse_dynamics_match_propel() {
    let dir = sample_through("osim-states", "model");
    let mdir = dir.join("derived/S01/model");
    let model = load_isb_model(&mdir.join("model.urdf")).unwrap();
    let names: Vec<String> = model.joint_names().map(str::to_string).collect();
    let n = names.len();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut states = Vec::new();
    for _ in 0..200 {
        let q: Vec<f64> = model.joints().iter().map(|j| rng.random_range(j.limits.lower..j.limits.upper)).collect();
        let qd: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let qdd: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
        states.push((q, qd, qdd));
    }
    let states_csv = dir.join("states.csv");
    write_states(&states_csv, &names, &states);
    let r = opensim(&[Path::new("states"), &mdir.join("model.osim"), &states_csv]);
    let coords: Vec<String> =
        r["coordinates"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    assert_eq!(coords, names, "OpenSim's coordinates are the model's joints, in order");
    let out = r["states"].as_array().unwrap();
    assert_eq!(out.len(), 200);
    assert_eq!(out[0]["markers"].as_object().unwrap().len(), model.markers().len(), "every marker exported");
    let mut data = Data::new(&model);
    let (mut fk_max, mut m_max, mut id_max) = (0f64, 0f64, 0f64);
    for ((q, qd, qdd), o) in states.iter().zip(out) {
        forward_kinematics(&model, &mut data, q).unwrap();
        propel::dynamics::kinematics::update_marker_positions(&model, &mut data).unwrap();
        for (k, m) in model.markers().iter().enumerate() {
            let theirs = Vector3::from_vec(nums(&o["markers"][&m.name]));
            fk_max = fk_max.max((data.marker_world[k] - theirs).amax());
        }
        let mm = crba(&model, &mut data, q).unwrap().clone();
        let scale = mm.amax();
        for a in 0..n {
            let row = nums(&o["mass"][a]);
            for b in 0..n {
                m_max = m_max.max((mm[(a, b)] - row[b]).abs() / scale);
            }
        }
        let tau = rnea(&model, &mut data, q, qd, qdd, &[]).unwrap().to_vec();
        let theirs = nums(&o["tau"]);
        let scale = tau.iter().fold(1f64, |m, t| m.max(t.abs()));
        for (a, b) in tau.iter().zip(&theirs) {
            id_max = id_max.max((a - b).abs() / scale);
        }
    }
    eprintln!(
        "propel vs OpenSim at 200 states: markers {fk_max:.2e} m, M(q) {m_max:.2e} relative, ID {id_max:.2e} relative"
    );
    assert!(fk_max <= 1e-9, "marker positions differ by {fk_max:e} m");
    assert!(m_max <= 1e-9, "mass matrices differ by {m_max:e} (relative to the largest entry)");
    assert!(id_max <= 1e-9, "inverse dynamics differs by {id_max:e} (relative to max(1 N·m, |tau|max))");
}

/// A TRC (m) of the marker channels of `ts` (the model's world) at the frames `rows`, labelled
/// with the model's marker names through `map` (model marker → channel index); missing = NaN.
fn write_trc(path: &Path, ts: &TimeSeries, model: &Model, map: &[Option<usize>], rows: &[usize]) -> Vec<String> {
    let used: Vec<(String, usize)> =
        model.markers().iter().zip(map).filter_map(|(m, c)| c.map(|c| (m.name.clone(), c))).collect();
    let rate = ts.rate_hz;
    let mut s = String::new();
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{}", path.file_name().unwrap().to_string_lossy());
    s.push_str("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n");
    let _ = writeln!(s, "{rate}\t{rate}\t{}\t{}\tm\t{rate}\t1\t{}", rows.len(), used.len(), rows.len());
    s.push_str("Frame#\tTime");
    for (name, _) in &used {
        let _ = write!(s, "\t{name}\t\t");
    }
    s.push_str("\n\t");
    for k in 1..=used.len() {
        let _ = write!(s, "\tX{k}\tY{k}\tZ{k}");
    }
    s.push_str("\n\n");
    let times = ts.times();
    let points: Vec<&[[f64; 3]]> =
        used.iter().map(|(_, c)| ts.point(&ts.channels[*c].name).expect("marker channel")).collect();
    for (k, &i) in rows.iter().enumerate() {
        let _ = write!(s, "{}\t{:?}", k + 1, times[i]);
        for p in &points {
            let v = p[i];
            if v.iter().all(|x| x.is_finite()) {
                let _ = write!(s, "\t{:?}\t{:?}\t{:?}", v[0], v[1], v[2]);
            } else {
                s.push_str("\tNaN\tNaN\tNaN");
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).unwrap();
    used.into_iter().map(|(n, _)| n).collect()
}

/// Per joint: (name, RMS difference rad, frames) of propel's IK output against OpenSim's IK tool
/// on the markers the ik stage solved for `trial` of `subject` in project `dir`.
fn ik_against_opensim(dir: &Path, subject: &str, trial: &str) -> Vec<(String, f64, usize)> {
    let cfg = propel::config::Config::load(&dir.join("pipeline.toml")).unwrap();
    let sub = cfg.subjects.iter().find(|s| s.id == subject).unwrap();
    let t = sub.trials.iter().find(|t| t.name == trial).unwrap();
    let d = dir.join("derived").join(subject);
    let model = load_file(&d.join("model/model.urdf")).unwrap();
    // The markers exactly as the ik stage reads them (preprocess output; the thorax frame when
    // `[ik] frame = "thorax"`).
    let mut ts = propel::parquet_io::read_timeseries(&d.join(format!("preprocess/{trial}.parquet"))).unwrap();
    if cfg.ik.frame == propel::ik::IkFrame::Thorax {
        let names = [0, 1, 2, 3].map(|k| cfg.ik.thorax_markers[k].as_str());
        ts = propel::ik::thorax::to_thorax_frame(&ts, names).unwrap();
    }
    let map = propel::ik::trial::map_markers(&model, &ts, &cfg.marker_labels(t));
    let ours = propel::parquet_io::read_timeseries(&d.join(format!("ik/{trial}.parquet"))).unwrap();
    let joints: Vec<Vec<f64>> = model.joint_names().map(|j| scalar(&ours, &format!("q.{j}"))).collect();
    // The frames propel solved for both arms (OpenSim's assembler cannot take a frame without
    // markers, e.g. where the thorax landmarks are missing).
    let rows: Vec<usize> = (0..ours.len).filter(|&i| joints.iter().all(|q| q[i].is_finite())).collect();
    assert!(rows.len() * 2 > ours.len, "propel solved only {} of {} frames", rows.len(), ours.len);
    let trc = d.join(format!("{trial}.ik_input.trc"));
    let used = write_trc(&trc, &ts, &model, &map, &rows);
    let mut weights = BTreeMap::new();
    for m in model.markers() {
        if used.contains(&m.name) {
            weights.insert(m.name.clone(), cfg.ik.marker_weights.get(&m.name).copied().unwrap_or(m.weight));
        }
    }
    let wfile = d.join("ik_weights.json");
    std::fs::write(&wfile, serde_json::to_string(&weights).unwrap()).unwrap();
    let r = opensim(&[Path::new("ik"), &d.join("model/model.osim"), &trc, &wfile, &d.join("opensim_ik.mot")]);
    let their_t = nums(&r["time"]);
    assert_eq!(their_t.len(), rows.len(), "OpenSim solved every frame given");
    // Both minimise the same weighted sum of squares: its value at each solution.
    let theirs: Vec<Vec<f64>> = model.joint_names().map(|j| nums(&r["q"][j])).collect();
    let wvec: Vec<f64> = model.markers().iter().map(|m| weights.get(&m.name).copied().unwrap_or(0.0)).collect();
    let pts: Vec<Option<&[[f64; 3]]>> = map.iter().map(|c| c.and_then(|c| ts.point(&ts.channels[c].name))).collect();
    // Frames whose OpenSim solution (unclamped, see the script) is inside every joint limit: there
    // no limit is active, and both solve the same unconstrained problem.
    let limits: Vec<(f64, f64)> = model.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect();
    let inside: Vec<bool> = (0..rows.len())
        .map(|k| theirs.iter().zip(&limits).all(|(q, (lo, hi))| q[k] >= lo - 1e-9 && q[k] <= hi + 1e-9))
        .collect();
    let n_inside = inside.iter().filter(|b| **b).count();
    eprintln!("{n_inside} of {} frames have OpenSim's solution inside every joint limit", rows.len());
    assert!(n_inside * 2 >= rows.len(), "limits active in most frames: {n_inside} of {}", rows.len());
    let mut data = Data::new(&model);
    let mut objective = |q: &[f64], i: usize| -> f64 {
        forward_kinematics(&model, &mut data, q).unwrap();
        propel::dynamics::kinematics::update_marker_positions(&model, &mut data).unwrap();
        let mut j = 0.0;
        for (k, p) in pts.iter().enumerate() {
            if let Some(p) = p {
                let m = Vector3::from(p[i]);
                if m.iter().all(|x| x.is_finite()) {
                    j += wvec[k] * (data.marker_world[k] - m).norm_squared();
                }
            }
        }
        j
    };
    let (mut j_ours, mut j_theirs, mut ours_lower) = (0.0, 0.0, 0);
    for (k, &i) in rows.iter().enumerate().filter(|(k, _)| inside[*k]) {
        let a: Vec<f64> = joints.iter().map(|q| q[i]).collect();
        let b: Vec<f64> = theirs.iter().map(|q| q[k]).collect();
        let (ja, jb) = (objective(&a, i), objective(&b, i));
        j_ours += ja;
        j_theirs += jb;
        if ja <= jb * (1.0 + 1e-9) {
            ours_lower += 1;
        }
    }
    eprintln!(
        "IK objective (weighted sum of squared marker distances, m²), mean per frame: propel {:.6e}, OpenSim {:.6e}; \
         propel's is the lower (or equal) in {ours_lower} of {} frames",
        j_ours / n_inside as f64,
        j_theirs / n_inside as f64,
        n_inside
    );
    model
        .joint_names()
        .zip(&joints)
        .map(|(j, a)| {
            let b = nums(&r["q"][j]);
            let (mut ss, mut k) = (0.0, 0);
            for ((x, y), _) in rows.iter().map(|&i| a[i]).zip(&b).zip(&inside).filter(|(_, ok)| **ok) {
                if x.is_finite() && y.is_finite() {
                    ss += (x - y).powi(2);
                    k += 1;
                }
            }
            (j.to_string(), (ss / k.max(1) as f64).sqrt(), k)
        })
        .collect()
}

fn report_ik(what: &str, rows: &[(String, f64, usize)]) {
    eprintln!("IK, propel vs OpenSim InverseKinematicsTool, {what}: joint | RMS difference (deg) | frames");
    for (j, rms, k) in rows {
        eprintln!("  {j} | {:.4} | {k}", rms.to_degrees());
    }
    for (j, rms, k) in rows {
        assert!(*k > 0, "{what}: no frame compared for {j}");
        assert!(rms.to_degrees() <= 0.5, "{what}: {j} differs by {:.3} deg RMS", rms.to_degrees());
    }
}

/// OpenSim's IK tool and propel's ik stage on the sample's markers.
#[test]
fn opensim_ik_tool_agrees_with_the_ik_stage_on_the_sample() {
    let dir = sample_through("osim-ik", "ik");
    let rows = ik_against_opensim(&dir, "S01", "propulsion");
    report_ik("sample S01 propulsion", &rows);
}

/// The same on a real recording with a moving trunk (fei-nta day 1, thorax frame, functional
/// calibration).
#[test]
fn opensim_ik_tool_agrees_with_the_ik_stage_on_fei_nta() {
    let Some(dir) = crate::examples::example_project("fei-nta", "fei-nta-propulsion") else { return };
    let out = pipeline(&dir, &["run", "--subject", "fei_day1", "--stage", "ik", "--quiet"]);
    assert!(out.status.success(), "{}", text(&out));
    let rows = ik_against_opensim(&dir, "fei_day1", "propulsion1");
    report_ik("fei-nta day 1 propulsion1", &rows);
}

/// Per joint: (name, RMS difference N·m, torque range N·m, frames) of `ours` (`tau.<joint>` at the
/// times `t_ours`) against OpenSim's `<joint>_moment` columns at times `t_theirs`.
fn torque_rms(model: &Model, ours: &TimeSeries, r: &Value) -> Vec<(String, f64, f64, usize)> {
    let times = ours.times();
    let their_t = nums(&r["time"]);
    // OpenSim's rows are a contiguous run of ours: find the first.
    let first = times.iter().position(|t| (t - their_t[0]).abs() < 1e-6).expect("OpenSim's first time is one of ours");
    model
        .joint_names()
        .map(|j| {
            let a = scalar(ours, &format!("tau.{j}"));
            let b = nums(&r["tau"][format!("{j}_moment").as_str()]);
            let (mut ss, mut k, mut lo, mut hi) = (0.0, 0, f64::INFINITY, f64::NEG_INFINITY);
            for (i, y) in b.iter().enumerate() {
                let x = a[first + i];
                if x.is_finite() && y.is_finite() {
                    ss += (x - y).powi(2);
                    k += 1;
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            (j.to_string(), (ss / k.max(1) as f64).sqrt(), hi - lo, k)
        })
        .collect()
}

fn report_id(what: &str, rows: &[(String, f64, f64, usize)], bound: f64) {
    eprintln!("{what}: joint | RMS difference (N·m) | torque range (N·m) | % of range | frames");
    for (j, rms, range, k) in rows {
        eprintln!("  {j} | {rms:.4} | {range:.2} | {:.3} | {k}", 100.0 * rms / range);
    }
    for (j, rms, range, k) in rows {
        assert!(*k > 100, "{what}: only {k} frames compared for {j}");
        assert!(*rms <= bound * range, "{what}: {j} differs by {rms:.4} N·m RMS, range {range:.3} N·m");
    }
}

/// OpenSim's InverseDynamicsTool on the id stage's kinematics and external loads files (no
/// filter: the file holds the filtered angles the torques belong to) against the id stage's
/// torques.
#[test]
fn opensim_id_tool_agrees_with_the_id_stage_on_the_sample() {
    let dir = sample_through("osim-id", "id");
    let d = dir.join("derived/S01");
    let model = load_isb_model(&d.join("model/model.urdf")).unwrap();
    let r = opensim(&[
        Path::new("id"),
        &d.join("model/model.osim"),
        &d.join("id/propulsion.kinematics.mot"),
        &d.join("id/propulsion.external_loads.xml"),
        &d.join("opensim_id.sto"),
    ]);
    let ours = propel::parquet_io::read_timeseries(&d.join("id/propulsion.parquet")).unwrap();
    let rows = torque_rms(&model, &ours, &r);
    report_id("ID, propel vs OpenSim InverseDynamicsTool, sample S01 propulsion", &rows, 0.01);
}

/// OpenSim's InverseDynamicsTool on a sample subject's truth angles with its truth hand loads
/// (−F on each hand at its grip point, couple −M), on the generating model: per model joint, the
/// torques (N·m) on the truth's time base.
fn opensim_truth_torques(dir: &Path, subject: &str, model: &Model, truth: &TimeSeries) -> Vec<Vec<f64>> {
    use propel::report::export::{angles_mot, external_loads};
    use propel::series::{Channel, ChannelKind};
    let w = dir.join("truth-opensim").join(subject);
    std::fs::create_dir_all(&w).unwrap();
    let osim = w.join("generating.osim");
    std::fs::write(&osim, propel::model::osim::to_osim(model, "the sample's generating model")).unwrap();
    let mut loads = TimeSeries::new("truth loads", truth.rate_hz, truth.start_s, truth.len);
    for side in ["r", "l"] {
        let f = truth.point(&format!("grip_force_{side}")).unwrap().to_vec();
        loads.push(Channel::point(format!("hand_force_{side}"), ChannelKind::Force, "N", "N", f));
        let m = truth.point(&format!("grip_moment_{side}")).unwrap().to_vec();
        loads.push(Channel::point(format!("hand_moment_{side}"), ChannelKind::Moment, "N·m", "N·m", m));
    }
    let files = external_loads("truth loads", &loads, model, "truth_loads.mot", 0..truth.len).unwrap();
    std::fs::write(w.join("truth_loads.mot"), files.mot).unwrap();
    std::fs::write(w.join("truth_loads.xml"), files.xml).unwrap();
    std::fs::write(w.join("truth_kinematics.mot"), angles_mot("truth angles", truth).unwrap()).unwrap();
    let r = opensim(&[
        Path::new("id"),
        &osim,
        &w.join("truth_kinematics.mot"),
        &w.join("truth_loads.xml"),
        &w.join("truth_id.sto"),
    ]);
    assert_eq!(nums(&r["time"]).len(), truth.len);
    model.joint_names().map(|j| nums(&r["tau"][format!("{j}_moment").as_str()])).collect()
}

/// The generating model of a sample subject, from its pipeline.toml entry.
fn generating_model(s: &propel::config::Subject) -> Model {
    let sub = propel::synth::SynthSubject {
        id: s.id.clone(),
        age_y: s.age_y.unwrap_or(23.0),
        height_m: s.height_m,
        mass_kg: s.mass_kg,
        handle_distance_m: s.handle_distance_m,
    };
    propel::synth::generating_model(&sub).unwrap()
}

/// The sample's truth by a second implementation: OpenSim on the generating model's .osim
/// recomputes the markers from the truth angles (forward kinematics) and the torques from the
/// truth angles and hand forces (its InverseDynamicsTool); both agree with what synth wrote, and
/// the pipeline's IK and ID are then measured against that truth.
#[test]
fn opensim_recomputes_the_sample_truth_and_measures_the_pipeline_against_it() {
    let dir = sample_through("osim-truth", "id");
    let cfg = propel::config::Config::load(&dir.join("pipeline.toml")).unwrap();
    let model = generating_model(&cfg.subjects[0]);
    let w = dir.join("truth-opensim");
    std::fs::create_dir_all(&w).unwrap();
    let osim = w.join("generating.osim");
    std::fs::write(&osim, propel::model::osim::to_osim(&model, "the sample's generating model")).unwrap();
    let truth = propel::parquet_io::read_timeseries(&dir.join("raw/S01/propulsion.truth.parquet")).unwrap();
    let names: Vec<String> = model.joint_names().map(str::to_string).collect();
    let tq: Vec<Vec<f64>> = names.iter().map(|j| scalar(&truth, &format!("q.{j}"))).collect();
    let ttau: Vec<Vec<f64>> = names.iter().map(|j| scalar(&truth, &format!("tau.{j}"))).collect();

    // 1. Markers: OpenSim's forward kinematics of the truth angles against the recorded markers
    // (ingest output: m, ISB), every 10th frame. The recording has 0.5 mm noise on every marker and
    // 2-4 mm soft-tissue wobble on the cluster markers (UA*, FA*).
    let rec = propel::parquet_io::read_timeseries(&dir.join("derived/S01/ingest/propulsion.markers.parquet")).unwrap();
    assert_eq!(rec.len, truth.len, "truth and markers share the marker clock");
    let frames: Vec<usize> = (0..truth.len).step_by(10).collect();
    let zeros = vec![0.0; names.len()];
    let still: Vec<State> =
        frames.iter().map(|&i| (tq.iter().map(|q| q[i]).collect(), zeros.clone(), zeros.clone())).collect();
    let states_csv = w.join("truth_states.csv");
    write_states(&states_csv, &names, &still);
    let r = opensim(&[Path::new("states"), &osim, &states_csv]);
    let out = r["states"].as_array().unwrap();
    eprintln!("sample markers vs OpenSim FK of the truth angles: marker | RMS distance (mm) | frames");
    let mut worst_plain = 0f64;
    for m in model.markers() {
        let Some(p) = rec.point(&m.name).or_else(|| {
            rec.channels
                .iter()
                .find(|c| propel::series::marker_label(&c.name) == m.name)
                .and_then(|c| rec.point(&c.name))
        }) else {
            panic!("marker {} not recorded", m.name)
        };
        let (mut ss, mut k) = (0.0, 0);
        for (o, &i) in out.iter().zip(&frames) {
            let v = Vector3::from(p[i]);
            if v.iter().all(|x| x.is_finite()) {
                ss += (Vector3::from_vec(nums(&o["markers"][&m.name])) - v).norm_squared();
                k += 1;
            }
        }
        let rms = (ss / k.max(1) as f64).sqrt();
        eprintln!("  {} | {:.3} | {k}", m.name, 1e3 * rms);
        assert!(k > frames.len() / 2, "{}: only {k} frames", m.name);
        let cluster = m.name.contains("UA") || m.name.contains("FA");
        assert!(rms <= if cluster { 5e-3 } else { 1.2e-3 }, "{}: {:.2} mm RMS from OpenSim's FK", m.name, 1e3 * rms);
        if !cluster {
            worst_plain = worst_plain.max(rms);
        }
    }
    eprintln!("worst RMS of the markers without soft-tissue wobble: {:.3} mm", 1e3 * worst_plain);

    // 2. Torques: OpenSim's InverseDynamicsTool on the truth angles with the truth hand loads
    // (−F on each hand at its grip point, couple −M) against synth's truth torques.
    let os_tau = opensim_truth_torques(&dir, &cfg.subjects[0].id, &model, &truth);
    // The first and last 0.1 s are left out: the splines' end conditions.
    let edge = (0.1 * truth.rate_hz) as usize;
    let rms_of = |a: &[f64], b: &[f64]| {
        let (mut ss, mut k, mut lo, mut hi) = (0.0, 0, f64::INFINITY, f64::NEG_INFINITY);
        for i in edge..a.len().saturating_sub(edge) {
            if a[i].is_finite() && b[i].is_finite() {
                ss += (a[i] - b[i]).powi(2);
                k += 1;
                lo = lo.min(b[i]);
                hi = hi.max(b[i]);
            }
        }
        ((ss / k.max(1) as f64).sqrt(), hi - lo, k)
    };
    let rows: Vec<(String, f64, f64, usize)> = names
        .iter()
        .enumerate()
        .map(|(j, n)| {
            let (rms, range, k) = rms_of(&ttau[j], &os_tau[j]);
            (n.clone(), rms, range, k)
        })
        .collect();
    report_id("synth's truth torques vs OpenSim ID of the truth motion and loads", &rows, 0.01);

    // 3. The pipeline against that truth: IK angles vs the truth angles, ID torques vs OpenSim's.
    let ik = propel::parquet_io::read_timeseries(&dir.join("derived/S01/ik/propulsion.parquet")).unwrap();
    let id = propel::parquet_io::read_timeseries(&dir.join("derived/S01/id/propulsion.parquet")).unwrap();
    assert_eq!((ik.len, id.len), (truth.len, truth.len));
    eprintln!(
        "pipeline vs the truth: joint | IK RMS error (deg) | ID RMS error vs OpenSim (N·m) | torque range | % of range"
    );
    for (j, n) in names.iter().enumerate() {
        let (e_ik, _, _) = rms_of(&scalar(&ik, &format!("q.{n}")), &tq[j]);
        let (e_id, range, _) = rms_of(&scalar(&id, &format!("tau.{n}")), &os_tau[j]);
        eprintln!("  {n} | {:.3} | {e_id:.3} | {range:.2} | {:.1}", e_ik.to_degrees(), 100.0 * e_id / range);
        assert!(e_ik.to_degrees() <= 1.0, "{n}: IK {:.2} deg RMS from the truth", e_ik.to_degrees());
        assert!(e_id <= 1.0, "{n}: ID {e_id:.2} N·m RMS from OpenSim's truth torques");
    }
}

/// The envelopes stage and the group Table 1 end to end on the sample (every stage from the raw
/// files), against envelopes of torques computed independently: OpenSim's inverse dynamics of each
/// subject's truth motion and loads, over the cycles the cycles stage found.
#[test]
fn envelopes_stage_and_group_table1_match_opensim_truth_torques() {
    use propel::tables::Table;
    let dir = sample_project("osim-envelopes");
    let out = pipeline(&dir, &["run", "--stage", "envelopes", "--stage", "group", "--quiet"]);
    assert!(out.status.success(), "{}", text(&out));
    let cfg = propel::config::Config::load(&dir.join("pipeline.toml")).unwrap();
    let mut want: Vec<(String, Table)> = Vec::new();
    let mut worst = (0f64, String::new());
    let (mut no_envelope, mut rows) = (0, 0);
    for s in &cfg.subjects {
        let d = dir.join("derived").join(&s.id);
        let env = Table::read_parquet(&d.join("envelopes/envelopes.parquet")).unwrap();
        let model = generating_model(s);
        let truth =
            propel::parquet_io::read_timeseries(&dir.join(format!("raw/{}/propulsion.truth.parquet", s.id))).unwrap();
        let os_tau = opensim_truth_torques(&dir, &s.id, &model, &truth);
        let names: Vec<String> = model.joint_names().map(str::to_string).collect();
        let (joint, t0, t1) =
            (env.texts("joint").unwrap(), env.floats("push_onset_s").unwrap(), env.floats("end_s").unwrap());
        let (lo, hi) = (env.floats("tau_min_nm").unwrap(), env.floats("tau_max_nm").unwrap());
        assert!(env.n_rows() >= 14 * 2, "{}: {} envelope rows", s.id, env.n_rows());
        rows += env.n_rows();
        let times = truth.times();
        // Per cycle row: the truth envelope over the same window.
        let mut per_joint: BTreeMap<String, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
        for r in 0..env.n_rows() {
            if !(lo[r].is_finite() && hi[r].is_finite()) {
                // A cycle with frames the IK flagged has no envelope for that arm (and is left
                // out of the summary): the same here.
                no_envelope += 1;
                continue;
            }
            let j = names.iter().position(|n| *n == joint[r]).unwrap();
            let (a, b) = times
                .iter()
                .zip(&os_tau[j])
                .filter(|(t, v)| **t >= t0[r] - 1e-9 && **t <= t1[r] + 1e-9 && v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, v)| (a.min(*v), b.max(*v)));
            for (got, exp) in [(lo[r], a), (hi[r], b)] {
                let e = (got - exp).abs();
                if e > worst.0 {
                    worst = (e, format!("{} cycle row {r} {}: {got:.3} vs {exp:.3} N·m", s.id, joint[r]));
                }
            }
            let e = per_joint.entry(joint[r].clone()).or_default();
            e.0.push(a);
            e.1.push(b);
        }
        // This subject's summary as the stage would write it, from the independent torques.
        let mut t = Table::new("truth summary");
        let js: Vec<String> = per_joint.keys().cloned().collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        t.add_text("joint", js.clone()).unwrap();
        t.add_float("mean_tau_min_nm", js.iter().map(|j| mean(&per_joint[j].0)).collect()).unwrap();
        t.add_float("mean_tau_max_nm", js.iter().map(|j| mean(&per_joint[j].1)).collect()).unwrap();
        want.push((s.id.clone(), t));
    }
    // The per-cycle extremes carry the ID's error at single frames (IK noise on the hand markers
    // through two derivatives): RMS 0.02-0.5 N·m by joint (the test above), peaks higher.
    eprintln!("worst per-cycle envelope difference (stage vs OpenSim truth): {:.3} N·m ({})", worst.0, worst.1);
    eprintln!("{no_envelope} of {rows} cycle-joint rows without an envelope (frames flagged by IK)");
    assert!(no_envelope * 10 <= rows, "{no_envelope} of {rows} cycle rows have no envelope");
    assert!(worst.0 <= 0.5, "per-cycle envelope off by {:.3} N·m: {}", worst.0, worst.1);
    // The group Table 1 the group stage built from the stage's files vs the same table from the
    // independent torques.
    let t1 = Table::read_parquet(&dir.join("derived/group/table1.parquet")).unwrap();
    let joints = t1.texts("joint").unwrap();
    assert_eq!(joints.len(), 14);
    let n_sub = t1.floats("n_subjects").unwrap();
    assert!(n_sub.iter().all(|n| *n == cfg.subjects.len() as f64), "{n_sub:?}");
    eprintln!("group Table 1: joint | stage min ~ max | from OpenSim truth min ~ max (N·m)");
    for (i, j) in joints.iter().enumerate() {
        let m = |c: &str| want.iter().map(|(_, t)| t.cell("joint", j, c)).sum::<f64>() / want.len() as f64;
        let (a, b) = (t1.floats("mean_tau_min_nm").unwrap()[i], t1.floats("mean_tau_max_nm").unwrap()[i]);
        let (ea, eb) = (m("mean_tau_min_nm"), m("mean_tau_max_nm"));
        eprintln!("  {j} | {a:.2} ~ {b:.2} | {ea:.2} ~ {eb:.2}");
        assert!((a - ea).abs() <= 0.25 && (b - eb).abs() <= 0.25, "{j}: {a:.3} ~ {b:.3} vs {ea:.3} ~ {eb:.3}");
    }
}
