//! Symmetric block-tridiagonal matrices over the knots and their block Cholesky factor:
//! the reduced KKT matrix `P + G^T W^-2 G` of one interior-point iteration. Block `k` has
//! the size `m_k` of knot `k`'s free variables (at most 12: three axes, four orders), so one
//! factorisation costs O(segments).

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
            for r in 0..mk {
                let mut s = 0.0;
                for c in 0..mk {
                    s += self.d[k][r * mk + c] * x[ok + c];
                }
                y[ok + r] += s;
            }
            if k + 1 < n {
                let (m1, o1) = (self.nb[k + 1], self.off[k + 1]);
                for r in 0..mk {
                    let mut s = 0.0;
                    for c in 0..m1 {
                        let v = self.b[k][r * m1 + c];
                        s += v * x[o1 + c];
                        y[o1 + c] += v * x[ok + r];
                    }
                    y[ok + r] += s;
                }
            }
        }
    }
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
            inv: a.d.clone(),
        }
    }

    /// Factorises `a`; `false` when a pivot block is (numerically) singular.
    pub(super) fn factor(&mut self, a: &BlockTri) -> bool {
        let n = self.nb.len();
        for k in 0..n {
            let nk = self.nb[k];
            let s = &mut self.lu[k];
            s.copy_from_slice(&a.d[k]);
            if k > 0 {
                // S = D_k - B_{k-1}^T F_{k-1}
                let np = self.nb[k - 1];
                let (b, f) = (&a.b[k - 1], &self.f[k - 1]);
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
            if !lu_in_place(s, &mut self.piv[k], nk) {
                return false;
            }
            let inv = &mut self.inv[k];
            let mut col = [0.0; INV_MAX];
            let col = &mut col[..nk.min(INV_MAX)];
            for c in 0..nk * usize::from(nk <= INV_MAX) {
                col.iter_mut().for_each(|v| *v = 0.0);
                col[c] = 1.0;
                lu_solve(&self.lu[k], &self.piv[k], nk, col);
                for r in 0..nk {
                    inv[r * nk + c] = col[r];
                }
            }
            if k + 1 < n {
                let n1 = self.nb[k + 1];
                let f = &mut self.f[k];
                f.copy_from_slice(&a.b[k]);
                let mut col = vec![0.0; nk];
                for c in 0..n1 {
                    for r in 0..nk {
                        col[r] = f[r * n1 + c];
                    }
                    lu_solve(&self.lu[k], &self.piv[k], nk, &mut col);
                    for r in 0..nk {
                        f[r * n1 + c] = col[r];
                    }
                }
            }
        }
        true
    }

    /// Solves `A x = b` in place.
    pub(super) fn solve(&self, x: &mut [f64]) {
        let n = self.nb.len();
        // Forward: y_k = r_k - F_{k-1}^T y_{k-1}.
        for k in 1..n {
            let (nk, ok) = (self.nb[k], self.off[k]);
            let (np, op) = (self.nb[k - 1], self.off[k - 1]);
            let f = &self.f[k - 1];
            for r in 0..nk {
                let mut s = 0.0;
                for q in 0..np {
                    s += f[q * nk + r] * x[op + q];
                }
                x[ok + r] -= s;
            }
        }
        // Backward: x_k = S_k^-1 y_k - F_k x_{k+1}.
        for k in (0..n).rev() {
            let (nk, ok) = (self.nb[k], self.off[k]);
            lu_solve(&self.lu[k], &self.piv[k], nk, &mut x[ok..ok + nk]);
            if k + 1 < n {
                let (n1, o1) = (self.nb[k + 1], self.off[k + 1]);
                let f = &self.f[k];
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
}
