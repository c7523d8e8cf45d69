//! Translational pass (paper section V, eq. 18): minimum snap over degree-7 segments for a
//! (possibly partial) posture sequence.
//!
//! [`TranslationProgram::new`] precomputes everything that does not depend on the postures;
//! [`TranslationProgram::solve`] then solves one program:
//! - equality-only programs (and programs whose equality-only optimum already meets every
//!   inequality) with the fast path of `crate::translation::minsnap`;
//! - programs with active cones or inequalities with the active-set method of
//!   `crate::translation::active_set` when it is on ([`TranslationProgram::set_active_set`],
//!   off by default), then the banded interior-point method of
//!   `crate::translation::banded_ipm` (verified answers only), and with Clarabel
//!   (`crate::translation::conic`) whenever that does not verify (infeasible programs
//!   included) or is turned off ([`TranslationProgram::set_banded_ipm`]).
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
//! jerk is fixed (see `crate::translation::minsnap::KnotSystem`); otherwise it is the natural condition.

pub(crate) mod active_set;
pub(crate) mod banded_ipm;
pub(crate) mod conic;
mod fast_systems;
pub(crate) mod minsnap;
mod polish;
#[cfg(test)]
mod translation_tests;

use crate::model::error::{InputError, PlanError};
use crate::model::mode::Posture;
use crate::model::problem::{AttitudeWhen, Problem};
use crate::numerics::poly::Segment;
use crate::translation::conic::{BoxSample, ConeSample, ConicOutcome, ConicProgram};
use crate::translation::fast_systems::{FastSystem, FastSystems};
use crate::translation::minsnap::{KnotEquality, hermite_segment};

/// Which solver produced a translation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// Banded knot-derivative solve (equalities only).
    FastPath,
    /// Clarabel interior-point solve.
    Clarabel,
    /// Banded interior-point solve in knot form (`crate::translation::banded_ipm`).
    BandedIpm,
    /// Active-set solve in knot form (`crate::translation::active_set`).
    ActiveSet,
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

/// Window velocity planes `(waypoint, narrow_axis)`.
type Planes = Vec<(usize, [f64; 3])>;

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
    /// Try the banded interior-point method before Clarabel (on by default).
    banded_ipm: bool,
    /// Try the active-set method before the banded interior-point method (off by default).
    active_set: bool,
    /// The banded method's knot-form blocks shared by the node programs (`None` above
    /// `banded_ipm::problem::CACHE_MAX_SEGMENTS` segments).
    knot_form: Option<std::sync::Arc<banded_ipm::KnotFormCache>>,
    /// The fast path's factorised knot systems per equality mask, shared by the node
    /// programs (`None`: built afresh for every solve).
    fast_systems: Option<std::sync::Arc<FastSystems>>,
}

fn bad(key: &str, expected: &str) -> PlanError {
    PlanError::Input(InputError::new("<memory>", key, expected))
}

/// The unit vector along `v` (axes are normalised on reading; be safe for code-built ones).
fn unit_axis(v: [f64; 3], key: &str) -> Result<[f64; 3], PlanError> {
    let n = crate::numerics::vec3::norm(&v);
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

/// Fixed derivatives from the file per waypoint, hover defaults at the ends applied.
fn file_equalities(problem: &Problem, n: usize) -> Vec<[Option<[f64; 3]>; 4]> {
    problem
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
        .collect()
}

/// Attitude and window cone instants, and the window velocity planes.
fn cone_specs(
    problem: &Problem,
    knots: &[f64],
    durations: &[f64],
) -> Result<(Vec<ConeSpec>, Planes), PlanError> {
    let n = durations.len();
    let end = knots[n];
    let instant = |t: f64| -> Result<(usize, f64), PlanError> {
        if !(t.is_finite()
            && t >= -crate::numerics::time_tolerance(end)
            && t <= end * (1.0 + 1e-12) + 1e-12)
        {
            return Err(bad("attitude", "instants inside [0, end]"));
        }
        let (j, tau) = crate::numerics::poly::locate(knots, t);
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
    Ok((cones, planes))
}

/// Corridor samples strictly inside segments, and whether a corridor excludes a waypoint.
fn corridor_samples(
    problem: &Problem,
    durations: &[f64],
) -> Result<(Vec<BoxSample>, bool), PlanError> {
    let n = durations.len();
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
    Ok((boxes, boxes_infeasible))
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
        let g = problem.gravity;
        if !(g > 0.0 && g.is_finite()) {
            return Err(bad("gravity", "a positive number"));
        }
        let file = file_equalities(problem, n);
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if file.iter().flatten().flatten().any(|v| !finite(v)) {
            return Err(bad("waypoints", "finite positions and derivatives"));
        }
        let (cones, planes) = cone_specs(problem, &knots, &durations)?;
        let (boxes, boxes_infeasible) = corridor_samples(problem, &durations)?;
        let knot_form = banded_ipm::KnotFormCache::new(&durations).map(std::sync::Arc::new);
        Ok(TranslationProgram {
            durations,
            knots,
            gravity: g,
            file,
            cones,
            boxes,
            boxes_infeasible,
            planes,
            banded_ipm: true,
            active_set: false,
            knot_form,
            fast_systems: Some(Default::default()),
        })
    }

    /// Turns the banded interior-point method on (the default) or off: off, every program
    /// the fast path does not answer goes to Clarabel, as before that solver existed.
    pub fn set_banded_ipm(&mut self, on: bool) {
        self.banded_ipm = on;
    }

    /// Drops the knot-form cache of the banded method (tests: the answers must not change).
    #[cfg(test)]
    pub(crate) fn drop_knot_form_cache(&mut self) {
        self.knot_form = None;
    }

    /// Drops the fast path's cache of knot systems (tests: the answers must not change).
    #[cfg(test)]
    pub(crate) fn drop_fast_system_cache(&mut self) {
        self.fast_systems = None;
    }

    /// Equality masks whose knot systems the fast path keeps (tests).
    #[cfg(test)]
    pub(crate) fn fast_system_count(&self) -> usize {
        self.fast_systems.as_ref().map_or(0, |c| c.len())
    }

    /// Whether the banded interior-point method is tried before Clarabel.
    pub fn banded_ipm(&self) -> bool {
        self.banded_ipm
    }

    /// Turns the active-set method on or off (the default): on, it is the first attempt at
    /// every program the fast path does not answer (a verified answer only), before the
    /// banded interior-point method; off, those programs start with the banded method.
    /// Off by default: faster than the banded method on the bench's zig-zags, but it
    /// declines about half of the random stress programs that need a conic solve (see
    /// `docs/solver.md`, "Active-set method").
    pub fn set_active_set(&mut self, on: bool) {
        self.active_set = on;
    }

    /// Whether the active-set method is tried first.
    pub fn active_set(&self) -> bool {
        self.active_set
    }

    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        self.durations.len()
    }

    /// Solves the program for the (partial) posture sequence; one convex solve from the
    /// caller's point of view (count it as one `qp_solve`).
    pub fn solve(&self, postures: &[Option<Posture>]) -> Result<Outcome, PlanError> {
        self.solve_inner(postures, None, conic::Formulation::Auto)
    }

    /// Like [`TranslationProgram::solve`] with the solver forced: `Solver::Clarabel` solves
    /// the whole program with Clarabel (no fast path), `Solver::FastPath` returns the optimum
    /// of the equalities alone (a relaxation when the program has inequalities or cones),
    /// `Solver::BandedIpm` answers every program the fast path does not by the banded
    /// interior-point method, and is [`PlanError::Solver`] when that does not verify
    /// (programs whose equalities the fast path cannot solve still go to Clarabel);
    /// `Solver::ActiveSet` likewise by the active-set method.
    pub fn solve_with(
        &self,
        postures: &[Option<Posture>],
        solver: Solver,
    ) -> Result<Outcome, PlanError> {
        self.solve_inner(postures, Some(solver), conic::Formulation::Auto)
    }

    /// The whole program by Clarabel (as `solve_with(postures, Solver::Clarabel)`) in the
    /// given formulation: for cross-checks of the two formulations.
    pub fn solve_clarabel_as(
        &self,
        postures: &[Option<Posture>],
        formulation: conic::Formulation,
    ) -> Result<Outcome, PlanError> {
        self.solve_inner(postures, Some(Solver::Clarabel), formulation)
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
            if let (Some(a), Some(b)) = (postures[i - 1], postures[i])
                && a != b
            {
                // Free fall at a posture change (reset constraints).
                if let Some(acc) = eqs[i][2]
                    && (0..3).any(|c| (acc[c] - ff[c]).abs() > TOL * (1.0 + self.gravity))
                {
                    return None;
                }
                eqs[i][2] = Some(ff);
            }
        }
        Some(eqs)
    }

    fn solve_inner(
        &self,
        postures: &[Option<Posture>],
        force: Option<Solver>,
        formulation: conic::Formulation,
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
        let Some(planes) = self.free_planes(&eqs) else {
            return Ok(Outcome::Infeasible);
        };
        let Some(cones) = self.free_cones(postures, &eqs) else {
            return Ok(Outcome::Infeasible);
        };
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
            // The optimum of the equalities alone: a lower bound for the program (the cost
            // `translation` would give, computed without building it).
            program.cost_hint = conic::program_cost(&program, coeffs);
        }
        if matches!(fast, Fast::Solved(_))
            && (force == Some(Solver::ActiveSet) || (force.is_none() && self.active_set))
        {
            if let Some(ans) = active_set::solve(&program, None) {
                return Ok(Outcome::Solved(self.translation(
                    &ans.coeffs,
                    postures,
                    Solver::ActiveSet,
                )));
            }
            if force == Some(Solver::ActiveSet) {
                return Err(PlanError::Solver(
                    "active-set method: no verified answer".into(),
                ));
            }
        }
        if matches!(fast, Fast::Solved(_))
            && (force == Some(Solver::BandedIpm) || (force.is_none() && self.banded_ipm))
        {
            if let Some(ans) = banded_ipm::solve_cached(&program, self.knot_form.as_deref()) {
                // `ans.cost` is the cost of `ans.coeffs` by the same sum as `translation`.
                return Ok(Outcome::Solved(self.translation_costed(
                    &ans.coeffs,
                    postures,
                    Solver::BandedIpm,
                    ans.cost,
                )));
            }
            if force == Some(Solver::BandedIpm) {
                return Err(PlanError::Solver(
                    "banded interior-point method: no verified answer".into(),
                ));
            }
        }
        if force == Some(Solver::FastPath) {
            // The fast path could not answer: the same equality-only program by Clarabel.
            program.boxes.clear();
            program.cones.clear();
        }
        // Past a search's time limit (the banded method stops there) Clarabel's setup alone
        // takes seconds at 10,000 segments: interrupted, not a fallback.
        if crate::numerics::deadline::passed() {
            return Err(crate::numerics::deadline::interrupted());
        }
        self.clarabel_stage(&program, postures, &fast, force, formulation)
    }

    /// Window velocity planes left free by the equalities, `None` when a fixed velocity
    /// crosses its plane.
    fn free_planes(&self, eqs: &[[Option<[f64; 3]>; 4]]) -> Option<Planes> {
        // Window velocity planes: constant where the velocity is fixed.
        let mut planes = Vec::new();
        for &(k, u) in &self.planes {
            match eqs[k][1] {
                Some(v) => {
                    let sc = TOL * (1.0 + v.iter().map(|x| x.abs()).sum::<f64>());
                    if crate::numerics::vec3::dot(&u, &v).abs() > sc {
                        return None;
                    }
                }
                None => planes.push((k, u)),
            }
        }
        Some(planes)
    }

    /// Cone samples of fixed segments left free by the equalities, `None` when a fixed
    /// acceleration leaves its cone.
    fn free_cones(
        &self,
        postures: &[Option<Posture>],
        eqs: &[[Option<[f64; 3]>; 4]],
    ) -> Option<Vec<ConeSample>> {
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
                    let wn = crate::numerics::vec3::norm(&w);
                    if conic::cone_value(&sample, w) < -TOL * (self.gravity + wn) {
                        return None;
                    }
                }
                None => cones.push(sample),
            }
        }
        Some(cones)
    }

    /// Clarabel on what the fast path and the banded method left, with the banded rescue.
    fn clarabel_stage(
        &self,
        program: &ConicProgram,
        postures: &[Option<Posture>],
        fast: &Fast,
        force: Option<Solver>,
        formulation: conic::Formulation,
    ) -> Result<Outcome, PlanError> {
        // A strictly convex program: a singular knot system is a numerical failure of the
        // fast path, and an inconsistency found by it is confirmed (or refuted) by Clarabel.
        match conic::solve_as(program, formulation) {
            Ok(ConicOutcome::Solved(coeffs)) => Ok(Outcome::Solved(self.translation(
                &coeffs,
                postures,
                Solver::Clarabel,
            ))),
            Ok(ConicOutcome::Infeasible) => Ok(Outcome::Infeasible),
            // The equalities contradict each other by the fast path's own residual check.
            Err(_) if matches!(fast, Fast::Inconsistent) => Ok(Outcome::Infeasible),
            // Every Clarabel attempt failed: the banded method once more, patiently (a
            // verified answer only; it never claims infeasibility).
            Err(e)
                if e != PlanError::Interrupted
                    && matches!(fast, Fast::Solved(_))
                    && force.is_none()
                    && self.banded_ipm =>
            {
                match banded_ipm::solve_rescue(program) {
                    Some(ans) => Ok(Outcome::Solved(self.translation(
                        &ans.coeffs,
                        postures,
                        Solver::BandedIpm,
                    ))),
                    None => Err(e),
                }
            }
            Err(e) => Err(e),
        }
    }

    /// Equality-only optimum by the banded knot system.
    fn fast_path(&self, p: &ConicProgram) -> Fast {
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
        // The factorised system of this mask: the parent's when the child kept its masks.
        let system = match &self.fast_systems {
            Some(cache) => cache.get(&self.durations, &mask),
            None => std::sync::Arc::new(FastSystem::new(&self.durations, &mask)),
        };
        let Some(sys) = &system.sys else {
            return Fast::Singular;
        };
        let zeros = vec![[0.0; 4]; n + 1];
        let mut rows = system.snap_rows.clone();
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
        let Ok(kv) = sys.solve_constrained_knots(&vals, &offs, &rows) else {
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
        if coeffs.iter().flatten().flatten().any(|c| !c.is_finite()) {
            return Fast::Singular;
        }
        Fast::Solved(coeffs)
    }

    fn translation(
        &self,
        coeffs: &[[[f64; 8]; 3]],
        postures: &[Option<Posture>],
        solver: Solver,
    ) -> Translation {
        let mut t = self.translation_costed(coeffs, postures, solver, 0.0);
        t.cost = t.segments.iter().map(Segment::snap_cost).sum();
        t
    }

    /// [`TranslationProgram::translation`] with its cost given: `cost` must be the sum of
    /// the segments' snap costs in order (as `conic::program_cost` computes it).
    fn translation_costed(
        &self,
        coeffs: &[[[f64; 8]; 3]],
        postures: &[Option<Posture>],
        solver: Solver,
        cost: f64,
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
        Translation {
            segments,
            cost,
            solver,
        }
    }
}

fn box_holds(b: &BoxSample, coeffs: &[[[f64; 8]; 3]]) -> bool {
    (0..3).all(|a| {
        let x = crate::numerics::poly::eval_derivative(&coeffs[b.segment][a], 0, b.tau);
        let sc = TOL * (1.0 + b.min[a].abs().max(b.max[a].abs()));
        x <= b.max[a] + sc && x >= b.min[a] - sc
    })
}
