//! Error types.

use thiserror::Error;

/// An invalid problem file, key or value. The CLI maps it to exit status 2.
#[derive(Clone, Debug, PartialEq, Error)]
#[error("{file}: {}{key}: {expected}", .line.map(|l| format!("line {l}: ")).unwrap_or_default())]
pub struct InputError {
    /// The file (or `<memory>` for a problem built in code).
    pub file: String,
    /// The key, as a TOML path such as `waypoints[2].velocity` or `modes.postures`.
    pub key: String,
    /// 1-based line where known.
    pub line: Option<usize>,
    /// What was expected (and what was found).
    pub expected: String,
}

impl InputError {
    /// A new error without a line number.
    pub fn new(file: &str, key: &str, expected: impl Into<String>) -> InputError {
        InputError {
            file: file.to_string(),
            key: key.to_string(),
            line: None,
            expected: expected.into(),
        }
    }
}

/// A numerical failure inside the planner that is not an infeasibility (reported as status
/// `error`, never a panic).
#[derive(Clone, Debug, PartialEq, Error)]
pub enum PlanError {
    /// The conic solver stopped without a usable answer.
    #[error("conic solver failed: {0}")]
    Solver(String),
    /// A solve stopped by the search's time limit (`numerics::deadline`): like
    /// [`PlanError::Solver`] a failure of one node, never a bound or an answer; the search
    /// then reports `limit_reached` without trying fallback solves for it.
    #[error("{}", crate::numerics::deadline::INTERRUPTED)]
    Interrupted,
    /// The flatness chain met a case it cannot map (e.g. a non-transversal free-fall switch).
    #[error("flatness: {0}")]
    Flatness(String),
    /// A problem given in code is invalid.
    #[error(transparent)]
    Input(#[from] InputError),
}
