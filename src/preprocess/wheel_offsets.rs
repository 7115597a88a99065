//! SmartWheel dynamic offset removal (Chénier, Aissaoui, Gauthier and Gagnon 2017, "Wheelchair
//! pushrim kinetics measurement: a method to cancel inaccuracies due to pushrim weight and wheel
//! camber", Med. Eng. Phys. 40:75-86), done as Kinetics Toolkit's
//! `pushrimkinetics.remove_offsets` does it, on the raw force samples before any filtering.
//!
//! With the hands off the rim a SmartWheel channel (Fx, Fy, Fz in N, Mx, My, Mz in N·m, hub frame)
//! should read zero but carries an offset that repeats once per wheel turn:
//! `y ≈ a·sin θ + b·cos θ + c`, θ the (unwrapped) wheel angle in rad. The three coefficients of
//! each channel are fitted by linear least squares on samples with no hand on the rim, then the
//! fitted offset is evaluated at every sample's θ and subtracted from the whole channel.
//!
//! Which samples ([`WheelOffsetsMethod`]):
//! * `auto`: Kinetics Toolkit's recovery selection ([`recovery_mask`], the library's private
//!   `_find_recovery_indices`; read in `kineticstoolkit/kineticstoolkit_pushrimkinetics`,
//!   `kineticstoolkit_pushrimkinetics/__init__.py`, and the same function in
//!   `kineticstoolkit/kineticstoolkit`, `kineticstoolkit/pushrimkinetics.py`): repeatedly drop the
//!   1 % of samples of Mz farthest from their median until the range of the remaining Mz is at
//!   most 2.24 N·m. No threshold on |F|, so it works while the offsets themselves keep |F| at
//!   5–20 N between pushes.
//! * `baseline`: every sample of a separate recording of the wheel turning with no hand on it
//!   (the trial's `offsets_from`), as the library's `baseline_kinetics` argument. When θ spans less
//!   than [`MIN_THETA_SPAN_RAD`] over the fit samples (a static recording) only `c` is fitted
//!   (the mean): sin θ and cos θ are then nearly constant and their coefficients undetermined.
//!
//! The fit uses a QR factorisation (modified Gram–Schmidt on the three columns), so the normal
//! equations' loss of precision is avoided. NaN in `y` or `θ` excludes the sample from that
//! channel's fit (numpy's `lstsq` in the library would return NaN instead) and stays NaN in the
//! output.

use crate::series::{Channel, ChannelKind, Samples, TimeSeries};
use serde::{Deserialize, Serialize};

/// Which samples the offsets are fitted on (`[preprocess] wheel_offsets`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum WheelOffsetsMethod {
    /// Kinetics Toolkit's recovery selection on the trial itself, or the trial's `offsets_from`
    /// baseline recording when it has one.
    #[default]
    Auto,
    /// Only the trial's `offsets_from` recording (an error for a SmartWheel trial without one).
    Baseline,
    /// Offsets left in.
    None,
}

/// Kinetics Toolkit's default upper bound of the range (max − min) of Mz over the recovery
/// samples, N·m.
pub const KTK_MZ_RANGE_NM: f64 = 2.24;

/// Below this span of θ (max − min over the fit samples, rad) only the constant `c` is fitted.
pub const MIN_THETA_SPAN_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// The channel names: force and moment components in the SmartWheel hub frame.
pub const COMPONENTS: [(&str, &str); 6] =
    [("Fx", "N"), ("Fy", "N"), ("Fz", "N"), ("Mx", "N·m"), ("My", "N·m"), ("Mz", "N·m")];

/// What went wrong zeroing a SmartWheel stream.
#[derive(Debug, thiserror::Error)]
pub enum WheelOffsetsError {
    #[error("wheel offsets: method `baseline` but the trial has no `offsets_from` recording")]
    NoBaseline,
    #[error("wheel offsets: the baseline recording lacks `{0}` (not a SmartWheel file?)")]
    BaselineChannel(&'static str),
    #[error("wheel offsets: only {0} usable samples to fit on (need at least 3)")]
    TooFewSamples(usize),
}

/// The samples Kinetics Toolkit takes for recovery (no hand on the rim), from Mz (N·m) alone,
/// and the number of removal rounds. While `max − min` of the remaining finite Mz exceeds
/// `max_range_nm`: take the median of the remaining samples (the mean of the two middle ones for
/// an even count, as numpy's `nanmedian`), order the remaining samples by their distance to it
/// and drop those from position `floor(0.99·n) − 1` on (n remaining; so 1 % plus one sample per
/// round, as the library's `index[int(0.99*len(index))-1:]`). NaN samples are never recovery
/// (the library marks removed samples with NaN). Ties in distance are broken by index here, an
/// arbitrary order in the library's `argsort`.
pub fn recovery_mask(mz: &[f64], max_range_nm: f64) -> (Vec<bool>, usize) {
    let mut keep: Vec<usize> = (0..mz.len()).filter(|&i| mz[i].is_finite()).collect();
    let mut rounds = 0;
    loop {
        let (lo, hi) = keep.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &i| (l.min(mz[i]), h.max(mz[i])));
        if keep.is_empty() || hi - lo <= max_range_nm {
            break;
        }
        let n = keep.len();
        let mut v: Vec<f64> = keep.iter().map(|&i| mz[i]).collect();
        let med = median_in_place(&mut v);
        let cut = ((0.99 * n as f64).floor() as usize).saturating_sub(1);
        // Order by (distance, index): the first `cut` stay.
        let dist = |i: usize| (mz[i] - med).abs();
        keep.select_nth_unstable_by(cut, |&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
        keep.truncate(cut);
        keep.sort_unstable();
        rounds += 1;
    }
    let mut mask = vec![false; mz.len()];
    keep.iter().for_each(|&i| mask[i] = true);
    (mask, rounds)
}

/// Median of finite values (reorders `v`); NaN when empty.
fn median_in_place(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let (_, &mut m, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return m;
    }
    let lower = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    0.5 * (lower + m)
}

/// The fitted offsets of the six components and how they were found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WheelOffsets {
    /// "auto (Kinetics Toolkit recovery selection)" or "baseline (FILE)".
    pub method: String,
    /// Samples the fit used, and of how many (the trial's or the baseline's).
    pub samples_used: usize,
    pub samples_total: usize,
    /// Removal rounds of [`recovery_mask`] (0 for a baseline).
    pub iterations: usize,
    /// Span of θ over the fit samples, rad.
    pub theta_span_rad: f64,
    /// Whether only `c` was fitted (θ span below [`MIN_THETA_SPAN_RAD`]).
    pub constant_only: bool,
    /// `[a, b, c]` per component in [`COMPONENTS`] order (N for forces, N·m for moments); None when
    /// that component could not be fitted (left as is).
    pub coef: [Option<[f64; 3]>; 6],
}

impl WheelOffsets {
    /// The report's JSON: method, samples, iterations and `{a, b, c, unit}` per component.
    pub fn to_json(&self) -> serde_json::Value {
        let coef: serde_json::Map<String, serde_json::Value> = COMPONENTS
            .iter()
            .zip(&self.coef)
            .map(|((n, u), c)| {
                let v = match c {
                    Some([a, b, c]) => serde_json::json!({"a": a, "b": b, "c": c, "unit": u}),
                    None => serde_json::json!(null),
                };
                (n.to_string(), v)
            })
            .collect();
        serde_json::json!({
            "method": self.method, "samples_used": self.samples_used, "samples_total": self.samples_total,
            "iterations": self.iterations, "theta_span_rad": self.theta_span_rad,
            "constant_only": self.constant_only, "model": "y - (a sin(theta) + b cos(theta) + c)",
            "coefficients": coef,
        })
    }

    /// One provenance line.
    pub fn describe(&self) -> String {
        format!(
            "SmartWheel offsets a sin(theta) + b cos(theta) + c removed from force and moment ({}; fitted on {} of {} samples{}{})",
            self.method,
            self.samples_used,
            self.samples_total,
            if self.iterations > 0 { format!(", {} rounds", self.iterations) } else { String::new() },
            if self.constant_only { ", wheel static: constant c only" } else { "" }
        )
    }

    /// Subtracts the offsets from a chunk of a SmartWheel stream in place (`force`, `moment`,
    /// against its `wheel_angle`) and recomputes `total_force` (|F|, N) when present. A stream
    /// without these channels is left unchanged.
    pub fn apply(&self, ts: &mut TimeSeries) {
        let Some(theta) = ts.scalar("wheel_angle").map(<[f64]>::to_vec) else { return };
        for (name, k0) in [("force", 0), ("moment", 3)] {
            if let Some(Channel { samples: Samples::Point(p), .. }) = ts.channel_mut(name) {
                for k in 0..3 {
                    if let Some(coef) = self.coef[k0 + k] {
                        let [a, b, c] = coef;
                        p.iter_mut().zip(&theta).for_each(|(v, &t)| v[k] -= a * t.sin() + b * t.cos() + c);
                    }
                }
            }
        }
        let fmag: Option<Vec<f64>> =
            ts.point("force").map(|f| f.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).collect());
        if let (Some(fmag), Some(ch)) = (fmag, ts.channel_mut("total_force"))
            && ch.kind == ChannelKind::Force
        {
            ch.samples = Samples::Scalar(fmag);
        }
    }
}

/// Whether a stream is a SmartWheel's: `wheel_angle` (scalar), `force` and `moment` (points).
pub fn is_smartwheel(ts: &TimeSeries) -> bool {
    ts.scalar("wheel_angle").is_some() && ts.point("force").is_some() && ts.point("moment").is_some()
}

/// The six components of a SmartWheel stream, in [`COMPONENTS`] order, and θ.
fn components(ts: &TimeSeries) -> Option<([Vec<f64>; 6], &[f64])> {
    let (f, m, th) = (ts.point("force")?, ts.point("moment")?, ts.scalar("wheel_angle")?);
    let comp = |p: &[[f64; 3]], k: usize| p.iter().map(|v| v[k]).collect::<Vec<f64>>();
    Some(([comp(f, 0), comp(f, 1), comp(f, 2), comp(m, 0), comp(m, 1), comp(m, 2)], th))
}

/// Fits the offsets of a SmartWheel stream `ts` (whole trial, raw samples): on `baseline` (every
/// sample; `baseline_name` names it in the report) when given, else on Kinetics Toolkit's
/// recovery samples of `ts`'s Mz with range bound `mz_range_nm` (N·m). None when `ts` is not a
/// SmartWheel stream.
pub fn fit_wheel_offsets(
    ts: &TimeSeries,
    baseline: Option<(&TimeSeries, &str)>,
    mz_range_nm: f64,
) -> Result<Option<WheelOffsets>, WheelOffsetsError> {
    if !is_smartwheel(ts) {
        return Ok(None);
    }
    let (comps, theta, mask, method, iterations) = match baseline {
        Some((b, name)) => {
            let (comps, th) = components(b).ok_or(if b.scalar("wheel_angle").is_none() {
                WheelOffsetsError::BaselineChannel("wheel_angle")
            } else {
                WheelOffsetsError::BaselineChannel("force/moment")
            })?;
            (comps, th, vec![true; th.len()], format!("baseline ({name})"), 0)
        }
        None => {
            let (comps, th) = components(ts).ok_or(WheelOffsetsError::TooFewSamples(0))?;
            let (mask, rounds) = recovery_mask(&comps[5], mz_range_nm);
            (comps, th, mask, "auto (Kinetics Toolkit recovery selection on Mz)".to_string(), rounds)
        }
    };
    let used: Vec<usize> = (0..theta.len()).filter(|&i| mask[i] && theta[i].is_finite()).collect();
    if used.len() < 3 {
        return Err(WheelOffsetsError::TooFewSamples(used.len()));
    }
    let (lo, hi) =
        used.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &i| (l.min(theta[i]), h.max(theta[i])));
    let span = hi - lo;
    let constant_only = span < MIN_THETA_SPAN_RAD;
    let mut coef = [None; 6];
    for (c, y) in coef.iter_mut().zip(&comps) {
        *c = if constant_only {
            let v: Vec<f64> = used.iter().map(|&i| y[i]).filter(|v| v.is_finite()).collect();
            (!v.is_empty()).then(|| [0.0, 0.0, v.iter().sum::<f64>() / v.len() as f64])
        } else {
            fit_offsets(y, theta, &mask)
        };
    }
    Ok(Some(WheelOffsets {
        method,
        samples_used: used.len(),
        samples_total: theta.len(),
        iterations,
        theta_span_rad: span,
        constant_only,
        coef,
    }))
}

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

    /// The selection rounds by hand: 200 samples, 190 at 0 and 10 pushes of 10 N·m. Round 1:
    /// median 0, n = 200, keep floor(198) − 1 = 197 closest (drops the 3 farthest, all pushes);
    /// round 2: n = 197 keeps floor(195.03) − 1 = 194; round 3 keeps floor(192.06) − 1 = 191;
    /// round 4 keeps floor(189.09) − 1 = 188 (range 0 ≤ 2.24: stop). 4 rounds, 188 left, no push.
    #[test]
    fn recovery_selection_rounds_as_the_library() {
        let mut mz = vec![0.0; 200];
        for i in 0..10 {
            mz[20 * i + 7] = 10.0;
        }
        let (mask, rounds) = recovery_mask(&mz, KTK_MZ_RANGE_NM);
        assert_eq!(rounds, 4);
        assert_eq!(mask.iter().filter(|m| **m).count(), 188);
        assert!((0..10).all(|i| !mask[20 * i + 7]));
        // Already within range: nothing removed; NaN never selected.
        let mut flat = vec![1.0; 50];
        flat[3] = f64::NAN;
        let (mask, rounds) = recovery_mask(&flat, KTK_MZ_RANGE_NM);
        assert_eq!((rounds, mask.iter().filter(|m| **m).count()), (0, 49));
        assert!(!mask[3]);
        assert_eq!(recovery_mask(&[], 2.24).0, Vec::<bool>::new());
        // Median of an even count is the mean of the two middle values.
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median_in_place(&mut [5.0, 1.0, 3.0]), 3.0);
    }

    /// A SmartWheel stream with known offsets on every component and pushes (Mz 15 N·m, forces
    /// up to 60 N; square pushes, so that no push sample has an Mz within the selection's range): the automatic method recovers the coefficients, subtracts them and
    /// recomputes |F|; a static baseline gives the constant only; a baseline turning with the
    /// wheel gives the same coefficients.
    #[test]
    fn fits_and_applies_on_a_smartwheel_stream() {
        let want = [
            [6.0, -4.0, 9.0],
            [-12.0, 3.0, -15.0],
            [2.0, 5.0, 7.0],
            [1.5, -1.0, 2.0],
            [-2.5, 1.0, -1.0],
            [0.4, -0.3, 0.5],
        ];
        let make = |n: usize, pushes: bool, turning: bool| {
            let mut ts = TimeSeries::new("kinetics", 240.0, 0.0, n);
            let (mut f, mut m, mut th) = (Vec::new(), Vec::new(), Vec::new());
            for i in 0..n {
                let t = i as f64 / 240.0;
                let theta = if turning { 0.3 + 4.0 * t + 0.2 * (1.3 * t).sin() } else { 0.2 + 1e-3 * t };
                let ph = t.fract();
                let p = if pushes && ph < 0.4 { 1.0 } else { 0.0 };
                let off = |k: usize| want[k][0] * theta.sin() + want[k][1] * theta.cos() + want[k][2];
                f.push([off(0) + 40.0 * p, off(1) - 60.0 * p, off(2) + 5.0 * p]);
                m.push([off(3) + 2.0 * p, off(4) - 3.0 * p, off(5) + 15.0 * p]);
                th.push(theta);
            }
            let fm: Vec<f64> = f.iter().map(|v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).collect();
            ts.push(Channel::point("force", ChannelKind::Force, "N", "N", f));
            ts.push(Channel::point("moment", ChannelKind::Moment, "N·m", "N·m", m));
            ts.push(Channel::scalar("wheel_angle", ChannelKind::Angle, "rad", "deg", th));
            ts.push(Channel::scalar("total_force", ChannelKind::Force, "N", "N", fm));
            ts
        };
        let trial = make(2400, true, true);
        let w = fit_wheel_offsets(&trial, None, KTK_MZ_RANGE_NM).unwrap().unwrap();
        assert!(!w.constant_only && w.iterations > 10, "{w:?}");
        // Pushes are 40 % of the time: the selection keeps no push sample; the recoveries' Mz
        // offset spans 1 N·m < 2.24, so of the 1440 recovery samples only the last round's 1 %
        // (removed with the last push samples) goes.
        assert!((1400..=1440).contains(&w.samples_used), "{w:?}");
        for (c, want) in w.coef.iter().zip(want) {
            let c = c.unwrap();
            assert!((0..3).all(|k| (c[k] - want[k]).abs() < 1e-6), "{c:?} vs {want:?}");
        }
        let mut clean = trial.clone();
        w.apply(&mut clean);
        let f = clean.point("force").unwrap();
        let fm = clean.scalar("total_force").unwrap();
        for i in (0..2400).step_by(37) {
            let t = i as f64 / 240.0;
            let p = if t.fract() < 0.4 { 1.0 } else { 0.0 };
            assert!(
                (f[i][1] + 60.0 * p).abs() < 1e-6 && (fm[i] - (f[i][0].hypot(f[i][1]).hypot(f[i][2]))).abs() < 1e-9
            );
        }
        assert_eq!(w.to_json()["coefficients"]["Mz"]["unit"], "N·m");
        // A baseline turning with the wheel, no push: the same coefficients.
        let base = make(1200, false, true);
        let b = fit_wheel_offsets(&trial, Some((&base, "b.csv")), KTK_MZ_RANGE_NM).unwrap().unwrap();
        assert_eq!((b.samples_used, b.iterations), (1200, 0));
        assert!((b.coef[1].unwrap()[0] - want[1][0]).abs() < 1e-6);
        // A static baseline: the constant only (the offset at θ ≈ 0.2 rad).
        let st = make(480, false, false);
        let s = fit_wheel_offsets(&trial, Some((&st, "static.csv")), KTK_MZ_RANGE_NM).unwrap().unwrap();
        assert!(s.constant_only, "{s:?}");
        let c = s.coef[0].unwrap();
        let th = 0.2f64;
        assert!(c[0] == 0.0 && (c[2] - (6.0 * th.sin() - 4.0 * th.cos() + 9.0)).abs() < 0.02, "{c:?}");
        // Not a SmartWheel stream: nothing; a baseline without the angle: an error.
        let mut lever = trial.clone();
        lever.channels.retain(|c| c.name != "wheel_angle");
        assert!(fit_wheel_offsets(&lever, None, 2.24).unwrap().is_none());
        let e = fit_wheel_offsets(&trial, Some((&lever, "x.csv")), 2.24).unwrap_err();
        assert!(e.to_string().contains("wheel_angle"), "{e}");
    }

    /// fei-nta trial 2, right SmartWheel: the notes say |F| stays at 5–20 N between pushes; after
    /// the automatic method the force components' RMS over the recoveries (|Mz| rule of the
    /// notes, 0.05 s margins) falls to less than 0.6 of what it was (measured: Fx 12.2 -> 2.2 N,
    /// Fy 10.4 -> 5.5 N; the selection also keeps the low-Mz ends of pushes, which the library
    /// does too).
    #[test]
    fn fei_nta_sw2_offsets() {
        use crate::cycles::{CycleRule, detect_cycles};
        use crate::readers::{ReadOptions, read_path};
        let p = format!("{}/../shared/data/fei-nta-propulsion/day2/trial-02/SW2-02.csv", env!("CARGO_MANIFEST_DIR"));
        let p = std::path::Path::new(&p);
        if !p.exists() {
            eprintln!("skipped: {} not found", p.display());
            return;
        }
        let rec = read_path(p, &ReadOptions::default()).expect("read SW2-02.csv");
        let ts = rec.stream("kinetics").expect("kinetics").clone();
        let w = fit_wheel_offsets(&ts, None, KTK_MZ_RANGE_NM).unwrap().unwrap();
        eprintln!("{}", w.describe());
        let mz: Vec<f64> = ts.point("moment").unwrap().iter().map(|v| v[2].abs()).collect();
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
        let mut mask = vec![false; mz.len()];
        for cy in &c {
            if let Some(e) = cy.end_s {
                let (a, b) = (((cy.recovery_start_s + 0.05) * ts.rate_hz) as usize, ((e - 0.05) * ts.rate_hz) as usize);
                mask.iter_mut().take(b).skip(a).for_each(|m| *m = true);
            }
        }
        let n = mask.iter().filter(|&&b| b).count();
        assert!(n > 500);
        let mut clean = ts.clone();
        w.apply(&mut clean);
        let rms = |v: &[f64]| (v.iter().zip(&mask).filter(|p| *p.1).map(|p| p.0 * p.0).sum::<f64>() / n as f64).sqrt();
        for k in 0..2 {
            let y: Vec<f64> = ts.point("force").unwrap().iter().map(|v| v[k]).collect();
            let z: Vec<f64> = clean.point("force").unwrap().iter().map(|v| v[k]).collect();
            let (before, after) = (rms(&y), rms(&z));
            eprintln!("F{k}: recovery rms {before:.2} N -> {after:.2} N");
            assert!(before > 8.0 && after < 0.6 * before, "F{k}: {before} -> {after}");
        }
    }
}
