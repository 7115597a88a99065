//! Matsuoka two-neuron oscillator: the rhythm generator that drives each joint (paper section III.B,
//! equations (3)-(7)), in the general form with adaptation (self-inhibition) of Matsuoka (1985, 2011).
//!
//! For one joint, with the sensory feedback `feed` computed by the caller (paper eq. (8):
//! `k θ + c θ̇ + p + INV(θ)`):
//!
//! ```text
//! n = y1 − y2,            y_k = max(0, u_k)
//! τ1 u̇1 = −u1 − δ y2 − β v1 + feed + s
//! τ2 u̇2 = −u2 − δ y1 − β v2 − feed + s
//! τ′ v̇_k = −v_k + y_k     (k = 1, 2)
//! ```
//!
//! `β = 0` and `s = 0` give the paper's equations (3)-(7) exactly (see [`OscillatorParams::paper_form`]).
//! Without adaptation (`β = 0`) the two-neuron network has no oscillation of its own: for constant input
//! it settles to an equilibrium (the symmetric point `u1 = u2 = s/(1+δ)` when `δ < 1`, a winner-take-all
//! point when `δ > 1`); rhythm then has to come from the feedback loop through the body. With adaptation
//! (`β > 0`) and constant tonic input `s > 0` the symmetric oscillator (`τ1 = τ2 = τ`, feed = 0)
//! oscillates by itself when `1 + τ/τ′ < δ < 1 + β`, with a period approximated by
//! [`matsuoka_2011_period`].
//!
//! All state variables and inputs are dimensionless "neural" quantities; time constants are in seconds.
//!
//! Integration ([`step`]): second-order exponential time differencing, ETD2RK of Cox & Matthews (2002,
//! J. Comput. Phys. 176:430-455). Each variable obeys `τ ẋ = −x + N(state)`; the leak `−x/τ` is
//! integrated exactly and the coupling `N` (inhibition, adaptation, feed, tonic input) by a trapezoid-like
//! predictor/corrector. Consequences: the leak is unconditionally stable for any `dt`, equilibria of the
//! continuous system are exact fixed points of the step for every `dt`, and the global error is `O(dt²)`
//! (the `max(0, ·)` kinks are Lipschitz, so the order is kept). `feed` is held constant over a step (zero
//! order hold, the value at the start of the step). No allocation anywhere in stepping.

use super::SimError;
use serde::{Deserialize, Serialize};

/// Parameters of one Matsuoka oscillator.
///
/// Units: time constants in seconds; `delta`, `beta`, `s` dimensionless. The [`Default`] is a
/// self-oscillating set (`τ1 = τ2 = 0.05 s`, `τ′ = 0.1 s`, `δ = 2`, `β = 2.5`, `s = 1`; period ≈ 0.38 s
/// by [`matsuoka_2011_period`]). The paper's own form is [`OscillatorParams::paper_form`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OscillatorParams {
    /// τ1, time constant of neuron 1's membrane state `u1` (s, > 0). Default 0.05 s.
    pub tau1_s: f64,
    /// τ2, time constant of neuron 2's membrane state `u2` (s, > 0). Default 0.05 s.
    pub tau2_s: f64,
    /// τ′, time constant of the adaptation (fatigue) states `v1`, `v2` (s, > 0). Default 0.1 s.
    /// Irrelevant to the output when `beta == 0`, but must still be > 0.
    pub tau_adapt_s: f64,
    /// δ, weight of the mutual inhibition between the two neurons (dimensionless, ≥ 0). Default 2.
    pub delta: f64,
    /// β, weight of the self-inhibition by adaptation (dimensionless, ≥ 0; 0 = the paper's form).
    /// Default 2.5.
    pub beta: f64,
    /// s, tonic (constant excitatory) input added to both neurons (dimensionless, finite; 0 = the
    /// paper's form, where the stationary signal `p` of eq. (8) enters through `feed`). Default 1.
    pub s: f64,
}

impl Default for OscillatorParams {
    fn default() -> Self {
        Self { tau1_s: 0.05, tau2_s: 0.05, tau_adapt_s: 0.1, delta: 2.0, beta: 2.5, s: 1.0 }
    }
}

impl OscillatorParams {
    /// The paper's equations (3)-(7) exactly: time constants `tau1_s`, `tau2_s` (s) and mutual
    /// inhibition `delta`, no adaptation (`beta = 0`), no tonic input (`s = 0`); `tau_adapt_s` is set to
    /// 1 s (unused because `beta = 0`). Not validated; call [`OscillatorParams::validate`].
    pub fn paper_form(tau1_s: f64, tau2_s: f64, delta: f64) -> Self {
        Self { tau1_s, tau2_s, tau_adapt_s: 1.0, delta, beta: 0.0, s: 0.0 }
    }

    /// Checks that every time constant is finite and > 0 s, `delta` and `beta` are finite and ≥ 0, and
    /// `s` is finite. The error names the field and its value.
    pub fn validate(&self) -> Result<(), SimError> {
        for (field, value) in [("tau1_s", self.tau1_s), ("tau2_s", self.tau2_s), ("tau_adapt_s", self.tau_adapt_s)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SimError::Oscillator { field, value, expected: "a finite time constant > 0 s" });
            }
        }
        for (field, value) in [("delta", self.delta), ("beta", self.beta)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SimError::Oscillator { field, value, expected: "a finite weight >= 0" });
            }
        }
        if !self.s.is_finite() {
            return Err(SimError::Oscillator { field: "s", value: self.s, expected: "a finite tonic input" });
        }
        Ok(())
    }

    /// Period (s) predicted by [`matsuoka_2011_period`] for these parameters, when they are in that
    /// formula's domain: symmetric time constants (`tau1_s == tau2_s`), positive tonic input `s > 0`, and
    /// the oscillation conditions. Holds for `feed = 0` (a constant feed biases the oscillator). `None`
    /// otherwise.
    pub fn predicted_period_s(&self) -> Option<f64> {
        if self.tau1_s != self.tau2_s || self.s.is_nan() || self.s <= 0.0 {
            return None;
        }
        matsuoka_2011_period(self.tau1_s, self.tau_adapt_s, self.beta, self.delta)
    }
}

/// State of one oscillator: membrane states `u1`, `u2` and adaptation states `v1`, `v2`
/// (dimensionless). The all-zero [`Default`] is symmetric; with symmetric inputs (`feed = 0`) a
/// symmetric state stays symmetric for ever, so start a free oscillator from an asymmetric state (e.g.
/// `u1 = 0.1`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OscillatorState {
    /// u1, membrane state of neuron 1 (the neuron excited by a positive feed).
    pub u1: f64,
    /// u2, membrane state of neuron 2.
    pub u2: f64,
    /// v1, adaptation state of neuron 1.
    pub v1: f64,
    /// v2, adaptation state of neuron 2.
    pub v2: f64,
}

/// `max(0, x)` that keeps NaN as NaN (`f64::max` would turn NaN into 0 and hide missing data).
#[inline]
fn relu(x: f64) -> f64 {
    if x < 0.0 { 0.0 } else { x }
}

impl OscillatorState {
    /// y1 = max(0, u1), firing rate of neuron 1 (dimensionless).
    pub fn y1(&self) -> f64 {
        relu(self.u1)
    }

    /// y2 = max(0, u2), firing rate of neuron 2 (dimensionless).
    pub fn y2(&self) -> f64 {
        relu(self.u2)
    }

    /// Oscillator output n = y1 − y2 (paper eq. (3); dimensionless, the caller scales it to a torque).
    pub fn output(&self) -> f64 {
        self.y1() - self.y2()
    }
}

/// The bracketed "input" terms `N` of each equation, written `τ ẋ = −x + N`:
/// `[−δ y2 − β v1 + feed + s, −δ y1 − β v2 − feed + s, y1, y2]` for `[u1, u2, v1, v2]`.
#[inline]
fn inputs(p: &OscillatorParams, x: &OscillatorState, feed: f64) -> [f64; 4] {
    let y1 = x.y1();
    let y2 = x.y2();
    [-p.delta * y2 - p.beta * x.v1 + feed + p.s, -p.delta * y1 - p.beta * x.v2 - feed + p.s, y1, y2]
}

/// Time derivatives of the state (units 1/s) for constant sensory feedback `feed` (dimensionless):
/// `u̇1 = (−u1 − δ y2 − β v1 + feed + s)/τ1`, `u̇2 = (−u2 − δ y1 − β v2 − feed + s)/τ2`,
/// `v̇_k = (−v_k + y_k)/τ′`. Returned as an [`OscillatorState`] holding the rates.
pub fn derivative(p: &OscillatorParams, x: &OscillatorState, feed: f64) -> OscillatorState {
    let n = inputs(p, x, feed);
    OscillatorState {
        u1: (n[0] - x.u1) / p.tau1_s,
        u2: (n[1] - x.u2) / p.tau2_s,
        v1: (n[2] - x.v1) / p.tau_adapt_s,
        v2: (n[3] - x.v2) / p.tau_adapt_s,
    }
}

/// ETD2RK weights for one time constant and step: `phi = 1 − e^(−r)` and `psi = 1 − phi/r`, r = dt/τ.
#[inline]
fn etd_weights(dt: f64, tau: f64) -> (f64, f64) {
    let r = dt / tau;
    let phi = -(-r).exp_m1();
    let psi = if r < 1e-3 {
        // Series of 1 − (1 − e^(−r))/r; avoids the cancellation for small r.
        r * (0.5 - r * (1.0 / 6.0 - r * (1.0 / 24.0 - r / 120.0)))
    } else {
        1.0 - phi / r
    };
    (phi, psi)
}

/// Advances one oscillator by `dt` seconds with sensory feedback `feed` (dimensionless) held constant
/// over the step. Scheme: ETD2RK (exact exponential integration of the leak, second-order
/// predictor/corrector for the coupling; see the module docs). Stable for any `dt > 0` as far as the leak
/// is concerned; for accuracy use `dt` well below the time constants (the caller uses ≤ 1 ms).
/// `dt` that is not finite or not > 0 leaves the state unchanged. Parameters are assumed validated
/// ([`OscillatorParams::validate`]); NaN in `feed` or in the state propagates as NaN.
pub fn step(p: &OscillatorParams, x: &mut OscillatorState, feed: f64, dt: f64) {
    if !(dt.is_finite() && dt > 0.0) {
        return;
    }
    step_weighted(p, &weights(p, dt), x, feed);
}

/// The ETD2RK weights (phi, psi) of τ1, τ2 and τ′ for a step `dt`: `[phi1, psi1, phi2, psi2,
/// phia, psia]` ([`step`] computes them every call; [`OscillatorBank`] caches them per dt).
#[inline]
fn weights(p: &OscillatorParams, dt: f64) -> [f64; 6] {
    let (phi1, psi1) = etd_weights(dt, p.tau1_s);
    let (phi2, psi2) = etd_weights(dt, p.tau2_s);
    let (phia, psia) = etd_weights(dt, p.tau_adapt_s);
    [phi1, psi1, phi2, psi2, phia, psia]
}

/// [`step`] with precomputed [`weights`].
#[inline]
fn step_weighted(p: &OscillatorParams, w: &[f64; 6], x: &mut OscillatorState, feed: f64) {
    let [phi1, psi1, phi2, psi2, phia, psia] = *w;
    let n0 = inputs(p, x, feed);
    // Predictor (exponential Euler): x + phi (N(x) − x), exact for constant N.
    let a = OscillatorState {
        u1: x.u1 + phi1 * (n0[0] - x.u1),
        u2: x.u2 + phi2 * (n0[1] - x.u2),
        v1: x.v1 + phia * (n0[2] - x.v1),
        v2: x.v2 + phia * (n0[3] - x.v2),
    };
    // Corrector: linear-in-time N between the start and the predicted end of the step.
    let na = inputs(p, &a, feed);
    *x = OscillatorState {
        u1: a.u1 + psi1 * (na[0] - n0[0]),
        u2: a.u2 + psi2 * (na[1] - n0[1]),
        v1: a.v1 + psia * (na[2] - n0[2]),
        v2: a.v2 + psia * (na[3] - n0[3]),
    };
}

/// One Matsuoka oscillator per joint: parameters and states, stepped together.
#[derive(Clone, Debug)]
pub struct OscillatorBank {
    params: Vec<OscillatorParams>,
    states: Vec<OscillatorState>,
    /// ETD2 weights of each oscillator for the step `weights_dt` (NaN: not computed yet).
    weights: Vec<[f64; 6]>,
    weights_dt: f64,
}

/// Banks are equal when their parameters and states are (the weight cache is derived from them).
impl PartialEq for OscillatorBank {
    fn eq(&self, other: &Self) -> bool {
        self.params == other.params && self.states == other.states
    }
}

impl OscillatorBank {
    /// A bank with one oscillator per entry of `params`, every state zero (set asymmetric initial states
    /// through [`OscillatorBank::states_mut`]). Errors if any parameter set fails
    /// [`OscillatorParams::validate`] (the message names the oscillator index).
    pub fn new(params: Vec<OscillatorParams>) -> Result<Self, SimError> {
        let states = vec![OscillatorState::default(); params.len()];
        Self::with_states(params, states)
    }

    /// A bank with given parameters and initial states (same length). Errors on a length mismatch or a
    /// parameter set that fails validation.
    pub fn with_states(params: Vec<OscillatorParams>, states: Vec<OscillatorState>) -> Result<Self, SimError> {
        if params.len() != states.len() {
            return Err(SimError::BankLength { params: params.len(), states: states.len() });
        }
        for (index, p) in params.iter().enumerate() {
            p.validate().map_err(|e| SimError::BankOscillator { index, source: Box::new(e) })?;
        }
        let weights = vec![[f64::NAN; 6]; params.len()];
        Ok(Self { params, states, weights, weights_dt: f64::NAN })
    }

    /// Number of oscillators.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// True when the bank holds no oscillator.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Parameters, one per oscillator.
    pub fn params(&self) -> &[OscillatorParams] {
        &self.params
    }

    /// Replaces the parameters of oscillator `index` (e.g. the paper switches τ1, τ2, δ between the
    /// driving and the recovery phase), keeping its state. Errors on a bad index or invalid parameters.
    pub fn set_params(&mut self, index: usize, params: OscillatorParams) -> Result<(), SimError> {
        let len = self.params.len();
        params.validate().map_err(|e| SimError::BankOscillator { index, source: Box::new(e) })?;
        let slot = self.params.get_mut(index).ok_or(SimError::OscillatorIndex { index, len })?;
        *slot = params;
        if let Some(w) = self.weights.get_mut(index)
            && self.weights_dt.is_finite()
        {
            *w = weights(&params, self.weights_dt);
        }
        Ok(())
    }

    /// States, one per oscillator.
    pub fn states(&self) -> &[OscillatorState] {
        &self.states
    }

    /// Mutable states (to set initial conditions or reset); the length cannot change.
    pub fn states_mut(&mut self) -> &mut [OscillatorState] {
        &mut self.states
    }

    /// Advances every oscillator by `dt` seconds with [`step`]; oscillator `i` gets feedback `feeds[i]`
    /// (dimensionless). `feeds` should have [`OscillatorBank::len`] entries: extra entries are ignored
    /// and missing ones are taken as 0. No allocation.
    pub fn step_all(&mut self, feeds: &[f64], dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        // The weights depend only on the time constants and dt: computed once per dt (and per
        // parameter change) instead of three exponentials per oscillator and step; same numbers.
        if dt != self.weights_dt {
            for (w, p) in self.weights.iter_mut().zip(&self.params) {
                *w = weights(p, dt);
            }
            self.weights_dt = dt;
        }
        for (i, ((p, x), w)) in self.params.iter().zip(self.states.iter_mut()).zip(&self.weights).enumerate() {
            let feed = feeds.get(i).copied().unwrap_or(0.0);
            step_weighted(p, w, x, feed);
        }
    }

    /// Writes the output `n = y1 − y2` of each oscillator into `out` (dimensionless); writes
    /// `min(out.len(), len())` entries and leaves the rest of `out` untouched. No allocation.
    pub fn outputs(&self, out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(self.states.iter()) {
            *o = x.output();
        }
    }
}

/// Approximate period (s) of the free symmetric Matsuoka oscillator, from Matsuoka K. (2011) "Analysis
/// of a neural oscillator", Biological Cybernetics 104:297–304 (doi:10.1007/s00422-011-0432-z).
///
/// In that paper's notation (τ = membrane time constant, T = adaptation time constant, b = adaptation
/// weight, a = mutual-inhibition weight, c > 0 constant tonic input, no external input) the natural
/// angular frequency is approximately
///
/// ```text
/// ω ≈ (1/T) · sqrt( ((τ + T) b − τ a) / (τ a) ),      period = 2π / ω
/// ```
///
/// independent of c. Here `tau_s` = τ (= τ1 = τ2, s), `tau_adapt_s` = T (= τ′, s), `beta` = b,
/// `delta` = a. Source of the formula text: the paper itself was not available here; the formula was
/// taken from two public implementations that cite it and agree with each other: the
/// engwellingtonpeb/DSc MATLAB `05_TuningScripts/MatsuOscillator.m` (which also gives the inverse
/// `τ = T b / (a T² ω² + a − b)`, consistent with this form) and the commented `getFrequency` of a C++
/// `MatsuNode.cpp` (neural-oscillator audio code). Independent check (derived by hand, tested): at the
/// Hopf boundary `a = 1 + τ/T` it equals the exact linearised frequency `sqrt((1 + b − a)/(τ T))` of the
/// antisymmetric mode (u1 − u2, v1 − v2).
///
/// Validity: self-oscillation requires `1 + τ/T < a < 1 + b` (below: the symmetric equilibrium is
/// stable; above: winner-take-all equilibrium). Inside that range the radicand is positive. It is an
/// approximation, not exact: against the simulated limit cycle (tests) it is within 0.2 % at τ = 0.05 s,
/// T = 0.1 s, b = 2.5, a = 2 and within 0.5 % at τ = 0.05 s, T = 0.25 s, b = 3, a = 2, but 2.6 % off at
/// T/τ = 5, b = 2.5, a = 2, 4.3 % at T/τ = 10, a = 1.5, and 36 % off at T/τ = 12, b = a = 2.5 (a strongly
/// non-sinusoidal limit cycle). It assumes `τ1 = τ2`, constant `s > 0` and zero feed.
/// Returns `None` when an input is not finite, a time constant is ≤ 0, or the condition fails.
pub fn matsuoka_2011_period(tau_s: f64, tau_adapt_s: f64, beta: f64, delta: f64) -> Option<f64> {
    let finite = tau_s.is_finite() && tau_adapt_s.is_finite() && beta.is_finite() && delta.is_finite();
    if !(finite && tau_s > 0.0 && tau_adapt_s > 0.0) {
        return None;
    }
    if !(delta > 1.0 + tau_s / tau_adapt_s && delta < 1.0 + beta) {
        return None;
    }
    let radicand = ((tau_s + tau_adapt_s) * beta - tau_s * delta) / (tau_s * delta);
    if !radicand.is_finite() || radicand <= 0.0 {
        return None;
    }
    let omega = radicand.sqrt() / tau_adapt_s;
    Some(std::f64::consts::TAU / omega)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sym(tau: f64, tau_adapt: f64, beta: f64, delta: f64, s: f64) -> OscillatorParams {
        OscillatorParams { tau1_s: tau, tau2_s: tau, tau_adapt_s: tau_adapt, delta, beta, s }
    }

    /// Simulates a free oscillator (feed 0) from u1 = 0.1 and returns the mean period (s) between
    /// upward zero crossings of n (linearly interpolated) after `transient_s`.
    fn measured_period(p: &OscillatorParams, dt: f64, transient_s: f64, measure_s: f64) -> Option<f64> {
        let mut x = OscillatorState { u1: 0.1, ..Default::default() };
        let n_transient = (transient_s / dt).round() as usize;
        for _ in 0..n_transient {
            step(p, &mut x, 0.0, dt);
        }
        let n_measure = (measure_s / dt).round() as usize;
        let mut prev = x.output();
        let mut first: Option<f64> = None;
        let mut last = 0.0;
        let mut count = 0usize;
        for k in 0..n_measure {
            step(p, &mut x, 0.0, dt);
            let cur = x.output();
            if prev < 0.0 && cur >= 0.0 {
                let t = (k as f64 + (-prev) / (cur - prev)) * dt;
                if first.is_none() {
                    first = Some(t);
                } else {
                    count += 1;
                }
                last = t;
            }
            prev = cur;
        }
        let first = first?;
        if count == 0 { None } else { Some((last - first) / count as f64) }
    }

    fn simulate(p: &OscillatorParams, x0: OscillatorState, feed: f64, dt: f64, t_s: f64) -> OscillatorState {
        let mut x = x0;
        let n = (t_s / dt).round() as usize;
        for _ in 0..n {
            step(p, &mut x, feed, dt);
        }
        x
    }

    /// Peak-to-peak of n over `window_s` seconds, continuing from `x`.
    fn output_range(p: &OscillatorParams, x: &mut OscillatorState, feed: f64, dt: f64, window_s: f64) -> f64 {
        let n = (window_s / dt).round() as usize;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..n {
            step(p, x, feed, dt);
            let y = x.output();
            lo = lo.min(y);
            hi = hi.max(y);
        }
        hi - lo
    }

    fn max_abs_diff(a: &OscillatorState, b: &OscillatorState) -> f64 {
        [(a.u1 - b.u1), (a.u2 - b.u2), (a.v1 - b.v1), (a.v2 - b.v2)].iter().fold(0.0_f64, |m, d| m.max(d.abs()))
    }

    const KICK: OscillatorState = OscillatorState { u1: 0.1, u2: 0.0, v1: 0.0, v2: 0.0 };

    #[test]
    fn formula_hand_values_and_domain() {
        // τ = 0.05, T = 0.1, b = 2.5, a = 2: ω = 10·sqrt((0.15·2.5 − 0.1)/0.1) = 10·sqrt(2.75).
        let t = matsuoka_2011_period(0.05, 0.1, 2.5, 2.0).unwrap();
        assert!((t - std::f64::consts::TAU / (10.0 * 2.75_f64.sqrt())).abs() < 1e-12, "{t}");
        assert!((t - 0.378_890_330).abs() < 1e-8, "{t}");
        // At the Hopf boundary a → 1 + τ/T the linearised antisymmetric mode has
        // ω² = (1 + b − a)/(τ T) = (2.5 − 0.5)/0.005 = 400, ω = 20 rad/s.
        let t_hopf = matsuoka_2011_period(0.05, 0.1, 2.5, 1.5 + 1e-12).unwrap();
        assert!((t_hopf - std::f64::consts::TAU / 20.0).abs() < 1e-9, "{t_hopf}");
        // Outside the oscillation domain, or bad inputs.
        assert_eq!(matsuoka_2011_period(0.05, 0.1, 2.5, 1.5), None);
        assert_eq!(matsuoka_2011_period(0.05, 0.1, 2.5, 1.2), None);
        assert_eq!(matsuoka_2011_period(0.05, 0.1, 2.5, 3.5), None);
        assert_eq!(matsuoka_2011_period(0.05, 0.1, 0.0, 2.0), None);
        assert_eq!(matsuoka_2011_period(0.0, 0.1, 2.5, 2.0), None);
        assert_eq!(matsuoka_2011_period(0.05, -0.1, 2.5, 2.0), None);
        assert_eq!(matsuoka_2011_period(f64::NAN, 0.1, 2.5, 2.0), None);
        assert_eq!(matsuoka_2011_period(0.05, 0.1, f64::INFINITY, 2.0), None);
        // Scale invariance: doubling both time constants doubles the period.
        let t2 = matsuoka_2011_period(0.1, 0.2, 2.5, 2.0).unwrap();
        assert!((t2 - 2.0 * t).abs() < 1e-12);
        // predicted_period_s needs τ1 = τ2 and s > 0.
        assert_eq!(OscillatorParams::default().predicted_period_s(), Some(t));
        assert_eq!(OscillatorParams { tau2_s: 0.06, ..Default::default() }.predicted_period_s(), None);
        assert_eq!(OscillatorParams { s: 0.0, ..Default::default() }.predicted_period_s(), None);
    }

    #[test]
    fn period_matches_formula_tau_ratio_2() {
        // τ′/τ = 2: τ = 0.05 s, τ′ = 0.1 s, β = 2.5, δ = 2, s = 1, feed = 0; at the caller's dt = 1 ms.
        let p = sym(0.05, 0.1, 2.5, 2.0, 1.0);
        let formula = matsuoka_2011_period(0.05, 0.1, 2.5, 2.0).unwrap();
        for dt in [1e-3, 1e-4] {
            let measured = measured_period(&p, dt, 10.0, 20.0).unwrap();
            let rel = (measured - formula).abs() / formula;
            println!("tau'/tau = 2, dt {dt}: measured {measured:.6} s, formula {formula:.6} s, rel {rel:.2e}");
            assert!(rel < 0.05, "dt {dt}: measured {measured} s vs formula {formula} s ({rel})");
        }
    }

    #[test]
    fn period_matches_formula_second_set() {
        // τ = 0.05 s, τ′ = 0.25 s (ratio 5), β = 3, δ = 2, s = 1; and the same with s = 2 (the period
        // does not depend on the tonic input, the oscillator is homogeneous of degree 1 in s).
        let formula = matsuoka_2011_period(0.05, 0.25, 3.0, 2.0).unwrap();
        for s in [1.0, 2.0] {
            let p = sym(0.05, 0.25, 3.0, 2.0, s);
            let measured = measured_period(&p, 1e-3, 10.0, 20.0).unwrap();
            let rel = (measured - formula).abs() / formula;
            println!("second set, s {s}: measured {measured:.6} s, formula {formula:.6} s, rel {rel:.2e}");
            assert!(rel < 0.05, "s {s}: measured {measured} s vs formula {formula} s ({rel})");
        }
    }

    #[test]
    fn paper_form_settles_to_symmetric_equilibrium() {
        // β = 0, δ = 0.5 < 1, s = 1, feed = 0: u1 = u2 = s/(1 + δ) = 2/3, n = 0.
        let p = sym(0.05, 0.1, 0.0, 0.5, 1.0);
        let mut x = simulate(&p, KICK, 0.0, 1e-3, 5.0);
        assert!(output_range(&p, &mut x, 0.0, 1e-3, 2.0) < 1e-6);
        assert!((x.u1 - 2.0 / 3.0).abs() < 1e-9 && (x.u2 - 2.0 / 3.0).abs() < 1e-9, "{x:?}");
        assert!(x.output().abs() < 1e-9);
        // Constant feed 0.3: u1 + δ u2 = s + f, δ u1 + u2 = s − f  =>  u1 = 19/15, u2 = 1/15, n = 2f/(1 − δ) = 1.2.
        let mut x = simulate(&p, KICK, 0.3, 1e-3, 5.0);
        assert!(output_range(&p, &mut x, 0.3, 1e-3, 2.0) < 1e-6);
        assert!((x.u1 - 19.0 / 15.0).abs() < 1e-9 && (x.u2 - 1.0 / 15.0).abs() < 1e-9, "{x:?}");
        assert!((x.output() - 1.2).abs() < 1e-9);
    }

    #[test]
    fn paper_form_winner_take_all() {
        // The paper's equations exactly (β = 0, s = 0), δ = 2 > 1, unequal τ, stationary feed 0.5:
        // u1 = f = 0.5 (y2 = 0), u2 = −δ·0.5 − 0.5 = −1.5, n = 0.5, whatever τ1, τ2.
        let p = OscillatorParams::paper_form(0.05, 0.08, 2.0);
        p.validate().unwrap();
        let mut x = simulate(&p, OscillatorState::default(), 0.5, 1e-3, 5.0);
        assert!(output_range(&p, &mut x, 0.5, 1e-3, 2.0) < 1e-6);
        assert!((x.u1 - 0.5).abs() < 1e-9 && (x.u2 + 1.5).abs() < 1e-9, "{x:?}");
        // Tonic s = 1, feed 0, δ = 2, start u1 > u2: u1 = s = 1, u2 = s − δ = −1, n = 1.
        let p = sym(0.05, 0.1, 0.0, 2.0, 1.0);
        let mut x = simulate(&p, KICK, 0.0, 1e-3, 5.0);
        assert!(output_range(&p, &mut x, 0.0, 1e-3, 2.0) < 1e-6);
        assert!((x.u1 - 1.0).abs() < 1e-9 && (x.u2 + 1.0).abs() < 1e-9, "{x:?}");
        // Zero input: everything decays to 0 (v with the unused τ′ = 1 s of paper_form, hence 40 s).
        let p = OscillatorParams::paper_form(0.05, 0.05, 2.0);
        let x = simulate(&p, OscillatorState { u1: 0.7, u2: -0.3, v1: 0.2, v2: 0.1 }, 0.0, 1e-3, 40.0);
        assert!(max_abs_diff(&x, &OscillatorState::default()) < 1e-9, "{x:?}");
    }

    #[test]
    fn below_oscillation_threshold_settles_with_adaptation() {
        // β = 2.5, τ = 0.05, τ′ = 0.1: threshold δ > 1 + τ/τ′ = 1.5. With δ = 1.2 the antisymmetric mode
        // has trace (δ − 1)/τ − 1/τ′ = −6 < 0 and det (1 + β − δ)/(τ τ′) > 0: stable. Equilibrium
        // v = y = u = s/(1 + δ + β) = 1/4.7, n = 0.
        let p = sym(0.05, 0.1, 2.5, 1.2, 1.0);
        let mut x = simulate(&p, KICK, 0.0, 1e-3, 10.0);
        assert!(output_range(&p, &mut x, 0.0, 1e-3, 2.0) < 1e-6);
        let u = 1.0 / 4.7;
        assert!(max_abs_diff(&x, &OscillatorState { u1: u, u2: u, v1: u, v2: u }) < 1e-9, "{x:?}");
        // Above the other bound δ > 1 + β (δ = 4): winner-take-all, no oscillation.
        // u1 = s/(1 + β) = 1/3.5, v1 = u1, u2 = s − δ u1 = −1/7, v2 = 0, n = 1/3.5.
        let p = sym(0.05, 0.1, 2.5, 4.0, 1.0);
        let mut x = simulate(&p, KICK, 0.0, 1e-3, 10.0);
        assert!(output_range(&p, &mut x, 0.0, 1e-3, 2.0) < 1e-6);
        let want = OscillatorState { u1: 1.0 / 3.5, u2: -1.0 / 7.0, v1: 1.0 / 3.5, v2: 0.0 };
        assert!(max_abs_diff(&x, &want) < 1e-9, "{x:?}");
    }

    #[test]
    fn derivative_hand_values() {
        let p = OscillatorParams { tau1_s: 0.05, tau2_s: 0.1, tau_adapt_s: 0.2, delta: 2.0, beta: 2.5, s: 1.0 };
        let x = OscillatorState { u1: 0.4, u2: -0.2, v1: 0.1, v2: 0.3 };
        let d = derivative(&p, &x, 0.3);
        // y1 = 0.4, y2 = 0.
        // u̇1 = (−0.4 − 0 − 0.25 + 0.3 + 1)/0.05 = 13;  u̇2 = (0.2 − 0.8 − 0.75 − 0.3 + 1)/0.1 = −6.5;
        // v̇1 = (−0.1 + 0.4)/0.2 = 1.5;  v̇2 = (−0.3 + 0)/0.2 = −1.5.
        let want = OscillatorState { u1: 13.0, u2: -6.5, v1: 1.5, v2: -1.5 };
        assert!(max_abs_diff(&d, &want) < 1e-12, "{d:?}");
        assert!((x.output() - 0.4).abs() < 1e-15);
        // A tiny step moves the state along the derivative.
        let h = 1e-7;
        let mut y = x;
        step(&p, &mut y, 0.3, h);
        let fd = OscillatorState {
            u1: (y.u1 - x.u1) / h,
            u2: (y.u2 - x.u2) / h,
            v1: (y.v1 - x.v1) / h,
            v2: (y.v2 - x.v2) / h,
        };
        assert!(max_abs_diff(&fd, &want) < 1e-4, "{fd:?}");
    }

    #[test]
    fn step_is_exact_for_constant_input_and_keeps_equilibria() {
        // δ = 0, β = 0: each u obeys τ u̇ = −u + const, solved exactly by the exponential step
        // even with dt = 0.4 τ1: u1(t) = 0.9 + (u0 − 0.9) e^(−t/τ1), u2(t) = −0.5 + (u0 + 0.5) e^(−t/τ2).
        let p = OscillatorParams { tau1_s: 0.05, tau2_s: 0.07, tau_adapt_s: 0.1, delta: 0.0, beta: 0.0, s: 0.2 };
        let x = simulate(&p, OscillatorState { u1: -0.3, u2: 0.4, v1: 0.0, v2: 0.0 }, 0.7, 0.02, 0.2);
        let u1 = 0.9 + (-0.3 - 0.9) * (-0.2_f64 / 0.05).exp();
        let u2 = -0.5 + (0.4 + 0.5) * (-0.2_f64 / 0.07).exp();
        assert!((x.u1 - u1).abs() < 1e-12 && (x.u2 - u2).abs() < 1e-12, "{x:?} vs {u1} {u2}");
        // An equilibrium of the ODE is a fixed point of the step for any dt (here dt = 10 τ).
        let p = sym(0.05, 0.1, 2.5, 1.2, 1.0);
        let u = 1.0 / 4.7;
        let eq = OscillatorState { u1: u, u2: u, v1: u, v2: u };
        let mut x = eq;
        step(&p, &mut x, 0.0, 0.5);
        assert!(max_abs_diff(&x, &eq) < 1e-15, "{x:?}");
        // Invalid dt leaves the state unchanged.
        for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            let mut y = KICK;
            step(&p, &mut y, 0.0, dt);
            assert_eq!(y, KICK);
        }
    }

    #[test]
    fn step_converges_second_order() {
        // Oscillating regime (kinks of max(0, ·) crossed several times), 1 s from u1 = 0.1, feed 0.2.
        let p = sym(0.05, 0.1, 2.5, 2.0, 1.0);
        let reference = simulate(&p, KICK, 0.2, 1e-3 / 64.0, 1.0);
        let errs: Vec<f64> = [1e-3, 5e-4, 2.5e-4]
            .iter()
            .map(|&dt| max_abs_diff(&simulate(&p, KICK, 0.2, dt, 1.0), &reference))
            .collect();
        println!("errors {errs:?} ratios {} {}", errs[0] / errs[1], errs[1] / errs[2]);
        assert!(errs[0] < 1e-3, "{errs:?}");
        for w in errs.windows(2) {
            let ratio = w[0] / w[1];
            assert!(ratio > 3.0 && ratio < 5.0, "halving dt should quarter the error: {errs:?}");
        }
    }

    #[test]
    fn nan_propagates() {
        let p = OscillatorParams::default();
        let mut x = KICK;
        step(&p, &mut x, f64::NAN, 1e-3);
        assert!(x.u1.is_nan() && x.output().is_nan());
        let x = OscillatorState { u1: f64::NAN, ..Default::default() };
        assert!(x.y1().is_nan());
    }

    #[test]
    fn validate_rejects_bad_params() {
        assert!(OscillatorParams::default().validate().is_ok());
        let bad = [
            (OscillatorParams { tau1_s: 0.0, ..Default::default() }, "tau1_s"),
            (OscillatorParams { tau2_s: -0.1, ..Default::default() }, "tau2_s"),
            (OscillatorParams { tau_adapt_s: f64::NAN, ..Default::default() }, "tau_adapt_s"),
            (OscillatorParams { delta: -1.0, ..Default::default() }, "delta"),
            (OscillatorParams { beta: f64::INFINITY, ..Default::default() }, "beta"),
            (OscillatorParams { s: f64::NAN, ..Default::default() }, "s ="),
        ];
        for (p, field) in bad {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
    }

    #[test]
    fn params_serde_roundtrip() {
        let p = OscillatorParams { tau1_s: 0.04, tau2_s: 0.06, tau_adapt_s: 0.3, delta: 1.8, beta: 2.2, s: 0.5 };
        let json = serde_json::to_string(&p).unwrap();
        let back: OscillatorParams = serde_json::from_str(&json).unwrap();
        assert_eq!(back, p);
        let typo = r#"{"tau1_s":0.05,"tau2_s":0.05,"tau_adapt_s":0.1,"delta":2,"beta":2.5,"s":1,"gamma":3}"#;
        assert!(serde_json::from_str::<OscillatorParams>(typo).is_err());
    }

    #[test]
    fn bank_matches_individual_steps() {
        let params = vec![
            OscillatorParams::default(),
            OscillatorParams::paper_form(0.04, 0.09, 1.7),
            OscillatorParams { tau1_s: 0.03, tau2_s: 0.06, tau_adapt_s: 0.4, delta: 2.2, beta: 3.0, s: 0.8 },
        ];
        let init = vec![KICK, OscillatorState { u1: -0.2, u2: 0.3, v1: 0.0, v2: 0.1 }, OscillatorState::default()];
        let mut bank = OscillatorBank::with_states(params.clone(), init.clone()).unwrap();
        assert_eq!(bank.len(), 3);
        assert!(!bank.is_empty());
        let mut single = init;
        let mut out = [0.0; 3];
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let feeds = [0.0, 0.4 * (6.0 * t).sin() + 0.3, -0.2];
            bank.step_all(&feeds, 1e-3);
            for ((p, x), f) in params.iter().zip(single.iter_mut()).zip(feeds) {
                step(p, x, f, 1e-3);
            }
            bank.outputs(&mut out);
            for (o, x) in out.iter().zip(&single) {
                assert_eq!(*o, x.output());
            }
        }
        assert_eq!(bank.states(), &single[..]);
        // Missing feeds count as 0; a longer output buffer keeps its tail.
        let mut b2 = bank.clone();
        bank.step_all(&[0.1], 1e-3);
        b2.step_all(&[0.1, 0.0, 0.0, 9.0], 1e-3);
        assert_eq!(bank, b2);
        let mut long = [7.0; 5];
        bank.outputs(&mut long);
        assert_eq!(long[3..], [7.0, 7.0]);
        assert_eq!(long[0], bank.states()[0].output());
    }

    #[test]
    fn bank_construction_and_set_params() {
        assert!(OscillatorBank::new(vec![]).unwrap().is_empty());
        let e = OscillatorBank::new(vec![
            OscillatorParams::default(),
            OscillatorParams { tau1_s: 0.0, ..Default::default() },
        ])
        .unwrap_err();
        assert!(
            matches!(&e, SimError::BankOscillator { index: 1, source } if matches!(**source, SimError::Oscillator { field: "tau1_s", .. }))
        );
        let e = e.to_string();
        assert!(e.contains("oscillator 1") && e.contains("tau1_s"), "{e}");
        assert!(OscillatorBank::with_states(vec![OscillatorParams::default()], vec![]).is_err());
        let mut bank = OscillatorBank::new(vec![OscillatorParams::default(); 2]).unwrap();
        assert_eq!(bank.states(), &[OscillatorState::default(); 2]);
        bank.states_mut()[1] = KICK;
        let q = OscillatorParams::paper_form(0.1, 0.1, 1.5);
        bank.set_params(1, q).unwrap();
        assert_eq!(bank.params()[1], q);
        assert_eq!(bank.states()[1], KICK);
        assert!(matches!(bank.set_params(2, q), Err(SimError::OscillatorIndex { index: 2, len: 2 })));
        assert!(bank.set_params(0, OscillatorParams { beta: -1.0, ..q }).is_err());
        assert_eq!(bank.params()[0], OscillatorParams::default());
    }
}
