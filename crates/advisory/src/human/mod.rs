//! The human-aware design: the eco DP's time price and shape terms chosen so that the drive
//! *driver models* predict for the advisory is cheapest, rather than its perfect following.
//!
//! The advisory is an eco profile ([`crate::eco_at_price`]) with three design variables: the
//! comfort acceleration and deceleration it plans with (a lagging driver overshoots a steep
//! profile and burns energy catching up) and the margin on the lights' green windows (a driver
//! who is late by a few seconds should still meet green), plus the time price λ. For every
//! shape on the grid of [`DesignRaw`] the search finds, by bracketing and bisection, the
//! smallest λ whose predicted human travel time meets the budget (the shapes in parallel,
//! merged in grid order); each λ tried is scored by driving every model (in parallel over
//! the current rayon pool) and scoring the drives with the vehicle's road-load energy and [`traces::sanity`]. A design is admissible when every
//! model finishes, no model crosses a line on red, and the time statistic is within the budget;
//! the admissible design with the lowest energy statistic wins (ties to the first). The
//! statistic is the mean over the models or, for a robust advisory, a chosen quantile.
//!
//! Two optional searches follow the grid (both off by default; `docs/advisory.md`, "Widened
//! design variables"): *timing rounds*, which measure the models' delay behind the best plan
//! at every light ([`light_delays`]) and plan the best shape again with the lights' green
//! windows checked at the delayed time ([`crate::eco_at_price_timed`]); and a *knot
//! refinement*, CMA-ES over one speed scale per section between stop lines
//! ([`crate::knots::scale_sections`]) on the same statistic, inadmissible points penalised.
//!
//! Deterministic when the models are: the grid is walked in a fixed order, the drives are
//! collected in the order of the models and the refinement's CMA-ES is seeded, whatever the
//! thread count.

mod design;
mod prediction;
mod refine;
mod search;
mod timing;

pub use design::{
    Design, DesignRaw, MAX_BISECTION, MAX_CANDIDATES, MAX_REFINE_EVALUATIONS, MAX_TIMING_ROUNDS,
    statistic,
};
pub use prediction::{DriveScore, Prediction, predict, score};
pub use search::{Candidate, HumanAware, human_aware, human_aware_from};
pub use timing::{LIGHT_STOP_WINDOW_M, Passage, green_slack_s, light_delays, passages};

// Shared by two submodules each, so defined here where both see them.

/// Highest time price tried, J/s.
const LAMBDA_MAX: f64 = 1e6;
/// Speed at or below which a drive counts as at rest (as `traces::sanity`), m/s.
const REST_MPS: f64 = 0.1;
