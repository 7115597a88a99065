//! SmartWheel dynamic offset removal (Chénier, Champagne, Desroches and Gagnon 2017, "Unbiasing
//! the estimation of pushrim kinetics ...").
//!
//! When the hands are off the rim, a SmartWheel channel (a force or moment component, or a raw
//! strain channel) should read zero, but it carries an offset that repeats once per wheel turn:
//! `y ≈ a·sin θ + b·cos θ + c`, θ the wheel angle in rad. The three coefficients are fitted by
//! linear least squares on the recovery samples only (a mask, e.g. from [`super::detect_cycles`]
//! on |Mz|), then the fitted offset is evaluated at every sample's θ and subtracted from the whole
//! channel. The fit uses a QR factorisation (modified Gram–Schmidt on the three columns), so the
//! normal equations' loss of precision is avoided.
//!
//! NaN in `y` or `θ` excludes the sample from the fit and stays NaN in the output.

/// Relative size below which a design column counts as linearly dependent on the others
/// (e.g. θ constant over the mask, so sin θ and cos θ are multiples of the constant column).
const RANK_TOL: f64 = 1e-9;

/// Fits `y = a·sin θ + b·cos θ + c` by least squares over the samples `i` with `mask[i]` true and
/// `y[i]`, `theta[i]` finite. `y` in any unit (N, N·m, counts), `theta` in rad. Returns
/// `[a, b, c]` in the unit of `y`, or None when the three slices differ in length, fewer than 3
/// samples qualify, or the samples do not determine the three coefficients (θ range too narrow).
pub fn fit_offsets(y: &[f64], theta: &[f64], mask: &[bool]) -> Option<[f64; 3]> {
    if y.len() != theta.len() || y.len() != mask.len() {
        return None;
    }
    // Columns: sin θ, cos θ, 1, then the right-hand side.
    let mut cols: [Vec<f64>; 4] = Default::default();
    for ((&v, &t), &m) in y.iter().zip(theta).zip(mask) {
        if m && v.is_finite() && t.is_finite() {
            cols[0].push(t.sin());
            cols[1].push(t.cos());
            cols[2].push(1.0);
            cols[3].push(v);
        }
    }
    if cols[2].len() < 3 {
        return None;
    }
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    // Modified Gram–Schmidt: A = Q R, with R upper triangular (3×3), and Qᵀ y accumulated as the
    // 4th column is orthogonalised against each q.
    let mut r = [[0.0f64; 3]; 3];
    let mut qty = [0.0f64; 3];
    for k in 0..3 {
        let (ck, later) = cols.get_mut(k..)?.split_first_mut()?;
        let norm = dot(ck, ck).sqrt();
        if norm.is_nan() || norm <= 0.0 {
            return None;
        }
        ck.iter_mut().for_each(|v| *v /= norm);
        r[k][k] = norm;
        for (off, cj) in later.iter_mut().enumerate() {
            let d = dot(ck, cj);
            cj.iter_mut().zip(ck.iter()).for_each(|(v, q)| *v -= d * q);
            let j = k + 1 + off;
            if j < 3 {
                r[k][j] = d;
            } else {
                qty[k] = d;
            }
        }
    }
    // Rank check: each diagonal entry of R against the original column norm (|col| = sqrt(n) for
    // the constant column, at most that for sin/cos).
    let scale = (cols[2].len() as f64).sqrt();
    if r.iter().enumerate().any(|(k, row)| row[k].is_nan() || row[k] <= RANK_TOL * scale) {
        return None;
    }
    // Back substitution R x = Qᵀ y.
    let mut x = [0.0f64; 3];
    for k in (0..3).rev() {
        let s: f64 = ((k + 1)..3).map(|j| r[k][j] * x[j]).sum();
        x[k] = (qty[k] - s) / r[k][k];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The fitted offset `a·sin θ + b·cos θ + c` subtracted from every sample of `y`: `coef` is
/// `[a, b, c]` from [`fit_offsets`] (unit of `y`), `theta` in rad. The output has the length of
/// the shorter slice; NaN in `y` or `theta` gives NaN.
pub fn subtract_offsets(y: &[f64], theta: &[f64], coef: [f64; 3]) -> Vec<f64> {
    let [a, b, c] = coef;
    y.iter().zip(theta).map(|(&v, &t)| v - (a * t.sin() + b * t.cos() + c)).collect()
}

/// Fits the offsets on the `mask`ed (recovery) samples and removes them from the whole channel
/// `y` (any unit; `theta` in rad). None when [`fit_offsets`] gives None.
pub fn remove_offsets(y: &[f64], theta: &[f64], mask: &[bool]) -> Option<Vec<f64>> {
    fit_offsets(y, theta, mask).map(|coef| subtract_offsets(y, theta, coef))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Synthetic wheel: θ turning at 3 rad/s for 10 s at 240 Hz, offset a sin θ + b cos θ + c,
    /// pushes (half-sine bumps of 80 units) for 0.4 s of every 1 s cycle.
    fn synthetic(a: f64, b: f64, c: f64) -> (Vec<f64>, Vec<f64>, Vec<bool>, Vec<f64>) {
        let n = 2400;
        let mut y = Vec::new();
        let mut th = Vec::new();
        let mut mask = Vec::new();
        let mut push = Vec::new();
        for i in 0..n {
            let t = i as f64 / 240.0;
            let theta = 0.3 + 3.0 * t + 0.2 * (1.7 * t).sin();
            let phase = t.fract();
            let p = if phase < 0.4 { 80.0 * (std::f64::consts::PI * phase / 0.4).sin() } else { 0.0 };
            th.push(theta);
            y.push(a * theta.sin() + b * theta.cos() + c + p);
            mask.push(phase >= 0.45);
            push.push(p);
        }
        (y, th, mask, push)
    }

    /// Small deterministic generator (xorshift64*), mapped to a zero-mean uniform in [-h, h].
    struct Noise(u64);
    impl Noise {
        fn next(&mut self, h: f64) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
            (2.0 * u - 1.0) * h
        }
    }

    #[test]
    fn recovers_known_coefficients_without_noise() {
        let (a, b, c) = (3.5, -2.25, 7.0);
        let (y, th, mask, push) = synthetic(a, b, c);
        let coef = fit_offsets(&y, &th, &mask).unwrap();
        assert!((coef[0] - a).abs() < 1e-9 && (coef[1] - b).abs() < 1e-9 && (coef[2] - c).abs() < 1e-9, "{coef:?}");
        let clean = remove_offsets(&y, &th, &mask).unwrap();
        for (u, p) in clean.iter().zip(&push) {
            assert!((u - p).abs() < 1e-9);
        }
    }

    #[test]
    fn recovers_coefficients_with_seeded_noise() {
        let (a, b, c) = (-4.0, 6.0, 12.0);
        let (mut y, th, mask, _) = synthetic(a, b, c);
        let mut g = Noise(0x9E37_79B9_7F4A_7C15);
        // Uniform ±1.5 (sd 0.87); ~1300 recovery samples: standard error about 0.03.
        y.iter_mut().for_each(|v| *v += g.next(1.5));
        let coef = fit_offsets(&y, &th, &mask).unwrap();
        assert!((coef[0] - a).abs() < 0.15 && (coef[1] - b).abs() < 0.15 && (coef[2] - c).abs() < 0.15, "{coef:?}");
    }

    #[test]
    fn nan_and_degenerate_inputs() {
        let (a, b, c) = (1.0, 2.0, 3.0);
        let (mut y, th, mask, _) = synthetic(a, b, c);
        y[1500] = f64::NAN;
        let coef = fit_offsets(&y, &th, &mask).unwrap();
        assert!((coef[0] - a).abs() < 1e-9);
        assert!(remove_offsets(&y, &th, &mask).unwrap()[1500].is_nan());
        // Constant θ: sin and cos are collinear with the constant.
        assert_eq!(fit_offsets(&[1.0, 2.0, 3.0, 4.0], &[0.5; 4], &[true; 4]), None);
        // Too few samples, mismatched lengths, nothing selected.
        assert_eq!(fit_offsets(&[1.0, 2.0], &[0.0, 1.0], &[true, true]), None);
        assert_eq!(fit_offsets(&[1.0, 2.0, 3.0], &[0.0, 1.0], &[true, true, true]), None);
        assert_eq!(fit_offsets(&y, &th, &vec![false; y.len()]), None);
        // Exactly determined by three distinct angles: y = 1·sin + 0·cos + 2.
        let t = [0.0, 1.0, 2.5];
        let v: Vec<f64> = t.iter().map(|x: &f64| x.sin() + 2.0).collect();
        let coef = fit_offsets(&v, &t, &[true; 3]).unwrap();
        assert!((coef[0] - 1.0).abs() < 1e-12 && coef[1].abs() < 1e-12 && (coef[2] - 2.0).abs() < 1e-12);
    }

    /// fei-nta trial 2, right SmartWheel: pushes from |Mz| (2 N·m up, 1 N·m down, peak >= 5 N·m),
    /// then the force offsets fitted on the recoveries (0.05 s margins). The notes give the push
    /// onsets (0.88, 1.93, 2.93, 3.87, 4.88 s) and say |F| stays at 5–20 N between pushes.
    #[test]
    fn fei_nta_sw2_offsets() {
        use crate::cycles::{CycleRule, detect_cycles};
        use crate::readers::{ReadOptions, read_path};
        use crate::series::Samples;
        let p = format!("{}/../shared/data/fei-nta-propulsion/day2/trial-02/SW2-02.csv", env!("CARGO_MANIFEST_DIR"));
        let p = std::path::Path::new(&p);
        if !p.exists() {
            eprintln!("skipped: {} not found", p.display());
            return;
        }
        let rec = read_path(p, &ReadOptions::default()).expect("read SW2-02.csv");
        let ts = rec.stream("kinetics").expect("kinetics");
        let Samples::Point(m) = &ts.channel("moment").expect("moment").samples else { panic!("moment") };
        let Samples::Point(f) = &ts.channel("force").expect("force").samples else { panic!("force") };
        let Samples::Scalar(th) = &ts.channel("wheel_angle").expect("angle").samples else { panic!("angle") };
        let mz: Vec<f64> = m.iter().map(|v| v[2].abs()).collect();
        let rule = CycleRule {
            push_threshold: 2.0,
            recovery_threshold: 1.0,
            min_push_s: 0.1,
            min_recovery_s: 0.2,
            max_push_s: None,
            max_recovery_s: None,
            min_push_peak: Some(5.0),
            max_push_peak: None,
        };
        let c = detect_cycles(&mz, ts.rate_hz, ts.start_s, &rule);
        let onsets: Vec<f64> = c.iter().map(|cy| cy.push_start_s).collect();
        eprintln!("SW2 push onsets {onsets:?}");
        let want = [0.88, 1.93, 2.93, 3.87, 4.88];
        assert!(onsets.len() >= want.len());
        for (o, w) in onsets.iter().zip(want) {
            assert!((o - w).abs() <= 0.03, "{onsets:?}");
        }
        let mut mask = vec![false; mz.len()];
        let margin = 0.05;
        for cy in &c {
            if let Some(e) = cy.end_s {
                let (a, b) =
                    (((cy.recovery_start_s + margin) * ts.rate_hz) as usize, ((e - margin) * ts.rate_hz) as usize);
                mask.iter_mut().take(b).skip(a).for_each(|m| *m = true);
            }
        }
        let n = mask.iter().filter(|&&b| b).count();
        assert!(n > 500);
        let rms = |v: &[f64]| (v.iter().zip(&mask).filter(|p| *p.1).map(|p| p.0 * p.0).sum::<f64>() / n as f64).sqrt();
        for k in 0..2 {
            let y: Vec<f64> = f.iter().map(|v| v[k]).collect();
            let clean = remove_offsets(&y, th, &mask).expect("fit");
            let (before, after) = (rms(&y), rms(&clean));
            eprintln!("F{k}: recovery rms {before:.2} N -> {after:.2} N");
            assert!(before > 8.0 && after < 0.5 * before, "F{k}: {before} -> {after}");
        }
    }
}
