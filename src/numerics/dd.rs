//! Double-double numbers (an unevaluated sum `hi + lo`, about 32 significant digits), for the
//! rare linear solves that double precision cannot carry (see `flatness::yaw_program`).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// `hi + lo` with `|lo| <= ulp(hi) / 2`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Dd {
    /// Leading part.
    pub hi: f64,
    /// Trailing part.
    pub lo: f64,
}

impl Dd {
    /// The double `x`.
    pub(crate) fn new(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }
    fn quick(hi: f64, lo: f64) -> Dd {
        let s = hi + lo;
        Dd {
            hi: s,
            lo: lo - (s - hi),
        }
    }
    /// `a * b = p + e` exactly (Dekker's product with Veltkamp's split: no fused multiply-add,
    /// which is a slow library call on targets built without FMA). Inputs with
    /// `|a|, |b| < 2^996` (far beyond the numbers this crate multiplies).
    pub(crate) fn two_prod(a: f64, b: f64) -> (f64, f64) {
        const SPLIT: f64 = 134_217_729.0; // 2^27 + 1
        let p = a * b;
        let split = |x: f64| {
            let c = SPLIT * x;
            let hi = c - (c - x);
            (hi, x - hi)
        };
        let (ah, al) = split(a);
        let (bh, bl) = split(b);
        let e = ((ah * bh - p) + ah * bl + al * bh) + al * bl;
        (p, e)
    }
    fn two_sum(a: f64, b: f64) -> (f64, f64) {
        let s = a + b;
        let v = s - a;
        (s, (a - (s - v)) + (b - v))
    }
}

impl Add for Dd {
    type Output = Dd;
    fn add(self, o: Dd) -> Dd {
        let (s, e) = Dd::two_sum(self.hi, o.hi);
        let (t, f) = Dd::two_sum(self.lo, o.lo);
        let r = Dd::quick(s, e + t);
        Dd::quick(r.hi, r.lo + f)
    }
}

impl Neg for Dd {
    type Output = Dd;
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl Sub for Dd {
    type Output = Dd;
    fn sub(self, o: Dd) -> Dd {
        self + (-o)
    }
}

impl Mul for Dd {
    type Output = Dd;
    fn mul(self, o: Dd) -> Dd {
        let (p, e) = Dd::two_prod(self.hi, o.hi);
        Dd::quick(p, e + (self.hi * o.lo + self.lo * o.hi))
    }
}

impl Div for Dd {
    type Output = Dd;
    fn div(self, o: Dd) -> Dd {
        let q1 = self.hi / o.hi;
        let r = self - o * Dd::new(q1);
        let q2 = r.hi / o.hi;
        let r = r - o * Dd::new(q2);
        let q3 = r.hi / o.hi;
        Dd::quick(q1, q2) + Dd::new(q3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carries_about_32_digits() {
        let third = Dd::new(1.0) / Dd::new(3.0);
        let back = third * Dd::new(3.0) - Dd::new(1.0);
        assert!(back.hi.abs() < 1e-31, "{back:?}");
        // 1 + 1e-20 - 1 survives
        let x = Dd::new(1.0) + Dd::new(1e-20) - Dd::new(1.0);
        assert!((x.hi - 1e-20).abs() < 1e-35, "{x:?}");
        // a product's rounding error is kept
        let a = Dd::new(1.0 + f64::EPSILON);
        let p = a * a - Dd::new(1.0 + 2.0 * f64::EPSILON);
        assert_eq!(p.hi, f64::EPSILON * f64::EPSILON);
        // two_prod is exact (against the fused multiply-add)
        let mut x = 0.7f64;
        for _ in 0..1000 {
            x = (x * 3.9 * (1.0 - x)).max(1e-3);
            let y = 1.0 / (x + 0.1) * 1e3;
            let (p, e) = Dd::two_prod(x, y);
            assert_eq!(p, x * y);
            assert_eq!(e, x.mul_add(y, -p));
        }
    }
}
