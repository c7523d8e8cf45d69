//! Golden JSON: `flipsnap solve P --rate 10` for every shipped problem (`problems/*.toml`) must
//! reproduce `tests/data/golden/NAME.json` byte for byte, every `"seconds"` value masked (the
//! only field that may change between runs). The files were recorded before the crate's
//! reorganisation (issue 8), so refactors cannot change answers, costs, statistics or JSON.
//!
//! After an *intended* change of the output (e.g. a new default), re-bless the files with
//!
//! ```sh
//! FLIPSNAP_BLESS=1 cargo test --test integration golden
//! ```
//!
//! and review the diff of `tests/data/golden/` before committing it.

use crate::util;
use std::path::PathBuf;

/// `"seconds": <number>` -> `"seconds": <masked>`, so wall-clock time never makes a diff.
fn mask_seconds(json: &str) -> String {
    const KEY: &str = "\"seconds\":";
    let mut out = String::with_capacity(json.len());
    let mut rest = json;
    while let Some(i) = rest.find(KEY) {
        let (head, tail) = rest.split_at(i + KEY.len());
        out.push_str(head);
        let value = tail.trim_start();
        out.push_str(&tail[..tail.len() - value.len()]);
        let end = value
            .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
            .unwrap_or(value.len());
        out.push_str("<masked>");
        rest = &value[end..];
    }
    out.push_str(rest);
    out
}

fn golden_path(stem: &str) -> PathBuf {
    util::data_dir().join("golden").join(format!("{stem}.json"))
}

#[test]
fn mask_seconds_masks_every_seconds_value_and_nothing_else() {
    let text = "{\"seconds\": 1.5e-3, \"x\": 2,\n \"seconds\":0.25, \"milliseconds\": 3}";
    assert_eq!(
        mask_seconds(text),
        "{\"seconds\": <masked>, \"x\": 2,\n \"seconds\":<masked>, \"milliseconds\": 3}"
    );
}

#[test]
fn golden_json_of_every_shipped_problem() {
    let bless = std::env::var_os("FLIPSNAP_BLESS").is_some_and(|v| v == "1");
    let problems = util::shipped_problem_files();
    assert!(problems.len() >= 13, "shipped problems: {problems:?}");
    let mut differ = Vec::new();
    for file in &problems {
        let stem = file.file_stem().unwrap().to_string_lossy().to_string();
        let o = util::flipsnap(&["solve", file.to_str().unwrap(), "--rate", "10"]);
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{stem}: exit {:?}: {}",
            o.status.code(),
            util::stderr(&o)
        );
        let got = String::from_utf8(o.stdout).expect("UTF-8 JSON");
        // Exit status 0 exactly when a trajectory is returned (docs/cli.md).
        let status: serde_json::Value = serde_json::from_str(&got).expect("JSON");
        let returns = matches!(status["status"].as_str(), Some("optimal" | "limit_reached"));
        assert_eq!(o.status.code(), Some(if returns { 0 } else { 1 }), "{stem}");
        let path = golden_path(&stem);
        let want = std::fs::read_to_string(&path);
        let same = want
            .as_ref()
            .is_ok_and(|w| mask_seconds(w) == mask_seconds(&got));
        if bless && !same {
            // Only changed files are rewritten, so a bless leaves no `seconds`-only diffs.
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &got).unwrap();
        } else if let Err(e) = want {
            panic!("{}: {e} (record it with FLIPSNAP_BLESS=1)", path.display());
        } else if !same {
            differ.push(stem);
        }
    }
    assert!(
        differ.is_empty(),
        "JSON differs from tests/data/golden for {differ:?} (FLIPSNAP_BLESS=1 after an intended change)"
    );
}
