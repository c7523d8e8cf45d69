//! Flatness chain benchmark: charts + yaw (HybridTrajectory::build) and 500 Hz full states
//! with rotor speeds, for a 5-waypoint problem (~6 s), plus the 1 kHz flyability checks and
//! the yaw pass alone (its share of the chain). The translation is solved once, outside the
//! timed loops. Group `yaw_program`: the yaw program's banded solve on synthetic knot sets of
//! 4, 16, 64, 1000 and 10000 knots, with and without 1e-6 s pieces, per objective.
//!
//! Run: `cargo bench --bench flatness`.

use criterion::{Criterion, criterion_group, criterion_main};
use flipsnap::flatness::HybridTrajectory;
use flipsnap::flatness::{YawProgram, solve_yaw};
use flipsnap::model::Posture::{Minus as M, Plus as P};
use flipsnap::model::{Modes, Problem, Timing, Waypoint, YawObjective};
use flipsnap::numerics::sample_times;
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
    let axes: Vec<_> = (0..traj.segments.len())
        .map(|j| traj.thrust_axis(j))
        .collect();
    g.bench_function("yaw_pass", |b| {
        b.iter(|| {
            flipsnap::flatness::yaw_pass(
                black_box(&p),
                black_box(&traj.knots),
                black_box(&traj.charts),
                black_box(&axes),
            )
            .unwrap()
        })
    });
    g.finish();
}

/// A synthetic yaw program with `knots` knots: pieces of 0.5..1.5 s, a chart switch at every
/// fifth knot with reset offsets, a yaw value at every seventh; with `short`, every fourth
/// piece is 1e-6 s (a chart switch just after a waypoint).
fn program(knots: usize, short: bool, obj: YawObjective) -> YawProgram {
    let n = knots - 1;
    let mut durations: Vec<f64> = (0..n).map(|j| 1.0 + 0.5 * (1.7 * j as f64).sin()).collect();
    let (mut values, mut offsets, mut switch) =
        (vec![None; n + 1], vec![[0.0; 4]; n + 1], vec![false; n + 1]);
    for k in 1..n {
        if short && k % 4 == 0 {
            durations[k] = 1e-6;
        }
        if k % 5 == 0 {
            switch[k] = true;
            let s = (k as f64).cos();
            offsets[k] = [2.0 * s, 1.1 * s, -3.2 * s, 21.0 * s];
        } else if k % 7 == 0 {
            values[k] = Some((0.3 * k as f64).sin());
        }
    }
    YawProgram {
        durations,
        order: obj.order(),
        first: 0.1,
        values,
        offsets,
        switch,
    }
}

fn bench_yaw(c: &mut Criterion) {
    let mut g = c.benchmark_group("yaw_program");
    for knots in [4, 16, 64, 1000, 10000] {
        if knots >= 1000 {
            g.sample_size(10);
        }
        for short in [false, true] {
            for obj in YawObjective::ALL {
                let p = program(knots, short, obj);
                let tag = if short { "short" } else { "plain" };
                let name = format!("{knots}_knots_{tag}_{}", obj.name());
                g.bench_function(&name, |b| b.iter(|| solve_yaw(black_box(&p)).unwrap()));
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench, bench_yaw);
criterion_main!(benches);
