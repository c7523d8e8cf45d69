//! `flipsnap batch`: every `*.toml` under the given paths, solved in parallel.

use super::solve::{Limits, parse_search, render_json, solve_file};
use super::{Failure, io};
use flipsnap::model::SearchMethod;
use flipsnap::{PlanOptions, Status};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `flipsnap batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// Problem files and folders (searched recursively for `*.toml`).
    #[arg(required_unless_present = "merge")]
    pub paths: Vec<PathBuf>,
    /// Folder for one JSON per problem and `summary.csv` (created if missing).
    #[arg(long, required_unless_present = "merge")]
    pub output_dir: Option<PathBuf>,
    /// Problems solved at once (0: all cores).
    #[arg(long, default_value_t = 0, value_parser = super::solve::parse_threads)]
    pub jobs: usize,
    /// Overrides every file's search method (files with fixed postures keep them).
    #[arg(long, value_parser = parse_search)]
    pub search: Option<SearchMethod>,
    /// Sample rate of `samples`, Hz.
    #[arg(long, default_value_t = 100.0, value_parser = super::solve::parse_rate)]
    pub rate: f64,
    /// Also draw each optimal trajectory's figures as `NAME.svg` in the output folder.
    #[arg(long)]
    pub plots: bool,
    /// Print the summary table to stdout.
    #[arg(long)]
    pub table: bool,
    /// Exit with status 1 when any problem has no trajectory (infeasible or not flyable), as
    /// `solve` does; without it such rows are answers and only planner errors give 1.
    #[arg(long)]
    pub strict: bool,
    /// Search limits of every problem.
    #[command(flatten)]
    pub limits: Limits,
    /// Plan only shard K of N (job arrays): file i of the sorted list when i mod N == K;
    /// writes `summary-K-of-N.csv` (see docs/cluster.md).
    #[arg(long, value_name = "K/N", value_parser = super::shard::parse_shard)]
    pub shard: Option<super::shard::Shard>,
    /// Combine the shard summaries in OUT_DIR into `summary.csv` (fails, naming them, on
    /// missing or duplicated problems).
    #[arg(long, value_name = "OUT_DIR", conflicts_with_all = ["paths", "output_dir", "shard", "resume"])]
    pub merge: Option<PathBuf>,
    /// Skip problems whose JSON is present and whose input file is unchanged (`NAME.hash`).
    #[arg(long)]
    pub resume: bool,
}

/// The status column of a summary row: a plan's status, or `invalid` for a file that could
/// not be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowStatus {
    /// The problem was read and planned (or failed with [`Status::Error`]).
    Plan(Status),
    /// Invalid input (exit status 2).
    Invalid,
}

impl RowStatus {
    /// The spelling in `summary.csv` and the table: the status's name, or `invalid`.
    pub fn name(self) -> &'static str {
        match self {
            RowStatus::Plan(s) => s.name(),
            RowStatus::Invalid => "invalid",
        }
    }
}

/// One row of `summary.csv`.
#[derive(Clone, Debug)]
pub struct Row {
    /// Problem name (file stem for unreadable files).
    pub name: String,
    /// Status (`invalid` for input errors).
    pub status: RowStatus,
    /// Posture string.
    pub postures: String,
    /// Cost, or empty.
    pub cost: String,
    /// Allowed sequences.
    pub sequences: String,
    /// Convex solves.
    pub qp_solves: String,
    /// Seconds.
    pub seconds: f64,
    /// Message.
    pub message: String,
    /// Exit status contribution.
    pub code: i32,
}

/// Every `*.toml` under the paths, sorted, without duplicates. A path that does not exist is
/// invalid usage.
pub fn collect(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Failure> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            walk(p, &mut out)
                .map_err(|e| Failure::input(format!("{}: cannot list: {e}", p.display())))?;
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            return Err(Failure::input(format!(
                "{}: no such file or folder",
                p.display()
            )));
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            walk(&path, out)?;
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
    Ok(())
}

pub(super) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The CSV text of the rows.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from("name,status,postures,cost,sequences,qp_solves,seconds,message\n");
    for r in rows {
        let fields = [
            csv_field(&r.name),
            csv_field(r.status.name()),
            csv_field(&r.postures),
            r.cost.clone(),
            r.sequences.clone(),
            r.qp_solves.clone(),
            format!("{:.6}", r.seconds),
            csv_field(&r.message),
        ];
        s.push_str(&fields.join(","));
        s.push('\n');
    }
    s
}

/// Output stem of every file: the file stem, made unique with `-2`, `-3`, ... in input order.
pub(super) fn stems(files: &[PathBuf]) -> Vec<String> {
    let mut seen = std::collections::HashMap::<String, usize>::new();
    files
        .iter()
        .map(|f| {
            let stem = f
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "problem".into());
            let n = seen.entry(stem.clone()).or_insert(0);
            *n += 1;
            if *n == 1 { stem } else { format!("{stem}-{n}") }
        })
        .collect()
}

/// The output folder (clap requires it unless `--merge`).
fn out_dir(args: &BatchArgs) -> &Path {
    args.output_dir.as_deref().unwrap_or(Path::new("."))
}

fn solve_one(file: &Path, stem: &str, args: &BatchArgs, options: &PlanOptions) -> Row {
    let start = Instant::now();
    let mut row = Row {
        name: stem.to_string(),
        status: RowStatus::Plan(Status::Error),
        postures: String::new(),
        cost: String::new(),
        sequences: String::new(),
        qp_solves: String::new(),
        seconds: 0.0,
        message: String::new(),
        code: 0,
    };
    let plan = match solve_file(file, options, args.rate) {
        Ok(p) => p,
        Err(f) => {
            row.status = if f.code == 2 {
                RowStatus::Invalid
            } else {
                RowStatus::Plan(Status::Error)
            };
            row.message = f.message;
            row.code = f.code;
            row.seconds = start.elapsed().as_secs_f64();
            return row;
        }
    };
    row.name = plan.problem.clone();
    row.status = RowStatus::Plan(plan.status);
    row.postures = plan
        .postures()
        .map(flipsnap::model::sequence_string)
        .unwrap_or_default();
    row.cost = plan.cost().map(|c| format!("{c:.9e}")).unwrap_or_default();
    row.sequences = plan.stats.sequences.to_string();
    row.qp_solves = plan.stats.qp_solves.to_string();
    row.message = plan.message.clone();
    row.code = super::exit_code(plan.status);
    let written =
        render_json(&plan, args.rate)
            .and_then(|json| io::write_atomic(&out_dir(args).join(format!("{stem}.json")), &json))
            .and_then(|_| match (&plan.found, args.plots) {
                (Some(found), true) => {
                    let svg = flipsnap::tools::figure_svg(&found.trajectory, &plan.problem)
                        .map_err(|e| Failure {
                            code: 1,
                            message: format!("plot: {e}"),
                        })?;
                    io::write_atomic(&out_dir(args).join(format!("{stem}.svg")), svg.as_bytes())
                }
                _ => Ok(()),
            });
    if let Err(f) = written {
        row.status = RowStatus::Plan(Status::Error);
        row.message = f.message;
        row.code = 1;
    }
    if plan.status == Status::Error {
        row.code = 1;
    }
    row.seconds = start.elapsed().as_secs_f64();
    row
}

/// [`solve_one`] with a panic inside it turned into an error row.
pub(super) fn solve_caught(
    file: &Path,
    stem: &str,
    args: &BatchArgs,
    options: &PlanOptions,
) -> Row {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        solve_one(file, stem, args, options)
    }))
    .unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "unknown panic".into());
        Row {
            name: stem.to_string(),
            status: RowStatus::Plan(Status::Error),
            postures: String::new(),
            cost: String::new(),
            sequences: String::new(),
            qp_solves: String::new(),
            seconds: 0.0,
            message: format!("internal error (panic): {what}"),
            code: 1,
        }
    })
}

/// A human-readable table of the rows.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<28} {:<13} {:<18} {:>14} {:>9} {:>9}\n",
        "problem", "status", "postures", "cost", "qp_solves", "seconds"
    );
    for r in rows {
        let postures = if r.postures.len() > 18 {
            format!("{}…", &r.postures[..17])
        } else {
            r.postures.clone()
        };
        s.push_str(&format!(
            "{:<28} {:<13} {:<18} {:>14} {:>9} {:>9.3}\n",
            r.name,
            r.status.name(),
            postures,
            r.cost,
            r.qp_solves,
            r.seconds
        ));
        if r.code == 2 || r.status == RowStatus::Plan(Status::Error) {
            s.push_str(&format!("    {}\n", r.message));
        }
    }
    s
}

/// Runs the subcommand. Exit status: 2 when any file is invalid, else 1 when any problem
/// failed with status `error` (with `--strict`: when any problem has no trajectory), else 0.
pub fn run(args: BatchArgs) -> Result<i32, Failure> {
    if let Some(dir) = &args.merge {
        return super::shard::merge(dir);
    }
    let files = collect(&args.paths)?;
    if files.is_empty() {
        return Err(Failure::input(
            "no *.toml problem files under the given paths",
        ));
    }
    let dir = out_dir(&args).to_path_buf();
    std::fs::create_dir_all(&dir)
        .map_err(|e| Failure::input(format!("{}: cannot create: {e}", dir.display())))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs)
        .build()
        .map_err(|e| Failure {
            code: 1,
            message: format!("thread pool: {e}"),
        })?;
    let progress = std::io::stderr().is_terminal().then(|| {
        let pb = ProgressBar::new(files.len() as u64);
        pb.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} problems, {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    });
    let workers = pool.current_num_threads();
    let options = args.limits.options(args.search, 1);
    let (rows, skipped) =
        pool.install(|| super::shard::solve(&files, &args, &dir, &options, progress.as_ref()))?;
    if let Some(pb) = progress {
        pb.finish_and_clear();
    }
    let summary = super::shard::summary_name(args.shard);
    io::write_atomic(&dir.join(&summary), csv(&rows).as_bytes())?;
    if args.resume {
        eprintln!(
            "--resume: {skipped} problem(s) up to date, {} planned",
            rows.len() - skipped
        );
    }
    if args.table {
        println!(
            "Planned {} problem(s): postures per segment ('+' thrust along b3, '-' reversed), snap cost J, convex solves of the posture search, wall time.\n",
            rows.len()
        );
        print!("{}", table(&rows));
    }
    for r in rows.iter().filter(|r| r.code == 2) {
        eprintln!("flipsnap: {}", r.message);
    }
    // 2: an invalid file; 1: a planner error (or, with --strict, any problem without a
    // trajectory); 0: every file was read and planned, whatever its status.
    let code = rows
        .iter()
        .map(|r| match r.code {
            1 if !args.strict && r.status != RowStatus::Plan(Status::Error) => 0,
            c => c,
        })
        .max()
        .unwrap_or(0);
    let optimal = rows
        .iter()
        .filter(|r| r.status == RowStatus::Plan(Status::Optimal))
        .count();
    let dir = dir.display();
    eprintln!(
        "{} problems ({} at once): {} optimal, {} without trajectory, {} invalid.",
        rows.len(),
        workers,
        optimal,
        rows.iter().filter(|r| r.code == 1).count(),
        rows.iter().filter(|r| r.code == 2).count(),
    );
    eprintln!(
        "Trajectories (JSON, docs/trajectory-format.md): {dir}/NAME.json; table: {dir}/{summary}"
    );
    if args.plots {
        eprintln!(
            "Figures (rotor speeds against the motor limit, path from above and side, acceleration with the free-fall point, b3 with posture and chart zones, yaw and body rates): {dir}/NAME.svg"
        );
    }
    Ok(code)
}
