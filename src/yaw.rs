//! Yaw pass (paper section V, second pass): minimum-snap yaw with knots at the waypoints and
//! chart switches and the reset (16) on derivatives 0..3 at each chart switch.
//!
//! The yaw is one piecewise degree-7 polynomial axis solved with [`KnotSystem`]:
//! - knots: the waypoint instants and the chart-switch instants (merged when a switch was
//!   snapped onto a waypoint, see [`crate::charts`]);
//! - first knot: `psi(0)` = the first waypoint's yaw or 0, derivatives 1..3 zero (hover);
//!   last knot: derivatives 1..3 zero, the value fixed only when the last waypoint has a yaw;
//! - waypoint yaw values where given, in the chart active at the waypoint instant (the new
//!   chart when a switch sits on the waypoint);
//! - everything else free, so derivatives 0..3 are continuous at knots inside one chart by
//!   construction and the snap by optimality (the jerk is free there);
//! - at a chart switch the knot carries the offsets `right - left` of the reset (16):
//!   N to S `psi_S = psi_N + 2 atan2(a, b)`, S to N its inverse, on the value and on
//!   derivatives 1..3, `d^k/dt^k [2 atan2(a(t), b(t))]` evaluated exactly with jets of `b3`.
//!   Then `q_N(b3) (x) q_psi(psi_N) = +-q_S(b3) (x) q_psi(psi_S)` holds as functions of time
//!   to third order at the switch, so the attitude, body rates and angular accelerations are
//!   continuous there (checked numerically in the tests).

use crate::charts::{ChartInterval, chart_at};
use crate::error::PlanError;
use crate::jet::{Jet, poly_jet};
use crate::minsnap::{KnotSystem, hermite_segment};
use crate::mode::Chart;
use crate::poly::locate;
use crate::problem::Problem;
use crate::thrust::ThrustAxis;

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
const KNOT_MERGE: f64 = 1e-9;

/// Derivatives 0..3 of `2 atan2(a(t), b(t))` at global time `t` (segment owning `t`), the
/// jump `psi_S - psi_N` of the reset (16).
pub fn reset_jump(axes: &[ThrustAxis], knots: &[f64], t: f64) -> [f64; 4] {
    let (j, tau) = locate(knots, t);
    let b3 = axes[j].b3_jet::<4>(tau);
    let d: Jet<4> = b3[0].atan2(b3[1]).scale(2.0);
    d.derivatives()
}

/// Offsets `right - left` of yaw derivatives 0..3 for a chart switch `from -> to` at `t`.
pub fn reset_offsets(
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

/// Runs the yaw pass. `knots` are the waypoint instants, `charts` the chart intervals and
/// `axes` the segments' thrust axes.
pub fn yaw_pass(
    problem: &Problem,
    knots: &[f64],
    charts: &[ChartInterval],
    axes: &[ThrustAxis],
) -> Result<Vec<YawPiece>, PlanError> {
    // Yaw knots: (time, waypoint index if any, chart switch (from, to) if any).
    let mut yk: Vec<(f64, Option<usize>, Option<(Chart, Chart)>)> = knots
        .iter()
        .enumerate()
        .map(|(i, &t)| (t, Some(i), None))
        .collect();
    for w in charts.windows(2) {
        let t = w[1].start;
        let sw = Some((w[0].chart, w[1].chart));
        match yk.iter_mut().find(|k| (k.0 - t).abs() <= KNOT_MERGE) {
            Some(k) => k.2 = sw,
            None => yk.push((t, None, sw)),
        }
    }
    yk.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = yk.len();
    let durations: Vec<f64> = yk.windows(2).map(|w| w[1].0 - w[0].0).collect();
    if let Some(d) = durations.iter().find(|&&d| !(d > 0.0)) {
        return Err(PlanError::Flatness(format!(
            "yaw pass: a yaw piece of duration {d:e} s"
        )));
    }
    let mut fixed = vec![[false; 4]; n];
    let mut values = vec![[0.0; 4]; n];
    let mut offsets = vec![[0.0; 4]; n];
    for (k, &(t, wp, sw)) in yk.iter().enumerate() {
        if let Some((from, to)) = sw {
            offsets[k] = reset_offsets(axes, knots, t, from, to);
        }
        if let Some(i) = wp {
            if let Some(psi) = problem.waypoints[i].yaw {
                // Given in the chart active at the waypoint (the new chart at a switch);
                // KnotSystem values are left-side values: left = right - offset.
                fixed[k][0] = true;
                values[k][0] = psi - offsets[k][0];
            }
        }
    }
    // First knot: psi(0) (waypoint yaw or 0), derivatives 1..3 zero; no jump at t = 0.
    offsets[0] = [0.0; 4];
    fixed[0] = [true; 4];
    values[0] = [problem.waypoints[0].yaw.unwrap_or(0.0), 0.0, 0.0, 0.0];
    // Last knot: derivatives 1..3 zero (the value is fixed above when given).
    offsets[n - 1] = [0.0; 4];
    for d in 1..4 {
        fixed[n - 1][d] = true;
        values[n - 1][d] = 0.0;
    }
    let sys = KnotSystem::new(&durations, &fixed)
        .ok_or_else(|| PlanError::Flatness("yaw pass: singular minimum-snap system".to_string()))?;
    let (left, _cost) = sys.solve(&values, &offsets);
    let mut pieces = Vec::with_capacity(n - 1);
    for k in 0..n - 1 {
        let mut d0 = left[k];
        for d in 0..4 {
            d0[d] += offsets[k][d];
        }
        let coeffs = hermite_segment(d0, left[k + 1], durations[k]);
        if coeffs.iter().any(|c| !c.is_finite()) {
            return Err(PlanError::Flatness(
                "yaw pass: non-finite yaw coefficients".to_string(),
            ));
        }
        pieces.push(YawPiece {
            start: yk[k].0,
            duration: durations[k],
            chart: chart_at(charts, yk[k].0),
            coeffs,
        });
    }
    Ok(pieces)
}

/// Index of the yaw piece owning `t` (a piece boundary belongs to the piece that starts
/// there; the end time to the last piece).
pub fn piece_index(pieces: &[YawPiece], t: f64) -> usize {
    let i = pieces.partition_point(|p| p.start <= t);
    i.saturating_sub(1).min(pieces.len() - 1)
}

/// Jet of the chart-local yaw at global time `t`, and the chart of its piece.
#[inline]
pub fn yaw_jet<const N: usize>(pieces: &[YawPiece], t: f64) -> (Jet<N>, Chart) {
    let p = &pieces[piece_index(pieces, t)];
    (poly_jet(&p.coeffs, t - p.start), p.chart)
}
