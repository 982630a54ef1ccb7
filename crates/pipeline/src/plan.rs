//! What one reproduction does: [`PlanRaw`] (the form a user writes or a command line fills),
//! [`PlanRaw::check`] into [`Plan`], the only form the stages accept. Every sub-configuration
//! (study, learning data, GA, LSTM) is checked here, before any stage runs.

pub use hybrid::HybridConfigRaw;
pub use hybrid::{JointFitRaw, Objective as JointObjective};
pub use hybrid::{Scheme as ResidualScheme, TrainConfigRaw as ResidualTrainingRaw};
use std::path::PathBuf;

use calibrate::GaConfig;
use dataset::learning::{LearningConfig, LearningConfigRaw, SplitSpec};
use dataset::study::{StudyConfig, StudyConfigRaw};
use edm::EdmParams;
use lstmed::{LstmedConfig, LstmedConfigRaw};
use serde::{Deserialize, Serialize};
use traces::learn::AccelInput;

use crate::{PipelineError, Result};

/// Where the runs come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DataSource {
    /// The built-in virtual driving-simulator study on the study route, seeded by the plan.
    VirtualStudy {
        /// Participants (each drives twice).
        participants: usize,
    },
    /// Recorded runs in a trace file (Parquet or CSV) on the road of a route file.
    Files {
        /// The trace file.
        runs: PathBuf,
        /// The route file.
        route: PathBuf,
    },
}

/// Share of each training run, at its end, whose windows stop the LSTM's training early
/// under `SplitSpec::RunTail` (`--split paper-tail`).
pub const VAL_FRACTION: f64 = 0.1;

/// Most GA evaluations per run a plan may ask for, population × (generations + 1): each is a
/// whole-run simulation, and 10⁷ of them are hours of CPU per run (`cargo xtask calibrate`'s
/// limit too).
pub const MAX_GA_EVALUATIONS: usize = 10_000_000;

/// The lane arithmetic of the calibration's GA costs, as a plan gives it (`edm::Precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GaPrecision {
    /// Every lane in `f64`: each cost the scalar engine's bit for bit.
    #[default]
    F64,
    /// The laws in `f32`, the state in `f64`; the fits re-scored in `f64`.
    F32,
}

impl GaPrecision {
    /// True for [`GaPrecision::F64`] (serde's `skip_serializing_if`).
    pub fn is_f64(&self) -> bool {
        *self == Self::F64
    }
}

impl From<GaPrecision> for edm::Precision {
    fn from(p: GaPrecision) -> Self {
        match p {
            GaPrecision::F64 => Self::F64,
            GaPrecision::F32 => Self::F32,
        }
    }
}

/// A reproduction's settings, unchecked. [`PlanRaw::full`] is the paper-sized study,
/// [`PlanRaw::quick`] the reduced one CI runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanRaw {
    /// Name shown in the report (`full`, `quick`, or your own).
    pub name: String,
    /// The data.
    pub source: DataSource,
    /// Seed of everything random (study, split, GA, training).
    pub seed: u64,
    /// Which runs test the models and where the LSTM's early-stopping windows come from.
    pub split: SplitSpec,
    /// GA population.
    pub population: usize,
    /// GA generations at most.
    pub generations: usize,
    /// The lane arithmetic of the GA's costs (`edm::Precision`): `f64` (the reference plans',
    /// with which their expected values were measured) or `f32` (`edm::CALIBRATION_PRECISION`,
    /// the toolkit's default elsewhere; each run's best genome re-scored in `f64`). Left out of
    /// `results.json` when `f64`.
    #[serde(default, skip_serializing_if = "GaPrecision::is_f64")]
    pub ga_precision: GaPrecision,
    /// Training epochs at most.
    pub epochs: usize,
    /// Gaussian noise on the LSTM's scaled training inputs (0: the paper's setting).
    pub input_noise: f64,
    /// Also feed the LSTM's decoder the advisory and light phase of each horizon step
    /// (`lstmed::LstmedConfigRaw::decoder_known`: what a connected vehicle knows ahead).
    /// `false` (the paper's setting) is left out of `results.json`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub decoder_known: bool,
    /// The LSTM's acceleration input: the recorded channel (the paper's) or the backward
    /// difference of its speeds (what a closed-loop rollout can compute).
    pub accel: AccelInput,
    /// The LSTM's SPaT input (`traces::learn::WindowSpec::spat_cap_s`): the time until the
    /// light ahead changes phase, from the route's programs, capped at this many seconds.
    /// `None` (the paper's setting): no such input; left out of `results.json` then.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spat_cap_s: Option<f64>,
    /// The energy stage's vehicle: a road-load preset of the `energy` crate
    /// (`energy::presets::all`; default [`crate::energy::DEFAULT_VEHICLE`]).
    #[serde(default = "default_vehicle")]
    pub vehicle: String,
    /// Training on the model's own drives after the recorded windows (`None`: the paper's
    /// training only; left out of `results.json` then, so that older files still compare).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closed_loop_training: Option<DadPlan>,
    /// Probabilistic forecasts and adaptation to one driver on held-out participants (`None`:
    /// the stages are skipped; `full` and `quick` run them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyPlan>,
    /// The hybrid model (the EDM with the LSTM's bounded residual, `docs/hybrid.md`) as extra
    /// variants of protocols 2 and 3 (`None`: not evaluated; left out of `results.json` then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hybrid: Option<hybrid::HybridConfigRaw>,
    /// The advise stage's designers: `None` the training participants' EDMs; `Some(R)` the
    /// same EDMs as backbones of the hybrid with the LSTM's residual bounded by `R` m/s²
    /// (0–3; `docs/advisory.md`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hybrid_designers: Option<f64>,
    /// The hybrid's bound chosen before the test runs are seen, on the validation runs or
    /// training runs (`crate::eval::select`; `None`: the bound of `hybrid`). Needs `hybrid`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hybrid_select: Option<crate::eval::select::SelectRaw>,
}

/// The uncertainty and adaptation stages: a participant split of their own, and the epochs of
/// the population model trained on its training participants (`docs/reproduce.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyPlan {
    /// Test participants, all of whose runs are held out (1–1000).
    pub test_participants: usize,
    /// Calibration participants, whose runs calibrate the intervals (1–1000).
    pub val_participants: usize,
    /// Epochs of the population model (1–100 000).
    pub epochs: usize,
}

/// Rounds of "data as demonstrator" after the first training: each round lets the model drive
/// from recorded states along every training run and fine-tunes it on the recorded windows
/// plus the windows of its own drives (`lstmed::dad_windows`, docs/lstmed.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DadPlan {
    /// Rounds (1–10).
    pub rounds: usize,
    /// A drive starts every this many model steps (1–3600).
    pub every_steps: usize,
    /// Steps of each drive (1–3600).
    pub steps: usize,
    /// Fine-tuning epochs per round (1–100 000).
    pub epochs: usize,
}

fn default_vehicle() -> String {
    crate::energy::DEFAULT_VEHICLE.to_owned()
}

impl PlanRaw {
    /// The paper-sized study: 36 virtual participants, 5 test runs and every other run
    /// fitting the models (the paper's 66/5 when 71 runs are kept) for the default number of
    /// epochs without early stopping, the GA's reference budget (`edm::reference_ga`, `f64`
    /// lanes: the budget its expected values were measured with).
    ///
    /// Why no early stopping: validation windows from the last tenth of each training run
    /// (`SplitSpec::RunTail`) all come from the route's last stretch, an easier signal than
    /// the runs (validation loss 15 times below the training loss) that stopped training at
    /// epoch 26 of 37 and raised the test RMSE; `docs/reproduce.md` has the measurements.
    pub fn full() -> Self {
        let ga = edm::reference_ga();
        Self {
            name: "full".to_owned(),
            source: DataSource::VirtualStudy { participants: 36 },
            seed: 1,
            split: SplitSpec::Run {
                n_test: 5,
                n_val: 0,
            },
            population: ga.population,
            generations: ga.generations,
            ga_precision: GaPrecision::F64,
            epochs: LstmedConfigRaw::default().epochs,
            input_noise: 0.0,
            decoder_known: false,
            accel: AccelInput::Recorded,
            spat_cap_s: None,
            vehicle: default_vehicle(),
            closed_loop_training: None,
            hybrid: None,
            hybrid_designers: None,
            hybrid_select: None,
            uncertainty: Some(UncertaintyPlan {
                test_participants: 8,
                val_participants: 6,
                epochs: 15,
            }),
        }
    }

    /// The reduced study CI runs: 12 participants, 3 test runs, every other run fitting,
    /// population 24 for at most 20 generations, 20 epochs.
    pub fn quick() -> Self {
        Self {
            name: "quick".to_owned(),
            source: DataSource::VirtualStudy { participants: 12 },
            seed: 1,
            split: SplitSpec::Run {
                n_test: 3,
                n_val: 0,
            },
            population: 24,
            generations: 20,
            ga_precision: GaPrecision::F64,
            epochs: 20,
            input_noise: 0.0,
            decoder_known: false,
            accel: AccelInput::Recorded,
            spat_cap_s: None,
            vehicle: default_vehicle(),
            closed_loop_training: None,
            hybrid: None,
            hybrid_designers: None,
            hybrid_select: None,
            uncertainty: Some(UncertaintyPlan {
                test_participants: 3,
                val_participants: 2,
                epochs: 5,
            }),
        }
    }

    /// Checks every field and every sub-configuration.
    pub fn check(&self) -> Result<Plan> {
        let bad = |field: &'static str, value: String, reason: &str| PipelineError::Plan {
            field,
            value,
            reason: reason.to_owned(),
        };
        if self.name.trim().is_empty() {
            return Err(bad("name", format!("{:?}", self.name), "must not be empty"));
        }
        let named = edm::calibrations().len();
        if self.population < named {
            return Err(bad(
                "population",
                self.population.to_string(),
                &format!("must be ≥ {named} (the named calibrations seed generation 0)"),
            ));
        }
        let evaluations = self
            .population
            .saturating_mul(self.generations.saturating_add(1));
        if evaluations > MAX_GA_EVALUATIONS {
            return Err(bad(
                "generations",
                self.generations.to_string(),
                &format!(
                    "population {} × (generations + 1) is {evaluations} evaluations per run; at \
                     most {MAX_GA_EVALUATIONS}",
                    self.population
                ),
            ));
        }
        let (n_test, n_val) = match self.split {
            SplitSpec::Run { n_test, n_val } => (n_test, n_val),
            SplitSpec::RunTail { n_test, .. } => (n_test, 0),
            // Participants drive twice each.
            SplitSpec::Participant { n_test, n_val } => (2 * n_test, 2 * n_val),
        };
        if n_test == 0 {
            return Err(bad("split.n_test", "0".into(), "at least one test run"));
        }
        let source = match &self.source {
            DataSource::VirtualStudy { participants } => {
                let cfg = StudyConfigRaw {
                    participants: *participants,
                    ..StudyConfigRaw::default()
                }
                .check()?;
                // Raw runs before outlier removal; the data stage re-checks the kept ones.
                let raw = participants * cfg.runs_per_participant();
                if raw < n_test + n_val + 1 {
                    return Err(bad(
                        "source.virtual_study.participants",
                        participants.to_string(),
                        &format!(
                            "{raw} runs cannot hold {n_test} test, {n_val} validation and a \
                             training run"
                        ),
                    ));
                }
                Source::VirtualStudy(Box::new(cfg))
            }
            DataSource::Files { runs, route } => Source::Files {
                runs: runs.clone(),
                route: route.clone(),
            },
        };
        let ga = calibrate::GaConfigRaw {
            population: self.population,
            generations: self.generations,
            ..edm::reference_ga()
        }
        .check()?;
        let lstm = LstmedConfigRaw {
            epochs: self.epochs,
            seed: self.seed,
            input_noise: self.input_noise,
            decoder_known: self.decoder_known,
            ..LstmedConfigRaw::default()
        }
        .check()?;
        let (history, horizon, step) = {
            let r = lstm.raw();
            (r.history, r.horizon, r.sample_step_s)
        };
        let learning = LearningConfigRaw {
            dt_s: step,
            history_s: history as f64 * step,
            horizon_s: horizon as f64 * step,
            split: self.split,
            accel: self.accel,
            spat_cap_s: self.spat_cap_s,
            ..LearningConfigRaw::default()
        }
        .check()?;
        let dad = match self.closed_loop_training {
            None => None,
            Some(d) => {
                if !(1..=10).contains(&d.rounds) {
                    return Err(bad(
                        "closed_loop_training.rounds",
                        d.rounds.to_string(),
                        "must be 1–10",
                    ));
                }
                let fine = LstmedConfigRaw {
                    epochs: d.epochs,
                    ..lstm.raw().clone()
                }
                .check()?;
                let cut = lstmed::DadConfigRaw {
                    every_steps: d.every_steps,
                    steps: d.steps,
                }
                .check()?;
                Some((d.rounds, cut, fine))
            }
        };
        if let Some(u) = self.uncertainty {
            for (field, v, max) in [
                ("uncertainty.test_participants", u.test_participants, 1000),
                ("uncertainty.val_participants", u.val_participants, 1000),
                ("uncertainty.epochs", u.epochs, 100_000),
            ] {
                if !(1..=max).contains(&v) {
                    return Err(bad(field, v.to_string(), &format!("must be 1–{max}")));
                }
            }
            if let DataSource::VirtualStudy { participants } = self.source
                && participants < u.test_participants + u.val_participants + 1
            {
                return Err(bad(
                    "uncertainty.test_participants",
                    u.test_participants.to_string(),
                    &format!(
                        "{participants} participants cannot hold {} test, {} calibration and a \
                         training participant",
                        u.test_participants, u.val_participants
                    ),
                ));
            }
        }
        let vehicle = energy::RoadLoadModel::preset(&self.vehicle)
            .map_err(|e| bad("vehicle", format!("{:?}", self.vehicle), &e.to_string()))?;
        Ok(Plan {
            raw: self.clone(),
            vehicle,
            dad,
            source,
            learning,
            ga,
            lstm,
            base: edm::calibration("moderate")?.params,
            hybrid: match self.hybrid {
                None => None,
                // Named by the hybrid's own field (`joint.population`, `residual.hidden`, …),
                // the bound as `hybrid.bound_mps2`.
                Some(h) => Some(h.check().map_err(|e| match e {
                    hybrid::HybridError::Config { field, value, .. } => bad(
                        match field {
                            "bound_mps2" => "hybrid.bound_mps2",
                            "horizon_bound_mps2" => "hybrid.horizon_bound_mps2",
                            _ => field,
                        },
                        value.to_string(),
                        &e.to_string(),
                    ),
                    e => bad("hybrid", format!("{h:?}"), &e.to_string()),
                })?),
            },
            hybrid_designers: match self.hybrid_designers {
                None => None,
                Some(r) => Some(
                    hybrid::HybridConfigRaw {
                        bound_mps2: r,
                        horizon_bound_mps2: None,
                        residual: None,
                        joint: None,
                    }
                    .check()
                    .map_err(|e| bad("hybrid_designers", r.to_string(), &e.to_string()))?,
                ),
            },
            hybrid_select: match &self.hybrid_select {
                None => None,
                Some(_) if self.hybrid.is_none() => {
                    return Err(bad(
                        "hybrid_select",
                        format!("{:?}", self.hybrid_select.as_ref().map(|s| &s.bounds)),
                        "needs `hybrid` (the variants whose bound it chooses)",
                    ));
                }
                Some(sel) => Some(sel.check()?),
            },
        })
    }
}

/// The data source, checked.
#[derive(Debug, Clone)]
pub enum Source {
    /// The virtual study with its checked configuration.
    VirtualStudy(Box<StudyConfig>),
    /// Recorded runs (read and checked by the data stage).
    Files {
        /// The trace file.
        runs: PathBuf,
        /// The route file.
        route: PathBuf,
    },
}

/// A checked plan: the only form the stages accept.
#[derive(Debug, Clone)]
pub struct Plan {
    raw: PlanRaw,
    source: Source,
    learning: LearningConfig,
    ga: GaConfig,
    lstm: LstmedConfig,
    base: EdmParams,
    vehicle: energy::RoadLoadModel,
    dad: Option<(usize, lstmed::DadConfig, LstmedConfig)>,
    hybrid: Option<hybrid::HybridConfig>,
    hybrid_designers: Option<hybrid::HybridConfig>,
    hybrid_select: Option<crate::eval::select::Select>,
}

impl Plan {
    /// The settings as given.
    pub fn raw(&self) -> &PlanRaw {
        &self.raw
    }

    /// The seed of everything random.
    pub fn seed(&self) -> u64 {
        self.raw.seed
    }

    /// The data source.
    pub fn source(&self) -> &Source {
        &self.source
    }

    /// Resampling, windows and split.
    pub fn learning(&self) -> &LearningConfig {
        &self.learning
    }

    /// The GA budget of every run's calibration.
    pub fn ga(&self) -> &GaConfig {
        &self.ga
    }

    /// The lane arithmetic of the GA's costs.
    pub fn ga_precision(&self) -> edm::Precision {
        self.raw.ga_precision.into()
    }

    /// The LSTM's configuration.
    pub fn lstm(&self) -> &LstmedConfig {
        &self.lstm
    }

    /// Closed-loop training: rounds, how the drives are cut, and the fine-tuning configuration.
    pub fn dad(&self) -> Option<&(usize, lstmed::DadConfig, LstmedConfig)> {
        self.dad.as_ref()
    }

    /// The uncertainty and adaptation stages' settings (`None`: skipped).
    pub fn uncertainty(&self) -> Option<&UncertaintyPlan> {
        self.raw.uncertainty.as_ref()
    }

    /// The hybrid variants' settings (`None`: not evaluated).
    pub fn hybrid(&self) -> Option<&hybrid::HybridConfig> {
        self.hybrid.as_ref()
    }

    /// How the hybrid's bound is chosen before the test (`None`: the bound of [`Plan::hybrid`]).
    pub fn hybrid_select(&self) -> Option<&crate::eval::select::Select> {
        self.hybrid_select.as_ref()
    }

    /// The advise stage's designers (`docs/advisory.md`): the EDMs, or the hybrids on them.
    pub fn designers(&self) -> crate::advise::Designers {
        match self.hybrid_designers {
            Some(cfg) => crate::advise::Designers::Hybrid {
                bound_mps2: cfg.bound_mps2(),
            },
            None => crate::advise::Designers::default(),
        }
    }

    /// The energy stage's vehicle.
    pub fn vehicle(&self) -> &energy::RoadLoadModel {
        &self.vehicle
    }

    /// The EDM parameters that are not calibrated (the `moderate` calibration's).
    pub fn base_params(&self) -> &EdmParams {
        &self.base
    }

    /// True for the default settings of `full` or `quick` on the virtual study, the only
    /// ones the committed expected results describe.
    pub fn is_reference(&self) -> bool {
        self.raw == PlanRaw::full() || self.raw == PlanRaw::quick()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_plans_check() {
        for raw in [PlanRaw::full(), PlanRaw::quick()] {
            let plan = raw.check().expect("valid");
            assert!(plan.is_reference());
            assert_eq!(plan.ga().population(), raw.population);
            assert_eq!(plan.lstm().raw().epochs, raw.epochs);
            assert_eq!(plan.learning().windows().history, 30);
            assert_eq!(plan.learning().windows().horizon, 5);
        }
    }

    #[test]
    fn the_reference_plans_keep_the_reference_ga_budget() {
        let full = PlanRaw::full();
        let reference = edm::reference_ga();
        assert_eq!((full.population, full.generations), (40, 80));
        assert_eq!(
            (full.population, full.generations),
            (reference.population, reference.generations)
        );
        for raw in [PlanRaw::full(), PlanRaw::quick()] {
            assert_eq!(raw.check().unwrap().ga_precision(), edm::Precision::F64);
            // Absent from the JSON when f64, so older results files still compare.
            let json = serde_json::to_value(&raw).unwrap();
            assert!(json.get("ga_precision").is_none(), "{json}");
        }
        let fast = PlanRaw {
            ga_precision: GaPrecision::F32,
            ..PlanRaw::quick()
        };
        let json = serde_json::to_value(&fast).unwrap();
        assert_eq!(json["ga_precision"], "f32");
        let back: PlanRaw = serde_json::from_value(json).unwrap();
        assert_eq!(back, fast);
        let plan = back.check().unwrap();
        assert_eq!(plan.ga_precision(), edm::Precision::F32);
        assert!(!plan.is_reference());
    }

    #[test]
    fn the_known_horizon_inputs_reach_the_lstm_and_stay_out_of_the_reference_json() {
        for raw in [PlanRaw::full(), PlanRaw::quick()] {
            assert!(!raw.check().unwrap().lstm().decoder_known());
            let json = serde_json::to_value(&raw).unwrap();
            assert!(json.get("decoder_known").is_none(), "{json}");
        }
        let known = PlanRaw {
            decoder_known: true,
            ..PlanRaw::quick()
        };
        let json = serde_json::to_value(&known).unwrap();
        assert_eq!(json["decoder_known"], true);
        let back: PlanRaw = serde_json::from_value(json).unwrap();
        assert_eq!(back, known);
        let plan = back.check().unwrap();
        assert!(plan.lstm().decoder_known());
        assert!(!plan.is_reference());
    }

    #[test]
    fn a_changed_seed_is_not_the_reference() {
        let raw = PlanRaw {
            seed: 2,
            ..PlanRaw::quick()
        };
        assert!(!raw.check().expect("valid").is_reference());
    }

    #[test]
    fn bad_fields_are_named() {
        let dad = DadPlan {
            rounds: 1,
            every_steps: 10,
            steps: 10,
            epochs: 5,
        };
        let cases: [(PlanRaw, &str); 8] = [
            (
                // Below the named calibrations that seed generation 0.
                PlanRaw {
                    population: 9,
                    ..PlanRaw::quick()
                },
                "population",
            ),
            (
                // 10⁵ × 1001 evaluations per run.
                PlanRaw {
                    population: 100_000,
                    generations: 1000,
                    ..PlanRaw::quick()
                },
                "generations",
            ),
            (
                PlanRaw {
                    closed_loop_training: Some(DadPlan { rounds: 0, ..dad }),
                    ..PlanRaw::quick()
                },
                "closed_loop_training.rounds",
            ),
            (
                PlanRaw {
                    vehicle: "2031-flying-car".into(),
                    ..PlanRaw::quick()
                },
                "vehicle",
            ),
            (
                PlanRaw {
                    split: SplitSpec::Run {
                        n_test: 0,
                        n_val: 1,
                    },
                    ..PlanRaw::quick()
                },
                "split.n_test",
            ),
            (
                PlanRaw {
                    name: " ".into(),
                    ..PlanRaw::quick()
                },
                "name",
            ),
            (
                PlanRaw {
                    source: DataSource::VirtualStudy { participants: 1 },
                    ..PlanRaw::quick()
                },
                "source.virtual_study.participants",
            ),
            (
                PlanRaw {
                    split: SplitSpec::Participant {
                        n_test: 10,
                        n_val: 2,
                    },
                    ..PlanRaw::quick()
                },
                "source.virtual_study.participants",
            ),
        ];
        for (raw, field) in cases {
            match raw.check() {
                Err(PipelineError::Plan { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    #[test]
    fn sub_configurations_are_checked_up_front() {
        let raw = PlanRaw {
            split: SplitSpec::RunTail {
                n_test: 3,
                val_fraction: 0.7,
            },
            ..PlanRaw::quick()
        };
        assert!(matches!(raw.check(), Err(PipelineError::Dataset(_))));
        // The closed-loop rounds' drive settings and epochs, by the lstmed checks.
        let dad = |every_steps, epochs| PlanRaw {
            closed_loop_training: Some(DadPlan {
                rounds: 1,
                every_steps,
                steps: 10,
                epochs,
            }),
            ..PlanRaw::quick()
        };
        assert!(dad(10, 5).check().unwrap().dad().is_some());
        assert!(matches!(
            dad(0, 5).check(),
            Err(PipelineError::Lstmed(lstmed::LstmedError::Config {
                field: "dad.every_steps",
                ..
            }))
        ));
        assert!(matches!(dad(10, 0).check(), Err(PipelineError::Lstmed(_))));
        let raw = PlanRaw {
            epochs: 0,
            ..PlanRaw::quick()
        };
        assert!(matches!(raw.check(), Err(PipelineError::Lstmed(_))));
        let raw = PlanRaw {
            input_noise: -1.0,
            ..PlanRaw::quick()
        };
        assert!(matches!(raw.check(), Err(PipelineError::Lstmed(_))));
    }
}
