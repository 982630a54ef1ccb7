//! edm

#![warn(missing_docs)]
