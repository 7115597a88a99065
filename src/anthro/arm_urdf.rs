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

/// Per-side markers the model knows but does not place by default (not in [`marker_set`]): the
/// 3rd metacarpal head `M3` (on `hand`, at the grip point). Functional calibration
/// (`crate::calibration`) places it when the recording has it.
pub const OPTIONAL_SIDE_MARKERS: [(&str, &str); 1] = [("M3", "hand")];

/// Every model marker name a marker map may use: [`marker_set`] plus
/// [`OPTIONAL_SIDE_MARKERS`] with both side prefixes.
pub fn known_marker_names() -> Vec<String> {
    let mut v: Vec<String> = marker_set().into_iter().map(|(n, _)| n).collect();
    for side in [Side::Right, Side::Left] {
        v.extend(OPTIONAL_SIDE_MARKERS.iter().map(|(m, _)| format!("{}{m}", side.prefix())));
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

/// Forward kinematics over a parsed URDF, for tests (also [`super::static_refine`]'s).
#[cfg(test)]
pub(crate) mod test_fk;

#[cfg(test)]
mod tests;
