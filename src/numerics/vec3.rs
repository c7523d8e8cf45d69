//! 3-vectors as `[T; 3]`: the one home of the dot and cross products and the norm, for
//! plain numbers and for truncated Taylor jets ([`super::jet::Jet`]) alike.

use std::ops::{Add, Mul, Sub};

/// The arithmetic the vector formulas need: `f64` and [`super::jet::Jet`].
pub(crate) trait Ring:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self>
{
}

impl<T: Copy + Add<Output = T> + Sub<Output = T> + Mul<Output = T>> Ring for T {}

/// `u . v`.
#[inline]
pub(crate) fn dot<T: Ring>(u: &[T; 3], v: &[T; 3]) -> T {
    u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
}

/// `u x v`.
#[inline]
pub(crate) fn cross<T: Ring>(u: &[T; 3], v: &[T; 3]) -> [T; 3] {
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

/// `|v|`.
#[inline]
pub(crate) fn norm(v: &[f64; 3]) -> f64 {
    dot(v, v).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_is_orthogonal_and_right_handed() {
        let (u, v): ([f64; 3], [f64; 3]) = ([1.0, 2.0, -0.5], [-3.0, 0.25, 4.0]);
        let w = cross(&u, &v);
        assert!(dot(&w, &u).abs() < 1e-12 && dot(&w, &v).abs() < 1e-12);
        assert_eq!(cross(&[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        // |u x v|^2 + (u . v)^2 = |u|^2 |v|^2 (Lagrange).
        let lhs = dot(&w, &w) + dot(&u, &v).powi(2);
        assert!((lhs - (norm(&u) * norm(&v)).powi(2)).abs() < 1e-12 * lhs);
        assert_eq!(norm(&[3.0, 4.0, 12.0]), 13.0);
    }
}
