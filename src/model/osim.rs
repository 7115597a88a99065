//! A [`Model`] as an OpenSim model file (`.osim`, the OpenSim 4 XML format), so that OpenSim
//! (its GUI, its IK and ID tools, its Python API) works on the same bodies as propel.
//!
//! The mapping, exact up to the 17 significant digits written:
//!
//! * every joint of the model becomes a `PinJoint` named like the joint, with one `Coordinate` of
//!   the same name (rad; range = the joint's limits, `clamped` so that OpenSim's IK stays inside
//!   them as propel's does; default value 0 moved into the range);
//! * the body a joint moves becomes a `Body` named after the joint's child link
//!   ([`crate::model::Joint::link`]) whose frame is the joint frame: mass, centre of mass and the
//!   inertia about the centre of mass in the joint axes (OpenSim's `[Ixx Iyy Izz Ixy Ixz Iyz]`);
//! * a PinJoint turns about the Z axis of its two offset frames, so both offset frames are
//!   rotated by A, a rotation taking Z onto the joint axis: the parent offset frame sits at
//!   placement·A in the parent body (or ground), the child offset frame at A in the child body.
//!   At a coordinate value q the body then sits at placement·A·Rz(q)·Aᵀ = placement·Rot(axis, q)
//!   in its parent, propel's joint transform ([`crate::model`] module docs);
//! * a world-fixed link (the thorax) is the ground: root joints hang from `/ground`, markers
//!   of world-fixed links are fixed in `/ground` at their world position. Their mass carries no
//!   dynamics in propel and none here (it is not exported);
//! * OpenSim (Simbody's tree builder) refuses a massless body at the end of a chain, so a body
//!   without mass (the shoulder's intermediate links, the ulna and carpal links of propel's arms)
//!   gets a point mass of [`MASSLESS_KG`] at its origin: at most 1e-12 kg·(0.7 m)² ≈ 5e-13 kg·m²
//!   in any mass-matrix entry, below what the cross-checks resolve (1e-9 relative);
//! * markers keep their names and become `Marker`s fixed in the body of their joint, at their
//!   point in the joint frame; gravity is the model's.
//!
//! Orientations are written as OpenSim reads them: body-fixed X-Y-Z angles, R = Rx(a)·Ry(b)·Rz(c).

use super::{Model, Placement};
use nalgebra::{Matrix3, Vector3};
use std::fmt::Write;

/// Body-fixed X-Y-Z angles (rad) of a rotation matrix: R = Rx(a)·Ry(b)·Rz(c). At b = ±π/2
/// (gimbal lock) c is taken as 0.
pub fn body_xyz_angles(r: &Matrix3<f64>) -> [f64; 3] {
    // R = [[cb cc, −cb sc, sb], [.., .., −sa cb], [.., .., ca cb]]
    let b = r[(0, 2)].atan2((r[(0, 0)].powi(2) + r[(0, 1)].powi(2)).sqrt());
    if r[(0, 0)].abs() < 1e-15 && r[(0, 1)].abs() < 1e-15 {
        // cos b = 0: only a ± c is defined; c = 0, a from the second and third rows' middle column.
        return [r[(2, 1)].atan2(r[(1, 1)]), b, 0.0];
    }
    [(-r[(1, 2)]).atan2(r[(2, 2)]), b, (-r[(0, 1)]).atan2(r[(0, 0)])]
}

/// A rotation whose third column is the unit vector `axis`: it takes a PinJoint's Z axis onto
/// the joint axis.
pub fn z_onto(axis: &Vector3<f64>) -> Matrix3<f64> {
    let z = axis.normalize();
    if (z - Vector3::z()).norm() < 1e-15 {
        return Matrix3::identity();
    }
    let seed = if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let x = (seed - z * seed.dot(&z)).normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z])
}

/// The point mass (kg) a massless body gets in the file (see the module docs).
pub const MASSLESS_KG: f64 = 1e-12;

fn v3(v: &Vector3<f64>) -> String {
    format!("{:?} {:?} {:?}", v.x, v.y, v.z)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The OpenSim path of the body a joint moves (`/bodyset/<link>`), or `/ground`.
fn frame_path(model: &Model, joint: Option<usize>) -> String {
    match joint {
        Some(j) => format!("/bodyset/{}", xml_escape(&model.joints()[j].link)),
        None => "/ground".into(),
    }
}

fn offset_frame(out: &mut String, name: &str, parent: &str, p: &Placement) {
    let _ = write!(
        out,
        "\t\t\t\t\t\t<PhysicalOffsetFrame name=\"{name}\">\n\
         \t\t\t\t\t\t\t<socket_parent>{parent}</socket_parent>\n\
         \t\t\t\t\t\t\t<translation>{}</translation>\n\
         \t\t\t\t\t\t\t<orientation>{}</orientation>\n\
         \t\t\t\t\t\t</PhysicalOffsetFrame>\n",
        v3(&p.translation),
        v3(&Vector3::from(body_xyz_angles(&p.rotation))),
    );
}

/// The model as `.osim` text (see the module docs). `credits` goes into the file's `<credits>`.
pub fn to_osim(model: &Model, credits: &str) -> String {
    let mut out = String::new();
    let name = xml_escape(model.name());
    let _ = write!(
        out,
        "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\n\
         \t<Model name=\"{name}\">\n\t\t<credits>{}</credits>\n\
         \t\t<length_units>meters</length_units>\n\t\t<force_units>N</force_units>\n\
         \t\t<gravity>{}</gravity>\n\t\t<Ground name=\"ground\" />\n",
        xml_escape(credits),
        v3(&model.gravity()),
    );
    out.push_str("\t\t<BodySet name=\"bodyset\">\n\t\t\t<objects>\n");
    for j in model.joints() {
        let c = j.inertia.com();
        let i = j.inertia.inertia_com();
        let _ = write!(
            out,
            "\t\t\t\t<Body name=\"{}\">\n\t\t\t\t\t<mass>{:?}</mass>\n\t\t\t\t\t<mass_center>{}</mass_center>\n\
             \t\t\t\t\t<inertia>{:?} {:?} {:?} {:?} {:?} {:?}</inertia>\n\t\t\t\t</Body>\n",
            xml_escape(&j.link),
            if j.inertia.mass > 0.0 { j.inertia.mass } else { MASSLESS_KG },
            v3(&c),
            i[(0, 0)],
            i[(1, 1)],
            i[(2, 2)],
            i[(0, 1)],
            i[(0, 2)],
            i[(1, 2)],
        );
    }
    out.push_str("\t\t\t</objects>\n\t\t</BodySet>\n");
    out.push_str("\t\t<JointSet name=\"jointset\">\n\t\t\t<objects>\n");
    for (k, j) in model.joints().iter().enumerate() {
        let a = z_onto(&j.axis);
        let (lo, hi) = (j.limits.lower, j.limits.upper);
        let bounded = lo.is_finite() && hi.is_finite();
        let (lo_w, hi_w) = if bounded { (lo, hi) } else { (-1e4, 1e4) };
        let default = 0f64.clamp(lo_w.min(hi_w), hi_w.max(lo_w));
        let jn = xml_escape(&j.name);
        let _ = write!(
            out,
            "\t\t\t\t<PinJoint name=\"{jn}\">\n\
             \t\t\t\t\t<socket_parent_frame>parent_offset</socket_parent_frame>\n\
             \t\t\t\t\t<socket_child_frame>child_offset</socket_child_frame>\n\
             \t\t\t\t\t<coordinates>\n\t\t\t\t\t\t<Coordinate name=\"{jn}\">\n\
             \t\t\t\t\t\t\t<default_value>{default:?}</default_value>\n\
             \t\t\t\t\t\t\t<range>{lo_w:?} {hi_w:?}</range>\n\
             \t\t\t\t\t\t\t<clamped>{bounded}</clamped>\n\
             \t\t\t\t\t\t</Coordinate>\n\t\t\t\t\t</coordinates>\n\t\t\t\t\t<frames>\n",
        );
        let parent = Placement::new(j.placement.rotation * a, j.placement.translation);
        offset_frame(&mut out, "parent_offset", &frame_path(model, j.parent), &parent);
        offset_frame(&mut out, "child_offset", &frame_path(model, Some(k)), &Placement::new(a, Vector3::zeros()));
        out.push_str("\t\t\t\t\t</frames>\n\t\t\t\t</PinJoint>\n");
    }
    out.push_str("\t\t\t</objects>\n\t\t</JointSet>\n");
    out.push_str("\t\t<MarkerSet name=\"markerset\">\n\t\t\t<objects>\n");
    for m in model.markers() {
        let _ = write!(
            out,
            "\t\t\t\t<Marker name=\"{}\">\n\t\t\t\t\t<socket_parent_frame>{}</socket_parent_frame>\n\
             \t\t\t\t\t<location>{}</location>\n\t\t\t\t\t<fixed>true</fixed>\n\t\t\t\t</Marker>\n",
            xml_escape(&m.name),
            frame_path(model, m.joint),
            v3(&m.point),
        );
    }
    out.push_str("\t\t\t</objects>\n\t\t</MarkerSet>\n\t</Model>\n</OpenSimDocument>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{axis_angle_matrix, rpy_to_matrix};

    fn rx(a: f64) -> Matrix3<f64> {
        axis_angle_matrix(&Vector3::x(), a)
    }
    fn ry(a: f64) -> Matrix3<f64> {
        axis_angle_matrix(&Vector3::y(), a)
    }
    fn rz(a: f64) -> Matrix3<f64> {
        axis_angle_matrix(&Vector3::z(), a)
    }

    /// The angles rebuild the matrix as Rx·Ry·Rz, also at and next to gimbal lock.
    #[test]
    fn body_xyz_angles_rebuild_the_rotation() {
        for rpy in
            [[0.3, -0.7, 2.9], [0.0, std::f64::consts::FRAC_PI_2, 0.4], [1.0, -std::f64::consts::FRAC_PI_2, -2.0]]
        {
            let r = rpy_to_matrix(rpy);
            let [a, b, c] = body_xyz_angles(&r);
            let back = rx(a) * ry(b) * rz(c);
            assert!((back - r).abs().max() < 1e-14, "{rpy:?}: {back} vs {r}");
        }
        let r = rx(0.2) * ry(std::f64::consts::FRAC_PI_2 - 1e-9) * rz(0.5);
        let [a, b, c] = body_xyz_angles(&r);
        assert!((rx(a) * ry(b) * rz(c) - r).abs().max() < 1e-14);
    }

    /// A·Rz(q)·Aᵀ is the rotation by q about the axis, for axes along and off the coordinate axes.
    #[test]
    fn pin_about_z_of_the_aligned_frames_is_the_joint_rotation() {
        for axis in
            [Vector3::x(), -Vector3::x(), Vector3::y(), Vector3::z(), -Vector3::z(), Vector3::new(0.3, -0.5, 0.8)]
        {
            let axis = axis.normalize();
            let a = z_onto(&axis);
            assert!((a.transpose() * a - Matrix3::identity()).abs().max() < 1e-15 && a.determinant() > 0.0);
            let q = 0.83;
            let got = a * rz(q) * a.transpose();
            assert!((got - axis_angle_matrix(&axis, q)).abs().max() < 1e-15, "{axis}");
        }
    }
}
