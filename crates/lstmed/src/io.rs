//! Model directories (`docs/model-format.md`): `model.safetensors` with PyTorch names,
//! `config.json` with the configuration, window geometry, scaler, format version and a digest
//! of the weights, and `train_log.csv`. Every file is written to a temporary name and renamed.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use traces::learn::{INPUT_NAMES, MinMaxScaler, OUTPUT_FEATURES, WindowSpec};

use crate::data::Fnv;
use crate::params::{Architecture, Weights};
use crate::train::EpochStats;
use crate::{Lstmed, LstmedConfigRaw, LstmedError, Result};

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

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> LstmedError {
    LstmedError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// reader never sees a half-written file.
pub(crate) fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    fs::write(&tmp, bytes).map_err(|e| io_err(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

pub(crate) fn read(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| io_err(path, e))
}

/// Serialises named f32 arrays (name, shape, values) to safetensors bytes.
pub(crate) fn to_safetensors(
    tensors: &[(String, Vec<usize>, &[f32])],
    meta: HashMap<String, String>,
) -> Result<Vec<u8>> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(tensors.len());
    for ((name, shape, _), b) in tensors.iter().zip(&bytes) {
        let view = TensorView::new(Dtype::F32, shape.clone(), b).map_err(|source| {
            LstmedError::Safetensors {
                path: PathBuf::from(name),
                source,
            }
        })?;
        views.push((name.clone(), view));
    }
    safetensors::serialize(views, Some(meta)).map_err(|source| LstmedError::Safetensors {
        path: PathBuf::from("<memory>"),
        source,
    })
}

/// Reads the f32 tensor `name` with `shape` from a parsed file.
pub(crate) fn get_f32(
    st: &SafeTensors<'_>,
    path: &Path,
    name: &str,
    shape: &[usize],
) -> Result<Vec<f32>> {
    let view = st.tensor(name).map_err(|_| LstmedError::MissingTensor {
        path: path.to_path_buf(),
        name: name.to_owned(),
    })?;
    if view.dtype() != Dtype::F32 {
        return Err(LstmedError::TensorDtype {
            path: path.to_path_buf(),
            name: name.to_owned(),
            found: view.dtype().to_string(),
        });
    }
    if view.shape() != shape {
        return Err(LstmedError::TensorShape {
            path: path.to_path_buf(),
            name: name.to_owned(),
            expected: shape.to_vec(),
            found: view.shape().to_vec(),
        });
    }
    let v: Vec<f32> = view
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(LstmedError::NonFiniteWeight {
            path: path.to_path_buf(),
            name: name.to_owned(),
            index,
        });
    }
    Ok(v)
}

pub(crate) fn parse_safetensors<'a>(bytes: &'a [u8], path: &Path) -> Result<SafeTensors<'a>> {
    SafeTensors::deserialize(bytes).map_err(|source| LstmedError::Safetensors {
        path: path.to_path_buf(),
        source,
    })
}

/// The weights as named PyTorch tensors, in [`Architecture::slots`] order.
pub(crate) fn named_tensors<'a>(
    arch: &Architecture,
    w: &'a Weights,
    prefix: &str,
) -> Vec<(String, Vec<usize>, &'a [f32])> {
    arch.slots()
        .into_iter()
        .map(|s| {
            let v = w.slot(&s);
            (format!("{prefix}{}", s.name), s.shape, v)
        })
        .collect()
}

/// Reads weights saved by [`named_tensors`] with `prefix`; `strict` rejects other tensors
/// (the model file) while checkpoints hold several sets.
pub(crate) fn weights_from(
    st: &SafeTensors<'_>,
    path: &Path,
    arch: &Architecture,
    prefix: &str,
    strict: bool,
) -> Result<Weights> {
    let slots = arch.slots();
    if strict {
        let known: std::collections::HashSet<&str> =
            slots.iter().map(|s| s.name.as_str()).collect();
        let mut names = st.names();
        names.sort_unstable();
        if let Some(extra) = names.iter().find(|n| !known.contains(**n)) {
            return Err(LstmedError::UnexpectedTensor {
                path: path.to_path_buf(),
                name: (*extra).to_owned(),
            });
        }
    }
    let mut w = Weights::zeros(arch);
    for s in &slots {
        let v = get_f32(st, path, &format!("{prefix}{}", s.name), &s.shape)?;
        w.module_mut(s.module)[s.offset..s.offset + s.len()].copy_from_slice(&v);
    }
    Ok(w)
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

impl Lstmed {
    /// Writes the model directory `dir` (created if needed): `model.safetensors`,
    /// `config.json` and `train_log.csv` (from `log`; header only when empty).
    pub fn save(&self, dir: &Path, log: &[EpochStats]) -> Result<()> {
        let arch = self.architecture();
        let tensors = named_tensors(arch, self.weights(), "");
        let meta = HashMap::from([
            ("format".to_owned(), "pt".to_owned()),
            (
                "lstmed_format_version".to_owned(),
                FORMAT_VERSION.to_string(),
            ),
        ]);
        let bytes = to_safetensors(&tensors, meta)?;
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
        atomic_write(&dir.join(WEIGHTS_FILE), &bytes)?;
        atomic_write(&cfg_path, &json)?;
        atomic_write(&dir.join(LOG_FILE), log_csv(log).as_bytes())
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
