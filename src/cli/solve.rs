//! `flipsnap solve`: one problem file to one trajectory JSON.

use super::{Failure, io};
use flipsnap::model::SearchMethod;
use flipsnap::{Plan, PlanOptions, Problem};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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
    /// Stop the search so that the whole run (reading, search, output) ends within about
    /// this many seconds: the search gets the limit minus the time spent reading and minus a
    /// reserve for the last leaf check and the output (status `limit_reached` with the
    /// proven gap; `docs/cli.md`).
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

/// Seconds, on one core with room, that a run spends past the search's deadline per unit of
/// work (measured at 10,000 waypoints, `docs/performance.md`, "The time limit covers the
/// output"): the acceptance check of a leaf started just before the deadline (its trajectory
/// per segment, its 1 kHz check per instant), and the JSON (per segment, per sample; a
/// sample costs more past `files::KEPT_SAMPLES`, where the states are evaluated again for
/// every column).
const SECONDS_PER_SEGMENT: f64 = 100e-6;
const CHECK_SECONDS_PER_INSTANT: f64 = 0.25e-6;
const OUTPUT_SECONDS_PER_SAMPLE: f64 = 15e-6;
const OUTPUT_SECONDS_PER_EVALUATED_SAMPLE: f64 = 40e-6;

/// The part of `--time-limit` kept back from the search for the work after its deadline: one
/// leaf's acceptance check and the output at `rate` Hz, by the constants above.
pub fn reserved_seconds(problem: &Problem, rate: f64) -> f64 {
    let end = problem.end_time();
    let samples = (end * rate).floor() + 1.0;
    let per_sample = if samples > flipsnap::files::KEPT_SAMPLES as f64 {
        OUTPUT_SECONDS_PER_EVALUATED_SAMPLE
    } else {
        OUTPUT_SECONDS_PER_SAMPLE
    };
    let instants = (end * 1000.0).floor() + 1.0;
    problem.segment_count() as f64 * SECONDS_PER_SEGMENT
        + instants * CHECK_SECONDS_PER_INSTANT
        + samples * per_sample
}

/// The search's share of a time limit of `limit` s for the whole run: what is left after
/// `spent` (reading the problem) and `reserved` ([`reserved_seconds`]), at least 0 (the
/// search then stops at its first look at the clock).
pub fn search_share(limit: f64, spent: Duration, reserved: f64) -> f64 {
    (limit - spent.as_secs_f64() - reserved).max(0.0)
}

/// A plan with how the time limit was shared.
pub struct Solved {
    /// The plan.
    pub plan: Plan,
    /// The search's share of `--time-limit` and the reserve, s (with a time limit).
    pub shares: Option<(f64, f64)>,
}

/// Reads, validates and plans one problem file, whose output samples at `rate` Hz must fit
/// the budget of a JSON held in memory (`batch`). Input errors are exit status 2.
pub fn solve_file(path: &Path, options: &PlanOptions, rate: f64) -> Result<Plan, Failure> {
    solve_file_to(path, options, rate, false, Instant::now()).map(|s| s.plan)
}

/// [`solve_file`] for a run that began at `start`, with the sample budget of a `streamed`
/// JSON or of one held in memory; a time limit covers the run from `start` to the end of
/// the output ([`search_share`]).
pub fn solve_file_to(
    path: &Path,
    options: &PlanOptions,
    rate: f64,
    streamed: bool,
    start: Instant,
) -> Result<Solved, Failure> {
    let problem = io::read_problem(path)?;
    let file = path.display().to_string();
    if streamed {
        flipsnap::model::streamed_output_budget(&file, "--rate", problem.end_time(), rate)?;
    } else {
        flipsnap::model::output_budget(&file, "--rate", problem.end_time(), rate)?;
    }
    let mut options = options.clone();
    let shares = options.time_limit.map(|limit| {
        let reserved = reserved_seconds(&problem, rate);
        (search_share(limit, start.elapsed(), reserved), reserved)
    });
    if let Some((share, _)) = shares {
        options.time_limit = Some(share);
    }
    let plan = flipsnap::plan_validated(&problem, &options)?;
    Ok(Solved { plan, shares })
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
    let start = Instant::now();
    let options = args.limits.options(args.search, args.threads);
    let streamed = args.output.is_some();
    let solved = solve_file_to(&args.problem, &options, args.rate, streamed, start)?;
    let plan = solved.plan;
    if let (Some(limit), Some((share, reserved))) = (args.limits.time_limit, solved.shares)
        && reserved >= 0.01 * limit
        && plan.stats.method != flipsnap::Method::Fixed
    {
        eprintln!(
            "flipsnap: --time-limit {limit} s: {reserved:.3} s reserved for the last leaf check \
             and the output, the search had {share:.3} s"
        );
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use flipsnap::model::{Timing, Waypoint};

    /// Two segments lasting `seconds` in all.
    fn lasting(seconds: f64) -> Problem {
        let wps = [0.0, 1.0, 2.0]
            .map(|x| Waypoint::at([x, 0.0, 1.0]))
            .to_vec();
        Problem::new("t", wps, Timing::Durations(vec![seconds / 2.0; 2]))
    }

    /// The reserve counts a leaf check (segments, 1 kHz instants) and the output's samples
    /// at the rate (dearer past `KEPT_SAMPLES`); the search gets what is left of the limit
    /// after reading and the reserve, never less than nothing.
    #[test]
    fn the_reserve_and_the_reading_are_deducted_from_the_search() {
        let p = lasting(100.0);
        let check = 2.0 * SECONDS_PER_SEGMENT + 100_001.0 * CHECK_SECONDS_PER_INSTANT;
        let kept = reserved_seconds(&p, 100.0);
        assert!((kept - check - 10_001.0 * OUTPUT_SECONDS_PER_SAMPLE).abs() < 1e-12);
        let evaluated = reserved_seconds(&p, 100_000.0);
        let expect = check + 10_000_001.0 * OUTPUT_SECONDS_PER_EVALUATED_SAMPLE;
        assert!((evaluated - expect).abs() < 1e-9, "{evaluated} {expect}");
        let spent = Duration::from_millis(1500);
        assert_eq!(search_share(30.0, spent, 4.0), 24.5);
        assert_eq!(search_share(5.0, spent, 4.0), 0.0);
    }
}
