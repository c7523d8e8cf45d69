//! End-to-end tests of the `flipsnap` binary: exit statuses, outputs, batch and bench.

use std::path::Path;
use std::process::{Command, Output};

fn flipsnap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flipsnap"))
        .args(args)
        .output()
        .expect("run flipsnap")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// A small climbing problem; `modes` is inserted verbatim.
fn problem(modes: &str) -> String {
    format!(
        r#"format = 1
name = "climb"
[timing]
nominal_speed = 2.0
[[waypoints]]
position = [0.0, 0.0, 0.0]
[[waypoints]]
position = [0.0, 2.0, 1.0]
[[waypoints]]
position = [0.0, 4.0, 1.5]
{modes}
"#
    )
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn solve_writes_optimal_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "climb.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let out = dir.path().join("out.json");
    let o = flipsnap(&[
        "solve",
        &p,
        "--output",
        out.to_str().unwrap(),
        "--rate",
        "50",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&out);
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["postures"], serde_json::json!(["+", "+"]));
    assert_eq!(v["search"]["method"], "fixed");
    assert_eq!(v["samples"]["rate_hz"], 50.0);
    let n = v["samples"]["t"].as_array().unwrap().len();
    for key in ["position", "quaternion", "rotor_speeds", "mode", "thrust"] {
        assert_eq!(v["samples"][key].as_array().unwrap().len(), n, "{key}");
    }
    assert!(stderr(&o).contains("climb: optimal"), "{}", stderr(&o));
}

#[test]
fn solve_to_stdout_and_search_override() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "s.toml",
        &problem("[modes]\nsearch = \"exhaustive\"\nstart = \"+\""),
    );
    let o = flipsnap(&["solve", &p, "--search", "branch-and-bound"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["search"]["method"], "branch-and-bound");
    assert_eq!(v["search"]["sequences"], 2);
}

#[test]
fn invalid_files_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "unknown.toml",
            problem("[modes]\npostures = [\"+\", \"+\"]\nbogus = 1"),
            "bogus",
        ),
        (
            "count.toml",
            problem("[modes]\npostures = [\"+\"]"),
            "postures",
        ),
        (
            "both.toml",
            problem("[modes]\npostures = [\"+\", \"+\"]\nsearch = \"exhaustive\""),
            "search",
        ),
        (
            "syntax.toml",
            "format = 1\n[timing\n".to_string(),
            "syntax.toml",
        ),
    ];
    for (name, text, key) in cases {
        let p = write(dir.path(), name, &text);
        let out = dir.path().join(format!("{name}.json"));
        let o = flipsnap(&["solve", &p, "--output", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(name) && e.contains(key), "{name}: {e}");
        assert!(!out.exists(), "{name}: output written");
    }
    // Missing file, bad option values, and --search with fixed postures.
    let o = flipsnap(&["solve", "/nonexistent/x.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/x.toml"));
    let fixed = write(
        dir.path(),
        "fixed.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    for args in [
        vec!["solve", fixed.as_str(), "--rate", "0"],
        vec!["solve", fixed.as_str(), "--rate", "nan"],
        vec!["solve", fixed.as_str(), "--search", "greedy"],
        vec!["solve", fixed.as_str(), "--search", "exhaustive"],
    ] {
        let o = flipsnap(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn infeasible_problem_exits_1_with_json() {
    let dir = tempfile::tempdir().unwrap();
    // start + and end - with no switch allowed: no sequence at all.
    let p = write(
        dir.path(),
        "none.toml",
        &problem("[modes]\nstart = \"+\"\nend = \"-\"\nmax_switches = 0"),
    );
    let out = dir.path().join("none.json");
    let o = flipsnap(&["solve", &p, "--output", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v = json(&out);
    assert_eq!(v["status"], "infeasible");
    assert!(v.get("samples").is_none());
}

#[test]
fn batch_good_and_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir_all(input.join("sub")).unwrap();
    write(
        &input,
        "a.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    write(
        &input.join("sub"),
        "b.toml",
        &problem("[modes]\nsearch = \"exhaustive\"\nstart = \"+\""),
    );
    write(
        &input,
        "bad.toml",
        &problem("[modes]\npostures = [\"x\", \"+\"]"),
    );
    write(&input, "notes.txt", "not a problem");
    let out = dir.path().join("out");
    let o = flipsnap(&[
        "batch",
        input.to_str().unwrap(),
        "--output-dir",
        out.to_str().unwrap(),
        "--jobs",
        "2",
        "--table",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(out.join("a.json").exists() && out.join("b.json").exists());
    assert!(!out.join("bad.json").exists());
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "name,status,postures,cost,sequences,qp_solves,seconds,message"
    );
    assert_eq!(lines.len(), 4, "{csv}");
    let row = |name: &str| {
        lines
            .iter()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name}: {csv}"))
            .to_string()
    };
    assert!(row("bad,").contains(",invalid,"), "{csv}");
    assert!(row("bad,").contains("postures"), "{csv}");
    assert!(row("climb").contains(",optimal,"), "{csv}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("climb"));
}

#[test]
fn bench_reports_search_equal_to_exhaustive() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "b.toml",
        &problem(
            "[modes]\nsearch = \"branch-and-bound\"\n[bench]\nsequences = [[\"+\", \"+\"], [\"+\", \"-\"]]",
        ),
    );
    let report = dir.path().join("r.md");
    let o = flipsnap(&[
        "bench",
        &p,
        "--output",
        report.to_str().unwrap(),
        "--repeats",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let md = std::fs::read_to_string(&report).unwrap();
    let bnb = md
        .lines()
        .find(|l| l.starts_with("| branch-and-bound"))
        .unwrap();
    assert!(bnb.contains("| yes |"), "{md}");
    assert!(md.lines().any(|l| l.starts_with("| fixed ++")), "{md}");
    assert!(md.lines().any(|l| l.starts_with("| exhaustive")), "{md}");
}

#[test]
fn batch_exit_status_without_invalid_files() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir_all(&input).unwrap();
    write(
        &input,
        "ok.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    // No allowed sequence: an `infeasible` answer, not a failure of the batch.
    write(
        &input,
        "none.toml",
        &problem("[modes]\nstart = \"+\"\nend = \"-\"\nmax_switches = 0"),
    );
    let out = dir.path().join("out");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    let plain = flipsnap(&["batch", i, "--output-dir", o]);
    assert_eq!(plain.status.code(), Some(0), "{}", stderr(&plain));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        csv.lines().any(|l| l.starts_with("climb,infeasible,")),
        "{csv}"
    );
    assert!(out.join("none.json").exists());
    let strict = flipsnap(&["batch", i, "--output-dir", o, "--strict"]);
    assert_eq!(strict.status.code(), Some(1), "{}", stderr(&strict));
}
