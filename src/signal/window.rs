//! A time window of a uniformly sampled signal: [`range_over`]; the NaN-skipping [`median`].

/// Min and max of `x` (sampled at `rate_hz` Hz from `start_s` s) over the samples with
/// `t0_s <= t <= t1_s` (s); NaN when any of them is NaN, or when there is none.
pub fn range_over(x: &[f64], rate_hz: f64, start_s: f64, t0_s: f64, t1_s: f64) -> (f64, f64) {
    let lo = ((t0_s - start_s) * rate_hz - 1e-9).ceil().max(0.0);
    let hi = ((t1_s - start_s) * rate_hz + 1e-9).floor();
    if !(lo.is_finite() && hi.is_finite()) || hi < lo {
        return (f64::NAN, f64::NAN);
    }
    let Some(w) = x.get(lo as usize..((hi as usize).saturating_add(1)).min(x.len())) else {
        return (f64::NAN, f64::NAN);
    };
    if w.is_empty() || w.iter().any(|v| !v.is_finite()) {
        return (f64::NAN, f64::NAN);
    }
    (w.iter().copied().fold(f64::INFINITY, f64::min), w.iter().copied().fold(f64::NEG_INFINITY, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_bounds_are_inclusive() {
        let x: Vec<f64> = (0..30).map(f64::from).collect();
        // 10 Hz: samples 3..=10 lie in [0.25, 1.05] s.
        assert_eq!(range_over(&x, 10.0, 0.0, 0.25, 1.05), (3.0, 10.0));
        assert_eq!(range_over(&x, 10.0, 0.0, 1.0, 1.0), (10.0, 10.0));
        assert!(range_over(&x, 10.0, 0.0, 5.0, 6.0).0.is_nan());
        assert!(range_over(&x, 10.0, 0.0, 1.0, 0.5).0.is_nan());
        let mut y = x.clone();
        y[4] = f64::NAN;
        assert!(range_over(&y, 10.0, 0.0, 0.25, 1.05).1.is_nan());
    }
}

/// Median of the finite values (mean of the two middle ones for an even count); NaN when there
/// are none.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

#[cfg(test)]
mod median_tests {
    #[test]
    fn median_skips_nan_and_averages_the_middle_pair() {
        assert_eq!(super::median(vec![3.0, f64::NAN, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(super::median(vec![f64::NAN]).is_nan());
    }
}
