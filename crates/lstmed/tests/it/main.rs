//! The integration tests of `lstmed`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod accel_input;
mod atomic_save;
mod config_ranges;
mod dad;
mod forecast;
mod model;
mod model_file;
mod ops_grad;
mod prob;
mod spat;
mod train;
