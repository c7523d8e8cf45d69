//! The problem as the planner sees it: the problem type and its rules, the hybrid modes
//! (posture x chart) and the mode graph with its guards, and the error types.
//!
//! Uses only [`crate::numerics`]; every other stage uses this one.

pub mod error;
pub mod graph;
pub mod mode;
pub mod problem;
pub mod validation;
