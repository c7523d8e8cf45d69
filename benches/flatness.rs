//! Flatness chain benchmark: charts + yaw (HybridTrajectory::build) and 500 Hz full states
//! with rotor speeds, for a 5-waypoint problem (~6 s), plus the 1 kHz flyability checks.
//! The translation is solved once, outside the timed loops.
//!
//! Run: `cargo bench --bench flatness`.

use criterion::{Criterion, criterion_group, criterion_main};
use flipsnap::flatness::HybridTrajectory;
use flipsnap::model::mode::Posture::{Minus as M, Plus as P};
use flipsnap::numerics::poly::sample_times;
use flipsnap::model::problem::{Modes, Problem, Timing, Waypoint};
use flipsnap::translation::{Outcome, Translation, TranslationProgram};
use std::hint::black_box;

/// The paper's experiment 1 layout (y-z plane, 10 m along y, v = 2 m/s), postures ++--:
/// one free-fall switch and one chart switch.
fn problem() -> Problem {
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

fn translation(p: &Problem) -> Translation {
    let prog = TranslationProgram::new(p).expect("program");
    match prog.solve_fixed(&[P, P, M, M]).expect("solve") {
        Outcome::Solved(t) => t,
        Outcome::Infeasible => panic!("infeasible"),
    }
}

fn bench(c: &mut Criterion) {
    let p = problem();
    let tr = translation(&p);
    let traj = HybridTrajectory::build(&p, &tr).expect("flatness chain");
    let times = sample_times(traj.end_time(), 500.0);
    let mut g = c.benchmark_group("flatness");
    g.bench_function("charts+yaw", |b| {
        b.iter(|| HybridTrajectory::build(black_box(&p), black_box(&tr)).unwrap())
    });
    g.bench_function("states_500hz", |b| {
        b.iter(|| traj.states(black_box(&times)))
    });
    g.bench_function("chain_charts+yaw+states_500hz", |b| {
        b.iter(|| {
            let t = HybridTrajectory::build(black_box(&p), black_box(&tr)).unwrap();
            t.states(black_box(&times))
        })
    });
    g.bench_function("checks_1khz", |b| b.iter(|| black_box(&traj).checks()));
    g.bench_function("state_single", |b| b.iter(|| traj.state(black_box(2.345))));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
