//! Stage 1, data: the runs of the study, each with the advisory it was shown, on one route.
//!
//! The virtual study keeps each run's own advisory (the profile the participant saw, by its
//! assignment); recorded runs get theirs rebuilt once from their `v_ref_mps` channel. Later
//! stages take the advisory from here and never rebuild it.

use std::path::Path;

use dataset::ReadOptions;
use dataset::study::StudyConfig;
use traces::{Advisory, AdvisoryBasis, Route, Run};

use crate::plan::Source;
use crate::progress::Stage;
use crate::{PipelineError, Plan, Result};

/// The study route, compiled in so the study needs no file: `fixtures/route.toml`.
pub const STUDY_ROUTE_TOML: &str = include_str!("../../../fixtures/route.toml");

/// Where a run's advisory comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdvisoryOrigin {
    /// The profile the driver was shown (the virtual study's assignment).
    Shown,
    /// Rebuilt from the run's recorded `v_ref_mps` over position.
    Rebuilt,
}

/// One run with the advisory it was driven against.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRun {
    /// The run as recorded (10 Hz in the virtual study).
    pub run: Run,
    /// Its advisory.
    pub advisory: Advisory,
    /// Where the advisory comes from.
    pub origin: AdvisoryOrigin,
}

impl StudyRun {
    /// The run's id.
    pub fn id(&self) -> &str {
        self.run.run_id()
    }
}

/// The output of the data stage.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyData {
    /// The road every run was driven on.
    pub route: Route,
    /// The route's posted speed limit as a position advisory: the reference the paper
    /// calibrates the EDM against.
    pub speed_limit: Advisory,
    /// The runs, in input order, ids unique.
    pub runs: Vec<StudyRun>,
    /// Where they came from, for the report.
    pub source: String,
    /// Runs removed as outliers, with the reason.
    pub removed: Vec<String>,
    /// The virtual study's participants and their habits (empty for recorded runs): the
    /// advise stage's held-out drivers.
    pub participants: Vec<dataset::study::Participant>,
    /// The virtual study's ground truth, to replay its runs (`None` for recorded runs): the
    /// adaptation stage's oracle.
    pub truth: Option<dataset::study::GroundTruth>,
}

impl StudyData {
    /// Recorded runs on `route`: each advisory is rebuilt from the run's `v_ref_mps` over
    /// position. Run ids must be unique.
    pub fn from_recorded(route: Route, runs: Vec<Run>, source: impl Into<String>) -> Result<Self> {
        let runs = runs
            .into_iter()
            .map(|run| {
                let advisory = edm::advisory_from_run(&run, AdvisoryBasis::Position)
                    .map_err(|e| PipelineError::from(e).in_run(Stage::Data, run.run_id()))?;
                Ok(StudyRun {
                    run,
                    advisory,
                    origin: AdvisoryOrigin::Rebuilt,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Self::new(route, runs, source.into(), Vec::new(), Vec::new(), None)
    }

    fn new(
        route: Route,
        runs: Vec<StudyRun>,
        source: String,
        removed: Vec<String>,
        participants: Vec<dataset::study::Participant>,
        truth: Option<dataset::study::GroundTruth>,
    ) -> Result<Self> {
        let mut seen = std::collections::BTreeSet::new();
        for r in &runs {
            if !seen.insert(r.id()) {
                return Err(PipelineError::Empty {
                    stage: Stage::Data,
                    what: format!("run id {} appears twice", r.id()),
                });
            }
        }
        if runs.is_empty() {
            return Err(PipelineError::Empty {
                stage: Stage::Data,
                what: "no runs".to_owned(),
            });
        }
        Ok(Self {
            speed_limit: edm::advisory_from_speed_limit(&route)?,
            route,
            runs,
            source,
            removed,
            participants,
            truth,
        })
    }

    /// The run with id `id`.
    pub fn run(&self, id: &str) -> Option<&StudyRun> {
        self.runs.iter().find(|r| r.id() == id)
    }

    /// The bare runs, in order.
    pub fn bare_runs(&self) -> impl Iterator<Item = &Run> {
        self.runs.iter().map(|r| &r.run)
    }
}

/// The study route.
pub fn study_route() -> Result<Route> {
    Ok(dataset::parse_route(
        Path::new("fixtures/route.toml"),
        STUDY_ROUTE_TOML,
    )?)
}

/// The study's advisory profiles, one per named EDM calibration, in calibration order, with
/// the calibration's name.
pub fn study_advisories(route: &Route) -> Result<Vec<(&'static str, Advisory)>> {
    edm::calibrations()
        .iter()
        .map(|c| Ok((c.name, edm::advisory_for_route(route, &c.params, 0.1)?)))
        .collect()
}

/// The virtual study on `route`, each kept run with the advisory its assignment gave it.
pub fn virtual_study(route: Route, config: &StudyConfig, seed: u64) -> Result<StudyData> {
    let advisories = study_advisories(&route)?;
    let profiles: Vec<Advisory> = advisories.iter().map(|(_, a)| a.clone()).collect();
    let study = dataset::study::generate(&route, &profiles, config, seed)?;
    let removed = study
        .removed
        .iter()
        .map(|r| format!("{}: {}", r.run_id, r.reason))
        .collect();
    let source = format!(
        "virtual study ({} participants, seed {seed})",
        study.participants.len()
    );
    let runs = study
        .runs
        .iter()
        .map(|run| {
            let a = study
                .assignment(run.run_id())
                .ok_or_else(|| PipelineError::Missing {
                    stage: Stage::Data,
                    run_id: run.run_id().to_owned(),
                    what: "assignment",
                })?;
            Ok(StudyRun {
                run: run.clone(),
                advisory: profiles[a.advisory].clone(),
                origin: AdvisoryOrigin::Shown,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let truth = Some(study.ground_truth(config));
    StudyData::new(
        route,
        runs,
        source,
        removed,
        study.participants.clone(),
        truth,
    )
}

/// Runs the data stage of `plan`.
pub fn load(plan: &Plan) -> Result<StudyData> {
    match plan.source() {
        Source::VirtualStudy(cfg) => virtual_study(study_route()?, cfg, plan.seed()),
        Source::Files { runs, route } => {
            let route = dataset::read_route(route)?;
            let recorded = dataset::read_runs(
                runs,
                &ReadOptions {
                    route: Some(&route),
                    ..ReadOptions::default()
                },
            )?;
            StudyData::from_recorded(route, recorded, runs.display().to_string())
        }
    }
}
