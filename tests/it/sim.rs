//! Simulator and IK hot loops: no heap allocation per step or frame (counting allocator).

use nalgebra::Vector3;
use propel::anthro::arm_urdf::{self, ArmModelParams, MarkerOffsets};
use propel::sim::controller::{Controller, LeverSense, Phase, PhaseSwitch};
use propel::sim::plant::{Plant, PlantParams};
use propel::types::Sex;

/// The sample's seating (src/sim/chair.rs) and its two-arm model with the marker set.
fn setup() -> (propel::model::Model, PlantParams) {
    let mut p = ArmModelParams::new(Sex::Male, 1.710, 57.6);
    propel::sim::chair::seat_subject(&mut p);
    let mut model = propel::model::urdf::load_str(&arm_urdf::arms_urdf(&p).unwrap(), "sim.urdf").unwrap();
    let toml = arm_urdf::arms_markers_toml(&p, &MarkerOffsets::default()).unwrap();
    model.set_markers(&propel::model::markers::parse_markers(toml.as_bytes(), "m.toml").unwrap()).unwrap();
    model.set_gravity(Vector3::from(arm_urdf::GRAVITY));
    let params = PlantParams::for_subject(&p, 0.375);
    (model, params)
}

#[test]
fn plant_controller_and_ik_steps_do_not_allocate() {
    let (model, params) = setup();
    let mut plant = Plant::new(&model, params).unwrap();
    let mut g = vec![0.0; model.nq()];
    for sfx in ["_r", "_l"] {
        g[model.joint_index(&format!("shoulder_elv{sfx}")).unwrap()] = 10f64.to_radians();
        g[model.joint_index(&format!("elbow_flex{sfx}")).unwrap()] = 90f64.to_radians();
    }
    let front = plant.initial_state([0.35; 2], &g).unwrap().q;
    let back = plant.initial_state([-0.35; 2], &g).unwrap().q;
    let mut state = plant.initial_state([-0.28; 2], &g).unwrap();
    let n = model.nq();
    let cp = propel::sim::run::posture_controller(
        &front,
        &back,
        &vec![30.0; n],
        &vec![0.05; n],
        &vec![[-10.0, 10.0]; n],
        PhaseSwitch::default(),
        0.01,
    );
    let mut ctrl = Controller::new(&model, cp).unwrap();
    let mut tau = vec![0.0; n];
    let mut engaged = [false; 2];
    let mut run = |steps: usize| {
        for _ in 0..steps {
            let s = LeverSense { angle: state.lever_angle, engaged };
            tau.copy_from_slice(ctrl.step(&state.q, &state.qd, &s, 1e-3).unwrap());
            engaged = plant.step(&mut state, &tau).clutch_engaged;
        }
    };
    run(20);
    let ((), peak) = crate::alloc_count::peak_during(|| run(300));
    assert_eq!(peak, 0, "plant + controller steps allocated {peak} bytes");

    // The simulation loop itself (the one the fitness path runs), with an observer that
    // integrates the effort as the fitness observer does.
    struct Effort(propel::sim::metrics::EffortMeter);
    impl propel::sim::run::StepObserver for Effort {
        fn control(&mut self, _: usize, s: &propel::sim::plant::PlantState, tau: &[f64], _: Phase) {
            self.0.add(s.t, tau, &s.qd, s.distance);
        }
    }
    let mut obs = Effort(propel::sim::metrics::EffortMeter::new());
    let (r, peak) = crate::alloc_count::peak_during(|| {
        propel::sim::run::run_steps(&mut plant, &mut ctrl, &mut state, 300, &mut obs)
    });
    r.unwrap();
    assert_eq!(peak, 0, "the simulation loop allocated {peak} bytes");
    assert!(obs.0.duration_s > 0.29, "{:?}", obs.0);

    // IK: warm frames on the model's own marker positions.
    let mut solver = propel::ik::IkSolver::new(&model, propel::ik::IkOptions::default());
    let mut d = propel::dynamics::Data::new(&model);
    let frames: Vec<Vec<[f64; 3]>> = [&front, &back]
        .iter()
        .map(|q| {
            propel::dynamics::kinematics::frames_forward_kinematics(&model, &mut d, q).unwrap();
            d.marker_world.iter().map(|p| [p.x, p.y, p.z]).collect()
        })
        .collect();
    solver.solve_frame(&frames[0]).unwrap();
    let ((), peak) = crate::alloc_count::peak_during(|| {
        for k in 0..20 {
            solver.solve_frame(&frames[k % 2]).unwrap();
        }
    });
    assert_eq!(peak, 0, "IK frames allocated {peak} bytes");
}

#[test]
fn pipeline_simulate_runs_the_committed_hand_tuned_set_on_a_subject_model() {
    let d = crate::util::sample_project("simulate");
    let o = crate::util::pipeline(&d, &["run", "--stage", "model"]);
    assert!(o.status.success(), "{}", crate::util::text(&o));
    let params = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/examples/hand_tuned.toml");
    let o = crate::util::pipeline(&d, &["simulate", "--subject", "S01", "--params", params.to_str().unwrap()]);
    assert!(o.status.success(), "{}", crate::util::text(&o));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("derived/S01/simulate/hand_tuned.summary.json")).unwrap())
            .unwrap();
    assert!(s["pushes_started"].as_u64().unwrap() >= 3 && s["distance_m"].as_f64().unwrap() > 0.5, "{s}");
    assert!(s["max_grip_error_m"].as_f64().unwrap() < 0.03, "{s}");
    let ts = propel::parquet_io::read_timeseries(&d.join("derived/S01/simulate/hand_tuned.parquet")).unwrap();
    assert_eq!(ts.rate_hz, 100.0);
    assert_eq!(ts.len, 501);
    let propel::series::Samples::Scalar(w) = &ts.channel("wheel_rate").unwrap().samples else { panic!() };
    assert!(w.iter().all(|v| *v >= 0.0), "the wheel never rolls backwards");
    // A bad params file: exit 1, the file named.
    std::fs::write(d.join("bad.toml"), "[controller]\npreset = \"nope\"\n").unwrap();
    let o = crate::util::pipeline(&d, &["simulate", "--subject", "S01", "--params", "bad.toml"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(crate::util::text(&o).contains("unknown controller preset"), "{}", crate::util::text(&o));
}
