//! The dense form of the Newton systems, for small node programs with many cone rows (a few
//! segments, more than [`super::ipm`]'s Woodbury form takes per knot): the snap-continuity
//! rows `A x + q_m = 0` (the multiplier entries of `K_eq`) are eliminated by a dense null
//! space, `x = x0 + N y` (`N` from a Householder QR of `A^T`, `x0` the least-norm solution),
//! and the iteration runs in the `f` free coordinates `y`:
//! `min 1/2 y'Hy + g'y + f0  s.t.  G_r y + s = h - G x0`, `H = N'PN`, `G_r = G N`, each
//! Newton matrix `H + G_r' W^-2 G_r` one dense `f x f` Cholesky factor. The same
//! interior-point method, only its linear algebra differs: at 4 segments with 16 cones
//! (`f` = 15, 64 rows) it replaces a block chain of blocks up to 15 with iterative
//! refinement. The answer goes through the same verification as every other form.

use super::cones::Scaling;
use super::dual::{cholesky_solve, dense_cholesky};
use super::ipm::{Newton, dot, refine};
use super::problem::NodeProgram;

/// Largest number of free coordinates for the dense form (its factor costs `f^3 / 6` and
/// its Newton matrix `rows f^2` per iteration).
pub(super) const DENSE_MAX_FREE: usize = 24;

/// Relative size below which a diagonal entry of the QR of `A^T` counts as zero (dependent
/// snap rows): the dense form declines.
const RANK_TOL: f64 = 1e-10;

/// See the module doc.
pub(crate) struct Dense {
    /// Free coordinates.
    f: usize,
    /// Positions in `z` of the primal entries (the rest are multipliers).
    ip: Vec<usize>,
    /// `x0` over the primal entries, `N` (`n_p x f`, row-major).
    x0: Vec<f64>,
    n: Vec<f64>,
    /// `H` (`f x f`), `g = N'(P x0 + q_p)`, `f0 = f(x0)`.
    h: Vec<f64>,
    g: Vec<f64>,
    f0: f64,
    /// `G_r` (`rows x f`, row-major) and `G x0`.
    gr: Vec<f64>,
    gx0: Vec<f64>,
    /// The Newton matrix of the last factor and its Cholesky factor (lower, row-major).
    k: Vec<f64>,
    l: Vec<f64>,
    /// Dual residual of the last [`Dense::eval`], scratch over the rows and over `y`.
    rd: Vec<f64>,
    t: Vec<f64>,
    u: Vec<f64>,
    gdz: Vec<f64>,
    gu: Vec<f64>,
}

/// Number of free coordinates of the dense form: primal entries minus multiplier entries.
pub(super) fn free_count(prog: &NodeProgram) -> usize {
    let np: usize = prog.p.m.iter().sum();
    let nm = prog.p.size() - np;
    np.saturating_sub(nm)
}

/// Applies the Householder reflector `I - 2 v v' / v'v` stored in `v` (entries from `j`).
fn reflect(v: &[f64], j: usize, x: &mut [f64]) {
    let vv = dot(&v[j..], &v[j..]);
    if vv == 0.0 {
        return;
    }
    let s = 2.0 * dot(&v[j..], &x[j..]) / vv;
    for (xi, vi) in x[j..].iter_mut().zip(&v[j..]) {
        *xi -= s * vi;
    }
}

/// `out = M y` (`M` with rows of length `f`).
fn mat_mul(m: &[f64], f: usize, y: &[f64], out: &mut [f64]) {
    for (o, row) in out.iter_mut().zip(m.chunks_exact(f.max(1))) {
        *o = dot(row, y);
    }
}

/// `out = M' u` (`M` with rows of length `f`).
fn mat_t_mul(m: &[f64], f: usize, u: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    for (ui, row) in u.iter().zip(m.chunks_exact(f.max(1))) {
        if *ui != 0.0 {
            for (o, g) in out.iter_mut().zip(row) {
                *o += ui * g;
            }
        }
    }
}

/// `x <- K^-1 x` by the Cholesky factor `l` of `k` (`f x f`), with iterative refinement.
fn solve_refined(k: &[f64], l: &[f64], f: usize, x: &mut [f64]) {
    refine(x, |v| cholesky_solve(l, v), |v, out| mat_mul(k, f, v, out));
}

impl Dense {
    /// The dense form of `prog`; `None` when a multiplier entry has a diagonal block (not
    /// the snap-row shape) or the snap rows are dependent.
    pub(super) fn new(prog: &NodeProgram) -> Option<Dense> {
        let p = &prog.p;
        let nz = p.size();
        // Dense K_eq.
        let mut kd = vec![0.0; nz * nz];
        for k in 0..p.nb.len() {
            let (nk, ok) = (p.nb[k], p.off[k]);
            for r in 0..nk {
                for c in 0..nk {
                    kd[(ok + r) * nz + ok + c] = p.d[k][r * nk + c];
                }
                if k + 1 < p.nb.len() {
                    let (n1, o1) = (p.nb[k + 1], p.off[k + 1]);
                    for c in 0..n1 {
                        let v = p.b[k][r * n1 + c];
                        kd[(ok + r) * nz + o1 + c] = v;
                        kd[(o1 + c) * nz + ok + r] = v;
                    }
                }
            }
        }
        let is_primal = |i: usize| {
            let k = p.off.partition_point(|&o| o <= i) - 1;
            i - p.off[k] < p.m[k]
        };
        let ip: Vec<usize> = (0..nz).filter(|&i| is_primal(i)).collect();
        let im: Vec<usize> = (0..nz).filter(|&i| !is_primal(i)).collect();
        let (np, nm) = (ip.len(), im.len());
        if im
            .iter()
            .any(|&r| im.iter().any(|&c| kd[r * nz + c] != 0.0))
            || nm > np
        {
            return None;
        }
        let f = np - nm;
        // Householder QR of A^T (np x nm), column by column: cols[j] over the primal entries.
        let mut cols: Vec<Vec<f64>> = im
            .iter()
            .map(|&r| ip.iter().map(|&c| kd[r * nz + c]).collect())
            .collect();
        let mut vs: Vec<Vec<f64>> = Vec::with_capacity(nm);
        let mut rdiag = Vec::with_capacity(nm);
        for j in 0..nm {
            let x = &cols[j];
            let norm = dot(&x[j..], &x[j..]).sqrt();
            let alpha = if x[j] > 0.0 { -norm } else { norm };
            let mut v = x.clone();
            v[j] -= alpha;
            for c in &mut cols[j + 1..] {
                reflect(&v, j, c);
            }
            rdiag.push(alpha);
            vs.push(v);
        }
        let rmax = rdiag.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if rdiag.iter().any(|v| !(v.abs() > RANK_TOL * rmax)) {
            return None;
        }
        // Q e: the reflectors applied in reverse.
        let q_apply = |x: &mut [f64]| {
            for j in (0..nm).rev() {
                reflect(&vs[j], j, x);
            }
        };
        let mut n = vec![0.0; np * f];
        for i in 0..f {
            let mut e = vec![0.0; np];
            e[nm + i] = 1.0;
            q_apply(&mut e);
            for r in 0..np {
                n[r * f + i] = e[r];
            }
        }
        // Least-norm x0 of A x = -q_m (R^T w = -q_m, x0 = Q [w; 0]), refined once.
        let qm: Vec<f64> = im.iter().map(|&r| prog.q[r]).collect();
        let a_mul = |x: &[f64], out: &mut [f64]| {
            for (o, &r) in out.iter_mut().zip(&im) {
                *o = ip.iter().zip(x).map(|(&c, v)| kd[r * nz + c] * v).sum();
            }
        };
        let ls = |b: &[f64]| {
            // Least-norm solution of A x = b: R^T w = b (R[i][j] = cols[j][i], i < j).
            let mut w = vec![0.0; np];
            for j in 0..nm {
                let mut s = b[j];
                for i in 0..j {
                    s -= cols[j][i] * w[i];
                }
                w[j] = s / rdiag[j];
            }
            q_apply(&mut w);
            w
        };
        let mut x0 = ls(&qm.iter().map(|v| -v).collect::<Vec<_>>());
        let mut res = vec![0.0; nm];
        a_mul(&x0, &mut res);
        let corr = ls(&res.iter().zip(&qm).map(|(a, q)| a + q).collect::<Vec<_>>());
        x0.iter_mut().zip(&corr).for_each(|(x, c)| *x -= c);
        // H = N'PN, g = N'(P x0 + q_p), f0.
        let pmul = |x: &[f64], r: usize| -> f64 {
            ip.iter().zip(x).map(|(&c, v)| kd[ip[r] * nz + c] * v).sum()
        };
        let mut pn = vec![0.0; np * f];
        let mut col = vec![0.0; np];
        for i in 0..f {
            for r in 0..np {
                col[r] = n[r * f + i];
            }
            for r in 0..np {
                pn[r * f + i] = pmul(&col, r);
            }
        }
        let mut h = vec![0.0; f * f];
        for i in 0..f {
            for j in 0..f {
                h[i * f + j] = (0..np).map(|r| n[r * f + i] * pn[r * f + j]).sum();
            }
        }
        for i in 0..f {
            for j in 0..i {
                let v = 0.5 * (h[i * f + j] + h[j * f + i]);
                h[i * f + j] = v;
                h[j * f + i] = v;
            }
        }
        let qp: Vec<f64> = ip.iter().map(|&i| prog.q[i]).collect();
        let px0: Vec<f64> = (0..np).map(|r| pmul(&x0, r)).collect();
        let e0: Vec<f64> = px0.iter().zip(&qp).map(|(a, b)| a + b).collect();
        let g: Vec<f64> = (0..f)
            .map(|i| (0..np).map(|r| n[r * f + i] * e0[r]).sum())
            .collect();
        let f0 = 0.5 * dot(&x0, &px0) + dot(&qp, &x0) + prog.c0;
        // G_r = G N and G x0, row by row from the segment rows.
        let mut pos = vec![usize::MAX; nz];
        for (j, &i) in ip.iter().enumerate() {
            pos[i] = j;
        }
        let m = prog.rows;
        let mut gr = vec![0.0; m * f];
        let mut gx0 = vec![0.0; m];
        for c in &prog.cons {
            let w = c.g.len() / c.dim;
            for r in 0..c.dim {
                let row = c.row + r;
                for (i, &gv) in c.g[r * w..(r + 1) * w].iter().enumerate() {
                    if gv == 0.0 {
                        continue;
                    }
                    let j = pos[p.seg_index(c.seg, i)];
                    gx0[row] += gv * x0[j];
                    for (o, nv) in gr[row * f..(row + 1) * f].iter_mut().zip(&n[j * f..]) {
                        *o += gv * nv;
                    }
                }
            }
        }
        Some(Dense {
            f,
            ip,
            x0,
            n,
            h,
            g,
            f0,
            gr,
            gx0,
            k: vec![0.0; f * f],
            l: vec![0.0; f * f],
            rd: vec![0.0; f],
            t: vec![0.0; m],
            u: vec![0.0; m],
            gdz: vec![0.0; m],
            gu: vec![0.0; f],
        })
    }

    /// `K = H + sum_c (M_c G_c)'(M_c G_c)`, `M_c = W_c^-1` (the identity when `w` is
    /// `None`), factorised.
    fn factor_with(&mut self, prog: &NodeProgram, w: Option<&[Scaling]>) -> bool {
        let f = self.f;
        self.k.copy_from_slice(&self.h);
        let mut wg = vec![0.0; 4 * f];
        for (ci, c) in prog.cons.iter().enumerate() {
            let rows = &self.gr[c.row * f..(c.row + c.dim) * f];
            wg[..c.dim * f].copy_from_slice(rows);
            if let Some(w) = w {
                let mut col = [0.0; 4];
                for j in 0..f {
                    for r in 0..c.dim {
                        col[r] = wg[r * f + j];
                    }
                    w[ci].apply_inv(&mut col[..c.dim]);
                    for r in 0..c.dim {
                        wg[r * f + j] = col[r];
                    }
                }
            }
            for r in 0..c.dim {
                let row = &wg[r * f..(r + 1) * f];
                for i in 0..f {
                    let ri = row[i];
                    if ri != 0.0 {
                        for (kv, rj) in self.k[i * f..(i + 1) * f].iter_mut().zip(row) {
                            *kv += ri * rj;
                        }
                    }
                }
            }
        }
        self.l.copy_from_slice(&self.k);
        dense_cholesky(&mut self.l, f)
    }

    /// The start `argmin 1/2 y'Hy + g'y + 1/2 |G_r y - (h - G x0)|^2`.
    pub(super) fn start(&mut self, prog: &NodeProgram, h: &[f64]) -> Option<Vec<f64>> {
        if !self.factor_with(prog, None) {
            return None;
        }
        let hr: Vec<f64> = h.iter().zip(&self.gx0).map(|(a, b)| a - b).collect();
        let mut y = vec![0.0; self.f];
        mat_t_mul(&self.gr, self.f, &hr, &mut y);
        for (yi, gi) in y.iter_mut().zip(&self.g) {
            *yi -= gi;
        }
        solve_refined(&self.k, &self.l, self.f, &mut y);
        Some(y)
    }

    /// `gz = G z`; returns `(|rd|_inf, objective)`, `rd = H y + g + G_r' lambda`.
    pub(super) fn eval(&mut self, y: &[f64], lam: &[f64], gz: &mut [f64]) -> (f64, f64) {
        let f = self.f;
        mat_mul(&self.gr, f, y, gz);
        for (a, b) in gz.iter_mut().zip(&self.gx0) {
            *a += b;
        }
        let mut rd = std::mem::take(&mut self.rd);
        mat_t_mul(&self.gr, f, lam, &mut rd);
        let mut hy = 0.0;
        for i in 0..f {
            let v = dot(&self.h[i * f..(i + 1) * f], y);
            hy += y[i] * v;
            rd[i] += v + self.g[i];
        }
        self.rd = rd;
        let obj = self.f0 + dot(&self.g, y) + 0.5 * hy;
        (self.rd.iter().fold(0.0f64, |m, v| m.max(v.abs())), obj)
    }

    /// Factorises the Newton matrix of the scalings `w`.
    pub(super) fn factor(&mut self, prog: &NodeProgram, w: &[Scaling]) -> bool {
        self.factor_with(prog, Some(w))
    }

    /// The Newton direction at the point of the last [`Dense::eval`] (see
    /// [`Newton::direction`]), `dz` over `y`.
    pub(super) fn direction(
        &mut self,
        prog: &NodeProgram,
        (w, lt, rp, rc): (&[Scaling], &[f64], &[f64], &[f64]),
        out: (&mut [f64], &mut [f64], &mut [f64]),
    ) {
        let Dense {
            f,
            gr,
            k,
            l,
            rd,
            t,
            u,
            gdz,
            gu,
            ..
        } = self;
        let (f, gr, k, l) = (*f, &gr[..], &k[..], &l[..]);
        let sys = Newton {
            gt: |u: &[f64], out: &mut [f64]| mat_t_mul(gr, f, u, out),
            g: |y: &[f64], out: &mut [f64]| mat_mul(gr, f, y, out),
            solve: |x: &mut [f64]| solve_refined(k, l, f, x),
        };
        let scratch = (&mut t[..], &mut u[..], &mut gdz[..], &mut gu[..]);
        sys.direction(prog, (w, lt, rp, rc, &rd[..]), scratch, out);
    }

    /// `z` (over the knot form's entries, multipliers zero) of the coordinates `y`.
    pub(super) fn primal(&self, prog: &NodeProgram, y: &[f64]) -> Vec<f64> {
        let f = self.f;
        let mut z = vec![0.0; prog.p.size()];
        for (j, &i) in self.ip.iter().enumerate() {
            z[i] = self.x0[j] + dot(&self.n[j * f..(j + 1) * f], y);
        }
        z
    }
}
