//! Helpers shared by the integration-test modules: running the binary, temporary files,
//! the shipped problems, a small deterministic random generator.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `tests/data/`.
pub fn data_dir() -> PathBuf {
    root().join("tests").join("data")
}

/// `problems/`.
pub fn problems_dir() -> PathBuf {
    root().join("problems")
}

/// Every `problems/*.toml`, sorted.
pub fn shipped_problem_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(problems_dir())
        .expect("problems/")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// Runs the `flipsnap` binary built for this test run.
pub fn flipsnap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flipsnap"))
        .args(args)
        .output()
        .expect("run flipsnap")
}

/// The standard error of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// The standard output of a run, as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Writes `text` to `dir/name`; returns the path as a string (for command lines).
pub fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// Reads a JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The tests' deterministic random generator: Marsaglia's xorshift64 (13, 7, 17). The seed
/// must not be 0. One generator for every module, so a failing case is reproduced from its
/// seed alone.
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    /// The next state (uniform on the nonzero `u64`s).
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [0, 1): the top 53 bits of the next state.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }

    /// A vector uniform in the cube [-s, s]^3.
    pub fn vec3(&mut self, s: f64) -> [f64; 3] {
        [self.range(-s, s), self.range(-s, s), self.range(-s, s)]
    }
}

/// The shipped problem `problems/STEM.toml`, read and validated.
pub fn shipped(stem: &str) -> flipsnap::Problem {
    let path = problems_dir().join(format!("{stem}.toml"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    flipsnap::files::problem_toml::parse_problem(&text, &path.display().to_string())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Every shipped problem with its file name, sorted by file.
pub fn shipped_problems() -> Vec<(String, flipsnap::Problem)> {
    shipped_problem_files()
        .into_iter()
        .map(|f| {
            let stem = f.file_stem().unwrap().to_string_lossy().to_string();
            (f.display().to_string(), shipped(&stem))
        })
        .collect()
}

/// Double-double number (`hi + lo`, about 32 significant digits) for the test-side dense
/// reference solves: error-free sums and products (Knuth two-sum, fused multiply-add).
/// Deliberately independent of the library's `numerics::dd`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Dd(pub f64, pub f64);

impl Dd {
    pub fn from(x: f64) -> Dd {
        Dd(x, 0.0)
    }
    pub fn two_sum(a: f64, b: f64) -> Dd {
        let s = a + b;
        let v = s - a;
        Dd(s, (a - (s - v)) + (b - v))
    }
    pub fn add(self, o: Dd) -> Dd {
        let s = Dd::two_sum(self.0, o.0);
        let t = Dd::two_sum(self.1, o.1);
        let r = Dd::two_sum(s.0, s.1 + t.0);
        Dd::two_sum(r.0, r.1 + t.1)
    }
    pub fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    pub fn sub(self, o: Dd) -> Dd {
        self.add(o.neg())
    }
    pub fn mul(self, o: Dd) -> Dd {
        let p = self.0 * o.0;
        let e = self.0.mul_add(o.0, -p);
        Dd::two_sum(p, e + (self.0 * o.1 + self.1 * o.0))
    }
    pub fn div(self, o: Dd) -> Dd {
        let q1 = self.0 / o.0;
        let r = self.sub(o.mul(Dd::from(q1)));
        let q2 = r.0 / o.0;
        let r = r.sub(o.mul(Dd::from(q2)));
        let q3 = r.0 / o.0;
        Dd::two_sum(q1, q2).add(Dd::from(q3))
    }
    pub fn powi(self, e: i32) -> Dd {
        let mut r = Dd::from(1.0);
        for _ in 0..e.unsigned_abs() {
            r = r.mul(self);
        }
        if e < 0 { Dd::from(1.0).div(r) } else { r }
    }
    pub fn abs(self) -> f64 {
        self.0.abs()
    }
}
