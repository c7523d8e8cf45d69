//! Yaw pass (paper section V, second pass): minimum-snap yaw with knots at the waypoints and
//! chart switches and the reset (16) on derivatives 0..3 at each chart switch.
//!
//! The yaw is one piecewise degree-7 polynomial axis solved with [`KnotSystem`]:
//! - knots: the waypoint instants and the chart-switch instants (merged when a switch was
//!   snapped onto a waypoint, see [`crate::flatness::charts`]);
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

use crate::flatness::charts::{ChartInterval, chart_at};
use crate::model::error::PlanError;
use crate::numerics::jet::{Jet, poly_jet};
use crate::translation::minsnap::{KnotSystem, hermite_segment};
use crate::model::mode::Chart;
use crate::numerics::poly::locate;
use crate::model::problem::Problem;
use crate::flatness::thrust::ThrustAxis;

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

/// A chart switch closer than this fraction of the adjacent segments' durations to an
/// interior waypoint knot would make a short yaw piece (an ill-conditioned yaw solve: the
/// knot-derivative system degrades like (piece / segment)^-7). See [`yaw_pass`].
pub const NEAR_KNOT_FRACTION: f64 = 0.05;

/// A yaw knot: time, waypoint index if any, chart switch `(from, to)` if any.
type YawKnot = (f64, Option<usize>, Option<(Chart, Chart)>);

/// Yaw pieces shorter than this are not solved, s.
pub const MIN_PIECE: f64 = 1e-6;

/// Largest |c| at a waypoint for a chart switch to be moved onto it, and for the old chart
/// to be kept to the end (both charts are regular well inside |c| < 1); raised to
/// `(1 + alpha)/2` for a hysteresis alpha above 0.9.
const SNAP_MAX_ABS_C: f64 = 0.95;

/// Runs the yaw pass. `knots` are the waypoint instants, `charts` the chart intervals and
/// `axes` the segments' thrust axes.
///
/// Near-knot rules (a chart switch close to a waypoint knot would make a short yaw piece: the
/// knot-derivative system degrades like `(piece / neighbour)^-7`). "Close" to an interior
/// waypoint means within `min(0.05 max(T_l, T_r), 0.5 min(T_l, T_r))` of it (`T_l`, `T_r` the
/// adjacent segment durations, 0.05 = [`NEAR_KNOT_FRACTION`]); close to the end, within 5 % of
/// the last segment.
/// - Close to the end time: the last chart switch is dropped (the old chart kept to the end)
///   when the old chart stays regular there (`c > -0.95` for N, `c < 0.95` for S on 33
///   instants of the remainder).
/// - Close to an interior waypoint without a yaw value: the waypoint is not made a yaw knot
///   (the yaw is one polynomial across it; the chart switch stays exactly on the guard).
/// - Close to an interior waypoint with a yaw value that is not a posture switch: the chart
///   switch is moved onto the waypoint (`charts` is updated; the guard value is then missed by
///   about `|c'|` times the shift), provided `|c| <= 0.95` there.
/// - Otherwise the short piece is kept; pieces shorter than [`MIN_PIECE`] are a
///   [`PlanError::Flatness`].
///
/// The knot-derivative solve is [`KnotSystem`]; when it reports a singular system (its pivot
/// test rejects strongly disparate piece durations) a dense, Jacobi-scaled, fully pivoted
/// solve of the same program is used instead ([`dense_knot_solve`]).
pub fn yaw_pass(
    problem: &Problem,
    knots: &[f64],
    charts: &mut Vec<ChartInterval>,
    axes: &[ThrustAxis],
) -> Result<Vec<YawPiece>, PlanError> {
    let nk = knots.len();
    let end = knots[nk - 1];
    let c_at = |t: f64| crate::flatness::charts::vertical_component(axes, knots, t);
    // Both charts are regular well inside |c| < 1.
    let c_max = SNAP_MAX_ABS_C.max(0.5 * (1.0 + problem.chart_hysteresis));
    // End rule.
    if charts.len() >= 2 {
        let last = charts.len() - 1;
        let t = charts[last].start;
        if end - t < NEAR_KNOT_FRACTION * (end - knots[nk - 2]) {
            let old = charts[last - 1].chart;
            let regular = (0..=32).all(|i| {
                let c = c_at(t + (end - t) * i as f64 / 32.0);
                match old {
                    Chart::N => c > -c_max,
                    Chart::S => c < c_max,
                }
            });
            if regular {
                charts.pop();
                charts[last - 1].end = end;
            }
        }
    }
    // Interior waypoint rules.
    let mut keep_wp = vec![true; nk];
    for s in 1..charts.len() {
        let t = charts[s].start;
        for i in 1..nk.saturating_sub(1) {
            let tw = knots[i];
            let (tl, tr) = (tw - knots[i - 1], knots[i + 1] - tw);
            let reach = (NEAR_KNOT_FRACTION * tl.max(tr)).min(0.5 * tl.min(tr));
            if (t - tw).abs() >= reach {
                continue;
            }
            if problem.waypoints[i].yaw.is_none() {
                keep_wp[i] = false;
            } else if !axes[i].start_switch {
                let inside = charts[s - 1].start < tw && tw < charts[s].end;
                if c_at(tw).abs() <= c_max && inside {
                    charts[s - 1].end = tw;
                    charts[s].start = tw;
                }
            }
        }
    }
    // Yaw knots: (time, waypoint index if any, chart switch (from, to) if any).
    let mut yk: Vec<YawKnot> = knots
        .iter()
        .enumerate()
        .filter(|(i, _)| keep_wp[*i])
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
    if let Some(k) = durations.iter().position(|&d| !(d >= MIN_PIECE)) {
        return Err(PlanError::Flatness(format!(
            "yaw pass: a yaw piece of {:.3e} s at t = {:.6} s (a chart switch too close to a waypoint with a yaw value)",
            durations[k], yk[k].0
        )));
    }
    let mut fixed = vec![[false; 4]; n];
    let mut values = vec![[0.0; 4]; n];
    let mut offsets = vec![[0.0; 4]; n];
    for (k, &(t, wp, sw)) in yk.iter().enumerate() {
        if let Some((from, to)) = sw {
            offsets[k] = reset_offsets(axes, knots, t, from, to);
        }
        if let Some(psi) = wp.and_then(|i| problem.waypoints[i].yaw) {
            // Given in the chart active at the waypoint (the new chart at a switch);
            // KnotSystem values are left-side values: left = right - offset.
            fixed[k][0] = true;
            values[k][0] = psi - offsets[k][0];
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
    let left = match KnotSystem::new(&durations, &fixed) {
        Some(sys) => sys.solve(&values, &offsets).0,
        None => dense_knot_solve(&durations, &fixed, &values, &offsets).ok_or_else(|| {
            PlanError::Flatness("yaw pass: singular minimum-snap system".to_string())
        })?,
    };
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

/// Dense solve of the knot-derivative minimum-snap program (same conventions as
/// [`KnotSystem::solve`]: values and results are left-side derivatives, piece `j` starts at
/// `x_j + offsets_j`): assembles the Hessian from [`hermite_segment`] and the exact snap
/// Gram matrix, eliminates the fixed unknowns, Jacobi-scales and solves with full pivoting.
pub fn dense_knot_solve(
    durations: &[f64],
    fixed: &[[bool; 4]],
    values: &[[f64; 4]],
    offsets: &[[f64; 4]],
) -> Option<Vec<[f64; 4]>> {
    use nalgebra::{DMatrix, DVector};
    let n = durations.len();
    let nu = 4 * (n + 1);
    let mut a = DMatrix::<f64>::zeros(nu, nu);
    let mut g = DVector::<f64>::zeros(nu);
    for (j, &t) in durations.iter().enumerate() {
        // C: monomial coefficients from the 8 boundary derivatives.
        let mut c = [[0.0; 8]; 8];
        for col in 0..8 {
            let mut d0 = [0.0; 4];
            let mut d1 = [0.0; 4];
            if col < 4 {
                d0[col] = 1.0;
            } else {
                d1[col - 4] = 1.0;
            }
            let m = hermite_segment(d0, d1, t);
            for (row, v) in m.iter().enumerate() {
                c[row][col] = *v;
            }
        }
        let mut q = [[0.0; 8]; 8];
        for i in 4..8 {
            for k in 4..8 {
                let p = (i + k - 7) as i32;
                q[i][k] =
                    crate::numerics::poly::falling(i, 4) * crate::numerics::poly::falling(k, 4) * t.powi(p) / p as f64;
            }
        }
        let mut h = [[0.0; 8]; 8];
        for r in 0..8 {
            for s in 0..8 {
                let mut acc = 0.0;
                for i in 4..8 {
                    for k in 4..8 {
                        acc += c[i][r] * q[i][k] * c[k][s];
                    }
                }
                h[r][s] = acc;
            }
        }
        let idx = |r: usize| {
            if r < 4 {
                4 * j + r
            } else {
                4 * (j + 1) + r - 4
            }
        };
        for r in 0..8 {
            for s in 0..8 {
                a[(idx(r), idx(s))] += h[r][s];
            }
            for s in 0..4 {
                g[idx(r)] += h[r][s] * offsets[j][s];
            }
        }
    }
    let free: Vec<usize> = (0..nu).filter(|&i| !fixed[i / 4][i % 4]).collect();
    let mut x = vec![[0.0; 4]; n + 1];
    for k in 0..=n {
        for d in 0..4 {
            if fixed[k][d] {
                x[k][d] = values[k][d];
            }
        }
    }
    if !free.is_empty() {
        let nf = free.len();
        let mut af = DMatrix::<f64>::zeros(nf, nf);
        let mut bf = DVector::<f64>::zeros(nf);
        for (p, &i) in free.iter().enumerate() {
            let mut rhs = -g[i];
            for k in 0..nu {
                if fixed[k / 4][k % 4] {
                    rhs -= a[(i, k)] * x[k / 4][k % 4];
                }
            }
            bf[p] = rhs;
            for (q, &k) in free.iter().enumerate() {
                af[(p, q)] = a[(i, k)];
            }
        }
        let s: Vec<f64> = (0..nf)
            .map(|p| {
                let d = af[(p, p)];
                if d > 0.0 { 1.0 / d.sqrt() } else { 1.0 }
            })
            .collect();
        for p in 0..nf {
            bf[p] *= s[p];
            for q in 0..nf {
                af[(p, q)] *= s[p] * s[q];
            }
        }
        let y = af.full_piv_lu().solve(&bf)?;
        for (p, &i) in free.iter().enumerate() {
            let v = y[p] * s[p];
            if !v.is_finite() {
                return None;
            }
            x[i / 4][i % 4] = v;
        }
    }
    Some(x)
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

#[cfg(test)]
mod tests {
    use super::*;

    type Case = (Vec<[bool; 4]>, Vec<[f64; 4]>, Vec<[f64; 4]>);

    fn case(durations: &[f64]) -> Case {
        let n = durations.len() + 1;
        let mut fixed = vec![[false; 4]; n];
        fixed[0] = [true; 4];
        fixed[n - 1] = [false, true, true, true];
        fixed[1][0] = true;
        let mut values = vec![[0.0; 4]; n];
        values[0] = [0.2, 0.0, 0.0, 0.0];
        values[1] = [1.0, 0.0, 0.0, 0.0];
        let mut offsets = vec![[0.0; 4]; n];
        offsets[2] = [0.5, -0.3, 0.2, 0.1];
        (fixed, values, offsets)
    }

    /// The reset on derivatives 0..3 makes the attitude jets of both charts agree to third
    /// order (up to the quaternion sign) for random smooth b3(t) and psi_N(t).
    #[test]
    fn reset_on_jets_makes_the_attitude_agree_to_third_order() {
        use crate::numerics::jet::{Jet, Vec3J};
        use crate::flatness::state::attitude;
        let mut seed = 99u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        };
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

    #[test]
    fn dense_fallback_matches_the_banded_solver() {
        let d = [1.0, 0.7, 1.3, 0.9];
        let (fixed, values, offsets) = case(&d);
        let a = KnotSystem::new(&d, &fixed)
            .unwrap()
            .solve(&values, &offsets)
            .0;
        let b = dense_knot_solve(&d, &fixed, &values, &offsets).unwrap();
        for k in 0..a.len() {
            for q in 0..4 {
                assert!(
                    (a[k][q] - b[k][q]).abs() < 1e-7 * a[k][q].abs().max(1.0),
                    "{k} {q}"
                );
            }
        }
    }

    #[test]
    fn dense_fallback_solves_disparate_pieces_optimally() {
        let d = [1.0, 0.01, 1.0];
        let (fixed, values, offsets) = case(&d);
        let x = dense_knot_solve(&d, &fixed, &values, &offsets).unwrap();
        let piece = |j: usize| {
            let mut d0 = x[j];
            for q in 0..4 {
                d0[q] += offsets[j][q];
            }
            hermite_segment(d0, x[j + 1], d[j])
        };
        // constraints
        assert!((x[1][0] - 1.0).abs() < 1e-12 && x[0] == values[0]);
        // natural conditions: snap continuous at knots 1 and 2 (jerk free there)
        for k in 1..3 {
            let l = crate::numerics::poly::eval_derivative(&piece(k - 1), 4, d[k - 1]);
            let r = crate::numerics::poly::eval_derivative(&piece(k), 4, 0.0);
            assert!(
                (l - r).abs() < 1e-5 * l.abs().max(1.0),
                "snap at {k}: {l} {r}"
            );
        }
        // and the last knot's value is free: crackle... the natural condition there is that
        // the 7th derivative vanishes at the end.
        let c = piece(2);
        assert!(
            crate::numerics::poly::eval_derivative(&c, 7, d[2]).abs() < 1e-5 * c[7].abs().max(1.0) + 1e-6
        );
    }
}
