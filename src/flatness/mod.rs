//! The hybrid trajectory: translation + chart intervals + yaw pieces, and the full state of
//! any instant (paper sections III-IV with the errata). This is the flatness chain's entry
//! point; its parts live in `crate::flatness::thrust`, `crate::flatness::charts`, `crate::flatness::yaw`,
//! `crate::flatness::state` and `crate::flatness::checks`. Method notes: `docs/flatness.md`.

pub(crate) mod bounds;
pub(crate) mod charts;
pub(crate) mod checks;
#[cfg(test)]
mod flatness_tests;
pub(crate) mod state;
pub(crate) mod thrust;
pub(crate) mod walk;
pub(crate) mod yaw;
pub(crate) mod yaw_program;
#[cfg(test)]
mod yaw_tests;

pub use charts::ChartInterval;
pub use checks::Checks;
pub use state::{Rotational, State};
pub use thrust::ThrustAxis;
pub use yaw::{YawPiece, yaw_pass};
pub use yaw_program::{Attempt as YawAttempt, YawProgram, YawSolution, solve as solve_yaw};

use crate::flatness::charts::chart_intervals;
use crate::flatness::state::{full_state, rotational};
use crate::flatness::yaw::yaw_jet;
use crate::model::error::{InputError, PlanError};
use crate::model::mode::{Chart, Mode, Posture};
use crate::model::problem::{Problem, Vehicle};
use crate::numerics::poly::Segment;
use crate::translation::Translation;

/// A planned trajectory with every mode fixed: what the output format describes.
///
/// All fields are plain data; the derived quantities ([`ThrustAxis`] per segment) are
/// recomputed on demand (cheap), so a trajectory read back from the output format can be
/// rebuilt field by field.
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

/// Interior waypoints where consecutive segments' postures differ.
pub fn switch_waypoints(segments: &[Segment]) -> Vec<usize> {
    (1..segments.len())
        .filter(|&i| segments[i - 1].posture != segments[i].posture)
        .collect()
}

impl HybridTrajectory {
    /// Runs charts -> yaw on a translation whose segments carry their postures.
    ///
    /// Errors: [`PlanError::Input`] for a chart hysteresis outside (0, 1);
    /// [`PlanError::Flatness`] for a segment count not matching the problem, non-finite
    /// coefficients, a posture switch that is not a transversal free-fall crossing (names
    /// the waypoint), chart switches closer than 1e-9 s, or a yaw program without a verified solution.
    pub fn build(
        problem: &Problem,
        translation: &Translation,
    ) -> Result<HybridTrajectory, PlanError> {
        let segments = translation.segments.clone();
        if segments.is_empty() || segments.len() != problem.segment_count() {
            return Err(PlanError::Flatness(format!(
                "translation has {} segments, the problem {}",
                segments.len(),
                problem.segment_count()
            )));
        }
        if segments.iter().any(|s| {
            !(s.duration > 0.0)
                || !s.start.is_finite()
                || s.coeffs.iter().flatten().any(|c| !c.is_finite())
        }) {
            return Err(PlanError::Flatness(
                "translation has non-finite coefficients or durations".to_string(),
            ));
        }
        let alpha = problem.chart_hysteresis;
        if !(alpha > 0.0 && alpha < 1.0) {
            return Err(PlanError::Input(InputError::new(
                "<memory>",
                "modes.chart_hysteresis",
                format!("a number in (0, 1), found {alpha}"),
            )));
        }
        let mut knots: Vec<f64> = segments.iter().map(|s| s.start).collect();
        let last = segments.last().unwrap();
        knots.push(last.start + last.duration);
        let switch_waypoints = switch_waypoints(&segments);
        let mut axes = Vec::with_capacity(segments.len());
        for (j, s) in segments.iter().enumerate() {
            // (sorted: a binary search keeps the build linear in the waypoints)
            let start_sw = switch_waypoints.binary_search(&j).is_ok();
            let end_sw = switch_waypoints.binary_search(&(j + 1)).is_ok();
            axes.push(ThrustAxis::checked(
                s,
                problem.vehicle.mass,
                problem.gravity,
                start_sw,
                end_sw,
                j,
            )?);
        }
        let charts = chart_intervals(&axes, &knots, problem.chart_hysteresis)?;
        // A search's time limit (`numerics::deadline`; never without one): the yaw pass is
        // the build's longest step.
        if crate::numerics::deadline::passed() {
            return Err(crate::numerics::deadline::interrupted());
        }
        let yaw = yaw_pass(problem, &knots, &charts, &axes)?;
        Ok(HybridTrajectory {
            gravity: problem.gravity,
            vehicle: problem.vehicle.clone(),
            segments,
            knots,
            switch_waypoints,
            charts,
            yaw,
        })
    }

    /// End time, s.
    pub fn end_time(&self) -> f64 {
        *self.knots.last().unwrap()
    }

    /// Segment owning `t` and the local time in it ([`crate::numerics::poly::locate`]).
    pub fn locate(&self, t: f64) -> (usize, f64) {
        crate::numerics::poly::locate(&self.knots, t)
    }

    /// The thrust axis (`F = D G`, b3 map) of segment `j`, with the root factored out at its
    /// posture-switch knots.
    pub fn thrust_axis(&self, j: usize) -> ThrustAxis {
        let start_sw = self.switch_waypoints.binary_search(&j).is_ok();
        let end_sw = self.switch_waypoints.binary_search(&(j + 1)).is_ok();
        ThrustAxis::new(
            &self.segments[j],
            self.vehicle.mass,
            self.gravity,
            start_sw,
            end_sw,
        )
    }

    /// Instants of the posture switches (free fall), s.
    pub fn switch_times(&self) -> Vec<f64> {
        self.switch_waypoints
            .iter()
            .map(|&i| self.knots[i])
            .collect()
    }

    /// Instants of the chart switches, s.
    pub fn chart_switch_times(&self) -> Vec<f64> {
        self.charts.iter().skip(1).map(|c| c.start).collect()
    }

    /// `b3` at `t` (eqs. 6-7; the limit at a switch instant).
    pub fn b3(&self, t: f64) -> [f64; 3] {
        let (j, tau) = self.locate(t);
        self.thrust_axis(j).b3(tau)
    }

    /// Thrust vector `F = m (r'' + g e3)` at `t` (eq. 5), N.
    pub fn thrust_vector(&self, t: f64) -> [f64; 3] {
        let (j, tau) = self.locate(t);
        let a = self.segments[j].derivative(2, tau);
        let m = self.vehicle.mass;
        [m * a[0], m * a[1], m * (a[2] + self.gravity)]
    }

    /// Posture of the segment owning `t`.
    pub fn posture_at(&self, t: f64) -> Posture {
        self.segments[self.locate(t).0].posture
    }

    /// Chart of the chart interval owning `t` (the new chart at a switch instant).
    pub fn chart_at(&self, t: f64) -> Chart {
        crate::flatness::charts::chart_at(&self.charts, t)
    }

    /// Hybrid mode at `t`.
    pub fn mode_at(&self, t: f64) -> Mode {
        Mode {
            posture: self.posture_at(t),
            chart: self.chart_at(t),
        }
    }

    /// Chart-local yaw at `t` and its first two derivatives.
    pub fn yaw_at(&self, t: f64) -> [f64; 3] {
        yaw_jet::<3>(&self.yaw, t).0.derivatives()
    }

    /// Attitude, rates, thrust, moments and rotor speeds at `t` (the part of [`State`] the
    /// flyability check needs).
    pub fn rotational(&self, t: f64) -> Rotational {
        let (j, tau) = self.locate(t);
        let (psi, chart) = yaw_jet::<3>(&self.yaw, t);
        rotational(&self.thrust_axis(j), tau, psi, chart, &self.vehicle)
    }

    /// Full state and inputs at global time `t` (finite everywhere, including free-fall
    /// switch instants).
    pub fn state(&self, t: f64) -> State {
        let (j, tau) = self.locate(t);
        let (psi, chart) = yaw_jet::<3>(&self.yaw, t);
        full_state(
            t,
            &self.segments[j],
            &self.thrust_axis(j),
            tau,
            psi,
            chart,
            &self.vehicle,
        )
    }

    /// States at the given instants (same as [`HybridTrajectory::state`] for each, with the
    /// per-segment work shared).
    pub fn states(&self, times: &[f64]) -> Vec<State> {
        let axes: Vec<ThrustAxis> = (0..self.segments.len())
            .map(|j| self.thrust_axis(j))
            .collect();
        times
            .iter()
            .map(|&t| {
                let (j, tau) = self.locate(t);
                let (psi, chart) = yaw_jet::<3>(&self.yaw, t);
                full_state(
                    t,
                    &self.segments[j],
                    &axes[j],
                    tau,
                    psi,
                    chart,
                    &self.vehicle,
                )
            })
            .collect()
    }

    /// Flyability and other checks on a grid of at least 1 kHz (`crate::flatness::checks`).
    pub fn checks(&self) -> Checks {
        crate::flatness::checks::evaluate(self)
    }
}
