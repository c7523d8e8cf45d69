//! Translational solve: fast path vs Clarabel, equality-only and with one attitude cone,
//! for 4, 8, 16 and 32 segments; node programs with 1, 4 and 16 active cones by the banded
//! interior-point method vs Clarabel; and the posture search with the banded solver on and
//! off (one thread).
//!
//! The same node programs by the active-set method, the banded method and Clarabel side by
//! side (`-- active_set`).
//!
//! `cargo bench --bench translation` (`-- nodes` or `-- search` for one group).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use flipsnap::Posture::{Minus, Plus};
use flipsnap::model::{
    AttitudeConstraint, AttitudeWhen, SearchMethod, SequenceRules, Timing, Waypoint,
};
use flipsnap::search::{PlanOptions, search};
use flipsnap::translation::{Outcome, Solver, TranslationProgram};
use flipsnap::{Posture, Problem};
use std::hint::black_box;
use std::time::Duration;

/// A zig-zag climb with durations 0.6..1.4 s and a posture change every third segment.
fn problem(n: usize, cone: Option<f64>, jerk: bool) -> (Problem, Vec<Option<Posture>>) {
    let wps: Vec<Waypoint> = (0..=n)
        .map(|k| {
            let a = k as f64 * 0.9;
            Waypoint::at([2.0 * a.cos(), 2.0 * a.sin(), 1.0 + 0.2 * k as f64])
        })
        .collect();
    let durations: Vec<f64> = (0..n)
        .map(|j| 0.6 + 0.8 * ((j * 7 % 5) as f64 / 4.0))
        .collect();
    let mut p = Problem::new("bench", wps, Timing::Durations(durations));
    if jerk {
        // A jerk fixed at an interior waypoint: snap continuity rows (Schur complement).
        p.waypoints[n / 2].jerk = Some([0.5, -0.5, 0.0]);
    }
    if let Some(deg) = cone {
        // b3 within `deg` degrees of +e3 in the middle of segment 1 (a '+' segment).
        let t = p.knot_times();
        let mid = 0.5 * (t[1] + t[2]);
        p.attitude.push(AttitudeConstraint {
            axis: [0.0, 0.0, 1.0],
            half_angle: deg.to_radians(),
            when: AttitudeWhen::Interval {
                t0: mid - 0.1,
                t1: mid + 0.1,
                samples: 2,
            },
        });
    }
    let postures = (0..n)
        .map(|j| Some(if (j / 3) % 2 == 0 { Plus } else { Minus }))
        .collect();
    (p, postures)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("translation");
    for &n in &[4usize, 8, 16, 32] {
        for (kind, cone, jerk) in [
            ("eq", None, false),
            ("eq-jerk", None, true),
            ("cone85", Some(85.0), false),
            ("cone5", Some(5.0), false),
        ] {
            let (p, post) = problem(n, cone, jerk);
            let prog = TranslationProgram::new(&p).unwrap();
            // The automatic path (fast path; with the cone, fast path plus check and
            // Clarabel only if the cone is violated).
            let auto = match prog.solve(&post).unwrap() {
                Outcome::Solved(t) => t.solver,
                Outcome::Infeasible => panic!("bench problem infeasible"),
            };
            let label = format!("{kind}/auto-{auto:?}");
            g.bench_with_input(BenchmarkId::new(label, n), &n, |b, _| {
                b.iter(|| prog.solve(black_box(&post)).unwrap())
            });
            g.bench_with_input(
                BenchmarkId::new(format!("{kind}/clarabel"), n),
                &n,
                |b, _| b.iter(|| prog.solve_with(black_box(&post), Solver::Clarabel).unwrap()),
            );
        }
    }
    g.finish();
}

/// The zig-zag of [`problem`] with `count` cones: b3 within `deg` degrees of the thrust
/// side's vertical (`eta e3`) at instants spread over the segments' interiors.
fn cone_problem(n: usize, count: usize, deg: f64) -> (Problem, Vec<Option<Posture>>) {
    let (mut p, post) = problem(n, None, false);
    let t = p.knot_times();
    let per = count.div_ceil(n);
    for i in 0..count {
        let j = (i * n / count.max(1)) % n;
        let frac = 0.2 + 0.6 * ((i % per) as f64 + 0.5) / per as f64;
        let at = t[j] + frac * (t[j + 1] - t[j]);
        let eta = post[j].map_or(1.0, |q| q.eta());
        p.attitude.push(AttitudeConstraint {
            axis: [0.0, 0.0, eta],
            half_angle: deg.to_radians(),
            when: AttitudeWhen::Interval {
                t0: at,
                t1: at,
                samples: 1,
            },
        });
    }
    (p, post)
}

/// Node programs with 1, 4 and 16 active cones: `solve` (the banded interior-point method
/// behind the fast path's check) vs Clarabel on the same program.
fn nodes(c: &mut Criterion) {
    let mut g = c.benchmark_group("nodes");
    for &n in &[4usize, 8, 16, 32] {
        for cones in [1usize, 4, 16] {
            // The tightest of these angles that is feasible (30 degrees but where that is
            // infeasible: 16 cones on 4 segments), every cone program active.
            let (prog, post, auto, deg) = [30.0, 40.0, 50.0]
                .into_iter()
                .find_map(|deg| {
                    let (p, post) = cone_problem(n, cones, deg);
                    let prog = TranslationProgram::new(&p).unwrap();
                    match prog.solve(&post) {
                        Ok(Outcome::Solved(t)) => Some((prog, post, t.solver, deg)),
                        _ => None,
                    }
                })
                .expect("a feasible bench node");
            assert_ne!(auto, Solver::FastPath, "inactive cones");
            eprintln!("nodes: {n} segments, {cones} cones at {deg} degrees: {auto:?}");
            g.bench_with_input(
                BenchmarkId::new(format!("cones{cones}/auto-{auto:?}"), n),
                &n,
                |b, _| b.iter(|| prog.solve(black_box(&post)).unwrap()),
            );
            g.bench_with_input(
                BenchmarkId::new(format!("cones{cones}/clarabel"), n),
                &n,
                |b, _| b.iter(|| prog.solve_with(black_box(&post), Solver::Clarabel).unwrap()),
            );
        }
    }
    g.finish();
}

/// The node programs of [`nodes`] (the first of 30, 40, 50 degrees that Clarabel solves)
/// by the active-set method, the banded interior-point method and Clarabel, each forced,
/// side by side (`-- active_set`). A solver that declines a program is reported and not
/// timed.
fn active_set(c: &mut Criterion) {
    let mut g = c.benchmark_group("active_set");
    for &n in &[4usize, 8, 16, 32] {
        for cones in [1usize, 4, 16] {
            let Some((prog, post)) = [30.0, 40.0, 50.0].into_iter().find_map(|deg| {
                let (p, post) = cone_problem(n, cones, deg);
                let prog = TranslationProgram::new(&p).unwrap();
                let ok = matches!(
                    prog.solve_with(&post, Solver::Clarabel),
                    Ok(Outcome::Solved(_))
                );
                ok.then_some((prog, post))
            }) else {
                continue;
            };
            for (label, solver) in [
                ("active-set", Solver::ActiveSet),
                ("banded-ipm", Solver::BandedIpm),
                ("clarabel", Solver::Clarabel),
            ] {
                match prog.solve_with(&post, solver) {
                    Ok(Outcome::Solved(t)) if t.solver == solver => {
                        eprintln!(
                            "active_set: {n} segments, {cones} cones, {label}: cost {}",
                            t.cost
                        );
                    }
                    other => {
                        eprintln!("active_set: {n} segments, {cones} cones, {label}: {other:?}");
                        continue;
                    }
                }
                g.bench_with_input(
                    BenchmarkId::new(format!("cones{cones}/{label}"), n),
                    &n,
                    |b, _| b.iter(|| prog.solve_with(black_box(&post), solver)),
                );
            }
        }
    }
    g.finish();
}

/// The zig-zag of `benches/search.rs` (inverted-attitude cones at every third interior
/// waypoint, sideways cones at some others).
fn search_problem(n: usize) -> Problem {
    let waypoints: Vec<Waypoint> = (0..=n)
        .map(|j| Waypoint::at([0.0, 0.8 * j as f64, if j % 2 == 1 { 0.4 } else { 0.0 }]))
        .collect();
    let mut p = Problem::new("zigzag", waypoints, Timing::Durations(vec![0.9; n]));
    for i in 1..n {
        let (axis, deg) = match (i % 3, i % 5) {
            (2, _) => ([0.0, 0.0, -1.0], 60.0),
            (_, 1) => ([0.0, 1.0, 0.0], 80.0),
            _ => continue,
        };
        p.attitude.push(AttitudeConstraint {
            axis,
            half_angle: f64::to_radians(deg),
            when: AttitudeWhen::Waypoint(i),
        });
    }
    p
}

/// Certified branch-and-bound search (one thread) with the banded solver on and off.
fn searches(c: &mut Criterion) {
    let mut g = c.benchmark_group("search");
    g.sample_size(10);
    let rules = SequenceRules::default();
    let options = PlanOptions {
        search: Some(SearchMethod::BranchAndBound),
        threads: 1,
        ..PlanOptions::default()
    };
    for n in [12usize, 16, 24] {
        let p = search_problem(n);
        for on in [true, false] {
            let mut prog = TranslationProgram::new(&p).unwrap();
            prog.set_banded_ipm(on);
            let r = search(&p, &prog, &rules, &options).unwrap();
            eprintln!(
                "search {n} banded {on}: {} QP solves, {:?}, cost {:?}",
                r.stats.qp_solves,
                r.status,
                r.best.as_ref().map(|b| b.translation.cost)
            );
            let label = if on { "banded-ipm" } else { "clarabel" };
            g.bench_with_input(BenchmarkId::new(label, n), &n, |b, _| {
                b.iter(|| black_box(search(&p, &prog, &rules, &options).unwrap().stats.qp_solves))
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500)).sample_size(30);
    targets = bench, nodes, active_set, searches
}
criterion_main!(benches);
