//! The whitened null-space form of a conic program (rescue "W" of `docs/solver.md`).
//!
//! Every point that meets the equalities is `x = x0 + B w`: `x0` the optimum of the
//! equalities alone and `B` a basis of their null space, orthonormal in the cost's metric,
//! so that the snap cost is exactly `u^7 J = j0 + |w|^2`. Left are a program with an
//! identity objective and only the inequality rows (corridor samples and cones), and a
//! certificate of infeasibility that means something physical: a `z` in the dual cone
//! with `b'.z < 0` proves `|w| >= -b'.z / |A'^T z|`, i.e. that every trajectory meeting
//! the constraints costs at least `(j0 + (b'.z / |A'^T z|)^2) / u^7` (SI), whatever the
//! scaling of the rows or of the variables.

use super::{
    Attempt, AttemptLog, ConicOutcome, ConicProgram, PlanError, RESCUE_ATTEMPTS, Scaled,
    VERIFY_TOL, dense_csc, project_soc, verified,
};
use crate::numerics::dd::Dd;
use crate::translation::polish::polish;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

/// Largest number of (Clarabel) variables for the whitened form: its dense SVD costs the
/// cube of that number (240: 10 segments, a few milliseconds).
const MAX_VARS: usize = 240;

/// A program is reported infeasible by this form when every trajectory meeting its
/// constraints provably costs more than this factor times the cost of the equalities
/// alone (the program's own scale: both scale alike with time and distance). The steepest
/// feasible stress programs cost about 1e6 times their relaxation (see `docs/solver.md`).
pub(super) const INFEASIBLE_FACTOR: f64 = 1e13;

pub(super) struct Whitened {
    /// `x = x0 + B w` (Clarabel's variables).
    pub(super) x0: DVector<f64>,
    pub(super) basis: DMatrix<f64>,
    /// `x0' H x0 = u^7 J_min`.
    pub(super) j0: f64,
    /// Inequality rows `A' w + s = b'` (`A' = A_I B`, `b' = b_I - A_I x0`), each row (each
    /// cone block) scaled to a unit largest coefficient.
    pub(super) a: DMatrix<f64>,
    pub(super) b: DVector<f64>,
    /// The factor each inequality row was divided by.
    f: Vec<f64>,
    pub(super) n_nonneg: usize,
    pub(super) n_soc: usize,
    /// `u^7`.
    pub(super) u7: f64,
}

/// What [`Whitened::solve`] found.
pub(super) enum Found {
    Outcome(ConicOutcome),
    /// A certificate that proves only this lower bound on the cost (SI).
    CostAbove(f64),
    Nothing,
}

impl Whitened {
    /// The whitened form of `s`, `None` when it is too large, the equalities are
    /// inconsistent or the cost is not positive definite on their null space.
    pub(super) fn new(s: &Scaled) -> Option<Whitened> {
        Whitened::build(s, false)
    }

    /// [`Whitened::new`] with `x0` and every column of `B` projected onto the exact
    /// solution set and null space of the equalities: iterative refinement with residuals
    /// in double-double, so that `A_eq x0 - b_eq` and `A_eq B` are those of the rounded
    /// entries (about 1e-16 of their scale) instead of the SVD's accuracy (2e-15 on case
    /// 199). Far from the relaxation (`|x|` of 1e10), `x0 + B w` then still meets the
    /// equalities, and the polish moves it by rounding only (rescue P, `docs/solver.md`).
    pub(super) fn exact(s: &Scaled) -> Option<Whitened> {
        Whitened::build(s, true)
    }

    fn build(s: &Scaled, exact: bool) -> Option<Whitened> {
        let (nv, m) = (s.nv, s.n_eq);
        if nv > MAX_VARS {
            return None;
        }
        let mut aeq = DMatrix::<f64>::zeros(m.max(nv), nv);
        let mut ai = DMatrix::<f64>::zeros(s.b.len() - m, nv);
        for &(i, j, v) in &s.a_trip {
            if i < m {
                aeq[(i, j)] += v;
            } else {
                ai[(i - m, j)] += v;
            }
        }
        let mut beq = DVector::<f64>::zeros(m.max(nv));
        beq.rows_mut(0, m)
            .copy_from(&DVector::from_column_slice(&s.b[..m]));
        let svd = aeq.clone().svd(true, true);
        let (u, vt) = (svd.u.as_ref()?, svd.v_t.as_ref()?);
        let smax = svd.singular_values.max();
        let tol = 1e-12 * smax * nv as f64;
        let null: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&k| svd.singular_values[k] <= tol)
            .collect();
        // The minimum-norm solution, then two steps of iterative refinement (the residual
        // of one pseudo-inverse solve can exceed the check below on badly scaled rows).
        let pinv = |r: &DVector<f64>| {
            let mut x = DVector::<f64>::zeros(nv);
            for (k, &sv) in svd.singular_values.iter().enumerate() {
                if sv > tol {
                    x += vt.row(k).transpose() * (u.column(k).dot(r) / sv);
                }
            }
            x
        };
        let mut xp = pinv(&beq);
        for _ in 0..2 {
            let r = &beq - &aeq * &xp;
            xp += pinv(&r);
        }
        let bnorm = beq.amax().max(1.0);
        // (Near-null directions counted as null only enlarge the set a certificate
        // rules out; the offset must meet the equalities to the verification's tolerance.)
        if (&aeq * &xp - &beq).amax() > 1e-7 * bnorm || null.is_empty() {
            return None;
        }
        let n = DMatrix::from_fn(nv, null.len(), |i, c| vt[(null[c], i)]);
        let mut h = DMatrix::<f64>::zeros(nv, nv);
        for &(i, j, v) in &s.p_trip {
            h[(i, j)] += 0.5 * v;
            if i != j {
                h[(j, i)] += 0.5 * v;
            }
        }
        let hn = &h * &n;
        let mm = n.transpose() * &hn;
        let chol = mm.clone().cholesky()?;
        let ystar = -chol.solve(&(hn.transpose() * &xp));
        let x0 = &xp + &n * ystar;
        // B = N L^-T: cost (x0 + B w) = j0 + |w|^2.
        let lt_inv = chol
            .l()
            .transpose()
            .solve_upper_triangular(&DMatrix::identity(null.len(), null.len()))?;
        let mut basis = &n * lt_inv;
        let mut x0 = x0;
        if exact {
            // `A_eq v - rhs` with every product and sum in double-double, rounded once.
            let residual = |v: &[f64], rhs: Option<&[f64]>| {
                let mut acc = vec![Dd::default(); beq.len()];
                for &(i, j, a) in s.a_trip.iter().filter(|e| e.0 < m) {
                    acc[i] = acc[i] + Dd::new(a) * Dd::new(v[j]);
                }
                if let Some(rhs) = rhs {
                    for (a, &r) in acc.iter_mut().zip(rhs) {
                        *a = *a - Dd::new(r);
                    }
                }
                DVector::from_iterator(acc.len(), acc.iter().map(|d| d.hi))
            };
            let refine = |v: &mut DVector<f64>, rhs: Option<&[f64]>| {
                for _ in 0..3 {
                    let r = residual(v.as_slice(), rhs);
                    *v -= pinv(&r);
                }
            };
            refine(&mut x0, Some(&s.b[..m]));
            for mut col in basis.column_iter_mut() {
                let mut c = col.clone_owned();
                refine(&mut c, None);
                col.copy_from(&c);
            }
        }
        let j0 = x0.dot(&(&h * &x0));
        let mut a = &ai * &basis;
        let mut b = DVector::from_column_slice(&s.b[m..]) - &ai * &x0;
        let n_nonneg = s.n_nonneg;
        let mut f = vec![1.0; b.len()];
        // A row (cone block) that no trajectory moves is a constant constraint: met to
        // rounding, it is made exactly met, so that rounding cannot fake a certificate.
        let (amax, bmax) = (a.amax(), b.amax().max(1.0));
        let mut scale_rows = |r0: usize, len: usize| {
            let m = a.rows(r0, len).amax();
            if m <= 1e-12 * amax {
                let mut c: Vec<f64> = b.rows(r0, len).iter().copied().collect();
                if len == 1 {
                    c[0] = c[0].max(0.0);
                } else {
                    project_soc(&mut c);
                }
                let old = b.rows(r0, len);
                let moved =
                    (c.iter().zip(old.iter())).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
                if moved <= 1e-6 * bmax {
                    b.rows_mut(r0, len).copy_from_slice(&c);
                }
            } else if m.is_finite() {
                a.rows_mut(r0, len).scale_mut(1.0 / m);
                b.rows_mut(r0, len).scale_mut(1.0 / m);
                f[r0..r0 + len].iter_mut().for_each(|x| *x = m);
            }
        };
        for r in 0..n_nonneg {
            scale_rows(r, 1);
        }
        for c in 0..s.n_soc {
            scale_rows(n_nonneg + 4 * c, 4);
        }
        Some(Whitened {
            x0,
            basis,
            j0,
            a,
            b,
            f,
            n_nonneg,
            n_soc: s.n_soc,
            u7: s.unit.powi(7),
        })
    }

    fn cones(&self) -> Vec<SupportedConeT<f64>> {
        let mut cones = Vec::new();
        if self.n_nonneg > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(self.n_nonneg));
        }
        cones.extend((0..self.n_soc).map(|_| SupportedConeT::SecondOrderConeT(4)));
        cones
    }

    /// The smallest cost (SI) of a trajectory meeting the constraints that the
    /// certificate `z` of the inequality rows proves (0 when it proves nothing).
    pub(super) fn cost_bound(&self, z: &[f64]) -> f64 {
        if z.len() != self.b.len() || !z.iter().all(|v| v.is_finite()) {
            return 0.0;
        }
        let mut z = self.project(DVector::from_column_slice(z));
        let mut best = self.bound_of(&z);
        // Refinement: the least-squares correction on the rows the certificate uses
        // (every candidate is projected onto the dual cone and checked as the first).
        for _ in 0..3 {
            let Some(next) = self.refined(&z) else { break };
            let b = self.bound_of(&next);
            if !(b > best) {
                break;
            }
            (best, z) = (b, next);
        }
        best
    }

    /// `z` projected onto the dual cone.
    fn project(&self, mut z: DVector<f64>) -> DVector<f64> {
        for v in z.rows_mut(0, self.n_nonneg).iter_mut() {
            *v = v.max(0.0);
        }
        for c in z.as_mut_slice()[self.n_nonneg..].chunks_mut(4) {
            project_soc(c);
        }
        z
    }

    /// `z + dz`, `dz` the least-squares solution of `A'^T dz = -A'^T z` on the rows where
    /// `z` is not negligible (whole cone blocks), projected onto the dual cone.
    fn refined(&self, z: &DVector<f64>) -> Option<DVector<f64>> {
        let zmax = z.amax();
        let keep = |i: usize| {
            let r0 = if i < self.n_nonneg {
                i
            } else {
                i - (i - self.n_nonneg) % 4
            };
            let len = if i < self.n_nonneg { 1 } else { 4 };
            z.rows(r0, len).amax() > 1e-9 * zmax
        };
        let rows: Vec<usize> = (0..z.len()).filter(|&i| keep(i)).collect();
        let sub = DMatrix::from_fn(rows.len(), self.a.ncols(), |i, c| self.a[(rows[i], c)]);
        let r = self.a.transpose() * z;
        let dz = sub.transpose().svd(true, true).solve(&(-r), 1e-14).ok()?;
        let mut next = z.clone();
        for (l, &i) in rows.iter().enumerate() {
            next[i] += dz[l];
        }
        Some(self.project(next))
    }

    /// The bound of a `z` in the dual cone.
    /// Computed with the worst case of its rounding: `b'.z` and `A'^T z` are sums of `m`
    /// products, each within `gamma_m` (`m eps / (1 - m eps)`) of the sum of their terms'
    /// sizes (Higham, Accuracy and Stability, 3.1), so the bound uses `b'.z` raised and
    /// `|A'^T z|` enlarged by that: a certificate cannot owe its strength to rounding.
    fn bound_of(&self, z: &DVector<f64>) -> f64 {
        let n = self.b.len() as f64 * f64::EPSILON;
        let gamma = n / (1.0 - n);
        let za = z.abs();
        let bz = self.b.dot(z) + gamma * self.b.abs().dot(&za);
        let r = self.a.transpose() * z;
        if !(bz < 0.0) {
            return 0.0;
        }
        let rn = r.norm() * (1.0 + gamma) + gamma * (self.a.abs().transpose() * &za).norm();
        if rn == 0.0 {
            return f64::INFINITY;
        }
        (self.j0 + (bz / rn).powi(2)) / self.u7
    }

    /// [`Whitened::cost_bound`] of a certificate `z` of the program `s` itself (all its
    /// rows: the equality part drops out, the inequality part is rescaled as the rows).
    pub(super) fn cost_bound_full(&self, s: &Scaled, z: &[f64]) -> f64 {
        if z.len() != s.b.len() {
            return 0.0;
        }
        let zi: Vec<f64> = z[s.n_eq..]
            .iter()
            .zip(&self.f)
            .map(|(z, f)| z * f)
            .collect();
        self.cost_bound(&zi)
    }

    /// The whitened Farkas program: the certificate with the largest cost bound,
    /// `min t` subject to `b'.z = -1`, `|A'^T z| <= t` and `z` in the dual cone (the
    /// bound is then `(j0 + 1 / t^2) / u^7`); the bound its point proves (SI), checked as
    /// any other by [`Whitened::cost_bound`].
    pub(super) fn farkas(&self, statuses: &mut Vec<String>) -> Result<f64, PlanError> {
        let (mi, k) = (self.b.len(), self.basis.ncols());
        let t = mi; // the variable t after z
        let (mut r, mut c, mut v) = (Vec::new(), Vec::new(), Vec::new());
        let mut push = |i: usize, j: usize, x: f64| {
            if x != 0.0 {
                r.push(i);
                c.push(j);
                v.push(x);
            }
        };
        for (j, &bj) in self.b.iter().enumerate() {
            push(0, j, bj);
        }
        push(1, t, -1.0);
        for col in 0..k {
            for j in 0..mi {
                push(2 + col, j, -self.a[(j, col)]);
            }
        }
        for j in 0..mi {
            push(2 + k + j, j, -1.0);
        }
        let rows = 2 + k + mi;
        let am = CscMatrix::new_from_triplets(rows, mi + 1, r, c, v);
        let zero = CscMatrix::new_from_triplets(mi + 1, mi + 1, vec![], vec![], vec![]);
        let mut rhs = vec![0.0; rows];
        rhs[0] = -1.0;
        let mut q = vec![0.0; mi + 1];
        q[t] = 1.0;
        let mut cones = vec![
            SupportedConeT::ZeroConeT(1),
            SupportedConeT::SecondOrderConeT(k + 1),
        ];
        cones.extend(self.cones());
        let settings = clarabel::solver::DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(400)
            .tol_gap_abs(1e-14)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .build()
            .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))?;
        let mut solver = DefaultSolver::new(&zero, &q, &am, &rhs, &cones, settings)
            .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
        solver.solve();
        let sol = &solver.solution;
        statuses.push(format!("whitened farkas {:?}", sol.status));
        Ok(self.cost_bound(&sol.x[..mi]))
    }

    /// The whitened attempts (rescue W of `docs/solver.md`): the certificates the attempts
    /// of `log` found, read as cost bounds; the whitened program scaled for the median
    /// cost reached; the whitened Farkas program; and the whitened program scaled for the
    /// cost bound that program proved (and 100 times it).
    pub(super) fn rescue(
        &self,
        s: &Scaled,
        p: &ConicProgram,
        log: &mut AttemptLog,
    ) -> Result<Option<ConicOutcome>, PlanError> {
        let proved = |w: &Whitened, z: &Vec<f64>| w.rules_out(p, w.cost_bound_full(s, z));
        if log.certificates.iter().any(|z| proved(self, z)) {
            return Ok(Some(ConicOutcome::Infeasible));
        }
        let j = log.median_cost().unwrap_or(p.cost_hint);
        if let Found::Outcome(o) = self.solve(s, p, j, &RESCUE_ATTEMPTS, &mut log.statuses)? {
            return Ok(Some(o));
        }
        let bound = self.farkas(&mut log.statuses)?;
        if self.rules_out(p, bound) {
            return Ok(Some(ConicOutcome::Infeasible));
        }
        // Every feasible point costs at least `bound`: the program scaled for that cost.
        if !(bound > 0.0 && bound.is_finite()) {
            return Ok(None);
        }
        for f in [1.0, 100.0] {
            match self.solve(s, p, f * bound, &RESCUE_ATTEMPTS, &mut log.statuses)? {
                Found::Outcome(o) => return Ok(Some(o)),
                Found::CostAbove(c) if self.rules_out(p, c) => {
                    return Ok(Some(ConicOutcome::Infeasible));
                }
                _ => {}
            }
        }
        Ok(None)
    }

    /// Whether a cost bound (SI) rules out every plausible trajectory of `p`.
    pub(super) fn rules_out(&self, p: &ConicProgram, bound: f64) -> bool {
        let relaxation = p.cost_hint.max(self.j0 / self.u7);
        relaxation > 0.0 && bound > INFEASIBLE_FACTOR * relaxation
    }

    /// Runs `attempts` on the whitened program with the objective scaled for an expected
    /// cost `cost` (SI): a verified optimum, an infeasibility whose certificate rules out
    /// every plausible trajectory, the best cost bound seen, or nothing.
    pub(super) fn solve(
        &self,
        s: &Scaled,
        p: &ConicProgram,
        cost: f64,
        attempts: &[Attempt],
        statuses: &mut Vec<String>,
    ) -> Result<Found, PlanError> {
        let k = self.basis.ncols();
        // Objective scale * |w|^2, |w|^2 expected about u^7 cost - j0.
        let scale = 1.0 / (cost * self.u7 - self.j0).max(self.j0 * 1e-6).max(1e-12);
        let pm = CscMatrix::new_from_triplets(
            k,
            k,
            (0..k).collect(),
            (0..k).collect(),
            vec![2.0 * scale; k],
        );
        let am = dense_csc(&self.a, false);
        let (q, cones, eq_rows) = (vec![0.0; k], self.cones(), s.eq_rows());
        let mut best = 0.0f64;
        for a in attempts {
            let mut solver =
                DefaultSolver::new(&pm, &q, &am, self.b.as_slice(), &cones, a.settings()?)
                    .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
            solver.solve();
            let sol = &solver.solution;
            statuses.push(format!("whitened {:?}", sol.status));
            if matches!(
                sol.status,
                SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
            ) {
                let bound = self.cost_bound(&sol.z);
                if self.rules_out(p, bound) {
                    return Ok(Found::Outcome(ConicOutcome::Infeasible));
                }
                best = best.max(bound);
                continue;
            }
            if !sol.x.iter().all(|v| v.is_finite()) {
                continue;
            }
            let w = DVector::from_column_slice(&sol.x);
            let x = &self.x0 + &self.basis * w;
            let (primal, dual) = (
                (self.j0 + sol.obj_val / scale) / self.u7,
                (self.j0 + sol.obj_val_dual / scale) / self.u7,
            );
            if let Some(xp) = polish(x.as_slice(), &eq_rows, &s.b[..s.n_eq], s.n_eq) {
                let c = s.to_si(&xp);
                if verified(p, &c, primal, dual, VERIFY_TOL) {
                    return Ok(Found::Outcome(ConicOutcome::Solved(c)));
                }
            }
        }
        Ok(if best > 0.0 {
            Found::CostAbove(best)
        } else {
            Found::Nothing
        })
    }
}
