//! Full state and inputs from the flat outputs: attitude (eqs. 8-12), body rates and
//! accelerations, thrust, moments (eq. 2) and signed rotor speeds (eq. 3, errata 2).
//!
//! Everything is computed with second-order jets (exact derivatives, no finite differences):
//! `b3` from [`ThrustAxis::b3_jet`], `psi` from the yaw piece, then
//! `q = q_abc,chart(b3) (x) q_psi(psi)` (Hamilton, body to world) and
//!
//! ```text
//!     w  = 2 vec(conj(q) (x) q')          (q' = q (x) [0, w] / 2)
//!     w' = 2 vec(conj(q) (x) q'')         (conj(q') (x) q' is real)
//!     m  = I w' + w x I w                 (eq. 2)
//!     f  = F . b3 = eta |F|               (signed; 0 at a posture switch)
//! ```
//!
//! and the rotor speeds from the inverse of the allocation `A` (spec; errata 2):
//! `S13 = (f/kf + m3/km)/2`, `S24 = (f/kf - m3/km)/2`, `u1 = (S13 - m2/(kf L))/2`,
//! `u3 = (S13 + m2/(kf L))/2`, `u2 = (S24 + m1/(kf L))/2`, `u4 = (S24 - m1/(kf L))/2`,
//! `s_i = sgn(u_i) sqrt(|u_i|)`.

use crate::flatness::thrust::ThrustAxis;
use crate::model::mode::{Chart, Mode};
use crate::model::problem::Vehicle;
use crate::numerics::jet::{Jet, QuatJ, Real, Vec3J, poly_jet};
use crate::numerics::poly::Segment;

/// Everything the output format samples at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// s.
    pub t: f64,
    /// Hybrid mode.
    pub mode: Mode,
    /// m.
    pub position: [f64; 3],
    /// m/s.
    pub velocity: [f64; 3],
    /// m/s^2.
    pub acceleration: [f64; 3],
    /// m/s^3.
    pub jerk: [f64; 3],
    /// m/s^4.
    pub snap: [f64; 3],
    /// rad, chart-local.
    pub yaw: f64,
    /// [w, x, y, z], Hamilton, body to world.
    pub quaternion: [f64; 4],
    /// rad/s, body frame.
    pub angular_velocity: [f64; 3],
    /// rad/s^2, body frame.
    pub angular_acceleration: [f64; 3],
    /// N, signed net thrust f.
    pub thrust: f64,
    /// N m, body moments.
    pub moments: [f64; 3],
    /// rad/s, signed rotor speeds.
    pub rotor_speeds: [f64; 4],
}

/// The Hopf-chart map `q_abc` (eq. 10 corrected by errata 1, eq. 11) on jets.
/// N: `[1+c, -b, a, 0] / sqrt(2(1+c))`; S: `[-b, 1-c, 0, a] / sqrt(2(1-c))`.
#[inline]
pub(crate) fn q_abc<const N: usize, T: Real>(b3: &Vec3J<N, T>, chart: Chart) -> QuatJ<N, T> {
    let [a, b, c] = *b3;
    let zero = Jet::constant(T::of(0.0));
    match chart {
        Chart::N => {
            let w = c + 1.0;
            let s = (w * 2.0).sqrt().recip();
            [w * s, -(b * s), a * s, zero]
        }
        Chart::S => {
            let w = -c + 1.0;
            let s = (w * 2.0).sqrt().recip();
            [-(b * s), w * s, zero, a * s]
        }
    }
}

/// `q = q_abc,chart(b3) (x) q_psi(psi)` (eqs. 8-9) on jets.
#[inline]
pub(crate) fn attitude<const N: usize, T: Real>(
    b3: &Vec3J<N, T>,
    psi: Jet<N, T>,
    chart: Chart,
) -> QuatJ<N, T> {
    // q_psi has only w and z parts: the product simplifies.
    let p = q_abc(b3, chart);
    let (s, c) = (psi * 0.5).sin_cos();
    [
        p[0] * c - p[3] * s,
        p[1] * c + p[2] * s,
        p[2] * c - p[1] * s,
        p[0] * s + p[3] * c,
    ]
}

/// Body angular velocity and acceleration from a second-order jet of the attitude:
/// `w = 2 vec(conj(q) q')`, `w' = 2 vec(conj(q) q'')`.
#[inline]
pub(crate) fn body_rates<T: Real>(q: &QuatJ<3, T>) -> ([T; 3], [T; 3]) {
    // q' = c[1], q'' = 2 c[2] (normalised Taylor coefficients).
    let two = T::of(2.0);
    let q0 = [q[0].c[0], q[1].c[0], q[2].c[0], q[3].c[0]];
    let q1 = [q[0].c[1], q[1].c[1], q[2].c[1], q[3].c[1]];
    let q2 = [
        two * q[0].c[2],
        two * q[1].c[2],
        two * q[2].c[2],
        two * q[3].c[2],
    ];
    let w = qvec_conj_mul(q0, q1);
    let dw = qvec_conj_mul(q0, q2);
    (
        [two * w[0], two * w[1], two * w[2]],
        [two * dw[0], two * dw[1], two * dw[2]],
    )
}

/// Vector part of `conj(p) (x) r`.
#[inline]
fn qvec_conj_mul<T: Real>(p: [T; 4], r: [T; 4]) -> [T; 3] {
    let [pw, px, py, pz] = p;
    let [rw, rx, ry, rz] = r;
    // conj(p) = [pw, -px, -py, -pz]
    [
        pw * rx - px * rw - py * rz + pz * ry,
        pw * ry + px * rz - py * rw - pz * rx,
        pw * rz - px * ry + py * rx - pz * rw,
    ]
}

/// Moments `m = I w' + w x I w` (eq. 2), body frame, N m.
#[inline]
pub(crate) fn moments<T: Real>(inertia: [f64; 3], w: [T; 3], dw: [T; 3]) -> [T; 3] {
    let i = inertia.map(T::of);
    let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
    [
        i[0] * dw[0] + w[1] * iw[2] - w[2] * iw[1],
        i[1] * dw[1] + w[2] * iw[0] - w[0] * iw[2],
        i[2] * dw[2] + w[0] * iw[1] - w[1] * iw[0],
    ]
}

/// Signed rotor speeds from the net thrust and moments (inverse of the spec's allocation).
#[inline]
pub(crate) fn rotor_speeds<T: Real>(vehicle: &Vehicle, f: T, m: [T; 3]) -> [T; 4] {
    FlyabilityConstants::new(vehicle).rotor_speeds(f, m)
}

/// The allocation of the spec, `[m1, m2, m3, f] = A [sgn(s_i) s_i^2]`.
pub(crate) fn allocate(vehicle: &Vehicle, s: [f64; 4]) -> ([f64; 3], f64) {
    let kf = vehicle.k_f;
    let kfl = kf * vehicle.arm_length;
    let km = vehicle.k_m;
    let u = s.map(|si| si * si.abs());
    (
        [
            kfl * (u[1] - u[3]),
            kfl * (u[2] - u[0]),
            km * (u[0] - u[1] + u[2] - u[3]),
        ],
        kf * (u[0] + u[1] + u[2] + u[3]),
    )
}

/// The rotational part of a state: what the flyability check needs. `T` is `f64`, or the
/// intervals of the checks' block bounds (then each field is an enclosure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotational<T = f64> {
    /// [w, x, y, z].
    pub quaternion: [T; 4],
    /// rad/s, body.
    pub angular_velocity: [T; 3],
    /// rad/s^2, body.
    pub angular_acceleration: [T; 3],
    /// N, signed.
    pub thrust: T,
    /// N m.
    pub moments: [T; 3],
    /// rad/s, signed.
    pub rotor_speeds: [T; 4],
}

/// Attitude, rates, thrust, moments and rotor speeds at local time `tau` of a segment with
/// thrust axis `axis`, given the second-order yaw jet and its chart.
#[inline]
pub(crate) fn rotational(
    axis: &ThrustAxis,
    tau: f64,
    psi: Jet<3>,
    chart: Chart,
    vehicle: &Vehicle,
) -> Rotational {
    let (b3, g_norm) = axis.b3_jet_and_g_norm::<3>(tau);
    rotational_of(axis, b3, g_norm, tau, psi, chart, vehicle)
}

/// The body of [`rotational`] for any [`Real`] (`f64`, or the intervals of
/// [`crate::flatness::bounds`], which run this very code to enclose its `f64` results),
/// from the `b3` jet and `|G|` at local time `tau`.
#[inline]
pub(crate) fn rotational_of<T: Real>(
    axis: &ThrustAxis,
    b3: Vec3J<3, T>,
    g_norm: T,
    tau: T,
    psi: Jet<3, T>,
    chart: Chart,
    vehicle: &Vehicle,
) -> Rotational<T> {
    let q = attitude(&b3, psi, chart);
    let (w, dw) = body_rates(&q);
    let m = moments(vehicle.inertia, w, dw);
    // f = F . b3 = eta |D| |G| (eq. 1 with b3 = eta sgn(D) G/|G|), exactly 0 at a switch.
    let f = T::of(axis.eta) * axis.divisor_of(tau).abs() * g_norm;
    Rotational {
        quaternion: [q[0].c[0], q[1].c[0], q[2].c[0], q[3].c[0]],
        angular_velocity: w,
        angular_acceleration: dw,
        thrust: f,
        moments: m,
        rotor_speeds: rotor_speeds(vehicle, f, m),
    }
}

/// The yaw half-angle `psi/2` of [`attitude`] through its sine and cosine jets, for
/// [`flyability_values`]: per instant, or once for a yaw piece that is constant (every
/// coefficient above the first zero: the planar trajectories), whose jets are constants.
#[derive(Clone, Copy, Debug)]
pub(crate) enum HalfYaw<T = f64> {
    /// `(psi/2).sin_cos()` of the instant's yaw jet.
    Varying(Jet<3, T>, Jet<3, T>),
    /// `sin` and `cos` of `psi/2` for a constant yaw (derivative terms zero).
    Constant(T, T),
}

impl HalfYaw {
    /// The half-yaw jets of `psi`, as [`attitude`] forms them.
    #[inline]
    pub(crate) fn of(psi: Jet<3>) -> HalfYaw {
        let (s, c) = (psi * 0.5).sin_cos();
        HalfYaw::Varying(s, c)
    }

    /// The half-yaw of a constant yaw `psi`: the values of [`HalfYaw::of`] on its jet.
    pub(crate) fn constant(psi: f64) -> HalfYaw {
        let (s, c) = (Jet::<3>::constant(psi) * 0.5).sin_cos();
        HalfYaw::Constant(s.c[0], c.c[0])
    }

    /// Two instants' half-yaws as one of [`Pair`]s.
    #[inline]
    fn pair(a: HalfYaw, b: HalfYaw) -> HalfYaw<Pair> {
        let jets = |h: HalfYaw| match h {
            HalfYaw::Varying(s, c) => (s, c),
            HalfYaw::Constant(s, c) => (Jet::constant(s), Jet::constant(c)),
        };
        match (a, b) {
            (HalfYaw::Constant(s0, c0), HalfYaw::Constant(s1, c1)) => {
                HalfYaw::Constant(Pair::new(s0, s1), Pair::new(c0, c1))
            }
            _ => {
                let ((s0, c0), (s1, c1)) = (jets(a), jets(b));
                HalfYaw::Varying(Jet::pair(s0, s1), Jet::pair(c0, c1))
            }
        }
    }
}

/// Constants of [`rotor_speeds`] and [`moments`], computed once per trajectory instead of at
/// every instant (the same operations on the same numbers, so the same bits).
#[derive(Clone, Copy, Debug)]
pub(crate) struct FlyabilityConstants {
    ikf: f64,
    ikfl: f64,
    k_m: f64,
    inertia: [f64; 3],
}

impl FlyabilityConstants {
    pub(crate) fn new(vehicle: &Vehicle) -> Self {
        let ikf = 1.0 / vehicle.k_f;
        FlyabilityConstants {
            ikf,
            ikfl: ikf / vehicle.arm_length,
            k_m: vehicle.k_m,
            inertia: vehicle.inertia,
        }
    }

    /// Signed rotor speeds from the net thrust and moments: the inverse of [`allocate`].
    #[inline]
    pub(crate) fn rotor_speeds<T: Real>(&self, f: T, m: [T; 3]) -> [T; 4] {
        let half = T::of(0.5);
        let f_kf = f * T::of(self.ikf);
        let m3_km = m[2] / T::of(self.k_m);
        let s13 = half * (f_kf + m3_km);
        let s24 = half * (f_kf - m3_km);
        let ikfl = T::of(self.ikfl);
        let (m1, m2) = (m[0] * ikfl, m[1] * ikfl);
        let u = [
            half * (s13 - m2),
            half * (s24 + m1),
            half * (s13 + m2),
            half * (s24 - m1),
        ];
        u.map(T::signed_sqrt)
    }
}

/// What the flyability checks read at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FlyabilityValues<T = f64> {
    /// rad/s, signed (as [`Rotational::rotor_speeds`]).
    pub(crate) rotor_speeds: [T; 4],
    /// rad/s, body (as [`Rotational::angular_velocity`]).
    pub(crate) angular_velocity: [T; 3],
    /// `|F|`, N (as [`ThrustAxis::thrust_norm`]).
    pub(crate) thrust_norm: T,
}

/// The jets of `G` at `tau` (as [`ThrustAxis::b3_jet_and_g_norm`] forms them).
#[inline(always)]
fn g_jets(axis: &ThrustAxis, tau: f64) -> Vec3J<3> {
    let n = axis.len;
    [
        poly_jet(&axis.g[0][..n], tau),
        poly_jet(&axis.g[1][..n], tau),
        poly_jet(&axis.g[2][..n], tau),
    ]
}

/// The checks' per-instant kernel: rotor speeds, body rate and `|F|` at local time `tau`,
/// with the same values as [`rotational`] and [`ThrustAxis::thrust_norm`] (every non-zero
/// intermediate bit for bit; a zero may differ in sign, which no magnitude the checks read
/// can see, since no division follows the attitude), computing less:
/// - the jets of `b3` and `|G|` once: `|F| = |D| |G|` is the value `thrust_norm` computes
///   (`horner` is the first pass of `poly_jet`, and the jet dot product's value is the
///   `f64` dot product), and `f = eta |F|`;
/// - the chart map's zero component (`z` in N, `y` in S) is not multiplied through the
///   attitude product (its products are `+0`);
/// - a constant yaw's half-angle jets are constants ([`HalfYaw::Constant`]): the attitude
///   product is four scalings instead of eight jet products, and no `sin_cos` per instant;
/// - the allocation's constant quotients come from [`FlyabilityConstants`].
#[inline(always)]
pub(crate) fn flyability_values(
    axis: &ThrustAxis,
    tau: f64,
    yaw: HalfYaw,
    chart: Chart,
    k: &FlyabilityConstants,
) -> FlyabilityValues {
    match axis.b3_of_g(g_jets(axis, tau)) {
        Some((b3, g_norm)) => flyability_of(axis, tau, b3, g_norm, yaw, chart, k),
        // `G = 0` (or not a number): the value `b3_jet_and_g_norm` substitutes.
        None => {
            let b3 = [
                Jet::constant(0.0),
                Jet::constant(0.0),
                Jet::constant(axis.eta),
            ];
            FlyabilityValues {
                thrust_norm: axis.thrust_norm(tau),
                ..flyability_of(axis, tau, b3, 0.0, yaw, chart, k)
            }
        }
    }
}

/// [`flyability_values`] at two instants at once, lane by lane on [`Pair`]s (the same
/// operations on each lane, so the same bits); `None` when `|G|^2 > 0` does not hold at both
/// (then evaluate them one by one).
#[inline(always)]
pub(crate) fn flyability_values_pair(
    axis: &ThrustAxis,
    tau: [f64; 2],
    yaw: [HalfYaw; 2],
    chart: Chart,
    k: &FlyabilityConstants,
) -> Option<[FlyabilityValues; 2]> {
    let (ga, gb) = (g_jets(axis, tau[0]), g_jets(axis, tau[1]));
    let g: Vec3J<3, Pair> = std::array::from_fn(|i| Jet::pair(ga[i], gb[i]));
    let (b3, g_norm) = axis.b3_of_g(g)?;
    let yaw = HalfYaw::pair(yaw[0], yaw[1]);
    let v = flyability_of(axis, Pair::new(tau[0], tau[1]), b3, g_norm, yaw, chart, k);
    let lane = |l: usize| FlyabilityValues {
        rotor_speeds: v.rotor_speeds.map(|x| x.lanes()[l]),
        angular_velocity: v.angular_velocity.map(|x| x.lanes()[l]),
        thrust_norm: v.thrust_norm.lanes()[l],
    };
    Some([lane(0), lane(1)])
}

/// The body of [`flyability_values`] from the `b3` jets and `|G|`, for `f64` or [`Pair`].
#[inline(always)]
fn flyability_of<T: Real>(
    axis: &ThrustAxis,
    tau: T,
    b3: Vec3J<3, T>,
    g_norm: T,
    yaw: HalfYaw<T>,
    chart: Chart,
    k: &FlyabilityConstants,
) -> FlyabilityValues<T> {
    let d = axis.divisor_of(tau).abs();
    let p = q_abc(&b3, chart);
    let scaled = |a: Jet<3, T>, x: T, b: Jet<3, T>, y: T, minus: bool| Jet {
        c: std::array::from_fn(|i| {
            if minus {
                a.c[i] * x - b.c[i] * y
            } else {
                a.c[i] * x + b.c[i] * y
            }
        }),
    };
    let times = |a: Jet<3, T>, x: T| Jet {
        c: a.c.map(|ai| ai * x),
    };
    // `attitude` without the zero component's products.
    let q: QuatJ<3, T> = match (yaw, chart) {
        (HalfYaw::Varying(s, c), Chart::N) => {
            [p[0] * c, p[1] * c + p[2] * s, p[2] * c - p[1] * s, p[0] * s]
        }
        (HalfYaw::Varying(s, c), Chart::S) => [
            p[0] * c - p[3] * s,
            p[1] * c,
            -(p[1] * s),
            p[0] * s + p[3] * c,
        ],
        (HalfYaw::Constant(s, c), Chart::N) => [
            times(p[0], c),
            scaled(p[1], c, p[2], s, false),
            scaled(p[2], c, p[1], s, true),
            times(p[0], s),
        ],
        (HalfYaw::Constant(s, c), Chart::S) => [
            scaled(p[0], c, p[3], s, true),
            times(p[1], c),
            -times(p[1], s),
            scaled(p[0], s, p[3], c, false),
        ],
    };
    let (w, dw) = body_rates(&q);
    let m = moments(k.inertia, w, dw);
    let f = T::of(axis.eta) * d * g_norm;
    FlyabilityValues {
        rotor_speeds: k.rotor_speeds(f, m),
        angular_velocity: w,
        thrust_norm: d * g_norm,
    }
}

impl Jet<3> {
    /// Two jets as one of [`Pair`]s (`a` in lane 0).
    #[inline]
    fn pair(a: Jet<3>, b: Jet<3>) -> Jet<3, Pair> {
        Jet {
            c: std::array::from_fn(|i| Pair::new(a.c[i], b.c[i])),
        }
    }
}

pub(crate) use pair::Pair;

/// Two `f64` lanes with lane-wise operations (each lane is exactly the `f64` result):
/// [`flyability_values_pair`] evaluates two instants at once, which the compiler maps to
/// two-lane vector instructions where it can.
mod pair {
    use crate::numerics::jet::Real;
    use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Pair([f64; 2]);

    impl Pair {
        #[inline(always)]
        pub(crate) fn new(a: f64, b: f64) -> Pair {
            Pair([a, b])
        }

        #[inline(always)]
        pub(crate) fn lanes(self) -> [f64; 2] {
            self.0
        }

        #[inline(always)]
        fn map(self, f: impl Fn(f64) -> f64) -> Pair {
            Pair(self.0.map(f))
        }

        #[inline(always)]
        fn zip(self, o: Pair, f: impl Fn(f64, f64) -> f64) -> Pair {
            Pair([f(self.0[0], o.0[0]), f(self.0[1], o.0[1])])
        }
    }

    macro_rules! lanewise {
        ($tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt) => {
            impl $tr for Pair {
                type Output = Pair;
                #[inline(always)]
                fn $f(self, o: Pair) -> Pair {
                    self.zip(o, |a, b| a $op b)
                }
            }
            impl $tra for Pair {
                #[inline(always)]
                fn $fa(&mut self, o: Pair) {
                    *self = self.zip(o, |a, b| a $op b);
                }
            }
        };
    }
    lanewise!(Add, add, AddAssign, add_assign, +);
    lanewise!(Sub, sub, SubAssign, sub_assign, -);

    impl Mul for Pair {
        type Output = Pair;
        #[inline(always)]
        fn mul(self, o: Pair) -> Pair {
            self.zip(o, |a, b| a * b)
        }
    }

    impl Div for Pair {
        type Output = Pair;
        #[inline(always)]
        fn div(self, o: Pair) -> Pair {
            self.zip(o, |a, b| a / b)
        }
    }

    impl Neg for Pair {
        type Output = Pair;
        #[inline(always)]
        fn neg(self) -> Pair {
            self.map(|a| -a)
        }
    }

    impl Real for Pair {
        #[inline(always)]
        fn of(x: f64) -> Pair {
            Pair([x, x])
        }
        #[inline(always)]
        fn sqrt(self) -> Pair {
            self.map(f64::sqrt)
        }
        #[inline(always)]
        fn sin_cos(self) -> (Pair, Pair) {
            let [(sa, ca), (sb, cb)] = self.0.map(f64::sin_cos);
            (Pair([sa, sb]), Pair([ca, cb]))
        }
        #[inline(always)]
        fn abs(self) -> Pair {
            self.map(f64::abs)
        }
        #[inline(always)]
        fn signed_sqrt(self) -> Pair {
            self.map(Real::signed_sqrt)
        }
        #[inline(always)]
        fn positive(self) -> bool {
            self.0[0] > 0.0 && self.0[1] > 0.0
        }
    }
}

/// The full state at global time `t` on `segment` (local time `tau`), chart and yaw jet given.
pub(crate) fn full_state(
    t: f64,
    segment: &Segment,
    axis: &ThrustAxis,
    tau: f64,
    psi: Jet<3>,
    chart: Chart,
    vehicle: &Vehicle,
) -> State {
    let r = rotational(axis, tau, psi, chart, vehicle);
    // One Taylor shift per axis gives derivatives 0..4.
    let d: [[f64; 5]; 3] =
        std::array::from_fn(|ax| poly_jet::<5>(&segment.coeffs[ax], tau).derivatives());
    let pick = |k: usize| [d[0][k], d[1][k], d[2][k]];
    State {
        t,
        mode: Mode {
            posture: segment.posture,
            chart,
        },
        position: pick(0),
        velocity: pick(1),
        acceleration: pick(2),
        jerk: pick(3),
        snap: pick(4),
        yaw: psi.c[0],
        quaternion: r.quaternion,
        angular_velocity: r.angular_velocity,
        angular_acceleration: r.angular_acceleration,
        thrust: r.thrust,
        moments: r.moments,
        rotor_speeds: r.rotor_speeds,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::quat::rotate;
    use crate::test_util::Rng;

    fn unit(rng: &mut Rng) -> [f64; 3] {
        loop {
            let v = rng.vec3(1.0);
            let n = crate::numerics::vec3::norm(&v);
            if n > 0.1 && n < 1.0 {
                return [v[0] / n, v[1] / n, v[2] / n];
            }
        }
    }

    fn consts(v: [f64; 3]) -> Vec3J<1> {
        v.map(Jet::constant)
    }

    #[test]
    fn charts_map_e3_to_b3_and_differ_by_the_yaw_reset() {
        let mut rng = Rng(7);
        for _ in 0..200 {
            let b3 = unit(&mut rng);
            let psi = 6.0 * rng.next() - 3.0;
            let jet = consts(b3);
            let qn = crate::numerics::jet::values(&attitude(&jet, Jet::constant(psi), Chart::N));
            let reset = 2.0 * b3[0].atan2(b3[1]);
            let qs =
                crate::numerics::jet::values(&attitude(&jet, Jet::constant(psi + reset), Chart::S));
            for q in [qn, qs] {
                let r = rotate(q, [0.0, 0.0, 1.0]);
                for i in 0..3 {
                    assert!((r[i] - b3[i]).abs() < 1e-12, "R(q) e3 != b3");
                }
            }
            // errata check: equal up to sign
            let same = (0..4).all(|i| (qn[i] - qs[i]).abs() < 1e-12);
            let opp = (0..4).all(|i| (qn[i] + qs[i]).abs() < 1e-12);
            assert!(same || opp, "reset (16) fails: {qn:?} {qs:?} b3 {b3:?}");
            // the other sign of the reset does not work (unless the reset is ~0 mod 2 pi)
            let qs_wrong =
                crate::numerics::jet::values(&attitude(&jet, Jet::constant(psi - reset), Chart::S));
            let sw = (0..4).all(|i| (qn[i] - qs_wrong[i]).abs() < 1e-6);
            let ow = (0..4).all(|i| (qn[i] + qs_wrong[i]).abs() < 1e-6);
            if (reset.sin()).abs() > 1e-3 {
                assert!(!(sw || ow));
            }
        }
    }

    #[test]
    fn printed_north_chart_is_wrong() {
        // The transcription [1+c, a, -b, 0]/sqrt(2(1+c)) does not map e3 to b3 (errata 1).
        let b3: [f64; 3] = [0.48, 0.6, 0.64];
        let c = b3[2];
        let s = (2.0 * (1.0 + c)).sqrt();
        let q = [(1.0 + c) / s, b3[0] / s, -b3[1] / s, 0.0];
        let r = rotate(q, [0.0, 0.0, 1.0]);
        assert!((r[0] - b3[0]).abs() > 0.1 || (r[1] - b3[1]).abs() > 0.1);
    }

    #[test]
    fn allocation_inverse_reproduces_thrust_and_moments() {
        let v = Vehicle::crazyflie2();
        let mut rng = Rng(3);
        for _ in 0..100 {
            let f = 0.6 * rng.next() - 0.3;
            let m = [
                1e-3 * (rng.next() - 0.5),
                1e-3 * (rng.next() - 0.5),
                1e-4 * (rng.next() - 0.5),
            ];
            let s = rotor_speeds(&v, f, m);
            let (m2, f2) = allocate(&v, s);
            assert!((f2 - f).abs() < 1e-12 * (1.0 + f.abs()) + 1e-15);
            for i in 0..3 {
                assert!((m2[i] - m[i]).abs() < 1e-12 * m[i].abs().max(1e-6));
            }
        }
        // hover: all four rotors equal, positive
        let s = rotor_speeds(&v, v.mass * 9.81, [0.0; 3]);
        let e = (v.mass * 9.81 / (4.0 * v.k_f)).sqrt();
        for si in s {
            assert!((si - e).abs() < 1e-9 * e);
        }
        // inverted: negative
        let s = rotor_speeds(&v, -v.mass * 9.81, [0.0; 3]);
        assert!(s.iter().all(|&x| (x + e).abs() < 1e-9 * e));
    }

    #[test]
    fn body_rates_match_finite_differences_of_the_attitude() {
        // b3(t) and psi(t) explicit smooth functions; compare w, w' with FD of q(t).
        let b3_at = |t: f64| -> Vec3J<3> {
            let x = Jet::<3>::variable(t);
            let a = (x * 1.3).sin();
            let b = (x * 0.7 + 0.2).cos() * 0.8;
            let c = x * 0.5 - 0.9; // passes through -1 < c < 1 region
            let n = (a * a + b * b + c * c).sqrt();
            [a / n, b / n, c / n]
        };
        let psi_at = |t: f64| Jet::<3>::variable(t) * 0.9 + 0.3;
        for chart in [Chart::N, Chart::S] {
            for &t in &[0.3, 1.1, 2.2] {
                let q = attitude(&b3_at(t), psi_at(t), chart);
                let (w, dw) = body_rates(&q);
                let h = 1e-4;
                let qv =
                    |t: f64| crate::numerics::jet::values(&attitude(&b3_at(t), psi_at(t), chart));
                let (qm, q0, qp) = (qv(t - h), qv(t), qv(t + h));
                let dq: Vec<f64> = (0..4).map(|i| (qp[i] - qm[i]) / (2.0 * h)).collect();
                let wfd = qvec_conj_mul(q0, [dq[0], dq[1], dq[2], dq[3]]).map(|x| 2.0 * x);
                for i in 0..3 {
                    assert!((w[i] - wfd[i]).abs() < 1e-6, "{chart:?} w {w:?} {wfd:?}");
                }
                // w' vs FD of w
                let wv = |t: f64| body_rates(&attitude(&b3_at(t), psi_at(t), chart)).0;
                let (wm, wp) = (wv(t - h), wv(t + h));
                for i in 0..3 {
                    let fd = (wp[i] - wm[i]) / (2.0 * h);
                    assert!(
                        (dw[i] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{chart:?} dw {dw:?} {fd} {i} t {t}"
                    );
                }
            }
        }
    }
}
