//! `flipsnap batch --shard K/N`, `--merge OUT_DIR` and `--resume`: batches beyond one
//! machine, on the engines users already have (job arrays: Slurm, PBS, Kubernetes indexed
//! jobs), no scheduler of our own. See `docs/cluster.md`.
//!
//! - Shard `K` of `N` takes file `i` of the sorted file list when `i mod N == K`; output
//!   stems are made unique over the whole list, so shards never collide. It writes its JSON
//!   files, `summary-K-of-N.csv` and `manifest-of-N.csv` (every problem's index, shard and
//!   stem: the same text from every shard) into the shared output folder.
//! - `--merge OUT_DIR` puts the shard summaries back in file order as `summary.csv` (the
//!   unsharded run's text, seconds aside); missing or duplicated problems are an error that
//!   names them.
//! - `--resume` skips a problem whose `NAME.json` is present and whose `NAME.hash` (a hash of
//!   the input file and of the options that change the JSON) still matches; its row is read
//!   back from the JSON. The hashes are written by runs with `--resume` or `--shard` (a plain
//!   batch leaves only its JSON files and `summary.csv`).

use super::batch::{BatchArgs, Row, RowStatus, solve_caught, stems};
use super::{Failure, io};
use flipsnap::{PlanOptions, Status};
use indicatif::ProgressBar;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// `K/N` of `--shard`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

/// clap value parser for `--shard K/N`.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let err = || format!("expected K/N with 0 <= K < N (e.g. 0/4), got `{s}`");
    let (k, n) = s.split_once('/').ok_or_else(err)?;
    let (index, count) = (
        k.trim().parse::<usize>().map_err(|_| err())?,
        n.trim().parse::<usize>().map_err(|_| err())?,
    );
    if count == 0 || index >= count {
        return Err(err());
    }
    Ok(Shard { index, count })
}

/// The summary file of a run: `summary.csv`, or `summary-K-of-N.csv` for a shard.
pub fn summary_name(shard: Option<Shard>) -> String {
    match shard {
        None => "summary.csv".into(),
        Some(s) => format!("summary-{}-of-{}.csv", s.index, s.count),
    }
}

fn manifest_name(count: usize) -> String {
    format!("manifest-of-{count}.csv")
}

/// 64-bit FNV-1a: stable across Rust versions and machines (unlike `DefaultHasher`).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The text of `NAME.hash`: the input file's hash and the options that change the JSON.
fn input_hash(file: &Path, args: &BatchArgs) -> Option<String> {
    let bytes = std::fs::read(file).ok()?;
    let search = args.search.map(|m| m.name()).unwrap_or("file");
    Some(format!(
        "fnv1a64 {:016x} search={search} rate={}\n",
        fnv1a(&bytes),
        args.rate
    ))
}

/// The summary row of a problem already planned (`--resume`), read from its JSON.
fn row_from_json(dir: &Path, stem: &str) -> Option<Row> {
    let text = std::fs::read_to_string(dir.join(format!("{stem}.json"))).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let status = Status::from_name(v.get("status")?.as_str()?)?;
    let postures: String = v
        .get("postures")?
        .as_array()?
        .iter()
        .filter_map(|p| p.as_str())
        .collect();
    let cost = match v.get("cost")? {
        serde_json::Value::Null => String::new(),
        c => format!("{:.9e}", c.as_f64()?),
    };
    let search = v.get("search")?;
    let code = match status {
        Status::Optimal | Status::LimitReached => 0,
        _ => 1,
    };
    Some(Row {
        name: v.get("problem")?.as_str()?.to_string(),
        status: RowStatus::Plan(status),
        postures,
        cost,
        sequences: search.get("sequences")?.as_u64()?.to_string(),
        qp_solves: search.get("qp_solves")?.as_u64()?.to_string(),
        seconds: 0.0,
        message: v.get("message")?.as_str()?.to_string(),
        code,
    })
}

/// Plans this run's part of `files` (all of them without `--shard`), skipping up-to-date
/// problems with `--resume`, and records every planned input's hash. Returns the rows (in
/// file order) and the number of problems skipped.
pub fn solve(
    files: &[PathBuf],
    args: &BatchArgs,
    dir: &Path,
    options: &PlanOptions,
    progress: Option<&ProgressBar>,
) -> Result<(Vec<Row>, usize), Failure> {
    let names = stems(files);
    if let Some(s) = args.shard {
        let mut manifest = String::from("index,shard,stem\n");
        for (i, stem) in names.iter().enumerate() {
            manifest.push_str(&format!(
                "{i},{},{}\n",
                i % s.count,
                super::batch::csv_field(stem)
            ));
        }
        io::write_atomic(&dir.join(manifest_name(s.count)), manifest.as_bytes())?;
    }
    let mine: Vec<(&PathBuf, &String)> = files
        .iter()
        .zip(&names)
        .enumerate()
        .filter(|(i, _)| args.shard.is_none_or(|s| i % s.count == s.index))
        .map(|(_, p)| p)
        .collect();
    if let Some(pb) = progress {
        pb.set_length(mine.len() as u64);
    }
    let results: Vec<(Row, bool)> = mine
        .par_iter()
        .map(|(file, stem)| {
            let hash = input_hash(file, args);
            let hash_path = dir.join(format!("{stem}.hash"));
            let fresh =
                args.resume && hash.is_some() && std::fs::read_to_string(&hash_path).ok() == hash;
            let resumed = if fresh {
                row_from_json(dir, stem)
            } else {
                None
            };
            let out = match resumed {
                Some(row) => (row, true),
                None => {
                    let _ = std::fs::remove_file(&hash_path);
                    let row = solve_caught(file, stem, args, options);
                    // The hash goes last: a run stopped before it re-plans the problem.
                    let record = args.resume || args.shard.is_some();
                    if let Some(h) = hash.as_ref().filter(|_| {
                        record && row.code != 2 && row.status != RowStatus::Plan(Status::Error)
                    }) {
                        let _ = io::write_atomic(&hash_path, h.as_bytes());
                    }
                    (row, false)
                }
            };
            if let Some(pb) = progress {
                pb.inc(1);
            }
            out
        })
        .collect();
    let skipped = results.iter().filter(|r| r.1).count();
    Ok((results.into_iter().map(|r| r.0).collect(), skipped))
}

/// The records of a CSV text (a record ends at a newline outside quotes), header first.
fn records(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let (mut start, mut quoted) = (0, false);
    for (i, c) in text.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '\n' if !quoted => {
                out.push(&text[start..=i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if start < text.len() {
        out.push(&text[start..]);
    }
    out
}

/// The first field of a record, unquoted.
fn first_field(record: &str) -> String {
    if let Some(rest) = record.strip_prefix('"') {
        let mut s = String::new();
        let mut chars = rest.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    s.push('"');
                    chars.next();
                }
                '"' => break,
                c => s.push(c),
            }
        }
        s
    } else {
        record
            .split(',')
            .next()
            .unwrap_or("")
            .trim_end()
            .to_string()
    }
}

/// Shard summaries found in `dir`: `(K, N, path)`, sorted.
fn shard_summaries(dir: &Path) -> Result<Vec<(usize, usize, PathBuf)>, Failure> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| Failure::input(format!("{}: cannot list: {e}", dir.display())))?;
    let mut out = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let Some(kn) = name
            .strip_prefix("summary-")
            .and_then(|r| r.strip_suffix(".csv"))
        else {
            continue;
        };
        if let Some((Ok(k), Ok(n))) = kn.split_once("-of-").map(|(k, n)| (k.parse(), n.parse())) {
            out.push((k, n, entry.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// The manifest `(index, shard, stem)` rows of an `N`-shard array.
fn read_manifest(dir: &Path, count: usize) -> Result<Vec<(usize, usize, String)>, Failure> {
    let path = dir.join(manifest_name(count));
    let text = io::read_text(&path)?;
    let mut out = Vec::new();
    for (line, rec) in records(&text).into_iter().enumerate().skip(1) {
        let mut parts = rec.trim_end_matches(['\n', '\r']).splitn(3, ',');
        let (i, k) = (parts.next(), parts.next());
        let stem = parts.next().map(first_field);
        match (
            i.and_then(|x| x.parse().ok()),
            k.and_then(|x| x.parse().ok()),
            stem,
        ) {
            (Some(i), Some(k), Some(s)) => out.push((i, k, s)),
            _ => {
                return Err(Failure::input(format!(
                    "{}: line {}: expected index,shard,stem",
                    path.display(),
                    line + 1
                )));
            }
        }
    }
    Ok(out)
}

/// The one array size `N` of the shard summaries found (several sizes in one folder would
/// duplicate problems).
fn array_size(dir: &Path, found: &[(usize, usize, PathBuf)]) -> Result<usize, Failure> {
    let counts: std::collections::BTreeSet<usize> = found.iter().map(|f| f.1).collect();
    match counts.iter().collect::<Vec<_>>()[..] {
        [] => Err(Failure::input(format!(
            "{}: no shard summaries (summary-K-of-N.csv) to merge",
            dir.display()
        ))),
        [n] => Ok(*n),
        _ => {
            let names: Vec<String> = found
                .iter()
                .map(|f| {
                    f.2.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .to_string()
                })
                .collect();
            Err(Failure::input(format!(
                "{}: duplicated problems: shard summaries of arrays of different sizes ({}) cover the same problems; keep one array's",
                dir.display(),
                names.join(", ")
            )))
        }
    }
}

/// The shard rows placed at their manifest index, and what is wrong (duplicated rows).
fn place<'a>(
    manifest: &[(usize, usize, String)],
    texts: &'a [(usize, String)],
    count: usize,
) -> (Vec<Option<&'a str>>, Vec<String>) {
    let mut placed: Vec<Option<&str>> = vec![None; manifest.len()];
    let mut problems = Vec::new();
    for (k, text) in texts {
        let recs = records(text);
        let expected: Vec<usize> = manifest.iter().filter(|m| m.1 == *k).map(|m| m.0).collect();
        let rows = &recs[1.min(recs.len())..];
        if rows.len() > expected.len() {
            let extra: Vec<String> = rows[expected.len()..]
                .iter()
                .map(|r| first_field(r))
                .collect();
            problems.push(format!(
                "summary-{k}-of-{count}.csv: duplicated problems: {}",
                extra.join(", ")
            ));
        }
        for (slot, rec) in expected.iter().zip(rows) {
            if let Some(p) = placed.get_mut(*slot) {
                *p = Some(rec);
            }
        }
    }
    (placed, problems)
}

/// `flipsnap batch --merge OUT_DIR`: the shard summaries of one array combined into
/// `summary.csv` in file order. Missing shards (or problems) and duplicated problems are an
/// error (exit status 2) naming them; nothing is written then.
pub fn merge(dir: &Path) -> Result<i32, Failure> {
    let found = shard_summaries(dir)?;
    let count = array_size(dir, &found)?;
    let manifest = read_manifest(dir, count)?;
    let texts: Vec<(usize, String)> = found
        .iter()
        .map(|(k, _, path)| io::read_text(path).map(|t| (*k, t)))
        .collect::<Result<_, _>>()?;
    let (placed, mut problems) = place(&manifest, &texts, count);
    let missing: Vec<String> = manifest
        .iter()
        .filter(|m| placed.get(m.0).is_none_or(|p| p.is_none()))
        .map(|m| format!("{} (shard {k}: summary-{k}-of-{count}.csv)", m.2, k = m.1))
        .collect();
    if !missing.is_empty() {
        problems.push(format!("missing problems: {}", missing.join(", ")));
    }
    if !problems.is_empty() {
        return Err(Failure::input(format!(
            "{}: cannot merge: {}",
            dir.display(),
            problems.join("; ")
        )));
    }
    let header = texts
        .first()
        .and_then(|t| records(&t.1).first().copied())
        .unwrap_or("");
    let mut out = header.to_string();
    for rec in placed.into_iter().flatten() {
        out.push_str(rec);
    }
    let target = dir.join("summary.csv");
    io::write_atomic(&target, out.as_bytes())?;
    eprintln!(
        "Merged {} problems from {count} shard summaries into {}",
        manifest.len(),
        target.display()
    );
    Ok(0)
}
