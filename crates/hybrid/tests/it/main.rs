//! The integration tests of `hybrid`, one module per concern, linked into one test binary.

mod drive;
mod residual;
