//! Full state and inputs from the flat outputs: attitude (eqs. 8-12), body rates and
//! accelerations, thrust, moments (eq. 2) and signed rotor speeds (eq. 3, errata 2).

use crate::mode::Mode;

/// Everything the output format samples at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// s.
    pub t: f64,
    /// Hybrid mode.
    pub mode: Mode,
    /// m.
    pub position: [f64; 3],
    /// m/s.
    pub velocity: [f64; 3],
    /// m/s^2.
    pub acceleration: [f64; 3],
    /// m/s^3.
    pub jerk: [f64; 3],
    /// m/s^4.
    pub snap: [f64; 3],
    /// rad, chart-local.
    pub yaw: f64,
    /// [w, x, y, z], Hamilton, body to world.
    pub quaternion: [f64; 4],
    /// rad/s, body frame.
    pub angular_velocity: [f64; 3],
    /// rad/s^2, body frame.
    pub angular_acceleration: [f64; 3],
    /// N, signed net thrust f.
    pub thrust: f64,
    /// N m, body moments.
    pub moments: [f64; 3],
    /// rad/s, signed rotor speeds.
    pub rotor_speeds: [f64; 4],
}
