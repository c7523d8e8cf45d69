//! Degree-7 polynomial segments in the monomial basis (eq. 17) and piecewise trajectories.
//!
//! Coefficients are SI and in local time `tau = t - start`, ascending powers.

use crate::model::mode::Posture;

/// Number of coefficients of a degree-7 polynomial.
pub const NCOEF: usize = 8;

/// Value of `sum c_i x^i` (Horner).
#[inline]
pub(crate) fn horner(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

/// Value of the `k`-th derivative of `sum c_i tau^i` at `tau` (Horner on the derived
/// coefficients). Works for any coefficient count.
pub fn eval_derivative(c: &[f64], k: usize, tau: f64) -> f64 {
    let n = c.len();
    if k >= n {
        return 0.0;
    }
    let mut acc = 0.0;
    for i in (k..n).rev() {
        acc = acc * tau + c[i] * falling(i, k);
    }
    acc
}

/// `i (i-1) ... (i-k+1)`, the factor d^k/dtau^k tau^i = falling(i,k) tau^(i-k).
pub(crate) fn falling(i: usize, k: usize) -> f64 {
    if k > i {
        return 0.0;
    }
    ((i - k + 1)..=i).fold(1.0, |a, j| a * j as f64)
}

/// One translational segment of the trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// s, global start time.
    pub start: f64,
    /// s, T_j > 0.
    pub duration: f64,
    /// Posture flown on this segment.
    pub posture: Posture,
    /// `coeffs[axis][i]`, coefficient of tau^i for axis x, y, z.
    pub coeffs: [[f64; NCOEF]; 3],
}

impl Segment {
    /// The `k`-th derivative of the position at local time `tau`.
    pub fn derivative(&self, k: usize, tau: f64) -> [f64; 3] {
        [
            eval_derivative(&self.coeffs[0], k, tau),
            eval_derivative(&self.coeffs[1], k, tau),
            eval_derivative(&self.coeffs[2], k, tau),
        ]
    }

    /// Snap cost of this segment, `integral_0^T |d^4 sigma / dtau^4|^2 dtau`, exactly.
    pub fn snap_cost(&self) -> f64 {
        let t = self.duration;
        // t^p for p = a + b + 1 in 1..=7 (the same `powi` values as term by term).
        let tp: [f64; 8] = std::array::from_fn(|p| t.powi(p as i32));
        let mut j = 0.0;
        for axis in 0..3 {
            // The snap's coefficients (degree 3).
            let c = &self.coeffs[axis];
            let s: [f64; 4] = std::array::from_fn(|i| c[i + 4] * falling(i + 4, 4));
            for (a, sa) in s.iter().enumerate() {
                for (b, sb) in s.iter().enumerate() {
                    let p = a + b + 1;
                    j += sa * sb * tp[p] / p as f64;
                }
            }
        }
        j
    }
}

/// Index of the segment that owns the global instant `t` (an instant exactly at a waypoint
/// belongs to the segment that starts there; the last waypoint to the last segment), and the
/// local time in it. `knots` are t_0..t_k.
pub fn locate(knots: &[f64], t: f64) -> (usize, f64) {
    let nseg = knots.len() - 1;
    // Largest j with knots[j] <= t, clamped to the last segment.
    let mut j =
        match knots.binary_search_by(|k| k.partial_cmp(&t).unwrap_or(std::cmp::Ordering::Less)) {
            Ok(i) => i,
            Err(i) => i.saturating_sub(1),
        };
    if j >= nseg {
        j = nseg - 1;
    }
    (j, t - knots[j])
}

/// Sample instants of the output format: `i / rate` for `i = 0..floor(end*rate)`, plus the end
/// time when it is not on that grid.
pub fn sample_times(end: f64, rate_hz: f64) -> Vec<f64> {
    let n = (end * rate_hz + 1e-9).floor() as usize;
    let mut t: Vec<f64> = (0..=n)
        .map(|i| i as f64 / rate_hz)
        .filter(|&x| x <= end)
        .collect();
    if (t.last().copied().unwrap_or(-1.0) - end).abs() > 1e-9 {
        t.push(end);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivative_matches_finite_difference() {
        let c = [0.3, -1.0, 2.0, 0.5, -0.25, 0.125, 0.01, -0.02];
        for k in 0..4 {
            let h = 1e-5;
            let fd =
                (eval_derivative(&c, k, 0.7 + h) - eval_derivative(&c, k, 0.7 - h)) / (2.0 * h);
            assert!((fd - eval_derivative(&c, k + 1, 0.7)).abs() < 1e-6);
        }
    }

    #[test]
    fn locate_prefers_starting_segment() {
        let k = [0.0, 1.0, 2.5];
        assert_eq!(locate(&k, 1.0).0, 1);
        assert_eq!(locate(&k, 2.5), (1, 1.5));
        assert_eq!(locate(&k, 0.5).0, 0);
    }

    #[test]
    fn sample_grid_includes_end() {
        let t = sample_times(1.005, 100.0);
        assert_eq!(t.len(), 102);
        assert_eq!(*t.last().unwrap(), 1.005);
        assert_eq!(sample_times(1.0, 100.0).len(), 101);
    }
}
