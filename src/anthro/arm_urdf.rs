//! The subject's arm model as a URDF: two 7-DOF arms (Holzbaur et al. 2005 joint
//! structure, as in the paper) on a thorax welded to the lab, plus its marker sidecar
//! (`model.markers.toml`, read by `crate::model::markers`).
//!
//! # Frames and axes
//!
//! * The URDF root `world` is the lab in the ISB convention (X forward, Y up, Z right);
//!   gravity is **(0, -9.81, 0)** m/s² ([`GRAVITY`]; URDF cannot say so, so a loader
//!   must set it). The fixed joint `world_thorax` places the `thorax` link at the
//!   thorax pose of [`ArmModelParams`].
//! * `thorax` is the ISB thorax frame (Wu et al. 2005): origin at IJ, Y up along the
//!   trunk, Z to the right, X forward.
//! * Every joint origin has rpy = 0, so at q = 0 every link frame is parallel to the
//!   thorax frame: the arms hang along the thorax's -Y, elbows extended, forearms in
//!   neutral rotation (thumb / radial styloid forward), wrists straight. Segments run
//!   along -Y of their link: elbow at (0, -L_upper_arm, 0) in `humerus_*`, wrist at
//!   (0, -L_forearm, 0) in `radius_*`, grip point at (0, -L_hand, 0) in `hand_*`.
//! * Joint axes are those of `../shared/reference/arms14.urdf` (a Z-up model) turned
//!   into ISB axes (p_ISB = (x, z, -y)); the left arm is the mirror image in the
//!   sagittal plane (an axis (x, y, z) becomes (-x, -y, z)), so the same q gives the
//!   mirror-image posture. Right arm:
//!
//!   | joint | axis | positive angle |
//!   | --- | --- | --- |
//!   | shoulder_elv_plane_r | +Y | turns the elevation plane forward (0 = abduction plane, 90° = flexion plane) |
//!   | shoulder_elv_r | -X | raises the arm (abduction at plane 0, flexion at plane 90°) |
//!   | shoulder_rot_r | +Y | internal rotation |
//!   | elbow_flex_r | +Z | flexion (forearm forward) |
//!   | pro_sup_r | +Y | pronation (thumb turns medially) |
//!   | wrist_flex_r | +X | flexion (hand towards the palm: medially in neutral) |
//!   | wrist_dev_r | +Z | radial deviation (towards the thumb) |
//!
//! * Links: `thorax`, then per side `humerus_plane`, `humerus_elv` (massless
//!   intermediates), `humerus` (upper arm), `ulna` (massless), `radius` (forearm),
//!   `carpal` (massless), `hand`, and `grip` (fixed frame at the grip point).
//!
//! # Singularity policy
//!
//! The shoulder is a Y-X-Y (plane, elevation, rotation) chain: at shoulder_elv = 0 the
//! plane and rotation axes coincide (gimbal lock; Jacobians lose rank, the mass matrix
//! is singular). The URDF's lower limit of shoulder_elv is therefore
//! [`ArmModelParams::shoulder_elv_margin_deg`] (default 1°) instead of 0, so that
//! solvers and the simulator that respect the limits never reach the singular posture.
//!
//! # Inertia
//!
//! de Leva (1996) masses, centres of mass and radii of gyration ([`super::deleva`]),
//! computed on the model's segment lengths (measured when given, de Leva's otherwise);
//! the thorax carries de Leva's upper trunk (SUPR-XYPH), which moves nothing (it is
//! welded to the world).
//!
//! # Defaults that are estimates
//!
//! Shoulder (glenohumeral) centres, thorax landmark positions, epicondyle, styloid and
//! metacarpal widths are anthropometric estimates scaled by stature (constants below,
//! each marked); a static trial ([`super::static_refine`]) replaces them by
//! measurements.

use super::AnthroError;
use super::deleva::{self, Segment, SegmentParams};
use crate::types::{Sex, Side};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Gravity in the model's world (ISB lab frame), m/s².
pub const GRAVITY: [f64; 3] = [0.0, -9.81, 0.0];

/// Joint names of one arm, without the side suffix, in model order.
pub const ARM_JOINTS: [&str; 7] =
    ["shoulder_elv_plane", "shoulder_elv", "shoulder_rot", "elbow_flex", "pro_sup", "wrist_flex", "wrist_dev"];

/// The 14 joint names in model (file) order: right arm, then left arm.
pub fn joint_names() -> Vec<String> {
    [Side::Right, Side::Left]
        .iter()
        .flat_map(|&s| ARM_JOINTS.iter().map(move |j| format!("{j}{}", s.suffix())))
        .collect()
}

/// Stature the geometric estimates below are given at, m (de Leva's male mean); they
/// are scaled by height / this.
pub const REF_STATURE_M: f64 = 1.741;
/// Distance between the two glenohumeral centres at [`REF_STATURE_M`], m. Estimate:
/// biacromial breadth ≈ 0.23 × stature for adults (anthropometric surveys give
/// 0.22-0.23), with the centres straight below the acromion markers as in Rab et al.
/// (2002).
pub const SHOULDER_WIDTH_REF_M: f64 = 0.23 * REF_STATURE_M;
/// Glenohumeral centre behind IJ (thorax -X) at [`REF_STATURE_M`], m. Estimate.
pub const SHOULDER_BEHIND_IJ_REF_M: f64 = 0.05;
/// Glenohumeral centre below IJ (thorax -Y) at [`REF_STATURE_M`], m. Estimate.
pub const SHOULDER_BELOW_IJ_REF_M: f64 = 0.03;
/// Acromion marker above the glenohumeral centre, as a fraction of the distance
/// between the two acromion markers (the constant offset of Rab, Petuskey and Bagley,
/// Gait Posture 15 (2002) 113-119, as commonly quoted: 17 %).
pub const SHOULDER_DROP_FRAC: f64 = 0.17;
/// Humeral epicondyle breadth (LE-ME) at [`REF_STATURE_M`], m. Estimate.
pub const ELBOW_WIDTH_REF_M: f64 = 0.070;
/// Styloid breadth (RS-US) at [`REF_STATURE_M`], m. Estimate.
pub const WRIST_WIDTH_REF_M: f64 = 0.057;
/// Distance between the 2nd and 5th metacarpal-head markers at [`REF_STATURE_M`], m.
/// Estimate.
pub const HAND_BREADTH_REF_M: f64 = 0.080;
/// Thorax landmarks relative to IJ in the thorax frame at [`REF_STATURE_M`], m.
/// Estimates, chosen so that the ISB thorax frame built from them is the thorax frame
/// itself (C7.x = PX.x + T8.x makes the Y axis exactly vertical).
pub const THORAX_LANDMARKS_REF_M: [(&str, [f64; 3]); 4] =
    [("IJ", [0.0, 0.0, 0.0]), ("PX", [0.04, -0.17, 0.0]), ("C7", [-0.14, 0.05, 0.0]), ("T8", [-0.18, -0.15, 0.0])];
/// Cluster markers sit at these fractions of the segment length from its proximal end.
pub const CLUSTER_FRACS: [f64; 3] = [0.35, 0.50, 0.65];
/// Cluster markers sit this far lateral of the segment axis, m.
pub const CLUSTER_OFFSET_M: f64 = 0.04;
/// Cluster markers are staggered this much forward/backward (-, 0, +) so that the
/// three are not collinear, m.
pub const CLUSTER_STAGGER_M: f64 = 0.015;

/// Joint limits, degrees (as arms14.urdf; the lower shoulder_elv limit is the margin).
const LIMITS_DEG: [(f64, f64); 7] =
    [(-90.0, 130.0), (0.0, 150.0), (-90.0, 90.0), (0.0, 150.0), (-90.0, 90.0), (-70.0, 70.0), (-25.0, 35.0)];
/// Effort (N·m) and velocity (rad/s) limits written to the URDF (as arms14.urdf; not
/// used by propel's dynamics).
const EFFORT: f64 = 200.0;
const VELOCITY: f64 = 20.0;

/// Right-arm joint axes in ISB link axes (arms14's Z-up axes turned by p = (x, z, -y)).
const AXES_R: [[f64; 3]; 7] = [
    [0.0, 1.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0],
];

/// Parent and child links of each arm joint (without side suffix).
const JOINT_LINKS: [(&str, &str); 7] = [
    ("thorax", "humerus_plane"),
    ("humerus_plane", "humerus_elv"),
    ("humerus_elv", "humerus"),
    ("humerus", "ulna"),
    ("ulna", "radius"),
    ("radius", "carpal"),
    ("carpal", "hand"),
];

/// Everything the arm model is built from. Units SI; positions in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmModelParams {
    pub sex: Sex,
    /// Stature, m.
    pub height_m: f64,
    /// Body mass, kg.
    pub mass_kg: f64,
    /// Measured shoulder-to-elbow-centre length, m (None: de Leva's, scaled by height).
    pub upper_arm_length_m: Option<f64>,
    /// Measured elbow-to-wrist-centre length, m (None: de Leva's).
    pub forearm_length_m: Option<f64>,
    /// Measured wrist-centre-to-grip (metacarpal-head midpoint) length, m (None: de Leva's WJC-MET3).
    pub hand_length_m: Option<f64>,
    /// IJ (the thorax origin) in the lab, m.
    pub thorax_position_m: [f64; 3],
    /// R_lab_thorax, row-major: its columns are the thorax X, Y, Z axes in lab coordinates.
    pub thorax_rotation: [[f64; 3]; 3],
    /// Right glenohumeral centre in the thorax frame, m.
    pub shoulder_r_m: [f64; 3],
    /// Left glenohumeral centre in the thorax frame, m.
    pub shoulder_l_m: [f64; 3],
    /// Lower limit of shoulder_elv, degrees (> 0 keeps away from the gimbal lock at 0).
    pub shoulder_elv_margin_deg: f64,
    /// Grip point in the right `hand` frame, m (left: mirrored). None: (0, -L_hand, 0),
    /// the metacarpal-head midpoint.
    pub grip_offset_m: Option<[f64; 3]>,
    /// Epicondyle breadth (default marker offsets), m.
    pub elbow_width_m: f64,
    /// Styloid breadth (default marker offsets), m.
    pub wrist_width_m: f64,
    /// 2nd-5th metacarpal-head marker distance (default marker offsets), m.
    pub hand_breadth_m: f64,
    /// Acromion marker above the glenohumeral centre / distance between the acromion markers.
    pub shoulder_drop_frac: f64,
    /// Inverse-kinematics weight of bony-landmark markers.
    pub landmark_weight: f64,
    /// Inverse-kinematics weight of cluster markers (soft-tissue artefact).
    pub cluster_weight: f64,
}

impl ArmModelParams {
    /// Defaults for a subject: de Leva lengths, thorax at the lab origin with lab axes,
    /// estimated shoulder centres and landmark widths scaled by height, 1° shoulder
    /// elevation margin, weights 1.0 (landmarks) and 0.5 (clusters).
    pub fn new(sex: Sex, height_m: f64, mass_kg: f64) -> Self {
        let k = height_m / REF_STATURE_M;
        let half = 0.5 * SHOULDER_WIDTH_REF_M * k;
        let (x, y) = (-SHOULDER_BEHIND_IJ_REF_M * k, -SHOULDER_BELOW_IJ_REF_M * k);
        ArmModelParams {
            sex,
            height_m,
            mass_kg,
            upper_arm_length_m: None,
            forearm_length_m: None,
            hand_length_m: None,
            thorax_position_m: [0.0; 3],
            thorax_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            shoulder_r_m: [x, y, half],
            shoulder_l_m: [x, y, -half],
            shoulder_elv_margin_deg: 1.0,
            grip_offset_m: None,
            elbow_width_m: ELBOW_WIDTH_REF_M * k,
            wrist_width_m: WRIST_WIDTH_REF_M * k,
            hand_breadth_m: HAND_BREADTH_REF_M * k,
            shoulder_drop_frac: SHOULDER_DROP_FRAC,
            landmark_weight: 1.0,
            cluster_weight: 0.5,
        }
    }

    /// Checks that every number is usable; the message names the field.
    pub fn validate(&self) -> Result<(), AnthroError> {
        let range = |field: &'static str, value: f64, lo: f64, hi: f64| -> Result<(), AnthroError> {
            if value.is_finite() && value >= lo && value <= hi {
                Ok(())
            } else {
                Err(AnthroError::OutOfRange { field, value, lo, hi })
            }
        };
        range("height_m", self.height_m, 0.5, 2.5)?;
        range("mass_kg", self.mass_kg, 10.0, 300.0)?;
        for (name, v) in [
            ("upper_arm_length_m", self.upper_arm_length_m),
            ("forearm_length_m", self.forearm_length_m),
            ("hand_length_m", self.hand_length_m),
        ] {
            if let Some(v) = v {
                range(name, v, 0.01, 1.0)?;
            }
        }
        let finite3 = |field: &'static str, p: &[f64; 3]| -> Result<(), AnthroError> {
            if p.iter().all(|c| c.is_finite() && c.abs() < 1e3) {
                Ok(())
            } else {
                Err(AnthroError::NotFinite { field, value: *p })
            }
        };
        finite3("thorax_position_m", &self.thorax_position_m)?;
        finite3("shoulder_r_m", &self.shoulder_r_m)?;
        finite3("shoulder_l_m", &self.shoulder_l_m)?;
        if let Some(g) = &self.grip_offset_m {
            finite3("grip_offset_m", g)?;
        }
        let r = &self.thorax_rotation;
        let mut worst: f64 = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                worst = worst.max((dot - want).abs());
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if !(worst < 1e-6 && det > 0.0) {
            return Err(AnthroError::NotRotation { rotation: *r });
        }
        range("shoulder_elv_margin_deg", self.shoulder_elv_margin_deg, 0.0, 45.0)?;
        range("elbow_width_m", self.elbow_width_m, 0.0, 0.5)?;
        range("wrist_width_m", self.wrist_width_m, 0.0, 0.5)?;
        range("hand_breadth_m", self.hand_breadth_m, 0.0, 0.5)?;
        range("shoulder_drop_frac", self.shoulder_drop_frac, 0.0, 1.0)?;
        range("landmark_weight", self.landmark_weight, 0.0, 1e6)?;
        range("cluster_weight", self.cluster_weight, 0.0, 1e6)?;
        Ok(())
    }

    fn seg(&self, s: Segment, measured: Option<f64>) -> SegmentParams {
        match measured {
            Some(l) => deleva::segment_with_length(self.sex, s, l, self.mass_kg),
            None => deleva::segment(self.sex, s, self.height_m, self.mass_kg),
        }
    }
    /// Upper arm (SJC-EJC) on the model's length.
    pub fn upper_arm(&self) -> SegmentParams {
        self.seg(Segment::UpperArm, self.upper_arm_length_m)
    }
    /// Forearm (EJC-WJC) on the model's length.
    pub fn forearm(&self) -> SegmentParams {
        self.seg(Segment::Forearm, self.forearm_length_m)
    }
    /// Hand (WJC-grip) on the model's length.
    pub fn hand(&self) -> SegmentParams {
        self.seg(Segment::Hand, self.hand_length_m)
    }
    /// Upper trunk (the thorax link), always de Leva's.
    pub fn thorax(&self) -> SegmentParams {
        deleva::segment(self.sex, Segment::UpperTrunk, self.height_m, self.mass_kg)
    }
    /// Glenohumeral centre of one side in the thorax frame, m.
    pub fn shoulder(&self, side: Side) -> [f64; 3] {
        match side {
            Side::Right => self.shoulder_r_m,
            Side::Left => self.shoulder_l_m,
        }
    }
    /// Grip point of one side in its `hand` frame, m.
    pub fn grip(&self, side: Side) -> [f64; 3] {
        let g = self.grip_offset_m.unwrap_or([0.0, -self.hand().length_m, 0.0]);
        match side {
            Side::Right => g,
            Side::Left => crate::types::mirror_point(g),
        }
    }
    /// Distance between the two glenohumeral centres, m.
    pub fn shoulder_width_m(&self) -> f64 {
        let (a, b) = (self.shoulder_r_m, self.shoulder_l_m);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }
}

/// Fixed-axis roll-pitch-yaw (URDF: R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation
/// matrix (row-major), rad.
pub fn matrix_to_rpy(r: &[[f64; 3]; 3]) -> [f64; 3] {
    let sp = (-r[2][0]).clamp(-1.0, 1.0);
    let pitch = sp.asin();
    if (1.0 - sp * sp).sqrt() > 1e-12 {
        [r[2][1].atan2(r[2][2]), pitch, r[1][0].atan2(r[0][0])]
    } else {
        // Gimbal lock: roll and yaw share one axis; put it all in yaw.
        [0.0, pitch, (-r[0][1]).atan2(r[1][1])]
    }
}

/// A number as the URDF/XML text: shortest round-trip decimal, no "-0".
fn num(x: f64) -> String {
    format!("{}", x + 0.0)
}

fn xyz(p: [f64; 3]) -> String {
    format!("{} {} {}", num(p[0]), num(p[1]), num(p[2]))
}

fn inertial(s: &SegmentParams) -> String {
    let [ixx, iyy, izz] = s.inertia_about_com;
    format!(
        "<inertial><origin xyz=\"{}\" rpy=\"0 0 0\"/><mass value=\"{}\"/><inertia ixx=\"{}\" iyy=\"{}\" izz=\"{}\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial>",
        xyz([0.0, -s.com_from_proximal_m, 0.0]),
        num(s.mass_kg),
        num(ixx),
        num(iyy),
        num(izz)
    )
}

/// Where each segment length came from, for the URDF header comment.
fn length_note(measured: Option<f64>) -> &'static str {
    if measured.is_some() { "measured" } else { "de Leva, scaled by height" }
}

/// Writes the URDF of the two arms (see the module docs for frames, axes and limits).
/// Fails when [`ArmModelParams::validate`] does.
pub fn arms_urdf(params: &ArmModelParams) -> Result<String, AnthroError> {
    params.validate()?;
    let (ua, fa, hand, th) = (params.upper_arm(), params.forearm(), params.hand(), params.thorax());
    let mut s = String::new();
    let w = &mut s;
    // write! to a String cannot fail.
    let _ = writeln!(w, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        w,
        "<!-- propel arm model (anthro::arm_urdf): two 7-DOF arms on a fixed thorax.\n     \
         World = lab, ISB axes (X forward, Y up, Z right); units m, kg, kg m2, rad.\n     \
         Gravity (not expressible in URDF): (0, -9.81, 0) m/s2.\n     \
         Subject: {:?}, height {} m, mass {} kg. Segment parameters: de Leva (1996) Table 4.\n     \
         Upper arm {} m ({}), forearm {} m ({}), hand {} m ({}).\n     \
         At q = 0 every link frame is parallel to the thorax frame (arms hanging, elbows straight,\n     \
         forearms neutral). shoulder_elv lower limit = {} deg: plane and rotation axes coincide at 0. -->",
        params.sex,
        num(params.height_m),
        num(params.mass_kg),
        num(ua.length_m),
        length_note(params.upper_arm_length_m),
        num(fa.length_m),
        length_note(params.forearm_length_m),
        num(hand.length_m),
        length_note(params.hand_length_m),
        num(params.shoulder_elv_margin_deg)
    );
    let _ = writeln!(w, "<robot name=\"propel_arms\">");
    let _ = writeln!(w, "  <link name=\"world\"/>");
    let _ = writeln!(
        w,
        "  <joint name=\"world_thorax\" type=\"fixed\"><parent link=\"world\"/><child link=\"thorax\"/><origin xyz=\"{}\" rpy=\"{}\"/></joint>",
        xyz(params.thorax_position_m),
        xyz(matrix_to_rpy(&params.thorax_rotation))
    );
    let _ = writeln!(w, "  <link name=\"thorax\">{}</link>", inertial(&th));
    for side in [Side::Right, Side::Left] {
        let sx = side.suffix();
        for (i, base) in ARM_JOINTS.iter().enumerate() {
            let (parent, child) = JOINT_LINKS[i];
            let parent = if parent == "thorax" { parent.to_string() } else { format!("{parent}{sx}") };
            let origin = match i {
                0 => params.shoulder(side),
                3 => [0.0, -ua.length_m, 0.0],
                5 => [0.0, -fa.length_m, 0.0],
                _ => [0.0; 3],
            };
            let axis = match side {
                Side::Right => AXES_R[i],
                Side::Left => crate::types::mirror_axis(AXES_R[i]),
            };
            let (mut lo, hi) = LIMITS_DEG[i];
            if i == 1 {
                lo = params.shoulder_elv_margin_deg;
            }
            let _ = writeln!(
                w,
                "  <joint name=\"{base}{sx}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{child}{sx}\"/><origin xyz=\"{}\" rpy=\"0 0 0\"/><axis xyz=\"{}\"/><limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/></joint>",
                xyz(origin),
                xyz(axis),
                num(lo.to_radians()),
                num(hi.to_radians()),
                num(EFFORT),
                num(VELOCITY)
            );
            let body = match child {
                "humerus" => inertial(&ua),
                "radius" => inertial(&fa),
                "hand" => inertial(&hand),
                _ => String::new(),
            };
            if body.is_empty() {
                let _ = writeln!(w, "  <link name=\"{child}{sx}\"/>");
            } else {
                let _ = writeln!(w, "  <link name=\"{child}{sx}\">{body}</link>");
            }
        }
        let _ = writeln!(
            w,
            "  <joint name=\"grip_fixed{sx}\" type=\"fixed\"><parent link=\"hand{sx}\"/><child link=\"grip{sx}\"/><origin xyz=\"{}\" rpy=\"0 0 0\"/></joint>",
            xyz(params.grip(side))
        );
        let _ = writeln!(w, "  <link name=\"grip{sx}\"/>");
    }
    let _ = writeln!(w, "</robot>");
    Ok(s)
}

/// One marker of the sidecar: fixed in `link` at `offset` (m, link frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerDef {
    pub name: String,
    pub link: String,
    /// m, in the link frame.
    pub offset: [f64; 3],
    /// Inverse-kinematics weight (≥ 0).
    pub weight: f64,
}

/// Marker placements that override the defaults (e.g. measured in a static trial),
/// by marker name. Markers not in here get [`default_marker`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerOffsets {
    pub markers: BTreeMap<String, MarkerDef>,
}

impl MarkerOffsets {
    pub fn insert(&mut self, m: MarkerDef) {
        self.markers.insert(m.name.clone(), m);
    }
    pub fn get(&self, name: &str) -> Option<&MarkerDef> {
        self.markers.get(name)
    }
}

/// Per-side marker names (without the R/L prefix) and the link (without side suffix)
/// each is fixed in. The acromion marker is fixed in the thorax: the model has no
/// shoulder girdle, its glenohumeral centre is fixed in the thorax, and a
/// humerus-fixed acromion would swing with the humerus about that centre, which the
/// real acromion does not.
pub const SIDE_MARKERS: [(&str, &str); 13] = [
    ("AC", "thorax"),
    ("UA1", "humerus"),
    ("UA2", "humerus"),
    ("UA3", "humerus"),
    ("LE", "humerus"),
    ("ME", "humerus"),
    ("FA1", "radius"),
    ("FA2", "radius"),
    ("FA3", "radius"),
    ("RS", "radius"),
    ("US", "radius"),
    ("M2", "hand"),
    ("M5", "hand"),
];

/// The lab marker set without the lever marker, as (name, link), in the lab's order
/// (`crate::synth::marker_names()` minus `RLEVER`): IJ, PX, C7, T8, then RAC..RM5, LAC..LM5.
pub fn marker_set() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> =
        THORAX_LANDMARKS_REF_M.iter().map(|(n, _)| (n.to_string(), "thorax".to_string())).collect();
    for side in [Side::Right, Side::Left] {
        for (m, link) in SIDE_MARKERS {
            let link = if link == "thorax" { link.to_string() } else { format!("{link}{}", side.suffix()) };
            v.push((format!("{}{m}", side.prefix()), link));
        }
    }
    v
}

/// Whether a marker (with or without side prefix) is a cluster marker (UA*, FA*).
pub fn is_cluster(name: &str) -> bool {
    let base = name.strip_prefix('R').or_else(|| name.strip_prefix('L')).unwrap_or(name);
    base.starts_with("UA") || base.starts_with("FA")
}

/// Splits "RLE" into (Right, "LE"); None for thorax markers and unknown names.
pub fn split_side(name: &str) -> Option<(Side, &str)> {
    let (side, base) =
        if let Some(b) = name.strip_prefix('R') { (Side::Right, b) } else { (Side::Left, name.strip_prefix('L')?) };
    SIDE_MARKERS.iter().any(|(m, _)| *m == base).then_some((side, base))
}

/// The default placement of a marker of [`marker_set`] from anatomy (see the constants):
/// thorax landmarks scaled by height, acromion above the shoulder centre by
/// `shoulder_drop_frac` × shoulder width, epicondyles ± half the elbow width about the
/// elbow centre (medio-laterally), styloids ± half the wrist width about the wrist
/// centre and metacarpal heads ± half the hand breadth about the grip point (both
/// antero-posteriorly, as in neutral forearm rotation the radial styloid and index are
/// forward), clusters at 35/50/65 % of the segment, 4 cm lateral. None for a name not
/// in the set.
pub fn default_marker(params: &ArmModelParams, name: &str) -> Option<MarkerDef> {
    let k = params.height_m / REF_STATURE_M;
    let mk = |link: String, offset: [f64; 3], weight: f64| {
        Some(MarkerDef { name: name.to_string(), link, offset: offset.map(|c| c + 0.0), weight })
    };
    if let Some((_, p)) = THORAX_LANDMARKS_REF_M.iter().find(|(n, _)| *n == name) {
        return mk("thorax".into(), p.map(|c| c * k), params.landmark_weight);
    }
    let (side, base) = split_side(name)?;
    let s = side.lateral_sign();
    let sx = side.suffix();
    let (lu, lf, lh) = (params.upper_arm().length_m, params.forearm().length_m, params.hand().length_m);
    let lw = params.landmark_weight;
    let cw = params.cluster_weight;
    let cluster = |link: &str, j: usize, len: f64| {
        let stagger = CLUSTER_STAGGER_M * (j as f64 - 1.0);
        mk(format!("{link}{sx}"), [stagger, -CLUSTER_FRACS[j] * len, s * CLUSTER_OFFSET_M], cw)
    };
    match base {
        "AC" => {
            let sh = params.shoulder(side);
            let drop = params.shoulder_drop_frac * params.shoulder_width_m();
            mk("thorax".into(), [sh[0], sh[1] + drop, sh[2]], lw)
        }
        "UA1" => cluster("humerus", 0, lu),
        "UA2" => cluster("humerus", 1, lu),
        "UA3" => cluster("humerus", 2, lu),
        "LE" => mk(format!("humerus{sx}"), [0.0, -lu, s * 0.5 * params.elbow_width_m], lw),
        "ME" => mk(format!("humerus{sx}"), [0.0, -lu, -s * 0.5 * params.elbow_width_m], lw),
        "FA1" => cluster("radius", 0, lf),
        "FA2" => cluster("radius", 1, lf),
        "FA3" => cluster("radius", 2, lf),
        "RS" => mk(format!("radius{sx}"), [0.5 * params.wrist_width_m, -lf, 0.0], lw),
        "US" => mk(format!("radius{sx}"), [-0.5 * params.wrist_width_m, -lf, 0.0], lw),
        "M2" => mk(format!("hand{sx}"), [0.5 * params.hand_breadth_m, -lh, 0.0], lw),
        "M5" => mk(format!("hand{sx}"), [-0.5 * params.hand_breadth_m, -lh, 0.0], lw),
        _ => None,
    }
}

/// All markers of [`marker_set`] at their default placements.
pub fn default_markers(params: &ArmModelParams) -> MarkerOffsets {
    let mut o = MarkerOffsets::default();
    for (n, _) in marker_set() {
        if let Some(m) = default_marker(params, &n) {
            o.insert(m);
        }
    }
    o
}

/// Every link name of the model [`arms_urdf`] writes.
pub fn link_names() -> Vec<String> {
    let mut v = vec!["world".to_string(), "thorax".to_string()];
    for side in [Side::Right, Side::Left] {
        for (_, child) in JOINT_LINKS {
            v.push(format!("{child}{}", side.suffix()));
        }
        v.push(format!("grip{}", side.suffix()));
    }
    v
}

/// A float as TOML text (Rust's `{:?}` always writes a decimal point or exponent).
fn toml_num(x: f64) -> String {
    format!("{:?}", x + 0.0)
}

/// Writes the marker sidecar (`[[marker]]` tables: name, link, offset (m, link frame),
/// weight) for every marker of [`marker_set`] — `offsets`' placement where it has one,
/// [`default_marker`] otherwise — followed by any other marker in `offsets`. Fails on a
/// non-finite offset or weight, a negative weight or a link the model does not have.
pub fn arms_markers_toml(params: &ArmModelParams, offsets: &MarkerOffsets) -> Result<String, AnthroError> {
    params.validate()?;
    let links = link_names();
    let set = marker_set();
    let mut list: Vec<MarkerDef> = Vec::new();
    for (name, _) in &set {
        match offsets.get(name).cloned().or_else(|| default_marker(params, name)) {
            Some(m) => list.push(m),
            None => return Err(AnthroError::NoPlacement { marker: name.clone() }),
        }
    }
    list.extend(offsets.markers.values().filter(|m| !set.iter().any(|(n, _)| *n == m.name)).cloned());
    let mut s = String::from(
        "# propel marker set for the arm model beside this file (anthro::arm_urdf).\n\
         # offset: m, in the link frame (ISB axes; at q = 0 parallel to the thorax frame).\n\
         # weight: inverse-kinematics weight (bony landmarks vs. soft-tissue clusters).\n",
    );
    for m in &list {
        if !links.contains(&m.link) {
            return Err(AnthroError::UnknownLink { marker: m.name.clone(), link: m.link.clone() });
        }
        if !m.offset.iter().all(|c| c.is_finite()) {
            return Err(AnthroError::MarkerOffset { marker: m.name.clone(), offset: m.offset });
        }
        if !(m.weight.is_finite() && m.weight >= 0.0) {
            return Err(AnthroError::MarkerWeight { marker: m.name.clone(), weight: m.weight });
        }
        if m.name.is_empty() || !m.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(AnthroError::MarkerName { marker: m.name.clone() });
        }
        let _ = write!(
            s,
            "\n[[marker]]\nname = \"{}\"\nlink = \"{}\"\noffset = [{}, {}, {}]\nweight = {}\n",
            m.name,
            m.link,
            toml_num(m.offset[0]),
            toml_num(m.offset[1]),
            toml_num(m.offset[2]),
            toml_num(m.weight)
        );
    }
    Ok(s)
}

/// Forward kinematics over a parsed URDF, for tests: composes every joint's
/// Trans(xyz) Rot_rpy Rot(axis, q) from the root in file order (parents first).
#[cfg(test)]
pub(crate) mod test_fk {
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
}

#[cfg(test)]
mod tests {
    use super::test_fk::{fk, point, rpy};
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn robot(p: &ArmModelParams) -> urdf_rs::Robot {
        urdf_rs::read_from_string(&arms_urdf(p).unwrap()).unwrap()
    }

    fn qmap(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
        pairs.iter().map(|(n, v)| (n.to_string(), *v)).collect()
    }

    fn rot_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
        [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]]
    }

    #[test]
    fn parses_with_14_revolute_joints_in_order() {
        let r = robot(&ArmModelParams::new(Sex::Male, 1.71, 57.6));
        let rev: Vec<&str> = r
            .joints
            .iter()
            .filter(|j| matches!(j.joint_type, urdf_rs::JointType::Revolute))
            .map(|j| j.name.as_str())
            .collect();
        let want = joint_names();
        assert_eq!(rev, want.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(rev[0], "shoulder_elv_plane_r");
        assert_eq!(rev[13], "wrist_dev_l");
        let mut links: Vec<&str> = r.links.iter().map(|l| l.name.as_str()).collect();
        links.sort();
        let mut want_links = link_names();
        want_links.sort();
        assert_eq!(links, want_links.iter().map(String::as_str).collect::<Vec<_>>());
        for n in ["thorax", "humerus_plane_r", "humerus_elv_r", "humerus_r", "ulna_r", "radius_r", "carpal_r"] {
            assert!(links.contains(&n), "{n}");
        }
        for n in ["hand_r", "grip_r", "hand_l", "grip_l"] {
            assert!(links.contains(&n), "{n}");
        }
        // Singularity margin: shoulder_elv lower limit 1 deg, not 0.
        let elv = r.joints.iter().find(|j| j.name == "shoulder_elv_r").unwrap();
        assert!((elv.limit.lower - 1f64.to_radians()).abs() < 1e-15);
        assert!((elv.limit.upper - 150f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn arm_length_at_zero_is_sum_of_segments() {
        for (sex, h, m) in [(Sex::Male, 1.71, 57.6), (Sex::Female, 1.62, 55.0)] {
            let mut p = ArmModelParams::new(sex, h, m);
            // A turned, shifted thorax: the arm still hangs along the thorax's -Y.
            p.thorax_position_m = [0.3, 1.1, -0.2];
            p.thorax_rotation = rot_rows(&rpy([0.1, -0.2, 0.3]));
            let poses = fk(&robot(&p), &BTreeMap::new());
            let total = p.upper_arm().length_m + p.forearm().length_m + p.hand().length_m;
            let want_total = deleva::length_m(sex, Segment::UpperArm, h)
                + deleva::length_m(sex, Segment::Forearm, h)
                + deleva::length_m(sex, Segment::Hand, h);
            assert!((total - want_total).abs() < 1e-15);
            let rth = Matrix3::from_fn(|i, j| p.thorax_rotation[i][j]);
            for side in [Side::Right, Side::Left] {
                let sx = side.suffix();
                let sh = poses[&format!("humerus_plane{sx}")].1;
                let grip = poses[&format!("grip{sx}")].1;
                let d = grip - sh;
                assert!((d.norm() - total).abs() < 1e-12, "{sex:?} {side:?}: {} vs {total}", d.norm());
                // Along the thorax's -Y.
                assert!((d + rth.column(1) * total).norm() < 1e-12);
                // Shoulder where the parameters put it.
                let want = Vector3::from(p.thorax_position_m) + rth * Vector3::from(p.shoulder(side));
                assert!((sh - want).norm() < 1e-12);
            }
        }
        // Measured lengths override de Leva's.
        let mut p = ArmModelParams::new(Sex::Male, 1.80, 80.0);
        p.upper_arm_length_m = Some(0.31);
        p.forearm_length_m = Some(0.25);
        p.hand_length_m = Some(0.09);
        let poses = fk(&robot(&p), &BTreeMap::new());
        let d = poses["grip_r"].1 - poses["humerus_r"].1;
        assert!((d.norm() - 0.65).abs() < 1e-12);
    }

    #[test]
    fn masses_are_de_levas() {
        let p = ArmModelParams::new(Sex::Female, 1.68, 62.0);
        let r = robot(&p);
        let mass = |n: &str| r.links.iter().find(|l| l.name == n).unwrap().inertial.mass.value;
        for sx in ["_r", "_l"] {
            assert!((mass(&format!("humerus{sx}")) - 0.0255 * 62.0).abs() < 1e-12);
            assert!((mass(&format!("radius{sx}")) - 0.0138 * 62.0).abs() < 1e-12);
            assert!((mass(&format!("hand{sx}")) - 0.0056 * 62.0).abs() < 1e-12);
            for n in ["humerus_plane", "humerus_elv", "ulna", "carpal", "grip"] {
                assert_eq!(mass(&format!("{n}{sx}")), 0.0);
            }
        }
        assert!((mass("thorax") - 0.1545 * 62.0).abs() < 1e-12);
        let hum = r.links.iter().find(|l| l.name == "humerus_r").unwrap();
        let l = deleva::length_m(Sex::Female, Segment::UpperArm, 1.68);
        assert!((hum.inertial.origin.xyz[1] + 0.5754 * l).abs() < 1e-12);
        assert!((hum.inertial.inertia.iyy - 0.0255 * 62.0 * (0.148 * l).powi(2)).abs() < 1e-15);
    }

    /// Every joint's axis and sign against the reference arms14.urdf (Z up): with the
    /// same segment lengths (de Leva, male 1.71 m, as arms14 was built) and the same q,
    /// our link poses relative to the shoulder must be arms14's turned into ISB axes,
    /// for both arms and random postures.
    #[test]
    fn axes_and_signs_match_reference_arms14() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/reference/arms14.urdf");
        let text = std::fs::read_to_string(path).expect("reference arms14.urdf");
        let reference = urdf_rs::read_from_string(&text).unwrap();
        let mut p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
        // arms14's grip point (0, 0.02, -0.06) in r_hand, turned into ISB: (0, -0.06, -0.02).
        p.grip_offset_m = Some([0.0, -0.06, -0.02]);
        let ours = robot(&p);
        // p_ISB = C p_Zup.
        let c = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
        let mut seed: u64 = 12345;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let names = joint_names();
        for _ in 0..20 {
            let mut q = BTreeMap::new();
            let mut qref = BTreeMap::new();
            for (i, n) in names.iter().enumerate() {
                let (lo, hi) = LIMITS_DEG[i % 7];
                let v = (lo + (hi - lo) * rnd()).to_radians();
                q.insert(n.clone(), v);
                let side = if i < 7 { "r_" } else { "l_" };
                qref.insert(format!("{side}{}", ARM_JOINTS[i % 7]), v);
            }
            let a = fk(&ours, &q);
            let b = fk(&reference, &qref);
            for (side, ours_sx, ref_px) in [(Side::Right, "_r", "r_"), (Side::Left, "_l", "l_")] {
                let (_, o_sh) = a[&format!("humerus_plane{ours_sx}")];
                let (_, r_sh) = b[&format!("{ref_px}humerus_plane")];
                for (ol, rl) in [("humerus", "humerus"), ("ulna", "ulna"), ("radius", "forearm"), ("hand", "hand")] {
                    let (ro, to) = a[&format!("{ol}{ours_sx}")];
                    let (rr, tr) = b[&format!("{ref_px}{rl}")];
                    // Positions relative to the shoulder; lengths in arms14 have 6 digits.
                    let dp = (to - o_sh) - c * (tr - r_sh);
                    assert!(dp.norm() < 2e-6, "{side:?} {ol}: {dp}");
                    let dr = ro - c * rr * c.transpose();
                    assert!(dr.norm() < 1e-12, "{side:?} {ol}: rotation differs by {}", dr.norm());
                }
                // The grip point (arms14's markers.json grip, mirrored for the left).
                let ref_grip = if side == Side::Right { [0.0, 0.02, -0.06] } else { [0.0, -0.02, -0.06] };
                let g_ours = a[&format!("grip{ours_sx}")].1 - o_sh;
                let g_ref = c * (point(&b, &format!("{ref_px}hand"), ref_grip) - r_sh);
                assert!((g_ours - g_ref).norm() < 2e-6, "{side:?} grip");
            }
        }
    }

    /// The conventions spelled out (positive angles), in the thorax frame.
    #[test]
    fn positive_angles_do_what_the_docs_say() {
        let p = ArmModelParams::new(Sex::Male, 1.75, 70.0);
        let r = robot(&p);
        let at = |q: &[(&str, f64)], link: &str, off: [f64; 3]| point(&fk(&r, &qmap(q)), link, off);
        let lf = p.forearm().length_m;
        for (sx, s) in [("_r", 1.0), ("_l", -1.0)] {
            let j = |n: &str| format!("{n}{sx}");
            let base_elbow = at(&[], &j("ulna"), [0.0; 3]);
            // Elevation in plane 0: abduction (elbow moves laterally).
            let e = at(&[(&j("shoulder_elv"), 0.5)], &j("ulna"), [0.0; 3]);
            assert!(s * (e.z - base_elbow.z) > 0.05 && (e.x - base_elbow.x).abs() < 1e-12);
            // Elevation in plane 90 deg: flexion (elbow moves forward).
            let e =
                at(&[(&j("shoulder_elv_plane"), 90f64.to_radians()), (&j("shoulder_elv"), 0.5)], &j("ulna"), [0.0; 3]);
            assert!(e.x - base_elbow.x > 0.05 && (e.z - base_elbow.z).abs() < 1e-12);
            // Elbow flexion: the wrist moves forward.
            let w = at(&[(&j("elbow_flex"), 0.5)], &j("carpal"), [0.0; 3]);
            assert!(w.x - base_elbow.x > 0.45 * lf);
            // Internal rotation with the elbow at 90 deg: the wrist moves medially.
            let w = at(
                &[(&j("elbow_flex"), std::f64::consts::FRAC_PI_2), (&j("shoulder_rot"), 0.5)],
                &j("carpal"),
                [0.0; 3],
            );
            assert!(s * (w.z - base_elbow.z) < -0.05);
            // Pronation: the thumb side (radial styloid, forward in neutral) turns medially.
            let rs = default_marker(&p, if s > 0.0 { "RRS" } else { "LRS" }).unwrap().offset;
            let a = at(&[(&j("pro_sup"), 0.5)], &j("radius"), rs);
            let b = at(&[], &j("radius"), rs);
            assert!(s * (a.z - b.z) < -0.01);
            // Wrist flexion: the hand moves towards the palm (medially in neutral).
            let g0 = at(&[], &j("grip"), [0.0; 3]);
            let g = at(&[(&j("wrist_flex"), 0.5)], &j("grip"), [0.0; 3]);
            assert!(s * (g.z - g0.z) < -0.02);
            // Radial deviation: the hand moves towards the thumb (forward in neutral).
            let g = at(&[(&j("wrist_dev"), 0.3)], &j("grip"), [0.0; 3]);
            assert!(g.x - g0.x > 0.01);
        }
    }

    /// The contract with propel's own loader: `crate::model` reads the URDF and the
    /// sidecar as written, and its forward kinematics puts every marker where the
    /// independent composition above does.
    #[test]
    fn loads_with_propels_model_loader() {
        let mut p = ArmModelParams::new(Sex::Female, 1.66, 61.0);
        p.thorax_position_m = [-0.4, 1.0, 0.02];
        p.thorax_rotation = rot_rows(&rpy([0.05, 0.1, -0.08]));
        let urdf = arms_urdf(&p).unwrap();
        let mut model = crate::model::urdf::load_str(&urdf, "model.urdf").unwrap();
        let toml_text = arms_markers_toml(&p, &MarkerOffsets::default()).unwrap();
        let specs = crate::model::markers::parse_markers(toml_text.as_bytes(), "model.markers.toml").unwrap();
        model.set_markers(&specs).unwrap();
        let names: Vec<&str> = model.joint_names().collect();
        assert_eq!(names, joint_names().iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(model.markers().len(), 30);
        assert!((model.total_mass() - 2.0 * (0.0255 + 0.0138 + 0.0056) * 61.0).abs() < 1e-12);
        let q: Vec<f64> = (0..14).map(|i| 0.1 + 0.05 * i as f64).collect();
        let mut data = crate::dynamics::Data::new(&model);
        crate::dynamics::kinematics::frames_forward_kinematics(&model, &mut data, &q).unwrap();
        let poses = fk(&urdf_rs::read_from_string(&urdf).unwrap(), &joint_names().into_iter().zip(q).collect());
        let defs = default_markers(&p);
        for (k, m) in model.markers().iter().enumerate() {
            let d = &defs.markers[&m.name];
            let want = point(&poses, &d.link, d.offset);
            assert!((data.marker_world[k] - want).norm() < 1e-12, "{}", m.name);
            assert_eq!(m.weight, d.weight);
        }
    }

    #[test]
    fn rpy_round_trip() {
        for r in [[0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [-2.0, 1.2, 3.0], [0.4, std::f64::consts::FRAC_PI_2, 0.0]] {
            let m = rpy(r);
            let back = rpy(matrix_to_rpy(&rot_rows(&m)));
            assert!((m - back).norm() < 1e-9, "{r:?}");
        }
    }

    #[test]
    fn marker_sidecar_lists_the_lab_set() {
        let p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
        let text = arms_markers_toml(&p, &MarkerOffsets::default()).unwrap();
        let v: toml::Value = toml::from_str(&text).unwrap();
        let arr = v["marker"].as_array().unwrap();
        // The lab's 31 markers minus the lever marker.
        let mut want: Vec<String> = ["IJ", "PX", "C7", "T8"].iter().map(|s| s.to_string()).collect();
        for side in ["R", "L"] {
            for m in ["AC", "UA1", "UA2", "UA3", "LE", "ME", "FA1", "FA2", "FA3", "RS", "US", "M2", "M5"] {
                want.push(format!("{side}{m}"));
            }
        }
        let names: Vec<&str> = arr.iter().map(|m| m["name"].as_str().unwrap()).collect();
        assert_eq!(names, want.iter().map(String::as_str).collect::<Vec<_>>());
        let links = link_names();
        for m in arr {
            let t = m.as_table().unwrap();
            let mut keys: Vec<&str> = t.keys().map(String::as_str).collect();
            keys.sort();
            assert_eq!(keys, ["link", "name", "offset", "weight"]);
            assert!(links.contains(&m["link"].as_str().unwrap().to_string()));
            let w = m["weight"].as_float().unwrap();
            let n = m["name"].as_str().unwrap();
            assert_eq!(w, if n.contains("UA") || n.contains("FA") { 0.5 } else { 1.0 }, "{n}");
        }
        let get = |n: &str| arr.iter().find(|m| m["name"].as_str() == Some(n)).unwrap();
        assert_eq!(get("RLE")["link"].as_str(), Some("humerus_r"));
        assert_eq!(get("LUS")["link"].as_str(), Some("radius_l"));
        assert_eq!(get("LFA2")["link"].as_str(), Some("radius_l"));
        assert_eq!(get("RM5")["link"].as_str(), Some("hand_r"));
        assert_eq!(get("RAC")["link"].as_str(), Some("thorax"));
        // Epicondyles straddle the elbow centre (0, -L, 0) by the elbow width.
        let off = |n: &str| -> Vec<f64> {
            get(n)["offset"].as_array().unwrap().iter().map(|x| x.as_float().unwrap()).collect()
        };
        let (le, me) = (off("RLE"), off("RME"));
        let lu = p.upper_arm().length_m;
        assert!((le[1] + lu).abs() < 1e-12 && (me[1] + lu).abs() < 1e-12);
        assert!((le[2] - me[2] - p.elbow_width_m).abs() < 1e-12 && le[2] > 0.0);
        let (lle, lme) = (off("LLE"), off("LME"));
        assert!(lle[2] < 0.0 && (lme[2] - lle[2] - p.elbow_width_m).abs() < 1e-12);
        // An override replaces the default.
        let mut o = MarkerOffsets::default();
        o.insert(MarkerDef { name: "RLE".into(), link: "humerus_r".into(), offset: [0.01, -0.3, 0.04], weight: 2.0 });
        let v: toml::Value = toml::from_str(&arms_markers_toml(&p, &o).unwrap()).unwrap();
        let m = v["marker"].as_array().unwrap().iter().find(|m| m["name"].as_str() == Some("RLE")).unwrap().clone();
        assert_eq!(m["weight"].as_float(), Some(2.0));
        assert_eq!(m["offset"].as_array().unwrap()[1].as_float(), Some(-0.3));
        // Bad overrides are errors, not files.
        o.insert(MarkerDef { name: "RLE".into(), link: "femur_r".into(), offset: [0.0; 3], weight: 1.0 });
        assert!(arms_markers_toml(&p, &o).unwrap_err().to_string().contains("femur_r"));
        o.insert(MarkerDef { name: "RLE".into(), link: "humerus_r".into(), offset: [f64::NAN, 0.0, 0.0], weight: 1.0 });
        assert!(arms_markers_toml(&p, &o).is_err());
    }

    #[test]
    fn default_thorax_landmarks_define_the_thorax_frame() {
        // The ISB construction on the default landmarks gives the identity frame.
        let p = ArmModelParams::new(Sex::Male, 1.60, 60.0);
        let g = |n: &str| Vector3::from(default_marker(&p, n).unwrap().offset);
        let (ij, px, c7, t8) = (g("IJ"), g("PX"), g("C7"), g("T8"));
        let y = ((ij + c7) * 0.5 - (px + t8) * 0.5).normalize();
        let z = (c7 - ij).cross(&((px + t8) * 0.5 - ij)).normalize();
        assert!((y - Vector3::y()).norm() < 1e-15 && (z - Vector3::z()).norm() < 1e-15);
    }

    #[test]
    fn invalid_params_are_errors() {
        let mut p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
        p.thorax_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        assert!(matches!(arms_urdf(&p).unwrap_err(), AnthroError::NotRotation { .. }));
        let mut p = ArmModelParams::new(Sex::Male, 1.71, 57.6);
        p.forearm_length_m = Some(f64::NAN);
        assert!(arms_urdf(&p).unwrap_err().to_string().contains("forearm_length_m"));
        let mut p = ArmModelParams::new(Sex::Male, f64::INFINITY, 57.6);
        assert!(arms_urdf(&p).is_err());
        p.height_m = 1.7;
        p.shoulder_r_m[0] = f64::NAN;
        assert!(arms_markers_toml(&p, &MarkerOffsets::default()).is_err());
    }
}
