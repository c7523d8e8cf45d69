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
#![warn(missing_docs)]

pub mod files;
pub mod flatness;
pub mod model;
pub mod numerics;
pub mod plan;
pub mod search;
pub mod tools;
pub mod translation;

pub use model::error::{InputError, PlanError};
pub use model::mode::{Chart, Mode, Posture};
pub use model::problem::Problem;
pub use plan::{Plan, PlanOptions, Status, plan};
