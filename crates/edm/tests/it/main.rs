//! The integration tests of `edm`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod accuracy;
mod api;
mod baselines;
mod calibrate_ga;
mod corrected;
mod fit;
mod following;
mod golden;
mod modes;
mod params;
mod profile;
mod properties;
