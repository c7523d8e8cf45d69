//! The whole pipeline for one problem: search (or fixed postures) -> translation -> hybrid
//! trajectory -> checks. This is the library's main entry point: [`plan`].

use crate::model::error::{InputError, PlanError};
use crate::flatness::HybridTrajectory;
use crate::model::mode::Posture;
use crate::model::problem::{Modes, Problem, SearchMethod, Vehicle};
use crate::model::graph::{ModeGraph, validate_trajectory};
use crate::search::{self, Found, SearchOptions, SearchStats, SearchStatus};
use crate::translation::{Outcome, TranslationProgram};
use std::time::Instant;

/// Options of [`plan`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanOptions {
    /// Overrides the problem's search method (an error with fixed postures).
    pub search: Option<SearchMethod>,
    /// Worker threads for the search (0: default).
    pub threads: usize,
    /// Node limit of branch-and-bound.
    pub node_limit: Option<usize>,
    /// Time limit of the search, s.
    pub time_limit: Option<f64>,
}

/// Status of a plan (the output format's `status`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// A flyable optimum was found (proven).
    Optimal,
    /// No posture sequence admits a trajectory meeting the constraints.
    Infeasible,
    /// Feasible sequences exist but none is flyable.
    NotFlyable,
    /// A search limit stopped the search; the best flyable sequence found is returned with
    /// its gap in the message.
    LimitReached,
    /// A numerical failure (see the message).
    Error,
}

impl Status {
    /// The output format's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Status::Optimal => "optimal",
            Status::Infeasible => "infeasible",
            Status::NotFlyable => "not_flyable",
            Status::LimitReached => "limit_reached",
            Status::Error => "error",
        }
    }

    /// Exit status of the CLI for this status: 0 when a trajectory is returned, 1 otherwise
    /// (2 is reserved for invalid input).
    pub fn exit_code(self) -> i32 {
        match self {
            Status::Optimal | Status::LimitReached => 0,
            Status::Infeasible | Status::NotFlyable | Status::Error => 1,
        }
    }
}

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
/// use flipsnap::plan::{plan, PlanOptions, Status};
/// use flipsnap::model::problem::{Modes, Problem, SearchMethod, SequenceRules, Timing, Waypoint};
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

/// [`plan`] for a problem already validated (e.g. by [`crate::files::problem_toml::parse_problem`], whose
/// errors name the real file).
pub fn plan_validated(problem: &Problem, options: &PlanOptions) -> Result<Plan, InputError> {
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
            plan.stats.method = "fixed".into();
            plan.stats.sequences = 1;
            plan.stats.nodes = 1;
            match plan_fixed(problem, postures) {
                Ok((status, found, qp, message)) => {
                    plan.stats.qp_solves = qp;
                    plan.stats.lower_bound = found.as_ref().map(|f| f.translation.cost);
                    if status == Status::Infeasible {
                        plan.stats.infeasible = 1;
                    }
                    if status == Status::NotFlyable {
                        plan.stats.rejected = 1;
                    }
                    plan.status = status;
                    plan.message = message;
                    plan.found = found;
                }
                Err(e) => {
                    plan.status = Status::Error;
                    plan.message = e.to_string();
                }
            }
        }
        Modes::Search { method, rules } => {
            let method = options.search.unwrap_or(*method);
            let sopts = SearchOptions {
                method,
                threads: options.threads,
                node_limit: options.node_limit,
                time_limit: options.time_limit,
            };
            let result = TranslationProgram::new(problem)
                .and_then(|program| search::search(problem, &program, rules, &sopts));
            match result {
                Ok(r) => {
                    let message = r.message();
                    let status = match r.status {
                        SearchStatus::Optimal => Status::Optimal,
                        SearchStatus::Infeasible => Status::Infeasible,
                        SearchStatus::NotFlyable => Status::NotFlyable,
                        SearchStatus::LimitReached { .. } if r.best.is_some() => {
                            Status::LimitReached
                        }
                        SearchStatus::LimitReached { .. } => Status::Error,
                    };
                    plan.stats = r.stats;
                    plan.found = r.best;
                    plan.status = status;
                    plan.message = message;
                }
                Err(e) => {
                    plan.status = Status::Error;
                    plan.message = e.to_string();
                }
            }
        }
    }
    // Every planned trajectory's mode sequence must be a walk of the mode graph.
    if let Some(found) = &plan.found {
        if let Err(e) = validate_trajectory(&ModeGraph::new(), &found.trajectory) {
            plan.status = Status::Error;
            plan.message = format!("planned mode sequence is not a walk of the mode graph: {e}");
        }
    }
    if plan.status != Status::Optimal && plan.status != Status::LimitReached {
        plan.found = None;
    }
    plan.stats.method = if plan.stats.method.is_empty() {
        options
            .search
            .map(|m| m.name().to_string())
            .unwrap_or_default()
    } else {
        plan.stats.method
    };
    if plan.stats.seconds == 0.0 {
        plan.stats.seconds = start.elapsed().as_secs_f64();
    }
    Ok(plan)
}

/// Fixed postures: one translational solve, then the flatness chain and checks.
fn plan_fixed(
    problem: &Problem,
    postures: &[Posture],
) -> Result<(Status, Option<Found>, u64, String), PlanError> {
    let program = TranslationProgram::new(problem)?;
    match program.solve_fixed(postures)? {
        Outcome::Infeasible => Ok((
            Status::Infeasible,
            None,
            1,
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
                Ok((Status::Optimal, Some(found), 1, String::new()))
            } else {
                let msg = format!(
                    "the fixed posture sequence needs |rotor speed| up to {:.1} rad/s > max_rotor_speed {:.1} rad/s",
                    checks.max_abs_rotor_speed, problem.vehicle.max_rotor_speed
                );
                Ok((Status::NotFlyable, None, 1, msg))
            }
        }
    }
}
