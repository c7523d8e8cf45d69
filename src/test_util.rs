//! Helpers of the unit tests (compiled only with `cfg(test)`): those shared with the
//! integration tests (`test_shared.rs`), the shipped problems read through the library, and
//! the test-side double-double type.

#[path = "test_shared.rs"]
mod shared;
pub(crate) use shared::{Rng, check_xml, problems_dir, shipped_problem_files};

/// Uniform in [0, 1) from the shared generator [`Rng`], advancing the bare state `seed` (for
/// tests that thread a `u64` through their helpers).
pub(crate) fn uniform(seed: &mut u64) -> f64 {
    let mut rng = Rng(*seed | 1);
    let x = rng.next();
    *seed = rng.0;
    x
}

/// Every shipped problem (`problems/*.toml`, read and validated) with its file name, sorted by
/// file.
pub(crate) fn shipped_problems() -> Vec<(String, crate::Problem)> {
    shipped_problem_files()
        .into_iter()
        .map(|f| {
            let text =
                std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            let name = f.display().to_string();
            let p = crate::files::parse_problem(&text, &name).unwrap_or_else(|e| panic!("{e}"));
            (name, p)
        })
        .collect()
}

/// Double-double number (`hi + lo`, about 32 significant digits) for the test-side dense
/// reference solves: error-free sums and products (Knuth two-sum, fused multiply-add).
/// Deliberately independent of the library's `numerics::dd`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Dd(pub(crate) f64, pub(crate) f64);

impl Dd {
    pub(crate) fn from(x: f64) -> Dd {
        Dd(x, 0.0)
    }
    pub(crate) fn two_sum(a: f64, b: f64) -> Dd {
        let s = a + b;
        let v = s - a;
        Dd(s, (a - (s - v)) + (b - v))
    }
    pub(crate) fn add(self, o: Dd) -> Dd {
        let s = Dd::two_sum(self.0, o.0);
        let t = Dd::two_sum(self.1, o.1);
        let r = Dd::two_sum(s.0, s.1 + t.0);
        Dd::two_sum(r.0, r.1 + t.1)
    }
    pub(crate) fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    pub(crate) fn sub(self, o: Dd) -> Dd {
        self.add(o.neg())
    }
    pub(crate) fn mul(self, o: Dd) -> Dd {
        let p = self.0 * o.0;
        let e = self.0.mul_add(o.0, -p);
        Dd::two_sum(p, e + (self.0 * o.1 + self.1 * o.0))
    }
    pub(crate) fn div(self, o: Dd) -> Dd {
        let q1 = self.0 / o.0;
        let r = self.sub(o.mul(Dd::from(q1)));
        let q2 = r.0 / o.0;
        let r = r.sub(o.mul(Dd::from(q2)));
        let q3 = r.0 / o.0;
        Dd::two_sum(q1, q2).add(Dd::from(q3))
    }
    pub(crate) fn abs(self) -> f64 {
        self.0.abs()
    }
}
