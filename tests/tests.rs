//! The integration tests: one binary (faster to link), one module per area.

mod cli;
mod experiments;
mod flatness;
mod format;
mod golden;
mod output;
mod plot;
mod search;
mod sim;
mod translation;
mod util;
