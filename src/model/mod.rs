//! The problem as the planner sees it: the problem type and its rules, the hybrid modes
//! (posture x chart) and the mode graph with its guards, and the error types.
//!
//! Uses only [`crate::numerics`]; every other stage uses this one.

pub(crate) mod error;
pub(crate) mod graph;
pub(crate) mod mode;
pub(crate) mod problem;
pub(crate) mod validation;

pub use error::{InputError, PlanError};
pub use mode::{Chart, Mode, Posture, sequence_string};
pub use problem::{
    AttitudeConstraint, AttitudeWhen, BenchSpec, Corridor, Modes, Problem, SearchMethod,
    SequenceRules, Timing, Vehicle, Waypoint, Window, YawObjective,
};
pub use validation::{
    DEFAULT_CHART_HYSTERESIS, DEFAULT_GRAVITY, MAX_THREADS, output_budget, streamed_output_budget,
    thread_budget,
};
