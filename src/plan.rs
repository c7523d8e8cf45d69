//! The whole pipeline for one problem: search (or fixed postures) -> translation -> hybrid
//! trajectory -> checks.

use crate::problem::SearchMethod;
use crate::search::{Found, SearchStats};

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

/// A solved (or unsolvable) problem.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Problem name.
    pub problem: String,
    /// Status.
    pub status: Status,
    /// Human-readable detail ("" when optimal).
    pub message: String,
    /// m/s^2, the problem's gravity (written in every output, whatever the status).
    pub gravity: f64,
    /// The problem's vehicle (written in every output, whatever the status).
    pub vehicle: crate::problem::Vehicle,
    /// The chosen sequence and its trajectory (optimal or limit-reached only).
    pub found: Option<Found>,
    /// Search record.
    pub stats: SearchStats,
}
