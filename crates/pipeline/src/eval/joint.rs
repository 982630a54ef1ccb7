//! The hybrid whose backbone is calibrated with the LSTM's residual in the loop
//! (`hybrid::joint`): per test run, from the EDM fitted to the run's advisory, in sample as
//! that EDM; its forecasts and drive join the other models' (docs/hybrid.md).

use std::fmt::Write as _;

use lstmed::Lstmed;
use serde::{Deserialize, Serialize};
use traces::Route;
use traces::sanity::{DriveRules, drive_violations};

use super::TestCase;
use super::forecasts::CaseForecasts;
use super::protocol3::{CaseDrives, Drive, recorded_start_named};
use crate::{ModelId, Result};

/// One test run's joint calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointRun {
    /// The run.
    pub run_id: String,
    /// The objective of the EDM fitted to the advisory, driving alone, m/s.
    pub edm_cost: f64,
    /// The objective of the hybrid on the EDM fitted to the advisory (the start), m/s.
    pub start_cost: f64,
    /// The objective of the hybrid on the fitted backbone, m/s.
    pub cost: f64,
    /// Hybrid drives the GA ran.
    pub evaluations: usize,
    /// The fitted backbone.
    pub params: edm::EdmParamsRaw,
}

/// Every test run's joint calibration, for the results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointSummary {
    /// The settings.
    pub settings: hybrid::JointFitRaw,
    /// By test run, in test order.
    pub runs: Vec<JointRun>,
}

/// Fits the joint backbone of `case` (`None` when the run has no advisory fit) and adds the
/// variant's forecasts (from the LSTM's origins in `f`) and drive (from the recorded start)
/// to `f` and `d`.
pub fn add(
    route: &Route,
    model: &Lstmed,
    case: &TestCase<'_>,
    cfg: &hybrid::HybridConfig,
    joint: &hybrid::JointFit,
    f: &mut CaseForecasts,
    d: &mut CaseDrives,
) -> Result<Option<JointRun>> {
    let (id, backbone) = ModelId::HYBRID_JOINT;
    let Some(start) = case.edm.get(&backbone) else {
        return Ok(None);
    };
    let opts = recorded_start_named(case.run, format!("{}-hybrid-joint", case.id));
    let fit = hybrid::fit_backbone(
        model,
        route,
        case.advisory,
        case.run_1hz,
        start,
        &opts,
        cfg,
        joint,
    )?;
    let edm_run = &d
        .by_model
        .get(&backbone)
        .ok_or(crate::PipelineError::Missing {
            stage: crate::Stage::Evaluation,
            run_id: case.id.to_owned(),
            what: "the advisory fit's closed-loop drive",
        })?
        .0;
    let edm_cost = joint.raw().objective.score(edm_run, case.run_1hz);
    let lstm = f
        .by_model
        .get(&ModelId::LstmEd)
        .ok_or(crate::PipelineError::Missing {
            stage: crate::Stage::Evaluation,
            run_id: case.id.to_owned(),
            what: "the LSTM's forecasts",
        })?;
    let fc = super::forecasts::hybrid(&fit.params, route, case, lstm, cfg)?;
    f.by_model.insert(id, fc);
    let sim = hybrid::drive(model, route, case.advisory, &fit.params, &opts, cfg)?.run;
    d.violations
        .insert(id, drive_violations(&sim, route, &DriveRules::default()));
    let aligned = Drive::align(&sim, case.run_1hz, case.run.duration_s());
    d.by_model.insert(id, (sim, aligned));
    Ok(Some(JointRun {
        run_id: case.id.to_owned(),
        edm_cost,
        start_cost: fit.start_cost,
        cost: fit.cost,
        evaluations: fit.evaluations,
        params: fit.params.to_raw(),
    }))
}

/// The report's section on the joint calibration (nothing without it).
pub fn report_section(s: &mut String, summary: Option<&JointSummary>) {
    let Some(summary) = summary else {
        return;
    };
    let j = &summary.settings;
    let _ = writeln!(
        s,
        "## Hybrid: the backbone fitted with the LSTM in the loop\n"
    );
    let _ = writeln!(
        s,
        "Per test run, the EDM's genes refitted by the GA (population {}, {} generations, \
         seed {}, starting from the EDM fitted to the run's advisory) so that the hybrid's own \
         closed-loop drive matches the recording (objective: speed RMSE in {}, also given for \
         the EDM alone); in sample, as the EDM it starts from (docs/hybrid.md). Its drives and forecasts are the variant \
         `{}` of protocols 2 and 3.\n",
        j.population,
        j.generations,
        j.seed,
        match j.objective {
            hybrid::Objective::Time => "time",
            hybrid::Objective::Position => "position",
        },
        ModelId::HYBRID_JOINT.0
    );
    let _ = writeln!(
        s,
        "| run | EDM alone, m/s | hybrid at the start, m/s | fitted, m/s | hybrid drives | a | b | δ | θ0 | c1 |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &summary.runs {
        let p = &r.params;
        let _ = writeln!(
            s,
            "| {} | {:.3} | {:.3} | {:.3} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            r.run_id,
            r.edm_cost,
            r.start_cost,
            r.cost,
            r.evaluations,
            p.a,
            p.b,
            p.delta,
            p.theta0,
            p.c1
        );
    }
    let _ = writeln!(s);
}
