//! The pipeline's one error type: what went wrong, in which stage, for which run.

use crate::ModelId;
use crate::progress::Stage;

/// Everything that can stop the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A field of the plan is out of its range.
    #[error("plan field `{field}` = {value}: {reason}")]
    Plan {
        /// The field.
        field: &'static str,
        /// Its value, as written.
        value: String,
        /// What the field requires.
        reason: String,
    },
    /// A stage failed on one run.
    #[error("{stage} stage, run {run_id}: {source}")]
    Run {
        /// The stage.
        stage: Stage,
        /// The run.
        run_id: String,
        /// The cause.
        #[source]
        source: Box<PipelineError>,
    },
    /// A model's forecast from one origin of a run failed.
    #[error("{model} on run {run_id} from t = {t_s} s: {source}")]
    Forecast {
        /// The model.
        model: ModelId,
        /// The run.
        run_id: String,
        /// Forecast origin, s.
        t_s: f64,
        /// The cause.
        #[source]
        source: edm::EdmError,
    },
    /// A run the stage needs is missing from an earlier stage's output.
    #[error("{stage} stage: run {run_id} has no {what}")]
    Missing {
        /// The stage.
        stage: Stage,
        /// The run.
        run_id: String,
        /// What is missing (`calibration`, `1 Hz run`, …).
        what: &'static str,
    },
    /// The data hold no test run, or nothing to score.
    #[error("{stage} stage: {what}")]
    Empty {
        /// The stage.
        stage: Stage,
        /// What is empty.
        what: String,
    },
    /// An expected-results file does not parse or has another schema version.
    #[error("expected results {path}: {reason}")]
    Expected {
        /// The file (as given).
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// Run and route types.
    #[error(transparent)]
    Trace(#[from] traces::TraceError),
    /// Advisory design.
    #[error(transparent)]
    Advisory(#[from] advisory::AdvisoryError),
    /// The EDM.
    #[error(transparent)]
    Edm(#[from] edm::EdmError),
    /// The genetic algorithm.
    #[error(transparent)]
    Calibrate(#[from] calibrate::CalibrateError),
    /// The LSTM encoder-decoder.
    #[error(transparent)]
    Lstmed(#[from] lstmed::LstmedError),
    /// The hybrid model refused.
    #[error(transparent)]
    Hybrid(#[from] hybrid::HybridError),
    /// Vehicle energy.
    #[error(transparent)]
    Energy(#[from] energy::EnergyError),
    /// Files, the virtual study and learning data.
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    /// Metrics, tables and figures.
    #[error(transparent)]
    Metrics(#[from] metrics::MetricsError),
    /// Serialising the results.
    #[error("results JSON: {0}")]
    Json(#[from] serde_json::Error),
}

impl PipelineError {
    /// Wraps `self` as the failure of `stage` on run `run_id`.
    pub fn in_run(self, stage: Stage, run_id: &str) -> Self {
        PipelineError::Run {
            stage,
            run_id: run_id.to_owned(),
            source: Box::new(self),
        }
    }
}

/// The pipeline's result type.
pub type Result<T, E = PipelineError> = std::result::Result<T, E>;
