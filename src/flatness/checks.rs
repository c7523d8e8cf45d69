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
//!
//! The grid is never stored: it is walked span by span (a span: one segment and one yaw
//! piece, on which the state is one formula), the 1 kHz instants by index and the few
//! others (knots, thrust minima) from a sorted list, so memory does not grow with the
//! duration. [`evaluate`] and [`evaluate_if_flyable`] skip blocks of instants whose rigorous
//! bounds ([`crate::flatness::bounds`]) show that they cannot change any extremum (and so
//! cannot exceed the rotor-speed limit unless an evaluated instant already does), and
//! evaluate the rest instant by instant: the same values as `evaluate_dense`, which
//! evaluates every instant. Instants are evaluated by the checks' kernel
//! ([`crate::flatness::state::flyability_values`], two at a time inside a block), whose
//! values are those of the generic state code.

use crate::flatness::HybridTrajectory;
use crate::flatness::bounds::block_bounds;
use crate::flatness::state::{
    FlyabilityConstants, HalfYaw, flyability_values, flyability_values_pair,
};
use crate::flatness::thrust::ThrustAxis;
use crate::flatness::yaw::piece_index;
use crate::numerics::jet::poly_jet;
use crate::numerics::poly::locate;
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
/// the thrust vector comes closest to zero inside a segment ([`thrust_minima`]), sorted.
/// Materialised (8 bytes an instant): the definition, for tests; the checks walk the same
/// instants without storing them.
#[cfg(test)]
pub(crate) fn check_grid(traj: &HybridTrajectory) -> Vec<f64> {
    grid_with(traj, &thrust_axes(traj))
}

/// `check_grid` with the segments' thrust axes already built.
#[cfg(test)]
fn grid_with(traj: &HybridTrajectory, axes: &[ThrustAxis]) -> Vec<f64> {
    let mut t = crate::numerics::poly::sample_times(traj.end_time(), CHECK_RATE_HZ);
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
    /// Instants evaluated.
    visits: usize,
    /// Block bounds computed.
    bounds: usize,
    /// The allocation's constants.
    constants: FlyabilityConstants,
    /// Per yaw piece: its half-angle jets when the piece is constant.
    constant_yaw: Vec<Option<HalfYaw>>,
}

impl<'a> Extrema<'a> {
    fn new(traj: &'a HybridTrajectory, axes: &'a [ThrustAxis]) -> Self {
        Extrema {
            traj,
            axes,
            switch_times: traj.switch_times(),
            max_s: 0.0,
            max_w: 0.0,
            min_f: f64::INFINITY,
            min_all: f64::INFINITY,
            all_finite: true,
            visits: 0,
            bounds: 0,
            constants: FlyabilityConstants::new(&traj.vehicle),
            constant_yaw: traj
                .yaw
                .iter()
                .map(|p| {
                    p.coeffs[1..]
                        .iter()
                        .all(|&c| c == 0.0)
                        .then(|| HalfYaw::constant(p.coeffs[0]))
                })
                .collect(),
        }
    }

    /// Takes grid instant `t` of segment `j` and yaw piece `p` (those of `locate` and
    /// `piece_index`) into account; returns whether the trajectory is still flyable there
    /// (every rotor speed finite and within the limit).
    #[inline]
    fn visit_in(&mut self, t: f64, j: usize, p: usize) -> bool {
        let traj = self.traj;
        let piece = &traj.yaw[p];
        let yaw = match self.constant_yaw[p] {
            Some(h) => h,
            None => HalfYaw::of(poly_jet::<3>(&piece.coeffs, t - piece.start)),
        };
        let tau = t - traj.knots[j];
        let v = flyability_values(&self.axes[j], tau, yaw, piece.chart, &self.constants);
        self.take(t, v.rotor_speeds, v.angular_velocity, v.thrust_norm)
    }

    /// [`Extrema::visit_in`] at two instants of one span (in this order), evaluated together
    /// ([`flyability_values_pair`]: the same values); whether both are within the limit.
    #[inline]
    fn visit_pair_in(&mut self, t: [f64; 2], j: usize, p: usize) -> bool {
        let traj = self.traj;
        let piece = &traj.yaw[p];
        let yaw = |t: f64| match self.constant_yaw[p] {
            Some(h) => h,
            None => HalfYaw::of(poly_jet::<3>(&piece.coeffs, t - piece.start)),
        };
        let yaws = [yaw(t[0]), yaw(t[1])];
        let knot = traj.knots[j];
        let tau = [t[0] - knot, t[1] - knot];
        match flyability_values_pair(&self.axes[j], tau, yaws, piece.chart, &self.constants) {
            Some([a, b]) => {
                let ok = self.take(t[0], a.rotor_speeds, a.angular_velocity, a.thrust_norm);
                self.take(t[1], b.rotor_speeds, b.angular_velocity, b.thrust_norm) && ok
            }
            None => {
                let ok = self.visit_in(t[0], j, p);
                self.visit_in(t[1], j, p) && ok
            }
        }
    }

    /// [`Extrema::visit_in`] through the generic state code (`state::rotational`, the
    /// flatness chain's own) instead of the checks' kernel: the reference of the kernel.
    #[cfg(test)]
    fn visit_generic(&mut self, t: f64, j: usize, p: usize) -> bool {
        let traj = self.traj;
        let tau = t - traj.knots[j];
        let piece = &traj.yaw[p];
        let psi = poly_jet::<3>(&piece.coeffs, t - piece.start);
        let r =
            crate::flatness::state::rotational(&self.axes[j], tau, psi, piece.chart, &traj.vehicle);
        let thrust_norm = self.axes[j].thrust_norm(tau);
        self.take(t, r.rotor_speeds, r.angular_velocity, thrust_norm)
    }

    /// Takes the values at grid instant `t` into account; whether every rotor speed is
    /// finite and within the limit and the body rate finite.
    #[inline]
    fn take(&mut self, t: f64, rotor_speeds: [f64; 4], w: [f64; 3], thrust_norm: f64) -> bool {
        let traj = self.traj;
        self.visits += 1;
        let mut ok = true;
        for s in rotor_speeds {
            ok &= s.is_finite() && s.abs() <= traj.vehicle.max_rotor_speed;
            self.all_finite &= s.is_finite();
            self.max_s = self.max_s.max(s.abs());
        }
        let wn = vec3::norm(&w);
        self.all_finite &= wn.is_finite();
        self.max_w = self.max_w.max(wn);
        self.min_all = self.min_all.min(thrust_norm);
        if !self.excluded(t) {
            self.min_f = self.min_f.min(thrust_norm);
        }
        ok && wn.is_finite()
    }

    /// Whether `t` is within [`SWITCH_EXCLUSION`] of a posture switch. The switch times are
    /// sorted and `t - ts` decreases along them: the first one not more than
    /// SWITCH_EXCLUSION before t is the only one that can be within the exclusion.
    fn excluded(&self, t: f64) -> bool {
        let k = self
            .switch_times
            .partition_point(|&ts| t - ts > SWITCH_EXCLUSION);
        self.switch_times
            .get(k)
            .is_some_and(|&ts| !((t - ts).abs() > SWITCH_EXCLUSION))
    }

    /// Whether every instant `t` with `t - ts` between those of `a` and `b` is excluded
    /// for one switch `ts` (`f64` subtraction is monotone).
    fn all_excluded(&self, a: f64, b: f64) -> bool {
        let k = self
            .switch_times
            .partition_point(|&ts| a - ts > SWITCH_EXCLUSION);
        self.switch_times
            .get(k)
            .is_some_and(|&ts| a - ts >= -SWITCH_EXCLUSION && b - ts <= SWITCH_EXCLUSION)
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

/// The thrust-minimum instants of the grid ([`thrust_minima`] of every segment), global
/// time.
fn minima_times(traj: &HybridTrajectory, axes: &[ThrustAxis]) -> Vec<f64> {
    let mut out = Vec::new();
    for (j, axis) in axes.iter().enumerate() {
        let start = traj.knots[j];
        out.extend(thrust_minima(axis).into_iter().map(|tau| start + tau));
    }
    out
}

/// Instant `i` of the 1 kHz part of the grid (as `poly::sample_times` computes it).
#[inline]
fn tick(i: usize) -> f64 {
    i as f64 / CHECK_RATE_HZ
}

/// Part of the grid on which the state is one formula: one segment and one yaw piece.
struct Span {
    seg: usize,
    piece: usize,
    /// The 1 kHz instants `ticks.0..ticks.1` (indices).
    ticks: (usize, usize),
    /// The other instants: `extras[extra.0..extra.1]`.
    extra: (usize, usize),
}

/// The check grid as spans, without the 1 kHz instants themselves: O(segments) memory.
struct Grid {
    /// Knots and thrust minima, sorted, without repeats.
    extras: Vec<f64>,
    spans: Vec<Span>,
}

impl Grid {
    /// The check grid: the 1 kHz instants, the knots and the thrust minima.
    #[cfg(test)]
    fn new(traj: &HybridTrajectory, axes: &[ThrustAxis]) -> Grid {
        let mut extras: Vec<f64> = traj.knots.clone();
        extras.extend(minima_times(traj, axes));
        Grid::with_extras(traj, extras)
    }

    /// The spans of `traj`, with `extras` (instants of the check grid) as the instants
    /// besides the 1 kHz ones.
    fn with_extras(traj: &HybridTrajectory, mut extras: Vec<f64>) -> Grid {
        let end = traj.end_time();
        extras.sort_by(|a, b| a.total_cmp(b));
        extras.dedup();
        // The 1 kHz instants of `sample_times(end, 1000)` not past the end: a prefix.
        let mut ticks = (end * CHECK_RATE_HZ + 1e-9).floor() as usize + 1;
        while ticks > 0 && !(tick(ticks - 1) <= end) {
            ticks -= 1;
        }
        // Span starts: every knot but the last and every yaw piece start.
        let nseg = traj.segments.len();
        let mut starts: Vec<f64> = traj.knots[..nseg].to_vec();
        starts.extend(traj.yaw.iter().map(|p| p.start));
        starts.sort_by(|a, b| a.total_cmp(b));
        starts.dedup();
        let first_tick = |s: f64| {
            let mut i = ((s * CHECK_RATE_HZ).ceil().max(0.0) as usize).min(ticks);
            while i > 0 && tick(i - 1) >= s {
                i -= 1;
            }
            while i < ticks && tick(i) < s {
                i += 1;
            }
            i
        };
        let first_extra = |s: f64| extras.partition_point(|&x| x < s);
        let mut spans = Vec::with_capacity(starts.len());
        for (k, &s) in starts.iter().enumerate() {
            // The first span also takes anything before the first knot (as `locate` does).
            let (t0, e0) = if k == 0 {
                (0, 0)
            } else {
                (first_tick(s), first_extra(s))
            };
            let (t1, e1) = match starts.get(k + 1) {
                Some(&next) => (first_tick(next), first_extra(next)),
                None => (ticks, extras.len()),
            };
            spans.push(Span {
                seg: locate(&traj.knots, s).0,
                piece: piece_index(&traj.yaw, s),
                ticks: (t0, t1),
                extra: (e0, e1),
            });
        }
        Grid { extras, spans }
    }

    /// Visits the instants of `span` in time order (1 kHz ones only from `ticks`), each
    /// once, until `visit` returns false; returns false then.
    #[cfg(test)]
    fn walk(
        &self,
        span: &Span,
        ticks: (usize, usize),
        with_extras: bool,
        visit: &mut dyn FnMut(f64) -> bool,
    ) -> bool {
        let extras: &[f64] = if with_extras {
            &self.extras[span.extra.0..span.extra.1]
        } else {
            &[]
        };
        let (mut i, mut e) = (ticks.0, 0);
        while i < ticks.1 || e < extras.len() {
            let t = match (i < ticks.1, extras.get(e)) {
                (true, Some(&x)) if x < tick(i) => {
                    e += 1;
                    x
                }
                (true, x) => {
                    let t = tick(i);
                    i += 1;
                    if x == Some(&t) {
                        e += 1;
                    }
                    t
                }
                (false, Some(&x)) => {
                    e += 1;
                    x
                }
                (false, None) => unreachable!(),
            };
            if !visit(t) {
                return false;
            }
        }
        true
    }
}

/// Evaluates the checks of `traj` on `check_grid`, every instant in time order (the dense
/// reference of [`evaluate`] and [`evaluate_if_flyable`]).
#[cfg(test)]
pub(crate) fn evaluate_dense(traj: &HybridTrajectory) -> Checks {
    evaluate_dense_by(traj, |e, t, j, p| e.visit_in(t, j, p))
}

/// [`evaluate_dense`] with every instant through the generic state code
/// ([`Extrema::visit_generic`]): the reference of the checks' kernel.
#[cfg(test)]
pub(crate) fn evaluate_dense_generic(traj: &HybridTrajectory) -> Checks {
    evaluate_dense_by(traj, |e, t, j, p| e.visit_generic(t, j, p))
}

/// Every instant of `check_grid` in time order through `visit` (instant, segment, yaw
/// piece).
#[cfg(test)]
fn evaluate_dense_by(
    traj: &HybridTrajectory,
    mut visit: impl FnMut(&mut Extrema, f64, usize, usize) -> bool,
) -> Checks {
    let axes = thrust_axes(traj);
    let mut ext = Extrema::new(traj, &axes);
    let grid = Grid::new(traj, &axes);
    for span in &grid.spans {
        grid.walk(span, span.ticks, true, &mut |t| {
            visit(&mut ext, t, span.seg, span.piece);
            true
        });
    }
    ext.checks()
}

/// Asserts that the full check with the block bounds `bounds` ([`evaluate_with`]) gives
/// `reference`, and that the leaf check ([`evaluate_if_flyable_with`]) gives its verdict,
/// and its values whenever flyable (tests; `what` names the case).
#[cfg(test)]
pub(crate) fn assert_checks_equal(
    traj: &HybridTrajectory,
    bounds: Option<bool>,
    reference: &Checks,
    what: &str,
) {
    assert_eq!(&evaluate_with(traj, bounds), reference, "{what}: values");
    let fast = evaluate_if_flyable_with(traj, bounds);
    assert_eq!(fast.is_some(), reference.flyable, "{what}: verdict");
    if let Some(f) = fast {
        assert_eq!(&f, reference, "{what}: leaf check's values");
    }
}

/// The checks of `traj`: the values of `evaluate_dense`, with blocks of instants that
/// provably cannot change them skipped.
pub(crate) fn evaluate(traj: &HybridTrajectory) -> Checks {
    evaluate_with(traj, None)
}

/// [`evaluate`] with the block bounds forced on (`Some(true)`) or off (`Some(false)`)
/// instead of chosen by the grid's size (`None`).
pub(crate) fn evaluate_with(traj: &HybridTrajectory, bounds: Option<bool>) -> Checks {
    let axes = thrust_axes(traj);
    let mut ext = Extrema::new(traj, &axes);
    bounded_walk(traj, &mut ext, false, bounds);
    ext.checks()
}

/// Grids of fewer 1 kHz instants than this are walked instant by instant (in the same
/// seeds-first order): on a short trajectory a block bound (about 40-80 instants' worth of
/// interval arithmetic) rarely covers enough instants to pay (at 4,096 the 4.8 s
/// `exp3-window-search` and the 4-segment paper problems were no faster). Above it, blocks of
/// [`TOP_TICKS`] are bounded, halved down to [`LEAF_TICKS`]; with the tight `|G|` enclosure of
/// [`crate::flatness::bounds::b3_enclosure`] this evaluates a fifth to a tenth of the long
/// tour's instants (`docs/performance.md`, "Leaf checks"). Either way the values are those
/// of `evaluate_dense`. Measured again with the checks' kernel (`bounds_or_dense_timing`):
/// on the 4.7-6.9 s shipped grids the bounded check is 2-7 times slower than the dense one,
/// on the 25,914-instant long tour about as fast (within the noise either way), so it stays.
pub(crate) const BOUNDS_FROM_TICKS: usize = 16_384;

/// Seed instants: one 1 kHz instant in this many is evaluated before any block is bounded
/// (the extrema they give let most blocks be skipped).
pub(crate) const COARSE_STRIDE: usize = 64;

/// Blocks of at most this many 1 kHz instants are evaluated instant by instant rather than
/// bounded again. 64, not 32: a block bound costs about as much as 40-90 instants, and on
/// the long tour the bounds of 32 that a failed 64 leads to save fewer instants than they
/// cost (`block_sizes_timing`; `docs/performance.md`, "Leaf checks, fourth round").
pub(crate) const LEAF_TICKS: usize = 64;

/// Blocks first bounded: at most this many 1 kHz instants (then halved while the bound
/// does not suffice). Larger blocks are seldom bounded tightly enough (the interval jets of
/// `b3` lose their cancellations as `G` turns), and each failed bound costs as much as one
/// that succeeds.
pub(crate) const TOP_TICKS: usize = 256;

/// Walks the grid as [`evaluate`] does; with `stop`, returns false at the first instant
/// over the rotor-speed limit (or not finite).
fn bounded_walk(
    traj: &HybridTrajectory,
    ext: &mut Extrema,
    stop: bool,
    bounds: Option<bool>,
) -> bool {
    bounded_walk_blocks(traj, ext, stop, bounds, (TOP_TICKS, LEAF_TICKS))
}

/// [`bounded_walk`] with blocks of `blocks.0` instants first bounded, halved down to
/// `blocks.1` (when the bounds are used).
fn bounded_walk_blocks(
    traj: &HybridTrajectory,
    ext: &mut Extrema,
    stop: bool,
    bounds: Option<bool>,
    blocks: (usize, usize),
) -> bool {
    // The spans with the knots as their other instants; the thrust minima come second
    // (their roots are the costliest part of a rejected leaf's check, and most rejected
    // leaves are rejected by a knot or a seed).
    let grid = Grid::with_extras(traj, traj.knots.clone());
    let ticks: usize = grid.spans.iter().map(|s| s.ticks.1 - s.ticks.0).sum();
    let (top, leaf) = if bounds.unwrap_or(ticks >= BOUNDS_FROM_TICKS) {
        blocks
    } else {
        (TOP_TICKS, usize::MAX)
    };
    let visit_extras = |grid: &Grid, ext: &mut Extrema| {
        grid.spans.iter().all(|span| {
            grid.extras[span.extra.0..span.extra.1]
                .iter()
                .all(|&t| ext.visit_in(t, span.seg, span.piece) || !stop)
        })
    };
    // 1. The knots, the seeds, then the thrust minima (likeliest violations first).
    if !visit_extras(&grid, ext) {
        return false;
    }
    // Past a search's time limit (`numerics::deadline`) the walk stops at the next span as
    // if rejected; the search's caller tells the two apart by the deadline.
    let late = crate::numerics::deadline::passed;
    for span in &grid.spans {
        if late() {
            return false;
        }
        let first = span.ticks.0.div_ceil(COARSE_STRIDE) * COARSE_STRIDE;
        for i in (first..span.ticks.1).step_by(COARSE_STRIDE) {
            if !ext.visit_in(tick(i), span.seg, span.piece) && stop {
                return false;
            }
        }
    }
    // The thrust minima in the spans `Grid::new` puts them in.
    let minima = Grid::with_extras(traj, minima_times(traj, ext.axes));
    if !visit_extras(&minima, ext) {
        return false;
    }
    // 2. The 1 kHz instants, block by block (visiting a seed twice changes nothing).
    for span in &grid.spans {
        if late() {
            return false;
        }
        let (mut a, b) = span.ticks;
        while a < b {
            let c = (a + top).min(b);
            if !bound_block(span, (a, c), ext, stop, leaf) {
                return false;
            }
            a = c;
        }
    }
    true
}

/// Skips the 1 kHz instants `ticks` of `span` if their bounds show that they cannot change
/// any extremum of `ext`; else halves the block, down to [`LEAF_TICKS`], evaluated instant
/// by instant. False when `stop` and an instant is over the limit.
fn bound_block(
    span: &Span,
    ticks: (usize, usize),
    ext: &mut Extrema,
    stop: bool,
    leaf: usize,
) -> bool {
    let (a, b) = ticks;
    if b - a <= leaf {
        // The instants `a..b` in order (`Grid::walk` without the extras), two at a time.
        let mut i = a;
        while i + 1 < b {
            if !ext.visit_pair_in([tick(i), tick(i + 1)], span.seg, span.piece) && stop {
                return false;
            }
            i += 2;
        }
        return i == b || ext.visit_in(tick(i), span.seg, span.piece) || !stop;
    }
    let traj = ext.traj;
    ext.bounds += 1;
    let (ta, tb) = (tick(a), tick(b - 1));
    let knot = traj.knots[span.seg];
    let piece = &traj.yaw[span.piece];
    let bounds = block_bounds(
        &ext.axes[span.seg],
        (ta - knot, tb - knot),
        piece,
        (ta - piece.start, tb - piece.start),
        &traj.vehicle,
    );
    if let Some(bd) = bounds {
        let thrust_floor = if ext.all_excluded(ta, tb) {
            ext.min_all
        } else {
            ext.min_f
        };
        if bd.max_rotor_speed <= ext.max_s
            && bd.max_body_rate <= ext.max_w
            && bd.min_thrust_norm >= thrust_floor
        {
            return true;
        }
    }
    let mid = a + (b - a) / 2;
    bound_block(span, (a, mid), ext, stop, leaf) && bound_block(span, (mid, b), ext, stop, leaf)
}

/// The checks of `traj` when it is flyable, `None` when it is not, with the verdict and
/// every value of `evaluate_dense` (the same grid, the same evaluation of each instant
/// evaluated), but stopping at the first instant where a rotor speed exceeds
/// `max_rotor_speed` or is not finite. Instants are visited where a violation is likeliest
/// first: the knots and every [`COARSE_STRIDE`]-th grid instant, then the thrust minima
/// inside segments (where `|F|` comes near zero and the body rate peaks; their roots are
/// computed only when no earlier instant rejects), then the blocks of [`evaluate`].
pub(crate) fn evaluate_if_flyable(traj: &HybridTrajectory) -> Option<Checks> {
    evaluate_if_flyable_with(traj, None)
}

/// [`evaluate_if_flyable`] with the block bounds forced on or off, as [`evaluate_with`].
pub(crate) fn evaluate_if_flyable_with(
    traj: &HybridTrajectory,
    bounds: Option<bool>,
) -> Option<Checks> {
    let axes = thrust_axes(traj);
    let mut ext = Extrema::new(traj, &axes);
    if !bounded_walk(traj, &mut ext, true, bounds) {
        return None;
    }
    let checks = ext.checks();
    checks.flyable.then_some(checks)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::problem::Modes;
    use crate::translation::{Outcome, TranslationProgram};

    /// The shipped problems' trajectories (fixed postures or all upright).
    fn shipped() -> Vec<(String, HybridTrajectory)> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems");
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        let mut out = Vec::new();
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            let name = f.display().to_string();
            let problem = crate::files::problem_toml::parse_problem(&text, &name).unwrap();
            let mut seqs = problem.bench.sequences.clone();
            if let Modes::Fixed(p) = &problem.modes {
                seqs.push(p.clone());
            }
            let program = TranslationProgram::new(&problem).unwrap();
            for s in seqs {
                if let Ok(Outcome::Solved(t)) = program.solve_fixed(&s)
                    && let Ok(traj) = HybridTrajectory::build(&problem, &t)
                {
                    out.push((name.clone(), traj));
                }
            }
        }
        out
    }

    /// The span walk visits exactly the instants of the materialised `check_grid`, in
    /// order, each with the segment of `locate` and the yaw piece of `piece_index`.
    #[test]
    fn span_walk_is_the_check_grid() {
        let all = shipped();
        assert!(all.len() >= 8, "{} trajectories", all.len());
        let mut switches = 0;
        for (name, traj) in &all {
            let axes = thrust_axes(traj);
            let grid = Grid::new(traj, &axes);
            let mut walked = Vec::new();
            for span in &grid.spans {
                grid.walk(span, span.ticks, true, &mut |t| {
                    assert_eq!(locate(&traj.knots, t).0, span.seg, "{name} at {t}");
                    assert_eq!(piece_index(&traj.yaw, t), span.piece, "{name} at {t}");
                    walked.push(t);
                    true
                });
            }
            let reference = check_grid(traj);
            assert_eq!(walked.len(), reference.len(), "{name}");
            assert!(
                walked
                    .iter()
                    .zip(&reference)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
            switches += traj.switch_waypoints.len() + traj.charts.len() - 1;
        }
        assert!(
            switches > 0,
            "posture or chart switches among the shipped problems"
        );
    }

    /// The bounded check evaluates a small part of the grid of a long smooth trajectory
    /// (else it would not be faster), with the dense check's values.
    #[test]
    fn bounded_check_skips_most_instants() {
        let (name, traj) = shipped()
            .into_iter()
            .max_by(|a, b| a.1.end_time().total_cmp(&b.1.end_time()))
            .unwrap();
        let axes = thrust_axes(&traj);
        let grid = Grid::new(&traj, &axes);
        let total: usize = grid
            .spans
            .iter()
            .map(|s| s.ticks.1 - s.ticks.0 + s.extra.1 - s.extra.0)
            .sum();
        let mut ext = Extrema::new(&traj, &axes);
        assert!(bounded_walk(&traj, &mut ext, false, Some(true)));
        let visits = ext.visits;
        assert_eq!(ext.checks(), evaluate_dense(&traj), "{name}");
        assert!(total > 5000, "{name}: {total} instants");
        assert!(
            visits * 4 < total,
            "{name}: {visits} of {total} instants evaluated"
        );
    }

    /// The equivalence with the dense check can fail: with every block bound 10 % too narrow
    /// (`bounds::SHRINK`), the bounded checks report other values than the dense check on
    /// some shipped trajectory, and the fast leaf check another verdict when the limit is at
    /// the dense maximum's neighbours (so `fast_leaf_check_matches_dense_check`, which runs
    /// the same comparisons, would fail for such an enclosure).
    #[test]
    fn too_narrow_bounds_are_caught() {
        use crate::flatness::bounds::SHRINK;
        let all = shipped();
        let mut differ = [0usize; 2];
        for shrink in [1.0, 0.9] {
            SHRINK.with(|k| k.set(shrink));
            for (name, traj) in &all {
                let dense = evaluate_dense(traj);
                let max = dense.max_abs_rotor_speed;
                let values_differ = evaluate_with(traj, Some(true)) != dense;
                let mut verdicts_differ = false;
                for limit in [0.5 * max, 0.99 * max, max.next_down(), max, max.next_up()] {
                    let mut t = traj.clone();
                    t.vehicle.max_rotor_speed = limit;
                    let dense = evaluate_dense(&t);
                    let fast = evaluate_if_flyable_with(&t, Some(true));
                    verdicts_differ |= fast.is_some() != dense.flyable;
                }
                if shrink == 1.0 {
                    assert!(!values_differ && !verdicts_differ, "{name}");
                } else {
                    differ[0] += usize::from(values_differ);
                    differ[1] += usize::from(verdicts_differ);
                }
            }
        }
        SHRINK.with(|k| k.set(1.0));
        assert!(differ[0] > 0 && differ[1] > 0, "{differ:?}");
    }

    /// The checks' kernel (`state::flyability_values`) gives the values of the generic
    /// state code (`state::rotational`, `ThrustAxis::thrust_norm`) on random segments (any
    /// switch knots, so `G` of 4, 5 or 6 coefficients), random instants, both charts and
    /// random constant or varying yaw pieces: equal as numbers (`==`; only a zero's sign may
    /// differ), so every magnitude the checks read is the same bits.
    #[test]
    fn flyability_kernel_equals_the_generic_state() {
        use crate::flatness::state::{
            FlyabilityConstants, FlyabilityValues, HalfYaw, flyability_values,
            flyability_values_pair, rotational,
        };
        use crate::model::mode::{Chart, Posture};
        use crate::numerics::poly::Segment;
        use crate::test_util::Rng;
        let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
        let mut rng = Rng(0x5eed_1eaf);
        let mut vehicle = crate::model::problem::Vehicle::crazyflie2();
        let (mut cases, mut pairs) = ([0usize; 2], 0usize);
        for case in 0..400 {
            if case % 50 == 0 {
                vehicle.inertia = [0.0; 3].map(|_| rng.range(1e-5, 1e-4));
                vehicle.arm_length = rng.range(0.03, 0.2);
            }
            let k = FlyabilityConstants::new(&vehicle);
            let duration = rng.range(0.05, 3.0);
            let mut coeffs = [[0.0; 8]; 3];
            for c in coeffs.iter_mut() {
                for (i, x) in c.iter_mut().enumerate() {
                    *x = rng.range(-4.0, 4.0) / (1.0 + i as f64);
                }
            }
            let posture = if rng.next() < 0.5 {
                Posture::Plus
            } else {
                Posture::Minus
            };
            let segment = Segment {
                start: 0.0,
                duration,
                posture,
                coeffs,
            };
            let (start_switch, end_switch) = (rng.next() < 0.3, rng.next() < 0.3);
            let axis = ThrustAxis::new(&segment, 0.03, 9.81, start_switch, end_switch);
            let mut yaw = [0.0; 8];
            yaw[0] = rng.range(-7.0, 7.0);
            let constant = case % 3 == 0;
            if !constant {
                for (i, y) in yaw.iter_mut().enumerate().skip(1) {
                    *y = rng.range(-2.0, 2.0) / (1.0 + i as f64);
                }
            }
            let chart = if rng.next() < 0.5 { Chart::N } else { Chart::S };
            for m in 0..=20 {
                // The knots, then random instants.
                let tau = match m {
                    0 => 0.0,
                    1 => duration,
                    _ => rng.range(0.0, duration),
                };
                let psi = poly_jet::<3>(&yaw, tau);
                let half = if constant {
                    HalfYaw::constant(yaw[0])
                } else {
                    HalfYaw::of(psi)
                };
                let fast = flyability_values(&axis, tau, half, chart, &k);
                let r = rotational(&axis, tau, psi, chart, &vehicle);
                let ok = (0..4).all(|i| same(fast.rotor_speeds[i], r.rotor_speeds[i]))
                    && (0..3).all(|i| same(fast.angular_velocity[i], r.angular_velocity[i]))
                    && same(fast.thrust_norm, axis.thrust_norm(tau));
                assert!(ok, "case {case} at {tau}: {fast:?} against {r:?}");
                let norms = |w: &[f64; 3]| vec3::norm(w).to_bits();
                assert_eq!(norms(&fast.angular_velocity), norms(&r.angular_velocity));
                for i in 0..4 {
                    assert_eq!(
                        fast.rotor_speeds[i].abs().to_bits(),
                        r.rotor_speeds[i].abs().to_bits()
                    );
                }
                cases[usize::from(constant)] += 1;
                // Two instants at once: lane by lane the same bits as one at a time.
                let tau2 = [tau, rng.range(0.0, duration)];
                let half2 = tau2.map(|t| {
                    if constant {
                        HalfYaw::constant(yaw[0])
                    } else {
                        HalfYaw::of(poly_jet::<3>(&yaw, t))
                    }
                });
                if let Some(pair) = flyability_values_pair(&axis, tau2, half2, chart, &k) {
                    for l in 0..2 {
                        let one = flyability_values(&axis, tau2[l], half2[l], chart, &k);
                        let bits = |v: &FlyabilityValues| {
                            let mut b: Vec<u64> = v
                                .rotor_speeds
                                .iter()
                                .chain(&v.angular_velocity)
                                .map(|x| x.to_bits())
                                .collect();
                            b.push(v.thrust_norm.to_bits());
                            b
                        };
                        assert_eq!(bits(&pair[l]), bits(&one), "case {case} at {tau2:?}");
                    }
                    pairs += 1;
                }
            }
        }
        assert!(
            cases[0] > 1000 && cases[1] > 1000 && pairs > 2000,
            "{cases:?} {pairs}"
        );
    }

    /// A copy of `traj` with a random turning yaw (every yaw coefficient past the first).
    fn turning_copy(traj: &HybridTrajectory, rng: &mut crate::test_util::Rng) -> HybridTrajectory {
        let mut turning = traj.clone();
        for piece in &mut turning.yaw {
            for (i, y) in piece.coeffs.iter_mut().enumerate().skip(1) {
                *y = rng.range(-1.0, 1.0)
                    / (1.0 + i as f64)
                    / piece.duration.max(1.0).powi(i as i32);
            }
        }
        turning
    }

    /// The checks through the kernel (dense, bounded, and the leaf check stopping at the
    /// first instant over the limit) report exactly the values and verdicts of the generic
    /// state code at every instant (`evaluate_dense_generic`), on the shipped trajectories
    /// and on copies with a random varying yaw, with the limit at, just around and below the
    /// generic maximum.
    #[test]
    fn kernel_checks_equal_the_generic_checks() {
        use crate::test_util::Rng;
        let mut rng = Rng(41);
        let mut verdicts = [0usize; 2];
        for (name, traj) in shipped() {
            let turning = turning_copy(&traj, &mut rng);
            for (variant, t) in [("", traj), (" (turning yaw)", turning)] {
                let generic = evaluate_dense_generic(&t);
                let max = generic.max_abs_rotor_speed;
                assert_eq!(evaluate_dense(&t), generic, "{name}{variant}");
                for limit in [
                    t.vehicle.max_rotor_speed,
                    0.9 * max,
                    max.next_down(),
                    max,
                    max.next_up(),
                ] {
                    let mut t = t.clone();
                    t.vehicle.max_rotor_speed = limit;
                    let generic = evaluate_dense_generic(&t);
                    for bounds in [Some(true), Some(false)] {
                        let what = format!("{name}{variant} at {limit}, bounds {bounds:?}");
                        assert_checks_equal(&t, bounds, &generic, &what);
                    }
                    verdicts[usize::from(generic.flyable)] += 1;
                }
            }
        }
        assert!(verdicts[0] > 0 && verdicts[1] > 0, "{verdicts:?}");
    }

    /// Any block sizes (first bounded, smallest bounded) give the dense check's values, and
    /// the leaf check its verdict and values, on every shipped trajectory and a copy with a
    /// random turning yaw, with the limit at, just around and below the maximum (a leaf just
    /// over the limit included): the sizes only choose which blocks are bounded.
    #[test]
    fn every_block_size_gives_the_dense_checks() {
        use crate::test_util::Rng;
        let mut rng = Rng(64);
        let mut verdicts = [0usize; 2];
        for (name, traj) in shipped() {
            let turning = turning_copy(&traj, &mut rng);
            for t in [traj, turning] {
                let max = evaluate_dense(&t).max_abs_rotor_speed;
                for limit in [0.9 * max, max.next_down(), max, max.next_up()] {
                    let mut t = t.clone();
                    t.vehicle.max_rotor_speed = limit;
                    let dense = evaluate_dense(&t);
                    let axes = thrust_axes(&t);
                    for blocks in [(32, 32), (256, 16), (256, 64), (1024, 128), (4096, 4)] {
                        for stop in [false, true] {
                            let mut ext = Extrema::new(&t, &axes);
                            let ok = bounded_walk_blocks(&t, &mut ext, stop, Some(true), blocks);
                            let checks = ext.checks();
                            let what = format!("{name} at {limit}, blocks {blocks:?}, {stop}");
                            if stop {
                                assert_eq!(ok && checks.flyable, dense.flyable, "{what}");
                                if dense.flyable {
                                    assert_eq!(checks, dense, "{what}");
                                }
                            } else {
                                assert_eq!(checks, dense, "{what}");
                            }
                        }
                    }
                    verdicts[usize::from(dense.flyable)] += 1;
                }
            }
        }
        assert!(verdicts[0] > 0 && verdicts[1] > 0, "{verdicts:?}");
    }

    /// The median of timings (for the timing printouts below).
    fn median(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    /// Not a test: prints the time of the check with the block bounds forced on and off on
    /// each shipped trajectory (medians of alternated runs), to choose
    /// [`BOUNDS_FROM_TICKS`]. `cargo test --release --lib bounds_or_dense -- --ignored
    /// --nocapture`.
    #[test]
    #[ignore]
    fn bounds_or_dense_timing() {
        for (name, traj) in shipped() {
            let (mut on, mut off) = (Vec::new(), Vec::new());
            for _ in 0..9 {
                for (bounds, out) in [(true, &mut on), (false, &mut off)] {
                    let start = std::time::Instant::now();
                    std::hint::black_box(evaluate_if_flyable_with(&traj, Some(bounds)));
                    out.push(start.elapsed().as_secs_f64() * 1e3);
                }
            }
            let ticks = (traj.end_time() * CHECK_RATE_HZ) as usize;
            println!(
                "{name}: {ticks} instants, bounds {:.3} ms, dense {:.3} ms",
                median(on),
                median(off)
            );
        }
    }

    /// Not a test: the leaf check of the long shipped trajectories with other block sizes
    /// (first bounded, smallest bounded): instants evaluated, bounds computed, median time
    /// of alternated runs. `cargo test --release --lib block_sizes_timing -- --ignored
    /// --nocapture`.
    #[test]
    #[ignore]
    fn block_sizes_timing() {
        let sizes = [
            (256, 32),
            (256, 64),
            (256, 128),
            (128, 32),
            (128, 64),
            (512, 64),
            (512, 128),
            (1024, 128),
            (256, 16),
        ];
        for (name, traj) in shipped() {
            if traj.end_time() * CHECK_RATE_HZ < 10_000.0 {
                continue;
            }
            let axes = thrust_axes(&traj);
            let mut times = vec![Vec::new(); sizes.len() + 1];
            let mut counts = vec![(0, 0); sizes.len()];
            for _ in 0..9 {
                let start = std::time::Instant::now();
                std::hint::black_box(evaluate_if_flyable_with(&traj, Some(false)));
                times[sizes.len()].push(start.elapsed().as_secs_f64() * 1e3);
                for (k, &blocks) in sizes.iter().enumerate() {
                    let start = std::time::Instant::now();
                    let mut ext = Extrema::new(&traj, &axes);
                    std::hint::black_box(bounded_walk_blocks(
                        &traj,
                        &mut ext,
                        true,
                        Some(true),
                        blocks,
                    ));
                    times[k].push(start.elapsed().as_secs_f64() * 1e3);
                    counts[k] = (ext.visits, ext.bounds);
                }
            }
            let ticks = (traj.end_time() * CHECK_RATE_HZ) as usize;
            println!(
                "{name}: {ticks} instants, dense {:.3} ms",
                median(times[sizes.len()].clone())
            );
            // The parts: set-up (axes, thrust minima), one block bound.
            let start = std::time::Instant::now();
            for _ in 0..9 {
                let axes = thrust_axes(&traj);
                std::hint::black_box(minima_times(&traj, &axes));
            }
            println!(
                "  set-up {:.3} ms",
                start.elapsed().as_secs_f64() * 1e3 / 9.0
            );
            let grid = Grid::with_extras(&traj, traj.knots.clone());
            let dense = evaluate_dense(&traj);
            for size in [32, 64, 128, 256] {
                let (mut n, mut ok) = (0, 0);
                let mut fails = [0usize; 3];
                let start = std::time::Instant::now();
                for span in &grid.spans {
                    let mut a = span.ticks.0;
                    while a + size <= span.ticks.1 {
                        let (ta, tb) = (tick(a), tick(a + size - 1));
                        let knot = traj.knots[span.seg];
                        let piece = &traj.yaw[span.piece];
                        let b = block_bounds(
                            &axes[span.seg],
                            (ta - knot, tb - knot),
                            piece,
                            (ta - piece.start, tb - piece.start),
                            &traj.vehicle,
                        );
                        n += 1;
                        ok += usize::from(b.is_some());
                        if let Some(b) = b {
                            fails[0] += usize::from(b.max_rotor_speed > dense.max_abs_rotor_speed);
                            fails[1] += usize::from(b.max_body_rate > dense.max_body_rate);
                            fails[2] +=
                                usize::from(b.min_thrust_norm < dense.min_thrust_norm_off_switch);
                        }
                        a += size;
                    }
                }
                let us = start.elapsed().as_secs_f64() * 1e6 / n as f64;
                println!(
                    "  block bound of {size}: {us:.2} us ({ok} of {n} finite; over the \
                     dense extrema: rotor {}, rate {}, thrust {})",
                    fails[0], fails[1], fails[2]
                );
            }
            for (k, b) in sizes.iter().enumerate() {
                println!(
                    "  blocks {b:?}: {} visits, {} bounds, {:.3} ms",
                    counts[k].0,
                    counts[k].1,
                    median(times[k].clone())
                );
            }
        }
    }
}
