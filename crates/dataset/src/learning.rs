//! Learning data: resampling runs to the model rate, windows, and train/validation/test splits.
//!
//! [`LearningData::prepare`] does the whole chain: resample every run (default 10 Hz → 1 Hz),
//! split the runs (by run, as in the paper's 66/5, or by participant, the stricter test), take
//! a validation part from the training side, fit the min–max scaler on the training runs only,
//! and cut scaled windows (default 30 s history, 5 s horizon) for each part.
//!
//! Splits are seeded and independent of the order of the runs' participants: participants are
//! drawn from their sorted ids.

use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use traces::learn::{MinMaxScaler, WindowSet, WindowSpec};
use traces::{Run, RunRules, derive};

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

/// How to split. Raw (file) form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
}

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
        )?;
        let n_test = match self.split {
            SplitSpec::Run { n_test, .. } | SplitSpec::Participant { n_test, .. } => n_test,
        };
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

/// Training, validation and test run indices (into [`LearningData::runs`]), pairwise
/// disjoint, each ascending.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LearningSplit {
    /// Training runs.
    pub train: Vec<usize>,
    /// Validation runs (from the training side of the test split).
    pub val: Vec<usize>,
    /// Test runs.
    pub test: Vec<usize>,
}

/// Everything a sequence model trains and is tested on.
///
/// The window sets are scaled with [`LearningData::scaler`]; a window's `origin.run` indexes
/// the matching index list of [`LearningData::split`] (for example
/// `split.train[train.origin[i].run]` is its run in [`LearningData::runs`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LearningData {
    /// The settings used.
    pub config: LearningConfig,
    /// The runs at the model rate, in input order.
    pub runs: Vec<Run>,
    /// Which runs are used for what.
    pub split: LearningSplit,
    /// Min–max scaler fit on the training runs only.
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
    pub fn prepare(runs: &[Run], config: &LearningConfig, seed: u64) -> Result<Self, DatasetError> {
        let runs = resample_runs(runs, config.dt_s)?;
        let split = match config.split {
            SplitSpec::Run { n_test, n_val } => {
                let outer = split_by_run(&runs, n_test, seed)?;
                validation(outer, n_val, |pool, n| {
                    check_count("validation runs", n, pool.len())?;
                    Ok(split_pool(pool, n, &mut rng_for(seed, VAL_STREAM)))
                })?
            }
            SplitSpec::Participant { n_test, n_val } => {
                let outer = split_by_participant(&runs, n_test, seed)?;
                validation(outer, n_val, |pool, n| {
                    split_participants(&runs, pool, n, &mut rng_for(seed, VAL_STREAM))
                })?
            }
        };
        let pick = |idx: &[usize]| -> Vec<&Run> { idx.iter().map(|&i| &runs[i]).collect() };
        let spec = config.windows;
        let scaler = MinMaxScaler::fit(&pick(&split.train), spec.d_tl_cap_m)?;
        let windows = |idx: &[usize]| -> Result<WindowSet, DatasetError> {
            let mut set = WindowSet::build(&pick(idx), spec)?;
            scaler.scale_set(&mut set);
            Ok(set)
        };
        let (train, val, test) = (
            windows(&split.train)?,
            windows(&split.val)?,
            windows(&split.test)?,
        );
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
        });
    }
    let s = inner(&outer.train, n_val)?;
    Ok(LearningSplit {
        train: s.train,
        val: s.test,
        test: outer.test,
    })
}
