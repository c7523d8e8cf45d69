//! Unit quaternions `[w, x, y, z]` (Hamilton convention, body to world): the one home of the
//! quaternion product and of the rotation of a vector.

use super::vec3::Ring;
use std::ops::Neg;

/// Hamilton product `p (x) q`.
#[inline]
pub(crate) fn mul<T: Ring>(p: &[T; 4], q: &[T; 4]) -> [T; 4] {
    let [pw, px, py, pz] = *p;
    let [qw, qx, qy, qz] = *q;
    [
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ]
}

/// Conjugate `[w, -x, -y, -z]` (the inverse of a unit quaternion).
#[inline]
pub(crate) fn conj<T: Copy + Neg<Output = T>>(q: &[T; 4]) -> [T; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `q / |q|`.
pub(crate) fn normalize(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// `R(q) v` for a unit quaternion (body to world), by the rotation matrix of `q`.
pub(crate) fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    [
        (1.0 - 2.0 * (y * y + z * z)) * v[0]
            + 2.0 * (x * y - w * z) * v[1]
            + 2.0 * (x * z + w * y) * v[2],
        2.0 * (x * y + w * z) * v[0]
            + (1.0 - 2.0 * (x * x + z * z)) * v[1]
            + 2.0 * (y * z - w * x) * v[2],
        2.0 * (x * z - w * y) * v[0]
            + 2.0 * (y * z + w * x) * v[1]
            + (1.0 - 2.0 * (x * x + y * y)) * v[2],
    ]
}

/// `R(q)^T v` (world to body).
pub(crate) fn rotate_t(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    rotate(conj(&q), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_matrix_equals_the_sandwich_product() {
        // Cross-check of the two formulas: R(q) v = q (x) (0, v) (x) q*.
        let q = normalize([0.3, -0.5, 0.7, 0.2]);
        let v = [0.4, -1.2, 2.5];
        let p = mul(&mul(&q, &[0.0, v[0], v[1], v[2]]), &conj(&q));
        let r = rotate(q, v);
        for i in 0..3 {
            assert!((p[i + 1] - r[i]).abs() < 1e-14, "{p:?} {r:?}");
        }
        let back = rotate_t(q, r);
        assert!((0..3).all(|i| (back[i] - v[i]).abs() < 1e-14));
        // A quarter turn about z takes x to y.
        let h = 0.5f64.sqrt();
        let y = rotate([h, 0.0, 0.0, h], [1.0, 0.0, 0.0]);
        assert!((y[0]).abs() < 1e-15 && (y[1] - 1.0).abs() < 1e-15);
    }
}
