//! metrics

#![warn(missing_docs)]
