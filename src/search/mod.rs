//! Posture-sequence search over the hybrid mode graph: exhaustive enumeration (the
//! reference) and certified branch-and-bound (the project's extension of the paper's
//! footnote 1).
//!
//! - [`graph`]: the mode graph {+N, -N, +S, -S} with its guards and resets (section IV-D) and
//!   the walk validator;
//! - [`sequences`]: sequence rules, counting, enumeration order, presolve;
//! - [`bnb`]: the search core, generic over a leaf oracle (relaxation + acceptance);
//! - [`incumbent`]: the mixed-integer program that proposes a first incumbent.
//!
//! [`search`] wires the core to the [`TranslationProgram`] (relaxation: unfixed segments are
//! `None`) and to the flatness chain (acceptance: [`HybridTrajectory::build`] then
//! `checks().flyable`). Method notes: `docs/search.md`.

pub mod bnb;
pub mod incumbent;
pub mod sequences;

use crate::flatness::checks::Checks;
use crate::model::error::PlanError;
use crate::flatness::HybridTrajectory;
use crate::model::mode::Posture;
use crate::model::problem::{Problem, SearchMethod, SequenceRules};
use crate::translation::{Outcome, Translation, TranslationProgram};
use bnb::{CoreOptions, CoreResult};
use sequences::SearchSpace;

/// Options of a search.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchOptions {
    /// Method.
    pub method: SearchMethod,
    /// Worker threads (0: rayon's default). The answer does not depend on it.
    pub threads: usize,
    /// Stop after this many nodes (branch-and-bound) and report the gap.
    pub node_limit: Option<usize>,
    /// Stop after this many seconds and report the gap.
    pub time_limit: Option<f64>,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            method: SearchMethod::BranchAndBound,
            threads: 0,
            node_limit: None,
            time_limit: None,
        }
    }
}

/// The output format's `search` block.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SearchStats {
    /// `"branch-and-bound"`, `"exhaustive"` or `"fixed"`.
    pub method: String,
    /// Number of sequences allowed by the problem.
    pub sequences: u64,
    /// Search nodes visited (exhaustive: sequences solved).
    pub nodes: u64,
    /// Convex solves.
    pub qp_solves: u64,
    /// Nodes pruned by bound.
    pub pruned: u64,
    /// Nodes found infeasible.
    pub infeasible: u64,
    /// Feasible leaves rejected as not flyable.
    pub rejected: u64,
    /// Proven lower bound on the cost of every flyable sequence (None when none exists).
    pub lower_bound: Option<f64>,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Proven gap (incumbent cost minus lower bound): 0 when optimal, infinite when a limit
    /// stopped the search before any flyable sequence was found, `None` without incumbent.
    pub gap: Option<f64>,
    /// Convex solves spent on the incumbent program's estimates (included in `qp_solves`).
    pub heuristic_solves: u64,
    /// The incumbent program's sequence was flyable and seeded the search.
    pub incumbent_from_milp: bool,
    /// Convex solves that ended in a solver error ([`PlanError::Solver`], counted in
    /// `qp_solves`). The search records them and goes on; the answer stays certified when
    /// no failed sequence can beat or tie it (see [`SearchResult::failures`]).
    pub failed: u64,
}

/// How a search ended.
#[derive(Clone, Debug, PartialEq)]
pub enum SearchStatus {
    /// The best flyable sequence, proven optimal.
    Optimal,
    /// No allowed sequence admits a trajectory meeting the constraints.
    Infeasible,
    /// Feasible sequences exist but none is flyable.
    NotFlyable,
    /// A node or time limit stopped the search, or solver failures left sequences that might
    /// beat or tie the incumbent (`stats.failed > 0`, [`SearchResult::failures`]): `best` (if
    /// any) is within `gap` (absolute cost) of the optimum, not proven optimal.
    LimitReached {
        /// Incumbent cost minus proven lower bound.
        gap: f64,
    },
}

/// The winning sequence with its trajectory.
#[derive(Clone, Debug)]
pub struct Found {
    /// Posture of every segment.
    pub postures: Vec<Posture>,
    /// Its translational optimum.
    pub translation: Translation,
    /// Its hybrid trajectory.
    pub trajectory: HybridTrajectory,
    /// Its checks (flyable).
    pub checks: Checks,
}

/// Result of a search.
#[derive(Clone, Debug)]
pub struct SearchResult {
    /// Status.
    pub status: SearchStatus,
    /// Best flyable sequence found.
    pub best: Option<Found>,
    /// Statistics.
    pub stats: SearchStats,
    /// Complete sequences the solver failed on, with their best proven lower bounds.
    pub failures: Vec<bnb::LeafFailure>,
}

impl SearchResult {
    /// The failed sequences that could still beat or tie the answer: the reason a search
    /// without node or time limit ends in [`SearchStatus::LimitReached`].
    pub fn uncertified(&self) -> Vec<&bnb::LeafFailure> {
        let inc = self.best.as_ref().map(|b| b.translation.cost);
        self.failures
            .iter()
            .filter(|f| !inc.is_some_and(|c| bnb::prunable(f.bound, c)))
            .collect()
    }

    /// A one-line explanation of the status for the output's `message` (empty when optimal
    /// with no failure).
    pub fn message(&self) -> String {
        let seq = |s: &[Posture]| s.iter().map(|p| p.symbol()).collect::<String>();
        let failures = match self.failures.first() {
            None => String::new(),
            Some(f) => format!(
                "{} solver failure(s) (first on {}: {})",
                self.stats.failed,
                seq(&f.sequence),
                f.message
            ),
        };
        match &self.status {
            SearchStatus::Optimal if failures.is_empty() => String::new(),
            SearchStatus::Optimal => format!(
                "optimal: {failures}; no failed sequence can beat or tie the answer (bounded by relaxations)"
            ),
            SearchStatus::Infeasible => {
                "no allowed posture sequence admits a trajectory meeting the constraints".into()
            }
            SearchStatus::NotFlyable => {
                "feasible posture sequences exist but none keeps the rotor speeds within max_rotor_speed"
                    .into()
            }
            SearchStatus::LimitReached { gap } => {
                let open = self.uncertified();
                if open.is_empty() {
                    format!(
                        "search limit reached: the best flyable sequence found is within {gap:.6e} of the proven lower bound (optimality not proven)"
                    )
                } else {
                    let what = if self.best.is_some() {
                        format!("the best flyable sequence found is within {gap:.6e} of the proven lower bound")
                    } else {
                        "no flyable sequence found".to_string()
                    };
                    format!(
                        "not certified: {failures}; {} failed sequence(s) (e.g. {}) might beat or tie the answer; {what} (optimality not proven)",
                        open.len(),
                        seq(&open[0].sequence)
                    )
                }
            }
        }
    }
}

/// Tuning knobs of [`search_tuned`] beyond [`SearchOptions`].
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SearchTuning {
    /// Seed branch-and-bound with the incumbent program ([`incumbent`]): `Some(on)`, or
    /// `None` (default) for "on exactly when a node or time limit is set". Without a limit
    /// best-first search expands every node whose bound is below the optimum anyway, and the
    /// program's estimate solves cost more than the batch expansions they save (measured in
    /// `docs/search.md`); with a limit it gives a flyable answer and a finite gap early.
    pub milp_incumbent: Option<bool>,
}

/// Searches the posture sequences allowed by `rules` for the cheapest flyable one.
///
/// `options.method` chooses exhaustive enumeration (every allowed sequence is solved) or
/// certified branch-and-bound (same sequence and cost, far fewer solves). Ties between
/// equal-cost sequences (1e-9 relative) go to the lexicographically smallest sequence
/// (`'+' < '-'`). A sequence whose flatness chain fails ([`PlanError::Flatness`]) counts as
/// not flyable. `stats.sequences` counts the sequences allowed by `rules`.
///
/// # Example
///
/// ```
/// use flipsnap::model::problem::{AttitudeConstraint, AttitudeWhen, Problem, SequenceRules, Timing, Waypoint};
/// use flipsnap::search::{search, SearchOptions, SearchStatus};
/// use flipsnap::model::problem::SearchMethod;
/// use flipsnap::translation::TranslationProgram;
///
/// // Up, over and down, with b3 pointing down (inverted) at the top waypoint.
/// let waypoints = vec![
///     Waypoint::at([0.0, 0.0, 0.0]),
///     Waypoint::at([0.0, 0.5, 0.6]),
///     Waypoint::at([0.0, 1.0, 0.8]),
///     Waypoint::at([0.0, 1.5, 0.6]),
///     Waypoint::at([0.0, 2.0, 0.0]),
/// ];
/// let mut problem = Problem::new("flip", waypoints, Timing::Durations(vec![0.6, 0.5, 0.5, 0.6]));
/// problem.attitude.push(AttitudeConstraint {
///     axis: [0.0, 0.0, -1.0],
///     half_angle: 60f64.to_radians(),
///     when: AttitudeWhen::Waypoint(2),
/// });
/// problem.validate("<memory>").unwrap();
/// let program = TranslationProgram::new(&problem).unwrap();
/// let rules = SequenceRules::default();
/// let bnb = search(&problem, &program, &rules, &SearchOptions::default()).unwrap();
/// let options = SearchOptions { method: SearchMethod::Exhaustive, ..SearchOptions::default() };
/// let reference = search(&problem, &program, &rules, &options).unwrap();
/// assert_eq!(bnb.status, reference.status);
/// assert_eq!(bnb.stats.sequences, 16);
/// assert_eq!(reference.stats.qp_solves, 16);
/// if bnb.status == SearchStatus::Optimal {
///     let (a, b) = (bnb.best.unwrap(), reference.best.unwrap());
///     assert_eq!(a.postures, b.postures);
///     assert!((a.translation.cost - b.translation.cost).abs() <= 1e-7 * b.translation.cost);
///     // The segment that starts at waypoint 2 flies inverted thrust ('-').
///     assert_eq!(a.postures[2], flipsnap::Posture::Minus);
/// }
/// ```
pub fn search(
    problem: &Problem,
    program: &TranslationProgram,
    rules: &SequenceRules,
    options: &SearchOptions,
) -> Result<SearchResult, PlanError> {
    search_tuned(problem, program, rules, options, &SearchTuning::default())
}

/// The relaxation oracle of the real problem: [`TranslationProgram::solve`].
pub fn translation_relaxation(
    program: &TranslationProgram,
) -> impl Fn(&[Option<Posture>]) -> Result<Option<(f64, Translation)>, PlanError> + Sync + '_ {
    move |a: &[Option<Posture>]| match program.solve(a)? {
        Outcome::Solved(t) => Ok(Some((t.cost, t))),
        Outcome::Infeasible => Ok(None),
    }
}

/// The flyability oracle of the real problem: the flatness chain and its checks; a
/// [`PlanError::Flatness`] failure counts as not flyable.
pub fn flyability(
    problem: &Problem,
) -> impl Fn(&[Posture], &Translation) -> Result<Option<(HybridTrajectory, Checks)>, PlanError> + Sync + '_
{
    move |_: &[Posture], t: &Translation| match HybridTrajectory::build(problem, t) {
        Ok(traj) => {
            let checks = traj.checks();
            Ok(checks.flyable.then_some((traj, checks)))
        }
        Err(PlanError::Flatness(_)) => Ok(None),
        Err(e) => Err(e),
    }
}

/// [`search`] with [`SearchTuning`].
pub fn search_tuned(
    problem: &Problem,
    program: &TranslationProgram,
    rules: &SequenceRules,
    options: &SearchOptions,
    tuning: &SearchTuning,
) -> Result<SearchResult, PlanError> {
    let n = problem.segment_count();
    let core = CoreOptions {
        threads: options.threads,
        node_limit: options.node_limit,
        time_limit: options.time_limit,
        milp_incumbent: tuning
            .milp_incumbent
            .unwrap_or(options.node_limit.is_some() || options.time_limit.is_some()),
    };
    let relax = translation_relaxation(program);
    let accept = flyability(problem);
    let allowed = SearchSpace::from_rules(n, rules);
    let result: CoreResult<Translation, (HybridTrajectory, Checks)> = match options.method {
        SearchMethod::Exhaustive => bnb::exhaustive(&allowed, &relax, &accept, &core)?,
        SearchMethod::BranchAndBound => {
            let space = sequences::presolve(problem, rules);
            bnb::branch_and_bound(&space, &relax, &accept, &core)?
        }
    };
    let mut stats = result.stats;
    stats.method = options.method.name().to_string();
    stats.sequences = allowed.count();
    let best = result.best.map(|b| Found {
        postures: b.postures,
        translation: b.payload,
        trajectory: b.accepted.0,
        checks: b.accepted.1,
    });
    Ok(SearchResult {
        status: result.status,
        best,
        stats,
        failures: result.failures,
    })
}

/// One method's outcome in [`compare`].
#[derive(Clone, Debug, PartialEq)]
pub struct MethodRun {
    /// Method.
    pub method: SearchMethod,
    /// Status.
    pub status: SearchStatus,
    /// Winning sequence.
    pub postures: Option<Vec<Posture>>,
    /// Its cost.
    pub cost: Option<f64>,
    /// Statistics (`qp_solves`, `seconds`, ...).
    pub stats: SearchStats,
}

/// Runs branch-and-bound and exhaustive enumeration on the same problem (for `flipsnap
/// bench`): `[branch-and-bound, exhaustive]`.
pub fn compare(
    problem: &Problem,
    program: &TranslationProgram,
    rules: &SequenceRules,
    threads: usize,
) -> Result<Vec<MethodRun>, PlanError> {
    let mut out = Vec::new();
    for method in [SearchMethod::BranchAndBound, SearchMethod::Exhaustive] {
        let options = SearchOptions {
            method,
            threads,
            ..SearchOptions::default()
        };
        let r = search(problem, program, rules, &options)?;
        out.push(MethodRun {
            method,
            status: r.status,
            postures: r.best.as_ref().map(|b| b.postures.clone()),
            cost: r.best.as_ref().map(|b| b.translation.cost),
            stats: r.stats,
        });
    }
    Ok(out)
}
