//! Rigorous bounds of the flyability quantities over a block of check-grid instants (the
//! cheaper leaf check of issue 10, used by [`crate::flatness::checks`]).
//!
//! On a block of grid instants inside one segment and one yaw piece, the rotor speeds, the
//! body rate and `|F|` are one smooth formula of the local time. [`block_bounds`] encloses
//! what the `f64` code *computes* at every instant of the block (not only the exact values),
//! so that a block whose bounds cannot change the checks' extrema may be skipped:
//!
//! 1. the jets of `G` and of the yaw are polynomials of the local time: each Taylor
//!    coefficient is enclosed over the block by re-expanding the polynomial at the block's
//!    first instant (outward-rounded interval arithmetic, exact range of the polynomial in
//!    `h >= 0`), widened by a bound of the rounding error of the `f64` Taylor shift
//!    [`crate::numerics::jet::poly_jet`] (below);
//! 2. everything after the jets (`b3 = sign G/|G|`, the chart map, the attitude, body rates,
//!    moments, rotor speeds) runs the *same generic code* as the `f64` path
//!    ([`crate::flatness::state::rotational_of`]; the checks' kernel
//!    [`crate::flatness::state::flyability_values`] computes the same magnitudes) on [`Iv`],
//!    whose every operation encloses
//!    the `f64` operation applied to any operands inside its intervals: `+ - * /` and `sqrt`
//!    are correctly rounded and monotone, so rounding the interval ends the same way and
//!    then one more step outward contains every `f64` result; `sin`/`cos` use the Lipschitz
//!    bound 1 plus a `1e-15` allowance for the library's error (glibc, musl and Rust's libm
//!    are within 1-2 ulp); a branch the `f64` code takes on a value (`|G|^2 > 0`) is taken
//!    only when the whole interval decides it. Non-finite ends, a division by an interval
//!    holding 0 and a square root of one reaching below 0 give [`Iv::ENTIRE`], which is
//!    contagious and never bounds anything: a `NaN` or infinite state is never skipped.
//!
//! Rounding error of the Taylor shift: pass `p` of `poly_jet` runs the Horner recurrence
//! `a[i-1] += tau a[i]`; a term `c_i tau^(i-k)` of coefficient `k` passes through at most two
//! roundings per power of `tau` and one per pass, so at most `2n + N` with `n` coefficients
//! and `N` passes, and the computed coefficient differs from the exact one by at most
//! `gamma_m sum_i C(i, k) |c_i| |tau|^(i-k)`, `gamma_m = m u / (1 - m u)` (the usual
//! backward-error argument, Higham ch. 5); we take `m = 4n + 8` and double the result. The
//! plain Horner of [`crate::numerics::poly::horner`] (used for `|F|`) is the `k = 0` case.

use crate::flatness::state::rotational_of;
use crate::flatness::thrust::ThrustAxis;
use crate::flatness::yaw::YawPiece;
use crate::model::problem::Vehicle;
use crate::numerics::jet::{Jet, Real, Vec3J, dot};
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// A closed interval of reals; [`Iv::ENTIRE`] also stands for "any value, NaN included".
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Iv {
    /// Lower end.
    pub(crate) lo: f64,
    /// Upper end.
    pub(crate) hi: f64,
}

impl Iv {
    /// Anything (and possibly not a number): bounds nothing.
    pub(crate) const ENTIRE: Iv = Iv {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// `[lo, hi]` as computed ends, one step further out; [`Iv::ENTIRE`] unless both are
    /// finite.
    #[inline]
    fn out(lo: f64, hi: f64) -> Iv {
        if lo.is_finite() && hi.is_finite() {
            Iv {
                lo: flush_down(lo.next_down()),
                hi: -flush_down(-hi.next_up()),
            }
        } else {
            Iv::ENTIRE
        }
    }

    /// The interval `[lo, hi]` itself (finite ends, `lo <= hi`, else [`Iv::ENTIRE`]).
    #[inline]
    pub(crate) fn hull(lo: f64, hi: f64) -> Iv {
        if lo.is_finite() && hi.is_finite() && lo <= hi {
            Iv { lo, hi }
        } else {
            Iv::ENTIRE
        }
    }

    /// Both ends finite (then every value it encloses is a finite number).
    #[inline]
    pub(crate) fn bounded(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// Exactly `[0, 0]` (the interval of the `f64` zeros `0` and `-0`).
    #[inline]
    fn is_zero(self) -> bool {
        self.lo == 0.0 && self.hi == 0.0
    }

    /// Largest `|x|`.
    #[inline]
    pub(crate) fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// `x * x` for one value `x` of the interval (tighter than `self * self`, which would
    /// allow two different values).
    #[inline]
    pub(crate) fn sqr(self) -> Iv {
        if !self.bounded() {
            return Iv::ENTIRE;
        }
        let (a, b) = (self.lo.abs(), self.hi.abs());
        let lo = if self.lo <= 0.0 && self.hi >= 0.0 {
            0.0
        } else {
            a.min(b) * a.min(b)
        };
        Iv::out(lo, a.max(b) * a.max(b)).clamp_low(0.0)
    }

    /// `self * x` for a number `x`.
    #[inline]
    fn times(self, x: f64) -> Iv {
        if !(self.bounded() && x.is_finite()) {
            return Iv::ENTIRE;
        }
        let (a, b) = (self.lo * x, self.hi * x);
        Iv::out(a.min(b), a.max(b))
    }

    /// `self * h` for every `h` in `[0, w]` (`w >= 0`).
    #[inline]
    fn times_nonneg(self, w: f64) -> Iv {
        if !(self.bounded() && w.is_finite()) {
            return Iv::ENTIRE;
        }
        Iv::out((self.lo * w).min(0.0), (self.hi * w).max(0.0))
    }

    /// The common part of two enclosures of one value; `None` if they do not meet.
    #[inline]
    pub(crate) fn intersect(self, o: Iv) -> Option<Iv> {
        let (lo, hi) = (self.lo.max(o.lo), self.hi.min(o.hi));
        if lo <= hi {
            Some(Iv { lo, hi })
        } else if self.bounded() || o.bounded() {
            None
        } else {
            Some(Iv::ENTIRE)
        }
    }

    /// Raises the lower end to `x` (for a value known to be at least `x`).
    #[inline]
    fn clamp_low(self, x: f64) -> Iv {
        if self.bounded() {
            Iv {
                lo: self.lo.max(x),
                hi: self.hi,
            }
        } else {
            self
        }
    }
}

impl Add for Iv {
    type Output = Iv;
    #[inline]
    fn add(self, o: Iv) -> Iv {
        if !(self.bounded() && o.bounded()) {
            return Iv::ENTIRE;
        }
        // `x + 0 = x` exactly in `f64` (only a zero's sign may change): no widening. The
        // jets' sums start from 0 and the planar trajectories' zero components stay 0.
        if self.is_zero() {
            return o;
        }
        if o.is_zero() {
            return self;
        }
        Iv::out(self.lo + o.lo, self.hi + o.hi)
    }
}

impl Sub for Iv {
    type Output = Iv;
    #[inline]
    fn sub(self, o: Iv) -> Iv {
        if !(self.bounded() && o.bounded()) {
            return Iv::ENTIRE;
        }
        Iv::out(self.lo - o.hi, self.hi - o.lo)
    }
}

impl Mul for Iv {
    type Output = Iv;
    #[inline]
    fn mul(self, o: Iv) -> Iv {
        if !(self.bounded() && o.bounded()) {
            return Iv::ENTIRE;
        }
        // `x * 0` is a zero in `f64` for every finite `x`.
        if self.is_zero() || o.is_zero() {
            return Iv::of(0.0);
        }
        let p = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        Iv::out(
            p[0].min(p[1]).min(p[2]).min(p[3]),
            p[0].max(p[1]).max(p[2]).max(p[3]),
        )
    }
}

impl Div for Iv {
    type Output = Iv;
    #[inline]
    fn div(self, o: Iv) -> Iv {
        if !(self.bounded() && o.bounded()) || (o.lo <= 0.0 && o.hi >= 0.0) {
            return Iv::ENTIRE;
        }
        let p = [
            self.lo / o.lo,
            self.lo / o.hi,
            self.hi / o.lo,
            self.hi / o.hi,
        ];
        Iv::out(
            p[0].min(p[1]).min(p[2]).min(p[3]),
            p[0].max(p[1]).max(p[2]).max(p[3]),
        )
    }
}

impl Neg for Iv {
    type Output = Iv;
    #[inline]
    fn neg(self) -> Iv {
        Iv {
            lo: -self.hi,
            hi: -self.lo,
        }
    }
}

impl AddAssign for Iv {
    #[inline]
    fn add_assign(&mut self, o: Iv) {
        *self = *self + o;
    }
}

impl SubAssign for Iv {
    #[inline]
    fn sub_assign(&mut self, o: Iv) {
        *self = *self - o;
    }
}

/// Ends closer to 0 than this are moved outward to 0 or to `-TINY` (widening only), so that
/// no interval operation works on subnormal numbers (each one costs about a hundred cycles
/// on x86; a planar trajectory's zero components made a block bound ten times slower).
const TINY: f64 = 1e-150;

/// `x`, or a smaller number: `x` itself unless `|x| < TINY`, then `0` (`x >= 0`) or `-TINY`.
#[inline]
fn flush_down(x: f64) -> f64 {
    if x.abs() < TINY {
        if x >= 0.0 { 0.0 } else { -TINY }
    } else {
        x
    }
}

/// Allowance for the error of the platform's `sin` and `cos` (results within a few ulp of
/// numbers at most 1 in size).
const SIN_COS_ALLOWANCE: f64 = 1e-15;

impl Real for Iv {
    #[inline]
    fn of(x: f64) -> Iv {
        Iv::hull(x, x)
    }

    #[inline]
    fn sqrt(self) -> Iv {
        if !self.bounded() || self.lo < 0.0 {
            return Iv::ENTIRE;
        }
        Iv::out(self.lo.sqrt(), self.hi.sqrt()).clamp_low(0.0)
    }

    #[inline]
    fn sin_cos(self) -> (Iv, Iv) {
        if !self.bounded() {
            return (Iv::ENTIRE, Iv::ENTIRE);
        }
        let m = 0.5 * self.lo + 0.5 * self.hi;
        // |sin x - sin m|, |cos x - cos m| <= |x - m| <= r.
        let r = ((self.hi - m).max(m - self.lo)).next_up() + SIN_COS_ALLOWANCE;
        if !(r < 2.0) {
            let unit = Iv::out(-1.0 - SIN_COS_ALLOWANCE, 1.0 + SIN_COS_ALLOWANCE);
            return (unit, unit);
        }
        let (s, c) = m.sin_cos();
        (Iv::out(s - r, s + r), Iv::out(c - r, c + r))
    }

    #[inline]
    fn abs(self) -> Iv {
        if self.lo >= 0.0 {
            self
        } else if self.hi <= 0.0 {
            -self
        } else {
            Iv {
                lo: 0.0,
                hi: self.mag(),
            }
        }
    }

    #[inline]
    fn signed_sqrt(self) -> Iv {
        if !self.bounded() {
            return Iv::ENTIRE;
        }
        // sgn(x) sqrt(|x|) is increasing.
        let f = |x: f64| x.signum() * x.abs().sqrt();
        Iv::out(f(self.lo), f(self.hi))
    }

    #[inline]
    fn positive(self) -> bool {
        self.lo > 0.0
    }
}

/// `m u / (1 - m u)` with the unit roundoff `u = 2^-53`.
fn gamma(m: usize) -> f64 {
    let mu = m as f64 * f64::EPSILON * 0.5;
    mu / (1.0 - mu)
}

/// Encloses `poly_jet::<N>(coeffs, tau)` as computed in `f64`, for every `f64` `tau` in
/// `[lo, hi]` (finite, `lo <= hi`): the exact Taylor coefficients' range plus the rounding
/// allowance of the module doc.
pub(crate) fn poly_jet_enclosure<const N: usize>(coeffs: &[f64], lo: f64, hi: f64) -> Jet<N, Iv> {
    match poly_jet_parts::<N>(coeffs, &[], lo, hi) {
        Some((range, err)) => Jet {
            c: std::array::from_fn(|k| range[k] + Iv::hull(-err[k], err[k])),
        },
        None => Jet { c: [Iv::ENTIRE; N] },
    }
}

/// The two parts of [`poly_jet_enclosure`]: the range of the exact Taylor coefficients of
/// `sum c_i tau^i` over `tau` in `[lo, hi]`, where each `c_i` is known only to within
/// `eps[i]` (missing entries: 0), and the rounding allowance of `poly_jet` (and of the plain
/// Horner, `k = 0`) at those `tau`. `None` for more than [`MAX_COEFFS`] coefficients, none, or
/// `!(lo <= hi)`.
pub(crate) fn poly_jet_parts<const N: usize>(
    coeffs: &[f64],
    eps: &[f64],
    lo: f64,
    hi: f64,
) -> Option<([Iv; N], [f64; N])> {
    if coeffs.is_empty() || coeffs.len() > MAX_COEFFS || !(lo <= hi) {
        return None;
    }
    // Trailing exact zeros (known exactly) are dropped: every `f64` operation of the
    // Taylor shift that involves them adds `tau * 0` to a coefficient, which changes no
    // value (at most a zero's sign), so the shift computes the numbers of the shorter
    // polynomial and its allowance holds. Planar trajectories' zero thrust component and
    // constant yaw pieces become exact zeros and constants (a cheaper, tighter bound).
    let exact_zero = |i: usize| coeffs[i] == 0.0 && eps.get(i).is_none_or(|&e| e == 0.0);
    let n = (0..coeffs.len())
        .rev()
        .find(|&i| !exact_zero(i))
        .map_or(0, |i| i + 1);
    if n == 0 {
        return Some(([Iv::of(0.0); N], [0.0; N]));
    }
    let (coeffs, eps) = (&coeffs[..n], &eps[..eps.len().min(n)]);
    // Taylor coefficients at `lo`: the full shift in `f64` (the passes of `poly_jet`), and
    // the same shift of `|c|` at `|lo|`, which bounds each shifted coefficient's rounding
    // error by `g sum_i C(i, k) |c_i| |lo|^(i - k)` (module doc; `n` passes).
    let g = 2.0 * gamma(4 * n + 8);
    let mut b = [0.0; MAX_COEFFS];
    let mut m = [0.0; MAX_COEFFS];
    b[..n].copy_from_slice(coeffs);
    for (mi, &c) in m.iter_mut().zip(coeffs) {
        *mi = c.abs();
    }
    let alo = lo.abs();
    for k in 0..n {
        for i in (k + 1..n).rev() {
            b[i - 1] += lo * b[i];
            m[i - 1] += alo * m[i];
        }
    }
    // `m` is a sum of non-negative rounded terms (at least its exact value times
    // 1 - gamma_2n): inflated before use.
    let inflate_m = g * (1.0 + 8.0 * n as f64 * f64::EPSILON);
    let b: [Iv; MAX_COEFFS] = std::array::from_fn(|i| {
        let e = (inflate_m * m[i]).next_up();
        Iv::out(b[i] - e, b[i] + e)
    });
    let h = (hi - lo).next_up();
    let tmax = lo.abs().max(hi.abs());
    let mut range = [Iv::of(0.0); N];
    let mut err = [0.0; N];
    for k in 0..N.min(n) {
        // c_k(lo + h) = sum_{i >= k} C(i, k) b_i h^(i - k), by Horner in h >= 0; the
        // rounding allowance from sum_i C(i, k) |c_i| tmax^(i - k), the coefficients'
        // uncertainty from sum_i C(i, k) eps_i tmax^(i - k) (every term rounded up).
        let mut acc = Iv::of(0.0);
        let (mut abs, mut unc) = (0.0f64, 0.0f64);
        for i in (k..n).rev() {
            let binom = binomial(i, k);
            acc = acc.times_nonneg(h) + b[i].times(binom);
            abs = abs * tmax + binom * coeffs[i].abs();
            unc = unc * tmax + binom * eps.get(i).copied().unwrap_or(0.0);
        }
        // `abs` and `unc`: sums of 2n non-negative rounded terms, so each is at least its
        // exact value times (1 - gamma_2n); `inflate` more than undoes that.
        let inflate = 1.0 + 8.0 * n as f64 * f64::EPSILON;
        range[k] = Iv::hull(acc.lo, acc.hi);
        err[k] = ((g * abs + unc) * inflate).next_up().max(TINY);
        if !(range[k].bounded() && err[k].is_finite()) {
            return None;
        }
    }
    Some((range, err))
}

/// The coefficients of `|G|^2 = sum_axes G_i^2` (exact products of the `f64` coefficients
/// of `G`, rounded) and a bound of each one's rounding error: `2 (len - 1) + 1` entries.
fn squared_norm_poly(axis: &ThrustAxis) -> ([f64; 2 * FCOEF_MAX - 1], [f64; 2 * FCOEF_MAX - 1]) {
    let n = axis.len;
    let mut a = [0.0; 2 * FCOEF_MAX - 1];
    let mut mag = [0.0; 2 * FCOEF_MAX - 1];
    for g in &axis.g {
        for i in 0..n {
            for j in 0..n {
                a[i + j] += g[i] * g[j];
                mag[i + j] += (g[i] * g[j]).abs();
            }
        }
    }
    // A sum of at most 3 n products: error <= gamma_{3n} sum |products| (Higham 3.5),
    // doubled for the rounding of `mag` itself.
    let gm = 2.0 * gamma(3 * n + 2);
    let eps = mag.map(|m| (gm * m).next_up());
    (a, eps)
}

/// Most coefficients of `G` (degree 5).
const FCOEF_MAX: usize = 6;

/// Encloses the jets of `b3` and `|G|` that [`ThrustAxis::b3_of_g`] computes in `f64` from
/// `poly_jet` at every local time in `tau` (finite, ordered), and the `|G|^2` it computes
/// there from the plain Horner values: the same operations on intervals, except that the
/// jets of `|G|^2 = G . G` are enclosed twice and intersected, once by the interval products
/// of the components (which lose that a sum of squares is positive: `x * x` over `[-1, 3]`
/// gives `[-3, 9]`), once by the exact range of the scalar polynomial `|G|^2` plus a bound
/// of the `f64` dot product's rounding (below). The second is what keeps `1/|G|`, and so
/// every jet of `b3`, tight over long blocks. `None` unless the computed `|G|^2` is
/// certainly positive (where the `f64` code takes the same branch).
///
/// Rounding of the dot product: the `f64` code computes `d_k = sum_axes sum_{i+j=k} g_i g_j`
/// (at most 9 products) from the computed jets `g~_i`, which differ from the exact ones by
/// at most `e_i` (the allowance of [`poly_jet_parts`]); with `M_i` bounding both `|g~_i|`
/// and `|g_i|`, `|g~_i g~_j - g_i g_j| <= e_i M_j + M_i e_j`, and the sum's own rounding is
/// at most `gamma_9 sum M_i M_j`.
pub(crate) fn b3_enclosure(axis: &ThrustAxis, tau: (f64, f64)) -> Option<(Vec3J<3, Iv>, Iv, Iv)> {
    let (lo, hi) = tau;
    let mut g = [Jet { c: [Iv::ENTIRE; 3] }; 3];
    let mut gerr = [[0.0f64; 3]; 3];
    for ax in 0..3 {
        let (range, err) = poly_jet_parts::<3>(&axis.g[ax][..axis.len], &[], lo, hi)?;
        g[ax] = Jet {
            c: std::array::from_fn(|k| range[k] + Iv::hull(-err[k], err[k])),
        };
        gerr[ax] = err;
    }
    let naive = dot(&g, &g);
    let (a, aeps) = squared_norm_poly(axis);
    let na = 2 * axis.len - 1;
    let (arange, aerr) = poly_jet_parts::<3>(&a[..na], &aeps[..na], lo, hi)?;
    let g9 = 2.0 * gamma(12);
    let mut d = [Iv::ENTIRE; 3];
    for k in 0..3 {
        let mut e = 0.0f64;
        let mut mm = 0.0f64;
        for ax in 0..3 {
            for i in 0..=k {
                let j = k - i;
                let (mi, mj) = (g[ax].c[i].mag(), g[ax].c[j].mag());
                e += (gerr[ax][i] * mj).next_up() + (mi * gerr[ax][j]).next_up();
                mm += (mi * mj).next_up();
            }
        }
        let e =
            (((e + g9 * mm).next_up() + aerr[k]).next_up() * (1.0 + 64.0 * f64::EPSILON)).max(TINY);
        let exact = arange[k] + Iv::hull(-e, e);
        d[k] = naive.c[k].intersect(exact)?;
    }
    if !d[0].positive() {
        return None;
    }
    let n = Jet { c: d }.sqrt();
    let inv = n.recip().scale(axis.sign);
    let b3 = [g[0] * inv, g[1] * inv, g[2] * inv];
    if !b3.iter().all(|j| j.c.iter().all(|x| x.bounded())) {
        return None;
    }
    Some((b3, n.c[0], d[0]))
}

/// Most coefficients [`poly_jet_parts`] takes (the yaw has 8, `G` at most 6, `|G|^2` 11).
const MAX_COEFFS: usize = 2 * FCOEF_MAX - 1;

/// `C(i, k)` (small arguments; exact in `f64`).
#[inline]
fn binomial(i: usize, k: usize) -> f64 {
    match k {
        0 => 1.0,
        1 => i as f64,
        2 => (i * (i - 1) / 2) as f64,
        _ => (0..k).fold(1.0, |acc, j| acc * (i - j) as f64 / (j + 1) as f64),
    }
}

/// Bounds of the checks' quantities over a block of grid instants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BlockBounds {
    /// At least every `|s_i|` computed in the block, rad/s.
    pub(crate) max_rotor_speed: f64,
    /// At least every `|w|` computed in the block, rad/s.
    pub(crate) max_body_rate: f64,
    /// At most every `|F|` computed in the block, N.
    pub(crate) min_thrust_norm: f64,
}

/// Bounds over the instants whose local time in the segment of `axis` lies in `tau` and
/// whose local time in the yaw piece `piece` lies in `yaw` (both as the `f64` subtractions
/// of the check compute them; finite, ordered); `None` where no finite bound holds (then
/// the block is evaluated instant by instant).
pub(crate) fn block_bounds(
    axis: &ThrustAxis,
    tau: (f64, f64),
    piece: &YawPiece,
    yaw: (f64, f64),
    vehicle: &Vehicle,
) -> Option<BlockBounds> {
    let (b3, g_norm, g_norm2) = b3_enclosure(axis, tau)?;
    let psi = poly_jet_enclosure::<3>(&piece.coeffs, yaw.0, yaw.1);
    let tau_iv = Iv::hull(tau.0, tau.1);
    let r = rotational_of(axis, b3, g_norm, tau_iv, psi, piece.chart, vehicle);
    // |w| and |F| as `checks` computes them (one value squared: `sqr`; the Horner values of
    // `G` are the `poly_jet` values, so their squared norm is the one enclosed).
    let w = r.angular_velocity;
    // A sum of squares is at least 0 in `f64` too.
    let rate = (w[0].sqr() + w[1].sqr() + w[2].sqr()).clamp_low(0.0).sqrt();
    let thrust = axis.divisor_of(tau_iv).abs() * g_norm2.sqrt();
    if !(r.rotor_speeds.iter().all(|s| s.bounded()) && rate.bounded() && thrust.bounded()) {
        return None;
    }
    #[cfg(test)]
    let shrink = SHRINK.with(|k| k.get());
    #[cfg(not(test))]
    let shrink = 1.0;
    Some(BlockBounds {
        max_rotor_speed: r.rotor_speeds.iter().map(|s| s.mag()).fold(0.0, f64::max) * shrink,
        max_body_rate: rate.hi * shrink,
        min_thrust_norm: thrust.lo / shrink,
    })
}

#[cfg(test)]
thread_local! {
    /// Tests only: a factor below 1 makes every block bound too narrow by that factor (the
    /// mutation that the equivalence tests must catch; 1 otherwise), on this thread.
    pub(crate) static SHRINK: std::cell::Cell<f64> = const { std::cell::Cell::new(1.0) };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flatness::state::rotational;
    use crate::model::mode::{Chart, Posture};
    use crate::numerics::jet::poly_jet;
    use crate::numerics::poly::Segment;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
        }
        fn sym(&mut self, s: f64) -> f64 {
            s * (2.0 * self.next() - 1.0)
        }
    }

    fn inside(x: f64, iv: Iv) -> bool {
        iv.lo <= x && x <= iv.hi
    }

    /// Every interval operation contains the `f64` operation on operands inside its
    /// intervals (the enclosure the module's rigour rests on), and the special cases
    /// (division by an interval holding 0, square root below 0, non-finite ends) bound
    /// nothing.
    #[test]
    fn interval_operations_enclose_the_f64_ones() {
        let mut r = Rng(11);
        for _ in 0..20_000 {
            let (a0, a1, b0, b1) = (r.sym(3.0), r.sym(3.0), r.sym(3.0), r.sym(3.0));
            let a = Iv::hull(a0.min(a1), a0.max(a1));
            let b = Iv::hull(b0.min(b1), b0.max(b1));
            let (x, y) = (
                a.lo + (a.hi - a.lo) * r.next(),
                b.lo + (b.hi - b.lo) * r.next(),
            );
            let (x, y) = (x.clamp(a.lo, a.hi), y.clamp(b.lo, b.hi));
            assert!(inside(x + y, a + b) && inside(x - y, a - b) && inside(x * y, a * b));
            let q = a / b;
            assert!(!q.bounded() || inside(x / y, q));
            assert!(!q.bounded() || b.lo > 0.0 || b.hi < 0.0);
            assert!(inside(x.abs(), a.abs()) && inside(x * x, a.sqr()));
            assert!(inside(Real::signed_sqrt(x), Real::signed_sqrt(a)));
            let s = Real::sqrt(a);
            assert_eq!(s.bounded(), a.lo >= 0.0);
            assert!(!s.bounded() || inside(x.sqrt(), s));
            let (sa, ca) = Real::sin_cos(a);
            assert!(inside(x.sin(), sa) && inside(x.cos(), ca));
        }
        // Exact zeros (the shortcuts of `+` and `*`), on either side, with signed zeros.
        for _ in 0..2000 {
            let (a0, a1) = (r.sym(3.0), r.sym(3.0));
            let a = Iv::hull(a0.min(a1), a0.max(a1));
            let x = (a.lo + (a.hi - a.lo) * r.next()).clamp(a.lo, a.hi);
            let zero = Iv::of(0.0);
            for z in [0.0, -0.0] {
                assert!(inside(x + z, a + zero) && inside(z + x, zero + a));
                assert!(inside(x * z, a * zero) && inside(z * x, zero * a));
                assert!(inside(x - z, a - zero) && inside(z - x, zero - a));
            }
        }
        assert!(!(Iv::ENTIRE * Iv::of(0.0)).bounded());
        assert!(!(Iv::of(0.0) + Iv::ENTIRE).bounded());
        assert!(!(Iv::of(1.0) / Iv::hull(0.0, 1.0)).bounded());
        assert!(!Real::sin_cos(Iv::ENTIRE).0.bounded());
        assert!(!(Iv::of(1e300) * Iv::of(1e300)).bounded());
    }

    /// `poly_jet_enclosure` contains `poly_jet` as computed, at the ends and inside, and is
    /// tight on a short interval (within 1e-6 of the sampled range plus the variation).
    #[test]
    fn polynomial_jets_are_enclosed() {
        let mut r = Rng(5);
        for case in 0..2000 {
            let n = 1 + (r.next() * 8.0) as usize;
            let mut c: Vec<f64> = (0..n).map(|_| r.sym(4.0)).collect();
            // Trailing exact zeros (dropped by `poly_jet_parts`), down to the zero
            // polynomial, as in planar thrust components and constant yaw pieces.
            if case % 4 == 1 {
                let keep = (r.next() * n as f64) as usize;
                c[keep..].fill(0.0);
            }
            let lo = r.sym(2.0);
            let hi = lo + r.next() * if r.next() < 0.5 { 1e-3 } else { 1.0 };
            let e = poly_jet_enclosure::<3>(&c, lo, hi);
            let mut seen = [(f64::INFINITY, f64::NEG_INFINITY); 3];
            for i in 0..=64 {
                let tau = if i == 64 {
                    hi
                } else {
                    lo + (hi - lo) * i as f64 / 64.0
                };
                let tau = tau.min(hi);
                let j: Jet<3> = poly_jet(&c, tau);
                for k in 0..3 {
                    assert!(inside(j.c[k], e.c[k]), "{c:?} [{lo}, {hi}] {tau} k {k}");
                    seen[k] = (seen[k].0.min(j.c[k]), seen[k].1.max(j.c[k]));
                }
            }
            if hi - lo <= 1e-3 {
                for k in 0..3 {
                    let width = e.c[k].hi - e.c[k].lo;
                    let span = seen[k].1 - seen[k].0;
                    assert!(width <= 3.0 * span + 1e-6, "k {k}: {width} vs {span}");
                }
            }
        }
    }

    /// On random segments (with and without free-fall roots factored out) and yaw pieces,
    /// every instant of a block lies within its bounds, and a short block's bounds are
    /// close to what its instants reach.
    #[test]
    fn block_bounds_enclose_every_instant() {
        let v = Vehicle::crazyflie2();
        let mut r = Rng(3);
        let (mut bounded, mut short, mut tight) = (0, 0, 0);
        for case in 0..300 {
            let dur = 0.5 + 2.0 * r.next();
            let mut coeffs = [[0.0; 8]; 3];
            for ax in coeffs.iter_mut() {
                for (i, c) in ax.iter_mut().enumerate() {
                    *c = r.sym(2.0) / (1 + i * i) as f64;
                }
            }
            // Planar cases (a zero component, as the long tour's `x`) with a constant yaw:
            // the exact zeros `poly_jet_parts` drops.
            let planar = case % 6 == 5;
            if planar {
                coeffs[0] = [0.0; 8];
            }
            let posture = if case % 3 == 0 {
                Posture::Minus
            } else {
                Posture::Plus
            };
            let seg = Segment {
                start: 0.0,
                duration: dur,
                posture,
                coeffs,
            };
            let axis = ThrustAxis::new(&seg, v.mass, 9.81, case % 5 == 1, case % 7 == 2);
            let piece = YawPiece {
                start: 0.0,
                duration: dur,
                chart: if case % 2 == 0 { Chart::N } else { Chart::S },
                coeffs: std::array::from_fn(|i| {
                    let c = r.sym(1.0) / (1 + i) as f64;
                    if planar && i > 0 { 0.0 } else { c }
                }),
            };
            let a = r.next() * dur * 0.9;
            let b = (a + if case % 4 == 0 { 0.3 } else { 0.01 } * r.next()).min(dur);
            let Some(bd) = block_bounds(&axis, (a, b), &piece, (a, b), &v) else {
                continue;
            };
            bounded += 1;
            let (mut s_max, mut w_max) = (0.0f64, 0.0f64);
            for i in 0..=100 {
                let tau = (a + (b - a) * i as f64 / 100.0).min(b);
                let psi = poly_jet::<3>(&piece.coeffs, tau);
                let rot = rotational(&axis, tau, psi, piece.chart, &v);
                let w = rot.angular_velocity;
                let wn = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
                let s = rot.rotor_speeds.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                assert!(
                    s <= bd.max_rotor_speed,
                    "case {case} tau {tau}: {s} > {bd:?}"
                );
                assert!(
                    wn <= bd.max_body_rate,
                    "case {case} tau {tau}: {wn} > {bd:?}"
                );
                let f = axis.thrust_norm(tau);
                assert!(
                    f >= bd.min_thrust_norm,
                    "case {case} tau {tau}: {f} < {bd:?}"
                );
                (s_max, w_max) = (s_max.max(s), w_max.max(wn));
            }
            if b - a <= 0.01 && bd.min_thrust_norm > 0.5 * v.mass * 9.81 {
                short += 1;
                tight += usize::from(bd.max_rotor_speed < 2.0 * s_max);
            }
        }
        assert!(bounded > 150, "{bounded} of 300 blocks bounded");
        // (random polynomials: a few short blocks turn fast enough to be looser)
        assert!(
            short > 50 && tight * 10 >= short * 9,
            "{tight} of {short} tight"
        );
    }
}
