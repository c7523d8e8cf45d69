//! Flyability and sanity checks of a hybrid trajectory.
//!
//! Definitions (output format `checks`):
//! - the grid is `i / 1000 s` for `i = 0..floor(end * 1000)`, plus the end time and every
//!   waypoint knot (so the free-fall switch instants are always included);
//! - `max_abs_rotor_speed` = max over the grid and the four rotors of `|s_i|`;
//! - `flyable` = `max_abs_rotor_speed <= vehicle.max_rotor_speed`;
//! - `max_body_rate` = max over the grid of `|w|` (body frame);
//! - `min_thrust_norm_off_switch` = min of `|F| = m |r'' + g e3|` over the grid instants
//!   farther than [`SWITCH_EXCLUSION`] (0.05 s) from every posture-switch instant (where
//!   `|F|` vanishes by construction); if there are no switches, over all grid instants; if
//!   the exclusion removes every instant (a trajectory shorter than about 0.1 s), over all
//!   grid instants.
// Index loops mirror the formulas; `!(x > y)` is deliberate (true for NaN).
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use crate::hybrid::HybridTrajectory;
use crate::poly::sample_times;
use crate::state::rotational;
use crate::thrust::ThrustAxis;
use crate::yaw::yaw_jet;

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
pub const CHECK_RATE_HZ: f64 = 1000.0;

/// Grid instants closer than this to a posture-switch instant are left out of
/// `min_thrust_norm_off_switch`, s.
pub const SWITCH_EXCLUSION: f64 = 0.05;

/// The check grid: 1 kHz samples, the end time and the waypoint knots, sorted.
pub fn check_grid(traj: &HybridTrajectory) -> Vec<f64> {
    let mut t = sample_times(traj.end_time(), CHECK_RATE_HZ);
    t.extend(traj.knots.iter().copied());
    t.sort_by(|a, b| a.total_cmp(b));
    t.dedup();
    t
}

/// Evaluates the checks of `traj` on [`check_grid`].
pub fn evaluate(traj: &HybridTrajectory) -> Checks {
    let axes: Vec<ThrustAxis> = (0..traj.segments.len())
        .map(|j| traj.thrust_axis(j))
        .collect();
    let switch_times: Vec<f64> = traj
        .switch_waypoints
        .iter()
        .map(|&i| traj.knots[i])
        .collect();
    let mut max_s: f64 = 0.0;
    let mut max_w: f64 = 0.0;
    let mut min_f = f64::INFINITY;
    let mut min_all = f64::INFINITY;
    let mut all_finite = true;
    for t in check_grid(traj) {
        let (j, tau) = traj.locate(t);
        let (psi, chart) = yaw_jet::<3>(&traj.yaw, t);
        let r = rotational(&axes[j], tau, psi, chart, &traj.vehicle);
        for s in r.rotor_speeds {
            all_finite &= s.is_finite();
            max_s = max_s.max(s.abs());
        }
        let w = r.angular_velocity;
        let wn = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        all_finite &= wn.is_finite();
        max_w = max_w.max(wn);
        let thrust_norm = axes[j].thrust_norm(tau);
        min_all = min_all.min(thrust_norm);
        if switch_times
            .iter()
            .all(|&ts| (t - ts).abs() > SWITCH_EXCLUSION)
        {
            min_f = min_f.min(thrust_norm);
        }
    }
    if !all_finite {
        max_s = f64::INFINITY;
    }
    Checks {
        max_abs_rotor_speed: max_s,
        flyable: all_finite && max_s <= traj.vehicle.max_rotor_speed,
        max_body_rate: if all_finite { max_w } else { f64::INFINITY },
        min_thrust_norm_off_switch: if min_f.is_finite() { min_f } else { min_all },
    }
}
