//! Translational solve: fast path vs Clarabel, equality-only and with one attitude cone,
//! for 4, 8, 16 and 32 segments.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use flipsnap::Posture::{Minus, Plus};
use flipsnap::model::problem::{AttitudeConstraint, AttitudeWhen, Timing, Waypoint};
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

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500)).sample_size(30);
    targets = bench
}
criterion_main!(benches);
