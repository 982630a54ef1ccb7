//! Protocol 1, the paper's Table 1: per test run, the LSTM's 5-s forecasts (protocol 2) beside
//! the calibrated EDM driving the whole run (protocol 3). A view: it measures nothing itself.

use serde::{Deserialize, Serialize};

use super::{Protocol2, Protocol3};
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// One row of Table 1, m/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Run {
    /// The run.
    pub run_id: String,
    /// LSTM speed RMSE over every forecast step.
    pub lstm_v: f64,
    /// EDM speed RMSE over the whole run.
    pub edm_v: f64,
    /// LSTM tracking-error RMSE.
    pub lstm_err: f64,
    /// EDM tracking-error RMSE (its speed minus the advisory at its own position).
    pub edm_err: f64,
}

/// Table 1 with its pooled row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Protocol1 {
    /// Per test run, in split order.
    pub runs: Vec<Table1Run>,
    /// Pooled over the test runs.
    pub pooled: Table1Run,
}

/// Table 1 from protocol 2's LSTM and protocol 3's EDM, matched by run id.
pub fn table(p2: &Protocol2, p3: &Protocol3) -> Result<Protocol1> {
    let missing = |run_id: &str, what| PipelineError::Missing {
        stage: Stage::Evaluation,
        run_id: run_id.to_owned(),
        what,
    };
    let runs = p2
        .per_run
        .iter()
        .map(|r| {
            let l = r
                .models
                .get(&ModelId::LstmEd)
                .ok_or_else(|| missing(&r.run_id, "LSTM forecasts"))?;
            let e = p3
                .per_run
                .iter()
                .find(|c| c.run_id == r.run_id)
                .and_then(|c| c.models.get(&ModelId::EdmCalibrated))
                .ok_or_else(|| missing(&r.run_id, "EDM drive"))?;
            Ok(Table1Run {
                run_id: r.run_id.clone(),
                lstm_v: l.v_rmse,
                edm_v: e.v_rmse,
                lstm_err: l.err_rmse,
                edm_err: e.err_rmse,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let l = p2
        .pooled
        .get(&ModelId::LstmEd)
        .ok_or_else(|| missing("(pooled)", "LSTM forecasts"))?;
    let e = p3
        .pooled
        .get(&ModelId::EdmCalibrated)
        .ok_or_else(|| missing("(pooled)", "EDM drive"))?;
    Ok(Protocol1 {
        runs,
        pooled: Table1Run {
            run_id: "pooled".to_owned(),
            lstm_v: l.v_rmse,
            edm_v: e.v_rmse,
            lstm_err: l.err_rmse,
            edm_err: e.err_rmse,
        },
    })
}
