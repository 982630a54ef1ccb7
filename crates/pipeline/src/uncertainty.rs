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

/// Rows of an online-interval table: per model, channel and level, the coverage per step, with
/// `γ` (formatted by `gamma`), the last step's mean width and the largest saturated share.
fn online_table_rows<'a>(
    models: &'a [(String, &'a ModelScores)],
    rows_of: impl Fn(&'a ChannelScores) -> &'a [OnlineRow],
    gamma: impl Fn(f64) -> String,
) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    for (name, m) in models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            for row in rows_of(c) {
                let mut r = vec![
                    name.clone(),
                    format!(
                        "{ch} {:.0} % (γ {}, {}, {})",
                        100.0 * row.level,
                        gamma(row.gamma),
                        row.width.last().map_or_else(String::new, |&w| num(w)),
                        pct(row.saturated.iter().copied().fold(0.0, f64::max))
                    ),
                ];
                r.extend(row.coverage.iter().map(|&c| pct(c)));
                rows.push(r);
            }
        }
    }
    rows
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

/// Per window of the scaled windows `set`, the mean squared speed error over the horizon of
/// `m`'s forecasts, (m/s)².
fn speed_sq_errors(m: &Lstmed, set: &WindowSet) -> Result<Vec<f64>> {
    let known: &[f32] = if m.config().decoder_known() {
        &set.known
    } else {
        &[]
    };
    let mut y = m.predict_scaled_batch_plain(&set.x, known, set.len())?;
    m.scaler().unscale_outputs(&mut y);
    let mut actual = set.y.clone();
    m.scaler().unscale_outputs(&mut actual);
    let per = y.len() / set.len().max(1);
    Ok(y.chunks(per)
        .zip(actual.chunks(per))
        .map(|(p, a)| {
            let se: f64 = p
                .iter()
                .zip(a)
                .step_by(N_OUTPUTS)
                .map(|(p, a)| (f64::from(*p) - f64::from(*a)).powi(2))
                .sum();
            se / (per / N_OUTPUTS) as f64
        })
        .collect())
}

/// Speed RMSE over the horizon of `m`'s forecasts of the scaled windows `set`, m/s.
fn speed_rmse(m: &Lstmed, set: &WindowSet) -> Result<f64> {
    let se = speed_sq_errors(m, set)?;
    Ok((se.iter().sum::<f64>() / se.len().max(1) as f64).sqrt())
}

/// Whether the gain of `adapted` over `population` in squared speed error on the held-back
/// windows (in time order) is significant: the per-window differences averaged over blocks of
/// [`GUARD_BLOCK`] consecutive windows (overlapping windows of a run are far from independent;
/// blocks of that many seconds nearly are), and the blocks' mean at least [`GUARD_Z`] standard
/// errors above 0 (a one-sided test at 5 %). Fewer than two blocks are never significant.
fn significant_gain(population: &[f64], adapted: &[f64]) -> bool {
    let d: Vec<f64> = population
        .chunks(GUARD_BLOCK)
        .zip(adapted.chunks(GUARD_BLOCK))
        .filter(|(p, _)| p.len() == GUARD_BLOCK)
        .map(|(p, a)| p.iter().zip(a).map(|(p, a)| p - a).sum::<f64>() / GUARD_BLOCK as f64)
        .collect();
    let b = d.len() as f64;
    if d.len() < 2 {
        return false;
    }
    let mean = d.iter().sum::<f64>() / b;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (b - 1.0);
    mean > 0.0 && mean >= GUARD_Z * (var / b).sqrt()
}

/// The oracle's 5-s speed RMSE on the windows `set` of one run (`run`, at the model rate, and
/// `sr`, the recording it was resampled from): every window's origin is its last history
/// sample, the futures are read at the model rate's horizon steps, and the targets are the
/// model-rate speeds the forecasters are scored against, m/s. `None` when the recording is not
/// the run the study generated (a planted fault that was kept).
fn oracle_rmse(
    truth: &dataset::study::GroundTruth,
    route: &traces::Route,
    sr: &crate::data::StudyRun,
    run: &Run,
    set: &WindowSet,
) -> Result<Option<OracleRow>> {
    let (history, horizon) = (set.spec.history, set.spec.horizon);
    let raw_dt = sr.run.dt_s();
    let ratio = (run.dt_s() / raw_dt).round() as usize;
    let c = run.channels();
    let mut origins = Vec::with_capacity(set.len());
    let mut actual = Vec::with_capacity(set.len() * horizon);
    for o in &set.origin {
        let j0 = o.start + history - 1;
        origins.push(((c.t_s[j0] - sr.run.channels().t_s[0]) / raw_dt).round() as usize);
        actual.extend((1..=horizon).map(|h| c.v_mps[j0 + h]));
    }
    let horizons: Vec<usize> = (1..=horizon).map(|h| h * ratio).collect();
    use dataset::study::Knowledge;
    let rmse = |knowledge: Knowledge| -> std::result::Result<Option<f64>, dataset::DatasetError> {
        let cfg = dataset::study::OracleConfigRaw {
            paths: ORACLE_PATHS,
            seed: ORACLE_SEED,
            knowledge,
        }
        .check()?;
        let f = truth.forecast(route, &sr.advisory, &sr.run, &origins, &horizons, &cfg)?;
        Ok(f.limit_mse(&actual).map(f64::sqrt))
    };
    let (own, (participant, population)) = rayon::join(
        || rmse(Knowledge::Run),
        || {
            rayon::join(
                || rmse(Knowledge::Participant),
                || rmse(Knowledge::Population),
            )
        },
    );
    oracle_outcome(run.run_id(), own, participant, population)
}

/// One oracle result per knowledge ([`OracleRow`]'s order) → the row: `None` when the run's
/// replay does not match its recording (a kept run that is not the one generated, say a
/// planted fault the outlier rule let through: the other participants still have theirs);
/// any other error is the stage's.
fn oracle_outcome(
    run_id: &str,
    own: std::result::Result<Option<f64>, dataset::DatasetError>,
    participant: std::result::Result<Option<f64>, dataset::DatasetError>,
    population: std::result::Result<Option<f64>, dataset::DatasetError>,
) -> Result<Option<OracleRow>> {
    match (own, participant, population) {
        (Err(dataset::DatasetError::ReplayMismatch { .. }), _, _) => Ok(None),
        (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => {
            Err(PipelineError::from(e).in_run(Stage::Adaptation, run_id))
        }
        (Ok(Some(run)), Ok(Some(participant)), Ok(Some(population))) => Ok(Some(OracleRow {
            run,
            participant,
            population,
        })),
        _ => Err(PipelineError::Empty {
            stage: Stage::Adaptation,
            what: format!("no oracle windows in run {run_id}"),
        }),
    }
}

/// Runs the adaptation stage on the uncertainty stage's population model (one progress unit
/// per test participant).
pub fn adaptation(
    data: &StudyData,
    u: &Uncertainty,
    progress: &mut impl Progress,
) -> Result<AdaptationResults> {
    let ld = &u.learning;
    let set = &ld.test;
    let model = &u.model;
    // Test runs by driver, in data order.
    let mut by_driver: BTreeMap<&str, Vec<(usize, usize)>> = BTreeMap::new();
    for (k, &ri) in ld.split.test.iter().enumerate() {
        by_driver
            .entry(ld.runs[ri].driver_id())
            .or_default()
            .push((ri, k));
    }
    let mut rows = Vec::new();
    for (driver, mut runs) in by_driver {
        runs.sort_unstable();
        let [(ra, ka), (re, ke), ..] = runs[..] else {
            continue;
        };
        let of = |k: usize| -> Vec<usize> {
            (0..set.len()).filter(|&w| set.origin[w].run == k).collect()
        };
        let first = set.select(&of(ka));
        let defaults = lstmed::AdaptConfigRaw::default();
        // The guard compares what the stage is judged on, the speed RMSE, on the held-back end
        // of the first run (the part `lstmed::adapt` stops on); the other run is never seen.
        let (_, holdback) = lstmed::split_run(&first, defaults.holdout)?;
        let hb_errors = speed_sq_errors(model, &holdback)?;
        let hb_population = speed_rmse(model, &holdback)?;
        let mut best: Option<(f64, f64, Vec<f64>, lstmed::Adapted)> = None;
        for lr in ADAPT_LRS {
            let cfg = lstmed::AdaptConfigRaw { lr, ..defaults }.check()?;
            let a = lstmed::adapt(model, &cfg, &first)?;
            let (hb, errors) = if a.kept_population {
                (f64::INFINITY, Vec::new())
            } else {
                let e = speed_sq_errors(&a.model, &holdback)?;
                ((e.iter().sum::<f64>() / e.len().max(1) as f64).sqrt(), e)
            };
            if best.as_ref().is_none_or(|(_, b, _, _)| hb < *b) {
                best = Some((lr, hb, errors, a));
            }
        }
        let Some((lr, mut hb_adapted, errors, mut adapted)) = best else {
            continue;
        };
        // Holding back a quarter of one run leaves a hundred-odd windows: a small gain there is
        // noise, and the other run (another advisory) does not share it.
        if !hb_adapted.is_finite() {
            hb_adapted = hb_population;
        }
        if hb_adapted >= hb_population || !significant_gain(&hb_errors, &errors) {
            adapted.kept_population = true;
            adapted.model = model.clone();
        } else {
            // A significant gain on the first run may still be that run's (its advisory's):
            // half the fine-tuning's step in weight space keeps part of it and risks half.
            adapted.model = model.interpolate(&adapted.model, ADAPT_BLEND)?;
        }
        let other = set.select(&of(ke));
        let rmse = |m: &Lstmed| speed_rmse(m, &other);
        let eval_1hz = &ld.runs[re];
        let sr = data
            .run(eval_1hz.run_id())
            .ok_or_else(|| PipelineError::Missing {
                stage: Stage::Adaptation,
                run_id: eval_1hz.run_id().to_owned(),
                what: "recorded run",
            })?;
        let drive = |m: &Lstmed| -> Result<f64> {
            let max = crate::eval::protocol3::MAX_DURATION_FACTOR * sr.run.duration_s();
            let r = lstmed::rollout(
                m,
                &data.route,
                &sr.advisory,
                lstmed::SeedHistory::Recorded(eval_1hz),
                eval_1hz.dt_s(),
                max,
            )?;
            let d = Drive::align(&r, eval_1hz, sr.run.duration_s());
            Ok(metrics::rmse(&d.v, &d.v_rec)?)
        };
        let ceiling_cfg = lstmed::AdaptConfigRaw {
            lr: ADAPT_LRS[ADAPT_LRS.len() - 1],
            ..lstmed::AdaptConfigRaw::default()
        }
        .check()?;
        let ceiling = lstmed::adapt_in_sample(model, &ceiling_cfg, &other)?;
        rows.push(AdaptationRow {
            driver: driver.to_owned(),
            adapt_run: ld.runs[ra].run_id().to_owned(),
            eval_run: eval_1hz.run_id().to_owned(),
            lr,
            kept_population: adapted.kept_population,
            holdback_population_rmse: hb_population,
            holdback_adapted_rmse: hb_adapted,
            population_rmse: rmse(model)?,
            adapted_rmse: rmse(&adapted.model)?,
            ceiling_rmse: rmse(&ceiling)?,
            population_drive_rmse: drive(model)?,
            adapted_drive_rmse: drive(&adapted.model)?,
            oracle: match &data.truth {
                Some(truth) => oracle_rmse(truth, &data.route, sr, eval_1hz, &other)?,
                None => None,
            },
        });
        progress.advance(Stage::Adaptation, 1, driver);
    }
    if rows.is_empty() {
        return Err(PipelineError::Empty {
            stage: Stage::Adaptation,
            what: "no test participant with two runs".to_owned(),
        });
    }
    let changes: Vec<f64> = rows
        .iter()
        .map(|r| r.adapted_rmse / r.population_rmse - 1.0)
        .collect();
    let mean_change = changes.iter().sum::<f64>() / changes.len() as f64;
    let worst_change = changes.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ceiling_mean_change = rows
        .iter()
        .map(|r| r.ceiling_rmse / r.population_rmse - 1.0)
        .sum::<f64>()
        / rows.len() as f64;
    // Over the participants that have an oracle (all of a virtual study's, unless a kept run
    // is not the one generated).
    let mean_of = |f: &dyn Fn(&AdaptationRow) -> Option<f64>| {
        let v: Vec<f64> = rows.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let oracle_mean_change = mean_of(&|r| r.oracle.map(|o| o.run / r.population_rmse - 1.0));
    let habits_mean_change = mean_of(&|r| r.oracle.map(|o| o.participant / o.population - 1.0));
    let targets = vec![
        Target {
            name: format!(
                "5-s speed RMSE on the other run ≥ {:.0} % lower, mean over participants",
                100.0 * ADAPT_TARGET.0
            ),
            value: format!("{:+.1} %", 100.0 * mean_change),
            met: mean_change <= -ADAPT_TARGET.0,
        },
        Target {
            name: format!(
                "no participant worse by more than {:.0} %",
                100.0 * ADAPT_TARGET.1
            ),
            value: format!("worst {:+.1} %", 100.0 * worst_change),
            met: worst_change <= ADAPT_TARGET.1,
        },
    ];
    Ok(AdaptationResults {
        participants: rows,
        mean_change,
        worst_change,
        ceiling_mean_change,
        oracle_mean_change,
        habits_mean_change,
        targets,
    })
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

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

fn num(v: f64) -> String {
    metrics::fmt_num(v, 3)
}

fn table(header: &[String], rows: Vec<Vec<String>>) -> String {
    let mut t = metrics::MarkdownTable::new(header.iter().map(String::as_str));
    for row in rows {
        // Rows are built here with the header's width.
        let _ = t.push_row(row);
    }
    t.render()
}

fn targets_list(s: &mut String, targets: &[Target]) {
    use std::fmt::Write as _;
    for t in targets {
        let _ = writeln!(
            s,
            "- {}: {} — {}",
            t.name,
            t.value,
            if t.met { "met" } else { "**not met**" }
        );
    }
    s.push('\n');
}

/// The report's section on probabilistic forecasts and adaptation.
pub fn report_section(
    s: &mut String,
    u: Option<&UncertaintyResults>,
    a: Option<&AdaptationResults>,
) {
    use std::fmt::Write as _;
    let Some(u) = u else {
        return;
    };
    let sp = &u.split;
    let _ = writeln!(s, "## Probabilistic forecasts on held-out participants\n");
    let _ = writeln!(
        s,
        "A population LSTM trained for {} epochs on {} runs of the training participants of a \
         participant split; intervals calibrated (split conformal, per step) on {} windows of \
         the calibration participants' runs ({}), scored on {} windows of the test \
         participants' runs ({}). LSTM head: {}; the baselines' intervals come from their own \
         residuals on the same calibration windows.\n",
        sp.epochs,
        sp.train_runs,
        sp.calibration_windows,
        sp.calibration_runs.join(", "),
        sp.test_windows,
        sp.test_runs.join(", "),
        u.default_head.name()
    );
    let steps = u.lstm.values().next().map_or(0, |m| m.v.crps.len());
    let mut models: Vec<(String, &ModelScores)> = u
        .lstm
        .iter()
        .map(|(k, m)| (format!("LSTM ({})", k.name()), m))
        .collect();
    models.extend(u.baselines.iter().map(|(id, m)| (id.to_string(), m)));
    let step_cols = |what: &str| -> Vec<String> {
        let mut h = vec!["model".to_owned(), what.to_owned()];
        h.extend((1..=steps).map(|k| format!("{k} s")));
        h
    };
    let _ = writeln!(
        s,
        "Coverage per step, % (targets: 50 % intervals 47–53, 90 % intervals 88–92; the joint \
         row is the share of windows covered at all {steps} steps, CF-RNN's guarantee):\n"
    );
    let mut rows = Vec::new();
    for (name, m) in &models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            for row in &c.intervals {
                let label = match row.mode {
                    ConformalMode::Marginal => format!("{ch} {:.0} %", 100.0 * row.level),
                    ConformalMode::Joint => format!(
                        "{ch} {:.0} % joint (all steps {})",
                        100.0 * row.level,
                        pct(row.joint_coverage)
                    ),
                };
                let mut r = vec![name.clone(), label];
                r.extend(row.coverage.iter().map(|&c| pct(c)));
                rows.push(r);
            }
        }
    }
    s.push_str(&table(&step_cols("interval"), rows));
    let _ = writeln!(s, "\nMean interval width per step, m/s:\n");
    let mut rows = Vec::new();
    for (name, m) in &models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            for row in &c.intervals {
                let label = match row.mode {
                    ConformalMode::Marginal => format!("{ch} {:.0} %", 100.0 * row.level),
                    ConformalMode::Joint => format!("{ch} {:.0} % joint", 100.0 * row.level),
                };
                let mut r = vec![name.clone(), label];
                r.extend(row.width.iter().map(|&w| num(w)));
                rows.push(r);
            }
        }
    }
    s.push_str(&table(&step_cols("interval"), rows));
    let _ = writeln!(
        s,
        "\nOnline intervals (adaptive conformal inference): the same calibration scores, but \
         each test run's working level moves after every outcome that has become known (a \
         step-k outcome k s after its forecast), from the nominal level at the run's start. \
         The step size γ of each model and channel is chosen from {ACI_GAMMAS:?} on the \
         calibration participants alone (two folds by participant, each fold's runs given \
         online intervals from the other's scores; for each level the γ of the lowest mean interval \
         score wins). \
         Coverage per step, %; in brackets γ, the mean width at the last step, m/s, and the \
         largest share of windows of a step whose radius was held at the largest calibration \
         score, %:\n"
    );
    s.push_str(&table(
        &step_cols("interval"),
        online_table_rows(&models, |c| &c.online, |g| format!("{g}")),
    ));
    let _ = writeln!(
        s,
        "\nOnline intervals by DtACI (Gibbs and Candès 2024): one ACI expert per step size of \
         {:?}, the issued level their weighted mean, the weights moved by each expert's pinball \
         loss as outcomes become known (η {}, σ {}, the reference implementation's); nothing \
         is chosen on the calibration participants. In brackets the weight-averaged γ, the mean \
         width at the last step, m/s, and the largest saturated share, %:\n",
        metrics::DtAciConfigRaw::DEFAULT_GAMMAS,
        metrics::DtAciConfigRaw::DEFAULT_ETA,
        metrics::DtAciConfigRaw::DEFAULT_SIGMA,
    );
    s.push_str(&table(
        &step_cols("interval"),
        online_table_rows(&models, |c| &c.dtaci, |g| format!("{g:.3}")),
    ));
    let _ = writeln!(
        s,
        "\nCRPS per step, m/s (each model's distribution recalibrated on the calibration runs; \
         lower is better):\n"
    );
    let mut h = step_cols("channel");
    h.push("mean".to_owned());
    let mut rows = Vec::new();
    for (name, m) in &models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            let mut r = vec![name.clone(), ch.to_owned()];
            r.extend(c.crps.iter().map(|&v| num(v)));
            r.push(num(c.crps_mean));
            rows.push(r);
        }
    }
    s.push_str(&table(&h, rows));
    let _ = writeln!(s, "\nTargets (default head):\n");
    targets_list(s, &u.targets);
    let Some(a) = a else {
        return;
    };
    let _ = writeln!(s, "## Adaptation to one driver\n");
    let _ = writeln!(
        s,
        "The population model fine-tuned on each test participant's first run (learning rate \
         from {ADAPT_LRS:?} picked by the speed RMSE on the run's held-back end, its last 25 %; \
         the population model kept unless the gain there is significant: blocks of \
         {GUARD_BLOCK} windows, one-sided at 5 %; an adapted model is the population \
         weights moved {ADAPT_BLEND} of the way to the fine-tuned ones), scored on the \
         participant's \
         other run: 5-s speed RMSE (protocol 2) and the closed-loop drive's speed RMSE \
         (protocol 3), m/s. The held-back column is what the guard saw: population → adapted \
         speed RMSE on the first run's held-back end.\n"
    );
    let oracle = a.oracle_mean_change.is_some();
    let mut header: Vec<String> = [
        "participant",
        "adapted on",
        "scored on",
        "lr",
        "held-back",
        "5-s RMSE population",
        "5-s RMSE adapted",
        "change %",
        "ceiling (in-sample)",
    ]
    .iter()
    .map(|h| (*h).to_owned())
    .collect();
    if oracle {
        header.extend(
            [
                "limit: the run's driver",
                "its state, habits known",
                "its state, population",
            ]
            .map(str::to_owned),
        );
    }
    header.extend([
        "drive RMSE population".to_owned(),
        "drive RMSE adapted".to_owned(),
    ]);
    let rows = a
        .participants
        .iter()
        .map(|r| {
            let mut row = vec![
                r.driver.clone(),
                r.adapt_run.clone(),
                r.eval_run.clone(),
                if r.kept_population {
                    "kept population".to_owned()
                } else {
                    format!("{:e}", r.lr)
                },
                format!(
                    "{} → {}",
                    num(r.holdback_population_rmse),
                    num(r.holdback_adapted_rmse)
                ),
                num(r.population_rmse),
                num(r.adapted_rmse),
                format!("{:+.1}", 100.0 * (r.adapted_rmse / r.population_rmse - 1.0)),
                format!(
                    "{} ({:+.1} %)",
                    num(r.ceiling_rmse),
                    100.0 * (r.ceiling_rmse / r.population_rmse - 1.0)
                ),
            ];
            if oracle && r.oracle.is_none() {
                row.extend(["–", "–", "–"].map(str::to_owned));
            }
            if let Some(o) = r.oracle {
                row.push(format!(
                    "{} ({:+.1} %)",
                    num(o.run),
                    100.0 * (o.run / r.population_rmse - 1.0)
                ));
                row.push(format!(
                    "{} ({:+.1} %)",
                    num(o.participant),
                    100.0 * (o.participant / o.population - 1.0)
                ));
                row.push(num(o.population));
            }
            row.extend([num(r.population_drive_rmse), num(r.adapted_drive_rmse)]);
            row
        })
        .collect();
    s.push_str(&table(&header, rows));
    let _ = writeln!(
        s,
        "\nThe ceiling column fine-tunes the population model on the scored run itself (rate \
         {:e}, in-sample, no guard): the most one run of fine-tuning can lower that run's error. \
         Its mean change: {:+.1} %.\n",
        ADAPT_LRS[ADAPT_LRS.len() - 1],
        100.0 * a.ceiling_mean_change
    );
    if let (Some(m), Some(h)) = (a.oracle_mean_change, a.habits_mean_change) {
        let _ = writeln!(
            s,
            "The last three 5-s columns use the virtual study's own driver as the forecaster: \
             the run replayed from the study's seed to every window's origin, then the mean \
             speed of {ORACLE_PATHS} futures with fresh attention noise, the Monte Carlo part of \
             the error removed. *The run's driver* knows the run's traits and the driver's \
             whole hidden state: no forecaster that sees only recordings, adapted or not, beats \
             it in expectation (mean change against the population model {:+.1} %). The other \
             two keep that state but draw each future's driver: around the participant's \
             habits (what a perfect adaptation to them could know; its change is against the \
             next column) or from the whole population, as if the history showed nothing of \
             the driver. Knowing the habits changes the error by {:+.1} % on average: an upper \
             estimate of what a driver's identity is worth to a 5-s forecast once the state is \
             known (a forecaster also reads the driver from the history).\n",
            100.0 * m,
            100.0 * h
        );
        let missing: Vec<&str> = a
            .participants
            .iter()
            .filter(|r| r.oracle.is_none())
            .map(|r| r.driver.as_str())
            .collect();
        if !missing.is_empty() {
            let _ = writeln!(
                s,
                "No oracle for {}: the scored run does not replay from the study's seed (a \
                 spoiled run the outlier rule kept); the means are over the others.\n",
                missing.join(", ")
            );
        }
    }
    let _ = writeln!(s, "Targets:\n");
    targets_list(s, &a.targets);
}

#[cfg(test)]
mod tests {
    //! The choice of ACI's step size on the calibration folds, the adaptation guard's test, and
    //! the oracle's outcomes.

    use super::*;

    #[test]
    fn a_run_that_does_not_replay_has_no_oracle_and_other_errors_stop_the_stage() {
        let mismatch = || {
            Err(dataset::DatasetError::ReplayMismatch {
                run_id: "p01-r2".into(),
                step: 7,
                what: "spoiled".into(),
            })
        };
        let row = oracle_outcome("p01-r2", Ok(Some(0.1)), Ok(Some(0.2)), Ok(Some(0.3))).unwrap();
        assert_eq!(
            row,
            Some(OracleRow {
                run: 0.1,
                participant: 0.2,
                population: 0.3
            })
        );
        assert_eq!(
            oracle_outcome("p01-r2", mismatch(), mismatch(), mismatch()).unwrap(),
            None
        );
        let config = || {
            Err(dataset::DatasetError::Config {
                field: "oracle.paths".into(),
                value: 1.0,
                reason: "must lie in 2..=4096",
            })
        };
        let e = oracle_outcome("p01-r2", Ok(Some(0.1)), config(), Ok(Some(0.3))).unwrap_err();
        assert!(
            e.to_string().contains("p01-r2") && e.to_string().contains("oracle.paths"),
            "{e}"
        );
        let e = oracle_outcome("p01-r2", Ok(None), Ok(Some(0.2)), Ok(Some(0.3))).unwrap_err();
        assert!(e.to_string().contains("no oracle windows"), "{e}");
    }

    /// Two runs of `n` one-step windows, one per driver (fold 0 then fold 1), centre 0, whose
    /// absolute errors are the golden-ratio sequence `frac(0.5 + i·0.618…)` (evenly spread over
    /// [0, 1) in any stretch, all distinct) times the run's scale.
    fn two_runs(n: usize, scales: [f64; 2]) -> (Vec<f64>, Vec<f64>, CalFolds) {
        let mut actual = Vec::new();
        for s in scales {
            actual.extend((0..n).map(|i| s * (0.5 + i as f64 * 0.618_033_988_749_895).fract()));
        }
        let folds = CalFolds {
            origin_s: (0..2 * n).map(|i| (i % n) as f64).collect(),
            runs: vec![n, n],
            fold: vec![0, 1],
        };
        (vec![0.0; 2 * n], actual, folds)
    }

    #[test]
    fn a_drift_between_drivers_asks_for_a_larger_step() {
        // Errors 1.5 times larger in one fold: split intervals from the other fold cover far
        // too little or too much, and only a fast-moving level corrects it within 400 windows,
        // at either level.
        let (center, actual, folds) = two_runs(400, [1.0, 1.5]);
        let g = choose_gamma(&actual, &center, None, &actual, &folds, &[1.0]).unwrap();
        assert!(g.iter().all(|&g| g >= 0.01), "γ = {g:?}");
        // The same errors in both folds: every γ covers alike, and ties go to the smallest.
        let (center, actual, folds) = two_runs(400, [1.0, 1.0]);
        let g = choose_gamma(&actual, &center, None, &actual, &folds, &[1.0]).unwrap();
        assert!(g.iter().all(|&g| g <= ACI_GAMMA), "γ = {g:?}");
    }

    #[test]
    fn the_guard_accepts_a_steady_gain_and_refuses_noise() {
        // 40 windows, 4 blocks. A gain of 0.1 (m/s)² in every window, with the block means
        // 0.1 ± 0.01: t ≈ 17.
        let pop: Vec<f64> = (0..40).map(|i| 1.0 + 0.01 * f64::from(i % 3)).collect();
        let steady: Vec<f64> = pop
            .iter()
            .enumerate()
            .map(|(i, p)| p - 0.1 + if i < 10 { 0.01 } else { 0.0 })
            .collect();
        assert!(significant_gain(&pop, &steady));
        // Block means +0.5, −0.4, +0.5, −0.4: mean 0.05 against a standard error of 0.26.
        let noisy: Vec<f64> = pop
            .iter()
            .enumerate()
            .map(|(i, p)| p - if (i / 10) % 2 == 0 { 0.5 } else { -0.4 })
            .collect();
        assert!(!significant_gain(&pop, &noisy));
        // A steady loss, and fewer than two whole blocks, are never accepted.
        let worse: Vec<f64> = steady.iter().map(|a| a + 0.2).collect();
        assert!(!significant_gain(&pop, &worse));
        assert!(!significant_gain(&pop[..19], &steady[..19]));
    }

    #[test]
    fn one_driver_cannot_choose_and_gets_the_default() {
        let (center, actual, mut folds) = two_runs(50, [1.0, 3.0]);
        folds.fold = vec![0, 0];
        let g = choose_gamma(&actual, &center, None, &actual, &folds, &[1.0]).unwrap();
        assert_eq!(g, [ACI_GAMMA; 2]);
    }
}
