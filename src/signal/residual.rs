//! Winter's residual analysis for choosing a low-pass cutoff (Winter 2009, *Biomechanics
//! and Motor Control of Human Movement*, 4th ed., §3.4.4.3).
//!
//! For each cutoff `fc` of a scan, the signal is filtered with the zero-lag 2nd-order
//! Butterworth low-pass ([`filtfilt_lowpass`](crate::signal::butterworth::filtfilt_lowpass),
//! dual-pass corrected) and the residual `R(fc) = sqrt(mean((x − x̂_fc)²))` is computed.
//! Above the signal's bandwidth the residual is almost all noise and falls roughly
//! linearly with `fc`; a least-squares line is fitted to that part of the curve, here the
//! top [`FIT_FRACTION`] (40 %) of the scanned range `[fc_max − 0.4·(fc_max − fc_min), fc_max]`
//! (at least the last two cutoffs). Its intercept `a` (at `fc = 0`) estimates the rms of
//! the noise, and the chosen cutoff is where `R(fc)` first falls to `a` (linearly
//! interpolated between scanned cutoffs). The scan must reach well above the signal band
//! so that the fitted part is noise only; for a 2 Hz signal with white noise at 100 Hz the
//! intercept stays within a few % of the noise rms for `fc_max` from 15 to 45 Hz.
//!
//! NaN samples are allowed: each finite run longer than the filter padding (9 samples) is
//! filtered on its own and the mean is over the samples of those runs.

use super::butterworth::{FilterError, butter_lowpass_dual_pass, default_padlen, filtfilt_into, finite_runs};

/// Fraction of the scanned cutoff range (its top end) used for the noise line.
pub const FIT_FRACTION: f64 = 0.4;

/// Largest number of cutoffs in one scan.
pub const MAX_SCAN: usize = 10_000;

/// Filter order used for the analysis (single pass; 4th-order zero-lag overall).
const ORDER: usize = 2;

/// The straight line `R ≈ intercept + slope·fc` fitted to the noise part of the residual curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualFit {
    /// Residual at `fc = 0` (units of `x`): the noise rms estimate.
    pub intercept: f64,
    /// Units of `x` per Hz (negative for a noisy signal).
    pub slope: f64,
    /// Lowest cutoff used for the fit (Hz).
    pub from_hz: f64,
    /// Highest cutoff used for the fit (Hz).
    pub to_hz: f64,
    /// Number of scanned cutoffs in the fit.
    pub points: usize,
}

/// Result of [`residual_analysis`].
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualAnalysis {
    /// Scanned cutoffs (Hz), increasing.
    pub cutoffs_hz: Vec<f64>,
    /// `R(fc)` for each cutoff (units of `x`).
    pub residuals: Vec<f64>,
    /// The noise line.
    pub fit: ResidualFit,
    /// Where `R(fc)` first falls to the intercept (Hz): `Some(fc_min)` if it already is at
    /// or below it at `fc_min` (start the scan lower), `None` if it never falls to it in
    /// the scanned range (e.g. a noise-free signal, whose intercept is ≈ 0).
    pub cutoff_hz: Option<f64>,
    /// Number of samples the residuals are averaged over.
    pub samples: usize,
}

/// Residual analysis of `x` sampled at `rate_hz` (Hz) over cutoffs `fc_min, fc_min + step,
/// …, ≤ fc_max` (all Hz; `0 < fc_min < fc_max < rate_hz/2`, `step > 0`, 3 to [`MAX_SCAN`]
/// cutoffs). See the module docs for the method and the fit range. Errors when the
/// parameters are invalid or no finite run is longer than the filter padding.
pub fn residual_analysis(
    x: &[f64],
    rate_hz: f64,
    fc_min: f64,
    fc_max: f64,
    step: f64,
) -> Result<ResidualAnalysis, FilterError> {
    // Validates rate and the two ends of the scan.
    butter_lowpass_dual_pass(ORDER, fc_min, rate_hz)?;
    butter_lowpass_dual_pass(ORDER, fc_max, rate_hz)?;
    if !(step.is_finite() && step > 0.0) {
        return Err(FilterError::InvalidScan("step must be finite and > 0 Hz"));
    }
    if fc_max <= fc_min {
        return Err(FilterError::InvalidScan("fc_max must be above fc_min"));
    }
    let span = (fc_max - fc_min) / step;
    if span.is_nan() || span >= MAX_SCAN as f64 {
        return Err(FilterError::InvalidScan("too many cutoffs (at most 10000)"));
    }
    // span ≥ 0 and < MAX_SCAN, so the cast is exact after floor.
    let count = (span + 1e-9).floor() as usize + 1;
    if count < 3 {
        return Err(FilterError::InvalidScan("the scan needs at least 3 cutoffs"));
    }
    let cutoffs_hz: Vec<f64> = (0..count).map(|i| fc_min + i as f64 * step).collect();

    let padlen = default_padlen(ORDER / 2);
    let runs: Vec<(usize, usize)> = finite_runs(x).filter(|(s, e)| e - s > padlen).collect();
    let samples: usize = runs.iter().map(|(s, e)| e - s).sum();
    if samples == 0 {
        return Err(FilterError::TooShort { len: x.len(), needed: padlen + 1 });
    }
    let longest = runs.iter().map(|(s, e)| e - s).max().unwrap_or(0);
    let mut ext = Vec::with_capacity(longest + 2 * padlen);
    let mut filtered = vec![0.0; longest];
    let mut residuals = Vec::with_capacity(count);
    for &fc in &cutoffs_hz {
        // fc ≤ fc_max (within rounding) was validated; clamp guards the last step's rounding.
        let sections = butter_lowpass_dual_pass(ORDER, fc.min(fc_max), rate_hz)?;
        let mut sum = 0.0;
        for &(s, e) in &runs {
            let (Some(src), Some(dst)) = (x.get(s..e), filtered.get_mut(..e - s)) else { continue };
            filtfilt_into(src, &sections, padlen, &mut ext, dst);
            sum += src.iter().zip(dst.iter()).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
        }
        residuals.push((sum / samples as f64).sqrt());
    }

    // Noise line over the top FIT_FRACTION of the range (at least 2 points).
    let fit_from = fc_max - FIT_FRACTION * (fc_max - fc_min);
    let first_fit = cutoffs_hz.iter().position(|&f| f >= fit_from - 1e-9 * step).unwrap_or(0).min(count - 2);
    let (fx, fy) = (&cutoffs_hz[first_fit..], &residuals[first_fit..]);
    let k = fx.len() as f64;
    let mx = fx.iter().sum::<f64>() / k;
    let my = fy.iter().sum::<f64>() / k;
    let sxy: f64 = fx.iter().zip(fy).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = fx.iter().map(|a| (a - mx) * (a - mx)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let fit = ResidualFit {
        intercept,
        slope,
        from_hz: fx.first().copied().unwrap_or(fc_min),
        to_hz: fx.last().copied().unwrap_or(fc_max),
        points: fx.len(),
    };

    let cutoff_hz = match residuals.iter().position(|&r| r <= intercept) {
        None => None,
        Some(0) => Some(fc_min),
        Some(i) => {
            let (r0, r1) = (residuals[i - 1], residuals[i]);
            let (f0, f1) = (cutoffs_hz[i - 1], cutoffs_hz[i]);
            Some(f0 + (r0 - intercept) / (r0 - r1) * (f1 - f0))
        }
    };
    Ok(ResidualAnalysis { cutoffs_hz, residuals, fit, cutoff_hz, samples })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// splitmix64 → uniform (0, 1) → Box–Muller standard normal.
    struct Noise(u64);
    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
        }
    }

    fn sine_2hz(n: usize) -> Vec<f64> {
        (0..n).map(|i| (2.0 * PI * 2.0 * i as f64 / 100.0).sin()).collect()
    }

    #[test]
    fn noisy_sine_cutoff_between_3_and_10_hz() {
        let mut noise = Noise(42);
        let sigma = 0.05;
        let x: Vec<f64> = sine_2hz(3000).into_iter().map(|v| v + sigma * noise.normal()).collect();
        let r = residual_analysis(&x, 100.0, 1.0, 20.0, 0.5).unwrap();
        assert_eq!(r.cutoffs_hz.len(), 39);
        assert_eq!(r.samples, 3000);
        let fc = r.cutoff_hz.unwrap();
        assert!((3.0..=10.0).contains(&fc), "chosen cutoff {fc} Hz, fit {:?}", r.fit);
        // the intercept estimates the noise rms
        assert!((r.fit.intercept / sigma - 1.0).abs() < 0.25, "{:?}", r.fit);
        assert!(r.fit.slope < 0.0);
        assert!((r.fit.from_hz - 12.5).abs() < 1e-12 && r.fit.to_hz == 20.0 && r.fit.points == 16);
        // the residual falls with the cutoff
        assert!(r.residuals.windows(2).all(|w| w[1] <= w[0] + 1e-12));
    }

    #[test]
    fn noise_free_intercept_near_zero() {
        let x = sine_2hz(3000);
        let r = residual_analysis(&x, 100.0, 1.0, 20.0, 0.5).unwrap();
        assert!(r.fit.intercept.abs() < 0.01, "{:?}", r.fit);
    }

    #[test]
    fn gaps_and_bad_parameters() {
        let mut x = sine_2hz(1000);
        for v in &mut x[400..420] {
            *v = f64::NAN;
        }
        let r = residual_analysis(&x, 100.0, 1.0, 20.0, 0.5).unwrap();
        assert_eq!(r.samples, 980);
        assert!(r.residuals.iter().all(|v| v.is_finite()));
        assert!(residual_analysis(&x, 100.0, 1.0, 60.0, 0.5).is_err());
        assert!(residual_analysis(&x, 100.0, 5.0, 1.0, 0.5).is_err());
        assert!(residual_analysis(&x, 100.0, 1.0, 20.0, 0.0).is_err());
        assert!(residual_analysis(&x, 100.0, 1.0, 20.0, 1e-6).is_err());
        assert!(residual_analysis(&x, 100.0, 1.0, 1.5, 0.5).is_err());
        assert!(residual_analysis(&[1.0; 5], 100.0, 1.0, 20.0, 0.5).is_err());
    }
}
