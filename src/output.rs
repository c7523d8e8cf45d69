//! Trajectory output format, version 1 (JSON), built from a plan (no I/O here).

use crate::plan::Plan;

/// Stub until the output helper lands.
pub fn trajectory_json(plan: &Plan, rate_hz: f64) -> serde_json::Value {
    let _ = (plan, rate_hz);
    todo!()
}
