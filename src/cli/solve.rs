//! `flipsnap solve`.

use super::Failure;

/// Arguments of `flipsnap solve`.
#[derive(clap::Args, Debug)]
pub struct SolveArgs {}

/// Runs the subcommand.
pub fn run(args: SolveArgs) -> Result<i32, Failure> {
    let _ = args;
    Err(Failure::input("solve: not implemented yet"))
}
