//! Butterworth low-pass filters and zero-lag (forward-backward) filtering.
//!
//! Design: the analog Butterworth prototype of even order `N` is split into `N/2`
//! second-order sections and mapped to the z-plane with the bilinear transform,
//! pre-warping the cutoff (`K = tan(π·fc/fs)`), so the digital single-pass magnitude is
//! exactly `|H(e^{jω})|² = 1 / (1 + (tan(ω/2)/K)^{2N})`. Sections are normalised
//! (`a[0] = 1`) and ordered like scipy's `butter(..., output='sos')` (the section with
//! poles closest to the unit circle last). For order 2 and `Wn = 0.1` the coefficients
//! equal scipy's `butter(2, 0.1)`.
//!
//! Application: [`filtfilt`] follows scipy's `sosfiltfilt` with `padtype='odd'`: the
//! signal is extended at both ends by odd reflection (`2·x[0] − x[k]`) of
//! `3·(2·sections + 1)` samples (9 for order 2, equal to scipy `filtfilt`'s
//! `3·max(len(a), len(b))`), each pass starts from the steady state for its first
//! sample (scipy's `sosfilt_zi` scaled by that sample), the forward output is filtered
//! again backwards, and the padding is removed. The result has zero phase and the
//! squared single-pass magnitude.
//!
//! Dual-pass correction (Winter 2009, *Biomechanics and Motor Control of Human
//! Movement*, 4th ed., §3.4.4): filtering twice lowers the −3 dB point, so the single
//! pass is designed with its pre-warped cutoff divided by
//! `C = (2^{1/2} − 1)^{1/(2N)}` (0.802 for order 2, Winter's `(2^{1/n} − 1)^{1/4}` with
//! `n = 2` passes). Applying the correction to the warped frequency (as Winter does,
//! `ωc = tan(π·fc/fs)/C`) makes the whole zero-lag filter exactly −3 dB at `fc`.

use std::f64::consts::{PI, SQRT_2};

/// Largest filter order accepted (a bound on the design's allocation).
pub const MAX_ORDER: usize = 32;

/// Errors from filter design and application.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("filter order must be even and between 2 and {max}, got {order}")]
    InvalidOrder { order: usize, max: usize },
    #[error("sampling rate must be finite and > 0 Hz, got {0} Hz")]
    InvalidRate(f64),
    #[error("cutoff must be finite, > 0 Hz and below the Nyquist frequency {nyquist_hz} Hz, got {cutoff_hz} Hz")]
    InvalidCutoff { cutoff_hz: f64, nyquist_hz: f64 },
    #[error("signal has {len} samples; zero-lag filtering needs at least {needed}")]
    TooShort { len: usize, needed: usize },
    #[error("sample {index} is not finite; use filtfilt_nan_segments for signals with gaps")]
    NonFinite { index: usize },
    #[error("invalid filter section {index}: a[0] must be finite and non-zero and all coefficients finite")]
    InvalidSection { index: usize },
    #[error("invalid cutoff scan: {0}")]
    InvalidScan(&'static str),
}

/// One second-order section `H(z) = (b0 + b1 z⁻¹ + b2 z⁻²) / (a0 + a1 z⁻¹ + a2 z⁻²)`.
/// Sections produced here have `a[0] = 1`; [`filtfilt`] normalises any other non-zero `a[0]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 3],
}

impl Biquad {
    /// Coefficients divided by `a[0]`; `None` when `a[0]` is zero or any coefficient is not finite.
    fn normalised(&self) -> Option<Biquad> {
        let a0 = self.a[0];
        if a0 == 0.0 || !self.a.iter().chain(self.b.iter()).all(|c| c.is_finite()) {
            return None;
        }
        Some(Biquad { b: self.b.map(|c| c / a0), a: self.a.map(|c| c / a0) })
    }
}

fn check_rate(rate_hz: f64) -> Result<(), FilterError> {
    if rate_hz.is_finite() && rate_hz > 0.0 { Ok(()) } else { Err(FilterError::InvalidRate(rate_hz)) }
}

fn check_order(order: usize) -> Result<(), FilterError> {
    if (2..=MAX_ORDER).contains(&order) && order.is_multiple_of(2) {
        Ok(())
    } else {
        Err(FilterError::InvalidOrder { order, max: MAX_ORDER })
    }
}

fn check_cutoff(cutoff_hz: f64, rate_hz: f64) -> Result<(), FilterError> {
    check_rate(rate_hz)?;
    let nyquist_hz = rate_hz / 2.0;
    if cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < nyquist_hz {
        Ok(())
    } else {
        Err(FilterError::InvalidCutoff { cutoff_hz, nyquist_hz })
    }
}

/// Sections of an even-order Butterworth low-pass whose pre-warped analog cutoff is
/// `k = tan(π·fc/fs)` (any `k > 0`).
fn design_warped(order: usize, k: f64) -> Vec<Biquad> {
    let k2 = k * k;
    (0..order / 2)
        .rev()
        .map(|i| {
            // Pole pair at angle θ from the imaginary axis: s² + 2·sin(θ)·s + 1 (normalised).
            let theta = PI * (2 * i + 1) as f64 / (2 * order) as f64;
            let q = 2.0 * theta.sin();
            let d = k2 + q * k + 1.0;
            let g = k2 / d;
            Biquad { b: [g, 2.0 * g, g], a: [1.0, 2.0 * (k2 - 1.0) / d, (k2 - q * k + 1.0) / d] }
        })
        .collect()
}

/// Single-pass Butterworth low-pass of even `order` (2, 4, …, [`MAX_ORDER`]) with its
/// −3 dB point at `cutoff_hz` (Hz) for a signal sampled at `rate_hz` (Hz), as cascaded
/// biquads. `cutoff_hz` must be in `(0, rate_hz/2)`. No dual-pass correction is applied
/// (see [`butter_lowpass_dual_pass`]).
pub fn butter_lowpass(order: usize, cutoff_hz: f64, rate_hz: f64) -> Result<Vec<Biquad>, FilterError> {
    check_order(order)?;
    check_cutoff(cutoff_hz, rate_hz)?;
    Ok(design_warped(order, (PI * cutoff_hz / rate_hz).tan()))
}

/// Winter's dual-pass correction factor `C = (√2 − 1)^{1/(2·order)}` (dimensionless):
/// 0.802 for order 2. The single pass of a forward-backward filter is designed with its
/// pre-warped cutoff `tan(π·fc/fs)/C`.
pub fn dual_pass_correction(order: usize) -> f64 {
    (SQRT_2 - 1.0).powf(1.0 / (2.0 * order as f64))
}

/// Sections for one pass of a zero-lag (forward-backward) Butterworth low-pass whose
/// overall −3 dB point is `cutoff_hz` (Hz) at `rate_hz` (Hz): the single pass is designed
/// with pre-warped cutoff `tan(π·cutoff_hz/rate_hz) / C`, `C` from [`dual_pass_correction`].
pub fn butter_lowpass_dual_pass(order: usize, cutoff_hz: f64, rate_hz: f64) -> Result<Vec<Biquad>, FilterError> {
    check_order(order)?;
    check_cutoff(cutoff_hz, rate_hz)?;
    let k = (PI * cutoff_hz / rate_hz).tan() / dual_pass_correction(order);
    Ok(design_warped(order, k))
}

/// Padding (samples) added at each end by [`filtfilt`]: `3·(2·sections + 1)`, scipy's
/// `sosfiltfilt` default. The input must be longer than this.
pub fn default_padlen(n_sections: usize) -> usize {
    n_sections.saturating_mul(2).saturating_add(1).saturating_mul(3)
}

/// Runs `buf` through one section in place (direct form II transposed), starting from the
/// steady state for a constant input equal to `level`.
fn section_pass(buf: &mut [f64], s: &Biquad, level: f64) {
    let [b0, b1, b2] = s.b;
    let [_, a1, a2] = s.a;
    let dc = (b0 + b1 + b2) / (1.0 + a1 + a2);
    let dc = if dc.is_finite() { dc } else { 0.0 };
    let mut z0 = (b1 + b2 - (a1 + a2) * dc) * level;
    let mut z1 = (b2 - a2 * dc) * level;
    for v in buf.iter_mut() {
        let x = *v;
        let y = b0 * x + z0;
        z0 = b1 * x - a1 * y + z1;
        z1 = b2 * x - a2 * y;
        *v = y;
    }
}

/// Runs `buf` through the cascade in place, each section starting from the steady state
/// for a constant input equal to `buf[0]` (scipy `sosfilt_zi(sos) * x[0]`).
fn cascade_pass(buf: &mut [f64], sections: &[Biquad]) {
    let Some(&first) = buf.first() else { return };
    let mut level = first;
    for s in sections {
        section_pass(buf, s, level);
        let dc = (s.b[0] + s.b[1] + s.b[2]) / (1.0 + s.a[1] + s.a[2]);
        level *= if dc.is_finite() { dc } else { 0.0 };
    }
}

/// Zero-lag filtering of `x` into `out` (same length) with normalised `sections` and
/// `padlen` samples of odd reflection at each end. Requires `x.len() > padlen` and
/// `out.len() == x.len()`; `ext` is reused scratch.
pub(crate) fn filtfilt_into(x: &[f64], sections: &[Biquad], padlen: usize, ext: &mut Vec<f64>, out: &mut [f64]) {
    let n = x.len();
    let (Some(&first), Some(&last)) = (x.first(), x.last()) else { return };
    if n <= padlen || out.len() != n {
        return;
    }
    ext.clear();
    // Odd reflection: 2·x[0] − x[padlen..=1], x, 2·x[n−1] − x[n−2..=n−1−padlen].
    ext.extend(x.get(1..=padlen).unwrap_or(&[]).iter().rev().map(|&v| 2.0 * first - v));
    ext.extend_from_slice(x);
    ext.extend(x.get(n - 1 - padlen..n - 1).unwrap_or(&[]).iter().rev().map(|&v| 2.0 * last - v));
    cascade_pass(ext, sections);
    ext.reverse();
    cascade_pass(ext, sections);
    ext.reverse();
    if let Some(mid) = ext.get(padlen..padlen + n) {
        out.copy_from_slice(mid);
    }
}

fn normalise_all(sections: &[Biquad]) -> Result<Vec<Biquad>, FilterError> {
    sections.iter().enumerate().map(|(index, s)| s.normalised().ok_or(FilterError::InvalidSection { index })).collect()
}

/// Zero-phase forward-backward application of `sections` to `x` (scipy `sosfiltfilt`,
/// `padtype='odd'`, default `padlen`, see the module docs). The magnitude response is the
/// square of the single pass's. `x` must be finite and longer than
/// [`default_padlen`]`(sections.len())` samples. Units of the output are those of `x`.
pub fn filtfilt(x: &[f64], sections: &[Biquad]) -> Result<Vec<f64>, FilterError> {
    filtfilt_padded(x, sections, default_padlen(sections.len()))
}

/// [`filtfilt`] with `padlen` samples of odd reflection at each end instead of the scipy
/// default (scipy's `padlen` argument). A longer padding lets the start-up transient of
/// each pass decay before the data, which reduces edge errors on trends (a pad of a few
/// impulse-response lengths makes the result on a straight line exact); `x` must be
/// finite and longer than `padlen` samples.
pub fn filtfilt_padded(x: &[f64], sections: &[Biquad], padlen: usize) -> Result<Vec<f64>, FilterError> {
    let sections = normalise_all(sections)?;
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(FilterError::NonFinite { index });
    }
    if x.len() <= padlen {
        return Err(FilterError::TooShort { len: x.len(), needed: padlen + 1 });
    }
    let mut ext = Vec::with_capacity(x.len().saturating_add(padlen.saturating_mul(2)));
    let mut out = vec![0.0; x.len()];
    filtfilt_into(x, &sections, padlen, &mut ext, &mut out);
    Ok(out)
}

/// Zero-lag Butterworth low-pass of `x` sampled at `rate_hz` (Hz). `cutoff_hz` (Hz) is the
/// −3 dB point of the whole forward-backward filter (Winter's dual-pass correction is
/// applied to the single-pass design, see [`butter_lowpass_dual_pass`]); `order` is the
/// single-pass order (even, ≥ 2; the usual choice is 2, giving a 4th-order zero-lag
/// filter). `x` must be finite and longer than `3·(order + 1)` samples (9 for order 2).
pub fn filtfilt_lowpass(x: &[f64], cutoff_hz: f64, rate_hz: f64, order: usize) -> Result<Vec<f64>, FilterError> {
    let sections = butter_lowpass_dual_pass(order, cutoff_hz, rate_hz)?;
    filtfilt(x, &sections)
}

/// Like [`filtfilt_lowpass`] (`cutoff_hz` in Hz is the −3 dB point of the zero-lag filter,
/// `rate_hz` in Hz, `order` even ≥ 2) for signals with gaps: every maximal run of finite
/// samples is filtered on its own, with its own edge padding. Non-finite samples (NaN,
/// ±inf) are copied to the output unchanged. Runs shorter than `min_len` samples, or not
/// longer than the padding ([`default_padlen`]`(order/2)`, 9 samples for order 2), are
/// copied unfiltered.
pub fn filtfilt_nan_segments(
    x: &[f64],
    cutoff_hz: f64,
    rate_hz: f64,
    order: usize,
    min_len: usize,
) -> Result<Vec<f64>, FilterError> {
    let sections = butter_lowpass_dual_pass(order, cutoff_hz, rate_hz)?;
    let padlen = default_padlen(sections.len());
    let mut out = x.to_vec();
    let mut ext = Vec::new();
    for (start, end) in finite_runs(x) {
        let len = end - start;
        if len < min_len || len <= padlen {
            continue;
        }
        if let (Some(src), Some(dst)) = (x.get(start..end), out.get_mut(start..end)) {
            filtfilt_into(src, &sections, padlen, &mut ext, dst);
        }
    }
    Ok(out)
}

/// Iterator over maximal runs `(start, end)` (end exclusive) of finite samples.
pub(crate) fn finite_runs(x: &[f64]) -> impl Iterator<Item = (usize, usize)> + '_ {
    let mut i = 0;
    std::iter::from_fn(move || {
        while x.get(i).is_some_and(|v| !v.is_finite()) {
            i += 1;
        }
        if i >= x.len() {
            return None;
        }
        let start = i;
        while x.get(i).is_some_and(|v| v.is_finite()) {
            i += 1;
        }
        Some((start, i))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// |H(e^{jω})| of a cascade evaluated directly from the coefficients (complex arithmetic).
    fn magnitude(sections: &[Biquad], f_hz: f64, rate_hz: f64) -> f64 {
        let w = 2.0 * PI * f_hz / rate_hz;
        sections
            .iter()
            .map(|s| {
                // Σ c_k e^{-jkω}
                let poly = |c: &[f64; 3]| {
                    let re = c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos();
                    let im = -c[1] * w.sin() - c[2] * (2.0 * w).sin();
                    (re * re + im * im).sqrt()
                };
                poly(&s.b) / poly(&s.a)
            })
            .product()
    }

    /// Analog Butterworth magnitude with bilinear pre-warping: 1/sqrt(1 + (tan(πf/fs)/K)^(2N)).
    fn analog_prewarped(order: usize, k: f64, f_hz: f64, rate_hz: f64) -> f64 {
        let r = (PI * f_hz / rate_hz).tan() / k;
        1.0 / (1.0 + r.powi(2 * order as i32)).sqrt()
    }

    /// Amplitude of the `f_hz` component of `y` by projection (y must hold whole periods).
    fn amplitude(y: &[f64], f_hz: f64, rate_hz: f64, offset: usize) -> f64 {
        let n = y.len() as f64;
        let (mut s, mut c) = (0.0, 0.0);
        for (i, v) in y.iter().enumerate() {
            let t = (i + offset) as f64 / rate_hz;
            s += v * (2.0 * PI * f_hz * t).sin();
            c += v * (2.0 * PI * f_hz * t).cos();
        }
        2.0 * (s * s + c * c).sqrt() / n
    }

    #[test]
    fn scipy_butter_2_01() {
        // scipy.signal.butter(2, 0.1): Wn is relative to Nyquist, so fc = 0.05·fs.
        let s = butter_lowpass(2, 5.0, 100.0).unwrap();
        assert_eq!(s.len(), 1);
        let b = [0.02008337, 0.04016673, 0.02008337];
        let a = [1.0, -1.56101808, 0.64135154];
        for k in 0..3 {
            assert!((s[0].b[k] - b[k]).abs() < 1e-7, "b{k} = {}", s[0].b[k]);
            assert!((s[0].a[k] - a[k]).abs() < 1e-7, "a{k} = {}", s[0].a[k]);
        }
    }

    #[test]
    fn single_pass_matches_prewarped_analog_butterworth() {
        let rate = 200.0;
        for order in [2usize, 4, 6, 8] {
            let fc = 13.0;
            let s = butter_lowpass(order, fc, rate).unwrap();
            assert_eq!(s.len(), order / 2);
            let k = (PI * fc / rate).tan();
            for f in [0.0, 1.0, 6.5, 13.0, 20.0, 26.0, 50.0, 90.0] {
                let got = magnitude(&s, f, rate);
                let want = analog_prewarped(order, k, f, rate);
                assert!((got - want).abs() < 1e-9, "order {order} f {f}: {got} vs {want}");
            }
            assert!((magnitude(&s, fc, rate) - 1.0 / SQRT_2).abs() < 1e-12);
        }
    }

    #[test]
    fn winter_correction_factor() {
        // Winter: (2^(1/2) - 1)^(1/4) = 0.802 for two passes of a 2nd-order filter.
        assert!((dual_pass_correction(2) - 0.802).abs() < 5e-4);
        assert!((dual_pass_correction(2) - (2f64.sqrt() - 1.0).powf(0.25)).abs() < 1e-15);
    }

    fn sine(f_hz: f64, rate_hz: f64, n: usize) -> Vec<f64> {
        (0..n).map(|i| (2.0 * PI * f_hz * i as f64 / rate_hz).sin()).collect()
    }

    #[test]
    fn dual_pass_response_at_fc_and_around() {
        let (rate, fc) = (100.0, 6.0);
        for order in [2usize, 4] {
            let c = dual_pass_correction(order);
            let k = (PI * fc / rate).tan() / c;
            let sections = butter_lowpass_dual_pass(order, fc, rate).unwrap();
            for (f, expect) in [
                (fc, 1.0 / SQRT_2),
                (0.5 * fc, analog_prewarped(order, k, 0.5 * fc, rate).powi(2)),
                (2.0 * fc, analog_prewarped(order, k, 2.0 * fc, rate).powi(2)),
            ] {
                // the same expectation straight from the coefficients
                let from_coeffs = magnitude(&sections, f, rate).powi(2);
                assert!((from_coeffs - expect).abs() < 1e-9 * expect.max(1e-3));
                let x = sine(f, rate, 2000);
                let y = filtfilt_lowpass(&x, fc, rate, order).unwrap();
                // 10 s in the middle: whole periods for 3, 6 and 12 Hz
                let amp = amplitude(&y[500..1500], f, rate, 500);
                assert!((amp / expect - 1.0).abs() < 0.01, "order {order} f {f}: {amp} vs {expect}");
            }
        }
    }

    #[test]
    fn zero_phase_symmetric_pulse() {
        let n = 801;
        let c = 400;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let d = (i as f64 - c as f64) / 5.0;
                (-d * d).exp() + if (i as isize - c as isize).abs() <= 3 { 1.0 } else { 0.0 }
            })
            .collect();
        let y = filtfilt_lowpass(&x, 4.0, 100.0, 2).unwrap();
        for k in 1..300 {
            assert!((y[c + k] - y[c - k]).abs() < 1e-9, "asymmetry at ±{k}: {} {}", y[c + k], y[c - k]);
        }
        let argmax = y.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
        assert_eq!(argmax, c);
    }

    #[test]
    fn dc_gain_one_no_edge_ringing() {
        let x = vec![123.25; 50];
        for order in [2usize, 4, 8] {
            let y = filtfilt_lowpass(&x, 3.0, 100.0, order).unwrap();
            for v in &y {
                assert!((v - 123.25).abs() < 1e-9, "{v}");
            }
        }
        // A ramp continues itself under odd reflection: the edges stay on it.
        let ramp: Vec<f64> = (0..200).map(|i| 1.0 + 0.01 * i as f64).collect();
        let y = filtfilt_lowpass(&ramp, 5.0, 100.0, 2).unwrap();
        // With scipy's 9-sample pad the start-up transients reach the edges: the error there
        // is a fraction of one sample's increment (0.01), and vanishes inside.
        for (i, (a, b)) in y.iter().zip(&ramp).enumerate() {
            let tol = if (60..140).contains(&i) { 1e-9 } else { 3e-3 };
            assert!((a - b).abs() < tol, "{i}: {a} vs {b}");
        }
        // With a long pad the transients decay inside the padding: exact at the edges too.
        let sections = butter_lowpass_dual_pass(2, 5.0, 100.0).unwrap();
        let y = filtfilt_padded(&ramp, &sections, 150).unwrap();
        for (a, b) in y.iter().zip(&ramp) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert!(matches!(filtfilt_padded(&ramp, &sections, 200), Err(FilterError::TooShort { .. })));
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(matches!(butter_lowpass(3, 5.0, 100.0), Err(FilterError::InvalidOrder { .. })));
        assert!(matches!(butter_lowpass(0, 5.0, 100.0), Err(FilterError::InvalidOrder { .. })));
        assert!(matches!(butter_lowpass(2, 50.0, 100.0), Err(FilterError::InvalidCutoff { .. })));
        assert!(matches!(butter_lowpass(2, f64::NAN, 100.0), Err(FilterError::InvalidCutoff { .. })));
        assert!(matches!(butter_lowpass(2, 5.0, 0.0), Err(FilterError::InvalidRate(_))));
        assert!(matches!(
            filtfilt_lowpass(&[1.0; 9], 5.0, 100.0, 2),
            Err(FilterError::TooShort { len: 9, needed: 10 })
        ));
        assert!(filtfilt_lowpass(&[1.0; 10], 5.0, 100.0, 2).is_ok());
        let mut x = vec![0.0; 50];
        x[7] = f64::NAN;
        assert_eq!(filtfilt_lowpass(&x, 5.0, 100.0, 2), Err(FilterError::NonFinite { index: 7 }));
        assert!(filtfilt(&[], &[]).is_err());
        let bad = Biquad { b: [1.0, 0.0, 0.0], a: [0.0, 0.0, 0.0] };
        assert_eq!(filtfilt(&[0.0; 20], &[bad]), Err(FilterError::InvalidSection { index: 0 }));
    }

    #[test]
    fn nan_segments_filtered_separately() {
        let rate = 100.0;
        let mut x: Vec<f64> = (0..300).map(|i| (i as f64 * 0.05).sin() + if i % 2 == 0 { 0.1 } else { -0.1 }).collect();
        for v in &mut x[100..110] {
            *v = f64::NAN;
        }
        // a 5-sample island between two gaps: too short to pad, copied unfiltered
        for v in &mut x[200..250] {
            *v = f64::NAN;
        }
        for v in &mut x[255..260] {
            *v = f64::NAN;
        }
        let y = filtfilt_nan_segments(&x, 6.0, rate, 2, 20).unwrap();
        assert!(y[100..110].iter().all(|v| v.is_nan()));
        assert!(y[200..250].iter().all(|v| v.is_nan()));
        assert!(y[255..260].iter().all(|v| v.is_nan()));
        assert_eq!(&y[250..255], &x[250..255]);
        // runs of length >= min_len equal the filter applied to that run alone
        for (s, e) in [(0usize, 100usize), (110, 200)] {
            let alone = filtfilt_lowpass(&x[s..e], 6.0, rate, 2).unwrap();
            assert_eq!(&y[s..e], &alone[..]);
        }
        // the last run (40 samples) is shorter than min_len = 50: left unfiltered
        let y = filtfilt_nan_segments(&x, 6.0, rate, 2, 50).unwrap();
        assert_eq!(&y[260..300], &x[260..300]);
        assert!(filtfilt_nan_segments(&[f64::NAN; 4], 6.0, rate, 2, 0).unwrap().iter().all(|v| v.is_nan()));
        assert!(filtfilt_nan_segments(&[], 6.0, rate, 2, 0).unwrap().is_empty());
    }
}
