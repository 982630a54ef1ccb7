//! lstmed

#![warn(missing_docs)]
