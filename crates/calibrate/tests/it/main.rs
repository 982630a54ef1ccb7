//! The integration tests of `calibrate`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod bounds;
mod determinism;
mod early_abort;
mod errors;
mod functions;
mod stopping;
