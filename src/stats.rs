//! Small-sample statistics for comparing replicated results: mean and sample SD, Student's t
//! distribution (CDF and quantile for any real degrees of freedom, through the regularised
//! incomplete beta function), and Welch's interval for a difference of two means with unequal
//! variances (Welch 1947; Satterthwaite's degrees of freedom).
//!
//! The incomplete beta function is evaluated by its continued fraction with the modified Lentz
//! method (Press et al., Numerical Recipes, 3rd ed., §6.4), ln Γ by Lanczos' approximation
//! (g = 7, 9 terms), which is accurate to ~1e-15 relative for positive arguments.

/// Mean and sample standard deviation (n − 1 in the denominator) of the finite values of `xs`;
/// (NaN, NaN) without a finite value, SD NaN with one. Units of the values.
pub fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, f64::NAN);
    }
    let ss: f64 = v.iter().map(|x| (x - m).powi(2)).sum();
    (m, (ss / (n - 1.0)).sqrt())
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7).
pub fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let mut a = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c: f64 = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    // One Lentz update of (d, c) by the coefficient aa; returns the factor d·c.
    let step = |aa: f64, d: &mut f64, c: &mut f64| {
        *d = 1.0 + aa * *d;
        if d.abs() < TINY {
            *d = TINY;
        }
        *c = 1.0 + aa / *c;
        if c.abs() < TINY {
            *c = TINY;
        }
        *d = 1.0 / *d;
        *d * *c
    };
    for m in 1..=10_000 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        h *= step(m * (b - m) * x / ((qam + m2) * (a + m2)), &mut d, &mut c);
        let del = step(-(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)), &mut d, &mut c);
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function I_x(a, b) for a, b > 0 and 0 ≤ x ≤ 1.
pub fn reg_inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    // The fraction converges fast for x < (a + 1) / (a + b + 2); use the symmetry otherwise.
    if x < (a + 1.0) / (a + b + 2.0) { front * beta_cf(a, b, x) / a } else { 1.0 - front * beta_cf(b, a, 1.0 - x) / b }
}

/// P(T ≤ t) for Student's t with `df` > 0 degrees of freedom (real).
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t.is_infinite() {
        return if t > 0.0 { 1.0 } else { 0.0 };
    }
    let tail = 0.5 * reg_inc_beta(0.5 * df, 0.5, df / (df + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The `p` quantile of Student's t with `df` > 0 degrees of freedom (0 < p < 1): the t with
/// P(T ≤ t) = p, by bisection on the CDF to machine precision. NaN outside the domain.
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if p == 0.5 {
        return 0.0;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, df);
    }
    // Bracket [0, hi] with CDF(hi) ≥ p, then bisect (the CDF is monotone).
    let mut hi = 1.0;
    while student_t_cdf(hi, df) < p {
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    let mut lo = 0.0;
    for _ in 0..2000 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if student_t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A two-sided confidence interval of a difference of means.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DiffInterval {
    /// mean(a) − mean(b).
    pub diff: f64,
    pub lo: f64,
    pub hi: f64,
    /// Confidence level of the interval (e.g. 0.95, or the Bonferroni-adjusted level).
    pub level: f64,
    /// Welch–Satterthwaite degrees of freedom (infinite when both SDs are 0).
    pub df: f64,
    /// The t quantile used (0 when the standard error is 0).
    pub t: f64,
    /// Standard error of the difference.
    pub se: f64,
}

impl DiffInterval {
    /// True when the interval holds zero (the difference is not shown at this level).
    pub fn includes_zero(&self) -> bool {
        !(self.hi < 0.0 || self.lo > 0.0)
    }
}

/// Welch's two-sided `level` interval of mean(a) − mean(b) from the finite values of each sample
/// (at least two each; None otherwise). Unequal variances: se² = s_a²/n_a + s_b²/n_b, the
/// Welch–Satterthwaite df = se⁴ / ((s_a²/n_a)²/(n_a − 1) + (s_b²/n_b)²/(n_b − 1)). When both
/// samples have no spread the interval is the difference itself.
pub fn welch_interval(a: &[f64], b: &[f64], level: f64) -> Option<DiffInterval> {
    let na = a.iter().filter(|x| x.is_finite()).count() as f64;
    let nb = b.iter().filter(|x| x.is_finite()).count() as f64;
    if na < 2.0 || nb < 2.0 || !(level > 0.0 && level < 1.0) {
        return None;
    }
    let ((ma, sa), (mb, sb)) = (mean_sd(a), mean_sd(b));
    let (va, vb) = (sa * sa / na, sb * sb / nb);
    let se2 = va + vb;
    let diff = ma - mb;
    if se2 == 0.0 {
        return Some(DiffInterval { diff, lo: diff, hi: diff, level, df: f64::INFINITY, t: 0.0, se: 0.0 });
    }
    let df = se2 * se2 / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let t = student_t_quantile(0.5 + 0.5 * level, df);
    let se = se2.sqrt();
    Some(DiffInterval { diff, lo: diff - t * se, hi: diff + t * se, level, df, t, se })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Quantiles against scipy 1.17 `scipy.stats.t.ppf` (an independent implementation), for
    /// integer and real degrees of freedom, both tails.
    #[test]
    fn t_quantiles_match_scipy() {
        let cases = [
            (0.975, 1.0, 12.706_204_736_174_694),
            (0.975, 2.0, 4.302_652_729_749_462),
            (0.975, 3.0, 3.182_446_305_283_707_8),
            (0.975, 4.0, 2.776_445_105_197_793_4),
            (0.975, 10.0, 2.228_138_851_986_274),
            (0.995, 2.0, 9.924_843_200_918_287),
            (1.0 - 0.05 / 6.0, 2.0, 7.648_803_937_915_553),
            (0.975, 2.7, 3.392_148_383_173_750_7),
            (0.95, 0.5, 41.136_000_092_878_19),
        ];
        for (p, df, want) in cases {
            let got = student_t_quantile(p, df);
            assert!((got - want).abs() < 1e-9 * want, "t({p}, {df}) = {got}, scipy {want}");
            assert!((student_t_quantile(1.0 - p, df) + want).abs() < 1e-9 * want);
            assert!((student_t_cdf(want, df) - p).abs() < 1e-12, "cdf");
        }
        assert_eq!(student_t_quantile(0.5, 3.0), 0.0);
        assert!(student_t_quantile(1.0, 3.0).is_nan() && student_t_quantile(0.9, 0.0).is_nan());
        // ln Γ at known values: Γ(5) = 24, Γ(1/2) = √π.
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
    }

    /// Welch's test on the first example of Welch's t-test in the literature (two samples of 15),
    /// against scipy 1.17 `ttest_ind(a, b, equal_var=False)`: t = −2.4554, df = 24.9885, 95 % CI
    /// of the difference (−3.9841, −0.3492).
    #[test]
    fn welch_interval_matches_scipy() {
        let a = [27.5, 21.0, 19.0, 23.6, 17.0, 17.9, 16.9, 20.1, 21.9, 22.6, 23.1, 19.6, 19.0, 21.7, 21.4];
        let b = [27.1, 22.0, 20.8, 23.4, 23.4, 23.5, 25.8, 22.0, 24.8, 20.2, 21.9, 22.1, 22.9, 20.5, 24.4];
        let w = welch_interval(&a, &b, 0.95).unwrap();
        assert!((w.diff / w.se + 2.455_356_398_286_006).abs() < 1e-9, "{w:?}");
        assert!((w.df - 24.988_529_290_231_416).abs() < 1e-9, "{w:?}");
        assert!((w.lo + 3.984_096_267_140_929).abs() < 1e-9 && (w.hi + 0.349_237_066_192_406_9).abs() < 1e-9);
        assert!(!w.includes_zero());
        // Identical samples: a zero-width interval at zero; one value per sample: no interval.
        let z = welch_interval(&[1.0, 1.0], &[1.0, 1.0], 0.95).unwrap();
        assert!(z.includes_zero() && z.lo == 0.0 && z.hi == 0.0);
        assert!(welch_interval(&[1.0], &[1.0, 2.0], 0.95).is_none());
        let (m, s) = mean_sd(&[1.0, 2.0, f64::NAN, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
    }
}
