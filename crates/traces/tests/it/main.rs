//! The integration tests of `traces`, one module per concern, linked into one test binary
//! (one link and one set of generic instantiations instead of one per file).

mod accel_input;
mod learn_params;
mod model;
mod sanity;
mod spat;
