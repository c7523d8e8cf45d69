//! The cones of the node programs (nonnegative half-lines for corridor rows and half-space
//! cones, second-order cones of dimension 4 for attitude cones) and the operations of a
//! primal-dual interior-point method on them: Nesterov-Todd scalings, the Jordan product and
//! its inverse, the identity element and the largest step to the boundary.
//!
//! Conventions as in CVXOPT's `coneqp`: `W` is the NT scaling of `(s, z)` (`W z = W^-1 s =
//! lambda`, `W` symmetric); for a second-order cone `W = beta (2 v v^T - J)`,
//! `J = diag(1, -1, -1, -1)`, `v^T J v = 1`, `W^-1 = (2 J v v^T J - J) / beta`.

/// Nesterov-Todd scaling of one cone.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Scaling {
    /// `W = d` (a scalar).
    Lin(f64),
    /// `W = beta (2 v v^T - J)`.
    Soc { beta: f64, v: [f64; 4] },
}

/// `x^T J x = x0^2 - |x1|^2`, as `(x0 - |x1|)(x0 + |x1|)` (no cancellation near the
/// boundary).
fn jdet(x: &[f64]) -> f64 {
    let n = (x[1] * x[1] + x[2] * x[2] + x[3] * x[3]).sqrt();
    (x[0] - n) * (x[0] + n)
}

/// The NT scaling of interior `s`, `z` of one cone (`s.len()` 1 or 4); `None` when either is
/// not strictly inside.
pub(crate) fn nt_scaling(s: &[f64], z: &[f64]) -> Option<Scaling> {
    if s.len() == 1 {
        return (s[0] > 0.0 && z[0] > 0.0).then(|| Scaling::Lin((s[0] / z[0]).sqrt()));
    }
    let (ss, zz) = (jdet(s), jdet(z));
    if !(ss > 0.0 && zz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
        return None;
    }
    let (sq, zq) = (ss.sqrt(), zz.sqrt());
    let sb: [f64; 4] = std::array::from_fn(|i| s[i] / sq);
    let zb: [f64; 4] = std::array::from_fn(|i| z[i] / zq);
    let dot: f64 = (0..4).map(|i| sb[i] * zb[i]).sum();
    let den = (2.0 * (1.0 + dot)).sqrt();
    // w = (s_bar + J z_bar) / den (w^T J w = 1) is the scaling point; W = beta W_bar with
    // W_bar = 2 v v^T - J for v = w^(1/2) (Jordan square root: v o v = w).
    let w = [
        (sb[0] + zb[0]) / den,
        (sb[1] - zb[1]) / den,
        (sb[2] - zb[2]) / den,
        (sb[3] - zb[3]) / den,
    ];
    let v0 = (0.5 * (1.0 + w[0])).sqrt();
    let v = [v0, w[1] / (2.0 * v0), w[2] / (2.0 * v0), w[3] / (2.0 * v0)];
    let beta = (sq / zq).sqrt();
    (beta.is_finite() && v.iter().all(|x| x.is_finite())).then_some(Scaling::Soc { beta, v })
}

impl Scaling {
    /// `x <- W x`.
    pub(super) fn apply(&self, x: &mut [f64]) {
        match *self {
            Scaling::Lin(d) => x[0] *= d,
            Scaling::Soc { beta, v } => {
                let vx: f64 = (0..4).map(|i| v[i] * x[i]).sum();
                x[0] = beta * (2.0 * v[0] * vx - x[0]);
                for i in 1..4 {
                    x[i] = beta * (2.0 * v[i] * vx + x[i]);
                }
            }
        }
    }

    /// `x <- W^-1 x`.
    pub(super) fn apply_inv(&self, x: &mut [f64]) {
        match *self {
            Scaling::Lin(d) => x[0] /= d,
            Scaling::Soc { beta, v } => {
                // J v = (v0, -v1, -v2, -v3)
                let jv = [v[0], -v[1], -v[2], -v[3]];
                let jvx: f64 = (0..4).map(|i| jv[i] * x[i]).sum();
                x[0] = (2.0 * jv[0] * jvx - x[0]) / beta;
                for i in 1..4 {
                    x[i] = (2.0 * jv[i] * jvx + x[i]) / beta;
                }
            }
        }
    }
}

/// Jordan product `x o y` (componentwise for dimension 1).
pub(crate) fn jordan(x: &[f64], y: &[f64], out: &mut [f64]) {
    if x.len() == 1 {
        out[0] = x[0] * y[0];
        return;
    }
    out[0] = (0..4).map(|i| x[i] * y[i]).sum();
    for i in 1..4 {
        out[i] = x[0] * y[i] + y[0] * x[i];
    }
}

/// `u` with `l o u = r` (`l` strictly inside the cone).
pub(crate) fn jordan_inv(l: &[f64], r: &[f64], out: &mut [f64]) {
    if l.len() == 1 {
        out[0] = r[0] / l[0];
        return;
    }
    let l1r1: f64 = (1..4).map(|i| l[i] * r[i]).sum();
    let u0 = (l[0] * r[0] - l1r1) / jdet(l);
    out[0] = u0;
    for i in 1..4 {
        out[i] = (r[i] - u0 * l[i]) / l[0];
    }
}

/// Adds `a e` (`e` the identity element: 1, or (1, 0, 0, 0)).
pub(crate) fn add_identity(x: &mut [f64], a: f64) {
    x[0] += a;
}

/// The smallest eigenvalue of `x` in its cone (`x0 - |x1|` for a second-order cone).
pub(crate) fn min_eig(x: &[f64]) -> f64 {
    if x.len() == 1 {
        return x[0];
    }
    x[0] - (x[1] * x[1] + x[2] * x[2] + x[3] * x[3]).sqrt()
}

/// The largest `alpha >= 0` (up to `f64::INFINITY`) with `x + alpha d` in the cone, for `x`
/// strictly inside.
pub(crate) fn max_step(x: &[f64], d: &[f64]) -> f64 {
    if x.len() == 1 {
        return if d[0] < 0.0 {
            -x[0] / d[0]
        } else {
            f64::INFINITY
        };
    }
    // f(alpha) = a alpha^2 + b alpha + c = (x + alpha d)^T J (x + alpha d), c > 0; the first
    // positive root (the boundary is also where x0 + alpha d0 = 0, inside f = 0's roots).
    let a = jdet(d);
    let b = 2.0 * (x[0] * d[0] - x[1] * d[1] - x[2] * d[2] - x[3] * d[3]);
    let c = jdet(x);
    let mut best = f64::INFINITY;
    if d[0] < 0.0 {
        best = -x[0] / d[0];
    }
    let disc = b * b - 4.0 * a * c;
    if a.abs() <= 1e-300 {
        if b < 0.0 {
            best = best.min(-c / b);
        }
        return best;
    }
    if disc < 0.0 {
        return best;
    }
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    for r in [q / a, if q != 0.0 { c / q } else { f64::INFINITY }] {
        if r > 0.0 {
            best = best.min(r);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `W z = W^-1 s`, `W W^-1 = I`, and the Jordan inverse inverts the product, for points
    /// inside the second-order cone.
    #[test]
    fn nt_scaling_identities() {
        let s = [2.0, 0.3, -1.1, 0.7];
        let z = [1.5, -0.9, 0.2, 0.4];
        let w = nt_scaling(&s, &z).unwrap();
        let mut wz = z;
        w.apply(&mut wz);
        let mut wis = s;
        w.apply_inv(&mut wis);
        for i in 0..4 {
            assert!((wz[i] - wis[i]).abs() < 1e-12, "{wz:?} vs {wis:?}");
        }
        let x = [0.3, -2.0, 1.0, 5.0];
        let mut y = x;
        w.apply(&mut y);
        w.apply_inv(&mut y);
        for i in 0..4 {
            assert!((y[i] - x[i]).abs() < 1e-12);
        }
        let mut p = [0.0; 4];
        jordan(&s, &x, &mut p);
        let mut u = [0.0; 4];
        jordan_inv(&s, &p, &mut u);
        for i in 0..4 {
            assert!((u[i] - x[i]).abs() < 1e-12);
        }
        let lin = nt_scaling(&[4.0], &[1.0]).unwrap();
        let mut one = [1.0];
        lin.apply(&mut one);
        assert_eq!(one[0], 2.0);
    }

    /// The step to the boundary lands on it (smallest eigenvalue zero), a shorter step is
    /// inside.
    #[test]
    fn max_step_reaches_the_boundary() {
        let x = [2.0, 0.3, -1.1, 0.7];
        for d in [
            [-1.0, 0.5, 0.2, 0.0],
            [0.5, 3.0, 0.0, -1.0],
            [0.0, 0.0, 2.0, 0.0],
        ] {
            let a = max_step(&x, &d);
            assert!(a.is_finite() && a > 0.0);
            let at: Vec<f64> = (0..4).map(|i| x[i] + a * d[i]).collect();
            assert!(min_eig(&at).abs() < 1e-12, "{at:?}");
            let inside: Vec<f64> = (0..4).map(|i| x[i] + 0.99 * a * d[i]).collect();
            assert!(min_eig(&inside) > 0.0);
        }
        assert_eq!(max_step(&x, &[1.0, 0.0, 0.0, 0.0]), f64::INFINITY);
        assert_eq!(max_step(&[1.0], &[-2.0]), 0.5);
    }
}
