//! Flyability and sanity checks of a hybrid trajectory.
//!
//! Definitions (output format `checks`):
//! - the grid is `i / 1000 s` for `i = 0..floor(end * 1000)`, plus the end time, every
//!   waypoint knot (so the free-fall switch instants are always included), and the instants
//!   where `|F|` has a local minimum inside a segment ([`thrust_minima`]);
//! - `max_abs_rotor_speed` = max over the grid and the four rotors of `|s_i|`;
//! - `flyable` = `max_abs_rotor_speed <= vehicle.max_rotor_speed`;
//! - `max_body_rate` = max over the grid of `|w|` (body frame);
//! - `min_thrust_norm_off_switch` = min of `|F| = m |r'' + g e3|` over the grid instants
//!   farther than [`SWITCH_EXCLUSION`] (0.05 s) from every posture-switch instant (where
//!   `|F|` vanishes by construction); if there are no switches, over all grid instants; if
//!   the exclusion removes every instant (a trajectory shorter than about 0.1 s), over all
//!   grid instants.

use crate::flatness::HybridTrajectory;
use crate::flatness::state::rotational;
use crate::flatness::thrust::ThrustAxis;
use crate::flatness::yaw::yaw_jet;
use crate::numerics::poly::sample_times;
use crate::numerics::vec3;

/// The output format's `checks` block.
#[derive(Clone, Debug, PartialEq)]
pub struct Checks {
    /// rad/s, on a grid of at least 1 kHz.
    pub max_abs_rotor_speed: f64,
    /// `max_abs_rotor_speed <= max_rotor_speed`.
    pub flyable: bool,
    /// rad/s, max |omega|.
    pub max_body_rate: f64,
    /// N, min |F| on the grid away from posture switches.
    pub min_thrust_norm_off_switch: f64,
}

/// Rate of the check grid, Hz.
pub(crate) const CHECK_RATE_HZ: f64 = 1000.0;

/// Grid instants closer than this to a posture-switch instant are left out of
/// `min_thrust_norm_off_switch`, s.
pub(crate) const SWITCH_EXCLUSION: f64 = 0.05;

/// The check grid: 1 kHz samples, the end time, the waypoint knots, and the instants where
/// the thrust vector comes closest to zero inside a segment ([`thrust_minima`]), sorted;
/// `axes` are the segments' thrust axes.
fn grid_with(traj: &HybridTrajectory, axes: &[ThrustAxis]) -> Vec<f64> {
    let mut t = sample_times(traj.end_time(), CHECK_RATE_HZ);
    t.extend(traj.knots.iter().copied());
    for (j, axis) in axes.iter().enumerate() {
        let start = traj.knots[j];
        t.extend(thrust_minima(axis).into_iter().map(|tau| start + tau));
    }
    t.sort_by(|a, b| a.total_cmp(b));
    t.dedup();
    t
}

/// Local times, inside the segment, of the local minima of `|G|` (`F = D G`, eq. 5 with the
/// free-fall roots factored out) and a few instants around each.
///
/// Where `F` passes near zero away from a posture switch, `b3 = eta F/|F|` turns fast: the
/// body rate is about `|G'|/|G|` there and peaks in a window of width about `|G|/|G'|`,
/// which a fixed grid can miss entirely (at an exact zero `b3` even flips by 180 degrees).
/// Adding these instants makes the rotor-speed check see the peak; at an exact zero the
/// state is not finite and the trajectory is not flyable.
pub(crate) fn thrust_minima(axis: &ThrustAxis) -> Vec<f64> {
    let n = axis.len;
    // |G|^2 as a polynomial, then its critical points.
    let mut g2 = vec![0.0; 2 * n - 1];
    for g in &axis.g {
        for a in 0..n {
            for b in 0..n {
                g2[a + b] += g[a] * g[b];
            }
        }
    }
    let dg2: Vec<f64> = (1..g2.len()).map(|i| g2[i] * i as f64).collect();
    let norm = |tau: f64| vec3::norm(&axis.g_at(tau));
    let mut out = Vec::new();
    for tc in crate::flatness::charts::real_roots(&dg2, 0.0, axis.duration) {
        if tc <= 0.0 || tc >= axis.duration {
            continue;
        }
        let (here, h0) = (norm(tc), 1e-6 * axis.duration);
        if !(here < norm((tc - h0).max(0.0)) || here < norm((tc + h0).min(axis.duration))) {
            continue; // a maximum or a plateau
        }
        // |G'| at the minimum, by the polynomial derivative.
        let dg: [f64; 3] =
            std::array::from_fn(|i| crate::numerics::poly::eval_derivative(&axis.g[i][..n], 1, tc));
        let slope = vec3::norm(&dg);
        let h = if slope > 0.0 {
            (here / slope).clamp(1e-7, 1e-3)
        } else {
            1e-3
        };
        for k in [-2.0, -1.0, 0.0, 1.0, 2.0] {
            let tau = tc + k * h;
            if tau > 0.0 && tau < axis.duration {
                out.push(tau);
            }
        }
    }
    out
}

/// Running extrema of the checks over grid instants (any visiting order gives the same
/// result: every field is a max or a min).
struct Extrema<'a> {
    traj: &'a HybridTrajectory,
    axes: &'a [ThrustAxis],
    switch_times: Vec<f64>,
    max_s: f64,
    max_w: f64,
    min_f: f64,
    min_all: f64,
    all_finite: bool,
}

impl<'a> Extrema<'a> {
    fn new(traj: &'a HybridTrajectory, axes: &'a [ThrustAxis]) -> Self {
        Extrema {
            traj,
            axes,
            switch_times: traj
                .switch_waypoints
                .iter()
                .map(|&i| traj.knots[i])
                .collect(),
            max_s: 0.0,
            max_w: 0.0,
            min_f: f64::INFINITY,
            min_all: f64::INFINITY,
            all_finite: true,
        }
    }

    /// Takes grid instant `t` into account; returns whether the trajectory is still
    /// flyable there (every rotor speed finite and within the limit).
    fn visit(&mut self, t: f64) -> bool {
        let traj = self.traj;
        let (j, tau) = traj.locate(t);
        let (psi, chart) = yaw_jet::<3>(&traj.yaw, t);
        let r = rotational(&self.axes[j], tau, psi, chart, &traj.vehicle);
        let mut ok = true;
        for s in r.rotor_speeds {
            ok &= s.is_finite() && s.abs() <= traj.vehicle.max_rotor_speed;
            self.all_finite &= s.is_finite();
            self.max_s = self.max_s.max(s.abs());
        }
        let w = r.angular_velocity;
        let wn = vec3::norm(&w);
        self.all_finite &= wn.is_finite();
        self.max_w = self.max_w.max(wn);
        let thrust_norm = self.axes[j].thrust_norm(tau);
        self.min_all = self.min_all.min(thrust_norm);
        // The switch times are sorted (waypoint order) and `t - ts` decreases along them:
        // the first one not more than SWITCH_EXCLUSION before t is the only one that can be
        // within the exclusion (any visiting order; O(log switches) per instant).
        let k = self
            .switch_times
            .partition_point(|&ts| t - ts > SWITCH_EXCLUSION);
        if self
            .switch_times
            .get(k)
            .is_none_or(|&ts| (t - ts).abs() > SWITCH_EXCLUSION)
        {
            self.min_f = self.min_f.min(thrust_norm);
        }
        ok && wn.is_finite()
    }

    fn checks(self) -> Checks {
        let finite = self.all_finite;
        let max_s = if finite { self.max_s } else { f64::INFINITY };
        Checks {
            max_abs_rotor_speed: max_s,
            flyable: finite && max_s <= self.traj.vehicle.max_rotor_speed,
            max_body_rate: if finite { self.max_w } else { f64::INFINITY },
            min_thrust_norm_off_switch: if self.min_f.is_finite() {
                self.min_f
            } else {
                self.min_all
            },
        }
    }
}

fn thrust_axes(traj: &HybridTrajectory) -> Vec<ThrustAxis> {
    (0..traj.segments.len())
        .map(|j| traj.thrust_axis(j))
        .collect()
}

/// Evaluates the checks of `traj` on the check grid ([`grid_with`]), every instant in time order (the dense
/// reference of [`evaluate_if_flyable`]).
pub(crate) fn evaluate(traj: &HybridTrajectory) -> Checks {
    let axes = thrust_axes(traj);
    let mut ext = Extrema::new(traj, &axes);
    for t in grid_with(traj, &axes) {
        ext.visit(t);
    }
    ext.checks()
}

/// Grid instants visited first by [`evaluate_if_flyable`]: one in this many.
pub(crate) const COARSE_STRIDE: usize = 16;

/// The checks of `traj` when it is flyable, `None` when it is not, with the verdict and
/// every value of [`evaluate`] (the same grid, the same evaluation of each instant), but
/// stopping at the first instant where a rotor speed exceeds `max_rotor_speed` or is not
/// finite. Instants are visited where a violation is likeliest first: the thrust minima
/// inside segments (where `|F|` comes near zero and the body rate peaks), then every
/// [`COARSE_STRIDE`]-th grid instant, then the rest. A flyable trajectory is evaluated at
/// every instant (its values are reported); a rejected one usually after a few.
pub(crate) fn evaluate_if_flyable(traj: &HybridTrajectory) -> Option<Checks> {
    let axes = thrust_axes(traj);
    let mut ext = Extrema::new(traj, &axes);
    for (j, axis) in axes.iter().enumerate() {
        // Grid instants too (visiting one twice does not change an extremum).
        for tau in thrust_minima(axis) {
            if !ext.visit(traj.knots[j] + tau) {
                return None;
            }
        }
    }
    let grid = grid_with(traj, &axes);
    let coarse = grid.iter().step_by(COARSE_STRIDE);
    let rest = grid
        .iter()
        .enumerate()
        .filter(|(i, _)| i % COARSE_STRIDE != 0)
        .map(|(_, t)| t);
    for &t in coarse.chain(rest) {
        if !ext.visit(t) {
            return None;
        }
    }
    let checks = ext.checks();
    checks.flyable.then_some(checks)
}
