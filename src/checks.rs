//! Flyability and sanity checks of a hybrid trajectory.

/// The output format's `checks` block.
#[derive(Clone, Debug, PartialEq)]
pub struct Checks {
    /// rad/s, on a grid of at least 1 kHz.
    pub max_abs_rotor_speed: f64,
    /// `max_abs_rotor_speed <= max_rotor_speed`.
    pub flyable: bool,
    /// rad/s, max |omega|.
    pub max_body_rate: f64,
    /// N, min |F| on the grid away from posture switches.
    pub min_thrust_norm_off_switch: f64,
}
