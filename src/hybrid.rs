//! The hybrid trajectory: translation + chart intervals + yaw pieces, and the full state of
//! any instant (paper sections III-IV with the errata). This is the flatness chain's entry
//! point; its parts live in [`crate::thrust`], [`crate::charts`], [`crate::yaw`],
//! [`crate::state`] and [`crate::checks`].

use crate::charts::ChartInterval;
use crate::checks::Checks;
use crate::error::PlanError;
use crate::poly::Segment;
use crate::problem::{Problem, Vehicle};
use crate::state::State;
use crate::translation::Translation;
use crate::yaw::YawPiece;

/// A planned trajectory with every mode fixed: what the output format describes.
#[derive(Clone, Debug)]
pub struct HybridTrajectory {
    /// m/s^2.
    pub gravity: f64,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// Translational segments (with postures).
    pub segments: Vec<Segment>,
    /// Knot instants t_0..t_k.
    pub knots: Vec<f64>,
    /// Waypoints where the posture changes (free fall there).
    pub switch_waypoints: Vec<usize>,
    /// Consecutive chart intervals covering [0, end].
    pub charts: Vec<ChartInterval>,
    /// Consecutive yaw pieces covering [0, end], each inside one chart interval.
    pub yaw: Vec<YawPiece>,
}

impl HybridTrajectory {
    /// Runs charts -> yaw on a translation whose segments carry their postures.
    pub fn build(
        problem: &Problem,
        translation: &Translation,
    ) -> Result<HybridTrajectory, PlanError> {
        let _ = (problem, translation);
        todo!("flatness chain")
    }

    /// End time, s.
    pub fn end_time(&self) -> f64 {
        *self.knots.last().unwrap()
    }

    /// Full state and inputs at global time `t` (finite everywhere, including free-fall
    /// switch instants).
    pub fn state(&self, t: f64) -> State {
        let _ = t;
        todo!()
    }

    /// Flyability and other checks on a grid of at least 1 kHz.
    pub fn checks(&self) -> Checks {
        todo!()
    }
}
