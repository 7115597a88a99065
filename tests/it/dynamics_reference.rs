//! propel's rigid-body model and algorithms against the Pinocchio reference values in
//! ../shared/reference (or the folder named by PROPEL_REFERENCE_DIR): every
//! `<model>_dynamics.json` is run against its URDF. Tolerance, per vector or matrix x against
//! reference r, as the conventions files state: |x − r|_max ≤ 1e-9 · max(1, |r|_max).
//!
//! Also: M symmetric and positive definite, ABA ∘ RNEA = identity, the CSV front end
//! reproduces the reference, energy is conserved over 10 s of passive motion of arms14, the
//! shoulder singularity (cond(M) grows as shoulder_elv → 0, CRBA stays finite), and the
//! algorithms allocate nothing.

use nalgebra::{DMatrix, Vector3};
use propel::dynamics::{
    Data, aba, crba, forward_kinematics, frame_jacobian, frames_forward_kinematics, gravity_torques, kinetic_energy,
    marker_jacobians, mechanical_energy, nonlinear_effects, point_jacobian, potential_energy, rnea,
};
use propel::model::markers::MarkerSpec;
use propel::model::{Model, urdf};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const TOL: f64 = 1e-9;

fn reference_dir() -> PathBuf {
    match std::env::var_os("PROPEL_REFERENCE_DIR") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference"),
    }
}

fn reference_files() -> Vec<PathBuf> {
    let dir = reference_dir();
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.ends_with("_dynamics.json")))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no *_dynamics.json in {}", dir.display());
    v
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

/// A reference file with its model (gravity set, grip points as markers).
struct Reference {
    name: String,
    json: Value,
    model: Model,
    /// extra points: name -> (link frame, offset)
    points: BTreeMap<String, (usize, Vector3<f64>)>,
}

fn load(path: &Path) -> Reference {
    let json: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let stem = path.file_name().unwrap().to_str().unwrap().trim_end_matches("_dynamics.json").to_string();
    let urdf_name = json["urdf"].as_str().map(String::from).unwrap_or(format!("{stem}.urdf"));
    let mut model = urdf::load_file(&path.with_file_name(&urdf_name)).unwrap_or_else(|e| panic!("{e}"));
    let g = nums(&json["gravity_acceleration"]);
    model.set_gravity(Vector3::new(g[0], g[1], g[2]));
    let mut specs = Vec::new();
    let mut points = BTreeMap::new();
    for p in json["extra_points"].as_array().into_iter().flatten() {
        let (name, link) = (p["name"].as_str().unwrap(), p["link"].as_str().unwrap());
        let o = nums(&p["offset"]);
        specs.push(MarkerSpec::new(name, link, [o[0], o[1], o[2]]));
        points.insert(name.to_string(), (model.frame_index(link).unwrap(), Vector3::new(o[0], o[1], o[2])));
    }
    model.set_markers(&specs).unwrap();
    Reference { name: stem, json, model, points }
}

/// Largest errors seen per quantity: (relative to max(1, |r|_max), absolute).
#[derive(Default)]
struct Errors(BTreeMap<String, (f64, f64)>);

impl Errors {
    fn check(&mut self, model: &str, what: &str, state: usize, x: &[f64], r: &[f64]) {
        assert_eq!(x.len(), r.len(), "{model} {what}: length");
        let scale = r.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let abs = x.iter().zip(r).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            abs <= TOL * scale,
            "{model} state {state} {what}: |x - r|_max = {abs:e} > {TOL:e} * {scale:e}\n x = {x:?}\n r = {r:?}"
        );
        let e = self.0.entry(format!("{model} {what}")).or_default();
        e.0 = e.0.max(abs / scale);
        e.1 = e.1.max(abs);
    }
}

fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|r| (0..m.ncols()).map(move |c| m[(r, c)])).collect()
}

fn placement_vec(p: &propel::model::Placement) -> (Vec<f64>, Vec<f64>) {
    let r = (0..3).flat_map(|i| (0..3).map(move |j| p.rotation[(i, j)])).collect();
    (r, p.translation.iter().copied().collect())
}

#[test]
fn reference_values_match_pinocchio() {
    let mut errs = Errors::default();
    for path in reference_files() {
        let Reference { name, json, model, points } = load(&path);
        let n = model.nq();
        // model facts
        assert_eq!(json["n_dof"].as_u64(), Some(n as u64), "{name}");
        let names: Vec<&str> = json["joint_names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        assert_eq!(model.joint_names().collect::<Vec<_>>(), names, "{name}: joint order");
        let lo = nums(&json["q_lower"]);
        let hi = nums(&json["q_upper"]);
        for (i, j) in model.joints().iter().enumerate() {
            assert_eq!((j.limits.lower, j.limits.upper), (lo[i], hi[i]), "{name} {}", j.name);
        }
        let tm = json["total_mass_moving"].as_f64().unwrap();
        let ta = json["total_mass_all_links"].as_f64().unwrap();
        assert!((model.total_mass() - tm).abs() < 1e-12 * ta, "{name}: moving mass {}", model.total_mass());
        assert!((model.total_mass_all_links() - ta).abs() < 1e-12 * ta, "{name}: all-links mass");
        for f in json["link_frames"].as_array().unwrap() {
            assert!(model.frame_index(f.as_str().unwrap()).is_some(), "{name}: frame {f}");
        }
        let mut d = Data::new(&model);
        let mut j6 = DMatrix::zeros(6, n);
        let mut gmodel = model.clone();
        let mut gd = Data::new(&gmodel);
        for (s, st) in json["states"].as_array().unwrap().iter().enumerate() {
            let (q, qd, qdd, tau) = (nums(&st["q"]), nums(&st["qd"]), nums(&st["qdd"]), nums(&st["tau"]));
            // placements of every link and extra point
            frames_forward_kinematics(&model, &mut d, &q).unwrap();
            for (link, p) in st["placements"].as_object().unwrap() {
                let pl = match model.frame_index(link) {
                    Some(k) => d.o_mf[k],
                    None => {
                        let (k, off) = points[link];
                        let mut pl = d.o_mf[k];
                        pl.translation = d.o_mf[k].transform_point(&off);
                        pl
                    }
                };
                let (r, t) = placement_vec(&pl);
                errs.check(&name, "placement rotation", s, &r, &nums(&p["rotation"]));
                errs.check(&name, "placement translation", s, &t, &nums(&p["translation"]));
            }
            for (pname, p) in st["points"].as_object().into_iter().flatten() {
                let k = model.marker_index(pname).unwrap();
                errs.check(&name, "marker position", s, d.marker_world[k].as_slice(), &nums(p));
            }
            // Jacobians
            for (fname, jr) in st["jacobians"].as_object().unwrap() {
                match model.frame_index(fname) {
                    Some(k) => frame_jacobian(&model, &d, k, &mut j6).unwrap(),
                    None => {
                        let (k, off) = points[fname];
                        point_jacobian(&model, &d, k, &off, &mut j6).unwrap()
                    }
                }
                errs.check(&name, "jacobian", s, &row_major(&j6), &nums(jr));
            }
            // dynamics
            let t = rnea(&model, &mut d, &q, &qd, &qdd, &[]).unwrap().to_vec();
            errs.check(&name, "rnea", s, &t, &nums(&st["rnea"]));
            errs.check(&name, "nle", s, nonlinear_effects(&model, &mut d, &q, &qd).unwrap(), &nums(&st["nle"]));
            errs.check(&name, "gravity", s, gravity_torques(&model, &mut d, &q).unwrap(), &nums(&st["gravity"]));
            let mut gpa = vec![0.0; 3 * n];
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = 1.0;
                gmodel.set_gravity(e);
                let g = gravity_torques(&gmodel, &mut gd, &q).unwrap();
                for i in 0..n {
                    gpa[3 * i + k] = g[i];
                }
            }
            errs.check(&name, "gravity_per_unit_axis", s, &gpa, &nums(&st["gravity_per_unit_axis"]));
            let a = aba(&model, &mut d, &q, &qd, &tau, &[]).unwrap().to_vec();
            errs.check(&name, "aba", s, &a, &nums(&st["aba"]));
            let m = crba(&model, &mut d, &q).unwrap().clone();
            errs.check(&name, "crba", s, &row_major(&m), &nums(&st["crba"]));
            let ke = kinetic_energy(&model, &mut d, &q, &qd).unwrap();
            errs.check(&name, "kinetic_energy", s, &[ke], &[st["kinetic_energy"].as_f64().unwrap()]);
            // M symmetric (exactly: both triangles are written from one value) and positive
            // definite; the random states keep shoulder_elv > 0 (the closest is 0.0049 rad)
            assert_eq!(m, m.transpose(), "{name} state {s}: M symmetric");
            assert!(m.clone().cholesky().is_some(), "{name} state {s}: M positive definite");
            // ABA ∘ RNEA = identity
            let back = aba(&model, &mut d, &q, &qd, &t, &[]).unwrap().to_vec();
            errs.check(&name, "aba(rnea) - qdd", s, &back, &qdd);
        }
    }
    eprintln!("largest error per quantity (relative to max(1, |r|_max); absolute):");
    for (k, (rel, abs)) in &errs.0 {
        eprintln!("  {k:<40} {rel:9.2e} {abs:9.2e}");
    }
}

#[test]
fn pipeline_dynamics_reproduces_every_reference_file() {
    // `pipeline dynamics` (the binary) on each reference URDF, with the reference's
    // gravity given in the CSV's metadata comment.
    for path in reference_files() {
        let Reference { json, model, .. } = load(&path);
        let n = model.nq();
        let g = nums(&json["gravity_acceleration"]);
        let stem = path.file_name().unwrap().to_string_lossy().replace("_dynamics.json", "");
        let dir = std::env::temp_dir().join(format!("propel-dynref-{stem}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let names: Vec<String> = model.joint_names().map(String::from).collect();
        // header: q by joint name, qd by index, qdd by qdd_<name>, tau by index
        let mut header = vec!["time".to_string()];
        header.extend(names.iter().cloned());
        header.extend((0..n).map(|i| format!("qd{i}")));
        header.extend(names.iter().map(|nm| format!("qdd_{nm}")));
        header.extend((0..n).map(|i| format!("tau{i}")));
        let mut csv = format!("# states of {}\n# gravity: {} {} {}\n", path.display(), g[0], g[1], g[2])
            + &header.join(",")
            + "\n";
        let states = json["states"].as_array().unwrap();
        for (s, st) in states.iter().enumerate() {
            let mut row = vec![format!("{}", s as f64 * 0.01)];
            for key in ["q", "qd", "qdd", "tau"] {
                row.extend(nums(&st[key]).iter().map(|v| format!("{v}")));
            }
            csv += &(row.join(",") + "\n");
        }
        let urdf_path = reference_dir().join(format!("{stem}.urdf"));
        let (head, cols, summary) = run_dynamics_csv(&urdf_path, &dir, "states", &csv);
        assert!(summary.contains(&format!("{} states", states.len())), "{summary}");
        assert_eq!(head.len(), 1 + 3 * n + n * n);
        let col = |name: &str| cols.get(name).unwrap_or_else(|| panic!("column {name}"));
        let mut errs = Errors::default();
        for (s, st) in states.iter().enumerate() {
            let pick = |p: &str| names.iter().map(|j| col(&format!("{p}.{j}"))[s]).collect::<Vec<f64>>();
            errs.check(&stem, "rnea", s, &pick("rnea"), &nums(&st["rnea"]));
            errs.check(&stem, "aba", s, &pick("aba"), &nums(&st["aba"]));
            errs.check(&stem, "gravity", s, &pick("gravity"), &nums(&st["gravity"]));
            let m: Vec<f64> = (0..n * n).map(|k| col(&format!("m.{}.{}", names[k / n], names[k % n]))[s]).collect();
            errs.check(&stem, "crba", s, &m, &nums(&st["crba"]));
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// Runs `pipeline dynamics` on a CSV text; the output's header, its columns as name -> values and
/// the command's summary (stdout).
fn run_dynamics_csv(
    urdf: &Path,
    dir: &Path,
    name: &str,
    csv: &str,
) -> (Vec<String>, BTreeMap<String, Vec<f64>>, String) {
    let (inp, out) = (dir.join(format!("{name}.csv")), dir.join(format!("{name}.out.csv")));
    std::fs::write(&inp, csv).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args(["dynamics", "--urdf"])
        .arg(urdf)
        .arg("--states")
        .arg(&inp)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let summary = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{summary}{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: BTreeMap<String, Vec<f64>> = head.iter().map(|h| (h.clone(), Vec::new())).collect();
    for line in lines {
        for (h, c) in head.iter().zip(line.split(',')) {
            cols.get_mut(h).unwrap().push(c.parse().unwrap());
        }
    }
    (head, cols, summary)
}

#[test]
fn pipeline_dynamics_names_its_outputs_by_joint_in_any_input_order() {
    // arms14 in propel's (URDF) joint order, and the same states with the columns in another
    // library's order (left arm first, each arm's joints reversed): every output column is
    // named by its joint and holds the same numbers in both runs, and the outputs follow the
    // input's order (a table in Pinocchio's order is answered in Pinocchio's order).
    let urdf_path = reference_dir().join("arms14.urdf");
    let model = arms14();
    let n = model.nq();
    let names: Vec<String> = model.joint_names().map(String::from).collect();
    let (right, left): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| names[i].starts_with("r_"));
    assert_eq!((right.len(), left.len()), (7, 7), "{names:?}");
    let perm: Vec<usize> = left.iter().rev().chain(right.iter().rev()).copied().collect();
    let states: Vec<[Vec<f64>; 4]> = (0..3)
        .map(|s| {
            let f = |k: usize, i: usize| (0.3 + 0.1 * s as f64) * ((k * n + i) as f64 * 0.7 + 0.2).sin();
            [0, 1, 2, 3].map(|k| (0..n).map(|i| f(k, i)).collect())
        })
        .collect();
    let csv = |order: &[usize]| {
        let mut header = vec!["time".to_string()];
        for p in ["q_", "qd_", "qdd_", "tau_"] {
            header.extend(order.iter().map(|&i| format!("{p}{}", names[i])));
        }
        let mut t = "# gravity: 0 0 -9.81\n".to_string() + &header.join(",") + "\n";
        for (s, st) in states.iter().enumerate() {
            let mut row = vec![format!("{}", s as f64 * 0.01)];
            for v in st {
                row.extend(order.iter().map(|&i| format!("{:?}", v[i])));
            }
            t += &(row.join(",") + "\n");
        }
        t
    };
    let dir = crate::util::scratch("dyn-names");
    let natural: Vec<usize> = (0..n).collect();
    let (head_a, a, _) = run_dynamics_csv(&urdf_path, &dir, "natural", &csv(&natural));
    let (head_b, b, _) = run_dynamics_csv(&urdf_path, &dir, "permuted", &csv(&perm));
    // Every quantity per joint, and M per pair of joints, by name.
    let mut want = vec!["time".to_string()];
    for q in ["rnea", "aba", "gravity"] {
        want.extend(perm.iter().map(|&i| format!("{q}.{}", names[i])));
    }
    for &r in &perm {
        want.extend(perm.iter().map(|&c| format!("m.{}.{}", names[r], names[c])));
    }
    assert_eq!(head_b, want, "the permuted run's columns follow its input order");
    assert_eq!(head_a.len(), head_b.len());
    assert_eq!(head_a[1], format!("rnea.{}", names[0]), "the natural run is in the model's order");
    assert_eq!(a, b, "same named columns, same numbers");
    // The named values are the library's for that joint.
    let mut d = Data::new(&model);
    for (s, [q, qd, qdd, tau]) in states.iter().enumerate() {
        let t = rnea(&model, &mut d, q, qd, qdd, &[]).unwrap().to_vec();
        let g = gravity_torques(&model, &mut d, q).unwrap().to_vec();
        let m = crba(&model, &mut d, q).unwrap().clone();
        let acc = aba(&model, &mut d, q, qd, tau, &[]).unwrap().to_vec();
        for (i, j) in names.iter().enumerate() {
            assert_eq!(b[&format!("rnea.{j}")][s], t[i], "rnea.{j}");
            assert_eq!(b[&format!("aba.{j}")][s], acc[i], "aba.{j}");
            assert_eq!(b[&format!("gravity.{j}")][s], g[i], "gravity.{j}");
            for (c, k) in names.iter().enumerate() {
                assert_eq!(b[&format!("m.{j}.{k}")][s], m[(i, c)], "m.{j}.{k}");
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn arms14() -> Model {
    urdf::load_file(&reference_dir().join("arms14.urdf")).unwrap()
}

#[test]
fn arms14_conserves_energy_over_10_s() {
    // Passive motion (tau = 0) from a posture with both arms raised and swinging round the
    // vertical (shoulder plane rates ±4 rad/s: the angular momentum about the vertical keeps
    // the arms away from the singular elv = 0, smallest |elv| 0.43), integrated with classical
    // RK4 at a fixed 0.5 ms step for 10 s (20 000 steps: drift 2e-9; 0.1 ms gives 5e-12 but
    // takes 40 s in the dev profile); the total energy T + V is compared with its start value
    // at every step, relative to max(|E0|, max T). The double pendulum's unit test uses 0.1 ms.
    let model = arms14();
    let n = model.nq();
    let mut d = Data::new(&model);
    let q0 = [0.8, 1.3, 0.3, 1.0, 0.2, 0.1, 0.05, 0.5, 1.2, -0.2, 0.6, -0.3, -0.1, 0.1];
    let qd0 = [4.0, 0.5, -0.5, 1.0, 0.3, -0.2, 0.2, -4.0, 0.8, 0.4, -0.6, 0.5, 0.3, -0.1];
    let (dt, steps) = (5e-4, 20_000usize);
    let zero = vec![0.0; n];
    let (mut q, mut qd) = (q0.to_vec(), qd0.to_vec());
    let e0 = mechanical_energy(&model, &mut d, &q, &qd).unwrap();
    let mut scale = e0.abs();
    let (mut worst, mut min_elv) = (0.0f64, f64::INFINITY);
    let (mut kq, mut kv) = ([[0.0; 14]; 4], [[0.0; 14]; 4]);
    let (mut qs, mut vs) = ([0.0; 14], [0.0; 14]);
    for _ in 0..steps {
        for s in 0..4 {
            let h = [0.0, 0.5, 0.5, 1.0][s] * dt;
            for r in 0..n {
                let (dq, dv) = if s > 0 { (kq[s - 1][r], kv[s - 1][r]) } else { (0.0, 0.0) };
                qs[r] = q[r] + h * dq;
                vs[r] = qd[r] + h * dv;
            }
            let a = aba(&model, &mut d, &qs, &vs, &zero, &[]).unwrap();
            kq[s] = vs;
            kv[s].copy_from_slice(a);
        }
        for r in 0..n {
            q[r] += dt / 6.0 * (kq[0][r] + 2.0 * kq[1][r] + 2.0 * kq[2][r] + kq[3][r]);
            qd[r] += dt / 6.0 * (kv[0][r] + 2.0 * kv[1][r] + 2.0 * kv[2][r] + kv[3][r]);
        }
        let t = kinetic_energy(&model, &mut d, &q, &qd).unwrap();
        scale = scale.max(t);
        let e = t + potential_energy(&model, &mut d, &q).unwrap();
        worst = worst.max((e - e0).abs());
        min_elv = min_elv.min(q[1].abs()).min(q[8].abs());
    }
    let drift = worst / scale;
    eprintln!(
        "arms14 10 s RK4 0.5 ms: relative energy drift {drift:.2e} (E0 = {e0:.6} J, smallest |elv| {min_elv:.3})"
    );
    assert!(drift < 1e-6, "relative energy drift {drift:e}");
}

#[test]
fn shoulder_singularity_at_zero_elevation() {
    // Z-X-Z shoulder (Y-X-Y in ISB): at shoulder_elv = 0 the plane and rotation axes coincide.
    let model = arms14();
    let n = model.nq();
    let mut d = Data::new(&model);
    let elv = [model.joint_index("r_shoulder_elv").unwrap(), model.joint_index("l_shoulder_elv").unwrap()];
    let base = [0.4, 0.0, 0.3, 1.0, 0.2, 0.1, 0.05, -0.3, 0.0, 0.2, 0.8, -0.4, 0.1, 0.0];
    let cond = |d: &mut Data, e: f64| {
        let mut q = base;
        q[elv[0]] = e;
        q[elv[1]] = e;
        let m = crba(&model, d, &q).unwrap().clone();
        assert!(m.iter().all(|v| v.is_finite()), "CRBA finite at elv = {e}");
        let sv = m.singular_values();
        sv.max() / sv.min()
    };
    // cond(M) grows like 1/elv² once the shoulder dominates: about 100x per decade
    let mut last = cond(&mut d, 0.1);
    for e in [0.01, 0.001, 1e-4, 1e-5] {
        let c = cond(&mut d, e);
        eprintln!("elv {e:e}: cond(M) {c:.3e} (x{:.1} per decade)", c / last);
        assert!(c > 50.0 * last && c < 200.0 * last, "cond(M) {c:e} at elv {e} after {last:e}");
        last = c;
    }
    // at elv = 0 exactly: the plane and rotation columns of M are equal, M is singular,
    // and the hand Jacobian's plane and rotation columns coincide
    let mut q = base;
    q[elv[0]] = 0.0;
    let m = crba(&model, &mut d, &q).unwrap().clone();
    assert!(m.iter().all(|v| v.is_finite()));
    let (p, r) = (model.joint_index("r_shoulder_elv_plane").unwrap(), model.joint_index("r_shoulder_rot").unwrap());
    for i in 0..n {
        if i != p && i != r {
            assert!((m[(i, p)] - m[(i, r)]).abs() < 1e-15, "row {i}");
        }
    }
    let sv = m.singular_values();
    assert!(sv.min() < 1e-14 * sv.max(), "M singular at elv = 0: {:e}", sv.min() / sv.max());
    forward_kinematics(&model, &mut d, &q).unwrap();
    let mut j = DMatrix::zeros(6, n);
    frame_jacobian(&model, &d, model.frame_index("r_hand").unwrap(), &mut j).unwrap();
    assert!((j.column(p) - j.column(r)).abs().max() < 1e-15);
    // RNEA needs no inverse: finite
    assert!(rnea(&model, &mut d, &q, &[0.5; 14], &[1.0; 14], &[]).unwrap().iter().all(|v| v.is_finite()));
}

#[test]
fn algorithms_do_not_allocate() {
    let mut model = arms14();
    model
        .set_markers(&[
            MarkerSpec::new("r_grip", "r_hand", [0.0, 0.02, -0.06]),
            MarkerSpec::new("l_h", "l_hand", [0.0; 3]),
        ])
        .unwrap();
    let n = model.nq();
    let mut d = Data::new(&model);
    let (q, qd, qdd) = ([0.3; 14], [0.2; 14], [0.1; 14]);
    let mut j6 = DMatrix::zeros(6, n);
    let mut jm = DMatrix::zeros(6, n);
    let w = propel::dynamics::ExternalWrench::at_frame(
        model.frame_index("r_hand").unwrap(),
        Vector3::new(1.0, 2.0, 3.0),
        Vector3::new(0.1, 0.0, 0.0),
    );
    let ((), peak) = crate::alloc_count::peak_during(|| {
        frames_forward_kinematics(&model, &mut d, &q).unwrap();
        frame_jacobian(&model, &d, 3, &mut j6).unwrap();
        marker_jacobians(&model, &d, &mut jm).unwrap();
        rnea(&model, &mut d, &q, &qd, &qdd, &[w]).unwrap();
        nonlinear_effects(&model, &mut d, &q, &qd).unwrap();
        gravity_torques(&model, &mut d, &q).unwrap();
        aba(&model, &mut d, &q, &qd, &qdd, &[w]).unwrap();
        crba(&model, &mut d, &q).unwrap();
        kinetic_energy(&model, &mut d, &q, &qd).unwrap();
        potential_energy(&model, &mut d, &q).unwrap();
    });
    assert_eq!(peak, 0, "the algorithms allocated {peak} bytes");
}
