//! The polish step of the Clarabel path: an approximate solution is projected exactly onto
//! the program's equality rows before it is verified.
//!
//! The projection needs `(A A^T)^-1`. The rows are local in time (a waypoint touches one
//! segment, a continuity row two neighbours, a window plane the three axes of one segment),
//! so with the rows ordered by their first variable `A A^T` is banded: it is factorised by a
//! Cholesky factorisation of its envelope (per row, from the first row it couples with to the
//! diagonal), O(rows x bandwidth^2) instead of the O(rows^3) of a dense factor.

/// Projects an approximate solution `x` (Clarabel's variables) onto the equalities
/// `A x = b` (the zero-cone rows, unit-scaled): the least-squares correction
/// `x + A^T (A A^T)^-1 (b - A x)`, the smallest change that meets them to rounding. The
/// variables are scaled so that every segment's cost has the same form, so a small change
/// is a small change of cost; the inequalities are left to the verification. `None` when
/// `A A^T` cannot be factorised (dependent rows) or the result is not finite.
pub(crate) fn polish(
    x: &[f64],
    rows: &[(usize, usize, f64)],
    b: &[f64],
    m: usize,
) -> Option<Vec<f64>> {
    let mut r = b[..m].to_vec();
    for &(i, j, v) in rows {
        r[i] -= v * x[j];
    }
    let lam = Envelope::gram(rows, m, x.len())?.solve(&r);
    let mut out = x.to_vec();
    for &(i, j, v) in rows {
        out[j] += v * lam[i];
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// A row order that makes `A A^T` banded: rows grouped by the connected sets of rows that
/// share variables (one per axis unless a window plane couples them; `A A^T` is block
/// diagonal over them), inside a group by their smallest variable index (the variables are
/// numbered segment by segment), ties by row index. `order[p]` is the row at position `p`.
fn row_order(rows: &[(usize, usize, f64)], m: usize, nv: usize) -> Vec<usize> {
    fn find(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    let mut group: Vec<usize> = (0..m).collect();
    let mut col_row = vec![usize::MAX; nv];
    let mut first_col = vec![usize::MAX; m];
    for &(i, j, _) in rows {
        first_col[i] = first_col[i].min(j);
        if col_row[j] == usize::MAX {
            col_row[j] = i;
        } else {
            let (a, c) = (find(&mut group, col_row[j]), find(&mut group, i));
            if a != c {
                group[a.max(c)] = a.min(c);
            }
        }
    }
    let mut order: Vec<usize> = (0..m).collect();
    let roots: Vec<usize> = (0..m).map(|i| find(&mut group, i)).collect();
    order.sort_by_key(|&i| (roots[i], first_col[i], i));
    order
}

/// The lower Cholesky factor `L` of a symmetric positive definite matrix stored by its
/// envelope: row `p` (of the permuted matrix) holds columns `first[p]..=p` at
/// `val[start[p]..start[p + 1]]`. Fill-in stays inside the envelope.
struct Envelope {
    /// `perm[p]`: original index of position `p`.
    perm: Vec<usize>,
    first: Vec<usize>,
    start: Vec<usize>,
    val: Vec<f64>,
}

impl Envelope {
    /// `A A^T` of the triplets `rows` (`m` rows, `nv` variables), factorised; `None` when a
    /// pivot is not positive (dependent rows, as the dense factorisation would report).
    fn gram(rows: &[(usize, usize, f64)], m: usize, nv: usize) -> Option<Envelope> {
        let perm = row_order(rows, m, nv);
        let mut pos = vec![0; m];
        for (p, &i) in perm.iter().enumerate() {
            pos[i] = p;
        }
        // The entries of every variable (column of A), by position (the rows' own order).
        let mut by_col: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
        for &(i, j, v) in rows {
            by_col[j].push((pos[i], v));
        }
        // first[p]: the first position that shares a variable with position p.
        let mut first: Vec<usize> = (0..m).collect();
        for col in &by_col {
            if let Some(lo) = col.iter().map(|e| e.0).min() {
                for &(p, _) in col {
                    first[p] = first[p].min(lo);
                }
            }
        }
        let mut start = Vec::with_capacity(m + 1);
        start.push(0);
        for p in 0..m {
            start.push(start[p] + p - first[p] + 1);
        }
        let mut e = Envelope {
            perm,
            first,
            val: vec![0.0; start[m]],
            start,
        };
        for col in &by_col {
            for &(p, a) in col {
                for &(q, c) in col.iter().filter(|e| e.0 <= p) {
                    let k = e.at(p, q);
                    e.val[k] += a * c;
                }
            }
        }
        e.factor().then_some(e)
    }

    /// Index of entry `(p, q)`, `first[p] <= q <= p`, in `val`.
    fn at(&self, p: usize, q: usize) -> usize {
        self.start[p] + q - self.first[p]
    }

    /// Row `p`'s stored entries of columns `from..to` (`first[p] <= from <= to <= p + 1`).
    fn row(&self, p: usize, from: usize, to: usize) -> &[f64] {
        &self.val[self.at(p, from)..self.at(p, from) + (to - from)]
    }

    /// In place, row by row: `L[p][q] = (M[p][q] - L[p][..q] . L[q][..q]) / L[q][q]` over
    /// the overlap of the two envelopes, `L[p][p] = sqrt(M[p][p] - |L[p][..p]|^2)`.
    fn factor(&mut self) -> bool {
        for p in 0..self.first.len() {
            let fp = self.first[p];
            for q in fp..p {
                let k0 = fp.max(self.first[q]);
                let s = dot_slices(self.row(p, k0, q), self.row(q, k0, q));
                let d = self.val[self.at(q, q)];
                let k = self.at(p, q);
                self.val[k] = (self.val[k] - s) / d;
            }
            let lp = self.row(p, fp, p);
            let d = self.val[self.at(p, p)] - dot_slices(lp, lp);
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            let k = self.at(p, p);
            self.val[k] = d.sqrt();
        }
        true
    }

    /// `(L L^T)^-1 r` in the original row order.
    fn solve(&self, r: &[f64]) -> Vec<f64> {
        let m = self.first.len();
        let mut y: Vec<f64> = self.perm.iter().map(|&i| r[i]).collect();
        for p in 0..m {
            let fp = self.first[p];
            let s = dot_slices(self.row(p, fp, p), &y[fp..p]);
            y[p] = (y[p] - s) / self.val[self.at(p, p)];
        }
        for p in (0..m).rev() {
            y[p] /= self.val[self.at(p, p)];
            let (fp, yp) = (self.first[p], y[p]);
            for (yq, l) in y[fp..p].iter_mut().zip(self.row(p, fp, p)) {
                *yq -= l * yp;
            }
        }
        let mut out = vec![0.0; m];
        for (p, &i) in self.perm.iter().enumerate() {
            out[i] = y[p];
        }
        out
    }
}

/// `a . b` of two slices of equal length.
fn dot_slices(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::translation::conic::{self, ConicProgram};

    /// The reference: `A A^T` assembled and factorised densely (nalgebra's Cholesky),
    /// `None` when that fails.
    pub(crate) fn polish_dense(
        x: &[f64],
        rows: &[(usize, usize, f64)],
        b: &[f64],
        m: usize,
    ) -> Option<Vec<f64>> {
        use nalgebra::{DMatrix, DVector};
        let mut a = DMatrix::<f64>::zeros(m, x.len());
        for &(i, j, v) in rows {
            a[(i, j)] += v;
        }
        let xv = DVector::from_column_slice(x);
        let r = DVector::from_column_slice(&b[..m]) - &a * &xv;
        let lam = (&a * a.transpose()).cholesky()?.solve(&r);
        let out = xv + a.transpose() * lam;
        out.iter()
            .all(|v| v.is_finite())
            .then(|| out.as_slice().to_vec())
    }

    /// A seeded uniform generator in [0, 1) (splitmix64).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.next()
        }
        fn vec3(&mut self, s: f64) -> [f64; 3] {
            [self.range(-s, s), self.range(-s, s), self.range(-s, s)]
        }
    }

    /// A random translational program: hover ends, random durations (some 20 times shorter
    /// than their neighbours), velocities, accelerations (free fall among them) and jerks
    /// fixed at random interior waypoints, window velocity planes (coupling the axes).
    fn random_program(rng: &mut Rng) -> ConicProgram {
        let n = 1 + (rng.next() * 14.0) as usize;
        let durations: Vec<f64> = (0..n)
            .map(|_| {
                if rng.next() < 0.1 {
                    rng.range(0.02, 0.1)
                } else {
                    rng.range(0.4, 2.0)
                }
            })
            .collect();
        let knots = (0..=n)
            .map(|k| {
                let mut kn = [Some(rng.vec3(5.0)), None, None, None];
                for (d, slot) in kn.iter_mut().enumerate().skip(1) {
                    if k == 0 || k == n {
                        *slot = Some([0.0; 3]);
                    } else if rng.next() < 0.15 {
                        *slot = Some(if d == 2 && rng.next() < 0.5 {
                            [0.0, 0.0, -9.81]
                        } else {
                            rng.vec3(2.0)
                        });
                    }
                }
                kn
            })
            .collect::<Vec<_>>();
        let mut velocity_planes = Vec::new();
        for k in 1..n {
            if knots[k][1].is_none() && rng.next() < 0.2 {
                let u = rng.vec3(1.0);
                let l = u.iter().map(|v| v * v).sum::<f64>().sqrt();
                velocity_planes.push((k, [u[0] / l, u[1] / l, u[2] / l]));
            }
        }
        ConicProgram {
            durations,
            gravity: 9.81,
            knots,
            velocity_planes,
            boxes: Vec::new(),
            cones: Vec::new(),
            cost_hint: 0.0,
        }
    }

    /// Largest |a_i - b_i| over the largest |a_i - x_i| (the size of the correction).
    fn relative_gap(a: &[f64], b: &[f64], x: &[f64]) -> f64 {
        let d = a
            .iter()
            .zip(b)
            .fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
        let c = a
            .iter()
            .zip(x)
            .fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
        d / c.max(f64::MIN_POSITIVE)
    }

    /// The condition number of `A A^T` (its extreme eigenvalues).
    fn gram_condition(rows: &[(usize, usize, f64)], m: usize, nv: usize) -> f64 {
        let mut a = nalgebra::DMatrix::<f64>::zeros(m, nv);
        for &(i, j, v) in rows {
            a[(i, j)] += v;
        }
        let ev = (&a * a.transpose()).symmetric_eigenvalues();
        ev.max() / ev.min()
    }

    /// Largest equality residual `|A x - b|` (rows of unit largest coefficient).
    fn residual(x: &[f64], rows: &[(usize, usize, f64)], b: &[f64]) -> f64 {
        let mut r = b.to_vec();
        for &(i, j, v) in rows {
            r[i] -= v * x[j];
        }
        r.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// The envelope factorisation gives the dense factorisation's projection, to rounding, on
    /// the equality rows of random programs and random points near and far from them.
    #[test]
    fn banded_polish_matches_dense_on_random_programs() {
        let mut rng = Rng(7);
        let (mut worst, mut compared) = (0.0f64, 0);
        for case in 0..150 {
            let p = random_program(&mut rng);
            let (rows, b, nv) = conic::equality_system(&p);
            let m = b.len();
            let scale = if case % 2 == 0 { 1e-6 } else { 10.0 };
            let x: Vec<f64> = (0..nv).map(|_| scale * rng.range(-1.0, 1.0)).collect();
            let dense = polish_dense(&x, &rows, &b, m);
            let banded = polish(&x, &rows, &b, m);
            match (&dense, &banded) {
                (Some(d), Some(e)) => {
                    // Both are backward stable: they differ by rounding amplified by the
                    // condition number of A A^T (measured: at most 4e-17 cond; residuals
                    // within a factor 7 of each other, banded smaller in 90 of 200 at up to 24 segments).
                    // (The condition number only when the gap is not tiny anyway: it is a
                    // dense eigenvalue computation.)
                    let g = relative_gap(d, e, &x);
                    let cond = if g < 1e-12 {
                        1e2
                    } else {
                        gram_condition(&rows, m, nv)
                    };
                    worst = worst.max(g / cond);
                    assert!(
                        g < 1e-14 * cond,
                        "case {case}: differ by {g:e}, cond {cond:e}"
                    );
                    let (rd, re) = (residual(d, &rows, &b), residual(e, &rows, &b));
                    let bn = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                    assert!(
                        re <= (32.0 * rd).max(1e-14 * bn),
                        "case {case}: {re:e} vs {rd:e}"
                    );
                    compared += 1;
                }
                (None, None) => {}
                _ => panic!(
                    "case {case}: dense {} banded {}",
                    dense.is_some(),
                    banded.is_some()
                ),
            }
        }
        assert!(compared >= 120 && worst > 0.0, "{compared} cases compared");
    }

    /// The same on unstructured sparse rows in scrambled order (the envelope is exact for
    /// any pattern, banded or not): every row has a private variable of weight 1..2 and up
    /// to four others of weight below 1, so the rows are independent.
    #[test]
    fn banded_polish_matches_dense_on_scrambled_sparse_rows() {
        let mut rng = Rng(11);
        for case in 0..300 {
            let m = 1 + (rng.next() * 40.0) as usize;
            let nv = m + (rng.next() * 20.0) as usize;
            let mut private: Vec<usize> = (0..nv).collect();
            for i in (1..nv).rev() {
                private.swap(i, (rng.next() * (i + 1) as f64) as usize);
            }
            let mut rows = Vec::new();
            for (i, &c) in private.iter().take(m).enumerate() {
                rows.push((i, c, rng.range(1.0, 2.0)));
                for _ in 0..(rng.next() * 5.0) as usize {
                    rows.push((i, (rng.next() * nv as f64) as usize, rng.range(-0.2, 0.2)));
                }
            }
            let b: Vec<f64> = (0..m).map(|_| rng.range(-1.0, 1.0)).collect();
            let x: Vec<f64> = (0..nv).map(|_| rng.range(-1.0, 1.0)).collect();
            let dense = polish_dense(&x, &rows, &b, m).expect("independent rows");
            let banded = polish(&x, &rows, &b, m).expect("independent rows");
            let g = relative_gap(&dense, &banded, &x);
            assert!(g < 1e-12, "case {case}: banded and dense differ by {g:e}");
            assert!(
                residual(&banded, &rows, &b) < 1e-12,
                "case {case}: residual"
            );
        }
    }

    /// Two equal rows (entries 3 and 4: the pivot is exactly zero in floating point) and a
    /// row without entries are refused, as by the dense factorisation.
    #[test]
    fn dependent_rows_are_refused() {
        let x = [0.5, -1.0, 2.0];
        let twice = [
            (0, 0, 3.0),
            (0, 2, 4.0),
            (1, 1, 1.0),
            (2, 0, 3.0),
            (2, 2, 4.0),
        ];
        assert!(polish_dense(&x, &twice, &[1.0, 2.0, 1.0], 3).is_none());
        assert!(polish(&x, &twice, &[1.0, 2.0, 1.0], 3).is_none());
        let empty = [(0, 0, 1.0)];
        assert!(polish(&x, &empty, &[1.0, 0.0], 2).is_none());
        assert!(polish(&x, &twice[..3], &[1.0, 2.0], 2).is_some());
    }

    /// `cargo test --release --lib polish::tests::print_timings -- --ignored --nocapture`:
    /// the projection of a point onto the equalities of hover-to-hover tours of 50 to 10,000
    /// segments (one window plane every 10 segments), envelope vs dense factorisation.
    #[test]
    #[ignore]
    fn print_timings() {
        let mut rng = Rng(3);
        for n in [50usize, 100, 200, 400, 1000, 10_000] {
            let knots = (0..=n)
                .map(|k| {
                    let end = (k == 0 || k == n).then_some([0.0; 3]);
                    [Some(rng.vec3(5.0)), end, end, end]
                })
                .collect();
            let p = ConicProgram {
                durations: vec![0.9; n],
                gravity: 9.81,
                knots,
                velocity_planes: (1..n).step_by(10).map(|k| (k, [0.6, 0.8, 0.0])).collect(),
                boxes: Vec::new(),
                cones: Vec::new(),
                cost_hint: 0.0,
            };
            let (rows, b, nv) = conic::equality_system(&p);
            let x: Vec<f64> = (0..nv).map(|_| rng.range(-1.0, 1.0)).collect();
            let t = std::time::Instant::now();
            let e = polish(&x, &rows, &b, b.len()).unwrap();
            let banded = t.elapsed().as_secs_f64();
            let dense = (n <= 200).then(|| {
                let t = std::time::Instant::now();
                let d = polish_dense(&x, &rows, &b, b.len()).unwrap();
                (t.elapsed().as_secs_f64(), relative_gap(&d, &e, &x))
            });
            println!(
                "segments {n} rows {}: envelope {banded:.2e} s, dense {dense:?}",
                b.len()
            );
        }
    }
}
