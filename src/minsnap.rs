//! Fast path of the minimum-snap program (equalities only): unknowns are the free knot
//! derivatives (orders 0..3) of a piecewise degree-7 polynomial, the cost is block-banded
//! and one banded factorisation serves every axis. Used by the translational pass (x, y, z)
//! and by the yaw pass (one axis, with chart resets as knot offsets).

/// Piecewise degree-7 minimum-snap in knot-derivative (Hermite) form.
///
/// Knot `k` carries derivatives of orders 0..=3. Each order is either *fixed* (a value per
/// solve) or *free* (an unknown). Between the left side (end of segment k-1) and the right
/// side (start of segment k) of a knot the derivatives may jump by a known *offset*
/// (right = left + offset; zero for translation, the yaw reset at a chart switch).
/// At the optimum, snap (order 4) is continuous at every knot where some order is free
/// (natural condition of the variational problem).
#[derive(Clone, Debug)]
pub struct KnotSystem {
    // filled in by the implementation
}

impl KnotSystem {
    /// `durations[j]` > 0 for each segment; `fixed[k][d]` tells whether order `d` at knot `k`
    /// is fixed (`durations.len() + 1` knots). Returns `None` when the free unknowns do not
    /// determine a unique optimum (singular reduced Hessian).
    pub fn new(durations: &[f64], fixed: &[[bool; 4]]) -> Option<KnotSystem> {
        let _ = (durations, fixed);
        todo!()
    }

    /// Solves for one axis. `values[k][d]` gives the fixed values (ignored where free),
    /// `offsets[k][d]` the right-minus-left jumps. Returns the left-side derivatives of every
    /// knot (orders 0..3, SI) and the snap cost.
    pub fn solve(&self, values: &[[f64; 4]], offsets: &[[f64; 4]]) -> (Vec<[f64; 4]>, f64) {
        let _ = (values, offsets);
        todo!()
    }
}

/// Monomial coefficients (SI, local time) of the degree-7 polynomial on `[0, duration]` with
/// derivatives `d0` (orders 0..3) at tau = 0 and `d1` at tau = duration.
pub fn hermite_segment(d0: [f64; 4], d1: [f64; 4], duration: f64) -> [f64; 8] {
    let _ = (d0, d1, duration);
    todo!()
}
