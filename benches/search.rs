//! Branch-and-bound vs exhaustive enumeration on problems of 4 to 24 segments with attitude
//! constraints: time (criterion, threads 1 and 2) and QP solves (a table printed once to
//! stderr before the measurements, for `docs/performance.md`).
//!
//! `cargo bench --bench search`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use flipsnap::model::{
    AttitudeConstraint, AttitudeWhen, Problem, SearchMethod, SequenceRules, Timing, Waypoint,
};
use flipsnap::search::{PlanOptions, SearchResult, search};
use flipsnap::translation::TranslationProgram;
use std::hint::black_box;

/// Segment counts benchmarked.
const SIZES: [usize; 5] = [4, 8, 12, 16, 24];
/// Exhaustive enumeration is timed up to this many segments (2^16 solves per run beyond).
const EXHAUSTIVE_MAX: usize = 12;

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

fn options(method: SearchMethod, threads: usize) -> PlanOptions {
    PlanOptions {
        search: Some(method),
        threads,
        ..PlanOptions::default()
    }
}

fn sequence(r: &SearchResult) -> String {
    r.best
        .as_ref()
        .map(|b| b.postures.iter().map(|p| p.symbol()).collect())
        .unwrap_or_else(|| "-".into())
}

/// The QP-solve table (counts do not depend on the machine or the thread count).
fn print_counts() {
    let rules = SequenceRules::default();
    eprintln!(
        "\n| segments | sequences | status | sequence | B&B qp_solves | B&B nodes | pruned | infeasible | failed | B&B + MILP incumbent qp_solves | exhaustive qp_solves (failed) | B&B = exhaustive |"
    );
    eprintln!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for n in SIZES {
        let p = problem(n);
        let program = TranslationProgram::new(&p).expect("program");
        let bnb = search(
            &p,
            &program,
            &rules,
            &options(SearchMethod::BranchAndBound, 1),
        )
        .expect("branch-and-bound");
        let two = search(
            &p,
            &program,
            &rules,
            &options(SearchMethod::BranchAndBound, 2),
        )
        .expect("branch-and-bound, 2 threads");
        assert_eq!(
            bnb.stats.qp_solves, two.stats.qp_solves,
            "thread-independent counts"
        );
        let milp = search(
            &p,
            &program,
            &rules,
            &PlanOptions {
                milp_incumbent: Some(true),
                ..options(SearchMethod::BranchAndBound, 1)
            },
        )
        .expect("branch-and-bound with the MILP incumbent");
        let (ex, same) = if n <= EXHAUSTIVE_MAX {
            let ex = search(&p, &program, &rules, &options(SearchMethod::Exhaustive, 0))
                .expect("exhaustive");
            let same = ex.status == bnb.status && sequence(&ex) == sequence(&bnb);
            (
                format!("{} ({})", ex.stats.qp_solves, ex.stats.failed),
                if same { "yes" } else { "NO" },
            )
        } else {
            // Exhaustive solves every allowed sequence once (tested).
            (format!("{} (= sequences)", bnb.stats.sequences), "not run")
        };
        eprintln!(
            "| {n} | {} | {:?} | {} | {} | {} | {} | {} | {} | {} | {ex} | {same} |",
            bnb.stats.sequences,
            bnb.status,
            sequence(&bnb),
            bnb.stats.qp_solves,
            bnb.stats.nodes,
            bnb.stats.pruned,
            bnb.stats.infeasible,
            bnb.stats.failed,
            milp.stats.qp_solves,
        );
    }
    eprintln!(
        "(B&B: the default, MILP incumbent off without limits, 1 and 2 threads give the same counts; \"+ MILP incumbent\" forces it on)\n"
    );
}

fn bench(c: &mut Criterion) {
    print_counts();
    let mut group = c.benchmark_group("search");
    group.sample_size(10);
    let rules = SequenceRules::default();
    for n in SIZES {
        let p = problem(n);
        let program = TranslationProgram::new(&p).expect("program");
        // Two threads up to 16 segments; the 24-segment search on one thread only.
        let threads: &[usize] = if n <= 16 { &[1, 2] } else { &[1] };
        for &threads in threads {
            let bnb = options(SearchMethod::BranchAndBound, threads);
            group.bench_with_input(
                BenchmarkId::new(format!("branch-and-bound/threads{threads}"), n),
                &n,
                |bch, _| {
                    bch.iter(|| {
                        black_box(search(&p, &program, &rules, &bnb).unwrap().stats.qp_solves)
                    })
                },
            );
            if n <= EXHAUSTIVE_MAX {
                let exh = options(SearchMethod::Exhaustive, threads);
                group.bench_with_input(
                    BenchmarkId::new(format!("exhaustive/threads{threads}"), n),
                    &n,
                    |bch, _| {
                        bch.iter(|| {
                            black_box(search(&p, &program, &rules, &exh).unwrap().stats.qp_solves)
                        })
                    },
                );
            }
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
