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
//! This file holds the types, the uncertainty stage and its figure; the adaptation stage is
//! in `adapt`, the report sections in `report`.

use std::collections::BTreeMap;
use std::ops::ControlFlow;

use dataset::learning::{LearningConfigRaw, LearningData, SplitSpec};
use lstmed::{Dist, HeadKind, Lstmed, ProbConfigRaw, ProbHead, Radii};
use metrics::{ConformalMode, ConformalRadii, PerStep};
use serde::{Deserialize, Serialize};
use traces::Run;
use traces::learn::{N_KNOWN, N_OUTPUTS, WindowSet};

use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::eval::forecasts::{Origin, physical};
use crate::eval::{Drive, TestCase};
use crate::progress::{Progress, Stage};
use crate::{ModelId, PipelineError, Plan, Result};

mod adapt;
mod report;

pub use adapt::adaptation;
pub use report::report_section;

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
    /// held-back end's squared speed error ([`GUARD_BLOCK`], [`GUARD_Z`]), or on
    /// `lstmed::adapt`'s own loss there.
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
    /// of [`ADAPT_LRS`] (in-sample: the most a run's worth of fine-tuning can give), m/s.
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
/// each window's origin and forecasting by the mean of [`ORACLE_PATHS`] futures, the Monte
/// Carlo part removed (`dataset::study::oracle`), by what the futures know of the driver, m/s.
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

/// The participant split's learning configuration: the plan's with the split replaced.
fn learning_config(
    plan: &Plan,
    u: &crate::plan::UncertaintyPlan,
) -> Result<dataset::learning::LearningConfig> {
    let l = plan.learning();
    let (w, dt) = (l.windows(), l.dt_s());
    Ok(LearningConfigRaw {
        dt_s: dt,
        history_s: w.history as f64 * dt,
        horizon_s: w.horizon as f64 * dt,
        split: SplitSpec::Participant {
            n_test: u.test_participants,
            n_val: u.val_participants,
        },
        accel: w.accel,
        spat_cap_s: w.spat_cap_s,
        ..LearningConfigRaw::default()
    }
    .check()?)
}

/// Forecasts of one group of runs (the calibration or the test runs), per run in split order,
/// flattened `[window, step]` per channel.
#[derive(Debug, Clone, Default)]
struct Group {
    /// Actual speed and error.
    actual: [Vec<f64>; 2],
    /// Baseline point forecasts by model.
    baselines: BTreeMap<ModelId, [Vec<f64>; 2]>,
    /// The LSTM's windows (indices into the group's window set), in the same order.
    windows: Vec<usize>,
    /// Per run: id and number of windows.
    runs: Vec<(String, usize)>,
    /// Time each window's forecast is made (the end of its history), s.
    origin_s: Vec<f64>,
}

/// Per run of `idx` (indices into `ld.runs`) in order, its windows in `set` and the
/// baselines' forecasts from the same origins.
fn group(
    data: &StudyData,
    ld: &LearningData,
    set: &WindowSet,
    idx: &[usize],
    edm: Option<edm::EdmParams>,
) -> Result<Group> {
    let spec = set.spec;
    let (h, p) = (spec.history, spec.horizon);
    let mut g = Group::default();
    for (k, &ri) in idx.iter().enumerate() {
        let run_1hz = &ld.runs[ri];
        let id = run_1hz.run_id();
        let sr = data.run(id).ok_or_else(|| PipelineError::Missing {
            stage: Stage::Uncertainty,
            run_id: id.to_owned(),
            what: "recorded run",
        })?;
        let windows: Vec<usize> = (0..set.len()).filter(|&w| set.origin[w].run == k).collect();
        let c = run_1hz.channels();
        let origins: Vec<Origin> = windows
            .iter()
            .map(|&w| {
                let i = set.origin[w].start + h - 1;
                Origin {
                    index: i,
                    t_s: c.t_s[i],
                }
            })
            .collect();
        let case = TestCase {
            id,
            run: &sr.run,
            run_1hz,
            advisory: &sr.advisory,
            edm: BTreeMap::new(),
            windows: windows.clone(),
            accel: spec.accel,
        };
        for model in [ModelId::EdmPopulation, ModelId::ConstantSpeed] {
            let params = if model.is_edm() { edm } else { None };
            let Some(pred) = model.predictor(params) else {
                continue;
            };
            let f = physical(model, pred.as_ref(), &data.route, &case, &origins, p)?;
            let e = g.baselines.entry(model).or_default();
            e[0].extend_from_slice(&f.v.pred);
            e[1].extend_from_slice(&f.err.pred);
            if model == ModelId::ConstantSpeed {
                g.actual[0].extend_from_slice(&f.v.actual);
                g.actual[1].extend_from_slice(&f.err.actual);
            }
        }
        g.runs.push((id.to_owned(), windows.len()));
        g.origin_s.extend(origins.iter().map(|o| o.t_s));
        g.windows.extend(windows);
    }
    Ok(g)
}

/// Scaled inputs of `windows` of `set`.
fn inputs(set: &WindowSet, windows: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let mut x = Vec::with_capacity(windows.len() * set.spec.history * set.spec.n_inputs());
    let mut k = Vec::with_capacity(windows.len() * set.spec.horizon * N_KNOWN);
    for &w in windows {
        x.extend_from_slice(set.x_of(w));
        k.extend_from_slice(set.known_of(w));
    }
    (x, k)
}

/// The LSTM's distributions of `windows` of `set`.
fn lstm_dist(model: &Lstmed, head: &ProbHead, set: &WindowSet, windows: &[usize]) -> Result<Dist> {
    let (x, k) = inputs(set, windows);
    let known: &[f32] = if model.config().decoder_known() {
        &k
    } else {
        &[]
    };
    let f = lstmed::features(model, &x, known, windows.len())?;
    Ok(head.dist(model, &f)?)
}

/// Channel `o` of a `[n, horizon, 2]` array.
fn channel(a: &[f64], o: usize) -> Vec<f64> {
    a.iter().skip(o).step_by(N_OUTPUTS).copied().collect()
}

/// Conformal radii of the three interval rows: 50 % and 90 % marginal, 90 % joint.
fn calibrate_rows(scores: &[f64], horizon: usize) -> Result<Vec<ConformalRadii>> {
    Ok(vec![
        ConformalRadii::calibrate(scores, horizon, 1.0 - LEVELS[0], ConformalMode::Marginal)?,
        ConformalRadii::calibrate(scores, horizon, 1.0 - LEVELS[1], ConformalMode::Marginal)?,
        ConformalRadii::calibrate(scores, horizon, 1.0 - LEVELS[1], ConformalMode::Joint)?,
    ])
}

/// How the test windows fall into runs and when their outcomes become known.
#[derive(Debug, Clone, Copy)]
struct Timing<'a> {
    /// Origin time of every test window, s.
    origin_s: &'a [f64],
    /// Lead time of every step, s.
    lead_s: &'a [f64],
    /// Windows per test run, in order.
    runs: &'a [usize],
}

impl<'a> Timing<'a> {
    /// The online-interval inputs of forecasts `center` (scaled by `scale`) of `actual`.
    fn forecasts(
        self,
        center: &'a [f64],
        scale: Option<&'a [f64]>,
        actual: &'a [f64],
    ) -> metrics::probabilistic::OnlineForecasts<'a> {
        metrics::probabilistic::OnlineForecasts {
            center,
            scale,
            actual,
            origin_s: self.origin_s,
            lead_s: self.lead_s,
            runs: self.runs,
        }
    }
}

/// The calibration runs' windows for choosing `γ`: origin times, windows per run and each
/// run's fold (by participant, alternating in sorted order).
#[derive(Debug, Clone)]
struct CalFolds {
    /// Origin time of every calibration window, s.
    origin_s: Vec<f64>,
    /// Windows per calibration run, in order.
    runs: Vec<usize>,
    /// Fold (0 or 1) of every calibration run.
    fold: Vec<usize>,
}

impl CalFolds {
    /// Folds of `group`'s runs by their drivers.
    fn of(group: &Group, driver_of: impl Fn(&str) -> String) -> Self {
        let drivers: Vec<String> = group.runs.iter().map(|(id, _)| driver_of(id)).collect();
        let mut unique = drivers.clone();
        unique.sort();
        unique.dedup();
        let fold = drivers
            .iter()
            .map(|d| unique.iter().position(|u| u == d).unwrap_or(0) % 2)
            .collect();
        Self {
            origin_s: group.origin_s.clone(),
            runs: group.runs.iter().map(|r| r.1).collect(),
            fold,
        }
    }
}

/// The element indices (`[window, step]` flattened with `horizon`) of fold `f`'s windows, or of
/// the other fold's; and the fold's origins and run lengths.
fn fold_parts(
    folds: &CalFolds,
    f: usize,
    horizon: usize,
) -> (Vec<usize>, Vec<usize>, Vec<f64>, Vec<usize>) {
    let (mut own, mut other, mut origin, mut runs) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut w = 0;
    for (r, &len) in folds.runs.iter().enumerate() {
        let elems = (w * horizon)..((w + len) * horizon);
        if folds.fold[r] == f {
            own.extend(elems);
            origin.extend_from_slice(&folds.origin_s[w..w + len]);
            runs.push(len);
        } else {
            other.extend(elems);
        }
        w += len;
    }
    (own, other, origin, runs)
}

/// Per level of [`LEVELS`], the `γ` of [`ACI_GAMMAS`] whose online intervals on each
/// calibration fold, calibrated on the other, have the lowest mean interval score (Gneiting and
/// Raftery's proper score of a central `1 − α` interval `[l, u]`:
/// `u − l + (2/α)·(l − y)⁺ + (2/α)·(y − u)⁺`, which rewards coverage and narrowness together;
/// coverage alone would always take the largest step, whose intervals swing widely);
/// [`ACI_GAMMA`] when the calibration runs do not make two folds. Each level chooses alone: a
/// fast level costs little at 50 %, where it never nears 0, and saturates at 90 %.
fn choose_gamma(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    folds: &CalFolds,
    lead_s: &[f64],
) -> Result<[f64; 2]> {
    let h = lead_s.len();
    let parts: Vec<_> = (0..2).map(|f| fold_parts(folds, f, h)).collect();
    if parts
        .iter()
        .any(|(own, other, _, _)| own.is_empty() || other.is_empty())
    {
        return Ok([ACI_GAMMA; 2]);
    }
    let pick = |v: &[f64], idx: &[usize]| -> Vec<f64> { idx.iter().map(|&i| v[i]).collect() };
    let mut best = [(f64::INFINITY, ACI_GAMMA); 2];
    for gamma in ACI_GAMMAS {
        let mut dev = [0.0; 2];
        for (own, other, origin, runs) in &parts {
            let cal = pick(scores, other);
            let (c, a) = (pick(center, own), pick(actual, own));
            let sc = scale.map(|s| pick(s, own));
            let timing = Timing {
                origin_s: origin,
                lead_s,
                runs,
            };
            for (j, level) in LEVELS.into_iter().enumerate() {
                let iv = online_intervals(&cal, &c, sc.as_deref(), &a, timing, gamma, level)?;
                let alpha = 1.0 - level;
                dev[j] += iv
                    .intervals
                    .lo
                    .iter()
                    .zip(&iv.intervals.hi)
                    .zip(&a)
                    .map(|((l, u), y)| u - l + 2.0 / alpha * ((l - y).max(0.0) + (y - u).max(0.0)))
                    .sum::<f64>()
                    / a.len() as f64;
            }
        }
        for (b, d) in best.iter_mut().zip(dev) {
            if d < b.0 {
                *b = (d, gamma);
            }
        }
    }
    Ok(best.map(|b| b.1))
}

/// Online intervals at nominal coverage `level` from the calibration `scores`, step size
/// `gamma`.
fn online_intervals(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    timing: Timing<'_>,
    gamma: f64,
    level: f64,
) -> Result<metrics::probabilistic::OnlineIntervals> {
    let cfg = metrics::AdaptiveConfigRaw {
        alpha: 1.0 - level,
        gamma,
    }
    .check()?;
    let f = timing.forecasts(center, scale, actual);
    Ok(metrics::probabilistic::adaptive_intervals(
        &cfg, scores, &f,
    )?)
}

/// Online intervals at every level of [`LEVELS`] from the calibration `scores`, step sizes
/// `gammas` (one per level).
fn online_rows(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    timing: Timing<'_>,
    gammas: [f64; 2],
) -> Result<Vec<OnlineRow>> {
    let mut rows = Vec::new();
    for (level, gamma) in LEVELS.into_iter().zip(gammas) {
        let on = online_intervals(scores, center, scale, actual, timing, gamma, level)?;
        let sc = on.intervals.scores(actual)?;
        rows.push(OnlineRow {
            level,
            gamma,
            coverage: sc.steps.iter().map(|s| s.coverage).collect(),
            width: sc.steps.iter().map(|s| s.mean_width).collect(),
            saturated: on.saturated,
        });
    }
    Ok(rows)
}

/// DtACI's online intervals (the reference implementation's settings) at every level of
/// [`LEVELS`] from the calibration `scores`.
fn dtaci_rows(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    timing: Timing<'_>,
) -> Result<Vec<OnlineRow>> {
    let f = timing.forecasts(center, scale, actual);
    let mut rows = Vec::new();
    for level in LEVELS {
        let cfg = metrics::DtAciConfigRaw::with_alpha(1.0 - level).check()?;
        let on = metrics::probabilistic::dtaci_intervals(&cfg, scores, &f)?;
        let sc = on.online.intervals.scores(actual)?;
        rows.push(OnlineRow {
            level,
            gamma: on.mean_gamma.iter().sum::<f64>() / on.mean_gamma.len().max(1) as f64,
            coverage: sc.steps.iter().map(|s| s.coverage).collect(),
            width: sc.steps.iter().map(|s| s.mean_width).collect(),
            saturated: on.online.saturated,
        });
    }
    Ok(rows)
}

/// Scores one channel on the test runs: intervals from `radii` (scaled by `scale` when given),
/// online intervals from the calibration `scores`, CRPS from `crps`, RMSE of `point`.
#[allow(clippy::too_many_arguments)]
fn channel_scores(
    radii: &[ConformalRadii],
    scores: &[f64],
    point: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    crps: PerStep<metrics::probabilistic::MeanScore>,
    timing: Timing<'_>,
    gammas: [f64; 2],
) -> Result<ChannelScores> {
    let horizon = timing.lead_s.len();
    let mut intervals = Vec::new();
    for r in radii {
        let iv = match scale {
            Some(s) => r.intervals_scaled(center, s)?,
            None => r.intervals(center)?,
        };
        let sc = iv.scores(actual)?;
        intervals.push(IntervalRow {
            level: 1.0 - r.alpha,
            mode: r.mode,
            coverage: sc.steps.iter().map(|s| s.coverage).collect(),
            width: sc.steps.iter().map(|s| s.mean_width).collect(),
            joint_coverage: iv.joint_coverage(actual)?,
            radii: r.radii.clone(),
        });
    }
    let crps_steps: Vec<f64> = crps.steps.iter().map(|s| s.mean).collect();
    Ok(ChannelScores {
        intervals,
        online: online_rows(scores, center, scale, actual, timing, gammas)?,
        dtaci: dtaci_rows(scores, center, scale, actual, timing)?,
        crps_mean: crps_steps.iter().sum::<f64>() / crps_steps.len() as f64,
        crps: crps_steps,
        rmse: metrics::rmse_per_step(point, actual, horizon)?,
    })
}

/// Per-step factor `r50 / Φ⁻¹(0.75)` of a 50 % radius in units of the scale.
fn recalibration(r50: &ConformalRadii) -> Vec<f64> {
    r50.radii.iter().map(|r| (r / Z75).max(1e-6)).collect()
}

/// The LSTM's scores of one head and channel.
fn lstm_channel(
    cal: &Dist,
    test: &Dist,
    cal_actual: &[f64],
    test_actual: &[f64],
    o: usize,
    timing: Timing<'_>,
    folds: &CalFolds,
) -> Result<(ChannelScores, Vec<ConformalRadii>)> {
    let h = test.horizon;
    let (cc, cs) = (channel(&cal.center, o), channel(&cal.scale, o));
    let scores = metrics::probabilistic::scaled_scores(&cc, &cs, cal_actual)?;
    let gammas = choose_gamma(&scores, &cc, Some(&cs), cal_actual, folds, timing.lead_s)?;
    let radii = calibrate_rows(&scores, h)?;
    let (tc, ts, tp) = (
        channel(&test.center, o),
        channel(&test.scale, o),
        channel(&test.point, o),
    );
    let factor = recalibration(&radii[0]);
    let crps = if test.quantiles.is_empty() {
        let sigma: Vec<f64> = ts
            .iter()
            .enumerate()
            .map(|(i, s)| s * factor[i % h])
            .collect();
        metrics::probabilistic::crps_gaussian_per_step(&tc, &sigma, test_actual, h)?
    } else {
        let k = test.levels.len();
        let mut q = Vec::with_capacity(tc.len() * k);
        for (i, c) in tc.iter().enumerate() {
            let (w, step) = (i / h, i % h);
            let base = ((w * h + step) * N_OUTPUTS + o) * k;
            for j in 0..k {
                q.push(c + factor[step] * (test.quantiles[base + j] - c));
            }
        }
        let levels = metrics::QuantileLevels::new(&test.levels)?;
        metrics::probabilistic::crps_quantiles_per_step(&levels, &q, test_actual, h)?
    };
    Ok((
        channel_scores(
            &radii,
            &scores,
            &tp,
            &tc,
            Some(&ts),
            test_actual,
            crps,
            timing,
            gammas,
        )?,
        radii,
    ))
}

/// A baseline's scores of one channel.
fn baseline_channel(
    cal_pred: &[f64],
    cal_actual: &[f64],
    pred: &[f64],
    actual: &[f64],
    timing: Timing<'_>,
    folds: &CalFolds,
) -> Result<ChannelScores> {
    let h = timing.lead_s.len();
    let scores = metrics::probabilistic::abs_scores(cal_pred, cal_actual)?;
    let radii = calibrate_rows(&scores, h)?;
    let mut ms = vec![0.0f64; h];
    for (i, s) in scores.iter().enumerate() {
        ms[i % h] += s * s;
    }
    let n = (scores.len() / h) as f64;
    let rms: Vec<f64> = ms.iter().map(|m| (m / n).sqrt().max(1e-6)).collect();
    let sigma: Vec<f64> = (0..pred.len()).map(|i| rms[i % h]).collect();
    let crps = metrics::probabilistic::crps_gaussian_per_step(pred, &sigma, actual, h)?;
    let gammas = choose_gamma(&scores, cal_pred, None, cal_actual, folds, timing.lead_s)?;
    channel_scores(
        &radii, &scores, pred, pred, None, actual, crps, timing, gammas,
    )
}

/// Runs the uncertainty stage (one progress unit per epoch of the population model).
pub fn run(
    plan: &Plan,
    u: &crate::plan::UncertaintyPlan,
    data: &StudyData,
    calibration: &Calibration,
    progress: &mut impl Progress,
) -> Result<Uncertainty> {
    let runs: Vec<Run> = data.bare_runs().cloned().collect();
    let ld = LearningData::prepare(
        &runs,
        Some(&data.route),
        &learning_config(plan, u)?,
        plan.seed(),
    )?;
    let empty = |what: &str| PipelineError::Empty {
        stage: Stage::Uncertainty,
        what: what.to_owned(),
    };
    if ld.test.is_empty() || ld.val.is_empty() {
        return Err(empty(
            "no test or calibration window in the participant split",
        ));
    }
    let cfg = lstmed::LstmedConfigRaw {
        epochs: u.epochs,
        ..plan.lstm().raw().clone()
    }
    .check()?;
    let mut observer = |s: &lstmed::EpochStats| {
        progress.advance(Stage::Uncertainty, 1, &format!("train {:.5}", s.train_loss));
        ControlFlow::Continue(())
    };
    let trained = lstmed::train(
        &cfg,
        &ld.scaler,
        &ld.train,
        &lstmed::TrainOptions::default(),
        &mut observer,
    )?;
    let model = trained.model;
    let h = cfg.horizon();
    let ids = |idx: &[usize]| -> Vec<&str> { idx.iter().map(|&i| ld.runs[i].run_id()).collect() };
    let train_ids = ids(&ld.split.train);
    let edm = calibration
        .speed_limit
        .median_params(&train_ids, plan.base_params())?;
    let cal = group(data, &ld, &ld.val, &ld.split.val, edm)?;
    let test = group(data, &ld, &ld.test, &ld.split.test, edm)?;

    let lead_s: Vec<f64> = (1..=h).map(|k| k as f64 * cfg.sample_step_s()).collect();
    let run_lengths: Vec<usize> = test.runs.iter().map(|r| r.1).collect();
    let timing = Timing {
        origin_s: &test.origin_s,
        lead_s: &lead_s,
        runs: &run_lengths,
    };
    let folds = CalFolds::of(&cal, |id| {
        data.run(id)
            .map_or_else(String::new, |r| r.run.driver_id().to_owned())
    });
    let defaults = ProbConfigRaw::default();
    let feats = lstmed::set_features(&model, &ld.train, defaults.max_windows, plan.seed())?;
    let mut lstm = BTreeMap::new();
    let mut default_model = None;
    let mut figure = None;
    for kind in HeadKind::ALL {
        let pc = ProbConfigRaw {
            kind,
            seed: plan.seed(),
            ..defaults.clone()
        }
        .check()?;
        let mut head = ProbHead::fit(&pc, &feats)?;
        let cal_d = lstm_dist(&model, &head, &ld.val, &cal.windows)?;
        let test_d = lstm_dist(&model, &head, &ld.test, &test.windows)?;
        let (v, rv) = lstm_channel(
            &cal_d,
            &test_d,
            &cal.actual[0],
            &test.actual[0],
            0,
            timing,
            &folds,
        )?;
        let (err, re) = lstm_channel(
            &cal_d,
            &test_d,
            &cal.actual[1],
            &test.actual[1],
            1,
            timing,
            &folds,
        )?;
        if kind == defaults.kind {
            for (i, level) in LEVELS.iter().enumerate() {
                head.radii.push(Radii {
                    coverage: *level,
                    v: rv[i].radii.iter().map(|&r| r as f32).collect(),
                    err: re[i].radii.iter().map(|&r| r as f32).collect(),
                });
            }
            // Times of the predicted samples of the first test run's forecasts.
            let first = &ld.runs[ld.split.test[0]];
            let n0 = test.runs.first().map_or(0, |r| r.1);
            let t: Vec<f64> = test.windows[..n0]
                .iter()
                .map(|&w| first.channels().t_s[ld.test.origin[w].start + cfg.history() + h - 1])
                .collect();
            figure = Some(band_series(&test, &test_d, &rv, h, cfg.sample_step_s(), t)?);
            default_model = Some(model.clone().with_prob_head(head)?);
        }
        lstm.insert(kind, ModelScores { v, err });
    }
    let mut baselines = BTreeMap::new();
    for (&id, cp) in &cal.baselines {
        let tp = test
            .baselines
            .get(&id)
            .ok_or_else(|| empty("a baseline forecast the calibration runs only"))?;
        let v = baseline_channel(
            &cp[0],
            &cal.actual[0],
            &tp[0],
            &test.actual[0],
            timing,
            &folds,
        )?;
        let err = baseline_channel(
            &cp[1],
            &cal.actual[1],
            &tp[1],
            &test.actual[1],
            timing,
            &folds,
        )?;
        baselines.insert(id, ModelScores { v, err });
    }
    let targets = uncertainty_targets(
        &lstm[&defaults.kind],
        baselines.get(&ModelId::EdmPopulation),
    );
    let results = UncertaintyResults {
        split: ParticipantSplit {
            test_runs: ids(&ld.split.test).into_iter().map(str::to_owned).collect(),
            calibration_runs: ids(&ld.split.val).into_iter().map(str::to_owned).collect(),
            train_runs: ld.split.train.len(),
            calibration_windows: cal.windows.len(),
            test_windows: test.windows.len(),
            epochs: trained.log.len(),
        },
        default_head: defaults.kind,
        lstm,
        baselines,
        targets,
    };
    Ok(Uncertainty {
        results,
        model: default_model.ok_or_else(|| empty("no default head"))?,
        learning: ld,
        figure,
    })
}

/// The first test run's forecasts at the last step with their bands.
fn band_series(
    test: &Group,
    d: &Dist,
    radii: &[ConformalRadii],
    h: usize,
    dt: f64,
    t: Vec<f64>,
) -> Result<BandSeries> {
    let (id, n) = test.runs.first().cloned().unwrap_or_default();
    let k = h - 1;
    let mut s = BandSeries {
        run_id: id,
        lead_s: h as f64 * dt,
        t,
        actual: Vec::new(),
        center: Vec::new(),
        band50: (Vec::new(), Vec::new()),
        band90: (Vec::new(), Vec::new()),
    };
    for w in 0..n {
        let i = (w * h + k) * N_OUTPUTS;
        let (c, sc) = (d.center[i], d.scale[i]);
        s.actual.push(test.actual[0][w * h + k]);
        s.center.push(c);
        let (r50, r90) = (radii[0].radii[k] * sc, radii[1].radii[k] * sc);
        s.band50.0.push(c - r50);
        s.band50.1.push(c + r50);
        s.band90.0.push(c - r90);
        s.band90.1.push(c + r90);
    }
    Ok(s)
}

/// The target "cover `lo`–`hi` at every step" of one row of per-step coverages.
fn coverage_target(what: &str, coverage: &[f64], (lo, hi): (f64, f64)) -> Target {
    let (min, max) = coverage
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &c| {
            (a.min(c), b.max(c))
        });
    Target {
        name: format!(
            "{what} cover {:.0}–{:.0} % at every step",
            100.0 * lo,
            100.0 * hi
        ),
        value: format!("{:.1}–{:.1} %", 100.0 * min, 100.0 * max),
        met: min >= lo && max <= hi,
    }
}

/// Coverage and CRPS targets of the default head.
fn uncertainty_targets(lstm: &ModelScores, edm: Option<&ModelScores>) -> Vec<Target> {
    let mut t = Vec::new();
    for (name, ch) in [("speed", &lstm.v), ("tracking error", &lstm.err)] {
        for (row, (lo, hi)) in ch.intervals.iter().take(2).zip(COVERAGE_TARGETS) {
            t.push(coverage_target(
                &format!(
                    "{name}: {:.0} % split-conformal intervals",
                    100.0 * row.level
                ),
                &row.coverage,
                (lo, hi),
            ));
        }
        for (row, (lo, hi)) in ch.online.iter().zip(COVERAGE_TARGETS) {
            t.push(coverage_target(
                &format!(
                    "{name}: {:.0} % online intervals (ACI, γ = {})",
                    100.0 * row.level,
                    row.gamma
                ),
                &row.coverage,
                (lo, hi),
            ));
        }
        for (row, (lo, hi)) in ch.dtaci.iter().zip(COVERAGE_TARGETS) {
            t.push(coverage_target(
                &format!(
                    "{name}: {:.0} % online intervals (DtACI)",
                    100.0 * row.level
                ),
                &row.coverage,
                (lo, hi),
            ));
        }
    }
    if let Some(e) = edm {
        for (name, l, b) in [
            ("speed", &lstm.v, &e.v),
            ("tracking error", &lstm.err, &e.err),
        ] {
            let ratio = l.crps_mean / b.crps_mean;
            t.push(Target {
                name: format!("{name}: CRPS ≤ {CRPS_TARGET}× the population EDM's, horizon mean"),
                value: format!("{ratio:.2}×"),
                met: ratio <= CRPS_TARGET,
            });
        }
    }
    t
}

/// File stem of the band figure.
pub const FIGURE: &str = "forecast_bands";
/// What the band figure shows (the report's list of figures).
pub const FIGURE_WHAT: &str =
    "one held-out participant's run: 5-s speed forecasts with their 50 % and 90 % conformal bands";

/// The band figure of the stage's first test run.
pub fn figure(series: &BandSeries) -> Result<crate::figures::NamedFigure> {
    let bands = [
        metrics::figure::Band {
            name: "90 % interval",
            lo: &series.band90.0,
            hi: &series.band90.1,
        },
        metrics::figure::Band {
            name: "50 % interval",
            lo: &series.band50.0,
            hi: &series.band50.1,
        },
    ];
    let figure = metrics::figure::band_figure(
        &format!(
            "Run {}: speed {:.0} s ahead with conformal intervals",
            series.run_id, series.lead_s
        ),
        ["time (s)", "speed (m/s)"],
        &series.t,
        &series.actual,
        &series.center,
        &bands,
        metrics::FigureSize::DEFAULT,
    )?;
    Ok(crate::figures::NamedFigure {
        name: FIGURE,
        figure,
    })
}

#[cfg(test)]
mod tests;
