//! The integration tests: one binary (faster to link), one module per area; shared helpers
//! in `util`, data files in `tests/data/`.

// As in the library (see `src/lib.rs`): index loops mirror the component formulas they
// check. And a test's oracle is a closure whose type is spelled once, where it is built.
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

mod bad_inputs;
mod batch;
mod cli;
mod experiments;
mod format;
mod golden;
mod output;
mod sim;
mod util;
