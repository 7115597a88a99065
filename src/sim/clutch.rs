//! The one-way clutches and the anti-rollback ratchet of the lever drive, as a velocity-level
//! linear complementarity problem (LCP) solved exactly by active-set enumeration.
//!
//! # Unknowns and constraints
//!
//! Three rotational degrees of freedom take part: the right and left lever angles θ_L0, θ_L1
//! (inertias I_0, I_1 about their pivots, kg·m²) and the wheel angle θ_W (equivalent inertia
//! M_W, kg·m²). Given their *free* rates after a time step without constraint forces (rad/s),
//! the solver finds the impulses (N·m·s) that enforce, after the step,
//!
//! * clutch i (i = 0 right, 1 left), gear ratio G > 0: w_i = ω_W − G ω_Li ≥ 0 (a lever never
//!   turns the wheel's gear faster than the wheel), with a clutch impulse λ_i ≥ 0 and
//!   λ_i w_i = 0: the clutch is *engaged* (w_i = 0, lever and wheel locked, G ω_Li = ω_W) or
//!   *free* (λ_i = 0). The impulse acts on the lever as −G λ_i and on the wheel as +λ_i (the
//!   constraint row is [−G, 0, 1]), so the clutch does no work when engaged: the torque at the
//!   lever, τ_i = G λ_i / dt ≥ 0, drives the wheel with τ_i / G (power τ_i ω_L = (τ_i / G) ω_W);
//! * the ratchet: w_2 = ω_W ≥ 0 with a reaction impulse ρ ≥ 0 on the wheel, ρ w_2 = 0 (the
//!   wheel never rolls backwards; ρ holds it when it is at rest).
//!
//! With M = diag(I_0, I_1, M_W) and the Jacobian J (rows [−G,0,1], [0,−G,1], [0,0,1]) the post-step
//! gaps are w = A x + b, A = J M⁻¹ Jᵀ (symmetric positive definite: J has full rank),
//! b = J v_free, x = (λ_0, λ_1, ρ). An LCP with a positive definite A has exactly one solution;
//! it is found by trying the 2³ = 8 active sets (solve A_SS x_S = −b_S, check x_S ≥ 0 and
//! w_rest ≥ 0) and keeping the one with the smallest violation, so the invariants hold to
//! rounding (no iteration tolerance). A disabled clutch drops its row (x_i = 0).

/// Inertias, gear ratio and which rows take part (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchSystem {
    /// Lever inertias about their pivots (right, left), kg·m², > 0.
    pub lever_inertia: [f64; 2],
    /// Wheel equivalent inertia, kg·m², > 0.
    pub wheel_inertia: f64,
    /// Gear ratio G: an engaged clutch keeps G θ̇_L = θ̇_W.
    pub gear_ratio: f64,
    /// false: the clutches never engage (the levers swing free); the ratchet stays.
    pub clutch_enabled: bool,
}

/// The constrained rates and impulses of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchSolution {
    /// Lever rates after the impulses, rad/s.
    pub lever_rate: [f64; 2],
    /// Wheel rate after the impulses, rad/s (≥ 0).
    pub wheel_rate: f64,
    /// Clutch impulses λ_i ≥ 0 (N·m·s, at the wheel side; the lever receives −G λ_i).
    pub clutch_impulse: [f64; 2],
    /// Ratchet impulse ρ ≥ 0 (N·m·s, on the wheel).
    pub ratchet_impulse: f64,
    /// Clutch i is in the active set (engaged: G ω_Li = ω_W).
    pub engaged: [bool; 2],
    /// The ratchet holds the wheel (ω_W = 0).
    pub ratchet: bool,
}

impl ClutchSystem {
    /// The 3×3 Delassus matrix A = J M⁻¹ Jᵀ (rad/s per N·m·s).
    pub fn delassus(&self) -> [[f64; 3]; 3] {
        let g = self.gear_ratio;
        let iw = 1.0 / self.wheel_inertia;
        let a0 = g * g / self.lever_inertia[0] + iw;
        let a1 = g * g / self.lever_inertia[1] + iw;
        [[a0, iw, iw], [iw, a1, iw], [iw, iw, iw]]
    }

    /// Solves the LCP for the free rates (rad/s) of the levers and the wheel. Allocation-free.
    pub fn solve(&self, lever_free: [f64; 2], wheel_free: f64) -> ClutchSolution {
        let g = self.gear_ratio;
        let a = self.delassus();
        let b = [wheel_free - g * lever_free[0], wheel_free - g * lever_free[1], wheel_free];
        let allowed = [self.clutch_enabled, self.clutch_enabled, true];
        let (x, active) = solve_lcp3(&a, &b, allowed);
        self.solution(lever_free, wheel_free, x, active)
    }

    /// The rates and impulses of the LCP's solution x with active set `active`.
    fn solution(&self, lever_free: [f64; 2], wheel_free: f64, x: [f64; 3], active: [bool; 3]) -> ClutchSolution {
        let g = self.gear_ratio;
        let iw = 1.0 / self.wheel_inertia;
        ClutchSolution {
            lever_rate: [
                lever_free[0] - g * x[0] / self.lever_inertia[0],
                lever_free[1] - g * x[1] / self.lever_inertia[1],
            ],
            wheel_rate: wheel_free + (x[0] + x[1] + x[2]) * iw,
            clutch_impulse: [x[0], x[1]],
            ratchet_impulse: x[2],
            engaged: [active[0], active[1]],
            ratchet: active[2],
        }
    }
}

/// [`ClutchSystem::solve`] with the part that depends only on the system prepared once: A and,
/// for every allowed active set, the pivoting and elimination of A_SS (partial pivoting looks at
/// A's entries only). Each solve then replays, on the right-hand side b alone, exactly the
/// operations [`solve_lcp3`] performs on it, so the solution is the same bit for bit (test) at a
/// fraction of the cost; the simulation's lane batches use it ([`super::batch`]).
#[derive(Debug, Clone)]
pub struct PreparedClutch {
    system: ClutchSystem,
    a: [[f64; 3]; 3],
    /// Per active-set mask (0..8, bit i = row i active): its elimination, None when the set is
    /// not allowed or A_SS is singular.
    sets: [Option<Elimination>; 8],
}

/// Gaussian elimination with partial pivoting of one A_SS, as [`solve_subset`] performs it.
#[derive(Debug, Clone, Copy)]
struct Elimination {
    active: [bool; 3],
    n: usize,
    idx: [usize; 3],
    /// Row swapped into place at each column.
    pivot: [usize; 3],
    /// Multiplier of row `row` at column `col`: f[col][row].
    f: [[f64; 3]; 3],
    /// The upper-triangular factor.
    u: [[f64; 3]; 3],
}

impl PreparedClutch {
    pub fn new(system: ClutchSystem) -> Self {
        let a = system.delassus();
        let allowed = [system.clutch_enabled, system.clutch_enabled, true];
        let sets = std::array::from_fn(|mask| {
            let active = [mask & 1 != 0, mask & 2 != 0, mask & 4 != 0];
            if (0..3).any(|i| active[i] && !allowed[i]) { None } else { Elimination::of(&a, active) }
        });
        PreparedClutch { system, a, sets }
    }

    /// The same as [`ClutchSystem::solve`] for the prepared system.
    pub fn solve(&self, lever_free: [f64; 2], wheel_free: f64) -> ClutchSolution {
        let g = self.system.gear_ratio;
        let a = &self.a;
        let b = [wheel_free - g * lever_free[0], wheel_free - g * lever_free[1], wheel_free];
        let allowed = [self.system.clutch_enabled, self.system.clutch_enabled, true];
        // solve_lcp3's loop over the active sets, each solved by replaying its elimination
        let mut best = ([0.0; 3], [false; 3]);
        let mut best_violation = f64::INFINITY;
        for e in self.sets.iter().flatten() {
            let Some(x) = e.solve(&b) else { continue };
            let mut violation: f64 = 0.0;
            for i in 0..3 {
                if e.active[i] {
                    violation = violation.max(-x[i]);
                } else if allowed[i] {
                    let w: f64 = (0..3).map(|j| a[i][j] * x[j]).sum::<f64>() + b[i];
                    violation = violation.max(-w);
                }
            }
            if violation < best_violation {
                best_violation = violation;
                best = (x, e.active);
            }
        }
        for v in best.0.iter_mut() {
            *v = v.max(0.0);
        }
        self.system.solution(lever_free, wheel_free, best.0, best.1)
    }
}

impl Elimination {
    /// [`solve_subset`]'s elimination of A_SS, recorded; None when it would return None for
    /// every b (a singular or non-finite pivot).
    fn of(a: &[[f64; 3]; 3], active: [bool; 3]) -> Option<Elimination> {
        let mut idx = [0usize; 3];
        let mut n = 0;
        for (i, &on) in active.iter().enumerate() {
            if on {
                idx[n] = i;
                n += 1;
            }
        }
        let mut m = [[0.0f64; 3]; 3];
        for r in 0..n {
            for c in 0..n {
                m[r][c] = a[idx[r]][idx[c]];
            }
        }
        let (mut pivot, mut f) = ([0usize; 3], [[0.0f64; 3]; 3]);
        for col in 0..n {
            let piv = (col..n).max_by(|&p, &q| m[p][col].abs().total_cmp(&m[q][col].abs()))?;
            let pv = m[piv][col].abs();
            if pv.is_nan() || pv <= 1e-300 {
                return None;
            }
            m.swap(col, piv);
            pivot[col] = piv;
            let pivot_row = m[col];
            for (row, r) in m.iter_mut().enumerate().take(n).skip(col + 1) {
                let fr = r[col] / pivot_row[col];
                f[col][row] = fr;
                for (x, p) in r.iter_mut().zip(pivot_row.iter()).skip(col) {
                    *x -= fr * p;
                }
            }
        }
        Some(Elimination { active, n, idx, pivot, f, u: m })
    }

    /// [`solve_subset`] for right-hand side `b`: its operations on the b column only.
    fn solve(&self, b: &[f64; 3]) -> Option<[f64; 3]> {
        let n = self.n;
        let mut r3 = [0.0f64; 3];
        for r in 0..n {
            r3[r] = -b[self.idx[r]];
        }
        for col in 0..n {
            r3.swap(col, self.pivot[col]);
            let p = r3[col];
            for (r, f) in r3.iter_mut().zip(&self.f[col]).take(n).skip(col + 1) {
                *r -= *f * p;
            }
        }
        let mut xs = [0.0f64; 3];
        for r in (0..n).rev() {
            let s: f64 = (r + 1..n).map(|c| self.u[r][c] * xs[c]).sum();
            xs[r] = (r3[r] - s) / self.u[r][r];
        }
        let mut x = [0.0; 3];
        for k in 0..n {
            x[self.idx[k]] = xs[k];
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

/// Solves w = A x + b ≥ 0, x ≥ 0, xᵀw = 0 for a 3×3 positive definite A by enumerating the
/// active sets (rows with `allowed[i]` false keep x_i = 0 and are not required to satisfy
/// w_i ≥ 0). Returns x (negative rounding residue clamped to 0) and the active set. Among the
/// sets, the one with the smallest violation max(−x_S, −w_rest) wins (for a positive definite A
/// the exact solution has none).
pub fn solve_lcp3(a: &[[f64; 3]; 3], b: &[f64; 3], allowed: [bool; 3]) -> ([f64; 3], [bool; 3]) {
    let mut best = ([0.0; 3], [false; 3]);
    let mut best_violation = f64::INFINITY;
    for mask in 0u8..8 {
        let active = [mask & 1 != 0, mask & 2 != 0, mask & 4 != 0];
        if (0..3).any(|i| active[i] && !allowed[i]) {
            continue;
        }
        let Some(x) = solve_subset(a, b, active) else { continue };
        let mut violation: f64 = 0.0;
        for i in 0..3 {
            if active[i] {
                violation = violation.max(-x[i]);
            } else if allowed[i] {
                let w: f64 = (0..3).map(|j| a[i][j] * x[j]).sum::<f64>() + b[i];
                violation = violation.max(-w);
            }
        }
        if violation < best_violation {
            best_violation = violation;
            best = (x, active);
        }
    }
    for v in best.0.iter_mut() {
        *v = v.max(0.0);
    }
    best
}

/// x with x_S solving A_SS x_S = −b_S and 0 elsewhere; None when A_SS is singular or the
/// numbers are not finite.
fn solve_subset(a: &[[f64; 3]; 3], b: &[f64; 3], active: [bool; 3]) -> Option<[f64; 3]> {
    let mut idx = [0usize; 3];
    let mut n = 0;
    for (i, &on) in active.iter().enumerate() {
        if on {
            idx[n] = i;
            n += 1;
        }
    }
    // Gaussian elimination with partial pivoting on the n×n subsystem
    let mut m = [[0.0f64; 4]; 3];
    for r in 0..n {
        for c in 0..n {
            m[r][c] = a[idx[r]][idx[c]];
        }
        m[r][3] = -b[idx[r]];
    }
    for col in 0..n {
        let piv = (col..n).max_by(|&p, &q| m[p][col].abs().total_cmp(&m[q][col].abs()))?;
        let pivot = m[piv][col].abs();
        if pivot.is_nan() || pivot <= 1e-300 {
            return None;
        }
        m.swap(col, piv);
        let pivot_row = m[col];
        for row in m.iter_mut().take(n).skip(col + 1) {
            let f = row[col] / pivot_row[col];
            for (x, p) in row.iter_mut().zip(pivot_row.iter()).skip(col) {
                *x -= f * p;
            }
        }
    }
    let mut xs = [0.0f64; 3];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|c| m[r][c] * xs[c]).sum();
        xs[r] = (m[r][3] - s) / m[r][r];
    }
    let mut x = [0.0; 3];
    for k in 0..n {
        x[idx[k]] = xs[k];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn sys(g: f64) -> ClutchSystem {
        ClutchSystem { lever_inertia: [0.05, 0.07], wheel_inertia: 6.8, gear_ratio: g, clutch_enabled: true }
    }

    #[test]
    fn one_lever_locks_by_conservation_of_geared_momentum() {
        // right lever faster than the wheel: a perfectly inelastic geared collision. The impulse
        // is −Gλ on the lever and +λ on the wheel, so p = I_L ω_L + G M ω_W is conserved; after
        // it ω_W' = G ω_L', hence ω_L' = (I_L ω_L + G M ω_W) / (I_L + G² M).
        let s = sys(1.5);
        let (il, m, g) = (0.05, 6.8, 1.5);
        let (wl, ww) = (3.0, 1.0);
        let sol = s.solve([wl, -2.0], ww);
        let wl_after = (il * wl + g * m * ww) / (il + g * g * m);
        let ww_after = g * wl_after;
        assert!((sol.wheel_rate - ww_after).abs() < 1e-12, "{sol:?} {ww_after}");
        assert!((sol.lever_rate[0] - wl_after).abs() < 1e-12);
        assert_eq!(sol.engaged, [true, false]);
        assert!(!sol.ratchet);
        assert_eq!(sol.lever_rate[1], -2.0); // free lever untouched
        assert!(sol.clutch_impulse[0] > 0.0 && sol.clutch_impulse[1] == 0.0 && sol.ratchet_impulse == 0.0);
    }

    #[test]
    fn ratchet_stops_backward_wheel_and_free_levers_pass() {
        let s = sys(1.0);
        let sol = s.solve([-1.0, -0.5], -0.2);
        assert_eq!(sol.wheel_rate, 0.0);
        assert!((sol.ratchet_impulse - 0.2 * 6.8).abs() < 1e-12);
        assert_eq!(sol.lever_rate, [-1.0, -0.5]);
        assert_eq!(sol.engaged, [false, false]);
        assert!(sol.ratchet);
        // disabled clutch: a fast lever passes too
        let s = ClutchSystem { clutch_enabled: false, ..sys(1.0) };
        let sol = s.solve([5.0, 0.0], 1.0);
        assert_eq!((sol.lever_rate, sol.wheel_rate, sol.engaged), ([5.0, 0.0], 1.0, [false, false]));
    }

    #[test]
    fn random_problems_satisfy_complementarity() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let s = ClutchSystem {
                lever_inertia: [rng.random_range(0.01..1.0), rng.random_range(0.01..1.0)],
                wheel_inertia: rng.random_range(0.5..20.0),
                gear_ratio: rng.random_range(0.3..4.0),
                clutch_enabled: true,
            };
            let lf = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];
            let wf = rng.random_range(-3.0..3.0);
            let sol = s.solve(lf, wf);
            let g = s.gear_ratio;
            let w = [sol.wheel_rate - g * sol.lever_rate[0], sol.wheel_rate - g * sol.lever_rate[1], sol.wheel_rate];
            let x = [sol.clutch_impulse[0], sol.clutch_impulse[1], sol.ratchet_impulse];
            for i in 0..3 {
                assert!(w[i] >= -1e-12 && x[i] >= 0.0, "{s:?} {lf:?} {wf} {sol:?}");
                assert!((w[i] * x[i]).abs() < 1e-10, "{s:?} {lf:?} {wf} {sol:?}");
            }
            // the impulses are the ones the rates say (momentum bookkeeping)
            let il = s.lever_inertia;
            assert!((il[0] * (lf[0] - sol.lever_rate[0]) - g * x[0]).abs() < 1e-12);
            assert!((s.wheel_inertia * (sol.wheel_rate - wf) - (x[0] + x[1] + x[2])).abs() < 1e-9);
        }
    }
    /// The prepared solver gives [`ClutchSystem::solve`]'s solution bit for bit: random free
    /// rates (every active set occurs), gear ratios and a disabled clutch.
    #[test]
    fn prepared_solver_equals_the_enumeration_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut sets = std::collections::BTreeSet::new();
        for (g, enabled) in [(1.0, true), (2.5, true), (0.4, true), (1.0, false)] {
            let sys = ClutchSystem { clutch_enabled: enabled, ..sys(g) };
            let prep = PreparedClutch::new(sys);
            for _ in 0..20000 {
                let lf = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
                let wf = if rng.random_range(0.0..1.0) < 0.1 { 0.0 } else { rng.random_range(-2.0..3.0) };
                let (x, y) = (sys.solve(lf, wf), prep.solve(lf, wf));
                let b = |s: &ClutchSolution| {
                    [
                        s.lever_rate[0],
                        s.lever_rate[1],
                        s.wheel_rate,
                        s.clutch_impulse[0],
                        s.clutch_impulse[1],
                        s.ratchet_impulse,
                    ]
                    .map(f64::to_bits)
                };
                assert_eq!(b(&x), b(&y), "{lf:?} {wf}");
                assert_eq!((x.engaged, x.ratchet), (y.engaged, y.ratchet));
                sets.insert((x.engaged, x.ratchet));
            }
        }
        assert!(sets.len() >= 6, "{sets:?}");
    }
}
