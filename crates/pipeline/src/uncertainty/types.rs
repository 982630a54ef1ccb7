//! The result types of the uncertainty and adaptation stages: the participant split, the
//! interval, online-interval and CRPS scores per model and channel, the adaptation rows, the
//! targets, and the band figure's series.

use std::collections::BTreeMap;

use dataset::learning::LearningData;
use lstmed::{HeadKind, Lstmed};
use metrics::ConformalMode;
use serde::{Deserialize, Serialize};

use crate::ModelId;

/// Which runs the stage used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantSplit {
    /// Test runs (all runs of the test participants).
    pub test_runs: Vec<String>,
    /// Calibration runs (all runs of the validation participants).
    pub calibration_runs: Vec<String>,
    /// Training runs.
    pub train_runs: usize,
    /// Calibration windows.
    pub calibration_windows: usize,
    /// Test windows.
    pub test_windows: usize,
    /// Epochs the population model ran.
    pub epochs: usize,
}

/// One interval level of one model and channel on the test runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntervalRow {
    /// Nominal coverage (0.5, 0.9).
    pub level: f64,
    /// `marginal` (per step) or `joint` (all steps at once).
    pub mode: ConformalMode,
    /// Coverage per step.
    pub coverage: Vec<f64>,
    /// Mean width per step, m/s.
    pub width: Vec<f64>,
    /// Share of windows covered at every step.
    pub joint_coverage: f64,
    /// Conformal radius per step (m/s for a baseline, units of the scale for the LSTM).
    pub radii: Vec<f64>,
}

/// One level of one model's online intervals (adaptive conformal inference, restarted at every
/// test run) on the test runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineRow {
    /// Nominal coverage (0.5, 0.9).
    pub level: f64,
    /// Step size `γ` of the working level.
    pub gamma: f64,
    /// Coverage per step.
    pub coverage: Vec<f64>,
    /// Mean width per step, m/s.
    pub width: Vec<f64>,
    /// Share of windows per step whose radius was held at the largest calibration score.
    pub saturated: Vec<f64>,
}

/// One model's probabilistic scores for one channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelScores {
    /// Intervals: 50 % and 90 % marginal, 90 % joint.
    pub intervals: Vec<IntervalRow>,
    /// Online intervals at 50 % and 90 % per step: the split-conformal scores of the
    /// calibration runs, each test run's working level updated as its outcomes become known.
    pub online: Vec<OnlineRow>,
    /// The same with DtACI (experts over a grid of step sizes, weighted online; no `γ` chosen
    /// beforehand); `gamma` is the weight-averaged step size over windows and steps.
    pub dtaci: Vec<OnlineRow>,
    /// CRPS per step, m/s.
    pub crps: Vec<f64>,
    /// CRPS averaged over the horizon, m/s.
    pub crps_mean: f64,
    /// Point-forecast RMSE per step, m/s.
    pub rmse: Vec<f64>,
}

/// A model's scores for speed and tracking error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelScores {
    /// Speed.
    pub v: ChannelScores,
    /// Tracking error.
    pub err: ChannelScores,
}

/// A target and whether it was met.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What.
    pub name: String,
    /// The measured value, as shown.
    pub value: String,
    /// Met?
    pub met: bool,
}

/// What the uncertainty stage measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UncertaintyResults {
    /// The split.
    pub split: ParticipantSplit,
    /// The head the LSTM rows use (`lstmed::ProbConfigRaw::default`).
    pub default_head: HeadKind,
    /// The LSTM by head.
    pub lstm: BTreeMap<HeadKind, ModelScores>,
    /// The baselines.
    pub baselines: BTreeMap<ModelId, ModelScores>,
    /// The targets, for the default head.
    pub targets: Vec<Target>,
}

/// One test participant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptationRow {
    /// The participant.
    pub driver: String,
    /// Run that adapted the model.
    pub adapt_run: String,
    /// Run it was scored on.
    pub eval_run: String,
    /// Learning rate picked on the held-back end of the adaptation run.
    pub lr: f64,
    /// Whether the guard kept the population model: no rate beat it significantly on the
    /// held-back end's squared speed error ([`GUARD_BLOCK`](super::GUARD_BLOCK),
    /// [`GUARD_Z`](super::GUARD_Z)), or on `lstmed::adapt`'s own loss there.
    pub kept_population: bool,
    /// Speed RMSE over the horizon on the held-back end of the adaptation run, population
    /// model, m/s: what the guard compares.
    pub holdback_population_rmse: f64,
    /// The same, the best rate's fine-tuned model before the guard (the population model's value
    /// when `lstmed::adapt` kept it at every rate), m/s.
    pub holdback_adapted_rmse: f64,
    /// 5-s speed RMSE on the other run, population model, m/s.
    pub population_rmse: f64,
    /// The same, adapted model, m/s.
    pub adapted_rmse: f64,
    /// The same, the population model fine-tuned on the scored run itself at the largest rate
    /// of [`ADAPT_LRS`](super::ADAPT_LRS) (in-sample: the most a run's worth of fine-tuning can
    /// give), m/s.
    pub ceiling_rmse: f64,
    /// Closed-loop drive's speed RMSE against the recording, population, m/s.
    pub population_drive_rmse: f64,
    /// The same, adapted, m/s.
    pub adapted_drive_rmse: f64,
    /// The virtual study's own driver as the forecaster of the other run (`None` for recorded
    /// runs, and for a kept run that is not the one generated).
    pub oracle: Option<OracleRow>,
}

/// 5-s speed RMSE on a participant's other run of the virtual study's own driver, replayed to
/// each window's origin and forecasting by the mean of [`ORACLE_PATHS`](super::ORACLE_PATHS)
/// futures, the Monte Carlo part removed (`dataset::study::oracle`), by what the futures know
/// of the driver, m/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OracleRow {
    /// The run's own traits: the lowest RMSE any forecaster can reach in expectation.
    pub run: f64,
    /// The participant's habits, the run's deviation from them drawn per future: what a
    /// perfect adaptation to the participant could know.
    pub participant: f64,
    /// Traits drawn from the population per future: the same state, nothing known of the
    /// driver.
    pub population: f64,
}

/// What the adaptation stage measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptationResults {
    /// Per test participant with two runs.
    pub participants: Vec<AdaptationRow>,
    /// Mean relative change of the 5-s speed RMSE (negative: better).
    pub mean_change: f64,
    /// Worst participant's relative change.
    pub worst_change: f64,
    /// Mean relative change of the in-sample ceiling ([`AdaptationRow::ceiling_rmse`]).
    pub ceiling_mean_change: f64,
    /// Mean relative change of the oracle ([`OracleRow::run`]) against the population model,
    /// over the participants that have one: the most any forecaster could gain (`None` for
    /// recorded runs).
    pub oracle_mean_change: Option<f64>,
    /// Mean relative change of [`OracleRow::participant`] against [`OracleRow::population`]:
    /// what knowing the participant's habits is worth when everything else is known.
    pub habits_mean_change: Option<f64>,
    /// The target.
    pub targets: Vec<Target>,
}

/// The stage's output beyond its results: the population model and what the figures need.
#[derive(Debug, Clone)]
pub struct Uncertainty {
    /// The numbers.
    pub results: UncertaintyResults,
    /// The population model with its default head and radii.
    pub model: Lstmed,
    /// The participant split's learning data.
    pub learning: LearningData,
    /// One test run's speed forecasts at the last step: `(t, actual, centre, lo50, hi50,
    /// lo90, hi90)`.
    pub figure: Option<BandSeries>,
}

/// The series of the band figure.
#[derive(Debug, Clone, PartialEq)]
pub struct BandSeries {
    /// The run.
    pub run_id: String,
    /// Lead time of the step shown, s.
    pub lead_s: f64,
    /// Times the forecasts are for, s.
    pub t: Vec<f64>,
    /// What happened.
    pub actual: Vec<f64>,
    /// Centre.
    pub center: Vec<f64>,
    /// 50 % band.
    pub band50: (Vec<f64>, Vec<f64>),
    /// 90 % band.
    pub band90: (Vec<f64>, Vec<f64>),
}
