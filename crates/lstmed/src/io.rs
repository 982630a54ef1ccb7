//! The public names of the model directory layout (`docs/model-format.md`): file names, format
//! version and the CSV form of the training log. [`crate::Lstmed::save`] and
//! [`crate::Lstmed::load`] read and write it; the code lives in private modules (model file,
//! safetensors encoding, atomic directory writes, training log).

pub use crate::model_file::{CONFIG_FILE, FORMAT_VERSION, LOG_FILE, WEIGHTS_FILE};
pub use crate::train_log::log_csv;
