//! Flatness chain benchmark: charts + yaw (HybridTrajectory::build) and 500 Hz full states
//! with rotor speeds, for a 5-waypoint problem (~6 s), plus the 1 kHz flyability checks.
//! Group `yaw_share`: the yaw pass alone against the whole chain a search leaf runs (build +
//! checks) on the same problem, for experiment 1 (planar: a constant yaw), experiment 3 and
//! the gallery's long tour (out of plane: a real yaw program); the share is also printed
//! (medians of direct timings, before criterion runs). The translation is solved once,
//! outside the timed loops. Group `yaw_program`: the yaw program's banded solve on synthetic
//! knot sets of 4, 16, 64, 1000 and 10000 knots, with and without 1e-6 s pieces, per
//! objective.
//!
//! Run: `cargo bench --bench flatness` (`cargo bench --bench flatness -- yaw_share` for the
//! shares only).

use criterion::{Criterion, criterion_group, criterion_main};
use flipsnap::flatness::HybridTrajectory;
use flipsnap::flatness::{YawProgram, solve_yaw};
use flipsnap::model::Posture;
use flipsnap::model::Posture::{Minus as M, Plus as P};
use flipsnap::model::{Modes, Problem, Timing, Waypoint, YawObjective};
use flipsnap::numerics::sample_times;
use flipsnap::translation::{Outcome, Translation, TranslationProgram};
use std::hint::black_box;
use std::time::Instant;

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
    solved(p, &[P, P, M, M])
}

fn solved(p: &Problem, postures: &[Posture]) -> Translation {
    let prog = TranslationProgram::new(p).expect("program");
    match prog.solve_fixed(postures).expect("solve") {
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

/// A shipped problem and the translation of its planned postures.
fn shipped(stem: &str) -> (Problem, Translation) {
    let path = format!("{}/problems/{stem}.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("problem file");
    let p = flipsnap::files::parse_problem(&text, &path).expect("problem");
    let plan = flipsnap::plan_validated(&p, &Default::default()).expect("plan");
    let found = plan.found.expect("a flyable plan");
    let postures: Vec<Posture> = found
        .trajectory
        .segments
        .iter()
        .map(|s| s.posture)
        .collect();
    let tr = solved(&p, &postures);
    (p, tr)
}

/// Median of `f`'s time over 31 batches of `reps` calls, s.
fn median_time<R>(reps: usize, mut f: impl FnMut() -> R) -> f64 {
    let mut t: Vec<f64> = (0..31)
        .map(|_| {
            let s = Instant::now();
            for _ in 0..reps {
                black_box(f());
            }
            s.elapsed().as_secs_f64() / reps as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[15]
}

/// The yaw pass alone and the chain of a search leaf (build + checks) on the same problem.
fn bench_share(c: &mut Criterion) {
    let exp1 = problem();
    let layouts = [
        ("experiment-1", exp1.clone(), translation(&exp1)),
        {
            let (p, tr) = shipped("exp3-window");
            ("exp3-window", p, tr)
        },
        {
            let (p, tr) = shipped("gallery-long-tour");
            ("gallery-long-tour", p, tr)
        },
    ];
    let mut g = c.benchmark_group("yaw_share");
    g.sample_size(20);
    for (name, p, tr) in &layouts {
        let traj = HybridTrajectory::build(p, tr).expect("flatness chain");
        let axes: Vec<_> = (0..traj.segments.len())
            .map(|j| traj.thrust_axis(j))
            .collect();
        let yaw = || {
            flipsnap::flatness::yaw_pass(
                black_box(p),
                black_box(&traj.knots),
                black_box(&traj.charts),
                black_box(&axes),
            )
            .unwrap()
        };
        let chain = || {
            HybridTrajectory::build(black_box(p), black_box(tr))
                .unwrap()
                .checks()
        };
        let (ty, tc) = (median_time(200, yaw), median_time(3, chain));
        let pieces: Vec<f64> = yaw().iter().map(|p| p.duration).collect();
        let short = pieces
            .windows(2)
            .filter(|w| w[0].min(w[1]) < 0.1 * w[0].max(w[1]))
            .count();
        println!(
            "yaw share on {name} ({} yaw pieces, {short} knots next to a short piece): yaw pass \
             {:.1} us, chain (build + checks) {:.1} us: {:.2} %",
            pieces.len(),
            ty * 1e6,
            tc * 1e6,
            100.0 * ty / tc
        );
        g.bench_function(format!("{name}/yaw_pass"), |b| b.iter(yaw));
        g.bench_function(format!("{name}/chain_build+checks"), |b| b.iter(chain));
    }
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

criterion_group!(benches, bench, bench_share, bench_yaw);
criterion_main!(benches);
