//! The node program in knot form: `min 1/2 z^T P z + q^T z + c0` subject to
//! `h - G z in K`, where `z` are the free knot derivatives.
//!
//! Knot `k` holds `y_k in R^12` (axis `a`, order `d` at `4 a + d`), the scaled derivatives
//! `u^d x_a^(d)(t_k)` (time unit `u` = mean duration, as in [`crate::translation::minsnap`]).
//! The equalities of a knot (fixed values, window velocity planes) are met exactly by
//! `y_k = c_k + N_k z_k` with `N_k` an orthonormal basis of their null space, so no equality
//! row is left: `P` is block-tridiagonal over the knots, with blocks of size `m_k <= 12`.
//! Every corridor row and attitude cone sits on one segment `j` and is affine in
//! `(z_j, z_{j+1})`: its contribution to the KKT matrix is one segment block.

use super::kkt::{BlockLu, BlockTri};
use crate::translation::conic::ConicProgram;
use crate::translation::minsnap::{hermite_row, segment_hessians};
use std::sync::Arc;

/// One knot's parametrisation `y = c + N z`.
#[derive(Clone, Debug)]
pub(crate) struct KnotParam {
    pub c: [f64; 12],
    /// Columns of `N` (orthonormal).
    pub cols: Vec<[f64; 12]>,
    /// The nonzeros of each column (one for a fixed-order unit column, up to three for a
    /// plane velocity).
    pub nzs: Vec<Sparse3>,
}

/// Up to three `(index, value)` nonzeros of a 12-vector.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Sparse3 {
    pub len: usize,
    pub idx: [usize; 3],
    pub val: [f64; 3],
}

impl Sparse3 {
    /// The nonzeros of `col` (at most three: the columns of [`knot_param`]).
    fn of(col: &[f64; 12]) -> Sparse3 {
        let mut s = Sparse3::default();
        for (i, &x) in col.iter().enumerate() {
            if x != 0.0 {
                debug_assert!(s.len < 3, "a knot column has at most three nonzeros");
                s.idx[s.len] = i;
                s.val[s.len] = x;
                s.len += 1;
            }
        }
        s
    }

    /// `r . col` for `r` over the 12 entries starting at `off` of `r`.
    fn dot(&self, r: &[f64], off: usize) -> f64 {
        (0..self.len)
            .map(|t| r[off + self.idx[t]] * self.val[t])
            .sum()
    }
}

impl KnotParam {
    fn new(c: [f64; 12], cols: Vec<[f64; 12]>) -> KnotParam {
        let nzs = cols.iter().map(Sparse3::of).collect();
        KnotParam { c, cols, nzs }
    }
}

/// One cone constraint `h - G [z_j; z_{j+1}] in K` (dimension 1 or 4) on segment `seg`.
#[derive(Clone, Debug)]
pub(crate) struct Constraint {
    pub seg: usize,
    pub dim: usize,
    /// Offset of its rows in the stacked `s`, `lambda`.
    pub row: usize,
    /// `dim x width` row-major, `width = m_seg + m_{seg+1}`.
    pub g: Vec<f64>,
    pub h: [f64; 4],
}

/// The node program in knot form (objective scaled by [`NodeProgram::to_cost`]).
#[derive(Clone, Debug)]
pub(crate) struct NodeProgram {
    pub unit: f64,
    pub knots: Vec<KnotParam>,
    pub p: BlockTri,
    pub q: Vec<f64>,
    pub c0: f64,
    /// The scaled objective is `to_cost` times the SI snap cost J.
    pub to_cost: f64,
    pub cons: Vec<Constraint>,
    /// Total rows of `s` (and `lambda`).
    pub rows: usize,
}

/// The 24 scaled derivatives of segment `j`'s two knots (`12 side + 4 a + d`).
type Seg24 = [f64; 24];

/// Null-space parametrisation of knot `k`; `None` if a plane constrains a fixed velocity or
/// the planes leave no consistent solution.
fn knot_param(
    fixed: &[Option<[f64; 3]>; 4],
    planes: &[[f64; 3]],
    up: &[f64; 4],
) -> Option<KnotParam> {
    let mut c = [0.0; 12];
    let mut cols = Vec::new();
    for (d, v) in fixed.iter().enumerate() {
        match v {
            Some(v) => {
                for a in 0..3 {
                    c[4 * a + d] = v[a] * up[d];
                }
            }
            None if d == 1 && !planes.is_empty() => {}
            None => {
                for a in 0..3 {
                    let mut e = [0.0; 12];
                    e[4 * a + d] = 1.0;
                    cols.push(e);
                }
            }
        }
    }
    if planes.is_empty() {
        return Some(KnotParam::new(c, cols));
    }
    if fixed[1].is_some() {
        return None;
    }
    // Orthonormal basis of the planes' normals, then its complement in R^3 (Gram-Schmidt).
    let mut basis: Vec<[f64; 3]> = Vec::new();
    let orth = |v: [f64; 3], basis: &[[f64; 3]]| -> Option<[f64; 3]> {
        let mut w = v;
        for b in basis {
            let t = w[0] * b[0] + w[1] * b[1] + w[2] * b[2];
            for i in 0..3 {
                w[i] -= t * b[i];
            }
        }
        let nrm = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        let n0 = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        (nrm > 1e-9 * n0.max(f64::MIN_POSITIVE)).then(|| [w[0] / nrm, w[1] / nrm, w[2] / nrm])
    };
    for &u in planes {
        if let Some(b) = orth(u, &basis) {
            basis.push(b);
        }
    }
    let rank = basis.len();
    for e in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
        if basis.len() == 3 {
            break;
        }
        if let Some(b) = orth(e, &basis) {
            basis.push(b);
        }
    }
    for b in &basis[rank..] {
        let mut col = [0.0; 12];
        for a in 0..3 {
            col[4 * a + 1] = b[a];
        }
        cols.push(col);
    }
    Some(KnotParam::new(c, cols))
}

/// A linear functional `r . Y` of a segment's 24 derivatives as a row over
/// `[z_j; z_{j+1}]` plus its constant.
fn to_z(r: &Seg24, k0: &KnotParam, k1: &KnotParam) -> (Vec<f64>, f64) {
    let mut row = Vec::with_capacity(k0.cols.len() + k1.cols.len());
    row.extend(k0.nzs.iter().map(|s| s.dot(r, 0)));
    row.extend(k1.nzs.iter().map(|s| s.dot(r, 12)));
    let c = (0..12).map(|i| r[i] * k0.c[i] + r[12 + i] * k1.c[i]).sum();
    (row, c)
}

/// The rows of the three axes' scaled derivative of `order` at normalised time `s` of a
/// segment of scaled duration `t` over its 24 knot derivatives (one Hermite row for all).
fn derivative_rows(order: usize, s: f64, t: f64) -> [Seg24; 3] {
    scaled_rows(order, &hermite_row(order, s), t)
}

/// [`derivative_rows`] from the Hermite row `h` of `order` at the sample.
fn scaled_rows(order: usize, h: &[f64; 8], t: f64) -> [Seg24; 3] {
    let f = t.powi(-(order as i32));
    let tp: [f64; 4] = std::array::from_fn(|d| t.powi(d as i32));
    std::array::from_fn(|a| {
        let mut r = [0.0; 24];
        for side in 0..2 {
            for d in 0..4 {
                r[12 * side + 4 * a + d] = f * h[4 * side + d] * tp[d];
            }
        }
        r
    })
}

/// Segment `j`'s cost `sigma z^T E^T H E z` over `[z_j; z_{j+1}]` (`w = m_j + m_{j+1}`):
/// the `w x w` block (row-major), the additions to `q` (in the order of
/// [`BlockTri::seg_index`]) and the constant.
#[derive(Clone, Debug)]
struct SegmentCost {
    s: Vec<f64>,
    q: Vec<f64>,
    c: f64,
}

/// Computes [`SegmentCost`] of segment `j` (see [`add_segment_cost`]).
fn segment_cost(knots: &[KnotParam], hess: &[[[f64; 8]; 8]], j: usize, sigma: f64) -> SegmentCost {
    let (k0, k1) = (&knots[j], &knots[j + 1]);
    let w = k0.cols.len() + k1.cols.len();
    // The nonzeros of the columns of E = blockdiag(N_j, N_{j+1}) as 24-vectors, and the
    // constant part. H is the same 8 x 8 Hessian on every axis (entry `4 side + d`).
    let cols: Vec<(usize, &Sparse3)> = k0
        .nzs
        .iter()
        .map(|s| (0, s))
        .chain(k1.nzs.iter().map(|s| (12, s)))
        .collect();
    let h = &hess[j];
    let h8 = |i: usize| 4 * (i / 12) + i % 4;
    let axis = |i: usize| (i % 12) / 4;
    let mut yc = [0.0; 24];
    yc[..12].copy_from_slice(&k0.c);
    yc[12..].copy_from_slice(&k1.c);
    let mut hc = [0.0; 24];
    for (i, v) in hc.iter_mut().enumerate() {
        // Only the same axis couples: entries 4 a + d (side 0) and 12 + 4 a + d (side 1).
        let (hi, base) = (h8(i), 4 * axis(i));
        *v = (0..8)
            .map(|e| h[hi][e] * yc[12 * (e / 4) + base + e % 4])
            .sum();
    }
    let mut s = vec![0.0; w * w];
    for (r, &(sr, cr)) in cols.iter().enumerate() {
        for (c, &(sc, cc)) in cols.iter().enumerate() {
            let mut v = 0.0;
            for t in 0..cr.len {
                let i = sr + cr.idx[t];
                for u in 0..cc.len {
                    let k = sc + cc.idx[u];
                    if axis(i) == axis(k) {
                        v += cr.val[t] * h[h8(i)][h8(k)] * cc.val[u];
                    }
                }
            }
            s[r * w + c] = 2.0 * sigma * v;
        }
    }
    let q = cols
        .iter()
        .map(|&(sr, cr)| {
            let ehc: f64 = (0..cr.len).map(|t| cr.val[t] * hc[sr + cr.idx[t]]).sum();
            2.0 * sigma * ehc
        })
        .collect();
    let c = sigma * (0..24).map(|i| yc[i] * hc[i]).sum::<f64>();
    SegmentCost { s, q, c }
}

/// Adds a [`SegmentCost`] of segment `j` to `pm` and `q`; returns its constant.
fn add_segment_cost(pm: &mut BlockTri, q: &mut [f64], j: usize, cost: &SegmentCost) -> f64 {
    pm.add_segment(j, &cost.s);
    for (r, v) in cost.q.iter().enumerate() {
        q[pm.seg_index(j, r)] += v;
    }
    cost.c
}

/// Snap continuity at one interior knot `k` (see [`NodeProgram::add_snap_rows`]): per axis,
/// the coefficients already divided by the row's largest one over `[z_{k-1}; z_k]` (`r0`)
/// and over `[z_k; z_{k+1}]` (`r1`, negated), and the row's constant.
#[derive(Clone, Debug)]
struct SnapRows {
    r0: [Vec<f64>; 3],
    r1: [Vec<f64>; 3],
    q: [f64; 3],
}

/// Computes [`SnapRows`] at interior knot `k`; `None` for a row without coefficients.
fn snap_rows(knots: &[KnotParam], tau: &[f64], k: usize) -> Option<SnapRows> {
    let (h_end, h_start) = (hermite_row(4, 1.0), hermite_row(4, 0.0));
    let ends = scaled_rows(4, &h_end, tau[k - 1]);
    let starts = scaled_rows(4, &h_start, tau[k]);
    let mut out = SnapRows {
        r0: Default::default(),
        r1: Default::default(),
        q: [0.0; 3],
    };
    for a in 0..3 {
        let (r0, c0) = to_z(&ends[a], &knots[k - 1], &knots[k]);
        let (r1, c1) = to_z(&starts[a], &knots[k], &knots[k + 1]);
        let f = r0.iter().chain(&r1).fold(0.0f64, |x, v| x.max(v.abs()));
        if !(f > 0.0 && f.is_finite()) {
            return None;
        }
        out.r0[a] = r0.iter().map(|v| v / f).collect();
        out.r1[a] = r1.iter().map(|v| -v / f).collect();
        out.q[a] = (c0 - c1) / f;
    }
    Some(out)
}

/// The exact inputs of a knot's parametrisation ([`knot_param`]): its fixed values and
/// window planes, as bits.
#[derive(Clone, Debug, PartialEq, Eq)]
struct KnotKey {
    fixed: [Option<[u64; 3]>; 4],
    planes: Vec<[u64; 3]>,
}

impl KnotKey {
    fn of(fixed: &[Option<[f64; 3]>; 4], planes: &[[f64; 3]]) -> KnotKey {
        KnotKey {
            fixed: fixed.map(|v| v.map(|v| v.map(f64::to_bits))),
            planes: planes.iter().map(|p| p.map(f64::to_bits)).collect(),
        }
    }
}

/// Entries kept per segment (or knot) by [`KnotFormCache`]: in a search a knot has two
/// parametrisations (its acceleration free, or fixed by free fall), so a segment has at
/// most four cost blocks and an interior knot eight snap rows.
const CACHE_ENTRIES: usize = 8;

/// Segment counts up to which [`KnotFormCache`] keeps pieces (its memory is O(segments)
/// blocks of up to `24 x 24`; above it every node assembles its program afresh).
pub(crate) const CACHE_MAX_SEGMENTS: usize = 1024;

/// One memo slot: `(key, value)` entries behind a lock.
type Slot<K, V> = std::sync::Mutex<Vec<(K, Arc<V>)>>;

/// Memo of the parts of the knot form that depend only on the durations and on the
/// equalities of a segment's own knots (issue 10: a child node shares every such block with
/// its parent except around the knots its new free fall changes): the segment Hessians,
/// each segment's cost block ([`SegmentCost`], keyed by its two knots' [`KnotKey`]s) and
/// each interior knot's snap-continuity rows ([`SnapRows`], keyed by three). A pure
/// function memoised on the exact bits of its inputs: a program assembled with the cache
/// is bit for bit the one assembled without it, whatever was solved before (so answers do
/// not depend on the order or thread of the node solves). Shared between threads.
pub(crate) struct KnotFormCache {
    durations: Vec<f64>,
    unit: f64,
    tau: Vec<f64>,
    hess: Vec<[[f64; 8]; 8]>,
    segments: Vec<Slot<[KnotKey; 2], SegmentCost>>,
    snaps: Vec<Slot<[KnotKey; 3], SnapRows>>,
}

impl std::fmt::Debug for KnotFormCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KnotFormCache")
            .field("segments", &self.durations.len())
            .finish_non_exhaustive()
    }
}

/// Mean duration (the time unit) and the scaled durations.
fn time_unit(durations: &[f64]) -> (f64, Vec<f64>) {
    let n = durations.len();
    let unit = durations.iter().sum::<f64>() / n as f64;
    (unit, durations.iter().map(|&t| t / unit).collect())
}

impl KnotFormCache {
    /// An empty cache for programs with these durations; `None` above
    /// [`CACHE_MAX_SEGMENTS`] segments (or none).
    pub(crate) fn new(durations: &[f64]) -> Option<KnotFormCache> {
        let n = durations.len();
        if n == 0 || n > CACHE_MAX_SEGMENTS {
            return None;
        }
        let (unit, tau) = time_unit(durations);
        Some(KnotFormCache {
            durations: durations.to_vec(),
            unit,
            hess: segment_hessians(&tau),
            tau,
            segments: (0..n).map(|_| Default::default()).collect(),
            snaps: (0..=n).map(|_| Default::default()).collect(),
        })
    }

    /// Whether the cache serves programs of these durations (bitwise equal).
    fn serves(&self, durations: &[f64]) -> bool {
        self.durations.len() == durations.len()
            && self
                .durations
                .iter()
                .zip(durations)
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }

    /// Entries cached so far (segment cost blocks, snap rows).
    #[cfg(test)]
    pub(crate) fn entries(&self) -> (usize, usize) {
        fn count<T>(v: &[std::sync::Mutex<Vec<T>>]) -> usize {
            v.iter().map(|m| m.lock().map_or(0, |e| e.len())).sum()
        }
        (count(&self.segments), count(&self.snaps))
    }
}

/// Looks `key` up in `slot` (`eq` compares keys), else computes the value by `make` and
/// keeps it while the slot has room (a poisoned lock only disables the cache).
fn memo<K, V>(
    slot: &Slot<K, V>,
    eq: impl Fn(&K) -> bool,
    key: impl FnOnce() -> K,
    make: impl FnOnce() -> Option<V>,
) -> Option<Arc<V>> {
    if let Ok(entries) = slot.lock()
        && let Some((_, v)) = entries.iter().find(|(k, _)| eq(k))
    {
        return Some(Arc::clone(v));
    }
    let v = Arc::new(make()?);
    if let Ok(mut entries) = slot.lock()
        && entries.len() < CACHE_ENTRIES
        && !entries.iter().any(|(k, _)| eq(k))
    {
        entries.push((key(), v.clone()));
    }
    Some(v)
}

impl NodeProgram {
    /// The knot form of `p`; `None` when it does not fit (malformed, a plane on a fixed
    /// velocity) or a constant row is violated: the caller then uses Clarabel.
    pub(crate) fn new(p: &ConicProgram) -> Option<NodeProgram> {
        NodeProgram::new_cached(p, None)
    }

    /// [`NodeProgram::new`], taking the pieces that depend only on the durations and a
    /// segment's own knots from `cache` when it serves `p`'s durations (the same program,
    /// bit for bit: see [`KnotFormCache`]).
    pub(crate) fn new_cached(
        p: &ConicProgram,
        cache: Option<&KnotFormCache>,
    ) -> Option<NodeProgram> {
        let n = p.durations.len();
        if n == 0 || p.knots.len() != n + 1 || p.knots.iter().any(|k| k[0].is_none()) {
            return None;
        }
        let cache = cache.filter(|c| c.serves(&p.durations));
        let own;
        let (unit, tau, hess) = match cache {
            Some(c) => (c.unit, &c.tau, &c.hess),
            None => {
                let (unit, tau) = time_unit(&p.durations);
                let hess = segment_hessians(&tau);
                own = (tau, hess);
                (unit, &own.0, &own.1)
            }
        };
        let up = [1.0, unit, unit * unit, unit * unit * unit];
        let mut knots = Vec::with_capacity(n + 1);
        let mut keys = Vec::with_capacity(if cache.is_some() { n + 1 } else { 0 });
        for (k, fx) in p.knots.iter().enumerate() {
            let planes: Vec<[f64; 3]> = p
                .velocity_planes
                .iter()
                .filter(|pl| pl.0 == k)
                .map(|pl| pl.1)
                .collect();
            knots.push(knot_param(fx, &planes, &up)?);
            if cache.is_some() {
                keys.push(KnotKey::of(fx, &planes));
            }
        }
        let m: Vec<usize> = knots.iter().map(|k| k.cols.len()).collect();
        // Snap continuity (three rows, one per axis) at every interior knot: multipliers
        // after the knot's variables.
        let nb: Vec<usize> = (0..=n)
            .map(|k| m[k] + if k > 0 && k < n { 3 } else { 0 })
            .collect();
        let mut pm = BlockTri::zeros(&nb, &m);
        let mut q = vec![0.0; pm.size()];
        let mut c0 = 0.0;
        let sigma = 1.0;
        for j in 0..n {
            let cost = match cache {
                Some(c) => memo(
                    &c.segments[j],
                    |k| k[0] == keys[j] && k[1] == keys[j + 1],
                    || [keys[j].clone(), keys[j + 1].clone()],
                    || Some(segment_cost(&knots, hess, j, sigma)),
                )?,
                None => Arc::new(segment_cost(&knots, hess, j, sigma)),
            };
            c0 += add_segment_cost(&mut pm, &mut q, j, &cost);
        }
        let mut prog = NodeProgram {
            unit,
            knots,
            p: pm,
            q,
            c0,
            to_cost: sigma * unit.powi(7),
            cons: Vec::new(),
            rows: 0,
        };
        for k in 1..n {
            let rows = match cache {
                Some(c) => memo(
                    &c.snaps[k],
                    |key| key[..] == keys[k - 1..=k + 1],
                    || [keys[k - 1].clone(), keys[k].clone(), keys[k + 1].clone()],
                    || snap_rows(&prog.knots, tau, k),
                )?,
                None => Arc::new(snap_rows(&prog.knots, tau, k)?),
            };
            prog.add_snap_rows(k, &rows);
        }
        prog.scale_objective(p.cost_hint * unit.powi(7))?;
        prog.add_boxes(p, tau)?;
        prog.add_cones(p, tau)?;
        Some(prog)
    }

    /// Appends a constraint of rows `g` (each over the segment's z, with constants) and
    /// right-hand sides `h`, all rows divided by their common largest coefficient. A row set
    /// without any coefficient is a constant: dropped when it holds, `None` when not.
    fn push(&mut self, seg: usize, g: Vec<Vec<f64>>, h: [f64; 4]) -> Option<()> {
        let dim = g.len();
        let f = g.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
        if f == 0.0 {
            let holds = if dim == 1 {
                h[0] >= 0.0
            } else {
                h[0] >= (h[1] * h[1] + h[2] * h[2] + h[3] * h[3]).sqrt()
            };
            return holds.then_some(());
        }
        if !f.is_finite() || h.iter().any(|x| !x.is_finite()) {
            return None;
        }
        self.cons.push(Constraint {
            seg,
            dim,
            row: self.rows,
            g: g.iter().flatten().map(|v| v / f).collect(),
            h: std::array::from_fn(|i| h[i] / f),
        });
        self.rows += dim;
        Some(())
    }

    /// Snap continuity at interior knot `k`, axis `a`: `snap_end(k - 1) - snap_start(k) = 0`
    /// over `z_{k-1}, z_k, z_{k+1}`, each row divided by its largest coefficient
    /// ([`snap_rows`]); its multiplier is entry `m_k + a` of block `k` (`q` there is the
    /// row's constant, so that the stationarity of the multiplier is the row).
    fn add_snap_rows(&mut self, k: usize, rows: &SnapRows) {
        let (mp, mk) = (self.p.m[k - 1], self.p.m[k]);
        for a in 0..3 {
            let lr = mk + a;
            for (i, &v) in rows.r0[a].iter().enumerate() {
                if i < mp {
                    self.p.add_sym(k, lr, k - 1, i, v);
                } else {
                    self.p.add_sym(k, lr, k, i - mp, v);
                }
            }
            for (i, &v) in rows.r1[a].iter().enumerate() {
                if i < mk {
                    self.p.add_sym(k, lr, k, i, v);
                } else {
                    self.p.add_sym(k, lr, k + 1, i - mk, v);
                }
            }
            self.q[self.p.off[k] + lr] = rows.q[a];
        }
    }

    /// Divides the objective by the equality-only optimum (so that the optimum is near 1 and
    /// the multipliers of unit-scaled rows near their natural size): `hint` (scaled units)
    /// when positive, else solved here. `None` when the equality KKT matrix is singular.
    fn scale_objective(&mut self, hint: f64) -> Option<()> {
        let j0 = if hint > 0.0 && hint.is_finite() {
            hint
        } else {
            let mut lu = BlockLu::new(&self.p);
            if !lu.factor(&self.p) {
                return None;
            }
            let mut x: Vec<f64> = self.q.iter().map(|v| -v).collect();
            lu.solve(&mut x);
            self.c0 + 0.5 * self.q.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>()
        };
        if !(j0.is_finite()) {
            return None;
        }
        let sigma = if j0 > 1e-300 { 1.0 / j0 } else { 1.0 };
        let n = self.p.nb.len();
        for k in 0..n {
            let (mk, nk) = (self.p.m[k], self.p.nb[k]);
            for r in 0..mk {
                for c in 0..mk {
                    self.p.d[k][r * nk + c] *= sigma;
                }
                self.q[self.p.off[k] + r] *= sigma;
                if k + 1 < n {
                    let (m1, n1) = (self.p.m[k + 1], self.p.nb[k + 1]);
                    for c in 0..m1 {
                        self.p.b[k][r * n1 + c] *= sigma;
                    }
                }
            }
        }
        self.c0 *= sigma;
        self.to_cost *= sigma;
        Some(())
    }

    /// Corridor samples: `max - x >= 0` and `x - min >= 0` per axis.
    fn add_boxes(&mut self, p: &ConicProgram, tau: &[f64]) -> Option<()> {
        for bx in &p.boxes {
            let j = bx.segment;
            let rows = derivative_rows(0, bx.tau / p.durations[j], tau[j]);
            for (a, r) in rows.iter().enumerate() {
                let (row, c) = to_z(r, &self.knots[j], &self.knots[j + 1]);
                let neg: Vec<f64> = row.iter().map(|v| -v).collect();
                // s = max - (row z + c) = h - G z with G = row.
                self.push(j, vec![row], [bx.max[a] - c, 0.0, 0.0, 0.0])?;
                self.push(j, vec![neg], [c - bx.min[a], 0.0, 0.0, 0.0])?;
            }
        }
        Some(())
    }

    /// Attitude cones on `w_u = u^2 (a + g e3)`: `(eta axis . w, cos w)` in the second-order
    /// cone, or `eta axis . w >= 0` at 90 degrees.
    fn add_cones(&mut self, p: &ConicProgram, tau: &[f64]) -> Option<()> {
        let gu = p.gravity * self.unit * self.unit;
        for cn in &p.cones {
            let j = cn.segment;
            // w = A z + b per axis.
            let rows = derivative_rows(2, cn.tau / p.durations[j], tau[j]);
            let mut a_rows = Vec::with_capacity(3);
            let mut b = [0.0; 3];
            for (a, ba) in b.iter_mut().enumerate() {
                let (row, c) = to_z(&rows[a], &self.knots[j], &self.knots[j + 1]);
                a_rows.push(row);
                *ba = c + if a == 2 { gu } else { 0.0 };
            }
            let width = a_rows[0].len();
            // cone row: s_r = M_r . (A z + b), i.e. G_r = -M_r A, h_r = M_r . b.
            let mut mrows: Vec<[f64; 3]> = vec![std::array::from_fn(|a| cn.eta * cn.axis[a])];
            if cn.cos_half_angle > 0.0 {
                for a in 0..3 {
                    let mut e = [0.0; 3];
                    e[a] = cn.cos_half_angle;
                    mrows.push(e);
                }
            }
            let mut g = Vec::with_capacity(mrows.len());
            let mut h = [0.0; 4];
            for (r, mr) in mrows.iter().enumerate() {
                g.push(
                    (0..width)
                        .map(|c| -(0..3).map(|a| mr[a] * a_rows[a][c]).sum::<f64>())
                        .collect(),
                );
                h[r] = (0..3).map(|a| mr[a] * b[a]).sum();
            }
            self.push(j, g, h)?;
        }
        Some(())
    }

    /// The knot values (SI, orders 0..3 per axis) of a solution `x`.
    pub(crate) fn knot_values(&self, x: &[f64]) -> Vec<[[f64; 4]; 3]> {
        let up = [1.0, self.unit, self.unit.powi(2), self.unit.powi(3)];
        self.knots
            .iter()
            .enumerate()
            .map(|(k, kn)| {
                let mut y = kn.c;
                let off = self.p.off[k];
                for (i, col) in kn.cols.iter().enumerate() {
                    for r in 0..12 {
                        y[r] += col[r] * x[off + i];
                    }
                }
                std::array::from_fn(|a| std::array::from_fn(|d| y[4 * a + d] / up[d]))
            })
            .collect()
    }

    /// `out += G^T lambda` (`out` over z).
    pub(crate) fn add_gt(&self, lam: &[f64], out: &mut [f64]) {
        for c in &self.cons {
            let w = c.g.len() / c.dim;
            for r in 0..c.dim {
                let l = lam[c.row + r];
                for (i, g) in c.g[r * w..(r + 1) * w].iter().enumerate() {
                    out[self.p.seg_index(c.seg, i)] += g * l;
                }
            }
        }
    }

    /// `out = G z` (over the stacked rows).
    pub(crate) fn g_mul(&self, z: &[f64], out: &mut [f64]) {
        for c in &self.cons {
            let (o0, o1, m0) = (self.p.off[c.seg], self.p.off[c.seg + 1], self.p.m[c.seg]);
            let w = c.g.len() / c.dim;
            for r in 0..c.dim {
                let g = &c.g[r * w..(r + 1) * w];
                let a: f64 = g[..m0]
                    .iter()
                    .zip(&z[o0..o0 + m0])
                    .map(|(g, x)| g * x)
                    .sum();
                let b: f64 = g[m0..].iter().zip(&z[o1..]).map(|(g, x)| g * x).sum();
                out[c.row + r] = a + b;
            }
        }
    }
}
