//! Marker-based inverse kinematics: per frame, the joint angles q that minimise the weighted
//! squared distances between the model's markers and the measured ones,
//!
//! ```text
//! q* = argmin_q  Σ_k w_k |p_k(q) − x_k|²,   lower ≤ q ≤ upper
//! ```
//!
//! solved by Levenberg–Marquardt with analytic marker Jacobians (column j of marker k:
//! a_j × (p_k − o_j), the joint's world axis crossed with the lever from its origin), warm-started
//! from the previous frame.
//!
//! * **Chains.** Joints attached to the world (directly or through fixed joints) start a chain; a
//!   chain is a joint subtree (one arm of the two-arm model). Markers on different chains do not
//!   interact, so the normal matrix is block-diagonal: each chain is solved as its own small
//!   system (7×7 for an arm), with its own damping and acceptance test, on one shared forward
//!   kinematics per iteration. Markers fixed to the world (the thorax of propel's model) have
//!   residuals but no unknowns.
//! * **Missing markers** (NaN coordinates) drop out of the fit for that frame (weight 0).
//! * **Too few markers**: a chain with fewer than [`IkOptions::min_markers_per_chain`] present
//!   markers, or whose normal matrix is rank-deficient at the solution (a joint no present marker
//!   moves), is *flagged* for that frame ([`ChainStatus::TooFewMarkers`],
//!   [`ChainStatus::Unobservable`]): the joints without an estimate ([`IkSolver::joint_estimated`]:
//!   all of the chain's, or those the rank check blames) are written as NaN rather than guessed, and
//!   a chain with too few markers starts the next frame cold.
//! * **Joint limits** (URDF lower/upper) are kept by projection: the step is solved with the joints
//!   at a bound whose descent direction points outward held fixed (an active set), then the result
//!   is clamped into the box.
//! * **LM** as in the C++ anchor (../shared/anchors/pin_bench.cpp): (H + λ diag(H) + 10⁻⁹ I) Δq =
//!   −g with H = JᵀWJ, g = JᵀWr; a step is accepted when it lowers the chain's cost (λ × 0.3),
//!   otherwise rejected (λ × 10). A chain stops when its largest step is below
//!   [`IkOptions::tolerance_rad`] or its cost decreased by less than 10⁻¹²·(1 + cost) m² (the
//!   anchor's rule).
//! * **Cold starts** (the first frame, or after a flagged frame): LM from each of two postures
//!   (the model's zero posture and the middle of the joint ranges, both clamped into the limits)
//!   with up to [`IkOptions::first_frame_iterations`]; per chain the lower cost wins.
//!
//! No heap allocation per frame: all workspace is allocated in [`IkSolver::new`].

mod cholesky;
pub mod config;
mod error;
pub mod standalone;
pub mod thorax;
pub mod trial;

pub use cholesky::cholesky_solve;
use cholesky::observable;
pub use config::{IkConfig, IkFrame};
pub use error::IkError;

use crate::dynamics::{self, Data, DynamicsError};
use crate::model::Model;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// LM iterations per frame from a warm start.
    pub max_iterations: usize,
    /// LM iterations per starting posture of a cold start.
    pub first_frame_iterations: usize,
    /// A chain has converged when its largest joint step is below this (rad).
    pub tolerance_rad: f64,
    /// A chain needs at least this many present markers with weight > 0.
    pub min_markers_per_chain: usize,
    /// Keep q within the URDF position limits.
    pub respect_limits: bool,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            max_iterations: 50,
            first_frame_iterations: 200,
            tolerance_rad: 1e-8,
            min_markers_per_chain: 3,
            respect_limits: true,
        }
    }
}

/// One independent subtree of joints (an arm) and the markers it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The name of its root joint.
    pub name: String,
    /// Joint indices (q order) in the chain, every parent before its children.
    pub joints: Vec<usize>,
    /// Marker indices carried by the chain's bodies.
    pub markers: Vec<usize>,
}

/// Outcome of one chain in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChainStatus {
    /// Converged (step below the tolerance or cost no longer decreasing).
    Solved,
    /// Stopped at the iteration limit; q is the best found.
    MaxIterations,
    /// Fewer present markers than the minimum: flagged, q not estimated.
    TooFewMarkers,
    /// The present markers do not determine every joint (rank-deficient normal matrix): flagged.
    Unobservable,
}

impl ChainStatus {
    /// A flagged chain has no estimate for some (unobservable) or all (too few markers) of its
    /// joints in this frame.
    pub fn flagged(self) -> bool {
        matches!(self, ChainStatus::TooFewMarkers | ChainStatus::Unobservable)
    }
    /// Code stored in outputs: 0 solved, 1 iteration limit, 2 too few markers, 3 unobservable.
    pub fn code(self) -> u8 {
        match self {
            ChainStatus::Solved => 0,
            ChainStatus::MaxIterations => 1,
            ChainStatus::TooFewMarkers => 2,
            ChainStatus::Unobservable => 3,
        }
    }
}

/// Summary of one solved frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSummary {
    /// LM iterations (over all starts of a cold start; max over chains).
    pub iterations: usize,
    /// Forward-kinematics evaluations.
    pub fk_evals: usize,
    /// RMS distance between model and measured markers over the present markers with weight > 0
    /// (m); NaN when none.
    pub rms_m: f64,
    /// Present markers with weight > 0.
    pub markers_used: usize,
}

/// Per-chain LM state and workspace.
#[derive(Debug, Clone)]
struct ChainWork {
    n: usize,
    h: Vec<f64>,
    a: Vec<f64>,
    g: Vec<f64>,
    dq: Vec<f64>,
    jcol: Vec<V3>,
    lambda: f64,
    cost: f64,
    done: bool,
    status: ChainStatus,
    /// The chain has a pose from a previous frame to warm-start from.
    warm: bool,
    best_cost: f64,
    best_status: ChainStatus,
    best_q: Vec<f64>,
    /// Stepped in the current iteration (its H needs refreshing).
    stepped: bool,
    /// Per local joint: not determined by the present markers in this frame.
    unobservable: Vec<bool>,
}

/// The IK solver for one model (see the module docs). Reuse it across frames: it keeps the last
/// solution as the next frame's start.
#[derive(Debug, Clone)]
pub struct IkSolver<'m> {
    model: &'m Model,
    opts: IkOptions,
    data: Data,
    chains: Vec<Chain>,
    work: Vec<ChainWork>,
    /// Chain of each joint.
    joint_chain: Vec<usize>,
    /// Local index of each joint in its chain.
    joint_local: Vec<usize>,
    /// Per marker: (start, end) into `anc`: its ancestor joints.
    anc_range: Vec<(usize, usize)>,
    anc: Vec<usize>,
    /// Chain of each marker (None: fixed to the world).
    marker_chain: Vec<Option<usize>>,
    base_w: Vec<f64>,
    w: Vec<f64>,
    targets: Vec<V3>,
    residual: Vec<f64>,
    q: Vec<f64>,
    q_trial: Vec<f64>,
    q_warm: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    starts: [Vec<f64>; 2],
}

impl<'m> IkSolver<'m> {
    /// Workspace for `model` with the marker weights of its marker set.
    pub fn new(model: &'m Model, opts: IkOptions) -> IkSolver<'m> {
        let nq = model.nq();
        let joints = model.joints();
        let mut joint_chain = vec![0; nq];
        let mut chains: Vec<Chain> = Vec::new();
        // A joint's root: follow parents (joints are a tree, so this ends). Chains list their
        // joints parents first (the rank check then blames the distal joints).
        for &i in &model.order {
            let mut r = i;
            while let Some(p) = joints[r].parent {
                r = p;
            }
            let c = match chains.iter().position(|c| c.name == joints[r].name) {
                Some(c) => c,
                None => {
                    chains.push(Chain { name: joints[r].name.clone(), joints: Vec::new(), markers: Vec::new() });
                    chains.len() - 1
                }
            };
            joint_chain[i] = c;
            chains[c].joints.push(i);
        }
        let mut joint_local = vec![0; nq];
        for c in &chains {
            for (l, &j) in c.joints.iter().enumerate() {
                joint_local[j] = l;
            }
        }
        let markers = model.markers();
        let mut anc_range = Vec::with_capacity(markers.len());
        let mut anc = Vec::new();
        let mut marker_chain = Vec::with_capacity(markers.len());
        for (k, m) in markers.iter().enumerate() {
            let s = anc.len();
            let mut j = m.joint;
            while let Some(i) = j {
                anc.push(i);
                j = joints[i].parent;
            }
            anc_range.push((s, anc.len()));
            let c = m.joint.map(|i| joint_chain[i]);
            if let Some(c) = c {
                chains[c].markers.push(k);
            }
            marker_chain.push(c);
        }
        let work = chains
            .iter()
            .map(|c| {
                let n = c.joints.len();
                ChainWork {
                    n,
                    h: vec![0.0; n * n],
                    a: vec![0.0; n * n],
                    g: vec![0.0; n],
                    dq: vec![0.0; n],
                    jcol: vec![V3::zeros(); n],
                    lambda: 1e-3,
                    cost: 0.0,
                    done: false,
                    status: ChainStatus::Solved,
                    warm: false,
                    best_cost: f64::INFINITY,
                    best_status: ChainStatus::Solved,
                    best_q: vec![0.0; n],
                    stepped: false,
                    unobservable: vec![false; n],
                }
            })
            .collect();
        let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; nq], vec![f64::INFINITY; nq]);
        if opts.respect_limits {
            for (i, j) in joints.iter().enumerate() {
                if j.limits.lower <= j.limits.upper {
                    lo[i] = j.limits.lower;
                    hi[i] = j.limits.upper;
                }
            }
        }
        let clampv = |v: f64, i: usize| v.clamp(lo[i], hi[i]);
        let zero: Vec<f64> = (0..nq).map(|i| clampv(0.0, i)).collect();
        let mid: Vec<f64> = (0..nq)
            .map(|i| if lo[i].is_finite() && hi[i].is_finite() { 0.5 * (lo[i] + hi[i]) } else { clampv(0.0, i) })
            .collect();
        let base_w: Vec<f64> = markers.iter().map(|m| m.weight).collect();
        IkSolver {
            model,
            opts,
            data: Data::new(model),
            chains,
            work,
            joint_chain,
            joint_local,
            anc_range,
            anc,
            marker_chain,
            w: base_w.clone(),
            base_w,
            targets: vec![V3::zeros(); markers.len()],
            residual: vec![f64::NAN; markers.len()],
            q: zero.clone(),
            q_trial: zero.clone(),
            q_warm: zero.clone(),
            lo,
            hi,
            starts: [zero, mid],
        }
    }

    pub fn model(&self) -> &'m Model {
        self.model
    }

    pub fn chains(&self) -> &[Chain] {
        &self.chains
    }

    pub fn options(&self) -> &IkOptions {
        &self.opts
    }

    /// Sets the weight of marker `marker` (≥ 0; 0 removes it from the fit).
    pub fn set_weight(&mut self, marker: usize, weight: f64) {
        if let Some(w) = self.base_w.get_mut(marker) {
            *w = weight.max(0.0);
        }
    }

    /// The current solution (rad, q order). Joints of a flagged chain keep the last solved pose
    /// here; check [`IkSolver::chain_status`].
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Status of each chain in the last frame.
    pub fn chain_status(&self) -> impl Iterator<Item = ChainStatus> + '_ {
        self.work.iter().map(|w| w.status)
    }

    /// Whether joint `joint` has an estimate in the last frame (false: its chain had too few
    /// markers, or no present marker determines it). The other joints of an unobservable chain
    /// are estimated (e.g. shoulder and elbow when both hand markers are missing).
    pub fn joint_estimated(&self, joint: usize) -> bool {
        let c = self.joint_chain[joint];
        !self.work[c].unobservable[self.joint_local[joint]]
    }

    /// Chain index of joint `joint`.
    pub fn chain_of_joint(&self, joint: usize) -> usize {
        self.joint_chain[joint]
    }

    /// Per-marker distance |p_model − p_measured| at the last solution (m); NaN for markers
    /// missing in the frame.
    pub fn residuals(&self) -> &[f64] {
        &self.residual
    }

    /// Sets the start of the next frame (rad, q order; clamped into the limits) and marks every
    /// chain as warm.
    pub fn set_q(&mut self, q: &[f64]) {
        for (i, v) in q.iter().enumerate().take(self.q.len()) {
            self.q[i] = v.clamp(self.lo[i], self.hi[i]);
        }
        for w in &mut self.work {
            w.warm = true;
        }
    }

    /// Forgets the previous frame: the next frame is a cold start.
    pub fn reset(&mut self) {
        for w in &mut self.work {
            w.warm = false;
        }
    }

    /// Solves one frame. `targets[k]` is the measured position of model marker k (m, the model's
    /// world frame); NaN coordinates = missing.
    pub fn solve_frame(&mut self, targets: &[[f64; 3]]) -> Result<FrameSummary, DynamicsError> {
        let nm = self.model.markers().len();
        if targets.len() != nm {
            return Err(DynamicsError::Length { what: "marker targets", expected: nm, got: targets.len() });
        }
        for (k, t) in targets.iter().enumerate() {
            let ok = t.iter().all(|v| v.is_finite());
            self.targets[k] = V3::new(t[0], t[1], t[2]);
            self.w[k] = if ok { self.base_w[k] } else { 0.0 };
        }
        // Markers per chain; flag chains with too few.
        let mut any_cold = false;
        for (c, ch) in self.chains.iter().enumerate() {
            let present = ch.markers.iter().filter(|&&k| self.w[k] > 0.0).count();
            let w = &mut self.work[c];
            if present < self.opts.min_markers_per_chain.max(1) {
                w.status = ChainStatus::TooFewMarkers;
                w.done = true;
            } else {
                w.status = ChainStatus::Solved;
                w.done = false;
                any_cold |= !w.warm;
            }
        }
        let mut iterations = 0;
        let mut fk_evals = 0;
        if any_cold {
            // Cold chains try both starting postures; warm chains run from their pose each time
            // (deterministic, so they reach the same result).
            self.q_warm.copy_from_slice(&self.q);
            for w in &mut self.work {
                w.best_cost = f64::INFINITY;
            }
            for s in 0..self.starts.len() {
                for (c, ch) in self.chains.iter().enumerate() {
                    let w = &mut self.work[c];
                    if w.status == ChainStatus::TooFewMarkers {
                        continue;
                    }
                    w.done = false;
                    for &j in &ch.joints {
                        self.q[j] = if w.warm { self.q_warm[j] } else { self.starts[s][j] };
                    }
                }
                let (it, ev) = self.lm(self.opts.first_frame_iterations)?;
                iterations += it;
                fk_evals += ev;
                for (c, ch) in self.chains.iter().enumerate() {
                    let w = &mut self.work[c];
                    if w.status != ChainStatus::TooFewMarkers && w.cost < w.best_cost {
                        w.best_cost = w.cost;
                        w.best_status = w.status;
                        for (l, &j) in ch.joints.iter().enumerate() {
                            w.best_q[l] = self.q[j];
                        }
                    }
                }
            }
            for (c, ch) in self.chains.iter().enumerate() {
                let w = &self.work[c];
                if w.status != ChainStatus::TooFewMarkers {
                    for (l, &j) in ch.joints.iter().enumerate() {
                        self.q[j] = w.best_q[l];
                    }
                }
            }
            // Final evaluation at the chosen pose (also refreshes H for the rank check).
            let (it, ev) = self.lm(0)?;
            iterations += it;
            fk_evals += ev;
            for w in &mut self.work {
                if w.status != ChainStatus::TooFewMarkers {
                    w.status = w.best_status;
                }
            }
        } else {
            let (it, ev) = self.lm(self.opts.max_iterations)?;
            iterations += it;
            fk_evals += ev;
        }
        // Rank check on H at the solution, residuals, warm flags.
        for c in 0..self.chains.len() {
            let w = &mut self.work[c];
            w.unobservable.iter_mut().for_each(|u| *u = w.status == ChainStatus::TooFewMarkers);
            if w.status == ChainStatus::TooFewMarkers {
                continue;
            }
            if !observable(&w.h, &mut w.a, w.n, &mut w.unobservable) {
                w.status = ChainStatus::Unobservable;
            }
            w.warm = true;
        }
        for w in &mut self.work {
            if w.status == ChainStatus::TooFewMarkers {
                w.warm = false;
            }
        }
        let (mut sum, mut used) = (0.0, 0usize);
        for k in 0..nm {
            let present = self.targets[k].iter().all(|v| v.is_finite());
            let flagged = self.marker_chain[k].is_some_and(|c| self.work[c].status == ChainStatus::TooFewMarkers);
            if !present || flagged {
                self.residual[k] = f64::NAN;
                continue;
            }
            let d = (self.data.marker_world[k] - self.targets[k]).norm();
            self.residual[k] = d;
            if self.w[k] > 0.0 {
                sum += d * d;
                used += 1;
            }
        }
        Ok(FrameSummary {
            iterations,
            fk_evals,
            rms_m: if used > 0 { (sum / used as f64).sqrt() } else { f64::NAN },
            markers_used: used,
        })
    }

    /// Marker positions for q into data.marker_world.
    fn fk(&mut self, use_trial: bool) -> Result<(), DynamicsError> {
        let q = if use_trial { &self.q_trial } else { &self.q };
        dynamics::kinematics::forward_kinematics(self.model, &mut self.data, q)?;
        dynamics::kinematics::update_marker_positions(self.model, &mut self.data)
    }

    /// Weighted cost of chain c at the current data.
    fn chain_cost(&self, c: usize) -> f64 {
        self.chains[c]
            .markers
            .iter()
            .filter(|&&k| self.w[k] > 0.0)
            .map(|&k| self.w[k] * (self.data.marker_world[k] - self.targets[k]).norm_squared())
            .sum()
    }

    /// H = JᵀWJ and g = JᵀWr of chain c at the current data.
    fn normal_equations(&mut self, c: usize) {
        let w = &mut self.work[c];
        let n = w.n;
        w.h.iter_mut().for_each(|v| *v = 0.0);
        w.g.iter_mut().for_each(|v| *v = 0.0);
        for &k in &self.chains[c].markers {
            let wk = self.w[k];
            if wk <= 0.0 {
                continue;
            }
            let p = self.data.marker_world[k];
            let r = p - self.targets[k];
            let (s, e) = self.anc_range[k];
            let anc = &self.anc[s..e];
            for &j in anc {
                let l = self.joint_local[j];
                w.jcol[l] = self.data.axis_world[j].cross(&(p - self.data.o_mi[j].translation));
            }
            for &ja in anc {
                let la = self.joint_local[ja];
                let ca = w.jcol[la];
                w.g[la] += wk * ca.dot(&r);
                for &jb in anc {
                    let lb = self.joint_local[jb];
                    if lb <= la {
                        w.h[la * n + lb] += wk * ca.dot(&w.jcol[lb]);
                    }
                }
            }
        }
        for a in 0..n {
            for b in 0..a {
                w.h[b * n + a] = w.h[a * n + b];
            }
        }
    }

    /// LM iterations on all chains not done; returns (iterations, FK evaluations). With
    /// `max_it == 0` it only evaluates cost and H at the current q.
    fn lm(&mut self, max_it: usize) -> Result<(usize, usize), DynamicsError> {
        let nc = self.chains.len();
        self.fk(false)?;
        let mut evals = 1;
        for c in 0..nc {
            if self.work[c].status == ChainStatus::TooFewMarkers {
                continue;
            }
            self.work[c].cost = self.chain_cost(c);
            self.work[c].lambda = 1e-3;
            self.normal_equations(c);
        }
        let mut it = 0;
        while it < max_it {
            if self.work.iter().all(|w| w.done) {
                break;
            }
            it += 1;
            self.q_trial.copy_from_slice(&self.q);
            for c in 0..nc {
                self.work[c].stepped = !self.work[c].done;
                if self.work[c].stepped {
                    self.step(c);
                }
            }
            self.fk(true)?;
            evals += 1;
            let mut rejected = false;
            for c in 0..nc {
                if !self.work[c].stepped {
                    continue;
                }
                let cost = self.chain_cost(c);
                let (old, joints) = (self.work[c].cost, &self.chains[c].joints);
                if cost < old {
                    let mut max_step: f64 = 0.0;
                    for &j in joints {
                        max_step = max_step.max((self.q_trial[j] - self.q[j]).abs());
                        self.q[j] = self.q_trial[j];
                    }
                    let w = &mut self.work[c];
                    w.cost = cost;
                    w.lambda = (w.lambda * 0.3).max(1e-7);
                    if max_step < self.opts.tolerance_rad || old - cost < 1e-12 * (1.0 + cost) {
                        w.done = true;
                    }
                } else {
                    let w = &mut self.work[c];
                    w.lambda *= 10.0;
                    if w.lambda > 1e10 {
                        w.done = true;
                    }
                    rejected = true;
                }
            }
            if rejected {
                // Data holds the trial pose; rejected chains need it at their kept q.
                self.fk(false)?;
                evals += 1;
            }
            for c in 0..nc {
                if self.work[c].stepped {
                    self.normal_equations(c);
                }
            }
        }
        if max_it > 0 {
            for w in &mut self.work {
                if !w.done && w.status != ChainStatus::TooFewMarkers {
                    w.status = ChainStatus::MaxIterations;
                }
            }
        }
        Ok((it, evals))
    }

    /// One damped step of chain c into q_trial (the active set holds joints pushed onto a bound).
    fn step(&mut self, c: usize) {
        let joints = &self.chains[c].joints;
        let w = &mut self.work[c];
        let n = w.n;
        w.a.copy_from_slice(&w.h);
        for (l, &j) in joints.iter().enumerate() {
            let d = w.h[l * n + l];
            w.a[l * n + l] += w.lambda * d + 1e-9;
            w.dq[l] = -w.g[l];
            let at_lo = self.q[j] <= self.lo[j] && w.g[l] > 0.0;
            let at_hi = self.q[j] >= self.hi[j] && w.g[l] < 0.0;
            if at_lo || at_hi {
                for m in 0..n {
                    w.a[l * n + m] = 0.0;
                    w.a[m * n + l] = 0.0;
                }
                w.a[l * n + l] = 1.0;
                w.dq[l] = 0.0;
            }
        }
        if !cholesky_solve(&mut w.a, &mut w.dq, n) {
            w.dq.iter_mut().for_each(|v| *v = 0.0);
        }
        for (l, &j) in joints.iter().enumerate() {
            self.q_trial[j] = (self.q[j] + w.dq[l]).clamp(self.lo[j], self.hi[j]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::markers::MarkerSpec;
    use crate::model::urdf::load_str;

    /// A planar two-link arm in the XY plane (joints about Z, links of 0.3 m and 0.25 m along X)
    /// with two markers per link. At q the elbow is at l1 (cos q1, sin q1) and the tip at the elbow
    /// + l2 (cos(q1+q2), sin(q1+q2)): the targets below are built from that formula, not from FK.
    const PLANAR: &str = r#"<robot name="planar"><link name="world"/>
      <joint name="j1" type="revolute"><parent link="world"/><child link="l1"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <link name="l1"/>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="2.5" effort="1" velocity="1"/></joint>
      <link name="l2"/></robot>"#;

    fn planar() -> Model {
        let mut m = load_str(PLANAR, "planar.urdf").unwrap();
        m.set_markers(&[
            MarkerSpec::new("a", "l1", [0.15, 0.0, 0.0]),
            MarkerSpec::new("b", "l1", [0.3, 0.0, 0.02]),
            MarkerSpec::new("c", "l2", [0.1, 0.0, 0.0]),
            MarkerSpec::new("d", "l2", [0.25, 0.0, 0.0]),
            MarkerSpec::new("e", "l2", [0.25, 0.0, 0.03]),
        ])
        .unwrap();
        m
    }

    fn targets(q1: f64, q2: f64) -> Vec<[f64; 3]> {
        let at =
            |r1: f64, r2: f64, z: f64| [r1 * q1.cos() + r2 * (q1 + q2).cos(), r1 * q1.sin() + r2 * (q1 + q2).sin(), z];
        vec![at(0.15, 0.0, 0.0), at(0.3, 0.0, 0.02), at(0.3, 0.1, 0.0), at(0.3, 0.25, 0.0), at(0.3, 0.25, 0.03)]
    }

    fn opts(min_markers: usize) -> IkOptions {
        IkOptions { min_markers_per_chain: min_markers, ..IkOptions::default() }
    }

    #[test]
    fn recovers_planar_angles_from_a_cold_start_and_tracks_warm() {
        let m = planar();
        let mut s = IkSolver::new(&m, opts(2));
        // A cold first frame, two warm frames close to it, then cold starts at far poses.
        for (i, &(q1, q2)) in [(0.7, 1.1), (0.72, 1.05), (0.8, 0.95), (-1.2, 0.3), (1.9, 2.4)].iter().enumerate() {
            if i >= 3 {
                s.reset();
            }
            let r = s.solve_frame(&targets(q1, q2)).unwrap();
            assert!((s.q()[0] - q1).abs() < 1e-9 && (s.q()[1] - q2).abs() < 1e-9, "frame {i}: {:?}", s.q());
            assert!(r.rms_m < 1e-9 && r.markers_used == 5);
            assert!(s.residuals().iter().all(|d| *d < 1e-9));
            assert_eq!(s.chain_status().next(), Some(ChainStatus::Solved));
        }
    }

    #[test]
    fn keeps_joint_limits() {
        // q2 = -0.4 is below j2's lower limit 0: the best pose within limits has q2 = 0.
        let m = planar();
        let mut s = IkSolver::new(&m, opts(2));
        s.solve_frame(&targets(0.5, -0.4)).unwrap();
        assert_eq!(s.q()[1], 0.0, "{:?}", s.q());
        // With the limits ignored the same targets are matched exactly.
        let mut s = IkSolver::new(&m, IkOptions { respect_limits: false, ..opts(2) });
        s.solve_frame(&targets(0.5, -0.4)).unwrap();
        assert!((s.q()[1] + 0.4).abs() < 1e-9 && (s.q()[0] - 0.5).abs() < 1e-9, "{:?}", s.q());
    }

    #[test]
    fn missing_markers_drop_out_and_too_few_are_flagged() {
        let m = planar();
        let mut s = IkSolver::new(&m, opts(2));
        let mut t = targets(0.3, 0.8);
        t[0] = [f64::NAN; 3];
        t[3] = [f64::NAN, 0.0, 0.0];
        let r = s.solve_frame(&t).unwrap();
        assert_eq!(r.markers_used, 3);
        assert!((s.q()[0] - 0.3).abs() < 1e-9 && (s.q()[1] - 0.8).abs() < 1e-9);
        assert!(s.residuals()[0].is_nan() && s.residuals()[3].is_nan());
        // One marker left: fewer than the minimum of 2, flagged, no estimate.
        let mut t = vec![[f64::NAN; 3]; 5];
        t[4] = targets(0.3, 0.8)[4];
        s.solve_frame(&t).unwrap();
        assert_eq!(s.chain_status().next(), Some(ChainStatus::TooFewMarkers));
        assert!(!s.joint_estimated(0) && !s.joint_estimated(1));
    }

    #[test]
    fn a_joint_no_marker_moves_is_unobservable_but_the_others_are_estimated() {
        // Only the markers of link 1: j1 is determined, j2 is not.
        let m = planar();
        let mut s = IkSolver::new(&m, opts(2));
        let mut t = targets(0.4, 1.0);
        for p in &mut t[2..5] {
            *p = [f64::NAN; 3];
        }
        s.solve_frame(&t).unwrap();
        assert_eq!(s.chain_status().next(), Some(ChainStatus::Unobservable));
        assert!(s.joint_estimated(0) && !s.joint_estimated(1));
        assert!((s.q()[0] - 0.4).abs() < 1e-9);
    }

    #[test]
    fn cholesky_solves_a_known_system() {
        // [[4, 2], [2, 3]] x = [2, 1] -> x = [0.5, 0].
        let mut a = [4.0, 2.0, 2.0, 3.0];
        let mut b = [2.0, 1.0];
        assert!(cholesky_solve(&mut a, &mut b, 2));
        assert!((b[0] - 0.5).abs() < 1e-15 && b[1].abs() < 1e-15);
        let mut a = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut a, &mut [0.0, 0.0], 2));
    }
}
