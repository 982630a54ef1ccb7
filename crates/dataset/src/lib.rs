//! Driving data on disk and in memory: strict trace files (Parquet and CSV), route files (TOML),
//! advisory files (CSV), the built-in virtual driving-simulator study, and the learning data
//! (resampling, windows, splits) the learned model trains on.
//!
//! Invariant: this is the only crate that knows polars. Everything it reads is validated into
//! the `traces` types; every error names the file, and where it applies the run, row and column.
//! Every file it writes is written atomically (temporary file, then rename).
//!
//! Read the committed two-run trace fixture, generate a small virtual study on the committed
//! route (the advisories come from the `edm` crate, a dev-dependency here), and cut 1 Hz
//! learning windows (30 s history, 5 s horizon) from the study's runs:
//!
//! ```
//! use dataset::learning::{LearningConfigRaw, LearningData, SplitSpec};
//! use dataset::study::{self, StudyConfigRaw};
//! use dataset::{ReadOptions, read_runs};
//! use traces::RouteSpec;
//!
//! let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures");
//! let fixture = read_runs(format!("{root}/traces-small.csv"), &ReadOptions::default())?;
//! assert_eq!(fixture.len(), 2);
//! assert_eq!(fixture[0].run_id(), "demo-r1");
//!
//! let text = std::fs::read_to_string(format!("{root}/route.toml"))?;
//! let route = toml::from_str::<RouteSpec>(&text)?.check()?;
//! let advisories = edm::calibrations()
//!     .iter()
//!     .map(|c| edm::advisory_for_route(&route, &c.params, 0.1))
//!     .collect::<Result<Vec<_>, _>>()?;
//! let config = StudyConfigRaw { participants: 3, bad_runs: 1, ..StudyConfigRaw::default() };
//! let s = study::generate(&route, &advisories, &config.check()?, 7)?;
//! assert_eq!((s.runs.len(), s.removed.len()), (5, 1)); // 3 × 2 drives, the spoiled one removed
//!
//! let learning = LearningConfigRaw {
//!     split: SplitSpec::Run { n_test: 1, n_val: 1 },
//!     ..LearningConfigRaw::default()
//! };
//! let data = LearningData::prepare(&s.runs, Some(&route), &learning.check()?, 7)?;
//! assert_eq!(
//!     (data.split.train.len(), data.split.val.len(), data.split.test.len()),
//!     (3, 1, 1)
//! );
//! // One window per 1 s start that leaves 30 s of history and 5 s of horizon inside its run.
//! let windows = |runs: &[usize]| -> usize {
//!     runs.iter().map(|&i| data.runs[i].len() - 35 + 1).sum()
//! };
//! assert_eq!(data.train.len(), windows(&data.split.train));
//! assert_eq!(data.val.len(), windows(&data.split.val));
//! assert_eq!(data.test.len(), windows(&data.split.test));
//! assert!(data.train.len() > 1000);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

mod advisory_file;
pub mod atomic;
mod error;
pub mod learning;
mod route_file;
mod stream_write;
pub mod study;
mod table;
mod trace_file;

pub use advisory_file::{parse_advisory, read_advisory, write_advisory};
pub use error::DatasetError;
pub use route_file::{parse_route, read_route, write_route};
pub use stream_write::{TableWriter, TraceWriter};
pub use table::{ColumnKind, TableColumn, merge_tables, read_table_columns, write_table};
pub use trace_file::{
    BATCH_ROWS, ReadOptions, RunCheck, RunStream, TraceFormat, check_runs, read_runs, write_runs,
};
