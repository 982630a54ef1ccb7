//! Choosing the default configuration: train a grid of configurations on the same windows and
//! compare their validation RMSE in raw units, as the paper did.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use traces::learn::{MinMaxScaler, N_OUTPUTS, WindowSet};

use crate::data::Windows;
use crate::train::{EpochStats, TrainOptions, train_with_validation};
use crate::{LstmedConfig, LstmedConfigRaw, LstmedError, Result};

/// How a grid point did.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepResult {
    /// The configuration trained.
    pub config: LstmedConfig,
    /// Validation RMSE of the speed over every window and horizon step, m/s.
    pub val_rmse_v: f64,
    /// Validation RMSE of the tracking error, m/s.
    pub val_rmse_err: f64,
    /// Wall time of the training, s.
    pub seconds: f64,
    /// Epoch whose weights were kept.
    pub best_epoch: Option<usize>,
    /// Epochs run.
    pub epochs_run: usize,
}

/// Sweep options.
#[derive(Debug, Clone, Copy)]
pub struct SweepOptions {
    /// Trainings run at the same time, each on its own thread pool of `config.threads`
    /// threads (2 on a two-core machine with `threads = 1`).
    pub jobs: usize,
}

impl Default for SweepOptions {
    fn default() -> Self {
        Self { jobs: 1 }
    }
}

/// Progress of a sweep: grid index and the epoch that just ended.
pub type SweepObserver<'a> = &'a (dyn Fn(usize, &EpochStats) + Sync);

/// The grid `n_e × n_d × history` over `base` (every other field from `base`), checked.
pub fn grid(
    base: &LstmedConfigRaw,
    n_e: &[usize],
    n_d: &[usize],
    history: &[usize],
) -> Result<Vec<LstmedConfig>> {
    let mut out = Vec::with_capacity(n_e.len() * n_d.len() * history.len());
    for &h in history {
        for &e in n_e {
            for &d in n_d {
                out.push(
                    LstmedConfigRaw {
                        n_e: e,
                        n_d: d,
                        history: h,
                        ..base.clone()
                    }
                    .check()?,
                );
            }
        }
    }
    Ok(out)
}

/// RMSE of (speed, error) in raw units of `model` over `val`.
fn val_rmse(model: &crate::Lstmed, val: &Windows, scaler: &MinMaxScaler) -> Result<[f64; 2]> {
    let mut pred = model.predict_scaled_batch(&val.x, &val.known, val.n)?;
    let mut y = val.y.clone();
    scaler.unscale_outputs(&mut pred);
    scaler.unscale_outputs(&mut y);
    let mut sse = [0.0f64; N_OUTPUTS];
    for (p, t) in pred.chunks_exact(N_OUTPUTS).zip(y.chunks_exact(N_OUTPUTS)) {
        for k in 0..N_OUTPUTS {
            sse[k] += f64::from(p[k] - t[k]).powi(2);
        }
    }
    let n = (pred.len() / N_OUTPUTS).max(1) as f64;
    Ok([(sse[0] / n).sqrt(), (sse[1] / n).sqrt()])
}

/// Trains every configuration of `grid` on `train`, early-stopping on `val` (both scaled by
/// `scaler`; their history may be longer than a configuration's — the oldest samples are
/// dropped, so every grid point predicts the same targets), and reports the validation RMSE
/// in m/s. Results come in grid order; a training that fails fails the sweep.
pub fn sweep(
    train: &WindowSet,
    val: &WindowSet,
    scaler: &MinMaxScaler,
    grid: &[LstmedConfig],
    opts: &SweepOptions,
    observer: SweepObserver<'_>,
) -> Result<Vec<SweepResult>> {
    if val.is_empty() {
        return Err(LstmedError::Data(
            "the sweep needs validation windows".into(),
        ));
    }
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<SweepResult>>>> =
        Mutex::new((0..grid.len()).map(|_| None).collect());
    let work = || {
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(cfg) = grid.get(i) else { break };
            let r = run_one(train, val, scaler, cfg, i, observer);
            if let Ok(mut g) = results.lock() {
                g[i] = Some(r);
            }
        }
    };
    std::thread::scope(|s| {
        for _ in 1..opts.jobs.clamp(1, grid.len().max(1)) {
            s.spawn(work);
        }
        work();
    });
    let results = results
        .into_inner()
        .map_err(|_| LstmedError::Data("a sweep worker panicked".into()))?;
    results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(LstmedError::Data("grid point not run".into()))))
        .collect()
}

fn run_one(
    train: &WindowSet,
    val: &WindowSet,
    scaler: &MinMaxScaler,
    cfg: &LstmedConfig,
    i: usize,
    observer: SweepObserver<'_>,
) -> Result<SweepResult> {
    let t0 = Instant::now();
    let mut obs = |e: &EpochStats| {
        observer(i, e);
        std::ops::ControlFlow::Continue(())
    };
    let trained =
        train_with_validation(cfg, scaler, train, val, &TrainOptions::default(), &mut obs)?;
    let vw = Windows::from_set(val, cfg)?;
    let [rv, re] = val_rmse(&trained.model, &vw, scaler)?;
    Ok(SweepResult {
        config: cfg.clone(),
        val_rmse_v: rv,
        val_rmse_err: re,
        seconds: t0.elapsed().as_secs_f64(),
        best_epoch: trained.best_epoch,
        epochs_run: trained.log.len(),
    })
}
