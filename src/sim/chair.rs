//! The chair the simulator seats a subject in: the lever-propelled wheelchair of the paper's
//! simulator setting (6° slope) and of the shipped sample, whose generator ([`crate::synth`])
//! uses this chair too.
//!
//! Lab = ISB (X forward, Y up, Z right; origin on the floor). The two lever pivots sit on the
//! drive-wheel axle at ([`AXLE_HEIGHT_M`] up, x = 0) and beside the shoulders: the levers swing
//! in the planes z = ±(|shoulder centre z| + [`LEVER_LATERAL_M`]) ([`lever_pivots`]). A lever is
//! a uniform rod of [`LEVER_MASS_KG`] from its pivot to the handle ([`uniform_rod`]), as long as the subject's
//! axle-to-handle distance; each drives the wheel through a one-way clutch with the gear ratio
//! [`SAMPLE_GEAR_RATIO`] in the shipped sample. The wheel carries the subject and [`CHAIR_MASS_KG`] of chair up a
//! [`SLOPE_DEG`] slope against rolling resistance [`ROLLING_COEFF`].
//!
//! Seating ([`seat_subject`], the paper's procedure): the seat height puts the glenohumeral
//! centre one straight arm length (upper arm + forearm + hand to the grip point) above the axle
//! height, and the lever module is moved so that with the upper arm vertical and the elbow at
//! 90° the hand is at the vertical lever's handle: the shoulder is L_forearm + L_hand behind
//! the pivot.
//!
//! Plant parameters of a subject: [`PlantParams::for_subject`] (from the arm model's parameters),
//! [`plant_for_model`] (from a loaded model, by forward kinematics), [`sample_seating`] (model
//! and plant of a de Leva subject seated by [`seat_subject`]).

use super::SimError;
use super::plant::PlantParams;
use crate::anthro::arm_urdf::{self, ArmModelParams};
use crate::model::Model;

/// Height of the lever pivots and of the drive-wheel axle above the floor, m.
pub const AXLE_HEIGHT_M: f64 = 0.30;
/// Drive-wheel radius, m.
pub const WHEEL_RADIUS_M: f64 = 0.30;
/// The lever planes lie this far lateral of the shoulder centres, m.
pub const LEVER_LATERAL_M: f64 = 0.02;
/// Chair mass added to the user's, kg.
pub const CHAIR_MASS_KG: f64 = 15.0;
/// Rolling-resistance coefficient C_rr (dimensionless).
pub const ROLLING_COEFF: f64 = 0.01;
/// Slope the chair is propelled up, degrees (the paper's simulator setting).
pub const SLOPE_DEG: f64 = 6.0;
/// Gravity magnitude, m/s².
pub const G: f64 = 9.81;
/// Lever mass, kg (estimate; the e-arm B02 lever is not specified): a uniform rod
/// ([`uniform_rod`]).
pub const LEVER_MASS_KG: f64 = 1.0;
/// Rotational inertia of the drive wheels about the axle, kg·m² (estimate: two 1.4 kg rims as
/// hoops of radius 0.3 m).
pub const WHEEL_INERTIA_KGM2: f64 = 0.25;
/// Gear ratio G of the shipped sample's chair (wheel rate = G · lever rate while a clutch is
/// engaged, [`super::plant`]'s convention). The sample's ±16° push in 0.43 s cannot keep a
/// one-way clutch engaged at 1:1 (a half-cosine push peaks at a lever rate of 2.06 rad/s, so a
/// 2 rad/s wheel is reached only mid-push); with 1.36 the steady stroke of [`crate::synth`] turns
/// the wheel with the lever from 10 % to 80 % of each push at a mean wheel rate of 2.00 rad/s (the
/// synth module docs, "Lever motion and the wheel it drives"). `pipeline synth` writes it to the sample's `[simulate.plant] gear_ratio`; the
/// simulator's own default stays the paper's 1 ([`super::plant::PlantParams::gear_ratio`]).
pub const SAMPLE_GEAR_RATIO: f64 = 1.36;

/// A lever as a uniform rod of `mass_kg` (kg) from its pivot to the handle at `length_m` (m):
/// (centre of mass from the pivot L / 2 in m, inertia about the pivot m L² / 3 in kg·m²).
pub fn uniform_rod(mass_kg: f64, length_m: f64) -> (f64, f64) {
    (0.5 * length_m, mass_kg * length_m.powi(2) / 3.0)
}

/// Gives `plant` levers of `length_m` (m), uniform rods of its `lever_mass_kg` ([`uniform_rod`]):
/// sets the length, the centre of mass and the inertia.
pub fn set_rod_levers(plant: &mut PlantParams, length_m: f64) {
    let (com_m, inertia_kgm2) = uniform_rod(plant.lever_mass_kg, length_m);
    plant.lever_length_m = length_m;
    plant.lever_com_m = com_m;
    plant.lever_inertia_kgm2 = inertia_kgm2;
}

/// The lever pivots (right, left) in the lab, m, for shoulder centres at lab z = ±`shoulder_z_m`:
/// (0, [`AXLE_HEIGHT_M`], ±(|shoulder_z_m| + [`LEVER_LATERAL_M`])).
pub fn lever_pivots(shoulder_z_m: f64) -> [[f64; 3]; 2] {
    let z = shoulder_z_m.abs() + LEVER_LATERAL_M;
    [[0.0, AXLE_HEIGHT_M, z], [0.0, AXLE_HEIGHT_M, -z]]
}

/// Lab z of the right shoulder centre (the joint `shoulder_elv_plane_r`) of `model` at q = 0, m.
pub fn model_shoulder_z(model: &Model) -> Result<f64, SimError> {
    let mut data = crate::dynamics::Data::new(model);
    crate::dynamics::forward_kinematics(model, &mut data, &vec![0.0; model.nq()])
        .map_err(|source| SimError::Dynamics { during: "chair: shoulder placement", source })?;
    let sh =
        model.joint_index("shoulder_elv_plane_r").ok_or(SimError::MissingJoint { joint: "shoulder_elv_plane_r" })?;
    Ok(data.o_mi[sh].translation.z)
}

/// The plant of a subject with the arm model `model` in this chair: pivots beside the model's
/// shoulders ([`lever_pivots`] of [`model_shoulder_z`]), levers of the subject's
/// `handle_distance_m` (m, uniform rods), total mass `subject_mass_kg` (kg) +
/// [`CHAIR_MASS_KG`]; every other value [`PlantParams::default`]'s. Not validated (overrides may
/// follow: [`PlantParams::with_overrides`]).
pub fn plant_for_model(model: &Model, subject_mass_kg: f64, handle_distance_m: f64) -> Result<PlantParams, SimError> {
    let mut plant = PlantParams {
        pivot_m: lever_pivots(model_shoulder_z(model)?),
        total_mass_kg: subject_mass_kg + CHAIR_MASS_KG,
        ..PlantParams::default()
    };
    set_rod_levers(&mut plant, handle_distance_m);
    Ok(plant)
}

/// The arm model `model` moved (translated, not rotated) so that its right shoulder centre sits
/// where [`seat_subject`] puts it: one straight arm (upper arm + forearm + hand, measured on the
/// model at q = 0 between the shoulder, elbow and wrist joint centres and the grip frame) above
/// the axle height and forearm + hand behind the lever pivot (x = 0). For models whose thorax is
/// not placed in this chair (no static trial in a lever chair: de Leva scaling, a handrim lab, a
/// model in the thorax frame). Returns the model and the translation (m).
pub fn seat_model(model: &Model) -> Result<(Model, [f64; 3]), SimError> {
    let mut data = crate::dynamics::Data::new(model);
    crate::dynamics::kinematics::frames_forward_kinematics(model, &mut data, &vec![0.0; model.nq()])
        .map_err(|source| SimError::Dynamics { during: "chair: seating", source })?;
    let joint = |name: &'static str| {
        model.joint_index(name).map(|i| data.o_mi[i].translation).ok_or(SimError::MissingJoint { joint: name })
    };
    let (sh, el, wr) = (joint("shoulder_elv_plane_r")?, joint("elbow_flex_r")?, joint("wrist_flex_r")?);
    let grip = model
        .frame_index("grip_r")
        .map(|f| data.o_mf[f].translation)
        .ok_or_else(|| SimError::MissingFrame { frame: "grip_r".into() })?;
    let (lu, lf, lh) = ((el - sh).norm(), (wr - el).norm(), (grip - wr).norm());
    let target = nalgebra::Vector3::new(-(lf + lh), AXLE_HEIGHT_M + lu + lf + lh, sh.z);
    let d = target - sh;
    let seated = model.translated(d).map_err(|source| SimError::Model { during: "chair: seating", source })?;
    Ok((seated, [d.x, d.y, d.z]))
}

/// Seats a subject in the chair (the paper's procedure, module docs): sets `thorax_position_m` so
/// that the right shoulder centre is one straight arm (upper arm + forearm + hand) above the axle
/// height and L_forearm + L_hand behind the lever pivot (x = 0), m.
pub fn seat_subject(params: &mut ArmModelParams) {
    let (lu, lf, lh) = (params.upper_arm().length_m, params.forearm().length_m, params.hand().length_m);
    let sh = params.shoulder_r_m;
    let shoulder = [-(lf + lh), AXLE_HEIGHT_M + lu + lf + lh, sh[2]];
    params.thorax_position_m = [shoulder[0] - sh[0], shoulder[1] - sh[1], 0.0];
}

/// The shipped sample's seating: a subject of `height_m` (m), `mass_kg` (kg) (male de Leva
/// model) seated by [`seat_subject`], levers of `lever_length_m` (m). Returns the two-arm model
/// (ISB gravity) and the plant parameters ([`PlantParams::for_subject`]).
pub fn sample_seating(height_m: f64, mass_kg: f64, lever_length_m: f64) -> Result<(Model, PlantParams), SimError> {
    let mut p = ArmModelParams::new(crate::types::Sex::Male, height_m, mass_kg);
    seat_subject(&mut p);
    let mut model = crate::model::urdf::load_str(&arm_urdf::arms_urdf(&p)?, "seating.urdf")?;
    model.set_gravity(nalgebra::Vector3::from(arm_urdf::GRAVITY));
    let params = PlantParams::for_subject(&p, lever_length_m);
    Ok((model, params))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model moved away from the chair (as a model without a static trial stands) is seated back
    /// where the parameter rule [`seat_subject`] seats it: the shoulder, the markers and every
    /// joint land where the seated model has them, whatever the shift was.
    #[test]
    fn seat_model_puts_a_displaced_model_where_seat_subject_does() {
        let (seated, _) = sample_seating(1.713, 54.9, 0.38).unwrap();
        let away = seated.translated(nalgebra::Vector3::new(0.31, -0.97, 0.0)).unwrap();
        let (back, d) = seat_model(&away).unwrap();
        assert!((d[0] + 0.31).abs() < 1e-6 && (d[1] - 0.97).abs() < 1e-6 && d[2].abs() < 1e-9, "{d:?}");
        let q: Vec<f64> = (0..seated.nq()).map(|i| 0.1 * i as f64 - 0.5).collect();
        let place = |m: &Model| {
            let mut data = crate::dynamics::Data::new(m);
            crate::dynamics::kinematics::frames_forward_kinematics(m, &mut data, &q).unwrap();
            let mut v: Vec<nalgebra::Vector3<f64>> = data.o_mf.iter().map(|p| p.translation).collect();
            v.extend(data.o_mi.iter().map(|p| p.translation));
            v
        };
        for (a, b) in place(&seated).iter().zip(place(&back)) {
            assert!((a - b).norm() < 1e-9, "{a} vs {b}");
        }
        let ma: Vec<_> = seated.markers().iter().map(|m| m.point).collect();
        let mb: Vec<_> = back.markers().iter().map(|m| m.point).collect();
        assert!(ma.iter().zip(&mb).all(|(a, b)| (a - b).norm() < 1e-9));
        assert_eq!(back.gravity(), seated.gravity());
    }

    /// The chair's plant of a loaded model equals the one from its arm parameters (same pivots,
    /// levers and mass), and the rod rule is m L² / 3 about the pivot with the centre at L / 2.
    #[test]
    fn model_and_arm_parameters_give_the_same_chair() {
        let (model, from_arm) = sample_seating(1.710, 57.6, 0.375).unwrap();
        let from_model = plant_for_model(&model, 57.6, 0.375).unwrap();
        for s in 0..2 {
            for c in 0..3 {
                assert!((from_model.pivot_m[s][c] - from_arm.pivot_m[s][c]).abs() < 1e-12);
            }
        }
        assert_eq!(from_model.lever_length_m, from_arm.lever_length_m);
        assert_eq!(from_model.lever_com_m, from_arm.lever_com_m);
        assert_eq!(from_model.lever_inertia_kgm2, from_arm.lever_inertia_kgm2);
        assert_eq!(from_model.total_mass_kg, 57.6 + CHAIR_MASS_KG);
        assert_eq!(uniform_rod(3.0, 0.5), (0.25, 0.25));
        let mut p = PlantParams { lever_mass_kg: 2.0, ..PlantParams::default() };
        set_rod_levers(&mut p, 0.3);
        assert_eq!((p.lever_length_m, p.lever_com_m), (0.3, 0.15));
        assert!((p.lever_inertia_kgm2 - 0.06).abs() < 1e-15);
    }
}
