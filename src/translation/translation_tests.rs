//! Translational pass: fast path vs Clarabel, analytic optimum, constraint satisfaction,
//! relaxation monotonicity and infeasibility.
// A test's oracle is a closure whose type is spelled once, where it is built.
#![allow(clippy::type_complexity)]

use crate::Posture::{Minus, Plus};
use crate::model::problem::{AttitudeConstraint, AttitudeWhen, Corridor, Timing, Waypoint, Window};
use crate::numerics::poly::{Segment, eval_derivative, locate};
use crate::translation::conic::{
    BOX_TOL, Formulation, WINDOW_TOL, position_holds, window_plane_holds,
};
use crate::translation::minsnap::{KnotEquality, KnotSystem, hermite_segment};
use crate::translation::{Outcome, Solver, Translation, TranslationProgram};
use crate::{Posture, Problem};
use nalgebra::{DMatrix, DVector};

use crate::test_util::{Dd, Rng};

pub(super) fn solved(o: Outcome) -> Translation {
    match o {
        Outcome::Solved(t) => t,
        Outcome::Infeasible => panic!("unexpected infeasible"),
    }
}

fn some(p: &[Posture]) -> Vec<Option<Posture>> {
    p.iter().copied().map(Some).collect()
}

fn random_problem(rng: &mut Rng, n: usize) -> Problem {
    let mut wps: Vec<Waypoint> = (0..=n).map(|_| Waypoint::at(rng.vec3(3.0))).collect();
    for w in wps.iter_mut().take(n).skip(1) {
        if rng.next() < 0.3 {
            w.velocity = Some(rng.vec3(2.0));
        }
        if rng.next() < 0.2 {
            w.acceleration = Some(rng.vec3(3.0));
        }
        if rng.next() < 0.3 {
            w.jerk = Some(rng.vec3(5.0));
        }
    }
    let d: Vec<f64> = (0..n).map(|_| rng.range(0.3, 3.0)).collect();
    Problem::new("random", wps, Timing::Durations(d))
}

fn random_postures(rng: &mut Rng, p: &Problem) -> Vec<Posture> {
    // No free fall where the file fixes an acceleration (that would be infeasible).
    let n = p.segment_count();
    let mut s = vec![Plus; n];
    for j in 1..n {
        s[j] = if p.waypoints[j].acceleration.is_some() {
            s[j - 1]
        } else if rng.next() < 0.4 {
            s[j - 1].flipped()
        } else {
            s[j - 1]
        };
    }
    s
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

#[test]
fn fast_path_matches_clarabel_on_random_problems() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let mut infeasible = 0;
    for case in 0..200 {
        let n = 1 + case % 6;
        let p = random_problem(&mut rng, n);
        let prog = TranslationProgram::new(&p).unwrap();
        let post = some(&random_postures(&mut rng, &p));
        let Outcome::Solved(a) = prog.solve(&post).unwrap() else {
            // Fixed derivatives can determine whole segments, and snap continuity between
            // them then fails: Clarabel must not find a solution either.
            assert!(!matches!(
                prog.solve_with(&post, Solver::Clarabel),
                Ok(Outcome::Solved(_))
            ));
            infeasible += 1;
            continue;
        };
        let b = solved(prog.solve_with(&post, Solver::Clarabel).unwrap());
        assert_eq!(a.solver, Solver::FastPath);
        assert_eq!(b.solver, Solver::Clarabel);
        assert!(
            rel(a.cost, b.cost) < 1e-8,
            "case {case}: {} vs {}",
            a.cost,
            b.cost
        );
        // Derivatives agree relative to their size along the trajectory (the cost is flat
        // to first order near the optimum, so coefficients agree less tightly than costs).
        for d in 0..=4 {
            let mut pairs = Vec::new();
            for (sa, sb) in a.segments.iter().zip(&b.segments) {
                for ax in 0..3 {
                    for &tau in &[0.0, 0.37 * sa.duration, sa.duration] {
                        pairs.push((
                            eval_derivative(&sa.coeffs[ax], d, tau),
                            eval_derivative(&sb.coeffs[ax], d, tau),
                        ));
                    }
                }
            }
            let scale = pairs.iter().map(|p| p.0.abs()).fold(1.0, f64::max);
            for (x, y) in pairs {
                assert!(
                    (x - y).abs() < 1e-4 * scale,
                    "case {case} d{d}: {x} vs {y} (scale {scale})"
                );
            }
        }
    }
    assert!(infeasible < 20, "{infeasible} infeasible");
}

/// Exact integral of the squared fourth derivative of `sum c_i tau^i` on [0, t] (test-side).
fn exact_snap_cost(c: &[f64; 8], t: f64) -> f64 {
    let mut s = [0.0; 4];
    for i in 4..8 {
        s[i - 4] = c[i] * (i * (i - 1) * (i - 2) * (i - 3)) as f64;
    }
    // square of the cubic, then integrate term by term
    let mut sq = [0.0; 7];
    for a in 0..4 {
        for b in 0..4 {
            sq[a + b] += s[a] * s[b];
        }
    }
    sq.iter()
        .enumerate()
        .map(|(p, v)| v * t.powi(p as i32 + 1) / (p + 1) as f64)
        .sum()
}

#[test]
fn rest_to_rest_matches_closed_form() {
    // Euler-Lagrange: x^(8) = 0, so the optimum is the unique degree-7 polynomial with
    // x(0) = 0, x(T) = D and zero velocity, acceleration and jerk at both ends.
    let (dist, t) = (2.5f64, 1.7f64);
    let mut m = DMatrix::<f64>::zeros(8, 8);
    let mut rhs = DVector::<f64>::zeros(8);
    for d in 0..4 {
        for i in d..8 {
            let f: f64 = ((i - d + 1)..=i).map(|x| x as f64).product();
            if i == d {
                m[(d, i)] = f;
            }
            m[(4 + d, i)] = f * t.powi((i - d) as i32);
        }
    }
    rhs[4] = dist;
    let c = m.lu().solve(&rhs).unwrap();
    let expect: [f64; 8] = std::array::from_fn(|i| c[i]);
    let cost = exact_snap_cost(&expect, t);
    let p = Problem::new(
        "r2r",
        vec![Waypoint::at([0.0; 3]), Waypoint::at([dist, 0.0, 0.0])],
        Timing::Durations(vec![t]),
    );
    let prog = TranslationProgram::new(&p).unwrap();
    for solver in [Solver::FastPath, Solver::Clarabel] {
        let tr = solved(prog.solve_with(&[Some(Plus)], solver).unwrap());
        assert!(
            rel(tr.cost, cost) < 1e-8,
            "{solver:?}: {} vs {cost}",
            tr.cost
        );
        let seg = &tr.segments[0];
        for i in 0..8 {
            assert!(
                (seg.coeffs[0][i] - expect[i]).abs() < 1e-7 * expect[i].abs().max(1.0),
                "{solver:?} c{i}"
            );
            assert!(seg.coeffs[1][i].abs() < 1e-9 && seg.coeffs[2][i].abs() < 1e-9);
        }
    }
    // hermite_segment reproduces it from the boundary derivatives.
    let h = hermite_segment([0.0; 4], [dist, 0.0, 0.0, 0.0], t);
    for i in 0..8 {
        assert!((h[i] - expect[i]).abs() < 1e-9 * expect[i].abs().max(1.0));
    }
}

/// Instants (global) of the attitude and window constraints of `p`, with axis and cos.
fn cone_instants(p: &Problem) -> Vec<(f64, [f64; 3], f64)> {
    let knots = p.knot_times();
    let mut out = Vec::new();
    for a in &p.attitude {
        match a.when {
            AttitudeWhen::Waypoint(i) => out.push((knots[i], a.axis, a.half_angle.cos())),
            AttitudeWhen::Interval { t0, t1, samples } => {
                for m in 0..samples {
                    out.push((
                        t0 + (t1 - t0) * m as f64 / (samples - 1) as f64,
                        a.axis,
                        a.half_angle.cos(),
                    ));
                }
            }
        }
    }
    for w in &p.windows {
        let tw = knots[w.waypoint];
        let s = w.samples as f64;
        for m in 0..w.samples {
            out.push((
                tw - w.before * (s - m as f64) / s,
                w.narrow_axis,
                w.half_angle.cos(),
            ));
        }
        for m in 1..=w.samples {
            out.push((
                tw + w.after * m as f64 / s,
                w.narrow_axis,
                w.half_angle.cos(),
            ));
        }
    }
    out
}

/// Checks every constraint of the problem on the solution's polynomials.
pub(super) fn check_all(p: &Problem, post: &[Option<Posture>], tr: &Translation) {
    let n = p.segment_count();
    let knots = p.knot_times();
    let segs = &tr.segments;
    assert_eq!(segs.len(), n);
    let at = |k: usize, d: usize| {
        if k < n {
            segs[k].derivative(d, 0.0)
        } else {
            segs[n - 1].derivative(d, segs[n - 1].duration)
        }
    };
    // Rounding scale of a derivative evaluated from monomials: sum of the terms' sizes.
    let mag_at = |j: usize, tau: f64, d: usize| -> [f64; 3] {
        std::array::from_fn(|a| {
            (d..8)
                .map(|i| {
                    let f: f64 = ((i - d + 1)..=i).map(|x| x as f64).product();
                    (segs[j].coeffs[a][i] * f * tau.powi((i - d) as i32)).abs()
                })
                .sum::<f64>()
        })
    };
    let mag = |k: usize, d: usize| -> [f64; 3] {
        if k < n {
            mag_at(k, 0.0, d)
        } else {
            mag_at(n - 1, segs[n - 1].duration, d)
        }
    };
    let close = |a: [f64; 3], b: [f64; 3], m: [f64; 3], tol: f64, what: &str| {
        for i in 0..3 {
            assert!(
                (a[i] - b[i]).abs() <= tol * (1.0 + b[i].abs()) + 1e-12 * m[i],
                "{what}: {a:?} vs {b:?}"
            );
        }
    };
    for (k, w) in p.waypoints.iter().enumerate() {
        // The solver's waypoint rule (docs/solver.md, "Acceptance"), at both segments'
        // ends.
        let (x, m) = (at(k, 0), mag(k, 0));
        let mut ends = vec![(x, m)];
        if k > 0 && k < n {
            let j = k - 1;
            ends.push((
                segs[j].derivative(0, segs[j].duration),
                mag_at(j, segs[j].duration, 0),
            ));
        }
        for (x, m) in ends {
            for i in 0..3 {
                assert!(
                    position_holds(x[i], w.position[i], m[i]),
                    "position {k}: {x:?} vs {:?}",
                    w.position
                );
            }
        }
        let hover = if k == 0 || k == n {
            Some([0.0; 3])
        } else {
            None
        };
        for (d, v) in [(1, w.velocity), (2, w.acceleration), (3, w.jerk)] {
            if let Some(v) = v.or(hover) {
                close(at(k, d), v, mag(k, d), 1e-8, &format!("order {d} at {k}"));
            }
        }
        if k > 0 && k < n {
            for d in 1..=4 {
                let l = segs[k - 1].derivative(d, segs[k - 1].duration);
                let r = segs[k].derivative(d, 0.0);
                // Plus the rounding of the monomial evaluation at the segment's end (as
                // `close`): steep programs have coefficients of 1e8 and more.
                let sc = 1e-7 * (1.0 + l.iter().map(|x| x.abs()).fold(0.0, f64::max));
                let m = mag(k, d);
                let ml = mag_at(k - 1, segs[k - 1].duration, d);
                for i in 0..3 {
                    assert!(
                        (l[i] - r[i]).abs() <= sc + 1e-12 * (m[i] + ml[i]),
                        "continuity of order {d} at {k}: {l:?} vs {r:?}"
                    );
                }
            }
            if let (Some(a), Some(b)) = (post[k - 1], post[k])
                && a != b
            {
                close(
                    at(k, 2),
                    [0.0, 0.0, -p.gravity],
                    mag(k, 2),
                    1e-9,
                    &format!("free fall at {k}"),
                );
            }
        }
        assert_eq!(segs[k.min(n - 1)].start, knots[k.min(n - 1)]);
    }
    for (t, axis, cos) in cone_instants(p) {
        let (j, tau) = locate(&knots, t);
        let Some(post) = post[j] else { continue };
        let a = segs[j].derivative(2, tau);
        let w = [a[0], a[1], a[2] + p.gravity];
        let wn = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        let lhs = post.eta() * (w[0] * axis[0] + w[1] * axis[1] + w[2] * axis[2]);
        // Plus the rounding of the monomial evaluation (the solver's rule).
        let m: f64 = mag_at(j, tau, 2).iter().sum();
        assert!(
            lhs >= cos * wn - 1e-6 * (p.gravity + wn) - 1e-12 * m,
            "cone at t={t}: {lhs} < {}",
            cos * wn
        );
    }
    for c in &p.corridors {
        for &j in &c.segments {
            for m in 0..c.samples {
                let tau = segs[j].duration * m as f64 / (c.samples - 1) as f64;
                let x = segs[j].derivative(0, tau);
                for i in 0..3 {
                    // The solver's acceptance rule (docs/solver.md, "Acceptance").
                    let tol = BOX_TOL * (1.0 + c.min[i].abs().max(c.max[i].abs()));
                    assert!(
                        x[i] <= c.max[i] + tol && x[i] >= c.min[i] - tol,
                        "corridor seg {j} sample {m}: {x:?}"
                    );
                }
            }
        }
    }
    for w in &p.windows {
        let v = at(w.waypoint, 1);
        let u = unit(w.narrow_axis);
        let dot = v[0] * u[0] + v[1] * u[1] + v[2] * u[2];
        // The solver's rule (docs/solver.md, "Acceptance"): an equality to 1e-8 (1 + |v|_1),
        // plus the rounding of the monomial evaluation.
        let m = mag(w.waypoint, 1);
        let terms = (0..3).map(|a| u[a].abs() * m[a]).sum::<f64>();
        assert!(
            window_plane_holds(dot, v, terms, WINDOW_TOL),
            "window velocity {dot}"
        );
    }
    let cost: f64 = segs.iter().map(|s| s.snap_cost()).sum();
    assert_eq!(cost, tr.cost);
    for (s, q) in segs.iter().zip(post) {
        assert_eq!(s.posture, q.unwrap_or(Plus));
    }
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

/// Four segments with every constraint kind.
pub(super) fn rich_problem() -> Problem {
    let mut wps = vec![
        Waypoint::at([0.0, 0.0, 1.0]),
        Waypoint::at([1.0, 0.5, 1.5]),
        Waypoint::at([2.0, 0.0, 2.0]),
        Waypoint::at([2.5, -0.5, 1.5]),
        Waypoint::at([3.0, 0.0, 1.0]),
    ];
    wps[3].velocity = Some([1.0, 0.2, -0.3]);
    wps[2].jerk = Some([0.5, -0.5, 1.0]);
    let mut p = Problem::new("rich", wps, Timing::Durations(vec![1.2, 0.9, 1.0, 1.3]));
    // Near-vertical thrust inside segment 0 (active: the move needs tilt).
    p.attitude.push(AttitudeConstraint {
        axis: [0.0, 0.0, 1.0],
        half_angle: 25f64.to_radians(),
        when: AttitudeWhen::Interval {
            t0: 0.3,
            t1: 0.9,
            samples: 4,
        },
    });
    // Upside down at waypoint 3 (segment 3 flies '-').
    p.attitude.push(AttitudeConstraint {
        axis: [0.0, 0.0, -1.0],
        half_angle: 60f64.to_radians(),
        when: AttitudeWhen::Waypoint(3),
    });
    p.corridors.push(Corridor {
        segments: vec![0, 1],
        min: [-0.3, -0.3, 0.75],
        max: [2.1, 0.56, 2.1],
        samples: 9,
    });
    p.windows.push(Window {
        waypoint: 1,
        narrow_axis: unit([1.0, -1.0, 0.2]),
        half_angle: 80f64.to_radians(),
        before: 0.2,
        after: 0.2,
        samples: 2,
    });
    p
}

#[test]
fn every_constraint_kind_is_met() {
    let p = rich_problem();
    let prog = TranslationProgram::new(&p).unwrap();
    let post = vec![Some(Plus), Some(Plus), Some(Minus), Some(Minus)];
    let tr = solved(prog.solve(&post).unwrap());
    assert_ne!(
        tr.solver,
        Solver::FastPath,
        "the rich problem has active inequalities"
    );
    check_all(&p, &post, &tr);
    // The equality-only optimum violates something (so the constraints above were active)
    // and is cheaper.
    let eq = solved(prog.solve_with(&post, Solver::FastPath).unwrap());
    assert!(eq.cost < tr.cost);
    // Deterministic: bit-identical on a second solve.
    assert_eq!(solved(prog.solve(&post).unwrap()), tr);
    // Partial sequences too.
    for q in [
        vec![Some(Plus), None, Some(Minus), Some(Minus)],
        vec![None; 4],
    ] {
        let t = solved(prog.solve(&q).unwrap());
        check_all(&p, &q, &t);
        assert!(t.cost <= tr.cost * (1.0 + 1e-9));
    }
}

#[test]
fn equality_programs_satisfy_their_constraints() {
    let mut rng = Rng(12345);
    let mut infeasible = 0;
    for case in 0..100 {
        let n = 2 + case % 5;
        let mut p = random_problem(&mut rng, n);
        // A window plane that couples the axes, with cones dropped (unfixed segments).
        p.windows.push(Window {
            waypoint: 1,
            narrow_axis: unit(rng.vec3(1.0)),
            half_angle: 0.5,
            before: 0.05,
            after: 0.05,
            samples: 1,
        });
        p.waypoints[1].velocity = None;
        let prog = TranslationProgram::new(&p).unwrap();
        let full = random_postures(&mut rng, &p);
        let post: Vec<Option<Posture>> = full
            .iter()
            .enumerate()
            .map(|(j, &s)| if j == 0 || j == 1 { None } else { Some(s) })
            .collect();
        let a = match prog.solve_with(&post, Solver::FastPath).unwrap() {
            Outcome::Solved(a) => a,
            Outcome::Infeasible => {
                // e.g. fixed acceleration and jerk at the window waypoint: snap continuity
                // determines the velocity, the plane overdetermines it. Clarabel must not find
                // a solution (it certifies the infeasibility or stops without an answer:
                // interior-point methods do not certify inconsistent equalities reliably).
                assert!(!matches!(
                    prog.solve_with(&post, Solver::Clarabel),
                    Ok(Outcome::Solved(_))
                ));
                infeasible += 1;
                continue;
            }
        };
        check_all(&p, &post, &a);
        let d = solved(prog.solve_with(&post, Solver::Clarabel).unwrap());
        assert!(
            rel(a.cost, d.cost) < 1e-8,
            "case {case}: {} vs {}",
            a.cost,
            d.cost
        );
        let b = solved(prog.solve_with(&vec![None; n], Solver::Clarabel).unwrap());
        let c = solved(prog.solve_with(&vec![None; n], Solver::FastPath).unwrap());
        assert!(
            rel(b.cost, c.cost) < 1e-8,
            "case {case}: {} vs {}",
            b.cost,
            c.cost
        );
    }
    assert!(infeasible < 40, "{infeasible} infeasible cases");
}

#[test]
fn relaxation_is_a_lower_bound() {
    let mut rng = Rng(777);
    for case in 0..10 {
        let n = 2 + case % 4;
        let mut p = random_problem(&mut rng, n);
        for w in p.waypoints.iter_mut() {
            w.acceleration = None;
        }
        if case % 2 == 0 {
            // a cone on the second segment (active or not)
            let t = p.knot_times();
            p.attitude.push(AttitudeConstraint {
                axis: [0.0, 0.0, 1.0],
                half_angle: 30f64.to_radians(),
                when: AttitudeWhen::Interval {
                    t0: t[1] + 0.1 * (t[2] - t[1]),
                    t1: t[1] + 0.9 * (t[2] - t[1]),
                    samples: 3,
                },
            });
        }
        let prog = TranslationProgram::new(&p).unwrap();
        let full = random_postures(&mut rng, &p);
        let Outcome::Solved(tf) = prog.solve_fixed(&full).unwrap() else {
            continue;
        };
        for mask in 1..(1u32 << n) {
            let q: Vec<Option<Posture>> = full
                .iter()
                .enumerate()
                .map(|(j, &s)| if mask >> j & 1 == 1 { None } else { Some(s) })
                .collect();
            let tq = solved(prog.solve(&q).unwrap());
            assert!(
                tq.cost <= tf.cost * (1.0 + 1e-9),
                "case {case} mask {mask}: {} > {}",
                tq.cost,
                tf.cost
            );
        }
    }
}

#[test]
fn infeasible_programs_are_reported() {
    let base = || {
        Problem::new(
            "inf",
            vec![
                Waypoint::at([0.0; 3]),
                Waypoint::at([1.0, 0.0, 0.0]),
                Waypoint::at([2.0, 1.0, 0.0]),
            ],
            Timing::Durations(vec![1.0, 1.5]),
        )
    };
    let pp = [Some(Plus), Some(Plus)];
    // Corridor excluding a waypoint.
    let mut p = base();
    p.corridors.push(Corridor {
        segments: vec![1],
        min: [-1.0, -1.0, -1.0],
        max: [1.5, 2.0, 1.0],
        samples: 4,
    });
    assert_eq!(
        TranslationProgram::new(&p).unwrap().solve(&pp).unwrap(),
        Outcome::Infeasible
    );
    // ... and the same box on segment 0 only is fine.
    p.corridors[0].segments = vec![0];
    assert!(matches!(
        TranslationProgram::new(&p).unwrap().solve(&pp).unwrap(),
        Outcome::Solved(_)
    ));
    // A cone contradicting the hover acceleration at the start.
    let mut p = base();
    p.attitude.push(AttitudeConstraint {
        axis: [1.0, 0.0, 0.0],
        half_angle: 20f64.to_radians(),
        when: AttitudeWhen::Waypoint(0),
    });
    let prog = TranslationProgram::new(&p).unwrap();
    assert_eq!(prog.solve(&pp).unwrap(), Outcome::Infeasible);
    assert_eq!(
        prog.solve_with(&pp, Solver::Clarabel).unwrap(),
        Outcome::Infeasible
    );
    assert!(matches!(
        prog.solve(&[None, Some(Plus)]).unwrap(),
        Outcome::Solved(_)
    ));
    // '-' at hover with axis +e3 contradicts too; '-' with axis -e3 is fine.
    let mut p = base();
    p.attitude.push(AttitudeConstraint {
        axis: [0.0, 0.0, 1.0],
        half_angle: 20f64.to_radians(),
        when: AttitudeWhen::Waypoint(2),
    });
    let prog = TranslationProgram::new(&p).unwrap();
    assert_eq!(
        prog.solve(&[Some(Plus), Some(Minus)]).unwrap(),
        Outcome::Infeasible
    );
    assert!(matches!(prog.solve(&pp).unwrap(), Outcome::Solved(_)));
    // Conflicting accelerations: the file's acceleration at a free-fall waypoint.
    let mut p = base();
    p.waypoints[1].acceleration = Some([0.0, 0.0, -9.0]);
    let prog = TranslationProgram::new(&p).unwrap();
    assert_eq!(
        prog.solve(&[Some(Plus), Some(Minus)]).unwrap(),
        Outcome::Infeasible
    );
    assert!(matches!(prog.solve(&pp).unwrap(), Outcome::Solved(_)));
    p.waypoints[1].acceleration = Some([0.0, 0.0, -9.81]);
    let prog = TranslationProgram::new(&p).unwrap();
    assert!(matches!(
        prog.solve(&[Some(Plus), Some(Minus)]).unwrap(),
        Outcome::Solved(_)
    ));
    // A cone inside a segment that the equalities make impossible: one rest-to-rest segment
    // in z is fully determined (z == 0), and '+' with a half-space on -e3 needs a_z <= -g.
    // Only Clarabel can see it (certificate).
    let mut p = Problem::new(
        "cert",
        vec![Waypoint::at([0.0; 3]), Waypoint::at([1.0, 0.0, 0.0])],
        Timing::Durations(vec![1.0]),
    );
    p.attitude.push(AttitudeConstraint {
        axis: [0.0, 0.0, -1.0],
        half_angle: std::f64::consts::FRAC_PI_2,
        when: AttitudeWhen::Interval {
            t0: 0.4,
            t1: 0.6,
            samples: 2,
        },
    });
    let prog = TranslationProgram::new(&p).unwrap();
    assert_eq!(prog.solve(&[Some(Plus)]).unwrap(), Outcome::Infeasible);
    assert!(matches!(
        prog.solve(&[Some(Minus)]).unwrap(),
        Outcome::Solved(_)
    ));
    assert!(matches!(prog.solve(&[None]).unwrap(), Outcome::Solved(_)));
    // Snap continuity that fixed derivatives contradict: every segment fully determined.
    let mut p = base();
    p.waypoints.push(Waypoint::at([3.0, 1.0, 0.0]));
    p.timing = Timing::Durations(vec![1.0, 1.5, 1.0]);
    for k in [1, 2] {
        p.waypoints[k].velocity = Some([1.0, 0.0, 0.0]);
        p.waypoints[k].acceleration = Some([0.0, 0.5, 0.0]);
        p.waypoints[k].jerk = Some([0.0, 0.0, 0.0]);
    }
    let prog = TranslationProgram::new(&p).unwrap();
    let ppp = [Some(Plus); 3];
    assert_eq!(prog.solve(&ppp).unwrap(), Outcome::Infeasible);
    assert_eq!(
        prog.solve_with(&ppp, Solver::Clarabel).unwrap(),
        Outcome::Infeasible
    );
}

/// Dense KKT of the single-axis Hermite program with offsets (monomial coefficients, SI):
/// returns left-side knot values and cost. `extra` rows act on left-side values.
fn dense_knot_solve(
    dur: &[f64],
    axes: usize,
    fixed: &[[bool; 4]],
    values: &[Vec<[f64; 4]>],
    offsets: &[Vec<[f64; 4]>],
    extra: &[KnotEquality],
    snap_rows: &[(usize, usize)],
) -> (Vec<Vec<[f64; 4]>>, f64) {
    let n = dur.len();
    let nv = axes * 8 * n;
    let var = |a: usize, j: usize, i: usize| (a * n + j) * 8 + i;
    let fact = |i: usize, d: usize| -> f64 { ((i - d + 1)..=i).map(|x| x as f64).product() };
    // derivative row of segment j at tau
    let drow = |_j: usize, d: usize, tau: f64| -> Vec<(usize, f64)> {
        (d..8)
            .map(|i| (i, fact(i, d) * tau.powi((i - d) as i32)))
            .collect()
    };
    let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    // left value of knot k, order d, axis a as a linear form
    let left = |a: usize, k: usize, d: usize| -> (Vec<(usize, f64)>, f64) {
        if k == 0 {
            // value = start of seg 0 - offset
            (
                drow(0, d, 0.0)
                    .into_iter()
                    .map(|(i, c)| (var(a, 0, i), c))
                    .collect(),
                -offsets[a][0][d],
            )
        } else {
            (
                drow(k - 1, d, dur[k - 1])
                    .into_iter()
                    .map(|(i, c)| (var(a, k - 1, i), c))
                    .collect(),
                0.0,
            )
        }
    };
    for a in 0..axes {
        for k in 0..=n {
            for d in 0..4 {
                if k > 0 && k < n {
                    // right - left = offset
                    let mut r: Vec<(usize, f64)> = drow(k, d, 0.0)
                        .into_iter()
                        .map(|(i, c)| (var(a, k, i), c))
                        .collect();
                    r.extend(
                        drow(k - 1, d, dur[k - 1])
                            .into_iter()
                            .map(|(i, c)| (var(a, k - 1, i), -c)),
                    );
                    rows.push((r, offsets[a][k][d]));
                }
                if fixed[k][d] {
                    let (r, c0) = left(a, k, d);
                    rows.push((r, values[a][k][d] - c0));
                }
            }
        }
        for &(ax, k) in snap_rows {
            if ax == a {
                let mut r: Vec<(usize, f64)> = drow(k - 1, 4, dur[k - 1])
                    .into_iter()
                    .map(|(i, c)| (var(a, k - 1, i), c))
                    .collect();
                r.extend(drow(k, 4, 0.0).into_iter().map(|(i, c)| (var(a, k, i), -c)));
                rows.push((r, 0.0));
            }
        }
    }
    for e in extra {
        let mut r = Vec::new();
        let mut rhs = e.rhs;
        for &(a, k, d, c) in &e.terms {
            let (l, c0) = left(a, k, d);
            r.extend(l.into_iter().map(|(v, x)| (v, c * x)));
            rhs -= c * c0;
        }
        rows.push((r, rhs));
    }
    let m = rows.len();
    let mut kkt = DMatrix::<f64>::zeros(nv + m, nv + m);
    let mut b = DVector::<f64>::zeros(nv + m);
    for a in 0..axes {
        for j in 0..n {
            for i in 4..8 {
                for k in 4..8 {
                    let e = (i + k - 7) as i32;
                    kkt[(var(a, j, i), var(a, j, k))] =
                        2.0 * fact(i, 4) * fact(k, 4) * dur[j].powi(e) / e as f64;
                }
            }
        }
    }
    for (r, (row, rhs)) in rows.iter().enumerate() {
        for &(v, c) in row {
            kkt[(nv + r, v)] += c;
            kkt[(v, nv + r)] += c;
        }
        b[nv + r] = *rhs;
    }
    let x = kkt.lu().solve(&b).expect("KKT solvable");
    let mut out = vec![vec![[0.0; 4]; n + 1]; axes];
    let mut cost = 0.0;
    for a in 0..axes {
        for k in 0..=n {
            for d in 0..4 {
                let (l, c0) = left(a, k, d);
                out[a][k][d] = l.iter().map(|&(v, c)| c * x[v]).sum::<f64>() + c0;
            }
        }
        for j in 0..n {
            let c: [f64; 8] = std::array::from_fn(|i| x[var(a, j, i)]);
            cost += exact_snap_cost(&c, dur[j]);
        }
    }
    (out, cost)
}

#[test]
fn knot_system_with_offsets_matches_dense_kkt() {
    let mut rng = Rng(4242);
    for case in 0..8 {
        let n = 1 + case % 5;
        let dur: Vec<f64> = (0..n).map(|_| rng.range(0.3, 3.0)).collect();
        let mut fixed = vec![[true; 4]; n + 1];
        for f in fixed.iter_mut().take(n).skip(1) {
            for d in 0..4 {
                f[d] = d == 0 || rng.next() < 0.3;
            }
        }
        let draw = |rng: &mut Rng| -> Vec<[f64; 4]> {
            (0..=n)
                .map(|_| {
                    [
                        rng.range(-2.0, 2.0),
                        rng.range(-2.0, 2.0),
                        rng.range(-2.0, 2.0),
                        rng.range(-2.0, 2.0),
                    ]
                })
                .collect()
        };
        let values = [draw(&mut rng), draw(&mut rng)];
        let offsets = [draw(&mut rng), draw(&mut rng)];
        let sys = KnotSystem::new(&dur, &fixed).unwrap();
        // single axis
        let (kv, cost) = sys.solve(&values[0], &offsets[0]);
        let (dk, dc) = dense_knot_solve(&dur, 1, &fixed, &values[..1], &offsets[..1], &[], &[]);
        assert!(rel(cost, dc) < 1e-8, "case {case}: {cost} vs {dc}");
        for k in 0..=n {
            for d in 0..4 {
                assert!(
                    (kv[k][d] - dk[0][k][d]).abs() < 1e-7 * (1.0 + dk[0][k][d].abs()),
                    "case {case} knot {k} order {d}"
                );
            }
        }
        if n < 2 {
            continue;
        }
        // two axes, snap continuity on axis 0 at knot 1, and a row coupling the axes
        let snap = sys.snap_continuity(0, 1, &offsets[0]);
        let couple = KnotEquality {
            terms: vec![(0, n - 1, 1, 0.6), (1, n - 1, 1, 0.8), (1, 1, 2, -0.3)],
            rhs: 0.25,
        };
        let vals: [&[[f64; 4]]; 2] = [&values[0], &values[1]];
        let offs: [&[[f64; 4]]; 2] = [&offsets[0], &offsets[1]];
        let rows = [snap, couple.clone()];
        let Ok((kv, cost)) = sys.solve_constrained(&vals, &offs, &rows) else {
            // only legitimate when the coupling row hits fixed entries only
            assert!(fixed[n - 1][1] && fixed[1][2]);
            continue;
        };
        let (dk, dc) = dense_knot_solve(&dur, 2, &fixed, &values, &offsets, &[couple], &[(0, 1)]);
        assert!(
            rel(cost, dc) < 1e-8,
            "case {case} constrained: {cost} vs {dc}"
        );
        for a in 0..2 {
            for k in 0..=n {
                for d in 0..4 {
                    assert!(
                        (kv[a][k][d] - dk[a][k][d]).abs() < 1e-6 * (1.0 + dk[a][k][d].abs()),
                        "case {case} axis {a} knot {k} order {d}"
                    );
                }
            }
        }
        // The snap really is continuous on axis 0 at knot 1 (right side = left + offset).
        let seg = |j: usize| {
            hermite_segment(
                [
                    kv[0][j][0] + offsets[0][j][0],
                    kv[0][j][1] + offsets[0][j][1],
                    kv[0][j][2] + offsets[0][j][2],
                    kv[0][j][3] + offsets[0][j][3],
                ],
                kv[0][j + 1],
                dur[j],
            )
        };
        let (s0, s1) = (seg(0), seg(1));
        let (l, r) = (
            eval_derivative(&s0, 4, dur[0]),
            eval_derivative(&s1, 4, 0.0),
        );
        assert!((l - r).abs() < 1e-6 * (1.0 + l.abs()), "snap {l} vs {r}");
    }
}

#[test]
fn segments_are_si_and_timed() {
    let mut rng = Rng(99);
    let p = random_problem(&mut rng, 3);
    let prog = TranslationProgram::new(&p).unwrap();
    let tr = solved(prog.solve(&[Some(Plus), None, Some(Minus)]).unwrap());
    let knots = p.knot_times();
    for (j, s) in tr.segments.iter().enumerate() {
        assert_eq!(s.start, knots[j]);
        assert_eq!(s.duration, p.durations()[j]);
    }
    let _: &Segment = &tr.segments[0];
}

#[test]
fn inactive_cones_keep_the_fast_path() {
    // A wide cone that the equality-only optimum already meets: the fast path answers, and
    // Clarabel (with the cone) finds the same optimum.
    let wps = vec![
        Waypoint::at([0.0, 0.0, 1.0]),
        Waypoint::at([1.0, 0.5, 1.2]),
        Waypoint::at([2.0, 0.0, 1.0]),
    ];
    let mut p = Problem::new("wide", wps, Timing::Durations(vec![1.5, 1.5]));
    p.attitude.push(AttitudeConstraint {
        axis: [0.0, 0.0, 1.0],
        half_angle: 80f64.to_radians(),
        when: AttitudeWhen::Interval {
            t0: 0.2,
            t1: 2.8,
            samples: 11,
        },
    });
    p.corridors.push(Corridor {
        segments: vec![0, 1],
        min: [-1.0, -1.0, 0.0],
        max: [3.0, 2.0, 3.0],
        samples: 8,
    });
    let prog = TranslationProgram::new(&p).unwrap();
    let post = [Some(Plus), Some(Plus)];
    let a = solved(prog.solve(&post).unwrap());
    assert_eq!(a.solver, Solver::FastPath);
    check_all(&p, &post, &a);
    let b = solved(prog.solve_with(&post, Solver::Clarabel).unwrap());
    assert!(rel(a.cost, b.cost) < 1e-8, "{} vs {}", a.cost, b.cost);
    // Tightening the cone to 10 degrees makes it active: Clarabel, higher cost, still met.
    p.attitude[0].half_angle = 10f64.to_radians();
    let prog = TranslationProgram::new(&p).unwrap();
    let c = solved(prog.solve(&post).unwrap());
    assert_ne!(c.solver, Solver::FastPath);
    assert!(c.cost > a.cost * (1.0 + 1e-6));
    check_all(&p, &post, &c);
}

#[test]
fn bad_programs_are_errors_not_panics() {
    let two = || vec![Waypoint::at([0.0; 3]), Waypoint::at([1.0, 0.0, 0.0])];
    assert!(
        TranslationProgram::new(&Problem::new(
            "one",
            vec![Waypoint::at([0.0; 3])],
            Timing::NominalSpeed(1.0)
        ))
        .is_err()
    );
    assert!(
        TranslationProgram::new(&Problem::new(
            "nan",
            two(),
            Timing::Durations(vec![f64::NAN])
        ))
        .is_err()
    );
    assert!(
        TranslationProgram::new(&Problem::new(
            "zero",
            vec![Waypoint::at([0.0; 3]); 2],
            Timing::NominalSpeed(1.0)
        ))
        .is_err()
    );
    let mut p = Problem::new("cone", two(), Timing::Durations(vec![1.0]));
    p.attitude.push(AttitudeConstraint {
        axis: [0.0; 3],
        half_angle: 0.3,
        when: AttitudeWhen::Waypoint(0),
    });
    assert!(TranslationProgram::new(&p).is_err());
    p.attitude[0].axis = [0.0, 0.0, 2.0];
    p.attitude[0].half_angle = f64::NAN;
    assert!(TranslationProgram::new(&p).is_err());
    p.attitude[0].half_angle = 0.3;
    p.attitude[0].when = AttitudeWhen::Interval {
        t0: 0.5,
        t1: 7.0,
        samples: 3,
    };
    assert!(TranslationProgram::new(&p).is_err());
    // A non-unit axis is normalised: same answer as the unit axis.
    p.attitude[0].when = AttitudeWhen::Interval {
        t0: 0.2,
        t1: 0.8,
        samples: 3,
    };
    p.attitude[0].half_angle = 5f64.to_radians();
    let a = TranslationProgram::new(&p)
        .unwrap()
        .solve(&[Some(Plus)])
        .unwrap();
    p.attitude[0].axis = [0.0, 0.0, 1.0];
    let b = TranslationProgram::new(&p)
        .unwrap()
        .solve(&[Some(Plus)])
        .unwrap();
    assert_eq!(a, b);
    // Wrong number of postures.
    assert!(
        TranslationProgram::new(&p)
            .unwrap()
            .solve(&[Some(Plus), None])
            .is_err()
    );
}

/// Solves the square system `a x = b` in double-double by Gaussian elimination with
/// partial pivoting.
fn dd_solve(mut a: Vec<Vec<Dd>>, mut b: Vec<Dd>) -> Vec<Dd> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().partial_cmp(&a[j][c].abs()).unwrap())
            .unwrap();
        assert!(a[p][c].abs() > 0.0, "reference KKT singular");
        a.swap(c, p);
        b.swap(c, p);
        for r in (c + 1)..n {
            if a[r][c].0 == 0.0 {
                continue;
            }
            let m = a[r][c].div(a[c][c]);
            for k in c..n {
                let t = m.mul(a[c][k]);
                a[r][k] = a[r][k].sub(t);
            }
            let t = m.mul(b[c]);
            b[r] = b[r].sub(t);
        }
    }
    let mut x = vec![Dd::from(0.0); n];
    for r in (0..n).rev() {
        let mut s = b[r];
        for k in (r + 1)..n {
            s = s.sub(a[r][k].mul(x[k]));
        }
        x[r] = s.div(a[r][r]);
    }
    x
}

/// Dense reference for an equality-only problem (test-side, independent of the knot
/// system): per axis, the variables are the monomial coefficients of `p_j(s) = x(T_j s)` on
/// `s in [0, 1]` scaled by `T_j^-3.5` (`r_j`), so that the snap cost of every segment is the
/// same form `r_j^T Q r_j`; the rows (waypoints, fixed derivatives, free fall at a posture
/// change, continuity of orders 1..4) are scaled to unit maximum. One KKT system per axis,
/// solved in double-double arithmetic (the system is badly conditioned when durations differ
/// by orders of magnitude). Returns the cost J and the knot derivatives
/// `[axis][knot][order]`.
fn dense_reference(p: &Problem, post: &[Posture]) -> (f64, Vec<Vec<[f64; 4]>>) {
    let n = p.segment_count();
    let dur = p.durations();
    let fall = |i: usize, d: usize| -> f64 { ((i - d + 1)..=i).map(|x| x as f64).product() };
    let nv = 8 * n;
    let mut total = Dd::from(0.0);
    let mut knots = vec![vec![[0.0; 4]; n + 1]; 3];
    for axis in 0..3 {
        // x^(d) at s on segment j: T_j^(3.5 - d) sum_i r_i fall(i, d) s^(i - d)
        let drow = |j: usize, d: usize, s: f64| -> Vec<(usize, f64)> {
            let f = dur[j].powf(3.5 - d as f64);
            (d..8)
                .map(|i| (8 * j + i, f * fall(i, d) * s.powi((i - d) as i32)))
                .collect()
        };
        let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
        for k in 0..=n {
            let w = &p.waypoints[k];
            let hover = k == 0 || k == n;
            let mut fixed: [Option<f64>; 4] = [
                Some(w.position[axis]),
                w.velocity.map(|v| v[axis]),
                w.acceleration.map(|v| v[axis]),
                w.jerk.map(|v| v[axis]),
            ];
            if hover {
                for f in fixed.iter_mut().skip(1) {
                    f.get_or_insert(0.0);
                }
            } else if post[k - 1] != post[k] {
                fixed[2] = Some(if axis == 2 { -p.gravity } else { 0.0 });
            }
            let (j, s) = if k < n { (k, 0.0) } else { (n - 1, 1.0) };
            for (d, f) in fixed.iter().enumerate() {
                if let Some(v) = f {
                    rows.push((drow(j, d, s), *v));
                }
            }
            if k > 0 && k < n {
                rows.push((drow(k - 1, 0, 1.0), w.position[axis]));
                for d in 1..=4 {
                    let mut r = drow(k - 1, d, 1.0);
                    r.extend(drow(k, d, 0.0).into_iter().map(|(v, c)| (v, -c)));
                    rows.push((r, 0.0));
                }
            }
        }
        let m = rows.len();
        let zero = Dd::from(0.0);
        let mut kkt = vec![vec![zero; nv + m]; nv + m];
        let mut b = vec![zero; nv + m];
        let q = |i: usize, k: usize| 2.0 * fall(i, 4) * fall(k, 4) / (i + k - 7) as f64;
        for j in 0..n {
            for i in 4..8 {
                for k in 4..8 {
                    kkt[8 * j + i][8 * j + k] = Dd::from(q(i, k));
                }
            }
        }
        for (r, (row, rhs)) in rows.iter().enumerate() {
            let sc = row.iter().map(|e| e.1.abs()).fold(0.0, f64::max);
            for &(v, c) in row {
                let e = Dd::from(c).div(Dd::from(sc));
                kkt[nv + r][v] = kkt[nv + r][v].add(e);
                kkt[v][nv + r] = kkt[v][nv + r].add(e);
            }
            b[nv + r] = Dd::from(*rhs).div(Dd::from(sc));
        }
        let x = dd_solve(kkt, b);
        // Knot derivatives from the solution (left side; the start of segment 0 at knot 0),
        // then each segment's cost from its own Hermite interpolation of them: the monomial
        // coefficients of a short segment are large and nearly cancel in its snap, so the
        // cost is not taken from them directly.
        let mut kd = vec![[zero; 4]; n + 1];
        for (k, kv) in kd.iter_mut().enumerate() {
            let (j, s) = if k == 0 { (0, 0.0) } else { (k - 1, 1.0) };
            for (d, v) in kv.iter_mut().enumerate() {
                *v = drow(j, d, s)
                    .iter()
                    .fold(zero, |acc, &(i, c)| acc.add(Dd::from(c).mul(x[i])));
                knots[axis][k][d] = v.0;
            }
        }
        for j in 0..n {
            // p(s) = x(T s): p^(d)(0) = T^d x^(d)(t_j), p^(d)(1) = T^d x^(d)(t_j+1)
            let mut m = vec![vec![zero; 8]; 8];
            let mut rhs = vec![zero; 8];
            for d in 0..4 {
                m[d][d] = Dd::from(fall(d, d));
                for i in d..8 {
                    m[4 + d][i] = Dd::from(fall(i, d));
                }
                let td = Dd::from(dur[j].powi(d as i32));
                rhs[d] = kd[j][d].mul(td);
                rhs[4 + d] = kd[j + 1][d].mul(td);
            }
            let c = dd_solve(m, rhs);
            let w = Dd::from(dur[j].powi(-7));
            for i in 4..8 {
                for k in 4..8 {
                    let t = c[i].mul(c[k]).mul(Dd::from(0.5 * q(i, k)));
                    total = total.add(t.mul(w));
                }
            }
        }
    }
    (total.0, knots)
}

fn dense_reference_cost(p: &Problem, post: &[Posture]) -> f64 {
    dense_reference(p, post).0
}

/// Largest violation of the waypoint positions and of C^4 continuity at the knots, each
/// relative to the size of the derivative (1 + |value|).
fn joint_error(p: &Problem, t: &Translation) -> f64 {
    let mut worst = 0.0f64;
    let segs = &t.segments;
    for (j, s) in segs.iter().enumerate() {
        for ax in 0..3 {
            let x0 = eval_derivative(&s.coeffs[ax], 0, 0.0);
            let x1 = eval_derivative(&s.coeffs[ax], 0, s.duration);
            worst = worst.max((x0 - p.waypoints[j].position[ax]).abs());
            worst = worst.max((x1 - p.waypoints[j + 1].position[ax]).abs());
            if j + 1 < segs.len() {
                for d in 1..=4 {
                    let l = eval_derivative(&s.coeffs[ax], d, s.duration);
                    let r = eval_derivative(&segs[j + 1].coeffs[ax], d, 0.0);
                    worst = worst.max((l - r).abs() / (1.0 + l.abs().max(r.abs())));
                }
            }
        }
    }
    worst
}

/// Durations differing by up to 1e3 (each 10^U(-3, 0) s, waypoints a velocity of a few m/s
/// times the duration apart): the fast path agrees with the dense reference and with
/// Clarabel (where Clarabel solves).
#[test]
fn uneven_durations_match_dense_reference_and_clarabel() {
    let mut rng = Rng(0x005e_ed0f_d07a);
    let mut clarabel_compared = 0;
    let mut max_ratio = 1.0f64;
    for case in 0..60 {
        let n = 2 + case % 5;
        let mut d: Vec<f64> = (0..n).map(|_| 10f64.powf(rng.range(-3.0, 0.0))).collect();
        // make sure the extreme ratios occur
        if case % 3 == 0 {
            d[case % n] = 1e-3;
            d[(case + 1) % n] = 1.0;
        }
        max_ratio = max_ratio.max(
            d.iter().cloned().fold(0.0, f64::max) / d.iter().cloned().fold(f64::MAX, f64::min),
        );
        let mut pos = [0.0; 3];
        let mut wps = vec![Waypoint::at(pos)];
        for &t in &d {
            let v = rng.vec3(3.0);
            for a in 0..3 {
                pos[a] += v[a] * t;
            }
            wps.push(Waypoint::at(pos));
        }
        for w in wps.iter_mut().take(n).skip(1) {
            if rng.next() < 0.3 {
                w.velocity = Some(rng.vec3(2.0));
            }
            if rng.next() < 0.2 {
                w.jerk = Some(rng.vec3(5.0));
            }
        }
        let p = Problem::new("uneven", wps, Timing::Durations(d.clone()));
        let prog = TranslationProgram::new(&p).unwrap();
        let post = random_postures(&mut rng, &p);
        let a = solved(prog.solve_fixed(&post).unwrap());
        assert_eq!(a.solver, Solver::FastPath, "case {case}");
        let reference = dense_reference_cost(&p, &post);
        assert!(
            rel(a.cost, reference) < 1e-8,
            "case {case} {d:?}: fast {} vs dense {reference}",
            a.cost
        );
        // Clarabel where it solves (it is the independent formulation of the program).
        if let Ok(Outcome::Solved(b)) = prog.solve_with(&some(&post), Solver::Clarabel) {
            // "Cleanly": Clarabel's trajectory meets the waypoints and is C^4 to 1e-10
            // (relative to the size of each derivative); an interior-point answer that is
            // off by more than that can be cheaper than the exact optimum.
            if joint_error(&p, &b) > 1e-10 {
                continue;
            }
            clarabel_compared += 1;
            assert!(
                rel(a.cost, b.cost) < 1e-8,
                "case {case} {d:?}: fast {} vs Clarabel {}",
                a.cost,
                b.cost
            );
        }
        // The segments join: positions at the waypoints, C^3 at the knots.
        for (j, s) in a.segments.iter().enumerate() {
            for ax in 0..3 {
                let x0 = eval_derivative(&s.coeffs[ax], 0, 0.0);
                let x1 = eval_derivative(&s.coeffs[ax], 0, s.duration);
                // rounding of the monomial sum at tau = T
                let mag: f64 = (0..8)
                    .map(|i| (s.coeffs[ax][i] * s.duration.powi(i as i32)).abs())
                    .sum();
                assert!((x0 - p.waypoints[j].position[ax]).abs() < 1e-9);
                assert!(
                    (x1 - p.waypoints[j + 1].position[ax]).abs() < 1e-12 * mag + 1e-9,
                    "case {case} segment {j}: {x1} vs {} ({mag})",
                    p.waypoints[j + 1].position[ax]
                );
            }
        }
    }
    assert!(max_ratio > 999.0);
    assert!(
        clarabel_compared >= 5,
        "Clarabel solved {clarabel_compared}"
    );
}

/// The reported case: durations [1, 0.03, 1] (and 0.003, 0.001) gave "singular knot system".
#[test]
fn short_segment_between_long_ones_solves() {
    for short in [0.03, 0.003, 0.001] {
        let wps = vec![
            Waypoint::at([0.0, 0.0, 0.0]),
            Waypoint::at([1.0, 0.0, 0.5]),
            Waypoint::at([1.0 + short, 0.0, 0.5 + 0.02 * short / 0.03]),
            Waypoint::at([2.0, 0.0, 0.0]),
        ];
        let p = Problem::new("short", wps, Timing::Durations(vec![1.0, short, 1.0]));
        let prog = TranslationProgram::new(&p).unwrap();
        let a = solved(prog.solve_fixed(&[Plus; 3]).unwrap());
        assert_eq!(a.solver, Solver::FastPath);
        let reference = dense_reference_cost(&p, &[Plus; 3]);
        assert!(
            rel(a.cost, reference) < 1e-8,
            "{short}: {} vs {reference}",
            a.cost
        );
        let b = solved(
            prog.solve_with(&some(&[Plus; 3]), Solver::Clarabel)
                .unwrap(),
        );
        assert!(
            rel(a.cost, b.cost) < 1e-6,
            "{short}: {} vs {}",
            a.cost,
            b.cost
        );
    }
}

/// A random program of the kind the search solves: a path at a few m/s with random
/// durations (sometimes uneven), knife-edge windows (velocity plane and narrow cones, the
/// postures switching at the window half of the time), attitude intervals, corridors, and a
/// random posture sequence (some segments unfixed).
pub(super) fn stress_program(rng: &mut Rng) -> (Problem, Vec<Option<Posture>>) {
    let n = 2 + (rng.next() * 5.0) as usize;
    let uneven = rng.next() < 0.2;
    let d: Vec<f64> = (0..n)
        .map(|_| {
            if uneven && rng.next() < 0.4 {
                rng.range(0.02, 0.1)
            } else {
                rng.range(0.4, 2.0)
            }
        })
        .collect();
    let mut pos = [0.0; 3];
    let mut wps = vec![Waypoint::at(pos)];
    for &t in &d {
        let v = rng.vec3(4.0);
        for a in 0..3 {
            pos[a] += v[a] * t;
        }
        wps.push(Waypoint::at(pos));
    }
    let mut post: Vec<Posture> = vec![Plus; n];
    for j in 1..n {
        post[j] = if rng.next() < 0.35 {
            post[j - 1].flipped()
        } else {
            post[j - 1]
        };
    }
    let mut p = Problem::new("stress", wps, Timing::Durations(d.clone()));
    let knots = p.knot_times();
    for k in 1..n {
        if rng.next() < 0.35 {
            // A knife-edge window: horizontal narrow axis, a narrow cone either side.
            let ang = rng.range(0.0, std::f64::consts::TAU);
            let room = d[k - 1].min(d[k]);
            p.windows.push(Window {
                waypoint: k,
                narrow_axis: [ang.cos(), ang.sin(), rng.range(-0.2, 0.2)],
                half_angle: rng.range(5.0, 30.0).to_radians(),
                before: room * rng.range(0.05, 0.4),
                after: room * rng.range(0.05, 0.4),
                samples: 1 + (rng.next() * 4.0) as usize,
            });
            if rng.next() < 0.5 {
                // flip at the window (free fall at the passage)
                post[k] = post[k - 1].flipped();
                let pk = post[k];
                for q in post.iter_mut().skip(k + 1) {
                    *q = if rng.next() < 0.7 { pk } else { pk.flipped() };
                }
            }
            let norm = (p.windows.last().unwrap().narrow_axis.iter())
                .map(|x| x * x)
                .sum::<f64>()
                .sqrt();
            for x in p.windows.last_mut().unwrap().narrow_axis.iter_mut() {
                *x /= norm;
            }
        }
    }
    if rng.next() < 0.3 {
        let (t0, t1) = (rng.range(0.0, knots[n]), rng.range(0.0, knots[n]));
        let up = if post[locate(&knots, t0).0] == Plus {
            1.0
        } else {
            -1.0
        };
        p.attitude.push(AttitudeConstraint {
            axis: unit([rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), up]),
            half_angle: rng.range(20.0, 90.0).to_radians(),
            when: AttitudeWhen::Interval {
                t0: t0.min(t1),
                t1: t0.max(t1),
                samples: 2 + (rng.next() * 4.0) as usize,
            },
        });
    }
    if rng.next() < 0.3 {
        let j = (rng.next() * n as f64) as usize;
        let (a, b) = (p.waypoints[j].position, p.waypoints[j + 1].position);
        let m = rng.range(0.05, 0.5);
        p.corridors.push(Corridor {
            segments: vec![j],
            min: std::array::from_fn(|i| a[i].min(b[i]) - m),
            max: std::array::from_fn(|i| a[i].max(b[i]) + m),
            samples: 3 + (rng.next() * 5.0) as usize,
        });
    }
    let mut post: Vec<Option<Posture>> = post.into_iter().map(Some).collect();
    if rng.next() < 0.15 {
        let j = (rng.next() * n as f64) as usize;
        post[j] = None;
    }
    (p, post)
}

/// A harder stress program (the second stress set): [`stress_program`]'s kinds, then
/// tightened: every window cone at 5 degrees with the postures switching there (free fall at
/// the passage, cones at their apex), attitude intervals at 5 to 20 degrees, corridors 1 to
/// 5 cm wider than the segment's chord, and (one program in four) a steep time scale
/// (durations divided by up to 30: optimal costs up to about 1e14).
pub(super) fn hard_program(rng: &mut Rng) -> (Problem, Vec<Option<Posture>>) {
    let (mut p, mut post) = stress_program(rng);
    let n = p.segment_count();
    for w in &mut p.windows {
        w.half_angle = rng.range(5.0, 8.0).to_radians();
        if rng.next() < 0.6 && w.waypoint < n {
            let k = w.waypoint;
            if let (Some(a), Some(b)) = (post[k - 1], post[k])
                && a == b
            {
                post[k] = Some(b.flipped());
            }
        }
    }
    for a in &mut p.attitude {
        a.half_angle = rng.range(5.0, 20.0).to_radians();
    }
    for c in &mut p.corridors {
        let j = c.segments[0];
        let (a, b) = (p.waypoints[j].position, p.waypoints[j + 1].position);
        let m = rng.range(0.01, 0.05);
        c.min = std::array::from_fn(|i| a[i].min(b[i]) - m);
        c.max = std::array::from_fn(|i| a[i].max(b[i]) + m);
    }
    if rng.next() < 0.25 {
        let f = rng.range(3.0, 30.0);
        let Timing::Durations(d) = &p.timing else {
            unreachable!()
        };
        let d: Vec<f64> = d.iter().map(|t| t / f).collect();
        for w in &mut p.windows {
            w.before /= f;
            w.after /= f;
        }
        for a in &mut p.attitude {
            if let AttitudeWhen::Interval { t0, t1, .. } = &mut a.when {
                *t0 /= f;
                *t1 /= f;
            }
        }
        p.timing = Timing::Durations(d);
    }
    (p, post)
}

/// Outcome counts of `TranslationProgram::solve` on the stress programs of `seed`; every
/// solved answer is checked against every constraint.
fn stress_counts(seed: u64, count: usize) -> (usize, usize, Vec<String>) {
    stress_counts_of(stress_program, seed, count)
}

/// [`stress_counts`] for the programs of `make`.
fn stress_counts_of(
    make: fn(&mut Rng) -> (Problem, Vec<Option<Posture>>),
    seed: u64,
    count: usize,
) -> (usize, usize, Vec<String>) {
    let mut rng = Rng(seed);
    let (mut solved_n, mut infeasible) = (0, 0);
    let mut errors = Vec::new();
    let (mut steepest, mut costliest) = (0.0f64, 0.0f64);
    let only: Option<Vec<usize>> = std::env::var("STRESS_CASES")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect());
    for case in 0..count {
        let (p, post) = make(&mut rng);
        if only.as_ref().is_some_and(|o| !o.contains(&case)) {
            continue;
        }
        let prog = TranslationProgram::new(&p).unwrap();
        match prog.solve(&post) {
            Ok(Outcome::Solved(t)) => {
                let check = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    check_all(&p, &post, &t)
                }));
                if let Ok(Outcome::Solved(r)) = prog.solve_with(&post, Solver::FastPath) {
                    steepest = steepest.max(t.cost / r.cost.max(1e-300));
                }
                costliest = costliest.max(t.cost);
                match check {
                    Ok(()) => solved_n += 1,
                    Err(_) => errors.push(format!(
                        "case {case}: a constraint is not met ({:?})",
                        t.solver
                    )),
                }
            }
            Ok(Outcome::Infeasible) => infeasible += 1,
            Err(e) => {
                let d = p.durations();
                let ratio = d.iter().cloned().fold(0.0, f64::max)
                    / d.iter().cloned().fold(f64::INFINITY, f64::min);
                errors.push(format!(
                    "case {case} (duration ratio {ratio:.0}, {} windows): {e}",
                    p.windows.len()
                ))
            }
        }
    }
    println!("largest cost {costliest:.3e}, largest ratio to the relaxation {steepest:.3e}");
    (solved_n, infeasible, errors)
}

/// Random programs with cones, windows, corridors and posture switches. Every answer meets
/// every constraint (checked here), every "infeasible" carries a verified Farkas
/// certificate (checked inside the solver), and a failure is a clear `PlanError::Solver`,
/// never a panic or an unverified answer. Goal: no failure at all; the known remaining ones
/// (see `docs/solver.md`) are programs with knife-edge windows where Clarabel stalls in
/// every attempt or certifies infeasibility only to a small radius; the bound below guards
/// against regressions.
#[test]
fn stress_random_programs_have_no_solver_failures() {
    let (solved_n, infeasible, errors) = stress_counts(0xfeed_beef_1234, 100);
    println!(
        "solved {solved_n}, infeasible {infeasible}, errors {}",
        errors.len()
    );
    // No failure (case 73, an infeasibility with a weak cost bound before rescue P's ray
    // dual, is proved infeasible now; see docs/solver.md).
    assert!(errors.is_empty(), "{} failures: {errors:#?}", errors.len());
    assert!(solved_n >= 50, "{solved_n} solved, {infeasible} infeasible");
}

/// Larger stress run (not part of the default suite): `cargo test --test translation --
/// --ignored stress_counts_500 --nocapture` prints the counts.
#[test]
#[ignore]
fn stress_counts_500() {
    let (solved_n, infeasible, errors) = stress_counts(0xabad_1dea, 500);
    println!(
        "solved {solved_n}, infeasible {infeasible}, errors {}",
        errors.len()
    );
    for e in &errors {
        println!("{e}");
    }
}

/// No fixed-sequence program of the two stress sets of 500 that another solver shows
/// feasible is called infeasible (issue 11): for every "infeasible" of the default solve,
/// the banded method, the active-set method and Clarabel's reduced formulation (independent
/// programs) are forced, and an answer of any of them that meets every constraint (the
/// tests' own check) is a contradiction. Ignored (about a minute in release):
/// `cargo test --release --lib -- --ignored stress_infeasible_verdicts_500 --nocapture`.
#[test]
#[ignore]
fn stress_infeasible_verdicts_500() {
    let sets: [(fn(&mut Rng) -> (Problem, Vec<Option<Posture>>), u64, &str); 2] = [
        (stress_program, 0xabad_1dea, "first"),
        (hard_program, 0x00dd_ba11, "hard"),
    ];
    let mut contradictions = Vec::new();
    for (make, seed, name) in sets {
        let mut rng = Rng(seed);
        let (mut infeasible, mut answered) = (0, 0);
        for case in 0..500 {
            let (p, post) = make(&mut rng);
            let prog = TranslationProgram::new(&p).unwrap();
            if !matches!(prog.solve(&post), Ok(Outcome::Infeasible)) {
                continue;
            }
            infeasible += 1;
            let others = [
                ("banded", prog.solve_with(&post, Solver::BandedIpm)),
                ("active set", prog.solve_with(&post, Solver::ActiveSet)),
                (
                    "reduced",
                    prog.solve_clarabel_as(&post, Formulation::Reduced),
                ),
            ];
            for (solver, other) in others {
                if let Ok(Outcome::Solved(t)) = other {
                    answered += 1;
                    if check_ok(&p, &post, &t) {
                        contradictions.push(format!("{name} {case}: {solver} {:e}", t.cost));
                    }
                }
            }
        }
        println!("{name}: {infeasible} infeasible, {answered} answers of other solvers");
    }
    assert!(contradictions.is_empty(), "{contradictions:#?}");
}

/// The first 100 programs of the second stress set (5-degree cones at free-fall passages,
/// centimetre corridors, steep time scales), as `stress_random_programs_have_no_solver_failures`.
#[test]
fn stress_hard_programs_have_few_solver_failures() {
    let (solved_n, infeasible, errors) = stress_counts_of(hard_program, 0x00dd_ba11, 100);
    println!(
        "solved {solved_n}, infeasible {infeasible}, errors {}",
        errors.len()
    );
    assert!(errors.is_empty(), "{} failures: {errors:#?}", errors.len());
    assert!(solved_n >= 50, "{solved_n} solved, {infeasible} infeasible");
}

/// The second stress set (ignored: about 17 s in release): `cargo test --release --test
/// integration -- --ignored stress_hard_500 --nocapture` prints the counts.
#[test]
#[ignore]
fn stress_hard_500() {
    let (solved_n, infeasible, errors) = stress_counts_of(hard_program, 0x00dd_ba11, 500);
    println!(
        "solved {solved_n}, infeasible {infeasible}, errors {}",
        errors.len()
    );
    for e in &errors {
        println!("{e}");
    }
}

/// Two knife-edge windows (exp3-window's, plus a second at waypoint 4) with the postures
/// switching at both: free fall at each passage, the cones on either side near their apex.
/// It must solve, meet every constraint, and cost at least as much as each relaxation
/// (either window alone, the equalities alone) — and no more than needed: within the
/// verification tolerance of Clarabel's answer on the same program.
#[test]
fn two_knife_edge_windows_solve() {
    let wps = vec![
        Waypoint::at([0.0, 0.0, 0.0]),
        Waypoint::at([1.0, 5.5, -0.5]),
        Waypoint::at([0.0, 8.0, 0.0]),
        Waypoint::at([-4.0, 10.5, -2.0]),
        Waypoint::at([-4.0, 13.0, -2.0]),
        Waypoint::at([-3.0, 16.0, -1.0]),
    ];
    let window = |k: usize| Window {
        waypoint: k,
        narrow_axis: [1.0, 0.0, 0.0],
        half_angle: 10f64.to_radians(),
        before: 0.05,
        after: 0.05,
        samples: 5,
    };
    let base = Problem::new(
        "two-windows",
        wps,
        Timing::Durations(vec![1.43, 0.66, 1.19, 0.63, 0.79]),
    );
    let post = [Plus, Plus, Minus, Minus, Plus];
    let mut both = base.clone();
    both.windows = vec![window(2), window(4)];
    let prog = TranslationProgram::new(&both).unwrap();
    let t = solved(prog.solve_fixed(&post).unwrap());
    check_all(&both, &some(&post), &t);
    let forced = solved(prog.solve_with(&some(&post), Solver::Clarabel).unwrap());
    assert!(
        rel(t.cost, forced.cost) < 1e-6,
        "{} vs {}",
        t.cost,
        forced.cost
    );
    for k in [2, 4] {
        let mut one = base.clone();
        one.windows = vec![window(k)];
        let c = solved(
            TranslationProgram::new(&one)
                .unwrap()
                .solve_fixed(&post)
                .unwrap(),
        )
        .cost;
        assert!(
            c <= t.cost * (1.0 + 1e-6),
            "window {k} alone: {c} > {}",
            t.cost
        );
    }
    let eq = solved(prog.solve_with(&some(&post), Solver::FastPath).unwrap());
    assert!(eq.cost < t.cost);
}

/// The reduced formulation (null space of the single-axis equalities) and the monomial one
/// are two independent Clarabel programs: on random programs with cones, corridors and
/// windows, where both verify, their optima agree; every reduced answer meets every
/// constraint; and the reduced one answers most of the programs the monomial one solves.
#[test]
fn reduced_formulation_matches_monomial() {
    let mut rng = Rng(0x005e_ed0f_c0de);
    let (mut both, mut mono_only, mut compared_cones) = (0, 0, 0);
    for case in 0..90 {
        let (p, post) = stress_program(&mut rng);
        let prog = TranslationProgram::new(&p).unwrap();
        let mono = prog.solve_clarabel_as(&post, Formulation::Monomial);
        let red = prog.solve_clarabel_as(&post, Formulation::Reduced);
        if let Ok(Outcome::Solved(r)) = &red {
            assert_eq!(r.solver, Solver::Clarabel);
            check_all(&p, &post, r);
        }
        match (mono, red) {
            (Ok(Outcome::Solved(m)), Ok(Outcome::Solved(r))) => {
                assert!(
                    rel(m.cost, r.cost) < 1e-7,
                    "case {case}: monomial {} vs reduced {}",
                    m.cost,
                    r.cost
                );
                both += 1;
                if !p.attitude.is_empty() {
                    compared_cones += 1;
                }
            }
            (Ok(Outcome::Solved(_)), _) => mono_only += 1,
            _ => {}
        }
    }
    assert!(
        both >= 40 && compared_cones >= 10,
        "{both} compared, {compared_cones} with cones"
    );
    assert!(
        mono_only * 10 <= both,
        "{mono_only} solved by the monomial formulation only"
    );
}

/// The banded interior-point method against Clarabel (two independent solvers, two
/// formulations: knot form with eliminated equalities vs monomial coefficients with every
/// equality as a row) on random programs with cones, corridors and knife-edge windows:
/// every answer of the new solver meets every constraint, its cost agrees with Clarabel's to
/// 1e-7 (relative) wherever both answer, it never answers a program Clarabel proves
/// infeasible, and it answers most of the programs that reach it.
#[test]
fn banded_ipm_matches_clarabel_on_random_programs() {
    let mut rng = Rng(0x1bad_5eed_2026);
    let (mut compared, mut reached, mut declined) = (0, 0, 0);
    for case in 0..150 {
        let (p, post) = stress_program(&mut rng);
        let prog = TranslationProgram::new(&p).unwrap();
        let fast = prog.solve_with(&post, Solver::FastPath);
        let clar = prog.solve_with(&post, Solver::Clarabel);
        let ipm = prog.solve_with(&post, Solver::BandedIpm);
        let needs_conic = matches!(&clar, Ok(Outcome::Solved(c)) if c.solver == Solver::Clarabel)
            && !matches!(&fast, Ok(Outcome::Solved(f)) if check_ok(&p, &post, f));
        if needs_conic {
            reached += 1;
        }
        match (&ipm, &clar) {
            (Ok(Outcome::Solved(a)), Ok(Outcome::Solved(b))) if a.solver == Solver::BandedIpm => {
                check_all(&p, &post, a);
                assert!(
                    rel(a.cost, b.cost) < 1e-7,
                    "case {case}: banded {} vs Clarabel {}",
                    a.cost,
                    b.cost
                );
                compared += 1;
            }
            (Ok(Outcome::Solved(a)), Ok(Outcome::Infeasible)) if a.solver == Solver::BandedIpm => {
                panic!("case {case}: banded answer on a program Clarabel finds infeasible")
            }
            (Err(_), _) if needs_conic => declined += 1,
            _ => {}
        }
    }
    println!("compared {compared}, reached {reached}, declined {declined}");
    assert!(compared >= 20, "only {compared} compared");
    assert!(declined * 5 <= reached, "declined {declined} of {reached}");
}

/// Whether `check_all` passes (without panicking the test).
pub(super) fn check_ok(p: &Problem, post: &[Option<Posture>], t: &Translation) -> bool {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check_all(p, post, t))).is_ok()
}

/// The setting is observed: off, the active-cone program goes to Clarabel; on (the
/// default), to the banded solver, at the same cost.
#[test]
fn banded_ipm_setting_is_observed() {
    let mut p = rich_problem();
    p.corridors.clear();
    let post = vec![Some(Plus), Some(Plus), Some(Minus), Some(Minus)];
    let mut prog = TranslationProgram::new(&p).unwrap();
    assert!(prog.banded_ipm());
    let on = solved(prog.solve(&post).unwrap());
    prog.set_banded_ipm(false);
    let off = solved(prog.solve(&post).unwrap());
    assert_eq!(on.solver, Solver::BandedIpm);
    assert_eq!(off.solver, Solver::Clarabel);
    check_all(&p, &post, &on);
    assert!(rel(on.cost, off.cost) < 1e-7, "{} vs {}", on.cost, off.cost);
}

/// Debugging aid (ignored): `STRESS_CASES=counts:188,hard:400 cargo test --release --test
/// integration -- --ignored stress_case_debug --nocapture` prints, for each case, the
/// outcome with and without the banded method and the first unmet constraint.
#[test]
#[ignore]
fn stress_case_debug() {
    let spec = std::env::var("STRESS_CASES").unwrap_or_default();
    for item in spec.split(',').filter(|s| !s.is_empty()) {
        let (set, case) = item.split_once(':').unwrap();
        let (make, seed): (fn(&mut Rng) -> (Problem, Vec<Option<Posture>>), u64) = match set {
            "hard" => (hard_program, 0x00dd_ba11),
            _ => (stress_program, 0xabad_1dea),
        };
        let case: usize = case.parse().unwrap();
        let mut rng = Rng(seed);
        let mut prob = None;
        for _ in 0..=case {
            prob = Some(make(&mut rng));
        }
        let (p, post) = prob.unwrap();
        for banded in [true, false] {
            let mut prog = TranslationProgram::new(&p).unwrap();
            prog.set_banded_ipm(banded);
            match prog.solve(&post) {
                Ok(Outcome::Solved(t)) => {
                    let check = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        check_all(&p, &post, &t)
                    }));
                    let msg = match check {
                        Ok(()) => "all met".to_string(),
                        Err(e) => e
                            .downcast_ref::<String>()
                            .cloned()
                            .unwrap_or_else(|| "panic".into()),
                    };
                    println!(
                        "{item} banded {banded}: {:?} cost {:e}: {msg}",
                        t.solver, t.cost
                    );
                }
                other => println!("{item} banded {banded}: {other:?}"),
            }
        }
    }
}

/// Case 132 of the first stress set: every Clarabel attempt claims infeasibility (with
/// certificates too weak to verify), the whitened attempts too; rescue P (the barrier
/// method) finds it feasible at 4.7e10 times its relaxation and its answer verifies. Before
/// rescue P this was a `PlanError::Solver`; it must solve and meet every constraint.
#[test]
fn barrier_rescue_solves_a_program_clarabel_calls_infeasible() {
    let mut rng = Rng(0xabad_1dea);
    let mut prob = None;
    for _ in 0..=132 {
        prob = Some(stress_program(&mut rng));
    }
    let (p, post) = prob.unwrap();
    let prog = TranslationProgram::new(&p).unwrap();
    let t = solved(prog.solve(&post).unwrap());
    check_all(&p, &post, &t);
    let relax = solved(prog.solve_with(&post, Solver::FastPath).unwrap());
    assert!(t.cost > 1e9 * relax.cost, "{} vs {}", t.cost, relax.cost);
}

/// The banded method's knot-form cache (shared by every node program of a
/// `TranslationProgram`) changes no answer, bit for bit: on random stress and hard programs,
/// every relaxation along the sequence (the prefixes fixed, the rest unfixed; then the full
/// sequence, then the other posture on each segment) solved through one program with the
/// cache and through one without, in the same order.
#[test]
fn knot_form_cache_changes_no_answer() {
    let mut compared = 0;
    for (make, seed, count) in [
        (
            stress_program as fn(&mut Rng) -> (Problem, Vec<Option<Posture>>),
            0x5eed_cace,
            24,
        ),
        (hard_program, 0x00dd_ba11, 6),
    ] {
        let mut rng = Rng(seed);
        for _ in 0..count {
            let (p, post) = make(&mut rng);
            let Ok(cached) = TranslationProgram::new(&p) else {
                continue;
            };
            let mut plain = cached.clone();
            plain.drop_knot_form_cache();
            let n = post.len();
            let mut nodes: Vec<Vec<Option<Posture>>> = (0..=n)
                .map(|f| (0..n).map(|j| if j < f { post[j] } else { None }).collect())
                .collect();
            for j in 0..n {
                let mut flip = post.clone();
                flip[j] = flip[j].map(|q| if q == Plus { Minus } else { Plus });
                nodes.push(flip);
            }
            for a in &nodes {
                let (x, y) = (cached.solve(a), plain.solve(a));
                match (&x, &y) {
                    (Ok(x), Ok(y)) => {
                        assert_eq!(x, y, "{a:?}");
                        compared += usize::from(
                            matches!(x, Outcome::Solved(t) if t.solver == Solver::BandedIpm),
                        );
                    }
                    (Err(_), Err(_)) => {}
                    _ => panic!("{a:?}: {x:?} vs {y:?}"),
                }
            }
        }
    }
    assert!(compared >= 10, "{compared} banded answers compared");
}

/// Case `case` of the stress programs of `make` with `seed`.
fn stress_case(
    make: fn(&mut Rng) -> (Problem, Vec<Option<Posture>>),
    seed: u64,
    case: usize,
) -> (Problem, Vec<Option<Posture>>) {
    let mut rng = Rng(seed);
    let mut prob = None;
    for _ in 0..=case {
        prob = Some(make(&mut rng));
    }
    prob.unwrap()
}

/// Case 495 of the first stress set and 477 of the second: rescue P finds them feasible at
/// 6.5e6 and 6e12 times their relaxation, but its dual points proved bounds 1.3e-6 and
/// 1.6e-5 (relative) below the cost, and 477 failed a cone after the polish by 2.4e-6 of
/// `g + |w|` (3e-16 of the size of the acceleration's terms: rounding). With the ray dual
/// (the Lagrangian maximised over rays of the dual cone: within 1.7e-10 and 1e-7 of the
/// cost) and the cone's rounding allowance they verify; before, both were
/// `PlanError::Solver`. Each must meet every constraint (the tests'
/// own check) and cost far more than its relaxation.
#[test]
fn barrier_ray_dual_verifies_steep_optima() {
    let cases: [(
        fn(&mut Rng) -> (Problem, Vec<Option<Posture>>),
        u64,
        usize,
        f64,
    ); 2] = [
        (stress_program, 0xabad_1dea, 495, 1e6),
        (hard_program, 0x00dd_ba11, 477, 1e12),
    ];
    for (make, seed, case, ratio) in cases {
        let (p, post) = stress_case(make, seed, case);
        let prog = TranslationProgram::new(&p).unwrap();
        let t = solved(prog.solve(&post).unwrap());
        check_all(&p, &post, &t);
        let relax = solved(prog.solve_with(&post, Solver::FastPath).unwrap());
        assert!(
            t.cost > ratio * relax.cost,
            "case {case}: {} vs {}",
            t.cost,
            relax.cost
        );
    }
}

/// The window velocity plane is an equality, checked by the solver (`conic::satisfies`,
/// hence every attempt) and the tests by one rule, `WINDOW_TOL = 1e-8` relative to
/// `1 + |v|_1` (before, the solver accepted 1e-6 and the tests asked 1e-8). A trajectory
/// crossing the plane at speed `delta` along the axis, everything else exact: accepted at
/// `delta = 1e-9`, rejected at 1e-7 (which the old 1e-6 accepted) even at the solver's
/// generic 1e-6 tolerance, by both `satisfies` and `window_plane_holds`.
#[test]
fn window_plane_rule_is_the_tests_rule() {
    use crate::translation::conic::{ConicProgram, satisfies};
    let (t0, t1) = (0.7, 1.3);
    for (delta, holds) in [(1e-9, true), (1e-7, false), (-1e-7, false)] {
        let line = |x0: f64| {
            [
                [x0, delta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                [0.0; 8],
                [0.0; 8],
            ]
        };
        let coeffs = vec![line(0.0), line(delta * t0)];
        let p = ConicProgram {
            durations: vec![t0, t1],
            gravity: 9.81,
            knots: vec![
                [Some([0.0; 3]), None, None, None],
                [Some([delta * t0, 0.0, 0.0]), None, None, None],
                [Some([delta * (t0 + t1), 0.0, 0.0]), None, None, None],
            ],
            velocity_planes: vec![(1, [1.0, 0.0, 0.0])],
            boxes: vec![],
            cones: vec![],
            cost_hint: 0.0,
        };
        assert_eq!(satisfies(&p, &coeffs, 1e-6), holds, "delta {delta}");
        let v = [delta, 0.0, 0.0];
        assert_eq!(window_plane_holds(delta, v, delta.abs(), WINDOW_TOL), holds);
        let mut free = p.clone();
        free.velocity_planes.clear();
        assert!(
            satisfies(&free, &coeffs, 1e-6),
            "delta {delta} without the plane"
        );
    }
}

/// Case 199 of the first stress set (cost 2.7e23 SI, 4.7e11 times its relaxation): every
/// Clarabel attempt claims infeasibility; rescue P finds a strictly feasible optimum and
/// proves its cost to 8.6e-7, but its point `x0 + B w` (`|x|` 1.2e10 in Clarabel's
/// variables) was off the equalities by the rounding of the SVD's basis (`A_eq B` 1.8e-15 of
/// its scale), the polish moved it by 9e-3 and it then missed a cone by 6.3e-5 of `g + |w|`:
/// `PlanError::Solver`. On the form projected onto the exact equalities in double-double
/// (`Whitened::exact`: 1.4e-16) the polish moves it by 2e-5 and it verifies. It must meet
/// every constraint (the tests' own check), cost far more than its relaxation, and no
/// other solver may call it infeasible: the banded method and Clarabel's reduced formulation
/// (independent programs) either decline it or agree on the cost to the verification's 1e-6.
#[test]
fn barrier_on_exact_null_space_solves_steep_optimum() {
    let (p, post) = stress_case(stress_program, 0xabad_1dea, 199);
    let prog = TranslationProgram::new(&p).unwrap();
    let t = solved(prog.solve(&post).unwrap());
    check_all(&p, &post, &t);
    assert_eq!(t.solver, Solver::Clarabel);
    let relax = solved(prog.solve_with(&post, Solver::FastPath).unwrap());
    assert!(t.cost > 1e11 * relax.cost, "{} vs {}", t.cost, relax.cost);
    let mut answered = 0;
    let others = [
        ("banded", prog.solve_with(&post, Solver::BandedIpm)),
        (
            "reduced",
            prog.solve_clarabel_as(&post, Formulation::Reduced),
        ),
    ];
    for (name, other) in others {
        match other {
            Ok(Outcome::Infeasible) => panic!("{name} calls a feasible program infeasible"),
            Ok(Outcome::Solved(o)) => {
                check_all(&p, &post, &o);
                assert!(
                    rel(o.cost, t.cost) < 1e-6,
                    "{name}: {} vs {}",
                    o.cost,
                    t.cost
                );
                answered += 1;
            }
            Err(_) => {}
        }
    }
    println!("{answered} other solvers answered");
}

/// Case 115 of the first stress set and case 73 of the first CI subset: every Clarabel
/// attempt claims infeasibility, but no certificate proved a cost bound above the 1e13
/// times the relaxation that "infeasible" needs (3.6e3 and 1.0 times), so both were
/// `PlanError::Solver`. Rescue P's phase 1 ends with a positive violation inside its ball;
/// the ray dual at its point proves bounds of about 2e25 and 8e14 times the relaxation
/// (computed with the worst case of its rounding). Both must be infeasible, and the banded
/// method (an independent solver) must find no verified answer either.
#[test]
fn barrier_ray_dual_certifies_weak_infeasibility() {
    for (seed, case) in [(0xabad_1dea, 115), (0xfeed_beef_1234, 73)] {
        let (p, post) = stress_case(stress_program, seed, case);
        let prog = TranslationProgram::new(&p).unwrap();
        assert!(
            matches!(prog.solve(&post), Ok(Outcome::Infeasible)),
            "case {case}"
        );
        assert!(
            !matches!(
                prog.solve_with(&post, Solver::BandedIpm),
                Ok(Outcome::Solved(_))
            ),
            "case {case}: the banded method answers"
        );
    }
}
