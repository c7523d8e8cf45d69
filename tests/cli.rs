//! End-to-end tests of the `flipsnap` binary: exit statuses, outputs, and one test per flag of
//! every subcommand that observes the flag's effect (so that dropping a flag's handling fails
//! a test). The figures' and the simulator's own checks live in `plot.rs` and `sim.rs`.

use crate::util::check_xml;
use crate::util::{flipsnap, json, stderr, stdout, write};
use std::path::{Path, PathBuf};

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

/// Solves a small climbing problem (fixed postures) to `dir/climb.json`.
fn solved(dir: &Path) -> String {
    let toml = "format = 1\nname = \"climb\"\n[timing]\nnominal_speed = 1.5\n\
                [[waypoints]]\nposition = [0.0, 0.0, 0.0]\n[[waypoints]]\nposition = [0.0, 2.0, 1.0]\n\
                [[waypoints]]\nposition = [1.0, 3.0, 1.5]\n[modes]\npostures = [\"+\", \"+\"]\n";
    let p = write(dir, "climb.toml", toml);
    let out = dir.join("climb.json");
    let o = flipsnap(&["solve", &p, "--output", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    out.display().to_string()
}

/// The shipped `problems/exp1-search.toml` (four sequences, branch-and-bound needs more
/// than one node).
fn exp1_search() -> String {
    crate::util::problems_dir()
        .join("exp1-search.toml")
        .display()
        .to_string()
}

/// Runs `flipsnap batch FILES --output-dir DIR/out EXTRA...`; returns the output folder and
/// the run.
fn batch(dir: &Path, files: &[&str], extra: &[&str]) -> (PathBuf, std::process::Output) {
    let out = dir.join("out");
    let mut args = vec!["batch"];
    args.extend_from_slice(files);
    args.extend_from_slice(&["--output-dir", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let o = flipsnap(&args);
    (out, o)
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
    assert!(stdout(&o).contains("climb"));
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

// ---------------------------------------------------------------------------------------
// `flipsnap solve`: one test per flag.

#[test]
fn solve_output_writes_the_file_and_nothing_to_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let out = dir.path().join("c.json");
    let o = flipsnap(&["solve", &p, "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    assert_eq!(json(&out)["status"], "optimal");
    // Without it, the same JSON (up to the wall-clock time) goes to stdout.
    let o = flipsnap(&["solve", &p]);
    let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mut file = json(&out);
    v["search"]["seconds"] = serde_json::Value::Null;
    file["search"]["seconds"] = serde_json::Value::Null;
    assert_eq!(v, file);
}

#[test]
fn solve_search_exhaustive_solves_every_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "s.toml",
        &problem("[modes]\nsearch = \"branch-and-bound\""),
    );
    let o = flipsnap(&["solve", &p, "--search", "exhaustive"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["search"]["method"], "exhaustive");
    assert_eq!(v["search"]["qp_solves"], v["search"]["sequences"]);
    assert_eq!(v["search"]["sequences"], 4);
}

#[test]
fn solve_rate_sets_the_sample_rate() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let samples = |rate: &str| {
        let o = flipsnap(&["solve", &p, "--rate", rate]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let t: Vec<f64> = v["samples"]["t"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        (
            v["samples"]["rate_hz"].as_f64().unwrap(),
            t[1] - t[0],
            t.len(),
        )
    };
    let (r10, dt10, n10) = samples("10");
    let (r40, dt40, n40) = samples("40");
    assert_eq!((r10, r40), (10.0, 40.0));
    assert!(
        (dt10 - 0.1).abs() < 1e-12 && (dt40 - 0.025).abs() < 1e-12,
        "{dt10} {dt40}"
    );
    assert!(n40 > 3 * n10, "{n10} {n40}");
}

#[test]
fn solve_threads_sets_the_search_workers() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "s.toml",
        &problem("[modes]\nsearch = \"branch-and-bound\""),
    );
    let mut answers = Vec::new();
    for n in ["1", "7"] {
        let o = flipsnap(&["solve", &p, "--threads", n]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!(", {n} thread(s))")),
            "{}",
            stderr(&o)
        );
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["search"]["seconds"] = serde_json::Value::Null;
        answers.push(v);
    }
    assert_eq!(
        answers[0], answers[1],
        "the answer does not depend on --threads"
    );
}

#[test]
fn solve_plot_draws_the_figure() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let fig = dir.path().join("c.svg");
    let o = flipsnap(&["solve", &p, "--plot", fig.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert_eq!(check_xml(&svg).unwrap()[0], "svg");
    assert!(svg.contains("flipsnap: climb"));
    // No trajectory, no figure (and a note on stderr).
    let none = write(
        dir.path(),
        "none.toml",
        &problem("[modes]\nstart = \"+\"\nend = \"-\"\nmax_switches = 0"),
    );
    let nofig = dir.path().join("none.svg");
    let o = flipsnap(&["solve", &none, "--plot", nofig.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!nofig.exists() && stderr(&o).contains("no figure drawn"));
}

#[test]
fn solve_node_limit_stops_the_search() {
    let p = exp1_search();
    let full = flipsnap(&["solve", &p, "--rate", "1"]);
    let full: serde_json::Value = serde_json::from_slice(&full.stdout).unwrap();
    assert_eq!(full["status"], "optimal");
    assert!(
        full["search"]["nodes"].as_u64().unwrap() > 1,
        "{}",
        full["search"]
    );
    let o = flipsnap(&["solve", &p, "--rate", "1", "--node-limit", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "limit_reached", "{}", v["message"]);
    assert!(v["search"]["nodes"].as_u64() < full["search"]["nodes"].as_u64());
    assert!(v["message"].as_str().unwrap().contains("limit"));
    // A flyable incumbent within the proven gap of the optimum.
    let (cost, opt) = (v["cost"].as_f64().unwrap(), full["cost"].as_f64().unwrap());
    let lb = v["search"]["lower_bound"].as_f64().unwrap();
    assert!(
        lb <= opt * (1.0 + 1e-9) && cost >= opt * (1.0 - 1e-9),
        "{lb} {opt} {cost}"
    );
}

#[test]
fn solve_time_limit_stops_the_search() {
    let p = exp1_search();
    // A nanosecond has passed by the first node solve, which the deadline interrupts: the
    // search stops with no flyable sequence, which the plan reports as `error` (exit 1).
    let o = flipsnap(&["solve", &p, "--rate", "1", "--time-limit", "1e-9"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "error", "{}", v["message"]);
    let m = v["message"].as_str().unwrap();
    assert!(
        m.contains("search limit reached before any flyable sequence"),
        "{m}"
    );
    for bad in ["0", "-1", "inf", "soon"] {
        let o = flipsnap(&["solve", &p, &format!("--time-limit={bad}")]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(stderr(&o).contains("--time-limit"), "{}", stderr(&o));
    }
}

/// The time limit covers the output: at 100 kHz the 6.9 s trajectory of `exp1-search` has
/// 687,023 samples (about 950 MB of JSON), whose reserve (`reserved_seconds`: over 10 s)
/// exceeds a 2 s limit, so the search gets no time and the run writes the short document of
/// status `error` (exit 1) instead of searching and then spending seconds on the samples.
/// With a generous limit the same search is optimal and nothing is reserved visibly.
#[test]
fn solve_time_limit_reserves_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let p = exp1_search();
    let out = dir.path().join("out.json");
    let o = flipsnap(&[
        "solve",
        &p,
        "--rate",
        "100000",
        "--time-limit",
        "2",
        "-o",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let note = err
        .lines()
        .find(|l| l.contains("reserved"))
        .unwrap_or_else(|| panic!("{err}"));
    // "flipsnap: --time-limit 2 s: R s reserved for ..., the search had S s"
    let num = |after: &str| -> f64 {
        let rest = &note[note.find(after).unwrap() + after.len()..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    assert!(num("--time-limit 2 s: ") > 2.0, "{note}");
    assert_eq!(num("the search had "), 0.0, "{note}");
    let v = json(&out);
    assert_eq!(v["status"], "error", "{}", v["message"]);
    assert!(v.get("samples").is_none());
    assert!(std::fs::metadata(&out).unwrap().len() < 100_000);
    // A limit far above the reserve: the search runs as without a limit, no note.
    let o = flipsnap(&[
        "solve",
        &p,
        "--rate",
        "1",
        "--time-limit",
        "1000",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("reserved"), "{}", stderr(&o));
    assert_eq!(json(&out)["status"], "optimal");
}

// ---------------------------------------------------------------------------------------
// `flipsnap batch`: one test per flag.

#[test]
fn batch_search_and_rate_apply_to_every_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "s.toml",
        &problem("[modes]\nsearch = \"branch-and-bound\""),
    );
    let (out, o) = batch(
        dir.path(),
        &[&p],
        &["--search", "exhaustive", "--rate", "20"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&out.join("s.json"));
    assert_eq!(v["search"]["method"], "exhaustive");
    assert_eq!(v["samples"]["rate_hz"], 20.0);
    let (out, _) = batch(dir.path(), &[&p], &[]);
    let v = json(&out.join("s.json"));
    assert_eq!(v["search"]["method"], "branch-and-bound");
    assert_eq!(v["samples"]["rate_hz"], 100.0);
}

#[test]
fn batch_jobs_sets_the_problems_solved_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    for jobs in ["1", "7"] {
        let (_, o) = batch(dir.path(), &[&p], &["--jobs", jobs]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("1 problems ({jobs} at once)")),
            "{}",
            stderr(&o)
        );
    }
}

#[test]
fn batch_plots_draws_one_figure_per_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let none = write(
        dir.path(),
        "none.toml",
        &problem("[modes]\nstart = \"+\"\nend = \"-\"\nmax_switches = 0"),
    );
    let (out, o) = batch(dir.path(), &[&p, &none], &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!out.join("c.svg").exists());
    let (out, o) = batch(dir.path(), &[&p, &none], &["--plots"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let svg = std::fs::read_to_string(out.join("c.svg")).unwrap();
    assert_eq!(check_xml(&svg).unwrap()[0], "svg");
    assert!(!out.join("none.svg").exists(), "no trajectory, no figure");
}

#[test]
fn batch_table_prints_the_summary_table() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let (_, o) = batch(dir.path(), &[&p], &[]);
    assert!(o.stdout.is_empty(), "{}", stdout(&o));
    let (_, o) = batch(dir.path(), &[&p], &["--table"]);
    let table = stdout(&o);
    let row = table
        .lines()
        .find(|l| l.starts_with("climb"))
        .expect(&table);
    assert!(row.contains("optimal") && row.contains("++"), "{table}");
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("problem") && l.contains("qp_solves"))
    );
}

#[test]
fn batch_node_and_time_limits_stop_every_search() {
    let dir = tempfile::tempdir().unwrap();
    let p = exp1_search();
    let status = |extra: &[&str]| {
        let (out, o) = batch(dir.path(), &[&p], &[&["--rate", "1"], extra].concat());
        let code = if extra.contains(&"--time-limit") {
            1
        } else {
            0
        };
        assert_eq!(o.status.code(), Some(code), "{extra:?}: {}", stderr(&o));
        let v = json(&out.join("exp1-search.json"));
        let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
        let row = csv.lines().nth(1).unwrap().to_string();
        (v["status"].as_str().unwrap().to_string(), row)
    };
    assert_eq!(status(&[]).0, "optimal");
    // The node limit stops after the root with the incumbent program's flyable sequence;
    // a nanosecond interrupts the first node solve: no trajectory (`error`, exit 1).
    for (extra, want) in [
        (["--node-limit", "1"], "limit_reached"),
        (["--time-limit", "1e-9"], "error"),
    ] {
        let (s, row) = status(&extra);
        assert_eq!(s, want, "{extra:?}");
        assert!(row.contains(&format!(",{want},")), "{extra:?}: {row}");
    }
}

#[test]
fn batch_output_dir_is_created_and_holds_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "c.toml",
        &problem("[modes]\npostures = [\"+\", \"+\"]"),
    );
    let out = dir.path().join("a").join("b");
    let o = flipsnap(&["batch", &p, "--output-dir", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    assert_eq!(names, ["c.json", "summary.csv"]);
}

// ---------------------------------------------------------------------------------------
// `flipsnap bench`: one test per flag.

#[test]
fn bench_output_repeats_and_threads() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "b.toml",
        &problem("[modes]\nsearch = \"branch-and-bound\""),
    );
    // Without --output the report goes to stdout; defaults: 5 repeats, 1 thread.
    let o = flipsnap(&["bench", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("Searches on 1 thread(s); medians of 5 run(s)."),
        "{}",
        stdout(&o)
    );
    let report = dir.path().join("r.md");
    let o = flipsnap(&[
        "bench",
        &p,
        "--output",
        report.to_str().unwrap(),
        "--repeats",
        "2",
        "--threads",
        "7",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    let md = std::fs::read_to_string(&report).unwrap();
    assert!(
        md.contains("Searches on 7 thread(s); medians of 2 run(s)."),
        "{md}"
    );
    for bad in ["0", "1001", "x"] {
        let o = flipsnap(&["bench", &p, "--repeats", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
}

// ---------------------------------------------------------------------------------------
// `flipsnap plot` (moved from plot.rs).

#[test]
fn plot_writes_a_well_formed_svg() {
    let dir = tempfile::tempdir().unwrap();
    let toml = "format = 1\nname = \"climb\"\n[timing]\nnominal_speed = 1.5\n\
                [[waypoints]]\nposition = [0.0, 0.0, 0.0]\n[[waypoints]]\nposition = [0.0, 2.0, 1.0]\n\
                [[waypoints]]\nposition = [1.0, 3.0, 1.5]\n[modes]\npostures = [\"+\", \"+\"]\n";
    let p = dir.path().join("climb.toml");
    std::fs::write(&p, toml).unwrap();
    let out = dir.path().join("climb.json");
    let o = flipsnap(&[
        "solve",
        p.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let fig = dir.path().join("fig.svg");
    let o = flipsnap(&[
        "plot",
        out.to_str().unwrap(),
        "--output",
        fig.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&fig).unwrap();
    let names = check_xml(&svg).unwrap();
    assert_eq!(names[0], "svg");
    assert!(svg.contains("flipsnap: climb"));
    assert!(svg.contains("chart N") && svg.contains("posture +") && !svg.contains("posture -"));
    // No temporary file left next to it.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
}

#[test]
fn plot_bad_inputs_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let fig = dir.path().join("fig.svg");
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"format": 1, "status": "not_flyable", "message": "too fast"}"#,
    )
    .unwrap();
    let missing = dir.path().join("missing.json");
    for (file, key) in [(&bad, "status"), (&missing, "missing.json")] {
        let o = flipsnap(&[
            "plot",
            file.to_str().unwrap(),
            "--output",
            fig.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        let err = stderr(&o);
        assert!(
            err.contains(file.to_str().unwrap()) && err.contains(key),
            "{err}"
        );
        assert!(!fig.exists());
    }
    let o = flipsnap(&["plot", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "--output is required");
}

// ---------------------------------------------------------------------------------------
// `flipsnap simulate` (moved from sim.rs).

#[test]
fn simulate_reports_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = solved(dir.path());
    let o = flipsnap(&["simulate", &out]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("position error") && text.contains("se3"),
        "{text}"
    );
    for ctl in ["se3", "feedforward"] {
        let o = flipsnap(&[
            "simulate",
            &out,
            "--json",
            "--controller",
            ctl,
            "--rate",
            "400",
        ]);
        assert_eq!(o.status.code(), Some(0));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["controller"], ctl);
        assert_eq!(v["rate_hz"], 400.0);
        assert!(v["rms_position_error"].as_f64().unwrap() < 1e-3, "{v}");
        assert_eq!(v["rotor_limit_exceeded"], false);
    }
    let o = flipsnap(&["simulate", &out, "--json", "--offset", "0.1,0,-0.1"]);
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        (v["max_position_error"].as_f64().unwrap() - 0.02f64.sqrt()).abs() < 0.02,
        "{v}"
    );
}

#[test]
fn simulate_bad_inputs_exit_2_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let missing = dir.path().join("nope.json").display().to_string();
    let cases = [
        (missing.clone(), "nope.json"),
        (write("garbage.json", "{ not json"), "not valid JSON"),
        (
            write(
                "nosegs.json",
                r#"{"format": 1, "status": "optimal", "gravity": 9.81}"#,
            ),
            "vehicle",
        ),
        (
            write(
                "infeasible.json",
                r#"{"format": 1, "status": "infeasible", "message": "no way"}"#,
            ),
            "status",
        ),
    ];
    for (file, key) in &cases {
        let o = flipsnap(&["simulate", file]);
        assert_eq!(o.status.code(), Some(2), "{file}");
        let err = stderr(&o);
        assert!(
            err.contains(file.as_str()) && err.contains(key),
            "{file}: {err}"
        );
    }
    let o = flipsnap(&["simulate", &missing, "--rate", "0"]);
    assert_eq!(o.status.code(), Some(2));
    let o = flipsnap(&["simulate", &missing, "--controller", "pid"]);
    assert_eq!(o.status.code(), Some(2));
    let o = flipsnap(&["simulate", &missing, "--offset", "1,2"]);
    assert_eq!(o.status.code(), Some(2));
}
