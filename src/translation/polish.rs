//! The polish step of the Clarabel path: an approximate solution is projected exactly onto
//! the program's equality rows before it is verified.

/// Projects an approximate solution `x` (Clarabel's variables) onto the equalities
/// `A x = b` (the zero-cone rows, unit-scaled): the least-squares correction
/// `x + A^T (A A^T)^-1 (b - A x)`, the smallest change that meets them to rounding. The
/// variables are scaled so that every segment's cost has the same form, so a small change
/// is a small change of cost; the inequalities are left to the verification. `None` when
/// `A A^T` cannot be factorised (dependent rows).
pub(crate) fn polish(
    x: &[f64],
    rows: &[(usize, usize, f64)],
    b: &[f64],
    m: usize,
) -> Option<Vec<f64>> {
    use nalgebra::{DMatrix, DVector};
    let mut r = b.to_vec();
    let mut by_row: Vec<Vec<(usize, f64)>> = vec![Vec::new(); m];
    for &(i, j, v) in rows {
        r[i] -= v * x[j];
        by_row[i].push((j, v));
    }
    // (Vecs, not hash maps: the summation order, hence the result, is deterministic)
    let nv = x.len();
    let mut by_col: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
    for &(i, j, v) in rows {
        by_col[j].push((i, v));
    }
    // A A^T is block diagonal over the groups of rows linked by shared variables (one
    // group per axis unless a window plane couples them): each block is factorised on
    // its own, the same solve at a fraction of the cost of the whole matrix.
    let mut group: Vec<usize> = (0..m).collect();
    fn find(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for col in &by_col {
        if let Some(&(first, _)) = col.first() {
            for &(i, _) in &col[1..] {
                let (a, c) = (find(&mut group, first), find(&mut group, i));
                if a != c {
                    group[a.max(c)] = a.min(c);
                }
            }
        }
    }
    let roots: Vec<usize> = (0..m).map(|i| find(&mut group, i)).collect();
    // Position of each row inside its block.
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); m];
    let mut local = vec![0; m];
    for i in 0..m {
        local[i] = members[roots[i]].len();
        members[roots[i]].push(i);
    }
    let mut lam = vec![0.0; m];
    for (root, rows_k) in members.iter().enumerate() {
        if rows_k.is_empty() {
            continue;
        }
        let mk = rows_k.len();
        let mut aat = DMatrix::<f64>::zeros(mk, mk);
        for col in &by_col {
            if col.first().is_none_or(|&(i, _)| roots[i] != root) {
                continue;
            }
            for &(i, a) in col {
                for &(k, c) in col {
                    aat[(local[i], local[k])] += a * c;
                }
            }
        }
        let rk = DVector::from_iterator(mk, rows_k.iter().map(|&i| r[i]));
        let lk = aat.cholesky()?.solve(&rk);
        for (l, &i) in rows_k.iter().enumerate() {
            lam[i] = lk[l];
        }
    }
    let mut out = x.to_vec();
    for (i, row) in by_row.iter().enumerate() {
        for &(j, v) in row {
            out[j] += v * lam[i];
        }
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}
