//! Fast path of the minimum-snap program (equalities only): unknowns are the free knot
//! derivatives (orders 0..3) of a piecewise degree-7 polynomial, the cost is block-banded
//! and one banded factorisation serves every axis. Used by the translational pass (x, y, z)
//! and by the yaw pass (one axis, with chart resets as knot offsets).
//!
//! Scaling: inside, time is measured in units of the mean segment duration `u`; a derivative
//! of order `d` is stored as `u^d x^(d)` and the snap cost as `u^7 J`. Everything public is SI.
//!
//! Hermite form (paper eq. 17 in knot-derivative coordinates): on `s in [0, 1]`, the degree-7
//! polynomial with `p^(d)(0) = a_d`, `p^(d)(1) = b_d` (d = 0..3) has monomial coefficients
//! `M^-1 [a; b]`; its snap cost is `[a; b]^T H01 [a; b]`, `H01 = M^-T Q M^-1` with
//! `Q_ik = i(i-1)(i-2)(i-3) k(k-1)(k-2)(k-3) / (i + k - 7)`. On a segment of duration `T`,
//! `p(s) = x(T s)`, `p^(d) = T^d x^(d)` and `int_0^T x''''^2 = T^-7 int_0^1 p''''^2`, so the
//! segment Hessian in physical derivatives is `H01_mn T^(d_m + d_n - 7)`.

use crate::numerics::poly::falling;
use nalgebra::SMatrix;
use std::sync::OnceLock;

type M4 = [[f64; 4]; 4];
type M8 = [[f64; 8]; 8];

/// Relative pivot tolerance of the block Cholesky factorisation (pivot over the unknown's
/// own diagonal entry).
const PIVOT_TOL: f64 = 1e-15;

struct Basis {
    /// Monomial coefficients on [0,1] from [a0..a3, b0..b3].
    minv: M8,
    /// Snap cost Hessian on [0,1] in [a; b].
    h01: M8,
    /// Snap at s = 0 and s = 1 as rows over [a; b].
    snap0: [f64; 8],
    snap1: [f64; 8],
}

fn basis() -> &'static Basis {
    static B: OnceLock<Basis> = OnceLock::new();
    B.get_or_init(|| {
        // M maps monomial coefficients to [p^(d)(0), p^(d)(1)].
        let mut m = SMatrix::<f64, 8, 8>::zeros();
        for d in 0..4 {
            m[(d, d)] = falling(d, d);
            for i in d..8 {
                m[(4 + d, i)] = falling(i, d);
            }
        }
        let mi = m
            .try_inverse()
            .expect("Hermite boundary matrix is invertible");
        let mut minv = [[0.0; 8]; 8];
        for i in 0..8 {
            for j in 0..8 {
                minv[i][j] = mi[(i, j)];
            }
        }
        let mut q = SMatrix::<f64, 8, 8>::zeros();
        for i in 4..8 {
            for k in 4..8 {
                q[(i, k)] = falling(i, 4) * falling(k, 4) / (i + k - 7) as f64;
            }
        }
        let h = mi.transpose() * q * mi;
        let mut h01 = [[0.0; 8]; 8];
        for i in 0..8 {
            for j in 0..8 {
                h01[i][j] = 0.5 * (h[(i, j)] + h[(j, i)]);
            }
        }
        let mut snap0 = [0.0; 8];
        let mut snap1 = [0.0; 8];
        for c in 0..8 {
            snap0[c] = 24.0 * minv[4][c];
            snap1[c] = (4..8).map(|i| falling(i, 4) * minv[i][c]).sum();
        }
        Basis {
            minv,
            h01,
            snap0,
            snap1,
        }
    })
}

/// Monomial coefficients (SI, local time) of the degree-7 polynomial on `[0, duration]` with
/// derivatives `d0` (orders 0..3) at tau = 0 and `d1` at tau = duration.
pub(crate) fn hermite_segment(d0: [f64; 4], d1: [f64; 4], duration: f64) -> [f64; 8] {
    // In normalised time, [a; b] = [a; Phi a] + [0; e] (e the cubic-Taylor defect): the
    // first part is the cubic with Taylor coefficients a_d / d!, the second has monomial
    // coefficients M^-1 [0; e]. On a short segment the coefficients of orders 4..7 are small
    // differences of the end values; through `e` they keep their relative accuracy.
    const INV_FACT: [f64; 4] = [1.0, 1.0, 0.5, 1.0 / 6.0];
    let b = basis();
    let t = duration;
    let tp = [1.0, t, t * t, t * t * t];
    let a: [f64; 4] = std::array::from_fn(|d| d0[d] * tp[d]);
    let bb: [f64; 4] = std::array::from_fn(|d| d1[d] * tp[d]);
    let e = taylor_defect(&a, &bb);
    let mut c = [0.0; 8];
    let mut ti = 1.0;
    for i in 0..8 {
        let mut s: f64 = (0..4).map(|d| b.minv[i][4 + d] * e[d]).sum();
        if i < 4 {
            s += a[i] * INV_FACT[i];
        }
        c[i] = s / ti;
        ti *= t;
    }
    c
}

/// The row of `p^(order)(s)` over the normalised Hermite data `[a0..a3, b0..b3]`
/// (`a_d = p^(d)(0)`, `b_d = p^(d)(1)` on `s in [0, 1]`).
pub(crate) fn hermite_row(order: usize, s: f64) -> [f64; 8] {
    let b = basis();
    std::array::from_fn(|m| {
        (order..8)
            .map(|i| falling(i, order) * s.powi((i - order) as i32) * b.minv[i][m])
            .sum()
    })
}

/// A linear equality on the left-side knot derivatives of a [`KnotSystem`] (SI):
/// `sum coeff * x_axis^(order)(t_knot-) = rhs`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct KnotEquality {
    /// `(axis, knot, order, coeff)`.
    pub terms: Vec<(usize, usize, usize, f64)>,
    /// Right-hand side.
    pub rhs: f64,
}

/// Knot values per axis: `[axis][knot][d]`, the left-side derivative of order `d` (0..3, SI).
pub(crate) type AxesKnots = Vec<Vec<[f64; 4]>>;

/// The fixed equalities together with the extra rows of a constrained solve admit no solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Inconsistent;

/// Piecewise degree-7 minimum-snap in knot-derivative (Hermite) form.
///
/// Knot `k` carries derivatives of orders 0..=3. Each order is either *fixed* (a value per
/// solve) or *free* (an unknown). Between the left side (end of segment k-1) and the right
/// side (start of segment k) of a knot the derivatives may jump by a known *offset*
/// (right = left + offset; zero for translation, the yaw reset at a chart switch). The
/// values of a knot (fixed or solved) are its left-side values; segment k starts at
/// `value_k + offset_k` (also at knot 0) and ends at `value_{k+1}`.
///
/// At the optimum of [`KnotSystem::solve`] the snap (order 4) is continuous at an interior
/// knot where the *jerk* (order 3) is free: the jump of the snap multiplies the variation of
/// the jerk in the first variation (natural condition). Where the jerk is fixed, continuity
/// of the snap is not implied; impose it with [`KnotSystem::snap_continuity`] rows in
/// [`KnotSystem::solve_constrained`]. Such a row at knot k involves the knot values of k-1
/// and k+1, so it also breaks the natural condition at a free-jerk neighbour: impose the rows
/// at every interior knot as soon as one is needed.
#[derive(Clone, Debug)]
pub(crate) struct KnotSystem {
    /// Time unit (mean duration), s.
    unit: f64,
    /// Scaled durations.
    tau: Vec<f64>,
    fixed: Vec<[bool; 4]>,
    /// Per segment Hessian in scaled derivatives [start; end].
    hess: Vec<M8>,
    /// Block Cholesky factor of the masked system: diagonal factors L_k (lower) ...
    l: Vec<M4>,
    /// ... and W_k = L_k^-1 B_k (B_k the masked block (k, k+1)).
    w: Vec<M4>,
    /// Snap continuity at every interior knot, inside a banded KKT system.
    snap: Option<SnapKkt>,
    /// Durations differ by more than [`REFINE_RATIO`]: refine every solve (see
    /// [`KnotSystem::refine`]).
    refine: bool,
}

/// Ratio of the longest to the shortest duration above which solves are refined.
const REFINE_RATIO: f64 = 10.0;

/// At most this many refinement steps per solve.
const REFINE_STEPS: usize = 6;

/// Whether solves on these scaled durations are refined.
fn needs_refinement(tau: &[f64]) -> bool {
    let max = tau.iter().cloned().fold(0.0, f64::max);
    let min = tau.iter().cloned().fold(f64::INFINITY, f64::min);
    max > REFINE_RATIO * min
}

/// Cubic-Taylor defect of one segment in normalised derivatives: `e_d = b_d - sum_{m >= d}
/// a_m / (m - d)!` (`a_d = T^d x^(d)(0)`, `b_d = T^d x^(d)(T)`). Cubics have zero snap, so
/// the Hermite form depends on `[a; b]` only through `e`: the cost is `e^T H01_bb e`, the
/// snap is `snap_b . e`. Computed this way (rather than as `H01 [a; b]`, whose terms cancel
/// when the segment is short), the rounding errors are those of perturbing the knot values
/// by one ulp.
fn taylor_defect(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    const INV_FACT: [f64; 4] = [1.0, 1.0, 0.5, 1.0 / 6.0];
    let mut e = [0.0; 4];
    for d in 0..4 {
        let mut t = b[d];
        for m in d..4 {
            t -= a[m] * INV_FACT[m - d];
        }
        e[d] = t;
    }
    e
}

/// Scaled snap-continuity row at interior knot k: `sum cv[i] . v_{k-1+i} + sum co[i] .
/// o_{k-1+i} = 0` (v the left-side knot values, o the offsets, time unit u).
#[derive(Clone, Debug)]
struct SnapRow {
    cv: [[f64; 4]; 3],
    co: [[f64; 4]; 2],
    /// Every knot value the row touches is fixed: a constant, checked per solve.
    constant: bool,
}

/// The KKT system `[[A, C^T], [C, 0]]` of the snap-continuity rows C, ordered by knot
/// (slots 5k..5k+3: orders 0..3 of knot k, slot 5k+4: the multiplier of knot k), banded with
/// half-bandwidth 9 and factorised by band LU with partial pivoting.
#[derive(Clone, Debug)]
struct SnapKkt {
    rows: Vec<SnapRow>,
    lu: BandLu,
}

/// Band LU with partial pivoting (the scheme of LAPACK gbtrf/gbtrs: interchanges and
/// multipliers applied step by step).
#[derive(Clone, Debug)]
struct BandLu {
    n: usize,
    kl: usize,
    ku: usize,
    w: usize,
    a: Vec<f64>,
    piv: Vec<usize>,
}

impl BandLu {
    fn new(n: usize, kl: usize, ku: usize) -> BandLu {
        let w = 2 * kl + ku + 1;
        BandLu {
            n,
            kl,
            ku,
            w,
            a: vec![0.0; n * w],
            piv: vec![0; n],
        }
    }
    /// Storage of entry (i, j), `i - kl <= j <= i + kl + ku`.
    fn idx(&self, i: usize, j: usize) -> usize {
        i * self.w + (j + self.kl - i)
    }
    fn add(&mut self, i: usize, j: usize, v: f64) {
        let k = self.idx(i, j);
        self.a[k] += v;
    }
    fn factor(&mut self) -> Option<()> {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        let amax = self.a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let tol = 1e-13 * amax;
        for i in 0..n {
            let last = (i + kl).min(n - 1);
            let mut p = i;
            let mut best = self.a[self.idx(i, i)].abs();
            for r in (i + 1)..=last {
                let v = self.a[self.idx(r, i)].abs();
                if v > best {
                    best = v;
                    p = r;
                }
            }
            if !(best > tol) {
                return None;
            }
            self.piv[i] = p;
            let jmax = (i + kl + ku).min(n - 1);
            if p != i {
                for j in i..=jmax {
                    let (x, y) = (self.idx(i, j), self.idx(p, j));
                    self.a.swap(x, y);
                }
            }
            let d = self.a[self.idx(i, i)];
            // Row i's entries right of the pivot, (i, i+1..=jmax), are contiguous, and so
            // are row r's (r, i+1..=jmax): the elimination in slices (the same operations,
            // in the same order, as entry by entry).
            let len = jmax - i;
            let pivot_row = self.idx(i, i) + 1;
            for r in (i + 1)..=last {
                let ri = self.idx(r, i);
                let m = self.a[ri] / d;
                self.a[ri] = m;
                if m != 0.0 {
                    let (top, rest) = self.a.split_at_mut(ri + 1);
                    let src = &top[pivot_row..pivot_row + len];
                    for (x, &t) in rest[..len].iter_mut().zip(src) {
                        *x -= m * t;
                    }
                }
            }
        }
        Some(())
    }
    fn solve(&self, b: &mut [f64]) {
        let (n, kl, ku, w) = (self.n, self.kl, self.ku, self.w);
        // Entry (r, i) of the multipliers sits at r w + kl + i - r: stride w - 1 down a
        // column; row i right of the diagonal is contiguous (the same operations, in the
        // same order, as entry by entry).
        for i in 0..n {
            let p = self.piv[i];
            if p != i {
                b.swap(i, p);
            }
            let bi = b[i];
            let last = (i + kl).min(n - 1);
            let col = self.a[self.idx(i, i)..].iter().skip(w - 1).step_by(w - 1);
            for (x, &m) in b[i + 1..=last].iter_mut().zip(col) {
                *x -= m * bi;
            }
        }
        for i in (0..n).rev() {
            let end = (i + kl + ku).min(n - 1);
            let row = self.idx(i, i);
            let mut s = b[i];
            for (&u, &x) in self.a[row + 1..row + 1 + (end - i)]
                .iter()
                .zip(&b[i + 1..=end])
            {
                s -= u * x;
            }
            b[i] = s / self.a[row];
        }
    }
}

/// Per segment Hessians in scaled derivatives [start; end] for scaled durations `tau`.
pub(crate) fn segment_hessians(tau: &[f64]) -> Vec<M8> {
    let b = basis();
    tau.iter()
        .map(|&t| {
            // T^(d_m + d_n - 7) with d in 0..3: powers -7..=-1.
            let inv = 1.0 / t;
            let mut p = [0.0; 7]; // p[e] = T^-(7 - e), e = d_m + d_n
            p[6] = inv;
            for e in (0..6).rev() {
                p[e] = p[e + 1] * inv;
            }
            let mut h = [[0.0; 8]; 8];
            for i in 0..8 {
                for j in 0..8 {
                    h[i][j] = b.h01[i][j] * p[i % 4 + j % 4];
                }
            }
            h
        })
        .collect()
}

/// Cholesky factor of `a` (the Schur-updated diagonal block). The pivot test is relative to
/// `diag`, the diagonal of the unreduced block: the pivot of unknown `j` over its own
/// diagonal entry does not change when the unknowns are rescaled, so durations of very
/// different lengths (short segments next to long ones) do not trip it.
fn chol4(a: &M4, diag: [f64; 4]) -> Option<M4> {
    let mut l = [[0.0; 4]; 4];
    for j in 0..4 {
        let mut s = a[j][j];
        for k in 0..j {
            s -= l[j][k] * l[j][k];
        }
        if !(s > PIVOT_TOL * diag[j]) {
            return None;
        }
        let d = s.sqrt();
        l[j][j] = d;
        for i in (j + 1)..4 {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / d;
        }
    }
    Some(l)
}

/// Solves L y = b (L lower triangular).
fn fwd(l: &M4, b: [f64; 4]) -> [f64; 4] {
    let mut y = b;
    for i in 0..4 {
        for k in 0..i {
            y[i] -= l[i][k] * y[k];
        }
        y[i] /= l[i][i];
    }
    y
}

/// Solves L^T x = y.
fn bwd(l: &M4, y: [f64; 4]) -> [f64; 4] {
    let mut x = y;
    for i in (0..4).rev() {
        for k in (i + 1)..4 {
            x[i] -= l[k][i] * x[k];
        }
        x[i] /= l[i][i];
    }
    x
}

impl KnotSystem {
    /// `durations[j]` > 0 for each segment; `fixed[k][d]` tells whether order `d` at knot `k`
    /// is fixed (`durations.len() + 1` knots). Returns `None` when the free unknowns do not
    /// determine a unique optimum (singular reduced Hessian), or on malformed input.
    pub(crate) fn new(durations: &[f64], fixed: &[[bool; 4]]) -> Option<KnotSystem> {
        let n = durations.len();
        if n == 0 || fixed.len() != n + 1 || durations.iter().any(|&t| !(t > 0.0 && t.is_finite()))
        {
            return None;
        }
        let unit = durations.iter().sum::<f64>() / n as f64;
        let tau: Vec<f64> = durations.iter().map(|&t| t / unit).collect();
        let hess = segment_hessians(&tau);
        let mut sys = KnotSystem {
            unit,
            tau,
            fixed: fixed.to_vec(),
            hess,
            l: Vec::new(),
            w: Vec::new(),
            snap: None,
            refine: false,
        };
        sys.refine = needs_refinement(&sys.tau);
        sys.factor()?;
        Some(sys)
    }

    /// Like [`KnotSystem::new`], with the snap also continuous at every interior knot
    /// (continuity of orders 0..4 on the left-side values; with offsets, right = left +
    /// offset for orders 0..3 and the snap continuous). The snap rows enter a banded KKT
    /// system (one factorisation, O(n)). A row whose knot values are all fixed is a constant,
    /// checked by [`KnotSystem::solve_constrained`] ([`KnotSystem::solve`] ignores it).
    /// Returns `None` when the KKT system is singular (e.g. dependent rows); the caller may
    /// then use [`KnotSystem::snap_continuity`] rows with a plain system instead.
    pub(crate) fn with_snap_continuity(
        durations: &[f64],
        fixed: &[[bool; 4]],
    ) -> Option<KnotSystem> {
        let n = durations.len();
        if n == 0 || fixed.len() != n + 1 || durations.iter().any(|&t| !(t > 0.0 && t.is_finite()))
        {
            return None;
        }
        // Reuse the Hessians of the plain system (its factorisation may fail here).
        let unit = durations.iter().sum::<f64>() / n as f64;
        let mut sys = KnotSystem {
            unit,
            tau: durations.iter().map(|&t| t / unit).collect(),
            fixed: fixed.to_vec(),
            hess: Vec::new(),
            l: Vec::new(),
            w: Vec::new(),
            snap: None,
            refine: false,
        };
        sys.refine = needs_refinement(&sys.tau);
        sys.hess = segment_hessians(&sys.tau);
        let rows = sys.snap_rows();
        let mut lu = sys.snap_kkt(&rows);
        lu.factor()?;
        sys.snap = Some(SnapKkt { rows, lu });
        Some(sys)
    }

    /// The snap-continuity rows at the interior knots (scaled by the shorter duration^4);
    /// a row is `constant` when all the knot values it touches are fixed.
    fn snap_rows(&self) -> Vec<SnapRow> {
        let n = self.tau.len();
        let fixed = &self.fixed;
        let b = basis();
        let mut rows = Vec::with_capacity(n.saturating_sub(1));
        for k in 1..n {
            let (t0, t1) = (self.tau[k - 1], self.tau[k]);
            let f = t0.min(t1).powi(4);
            let tp = |t: f64| [1.0, t, t * t, t * t * t];
            let (p0, p1) = (tp(t0), tp(t1));
            let mut r = SnapRow {
                cv: [[0.0; 4]; 3],
                co: [[0.0; 4]; 2],
                constant: true,
            };
            for d in 0..4 {
                // snap at the end of segment k-1 minus snap at the start of segment k
                let e_start = f * b.snap1[d] * p0[d] / t0.powi(4);
                let e_end = f * b.snap1[4 + d] * p0[d] / t0.powi(4);
                let s_start = f * b.snap0[d] * p1[d] / t1.powi(4);
                let s_end = f * b.snap0[4 + d] * p1[d] / t1.powi(4);
                r.cv[0][d] = e_start;
                r.cv[1][d] = e_end - s_start;
                r.cv[2][d] = -s_end;
                r.co[0][d] = e_start;
                r.co[1][d] = -s_start;
            }
            for i in 0..3 {
                for d in 0..4 {
                    if !fixed[k - 1 + i][d] && r.cv[i][d] != 0.0 {
                        r.constant = false;
                    }
                }
            }
            rows.push(r);
        }
        rows
    }

    /// The banded KKT matrix of the masked optimality system with one multiplier per knot
    /// (the snap row of an interior knot, else a unit placeholder), not yet factored.
    fn snap_kkt(&self, rows: &[SnapRow]) -> BandLu {
        let n = self.tau.len();
        let fixed = &self.fixed;
        let nn = 5 * (n + 1);
        let mut lu = BandLu::new(nn, 9, 9);
        for k in 0..=n {
            let a = self.diag_block(k);
            let scale = (0..4)
                .map(|i| a[i][i].abs())
                .fold(0.0, f64::max)
                .max(f64::MIN_POSITIVE);
            let fx = fixed[k];
            for i in 0..4 {
                for j in 0..4 {
                    let v = if fx[i] || fx[j] {
                        if i == j { scale } else { 0.0 }
                    } else {
                        a[i][j]
                    };
                    if v != 0.0 {
                        lu.add(5 * k + i, 5 * k + j, v);
                    }
                }
            }
            if k < n {
                for i in 0..4 {
                    for j in 0..4 {
                        if !fx[i] && !fixed[k + 1][j] {
                            let v = self.hess[k][i][4 + j];
                            lu.add(5 * k + i, 5 * (k + 1) + j, v);
                            lu.add(5 * (k + 1) + j, 5 * k + i, v);
                        }
                    }
                }
            }
            let lam = 5 * k + 4;
            if k == 0 || k == n || rows[k - 1].constant {
                lu.add(lam, lam, 1.0);
            } else {
                let r = &rows[k - 1];
                for i in 0..3 {
                    for d in 0..4 {
                        let kk = k - 1 + i;
                        if !fixed[kk][d] && r.cv[i][d] != 0.0 {
                            lu.add(lam, 5 * kk + d, r.cv[i][d]);
                            lu.add(5 * kk + d, lam, r.cv[i][d]);
                        }
                    }
                }
            }
        }
        lu
    }

    /// Free knot values solving the (masked) optimality system for scaled fixed values `v`
    /// and offsets `o`; checks the constant snap rows when `check`.
    fn base_solve(
        &self,
        v: &[[f64; 4]],
        o: &[[f64; 4]],
        check: bool,
    ) -> Result<Vec<[f64; 4]>, Inconsistent> {
        let mut z = self.rhs(v, o);
        let Some(kkt) = &self.snap else {
            self.banded_solve(&mut z);
            if self.refine {
                self.refine(v, o, None, &mut z);
            }
            return Ok(z);
        };
        let n = self.tau.len();
        let mut b = vec![0.0; 5 * (n + 1)];
        for k in 0..=n {
            b[5 * k..5 * k + 4].copy_from_slice(&z[k]);
        }
        for (i, r) in kkt.rows.iter().enumerate() {
            let k = i + 1;
            let mut c = 0.0;
            let mut mag = 0.0f64;
            for q in 0..3 {
                for d in 0..4 {
                    if self.fixed[k - 1 + q][d] {
                        let t = r.cv[q][d] * v[k - 1 + q][d];
                        c += t;
                        mag = mag.max(t.abs());
                    }
                }
            }
            for q in 0..2 {
                for d in 0..4 {
                    let t = r.co[q][d] * o[k - 1 + q][d];
                    c += t;
                    mag = mag.max(t.abs());
                }
            }
            if r.constant {
                if check && c.abs() > 1e-9 * mag.max(1.0) {
                    return Err(Inconsistent);
                }
            } else {
                b[5 * k + 4] = -c;
            }
        }
        kkt.lu.solve(&mut b);
        for k in 0..=n {
            z[k].copy_from_slice(&b[5 * k..5 * k + 4]);
            for d in 0..4 {
                if self.fixed[k][d] {
                    z[k][d] = 0.0;
                }
            }
        }
        Ok(z)
    }

    /// `y <- A^-1 y` on the free unknowns (with the snap rows: the KKT inverse with a zero
    /// right-hand side for the rows), for the Schur complement of extra rows.
    fn inverse_apply(&self, y: &mut [[f64; 4]]) {
        let Some(kkt) = &self.snap else {
            if self.refine {
                let rhs = y.to_vec();
                self.banded_solve(y);
                let zero = vec![[0.0; 4]; y.len()];
                self.refine(&zero, &zero, Some(&rhs), y);
            } else {
                self.banded_solve(y);
            }
            return;
        };
        let n = self.tau.len();
        let mut b = vec![0.0; 5 * (n + 1)];
        for k in 0..=n {
            b[5 * k..5 * k + 4].copy_from_slice(&y[k]);
        }
        kkt.lu.solve(&mut b);
        for k in 0..=n {
            y[k].copy_from_slice(&b[5 * k..5 * k + 4]);
        }
    }

    fn diag_block(&self, k: usize) -> M4 {
        let n = self.tau.len();
        let mut a = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                let mut s = 0.0;
                if k > 0 {
                    s += self.hess[k - 1][4 + i][4 + j];
                }
                if k < n {
                    s += self.hess[k][i][j];
                }
                a[i][j] = s;
            }
        }
        a
    }

    fn factor(&mut self) -> Option<()> {
        let n = self.tau.len();
        let mut l = Vec::with_capacity(n + 1);
        let mut w = Vec::with_capacity(n);
        let mut prev_w: Option<M4> = None;
        for k in 0..=n {
            let a = self.diag_block(k);
            let scale = (0..4)
                .map(|i| a[i][i].abs())
                .fold(0.0, f64::max)
                .max(f64::MIN_POSITIVE);
            let fx = self.fixed[k];
            let mut m = [[0.0; 4]; 4];
            for i in 0..4 {
                for j in 0..4 {
                    m[i][j] = if fx[i] || fx[j] {
                        if i == j { scale } else { 0.0 }
                    } else {
                        a[i][j]
                    };
                }
            }
            let diag = [m[0][0], m[1][1], m[2][2], m[3][3]];
            if let Some(wp) = prev_w {
                for i in 0..4 {
                    for j in 0..4 {
                        m[i][j] -= (0..4).map(|r| wp[r][i] * wp[r][j]).sum::<f64>();
                    }
                }
            }
            let lk = chol4(&m, diag)?;
            if k < n {
                // masked B_k = H_k[start, end] with fixed rows (knot k) / cols (knot k+1) zeroed.
                let fn1 = self.fixed[k + 1];
                let mut wk = [[0.0; 4]; 4];
                for j in 0..4 {
                    let mut col = [0.0; 4];
                    for i in 0..4 {
                        col[i] = if fx[i] || fn1[j] {
                            0.0
                        } else {
                            self.hess[k][i][4 + j]
                        };
                    }
                    let y = fwd(&lk, col);
                    for i in 0..4 {
                        wk[i][j] = y[i];
                    }
                }
                w.push(wk);
                prev_w = Some(wk);
            }
            l.push(lk);
        }
        self.l = l;
        self.w = w;
        Some(())
    }

    /// Solves the masked banded system in place (b: free rhs, zero at fixed entries).
    fn banded_solve(&self, b: &mut [[f64; 4]]) {
        let n = self.tau.len();
        // forward: y_0 = L0^-1 b0, y_k = L_k^-1 (b_k - W_{k-1}^T y_{k-1})
        for k in 0..=n {
            let mut r = b[k];
            if k > 0 {
                let wp = &self.w[k - 1];
                let yp = b[k - 1];
                for i in 0..4 {
                    r[i] -= (0..4).map(|q| wp[q][i] * yp[q]).sum::<f64>();
                }
            }
            b[k] = fwd(&self.l[k], r);
        }
        // backward: x_n = L_n^-T y_n, x_k = L_k^-T (y_k - W_k x_{k+1})
        for k in (0..=n).rev() {
            let mut r = b[k];
            if k < n {
                let wk = &self.w[k];
                let xn = b[k + 1];
                for i in 0..4 {
                    r[i] -= (0..4).map(|q| wk[i][q] * xn[q]).sum::<f64>();
                }
            }
            b[k] = bwd(&self.l[k], r);
        }
    }

    fn powers(&self) -> [f64; 4] {
        let u = self.unit;
        [1.0, u, u * u, u * u * u]
    }

    /// Scaled values with free entries zero; scaled offsets.
    fn scaled_inputs(
        &self,
        values: &[[f64; 4]],
        offsets: &[[f64; 4]],
    ) -> (Vec<[f64; 4]>, Vec<[f64; 4]>) {
        let up = self.powers();
        let n = self.tau.len();
        let mut v = vec![[0.0; 4]; n + 1];
        let mut o = vec![[0.0; 4]; n + 1];
        for k in 0..=n {
            for d in 0..4 {
                if self.fixed[k][d] {
                    v[k][d] = values.get(k).map_or(0.0, |x| x[d]) * up[d];
                }
                o[k][d] = offsets.get(k).map_or(0.0, |x| x[d]) * up[d];
            }
        }
        (v, o)
    }

    /// rhs of the masked system: minus the gradient/2 at (v_fixed, offsets), zero at fixed.
    fn rhs(&self, v: &[[f64; 4]], o: &[[f64; 4]]) -> Vec<[f64; 4]> {
        let n = self.tau.len();
        let mut g = vec![[0.0; 4]; n + 1];
        for j in 0..n {
            let h = &self.hess[j];
            let mut wv = [0.0; 8];
            for d in 0..4 {
                wv[d] = v[j][d] + o[j][d];
                wv[4 + d] = v[j + 1][d];
            }
            for i in 0..4 {
                g[j][i] += (0..8).map(|q| h[i][q] * wv[q]).sum::<f64>();
                g[j + 1][i] += (0..8).map(|q| h[4 + i][q] * wv[q]).sum::<f64>();
            }
        }
        for k in 0..=n {
            for d in 0..4 {
                g[k][d] = if self.fixed[k][d] { 0.0 } else { -g[k][d] };
            }
        }
        g
    }

    /// Normalised start and end derivatives of segment `j` (`T^d x^(d)`, scaled time) from
    /// scaled left-side values `x` and offsets `o`.
    fn segment_ends(&self, j: usize, x: &[[f64; 4]], o: &[[f64; 4]]) -> ([f64; 4], [f64; 4]) {
        let t = self.tau[j];
        let tp = [1.0, t, t * t, t * t * t];
        (
            std::array::from_fn(|d| (x[j][d] + o[j][d]) * tp[d]),
            std::array::from_fn(|d| x[j + 1][d] * tp[d]),
        )
    }

    /// `H01_bb e` and the segment's weight `T^-7` (scaled).
    fn defect_gradient(&self, j: usize, x: &[[f64; 4]], o: &[[f64; 4]]) -> ([f64; 4], [f64; 4]) {
        let hb = &basis().h01;
        let (a, b) = self.segment_ends(j, x, o);
        let e = taylor_defect(&a, &b);
        let ge = std::array::from_fn(|i| (0..4).map(|q| hb[4 + i][4 + q] * e[q]).sum::<f64>());
        (e, ge)
    }

    /// Half the gradient of the scaled cost (`A x + c` of the optimality system) at scaled
    /// left-side values `x` and offsets `o`, by the Taylor defects ([`taylor_defect`]).
    fn half_gradient(&self, x: &[[f64; 4]], o: &[[f64; 4]], g: &mut [[f64; 4]]) {
        const INV_FACT: [f64; 4] = [1.0, 1.0, 0.5, 1.0 / 6.0];
        for gk in g.iter_mut() {
            *gk = [0.0; 4];
        }
        for j in 0..self.tau.len() {
            let t = self.tau[j];
            let tp = [1.0, t, t * t, t * t * t];
            let w = t.powi(-7);
            let (_, ge) = self.defect_gradient(j, x, o);
            // d cost / d b_d = 2 w ge_d ; d cost / d a_m = -2 w sum_{d <= m} ge_d / (m - d)!
            for d in 0..4 {
                g[j + 1][d] += w * ge[d] * tp[d];
                let mut s = 0.0;
                for dd in 0..=d {
                    s += ge[dd] * INV_FACT[d - dd];
                }
                g[j][d] -= w * s * tp[d];
            }
        }
    }

    /// Iterative refinement of the free unknowns `z` of `A z = y - c(v, o)` (`y` zero when
    /// `None`): the residual is evaluated segment by segment through the Taylor defects, so
    /// it is accurate even where a short segment next to long ones makes the banded factor
    /// lose the long segments' contribution (their Hessian entries are rounded away against
    /// the short segment's, which are larger by the duration ratio to the 7th power). The
    /// factor then only serves as a preconditioner.
    fn refine(&self, v: &[[f64; 4]], o: &[[f64; 4]], y: Option<&[[f64; 4]]>, z: &mut [[f64; 4]]) {
        let n = self.tau.len();
        let mut x = vec![[0.0; 4]; n + 1];
        let mut r = vec![[0.0; 4]; n + 1];
        let norm = |z: &[[f64; 4]]| z.iter().flatten().fold(0.0f64, |m, q| m.max(q.abs()));
        let mut last = f64::INFINITY;
        for _ in 0..REFINE_STEPS {
            for k in 0..=n {
                for d in 0..4 {
                    x[k][d] = v[k][d] + z[k][d];
                }
            }
            self.half_gradient(&x, o, &mut r);
            for k in 0..=n {
                for d in 0..4 {
                    r[k][d] = if self.fixed[k][d] {
                        0.0
                    } else {
                        y.map_or(0.0, |y| y[k][d]) - r[k][d]
                    };
                }
            }
            self.banded_solve(&mut r);
            for k in 0..=n {
                for d in 0..4 {
                    z[k][d] += r[k][d];
                }
            }
            // Converged, or no longer improving (the residual is at its rounding level).
            let step = norm(&r);
            if step <= 1e-14 * norm(z).max(norm(v)) || step > 0.5 * last {
                break;
            }
            last = step;
        }
    }

    /// Scaled snap cost of scaled left-side values `v` (by the Taylor defects).
    fn scaled_cost(&self, v: &[[f64; 4]], o: &[[f64; 4]]) -> f64 {
        let mut c = 0.0;
        for j in 0..self.tau.len() {
            let (e, ge) = self.defect_gradient(j, v, o);
            c += self.tau[j].powi(-7) * (0..4).map(|i| e[i] * ge[i]).sum::<f64>();
        }
        c
    }

    fn to_si(&self, v: &[[f64; 4]]) -> Vec<[f64; 4]> {
        let up = self.powers();
        v.iter()
            .map(|x| [x[0], x[1] / up[1], x[2] / up[2], x[3] / up[3]])
            .collect()
    }

    /// Solves for one axis. `values[k][d]` gives the fixed values (ignored where free),
    /// `offsets[k][d]` the right-minus-left jumps. Returns the left-side derivatives of every
    /// knot (orders 0..3, SI) and the snap cost.
    #[cfg(test)]
    pub(crate) fn solve(&self, values: &[[f64; 4]], offsets: &[[f64; 4]]) -> (Vec<[f64; 4]>, f64) {
        let (mut v, o) = self.scaled_inputs(values, offsets);
        let z = self
            .base_solve(&v, &o, false)
            .unwrap_or_else(|_| vec![[0.0; 4]; v.len()]);
        for (vk, zk) in v.iter_mut().zip(&z) {
            for d in 0..4 {
                vk[d] += zk[d];
            }
        }
        let cost = self.scaled_cost(&v, &o) / self.unit.powi(7);
        (self.to_si(&v), cost)
    }

    /// The snap-continuity row at interior knot `k` for `axis`: snap at the end of segment
    /// k-1 minus snap at the start of segment k equals zero, with `offsets` (SI, this axis)
    /// moved to the right-hand side.
    pub(crate) fn snap_continuity(
        &self,
        axis: usize,
        k: usize,
        offsets: &[[f64; 4]],
    ) -> KnotEquality {
        let b = basis();
        let up = self.powers();
        let mut terms = Vec::with_capacity(16);
        let mut rhs = 0.0;
        // scaled snap on segment j at s: tau^-4 * row . [T^d a; T^d b]
        let mut add =
            |j: usize, row: &[f64; 8], sign: f64, terms: &mut Vec<(usize, usize, usize, f64)>| {
                let t = self.tau[j];
                let tp = [1.0, t, t * t, t * t * t];
                let f = sign / (t * t * t * t);
                for d in 0..4 {
                    // start side: value_j + offset_j ; end side: value_{j+1}
                    let cs = f * row[d] * tp[d] * up[d]; // coefficient on SI value
                    let ce = f * row[4 + d] * tp[d] * up[d];
                    terms.push((axis, j, d, cs));
                    terms.push((axis, j + 1, d, ce));
                    rhs -= cs * offsets.get(j).map_or(0.0, |x| x[d]);
                }
            };
        add(k - 1, &b.snap1, 1.0, &mut terms);
        add(k, &b.snap0, -1.0, &mut terms);
        KnotEquality { terms, rhs }
    }

    /// Solves several axes (one factorisation) subject to extra linear equalities `rows`
    /// (SI, on the left-side knot values; rows may couple axes). `values[a]`, `offsets[a]` as
    /// in [`KnotSystem::solve`] for axis `a`. Returns the knot values per axis and the total
    /// snap cost, or [`Inconsistent`] when the rows contradict each other or the fixed values.
    #[cfg(test)]
    pub(crate) fn solve_constrained(
        &self,
        values: &[&[[f64; 4]]],
        offsets: &[&[[f64; 4]]],
        rows: &[KnotEquality],
    ) -> Result<(AxesKnots, f64), Inconsistent> {
        self.constrained(values, offsets, rows, true)
    }

    /// [`KnotSystem::solve_constrained`] without the cost (the knot values only).
    pub(crate) fn solve_constrained_knots(
        &self,
        values: &[&[[f64; 4]]],
        offsets: &[&[[f64; 4]]],
        rows: &[KnotEquality],
    ) -> Result<AxesKnots, Inconsistent> {
        self.constrained(values, offsets, rows, false).map(|r| r.0)
    }

    fn constrained(
        &self,
        values: &[&[[f64; 4]]],
        offsets: &[&[[f64; 4]]],
        rows: &[KnotEquality],
        want_cost: bool,
    ) -> Result<(AxesKnots, f64), Inconsistent> {
        let na = values.len();
        let n = self.tau.len();
        let mut vs = Vec::with_capacity(na);
        let mut os = Vec::with_capacity(na);
        let mut zs = Vec::with_capacity(na);
        for a in 0..na {
            let (v, o) = self.scaled_inputs(values[a], offsets.get(a).copied().unwrap_or(&[]));
            let z = self.base_solve(&v, &o, true)?;
            vs.push(v);
            os.push(o);
            zs.push(z);
        }
        let active = self.active_rows(rows, &vs)?;
        if !active.is_empty() {
            let ys: Vec<RowResponse> = active.iter().map(|r| self.row_response(r)).collect();
            // Rows on disjoint sets of axes are independent: one Schur system per group.
            for members in row_groups(&active) {
                schur_correct(&active, &ys, &members, &mut zs, n);
            }
            for r in &active {
                let mag: f64 = r
                    .terms
                    .iter()
                    .map(|&(a, k, d, c)| (c * zs[a][k][d]).abs())
                    .sum::<f64>();
                let val = r.apply(&zs) - r.rhs;
                if val.abs() > 1e-8 * mag.max(r.scale).max(1.0) {
                    return Err(Inconsistent);
                }
            }
        }
        let mut cost = 0.0;
        let mut out = Vec::with_capacity(na);
        for a in 0..na {
            for k in 0..=n {
                for d in 0..4 {
                    vs[a][k][d] += zs[a][k][d];
                }
            }
            if want_cost {
                cost += self.scaled_cost(&vs[a], &os[a]);
            }
            out.push(self.to_si(&vs[a]));
        }
        Ok((out, cost / self.unit.powi(7)))
    }

    /// The rows in scaled free variables: terms on free entries, the fixed ones moved to the
    /// right-hand side; rows on fixed entries only are checked here (constants).
    fn active_rows(
        &self,
        rows: &[KnotEquality],
        vs: &[Vec<[f64; 4]>],
    ) -> Result<Vec<ActiveRow>, Inconsistent> {
        let (na, n, up) = (vs.len(), self.tau.len(), self.powers());
        let mut active = Vec::new();
        for r in rows {
            let mut terms = Vec::new();
            let mut rhs = r.rhs;
            let mut scale = r.rhs.abs();
            for &(a, k, d, c) in &r.terms {
                if a >= na || k > n || d > 3 {
                    return Err(Inconsistent);
                }
                let cs = c / up[d];
                if self.fixed[k][d] {
                    rhs -= cs * vs[a][k][d];
                    scale = scale.max((cs * vs[a][k][d]).abs());
                } else {
                    terms.push((a, k, d, cs));
                }
            }
            if terms.is_empty() {
                if rhs.abs() > 1e-9 * scale.max(1.0) {
                    return Err(Inconsistent);
                }
                continue;
            }
            active.push(ActiveRow { terms, rhs, scale });
        }
        Ok(active)
    }

    /// `Y_r = A^-1 C_r^T`, kept only on the axes the row touches (A is the same
    /// block-diagonal matrix on every axis).
    fn row_response(&self, r: &ActiveRow) -> RowResponse {
        let n = self.tau.len();
        let mut y: RowResponse = Vec::new();
        for &(a, k, d, c) in &r.terms {
            let i = match y.iter().position(|e| e.0 == a) {
                Some(i) => i,
                None => {
                    y.push((a, vec![[0.0; 4]; n + 1]));
                    y.len() - 1
                }
            };
            y[i].1[k][d] += c;
        }
        for (_, ya) in y.iter_mut() {
            self.inverse_apply(ya);
        }
        y
    }
}

/// A knot equality in scaled free variables (see [`KnotSystem::solve_constrained`]).
struct ActiveRow {
    /// `(axis, knot, order, coefficient)` on free entries.
    terms: Vec<(usize, usize, usize, f64)>,
    rhs: f64,
    /// Magnitude of the moved fixed terms (for the consistency check).
    scale: f64,
}

/// `A^-1 C_r^T` per touched axis.
type RowResponse = Vec<(usize, Vec<[f64; 4]>)>;

impl ActiveRow {
    /// The row applied to knot values `z[axis][knot][order]`.
    fn apply(&self, z: &[Vec<[f64; 4]>]) -> f64 {
        self.terms.iter().map(|&(a, k, d, c)| c * z[a][k][d]).sum()
    }

    /// The row applied to a row response.
    fn apply_response(&self, y: &RowResponse) -> f64 {
        self.terms
            .iter()
            .map(|&(a, k, d, c)| y.iter().find(|e| e.0 == a).map_or(0.0, |e| c * e.1[k][d]))
            .sum()
    }
}

/// Groups of rows linked by shared axes (each group's members sorted).
fn row_groups(active: &[ActiveRow]) -> Vec<Vec<usize>> {
    let masks: Vec<u64> = active
        .iter()
        .map(|r| r.terms.iter().fold(0u64, |m, t| m | (1u64 << (t.0 % 64))))
        .collect();
    let mut groups: Vec<(u64, Vec<usize>)> = Vec::new();
    for (i, &mi) in masks.iter().enumerate() {
        let mut m = mi;
        let mut members = vec![i];
        let mut g = 0;
        while g < groups.len() {
            if groups[g].0 & m != 0 {
                let (gm, gv) = groups.remove(g);
                m |= gm;
                members.extend(gv);
            } else {
                g += 1;
            }
        }
        members.sort_unstable();
        groups.push((m, members));
    }
    groups.into_iter().map(|g| g.1).collect()
}

/// The Schur-complement correction of one group of rows: `S lambda = C z - rhs` with
/// `S = C A^-1 C^T`, then `z -= Y lambda`.
fn schur_correct(
    active: &[ActiveRow],
    ys: &[RowResponse],
    members: &[usize],
    zs: &mut [Vec<[f64; 4]>],
    n: usize,
) {
    let m = members.len();
    let mut sm = vec![vec![0.0; m]; m];
    let mut res = vec![0.0; m];
    for (i, &ri) in members.iter().enumerate() {
        for (j, &rj) in members.iter().enumerate() {
            sm[i][j] = active[ri].apply_response(&ys[rj]);
        }
        res[i] = active[ri].apply(zs) - active[ri].rhs;
    }
    let lam = psd_solve(&mut sm, &res);
    for (j, &rj) in members.iter().enumerate() {
        for (a, ya) in &ys[rj] {
            for k in 0..=n {
                for d in 0..4 {
                    zs[*a][k][d] -= lam[j] * ya[k][d];
                }
            }
        }
    }
}

/// Solves S x = r for symmetric PSD S by pivoted Cholesky on the Jacobi-scaled matrix
/// (unit diagonal); directions with negligible pivots (dependent rows) get x = 0 there (the
/// caller verifies consistency).
fn psd_solve(s: &mut [Vec<f64>], r: &[f64]) -> Vec<f64> {
    let m = r.len();
    let dmax = (0..m).map(|i| s[i][i]).fold(0.0, f64::max);
    // D^-1/2; a row whose diagonal is negligible has no effect on the free unknowns.
    let dinv: Vec<f64> = (0..m)
        .map(|i| {
            if s[i][i] > 1e-300 && s[i][i] > 1e-14 * dmax {
                1.0 / s[i][i].sqrt()
            } else {
                0.0
            }
        })
        .collect();
    for i in 0..m {
        for j in 0..m {
            s[i][j] *= dinv[i] * dinv[j];
        }
    }
    let r: Vec<f64> = (0..m).map(|i| r[i] * dinv[i]).collect();
    let tol = 1e-11;
    let mut perm: Vec<usize> = (0..m).collect();
    let mut l = vec![vec![0.0; m]; m];
    let mut rank = 0;
    // work on a copy in permuted order
    let mut a: Vec<Vec<f64>> = s.to_vec();
    for j in 0..m {
        // choose the largest remaining diagonal
        let (p, &best) = (j..m)
            .map(|i| (i, &a[i][i]))
            .fold(
                (j, &f64::NEG_INFINITY),
                |acc, x| if *x.1 > *acc.1 { x } else { acc },
            );
        if best <= tol {
            break;
        }
        a.swap(j, p);
        for row in a.iter_mut() {
            row.swap(j, p);
        }
        l.swap(j, p);
        perm.swap(j, p);
        let d = a[j][j].sqrt();
        l[j][j] = d;
        for i in (j + 1)..m {
            l[i][j] = a[i][j] / d;
        }
        for i in (j + 1)..m {
            for k in (j + 1)..=i {
                a[i][k] -= l[i][j] * l[k][j];
                a[k][i] = a[i][k];
            }
        }
        rank += 1;
    }
    // solve on the leading rank x rank block
    let rp: Vec<f64> = perm.iter().map(|&i| r[i]).collect();
    let mut y = vec![0.0; rank];
    for i in 0..rank {
        let mut t = rp[i];
        for k in 0..i {
            t -= l[i][k] * y[k];
        }
        y[i] = t / l[i][i];
    }
    let mut x = vec![0.0; rank];
    for i in (0..rank).rev() {
        let mut t = y[i];
        for k in (i + 1)..rank {
            t -= l[k][i] * x[k];
        }
        x[i] = t / l[i][i];
    }
    let mut out = vec![0.0; m];
    for i in 0..rank {
        out[perm[i]] = x[i] * dinv[perm[i]];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::poly::eval_derivative;

    #[test]
    fn hermite_segment_meets_boundary_values() {
        let d0 = [0.3, -1.2, 2.0, 5.0];
        let d1 = [1.7, 0.4, -3.0, 1.0];
        let t = 1.9;
        let c = hermite_segment(d0, d1, t);
        for d in 0..4 {
            assert!((eval_derivative(&c, d, 0.0) - d0[d]).abs() < 1e-11);
            assert!((eval_derivative(&c, d, t) - d1[d]).abs() < 1e-9 * (1.0 + d1[d].abs()));
        }
    }

    #[test]
    fn hessian_matches_exact_snap_integral() {
        // cost form of the scaled Hessian vs the exact integral of the Hermite polynomial.
        let d0 = [0.1, 0.5, -0.7, 2.0];
        let d1 = [-0.4, 1.5, 0.3, -1.0];
        let t = 0.8;
        let sys = KnotSystem::new(&[t], &[[true; 4], [true; 4]]).unwrap();
        let (_, cost) = sys.solve(&[d0, d1], &[[0.0; 4]; 2]);
        let c = hermite_segment(d0, d1, t);
        let seg = crate::numerics::poly::Segment {
            start: 0.0,
            duration: t,
            posture: crate::Posture::Plus,
            coeffs: [c, [0.0; 8], [0.0; 8]],
        };
        assert!((cost - seg.snap_cost()).abs() < 1e-9 * seg.snap_cost());
    }

    #[test]
    fn snap_is_continuous_where_the_jerk_is_free() {
        // Natural condition: free jerk => continuous snap (with offsets applied).
        let dur = [0.7, 1.9, 0.4, 1.2];
        let mut fixed = [[true; 4]; 5];
        fixed[1] = [true, false, true, false];
        fixed[2] = [true, true, false, false];
        fixed[3] = [true, false, false, false];
        let values: Vec<[f64; 4]> = (0..5)
            .map(|k| [k as f64, 0.5, -0.25 * k as f64, 0.1])
            .collect();
        let offsets: Vec<[f64; 4]> = (0..5).map(|k| [0.0, 0.1 * k as f64, -0.2, 0.3]).collect();
        let sys = KnotSystem::new(&dur, &fixed).unwrap();
        let (v, _) = sys.solve(&values, &offsets);
        let seg = |j: usize| {
            let d0 = std::array::from_fn(|d| v[j][d] + offsets[j][d]);
            hermite_segment(d0, v[j + 1], dur[j])
        };
        for k in 1..4 {
            let l = eval_derivative(&seg(k - 1), 4, dur[k - 1]);
            let r = eval_derivative(&seg(k), 4, 0.0);
            assert!(
                (l - r).abs() < 1e-8 * (1.0 + l.abs()),
                "knot {k}: {l} vs {r}"
            );
            // and the fixed values are kept
            for d in 0..4 {
                if fixed[k][d] {
                    assert_eq!(v[k][d], values[k][d]);
                }
            }
        }
        // A fixed interior jerk breaks it unless imposed.
        fixed[2][3] = true;
        let sys = KnotSystem::new(&dur, &fixed).unwrap();
        let rows: Vec<KnotEquality> = (1..4)
            .map(|k| sys.snap_continuity(0, k, &offsets))
            .collect();
        let (v2, _) = sys
            .solve_constrained(&[&values], &[&offsets], &rows)
            .unwrap();
        let seg = |j: usize| {
            let d0 = std::array::from_fn(|d| v2[0][j][d] + offsets[j][d]);
            hermite_segment(d0, v2[0][j + 1], dur[j])
        };
        for k in 1..4 {
            let l = eval_derivative(&seg(k - 1), 4, dur[k - 1]);
            let r = eval_derivative(&seg(k), 4, 0.0);
            assert!(
                (l - r).abs() < 1e-7 * (1.0 + l.abs()),
                "constrained knot {k}: {l} vs {r}"
            );
        }
        let (v3, _) = sys.solve(&values, &offsets);
        let seg = |j: usize| {
            let d0 = std::array::from_fn(|d| v3[j][d] + offsets[j][d]);
            hermite_segment(d0, v3[j + 1], dur[j])
        };
        let jump = (eval_derivative(&seg(1), 4, dur[1]) - eval_derivative(&seg(2), 4, 0.0)).abs();
        assert!(jump > 1e-6, "fixed jerk: snap jump {jump} expected");
    }

    #[test]
    fn banded_snap_kkt_matches_schur_rows() {
        // Two independent ways of imposing snap continuity at every interior knot.
        let mut rng = crate::test_util::Rng(0x2545f4914f6cdd1d);
        let mut rnd = move || rng.next();
        let mut kkt_used = 0;
        let mut compared = 0;
        for case in 0..40 {
            let n = 2 + case % 6;
            let dur: Vec<f64> = (0..n).map(|_| 0.2 + 3.0 * rnd()).collect();
            let mut fixed = vec![[true; 4]; n + 1];
            for f in fixed.iter_mut().take(n).skip(1) {
                for (d, fd) in f.iter_mut().enumerate() {
                    *fd = d == 0 || rnd() < 0.4;
                }
            }
            let values: Vec<[f64; 4]> = (0..=n)
                .map(|_| std::array::from_fn(|_| 4.0 * rnd() - 2.0))
                .collect();
            let offsets: Vec<[f64; 4]> = (0..=n)
                .map(|_| std::array::from_fn(|_| rnd() - 0.5))
                .collect();
            let plain = KnotSystem::new(&dur, &fixed).unwrap();
            let rows: Vec<KnotEquality> = (1..n)
                .map(|k| plain.snap_continuity(0, k, &offsets))
                .collect();
            let a = plain.solve_constrained(&[&values], &[&offsets], &rows);
            let Some(kkt) = KnotSystem::with_snap_continuity(&dur, &fixed) else {
                continue;
            };
            kkt_used += 1;
            let b = kkt.solve_constrained(&[&values], &[&offsets], &[]);
            match (a, b) {
                (Ok((va, ca)), Ok((vb, cb))) => {
                    compared += 1;
                    assert!(
                        (ca - cb).abs() <= 1e-8 * ca.abs().max(1e-12),
                        "case {case}: {ca} vs {cb}"
                    );
                    for k in 0..=n {
                        for d in 0..4 {
                            let (x, y) = (va[0][k][d], vb[0][k][d]);
                            assert!(
                                (x - y).abs() < 1e-7 * (1.0 + x.abs()),
                                "case {case} knot {k} order {d}: {x} vs {y}"
                            );
                        }
                    }
                }
                (Err(Inconsistent), Err(Inconsistent)) => {}
                (a, b) => panic!("case {case}: {:?} vs {:?}", a.map(|x| x.1), b.map(|x| x.1)),
            }
        }
        assert!(
            kkt_used >= 30 && compared >= 20,
            "banded KKT used in {kkt_used} cases, {compared} compared"
        );
    }

    #[test]
    fn singular_system_is_reported() {
        // Nothing fixed: cubics have zero snap, the optimum is not unique.
        assert!(KnotSystem::new(&[1.0, 2.0], &[[false; 4]; 3]).is_none());
        assert!(KnotSystem::new(&[1.0, 0.0], &[[true; 4]; 3]).is_none());
    }
}
