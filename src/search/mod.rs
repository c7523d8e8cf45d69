//! Posture-sequence search over the hybrid mode graph: exhaustive enumeration (the
//! reference) and certified branch-and-bound (the project's extension of the paper's
//! footnote 1).
//!
//! - `sequences`: sequence rules, counting, enumeration order, presolve;
//! - `bnb`: the search core, generic over a leaf oracle (relaxation + acceptance);
//! - `incumbent`: the mixed-integer program that proposes a first incumbent.
//!
//! [`search`] wires the core to the [`TranslationProgram`] (relaxation: unfixed segments are
//! `None`) and to the flatness chain (acceptance: [`HybridTrajectory::build`] then
//! `checks().flyable`). The mode graph it walks (guards and resets, section IV-D) is
//! `crate::model::graph`. The options ([`PlanOptions`]), status ([`Status`]) and statistics
//! ([`SearchStats`]) defined here are shared with `crate::plan`. Method notes:
//! `docs/search.md`.

pub(crate) mod bnb;
pub(crate) mod incumbent;
#[cfg(test)]
mod search_tests;
pub(crate) mod sequences;

pub use bnb::LeafFailure;
pub use sequences::count_sequences;

use crate::flatness::HybridTrajectory;
use crate::flatness::checks::Checks;
use crate::model::error::PlanError;
use crate::model::mode::Posture;
use crate::model::problem::{Problem, SearchMethod, SequenceRules};
use crate::numerics::deadline;
use crate::translation::{Outcome, Translation, TranslationProgram};
use bnb::CoreResult;
use sequences::SearchSpace;
use std::time::Instant;

/// Settings of a plan, from the command line down to the search core (one struct with
/// documented defaults, in the style of Clarabel's `DefaultSettings`). `PlanOptions::default()`
/// is what `flipsnap solve` uses without flags.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanOptions {
    /// Overrides the problem's search method (an error with fixed postures). Default `None`:
    /// the problem file's `modes.search`.
    pub search: Option<SearchMethod>,
    /// Worker threads of the search. Default 0: rayon's current pool (all cores). The answer
    /// does not depend on it.
    pub threads: usize,
    /// Stop after this many search nodes and return the best flyable sequence found with its
    /// proven gap ([`Status::LimitReached`]). Default `None`: no limit.
    pub node_limit: Option<usize>,
    /// Stop the search after this many seconds (as `node_limit`). Default `None`: no limit.
    pub time_limit: Option<f64>,
    /// Seed branch-and-bound with the incumbent program (`incumbent`): `Some(on)`, or
    /// `None` (default) for "on exactly when a node or time limit is set". Without a limit
    /// best-first search expands every node whose bound is below the optimum anyway, and the
    /// program's estimate solves cost more than the batch expansions they save (measured in
    /// `docs/search.md`); with a limit it gives a flyable answer and a finite gap early.
    pub milp_incumbent: Option<bool>,
}

impl PlanOptions {
    /// Whether branch-and-bound is seeded by the incumbent program (see `milp_incumbent`).
    pub fn milp_incumbent_on(&self) -> bool {
        self.milp_incumbent
            .unwrap_or(self.node_limit.is_some() || self.time_limit.is_some())
    }
}

/// How the posture sequence was chosen (the output format's `search.method`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// Certified branch-and-bound.
    BranchAndBound,
    /// Every allowed sequence solved.
    Exhaustive,
    /// The problem fixes the postures (one sequence).
    #[default]
    Fixed,
}

impl Method {
    /// The output format's spelling: `"branch-and-bound"`, `"exhaustive"` or `"fixed"`.
    pub fn name(self) -> &'static str {
        match self {
            Method::BranchAndBound => SearchMethod::BranchAndBound.name(),
            Method::Exhaustive => SearchMethod::Exhaustive.name(),
            Method::Fixed => "fixed",
        }
    }
}

impl From<SearchMethod> for Method {
    fn from(m: SearchMethod) -> Method {
        match m {
            SearchMethod::BranchAndBound => Method::BranchAndBound,
            SearchMethod::Exhaustive => Method::Exhaustive,
        }
    }
}

/// The output format's `search` block.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SearchStats {
    /// How the sequence was chosen.
    pub method: Method,
    /// Number of sequences allowed by the problem (exact; `u128::MAX` past 127 free
    /// segments, where it saturates).
    pub sequences: u128,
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
    /// Worker threads the search ran on (`PlanOptions::threads`, or the size of rayon's
    /// current pool for 0); 1 for fixed postures. Not part of the output format.
    pub threads: usize,
}

/// How a search or a plan ended (the output format's `status`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The best flyable sequence, proven optimal.
    Optimal,
    /// No allowed sequence admits a trajectory meeting the constraints.
    Infeasible,
    /// Feasible sequences exist but none is flyable.
    NotFlyable,
    /// A node or time limit stopped the search, or solver failures left sequences that might
    /// beat or tie the incumbent (`stats.failed > 0`, [`SearchResult::failures`]): the best
    /// flyable sequence (if any) is within `stats.gap` (absolute cost) of the optimum, not
    /// proven optimal. A plan reports it only with a trajectory (else [`Status::Error`]).
    LimitReached,
    /// A numerical failure (see the message); never returned by the search itself.
    Error,
}

impl Status {
    /// Every status, in the order of the output format's documentation.
    pub const ALL: [Status; 5] = [
        Status::Optimal,
        Status::Infeasible,
        Status::NotFlyable,
        Status::LimitReached,
        Status::Error,
    ];

    /// The status spelled `name` in the output format ([`Status::name`]), if any.
    pub fn from_name(name: &str) -> Option<Status> {
        Status::ALL.into_iter().find(|s| s.name() == name)
    }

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
    /// Status (never [`Status::Error`]).
    pub status: Status,
    /// Best flyable sequence found.
    pub best: Option<Found>,
    /// Statistics.
    pub stats: SearchStats,
    /// Complete sequences the solver failed on, with their best proven lower bounds.
    pub failures: Vec<bnb::LeafFailure>,
}

impl SearchResult {
    /// The failed sequences that could still beat or tie the answer: the reason a search
    /// without node or time limit ends in [`Status::LimitReached`].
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
        match self.status {
            Status::Optimal if failures.is_empty() => String::new(),
            Status::Optimal => format!(
                "optimal: {failures}; no failed sequence can beat or tie the answer (bounded by relaxations)"
            ),
            Status::Infeasible => {
                "no allowed posture sequence admits a trajectory meeting the constraints".into()
            }
            Status::NotFlyable => {
                "feasible posture sequences exist but none keeps the rotor speeds within max_rotor_speed"
                    .into()
            }
            Status::LimitReached => self.limit_message(&failures),
            Status::Error => String::new(),
        }
    }

    fn limit_message(&self, failures: &str) -> String {
        let seq = |s: &[Posture]| s.iter().map(|p| p.symbol()).collect::<String>();
        let gap = self.stats.gap.unwrap_or(f64::INFINITY);
        let open = self.uncertified();
        if open.is_empty() && self.best.is_none() {
            return "search limit reached before any flyable sequence was found".into();
        }
        if open.is_empty() {
            return format!(
                "search limit reached: the best flyable sequence found is within {gap:.6e} of the proven lower bound (optimality not proven)"
            );
        }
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

/// Searches the posture sequences allowed by `rules` for the cheapest flyable one.
///
/// `options.search` (default branch-and-bound) chooses exhaustive enumeration (every allowed sequence is solved) or
/// certified branch-and-bound (same sequence and cost, far fewer solves). Ties between
/// equal-cost sequences (1e-9 relative) go to the lexicographically smallest sequence
/// (`'+' < '-'`). A sequence whose flatness chain fails ([`PlanError::Flatness`]) counts as
/// not flyable. `stats.sequences` counts the sequences allowed by `rules`.
///
/// # Example
///
/// ```
/// use flipsnap::model::{AttitudeConstraint, AttitudeWhen, Problem, SequenceRules, Timing, Waypoint};
/// use flipsnap::search::{search, PlanOptions, Status};
/// use flipsnap::model::SearchMethod;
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
/// let bnb = search(&problem, &program, &rules, &PlanOptions::default()).unwrap();
/// let options = PlanOptions { search: Some(SearchMethod::Exhaustive), ..PlanOptions::default() };
/// let reference = search(&problem, &program, &rules, &options).unwrap();
/// assert_eq!(bnb.status, reference.status);
/// assert_eq!(bnb.stats.sequences, 16);
/// assert_eq!(reference.stats.qp_solves, 16);
/// if bnb.status == Status::Optimal {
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
    options: &PlanOptions,
) -> Result<SearchResult, PlanError> {
    let n = problem.segment_count();
    let method = options.search.unwrap_or(SearchMethod::BranchAndBound);
    // The time limit, also inside the node solves and leaf checks (numerics::deadline).
    let deadline = options.time_limit.and_then(|t| {
        std::time::Instant::now().checked_add(std::time::Duration::try_from_secs_f64(t).ok()?)
    });
    let relax = translation_relaxation(program, deadline);
    let accept = flyability(problem, deadline);
    let allowed = SearchSpace::from_rules(n, rules);
    let result: CoreResult<Translation, (HybridTrajectory, Checks)> = match method {
        SearchMethod::Exhaustive => bnb::exhaustive(&allowed, &relax, &accept, options)?,
        SearchMethod::BranchAndBound => {
            let space = sequences::presolve(problem, rules);
            bnb::branch_and_bound(&space, &relax, &accept, options)?
        }
    };
    let mut stats = result.stats;
    stats.method = method.into();
    stats.sequences = allowed.count();
    stats.threads = match options.threads {
        0 => rayon::current_num_threads(),
        t => t,
    };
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

/// A relaxation's answer: its cost and translation, or `None` when infeasible.
type Relaxation = Result<Option<(f64, Translation)>, PlanError>;
/// An acceptance check's answer: the flyable trajectory with its checks, or `None`.
type Acceptance = Result<Option<(HybridTrajectory, Checks)>, PlanError>;

/// Whether `deadline` has passed.
fn late(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// The relaxation oracle of the real problem: [`TranslationProgram::solve`], stopped by
/// `deadline` ([`PlanError::Interrupted`]).
fn translation_relaxation(
    program: &TranslationProgram,
    deadline: Option<Instant>,
) -> impl Fn(&[Option<Posture>]) -> Relaxation + Sync + '_ {
    move |a: &[Option<Posture>]| {
        if late(deadline) {
            return Err(deadline::interrupted());
        }
        match deadline::within(deadline, || program.solve(a))? {
            Outcome::Solved(t) => Ok(Some((t.cost, t))),
            Outcome::Infeasible => Ok(None),
        }
    }
}

/// The flyability oracle of the real problem: the flatness chain and its checks; a
/// [`PlanError::Flatness`] failure counts as not flyable. Past `deadline` (looked at before
/// the chain, before its yaw pass, before the checks and at every span of the check) a
/// solver failure, [`PlanError::Interrupted`]: the leaf stays unchecked, bounded by its cost.
fn flyability(
    problem: &Problem,
    deadline: Option<Instant>,
) -> impl Fn(&[Posture], &Translation) -> Acceptance + Sync + '_ {
    move |_: &[Posture], t: &Translation| {
        if late(deadline) {
            return Err(deadline::interrupted());
        }
        deadline::within(deadline, || match HybridTrajectory::build(problem, t) {
            Ok(_) if late(deadline) => Err(deadline::interrupted()),
            // The fast leaf check: the dense check's verdict and values, stopping at the
            // first instant over the rotor-speed limit (or at the deadline: a rejection
            // past it may be the interruption, so it is one).
            Ok(traj) => match crate::flatness::checks::evaluate_if_flyable(&traj) {
                Some(c) => Ok(Some((traj, c))),
                None if late(deadline) => Err(deadline::interrupted()),
                None => Ok(None),
            },
            Err(PlanError::Flatness(_)) => Ok(None),
            Err(e) => Err(e),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::problem::{AttitudeWhen, Corridor, Timing, Waypoint};
    use crate::translation::Solver;

    /// A zig-zag of `n` segments in a corridor that cuts its overshoot (active on every
    /// segment): even the root relaxation needs a conic solve.
    fn corridor_zigzag(n: usize) -> Problem {
        let waypoints = (0..=n)
            .map(|j| Waypoint::at([0.0, 0.8 * j as f64, if j % 2 == 1 { 0.4 } else { 0.0 }]))
            .collect();
        let mut p = Problem::new("corridor", waypoints, Timing::Durations(vec![0.9; n]));
        p.corridors.push(Corridor {
            segments: (0..n).collect(),
            min: [-0.05, -1.0, -0.02],
            max: [0.05, 0.8 * n as f64 + 1.0, 0.42],
            samples: 8,
        });
        p.validate("<test>").expect("valid");
        p
    }

    /// The zig-zag of `benches/search.rs` (and of the 10,000-segment runs of
    /// `docs/performance.md`): 0.9 s segments, an inverted 60-degree cone at every third
    /// waypoint, a sideways 80-degree cone at some others, at most `max_switches` switches.
    fn bench_zigzag(n: usize, max_switches: usize) -> Problem {
        use crate::model::problem::{AttitudeConstraint, Modes};
        let waypoints = (0..=n)
            .map(|j| Waypoint::at([0.0, 0.8 * j as f64, if j % 2 == 1 { 0.4 } else { 0.0 }]))
            .collect();
        let mut p = Problem::new("zigzag", waypoints, Timing::Durations(vec![0.9; n]));
        for i in 1..n {
            let (axis, deg) = match (i % 3, i % 5) {
                (2, _) => ([0.0, 0.0, -1.0], 60f64),
                (_, 1) => ([0.0, 1.0, 0.0], 80f64),
                _ => continue,
            };
            p.attitude.push(AttitudeConstraint {
                axis,
                half_angle: deg.to_radians(),
                when: AttitudeWhen::Waypoint(i),
            });
        }
        p.modes = Modes::Search {
            method: SearchMethod::BranchAndBound,
            rules: SequenceRules {
                max_switches: Some(max_switches),
                ..SequenceRules::default()
            },
        };
        p.validate("<test>").expect("valid");
        p
    }

    /// With a time limit and an incumbent program too dear for it (past
    /// `bnb::MILP_MAX_ESTIMATES`: 600 segments), the sequences without a switch seed the
    /// search: under a node limit that stops it after a few nodes, it still answers
    /// `limit_reached` with a flyable sequence (before, the best-first expansion solved a
    /// leaf per step and stopped without one, as at 10,000 segments). The answer is the
    /// cheaper flyable constant sequence, its cost that of a fixed solve by the banded method
    /// and by the active-set method (two node solvers), its bound below it.
    #[test]
    fn a_search_too_long_for_the_incumbent_program_is_seeded_by_the_constant_sequences() {
        let n = 600;
        let p = bench_zigzag(n, 1);
        let program = TranslationProgram::new(&p).unwrap();
        let rules = match &p.modes {
            crate::model::problem::Modes::Search { rules, .. } => rules.clone(),
            _ => unreachable!(),
        };
        let constant = |q: Posture| {
            let seq = vec![q; n];
            let t = match program.solve_fixed(&seq).unwrap() {
                Outcome::Solved(t) => t,
                Outcome::Infeasible => return None,
            };
            let flyable = flyability(&p, None)(&seq, &t).unwrap().is_some();
            flyable.then_some((seq, t))
        };
        let (best_seq, best) = [Posture::Plus, Posture::Minus]
            .into_iter()
            .filter_map(constant)
            .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost))
            .expect("a flyable constant sequence");
        assert_eq!(best_seq[0], Posture::Minus, "the inverted cones");
        let full: Vec<Option<Posture>> = best_seq.iter().copied().map(Some).collect();
        for solver in [Solver::BandedIpm, Solver::ActiveSet] {
            if let Ok(Outcome::Solved(t)) = program.solve_with(&full, solver) {
                assert!((t.cost - best.cost).abs() <= 1e-6 * best.cost, "{solver:?}");
            }
        }
        for node_limit in [1, 3] {
            let options = PlanOptions {
                threads: 1,
                node_limit: Some(node_limit),
                time_limit: Some(1e6),
                ..PlanOptions::default()
            };
            let r = search(&p, &program, &rules, &options).unwrap();
            assert_eq!(r.status, Status::LimitReached, "{:?}", r.stats);
            let found = r.best.as_ref().expect("an answer");
            assert_eq!(found.postures, best_seq);
            assert!((found.translation.cost - best.cost).abs() <= 1e-9 * best.cost);
            assert!(r.stats.heuristic_solves >= 1 && !r.stats.incumbent_from_milp);
            let lb = r.stats.lower_bound.unwrap();
            assert!(
                lb <= best.cost && r.stats.gap.unwrap().is_finite(),
                "{:?}",
                r.stats
            );
        }
    }

    /// Past the deadline the leaf check stops inside: the trajectory before its yaw pass, the
    /// check at its next span (`flatness::checks`), so that a check started just before the
    /// time limit does not run on for seconds; without a deadline both answer.
    #[test]
    fn a_passed_deadline_interrupts_the_leaf_check() {
        let p = bench_zigzag(12, 1);
        let program = TranslationProgram::new(&p).unwrap();
        let seq = vec![Posture::Minus; 12];
        let Ok(Outcome::Solved(t)) = program.solve_fixed(&seq) else {
            panic!("not solved");
        };
        let traj = HybridTrajectory::build(&p, &t).unwrap();
        assert!(crate::flatness::checks::evaluate_if_flyable(&traj).is_some());
        let past = Some(Instant::now());
        assert!(matches!(
            deadline::within(past, || HybridTrajectory::build(&p, &t)),
            Err(PlanError::Interrupted)
        ));
        let checked =
            deadline::within(past, || crate::flatness::checks::evaluate_if_flyable(&traj));
        assert!(checked.is_none());
        assert!(matches!(
            flyability(&p, past)(&seq, &t),
            Err(PlanError::Interrupted)
        ));
    }

    /// A solve whose deadline has passed is a solver failure saying so, never a bound.
    #[test]
    fn a_passed_deadline_interrupts_the_node_solve() {
        let p = corridor_zigzag(12);
        let program = TranslationProgram::new(&p).unwrap();
        let root = vec![None; 12];
        assert!(matches!(program.solve(&root), Ok(Outcome::Solved(_))));
        let past = Some(Instant::now());
        match deadline::within(past, || program.solve(&root)) {
            Err(PlanError::Interrupted) => {}
            other => panic!("not interrupted: {other:?}"),
        }
    }

    /// A time limit far below the root relaxation's solve time stops the search inside that
    /// solve: it returns `limit_reached` with no answer (an interrupted node is no bound),
    /// in a fraction of the root's time (loosely: under half).
    #[test]
    fn a_time_limit_stops_the_search_inside_the_root_solve() {
        let n = 120;
        let p = corridor_zigzag(n);
        let program = TranslationProgram::new(&p).unwrap();
        let t = Instant::now();
        assert!(matches!(
            program.solve(&vec![None; n]),
            Ok(Outcome::Solved(_))
        ));
        let root_seconds = t.elapsed().as_secs_f64();
        let options = PlanOptions {
            threads: 1,
            time_limit: Some(root_seconds * 0.05),
            ..PlanOptions::default()
        };
        let r = search(&p, &program, &SequenceRules::default(), &options).unwrap();
        assert_eq!(r.status, Status::LimitReached);
        assert!(r.best.is_none() && r.stats.failed >= 1, "{:?}", r.stats);
        assert!(
            r.stats.seconds < 0.5 * root_seconds,
            "{} s against a root solve of {root_seconds} s",
            r.stats.seconds
        );
    }
}
