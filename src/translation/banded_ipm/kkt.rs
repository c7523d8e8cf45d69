//! Symmetric block-tridiagonal matrices over the knots and their block Cholesky factor:
//! the reduced KKT matrix `P + G^T W^-2 G` of one interior-point iteration. Block `k` has
//! the size `m_k` of knot `k`'s free variables (at most 12: three axes, four orders), so one
//! factorisation costs O(segments).

/// Calls `$body` with `$m` bound to `$n`, a literal for the usual block sizes (knot blocks
/// of 12 and 9, axis-chain blocks of 4), so that the `#[inline(always)]` kernels it calls
/// unroll and vectorise; the sums are the same in every arm.
macro_rules! sized {
    ($n:expr, |$m:ident| $body:expr) => {
        match $n {
            12 => {
                let $m = 12;
                $body
            }
            9 => {
                let $m = 9;
                $body
            }
            4 => {
                let $m = 4;
                $body
            }
            n => {
                let $m = n;
                $body
            }
        }
    };
}

/// A symmetric block-tridiagonal matrix: diagonal blocks `d[k]` (`m_k x m_k`, row-major, both
/// triangles) and off-diagonal blocks `b[k]` (`m_k x m_{k+1}`, row-major: block (k, k+1)).
#[derive(Clone, Debug)]
pub(crate) struct BlockTri {
    /// Size of each block.
    pub nb: Vec<usize>,
    /// The leading `m[k]` entries of block `k` are knot `k`'s free variables `z_k` (the rest
    /// are multipliers of equality rows).
    pub m: Vec<usize>,
    /// Offset of knot `k`'s variables in the full vector.
    pub off: Vec<usize>,
    pub d: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
}

impl BlockTri {
    /// The zero matrix with blocks of sizes `nb`, the first `m[k]` of block `k` variables.
    pub(super) fn zeros(nb: &[usize], m: &[usize]) -> BlockTri {
        let mut off = Vec::with_capacity(nb.len() + 1);
        let mut o = 0;
        for &nk in nb {
            off.push(o);
            o += nk;
        }
        off.push(o);
        BlockTri {
            nb: nb.to_vec(),
            m: m.to_vec(),
            off,
            d: nb.iter().map(|&nk| vec![0.0; nk * nk]).collect(),
            b: nb.windows(2).map(|w| vec![0.0; w[0] * w[1]]).collect(),
        }
    }

    /// Position in the full vector of entry `i` of `[z_j; z_{j+1}]`.
    pub(super) fn seg_index(&self, j: usize, i: usize) -> usize {
        if i < self.m[j] {
            self.off[j] + i
        } else {
            self.off[j + 1] + i - self.m[j]
        }
    }

    /// Adds `v` at entry (global row `r` in block `kr`, global column `c` in block `kc`),
    /// `kc` in `kr - 1 ..= kr + 1`, and its mirror.
    pub(super) fn add_sym(&mut self, kr: usize, lr: usize, kc: usize, lc: usize, v: f64) {
        if kr == kc {
            let n = self.nb[kr];
            self.d[kr][lr * n + lc] += v;
            if lr != lc {
                self.d[kr][lc * n + lr] += v;
            }
        } else if kc == kr + 1 {
            let n1 = self.nb[kc];
            self.b[kr][lr * n1 + lc] += v;
        } else {
            let n1 = self.nb[kr];
            self.b[kc][lc * n1 + lr] += v;
        }
    }

    /// Total number of variables.
    pub(super) fn size(&self) -> usize {
        *self.off.last().unwrap_or(&0)
    }

    /// Copies the values of `other` (same block sizes) into `self`.
    pub(super) fn copy_from(&mut self, other: &BlockTri) {
        for (a, b) in self.d.iter_mut().zip(&other.d) {
            a.copy_from_slice(b);
        }
        for (a, b) in self.b.iter_mut().zip(&other.b) {
            a.copy_from_slice(b);
        }
    }

    /// Adds a symmetric `w x w` matrix `s` (row-major) over the variables of knots `j` and
    /// `j + 1` (`w = m_j + m_{j+1}`, in that order): a segment's contribution.
    pub(super) fn add_segment(&mut self, j: usize, s: &[f64]) {
        let (m0, m1) = (self.m[j], self.m[j + 1]);
        let (n0, n1) = (self.nb[j], self.nb[j + 1]);
        let w = m0 + m1;
        for r in 0..m0 {
            for c in 0..m0 {
                self.d[j][r * n0 + c] += s[r * w + c];
            }
            for c in 0..m1 {
                self.b[j][r * n1 + c] += s[r * w + m0 + c];
            }
        }
        for r in 0..m1 {
            for c in 0..m1 {
                self.d[j + 1][r * n1 + c] += s[(m0 + r) * w + m0 + c];
            }
        }
    }

    /// `y = A x`.
    pub(super) fn mul(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        let n = self.nb.len();
        for k in 0..n {
            let (mk, ok) = (self.nb[k], self.off[k]);
            let m1 = if k + 1 < n { self.nb[k + 1] } else { 0 };
            sized!(mk, |mk| sized!(m1, |m1| mul_block(
                self, k, mk, m1, ok, x, y
            )));
        }
    }
}

/// Block row `k` of [`BlockTri::mul`]: `y_k += D_k x_k + B_k x_{k+1}`, `y_{k+1} += B_k^T
/// x_k` (`mk`, `m1` the sizes of blocks `k` and `k + 1`, `m1 = 0` for the last block), each
/// sum in the order of the plain loops (row by row, columns ascending) so that the result
/// does not depend on the block sizes being constants.
#[inline(always)]
fn mul_block(a: &BlockTri, k: usize, mk: usize, m1: usize, ok: usize, x: &[f64], y: &mut [f64]) {
    let d = &a.d[k][..mk * mk];
    let xk = &x[ok..ok + mk];
    let (yk, y1) = y[ok..].split_at_mut(mk);
    for (yr, row) in yk.iter_mut().zip(d.chunks_exact(mk.max(1))) {
        *yr += dot(row, xk);
    }
    if m1 == 0 {
        return;
    }
    let o1 = ok + mk;
    let b = &a.b[k][..mk * m1];
    let x1 = &x[o1..o1 + m1];
    let y1 = &mut y1[..m1];
    for ((yr, row), &xr) in yk.iter_mut().zip(b.chunks_exact(m1)).zip(xk) {
        // y_{k+1} += row^T x_k[r] (entry by entry, r ascending), y_k[r] += row . x_{k+1}.
        for (yc, &v) in y1.iter_mut().zip(row) {
            *yc += v * xr;
        }
        *yr += dot(row, x1);
    }
}

/// `sum_i a_i b_i` from 0, `i` ascending (the plain loop's rounding).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (u, v) in a.iter().zip(b) {
        s += u * v;
    }
    s
}

/// Block LU factor of a symmetric block-tridiagonal matrix (indefinite allowed, e.g. the KKT
/// matrix of equality rows): `S_k = D_k - B_{k-1}^T S_{k-1}^-1 B_{k-1}`, each `S_k` by dense
/// LU with partial pivoting, `F_k = S_k^-1 B_k`. No pivoting across blocks: a singular leading
/// block is a failure (the caller falls back).
#[derive(Clone, Debug)]
pub(crate) struct BlockLu {
    nb: Vec<usize>,
    off: Vec<usize>,
    /// LU of `S_k` (row-major, unit lower part below the diagonal) and its row pivots.
    lu: Vec<Vec<f64>>,
    piv: Vec<Vec<usize>>,
    f: Vec<Vec<f64>>,
    /// `S_k^-1` (row-major), for the solves with several right-hand sides.
    inv: Vec<Vec<f64>>,
}

/// Relative pivot tolerance of the block LU (over the largest entry of the block).
const PIVOT_TOL: f64 = 1e-300;

impl BlockLu {
    /// Storage for factors of matrices with the block sizes of `a`.
    pub(super) fn new(a: &BlockTri) -> BlockLu {
        BlockLu {
            nb: a.nb.clone(),
            off: a.off.clone(),
            lu: a.d.clone(),
            piv: a.nb.iter().map(|&n| vec![0; n]).collect(),
            f: a.b.clone(),
            inv: a
                .nb
                .iter()
                .map(|&n| {
                    if n <= INV_MAX {
                        vec![0.0; n * n]
                    } else {
                        Vec::new()
                    }
                })
                .collect(),
        }
    }

    /// Factorises `a`; `false` when a pivot block is (numerically) singular, or when this
    /// thread's deadline ([`crate::numerics::deadline`]) has passed at one of the checks
    /// every [`DEADLINE_BLOCKS`] blocks (a node solve then ends as interrupted: at 10,000
    /// segments one factorisation is a large part of an interior-point iteration).
    pub(super) fn factor(&mut self, a: &BlockTri) -> bool {
        let n = self.nb.len();
        for k in 0..n {
            if k > 0 && k % DEADLINE_BLOCKS == 0 && crate::numerics::deadline::passed() {
                return false;
            }
            let np = if k > 0 { self.nb[k - 1] } else { 0 };
            let n1 = if k + 1 < n { self.nb[k + 1] } else { 0 };
            if !sized!(self.nb[k], |nk| self.factor_block(a, k, np, nk, n1)) {
                return false;
            }
        }
        true
    }

    /// Block `k` of [`BlockLu::factor`] (`np`, `nk`, `n1` the sizes of blocks `k - 1`, `k`,
    /// `k + 1`, 0 where there is none): `S_k`, its LU, `S_k^-1` (small blocks) and `F_k`.
    #[inline(always)]
    fn factor_block(&mut self, a: &BlockTri, k: usize, np: usize, nk: usize, n1: usize) -> bool {
        let s = &mut self.lu[k][..nk * nk];
        s.copy_from_slice(&a.d[k]);
        if k > 0 && np > 0 && nk > 0 {
            // S = D_k - B_{k-1}^T F_{k-1}: entry (r, c) subtracts the sum over q ascending
            // of b[q][r] f[q][c] (accumulated for all c of row r at once).
            let (b, f) = (&a.b[k - 1][..np * nk], &self.f[k - 1][..np * nk]);
            let mut acc = [0.0; ACC_MAX];
            let mut heap = Vec::new();
            let t = scratch(&mut acc, &mut heap, nk);
            for (r, srow) in s.chunks_exact_mut(nk).enumerate() {
                t.iter_mut().for_each(|v| *v = 0.0);
                for (bq, fq) in b.chunks_exact(nk).zip(f.chunks_exact(nk)) {
                    let v = bq[r];
                    for (tc, &fc) in t.iter_mut().zip(fq) {
                        *tc += v * fc;
                    }
                }
                for (sc, &tc) in srow.iter_mut().zip(t.iter()) {
                    *sc -= tc;
                }
            }
        }
        if !lu_in_place(s, &mut self.piv[k], nk) {
            return false;
        }
        let (lu, piv) = (&self.lu[k][..nk * nk], &self.piv[k][..nk]);
        if nk <= INV_MAX {
            // S_k^-1: the identity's columns solved together.
            let inv = &mut self.inv[k][..nk * nk];
            inv.iter_mut().for_each(|v| *v = 0.0);
            for c in 0..nk {
                inv[c * nk + c] = 1.0;
            }
            lu_solve_cols(lu, piv, nk, inv, nk);
        }
        if n1 > 0 {
            // F_k = S_k^-1 B_k: B_k's columns solved together (row-major is interleaved).
            let f = &mut self.f[k][..nk * n1];
            f.copy_from_slice(&a.b[k]);
            lu_solve_cols(lu, piv, nk, f, n1);
        }
        true
    }

    /// Solves `A x = b` in place.
    pub(super) fn solve(&self, x: &mut [f64]) {
        let n = self.nb.len();
        // Forward: y_k = r_k - F_{k-1}^T y_{k-1}.
        for k in 1..n {
            let np = self.nb[k - 1];
            sized!(self.nb[k], |nk| self.forward_block(k, np, nk, x));
        }
        // Backward: x_k = S_k^-1 y_k - F_k x_{k+1}.
        for k in (0..n).rev() {
            let n1 = if k + 1 < n { self.nb[k + 1] } else { 0 };
            sized!(self.nb[k], |nk| self.backward_block(k, nk, n1, x));
        }
    }

    /// `y_k = r_k - F_{k-1}^T y_{k-1}` of [`BlockLu::solve`]: entry `r` subtracts the sum
    /// over `q` ascending of `f[q][r] y_{k-1}[q]`.
    #[inline(always)]
    fn forward_block(&self, k: usize, np: usize, nk: usize, x: &mut [f64]) {
        let (ok, op) = (self.off[k], self.off[k - 1]);
        let f = &self.f[k - 1][..np * nk];
        let (head, tail) = x.split_at_mut(ok);
        let (prev, xk) = (&head[op..op + np], &mut tail[..nk]);
        let mut acc = [0.0; ACC_MAX];
        let mut heap = Vec::new();
        let t = scratch(&mut acc, &mut heap, nk);
        for (fq, &pq) in f.chunks_exact(nk.max(1)).zip(prev) {
            for (tr, &v) in t.iter_mut().zip(fq) {
                *tr += v * pq;
            }
        }
        for (xr, &tr) in xk.iter_mut().zip(t.iter()) {
            *xr -= tr;
        }
    }

    /// `x_k = S_k^-1 y_k - F_k x_{k+1}` of [`BlockLu::solve`] (`n1 = 0` for the last block).
    #[inline(always)]
    fn backward_block(&self, k: usize, nk: usize, n1: usize, x: &mut [f64]) {
        let ok = self.off[k];
        let (head, tail) = x.split_at_mut(ok + nk);
        let xk = &mut head[ok..];
        lu_solve(&self.lu[k][..nk * nk], &self.piv[k][..nk], nk, xk);
        if n1 > 0 {
            let f = &self.f[k][..nk * n1];
            let x1 = &tail[..n1];
            for (xr, row) in xk.iter_mut().zip(f.chunks_exact(n1)) {
                *xr -= dot(row, x1);
            }
        }
    }

    /// Solves `A X = B` in place for `r` right-hand sides stored interleaved (entry `i` of
    /// right-hand side `c` at `x[r i + c]`).
    pub(super) fn solve_n(&self, x: &mut [f64], r: usize) {
        let n = self.nb.len();
        // Forward: y_k = r_k - F_{k-1}^T y_{k-1}.
        for k in 1..n {
            let (nk, ok) = (self.nb[k], self.off[k]);
            let (np, op) = (self.nb[k - 1], self.off[k - 1]);
            let f = &self.f[k - 1];
            let (head, tail) = x.split_at_mut(r * ok);
            let prev = &head[r * op..r * (op + np)];
            for i in 0..nk {
                for q in 0..np {
                    let v = f[q * nk + i];
                    if v != 0.0 {
                        for c in 0..r {
                            tail[r * i + c] -= v * prev[r * q + c];
                        }
                    }
                }
            }
        }
        // Backward: x_k = S_k^-1 y_k - F_k x_{k+1}.
        for k in (0..n).rev() {
            let (nk, ok) = (self.nb[k], self.off[k]);
            let (head, tail) = x.split_at_mut(r * (ok + nk));
            let xk = &mut head[r * ok..];
            if r == 1 || nk > INV_MAX {
                lu_solve_n(&self.lu[k], &self.piv[k], nk, xk, r);
            } else {
                inv_mul(&self.inv[k], nk, xk, r);
            }
            if k + 1 < n {
                let n1 = self.nb[k + 1];
                let f = &self.f[k];
                let next = &tail[..r * n1];
                for i in 0..nk {
                    for q in 0..n1 {
                        let v = f[i * n1 + q];
                        if v != 0.0 {
                            for c in 0..r {
                                xk[r * i + c] -= v * next[r * q + c];
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Dense LU with partial pivoting of `a` (`m x m`, row-major) in place.
#[inline(always)]
fn lu_in_place(a: &mut [f64], piv: &mut [usize], m: usize) -> bool {
    let amax = a.iter().fold(0.0f64, |x, v| x.max(v.abs()));
    if !amax.is_finite() {
        return false;
    }
    for j in 0..m {
        let mut p = j;
        for r in (j + 1)..m {
            if a[r * m + j].abs() > a[p * m + j].abs() {
                p = r;
            }
        }
        if !(a[p * m + j].abs() > PIVOT_TOL * amax.min(1.0)) {
            return false;
        }
        piv[j] = p;
        if p != j {
            for c in 0..m {
                a.swap(j * m + c, p * m + c);
            }
        }
        let d = a[j * m + j];
        for r in (j + 1)..m {
            let l = a[r * m + j] / d;
            a[r * m + j] = l;
            if l != 0.0 {
                for c in (j + 1)..m {
                    a[r * m + c] -= l * a[j * m + c];
                }
            }
        }
    }
    true
}

/// Solves with an [`lu_in_place`] factor.
#[inline(always)]
fn lu_solve(lu: &[f64], piv: &[usize], m: usize, b: &mut [f64]) {
    // The factorisation swapped whole rows (multipliers included): all interchanges first.
    for j in 0..m {
        b.swap(j, piv[j]);
    }
    for j in 0..m {
        let bj = b[j];
        for r in (j + 1)..m {
            b[r] -= lu[r * m + j] * bj;
        }
    }
    for r in (0..m).rev() {
        let mut s = b[r];
        for c in (r + 1)..m {
            s -= lu[r * m + c] * b[c];
        }
        b[r] = s / lu[r * m + r];
    }
}

/// [`lu_solve`] for `r` right-hand sides stored interleaved (entry `i` of right-hand side
/// `c` at `b[r i + c]`), each with exactly [`lu_solve`]'s operations in its order (no
/// skipped zeros, unlike [`lu_solve_n`]), so that every column gets the same bits.
#[inline(always)]
fn lu_solve_cols(lu: &[f64], piv: &[usize], m: usize, b: &mut [f64], r: usize) {
    let b = &mut b[..m * r];
    for j in 0..m {
        if piv[j] != j {
            let (lo, hi) = b.split_at_mut(piv[j] * r);
            lo[j * r..(j + 1) * r].swap_with_slice(&mut hi[..r]);
        }
    }
    // Forward: for j ascending, row i > j loses l_ij times row j.
    for j in 0..m {
        let (done, rest) = b.split_at_mut((j + 1) * r);
        let bj = &done[j * r..];
        for (i, bi) in rest.chunks_exact_mut(r).enumerate() {
            let l = lu[(j + 1 + i) * m + j];
            for (x, &y) in bi.iter_mut().zip(bj) {
                *x -= l * y;
            }
        }
    }
    // Backward: row i loses u_ik times row k for k ascending past i, then over u_ii.
    for i in (0..m).rev() {
        let (head, solved) = b.split_at_mut((i + 1) * r);
        let bi = &mut head[i * r..];
        for (k, bk) in solved.chunks_exact(r).enumerate() {
            let u = lu[i * m + i + 1 + k];
            for (x, &y) in bi.iter_mut().zip(bk) {
                *x -= u * y;
            }
        }
        let d = lu[i * m + i];
        bi.iter_mut().for_each(|x| *x /= d);
    }
}

/// Largest block whose scratch row lives on the stack (the knot blocks have at most 15
/// entries: twelve free derivatives and three snap multipliers).
const ACC_MAX: usize = 16;

/// Blocks between two looks at the deadline in [`BlockLu::factor`] (a factorisation of
/// fewer blocks never looks: small node programs pay nothing).
const DEADLINE_BLOCKS: usize = 256;

/// `n` zeros on the stack (`acc`) or, past [`ACC_MAX`], in `heap`.
#[inline(always)]
fn scratch<'a>(acc: &'a mut [f64; ACC_MAX], heap: &'a mut Vec<f64>, n: usize) -> &'a mut [f64] {
    if n <= ACC_MAX {
        &mut acc[..n]
    } else {
        heap.resize(n, 0.0);
        &mut heap[..]
    }
}

/// Largest pivot block whose inverse is stored (the axis chains' blocks are at most 5).
const INV_MAX: usize = 8;

/// `b <- S^-1 b` by the stored inverse (`m x m`), for `r` interleaved right-hand sides.
fn inv_mul(inv: &[f64], m: usize, b: &mut [f64], r: usize) {
    let mut buf = [0.0; 4 * INV_MAX];
    let mut heap = Vec::new();
    let y = if m * r <= buf.len() {
        &mut buf[..m * r]
    } else {
        heap.resize(m * r, 0.0);
        &mut heap[..]
    };
    for i in 0..m {
        let row = &inv[i * m..(i + 1) * m];
        for (k, &v) in row.iter().enumerate() {
            for c in 0..r {
                y[r * i + c] += v * b[r * k + c];
            }
        }
    }
    b[..m * r].copy_from_slice(y);
}

/// [`lu_solve`] for `r` interleaved right-hand sides.
fn lu_solve_n(lu: &[f64], piv: &[usize], m: usize, b: &mut [f64], r: usize) {
    // The factorisation swapped whole rows (multipliers included): all interchanges first.
    for j in 0..m {
        if piv[j] != j {
            for c in 0..r {
                b.swap(r * j + c, r * piv[j] + c);
            }
        }
    }
    for j in 0..m {
        for i in (j + 1)..m {
            let l = lu[i * m + j];
            if l != 0.0 {
                for c in 0..r {
                    b[r * i + c] -= l * b[r * j + c];
                }
            }
        }
    }
    for i in (0..m).rev() {
        for k in (i + 1)..m {
            let u = lu[i * m + k];
            if u != 0.0 {
                for c in 0..r {
                    b[r * i + c] -= u * b[r * k + c];
                }
            }
        }
        let d = lu[i * m + i];
        for c in 0..r {
            b[r * i + c] /= d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random SPD block-tridiagonal matrix solved by the block factor agrees with a dense
    /// solve of the same matrix (nalgebra LU).
    #[test]
    fn block_lu_matches_dense_solve() {
        let m = [3usize, 0, 5, 2, 4];
        let nb = [3usize, 1, 6, 2, 4];
        let mut a = BlockTri::zeros(&nb, &m);
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for j in 0..m.len() - 1 {
            let w = m[j] + m[j + 1];
            // s = R R^T + I: SPD segment contribution.
            let r: Vec<f64> = (0..w * w).map(|_| rnd()).collect();
            let mut s = vec![0.0; w * w];
            for i in 0..w {
                for k in 0..w {
                    s[i * w + k] = (0..w).map(|q| r[i * w + q] * r[k * w + q]).sum::<f64>();
                }
                s[i * w + i] += 1.0;
            }
            a.add_segment(j, &s);
        }
        // Equality rows (multipliers in blocks 1 and 2) across neighbouring blocks.
        a.add_sym(1, 0, 0, 1, 0.7);
        a.add_sym(1, 0, 2, 3, -1.3);
        a.add_sym(2, 5, 2, 0, 0.4);
        a.add_sym(2, 5, 3, 1, 2.0);
        let nz = a.size();
        let mut dense = nalgebra::DMatrix::<f64>::zeros(nz, nz);
        for c in 0..nz {
            let mut e = vec![0.0; nz];
            e[c] = 1.0;
            let mut y = vec![0.0; nz];
            a.mul(&e, &mut y);
            for r in 0..nz {
                dense[(r, c)] = y[r];
            }
        }
        assert!((dense.clone() - dense.transpose()).amax() < 1e-14);
        let b: Vec<f64> = (0..nz).map(|_| rnd()).collect();
        let mut f = BlockLu::new(&a);
        assert!(f.factor(&a));
        let mut x = b.clone();
        f.solve(&mut x);
        let xd = dense.lu().solve(&nalgebra::DVector::from_vec(b)).unwrap();
        for i in 0..nz {
            assert!((x[i] - xd[i]).abs() < 1e-10, "{i}: {} vs {}", x[i], xd[i]);
        }
    }

    /// The plain loops the kernels replaced (one column at a time, no constant sizes): the
    /// reference for [`kernels_give_the_bits_of_the_plain_loops`].
    mod plain {
        use super::super::{BlockTri, INV_MAX, lu_in_place, lu_solve};

        pub(super) struct Factor {
            pub lu: Vec<Vec<f64>>,
            pub piv: Vec<Vec<usize>>,
            pub f: Vec<Vec<f64>>,
            pub inv: Vec<Vec<f64>>,
        }

        pub(super) fn mul(a: &BlockTri, x: &[f64], y: &mut [f64]) {
            y.iter_mut().for_each(|v| *v = 0.0);
            let n = a.nb.len();
            for k in 0..n {
                let (mk, ok) = (a.nb[k], a.off[k]);
                for r in 0..mk {
                    let mut s = 0.0;
                    for c in 0..mk {
                        s += a.d[k][r * mk + c] * x[ok + c];
                    }
                    y[ok + r] += s;
                }
                if k + 1 < n {
                    let (m1, o1) = (a.nb[k + 1], a.off[k + 1]);
                    for r in 0..mk {
                        let mut s = 0.0;
                        for c in 0..m1 {
                            let v = a.b[k][r * m1 + c];
                            s += v * x[o1 + c];
                            y[o1 + c] += v * x[ok + r];
                        }
                        y[ok + r] += s;
                    }
                }
            }
        }

        pub(super) fn factor(a: &BlockTri) -> Option<Factor> {
            let n = a.nb.len();
            let mut out = Factor {
                lu: a.d.clone(),
                piv: a.nb.iter().map(|&n| vec![0; n]).collect(),
                f: a.b.clone(),
                inv: a.d.clone(),
            };
            for k in 0..n {
                let nk = a.nb[k];
                let s = &mut out.lu[k];
                s.copy_from_slice(&a.d[k]);
                if k > 0 {
                    let np = a.nb[k - 1];
                    let (b, f) = (&a.b[k - 1], &out.f[k - 1]);
                    for r in 0..nk {
                        for c in 0..nk {
                            let mut t = 0.0;
                            for q in 0..np {
                                t += b[q * nk + r] * f[q * nk + c];
                            }
                            s[r * nk + c] -= t;
                        }
                    }
                }
                if !lu_in_place(s, &mut out.piv[k], nk) {
                    return None;
                }
                for c in 0..nk * usize::from(nk <= INV_MAX) {
                    let mut col = vec![0.0; nk];
                    col[c] = 1.0;
                    lu_solve(&out.lu[k], &out.piv[k], nk, &mut col);
                    for r in 0..nk {
                        out.inv[k][r * nk + c] = col[r];
                    }
                }
                if k + 1 < n {
                    let n1 = a.nb[k + 1];
                    let f = &mut out.f[k];
                    f.copy_from_slice(&a.b[k]);
                    let mut col = vec![0.0; nk];
                    for c in 0..n1 {
                        for r in 0..nk {
                            col[r] = f[r * n1 + c];
                        }
                        lu_solve(&out.lu[k], &out.piv[k], nk, &mut col);
                        for r in 0..nk {
                            f[r * n1 + c] = col[r];
                        }
                    }
                }
            }
            Some(out)
        }

        pub(super) fn solve(a: &BlockTri, fa: &Factor, x: &mut [f64]) {
            let n = a.nb.len();
            for k in 1..n {
                let (nk, ok) = (a.nb[k], a.off[k]);
                let (np, op) = (a.nb[k - 1], a.off[k - 1]);
                let f = &fa.f[k - 1];
                for r in 0..nk {
                    let mut s = 0.0;
                    for q in 0..np {
                        s += f[q * nk + r] * x[op + q];
                    }
                    x[ok + r] -= s;
                }
            }
            for k in (0..n).rev() {
                let (nk, ok) = (a.nb[k], a.off[k]);
                lu_solve(&fa.lu[k], &fa.piv[k], nk, &mut x[ok..ok + nk]);
                if k + 1 < n {
                    let (n1, o1) = (a.nb[k + 1], a.off[k + 1]);
                    let f = &fa.f[k];
                    for r in 0..nk {
                        let mut s = 0.0;
                        for c in 0..n1 {
                            s += f[r * n1 + c] * x[o1 + c];
                        }
                        x[ok + r] -= s;
                    }
                }
            }
        }
    }

    /// A random symmetric indefinite block-tridiagonal matrix with the given block sizes
    /// (dominant diagonal with mixed signs, some exact zeros and signed zeros), for the
    /// tests below.
    fn random_tri(nb: &[usize], seed: u64) -> BlockTri {
        let mut a = BlockTri::zeros(nb, nb);
        let mut seed = seed;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5;
            match seed % 11 {
                0 => 0.0,
                1 => -0.0,
                _ => u,
            }
        };
        for k in 0..nb.len() {
            let n = nb[k];
            for r in 0..n {
                for c in 0..=r {
                    let v = if r == c {
                        (if (r + k) % 3 == 0 { -1.0 } else { 1.0 }) * (4.0 + rnd().abs())
                    } else {
                        rnd()
                    };
                    a.add_sym(k, r, k, c, v);
                }
                if k + 1 < nb.len() {
                    for c in 0..nb[k + 1] {
                        a.add_sym(k, r, k + 1, c, rnd());
                    }
                }
            }
        }
        a
    }

    fn bits(x: &[f64]) -> Vec<u64> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    /// The kernels (rows at once, block sizes as constants) give the plain loops' results
    /// bit for bit: factor (LU, pivots, `F_k`, the small blocks' inverses), solve and product,
    /// on every block size the dispatch has an arm for (12, 9, 4), others (0, 1, 3, 5) and
    /// one past the stack scratch (17).
    #[test]
    fn kernels_give_the_bits_of_the_plain_loops() {
        let nb = [0usize, 12, 9, 12, 12, 4, 4, 5, 17, 12, 9, 3, 1, 0, 9, 12, 0];
        for seed in 1..6u64 {
            let a = random_tri(&nb, seed);
            let reference = plain::factor(&a).expect("nonsingular");
            let mut f = BlockLu::new(&a);
            assert!(f.factor(&a));
            for k in 0..nb.len() {
                assert_eq!(bits(&f.lu[k]), bits(&reference.lu[k]), "LU of block {k}");
                assert_eq!(f.piv[k], reference.piv[k], "pivots of block {k}");
                if k + 1 < nb.len() {
                    assert_eq!(bits(&f.f[k]), bits(&reference.f[k]), "F of block {k}");
                }
                if nb[k] <= INV_MAX {
                    assert_eq!(bits(&f.inv[k]), bits(&reference.inv[k]), "inverse {k}");
                }
            }
            let x: Vec<f64> = (0..a.size())
                .map(|i| ((i * 37 % 23) as f64 - 11.0) / 7.0)
                .collect();
            let (mut y, mut y0) = (vec![1.0; a.size()], vec![2.0; a.size()]);
            a.mul(&x, &mut y);
            plain::mul(&a, &x, &mut y0);
            assert_eq!(bits(&y), bits(&y0), "product");
            let (mut s, mut s0) = (x.clone(), x.clone());
            f.solve(&mut s);
            plain::solve(&a, &reference, &mut s0);
            assert_eq!(bits(&s), bits(&s0), "solve");
            // And it is a solve: A s = x.
            a.mul(&s, &mut y);
            for (u, v) in y.iter().zip(&x) {
                assert!((u - v).abs() < 1e-9, "{u} vs {v}");
            }
        }
    }

    /// Past this thread's deadline a factorisation of more than [`DEADLINE_BLOCKS`] blocks
    /// stops (`false`, the node solve then ends as interrupted) and a shorter one does not
    /// look; without a deadline, or before it, the same factor is computed.
    #[test]
    fn factor_stops_at_the_deadline() {
        use crate::numerics::deadline::within;
        use std::time::{Duration, Instant};
        let long = random_tri(&vec![12; DEADLINE_BLOCKS + 2], 9);
        let short = random_tri(&vec![12; DEADLINE_BLOCKS], 9);
        let past = Some(Instant::now());
        let later = Some(Instant::now() + Duration::from_secs(3600));
        let mut f = BlockLu::new(&long);
        assert!(f.factor(&long));
        let lu = f.lu.clone();
        assert!(!within(past, || f.factor(&long)));
        assert!(within(later, || f.factor(&long)));
        assert_eq!(f.lu, lu);
        let mut g = BlockLu::new(&short);
        assert!(within(past, || g.factor(&short)));
    }
}
