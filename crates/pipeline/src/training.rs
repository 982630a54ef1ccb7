//! Stage 4, training: the LSTM encoder-decoder trained on the training windows with early
//! stopping on the validation windows, one progress unit per epoch.

use std::ops::ControlFlow;

use serde::{Deserialize, Serialize};

use crate::learning::Learning;
use crate::progress::{Progress, Stage};
use crate::{Plan, Result};

/// What the results say of the training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch whose weights were kept (`None` without validation runs).
    pub best_epoch: Option<usize>,
    /// Best validation loss, scaled MSE (`None` without validation runs).
    pub best_val_loss: Option<f64>,
    /// Last epoch's training loss, scaled MSE (`None` if no epoch ran).
    pub final_train_loss: Option<f64>,
    /// Noise on the training inputs (`LstmedConfigRaw::input_noise`).
    pub input_noise: f64,
}

/// The output of the training stage.
#[derive(Debug)]
pub struct Training {
    /// The trained model with its log (save it with `trained.save(dir)`).
    pub trained: lstmed::Trained,
    /// Its summary.
    pub summary: TrainingSummary,
}

/// Runs the training stage.
pub fn run(plan: &Plan, learning: &Learning, progress: &mut impl Progress) -> Result<Training> {
    let d = &learning.data;
    let mut observer = |s: &lstmed::EpochStats| {
        progress.advance(
            Stage::Training,
            1,
            &format!(
                "train {:.5} val {}",
                s.train_loss,
                s.val_loss.map_or("-".into(), |v| format!("{v:.5}"))
            ),
        );
        ControlFlow::Continue(())
    };
    let trained = lstmed::train_with_validation(
        plan.lstm(),
        &d.scaler,
        &d.train,
        &d.val,
        &lstmed::TrainOptions::default(),
        &mut observer,
    )?;
    let summary = TrainingSummary {
        epochs: trained.log.len(),
        best_epoch: trained.best_epoch,
        best_val_loss: trained
            .log
            .iter()
            .filter_map(|e| e.val_loss)
            .min_by(f64::total_cmp),
        final_train_loss: trained.log.last().map(|e| e.train_loss),
        input_noise: plan.raw().input_noise,
    };
    Ok(Training { trained, summary })
}
