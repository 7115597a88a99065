//! Filling short gaps (runs of missing samples) in uniformly sampled series.
//!
//! A sample is missing when it is not finite (NaN or ±inf). Only interior gaps of at
//! most `max_gap` samples are filled; gaps touching the first or last sample, and longer
//! gaps, stay as they are and are listed in the [`GapReport`]. The cubic method fits a
//! not-a-knot cubic spline (see [`crate::signal::spline`]) to up to `context` originally
//! valid samples on each side of the gap (never crossing another gap, never using values
//! filled earlier), so the work is O(n) however long the trial; with one valid sample on
//! a side that side contributes one knot (a single knot on each side gives the straight
//! line). The linear method joins the two samples adjacent to the gap. Sample positions
//! are in samples; no sampling rate is needed.

use super::spline::{SplineBoundary, eval_on, solve_moments};

/// Valid samples used on each side of a gap by [`fill_gaps`] and [`fill_gaps_points`].
pub const DEFAULT_CONTEXT: usize = 10;

/// How gaps are filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GapFill {
    /// Local not-a-knot cubic spline through the valid samples around the gap.
    CubicSpline,
    /// Straight line between the two samples adjacent to the gap.
    Linear,
}

/// A run of missing samples: first index and length, in samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    pub start: usize,
    pub len: usize,
}

/// What [`fill_gaps`] did, gaps in increasing order of `start`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GapReport {
    /// Gaps that were filled.
    pub filled: Vec<Gap>,
    /// Interior gaps left missing because they are longer than `max_gap`.
    pub too_long: Vec<Gap>,
    /// Gaps left missing because they touch the first or last sample (an all-missing
    /// series is one such gap).
    pub at_edge: Vec<Gap>,
}

impl GapReport {
    /// Number of samples filled.
    pub fn filled_samples(&self) -> usize {
        self.filled.iter().map(|g| g.len).sum()
    }

    /// Number of samples still missing.
    pub fn missing_samples(&self) -> usize {
        self.too_long.iter().chain(&self.at_edge).map(|g| g.len).sum()
    }
}

/// Storage of `DIM`-dimensional samples in which a sample is missing when any coordinate is.
trait Track {
    const DIM: usize;
    fn n(&self) -> usize;
    fn valid(&self, i: usize) -> bool;
    fn coord(&self, i: usize, c: usize) -> f64;
    fn set(&mut self, i: usize, c: usize, v: f64);
}

impl Track for [f64] {
    const DIM: usize = 1;
    fn n(&self) -> usize {
        self.len()
    }
    fn valid(&self, i: usize) -> bool {
        self.get(i).is_some_and(|v| v.is_finite())
    }
    fn coord(&self, i: usize, _c: usize) -> f64 {
        self.get(i).copied().unwrap_or(f64::NAN)
    }
    fn set(&mut self, i: usize, _c: usize, v: f64) {
        if let Some(s) = self.get_mut(i) {
            *s = v;
        }
    }
}

impl Track for [[f64; 3]] {
    const DIM: usize = 3;
    fn n(&self) -> usize {
        self.len()
    }
    fn valid(&self, i: usize) -> bool {
        self.get(i).is_some_and(|p| p.iter().all(|v| v.is_finite()))
    }
    fn coord(&self, i: usize, c: usize) -> f64 {
        self.get(i).and_then(|p| p.get(c)).copied().unwrap_or(f64::NAN)
    }
    fn set(&mut self, i: usize, c: usize, v: f64) {
        if let Some(s) = self.get_mut(i).and_then(|p| p.get_mut(c)) {
            *s = v;
        }
    }
}

/// All maximal runs of missing samples.
fn find_gaps<T: Track + ?Sized>(x: &T) -> Vec<Gap> {
    let n = x.n();
    let mut gaps = Vec::new();
    let mut i = 0;
    while i < n {
        if x.valid(i) {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && !x.valid(i) {
            i += 1;
        }
        gaps.push(Gap { start, len: i - start });
    }
    gaps
}

fn fill_track<T: Track + ?Sized>(x: &mut T, max_gap: usize, method: GapFill, context: usize) -> GapReport {
    let n = x.n();
    let gaps = find_gaps(x);
    let mut report = GapReport::default();
    let context = context.max(1);
    let (mut knots, mut values, mut m, mut scratch) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (g, gap) in gaps.iter().enumerate() {
        let end = gap.start + gap.len;
        if gap.start == 0 || end >= n {
            report.at_edge.push(*gap);
            continue;
        }
        if gap.len > max_gap {
            report.too_long.push(*gap);
            continue;
        }
        // Valid neighbourhood: [left, gap.start) and [end, right), bounded by the adjacent gaps.
        let prev_end = if g == 0 { 0 } else { gaps.get(g - 1).map_or(0, |p| p.start + p.len) };
        let next_start = gaps.get(g + 1).map_or(n, |q| q.start);
        let (left, right) = match method {
            GapFill::Linear => (gap.start - 1, end + 1),
            GapFill::CubicSpline => {
                (gap.start.saturating_sub(context).max(prev_end), end.saturating_add(context).min(next_start))
            }
        };
        knots.clear();
        knots.extend((left..gap.start).chain(end..right).map(|i| i as f64 - gap.start as f64));
        for c in 0..T::DIM {
            values.clear();
            values.extend((left..gap.start).chain(end..right).map(|i| x.coord(i, c)));
            solve_moments(&knots, &values, SplineBoundary::NotAKnot, &mut m, &mut scratch);
            // Knot index of the sample just before the gap: the gap lies in [k, k+1].
            let k = gap.start - 1 - left;
            for i in gap.start..end {
                let v = eval_on(&knots, &values, &m, k, i as f64 - gap.start as f64)[0];
                x.set(i, c, v);
            }
        }
        report.filled.push(*gap);
    }
    report
}

/// Fills interior gaps of at most `max_gap` samples in `x` in place, using up to
/// [`DEFAULT_CONTEXT`] valid samples on each side for [`GapFill::CubicSpline`]. Missing =
/// not finite. Edge gaps and longer gaps are left unchanged and reported.
pub fn fill_gaps(x: &mut [f64], max_gap: usize, method: GapFill) -> GapReport {
    fill_track(x, max_gap, method, DEFAULT_CONTEXT)
}

/// [`fill_gaps`] with `context` valid samples (at least 1) used on each side of a gap by
/// the cubic method; `max_gap` and `context` in samples.
pub fn fill_gaps_with_context(x: &mut [f64], max_gap: usize, method: GapFill, context: usize) -> GapReport {
    fill_track(x, max_gap, method, context)
}

/// [`fill_gaps`] for 3-D point trajectories: a point is missing when any coordinate is
/// not finite, and all three coordinates of a filled point are interpolated (from the
/// same knots). `max_gap` in samples.
pub fn fill_gaps_points(p: &mut [[f64; 3]], max_gap: usize, method: GapFill) -> GapReport {
    fill_track(p, max_gap, method, DEFAULT_CONTEXT)
}

/// [`fill_gaps_points`] with `context` valid samples (at least 1) on each side; in samples.
pub fn fill_gaps_points_with_context(p: &mut [[f64; 3]], max_gap: usize, method: GapFill, context: usize) -> GapReport {
    fill_track(p, max_gap, method, context)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn sine(n: usize) -> Vec<f64> {
        // 1 Hz sine sampled at 100 Hz
        (0..n).map(|i| (2.0 * PI * i as f64 / 100.0).sin()).collect()
    }

    #[test]
    fn sine_gap_restored() {
        let truth = sine(300);
        let mut x = truth.clone();
        for v in &mut x[120..125] {
            *v = f64::NAN;
        }
        let r = fill_gaps(&mut x, 10, GapFill::CubicSpline);
        assert_eq!(r.filled, vec![Gap { start: 120, len: 5 }]);
        assert_eq!(r.filled_samples(), 5);
        assert_eq!(r.missing_samples(), 0);
        for (i, (v, t)) in x.iter().zip(&truth).enumerate() {
            assert!((v - t).abs() < 1e-4, "{i}: {v} vs {t}");
        }
        // linear is worse but still fills
        let mut y = truth.clone();
        for v in &mut y[120..125] {
            *v = f64::NAN;
        }
        fill_gaps(&mut y, 10, GapFill::Linear);
        // straight line between samples 119 and 125
        for (i, v) in y.iter().enumerate().take(125).skip(120) {
            let want = truth[119] + (truth[125] - truth[119]) * (i - 119) as f64 / 6.0;
            assert!((v - want).abs() < 1e-12);
        }
    }

    #[test]
    fn cubic_restored_exactly() {
        let f = |i: usize| {
            let t = i as f64 * 0.1 - 3.0;
            0.5 - t + 0.2 * t * t + 0.03 * t * t * t
        };
        let mut x: Vec<f64> = (0..80).map(f).collect();
        for i in [30, 31, 32, 33, 34, 35, 36, 50, 60, 61] {
            x[i] = f64::NAN;
        }
        // sample 40 has only 3 valid samples (37..40) on its left before the gap at 30..37:
        // its context stops there, and the fit is still exact
        x[40] = f64::INFINITY;
        let r = fill_gaps(&mut x, 8, GapFill::CubicSpline);
        assert_eq!(r.filled.len(), 4);
        for (i, v) in x.iter().enumerate() {
            assert!((v - f(i)).abs() < 1e-10, "{i}: {v} vs {}", f(i));
        }
    }

    #[test]
    fn long_and_edge_gaps_left() {
        let mut x = sine(100);
        for i in (0..3).chain(40..52).chain(97..100) {
            x[i] = f64::NAN;
        }
        x[70] = f64::NAN;
        let r = fill_gaps(&mut x, 10, GapFill::CubicSpline);
        assert_eq!(r.at_edge, vec![Gap { start: 0, len: 3 }, Gap { start: 97, len: 3 }]);
        assert_eq!(r.too_long, vec![Gap { start: 40, len: 12 }]);
        assert_eq!(r.filled, vec![Gap { start: 70, len: 1 }]);
        assert_eq!(r.missing_samples(), 18);
        assert!(x[0..3].iter().chain(&x[40..52]).chain(&x[97..100]).all(|v| v.is_nan()));
        assert!(x[70].is_finite());
        let mut all = vec![f64::NAN; 5];
        let r = fill_gaps(&mut all, 10, GapFill::Linear);
        assert_eq!(r.at_edge, vec![Gap { start: 0, len: 5 }]);
        let mut empty: Vec<f64> = vec![];
        assert_eq!(fill_gaps(&mut empty, 10, GapFill::CubicSpline), GapReport::default());
        let mut x = sine(20);
        x[5] = f64::NAN;
        assert_eq!(fill_gaps(&mut x, 0, GapFill::CubicSpline).too_long.len(), 1);
    }

    #[test]
    fn isolated_neighbours() {
        // One valid sample between gaps: spline degrades to fewer knots, still sensible.
        let mut x = vec![0.0, 1.0, f64::NAN, 3.0, f64::NAN, 5.0, 6.0];
        let r = fill_gaps(&mut x, 2, GapFill::CubicSpline);
        assert_eq!(r.filled.len(), 2);
        assert!((x[2] - 2.0).abs() < 1e-12 && (x[4] - 4.0).abs() < 1e-12);
    }

    #[test]
    fn points_filled_together() {
        let f = |i: usize| {
            let t = i as f64 / 50.0;
            [t.sin(), 1.0 + t * t, -2.0 * t]
        };
        let mut p: Vec<[f64; 3]> = (0..60).map(f).collect();
        p[20][1] = f64::NAN; // one coordinate missing: whole point treated as missing
        p[21] = [f64::NAN; 3];
        p[22][0] = f64::NAN;
        p[22][2] = 99.0; // finite coordinates of a missing point are replaced too
        let r = fill_gaps_points(&mut p, 5, GapFill::CubicSpline);
        assert_eq!(r.filled, vec![Gap { start: 20, len: 3 }]);
        for (i, q) in p.iter().enumerate() {
            let want = f(i);
            for c in 0..3 {
                assert!((q[c] - want[c]).abs() < 1e-7, "{i}/{c}: {} vs {}", q[c], want[c]);
            }
        }
        let mut p2: Vec<[f64; 3]> = (0..10).map(f).collect();
        p2[0][2] = f64::NAN;
        let r = fill_gaps_points_with_context(&mut p2, 5, GapFill::Linear, 3);
        assert_eq!(r.at_edge, vec![Gap { start: 0, len: 1 }]);
        assert!(p2[0][2].is_nan());
    }
}
