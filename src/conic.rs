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

use crate::error::PlanError;
use crate::poly::falling;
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
    /// Adds a row `sum a_i x_i + s = b`.
    fn row(&mut self, entries: &[(usize, f64)], b: f64) {
        for &(c, a) in entries {
            if a != 0.0 {
                self.ri.push(self.rows);
                self.ci.push(c);
                self.v.push(a);
            }
        }
        self.b.push(b);
        self.rows += 1;
    }
}

fn var(j: usize, axis: usize, i: usize) -> usize {
    (j * 3 + axis) * 8 + i
}

/// Solves the program with Clarabel. Infeasibility is an outcome; anything else that stops
/// the solver without a verified answer is [`PlanError::Solver`].
pub fn solve(p: &ConicProgram) -> Result<ConicOutcome, PlanError> {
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

    // P = 2 H / sqrt(J0), upper triangle, with H_j = T'_j^-7 Q01 and J0 the expected optimum
    // (time unit u): the primal cost and the equality multipliers then have comparable
    // magnitudes (about sqrt(J0)); this does not move the optimum. Unscaled (costs up to
    // 1e7) or fully scaled (cost 1) objectives both stall Clarabel on some test programs.
    let obj_scale = 1.0 / (p.cost_hint * unit.powi(7)).max(1.0).sqrt();
    let (mut pr, mut pc, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for (j, &t) in tau.iter().enumerate() {
        let w = t.powi(-7);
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
    let pm = CscMatrix::new_from_triplets(nv, nv, pr, pc, pv);
    // (segment, s) of waypoint k: the start of segment k, the end of the last.
    let at = |k: usize| if k < n { (k, 0.0) } else { (n - 1, 1.0) };
    // Row of T'_j^d x_u^(d) = p^(d)(s) for axis `axis`, scaled by `f`.
    let row = |j: usize, axis: usize, d: usize, s: f64, f: f64| -> Vec<(usize, f64)> {
        let r = deriv_row(d, s);
        (0..8).map(|i| (var(j, axis, i), f * r[i])).collect()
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
    // SOC: s0 = eta u . w, s_{1..3} = cos w, s = b - A x.
    for c in &socs {
        let s = c.tau / p.durations[c.segment];
        let gz = g * tau[c.segment] * tau[c.segment];
        let mut e = Vec::new();
        for axis in 0..3 {
            e.extend(row(c.segment, axis, 2, s, -c.eta * c.axis[axis]));
        }
        all.row(&e, c.eta * c.axis[2] * gz);
        for axis in 0..3 {
            all.row(
                &row(c.segment, axis, 2, s, -c.cos_half_angle),
                if axis == 2 {
                    c.cos_half_angle * gz
                } else {
                    0.0
                },
            );
        }
    }
    let am = CscMatrix::new_from_triplets(all.rows, nv, all.ri, all.ci, all.v);
    let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
    if n_nonneg > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));
    }
    for _ in &socs {
        cones.push(SupportedConeT::SecondOrderConeT(4));
    }
    let q = vec![0.0; nv];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-9)
        .tol_gap_rel(1e-9)
        .tol_feas(1e-9)
        .max_iter(200)
        .build()
        .map_err(|e| PlanError::Solver(format!("settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&pm, &q, &am, &all.b, &cones, settings)
        .map_err(|e| PlanError::Solver(format!("setup: {e:?}")))?;
    solver.solve();
    let status = solver.solution.status;
    let x = solver.solution.x.clone();
    let to_si = |x: &[f64]| -> Vec<[[f64; 8]; 3]> {
        (0..n)
            .map(|j| {
                let mut c = [[0.0; 8]; 3];
                for (axis, ca) in c.iter_mut().enumerate() {
                    let mut ti = 1.0;
                    for (i, ci) in ca.iter_mut().enumerate() {
                        *ci = x[var(j, axis, i)] / ti;
                        ti *= p.durations[j];
                    }
                }
                c
            })
            .collect()
    };
    match status {
        SolverStatus::Solved => Ok(ConicOutcome::Solved(to_si(&x))),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Ok(ConicOutcome::Infeasible)
        }
        SolverStatus::AlmostSolved => {
            let c = to_si(&x);
            if satisfies(p, &c, 1e-6) {
                Ok(ConicOutcome::Solved(c))
            } else {
                Err(PlanError::Solver(
                    "almost solved, constraints not met".into(),
                ))
            }
        }
        other => Err(PlanError::Solver(format!("status {other:?}"))),
    }
}

/// Whether SI coefficients meet every constraint of `p` within `tol` (relative to the scale
/// of the quantity: positions to 1 m plus the box, accelerations to g).
pub fn satisfies(p: &ConicProgram, coeffs: &[[[f64; 8]; 3]], tol: f64) -> bool {
    use crate::poly::eval_derivative as ev;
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
    for (k, kn) in p.knots.iter().enumerate() {
        let (j, s) = at(k);
        for (d, val) in kn.iter().enumerate() {
            if let Some(val) = val {
                for axis in 0..3 {
                    if !close(ev(&coeffs[j][axis], d, s), val[axis]) {
                        return false;
                    }
                }
            }
        }
        if k > 0 && k < n {
            for d in 0..=4 {
                for axis in 0..3 {
                    if !close(
                        ev(&coeffs[k - 1][axis], d, p.durations[k - 1]),
                        ev(&coeffs[k][axis], d, 0.0),
                    ) {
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

/// Whether one attitude cone holds within `tol * (g + |w|)`.
pub fn cone_holds(c: &ConeSample, coeffs: &[[[f64; 8]; 3]], gravity: f64, tol: f64) -> bool {
    let w: Vec<f64> = (0..3)
        .map(|a| {
            crate::poly::eval_derivative(&coeffs[c.segment][a], 2, c.tau)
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
