//! `flipsnap batch --shard K/N`, `--merge OUT_DIR`, `--resume` on the shipped problems:
//! sharded runs merge to the unsharded summary, a missing shard is named, a resumed run
//! re-plans exactly the problems whose JSON is gone or whose input changed.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn flipsnap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flipsnap"))
        .args(args)
        .output()
        .expect("run flipsnap")
}

fn problems() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/problems").to_string()
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// summary.csv with the `seconds` column (7th) blanked; messages may hold commas, so only
/// the first six fields are split off.
fn without_seconds(text: &str) -> String {
    text.lines()
        .map(|l| {
            let mut parts = l.splitn(8, ',');
            let head: Vec<&str> = parts.by_ref().take(6).collect();
            let _seconds = parts.next();
            format!("{},0,{}", head.join(","), parts.next().unwrap_or(""))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn read(p: PathBuf) -> String {
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn unsharded(dir: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "batch".to_string(),
        problems(),
        "--output-dir".into(),
        s(dir),
    ];
    args.extend(extra.iter().map(|a| a.to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = flipsnap(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    read(dir.join("summary.csv"))
}

/// Three shards started together into one folder (a job array on one machine).
fn sharded(dir: &Path) {
    let children: Vec<_> = (0..3)
        .map(|k| {
            Command::new(env!("CARGO_BIN_EXE_flipsnap"))
                .args(["batch", &problems(), "--output-dir", &s(dir)])
                .args(["--shard", &format!("{k}/3"), "--jobs", "1"])
                .output()
        })
        .collect();
    for c in children {
        let o = c.expect("run shard");
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn three_shards_merge_to_the_unsharded_summary() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let whole = unsharded(a.path(), &[]);
    sharded(b.path());
    assert!(!b.path().join("summary.csv").exists());
    // Every shard has its own rows: together, each problem once.
    let rows: usize = (0..3)
        .map(|k| {
            read(b.path().join(format!("summary-{k}-of-3.csv")))
                .lines()
                .count()
                - 1
        })
        .sum();
    assert_eq!(rows, whole.lines().count() - 1);
    let o = flipsnap(&["batch", "--merge", &s(b.path())]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let merged = read(b.path().join("summary.csv"));
    assert_eq!(without_seconds(&merged), without_seconds(&whole));
    assert_ne!(
        without_seconds(&whole),
        whole,
        "the seconds column was blanked"
    );
    // And the same JSON files, seconds aside.
    for entry in std::fs::read_dir(a.path()).unwrap() {
        let name = entry.unwrap().file_name();
        if name.to_string_lossy().ends_with(".json") {
            let mut x: serde_json::Value =
                serde_json::from_str(&read(a.path().join(&name))).unwrap();
            let mut y: serde_json::Value =
                serde_json::from_str(&read(b.path().join(&name))).unwrap();
            x["search"]["seconds"] = 0.into();
            y["search"]["seconds"] = 0.into();
            assert_eq!(x, y, "{name:?}");
        }
    }
}

#[test]
fn merge_with_a_shard_missing_names_its_problems() {
    let dir = tempfile::tempdir().unwrap();
    sharded(dir.path());
    let manifest = read(dir.path().join("manifest-of-3.csv"));
    let shard1: Vec<String> = manifest
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some("1"))
        .map(|l| l.split(',').nth(2).unwrap().to_string())
        .collect();
    assert!(!shard1.is_empty());
    std::fs::remove_file(dir.path().join("summary-1-of-3.csv")).unwrap();
    let o = flipsnap(&["batch", "--merge", &s(dir.path())]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    for stem in &shard1 {
        assert!(err.contains(stem.as_str()), "{stem} not named in: {err}");
    }
    // Problems of the shards present are not named missing.
    let shard0 = manifest.lines().nth(1).unwrap().split(',').nth(2).unwrap();
    assert!(!err.contains(&format!("{shard0} (shard")), "{err}");
    assert!(!dir.path().join("summary.csv").exists());
}

#[test]
fn merge_refuses_duplicated_problems() {
    let dir = tempfile::tempdir().unwrap();
    sharded(dir.path());
    // A second array of another size into the same folder duplicates every problem.
    let o = flipsnap(&[
        "batch",
        &problems(),
        "--output-dir",
        &s(dir.path()),
        "--shard",
        "0/2",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let o = flipsnap(&["batch", "--merge", &s(dir.path())]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("duplicated") && err.contains("summary-0-of-2.csv"),
        "{err}"
    );
    // A shard summary with a row too many names it.
    std::fs::remove_file(dir.path().join("summary-0-of-2.csv")).unwrap();
    let p = dir.path().join("summary-2-of-3.csv");
    let text = read(p.clone());
    let extra = text.lines().nth(1).unwrap().to_string();
    std::fs::write(&p, format!("{text}{extra}\n")).unwrap();
    let o = flipsnap(&["batch", "--merge", &s(dir.path())]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    let name = extra.split(',').next().unwrap();
    assert!(
        err.contains("duplicated problems") && err.contains(name),
        "{err}"
    );
}

#[test]
fn resume_replans_exactly_the_problems_without_json() {
    let dir = tempfile::tempdir().unwrap();
    let first = unsharded(dir.path(), &["--resume"]);
    let jsons = |d: &Path| -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .filter(|n| n.ends_with(".json"))
            .map(|n| (n.clone(), read(d.join(&n))))
            .collect();
        v.sort();
        v
    };
    let before = jsons(dir.path());
    std::fs::remove_file(dir.path().join("exp3-window.json")).unwrap();
    let o = flipsnap(&[
        "batch",
        &problems(),
        "--output-dir",
        &s(dir.path()),
        "--resume",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let err = String::from_utf8_lossy(&o.stderr);
    let n = before.len();
    assert!(
        err.contains(&format!("{} problem(s) up to date, 1 planned", n - 1)),
        "{err}"
    );
    let after = jsons(dir.path());
    assert_eq!(after.len(), n);
    for ((name, a), (_, b)) in before.iter().zip(&after) {
        if name == "exp3-window.json" {
            // Re-planned: the same answer, a new wall-clock time.
            let mut x: serde_json::Value = serde_json::from_str(a).unwrap();
            let mut y: serde_json::Value = serde_json::from_str(b).unwrap();
            x["search"]["seconds"] = 0.into();
            y["search"]["seconds"] = 0.into();
            assert_eq!(x, y);
        } else {
            // Not re-planned: byte for byte the first run's file (its seconds included).
            assert_eq!(a, b, "{name} was rewritten");
        }
    }
    assert_eq!(
        without_seconds(&read(dir.path().join("summary.csv"))),
        without_seconds(&first)
    );
}

#[test]
fn resume_replans_a_changed_input_file() {
    let dir = tempfile::tempdir().unwrap();
    let src = tempfile::tempdir().unwrap();
    let file = src.path().join("p.toml");
    let text = read(PathBuf::from(problems()).join("exp3-window.toml"));
    std::fs::write(&file, &text).unwrap();
    let run = || {
        let o = flipsnap(&[
            "batch",
            &s(&file),
            "--output-dir",
            &s(dir.path()),
            "--resume",
        ]);
        assert_eq!(o.status.code(), Some(0));
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    assert!(run().contains("0 problem(s) up to date, 1 planned"));
    assert!(run().contains("1 problem(s) up to date, 0 planned"));
    std::fs::write(
        &file,
        text.replace("nominal_speed", "# changed\nnominal_speed"),
    )
    .unwrap();
    assert!(run().contains("0 problem(s) up to date, 1 planned"));
}

#[test]
fn shard_argument_is_checked() {
    for bad in ["3/3", "1", "a/2", "0/0"] {
        let o = flipsnap(&[
            "batch",
            &problems(),
            "--output-dir",
            "/tmp/unused",
            "--shard",
            bad,
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
    let o = flipsnap(&["batch", "--merge", "/nonexistent-flipsnap-dir"]);
    assert_eq!(o.status.code(), Some(2));
}
