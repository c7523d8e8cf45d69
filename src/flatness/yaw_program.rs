//! The yaw program and its banded solve (the numerical core of [`crate::flatness::yaw`]).
//!
//! Unknowns: for every yaw piece `j` (duration `h_j`) the *scaled* Taylor coefficients
//! `c_{j,i} = h_j^i a_{j,i}` of `psi_j(tau) = sum_i a_{j,i} tau^i`, so that
//! `psi_j(h_j s) = sum_i c_{j,i} s^i` on `s in [0, 1]`. In this basis every derivative at
//! either end of a piece is a short sum of coefficients with no cancellation, however short
//! the piece (a knot-derivative (Hermite) form instead recovers the high derivatives of a
//! 1e-6 s piece from differences of its knot values, below their rounding).
//!
//! Cost (objective order `K` = 2, 3, 4): `sum_j integral (psi_j^(K))^2 =
//! sum_j h_j^(1-2K) c_j^T Q_K c_j`, `Q_K[i][l] = f(i,K) f(l,K) / (i + l - 2K + 1)` for
//! `i, l >= K` (`f` the falling factorial).
//!
//! Equalities, each written explicitly: the start (value and derivatives 1..3), the end
//! (derivatives 1..3 and the value when given), interior values (the right-side value, in the
//! chart active at the knot), and at every interior knot `right - left = offset` on orders
//! 0..3 (the reset (16) at a chart switch, zero offsets inside a chart) plus order 4 inside a
//! chart. A row of order `d` at a knot is scaled by `min(h_left, h_right)^d`.
//!
//! Solve: the KKT system `[[H, A^T], [A, 0]]` is ordered knot rows, piece 0, knot rows,
//! piece 1, ... (half-bandwidth at most 13, whatever the number of knots), equilibrated
//! symmetrically (Ruiz, rows and columns to unit max-norm), factorised by band LU with
//! partial pivoting and refined iteratively. Time and memory are linear in the number of
//! knots. Every solve is verified: each equality, evaluated on the returned monomial
//! coefficients, must hold to [`EQUALITY_TOL`] relative to the size of its terms.
// Index loops mirror the formulas.
#![allow(clippy::needless_range_loop)]

use crate::numerics::dd::Dd;
use crate::numerics::poly::{eval_derivative, falling};

/// Relative tolerance of every equality of the yaw program after a solve.
pub(crate) const EQUALITY_TOL: f64 = 1e-9;

/// Largest accepted normwise backward error of the KKT solve (the optimality part of
/// the verification; rounding gives about 1e-16).
pub(crate) const KKT_TOL: f64 = 1e-12;

/// Largest accepted normwise backward error of the solve of a double-double KKT system
/// (programs with chained knots): its refinement reaches about 1e-31; the accuracy of the
/// chained solve needs more than double precision (see [`solve`]).
pub(crate) const EXTENDED_KKT_TOL: f64 = 1e-24;

/// At most this many iterative-refinement steps per solve.
const MAX_REFINEMENTS: usize = 8;

/// A yaw program: pieces, knot data and the objective order.
///
/// Knot `k` (0..=n for n pieces) is the start of piece `k` and the end of piece `k-1`.
#[derive(Clone, Debug, PartialEq)]
pub struct YawProgram {
    /// Piece durations, s, each > 0.
    pub durations: Vec<f64>,
    /// Order `K` of the minimised derivative: 2, 3 or 4.
    pub order: usize,
    /// `psi(0)`; derivatives 1..3 are zero at the start.
    pub first: f64,
    /// Per knot 0..=n: the yaw value where given (interior knots: the start of piece k, in
    /// its chart; the last knot: the end). Entry 0 is ignored (see `first`).
    pub values: Vec<Option<f64>>,
    /// Per knot 0..=n: `right - left` on derivatives 0..3 (entries 0 and n ignored).
    pub offsets: Vec<[f64; 4]>,
    /// Per knot 0..=n: a chart switch (no order-4 continuity there).
    pub switch: Vec<bool>,
}

/// The solved yaw: monomial coefficients per piece, and the solve's diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct YawSolution {
    /// Per piece, coefficient of `tau^i` in local time, SI.
    pub coeffs: Vec<[f64; 8]>,
    /// Largest equality residual, relative to the size of that derivative order.
    pub max_relative_residual: f64,
    /// Normwise backward error of the solution of the equilibrated KKT system.
    pub kkt_residual: f64,
    /// Iterative-refinement steps taken.
    pub refinements: usize,
    /// The attempt whose solution passed the verification.
    pub attempt: Attempt,
}

/// Up to [`INLINE`] `(unknown, coefficient)` terms in place, more on the heap: every row and
/// every plain or once-chained coefficient stays in place (no allocation per row or
/// coefficient, which dominated the time of small programs).
#[derive(Clone, Debug)]
struct Terms<T = f64> {
    len: usize,
    inline: [(usize, T); INLINE],
    heap: Vec<(usize, T)>,
}

/// Terms held in place by [`Terms`] (a continuity row has at most 9).
const INLINE: usize = 9;

impl<T: Copy + Default> Default for Terms<T> {
    fn default() -> Terms<T> {
        Terms {
            len: 0,
            inline: [(0, T::default()); INLINE],
            heap: Vec::new(),
        }
    }
}

impl<T: Copy + Default> Terms<T> {
    fn push(&mut self, t: (usize, T)) {
        if self.heap.is_empty() && self.len < INLINE {
            self.inline[self.len] = t;
            self.len += 1;
        } else {
            if self.heap.is_empty() {
                self.heap.extend_from_slice(&self.inline[..self.len]);
            }
            self.heap.push(t);
        }
    }
}

impl<T> std::ops::Deref for Terms<T> {
    type Target = [(usize, T)];
    fn deref(&self) -> &[(usize, T)] {
        if self.heap.is_empty() {
            &self.inline[..self.len]
        } else {
            &self.heap
        }
    }
}

impl<T> std::ops::DerefMut for Terms<T> {
    fn deref_mut(&mut self) -> &mut [(usize, T)] {
        if self.heap.is_empty() {
            &mut self.inline[..self.len]
        } else {
            &mut self.heap
        }
    }
}

impl<T: Copy + Default> FromIterator<(usize, T)> for Terms<T> {
    fn from_iter<I: IntoIterator<Item = (usize, T)>>(iter: I) -> Terms<T> {
        let mut t = Terms::default();
        iter.into_iter().for_each(|x| t.push(x));
        t
    }
}

impl<'a, T> IntoIterator for &'a Terms<T> {
    type Item = &'a (usize, T);
    type IntoIter = std::slice::Iter<'a, (usize, T)>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// One equality row: `sum coeff * x[var] = rhs` (scaled coefficients as unknowns).
#[derive(Clone, Debug)]
struct Row {
    terms: Terms,
    rhs: f64,
    /// The factor the row was scaled by (`min(h_left, h_right)^d` for order d).
    scale: f64,
    /// Derivative order `d` of the equality.
    order: usize,
    /// A continuity (or reset) row between two pieces, rather than a value or an end.
    continuity: bool,
}

/// Equality rows of knot `k`, appended to `rows`, in the program's unknowns `c_{j,i}` (index
/// `8 j + i`).
fn knot_rows(p: &YawProgram, k: usize, rows: &mut Vec<Row>) {
    let n = p.durations.len();
    let h = &p.durations;
    let fact = |d: usize| falling(d, d);
    // Order-d derivative of piece j at s = 1, times h_j^d: sum_i f(i,d) c_{j,i}.
    let end_terms = |j: usize, d: usize, scale: f64| -> Terms {
        (d..8)
            .map(|i| (8 * j + i, -falling(i, d) * scale))
            .collect()
    };
    if k == 0 {
        for d in 0..4 {
            let v = if d == 0 { p.first } else { 0.0 };
            // d! c_{0,d} / h^d = v, scaled by h^d
            rows.push(Row {
                terms: [(d, fact(d))].into_iter().collect(),
                rhs: v * h[0].powi(d as i32),
                scale: h[0].powi(d as i32),
                order: d,
                continuity: false,
            });
        }
        return;
    }
    if k == n {
        for d in 1..4 {
            rows.push(Row {
                terms: end_terms(n - 1, d, -1.0),
                rhs: 0.0,
                scale: h[n - 1].powi(d as i32),
                order: d,
                continuity: false,
            });
        }
        if let Some(v) = p.values[n] {
            rows.push(Row {
                terms: end_terms(n - 1, 0, -1.0),
                rhs: v,
                scale: 1.0,
                order: 0,
                continuity: false,
            });
        }
        return;
    }
    let (hl, hr) = (h[k - 1], h[k]);
    let hm = hl.min(hr);
    let top = if p.switch[k] { 4 } else { 5 };
    for d in 0..top {
        // right - left = offset, scaled by hm^d
        let sl = (hm / hl).powi(d as i32);
        let sr = (hm / hr).powi(d as i32);
        let mut terms = end_terms(k - 1, d, sl);
        terms.push((8 * k + d, fact(d) * sr));
        let o = if d < 4 { p.offsets[k][d] } else { 0.0 };
        rows.push(Row {
            terms,
            rhs: o * hm.powi(d as i32),
            scale: hm.powi(d as i32),
            order: d,
            continuity: true,
        });
    }
    if let Some(v) = p.values[k] {
        rows.push(Row {
            terms: [(8 * k, 1.0)].into_iter().collect(),
            rhs: v,
            scale: 1.0,
            order: 0,
            continuity: false,
        });
    }
}

/// `Q_K` of the cost on `[0, 1]` (8 x 8, zero below order K).
fn gram(order: usize) -> [[f64; 8]; 8] {
    let mut q = [[0.0; 8]; 8];
    for i in order..8 {
        for l in order..8 {
            q[i][l] = falling(i, order) * falling(l, order) / (i + l + 1 - 2 * order) as f64;
        }
    }
    q
}

/// The arithmetic of a band factorisation: `f64`, or [`Dd`] for the fallback.
trait Scalar:
    Copy
    + Default
    + PartialEq
    + std::fmt::Debug
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
{
    /// Double-double: the assembly computes every constant in it.
    const EXTENDED: bool;
    fn of(x: f64) -> Self;
    fn lead(self) -> f64;
    /// `self^n`, `n` small.
    fn powi(self, n: usize) -> Self;
}

impl Scalar for f64 {
    const EXTENDED: bool = false;
    fn of(x: f64) -> f64 {
        x
    }
    fn lead(self) -> f64 {
        self
    }
    fn powi(self, n: usize) -> f64 {
        f64::powi(self, n as i32)
    }
}

impl Scalar for Dd {
    const EXTENDED: bool = true;
    fn of(x: f64) -> Dd {
        Dd::new(x)
    }
    fn lead(self) -> f64 {
        self.hi
    }
    fn powi(self, n: usize) -> Dd {
        (0..n).fold(Dd::new(1.0), |p, _| p * self)
    }
}

/// A square band matrix; row `r` stores columns `r - kl ..= r + kl + ku` (room for the
/// fill of partial pivoting).
#[derive(Clone, Debug)]
struct Band<T = f64> {
    n: usize,
    kl: usize,
    ku: usize,
    width: usize,
    data: Vec<T>,
}

impl<T: Scalar> Band<T> {
    fn new(n: usize, kl: usize, ku: usize) -> Band<T> {
        let width = 2 * kl + ku + 1;
        Band {
            n,
            kl,
            ku,
            width,
            data: vec![T::default(); n * width],
        }
    }
    #[inline]
    fn at(&self, r: usize, c: usize) -> usize {
        r * self.width + (c + self.kl - r)
    }
    #[inline]
    fn get(&self, r: usize, c: usize) -> T {
        self.data[self.at(r, c)]
    }
    /// Columns of row `r` inside the original band.
    fn cols(&self, r: usize) -> std::ops::Range<usize> {
        r.saturating_sub(self.kl)..(r + self.ku + 1).min(self.n)
    }
}

impl<T: Scalar> Band<T> {
    #[inline]
    fn add(&mut self, r: usize, c: usize, v: T) {
        let i = self.at(r, c);
        self.data[i] = self.data[i] + v;
    }
}

impl Band<f64> {
    fn convert<T: Scalar>(&self) -> Band<T> {
        Band {
            n: self.n,
            kl: self.kl,
            ku: self.ku,
            width: self.width,
            data: self.data.iter().map(|&x| T::of(x)).collect(),
        }
    }
}

/// Band LU with partial pivoting (interchanges and multipliers applied step by step, as
/// LAPACK's gbtrf/gbtrs). `None` when a pivot is zero or not finite.
fn band_lu<T: Scalar>(mut a: Band<T>) -> Option<(Band<T>, Vec<usize>)> {
    let n = a.n;
    let reach = a.kl + a.ku;
    let mut piv = vec![0; n];
    for r in 0..n {
        let last_row = (r + a.kl).min(n - 1);
        let last_col = (r + reach).min(n - 1);
        let p = (r..=last_row)
            .max_by(|&i, &j| {
                a.get(i, r)
                    .lead()
                    .abs()
                    .total_cmp(&a.get(j, r).lead().abs())
            })
            .unwrap();
        piv[r] = p;
        let pv = a.get(p, r);
        if pv.lead() == 0.0 || !pv.lead().is_finite() {
            return None;
        }
        if p != r {
            for c in r..=last_col {
                let (i, j) = (a.at(r, c), a.at(p, c));
                a.data.swap(i, j);
            }
        }
        for i in r + 1..=last_row {
            if a.get(i, r).lead() == 0.0 {
                continue;
            }
            let l = a.get(i, r) / pv;
            let ir = a.at(i, r);
            a.data[ir] = l;
            // row i -= l row r on columns r + 1..=last_col (contiguous in both rows)
            let (src, dst) = (a.at(r, r + 1), a.at(i, r + 1));
            let len = last_col - r;
            let (top, bottom) = a.data.split_at_mut(i * a.width);
            let dst = &mut bottom[dst - i * a.width..][..len];
            for (d, &s) in dst.iter_mut().zip(&top[src..src + len]) {
                *d = *d - l * s;
            }
        }
    }
    Some((a, piv))
}

fn band_solve<T: Scalar>(lu: &Band<T>, piv: &[usize], b: &mut [T]) {
    let n = lu.n;
    let reach = lu.kl + lu.ku;
    for r in 0..n {
        b.swap(r, piv[r]);
        let br = b[r];
        for i in r + 1..=(r + lu.kl).min(n - 1) {
            b[i] = b[i] - lu.get(i, r) * br;
        }
    }
    for r in (0..n).rev() {
        let last = (r + reach).min(n - 1);
        let row = &lu.data[lu.at(r, r + 1).min(lu.data.len())..][..last - r];
        let mut s = b[r];
        for (&u, &x) in row.iter().zip(&b[r + 1..=last]) {
            s = s - u * x;
        }
        b[r] = s / lu.get(r, r);
    }
}

/// The nonzeros of a band matrix row by row (the equilibration passes, residuals and norms
/// visit only these: about 10 per row, against the band's 27 or more).
#[derive(Clone, Debug)]
struct Sparse {
    /// Row `r` is `start[r]..start[r + 1]` of `col` and `val`.
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
}

impl Sparse {
    fn of(a: &Band) -> Sparse {
        let (mut start, mut col, mut val) = (vec![0], Vec::new(), Vec::new());
        for r in 0..a.n {
            for c in a.cols(r) {
                let v = a.get(r, c);
                if v != 0.0 {
                    col.push(c);
                    val.push(v);
                }
            }
            start.push(col.len());
        }
        Sparse { start, col, val }
    }
    fn rows(&self) -> usize {
        self.start.len() - 1
    }
    #[inline]
    fn row(&self, r: usize) -> std::ops::Range<usize> {
        self.start[r]..self.start[r + 1]
    }
    /// Most nonzeros in a row.
    fn width(&self) -> usize {
        self.start
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }
    /// Max-norm (largest absolute row sum).
    fn norm(&self) -> f64 {
        (0..self.rows())
            .map(|r| self.val[self.row(r)].iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }
    /// `b - A x` in double precision, and the largest `(|A| |x| + |b|)_r`: the computed
    /// residual of row `r` is within `gamma(width + 1) (|A| |x| + |b|)_r` of the exact one.
    fn residual(&self, b: &[f64], x: &[f64]) -> (Vec<f64>, f64) {
        let mut size = 0.0f64;
        let r = (0..self.rows())
            .map(|r| {
                let (mut s, mut m) = (b[r], b[r].abs());
                for i in self.row(r) {
                    let t = self.val[i] * x[self.col[i]];
                    s -= t;
                    m += t.abs();
                }
                size = size.max(m);
                s
            })
            .collect();
        (r, size)
    }
    /// `b - A x`, each row accumulated in compensated (double-double) arithmetic, so that
    /// iterative refinement converges to the accuracy of the data rather than of the
    /// rounded products.
    fn residual_dd(&self, b: &[f64], x: &[f64]) -> Vec<f64> {
        (0..self.rows())
            .map(|r| {
                let mut s = Dd::new(b[r]);
                for i in self.row(r) {
                    s = s - Dd::new(self.val[i]) * Dd::new(x[self.col[i]]);
                }
                s.hi + s.lo
            })
            .collect()
    }
    /// Normwise backward error of `y` with residual `r = b - A y`: `|r| / (|A| |y| + |b|)` in
    /// max-norms.
    fn backward_error(&self, b: &[f64], y: &[f64], r: &[f64]) -> f64 {
        let d = self.norm() * max_abs(y) + max_abs(b);
        if d > 0.0 { max_abs(r) / d } else { 0.0 }
    }
}

/// Pieces whose duration is below this fraction of a neighbour's are chained to it (see
/// [`Formulation::Chained`]).
pub(crate) const SHORT_RATIO: f64 = 0.1;

/// At most this many consecutive chained knots (longer chains keep explicit rows, so that
/// the bandwidth stays bounded).
const MAX_CHAIN: usize = 4;

/// How the program is written for the solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Formulation {
    /// Every coefficient an unknown, every equality a row (the unit tests' dense reference).
    #[cfg_attr(not(test), allow(dead_code))]
    Explicit,
    /// As `Explicit`, except at a knot next to a short piece (shorter than [`SHORT_RATIO`]
    /// times its neighbour): there the right piece's coefficients of orders 0..3 (0..4
    /// inside a chart) are not unknowns but the exact continuation of the left piece
    /// (`c_{j,d} = (h_j/h_{j-1})^d / d! sum_i f(i,d) c_{j-1,i} + h_j^d o_d / d!`), and the
    /// knot's continuity rows disappear. A short piece then contributes 3 or 4 unknowns and
    /// no row, instead of 8 unknowns and up to 10 nearly dependent rows.
    Chained,
}

/// An affine expression `sum coef * x[var] + konst` in the unknowns of the solve, in the
/// arithmetic `T` of the assembly.
#[derive(Clone, Debug)]
struct Expr<T = f64> {
    terms: Terms<T>,
    konst: T,
}

impl<T: Copy + Default> Default for Expr<T> {
    fn default() -> Expr<T> {
        Expr {
            terms: Terms::default(),
            konst: T::default(),
        }
    }
}

impl<T: Scalar> Expr<T> {
    fn axpy(&mut self, a: T, e: &Expr<T>) {
        for &(v, c) in &e.terms {
            match self.terms.iter_mut().find(|t| t.0 == v) {
                Some(t) => t.1 = t.1 + a * c,
                None => self.terms.push((v, a * c)),
            }
        }
        self.konst = self.konst + a * e.konst;
    }
}

/// For a chained piece with `m` chained low coefficients, the unknowns replacing
/// `c_m..c_7` are `w_t = sum_{i >= m} f(i, d_t) c_i` for the top orders `d_t = m - 3 + t`
/// (2, 3, 4 inside a chart; 1..4 after a switch): the share of the own coefficients in the
/// piece's end derivatives of those orders (times `h^d`). Each then moves one derivative of
/// the next piece, instead of all of them at scales `h^-d` apart. Returns `B` with
/// `c_{m+r} = sum_t B[r][t] w_t`, by Gauss-Jordan elimination in `T` (`B` is rational: in
/// double-double it is exact to about 32 digits).
fn defect_basis<T: Scalar>(m: usize) -> Vec<Vec<T>> {
    let q = 8 - m;
    // [A | I], A[t][r] = f(m + r, d_t)
    let mut a: Vec<Vec<T>> = (0..q)
        .map(|t| {
            (0..2 * q)
                .map(|r| {
                    if r < q {
                        T::of(falling(m + r, m + t - 3))
                    } else {
                        T::of(if r - q == t { 1.0 } else { 0.0 })
                    }
                })
                .collect()
        })
        .collect();
    for c in 0..q {
        let p = (c..q)
            .max_by(|&i, &j| a[i][c].lead().abs().total_cmp(&a[j][c].lead().abs()))
            .expect("a pivot row");
        a.swap(c, p);
        let pv = a[c][c];
        assert!(pv.lead() != 0.0, "the defect basis is invertible");
        for x in a[c].iter_mut() {
            *x = *x / pv;
        }
        let pivot_row = a[c].clone();
        for (i, row) in a.iter_mut().enumerate() {
            if i != c {
                let f = row[c];
                for (x, &y) in row.iter_mut().zip(&pivot_row) {
                    *x = *x - f * y;
                }
            }
        }
    }
    (0..q)
        .map(|r| (0..q).map(|t| a[r][q + t]).collect())
        .collect()
}

/// The coefficients as expressions in the unknowns, and the number of chained low
/// coefficients of each piece (0 when the piece's coefficients are all unknowns).
struct Unknowns<T = f64> {
    expr: Vec<Expr<T>>,
    chained: Vec<usize>,
    /// Piece owning each unknown.
    owner: Vec<usize>,
}

/// Which knots are chained ([`Formulation::Chained`]): the number of chained low
/// coefficients of each piece.
fn chained_counts(p: &YawProgram, form: Formulation) -> Vec<usize> {
    let n = p.durations.len();
    let h = &p.durations;
    let mut chained = vec![0; n];
    let mut chain = 0;
    for j in 1..n {
        let short = h[j].min(h[j - 1]) < SHORT_RATIO * h[j].max(h[j - 1]);
        if form == Formulation::Chained && short && chain < MAX_CHAIN {
            chained[j] = if p.switch[j] { 4 } else { 5 };
            chain += 1;
        } else {
            chain = 0;
        }
    }
    chained
}

fn unknowns<T: Scalar>(p: &YawProgram, chained: Vec<usize>) -> Unknowns<T> {
    let n = p.durations.len();
    let h: Vec<T> = p.durations.iter().map(|&x| T::of(x)).collect();
    let fall = |i: usize, d: usize| T::of(falling(i, d));
    let mut expr: Vec<Expr<T>> = Vec::with_capacity(8 * n);
    let mut owner = Vec::with_capacity(8 * n);
    // end derivatives (times h^d) of the previous piece, orders 0..=4, when the next piece
    // is chained to it
    let mut ends: Vec<Expr<T>> = Vec::new();
    for j in 0..n {
        // chained low coefficients: the continuation of the left piece (16)
        let m = chained[j];
        for d in 0..m {
            let r = (h[j] / h[j - 1]).powi(d) / fall(d, d);
            let mut e = Expr::default();
            e.axpy(r, &ends[d]);
            if d < 4 {
                e.konst = e.konst + h[j].powi(d) * T::of(p.offsets[j][d]) / fall(d, d);
            }
            expr.push(e);
        }
        // own unknowns: plain coefficients, except the top ones of a piece that is chained
        // or continued into the next piece, which are end derivatives (see `defect_basis`)
        let next_chained = j + 1 < n && chained[j + 1] > 0;
        let b = if m > 0 {
            m
        } else if next_chained {
            4
        } else {
            8
        };
        for _ in m..b {
            expr.push(Expr {
                terms: [(owner.len(), T::of(1.0))].into_iter().collect(),
                konst: T::default(),
            });
            owner.push(j);
        }
        let first = owner.len();
        let basis = (b < 8).then(|| defect_basis::<T>(b));
        if let Some(basis) = &basis {
            for r in 0..8 - b {
                let terms = (0..8 - b).map(|t| (first + t, basis[r][t])).collect();
                expr.push(Expr {
                    terms,
                    konst: T::default(),
                });
            }
            owner.extend(std::iter::repeat_n(j, 8 - b));
        }
        if next_chained {
            let basis = basis
                .as_ref()
                .expect("a continued piece has a defect basis");
            ends = (0..5)
                .map(|d| {
                    // sum_i f(i,d) c_{j,i}: the coefficients below b term by term; the share
                    // of the top ones is exactly the unknown w_t of order d_t = d (and no
                    // other), by the definition of the defect basis, not its rounded sum
                    // sum_r f(b+r,d) B[r][t] (whose rounding the chain to a longer piece
                    // amplifies by (h_{j+1}/h_j)^(d - d_t))
                    let mut e = Expr::default();
                    for i in d..b {
                        e.axpy(fall(i, d), &expr[8 * j + i]);
                    }
                    let top = b - 3;
                    if d >= top {
                        e.terms.push((first + d - top, T::of(1.0)));
                    } else {
                        for t in 0..8 - b {
                            let s = (0..8 - b)
                                .fold(T::default(), |s, r| s + fall(b + r, d) * basis[r][t]);
                            e.terms.push((first + t, s));
                        }
                    }
                    e
                })
                .collect();
        }
    }
    Unknowns {
        expr,
        chained,
        owner,
    }
}

/// The assembled KKT system: matrix, right-hand side, and the position of every unknown.
struct Kkt<T = f64> {
    a: Band<T>,
    rhs: Vec<T>,
    unknowns: Unknowns<T>,
    /// Position of unknown `v` in the KKT ordering.
    var_pos: Vec<usize>,
}

/// The explicit rows (those not eliminated by chaining), grouped per knot, in the unknowns.
fn explicit_rows<T: Scalar>(groups: &Rows, u: &Unknowns<T>) -> Vec<Vec<(Expr<T>, T)>> {
    let n = groups.start.len() - 2;
    let one = T::of(1.0);
    (0..=n)
        .map(|k| {
            let skip = if k < n { u.chained[k] } else { 0 };
            groups
                .knot(k)
                .iter()
                .filter(|r| !(r.continuity && r.order < skip))
                .map(|r| {
                    let simple = |v: usize| {
                        let e = &u.expr[v];
                        e.terms.len() == 1 && e.konst == T::default() && e.terms[0].1 == one
                    };
                    if r.terms.iter().all(|&(v, _)| simple(v)) {
                        // plain unknowns (the common case): no merging needed
                        let terms = r
                            .terms
                            .iter()
                            .map(|&(v, c)| (u.expr[v].terms[0].0, T::of(c)));
                        let e = Expr {
                            terms: terms.collect(),
                            konst: T::default(),
                        };
                        return (e, T::of(r.rhs));
                    }
                    let mut e = Expr::default();
                    for &(v, c) in &r.terms {
                        e.axpy(T::of(c), &u.expr[v]);
                    }
                    let rhs = T::of(r.rhs) - e.konst;
                    (e, rhs)
                })
                .collect()
        })
        .collect()
}

/// Hessian entries `(a, b, value)` and gradient of the cost in the unknowns.
type CostTerms<T> = (Vec<(usize, usize, T)>, Vec<T>);

/// Cost terms per piece: 2 w Q_il e_i e_l^T (as `(a, b, value)` Hessian entries) and the
/// gradient 2 w Q_il konst_l e_i, in the unknowns.
fn cost_terms<T: Scalar>(p: &YawProgram, u: &Unknowns<T>) -> CostTerms<T> {
    let nv = u.owner.len();
    let k = p.order;
    let q = gram(k);
    let mut hess: Vec<(usize, usize, T)> = Vec::new();
    let mut grad = vec![T::default(); nv];
    for (j, &h) in p.durations.iter().enumerate() {
        // 2 h^(1-2K), Q_K[i][l] = f(i,K) f(l,K) / (i + l - 2K + 1), in T
        let w = if T::EXTENDED {
            T::of(2.0) * (T::of(1.0) / T::of(h)).powi(2 * k - 1)
        } else {
            T::of(2.0 * h.powi(1 - 2 * k as i32))
        };
        for i in k..8 {
            for l in k..8 {
                let (ei, el) = (&u.expr[8 * j + i], &u.expr[8 * j + l]);
                let q = if T::EXTENDED {
                    T::of(falling(i, k) * falling(l, k)) / T::of((i + l + 1 - 2 * k) as f64)
                } else {
                    T::of(q[i][l])
                };
                let f = w * q;
                for &(a, ca) in &ei.terms {
                    for &(b, cb) in &el.terms {
                        hess.push((a, b, f * ca * cb));
                    }
                    grad[a] = grad[a] + f * ca * el.konst;
                }
            }
        }
    }
    (hess, grad)
}

/// The equality rows of every knot ([`knot_rows`]), in one list.
struct Rows {
    all: Vec<Row>,
    /// Knot `k`'s rows are `all[start[k]..start[k + 1]]`.
    start: Vec<usize>,
}

impl Rows {
    fn knot(&self, k: usize) -> &[Row] {
        &self.all[self.start[k]..self.start[k + 1]]
    }
}

fn all_rows(p: &YawProgram) -> Rows {
    let n = p.durations.len();
    let mut rows = Rows {
        all: Vec::with_capacity(6 * (n + 1)),
        start: Vec::with_capacity(n + 2),
    };
    for k in 0..=n {
        rows.start.push(rows.all.len());
        knot_rows(p, k, &mut rows.all);
    }
    rows.start.push(rows.all.len());
    rows
}

/// The banded KKT system of the yaw program with the chained knots `chained` (from
/// [`chained_counts`]) in the arithmetic `T`; `rows` from [`all_rows`].
fn assemble<T: Scalar>(p: &YawProgram, chained: Vec<usize>, rows: &Rows) -> Kkt<T> {
    let n = p.durations.len();
    let u = unknowns::<T>(p, chained);
    let nv = u.owner.len();
    let groups = explicit_rows(rows, &u);
    // KKT ordering: per knot, its rows, then the unknowns it owns
    let size = nv + groups.iter().map(Vec::len).sum::<usize>();
    let mut var_pos = vec![0; nv];
    let mut row_pos: Vec<usize> = Vec::new();
    let mut pos = 0;
    let mut v = 0;
    for k in 0..=n {
        for _ in &groups[k] {
            row_pos.push(pos);
            pos += 1;
        }
        while v < nv && u.owner[v] == k {
            var_pos[v] = pos;
            pos += 1;
            v += 1;
        }
    }
    let rows: Vec<(Expr<T>, T)> = groups.into_iter().flatten().collect();
    let (hess, grad) = cost_terms(p, &u);
    let mut bw = 1;
    for &(a, b, _) in &hess {
        bw = bw.max(var_pos[a].abs_diff(var_pos[b]));
    }
    for (r, (e, _)) in rows.iter().enumerate() {
        for &(v, _) in &e.terms {
            bw = bw.max(row_pos[r].abs_diff(var_pos[v]));
        }
    }
    let mut a = Band::new(size, bw, bw);
    let mut rhs = vec![T::default(); size];
    for &(x, y, c) in &hess {
        a.add(var_pos[x], var_pos[y], c);
    }
    for v in 0..nv {
        rhs[var_pos[v]] = T::default() - grad[v];
    }
    for (r, (e, b)) in rows.iter().enumerate() {
        for &(v, c) in &e.terms {
            a.add(row_pos[r], var_pos[v], c);
            a.add(var_pos[v], row_pos[r], c);
        }
        rhs[row_pos[r]] = *b;
    }
    Kkt {
        a,
        rhs,
        unknowns: u,
        var_pos,
    }
}

/// At most this many Ruiz passes (each halves the log-range of the row and column norms).
const RUIZ_PASSES: usize = 12;

/// Ruiz equilibration: returns `(r, c)` and the nonzeros of `R A C`, with rows and columns of
/// max-norm within a factor 4 of 1, applied to `a` in place. The passes accumulate the factors
/// with exact square roots; the factors applied at the end are rounded to powers of two, so
/// that the scaled matrix is exactly the assembled one, rescaled.
fn equilibrate(a: &mut Band) -> (Vec<f64>, Vec<f64>, Sparse) {
    let n = a.n;
    let (mut dr, mut dc) = (vec![1.0; n], vec![1.0; n]);
    let mut w = Sparse::of(a);
    let inv_sqrt = |m: f64| {
        if m > 0.0 && m.is_finite() {
            1.0 / m.sqrt()
        } else {
            1.0
        }
    };
    let (mut rmax, mut cmax) = (vec![0.0f64; n], vec![0.0f64; n]);
    for _ in 0..RUIZ_PASSES {
        // one sweep per pass: the maxima of |a_rc| dr_r dc_c from the assembled values
        cmax.iter_mut().for_each(|x| *x = 0.0);
        for r in 0..n {
            let mut m = 0.0f64;
            for i in w.row(r) {
                let c = w.col[i];
                let v = (w.val[i] * dc[c]).abs() * dr[r];
                m = m.max(v);
                cmax[c] = cmax[c].max(v);
            }
            rmax[r] = m;
        }
        let close = |m: &f64| *m == 0.0 || (0.5..=2.0).contains(m);
        if rmax.iter().all(close) && cmax.iter().all(close) {
            break;
        }
        for r in 0..n {
            dr[r] *= inv_sqrt(rmax[r]);
            dc[r] *= inv_sqrt(cmax[r]);
        }
    }
    dr.iter_mut().for_each(|x| *x = nearest_power_of_two(*x));
    dc.iter_mut().for_each(|x| *x = nearest_power_of_two(*x));
    for r in 0..n {
        // exact products (powers of two); the band's zeros stay zero
        for i in w.row(r) {
            let c = w.col[i];
            w.val[i] *= dr[r] * dc[c];
            let at = a.at(r, c);
            a.data[at] = w.val[i];
        }
    }
    (dr, dc, w)
}

/// `2^round(log2 x)` for a positive normal `x` (the exponent, plus one when the mantissa is
/// at least `sqrt 2`), from the bits.
fn nearest_power_of_two(x: f64) -> f64 {
    let bits = x.to_bits();
    let exponent = bits & (0x7ff << 52);
    let mantissa = f64::from_bits((bits & !(0x7ff << 52)) | (1023 << 52));
    let p = f64::from_bits(exponent);
    if mantissa >= std::f64::consts::SQRT_2 {
        2.0 * p
    } else {
        p
    }
}

/// Solves the program. Errors (a sentence): a malformed program, a singular KKT system, or a
/// solution that fails the verification (equalities to `EQUALITY_TOL`, equilibrated KKT
/// residual to `KKT_TOL`) in each attempt of [`Attempt`].
pub fn solve(p: &YawProgram) -> Result<YawSolution, String> {
    let n = p.durations.len();
    if n == 0 || !(2..=4).contains(&p.order) || p.durations.iter().any(|h| !(*h > 0.0)) {
        return Err("malformed yaw program".to_string());
    }
    let groups = all_rows(p);
    if let Some(coeffs) = constant_solution(p) {
        let max_relative_residual = verify(p, &groups, &coeffs);
        if max_relative_residual <= EQUALITY_TOL {
            return Ok(YawSolution {
                coeffs,
                max_relative_residual,
                kkt_residual: 0.0,
                refinements: 0,
                attempt: Attempt::Constant,
            });
        }
    }
    let chained = chained_counts(p, Formulation::Chained);
    if chained.iter().any(|&m| m > 0) {
        return solve_extended_assembly(p, chained, &groups);
    }
    let Kkt {
        mut a,
        rhs,
        unknowns,
        var_pos,
    } = assemble::<f64>(p, chained, &groups);
    let (dr, dc, sparse) = equilibrate(&mut a);
    let b: Vec<f64> = rhs.iter().zip(&dr).map(|(r, s)| r * s).collect();
    let coefficients = |y: &[f64]| -> Vec<[f64; 8]> {
        let x: Vec<f64> = var_pos.iter().map(|&q| y[q] * dc[q]).collect();
        let c = scaled_coefficients(&unknowns, &x);
        (0..n)
            .map(|j| {
                let h = p.durations[j];
                let mut hp = 1.0;
                std::array::from_fn(|i| {
                    let v = c[8 * j + i] / hp;
                    hp *= h;
                    v
                })
            })
            .collect()
    };
    let factors = band_lu(a.clone());
    let mut failure = "singular KKT system".to_string();
    for attempt in [Attempt::Fast, Attempt::Careful, Attempt::Extended] {
        let solved = match (&factors, attempt) {
            (Some((lu, piv)), Attempt::Fast) => Some(refine_fast(&sparse, &b, lu, piv)),
            (Some((lu, piv)), Attempt::Careful) => {
                let (y, steps, r) = refine(&sparse, &b, lu, piv);
                let kkt = sparse.backward_error(&b, &y, &r);
                Some((y, steps, kkt))
            }
            (_, Attempt::Extended) => solve_extended(&a, &sparse, &b),
            (None, _) | (_, Attempt::Constant) => None,
        };
        let Some((y, refinements, kkt_residual)) = solved else {
            continue;
        };
        let solution = YawSolution {
            coeffs: coefficients(&y),
            max_relative_residual: f64::NAN,
            kkt_residual,
            refinements,
            attempt,
        };
        match accept(p, &groups, solution, KKT_TOL) {
            Ok(solution) => return Ok(solution),
            Err(f) => failure = f,
        }
    }
    Err(format!("no verified solution ({failure})"))
}

/// The verification every attempt passes before its answer is taken: finite coefficients,
/// the equalities to [`EQUALITY_TOL`] relative (their largest residual is written into the
/// solution), the KKT backward error to `kkt_tol`. Returns why the solution was refused.
fn accept(
    p: &YawProgram,
    groups: &Rows,
    mut solution: YawSolution,
    kkt_tol: f64,
) -> Result<YawSolution, String> {
    if solution.coeffs.iter().flatten().any(|c| !c.is_finite()) {
        return Err("non-finite coefficients".to_string());
    }
    let residual = verify(p, groups, &solution.coeffs);
    solution.max_relative_residual = residual;
    if residual <= EQUALITY_TOL && solution.kkt_residual <= kkt_tol {
        return Ok(solution);
    }
    Err(format!(
        "equalities to {residual:.1e} relative, KKT residual {:.1e}",
        solution.kkt_residual
    ))
}

/// The solve of a program with chained knots: the KKT system assembled in double-double
/// (the chained expressions, the cost and the rows: see [`solve`]), equilibrated with the
/// factors of its leading part, then [`Attempt::Careful`] (band LU of the leading part in
/// double precision, refined on double-double residuals of the double-double system, the
/// solution accumulated in double-double) or else [`Attempt::Extended`] (band LU in
/// double-double); the coefficients are evaluated from the solution in double-double and
/// rounded once.
fn solve_extended_assembly(
    p: &YawProgram,
    chained: Vec<usize>,
    groups: &Rows,
) -> Result<YawSolution, String> {
    let n = p.durations.len();
    let Kkt {
        mut a,
        rhs,
        unknowns,
        var_pos,
    } = assemble::<Dd>(p, chained, groups);
    let mut lead = Band {
        n: a.n,
        kl: a.kl,
        ku: a.ku,
        width: a.width,
        data: a.data.iter().map(|x| x.hi).collect(),
    };
    // powers of two: the scaled double-double system is exactly the assembled one, rescaled
    let (dr, dc, sparse) = equilibrate(&mut lead);
    let mut lo = Sparse {
        start: sparse.start.clone(),
        col: sparse.col.clone(),
        val: Vec::with_capacity(sparse.val.len()),
    };
    for r in 0..a.n {
        for i in sparse.row(r) {
            let c = sparse.col[i];
            let at = a.at(r, c);
            a.data[at] = a.data[at] * Dd::new(dr[r] * dc[c]);
            lo.val.push(a.data[at].lo);
        }
    }
    let b: Vec<Dd> = rhs.iter().zip(&dr).map(|(&r, &s)| r * Dd::new(s)).collect();
    let bh: Vec<f64> = b.iter().map(|x| x.hi).collect();
    // b - A y, A = sparse + lo, in double-double
    let residual = |y: &[Dd]| -> Vec<Dd> {
        (0..a.n)
            .map(|r| {
                let mut s = b[r];
                for i in sparse.row(r) {
                    let c = sparse.col[i];
                    s = s - Dd {
                        hi: sparse.val[i],
                        lo: lo.val[i],
                    } * y[c];
                }
                s
            })
            .collect()
    };
    let backward_error = |y: &[Dd], r: &[Dd]| {
        let yh: Vec<f64> = y.iter().map(|x| x.hi).collect();
        let rh: Vec<f64> = r.iter().map(|x| x.hi).collect();
        let d = sparse.norm() * max_abs(&yh) + max_abs(&bh);
        if d > 0.0 { max_abs(&rh) / d } else { 0.0 }
    };
    let coefficients = |y: &[Dd]| -> Vec<[f64; 8]> {
        let x: Vec<Dd> = var_pos.iter().map(|&q| y[q] * Dd::new(dc[q])).collect();
        (0..n)
            .map(|j| {
                let h = Dd::new(p.durations[j]);
                let mut hp = Dd::new(1.0);
                std::array::from_fn(|i| {
                    // c_{j,i} from its expression, then a_{j,i} = c_{j,i} / h_j^i
                    let e = &unknowns.expr[8 * j + i];
                    let c = e.terms.iter().fold(e.konst, |s, &(v, k)| s + k * x[v]);
                    let v = c / hp;
                    hp = hp * h;
                    v.hi + v.lo
                })
            })
            .collect()
    };
    let mut failure = "singular KKT system".to_string();
    for attempt in [Attempt::Careful, Attempt::Extended] {
        let solved = match attempt {
            Attempt::Careful => band_lu(lead.clone()).map(|(lu, piv)| {
                let mut y = vec![Dd::default(); a.n];
                let mut r = b.clone();
                let mut steps = 0;
                for _ in 0..=MAX_REFINEMENTS {
                    let mut dy: Vec<f64> = r.iter().map(|x| x.hi + x.lo).collect();
                    band_solve(&lu, &piv, &mut dy);
                    let trial: Vec<Dd> = y.iter().zip(&dy).map(|(&y, &d)| y + Dd::new(d)).collect();
                    let rt = residual(&trial);
                    let (now, before) = (
                        rt.iter().fold(0.0f64, |m, x| m.max(x.hi.abs())),
                        r.iter().fold(0.0f64, |m, x| m.max(x.hi.abs())),
                    );
                    if !(now < before) {
                        break;
                    }
                    (y, r) = (trial, rt);
                    steps += 1;
                    // at double-double rounding level (rows of norm about 1)
                    if now
                        <= 1e-30 * (max_abs(&bh) + y.iter().fold(0.0f64, |m, x| m.max(x.hi.abs())))
                    {
                        break;
                    }
                }
                (y, steps.max(1) - 1, r)
            }),
            _ => band_lu(a.clone()).map(|(lu, piv)| {
                let mut y = b.clone();
                band_solve(&lu, &piv, &mut y);
                let r = residual(&y);
                (y, 0, r)
            }),
        };
        let Some((y, refinements, r)) = solved else {
            continue;
        };
        let kkt_residual = backward_error(&y, &r);
        let solution = YawSolution {
            coeffs: coefficients(&y),
            max_relative_residual: f64::NAN,
            kkt_residual,
            refinements,
            attempt,
        };
        match accept(p, groups, solution, EXTENDED_KKT_TOL) {
            Ok(solution) => return Ok(solution),
            Err(f) => failure = f,
        }
    }
    Err(format!("no verified solution ({failure})"))
}

/// The attempts of [`solve`], in order; each is verified, the next one runs only when the
/// previous one does not apply or fails its verification.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Attempt {
    /// No linear solve: `constant_solution` (a planar trajectory, no yaw values to move to).
    Constant,
    /// Band LU in double precision, one refinement step on double-precision residuals; the
    /// KKT backward error is bounded rigorously from the computed residual (its rounding is
    /// at most `gamma(w + 1) (|A| |y| + |b|)` per row, `w` the most nonzeros in a row).
    Fast,
    /// The same factors, refined on compensated (double-double) residuals while the residual
    /// decreases (up to `MAX_REFINEMENTS` steps).
    Careful,
    /// Band LU in double-double arithmetic.
    Extended,
}

/// The scaled coefficients `c_{j,i}` from the unknowns, each evaluated from its expression
/// (a chained coefficient is not recomputed from the left piece's rounded coefficients: the
/// continuation from a short piece multiplies their rounding by `(h_j / h_{j-1})^d`).
fn scaled_coefficients(u: &Unknowns, x: &[f64]) -> Vec<f64> {
    u.expr
        .iter()
        .map(|e| e.terms.iter().map(|&(v, k)| k * x[v]).sum::<f64>() + e.konst)
        .collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The yaw that is constant between chart switches and jumps by the reset's value there,
/// when it meets every equality: no reset derivative 1..3 (a planar trajectory: the reset is
/// `2 pi` or 0) and every given value equal to that level to `KKT_TOL` relative. Its cost
/// is 0 for every objective, so it is optimal, and the only optimum (zero cost makes every
/// piece a polynomial of degree below `K`; derivatives 1..3 start at 0 and are continuous,
/// so every piece is constant). The stationarity residual is exactly zero; the equalities
/// are verified as for every solve.
fn constant_solution(p: &YawProgram) -> Option<Vec<[f64; 8]>> {
    let n = p.durations.len();
    let mut level = p.first;
    let matches = |v: Option<f64>, level: f64| {
        v.is_none_or(|v| (v - level).abs() <= KKT_TOL * v.abs().max(level.abs()).max(1.0))
    };
    let mut coeffs = Vec::with_capacity(n);
    for k in 0..n {
        if k > 0 {
            if p.offsets[k][1..].iter().any(|&o| o != 0.0) {
                return None;
            }
            level += p.offsets[k][0];
            if !matches(p.values[k], level) {
                return None;
            }
        }
        let mut c = [0.0; 8];
        c[0] = level;
        coeffs.push(c);
    }
    matches(p.values[n], level).then_some(coeffs)
}

/// The [`Attempt::Fast`] solve: returns the solution, the refinement steps and a rigorous
/// upper bound on its normwise backward error.
fn refine_fast(a: &Sparse, b: &[f64], lu: &Band, piv: &[usize]) -> (Vec<f64>, usize, f64) {
    let mut y = b.to_vec();
    band_solve(lu, piv, &mut y);
    let (mut r, mut size) = a.residual(b, &y);
    let mut refinements = 0;
    if max_abs(&r) > 0.0 {
        let mut dy = r.clone();
        band_solve(lu, piv, &mut dy);
        let trial: Vec<f64> = y.iter().zip(&dy).map(|(a, b)| a + b).collect();
        let (rt, st) = a.residual(b, &trial);
        if max_abs(&rt) < max_abs(&r) {
            (y, r, size) = (trial, rt, st);
            refinements = 1;
        }
    }
    // gamma(w + 1) = (w + 1) u / (1 - (w + 1) u), u = eps / 2; a margin for the rounding of
    // the norms themselves
    let m = (a.width() + 1) as f64 * 0.5 * f64::EPSILON;
    let gamma = m / (1.0 - m);
    let d = a.norm() * max_abs(&y) + max_abs(b);
    let bound = if d > 0.0 {
        (max_abs(&r) + gamma * size) / d * (1.0 + 1e-6)
    } else {
        0.0
    };
    (y, refinements, bound)
}

/// The [`Attempt::Careful`] solve: with the factors, refined on compensated residuals while
/// the residual decreases; returns the solution, the refinement steps and the final residual.
fn refine(a: &Sparse, b: &[f64], lu: &Band, piv: &[usize]) -> (Vec<f64>, usize, Vec<f64>) {
    let mut y = b.to_vec();
    band_solve(lu, piv, &mut y);
    let mut r = a.residual_dd(b, &y);
    let mut refinements = 0;
    for _ in 0..MAX_REFINEMENTS {
        // at rounding level already (rows of the equilibrated matrix have norm about 1)
        if max_abs(&r) <= 8.0 * f64::EPSILON * (max_abs(b) + max_abs(&y)) {
            break;
        }
        let mut dy = r.clone();
        band_solve(lu, piv, &mut dy);
        let trial: Vec<f64> = y.iter().zip(&dy).map(|(a, b)| a + b).collect();
        let rt = a.residual_dd(b, &trial);
        if !(max_abs(&rt) < max_abs(&r)) {
            break;
        }
        y = trial;
        r = rt;
        refinements += 1;
    }
    (y, refinements, r)
}

/// The [`Attempt::Extended`] solve: the same band LU in double-double arithmetic (about 15
/// times the work), rounded to double; returns the solution, no refinement step and its
/// backward error (on a compensated residual).
fn solve_extended(a: &Band, s: &Sparse, b: &[f64]) -> Option<(Vec<f64>, usize, f64)> {
    let (lu, piv) = band_lu(a.convert::<Dd>())?;
    let mut y: Vec<Dd> = b.iter().map(|&x| Dd::new(x)).collect();
    band_solve(&lu, &piv, &mut y);
    let y: Vec<f64> = y.iter().map(|x| x.hi + x.lo).collect();
    let r = s.residual_dd(b, &y);
    let kkt = s.backward_error(b, &y, &r);
    Some((y, 0, kkt))
}

/// Largest residual of the program's equalities on monomial coefficients, relative to the
/// larger of the size of the equality's terms (the sum of their absolute values: what the
/// evaluation of a derivative at a piece end can resolve) and the size of that derivative
/// order (the largest `|psi^(d)|` at either side of any knot, the largest given value or
/// offset of that order, and at least 1, SI).
fn verify(p: &YawProgram, rows: &Rows, coeffs: &[[f64; 8]]) -> f64 {
    let mut size = [1.0f64; 5];
    for (c, &h) in coeffs.iter().zip(&p.durations) {
        for d in 0..5 {
            let (a, b) = (eval_derivative(c, d, 0.0), eval_derivative(c, d, h));
            size[d] = size[d].max(a.abs()).max(b.abs());
        }
    }
    for k in 0..p.offsets.len() {
        for d in 0..4 {
            size[d] = size[d].max(p.offsets[k][d].abs());
        }
        size[0] = size[0].max(p.values[k].map_or(0.0, f64::abs));
    }
    size[0] = size[0].max(p.first.abs());
    // the scaled coefficients c_{j,i} = h_j^i a_{j,i} of the returned monomials
    let scaled: Vec<[f64; 8]> = coeffs
        .iter()
        .zip(&p.durations)
        .map(|(c, &h)| std::array::from_fn(|i| c[i] * h.powi(i as i32)))
        .collect();
    rows.all
        .iter()
        .map(|row| {
            let (mut s, mut mag) = (0.0, row.rhs.abs());
            for &(v, c) in &row.terms {
                let x = c * scaled[v / 8][v % 8];
                s += x;
                mag += x.abs();
            }
            // both in the row's scaled units (the row is the equality times `row.scale`):
            // the residual over the larger of the terms' size and `size` times that scale
            (s - row.rhs).abs() / mag.max(size[row.order] * row.scale)
        })
        .fold(0.0, f64::max)
}

/// The dense KKT matrix of the program in three forms, for conditioning measurements:
/// monomial coefficients in physical local time with unscaled rows; scaled coefficients,
/// scaled rows, equilibrated ([`Formulation::Explicit`]); the solve's form
/// ([`Formulation::Chained`], equilibrated). Row-major, square.
#[cfg(test)]
pub(crate) fn dense_kkt_forms(p: &YawProgram) -> [Vec<Vec<f64>>; 3] {
    let dense = |a: &Band| -> Vec<Vec<f64>> {
        (0..a.n)
            .map(|r| {
                let mut row = vec![0.0; a.n];
                for c in a.cols(r) {
                    row[c] = a.get(r, c);
                }
                row
            })
            .collect()
    };
    let explicit = assemble::<f64>(p, chained_counts(p, Formulation::Explicit), &all_rows(p));
    let n = explicit.a.n;
    let scaled = dense(&explicit.a);
    // physical: the unknowns a_{j,i} = c_{j,i} / h_j^i, rows of order d not scaled
    let mut unit = vec![1.0; n];
    for (v, &pos) in explicit.var_pos.iter().enumerate() {
        unit[pos] = p.durations[v / 8].powi((v % 8) as i32);
    }
    let rows = all_rows(p).all;
    let mut r = 0;
    for pos in 0..n {
        if !explicit.var_pos.contains(&pos) {
            unit[pos] = 1.0 / rows[r].scale;
            r += 1;
        }
    }
    let physical: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| scaled[i][j] * unit[i] * unit[j]).collect())
        .collect();
    let mut eq = explicit.a.clone();
    equilibrate(&mut eq);
    let mut chained = assemble::<f64>(p, chained_counts(p, Formulation::Chained), &all_rows(p)).a;
    equilibrate(&mut chained);
    [physical, dense(&eq), dense(&chained)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn program(durations: Vec<f64>, order: usize) -> YawProgram {
        let n = durations.len();
        let mut values = vec![None; n + 1];
        values[n] = Some(1.0);
        YawProgram {
            durations,
            order,
            first: 0.5,
            values,
            offsets: vec![[0.0; 4]; n + 1],
            switch: vec![false; n + 1],
        }
    }

    fn cond(m: &[Vec<f64>]) -> f64 {
        let n = m.len();
        let d = nalgebra::DMatrix::from_fn(n, n, |r, c| m[r][c]);
        let sv = d.singular_values();
        sv.max() / sv.min()
    }

    /// The bit form of the equilibration's rounding equals `2^round(log2 x)` (away from the
    /// rounding ties of `log2` at `x = 2^(k + 1/2)`, where either power is as good).
    #[test]
    fn nearest_power_of_two_from_the_bits() {
        let mut x = 1.234e-30f64;
        while x < 1e30 {
            let reference = x.log2().round().exp2();
            assert_eq!(nearest_power_of_two(x), reference, "{x:e}");
            x *= 1.0731;
        }
        assert_eq!(nearest_power_of_two(1.0), 1.0);
        assert_eq!(nearest_power_of_two(0.75), 1.0);
        assert_eq!(nearest_power_of_two(1.5), 2.0);
    }

    /// The measurement behind the choice of formulation (docs/flatness.md): condition
    /// numbers of the KKT matrix in three forms, on pieces of 1, 1e-3 and 1e-6 s next to
    /// 0.4..1.5 s ones with a chart switch after the short piece, every objective. Run with
    /// `--nocapture` to see them. The chained form must stay below 1e9 and solve verified
    /// in double precision.
    #[test]
    fn conditioning_of_the_formulations() {
        for order in [2, 3, 4] {
            for short in [1.0, 1e-3, 1e-6] {
                let mut p = program(vec![1.02, short, 0.387, 1.0, 1.52, 1.42], order);
                p.switch[2] = true;
                p.offsets[2] = [1.0, 0.5, -2.0, 3.0];
                let f = dense_kkt_forms(&p);
                let (c0, c1, c2) = (cond(&f[0]), cond(&f[1]), cond(&f[2]));
                let s = solve(&p).unwrap();
                println!(
                    "K={order} short {short:e}: cond monomial {c0:.1e}, explicit equilibrated \
                     {c1:.1e}, chained equilibrated {c2:.1e}; equalities {:.1e}, KKT residual \
                     {:.1e}, attempt {:?}",
                    s.max_relative_residual, s.kkt_residual, s.attempt
                );
                assert!(c2 < 1e9, "{c2:e}");
                assert_ne!(s.attempt, Attempt::Extended);
            }
        }
    }
}
