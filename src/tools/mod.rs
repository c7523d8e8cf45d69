//! Tools around a finished plan: the rigid-body simulator with its tracking controllers
//! (`sim`) and the figures (`plot`).

pub(crate) mod plot;
#[cfg(test)]
mod plot_tests;
pub(crate) mod sim;
#[cfg(test)]
mod sim_tests;

pub use plot::figure_svg;
pub use sim::{
    Command, Controller, Gains, Measured, SimOptions, SimReport, motor_command, se3_command,
    simulate,
};
