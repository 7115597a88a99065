//! Tests of the plant ([`super`]): the sample's seating and two planar arms as fixtures, the
//! parameters and the start posture, then the physics (energy conservation, the locked clutch
//! against its analytic deceleration, the clutch and ratchet invariants under random torques).

use super::*;
use crate::model::urdf::load_str;

/// The sample's seating ([`crate::sim::chair::sample_seating`]): shoulder one straight arm
/// above the axle height, forearm + hand behind the pivot.
fn arm_setup() -> (Model, PlantParams) {
    crate::sim::chair::sample_seating(1.710, 57.6, 0.375).unwrap()
}

/// The synth's IK start: shoulder elevation 10°, elbow 90°.
fn q_guess(model: &Model) -> Vec<f64> {
    let mut q = vec![0.0; model.nq()];
    for sfx in ["_r", "_l"] {
        q[model.joint_index(&format!("shoulder_elv{sfx}")).unwrap()] = 10f64.to_radians();
        q[model.joint_index(&format!("elbow_flex{sfx}")).unwrap()] = 90f64.to_radians();
    }
    q
}

/// Two planar 2-link arms (shoulder and elbow about Z, links of 0.3 m along −Y at q = 0,
/// 2.0 and 1.5 kg) hanging in the levers' swing planes, with `grip_r` / `grip_l` at the
/// forearm tips: a model whose mass matrix is never singular. Joint limits ±3 rad.
fn planar_arms(z: f64) -> Model {
    planar_arms_with(z, 3.0)
}

/// [`planar_arms`] with the right elbow's upper limit at `elbow_r_upper` (rad).
fn planar_arms_with(z: f64, elbow_r_upper: f64) -> Model {
    planar_arms_at(z, elbow_r_upper, 0.0)
}

/// [`planar_arms_with`] with the shoulders `lift` m higher (0.90 + lift m above the origin).
fn planar_arms_at(z: f64, elbow_r_upper: f64, lift: f64) -> Model {
    let y = 0.90 + lift;
    let arm = |sfx: &str, z: f64| {
        let el_hi = if sfx == "_r" { elbow_r_upper } else { 3.0 };
        format!(
            r#"<joint name="sh{sfx}" type="revolute"><parent link="world"/><child link="ua{sfx}"/>
             <origin xyz="-0.30 {y} {z}"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
             <link name="ua{sfx}"><inertial><origin xyz="0 -0.15 0"/><mass value="2.0"/>
             <inertia ixx="0.015" iyy="0.002" izz="0.015" ixy="0" ixz="0" iyz="0"/></inertial></link>
             <joint name="el{sfx}" type="revolute"><parent link="ua{sfx}"/><child link="fa{sfx}"/>
             <origin xyz="0 -0.30 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="{el_hi}" effort="1" velocity="1"/></joint>
             <link name="fa{sfx}"><inertial><origin xyz="0 -0.13 0"/><mass value="1.5"/>
             <inertia ixx="0.011" iyy="0.0015" izz="0.011" ixy="0" ixz="0" iyz="0"/></inertial></link>
             <joint name="gj{sfx}" type="fixed"><parent link="fa{sfx}"/><child link="grip{sfx}"/><origin xyz="0 -0.30 0"/></joint>
             <link name="grip{sfx}"/>"#
        )
    };
    let text = format!(r#"<robot name="planar"><link name="world"/>{}{}</robot>"#, arm("_r", z), arm("_l", -z));
    let mut model = load_str(&text, "planar.urdf").unwrap();
    model.set_gravity(V3::from(crate::model::GRAVITY_ISB));
    model
}

#[test]
fn defaults_validate_and_reject_bad_values() {
    let p = PlantParams::default();
    p.validate().unwrap();
    assert!((p.pivot_m[0][2] - (0.5 * 0.23 * 1.710 + 0.02)).abs() < 1e-12);
    assert_eq!(p.pivot_m[1][2], -p.pivot_m[0][2]);
    for (f, v) in [("dt_s", 0.002), ("gear_ratio", 0.0), ("lever_inertia_kgm2", 0.01), ("slope_deg", f64::NAN)] {
        let mut b = p.clone();
        match f {
            "dt_s" => b.dt_s = v,
            "gear_ratio" => b.gear_ratio = v,
            "lever_inertia_kgm2" => b.lever_inertia_kgm2 = v,
            _ => b.slope_deg = v,
        }
        let e = b.validate().unwrap_err();
        assert_eq!(e.key, format!("plant.{f}"), "{e}");
    }
    // the controller interval: 0 or a multiple of dt, at most 0.1 s
    for (v, ok) in
        [(0.0, true), (0.001, true), (0.05, true), (0.1, true), (0.0015, false), (0.2, false), (-0.05, false)]
    {
        let b = PlantParams { control_dt_s: v, ..p.clone() };
        assert_eq!(b.validate().is_ok(), ok, "control_dt_s {v}");
    }
    assert_eq!(PlantParams { control_dt_s: 0.05, ..p.clone() }.control_every(), 50);
    assert_eq!(p.control_every(), 1);
    // the handle axis from TOML, and a state saved before the rotational grip still loads
    let t: toml::Table = toml::from_str("grip_handle_axis = \"lateral\"").unwrap();
    assert_eq!(p.clone().with_overrides(&[(&t, "test")]).unwrap().grip_handle_axis, HandleAxis::Lateral);
    let old = r#"{"t":0.0,"q":[0.1],"qd":[0.0],"lever_angle":[0.0,0.0],"lever_rate":[0.0,0.0],"wheel_angle":0.0,"wheel_rate":0.0,"distance":0.0}"#;
    let st: PlantState = serde_json::from_str(old).unwrap();
    assert_eq!(st.grip_axis_in_hand, [[0.0; 3]; 2]);
    let back: PlantParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
}

#[test]
fn initial_state_puts_grips_on_handles() {
    let (model, params) = arm_setup();
    let mut plant = Plant::new(&model, params).unwrap();
    let st = plant.initial_state([0.1, -0.2], &q_guess(&model)).unwrap();
    let mut d = Data::new(&model);
    dynamics::frames_forward_kinematics(&model, &mut d, &st.q).unwrap();
    for (s, name) in ["grip_r", "grip_l"].iter().enumerate() {
        let g = d.o_mf[model.frame_index(name).unwrap()].translation;
        let h = V3::from(plant.handle_point(s, st.lever_angle[s]));
        assert!((g - h).norm() < 1e-9, "{name}: {}", (g - h).norm());
    }
    // an unreachable handle is an error
    let mut far = plant.params().clone();
    far.lever_length_m = 1.9;
    let mut plant = Plant::new(&model, far).unwrap();
    assert!(matches!(plant.initial_state([0.0, 0.0], &q_guess(&model)), Err(SimError::Unreachable { .. })));
}

mod physics {
    use super::*;

    impl Plant<'_> {
        /// One step from a copy of `state` (the state is not changed): what the plant computed.
        fn clone_step(&mut self, state: &PlantState, tau: &[f64]) -> StepInfo {
            let mut s = state.clone();
            self.step(&mut s, tau)
        }
    }
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The free swing's plant: planar arms (see [`planar_arms`]) with the right elbow's upper limit
    /// at 1.5 rad (inside the 0.8-1.7 rad the elbow sweeps without it, so the limit spring
    /// works), clutch off, no rolling resistance, step `dt`, shoulders and lever pivots `lift` m
    /// higher than the sample's (the same motion; only the potential energy's zero moves);
    /// `damped`: the default grip, rotational grip and limit dampers, else none (springs only).
    fn free_swing_plant_at(dt: f64, damped: bool, lift: f64) -> (Model, PlantParams) {
        let (_, mut params) = arm_setup();
        let model = planar_arms_at(params.pivot_m[0][2], 1.5, lift);
        for p in &mut params.pivot_m {
            p[1] += lift;
        }
        params.clutch_enabled = false;
        if !damped {
            params.grip_damping_ns_per_m = 0.0;
            params.grip_rot_damping_nms_per_rad = 0.0;
            params.joint_limit_damping_nms_per_rad = 0.0;
        }
        params.rolling_coeff = 0.0;
        params.dt_s = dt;
        (model, params)
    }

    /// What a free swing measured.
    struct Swing {
        /// max |E − E0|, E0, max kinetic energy (J), max grip error (m), max rotational grip
        /// error (rad), max limit torque (N·m), E at every step (J).
        max_dev: f64,
        e0: f64,
        max_t: f64,
        max_err: f64,
        max_angle: f64,
        max_limit: f64,
        energy: Vec<f64>,
    }

    impl Swing {
        /// The energy error against the energy that moves: max |E − E0| over the peak kinetic
        /// energy (arms + levers). Independent of where the potential energy is zero, unlike
        /// max |E − E0| / |E0| (E0 holds m g h from an arbitrary datum).
        fn drift(&self) -> f64 {
            self.max_dev / self.max_t
        }
    }

    /// Runs the free swing for 5 s ([`free_swing_plant`]).
    fn free_swing(dt: f64, damped: bool) -> Swing {
        free_swing_at(dt, damped, 0.0)
    }

    /// [`free_swing`] `lift` m higher ([`free_swing_plant_at`]).
    fn free_swing_at(dt: f64, damped: bool, lift: f64) -> Swing {
        let (model, params) = free_swing_plant_at(dt, damped, lift);
        let mut plant = Plant::new(&model, params).unwrap();
        let mut st = plant.initial_state([0.5, -0.4], &[0.5, 1.0, 0.5, 1.0]).unwrap();
        let tau = vec![0.0; model.nq()];
        let e0 = plant.energy(&st);
        let steps = (5.0 / dt).round() as usize;
        let mut w =
            Swing { max_dev: 0.0, e0, max_t: 0.0, max_err: 0.0, max_angle: 0.0, max_limit: 0.0, energy: vec![] };
        let mut d = Data::new(&model);
        let il = plant.params().lever_inertia_kgm2;
        for _ in 0..steps {
            let info = plant.step(&mut st, &tau);
            w.max_err = w.max_err.max(info.grip_error[0]).max(info.grip_error[1]);
            w.max_angle = w.max_angle.max(info.grip_angle[0]).max(info.grip_angle[1]);
            w.max_limit = w.max_limit.max(info.limit_torque_max);
            assert!(!info.clutch_engaged[0] && !info.clutch_engaged[1] && info.clutch_torque == [0.0; 2]);
            assert_eq!((st.wheel_rate, st.wheel_angle), (0.0, 0.0)); // parked on the ratchet
            let e = plant.energy(&st);
            w.energy.push(e);
            w.max_dev = w.max_dev.max((e - e0).abs());
            let t_levers: f64 = st.lever_rate.iter().map(|w| 0.5 * il * w * w).sum();
            w.max_t = w.max_t.max(dynamics::kinetic_energy(&model, &mut d, &st.q, &st.qd).unwrap() + t_levers);
        }
        w
    }

    /// Free swing (clutch off), no joint torques, no damping: arms + levers + the grip's linear
    /// and rotational springs + the right elbow's limit spring conserve energy (the wheel stays
    /// parked on the ratchet); the rotational grip and the limit spring both work in the swing.
    /// Planar arms (see [`planar_arms`]): the 7-DOF arms fall through the shoulder singularity
    /// without torques.
    ///
    /// The error is measured against the energy that moves ([`Swing::drift`]: max |E − E0| over
    /// 5 s / peak kinetic energy, here 0.49 J), not against |E0|, which holds the potential energy
    /// from the world origin's datum (see the next test). Semi-implicit Euler is first order;
    /// measured: drift 2.15·10⁻² at dt 1 ms (the plant's default), 1.10·10⁻² at 0.5 ms,
    /// 2.14·10⁻³ at 0.1 ms (the limit spring's onset, a kink in the force, costs a factor 2.5
    /// against the smooth swing with the elbow limit out of reach). The bounds are those figures
    /// plus about 10 %.
    #[test]
    fn free_swing_conserves_energy() {
        let (s3, s5, s4) = (free_swing(1e-3, false), free_swing(5e-4, false), free_swing(1e-4, false));
        eprintln!(
            "energy: E0 {:.3} J, peak T {:.3} J; drift max |dE| / peak T: {:.3e} (dt 1 ms), {:.3e} (0.5 ms), \
             {:.3e} (0.1 ms); max |dE| / |E0| {:.3e} (1 ms); grip error {:.2e} / {:.2e} m, grip angle up to {:.3} \
             rad, limit torque up to {:.2} N·m",
            s3.e0,
            s3.max_t,
            s3.drift(),
            s5.drift(),
            s4.drift(),
            s3.max_dev / s3.e0.abs(),
            s3.max_err,
            s4.max_err,
            s3.max_angle,
            s3.max_limit
        );
        assert!(s3.max_t > 0.2, "the swing must move: peak kinetic energy {} J", s3.max_t);
        // both conservative additions are loaded in the swing
        assert!(s3.max_angle > 0.02, "rotational grip {} rad", s3.max_angle);
        assert!(s3.max_limit > 1.0, "limit torque {} N·m", s3.max_limit);
        assert!(s3.drift() < 2.4e-2, "drift at 1 ms: {:e}", s3.drift());
        assert!(s5.drift() < 1.2e-2, "drift at 0.5 ms: {:e}", s5.drift());
        assert!(s4.drift() < 2.4e-3, "drift at 0.1 ms: {:e}", s4.drift());
        // first order: half the step, about half the error; a tenth, about a tenth
        let (r2, r10) = (s3.drift() / s5.drift(), s3.drift() / s4.drift());
        assert!((1.6..2.5).contains(&r2) && (7.0..13.0).contains(&r10), "{r2} {r10}");
    }

    /// The drift measure does not depend on where the potential energy is zero: the same swing
    /// with shoulders and pivots 9 m higher (E0 higher by m g · 9 m; the plant takes pivots
    /// within ±10 m), and lowered until E0 ≈ 0, has the same drift to 10⁻⁶, while the old measure
    /// max |E − E0| / |E0| follows 1 / |E0|: 15 times smaller 9 m up, and hundreds of times
    /// larger where the datum makes E0 vanish, for the same integrator error.
    #[test]
    fn energy_drift_does_not_depend_on_the_potential_zero() {
        let (low, high) = (free_swing_at(1e-3, false, 0.0), free_swing_at(1e-3, false, 9.0));
        // E0 is linear in the lift: the lift that makes it vanish
        let zero_lift = -low.e0 / ((high.e0 - low.e0) / 9.0);
        let zero = free_swing_at(1e-3, false, zero_lift);
        let old = |s: &Swing| s.max_dev / s.e0.abs();
        eprintln!(
            "datum: E0 {:.3} / {:.3} / {:.3e} J (0 m, 9 m up, {zero_lift:.3} m); drift {:.6e} / {:.6e} / {:.6e}; \
             old measure {:.3e} / {:.3e} / {:.3e}",
            low.e0,
            high.e0,
            zero.e0,
            low.drift(),
            high.drift(),
            zero.drift(),
            old(&low),
            old(&high),
            old(&zero)
        );
        assert!(high.e0 - low.e0 > 500.0, "the datum moved: {} vs {} J", low.e0, high.e0);
        assert!(zero.e0.abs() < 1e-3 * low.e0.abs(), "E0 {} J", zero.e0);
        for s in [&high, &zero] {
            assert!((s.max_t / low.max_t - 1.0).abs() < 1e-6, "the same motion: {} vs {}", s.max_t, low.max_t);
            assert!((s.drift() / low.drift() - 1.0).abs() < 1e-6, "{} vs {}", s.drift(), low.drift());
        }
        // what the old measure made of it
        assert!(old(&high) < old(&low) / 10.0 && old(&zero) > 100.0 * old(&low), "{} {}", old(&high), old(&zero));
    }

    /// The same swing with the grip, rotational-grip and joint-limit dampers on (defaults): the
    /// energy never rises (beyond the integrator's own wobble, bounded by the undamped swing's
    /// error at that step) and the dampers take a clear part of it.
    #[test]
    fn damped_swing_never_gains_energy() {
        let dt = 1e-4;
        let undamped = free_swing(dt, false);
        let s = free_swing(dt, true);
        let tol = undamped.max_dev;
        let mut low = s.energy[0];
        let mut worst_rise = 0.0f64;
        for e in &s.energy {
            worst_rise = worst_rise.max(e - low);
            low = low.min(*e);
        }
        let lost = s.energy[0] - s.energy[s.energy.len() - 1];
        eprintln!(
            "damped: worst rise {worst_rise:.3e} J (tolerance {tol:.3e} J), lost {lost:.3} J of peak T {:.3} J",
            s.max_t
        );
        assert!(worst_rise <= tol, "{worst_rise} > {tol}");
        assert!(lost > 0.05 * s.max_t, "{lost}");
    }

    /// The rotational grip, statically: the hand's handle axis turned by φ from the handle about
    /// an axis n normal to it gets the restoring moment k_r sin φ about −n (≈ k_r φ), with no
    /// component along the handle; turned about the handle's own axis it gets none; the lever
    /// gets the moment's reaction about its pivot. On the 7-DOF arm at rest (so no damping).
    #[test]
    fn rotational_grip_moment_is_k_phi_normal_to_the_handle() {
        let (model, params) = arm_setup();
        let kr = params.grip_rot_stiffness_nm_per_rad;
        assert!(kr > 0.0);
        for axis in [HandleAxis::Lever, HandleAxis::Lateral] {
            let mut plant = Plant::new(&model, PlantParams { grip_handle_axis: axis, ..params.clone() }).unwrap();
            let st0 = plant.initial_state([0.2, -0.1], &q_guess(&model)).unwrap();
            let tau = vec![0.0; model.nq()];
            // in the start posture the hand holds the handle: no moment
            let info = plant.clone_step(&st0, &tau);
            for s in 0..2 {
                assert!(info.grip_angle[s] < 1e-9 && V3::from(info.grip_moment[s]).norm() < 1e-6 * kr, "{info:?}");
            }
            let mut d = Data::new(&model);
            dynamics::frames_forward_kinematics(&model, &mut d, &st0.q).unwrap();
            let phi = 0.01;
            for s in 0..2 {
                let a_l = match axis {
                    HandleAxis::Lever => lever_axes(st0.lever_angle[s]).0,
                    HandleAxis::Lateral => V3::z(),
                };
                let r_g = d.o_mf[model.frame_index(["grip_r", "grip_l"][s]).unwrap()].rotation;
                // two normals and the handle axis itself
                let n1 = a_l.cross(&V3::new(0.3, -0.2, 0.9)).normalize();
                let n2 = a_l.cross(&n1);
                for (n, normal) in [(n1, true), (n2, true), (a_l, false)] {
                    let rot = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(n), phi);
                    let mut st = st0.clone();
                    // the hand's handle axis as if the hand were turned by φ about n
                    let a = r_g.transpose() * (rot * a_l);
                    st.grip_axis_in_hand[s] = [a.x, a.y, a.z];
                    let info = plant.clone_step(&st, &tau);
                    let m = V3::from(info.grip_moment[s]);
                    if normal {
                        let expect = -n * (kr * phi.sin());
                        assert!((m - expect).norm() < 1e-9 * kr, "{axis:?} side {s}: {m} vs {expect}");
                        assert!(m.dot(&a_l).abs() < 1e-12 * kr);
                        assert!((info.grip_angle[s] - phi).abs() < 1e-12, "{}", info.grip_angle[s]);
                        assert!((m.norm() - kr * phi).abs() < 1e-4 * kr * phi); // ≈ k_r φ
                    } else {
                        assert!(m.norm() < 1e-12 * kr, "about the handle axis: {m}");
                    }
                }
            }
        }
    }

    /// The joint-limit spring: a joint pushed past its upper limit by δ (at rest) gets −k δ; moving
    /// further out at q̇ it gets −k δ − c q̇; the arm's accelerations change by M⁻¹ e_j (−k δ)
    /// (mass matrix by CRBA); inside the limits nothing.
    #[test]
    fn joint_limit_spring_pushes_back_by_k_delta() {
        let (_, mut params) = arm_setup();
        let model = planar_arms_with(params.pivot_m[0][2], 1.5);
        params.clutch_enabled = false;
        let (k, c) = (params.joint_limit_stiffness_nm_per_rad, params.joint_limit_damping_nms_per_rad);
        assert!(k > 0.0 && c > 0.0);
        let mut plant = Plant::new(&model, params.clone()).unwrap();
        let mut free = Plant::new(&model, PlantParams { joint_limit_stiffness_nm_per_rad: 0.0, ..params }).unwrap();
        let st0 = plant.initial_state([0.3, -0.3], &[0.5, 1.0, 0.5, 1.0]).unwrap();
        let tau = vec![0.0; model.nq()];
        let delta = 0.03;
        let elbow = 1;
        let mut st = st0.clone();
        st.q[elbow] = 1.5 + delta;
        let info = plant.clone_step(&st, &tau);
        assert_eq!(info.limit_joint, Some(elbow));
        assert!((info.limit_torque_max - k * delta).abs() < 1e-9 * k * delta, "{info:?}");
        // the acceleration change against the same plant without limits: M⁻¹ e_j (−k δ)
        let (mut a, mut b) = (st.clone(), st.clone());
        plant.step(&mut a, &tau);
        free.step(&mut b, &tau);
        let mut d = Data::new(&model);
        let minv = dynamics::crba(&model, &mut d, &st.q).unwrap().clone().try_inverse().unwrap();
        for i in 0..model.nq() {
            let dqdd = (a.qd[i] - b.qd[i]) / plant.params().dt_s;
            let expect = minv[(i, elbow)] * (-k * delta);
            assert!((dqdd - expect).abs() < 1e-6 * (k * delta * minv[(elbow, elbow)]), "joint {i}: {dqdd} vs {expect}");
        }
        // moving outwards: spring and damper
        st.qd[elbow] = 0.7;
        let info = plant.clone_step(&st, &tau);
        assert!((info.limit_torque_max - (k * delta + c * 0.7)).abs() < 1e-9, "{info:?}");
        // the lower limit: pushed below by δ gets +k δ
        let (t, e) = joint_limit_torque(-3.0 - delta, 0.0, -3.0, 3.0, k, c);
        assert!((t - k * delta).abs() < 1e-9 && (e + delta).abs() < 1e-12);
        // inside: nothing, whatever the rate
        let info = plant.clone_step(&st0, &tau);
        assert_eq!((info.limit_torque_max, info.limit_joint), (0.0, None));
        assert_eq!(joint_limit_torque(1.0, 5.0, -3.0, 3.0, k, c), (0.0, 0.0));
    }

    /// The 7-DOF arms with conservative joint springs τ = −K (q − q0) (they keep the shoulders off
    /// the singularity; the springs' ½ K |q − q0|² joins the energy), clutch off, no damping:
    /// energy conserved with the real arm model's ABA, grip springs and levers. Drift against the
    /// peak kinetic energy (as [`free_swing_conserves_energy`]; |E0| = 50 J is mostly potential
    /// energy from the world origin's datum): measured 5.6·10⁻³ over 2 s at dt 0.1 ms (peak T
    /// 0.076 J); bound 6.3·10⁻³.
    #[test]
    fn arm_model_with_joint_springs_conserves_energy() {
        let (model, mut params) = arm_setup();
        params.clutch_enabled = false;
        params.grip_damping_ns_per_m = 0.0;
        params.grip_rot_damping_nms_per_rad = 0.0;
        params.joint_limit_damping_nms_per_rad = 0.0;
        params.dt_s = 1e-4;
        let dt = params.dt_s;
        let mut plant = Plant::new(&model, params).unwrap();
        let mut st = plant.initial_state([0.15, -0.1], &q_guess(&model)).unwrap();
        st.lever_rate = [1.0, -0.8];
        let q0 = st.q.clone();
        let kj = 20.0;
        let n = model.nq();
        let mut tau = vec![0.0; n];
        let total = |plant: &mut Plant, st: &PlantState| {
            plant.energy(st) + st.q.iter().zip(&q0).map(|(q, a)| 0.5 * kj * (q - a) * (q - a)).sum::<f64>()
        };
        let e0 = total(&mut plant, &st);
        let (mut max_dev, mut max_t) = (0.0f64, 0.0f64);
        let mut d = Data::new(&model);
        let il = plant.params().lever_inertia_kgm2;
        for _ in 0..(2.0 / dt).round() as usize {
            for i in 0..n {
                tau[i] = -kj * (st.q[i] - q0[i]);
            }
            plant.step(&mut st, &tau);
            max_dev = max_dev.max((total(&mut plant, &st) - e0).abs());
            let t_levers: f64 = st.lever_rate.iter().map(|w| 0.5 * il * w * w).sum();
            max_t = max_t.max(dynamics::kinetic_energy(&model, &mut d, &st.q, &st.qd).unwrap() + t_levers);
        }
        eprintln!(
            "7-DOF energy: E0 {e0:.3} J, peak T {max_t:.3} J, max |dE| {max_dev:.3e} J: drift {:.3e}",
            max_dev / max_t
        );
        assert!(max_t > 0.01, "{max_t}");
        assert!(max_dev / max_t < 6.3e-3, "{}", max_dev / max_t);
    }

    /// Clutches locked, arms detached (k = c = 0; planar arms hanging at rest), levers with their
    /// centre of mass on the pivot: the chair decelerates at
    /// a = −(F_s + F_rr) r² / (m r² + I_w + 2 I_L / G²), the levers' inertia reflected through G,
    /// each clutch carries τ_c = −I_L α_W / G, and the ratchet holds the chair when it stops.
    #[test]
    fn locked_clutch_decelerates_at_the_analytic_rate() {
        let (_, mut params) = arm_setup();
        let model = planar_arms(params.pivot_m[0][2]);
        params.grip_stiffness_n_per_m = 0.0;
        params.grip_damping_ns_per_m = 0.0;
        params.lever_com_m = 0.0;
        params.lever_inertia_kgm2 = 0.05;
        params.gear_ratio = 1.5;
        let p = params.clone();
        let mut plant = Plant::new(&model, params).unwrap();
        // by hand from the parameters
        let alpha = p.slope_deg.to_radians();
        let f_res = p.total_mass_kg * p.gravity_m_s2 * (alpha.sin() + p.rolling_coeff * alpha.cos());
        let r = p.wheel_radius_m;
        let m_tot =
            p.total_mass_kg * r * r + p.wheel_inertia_kgm2 + 2.0 * p.lever_inertia_kgm2 / (p.gear_ratio * p.gear_ratio);
        let acc = -f_res * r / m_tot; // rad/s²
        let w0 = 2.0;
        let mut st = PlantState {
            t: 0.0,
            q: vec![0.0; 4],
            qd: vec![0.0; 4],
            lever_angle: [0.0; 2],
            lever_rate: [w0 / p.gear_ratio; 2],
            wheel_angle: 0.0,
            wheel_rate: w0,
            distance: 0.0,
            grip_axis_in_hand: [[0.0; 3]; 2],
        };
        let tau = [0.0; 4];
        let t_stop = w0 / -acc;
        let n_stop = (t_stop / p.dt_s).floor() as usize;
        let mut worst_rate = 0.0f64;
        for k in 1..=n_stop + 500 {
            let info = plant.step(&mut st, &tau);
            if k <= n_stop {
                let expect = w0 + acc * k as f64 * p.dt_s;
                worst_rate = worst_rate.max((st.wheel_rate - expect).abs());
                assert_eq!(info.clutch_engaged, [true, true], "step {k}");
                for c in info.clutch_torque {
                    let expect_tau = -p.lever_inertia_kgm2 * acc / p.gear_ratio;
                    assert!((c - expect_tau).abs() < 1e-9 * expect_tau, "{c} vs {expect_tau}");
                }
            } else if k > n_stop + 1 {
                assert_eq!(st.wheel_rate, 0.0);
                assert!(info.ratchet_engaged && info.ratchet_torque > 0.0);
            }
            assert_eq!(st.q, vec![0.0; 4]); // the hanging arms do not move
        }
        // distance: ω0² r / (2|α|) (the step's first-order position error is ω0 r dt / 2)
        let d_expect = w0 * w0 * r / (2.0 * -acc);
        eprintln!(
            "deceleration {:.6} m/s², worst wheel-rate error {worst_rate:.2e} rad/s, distance {:.6} m vs {d_expect:.6} m",
            acc * r,
            st.distance
        );
        assert!(worst_rate < 1e-10, "{worst_rate}");
        assert!((st.distance - d_expect).abs() < w0 * r * p.dt_s, "{} vs {d_expect}", st.distance);
    }

    /// Random bounded joint torques on the 7-DOF arms (on top of gravity compensation and a weak
    /// posture hold, so the shoulders stay off their singularity): the clutch and ratchet
    /// invariants hold at every step, the grip error stays bounded, nothing is NaN.
    #[test]
    fn random_torques_keep_the_invariants() {
        let (model, params) = arm_setup();
        let (dt, g) = (params.dt_s, params.gear_ratio);
        // even runs on the paper's 6° slope, odd runs on level ground without rolling
        // resistance (there the chair rolls and the clutches engage and release while moving)
        let mut plants = [
            Plant::new(&model, params.clone()).unwrap(),
            Plant::new(&model, PlantParams { slope_deg: 0.0, rolling_coeff: 0.0, ..params }).unwrap(),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(20261214);
        let mut step_time = std::time::Duration::ZERO;
        let mut d = Data::new(&model);
        let n = model.nq();
        let (mut engaged_steps, mut free_steps, mut max_err, mut max_speed) = (0usize, 0usize, 0.0f64, 0.0f64);
        let tol = 1e-9;
        // per joint of an arm (shoulder plane, elevation, rotation, elbow, pro/sup, wrist flex, dev):
        // random torque amplitude (N·m, of the order of the paper's Table 1 ranges), posture-hold
        // stiffness (N·m/rad) and damping (N·m·s/rad); the forearm and wrist joints move little
        // inertia (~1e-3 kg·m²), and so does the difference of shoulder plane and rotation near
        // the gimbal lock (these arms hang at about 11° elevation), so their gains stay small
        // against the explicit step; the elevation torque stays well below what would push the
        // shoulder through elevation 0 (the singular mass matrix)
        const AMPLITUDE: [f64; 7] = [2.0, 3.0, 2.0, 8.0, 0.5, 0.5, 0.5];
        const STIFF: [f64; 7] = [5.0, 40.0, 5.0, 15.0, 1.0, 1.0, 1.0];
        const DAMP: [f64; 7] = [0.1, 2.0, 0.1, 1.0, 0.02, 0.02, 0.02];
        for run in 0..20 {
            let plant = &mut plants[run % 2];
            let a = [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)];
            let mut st = plant.initial_state(a, &q_guess(&model)).unwrap();
            let q0 = st.q.clone();
            let mut tau = vec![0.0; n];
            let mut rand_tau = vec![0.0; n];
            for k in 0..(2.0 / dt).round() as usize {
                if k % (0.05 / dt).round() as usize == 0 {
                    for (i, v) in rand_tau.iter_mut().enumerate() {
                        *v = AMPLITUDE[i % 7] * rng.random_range(-1.0..1.0);
                    }
                }
                let gq = dynamics::gravity_torques(&model, &mut d, &st.q).unwrap();
                for i in 0..n {
                    let j = i % 7;
                    tau[i] = gq[i] - STIFF[j] * (st.q[i] - q0[i]) - DAMP[j] * st.qd[i] + rand_tau[i];
                }
                let t0 = std::time::Instant::now();
                let info = plant.step(&mut st, &tau);
                step_time += t0.elapsed();
                let all = st.q.iter().chain(&st.qd).chain(&st.lever_angle).chain(&st.lever_rate);
                assert!(all.chain([&st.wheel_angle, &st.wheel_rate]).all(|v| v.is_finite()), "run {run} step {k}");
                assert!(st.wheel_rate >= -tol, "run {run} step {k}: wheel {}", st.wheel_rate);
                for s in 0..2 {
                    assert!(
                        g * st.lever_rate[s] <= st.wheel_rate + tol * (1.0 + st.wheel_rate),
                        "run {run} step {k}: {:?} {} {info:?}",
                        st.lever_rate,
                        st.wheel_rate
                    );
                    if info.clutch_engaged[s] {
                        assert!(info.clutch_torque[s] >= 0.0);
                        assert!(
                            (g * st.lever_rate[s] - st.wheel_rate).abs() < tol * (1.0 + st.wheel_rate),
                            "run {run} step {k}: {:?} {} {info:?}",
                            st.lever_rate,
                            st.wheel_rate
                        );
                        engaged_steps += 1;
                    } else {
                        assert_eq!(info.clutch_torque[s], 0.0);
                        free_steps += 1;
                    }
                    max_err = max_err.max(info.grip_error[s]);
                }
                max_speed = max_speed.max(st.wheel_rate);
            }
        }
        eprintln!(
            "random: {engaged_steps} engaged / {free_steps} free lever-steps, max grip error {max_err:.2e} m, \
             max wheel rate {max_speed:.3} rad/s, {:.1} µs per step",
            step_time.as_secs_f64() * 1e6 / (20.0 * 2.0 / dt)
        );
        assert!(engaged_steps > 1000 && free_steps > 1000, "{engaged_steps} {free_steps}");
        assert!(max_err < 0.01, "grip error {max_err} m");
    }
}
