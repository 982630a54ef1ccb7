//! Driving data on disk and in memory: strict trace files (Parquet and CSV), route files (TOML),
//! advisory files (CSV), the built-in virtual driving-simulator study, and the learning data
//! (resampling, windows, splits) the learned model trains on.
//!
//! Invariant: this is the only crate that knows polars. Everything it reads is validated into
//! the `traces` types; every error names the file, and where it applies the run, row and column.
//! Every file it writes is written atomically (temporary file, then rename).

#![warn(missing_docs)]

mod advisory_file;
pub mod atomic;
mod error;
pub mod learning;
mod route_file;
pub mod study;
mod table;
mod trace_file;

pub use advisory_file::{parse_advisory, read_advisory, write_advisory};
pub use error::DatasetError;
pub use route_file::{parse_route, read_route, write_route};
pub use table::{TableColumn, write_table};
pub use trace_file::{ReadOptions, RunCheck, TraceFormat, check_runs, read_runs, write_runs};
