//! [`AnthroError`]: why an arm model, its URDF, its marker set or a static-trial refinement
//! cannot be made. Each variant carries the field, marker or link concerned and the offending
//! value; the Display texts name them.

/// An error of the anthropometric model ([`super::arm_urdf`], [`super::static_refine`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnthroError {
    /// A `[model]` value out of range.
    #[error(transparent)]
    Setting(#[from] crate::settings::SettingError),
    /// A number of [`super::ArmModelParams`] outside its range (or not finite).
    #[error("arm model: {field} = {value} is outside {lo}..{hi}")]
    OutOfRange { field: &'static str, value: f64, lo: f64, hi: f64 },
    /// A point of [`super::ArmModelParams`] (m) with a non-finite or absurd (≥ 1 km) coordinate.
    #[error("arm model: {field} = {value:?} must be finite (m)")]
    NotFinite { field: &'static str, value: [f64; 3] },
    /// `thorax_rotation` is not orthonormal with determinant +1.
    #[error("arm model: thorax_rotation {rotation:?} is not a rotation matrix (orthonormal, det +1)")]
    NotRotation { rotation: [[f64; 3]; 3] },
    /// A marker of the model's set has neither a given nor a default placement.
    #[error("marker {marker}: no placement")]
    NoPlacement { marker: String },
    /// A marker placed on a link the arm model does not have.
    #[error("marker {marker}: link {link:?} is not in the arm model")]
    UnknownLink { marker: String, link: String },
    /// A marker offset (m, link frame) with a non-finite coordinate.
    #[error("marker {marker}: offset {offset:?} is not finite")]
    MarkerOffset { marker: String, offset: [f64; 3] },
    /// A negative or non-finite inverse-kinematics weight.
    #[error("marker {marker}: weight {weight} must be finite and >= 0")]
    MarkerWeight { marker: String, weight: f64 },
    /// A marker name with characters other than A-Z a-z 0-9 _ -.
    #[error("marker {marker:?}: names use only A-Z a-z 0-9 _ -")]
    MarkerName { marker: String },
    /// Thorax landmarks missing from a static trial (names in IJ, PX, C7, T8 order).
    #[error("missing {}", .markers.join(", "))]
    MissingThoraxMarkers { markers: Vec<&'static str> },
    /// IJ, PX, C7, T8 do not span a frame.
    #[error("IJ, PX, C7, T8 are (nearly) collinear or coincident")]
    DegenerateThorax,
    /// A measured marker placement on a link of no arm model (a bug in the refinement).
    #[error("internal: marker {marker} on unknown link {link}")]
    RefinedMarkerLink { marker: String, link: String },
}
