//! The public names of the model directory layout (`docs/model-format.md`): file names, format
//! version and the CSV form of the training log, and the names of the checkpoint files
//! (`docs/model-format.md`, "Checkpoints"). [`crate::Lstmed::save`] and [`crate::Lstmed::load`]
//! write and read a model directory; training with [`crate::TrainOptions::checkpoint_dir`]
//! writes the checkpoints and [`crate::resume`] reads them. The code lives in private modules
//! (model file, checkpoint, safetensors encoding, atomic directory writes, training log).

pub use crate::checkpoint::{CHECKPOINT_JSON, CHECKPOINT_TENSORS};
pub use crate::model_file::{CONFIG_FILE, FORMAT_VERSION, LOG_FILE, PROB_FILE, WEIGHTS_FILE};
pub use crate::train_log::log_csv;
