//! Adapting a population model to one driver: fine-tuning on the windows of one of the
//! driver's runs, with early stopping on the run's last part and a guard that keeps the
//! population model when fine-tuning does not beat it there.
//!
//! The run's windows in time order are split at `1 − holdout`: windows starting at or after
//! the cut are the held-back part, windows ending before it train, the ones straddling it are
//! dropped (so the two parts share no sample). Fine-tuning runs [`crate::fine_tune`] with a
//! constant small rate for a few epochs and keeps the epoch with the best held-back loss; if
//! that loss is not below the population model's own loss on the held-back part, the
//! population model is returned unchanged. `docs/lstmed.md`, "Adaptation to one driver".

use std::ops::ControlFlow;

use serde::{Deserialize, Serialize};
use traces::learn::WindowSet;

use crate::config::LrSchedule;
use crate::model::Lstmed;
use crate::train::{EpochStats, TrainOptions, fine_tune};
use crate::{LstmedError, Result};

/// Settings of [`adapt`], unchecked.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptConfigRaw {
    /// Fine-tuning epochs at most (1–1000).
    pub epochs: usize,
    /// Constant learning rate (0 < lr ≤ 0.1).
    pub lr: f64,
    /// Share of the run's windows, at its end, held back for early stopping (0.05–0.5).
    pub holdout: f64,
    /// Stop after this many epochs without a better held-back loss (0: run every epoch).
    pub patience: usize,
}

impl Default for AdaptConfigRaw {
    fn default() -> Self {
        Self {
            epochs: 8,
            lr: 3e-4,
            holdout: 0.25,
            patience: 3,
        }
    }
}

/// Checked [`AdaptConfigRaw`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptConfig(AdaptConfigRaw);

impl AdaptConfigRaw {
    /// Checks every range.
    pub fn check(&self) -> Result<AdaptConfig> {
        let bad = |field: &'static str, reason: String| LstmedError::Config { field, reason };
        if !(1..=1000).contains(&self.epochs) {
            return Err(bad(
                "adapt.epochs",
                format!("{} not in 1..=1000", self.epochs),
            ));
        }
        if !(self.lr > 0.0 && self.lr <= 0.1) {
            return Err(bad("adapt.lr", format!("{} not in (0, 0.1]", self.lr)));
        }
        if !(0.05..=0.5).contains(&self.holdout) {
            return Err(bad(
                "adapt.holdout",
                format!("{} not in [0.05, 0.5]", self.holdout),
            ));
        }
        if self.patience > 1000 {
            return Err(bad(
                "adapt.patience",
                format!("{} not in 0..=1000", self.patience),
            ));
        }
        Ok(AdaptConfig(*self))
    }
}

impl AdaptConfig {
    /// The raw settings.
    pub fn raw(&self) -> &AdaptConfigRaw {
        &self.0
    }
}

/// What [`adapt`] returns.
#[derive(Debug, Clone)]
pub struct Adapted {
    /// The adapted model (the population model itself when `kept_population`), with the
    /// population model's probabilistic head if it had one.
    pub model: Lstmed,
    /// Per-epoch losses of the fine-tuning.
    pub log: Vec<EpochStats>,
    /// The population model's loss on the held-back part (scaled MSE).
    pub population_loss: f64,
    /// The adapted model's loss there.
    pub adapted_loss: f64,
    /// Whether fine-tuning failed to beat the population model and it was kept.
    pub kept_population: bool,
    /// Training and held-back windows.
    pub windows: (usize, usize),
}

/// Mean squared error of `model` on a scaled window set, scaled units.
pub fn scaled_mse(model: &Lstmed, set: &WindowSet) -> Result<f64> {
    if set.is_empty() {
        return Err(LstmedError::Data("no window to score".into()));
    }
    let known: &[f32] = if model.config().decoder_known() {
        &set.known
    } else {
        &[]
    };
    let y = model.predict_scaled_batch_plain(&set.x, known, set.len())?;
    let se: f64 = y
        .iter()
        .zip(&set.y)
        .map(|(p, a)| (f64::from(*p) - f64::from(*a)).powi(2))
        .sum();
    Ok(se / y.len() as f64)
}

/// Splits one run's scaled windows in time order into training and held-back windows (module
/// documentation).
pub fn split_run(set: &WindowSet, holdout: f64) -> Result<(WindowSet, WindowSet)> {
    let mut order: Vec<usize> = (0..set.len()).collect();
    order.sort_by_key(|&i| (set.origin[i].run, set.origin[i].start));
    if order
        .windows(2)
        .any(|w| set.origin[w[0]].run != set.origin[w[1]].run)
    {
        return Err(LstmedError::Data(
            "adapt: the windows come from more than one run".into(),
        ));
    }
    let n = order.len();
    let span = set.spec.span();
    let cut_i = ((1.0 - holdout) * n as f64).round() as usize;
    if n < 4 || cut_i == 0 || cut_i >= n {
        return Err(LstmedError::Data(format!(
            "adapt: {n} windows are too few to hold back {holdout} of them"
        )));
    }
    let cut = set.origin[order[cut_i]].start;
    let val: Vec<usize> = order[cut_i..].to_vec();
    let train: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&i| set.origin[i].start + span <= cut)
        .collect();
    if train.is_empty() {
        return Err(LstmedError::Data(format!(
            "adapt: no window of {span} samples ends before the held-back part"
        )));
    }
    Ok((set.select(&train), set.select(&val)))
}

/// Adapts `model` to the driver of `run` (one run's windows, scaled with the model's scaler).
pub fn adapt(model: &Lstmed, cfg: &AdaptConfig, run: &WindowSet) -> Result<Adapted> {
    let c = cfg.raw();
    let (train, val) = split_run(run, c.holdout)?;
    let population_loss = scaled_mse(model, &val)?;
    let tune = crate::LstmedConfigRaw {
        epochs: c.epochs,
        lr: c.lr,
        lr_schedule: LrSchedule::Constant,
        patience: c.patience,
        ..model.config().raw().clone()
    }
    .check()?;
    let mut go = |_: &EpochStats| ControlFlow::Continue(());
    let tuned = fine_tune(
        model,
        &tune,
        &train,
        &val,
        &TrainOptions::default(),
        &mut go,
    )?;
    let mut adapted = tuned.model;
    if let Some(h) = model.prob_head() {
        adapted = adapted.with_prob_head(h.clone())?;
    }
    let adapted_loss = scaled_mse(&adapted, &val)?;
    let kept_population = adapted_loss >= population_loss;
    Ok(Adapted {
        model: if kept_population {
            model.clone()
        } else {
            adapted
        },
        log: tuned.log,
        population_loss,
        adapted_loss: adapted_loss.min(population_loss),
        kept_population,
        windows: (train.len(), val.len()),
    })
}

/// The optimistic ceiling of adaptation on `run`: `model` fine-tuned on *all* of the run's
/// windows with `cfg`'s rate and epochs, keeping the epoch with the lowest loss on those same
/// windows (no held-back part, no guard). Scored on `run` itself this measures in-sample how
/// much a run's worth of fine-tuning can lower the error at best; it is a diagnostic, never a
/// model to forecast new runs with.
pub fn adapt_in_sample(model: &Lstmed, cfg: &AdaptConfig, run: &WindowSet) -> Result<Lstmed> {
    if run.is_empty() {
        return Err(LstmedError::Data("adapt: no window to fine-tune on".into()));
    }
    let c = cfg.raw();
    let tune = crate::LstmedConfigRaw {
        epochs: c.epochs,
        lr: c.lr,
        lr_schedule: LrSchedule::Constant,
        patience: 0,
        ..model.config().raw().clone()
    }
    .check()?;
    let mut go = |_: &EpochStats| ControlFlow::Continue(());
    let tuned = fine_tune(model, &tune, run, run, &TrainOptions::default(), &mut go)?;
    Ok(tuned.model)
}
