//! Translational pass (paper section V, eq. 18): minimum snap over degree-7 segments for a
//! (possibly partial) posture sequence.
//!
//! [`TranslationProgram::new`] precomputes everything that does not depend on the postures;
//! [`TranslationProgram::solve`] then solves one program:
//! - equality-only programs (and programs whose equality-only optimum already meets every
//!   inequality) with the fast path of [`crate::minsnap`];
//! - programs with active cones or inequalities with Clarabel ([`crate::conic`]).
//!
//! `postures[j] == None` leaves segment `j` unfixed: the *relaxation* of the search keeps every
//! posture-independent constraint and those of fixed segments, and drops the free-fall
//! constraint at a waypoint next to an unfixed segment and the attitude cones on unfixed
//! segments.
//!
//! Constraints that the equalities make constant are evaluated directly, before any solve:
//! corridor samples at the segment ends (waypoint positions), cones at instants whose
//! acceleration is fixed (hover ends, file accelerations, free fall: `F = 0` meets every cone),
//! window velocities at waypoints with a fixed velocity. A violated constant, or conflicting
//! equalities (a file acceleration at a free-fall waypoint other than `-g e3`; snap continuity
//! contradicting fully fixed segments), is [`Outcome::Infeasible`].
//!
//! Snap continuity: the fast path imposes it at every interior knot as soon as one interior
//! jerk is fixed (see [`crate::minsnap::KnotSystem`]); otherwise it is the natural condition.

use crate::conic::{
    self, BoxSample, ConeSample, ConicOutcome, ConicProgram, ConicReport, Unverified,
};
use crate::error::{InputError, PlanError};
use crate::minsnap::{KnotEquality, KnotSystem, hermite_segment};
use crate::mode::Posture;
use crate::poly::Segment;
use crate::problem::{AttitudeWhen, Problem};

/// Which solver produced a translation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// Banded knot-derivative solve (equalities only).
    FastPath,
    /// Clarabel interior-point solve.
    Clarabel,
}

/// An optimal translational trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Translation {
    /// One per problem segment, SI; `posture` is the fixed posture (`Plus` where unfixed).
    pub segments: Vec<Segment>,
    /// J, the snap cost of the problem format.
    pub cost: f64,
    /// Solver that produced the answer.
    pub solver: Solver,
}

/// Result of one translational solve.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Optimal trajectory.
    Solved(Translation),
    /// No trajectory meets the constraints (a certificate from the solver or conflicting
    /// equalities).
    Infeasible,
}

/// An attitude cone instant of the problem (posture-independent part).
#[derive(Clone, Debug, PartialEq)]
struct ConeSpec {
    segment: usize,
    tau: f64,
    axis: [f64; 3],
    cos: f64,
}

/// SI monomial coefficients `[segment][axis]`.
type Coeffs = Vec<[[f64; 8]; 3]>;

/// What the fast path found.
enum Fast {
    /// The equality-only optimum.
    Solved(Coeffs),
    /// The equalities contradict each other (residual of the least-squares multipliers).
    Inconsistent,
    /// The knot system could not be factorised (a numerical failure).
    Singular,
}

/// Feasibility tolerance of the fast-path check and of constant constraints.
const TOL: f64 = 1e-9;

/// The translational program of one problem, ready to be solved for posture sequences.
#[derive(Clone, Debug)]
pub struct TranslationProgram {
    durations: Vec<f64>,
    knots: Vec<f64>,
    gravity: f64,
    /// Fixed derivatives from the file per waypoint (hover defaults at the ends applied).
    file: Vec<[Option<[f64; 3]>; 4]>,
    /// Attitude and window cone instants.
    cones: Vec<ConeSpec>,
    /// Corridor samples strictly inside segments (the ends are waypoint positions).
    boxes: Vec<BoxSample>,
    /// A corridor excludes a waypoint: every sequence is infeasible.
    boxes_infeasible: bool,
    /// Window velocity planes `(waypoint, narrow_axis)`.
    planes: Vec<(usize, [f64; 3])>,
}

fn bad(key: &str, expected: &str) -> PlanError {
    PlanError::Input(InputError::new("<memory>", key, expected))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The unit vector along `v` (axes are normalised on reading; be safe for code-built ones).
fn unit_axis(v: [f64; 3], key: &str) -> Result<[f64; 3], PlanError> {
    let n = dot(v, v).sqrt();
    if !(n > 0.0 && n.is_finite()) {
        return Err(bad(key, "a non-zero finite axis"));
    }
    Ok([v[0] / n, v[1] / n, v[2] / n])
}

/// cos(half_angle), 0 at 90 degrees (a half-space); the format allows (0, pi/2].
fn cone_cos(half_angle: f64, key: &str) -> Result<f64, PlanError> {
    if !(half_angle > 0.0 && half_angle <= std::f64::consts::FRAC_PI_2 + 1e-12) {
        return Err(bad(key, "a half angle in (0, 90] degrees"));
    }
    let c = half_angle.cos();
    Ok(if c < 1e-12 { 0.0 } else { c })
}

impl TranslationProgram {
    /// Precomputes the posture-independent parts. `problem` must be valid.
    pub fn new(problem: &Problem) -> Result<TranslationProgram, PlanError> {
        let n = problem.segment_count();
        if n == 0 {
            return Err(bad("waypoints", "at least two waypoints"));
        }
        let durations = problem.durations();
        if durations.len() != n || durations.iter().any(|&t| !(t > 0.0 && t.is_finite())) {
            return Err(bad("timing", "one positive finite duration per segment"));
        }
        let knots = problem.knot_times();
        let end = knots[n];
        let g = problem.gravity;
        if !(g > 0.0 && g.is_finite()) {
            return Err(bad("gravity", "a positive number"));
        }
        let file: Vec<[Option<[f64; 3]>; 4]> = problem
            .waypoints
            .iter()
            .enumerate()
            .map(|(k, w)| {
                let hover = if k == 0 || k == n {
                    Some([0.0; 3])
                } else {
                    None
                };
                [
                    Some(w.position),
                    w.velocity.or(hover),
                    w.acceleration.or(hover),
                    w.jerk.or(hover),
                ]
            })
            .collect();
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if file.iter().flatten().flatten().any(|v| !finite(v)) {
            return Err(bad("waypoints", "finite positions and derivatives"));
        }
        let instant = |t: f64| -> Result<(usize, f64), PlanError> {
            if !(t.is_finite() && t >= -1e-9 * end.max(1.0) && t <= end * (1.0 + 1e-12) + 1e-12) {
                return Err(bad("attitude", "instants inside [0, end]"));
            }
            let (j, tau) = crate::poly::locate(&knots, t);
            Ok((j, tau.clamp(0.0, durations[j])))
        };
        let mut cones = Vec::new();
        for a in &problem.attitude {
            let axis = unit_axis(a.axis, "attitude.axis")?;
            let times: Vec<f64> = match a.when {
                AttitudeWhen::Waypoint(i) => {
                    if i > n {
                        return Err(bad("attitude.waypoint", "an existing waypoint"));
                    }
                    vec![knots[i]]
                }
                AttitudeWhen::Interval { t0, t1, samples } => {
                    if samples < 2 {
                        vec![t0]
                    } else {
                        (0..samples)
                            .map(|m| t0 + (t1 - t0) * m as f64 / (samples - 1) as f64)
                            .collect()
                    }
                }
            };
            for t in times {
                let (segment, tau) = instant(t)?;
                cones.push(ConeSpec {
                    segment,
                    tau,
                    axis,
                    cos: cone_cos(a.half_angle, "attitude.half_angle_deg")?,
                });
            }
        }
        let mut planes = Vec::new();
        for w in &problem.windows {
            if w.waypoint > n {
                return Err(bad("window.waypoint", "an existing waypoint"));
            }
            let axis = unit_axis(w.narrow_axis, "window.narrow_axis")?;
            planes.push((w.waypoint, axis));
            let tw = knots[w.waypoint];
            let s = w.samples.max(1);
            let sf = s as f64;
            let mut times: Vec<f64> = (0..s)
                .map(|m| tw - w.before * (sf - m as f64) / sf)
                .collect();
            times.extend((1..=s).map(|m| tw + w.after * m as f64 / sf));
            for t in times {
                let (segment, tau) = instant(t)?;
                cones.push(ConeSpec {
                    segment,
                    tau,
                    axis,
                    cos: cone_cos(w.half_angle, "window.half_angle_deg")?,
                });
            }
        }
        let mut boxes = Vec::new();
        let mut boxes_infeasible = false;
        for c in &problem.corridors {
            let s = c.samples.max(2);
            for &j in &c.segments {
                if j >= n {
                    return Err(bad("corridor.segments", "existing segment indices"));
                }
                for m in 0..s {
                    if m == 0 || m == s - 1 {
                        // A waypoint position: a constant.
                        let p = problem.waypoints[if m == 0 { j } else { j + 1 }].position;
                        for a in 0..3 {
                            let sc = TOL * (1.0 + c.min[a].abs().max(c.max[a].abs()));
                            if p[a] > c.max[a] + sc || p[a] < c.min[a] - sc {
                                boxes_infeasible = true;
                            }
                        }
                    } else {
                        let tau = durations[j] * m as f64 / (s - 1) as f64;
                        boxes.push(BoxSample {
                            segment: j,
                            tau,
                            min: c.min,
                            max: c.max,
                        });
                    }
                }
            }
        }
        Ok(TranslationProgram {
            durations,
            knots,
            gravity: g,
            file,
            cones,
            boxes,
            boxes_infeasible,
            planes,
        })
    }

    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        self.durations.len()
    }

    /// Solves the program for the (partial) posture sequence; one convex solve from the
    /// caller's point of view (count it as one `qp_solve`).
    pub fn solve(&self, postures: &[Option<Posture>]) -> Result<Outcome, PlanError> {
        self.solve_inner(postures, None)
    }

    /// Like [`TranslationProgram::solve`] with the solver forced: `Solver::Clarabel` solves
    /// the whole program with Clarabel (no fast path), `Solver::FastPath` returns the optimum
    /// of the equalities alone (a relaxation when the program has inequalities or cones).
    pub fn solve_with(
        &self,
        postures: &[Option<Posture>],
        solver: Solver,
    ) -> Result<Outcome, PlanError> {
        self.solve_inner(postures, Some(solver))
    }

    /// Shorthand for a complete posture sequence.
    pub fn solve_fixed(&self, postures: &[Posture]) -> Result<Outcome, PlanError> {
        let p: Vec<Option<Posture>> = postures.iter().copied().map(Some).collect();
        self.solve(&p)
    }

    /// The fixed knot derivatives for this sequence, or `None` when they conflict
    /// (a file acceleration at a free-fall waypoint other than `-g e3`).
    fn equalities(&self, postures: &[Option<Posture>]) -> Option<Vec<[Option<[f64; 3]>; 4]>> {
        let n = self.durations.len();
        let mut eqs = self.file.clone();
        let ff = [0.0, 0.0, -self.gravity];
        for i in 1..n {
            if let (Some(a), Some(b)) = (postures[i - 1], postures[i]) {
                if a != b {
                    // Free fall at a posture change (reset constraints).
                    if let Some(acc) = eqs[i][2] {
                        if (0..3).any(|c| (acc[c] - ff[c]).abs() > TOL * (1.0 + self.gravity)) {
                            return None;
                        }
                    }
                    eqs[i][2] = Some(ff);
                }
            }
        }
        Some(eqs)
    }

    fn solve_inner(
        &self,
        postures: &[Option<Posture>],
        force: Option<Solver>,
    ) -> Result<Outcome, PlanError> {
        let n = self.durations.len();
        if postures.len() != n {
            return Err(PlanError::Solver(format!(
                "{} postures for {} segments",
                postures.len(),
                n
            )));
        }
        if self.boxes_infeasible {
            return Ok(Outcome::Infeasible);
        }
        let Some(eqs) = self.equalities(postures) else {
            return Ok(Outcome::Infeasible);
        };
        // Window velocity planes: constant where the velocity is fixed.
        let mut planes = Vec::new();
        for &(k, u) in &self.planes {
            match eqs[k][1] {
                Some(v) => {
                    let sc = TOL * (1.0 + v.iter().map(|x| x.abs()).sum::<f64>());
                    if dot(u, v).abs() > sc {
                        return Ok(Outcome::Infeasible);
                    }
                }
                None => planes.push((k, u)),
            }
        }
        // Cones of fixed segments; constant where the acceleration is fixed.
        let mut cones = Vec::new();
        for c in &self.cones {
            let Some(p) = postures[c.segment] else {
                continue;
            };
            let sample = ConeSample {
                segment: c.segment,
                tau: c.tau,
                axis: c.axis,
                eta: p.eta(),
                cos_half_angle: c.cos,
            };
            let knot = if c.tau == 0.0 {
                Some(c.segment)
            } else if c.tau >= self.durations[c.segment] {
                Some(c.segment + 1)
            } else {
                None
            };
            match knot.and_then(|k| eqs[k][2]) {
                Some(a) => {
                    let w = [a[0], a[1], a[2] + self.gravity];
                    let wn = dot(w, w).sqrt();
                    if conic::cone_value(&sample, w) < -TOL * (self.gravity + wn) {
                        return Ok(Outcome::Infeasible);
                    }
                }
                None => cones.push(sample),
            }
        }
        let mut program = ConicProgram {
            durations: self.durations.clone(),
            gravity: self.gravity,
            knots: eqs,
            velocity_planes: planes,
            boxes: self.boxes.clone(),
            cones,
            cost_hint: 0.0,
        };
        // The fast path always runs: it answers equality-only programs, detects conflicting
        // equalities and gives Clarabel the scale of the cost.
        let fast = self.fast_path(&program);
        if let Fast::Solved(coeffs) = &fast {
            let ok = force == Some(Solver::FastPath)
                || (force.is_none()
                    && program.boxes.iter().all(|b| box_holds(b, coeffs))
                    && program
                        .cones
                        .iter()
                        .all(|c| conic::cone_holds(c, coeffs, self.gravity, TOL)));
            if ok {
                return Ok(Outcome::Solved(self.translation(
                    coeffs,
                    postures,
                    Solver::FastPath,
                )));
            }
            program.cost_hint = self.translation(coeffs, postures, Solver::FastPath).cost;
        }
        if force == Some(Solver::FastPath) {
            // The fast path could not answer: the same equality-only program by Clarabel.
            program.boxes.clear();
            program.cones.clear();
        }
        // A strictly convex program: a singular knot system is a numerical failure of the
        // fast path, and an inconsistency found by it is confirmed (or refuted) by Clarabel.
        let (message, best) = match conic::solve_report(&program)? {
            ConicReport::Verified(ConicOutcome::Solved(coeffs)) => {
                return Ok(Outcome::Solved(self.translation(
                    &coeffs,
                    postures,
                    Solver::Clarabel,
                )));
            }
            ConicReport::Verified(ConicOutcome::Infeasible) => return Ok(Outcome::Infeasible),
            ConicReport::Unverified { message, best } => (message, best),
        };
        if let Some(best) = best {
            if let Some(coeffs) = self.polish(&program, &best) {
                return Ok(Outcome::Solved(self.translation(
                    &coeffs,
                    postures,
                    Solver::Clarabel,
                )));
            }
        }
        if matches!(fast, Fast::Inconsistent) {
            // The equalities contradict each other by the fast path's own residual check.
            return Ok(Outcome::Infeasible);
        }
        Err(PlanError::Solver(message))
    }

    /// Equality-only optimum by the banded knot system.
    fn fast_path(&self, p: &ConicProgram) -> Fast {
        self.fast_path_rows(p, Vec::new(), None)
    }

    /// The optimum of the equalities of `p` and the extra `rows` (on left-side knot values;
    /// snap continuity is then imposed at every interior knot, as the rows touch the jerks),
    /// with the multipliers of the extra rows in `lam` (see
    /// [`KnotSystem::solve_constrained_multipliers`]).
    fn fast_path_rows(
        &self,
        p: &ConicProgram,
        extra: Vec<KnotEquality>,
        lam: Option<&mut Vec<f64>>,
    ) -> Fast {
        let n_extra = extra.len();
        let n = self.durations.len();
        let mask: Vec<[bool; 4]> = p
            .knots
            .iter()
            .map(|k| {
                [
                    k[0].is_some(),
                    k[1].is_some(),
                    k[2].is_some(),
                    k[3].is_some(),
                ]
            })
            .collect();
        // Snap continuity is the natural condition at a knot whose jerk is free, but only as
        // long as no snap equality touches that jerk: a snap row at knot k involves the knot
        // values of k-1 and k+1. So once some interior jerk is fixed, impose snap continuity
        // at every interior knot: inside a banded KKT system, or (when that is singular,
        // e.g. dependent rows) as Schur-complement rows of the plain system.
        let zeros = vec![[0.0; 4]; n + 1];
        let mut rows = extra;
        let need_snap = (1..n).any(|k| mask[k][3]) || n_extra > 0;
        let kkt = if need_snap {
            KnotSystem::with_snap_continuity(&self.durations, &mask)
        } else {
            None
        };
        let sys = match kkt {
            Some(sys) => sys,
            None => {
                let Some(sys) = KnotSystem::new(&self.durations, &mask) else {
                    return Fast::Singular;
                };
                if need_snap {
                    for k in 1..n {
                        for a in 0..3 {
                            rows.push(sys.snap_continuity(a, k, &zeros));
                        }
                    }
                }
                sys
            }
        };
        let mut values = [
            vec![[0.0; 4]; n + 1],
            vec![[0.0; 4]; n + 1],
            vec![[0.0; 4]; n + 1],
        ];
        for (k, kn) in p.knots.iter().enumerate() {
            for (d, v) in kn.iter().enumerate() {
                if let Some(v) = v {
                    for a in 0..3 {
                        values[a][k][d] = v[a];
                    }
                }
            }
        }
        for &(k, u) in &p.velocity_planes {
            let terms = (0..3)
                .filter(|&a| u[a] != 0.0)
                .map(|a| (a, k, 1, u[a]))
                .collect();
            rows.push(KnotEquality { terms, rhs: 0.0 });
        }
        let vals: [&[[f64; 4]]; 3] = [&values[0], &values[1], &values[2]];
        let offs: [&[[f64; 4]]; 3] = [&zeros, &zeros, &zeros];
        let kv = match lam {
            None => sys.solve_constrained_knots(&vals, &offs, &rows),
            Some(lam) => sys
                .solve_constrained_multipliers(&vals, &offs, &rows)
                .map(|(kv, l)| {
                    *lam = l[..n_extra].to_vec();
                    kv
                }),
        };
        let Ok(kv) = kv else {
            return Fast::Inconsistent;
        };
        let coeffs: Coeffs = (0..n)
            .map(|j| {
                let mut c = [[0.0; 8]; 3];
                for a in 0..3 {
                    c[a] = hermite_segment(kv[a][j], kv[a][j + 1], self.durations[j]);
                }
                c
            })
            .collect();
        if coeffs
            .iter()
            .flatten()
            .flatten()
            .any(|c: &f64| !c.is_finite())
        {
            return Fast::Singular;
        }
        Fast::Solved(coeffs)
    }

    /// Active-set polish of Clarabel's best unverified point. The cones and corridor samples
    /// that are (nearly) active there become equalities — a cone by its tangent plane at the
    /// current thrust direction (`grad f . w = 0`; `f` is homogeneous, so the plane touches
    /// the cone along the ray through `w`), a corridor sample at its bound — and the fast
    /// path solves the equality program with the multipliers of these rows. Violated
    /// constraints join the active set, a row whose multiplier has the wrong sign leaves it,
    /// and the tangent planes move to the new point (sequential steps, second order near the
    /// solution). The answer is a Karush-Kuhn-Tucker point of the convex program, hence its
    /// optimum: every constraint holds (to 1e-6, [`conic::satisfies`]) and every active row
    /// has a multiplier of the right sign. `None` otherwise (no answer is accepted unverified).
    fn polish(&self, p: &ConicProgram, best: &Unverified) -> Option<Coeffs> {
        const STEPS: usize = 30;
        let g = self.gravity;
        let mut x = best.coeffs.clone();
        // Active constraints as (kind, index, axis/sign): cones (0, i, 0), box bounds (1, i,
        // axis * 2 + upper).
        let mut active: Vec<(u8, usize, usize)> = Vec::new();
        let near = |x: &Coeffs, tol: f64| -> Vec<(u8, usize, usize)> {
            let mut out = Vec::new();
            for (i, c) in p.cones.iter().enumerate() {
                let w = accel(x, c.segment, c.tau, g);
                if conic::cone_value(c, w) <= tol * (g + norm3(w)) {
                    out.push((0, i, 0));
                }
            }
            for (i, b) in p.boxes.iter().enumerate() {
                for a in 0..3 {
                    let v = crate::poly::eval_derivative(&x[b.segment][a], 0, b.tau);
                    let sc = tol * (1.0 + b.min[a].abs().max(b.max[a].abs()));
                    if v >= b.max[a] - sc {
                        out.push((1, i, 2 * a + 1));
                    } else if v <= b.min[a] + sc {
                        out.push((1, i, 2 * a));
                    }
                }
            }
            out
        };
        for c in near(&x, 1e-4) {
            if !active.contains(&c) {
                active.push(c);
            }
        }
        for _ in 0..STEPS {
            let mut rows = Vec::with_capacity(active.len());
            let mut used = Vec::with_capacity(active.len());
            for &(kind, i, s) in &active {
                // Each row reads `terms . knots >= rhs` for the inequality it stands for.
                if kind == 0 {
                    let c = &p.cones[i];
                    let w = accel(&x, c.segment, c.tau, g);
                    let wn = norm3(w);
                    if !(wn > 1e-9 * g) {
                        continue; // the apex: no tangent plane, left to the check
                    }
                    let gr: [f64; 3] =
                        std::array::from_fn(|k| c.eta * c.axis[k] - c.cos_half_angle * w[k] / wn);
                    rows.push(self.value_row(c.segment, c.tau, 2, gr, -gr[2] * g));
                } else {
                    let b = &p.boxes[i];
                    let (a, upper) = (s / 2, s % 2 == 1);
                    let mut u = [0.0; 3];
                    u[a] = if upper { -1.0 } else { 1.0 };
                    let rhs = if upper { -b.max[a] } else { b.min[a] };
                    rows.push(self.value_row(b.segment, b.tau, 0, u, rhs));
                }
                used.push((kind, i, s));
            }
            let mut lam = Vec::new();
            let Fast::Solved(next) = self.fast_path_rows(p, rows, Some(&mut lam)) else {
                return None;
            };
            x = next;
            // Wrong-sign multipliers (KKT: lambda <= 0 for `row >= rhs`): drop the worst.
            let lmax = lam.iter().fold(0.0f64, |m, l| m.max(l.abs()));
            let worst = (0..lam.len())
                .filter(|&r| lam[r] > 1e-9 * lmax)
                .max_by(|&a, &b| lam[a].total_cmp(&lam[b]));
            let violated: Vec<_> = near(&x, -1e-9)
                .into_iter()
                .filter(|c| !active.contains(c))
                .collect();
            if std::env::var("DBG").is_ok() {
                eprintln!(
                    "polish step: active {} worst {:?} violated {} sat6 {} sat9 {} cost {}",
                    used.len(),
                    worst.map(|r| (lam[r], lmax)),
                    violated.len(),
                    conic::satisfies(p, &x, 1e-6),
                    conic::satisfies(p, &x, 1e-9),
                    self.translation(&x, &vec![None; x.len()], Solver::Clarabel)
                        .cost
                );
            }
            if let Some(r) = worst {
                active.retain(|c| *c != used[r]);
            } else if violated.is_empty() && conic::satisfies(p, &x, 1e-9) {
                return Some(x);
            }
            active.extend(violated);
        }
        // Out of steps: accept only a point that is feasible with right-sign multipliers,
        // which the loop returns; otherwise nothing.
        None
    }

    /// The row `sum_a u[a] x_a^(order)(tau on segment j) = rhs` on the left-side knot values
    /// of knots j and j + 1 (Hermite basis of the segment).
    fn value_row(&self, j: usize, tau: f64, order: usize, u: [f64; 3], rhs: f64) -> KnotEquality {
        let t = self.durations[j];
        let mut terms = Vec::with_capacity(24);
        for d in 0..4 {
            let mut e = [0.0; 4];
            e[d] = 1.0;
            let ca = crate::poly::eval_derivative(&hermite_segment(e, [0.0; 4], t), order, tau);
            let cb = crate::poly::eval_derivative(&hermite_segment([0.0; 4], e, t), order, tau);
            for a in 0..3 {
                if u[a] != 0.0 {
                    terms.push((a, j, d, u[a] * ca));
                    terms.push((a, j + 1, d, u[a] * cb));
                }
            }
        }
        KnotEquality { terms, rhs }
    }

    fn translation(
        &self,
        coeffs: &[[[f64; 8]; 3]],
        postures: &[Option<Posture>],
        solver: Solver,
    ) -> Translation {
        let segments: Vec<Segment> = coeffs
            .iter()
            .enumerate()
            .map(|(j, c)| Segment {
                start: self.knots[j],
                duration: self.durations[j],
                posture: postures[j].unwrap_or(Posture::Plus),
                coeffs: *c,
            })
            .collect();
        let cost = segments.iter().map(Segment::snap_cost).sum();
        Translation {
            segments,
            cost,
            solver,
        }
    }
}

/// `w = a + g e3` at `tau` on segment `j`.
fn accel(x: &[[[f64; 8]; 3]], j: usize, tau: f64, g: f64) -> [f64; 3] {
    let mut w: [f64; 3] = std::array::from_fn(|a| crate::poly::eval_derivative(&x[j][a], 2, tau));
    w[2] += g;
    w
}

fn norm3(w: [f64; 3]) -> f64 {
    dot(w, w).sqrt()
}

fn box_holds(b: &BoxSample, coeffs: &[[[f64; 8]; 3]]) -> bool {
    (0..3).all(|a| {
        let x = crate::poly::eval_derivative(&coeffs[b.segment][a], 0, b.tau);
        let sc = TOL * (1.0 + b.min[a].abs().max(b.max[a].abs()));
        x <= b.max[a] + sc && x >= b.min[a] - sc
    })
}
