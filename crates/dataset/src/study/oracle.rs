//! The study's own driver as a forecaster: the lowest forecast error the virtual study allows.
//!
//! A generated run is replayed from its seed, step for step the run that was recorded. At each
//! forecast origin the drive is forked into `paths` futures, each with fresh attention noise
//! (the driver's only random draws), and the forecast is the mean of their speeds at every
//! horizon. That mean estimates the expected future speed given everything the simulation holds
//! at the origin: the run's traits, the delayed-perception buffer, the pedal, the plan at every
//! stop and the attention noise's own state. Under squared error nothing that sees less (a
//! recorded history, a driver's other run) can beat the conditional mean in expectation, so
//! the oracle's error bounds from below what any forecaster, adapted or not, can reach on the
//! same windows. The Monte Carlo mean adds `σ²/paths` to each squared error;
//! [`OracleForecasts::limit_mse`] takes it off again.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use traces::{Advisory, Route, Run};

use super::driver::{DriveSetup, Driver, DriverTraits};
use super::{Assignment, Population, RUN_STREAM0, Study, StudyConfig, stream};
use crate::DatasetError;

/// Monte Carlo settings of the oracle. Raw form; [`OracleConfigRaw::check`] validates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OracleConfigRaw {
    /// Futures simulated per origin.
    pub paths: usize,
    /// Seed of the futures' noise and trait draws (one stream per origin, so an origin's
    /// futures do not depend on the other origins).
    pub seed: u64,
    /// What the futures know of the driver.
    pub knowledge: Knowledge,
}

impl Default for OracleConfigRaw {
    fn default() -> Self {
        Self {
            paths: 64,
            seed: 0,
            knowledge: Knowledge::Run,
        }
    }
}

/// Largest number of futures per origin.
pub const MAX_PATHS: usize = 4096;

impl OracleConfigRaw {
    /// Checks `paths` in `2..=`[`MAX_PATHS`] (two at least, for a sample variance).
    pub fn check(&self) -> Result<OracleConfig, DatasetError> {
        if !(2..=MAX_PATHS).contains(&self.paths) {
            return Err(DatasetError::Config {
                field: "oracle.paths".into(),
                value: self.paths as f64,
                reason: "must lie in 2..=4096",
            });
        }
        Ok(OracleConfig(*self))
    }
}

/// Validated [`OracleConfigRaw`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OracleConfig(OracleConfigRaw);

impl OracleConfig {
    /// The settings.
    pub fn raw(&self) -> &OracleConfigRaw {
        &self.0
    }
}

/// The oracle's forecasts of one run: per origin and horizon, the mean and the sample variance
/// of the futures' speeds.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleForecasts {
    /// Horizons per origin.
    pub horizons: usize,
    /// Futures per origin.
    pub paths: usize,
    /// Mean speed `[origin][horizon]`, m/s.
    pub mean_mps: Vec<f64>,
    /// Unbiased sample variance of the speeds `[origin][horizon]`, (m/s)².
    pub var: Vec<f64>,
}

impl OracleForecasts {
    /// The mean squared error of the exact conditional mean, estimated from that of the Monte
    /// Carlo mean against `actual` (`[origin][horizon]`, m/s): the squared errors' mean less
    /// the Monte Carlo part, the mean sample variance over `paths`, (m/s)².
    ///
    /// `None` when `actual` is empty or its length is not that of the forecasts.
    pub fn limit_mse(&self, actual: &[f64]) -> Option<f64> {
        if actual.is_empty() || actual.len() != self.mean_mps.len() {
            return None;
        }
        let n = actual.len() as f64;
        let se = self
            .mean_mps
            .iter()
            .zip(actual)
            .map(|(m, a)| (m - a).powi(2))
            .sum::<f64>()
            / n;
        let mc = self.var.iter().sum::<f64>() / n / self.paths as f64;
        Some((se - mc).max(0.0))
    }
}

/// What the futures know of the driver, from the replayed state on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knowledge {
    /// The run's own traits: the oracle proper.
    Run,
    /// The participant's habits: each future draws its run-level traits around them
    /// ([`Population::draw_run`]), as for another run of that participant. What a perfect
    /// adaptation on the participant's other run could know.
    Participant,
    /// Nothing: each future draws a participant from the population, then a run of theirs.
    Population,
}

/// What the oracle needs of a generated study to replay its runs: the seed, the step and time
/// limit, and every raw run's assignment (the run's place among them names its noise stream).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    seed: u64,
    dt_s: f64,
    max_duration_s: f64,
    assignments: Vec<Assignment>,
    /// Habits by participant index.
    participants: Vec<DriverTraits>,
    population: Population,
}

impl Study {
    /// The ground truth of this study, generated with `config` (the configuration given to
    /// [`super::generate`]).
    pub fn ground_truth(&self, config: &StudyConfig) -> GroundTruth {
        GroundTruth {
            seed: self.seed,
            dt_s: config.dt_s(),
            max_duration_s: config.max_duration_s(),
            assignments: self.assignments.clone(),
            participants: self.participants.iter().map(|p| p.traits).collect(),
            population: config.population().clone(),
        }
    }
}

impl GroundTruth {
    /// The assignment of a run.
    pub fn assignment(&self, run_id: &str) -> Option<&Assignment> {
        self.assignments.iter().find(|a| a.run_id == run_id)
    }

    /// The oracle's speed forecasts of the recorded `run` (a kept run of the study, driven on
    /// `route` with `advisory`): at every sample index of `origins` (strictly ascending, each
    /// before the run's last sample), the futures' speeds `horizons` steps later (each ≥ 1).
    /// With [`Knowledge::Run`] the futures drive on as the run's driver; otherwise each future
    /// draws its driver's traits first and drives on from the same state with them
    /// ([`OracleConfigRaw::knowledge`]).
    ///
    /// The replay is checked against the recording at every origin, bit for bit: a run that is
    /// not this study's, a spoiled run, or the wrong route or advisory is
    /// [`DatasetError::ReplayMismatch`], never a forecast of some other drive.
    pub fn forecast(
        &self,
        route: &Route,
        advisory: &Advisory,
        run: &Run,
        origins: &[usize],
        horizons: &[usize],
        config: &OracleConfig,
    ) -> Result<OracleForecasts, DatasetError> {
        let run_id = run.run_id();
        let index = self
            .assignments
            .iter()
            .position(|a| a.run_id == run_id)
            .ok_or_else(|| DatasetError::ReplayMismatch {
                run_id: run_id.to_owned(),
                step: 0,
                what: "no run of this id in the study".to_owned(),
            })?;
        check_steps(run, origins, horizons)?;
        let setup = DriveSetup {
            route,
            advisory,
            dt_s: self.dt_s,
            max_duration_s: self.max_duration_s,
        };
        let (dt, _) = setup.steps()?;
        let assignment = &self.assignments[index];
        let traits = assignment.traits.check()?;
        let habits = &self.participants[assignment.participant];
        let mut rng = stream(self.seed, RUN_STREAM0 + index as u64);
        let mut driver = Driver::new(&setup, &traits, dt, &mut rng);
        let h_max = horizons.iter().copied().max().unwrap_or(0);
        let paths = config.raw().paths;
        let ch = run.channels();
        let mut out = OracleForecasts {
            horizons: horizons.len(),
            paths,
            mean_mps: Vec::with_capacity(origins.len() * horizons.len()),
            var: Vec::with_capacity(origins.len() * horizons.len()),
        };
        // Welford's running mean and sum of squared deviations: futures that agree give their
        // speed and zero spread exactly.
        let mut mean = vec![0.0; horizons.len()];
        let mut m2 = vec![0.0; horizons.len()];
        for &k in origins {
            while driver.steps() < k {
                driver.step(&mut rng);
            }
            if driver.x() != ch.x_m[k] || driver.v() != ch.v_mps[k] {
                return Err(DatasetError::ReplayMismatch {
                    run_id: run_id.to_owned(),
                    step: k,
                    what: format!(
                        "replayed (x, v) = ({}, {}), recorded ({}, {})",
                        driver.x(),
                        driver.v(),
                        ch.x_m[k],
                        ch.v_mps[k]
                    ),
                });
            }
            let snap = driver.snapshot();
            let mut noise = ChaCha8Rng::seed_from_u64(config.raw().seed);
            noise.set_stream(k as u64);
            mean.fill(0.0);
            m2.fill(0.0);
            for p in 1..=paths {
                driver.restore(&snap);
                let drawn = match config.raw().knowledge {
                    Knowledge::Run => None,
                    Knowledge::Participant => Some(self.population.draw_run(habits, &mut noise)),
                    Knowledge::Population => {
                        let p = self.population.draw_participant(&mut noise);
                        Some(self.population.draw_run(&p, &mut noise))
                    }
                };
                if let Some(t) = drawn {
                    driver.retune(&t.check()?);
                }
                let mut next = 0;
                for s in 1..=h_max {
                    driver.step(&mut noise);
                    while next < horizons.len() && horizons[next] == s {
                        let v = driver.v();
                        let d = v - mean[next];
                        mean[next] += d / p as f64;
                        m2[next] += d * (v - mean[next]);
                        next += 1;
                    }
                }
            }
            driver.restore(&snap);
            out.mean_mps.extend_from_slice(&mean);
            out.var
                .extend(m2.iter().map(|m| m.max(0.0) / (paths - 1) as f64));
        }
        Ok(out)
    }
}

/// Origins strictly ascending within the run, horizons strictly ascending from 1.
fn check_steps(run: &Run, origins: &[usize], horizons: &[usize]) -> Result<(), DatasetError> {
    let bad = |field: &str, value: usize, reason: &'static str| DatasetError::Config {
        field: format!("oracle.{field}"),
        value: value as f64,
        reason,
    };
    if horizons.is_empty() {
        return Err(bad("horizons", 0, "must not be empty"));
    }
    if horizons[0] == 0 {
        return Err(bad("horizons", 0, "must be ≥ 1 step"));
    }
    if let Some(w) = horizons.windows(2).find(|w| w[1] <= w[0]) {
        return Err(bad("horizons", w[1], "must be strictly ascending"));
    }
    if let Some(w) = origins.windows(2).find(|w| w[1] <= w[0]) {
        return Err(bad("origins", w[1], "must be strictly ascending"));
    }
    if let Some(&k) = origins.last()
        && k + 1 >= run.len()
    {
        return Err(bad("origins", k, "must lie before the run's last sample"));
    }
    Ok(())
}
