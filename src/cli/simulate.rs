//! `flipsnap simulate`.

use super::Failure;

/// Arguments of `flipsnap simulate`.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {}

/// Runs the subcommand.
pub fn run(args: SimulateArgs) -> Result<i32, Failure> {
    let _ = args;
    Err(Failure::input("simulate: not implemented yet"))
}
