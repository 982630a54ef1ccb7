//! Stages 6 and 7, uncertainty and adaptation, on held-out participants: a population LSTM
//! trained on the training participants of a seeded participant split, its probabilistic
//! heads, split-conformal intervals calibrated on the validation participants' runs, the EDM
//! and constant-speed baselines with intervals from their own residuals on the same runs, and
//! the population model adapted to each test participant from one run and scored on the other.
//!
//! Uncertainty: every model's 5-s forecasts of the calibration and test participants' windows;
//! each step's conformal radius from the calibration runs, at 50 % and 90 % marginally
//! (coverage per step) and at 90 % jointly (CF-RNN's Bonferroni: all five steps at once);
//! coverage and width per step and CRPS per step on the test runs. The LSTM's heads give a
//! centre and a scale per step (`lstmed::Dist`), the scores are `|y − centre| / scale`; the
//! baselines' scores are `|y − ŷ|`. The CRPS of every model is that of its distribution
//! recalibrated on the calibration runs: the LSTM's spread around its centre multiplied per
//! step by the factor that makes its central 50 % interval the conformal one, a baseline's a
//! Gaussian around its forecast with the RMS of its calibration residuals per step.
//!
//! Adaptation: per test participant, the first run in data order adapts the population model
//! (`lstmed::adapt`, the learning rate picked from [`ADAPT_LRS`] by the loss on the run's
//! held-back end), the second run scores both models: 5-s speed RMSE and the closed-loop
//! drive's speed RMSE against the recording.
//!
//! This file holds the constants and ties the parts together: the result types are in `types`,
//! the uncertainty stage and its figure in `stage`, the windows' grouping per run and their
//! forecasts in `group`, the intervals and scores in `intervals`, the adaptation stage in
//! `adapt`, the report sections in `report`.

// What `adapt`, `report` and `tests` take by `use super::*`.
use std::collections::BTreeMap;

use lstmed::Lstmed;
use metrics::ConformalMode;
use traces::Run;
use traces::learn::{N_OUTPUTS, WindowSet};

use crate::data::StudyData;
use crate::eval::Drive;
use crate::progress::{Progress, Stage};
use crate::{PipelineError, Result};

mod adapt;
mod group;
mod intervals;
mod report;
mod stage;
mod types;

pub use adapt::adaptation;
pub use report::report_section;
pub use stage::{figure, run};
pub use types::{
    AdaptationResults, AdaptationRow, BandSeries, ChannelScores, IntervalRow, ModelScores,
    OnlineRow, OracleRow, ParticipantSplit, Target, Uncertainty, UncertaintyResults,
};

/// Nominal coverages of the intervals.
pub const LEVELS: [f64; 2] = [0.5, 0.9];
/// Coverage targets per step: 50 % intervals within 47–53 %, 90 % within 88–92 %.
pub const COVERAGE_TARGETS: [(f64, f64); 2] = [(0.47, 0.53), (0.88, 0.92)];
/// CRPS target: the LSTM's horizon mean at most this share of the EDM's.
pub const CRPS_TARGET: f64 = 0.7;
/// Adaptation target: mean speed-RMSE reduction at least 10 %, no participant worse by 5 %.
pub const ADAPT_TARGET: (f64, f64) = (0.10, 0.05);
/// Step size `γ` of the online intervals (adaptive conformal inference) when the calibration
/// runs cannot be split in two folds by participant: Gibbs and Candès' value.
pub const ACI_GAMMA: f64 = metrics::AdaptiveConfigRaw::DEFAULT_GAMMA;
/// The step sizes the calibration participants choose from (two folds by participant: each
/// fold's runs get online intervals from the other fold's scores; the `γ` with the lowest mean
/// interval score over the windows, steps and folds wins for each level, ties to the smaller).
pub const ACI_GAMMAS: [f64; 6] = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05];
/// Windows per block of the adaptation guard's significance test (the windows are a second
/// apart, so ten seconds of driving).
pub const GUARD_BLOCK: usize = 10;
/// The guard's one-sided critical value: the standard normal's 95 % quantile.
pub const GUARD_Z: f64 = 1.644_853_626_951_472_2;
/// Futures per origin of the adaptation stage's oracle.
pub const ORACLE_PATHS: usize = 64;
/// Seed of the oracle's futures.
pub const ORACLE_SEED: u64 = 0x5EED_0AC1;

/// Weight of the fine-tuned weights in an adapted model, the rest the population model's
/// (`Lstmed::interpolate`, WiSE-FT): measured in docs/lstmed.md, "Adaptation to one driver".
pub const ADAPT_BLEND: f64 = 0.5;

/// Learning rates tried per participant; the held-back end of the first run picks one.
pub const ADAPT_LRS: [f64; 3] = [1e-4, 3e-4, 1e-3];
/// `Φ⁻¹(0.75)`: the half-width of a unit Gaussian's central 50 % interval.
const Z75: f64 = 0.674_489_750_196_081_7;

/// File stem of the band figure.
pub const FIGURE: &str = "forecast_bands";
/// What the band figure shows (the report's list of figures).
pub const FIGURE_WHAT: &str =
    "one held-out participant's run: 5-s speed forecasts with their 50 % and 90 % conformal bands";

#[cfg(test)]
mod tests;
