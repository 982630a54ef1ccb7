//! The results schema: every number of a reproduction, serialised as `results.json`
//! (documented field by field in `docs/reproduce.md`). What was not measured is `None`
//! (`null`), never a stand-in number; protocol 1 is derived from protocols 2 and 3 on demand.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::advise::AdviseResults;
use crate::calibration::CalibrationResults;
use crate::energy::EnergyResults;
use crate::eval::{Protocol1, Protocol2, Protocol3, protocol1};
use crate::plan::PlanRaw;
use crate::progress::Stage;
use crate::training::TrainingSummary;
use crate::{PipelineError, Result};

/// Version of the schema below; bump it on any change of shape or meaning.
pub const SCHEMA_VERSION: u32 = 7;

/// Every number of one reproduction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Results {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// The plan as given.
    pub plan: PlanRaw,
    /// The data.
    pub data: DataSummary,
    /// The EDM fitted to every run, against each reference.
    pub calibration: CalibrationResults,
    /// The LSTM's training.
    pub training: TrainingSummary,
    /// Protocol 2: like-for-like forecasts.
    pub protocol2: Protocol2,
    /// Protocol 3: closed loop.
    pub protocol3: Protocol3,
    /// Energy: every run, its advisory driven exactly, the models' drives.
    pub energy: EnergyResults,
    /// Probabilistic forecasts on held-out participants (`None`: the plan skipped the stage).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<crate::uncertainty::UncertaintyResults>,
    /// Adaptation to one driver (`None`: skipped).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptation: Option<crate::uncertainty::AdaptationResults>,
    /// Advisory design: the human-aware advisory against the others on held-out drivers
    /// (absent from results written without the advise stage).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub advise: Option<AdviseResults>,
    /// Wall time of each stage, s (left out of the expected files: machines differ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timings_s: Option<Timings>,
    /// The hybrid's trained residuals: each variant's training log (docs/hybrid.md; `None`
    /// without the hybrid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hybrid_residual: Option<crate::eval::residual::ResidualSummary>,
    /// The hybrid's backbone fitted with the LSTM in the loop, per test run (docs/hybrid.md;
    /// `None` unless the hybrid's settings ask for it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hybrid_joint: Option<crate::eval::joint::JointSummary>,
    /// The hybrid's bound chosen before the test, with the scores it was chosen on
    /// (docs/hybrid.md; `None` unless the plan asks for it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hybrid_select: Option<crate::eval::select::Selection>,
}

/// Wall time per stage and in total, s.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// By stage.
    pub stages: BTreeMap<Stage, f64>,
    /// The whole pipeline.
    pub total: f64,
}

/// What the data were.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    /// `virtual study (…)` or the trace file.
    pub source: String,
    /// Runs used.
    pub runs: usize,
    /// Runs removed as outliers, with the reason.
    pub removed: Vec<String>,
    /// Test run ids, in split order.
    pub test_runs: Vec<String>,
    /// Ids of the runs the validation windows come from (whole validation runs, or training
    /// runs whose last part gave them).
    pub val_runs: Vec<String>,
    /// Training runs.
    pub train_runs: usize,
    /// Training windows.
    pub train_windows: usize,
    /// Validation windows.
    pub val_windows: usize,
    /// Test windows.
    pub test_windows: usize,
}

impl Results {
    /// Protocol 1 (the paper's Table 1), from protocols 2 and 3.
    pub fn protocol1(&self) -> Result<Protocol1> {
        protocol1::table(&self.protocol2, &self.protocol3)
    }

    /// `results.json`: pretty JSON with a final newline.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)? + "\n")
    }

    /// The expected-values file for these results: everything but the timings.
    pub fn expected_json(&self) -> Result<String> {
        Self {
            timings_s: None,
            ..self.clone()
        }
        .to_json()
    }

    /// Parses results written by [`Results::to_json`] of this schema version; `path` names
    /// the file in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| PipelineError::Expected {
                path: path.to_owned(),
                reason: e.to_string(),
            })?;
        let version = value
            .get("schema_version")
            .and_then(serde_json::Value::as_u64);
        if version != Some(u64::from(SCHEMA_VERSION)) {
            return Err(PipelineError::Expected {
                path: path.to_owned(),
                reason: format!(
                    "schema_version {}, this build reads {SCHEMA_VERSION} (re-bless the file)",
                    version.map_or("missing".to_owned(), |v| v.to_string())
                ),
            });
        }
        serde_json::from_value(value).map_err(|e| PipelineError::Expected {
            path: path.to_owned(),
            reason: e.to_string(),
        })
    }
}
