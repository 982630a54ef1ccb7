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

use std::collections::BTreeSet;

use advisory::human::{DriveScore, passages, score, statistic};
use advisory::{
    AdvisoryParams, Design, DesignRaw, DriverModel, HumanAware, PerfectFollower, human_aware,
    predict,
};
use dataset::study::{DriveSetup, DriverTraits, Participant, Population};
use edm::{EdmParams, SimOptions};
use energy::{EnergyModel, RoadLoad, RoadLoadModel, per_100km};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use traces::{Advisory, Route, Run};

use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::learning::Learning;
use crate::plan::Source;
use crate::progress::Stage;
use crate::{PipelineError, Plan, Result};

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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
}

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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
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

/// A calibrated EDM in closed loop from rest at `x = 0`, at 10 Hz.
#[derive(Debug, Clone)]
pub struct EdmDriver {
    /// Who (the run it was fitted to, or the calibration's name).
    pub id: String,
    /// The parameters.
    pub params: EdmParams,
    /// Residual noise added to the advisory it is shown, with the seed of its draw (`None`:
    /// the deterministic EDM).
    pub noise: Option<(Noise, u64)>,
}

/// The part of a driver's speed its fitted EDM does not explain, as a zero-mean
/// Ornstein–Uhlenbeck process over position: what a noisy designer adds to the advisory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Standard deviation, m/s.
    pub sd_mps: f64,
    /// Correlation length, m.
    pub length_m: f64,
}

/// Spacing of the residual grid the noise is estimated on, m.
const NOISE_GRID_M: f64 = 10.0;
/// Residual samples below this speed (recorded or EDM) are left out: stops, whose timing is
/// not noise, m/s.
const NOISE_MIN_MPS: f64 = 3.0;

/// Speed at position `x` of a drive (`xs` nondecreasing), linear between samples.
fn speed_at(xs: &[f64], vs: &[f64], x: f64) -> Option<f64> {
    let i = xs.partition_point(|&p| p < x);
    if i == 0 || i >= xs.len() {
        return None;
    }
    let (x0, x1) = (xs[i - 1], xs[i]);
    let w = if x1 > x0 { (x - x0) / (x1 - x0) } else { 1.0 };
    Some(vs[i - 1] + w * (vs[i] - vs[i - 1]))
}

/// The residual noise of `params` on a recorded run: the recorded speed minus the EDM's (in
/// closed loop under the run's advisory) at the same position, every 10 m where
/// both move at 3 m/s or more; its standard deviation about its mean, and the
/// correlation length from the lag-one autocorrelation ρ, `−Δx / ln ρ` (clamped to 10–2000 m).
pub fn residual_noise(
    route: &Route,
    run: &Run,
    advisory: &Advisory,
    params: &EdmParams,
) -> std::result::Result<Noise, edm::EdmError> {
    let sim = EdmDriver {
        id: run.run_id().to_owned(),
        params: *params,
        noise: None,
    }
    .drive(route, advisory)?;
    let (rc, sc) = (run.channels(), sim.channels());
    let end = rc.x_m[run.len() - 1].min(sc.x_m[sim.len() - 1]);
    let mut r: Vec<Option<f64>> = Vec::new();
    let mut x = NOISE_GRID_M;
    while x < end {
        let a = speed_at(&rc.x_m, &rc.v_mps, x);
        let b = speed_at(&sc.x_m, &sc.v_mps, x);
        r.push(match (a, b) {
            (Some(a), Some(b)) if a >= NOISE_MIN_MPS && b >= NOISE_MIN_MPS => Some(a - b),
            _ => None,
        });
        x += NOISE_GRID_M;
    }
    let kept: Vec<f64> = r.iter().flatten().copied().collect();
    if kept.len() < 3 {
        return Ok(Noise {
            sd_mps: 0.0,
            length_m: NOISE_GRID_M,
        });
    }
    let m = kept.iter().sum::<f64>() / kept.len() as f64;
    let var = kept.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / kept.len() as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for w in r.windows(2) {
        if let (Some(a), Some(b)) = (w[0], w[1]) {
            num += (a - m) * (b - m);
            den += (a - m) * (a - m);
        }
    }
    let rho = if den > 0.0 { num / den } else { 0.0 };
    let length_m = if rho <= 0.0 {
        NOISE_GRID_M
    } else if rho >= 1.0 {
        2000.0
    } else {
        (-NOISE_GRID_M / rho.ln()).clamp(NOISE_GRID_M, 2000.0)
    };
    Ok(Noise {
        sd_mps: var.sqrt(),
        length_m,
    })
}

/// `advisory` with an Ornstein–Uhlenbeck draw of `noise` (over position, seeded) added to
/// every knot that advises motion, kept at ≥ 30 % of the knot's speed; a time advisory is
/// returned as is.
fn noisy_advisory(
    advisory: &Advisory,
    noise: &Noise,
    seed: u64,
) -> std::result::Result<Advisory, traces::TraceError> {
    if advisory.basis() != traces::AdvisoryBasis::Position || noise.sd_mps <= 0.0 {
        return Ok(advisory.clone());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (x, v) = (advisory.knots(), advisory.speeds());
    let mut eta = noise.sd_mps * normal(&mut rng);
    let mut out = Vec::with_capacity(v.len());
    for k in 0..v.len() {
        if k > 0 {
            let rho = (-(x[k] - x[k - 1]) / noise.length_m).exp();
            eta = rho * eta + noise.sd_mps * (1.0 - rho * rho).sqrt() * normal(&mut rng);
        }
        out.push(if v[k] > 0.0 {
            (v[k] + eta).max(0.3 * v[k])
        } else {
            0.0
        });
    }
    Advisory::new(traces::AdvisoryBasis::Position, x.to_vec(), out)
}

/// A standard normal draw (Box–Muller on two uniforms).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::Rng;
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl DriverModel for EdmDriver {
    type Error = edm::EdmError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        let noisy;
        let advisory = match &self.noise {
            Some((noise, seed)) => {
                noisy = noisy_advisory(advisory, noise, *seed)?;
                &noisy
            }
            None => advisory,
        };
        let opts = SimOptions {
            dt_s: DT_S,
            max_duration_s: MAX_DRIVE_S,
            run_id: format!("{}-advise", self.id),
            driver_id: self.id.clone(),
            ..SimOptions::default()
        };
        edm::simulate_run(route, advisory, &self.params, &opts)
    }
}

/// The learned model's closed-loop rollout from a standstill at `x = 0`, at its own step.
#[derive(Debug, Clone, Copy)]
pub struct LstmDriver<'a> {
    /// The trained model.
    pub model: &'a lstmed::Lstmed,
}

impl DriverModel for LstmDriver<'_> {
    type Error = lstmed::LstmedError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        let step = self.model.config().sample_step_s();
        lstmed::rollout_counted(
            self.model,
            route,
            advisory,
            lstmed::SeedHistory::Standstill,
            step,
            MAX_DRIVE_S,
        )
        .map(|r| r.run)
    }
}

/// The virtual study's stochastic driver: a participant's habits; the run's traits
/// ([`Population::draw_run`]) and attention noise come from `seed`, so one seed is one drive.
#[derive(Debug, Clone)]
pub struct StudyDriver {
    /// The participant's id.
    pub driver_id: String,
    /// Their habits.
    pub traits: DriverTraits,
    /// The population the run-level deviations are drawn from.
    pub population: Population,
    /// The drive's seed.
    pub seed: u64,
}

impl StudyDriver {
    /// The drive of this seed, its run-level traits passed through `edit` once drawn (the same
    /// random stream either way); `suffix` ends the run id.
    fn drive_edited(
        &self,
        route: &Route,
        advisory: &Advisory,
        edit: impl FnOnce(&mut DriverTraits),
        suffix: &str,
    ) -> std::result::Result<Run, dataset::DatasetError> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut traits = self.population.draw_run(&self.traits, &mut rng);
        edit(&mut traits);
        let setup = DriveSetup {
            route,
            advisory,
            dt_s: DT_S,
            max_duration_s: MAX_DRIVE_S,
        };
        let id = format!("{}-s{}{suffix}", self.driver_id, self.seed);
        dataset::study::drive(&setup, &traits, &id, &self.driver_id, &mut rng)
    }
}

impl DriverModel for StudyDriver {
    type Error = dataset::DatasetError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        self.drive_edited(route, advisory, |_| {}, "")
    }
}

/// The evaluators of a virtual study: every participant in `held` (index `p` in
/// `participants`), [`SEEDS`] drives each on the seeds `drive_seed(plan_seed, p, s)`,
/// `s < SEEDS`.
pub fn evaluators_of(
    participants: &[Participant],
    held: &BTreeSet<String>,
    population: &Population,
    plan_seed: u64,
) -> Vec<StudyDriver> {
    study_drivers(participants, held, population, |p| {
        (0..SEEDS).map(|s| drive_seed(plan_seed, p, s)).collect()
    })
}

/// The oracle designers ([`Designers::Oracle`]): the same participants and habits as
/// [`evaluators_of`], `seeds` drives each on `drive_seed(plan_seed, p, ORACLE_SEED_OFFSET +
/// s)` — never an evaluation seed. `seeds` must be 1–[`MAX_ORACLE_SEEDS`].
pub fn oracle_designers_of(
    participants: &[Participant],
    held: &BTreeSet<String>,
    population: &Population,
    plan_seed: u64,
    seeds: u64,
) -> Result<Vec<StudyDriver>> {
    if !(1..=MAX_ORACLE_SEEDS).contains(&seeds) {
        return Err(PipelineError::Plan {
            field: "oracle_seeds",
            value: seeds.to_string(),
            reason: format!("must be 1–{MAX_ORACLE_SEEDS}"),
        });
    }
    Ok(study_drivers(participants, held, population, |p| {
        (0..seeds)
            .map(|s| drive_seed(plan_seed, p, ORACLE_SEED_OFFSET + s))
            .collect()
    }))
}

fn study_drivers(
    participants: &[Participant],
    held: &BTreeSet<String>,
    population: &Population,
    seeds: impl Fn(usize) -> Vec<u64>,
) -> Vec<StudyDriver> {
    let mut v = Vec::new();
    for (p, part) in participants.iter().enumerate() {
        if !held.contains(&part.driver_id) {
            continue;
        }
        for seed in seeds(p) {
            v.push(StudyDriver {
                driver_id: part.driver_id.clone(),
                traits: part.traits,
                population: population.clone(),
                seed,
            });
        }
    }
    v
}

/// A designer of the stage: a (noisy) EDM, or an oracle's study driver.
#[derive(Debug, Clone)]
enum DesignDriver {
    Edm(EdmDriver),
    // Boxed: a study driver carries its population (about 1 KB).
    Oracle(Box<StudyDriver>),
}

impl DesignDriver {
    fn id(&self) -> String {
        match self {
            DesignDriver::Edm(d) => d.id.clone(),
            DesignDriver::Oracle(d) => format!("{ORACLE_PREFIX}{}", d.driver_id),
        }
    }
}

impl DriverModel for DesignDriver {
    type Error = PipelineError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        Ok(match self {
            DesignDriver::Edm(d) => d.drive(route, advisory)?,
            DesignDriver::Oracle(d) => d.drive(route, advisory)?,
        })
    }
}

/// A held-out study driver with parts of its behaviour switched off after the run's traits
/// are drawn (the same random stream as [`StudyDriver`] otherwise): what the loss would be
/// without them.
struct Ablated<'a> {
    driver: &'a StudyDriver,
    no_noise: bool,
    no_offset: bool,
}

impl DriverModel for Ablated<'_> {
    type Error = dataset::DatasetError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        let edit = |t: &mut DriverTraits| {
            if self.no_noise {
                t.attention_sd_mps = 0.0;
            }
            if self.no_offset {
                t.offset_mps = 0.0;
            }
        };
        self.driver.drive_edited(route, advisory, edit, "-ablated")
    }
}

/// What the held-out drivers' loss under one advisory consists of (a diagnostic of
/// [`StageOptions::loss_split`], not part of the results): the drives split by whether they
/// stop at a light, and the same drives with the attention noise, the offset or both
/// switched off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LossSplit {
    /// The vehicle.
    pub vehicle: String,
    /// The advisory (`eco` or `human-aware`).
    pub advisory: String,
    /// Perfect following, kWh/100 km.
    pub perfect_kwh_per_100km: f64,
    /// Every held-out drive: count, mean kWh/100 km, mean s.
    pub all: SplitCell,
    /// The drives that stop at no light.
    pub no_light_stop: SplitCell,
    /// The drives that stop at one light or more.
    pub light_stop: SplitCell,
    /// The same drives without attention noise.
    pub no_noise: SplitCell,
    /// Without the offset over the advisory.
    pub no_offset: SplitCell,
    /// Without either.
    pub neither: SplitCell,
}

/// A group of drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SplitCell {
    /// Drives.
    pub drives: usize,
    /// Mean kWh/100 km (0 with no drive).
    pub kwh_per_100km: f64,
    /// Mean time, s.
    pub time_s: f64,
    /// Mean stops before a light's line per drive.
    pub light_stops: f64,
}

fn cell(s: &[DriveScore]) -> SplitCell {
    let e: Vec<f64> = s.iter().map(per_km).collect();
    let t: Vec<f64> = s.iter().map(|d| d.time_s).collect();
    let l: Vec<f64> = s.iter().map(|d| d.light_stops as f64).collect();
    SplitCell {
        drives: s.len(),
        kwh_per_100km: statistic(&e, None),
        time_s: statistic(&t, None),
        light_stops: statistic(&l, None),
    }
}

/// The [`LossSplit`] of `advisory` for the held-out study drivers `held` on `vehicle`.
pub fn loss_split(
    route: &Route,
    vehicle: &RoadLoadModel,
    name: &str,
    advisory: &Advisory,
    held: &[StudyDriver],
) -> Result<LossSplit> {
    let rl = vehicle.params();
    let perfect = score(
        &PerfectFollower { dt_s: DT_S }.drive(route, advisory)?,
        route,
        rl,
    );
    let drives = |no_noise: bool, no_offset: bool| -> Result<Vec<DriveScore>> {
        Ok(held
            .par_iter()
            .map(|d| {
                Ablated {
                    driver: d,
                    no_noise,
                    no_offset,
                }
                .drive(route, advisory)
                .map(|r| score(&r, route, rl))
            })
            .collect::<std::result::Result<Vec<_>, _>>()?)
    };
    let all = drives(false, false)?;
    let (stop, free): (Vec<DriveScore>, Vec<DriveScore>) =
        all.iter().partition(|d| d.light_stops > 0);
    Ok(LossSplit {
        vehicle: vehicle.vehicle().to_owned(),
        advisory: name.to_owned(),
        perfect_kwh_per_100km: per_km(&perfect),
        all: cell(&all),
        no_light_stop: cell(&free),
        light_stop: cell(&stop),
        no_noise: cell(&drives(true, false)?),
        no_offset: cell(&drives(false, true)?),
        neither: cell(&drives(true, true)?),
    })
}

/// One advisory for one vehicle: perfect following, the designers' prediction and the
/// held-out drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdviceRow {
    /// `limit`, `edm:NAME`, `eco` or `human-aware`.
    pub advisory: String,
    /// Perfect following, kWh/100 km.
    pub perfect_kwh_per_100km: f64,
    /// Perfect following, s.
    pub perfect_time_s: f64,
    /// The designers' mean (EDMs of the training participants), kWh/100 km.
    pub designers_kwh_per_100km: f64,
    /// The designers' mean time, s.
    pub designers_time_s: f64,
    /// Held-out drives' mean, kWh/100 km.
    pub held_out_kwh_per_100km: f64,
    /// Held-out drives' mean time, s.
    pub held_out_time_s: f64,
    /// Held-out stops per drive (coming to rest anywhere).
    pub stops: f64,
    /// Held-out stops before a light's line per drive.
    pub light_stops: f64,
    /// Held-out red-light crossings, all drives together.
    pub red_crossings: usize,
    /// Held-out drives that did not reach the end.
    pub unfinished: usize,
    /// Held-out RMS tracking error `v − v_ref`, mean over drives, m/s.
    pub err_rms_mps: f64,
    /// Held-out energy above perfect following, % of perfect following.
    pub gap_pct: f64,
    /// The designers' stops before a light's line per drive (their prediction of
    /// `light_stops`).
    pub designers_light_stops: f64,
}

/// How the designers and the held-out drivers pass one light under one advisory: does the
/// designers' prediction of the timing hold?
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightRow {
    /// The advisory.
    pub advisory: String,
    /// Index of the light in the route's signals.
    pub signal: usize,
    /// Perfect following's crossing time, s.
    pub perfect_t_s: f64,
    /// The designers' mean crossing time, s.
    pub designers_t_s: f64,
    /// Their standard deviation, s.
    pub designers_sd_s: f64,
    /// Share of the designers' drives that stop at the light.
    pub designers_stop_share: f64,
    /// The held-out drives' mean crossing time, s.
    pub held_out_t_s: f64,
    /// Their standard deviation, s.
    pub held_out_sd_s: f64,
    /// Share of the held-out drives that stop at the light.
    pub held_out_stop_share: f64,
}

/// One held-out participant's mean over the seeds, for the scatter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldOutPoint {
    /// The advisory.
    pub advisory: String,
    /// The participant (or the test run, for recorded data).
    pub driver_id: String,
    /// Mean energy, kWh/100 km.
    pub kwh_per_100km: f64,
    /// Mean travel time, s.
    pub time_s: f64,
}

/// The design chosen for one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSummary {
    /// Budget on the designers' mean time, s.
    pub budget_s: f64,
    /// Comfort acceleration chosen, m/s².
    pub accel_mps2: f64,
    /// Comfort deceleration chosen, m/s².
    pub decel_mps2: f64,
    /// Green-window margin chosen, s.
    pub green_margin_s: f64,
    /// Time price chosen, J/s.
    pub time_price_j_per_s: f64,
    /// Points of the design grid tried.
    pub candidates: usize,
    /// Of which admissible.
    pub admissible: usize,
    /// Predicted delays at the lights the chosen plan was planned with, s (0: from the grid).
    pub shift_s: Vec<f64>,
    /// Search round of the chosen point (0: the grid, `r`: the `r`-th timing round, one more
    /// than the timing rounds: the knot refinement).
    pub round: usize,
    /// The sections' speed scales of the knot refinement, when it was chosen.
    pub scales: Vec<f64>,
}

/// Every advisory for one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleAdvice {
    /// The road-load preset.
    pub vehicle: String,
    /// Budget of the eco profile (perfect-following time of the paper advisory), s.
    pub eco_budget_s: f64,
    /// The human-aware design at the designers' mean time under the eco profile (row
    /// `human-aware`).
    pub design: DesignSummary,
    /// The human-aware design at the designers' mean time under the paper advisory (row
    /// `human-aware:paper`).
    pub design_paper: DesignSummary,
    /// One row per advisory: limit, the paper advisories, eco, human-aware.
    pub rows: Vec<AdviceRow>,
    /// Held-out energy the human-aware advisory recovers of the human loss under the eco
    /// profile: `(E_h(eco) − E_h(ha)) / (E_h(eco) − E_perfect(eco))`, %.
    pub recovered_pct: f64,
    /// Standard error of `recovered_pct` from the paired held-out drives (same participant
    /// and seed under both advisories), %.
    pub recovered_se_pct: f64,
    /// Per held-out participant and advisory.
    pub points: Vec<HeldOutPoint>,
    /// Per light, for the eco and the human-aware advisories.
    pub lights: Vec<LightRow>,
    /// Do the designers predict the held-out drivers' response? Over the advisories.
    pub prediction: PredictionCheck,
}

/// How well the designers' prediction tracks the held-out drives across the advisories
/// (Pearson correlations over the rows; 0 when undefined).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionCheck {
    /// Of the energies (kWh/100 km), designers vs held-out.
    pub energy_corr: f64,
    /// Of perfect following's energy vs held-out (the baseline a model must beat).
    pub perfect_energy_corr: f64,
    /// Of the human loss (energy above perfect following), designers vs held-out.
    pub gap_corr: f64,
    /// Of the travel times, designers vs held-out.
    pub time_corr: f64,
    /// Mean absolute error of the designers' energy against the held-out one, kWh/100 km.
    pub energy_mae: f64,
    /// Mean absolute error of the designers' time against the held-out one, s.
    pub time_mae_s: f64,
}

/// Pearson correlation of `a` and `b`; 0 when either is constant or they are shorter than 2.
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let (ma, mb) = (
        a[..n].iter().sum::<f64>() / n as f64,
        b[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (da, db) = (a[i] - ma, b[i] - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// The prediction check over `rows`.
fn prediction_check(rows: &[AdviceRow]) -> PredictionCheck {
    let col = |f: &dyn Fn(&AdviceRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let d = col(&|r| r.designers_kwh_per_100km);
    let h = col(&|r| r.held_out_kwh_per_100km);
    let p = col(&|r| r.perfect_kwh_per_100km);
    let dg = col(&|r| r.designers_kwh_per_100km - r.perfect_kwh_per_100km);
    let hg = col(&|r| r.held_out_kwh_per_100km - r.perfect_kwh_per_100km);
    let dt = col(&|r| r.designers_time_s);
    let ht = col(&|r| r.held_out_time_s);
    let mae = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len().max(1) as f64
    };
    PredictionCheck {
        energy_corr: pearson(&d, &h),
        perfect_energy_corr: pearson(&p, &h),
        gap_corr: pearson(&dg, &hg),
        time_corr: pearson(&dt, &ht),
        energy_mae: mae(&d, &h),
        time_mae_s: mae(&dt, &ht),
    }
}

/// The learned model's closed loop from rest on the advisories of the plan's vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LstmCheck {
    /// The advisory.
    pub advisory: String,
    /// Whether it reached the end of the route.
    pub finished: bool,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Its time (to the end, or of the whole drive), s.
    pub time_s: f64,
    /// Its energy per distance, kWh/100 km.
    pub kwh_per_100km: f64,
    /// Red crossings.
    pub red_crossings: usize,
}

/// The stage's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdviseResults {
    /// Held-out participants (or test runs, for recorded data).
    pub held_out: Vec<String>,
    /// Runs whose EDM fits design the advisory.
    pub designers: Vec<String>,
    /// Seeds per held-out participant.
    pub seeds: u64,
    /// By vehicle: the plan's first.
    pub vehicles: Vec<VehicleAdvice>,
    /// The learned model driving the plan's vehicle's advisories from rest (empty when the
    /// stage was run without it).
    pub lstm: Vec<LstmCheck>,
}

/// The stage's output: results and, for the figures, every vehicle's profiles.
#[derive(Debug, Clone)]
pub struct Advise {
    /// Every number.
    pub results: AdviseResults,
    /// By vehicle (results order): limit, the paper advisory, eco, human-aware.
    pub profiles: Vec<Vec<(String, Advisory)>>,
    /// The diagnostic loss split under eco and human-aware, per vehicle (empty unless
    /// [`StageOptions::loss_split`]).
    pub loss_split: Vec<LossSplit>,
}

/// Held-out evaluators: virtual participants, or the test runs' EDMs.
enum Evaluators {
    Study(Vec<StudyDriver>),
    Edm(Vec<EdmDriver>),
}

impl Evaluators {
    fn ids(&self) -> Vec<String> {
        match self {
            Evaluators::Study(d) => d.iter().map(|d| d.driver_id.clone()).collect(),
            Evaluators::Edm(d) => d.iter().map(|d| d.id.clone()).collect(),
        }
    }
}

fn empty(what: impl Into<String>) -> PipelineError {
    PipelineError::Empty {
        stage: Stage::Advise,
        what: what.into(),
    }
}

/// Seed of held-out participant `p`'s drive `s` (one stream per plan seed; one-to-one in
/// `(p, s)` for `s < 256`).
pub fn drive_seed(plan_seed: u64, p: usize, s: u64) -> u64 {
    plan_seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(0xAD15_0000 + ((p as u64) << 8) + s)
}

/// Runs the stage (module documentation) with the default [`StageOptions`]: the EDM
/// designers with [`DESIGN_NOISE_SEEDS`] noise draws each, never the oracle, no loss split.
pub fn run(
    plan: &Plan,
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    lstm: Option<&lstmed::Lstmed>,
    design: &Design,
) -> Result<Advise> {
    let opts = StageOptions::default();
    run_opts(plan, data, learning, calibration, lstm, design, &opts)
}

/// As [`run`], with `noise_seeds` draws of every designer's residual noise
/// ([`residual_noise`]) instead of the deterministic EDMs (0: the EDMs as fitted).
pub fn run_with(
    plan: &Plan,
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    lstm: Option<&lstmed::Lstmed>,
    design: &Design,
    noise_seeds: u64,
) -> Result<Advise> {
    let opts = StageOptions {
        designers: Designers::Edm { noise_seeds },
        loss_split: false,
    };
    run_opts(plan, data, learning, calibration, lstm, design, &opts)
}

/// As [`run`], with the designers and diagnostics of `opts` ([`StageOptions::default`] is
/// [`run`]).
pub fn run_opts(
    plan: &Plan,
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    lstm: Option<&lstmed::Lstmed>,
    design: &Design,
    opts: &StageOptions,
) -> Result<Advise> {
    let route = &data.route;
    let test: BTreeSet<&str> = learning.test_ids().into_iter().collect();
    let held: BTreeSet<String> = data
        .runs
        .iter()
        .filter(|r| test.contains(r.id()))
        .map(|r| r.run.driver_id().to_owned())
        .collect();
    // One run per training participant (the first kept): every participant counts once, and
    // the design's cost is halved.
    let mut seen_drivers = BTreeSet::new();
    let edm_designers = data
        .runs
        .iter()
        .filter(|r| !held.contains(r.run.driver_id()))
        .filter(|r| seen_drivers.insert(r.run.driver_id().to_owned()))
        .map(|r| {
            let fit = calibration
                .advisory
                .of(r.id())
                .ok_or_else(|| PipelineError::Missing {
                    stage: Stage::Advise,
                    run_id: r.id().to_owned(),
                    what: "calibration to the advisory",
                })?;
            Ok((r, fit.params))
        })
        .collect::<Result<Vec<_>>>()?;
    let noise_seeds = match opts.designers {
        Designers::Edm { noise_seeds } => noise_seeds,
        Designers::Oracle { .. } | Designers::TrainingTruth { .. } => 0,
    };
    let edm_designers: Vec<EdmDriver> = edm_designers
        .into_iter()
        .enumerate()
        .map(|(i, (r, params))| {
            if noise_seeds == 0 {
                return Ok(vec![EdmDriver {
                    id: r.id().to_owned(),
                    params,
                    noise: None,
                }]);
            }
            let noise = residual_noise(route, &r.run, &r.advisory, &params)?;
            Ok((0..noise_seeds)
                .map(|s| EdmDriver {
                    id: r.id().to_owned(),
                    params,
                    noise: Some((noise, drive_seed(plan.seed() ^ 0x5EED, i, s))),
                })
                .collect())
        })
        .collect::<Result<Vec<Vec<_>>>>()?
        .into_iter()
        .flatten()
        .collect();
    let study = match (plan.source(), data.participants.is_empty()) {
        (Source::VirtualStudy(cfg), false) => Some(cfg.population()),
        _ => None,
    };
    let designers: Vec<DesignDriver> = match opts.designers {
        Designers::Edm { .. } => edm_designers.into_iter().map(DesignDriver::Edm).collect(),
        Designers::Oracle { seeds } => {
            let Some(population) = study else {
                return Err(empty(
                    "the oracle designers need the virtual study's participants",
                ));
            };
            oracle_designers_of(&data.participants, &held, population, plan.seed(), seeds)?
                .into_iter()
                .map(|d| DesignDriver::Oracle(Box::new(d)))
                .collect()
        }
        Designers::TrainingTruth { seeds } => {
            let Some(population) = study else {
                return Err(empty(
                    "the training participants' own drivers need the virtual study's participants",
                ));
            };
            let training: BTreeSet<String> = seen_drivers.iter().cloned().collect();
            oracle_designers_of(
                &data.participants,
                &training,
                population,
                plan.seed(),
                seeds,
            )?
            .into_iter()
            .map(|d| DesignDriver::Oracle(Box::new(d)))
            .collect()
        }
    };
    if designers.is_empty() {
        return Err(empty("every participant is held out: no designer"));
    }
    let evaluators = match study {
        Some(population) => Evaluators::Study(evaluators_of(
            &data.participants,
            &held,
            population,
            plan.seed(),
        )),
        _ => Evaluators::Edm(
            data.runs
                .iter()
                .filter(|r| test.contains(r.id()))
                .filter_map(|r| {
                    calibration.advisory.of(r.id()).map(|f| EdmDriver {
                        id: r.id().to_owned(),
                        params: f.params,
                        noise: None,
                    })
                })
                .collect(),
        ),
    };
    if evaluators.ids().is_empty() {
        return Err(empty("no held-out driver"));
    }

    let params = AdvisoryParams::default();
    let other = if plan.vehicle().vehicle() == CONVENTIONAL_VEHICLE {
        ELECTRIC_VEHICLE
    } else {
        CONVENTIONAL_VEHICLE
    };
    let vehicles = [plan.vehicle().clone(), RoadLoadModel::preset(other)?];
    let paper = crate::data::study_advisories(route)?;
    let Some((_, paper_adv)) = paper.iter().find(|(n, _)| *n == PAPER_ADVISORY) else {
        return Err(empty(format!("no paper advisory {PAPER_ADVISORY}")));
    };
    let perfect = PerfectFollower { dt_s: DT_S };
    let limit_plan = advisory::limit(route, vehicles[0].params(), &params)?;
    // Shared advisories: driven once, scored per vehicle.
    let mut shared: Vec<(String, Advisory)> = vec![("limit".into(), limit_plan.advisory)];
    shared.extend(paper.iter().map(|(n, a)| (format!("edm:{n}"), a.clone())));
    let drive_all = |a: &Advisory| -> Result<(Run, Vec<Run>, Vec<Run>)> {
        let p = perfect.drive(route, a)?;
        let d = designers
            .par_iter()
            .map(|d| d.drive(route, a))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let h = match &evaluators {
            Evaluators::Study(v) => v
                .par_iter()
                .map(|d| d.drive(route, a))
                .collect::<std::result::Result<Vec<_>, _>>()?,
            Evaluators::Edm(v) => v
                .par_iter()
                .map(|d| d.drive(route, a))
                .collect::<std::result::Result<Vec<_>, _>>()?,
        };
        Ok((p, d, h))
    };
    let shared_runs = shared
        .iter()
        .map(|(_, a)| drive_all(a))
        .collect::<Result<Vec<_>>>()?;
    let ids = evaluators.ids();
    let mut out = Vec::new();
    let mut profiles = Vec::new();
    let mut loss_splits = Vec::new();
    for veh in &vehicles {
        let rl = veh.params();
        let paper_perfect = score(&perfect.drive(route, paper_adv)?, route, rl);
        let eco = advisory::eco(route, rl, &params, paper_perfect.time_s)?;
        let designers_paper = predict(route, rl, paper_adv, &designers, None)?;
        let designers_eco = predict(route, rl, &eco.advisory, &designers, None)?;
        // The bracket on λ starts at the eco plan's price: a step or two finds it.
        let hinted = DesignRaw {
            time_price_start_j_per_s: eco.time_price_j_per_s.unwrap_or(0.0).clamp(1.0, 1e6),
            ..design.raw().clone()
        }
        .check()?;
        let ha = human_aware(
            route,
            rl,
            &params,
            &designers,
            designers_eco.time_s,
            &hinted,
        )?;
        let ha_paper = human_aware(
            route,
            rl,
            &params,
            &designers,
            designers_paper.time_s,
            &hinted,
        )?;
        let mut rows = Vec::new();
        let mut points = Vec::new();
        for ((name, _), runs) in shared.iter().zip(&shared_runs) {
            rows.push(row(name, runs, route, rl, &ids, &mut points));
        }
        let mut lights = Vec::new();
        // Held-out kWh/100 km per drive of eco and human-aware, for the paired error.
        let mut per_drive: Vec<Vec<f64>> = Vec::new();
        for (name, a) in [
            ("eco", &eco.advisory),
            ("human-aware", &ha.plan.advisory),
            ("human-aware:paper", &ha_paper.plan.advisory),
        ] {
            let runs = drive_all(a)?;
            rows.push(row(name, &runs, route, rl, &ids, &mut points));
            if name != "human-aware:paper" {
                lights.extend(light_rows(name, &runs, route));
                per_drive.push(
                    runs.2
                        .iter()
                        .map(|r| per_km(&score(r, route, rl)))
                        .collect(),
                );
            }
        }
        let get = |n: &str| rows.iter().find(|r| r.advisory == n);
        let recovered_pct = match (get("eco"), get("human-aware")) {
            (Some(e), Some(h)) => {
                let loss = e.held_out_kwh_per_100km - e.perfect_kwh_per_100km;
                if loss.abs() > 0.0 {
                    100.0 * (e.held_out_kwh_per_100km - h.held_out_kwh_per_100km) / loss
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        // Standard error of the recovered share: the held-out drives are paired (the same
        // participant and seed drive both advisories).
        let recovered_se_pct = match (get("eco"), per_drive.as_slice()) {
            (Some(e), [a, b]) if a.len() > 1 => {
                let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
                let (_, sd) = mean_sd(&d);
                let loss = e.held_out_kwh_per_100km - e.perfect_kwh_per_100km;
                let se =
                    sd * (d.len() as f64 / (d.len() - 1) as f64).sqrt() / (d.len() as f64).sqrt();
                if loss.abs() > 0.0 {
                    100.0 * se / loss.abs()
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let prediction = prediction_check(&rows);
        out.push(VehicleAdvice {
            vehicle: veh.vehicle().to_owned(),
            eco_budget_s: paper_perfect.time_s,
            design: summary(&ha, designers_eco.time_s),
            design_paper: summary(&ha_paper, designers_paper.time_s),
            rows,
            recovered_pct,
            recovered_se_pct,
            points,
            lights,
            prediction,
        });
        if opts.loss_split
            && let Evaluators::Study(v) = &evaluators
        {
            loss_splits.push(loss_split(route, veh, "eco", &eco.advisory, v)?);
            loss_splits.push(loss_split(route, veh, "human-aware", &ha.plan.advisory, v)?);
        }
        profiles.push(vec![
            ("limit".to_owned(), shared[0].1.clone()),
            (format!("edm:{PAPER_ADVISORY}"), paper_adv.clone()),
            ("eco".to_owned(), eco.advisory),
            ("human-aware".to_owned(), ha.plan.advisory),
            ("human-aware:paper".to_owned(), ha_paper.plan.advisory),
        ]);
    }
    // The learned model from rest on the plan's vehicle's paper, eco and human-aware profiles.
    let rl0 = vehicles[0].params();
    let mut lstm_checks = Vec::new();
    let lstm_profiles = if lstm.is_some() {
        &profiles[0][1..]
    } else {
        &[]
    };
    for (name, a) in lstm_profiles {
        let Some(model) = lstm else { break };
        let lstm_driver = LstmDriver { model };
        let run = lstm_driver.drive(route, a)?;
        let s = score(&run, route, rl0);
        lstm_checks.push(LstmCheck {
            advisory: name.clone(),
            finished: s.finished,
            distance_m: s.distance_m,
            time_s: s.time_s,
            kwh_per_100km: per_100km(s.energy_j / energy::J_PER_KWH, s.distance_m),
            red_crossings: s.red_crossings,
        });
    }
    let mut held_out: Vec<String> = ids;
    held_out.dedup();
    Ok(Advise {
        results: AdviseResults {
            held_out,
            designers: {
                let mut ids: Vec<String> = designers.iter().map(DesignDriver::id).collect();
                ids.dedup();
                ids
            },
            seeds: match evaluators {
                Evaluators::Study(_) => SEEDS,
                Evaluators::Edm(_) => 1,
            },
            vehicles: out,
            lstm: lstm_checks,
        },
        profiles,
        loss_split: loss_splits,
    })
}

fn summary(ha: &HumanAware, budget_s: f64) -> DesignSummary {
    DesignSummary {
        budget_s,
        accel_mps2: ha.params.accel_mps2(),
        decel_mps2: ha.params.decel_mps2(),
        green_margin_s: ha.params.green_margin_s(),
        time_price_j_per_s: ha.plan.time_price_j_per_s.unwrap_or(0.0),
        candidates: ha.candidates.len(),
        admissible: ha.candidates.iter().filter(|c| c.admissible).count(),
        shift_s: ha.shift_s.clone(),
        scales: ha.scales.clone(),
        round: ha
            .candidates
            .iter()
            .filter(|c| c.admissible)
            .min_by(|a, b| a.energy_j.total_cmp(&b.energy_j))
            .map_or(0, |c| c.round),
    }
}

/// kWh/100 km of one drive.
fn per_km(s: &DriveScore) -> f64 {
    per_100km(s.energy_j / energy::J_PER_KWH, s.distance_m)
}

/// One advisory's row for one vehicle, and its held-out points (mean over each driver's seeds).
fn row(
    name: &str,
    runs: &(Run, Vec<Run>, Vec<Run>),
    route: &Route,
    rl: &RoadLoad,
    ids: &[String],
    points: &mut Vec<HeldOutPoint>,
) -> AdviceRow {
    let (p, d, h) = runs;
    let p = score(p, route, rl);
    let d: Vec<DriveScore> = d.iter().map(|r| score(r, route, rl)).collect();
    let h: Vec<DriveScore> = h.iter().map(|r| score(r, route, rl)).collect();
    let mean = |v: &[DriveScore], f: &dyn Fn(&DriveScore) -> f64| {
        statistic(&v.iter().map(f).collect::<Vec<_>>(), None)
    };
    let held_kwh = mean(&h, &per_km);
    let perfect_kwh = per_km(&p);
    let mut seen: Vec<&str> = ids.iter().map(String::as_str).collect();
    seen.dedup();
    for id in seen {
        let mine: Vec<DriveScore> = ids
            .iter()
            .zip(&h)
            .filter(|(i, _)| *i == id)
            .map(|(_, s)| *s)
            .collect();
        points.push(HeldOutPoint {
            advisory: name.to_owned(),
            driver_id: id.to_owned(),
            kwh_per_100km: mean(&mine, &per_km),
            time_s: mean(&mine, &|s| s.time_s),
        });
    }
    AdviceRow {
        advisory: name.to_owned(),
        perfect_kwh_per_100km: perfect_kwh,
        perfect_time_s: p.time_s,
        designers_kwh_per_100km: mean(&d, &per_km),
        designers_time_s: mean(&d, &|s| s.time_s),
        held_out_kwh_per_100km: held_kwh,
        held_out_time_s: mean(&h, &|s| s.time_s),
        stops: mean(&h, &|s| s.stops as f64),
        light_stops: mean(&h, &|s| s.light_stops as f64),
        red_crossings: h.iter().map(|s| s.red_crossings).sum(),
        unfinished: h.iter().filter(|s| !s.finished).count(),
        err_rms_mps: mean(&h, &|s| s.err_rms_mps),
        gap_pct: if perfect_kwh > 0.0 {
            100.0 * (held_kwh - perfect_kwh) / perfect_kwh
        } else {
            0.0
        },
        designers_light_stops: mean(&d, &|s| s.light_stops as f64),
    }
}

/// Mean and standard deviation (population) of `v`; zeros if empty.
fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// One advisory's per-light rows: perfect following, the designers and the held-out drives.
fn light_rows(name: &str, runs: &(Run, Vec<Run>, Vec<Run>), route: &Route) -> Vec<LightRow> {
    let (p, d, h) = runs;
    let pp = passages(p, route);
    let dp: Vec<_> = d.iter().map(|r| passages(r, route)).collect();
    let hp: Vec<_> = h.iter().map(|r| passages(r, route)).collect();
    let stats = |ps: &[Vec<advisory::human::Passage>], i: usize| {
        let t: Vec<f64> = ps.iter().filter_map(|p| p[i].t_s).collect();
        let stops = ps.iter().filter(|p| p[i].stopped).count();
        let (m, sd) = mean_sd(&t);
        (m, sd, stops as f64 / ps.len().max(1) as f64)
    };
    (0..route.signals().len())
        .map(|i| {
            let (dm, dsd, ds) = stats(&dp, i);
            let (hm, hsd, hs) = stats(&hp, i);
            LightRow {
                advisory: name.to_owned(),
                signal: i,
                perfect_t_s: pp[i].t_s.unwrap_or(f64::NAN),
                designers_t_s: dm,
                designers_sd_s: dsd,
                designers_stop_share: ds,
                held_out_t_s: hm,
                held_out_sd_s: hsd,
                held_out_stop_share: hs,
            }
        })
        .collect()
}
