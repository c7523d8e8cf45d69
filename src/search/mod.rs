//! Posture-sequence search over the hybrid mode graph: exhaustive enumeration (the
//! reference) and certified branch-and-bound (the project's extension of the paper's
//! footnote 1).

use crate::checks::Checks;
use crate::error::PlanError;
use crate::hybrid::HybridTrajectory;
use crate::mode::Posture;
use crate::problem::{Problem, SearchMethod, SequenceRules};
use crate::translation::{Translation, TranslationProgram};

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
    /// A node or time limit stopped the search; `best` (if any) is within `gap` (absolute
    /// cost) of the optimum.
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
}

/// Searches the posture sequences allowed by `rules` for the cheapest flyable one.
pub fn search(
    problem: &Problem,
    program: &TranslationProgram,
    rules: &SequenceRules,
    options: &SearchOptions,
) -> Result<SearchResult, PlanError> {
    let _ = (problem, program, rules, options);
    todo!("search")
}
