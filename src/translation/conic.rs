//! Clarabel path of the translational program: cones (posture-aware attitude constraints,
//! errata 3), corridor inequalities and equalities.
//!
//! Formulation (independent of the Hermite fast path): the variables are the monomial
//! coefficients of every segment and axis, `x[(j * 3 + axis) * 8 + i]`, of `p_j(s) = x(T_j s)`
//! in the segment's normalised time `s in [0, 1]`; derivatives are expressed in the time unit
//! `u` = mean segment duration (`x_u^(d) = (T_j / u)^-d p^(d)`). Both scalings matter: with
//! one global unit, short segments next to long ones make Clarabel stall or report false
//! infeasibility. The cost is the exact snap integral, `P = 2 H / sqrt(J0)` (upper triangle,
//! `J0` an estimate of the optimum); the equalities (waypoints, continuity of orders 1..4,
//! fixed knot derivatives, window velocity) form a zero cone, the corridor samples a
//! nonnegative cone and each attitude cone a second-order cone of dimension 4 (a half-space
//! at 90 degrees).

use crate::model::error::PlanError;
use crate::numerics::poly::falling;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// A corridor sample: `min <= position(segment, tau) <= max` (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct BoxSample {
    /// Segment index.
    pub segment: usize,
    /// Local time, s.
    pub tau: f64,
    /// m.
    pub min: [f64; 3],
    /// m.
    pub max: [f64; 3],
}

/// An attitude cone sample: `eta (w . axis) >= cos_half_angle |w|`, `w = a + g e3` (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct ConeSample {
    /// Segment index.
    pub segment: usize,
    /// Local time, s.
    pub tau: f64,
    /// Unit axis.
    pub axis: [f64; 3],
    /// +1 or -1 (posture of the segment).
    pub eta: f64,
    /// cos(half_angle) in [0, 1).
    pub cos_half_angle: f64,
}

/// One translational program in solver-independent form (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct ConicProgram {
    /// T_j > 0.
    pub durations: Vec<f64>,
    /// m/s^2.
    pub gravity: f64,
    /// `knots[k][d]`: fixed value of the derivative of order `d` (0..3) at waypoint `k`
    /// (all three axes), `None` where free. Positions must be fixed.
    pub knots: Vec<[Option<[f64; 3]>; 4]>,
    /// `(k, u)`: velocity at waypoint `k` orthogonal to `u` (eq. 26).
    pub velocity_planes: Vec<(usize, [f64; 3])>,
    /// Corridor samples.
    pub boxes: Vec<BoxSample>,
    /// Attitude cone samples.
    pub cones: Vec<ConeSample>,
    /// Expected order of the optimal cost J (SI), e.g. the optimum of the equalities alone;
    /// 0 when unknown. Only used to scale the objective.
    pub cost_hint: f64,
}

/// Result of a conic solve.
#[derive(Clone, Debug, PartialEq)]
pub enum ConicOutcome {
    /// SI monomial coefficients `coeffs[segment][axis]`.
    Solved(Vec<[[f64; 8]; 3]>),
    /// Clarabel returned a primal infeasibility certificate.
    Infeasible,
}

/// Row of the `order`-th scaled derivative at scaled local time `s` over the 8 coefficients.
fn deriv_row(order: usize, s: f64) -> [f64; 8] {
    let mut r = [0.0; 8];
    for (i, ri) in r.iter_mut().enumerate().skip(order) {
        *ri = falling(i, order) * s.powi((i - order) as i32);
    }
    r
}

struct Builder {
    rows: usize,
    ri: Vec<usize>,
    ci: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
}

impl Builder {
    fn new() -> Builder {
        Builder {
            rows: 0,
            ri: Vec::new(),
            ci: Vec::new(),
            v: Vec::new(),
            b: Vec::new(),
        }
    }
    /// Adds a row `sum a_i x_i + s = b`, divided by `f` (> 0).
    fn row_scaled(&mut self, entries: &[(usize, f64)], b: f64, f: f64) {
        for &(c, a) in entries {
            if a != 0.0 {
                self.ri.push(self.rows);
                self.ci.push(c);
                self.v.push(a / f);
            }
        }
        self.b.push(b / f);
        self.rows += 1;
    }
    /// Adds a row `sum a_i x_i + s = b` scaled to unit largest coefficient (zero and
    /// nonnegative cones are invariant under a positive row scaling).
    fn row(&mut self, entries: &[(usize, f64)], b: f64) {
        self.row_scaled(entries, b, row_max(entries));
    }
}

/// Largest coefficient of a row (1 for an empty row).
fn row_max(entries: &[(usize, f64)]) -> f64 {
    let m = entries.iter().fold(0.0f64, |m, e| m.max(e.1.abs()));
    if m > 0.0 && m.is_finite() { m } else { 1.0 }
}

fn var(j: usize, axis: usize, i: usize) -> usize {
    (j * 3 + axis) * 8 + i
}

/// Solves the program with Clarabel. Infeasibility is an outcome; anything else that stops
/// the solver without a verified answer is [`PlanError::Solver`].
pub fn solve(p: &ConicProgram) -> Result<ConicOutcome, PlanError> {
    solve_as(p, Formulation::Monomial)
}

/// Solves the program by its reduced formulation ([`Formulation::Reduced`]: the null space
/// of the single-axis equalities) and, when that does not verify, by [`solve`]: the same
/// answers (every one verified), usually faster.
pub fn solve_auto(p: &ConicProgram) -> Result<ConicOutcome, PlanError> {
    solve_as(p, Formulation::Auto)
}

/// The reduced formulation alone, at any size: a verified optimum, or
/// [`PlanError::Solver`] (also when the program is infeasible). For cross-checks against
/// [`solve`]; [`solve_auto`] uses it only up to 4 segments.
pub fn solve_reduced(p: &ConicProgram) -> Result<ConicOutcome, PlanError> {
    solve_as(p, Formulation::Reduced)
}

/// Which formulation(s) [`solve_as`] tries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formulation {
    /// Monomial coefficients of every segment, all equalities as rows ([`solve`]).
    Monomial,
    /// Only the null space of the single-axis equalities ([`solve_reduced`]).
    Reduced,
    /// The reduced formulation, then the monomial one when it does not verify.
    Auto,
}

/// Largest number of monomial variables (24 per segment) for the reduced formulation: its
/// dense null-space bases cost the cube of the per-axis variable count, and at 8 segments
/// the bench programs were faster in the monomial formulation (measured, see
/// `benches/translation.rs`).
const REDUCED_MAX_VARS: usize = 24 * 4;

/// Solves the program in the given formulation(s); see [`solve`].
pub fn solve_as(p: &ConicProgram, formulation: Formulation) -> Result<ConicOutcome, PlanError> {
    let n = p.durations.len();
    if n == 0 || p.knots.len() != n + 1 || p.durations.iter().any(|&t| !(t > 0.0 && t.is_finite()))
    {
        return Err(PlanError::Solver("malformed conic program".into()));
    }
    // Time unit u = mean duration; on segment j the variables are the monomial coefficients
    // of p_j(s) = x(T_j s), s in [0, 1] (each segment in its own normalised time, so that
    // short and long segments are equally well scaled): x^(d) = T_j^-d p^(d), and in the
    // time unit u, x_u^(d) = u^d x^(d) = T'_j^-d p^(d) with T'_j = T_j / u.
    let unit = p.durations.iter().sum::<f64>() / n as f64;
    let tau: Vec<f64> = p.durations.iter().map(|&t| t / unit).collect();
    let up = [1.0, unit, unit * unit, unit * unit * unit];
    let g = p.gravity * unit * unit;
    let nv = 24 * n;
    // Variable scaling: segment j's variables are sigma_j^-1 p_j with sigma_j = T'_j^3.5,
    // so that every segment's snap cost is the same form (T'^-7 sigma^2 = 1): without it a
    // short segment's cost is larger than a long one's by the duration ratio to the 7th.
    let sigma: Vec<f64> = tau.iter().map(|&t| t.powf(3.5)).collect();

    // P = 2 H / sqrt(J0), upper triangle, with H_j = T'_j^-7 Q01 and J0 the expected optimum
    // (time unit u): the primal cost and the equality multipliers then have comparable
    // magnitudes (about sqrt(J0)); this does not move the optimum. Unscaled (costs up to
    // 1e7) or fully scaled (cost 1) objectives both stall Clarabel on some test programs.
    let obj_scale = 1.0 / (p.cost_hint * unit.powi(7)).max(1.0).sqrt();
    let (mut pr, mut pc, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        let w = tau[j].powi(-7) * sigma[j] * sigma[j];
        for axis in 0..3 {
            for i in 4..8 {
                for k in i..8 {
                    let h = falling(i, 4) * falling(k, 4) / (i + k - 7) as f64;
                    pr.push(var(j, axis, i));
                    pc.push(var(j, axis, k));
                    pv.push(2.0 * h * w * obj_scale);
                }
            }
        }
    }
    let p_trip: Vec<(usize, usize, f64)> = (0..pr.len()).map(|e| (pr[e], pc[e], pv[e])).collect();
    let pm = CscMatrix::new_from_triplets(nv, nv, pr, pc, pv);
    // (segment, s) of waypoint k: the start of segment k, the end of the last.
    let at = |k: usize| if k < n { (k, 0.0) } else { (n - 1, 1.0) };
    // Row of T'_j^d x_u^(d) = p^(d)(s) for axis `axis`, scaled by `f`.
    let row = |j: usize, axis: usize, d: usize, s: f64, f: f64| -> Vec<(usize, f64)> {
        let r = deriv_row(d, s);
        (0..8)
            .map(|i| (var(j, axis, i), f * sigma[j] * r[i]))
            .collect()
    };

    let mut eq = Builder::new();
    // Waypoint positions and fixed derivatives.
    for (k, kn) in p.knots.iter().enumerate() {
        let (j, s) = at(k);
        let Some(pos) = kn[0] else {
            return Err(PlanError::Solver("waypoint position missing".into()));
        };
        for (d, val) in kn.iter().enumerate() {
            if let Some(val) = val {
                let td = tau[j].powi(d as i32);
                for axis in 0..3 {
                    eq.row(&row(j, axis, d, s, 1.0), val[axis] * up[d] * td);
                }
            }
        }
        // The end position of segment k-1 (interior waypoints).
        if k > 0 && k < n {
            for axis in 0..3 {
                eq.row(&row(k - 1, axis, 0, 1.0, 1.0), pos[axis]);
            }
        }
    }
    // Continuity of orders 1..4 at interior waypoints (in the time unit u, times m^d with
    // m the shorter of the two normalised durations).
    for k in 1..n {
        let m = tau[k - 1].min(tau[k]);
        for d in 1..=4 {
            let fe = (m / tau[k - 1]).powi(d as i32);
            let fs = (m / tau[k]).powi(d as i32);
            for axis in 0..3 {
                let mut e = row(k - 1, axis, d, 1.0, fe);
                e.extend(row(k, axis, d, 0.0, -fs));
                eq.row(&e, 0.0);
            }
        }
    }
    // Window velocity planes (eq. 26).
    for &(k, u) in &p.velocity_planes {
        let (j, s) = at(k);
        let mut e = Vec::new();
        for axis in 0..3 {
            e.extend(row(j, axis, 1, s, u[axis]));
        }
        eq.row(&e, 0.0);
    }
    let n_eq = eq.rows;

    // Corridor samples: p <= max and -p <= -min.
    let mut all = eq;
    for bx in &p.boxes {
        let s = bx.tau / p.durations[bx.segment];
        for axis in 0..3 {
            all.row(&row(bx.segment, axis, 0, s, 1.0), bx.max[axis]);
            all.row(&row(bx.segment, axis, 0, s, -1.0), -bx.min[axis]);
        }
    }
    // Cones on T'^2 w_u = p'' + T'^2 g_u e3 (a positive multiple of w: same cone).
    // Half-spaces (cos = 0): eta u . w >= 0  <=>  -eta u . p'' + s = eta u_z T'^2 g_u.
    let half: Vec<&ConeSample> = p.cones.iter().filter(|c| c.cos_half_angle <= 0.0).collect();
    let socs: Vec<&ConeSample> = p.cones.iter().filter(|c| c.cos_half_angle > 0.0).collect();
    for c in &half {
        let s = c.tau / p.durations[c.segment];
        let gz = g * tau[c.segment] * tau[c.segment];
        let mut e = Vec::new();
        for axis in 0..3 {
            e.extend(row(c.segment, axis, 2, s, -c.eta * c.axis[axis]));
        }
        all.row(&e, c.eta * c.axis[2] * gz);
    }
    let n_nonneg = all.rows - n_eq;
    // SOC: s0 = eta u . w, s_{1..3} = cos w, s = b - A x; the four rows share one scale
    // (the cone is invariant under a positive scaling, not under scaling single rows).
    for c in &socs {
        let s = c.tau / p.durations[c.segment];
        let gz = g * tau[c.segment] * tau[c.segment];
        let mut e = Vec::new();
        for axis in 0..3 {
            e.extend(row(c.segment, axis, 2, s, -c.eta * c.axis[axis]));
        }
        let rest: Vec<Vec<(usize, f64)>> = (0..3)
            .map(|axis| row(c.segment, axis, 2, s, -c.cos_half_angle))
            .collect();
        let f = rest.iter().map(|r| row_max(r)).fold(row_max(&e), f64::max);
        all.row_scaled(&e, c.eta * c.axis[2] * gz, f);
        for (axis, r) in rest.iter().enumerate() {
            let b = if axis == 2 {
                c.cos_half_angle * gz
            } else {
                0.0
            };
            all.row_scaled(r, b, f);
        }
    }
    // The equality rows, kept for the polish.
    let eq_rows: Vec<(usize, usize, f64)> = (0..all.ri.len())
        .filter(|&e| all.ri[e] < n_eq)
        .map(|e| (all.ri[e], all.ci[e], all.v[e]))
        .collect();
    let eq_b = all.b[..n_eq].to_vec();
    let b_all = all.b.clone();
    let a_trip: Vec<(usize, usize, f64)> = (0..all.ri.len())
        .map(|e| (all.ri[e], all.ci[e], all.v[e]))
        .collect();
    let am = CscMatrix::new_from_triplets(all.rows, nv, all.ri, all.ci, all.v);
    let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
    if n_nonneg > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));
    }
    for _ in &socs {
        cones.push(SupportedConeT::SecondOrderConeT(4));
    }
    let q = vec![0.0; nv];
    let to_si = |x: &[f64]| -> Vec<[[f64; 8]; 3]> {
        (0..n)
            .map(|j| {
                let mut c = [[0.0; 8]; 3];
                for (axis, ca) in c.iter_mut().enumerate() {
                    let mut ti = 1.0;
                    for (i, ci) in ca.iter_mut().enumerate() {
                        *ci = sigma[j] * x[var(j, axis, i)] / ti;
                        ti *= p.durations[j];
                    }
                }
                c
            })
            .collect()
    };
    // Objective of the scaled problem = obj_scale * u^7 * J (J the SI snap cost).
    let to_cost = obj_scale * unit.powi(7);
    // Attempts: a quick one (no iterative refinement of the KKT solves, no equilibration,
    // the same tolerances: it usually verifies, and costs about half of the next
    // one), the default settings, then tighter tolerances, then settings that got past
    // the stalls seen on knife-edge windows (cones near their apex at a free-fall instant):
    // no equilibration, more iterations; then a larger static regularisation. Every answer
    // is verified, whatever the attempt.
    let mut statuses = Vec::new();
    let mut infeasible = false;
    if formulation != Formulation::Monomial {
        let red = if formulation == Formulation::Reduced || nv <= REDUCED_MAX_VARS {
            reduced(nv, &p_trip, &a_trip, &b_all, n_eq, n_nonneg, socs.len())
        } else {
            None
        };
        if let Some((x, pobj, dobj)) = red {
            let (primal, dual) = (pobj / to_cost, dobj / to_cost);
            if let Some(xp) = polish(&x, &eq_rows, &eq_b, n_eq) {
                let c = to_si(&xp);
                if verified(p, &c, primal, dual, QUICK_TOL) {
                    return Ok(ConicOutcome::Solved(c));
                }
            }
        }
        if formulation == Formulation::Reduced {
            return Err(PlanError::Solver(
                "reduced formulation found no verified optimum".into(),
            ));
        }
        statuses.push("reduced unverified".to_string());
    }
    for attempt in 0..ATTEMPTS {
        let mut b = DefaultSettingsBuilder::default();
        b.verbose(false)
            .tol_gap_abs(1e-9)
            .tol_gap_rel(1e-9)
            .tol_feas(1e-9)
            .max_iter(200);
        match attempt {
            0 => {
                b.iterative_refinement_enable(false)
                    .equilibrate_enable(false);
            }
            1 => {}
            2 => {
                // Clarabel's tolerances are relative to the norms of the scaled problem;
                // tighter ones bring its point closer in every constraint.
                b.tol_feas(1e-13)
                    .tol_gap_abs(1e-13)
                    .tol_gap_rel(1e-13)
                    .max_iter(400);
            }
            3 => {
                b.equilibrate_enable(false).max_iter(400);
            }
            _ => {
                b.max_iter(400)
                    .static_regularization_constant(1e-7)
                    .tol_feas(1e-8)
                    .tol_gap_rel(1e-8);
            }
        }
        let settings = b
            .build()
            .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))?;
        let mut solver = DefaultSolver::new(&pm, &q, &am, &b_all, &cones, settings)
            .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
        solver.solve();
        let sol = &solver.solution;
        statuses.push(format!("{:?}", sol.status));
        match sol.status {
            SolverStatus::PrimalInfeasible => {
                return Ok(ConicOutcome::Infeasible);
            }
            SolverStatus::AlmostPrimalInfeasible => {
                infeasible = true;
                continue;
            }
            _ => {}
        }
        if !sol.x.iter().all(|v| v.is_finite()) {
            continue;
        }
        // The polished point (equalities exact) when it verifies, else Clarabel's own.
        let raw = to_si(&sol.x);
        let (primal, dual) = (sol.obj_val / to_cost, sol.obj_val_dual / to_cost);
        // The quick attempt's point must meet the constraints a hundred times more
        // closely than the others' (its KKT solves are unrefined): else the next attempt.
        let feas = if attempt == 0 { QUICK_TOL } else { VERIFY_TOL };
        if let Some(xp) = polish(&sol.x, &eq_rows, &eq_b, n_eq) {
            let c = to_si(&xp);
            if verified(p, &c, primal, dual, feas) {
                return Ok(ConicOutcome::Solved(c));
            }
        }
        if attempt > 0 && verified(p, &raw, primal, dual, feas) {
            return Ok(ConicOutcome::Solved(raw));
        }
    }
    if infeasible {
        // No verified optimum, and a certificate of infeasibility to reduced accuracy.
        return Ok(ConicOutcome::Infeasible);
    }
    // The feasibility problem (zero objective): interior-point methods certify
    // infeasibility more readily without the (badly scaled) objective.
    let zero = CscMatrix::new_from_triplets(nv, nv, Vec::new(), Vec::new(), Vec::new());
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(400)
        .build()
        .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&zero, &q, &am, &b_all, &cones, settings)
        .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
    solver.solve();
    statuses.push(format!("feasibility {:?}", solver.solution.status));
    if matches!(
        solver.solution.status,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    ) {
        return Ok(ConicOutcome::Infeasible);
    }
    Err(PlanError::Solver(format!(
        "Clarabel found no verified optimum (statuses {})",
        statuses.join(", ")
    )))
}

/// Reduced formulation: the equality rows that involve one axis only (positions, fixed
/// derivatives, continuity) are eliminated exactly, `x_a = x0_a + N_a z_a` with `N_a` an
/// orthonormal basis of their null space and `x0_a` their minimum-norm solution (both from
/// a Householder QR of the axis' rows, transposed); the coupled rows (window planes),
/// boxes and cones stay rows in `z`. A much smaller program for Clarabel (at 4 segments 18
/// variables instead of 96). Returns the monomial point `x`, and the primal and dual
/// objectives of the scaled program (with the constant term), or `None` when the rows are
/// rank-deficient or Clarabel does not report `Solved`.
fn reduced(
    nv: usize,
    p_trip: &[(usize, usize, f64)],
    a_trip: &[(usize, usize, f64)],
    b: &[f64],
    n_eq: usize,
    n_nonneg: usize,
    n_soc: usize,
) -> Option<(Vec<f64>, f64, f64)> {
    use nalgebra::{DMatrix, DVector};
    let m_all = b.len();
    let nl = nv / 3; // per-axis variables
    let axis_of = |v: usize| (v / 8) % 3;
    let local = |v: usize| (v / 24) * 8 + v % 8;
    // Axis of each row (None: several axes).
    let mut row_axis: Vec<Option<Option<usize>>> = vec![None; m_all];
    for &(i, j, _) in a_trip {
        let a = axis_of(j);
        row_axis[i] = match row_axis[i] {
            None => Some(Some(a)),
            Some(Some(c)) if c == a => Some(Some(a)),
            _ => Some(None),
        };
    }
    let eliminated = |i: usize| i < n_eq && matches!(row_axis[i], Some(Some(_)));
    let mut x0 = vec![0.0; nv];
    let mut basis: Vec<DMatrix<f64>> = Vec::with_capacity(3);
    let mut factors: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> = Vec::new();
    for axis in 0..3 {
        let rows: Vec<usize> = (0..n_eq)
            .filter(|&i| row_axis[i] == Some(Some(axis)))
            .collect();
        let m = rows.len();
        if m >= nl {
            return None;
        }
        let mut pos = vec![usize::MAX; m_all];
        for (k, &i) in rows.iter().enumerate() {
            pos[i] = k;
        }
        // E^T padded to a square matrix: its QR has the full orthogonal factor.
        let mut et = DMatrix::<f64>::zeros(nl, nl);
        for &(i, j, v) in a_trip {
            if pos[i] != usize::MAX && axis_of(j) == axis {
                et[(local(j), pos[i])] += v;
            }
        }
        // The axes usually share their rows (fixed derivatives are fixed on all three):
        // one factorisation then serves them all.
        let (r, q) = match factors.iter().find(|f| f.0 == et) {
            Some(f) => (f.1.clone(), f.2.clone()),
            None => {
                let qr = et.clone().qr();
                let (r, q) = (qr.r(), qr.q());
                factors.push((et, r.clone(), q.clone()));
                (r, q)
            }
        };
        let rmax = (0..m).fold(0.0f64, |a, k| a.max(r[(k, k)].abs()));
        if m > 0 && (0..m).any(|k| !(r[(k, k)].abs() > 1e-10 * rmax)) {
            return None;
        }
        // E = R1^T Q1^T: x0 = Q1 y with R1^T y = b.
        let mut y = vec![0.0; m];
        for k in 0..m {
            let mut s = b[rows[k]];
            for l in 0..k {
                s -= r[(l, k)] * y[l];
            }
            y[k] = s / r[(k, k)];
        }
        for jl in 0..nl {
            let v = (0..m).map(|k| q[(jl, k)] * y[k]).sum::<f64>();
            let (seg, i) = (jl / 8, jl % 8);
            x0[var(seg, axis, i)] = v;
        }
        basis.push(q.columns(m, nl - m).into_owned());
    }
    let dims: Vec<usize> = basis.iter().map(|nb| nb.ncols()).collect();
    let off = [0, dims[0], dims[0] + dims[1]];
    let nz = dims.iter().sum::<usize>();
    // Per-axis cost blocks (P is block diagonal over the axes), symmetric.
    let mut pa = vec![DMatrix::<f64>::zeros(nl, nl); 3];
    for &(i, j, v) in p_trip {
        let a = axis_of(i);
        if axis_of(j) != a {
            return None;
        }
        pa[a][(local(i), local(j))] += v;
        if i != j {
            pa[a][(local(j), local(i))] += v;
        }
    }
    let mut pz = DMatrix::<f64>::zeros(nz, nz);
    let mut qz = vec![0.0; nz];
    let mut c0 = 0.0;
    let mut reds: Vec<DMatrix<f64>> = Vec::with_capacity(3);
    for a in 0..3 {
        let x0a = DVector::from_iterator(nl, (0..nl).map(|jl| x0[var(jl / 8, a, jl % 8)]));
        let px0 = &pa[a] * &x0a;
        c0 += 0.5 * x0a.dot(&px0);
        let same = (0..a).find(|&c| pa[c] == pa[a] && basis[c] == basis[a]);
        let red = match same {
            Some(c) => reds[c].clone(),
            None => basis[a].transpose() * &pa[a] * &basis[a],
        };
        let lin = basis[a].transpose() * px0;
        reds.push(red.clone());
        for r in 0..dims[a] {
            qz[off[a] + r] = lin[r];
            for c in r..dims[a] {
                pz[(off[a] + r, off[a] + c)] = 0.5 * (red[(r, c)] + red[(c, r)]);
            }
        }
    }
    // Kept rows: A x = A x0 + (A N) z.
    let kept: Vec<usize> = (0..m_all).filter(|&i| !eliminated(i)).collect();
    let n_zero = kept.iter().filter(|&&i| i < n_eq).count();
    let mut newpos = vec![usize::MAX; m_all];
    for (k, &i) in kept.iter().enumerate() {
        newpos[i] = k;
    }
    let mut az = DMatrix::<f64>::zeros(kept.len(), nz);
    let mut bz: Vec<f64> = kept.iter().map(|&i| b[i]).collect();
    for &(i, j, v) in a_trip {
        let k = newpos[i];
        if k == usize::MAX {
            continue;
        }
        let a = axis_of(j);
        bz[k] -= v * x0[j];
        let nb = &basis[a];
        for c in 0..dims[a] {
            az[(k, off[a] + c)] += v * nb[(local(j), c)];
        }
    }
    let dense = |m: &DMatrix<f64>, upper: bool| {
        let (mut r, mut c, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..m.nrows() {
            for j in if upper { i } else { 0 }..m.ncols() {
                if m[(i, j)] != 0.0 {
                    r.push(i);
                    c.push(j);
                    v.push(m[(i, j)]);
                }
            }
        }
        CscMatrix::new_from_triplets(m.nrows(), m.ncols(), r, c, v)
    };
    let pm = dense(&pz, true);
    let am = dense(&az, false);
    let mut cones = Vec::new();
    if n_zero > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_zero));
    }
    if n_nonneg > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));
    }
    for _ in 0..n_soc {
        cones.push(SupportedConeT::SecondOrderConeT(4));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-9)
        .tol_gap_rel(1e-9)
        .tol_feas(1e-9)
        .max_iter(200)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&pm, &qz, &am, &bz, &cones, settings).ok()?;
    solver.solve();
    let sol = &solver.solution;
    if sol.status != SolverStatus::Solved || !sol.x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let mut x = x0;
    for a in 0..3 {
        for jl in 0..nl {
            let v = (0..dims[a])
                .map(|c| basis[a][(jl, c)] * sol.x[off[a] + c])
                .sum::<f64>();
            x[var(jl / 8, a, jl % 8)] += v;
        }
    }
    Some((x, sol.obj_val + c0, sol.obj_val_dual + c0))
}

/// Clarabel attempts with different settings before giving up.
const ATTEMPTS: usize = 5;

/// Feasibility tolerance of a verified answer (relative, see [`satisfies`]).
const VERIFY_TOL: f64 = 1e-6;

/// Feasibility tolerance of an answer of the quick first attempt.
const QUICK_TOL: f64 = 1e-8;

/// Projects an approximate solution `x` (Clarabel's variables) onto the equalities
/// `A x = b` (the zero-cone rows, unit-scaled): the least-squares correction
/// `x + A^T (A A^T)^-1 (b - A x)`, the smallest change that meets them to rounding. The
/// variables are scaled so that every segment's cost has the same form, so a small change
/// is a small change of cost; the inequalities are left to the verification. `None` when
/// `A A^T` cannot be factorised (dependent rows).
fn polish(x: &[f64], rows: &[(usize, usize, f64)], b: &[f64], m: usize) -> Option<Vec<f64>> {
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

/// Whether a polished point is an answer: every constraint holds to `feas` (at most
/// [`VERIFY_TOL`]) and its
/// cost agrees with Clarabel's primal and dual objectives (SI) and is not below the cost
/// hint when that is the optimum of a relaxation (the equalities alone).
fn verified(p: &ConicProgram, c: &[[[f64; 8]; 3]], primal: f64, dual: f64, feas: f64) -> bool {
    if !satisfies(p, c, feas) {
        return false;
    }
    let cost: f64 = c
        .iter()
        .zip(&p.durations)
        .map(|(cj, &t)| {
            crate::numerics::poly::Segment {
                start: 0.0,
                duration: t,
                posture: crate::Posture::Plus,
                coeffs: *cj,
            }
            .snap_cost()
        })
        .sum();
    let tol = VERIFY_TOL * cost.abs().max(p.cost_hint) + 1e-12;
    cost.is_finite()
        && (cost - primal).abs() <= tol
        && (cost - dual).abs() <= tol
        && cost >= p.cost_hint - tol
}

/// Whether SI coefficients meet every constraint of `p` within `tol` (relative to the scale
/// of the quantity: positions to 1 m plus the box, accelerations to g).
pub fn satisfies(p: &ConicProgram, coeffs: &[[[f64; 8]; 3]], tol: f64) -> bool {
    use crate::numerics::poly::eval_derivative as ev;
    let n = p.durations.len();
    if coeffs.len() != n {
        return false;
    }
    let at = |k: usize| {
        if k < n {
            (k, 0.0)
        } else {
            (n - 1, p.durations[n - 1])
        }
    };
    let close = |a: f64, b: f64| (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()));
    // Equalities also to the rounding of the monomial evaluation (`ROUNDING` times the sum
    // of the terms' sizes): a trajectory with large coefficients cannot meet a zero end
    // derivative better than that.
    let close_at = |c: &[f64; 8], d: usize, s: f64, b: f64| {
        let a = ev(c, d, s);
        close(a, b) || (a - b).abs() <= ROUNDING * rounding_scale(c, d, s)
    };
    for (k, kn) in p.knots.iter().enumerate() {
        let (j, s) = at(k);
        for (d, val) in kn.iter().enumerate() {
            if let Some(val) = val {
                for axis in 0..3 {
                    if !close_at(&coeffs[j][axis], d, s, val[axis]) {
                        return false;
                    }
                }
            }
        }
        if k > 0 && k < n {
            for d in 0..=4 {
                for axis in 0..3 {
                    let (l, r) = (
                        ev(&coeffs[k - 1][axis], d, p.durations[k - 1]),
                        ev(&coeffs[k][axis], d, 0.0),
                    );
                    let sc = rounding_scale(&coeffs[k - 1][axis], d, p.durations[k - 1])
                        + rounding_scale(&coeffs[k][axis], d, 0.0);
                    if !close(l, r) && (l - r).abs() > ROUNDING * sc {
                        return false;
                    }
                }
            }
        }
    }
    for &(k, u) in &p.velocity_planes {
        let (j, s) = at(k);
        let v: Vec<f64> = (0..3).map(|a| ev(&coeffs[j][a], 1, s)).collect();
        let dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let mag = v.iter().map(|x| x.abs()).sum::<f64>();
        if dot.abs() > tol * (1.0 + mag) {
            return false;
        }
    }
    for bx in &p.boxes {
        for axis in 0..3 {
            let x = ev(&coeffs[bx.segment][axis], 0, bx.tau);
            let sc = 1.0 + bx.min[axis].abs().max(bx.max[axis].abs());
            if x > bx.max[axis] + tol * sc || x < bx.min[axis] - tol * sc {
                return false;
            }
        }
    }
    for c in &p.cones {
        if !cone_holds(c, coeffs, p.gravity, tol) {
            return false;
        }
    }
    true
}

/// Relative rounding allowance of [`satisfies`] on top of its tolerance.
const ROUNDING: f64 = 1e-11;

/// Sum of the sizes of the terms of the `d`-th derivative of `sum c_i t^i` at `t`.
fn rounding_scale(c: &[f64; 8], d: usize, t: f64) -> f64 {
    (d..8)
        .map(|i| (c[i] * falling(i, d) * t.powi((i - d) as i32)).abs())
        .sum()
}

/// Whether one attitude cone holds within `tol * (g + |w|)`.
pub fn cone_holds(c: &ConeSample, coeffs: &[[[f64; 8]; 3]], gravity: f64, tol: f64) -> bool {
    let w: Vec<f64> = (0..3)
        .map(|a| {
            crate::numerics::poly::eval_derivative(&coeffs[c.segment][a], 2, c.tau)
                + if a == 2 { gravity } else { 0.0 }
        })
        .collect();
    cone_value(c, [w[0], w[1], w[2]]) >= -tol * (gravity + norm(&w))
}

/// `eta (u . w) - cos |w|`, nonnegative when the cone holds at thrust direction `w`.
pub fn cone_value(c: &ConeSample, w: [f64; 3]) -> f64 {
    let dot = c.axis[0] * w[0] + c.axis[1] * w[1] + c.axis[2] * w[2];
    c.eta * dot - c.cos_half_angle * norm(&w)
}

fn norm(w: &[f64]) -> f64 {
    w.iter().map(|x| x * x).sum::<f64>().sqrt()
}
