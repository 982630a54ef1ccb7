//! The training log: one [`EpochStats`] per epoch, as training reports it to the observer and
//! as `train_log.csv` stores it beside the model.

use serde::{Deserialize, Serialize};

/// What one epoch did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// Epoch, from 0.
    pub epoch: usize,
    /// Mean training MSE over the epoch's batches (scaled units, with dropout).
    pub train_loss: f64,
    /// Validation MSE after the epoch (scaled units), if there is a validation set.
    pub val_loss: Option<f64>,
    /// Wall time of the epoch, s.
    pub seconds: f64,
    /// Learning rate used.
    pub lr: f64,
}

/// The training log as CSV: `epoch,train_loss,val_loss,seconds` (empty `val_loss` without a
/// validation set).
pub fn log_csv(log: &[EpochStats]) -> String {
    let mut s = String::from("epoch,train_loss,val_loss,seconds\n");
    for e in log {
        let val = e.val_loss.map_or_else(String::new, |v| format!("{v:.9e}"));
        s.push_str(&format!(
            "{},{:.9e},{val},{:.6}\n",
            e.epoch, e.train_loss, e.seconds
        ));
    }
    s
}
