//! Helpers shared by the integration-test modules: running the binary, temporary files,
//! the shipped problems, a small deterministic random generator.

#![allow(dead_code)]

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
