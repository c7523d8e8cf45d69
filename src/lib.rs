//! # flipsnap
//!
//! Trajectory planning for the bidirectional quadrotor as a differentially flat hybrid
//! system, with automatic, certified choice of the thrust-posture sequence.
//!
//! ## Data flow
//!
//! ```text
//! problem TOML --files::problem_toml--> model::Problem (validated)
//!        |
//!      plan ----------------------------------------------+
//!        | fixed postures        | search (exhaustive, branch-and-bound)
//!        |                       |   every node: translation (relaxed min-snap) -> lower bound
//!        |                       |   every leaf: flatness chain -> flyable?
//!        v                       v
//!   translation (min-snap, fast path or conic)
//!        v
//!   flatness (thrust -> charts -> yaw -> state -> checks)
//!        v
//!   Plan --files::trajectory_json--> JSON;  tools::{sim, plot}
//! ```
//!
//! The search *drives* the translation (relaxations give bounds) and the flatness chain
//! (flyability accepts leaves). See `docs/architecture.md`.
//!
//! The entry point is [`plan()`]: one settings struct, [`PlanOptions`] (documented defaults,
//! passed unchanged from the command line to the search core), one answer, [`Plan`], with one
//! [`Status`]. The library does no I/O and knows no exit codes (that is the `flipsnap`
//! binary's job, behind the default `cli` feature).
#![warn(missing_docs, unreachable_pub)]
// Two crate-wide lint decisions (instead of the same line in every numerical module):
// - index loops mirror the paper's component formulas (x, y, z and the four rotors written
//   with their indices), which iterator chains would hide;
// - `!(x <= limit)` is deliberate: it is also true for NaN, so a check written that way
//   fails on a NaN instead of silently passing it.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod files;
pub mod flatness;
pub mod model;
pub mod numerics;
mod plan;
pub mod search;
#[cfg(test)]
mod test_util;
pub mod tools;
pub mod translation;

pub use model::{Chart, InputError, Mode, PlanError, Posture, Problem};
pub use plan::{Plan, PlanOptions, Status, plan, plan_validated};
pub use search::{Found, Method, SearchStats};

/// The README's library example, compiled with the doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
