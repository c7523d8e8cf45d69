//! Yaw pass (paper section V, second pass): the yaw `psi(t)` as one piecewise degree-7
//! polynomial with knots at the waypoints and the chart switches and the reset (16) on
//! derivatives 0..3 at each chart switch.
//!
//! - knots: every waypoint instant and every chart-switch instant ([`KNOT_MERGE`] apart or
//!   more; closer ones are one knot);
//! - objective: `integral (psi^(K))^2` with `K` = 2 (`[yaw] minimize = "acceleration"`, the
//!   default), 3 (`"jerk"`) or 4 (`"snap"`, the paper's);
//! - first knot: `psi(0)` = the first waypoint's yaw or 0, derivatives 1..3 zero (hover);
//!   last knot: derivatives 1..3 zero, the value fixed only when the last waypoint has a yaw;
//! - waypoint yaw values where given, in the chart active at the waypoint instant;
//! - derivatives 0..4 continuous at knots inside one chart, whatever the objective;
//! - at a chart switch: right - left = the reset (16) on derivatives 0..3:
//!   N to S `psi_S = psi_N + 2 atan2(a, b)`, S to N its inverse, on the value and on
//!   derivatives 1..3, `d^k/dt^k [2 atan2(a(t), b(t))]` evaluated exactly with jets of `b3`.
//!   Then `q_N(b3) (x) q_psi(psi_N) = +-q_S(b3) (x) q_psi(psi_S)` holds as functions of time
//!   to third order at the switch, so the attitude, body rates and angular accelerations are
//!   continuous there (checked numerically in the tests).
//!
//! The program and its banded, verified solve: [`crate::flatness::yaw_program`].

use crate::flatness::charts::{ChartInterval, chart_at};
use crate::flatness::thrust::ThrustAxis;
use crate::flatness::yaw_program::YawProgram;
use crate::model::error::PlanError;
use crate::model::mode::Chart;
use crate::model::problem::Problem;
use crate::numerics::jet::{Jet, poly_jet};
use crate::numerics::poly::locate;

/// One yaw piece, chart-local value, monomial coefficients in local time.
#[derive(Clone, Debug, PartialEq)]
pub struct YawPiece {
    /// s.
    pub start: f64,
    /// s.
    pub duration: f64,
    /// Chart in which the yaw value is expressed.
    pub chart: Chart,
    /// Coefficient of tau^i, SI.
    pub coeffs: [f64; 8],
}

/// Two yaw knots closer than this are one knot, s.
pub(crate) const KNOT_MERGE: f64 = 1e-9;

/// Derivatives 0..3 of `2 atan2(a(t), b(t))` at global time `t` (segment owning `t`), the
/// jump `psi_S - psi_N` of the reset (16).
pub(crate) fn reset_jump(axes: &[ThrustAxis], knots: &[f64], t: f64) -> [f64; 4] {
    let (j, tau) = locate(knots, t);
    let mut b3 = axes[j].b3_jet::<4>(tau);
    // Branch: atan2 jumps by 2 pi where a = 0 and b < 0 (e.g. every planar flip in the y-z
    // plane). A rounding-level |a| is treated as +0 so that the branch (and with it the
    // yaw after the switch) does not depend on the sign of rounding noise.
    if b3[0].c[0].abs() <= 1e-12 * b3[1].c[0].abs() {
        b3[0].c[0] = 0.0;
    }
    let d: Jet<4> = b3[0].atan2(b3[1]).scale(2.0);
    d.derivatives()
}

/// Offsets `right - left` of yaw derivatives 0..3 for a chart switch `from -> to` at `t`.
pub(crate) fn reset_offsets(
    axes: &[ThrustAxis],
    knots: &[f64],
    t: f64,
    from: Chart,
    to: Chart,
) -> [f64; 4] {
    let d = reset_jump(axes, knots, t);
    match (from, to) {
        (Chart::N, Chart::S) => d,
        (Chart::S, Chart::N) => [-d[0], -d[1], -d[2], -d[3]],
        _ => [0.0; 4],
    }
}

/// A yaw knot: time, waypoint index if any, chart switch `(from, to)` and its instant if any.
type YawKnot = (f64, Option<usize>, Option<(Chart, Chart, f64)>);

/// The yaw knots: every waypoint instant and every chart-switch instant, sorted; a chart
/// switch within [`KNOT_MERGE`] of a waypoint shares its knot (at the waypoint instant; the
/// switch itself stays on its guard).
fn yaw_knots(knots: &[f64], charts: &[ChartInterval]) -> Vec<YawKnot> {
    let mut yk: Vec<YawKnot> = Vec::with_capacity(knots.len() + charts.len());
    let mut w = 0;
    for (i, &t) in knots.iter().enumerate() {
        // chart switches strictly before this waypoint (and not merged with it)
        while w + 1 < charts.len() && charts[w + 1].start < t - KNOT_MERGE {
            let c = charts[w + 1].start;
            yk.push((c, None, Some((charts[w].chart, charts[w + 1].chart, c))));
            w += 1;
        }
        let mut sw = None;
        if w + 1 < charts.len() && (charts[w + 1].start - t).abs() <= KNOT_MERGE {
            let c = charts[w + 1].start;
            sw = Some((charts[w].chart, charts[w + 1].chart, c));
            w += 1;
        }
        yk.push((t, Some(i), sw));
    }
    yk
}

/// Runs the yaw pass. `knots` are the waypoint instants, `charts` the chart intervals and
/// `axes` the segments' thrust axes.
///
/// Knots at every waypoint and every chart switch (two instants within `KNOT_MERGE` are
/// one knot; nothing else is merged, moved or dropped, however short a piece). The program
/// (`crate::flatness::yaw_program`) minimises `integral (psi^(K))^2` with `K` from
/// `problem.yaw_objective`, subject to: `psi(0)` = the first waypoint's yaw or 0, derivatives
/// 1..3 zero at both ends, waypoint yaw values in the chart active at the waypoint (the new
/// chart at a knot shared with a switch), derivatives 0..4 continuous at knots inside a chart
/// and the reset (16) on derivatives 0..3 at a chart switch. The banded solve is verified
/// (equalities to `crate::flatness::yaw_program::EQUALITY_TOL` relative); a failure is a
/// [`PlanError::Flatness`].
pub fn yaw_pass(
    problem: &Problem,
    knots: &[f64],
    charts: &[ChartInterval],
    axes: &[ThrustAxis],
) -> Result<Vec<YawPiece>, PlanError> {
    let (program, starts) = yaw_program(problem, knots, charts, axes);
    let solution = crate::flatness::yaw_program::solve(&program).map_err(|e| {
        PlanError::Flatness(format!(
            "yaw pass: the minimum-{} yaw program ({} pieces): {e}",
            problem.yaw_objective.name(),
            program.durations.len()
        ))
    })?;
    Ok(solution
        .coeffs
        .into_iter()
        .zip(starts.iter().zip(&program.durations))
        .map(|(coeffs, (&start, &duration))| YawPiece {
            start,
            duration,
            chart: chart_at(charts, start + 0.5 * duration),
            coeffs,
        })
        .collect())
}

/// The yaw program of [`yaw_pass`] and its knot instants (the pieces' starts, then the end).
pub(crate) fn yaw_program(
    problem: &Problem,
    knots: &[f64],
    charts: &[ChartInterval],
    axes: &[ThrustAxis],
) -> (YawProgram, Vec<f64>) {
    let yk = yaw_knots(knots, charts);
    let n = yk.len() - 1;
    let durations: Vec<f64> = yk.windows(2).map(|w| w[1].0 - w[0].0).collect();
    let mut values = vec![None; n + 1];
    let mut offsets = vec![[0.0; 4]; n + 1];
    let mut switch = vec![false; n + 1];
    for (k, &(_, wp, sw)) in yk.iter().enumerate() {
        if let Some((from, to, ts)) = sw {
            offsets[k] = reset_offsets(axes, knots, ts, from, to);
            switch[k] = true;
        }
        values[k] = wp.and_then(|i| problem.waypoints[i].yaw);
    }
    let program = YawProgram {
        durations,
        order: problem.yaw_objective.order(),
        first: problem.waypoints[0].yaw.unwrap_or(0.0),
        values,
        offsets,
        switch,
    };
    (program, yk.iter().map(|k| k.0).collect())
}

/// Index of the yaw piece owning `t` (a piece boundary belongs to the piece that starts
/// there; the end time to the last piece).
pub(crate) fn piece_index(pieces: &[YawPiece], t: f64) -> usize {
    let i = pieces.partition_point(|p| p.start <= t);
    i.saturating_sub(1).min(pieces.len() - 1)
}

/// Jet of the chart-local yaw at global time `t`, and the chart of its piece.
#[inline]
pub(crate) fn yaw_jet<const N: usize>(pieces: &[YawPiece], t: f64) -> (Jet<N>, Chart) {
    let p = &pieces[piece_index(pieces, t)];
    (poly_jet(&p.coeffs, t - p.start), p.chart)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reset on derivatives 0..3 makes the attitude jets of both charts agree to third
    /// order (up to the quaternion sign) for random smooth b3(t) and psi_N(t).
    #[test]
    fn reset_on_jets_makes_the_attitude_agree_to_third_order() {
        use crate::flatness::state::attitude;
        use crate::numerics::jet::{Jet, Vec3J};
        let mut rng = crate::test_util::Rng(99);
        let mut rnd = || rng.range(-1.0, 1.0);
        let mut ran = 0;
        for _ in 0..100 {
            let v: Vec3J<4> = std::array::from_fn(|_| Jet {
                c: [rnd(), rnd(), rnd(), rnd()],
            });
            let n = crate::numerics::jet::norm(&v);
            if n.c[0] < 0.2 || (v[2].c[0] / n.c[0]).abs() > 0.9 {
                continue;
            }
            ran += 1;
            let b3: Vec3J<4> = [v[0] / n, v[1] / n, v[2] / n];
            let psi_n = Jet {
                c: [3.0 * rnd(), rnd(), rnd(), rnd()],
            };
            let d = b3[0].atan2(b3[1]).scale(2.0);
            let qn = attitude(&b3, psi_n, Chart::N);
            let qs = attitude(&b3, psi_n + d, Chart::S);
            let sign = if (0..4).map(|i| qn[i].c[0] * qs[i].c[0]).sum::<f64>() < 0.0 {
                -1.0
            } else {
                1.0
            };
            for i in 0..4 {
                for k in 0..4 {
                    assert!(
                        (qn[i].c[k] - sign * qs[i].c[k]).abs() < 1e-10,
                        "component {i} order {k}"
                    );
                }
            }
            // without the derivative offsets (value only) the first derivative differs
            let mut d0 = Jet::<4>::constant(d.c[0]);
            d0.c[1] = 0.0;
            let qs0 = attitude(&b3, psi_n + d0, Chart::S);
            let diff: f64 = (0..4)
                .map(|i| (qn[i].c[1] - sign * qs0[i].c[1]).abs())
                .sum();
            if d.c[1].abs() > 1e-3 {
                assert!(diff > 1e-6);
            }
        }
        assert!(ran > 40, "{ran}");
    }
}
