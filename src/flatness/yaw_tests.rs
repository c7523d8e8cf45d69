//! The yaw pass: its program against an exact (rational) KKT solve for every objective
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
use crate::translation::{Outcome, TranslationProgram};
use num_bigint::BigInt;
use num_rational::BigRational;
use num_traits::{Signed, ToPrimitive, Zero};

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64)
}

// ---------------------------------------------------------------------------------------
// Exact reference

/// A rational number of arbitrary size: every `f64` input converts to one exactly.
type Q = BigRational;

fn rat(x: f64) -> Q {
    Q::from_float(x).expect("finite input")
}

fn int(n: f64) -> Q {
    rat(n) // falling factorials and small integers: exact in f64
}

/// One equality of the program in the monomial unknowns `a_{j,i}` (index `8 j + i`):
/// `sum coef a = rhs`, on derivative order `order` (units rad/s^order).
struct ExactRow {
    terms: Vec<(usize, Q)>,
    rhs: Q,
    order: usize,
}

/// `psi_j^(d)(tau) = sum_i f(i,d) tau^(i-d) a_{j,i}` at `tau = 0` or `tau = h_j` (`end`).
fn exact_derivative(h: &Q, j: usize, d: usize, end: bool) -> Vec<(usize, Q)> {
    (d..8)
        .filter(|&i| end || i == d)
        .map(|i| {
            let t = if end {
                num_traits::pow(h.clone(), i - d)
            } else {
                int(1.0)
            };
            (8 * j + i, int(falling(i, d)) * t)
        })
        .collect()
}

/// The equalities of the Settled details' "Yaw pass", written one by one in monomial
/// coefficients: `psi(0)` and derivatives 1..3 zero at the start, derivatives 1..3 zero at
/// the end and the end value where given, the value at each interior knot where given (the
/// right piece's, in its chart), and `right - left = offset` on derivatives 0..3 at every
/// interior knot (the reset at a chart switch, zero inside a chart) plus order 4 inside a
/// chart.
fn exact_rows(p: &YawProgram) -> Vec<ExactRow> {
    let n = p.durations.len();
    let h: Vec<Q> = p.durations.iter().map(|&x| rat(x)).collect();
    let mut rows = Vec::new();
    for d in 0..4 {
        let rhs = if d == 0 { rat(p.first) } else { int(0.0) };
        let terms = exact_derivative(&h[0], 0, d, false);
        rows.push(ExactRow {
            terms,
            rhs,
            order: d,
        });
    }
    for d in 1..4 {
        let terms = exact_derivative(&h[n - 1], n - 1, d, true);
        rows.push(ExactRow {
            terms,
            rhs: int(0.0),
            order: d,
        });
    }
    if let Some(v) = p.values[n] {
        let terms = exact_derivative(&h[n - 1], n - 1, 0, true);
        rows.push(ExactRow {
            terms,
            rhs: rat(v),
            order: 0,
        });
    }
    for k in 1..n {
        let top = if p.switch[k] { 4 } else { 5 };
        for d in 0..top {
            let mut terms = exact_derivative(&h[k], k, d, false);
            terms.extend(
                exact_derivative(&h[k - 1], k - 1, d, true)
                    .into_iter()
                    .map(|(v, c)| (v, -c)),
            );
            let rhs = rat(if d < 4 { p.offsets[k][d] } else { 0.0 });
            rows.push(ExactRow {
                terms,
                rhs,
                order: d,
            });
        }
        if let Some(v) = p.values[k] {
            let terms = exact_derivative(&h[k], k, 0, false);
            rows.push(ExactRow {
                terms,
                rhs: rat(v),
                order: 0,
            });
        }
    }
    rows
}

/// `G[i][l]` with `integral_0^h (psi^(K))^2 = sum_il G[i][l] a_i a_l`:
/// `f(i,K) f(l,K) h^e / e`, `e = i + l - 2K + 1`, for `i, l >= K` (zero otherwise).
fn exact_gram(h: &Q, order: usize) -> Vec<Vec<Q>> {
    (0..8)
        .map(|i| {
            (0..8)
                .map(|l| {
                    if i < order || l < order {
                        return int(0.0);
                    }
                    let e = i + l + 1 - 2 * order;
                    int(falling(i, order) * falling(l, order)) * num_traits::pow(h.clone(), e)
                        / int(e as f64)
                })
                .collect()
        })
        .collect()
}

/// `sum_j integral (psi_j^(K))^2` of monomial coefficients, exactly.
fn exact_cost_of(p: &YawProgram, c: &[Vec<Q>]) -> Q {
    let mut total = int(0.0);
    for (j, &h) in p.durations.iter().enumerate() {
        let g = exact_gram(&rat(h), p.order);
        for i in p.order..8 {
            for l in p.order..8 {
                total += &g[i][l] * &c[j][i] * &c[j][l];
            }
        }
    }
    total
}

fn exact_of(c: &[[f64; 8]]) -> Vec<Vec<Q>> {
    c.iter()
        .map(|c| c.iter().map(|&x| rat(x)).collect())
        .collect()
}

/// The cost of `f64` monomial coefficients, evaluated exactly (then rounded).
fn exact_cost(p: &YawProgram, c: &[[f64; 8]]) -> Q {
    exact_cost_of(p, &exact_of(c))
}

/// The exact solution of the yaw program.
pub(super) struct Exact {
    /// Per piece, the monomial coefficients `a_{j,i}`, exactly.
    pub(super) coeffs: Vec<Vec<Q>>,
    /// The optimal cost.
    pub(super) cost: Q,
    /// Dimension of the feasible set (of the null space of the equalities).
    pub(super) freedom: usize,
    /// Dimension of the directions of zero cost inside it: 0 iff the optimum is unique.
    pub(super) null: usize,
}

impl Exact {
    /// The coefficients rounded to the nearest `f64`.
    pub(super) fn rounded(&self) -> Vec<[f64; 8]> {
        self.coeffs
            .iter()
            .map(|c| std::array::from_fn(|i| c[i].to_f64().unwrap()))
            .collect()
    }
}

/// Gauss-Jordan elimination of `a` (rows of `cols + 1` entries, the last the right-hand
/// side) in exact arithmetic: returns the pivot column of every independent row (rows
/// reordered so that row `r` has pivot `pivots[r]`, normalised to 1 there and zero in every
/// other pivot column). Panics on an inconsistent system.
fn gauss_jordan(a: &mut [Vec<Q>], cols: usize) -> Vec<usize> {
    let m = a.len();
    let mut pivots = Vec::new();
    for c in 0..cols {
        let r = pivots.len();
        // the sparsest candidate row keeps the fill (and the numbers) small
        let Some(pr) = (r..m)
            .filter(|&i| !a[i][c].is_zero())
            .min_by_key(|&i| a[i].iter().filter(|x| !x.is_zero()).count())
        else {
            continue;
        };
        a.swap(r, pr);
        let inv = a[r][c].recip();
        for x in a[r].iter_mut().filter(|x| !x.is_zero()) {
            *x *= &inv;
        }
        let pivot_row = a[r].clone();
        let nonzero: Vec<usize> = (c..=cols).filter(|&k| !pivot_row[k].is_zero()).collect();
        for (i, row) in a.iter_mut().enumerate() {
            if i == r || row[c].is_zero() {
                continue;
            }
            let f = row[c].clone();
            for &k in &nonzero {
                row[k] -= &f * &pivot_row[k];
            }
        }
        pivots.push(c);
        if pivots.len() == m {
            break;
        }
    }
    for row in &a[pivots.len()..] {
        assert!(row[cols].is_zero(), "inconsistent equalities");
    }
    pivots
}

/// The solution of the square system `[M | b]` (rational entries) by fraction-free
/// (Bareiss) elimination on its rows cleared of denominators, with a common-denominator
/// back substitution (every division exact); `None` when `M` is singular.
fn bareiss_solve(m: &[Vec<Q>]) -> Option<Vec<Q>> {
    use num_integer::Integer;
    let n = m.len();
    let mut a: Vec<Vec<BigInt>> = m
        .iter()
        .map(|row| {
            let l = row.iter().fold(BigInt::from(1), |l, x| l.lcm(x.denom()));
            row.iter().map(|x| x.numer() * (&l / x.denom())).collect()
        })
        .collect();
    let mut prev = BigInt::from(1);
    for k in 0..n {
        let p = (k..n).find(|&i| !a[i][k].is_zero())?;
        a.swap(k, p);
        let (top, rest) = a.split_at_mut(k + 1);
        let pivot_row = &top[k];
        for row in rest.iter_mut() {
            for j in k + 1..=n {
                row[j] = (&pivot_row[k] * &row[j] - &row[k] * &pivot_row[j]) / &prev;
            }
            row[k] = BigInt::zero();
        }
        prev = a[k][k].clone();
    }
    // x_k = X_k / det with X_k integers (Cramer), det = a[n-1][n-1] up to sign
    let det = prev;
    let mut x: Vec<BigInt> = vec![BigInt::zero(); n];
    for k in (0..n).rev() {
        let mut s = &a[k][n] * &det;
        for j in k + 1..n {
            s -= &a[k][j] * &x[j];
        }
        x[k] = s / &a[k][k];
    }
    Some(x.into_iter().map(|v| Q::new(v, det.clone())).collect())
}

/// The yaw program solved in exact rational arithmetic, as an equality-constrained least
/// squares problem written independently of the planner: the equalities ([`exact_rows`]) in
/// monomial coefficients reduced by Gauss-Jordan to `a = a_p + Z y` (the free unknowns
/// `y`), then the reduced normal equations `Z^T G Z y = -Z^T G a_p` (`G` the exact Gram
/// matrices, [`exact_gram`]) solved by Gauss-Jordan again. Every step is exact; the rank of
/// `Z^T G Z` is the dimension of the feasible set less that of its directions of zero cost
/// (`G` is positive semidefinite: `z^T G z = 0` iff `G z = 0`), so the optimum is unique iff
/// the rank is full.
pub(super) fn exact_reference(p: &YawProgram) -> Exact {
    let n = p.durations.len();
    let nv = 8 * n;
    let rows = exact_rows(p);
    let mut a: Vec<Vec<Q>> = rows
        .iter()
        .map(|r| {
            let mut v = vec![int(0.0); nv + 1];
            for (c, x) in &r.terms {
                v[*c] += x;
            }
            v[nv] = r.rhs.clone();
            v
        })
        .collect();
    let pivots = gauss_jordan(&mut a, nv);
    let free: Vec<usize> = (0..nv).filter(|c| !pivots.contains(c)).collect();
    let nf = free.len();
    // a_v = base[v] + sum_f z[v][f] y_f
    let mut base = vec![int(0.0); nv];
    let mut z = vec![vec![int(0.0); nf]; nv];
    for (r, &c) in pivots.iter().enumerate() {
        base[c] = a[r][nv].clone();
        for (f, &v) in free.iter().enumerate() {
            z[c][f] = -a[r][v].clone();
        }
    }
    for (f, &v) in free.iter().enumerate() {
        z[v][f] = int(1.0);
    }
    // reduced system [Z^T G Z | -Z^T G a_p], piece by piece (G is block diagonal)
    let mut m = vec![vec![int(0.0); nf + 1]; nf];
    for j in 0..n {
        let g = exact_gram(&rat(p.durations[j]), p.order);
        for i in p.order..8 {
            let (mut gz, mut gb) = (vec![int(0.0); nf], int(0.0));
            for l in p.order..8 {
                let v = 8 * j + l;
                if !base[v].is_zero() {
                    gb += &g[i][l] * &base[v];
                }
                for f in 0..nf {
                    if !z[v][f].is_zero() {
                        gz[f] += &g[i][l] * &z[v][f];
                    }
                }
            }
            let v = 8 * j + i;
            for f in 0..nf {
                if z[v][f].is_zero() {
                    continue;
                }
                for g2 in 0..nf {
                    if !gz[g2].is_zero() {
                        m[f][g2] += &z[v][f] * &gz[g2];
                    }
                }
                m[f][nf] -= &z[v][f] * &gb;
            }
        }
    }
    let (y, null) = match bareiss_solve(&m) {
        Some(y) => (y, 0),
        None => {
            // singular: the rank (and a solution, if any) by Gauss-Jordan
            let reduced_pivots = gauss_jordan(&mut m, nf);
            let mut y = vec![int(0.0); nf];
            for (r, &c) in reduced_pivots.iter().enumerate() {
                y[c] = m[r][nf].clone();
            }
            (y, nf - reduced_pivots.len())
        }
    };
    let coeffs: Vec<Vec<Q>> = (0..n)
        .map(|j| {
            (0..8)
                .map(|i| {
                    let v = 8 * j + i;
                    let mut x = base[v].clone();
                    for f in 0..nf {
                        if !z[v][f].is_zero() {
                            x += &z[v][f] * &y[f];
                        }
                    }
                    x
                })
                .collect()
        })
        .collect();
    let cost = exact_cost_of(p, &coeffs);
    Exact {
        coeffs,
        cost,
        freedom: nf,
        null,
    }
}

/// `x` rounded to a `bits`-bit mantissa.
fn short_mantissa(x: f64, bits: i32) -> f64 {
    let scale = (bits - 1 - x.log2().floor() as i32) as f64;
    (x * scale.exp2()).round() / scale.exp2()
}

/// A random yaw program for the exact reference: 3..=7 pieces of 0.2..2 s, one of about
/// 1e-3 s and one of about 1e-6 s (each next to a 2 s piece), chart switches at random
/// interior knots (at least one, often at a short piece), random offsets and values (never
/// at both ends of a short piece). Durations have 12-bit mantissas (1e-6 s is
/// 1.0000076e-6 s): the exact solve's numbers grow with the durations' bits, and
/// the solve in double precision does not see the difference (every product of durations
/// still rounds).
fn exact_program(seed: &mut u64, order: usize) -> YawProgram {
    let n = 3 + (lcg(seed) * 5.0) as usize;
    let mut durations: Vec<f64> = (0..n)
        .map(|_| short_mantissa(0.2 + 1.8 * lcg(seed), 12))
        .collect();
    let place = |seed: &mut u64, durations: &mut Vec<f64>, h: f64| {
        let j = (lcg(seed) * n as f64) as usize;
        durations[j] = short_mantissa(h, 12);
        let k = if j == 0 || (j + 1 < n && lcg(seed) < 0.5) {
            j + 1
        } else {
            j - 1
        };
        if durations[k] > 0.1 {
            durations[k] = 2.0;
        }
    };
    place(seed, &mut durations, 1e-3);
    place(seed, &mut durations, 1e-6);
    let mut values = vec![None; n + 1];
    let mut offsets = vec![[0.0; 4]; n + 1];
    let mut switch = vec![false; n + 1];
    let forced = 1 + (lcg(seed) * (n - 1) as f64) as usize;
    for k in 1..=n {
        if lcg(seed) < 0.3 {
            values[k] = Some(6.0 * lcg(seed) - 3.0);
        }
        let near_short = durations[k - 1] < 0.01 || (k < n && durations[k] < 0.01);
        let chance = if near_short { 0.6 } else { 0.3 };
        if k < n && (k == forced || lcg(seed) < chance) {
            switch[k] = true;
            offsets[k] = [
                6.0 * lcg(seed) - 3.0,
                4.0 * lcg(seed) - 2.0,
                10.0 * lcg(seed) - 5.0,
                40.0 * lcg(seed) - 20.0,
            ];
        }
    }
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

/// Largest |difference| between `a` and the exact solution `e` (rounded) of the derivatives
/// 0..4 at both sides of every knot, relative to the larger of the largest |derivative| of
/// that order at the knots of `e` (at least 1, SI) and the size of the terms of its
/// evaluation there (what double precision can resolve): `(at knots of a piece shorter than
/// 0.01 s, at the other knots)`.
fn knot_difference(p: &YawProgram, a: &[[f64; 8]], e: &[[f64; 8]]) -> (f64, f64) {
    let h = &p.durations;
    let mut scale = [1.0f64; 5];
    for (c, &h) in e.iter().zip(h) {
        for d in 0..5 {
            for tau in [0.0, h] {
                scale[d] = scale[d].max(eval_derivative(c, d, tau).abs());
            }
        }
    }
    let (mut near, mut far) = (0.0f64, 0.0f64);
    for j in 0..h.len() {
        let short = |k: usize| k < h.len() && h[k] < 0.01;
        for (tau, knot) in [(0.0, j), (h[j], j + 1)] {
            let touches = short(j) || (knot > 0 && short(knot - 1)) || short(knot);
            for d in 0..5 {
                let size = scale[d].max(term_size(&e[j], d, tau));
                let x =
                    (eval_derivative(&a[j], d, tau) - eval_derivative(&e[j], d, tau)).abs() / size;
                if touches {
                    near = near.max(x);
                } else {
                    far = far.max(x);
                }
            }
        }
    }
    (near, far)
}

/// The program's equalities ([`exact_rows`]) evaluated exactly on `f64` monomial
/// coefficients: the largest |residual|, in the row's own units (rad/s^d for order d),
/// relative to the larger of the size of its terms (the sum of their absolute values, and
/// the right-hand side's: what the coefficients' rounding can resolve) and the largest
/// |derivative| of that order at the knots (at least 1, SI).
pub(super) fn equality_residual(p: &YawProgram, c: &[[f64; 8]]) -> f64 {
    let mut scale = [1.0f64; 5];
    for (c, &h) in c.iter().zip(&p.durations) {
        for d in 0..5 {
            for tau in [0.0, h] {
                scale[d] = scale[d].max(eval_derivative(c, d, tau).abs());
            }
        }
    }
    let x = exact_of(c);
    exact_rows(p)
        .iter()
        .map(|r| {
            let (mut s, mut mag) = (-r.rhs.clone(), r.rhs.abs());
            for (v, k) in &r.terms {
                let t = k * &x[v / 8][v % 8];
                mag += t.abs();
                s += t;
            }
            s.abs().to_f64().unwrap() / mag.to_f64().unwrap().max(scale[r.order])
        })
        .fold(0.0, f64::max)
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

/// Relative cost difference from the exact optimum allowed to the planner. Rounding the exact
/// optimum's coefficients to double precision alone moves its cost by up to about 1e-14
/// (measured on these programs); the cost is stationary at the optimum on the feasible set,
/// so an error `e` in the coefficients moves it by `e^2` plus the multipliers times the
/// equality residuals (1e-9 at most, verified by the planner and below).
const COST_TOL: f64 = 1e-9;

/// Derivatives 0..4 at knots that touch no piece shorter than 0.01 s ([`knot_difference`]).
const FAR_TOL: f64 = 1e-8;

/// Derivatives 0..4 at knots of a piece shorter than 0.01 s ([`knot_difference`]). The
/// planner met it only once programs with chained knots were assembled, solved and
/// converted back in double-double: with the double-precision assembly, seed 77 (minimum
/// acceleration, a 1e-3 s and a 1e-6 s piece next to 2 s ones, chart switches) missed by up
/// to 1.6 here, 5e-5 away from short pieces and 2.2e-4 relative on the cost, while the
/// exact optimum moves by 1e-16 when any input moves by one unit in the last place
/// (`the_exact_optimum_is_insensitive_to_its_data`). See docs/flatness.md.
const NEAR_TOL: f64 = 1e-8;

/// The planner's yaw against the exact solve on `count` programs of [`exact_program`] per
/// objective: the exact optimum is unique, the planner's yaw meets every equality to 1e-9
/// relative (evaluated exactly), its cost is the exact optimum's to [`COST_TOL`] relative and
/// its derivatives at the knots are the exact ones to [`FAR_TOL`] away from short pieces and
/// [`NEAR_TOL`] at them. Prints the worst of each per objective.
fn compare_with_the_exact_solve(seed: u64, count: usize) {
    let mut seed = std::env::var("YS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(seed);
    for obj in YawObjective::ALL {
        let mut worst = [0.0f64; 5];
        let mut attempts = [0usize; 4];
        for case in 0..count {
            let p = exact_program(&mut seed, obj.order());
            let label = format!("{obj:?} case {case} ({p:?})");
            let exact = exact_reference(&p);
            // unique: no direction of zero cost on the feasible set
            assert_eq!(exact.null, 0, "{label}");
            assert!(exact.freedom > 0, "{label}");
            let e = exact.rounded();
            // the oracle itself, rounded: equalities to rounding
            let own = equality_residual(&p, &e);
            assert!(own < 1e-13, "{label}: exact solution rounded: {own:e}");
            let sol = solve(&p).unwrap_or_else(|err| panic!("{label}: {err}"));
            attempts[sol.attempt as usize] += 1;
            let eq = equality_residual(&p, &sol.coeffs);
            assert!(eq < 1e-9, "{label}: equalities to {eq:e}");
            let dc = if exact.cost.is_zero() {
                exact_cost(&p, &sol.coeffs).to_f64().unwrap()
            } else {
                ((exact_cost(&p, &sol.coeffs) - &exact.cost) / &exact.cost)
                    .to_f64()
                    .unwrap()
            };
            let (n, f) = knot_difference(&p, &sol.coeffs, &e);
            assert!(dc.abs() < COST_TOL, "{label}: cost off by {dc:e} relative");
            assert!(f < FAR_TOL, "{label}: derivatives off by {f:e}");
            assert!(
                n < NEAR_TOL,
                "{label}: derivatives at short pieces off by {n:e}"
            );
            for (w, x) in worst.iter_mut().zip([dc.abs(), f, n, eq, own]) {
                *w = w.max(x);
            }
        }
        println!(
            "{}: {count} programs against the exact solve: cost to {:.1e} relative, \
             derivatives at knots to {:.1e} (at short pieces {:.1e}), equalities to {:.1e} \
             (the exact solution rounded: {:.1e}); attempts constant / fast / careful / \
             double-double {attempts:?}",
            obj.name(),
            worst[0],
            worst[1],
            worst[2],
            worst[3],
            worst[4]
        );
    }
}

/// For every objective, 10 random programs (3..7 pieces, one of 1e-3 s and one of 1e-6 s
/// next to 2 s pieces, chart switches) against the exact solve, to the targets
/// ([`COST_TOL`], [`FAR_TOL`], [`NEAR_TOL`]). Seed 77's acceleration case 6 (pieces of 1e-3
/// and 1e-6 s after a 1.6 s one, four switches) missed [`NEAR_TOL`] by 1.9e-3 with the
/// double-precision assembly. `YS=<seed>` runs another seed.
#[test]
fn yaw_program_matches_an_exact_kkt_solve_for_every_objective() {
    compare_with_the_exact_solve(77, 10);
}

/// The same on 30 programs per objective (seed 77's acceleration cases 17 and 24 were the
/// double-precision assembly's worst: cost 1.3e-6 and 2.2e-4 relative off); about a minute:
/// `cargo test --release --lib yaw_program_matches_the_exact -- --ignored --nocapture`.
#[test]
#[ignore]
fn yaw_program_matches_the_exact_kkt_solve_at_short_pieces() {
    compare_with_the_exact_solve(77, 30);
}

/// The exact optimum moves by about one rounding when a duration or a reset offset moves by
/// one unit in the last place (the program is well conditioned in its data: the planner's
/// larger errors at short pieces are its formulation's). Slow (full-mantissa durations):
/// `cargo test --release --lib the_exact_optimum_is -- --ignored --nocapture`.
#[test]
#[ignore]
fn the_exact_optimum_is_insensitive_to_its_data() {
    let mut seed = 77u64;
    let p = (0..7).map(|_| exact_program(&mut seed, 2)).last().unwrap();
    let e = exact_reference(&p).rounded();
    let ulp = |x: f64| f64::from_bits(x.to_bits() + 1);
    let n = p.durations.len();
    let mut moved = Vec::new();
    for j in 0..n {
        let mut q = p.clone();
        q.durations[j] = ulp(q.durations[j]);
        moved.push(q);
    }
    for k in (1..n).filter(|&k| p.switch[k]) {
        for d in 0..4 {
            let mut q = p.clone();
            q.offsets[k][d] = ulp(q.offsets[k][d]);
            moved.push(q);
        }
    }
    for q in moved {
        let (near, far) = knot_difference(&p, &exact_reference(&q).rounded(), &e);
        println!("{near:.1e} {far:.1e}");
        assert!(near < 1e-14 && far < 1e-14, "{q:?}");
    }
}
/// A random program of a planar trajectory: the resets move the value only (by `+-2 pi`),
/// and every given value is the level the yaw has reached there.
fn planar_program(seed: &mut u64, order: usize) -> YawProgram {
    let mut p = exact_program(seed, order);
    p.first = short_mantissa(p.first, 12);
    let n = p.durations.len();
    let mut level = p.first;
    for k in 1..=n {
        if k < n && p.switch[k] {
            // 2 pi to 20 bits, the first value to 12: every level is exact in double
            // precision, so the exact optimum is the constant (cost exactly 0)
            let sign = if lcg(seed) < 0.5 { -1.0 } else { 1.0 };
            p.offsets[k] = [
                sign * short_mantissa(std::f64::consts::TAU, 20),
                0.0,
                0.0,
                0.0,
            ];
            level += p.offsets[k][0];
        }
        if p.values[k].is_some() {
            p.values[k] = Some(level);
        }
    }
    p
}

/// On planar programs the solve takes the constant yaw (no linear solve), which equals the
/// exact solve; a value 0.5 rad off the level, or a reset derivative of 0.5 rad/s, makes it
/// solve the program instead, and the result still equals the exact solve (tolerances as in
/// `compare_with_the_exact_solve`) and differs from the constant (so the constant could not
/// be taken wrongly unnoticed).
#[test]
fn the_constant_yaw_of_planar_programs_matches_an_exact_kkt_solve() {
    let mut seed = 31u64;
    for obj in YawObjective::ALL {
        let mut moved = 0;
        for case in 0..12 {
            let p = planar_program(&mut seed, obj.order());
            let sol = solve(&p).unwrap();
            assert_eq!(sol.attempt, Attempt::Constant, "{obj:?} case {case}");
            let exact = exact_reference(&p);
            assert!(exact.cost.is_zero(), "{obj:?} case {case}: {p:?}");
            let (near, far) = knot_difference(&p, &sol.coeffs, &exact.rounded());
            assert!(
                near.max(far) < 1e-14,
                "{obj:?} case {case}: {near:e} {far:e}"
            );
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
            let e = exact_reference(&q).rounded();
            let (near, far) = knot_difference(&q, &s.coeffs, &e);
            assert!(
                near < NEAR_TOL && far < FAR_TOL,
                "{obj:?} case {case}: {near:e} {far:e} {:?} {q:?}",
                s.attempt
            );
            let (near, far) = knot_difference(&q, &sol.coeffs, &e);
            assert!(near.max(far) > 1e-3, "{obj:?} case {case}");
        }
        assert!(moved > 6, "{moved}");
    }
}

/// The exact reference must tell objectives apart and notice a wrong reset, or the
/// comparison above could not fail.
#[test]
fn the_exact_reference_distinguishes_objectives_and_resets() {
    let mut seed = 5u64;
    let p = exact_program(&mut seed, 2);
    let a = solve(&p).unwrap().coeffs;
    let mut q = p.clone();
    q.order = 4;
    assert!(max_difference(&p, &a, &exact_reference(&q).rounded()) > 1e-3);
    let mut r = p.clone();
    let k = (1..r.durations.len()).find(|&k| r.switch[k]).unwrap_or(1);
    r.switch[k] = true;
    r.offsets[k][1] += 0.5;
    assert!(max_difference(&p, &a, &exact_reference(&r).rounded()) > 1e-3);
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
