//! The crate's one error type: every failure names what was wrong and where.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong while configuring, training, saving, loading or running the
/// model.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LstmedError {
    /// A configuration field is out of its range.
    #[error("config field `{field}`: {reason}")]
    Config {
        /// Field name as in `config.json`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// Input windows or arrays do not fit the model or each other.
    #[error("data: {0}")]
    Data(String),
    /// A window set's geometry does not match what the model needs.
    #[error("window {what}: model needs {expected}, data has {found}")]
    WindowMismatch {
        /// Which dimension.
        what: &'static str,
        /// What the model needs.
        expected: usize,
        /// What the data has.
        found: usize,
    },
    /// A run's sample step differs from the model's.
    #[error("sample step {found_s} s differs from the model's {expected_s} s")]
    StepMismatch {
        /// The model's step, s.
        expected_s: f64,
        /// The given step, s.
        found_s: f64,
    },
    /// A tensor computation failed inside candle.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// The shared data model rejected a value (for example a rollout that is not a valid run).
    #[error(transparent)]
    Trace(#[from] traces::TraceError),
    /// The training thread pool could not be built.
    #[error("thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file is malformed or does not have the expected fields.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parse error.
        #[source]
        source: serde_json::Error,
    },
    /// A safetensors file is truncated or malformed.
    #[error("{path}: invalid safetensors file: {source}")]
    Safetensors {
        /// The file.
        path: PathBuf,
        /// The parse error.
        #[source]
        source: safetensors::SafeTensorError,
    },
    /// The model directory was written by an incompatible format version.
    #[error("{path}: `{field}` is format version {found}, this build reads version {supported}")]
    FormatVersion {
        /// The file (`config.json`, `model.safetensors` or `checkpoint.json`).
        path: PathBuf,
        /// Where the version is recorded: `format_version` in a JSON file,
        /// `__metadata__.lstmed_format_version` in a weights file's header.
        field: &'static str,
        /// The version in the file.
        found: u32,
        /// The version this build reads and writes.
        supported: u32,
    },
    /// A field of a model file is missing, out of range, or inconsistent with this build or
    /// with the rest of the file; loading it would compute garbage.
    #[error("{path}: field `{field}`: {reason}")]
    BadModelFile {
        /// The file (`config.json` or `model.safetensors`).
        path: PathBuf,
        /// The field, as a path into the file: `inputs[2]`, `scaler.min[3]`, `config.n_e`,
        /// `__metadata__.lstmed_format_version`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A tensor the configuration requires is absent from the weights file.
    #[error("{path}: missing tensor `{name}`")]
    MissingTensor {
        /// The weights file.
        path: PathBuf,
        /// Tensor name.
        name: String,
    },
    /// The weights file holds a tensor the configuration does not know.
    #[error("{path}: unexpected tensor `{name}`")]
    UnexpectedTensor {
        /// The weights file.
        path: PathBuf,
        /// Tensor name.
        name: String,
    },
    /// A tensor has another shape than the configuration implies.
    #[error("{path}: tensor `{name}` has shape {found:?}, the configuration needs {expected:?}")]
    TensorShape {
        /// The weights file.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Shape the configuration implies.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
    },
    /// A tensor is not stored as little-endian f32.
    #[error("{path}: tensor `{name}` has dtype {found}, expected F32")]
    TensorDtype {
        /// The weights file.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Dtype in the file.
        found: String,
    },
    /// A weight is NaN or infinite.
    #[error("{path}: tensor `{name}` holds a non-finite value at flat index {index}")]
    NonFiniteWeight {
        /// The weights file.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Flat index of the first bad value.
        index: usize,
    },
    /// The weights file's bytes do not match the checksum recorded beside them.
    #[error(
        "{path}: checksum {found} does not match {expected} recorded in config.json (file corrupted or replaced)"
    )]
    Checksum {
        /// The weights file.
        path: PathBuf,
        /// Checksum in `config.json`.
        expected: String,
        /// Checksum of the file's bytes.
        found: String,
    },
    /// A checkpoint cannot be resumed with the given data or does not match itself.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The checkpoint directory.
        path: PathBuf,
        /// What does not match.
        reason: String,
    },
}

/// Result with [`LstmedError`].
pub type Result<T, E = LstmedError> = std::result::Result<T, E>;
