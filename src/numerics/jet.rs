//! Truncated Taylor series (jets) for exact forward-mode derivatives through the flatness maps.
//!
//! A [`Jet<N>`] holds the first `N` *normalised* Taylor coefficients of a scalar function of
//! time at one instant, `c[k] = f^(k)(t) / k!`, so it carries derivatives of orders
//! `0..N-1` (order `N - 1`). Arithmetic and the elementary functions below propagate them
//! exactly (up to rounding): the recurrences are the classical ones of automatic
//! differentiation (Griewank & Walther, ch. 13), all `O(N^2)` and fully unrolled for the
//! small `N` used here (3 for states, 4 for the yaw-reset derivatives).
//!
//! Vectors and quaternions of jets are plain arrays, with the generic helpers of
//! [`crate::numerics::vec3`] and [`crate::numerics::quat`], and [`norm`].
//!
//! The coefficients are `f64` by default; any [`Real`] works, e.g. the outward-rounded
//! intervals of [`crate::flatness::bounds`], which run the *same* recurrences to enclose what
//! the `f64` code computes over a whole time interval.

#[cfg(test)]
use super::quat::mul as qmul;
pub(crate) use super::vec3::dot;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// The scalar arithmetic of jets and of the flatness formulas built on them: `f64`, and
/// outward-rounded intervals (whose operations enclose the `f64` ones, see
/// [`crate::flatness::bounds`]).
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
{
    /// The constant `x`.
    fn of(x: f64) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// `(sin, cos)`.
    fn sin_cos(self) -> (Self, Self);
    /// Absolute value.
    fn abs(self) -> Self;
    /// `sgn(x) sqrt(|x|)` (the signed rotor speed of a signed squared speed).
    fn signed_sqrt(self) -> Self;
    /// Whether the value is certainly `> 0` (for an interval: all of it).
    fn positive(self) -> bool;
}

impl Real for f64 {
    #[inline]
    fn of(x: f64) -> f64 {
        x
    }
    #[inline]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline]
    fn sin_cos(self) -> (f64, f64) {
        f64::sin_cos(self)
    }
    #[inline]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline]
    fn signed_sqrt(self) -> f64 {
        self.signum() * f64::sqrt(f64::abs(self))
    }
    #[inline]
    fn positive(self) -> bool {
        self > 0.0
    }
}

/// Truncated Taylor series with `N` normalised coefficients, `c[k] = f^(k) / k!`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet<const N: usize, T = f64> {
    /// Normalised Taylor coefficients, `c[k] = f^(k) / k!`.
    pub c: [T; N],
}

/// A 3-vector of jets.
pub(crate) type Vec3J<const N: usize, T = f64> = [Jet<N, T>; 3];
/// A quaternion `[w, x, y, z]` of jets.
pub(crate) type QuatJ<const N: usize, T = f64> = [Jet<N, T>; 4];

impl<const N: usize> Default for Jet<N> {
    fn default() -> Self {
        Jet { c: [0.0; N] }
    }
}

impl<const N: usize, T: Real> Jet<N, T> {
    /// The constant function `x`.
    #[inline]
    pub fn constant(x: T) -> Self {
        let mut c = [T::of(0.0); N];
        if N > 0 {
            c[0] = x;
        }
        Jet { c }
    }

    /// `self * s` for a scalar.
    #[inline]
    pub fn scale(self, s: f64) -> Self {
        let mut c = self.c;
        for x in c.iter_mut() {
            *x = *x * T::of(s);
        }
        Jet { c }
    }

    /// `1 / self`. The value must be non-zero.
    #[inline]
    pub fn recip(self) -> Self {
        Jet::constant(T::of(1.0)) / self
    }

    /// Square root. The value must be positive (derivatives are infinite at 0).
    #[inline]
    pub fn sqrt(self) -> Self {
        let mut s = [T::of(0.0); N];
        let s0 = self.c[0].sqrt();
        s[0] = s0;
        let inv = T::of(0.5) / s0;
        for k in 1..N {
            let mut acc = self.c[k];
            for i in 1..k {
                acc -= s[i] * s[k - i];
            }
            s[k] = acc * inv;
        }
        Jet { c: s }
    }

    /// `(sin self, cos self)`.
    #[inline]
    pub fn sin_cos(self) -> (Self, Self) {
        let mut s = [T::of(0.0); N];
        let mut c = [T::of(0.0); N];
        let (s0, c0) = self.c[0].sin_cos();
        s[0] = s0;
        c[0] = c0;
        // k s_k = sum_{i=1..k} i u_i c_{k-i};  k c_k = -sum_{i=1..k} i u_i s_{k-i}.
        for k in 1..N {
            let mut as_ = T::of(0.0);
            let mut ac = T::of(0.0);
            for i in 1..=k {
                let iu = T::of(i as f64) * self.c[i];
                as_ += iu * c[k - i];
                ac -= iu * s[k - i];
            }
            s[k] = as_ / T::of(k as f64);
            c[k] = ac / T::of(k as f64);
        }
        (Jet { c: s }, Jet { c })
    }
}

impl<const N: usize> Jet<N> {
    /// The independent variable at the value `x` (derivative 1).
    #[inline]
    pub fn variable(x: f64) -> Self {
        let mut j = Self::constant(x);
        if N > 1 {
            j.c[1] = 1.0;
        }
        j
    }

    /// From derivatives `d[k] = f^(k)` (orders `0..N-1`).
    #[inline]
    pub fn from_derivatives(d: [f64; N]) -> Self {
        let mut c = d;
        let mut f = 1.0;
        for (k, ck) in c.iter_mut().enumerate().skip(1) {
            f *= k as f64;
            *ck /= f;
        }
        Jet { c }
    }

    /// The value `f(t)`.
    #[inline]
    pub fn value(&self) -> f64 {
        self.c[0]
    }

    /// The derivative of order `k` (`k < N`), `k! c[k]`.
    #[inline]
    pub fn derivative(&self, k: usize) -> f64 {
        let mut f = 1.0;
        for i in 2..=k {
            f *= i as f64;
        }
        self.c[k] * f
    }

    /// All derivatives `f^(k)`, `k = 0..N-1`.
    #[inline]
    pub fn derivatives(&self) -> [f64; N] {
        let mut d = self.c;
        let mut f = 1.0;
        for (k, dk) in d.iter_mut().enumerate().skip(1) {
            f *= k as f64;
            *dk *= f;
        }
        d
    }

    /// The series of the time derivative, truncated: entry `N-1` is unknown and set to 0
    /// (only entries `0..N-2` are valid).
    #[inline]
    fn deriv_shift(self) -> Self {
        let mut c = [0.0; N];
        for k in 0..N.saturating_sub(1) {
            c[k] = (k + 1) as f64 * self.c[k + 1];
        }
        Jet { c }
    }

    /// Sine.
    #[inline]
    pub fn sin(self) -> Self {
        self.sin_cos().0
    }

    /// Cosine.
    #[inline]
    pub fn cos(self) -> Self {
        self.sin_cos().1
    }

    /// `atan2(self, x)` (self is the ordinate): value from `f64::atan2`, derivatives from
    /// `theta' = (x y' - y x') / (x^2 + y^2)`. Requires `(x, y) != (0, 0)`.
    #[inline]
    pub fn atan2(self, x: Self) -> Self {
        let y = self;
        let num = x * y.deriv_shift() - y * x.deriv_shift();
        let den = x * x + y * y;
        let w = num / den; // entries 0..N-2 valid
        let mut c = [0.0; N];
        c[0] = y.c[0].atan2(x.c[0]);
        for k in 1..N {
            c[k] = w.c[k - 1] / k as f64;
        }
        Jet { c }
    }
}

impl<const N: usize, T: Real> Add for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        let mut c = self.c;
        for k in 0..N {
            c[k] += o.c[k];
        }
        Jet { c }
    }
}

impl<const N: usize, T: Real> Sub for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        let mut c = self.c;
        for k in 0..N {
            c[k] -= o.c[k];
        }
        Jet { c }
    }
}

impl<const N: usize, T: Real> AddAssign for Jet<N, T> {
    #[inline]
    fn add_assign(&mut self, o: Self) {
        for k in 0..N {
            self.c[k] += o.c[k];
        }
    }
}

impl<const N: usize, T: Real> SubAssign for Jet<N, T> {
    #[inline]
    fn sub_assign(&mut self, o: Self) {
        for k in 0..N {
            self.c[k] -= o.c[k];
        }
    }
}

impl<const N: usize, T: Real> Neg for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self.scale(-1.0)
    }
}

impl<const N: usize, T: Real> Mul for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        let mut c = [T::of(0.0); N];
        for k in 0..N {
            let mut acc = T::of(0.0);
            for i in 0..=k {
                acc += self.c[i] * o.c[k - i];
            }
            c[k] = acc;
        }
        Jet { c }
    }
}

impl<const N: usize, T: Real> Div for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn div(self, o: Self) -> Self {
        let mut q = [T::of(0.0); N];
        let inv = T::of(1.0) / o.c[0];
        for k in 0..N {
            let mut acc = self.c[k];
            for i in 1..=k {
                acc -= o.c[i] * q[k - i];
            }
            q[k] = acc * inv;
        }
        Jet { c: q }
    }
}

impl<const N: usize, T: Real> Add<f64> for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn add(mut self, s: f64) -> Self {
        self.c[0] += T::of(s);
        self
    }
}

impl<const N: usize, T: Real> Sub<f64> for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn sub(mut self, s: f64) -> Self {
        self.c[0] -= T::of(s);
        self
    }
}

impl<const N: usize, T: Real> Mul<f64> for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn mul(self, s: f64) -> Self {
        self.scale(s)
    }
}

impl<const N: usize, T: Real> Div<f64> for Jet<N, T> {
    type Output = Self;
    #[inline]
    fn div(self, s: f64) -> Self {
        self.scale(1.0 / s)
    }
}

/// Jet of the polynomial `sum c_i tau^i` at `tau` (Taylor coefficients of `p(tau + h)` in
/// `h`), by the truncated Horner Taylor shift: pass `k` runs `a[i] += tau a[i+1]` for
/// `i = n-2 down to k`, after which `a[k]` is the `k`-th Taylor coefficient.
#[inline]
pub(crate) fn poly_jet<const N: usize>(coeffs: &[f64], tau: f64) -> Jet<N> {
    let n = coeffs.len();
    // The lengths of the flatness chain's polynomials (G: 4-6, the yaw: 8, segments: 8) on
    // arrays of that length: the same operations in the same order, unrolled and kept in
    // registers (the leaf checks evaluate these at every 1 kHz instant).
    match n {
        4 => return taylor_shift_fixed::<N, 4>(coeffs, tau),
        5 => return taylor_shift_fixed::<N, 5>(coeffs, tau),
        6 => return taylor_shift_fixed::<N, 6>(coeffs, tau),
        8 => return taylor_shift_fixed::<N, 8>(coeffs, tau),
        _ => {}
    }
    if n > 16 {
        let mut a = coeffs.to_vec();
        return taylor_shift(&mut a, tau);
    }
    let mut b = [0.0; 16];
    b[..n].copy_from_slice(coeffs);
    taylor_shift(&mut b[..n], tau)
}

/// [`taylor_shift`] of exactly `L` coefficients (`coeffs.len() == L`).
#[inline(always)]
fn taylor_shift_fixed<const N: usize, const L: usize>(coeffs: &[f64], tau: f64) -> Jet<N> {
    let mut a: [f64; L] = std::array::from_fn(|i| coeffs[i]);
    taylor_shift(&mut a, tau)
}

#[inline(always)]
fn taylor_shift<const N: usize>(a: &mut [f64], tau: f64) -> Jet<N> {
    let n = a.len();
    let mut out = [0.0; N];
    for (k, o) in out.iter_mut().enumerate() {
        if k >= n {
            break;
        }
        let mut i = n - 1;
        while i > k {
            a[i - 1] += tau * a[i];
            i -= 1;
        }
        *o = a[k];
    }
    Jet { c: out }
}

/// `|u|` (requires `u != 0`).
#[inline]
pub(crate) fn norm<const N: usize, T: Real>(u: &Vec3J<N, T>) -> Jet<N, T> {
    dot(u, u).sqrt()
}

/// Values of a vector of jets.
#[inline]
#[cfg(test)]
pub(crate) fn values<const N: usize, const M: usize>(v: &[Jet<N>; M]) -> [f64; M] {
    let mut out = [0.0; M];
    for (o, j) in out.iter_mut().zip(v.iter()) {
        *o = j.c[0];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    type J = Jet<5>;

    /// Derivatives of a scalar function of t by central differences of high accuracy is
    /// fragile; instead compare with closed forms.
    fn t_jet(t: f64) -> J {
        J::variable(t)
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn products_and_quotients_match_closed_forms() {
        let t = 0.7;
        let x = t_jet(t);
        // f = t^3 / (1 + t^2)
        let f = x * x * x / (x * x + 1.0);
        // derivatives by the quotient rule, computed by hand:
        let g = |t: f64| t.powi(3) / (1.0 + t * t);
        // compare with a polynomial fit of samples: use exact derivatives of g via series
        // g(t+h) = sum c_k h^k; check by evaluating the series at small h.
        for &h in &[1e-2f64, -1e-2, 2e-2] {
            let series: f64 = (0..5).map(|k| f.c[k] * h.powi(k as i32)).sum();
            assert!((series - g(t + h)).abs() < 1e-9, "{series} {}", g(t + h));
        }
        assert!(close(
            f.derivative(1),
            (3.0 * t * t * (1.0 + t * t) - 2.0 * t.powi(4)) / (1.0 + t * t).powi(2),
            1e-14
        ));
    }

    #[test]
    fn elementary_functions_match_closed_forms() {
        let t = 0.3;
        let x = t_jet(t);
        let s = (x * 2.0).sin();
        let c = (x * 2.0).cos();
        for k in 0..5 {
            // d^k sin(2t) = 2^k sin(2t + k pi/2)
            let ek = 2f64.powi(k as i32) * (2.0 * t + k as f64 * std::f64::consts::FRAC_PI_2).sin();
            assert!(close(s.derivative(k), ek, 1e-13), "sin {k}");
            let ek = 2f64.powi(k as i32) * (2.0 * t + k as f64 * std::f64::consts::FRAC_PI_2).cos();
            assert!(close(c.derivative(k), ek, 1e-13), "cos {k}");
        }
        // sqrt(1 + t): d^k = (1/2)(-1/2)(-3/2)... (1+t)^(1/2-k)
        let r = (x + 1.0).sqrt();
        let mut coef = 1.0;
        for k in 0..5 {
            let ek = coef * (1.0 + t).powf(0.5 - k as f64);
            assert!(close(r.derivative(k), ek, 1e-13), "sqrt {k}");
            coef *= 0.5 - k as f64;
        }
        // atan2(sin t, cos t) = t (beyond the principal branch as well)
        for &t in &[0.3, 2.0, -2.5] {
            let x = t_jet(t);
            let a = x.sin().atan2(x.cos());
            assert!(close(a.value(), t, 1e-14));
            assert!(close(a.derivative(1), 1.0, 1e-13));
            for k in 2..5 {
                assert!(
                    a.derivative(k).abs() < 1e-12,
                    "atan2 {k}: {}",
                    a.derivative(k)
                );
            }
            // atan2(t, 1) = atan t: derivative 1/(1+t^2), second -2t/(1+t^2)^2
            let b = x.atan2(J::constant(1.0));
            assert!(close(b.derivative(1), 1.0 / (1.0 + t * t), 1e-13));
            assert!(close(
                b.derivative(2),
                -2.0 * t / (1.0 + t * t).powi(2),
                1e-13
            ));
        }
    }

    #[test]
    fn poly_jet_is_the_taylor_shift() {
        let c = [0.3, -1.0, 2.0, 0.5, -0.25, 0.125, 0.01, -0.02];
        let tau = 0.8;
        let j: Jet<6> = poly_jet(&c, tau);
        for k in 0..6 {
            let e = crate::numerics::poly::eval_derivative(&c, k, tau);
            assert!(
                close(j.derivative(k), e, 1e-13),
                "{k}: {} {e}",
                j.derivative(k)
            );
        }
        // more coefficients than the polynomial has: zeros beyond the degree
        let j: Jet<4> = poly_jet(&[1.0, 2.0], 3.0);
        assert_eq!(j.c, [7.0, 2.0, 0.0, 0.0]);
    }

    /// The fixed-length Taylor shifts of `poly_jet` (4, 5, 6 and 8 coefficients) give the
    /// bits of the general shift (the leaf checks' values must not change), for every
    /// length, jet order and sign of `tau`, zeros and negative zeros among the coefficients.
    #[test]
    fn poly_jet_fixed_lengths_equal_the_general_shift() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        fn general<const N: usize>(c: &[f64], tau: f64) -> [u64; N] {
            let mut a = c.to_vec();
            taylor_shift::<N>(&mut a, tau).c.map(f64::to_bits)
        }
        fn fast<const N: usize>(c: &[f64], tau: f64) -> [u64; N] {
            poly_jet::<N>(c, tau).c.map(f64::to_bits)
        }
        for trial in 0..400 {
            let n = 1 + trial % 10;
            let c: Vec<f64> = (0..n)
                .map(|i| match (trial / 10 + i) % 7 {
                    0 => 0.0,
                    1 => -0.0,
                    _ => next() * 10f64.powi(trial % 5 - 2),
                })
                .collect();
            let tau = next() * 3.0;
            for t in [tau, -tau, 0.0, -0.0] {
                assert_eq!(fast::<3>(&c, t), general::<3>(&c, t), "{c:?} at {t}");
                assert_eq!(fast::<4>(&c, t), general::<4>(&c, t), "{c:?} at {t}");
                assert_eq!(fast::<5>(&c, t), general::<5>(&c, t), "{c:?} at {t}");
                assert_eq!(fast::<9>(&c, t), general::<9>(&c, t), "{c:?} at {t}");
            }
        }
    }

    #[test]
    fn quaternion_product_is_hamilton() {
        // i j = k, j i = -k
        let q = |w: f64, x: f64, y: f64, z: f64| -> QuatJ<1> {
            [
                Jet::constant(w),
                Jet::constant(x),
                Jet::constant(y),
                Jet::constant(z),
            ]
        };
        let k = qmul(&q(0.0, 1.0, 0.0, 0.0), &q(0.0, 0.0, 1.0, 0.0));
        assert_eq!(values(&k), [0.0, 0.0, 0.0, 1.0]);
        let mk = qmul(&q(0.0, 0.0, 1.0, 0.0), &q(0.0, 1.0, 0.0, 0.0));
        assert_eq!(values(&mk), [0.0, 0.0, 0.0, -1.0]);
        let m1 = qmul(&q(0.0, 0.0, 0.0, 1.0), &q(0.0, 0.0, 0.0, 1.0));
        assert_eq!(values(&m1), [-1.0, 0.0, 0.0, 0.0]);
    }
}
