//! The crate's one error type.

use thiserror::Error;
use traces::TraceError;

/// Everything that can go wrong when building parameters, inputs or simulations.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum EdmError {
    /// A model parameter is not finite or lies outside its documented range.
    #[error("EDM parameter {name} = {value} is outside its allowed range [{min}, {max}]")]
    Param {
        /// Parameter name as in [`crate::PARAM_TABLE`].
        name: &'static str,
        /// The value found.
        value: f64,
        /// Lowest allowed value.
        min: f64,
        /// Highest allowed value.
        max: f64,
    },
    /// An IDM baseline parameter is not finite and positive.
    #[error("IDM parameter {name} = {value} must be finite and > 0")]
    IdmParam {
        /// Parameter name.
        name: &'static str,
        /// The value found.
        value: f64,
    },
    /// A genome has the wrong number of genes.
    #[error("genome has {got} genes, expected {expected} ({names})")]
    Genome {
        /// Genes expected.
        expected: usize,
        /// Genes given.
        got: usize,
        /// Gene names, comma-separated.
        names: String,
    },
    /// No named calibration has this name.
    #[error("unknown calibration {name:?}; known: {known}")]
    UnknownCalibration {
        /// The name asked for.
        name: String,
        /// Every known name, comma-separated.
        known: String,
    },
    /// A simulation option or start state is out of range.
    #[error("simulation option {field} = {value} is invalid: {reason}")]
    Option {
        /// Option name.
        field: &'static str,
        /// The value found.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A lead-vehicle trajectory is malformed.
    #[error("lead vehicle: {reason} (at sample {index})")]
    Lead {
        /// Sample index (from 0).
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A simulation did not reach the end of the route within its time budget.
    #[error(
        "simulation stopped at x = {x_m} m after {t_s} s without reaching the route's end at {length_m} m"
    )]
    DidNotFinish {
        /// Time reached, s.
        t_s: f64,
        /// Position reached, m.
        x_m: f64,
        /// Route length, m.
        length_m: f64,
    },
    /// A run, route or advisory was refused by the data model.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// The genetic algorithm refused its configuration or the problem.
    #[error(transparent)]
    Calibrate(#[from] calibrate::CalibrateError),
}
