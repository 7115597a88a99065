//! Anthropometrics and the subject's arm model (Kinetics Toolkit's `anthropometrics`
//! in spirit):
//!
//! * [`deleva`]: de Leva (1996) segment masses, lengths, centres of mass and radii of
//!   gyration, scaled to a subject's height and mass;
//! * [`arm_urdf`]: the two 7-DOF arms on a fixed thorax as a URDF (ISB world, gravity
//!   (0, -9.81, 0)) and its marker sidecar, from [`arm_urdf::ArmModelParams`];
//! * [`static_refine`]: segment lengths, thorax pose, shoulder centres and marker
//!   offsets measured from a static trial.
//!
//! * [`subject_model`]: the `[model]` section and the subject's model built from it, the body
//!   and the static trial's marker means.
//!
//! The `model` stage reads the static trial and writes the files. Errors: [`AnthroError`].

pub mod arm_urdf;
pub mod deleva;
mod error;
pub mod static_refine;
pub mod subject_model;

pub use arm_urdf::{ArmModelParams, MarkerDef, MarkerOffsets, arms_markers_toml, arms_urdf};
pub use deleva::{Segment, SegmentParams, segment};
pub use error::AnthroError;
pub use static_refine::refine;
pub use subject_model::{CalibrationMode, ModelConfig};
