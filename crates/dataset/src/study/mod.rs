//! The built-in virtual driving-simulator study (see `docs/virtual-study.md`).
//!
//! A cohort of virtual participants, each with habits drawn from population distributions
//! ([`config`]), drives the route with advisories assigned at random ([`driver`]); a few raw
//! runs are spoiled on purpose and the outlier rule ([`outliers`]) removes them again; the
//! realism of the result can be measured with [`stats::realism`].
//!
//! The default study mirrors the paper's: 36 participants × 2 runs at 10 Hz = 72 raw runs, one
//! planted bad run, 71 kept.

mod attention;
pub mod config;
pub mod driver;
pub mod oracle;
pub mod outliers;
pub mod reference;
pub mod stats;

use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;
use traces::{Advisory, Route, Run};

pub use config::{Dist, Population, PopulationRaw, StudyConfig, StudyConfigRaw, TraitSpec};
pub use driver::{CheckedTraits, DriveSetup, DriverTraits, drive};
pub use oracle::{GroundTruth, Knowledge, OracleConfig, OracleConfigRaw, OracleForecasts};
pub use outliers::{Fault, OutlierRules, OutlierRulesRaw, Planted, RemovalReason, Removed};
pub use reference::{ReferenceShape, reference_advisories, reference_advisory};

use crate::DatasetError;

/// RNG streams derived from the seed: one for the cohort, one for the planted faults, and one
/// per run from `RUN_STREAM0` on, so that a run's noise does not depend on the others.
const COHORT_STREAM: u64 = 0;
const FAULT_STREAM: u64 = 1;
const RUN_STREAM0: u64 = 2;

/// One virtual participant's habits.
#[derive(Debug, Clone, PartialEq)]
pub struct Participant {
    /// Driver id (`p01`, `p02`, …).
    pub driver_id: String,
    /// Participant-level traits.
    pub traits: DriverTraits,
}

/// One raw run of the study: who drove it with which advisory.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Run id (`p07-r2`: participant 7's second drive).
    pub run_id: String,
    /// Driver id.
    pub driver_id: String,
    /// Index of the participant in [`Study::participants`].
    pub participant: usize,
    /// Index of the advisory in the slice given to [`generate`].
    pub advisory: usize,
    /// The run-level traits actually driven with.
    pub traits: DriverTraits,
}

/// A generated study.
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    /// The kept runs, in participant then drive order.
    pub runs: Vec<Run>,
    /// The runs the outlier rule removed, and why.
    pub removed: Vec<Removed>,
    /// Every raw run's assignment (kept and removed), in the same order.
    pub assignments: Vec<Assignment>,
    /// The participants.
    pub participants: Vec<Participant>,
    /// The faults planted in raw runs.
    pub planted: Vec<Planted>,
    /// The seed it was generated with.
    pub seed: u64,
}

impl Study {
    /// The assignment of a run.
    pub fn assignment(&self, run_id: &str) -> Option<&Assignment> {
        self.assignments.iter().find(|a| a.run_id == run_id)
    }
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Generates the study: draws the cohort, assigns each participant distinct advisories at
/// random, drives every run, plants `config.bad_runs()` faults and removes the outliers.
///
/// Same seed, same study, bit for bit.
pub fn generate(
    route: &Route,
    advisories: &[Advisory],
    config: &StudyConfig,
    seed: u64,
) -> Result<Study, DatasetError> {
    let per = config.runs_per_participant();
    if advisories.len() < per {
        return Err(DatasetError::TooFewAdvisories {
            needed: per,
            got: advisories.len(),
        });
    }
    let pop = config.population();
    let mut rng = stream(seed, COHORT_STREAM);
    let mut participants = Vec::with_capacity(config.participants());
    let mut assignments = Vec::with_capacity(config.participants() * per);
    for p in 0..config.participants() {
        let driver_id = format!("p{:02}", p + 1);
        let traits = pop.draw_participant(&mut rng);
        let drawn = index::sample(&mut rng, advisories.len(), per);
        for (r, advisory) in drawn.into_iter().enumerate() {
            assignments.push(Assignment {
                run_id: format!("{driver_id}-r{}", r + 1),
                driver_id: driver_id.clone(),
                participant: p,
                advisory,
                traits: pop.draw_run(&traits, &mut rng),
            });
        }
        participants.push(Participant { driver_id, traits });
    }

    let mut fault_rng = stream(seed, FAULT_STREAM);
    let mut bad: Vec<usize> =
        index::sample(&mut fault_rng, assignments.len(), config.bad_runs()).into_vec();
    bad.sort_unstable();

    let mut raw = Vec::with_capacity(assignments.len());
    let mut planted = Vec::with_capacity(bad.len());
    for (i, a) in assignments.iter().enumerate() {
        let setup = DriveSetup {
            route,
            advisory: &advisories[a.advisory],
            dt_s: config.dt_s(),
            max_duration_s: config.max_duration_s(),
        };
        let mut run_rng = stream(seed, RUN_STREAM0 + i as u64);
        let mut run = drive(&setup, &a.traits, &a.run_id, &a.driver_id, &mut run_rng)?;
        if bad.binary_search(&i).is_ok() {
            let (spoiled, fault) = outliers::plant(run, &mut fault_rng)?;
            planted.push(Planted {
                run_id: a.run_id.clone(),
                fault,
            });
            run = spoiled;
        }
        raw.push(run);
    }
    let (runs, removed) = config.outliers().remove(raw, route.length_m());
    Ok(Study {
        runs,
        removed,
        assignments,
        participants,
        planted,
        seed,
    })
}
