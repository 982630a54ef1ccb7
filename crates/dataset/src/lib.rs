//! dataset

#![warn(missing_docs)]
