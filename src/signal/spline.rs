//! Cubic interpolating spline on strictly increasing, possibly non-uniform knots.
//!
//! The spline is stored as knot values and second derivatives ("moments") `M_i`; the
//! moments solve a tridiagonal system (Thomas algorithm, O(n)). End conditions:
//! natural (`M = 0` at both ends), not-a-knot (third derivative continuous at the second
//! and second-to-last knot, scipy `CubicSpline`'s default; exact for cubic polynomials)
//! or clamped (given first derivatives at the ends). With two knots natural and
//! not-a-knot give the straight line; with three, not-a-knot gives the parabola through
//! them. Units: `t` is in the units of the knots `x` (s, samples, …); values are in the
//! units of `y`, derivatives in `y`-units per `x`-unit (squared for the second).

/// End conditions of a [`CubicSpline`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SplineBoundary {
    /// Zero second derivative at both ends.
    Natural,
    /// Continuous third derivative at the second and second-to-last knot.
    NotAKnot,
    /// Given first derivatives at the first (`start`) and last (`end`) knot, in `y`-units per `x`-unit.
    Clamped { start: f64, end: f64 },
}

/// Invalid spline input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplineError {
    #[error("knots and values differ in length: {x} knots, {y} values")]
    LengthMismatch { x: usize, y: usize },
    #[error("a spline needs at least 2 knots, got {0}")]
    TooFewPoints(usize),
    #[error("knot {index} does not strictly increase")]
    NotIncreasing { index: usize },
    #[error("knot or value {index} is not finite")]
    NonFinite { index: usize },
    #[error("clamped end slopes must be finite")]
    NonFiniteSlope,
}

/// A cubic interpolating spline `S(t)` with `S(x_i) = y_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>,
}

/// Checks the preconditions of [`solve_moments`].
fn validate(x: &[f64], y: &[f64], bc: SplineBoundary) -> Result<(), SplineError> {
    if x.len() != y.len() {
        return Err(SplineError::LengthMismatch { x: x.len(), y: y.len() });
    }
    if x.len() < 2 {
        return Err(SplineError::TooFewPoints(x.len()));
    }
    if let Some(index) = x.iter().zip(y).position(|(a, b)| !a.is_finite() || !b.is_finite()) {
        return Err(SplineError::NonFinite { index });
    }
    if let Some(i) = x.windows(2).position(|w| w[1] <= w[0]) {
        return Err(SplineError::NotIncreasing { index: i + 1 });
    }
    if let SplineBoundary::Clamped { start, end } = bc
        && !(start.is_finite() && end.is_finite())
    {
        return Err(SplineError::NonFiniteSlope);
    }
    Ok(())
}

/// Second derivatives at the knots of the interpolating cubic spline through `(x, y)`.
/// Preconditions (checked by callers): equal lengths ≥ 2, finite, `x` strictly increasing.
/// `m` receives the moments, `scratch` is reused workspace.
pub(crate) fn solve_moments(x: &[f64], y: &[f64], bc: SplineBoundary, m: &mut Vec<f64>, scratch: &mut Vec<f64>) {
    let n = x.len().min(y.len());
    m.clear();
    m.resize(n, 0.0);
    if n < 2 {
        return;
    }
    let h = |i: usize| x[i + 1] - x[i];
    let slope = |i: usize| (y[i + 1] - y[i]) / h(i);
    // Interior row i (1 ≤ i ≤ n−2): h_{i−1} M_{i−1} + 2(h_{i−1}+h_i) M_i + h_i M_{i+1} = 6(δ_i − δ_{i−1}).
    let interior = |i: usize| (h(i - 1), 2.0 * (h(i - 1) + h(i)), h(i), 6.0 * (slope(i) - slope(i - 1)));
    match bc {
        SplineBoundary::Natural => {
            if n >= 3 {
                thomas(n - 2, |r| interior(r + 1), &mut m[1..n - 1], scratch);
            }
        }
        SplineBoundary::Clamped { start, end } => {
            let row = |r: usize| {
                if r == 0 {
                    (0.0, 2.0 * h(0), h(0), 6.0 * (slope(0) - start))
                } else if r == n - 1 {
                    (h(n - 2), 2.0 * h(n - 2), 0.0, 6.0 * (end - slope(n - 2)))
                } else {
                    interior(r)
                }
            };
            thomas(n, row, &mut m[..], scratch);
        }
        SplineBoundary::NotAKnot => {
            if n == 3 {
                // The parabola through the three points.
                let c = 2.0 * (slope(1) - slope(0)) / (h(0) + h(1));
                m.fill(c);
            } else if n >= 4 {
                // M_0 and M_{n−1} eliminated with the not-a-knot conditions.
                let (h0, h1) = (h(0), h(1));
                let (hp, hl) = (h(n - 3), h(n - 2));
                let row = |r: usize| {
                    let i = r + 1;
                    let (mut a, mut b, mut c, d) = interior(i);
                    if i == 1 {
                        a = 0.0;
                        b = (h0 + h1) * (h0 + 2.0 * h1) / h1;
                        c = (h1 * h1 - h0 * h0) / h1;
                    }
                    if i == n - 2 {
                        a = (hp * hp - hl * hl) / hp;
                        b = (hp + hl) * (hl + 2.0 * hp) / hp;
                        c = 0.0;
                    }
                    (a, b, c, d)
                };
                thomas(n - 2, row, &mut m[1..n - 1], scratch);
                m[0] = ((h0 + h1) * m[1] - h0 * m[2]) / h1;
                m[n - 1] = ((hp + hl) * m[n - 2] - hl * m[n - 3]) / hp;
            }
        }
    }
}

/// Solves a tridiagonal system of `size` rows given as `row(r) = (sub, diag, super, rhs)`
/// into `out` (length `size`) by the Thomas algorithm; `cp` is workspace.
fn thomas(size: usize, row: impl Fn(usize) -> (f64, f64, f64, f64), out: &mut [f64], cp: &mut Vec<f64>) {
    if size == 0 || out.len() != size {
        return;
    }
    cp.clear();
    cp.resize(size, 0.0);
    let mut prev_c = 0.0;
    let mut prev_d = 0.0;
    for r in 0..size {
        let (a, b, c, d) = row(r);
        let w = b - a * prev_c;
        prev_c = c / w;
        prev_d = (d - a * prev_d) / w;
        cp[r] = prev_c;
        out[r] = prev_d;
    }
    for r in (0..size - 1).rev() {
        out[r] -= cp[r] * out[r + 1];
    }
}

/// Index `i` of the interval `[x_i, x_{i+1}]` used for `t` (end intervals extend outwards).
fn interval(x: &[f64], t: f64) -> usize {
    x.partition_point(|&k| k <= t).saturating_sub(1).min(x.len().saturating_sub(2))
}

/// Value, first and second derivative of the spline on interval `i` at `t`.
pub(crate) fn eval_on(x: &[f64], y: &[f64], m: &[f64], i: usize, t: f64) -> [f64; 3] {
    let (Some(&x0), Some(&x1), Some(&y0), Some(&y1), Some(&m0), Some(&m1)) =
        (x.get(i), x.get(i + 1), y.get(i), y.get(i + 1), m.get(i), m.get(i + 1))
    else {
        return [f64::NAN; 3];
    };
    let h = x1 - x0;
    let a = (x1 - t) / h;
    let b = (t - x0) / h;
    let v = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
    let d = (y1 - y0) / h + (-(3.0 * a * a - 1.0) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
    let dd = a * m0 + b * m1;
    [v, d, dd]
}

impl CubicSpline {
    /// Natural cubic spline through `(x[i], y[i])`; `x` strictly increasing, all finite, at least 2 knots.
    pub fn new(x: &[f64], y: &[f64]) -> Result<Self, SplineError> {
        Self::with_boundary(x, y, SplineBoundary::Natural)
    }

    /// Cubic spline through `(x[i], y[i])` with the given end conditions; `x` strictly
    /// increasing, all finite, at least 2 knots.
    pub fn with_boundary(x: &[f64], y: &[f64], bc: SplineBoundary) -> Result<Self, SplineError> {
        validate(x, y, bc)?;
        let mut m = Vec::with_capacity(x.len());
        let mut scratch = Vec::with_capacity(x.len());
        solve_moments(x, y, bc, &mut m, &mut scratch);
        Ok(CubicSpline { x: x.to_vec(), y: y.to_vec(), m })
    }

    /// The knots (units of `x`).
    pub fn knots(&self) -> &[f64] {
        &self.x
    }

    /// The second derivatives at the knots (`y`-units per `x`-unit squared).
    pub fn moments(&self) -> &[f64] {
        &self.m
    }

    fn at(&self, t: f64) -> [f64; 3] {
        if t.is_nan() {
            return [f64::NAN; 3];
        }
        eval_on(&self.x, &self.y, &self.m, interval(&self.x, t), t)
    }

    /// `S(t)` (units of `y`); `t` in units of `x`. Outside the knots the end cubics are
    /// extrapolated; NaN `t` gives NaN.
    pub fn eval(&self, t: f64) -> f64 {
        self.at(t)[0]
    }

    /// `S'(t)` in `y`-units per `x`-unit (end cubics extrapolated outside the knots).
    pub fn derivative(&self, t: f64) -> f64 {
        self.at(t)[1]
    }

    /// `S''(t)` in `y`-units per `x`-unit squared (end cubics extrapolated outside the knots).
    pub fn second_derivative(&self, t: f64) -> f64 {
        self.at(t)[2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cubic(t: f64) -> f64 {
        2.0 - 1.5 * t + 0.75 * t * t - 0.125 * t * t * t
    }
    fn cubic_d(t: f64) -> f64 {
        -1.5 + 1.5 * t - 0.375 * t * t
    }
    fn cubic_dd(t: f64) -> f64 {
        1.5 - 0.75 * t
    }

    #[test]
    fn not_a_knot_and_clamped_reproduce_a_cubic() {
        let x = [-1.0, -0.3, 0.5, 0.6, 2.0, 3.7, 4.0];
        let y: Vec<f64> = x.iter().map(|&t| cubic(t)).collect();
        let bcs = [SplineBoundary::NotAKnot, SplineBoundary::Clamped { start: cubic_d(-1.0), end: cubic_d(4.0) }];
        for bc in bcs {
            let s = CubicSpline::with_boundary(&x, &y, bc).unwrap();
            for k in 0..=100 {
                let t = -1.5 + 6.0 * k as f64 / 100.0; // includes extrapolation
                assert!((s.eval(t) - cubic(t)).abs() < 1e-10, "{bc:?} t={t}");
                assert!((s.derivative(t) - cubic_d(t)).abs() < 1e-9, "{bc:?} t={t}");
                assert!((s.second_derivative(t) - cubic_dd(t)).abs() < 1e-9, "{bc:?} t={t}");
            }
        }
        // four knots: the not-a-knot spline is the single interpolating cubic
        let x4 = [0.0, 1.0, 3.0, 3.5];
        let y4: Vec<f64> = x4.iter().map(|&t| cubic(t)).collect();
        let s = CubicSpline::with_boundary(&x4, &y4, SplineBoundary::NotAKnot).unwrap();
        assert!((s.eval(2.2) - cubic(2.2)).abs() < 1e-12);
        // two knots clamped: the Hermite cubic, which is the cubic itself
        let s = CubicSpline::with_boundary(
            &[0.0, 2.0],
            &[cubic(0.0), cubic(2.0)],
            SplineBoundary::Clamped { start: cubic_d(0.0), end: cubic_d(2.0) },
        )
        .unwrap();
        assert!((s.eval(0.7) - cubic(0.7)).abs() < 1e-12);
    }

    #[test]
    fn natural_known_case() {
        // Knots 0,1,2 with values 0,1,0: natural ends, M0 = M2 = 0, and
        // h0·M0 + 2(h0+h1)·M1 + h1·M2 = 6(δ1 − δ0) → 4·M1 = 6(−1 − 1) → M1 = −3.
        // On [0,1]: S(t) = t + (−3)(t³ − t)/6 = 1.5t − 0.5t³, so S(0.5) = 0.6875,
        // S'(0) = 1.5, S'(1) = 0, S''(0.5) = −1.5.
        let s = CubicSpline::new(&[0.0, 1.0, 2.0], &[0.0, 1.0, 0.0]).unwrap();
        assert_eq!(s.moments(), &[0.0, -3.0, 0.0]);
        assert!((s.eval(0.5) - 0.6875).abs() < 1e-15);
        assert!((s.eval(1.5) - 0.6875).abs() < 1e-15);
        assert!((s.derivative(0.0) - 1.5).abs() < 1e-15);
        assert!(s.derivative(1.0).abs() < 1e-15);
        assert!((s.second_derivative(0.5) + 1.5).abs() < 1e-15);
        // Non-uniform: knots 0,1,3 values 0,2,2: δ0 = 2, δ1 = 0; 2(1+2)·M1 = 6(0 − 2) → M1 = −2.
        // On [1,3] (h = 2): S(2) = 0.5·2 + 0.5·2 + (−0.375·(−2))·4/6 = 2.5.
        let s = CubicSpline::new(&[0.0, 1.0, 3.0], &[0.0, 2.0, 2.0]).unwrap();
        assert!((s.moments()[1] + 2.0).abs() < 1e-15);
        assert!((s.eval(2.0) - 2.5).abs() < 1e-14);
        // Two knots: the line.
        let s = CubicSpline::new(&[1.0, 3.0], &[1.0, 5.0]).unwrap();
        assert!((s.eval(2.5) - 4.0).abs() < 1e-15);
        assert!((s.derivative(2.5) - 2.0).abs() < 1e-15);
    }

    #[test]
    fn not_a_knot_three_points_is_parabola() {
        let f = |t: f64| 1.0 + 2.0 * t - 3.0 * t * t;
        let x = [0.0, 0.4, 1.0];
        let y: Vec<f64> = x.iter().map(|&t| f(t)).collect();
        let s = CubicSpline::with_boundary(&x, &y, SplineBoundary::NotAKnot).unwrap();
        for t in [-0.5, 0.1, 0.7, 1.3] {
            assert!((s.eval(t) - f(t)).abs() < 1e-13);
        }
    }

    #[test]
    fn invalid_input() {
        assert_eq!(CubicSpline::new(&[0.0], &[1.0]), Err(SplineError::TooFewPoints(1)));
        assert_eq!(CubicSpline::new(&[0.0, 1.0], &[1.0]), Err(SplineError::LengthMismatch { x: 2, y: 1 }));
        assert_eq!(CubicSpline::new(&[0.0, 1.0, 1.0], &[1.0; 3]), Err(SplineError::NotIncreasing { index: 2 }));
        assert_eq!(CubicSpline::new(&[0.0, 1.0], &[1.0, f64::NAN]), Err(SplineError::NonFinite { index: 1 }));
        let bc = SplineBoundary::Clamped { start: f64::INFINITY, end: 0.0 };
        assert_eq!(CubicSpline::with_boundary(&[0.0, 1.0], &[1.0, 2.0], bc), Err(SplineError::NonFiniteSlope));
        let s = CubicSpline::new(&[0.0, 1.0], &[1.0, 2.0]).unwrap();
        assert!(s.eval(f64::NAN).is_nan());
    }
}
