//! The number type of the rigid-body algorithms ([`Real`]): `f64`, or a batch of `f64` lanes
//! ([`F64x4`]) that carries several independent simulations of one model in lockstep (the
//! optimiser's individuals of one generation, structure of arrays). Every operation on a lane
//! batch is the IEEE operation of each lane (no fused multiply-add, no reordering), and the one
//! transcendental function the algorithms need, [`Real::joint_sin_cos`], is [`sin_cos`] applied
//! to each lane: so an algorithm written once over `T: Real` gives, in every lane, bit for bit
//! what it gives for `f64` on that lane's inputs.
//!
//! Also here: [`sin_cos`], the joint angles' sine and cosine (fdlibm's algorithm).

use nalgebra::{Matrix3, SimdRealField, Vector3};

/// A batch of 4 `f64` lanes (simba's plain-array SIMD type: element-wise operators the compiler
/// vectorises).
pub type F64x4 = simba::simd::AutoF64x4;

/// Lanes of [`F64x4`].
pub const LANES: usize = 4;

/// The scalar of the rigid-body algorithms: `f64` or [`F64x4`] (see the module docs).
pub trait Real: SimdRealField<Element = f64> + Copy {
    /// (sin x, cos x) of each lane by [`sin_cos`].
    fn joint_sin_cos(self) -> (Self, Self);

    /// A model constant in every lane.
    #[inline(always)]
    fn c(x: f64) -> Self {
        Self::splat(x)
    }
}

impl Real for f64 {
    #[inline(always)]
    fn joint_sin_cos(self) -> (f64, f64) {
        sin_cos(self)
    }
}

impl Real for F64x4 {
    #[inline(always)]
    fn joint_sin_cos(self) -> (F64x4, F64x4) {
        let (mut s, mut c) = ([0.0; LANES], [0.0; LANES]);
        for l in 0..LANES {
            (s[l], c[l]) = sin_cos(self.0[l]);
        }
        (simba::simd::AutoSimd(s), simba::simd::AutoSimd(c))
    }
}

/// A model vector in every lane.
#[inline(always)]
pub fn v3<T: Real>(v: &Vector3<f64>) -> Vector3<T> {
    Vector3::new(T::c(v.x), T::c(v.y), T::c(v.z))
}

/// A model matrix in every lane.
#[inline(always)]
pub fn m3<T: Real>(m: &Matrix3<f64>) -> Matrix3<T> {
    let c = |r: usize, k: usize| T::c(m[(r, k)]);
    Matrix3::new(c(0, 0), c(0, 1), c(0, 2), c(1, 0), c(1, 1), c(1, 2), c(2, 0), c(2, 1), c(2, 2))
}

/// Lane `l` of a lane vector.
#[inline(always)]
pub fn lane_v3(v: &Vector3<F64x4>, l: usize) -> Vector3<f64> {
    Vector3::new(v.x.0[l], v.y.0[l], v.z.0[l])
}

/// Lane `l` of a lane matrix.
#[inline(always)]
pub fn lane_m3(m: &Matrix3<F64x4>, l: usize) -> Matrix3<f64> {
    m.map(|x| x.0[l])
}

// ---------------------------------------------------------------------------------------------
// sin and cos
//
// The joint angles need sin and cos once per joint and call; glibc's sincos costs about as much
// as the rest of a joint's forward kinematics. This is fdlibm's (FreeBSD msun) algorithm: the
// medium-range Cody–Waite reduction by π/2 (three-part π/2, exact for |x| < 2^20·π/2) and the
// __kernel_sin / __kernel_cos minimax polynomials on [−π/4, π/4], each within 1 ulp. Larger or
// non-finite arguments use the standard library.

const INVPIO2: f64 = f64::from_bits(0x3FE45F306DC9C883);
const PIO2_1: f64 = f64::from_bits(0x3FF921FB54400000);
const PIO2_1T: f64 = f64::from_bits(0x3DD0B4611A626331);
const PIO2_2: f64 = f64::from_bits(0x3DD0B4611A600000);
const PIO2_2T: f64 = f64::from_bits(0x3BA3198A2E037073);
const PIO2_3: f64 = f64::from_bits(0x3BA3198A2E000000);
const PIO2_3T: f64 = f64::from_bits(0x397B839A252049C1);
const S1: f64 = f64::from_bits(0xBFC5555555555549);
const S2: f64 = f64::from_bits(0x3F8111111110F8A6);
const S3: f64 = f64::from_bits(0xBF2A01A019C161D5);
const S4: f64 = f64::from_bits(0x3EC71DE357B1FE7D);
const S5: f64 = f64::from_bits(0xBE5AE5E68A2B9CEB);
const S6: f64 = f64::from_bits(0x3DE5D93A5ACFD57C);
const C1: f64 = f64::from_bits(0x3FA555555555554C);
const C2: f64 = f64::from_bits(0xBF56C16C16C15177);
const C3: f64 = f64::from_bits(0x3EFA01A019CB1590);
const C4: f64 = f64::from_bits(0xBE927E4F809C52AD);
const C5: f64 = f64::from_bits(0x3E21EE9EBDB4B1C4);
const C6: f64 = f64::from_bits(0xBDA8FAE9BE8838D4);

/// sin(x + y) for |x| ≤ π/4, y a tail below ulp(x) (fdlibm __kernel_sin).
#[inline(always)]
fn k_sin(x: f64, y: f64, tail: bool) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    if tail { x - ((z * (0.5 * y - v * r) - y) - v * S1) } else { x + v * (S1 + z * r) }
}

/// cos(x + y) for |x| ≤ π/4 (fdlibm __kernel_cos).
#[inline(always)]
fn k_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// x = n·π/2 + (y0 + y1), |y0 + y1| ≤ π/4 (fdlibm __ieee754_rem_pio2, medium case), for
/// π/4 < |x| < 2^20·π/2.
#[inline(always)]
fn rem_pio2(x: f64) -> (i64, f64, f64) {
    const TOINT: f64 = 6755399441055744.0; // 1.5·2^52: adding and subtracting rounds to an integer
    let fnum = (x * INVPIO2 + TOINT) - TOINT;
    let n = fnum as i64;
    let mut r = x - fnum * PIO2_1;
    let mut w = fnum * PIO2_1T;
    let ex = |v: f64| ((v.to_bits() >> 52) & 0x7ff) as i64;
    let j = ex(x);
    let mut y0 = r - w;
    if j - ex(y0) > 16 {
        let t = r;
        w = fnum * PIO2_2;
        r = t - w;
        w = fnum * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        if j - ex(y0) > 49 {
            let t = r;
            w = fnum * PIO2_3;
            r = t - w;
            w = fnum * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    let y1 = (r - y0) - w;
    (n, y0, y1)
}

/// (sin x, cos x), each within 1 ulp of the exact value (x in rad). Always inlined: every
/// kernel calls it once per joint, and as a call it made the caller spill and reload its live
/// registers around it.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let ax = x.abs();
    if ax <= std::f64::consts::FRAC_PI_4 {
        return (k_sin(x, 0.0, false), k_cos(x, 0.0));
    }
    if ax.is_nan() || ax >= 1.0e5 {
        return x.sin_cos();
    }
    let (n, y0, y1) = rem_pio2(x);
    let (s, c) = (k_sin(y0, y1, true), k_cos(y0, y1));
    match n & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SimdComplexField;

    #[test]
    fn sin_cos_within_one_ulp() {
        // against the standard library (also within 1 ulp): at most 2 ulp apart
        let mut worst: f64 = 0.0;
        let mut x = -60.0;
        while x < 60.0 {
            let (s, c) = sin_cos(x);
            let (es, ec) = x.sin_cos();
            worst = worst.max((s - es).abs() / f64::EPSILON).max((c - ec).abs() / f64::EPSILON);
            x += 0.000731;
        }
        assert!(worst <= 1.0, "{worst} eps");
        // near multiples of π/2 (the reduction's hard cases) and special values
        for k in -40i32..40 {
            for d in [0.0, 1e-12, -1e-9, 3e-16] {
                let x = k as f64 * std::f64::consts::FRAC_PI_2 + d;
                let (s, c) = sin_cos(x);
                let (es, ec) = x.sin_cos();
                // relative: 2 ulp of the value, also where it is tiny
                assert!((s - es).abs() <= 2.0 * f64::EPSILON * es.abs(), "sin {x}: {s:e} vs {es:e}");
                assert!((c - ec).abs() <= 2.0 * f64::EPSILON * ec.abs(), "cos {x}: {c:e} vs {ec:e}");
            }
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin_cos(1e-300).0, 1e-300);
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
        let big = 1e6_f64;
        assert_eq!(sin_cos(big), big.sin_cos());
        // the reduction constants: π/2 split into 33-bit pieces, 2/π
        assert_eq!(PIO2_1 + PIO2_1T, std::f64::consts::FRAC_PI_2);
        assert_eq!(INVPIO2, std::f64::consts::FRAC_2_PI);
    }

    /// A lane batch computes in each lane what f64 computes (an expression with every operator).
    #[test]
    fn lanes_compute_what_f64_computes() {
        let xs = [0.3, -2.7, 1e-300, 123.456];
        let b = F64x4::from(xs);
        let f = |x: f64| ((x * 1.7 - 0.2) / (x + 3.0)).sqrt() + x.joint_sin_cos().0;
        let lanes = ((b * F64x4::c(1.7) - F64x4::c(0.2)) / (b + F64x4::c(3.0))).simd_sqrt() + b.joint_sin_cos().0;
        for (l, x) in xs.iter().enumerate() {
            assert_eq!(lanes.0[l].to_bits(), f(*x).to_bits(), "lane {l}");
        }
    }
}
