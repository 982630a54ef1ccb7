//! The integration tests of `pipeline`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

mod advise;
mod protocols;
mod report;
mod stages;
