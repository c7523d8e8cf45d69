//! Tests of the flatness chain (thrust axis, charts, yaw, states, checks) on translations
//! built by hand from chosen polynomials, and on real problems solved by the translation pass.
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::flatness::HybridTrajectory;
use crate::flatness::charts::{ChartInterval, chart_intervals};
use crate::flatness::state::allocate;
use crate::flatness::thrust::ThrustAxis;
use crate::flatness::yaw_program::YawProgram;
use crate::model::mode::{Chart, Posture};
use crate::model::problem::{Modes, Problem, Timing, Waypoint, YawObjective};
use crate::numerics::jet::{Jet, poly_jet};
use crate::numerics::poly::{NCOEF, Segment};
use crate::numerics::quat::rotate;
use crate::translation::{Outcome, Solver, Translation, TranslationProgram};

const G: f64 = 9.81;

use crate::test_util::uniform as lcg;

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Quaternions equal up to sign.
fn q_close(a: [f64; 4], b: [f64; 4], tol: f64) -> bool {
    let d1: f64 = (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
    let d2: f64 = (0..4).map(|i| (a[i] + b[i]).abs()).fold(0.0, f64::max);
    d1.min(d2) < tol
}

/// A hand-made translation: one global polynomial in `s = t - t_ref` whose acceleration is
/// `a(s) = scale(s) * u(s) - g e3` (so `F/m = scale * u`), split at `knots` into segments by
/// Taylor shifts. `acc[axis][i]` are the coefficients of the acceleration in `s`.
struct Hand {
    knots: Vec<f64>,
    t_ref: f64,
    pos: [[f64; NCOEF]; 3],
}

impl Hand {
    fn new(knots: Vec<f64>, t_ref: f64, acc: [[f64; 6]; 3], p0: [f64; 3], v0: [f64; 3]) -> Hand {
        let mut pos = [[0.0; NCOEF]; 3];
        for ax in 0..3 {
            pos[ax][0] = p0[ax];
            pos[ax][1] = v0[ax];
            for i in 0..6 {
                pos[ax][i + 2] = acc[ax][i] / ((i + 1) * (i + 2)) as f64;
            }
        }
        Hand { knots, t_ref, pos }
    }

    fn translation(&self, postures: &[Posture]) -> Translation {
        let segments = (0..self.knots.len() - 1)
            .map(|j| {
                let start = self.knots[j];
                let mut coeffs = [[0.0; NCOEF]; 3];
                for ax in 0..3 {
                    let jet: Jet<NCOEF> = poly_jet(&self.pos[ax], start - self.t_ref);
                    coeffs[ax] = jet.c;
                }
                Segment {
                    start,
                    duration: self.knots[j + 1] - start,
                    posture: postures[j],
                    coeffs,
                }
            })
            .collect::<Vec<_>>();
        let cost = segments.iter().map(|s| s.snap_cost()).sum();
        Translation {
            segments,
            cost,
            solver: Solver::FastPath,
        }
    }

    fn problem(&self, yaws: &[Option<f64>]) -> Problem {
        let tr = self.translation(&vec![Posture::Plus; self.knots.len() - 1]);
        let mut wps: Vec<Waypoint> = Vec::new();
        for (i, &t) in self.knots.iter().enumerate() {
            let (j, tau) = crate::numerics::poly::locate(&self.knots, t);
            let mut w = Waypoint::at(tr.segments[j].derivative(0, tau));
            w.yaw = yaws.get(i).copied().flatten();
            wps.push(w);
        }
        let d: Vec<f64> = self.knots.windows(2).map(|w| w[1] - w[0]).collect();
        Problem::new("hand", wps, Timing::Durations(d))
    }
}

/// A flip: F/m = (t - 2.5) u(t), u = (0.2 s + 0.05 s^2, 1 + 0.1 s + 0.02 s^3, kappa s),
/// s = t - 2.5; posture switch at waypoint 2 (t = 2.5), b3 horizontal there.
/// kappa > 0 with postures ++--: upright to inverted (N then S); with --++ inverted to
/// upright (S then N), b3 = u/|u| then.
fn flip(kappa: f64) -> Hand {
    // a = s u - g e3
    let mut acc = [[0.0; 6]; 3];
    acc[0][2] = 0.2;
    acc[0][3] = 0.05;
    acc[1][1] = 1.0;
    acc[1][2] = 0.1;
    acc[1][4] = 0.02;
    acc[2][0] = -G;
    acc[2][2] = kappa;
    Hand::new(
        vec![0.0, 1.2, 2.5, 3.6, 5.0],
        2.5,
        acc,
        [0.0, 1.0, 3.0],
        [0.1, 0.5, 0.2],
    )
}

/// Two posture switches at t = 1.5 and t = 3.0 without a flip:
/// F/m = (s - 1.5)(s - 3) u, u = (0.3, 0.2 + 0.1 s, 1); s = t; postures + - +.
fn double_switch() -> Hand {
    // (s^2 - 4.5 s + 4.5) * u
    let q = [4.5, -4.5, 1.0];
    let u: [[f64; 2]; 3] = [[0.3, 0.0], [0.2, 0.1], [1.0, 0.0]];
    let mut acc = [[0.0; 6]; 3];
    for ax in 0..3 {
        for (i, qi) in q.iter().enumerate() {
            for (k, uk) in u[ax].iter().enumerate() {
                acc[ax][i + k] += qi * uk;
            }
        }
    }
    acc[2][0] -= G;
    Hand::new(vec![0.0, 1.5, 3.0, 4.2], 0.0, acc, [0.0; 3], [0.0; 3])
}

fn build(h: &Hand, postures: &[Posture], yaws: &[Option<f64>]) -> (Problem, HybridTrajectory) {
    let p = h.problem(yaws);
    let tr = h.translation(postures);
    let traj = HybridTrajectory::build(&p, &tr).expect("flatness chain");
    (p, traj)
}

use Posture::{Minus as M, Plus as P};

// ---------------------------------------------------------------------------------------
// Thrust axis and b3 across a free-fall switch

#[test]
fn b3_is_continuous_across_free_fall_switches_and_horizontal_in_the_flip() {
    let h = flip(1.0);
    let tr = h.translation(&[P, P, M, M]);
    let p = h.problem(&[]);
    let traj = HybridTrajectory::build(&p, &tr).unwrap();
    assert_eq!(traj.switch_waypoints, vec![2]);
    let ts = 2.5;
    let b = traj.b3(ts);
    // the limit: b3 = -u/|u| at s = 0 = (0, -1, 0)
    assert!(dist3(b, [0.0, -1.0, 0.0]) < 1e-12, "{b:?}");
    for &dt in &[1e-7, 1e-5] {
        assert!(dist3(traj.b3(ts - dt), b) < 3.0 * dt, "left {dt}");
        assert!(dist3(traj.b3(ts + dt), b) < 3.0 * dt, "right {dt}");
    }
    // Away from the switch, b3 = eta F/|F| directly.
    let mut seed = 1u64;
    for _ in 0..50 {
        let t = 5.0 * lcg(&mut seed);
        if (t - ts).abs() < 1e-3 {
            continue;
        }
        let f = traj.thrust_vector(t);
        let eta = traj.posture_at(t).eta();
        let n = norm(f);
        let e = [eta * f[0] / n, eta * f[1] / n, eta * f[2] / n];
        assert!(dist3(traj.b3(t), e) < 1e-12);
    }
    let d = double_switch();
    let traj = build(&d, &[P, M, P], &[]).1;
    assert_eq!(traj.switch_waypoints, vec![1, 2]);
    for ts in [1.5, 3.0] {
        let b = traj.b3(ts);
        assert!((norm(b) - 1.0).abs() < 1e-14);
        assert!(dist3(traj.b3(ts - 1e-7), b) < 1e-6);
        assert!(dist3(traj.b3(ts + 1e-7), b) < 1e-6);
        // never inverted: b3 = u/|u| with u_z = 1 > 0
        assert!(b[2] > 0.5);
    }
    assert!(traj.charts.len() == 1 && traj.charts[0].chart == Chart::N);
}

#[test]
fn a_switch_with_zero_jerk_is_reported() {
    // a = s^2 v - g e3: F and dF/dt vanish at s = 0, waypoint 1.
    let mut acc = [[0.0; 6]; 3];
    acc[0][2] = 1.0;
    acc[2][0] = -G;
    let h = Hand::new(vec![0.0, 1.0, 2.0], 1.0, acc, [0.0; 3], [0.0; 3]);
    let err = HybridTrajectory::build(&h.problem(&[]), &h.translation(&[P, M])).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("waypoint 1") && msg.contains("transversal"),
        "{msg}"
    );
    // a posture change where the thrust is not zero
    let h = flip(1.0);
    let err = HybridTrajectory::build(&h.problem(&[]), &h.translation(&[P, M, M, M])).unwrap_err();
    assert!(err.to_string().contains("waypoint 1"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Charts

/// Independent reference for the chart logic: dense sampling of c(t), the hysteresis state
/// machine on the samples, and bisection inside the sampled bracket.
fn reference_switches(c: &dyn Fn(f64) -> f64, end: f64, alpha: f64) -> Vec<(f64, Chart)> {
    let n = 200_000;
    let mut chart = if c(0.0) >= 0.0 { Chart::N } else { Chart::S };
    let mut out = Vec::new();
    let mut prev = 0.0;
    for i in 1..=n {
        let t = end * i as f64 / n as f64;
        let ci = c(t);
        let (fires, target) = match chart {
            Chart::N => (ci < -alpha, -alpha),
            Chart::S => (ci > alpha, alpha),
        };
        if fires {
            let (mut lo, mut hi) = (prev, t);
            for _ in 0..100 {
                let m = 0.5 * (lo + hi);
                if (c(m) - target).signum() == (c(lo) - target).signum() {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            chart = if chart == Chart::N {
                Chart::S
            } else {
                Chart::N
            };
            out.push((0.5 * (lo + hi), chart));
        }
        prev = t;
    }
    out
}

#[test]
fn chart_switches_follow_the_hysteresis_exactly() {
    // Axes with chosen G (no posture switch): G = (1, 0.3 tau, Gz(tau)) with Gz a cubic that
    // makes c dip below -alpha, come back into the band, go above +alpha, and so on.
    let alpha = 0.5;
    let mk = |gz: [f64; 4], dur: f64| ThrustAxis {
        g: [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.3, 0.0, 0.0, 0.0, 0.0],
            [gz[0], gz[1], gz[2], gz[3], 0.0, 0.0],
        ],
        len: 6,
        start_switch: false,
        end_switch: false,
        duration: dur,
        eta: 1.0,
        sign: 1.0,
        mass: 1.0,
    };
    // Gz on [0, 2]: 2 - 6 tau + 3 tau^2 ... keep it continuous across the knot at t = 2 by
    // using the shifted polynomial for the second segment.
    let gz = [2.0, -6.0, 3.5, -0.4];
    let shift = |c: [f64; 4], s: f64| -> [f64; 4] {
        let j: Jet<4> = poly_jet(&c, s);
        j.c
    };
    let a0 = mk(gz, 2.0);
    let mut a1 = mk(shift(gz, 2.0), 3.0);
    // keep Gx, Gy continuous too
    a1.g[1][0] = 0.6;
    let axes = vec![a0, a1];
    let knots = vec![0.0, 2.0, 5.0];
    let c = |t: f64| crate::flatness::charts::vertical_component(&axes, &knots, t);
    let charts = chart_intervals(&axes, &knots, alpha).unwrap();
    let reference = reference_switches(&c, 5.0, alpha);
    assert!(
        reference.len() >= 2,
        "test trajectory must switch: {reference:?}"
    );
    assert_eq!(
        charts.len(),
        reference.len() + 1,
        "{charts:?} vs {reference:?}"
    );
    assert_eq!(charts[0].start, 0.0);
    assert_eq!(charts.last().unwrap().end, 5.0);
    for (w, (t, ch)) in charts.windows(2).zip(&reference) {
        assert_eq!(w[0].end, w[1].start);
        assert_eq!(w[1].chart, *ch);
        assert!((w[1].start - t).abs() < 1e-9, "{} vs {t}", w[1].start);
        let target = if *ch == Chart::S { -alpha } else { alpha };
        assert!((c(w[1].start) - target).abs() < 1e-9);
    }
    check_chart_validity(&charts, &c, alpha);
}

#[test]
fn chart_hysteresis_ignores_returns_into_the_band() {
    // c: 0.9 -> -0.72 -> -0.2 -> -0.85 -> 0.3 on one segment: crosses -alpha four times and
    // never reaches +alpha, so exactly one switch (N -> S at the first crossing).
    let alpha = 0.5;
    let axis = ThrustAxis {
        g: [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0; 6],
            [2.06, -9.4505, 9.52725, -3.5495, 0.43275, 0.0],
        ],
        len: 6,
        start_switch: false,
        end_switch: false,
        duration: 4.0,
        eta: 1.0,
        sign: 1.0,
        mass: 1.0,
    };
    let axes = vec![axis];
    let knots = vec![0.0, 4.0];
    let c = |t: f64| crate::flatness::charts::vertical_component(&axes, &knots, t);
    let charts = chart_intervals(&axes, &knots, alpha).unwrap();
    let reference = reference_switches(&c, 4.0, alpha);
    assert_eq!(reference.len(), 1);
    assert_eq!(charts.len(), 2);
    assert_eq!(charts[1].chart, Chart::S);
    assert!((charts[1].start - reference[0].0).abs() < 1e-9);
    assert!((c(charts[1].start) + alpha).abs() < 1e-9);
    // the later crossings of -alpha exist (they are not switches)
    let later = (1..400).filter(|i| {
        let (a, b) = (1.0 + 0.0075 * *i as f64, 1.0 + 0.0075 * (*i + 1) as f64);
        (c(a) + alpha).signum() != (c(b) + alpha).signum()
    });
    assert!(later.count() >= 2);
    check_chart_validity(&charts, &c, alpha);
}

/// Inside an N interval c >= -alpha, inside an S interval c <= alpha (up to the interval
/// ends), and the charts alternate.
fn check_chart_validity(charts: &[ChartInterval], c: &dyn Fn(f64) -> f64, alpha: f64) {
    for w in charts.windows(2) {
        assert_ne!(w[0].chart, w[1].chart);
    }
    for iv in charts {
        let n = 2000;
        for i in 1..n {
            let t = iv.start + (iv.end - iv.start) * i as f64 / n as f64;
            match iv.chart {
                Chart::N => assert!(c(t) >= -alpha - 1e-9, "N at {t}: {}", c(t)),
                Chart::S => assert!(c(t) <= alpha + 1e-9, "S at {t}: {}", c(t)),
            }
        }
    }
}

#[test]
fn first_chart_and_inverted_hover() {
    // Hover in posture '-': b3 = -e3, c = -1, chart S, everything finite.
    let h = Hand::new(
        vec![0.0, 1.0, 2.0],
        0.0,
        {
            let mut a = [[0.0; 6]; 3];
            a[2][0] = 0.0;
            a
        },
        [1.0, 2.0, 3.0],
        [0.0; 3],
    );
    let (_, traj) = build(&h, &[M, M], &[Some(0.3)]);
    assert_eq!(traj.charts.len(), 1);
    assert_eq!(traj.charts[0].chart, Chart::S);
    for &t in &[0.0, 0.5, 1.0, 2.0] {
        let s = traj.state(t);
        assert_eq!(s.mode.chart, Chart::S);
        assert_eq!(s.mode.posture, M);
        let b3 = rotate(s.quaternion, [0.0, 0.0, 1.0]);
        assert!(dist3(b3, [0.0, 0.0, -1.0]) < 1e-14);
        assert!(s.thrust < 0.0 && (s.thrust + traj.vehicle.mass * G).abs() < 1e-12);
        assert!(s.rotor_speeds.iter().all(|x| x.is_finite() && *x < 0.0));
        assert!(s.angular_velocity.iter().all(|x| x.abs() < 1e-12));
        assert!((s.yaw - 0.3).abs() < 1e-12);
    }
    // Upright hover: chart N.
    let (_, traj) = build(&h, &[P, P], &[]);
    assert_eq!(traj.charts[0].chart, Chart::N);
    assert!(traj.checks().flyable);
}

// ---------------------------------------------------------------------------------------
// States: continuity, exact rates, dynamics

fn all_finite(s: &crate::flatness::state::State) -> bool {
    s.quaternion
        .iter()
        .chain(&s.angular_velocity)
        .chain(&s.angular_acceleration)
        .chain(&s.moments)
        .chain(&s.rotor_speeds)
        .all(|x| x.is_finite())
        && s.thrust.is_finite()
        && s.yaw.is_finite()
}

fn hand_cases() -> Vec<(&'static str, Problem, HybridTrajectory)> {
    let mut v = Vec::new();
    let h = flip(1.0);
    let (p, t) = build(
        &h,
        &[P, P, M, M],
        &[None, Some(0.2), None, Some(-0.4), None],
    );
    v.push(("flip N->S", p, t));
    let h = flip(1.0);
    let (p, t) = build(&h, &[M, M, P, P], &[Some(0.5), None, None, None, Some(1.0)]);
    v.push(("flip S->N", p, t));
    let h = double_switch();
    let (p, t) = build(&h, &[P, M, P], &[]);
    v.push(("double switch", p, t));
    v
}

/// Hand-made cases and real problems solved by the translation pass.
fn all_cases() -> Vec<(&'static str, Problem, HybridTrajectory)> {
    let mut v = hand_cases();
    let p = experiment1();
    let t = solve(&p, &[P, P, M, M]);
    v.push(("experiment 1", p, t));
    let p = sine();
    let t = solve(&p, &[P, M, M, P]);
    v.push(("sine", p, t));
    v
}

#[test]
fn hand_cases_have_the_expected_modes() {
    let cases = hand_cases();
    let (_, _, t) = &cases[0];
    assert_eq!(
        t.charts.iter().map(|c| c.chart).collect::<Vec<_>>(),
        vec![Chart::N, Chart::S]
    );
    assert!(
        t.charts[1].start > 2.5,
        "chart switch after the free-fall switch"
    );
    let (_, _, t) = &cases[1];
    assert_eq!(
        t.charts.iter().map(|c| c.chart).collect::<Vec<_>>(),
        vec![Chart::S, Chart::N]
    );
    for (name, p, t) in &cases {
        let c = |s: f64| t.b3(s)[2];
        check_chart_validity(&t.charts, &c, p.chart_hysteresis);
        for iv in t.charts.iter().skip(1) {
            let target = if iv.chart == Chart::S {
                -p.chart_hysteresis
            } else {
                p.chart_hysteresis
            };
            assert!((c(iv.start) - target).abs() < 1e-9, "{name}");
        }
        // yaw pieces tile [0, end], each inside one chart interval with its chart
        assert_eq!(t.yaw[0].start, 0.0);
        for w in t.yaw.windows(2) {
            assert!((w[0].start + w[0].duration - w[1].start).abs() < 1e-12);
        }
        let last = t.yaw.last().unwrap();
        assert!((last.start + last.duration - t.end_time()).abs() < 1e-12);
        for piece in &t.yaw {
            let mid = piece.start + 0.5 * piece.duration;
            assert_eq!(piece.chart, t.chart_at(mid), "{name}");
            let iv = t
                .charts
                .iter()
                .find(|c| c.start <= mid && mid <= c.end)
                .unwrap();
            assert!(
                piece.start >= iv.start - 1e-12 && piece.start + piece.duration <= iv.end + 1e-12
            );
        }
    }
}

#[test]
fn attitude_and_rates_are_continuous_across_every_switch() {
    for (name, _, traj) in all_cases() {
        let mut instants = traj.switch_times();
        instants.extend(traj.chart_switch_times());
        assert!(!instants.is_empty());
        for ts in instants {
            let l = traj.state(ts - 1e-7);
            let r = traj.state(ts + 1e-7);
            let m = traj.state(ts);
            assert!(all_finite(&m), "{name} at {ts}");
            assert!(
                q_close(l.quaternion, r.quaternion, 1e-5),
                "{name}: q jumps at {ts}"
            );
            assert!(
                q_close(m.quaternion, r.quaternion, 1e-5),
                "{name}: q at {ts}"
            );
            let wn = norm(m.angular_velocity).max(1.0);
            assert!(
                dist3(l.angular_velocity, r.angular_velocity) < 1e-5 * wn,
                "{name}: w jumps at {ts}: {:?} {:?}",
                l.angular_velocity,
                r.angular_velocity
            );
            assert!(dist3(m.angular_velocity, r.angular_velocity) < 1e-5 * wn);
            let b = |q| rotate(q, [0.0, 0.0, 1.0]);
            assert!(dist3(b(l.quaternion), b(r.quaternion)) < 1e-5);
            if traj.chart_switch_times().contains(&ts) {
                // at a chart switch the angular acceleration is continuous too (reset on
                // derivatives 0..3 of the yaw; the translation is smooth there)
                let an = norm(m.angular_acceleration).max(1.0);
                assert!(
                    dist3(l.angular_acceleration, r.angular_acceleration) < 1e-4 * an,
                    "{name}: w' jumps at {ts}"
                );
            }
        }
    }
}

#[test]
fn rates_match_finite_differences_of_the_attitude() {
    for (name, _, traj) in all_cases() {
        let mut seed = 11u64;
        let mut breaks = traj.knots.clone();
        breaks.extend(traj.chart_switch_times());
        for _ in 0..40 {
            let t = traj.end_time() * lcg(&mut seed);
            let h = 1e-5;
            if breaks.iter().any(|&b| (b - t).abs() < 3.0 * h) {
                continue;
            }
            let s = traj.state(t);
            let qm = traj.state(t - h).quaternion;
            let qp = traj.state(t + h).quaternion;
            // align signs (charts are the same inside one piece, so no flip expected)
            let dq: Vec<f64> = (0..4).map(|i| (qp[i] - qm[i]) / (2.0 * h)).collect();
            let q = s.quaternion;
            // w = 2 vec(conj(q) dq)
            let w = [
                2.0 * (q[0] * dq[1] - q[1] * dq[0] - q[2] * dq[3] + q[3] * dq[2]),
                2.0 * (q[0] * dq[2] + q[1] * dq[3] - q[2] * dq[0] - q[3] * dq[1]),
                2.0 * (q[0] * dq[3] - q[1] * dq[2] + q[2] * dq[1] - q[3] * dq[0]),
            ];
            let sc = norm(s.angular_velocity).max(1.0);
            assert!(
                dist3(w, s.angular_velocity) < 1e-6 * sc,
                "{name} t {t}: {w:?} {:?}",
                s.angular_velocity
            );
            let wm = traj.state(t - h).angular_velocity;
            let wp = traj.state(t + h).angular_velocity;
            let dw = [0, 1, 2].map(|i| (wp[i] - wm[i]) / (2.0 * h));
            let sc = norm(s.angular_acceleration).max(1.0);
            assert!(
                dist3(dw, s.angular_acceleration) < 1e-5 * sc,
                "{name} t {t}: w'"
            );
        }
    }
}

#[test]
fn inputs_satisfy_newton_euler_and_the_allocation() {
    for (name, p, traj) in all_cases() {
        let v = &p.vehicle;
        let mut seed = 5u64;
        let mut times: Vec<f64> = (0..60).map(|_| traj.end_time() * lcg(&mut seed)).collect();
        times.extend(traj.switch_times());
        times.extend(traj.knots.iter().copied());
        for t in times {
            let s = traj.state(t);
            assert!(all_finite(&s), "{name} {t}");
            // eq. 1: m r'' = -m g e3 + f b3
            let b3 = rotate(s.quaternion, [0.0, 0.0, 1.0]);
            let lhs = s.acceleration.map(|a| v.mass * a);
            let rhs = [
                s.thrust * b3[0],
                s.thrust * b3[1],
                -v.mass * G + s.thrust * b3[2],
            ];
            let scale = v.mass * G;
            assert!(dist3(lhs, rhs) < 1e-9 * scale, "{name} eq. 1 at {t}");
            // rotor speeds through A reproduce f and m
            let (m, f) = allocate(v, s.rotor_speeds);
            assert!((f - s.thrust).abs() < 1e-9 * scale, "{name} f at {t}");
            let msc = norm(s.moments).max(1e-9);
            assert!(dist3(m, s.moments) < 1e-9 * msc, "{name} m at {t}");
            // eq. 2 with the allocated moments: I w' + w x I w = m
            let i = v.inertia;
            let w = s.angular_velocity;
            let dw = s.angular_acceleration;
            let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
            let e2 = [
                i[0] * dw[0] + w[1] * iw[2] - w[2] * iw[1] - m[0],
                i[1] * dw[1] + w[2] * iw[0] - w[0] * iw[2] - m[1],
                i[2] * dw[2] + w[0] * iw[1] - w[1] * iw[0] - m[2],
            ];
            assert!(norm(e2) < 1e-9 * msc, "{name} eq. 2 at {t}");
            // the thrust is zero exactly at a posture switch
            if traj.switch_times().contains(&t) {
                assert_eq!(s.thrust, 0.0);
            }
            // mode: posture of the owning segment, chart of the owning interval
            assert_eq!(s.mode, traj.mode_at(t));
        }
    }
}

/// Integrates eqs. 1-2 with the planned rotor speeds (RK4) from the planned state and
/// compares with the planned trajectory: flatness inputs vs integrating the dynamics.
#[test]
fn integrating_the_dynamics_with_the_rotor_speeds_reproduces_the_plan() {
    for (name, p, traj) in all_cases() {
        let v = p.vehicle.clone();
        // windows containing a posture switch and a chart switch
        let mut starts = vec![0.3];
        starts.extend(traj.switch_times().iter().map(|t| t - 0.05));
        starts.extend(traj.chart_switch_times().iter().map(|t| t - 0.05));
        for t0 in starts {
            let s0 = traj.state(t0);
            // x = [r, v, q, w]
            let mut x = [0.0; 13];
            x[0..3].copy_from_slice(&s0.position);
            x[3..6].copy_from_slice(&s0.velocity);
            x[6..10].copy_from_slice(&s0.quaternion);
            x[10..13].copy_from_slice(&s0.angular_velocity);
            let rhs = |t: f64, x: &[f64; 13]| -> [f64; 13] {
                let s = traj.rotational(t);
                let (m, f) = allocate(&v, s.rotor_speeds);
                let q = [x[6], x[7], x[8], x[9]];
                let w = [x[10], x[11], x[12]];
                let b3 = rotate(q, [0.0, 0.0, 1.0]);
                let mut d = [0.0; 13];
                for i in 0..3 {
                    d[i] = x[3 + i];
                    d[3 + i] = f / v.mass * b3[i];
                }
                d[5] -= G;
                // q' = q (x) [0, w] / 2
                d[6] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2]);
                d[7] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]);
                d[8] = 0.5 * (q[0] * w[1] - q[1] * w[2] + q[3] * w[0]);
                d[9] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]);
                let i = v.inertia;
                let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
                d[10] = (m[0] - (w[1] * iw[2] - w[2] * iw[1])) / i[0];
                d[11] = (m[1] - (w[2] * iw[0] - w[0] * iw[2])) / i[1];
                d[12] = (m[2] - (w[0] * iw[1] - w[1] * iw[0])) / i[2];
                d
            };
            // RK4 in pieces between waypoint knots (the angular acceleration, hence the
            // moments, may jump at a knot: at a free-fall switch the crackle does), the last
            // stage of a piece evaluated just before its end knot.
            let t1 = t0 + 0.1;
            let mut cuts = vec![t0];
            cuts.extend(traj.knots.iter().copied().filter(|&k| k > t0 && k < t1));
            cuts.push(t1);
            let mut t = t0;
            for w in cuts.windows(2) {
                let (a, b) = (w[0], w[1]);
                let n = (((b - a) / 5e-4).ceil() as usize).max(1);
                let h = (b - a) / n as f64;
                let at = |s: f64| s.min(b - 1e-12);
                for i in 0..n {
                    let add = |x: &[f64; 13], k: &[f64; 13], c: f64| -> [f64; 13] {
                        let mut y = *x;
                        for i in 0..13 {
                            y[i] += c * k[i];
                        }
                        y
                    };
                    let ti = a + i as f64 * h;
                    let k1 = rhs(at(ti), &x);
                    let k2 = rhs(at(ti + 0.5 * h), &add(&x, &k1, 0.5 * h));
                    let k3 = rhs(at(ti + 0.5 * h), &add(&x, &k2, 0.5 * h));
                    let k4 = rhs(at(ti + h), &add(&x, &k3, h));
                    for i in 0..13 {
                        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                    }
                }
                t = b;
            }
            let s1 = traj.state(t);
            let r = [x[0], x[1], x[2]];
            assert!(
                dist3(r, s1.position) < 1e-6,
                "{name} from {t0}: position {r:?} {:?}",
                s1.position
            );
            let q = [x[6], x[7], x[8], x[9]];
            assert!(
                q_close(q, s1.quaternion, 1e-6),
                "{name} from {t0}: attitude {q:?} {:?}",
                s1.quaternion
            );
            let w = [x[10], x[11], x[12]];
            assert!(
                dist3(w, s1.angular_velocity) < 1e-5 * norm(w).max(1.0),
                "{name} from {t0}: rates"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// Yaw

/// `traj` rebuilt with another yaw objective (same translation).
pub(super) fn with_objective(
    p: &Problem,
    traj: &HybridTrajectory,
    obj: YawObjective,
) -> (Problem, HybridTrajectory) {
    let mut q = p.clone();
    q.yaw_objective = obj;
    let tr = Translation {
        segments: traj.segments.clone(),
        cost: 0.0,
        solver: Solver::FastPath,
    };
    let t = HybridTrajectory::build(&q, &tr).expect("flatness chain");
    (q, t)
}

/// The yaw pass on hand-made and real trajectories, for every objective: the resets match
/// finite differences of `2 atan2(a, b)` along `b3(t)`, the pieces equal the exact
/// reference of `yaw_tests.rs` for the program read off the trajectory (knots, waypoint
/// values, offsets), and the constraints hold.
#[test]
fn yaw_pass_matches_an_exact_reference_and_meets_its_constraints() {
    for (name, p0, traj0) in all_cases() {
        for obj in YawObjective::ALL {
            let (p, traj) = with_objective(&p0, &traj0, obj);
            check_yaw_pass(&format!("{name} ({})", obj.name()), &p, &traj);
        }
    }
}

/// Offsets of the reset at chart switch `t` (from chart `prev`) by finite differences of
/// `2 atan2(a, b)` along `b3(t)`.
fn fd_offsets(traj: &HybridTrajectory, t: f64, prev: Chart) -> [f64; 4] {
    let d = |s: f64| {
        let b = traj.b3(s);
        2.0 * b[0].atan2(b[1])
    };
    let h = 1e-3;
    let mut f: Vec<f64> = (-3..=3).map(|i| d(t + i as f64 * h)).collect();
    for i in 1..7 {
        while f[i] - f[i - 1] > std::f64::consts::PI {
            f[i] -= 2.0 * std::f64::consts::TAU;
        }
        while f[i] - f[i - 1] < -std::f64::consts::PI {
            f[i] += 2.0 * std::f64::consts::TAU;
        }
    }
    let d1 = (f[4] - f[2]) / (2.0 * h);
    let d2 = (f[4] - 2.0 * f[3] + f[2]) / (h * h);
    let d3 = (f[5] - 2.0 * f[4] + 2.0 * f[2] - f[1]) / (2.0 * h * h * h);
    let o = [d(t), d1, d2, d3];
    if prev == Chart::S { o.map(|x| -x) } else { o }
}

fn check_yaw_pass(name: &str, p: &Problem, traj: &HybridTrajectory) {
    let pieces = &traj.yaw;
    let n = pieces.len();
    let mut offsets = vec![[0.0; 4]; n + 1];
    let mut values = vec![None; n + 1];
    let mut switch = vec![false; n + 1];
    for k in 1..=n {
        let t = if k < n {
            pieces[k].start
        } else {
            traj.end_time()
        };
        if let Some(i) = traj.knots.iter().position(|&x| (x - t).abs() < 1e-12) {
            values[k] = p.waypoints[i].yaw;
        }
        if k == n || pieces[k - 1].chart == pieces[k].chart {
            continue;
        }
        switch[k] = true;
        let ts = traj
            .chart_switch_times()
            .into_iter()
            .find(|&s| (s - t).abs() <= 1e-9)
            .unwrap();
        let o = fd_offsets(traj, ts, pieces[k - 1].chart);
        let left = poly_jet::<4>(&pieces[k - 1].coeffs, pieces[k - 1].duration).derivatives();
        let right = poly_jet::<4>(&pieces[k].coeffs, 0.0).derivatives();
        let tol = [1e-9, 1e-5, 1e-3, 1e-1];
        for q in 0..4 {
            let mut jump = right[q] - left[q];
            if q == 0 {
                // any multiple of 2 pi is the same attitude (up to the quaternion sign)
                let r = (jump - o[0]).rem_euclid(std::f64::consts::TAU);
                jump = o[0]
                    + if r > std::f64::consts::PI {
                        r - std::f64::consts::TAU
                    } else {
                        r
                    };
            }
            assert!(
                (jump - o[q]).abs() < tol[q] * o[q].abs().max(1.0),
                "{name}: reset order {q} at {t}: {jump} vs {}",
                o[q]
            );
        }
        // the reference needs the exact offsets: the pieces' jumps, verified just above
        offsets[k] = std::array::from_fn(|q| right[q] - left[q]);
    }
    let program = YawProgram {
        durations: pieces.iter().map(|y| y.duration).collect(),
        order: p.yaw_objective.order(),
        first: p.waypoints[0].yaw.unwrap_or(0.0),
        values,
        offsets,
        switch,
    };
    let reference = crate::flatness::yaw_tests::exact_reference(&program).rounded();
    let coeffs: Vec<[f64; 8]> = pieces.iter().map(|y| y.coeffs).collect();
    let micro = program.durations.iter().any(|&h| h < 1e-5);
    let diff = crate::flatness::yaw_tests::max_difference(&program, &coeffs, &reference);
    assert!(
        diff < if micro { 1e-3 } else { 1e-6 },
        "{name}: differs from the reference by {diff:e}"
    );
    let eq = crate::flatness::yaw_tests::equality_residual(&program, &coeffs);
    assert!(eq < 1e-9, "{name}: equalities to {eq:e}");
    // waypoint yaw values in the chart active there; ends hover
    for (i, w) in p.waypoints.iter().enumerate() {
        if let Some(y) = w.yaw {
            let s = traj.state(traj.knots[i]);
            assert!(
                (s.yaw - y).abs() < 1e-9,
                "{name}: waypoint {i} yaw {} vs {y}",
                s.yaw
            );
        }
    }
    let y0 = traj.yaw_at(0.0);
    let y1 = traj.yaw_at(traj.end_time());
    assert!((y0[0] - p.waypoints[0].yaw.unwrap_or(0.0)).abs() < 1e-12);
    for d in 1..3 {
        assert!(
            y0[d].abs() < 1e-9 && y1[d].abs() < 1e-9,
            "{name}: ends hover"
        );
    }
    let last = pieces.last().unwrap();
    assert!(crate::numerics::poly::eval_derivative(&last.coeffs, 3, last.duration).abs() < 1e-9);
    // (continuity inside a chart and the resets: `equality_residual` above)
}

// ---------------------------------------------------------------------------------------
// Checks

#[test]
fn checks_are_consistent_with_dense_states() {
    for (name, p, traj) in all_cases() {
        let c = traj.checks();
        let times = crate::numerics::poly::sample_times(traj.end_time(), 1000.0);
        let states = traj.states(&times);
        let max_s = states
            .iter()
            .flat_map(|s| s.rotor_speeds)
            .fold(0.0f64, |m, x| m.max(x.abs()));
        let max_w = states
            .iter()
            .map(|s| norm(s.angular_velocity))
            .fold(0.0, f64::max);
        assert!(
            c.max_abs_rotor_speed >= max_s && c.max_abs_rotor_speed <= max_s * 1.01 + 1e-9,
            "{name}"
        );
        assert!(
            c.max_body_rate >= max_w && c.max_body_rate <= max_w * 1.01 + 1e-9,
            "{name}"
        );
        assert_eq!(
            c.flyable,
            c.max_abs_rotor_speed <= p.vehicle.max_rotor_speed
        );
        let sw = traj.switch_times();
        let min_f = times
            .iter()
            .filter(|&&t| sw.iter().all(|&s| (t - s).abs() > 0.05))
            .map(|&t| norm(traj.thrust_vector(t)))
            .fold(f64::INFINITY, f64::min);
        assert!(
            (c.min_thrust_norm_off_switch - min_f).abs() <= 1e-6 * min_f + 1e-12,
            "{name}: {} {min_f}",
            c.min_thrust_norm_off_switch
        );
        assert!(c.min_thrust_norm_off_switch > 0.0);
    }
}

// ---------------------------------------------------------------------------------------
// Real problems (translation pass)

/// The paper's experiment 1 (5 waypoints in the y-z plane, 10 m along y, v = 2 m/s), with a
/// layout symmetric about the middle waypoint so that the jerk there is horizontal.
fn experiment1() -> Problem {
    let wps = vec![
        Waypoint::at([0.0, 0.0, 0.0]),
        Waypoint::at([0.0, 2.5, 2.5]),
        Waypoint::at([0.0, 5.0, 5.0]),
        Waypoint::at([0.0, 7.5, 2.5]),
        Waypoint::at([0.0, 10.0, 0.0]),
    ];
    let mut p = Problem::new("experiment-1", wps, Timing::NominalSpeed(2.0));
    p.modes = Modes::Fixed(vec![P, P, M, M]);
    p
}

/// Experiment-2-like: a sine of waypoints, + - - +, yaw given at the middle.
fn sine() -> Problem {
    let mut wps: Vec<Waypoint> = (0..5)
        .map(|i| Waypoint::at([0.0, 2.5 * i as f64, if i % 2 == 1 { 1.5 } else { 0.0 }]))
        .collect();
    wps[2].yaw = Some(0.7);
    wps[4].yaw = Some(-0.5);
    let mut p = Problem::new("sine", wps, Timing::NominalSpeed(4.5));
    p.modes = Modes::Fixed(vec![P, M, M, P]);
    p
}

fn solve(p: &Problem, postures: &[Posture]) -> HybridTrajectory {
    p.validate("<memory>").unwrap();
    let prog = TranslationProgram::new(p).unwrap();
    match prog.solve_fixed(postures).unwrap() {
        Outcome::Solved(tr) => HybridTrajectory::build(p, &tr).unwrap(),
        Outcome::Infeasible => panic!("infeasible"),
    }
}

#[test]
fn experiment1_flips_through_free_fall_with_b3_horizontal() {
    let p = experiment1();
    let traj = solve(&p, &[P, P, M, M]);
    assert_eq!(traj.switch_waypoints, vec![2]);
    let ts = traj.knots[2];
    let b = traj.b3(ts);
    assert!(b[2].abs() < 1e-6, "b3 not horizontal at the switch: {b:?}");
    assert!(b[0].abs() < 1e-9, "planar: {b:?}");
    // upright at the start, inverted at the end
    assert_eq!(traj.charts[0].chart, Chart::N);
    assert_eq!(traj.charts.last().unwrap().chart, Chart::S);
    let s0 = traj.state(0.0);
    let s1 = traj.state(traj.end_time());
    assert!(rotate(s0.quaternion, [0.0, 0.0, 1.0])[2] > 1.0 - 1e-9);
    assert!(rotate(s1.quaternion, [0.0, 0.0, 1.0])[2] < -1.0 + 1e-9);
    assert!(s1.rotor_speeds.iter().all(|&s| s < 0.0));
    // continuity at the switches and dynamics as on the hand cases
    for t in traj
        .switch_times()
        .into_iter()
        .chain(traj.chart_switch_times())
    {
        let l = traj.state(t - 1e-7);
        let r = traj.state(t + 1e-7);
        assert!(all_finite(&traj.state(t)));
        assert!(q_close(l.quaternion, r.quaternion, 1e-5));
        assert!(
            dist3(l.angular_velocity, r.angular_velocity)
                < 1e-5 * norm(l.angular_velocity).max(1.0)
        );
    }
    for t in traj.chart_switch_times() {
        let c = traj.b3(t)[2];
        assert!((c + p.chart_hysteresis).abs() < 1e-9, "{c}");
    }
    let c = traj.checks();
    assert!(c.max_abs_rotor_speed.is_finite() && c.max_body_rate.is_finite());
    assert!(c.min_thrust_norm_off_switch > 0.0);
}

#[test]
fn real_problems_with_yaw_and_two_switches() {
    let p = sine();

    let traj = solve(&p, &[P, M, M, P]);
    assert_eq!(traj.switch_waypoints, vec![1, 3]);
    let s = traj.state(traj.knots[2]);
    assert!((s.yaw - 0.7).abs() < 1e-9);
    let mut seed = 9u64;
    for _ in 0..50 {
        let t = traj.end_time() * lcg(&mut seed);
        let s = traj.state(t);
        assert!(all_finite(&s));
        let b3 = rotate(s.quaternion, [0.0, 0.0, 1.0]);
        let lhs = s.acceleration.map(|a| p.vehicle.mass * a);
        let rhs = [
            s.thrust * b3[0],
            s.thrust * b3[1],
            -p.vehicle.mass * G + s.thrust * b3[2],
        ];
        assert!(dist3(lhs, rhs) < 1e-9 * p.vehicle.mass * G);
    }
    for t in traj.switch_times() {
        let l = traj.state(t - 1e-7);
        let r = traj.state(t + 1e-7);
        assert!(q_close(l.quaternion, r.quaternion, 1e-5));
        assert!(
            dist3(l.angular_velocity, r.angular_velocity)
                < 1e-5 * norm(l.angular_velocity).max(1.0)
        );
    }
}

/// The yaw pieces' boundaries are exactly the waypoint instants and the chart switches
/// (two within 1e-9 s are one knot).
pub(super) fn assert_spec_knots(name: &str, traj: &HybridTrajectory) {
    let mut want: Vec<f64> = traj.knots.clone();
    for t in traj.chart_switch_times() {
        if want.iter().all(|&k| (k - t).abs() > 1e-9) {
            want.push(t);
        }
    }
    want.sort_by(f64::total_cmp);
    let mut got: Vec<f64> = traj.yaw.iter().map(|y| y.start).collect();
    got.push(traj.end_time());
    assert_eq!(
        got.len(),
        want.len(),
        "{name}: yaw knots {got:?}, spec {want:?}"
    );
    for (g, w) in got.iter().zip(&want) {
        assert!(
            (g - w).abs() <= 1e-12 * w.abs().max(1.0),
            "{name}: knot {g} vs {w}"
        );
    }
}

/// A chart switch 0.02 s and 1e-6 s before a waypoint knot, with and without a yaw value
/// there: the switch stays on the guard, the waypoint stays a yaw knot (a short yaw piece
/// between them), the yaw value holds in the chart active at the waypoint, and the attitude
/// and rates stay continuous, for every objective.
#[test]
fn chart_switch_near_a_waypoint() {
    let base = flip(1.0);
    let (_, t0) = build(&base, &[P, P, M, M], &[]);
    let ts = t0.chart_switch_times()[0];
    for gap in [0.02, 1e-6] {
        let mut h = flip(1.0);
        h.knots = vec![0.0, 1.2, 2.5, ts + gap, 5.0];
        for yaw in [None, Some(0.4)] {
            let (p0, traj0) = build(&h, &[P, P, M, M], &[None, None, None, yaw, None]);
            for obj in YawObjective::ALL {
                let (p, traj) = with_objective(&p0, &traj0, obj);
                let name = format!("gap {gap:e}, yaw {yaw:?}, {}", obj.name());
                let sw = traj.chart_switch_times();
                assert_eq!(sw.len(), 1);
                assert!((sw[0] - ts).abs() < 1e-9, "{name}");
                assert!(
                    (traj.b3(sw[0])[2] + p.chart_hysteresis).abs() < 1e-9,
                    "{name}"
                );
                assert_spec_knots(&name, &traj);
                let piece = traj
                    .yaw
                    .iter()
                    .find(|y| (y.start - sw[0]).abs() < 1e-12)
                    .unwrap();
                assert!((piece.duration - gap).abs() < 1e-9, "{name}");
                if let Some(y) = yaw {
                    assert_eq!(traj.chart_at(h.knots[3]), Chart::S);
                    assert!((traj.state(h.knots[3]).yaw - y).abs() < 1e-9, "{name}");
                }
                for t in [sw[0], h.knots[3]] {
                    let l = traj.state(t - 1e-7);
                    let r = traj.state(t + 1e-7);
                    assert!(q_close(l.quaternion, r.quaternion, 1e-5), "{name}");
                    let wn = norm(l.angular_velocity).max(1.0);
                    assert!(
                        dist3(l.angular_velocity, r.angular_velocity) < 1e-5 * wn,
                        "{name}"
                    );
                }
                check_yaw_pass(&name, &p, &traj);
                assert!(traj.checks().max_abs_rotor_speed.is_finite());
            }
        }
    }
}

/// Every posture sequence of the experiment-1 layout (what the search feeds the chain):
/// the chain either builds or reports a flatness error, never panics, and built trajectories
/// are finite everywhere with continuous attitude and rates at every switch.
#[test]
fn every_posture_sequence_of_a_real_problem() {
    let p = experiment1();
    let prog = TranslationProgram::new(&p).unwrap();
    let mut built = 0;
    for code in 0..16u32 {
        let seq: Vec<Posture> = (0..4)
            .map(|j| if code >> (3 - j) & 1 == 0 { P } else { M })
            .collect();
        let tr = match prog.solve_fixed(&seq).unwrap() {
            Outcome::Solved(t) => t,
            Outcome::Infeasible => continue,
        };
        let traj = match HybridTrajectory::build(&p, &tr) {
            Ok(t) => t,
            Err(e) => {
                assert!(matches!(e, crate::PlanError::Flatness(_)), "{seq:?}: {e}");
                continue;
            }
        };
        built += 1;
        let times = crate::numerics::poly::sample_times(traj.end_time(), 100.0);
        for s in traj.states(&times) {
            assert!(all_finite(&s), "{seq:?} at {}", s.t);
        }
        let c = traj.checks();
        assert!(
            c.max_abs_rotor_speed.is_finite() && c.max_body_rate.is_finite(),
            "{seq:?}"
        );
        for t in traj
            .switch_times()
            .into_iter()
            .chain(traj.chart_switch_times())
        {
            let l = traj.state(t - 1e-7);
            let r = traj.state(t + 1e-7);
            assert!(all_finite(&traj.state(t)));
            assert!(
                q_close(l.quaternion, r.quaternion, 1e-5),
                "{seq:?} q at {t}"
            );
            let wn = norm(l.angular_velocity).max(1.0);
            assert!(
                dist3(l.angular_velocity, r.angular_velocity) < 1e-5 * wn,
                "{seq:?} w at {t}"
            );
        }
    }
    assert!(built >= 8, "{built}");
}

/// Random hand-made flips (random thrust directions, knots, hysteresis): the chain never
/// panics, and where it builds the chart instants sit on the guards and the attitude is
/// continuous at every switch.
#[test]
fn random_flips_are_robust() {
    let mut seed = 2024u64;
    for case in 0..25 {
        let r = |s: &mut u64, a: f64, b: f64| a + (b - a) * lcg(s);
        let ts = r(&mut seed, 1.5, 3.5);
        let mut acc = [[0.0; 6]; 3];
        // a = s u(s) - g e3 with random u of degree 2
        for ax in 0..3 {
            for i in 0..3 {
                acc[ax][i + 1] = r(&mut seed, -1.5, 1.5);
            }
        }
        acc[2][0] = -G;
        let mut knots = vec![0.0];
        let k1 = r(&mut seed, 0.4, ts - 0.4);
        knots.extend([k1, ts]);
        let k3 = r(&mut seed, ts + 0.4, 4.6);
        knots.extend([k3, 5.0]);
        let h = Hand::new(knots, ts, acc, [0.0; 3], [0.0; 3]);
        let mut p = h.problem(&[]);
        p.chart_hysteresis = r(&mut seed, 0.1, 0.9);
        let postures = if case % 2 == 0 {
            [P, P, M, M]
        } else {
            [M, M, P, P]
        };
        let traj = match HybridTrajectory::build(&p, &h.translation(&postures)) {
            Ok(t) => t,
            Err(e) => {
                assert!(
                    matches!(e, crate::PlanError::Flatness(_)),
                    "case {case}: {e}"
                );
                continue;
            }
        };
        let c = |s: f64| traj.b3(s)[2];
        check_chart_validity(&traj.charts, &c, p.chart_hysteresis);
        for t in traj
            .switch_times()
            .into_iter()
            .chain(traj.chart_switch_times())
        {
            let l = traj.state(t - 1e-7);
            let rr = traj.state(t + 1e-7);
            assert!(all_finite(&traj.state(t)), "case {case}");
            assert!(
                q_close(l.quaternion, rr.quaternion, 1e-5),
                "case {case} q at {t}"
            );
            let wn = norm(l.angular_velocity).max(1.0);
            assert!(
                dist3(l.angular_velocity, rr.angular_velocity) < 1e-5 * wn,
                "case {case} w at {t}"
            );
        }
        let times = crate::numerics::poly::sample_times(5.0, 50.0);
        assert!(traj.states(&times).iter().all(all_finite), "case {case}");
    }
}

/// A flip whose guard crossing falls exactly on the free-fall instant: b3(t_s) = -u(0)/|u(0)|
/// with c(t_s) = -alpha. The chart switch is kept 1e-8 s off the posture switch (a flip and a
/// chart switch never share an instant); the free-fall waypoint and the switch are both yaw
/// knots (a 1e-8 s yaw piece between them), with or without a yaw value there.
#[test]
fn chart_switch_at_a_free_fall_instant() {
    let alpha: f64 = 0.5;
    let u0 = alpha / (1.0 - alpha * alpha).sqrt();
    let mut acc = [[0.0; 6]; 3];
    acc[0][2] = 0.2;
    acc[1][1] = 1.0;
    acc[2][0] = -G;
    acc[2][1] = u0;
    acc[2][2] = 1.0;
    let h = Hand::new(vec![0.0, 1.2, 2.5, 3.6, 5.0], 2.5, acc, [0.0; 3], [0.0; 3]);
    let (_, traj) = build(&h, &[P, P, M, M], &[]);
    assert!((traj.b3(2.5)[2] + alpha).abs() < 1e-12);
    let sw = traj.chart_switch_times();
    assert_eq!(sw.len(), 1);
    let d = (sw[0] - 2.5).abs();
    assert!((1e-8 * (1.0 - 1e-6)..1e-7).contains(&d), "{d:e}");
    crate::flatness::walk::mode_changes(&traj).expect("a walk of the mode graph");
    assert_spec_knots("free fall", &traj);
    for t in [sw[0], 2.5] {
        let l = traj.state(t - 1e-7);
        let r = traj.state(t + 1e-7);
        assert!(all_finite(&traj.state(t)));
        assert!(q_close(l.quaternion, r.quaternion, 1e-5));
        assert!(
            dist3(l.angular_velocity, r.angular_velocity)
                < 1e-5 * norm(l.angular_velocity).max(1.0)
        );
    }
    let p = h.problem(&[None, None, Some(0.3), None, None]);
    let traj = HybridTrajectory::build(&p, &h.translation(&[P, P, M, M])).unwrap();
    assert_spec_knots("free fall with a yaw", &traj);
    assert!((traj.state(2.5).yaw - 0.3).abs() < 1e-9);
    check_yaw_pass("free fall with a yaw", &p, &traj);
}

/// A guard crossing 5 ms before the end time: the chart switch is kept (the yaw has a 5 ms
/// last piece in the new chart), the ends hover.
#[test]
fn chart_switch_just_before_the_end_is_kept() {
    let base = flip(1.0);
    let (_, t0) = build(&base, &[P, P, M, M], &[]);
    let ts = t0.chart_switch_times()[0];
    let mut h = flip(1.0);
    h.knots = vec![0.0, 1.2, 2.5, 3.0, ts + 0.005];
    let (p, traj) = build(&h, &[P, P, M, M], &[]);
    assert_eq!(traj.charts.len(), 2);
    assert!((traj.charts[1].start - ts).abs() < 1e-9);
    assert_eq!(traj.charts[1].chart, Chart::S);
    assert_spec_knots("end", &traj);
    assert!((traj.yaw.last().unwrap().duration - 0.005).abs() < 1e-9);
    let s = traj.state(traj.end_time());
    assert!(all_finite(&s));
    for d in 1..3 {
        assert!(traj.yaw_at(traj.end_time())[d].abs() < 1e-9);
    }
    check_yaw_pass("end", &p, &traj);
}

/// The repository's example problems with fixed postures (paper experiments 1-3): the chain
/// builds, every sample is finite, the attitude and rates are continuous at every switch, the
/// dynamics (eq. 1) hold, and the paper's observations on b3 at the switches hold.
#[test]
fn example_problems_with_fixed_postures() {
    let dir = crate::test_util::problems_dir();
    let mut seen = 0;
    for name in [
        "exp1a-mid-switch",
        "exp1b-two-switches",
        "exp2-agile",
        "exp3-window",
    ] {
        let path = dir.join(format!("{name}.toml"));
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        seen += 1;
        let p = crate::files::problem_toml::parse_problem(&text, name).unwrap();
        let Modes::Fixed(postures) = p.modes.clone() else {
            panic!("{name}: fixed postures expected");
        };
        let traj = solve(&p, &postures);
        let times = crate::numerics::poly::sample_times(traj.end_time(), 200.0);
        for s in traj.states(&times) {
            assert!(all_finite(&s), "{name} at {}", s.t);
            let b3 = rotate(s.quaternion, [0.0, 0.0, 1.0]);
            let lhs = s.acceleration.map(|a| p.vehicle.mass * a);
            let rhs = [
                s.thrust * b3[0],
                s.thrust * b3[1],
                -p.vehicle.mass * p.gravity + s.thrust * b3[2],
            ];
            assert!(
                dist3(lhs, rhs) < 1e-9 * p.vehicle.mass * p.gravity,
                "{name} eq. 1 at {}",
                s.t
            );
        }
        for t in traj
            .switch_times()
            .into_iter()
            .chain(traj.chart_switch_times())
        {
            let l = traj.state(t - 1e-7);
            let r = traj.state(t + 1e-7);
            assert!(all_finite(&traj.state(t)), "{name}");
            assert!(
                q_close(l.quaternion, r.quaternion, 1e-5),
                "{name}: q at {t}"
            );
            let wn = norm(l.angular_velocity).max(1.0);
            assert!(
                dist3(l.angular_velocity, r.angular_velocity) < 1e-5 * wn,
                "{name}: w at {t}"
            );
        }
        for iv in traj.charts.iter().skip(1) {
            let target = if iv.chart == Chart::S {
                -p.chart_hysteresis
            } else {
                p.chart_hysteresis
            };
            assert!(
                (traj.b3(iv.start)[2] - target).abs() < 1e-9,
                "{name}: guard at {}",
                iv.start
            );
        }
        crate::flatness::walk::mode_changes(&traj).expect("mode-graph walk");
        let c = traj.checks();
        assert!(c.max_abs_rotor_speed.is_finite(), "{name}");
        if name == "exp1a-mid-switch" {
            // upright start, inverted end (the b3 direction at the switch depends on the
            // layout, which the paper does not give; see the symmetric experiment1() test)
            assert_eq!(traj.charts[0].chart, Chart::N);
            assert_eq!(traj.charts.last().unwrap().chart, Chart::S);
        }
        if name == "exp3-window" {
            // Fig. 7 / errata 3: knife edge through the window (a free-fall switch there):
            // b3 within the window's half angle of the narrow axis at the passage.
            let w = &p.windows[0];
            let t = traj.knots[w.waypoint];
            let b = traj.b3(t);
            let cosang =
                (b[0] * w.narrow_axis[0] + b[1] * w.narrow_axis[1] + b[2] * w.narrow_axis[2]).abs();
            assert!(cosang >= w.half_angle.cos() - 1e-9, "{name}: b3 {b:?}");
        }
        if name == "exp2-agile" {
            // Fig. 6: b3 stays near vertical through both switches (no flight-orientation change).
            for ts in traj.switch_times() {
                assert!(
                    traj.b3(ts)[2] > 0.7,
                    "{name}: b3 at {ts}: {:?}",
                    traj.b3(ts)
                );
            }
        }
    }
    assert!(seen > 0, "no example problems found in {}", dir.display());
}
