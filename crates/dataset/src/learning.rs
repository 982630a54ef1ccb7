//! Learning data: resampling runs to the model rate, windows, and train/validation/test splits.
//!
//! [`LearningData::prepare`] does the whole chain: resample every run (default 10 Hz → 1 Hz),
//! split the runs (by run, as in the paper's 66/5, or by participant, the stricter test), take
//! a validation part from the training side, fit the min–max scaler on the training runs only,
//! and cut scaled windows (default 30 s history, 5 s horizon) for each part.
//!
//! The validation part is either whole runs ([`SplitSpec::Run`], [`SplitSpec::Participant`]:
//! those runs are not fitted on) or the end of every training run ([`SplitSpec::RunTail`], the
//! paper's split: every non-test run is fitted on, and early stopping reads windows from a time
//! block at the end of each, never sharing a sample with a training window).
//!
//! Splits are seeded and independent of the order of the runs' participants: participants are
//! drawn from their sorted ids.

use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use traces::learn::{MinMaxScaler, WindowSet, WindowSpec};
use traces::{Channels, Route, Run, RunRules, derive};

use crate::DatasetError;

/// RNG streams of a split seed: test part, then validation part.
const TEST_STREAM: u64 = 0;
const VAL_STREAM: u64 = 1;

/// Two disjoint sets of run indices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    /// Training runs, ascending.
    pub train: Vec<usize>,
    /// Test runs, ascending.
    pub test: Vec<usize>,
}

fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Draws `n_test` of `pool` (ascending indices) at random; the rest is training.
fn split_pool(pool: &[usize], n_test: usize, rng: &mut ChaCha8Rng) -> Split {
    let mut test: Vec<usize> = index::sample(rng, pool.len(), n_test)
        .into_iter()
        .map(|i| pool[i])
        .collect();
    test.sort_unstable();
    let train = pool
        .iter()
        .copied()
        .filter(|i| test.binary_search(i).is_err())
        .collect();
    Split { train, test }
}

fn check_count(what: &str, n: usize, of: usize) -> Result<(), DatasetError> {
    if n == 0 || n >= of {
        return Err(DatasetError::Split {
            reason: format!(
                "asked for {n} test {what} of {of}: need 1 ≤ n < {of}, so that both sides have some"
            ),
        });
    }
    Ok(())
}

/// Splits runs at random into `n_test` test runs and the rest (the paper: 66 train, 5 test).
pub fn split_by_run(runs: &[Run], n_test: usize, seed: u64) -> Result<Split, DatasetError> {
    check_count("runs", n_test, runs.len())?;
    let pool: Vec<usize> = (0..runs.len()).collect();
    Ok(split_pool(&pool, n_test, &mut rng_for(seed, TEST_STREAM)))
}

/// The sorted distinct driver ids of `runs[pool]`.
fn drivers_of<'a>(runs: &'a [Run], pool: &[usize]) -> Vec<&'a str> {
    let mut ids: Vec<&str> = pool.iter().map(|&i| runs[i].driver_id()).collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// Splits by participant within `pool`: all runs of `n_test` randomly drawn drivers go to test.
fn split_participants(
    runs: &[Run],
    pool: &[usize],
    n_test: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Split, DatasetError> {
    let ids = drivers_of(runs, pool);
    check_count("participants", n_test, ids.len())?;
    let mut chosen: Vec<&str> = index::sample(rng, ids.len(), n_test)
        .into_iter()
        .map(|i| ids[i])
        .collect();
    chosen.sort_unstable();
    let (test, train) = pool
        .iter()
        .partition(|&&i| chosen.binary_search(&runs[i].driver_id()).is_ok());
    Ok(Split { train, test })
}

/// Splits by participant: every run of `n_test_participants` randomly drawn drivers is a test
/// run, every other run a training run, so no participant is on both sides.
pub fn split_by_participant(
    runs: &[Run],
    n_test_participants: usize,
    seed: u64,
) -> Result<Split, DatasetError> {
    let pool: Vec<usize> = (0..runs.len()).collect();
    split_participants(
        runs,
        &pool,
        n_test_participants,
        &mut rng_for(seed, TEST_STREAM),
    )
}

/// How to split. Raw (file) form: `by = "run"`, `"participant"` or `"run_tail"` beside the
/// variant's fields.
///
/// Equality compares `val_fraction` bit for bit, so that `SplitSpec` stays [`Eq`] (a NaN
/// fraction equals itself; [`LearningConfigRaw::check`] refuses it anyway).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(tag = "by", rename_all = "snake_case", deny_unknown_fields)]
pub enum SplitSpec {
    /// Random runs: `n_test` runs for testing, `n_val` of the others for validation.
    Run {
        /// Test runs (paper: 5).
        n_test: usize,
        /// Validation runs taken from the training side (0: none).
        n_val: usize,
    },
    /// Random participants: all runs of `n_test` participants for testing, all runs of
    /// `n_val` of the others for validation.
    Participant {
        /// Test participants.
        n_test: usize,
        /// Validation participants taken from the training side (0: none).
        n_val: usize,
    },
    /// The paper's split: the same `n_test` test runs as [`SplitSpec::Run`] for the same seed,
    /// every other run a training run, and validation windows from the end of each training run.
    ///
    /// Boundary, per training run of `L` samples at the model rate, windows of `span =
    /// history + horizon` samples and stride `stride`: the validation block is the last
    /// `m = round(val_fraction · L)` samples, starting at `cut = L − m`. Of the windows the whole
    /// run gives (starts `0, stride, 2·stride, …` up to `L − span`), one starting at or after
    /// `cut` is a validation window, one with `start + span ≤ cut` (ending before the block) a
    /// training window, and the up to `span − 1` starts in between, whose windows straddle the
    /// boundary, are dropped. So a training and a validation window of a run start at least
    /// `span` samples apart and share no sample. A run that would give no window on one side
    /// of its boundary is not cut: all its windows are training windows (so the validation set
    /// can be empty, for example when every run is shorter than about `span / val_fraction`).
    RunTail {
        /// Test runs (paper: 5).
        n_test: usize,
        /// Share of each training run's samples, at its end, for validation (0 < f < 0.5).
        val_fraction: f64,
    },
}

impl PartialEq for SplitSpec {
    fn eq(&self, other: &Self) -> bool {
        use SplitSpec::{Participant, Run, RunTail};
        match (*self, *other) {
            (
                Run { n_test, n_val },
                Run {
                    n_test: t,
                    n_val: v,
                },
            )
            | (
                Participant { n_test, n_val },
                Participant {
                    n_test: t,
                    n_val: v,
                },
            ) => (n_test, n_val) == (t, v),
            (
                RunTail {
                    n_test,
                    val_fraction,
                },
                RunTail {
                    n_test: t,
                    val_fraction: f,
                },
            ) => n_test == t && val_fraction.to_bits() == f.to_bits(),
            _ => false,
        }
    }
}

// Sound: bitwise equality of the fraction is reflexive, unlike `f64`'s.
impl Eq for SplitSpec {}

/// Learning-data settings. Raw (file) form; times in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearningConfigRaw {
    /// Model step, s (1 Hz: 1.0).
    pub dt_s: f64,
    /// History fed to the encoder, s (paper: 30).
    pub history_s: f64,
    /// Horizon predicted, s (paper: 5).
    pub horizon_s: f64,
    /// Time between window starts, s.
    pub stride_s: f64,
    /// Distances to a light beyond this (and "no light ahead") read as this, m.
    pub d_tl_cap_m: f64,
    /// The split.
    pub split: SplitSpec,
    /// What the acceleration input is: `recorded` (the run's `a_mps2` channel) or
    /// `backward_difference` (of the model-rate speeds, as a closed-loop rollout computes it).
    pub accel: traces::learn::AccelInput,
    /// The SPaT input's cap, s (`WindowSpec::spat_cap_s`): absent, the paper's six inputs;
    /// present, a seventh input (the time until the light ahead changes phase, from the
    /// route's programs), which [`LearningData::prepare`] then needs the route for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spat_cap_s: Option<f64>,
}

impl Default for LearningConfigRaw {
    fn default() -> Self {
        let w = WindowSpec::default();
        Self {
            dt_s: 1.0,
            history_s: 30.0,
            horizon_s: 5.0,
            stride_s: 1.0,
            d_tl_cap_m: w.d_tl_cap_m,
            split: SplitSpec::Run {
                n_test: 5,
                n_val: 6,
            },
            accel: w.accel,
            spat_cap_s: None,
        }
    }
}

impl LearningConfigRaw {
    /// Checks the settings: the step is positive and every duration a whole number of steps.
    pub fn check(&self) -> Result<LearningConfig, DatasetError> {
        let dt = self.dt_s;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(DatasetError::Config {
                field: "learning.dt_s".into(),
                value: dt,
                reason: "must be finite and > 0",
            });
        }
        let steps = |field: &str, s: f64| -> Result<usize, DatasetError> {
            let n = (s / dt).round();
            if !(s.is_finite() && n >= 1.0 && (s / dt - n).abs() <= 1e-6 * n) {
                return Err(DatasetError::Config {
                    field: format!("learning.{field}"),
                    value: s,
                    reason: "must be a positive whole number of model steps (dt_s)",
                });
            }
            Ok(n as usize)
        };
        let spec = WindowSpec::new(
            steps("history_s", self.history_s)?,
            steps("horizon_s", self.horizon_s)?,
            steps("stride_s", self.stride_s)?,
            self.d_tl_cap_m,
        )?
        .with_accel(self.accel)
        .with_spat(self.spat_cap_s)
        .map_err(|_| DatasetError::Config {
            field: "learning.spat_cap_s".into(),
            value: self.spat_cap_s.unwrap_or(f64::NAN),
            reason: "must be finite with 0 < spat_cap_s ≤ 3600",
        })?;
        let n_test = match self.split {
            SplitSpec::Run { n_test, .. }
            | SplitSpec::Participant { n_test, .. }
            | SplitSpec::RunTail { n_test, .. } => n_test,
        };
        if let SplitSpec::RunTail { val_fraction, .. } = self.split {
            // Below one half, so the fitted part of a run stays the larger one.
            if !(val_fraction.is_finite() && val_fraction > 0.0 && val_fraction < 0.5) {
                return Err(DatasetError::Config {
                    field: "learning.split.val_fraction".into(),
                    value: val_fraction,
                    reason: "must be finite with 0 < val_fraction < 0.5",
                });
            }
        }
        if n_test == 0 {
            return Err(DatasetError::Config {
                field: "learning.split.n_test".into(),
                value: 0.0,
                reason: "must be ≥ 1",
            });
        }
        Ok(LearningConfig {
            dt_s: dt,
            windows: spec,
            split: self.split,
        })
    }
}

/// Checked learning-data settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearningConfig {
    dt_s: f64,
    windows: WindowSpec,
    split: SplitSpec,
}

impl Default for LearningConfig {
    /// 1 Hz, 30 s history, 5 s horizon, stride 1 s, by-run split 5 test / 6 validation.
    fn default() -> Self {
        let raw = LearningConfigRaw::default();
        Self {
            dt_s: raw.dt_s,
            windows: WindowSpec::default(),
            split: raw.split,
        }
    }
}

impl LearningConfig {
    /// Model step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Window geometry in model steps.
    pub fn windows(&self) -> WindowSpec {
        self.windows
    }

    /// The split.
    pub fn split(&self) -> SplitSpec {
        self.split
    }
}

/// Resamples every run to step `dt_s` ([`derive::resample`]).
pub fn resample_runs(runs: &[Run], dt_s: f64) -> Result<Vec<Run>, DatasetError> {
    let rules = RunRules::default();
    runs.iter()
        .map(|r| Ok(derive::resample(r, dt_s, &rules)?))
        .collect()
}

/// Training, validation and test run indices (into [`LearningData::runs`]), each ascending;
/// `train`, `val` and `test` pairwise disjoint, `val_tail` a subset of `train`.
///
/// `val` keeps its meaning under every split: the runs held out whole for validation (none
/// under [`SplitSpec::RunTail`], whose validation windows come from training runs, listed in
/// `val_tail`). [`LearningSplit::val_window_runs`] is the list the validation windows index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LearningSplit {
    /// Training runs (under [`SplitSpec::RunTail`], every non-test run).
    pub train: Vec<usize>,
    /// Validation runs, held out whole (from the training side of the test split); empty under
    /// [`SplitSpec::RunTail`].
    pub val: Vec<usize>,
    /// Test runs.
    pub test: Vec<usize>,
    /// Training runs whose end gave the validation windows ([`SplitSpec::RunTail`] only: the
    /// training runs long enough to give windows on both sides of their boundary); empty
    /// otherwise.
    pub val_tail: Vec<usize>,
}

impl LearningSplit {
    /// The runs [`LearningData::val`]'s windows come from, the list its `origin.run` indexes:
    /// `val_tail` under [`SplitSpec::RunTail`], `val` otherwise (at most one is non-empty).
    pub fn val_window_runs(&self) -> &[usize] {
        if self.val_tail.is_empty() {
            &self.val
        } else {
            &self.val_tail
        }
    }
}

/// Everything a sequence model trains and is tested on.
///
/// The window sets are scaled with [`LearningData::scaler`]; a window's `origin.run` indexes
/// the matching index list of [`LearningData::split`] (for example
/// `split.train[train.origin[i].run]` is its run in [`LearningData::runs`]; for validation
/// windows the list is [`LearningSplit::val_window_runs`]), and its `origin.start` is a sample
/// index of that whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct LearningData {
    /// The settings used.
    pub config: LearningConfig,
    /// The runs at the model rate, in input order.
    pub runs: Vec<Run>,
    /// Which runs are used for what.
    pub split: LearningSplit,
    /// Min–max scaler fit on the training runs only (under [`SplitSpec::RunTail`], on their
    /// samples before the validation block: see [`LearningData::prepare`]).
    pub scaler: MinMaxScaler,
    /// Scaled training windows.
    pub train: WindowSet,
    /// Scaled validation windows.
    pub val: WindowSet,
    /// Scaled test windows.
    pub test: WindowSet,
}

impl LearningData {
    /// Resamples, splits (seeded), fits the scaler on the training runs and cuts scaled windows.
    ///
    /// Under [`SplitSpec::RunTail`] the scaler is fit on the samples before each cut run's
    /// validation block (`0 .. cut`, the gap included) and on the whole of each uncut training
    /// run: the validation block stays unseen like a validation run under [`SplitSpec::Run`],
    /// so early stopping measures the model on samples that shaped nothing, not even the
    /// feature ranges.
    ///
    /// `route` is the runs' route, read only by a spec with the SPaT input (which needs it).
    pub fn prepare(
        runs: &[Run],
        route: Option<&Route>,
        config: &LearningConfig,
        seed: u64,
    ) -> Result<Self, DatasetError> {
        let runs = resample_runs(runs, config.dt_s)?;
        let spec = config.windows;
        let pick = |idx: &[usize]| -> Vec<&Run> { idx.iter().map(|&i| &runs[i]).collect() };
        let scaled = |mut set: WindowSet, scaler: &MinMaxScaler| {
            scaler.scale_set(&mut set);
            set
        };
        let (split, scaler, train, val) = match config.split {
            SplitSpec::RunTail {
                n_test,
                val_fraction,
            } => {
                let outer = split_by_run(&runs, n_test, seed)?;
                let tail = tail_split(&pick(&outer.train), route, spec, val_fraction)?;
                let val_tail = tail.cut.iter().map(|&(r, _)| outer.train[r]).collect();
                let scaler = fit_prefixes(&runs, &outer.train, &tail.cut, route, spec)?;
                let split = LearningSplit {
                    train: outer.train,
                    val: Vec::new(),
                    test: outer.test,
                    val_tail,
                };
                let (train, val) = (scaled(tail.train, &scaler), scaled(tail.val, &scaler));
                (split, scaler, train, val)
            }
            SplitSpec::Run { n_test, n_val } => {
                let outer = split_by_run(&runs, n_test, seed)?;
                let split = validation(outer, n_val, |pool, n| {
                    check_count("validation runs", n, pool.len())?;
                    Ok(split_pool(pool, n, &mut rng_for(seed, VAL_STREAM)))
                })?;
                whole_run_parts(&runs, split, route, spec)?
            }
            SplitSpec::Participant { n_test, n_val } => {
                let outer = split_by_participant(&runs, n_test, seed)?;
                let split = validation(outer, n_val, |pool, n| {
                    split_participants(&runs, pool, n, &mut rng_for(seed, VAL_STREAM))
                })?;
                whole_run_parts(&runs, split, route, spec)?
            }
        };
        let test = scaled(WindowSet::build(&pick(&split.test), route, spec)?, &scaler);
        Ok(Self {
            config: *config,
            runs,
            split,
            scaler,
            train,
            val,
            test,
        })
    }
}

/// The scaler and the scaled training and validation windows of a whole-run split.
fn whole_run_parts(
    runs: &[Run],
    split: LearningSplit,
    route: Option<&Route>,
    spec: WindowSpec,
) -> Result<(LearningSplit, MinMaxScaler, WindowSet, WindowSet), DatasetError> {
    let pick = |idx: &[usize]| -> Vec<&Run> { idx.iter().map(|&i| &runs[i]).collect() };
    let scaler = fit_scaler(&pick(&split.train), route, spec)?;
    let windows = |idx: &[usize]| -> Result<WindowSet, DatasetError> {
        let mut set = WindowSet::build(&pick(idx), route, spec)?;
        scaler.scale_set(&mut set);
        Ok(set)
    };
    let (train, val) = (windows(&split.train)?, windows(&split.val)?);
    Ok((split, scaler, train, val))
}

/// The unscaled windows of [`SplitSpec::RunTail`]'s training runs, split at each run's boundary.
struct TailSplit {
    /// Training windows; `origin.run` indexes the training runs.
    train: WindowSet,
    /// Validation windows; `origin.run` indexes `cut`.
    val: WindowSet,
    /// (Index into the training runs, first sample of the validation block) of every run cut,
    /// ascending.
    cut: Vec<(usize, usize)>,
}

/// Which side of its run's boundary a window falls on.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    Train,
    Gap,
    Val,
}

/// Cuts the windows of `train` runs at each run's validation block ([`SplitSpec::RunTail`]).
fn tail_split(
    train: &[&Run],
    route: Option<&Route>,
    spec: WindowSpec,
    val_fraction: f64,
) -> Result<TailSplit, DatasetError> {
    let all = WindowSet::build(train, route, spec)?;
    let boundary: Vec<usize> = train
        .iter()
        .map(|r| {
            let n = r.len();
            n - ((val_fraction * n as f64).round() as usize).min(n)
        })
        .collect();
    let side = |w: usize| {
        let o = all.origin[w];
        let cut = boundary[o.run];
        if o.start >= cut {
            Side::Val
        } else if o.start + spec.span() <= cut {
            Side::Train
        } else {
            Side::Gap
        }
    };
    // A run is cut only if it gives windows on both sides.
    let mut has = vec![(false, false); train.len()];
    for w in 0..all.len() {
        let h = &mut has[all.origin[w].run];
        match side(w) {
            Side::Train => h.0 = true,
            Side::Val => h.1 = true,
            Side::Gap => {}
        }
    }
    let is_cut = |r: usize| has[r] == (true, true);
    let (mut train_idx, mut val_idx) = (Vec::new(), Vec::new());
    for w in 0..all.len() {
        match (is_cut(all.origin[w].run), side(w)) {
            (false, _) | (true, Side::Train) => train_idx.push(w),
            (true, Side::Val) => val_idx.push(w),
            (true, Side::Gap) => {}
        }
    }
    let cut: Vec<(usize, usize)> = (0..train.len())
        .filter(|&r| is_cut(r))
        .map(|r| (r, boundary[r]))
        .collect();
    let mut val = all.select(&val_idx);
    for o in &mut val.origin {
        // Windows are in run order, so the search always finds the run.
        o.run = cut.partition_point(|&(r, _)| r < o.run);
    }
    Ok(TailSplit {
        train: all.select(&train_idx),
        val,
        cut,
    })
}

/// A min–max scaler fit on the training runs `train` (indices into `runs`), each whole except
/// the runs in `cut` (index into `train`, boundary), of which only samples `0 .. boundary`.
fn fit_prefixes(
    runs: &[Run],
    train: &[usize],
    cut: &[(usize, usize)],
    route: Option<&Route>,
    spec: WindowSpec,
) -> Result<MinMaxScaler, DatasetError> {
    let heads = cut
        .iter()
        .map(|&(r, end)| head(&runs[train[r]], end))
        .collect::<Result<Vec<_>, _>>()?;
    let mut fitted: Vec<&Run> = Vec::with_capacity(train.len());
    for (r, &i) in train.iter().enumerate() {
        fitted.push(match cut.binary_search_by_key(&r, |&(c, _)| c) {
            Ok(k) => &heads[k],
            Err(_) => &runs[i],
        });
    }
    fit_scaler(&fitted, route, spec)
}

/// The one scaler fit of this module, so that every split reads the features the same way.
fn fit_scaler(
    runs: &[&Run],
    route: Option<&Route>,
    spec: WindowSpec,
) -> Result<MinMaxScaler, DatasetError> {
    Ok(MinMaxScaler::fit_for(runs, route, &spec)?)
}

/// The first `n` (≥ 2) samples of `run`, fed to the same scaler fit as whole runs rather than
/// recomputing features here. No minimum duration: it is a fitting input, not a usable run.
fn head(run: &Run, n: usize) -> Result<Run, DatasetError> {
    let mut c = run.channels().clone();
    // Exhaustive, so a new channel fails to compile instead of being left long.
    let Channels {
        t_s,
        x_m,
        v_mps,
        a_mps2,
        v_ref_mps,
        v_limit_mps,
        d_tl_m,
        tl_phase,
        err_mps,
    } = &mut c;
    t_s.truncate(n);
    x_m.truncate(n);
    v_mps.truncate(n);
    a_mps2.truncate(n);
    v_ref_mps.truncate(n);
    v_limit_mps.truncate(n);
    d_tl_m.truncate(n);
    tl_phase.truncate(n);
    err_mps.truncate(n);
    let rules = RunRules::DEFAULT.without_min_duration();
    Ok(Run::new(run.run_id(), run.driver_id(), c, &rules)?)
}

/// Takes `n_val` validation runs out of the training side of `outer` with `inner`.
fn validation(
    outer: Split,
    n_val: usize,
    inner: impl FnOnce(&[usize], usize) -> Result<Split, DatasetError>,
) -> Result<LearningSplit, DatasetError> {
    if n_val == 0 {
        return Ok(LearningSplit {
            train: outer.train,
            val: Vec::new(),
            test: outer.test,
            val_tail: Vec::new(),
        });
    }
    let s = inner(&outer.train, n_val)?;
    Ok(LearningSplit {
        train: s.train,
        val: s.test,
        test: outer.test,
        val_tail: Vec::new(),
    })
}
