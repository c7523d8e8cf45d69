//! Command-line parsing and dispatch. Exit status: 0 success, 1 problem read but no
//! feasible/flyable trajectory, 2 invalid input or usage.

use clap::{Parser, Subcommand};

pub mod batch;
pub mod bench;
pub mod io;
pub mod plot;
pub mod shard;
pub mod simulate;
pub mod solve;

/// Trajectory planner for bidirectional quadrotors (differentially flat hybrid system).
#[derive(Parser, Debug)]
#[command(name = "flipsnap", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Solve one problem and write the trajectory JSON.
    Solve(solve::SolveArgs),
    /// Solve every *.toml under the given paths in parallel.
    Batch(batch::BatchArgs),
    /// Compare branch-and-bound, exhaustive and fixed sequences.
    Bench(bench::BenchArgs),
    /// Draw the paper's figures for one trajectory JSON.
    Plot(plot::PlotArgs),
    /// Simulate a trajectory JSON (feed-forward or SE(3) controller).
    Simulate(simulate::SimulateArgs),
}

/// A failure with the exit status it maps to.
#[derive(Debug)]
pub struct Failure {
    pub code: i32,
    pub message: String,
}

impl Failure {
    /// Invalid input or usage: exit status 2.
    pub fn input(message: impl Into<String>) -> Failure {
        Failure {
            code: 2,
            message: message.into(),
        }
    }
}

impl From<flipsnap::InputError> for Failure {
    fn from(e: flipsnap::InputError) -> Failure {
        Failure::input(e.to_string())
    }
}

/// Exit status for a plan's status: 0 when a trajectory is returned, 1 otherwise (2 is
/// reserved for invalid input and usage).
pub fn exit_code(status: flipsnap::Status) -> i32 {
    use flipsnap::Status;
    match status {
        Status::Optimal | Status::LimitReached => 0,
        Status::Infeasible | Status::NotFlyable | Status::Error => 1,
    }
}

/// Parses the arguments, runs the subcommand, returns the exit status.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let result = match cli.command {
        Command::Solve(a) => solve::run(a),
        Command::Batch(a) => batch::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Simulate(a) => simulate::run(a),
    };
    match result {
        Ok(code) => code,
        Err(f) => {
            eprintln!("flipsnap: {}", f.message);
            f.code
        }
    }
}
