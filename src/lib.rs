//! # flipsnap
//!
//! Trajectory planning for the bidirectional quadrotor as a differentially flat hybrid
//! system, with automatic, certified choice of the thrust-posture sequence.
//!
//! Pipeline: [`problem`] -> [`search`] -> [`translation`] -> [`charts`] -> [`yaw`] ->
//! [`state`] (attitude, rates, rotor speeds) -> [`checks`] -> [`output`].
#![warn(missing_docs)]

pub mod charts;
pub mod checks;
pub mod conic;
pub mod error;
pub mod format;
pub mod hybrid;
pub mod jet;
pub mod minsnap;
pub mod mode;
pub mod output;
pub mod plan;
pub mod plot;
pub mod poly;
pub mod problem;
pub mod search;
pub mod sim;
pub mod state;
pub mod thrust;
pub mod translation;
pub mod yaw;

pub use error::{InputError, PlanError};
pub use mode::{Chart, Mode, Posture};
pub use problem::Problem;
