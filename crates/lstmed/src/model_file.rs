//! Model directories (`docs/model-format.md`): `model.safetensors` with PyTorch names,
//! `config.json` with the configuration, window geometry (and the acceleration input the
//! features use), scaler, format version and a digest
//! of the weights, and `train_log.csv`. The three files are written as one atomic set. Loading
//! checks every field the network and its data depend on against this build and against the
//! rest of the file, and names the file and the field when one is wrong.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use traces::learn::{
    AccelInput, F_DTL, F_SPAT, INPUT_NAMES, MAX_SPAT_CAP_S, MinMaxScaler, N_INPUTS,
    OUTPUT_FEATURES, WindowSpec,
};

use crate::atomic::{read, recover, write_dir_owning};
use crate::config::{LstmedConfig, LstmedConfigRaw};
use crate::data::Fnv;
use crate::model::Lstmed;
use crate::params::Architecture;
use crate::safetensors_io::{
    header_metadata, named_tensors, parse_safetensors, to_safetensors, weights_from,
};
use crate::train_log::{EpochStats, log_csv};
use crate::{LstmedError, Result};

/// Version of the model directory layout this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Weights file name.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Configuration file name.
pub const CONFIG_FILE: &str = "config.json";
/// The probabilistic head and its conformal radii (JSON), present only when the model has one.
pub const PROB_FILE: &str = "prob_head.json";
/// Training log file name.
pub const LOG_FILE: &str = "train_log.csv";

/// What `config.json`'s `model` field says the directory holds.
const MODEL_KIND: &str = "lstmed";
/// Key of the format version in the weights file's header metadata.
const META_VERSION: &str = "lstmed_format_version";
/// The same key as a field path, for errors.
const META_VERSION_FIELD: &str = "__metadata__.lstmed_format_version";
/// Configuration fields that fix the network or its data. Missing from a model file they must
/// not take their defaults: the weights and the scaler were made for the recorded values.
const REQUIRED_CONFIG: [&str; 7] = [
    "n_e",
    "n_d",
    "layers",
    "history",
    "horizon",
    "decoder_known",
    "sample_step_s",
];

/// `config.json`, with the window as `W` and the scaler as `S`: [`WindowSpec`] and
/// [`MinMaxScaler`] when writing, [`StoredWindow`] and [`StoredScaler`] when reading.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile<W, S> {
    format_version: u32,
    model: String,
    config: LstmedConfigRaw,
    window: W,
    scaler: S,
    inputs: Vec<String>,
    outputs: Vec<String>,
    weights_fnv1a64: String,
}

/// The window as stored, before its checks. Unknown fields are refused: `accel` has a
/// default, so a misspelt key would otherwise load silently as the recorded acceleration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredWindow {
    history: usize,
    horizon: usize,
    stride: usize,
    d_tl_cap_m: f64,
    /// `None` when absent (a file from before the field); any JSON value otherwise, so that a
    /// wrong one is reported by field rather than as a JSON error.
    #[serde(default, deserialize_with = "present")]
    accel: Option<serde_json::Value>,
    /// The SPaT input's cap; absent in files without the input (all written before it). Any
    /// JSON value when present, so that `null` or a string is refused by field rather than
    /// read as "absent".
    #[serde(default, deserialize_with = "present")]
    spat_cap_s: Option<serde_json::Value>,
}

impl StoredWindow {
    /// Input features the stored window reads (6, or 7 with SPaT), before its checks.
    fn n_inputs(&self) -> usize {
        N_INPUTS + usize::from(self.spat_cap_s.is_some())
    }
}

/// A present field as `Some`, `null` included (absent fields take the `default`, `None`).
fn present<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<serde_json::Value>, D::Error> {
    serde_json::Value::deserialize(d).map(Some)
}

/// The scaler as stored, before its checks: lists, so that a wrong count is reported by field,
/// and optional values, because serde_json writes NaN and infinities as `null`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredScaler {
    min: Vec<Option<f64>>,
    max: Vec<Option<f64>>,
}

/// The feature names of the outputs, in order.
fn output_names() -> Vec<String> {
    OUTPUT_FEATURES
        .iter()
        .map(|&k| INPUT_NAMES[k].to_owned())
        .collect()
}

fn bad(path: &Path, field: impl Into<String>, reason: impl Into<String>) -> LstmedError {
    LstmedError::BadModelFile {
        path: path.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// The recorded feature names must be this build's, in this build's order: the weights of
/// the encoder's input columns and of the head's rows mean those features and no others.
fn check_names(path: &Path, field: &str, found: &[String], expected: &[String]) -> Result<()> {
    if found.len() != expected.len() {
        return Err(bad(
            path,
            field,
            format!(
                "{} names {found:?}, this build computes {} {expected:?}",
                found.len(),
                expected.len()
            ),
        ));
    }
    match found.iter().zip(expected).position(|(f, e)| f != e) {
        None => Ok(()),
        Some(i) => Err(bad(
            path,
            format!("{field}[{i}]"),
            format!(
                "`{}`, this build computes `{}` there (expected {expected:?}, found {found:?})",
                found[i], expected[i]
            ),
        )),
    }
}

/// A scaler of `ni` finite bounds (the window's inputs) with `min ≤ max` for every feature; a
/// reversed range would turn every scaled value around without any error downstream.
fn check_scaler(path: &Path, s: &StoredScaler, ni: usize) -> Result<MinMaxScaler> {
    let mut bounds = [vec![0.0; ni], vec![0.0; ni]];
    for ((name, list), out) in [("min", &s.min), ("max", &s.max)]
        .into_iter()
        .zip(&mut bounds)
    {
        if list.len() != ni {
            return Err(bad(
                path,
                format!("scaler.{name}"),
                format!(
                    "{} values, the window reads {ni} features {:?}",
                    list.len(),
                    &INPUT_NAMES[..ni]
                ),
            ));
        }
        for (k, (v, o)) in list.iter().zip(out.iter_mut()).enumerate() {
            match v {
                Some(v) if v.is_finite() => *o = *v,
                _ => {
                    return Err(bad(
                        path,
                        format!("scaler.{name}[{k}]"),
                        format!(
                            "{}: {} is not a finite number",
                            INPUT_NAMES[k],
                            v.map_or("null".to_owned(), |v| v.to_string())
                        ),
                    ));
                }
            }
        }
    }
    let [min, max] = bounds;
    if let Some(k) = (0..ni).find(|&k| min[k] > max[k]) {
        return Err(bad(
            path,
            format!("scaler.min[{k}]"),
            format!(
                "{}: min {} is above max {} (reversed range)",
                INPUT_NAMES[k], min[k], max[k]
            ),
        ));
    }
    MinMaxScaler::new(min, max).map_err(|e| bad(path, "scaler", e.to_string()))
}

/// The acceleration input: absent in files written before the choice existed, which read
/// [`AccelInput::Recorded`] (all they could have been trained with); otherwise one of the
/// names of [`AccelInput::name`].
fn check_accel(path: &Path, accel: Option<&serde_json::Value>) -> Result<AccelInput> {
    let Some(v) = accel else {
        return Ok(AccelInput::Recorded);
    };
    v.as_str().and_then(AccelInput::from_name).ok_or_else(|| {
        let names: Vec<&str> = AccelInput::ALL.iter().map(|a| a.name()).collect();
        bad(
            path,
            "window.accel",
            format!("{v}, this build reads one of {names:?} (absent: \"recorded\")"),
        )
    })
}

/// The window geometry: the configuration's history and horizon, a positive stride, a
/// positive finite distance cap that the scaler's distance range lies within (every distance
/// feature is capped, so a fitted scaler never exceeds the cap it was fitted with), and a known
/// acceleration input. Returns the spec.
fn check_window(
    path: &Path,
    w: &StoredWindow,
    cfg: &LstmedConfig,
    scaler: &MinMaxScaler,
) -> Result<WindowSpec> {
    for (field, found, expected) in [
        ("window.history", w.history, cfg.history()),
        ("window.horizon", w.horizon, cfg.horizon()),
    ] {
        if found != expected {
            return Err(bad(
                path,
                field,
                format!("{found}, the configuration's is {expected}"),
            ));
        }
    }
    if w.stride == 0 {
        return Err(bad(path, "window.stride", "0, must be ≥ 1"));
    }
    if !(w.d_tl_cap_m.is_finite() && w.d_tl_cap_m > 0.0) {
        return Err(bad(
            path,
            "window.d_tl_cap_m",
            format!("{} must be finite and > 0", w.d_tl_cap_m),
        ));
    }
    if scaler.max[F_DTL] > w.d_tl_cap_m {
        return Err(bad(
            path,
            "window.d_tl_cap_m",
            format!(
                "{} m is below the scaler's d_tl_m max {} m: the scaler was fitted with another cap",
                w.d_tl_cap_m, scaler.max[F_DTL]
            ),
        ));
    }
    let spat_cap_s = match &w.spat_cap_s {
        None => None,
        Some(v) => Some(v.as_f64().ok_or_else(|| {
            bad(
                path,
                "window.spat_cap_s",
                format!("{v} is not a number of seconds (absent: no SPaT input)"),
            )
        })?),
    };
    if let Some(cap) = spat_cap_s {
        if !(cap.is_finite() && cap > 0.0 && cap <= MAX_SPAT_CAP_S) {
            return Err(bad(
                path,
                "window.spat_cap_s",
                format!("{cap} must be finite with 0 < spat_cap_s ≤ {MAX_SPAT_CAP_S}"),
            ));
        }
        if scaler.max[F_SPAT] > cap {
            return Err(bad(
                path,
                "window.spat_cap_s",
                format!(
                    "{cap} s is below the scaler's t_tl_change_s max {} s: the scaler was fitted with another cap",
                    scaler.max[F_SPAT]
                ),
            ));
        }
    }
    Ok(WindowSpec {
        history: w.history,
        horizon: w.horizon,
        stride: w.stride,
        d_tl_cap_m: w.d_tl_cap_m,
        accel: check_accel(path, w.accel.as_ref())?,
        spat_cap_s,
    })
}

/// Every field the network or its data depend on must be recorded, not defaulted.
fn check_config_present(path: &Path, config: &serde_json::Value) -> Result<()> {
    let obj = config.as_object();
    match REQUIRED_CONFIG
        .iter()
        .find(|k| !obj.is_some_and(|o| o.contains_key(**k)))
    {
        None => Ok(()),
        Some(k) => Err(bad(
            path,
            format!("config.{k}"),
            "missing; a model file records every field its weights and data depend on",
        )),
    }
}

/// The weights file's header names the format version this build reads.
fn check_weights_version(path: &Path, bytes: &[u8]) -> Result<()> {
    let meta = header_metadata(bytes, path)?;
    let Some(v) = meta.get(META_VERSION) else {
        return Err(bad(
            path,
            META_VERSION_FIELD,
            format!("missing from the header metadata (this build writes \"{FORMAT_VERSION}\")"),
        ));
    };
    let found: u32 = v.parse().map_err(|_| {
        bad(
            path,
            META_VERSION_FIELD,
            format!("{v:?} is not a version number (this build writes \"{FORMAT_VERSION}\")"),
        )
    })?;
    if found != FORMAT_VERSION {
        return Err(LstmedError::FormatVersion {
            path: path.to_path_buf(),
            field: META_VERSION_FIELD,
            found,
            supported: FORMAT_VERSION,
        });
    }
    Ok(())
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
            (META_VERSION.to_owned(), FORMAT_VERSION.to_string()),
        ]);
        let bytes = to_safetensors(&tensors, &meta)?;
        let file = ModelFile {
            format_version: FORMAT_VERSION,
            model: MODEL_KIND.into(),
            config: self.config().raw().clone(),
            window: *self.spec(),
            scaler: self.scaler().clone(),
            inputs: self
                .spec()
                .input_names()
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
            outputs: output_names(),
            weights_fnv1a64: Fnv::hex(&bytes),
        };
        let cfg_path = dir.join(CONFIG_FILE);
        let json = serde_json::to_vec_pretty(&file).map_err(|source| LstmedError::Json {
            path: cfg_path.clone(),
            source,
        })?;
        let csv = log_csv(log);
        let prob = match self.prob_head() {
            Some(head) => {
                let path = dir.join(PROB_FILE);
                Some(
                    serde_json::to_vec_pretty(head)
                        .map_err(|source| LstmedError::Json { path, source })?,
                )
            }
            None => None,
        };
        let mut files: Vec<(&str, &[u8])> = vec![
            (WEIGHTS_FILE, &bytes),
            (CONFIG_FILE, &json),
            (LOG_FILE, csv.as_bytes()),
        ];
        if let Some(p) = &prob {
            files.push((PROB_FILE, p));
        }
        write_dir_owning(dir, &files, &[PROB_FILE])
    }

    /// Loads a model directory written by [`Lstmed::save`]. Every inconsistency is a typed
    /// error naming the file and, for a field, the field (`docs/model-format.md`, "Loading
    /// errors"): a missing file, malformed JSON, another format version (in `config.json` or
    /// in the weights' header), another model kind, feature names other than this build's or
    /// in another order, a missing or invalid configuration field, a window that does not fit
    /// the configuration or names an unknown acceleration input (a window without one, as
    /// written before the field existed, reads `recorded`), a scaler with the wrong count, a non-finite bound or `min > max`, a
    /// truncated or malformed weights file, a missing, unexpected, misshapen or non-f32
    /// tensor, a non-finite weight, or bytes that do not match the recorded digest.
    pub fn load(dir: &Path) -> Result<Self> {
        if std::fs::symlink_metadata(dir).is_err() {
            // A save killed between its two renames leaves the name absent and the new model
            // complete beside it: finish that save (crates/lstmed/src/atomic.rs).
            recover(dir, false)?;
        }
        let cfg_path = dir.join(CONFIG_FILE);
        let text = read(&cfg_path)?;
        let json_err = |source| LstmedError::Json {
            path: cfg_path.clone(),
            source,
        };
        let value: serde_json::Value = serde_json::from_slice(&text).map_err(json_err)?;
        // The version first: another version may have other fields, which is not a JSON error.
        let found = value
            .get("format_version")
            .and_then(serde_json::Value::as_u64)
            .unwrap_or(0);
        if found != u64::from(FORMAT_VERSION) {
            return Err(LstmedError::FormatVersion {
                path: cfg_path,
                field: "format_version",
                found: u32::try_from(found).unwrap_or(u32::MAX),
                supported: FORMAT_VERSION,
            });
        }
        let file: ModelFile<StoredWindow, StoredScaler> =
            serde_json::from_value(value.clone()).map_err(json_err)?;
        if file.model != MODEL_KIND {
            return Err(bad(
                &cfg_path,
                "model",
                format!("{:?}, this build reads {MODEL_KIND:?}", file.model),
            ));
        }
        let ni = file.window.n_inputs();
        let inputs: Vec<String> = INPUT_NAMES[..ni].iter().map(|s| (*s).to_owned()).collect();
        check_names(&cfg_path, "inputs", &file.inputs, &inputs)?;
        check_names(&cfg_path, "outputs", &file.outputs, &output_names())?;
        check_config_present(&cfg_path, &value["config"])?;
        let cfg = file.config.check().map_err(|e| match e {
            LstmedError::Config { field, reason } => {
                bad(&cfg_path, format!("config.{field}"), reason)
            }
            e => e,
        })?;
        let scaler = check_scaler(&cfg_path, &file.scaler, ni)?;
        let window = check_window(&cfg_path, &file.window, &cfg, &scaler)?;
        let arch = Architecture::with_inputs(&cfg, window.n_inputs());
        let w_path = dir.join(WEIGHTS_FILE);
        let bytes = read(&w_path)?;
        let st = parse_safetensors(&bytes, &w_path)?;
        check_weights_version(&w_path, &bytes)?;
        // Names, dtypes, the exact shape the configuration implies, finiteness.
        let weights = weights_from(&st, &w_path, &arch, "", true)?;
        let digest = Fnv::hex(&bytes);
        if digest != file.weights_fnv1a64 {
            return Err(LstmedError::Checksum {
                path: w_path,
                expected: file.weights_fnv1a64,
                found: digest,
            });
        }
        let model = Self::new(cfg, window, scaler, weights)?;
        let p_path = dir.join(PROB_FILE);
        if std::fs::symlink_metadata(&p_path).is_err() {
            return Ok(model);
        }
        let text = read(&p_path)?;
        let head: crate::prob::ProbHead =
            serde_json::from_slice(&text).map_err(|source| LstmedError::Json {
                path: p_path.clone(),
                source,
            })?;
        model.with_prob_head(head).map_err(|e| match e {
            LstmedError::Data(reason) => bad(&p_path, "prob_head", reason),
            e => e,
        })
    }
}
