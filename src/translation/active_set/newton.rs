//! The multipliers' equations and their Newton iteration.
//!
//! For any multipliers `lambda` the minimiser of the Lagrangian over the knot form is
//! `z(lambda) = z0 - K_eq^-1 G^T lambda` (`K_eq` the equality KKT matrix, `z0` the
//! equality-only optimum), so the slacks are affine in `lambda`:
//! `s(lambda) = h - G z(lambda) = s0 + M lambda`, `M = G K_eq^-1 G^T`. Only the columns of
//! `M` on the rows of the constraints in play are formed (one banded solve per row);
//! everything else is dense and small (at most four rows per cone).
//!
//! The optimality conditions left (stationarity in `z` holds by construction) are
//! complementarity: `lambda in K`, `s in K`, `lambda . s = 0` per cone, i.e. (Moreau)
//! `F(lambda) = lambda - Pi_K(lambda - s(lambda)) = 0`. Newton's method on `F` (semismooth:
//! the primal-dual active-set method) reads the active set off the projection at every
//! step: a cone whose `v = lambda - s` projects to zero is inactive (`lambda = 0`), one
//! that projects into the interior is at its apex (`s = 0`), one that projects onto the
//! boundary is active with `s` and `lambda` on the boundary, and its Jacobian block carries
//! the boundary's curvature `v_0 / |v_b|` (the SQP Hessian term of the active cone).
//! Constraints change sides (are added or dropped) where a step moves `v` across a piece.

use super::Work;

/// One Newton solve.
pub(super) struct NewtonStats {
    pub iterations: usize,
    /// Cones whose piece (inactive, boundary, apex) changed between steps.
    pub switches: usize,
}

/// Stopping tolerance of the equations (relative to the size of the slacks and multipliers).
const EQ_TOL: f64 = 1e-13;

/// A residual this small (relative) where no step decreases it any more is the rounding
/// floor of the dense system: the point goes to the verification.
const STALL_TOL: f64 = 1e-7;

/// The projection `Pi_K(v)` of one cone block (`out`) and the piece it lies on: 0 the
/// apex of `K` (inactive), 1 the boundary, 2 the interior (`v` itself); `jac` (row-major
/// `dim x dim`) its derivative.
fn project(v: &[f64], out: &mut [f64], jac: &mut [f64]) -> u8 {
    let d = v.len();
    jac[..d * d].fill(0.0);
    if d == 1 {
        out[0] = v[0].max(0.0);
        jac[0] = if v[0] > 0.0 { 1.0 } else { 0.0 };
        return if v[0] > 0.0 { 2 } else { 0 };
    }
    let r = norm3(&v[1..4]);
    if r <= v[0] {
        out.copy_from_slice(v);
        for i in 0..4 {
            jac[5 * i] = 1.0;
        }
        return 2;
    }
    if r <= -v[0] {
        out.fill(0.0);
        return 0;
    }
    let u = [v[1] / r, v[2] / r, v[3] / r];
    let a = 0.5 * (v[0] + r);
    out[0] = a;
    let q = v[0] / r;
    jac[0] = 0.5;
    for k in 0..3 {
        out[1 + k] = a * u[k];
        jac[1 + k] = 0.5 * u[k];
        jac[4 * (1 + k)] = 0.5 * u[k];
        for l in 0..3 {
            let id = if k == l { 1.0 + q } else { 0.0 };
            jac[4 * (1 + k) + 1 + l] = 0.5 * (id - q * u[k] * u[l]);
        }
    }
    1
}

fn norm3(x: &[f64]) -> f64 {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

fn norm2(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// `F` over the compact rows, the pieces, and (with `jac`) the per-cone derivatives of the
/// projection (16 entries per cone).
fn residual(
    work: &Work,
    cons: &[usize],
    s: &[f64],
    lam: &[f64],
    f: &mut Vec<f64>,
    pieces: &mut Vec<u8>,
    jac: &mut Vec<f64>,
) {
    f.clear();
    pieces.clear();
    jac.clear();
    for &ci in cons {
        let c = &work.prog.cons[ci];
        let r = c.row;
        let mut v = [0.0; 4];
        for i in 0..c.dim {
            v[i] = lam[r + i] - s[r + i];
        }
        let (mut p, mut dp) = ([0.0; 4], [0.0; 16]);
        pieces.push(project(&v[..c.dim], &mut p[..c.dim], &mut dp));
        jac.extend_from_slice(&dp);
        for i in 0..c.dim {
            f.push(lam[r + i] - p[i]);
        }
    }
}

/// Solves `F = 0` over the constraints `cons` (the others' multipliers stay zero) by
/// Newton's method from `lam` (updated in place). `None` when the Jacobian is singular, no
/// step decreases `|F|`, or it does not converge in `max` steps.
pub(super) fn solve_dual(
    work: &mut Work,
    cons: &[usize],
    lam: &mut [f64],
    max: usize,
) -> Option<NewtonStats> {
    let rows: Vec<usize> = cons
        .iter()
        .flat_map(|&ci| {
            let c = &work.prog.cons[ci];
            c.row..c.row + c.dim
        })
        .collect();
    for &r in &rows {
        work.column(r)?;
    }
    let n = rows.len();
    let (mut f, mut pieces, mut dp) = (Vec::new(), Vec::new(), Vec::new());
    let (mut f_t, mut pieces_t, mut dp_t) = (Vec::new(), Vec::new(), Vec::new());
    let mut s = work.slack(lam);
    residual(work, cons, &s, lam, &mut f, &mut pieces, &mut dp);
    let mut trial = vec![0.0; lam.len()];
    let mut switches = 0;
    for it in 0..=max {
        let sc = s.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let lc = rows.iter().fold(1.0f64, |m, &r| m.max(lam[r].abs()));
        if f.iter().all(|v| v.abs() <= EQ_TOL * (sc + lc)) {
            return Some(NewtonStats {
                iterations: it,
                switches,
            });
        }
        if it == max {
            super::debug(|| format!("newton: no convergence, |F| {:e}", norm2(&f)));
            return None;
        }
        let Some(step) = newton_step(work, cons, &rows, &dp, &f) else {
            super::debug(|| "newton: singular".into());
            return None;
        };
        debug_assert_eq!(step.len(), n);
        // Backtracking on |F| (full steps near the solution).
        let f0 = norm2(&f);
        let mut t = 1.0;
        loop {
            trial.copy_from_slice(lam);
            for (&r, d) in rows.iter().zip(&step) {
                trial[r] += t * d;
            }
            let st = work.slack(&trial);
            residual(work, cons, &st, &trial, &mut f_t, &mut pieces_t, &mut dp_t);
            if norm2(&f_t) <= (1.0 - 1e-4 * t) * f0 {
                lam.copy_from_slice(&trial);
                s = st;
                switches += pieces.iter().zip(&pieces_t).filter(|(a, b)| a != b).count();
                std::mem::swap(&mut f, &mut f_t);
                std::mem::swap(&mut pieces, &mut pieces_t);
                std::mem::swap(&mut dp, &mut dp_t);
                break;
            }
            t *= 0.5;
            if t < 1e-10 {
                super::debug(|| format!("newton: no descent at it {it}, |F| {f0:e}"));
                // At the rounding floor: the verification decides.
                let floor = f.iter().all(|v| v.abs() <= STALL_TOL * (sc + lc));
                return floor.then_some(NewtonStats {
                    iterations: it,
                    switches,
                });
            }
        }
    }
    None
}

/// The Newton step `-J^-1 F`, `J = I - D (I - M)` over the compact rows (`D` the
/// projections' derivatives, block diagonal by cone).
fn newton_step(
    work: &Work,
    cons: &[usize],
    rows: &[usize],
    dp: &[f64],
    f: &[f64],
) -> Option<Vec<f64>> {
    let n = rows.len();
    let col: Vec<&[f64]> = rows
        .iter()
        .map(|&r| work.mcol[r].as_deref().unwrap())
        .collect();
    let mut jac = nalgebra::DMatrix::<f64>::identity(n, n);
    let mut o = 0;
    for (ic, &ci) in cons.iter().enumerate() {
        let c = &work.prog.cons[ci];
        let (r, d) = (c.row, c.dim);
        let dpc = &dp[16 * ic..16 * ic + 16];
        let ld = if d == 1 { 1 } else { 4 };
        for i in 0..d {
            for j in 0..n {
                // (D (I - M))[i][j] = D[i][j - o] (j in this cone) - sum_k D[i][k] M[r + k][j].
                let mut v = 0.0;
                for k in 0..d {
                    v -= dpc[i * ld + k] * col[j][r + k];
                }
                if j >= o && j < o + d {
                    v += dpc[i * ld + j - o];
                }
                jac[(o + i, j)] -= v;
            }
        }
        o += d;
    }
    let rhs = nalgebra::DVector::from_iterator(n, f.iter().map(|v| -v));
    let d = jac.lu().solve(&rhs)?;
    d.iter()
        .all(|v| v.is_finite())
        .then(|| d.iter().copied().collect())
}
