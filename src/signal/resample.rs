//! Resampling a uniformly sampled series onto another uniform time grid.
//!
//! Input sample `i` is at time `start_in + i / rate_in` (s); output sample `j` at
//! `start_out + j / rate_out` (s). An output time that coincides with an input sample
//! (within 1e-9 samples plus 1e-12 relative, to absorb rounding) takes that sample's
//! value. Otherwise it lies between input samples `i` and `i + 1` and is
//! - [`Interp::Linear`]: the straight line between them;
//! - [`Interp::Cubic`]: the not-a-knot cubic spline through the maximal run of finite
//!   samples containing them (C², exact for cubic polynomials; a run of 2 samples gives
//!   the line, of 3 the parabola).
//!
//! NaN propagation: the output is NaN when either neighbour `i`, `i + 1` is not finite
//! (or the coinciding sample is), and outside the input's time range
//! `[start_in, start_in + (n − 1)/rate_in]`. No anti-alias filtering is done: when
//! downsampling, low-pass the input first (e.g. with
//! [`filtfilt_lowpass`](crate::signal::butterworth::filtfilt_lowpass) at a cutoff below
//! `rate_out / 2`).

use super::butterworth::finite_runs;
use super::spline::{SplineBoundary, solve_moments};

/// Interpolation method for [`resample_uniform`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interp {
    Linear,
    Cubic,
}

/// Second derivatives (per sample²) of the not-a-knot spline through each finite run of
/// `x`, knots at the sample indices; NaN at non-finite samples.
fn run_moments(x: &[f64]) -> Vec<f64> {
    let mut m = vec![f64::NAN; x.len()];
    let (mut knots, mut mm, mut scratch) = (Vec::new(), Vec::new(), Vec::new());
    for (start, end) in finite_runs(x) {
        let (Some(y), Some(dst)) = (x.get(start..end), m.get_mut(start..end)) else { continue };
        if y.len() < 2 {
            dst.fill(0.0);
            continue;
        }
        knots.clear();
        knots.extend((0..y.len()).map(|i| i as f64));
        solve_moments(&knots, y, SplineBoundary::NotAKnot, &mut mm, &mut scratch);
        dst.copy_from_slice(&mm);
    }
    m
}

/// Resamples `x`, sampled at `rate_in` (Hz) with its first sample at `start_in` (s), to
/// `n_out` samples at `rate_out` (Hz) starting at `start_out` (s), interpolating with
/// `method` (see the module docs for NaN propagation). Output samples outside the input's
/// time range are NaN; non-finite or non-positive rates or non-finite start times give
/// all-NaN output. The output has exactly `n_out` samples (allocated by the caller's
/// request). Downsampling callers must low-pass filter first.
pub fn resample_uniform(
    x: &[f64],
    rate_in: f64,
    start_in: f64,
    rate_out: f64,
    start_out: f64,
    n_out: usize,
    method: Interp,
) -> Vec<f64> {
    let mut out = vec![f64::NAN; n_out];
    let valid = |v: f64| v.is_finite();
    if x.is_empty() || ![rate_in, rate_out, start_in, start_out].into_iter().all(valid) {
        return out;
    }
    if rate_in <= 0.0 || rate_out <= 0.0 {
        return out;
    }
    let m = match method {
        Interp::Cubic => run_moments(x),
        Interp::Linear => Vec::new(),
    };
    let last = (x.len() - 1) as f64;
    let offset = (start_out - start_in) * rate_in;
    let ratio = rate_in / rate_out;
    for (j, o) in out.iter_mut().enumerate() {
        // position in input samples
        let u = offset + j as f64 * ratio;
        let tol = 1e-9 + 1e-12 * u.abs();
        if !(u >= -tol && u <= last + tol) {
            continue;
        }
        let r = u.round();
        if (u - r).abs() <= tol {
            if let Some(&v) = x.get(r as usize) {
                *o = if v.is_finite() { v } else { f64::NAN };
            }
            continue;
        }
        let i = u.floor() as usize;
        let (Some(&y0), Some(&y1)) = (x.get(i), x.get(i + 1)) else { continue };
        if !(y0.is_finite() && y1.is_finite()) {
            continue;
        }
        let b = u - i as f64;
        let a = 1.0 - b;
        *o = match method {
            Interp::Linear => a * y0 + b * y1,
            Interp::Cubic => {
                let (Some(&m0), Some(&m1)) = (m.get(i), m.get(i + 1)) else { continue };
                a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) / 6.0
            }
        };
    }
    out
}

/// [`resample_uniform`] for 3-D point trajectories (`rate_in`, `rate_out` in Hz,
/// `start_in`, `start_out` in s, `n_out` samples): a point is missing when any coordinate
/// is not finite, and an output point is either fully finite or all NaN.
pub fn resample_uniform_points(
    p: &[[f64; 3]],
    rate_in: f64,
    start_in: f64,
    rate_out: f64,
    start_out: f64,
    n_out: usize,
    method: Interp,
) -> Vec<[f64; 3]> {
    let mut out = vec![[f64::NAN; 3]; n_out];
    let mut coord = Vec::with_capacity(p.len());
    for c in 0..3 {
        coord.clear();
        coord.extend(p.iter().map(|q| if q.iter().all(|v| v.is_finite()) { q[c] } else { f64::NAN }));
        let r = resample_uniform(&coord, rate_in, start_in, rate_out, start_out, n_out, method);
        for (o, v) in out.iter_mut().zip(r) {
            o[c] = v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn ramp_is_exact() {
        // x(t) = 3 + 2t sampled at 100 Hz from t = 0.5 s
        let x: Vec<f64> = (0..101).map(|i| 3.0 + 2.0 * (0.5 + i as f64 / 100.0)).collect();
        for method in [Interp::Linear, Interp::Cubic] {
            let y = resample_uniform(&x, 100.0, 0.5, 37.0, 0.51, 37, method);
            for (j, v) in y.iter().enumerate() {
                let t = 0.51 + j as f64 / 37.0;
                assert!((v - (3.0 + 2.0 * t)).abs() < 1e-12, "{method:?} {j}: {v}");
            }
        }
    }

    #[test]
    fn sine_100_to_120_cubic() {
        let f = 2.0;
        let x: Vec<f64> = (0..500).map(|i| (2.0 * PI * f * i as f64 / 100.0).sin()).collect();
        // last input sample at 4.99 s; 120 Hz grid from 0 to 4.99 s
        let n_out = 599;
        let y = resample_uniform(&x, 100.0, 0.0, 120.0, 0.0, n_out, Interp::Cubic);
        for (j, v) in y.iter().enumerate() {
            let t = j as f64 / 120.0;
            assert!((v - (2.0 * PI * f * t).sin()).abs() < 1e-4, "{j}: {v}");
        }
        // the next 120 Hz sample (4.9917 s) is past the last input sample
        let y = resample_uniform(&x, 100.0, 0.0, 120.0, 0.0, n_out + 1, Interp::Cubic);
        assert!(y[n_out].is_nan());
    }

    #[test]
    fn nan_propagation_and_range() {
        let mut x: Vec<f64> = (0..20).map(|i| i as f64).collect();
        x[10] = f64::NAN;
        // same rate, shifted by half a sample: outputs between 9 and 10 and between 10 and 11 are NaN
        for method in [Interp::Linear, Interp::Cubic] {
            let y = resample_uniform(&x, 10.0, 0.0, 10.0, -0.05, 22, method);
            assert!(y[0].is_nan()); // before the first sample
            assert!(y[10].is_nan() && y[11].is_nan());
            assert!(y[20].is_nan() && y[21].is_nan()); // after the last sample (1.9 s)
            for j in (1..10).chain(12..20) {
                assert!((y[j] - (j as f64 - 0.5)).abs() < 1e-12, "{method:?} {j}: {}", y[j]);
            }
            // coinciding samples: the sample itself, NaN at the NaN
            let y = resample_uniform(&x, 10.0, 0.0, 10.0, 0.0, 20, method);
            assert!(y[10].is_nan());
            assert_eq!(y[9], 9.0);
            assert_eq!(y[11], 11.0);
        }
        assert!(resample_uniform(&[], 10.0, 0.0, 10.0, 0.0, 3, Interp::Cubic).iter().all(|v| v.is_nan()));
        assert!(resample_uniform(&x, 0.0, 0.0, 10.0, 0.0, 3, Interp::Cubic).iter().all(|v| v.is_nan()));
        assert!(resample_uniform(&x, 10.0, f64::NAN, 10.0, 0.0, 3, Interp::Linear).iter().all(|v| v.is_nan()));
        assert_eq!(resample_uniform(&[1.0], 10.0, 2.0, 5.0, 2.0, 2, Interp::Cubic)[0], 1.0);
    }

    #[test]
    fn points_joint_nan() {
        let mut p: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 2.0 * i as f64, -(i as f64)]).collect();
        p[4][1] = f64::NAN;
        let q = resample_uniform_points(&p, 1.0, 0.0, 2.0, 0.0, 19, Interp::Cubic);
        assert_eq!(q.len(), 19);
        for (j, v) in q.iter().enumerate() {
            let t = j as f64 / 2.0;
            if (3.0 < t && t < 5.0) || t == 4.0 {
                assert!(v.iter().all(|c| c.is_nan()), "{j}: {v:?}");
            } else {
                assert!((v[0] - t).abs() < 1e-12 && (v[1] - 2.0 * t).abs() < 1e-12 && (v[2] + t).abs() < 1e-12);
            }
        }
    }
}
