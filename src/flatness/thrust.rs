//! Thrust vector F (eq. 5) and body axis b3 = eta F/|F| (eqs. 6-7), with the exact limit at a
//! free-fall switch.
//!
//! On a segment, `F(tau) = m (sigma''(tau) + g e3)` is a degree-5 polynomial per axis. At a
//! posture switch (the guard `F = 0` of section IV-D, imposed by the translation at the
//! waypoint) `F` has a root at the knot, so `b3 = eta F/|F|` is `0/0` there. We factor the
//! root out *exactly*: with `D(tau)` = `tau` (switch at the start knot), `tau - T` (at the
//! end knot) or `tau (tau - T)` (both), `F = D G + remainder`, the remainder being the
//! solver's residual of `F = 0` at the knot (dropped). Then on the whole segment
//!
//! ```text
//!     b3 = eta F/|F| = eta sgn(D) G/|G|,    sgn(D) = +1, -1, -1 on (0, T)
//! ```
//!
//! which is smooth and exact, including at the knot itself (the limit), without loss of digits
//! near it. The signed net thrust is `f = F . b3 = eta |D| |G|`, exactly 0 at the switch.
//! Across a transversal switch `b3` is continuous: eta flips and so does the sign of `F`.

use crate::model::error::PlanError;
use crate::numerics::jet::{Jet, Real, Vec3J, norm, poly_jet};
use crate::numerics::poly::{NCOEF, Segment};

/// Number of coefficients of F (degree 5).
const FCOEF: usize = NCOEF - 2;

/// Relative size below which the thrust at a switch knot counts as zero (the translation's
/// free-fall constraint residual must be below it), and below which `|G|` at a switch knot
/// counts as vanishing (jerk zero: not a transversal crossing).
pub(crate) const SWITCH_TOLERANCE: f64 = 1e-6;

/// `F = D(tau) G(tau)` on one segment, with the factor `D` of the free-fall roots at its
/// switch knots, and the resulting b3 map.
#[derive(Clone, Debug, PartialEq)]
pub struct ThrustAxis {
    /// `G` per axis, ascending powers of local time (SI: N, N/s or N/s^2 depending on `D`).
    pub g: [[f64; FCOEF]; 3],
    /// Number of meaningful coefficients of `G` (6, 5 or 4).
    pub len: usize,
    /// The posture switches at the start knot (tau = 0): a root `tau` was factored out.
    pub start_switch: bool,
    /// The posture switches at the end knot (tau = T): a root `tau - T` was factored out.
    pub end_switch: bool,
    /// T, s.
    pub duration: f64,
    /// eta of the segment's posture (eq. 7).
    pub eta: f64,
    /// `eta sgn(D)` on (0, T): `b3 = sign G/|G|`.
    pub sign: f64,
    /// kg.
    pub mass: f64,
}

impl ThrustAxis {
    /// Builds the factorisation of `F` on `segment` (no checks; see [`ThrustAxis::checked`]).
    pub fn new(
        segment: &Segment,
        mass: f64,
        gravity: f64,
        start_switch: bool,
        end_switch: bool,
    ) -> ThrustAxis {
        let t = segment.duration;
        let mut g = [[0.0; FCOEF]; 3];
        let mut len = FCOEF;
        for axis in 0..3 {
            // F coefficients: m * (coefficients of sigma'') + m g e3.
            let c = &segment.coeffs[axis];
            let mut f = [0.0; FCOEF];
            for i in 0..FCOEF {
                f[i] = mass * c[i + 2] * ((i + 2) * (i + 1)) as f64;
            }
            if axis == 2 {
                f[0] += mass * gravity;
            }
            let mut n = FCOEF;
            if start_switch {
                // F = tau G + F(0): G_i = F_{i+1}.
                for i in 0..n - 1 {
                    f[i] = f[i + 1];
                }
                f[n - 1] = 0.0;
                n -= 1;
            }
            if end_switch {
                // F = (tau - T) G + F(T): synthetic division by the root T.
                let mut q = [0.0; FCOEF];
                let mut acc = 0.0;
                for i in (1..n).rev() {
                    acc = acc * t + f[i];
                    q[i - 1] = acc;
                }
                f = q;
                n -= 1;
            }
            g[axis] = f;
            len = n;
        }
        let mut sign = segment.posture.eta();
        if end_switch {
            sign = -sign; // tau - T < 0 on (0, T); tau > 0 does not change the sign.
        }
        ThrustAxis {
            g,
            len,
            start_switch,
            end_switch,
            duration: t,
            eta: segment.posture.eta(),
            sign,
            mass,
        }
    }

    /// Like [`ThrustAxis::new`], and checks that each switch knot is a transversal free-fall
    /// crossing: `F` vanishes there (relative to its size on the segment) and `G` does not
    /// (the jerk is not zero). `start_waypoint` is the index of the segment's first waypoint,
    /// used in the error message.
    pub fn checked(
        segment: &Segment,
        mass: f64,
        gravity: f64,
        start_switch: bool,
        end_switch: bool,
        start_waypoint: usize,
    ) -> Result<ThrustAxis, PlanError> {
        let ax = ThrustAxis::new(segment, mass, gravity, start_switch, end_switch);
        if !(start_switch || end_switch) {
            return Ok(ax);
        }
        let t = segment.duration;
        // Scales: max |F| and max |G| over a few instants of the segment.
        let mut f_scale: f64 = 0.0;
        let mut g_scale: f64 = 0.0;
        for i in 0..=16 {
            let tau = t * i as f64 / 16.0;
            f_scale = f_scale.max(norm3(ax.thrust_vector(segment, gravity, tau)));
            g_scale = g_scale.max(norm3(ax.g_at(tau)));
        }
        let ends: [(bool, f64, usize); 2] = [
            (start_switch, 0.0, start_waypoint),
            (end_switch, t, start_waypoint + 1),
        ];
        for (is, tau, wp) in ends {
            if !is {
                continue;
            }
            let f = norm3(ax.thrust_vector(segment, gravity, tau));
            if !(f <= SWITCH_TOLERANCE * f_scale.max(mass * gravity)) {
                return Err(PlanError::Flatness(format!(
                    "posture switch at waypoint {wp}: the thrust |F| = {f:.3e} N is not zero there (free fall not met)"
                )));
            }
            let gn = norm3(ax.g_at(tau));
            if !(gn > SWITCH_TOLERANCE * g_scale) || !gn.is_finite() {
                return Err(PlanError::Flatness(format!(
                    "posture switch at waypoint {wp} is not a transversal free-fall crossing: the jerk vanishes there, so b3 has no limit"
                )));
            }
        }
        Ok(ax)
    }

    /// `G(tau)`.
    #[inline]
    pub fn g_at(&self, tau: f64) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (o, g) in out.iter_mut().zip(self.g.iter()) {
            *o = crate::numerics::poly::horner(&g[..self.len], tau);
        }
        out
    }

    /// The divisor `D(tau)` (1 when the segment has no switch knot).
    #[inline]
    pub fn divisor(&self, tau: f64) -> f64 {
        self.divisor_of(tau)
    }

    /// [`ThrustAxis::divisor`] for any [`Real`] (the intervals of the checks' bounds).
    #[inline]
    pub(crate) fn divisor_of<T: Real>(&self, tau: T) -> T {
        let mut d = T::of(1.0);
        if self.start_switch {
            d = d * tau;
        }
        if self.end_switch {
            d = d * (tau - T::of(self.duration));
        }
        d
    }

    /// The thrust vector `F = m (sigma'' + g e3)` (eq. 5) from the segment itself, N.
    #[inline]
    pub fn thrust_vector(&self, segment: &Segment, gravity: f64, tau: f64) -> [f64; 3] {
        let a = segment.derivative(2, tau);
        [
            self.mass * a[0],
            self.mass * a[1],
            self.mass * (a[2] + gravity),
        ]
    }

    /// `b3` at `tau` (eqs. 6-7 with the exact limit at switch knots).
    #[inline]
    pub fn b3(&self, tau: f64) -> [f64; 3] {
        let g = self.g_at(tau);
        let n = norm3(g);
        if !(n > 0.0) {
            return [0.0, 0.0, self.eta];
        }
        let s = self.sign / n;
        [g[0] * s, g[1] * s, g[2] * s]
    }

    /// Jet of `b3` at `tau` (derivatives `0..N-1`). Where `G = 0` exactly (an interior zero
    /// of `F` that no switch accounts for; the checks report it as zero thrust) `b3` has no
    /// limit; the value `eta e3` with zero derivatives is returned to stay finite.
    #[inline]
    pub fn b3_jet<const N: usize>(&self, tau: f64) -> Vec3J<N> {
        self.b3_jet_and_g_norm(tau).0
    }

    /// [`ThrustAxis::b3_jet`] and `|G(tau)|` (to get `|F| = |D| |G|` without re-evaluating).
    #[inline]
    pub fn b3_jet_and_g_norm<const N: usize>(&self, tau: f64) -> (Vec3J<N>, f64) {
        let g: Vec3J<N> = [
            poly_jet(&self.g[0][..self.len], tau),
            poly_jet(&self.g[1][..self.len], tau),
            poly_jet(&self.g[2][..self.len], tau),
        ];
        self.b3_of_g(g).unwrap_or_else(|| {
            let b3 = [
                Jet::constant(0.0),
                Jet::constant(0.0),
                Jet::constant(self.eta),
            ];
            (b3, 0.0)
        })
    }

    /// `b3 = sign G/|G|` and `|G|` from the jets of `G`, for any [`Real`] (the intervals of
    /// [`crate::flatness::bounds`] run this same code); `None` unless `|G|^2 > 0`.
    #[inline]
    pub(crate) fn b3_of_g<const N: usize, T: Real>(
        &self,
        g: Vec3J<N, T>,
    ) -> Option<(Vec3J<N, T>, T)> {
        let n2 = g[0].c[0] * g[0].c[0] + g[1].c[0] * g[1].c[0] + g[2].c[0] * g[2].c[0];
        if !n2.positive() {
            return None;
        }
        let n = norm(&g);
        let inv = n.recip().scale(self.sign);
        Some(([g[0] * inv, g[1] * inv, g[2] * inv], n.c[0]))
    }

    /// Signed net thrust `f = F . b3 = eta |D| |G|` (N), exactly 0 at a switch knot.
    #[inline]
    pub fn net_thrust(&self, tau: f64) -> f64 {
        self.eta * self.divisor(tau).abs() * norm3(self.g_at(tau))
    }

    /// `|F| = |D| |G|`, N.
    #[inline]
    pub fn thrust_norm(&self, tau: f64) -> f64 {
        self.divisor(tau).abs() * norm3(self.g_at(tau))
    }
}

/// `|v|`.
#[inline]
pub(crate) fn norm3(v: [f64; 3]) -> f64 {
    crate::numerics::vec3::norm(&v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mode::Posture;

    /// Segment whose acceleration is `a(tau) = (tau - r) * (j + tau k)` plus a Taylor shift,
    /// so that F has a root at `tau = r` (free fall) when gravity is compensated.
    fn seg_with_root(r: f64, t: f64, posture: Posture, g: f64) -> Segment {
        // Acceleration polynomial per axis (degree <= 5): a = -g e3 + (tau - r) (j + k tau)
        let j = [0.3, -1.2, 2.0];
        let k = [0.1, 0.4, -0.5];
        let mut coeffs = [[0.0; 8]; 3];
        for ax in 0..3 {
            // a(tau) = -g e3 + j (tau - r) + k tau (tau - r) = (-g e3 - j r) + (j - k r) tau + k tau^2
            let a0 = if ax == 2 { -g } else { 0.0 } - j[ax] * r;
            let a1 = j[ax] - k[ax] * r;
            let a2 = k[ax];
            coeffs[ax][2] = a0 / 2.0;
            coeffs[ax][3] = a1 / 6.0;
            coeffs[ax][4] = a2 / 12.0;
            coeffs[ax][0] = 0.1 * ax as f64;
            coeffs[ax][1] = 0.5;
        }
        Segment {
            start: 0.0,
            duration: t,
            posture,
            coeffs,
        }
    }

    #[test]
    fn limit_at_a_switch_is_the_direction_of_the_jerk() {
        let g = 9.81;
        for posture in [Posture::Plus, Posture::Minus] {
            // switch at the start knot
            let s = seg_with_root(0.0, 1.3, posture, g);
            let ax = ThrustAxis::checked(&s, 0.03, g, true, false, 1).unwrap();
            let b = ax.b3(0.0);
            let jn = norm3([0.3, -1.2, 2.0]);
            let e = posture.eta();
            for i in 0..3 {
                assert!((b[i] - e * [0.3, -1.2, 2.0][i] / jn).abs() < 1e-14);
            }
            // switch at the end knot: F = (tau - T) G, the limit is eta * (-jerk)/|jerk|...
            // F ~ j (tau - T) just before T, so b3 = eta F/|F| -> -eta j/|j|.
            let s = seg_with_root(1.3, 1.3, posture, g);
            let ax = ThrustAxis::checked(&s, 0.03, g, false, true, 0).unwrap();
            let b = ax.b3(1.3);
            let jj = [0.3 + 0.1 * 1.3, -1.2 + 0.4 * 1.3, 2.0 - 0.5 * 1.3];
            let jn = norm3(jj);
            for i in 0..3 {
                assert!((b[i] + e * jj[i] / jn).abs() < 1e-13, "{b:?}");
            }
            // Away from the knot the factorised b3 equals eta F/|F| computed directly.
            for &tau in &[0.2, 0.7, 1.1] {
                let f = ax.thrust_vector(&s, g, tau);
                let n = norm3(f);
                let b = ax.b3(tau);
                for i in 0..3 {
                    assert!((b[i] - e * f[i] / n).abs() < 1e-12);
                }
                assert!((ax.net_thrust(tau) - e * n).abs() < 1e-12 * n);
            }
            assert_eq!(ax.net_thrust(1.3), 0.0);
        }
    }

    #[test]
    fn both_ends_switch() {
        let g = 9.81;
        // a = -g e3 + tau (tau - T) v: F = m tau (tau - T) v.
        let t = 0.9;
        let v = [1.0, -2.0, 0.5];
        let mut coeffs = [[0.0; 8]; 3];
        for ax in 0..3 {
            // a = (-g e3) - T v tau + v tau^2
            coeffs[ax][2] = if ax == 2 { -g / 2.0 } else { 0.0 };
            coeffs[ax][3] = -t * v[ax] / 6.0;
            coeffs[ax][4] = v[ax] / 12.0;
        }
        let s = Segment {
            start: 0.0,
            duration: t,
            posture: Posture::Minus,
            coeffs,
        };
        let ax = ThrustAxis::checked(&s, 0.5, g, true, true, 2).unwrap();
        assert_eq!(ax.len, 4);
        let vn = norm3(v);
        for &tau in &[0.0, 0.3, t] {
            let b = ax.b3(tau);
            // eta = -1, D < 0 inside: b3 = +v/|v|
            for i in 0..3 {
                assert!((b[i] - v[i] / vn).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn non_transversal_switch_is_an_error() {
        let g = 9.81;
        // a = -g e3 + tau^2 v: F and its first derivative vanish at 0.
        let mut coeffs = [[0.0; 8]; 3];
        coeffs[2][2] = -g / 2.0;
        coeffs[0][4] = 1.0 / 12.0;
        let s = Segment {
            start: 0.0,
            duration: 1.0,
            posture: Posture::Plus,
            coeffs,
        };
        let e = ThrustAxis::checked(&s, 0.03, g, true, false, 3).unwrap_err();
        assert!(
            matches!(&e, PlanError::Flatness(m) if m.contains("waypoint 3") && m.contains("transversal")),
            "{e}"
        );
        // and a "switch" where F is not zero at all
        let mut coeffs = [[0.0; 8]; 3];
        coeffs[0][2] = 1.0;
        let s = Segment {
            start: 0.0,
            duration: 1.0,
            posture: Posture::Plus,
            coeffs,
        };
        let e = ThrustAxis::checked(&s, 0.03, g, false, true, 0).unwrap_err();
        assert!(
            matches!(&e, PlanError::Flatness(m) if m.contains("waypoint 1") && m.contains("not zero")),
            "{e}"
        );
    }

    #[test]
    fn b3_jet_matches_finite_differences() {
        let g = 9.81;
        let s = seg_with_root(0.0, 1.3, Posture::Minus, g);
        let ax = ThrustAxis::new(&s, 0.03, g, true, false);
        let tau = 0.4;
        let j: Vec3J<4> = ax.b3_jet(tau);
        let h = 1e-4;
        for i in 0..3 {
            let fd1 = (ax.b3(tau + h)[i] - ax.b3(tau - h)[i]) / (2.0 * h);
            let fd2 = (ax.b3(tau + h)[i] - 2.0 * ax.b3(tau)[i] + ax.b3(tau - h)[i]) / (h * h);
            assert!((j[i].derivative(1) - fd1).abs() < 1e-6);
            assert!((j[i].derivative(2) - fd2).abs() < 1e-4);
        }
        // unit norm to all orders
        let n = crate::numerics::jet::dot(&j, &j);
        assert!((n.c[0] - 1.0).abs() < 1e-15);
        for k in 1..4 {
            assert!(n.c[k].abs() < 1e-12);
        }
    }
}
