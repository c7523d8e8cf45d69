//! Yaw pass (paper section V, second pass): minimum-snap yaw with knots at the waypoints and
//! chart switches and the reset (16) on derivatives 0..3 at each chart switch.

use crate::mode::Chart;

/// One yaw piece, chart-local value, monomial coefficients in local time.
#[derive(Clone, Debug, PartialEq)]
pub struct YawPiece {
    /// s.
    pub start: f64,
    /// s.
    pub duration: f64,
    /// Chart in which the yaw value is expressed.
    pub chart: Chart,
    /// Coefficient of tau^i, SI.
    pub coeffs: [f64; 8],
}
