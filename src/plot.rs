//! SVG figures of a trajectory (the paper figure set), rendered to a string.

use crate::hybrid::HybridTrajectory;

/// Stub until the plot helper lands.
pub fn figure_svg(traj: &HybridTrajectory, name: &str) -> Result<String, String> {
    let _ = (traj, name);
    todo!()
}
