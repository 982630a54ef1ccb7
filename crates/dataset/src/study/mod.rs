//! The built-in virtual driving-simulator study (see docs/virtual-study.md). Coming with issue 4.
