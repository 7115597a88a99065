//! The load a hand applies to a handrim, from an instrumented wheel (SmartWheel): the rim load
//! measured at the hub, moved to the hand's contact point on the rim and expressed in the
//! model's world axes.
//!
//! # Frames
//!
//! * **Chair frame** (per frame, in the model's world): origin at the axle centre of the wheel
//!   (the hub), axes X forward, Y up, Z to the chair's right (ISB orientation), given as the
//!   rotation `C` whose columns are those axes in world coordinates ([`Wheel`]). Forward rolling
//!   of either rear wheel is a rotation about −Z.
//! * **Hub frame**: the SmartWheel's non-rotating frame, in which it reports the force F (N) and
//!   the moment M (N·m, about the hub centre) that the hand applies to the rim: x and y in the
//!   wheel plane, z along the axle. Its axes in chair coordinates are the columns of
//!   `H = A(side, convention) · Rz(α)` ([`hub_axes`]): `A` a signed diagonal that says which way
//!   each hub axis points ([`HubAxes`]), `Rz(α)` a rotation of the hub x axis towards hub y by
//!   [`RimGeometry::hub_angle_rad`] (the wheel's angle reference, when the device was zeroed with
//!   its x axis off the horizontal). The components of F and M are taken as the projections of
//!   the physical vectors on these axes (`F_chair = H F_hub`, `M_chair = H M_hub`, for a
//!   left-handed triad too: a component is the moment about that axis by the right-hand rule).
//!
//! # Side conventions
//!
//! The propulsive moment must be a moment about −Z (it rolls the wheel forward). A SmartWheel
//! reports it as Mz **> 0 on a left wheel and < 0 on a right wheel**, its velocity > 0 on the
//! left and < 0 on the right, and Fz with opposite signs on the two sides: its z axis points
//! laterally (out of the chair) on both wheels (−Z on the left, +Z on the right). On the
//! fei-nta recordings (day 2, trial 02, both wheels) the force direction then fits the hand's
//! position on the rim (the moment about the contact point is small, the force pushes the rim
//! forward) only with hub x pointing **forward on the left wheel and backward on the right**:
//! the same device mounted on the other side by a half-turn about the vertical, hub y up on
//! both ([`HubAxes::ForwardUpLateral`] left, [`HubAxes::BackwardUpLateral`] right, the
//! defaults of [`HandrimConfig`]). Other conventions are configurable per side.
//!
//! # The contact point and the hand couple
//!
//! The hand point h (e.g. the 3rd-metacarpal head marker) is projected on the rim circle: its
//! component along the axle is dropped and the rest scaled to the rim radius R,
//! `c = hub + R · d⊥/|d⊥|`, `d⊥ = (h − hub) − ((h − hub)·z) z` (the rim point at the hand's
//! angle about the axle, in the wheel plane through the hub). The hand's force on the rim is F;
//! its couple about c is `M_c = M_hub − (c − hub) × F` (so that F at c plus M_c is the measured
//! wrench). The load ON the hand is minus that (F, M_c). All in world axes:
//! `F_world = C H F_hub`, `M_world = C H M_hub`.

use super::lever_load::HandLoad;
use crate::settings::SettingError;
use crate::types::Side;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The `[id.handrim]` section: how a handrim (SmartWheel) trial's rim load reaches the hands.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HandrimConfig {
    /// Handrim radius, m (default 0.27; 0.1..0.5): the circle the contact point is put on.
    pub rim_radius_m: f64,
    /// Recording label of the right / left wheel's axle-centre marker (defaults "RW" / "LW");
    /// "" = none. With both present the chair axes follow them (Z from the left axle to the
    /// right one, Y the lab's up made perpendicular, X = Y × Z); with one, the chair axes are
    /// the lab axes; without, `axle_r_m` / `axle_l_m` and the world axes are the chair frame.
    pub axle_marker_r: String,
    pub axle_marker_l: String,
    /// Recording label of the marker projected on the rim as the contact point, right / left
    /// hand (defaults "R3M" / "L3M", the 3rd metacarpal heads); "" or a missing sample: the
    /// model's grip point (forward kinematics) instead.
    pub hand_marker_r: String,
    pub hand_marker_l: String,
    /// The axle centres in the model's world (m) when there are no axle markers (defaults
    /// [0.10, −0.72, 0.31] / [0.10, −0.72, −0.31]: in the thorax frame of `[ik] frame =
    /// "thorax"`, origin IJ, the medians of the fei-nta day-2 trial 02 axle markers, whose trunk
    /// leans 13° forward); the chair axes are then the world axes.
    pub axle_r_m: [f64; 3],
    pub axle_l_m: [f64; 3],
    /// Which way the right / left SmartWheel's hub axes point (see [`HubAxes`]): defaults
    /// "backward_up_lateral" (right) and "forward_up_lateral" (left), what the fei-nta
    /// recordings show (see the module docs).
    pub hub_axes_r: HubAxes,
    pub hub_axes_l: HubAxes,
    /// Rotation of the hub x axis towards hub y about hub z, degrees, right / left (default 0;
    /// −180..180): a wheel whose angle reference is not horizontal.
    pub hub_angle_deg_r: f64,
    pub hub_angle_deg_l: f64,
}

impl Default for HandrimConfig {
    fn default() -> Self {
        HandrimConfig {
            rim_radius_m: 0.27,
            axle_marker_r: "RW".into(),
            axle_marker_l: "LW".into(),
            hand_marker_r: "R3M".into(),
            hand_marker_l: "L3M".into(),
            axle_r_m: [0.10, -0.72, 0.31],
            axle_l_m: [0.10, -0.72, -0.31],
            hub_axes_r: HubAxes::BackwardUpLateral,
            hub_axes_l: HubAxes::ForwardUpLateral,
            hub_angle_deg_r: 0.0,
            hub_angle_deg_l: 0.0,
        }
    }
}

impl HandrimConfig {
    /// Checks the section; the message names the key (`id.handrim.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        if !(self.rim_radius_m.is_finite() && (0.1..=0.5).contains(&self.rim_radius_m)) {
            return Err(SettingError::new(
                "id.handrim.rim_radius_m",
                format!("{} must be within 0.1..0.5 m", self.rim_radius_m),
            ));
        }
        for (key, a) in [("axle_r_m", self.axle_r_m), ("axle_l_m", self.axle_l_m)] {
            if let Some(v) = a.iter().find(|v| !(v.is_finite() && v.abs() <= 5.0)) {
                return Err(SettingError::new(
                    format!("id.handrim.{key}"),
                    format!("component {v} must be finite and within -5..5 m"),
                ));
            }
        }
        for (key, v) in [("hub_angle_deg_r", self.hub_angle_deg_r), ("hub_angle_deg_l", self.hub_angle_deg_l)] {
            if !(v.is_finite() && (-180.0..=180.0).contains(&v)) {
                return Err(SettingError::new(format!("id.handrim.{key}"), format!("{v} must be within -180..180")));
            }
        }
        for (key, v) in [
            ("axle_marker_r", &self.axle_marker_r),
            ("axle_marker_l", &self.axle_marker_l),
            ("hand_marker_r", &self.hand_marker_r),
            ("hand_marker_l", &self.hand_marker_l),
        ] {
            if v.trim() != v {
                return Err(SettingError::new(format!("id.handrim.{key}"), format!("{v:?} has surrounding spaces")));
            }
        }
        Ok(())
    }

    /// The rim geometry of the wheel on `side`.
    pub fn geometry(&self, side: Side) -> RimGeometry {
        let (axes, deg) = match side {
            Side::Right => (self.hub_axes_r, self.hub_angle_deg_r),
            Side::Left => (self.hub_axes_l, self.hub_angle_deg_l),
        };
        RimGeometry { radius_m: self.rim_radius_m, hub_axes: axes, hub_angle_rad: deg.to_radians() }
    }

    /// The axle marker label of `side` (None: not configured).
    pub fn axle_marker(&self, side: Side) -> Option<&str> {
        let s = if side == Side::Right { &self.axle_marker_r } else { &self.axle_marker_l };
        (!s.is_empty()).then_some(s.as_str())
    }

    /// The hand marker label of `side` (None: not configured).
    pub fn hand_marker(&self, side: Side) -> Option<&str> {
        let s = if side == Side::Right { &self.hand_marker_r } else { &self.hand_marker_l };
        (!s.is_empty()).then_some(s.as_str())
    }

    /// The configured axle centre of `side` in the model's world (m), for trials without axle markers.
    pub fn axle_m(&self, side: Side) -> [f64; 3] {
        if side == Side::Right { self.axle_r_m } else { self.axle_l_m }
    }
}

/// Which way the hub frame's axes point in the chair frame (before the rotation by the hub
/// angle); z is along the axle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HubAxes {
    /// x forward, y up, z lateral (out of the chair: +Z on the right wheel, −Z on the left).
    ForwardUpLateral,
    /// x backward, y up, z lateral.
    BackwardUpLateral,
    /// x forward, y up, z to the chair's right on both wheels (the ISB axes themselves).
    ForwardUpRight,
}

impl HubAxes {
    pub fn as_str(self) -> &'static str {
        match self {
            HubAxes::ForwardUpLateral => "forward_up_lateral",
            HubAxes::BackwardUpLateral => "backward_up_lateral",
            HubAxes::ForwardUpRight => "forward_up_right",
        }
    }

    /// Signs of the hub x, y, z axes along chair X, Y, Z for the wheel on `side`.
    pub fn signs(self, side: Side) -> [f64; 3] {
        let lateral = if side == Side::Right { 1.0 } else { -1.0 };
        match self {
            HubAxes::ForwardUpLateral => [1.0, 1.0, lateral],
            HubAxes::BackwardUpLateral => [-1.0, 1.0, lateral],
            HubAxes::ForwardUpRight => [1.0, 1.0, 1.0],
        }
    }
}

/// The rim and the hub frame of one wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimGeometry {
    /// Handrim radius, m (the circle the hand grips, centred on the axle).
    pub radius_m: f64,
    /// Which way the hub axes point.
    pub hub_axes: HubAxes,
    /// Rotation of hub x towards hub y about hub z, rad (0: hub x along ±chair X).
    pub hub_angle_rad: f64,
}

/// A wheel at one instant, in the model's world: the hub (axle centre, m) and the chair axes
/// (columns X forward, Y up, Z right, world coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wheel {
    pub hub: Vector3<f64>,
    pub axes: Matrix3<f64>,
}

/// The hub frame's axes in chair coordinates (columns hub x, y, z): `A(side) · Rz(α)`.
pub fn hub_axes(side: Side, geom: &RimGeometry) -> Matrix3<f64> {
    let [sx, sy, sz] = geom.hub_axes.signs(side);
    let (s, c) = geom.hub_angle_rad.sin_cos();
    let rz = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    Matrix3::from_diagonal(&Vector3::new(sx, sy, sz)) * rz
}

/// The rim point at the hand's angle about the axle (see the module docs), None when the hand
/// point is on the axle line (no angle) or not finite.
pub fn contact_point(wheel: &Wheel, radius_m: f64, hand: Vector3<f64>) -> Option<Vector3<f64>> {
    let z = wheel.axes.column(2).into_owned();
    let d = hand - wheel.hub;
    let dp = d - z * d.dot(&z);
    let n = dp.norm();
    (n.is_finite() && n > 1e-9 * radius_m.max(1.0)).then(|| wheel.hub + dp * (radius_m / n))
}

/// The hand's load on the rim at its contact point: world position of the point and the load
/// (force N, couple N·m about the point, world axes) the hand applies to the rim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimContact {
    pub point: [f64; 3],
    pub load: HandLoad,
}

impl RimContact {
    /// Nothing known (all NaN).
    pub const NAN: RimContact = RimContact { point: [f64::NAN; 3], load: HandLoad::NAN };

    pub fn is_finite(&self) -> bool {
        self.load.is_finite() && self.point.iter().all(|v| v.is_finite())
    }

    /// The mirror image in the world's sagittal plane (Z → −Z): the other hand's load under
    /// symmetric propulsion.
    pub fn mirrored(&self) -> RimContact {
        RimContact { point: crate::types::mirror_point(self.point), load: self.load.mirrored() }
    }

    /// The same load with its moment about `p` (world, m) instead of the contact point:
    /// `M_p = M_c + (c − p) × F`.
    pub fn moment_about(&self, p: Vector3<f64>) -> HandLoad {
        let f = Vector3::from(self.load.force);
        let m = Vector3::from(self.load.moment) + (Vector3::from(self.point) - p).cross(&f);
        HandLoad { force: self.load.force, moment: m.into() }
    }
}

/// The load the hand applies to the rim at its contact point, from the SmartWheel's
/// `force_hub` (N) and `moment_hub` (N·m about the hub centre), both in the hub frame, the
/// `wheel` (hub and chair axes in the world), the wheel's `side`, its geometry, and the hand
/// point `hand` (world, m). Not finite (see [`RimContact::is_finite`]) when an input is not
/// finite or the hand is on the axle line.
pub fn handrim_load(
    force_hub: [f64; 3],
    moment_hub: [f64; 3],
    wheel: &Wheel,
    side: Side,
    geom: &RimGeometry,
    hand: Vector3<f64>,
) -> RimContact {
    let Some(c) = contact_point(wheel, geom.radius_m, hand) else { return RimContact::NAN };
    let b = wheel.axes * hub_axes(side, geom);
    let f = b * Vector3::from(force_hub);
    let m_hub = b * Vector3::from(moment_hub);
    let m_c = m_hub - (c - wheel.hub).cross(&f);
    let out = RimContact { point: c.into(), load: HandLoad { force: f.into(), moment: m_c.into() } };
    if out.is_finite() { out } else { RimContact::NAN }
}

/// The chair axes (columns X forward, Y up, Z right) from the two axle centres and the world's
/// up direction: Z from the left hub to the right one, Y the up direction made perpendicular to
/// Z, X = Y × Z. None when a point is not finite or the axle is (nearly) vertical.
pub fn chair_axes(right_hub: Vector3<f64>, left_hub: Vector3<f64>, up: Vector3<f64>) -> Option<Matrix3<f64>> {
    let z = right_hub - left_hub;
    let zn = z.norm();
    if !(zn.is_finite() && zn > 1e-6) {
        return None;
    }
    let z = z / zn;
    let y = up - z * up.dot(&z);
    let yn = y.norm();
    if !(yn.is_finite() && yn > 1e-3 * up.norm()) {
        return None;
    }
    let y = y / yn;
    Some(Matrix3::from_columns(&[y.cross(&z), y, z]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn near(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= tol)
    }

    fn rot_y(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    }

    fn rot_x(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }

    /// The SmartWheel's reading (hub frame) of a force f_chair (chair axes) applied at the rim
    /// point at angle φ (from chair X towards chair Y) with an extra couple m_c: the hub moment
    /// is r × f + m_c, projected on the hub axes. Written out by hand, independently of
    /// `hub_axes`: the hub axes' signs times the chair components, then the inverse rotation.
    fn reading(
        side: Side,
        axes: HubAxes,
        alpha: f64,
        r: f64,
        phi: f64,
        f: [f64; 3],
        mc: [f64; 3],
    ) -> ([f64; 3], [f64; 3]) {
        let lat = if side == Side::Right { 1.0 } else { -1.0 };
        let s = match axes {
            HubAxes::ForwardUpLateral => [1.0, 1.0, lat],
            HubAxes::BackwardUpLateral => [-1.0, 1.0, lat],
            HubAxes::ForwardUpRight => [1.0, 1.0, 1.0],
        };
        let rc = [r * phi.cos(), r * phi.sin(), 0.0];
        let m = [
            rc[1] * f[2] - rc[2] * f[1] + mc[0],
            rc[2] * f[0] - rc[0] * f[2] + mc[1],
            rc[0] * f[1] - rc[1] * f[0] + mc[2],
        ];
        // Components on the signed axes, then undo the rotation by α about hub z.
        let to_hub = |v: [f64; 3]| {
            let (x, y, z) = (s[0] * v[0], s[1] * v[1], s[2] * v[2]);
            let (sa, ca) = alpha.sin_cos();
            [ca * x + sa * y, -sa * x + ca * y, z]
        };
        (to_hub(f), to_hub(m))
    }

    #[test]
    fn a_known_force_at_a_known_rim_point_is_recovered() {
        let r = 0.27;
        let hub = Vector3::new(0.1, -0.4, 0.3);
        // Chair frames: upright; turned 30° about the vertical; pitched 10° about the axle
        // (both move the axle direction with them).
        for axes_rot in [Matrix3::identity(), rot_y(0.5), rot_x(0.17) * rot_y(-0.3)] {
            let wheel = Wheel { hub, axes: axes_rot };
            for side in Side::BOTH {
                for conv in [HubAxes::ForwardUpLateral, HubAxes::BackwardUpLateral, HubAxes::ForwardUpRight] {
                    for alpha in [0.0, 0.4] {
                        let geom = RimGeometry { radius_m: r, hub_axes: conv, hub_angle_rad: alpha };
                        for (phi, f, mc) in [
                            (FRAC_PI_2, [40.0, -30.0, 5.0], [0.0, 0.0, 0.0]),
                            (0.6, [10.0, -50.0, -8.0], [0.3, -0.2, 0.5]),
                            (PI + 0.3, [-5.0, 20.0, 2.0], [0.0, 0.0, 0.0]),
                        ] {
                            let (fh, mh) = reading(side, conv, alpha, r, phi, f, mc);
                            // The hand 5 cm outside the rim, 3 cm lateral of the wheel plane.
                            let hand_chair = Vector3::new((r + 0.05) * phi.cos(), (r + 0.05) * phi.sin(), 0.03);
                            let hand = hub + axes_rot * hand_chair;
                            let got = handrim_load(fh, mh, &wheel, side, &geom, hand);
                            let c_world = hub + axes_rot * Vector3::new(r * phi.cos(), r * phi.sin(), 0.0);
                            let f_world = axes_rot * Vector3::from(f);
                            let m_world = axes_rot * Vector3::from(mc);
                            assert!(near(got.point, c_world.into(), 1e-12), "{side:?} {conv:?} {got:?}");
                            assert!(near(got.load.force, f_world.into(), 1e-9), "{side:?} {conv:?} {got:?}");
                            assert!(near(got.load.moment, m_world.into(), 1e-9), "{side:?} {conv:?} {got:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_propulsive_moment_has_the_documented_sign_per_side() {
        // A forward push at the rim's top (chair +X at +Y) rolls the wheel about −Z: the chair
        // moment about the hub is (0, 0, −R·F). A SmartWheel (z lateral) reads Mz < 0 on the
        // right and > 0 on the left (the README of the fei-nta data); hub_axes must agree.
        let geom = |a| RimGeometry { radius_m: 0.3, hub_axes: a, hub_angle_rad: 0.0 };
        for conv in [HubAxes::ForwardUpLateral, HubAxes::BackwardUpLateral] {
            let zr = hub_axes(Side::Right, &geom(conv)).column(2).into_owned();
            let zl = hub_axes(Side::Left, &geom(conv)).column(2).into_owned();
            let m = Vector3::new(0.0, 0.0, -0.3 * 50.0);
            assert!(m.dot(&zr) < 0.0 && m.dot(&zl) > 0.0, "{conv:?}");
        }
        // Right-handed and left-handed triads as stated.
        assert!((hub_axes(Side::Right, &geom(HubAxes::ForwardUpLateral)).determinant() - 1.0).abs() < 1e-12);
        assert!((hub_axes(Side::Left, &geom(HubAxes::ForwardUpLateral)).determinant() + 1.0).abs() < 1e-12);
        assert!((hub_axes(Side::Right, &geom(HubAxes::BackwardUpLateral)).determinant() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn contact_point_projection_and_degenerate_cases() {
        let wheel = Wheel { hub: Vector3::zeros(), axes: Matrix3::identity() };
        let c = contact_point(&wheel, 0.3, Vector3::new(0.0, 0.6, 0.1)).unwrap();
        assert!(near(c.into(), [0.0, 0.3, 0.0], 1e-12));
        assert!(contact_point(&wheel, 0.3, Vector3::new(0.0, 0.0, 0.2)).is_none());
        assert!(contact_point(&wheel, 0.3, Vector3::new(f64::NAN, 0.0, 0.2)).is_none());
        let g = RimGeometry { radius_m: 0.3, hub_axes: HubAxes::ForwardUpLateral, hub_angle_rad: 0.0 };
        assert!(!handrim_load([1.0; 3], [f64::NAN, 0.0, 0.0], &wheel, Side::Right, &g, Vector3::y()).is_finite());
        // Moment transfer: a force at c, about a point 0.1 m below c.
        let rc = RimContact { point: [0.0, 0.3, 0.0], load: HandLoad { force: [10.0, 0.0, 0.0], moment: [0.0; 3] } };
        let m = rc.moment_about(Vector3::new(0.0, 0.2, 0.0)).moment;
        // (c − p) × F = (0, 0.1, 0) × (10, 0, 0) = (0, 0, −1).
        assert!(near(m, [0.0, 0.0, -1.0], 1e-12), "{m:?}");
    }

    #[test]
    fn config_defaults_and_validation() {
        let c = HandrimConfig::default();
        assert!(c.validate().is_ok());
        assert_eq!(c.axle_marker(Side::Right), Some("RW"));
        assert_eq!(c.geometry(Side::Left).hub_axes, HubAxes::ForwardUpLateral);
        let bad = HandrimConfig { rim_radius_m: 0.0, ..c.clone() };
        assert_eq!(bad.validate().unwrap_err().key, "id.handrim.rim_radius_m");
        let bad = HandrimConfig { hub_angle_deg_l: 400.0, ..c.clone() };
        assert_eq!(bad.validate().unwrap_err().key, "id.handrim.hub_angle_deg_l");
        let none = HandrimConfig { axle_marker_l: String::new(), ..c };
        assert_eq!(none.axle_marker(Side::Left), None);
        let t: HandrimConfig = toml::from_str("hub_axes_r = \"forward_up_right\"\nrim_radius_m = 0.3").unwrap();
        assert_eq!((t.hub_axes_r, t.rim_radius_m), (HubAxes::ForwardUpRight, 0.3));
    }

    #[test]
    fn chair_axes_from_the_axle_markers() {
        // Axle along world Z, up = Y: the ISB axes.
        let a = chair_axes(Vector3::new(0.0, 0.3, 0.31), Vector3::new(0.0, 0.3, -0.31), Vector3::y()).unwrap();
        assert!((a - Matrix3::identity()).norm() < 1e-12);
        // The chair turned 90° to its left (about +Y): forward is world −Z... Z (right) = +X.
        let a = chair_axes(Vector3::new(0.3, 0.3, 0.0), Vector3::new(-0.3, 0.3, 0.0), Vector3::y()).unwrap();
        assert!(near(a.column(0).into_owned().into(), [0.0, 0.0, -1.0], 1e-12), "{a}");
        assert!((a.determinant() - 1.0).abs() < 1e-12);
        assert!(chair_axes(Vector3::zeros(), Vector3::new(0.0, 0.5, 0.0), Vector3::y()).is_none());
    }
}
