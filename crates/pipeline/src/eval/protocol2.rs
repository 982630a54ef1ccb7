//! Protocol 2, like for like: every model forecasts the same windows from the same recorded
//! state; RMSE pooled over the test runs, per horizon step, and per run.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::forecasts::{CaseForecasts, Paired};
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// RMSE figures of one model over many forecasts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Speed RMSE over every forecast step, m/s.
    pub v_rmse: f64,
    /// Tracking-error RMSE, m/s.
    pub err_rmse: f64,
    /// Speed bias (mean predicted − actual), m/s.
    pub v_bias: f64,
    /// Speed RMSE per horizon step (1 s, 2 s, …), m/s.
    pub v_rmse_per_step: Vec<f64>,
    /// Tracking-error RMSE per horizon step, m/s.
    pub err_rmse_per_step: Vec<f64>,
    /// Forecast points scored.
    pub n: usize,
}

impl Scores {
    /// Scores speed and error forecasts laid out `[origin][step]` with `horizon` steps.
    pub fn of(v: &Paired, err: &Paired, horizon: usize) -> Result<Self> {
        Ok(Self {
            v_rmse: metrics::rmse(&v.pred, &v.actual)?,
            err_rmse: metrics::rmse(&err.pred, &err.actual)?,
            v_bias: metrics::bias(&v.pred, &v.actual)?,
            v_rmse_per_step: metrics::rmse_per_step(&v.pred, &v.actual, horizon)?,
            err_rmse_per_step: metrics::rmse_per_step(&err.pred, &err.actual, horizon)?,
            n: v.pred.len(),
        })
    }
}

/// One model's RMSE on one run, m/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunScore {
    /// Speed RMSE.
    pub v_rmse: f64,
    /// Tracking-error RMSE.
    pub err_rmse: f64,
}

/// Every model's RMSE on one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunScores {
    /// The run.
    pub run_id: String,
    /// By model.
    pub models: BTreeMap<ModelId, RunScore>,
}

/// Protocol 2's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Protocol2 {
    /// Pooled over the test runs, by model.
    pub pooled: BTreeMap<ModelId, Scores>,
    /// Per test run, in split order.
    pub per_run: Vec<RunScores>,
}

/// Scores every model's forecasts, pooled and per run. Every model must have forecast the
/// same origins on a run as the others (the like-for-like condition), or it is an error.
pub fn score(cases: &[CaseForecasts], horizon: usize) -> Result<Protocol2> {
    let mut pooled: BTreeMap<ModelId, (Paired, Paired)> = BTreeMap::new();
    let mut per_run = Vec::with_capacity(cases.len());
    for case in cases {
        let mut reference: Option<(ModelId, &[super::Origin])> = None;
        let mut models = BTreeMap::new();
        for (&id, f) in &case.by_model {
            match reference {
                None => reference = Some((id, &f.origins)),
                Some((first, origins)) if origins != f.origins.as_slice() => {
                    return Err(PipelineError::Empty {
                        stage: Stage::Evaluation,
                        what: format!(
                            "run {}: {id} forecast other origins than {first}",
                            case.run_id
                        ),
                    });
                }
                Some(_) => {}
            }
            if f.horizon != horizon {
                return Err(PipelineError::Empty {
                    stage: Stage::Evaluation,
                    what: format!(
                        "run {}: {id} forecast {} steps, not {horizon}",
                        case.run_id, f.horizon
                    ),
                });
            }
            models.insert(
                id,
                RunScore {
                    v_rmse: metrics::rmse(&f.v.pred, &f.v.actual)?,
                    err_rmse: metrics::rmse(&f.err.pred, &f.err.actual)?,
                },
            );
            let (v, e) = pooled.entry(id).or_default();
            v.extend(&f.v);
            e.extend(&f.err);
        }
        per_run.push(RunScores {
            run_id: case.run_id.clone(),
            models,
        });
    }
    let pooled = pooled
        .iter()
        .map(|(&id, (v, e))| Ok((id, Scores::of(v, e, horizon)?)))
        .collect::<Result<_>>()?;
    Ok(Protocol2 { pooled, per_run })
}
