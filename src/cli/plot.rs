//! `flipsnap plot`.

use super::Failure;

/// Arguments of `flipsnap plot`.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {}

/// Runs the subcommand.
pub fn run(args: PlotArgs) -> Result<i32, Failure> {
    let _ = args;
    Err(Failure::input("plot: not implemented yet"))
}
