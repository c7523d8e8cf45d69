//! Structure-exploiting solver of the node programs (issue 10): a primal-dual interior-point
//! method in the knot-derivative variables of the fast path, whose KKT matrix stays
//! block-tridiagonal over the knots (cones and corridor rows add one segment block each; the
//! three axes are coupled only through the cones and window planes), factorised in
//! O(segments) per iteration.
//!
//! - `problem`: the knot form (equalities eliminated exactly by a per-knot null space), and
//!   [`KnotFormCache`]: its per-segment blocks memoised across the nodes of a search.
//! - `kkt`: block-tridiagonal matrices and their block Cholesky factor.
//! - `cones`: Nesterov-Todd scalings and the Jordan algebra of the cones.
//! - `ipm`: the Mehrotra predictor-corrector iteration.
//! - `dual`: its Newton systems by the Woodbury identity around the equality KKT matrix
//!   (factorised once per node, split by axis), when the cones have few rows; with the
//!   axis split (no window plane) the iteration runs in the coordinates `a` of
//!   `z = z0 + Y a` (`dual::Reduced`), so an iteration costs only dense `rows x rows` work.
//! - `dense`: for a few segments with more cone rows than the Woodbury form takes, the
//!   iteration in the free coordinates of the snap rows' null space (dense `f x f` factors).
//!
//! [`solve`] accepts an answer only after verification: every constraint of the program by
//! [`crate::translation::conic::satisfies`] to [`VERIFY_TOL`] (stricter than Clarabel's
//! acceptance), and the cost within [`GAP_TOL`] of a dual bound evaluated exactly from the
//! final multipliers (`lambda` strictly inside the dual cone, the dual function computed by a
//! factorisation of `P`), and not below the equality-only optimum. It never claims
//! infeasibility: whatever it cannot verify (no convergence, infeasible programs, a
//! program shape it does not take, such as snap-continuity rows) is `None`, and the caller
//! falls back to Clarabel.

// Dense kernels on small blocks index several arrays in one loop, and the `!(x > y)` tests
// are meant to fail on NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

mod cones;
mod dense;
pub(crate) mod dual;
mod ipm;
mod kkt;
pub(crate) mod problem;

use crate::translation::conic::{self, ConicProgram, satisfies};
use crate::translation::minsnap::hermite_segment;
pub(crate) use problem::KnotFormCache;
use problem::NodeProgram;

/// Feasibility tolerance of an accepted answer (relative, as in `conic::satisfies`).
pub(crate) const VERIFY_TOL: f64 = 1e-8;

/// Largest relative distance of the accepted cost from the dual bound.
pub(crate) const GAP_TOL: f64 = 5e-8;

/// A verified optimum.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct IpmAnswer {
    /// SI monomial coefficients `[segment][axis]`.
    pub coeffs: Vec<[[f64; 8]; 3]>,
    /// Snap cost J (SI) of `coeffs`.
    pub cost: f64,
    /// A lower bound on the optimum from the dual multipliers (SI).
    pub lower_bound: f64,
    /// Interior-point iterations.
    pub iterations: usize,
}

/// Largest relative distance of the cost from the dual bound in the rescue
/// ([`solve_rescue`]): Clarabel's own acceptance tolerance.
pub(crate) const RESCUE_GAP_TOL: f64 = 1e-6;

/// Solves a node program; `None` when the answer cannot be verified (see the module doc).
#[cfg(test)]
pub(crate) fn solve(p: &ConicProgram) -> Option<IpmAnswer> {
    solve_cached(p, None)
}

/// [`solve`], assembling the knot form with the pieces of `cache` (the same answer, bit
/// for bit: see [`KnotFormCache`]).
pub(crate) fn solve_cached(p: &ConicProgram, cache: Option<&KnotFormCache>) -> Option<IpmAnswer> {
    solve_set(p, ipm::Settings::FIRST, GAP_TOL, cache)
}

/// The rescue after every Clarabel attempt failed: `ipm::Settings::RESCUE` (400
/// iterations, no stall exit, centring at least 0.05, 0.9 of the step to the boundary),
/// verified as [`solve`] with the gap tolerance [`RESCUE_GAP_TOL`].
/// When that fails, `ipm::Settings::RESCUE_SLOW` (1500 iterations, centring at least
/// 0.3, 0.7 of the step).
pub(crate) fn solve_rescue(p: &ConicProgram) -> Option<IpmAnswer> {
    solve_set(p, ipm::Settings::RESCUE, RESCUE_GAP_TOL, None)
        .or_else(|| solve_set(p, ipm::Settings::RESCUE_SLOW, RESCUE_GAP_TOL, None))
}

fn solve_set(
    p: &ConicProgram,
    set: ipm::Settings,
    gap_tol: f64,
    cache: Option<&KnotFormCache>,
) -> Option<IpmAnswer> {
    let prog = NodeProgram::new_cached(p, cache)?;
    let point = ipm::solve(&prog, set)?;
    let knots = prog.knot_values(&point.z);
    let coeffs: Vec<[[f64; 8]; 3]> = (0..p.durations.len())
        .map(|j| {
            std::array::from_fn(|a| hermite_segment(knots[j][a], knots[j + 1][a], p.durations[j]))
        })
        .collect();
    if coeffs.iter().flatten().flatten().any(|c| !c.is_finite()) {
        return None;
    }
    if !satisfies(p, &coeffs, VERIFY_TOL) {
        return None;
    }
    let cost = conic::program_cost(p, &coeffs);
    let lower_bound = dual_bound(&prog, &point.lam, point.eq.as_ref())? / prog.to_cost;
    let tol = gap_tol * cost.abs().max(p.cost_hint) + 1e-12;
    let ok = cost.is_finite()
        && lower_bound <= cost + tol
        && cost - lower_bound <= tol
        && cost >= p.cost_hint - tol;
    ok.then_some(IpmAnswer {
        coeffs,
        cost,
        lower_bound,
        iterations: point.iterations,
    })
}

/// The dual function at `lambda` (scaled objective): `min_z 1/2 z'Pz + q'z + c0 +
/// lambda'(G z - h) = c0 - h'lambda - 1/2 r' P^-1 r`, `r = q + G'lambda`; a lower bound on
/// the optimum for `lambda` in the dual cone (the cones are self-dual). `None` when
/// `lambda` is not strictly inside or `P` cannot be factorised. `eq`: a factor of the same
/// matrix when there is one.
pub(crate) fn dual_bound(
    prog: &NodeProgram,
    lam: &[f64],
    eq: Option<&dual::EqSolver>,
) -> Option<f64> {
    for c in &prog.cons {
        if !(cones::min_eig(&lam[c.row..c.row + c.dim]) >= 0.0) {
            return None;
        }
    }
    let mut r = prog.q.clone();
    prog.add_gt(lam, &mut r);
    let mut w = r.clone();
    match eq {
        Some(eq) => eq.solve(&mut w),
        None => {
            let mut lu = kkt::BlockLu::new(&prog.p);
            if !lu.factor(&prog.p) {
                return None;
            }
            lu.solve(&mut w);
        }
    }
    let hl: f64 = prog
        .cons
        .iter()
        .map(|c| (0..c.dim).map(|i| c.h[i] * lam[c.row + i]).sum::<f64>())
        .sum();
    let rw: f64 = r.iter().zip(&w).map(|(a, b)| a * b).sum();
    let g = prog.c0 - hl - 0.5 * rw;
    g.is_finite().then_some(g)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::translation::conic::{self, BoxSample, ConeSample};

    /// A zig-zag of `n` segments (hover ends) with `cones` tight cones spread over the
    /// segments' interiors, and a corridor sample when `boxed`.
    pub(crate) fn program(n: usize, cones: usize, boxed: bool) -> ConicProgram {
        let mut knots = Vec::new();
        for k in 0..=n {
            let a = k as f64 * 0.9;
            let pos = [2.0 * a.cos(), 2.0 * a.sin(), 1.0 + 0.2 * k as f64];
            let end = (k == 0 || k == n).then_some([0.0; 3]);
            knots.push([Some(pos), end, end, end]);
        }
        let durations: Vec<f64> = (0..n)
            .map(|j| 0.6 + 0.8 * ((j * 7 % 5) as f64 / 4.0))
            .collect();
        let cones = (0..cones)
            .map(|i| {
                let segment = i % n;
                let frac = 0.2 + 0.6 * ((i / n) as f64 + 0.5) / cones.div_ceil(n) as f64;
                ConeSample {
                    segment,
                    tau: durations[segment] * frac,
                    axis: [0.0, 0.0, 1.0],
                    eta: 1.0,
                    cos_half_angle: 20f64.to_radians().cos(),
                }
            })
            .collect();
        let boxes = if boxed {
            vec![BoxSample {
                segment: 0,
                tau: 0.5 * durations[0],
                min: [-10.0, -10.0, 1.0],
                max: [10.0, 10.0, 1.15],
            }]
        } else {
            Vec::new()
        };
        ConicProgram {
            durations,
            gravity: 9.81,
            knots,
            velocity_planes: Vec::new(),
            boxes,
            cones,
            cost_hint: 0.0,
        }
    }

    /// The knot-form cache gives the program assembled without it, bit for bit, in any
    /// order of the node programs: zig-zags with free fall at varying knots (a search's
    /// nodes: each knot's acceleration free or fixed), corridor rows and cones, one cache
    /// shared by all of them, visited forwards and backwards; and it is used (at most four
    /// cost blocks per segment, far fewer entries than lookups).
    #[test]
    fn knot_form_cache_gives_the_uncached_program_bit_for_bit() {
        let n = 9;
        let variants: Vec<ConicProgram> = (0..24u32)
            .map(|v| {
                let mut p = program(n, 1 + (v as usize % 5), v % 3 == 0);
                for k in 1..n {
                    // A pseudo-random free-fall pattern per program.
                    if (v.wrapping_mul(2654435761) >> (k + 3)) & 1 == 1 {
                        p.knots[k][2] = Some([0.0, 0.0, -p.gravity]);
                    }
                }
                p.cost_hint = 0.0;
                p
            })
            .collect();
        let bits = |prog: &NodeProgram| format!("{prog:?}");
        let cache = KnotFormCache::new(&variants[0].durations).expect("cache");
        let mut order: Vec<usize> = (0..variants.len()).collect();
        order.extend((0..variants.len()).rev());
        let mut solved = 0;
        for &i in &order {
            let p = &variants[i];
            let plain = NodeProgram::new(p).expect("knot form");
            let cached = NodeProgram::new_cached(p, Some(&cache)).expect("cached knot form");
            assert_eq!(bits(&plain), bits(&cached), "program {i}");
            let (a, b) = (solve(p), solve_cached(p, Some(&cache)));
            assert_eq!(a, b, "answer of program {i}");
            solved += usize::from(a.is_some());
        }
        assert!(solved >= order.len() / 2, "{solved} answers");
        let (segments, snaps) = cache.entries();
        assert!(
            segments <= 4 * n && snaps <= 8 * (n - 1),
            "{segments} {snaps}"
        );
        assert!(
            segments < order.len() * n / 4,
            "the cache is used: {segments} entries"
        );
        // Programs of other durations are not served (assembled afresh, still equal).
        let mut other = variants[0].clone();
        other.durations[2] *= 1.5;
        let plain = NodeProgram::new(&other).expect("knot form");
        let cached = NodeProgram::new_cached(&other, Some(&cache)).expect("knot form");
        assert_eq!(bits(&plain), bits(&cached));
        assert_eq!(cache.entries(), (segments, snaps));
    }

    /// The new solver agrees with Clarabel on the bench-like programs, stage by stage.
    #[test]
    fn matches_clarabel_on_zigzag_programs() {
        for (n, c, boxed) in [(3, 1, false), (4, 4, true), (8, 16, false), (16, 4, true)] {
            let p = program(n, c, boxed);
            let prog = NodeProgram::new(&p).expect("knot form");
            let point = ipm::solve(&prog, ipm::Settings::FIRST).expect("converges");
            let ans = solve(&p)
                .unwrap_or_else(|| panic!("{n}/{c}: not verified after {} its", point.iterations));
            let conic::ConicOutcome::Solved(cc) = conic::solve(&p).unwrap() else {
                panic!("clarabel infeasible")
            };
            let cost = conic::program_cost(&p, &cc);
            assert!(
                (ans.cost - cost).abs() <= 1e-7 * cost,
                "{n}/{c}: {} vs {cost}",
                ans.cost
            );
        }
    }
    /// The monomial coefficients of the knot-form point `z`.
    fn coeffs_of(p: &ConicProgram, prog: &NodeProgram, z: &[f64]) -> Vec<[[f64; 8]; 3]> {
        let knots = prog.knot_values(z);
        (0..p.durations.len())
            .map(|j| {
                std::array::from_fn(|a| {
                    hermite_segment(knots[j][a], knots[j + 1][a], p.durations[j])
                })
            })
            .collect()
    }

    /// Two forms' points are the same optimum: cost to 1e-8, iterations within one.
    fn same_optimum(
        p: &ConicProgram,
        prog: &NodeProgram,
        a: &ipm::IpmPoint,
        b: &ipm::IpmPoint,
        what: &str,
    ) {
        let cost = |z: &[f64]| conic::program_cost(p, &coeffs_of(p, prog, z));
        let (ca, cb) = (cost(&a.z), cost(&b.z));
        assert!((ca - cb).abs() <= 1e-8 * cb, "{what}: {ca} vs {cb}");
        assert!(
            a.iterations.abs_diff(b.iterations) <= 1,
            "{what}: {} vs {} iterations",
            a.iterations,
            b.iterations
        );
    }

    /// The reduced Woodbury iteration (in `z = z0 + Y a`) and the banded one are the same
    /// method in exact arithmetic: the same optimum (cost to 1e-8) in the same number of
    /// iterations (up to one: rounding), on programs with cones, corridor rows and both;
    /// the costs differ by the stopping tolerance only (1e-9 relative gap).
    #[test]
    fn reduced_and_banded_iterations_agree() {
        let mut compared = 0;
        for (n, c, boxed) in [
            (3, 1, false),
            (4, 4, true),
            (6, 2, true),
            (8, 16, false),
            (16, 1, false),
            (16, 4, true),
        ] {
            let p = program(n, c, boxed);
            let prog = NodeProgram::new(&p).expect("knot form");
            let red = ipm::solve_as(&prog, ipm::Settings::FIRST, true).expect("reduced");
            let band = ipm::solve_as(&prog, ipm::Settings::FIRST, false).expect("banded");
            assert!(red.eq.is_some() && band.eq.is_none(), "{n}/{c}: forms");
            same_optimum(&p, &prog, &red, &band, &format!("{n}/{c}"));
            compared += 1;
        }
        assert_eq!(compared, 6);
    }
    /// The dense form (null space of the snap rows, see `dense`) and the banded form are
    /// the same method in exact arithmetic: the same optimum (cost to 1e-8) in the same
    /// number of iterations (up to one), on small programs with many cone rows, corridor
    /// rows and free-fall knots; and the dispatch takes the dense form where the banded one
    /// was used (4 segments, 16 cones: 64 rows over 5 knots), with a verified answer equal
    /// to Clarabel's (cost to 1e-7).
    #[test]
    fn dense_and_banded_iterations_agree() {
        let wide = |mut p: ConicProgram, deg: f64| {
            for c in &mut p.cones {
                c.cos_half_angle = deg.to_radians().cos();
            }
            p
        };
        let mut compared = 0;
        for (n, c, boxed, deg, fall) in [
            (2, 4, false, 50.0, false),
            (3, 8, true, 50.0, false),
            (4, 16, false, 50.0, false),
            (4, 16, true, 60.0, true),
            (4, 8, false, 50.0, true),
        ] {
            let mut p = wide(program(n, c, boxed), deg);
            if fall {
                p.knots[2][2] = Some([0.0, 0.0, -p.gravity]);
            }
            let prog = NodeProgram::new(&p).expect("knot form");
            assert!(dense::free_count(&prog) <= dense::DENSE_MAX_FREE, "{n}/{c}");
            let band = ipm::solve_as(&prog, ipm::Settings::FIRST, false);
            let dense = ipm::solve_dense(&prog, ipm::Settings::FIRST);
            let (Some(band), Some(dense)) = (band.as_ref(), dense.as_ref()) else {
                // Infeasible (or not converged) for both forms alike.
                assert_eq!(band.is_some(), dense.is_some(), "{n}/{c}: forms disagree");
                println!("{n}/{c}: no point");
                continue;
            };
            assert!(
                satisfies(&p, &coeffs_of(&p, &prog, &dense.z), 1e-7),
                "{n}/{c}"
            );
            same_optimum(&p, &prog, dense, band, &format!("{n}/{c}"));
            compared += 1;
        }
        assert!(compared >= 4, "{compared} compared");
        // The dispatch: 4 segments, 16 cones go to the dense form, verified, = Clarabel.
        let p = wide(program(4, 16, false), 50.0);
        let prog = NodeProgram::new(&p).expect("knot form");
        assert!(prog.rows > 12 * prog.p.nb.len(), "beyond the Woodbury form");
        let point = ipm::solve(&prog, ipm::Settings::FIRST).expect("converges");
        let dense = ipm::solve_dense(&prog, ipm::Settings::FIRST).expect("dense");
        assert_eq!(point.z, dense.z, "the dispatch takes the dense form");
        let ans = solve(&p).expect("verified");
        let conic::ConicOutcome::Solved(cc) = conic::solve(&p).unwrap() else {
            panic!("clarabel infeasible")
        };
        let cl = conic::program_cost(&p, &cc);
        assert!((ans.cost - cl).abs() <= 1e-7 * cl, "{} vs {cl}", ans.cost);
    }
}

#[cfg(test)]
pub(crate) mod timing {
    use super::tests::program;
    use super::*;

    /// Median microseconds of `f` over `reps` calls.
    pub(crate) fn median_us(reps: usize, mut f: impl FnMut()) -> f64 {
        let mut t: Vec<f64> = (0..reps)
            .map(|_| {
                let s = std::time::Instant::now();
                f();
                s.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[reps / 2]
    }

    /// `cargo test --release --lib banded_ipm::timing -- --ignored --nocapture`: iterations
    /// and medians against Clarabel (a development aid; the benchmark is
    /// `benches/translation.rs`).
    #[test]
    #[ignore]
    fn print_timings() {
        for n in [4, 8, 16, 32] {
            for c in [1, 4, 16] {
                let p = program(n, c, false);
                let its = solve(&p).map(|a| a.iterations);
                let ipm = median_us(21, || {
                    std::hint::black_box(solve(&p));
                });
                let cl = median_us(5, || {
                    std::hint::black_box(crate::translation::conic::solve(&p).ok());
                });
                let prog = NodeProgram::new(&p).unwrap();
                let setup = median_us(21, || {
                    std::hint::black_box(NodeProgram::new(&p));
                });
                let iter = median_us(21, || {
                    std::hint::black_box(ipm::solve(&prog, ipm::Settings::FIRST));
                });
                println!(
                    "n {n} cones {c}: its {its:?} ipm {ipm:.1} us (setup {setup:.1}, ipm::solve {iter:.1}) clarabel {cl:.1} us ratio {:.1}",
                    cl / ipm
                );
            }
        }
    }
}

#[cfg(test)]
mod profile {
    /// `perf record -g` target: `IPM_N=16 IPM_C=1 cargo test --release --lib
    /// banded_ipm::profile -- --ignored` (one node program solved repeatedly).
    #[test]
    #[ignore]
    fn profile_node() {
        let env = |k: &str, d: usize| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let mut p = super::tests::program(env("IPM_N", 16), env("IPM_C", 1), false);
        let mut q = p.clone();
        q.cones.clear();
        p.cost_hint = super::solve(&q).expect("equality-only").cost;
        let reps = env("IPM_REPS", 3000);
        let prog = super::NodeProgram::new(&p).unwrap();
        // IPM_WHAT: 0 the whole solve, 1 the knot form only, 2 the iteration only.
        let mut its = None;
        for _ in 0..reps {
            match env("IPM_WHAT", 0) {
                0 => its = std::hint::black_box(super::solve(&p)).map(|a| a.iterations),
                1 => drop(std::hint::black_box(super::NodeProgram::new(&p))),
                _ => drop(std::hint::black_box(super::ipm::solve(
                    &prog,
                    super::ipm::Settings::FIRST,
                ))),
            }
        }
        println!("its {its:?}");
    }
}
