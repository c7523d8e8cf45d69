//! Branch-and-bound vs exhaustive enumeration on problems of 4 to 16 segments with attitude
//! constraints: time (criterion) and QP solves (printed once per problem); threads 1 vs 2.
//!
//! `cargo bench --bench search`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use flipsnap::problem::{
    AttitudeConstraint, AttitudeWhen, Problem, SearchMethod, SequenceRules, Timing, Waypoint,
};
use flipsnap::search::{SearchOptions, search};
use flipsnap::translation::TranslationProgram;
use std::hint::black_box;

/// A zig-zag in the y-z plane with an inverted-attitude cone (b3 within 60 degrees of -e3)
/// at every third interior waypoint and a sideways cone at some others.
fn problem(n: usize) -> Problem {
    let waypoints: Vec<Waypoint> = (0..=n)
        .map(|j| Waypoint::at([0.0, 0.8 * j as f64, if j % 2 == 1 { 0.4 } else { 0.0 }]))
        .collect();
    let mut p = Problem::new(
        &format!("bench-{n}"),
        waypoints,
        Timing::Durations(vec![0.9; n]),
    );
    for i in 1..n {
        if i % 3 == 2 {
            p.attitude.push(AttitudeConstraint {
                axis: [0.0, 0.0, -1.0],
                half_angle: 60f64.to_radians(),
                when: AttitudeWhen::Waypoint(i),
            });
        } else if i % 5 == 1 {
            p.attitude.push(AttitudeConstraint {
                axis: [0.0, 1.0, 0.0],
                half_angle: 80f64.to_radians(),
                when: AttitudeWhen::Waypoint(i),
            });
        }
    }
    p.validate("<bench>").expect("valid bench problem");
    p
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("search");
    group.sample_size(10);
    let rules = SequenceRules::default();
    for n in [4usize, 8, 12, 16] {
        let p = problem(n);
        let program = TranslationProgram::new(&p).expect("program");
        let bnb = SearchOptions {
            threads: 1,
            ..SearchOptions::default()
        };
        let exh = SearchOptions {
            method: SearchMethod::Exhaustive,
            threads: 1,
            ..SearchOptions::default()
        };
        let a = search(&p, &program, &rules, &bnb).expect("bnb");
        let ex_counts = if n <= 12 {
            let b = search(&p, &program, &rules, &exh).expect("exhaustive");
            assert_eq!(a.status, b.status);
            Some(b.stats.qp_solves)
        } else {
            None
        };
        eprintln!(
            "n={n}: status {:?}, branch-and-bound qp_solves {} nodes {}; exhaustive qp_solves {:?} (sequences {})",
            a.status, a.stats.qp_solves, a.stats.nodes, ex_counts, a.stats.sequences
        );
        group.bench_with_input(
            BenchmarkId::new("branch-and-bound/threads1", n),
            &n,
            |bch, _| {
                bch.iter(|| black_box(search(&p, &program, &rules, &bnb).unwrap().stats.qp_solves))
            },
        );
        if n >= 12 {
            let two = SearchOptions {
                threads: 2,
                ..SearchOptions::default()
            };
            group.bench_with_input(
                BenchmarkId::new("branch-and-bound/threads2", n),
                &n,
                |bch, _| {
                    bch.iter(|| {
                        black_box(search(&p, &program, &rules, &two).unwrap().stats.qp_solves)
                    })
                },
            );
        }
        if n <= 12 {
            group.bench_with_input(BenchmarkId::new("exhaustive/threads1", n), &n, |bch, _| {
                bch.iter(|| black_box(search(&p, &program, &rules, &exh).unwrap().stats.qp_solves))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
