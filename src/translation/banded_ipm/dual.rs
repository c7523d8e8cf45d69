//! The Newton systems of the interior-point method through the equality KKT matrix
//! `K_eq = [[P, A^T], [A, 0]]` (cost and snap-continuity rows), which does not change between
//! iterations: `K = K_eq + G^T W^-2 G` is solved by the Woodbury identity
//! `K^-1 = K_eq^-1 - Y (W^2 + G Y)^-1 Y^T`, `Y = K_eq^-1 G^T`, with one dense Cholesky factor
//! of `W^2 + G Y` (one row per cone dimension) per iteration.
//!
//! `K_eq` is factorised once per node, and split into independent chains where it allows:
//! without window planes the cost and the snap rows do not couple the axes, so each axis is a
//! block-tridiagonal chain with blocks of at most four (three free derivatives and one snap
//! multiplier per knot) instead of twelve.

use super::cones::{Scaling, jordan_inv};
use super::ipm::dot;
use super::kkt::{BlockLu, BlockTri};
use super::problem::NodeProgram;

/// One independent chain of `K_eq`: its factor (`None`: the same matrix as the first
/// chain, whose factor serves it) and the global indices of its entries.
struct Chain {
    lu: Option<BlockLu>,
    index: Vec<usize>,
}

/// `K_eq^-1` by independent chains.
pub(crate) struct EqSolver {
    chains: Vec<Chain>,
    n: usize,
    /// The three axis chains have equal matrices (the usual case: every knot fixes the same
    /// derivatives on all axes): `chains[0].lu` serves all three, solved together.
    shared: bool,
    /// Scratch of one chain's entries.
    buf: std::cell::RefCell<Vec<f64>>,
}

/// Axis of entry `i` of knot block `k` (variables are ordered by order then axis, the snap
/// multipliers by axis after them), `None` for a block the planes mix.
fn axis_of(prog: &NodeProgram, k: usize, i: usize) -> usize {
    let m = prog.p.m[k];
    if i < m { i % 3 } else { (i - m) % 3 }
}

impl EqSolver {
    /// Factorises `K_eq` (split by axis when no entry couples two axes); `None` when singular.
    pub(crate) fn new(prog: &NodeProgram) -> Option<EqSolver> {
        let p = &prog.p;
        let n = p.size();
        let split = prog.knots.iter().all(|k| {
            k.cols
                .iter()
                .all(|c| c.iter().filter(|v| **v != 0.0).count() == 1)
        }) && p.m.iter().all(|m| m % 3 == 0)
            && p.nb.iter().zip(&p.m).all(|(b, m)| (b - m) % 3 == 0);
        let mut chains = Vec::new();
        if !split {
            let mut lu = BlockLu::new(p);
            if !lu.factor(p) {
                return None;
            }
            chains.push(Chain {
                lu: Some(lu),
                index: (0..n).collect(),
            });
            return Some(EqSolver {
                chains,
                n,
                shared: false,
                buf: Default::default(),
            });
        }
        let mut first: Option<BlockTri> = None;
        let mut shared = true;
        for a in 0..3 {
            // Local indices of axis a in each block.
            let local: Vec<Vec<usize>> = (0..p.nb.len())
                .map(|k| (0..p.nb[k]).filter(|&i| axis_of(prog, k, i) == a).collect())
                .collect();
            let nb: Vec<usize> = local.iter().map(|l| l.len()).collect();
            let m: Vec<usize> = p.m.iter().map(|m| m / 3).collect();
            let mut t = BlockTri::zeros(&nb, &m);
            for k in 0..nb.len() {
                let (nk, lk) = (p.nb[k], &local[k]);
                for (r, &ir) in lk.iter().enumerate() {
                    for (c, &ic) in lk.iter().enumerate() {
                        t.d[k][r * nb[k] + c] = p.d[k][ir * nk + ic];
                    }
                    if k + 1 < nb.len() {
                        let (n1, l1) = (p.nb[k + 1], &local[k + 1]);
                        for (c, &ic) in l1.iter().enumerate() {
                            t.b[k][r * nb[k + 1] + c] = p.b[k][ir * n1 + ic];
                        }
                    }
                }
            }
            let index: Vec<usize> = (0..nb.len())
                .flat_map(|k| local[k].iter().map(move |&i| p.off[k] + i))
                .collect();
            if let Some(f) = &first
                && f.nb == t.nb
                && f.d == t.d
                && f.b == t.b
            {
                // Same matrix as axis 0: its factor.
                chains.push(Chain { lu: None, index });
                continue;
            }
            shared &= first.is_none();
            let mut lu = BlockLu::new(&t);
            if !lu.factor(&t) {
                return None;
            }
            chains.push(Chain {
                lu: Some(lu),
                index,
            });
            first.get_or_insert(t);
        }
        // The split is exact only if no entry couples two axes.
        let coupled = (0..p.nb.len()).any(|k| {
            let nk = p.nb[k];
            (0..nk).any(|r| {
                (0..nk).any(|c| {
                    axis_of(prog, k, r) != axis_of(prog, k, c) && p.d[k][r * nk + c] != 0.0
                }) || (k + 1 < p.nb.len()
                    && (0..p.nb[k + 1]).any(|c| {
                        axis_of(prog, k, r) != axis_of(prog, k + 1, c)
                            && p.b[k][r * p.nb[k + 1] + c] != 0.0
                    }))
            })
        });
        if coupled {
            return None;
        }
        Some(EqSolver {
            chains,
            n,
            shared,
            buf: Default::default(),
        })
    }

    /// The factor of chain `i`.
    fn lu(&self, i: usize) -> &BlockLu {
        let first = || self.chains[0].lu.as_ref();
        self.chains[i]
            .lu
            .as_ref()
            .or_else(first)
            .expect("the first chain's factor")
    }

    /// `x <- K_eq^-1 x`.
    pub(crate) fn solve(&self, x: &mut [f64]) {
        let mut buf = self.buf.borrow_mut();
        if self.shared {
            // Three right-hand sides interleaved through one factor.
            let len = self.chains[0].index.len();
            buf.clear();
            buf.resize(3 * len, 0.0);
            for (a, ch) in self.chains.iter().enumerate() {
                for (i, &g) in ch.index.iter().enumerate() {
                    buf[3 * i + a] = x[g];
                }
            }
            self.lu(0).solve_n(&mut buf, 3);
            for (a, ch) in self.chains.iter().enumerate() {
                for (i, &g) in ch.index.iter().enumerate() {
                    x[g] = buf[3 * i + a];
                }
            }
            return;
        }
        for (c, ch) in self.chains.iter().enumerate() {
            buf.clear();
            buf.extend(ch.index.iter().map(|&i| x[i]));
            if buf.iter().all(|v| *v == 0.0) {
                continue;
            }
            self.lu(c).solve(&mut buf);
            for (&i, v) in ch.index.iter().zip(buf.iter()) {
                x[i] = *v;
            }
        }
        debug_assert_eq!(x.len(), self.n);
    }
}

impl EqSolver {
    /// Whether `K_eq` is split into the three axis chains (no window plane couples them).
    pub(super) fn split(&self) -> bool {
        self.chains.len() == 3
    }

    /// `x <- K_eq^-1 x` for every column `x` of `cols`, all solved together: each chain
    /// takes the parts of the columns that are nonzero on it as interleaved right-hand sides
    /// of one block solve (a cone's scaled-acceleration rows touch one axis each).
    pub(super) fn solve_cols(&self, cols: &mut [Vec<f64>]) {
        let mut buf = self.buf.borrow_mut();
        let shared = self.shared;
        // (chain whose factor solves, index list) of each part.
        let parts: Vec<(usize, &[usize])> = self
            .chains
            .iter()
            .enumerate()
            .map(|(a, ch)| (if shared { 0 } else { a }, &ch.index[..]))
            .collect();
        for f in 0..self.chains.len() {
            let mine: Vec<(usize, &[usize])> = parts
                .iter()
                .filter(|p| p.0 == f)
                .flat_map(|&(_, idx)| {
                    cols.iter()
                        .enumerate()
                        .filter(move |(_, c)| idx.iter().any(|&g| c[g] != 0.0))
                        .map(move |(ci, _)| (ci, idx))
                })
                .collect();
            let r = mine.len();
            if r == 0 {
                continue;
            }
            let len = mine[0].1.len();
            buf.clear();
            buf.resize(r * len, 0.0);
            for (p, &(ci, idx)) in mine.iter().enumerate() {
                for (i, &g) in idx.iter().enumerate() {
                    buf[r * i + p] = cols[ci][g];
                }
            }
            self.lu(f).solve_n(&mut buf, r);
            for (p, &(ci, idx)) in mine.iter().enumerate() {
                for (i, &g) in idx.iter().enumerate() {
                    cols[ci][g] = buf[r * i + p];
                }
            }
        }
    }
}

/// The dense part of the Woodbury solve.
pub(crate) struct Dual {
    eq: EqSolver,
    /// `Y = K_eq^-1 G^T`, one column (over z) per constraint row.
    y: Vec<Vec<f64>>,
    /// `G Y` (rows x rows, row-major).
    gram: Vec<f64>,
    /// Cholesky factor (lower) of `W^2 + G Y`.
    l: Vec<f64>,
}

/// Largest number of constraint rows for the dense Woodbury solve; above it the banded
/// factorisation per iteration is cheaper.
pub(crate) const DUAL_MAX_ROWS: usize = 96;

impl Dual {
    /// Precomputes `Y` and `G Y`; `None` when `K_eq` is singular.
    pub(super) fn new(prog: &NodeProgram) -> Option<Dual> {
        let eq = EqSolver::new(prog)?;
        let (nz, m) = (prog.p.size(), prog.rows);
        let mut y = Vec::with_capacity(m);
        for c in &prog.cons {
            let w = c.g.len() / c.dim;
            for r in 0..c.dim {
                // Column of G^T for this row: its coefficients on the segment's knots.
                let mut col = vec![0.0; nz];
                for (i, g) in c.g[r * w..(r + 1) * w].iter().enumerate() {
                    col[prog.p.seg_index(c.seg, i)] += g;
                }
                y.push(col);
            }
        }
        if eq.split() {
            eq.solve_cols(&mut y);
        } else {
            // One chain (window planes couple the axes): column by column.
            y.iter_mut().for_each(|col| eq.solve(col));
        }
        let mut gram = vec![0.0; m * m];
        let mut gy = vec![0.0; m];
        for (c, col) in y.iter().enumerate() {
            prog.g_mul(col, &mut gy);
            for r in 0..m {
                gram[r * m + c] = gy[r];
            }
        }
        // Symmetrise (rounding).
        for r in 0..m {
            for c in 0..r {
                let v = 0.5 * (gram[r * m + c] + gram[c * m + r]);
                gram[r * m + c] = v;
                gram[c * m + r] = v;
            }
        }
        Some(Dual {
            eq,
            y,
            gram,
            l: vec![0.0; m * m],
        })
    }

    /// Factorises `W^2 + G Y` (`W = I` when `w` is `None`).
    pub(super) fn factor(&mut self, prog: &NodeProgram, w: Option<&[Scaling]>) -> bool {
        let m = prog.rows;
        self.l.copy_from_slice(&self.gram);
        for (ci, c) in prog.cons.iter().enumerate() {
            // Columns of W^2 on this cone's rows.
            for j in 0..c.dim {
                let mut col = [0.0; 4];
                col[j] = 1.0;
                if let Some(w) = w {
                    w[ci].apply(&mut col[..c.dim]);
                    w[ci].apply(&mut col[..c.dim]);
                }
                for i in 0..c.dim {
                    self.l[(c.row + i) * m + c.row + j] += col[i];
                }
            }
        }
        dense_cholesky(&mut self.l, m)
    }

    /// `x <- (K_eq + G^T W^-2 G)^-1 x`.
    pub(super) fn solve(&self, prog: &NodeProgram, x: &mut [f64]) {
        let m = prog.rows;
        self.eq.solve(x);
        let mut t = vec![0.0; m];
        prog.g_mul(x, &mut t);
        self.dense_solve(&mut t);
        for (col, u) in self.y.iter().zip(&t) {
            if *u != 0.0 {
                for (xi, yi) in x.iter_mut().zip(col) {
                    *xi -= u * yi;
                }
            }
        }
    }
}

impl Dual {
    /// Solves `[[K_eq, G^T], [G, -W^2]] [x; l] = [b; -c]` (with the current factor):
    /// on entry `x = b`, on exit `x`, `l`; `c(i)` gives the second right-hand side.
    pub(super) fn solve_augmented(
        &self,
        prog: &NodeProgram,
        x: &mut [f64],
        l: &mut [f64],
        c: impl Fn(usize) -> f64,
    ) {
        let m = prog.rows;
        self.eq.solve(x);
        prog.g_mul(x, l);
        for (i, li) in l.iter_mut().enumerate().take(m) {
            *li += c(i);
        }
        self.dense_solve(l);
        for (col, u) in self.y.iter().zip(l.iter()) {
            if *u != 0.0 {
                for (xi, yi) in x.iter_mut().zip(col) {
                    *xi -= u * yi;
                }
            }
        }
    }

    /// `t <- (W^2 + G Y)^-1 t`.
    fn dense_solve(&self, t: &mut [f64]) {
        cholesky_solve(&self.l, t);
    }
}

/// `t <- (L L^T)^-1 t` for the lower Cholesky factor `l` (row-major, `m x m`, `m = t.len()`).
pub(super) fn cholesky_solve(l: &[f64], t: &mut [f64]) {
    let m = t.len();
    // Forward: rows in fours, each first reduced by the entries before the four (four
    // independent sums, as in `dense_cholesky`), then finished in order: every row's
    // subtractions keep the order of `k`, so the result is that of the row-by-row loop.
    let mut i0 = 0;
    while i0 + 4 <= m {
        let (done, _) = t.split_at(i0);
        let row = |r: usize| &l[(i0 + r) * m..(i0 + r) * m + i0];
        let s = [t[i0], t[i0 + 1], t[i0 + 2], t[i0 + 3]];
        let sums = dot_from4(s, [row(0), row(1), row(2), row(3)], done);
        for (r, mut s) in sums.into_iter().enumerate() {
            let i = i0 + r;
            s = dot_from(s, &l[i * m + i0..i * m + i], &t[i0..i]);
            t[i] = s / l[i * m + i];
        }
        i0 += 4;
    }
    for i in i0..m {
        let s = dot_from(t[i], &l[i * m..i * m + i], &t[..i]);
        t[i] = s / l[i * m + i];
    }
    for i in (0..m).rev() {
        let mut s = t[i];
        for k in (i + 1)..m {
            s -= l[k * m + i] * t[k];
        }
        t[i] = s / l[i * m + i];
    }
}

/// The Newton systems of the Woodbury form in the coordinates `a` of `z = z0 + Y a`
/// (`z0 = -K_eq^-1 q`, the equality-only optimum). The start and every direction of the
/// iteration lie in that affine space (`K_eq^-1 rd = z - z0 + Y lambda = Y (a + lambda)`),
/// so an iteration needs only the dense `rows x rows` matrices: `G z = G z0 + M a`,
/// `M = G Y`, and `da = -(a + lambda + dlambda)` with
/// `(W^2 + M) dlambda = rp + W t - M (a + lambda)` (the systems of [`Dual`] with `K_eq^-1`
/// applied in closed form). `z` itself
/// is formed once at the end. The objective and dual residual are exact in these
/// coordinates: `f(z0 + Y a) = f(z0) + (Y^T e0) . a + 1/2 a^T M a` and `rd = e0 + G^T (a +
/// lambda)`, `e0 = K_eq z0 + q` (rounding only: `z0` is refined once).
pub(crate) struct Reduced {
    d: Dual,
    z0: Vec<f64>,
    /// `G z0`, `K_eq z0 + q`, `Y^T e0` and `f(z0)`.
    gz0: Vec<f64>,
    e0: Vec<f64>,
    ye0: Vec<f64>,
    f0: f64,
    /// `a + lambda` at the last [`Reduced::eval`], and scratch over z and the rows.
    al: Vec<f64>,
    rd: Vec<f64>,
    ma: Vec<f64>,
}

impl Reduced {
    /// The reduced form of the Woodbury form `d`.
    pub(super) fn new(prog: &NodeProgram, d: Dual) -> Reduced {
        let (nz, m) = (prog.p.size(), prog.rows);
        let mut z0: Vec<f64> = prog.q.iter().map(|v| -v).collect();
        d.eq.solve(&mut z0);
        // One step of iterative refinement, then the residual e0 it leaves.
        let mut e0 = vec![0.0; nz];
        let residual = |z: &[f64], e: &mut Vec<f64>| {
            prog.p.mul(z, e);
            for (ei, qi) in e.iter_mut().zip(&prog.q) {
                *ei += qi;
            }
        };
        residual(&z0, &mut e0);
        let mut dz = e0.clone();
        d.eq.solve(&mut dz);
        for (z, v) in z0.iter_mut().zip(&dz) {
            *z -= v;
        }
        residual(&z0, &mut e0);
        let mut gz0 = vec![0.0; m];
        prog.g_mul(&z0, &mut gz0);
        let ye0: Vec<f64> = d.y.iter().map(|col| dot(col, &e0)).collect();
        // f(z0) = 1/2 z0' P z0 + q' z0 + c0, P z0 = e0 - q.
        let f0 = 0.5
            * z0.iter()
                .zip(e0.iter().zip(&prog.q))
                .map(|(z, (e, q))| z * (e - q))
                .sum::<f64>()
            + dot(&prog.q, &z0)
            + prog.c0;
        Reduced {
            d,
            z0,
            gz0,
            e0,
            ye0,
            f0,
            al: vec![0.0; m],
            rd: vec![0.0; nz],
            ma: vec![0.0; m],
        }
    }

    /// The start `argmin 1/2 z'Pz + q'z + 1/2 |G z - h|^2`: `a = (I + M)^-1 (h - G z0)`.
    pub(super) fn start(&mut self, prog: &NodeProgram, h: &[f64]) -> Option<Vec<f64>> {
        if !self.d.factor(prog, None) {
            return None;
        }
        let mut a: Vec<f64> = h.iter().zip(&self.gz0).map(|(h, g)| h - g).collect();
        self.d.dense_solve(&mut a);
        Some(a)
    }

    /// `gz = G z`; returns `(|rd|_inf, objective)` (see the type's doc).
    pub(super) fn eval(
        &mut self,
        prog: &NodeProgram,
        a: &[f64],
        lam: &[f64],
        gz: &mut [f64],
    ) -> (f64, f64) {
        let m = a.len();
        self.gram_mul(a);
        for i in 0..m {
            gz[i] = self.gz0[i] + self.ma[i];
            self.al[i] = a[i] + lam[i];
        }
        self.rd.copy_from_slice(&self.e0);
        prog.add_gt(&self.al, &mut self.rd);
        let rdn = self.rd.iter().fold(0.0f64, |x, v| x.max(v.abs()));
        let f = self.f0 + dot(&self.ye0, a) + 0.5 * dot(a, &self.ma);
        (rdn, f)
    }

    /// `ma = M x`.
    fn gram_mul(&mut self, x: &[f64]) {
        mat_vec(&self.d.gram, x, &mut self.ma);
    }

    /// Factorises `W^2 + M`.
    pub(super) fn factor(&mut self, prog: &NodeProgram, w: &[Scaling]) -> bool {
        self.d.factor(prog, Some(w))
    }

    /// The Newton direction at the point of the last [`Reduced::eval`]: `(da, dlambda, ds)`
    /// for the residual `rp` and the scaled complementarity right-hand side `rc`.
    pub(super) fn direction(
        &mut self,
        prog: &NodeProgram,
        w: &[Scaling],
        lt: &[f64],
        rp: &[f64],
        rc: &[f64],
        (da, dl, ds): (&mut [f64], &mut [f64], &mut [f64]),
    ) {
        let al = std::mem::take(&mut self.al);
        self.gram_mul(&al);
        self.al = al;
        // wt = W (lambda~ \ rc), kept in ds until the end.
        for (ci, c) in prog.cons.iter().enumerate() {
            let r = c.row..c.row + c.dim;
            jordan_inv(&lt[r.clone()], &rc[r.clone()], &mut ds[r.clone()]);
            w[ci].apply(&mut ds[r]);
        }
        for i in 0..dl.len() {
            dl[i] = rp[i] + ds[i] - self.ma[i];
        }
        self.d.dense_solve(dl);
        for i in 0..dl.len() {
            da[i] = -(self.al[i] + dl[i]);
        }
        for (ci, c) in prog.cons.iter().enumerate() {
            let mut v = [0.0; 4];
            v[..c.dim].copy_from_slice(&dl[c.row..c.row + c.dim]);
            w[ci].apply(&mut v[..c.dim]);
            w[ci].apply(&mut v[..c.dim]);
            for i in 0..c.dim {
                ds[c.row + i] -= v[i];
            }
        }
    }

    /// `z = z0 + Y a`.
    pub(super) fn primal(&self, a: &[f64]) -> Vec<f64> {
        let mut z = self.z0.clone();
        for (col, &u) in self.d.y.iter().zip(a) {
            if u != 0.0 {
                for (zi, yi) in z.iter_mut().zip(col) {
                    *zi += u * yi;
                }
            }
        }
        z
    }

    /// The equality KKT factor.
    pub(super) fn into_eq(self) -> EqSolver {
        self.d.eq
    }
}

impl Dual {
    /// The equality KKT factor.
    pub(super) fn into_eq(self) -> EqSolver {
        self.eq
    }

    /// Whether `K_eq` splits into axis chains (see [`EqSolver::split`]).
    pub(super) fn split(&self) -> bool {
        self.eq.split()
    }
}

/// `s - x . y`, subtracted term by term in order (the dense kernels' inner loop).
fn dot_from(mut s: f64, x: &[f64], y: &[f64]) -> f64 {
    for (a, b) in x.iter().zip(y) {
        s -= a * b;
    }
    s
}

/// [`dot_from`] of four rows against one `y` at once: `s[r] - rows[r] . y`, each sum in
/// order of `k` (four independent chains in one loop, so the subtractions overlap instead
/// of waiting on each other; bit for bit four calls of [`dot_from`]).
#[inline]
fn dot_from4(mut s: [f64; 4], rows: [&[f64]; 4], y: &[f64]) -> [f64; 4] {
    let n = y.len();
    let [r0, r1, r2, r3] = rows.map(|r| &r[..n]);
    for (k, &b) in y.iter().enumerate() {
        s[0] -= r0[k] * b;
        s[1] -= r1[k] * b;
        s[2] -= r2[k] * b;
        s[3] -= r3[k] * b;
    }
    s
}

/// Dense Cholesky (lower, in place, row-major `m x m`); `false` unless positive definite.
/// Left-looking: entry `(i, j)` is `(a_ij - sum_k<j l_ik l_jk) / l_jj`, subtracted term by
/// term in order of `k`. Four rows `i` are reduced together (four independent sums in one
/// loop, so the subtractions overlap instead of waiting on each other); each sum keeps its
/// own order, so the factor equals the row-by-row one bit for bit (`dense_kernels_are_exact`).
pub(super) fn dense_cholesky(a: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let (head, tail) = a.split_at_mut((j + 1) * m);
        let rj = &mut head[j * m..];
        let s = dot_from(rj[j], &rj[..j], &rj[..j]);
        if !(s > 0.0 && s.is_finite()) {
            return false;
        }
        let d = s.sqrt();
        rj[j] = d;
        let rj = &rj[..j];
        let mut rows = tail.chunks_exact_mut(4 * m);
        for quad in &mut rows {
            let (r0, rest) = quad.split_at_mut(m);
            let (r1, rest) = rest.split_at_mut(m);
            let (r2, r3) = rest.split_at_mut(m);
            let s = [r0[j], r1[j], r2[j], r3[j]];
            let [s0, s1, s2, s3] = dot_from4(s, [&*r0, &*r1, &*r2, &*r3], rj);
            r0[j] = s0 / d;
            r1[j] = s1 / d;
            r2[j] = s2 / d;
            r3[j] = s3 / d;
        }
        for ri in rows.into_remainder().chunks_exact_mut(m) {
            ri[j] = dot_from(ri[j], &ri[..j], rj) / d;
        }
    }
    true
}

/// `out = A x` for the row-major `m x m` matrix `a` (`m = x.len()`): each entry the sum
/// of `a_ik x_k` in order of `k` (as [`dot`]), four rows at a time (see [`dense_cholesky`]).
pub(super) fn mat_vec(a: &[f64], x: &[f64], out: &mut [f64]) {
    let m = x.len();
    // The empty sum of `Iterator::sum`, so that every entry equals `dot(row, x)` exactly.
    let zero: f64 = std::iter::empty::<f64>().sum();
    let mut rows = a[..m * out.len()].chunks_exact(4 * m);
    let mut outs = out.chunks_exact_mut(4);
    for (quad, o) in (&mut rows).zip(&mut outs) {
        let (r0, rest) = quad.split_at(m);
        let (r1, rest) = rest.split_at(m);
        let (r2, r3) = rest.split_at(m);
        let (mut s0, mut s1, mut s2, mut s3) = (zero, zero, zero, zero);
        for (k, &b) in x.iter().enumerate() {
            s0 += r0[k] * b;
            s1 += r1[k] * b;
            s2 += r2[k] * b;
            s3 += r3[k] * b;
        }
        o.copy_from_slice(&[s0, s1, s2, s3]);
    }
    for (row, o) in rows.remainder().chunks_exact(m).zip(outs.into_remainder()) {
        *o = dot(row, x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The interleaved kernels (`dense_cholesky`, `cholesky_solve`, `mat_vec`) give the
    /// row-by-row loops' results bit for bit (each sum in the same order), on
    /// pseudo-random positive definite matrices of every size up to 70 (remainders of the
    /// fours included); and they solve the system (the reference is not itself wrong).
    #[test]
    fn dense_kernels_are_exact() {
        let mut rng = crate::test_util::Rng(0x9e3779b97f4a7c15);
        let mut rnd = || rng.next() - 0.5;
        for m in 1..=70 {
            let b: Vec<f64> = (0..m * m).map(|_| rnd()).collect();
            // A = B B^T + m I (positive definite).
            let mut a = vec![0.0; m * m];
            for i in 0..m {
                for j in 0..m {
                    a[i * m + j] = dot(&b[i * m..(i + 1) * m], &b[j * m..(j + 1) * m])
                        + if i == j { m as f64 } else { 0.0 };
                }
            }
            let x: Vec<f64> = (0..m).map(|_| rnd()).collect();
            // Reference: row by row.
            let mut r = a.clone();
            for j in 0..m {
                let (head, tail) = r.split_at_mut((j + 1) * m);
                let rj = &mut head[j * m..];
                let d = dot_from(rj[j], &rj[..j], &rj[..j]).sqrt();
                rj[j] = d;
                for ri in tail.chunks_exact_mut(m) {
                    ri[j] = dot_from(ri[j], &ri[..j], &rj[..j]) / d;
                }
            }
            let mut l = a.clone();
            assert!(dense_cholesky(&mut l, m));
            for i in 0..m {
                for j in 0..=i {
                    assert_eq!(
                        l[i * m + j].to_bits(),
                        r[i * m + j].to_bits(),
                        "{m}: {i} {j}"
                    );
                }
            }
            let mut t = x.clone();
            cholesky_solve(&l, &mut t);
            let mut u = x.clone();
            for i in 0..m {
                u[i] = dot_from(u[i], &r[i * m..i * m + i], &u[..i]) / r[i * m + i];
            }
            for i in (0..m).rev() {
                let mut s = u[i];
                for k in (i + 1)..m {
                    s -= r[k * m + i] * u[k];
                }
                u[i] = s / r[i * m + i];
            }
            assert_eq!(t, u, "{m}: solve");
            let mut ax = vec![0.0; m];
            mat_vec(&a, &t, &mut ax);
            for i in 0..m {
                assert!(
                    (ax[i] - x[i]).abs() <= 1e-12 * m as f64,
                    "{m}: residual {i}"
                );
                assert_eq!(
                    ax[i].to_bits(),
                    dot(&a[i * m..(i + 1) * m], &t).to_bits(),
                    "{m}: mat_vec {i}"
                );
            }
        }
    }

    /// The axis-split `K_eq^-1` equals the unsplit block factor, and the reduced start
    /// `z0 + Y (I + G Y)^-1 (h - G z0)` solves `(K_eq + G^T G) z = -q + G^T h`.
    #[test]
    fn split_and_woodbury_solves_match_the_banded_factor() {
        let p = crate::translation::banded_ipm::tests::program(6, 5, true);
        let prog = NodeProgram::new(&p).unwrap();
        let eq = EqSolver::new(&prog).unwrap();
        assert_eq!(eq.chains.len(), 3);
        let n = prog.p.size();
        let b: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let mut x = b.clone();
        eq.solve(&mut x);
        let mut lu = BlockLu::new(&prog.p);
        assert!(lu.factor(&prog.p));
        let mut y = b.clone();
        lu.solve(&mut y);
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..n {
            assert!(
                (x[i] - y[i]).abs() <= 1e-9 * scale,
                "{i}: {} vs {}",
                x[i],
                y[i]
            );
        }
        // The reduced start (W = I) is the banded solve of (K_eq + G^T G) z = -q + G^T h.
        let h: Vec<f64> = prog
            .cons
            .iter()
            .flat_map(|c| c.h[..c.dim].to_vec())
            .collect();
        let mut red = Reduced::new(&prog, Dual::new(&prog).unwrap());
        let a = red.start(&prog, &h).unwrap();
        let z = red.primal(&a);
        let mut k = prog.p.clone();
        for c in &prog.cons {
            let w = c.g.len() / c.dim;
            let mut s = vec![0.0; w * w];
            for r in 0..c.dim {
                for i in 0..w {
                    for j in 0..w {
                        s[i * w + j] += c.g[r * w + i] * c.g[r * w + j];
                    }
                }
            }
            k.add_segment(c.seg, &s);
        }
        let mut lu = BlockLu::new(&k);
        assert!(lu.factor(&k));
        let mut zb: Vec<f64> = prog.q.iter().map(|v| -v).collect();
        prog.add_gt(&h, &mut zb);
        lu.solve(&mut zb);
        let zs = zb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..n {
            assert!(
                (z[i] - zb[i]).abs() <= 1e-8 * zs,
                "{i}: {} vs {}",
                z[i],
                zb[i]
            );
        }
    }
}
