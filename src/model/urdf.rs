//! Builds a [`Model`] from a URDF (parsed with `urdf-rs`), reading it the way Pinocchio's
//! URDF reader does (see ../shared/reference/*_conventions.md):
//!
//! * joints: `revolute` and `continuous` become model joints, numbered in the order of the
//!   `<joint>` elements (fixed joints skipped); `fixed` joints are folded into their parent's
//!   placements and inertia. `prismatic`, `floating`, `planar` (and `spherical`) are refused with
//!   an error saying so.
//! * `<origin xyz rpy>` places the joint frame in the parent link's frame; rpy are fixed-axis
//!   angles, R = Rz(yaw)·Ry(pitch)·Rx(roll) (computed through a quaternion like urdfdom). The
//!   child link's frame is the joint frame turned by q about `<axis>` (normalised; default
//!   (1, 0, 0) as in the URDF spec).
//! * `<inertial>`: `<origin xyz>` is the centre of mass in the link frame, `<origin rpy>` the
//!   orientation of the inertial frame, the six `<inertia>` numbers the tensor about the centre
//!   of mass in that inertial frame (so R I Rᵀ in link axes). Links without `<inertial>` have no
//!   mass. Links welded by fixed joints add their inertia to the moving body they hang from;
//!   links welded to the world (the root and its fixed descendants) carry no dynamics.
//! * `<limit>`: lower/upper (rad), effort (N·m), velocity (rad/s) are stored, never enforced;
//!   continuous joints get ±∞ position limits. `<dynamics>` (damping, friction) is ignored:
//!   pure rigid-body dynamics.
//! * every link becomes a [`Frame`] (in `<link>` order), placed in the frame of the joint that
//!   moves it.
//!
//! Errors ([`UrdfError`]) name the file and the joint or link at fault: unsupported joint types,
//! unknown parent or child links, a link with two parent joints, several roots or a cycle,
//! non-finite numbers, a zero axis, negative mass.

use super::markers;
use super::{Frame, Joint, JointLimits, Model, Placement, SpatialInertia};
use crate::readers::ReadError;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::fmt;
use std::path::Path;

/// Why a URDF could not be turned into a [`Model`].
#[derive(Debug, Clone, PartialEq)]
pub enum UrdfError {
    /// The file could not be read.
    Io { file: String, message: String },
    /// Not a URDF that urdf-rs can parse (XML error, missing attribute, bad number).
    Parse { file: String, message: String },
    /// A joint type propel's model does not have (prismatic, floating, planar, spherical).
    UnsupportedJoint { file: String, joint: String, kind: String },
    /// A joint names a parent or child link that is not in the file.
    UnknownLink { file: String, joint: String, role: &'static str, link: String },
    /// Two links or two joints share a name.
    Duplicate { file: String, what: &'static str, name: String },
    /// A link is the child of two joints (the links do not form a tree).
    TwoParents { file: String, link: String, first: String, second: String },
    /// The joints form a cycle through this joint.
    Cycle { file: String, joint: String },
    /// No root link, or more than one (links that are no joint's child).
    Roots { file: String, roots: Vec<String> },
    /// A value that is not allowed (non-finite, zero axis, negative mass).
    BadValue { file: String, element: String, message: String },
    /// The marker sidecar file is invalid.
    Markers(ReadError),
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UrdfError::Io { file, message } => write!(f, "{file}: cannot read the URDF: {message}"),
            UrdfError::Parse { file, message } => write!(f, "{file}: not a valid URDF: {message}"),
            UrdfError::UnsupportedJoint { file, joint, kind } => write!(
                f,
                "{file}: joint '{joint}': {kind} joints are not supported (propel's model has revolute, \
                 continuous and fixed joints only)"
            ),
            UrdfError::UnknownLink { file, joint, role, link } => {
                write!(f, "{file}: joint '{joint}': {role} link '{link}' is not defined in the file")
            }
            UrdfError::Duplicate { file, what, name } => write!(f, "{file}: {what} '{name}' is defined twice"),
            UrdfError::TwoParents { file, link, first, second } => write!(
                f,
                "{file}: link '{link}' is the child of two joints ('{first}' and '{second}'); the links must form a tree"
            ),
            UrdfError::Cycle { file, joint } => {
                write!(f, "{file}: joint '{joint}': the joints form a cycle (the links must form a tree)")
            }
            UrdfError::Roots { file, roots } => {
                if roots.is_empty() {
                    write!(f, "{file}: no root link (every link is some joint's child)")
                } else {
                    write!(
                        f,
                        "{file}: several root links ({}); the model must be one tree from one root",
                        roots.join(", ")
                    )
                }
            }
            UrdfError::BadValue { file, element, message } => write!(f, "{file}: {element}: {message}"),
            UrdfError::Markers(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for UrdfError {}

/// Loads a URDF file, and its marker sidecar ([`markers::sidecar_path`], e.g.
/// `model.markers.toml` beside `model.urdf`) when that file exists.
pub fn load_file(path: &Path) -> Result<Model, UrdfError> {
    let file = path.display().to_string();
    let text =
        std::fs::read_to_string(path).map_err(|e| UrdfError::Io { file: file.clone(), message: e.to_string() })?;
    let mut model = load_str(&text, &file)?;
    let side = markers::sidecar_path(path);
    if side.is_file() {
        let sfile = side.display().to_string();
        let bytes = std::fs::read(&side).map_err(|e| UrdfError::Markers(ReadError::new(&sfile, "", e.to_string())))?;
        let specs = markers::parse_markers(&bytes, &sfile).map_err(UrdfError::Markers)?;
        model.set_markers(&specs).map_err(|m| UrdfError::Markers(ReadError::new(&sfile, "", m.to_string())))?;
    }
    Ok(model)
}

/// Loads one of propel's own subject models (the model stage's URDF and its marker sidecar) with
/// gravity set to [`super::GRAVITY_ISB`] (0, −9.81, 0) m/s²: propel's models are ISB (Y up), so
/// their gravity is fixed whatever the file's loader default.
pub fn load_isb_model(path: &Path) -> Result<Model, UrdfError> {
    let mut m = load_file(path)?;
    m.set_gravity(nalgebra::Vector3::from(super::GRAVITY_ISB));
    Ok(m)
}

/// Builds a model from URDF text; `file` names the source in errors.
pub fn load_str(text: &str, file: &str) -> Result<Model, UrdfError> {
    let robot =
        urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse { file: file.into(), message: e.to_string() })?;
    build(&robot, file)
}

fn bad(file: &str, element: String, message: &str) -> UrdfError {
    UrdfError::BadValue { file: file.into(), element, message: message.into() }
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// A link's attachment: the moving joint that carries it (None = world) and its placement there.
#[derive(Clone, Copy)]
struct Attach {
    joint: Option<usize>,
    placement: Placement,
}

fn build(robot: &urdf_rs::Robot, file: &str) -> Result<Model, UrdfError> {
    use urdf_rs::JointType as T;
    let mut link_of: HashMap<&str, usize> = HashMap::new();
    for (k, l) in robot.links.iter().enumerate() {
        if link_of.insert(l.name.as_str(), k).is_some() {
            return Err(UrdfError::Duplicate { file: file.into(), what: "link", name: l.name.clone() });
        }
    }
    // per joint: parent link, child link, model joint index (None = fixed)
    let mut seen_joint: HashMap<&str, ()> = HashMap::new();
    let mut parent_joint_of_link: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut model_index: Vec<Option<usize>> = Vec::with_capacity(robot.joints.len());
    let mut ends: Vec<(usize, usize)> = Vec::with_capacity(robot.joints.len());
    let mut nq = 0usize;
    for (ji, j) in robot.joints.iter().enumerate() {
        if seen_joint.insert(j.name.as_str(), ()).is_some() {
            return Err(UrdfError::Duplicate { file: file.into(), what: "joint", name: j.name.clone() });
        }
        let kind = match j.joint_type {
            T::Revolute | T::Continuous => {
                nq += 1;
                Some(nq - 1)
            }
            T::Fixed => None,
            T::Prismatic => return Err(unsupported(file, j, "prismatic")),
            T::Floating => return Err(unsupported(file, j, "floating")),
            T::Planar => return Err(unsupported(file, j, "planar")),
            T::Spherical => return Err(unsupported(file, j, "spherical")),
        };
        model_index.push(kind);
        let find = |name: &str, role: &'static str| {
            link_of.get(name).copied().ok_or_else(|| UrdfError::UnknownLink {
                file: file.into(),
                joint: j.name.clone(),
                role,
                link: name.into(),
            })
        };
        let p = find(&j.parent.link, "parent")?;
        let c = find(&j.child.link, "child")?;
        if let Some(prev) = parent_joint_of_link[c] {
            return Err(UrdfError::TwoParents {
                file: file.into(),
                link: j.child.link.clone(),
                first: robot.joints[prev].name.clone(),
                second: j.name.clone(),
            });
        }
        parent_joint_of_link[c] = Some(ji);
        ends.push((p, c));
        let el = || format!("joint '{}'", j.name);
        if !finite3(&j.origin.xyz) || !finite3(&j.origin.rpy) {
            return Err(bad(file, el(), "origin xyz/rpy must be finite numbers"));
        }
        if kind.is_some() {
            let a = &j.axis.xyz;
            let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            if !(n.is_finite() && n > 0.0) {
                return Err(bad(file, el(), "axis must be a non-zero finite vector"));
            }
        }
    }
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&k| parent_joint_of_link[k].is_none()).collect();
    if roots.len() != 1 {
        if roots.is_empty()
            && let Some(j) = robot.joints.first()
        {
            return Err(UrdfError::Cycle { file: file.into(), joint: j.name.clone() });
        }
        return Err(UrdfError::Roots {
            file: file.into(),
            roots: roots.iter().map(|&k| robot.links[k].name.clone()).collect(),
        });
    }
    let root = roots[0];
    // children joints of every link, in file order
    let mut child_joints: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (ji, &(p, _)) in ends.iter().enumerate() {
        child_joints[p].push(ji);
    }
    // walk the tree from the root: attachments of links, joints' parents and placements
    let mut attach: Vec<Option<Attach>> = vec![None; robot.links.len()];
    attach[root] = Some(Attach { joint: None, placement: Placement::identity() });
    let mut joint_parent: Vec<Option<usize>> = vec![None; nq];
    let mut joint_placement: Vec<Placement> = vec![Placement::identity(); nq];
    let mut stack = vec![root];
    let mut visited = 0usize;
    while let Some(l) = stack.pop() {
        visited += 1;
        let Some(a) = attach[l] else { continue };
        for &ji in child_joints[l].iter().rev() {
            let j = &robot.joints[ji];
            let (_, c) = ends[ji];
            let origin = Placement::from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
            let placement = a.placement.compose(&origin);
            attach[c] = Some(match model_index[ji] {
                Some(k) => {
                    joint_parent[k] = a.joint;
                    joint_placement[k] = placement;
                    Attach { joint: Some(k), placement: Placement::identity() }
                }
                None => Attach { joint: a.joint, placement },
            });
            stack.push(c);
        }
    }
    if visited != robot.links.len() {
        // links not reachable from the root: each has a parent joint, so they lie on a cycle
        let k = (0..robot.links.len()).find(|&k| attach[k].is_none()).and_then(|k| parent_joint_of_link[k]);
        let joint = k.map(|ji| robot.joints[ji].name.clone()).unwrap_or_default();
        return Err(UrdfError::Cycle { file: file.into(), joint });
    }
    // inertias, folded into the moving bodies
    let mut bodies = vec![SpatialInertia::zero(); nq];
    let mut fixed_mass = 0.0;
    for (k, l) in robot.links.iter().enumerate() {
        let i = &l.inertial;
        let el = || format!("link '{}'", l.name);
        let m = i.mass.value;
        let t = &i.inertia;
        let vals = [m, t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz];
        if !vals.iter().all(|v| v.is_finite()) || !finite3(&i.origin.xyz) || !finite3(&i.origin.rpy) {
            return Err(bad(file, el(), "inertial values must be finite numbers"));
        }
        if m < 0.0 {
            return Err(bad(file, el(), "mass must be >= 0"));
        }
        let Some(a) = attach[k] else { continue };
        match a.joint {
            None => fixed_mass += m,
            Some(jk) => {
                if m == 0.0 && vals.iter().all(|v| *v == 0.0) {
                    continue;
                }
                let r = super::rpy_to_matrix(i.origin.rpy.0);
                let ic = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
                let com = Vector3::from(i.origin.xyz.0);
                let body = SpatialInertia::from_com(m, com, r * ic * r.transpose());
                bodies[jk] += body.transformed(&a.placement);
            }
        }
    }
    let mut joints = Vec::with_capacity(nq);
    for (ji, j) in robot.joints.iter().enumerate() {
        let Some(k) = model_index[ji] else { continue };
        let a = Vector3::from(j.axis.xyz.0);
        let continuous = j.joint_type == T::Continuous;
        let lim = &j.limit;
        joints.push(Joint {
            name: j.name.clone(),
            link: j.child.link.clone(),
            parent: joint_parent[k],
            placement: joint_placement[k],
            axis: a / a.norm(),
            limits: JointLimits {
                lower: if continuous { f64::NEG_INFINITY } else { lim.lower },
                upper: if continuous { f64::INFINITY } else { lim.upper },
                effort: lim.effort,
                velocity: lim.velocity,
            },
            inertia: bodies[k],
        });
    }
    let frames = robot
        .links
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let a = attach[k].unwrap_or(Attach { joint: None, placement: Placement::identity() });
            Frame { name: l.name.clone(), parent: a.joint, placement: a.placement }
        })
        .collect();
    Model::new(&robot.name, joints, frames, fixed_mass).map_err(|m| bad(file, "model".into(), &m.to_string()))
}

fn unsupported(file: &str, j: &urdf_rs::Joint, kind: &str) -> UrdfError {
    UrdfError::UnsupportedJoint { file: file.into(), joint: j.name.clone(), kind: kind.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"<?xml version="1.0"?>
<robot name="two">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="5"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="weld" type="fixed"><parent link="base"/><child link="plate"/><origin xyz="0 0 1" rpy="0 0 0"/></joint>
  <link name="plate"/>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 -0.5" rpy="0 0 0"/><axis xyz="0 2 0"/><limit lower="-1" upper="1" effort="10" velocity="3"/></joint>
  <joint name="j1" type="continuous"><parent link="plate"/><child link="a"/><origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/></joint>
  <link name="a"><inertial><origin xyz="0 0 -0.25" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0 -0.5"/><mass value="2"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tip_weld" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0 0 -1" rpy="0.3 0 0"/></joint>
  <link name="tip"><inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"#;

    #[test]
    fn reads_joints_in_file_order_and_folds_fixed_joints() {
        let m = load_str(TWO, "two.urdf").unwrap();
        assert_eq!(m.nq(), 2);
        // file order: j2 first (its parent j1 comes later)
        assert_eq!(m.joint_names().collect::<Vec<_>>(), ["j2", "j1"]);
        let (j2, j1) = (&m.joints()[0], &m.joints()[1]);
        assert_eq!(j2.parent, Some(1));
        assert_eq!(j1.parent, None);
        // j1 placement = weld origin (0,0,1) then its own (0.1,0,0) with yaw 90°
        assert!((j1.placement.translation - Vector3::new(0.1, 0.0, 1.0)).norm() < 1e-15);
        assert!((j1.placement.rotation * Vector3::x() - Vector3::y()).norm() < 1e-15);
        assert_eq!(j2.axis, Vector3::y());
        assert_eq!(j1.limits.lower, f64::NEG_INFINITY);
        assert_eq!(j2.limits, JointLimits { lower: -1.0, upper: 1.0, effort: 10.0, velocity: 3.0 });
        // tip (0.5 kg at (0,0,-1) in b) folds into j2's body: 2 kg at -0.5 and 0.5 kg at -1
        assert!((j2.inertia.mass - 2.5).abs() < 1e-15);
        assert!((j2.inertia.com() - Vector3::new(0.0, 0.0, -0.6)).norm() < 1e-15);
        // base (5 kg) is welded to the world: no dynamics, counted in the all-links mass
        assert!((m.total_mass() - 3.5).abs() < 1e-15);
        assert!((m.total_mass_all_links() - 8.5).abs() < 1e-15);
        // frames: every link, in link order
        let tip = &m.frames()[m.frame_index("tip").unwrap()];
        assert_eq!(tip.parent, Some(0));
        assert!((tip.placement.translation - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-15);
        let plate = &m.frames()[m.frame_index("plate").unwrap()];
        assert_eq!(plate.parent, None);
        assert!((plate.placement.translation - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-15);
    }

    #[test]
    fn rotated_inertial_frame() {
        let u = r#"<robot name="r"><link name="w"/>
          <joint name="j" type="revolute"><parent link="w"/><child link="l"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          <link name="l"><inertial><origin xyz="0 0 0" rpy="0 0 1.5707963267948966"/><mass value="1"/><inertia ixx="1" iyy="2" izz="3" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"#;
        let m = load_str(u, "r.urdf").unwrap();
        // inertial axes turned 90° about z: ixx and iyy swap in link axes
        let i = m.joints()[0].inertia.inertia;
        assert!((i - Matrix3::from_diagonal(&Vector3::new(2.0, 1.0, 3.0))).abs().max() < 1e-15);
    }

    fn err(text: &str) -> String {
        load_str(text, "bad.urdf").unwrap_err().to_string()
    }

    #[test]
    fn errors_name_file_and_element() {
        let head = r#"<robot name="r"><link name="w"/><link name="l"/>"#;
        for (kind, word) in [("prismatic", "prismatic"), ("floating", "floating"), ("planar", "planar")] {
            let e = err(&format!(
                r#"{head}<joint name="j" type="{kind}"><parent link="w"/><child link="l"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"#
            ));
            assert!(
                e.contains("bad.urdf") && e.contains("joint 'j'") && e.contains(word) && e.contains("not supported"),
                "{e}"
            );
        }
        let e = err(&format!(
            r#"{head}<joint name="j" type="fixed"><parent link="nowhere"/><child link="l"/></joint></robot>"#
        ));
        assert!(e.contains("joint 'j'") && e.contains("parent link 'nowhere'"), "{e}");
        let cyc = r#"<robot name="r"><link name="w"/><link name="a"/><link name="b"/>
            <joint name="wa" type="fixed"><parent link="w"/><child link="a"/></joint>
            <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
            <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
        assert!(err(cyc).contains("child of two joints"), "{}", err(cyc));
        let cyc2 = r#"<robot name="r"><link name="w"/><link name="a"/><link name="b"/>
            <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
            <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
        let e = err(cyc2);
        assert!(e.contains("cycle") || e.contains("root"), "{e}");
        let cyc3 = r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
            <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
        assert!(err(cyc3).contains("cycle"), "{}", err(cyc3));
        let e = err(&format!(
            r#"{head}<joint name="j" type="revolute"><parent link="w"/><child link="l"/><axis xyz="0 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"#
        ));
        assert!(e.contains("joint 'j'") && e.contains("axis"), "{e}");
        let e = err(
            r#"<robot name="r"><link name="w"><inertial><mass value="-1"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"#,
        );
        assert!(e.contains("link 'w'") && e.contains("mass"), "{e}");
        assert!(err("<robot").contains("not a valid URDF"));
        let e = err(r#"<robot name="r"><link name="a"/><link name="b"/></robot>"#);
        assert!(e.contains("several root links"), "{e}");
    }
}
