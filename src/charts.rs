//! N/S chart intervals from the translational trajectory (guards 13-14 with hysteresis).

use crate::mode::Chart;

/// One chart interval `[start, end]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChartInterval {
    /// s.
    pub start: f64,
    /// s.
    pub end: f64,
    /// Chart used on the interval.
    pub chart: Chart,
}
