//! Stages and progress: the pipeline reports what it is doing through [`Progress`]; the caller
//! decides how to show it (bars on a terminal, plain lines in a log, nothing in a test).

use serde::{Deserialize, Serialize};

/// A stage of the pipeline, in the order they run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Loading or generating the runs.
    Data,
    /// Resampling, split, scaler, windows.
    Learning,
    /// The EDM fitted to every run.
    Calibration,
    /// The LSTM trained.
    Training,
    /// The protocols on the test runs.
    Evaluation,
    /// Probabilistic forecasts and their intervals on held-out participants.
    Uncertainty,
    /// The population model adapted to each held-out participant.
    Adaptation,
    /// The energy of every run, its advisory and the models' drives.
    Energy,
    /// The human-aware advisory designed and evaluated on held-out drivers.
    Advise,
    /// The report's figures.
    Figures,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 10] = [
        Stage::Data,
        Stage::Learning,
        Stage::Calibration,
        Stage::Training,
        Stage::Evaluation,
        Stage::Uncertainty,
        Stage::Adaptation,
        Stage::Energy,
        Stage::Advise,
        Stage::Figures,
    ];

    /// Lower-case name, as in `results.json`.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Data => "data",
            Stage::Learning => "learning",
            Stage::Calibration => "calibration",
            Stage::Training => "training",
            Stage::Evaluation => "evaluation",
            Stage::Uncertainty => "uncertainty",
            Stage::Adaptation => "adaptation",
            Stage::Energy => "energy",
            Stage::Advise => "advise",
            Stage::Figures => "figures",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Receives the pipeline's progress. Every method has an empty default. Calls for one stage
/// come in the order `start`, any number of `advance`, `finish`; calibration calls `advance`
/// from the GA's worker threads one at a time (hence `Send`).
pub trait Progress: Send {
    /// A stage begins with `total` units of work (runs, epochs, …; 0 when unknown).
    fn start(&mut self, stage: Stage, total: u64) {
        let _ = (stage, total);
    }

    /// `units` more units of the current stage are done; `message` says how it goes.
    fn advance(&mut self, stage: Stage, units: u64, message: &str) {
        let _ = (stage, units, message);
    }

    /// The stage ended after `seconds`, with a one-line summary.
    fn finish(&mut self, stage: Stage, seconds: f64, summary: &str) {
        let _ = (stage, seconds, summary);
    }
}

impl<P: Progress + ?Sized> Progress for &mut P {
    fn start(&mut self, stage: Stage, total: u64) {
        (**self).start(stage, total);
    }

    fn advance(&mut self, stage: Stage, units: u64, message: &str) {
        (**self).advance(stage, units, message);
    }

    fn finish(&mut self, stage: Stage, seconds: f64, summary: &str) {
        (**self).finish(stage, seconds, summary);
    }
}

/// Shows nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}

/// Records every call, for tests and for callers that want the log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recorder {
    /// `(stage, event)` in call order: `start N`, `advance N`, `finish`.
    pub events: Vec<(Stage, String)>,
}

impl Progress for Recorder {
    fn start(&mut self, stage: Stage, total: u64) {
        self.events.push((stage, format!("start {total}")));
    }

    fn advance(&mut self, stage: Stage, units: u64, _message: &str) {
        self.events.push((stage, format!("advance {units}")));
    }

    fn finish(&mut self, stage: Stage, _seconds: f64, _summary: &str) {
        self.events.push((stage, "finish".to_owned()));
    }
}
