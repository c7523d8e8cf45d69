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

/// CPU seconds that a run spends past the search's deadline per unit of work (measured at
/// 10,000 waypoints as thread CPU time, `docs/performance.md`, "Searches at 10,000
/// segments"; wall seconds are these times the measured [`slowdown`]): the acceptance check
/// of a leaf started just before the deadline (its trajectory per segment, its 1 kHz check
/// per instant), and the JSON (per segment, per sample; a sample costs more past
/// `files::KEPT_SAMPLES`, where the states are evaluated again for every column).
const SECONDS_PER_SEGMENT: f64 = 60e-6;
const CHECK_SECONDS_PER_INSTANT: f64 = 0.15e-6;
const OUTPUT_SECONDS_PER_SAMPLE: f64 = 10e-6;
const OUTPUT_SECONDS_PER_EVALUATED_SAMPLE: f64 = 27e-6;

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

/// Shortest wall time over which the slowdown is measured (`LoadProbe`): the reading,
/// extended by busy work when it was shorter; some scheduler time slices.
const PROBE_SECONDS: f64 = 0.05;

/// Largest slowdown the reserve is scaled by ([`slowdown`]).
pub const MAX_SLOWDOWN: f64 = 10.0;

/// How much slower than on a core with room this run works now: the wall time of a probe
/// over the CPU time its thread actually got in it (`cpu`, `None` when it cannot be read),
/// between 1 and [`MAX_SLOWDOWN`]; 1 without a measurement. The reserve's constants are
/// seconds of a core with room ([`reserved_seconds`]); a loaded machine stretches them by
/// this ratio (`docs/cli.md`, "The time limit").
pub fn slowdown(wall: f64, cpu: Option<f64>) -> f64 {
    match cpu {
        Some(c) if c > 0.0 && wall.is_finite() && wall > 0.0 => (wall / c).clamp(1.0, MAX_SLOWDOWN),
        _ => 1.0,
    }
}

/// This thread's CPU time so far, s: the first field of `/proc/thread-self/schedstat` (ns,
/// Linux); `None` elsewhere or when it cannot be read.
fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// A slowdown measurement started before reading the problem (wall clock and this thread's
/// CPU time).
struct LoadProbe {
    wall: Instant,
    cpu: Option<f64>,
}

impl LoadProbe {
    fn start() -> LoadProbe {
        LoadProbe {
            wall: Instant::now(),
            cpu: thread_cpu_seconds(),
        }
    }

    /// The [`slowdown`] since the start, over at least [`PROBE_SECONDS`] of wall time (busy
    /// work fills the rest: only CPU time the thread is given counts).
    fn slowdown(&self) -> f64 {
        let Some(c0) = self.cpu else {
            return 1.0;
        };
        while self.wall.elapsed().as_secs_f64() < PROBE_SECONDS {
            std::hint::spin_loop();
        }
        let cpu = thread_cpu_seconds().map(|c| c - c0);
        slowdown(self.wall.elapsed().as_secs_f64(), cpu)
    }
}

/// The search's share of a time limit of `limit` s for the whole run: what is left after
/// `spent` (reading the problem) and `reserved` ([`reserved_seconds`]), at least 0 (the
/// search then stops at its first look at the clock).
pub fn search_share(limit: f64, spent: Duration, reserved: f64) -> f64 {
    (limit - spent.as_secs_f64() - reserved).max(0.0)
}

/// How a time limit was shared.
#[derive(Clone, Copy, Debug)]
pub struct Shares {
    /// The search's share, s.
    pub search: f64,
    /// The reserve, s: [`reserved_seconds`] times `slowdown`.
    pub reserved: f64,
    /// The measured [`slowdown`].
    pub slowdown: f64,
}

/// A plan with how the time limit was shared.
pub struct Solved {
    /// The plan.
    pub plan: Plan,
    /// How `--time-limit` was shared (with a time limit).
    pub shares: Option<Shares>,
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
    let probe = LoadProbe::start();
    let problem = io::read_problem(path)?;
    let file = path.display().to_string();
    if streamed {
        flipsnap::model::streamed_output_budget(&file, "--rate", problem.end_time(), rate)?;
    } else {
        flipsnap::model::output_budget(&file, "--rate", problem.end_time(), rate)?;
    }
    let mut options = options.clone();
    let shares = options.time_limit.map(|limit| {
        let base = reserved_seconds(&problem, rate);
        // The probe's busy work only where the reserve matters (the note's threshold).
        let slowdown = if base >= 0.01 * limit {
            probe.slowdown()
        } else {
            1.0
        };
        let reserved = base * slowdown;
        Shares {
            search: search_share(limit, start.elapsed(), reserved),
            reserved,
            slowdown,
        }
    });
    if let Some(sh) = shares {
        options.time_limit = Some(sh.search);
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
    if let (Some(limit), Some(sh)) = (args.limits.time_limit, solved.shares)
        && sh.reserved >= 0.01 * limit
        && plan.stats.method != flipsnap::Method::Fixed
    {
        eprintln!(
            "flipsnap: --time-limit {limit} s: {:.3} s reserved for the last leaf check \
             and the output (measured slowdown {:.2}), the search had {:.3} s",
            sh.reserved, sh.slowdown, sh.search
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

    /// The slowdown is the probe's wall time over the CPU time its thread got: 1 on a core
    /// with room (or without a measurement), growing as the CPU share falls, capped; the
    /// reserve is stretched by it and the search's share shrinks accordingly.
    #[test]
    fn the_reserve_grows_as_the_measured_throughput_falls() {
        assert_eq!(slowdown(0.05, Some(0.05)), 1.0);
        assert_eq!(slowdown(0.05, Some(0.06)), 1.0); // rounding of the two clocks
        assert_eq!(slowdown(0.05, None), 1.0);
        assert_eq!(slowdown(0.05, Some(0.0)), 1.0);
        assert!((slowdown(0.3, Some(0.1)) - 3.0).abs() < 1e-12);
        assert_eq!(slowdown(10.0, Some(0.01)), MAX_SLOWDOWN);
        let base = reserved_seconds(&lasting(8900.0), 100.0);
        let spent = Duration::from_millis(500);
        let shares: Vec<f64> = [0.05, 0.025, 0.0125]
            .map(|cpu| search_share(60.0, spent, base * slowdown(0.05, Some(cpu))))
            .to_vec();
        assert!(shares[0] > shares[1] && shares[1] > shares[2], "{shares:?}");
        assert!((shares[0] - (59.5 - base)).abs() < 1e-9);
        assert!((shares[1] - (59.5 - 2.0 * base)).abs() < 1e-9);
    }

    /// The probe reads this thread's CPU time where the system gives it (Linux), and then a
    /// probe of busy work measures a slowdown of at least 1, and its CPU time advances.
    #[test]
    fn the_probe_measures_this_threads_cpu_time() {
        let Some(c0) = thread_cpu_seconds() else {
            return; // not Linux: the reserve is not scaled (slowdown 1)
        };
        let s = LoadProbe::start().slowdown();
        assert!((1.0..=MAX_SLOWDOWN).contains(&s), "{s}");
        assert!(thread_cpu_seconds().unwrap() > c0);
    }
}
