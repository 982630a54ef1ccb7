//! traces

#![warn(missing_docs)]
