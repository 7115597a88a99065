//! Signal processing used by the `preprocess` stage: pure functions on `f64` slices
//! (no I/O, no data frames). Missing samples are NaN; every function here either
//! skips them explicitly or says how they propagate. Work and allocations are
//! proportional to the input length.
//!
//! - [`butterworth`]: Butterworth low-pass design (bilinear transform with pre-warping,
//!   cascaded biquads) and zero-lag forward-backward filtering (`filtfilt`, scipy
//!   semantics: odd reflection padding, steady-state initial conditions), with Winter's
//!   dual-pass cutoff correction, and a NaN-aware variant that filters each finite run.
//! - [`spline`]: cubic interpolating spline on non-uniform knots (natural, not-a-knot or
//!   clamped ends), solved with the Thomas algorithm.
//! - [`gapfill`]: fills short interior NaN gaps with a local cubic spline (or linearly),
//!   for scalar series and 3-D point trajectories.
//! - [`resample`]: resampling a uniformly sampled series onto another uniform time grid
//!   (linear or cubic spline), NaN-propagating.
//! - [`residual`]: Winter's residual analysis for choosing a low-pass cutoff.
//! - [`window`]: min and max of a signal over a time window (a cycle).

pub mod butterworth;
pub mod gapfill;
pub mod resample;
pub mod residual;
pub mod spline;
pub mod window;

pub use butterworth::{
    Biquad, FilterError, butter_lowpass, butter_lowpass_dual_pass, filtfilt, filtfilt_lowpass, filtfilt_nan_segments,
    filtfilt_padded,
};
pub use gapfill::{Gap, GapFill, GapReport, fill_gaps, fill_gaps_points};
pub use resample::{Interp, resample_uniform, resample_uniform_points};
pub use residual::{ResidualAnalysis, ResidualFit, residual_analysis};
pub use spline::{CubicSpline, SplineBoundary, SplineError};
