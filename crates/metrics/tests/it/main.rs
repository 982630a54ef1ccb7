//! The integration tests of `metrics`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

mod adaptive;
mod dtaci;
mod figures;
mod probabilistic;
mod properties;
