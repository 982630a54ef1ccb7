//! Model directories (`docs/model-format.md`): `model.safetensors` with PyTorch names,
//! `config.json` with the configuration, window geometry, scaler, format version and a digest
//! of the weights, and `train_log.csv`. The three files are written as one atomic set.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use traces::learn::{INPUT_NAMES, MinMaxScaler, OUTPUT_FEATURES, WindowSpec};

use crate::atomic::{read, write_dir};
use crate::config::LstmedConfigRaw;
use crate::data::Fnv;
use crate::model::Lstmed;
use crate::params::Architecture;
use crate::safetensors_io::{named_tensors, parse_safetensors, to_safetensors, weights_from};
use crate::train_log::{EpochStats, log_csv};
use crate::{LstmedError, Result};

/// Version of the model directory layout this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Weights file name.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Configuration file name.
pub const CONFIG_FILE: &str = "config.json";
/// Training log file name.
pub const LOG_FILE: &str = "train_log.csv";

/// `config.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format_version: u32,
    model: String,
    config: LstmedConfigRaw,
    window: WindowSpec,
    scaler: MinMaxScaler,
    inputs: Vec<String>,
    outputs: Vec<String>,
    weights_fnv1a64: String,
}

impl Lstmed {
    /// Writes the model directory `dir` (created if needed): `model.safetensors`,
    /// `config.json` and `train_log.csv` (from `log`; header only when empty).
    ///
    /// The write is atomic: the three files are written into a temporary sibling directory
    /// that then replaces `dir`, so `dir` holds either the previous model or the new one,
    /// complete. Other entries of an existing `dir` (a `checkpoint/` subdirectory, say) are
    /// moved into the new directory and kept. On an error `dir` is left as it was. Details:
    /// `docs/model-format.md`, "Atomic writes".
    pub fn save(&self, dir: &Path, log: &[EpochStats]) -> Result<()> {
        let arch = self.architecture();
        let tensors = named_tensors(arch, self.weights(), "");
        let meta = BTreeMap::from([
            ("format".to_owned(), "pt".to_owned()),
            (
                "lstmed_format_version".to_owned(),
                FORMAT_VERSION.to_string(),
            ),
        ]);
        let bytes = to_safetensors(&tensors, &meta)?;
        let file = ModelFile {
            format_version: FORMAT_VERSION,
            model: "lstmed".into(),
            config: self.config().raw().clone(),
            window: *self.spec(),
            scaler: self.scaler().clone(),
            inputs: INPUT_NAMES.iter().map(|s| (*s).to_owned()).collect(),
            outputs: OUTPUT_FEATURES
                .iter()
                .map(|&k| INPUT_NAMES[k].to_owned())
                .collect(),
            weights_fnv1a64: Fnv::hex(&bytes),
        };
        let cfg_path = dir.join(CONFIG_FILE);
        let json = serde_json::to_vec_pretty(&file).map_err(|source| LstmedError::Json {
            path: cfg_path.clone(),
            source,
        })?;
        let csv = log_csv(log);
        write_dir(
            dir,
            &[
                (WEIGHTS_FILE, &bytes),
                (CONFIG_FILE, &json),
                (LOG_FILE, csv.as_bytes()),
            ],
        )
    }

    /// Loads a model directory written by [`Lstmed::save`]. Every inconsistency is a typed
    /// error: a missing file, malformed JSON, another format version, an invalid
    /// configuration, a truncated or malformed weights file, a missing, unexpected, misshapen
    /// or non-f32 tensor, a non-finite weight, or bytes that do not match the recorded digest.
    pub fn load(dir: &Path) -> Result<Self> {
        let cfg_path = dir.join(CONFIG_FILE);
        let text = read(&cfg_path)?;
        let json_err = |source| LstmedError::Json {
            path: cfg_path.clone(),
            source,
        };
        let value: serde_json::Value = serde_json::from_slice(&text).map_err(json_err)?;
        let found = value
            .get("format_version")
            .and_then(serde_json::Value::as_u64)
            .unwrap_or(0);
        if found != u64::from(FORMAT_VERSION) {
            return Err(LstmedError::FormatVersion {
                path: cfg_path,
                found: u32::try_from(found).unwrap_or(u32::MAX),
                supported: FORMAT_VERSION,
            });
        }
        let file: ModelFile = serde_json::from_value(value).map_err(json_err)?;
        let cfg = file.config.check()?;
        let arch = Architecture::new(&cfg);
        let w_path = dir.join(WEIGHTS_FILE);
        let bytes = read(&w_path)?;
        let st = parse_safetensors(&bytes, &w_path)?;
        let weights = weights_from(&st, &w_path, &arch, "", true)?;
        let digest = Fnv::hex(&bytes);
        if digest != file.weights_fnv1a64 {
            return Err(LstmedError::Checksum {
                path: w_path,
                expected: file.weights_fnv1a64,
                found: digest,
            });
        }
        Self::new(cfg, file.window, file.scaler, weights)
    }
}
