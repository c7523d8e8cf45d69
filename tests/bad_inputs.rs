//! Bad problem files (`tests/data/bad/`, listed with their expected errors in its
//! `manifest.toml`): every one is refused with the file, the exact key, the line and what was
//! expected; a few through the CLI (exit 2, no output file).

use flipsnap::files::parse_problem_bytes;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bad_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad")
}

/// One manifest entry.
struct Case {
    file: String,
    key: String,
    line: Option<usize>,
    message: String,
}

fn manifest() -> Vec<Case> {
    let text = std::fs::read_to_string(bad_dir().join("manifest.toml")).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    let cases = doc["case"].as_array().expect("[[case]] tables");
    cases
        .iter()
        .map(|c| {
            let s = |k: &str| {
                c[k].as_str()
                    .unwrap_or_else(|| panic!("{k} in {c:?}"))
                    .to_string()
            };
            Case {
                file: s("file"),
                key: s("key"),
                line: c.get("line").map(|l| l.as_integer().unwrap() as usize),
                message: s("message"),
            }
        })
        .collect()
}

/// Longest run of decimal digits in `s`.
fn longest_digit_run(s: &str) -> usize {
    s.split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0)
}

#[test]
fn every_bad_file_gives_its_key_line_and_message() {
    let cases = manifest();
    let mut failures = Vec::new();
    for c in &cases {
        let path = format!("bad/{}", c.file);
        let bytes = std::fs::read(bad_dir().join(&c.file)).unwrap();
        let e = match parse_problem_bytes(&bytes, &path) {
            Ok(_) => {
                failures.push(format!("{}: parsed Ok", c.file));
                continue;
            }
            Err(e) => e,
        };
        let shown = e.to_string();
        let mut fail = |why: String| failures.push(format!("{}: {why}\n  got: {shown}", c.file));
        if e.file != path || !shown.starts_with(&format!("{path}: ")) {
            fail("file not named".into());
        }
        if e.key != c.key {
            fail(format!("key {:?}, expected {:?}", e.key, c.key));
        }
        if e.line != c.line {
            fail(format!("line {:?}, expected {:?}", e.line, c.line));
        }
        if let Some(l) = c.line
            && !shown.contains(&format!("line {l}: "))
        {
            fail("line not shown".into());
        }
        if !e.expected.contains(&c.message) {
            fail(format!("message lacks {:?}", c.message));
        }
        if longest_digit_run(&shown) > 24 {
            fail("a number printed with more than 24 digits".into());
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

#[test]
fn every_bad_file_is_in_the_manifest_once() {
    let listed: Vec<String> = manifest().into_iter().map(|c| c.file).collect();
    let mut on_disk: Vec<String> = std::fs::read_dir(bad_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "manifest.toml")
        .collect();
    on_disk.sort();
    let mut sorted = listed.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), listed.len(), "a file listed twice");
    assert_eq!(sorted, on_disk, "files and manifest differ");
    assert!(listed.len() >= 140, "{} cases", listed.len());
}

#[test]
fn the_cli_refuses_bad_files_with_exit_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for c in manifest()
        .iter()
        .filter(|c| c.file.starts_with("i11-"))
        .step_by(3)
    {
        let input = bad_dir().join(&c.file);
        let out = dir.path().join(format!("{}.json", c.file));
        let o = Command::new(env!("CARGO_BIN_EXE_flipsnap"))
            .args(["solve", input.to_str().unwrap(), "--output"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", c.file);
        assert!(
            err.contains(&input.display().to_string()),
            "{}: {err}",
            c.file
        );
        assert!(err.contains(&format!(": {}: ", c.key)), "{}: {err}", c.file);
        assert!(err.contains(&c.message), "{}: {err}", c.file);
        assert!(!out.exists(), "{}: output written", c.file);
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn the_cli_refuses_too_many_threads_and_too_many_samples() {
    let dir = tempfile::tempdir().unwrap();
    let problem = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/exp1-search.toml");
    let out = dir.path().join("out.json");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_flipsnap"))
            .args(["solve", problem.to_str().unwrap(), "--output"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    // --threads 1000000 used to panic in the runtime and hang
    let o = run(&["--threads", "1000000"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--threads") && err.contains("at most 256"),
        "{err}"
    );
    assert!(!out.exists());
    // --rate within its range, but 100 s x 100 kHz = 1e7 + 1 output samples, one more than
    // a streamed output may have: refused before solving
    let long = dir.path().join("long.toml");
    std::fs::write(
        &long,
        "format = 1\n[timing]\ndurations = [50.0, 50.0]\n[modes]\npostures = [\"+\", \"+\"]\n\
         [[waypoints]]\nposition = [0, 0, 0]\n[[waypoints]]\nposition = [1, 0, 0]\n\
         [[waypoints]]\nposition = [2, 0, 0]\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_flipsnap"))
        .args([
            "solve",
            long.to_str().unwrap(),
            "--rate",
            "100000",
            "--output",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("long.toml: --rate: at most 1e7 output samples (duration x rate + 1):"),
        "{err}"
    );
    assert!(
        err.contains("which at 100000 Hz gives 1e7 samples"),
        "{err}"
    );
    assert!(!out.exists());
    // to stdout (held in memory) the limit is 1e6: 100 s x 20 kHz = 2e6 + 1 samples
    let o = Command::new(env!("CARGO_BIN_EXE_flipsnap"))
        .args(["solve", long.to_str().unwrap(), "--rate", "20000"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("long.toml: --rate: at most 1e6 output samples (duration x rate + 1) for a JSON held in memory"),
        "{err}"
    );
    assert!(err.contains("gives 2e6 samples"), "{err}");
    assert!(o.stdout.is_empty());
    // the same file at the default rate is solved
    let o = Command::new(env!("CARGO_BIN_EXE_flipsnap"))
        .args(["solve", long.to_str().unwrap(), "--output"])
        .arg(&out)
        .output()
        .unwrap();
    assert_ne!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
