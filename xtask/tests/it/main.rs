//! The integration tests of `xtask`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod cli;
mod cli_ranges;
mod energy_cli;
mod evaluate_cli;
mod lstmed_prob;
mod shard_cli;
mod tidy;
