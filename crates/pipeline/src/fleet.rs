//! Closed-loop evaluation run by run, for data sets of any size: the EDM with a run's own
//! parameters drives the whole run from its recorded start against the run's advisory and the
//! route's lights, scored as protocol 3 scores a test run (speed RMSE in time and in position,
//! arrival, the physical checks of `traces::sanity`). The command line reads the runs one at a
//! time and shards the files (`cargo xtask edm evaluate`, docs/scale.md); nothing here holds
//! more than one run.

use std::collections::BTreeMap;
use std::path::Path;

use dataset::{ColumnKind, TableColumn};
use edm::EdmParams;
use traces::sanity::{DriveRules, drive_violations};
use traces::{Advisory, Route, Run};

use crate::eval::protocol3::{ClosedLoopRun, Drive, edm_drive};
use crate::{PipelineError, Result, Stage};

/// Reads the calibrated parameters of every run from a table `calibrate` wrote (`run_id` and
/// the genes of [`edm::GENES`]; other columns ignored), the genes set on `base`.
///
/// Refuses what `dataset::read_table_columns` refuses, a run listed twice (naming both rows)
/// and genes out of the EDM's ranges (naming the run).
pub fn read_fit_params(path: &Path, base: &EdmParams) -> Result<BTreeMap<String, EdmParams>> {
    let mut wanted = vec![("run_id", ColumnKind::Text)];
    wanted.extend(edm::GENES.iter().map(|g| (*g, ColumnKind::Float)));
    let cols = dataset::read_table_columns(path, &wanted)?;
    let (TableColumn::Text(ids), genes) = (&cols[0], &cols[1..]) else {
        unreachable!("read_table_columns returns the kinds asked for")
    };
    let mut rows: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeMap::new();
    for (row, id) in ids.iter().enumerate() {
        if let Some(first) = rows.insert(id.clone(), row) {
            return Err(PipelineError::Empty {
                stage: Stage::Evaluation,
                what: format!(
                    "{}: run {id} has two rows ({} and {})",
                    path.display(),
                    first + 1,
                    row + 1
                ),
            });
        }
        let genome: Vec<f64> = genes
            .iter()
            .map(|c| match c {
                TableColumn::Float(v) => v[row],
                _ => unreachable!("read_table_columns returns the kinds asked for"),
            })
            .collect();
        let params = EdmParams::from_genome(&genome, base).map_err(|e| PipelineError::Run {
            stage: Stage::Evaluation,
            run_id: format!("{id} ({}, row {})", path.display(), row + 1),
            source: Box::new(e.into()),
        })?;
        out.insert(id.clone(), params);
    }
    Ok(out)
}

/// The EDM with `params` driving `run` from its recorded start against `advisory`
/// ([`edm_drive`]), scored against the recording.
pub fn edm_closed_loop(
    route: &Route,
    run: &Run,
    advisory: &Advisory,
    params: &EdmParams,
) -> Result<ClosedLoopRun> {
    let sim = edm_drive(route, run, run.run_id(), advisory, params)?;
    let violations = drive_violations(&sim, route, &DriveRules::default());
    let d = Drive::align(&sim, run, run.duration_s());
    Ok(ClosedLoopRun {
        v_rmse: metrics::rmse(&d.v, &d.v_rec)?,
        err_rmse: metrics::rmse(&d.err, &d.err_rec)?,
        err_time_rmse: metrics::rmse(&d.err_time, &d.err_rec)?,
        arrival_delta_s: d.duration_s - d.recorded_duration_s,
        v_rmse_position: metrics::rmse(&d.v_pos, &d.v_rec_pos)?,
        violations,
    })
}

/// One run's closed-loop scores.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluatedRun {
    /// The run.
    pub run_id: String,
    /// Its driver.
    pub driver_id: String,
    /// The scores.
    pub scores: ClosedLoopRun,
}

/// One row per run: ids, RMSEs, arrival and the physical checks of the model's drive.
pub fn evaluation_table(rows: &[EvaluatedRun]) -> Vec<(&'static str, TableColumn)> {
    let f = |g: fn(&EvaluatedRun) -> f64| TableColumn::Float(rows.iter().map(g).collect());
    let i = |g: fn(&EvaluatedRun) -> usize| {
        TableColumn::Int(rows.iter().map(|r| g(r) as i64).collect())
    };
    vec![
        (
            "run_id",
            TableColumn::Text(rows.iter().map(|r| r.run_id.clone()).collect()),
        ),
        (
            "driver_id",
            TableColumn::Text(rows.iter().map(|r| r.driver_id.clone()).collect()),
        ),
        ("v_rmse_mps", f(|r| r.scores.v_rmse)),
        ("v_rmse_position_mps", f(|r| r.scores.v_rmse_position)),
        ("err_rmse_mps", f(|r| r.scores.err_rmse)),
        ("arrival_delta_s", f(|r| r.scores.arrival_delta_s)),
        ("red_crossings", i(|r| r.scores.violations.red_crossings)),
        (
            "signs_not_served",
            i(|r| r.scores.violations.signs_not_served),
        ),
        (
            "speeding_episodes",
            i(|r| r.scores.violations.speeding_episodes),
        ),
        ("unfinished", i(|r| r.scores.violations.unfinished)),
    ]
}
