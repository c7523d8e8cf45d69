//! N/S chart intervals from the translational trajectory (guards 13-14 with hysteresis).
//!
//! With `c(t) = b3 . e3` (continuous over the whole trajectory, free-fall switches included,
//! see [`crate::flatness::thrust`]), the first chart is N if `c(0) >= 0`, else S. In N the guard (13)
//! fires when `c` falls to `-alpha`; in S the guard (14) fires when `c` rises to `+alpha`
//! (written with `b3` instead of `eta F/|F|`; `alpha` = `chart_hysteresis`).
//!
//! Crossings are found by root finding, not by sampling. On a segment `b3 = sign G/|G|`, so
//! `c = +-alpha` exactly where the *squared guard polynomial*
//!
//! ```text
//!     P(tau) = (1 - alpha^2) Gz^2 - alpha^2 (Gx^2 + Gy^2) = |G|^2 (c - alpha) (c + alpha)
//! ```
//!
//! vanishes. All real roots of `P` in `[0, T]` are isolated by recursive derivative-root
//! isolation (the roots of `P'` split `[0, T]` into monotone pieces, each holding at most one
//! root, found by Newton safeguarded by bisection), in scaled time `u = tau/T`. Between consecutive
//! roots (and knots) `c -+ alpha` keeps its sign, so testing `c` at the midpoint of each
//! piece tells whether the active guard holds there; the switching instant is then refined
//! by bisection on `c(t) -+ alpha` itself to 1e-12 s. A tangency (`c` touching `-+alpha`
//! without crossing) is not a switch.
//!
//! Edge cases: a crossing within [`KNOT_SNAP`] (1e-9 s, the yaw pass's knot merge) of the end
//! time is one instant with the end and dropped (the old chart is kept to the end); one within
//! 1e-9 s of the start, or two switches closer than that, is a [`PlanError::Flatness`]. A crossing within
//! [`POSTURE_SEPARATION`] (1e-8 s) of a posture-switch instant is moved to that distance (same
//! side), so that a flip and a chart switch never share an instant. Crossings near other
//! waypoint knots are left exact: the yaw pass keeps a knot at each, however close
//! ([`crate::flatness::yaw::yaw_pass`]).

use crate::flatness::thrust::ThrustAxis;
use crate::model::error::PlanError;
use crate::model::mode::Chart;
use crate::numerics::poly::locate;

/// One chart interval `[start, end]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChartInterval {
    /// s.
    pub start: f64,
    /// s.
    pub end: f64,
    /// Chart used on the interval.
    pub chart: Chart,
}

/// Chart switches closer than this to the start, the end or each other are not resolved, s
/// (the yaw pass's [`crate::flatness::yaw::KNOT_MERGE`]).
pub(crate) const KNOT_SNAP: f64 = crate::flatness::yaw::KNOT_MERGE;

/// A chart switch is kept at least this far from a posture-switch instant, s.
pub(crate) const POSTURE_SEPARATION: f64 = 1e-8;

/// Accuracy of the switching instants, s.
pub(crate) const SWITCH_TIME_TOL: f64 = 1e-12;

/// `c(t) = b3(t) . e3` at global time `t` (segment owning `t` by [`locate`]).
pub(crate) fn vertical_component(axes: &[ThrustAxis], knots: &[f64], t: f64) -> f64 {
    let (j, tau) = locate(knots, t);
    axes[j].b3(tau)[2]
}

/// The squared guard polynomial `P(u)` of one segment in scaled time `u = tau / T`
/// (ascending powers, normalised to max |coefficient| = 1 when not identically zero).
pub(crate) fn guard_polynomial(axis: &ThrustAxis, alpha: f64) -> Vec<f64> {
    let n = axis.len;
    let t = axis.duration;
    // G in scaled time.
    let mut g = [[0.0; 6]; 3];
    for ax in 0..3 {
        let mut p = 1.0;
        for i in 0..n {
            g[ax][i] = axis.g[ax][i] * p;
            p *= t;
        }
    }
    let mut out = vec![0.0; 2 * n - 1];
    let a2 = alpha * alpha;
    for i in 0..n {
        for j in 0..n {
            out[i + j] +=
                (1.0 - a2) * g[2][i] * g[2][j] - a2 * (g[0][i] * g[0][j] + g[1][i] * g[1][j]);
        }
    }
    let m = out.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if m > 0.0 && m.is_finite() {
        for c in out.iter_mut() {
            *c /= m;
        }
    }
    out
}

/// Chart intervals covering `[0, knots.last()]` for the segments' thrust axes.
/// `alpha` in (0, 1) is the hysteresis of guards (13)-(14).
pub(crate) fn chart_intervals(
    axes: &[ThrustAxis],
    knots: &[f64],
    alpha: f64,
) -> Result<Vec<ChartInterval>, PlanError> {
    let end = *knots.last().unwrap();
    let c0 = axes[0].b3(0.0)[2];
    let first = if c0 >= 0.0 { Chart::N } else { Chart::S };
    let switches = guard_switches(axes, knots, alpha, first);
    let snapped = snap_switches(axes, knots, end, &switches)?;
    let mut out = Vec::with_capacity(snapped.len() + 1);
    let mut start = 0.0;
    let mut cur = first;
    for (t, ch) in snapped {
        out.push(ChartInterval {
            start,
            end: t,
            chart: cur,
        });
        start = t;
        cur = ch;
    }
    out.push(ChartInterval {
        start,
        end,
        chart: cur,
    });
    Ok(out)
}

/// The instants where guards (13)-(14) fire, starting in chart `first`, with the chart
/// entered at each.
fn guard_switches(
    axes: &[ThrustAxis],
    knots: &[f64],
    alpha: f64,
    first: Chart,
) -> Vec<(f64, Chart)> {
    let mut chart = first;
    let mut switches: Vec<(f64, Chart)> = Vec::new();
    let mut prev_t = 0.0;
    for (j, ax) in axes.iter().enumerate() {
        let t0 = knots[j];
        let tj = ax.duration;
        let p = guard_polynomial(ax, alpha);
        let mut brk = vec![0.0];
        for u in real_roots(&p, 0.0, 1.0) {
            if u > 0.0 && u < 1.0 {
                brk.push(u * tj);
            }
        }
        brk.push(tj);
        for w in brk.windows(2) {
            if !(w[1] > w[0]) {
                continue;
            }
            let mid = 0.5 * (w[0] + w[1]);
            let cm = ax.b3(mid)[2];
            let fires = match chart {
                Chart::N => cm < -alpha,
                Chart::S => cm > alpha,
            };
            let tm = t0 + mid;
            if fires {
                let target = if chart == Chart::N { -alpha } else { alpha };
                // Bracket: the polynomial root w[0] +- 1e-10 s when it brackets the crossing
                // of c itself (the usual case), else the two midpoints.
                let r = t0 + w[0];
                let (lo, hi) = ((r - 1e-10).max(prev_t), (r + 1e-10).min(tm));
                let h = |t: f64| vertical_component(axes, knots, t) - target;
                let tight = (h(lo) > 0.0) != (h(hi) > 0.0) && (h(prev_t) > 0.0) == (h(lo) > 0.0);
                let ts = if tight {
                    bisect_crossing(axes, knots, target, lo, hi)
                } else {
                    bisect_crossing(axes, knots, target, prev_t, tm)
                };
                chart = match chart {
                    Chart::N => Chart::S,
                    Chart::S => Chart::N,
                };
                switches.push((ts, chart));
            }
            prev_t = tm;
        }
    }
    switches
}

/// Snap switches near waypoint knots (see the module notes); `end` is the last knot.
fn snap_switches(
    axes: &[ThrustAxis],
    knots: &[f64],
    end: f64,
    switches: &[(f64, Chart)],
) -> Result<Vec<(f64, Chart)>, PlanError> {
    let mut snapped: Vec<(f64, Chart)> = Vec::with_capacity(switches.len());
    for (i, &(ts, ch)) in switches.iter().enumerate() {
        if ts < KNOT_SNAP {
            return Err(PlanError::Flatness(format!(
                "chart switch at t = {ts:.3e} s, within {KNOT_SNAP:e} s of the start"
            )));
        }
        if end - ts < KNOT_SNAP {
            if i + 1 == switches.len() {
                break; // keep the old chart to the end
            }
            return Err(PlanError::Flatness(format!(
                "chart switches closer than {KNOT_SNAP:e} s near t = {ts:.6} s"
            )));
        }
        let t = off_posture_switches(axes, knots, ts);
        if let Some(&(tp, _)) = snapped.last()
            && t - tp < KNOT_SNAP
        {
            return Err(PlanError::Flatness(format!(
                "chart switches closer than {KNOT_SNAP:e} s near t = {t:.6} s"
            )));
        }
        snapped.push((t, ch));
    }
    Ok(snapped)
}

/// Keep a chart switch at `ts` off a posture-switch instant (a flip and a chart switch at
/// the same instant is not an edge of the mode graph).
fn off_posture_switches(axes: &[ThrustAxis], knots: &[f64], ts: f64) -> f64 {
    // Knots are increasing and a move only goes to k +- POSTURE_SEPARATION from a knot
    // within POSTURE_SEPARATION: only the knots from ts - POSTURE_SEPARATION up to the
    // (moving) t + POSTURE_SEPARATION can act, so scan just those (linear overall).
    let mut t = ts;
    let first = knots[..axes.len()].partition_point(|&k| k <= ts - POSTURE_SEPARATION);
    for (j, ax) in axes.iter().enumerate().skip(first) {
        let k = knots[j];
        if k >= t + POSTURE_SEPARATION {
            break;
        }
        if ax.start_switch && (t - k).abs() < POSTURE_SEPARATION {
            t = if t < k {
                k - POSTURE_SEPARATION
            } else {
                k + POSTURE_SEPARATION
            };
        }
    }
    t
}

/// Index of the chart interval owning `t` (at a switch instant: the interval that starts
/// there; the end time belongs to the last interval).
pub(crate) fn interval_index(charts: &[ChartInterval], t: f64) -> usize {
    // Largest i with charts[i].start <= t.
    let i = charts.partition_point(|c| c.start <= t);
    i.saturating_sub(1).min(charts.len() - 1)
}

/// The chart active at `t` (see [`interval_index`]).
pub(crate) fn chart_at(charts: &[ChartInterval], t: f64) -> Chart {
    charts[interval_index(charts, t)].chart
}

/// Bisection on `h(t) = c(t) - target` between `lo` (where the guard does not hold) and `hi`
/// (where it does), to [`SWITCH_TIME_TOL`].
fn bisect_crossing(axes: &[ThrustAxis], knots: &[f64], target: f64, lo: f64, hi: f64) -> f64 {
    let h = |t: f64| vertical_component(axes, knots, t) - target;
    let (mut lo, mut hi) = (lo, hi);
    let s_lo = h(lo).signum();
    for _ in 0..200 {
        if hi - lo <= SWITCH_TIME_TOL {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let hm = h(mid);
        if hm == 0.0 {
            return mid;
        }
        if hm.signum() == s_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // The instant where the guard fires: take the midpoint of the final bracket.
    0.5 * (lo + hi)
}

use crate::numerics::poly::horner as eval;

/// All real roots of the polynomial `p` (ascending coefficients) in `[a, b]`, sorted, by
/// recursive derivative-root isolation. Roots of even multiplicity are found only when the
/// polynomial's computed value is exactly zero or changes sign there; an identically zero
/// polynomial has no roots reported.
pub(crate) fn real_roots(p: &[f64], a: f64, b: f64) -> Vec<f64> {
    let mut n = p.len();
    while n > 0 && p[n - 1] == 0.0 {
        n -= 1;
    }
    let p = &p[..n];
    if n <= 1 {
        return Vec::new();
    }
    if n == 2 {
        let r = -p[0] / p[1];
        return if r >= a && r <= b {
            vec![r]
        } else {
            Vec::new()
        };
    }
    let dp: Vec<f64> = (1..n).map(|i| p[i] * i as f64).collect();
    let crit = real_roots(&dp, a, b);
    let mut pts = Vec::with_capacity(crit.len() + 2);
    pts.push(a);
    for c in crit {
        if c > a && c < b {
            pts.push(c);
        }
    }
    pts.push(b);
    let mut out: Vec<f64> = Vec::new();
    let push = |r: f64, out: &mut Vec<f64>| {
        if out.last().is_none_or(|&l| r > l) {
            out.push(r);
        }
    };
    for w in pts.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        let (v0, v1) = (eval(p, x0), eval(p, x1));
        if v0 == 0.0 {
            push(x0, &mut out);
            continue;
        }
        if v0.signum() != v1.signum() && v1 != 0.0 {
            push(monotone_root(p, &dp, x0, x1, v0), &mut out);
        }
    }
    if eval(p, b) == 0.0 {
        push(b, &mut out);
    }
    out
}

/// The root of `p` in `(x0, x1)` where `p` is monotone and changes sign (`v0 = p(x0)`):
/// Newton's method on the derivative `dp`, safeguarded by bisection of the sign bracket.
fn monotone_root(p: &[f64], dp: &[f64], mut x0: f64, mut x1: f64, v0: f64) -> f64 {
    let s0 = v0.signum();
    let mut x = 0.5 * (x0 + x1);
    for _ in 0..100 {
        let v = eval(p, x);
        if v == 0.0 {
            return x;
        }
        if v.signum() == s0 {
            x0 = x;
        } else {
            x1 = x;
        }
        let mut xn = x - v / eval(dp, x);
        if !(xn > x0 && xn < x1) {
            xn = 0.5 * (x0 + x1);
        }
        let tiny = 2.0 * f64::EPSILON * xn.abs().max(1e-300);
        if (xn - x).abs() <= tiny || x1 - x0 <= 2.0 * tiny {
            return xn;
        }
        x = xn;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_a_product() {
        // (x - 0.1)(x - 0.35)(x - 0.8)(x + 2)(x^2 + 1)
        let roots = [0.1, 0.35, 0.8, -2.0];
        let mut p = vec![1.0];
        for r in roots {
            p = mul(&p, &[-r, 1.0]);
        }
        p = mul(&p, &[1.0, 0.0, 1.0]);
        let found = real_roots(&p, 0.0, 1.0);
        assert_eq!(found.len(), 3, "{found:?}");
        for (f, e) in found.iter().zip([0.1, 0.35, 0.8]) {
            assert!((f - e).abs() < 1e-13, "{f} {e}");
        }
        // close roots
        let p = mul(&mul(&[-0.5, 1.0], &[-0.5 - 1e-7, 1.0]), &[-0.2, 1.0]);
        let found = real_roots(&p, 0.0, 1.0);
        assert_eq!(found.len(), 3, "{found:?}");
        assert!(
            (found[1] - 0.5).abs() < 1e-8 && (found[2] - 0.5 - 1e-7).abs() < 1e-8,
            "{found:?}"
        );
        // a root at the end of the interval and none inside
        assert_eq!(real_roots(&[-1.0, 1.0], 0.0, 1.0), vec![1.0]);
        assert!(real_roots(&[1.0, 0.0, 1.0], 0.0, 1.0).is_empty());
        assert!(real_roots(&[0.0, 0.0], 0.0, 1.0).is_empty());
    }

    fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
        let mut o = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                o[i + j] += x * y;
            }
        }
        o
    }

    #[test]
    fn interval_lookup_prefers_the_new_chart() {
        let ch = [
            ChartInterval {
                start: 0.0,
                end: 1.0,
                chart: Chart::N,
            },
            ChartInterval {
                start: 1.0,
                end: 2.0,
                chart: Chart::S,
            },
        ];
        assert_eq!(chart_at(&ch, 0.5), Chart::N);
        assert_eq!(chart_at(&ch, 1.0), Chart::S);
        assert_eq!(chart_at(&ch, 2.0), Chart::S);
        assert_eq!(interval_index(&ch, -1.0), 0);
    }
}
