//! Forward kinematics: joint placements (liMi, oMi), world joint axes, frame placements (oMf of
//! every link), marker positions in the world, and body velocities when qd is given.
//!
//! q in rad, qd in rad/s; placements in m; velocities in m/s and rad/s.

use super::{ArticulatedInertia, Data, DynamicsError, Force, Motion, check_len, translate_blocks};
use crate::model::{AxisKind, JointKin, Model, Placement, SpatialInertia, rodrigues};
use crate::real::{Real, m3, v3};
use nalgebra::{Matrix3, Vector3};

// ---------------------------------------------------------------------------------------------
// Joint transforms
//
// li_mi = placement · Rot(axis, q). For a "fast" joint (axis ± e_k, placement without rotation)
// that is an elementary rotation about e_k by sign·q after a translation, and the spatial
// transforms below apply it as a 2-D rotation of two coordinates instead of 3×3 products (and
// skip a zero translation). `sc` = (sign·sin q, cos q) for aligned axes, (sin q, cos q) else.

/// Placement of a joint's frame in its parent's frame at angle q (rad), and `sc`.
#[inline(always)]
pub(crate) fn joint_placement<T: Real>(k: &JointKin, q: T) -> (Placement<T>, [T; 2]) {
    let (s, c) = q.joint_sin_cos();
    let p = &k.placement;
    let translation = v3(&p.translation);
    match k.kind {
        AxisKind::Aligned(ax, sign) => {
            let s = T::c(sign) * s;
            let rotation =
                if k.rot_identity { elementary(ax, s, c) } else { rotate_aligned(&m3(&p.rotation), ax, s, c) };
            (Placement { rotation, translation }, [s, c])
        }
        AxisKind::General => {
            let r = rodrigues(&k.axis, s, c);
            let rotation = if k.rot_identity { r } else { m3::<T>(&p.rotation) * r };
            (Placement { rotation, translation }, [s, c])
        }
    }
}

/// Rotation matrix about coordinate axis `ax` with sin s, cos c.
#[inline(always)]
fn elementary<T: Real>(ax: usize, s: T, c: T) -> Matrix3<T> {
    let (o, l) = (T::zero(), T::one());
    match ax {
        0 => Matrix3::new(l, o, o, o, c, -s, o, s, c),
        1 => Matrix3::new(c, o, s, o, l, o, -s, o, c),
        _ => Matrix3::new(c, -s, o, s, c, o, o, o, l),
    }
}

/// P · R_ax(θ) for a rotation about coordinate axis `ax` with sin θ = s, cos θ = c.
#[inline(always)]
fn rotate_aligned<T: Real>(pr: &Matrix3<T>, ax: usize, s: T, c: T) -> Matrix3<T> {
    let p0: Vector3<T> = pr.column(0).into_owned();
    let p1: Vector3<T> = pr.column(1).into_owned();
    let p2: Vector3<T> = pr.column(2).into_owned();
    match ax {
        0 => Matrix3::from_columns(&[p0, p1 * c + p2 * s, p2 * c - p1 * s]),
        1 => Matrix3::from_columns(&[p0 * c - p2 * s, p1, p0 * s + p2 * c]),
        _ => Matrix3::from_columns(&[p0 * c + p1 * s, p1 * c - p0 * s, p2]),
    }
}

/// R_K v (rotation about coordinate axis K with sin s, cos c); Rᵀ v is the same with −s.
#[inline(always)]
pub(crate) fn rot_k<T: Real, const K: usize>(s: T, c: T, v: &Vector3<T>) -> Vector3<T> {
    let (i, j) = ((K + 1) % 3, (K + 2) % 3);
    let mut o = *v;
    o[i] = c * v[i] - s * v[j];
    o[j] = s * v[i] + c * v[j];
    o
}

#[inline(always)]
fn rot<T: Real>(ax: usize, s: T, c: T, v: &Vector3<T>) -> Vector3<T> {
    match ax {
        0 => rot_k::<T, 0>(s, c, v),
        1 => rot_k::<T, 1>(s, c, v),
        _ => rot_k::<T, 2>(s, c, v),
    }
}

/// R_K M R_Kᵀ.
#[inline(always)]
fn rot_mat_k<T: Real, const K: usize>(s: T, c: T, m: &Matrix3<T>) -> Matrix3<T> {
    let (i, j) = ((K + 1) % 3, (K + 2) % 3);
    let mut a = *m;
    for col in 0..3 {
        let (mi, mj) = (m[(i, col)], m[(j, col)]);
        a[(i, col)] = c * mi - s * mj;
        a[(j, col)] = s * mi + c * mj;
    }
    let mut b = a;
    for row in 0..3 {
        let (ai, aj) = (a[(row, i)], a[(row, j)]);
        b[(row, i)] = c * ai - s * aj;
        b[(row, j)] = s * ai + c * aj;
    }
    b
}

/// R_K M R_Kᵀ for a symmetric M (the result is symmetric).
#[inline(always)]
pub(crate) fn rot_sym_k<const K: usize>(s: f64, c: f64, m: &Matrix3<f64>) -> Matrix3<f64> {
    let (i, j, k) = ((K + 1) % 3, (K + 2) % 3, K);
    let (mii, mjj, mij) = (m[(i, i)], m[(j, j)], m[(i, j)]);
    let (mik, mjk) = (m[(i, k)], m[(j, k)]);
    let (cc, ss, cs) = (c * c, s * s, c * s);
    let mut o = Matrix3::zeros();
    o[(k, k)] = m[(k, k)];
    let (oik, ojk) = (c * mik - s * mjk, s * mik + c * mjk);
    o[(i, k)] = oik;
    o[(k, i)] = oik;
    o[(j, k)] = ojk;
    o[(k, j)] = ojk;
    let t = 2.0 * cs * mij;
    o[(i, i)] = cc * mii - t + ss * mjj;
    o[(j, j)] = ss * mii + t + cc * mjj;
    let oij = cs * (mii - mjj) + (cc - ss) * mij;
    o[(i, j)] = oij;
    o[(j, i)] = oij;
    o
}

#[inline(always)]
fn rot_sym(ax: usize, s: f64, c: f64, m: &Matrix3<f64>) -> Matrix3<f64> {
    match ax {
        0 => rot_sym_k::<0>(s, c, m),
        1 => rot_sym_k::<1>(s, c, m),
        _ => rot_sym_k::<2>(s, c, m),
    }
}

#[inline(always)]
fn rot_mat<T: Real>(ax: usize, s: T, c: T, m: &Matrix3<T>) -> Matrix3<T> {
    match ax {
        0 => rot_mat_k::<T, 0>(s, c, m),
        1 => rot_mat_k::<T, 1>(s, c, m),
        _ => rot_mat_k::<T, 2>(s, c, m),
    }
}

/// axis · v (the joint axis in its own frame).
#[inline(always)]
pub(crate) fn axis_dot<T: Real>(k: &JointKin, v: &Vector3<T>) -> T {
    match k.kind {
        AxisKind::Aligned(ax, sign) => T::c(sign) * v[ax],
        AxisKind::General => v3::<T>(&k.axis).dot(v),
    }
}

/// m · axis.
#[inline(always)]
pub(crate) fn mat_axis<T: Real>(k: &JointKin, m: &Matrix3<T>) -> Vector3<T> {
    match k.kind {
        AxisKind::Aligned(ax, sign) => m.column(ax) * T::c(sign),
        AxisKind::General => m * v3::<T>(&k.axis),
    }
}

/// A motion given in the parent's frame, expressed in joint frame i: li_mi⁻¹ · m.
#[inline(always)]
pub(crate) fn motion_to_child<T: Real>(k: &JointKin, x: &Placement<T>, sc: [T; 2], m: &Motion<T>) -> Motion<T> {
    match k.fast {
        Some(ax) => {
            let lin = if k.has_translation { m.lin - x.translation.cross(&m.ang) } else { m.lin };
            Motion { lin: rot(ax, -sc[0], sc[1], &lin), ang: rot(ax, -sc[0], sc[1], &m.ang) }
        }
        None => x.act_inv_motion(m),
    }
}

/// A force given in joint frame i, expressed in the parent's frame: li_mi · f.
#[inline(always)]
pub(crate) fn force_to_parent<T: Real>(k: &JointKin, x: &Placement<T>, sc: [T; 2], f: &Force<T>) -> Force<T> {
    match k.fast {
        Some(ax) => {
            let lin = rot(ax, sc[0], sc[1], &f.lin);
            let mut ang = rot(ax, sc[0], sc[1], &f.ang);
            if k.has_translation {
                ang += x.translation.cross(&lin);
            }
            Force { lin, ang }
        }
        None => x.act_force(f),
    }
}

/// A rigid inertia given in joint frame i, expressed in the parent's frame.
#[inline(always)]
pub(crate) fn rigid_to_parent(k: &JointKin, x: &Placement, sc: [f64; 2], y: &SpatialInertia) -> SpatialInertia {
    match k.fast {
        Some(ax) => {
            let r = SpatialInertia {
                mass: y.mass,
                first_moment: rot(ax, sc[0], sc[1], &y.first_moment),
                inertia: rot_sym(ax, sc[0], sc[1], &y.inertia),
            };
            if k.has_translation { r.shifted(&x.translation) } else { r }
        }
        None => y.transformed(x),
    }
}

/// An articulated inertia given in joint frame i, expressed in the parent's frame.
#[inline(always)]
pub(crate) fn articulated_to_parent<T: Real>(
    k: &JointKin,
    x: &Placement<T>,
    sc: [T; 2],
    ia: &ArticulatedInertia<T>,
) -> ArticulatedInertia<T> {
    match k.fast {
        Some(ax) => {
            let (s, c) = (sc[0], sc[1]);
            // full products for the (symmetric in exact arithmetic) a and c blocks: near the
            // singular shoulder ABA amplifies any asymmetric rounding by cond(M)
            let a = rot_mat(ax, s, c, &ia.a);
            let b = rot_mat(ax, s, c, &ia.b);
            let cc = rot_mat(ax, s, c, &ia.c);
            if k.has_translation {
                translate_blocks(&a, &b, &cc, &x.translation)
            } else {
                ArticulatedInertia { a, b, c: cc }
            }
        }
        None => ia.transformed(x),
    }
}

/// World placement of joint i from its parent's: oMp · li_mi.
#[inline(always)]
pub(crate) fn compose_world<T: Real>(k: &JointKin, op: &Placement<T>, x: &Placement<T>, sc: [T; 2]) -> Placement<T> {
    match k.fast {
        Some(ax) => Placement {
            rotation: rotate_aligned(&op.rotation, ax, sc[0], sc[1]),
            translation: if k.has_translation { op.transform_point(&x.translation) } else { op.translation },
        },
        None => op.compose(x),
    }
}

/// Joint placements `li_mi`, `o_mi` and world axes `axis_world` for q (rad).
pub fn forward_kinematics<T: Real>(model: &Model, data: &mut Data<T>, q: &[T]) -> Result<(), DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    placements(model, data, q);
    Ok(())
}

/// [`forward_kinematics`] without the checks, always inlined (the lane batches compile it into
/// their AVX2 step).
#[inline(always)]
pub(crate) fn placements<T: Real>(model: &Model, data: &mut Data<T>, q: &[T]) {
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        let o = match k.parent {
            Some(p) => compose_world(k, &data.o_mi[p], &x, sc),
            None => x,
        };
        data.axis_world[i] = match k.kind {
            AxisKind::Aligned(ax, sign) => o.rotation.column(ax) * T::c(sign),
            AxisKind::General => o.rotation * v3::<T>(&k.axis),
        };
        data.li_mi[i] = x;
        data.sc[i] = sc;
        data.o_mi[i] = o;
    }
}

/// [`forward_kinematics`] plus the body velocities `v` (joint frames) for qd (rad/s).
pub fn forward_kinematics_velocity<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    qd: &[T],
) -> Result<(), DynamicsError> {
    check_len("qd", qd, model.nv())?;
    forward_kinematics(model, data, q)?;
    velocities(model, data, qd);
    Ok(())
}

/// The body velocities of [`forward_kinematics_velocity`] after its placements, without the
/// checks, always inlined (for the lane batches).
#[inline(always)]
pub(crate) fn velocities<T: Real>(model: &Model, data: &mut Data<T>, qd: &[T]) {
    for &i in &model.order {
        let k = &model.kin[i];
        let mut v = match k.parent {
            Some(p) => motion_to_child(k, &data.li_mi[i], data.sc[i], &data.v[p]),
            None => Motion::zero(),
        };
        v.ang += v3::<T>(&k.axis) * qd[i];
        data.v[i] = v;
    }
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
#[inline(always)]
pub fn frame_velocity_world<T: Real>(
    model: &Model,
    data: &Data<T>,
    frame: usize,
    point: &Vector3<T>,
) -> Result<Motion<T>, DynamicsError> {
    data.check(model)?;
    let nf = model.frames().len();
    let f = model.frames().get(frame).ok_or(DynamicsError::Index { what: "frame", index: frame, len: nf })?;
    let Some(j) = f.parent else { return Ok(Motion::zero()) };
    let p = m3::<T>(&f.placement.rotation) * point + v3(&f.placement.translation);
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
        let j1 = b
            .compose(&Placement::from_xyz_rpy([0.0, 0.1, 0.0], [0.1, -0.2, 0.3]))
            .compose(&Placement::new(crate::model::axis_angle_matrix(&Vector3::z(), q[0]), Vector3::zeros()));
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
    fn fast_joint_transforms_match_full_ones() {
        // every joint kind: aligned axes (±x, ±y, ±z) with and without translation, a rotated
        // placement, a general axis
        let urdf = r#"<robot name="k"><link name="w"/>
          <joint name="a" type="revolute"><parent link="w"/><child link="l1"/><origin xyz="0.1 -0.2 0.3"/><axis xyz="0 -1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint><link name="l1"/>
          <joint name="b" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint><link name="l2"/>
          <joint name="c" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 -0.3"/><axis xyz="0 0 -1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint><link name="l3"/>
          <joint name="d" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0 0.1 0" rpy="0.3 -0.2 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint><link name="l4"/>
          <joint name="e" type="revolute"><parent link="l4"/><child link="l5"/><origin xyz="0 0.1 0"/><axis xyz="0.2 0.3 -0.9"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint><link name="l5"/></robot>"#;
        let m = load_str(urdf, "k.urdf").unwrap();
        assert_eq!(m.kin.iter().map(|k| k.fast).collect::<Vec<_>>(), [Some(1), Some(0), Some(2), None, None]);
        let mo = Motion { lin: Vector3::new(0.3, -1.0, 2.0), ang: Vector3::new(-0.5, 0.7, 0.2) };
        let f = Force { lin: Vector3::new(1.0, 2.0, -0.5), ang: Vector3::new(0.1, -0.3, 0.4) };
        let y = SpatialInertia::from_com(
            1.5,
            Vector3::new(0.02, -0.03, -0.1),
            Matrix3::new(0.02, 0.001, 0.002, 0.001, 0.03, -0.003, 0.002, -0.003, 0.01),
        );
        let ia = ArticulatedInertia {
            b: Matrix3::new(0.1, 0.2, 0.3, -0.4, 0.5, 0.6, 0.7, -0.8, 0.9),
            ..ArticulatedInertia::from_rigid(&y)
        };
        let op = Placement::from_xyz_rpy([0.5, 0.1, -0.2], [0.7, 0.2, -1.0]);
        for (i, k) in m.kin.iter().enumerate() {
            let (x, sc) = joint_placement(k, 0.83 + i as f64);
            // the placement itself: P · Rot(axis, q)
            let full = k
                .placement
                .compose(&Placement::new(crate::model::axis_angle_matrix(&k.axis, 0.83 + i as f64), Vector3::zeros()));
            assert!((x.rotation - full.rotation).abs().max() < 1e-15 && x.translation == full.translation);
            let a = motion_to_child(k, &x, sc, &mo);
            let b = x.act_inv_motion(&mo);
            assert!((a.lin - b.lin).norm() < 1e-15 && (a.ang - b.ang).norm() < 1e-15, "{i}");
            let a = force_to_parent(k, &x, sc, &f);
            let b = x.act_force(&f);
            assert!((a.lin - b.lin).norm() < 1e-15 && (a.ang - b.ang).norm() < 1e-15, "{i}");
            let a = rigid_to_parent(k, &x, sc, &y);
            let b = y.transformed(&x);
            assert!((a.inertia - b.inertia).abs().max() < 1e-15 && (a.first_moment - b.first_moment).norm() < 1e-15);
            let a = articulated_to_parent(k, &x, sc, &ia);
            let b = ia.transformed(&x);
            assert!(
                (a.a - b.a).abs().max() < 1e-15 && (a.b - b.b).abs().max() < 1e-15 && (a.c - b.c).abs().max() < 1e-14
            );
            let a = compose_world(k, &op, &x, sc);
            let b = op.compose(&x);
            assert!((a.rotation - b.rotation).abs().max() < 1e-15 && (a.translation - b.translation).norm() < 1e-15);
        }
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let m = load_str(ARM, "arm.urdf").unwrap();
        let mut d = Data::new(&m);
        assert!(matches!(forward_kinematics(&m, &mut d, &[0.0]), Err(DynamicsError::Length { .. })));
        assert!(frame_velocity_world(&m, &d, 99, &Vector3::zeros()).is_err());
    }
}
