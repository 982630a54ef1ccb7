//! The integration tests of `advisory`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod bad_input;
mod convergence;
mod eco;
mod human;
mod knots;
mod limit;
