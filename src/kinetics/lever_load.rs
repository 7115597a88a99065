//! The hand's load on a propulsion lever, from the lever's 6-axis sensor to world (ISB) axes.
//!
//! # The lever sensor frame (docs/lever_force_csv.md)
//!
//! The sensor reports, in the **lever sensor frame**, the force the hand applies to the handle
//! (N) and the moment it applies about the sensor origin (N·m). With θ = `lever_angle` (rad,
//! from vertical, positive = handle forward), in the chair's ISB frame (X forward, Y up,
//! Z right):
//!
//! * `x = (sin θ, cos θ, 0)`: along the lever from the pivot to the handle;
//! * `y = (cos θ, −sin θ, 0)`: forward in the swing plane (the way the handle moves when θ
//!   grows);
//! * `z = x × y = (0, 0, −1)`: along the pivot axis, to the chair's left.
//!
//! The origin is on the lever axis, [`LeverGeometry::sensor_to_grip_m`] (default 0.05 m along
//! +x) below the grip point, so the sensor moment contains the grip force's lever arm.
//!
//! # The left lever
//!
//! The file format defines the same right-handed frame for both levers (z to the chair's left
//! for a left lever too): [`LeftSensorFrame::Shared`], the default. Both levers swing in
//! parallel planes, so the axes above hold for either side.
//!
//! A left sensor may instead be the **mirror image** of the right one
//! ([`LeftSensorFrame::Mirrored`]: a sensor built or calibrated mirror-symmetrically, whose
//! readings for a mirror-symmetric push equal the right sensor's). Mirroring the right frame
//! in the sagittal plane (the reflection S = diag(1, 1, −1) of world Z) gives
//! `x_l = S x = (sin θ, cos θ, 0)`, `y_l = S y = (cos θ, −sin θ, 0)`, `z_l = S z = (0, 0, +1)`
//! (medial for the left lever, as z is for the right one). This triad is **left-handed**
//! (`x_l × y_l = −z_l`; the basis matrix B = [x_l y_l z_l] has det B = −1). Forces and the
//! sensor-to-grip vector are polar vectors: `f_world = B f_s`. Moments are pseudovectors, which
//! pick up the determinant under a reflection: if the right sensor reads m_s for the load
//! (f, m) then the mirrored load is (S f, −S m) (a reflection acting on an axial vector is
//! −S), and with B = S R (R the right frame's basis) `−S m = −S R m_s = det(B) · B m_s`. So
//! `m_world = det(B) · B m_s` in general (det = +1 for the right-handed frames).
//!
//! # Moment transfer
//!
//! With r the vector from the sensor origin to the grip point, the moment about the grip point
//! is `m_grip = m_sensor − r × f`. It is computed in world axes (r_world = B r_s), where the
//! cross product is the physical one whatever the handedness of the sensor triad; for a
//! right-handed frame this equals the same formula in sensor components.
//!
//! # The other hand
//!
//! Under the assumption of symmetric bilateral propulsion the unmeasured hand applies the
//! mirror image of the measured hand's load: [`HandLoad::mirrored`], force (fx, fy, −fz),
//! moment (−mx, −my, mz) in world axes (the grip point is mirrored with the lever).

use crate::types::Side;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// How a left lever's sensor frame is defined (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LeftSensorFrame {
    /// The file format's frame: the same right-handed axes as the right lever (z to the
    /// chair's left).
    #[default]
    Shared,
    /// The mirror image of the right lever's frame (z to the chair's right, medial; a
    /// left-handed triad; the readings of a mirror-symmetric push equal the right sensor's).
    Mirrored,
}

impl LeftSensorFrame {
    pub fn as_str(self) -> &'static str {
        match self {
            LeftSensorFrame::Shared => "shared",
            LeftSensorFrame::Mirrored => "mirrored",
        }
    }
}

/// Where the grip point is relative to the sensor, and the left sensor's frame convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeverGeometry {
    /// Vector from the sensor origin to the grip point, m, in the lever sensor frame
    /// (default [0.05, 0, 0]: on the lever axis, 0.05 m towards the handle).
    pub sensor_to_grip_m: [f64; 3],
    /// Frame convention of a left lever's sensor (default [`LeftSensorFrame::Shared`]).
    pub left_frame: LeftSensorFrame,
}

impl Default for LeverGeometry {
    fn default() -> Self {
        LeverGeometry { sensor_to_grip_m: [0.05, 0.0, 0.0], left_frame: LeftSensorFrame::Shared }
    }
}

/// The load a hand applies to its lever handle, world (ISB) axes: force (N) and moment (N·m)
/// about the grip point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandLoad {
    pub force: [f64; 3],
    pub moment: [f64; 3],
}

impl HandLoad {
    /// No load known (all NaN).
    pub const NAN: HandLoad = HandLoad { force: [f64::NAN; 3], moment: [f64::NAN; 3] };

    /// Whether all six components are finite.
    pub fn is_finite(&self) -> bool {
        self.force.iter().chain(self.moment.iter()).all(|v| v.is_finite())
    }

    /// The mirror image in the sagittal plane (world Z → −Z): force (fx, fy, −fz) N, moment
    /// (−mx, −my, mz) N·m (a pseudovector). The other hand's load under symmetric propulsion.
    pub fn mirrored(&self) -> HandLoad {
        HandLoad { force: crate::types::mirror_point(self.force), moment: crate::types::mirror_axis(self.moment) }
    }
}

/// The lever sensor frame's axes in world (ISB) coordinates at lever angle `theta` (rad) for
/// the lever on `side`: (basis matrix B with columns x, y, z; det B = +1 or −1 for the
/// mirrored left frame). See the module docs.
pub fn sensor_axes(theta: f64, side: Side, left_frame: LeftSensorFrame) -> (Matrix3<f64>, f64) {
    let (s, c) = theta.sin_cos();
    let zs = match (side, left_frame) {
        (Side::Left, LeftSensorFrame::Mirrored) => 1.0,
        _ => -1.0,
    };
    let b = Matrix3::from_columns(&[Vector3::new(s, c, 0.0), Vector3::new(c, -s, 0.0), Vector3::new(0.0, 0.0, zs)]);
    // det [x y z] = zs · (x × y)·ẑ = zs · (−s² − c²) = −zs.
    (b, -zs)
}

/// The load the hand applies to the handle, in world (ISB) axes with the moment about the grip
/// point, from the lever sensor's `force_s` (N) and `moment_s` (N·m about the sensor origin),
/// both in the lever sensor frame, the lever angle `theta` (rad) and the lever's `side`.
/// Non-finite inputs give non-finite outputs ([`HandLoad::is_finite`] tells).
pub fn hand_load(force_s: [f64; 3], moment_s: [f64; 3], theta: f64, side: Side, geom: &LeverGeometry) -> HandLoad {
    let (b, det) = sensor_axes(theta, side, geom.left_frame);
    let f = b * Vector3::from(force_s);
    let m_sensor = b * Vector3::from(moment_s) * det;
    let r = b * Vector3::from(geom.sensor_to_grip_m);
    let m = m_sensor - r.cross(&f);
    HandLoad { force: f.into(), moment: m.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn near(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn vertical_lever_by_hand() {
        // θ = 0: x = +Y, y = +X, z = −Z. A 10 N forward push at the grip, sensor 0.05 m below it:
        // the sensor moment is r × f = (0.05, 0, 0) × (0, 10, 0) = (0, 0, 0.5) plus the grip
        // moment (0.1, 0, 0): world force (10, 0, 0), grip moment 0.1 about x = +Y.
        let g = LeverGeometry::default();
        let l = hand_load([0.0, 10.0, 0.0], [0.1, 0.0, 0.5], 0.0, Side::Right, &g);
        assert!(near(l.force, [10.0, 0.0, 0.0], 1e-12), "{l:?}");
        assert!(near(l.moment, [0.0, 0.1, 0.0], 1e-12), "{l:?}");
        // A push towards the pivot (−x) and to the chair's left (+z = −Z).
        let l = hand_load([-3.0, 0.0, 2.0], [0.0, 0.0, 0.0], 0.0, Side::Right, &g);
        assert!(near(l.force, [0.0, -3.0, -2.0], 1e-12), "{l:?}");
        // m_grip = −r × f = −(0.05,0,0) × (−3,0,2) = −(0, −0.1, 0) = (0, 0.1, 0) in sensor axes
        // = 0.1 y = (0.1, 0, 0) in the world.
        assert!(near(l.moment, [0.1, 0.0, 0.0], 1e-12), "{l:?}");
    }

    #[test]
    fn horizontal_lever_by_hand() {
        // θ = 90°: x = +X (lever pointing forward), y = −Y (down), z = −Z.
        let g = LeverGeometry::default();
        let th = std::f64::consts::FRAC_PI_2;
        let l = hand_load([-3.0, 20.0, 1.0], [0.0, 0.0, 1.0], th, Side::Right, &g);
        assert!(near(l.force, [-3.0, -20.0, -1.0], 1e-12), "{l:?}");
        // r × f (sensor) = (0.05,0,0) × (−3,20,1) = (0, −0.05, 1.0); m_grip = (0,0,1) − that
        // = (0, 0.05, 0) = 0.05 y = (0, −0.05, 0) world.
        assert!(near(l.moment, [0.0, -0.05, 0.0], 1e-12), "{l:?}");
        // The shared left frame uses the same axes.
        let ll = hand_load([-3.0, 20.0, 1.0], [0.0, 0.0, 1.0], th, Side::Left, &g);
        assert_eq!(l, ll);
    }

    #[test]
    fn axes_are_orthonormal_with_the_stated_handedness() {
        for th in [-0.3, 0.0, 0.7] {
            for (side, lf, det) in [
                (Side::Right, LeftSensorFrame::Shared, 1.0),
                (Side::Left, LeftSensorFrame::Shared, 1.0),
                (Side::Right, LeftSensorFrame::Mirrored, 1.0),
                (Side::Left, LeftSensorFrame::Mirrored, -1.0),
            ] {
                let (b, d) = sensor_axes(th, side, lf);
                assert!((b.transpose() * b - Matrix3::identity()).norm() < 1e-14);
                assert!((b.determinant() - det).abs() < 1e-14 && d == det);
            }
        }
    }

    /// The synthetic sample's construction (src/synth/writer.rs `write_subject`): the load in the lever
    /// frame (force, moment about the grip), the sensor moment m + r × f, world axes from
    /// lx = (sin, cos, 0), ly = (cos, −sin, 0), lz = (0, 0, −1); left = (fx, fy, −fz),
    /// (−mx, −my, mz) of the right's world load.
    fn synth_world(f: [f64; 3], m: [f64; 3], th: f64) -> (HandLoad, HandLoad, [f64; 3]) {
        let (lx, ly, lz) = (
            Vector3::new(th.sin(), th.cos(), 0.0),
            Vector3::new(th.cos(), -th.sin(), 0.0),
            Vector3::new(0.0, 0.0, -1.0),
        );
        let fw = lx * f[0] + ly * f[1] + lz * f[2];
        let mw = lx * m[0] + ly * m[1] + lz * m[2];
        let r = Vector3::new(0.05, 0.0, 0.0);
        let ms = Vector3::from(m) + r.cross(&Vector3::from(f));
        let right = HandLoad { force: fw.into(), moment: mw.into() };
        let left = HandLoad { force: [fw.x, fw.y, -fw.z], moment: [-mw.x, -mw.y, mw.z] };
        (right, left, ms.into())
    }

    #[test]
    fn round_trip_against_the_synthetic_sample_conventions() {
        let g = LeverGeometry::default();
        for (f, m, th) in [
            ([-12.0, 55.0, 4.0], [0.2, 0.0, 0.5], -0.25),
            ([-3.0, -5.0, 0.0], [0.0, 0.0, 0.0], 0.28),
            ([1.0, 2.0, -3.0], [0.3, -0.2, 0.1], 0.05),
        ] {
            let (right, left, ms) = synth_world(f, m, th);
            let got = hand_load(f, ms, th, Side::Right, &g);
            assert!(near(got.force, right.force, 1e-12) && near(got.moment, right.moment, 1e-12), "{got:?}");
            let mir = got.mirrored();
            assert!(near(mir.force, left.force, 1e-12) && near(mir.moment, left.moment, 1e-12));
            // A mirror-image left sensor reads the right sensor's numbers for the mirrored load.
            let gm = LeverGeometry { left_frame: LeftSensorFrame::Mirrored, ..g };
            let l = hand_load(f, ms, th, Side::Left, &gm);
            assert!(near(l.force, left.force, 1e-12) && near(l.moment, left.moment, 1e-12), "{l:?}");
            // A left sensor in the shared (right-handed, z to the left) frame reads, for the
            // mirrored load, force (fx, fy, −fz) and grip moment (−mx, −my, mz) in lever axes
            // (Bᵀ S B = diag(1, 1, −1)); its sensor moment adds r × f of that force.
            let fl = [f[0], f[1], -f[2]];
            let ml = Vector3::new(-m[0], -m[1], m[2]) + Vector3::new(0.05, 0.0, 0.0).cross(&Vector3::from(fl));
            let l = hand_load(fl, ml.into(), th, Side::Left, &g);
            assert!(near(l.force, left.force, 1e-12) && near(l.moment, left.moment, 1e-12), "{l:?}");
        }
    }

    #[test]
    fn grip_offset_and_nan() {
        // Grip 0.05 m along +y of the sensor (instead of +x): a pure x force has lever arm y.
        let g = LeverGeometry { sensor_to_grip_m: [0.0, 0.05, 0.0], ..LeverGeometry::default() };
        let l = hand_load([10.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0, Side::Right, &g);
        // −r × f = −(0, 0.05, 0) × (10, 0, 0) = −(0, 0, −0.5) = (0, 0, 0.5) sensor = 0.5 z = −0.5 Z.
        assert!(near(l.moment, [0.0, 0.0, -0.5], 1e-12), "{l:?}");
        let n = hand_load([f64::NAN, 0.0, 0.0], [0.0; 3], 0.0, Side::Right, &g);
        assert!(!n.is_finite());
        assert!(!HandLoad::NAN.is_finite() && l.is_finite());
    }
}
