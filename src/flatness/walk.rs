//! The mode-graph walk of a hybrid trajectory: its ordered mode changes (posture flips at
//! the switch waypoints, chart switches at the chart intervals) and the check that they form
//! a walk of [`ModeGraph`] (paper section IV-D). Here, not in `model::graph`, because the
//! model must not know the trajectory type.

use crate::flatness::HybridTrajectory;
use crate::model::graph::{ModeGraph, SAME_INSTANT, WalkError, validate_walk};
use crate::model::mode::{Chart, Mode, Posture};

/// The ordered mode changes of a hybrid trajectory: `(t, mode entered at t)`, starting with
/// `(0, initial mode)`. Posture flips happen at the knots of `switch_waypoints`, chart switches
/// at the starts of the chart intervals after the first. Fails with
/// [`WalkError::Simultaneous`] when a flip and a chart switch fall within [`SAME_INSTANT`],
/// and with [`WalkError::Inconsistent`] when the records disagree with each other.
pub(crate) fn mode_changes(traj: &HybridTrajectory) -> Result<Vec<(f64, Mode)>, WalkError> {
    let first_seg = traj
        .segments
        .first()
        .ok_or_else(|| WalkError::Inconsistent("no segment".into()))?;
    let first_chart = traj
        .charts
        .first()
        .ok_or_else(|| WalkError::Inconsistent("no chart interval".into()))?;
    // Posture events from the segments; they must match switch_waypoints.
    let mut flips: Vec<(f64, Posture)> = Vec::new();
    let mut flip_waypoints = Vec::new();
    for (j, w) in traj.segments.windows(2).enumerate() {
        if w[0].posture != w[1].posture {
            flip_waypoints.push(j + 1);
            let t = traj.knots.get(j + 1).copied().unwrap_or(w[1].start);
            flips.push((t, w[1].posture));
        }
    }
    if flip_waypoints != traj.switch_waypoints {
        return Err(WalkError::Inconsistent(format!(
            "switch_waypoints {:?} but the segment postures change at {:?}",
            traj.switch_waypoints, flip_waypoints
        )));
    }
    let mut chart_events: Vec<(f64, Chart)> = Vec::new();
    for w in traj.charts.windows(2) {
        if w[0].chart == w[1].chart {
            return Err(WalkError::Inconsistent(format!(
                "two consecutive {} chart intervals",
                w[0].chart
            )));
        }
        chart_events.push((w[1].start, w[1].chart));
    }
    for &(tf, _) in &flips {
        for &(tc, _) in &chart_events {
            if (tf - tc).abs() <= SAME_INSTANT {
                return Err(WalkError::Simultaneous { time: tf });
            }
        }
    }
    let mut mode = Mode {
        posture: first_seg.posture,
        chart: first_chart.chart,
    };
    let mut out = vec![(0.0, mode)];
    let (mut i, mut j) = (0, 0);
    while i < flips.len() || j < chart_events.len() {
        let take_flip =
            j >= chart_events.len() || (i < flips.len() && flips[i].0 < chart_events[j].0);
        let t = if take_flip {
            mode.posture = flips[i].1;
            i += 1;
            flips[i - 1].0
        } else {
            mode.chart = chart_events[j].1;
            j += 1;
            chart_events[j - 1].0
        };
        out.push((t, mode));
    }
    Ok(out)
}

/// Checks that the mode changes of `traj` form a walk of `graph` (see [`mode_changes`]).
pub(crate) fn validate_trajectory(
    graph: &ModeGraph,
    traj: &HybridTrajectory,
) -> Result<(), WalkError> {
    let modes: Vec<Mode> = mode_changes(traj)?.into_iter().map(|(_, m)| m).collect();
    validate_walk(graph, &modes)
}
