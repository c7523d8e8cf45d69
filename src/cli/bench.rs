//! `flipsnap bench`: branch-and-bound vs exhaustive enumeration vs the fixed sequences a file
//! lists under `[bench] sequences`, as a markdown table.

use super::batch::collect;
use super::{Failure, io};
use flipsnap::model::{Modes, Problem, SearchMethod, SequenceRules};
use flipsnap::model::{Posture, sequence_string};
use flipsnap::{Plan, PlanOptions};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `flipsnap bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Problem files and folders (searched recursively for `*.toml`).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Markdown report to write (stdout when absent).
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// Timed repetitions of every run; the table quotes medians.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub repeats: u32,
    /// Worker threads of the search (0: all cores).
    #[arg(long, default_value_t = 1, value_parser = super::solve::parse_threads)]
    pub threads: usize,
}

/// One compared run.
#[derive(Clone, Debug)]
pub struct Run {
    /// `branch-and-bound`, `exhaustive` or `fixed ++--`.
    pub label: String,
    /// The plan of the first repetition.
    pub plan: Plan,
    /// Median wall-clock seconds.
    pub median_seconds: f64,
    /// Timed repetitions the median is taken over.
    pub repeats: usize,
}

/// Runs `plan` `repeats` times: the first plan, the median time and the number of runs.
fn timed(problem: &Problem, options: &PlanOptions, repeats: u32) -> Result<Run, Failure> {
    let mut times = Vec::new();
    let mut first = None;
    for _ in 0..repeats {
        let t = Instant::now();
        let p = flipsnap::plan_validated(problem, options)?;
        times.push(t.elapsed().as_secs_f64());
        first.get_or_insert(p);
    }
    times.sort_by(f64::total_cmp);
    let median = if times.len() % 2 == 1 {
        times[times.len() / 2]
    } else {
        0.5 * (times[times.len() / 2 - 1] + times[times.len() / 2])
    };
    Ok(Run {
        label: String::new(),
        plan: first.expect("repeats >= 1"),
        median_seconds: median,
        repeats: times.len(),
    })
}

/// Exhaustive enumeration is run only up to this many allowed sequences.
pub const EXHAUSTIVE_MAX_SEQUENCES: u128 = 100_000;

/// The compared runs of one problem: branch-and-bound, exhaustive (up to
/// [`EXHAUSTIVE_MAX_SEQUENCES`] sequences), then every fixed sequence
/// (the file's `[bench] sequences`, plus its own `postures` when it fixes them).
pub fn compare(problem: &Problem, repeats: u32, threads: usize) -> Result<Vec<Run>, Failure> {
    let mut fixed: Vec<Vec<Posture>> = Vec::new();
    let rules = match &problem.modes {
        Modes::Fixed(p) => {
            // The search keeps the fixed sequence's boundary postures (e.g. an inverted
            // arrival), so that it answers the same question the hand-picked sequence does.
            fixed.push(p.clone());
            SequenceRules {
                start: p.first().copied(),
                end: p.last().copied(),
                max_switches: None,
            }
        }
        Modes::Search { rules, .. } => rules.clone(),
    };
    for s in &problem.bench.sequences {
        if !fixed.contains(s) {
            fixed.push(s.clone());
        }
    }
    let mut runs = Vec::new();
    let allowed = flipsnap::search::count_sequences(problem.segment_count(), &rules);
    for method in [SearchMethod::BranchAndBound, SearchMethod::Exhaustive] {
        if method == SearchMethod::Exhaustive && allowed > EXHAUSTIVE_MAX_SEQUENCES {
            continue; // out of reach (the 32-segment gallery problem): no reference row
        }
        let mut p = problem.clone();
        p.modes = Modes::Search {
            method,
            rules: rules.clone(),
        };
        let opts = PlanOptions {
            threads,
            ..PlanOptions::default()
        };
        runs.push(Run {
            label: method.name().into(),
            ..timed(&p, &opts, repeats)?
        });
    }
    for seq in fixed {
        let mut p = problem.clone();
        p.modes = Modes::Fixed(seq.clone());
        runs.push(Run {
            label: format!("fixed {}", sequence_string(&seq)),
            ..timed(&p, &PlanOptions::default(), repeats)?
        });
    }
    Ok(runs)
}

/// Whether two plans have the same optimum (status, sequence, and cost to 1e-7 relative).
pub fn same_optimum(a: &Plan, b: &Plan) -> bool {
    match (a.cost(), b.cost()) {
        (Some(x), Some(y)) => {
            a.postures() == b.postures() && (x - y).abs() <= 1e-7 * x.abs().max(y.abs()).max(1e-300)
        }
        (None, None) => a.status == b.status,
        _ => false,
    }
}

/// The markdown section of one problem.
pub fn markdown(name: &str, runs: &[Run]) -> String {
    let mut s = format!("### {name}\n\n");
    if let Some(search) = runs.first() {
        s.push_str(&format!(
            "Searches on {} thread(s); medians of {} run(s).\n\n",
            search.plan.stats.threads, search.repeats
        ));
    }
    s.push_str("| run | status | postures | cost J | equals exhaustive optimum | QP solves | nodes | median time (ms) |\n");
    s.push_str("|---|---|---|---:|---|---:|---:|---:|\n");
    let reference = runs
        .iter()
        .find(|r| r.label == "exhaustive")
        .map(|r| &r.plan);
    for r in runs {
        let p = &r.plan;
        let cost = p
            .cost()
            .map(|c| format!("{c:.6e}"))
            .unwrap_or_else(|| "-".into());
        let postures = p
            .postures()
            .map(sequence_string)
            .unwrap_or_else(|| "-".into());
        let same = match reference {
            Some(e) if r.label != "exhaustive" => match (p.cost(), e.cost()) {
                _ if same_optimum(p, e) => "yes",
                (Some(c), Some(best)) if c > best => "no (costlier)",
                (Some(_), Some(_)) => "no (cheaper, but outside the search rules)",
                _ => "no",
            },
            Some(_) => "(reference)",
            None => "exhaustive not run",
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.3} |\n",
            r.label,
            p.status.name(),
            postures,
            cost,
            same,
            p.stats.qp_solves,
            p.stats.nodes,
            r.median_seconds * 1e3
        ));
    }
    s.push('\n');
    s
}

/// Runs the subcommand. Exit status 2 for invalid input; 1 when branch-and-bound disagrees
/// with exhaustive enumeration on any problem; else 0.
pub fn run(args: BenchArgs) -> Result<i32, Failure> {
    let files = collect(&args.paths)?;
    if files.is_empty() {
        return Err(Failure::input(
            "no *.toml problem files under the given paths",
        ));
    }
    let mut report = String::from("# flipsnap bench\n\n");
    report.push_str(&format!(
        "Branch-and-bound vs exhaustive enumeration vs fixed sequences; medians of {} runs, threads = {}.\n\n",
        args.repeats, args.threads
    ));
    let mut disagree = false;
    for file in &files {
        let problem = io::read_problem(file)?;
        let runs = compare(&problem, args.repeats, args.threads)?;
        // Exhaustive is skipped above 100,000 sequences: then there is no second run.
        if runs
            .get(1)
            .is_some_and(|r| r.label == "exhaustive" && !same_optimum(&runs[0].plan, &r.plan))
        {
            disagree = true;
        }
        report.push_str(&markdown(&problem.name, &runs));
    }
    match &args.output {
        Some(path) => io::write_atomic(path, report.as_bytes())?,
        None => print!("{report}"),
    }
    Ok(if disagree { 1 } else { 0 })
}
