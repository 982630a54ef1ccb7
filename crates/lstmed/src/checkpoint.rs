//! Training checkpoints (`docs/model-format.md`, "Checkpoints"): the [`Progress`] of a run
//! between epochs, with what identifies the run, as `checkpoint.json` and
//! `checkpoint.safetensors`, written as one atomic set after every epoch.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use traces::learn::{MinMaxScaler, WindowSpec};

use crate::atomic::{read, write_dir};
use crate::config::{LstmedConfig, LstmedConfigRaw};
use crate::data::Fnv;
use crate::model_file::FORMAT_VERSION;
use crate::optim::AdamW;
use crate::params::{Architecture, Weights};
use crate::safetensors_io::{named_tensors, parse_safetensors, to_safetensors, weights_from};
use crate::train_log::EpochStats;
use crate::{LstmedError, Result};

/// Checkpoint file names inside the checkpoint directory.
pub const CHECKPOINT_JSON: &str = "checkpoint.json";
/// Checkpoint tensors.
pub const CHECKPOINT_TENSORS: &str = "checkpoint.safetensors";

/// The best validation result so far, with its weights (restored when training ends).
#[derive(Debug, Clone)]
pub(crate) struct Best {
    pub val: f64,
    pub epoch: usize,
    pub weights: Weights,
}

/// What a training run carries from epoch to epoch besides its configuration and data: exactly
/// what a checkpoint saves, so a resumed run continues as an uninterrupted one.
#[derive(Debug, Clone)]
pub(crate) struct Progress {
    pub weights: Weights,
    pub adam: AdamW,
    pub best: Option<Best>,
    pub epochs_done: usize,
    pub since_best: usize,
    pub log: Vec<EpochStats>,
}

/// What identifies a run: a resume checks it against the data it is given.
#[derive(Debug, Clone)]
pub(crate) struct RunId {
    pub cfg: LstmedConfig,
    pub window: WindowSpec,
    pub scaler: MinMaxScaler,
    /// Digest of the training (and validation) windows.
    pub data_fnv1a64: String,
    pub val_runs: Vec<usize>,
}

/// `checkpoint.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckpointFile {
    format_version: u32,
    config: LstmedConfigRaw,
    window: WindowSpec,
    scaler: MinMaxScaler,
    epochs_done: usize,
    adam_step: u64,
    best: Option<(f64, usize)>,
    since_best: usize,
    log: Vec<EpochStats>,
    data_fnv1a64: String,
    val_runs: Vec<usize>,
    tensors_fnv1a64: String,
}

/// Writes the checkpoint directory `dir`, replacing the previous checkpoint as a whole (see
/// [`write_dir`]): a crash mid-write leaves the previous epoch's checkpoint, never a mix.
pub(crate) fn write(dir: &Path, run: &RunId, arch: &Architecture, p: &Progress) -> Result<()> {
    let mut tensors = named_tensors(arch, &p.weights, "weights.");
    tensors.extend(named_tensors(arch, &p.adam.m, "adam_m."));
    tensors.extend(named_tensors(arch, &p.adam.v, "adam_v."));
    if let Some(b) = &p.best {
        tensors.extend(named_tensors(arch, &b.weights, "best."));
    }
    let bytes = to_safetensors(&tensors, &BTreeMap::new())?;
    let file = CheckpointFile {
        format_version: FORMAT_VERSION,
        config: run.cfg.raw().clone(),
        window: run.window,
        scaler: run.scaler.clone(),
        epochs_done: p.epochs_done,
        adam_step: p.adam.step,
        best: p.best.as_ref().map(|b| (b.val, b.epoch)),
        since_best: p.since_best,
        log: p.log.clone(),
        data_fnv1a64: run.data_fnv1a64.clone(),
        val_runs: run.val_runs.clone(),
        tensors_fnv1a64: Fnv::hex(&bytes),
    };
    let json = serde_json::to_vec_pretty(&file).map_err(|source| LstmedError::Json {
        path: dir.join(CHECKPOINT_JSON),
        source,
    })?;
    write_dir(
        dir,
        &[(CHECKPOINT_TENSORS, &bytes), (CHECKPOINT_JSON, &json)],
    )
}

/// Reads the checkpoint in `dir`, checked against itself (format version, configuration, log
/// length, tensor digest and shapes); whether it fits the caller's data is the caller's check.
pub(crate) fn read_dir(dir: &Path) -> Result<(RunId, Progress)> {
    let path = dir.join(CHECKPOINT_JSON);
    let text = read(&path)?;
    let file: CheckpointFile =
        serde_json::from_slice(&text).map_err(|source| LstmedError::Json {
            path: path.clone(),
            source,
        })?;
    if file.format_version != FORMAT_VERSION {
        return Err(LstmedError::FormatVersion {
            path,
            field: "format_version",
            found: file.format_version,
            supported: FORMAT_VERSION,
        });
    }
    let cfg = file.config.check()?;
    if file.log.len() != file.epochs_done || file.epochs_done > cfg.raw().epochs {
        return Err(LstmedError::Checkpoint {
            path: dir.to_path_buf(),
            reason: format!(
                "{} log entries for {} epochs done (of {})",
                file.log.len(),
                file.epochs_done,
                cfg.raw().epochs
            ),
        });
    }
    let arch = Architecture::with_inputs(&cfg, file.window.n_inputs());
    let t_path = dir.join(CHECKPOINT_TENSORS);
    let bytes = read(&t_path)?;
    let st = parse_safetensors(&bytes, &t_path)?;
    let digest = Fnv::hex(&bytes);
    if digest != file.tensors_fnv1a64 {
        return Err(LstmedError::Checksum {
            path: t_path,
            expected: file.tensors_fnv1a64,
            found: digest,
        });
    }
    let set = |prefix: &str| weights_from(&st, &t_path, &arch, prefix, false);
    let best = match file.best {
        Some((val, epoch)) => Some(Best {
            val,
            epoch,
            weights: set("best.")?,
        }),
        None => None,
    };
    let progress = Progress {
        weights: set("weights.")?,
        adam: AdamW {
            step: file.adam_step,
            m: set("adam_m.")?,
            v: set("adam_v.")?,
            weight_decay: cfg.raw().weight_decay,
        },
        best,
        epochs_done: file.epochs_done,
        since_best: file.since_best,
        log: file.log,
    };
    let run = RunId {
        cfg,
        window: file.window,
        scaler: file.scaler,
        data_fnv1a64: file.data_fnv1a64,
        val_runs: file.val_runs,
    };
    Ok((run, progress))
}
