//! `pipeline bench dynamics`: ns per call of the rigid-body algorithms on a model, measured,
//! never asserted. Inputs are 256 random states (seeded ChaCha8: q uniform within the joint
//! limits (±π where unbounded), qd in ±3 rad/s, qdd in ±10 rad/s², tau in ±10 N·m), cycled;
//! each operation runs `iters` calls per repeat, 9 repeats, after a warm-up; the median and the
//! minimum of the repeats are reported in the performance anchors' line format
//! `RESULT|propel|<model>|<op>|<median>|<min>|ns|<how>` (see ../shared/anchors/README.md).
//!
//! Markers: the model's (from its sidecar file) or, if it has none, the origins of the links
//! whose names contain "hand" (else of the leaf links).

use crate::dynamics::{
    Data, aba, crba, forward_kinematics, frames_forward_kinematics, gravity_torques, kinetic_energy, marker_jacobians,
    nonlinear_effects, rnea, update_marker_positions,
};
use crate::model::{Model, markers::MarkerSpec, urdf};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

const STATES: usize = 256;
const REPEATS: usize = 9;

struct States {
    q: Vec<Vec<f64>>,
    qd: Vec<Vec<f64>>,
    qdd: Vec<Vec<f64>>,
    tau: Vec<Vec<f64>>,
}

fn random_states(model: &Model, seed: u64) -> States {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = model.nq();
    let mut s = States { q: Vec::new(), qd: Vec::new(), qdd: Vec::new(), tau: Vec::new() };
    for _ in 0..STATES {
        let q = model
            .joints()
            .iter()
            .map(|j| {
                let lo = if j.limits.lower.is_finite() { j.limits.lower } else { -std::f64::consts::PI };
                let hi = if j.limits.upper.is_finite() { j.limits.upper } else { std::f64::consts::PI };
                if hi > lo { rng.random_range(lo..hi) } else { lo }
            })
            .collect();
        s.q.push(q);
        s.qd.push((0..n).map(|_| rng.random_range(-3.0..3.0)).collect());
        s.qdd.push((0..n).map(|_| rng.random_range(-10.0..10.0)).collect());
        s.tau.push((0..n).map(|_| rng.random_range(-10.0..10.0)).collect());
    }
    s
}

/// Times `f(i)` over `iters` calls, REPEATS times; (median, min) ns per call.
fn time(iters: usize, mut f: impl FnMut(usize)) -> (f64, f64) {
    for i in 0..(iters / 10).max(1) {
        f(i % STATES);
    }
    let mut t: Vec<f64> = (0..REPEATS)
        .map(|_| {
            let t0 = Instant::now();
            for i in 0..iters {
                f(i % STATES);
            }
            t0.elapsed().as_secs_f64() * 1e9 / iters.max(1) as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0])
}

/// Benchmarks the dynamics of the URDF at `urdf_path` with `iters` calls per repeat; returns the
/// report (one `RESULT|...` line per operation, after a `#` header line).
pub fn bench_dynamics(urdf_path: &Path, iters: usize) -> Result<String, super::BenchError> {
    let mut model = urdf::load_file(urdf_path)?;
    if model.markers().is_empty() {
        let mut names: Vec<String> = model
            .frames()
            .iter()
            .filter(|f| f.name.contains("hand") && f.parent.is_some())
            .map(|f| f.name.clone())
            .collect();
        if names.is_empty() {
            let has_child: Vec<bool> =
                (0..model.nq()).map(|i| model.joints().iter().any(|j| j.parent == Some(i))).collect();
            names = model
                .joints()
                .iter()
                .enumerate()
                .filter(|(i, _)| !has_child[*i])
                .map(|(_, j)| j.link.clone())
                .collect();
        }
        let specs: Vec<MarkerSpec> = names.iter().map(|n| MarkerSpec::new(n, n, [0.0; 3])).collect();
        model.set_markers(&specs)?;
    }
    let label = urdf_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let n = model.nq();
    let s = random_states(&model, 0);
    let mut d = Data::new(&model);
    let mut jm = DMatrix::zeros(3 * model.markers().len(), n);
    let mut out = format!(
        "# propel dynamics bench: {label} ({n} joints, {} frames, {} markers), {iters} calls x {REPEATS} reps\n",
        model.frames().len(),
        model.markers().len()
    );
    let how = format!("{iters} calls x {REPEATS} reps, inputs cycled over {STATES} random states");
    let mut line = |op: &str, (med, min): (f64, f64)| {
        out.push_str(&format!("RESULT|propel|{label}|{op}|{med:.1}|{min:.1}|ns|{how}\n"));
    };
    let m = &model;
    // warm-up (clock frequency, caches), not reported
    let _ = time(iters, |i| {
        let _ = black_box(rnea(m, &mut d, &s.q[i], &s.qd[i], &s.qdd[i], &[]).map(|t| t[0]));
    });
    line(
        "rnea",
        time(iters, |i| {
            let _ = black_box(rnea(m, &mut d, &s.q[i], &s.qd[i], &s.qdd[i], &[]).map(|t| t[0]));
        }),
    );
    line(
        "nle",
        time(iters, |i| {
            let _ = black_box(nonlinear_effects(m, &mut d, &s.q[i], &s.qd[i]).map(|t| t[0]));
        }),
    );
    line(
        "gravity",
        time(iters, |i| {
            let _ = black_box(gravity_torques(m, &mut d, &s.q[i]).map(|t| t[0]));
        }),
    );
    line(
        "aba",
        time(iters, |i| {
            let _ = black_box(aba(m, &mut d, &s.q[i], &s.qd[i], &s.tau[i], &[]).map(|t| t[0]));
        }),
    );
    line(
        "crba",
        time(iters, |i| {
            let _ = black_box(crba(m, &mut d, &s.q[i]).map(|t| t[(0, 0)]));
        }),
    );
    line(
        "fk_q",
        time(iters, |i| {
            let _ = black_box(forward_kinematics(m, &mut d, &s.q[i]));
            black_box(d.o_mi[0].translation[0]);
        }),
    );
    line(
        "fk_q_frames",
        time(iters, |i| {
            let _ = black_box(frames_forward_kinematics(m, &mut d, &s.q[i]));
            black_box(d.o_mf[0].translation[0]);
        }),
    );
    line(
        "marker_pos_and_jac",
        time(iters, |i| {
            let _ = forward_kinematics(m, &mut d, &s.q[i]);
            let _ = update_marker_positions(m, &mut d);
            let _ = black_box(marker_jacobians(m, &d, &mut jm));
            black_box(jm[(0, 0)]);
        }),
    );
    line(
        "kinetic_energy",
        time(iters, |i| {
            let _ = black_box(kinetic_energy(m, &mut d, &s.q[i], &s.qd[i]));
        }),
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::test_models::double_pendulum;

    #[test]
    fn reports_every_operation() {
        let dir = std::env::temp_dir().join(format!("propel-dynbench-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("dp.urdf");
        std::fs::write(&p, double_pendulum(1.0, 0.5, 1.0, 0.5)).unwrap();
        let r = bench_dynamics(&p, 20).unwrap();
        for op in ["rnea", "nle", "gravity", "aba", "crba", "fk_q", "fk_q_frames", "marker_pos_and_jac"] {
            assert!(r.contains(&format!("|dp|{op}|")), "{op}: {r}");
        }
        // no "hand" link: the leaf link l2 is the marker
        assert!(r.contains("1 markers"), "{r}");
        let e = bench_dynamics(&dir.join("missing.urdf"), 1).unwrap_err().to_string();
        assert!(e.contains("missing.urdf"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
