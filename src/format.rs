//! Problem file format, version 1 (TOML): parsing and semantic validation.

use crate::error::InputError;
use crate::problem::Problem;

/// Parses and validates a problem file's text. `file` is the path used in messages; the name
/// defaults to its stem.
pub fn parse_problem(text: &str, file: &str) -> Result<Problem, InputError> {
    let _ = (text, file);
    todo!("problem format")
}

/// Checks the semantic rules of the format on a problem (built in code or parsed).
pub fn validate(problem: &Problem, file: &str) -> Result<(), InputError> {
    let _ = (problem, file);
    todo!()
}
