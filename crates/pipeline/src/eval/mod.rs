//! Stage 5, evaluation: the test runs joined with everything earlier stages made for them,
//! then one module per protocol.
//!
//! - [`protocol1`]: the paper's Table 1, the LSTM's 5-s forecasts beside the EDM's whole-run
//!   drive (a view of protocols 2 and 3: nothing is measured twice).
//! - [`protocol2`]: like for like, every model forecasting the same windows from the same
//!   recorded state.
//! - [`protocol3`]: closed loop, each model driving the whole run on its own.

pub mod forecasts;
pub mod joint;
pub mod protocol1;
pub mod protocol2;
pub mod protocol3;
pub mod residual;
pub mod select;

use std::collections::BTreeMap;

use edm::EdmParams;
use lstmed::Lstmed;
use traces::{Advisory, Route, Run};

use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::learning::Learning;
use crate::progress::{Progress, Stage};
use crate::{ModelId, PipelineError, Result};

pub use forecasts::{CaseForecasts, Origin, Paired, RunForecasts};
pub use protocol1::{Protocol1, Table1Run};
pub use protocol2::{Protocol2, RunScore, RunScores, Scores};
pub use protocol3::{CaseDrives, ClosedLoop, ClosedLoopRun, DistributionScores, Drive, Protocol3};

/// One test run with everything the protocols need, found by its id in each stage's output.
#[derive(Debug, Clone)]
pub struct TestCase<'a> {
    /// The run's id.
    pub id: &'a str,
    /// The run at its recorded rate.
    pub run: &'a Run,
    /// The same run at the model rate.
    pub run_1hz: &'a Run,
    /// The advisory it was driven against.
    pub advisory: &'a Advisory,
    /// The parameters of each EDM variant for this run (a variant without parameters, such as
    /// the other-run EDM of a participant whose other run was removed, is absent).
    pub edm: BTreeMap<ModelId, EdmParams>,
    /// The learning stage's window set the case's windows index (the test set for a test
    /// run, the validation set for a validation run).
    pub set: &'a traces::learn::WindowSet,
    /// Its windows, as indices into `set`, in time order.
    pub windows: Vec<usize>,
    /// How the LSTM's acceleration input is defined; the constant-acceleration baseline
    /// reads the same value at each origin.
    pub accel: traces::learn::AccelInput,
}

/// The test runs of the split, each joined by id with its data, 1 Hz run, windows and the
/// parameters of every EDM variant:
///
/// - fitted to the run itself, with the speed limit and with the advisory as the reference;
/// - fitted (to the speed limit) on the same participant's other run: the first other run of
///   the same driver in data order;
/// - the population: the median of each gene over the training runs' fits to the speed limit,
///   the other parameters from `base`.
pub fn test_cases<'a>(
    data: &'a StudyData,
    learning: &'a Learning,
    calibration: &'a Calibration,
    base: &EdmParams,
) -> Result<Vec<TestCase<'a>>> {
    cases(data, learning, calibration, base, Part::Test)
}

/// [`test_cases`] for `n` of the runs the validation windows come from (`Learning::val_ids`),
/// those with at least one window, evenly spaced (all of them when there are fewer), each with
/// its validation windows: what a setting is chosen on before the test runs are seen
/// ([`select`]). Under `SplitSpec::RunTail` these are training runs whose last part gave the
/// windows.
pub fn validation_cases<'a>(
    data: &'a StudyData,
    learning: &'a Learning,
    calibration: &'a Calibration,
    base: &EdmParams,
    n: usize,
) -> Result<Vec<TestCase<'a>>> {
    cases(data, learning, calibration, base, Part::Validation(n))
}

/// [`test_cases`] for `n` training runs with at least one window, evenly spaced over the
/// training list (all of them when there are fewer), each with its training windows: what a
/// setting is chosen on when the split holds no validation runs. The LSTM has trained on these
/// windows.
pub fn training_cases<'a>(
    data: &'a StudyData,
    learning: &'a Learning,
    calibration: &'a Calibration,
    base: &EdmParams,
    n: usize,
) -> Result<Vec<TestCase<'a>>> {
    cases(data, learning, calibration, base, Part::Training(n))
}

/// Which runs [`cases`] joins.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Test,
    Validation(usize),
    Training(usize),
}

/// `n` of `ids` evenly spaced, the first included (all of them when `n ≥ ids.len()`).
fn spaced(ids: Vec<&str>, n: usize) -> Vec<&str> {
    let len = ids.len();
    if n >= len {
        return ids;
    }
    (0..n).map(|k| ids[k * len / n]).collect()
}

fn cases<'a>(
    data: &'a StudyData,
    learning: &'a Learning,
    calibration: &'a Calibration,
    base: &EdmParams,
    part: Part,
) -> Result<Vec<TestCase<'a>>> {
    let missing = |id: &str, what| PipelineError::Missing {
        stage: Stage::Evaluation,
        run_id: id.to_owned(),
        what,
    };
    let population = calibration
        .speed_limit
        .median_params(&learning.train_ids(), base)?;
    type WindowsOf = fn(&Learning, &str) -> Vec<usize>;
    let (ids, set, windows_of, n): (_, _, WindowsOf, _) = match part {
        Part::Test => (
            learning.test_ids(),
            &learning.data.test,
            Learning::test_windows_of,
            None,
        ),
        Part::Validation(n) => (
            learning.val_ids(),
            &learning.data.val,
            Learning::val_windows_of,
            Some(n),
        ),
        Part::Training(n) => (
            learning.train_ids(),
            &learning.data.train,
            Learning::train_windows_of,
            Some(n),
        ),
    };
    // A selection run without windows (too short to cut one) has no forecast to score, so
    // it is passed over before the runs are spaced; every test run is kept.
    let ids = match n {
        None => ids,
        Some(n) => spaced(
            ids.into_iter()
                .filter(|id| !windows_of(learning, id).is_empty())
                .collect(),
            n,
        ),
    };
    ids.into_iter()
        .map(|id| {
            let sr = data.run(id).ok_or_else(|| missing(id, "recorded run"))?;
            let own = |fits: &crate::calibration::RunFits| {
                fits.of(id)
                    .map(|f| f.params)
                    .ok_or_else(|| missing(id, "calibration"))
            };
            let mut edm = BTreeMap::from([
                (ModelId::EdmLimitFit, own(&calibration.speed_limit)?),
                (ModelId::EdmAdvisoryFit, own(&calibration.advisory)?),
            ]);
            let other = data
                .runs
                .iter()
                .find(|r| r.id() != id && r.run.driver_id() == sr.run.driver_id())
                .and_then(|r| calibration.speed_limit.of(r.id()));
            if let Some(f) = other {
                edm.insert(ModelId::EdmOtherRun, f.params);
            }
            if let Some(p) = population {
                edm.insert(ModelId::EdmPopulation, p);
            }
            Ok(TestCase {
                id: sr.id(),
                run: &sr.run,
                run_1hz: learning.run(id).ok_or_else(|| missing(id, "1 Hz run"))?,
                advisory: &sr.advisory,
                edm,
                set,
                windows: windows_of(learning, id),
                accel: learning.data.config.windows().accel,
            })
        })
        .collect()
}

/// What the evaluation produces: the scores, and the forecasts and drives behind them (for
/// the figures).
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Protocol 2 scores.
    pub protocol2: Protocol2,
    /// Protocol 3 scores.
    pub protocol3: Protocol3,
    /// Per test run, every model's forecasts.
    pub forecasts: Vec<CaseForecasts>,
    /// Per test run, every model's whole-run drive.
    pub drives: Vec<CaseDrives>,
    /// The trained residuals' training logs (`None` without them).
    pub residuals: Option<residual::ResidualSummary>,
    /// The joint calibrations of the hybrid's backbone (`None` unless the hybrid's settings
    /// ask for them).
    pub joint: Option<joint::JointSummary>,
    /// The choice of the hybrid's bound before the test (`None` unless the plan asks for it).
    pub selection: Option<select::Selection>,
}

/// Runs protocols 2 and 3 on every test case (one progress unit per case), with the hybrid
/// variants when `hybrid` is given; protocol 1 is [`protocol1::table`] of their scores.
pub fn evaluate(
    route: &Route,
    model: &Lstmed,
    cases: &[TestCase<'_>],
    hybrid: Option<&hybrid::HybridConfig>,
    progress: &mut impl Progress,
) -> Result<Evaluation> {
    evaluate_with(route, model, cases, hybrid, None, progress)
}

/// [`evaluate`], with the hybrid variants of `trained`'s residuals too.
pub fn evaluate_with(
    route: &Route,
    model: &Lstmed,
    cases: &[TestCase<'_>],
    hybrid: Option<&hybrid::HybridConfig>,
    trained: Option<&residual::TrainedResiduals>,
    progress: &mut impl Progress,
) -> Result<Evaluation> {
    if cases.is_empty() {
        return Err(PipelineError::Empty {
            stage: Stage::Evaluation,
            what: "no test run".to_owned(),
        });
    }
    let mut forecasts = Vec::with_capacity(cases.len());
    let mut drives = Vec::with_capacity(cases.len());
    let joint_cfg = hybrid.and_then(|h| h.joint().map(|j| (h, j)));
    let mut joint_runs = Vec::new();
    for case in cases {
        let mut f = forecasts::all_models(route, model, case, hybrid)?;
        let mut d = protocol3::drives(route, model, case, hybrid)?;
        if let Some(tr) = trained {
            forecasts::add_trained(route, case, tr, &mut f)?;
            protocol3::add_trained(route, case, tr, &mut d)?;
        }
        if let Some((h, j)) = joint_cfg
            && let Some(r) = joint::add(route, model, case, h, j, &mut f, &mut d)?
        {
            joint_runs.push(r);
        }
        forecasts.push(f);
        drives.push(d);
        progress.advance(Stage::Evaluation, 1, case.id);
    }
    let horizon = model.spec().horizon;
    Ok(Evaluation {
        protocol2: protocol2::score(&forecasts, horizon)?,
        protocol3: protocol3::score(&drives)?,
        forecasts,
        drives,
        residuals: None,
        joint: joint_cfg.map(|(_, j)| joint::JointSummary {
            settings: *j.raw(),
            runs: joint_runs,
        }),
        selection: None,
    })
}
