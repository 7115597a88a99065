//! Forward kinematics: joint placements (liMi, oMi), world joint axes, frame placements (oMf of
//! every link), marker positions in the world, and body velocities when qd is given.
//!
//! q in rad, qd in rad/s; placements in m; velocities in m/s and rad/s.

use super::{Data, DynamicsError, Motion, check_len};
use crate::model::{AxisKind, JointKin, Model, Placement, rodrigues};
use nalgebra::{Matrix3, Vector3};

/// Placement of a joint's frame in its parent's frame at angle q (rad): placement · Rot(axis, q).
#[inline(always)]
pub(crate) fn joint_placement(k: &JointKin, q: f64) -> Placement {
    let (s, c) = q.sin_cos();
    let p = &k.placement;
    let rotation = match k.kind {
        AxisKind::Aligned(ax, sign) => rotate_aligned(&p.rotation, ax, sign * s, c),
        AxisKind::General => {
            if k.rot_identity {
                rodrigues(&k.axis, s, c)
            } else {
                p.rotation * rodrigues(&k.axis, s, c)
            }
        }
    };
    Placement { rotation, translation: p.translation }
}

/// P · R_ax(θ) for a rotation about coordinate axis `ax` with sin θ = s, cos θ = c.
#[inline(always)]
fn rotate_aligned(pr: &Matrix3<f64>, ax: usize, s: f64, c: f64) -> Matrix3<f64> {
    let p0: Vector3<f64> = pr.column(0).into_owned();
    let p1: Vector3<f64> = pr.column(1).into_owned();
    let p2: Vector3<f64> = pr.column(2).into_owned();
    match ax {
        0 => Matrix3::from_columns(&[p0, p1 * c + p2 * s, p2 * c - p1 * s]),
        1 => Matrix3::from_columns(&[p0 * c - p2 * s, p1, p0 * s + p2 * c]),
        _ => Matrix3::from_columns(&[p0 * c + p1 * s, p1 * c - p0 * s, p2]),
    }
}

/// Joint placements `li_mi`, `o_mi` and world axes `axis_world` for q (rad).
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    for &i in &model.order {
        let k = &model.kin[i];
        let x = joint_placement(k, q[i]);
        let o = match k.parent {
            Some(p) => data.o_mi[p].compose(&x),
            None => x,
        };
        data.li_mi[i] = x;
        data.axis_world[i] = o.rotation * k.axis;
        data.o_mi[i] = o;
    }
    Ok(())
}

/// [`forward_kinematics`] plus the body velocities `v` (joint frames) for qd (rad/s).
pub fn forward_kinematics_velocity(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<(), DynamicsError> {
    check_len("qd", qd, model.nv())?;
    forward_kinematics(model, data, q)?;
    for &i in &model.order {
        let k = &model.kin[i];
        let mut v = match k.parent {
            Some(p) => data.li_mi[i].act_inv_motion(&data.v[p]),
            None => Motion::zero(),
        };
        v.ang += k.axis * qd[i];
        data.v[i] = v;
    }
    Ok(())
}

/// World placements `o_mf` of all frames, from `o_mi` (run [`forward_kinematics`] first).
pub fn update_frame_placements(model: &Model, data: &mut Data) -> Result<(), DynamicsError> {
    data.check(model)?;
    for (k, f) in model.frames().iter().enumerate() {
        data.o_mf[k] = match f.parent {
            Some(j) => data.o_mi[j].compose(&f.placement),
            None => f.placement,
        };
    }
    Ok(())
}

/// World positions `marker_world` of all markers (m), from `o_mi` (run [`forward_kinematics`]
/// first).
pub fn update_marker_positions(model: &Model, data: &mut Data) -> Result<(), DynamicsError> {
    data.check(model)?;
    for (k, m) in model.markers().iter().enumerate() {
        data.marker_world[k] = match m.joint {
            Some(j) => data.o_mi[j].transform_point(&m.point),
            None => m.point,
        };
    }
    Ok(())
}

/// Forward kinematics, frame placements and marker positions for q (rad).
pub fn frames_forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DynamicsError> {
    forward_kinematics(model, data, q)?;
    update_frame_placements(model, data)?;
    update_marker_positions(model, data)
}

/// World-aligned velocity of a point fixed in a frame (`point` in the frame's axes relative to
/// its origin, m): linear velocity of that point (m/s) and angular velocity (rad/s), world
/// axes. Needs [`forward_kinematics_velocity`] of the current state.
pub fn frame_velocity_world(
    model: &Model,
    data: &Data,
    frame: usize,
    point: &Vector3<f64>,
) -> Result<Motion, DynamicsError> {
    data.check(model)?;
    let nf = model.frames().len();
    let f = model.frames().get(frame).ok_or(DynamicsError::Index { what: "frame", index: frame, len: nf })?;
    let Some(j) = f.parent else { return Ok(Motion::zero()) };
    let p = f.placement.transform_point(point);
    let v = &data.v[j];
    let r = &data.o_mi[j].rotation;
    Ok(Motion { lin: r * (v.lin + v.ang.cross(&p)), ang: r * v.ang })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::urdf::load_str;

    const ARM: &str = r#"<robot name="arm"><link name="world"/>
      <joint name="base" type="fixed"><parent link="world"/><child link="b"/><origin xyz="0 0 1" rpy="0.2 0 0"/></joint>
      <link name="b"/>
      <joint name="j1" type="revolute"><parent link="b"/><child link="l1"/><origin xyz="0 0.1 0" rpy="0.1 -0.2 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="l1"><inertial><origin xyz="0 0 -0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 -0.3" rpy="0 0 0"/><axis xyz="0.3 -0.5 0.2"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="l2"><inertial><origin xyz="0 0 -0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="tipw" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.05 0 -0.2" rpy="0 0.4 0"/></joint>
      <link name="tip"/></robot>"#;

    #[test]
    fn chain_of_transforms_by_hand() {
        let m = load_str(ARM, "arm.urdf").unwrap();
        let mut d = Data::new(&m);
        let q = [0.7, -1.1];
        frames_forward_kinematics(&m, &mut d, &q).unwrap();
        // hand-built: world → b → j1 origin · Rz(q0) → j2 origin · Rot(axis, q1) → tip origin
        let b = Placement::from_xyz_rpy([0.0, 0.0, 1.0], [0.2, 0.0, 0.0]);
        let j1 = b.compose(&Placement::from_xyz_rpy([0.0, 0.1, 0.0], [0.1, -0.2, 0.3])).compose(&Placement::new(
            crate::model::axis_angle_matrix(&Vector3::z(), q[0]),
            Vector3::zeros(),
        ));
        let ax = Vector3::new(0.3, -0.5, 0.2).normalize();
        let j2 = j1
            .compose(&Placement::from_translation(Vector3::new(0.0, 0.0, -0.3)))
            .compose(&Placement::new(crate::model::axis_angle_matrix(&ax, q[1]), Vector3::zeros()));
        let tip = j2.compose(&Placement::from_xyz_rpy([0.05, 0.0, -0.2], [0.0, 0.4, 0.0]));
        let t = &d.o_mf[m.frame_index("tip").unwrap()];
        assert!((t.rotation - tip.rotation).abs().max() < 1e-15);
        assert!((t.translation - tip.translation).norm() < 1e-15);
        assert!((d.axis_world[1] - j2.rotation * ax).norm() < 1e-15);
        assert_eq!(d.o_mf[m.frame_index("world").unwrap()], Placement::identity());
    }

    #[test]
    fn velocity_is_derivative_of_position() {
        let m = load_str(ARM, "arm.urdf").unwrap();
        let mut d = Data::new(&m);
        let (q, qd) = ([0.4, 0.9], [1.3, -0.7]);
        let tip = m.frame_index("tip").unwrap();
        let pt = Vector3::new(0.01, 0.02, 0.03);
        forward_kinematics_velocity(&m, &mut d, &q, &qd).unwrap();
        let v = frame_velocity_world(&m, &d, tip, &pt).unwrap();
        let h = 1e-6;
        let pos = |d: &mut Data, s: f64| {
            let qs = [q[0] + s * qd[0], q[1] + s * qd[1]];
            frames_forward_kinematics(&m, d, &qs).unwrap();
            (d.o_mf[tip].transform_point(&pt), d.o_mf[tip].rotation)
        };
        let (p1, r1) = pos(&mut d, h);
        let (p0, r0) = pos(&mut d, -h);
        let fd = (p1 - p0) / (2.0 * h);
        assert!((fd - v.lin).norm() < 1e-8, "{fd} vs {}", v.lin);
        // angular velocity: Ṙ Rᵀ = [ω]×
        let rd = (r1 - r0) / (2.0 * h);
        let (_, rm) = pos(&mut d, 0.0);
        let w = rd * rm.transpose();
        let w = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        assert!((w - v.ang).norm() < 1e-8);
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let m = load_str(ARM, "arm.urdf").unwrap();
        let mut d = Data::new(&m);
        assert!(matches!(forward_kinematics(&m, &mut d, &[0.0]), Err(DynamicsError::Length { .. })));
        assert!(frame_velocity_world(&m, &d, 99, &Vector3::zeros()).is_err());
    }
}
