//! The small dense Cholesky factorisation of the IK's per-chain normal equations: the solve of
//! the LM step ([`cholesky_solve`]) and the rank check that finds the joints no present marker
//! determines ([`observable`]).

/// In-place Cholesky factorisation of the n×n row-major `a` (lower triangle, L Lᵀ = a). A pivot²
/// that is not finite or not above `min_pivot` goes to `weak(j)`: true decouples joint j (unit
/// pivot, zero column below it) and goes on, false stops. Returns whether every pivot was strong.
fn cholesky_factor(a: &mut [f64], n: usize, min_pivot: f64, mut weak: impl FnMut(usize) -> bool) -> bool {
    let mut full = true;
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d.is_finite() && d > min_pivot) {
            full = false;
            if !weak(j) {
                return false;
            }
            a[j * n + j] = 1.0;
            for i in j + 1..n {
                a[i * n + j] = 0.0;
            }
            continue;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    full
}

/// In-place Cholesky factorisation of the SPD n×n row-major `a` and solve of a x = b (x into b).
/// False when a pivot is not positive.
pub fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    if !cholesky_factor(a, n, 0.0, |_| false) {
        return false;
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

/// Whether the normal matrix h (n×n) has full rank, marking in `unobservable` the joints that it
/// does not determine: a Cholesky factorisation of h + ε·max(diag)·I in chain order (parents
/// first) whose pivot² falls below 10⁻¹⁰ of the largest diagonal entry marks that joint (no present
/// marker moves it independently of the joints before it); the joint is then decoupled and the
/// factorisation goes on. `scratch` is n×n workspace.
pub(super) fn observable(h: &[f64], scratch: &mut [f64], n: usize, unobservable: &mut [bool]) -> bool {
    unobservable.iter_mut().for_each(|u| *u = false);
    let dmax = (0..n).map(|i| h[i * n + i]).fold(0.0, f64::max);
    if dmax.is_nan() || dmax <= 0.0 {
        unobservable.iter_mut().for_each(|u| *u = true);
        return false;
    }
    scratch.copy_from_slice(h);
    for i in 0..n {
        scratch[i * n + i] += 1e-14 * dmax;
    }
    cholesky_factor(scratch, n, 1e-10 * dmax, |j| {
        unobservable[j] = true;
        true
    })
}
