//! The hybrid's residual trained as a residual (`hybrid::residual`, docs/hybrid.md): one
//! network per backbone, trained on the training runs only, each with the backbone the test
//! runs get — every training run's own EDM fitted to its advisory for the advisory-fitted
//! variant, the population EDM for the population variant.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use edm::EdmParams;
use hybrid::{ResidualNet, TrainLog, TrainRun};
use serde::{Deserialize, Serialize};

use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::learning::Learning;
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// The trained residuals, by hybrid variant.
#[derive(Debug, Clone)]
pub struct TrainedResiduals {
    /// By variant: the network and its training log.
    pub by_model: BTreeMap<ModelId, (ResidualNet, TrainLog)>,
}

/// What training did, for the results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualSummary {
    /// By variant, the training log.
    pub by_model: BTreeMap<ModelId, TrainLog>,
}

impl TrainedResiduals {
    /// The logs.
    pub fn summary(&self) -> ResidualSummary {
        ResidualSummary {
            by_model: self
                .by_model
                .iter()
                .map(|(k, (_, l))| (*k, l.clone()))
                .collect(),
        }
    }
}

/// Trains the residual of each trained-residual variant on the training runs.
pub fn train(
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    base: &EdmParams,
    cfg: &hybrid::HybridConfig,
) -> Result<TrainedResiduals> {
    let missing = |id: &str, what| PipelineError::Missing {
        stage: Stage::Evaluation,
        run_id: id.to_owned(),
        what,
    };
    let ids = learning.train_ids();
    let population = calibration.speed_limit.median_params(&ids, base)?;
    let mut by_model = BTreeMap::new();
    for (variant, backbone) in ModelId::HYBRID_TRAINED {
        let mut runs = Vec::with_capacity(ids.len());
        for &id in &ids {
            let sr = data.run(id).ok_or_else(|| missing(id, "recorded run"))?;
            let params = match backbone {
                ModelId::EdmPopulation => match population {
                    Some(p) => p,
                    None => continue,
                },
                _ => {
                    calibration
                        .advisory
                        .of(id)
                        .ok_or_else(|| missing(id, "calibration"))?
                        .params
                }
            };
            runs.push(TrainRun {
                run_1hz: learning.run(id).ok_or_else(|| missing(id, "1 Hz run"))?,
                advisory: &sr.advisory,
                params,
                opts: super::protocol3::recorded_start_named(&sr.run, format!("{id}-hybrid-train")),
            });
        }
        if runs.is_empty() {
            continue;
        }
        let trained = hybrid::residual::train(
            &data.route,
            &runs,
            cfg.bound_mps2(),
            runs[0].opts.dt_s,
            cfg.residual(),
        )?;
        by_model.insert(variant, trained);
    }
    Ok(TrainedResiduals { by_model })
}

/// The report's section on the trained residuals (nothing without them): per variant and
/// fit, the samples, the fit's loss and the training runs' closed-loop speed RMSE in
/// position (fit 0 is the backbone alone), the kept fit marked.
pub fn report_section(s: &mut String, summary: Option<&ResidualSummary>) {
    let Some(summary) = summary else {
        return;
    };
    let _ = writeln!(
        s,
        "## Hybrid: the residual trained as a residual
"
    );
    let _ = writeln!(
        s,
        "Trained on the training runs only (docs/hybrid.md); fit 0 is the backbone alone, and \
         the fit kept is the one whose closed loop is closest to the training runs' \
         recordings in position.\n"
    );
    let _ = writeln!(
        s,
        "| variant | fit | samples | loss (m/s²)² | training runs' closed-loop RMSE in position m/s | kept |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---|");
    for (id, log) in &summary.by_model {
        for (i, ((n, mse), e)) in log
            .samples
            .iter()
            .zip(&log.mse)
            .zip(&log.train_rmse_position)
            .enumerate()
        {
            let _ = writeln!(
                s,
                "| {id} | {i} | {n} | {mse:.4} | {e:.3} | {} |",
                if i == log.kept && log.alpha == 1.0 {
                    "yes"
                } else {
                    ""
                }
            );
        }
        for [a, e] in &log.shrink {
            let kept = log.alpha == *a;
            let _ = writeln!(
                s,
                "| {id} | best fit × {a} | | | {e:.3} | {} |",
                if kept { "yes" } else { "" }
            );
        }
    }
    let _ = writeln!(s);
}
