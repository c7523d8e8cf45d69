//! Numerical building blocks shared by every stage: polynomial segments (evaluation,
//! derivatives) and truncated Taylor jets. No knowledge of quadrotors here.

pub mod jet;
pub mod poly;
