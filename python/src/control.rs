//! `RawController`: flipsnap's posture-aware SE(3) tracking law
//! (`flipsnap::tools::se3_command`) for simulators driven from Python, RotorPy's
//! controller interface in `flipsnap/rotorpy.py`.

use crate::raw_plan::RawPlan;
use flipsnap::flatness::HybridTrajectory;
use flipsnap::tools::{Gains, Measured, motor_command, se3_command};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The controller of one plan.
#[pyclass(frozen, module = "flipsnap._flipsnap")]
pub struct RawController {
    trajectory: HybridTrajectory,
    gains: Gains,
    /// s, the motors' first-order lag (0: none).
    motor_time_constant: f64,
    /// 1/s, decay rate of the rotor-speed error (see `motor_command`).
    motor_bandwidth: f64,
    /// s, half-width of the central difference of the planned rotor speeds.
    rate_step: f64,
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
    #[pyo3(signature = (plan, position_frequency=None, attitude_frequency=None, motor_time_constant=0.0, motor_bandwidth=50.0, rate_step=1e-3))]
    fn new(
        plan: &RawPlan,
        position_frequency: Option<f64>,
        attitude_frequency: Option<f64>,
        motor_time_constant: f64,
        motor_bandwidth: f64,
        rate_step: f64,
    ) -> PyResult<RawController> {
        if !(motor_time_constant.is_finite() && motor_time_constant >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "motor_time_constant: expected a non-negative number of seconds, got {motor_time_constant}"
            )));
        }
        if !(motor_bandwidth.is_finite() && motor_bandwidth > 0.0) {
            return Err(PyValueError::new_err(format!(
                "motor_bandwidth: expected a positive number of 1/s, got {motor_bandwidth}"
            )));
        }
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
        Ok(RawController {
            trajectory,
            gains,
            motor_time_constant,
            motor_bandwidth,
            rate_step,
        })
    }

    /// The command at `t` for the measured state (`quaternion` as `[w, x, y, z]`, measured
    /// rotor speeds for the motor-lag compensation), one list of 29 numbers: the rotor-speed
    /// command (4, lag-compensated, within the limit), thrust (1), moments (3), commanded
    /// attitude `[w, x, y, z]` (4); the reference: planned rotor speeds (4), body rates (3),
    /// velocity (3), acceleration (3); the SE(3) law's rotor speeds before compensation (4).
    /// After the end the reference is held at the end state.
    #[pyo3(signature = (t, position, velocity, quaternion, angular_velocity, rotor_speeds=None))]
    fn update(
        &self,
        t: f64,
        position: [f64; 3],
        velocity: [f64; 3],
        quaternion: [f64; 4],
        angular_velocity: [f64; 3],
        rotor_speeds: Option<[f64; 4]>,
    ) -> PyResult<Vec<f64>> {
        let q = finite("quaternion", quaternion)?;
        let n = (q.iter().map(|c| c * c).sum::<f64>()).sqrt();
        if n < 1e-9 {
            return Err(PyValueError::new_err(
                "quaternion: expected a unit quaternion",
            ));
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
        let max = self.trajectory.vehicle.max_rotor_speed;
        let command = match rotor_speeds {
            Some(measured) if self.motor_time_constant > 0.0 => {
                let measured = finite("rotor_speeds", measured)?;
                let before = RawPlan::held_state(&self.trajectory, t - self.rate_step).rotor_speeds;
                let after = RawPlan::held_state(&self.trajectory, t + self.rate_step).rotor_speeds;
                let rate = std::array::from_fn(|i| (after[i] - before[i]) / (2.0 * self.rate_step));
                motor_command(
                    c.rotor_speeds,
                    rate,
                    measured,
                    self.motor_time_constant,
                    self.motor_bandwidth,
                )
            }
            _ => c.rotor_speeds,
        };
        let mut out = Vec::with_capacity(29);
        out.extend(command.iter().map(|s| s.clamp(-max, max)));
        out.push(c.thrust);
        out.extend_from_slice(&c.moments);
        out.extend_from_slice(&c.attitude);
        out.extend_from_slice(&d.rotor_speeds);
        out.extend_from_slice(&d.angular_velocity);
        out.extend_from_slice(&d.velocity);
        out.extend_from_slice(&d.acceleration);
        out.extend_from_slice(&c.rotor_speeds);
        Ok(out)
    }
}
