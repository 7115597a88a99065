//! The rigid-body model of propel: two 7-DOF human arms on a thorax welded to the world,
//! Pinocchio-style. A [`Model`] is immutable once built (topology, joint placements and axes,
//! inertias, frames, markers, gravity); the mutable work buffers live in
//! [`crate::dynamics::Data`], allocated once per model, and the algorithms (forward kinematics,
//! Jacobians, RNEA, CRBA, ABA, energy) read the one and write the other without allocating.
//!
//! # Conventions
//!
//! * Units SI: m, kg, kg·m², rad, s; gravity in m/s².
//! * **Joints** are revolute, one degree of freedom each, numbered in the order of the URDF's
//!   `<joint>` elements with fixed joints skipped (so q, qd, qdd, tau are in that order). The
//!   model is a tree: every joint has a parent joint or `None` (attached to the world, directly
//!   or through fixed joints). The numbering need not be topological; the algorithms walk the
//!   tree in a topological order of their own.
//! * **Joint frame**: joint i's frame is its child link's frame. At q = 0 it sits at
//!   [`Joint::placement`] in its parent joint's frame (or in the world frame for a root joint);
//!   at q it sits at `placement · Rot(axis, q)`: the rotation is about [`Joint::axis`], a unit
//!   vector in the joint frame, and positive q turns the child counter-clockwise about it.
//!   Fixed joints are folded in: a revolute joint below a chain of fixed joints gets the
//!   product of their origins in its placement.
//! * **Body inertia**: [`Joint::inertia`] is the body that moves with joint i: its child link plus
//!   every link welded to it by fixed joints, expressed in the joint frame as a
//!   [`SpatialInertia`]: mass m (kg), first moment h = m·c (kg·m, c = centre of mass in the joint
//!   frame) and the rotational inertia **about the joint frame origin** in joint axes (kg·m²);
//!   [`SpatialInertia::com`] and [`SpatialInertia::inertia_com`] give the centre of mass and the
//!   inertia about it. Links welded to the world (the thorax) carry no dynamics: their mass is
//!   kept only for [`Model::total_mass_all_links`].
//! * **Frames**: every URDF link is a named [`Frame`] with a parent joint (or `None` = fixed to
//!   the world) and a fixed placement in that joint's frame (identity for a joint's own child).
//! * **Markers**: points fixed in a link (see [`markers`]), resolved to a frame, a joint and a
//!   point in that joint's frame.
//! * **Gravity**: a 3-vector in the model's world frame (the URDF root link's frame), m/s²;
//!   `(0, 0, -9.81)` by default (the reference URDFs are Z up), settable with
//!   [`Model::set_gravity`] (propel's ISB models use `(0, -9.81, 0)`).
//!
//! # The shoulder singularity (policy)
//!
//! The shoulder is the Y-X-Y Euler chain of Holzbaur et al. (2005) (elevation plane, elevation,
//! axial rotation; it reads Z-X-Z in the Z-up reference URDFs). At `shoulder_elv` = 0 (arm
//! hanging along the trunk) the plane and rotation axes coincide: the Jacobians lose a column's
//! worth of rank and the mass matrix M(q) is singular (two equal columns); near it cond(M)
//! grows like 1/elv² and the accelerations ABA returns for a fixed torque grow without bound.
//! The model itself stays exact there (CRBA, RNEA, Jacobians are finite and correct at
//! elv = 0; only M⁻¹ does not exist). The policy for the solvers that use it:
//!
//! * optimisers and the simulator keep a joint-limit margin away from elv = 0
//!   (elv ≥ 1° = 0.01745 rad by default), so forward dynamics never inverts a singular M;
//! * inverse kinematics regularises its normal equations (Levenberg–Marquardt damping
//!   λ·diag(JᵀJ) plus a small constant), so a hanging arm gives a finite, smallest-change step
//!   in the plane/rotation pair instead of a blow-up;
//! * inverse dynamics (RNEA) needs no inverse and is used as is.

pub mod markers;
pub mod osim;
pub mod urdf;

use crate::real::Real;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

/// A rigid transform, SE(3): a point p given in frame B has coordinates
/// `rotation · p + translation` in frame A (this is the placement of B in A, "aMb").
/// The columns of `rotation` are B's axes in A's coordinates; `translation` is B's origin in
/// A (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement<T = f64> {
    pub rotation: Matrix3<T>,
    pub translation: Vector3<T>,
}

impl<T: Real> Default for Placement<T> {
    fn default() -> Self {
        Placement::identity()
    }
}

impl Placement {
    /// A pure translation (m).
    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Placement { rotation: Matrix3::identity(), translation }
    }

    /// The placement of a URDF `<origin xyz rpy>` (xyz in m, rpy in rad, fixed-axis angles:
    /// R = Rz(yaw)·Ry(pitch)·Rx(roll)), see [`rpy_to_matrix`].
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Placement { rotation: rpy_to_matrix(rpy), translation: Vector3::new(xyz[0], xyz[1], xyz[2]) }
    }
}

/// Over `f64` or a lane batch ([`crate::real`]).
impl<T: Real> Placement<T> {
    /// The identity transform.
    pub fn identity() -> Self {
        Placement { rotation: Matrix3::identity(), translation: Vector3::zeros() }
    }

    pub fn new(rotation: Matrix3<T>, translation: Vector3<T>) -> Self {
        Placement { rotation, translation }
    }

    /// `self · other`: if self = aMb and other = bMc, the result is aMc.
    #[inline(always)]
    pub fn compose(&self, other: &Placement<T>) -> Placement<T> {
        Placement {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The inverse: if self = aMb, the result is bMa.
    #[inline(always)]
    pub fn inverse(&self) -> Placement<T> {
        let rt = self.rotation.transpose();
        Placement { rotation: rt, translation: -(rt * self.translation) }
    }

    /// Coordinates in A of a point given in B (m).
    #[inline(always)]
    pub fn transform_point(&self, p: &Vector3<T>) -> Vector3<T> {
        self.rotation * p + self.translation
    }

    /// Coordinates in B of a point given in A (m).
    #[inline(always)]
    pub fn inverse_transform_point(&self, p: &Vector3<T>) -> Vector3<T> {
        self.rotation.tr_mul(&(p - self.translation))
    }
}

/// Rotation matrix of URDF roll-pitch-yaw angles (rad), fixed axes: R = Rz(yaw)·Ry(pitch)·Rx(roll).
///
/// Computed the way urdfdom (and so Pinocchio's URDF reader) does: rpy to a unit quaternion,
/// normalised, then to a matrix. The result equals Rz·Ry·Rx to rounding, and reproduces
/// Pinocchio's placements to the last bit in the reference files (e.g. cos(-π/2) comes out as
/// 2.2e-16, as there).
pub fn rpy_to_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    let (sp, cp) = (rpy[0] / 2.0).sin_cos();
    let (st, ct) = (rpy[1] / 2.0).sin_cos();
    let (ss, cs) = (rpy[2] / 2.0).sin_cos();
    let mut x = sp * ct * cs - cp * st * ss;
    let mut y = cp * st * cs + sp * ct * ss;
    let mut z = cp * ct * ss - sp * st * cs;
    let mut w = cp * ct * cs + sp * st * ss;
    let n = (x * x + y * y + z * z + w * w).sqrt();
    if n > 0.0 && n.is_finite() {
        x /= n;
        y /= n;
        z /= n;
        w /= n;
    } else {
        (x, y, z, w) = (0.0, 0.0, 0.0, 1.0);
    }
    quaternion_to_matrix(x, y, z, w)
}

/// Rotation matrix of a unit quaternion (x, y, z, w), in Eigen's arithmetic order.
fn quaternion_to_matrix(x: f64, y: f64, z: f64, w: f64) -> Matrix3<f64> {
    let (tx, ty, tz) = (2.0 * x, 2.0 * y, 2.0 * z);
    let (twx, twy, twz) = (tx * w, ty * w, tz * w);
    let (txx, txy, txz) = (tx * x, ty * x, tz * x);
    let (tyy, tyz, tzz) = (ty * y, tz * y, tz * z);
    Matrix3::new(
        1.0 - (tyy + tzz),
        txy - twz,
        txz + twy,
        txy + twz,
        1.0 - (txx + tzz),
        tyz - twx,
        txz - twy,
        tyz + twx,
        1.0 - (txx + tyy),
    )
}

/// Rotation by `angle` (rad) about the unit vector `axis` (Rodrigues):
/// R = cos·E + sin·[axis]× + (1 − cos)·axis·axisᵀ.
pub fn axis_angle_matrix(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    rodrigues(axis, s, c)
}

#[inline(always)]
pub(crate) fn rodrigues<T: Real>(a: &Vector3<f64>, s: T, c: T) -> Matrix3<T> {
    let c1 = T::c(1.0) - c;
    let (x, y, z) = (T::c(a.x), T::c(a.y), T::c(a.z));
    let (c1x, c1y, c1z) = (c1 * x, c1 * y, c1 * z);
    Matrix3::new(
        c1x * x + c,
        c1x * y - s * z,
        c1x * z + s * y,
        c1x * y + s * z,
        c1y * y + c,
        c1y * z - s * x,
        c1x * z - s * y,
        c1y * z + s * x,
        c1z * z + c,
    )
}

/// Cross-product matrix: `skew(a) · b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The inertia of a rigid body, expressed in some frame F.
///
/// * `mass`: m (kg);
/// * `first_moment`: h = m·c (kg·m), c = centre of mass in F (m);
/// * `inertia`: the rotational inertia **about F's origin**, in F's axes (kg·m²):
///   I_o = I_c + m(|c|²E − c cᵀ), with I_c the inertia about the centre of mass.
///
/// This (m, h, I_o) form adds linearly (composite bodies are sums) and handles m = 0.
/// As a 6×6 matrix acting on a spatial velocity [v; ω] (linear first, at F's origin) it is
/// `[[m E, −[h]×], [[h]×, I_o]]` and gives the spatial momentum [p; L_o].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    pub mass: f64,
    pub first_moment: Vector3<f64>,
    pub inertia: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        SpatialInertia::zero()
    }
}

impl SpatialInertia {
    /// No mass.
    pub fn zero() -> Self {
        SpatialInertia { mass: 0.0, first_moment: Vector3::zeros(), inertia: Matrix3::zeros() }
    }

    /// From the mass (kg), the centre of mass c (m, in F) and the inertia about the centre of
    /// mass in F's axes (kg·m²).
    pub fn from_com(mass: f64, com: Vector3<f64>, inertia_com: Matrix3<f64>) -> Self {
        let io = inertia_com + (Matrix3::identity() * com.norm_squared() - com * com.transpose()) * mass;
        SpatialInertia { mass, first_moment: com * mass, inertia: io }
    }

    /// A point mass m (kg) at c (m).
    pub fn point_mass(mass: f64, com: Vector3<f64>) -> Self {
        SpatialInertia::from_com(mass, com, Matrix3::zeros())
    }

    /// Centre of mass in F (m); the origin for a massless body.
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 { self.first_moment / self.mass } else { Vector3::zeros() }
    }

    /// Rotational inertia about the centre of mass, in F's axes (kg·m²).
    pub fn inertia_com(&self) -> Matrix3<f64> {
        let c = self.com();
        self.inertia - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * self.mass
    }

    /// The same body expressed in frame A, given `x` = the placement of F in A (aMf).
    #[inline(always)]
    pub fn transformed(&self, x: &Placement) -> SpatialInertia {
        let r = &x.rotation;
        SpatialInertia {
            mass: self.mass,
            first_moment: r * self.first_moment,
            inertia: r * self.inertia * r.transpose(),
        }
        .shifted(&x.translation)
    }

    /// The same body in a frame with the same axes whose origin is at −t (i.e. F's origin is
    /// at t in the new frame): parallel-axis shift of the inertia, h' = h + m t.
    #[inline(always)]
    pub fn shifted(&self, t: &Vector3<f64>) -> SpatialInertia {
        // I' = I + m(|c+t|²−|c|²)E − m((c+t)(c+t)ᵀ − c cᵀ) with h = m c; writing w = h + m t/2
        // this is I + 2(w·t)E − (w tᵀ + t wᵀ)
        let m = self.mass;
        let w = self.first_moment + t * (0.5 * m);
        let d = 2.0 * w.dot(t);
        let i = &self.inertia;
        let (xx, yy, zz) = (i.m11 + d - 2.0 * w.x * t.x, i.m22 + d - 2.0 * w.y * t.y, i.m33 + d - 2.0 * w.z * t.z);
        let xy = i.m12 - (w.x * t.y + t.x * w.y);
        let xz = i.m13 - (w.x * t.z + t.x * w.z);
        let yz = i.m23 - (w.y * t.z + t.y * w.z);
        SpatialInertia {
            mass: m,
            first_moment: self.first_moment + t * m,
            inertia: Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz),
        }
    }
}

impl std::ops::Add for SpatialInertia {
    type Output = SpatialInertia;
    fn add(self, o: SpatialInertia) -> SpatialInertia {
        SpatialInertia {
            mass: self.mass + o.mass,
            first_moment: self.first_moment + o.first_moment,
            inertia: self.inertia + o.inertia,
        }
    }
}

impl std::ops::AddAssign for SpatialInertia {
    fn add_assign(&mut self, o: SpatialInertia) {
        self.mass += o.mass;
        self.first_moment += o.first_moment;
        self.inertia += o.inertia;
    }
}

/// Joint limits from the URDF `<limit>`: position (rad), effort (N·m), velocity (rad/s).
/// Continuous joints have ±∞ position limits. Stored only; no algorithm clamps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
}

/// One revolute joint and the body it moves (see the module docs for frames and units).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The URDF joint name.
    pub name: String,
    /// The URDF child link name (the joint frame is this link's frame).
    pub link: String,
    /// Parent joint index; `None` = attached to the world (directly or through fixed joints).
    pub parent: Option<usize>,
    /// Placement of this joint's frame in the parent joint's frame (or the world) at q = 0.
    pub placement: Placement,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    pub limits: JointLimits,
    /// The body moved by this joint (child link + links welded to it), in the joint frame.
    pub inertia: SpatialInertia,
}

/// A named frame fixed in a body: every URDF link is one.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub name: String,
    /// Joint whose body carries the frame; `None` = fixed to the world.
    pub parent: Option<usize>,
    /// Placement of the frame in the parent joint's frame (or the world frame), fixed.
    pub placement: Placement,
}

/// A marker resolved against the model: a point fixed in a link.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    pub name: String,
    /// The link (frame) it is fixed in.
    pub link: String,
    /// Frame index of that link.
    pub frame: usize,
    /// Joint carrying the link (`None` = fixed to the world).
    pub joint: Option<usize>,
    /// Position in the link frame (m), as written in the marker file.
    pub offset: Vector3<f64>,
    /// The same point in the joint frame (or the world frame when `joint` is `None`) (m).
    pub point: Vector3<f64>,
    /// Weight in inverse kinematics (dimensionless, ≥ 0).
    pub weight: f64,
}

/// How a joint's rotation is computed (an axis along ± a coordinate axis needs no Rodrigues).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum AxisKind {
    /// ± unit x, y or z: (coordinate index, sign)
    Aligned(usize, f64),
    General,
}

/// The compact per-joint data the algorithms read (built from [`Joint`] by [`Model::new`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct JointKin {
    pub parent: Option<usize>,
    pub placement: Placement,
    /// placement.rotation == E exactly
    pub rot_identity: bool,
    pub axis: Vector3<f64>,
    pub kind: AxisKind,
    /// Some(k) when the axis is ± e_k and the placement has no rotation: the joint transform is
    /// then an elementary rotation about k (by sign·q) after the placement's translation.
    pub fast: Option<usize>,
    /// placement.translation != 0
    pub has_translation: bool,
    /// The body has no mass and no inertia.
    pub massless: bool,
    pub body: SpatialInertia,
}

/// The immutable rigid-body model (see the module docs).
#[derive(Clone, Debug)]
pub struct Model {
    name: String,
    joints: Vec<Joint>,
    frames: Vec<Frame>,
    markers: Vec<Marker>,
    gravity: Vector3<f64>,
    fixed_mass: f64,
    pub(crate) kin: Vec<JointKin>,
    /// A topological order of the joints (every parent before its children).
    pub(crate) order: Vec<usize>,
    joint_index: HashMap<String, usize>,
    frame_index: HashMap<String, usize>,
}

/// Default gravity, m/s², for the Z-up reference URDFs.
pub const GRAVITY_Z_UP: [f64; 3] = [0.0, 0.0, -9.81];
/// Gravity in propel's ISB frame (Y up), m/s².
pub const GRAVITY_ISB: [f64; 3] = [0.0, -9.81, 0.0];

/// A model that cannot be built as given, or a marker that cannot be attached to it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("joint '{joint}': {problem}")]
    Joint { joint: String, problem: String },
    #[error("frame '{frame}': {problem}")]
    Frame { frame: String, problem: String },
    #[error("mass of the world-fixed links must be finite and >= 0")]
    FixedMass,
    /// `line`: of the marker file, when known.
    #[error("{}marker '{marker}': {problem}", .line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    Marker { line: Option<usize>, marker: String, problem: String },
}

fn joint_err(j: &str, problem: impl Into<String>) -> ModelError {
    ModelError::Joint { joint: j.to_string(), problem: problem.into() }
}

fn frame_err(f: &str, problem: impl Into<String>) -> ModelError {
    ModelError::Frame { frame: f.to_string(), problem: problem.into() }
}

impl Model {
    /// Builds a model from its joints and frames. `fixed_mass` (kg) is the mass of the links
    /// welded to the world (reported by [`Model::total_mass_all_links`], no dynamics).
    /// Checks that parents exist and form a tree, axes are unit vectors (they are normalised
    /// here if not), names are unique and numbers finite. Gravity starts at
    /// [`GRAVITY_Z_UP`].
    pub fn new(name: &str, mut joints: Vec<Joint>, frames: Vec<Frame>, fixed_mass: f64) -> Result<Model, ModelError> {
        let n = joints.len();
        let mut joint_index = HashMap::new();
        for (i, j) in joints.iter_mut().enumerate() {
            if joint_index.insert(j.name.clone(), i).is_some() {
                return Err(joint_err(&j.name, "duplicate joint name"));
            }
            if let Some(p) = j.parent
                && p >= n
            {
                return Err(joint_err(&j.name, format!("parent index {p} out of range (model has {n} joints)")));
            }
            let norm = j.axis.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(joint_err(&j.name, "axis must be a non-zero finite vector"));
            }
            j.axis /= norm;
            if !placement_finite(&j.placement) {
                return Err(joint_err(&j.name, "placement must be finite"));
            }
            if !inertia_finite(&j.inertia) || j.inertia.mass < 0.0 {
                return Err(joint_err(&j.name, "body inertia must be finite with mass >= 0"));
            }
        }
        // topological order (Kahn-like: depth first from the roots), detects cycles
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut roots = Vec::new();
        for (i, j) in joints.iter().enumerate() {
            match j.parent {
                Some(p) => children[p].push(i),
                None => roots.push(i),
            }
        }
        let mut order = Vec::with_capacity(n);
        let mut stack: Vec<usize> = roots.into_iter().rev().collect();
        while let Some(i) = stack.pop() {
            order.push(i);
            for &c in children[i].iter().rev() {
                stack.push(c);
            }
        }
        if order.len() != n {
            let mut seen = vec![false; n];
            for &i in &order {
                seen[i] = true;
            }
            let bad = (0..n).find(|&i| !seen[i]).map(|i| joints[i].name.clone()).unwrap_or_default();
            return Err(joint_err(&bad, "its parents form a cycle"));
        }
        let mut frame_index = HashMap::new();
        for (k, f) in frames.iter().enumerate() {
            if frame_index.insert(f.name.clone(), k).is_some() {
                return Err(frame_err(&f.name, "duplicate frame name"));
            }
            if let Some(p) = f.parent
                && p >= n
            {
                return Err(frame_err(&f.name, format!("parent joint index {p} out of range")));
            }
            if !placement_finite(&f.placement) {
                return Err(frame_err(&f.name, "placement must be finite"));
            }
        }
        if !(fixed_mass.is_finite() && fixed_mass >= 0.0) {
            return Err(ModelError::FixedMass);
        }
        let kin = joints
            .iter()
            .map(|j| {
                let a = j.axis;
                let mut kind = AxisKind::General;
                for k in 0..3 {
                    let (o1, o2) = ((k + 1) % 3, (k + 2) % 3);
                    if a[o1] == 0.0 && a[o2] == 0.0 && a[k].abs() == 1.0 {
                        kind = AxisKind::Aligned(k, a[k]);
                    }
                }
                let rot_identity = j.placement.rotation == Matrix3::identity();
                let b = &j.inertia;
                JointKin {
                    parent: j.parent,
                    placement: j.placement,
                    rot_identity,
                    axis: a,
                    kind,
                    fast: match kind {
                        AxisKind::Aligned(k, _) if rot_identity => Some(k),
                        _ => None,
                    },
                    has_translation: j.placement.translation != Vector3::zeros(),
                    massless: b.mass == 0.0 && b.first_moment == Vector3::zeros() && b.inertia == Matrix3::zeros(),
                    body: j.inertia,
                }
            })
            .collect();
        Ok(Model {
            name: name.to_string(),
            joints,
            frames,
            markers: Vec::new(),
            gravity: Vector3::from(GRAVITY_Z_UP),
            fixed_mass,
            kin,
            order,
            joint_index,
            frame_index,
        })
    }

    /// The model (URDF robot) name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of generalized coordinates (= velocities = joints).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }

    /// Number of generalized velocities (= nq: every joint is revolute).
    pub fn nv(&self) -> usize {
        self.joints.len()
    }

    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    pub fn markers(&self) -> &[Marker] {
        &self.markers
    }

    /// Joint names in q order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Index (in q) of the joint with this URDF name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_index.get(name).copied()
    }

    /// Index of the frame (URDF link) with this name.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frame_index.get(name).copied()
    }

    /// Index of the marker with this name.
    pub fn marker_index(&self, name: &str) -> Option<usize> {
        self.markers.iter().position(|m| m.name == name)
    }

    /// Gravity acceleration in the world frame, m/s².
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// Sets the gravity acceleration (m/s², world frame).
    pub fn set_gravity(&mut self, g: Vector3<f64>) {
        self.gravity = g;
    }

    /// Mass of the moving bodies (kg): what enters the dynamics.
    pub fn total_mass(&self) -> f64 {
        self.joints.iter().map(|j| j.inertia.mass).sum()
    }

    /// Mass of all links (kg), the world-fixed ones (thorax) included.
    pub fn total_mass_all_links(&self) -> f64 {
        self.total_mass() + self.fixed_mass
    }

    /// The same model moved rigidly by `d` (m, world axes): the root joints, the world-fixed frames
    /// and their markers shift by `d`; everything relative to a moving joint is unchanged.
    pub fn translated(&self, d: Vector3<f64>) -> Result<Model, ModelError> {
        let shift = Placement::from_translation(d);
        let mut joints = self.joints.clone();
        for j in joints.iter_mut().filter(|j| j.parent.is_none()) {
            j.placement = shift.compose(&j.placement);
        }
        let mut frames = self.frames.clone();
        for f in frames.iter_mut().filter(|f| f.parent.is_none()) {
            f.placement = shift.compose(&f.placement);
        }
        let mut m = Model::new(&self.name, joints, frames, self.fixed_mass)?;
        m.gravity = self.gravity;
        m.markers = self.markers.clone();
        for mk in m.markers.iter_mut().filter(|mk| mk.joint.is_none()) {
            mk.point += d;
        }
        Ok(m)
    }

    /// Attaches markers: each is resolved against the link frames (its point is expressed in
    /// the frame's parent joint frame). Errors name the marker (and its line when known).
    pub fn set_markers(&mut self, specs: &[markers::MarkerSpec]) -> Result<(), ModelError> {
        let mut out = Vec::with_capacity(specs.len());
        for s in specs {
            let bad = |problem: String| ModelError::Marker { line: s.line, marker: s.name.clone(), problem };
            let Some(frame) = self.frame_index(&s.link) else {
                return Err(bad(format!("link '{}' is not in the model", s.link)));
            };
            if out.iter().any(|m: &Marker| m.name == s.name) {
                return Err(bad("duplicate name".into()));
            }
            let offset = Vector3::from(s.offset);
            if !(offset.iter().all(|v| v.is_finite()) && s.weight.is_finite() && s.weight >= 0.0) {
                return Err(bad("offset must be finite and weight finite >= 0".into()));
            }
            let f = &self.frames[frame];
            out.push(Marker {
                name: s.name.clone(),
                link: s.link.clone(),
                frame,
                joint: f.parent,
                offset,
                point: f.placement.transform_point(&offset),
                weight: s.weight,
            });
        }
        self.markers = out;
        Ok(())
    }
}

fn placement_finite(p: &Placement) -> bool {
    p.rotation.iter().all(|v| v.is_finite()) && p.translation.iter().all(|v| v.is_finite())
}

fn inertia_finite(i: &SpatialInertia) -> bool {
    i.mass.is_finite() && i.first_moment.iter().all(|v| v.is_finite()) && i.inertia.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rx(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }
    fn ry(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    }
    fn rz(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    #[test]
    fn rpy_is_rz_ry_rx() {
        for rpy in [[0.1, -0.15, 0.2], [0.4, 0.25, -0.3], [-1.5, 1.2, 3.0], [0.0, 0.0, 0.0]] {
            let r = rpy_to_matrix(rpy);
            let expect = rz(rpy[2]) * ry(rpy[1]) * rx(rpy[0]);
            assert!((r - expect).abs().max() < 1e-15, "{rpy:?}");
        }
        // urdfdom's quaternion route gives 2.2e-16 on the diagonal for roll = -pi/2 (Pinocchio too)
        let r = rpy_to_matrix([-std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        assert_eq!(r[(1, 1)], 2.220446049250313e-16);
    }

    #[test]
    fn rodrigues_matches_elementary_rotations() {
        let a = 0.7;
        assert!((axis_angle_matrix(&Vector3::x(), a) - rx(a)).abs().max() < 1e-16);
        assert!((axis_angle_matrix(&Vector3::y(), a) - ry(a)).abs().max() < 1e-16);
        assert!((axis_angle_matrix(&Vector3::z(), a) - rz(a)).abs().max() < 1e-16);
        assert!((axis_angle_matrix(&-Vector3::z(), a) - rz(-a)).abs().max() < 1e-16);
    }

    #[test]
    fn placement_compose_inverse() {
        let x = Placement::from_xyz_rpy([0.1, -0.2, 0.3], [0.3, -0.4, 0.5]);
        let y = Placement::from_xyz_rpy([-0.5, 0.2, 0.05], [-1.0, 0.2, 2.0]);
        let p = Vector3::new(0.3, 0.7, -1.1);
        let xy = x.compose(&y);
        assert!((xy.transform_point(&p) - x.transform_point(&y.transform_point(&p))).norm() < 1e-15);
        let e = x.compose(&x.inverse());
        assert!((e.rotation - Matrix3::identity()).abs().max() < 1e-15 && e.translation.norm() < 1e-15);
        assert!((x.inverse_transform_point(&x.transform_point(&p)) - p).norm() < 1e-15);
    }

    #[test]
    fn inertia_transform_is_parallel_axis_and_rotation() {
        // a box-like body: mass 2, com (0.1, 0.2, -0.3), principal inertias in rotated axes
        let rc = rpy_to_matrix([0.3, 0.2, -0.1]);
        let ic = rc * Matrix3::from_diagonal(&Vector3::new(0.02, 0.03, 0.04)) * rc.transpose();
        let c = Vector3::new(0.1, 0.2, -0.3);
        let b = SpatialInertia::from_com(2.0, c, ic);
        assert!((b.com() - c).norm() < 1e-15);
        assert!((b.inertia_com() - ic).abs().max() < 1e-15);
        // expressed in A via x: com' = x(c), I_c' = R I_c Rᵀ (independent route)
        let x = Placement::from_xyz_rpy([0.5, -0.4, 0.25], [1.0, -0.5, 0.7]);
        let bt = b.transformed(&x);
        let expect = SpatialInertia::from_com(2.0, x.transform_point(&c), x.rotation * ic * x.rotation.transpose());
        assert!((bt.inertia - expect.inertia).abs().max() < 1e-15);
        assert!((bt.first_moment - expect.first_moment).norm() < 1e-15);
        // kinetic energy of a point mass: I_o about the origin of a point at c is m(|c|²E − ccᵀ)
        let pm = SpatialInertia::point_mass(3.0, Vector3::new(0.0, 0.0, -2.0));
        assert_eq!(pm.inertia, Matrix3::from_diagonal(&Vector3::new(12.0, 12.0, 0.0)));
    }

    fn joint(name: &str, parent: Option<usize>) -> Joint {
        Joint {
            name: name.into(),
            link: format!("{name}_link"),
            parent,
            placement: Placement::identity(),
            axis: Vector3::new(0.0, 0.0, 2.0),
            limits: JointLimits { lower: -1.0, upper: 1.0, effort: 1.0, velocity: 1.0 },
            inertia: SpatialInertia::point_mass(1.5, Vector3::new(0.0, 0.0, -1.0)),
        }
    }

    #[test]
    fn model_checks_and_orders() {
        // joint 0's parent is joint 1: not topological in index order, still a tree
        let m = Model::new("m", vec![joint("b", Some(1)), joint("a", None)], vec![], 20.0).unwrap();
        assert_eq!(m.order, vec![1, 0]);
        assert_eq!(m.nq(), 2);
        assert_eq!(m.joint_index("b"), Some(0));
        assert_eq!(m.joints()[0].axis, Vector3::z()); // normalised
        assert!(matches!(m.kin[0].kind, AxisKind::Aligned(2, s) if s == 1.0));
        assert!((m.total_mass() - 3.0).abs() < 1e-15 && (m.total_mass_all_links() - 23.0).abs() < 1e-15);
        let e = Model::new("m", vec![joint("a", Some(1)), joint("b", Some(0))], vec![], 0.0).unwrap_err();
        assert!(e.to_string().contains("cycle"), "{e}");
        let e = Model::new("m", vec![joint("a", Some(7))], vec![], 0.0).unwrap_err();
        assert!(e.to_string().contains("out of range"), "{e}");
        let mut j = joint("a", None);
        j.axis = Vector3::zeros();
        assert!(Model::new("m", vec![j], vec![], 0.0).unwrap_err().to_string().contains("axis"));
    }
}
