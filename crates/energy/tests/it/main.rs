//! The integration tests of `energy`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod fastsim_reference;
mod road_load;
