//! Forward kinematics: joint placements (liMi, oMi), world joint axes, frame placements (oMf of
//! every link), marker positions in the world, and body velocities when qd is given.
//!
//! q in rad, qd in rad/s; placements in m; velocities in m/s and rad/s.

use super::{ArticulatedInertia, Data, DynamicsError, Force, Motion, check_len, translate_blocks};
use crate::model::{AxisKind, JointKin, Model, Placement, SpatialInertia, rodrigues};
use nalgebra::{Matrix3, Vector3};

// ---------------------------------------------------------------------------------------------
// sin and cos
//
// The joint angles need sin and cos once per joint and call; glibc's sincos costs about as much
// as the rest of a joint's forward kinematics. This is fdlibm's (FreeBSD msun) algorithm: the
// medium-range Cody–Waite reduction by π/2 (three-part π/2, exact for |x| < 2^20·π/2) and the
// __kernel_sin / __kernel_cos minimax polynomials on [−π/4, π/4], each within 1 ulp. Larger or
// non-finite arguments use the standard library.

const INVPIO2: f64 = f64::from_bits(0x3FE45F306DC9C883);
const PIO2_1: f64 = f64::from_bits(0x3FF921FB54400000);
const PIO2_1T: f64 = f64::from_bits(0x3DD0B4611A626331);
const PIO2_2: f64 = f64::from_bits(0x3DD0B4611A600000);
const PIO2_2T: f64 = f64::from_bits(0x3BA3198A2E037073);
const PIO2_3: f64 = f64::from_bits(0x3BA3198A2E000000);
const PIO2_3T: f64 = f64::from_bits(0x397B839A252049C1);
const S1: f64 = f64::from_bits(0xBFC5555555555549);
const S2: f64 = f64::from_bits(0x3F8111111110F8A6);
const S3: f64 = f64::from_bits(0xBF2A01A019C161D5);
const S4: f64 = f64::from_bits(0x3EC71DE357B1FE7D);
const S5: f64 = f64::from_bits(0xBE5AE5E68A2B9CEB);
const S6: f64 = f64::from_bits(0x3DE5D93A5ACFD57C);
const C1: f64 = f64::from_bits(0x3FA555555555554C);
const C2: f64 = f64::from_bits(0xBF56C16C16C15177);
const C3: f64 = f64::from_bits(0x3EFA01A019CB1590);
const C4: f64 = f64::from_bits(0xBE927E4F809C52AD);
const C5: f64 = f64::from_bits(0x3E21EE9EBDB4B1C4);
const C6: f64 = f64::from_bits(0xBDA8FAE9BE8838D4);

/// sin(x + y) for |x| ≤ π/4, y a tail below ulp(x) (fdlibm __kernel_sin).
#[inline(always)]
fn k_sin(x: f64, y: f64, tail: bool) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    if tail { x - ((z * (0.5 * y - v * r) - y) - v * S1) } else { x + v * (S1 + z * r) }
}

/// cos(x + y) for |x| ≤ π/4 (fdlibm __kernel_cos).
#[inline(always)]
fn k_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// x = n·π/2 + (y0 + y1), |y0 + y1| ≤ π/4 (fdlibm __ieee754_rem_pio2, medium case), for
/// π/4 < |x| < 2^20·π/2.
#[inline(always)]
fn rem_pio2(x: f64) -> (i64, f64, f64) {
    const TOINT: f64 = 6755399441055744.0; // 1.5·2^52: adding and subtracting rounds to an integer
    let fnum = (x * INVPIO2 + TOINT) - TOINT;
    let n = fnum as i64;
    let mut r = x - fnum * PIO2_1;
    let mut w = fnum * PIO2_1T;
    let ex = |v: f64| ((v.to_bits() >> 52) & 0x7ff) as i64;
    let j = ex(x);
    let mut y0 = r - w;
    if j - ex(y0) > 16 {
        let t = r;
        w = fnum * PIO2_2;
        r = t - w;
        w = fnum * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        if j - ex(y0) > 49 {
            let t = r;
            w = fnum * PIO2_3;
            r = t - w;
            w = fnum * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    let y1 = (r - y0) - w;
    (n, y0, y1)
}

/// (sin x, cos x), each within 1 ulp of the exact value (x in rad).
#[inline(always)]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    let ax = x.abs();
    if ax <= std::f64::consts::FRAC_PI_4 {
        return (k_sin(x, 0.0, false), k_cos(x, 0.0));
    }
    if ax.is_nan() || ax >= 1.0e5 {
        return x.sin_cos();
    }
    let (n, y0, y1) = rem_pio2(x);
    let (s, c) = (k_sin(y0, y1, true), k_cos(y0, y1));
    match n & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

// ---------------------------------------------------------------------------------------------
// Joint transforms
//
// li_mi = placement · Rot(axis, q). For a "fast" joint (axis ± e_k, placement without rotation)
// that is an elementary rotation about e_k by sign·q after a translation, and the spatial
// transforms below apply it as a 2-D rotation of two coordinates instead of 3×3 products (and
// skip a zero translation). `sc` = (sign·sin q, cos q) for aligned axes, (sin q, cos q) else.

/// Placement of a joint's frame in its parent's frame at angle q (rad), and `sc`.
#[inline(always)]
pub(crate) fn joint_placement(k: &JointKin, q: f64) -> (Placement, [f64; 2]) {
    let (s, c) = sin_cos(q);
    let p = &k.placement;
    match k.kind {
        AxisKind::Aligned(ax, sign) => {
            let s = sign * s;
            let rotation = if k.rot_identity { elementary(ax, s, c) } else { rotate_aligned(&p.rotation, ax, s, c) };
            (Placement { rotation, translation: p.translation }, [s, c])
        }
        AxisKind::General => {
            let r = rodrigues(&k.axis, s, c);
            let rotation = if k.rot_identity { r } else { p.rotation * r };
            (Placement { rotation, translation: p.translation }, [s, c])
        }
    }
}

/// Rotation matrix about coordinate axis `ax` with sin s, cos c.
#[inline(always)]
fn elementary(ax: usize, s: f64, c: f64) -> Matrix3<f64> {
    match ax {
        0 => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        1 => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        _ => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
    }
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

/// R_K v (rotation about coordinate axis K with sin s, cos c); Rᵀ v is the same with −s.
#[inline(always)]
pub(crate) fn rot_k<const K: usize>(s: f64, c: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (i, j) = ((K + 1) % 3, (K + 2) % 3);
    let mut o = *v;
    o[i] = c * v[i] - s * v[j];
    o[j] = s * v[i] + c * v[j];
    o
}

#[inline(always)]
fn rot(ax: usize, s: f64, c: f64, v: &Vector3<f64>) -> Vector3<f64> {
    match ax {
        0 => rot_k::<0>(s, c, v),
        1 => rot_k::<1>(s, c, v),
        _ => rot_k::<2>(s, c, v),
    }
}

/// R_K M R_Kᵀ.
#[inline(always)]
fn rot_mat_k<const K: usize>(s: f64, c: f64, m: &Matrix3<f64>) -> Matrix3<f64> {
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
fn rot_mat(ax: usize, s: f64, c: f64, m: &Matrix3<f64>) -> Matrix3<f64> {
    match ax {
        0 => rot_mat_k::<0>(s, c, m),
        1 => rot_mat_k::<1>(s, c, m),
        _ => rot_mat_k::<2>(s, c, m),
    }
}

/// axis · v (the joint axis in its own frame).
#[inline(always)]
pub(crate) fn axis_dot(k: &JointKin, v: &Vector3<f64>) -> f64 {
    match k.kind {
        AxisKind::Aligned(ax, sign) => sign * v[ax],
        AxisKind::General => k.axis.dot(v),
    }
}

/// m · axis.
#[inline(always)]
pub(crate) fn mat_axis(k: &JointKin, m: &Matrix3<f64>) -> Vector3<f64> {
    match k.kind {
        AxisKind::Aligned(ax, sign) => m.column(ax) * sign,
        AxisKind::General => m * k.axis,
    }
}

/// A motion given in the parent's frame, expressed in joint frame i: li_mi⁻¹ · m.
#[inline(always)]
pub(crate) fn motion_to_child(k: &JointKin, x: &Placement, sc: [f64; 2], m: &Motion) -> Motion {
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
pub(crate) fn force_to_parent(k: &JointKin, x: &Placement, sc: [f64; 2], f: &Force) -> Force {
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
pub(crate) fn articulated_to_parent(
    k: &JointKin,
    x: &Placement,
    sc: [f64; 2],
    ia: &ArticulatedInertia,
) -> ArticulatedInertia {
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
pub(crate) fn compose_world(k: &JointKin, op: &Placement, x: &Placement, sc: [f64; 2]) -> Placement {
    match k.fast {
        Some(ax) => Placement {
            rotation: rotate_aligned(&op.rotation, ax, sc[0], sc[1]),
            translation: if k.has_translation { op.transform_point(&x.translation) } else { op.translation },
        },
        None => op.compose(x),
    }
}

/// Joint placements `li_mi`, `o_mi` and world axes `axis_world` for q (rad).
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DynamicsError> {
    data.check(model)?;
    check_len("q", q, model.nq())?;
    for &i in &model.order {
        let k = &model.kin[i];
        let (x, sc) = joint_placement(k, q[i]);
        let o = match k.parent {
            Some(p) => compose_world(k, &data.o_mi[p], &x, sc),
            None => x,
        };
        data.axis_world[i] = match k.kind {
            AxisKind::Aligned(ax, sign) => o.rotation.column(ax) * sign,
            AxisKind::General => o.rotation * k.axis,
        };
        data.li_mi[i] = x;
        data.sc[i] = sc;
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
            Some(p) => motion_to_child(k, &data.li_mi[i], data.sc[i], &data.v[p]),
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
    fn sin_cos_within_one_ulp() {
        // against the standard library (also within 1 ulp): at most 2 ulp apart
        let mut worst: f64 = 0.0;
        let mut x = -60.0;
        while x < 60.0 {
            let (s, c) = sin_cos(x);
            let (es, ec) = x.sin_cos();
            worst = worst.max((s - es).abs() / f64::EPSILON).max((c - ec).abs() / f64::EPSILON);
            x += 0.000731;
        }
        assert!(worst <= 1.0, "{worst} eps");
        // near multiples of π/2 (the reduction's hard cases) and special values
        for k in -40i32..40 {
            for d in [0.0, 1e-12, -1e-9, 3e-16] {
                let x = k as f64 * std::f64::consts::FRAC_PI_2 + d;
                let (s, c) = sin_cos(x);
                let (es, ec) = x.sin_cos();
                // relative: 2 ulp of the value, also where it is tiny
                assert!((s - es).abs() <= 2.0 * f64::EPSILON * es.abs(), "sin {x}: {s:e} vs {es:e}");
                assert!((c - ec).abs() <= 2.0 * f64::EPSILON * ec.abs(), "cos {x}: {c:e} vs {ec:e}");
            }
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin_cos(1e-300).0, 1e-300);
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
        let big = 1e6_f64;
        assert_eq!(sin_cos(big), big.sin_cos());
        // the reduction constants: π/2 split into 33-bit pieces, 2/π
        assert_eq!(PIO2_1 + PIO2_1T, std::f64::consts::FRAC_PI_2);
        assert_eq!(INVPIO2, std::f64::consts::FRAC_2_PI);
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
