//! The whole pipeline for one problem: search (or fixed postures) -> translation -> hybrid
//! trajectory -> checks. This is the library's main entry point: [`plan`].

use crate::flatness::HybridTrajectory;
use crate::flatness::walk::validate_trajectory;
use crate::model::error::{InputError, PlanError};
use crate::model::graph::ModeGraph;
use crate::model::mode::Posture;
use crate::model::problem::{Modes, Problem, SequenceRules, Vehicle};
use crate::search::{self, Found, Method, SearchStats};
use crate::translation::{Outcome, TranslationProgram};
use std::time::Instant;

pub use crate::search::{PlanOptions, Status};

/// A solved (or unsolvable) problem.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Problem name.
    pub problem: String,
    /// Status.
    pub status: Status,
    /// Human-readable detail ("" when optimal).
    pub message: String,
    /// m/s^2.
    pub gravity: f64,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// The chosen sequence and its trajectory (optimal or limit-reached only).
    pub found: Option<Found>,
    /// Search record.
    pub stats: SearchStats,
}

impl Plan {
    /// Cost J of the returned trajectory.
    pub fn cost(&self) -> Option<f64> {
        self.found.as_ref().map(|f| f.translation.cost)
    }

    /// The returned posture sequence.
    pub fn postures(&self) -> Option<&[Posture]> {
        self.found.as_ref().map(|f| f.postures.as_slice())
    }
}

/// Plans one problem: validates it, chooses the posture sequence (fixed, exhaustive or
/// branch-and-bound), and runs the flatness chain on the winner.
///
/// Invalid problems (and a search override on fixed postures) are `Err`; infeasible,
/// not-flyable and numerically failed problems are a [`Plan`] with that [`Status`].
///
/// # Example: automatic mode assignment for a problem built in code
///
/// ```
/// use flipsnap::{plan, PlanOptions, Status};
/// use flipsnap::model::{Modes, Problem, SearchMethod, SequenceRules, Timing, Waypoint};
/// use flipsnap::Posture;
///
/// // Climb and arrive in an inverted hover: the planner picks where to flip.
/// let waypoints = vec![
///     Waypoint::at([0.0, 0.0, 0.0]),
///     Waypoint::at([0.0, 1.5, 1.0]),
///     Waypoint::at([0.0, 3.0, 1.5]),
///     Waypoint::at([0.0, 4.5, 1.0]),
/// ];
/// let mut problem = Problem::new("inverted-arrival", waypoints, Timing::NominalSpeed(1.5));
/// let rules = SequenceRules { start: Some(Posture::Plus), end: Some(Posture::Minus), max_switches: None };
/// problem.modes = Modes::Search { method: SearchMethod::BranchAndBound, rules };
///
/// let result = plan(&problem, &PlanOptions::default()).expect("a valid problem");
/// assert_eq!(result.status, Status::Optimal);
/// let postures = result.postures().unwrap();
/// assert_eq!((postures[0], postures[2]), (Posture::Plus, Posture::Minus));
/// assert!(result.found.as_ref().unwrap().checks.flyable);
/// // The search record: the rules allow two sequences, `++-` and `+--`.
/// assert_eq!(result.stats.sequences, 2);
/// assert_eq!(result.stats.lower_bound, result.cost());
/// ```
pub fn plan(problem: &Problem, options: &PlanOptions) -> Result<Plan, InputError> {
    problem.validate("<memory>")?;
    plan_validated(problem, options)
}

/// [`plan`] for a problem already validated (e.g. by
/// [`crate::files::problem_toml::parse_problem`], whose errors name the real file).
pub fn plan_validated(problem: &Problem, options: &PlanOptions) -> Result<Plan, InputError> {
    crate::model::validation::thread_budget("<options>", "threads", options.threads)?;
    let start = Instant::now();
    let mut plan = Plan {
        problem: problem.name.clone(),
        status: Status::Error,
        message: String::new(),
        gravity: problem.gravity,
        vehicle: problem.vehicle.clone(),
        found: None,
        stats: SearchStats::default(),
    };
    match &problem.modes {
        Modes::Fixed(postures) => {
            if let Some(m) = options.search {
                return Err(InputError::new(
                    "<command line>",
                    "--search",
                    format!(
                        "no search override: the problem fixes `modes.postures` (got --search {})",
                        m.name()
                    ),
                ));
            }
            record_fixed(&mut plan, problem, postures);
        }
        Modes::Search { method, rules } => {
            let options = PlanOptions {
                search: Some(options.search.unwrap_or(*method)),
                ..options.clone()
            };
            record_search(&mut plan, problem, rules, &options);
        }
    }
    // Every planned trajectory's mode sequence must be a walk of the mode graph.
    if let Some(Err(e)) = plan
        .found
        .as_ref()
        .map(|found| validate_trajectory(&ModeGraph::new(), &found.trajectory))
    {
        plan.status = Status::Error;
        plan.message = format!("planned mode sequence is not a walk of the mode graph: {e}");
    }
    if plan.status != Status::Optimal && plan.status != Status::LimitReached {
        plan.found = None;
    }
    if plan.stats.seconds == 0.0 {
        plan.stats.seconds = start.elapsed().as_secs_f64();
    }
    Ok(plan)
}

/// Fixed postures: one sequence, one node, the statistics of [`plan_fixed`].
fn record_fixed(plan: &mut Plan, problem: &Problem, postures: &[Posture]) {
    plan.stats.method = Method::Fixed;
    plan.stats.threads = 1;
    plan.stats.sequences = 1;
    plan.stats.nodes = 1;
    match plan_fixed(problem, postures) {
        Ok(fixed) => {
            plan.stats.qp_solves = fixed.qp_solves;
            plan.stats.lower_bound = fixed.found.as_ref().map(|f| f.translation.cost);
            if fixed.status == Status::Infeasible {
                plan.stats.infeasible = 1;
            }
            if fixed.status == Status::NotFlyable {
                plan.stats.rejected = 1;
            }
            plan.status = fixed.status;
            plan.message = fixed.message;
            plan.found = fixed.found;
        }
        Err(e) => {
            plan.status = Status::Error;
            plan.message = e.to_string();
        }
    }
}

/// A search (`options.search` already resolved against the problem file's method): its
/// status, best sequence and statistics. A limit without any flyable sequence is an error.
fn record_search(plan: &mut Plan, problem: &Problem, rules: &SequenceRules, options: &PlanOptions) {
    plan.stats.method = options.search.map(Method::from).unwrap_or_default();
    let result = TranslationProgram::new(problem)
        .and_then(|program| search::search(problem, &program, rules, options));
    match result {
        Ok(r) => {
            plan.message = r.message();
            plan.status = match r.status {
                Status::LimitReached if r.best.is_none() => Status::Error,
                s => s,
            };
            plan.stats = r.stats;
            plan.found = r.best;
        }
        Err(e) => {
            plan.status = Status::Error;
            plan.message = e.to_string();
        }
    }
}

/// The outcome of one fixed posture sequence.
struct FixedOutcome {
    /// Optimal, infeasible or not flyable.
    status: Status,
    /// The sequence with its trajectory (optimal only).
    found: Option<Found>,
    /// Convex solves spent.
    qp_solves: u64,
    /// Why there is no trajectory ("" when optimal).
    message: String,
}

/// Fixed postures: one translational solve, then the flatness chain and checks.
fn plan_fixed(problem: &Problem, postures: &[Posture]) -> Result<FixedOutcome, PlanError> {
    let program = TranslationProgram::new(problem)?;
    let outcome = |status, found, message: String| FixedOutcome {
        status,
        found,
        qp_solves: 1,
        message,
    };
    match program.solve_fixed(postures)? {
        Outcome::Infeasible => Ok(outcome(
            Status::Infeasible,
            None,
            "the fixed posture sequence admits no trajectory meeting the constraints".into(),
        )),
        Outcome::Solved(translation) => {
            let trajectory = HybridTrajectory::build(problem, &translation)?;
            let checks = trajectory.checks();
            if checks.flyable {
                let found = Found {
                    postures: postures.to_vec(),
                    translation,
                    trajectory,
                    checks,
                };
                Ok(outcome(Status::Optimal, Some(found), String::new()))
            } else {
                let msg = format!(
                    "the fixed posture sequence needs |rotor speed| up to {:.1} rad/s > max_rotor_speed {:.1} rad/s",
                    checks.max_abs_rotor_speed, problem.vehicle.max_rotor_speed
                );
                Ok(outcome(Status::NotFlyable, None, msg))
            }
        }
    }
}
