//! calibrate

#![warn(missing_docs)]
