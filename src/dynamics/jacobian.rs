//! World-aligned Jacobians (Pinocchio's LOCAL_WORLD_ALIGNED): for a point p fixed in a body,
//! [v_p; ω] = J qd with v_p the point's linear velocity (m/s) and ω the body's angular velocity
//! (rad/s), both in world axes; **rows 0–2 linear, rows 3–5 angular** (the layout of the
//! reference files). Column j is [a_j × (p − o_j); a_j] for a joint j between the world and the
//! body (a_j its world axis, o_j its world origin), zero otherwise. Linear rows in m/rad,
//! angular rows dimensionless.
//!
//! All functions read `data.o_mi` and `data.axis_world`: run
//! [`super::forward_kinematics`] for the current q first. They write into caller-provided
//! matrices (a `DMatrix` allocated once, or a view into a larger one), fill every entry and
//! allocate nothing.

use super::{Data, DynamicsError};
use crate::model::Model;
use nalgebra::{Dyn, Matrix, Vector3, storage::StorageMut};

fn check_out<S: StorageMut<f64, Dyn, Dyn>>(
    what: &'static str,
    out: &Matrix<f64, Dyn, Dyn, S>,
    rows: usize,
    cols: usize,
) -> Result<(), DynamicsError> {
    if out.nrows() != rows || out.ncols() != cols {
        return Err(DynamicsError::Shape { what, expected: (rows, cols), got: (out.nrows(), out.ncols()) });
    }
    Ok(())
}

fn frame_point(
    model: &Model,
    frame: usize,
    point: &Vector3<f64>,
) -> Result<(Option<usize>, Vector3<f64>), DynamicsError> {
    let nf = model.frames().len();
    let f = model.frames().get(frame).ok_or(DynamicsError::Index { what: "frame", index: frame, len: nf })?;
    Ok((f.parent, f.placement.transform_point(point)))
}

/// Writes the columns of the point `p_joint` (given in joint `joint`'s frame) into rows
/// `row0..row0+3` (linear) and, if `angular`, `row0+3..row0+6`; other columns zero.
fn fill<S: StorageMut<f64, Dyn, Dyn>>(
    model: &Model,
    data: &Data,
    joint: Option<usize>,
    p_joint: &Vector3<f64>,
    out: &mut Matrix<f64, Dyn, Dyn, S>,
    row0: usize,
    angular: bool,
) {
    let rows = if angular { 6 } else { 3 };
    for c in 0..out.ncols() {
        for r in row0..row0 + rows {
            out[(r, c)] = 0.0;
        }
    }
    let Some(j0) = joint else { return };
    let p = data.o_mi[j0].transform_point(p_joint);
    let mut j = Some(j0);
    while let Some(i) = j {
        let a = &data.axis_world[i];
        let lin = a.cross(&(p - data.o_mi[i].translation));
        for r in 0..3 {
            out[(row0 + r, i)] = lin[r];
        }
        if angular {
            for r in 0..3 {
                out[(row0 + 3 + r, i)] = a[r];
            }
        }
        j = model.kin[i].parent;
    }
}

/// 6×n Jacobian of frame `frame` (its origin and its angular velocity).
pub fn frame_jacobian<S: StorageMut<f64, Dyn, Dyn>>(
    model: &Model,
    data: &Data,
    frame: usize,
    out: &mut Matrix<f64, Dyn, Dyn, S>,
) -> Result<(), DynamicsError> {
    point_jacobian(model, data, frame, &Vector3::zeros(), out)
}

/// 6×n Jacobian of a point fixed in frame `frame`: `point` in the frame's axes, relative to its
/// origin (m).
pub fn point_jacobian<S: StorageMut<f64, Dyn, Dyn>>(
    model: &Model,
    data: &Data,
    frame: usize,
    point: &Vector3<f64>,
    out: &mut Matrix<f64, Dyn, Dyn, S>,
) -> Result<(), DynamicsError> {
    data.check(model)?;
    check_out("frame Jacobian", out, 6, model.nv())?;
    let (j, p) = frame_point(model, frame, point)?;
    fill(model, data, j, &p, out, 0, true);
    Ok(())
}

/// 3×n position Jacobian (linear rows only) of a point fixed in frame `frame` (`point` as in
/// [`point_jacobian`]).
pub fn point_position_jacobian<S: StorageMut<f64, Dyn, Dyn>>(
    model: &Model,
    data: &Data,
    frame: usize,
    point: &Vector3<f64>,
    out: &mut Matrix<f64, Dyn, Dyn, S>,
) -> Result<(), DynamicsError> {
    data.check(model)?;
    check_out("point Jacobian", out, 3, model.nv())?;
    let (j, p) = frame_point(model, frame, point)?;
    fill(model, data, j, &p, out, 0, false);
    Ok(())
}

/// 3×n position Jacobian of marker `marker` (m/rad, world axes).
pub fn marker_jacobian<S: StorageMut<f64, Dyn, Dyn>>(
    model: &Model,
    data: &Data,
    marker: usize,
    out: &mut Matrix<f64, Dyn, Dyn, S>,
) -> Result<(), DynamicsError> {
    data.check(model)?;
    check_out("marker Jacobian", out, 3, model.nv())?;
    let nm = model.markers().len();
    let m = model.markers().get(marker).ok_or(DynamicsError::Index { what: "marker", index: marker, len: nm })?;
    fill(model, data, m.joint, &m.point, out, 0, false);
    Ok(())
}

/// The stacked position Jacobians of all markers, (3·markers)×n: rows 3k..3k+3 are marker k's
/// (the IK Jacobian of the residual p_model − p_measured).
pub fn marker_jacobians<S: StorageMut<f64, Dyn, Dyn>>(
    model: &Model,
    data: &Data,
    out: &mut Matrix<f64, Dyn, Dyn, S>,
) -> Result<(), DynamicsError> {
    data.check(model)?;
    let nm = model.markers().len();
    check_out("marker Jacobians", out, 3 * nm, model.nv())?;
    for (k, m) in model.markers().iter().enumerate() {
        fill(model, data, m.joint, &m.point, out, 3 * k, false);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::{forward_kinematics, frames_forward_kinematics};
    use super::*;
    use crate::model::markers::MarkerSpec;
    use crate::model::urdf::load_str;
    use nalgebra::DMatrix;

    /// A branched 3-D model with tilted origins, a general axis and a side frame.
    const TREE: &str = r#"<robot name="tree"><link name="world"/>
      <joint name="w" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 1" rpy="-0.3 0.1 0.2"/></joint>
      <link name="base"/>
      <joint name="a1" type="revolute"><parent link="base"/><child link="a1l"/><origin xyz="0 0.2 0" rpy="0.1 -0.2 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="a1l"/>
      <joint name="a2" type="revolute"><parent link="a1l"/><child link="a2l"/><origin xyz="0 0 -0.3"/><axis xyz="0.3 -0.5 0.2"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="a2l"/>
      <joint name="a2s" type="fixed"><parent link="a1l"/><child link="side"/><origin xyz="0.02 0.01 -0.1" rpy="0.5 0.4 -0.2"/></joint>
      <link name="side"/>
      <joint name="b1" type="revolute"><parent link="base"/><child link="b1l"/><origin xyz="0 -0.2 0"/><axis xyz="-1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="b1l"/>
      <joint name="b2" type="revolute"><parent link="b1l"/><child link="b2l"/><origin xyz="0.1 0 -0.25" rpy="0 0.3 0"/><axis xyz="0 -1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="b2l"/></robot>"#;

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut m = load_str(TREE, "tree.urdf").unwrap();
        m.set_markers(&[
            MarkerSpec::new("ma", "a2l", [0.01, 0.02, -0.2]),
            MarkerSpec::new("mb", "side", [0.0, 0.03, 0.0]),
        ])
        .unwrap();
        let n = m.nq();
        let mut d = Data::new(&m);
        let q = [0.3, -0.8, 1.1, 0.4];
        let h = 1e-6;
        for (fname, pt) in [("a2l", Vector3::new(0.05, -0.02, 0.1)), ("side", Vector3::zeros()), ("b2l", Vector3::x())]
        {
            let f = m.frame_index(fname).unwrap();
            forward_kinematics(&m, &mut d, &q).unwrap();
            let mut j = DMatrix::zeros(6, n);
            point_jacobian(&m, &d, f, &pt, &mut j).unwrap();
            for c in 0..n {
                let mut qp = q;
                qp[c] += h;
                frames_forward_kinematics(&m, &mut d, &qp).unwrap();
                let (p1, r1) = (d.o_mf[f].transform_point(&pt), d.o_mf[f].rotation);
                qp[c] -= 2.0 * h;
                frames_forward_kinematics(&m, &mut d, &qp).unwrap();
                let (p0, r0) = (d.o_mf[f].transform_point(&pt), d.o_mf[f].rotation);
                let lin = (p1 - p0) / (2.0 * h);
                let w = (r1 - r0) / (2.0 * h) * ((r1 + r0) / 2.0).transpose();
                let ang = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
                for r in 0..3 {
                    assert!((j[(r, c)] - lin[r]).abs() < 1e-8, "{fname} lin ({r},{c})");
                    assert!((j[(3 + r, c)] - ang[r]).abs() < 1e-8, "{fname} ang ({r},{c})");
                }
            }
        }
        // marker Jacobians = linear rows of the point Jacobians, stacked
        forward_kinematics(&m, &mut d, &q).unwrap();
        let mut jm = DMatrix::zeros(6, n);
        marker_jacobians(&m, &d, &mut jm).unwrap();
        let mut j = DMatrix::zeros(6, n);
        point_jacobian(&m, &d, m.frame_index("a2l").unwrap(), &Vector3::new(0.01, 0.02, -0.2), &mut j).unwrap();
        assert!((jm.rows(0, 3) - j.rows(0, 3)).abs().max() < 1e-15);
        let mut j3 = DMatrix::from_element(3, n, 7.0);
        marker_jacobian(&m, &d, 1, &mut j3).unwrap();
        assert_eq!(j3, jm.rows(3, 3));
        // the side frame hangs from a1 only: a2 and the other arm's columns are zero
        assert!(j3.column(1).iter().chain(j3.column(2).iter()).chain(j3.column(3).iter()).all(|v| *v == 0.0));
        // into a view of a bigger matrix
        let mut big = DMatrix::zeros(10, n);
        point_position_jacobian(
            &m,
            &d,
            m.frame_index("a2l").unwrap(),
            &Vector3::new(0.01, 0.02, -0.2),
            &mut big.rows_mut(2, 3),
        )
        .unwrap();
        assert_eq!(big.rows(2, 3), jm.rows(0, 3));
        assert!(matches!(frame_jacobian(&m, &d, 0, &mut DMatrix::zeros(6, 3)), Err(DynamicsError::Shape { .. })));
    }
}
