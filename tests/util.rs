//! Helpers shared by the integration-test modules: running the binary, temporary files,
//! the shipped problems, a small deterministic random generator.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "../src/test_shared.rs"]
mod shared;
pub use shared::{Rng, check_xml, problems_dir, root, shipped_problem_files};

/// `tests/data/`.
pub fn data_dir() -> PathBuf {
    root().join("tests").join("data")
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

/// The shipped problem `problems/STEM.toml`, read and validated.
pub fn shipped(stem: &str) -> flipsnap::Problem {
    let path = problems_dir().join(format!("{stem}.toml"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    flipsnap::files::parse_problem(&text, &path.display().to_string())
        .unwrap_or_else(|e| panic!("{e}"))
}
