use super::*;
use crate::translation::banded_ipm::tests::program;
use crate::translation::conic::ConicOutcome;

/// Clarabel's cost of `p` (`None` when it does not solve it).
fn clarabel_cost(p: &ConicProgram) -> Option<f64> {
    match conic::solve(p) {
        Ok(ConicOutcome::Solved(c)) => Some(conic::program_cost(p, &c)),
        _ => None,
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

/// The active set agrees with Clarabel (and with the banded interior-point method) on the
/// bench-like zig-zags, with and without a corridor sample.
#[test]
fn matches_clarabel_on_zigzag_programs() {
    for (n, c, boxed) in [
        (3, 1, false),
        (4, 4, true),
        (8, 16, false),
        (16, 4, true),
        (16, 16, true),
        (32, 1, false),
    ] {
        let p = program(n, c, boxed);
        let ans = solve(&p, None).unwrap_or_else(|| panic!("{n}/{c}/{boxed}: declined"));
        let cl = clarabel_cost(&p).expect("clarabel");
        assert!(
            rel(ans.cost, cl) <= 1e-7,
            "{n}/{c}/{boxed}: {} vs {cl}",
            ans.cost
        );
        let ipm = banded_ipm::solve(&p).expect("banded");
        assert!(rel(ans.cost, ipm.cost) <= 1e-7);
        assert!(conic::satisfies(&p, &ans.coeffs, VERIFY_TOL));
        assert!(!ans.active.keys.is_empty(), "{n}/{c}: no active constraint");
    }
}

/// The active set against Clarabel on the random programs of the stress sets (cones,
/// corridors, knife-edge windows; the second set with 5-degree windows at free-fall
/// passages and steep time scales), through the public solver choice: every answer meets
/// every constraint by the tests' own check, its cost agrees with Clarabel's to 1e-7
/// (relative; on the second set to Clarabel's acceptance tolerance 1e-6, and to the banded
/// interior-point method's, verified as strictly, to 1e-7), it never answers a program
/// Clarabel proves infeasible, and it answers most of the programs that reach it.
#[test]
fn matches_clarabel_on_random_programs() {
    use crate::test_util::Rng;
    use crate::translation::translation_tests::{
        check_all, check_ok, hard_program, stress_program,
    };
    use crate::translation::{Outcome, Solver, TranslationProgram};
    let (mut compared, mut reached, mut declined) = (0, 0, 0);
    type Make = fn(&mut Rng) -> (crate::model::Problem, Vec<Option<crate::model::Posture>>);
    let sets: [(Make, u64, usize); 2] = [
        (stress_program, 0x1bad_5eed_2026, 150),
        (hard_program, 0x0ac7_15e7, 100),
    ];
    for (make, seed, count) in sets {
        let mut rng = Rng(seed);
        for case in 0..count {
            let (p, post) = make(&mut rng);
            let prog = TranslationProgram::new(&p).unwrap();
            let fast = prog.solve_with(&post, Solver::FastPath);
            let clar = prog.solve_with(&post, Solver::Clarabel);
            let act = prog.solve_with(&post, Solver::ActiveSet);
            let ipm = prog.solve_with(&post, Solver::BandedIpm);
            let needs_conic = matches!(&clar, Ok(Outcome::Solved(_)))
                && !matches!(&fast, Ok(Outcome::Solved(f)) if check_ok(&p, &post, f));
            reached += needs_conic as usize;
            match (&act, &clar) {
                (Ok(Outcome::Solved(a)), Ok(Outcome::Solved(b)))
                    if a.solver == Solver::ActiveSet =>
                {
                    check_all(&p, &post, a);
                    let tol = if count == 150 { 1e-7 } else { 1e-6 };
                    if let Ok(Outcome::Solved(i)) = &ipm
                        && i.solver == Solver::BandedIpm
                    {
                        assert!(
                            rel(a.cost, i.cost) < 1e-7,
                            "case {case}: {} vs {}",
                            a.cost,
                            i.cost
                        );
                    }
                    assert!(
                        rel(a.cost, b.cost) < tol,
                        "seed {seed:x} case {case}: active set {} vs Clarabel {}",
                        a.cost,
                        b.cost
                    );
                    compared += 1;
                }
                (Ok(Outcome::Solved(a)), Ok(Outcome::Infeasible))
                    if a.solver == Solver::ActiveSet =>
                {
                    panic!("seed {seed:x} case {case}: an answer Clarabel finds infeasible")
                }
                (Err(_), _) if needs_conic => declined += 1,
                _ => {}
            }
        }
    }
    println!("compared {compared}, reached {reached}, declined {declined}");
    assert!(compared >= 40, "only {compared} compared");
    // Measured: 64 of 118 (see docs/solver.md).
    assert!(
        declined * 100 <= reached * 55,
        "declined {declined} of {reached}"
    );
}

/// A warm start from the program's own active set reaches the cold answer in fewer Newton
/// steps without a change of the active set, and one from a neighbouring program's set (the
/// same zig-zag with 21-degree cones) reaches it too (in fewer steps on the 4- and
/// 8-segment programs; where the warm Newton solve fails, the cold start answers).
#[test]
fn warm_starts_reach_the_cold_answer() {
    for (n, c) in [(4, 4), (8, 4), (16, 4), (16, 16)] {
        let p = program(n, c, false);
        let mut nb = p.clone();
        nb.cones
            .iter_mut()
            .for_each(|k| k.cos_half_angle = 21f64.to_radians().cos());
        let cold = solve(&p, None).expect("cold");
        let own = solve(&p, Some(&cold.active)).expect("own");
        assert!(
            own.newton < cold.newton,
            "{n}/{c}: {} vs {}",
            own.newton,
            cold.newton
        );
        assert_eq!(own.changes, 0, "{n}/{c}");
        let mut answers = vec![own];
        if let Some(from_nb) = solve(&nb, None).map(|a| a.active) {
            let warm = solve(&p, Some(&from_nb)).expect("warm");
            if n <= 8 {
                assert!(
                    warm.newton < cold.newton,
                    "{n}/{c}: {} vs {}",
                    warm.newton,
                    cold.newton
                );
            }
            answers.push(warm);
        } else {
            assert!(n > 8, "{n}/{c}: neighbour declined");
        }
        for a in &answers {
            assert!(
                rel(a.cost, cold.cost) <= 1e-9,
                "{n}/{c}: {} vs {}",
                a.cost,
                cold.cost
            );
        }
    }
}

/// It declines rather than answer without verification: the verification rejects the
/// multipliers of the optimum halved and zero (the cost leaves the dual bound, the point
/// leaves the cones) while it accepts the optimum's; an infeasible program (an empty
/// corridor box, Clarabel's certificate) and a solve cut to one Newton step are `None`.
#[test]
fn declines_what_it_cannot_verify() {
    let p = program(8, 4, false);
    let prog = NodeProgram::new(&p).unwrap();
    let eq = EqSolver::new(&prog).unwrap();
    let mut work = Work::new(&prog, &eq).unwrap();
    let inu: Vec<bool> = (0..prog.cons.len())
        .map(|ci| work.violation(ci, &work.s0) > 0.0)
        .collect();
    let mut lam = vec![0.0; prog.rows];
    run(&mut work, inu, &mut lam, Settings::DEFAULT).expect("converges");
    assert!(lam.iter().any(|v| *v != 0.0));
    let j0 = work.j0;
    let good = verify(&p, &prog, &eq, &mut lam.clone(), j0).expect("the optimum verifies");
    let cl = clarabel_cost(&p).unwrap();
    assert!(rel(good.1, cl) <= 1e-7);
    let mut half: Vec<f64> = lam.iter().map(|v| 0.5 * v).collect();
    assert_eq!(verify(&p, &prog, &eq, &mut half, j0), None);
    assert_eq!(verify(&p, &prog, &eq, &mut vec![0.0; prog.rows], j0), None);
    // An optimum's multipliers with the first cone's scaled up: the dual bound drops.
    let mut off = lam.clone();
    let c = prog.cons.iter().find(|c| lam[c.row] != 0.0).unwrap();
    off[c.row..c.row + c.dim].iter_mut().for_each(|v| *v *= 1.5);
    assert_eq!(verify(&p, &prog, &eq, &mut off, j0), None);

    let mut bad = program(4, 1, true);
    bad.boxes[0].min[2] = 1.3;
    bad.boxes[0].max[2] = 1.2;
    assert_eq!(conic::solve(&bad), Ok(ConicOutcome::Infeasible));
    assert_eq!(solve(&bad, None), None);

    let short = Settings {
        max_changes: 20,
        max_newton: 1,
    };
    let p = program(16, 16, false);
    assert!(solve(&p, None).is_some());
    assert_eq!(solve_with(&p, None, short), None);
}

/// The setting is observed: off (the default) the active-cone program is answered by the
/// banded interior-point method, on by the active set, at the same cost.
#[test]
fn active_set_setting_is_observed() {
    use crate::Posture::{Minus, Plus};
    use crate::translation::translation_tests::{check_all, rich_problem, solved};
    use crate::translation::{Solver, TranslationProgram};
    let mut p = rich_problem();
    p.corridors.clear();
    let post = vec![Some(Plus), Some(Plus), Some(Minus), Some(Minus)];
    let mut prog = TranslationProgram::new(&p).unwrap();
    assert!(!prog.active_set());
    let off = solved(prog.solve(&post).unwrap());
    prog.set_active_set(true);
    let on = solved(prog.solve(&post).unwrap());
    assert_eq!(on.solver, Solver::ActiveSet);
    assert_eq!(off.solver, Solver::BandedIpm);
    check_all(&p, &post, &on);
    assert!(rel(on.cost, off.cost) < 1e-7, "{} vs {}", on.cost, off.cost);
}

/// `cargo test --release --lib active_set::tests::print_timings -- --ignored --nocapture`:
/// medians (microseconds) of the active set (cold, and warm from a neighbouring program's
/// set: the same zig-zag with 21-degree cones), the banded interior-point method and
/// Clarabel on the bench-like zig-zags, with Newton steps and working-set changes (a
/// development aid; the benchmark is `benches/translation.rs`, group `active_set`).
#[test]
#[ignore]
fn print_timings() {
    let median = |reps: usize, f: &mut dyn FnMut()| banded_ipm::timing::median_us(reps, f);
    for n in [4, 8, 16, 32] {
        for c in [1, 4, 16] {
            let p = program(n, c, false);
            let mut nb = p.clone();
            nb.cones
                .iter_mut()
                .for_each(|k| k.cos_half_angle = 21f64.to_radians().cos());
            let Some(cold) = solve(&p, None) else {
                println!("n {n} cones {c}: declined");
                continue;
            };
            let from = solve(&nb, None).map(|a| a.active);
            let warm = solve(&p, from.as_ref());
            let its = banded_ipm::solve(&p).map(|a| a.iterations);
            let t_cold = median(21, &mut || drop(std::hint::black_box(solve(&p, None))));
            let t_warm = median(21, &mut || {
                drop(std::hint::black_box(solve(&p, from.as_ref())))
            });
            let t_ipm = median(21, &mut || {
                drop(std::hint::black_box(banded_ipm::solve(&p)))
            });
            let t_cl = median(5, &mut || drop(std::hint::black_box(conic::solve(&p))));
            println!(
                "n {n} cones {c}: active {} newton {} changes {} | warm newton {:?} changes {:?} | ipm its {its:?} || cold {t_cold:.1} warm {t_warm:.1} ipm {t_ipm:.1} clarabel {t_cl:.1} us | ipm/cold {:.2} ipm/warm {:.2}",
                cold.active.keys.len(),
                cold.newton,
                cold.changes,
                warm.as_ref().map(|a| a.newton),
                warm.as_ref().map(|a| a.changes),
                t_ipm / t_cold,
                t_ipm / t_warm,
            );
        }
    }
}

/// Debugging aid: `AS_DEBUG=1 AS_CASE=8,4 cargo test --release --lib
/// active_set::tests::debug_case -- --ignored --nocapture` traces one zig-zag's solve.
#[test]
#[ignore]
fn debug_case() {
    let case = std::env::var("AS_CASE").unwrap_or_else(|_| "8,4".into());
    let v: Vec<usize> = case.split(',').map(|x| x.parse().unwrap()).collect();
    let p = program(v[0], v[1], false);
    println!(
        "{:?}",
        solve(&p, None).map(|a| (a.cost, a.newton, a.changes))
    );
    let mut nb = p.clone();
    nb.cones
        .iter_mut()
        .for_each(|k| k.cos_half_angle = 21f64.to_radians().cos());
    let from = solve(&nb, None).map(|a| a.active);
    println!(
        "warm {:?}",
        solve(&p, from.as_ref()).map(|a| (a.cost, a.newton, a.changes))
    );
    println!("clarabel {:?}", clarabel_cost(&p));
}
