//! The crate's one error type.

use thiserror::Error;
use traces::TraceError;

/// Everything that can go wrong making an advisory.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum AdvisoryError {
    /// A parameter or argument is not finite or lies outside its documented range.
    #[error("advisory parameter {field} = {value} is invalid: {reason}")]
    Param {
        /// Field name as in [`crate::AdvisoryParamsRaw`] (or the argument's name).
        field: &'static str,
        /// The value found.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// No profile on the grid satisfies the constraints up to this stage: the comfort bounds,
    /// the limits, the stops, the lights and the horizon leave no reachable speed.
    #[error("no feasible profile reaches {what} at x = {x_m} m: {reason}")]
    Infeasible {
        /// What stands at the stage: `signals[i]`, `stop sign`, `road` or `end`.
        what: String,
        /// Position of the stage, m.
        x_m: f64,
        /// Why nothing reaches it.
        reason: &'static str,
    },
    /// The travel-time budget is shorter than the fastest feasible plan on the grid.
    #[error(
        "travel-time budget {budget_s} s cannot be met: the fastest plan found takes {min_time_s} s"
    )]
    Budget {
        /// The budget asked for, s.
        budget_s: f64,
        /// Time of the plan at the highest time price searched, s.
        min_time_s: f64,
    },
    /// The grid would need more labels than the solver allows (a tiny `dx_m` or `dv_mps`).
    #[error(
        "grid too large: {stages} stages × {speeds} speeds × {labels} labels exceeds {max} labels"
    )]
    GridTooLarge {
        /// Stages along the route.
        stages: usize,
        /// Speeds on the grid.
        speeds: usize,
        /// Labels kept per state.
        labels: usize,
        /// Largest product allowed.
        max: usize,
    },
    /// The human-aware design or a prediction was given no driver model.
    #[error("no driver models: the human-aware design needs at least one")]
    NoDrivers,
    /// A driver model failed to drive an advisory.
    #[error("driver model {index} failed: {message}")]
    Driver {
        /// Index of the model in the slice given.
        index: usize,
        /// Its error, as text (the model crate's own type).
        message: String,
    },
    /// No point of the design grid meets the budget with every drive finished and no red
    /// crossing.
    #[error(
        "no human-aware design meets the travel-time budget {budget_s} s without a red crossing: the fastest predicted time was {fastest_s} s"
    )]
    NoDesign {
        /// The budget asked for, s.
        budget_s: f64,
        /// Fastest predicted time statistic met in the search, s.
        fastest_s: f64,
    },
    /// The refinement's optimiser refused its settings (`calibrate`'s error, as text).
    #[error("the knot refinement's optimiser failed: {0}")]
    Optimizer(String),
    /// An advisory, route or run refused by `traces`.
    #[error(transparent)]
    Trace(#[from] TraceError),
}
