//! The integration tests of `dataset`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

mod hardening;
mod learning;
mod learning_tail;
mod parquet_types;
mod stream;
mod study_driver;
mod study_edm;
mod study_generate;
mod study_golden;
mod study_oracle;
mod study_outliers;
mod study_realism;
mod trace_files;
