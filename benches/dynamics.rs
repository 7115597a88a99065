//! Criterion benchmarks of the rigid-body algorithms on the reference two-arm model
//! (../shared/reference/arms14.urdf, or PROPEL_BENCH_URDF): FK + marker Jacobians,
//! RNEA, ABA, CRBA, and one simulation step. `cargo bench --bench dynamics`. For side-by-side numbers with
//! Pinocchio and MuJoCo run scripts/bench_vs_anchors.sh (same session, same load).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use propel::dynamics::{Data, aba, crba, forward_kinematics, marker_jacobians, rnea, update_marker_positions};
use propel::model::markers::MarkerSpec;
use propel::model::urdf;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;
use std::path::PathBuf;

fn model() -> propel::model::Model {
    let path = std::env::var_os("PROPEL_BENCH_URDF")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/arms14.urdf"));
    let mut m = urdf::load_file(&path).expect("benchmark model");
    if m.markers().is_empty() {
        // Hand and grip frames stand in for markers on models without a sidecar.
        let specs: Vec<MarkerSpec> = m
            .frames()
            .iter()
            .filter(|f| f.parent.is_some() && (f.name.contains("hand") || f.name.contains("grip")))
            .map(|f| MarkerSpec::new(&f.name, &f.name, [0.01, -0.02, 0.03]))
            .collect();
        m.set_markers(&specs).expect("markers");
    }
    m
}

fn states(m: &propel::model::Model, k: usize) -> Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
    (0..k)
        .map(|_| {
            let q = m
                .joints()
                .iter()
                .map(|j| {
                    let (lo, hi) = (j.limits.lower.max(-3.0), j.limits.upper.min(3.0));
                    rng.random_range(lo.min(hi - 1e-3)..hi)
                })
                .collect();
            let qd = (0..m.nq()).map(|_| rng.random_range(-3.0..3.0)).collect();
            let qdd = (0..m.nq()).map(|_| rng.random_range(-10.0..10.0)).collect();
            (q, qd, qdd)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let m = model();
    let s = states(&m, 64);
    let mut d = Data::new(&m);
    let mut jm = DMatrix::zeros(3 * m.markers().len(), m.nq());
    let mut i = 0usize;
    let mut next = || {
        i = (i + 1) % s.len();
        i
    };
    c.bench_function("fk+marker_jacobians", |b| {
        b.iter(|| {
            let k = next();
            forward_kinematics(&m, &mut d, &s[k].0).unwrap();
            update_marker_positions(&m, &mut d).unwrap();
            marker_jacobians(&m, &d, &mut jm).unwrap();
            black_box(jm[(0, 0)])
        })
    });
    c.bench_function("rnea", |b| {
        b.iter(|| {
            let k = next();
            black_box(rnea(&m, &mut d, &s[k].0, &s[k].1, &s[k].2, &[]).unwrap()[0])
        })
    });
    c.bench_function("aba", |b| {
        b.iter(|| {
            let k = next();
            black_box(aba(&m, &mut d, &s[k].0, &s[k].1, &s[k].2, &[]).unwrap()[0])
        })
    });
    c.bench_function("crba", |b| {
        b.iter(|| {
            let k = next();
            black_box(crba(&m, &mut d, &s[k].0).unwrap()[(0, 0)])
        })
    });
}

/// One 1 ms simulation step: controller (14 Matsuoka oscillators, feedback (8) with g(q)) + plant
/// (ABA, spring grips, levers, clutch/ratchet), the hand-tuned set on the sample's seating.
fn sim_step(c: &mut Criterion) {
    use propel::sim::{controller, plant, run};
    let (model, params) = propel::sim::chair::sample_seating(1.710, 57.6, 0.375).expect("seating");
    let mut pl = plant::Plant::new(&model, params).expect("plant");
    let (cp, start) = run::hand_tuned(&mut pl, &model).expect("controller");
    let mut ctrl = controller::Controller::new(&model, cp).expect("controller");
    let mut st = start.clone();
    let mut tau = vec![0.0; model.nq()];
    let mut engaged = [false; 2];
    let mut k = 0usize;
    c.bench_function("sim_step_arms14_lever", |b| {
        b.iter(|| {
            // Restart every 5 s of simulated time so the state stays in the propulsion regime.
            k += 1;
            if k.is_multiple_of(5000) {
                st = start.clone();
            }
            let s = controller::LeverSense { angle: st.lever_angle, engaged };
            tau.copy_from_slice(ctrl.step(&st.q, &st.qd, &s, 1e-3).expect("control"));
            engaged = pl.step(&mut st, &tau).clutch_engaged;
            black_box(st.distance)
        })
    });
}

criterion_group!(benches, bench, sim_step);
criterion_main!(benches);
