//! `flipsnap batch`.

use super::Failure;

/// Arguments of `flipsnap batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {}

/// Runs the subcommand.
pub fn run(args: BatchArgs) -> Result<i32, Failure> {
    let _ = args;
    Err(Failure::input("batch: not implemented yet"))
}
