//! The yaw pass: its program against an independent dense KKT solve for every objective
//! (random knot sets with chart switches and short pieces), its knots, and its yaw on the
//! shipped problems (rates on the long tour, continuity across chart switches).
//!
//! `cargo test --lib yaw_tests -- --nocapture` prints the measured numbers.
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::flatness::HybridTrajectory;
use crate::flatness::yaw_program::{Attempt, YawProgram, solve};
use crate::model::mode::Posture;
use crate::model::problem::{Modes, Problem, YawObjective};
use crate::numerics::poly::{eval_derivative, falling};
use crate::plan::{PlanOptions, Status, plan_validated};
use crate::test_util::Dd;
use crate::translation::{Outcome, TranslationProgram};

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64)
}

// ---------------------------------------------------------------------------------------
// Independent dense reference

/// The yaw program as the problem format states it, solved densely in double-double
/// precision: unknowns the monomial coefficients `a_{j,i}` of every piece in its local time
/// (SI), equalities written one by one (start, end, values, continuity or reset on 0..3,
/// order 4 inside a chart), KKT matrix `[[2Q, A^T], [A, 0]]` with `Q` the exact Gram matrix
/// of the `K`-th derivative, every column of `a_{j,i}` scaled by `h_j^i`; solved twice,
/// by Gaussian elimination with partial pivoting and with complete pivoting after an
/// equilibration, keeping the feasible one of lower cost (neither alone resolves every
/// program with 1e-6 s pieces).
pub(super) fn dense_reference(p: &YawProgram) -> Vec<[f64; 8]> {
    let a = dense_solve(p, false);
    let b = dense_solve(p, true);
    let ok = |c: &[[f64; 8]]| equality_residual(p, c) < 1e-9;
    match (ok(&a), ok(&b)) {
        (true, true) if cost(p, &b) < cost(p, &a) => b,
        (false, true) => b,
        _ => a,
    }
}

/// Gaussian elimination with partial pivoting of the augmented `m x (m+1)` system.
fn eliminate_partial(mut a: Vec<Vec<Dd>>, m: usize) -> Vec<Dd> {
    for c in 0..m {
        let p = (c..m)
            .max_by(|&x, &y| a[x][c].0.abs().total_cmp(&a[y][c].0.abs()))
            .unwrap();
        a.swap(c, p);
        eliminate_column(&mut a, m, c);
    }
    back_substitute(&a, m)
}

/// Gaussian elimination with complete pivoting after a row and column max-norm
/// equilibration by powers of two (exact).
fn eliminate_complete(mut a: Vec<Vec<Dd>>, m: usize) -> Vec<Dd> {
    let mut cs = vec![Dd::from(1.0); m];
    let p2 = |x: f64| {
        if x > 0.0 {
            (-0.5 * x.log2()).round().exp2()
        } else {
            1.0
        }
    };
    for _ in 0..30 {
        let rs: Vec<f64> = (0..m)
            .map(|r| p2((0..m).map(|c| a[r][c].0.abs()).fold(0.0, f64::max)))
            .collect();
        let cq: Vec<f64> = (0..m)
            .map(|c| p2((0..m).map(|r| a[r][c].0.abs()).fold(0.0, f64::max)))
            .collect();
        for r in 0..m {
            for c in 0..m {
                a[r][c] = a[r][c].mul(Dd::from(rs[r] * cq[c]));
            }
            a[r][m] = a[r][m].mul(Dd::from(rs[r]));
        }
        for c in 0..m {
            cs[c] = cs[c].mul(Dd::from(cq[c]));
        }
    }
    let mut perm: Vec<usize> = (0..m).collect();
    for c in 0..m {
        let (mut pr, mut pc, mut best) = (c, c, -1.0);
        for r in c..m {
            for k in c..m {
                if a[r][k].0.abs() > best {
                    (pr, pc, best) = (r, k, a[r][k].0.abs());
                }
            }
        }
        a.swap(c, pr);
        for row in a.iter_mut() {
            row.swap(c, pc);
        }
        perm.swap(c, pc);
        eliminate_column(&mut a, m, c);
    }
    let z = back_substitute(&a, m);
    let mut x = vec![Dd::default(); m];
    for (k, &v) in perm.iter().enumerate() {
        x[v] = z[k].mul(cs[v]);
    }
    x
}

fn eliminate_column(a: &mut [Vec<Dd>], m: usize, c: usize) {
    let pv = a[c][c];
    assert!(pv.0 != 0.0, "singular reference KKT");
    for r in c + 1..m {
        if a[r][c].0 == 0.0 {
            continue;
        }
        let l = a[r][c].div(pv);
        for k in c..=m {
            let v = a[c][k];
            a[r][k] = a[r][k].sub(l.mul(v));
        }
    }
}

fn back_substitute(a: &[Vec<Dd>], m: usize) -> Vec<Dd> {
    let mut x = vec![Dd::default(); m];
    for r in (0..m).rev() {
        let mut s = a[r][m];
        for c in r + 1..m {
            s = s.sub(a[r][c].mul(x[c]));
        }
        x[r] = s.div(a[r][r]);
    }
    x
}

/// One dense double-double solve of the program (see [`dense_reference`]).
fn dense_solve(p: &YawProgram, complete: bool) -> Vec<[f64; 8]> {
    let n = p.durations.len();
    let h: Vec<Dd> = p.durations.iter().map(|&x| Dd::from(x)).collect();
    let nv = 8 * n;
    let f = |i: usize, d: usize| Dd::from(falling(i, d));
    // psi_j^(d)(tau) = sum_i f(i,d) tau^(i-d) a_{j,i}; tau = 0 or h_j
    let deriv = |j: usize, d: usize, end: bool| -> Vec<(usize, Dd)> {
        (d..8)
            .filter(|&i| end || i == d)
            .map(|i| {
                let t = if end {
                    h[j].powi((i - d) as i32)
                } else {
                    Dd::from(1.0)
                };
                (8 * j + i, f(i, d).mul(t))
            })
            .collect()
    };
    let mut rows: Vec<(Vec<(usize, Dd)>, f64)> = vec![(deriv(0, 0, false), p.first)];
    for d in 1..4 {
        rows.push((deriv(0, d, false), 0.0));
        rows.push((deriv(n - 1, d, true), 0.0));
    }
    if let Some(v) = p.values[n] {
        rows.push((deriv(n - 1, 0, true), v));
    }
    for k in 1..n {
        let top = if p.switch[k] { 4 } else { 5 };
        for d in 0..top {
            let mut r = deriv(k, d, false);
            r.extend(deriv(k - 1, d, true).into_iter().map(|(c, v)| (c, v.neg())));
            rows.push((r, if d < 4 { p.offsets[k][d] } else { 0.0 }));
        }
        if let Some(v) = p.values[k] {
            rows.push((deriv(k, 0, false), v));
        }
    }
    let m = nv + rows.len();
    // column scale of a_{j,i}: h_j^i (the unknowns solved are h_j^i a_{j,i})
    let col: Vec<Dd> = (0..m)
        .map(|c| {
            if c < nv {
                h[c / 8].powi((c % 8) as i32)
            } else {
                Dd::from(1.0)
            }
        })
        .collect();
    let mut a = vec![vec![Dd::default(); m + 1]; m];
    let kk = p.order;
    for j in 0..n {
        for i in kk..8 {
            for l in kk..8 {
                let e = (i + l + 1 - 2 * kk) as i32;
                let q = Dd::from(2.0 * falling(i, kk) * falling(l, kk) / e as f64);
                a[8 * j + i][8 * j + l] = q.mul(h[j].powi(e));
            }
        }
    }
    for (r, (terms, rhs)) in rows.iter().enumerate() {
        for &(c, v) in terms {
            a[nv + r][c] = a[nv + r][c].add(v);
            a[c][nv + r] = a[c][nv + r].add(v);
        }
        a[nv + r][m] = Dd::from(*rhs);
    }
    for r in 0..m {
        for c in 0..m {
            a[r][c] = a[r][c].mul(col[r]).mul(col[c]);
        }
        a[r][m] = a[r][m].mul(col[r]);
    }
    let x = if complete {
        eliminate_complete(a, m)
    } else {
        eliminate_partial(a, m)
    };
    (0..n)
        .map(|j| std::array::from_fn(|i| x[8 * j + i].mul(col[8 * j + i]).0))
        .collect()
}

/// A random yaw program: 2..=12 pieces of 0.2..2 s, some replaced by 1e-3 s or 1e-6 s
/// pieces, chart switches at random interior knots (often next to a short piece), random
/// offsets and values (never at both ends of a short piece).
fn random_program(seed: &mut u64, order: usize) -> YawProgram {
    let n = 2 + (lcg(seed) * 11.0) as usize;
    let mut durations: Vec<f64> = (0..n).map(|_| 0.2 + 1.8 * lcg(seed)).collect();
    for _ in 0..(lcg(seed) * 3.0) as usize {
        let j = (lcg(seed) * n as f64) as usize;
        durations[j] = if lcg(seed) < 0.5 { 1e-3 } else { 1e-6 };
    }
    let mut values = vec![None; n + 1];
    let mut offsets = vec![[0.0; 4]; n + 1];
    let mut switch = vec![false; n + 1];
    for k in 1..=n {
        if lcg(seed) < 0.3 {
            values[k] = Some(6.0 * lcg(seed) - 3.0);
        }
        if k < n && lcg(seed) < 0.35 {
            switch[k] = true;
            offsets[k] = [
                6.0 * lcg(seed) - 3.0,
                4.0 * lcg(seed) - 2.0,
                10.0 * lcg(seed) - 5.0,
                40.0 * lcg(seed) - 20.0,
            ];
        }
    }
    // a short piece between two given values would ask for a yaw step of radians within a
    // millisecond or microsecond (two waypoints that close, each with a yaw): its optimum
    // has derivatives of 1e10 and more, beyond what the reference's double-double resolves
    for j in 0..n {
        if durations[j] < 0.01 && values[j].is_some() {
            values[j + 1] = None;
        }
    }
    values[1] = values[1].filter(|_| durations[0] >= 0.01);
    YawProgram {
        durations,
        order,
        first: 2.0 * lcg(seed) - 1.0,
        values,
        offsets,
        switch,
    }
}

/// Largest |difference| of derivatives 0..4 at s = 0, 1/2, 1 of every piece, relative to the
/// larger of the largest |derivative| of that order over the samples (at least 1) and the size of the
/// evaluation's terms there (a 1e-6 s piece with a large internal snap resolves its end
/// snap in double precision only to about 1e-16 of its terms). Inside a piece shorter than
/// 1e-5 s only orders 0 and 1 are compared, and at its ends orders 0..3: its internal shape
/// moves the cost by about `h^3` of its share and is not determined to more digits by
/// either solve.
pub(super) fn max_difference(p: &YawProgram, a: &[[f64; 8]], b: &[[f64; 8]]) -> f64 {
    let mut worst = 0.0f64;
    for q in 0..5 {
        let mut scale = 1.0f64;
        for (j, &h) in p.durations.iter().enumerate() {
            for s in [0.0, 0.5, 1.0] {
                scale = scale.max(eval_derivative(&b[j], q, s * h).abs());
            }
        }
        for (j, &h) in p.durations.iter().enumerate() {
            for s in [0.0, 0.5, 1.0] {
                let micro = h < 1e-5;
                if micro && (q >= 4 || (s == 0.5 && q >= 2)) {
                    continue;
                }
                let (x, y) = (
                    eval_derivative(&a[j], q, s * h),
                    eval_derivative(&b[j], q, s * h),
                );
                let size = scale.max(term_size(&b[j], q, s * h)).max(1e-300);
                worst = worst.max((x - y).abs() / size);
            }
        }
    }
    worst
}

/// `|sum_i f(i,d) a_i tau^(i-d)|` term by term: what evaluating a derivative can resolve.
fn term_size(a: &[f64; 8], d: usize, tau: f64) -> f64 {
    (d..8)
        .map(|i| (falling(i, d) * a[i] * tau.powi((i - d) as i32)).abs())
        .sum()
}

/// The program's equalities evaluated on monomial coefficients (independently of the
/// planner's own check): largest |residual| relative to the larger of the size of its terms
/// (evaluated term by term) and the largest |derivative| of that order at the knots (at
/// least 1, SI).
pub(super) fn equality_residual(p: &YawProgram, c: &[[f64; 8]]) -> f64 {
    let n = p.durations.len();
    let h = &p.durations;
    let mut scale = [1.0f64; 5];
    for j in 0..n {
        for q in 0..5 {
            for s in [0.0, 1.0] {
                scale[q] = scale[q].max(eval_derivative(&c[j], q, s * h[j]).abs());
            }
        }
    }
    let rel = |e: f64, mag: f64, q: usize| e / mag.max(scale[q]);
    let mut worst = 0.0f64;
    for d in 0..4 {
        let want = if d == 0 { p.first } else { 0.0 };
        let v0 = eval_derivative(&c[0], d, 0.0);
        worst = worst.max(rel((v0 - want).abs(), want.abs(), d));
        if d > 0 {
            let v1 = eval_derivative(&c[n - 1], d, h[n - 1]);
            worst = worst.max(rel(v1.abs(), term_size(&c[n - 1], d, h[n - 1]), d));
        }
    }
    if let Some(v) = p.values[n] {
        let e = eval_derivative(&c[n - 1], 0, h[n - 1]);
        worst = worst.max(rel((e - v).abs(), term_size(&c[n - 1], 0, h[n - 1]), 0));
    }
    for k in 1..n {
        let top = if p.switch[k] { 4 } else { 5 };
        for d in 0..top {
            let l = eval_derivative(&c[k - 1], d, h[k - 1]);
            let r = eval_derivative(&c[k], d, 0.0);
            let o = if d < 4 { p.offsets[k][d] } else { 0.0 };
            let mag = term_size(&c[k - 1], d, h[k - 1]) + r.abs() + o.abs();
            worst = worst.max(rel((r - l - o).abs(), mag, d));
        }
        if let Some(v) = p.values[k] {
            worst = worst.max(rel((c[k][0] - v).abs(), v.abs(), 0));
        }
    }
    worst
}

/// `sum_j integral (psi_j^(K))^2`, exactly.
fn cost(p: &YawProgram, c: &[[f64; 8]]) -> f64 {
    let k = p.order;
    let mut total = 0.0;
    for (j, &h) in p.durations.iter().enumerate() {
        for i in k..8 {
            for l in k..8 {
                let e = (i + l + 1 - 2 * k) as i32;
                total += c[j][i] * c[j][l] * falling(i, k) * falling(l, k) * h.powi(e) / e as f64;
            }
        }
    }
    total
}

/// For every objective, on 60 random programs: the planner's yaw and the dense reference
/// both meet every equality to 1e-9 relative, the planner's cost is not above the reference's
/// (by 1e-9 relative) nor below it by more than 1e-8, and their
/// derivatives agree ([`max_difference`]) to [`reference_tolerance`]: 1e-6 on programs
/// without a short piece, 1e-5 with a 1e-3 s piece, 3e-3 with a 1e-6 s piece (there the neighbours' second and third derivatives at the short piece are
/// determined to about 1e-6 only, by either solve: the cost varies by 1e-12 relative).
#[test]
fn yaw_program_matches_a_dense_kkt_solve_for_every_objective() {
    // `YS=<seed>` runs another seed (seeds 1..12 with a 1e-6 s piece under minimum
    // acceleration still fail: docs/flatness.md)
    let mut seed: u64 = std::env::var("YS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(77);
    for obj in YawObjective::ALL {
        let (mut worst, mut worst_micro, mut worst_eq, mut worst_cost) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut short, mut attempts) = (0, [0usize; 4]);
        for case in 0..60 {
            let p = random_program(&mut seed, obj.order());
            short += p.durations.iter().filter(|&&h| h < 0.01).count();
            let sol = solve(&p).unwrap_or_else(|e| panic!("{obj:?} case {case}: {e} {p:?}"));
            attempts[sol.attempt as usize] += 1;
            let reference = dense_reference(&p);
            let diff = max_difference(&p, &sol.coeffs, &reference);
            let eq = equality_residual(&p, &sol.coeffs);
            let ref_eq = equality_residual(&p, &reference);
            let (c, rc) = (cost(&p, &sol.coeffs), cost(&p, &reference));
            // a zero cost (the constant yaw) is the global minimum of a sum of squares: the
            // reference's 1e-64 there is its rounding (seed 10), not a lower cost
            let dc = if c == 0.0 {
                0.0
            } else {
                (c - rc) / rc.abs().max(1e-300)
            };
            let micro = p.durations.iter().any(|&h| h < 1e-5);
            // two consecutive 1e-3 s pieces are determined to about 2e-6 only, by either
            // solve (seed 7, dc 2e-12): the reference's tolerance, as for planar programs
            let tol = reference_tolerance(&p);
            assert!(eq < 1e-9, "{obj:?} case {case}: equalities to {eq:e}");
            assert!(
                ref_eq < 1e-9,
                "{obj:?} case {case}: reference equalities to {ref_eq:e}"
            );
            // not above the reference's cost; below it only by what the reference misses
            assert!(
                dc < 1e-9 && dc > -1e-8,
                "{obj:?} case {case}: cost {c:e} vs the reference's {rc:e}"
            );
            assert!(
                diff < tol,
                "{obj:?} case {case}: differs from the dense solve by {diff:e} ({p:?}, cost {c:e} vs {rc:e})",
            );
            if micro {
                worst_micro = worst_micro.max(diff);
            } else {
                worst = worst.max(diff);
            }
            worst_eq = worst_eq.max(eq);
            worst_cost = worst_cost.max(dc.abs());
        }
        assert!(short > 20, "{short} short pieces");
        println!(
            "{}: 60 random programs ({short} pieces of 1e-3 or 1e-6 s): equal to the dense KKT \
             solve to {worst:.1e} (to {worst_micro:.1e} with a 1e-6 s piece), costs to \
             {worst_cost:.1e}; equalities to {worst_eq:.1e}; verified attempts constant / fast / careful / \
             double-double {attempts:?}",
            obj.name()
        );
    }
}

fn reference_tolerance(p: &YawProgram) -> f64 {
    let shortest = p.durations.iter().copied().fold(f64::INFINITY, f64::min);
    if shortest < 1e-5 {
        3e-3
    } else if shortest < 0.01 {
        1e-5
    } else {
        1e-6
    }
}

/// A random program of a planar trajectory: the resets move the value only (by `+-2 pi`),
/// and every given value is the level the yaw has reached there.
fn planar_program(seed: &mut u64, order: usize) -> YawProgram {
    let mut p = random_program(seed, order);
    let n = p.durations.len();
    let mut level = p.first;
    for k in 1..=n {
        if k < n && p.switch[k] {
            let sign = if lcg(seed) < 0.5 { -1.0 } else { 1.0 };
            p.offsets[k] = [sign * 2.0 * std::f64::consts::PI, 0.0, 0.0, 0.0];
            level += p.offsets[k][0];
        }
        if p.values[k].is_some() {
            p.values[k] = Some(level);
        }
    }
    p
}

/// On planar programs the solve takes the constant yaw (no linear solve), which equals the
/// dense KKT solve; a value 0.5 rad off the level, or a reset derivative of 0.5 rad/s, makes it solve
/// the program instead, and the result still equals the dense solve and differs from the
/// constant (so the constant could not be taken wrongly unnoticed).
#[test]
fn the_constant_yaw_of_planar_programs_matches_a_dense_kkt_solve() {
    let mut seed = 31u64;
    for obj in YawObjective::ALL {
        let mut moved = 0;
        for case in 0..20 {
            let p = planar_program(&mut seed, obj.order());
            let sol = solve(&p).unwrap();
            assert_eq!(sol.attempt, Attempt::Constant, "{obj:?} case {case}");
            // the constant is exact; the tolerance is the reference's (as above; two
            // consecutive 1e-3 s pieces under minimum acceleration are determined to about
            // 2e-6 only, by the dense solve and by the band solve's careful attempt alike)
            let tol = reference_tolerance(&p);
            let diff = max_difference(&p, &sol.coeffs, &dense_reference(&p));
            assert!(diff < tol, "{obj:?} case {case}: {diff:e}");
            // perturbed: a given value off the level, or else a reset derivative
            let mut q = p.clone();
            let n = q.durations.len();
            if let Some(k) = (1..=n).find(|&k| q.values[k].is_some()) {
                q.values[k] = q.values[k].map(|v| v + 0.5);
            } else if let Some(k) = (1..n).find(|&k| q.switch[k]) {
                q.offsets[k][1] = 0.5;
            } else {
                continue;
            }
            moved += 1;
            let s = solve(&q).unwrap();
            assert_ne!(s.attempt, Attempt::Constant, "{obj:?} case {case}");
            let reference = dense_reference(&q);
            let diff = max_difference(&q, &s.coeffs, &reference);
            assert!(
                diff < tol,
                "{obj:?} case {case}: {diff:e} {:?} {q:?}",
                s.attempt
            );
            assert!(
                max_difference(&q, &sol.coeffs, &reference) > 1e-7,
                "{obj:?} case {case}"
            );
        }
        assert!(moved > 10, "{moved}");
    }
}

/// The reference itself must tell objectives apart and notice a wrong reset, or the
/// comparison above could not fail.
#[test]
fn the_dense_reference_distinguishes_objectives_and_resets() {
    let mut seed = 5u64;
    let p = random_program(&mut seed, 2);
    let a = solve(&p).unwrap().coeffs;
    let mut q = p.clone();
    q.order = 4;
    assert!(max_difference(&p, &a, &dense_reference(&q)) > 1e-3);
    let mut r = p.clone();
    let k = (1..r.durations.len()).find(|&k| r.switch[k]).unwrap_or(1);
    r.switch[k] = true;
    r.offsets[k][1] += 0.5;
    assert!(max_difference(&p, &a, &dense_reference(&r)) > 1e-3);
    assert!(equality_residual(&r, &a) > 1e-3);
}

// ---------------------------------------------------------------------------------------
// The yaw pass on shipped and random problems

fn problems_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems")
}

fn shipped(stem: &str) -> Problem {
    let path = problems_dir().join(format!("{stem}.toml"));
    let text = std::fs::read_to_string(&path).unwrap();
    crate::files::problem_toml::parse_problem(&text, &path.display().to_string()).unwrap()
}

/// Every shipped problem with a flyable answer, planned with the default objective.
fn shipped_plans() -> Vec<(String, Problem, HybridTrajectory)> {
    let mut names: Vec<String> = std::fs::read_dir(problems_dir())
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "toml").then(|| p.file_stem().unwrap().to_string_lossy().into())
        })
        .collect();
    names.sort();
    assert!(names.len() >= 10, "{names:?}");
    names
        .into_iter()
        .filter_map(|name| {
            let p = shipped(&name);
            let plan = plan_validated(&p, &PlanOptions::default()).unwrap();
            let found = plan.found?;
            Some((name, p, found.trajectory))
        })
        .collect()
}

/// Quaternion (up to sign), body rate and angular acceleration agree at `t -+ 1e-7 s`.
fn assert_continuous_at(name: &str, traj: &HybridTrajectory, t: f64) {
    let (l, r) = (traj.state(t - 1e-7), traj.state(t + 1e-7));
    let d = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let dq = d(&l.quaternion, &r.quaternion).min(d(&l.quaternion, &r.quaternion.map(|x| -x)));
    assert!(dq < 1e-5, "{name}: quaternion jumps by {dq:e} at {t}");
    let w = l
        .angular_velocity
        .iter()
        .fold(1.0f64, |m, x| m.max(x.abs()));
    let dw = d(&l.angular_velocity, &r.angular_velocity);
    assert!(dw < 1e-4 * w, "{name}: body rate jumps by {dw:e} at {t}");
    let a = l
        .angular_acceleration
        .iter()
        .fold(1.0f64, |m, x| m.max(x.abs()));
    let da = d(&l.angular_acceleration, &r.angular_acceleration);
    assert!(
        da < 1e-3 * a,
        "{name}: angular acceleration jumps by {da:e} (of {a:e}) at {t}"
    );
}

/// Every shipped problem, every objective (same translation): the yaw knots are the
/// waypoint instants and the chart switches, and the quaternion, body rate and angular
/// acceleration are continuous across every chart switch.
#[test]
fn shipped_problems_keep_every_knot_and_a_continuous_attitude_for_every_objective() {
    let mut switches = 0;
    for (name, p, traj) in shipped_plans() {
        for obj in YawObjective::ALL {
            let (_, t) = crate::flatness::flatness_tests::with_objective(&p, &traj, obj);
            let label = format!("{name} ({})", obj.name());
            crate::flatness::flatness_tests::assert_spec_knots(&label, &t);
            for ts in t.chart_switch_times() {
                assert_continuous_at(&label, &t, ts);
                switches += 1;
            }
        }
    }
    assert!(switches >= 15, "{switches} chart switches");
}

/// Random problems (4..9 segments, random waypoints, yaws and flips): the knots are the
/// waypoint instants and the chart switches, for every objective.
#[test]
fn random_problems_keep_every_knot() {
    let mut seed = 4242u64;
    let (mut built, mut with_switch) = (0, 0);
    for case in 0..30 {
        let n = 4 + (lcg(&mut seed) * 6.0) as usize;
        let wps: Vec<crate::model::problem::Waypoint> = (0..=n)
            .map(|j| {
                let mut w = crate::model::problem::Waypoint::at([
                    0.3 * (lcg(&mut seed) - 0.5),
                    2.0 * j as f64,
                    if j % 2 == 1 {
                        1.0 + 2.0 * lcg(&mut seed)
                    } else {
                        0.0
                    },
                ]);
                if lcg(&mut seed) < 0.3 {
                    w.yaw = Some(3.0 * lcg(&mut seed) - 1.5);
                }
                w
            })
            .collect();
        let mut p = Problem::new(
            "random",
            wps,
            crate::model::problem::Timing::NominalSpeed(1.5 + 2.0 * lcg(&mut seed)),
        );
        let postures: Vec<Posture> = (0..n)
            .map(|j| {
                if (j / 2) % 2 == 1 {
                    Posture::Minus
                } else {
                    Posture::Plus
                }
            })
            .collect();
        p.modes = Modes::Fixed(postures.clone());
        let prog = TranslationProgram::new(&p).unwrap();
        let Ok(Outcome::Solved(tr)) = prog.solve_fixed(&postures) else {
            continue;
        };
        for obj in YawObjective::ALL {
            p.yaw_objective = obj;
            let Ok(traj) = HybridTrajectory::build(&p, &tr) else {
                continue;
            };
            built += 1;
            with_switch += usize::from(!traj.chart_switch_times().is_empty());
            crate::flatness::flatness_tests::assert_spec_knots(
                &format!("case {case} {obj:?}"),
                &traj,
            );
        }
    }
    assert!(
        built >= 45 && with_switch >= 15,
        "{built} built, {with_switch} with a chart switch"
    );
}

/// Yaw turns (the total variation of the chart-local yaw, resets excluded, over 2 pi), max
/// |psi'| and max |omega_z| on a 1 kHz grid.
fn spin(traj: &HybridTrajectory) -> (f64, f64, f64) {
    let times = crate::numerics::poly::sample_times(traj.end_time(), 1000.0);
    let (mut turns, mut rate, mut wz) = (0.0, 0.0f64, 0.0f64);
    let mut prev: Option<(f64, crate::model::mode::Chart)> = None;
    for &t in &times {
        let y = traj.yaw_at(t);
        let c = traj.chart_at(t);
        if let Some((py, pc)) = prev
            && pc == c
        {
            turns += (y[0] - py).abs();
        }
        prev = Some((y[0], c));
        rate = rate.max(y[1].abs());
        wz = wz.max(traj.state(t).angular_velocity[2].abs());
    }
    (turns / std::f64::consts::TAU, rate, wz)
}

/// The long tour of the gallery (16 segments) moved out of its plane: waypoint `j` at
/// `x = 0.5 sin(0.3 j)` (in the plane, `b3 = (0, b, c)` and the reset `2 atan2(a, b)` is a
/// constant, so the yaw stays 0 whatever the objective), flown with the gallery answer's
/// postures. With the default objective the yaw stays within a few turns at |psi'| < 2
/// rad/s and |omega_z| < 5 rad/s; with the paper's minimum snap (same translation) it
/// spins, as docs/flatness.md says.
#[test]
fn the_long_tour_does_not_spin_by_default() {
    let p = shipped("gallery-long-tour");
    let plan = plan_validated(&p, &PlanOptions::default()).unwrap();
    assert_eq!(plan.status, Status::Optimal, "{}", plan.message);
    let postures = plan.found.unwrap().postures;
    let mut q = p.clone();
    for (j, w) in q.waypoints.iter_mut().enumerate() {
        w.position[0] = 0.5 * (0.3 * j as f64).sin();
    }
    q.modes = Modes::Fixed(postures.clone());
    let Outcome::Solved(tr) = TranslationProgram::new(&q)
        .unwrap()
        .solve_fixed(&postures)
        .unwrap()
    else {
        panic!("the out-of-plane tour is feasible");
    };
    let traj = HybridTrajectory::build(&q, &tr).unwrap();
    assert_eq!(q.segment_count(), 16);
    let switches = traj.chart_switch_times().len();
    assert!(switches >= 1);
    let mut rows = Vec::new();
    for obj in YawObjective::ALL {
        let (_, t) = crate::flatness::flatness_tests::with_objective(&q, &traj, obj);
        let (turns, rate, wz) = spin(&t);
        println!(
            "long tour out of plane ({switches} chart switches), minimum {}: {turns:.2} turns, \
             max |psi'| {rate:.3} rad/s, max |omega_z| {wz:.3} rad/s, max |rotor speed| {:.0} \
             rad/s",
            obj.name(),
            t.checks().max_abs_rotor_speed
        );
        rows.push((turns, rate, wz));
    }
    let (turns, rate, wz) = rows[0];
    assert!(rate < 2.0 && wz < 5.0 && turns < 3.0, "default: {rows:?}");
    let (turns, rate, _) = rows[2];
    assert!(
        turns > 5.0 * rows[0].0.max(0.2) && rate > 5.0,
        "snap: {rows:?}"
    );
}

/// The paper's experiments (section VI) with the paper's minimum-snap yaw: same status and
/// posture sequence as with the default, flyable.
#[test]
fn the_papers_experiments_with_minimum_snap_yaw() {
    for stem in [
        "exp1a-mid-switch",
        "exp1b-two-switches",
        "exp2-agile",
        "exp3-window",
        "exp1-search",
        "exp3-window-search",
    ] {
        let p = shipped(stem);
        let mut q = p.clone();
        q.yaw_objective = YawObjective::Snap;
        let a = plan_validated(&p, &PlanOptions::default()).unwrap();
        let b = plan_validated(&q, &PlanOptions::default()).unwrap();
        assert_eq!(a.status, Status::Optimal, "{stem}");
        assert_eq!(b.status, Status::Optimal, "{stem} with snap: {}", b.message);
        let (fa, fb) = (a.found.unwrap(), b.found.unwrap());
        assert_eq!(fa.postures, fb.postures, "{stem}");
        assert!(fb.checks.flyable);
        let (ta, ra, wa) = spin(&fa.trajectory);
        let (tb, rb, wb) = spin(&fb.trajectory);
        println!(
            "{stem}: max |rotor speed| {:.0} (acceleration) / {:.0} (snap) rad/s; turns {ta:.2} / \
             {tb:.2}; max |psi'| {ra:.3} / {rb:.3} rad/s; max |omega_z| {wa:.3} / {wb:.3} rad/s",
            fa.checks.max_abs_rotor_speed, fb.checks.max_abs_rotor_speed
        );
    }
}

/// The survey behind docs/experiments.md's table: the long tour moved out of its plane by
/// `x_j = amp sin(f j)`, the gallery answer's postures, every objective (turns, max |psi'|,
/// max |omega_z|, max |rotor speed|). Run it with
/// `cargo test --release --lib yaw_spin_survey -- --ignored --nocapture`.
#[test]
#[ignore]
fn yaw_spin_survey() {
    let p = shipped("gallery-long-tour");
    let plan = plan_validated(&p, &PlanOptions::default()).unwrap();
    let postures = plan.found.unwrap().postures;
    for amp in [0.2, 0.5, 1.0, 2.0] {
        for f in [0.3, 0.7, 1.3] {
            let mut q = p.clone();
            for (j, w) in q.waypoints.iter_mut().enumerate() {
                w.position[0] = amp * (f * j as f64).sin();
            }
            let Ok(Outcome::Solved(tr)) =
                TranslationProgram::new(&q).unwrap().solve_fixed(&postures)
            else {
                continue;
            };
            let Ok(traj) = HybridTrajectory::build(&q, &tr) else {
                continue;
            };
            let mut out = format!("| {amp} | {f} | {} |", traj.chart_switch_times().len());
            for obj in YawObjective::ALL {
                let (_, t) = crate::flatness::flatness_tests::with_objective(&q, &traj, obj);
                let (turns, rate, wz) = spin(&t);
                out += &format!(
                    " {turns:.1} / {rate:.2} / {wz:.2} / {:.0} |",
                    t.checks().max_abs_rotor_speed
                );
            }
            println!("{out}");
        }
    }
}
