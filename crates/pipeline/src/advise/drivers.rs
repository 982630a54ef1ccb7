//! The driver models of the stage: the calibrated EDM (with its optional residual noise), the
//! LSTM and the virtual study's stochastic driver, and the seeds the study drivers drive on.

use std::collections::BTreeSet;

use advisory::DriverModel;
use dataset::study::{DriveSetup, DriverTraits, Participant, Population};
use edm::{EdmParams, SimOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use traces::{Advisory, Route, Run};

use super::{DT_S, MAX_DRIVE_S, MAX_ORACLE_SEEDS, ORACLE_SEED_OFFSET, SEEDS};
use crate::{PipelineError, Result};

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
    pub(super) fn drive_edited(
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

/// The oracle designers ([`Designers::Oracle`](super::Designers::Oracle)): the same
/// participants and habits as [`evaluators_of`], `seeds` drives each on `drive_seed(plan_seed,
/// p, ORACLE_SEED_OFFSET + s)` — never an evaluation seed. `seeds` must be
/// 1–[`MAX_ORACLE_SEEDS`].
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

/// Seed of held-out participant `p`'s drive `s` (one stream per plan seed; one-to-one in
/// `(p, s)` for `s < 256`).
pub fn drive_seed(plan_seed: u64, p: usize, s: u64) -> u64 {
    plan_seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(0xAD15_0000 + ((p as u64) << 8) + s)
}
