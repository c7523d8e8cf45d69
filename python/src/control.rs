//! `RawController`: flipsnap's posture-aware SE(3) tracking law
//! (`flipsnap::tools::sim::se3_command`) for simulators driven from Python, RotorPy's
//! controller interface in `flipsnap/rotorpy.py`.

use crate::raw_plan::RawPlan;
use flipsnap::flatness::HybridTrajectory;
use flipsnap::tools::sim::{Gains, Measured, se3_command};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The controller of one plan.
#[pyclass(frozen, module = "flipsnap._flipsnap")]
pub struct RawController {
    trajectory: HybridTrajectory,
    gains: Gains,
}

fn finite<const N: usize>(name: &str, v: [f64; N]) -> PyResult<[f64; N]> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: expected finite numbers, got {v:?}"
        )))
    }
}

#[pymethods]
impl RawController {
    /// A controller tracking `plan` (which must carry a trajectory), with the simulator's
    /// default gains unless given (rad/s and damping ratios).
    #[new]
    #[pyo3(signature = (plan, position_frequency=None, attitude_frequency=None))]
    fn new(
        plan: &RawPlan,
        position_frequency: Option<f64>,
        attitude_frequency: Option<f64>,
    ) -> PyResult<RawController> {
        let trajectory = plan.require_trajectory()?.clone();
        let mut gains = Gains::default();
        for (name, value, slot) in [
            (
                "position_frequency",
                position_frequency,
                &mut gains.position_frequency,
            ),
            (
                "attitude_frequency",
                attitude_frequency,
                &mut gains.attitude_frequency,
            ),
        ] {
            if let Some(x) = value {
                if !(x.is_finite() && x > 0.0) {
                    return Err(PyValueError::new_err(format!(
                        "{name}: expected a positive number of rad/s, got {x}"
                    )));
                }
                *slot = x;
            }
        }
        Ok(RawController { trajectory, gains })
    }

    /// The command at `t` for the measured state (`quaternion` as `[w, x, y, z]`): signed
    /// rotor speeds (4), thrust (1), moments (3), commanded attitude `[w, x, y, z]` (4), and
    /// the planned rotor speeds (4), in one list of 16 numbers. After the end the reference
    /// is held at the end state.
    fn update(
        &self,
        t: f64,
        position: [f64; 3],
        velocity: [f64; 3],
        quaternion: [f64; 4],
        angular_velocity: [f64; 3],
    ) -> PyResult<Vec<f64>> {
        let q = finite("quaternion", quaternion)?;
        let n = (q.iter().map(|c| c * c).sum::<f64>()).sqrt();
        if n < 1e-9 {
            return Err(PyValueError::new_err("quaternion: expected a unit quaternion"));
        }
        let measured = Measured {
            position: finite("position", position)?,
            velocity: finite("velocity", velocity)?,
            quaternion: q.map(|c| c / n),
            angular_velocity: finite("angular_velocity", angular_velocity)?,
        };
        let d = RawPlan::held_state(&self.trajectory, t);
        let c = se3_command(
            &measured,
            &d,
            &self.trajectory.vehicle,
            self.trajectory.gravity,
            &self.gains,
        );
        let mut out = Vec::with_capacity(16);
        out.extend_from_slice(&c.rotor_speeds);
        out.push(c.thrust);
        out.extend_from_slice(&c.moments);
        out.extend_from_slice(&c.attitude);
        out.extend_from_slice(&d.rotor_speeds);
        Ok(out)
    }
}
