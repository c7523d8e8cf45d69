//! `flipsnap solve`: one problem file to one trajectory JSON.

use super::{Failure, io};
use flipsnap::model::SearchMethod;
use flipsnap::{Plan, PlanOptions};
use std::path::{Path, PathBuf};

/// Arguments of `flipsnap solve`.
#[derive(clap::Args, Debug)]
pub struct SolveArgs {
    /// Problem file (TOML, format version 1).
    pub problem: PathBuf,
    /// Trajectory JSON to write (stdout when absent).
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// Overrides the file's search method (an error with fixed `postures`).
    #[arg(long, value_parser = parse_search)]
    pub search: Option<SearchMethod>,
    /// Sample rate of `samples`, Hz.
    #[arg(long, default_value_t = 100.0, value_parser = parse_rate)]
    pub rate: f64,
    /// Worker threads of the search (0: all cores). The answer does not depend on it.
    #[arg(long, default_value_t = 0, value_parser = parse_threads)]
    pub threads: usize,
    /// Also draw the paper's figures for the trajectory into this SVG file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Search limits.
    #[command(flatten)]
    pub limits: Limits,
}

/// `--node-limit` and `--time-limit` (of `solve` and `batch`).
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct Limits {
    /// Stop the search after this many nodes and return the best flyable sequence found
    /// with its proven gap (status `limit_reached`).
    #[arg(long)]
    pub node_limit: Option<usize>,
    /// Stop the search after this many seconds (status `limit_reached` with the proven gap).
    #[arg(long, value_parser = parse_seconds)]
    pub time_limit: Option<f64>,
}

impl Limits {
    /// The plan options of a search override, a thread count and these limits.
    pub fn options(self, search: Option<SearchMethod>, threads: usize) -> PlanOptions {
        PlanOptions {
            search,
            threads,
            node_limit: self.node_limit,
            time_limit: self.time_limit,
            ..PlanOptions::default()
        }
    }
}

/// clap value parser for `--time-limit`.
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("expected a positive number of seconds, got `{s}`")),
    }
}

/// clap value parser for `--threads` and `--jobs`: at most
/// [`flipsnap::model::MAX_THREADS`] (more would fail to start, slowly).
pub fn parse_threads(s: &str) -> Result<usize, String> {
    let n = s
        .parse::<usize>()
        .map_err(|_| format!("expected a number of threads (0: one per core), got `{s}`"))?;
    flipsnap::model::thread_budget("<command line>", "threads", n)
        .map(|()| n)
        .map_err(|e| e.expected)
}

/// clap value parser for `--search`.
pub fn parse_search(s: &str) -> Result<SearchMethod, String> {
    SearchMethod::from_name(s)
        .ok_or_else(|| format!("expected `branch-and-bound` or `exhaustive`, got `{s}`"))
}

/// clap value parser for `--rate`.
pub fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 && r <= 1.0e5 => Ok(r),
        _ => Err(format!(
            "expected a sample rate in Hz, a number in (0, 100000], got `{s}`"
        )),
    }
}

/// Reads, validates and plans one problem file, whose output samples at `rate` Hz must fit
/// the budget. Input errors are exit status 2.
pub fn solve_file(path: &Path, options: &PlanOptions, rate: f64) -> Result<Plan, Failure> {
    let problem = io::read_problem(path)?;
    let file = path.display().to_string();
    flipsnap::model::output_budget(&file, "--rate", problem.end_time(), rate)?;
    let plan = flipsnap::plan_validated(&problem, options)?;
    Ok(plan)
}

/// The one-line summary of a plan.
pub fn summary_line(plan: &Plan) -> String {
    let postures = plan
        .postures()
        .map(flipsnap::model::sequence_string)
        .unwrap_or_else(|| "-".into());
    let cost = plan
        .cost()
        .map(|c| format!("{c:.6e}"))
        .unwrap_or_else(|| "-".into());
    let s = &plan.stats;
    let mut line = format!(
        "{}: {} postures {} cost {} ({} {} sequences, {} nodes, {} qp solves, {} pruned, {} infeasible, {} rejected, {} failed, {} thread(s)) {:.3} s",
        plan.problem,
        plan.status.name(),
        postures,
        cost,
        s.method.name(),
        s.sequences,
        s.nodes,
        s.qp_solves,
        s.pruned,
        s.infeasible,
        s.rejected,
        s.failed,
        s.threads,
        s.seconds
    );
    if !plan.message.is_empty() {
        line.push_str(" — ");
        line.push_str(&plan.message);
    }
    line
}

/// Renders the trajectory JSON of a plan; a non-finite value is an internal error.
pub fn render_json(plan: &Plan, rate: f64) -> Result<Vec<u8>, Failure> {
    let mut bytes = flipsnap::files::trajectory_json_bytes(plan, rate);
    bytes.push(b'\n');
    Ok(bytes)
}

/// Runs the subcommand.
pub fn run(args: SolveArgs) -> Result<i32, Failure> {
    let options = args.limits.options(args.search, args.threads);
    let plan = solve_file(&args.problem, &options, args.rate)?;
    // Render the figure before writing anything, so a failure leaves no partial output.
    let figure = match (&args.plot, &plan.found) {
        (Some(_), Some(found)) => Some(
            flipsnap::tools::figure_svg(&found.trajectory, &plan.problem).map_err(|e| Failure {
                code: 1,
                message: format!("plot: {e}"),
            })?,
        ),
        _ => None,
    };
    match &args.output {
        // Streamed into the file (the samples of a long tour are hundreds of MB of JSON).
        Some(path) => io::write_atomic_streamed(path, |open| {
            flipsnap::files::write_trajectory_json(&plan, args.rate, open)
        })?,
        None => {
            use std::io::Write;
            let json = render_json(&plan, args.rate)?;
            let mut out = std::io::stdout().lock();
            out.write_all(&json).map_err(|e| Failure {
                code: 1,
                message: format!("stdout: {e}"),
            })?;
        }
    }
    if let (Some(path), Some(svg)) = (&args.plot, figure) {
        io::write_atomic(path, svg.as_bytes())?;
    } else if args.plot.is_some() {
        eprintln!("flipsnap: no figure drawn: status {}", plan.status.name());
    }
    eprintln!("{}", summary_line(&plan));
    Ok(super::exit_code(plan.status))
}
