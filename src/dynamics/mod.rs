//! Rigid-body algorithms on a [`Model`], Pinocchio-style: each reads the immutable model and
//! writes a [`Data`] workspace allocated once per model ([`Data::new`]); none allocates.
//!
//! | file | algorithm |
//! | --- | --- |
//! | [`kinematics`] | forward kinematics: joint and frame placements, marker positions, velocities |
//! | [`jacobian`] | world-aligned frame / point / marker Jacobians |
//! | [`rnea`] | inverse dynamics tau = M qdd + C qd + g − Jᵀ f_ext; gravity torques; nle |
//! | [`crba`] | joint-space mass matrix M(q) |
//! | [`aba`] | forward dynamics qdd = M⁻¹(tau + Jᵀ f_ext − C qd − g) |
//! | [`energy`] | kinetic and potential energy |
//!
//! # Spatial vectors
//!
//! Velocities and accelerations are [`Motion`]s, forces [`Force`]s: 6-vectors split in a linear
//! and an angular 3-vector, **linear first** (as in Pinocchio and the reference Jacobians). A
//! motion expressed in frame F at F's origin is (v, ω): v the velocity (m/s) of the body point at
//! F's origin, ω the angular velocity (rad/s), both in F's axes. A force in F is (f, n): f the
//! force (N), n the moment (N·m) about F's origin, in F's axes.
//!
//! Most per-joint quantities in [`Data`] are expressed in the **joint's own frame** (Pinocchio's
//! LOCAL convention); placements, world axes and marker positions are in the world frame.
//!
//! # External wrenches
//!
//! [`ExternalWrench`] is a force and moment applied **to** a body by its surroundings (the lever
//! on the hand), world-aligned, acting at a point fixed in a frame; this is Pinocchio's `fext`.
//! The equations of motion are M qdd + C qd + g = tau + Σ J_pᵀ [f; n] (J_p the world-aligned
//! Jacobian of the application point). A lever-force file gives the load the hand applies to
//! the handle: pass its negation.

pub mod aba;
pub mod crba;
pub mod energy;
pub mod jacobian;
pub mod kinematics;
pub mod rnea;

pub use aba::aba;
pub use crba::crba;
pub use energy::{kinetic_energy, mechanical_energy, potential_energy};
pub use jacobian::{frame_jacobian, marker_jacobian, marker_jacobians, point_jacobian, point_position_jacobian};
pub use kinematics::{
    forward_kinematics, forward_kinematics_velocity, frame_velocity_world, frames_forward_kinematics,
    update_frame_placements, update_marker_positions,
};
pub use rnea::{gravity_torques, nonlinear_effects, rnea};

use crate::model::{Model, Placement, SpatialInertia};
use crate::real::{Real, v3};
use nalgebra::{DMatrix, Matrix3, Vector3};
use std::fmt;

/// A spatial motion (velocity or acceleration): linear part first (m/s or m/s², of the body
/// point at the frame origin), then angular (rad/s or rad/s²), in the axes of the frame it is
/// expressed in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion<T = f64> {
    pub lin: Vector3<T>,
    pub ang: Vector3<T>,
}

/// A spatial force (wrench): force (N), then moment about the frame origin (N·m), in the axes of
/// the frame it is expressed in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Force<T = f64> {
    pub lin: Vector3<T>,
    pub ang: Vector3<T>,
}

impl<T: Real> Default for Motion<T> {
    #[inline(always)]
    fn default() -> Self {
        Motion::zero()
    }
}

impl<T: Real> Default for Force<T> {
    #[inline(always)]
    fn default() -> Self {
        Force::zero()
    }
}

impl<T: Real> Motion<T> {
    #[inline(always)]
    pub fn zero() -> Self {
        Motion { lin: Vector3::zeros(), ang: Vector3::zeros() }
    }

    /// Spatial cross product with a motion: self ×m m.
    #[inline(always)]
    pub fn cross_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion { lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang), ang: self.ang.cross(&m.ang) }
    }

    /// Spatial cross product with a force: self ×f f (the dual of ×m).
    #[inline(always)]
    pub fn cross_force(&self, f: &Force<T>) -> Force<T> {
        Force { lin: self.ang.cross(&f.lin), ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin) }
    }

    /// Power of a force on this motion, fᵀ v (W, or J for a momentum).
    #[inline(always)]
    pub fn dot(&self, f: &Force<T>) -> T {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }
}

impl<T: Real> Force<T> {
    #[inline(always)]
    pub fn zero() -> Self {
        Force { lin: Vector3::zeros(), ang: Vector3::zeros() }
    }
}

impl<T: Real> std::ops::Add for Force<T> {
    type Output = Force<T>;
    #[inline(always)]
    fn add(self, o: Force<T>) -> Force<T> {
        Force { lin: self.lin + o.lin, ang: self.ang + o.ang }
    }
}

impl<T: Real> std::ops::AddAssign for Force<T> {
    #[inline(always)]
    fn add_assign(&mut self, o: Force<T>) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}

impl<T: Real> std::ops::SubAssign for Force<T> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Force<T>) {
        self.lin -= o.lin;
        self.ang -= o.ang;
    }
}

impl<T: Real> std::ops::Add for Motion<T> {
    type Output = Motion<T>;
    #[inline(always)]
    fn add(self, o: Motion<T>) -> Motion<T> {
        Motion { lin: self.lin + o.lin, ang: self.ang + o.ang }
    }
}

impl<T: Real> Placement<T> {
    /// A motion given in B, expressed in A (self = aMb): ω' = Rω, v' = Rv + t × ω'.
    #[inline(always)]
    pub fn act_motion(&self, m: &Motion<T>) -> Motion<T> {
        let ang = self.rotation * m.ang;
        Motion { lin: self.rotation * m.lin + self.translation.cross(&ang), ang }
    }

    /// A motion given in A, expressed in B (self = aMb): ω' = Rᵀω, v' = Rᵀ(v − t × ω).
    #[inline(always)]
    pub fn act_inv_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            lin: self.rotation.tr_mul(&(m.lin - self.translation.cross(&m.ang))),
            ang: self.rotation.tr_mul(&m.ang),
        }
    }

    /// A force given in B, expressed in A (self = aMb): f' = Rf, n' = Rn + t × f'.
    #[inline(always)]
    pub fn act_force(&self, f: &Force<T>) -> Force<T> {
        let lin = self.rotation * f.lin;
        Force { lin, ang: self.rotation * f.ang + self.translation.cross(&lin) }
    }

    /// A force given in A, expressed in B (self = aMb): f' = Rᵀf, n' = Rᵀ(n − t × f).
    #[inline(always)]
    pub fn act_inv_force(&self, f: &Force<T>) -> Force<T> {
        Force {
            lin: self.rotation.tr_mul(&f.lin),
            ang: self.rotation.tr_mul(&(f.ang - self.translation.cross(&f.lin))),
        }
    }
}

impl SpatialInertia {
    /// Spatial momentum (or inertial force) of this body for a motion in the same frame:
    /// [m v − h × ω; I_o ω + h × v].
    #[inline(always)]
    pub fn mul_motion<T: Real>(&self, m: &Motion<T>) -> Force<T> {
        let h: Vector3<T> = v3(&self.first_moment);
        Force {
            lin: m.lin * T::c(self.mass) - h.cross(&m.ang),
            ang: crate::real::m3(&self.inertia) * m.ang + h.cross(&m.lin),
        }
    }
}

/// An articulated-body inertia (6×6 symmetric, acting on [v; ω]) in blocks:
/// `[[a, b], [bᵀ, c]]`, a and c symmetric; units kg, kg·m, kg·m².
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArticulatedInertia<T = f64> {
    pub a: Matrix3<T>,
    pub b: Matrix3<T>,
    pub c: Matrix3<T>,
}

impl<T: Real> Default for ArticulatedInertia<T> {
    #[inline(always)]
    fn default() -> Self {
        ArticulatedInertia { a: Matrix3::zeros(), b: Matrix3::zeros(), c: Matrix3::zeros() }
    }
}

impl<T: Real> ArticulatedInertia<T> {
    /// The 6×6 matrix of a rigid body: [[m E, −[h]×], [[h]×, I_o]].
    #[inline(always)]
    pub fn from_rigid(y: &SpatialInertia) -> Self {
        let h = &y.first_moment;
        let b = Matrix3::new(0.0, h.z, -h.y, -h.z, 0.0, h.x, h.y, -h.x, 0.0);
        ArticulatedInertia {
            a: Matrix3::from_diagonal_element(T::c(y.mass)),
            b: crate::real::m3(&b),
            c: crate::real::m3(&y.inertia),
        }
    }

    /// Force for a motion: [a v + b ω; bᵀ v + c ω].
    #[inline(always)]
    pub fn mul_motion(&self, m: &Motion<T>) -> Force<T> {
        Force { lin: self.a * m.lin + self.b * m.ang, ang: self.b.tr_mul(&m.lin) + self.c * m.ang }
    }

    /// The inertia expressed in A, given x = aMb (B = its current frame): X_f I X_fᵀ.
    #[inline(always)]
    pub fn transformed(&self, x: &Placement<T>) -> ArticulatedInertia<T> {
        let r = &x.rotation;
        let a = r * self.a * r.transpose();
        let b = r * self.b * r.transpose();
        let c = r * self.c * r.transpose();
        translate_blocks(&a, &b, &c, &x.translation)
    }
}

impl<T: Real> std::ops::AddAssign for ArticulatedInertia<T> {
    #[inline(always)]
    fn add_assign(&mut self, o: ArticulatedInertia<T>) {
        // element by element, as nalgebra's `+=` (written out: it is not inlined for lanes)
        for (m, n) in [(&mut self.a, &o.a), (&mut self.b, &o.b), (&mut self.c, &o.c)] {
            for (x, y) in m.iter_mut().zip(n.iter()) {
                *x += *y;
            }
        }
    }
}

/// Shift of an articulated inertia (blocks already rotated into A's axes) from the origin of B
/// (at t in A) to A's origin: with T = [t]×, b' = b + (T a)ᵀ, c' = c + T b' + (T b)ᵀ.
#[inline(always)]
pub(crate) fn translate_blocks<T: Real>(
    a: &Matrix3<T>,
    b: &Matrix3<T>,
    c: &Matrix3<T>,
    t: &Vector3<T>,
) -> ArticulatedInertia<T> {
    let ta = cross_cols(t, a);
    let b2 = b + ta.transpose();
    let tb = cross_cols(t, b);
    let tb2 = cross_cols(t, &b2);
    let c2 = c + tb2 + tb.transpose();
    ArticulatedInertia { a: *a, b: b2, c: c2 }
}

/// [t]× · m, column by column.
#[inline(always)]
pub(crate) fn cross_cols<T: Real>(t: &Vector3<T>, m: &Matrix3<T>) -> Matrix3<T> {
    let c0 = t.cross(&m.column(0).into_owned());
    let c1 = t.cross(&m.column(1).into_owned());
    let c2 = t.cross(&m.column(2).into_owned());
    Matrix3::from_columns(&[c0, c1, c2])
}

/// A wrench applied to a body by its surroundings (see the module docs for the sign):
/// `force` (N) and `moment` (N·m, about the application point), both in world axes, acting at
/// the point `point` given in frame `frame`'s axes relative to its origin (m; zero = the frame
/// origin). A wrench on a frame fixed to the world does nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalWrench<T = f64> {
    pub frame: usize,
    pub point: Vector3<T>,
    pub force: Vector3<T>,
    pub moment: Vector3<T>,
}

impl ExternalWrench {
    /// A wrench at a frame's origin.
    pub fn at_frame(frame: usize, force: Vector3<f64>, moment: Vector3<f64>) -> Self {
        ExternalWrench { frame, point: Vector3::zeros(), force, moment }
    }

    /// A wrench at a model marker (e.g. the grip point), None if there is no such marker.
    pub fn at_marker(model: &Model, marker: usize, force: Vector3<f64>, moment: Vector3<f64>) -> Option<Self> {
        let m = model.markers().get(marker)?;
        Some(ExternalWrench { frame: m.frame, point: m.offset, force, moment })
    }
}

/// Wrong sizes or indices passed to an algorithm.
#[derive(Debug, Clone, PartialEq)]
pub enum DynamicsError {
    /// A vector argument has the wrong length.
    Length { what: &'static str, expected: usize, got: usize },
    /// An output matrix has the wrong shape.
    Shape { what: &'static str, expected: (usize, usize), got: (usize, usize) },
    /// A frame or marker index out of range.
    Index { what: &'static str, index: usize, len: usize },
    /// The Data was made for another model.
    DataMismatch { model_joints: usize, model_frames: usize, data_joints: usize, data_frames: usize },
}

impl fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DynamicsError::Length { what, expected, got } => {
                write!(f, "{what} has {got} entries, the model needs {expected}")
            }
            DynamicsError::Shape { what, expected, got } => {
                write!(f, "{what} is {}x{}, expected {}x{}", got.0, got.1, expected.0, expected.1)
            }
            DynamicsError::Index { what, index, len } => {
                write!(f, "{what} index {index} out of range (the model has {len})")
            }
            DynamicsError::DataMismatch { model_joints, model_frames, data_joints, data_frames } => write!(
                f,
                "Data was made for another model ({data_joints} joints, {data_frames} frames; \
                 this model has {model_joints} joints, {model_frames} frames)"
            ),
        }
    }
}

impl std::error::Error for DynamicsError {}

/// The workspace of the algorithms, sized for one model (allocate once with [`Data::new`]).
/// Index i is a joint (q order), k a frame, m a marker. Which algorithm fills what is said on
/// each field; a field is valid only after the algorithm that fills it ran on the current q.
#[derive(Clone, Debug)]
pub struct Data<T = f64> {
    /// Placement of joint i's frame in its parent joint's frame (or the world), at q ("liMi").
    /// All algorithms.
    pub li_mi: Vec<Placement<T>>,
    /// Placement of joint i's frame in the world ("oMi"). Kinematics, energy, RNEA/ABA with
    /// external wrenches.
    pub o_mi: Vec<Placement<T>>,
    /// Placement of frame k in the world ("oMf"). [`update_frame_placements`].
    pub o_mf: Vec<Placement<T>>,
    /// Joint i's unit axis in world axes. Kinematics.
    pub axis_world: Vec<Vector3<T>>,
    /// World position of marker m (m). [`update_marker_positions`].
    pub marker_world: Vec<Vector3<T>>,
    /// Spatial velocity of body i in its joint frame (m/s, rad/s). Kinematics with qd, RNEA,
    /// ABA, kinetic energy.
    pub v: Vec<Motion<T>>,
    /// Spatial acceleration of body i in its joint frame, gravity included as a fictitious
    /// upward acceleration of the world (a_world = −g) (m/s², rad/s²). RNEA, ABA.
    pub a: Vec<Motion<T>>,
    /// RNEA: spatial force transmitted from the parent to body i through joint i, in joint frame i
    /// (N, N·m). ABA pass 1–2: the articulated bias force p_i.
    pub f: Vec<Force<T>>,
    /// External wrenches summed per body, in joint frame i (N, N·m about the joint origin).
    pub fext: Vec<Force<T>>,
    /// CRBA: composite rigid-body inertia of the subtree of joint i, in joint frame i.
    pub ycrb: Vec<SpatialInertia>,
    /// CRBA scratch: the force Ycrb_c S_c of the joint at position p of the model's joint order,
    /// carried up its chain of ancestors.
    pub(crate) fcrb: Vec<Force>,
    /// CRBA scratch: subtree sizes and which forces need their linear parts (see crba.rs).
    pub(crate) crba: Vec<crba::CrbaJoint>,
    /// ABA: articulated-body inertia of the subtree of joint i, in joint frame i.
    pub ia: Vec<ArticulatedInertia<T>>,
    /// ABA: velocity-product acceleration c_i = v_i ×m (S_i qd_i), joint frame i.
    pub c: Vec<Motion<T>>,
    /// ABA: U_i = IA_i S_i (force, joint frame i).
    pub u_force: Vec<Force<T>>,
    /// ABA: 1 / D_i, D_i = S_iᵀ IA_i S_i (1/(kg·m²)).
    pub d_inv: Vec<T>,
    /// ABA: u_i = tau_i − S_iᵀ p_i (N·m).
    pub u: Vec<T>,
    /// RNEA output: joint torques (N·m).
    pub tau: Vec<T>,
    /// Nonlinear effects C(q, qd) qd + g(q) (N·m). [`nonlinear_effects`].
    pub nle: Vec<T>,
    /// Generalized gravity g(q) (N·m). [`gravity_torques`].
    pub g: Vec<T>,
    /// ABA output: joint accelerations (rad/s²).
    pub qdd: Vec<T>,
    /// CRBA output: joint-space mass matrix M(q), n×n symmetric (kg·m²).
    pub m: DMatrix<T>,
    /// (sign·sin q_i, cos q_i) of the last q, for the joint transforms (see kinematics.rs).
    pub(crate) sc: Vec<[T; 2]>,
}

impl<T: Real> Data<T> {
    /// Allocates the workspace for `model` (the only allocation of the algorithms); `Data<f64>`
    /// for one state, `Data<F64x4>` for a lane batch ([`crate::real`]).
    pub fn new(model: &Model) -> Data<T> {
        let n = model.nq();
        let nf = model.frames().len();
        let nm = model.markers().len();
        Data {
            li_mi: vec![Placement::identity(); n],
            o_mi: vec![Placement::identity(); n],
            o_mf: vec![Placement::identity(); nf],
            axis_world: vec![Vector3::zeros(); n],
            marker_world: vec![Vector3::zeros(); nm],
            v: vec![Motion::zero(); n],
            a: vec![Motion::zero(); n],
            f: vec![Force::zero(); n],
            fext: vec![Force::zero(); n],
            ycrb: vec![SpatialInertia::zero(); n],
            fcrb: vec![Force::zero(); n],
            crba: vec![crba::CrbaJoint::default(); n],
            ia: vec![ArticulatedInertia::default(); n],
            c: vec![Motion::zero(); n],
            u_force: vec![Force::zero(); n],
            d_inv: vec![T::zero(); n],
            u: vec![T::zero(); n],
            tau: vec![T::zero(); n],
            nle: vec![T::zero(); n],
            g: vec![T::zero(); n],
            qdd: vec![T::zero(); n],
            m: DMatrix::zeros(n, n),
            sc: vec![[T::zero(), T::one()]; n],
        }
    }

    /// Checks that this Data fits `model` (same joint, frame and marker counts).
    pub(crate) fn check(&self, model: &Model) -> Result<(), DynamicsError> {
        let (n, nf) = (model.nq(), model.frames().len());
        if self.li_mi.len() != n
            || self.o_mf.len() != nf
            || self.marker_world.len() != model.markers().len()
            || self.m.nrows() != n
        {
            return Err(DynamicsError::DataMismatch {
                model_joints: n,
                model_frames: nf,
                data_joints: self.li_mi.len(),
                data_frames: self.o_mf.len(),
            });
        }
        Ok(())
    }
}

/// Checks a vector argument's length.
#[inline(always)]
pub(crate) fn check_len<T>(what: &'static str, v: &[T], n: usize) -> Result<(), DynamicsError> {
    if v.len() != n { Err(DynamicsError::Length { what, expected: n, got: v.len() }) } else { Ok(()) }
}

/// Checks the frame indices of external wrenches.
pub(crate) fn check_wrenches<T>(model: &Model, fext: &[ExternalWrench<T>]) -> Result<(), DynamicsError> {
    let nf = model.frames().len();
    match fext.iter().find(|w| w.frame >= nf) {
        Some(w) => Err(DynamicsError::Index { what: "external wrench frame", index: w.frame, len: nf }),
        None => Ok(()),
    }
}

/// Sums external wrenches into `data.fext` (joint frames, about the joint origins). Needs the
/// world rotations `data.o_mi[i].rotation` of the current q.
#[inline(always)]
pub(crate) fn accumulate_wrenches<T: Real>(model: &Model, data: &mut Data<T>, fext: &[ExternalWrench<T>]) {
    for f in data.fext.iter_mut() {
        *f = Force::zero();
    }
    let frames = model.frames();
    for w in fext {
        let Some(fr) = frames.get(w.frame) else { continue };
        let Some(j) = fr.parent else { continue };
        let (Some(x), Some(acc)) = (data.o_mi.get(j), data.fext.get_mut(j)) else { continue };
        let p = fr.placement.rotation.map(T::c) * w.point + v3(&fr.placement.translation);
        let fl = x.rotation.tr_mul(&w.force);
        let nl = x.rotation.tr_mul(&w.moment) + p.cross(&fl);
        acc.lin += fl;
        acc.ang += nl;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    fn m6(i: &ArticulatedInertia) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&i.a);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&i.b);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&i.b.transpose());
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&i.c);
        m
    }

    fn xf(x: &Placement) -> Matrix6<f64> {
        // force transform [[R, 0], [[t]× R, R]]
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&x.rotation);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&x.rotation);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(crate::model::skew(&x.translation) * x.rotation));
        m
    }

    #[test]
    fn transforms_agree_with_6x6_matrices() {
        let x = Placement::from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -0.7, 1.1]);
        let y = SpatialInertia::from_com(
            1.7,
            Vector3::new(0.05, -0.1, 0.2),
            Matrix3::new(0.03, 0.001, -0.002, 0.001, 0.02, 0.003, -0.002, 0.003, 0.01),
        );
        let ia = ArticulatedInertia::from_rigid(&y);
        let m = Motion { lin: Vector3::new(0.3, -1.2, 0.7), ang: Vector3::new(-0.4, 0.9, 2.0) };
        let v6 = Vector6::new(m.lin.x, m.lin.y, m.lin.z, m.ang.x, m.ang.y, m.ang.z);
        // rigid and articulated products agree
        let f1 = y.mul_motion(&m);
        let f2 = m6(&ia) * v6;
        assert!((Vector6::new(f1.lin.x, f1.lin.y, f1.lin.z, f1.ang.x, f1.ang.y, f1.ang.z) - f2).norm() < 1e-15);
        // X_f I X_fᵀ for both the rigid transform and the block transform
        let big = xf(&x) * m6(&ia) * xf(&x).transpose();
        let blocks = m6(&ia.transformed(&x));
        let rigid = m6(&ArticulatedInertia::from_rigid(&y.transformed(&x)));
        assert!((big - blocks).abs().max() < 1e-14, "{}", (big - blocks).abs().max());
        assert!((big - rigid).abs().max() < 1e-14);
        // motion/force actions are inverse to each other and dual (power is invariant)
        let f = Force { lin: Vector3::new(1.0, 2.0, -3.0), ang: Vector3::new(0.5, -0.2, 0.1) };
        let mb = x.act_inv_motion(&x.act_motion(&m));
        assert!((mb.lin - m.lin).norm() < 1e-14 && (mb.ang - m.ang).norm() < 1e-14);
        let fb = x.act_inv_force(&x.act_force(&f));
        assert!((fb.lin - f.lin).norm() < 1e-14 && (fb.ang - f.ang).norm() < 1e-14);
        assert!((x.act_motion(&m).dot(&x.act_force(&f)) - m.dot(&f)).abs() < 1e-14);
    }
}

/// Small models with equations of motion derived by hand, for the algorithms' unit tests.
#[cfg(test)]
pub(crate) mod test_models {
    /// Gravity magnitude of the test models (m/s², along −z: the model default).
    pub const G: f64 = 9.81;

    /// A point mass `m` (kg) on a massless rod of length `l` (m) about the horizontal axis +y
    /// through the world origin, hanging along −z at θ = 0.
    pub fn pendulum(m: f64, l: f64) -> String {
        format!(
            r#"<robot name="pendulum"><link name="world"/>
  <joint name="j1" type="revolute"><parent link="world"/><child link="l1"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3.2" upper="3.2" effort="100" velocity="10"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 {}"/><mass value="{m}"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"#,
            -l
        )
    }

    /// Two point masses on massless rods, both joints about +y, θ2 relative to link 1.
    pub fn double_pendulum(m1: f64, l1: f64, m2: f64, l2: f64) -> String {
        format!(
            r#"<robot name="double_pendulum"><link name="world"/>
  <joint name="j1" type="revolute"><parent link="world"/><child link="l1"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3.2" upper="3.2" effort="100" velocity="10"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 {nl1}"/><mass value="{m1}"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 {nl1}"/><axis xyz="0 1 0"/><limit lower="-3.2" upper="3.2" effort="100" velocity="10"/></joint>
  <link name="l2"><inertial><origin xyz="0 0 {nl2}"/><mass value="{m2}"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"#,
            nl1 = -l1,
            nl2 = -l2
        )
    }

    /// Hand-derived equations of motion of [`double_pendulum`]: (M, C(q,qd) qd, g).
    ///
    /// A rotation by θ about +y takes (0, 0, −l) to (−l sin θ, 0, −l cos θ), so with
    /// θ12 = θ1 + θ2 the masses are at
    ///   p1 = (−l1 s1, −l1 c1),  p2 = p1 + (−l2 s12, −l2 c12)   (x, z),
    /// T = ½ m1 l1² θ̇1² + ½ m2 [l1² θ̇1² + l2² (θ̇1+θ̇2)² + 2 l1 l2 c2 θ̇1 (θ̇1+θ̇2)],
    /// V = −m1 G l1 c1 − m2 G (l1 c1 + l2 c12).
    /// Lagrange's equations give M q̈ + C q̇ + g = τ with
    ///   M11 = (m1+m2) l1² + m2 l2² + 2 m2 l1 l2 c2,  M12 = M21 = m2 l2² + m2 l1 l2 c2,  M22 = m2 l2²,
    ///   with h = m2 l1 l2 s2 (Christoffel symbols of M, which depends on θ2 only):
    ///   (C q̇)1 = −h (2 θ̇1 θ̇2 + θ̇2²),  (C q̇)2 = h θ̇1²,
    ///   g1 = (m1+m2) G l1 s1 + m2 G l2 s12,  g2 = m2 G l2 s12.
    pub fn double_pendulum_eom(
        m1: f64,
        l1: f64,
        m2: f64,
        l2: f64,
        q: [f64; 2],
        qd: [f64; 2],
    ) -> ([[f64; 2]; 2], [f64; 2], [f64; 2]) {
        let (s1, c2, s2, s12) = (q[0].sin(), q[1].cos(), q[1].sin(), (q[0] + q[1]).sin());
        let m11 = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * m2 * l1 * l2 * c2;
        let m12 = m2 * l2 * l2 + m2 * l1 * l2 * c2;
        let m22 = m2 * l2 * l2;
        let h = m2 * l1 * l2 * s2;
        let c = [-h * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]), h * qd[0] * qd[0]];
        let g = [(m1 + m2) * G * l1 * s1 + m2 * G * l2 * s12, m2 * G * l2 * s12];
        ([[m11, m12], [m12, m22]], c, g)
    }

    /// Hand-derived energies of [`double_pendulum`]: (T, V) in J (V = 0 at the pivot height).
    pub fn double_pendulum_energy(m1: f64, l1: f64, m2: f64, l2: f64, q: [f64; 2], qd: [f64; 2]) -> (f64, f64) {
        let (c1, c2, c12) = (q[0].cos(), q[1].cos(), (q[0] + q[1]).cos());
        let w12 = qd[0] + qd[1];
        let t = 0.5 * m1 * l1 * l1 * qd[0] * qd[0]
            + 0.5 * m2 * (l1 * l1 * qd[0] * qd[0] + l2 * l2 * w12 * w12 + 2.0 * l1 * l2 * c2 * qd[0] * w12);
        let v = -m1 * G * l1 * c1 - m2 * G * (l1 * c1 + l2 * c12);
        (t, v)
    }
}
