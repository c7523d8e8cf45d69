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
use crate::numerics::deadline;
use crate::numerics::poly::falling;
use crate::numerics::vec3;
use crate::translation::polish::polish;

mod barrier;
mod whitened;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// A corridor sample: `min <= position(segment, tau) <= max` (SI).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct BoxSample {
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
pub(crate) struct ConeSample {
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
pub(crate) struct ConicProgram {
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
pub(crate) enum ConicOutcome {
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
#[cfg(test)]
pub(crate) fn solve(p: &ConicProgram) -> Result<ConicOutcome, PlanError> {
    solve_as(p, Formulation::Monomial)
}

/// Which formulation(s) [`solve_as`] tries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formulation {
    /// Monomial coefficients of every segment, all equalities as rows ([`solve`]).
    Monomial,
    /// Only the null space of the single-axis equalities.
    Reduced,
    /// The reduced formulation, then the monomial one when it does not verify.
    Auto,
}

/// Largest number of monomial variables (24 per segment) for the reduced formulation: its
/// dense null-space bases cost the cube of the per-axis variable count, and at 8 segments
/// the bench programs were faster in the monomial formulation (measured, see
/// `benches/translation.rs`).
const REDUCED_MAX_VARS: usize = 24 * 4;

/// Solves the program in the given formulation(s); see [`solve`] and the attempt table in
/// `docs/solver.md`.
pub(crate) fn solve_as(
    p: &ConicProgram,
    formulation: Formulation,
) -> Result<ConicOutcome, PlanError> {
    let n = p.durations.len();
    if n == 0 || p.knots.len() != n + 1 || p.durations.iter().any(|&t| !(t > 0.0 && t.is_finite()))
    {
        return Err(PlanError::Solver("malformed conic program".into()));
    }
    let Some(s) = Scaled::new(p, false)? else {
        return Err(PlanError::Solver("no plain scaling".into())); // (new(_, false) is Some)
    };
    let mut log = AttemptLog::default();
    if formulation != Formulation::Monomial {
        if (formulation == Formulation::Reduced || s.nv <= REDUCED_MAX_VARS)
            && let Some(c) = s.try_reduced(p)
        {
            return Ok(ConicOutcome::Solved(c));
        }
        if formulation == Formulation::Reduced {
            return Err(PlanError::Solver(
                "reduced formulation found no verified optimum".into(),
            ));
        }
        log.statuses.push("reduced unverified".to_string());
    }
    // The attempts of the table, with the objective scaled by the cost hint.
    if let Some(o) = s.attempts(p, p.cost_hint, &ATTEMPTS, &mut log)? {
        return Ok(o);
    }
    // Rescue: the same attempts with the objective scaled by the cost the attempts reached
    // (steep programs cost up to 1e8 times their relaxation: scaled by the relaxation, the
    // objective dwarfs the constraints and Clarabel stalls near the cones).
    if let Some(j) = log.observed_cost(p.cost_hint)
        && let Some(o) = s.attempts(p, j, &RESCUE_ATTEMPTS, &mut log)?
    {
        return Ok(o);
    }
    // Rescue: cone rows scaled by their distance to a free-fall instant (where `w = 0`, the
    // apex of every cone), so that their slacks are of order 1 instead of that distance.
    if let Some(apex) = Scaled::new(p, true)? {
        let j = log.observed_cost(p.cost_hint).unwrap_or(p.cost_hint);
        if let Some(o) = apex.attempts(p, j, &RESCUE_ATTEMPTS, &mut log)? {
            return Ok(o);
        }
    }
    if log.infeasible {
        // No verified optimum, and a verified certificate of infeasibility.
        return Ok(ConicOutcome::Infeasible);
    }
    // Rescue W: the whitened null-space form, with certificates that bound the cost.
    let white = whitened::Whitened::new(&s);
    if let Some(w) = &white
        && let Some(o) = w.rescue(&s, p, &mut log)?
    {
        return Ok(o);
    }
    // The feasibility problem (zero objective): interior-point methods certify
    // infeasibility more readily without the (badly scaled) objective.
    if s.feasibility(&mut log)? || (log.suspect && s.farkas(&mut log)?) {
        return Ok(ConicOutcome::Infeasible);
    }
    // Their certificates as cost bounds.
    if let Some(w) = &white
        && (log.certificates.iter()).any(|z| w.rules_out(p, w.cost_bound_full(&s, z)))
    {
        return Ok(ConicOutcome::Infeasible);
    }
    // Rescue P: the primal barrier method on the whitened form.
    if let Some(w) = &white
        && let Some(o) = barrier::rescue(w, &s, p, &mut log)?
    {
        return Ok(o);
    }
    Err(PlanError::Solver(format!(
        "Clarabel found no verified optimum (statuses {})",
        log.statuses.join(", ")
    )))
}

/// What the attempts of one [`solve_as`] saw.
#[derive(Default)]
struct AttemptLog {
    /// Status of every attempt, for the error message.
    statuses: Vec<String>,
    /// Some attempt returned a certificate of infeasibility that [`Scaled::certifies`]
    /// verified.
    infeasible: bool,
    /// Some attempt or the feasibility problem claimed infeasibility without a certificate
    /// that verified: worth the Farkas program ([`Scaled::farkas`]).
    suspect: bool,
    /// Primal objectives (SI) of the attempts that ended with a finite point.
    costs: Vec<f64>,
    /// The dual points of the attempts that claimed infeasibility (all rows).
    certificates: Vec<Vec<f64>>,
}

impl AttemptLog {
    /// The median primal objective reached, when it is far (a factor 10) from `hint`.
    fn observed_cost(&self, hint: f64) -> Option<f64> {
        let j = self.median_cost()?;
        (!(j <= 10.0 * hint && j * 10.0 >= hint)).then_some(j)
    }

    /// The median primal objective reached (SI).
    fn median_cost(&self) -> Option<f64> {
        let mut c: Vec<f64> = self
            .costs
            .iter()
            .copied()
            .filter(|c| c.is_finite() && *c > 0.0)
            .collect();
        if c.is_empty() {
            return None;
        }
        c.sort_by(f64::total_cmp);
        Some(c[c.len() / 2])
    }
}

/// One attempt of the table in `docs/solver.md`.
#[derive(Clone, Copy, Debug)]
struct Attempt {
    /// Iterative refinement and equilibration of Clarabel's KKT solves.
    refine: bool,
    equilibrate: bool,
    /// Clarabel's feasibility and gap tolerances.
    tol: f64,
    max_iter: u32,
    /// Static regularisation of the KKT matrix (Clarabel's default: 1e-8).
    regularization: f64,
    /// Feasibility tolerance of the verification ([`QUICK_TOL`] for unrefined attempts,
    /// whose points must be polished to count).
    verify: f64,
}

/// The attempts with the objective scaled by the cost hint: a quick one (no iterative
/// refinement, no equilibration: it usually verifies at half the cost of the next one), the
/// default settings, tighter tolerances (Clarabel's tolerances are relative to the norms of
/// the scaled problem: tighter ones bring its point closer in every constraint), settings
/// that got past stalls on knife-edge windows (no equilibration, more iterations), and a
/// larger static regularisation.
const ATTEMPTS: [Attempt; 5] = [
    Attempt {
        refine: false,
        equilibrate: false,
        tol: 1e-9,
        max_iter: 200,
        regularization: 1e-8,
        verify: QUICK_TOL,
    },
    Attempt {
        refine: true,
        equilibrate: true,
        tol: 1e-9,
        max_iter: 200,
        regularization: 1e-8,
        verify: VERIFY_TOL,
    },
    Attempt {
        refine: true,
        equilibrate: true,
        tol: 1e-13,
        max_iter: 400,
        regularization: 1e-8,
        verify: VERIFY_TOL,
    },
    Attempt {
        refine: true,
        equilibrate: false,
        tol: 1e-9,
        max_iter: 400,
        regularization: 1e-8,
        verify: VERIFY_TOL,
    },
    Attempt {
        refine: true,
        equilibrate: true,
        tol: 1e-8,
        max_iter: 400,
        regularization: 1e-7,
        verify: VERIFY_TOL,
    },
];

/// Rescue attempts, run with the objective scaled by the cost the first attempts reached.
const RESCUE_ATTEMPTS: [Attempt; 3] = [ATTEMPTS[1], ATTEMPTS[2], ATTEMPTS[3]];

impl Attempt {
    fn settings(&self) -> Result<DefaultSettings<f64>, PlanError> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .iterative_refinement_enable(self.refine)
            .equilibrate_enable(self.equilibrate)
            .tol_gap_abs(self.tol)
            .tol_gap_rel(self.tol)
            .tol_feas(self.tol)
            .max_iter(self.max_iter)
            .static_regularization_constant(self.regularization)
            .time_limit(deadline::remaining_secs())
            .build()
            .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))
    }
}

/// The objective scale of the Clarabel program for an expected cost `cost` (SI) in time
/// unit `unit`: `P = 2 H / sqrt(J0)`, `J0 = cost u^7` (at least 1). The primal cost and the
/// equality multipliers then have comparable magnitudes (about sqrt(J0)); this does not
/// move the optimum. Unscaled (costs up to 1e7) or fully scaled (cost 1) objectives both
/// stall Clarabel on some test programs.
fn objective_scale(cost: f64, unit: f64) -> f64 {
    1.0 / (cost * unit.powi(7)).max(1.0).sqrt()
}

/// The program in Clarabel's variables (see the module notes): time unit `u` = mean
/// duration; on segment j the variables are the monomial coefficients of
/// `p_j(s) = x(T_j s)`, `s in [0, 1]`, divided by `sigma_j = T'_j^3.5` (`T'_j = T_j / u`).
struct Scaled {
    n: usize,
    nv: usize,
    unit: f64,
    /// Normalised durations `T'_j`.
    tau: Vec<f64>,
    sigma: Vec<f64>,
    /// Upper triangle of `2 H` before the objective scale.
    p_trip: Vec<(usize, usize, f64)>,
    /// Rows: `n_eq` zero-cone rows, `n_nonneg` nonnegative rows, then `n_soc` cones of 4.
    a_trip: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
    n_eq: usize,
    n_nonneg: usize,
    n_soc: usize,
    durations: Vec<f64>,
}

impl Scaled {
    /// The program in Clarabel's variables; with `apex`, the cone rows scaled by their
    /// distance to the nearest free-fall instant (`None` when there is none).
    fn new(p: &ConicProgram, apex: bool) -> Result<Option<Scaled>, PlanError> {
        let n = p.durations.len();
        let unit = p.durations.iter().sum::<f64>() / n as f64;
        let tau: Vec<f64> = p.durations.iter().map(|&t| t / unit).collect();
        // sigma_j: every segment's snap cost gets the same form (T'^-7 sigma^2 = 1): without
        // it a short segment's cost is larger than a long one's by the duration ratio to the
        // 7th.
        let sigma: Vec<f64> = tau.iter().map(|&t| t.powf(3.5)).collect();
        let mut s = Scaled {
            n,
            nv: 24 * n,
            unit,
            tau,
            sigma,
            p_trip: Vec::new(),
            a_trip: Vec::new(),
            b: Vec::new(),
            n_eq: 0,
            n_nonneg: 0,
            n_soc: 0,
            durations: p.durations.clone(),
        };
        s.p_trip = s.objective();
        let mut rows = Builder::new();
        s.equality_rows(p, &mut rows)?;
        s.n_eq = rows.rows;
        let apex_distance = if apex {
            let Some(d) = apex_distances(p, unit) else {
                return Ok(None);
            };
            d
        } else {
            vec![1.0; p.cones.len()]
        };
        s.inequality_rows(p, &apex_distance, &mut rows);
        s.n_soc = p.cones.iter().filter(|c| c.cos_half_angle > 0.0).count();
        s.n_nonneg = rows.rows - s.n_eq - 4 * s.n_soc;
        s.a_trip = (0..rows.ri.len())
            .map(|e| (rows.ri[e], rows.ci[e], rows.v[e]))
            .collect();
        s.b = rows.b;
        Ok(Some(s))
    }

    /// `2 H`, upper triangle, `H_j = T'_j^-7 sigma_j^2 Q01` (the exact snap integral).
    fn objective(&self) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for j in 0..self.n {
            let w = self.tau[j].powi(-7) * self.sigma[j] * self.sigma[j];
            for axis in 0..3 {
                for i in 4..8 {
                    for k in i..8 {
                        let h = falling(i, 4) * falling(k, 4) / (i + k - 7) as f64;
                        out.push((var(j, axis, i), var(j, axis, k), 2.0 * h * w));
                    }
                }
            }
        }
        out
    }

    /// Row of `T'_j^d x_u^(d) = p^(d)(s)` for `axis`, scaled by `f`.
    fn row(&self, j: usize, axis: usize, d: usize, s: f64, f: f64) -> Vec<(usize, f64)> {
        let r = deriv_row(d, s);
        (0..8)
            .map(|i| (var(j, axis, i), f * self.sigma[j] * r[i]))
            .collect()
    }

    /// (segment, s) of waypoint k: the start of segment k, the end of the last.
    fn at(&self, k: usize) -> (usize, f64) {
        if k < self.n {
            (k, 0.0)
        } else {
            (self.n - 1, 1.0)
        }
    }

    /// Waypoint positions, fixed derivatives, continuity of orders 1..4 and window planes.
    fn equality_rows(&self, p: &ConicProgram, eq: &mut Builder) -> Result<(), PlanError> {
        let (n, u) = (self.n, self.unit);
        let up = [1.0, u, u * u, u * u * u];
        for (k, kn) in p.knots.iter().enumerate() {
            let (j, s) = self.at(k);
            let Some(pos) = kn[0] else {
                return Err(PlanError::Solver("waypoint position missing".into()));
            };
            for (d, val) in kn.iter().enumerate() {
                if let Some(val) = val {
                    let td = self.tau[j].powi(d as i32);
                    for axis in 0..3 {
                        eq.row(&self.row(j, axis, d, s, 1.0), val[axis] * up[d] * td);
                    }
                }
            }
            // The end position of segment k-1 (interior waypoints).
            if k > 0 && k < n {
                for axis in 0..3 {
                    eq.row(&self.row(k - 1, axis, 0, 1.0, 1.0), pos[axis]);
                }
            }
        }
        // Continuity of orders 1..4 at interior waypoints (in the time unit u, times m^d
        // with m the shorter of the two normalised durations).
        for k in 1..n {
            let m = self.tau[k - 1].min(self.tau[k]);
            for d in 1..=4 {
                let fe = (m / self.tau[k - 1]).powi(d as i32);
                let fs = (m / self.tau[k]).powi(d as i32);
                for axis in 0..3 {
                    let mut e = self.row(k - 1, axis, d, 1.0, fe);
                    e.extend(self.row(k, axis, d, 0.0, -fs));
                    eq.row(&e, 0.0);
                }
            }
        }
        // Window velocity planes (eq. 26).
        for &(k, v) in &p.velocity_planes {
            let (j, s) = self.at(k);
            let mut e = Vec::new();
            for axis in 0..3 {
                e.extend(self.row(j, axis, 1, s, v[axis]));
            }
            eq.row(&e, 0.0);
        }
        Ok(())
    }

    /// Corridor samples, half-space cones (nonnegative rows), then second-order cones.
    fn inequality_rows(&self, p: &ConicProgram, apex: &[f64], all: &mut Builder) {
        // Corridor samples: p <= max and -p <= -min.
        for bx in &p.boxes {
            let s = bx.tau / p.durations[bx.segment];
            for axis in 0..3 {
                all.row(&self.row(bx.segment, axis, 0, s, 1.0), bx.max[axis]);
                all.row(&self.row(bx.segment, axis, 0, s, -1.0), -bx.min[axis]);
            }
        }
        // Cones on T'^2 w_u = p'' + T'^2 g_u e3 (a positive multiple of w: same cone).
        // Half-spaces (cos = 0): eta u . w >= 0  <=>  -eta u . p'' + s = eta u_z T'^2 g_u.
        let g = p.gravity * self.unit * self.unit;
        let gz = |c: &ConeSample| g * self.tau[c.segment] * self.tau[c.segment];
        let lead = |c: &ConeSample| {
            let s = c.tau / p.durations[c.segment];
            let mut e = Vec::new();
            for axis in 0..3 {
                e.extend(self.row(c.segment, axis, 2, s, -c.eta * c.axis[axis]));
            }
            e
        };
        let cones = || p.cones.iter().zip(apex);
        for (c, &d) in cones().filter(|c| c.0.cos_half_angle <= 0.0) {
            let e = lead(c);
            all.row_scaled(&e, c.eta * c.axis[2] * gz(c), row_max(&e) * d);
        }
        // SOC: s0 = eta u . w, s_{1..3} = cos w, s = b - A x; the four rows share one scale
        // (the cone is invariant under a positive scaling, not under scaling single rows).
        for (c, &d) in cones().filter(|c| c.0.cos_half_angle > 0.0) {
            let s = c.tau / p.durations[c.segment];
            let e = lead(c);
            let rest: Vec<Vec<(usize, f64)>> = (0..3)
                .map(|axis| self.row(c.segment, axis, 2, s, -c.cos_half_angle))
                .collect();
            let f = d * rest.iter().map(|r| row_max(r)).fold(row_max(&e), f64::max);
            all.row_scaled(&e, c.eta * c.axis[2] * gz(c), f);
            for (axis, r) in rest.iter().enumerate() {
                let b = if axis == 2 {
                    c.cos_half_angle * gz(c)
                } else {
                    0.0
                };
                all.row_scaled(r, b, f);
            }
        }
    }

    fn cones(&self) -> Vec<SupportedConeT<f64>> {
        let mut cones = vec![SupportedConeT::ZeroConeT(self.n_eq)];
        if self.n_nonneg > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(self.n_nonneg));
        }
        cones.extend((0..self.n_soc).map(|_| SupportedConeT::SecondOrderConeT(4)));
        cones
    }

    fn a_matrix(&self) -> CscMatrix<f64> {
        let (r, c, v) = unzip3(&self.a_trip);
        CscMatrix::new_from_triplets(self.b.len(), self.nv, r, c, v)
    }

    /// `P` with the objective scaled by `scale`.
    fn p_matrix(&self, scale: f64) -> CscMatrix<f64> {
        let (r, c, mut v) = unzip3(&self.p_trip);
        v.iter_mut().for_each(|x| *x *= scale);
        CscMatrix::new_from_triplets(self.nv, self.nv, r, c, v)
    }

    /// The equality rows (for the polish).
    fn eq_rows(&self) -> Vec<(usize, usize, f64)> {
        self.a_trip
            .iter()
            .copied()
            .filter(|e| e.0 < self.n_eq)
            .collect()
    }

    /// SI monomial coefficients of Clarabel's point `x`.
    fn to_si(&self, x: &[f64]) -> Vec<[[f64; 8]; 3]> {
        (0..self.n)
            .map(|j| {
                let mut c = [[0.0; 8]; 3];
                for (axis, ca) in c.iter_mut().enumerate() {
                    let mut ti = 1.0;
                    for (i, ci) in ca.iter_mut().enumerate() {
                        *ci = self.sigma[j] * x[var(j, axis, i)] / ti;
                        ti *= self.durations[j];
                    }
                }
                c
            })
            .collect()
    }

    /// The reduced formulation, polished and verified (to [`QUICK_TOL`]).
    fn try_reduced(&self, p: &ConicProgram) -> Option<Vec<[[f64; 8]; 3]>> {
        let scale = objective_scale(p.cost_hint, self.unit);
        let p_trip: Vec<(usize, usize, f64)> = (self.p_trip.iter())
            .map(|&(i, j, v)| (i, j, v * scale))
            .collect();
        let (x, pobj, dobj) = reduced(self, &p_trip)?;
        let to_cost = scale * self.unit.powi(7);
        let xp = polish(&x, &self.eq_rows(), &self.b[..self.n_eq], self.n_eq)?;
        let c = self.to_si(&xp);
        verified(p, &c, pobj / to_cost, dobj / to_cost, QUICK_TOL).then_some(c)
    }

    /// Runs `attempts` with the objective scaled for the expected cost `cost`: the first
    /// verified optimum or certified infeasibility (status `PrimalInfeasible`), or `None`
    /// (statuses, near-infeasible certificates and costs in `log`).
    fn attempts(
        &self,
        p: &ConicProgram,
        cost: f64,
        attempts: &[Attempt],
        log: &mut AttemptLog,
    ) -> Result<Option<ConicOutcome>, PlanError> {
        let scale = objective_scale(cost, self.unit);
        let (pm, am) = (self.p_matrix(scale), self.a_matrix());
        let (q, cones, eq_rows) = (vec![0.0; self.nv], self.cones(), self.eq_rows());
        // Objective of the scaled problem = scale * u^7 * J (J the SI snap cost).
        let to_cost = scale * self.unit.powi(7);
        for a in attempts {
            if deadline::passed() {
                return Err(deadline::interrupted());
            }
            let mut solver = DefaultSolver::new(&pm, &q, &am, &self.b, &cones, a.settings()?)
                .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
            solver.solve();
            let sol = &solver.solution;
            log.statuses.push(format!("{:?}", sol.status));
            match sol.status {
                SolverStatus::PrimalInfeasible if self.certifies(&sol.z) => {
                    return Ok(Some(ConicOutcome::Infeasible));
                }
                SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                    log.certificates.push(sol.z.clone());
                    log.infeasible |= self.certifies(&sol.z);
                    log.suspect = true;
                    continue;
                }
                _ => {}
            }
            if !sol.x.iter().all(|v| v.is_finite()) {
                continue;
            }
            let (primal, dual) = (sol.obj_val / to_cost, sol.obj_val_dual / to_cost);
            log.costs.push(primal);
            // The polished point (equalities exact) when it verifies, else Clarabel's own
            // (not for unrefined attempts: their points count only polished).
            if let Some(xp) = polish(&sol.x, &eq_rows, &self.b[..self.n_eq], self.n_eq) {
                let c = self.to_si(&xp);
                if verified(p, &c, primal, dual, a.verify) {
                    return Ok(Some(ConicOutcome::Solved(c)));
                }
            }
            let raw = self.to_si(&sol.x);
            if a.refine && verified(p, &raw, primal, dual, a.verify) {
                return Ok(Some(ConicOutcome::Solved(raw)));
            }
        }
        Ok(None)
    }

    /// The feasibility problem (zero objective); whether it certified infeasibility.
    fn feasibility(&self, log: &mut AttemptLog) -> Result<bool, PlanError> {
        if deadline::passed() {
            return Err(deadline::interrupted());
        }
        let zero =
            CscMatrix::new_from_triplets(self.nv, self.nv, Vec::new(), Vec::new(), Vec::new());
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(400)
            .tol_infeas_abs(1e-13)
            .tol_infeas_rel(1e-13)
            .time_limit(deadline::remaining_secs())
            .build()
            .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))?;
        let (q, cones) = (vec![0.0; self.nv], self.cones());
        let mut solver = DefaultSolver::new(&zero, &q, &self.a_matrix(), &self.b, &cones, settings)
            .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
        solver.solve();
        let sol = &solver.solution;
        log.statuses.push(format!("feasibility {:?}", sol.status));
        let claimed = matches!(
            sol.status,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
        );
        log.suspect |= claimed;
        if claimed {
            log.certificates.push(sol.z.clone());
        }
        Ok(claimed && self.certifies(&sol.z))
    }

    /// The Farkas program: the best certificate `z` directly, `min t` subject to
    /// `b.z = -1`, `-t <= (A^T z)_j <= t` and `z` in the dual cone (free on the zero-cone
    /// rows). Its optimum `t*` is at least `1 / |x|_1` for every feasible point `x`, and 0
    /// exactly when the program is infeasible; its `z` is then checked by
    /// [`Scaled::certifies`] like any other.
    fn farkas(&self, log: &mut AttemptLog) -> Result<bool, PlanError> {
        if deadline::passed() {
            return Err(deadline::interrupted());
        }
        let (m, nv) = (self.b.len(), self.nv);
        let t = m; // the variable t after z
        let mut rows = Builder::new();
        let bz: Vec<(usize, f64)> = self.b.iter().copied().enumerate().collect();
        rows.row_scaled(&bz, -1.0, 1.0);
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
        for &(i, j, v) in &self.a_trip {
            cols[j].push((i, v));
        }
        for col in &cols {
            for sign in [1.0, -1.0] {
                let mut e: Vec<(usize, f64)> = col.iter().map(|&(i, v)| (i, sign * v)).collect();
                e.push((t, -1.0));
                rows.row_scaled(&e, 0.0, 1.0);
            }
        }
        for i in self.n_eq..m {
            rows.row_scaled(&[(i, -1.0)], 0.0, 1.0);
        }
        let a = CscMatrix::new_from_triplets(rows.rows, m + 1, rows.ri, rows.ci, rows.v);
        let zero = CscMatrix::new_from_triplets(m + 1, m + 1, Vec::new(), Vec::new(), Vec::new());
        let mut q = vec![0.0; m + 1];
        q[t] = 1.0;
        let mut cones = vec![
            SupportedConeT::ZeroConeT(1),
            SupportedConeT::NonnegativeConeT(2 * nv + self.n_nonneg),
        ];
        cones.extend((0..self.n_soc).map(|_| SupportedConeT::SecondOrderConeT(4)));
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(400)
            .tol_gap_abs(1e-14)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .time_limit(deadline::remaining_secs())
            .build()
            .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))?;
        let mut solver = DefaultSolver::new(&zero, &q, &a, &rows.b, &cones, settings)
            .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
        solver.solve();
        let sol = &solver.solution;
        log.statuses.push(format!("farkas {:?}", sol.status));
        log.certificates.push(sol.x[..m].to_vec());
        Ok(sol.x.iter().all(|v| v.is_finite()) && self.certifies(&sol.x[..m]))
    }

    /// Whether `z` is a Farkas certificate of infeasibility of `A x + s = b, s in K`:
    /// projected onto the dual cone `K*` (the zero cone's dual is free, the others are
    /// self-dual), every feasible point would satisfy `0 <= z.s = b.z - (A^T z).x`, so
    /// `b.z < 0` excludes every point with `|x|_inf < R = -b.z / |A^T z|_1`. Accepted when
    /// `R` exceeds [`CERTIFICATE_RADIUS`] times `1 + |b|_inf`: in the scaled variables the
    /// whole program's trajectories of any plausible cost (the scaled variables of a
    /// trajectory of cost J are about sqrt(J u^7)). Computed here, from the program's own
    /// rows, whatever Clarabel's internal scaling.
    fn certifies(&self, z: &[f64]) -> bool {
        if z.len() != self.b.len() || !z.iter().all(|v| v.is_finite()) {
            return false;
        }
        let mut z = z.to_vec();
        for v in &mut z[self.n_eq..self.n_eq + self.n_nonneg] {
            *v = v.max(0.0);
        }
        for c in z[self.n_eq + self.n_nonneg..].chunks_mut(4) {
            project_soc(c);
        }
        let bz: f64 = self.b.iter().zip(&z).map(|(b, z)| b * z).sum();
        let mut r = vec![0.0; self.nv];
        for &(i, j, v) in &self.a_trip {
            r[j] += v * z[i];
        }
        let r1: f64 = r.iter().map(|x| x.abs()).sum();
        let bmax = self.b.iter().fold(0.0f64, |m, b| m.max(b.abs()));
        bz < 0.0 && -bz > CERTIFICATE_RADIUS * (1.0 + bmax) * r1
    }
}

/// Per cone sample, its distance to the nearest free-fall knot (acceleration fixed to
/// `-g e3`) in the time unit `unit`, between 1e-3 and 1; `None` without free-fall knots.
fn apex_distances(p: &ConicProgram, unit: f64) -> Option<Vec<f64>> {
    let ff = [0.0, 0.0, -p.gravity];
    let mut t = 0.0;
    let mut times = Vec::new();
    let mut starts = Vec::with_capacity(p.durations.len());
    for (k, kn) in p.knots.iter().enumerate() {
        if kn[2] == Some(ff) {
            times.push(t);
        }
        starts.push(t);
        t += p.durations.get(k).copied().unwrap_or(0.0);
    }
    if times.is_empty() {
        return None;
    }
    let d = p.cones.iter().map(|c| {
        let tc = starts[c.segment] + c.tau;
        let near = times
            .iter()
            .fold(f64::INFINITY, |m, &tk| m.min((tc - tk).abs()));
        (near / unit).clamp(1e-3, 1.0)
    });
    Some(d.collect())
}

/// See [`Scaled::certifies`].
const CERTIFICATE_RADIUS: f64 = 1e6;

/// Euclidean projection onto the second-order cone `{(t, v): |v| <= t}`.
fn project_soc(c: &mut [f64]) {
    let t = c[0];
    let nv = c[1..].iter().map(|x| x * x).sum::<f64>().sqrt();
    if nv <= t {
        return;
    }
    if nv <= -t {
        c.iter_mut().for_each(|x| *x = 0.0);
        return;
    }
    let a = 0.5 * (t + nv);
    c[0] = a;
    for x in &mut c[1..] {
        *x *= a / nv;
    }
}

fn unzip3(t: &[(usize, usize, f64)]) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let mut out = (
        Vec::with_capacity(t.len()),
        Vec::with_capacity(t.len()),
        Vec::with_capacity(t.len()),
    );
    for &(i, j, v) in t {
        out.0.push(i);
        out.1.push(j);
        out.2.push(v);
    }
    out
}

/// Reduced formulation: the equality rows that involve one axis only (positions, fixed
/// derivatives, continuity) are eliminated exactly, `x_a = x0_a + N_a z_a` with `N_a` an
/// orthonormal basis of their null space and `x0_a` their minimum-norm solution (both from
/// a Householder QR of the axis' rows, transposed); the coupled rows (window planes),
/// boxes and cones stay rows in `z`. A much smaller program for Clarabel (at 4 segments 18
/// variables instead of 96). Returns the monomial point `x`, and the primal and dual
/// objectives of the scaled program (with the constant term), or `None` when the rows are
/// rank-deficient or Clarabel does not report `Solved`. `p_trip`: the scaled objective.
fn reduced(s: &Scaled, p_trip: &[(usize, usize, f64)]) -> Option<(Vec<f64>, f64, f64)> {
    let row_axis = row_axes(s);
    let ns = NullSpaces::new(s, &row_axis)?;
    let (pz, qz, c0) = ns.cost(p_trip)?;
    // Kept rows: A x = A x0 + (A N) z.
    let eliminated = |i: usize| i < s.n_eq && matches!(row_axis[i], Some(Some(_)));
    let kept: Vec<usize> = (0..s.b.len()).filter(|&i| !eliminated(i)).collect();
    let n_zero = kept.iter().filter(|&&i| i < s.n_eq).count();
    let (az, bz) = ns.rows(s, &kept);
    let mut cones = Vec::new();
    if n_zero > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_zero));
    }
    if s.n_nonneg > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(s.n_nonneg));
    }
    cones.extend((0..s.n_soc).map(|_| SupportedConeT::SecondOrderConeT(4)));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-9)
        .tol_gap_rel(1e-9)
        .tol_feas(1e-9)
        .max_iter(200)
        .time_limit(deadline::remaining_secs())
        .build()
        .ok()?;
    let (pm, am) = (dense_csc(&pz, true), dense_csc(&az, false));
    let mut solver = DefaultSolver::new(&pm, &qz, &am, &bz, &cones, settings).ok()?;
    solver.solve();
    let sol = &solver.solution;
    if sol.status != SolverStatus::Solved || !sol.x.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some((ns.point(&sol.x), sol.obj_val + c0, sol.obj_val_dual + c0))
}

/// Axis of each row of `s` (`Some(None)`: several axes; `None`: an empty row).
fn row_axes(s: &Scaled) -> Vec<Option<Option<usize>>> {
    let mut row_axis: Vec<Option<Option<usize>>> = vec![None; s.b.len()];
    for &(i, j, _) in &s.a_trip {
        let a = axis_of(j);
        row_axis[i] = match row_axis[i] {
            None => Some(Some(a)),
            Some(Some(c)) if c == a => Some(Some(a)),
            _ => Some(None),
        };
    }
    row_axis
}

/// Axis of a monomial variable.
fn axis_of(v: usize) -> usize {
    (v / 8) % 3
}

/// Index of a monomial variable among its axis' variables.
fn local(v: usize) -> usize {
    (v / 24) * 8 + v % 8
}

/// The per-axis null spaces of the single-axis equality rows.
struct NullSpaces {
    /// Per-axis variable count.
    nl: usize,
    /// Minimum-norm solution of the eliminated rows (monomial variables).
    x0: Vec<f64>,
    /// Orthonormal null-space basis per axis.
    basis: Vec<nalgebra::DMatrix<f64>>,
    /// Offset of each axis' block in `z`.
    off: [usize; 3],
    dims: [usize; 3],
}

impl NullSpaces {
    fn new(s: &Scaled, row_axis: &[Option<Option<usize>>]) -> Option<NullSpaces> {
        use nalgebra::DMatrix;
        let (nl, m_all) = (s.nv / 3, s.b.len());
        let mut x0 = vec![0.0; s.nv];
        let mut basis: Vec<DMatrix<f64>> = Vec::with_capacity(3);
        let mut factors: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> = Vec::new();
        for axis in 0..3 {
            let rows: Vec<usize> = (0..s.n_eq)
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
            for &(i, j, v) in &s.a_trip {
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
                let mut acc = s.b[rows[k]];
                for l in 0..k {
                    acc -= r[(l, k)] * y[l];
                }
                y[k] = acc / r[(k, k)];
            }
            for jl in 0..nl {
                let v = (0..m).map(|k| q[(jl, k)] * y[k]).sum::<f64>();
                x0[var(jl / 8, axis, jl % 8)] = v;
            }
            basis.push(q.columns(m, nl - m).into_owned());
        }
        let dims = [basis[0].ncols(), basis[1].ncols(), basis[2].ncols()];
        let off = [0, dims[0], dims[0] + dims[1]];
        Some(NullSpaces {
            nl,
            x0,
            basis,
            off,
            dims,
        })
    }

    /// The objective in `z`: `P_z` (upper triangle filled symmetric), `q_z` and the
    /// constant term; `None` when `P` couples the axes.
    fn cost(&self, p_trip: &[(usize, usize, f64)]) -> Option<(DMatrixF, Vec<f64>, f64)> {
        use nalgebra::{DMatrix, DVector};
        let nl = self.nl;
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
        let nz = self.dims.iter().sum::<usize>();
        let mut pz = DMatrix::<f64>::zeros(nz, nz);
        let mut qz = vec![0.0; nz];
        let mut c0 = 0.0;
        let mut reds: Vec<DMatrix<f64>> = Vec::with_capacity(3);
        for a in 0..3 {
            let x0 = &self.x0;
            let x0a = DVector::from_iterator(nl, (0..nl).map(|jl| x0[var(jl / 8, a, jl % 8)]));
            let px0 = &pa[a] * &x0a;
            c0 += 0.5 * x0a.dot(&px0);
            let b = &self.basis;
            let same = (0..a).find(|&c| pa[c] == pa[a] && b[c] == b[a]);
            let red = match same {
                Some(c) => reds[c].clone(),
                None => b[a].transpose() * &pa[a] * &b[a],
            };
            let lin = b[a].transpose() * px0;
            let o = self.off[a];
            for r in 0..self.dims[a] {
                qz[o + r] = lin[r];
                for c in r..self.dims[a] {
                    pz[(o + r, o + c)] = 0.5 * (red[(r, c)] + red[(c, r)]);
                }
            }
            reds.push(red);
        }
        Some((pz, qz, c0))
    }

    /// The `kept` rows of `s` in `z`: `A N` and `b - A x0`.
    fn rows(&self, s: &Scaled, kept: &[usize]) -> (DMatrixF, Vec<f64>) {
        let nz = self.dims.iter().sum::<usize>();
        let mut newpos = vec![usize::MAX; s.b.len()];
        for (k, &i) in kept.iter().enumerate() {
            newpos[i] = k;
        }
        let mut az = DMatrixF::zeros(kept.len(), nz);
        let mut bz: Vec<f64> = kept.iter().map(|&i| s.b[i]).collect();
        for &(i, j, v) in &s.a_trip {
            let k = newpos[i];
            if k == usize::MAX {
                continue;
            }
            let a = axis_of(j);
            bz[k] -= v * self.x0[j];
            let nb = &self.basis[a];
            for c in 0..self.dims[a] {
                az[(k, self.off[a] + c)] += v * nb[(local(j), c)];
            }
        }
        (az, bz)
    }

    /// The monomial point `x0 + N z`.
    fn point(&self, z: &[f64]) -> Vec<f64> {
        let mut x = self.x0.clone();
        for a in 0..3 {
            for jl in 0..self.nl {
                let v = (0..self.dims[a])
                    .map(|c| self.basis[a][(jl, c)] * z[self.off[a] + c])
                    .sum::<f64>();
                x[var(jl / 8, a, jl % 8)] += v;
            }
        }
        x
    }
}

type DMatrixF = nalgebra::DMatrix<f64>;

/// A dense matrix as Clarabel's CSC (`upper`: its upper triangle only).
fn dense_csc(m: &DMatrixF, upper: bool) -> CscMatrix<f64> {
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
}

/// The equality rows of `p` in Clarabel's variables (triplets, unit-scaled), their
/// right-hand sides and the variable count: for the tests of [`polish`].
#[cfg(test)]
pub(crate) fn equality_system(p: &ConicProgram) -> (Vec<(usize, usize, f64)>, Vec<f64>, usize) {
    let s = Scaled::new(p, false).unwrap().unwrap();
    (s.eq_rows(), s.b[..s.n_eq].to_vec(), s.nv)
}

/// Feasibility tolerance of a verified answer (relative, see [`satisfies`]).
const VERIFY_TOL: f64 = 1e-6;

/// Tolerance of a corridor sample in every verification, relative to `1 + |bound|` (m):
/// a position is checked to it whatever the attempt (`docs/solver.md`, "Acceptance").
pub(crate) const BOX_TOL: f64 = 1e-8;

/// Tolerance of a waypoint position in every verification, relative to `1 + |position|`
/// (m), whatever the attempt: the one rule of the solver and the tests
/// ([`position_holds`], `docs/solver.md`, "Acceptance").
pub(crate) const WAYPOINT_TOL: f64 = 1e-9;

/// Rounding allowance of a position evaluated from monomial coefficients, relative to the
/// sum of the sizes of its terms (a sum of 8 terms in double precision is exact to about
/// 1e-15 of that).
pub(crate) const POSITION_ROUNDING: f64 = 1e-12;

/// Whether a position `x` evaluated from monomials whose terms sum to `mag` in size meets
/// the waypoint coordinate `target` (m).
pub(crate) fn position_holds(x: f64, target: f64, mag: f64) -> bool {
    (x - target).abs() <= WAYPOINT_TOL * (1.0 + target.abs()) + POSITION_ROUNDING * mag
}

/// Tolerance of a window's velocity plane (`narrow_axis . v = 0`, eq. 26) in every
/// verification, relative to `1 + |v|_1` (m/s): an equality, checked as the fixed
/// derivatives are (`docs/solver.md`, "Acceptance rule for window velocity planes").
pub(crate) const WINDOW_TOL: f64 = 1e-8;

/// Whether `dot = u . v` of a window's unit axis `u` and the velocity `v` there, evaluated
/// from monomials whose terms (weighted by `|u_a|`) sum to `terms` in size, meets the
/// plane to `tol` (at most [`WINDOW_TOL`]) plus the rounding of that evaluation.
pub(crate) fn window_plane_holds(dot: f64, v: [f64; 3], terms: f64, tol: f64) -> bool {
    let speed = v.iter().map(|x| x.abs()).sum::<f64>();
    dot.abs() <= tol * (1.0 + speed) + POSITION_ROUNDING * terms
}

/// Feasibility tolerance of an answer of the quick first attempt.
const QUICK_TOL: f64 = 1e-8;

/// The objective J of coefficients `c` of program `p` (SI): the sum of the segments' snap
/// costs.
pub(crate) fn program_cost(p: &ConicProgram, c: &[[[f64; 8]; 3]]) -> f64 {
    c.iter()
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
        .sum()
}

/// Whether a polished point is an answer: every constraint holds to `feas` (at most
/// [`VERIFY_TOL`]) and its
/// cost agrees with Clarabel's primal and dual objectives (SI) and is not below the cost
/// hint when that is the optimum of a relaxation (the equalities alone).
fn verified(p: &ConicProgram, c: &[[[f64; 8]; 3]], primal: f64, dual: f64, feas: f64) -> bool {
    if !satisfies(p, c, feas) {
        return false;
    }
    let cost = program_cost(p, c);
    let tol = VERIFY_TOL * cost.abs().max(p.cost_hint) + 1e-12;
    cost.is_finite()
        && (cost - primal).abs() <= tol
        && (cost - dual).abs() <= tol
        && cost >= p.cost_hint - tol
}

/// Whether SI coefficients meet every constraint of `p` within `tol` (relative to the scale
/// of the quantity: positions to 1 m plus the box, accelerations to g).
pub(crate) fn satisfies(p: &ConicProgram, coeffs: &[[[f64; 8]; 3]], tol: f64) -> bool {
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
    // Positions (both ends of every segment) to the waypoint rule. The rounding allowances
    // only widen a test, so each is computed only when the test fails without it.
    let position = |c: &[f64; 8], s: f64, b: f64| {
        let x = ev(c, 0, s);
        position_holds(x, b, 0.0) || position_holds(x, b, rounding_scale(c, 0, s))
    };
    for (k, kn) in p.knots.iter().enumerate() {
        let (j, s) = at(k);
        for (d, val) in kn.iter().enumerate() {
            if let Some(val) = val {
                for axis in 0..3 {
                    let ok = if d == 0 {
                        position(&coeffs[j][axis], s, val[axis])
                    } else {
                        close_at(&coeffs[j][axis], d, s, val[axis])
                    };
                    if !ok {
                        return false;
                    }
                }
            }
        }
        if k > 0 && k < n {
            if let Some(pos) = kn[0]
                && (0..3).any(|a| !position(&coeffs[k - 1][a], p.durations[k - 1], pos[a]))
            {
                return false;
            }
            for d in 0..=4 {
                for axis in 0..3 {
                    let (l, r) = (
                        ev(&coeffs[k - 1][axis], d, p.durations[k - 1]),
                        ev(&coeffs[k][axis], d, 0.0),
                    );
                    if close(l, r) {
                        continue;
                    }
                    let sc = rounding_scale(&coeffs[k - 1][axis], d, p.durations[k - 1])
                        + rounding_scale(&coeffs[k][axis], d, 0.0);
                    if (l - r).abs() > ROUNDING * sc {
                        return false;
                    }
                }
            }
        }
    }
    for &(k, u) in &p.velocity_planes {
        let (j, s) = at(k);
        let v: [f64; 3] = std::array::from_fn(|a| ev(&coeffs[j][a], 1, s));
        let terms: f64 = (0..3)
            .map(|a| u[a].abs() * rounding_scale(&coeffs[j][a], 1, s))
            .sum();
        if !window_plane_holds(vec3::dot(&u, &v), v, terms, tol.min(WINDOW_TOL)) {
            return false;
        }
    }
    // Corridor samples to at most BOX_TOL (the rule the tests check).
    let box_tol = tol.min(BOX_TOL);
    for bx in &p.boxes {
        for axis in 0..3 {
            let x = ev(&coeffs[bx.segment][axis], 0, bx.tau);
            let sc = 1.0 + bx.min[axis].abs().max(bx.max[axis].abs());
            if x > bx.max[axis] + box_tol * sc || x < bx.min[axis] - box_tol * sc {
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
pub(crate) fn cone_holds(c: &ConeSample, coeffs: &[[[f64; 8]; 3]], gravity: f64, tol: f64) -> bool {
    let w: [f64; 3] = std::array::from_fn(|a| {
        crate::numerics::poly::eval_derivative(&coeffs[c.segment][a], 2, c.tau)
            + if a == 2 { gravity } else { 0.0 }
    });
    // Plus the rounding of `w` evaluated from monomials (as for positions): `mag` is the sum
    // of the sizes of the acceleration's terms over the axes.
    // (Computed only when the test fails without it: it can only widen the test.)
    let value = cone_value(c, w);
    let floor = -tol * (gravity + vec3::norm(&w));
    value >= floor || {
        let mag: f64 = (0..3)
            .map(|a| rounding_scale(&coeffs[c.segment][a], 2, c.tau))
            .sum();
        value >= floor - POSITION_ROUNDING * mag
    }
}

/// `eta (u . w) - cos |w|`, nonnegative when the cone holds at thrust direction `w`.
pub(crate) fn cone_value(c: &ConeSample, w: [f64; 3]) -> f64 {
    c.eta * vec3::dot(&c.axis, &w) - c.cos_half_angle * vec3::norm(&w)
}
