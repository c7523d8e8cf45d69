//! `flipsnap bench`.

use super::Failure;

/// Arguments of `flipsnap bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {}

/// Runs the subcommand.
pub fn run(args: BenchArgs) -> Result<i32, Failure> {
    let _ = args;
    Err(Failure::input("bench: not implemented yet"))
}
