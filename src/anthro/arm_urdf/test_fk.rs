//! Forward kinematics over a parsed URDF, for tests: composes every joint's
//! Trans(xyz) Rot_rpy Rot(axis, q) from the root in file order (parents first).

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use std::collections::BTreeMap;

pub type Pose = (Matrix3<f64>, Vector3<f64>);

pub fn rpy(r: [f64; 3]) -> Matrix3<f64> {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), r[0]);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), r[1]);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), r[2]);
    (rz * ry * rx).into_inner()
}

/// World pose of every link; `q` by joint name (missing = 0).
pub fn fk(robot: &urdf_rs::Robot, q: &BTreeMap<String, f64>) -> BTreeMap<String, Pose> {
    let mut out: BTreeMap<String, Pose> = BTreeMap::new();
    let children: Vec<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    for l in &robot.links {
        if !children.contains(&l.name.as_str()) {
            out.insert(l.name.clone(), (Matrix3::identity(), Vector3::zeros()));
        }
    }
    for j in &robot.joints {
        let (rp, tp) = out[&j.parent.link];
        let o = &j.origin;
        let t = Vector3::new(o.xyz[0], o.xyz[1], o.xyz[2]);
        let r0 = rpy([o.rpy[0], o.rpy[1], o.rpy[2]]);
        let angle = if matches!(j.joint_type, urdf_rs::JointType::Fixed) {
            0.0
        } else {
            q.get(&j.name).copied().unwrap_or(0.0)
        };
        let a = Unit::new_normalize(Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]));
        let rq = Rotation3::from_axis_angle(&a, angle).into_inner();
        out.insert(j.child.link.clone(), (rp * r0 * rq, tp + rp * t));
    }
    out
}

/// World position of a point fixed in `link` at `offset`.
pub fn point(poses: &BTreeMap<String, Pose>, link: &str, offset: [f64; 3]) -> Vector3<f64> {
    let (r, t) = poses[link];
    t + r * Vector3::from(offset)
}
