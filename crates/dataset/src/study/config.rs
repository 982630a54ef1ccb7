//! Study configuration: population distributions of the driver traits, study size, sample step
//! and outlier rules, in a raw (file) form and a checked form.
//!
//! Every trait is drawn once per participant from a truncated distribution, then perturbed per
//! run by a small normal deviation (the participant's habit persists, each drive differs a bit).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::driver::{DriverTraits, N_TRAITS, TRAIT_DOMAINS};
use super::outliers::{OutlierRules, OutlierRulesRaw};
use crate::DatasetError;

/// Draws beyond `[min, max]` are redrawn this many times before the draw is clamped, so that a
/// badly placed distribution still yields a value (deterministically).
const MAX_REDRAWS: usize = 64;

/// A participant-level distribution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
pub enum Dist {
    /// Normal with mean and standard deviation.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (≥ 0).
        sd: f64,
    },
    /// Log-normal: `median · exp(sigma · z)`, `z` standard normal.
    LogNormal {
        /// Median (> 0).
        median: f64,
        /// Standard deviation of the logarithm (≥ 0).
        sigma: f64,
    },
    /// Uniform on `[low, high]`.
    Uniform {
        /// Lower end.
        low: f64,
        /// Upper end (≥ low).
        high: f64,
    },
}

impl Dist {
    fn sample(&self, rng: &mut impl Rng) -> f64 {
        match *self {
            Self::Normal { mean, sd } => {
                let z: f64 = StandardNormal.sample(rng);
                mean + sd * z
            }
            Self::LogNormal { median, sigma } => {
                let z: f64 = StandardNormal.sample(rng);
                median * (sigma * z).exp()
            }
            Self::Uniform { low, high } => low + (high - low) * rng.random::<f64>(),
        }
    }

    /// Validates the parameters; errors name `{field}.participant.<name>`.
    fn validate(&self, field: &str) -> Result<(), DatasetError> {
        let bad = |name: &str, value: f64, reason: &'static str| DatasetError::Config {
            field: format!("{field}.participant.{name}"),
            value,
            reason,
        };
        let finite = |name: &str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(bad(name, value, "must be finite"))
            }
        };
        match *self {
            Self::Normal { mean, sd } => {
                finite("mean", mean)?;
                finite("sd", sd)?;
                if sd < 0.0 {
                    return Err(bad("sd", sd, "must be ≥ 0"));
                }
            }
            Self::LogNormal { median, sigma } => {
                finite("median", median)?;
                finite("sigma", sigma)?;
                if median <= 0.0 {
                    return Err(bad("median", median, "must be > 0"));
                }
                if sigma < 0.0 {
                    return Err(bad("sigma", sigma, "must be ≥ 0"));
                }
            }
            Self::Uniform { low, high } => {
                finite("low", low)?;
                finite("high", high)?;
                if high < low {
                    return Err(bad("high", high, "must be ≥ low"));
                }
            }
        }
        Ok(())
    }
}

/// How one driver trait varies: a participant-level distribution truncated to `[min, max]`,
/// plus a run-level normal deviation of standard deviation `run_sd` (same unit), clamped to the
/// same bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraitSpec {
    /// Participant-level distribution.
    pub participant: Dist,
    /// Lowest allowed value.
    pub min: f64,
    /// Highest allowed value.
    pub max: f64,
    /// Standard deviation of the run-to-run deviation around the participant's value.
    #[serde(default)]
    pub run_sd: f64,
}

impl TraitSpec {
    const fn normal(mean: f64, sd: f64, min: f64, max: f64, run_sd: f64) -> Self {
        Self {
            participant: Dist::Normal { mean, sd },
            min,
            max,
            run_sd,
        }
    }

    const fn log_normal(median: f64, sigma: f64, min: f64, max: f64, run_sd: f64) -> Self {
        Self {
            participant: Dist::LogNormal { median, sigma },
            min,
            max,
            run_sd,
        }
    }

    const fn uniform(low: f64, high: f64, run_sd: f64) -> Self {
        Self {
            participant: Dist::Uniform { low, high },
            min: low,
            max: high,
            run_sd,
        }
    }

    /// Participant-level draw: redrawn while outside `[min, max]`, clamped as a last resort.
    pub(crate) fn draw_participant(&self, rng: &mut impl Rng) -> f64 {
        let mut v = self.participant.sample(rng);
        for _ in 0..MAX_REDRAWS {
            if (self.min..=self.max).contains(&v) {
                return v;
            }
            v = self.participant.sample(rng);
        }
        v.clamp(self.min, self.max)
    }

    /// Run-level value around the participant's.
    pub(crate) fn draw_run(&self, participant: f64, rng: &mut impl Rng) -> f64 {
        let z: f64 = StandardNormal.sample(rng);
        (participant + self.run_sd * z).clamp(self.min, self.max)
    }

    /// Validates the distribution, the bounds (inside the trait's physical `domain`) and the
    /// run-level deviation; errors name `{field}.<name>`.
    fn validate(&self, field: &str, domain: (f64, f64)) -> Result<(), DatasetError> {
        self.participant.validate(field)?;
        let bad = |name: &str, value: f64, reason: &'static str| DatasetError::Config {
            field: format!("{field}.{name}"),
            value,
            reason,
        };
        for (name, v) in [("min", self.min), ("max", self.max)] {
            if !v.is_finite() || v < domain.0 || v > domain.1 {
                return Err(bad(name, v, "outside the physical range of this trait"));
            }
        }
        if self.max < self.min {
            return Err(bad("max", self.max, "must be ≥ min"));
        }
        if !self.run_sd.is_finite() || self.run_sd < 0.0 {
            return Err(bad("run_sd", self.run_sd, "must be finite and ≥ 0"));
        }
        Ok(())
    }
}

/// Population distributions of every driver trait (see `docs/virtual-study.md` for the
/// equations each one enters). Raw form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PopulationRaw {
    /// Perception and reaction delay τ, s.
    pub reaction_s: TraitSpec,
    /// Preview time T_p: the driver reads the advisory `d0 + T_p·v` ahead, s.
    pub preview_s: TraitSpec,
    /// Preview distance at standstill d0, m.
    pub preview_min_m: TraitSpec,
    /// Accelerator gain K_a: demanded acceleration per m/s of speed deficit, 1/s.
    pub gain_accel_per_s: TraitSpec,
    /// Brake gain K_b: demanded deceleration per m/s of speed excess, 1/s.
    pub gain_brake_per_s: TraitSpec,
    /// Largest acceleration the driver asks for while following, m/s².
    pub accel_max_mps2: TraitSpec,
    /// Largest deceleration the driver asks for while following, m/s².
    pub brake_max_mps2: TraitSpec,
    /// Aggressiveness ζ: a common factor on the acceleration and braking limits and on the
    /// braking onset for stops (1 = typical).
    pub aggressiveness: TraitSpec,
    /// Time constant T_lag of the first-order pedal/powertrain lag, s.
    pub pedal_lag_s: TraitSpec,
    /// Habitual offset θ over (+) or under (−) the advisory, m/s.
    pub offset_mps: TraitSpec,
    /// Stationary standard deviation σ_η of the attention noise on the aimed speed, m/s.
    pub attention_sd_mps: TraitSpec,
    /// Correlation time T_η of the attention noise, s.
    pub attention_tau_s: TraitSpec,
    /// Time constant T_s of each of the three smoothing stages of the attention noise
    /// (attention drifts, it does not jump), s.
    pub attention_smooth_s: TraitSpec,
    /// Brake-pedal over-response s_b (stiff pedal): braking beyond coasting comes out this many
    /// times stronger than meant (≥ 1).
    pub brake_stiffness: TraitSpec,
    /// Braking onset for a stop: the driver starts braking for a stop line once the constant
    /// deceleration needed to stop there reaches this, m/s² (before ζ).
    pub stop_decel_mps2: TraitSpec,
    /// Speed kept through a stop sign by a rolling stopper, m/s.
    pub rolling_speed_mps: TraitSpec,
    /// Probability that a participant comes to a complete stop at stop signs (otherwise they
    /// roll through at their rolling speed).
    pub full_stop_prob: f64,
    /// Distance before the stop line at which the driver means to stop, m.
    pub stop_gap_m: TraitSpec,
    /// Dwell of a complete stop at a stop sign, s.
    pub dwell_s: TraitSpec,
}

impl Default for PopulationRaw {
    fn default() -> Self {
        Self {
            reaction_s: TraitSpec::log_normal(0.9, 0.25, 0.5, 1.5, 0.05),
            preview_s: TraitSpec::normal(2.0, 0.5, 0.8, 3.5, 0.15),
            preview_min_m: TraitSpec::uniform(3.0, 8.0, 0.3),
            gain_accel_per_s: TraitSpec::log_normal(0.45, 0.3, 0.2, 1.0, 0.03),
            gain_brake_per_s: TraitSpec::log_normal(0.55, 0.3, 0.25, 1.2, 0.03),
            accel_max_mps2: TraitSpec::normal(2.0, 0.3, 1.2, 3.0, 0.08),
            brake_max_mps2: TraitSpec::normal(2.5, 0.4, 1.5, 3.5, 0.1),
            aggressiveness: TraitSpec::log_normal(1.0, 0.15, 0.7, 1.4, 0.03),
            pedal_lag_s: TraitSpec::log_normal(0.5, 0.3, 0.25, 1.2, 0.03),
            offset_mps: TraitSpec::normal(0.3, 0.85, -2.0, 2.0, 0.25),
            attention_sd_mps: TraitSpec::log_normal(1.6, 0.25, 0.6, 3.0, 0.1),
            attention_tau_s: TraitSpec::log_normal(6.0, 0.3, 3.0, 15.0, 0.3),
            attention_smooth_s: TraitSpec::log_normal(5.5, 0.25, 2.5, 10.0, 0.2),
            brake_stiffness: TraitSpec::normal(1.3, 0.15, 1.0, 1.8, 0.03),
            stop_decel_mps2: TraitSpec::normal(2.0, 0.4, 1.2, 3.2, 0.1),
            rolling_speed_mps: TraitSpec::log_normal(1.6, 0.45, 0.5, 4.0, 0.2),
            full_stop_prob: 0.25,
            stop_gap_m: TraitSpec::uniform(0.5, 4.0, 0.3),
            dwell_s: TraitSpec::uniform(0.5, 2.5, 0.2),
        }
    }
}

impl PopulationRaw {
    /// The specs with their field names and physical ranges, in draw order
    /// ([`DriverTraits::to_array`] order).
    fn specs(&self) -> [(&'static str, &TraitSpec, (f64, f64)); N_TRAITS] {
        let s = [
            &self.reaction_s,
            &self.preview_s,
            &self.preview_min_m,
            &self.gain_accel_per_s,
            &self.gain_brake_per_s,
            &self.accel_max_mps2,
            &self.brake_max_mps2,
            &self.aggressiveness,
            &self.pedal_lag_s,
            &self.offset_mps,
            &self.attention_sd_mps,
            &self.attention_tau_s,
            &self.attention_smooth_s,
            &self.brake_stiffness,
            &self.stop_decel_mps2,
            &self.rolling_speed_mps,
            &self.stop_gap_m,
            &self.dwell_s,
        ];
        std::array::from_fn(|i| (TRAIT_DOMAINS[i].0, s[i], TRAIT_DOMAINS[i].1))
    }

    /// Checks every distribution and bound.
    pub fn check(&self) -> Result<Population, DatasetError> {
        for (name, spec, domain) in self.specs() {
            spec.validate(&format!("population.{name}"), domain)?;
        }
        if !(0.0..=1.0).contains(&self.full_stop_prob) {
            return Err(DatasetError::Config {
                field: "population.full_stop_prob".into(),
                value: self.full_stop_prob,
                reason: "must lie in [0, 1]",
            });
        }
        Ok(Population { raw: self.clone() })
    }
}

/// Checked population distributions (the default is the checked default raw form).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Population {
    raw: PopulationRaw,
}

impl Population {
    /// The distributions.
    pub fn raw(&self) -> &PopulationRaw {
        &self.raw
    }

    /// One participant's habitual traits.
    pub fn draw_participant(&self, rng: &mut impl Rng) -> DriverTraits {
        let mut v = [0.0; N_TRAITS];
        for (slot, (_, spec, _)) in v.iter_mut().zip(self.raw.specs()) {
            *slot = spec.draw_participant(rng);
        }
        let full_stop = rng.random::<f64>() < self.raw.full_stop_prob;
        DriverTraits::from_array(v, full_stop)
    }

    /// The traits of one run of a participant: small run-level deviations around the habits.
    pub fn draw_run(&self, participant: &DriverTraits, rng: &mut impl Rng) -> DriverTraits {
        let p = participant.to_array();
        let mut v = [0.0; N_TRAITS];
        for ((slot, &pv), (_, spec, _)) in v.iter_mut().zip(&p).zip(self.raw.specs()) {
            *slot = spec.draw_run(pv, rng);
        }
        DriverTraits::from_array(v, participant.full_stop)
    }
}

/// Study size, sample step, population and outlier handling. Raw (file) form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudyConfigRaw {
    /// Number of participants (paper: 36).
    pub participants: usize,
    /// Drives per participant, each with a different advisory (paper: 2).
    pub runs_per_participant: usize,
    /// Simulation and recording step, s (10 Hz: 0.1).
    pub dt_s: f64,
    /// Number of raw runs spoiled on purpose (sensor dropout, frozen logger, abandoned drive),
    /// which the outlier rule must then remove (default 1: 72 raw runs, 71 kept).
    pub bad_runs: usize,
    /// A drive that has not reached the end of the route after this long is an error, s.
    pub max_duration_s: f64,
    /// Population distributions of the driver traits.
    pub population: PopulationRaw,
    /// Outlier detection rule.
    pub outliers: OutlierRulesRaw,
}

impl Default for StudyConfigRaw {
    fn default() -> Self {
        Self {
            participants: 36,
            runs_per_participant: 2,
            dt_s: 0.1,
            bad_runs: 1,
            max_duration_s: 1800.0,
            population: PopulationRaw::default(),
            outliers: OutlierRulesRaw::default(),
        }
    }
}

impl StudyConfigRaw {
    /// Checks the configuration.
    pub fn check(&self) -> Result<StudyConfig, DatasetError> {
        let bad = |field: &str, value: f64, reason: &'static str| DatasetError::Config {
            field: field.into(),
            value,
            reason,
        };
        if self.participants == 0 {
            return Err(bad("participants", 0.0, "must be ≥ 1"));
        }
        if self.runs_per_participant == 0 {
            return Err(bad("runs_per_participant", 0.0, "must be ≥ 1"));
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0 && self.dt_s <= 1.0) {
            return Err(bad("dt_s", self.dt_s, "must lie in (0, 1] s"));
        }
        let total = self.participants.saturating_mul(self.runs_per_participant);
        if self.bad_runs > total {
            return Err(bad(
                "bad_runs",
                self.bad_runs as f64,
                "must not exceed participants × runs_per_participant",
            ));
        }
        if !(self.max_duration_s.is_finite() && self.max_duration_s >= 60.0) {
            return Err(bad("max_duration_s", self.max_duration_s, "must be ≥ 60 s"));
        }
        Ok(StudyConfig {
            participants: self.participants,
            runs_per_participant: self.runs_per_participant,
            dt_s: self.dt_s,
            bad_runs: self.bad_runs,
            max_duration_s: self.max_duration_s,
            population: self.population.check()?,
            outliers: self.outliers.check()?,
        })
    }
}

/// A checked study configuration: what [`super::generate`] accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyConfig {
    participants: usize,
    runs_per_participant: usize,
    dt_s: f64,
    bad_runs: usize,
    max_duration_s: f64,
    population: Population,
    outliers: OutlierRules,
}

impl Default for StudyConfig {
    /// The paper's study: 36 participants × 2 runs at 10 Hz, one planted bad run.
    fn default() -> Self {
        let raw = StudyConfigRaw::default();
        Self {
            participants: raw.participants,
            runs_per_participant: raw.runs_per_participant,
            dt_s: raw.dt_s,
            bad_runs: raw.bad_runs,
            max_duration_s: raw.max_duration_s,
            population: Population::default(),
            outliers: OutlierRules::default(),
        }
    }
}

impl StudyConfig {
    /// Number of participants.
    pub fn participants(&self) -> usize {
        self.participants
    }

    /// Drives per participant.
    pub fn runs_per_participant(&self) -> usize {
        self.runs_per_participant
    }

    /// Sample step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Number of planted bad runs.
    pub fn bad_runs(&self) -> usize {
        self.bad_runs
    }

    /// Longest allowed drive, s.
    pub fn max_duration_s(&self) -> f64 {
        self.max_duration_s
    }

    /// Population distributions.
    pub fn population(&self) -> &Population {
        &self.population
    }

    /// Outlier rule.
    pub fn outliers(&self) -> &OutlierRules {
        &self.outliers
    }

    /// The raw form, for writing next to generated data.
    pub fn to_raw(&self) -> StudyConfigRaw {
        StudyConfigRaw {
            participants: self.participants,
            runs_per_participant: self.runs_per_participant,
            dt_s: self.dt_s,
            bad_runs: self.bad_runs,
            max_duration_s: self.max_duration_s,
            population: self.population.raw().clone(),
            outliers: *self.outliers.raw(),
        }
    }
}
