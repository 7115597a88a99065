//! Calibration of the subject's arm model from movement trials, for labs without a static trial
//! (functional calibration; `[model] calibration = "functional"`, or `"auto"` without a static
//! trial). It needs both the model builder (`anthro`) and inverse kinematics (`ik`), so it sits
//! on the floor above them.
//!
//! [`functional()`] works on the subject's propulsion trials (lab-frame markers, m), each
//! re-expressed frame by frame in the ISB thorax frame (`ik::thorax`); all frames of the trials
//! are pooled. It estimates:
//!
//! * **Shoulder (glenohumeral) centres**: a least-squares sphere fitted to the elbow centre's
//!   path (mid LE, ME) in the thorax frame ([`sphere_fit`]); an effective thoraco-humeral pivot
//!   that absorbs the shoulder girdle's motion (docs/ik_marker_mapping.md, section 5). When the
//!   fit is implausible (radius outside 0.5–1.5 × de Leva's upper arm, or residual > 10 mm) the
//!   acromion rule (`shoulder_drop_frac` below the mean acromion marker) is used, and said so.
//! * **Segment lengths** (median per-frame distances, the two sides averaged; a length set in
//!   `[model]` wins): upper arm = shoulder centre to elbow centre, forearm = elbow centre to
//!   wrist centre (mid RS, US), hand = wrist centre to the 3rd metacarpal head `M3` (or to
//!   mid(M2, M5) without it).
//! * **Landmark breadths** per side (median LE–ME, RS–US; M2/M5 relative to M3 in the hand
//!   frame): the epicondyles, styloids and metacarpals placed about their joint centres.
//! * **Thorax markers** (IJ, PX, C7, T8, RAC, LAC): fixed at their mean thorax-frame
//!   positions, weight 0 (they have no unknowns in the IK; their residuals are reported).
//! * **Cluster markers** (the model's UA*/FA* and the `[model.clusters]` markers): from a first
//!   IK pass on the bony landmarks only, each marker's per-coordinate median position in its
//!   bone frame over the frames where that bone has a pose, per trial; the placement is the
//!   median over the trials (so one trial with swapped labels does not move it), and a trial
//!   more than [`functional::CLUSTER_DISAGREE_M`] from it is named in the notes.
//!
//! Every value comes with its source, its spread (median absolute deviation of the per-frame
//! values, or the median distance from the estimate) and the frames it used. Errors:
//! [`CalibrationError`].

mod error;
pub mod functional;

pub use error::CalibrationError;
pub use functional::{CalibrationTrial, FunctionalOptions, functional, has_landmarks, sphere_fit};
