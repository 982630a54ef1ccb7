//! The study as a library: the reproduction of the paper as typed stages, each a function from
//! the earlier stages' outputs to its own.
//!
//! | stage | function | output |
//! |---|---|---|
//! | plan | [`PlanRaw::check`] | [`Plan`] (every sub-configuration checked up front) |
//! | 1 data | [`data::load`] | [`StudyData`]: runs, each with the advisory it was shown |
//! | 2 learning data | [`learning::prepare`] | [`Learning`]: 1 Hz runs, split, scaler, windows |
//! | 3 calibration | [`calibration::run`] | [`Calibration`]: the EDM fitted to every run |
//! | 4 training | [`training::run`] | [`Training`]: the LSTM encoder-decoder |
//! | 5 evaluation | [`eval::test_cases`], [`eval::evaluate`] | [`eval::Evaluation`]: protocols 2 and 3 (protocol 1 is a view of them) |
//! | 6 uncertainty | [`uncertainty::run`] | [`uncertainty::Uncertainty`]: probabilistic forecasts, conformal intervals, on held-out participants |
//! | 7 adaptation | [`uncertainty::adaptation`] | [`uncertainty::AdaptationResults`]: the population model adapted to one driver |
//! | 8 energy | [`energy::run`] | [`energy::Energy`]: every run's energy, its advisory's, the models' |
//! | 9 advise | [`advise::run`] | [`advise::Advise`]: the human-aware advisory, designed with the training participants' EDMs, evaluated on the held-out participants |
//! | results | [`Results`] | the versioned schema of `results.json` |
//! | report, figures | [`report::render`], [`figures::render`] | markdown, PNG and SVG in memory |
//! | check | [`check::against_expected`] | every field against an expected file |
//!
//! [`run`] chains them. Stages find runs by id, never by position in a parallel vector, and
//! models by [`ModelId`], never by name. Nothing here writes a file: the caller (`cargo xtask
//! reproduce`) writes the outcome, and shows the [`Progress`] it is given.
//!
//! ```no_run
//! // The quick configuration, programmatically (about 20 s on 2 cores).
//! let plan = pipeline::PlanRaw::quick().check()?;
//! let outcome = pipeline::run(&plan, &mut pipeline::Silent)?;
//! let p2 = &outcome.results.protocol2.pooled;
//! println!(
//!     "LSTM speed RMSE {:.2} m/s, EDM {:.2} m/s",
//!     p2[&pipeline::ModelId::LstmEd].v_rmse,
//!     p2[&pipeline::ModelId::EdmLimitFit].v_rmse
//! );
//! print!("{}", outcome.report);
//! # Ok::<(), pipeline::PipelineError>(())
//! ```
//!
//! A tiny plan runs in about a second, for trying a change or a new stage:
//!
//! ```
//! use pipeline::{DataSource, ModelId, PlanRaw, SplitSpec};
//!
//! let plan = PlanRaw {
//!     name: "tiny".into(),
//!     source: DataSource::VirtualStudy { participants: 3 },
//!     split: SplitSpec::RunTail {
//!         n_test: 1,
//!         val_fraction: 0.1,
//!     },
//!     population: 10,
//!     generations: 1,
//!     epochs: 1,
//!     uncertainty: None,
//!     ..PlanRaw::quick()
//! }
//! .check()?;
//! let outcome = pipeline::run(&plan, &mut pipeline::Silent)?;
//! let r = &outcome.results;
//! assert_eq!(r.data.test_runs.len(), 1);
//! // Table 1 is built from protocols 2 and 3, run by run.
//! let table1 = r.protocol1()?;
//! assert_eq!(
//!     table1.runs[0].lstm_v,
//!     r.protocol2.per_run[0].models[&ModelId::LstmEd].v_rmse
//! );
//! # Ok::<(), pipeline::PipelineError>(())
//! ```
//!
//! Invariant: no file is written and no global state is touched; the same plan gives the same
//! results on the same machine and thread count.

#![warn(missing_docs)]

pub mod advise;
pub mod calibration;
pub mod check;
pub mod data;
pub mod energy;
mod error;
pub mod eval;
pub mod figures;
pub mod fleet;
pub mod learning;
mod model_id;
pub mod plan;
pub mod progress;
pub mod report;
pub mod results;
pub mod training;
pub mod uncertainty;

use std::time::Instant;

pub use calibration::Calibration;
pub use data::{StudyData, StudyRun};
pub use dataset::learning::SplitSpec;
pub use error::{PipelineError, Result};
pub use learning::Learning;
pub use model_id::ModelId;
pub use plan::{DataSource, Plan, PlanRaw, UncertaintyPlan};
pub use progress::{Progress, Recorder, Silent, Stage};
pub use results::{DataSummary, Results, SCHEMA_VERSION, Timings};
pub use training::Training;

/// Everything a reproduction produces.
#[derive(Debug)]
pub struct Outcome {
    /// Every number.
    pub results: Results,
    /// `report.md`.
    pub report: String,
    /// The report's figures.
    pub figures: Vec<figures::NamedFigure>,
    /// The EDM fits (`calibration.csv`: [`Calibration::table`]).
    pub calibration: Calibration,
    /// The trained LSTM and its log.
    pub training: Training,
}

/// Runs every stage of `plan` in order, reporting to `progress`.
pub fn run(plan: &Plan, progress: &mut impl Progress) -> Result<Outcome> {
    let started = Instant::now();
    let mut timings = Timings::default();
    let data = timed(progress, &mut timings, Stage::Data, 0, |_| data::load(plan))?;
    run_on(plan, data, progress, started, timings)
}

/// Runs every stage after the data stage on `data` (runs you loaded or made yourself).
pub fn run_with_data(
    plan: &Plan,
    data: StudyData,
    progress: &mut impl Progress,
) -> Result<Outcome> {
    run_on(plan, data, progress, Instant::now(), Timings::default())
}

fn run_on(
    plan: &Plan,
    data: StudyData,
    progress: &mut impl Progress,
    started: Instant,
    mut timings: Timings,
) -> Result<Outcome> {
    let t = &mut timings;
    let learning = timed(progress, t, Stage::Learning, 0, |_| {
        learning::prepare(plan, &data)
    })?;
    let units = calibration::progress_units(plan, data.runs.len());
    let calibration = timed(progress, t, Stage::Calibration, units, |p| {
        calibration::run(plan, &data, p)
    })?;
    let epochs = training::progress_units(plan);
    let training = timed(progress, t, Stage::Training, epochs, |p| {
        training::run(plan, &data, &learning, p)
    })?;
    let base = plan.base_params();
    let cases = eval::test_cases(&data, &learning, &calibration, base)?;
    let model = &training.trained.model;
    let selection_cases = plan
        .hybrid_select()
        .map(|sel| eval::select::cases(&data, &learning, &calibration, base, sel))
        .transpose()?;
    let units = cases.len() as u64
        + match (plan.hybrid_select(), &selection_cases) {
            (Some(sel), Some((_, c))) => eval::select::progress_units(sel, c.len()),
            _ => 0,
        };
    let evaluation = timed(progress, t, Stage::Evaluation, units, |p| {
        let (hybrid_cfg, selection) = match (plan.hybrid(), plan.hybrid_select()) {
            (Some(h), Some(sel)) => {
                let (on, sc) = selection_cases.as_ref().expect("made with the selection");
                let chosen = eval::select::choose(&data.route, model, sc, *on, h, sel, p)?;
                let cfg = eval::select::apply(h, &chosen)?;
                (Some(cfg), Some(chosen))
            }
            (h, _) => (h.copied(), None),
        };
        // The trained residuals (docs/hybrid.md) on the training runs, with the hybrids.
        let trained = match &hybrid_cfg {
            None => None,
            Some(h) => Some(eval::residual::train(
                &data,
                &learning,
                &calibration,
                base,
                h,
            )?),
        };
        let (h, tr) = (hybrid_cfg.as_ref(), trained.as_ref());
        let mut ev = eval::evaluate_with(&data.route, model, &cases, h, tr, p)?;
        ev.residuals = trained.map(|t| t.summary());
        ev.selection = selection;
        Ok(ev)
    })?;
    let uncertainty = match plan.uncertainty() {
        None => None,
        Some(u) => Some(timed(
            progress,
            t,
            Stage::Uncertainty,
            u.epochs as u64,
            |p| uncertainty::run(plan, u, &data, &calibration, p),
        )?),
    };
    let adaptation = match &uncertainty {
        None => None,
        Some(u) => {
            let n = u.learning.split.test.len() as u64 / 2;
            Some(timed(progress, t, Stage::Adaptation, n, |p| {
                uncertainty::adaptation(&data, u, p)
            })?)
        }
    };
    let energy = timed(progress, t, Stage::Energy, 0, |_| {
        energy::run(plan.vehicle(), &data, &calibration, &cases, &evaluation)
    })?;
    let advise = timed(progress, t, Stage::Advise, 0, |_| {
        advise::run_opts(
            plan,
            &data,
            &learning,
            &calibration,
            Some(model),
            &advisory::Design::default(),
            &advise::StageOptions {
                designers: plan.designers(),
                ..advise::StageOptions::default()
            },
        )
    })?;
    let figures = timed(progress, t, Stage::Figures, 0, |_| {
        let mut f = figures::render(&data, &calibration, &cases, &evaluation, &energy)?;
        f.extend(figures::advise(&advise)?);
        if let Some(series) = uncertainty.as_ref().and_then(|u| u.figure.as_ref()) {
            f.push(uncertainty::figure(series)?);
        }
        Ok(f)
    })?;
    timings.total = started.elapsed().as_secs_f64();
    let d = &learning.data;
    let ids = |v: Vec<&str>| v.into_iter().map(str::to_owned).collect::<Vec<_>>();
    let results = Results {
        schema_version: SCHEMA_VERSION,
        plan: plan.raw().clone(),
        data: DataSummary {
            source: data.source.clone(),
            runs: data.runs.len(),
            removed: data.removed.clone(),
            test_runs: ids(learning.test_ids()),
            val_runs: ids(learning.val_ids()),
            train_runs: d.split.train.len(),
            train_windows: d.train.len(),
            val_windows: d.val.len(),
            test_windows: d.test.len(),
        },
        calibration: calibration.summary(),
        training: training.summary.clone(),
        protocol2: evaluation.protocol2,
        protocol3: evaluation.protocol3,
        energy: energy.results,
        uncertainty: uncertainty.map(|u| u.results),
        adaptation,
        advise: Some(advise.results),
        timings_s: Some(timings),
        hybrid_residual: evaluation.residuals.clone(),
        hybrid_joint: evaluation.joint.clone(),
        hybrid_select: evaluation.selection.clone(),
    };
    let report = report::render(&results)?;
    Ok(Outcome {
        results,
        report,
        figures,
        calibration,
        training,
    })
}

/// Runs one stage between `start` and `finish` calls and records its wall time.
fn timed<P: Progress, T>(
    progress: &mut P,
    timings: &mut Timings,
    stage: Stage,
    units: u64,
    f: impl FnOnce(&mut P) -> Result<T>,
) -> Result<T> {
    let t0 = Instant::now();
    progress.start(stage, units);
    let out = f(progress)?;
    let secs = t0.elapsed().as_secs_f64();
    timings.stages.insert(stage, secs);
    progress.finish(stage, secs, "");
    Ok(out)
}
