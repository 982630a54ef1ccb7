//! Stage 7, advise: the human-aware advisory designed with the training participants' models
//! in the loop and evaluated on drivers the design never saw.
//!
//! **Driver models** ([`advisory::DriverModel`]): [`EdmDriver`] (a calibrated EDM in closed
//! loop from rest), [`LstmDriver`] (the learned model's closed-loop rollout from a standstill)
//! and [`StudyDriver`] (the virtual study's stochastic driver: a participant's habits, the
//! run-level traits and the attention noise drawn from a seed).
//!
//! **Who designs, who drives.** The held-out participants are the drivers of the test runs.
//! The designers are the EDMs fitted (against their advisory) to the first kept run of each
//! other participant. The evaluators are the held-out participants of the virtual study, each
//! driving every advisory with their own stochastic driver and [`SEEDS`] seeds; with recorded
//! data (no virtual participants) they are the EDMs fitted to the test runs.
//!
//! **Advisories**, for each of two vehicles (the plan's and the other of the Bolt EV and the
//! conventional Fusion): the speed limit ([`advisory::limit`]), every paper advisory (the EDM
//! calibrations' profiles, `edm:NAME`), the eco profile for perfect following at the perfect-
//! following time of the [`PAPER_ADVISORY`], and two human-aware designs: `human-aware` at the
//! designers' mean time under the eco profile (the eco profile's rival at equal human time)
//! and `human-aware:paper` at their mean time under the paper advisory.
//!
//! **An oracle bound** ([`Designers::Oracle`], never the default): the human-aware advisories
//! designed with the held-out participants' own stochastic drivers, on seeds disjoint from the
//! evaluation's ([`oracle_designers_of`], [`evaluators_of`]), so that design and evaluation
//! share the drivers' habits but not their noise draws. It bounds what any driver model could
//! give this design space; [`loss_split`] says what the held-out loss consists of.
//!
//! This file holds the stage's constants and options; the driver models are in `drivers`, the
//! loss split in `loss`, the result types in `results`, the rows built from the drives in
//! `tables`, and the stage itself in `stage`.

use advisory::human::DriveScore;
use energy::per_100km;

mod drivers;
mod loss;
mod results;
mod stage;
mod tables;

pub use drivers::{
    EdmDriver, LstmDriver, Noise, StudyDriver, drive_seed, evaluators_of, oracle_designers_of,
    residual_noise,
};
pub use loss::{LossSplit, SplitCell, loss_split};
pub use results::{
    AdviceRow, Advise, AdviseResults, DesignSummary, HeldOutPoint, LightRow, LstmCheck,
    PredictionCheck, VehicleAdvice,
};
pub use stage::{run, run_opts, run_with};

/// The paper advisory the budgets are taken from (the middle calibration).
pub const PAPER_ADVISORY: &str = "moderate";
/// The conventional vehicle of the stage.
pub const CONVENTIONAL_VEHICLE: &str = "2012-ford-fusion";
/// The electric vehicle of the stage.
pub const ELECTRIC_VEHICLE: &str = "2020-chevrolet-bolt-ev-thrml";
/// Seeds per held-out participant and advisory.
pub const SEEDS: u64 = 3;
/// Noise draws per designer by default: 0, the deterministic EDMs. With `n > 0`
/// ([`run_with`]) each training participant's EDM drives with its residual noise
/// ([`residual_noise`]) added to the advisory, `n` draws each (docs/advisory.md: measured,
/// it does not predict the held-out drivers' loss better, so it is off).
pub const DESIGN_NOISE_SEEDS: u64 = 0;
/// Seeds per held-out participant of the oracle designers by default: as many as the
/// evaluation has, so the oracle's design averages over as many draws as it is judged on.
pub const ORACLE_SEEDS: u64 = SEEDS;
/// The oracle designers' seeds are the evaluation's seed stream at drive indices
/// `ORACLE_SEED_OFFSET + s`; the evaluation uses `s < SEEDS ≤ ORACLE_SEED_OFFSET`, and
/// [`drive_seed`] is one-to-one in `(p, s)` for `s < 256`, so the two never share a seed.
pub const ORACLE_SEED_OFFSET: u64 = 128;
/// Most oracle seeds per participant (keeps `ORACLE_SEED_OFFSET + s < 256`).
pub const MAX_ORACLE_SEEDS: u64 = 128;
const _: () = assert!(SEEDS <= ORACLE_SEED_OFFSET && ORACLE_SEED_OFFSET + MAX_ORACLE_SEEDS <= 256);
/// Prefix of the oracle designers' ids in [`AdviseResults::designers`] (how the report tells
/// an oracle run from a real one without a schema change).
pub const ORACLE_PREFIX: &str = "oracle:";

/// Who designs the human-aware advisories.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Designers {
    /// The EDMs fitted to the first kept run of each training participant (the stage's
    /// design), each with `noise_seeds` draws of its residual noise ([`residual_noise`]; 0:
    /// the deterministic EDMs).
    Edm {
        /// Noise draws per designer.
        noise_seeds: u64,
    },
    /// **ORACLE, an upper bound, not a design method**: the held-out participants' own
    /// stochastic drivers ([`StudyDriver`], the evaluators' habits) with `seeds` draws each on
    /// seeds disjoint from the evaluation's ([`oracle_designers_of`]). Needs the virtual
    /// study (the participants' traits).
    Oracle {
        /// Seeds per held-out participant, 1–[`MAX_ORACLE_SEEDS`].
        seeds: u64,
    },
    /// **ORACLE on the designers' side, an upper bound**: the *training* participants' own
    /// stochastic drivers (those whose EDMs design by default), `seeds` draws each on the
    /// oracle's seeds. What a driver model that captured the training participants perfectly
    /// could give the held-out ones; it shares nothing with the evaluators but the population.
    /// Needs the virtual study.
    TrainingTruth {
        /// Seeds per training participant, 1–[`MAX_ORACLE_SEEDS`].
        seeds: u64,
    },
    /// The same EDMs as [`Designers::Edm`], each the backbone of the hybrid with the trained
    /// LSTM's bounded residual (`hybrid::drive` from rest; docs/advisory.md): the closed-loop
    /// learned model of the training participants. Needs the LSTM; ids [`HYBRID_PREFIX`]`run`.
    Hybrid {
        /// The residual's bound `R`, m/s² (0–3, `hybrid::HybridConfigRaw::bound_mps2`).
        bound_mps2: f64,
    },
}

/// Prefix of the hybrid designers' ids in [`AdviseResults::designers`].
pub const HYBRID_PREFIX: &str = "hybrid:";

impl Default for Designers {
    /// The EDMs as fitted, [`DESIGN_NOISE_SEEDS`] noise draws each: never the oracle.
    fn default() -> Self {
        Designers::Edm {
            noise_seeds: DESIGN_NOISE_SEEDS,
        }
    }
}

/// Options of the stage beyond the design ([`run_opts`]); the default is the stage the
/// reproduction runs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageOptions {
    /// Who designs.
    pub designers: Designers,
    /// Also compute the diagnostic [`LossSplit`] of the held-out loss under eco (extra
    /// drives; not part of the results).
    pub loss_split: bool,
}
/// Step of the drives, s (the study's 10 Hz).
const DT_S: f64 = 0.1;
/// Longest drive, s.
const MAX_DRIVE_S: f64 = 3600.0;

/// kWh/100 km of one drive.
fn per_km(s: &DriveScore) -> f64 {
    per_100km(s.energy_j / energy::J_PER_KWH, s.distance_m)
}
