//! The backbone calibrated with the learned residual in the loop: the EDM's genes fitted by
//! the genetic algorithm to a recorded run, each candidate scored by the *hybrid's* closed-loop
//! drive rather than the EDM's alone.
//!
//! A hybrid built on an EDM fitted without the residual inherits a fit that was optimal for a
//! different model: the residual's small systematic pull then moves the drive off the
//! recording (docs/hybrid.md measures it). Fitting the genes through the hybrid lets the
//! physics absorb that pull. The GA starts from the given parameters (injected into
//! generation 0, so the result is never worse than they are under the same objective) and
//! refines them with a small budget.
//!
//! Invariants: deterministic for a seed (the GA's stream; the drives have no randomness);
//! the returned cost is the objective of the returned parameters' drive, and never above the
//! start's. A candidate whose drive ends short of the recording's last position costs `+∞`
//! (the objectives only score the span both cover), and a start that cannot be scored so is
//! an error.

use calibrate::{GaConfigRaw, Problem};
use edm::{EdmParams, SimOptions, gene_bounds};
use lstmed::Lstmed;
use serde::{Deserialize, Serialize};
use traces::{Advisory, Route, Run};

use crate::{HybridConfig, HybridError, Result};

/// What the joint calibration minimises, against the recorded run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Speed RMSE in time ([`speed_rmse_in_time`]): the EDM calibration's own objective.
    #[default]
    Time,
    /// Speed RMSE in position ([`speed_rmse_in_position`]): the speed where the drive
    /// reaches each recorded position, so one light met at another time costs less.
    Position,
}

impl Objective {
    /// This objective of `drive` against `recorded`, m/s.
    pub fn score(self, drive: &Run, recorded: &Run) -> f64 {
        match self {
            Objective::Time => speed_rmse_in_time(drive, recorded),
            Objective::Position => speed_rmse_in_position(drive, recorded),
        }
    }
}

/// The joint calibration's settings, unchecked (docs/hybrid.md has the table). Missing fields
/// take the defaults of [`Default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointFitRaw {
    /// GA population (4–1000).
    pub population: usize,
    /// Most GA generations after the first (0–1000).
    pub generations: usize,
    /// The objective.
    pub objective: Objective,
    /// Seed of the GA's stream.
    pub seed: u64,
}

impl Default for JointFitRaw {
    fn default() -> Self {
        Self {
            population: 24,
            generations: 16,
            objective: Objective::Time,
            seed: 7,
        }
    }
}

impl JointFitRaw {
    /// Checks every field.
    pub fn check(&self) -> Result<JointFit> {
        if !(4..=1000).contains(&self.population) {
            return Err(HybridError::Config {
                field: "joint.population",
                value: self.population as f64,
                reason: "must be 4–1000",
            });
        }
        if self.generations > 1000 {
            return Err(HybridError::Config {
                field: "joint.generations",
                value: self.generations as f64,
                reason: "must be 0–1000",
            });
        }
        Ok(JointFit(*self))
    }
}

/// Checked [`JointFitRaw`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFit(JointFitRaw);

impl JointFit {
    /// The fields.
    pub fn raw(&self) -> &JointFitRaw {
        &self.0
    }
}

/// What [`fit_backbone`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct JointFitResult {
    /// The backbone's parameters.
    pub params: EdmParams,
    /// Their hybrid drive's objective, m/s.
    pub cost: f64,
    /// The objective of the start parameters' hybrid drive, m/s.
    pub start_cost: f64,
    /// Hybrid drives the GA ran.
    pub evaluations: usize,
}

/// Speed RMSE of `drive` against `recorded` at the recorded samples' times, over the span
/// both cover: at each recorded time up to the drive's end, the drive's latest sample at or
/// before it (what the reproduction's protocol 3 scores). `NaN` with no common sample.
pub fn speed_rmse_in_time(drive: &Run, recorded: &Run) -> f64 {
    let (m, r) = (drive.channels(), recorded.channels());
    let Some(&t_end) = m.t_s.last() else {
        return f64::NAN;
    };
    let (mut j, mut sum, mut n) = (0, 0.0, 0usize);
    for (&t, &v_rec) in r.t_s.iter().zip(&r.v_mps) {
        if t > t_end + 1e-9 {
            break;
        }
        while j + 1 < m.t_s.len() && m.t_s[j + 1] <= t + 1e-9 {
            j += 1;
        }
        sum += (m.v_mps[j] - v_rec).powi(2);
        n += 1;
    }
    (sum / n as f64).sqrt()
}

/// Speed RMSE in position: the drive's speed where it first reaches each recorded sample's
/// position (linear between its samples, `traces::derive::speed_at_positions`) against the
/// recorded speed there, over the positions both cover. `NaN` with no common position.
pub fn speed_rmse_in_position(drive: &Run, recorded: &Run) -> f64 {
    let (m, r) = (drive.channels(), recorded.channels());
    let at = traces::derive::speed_at_positions(&m.x_m, &m.v_mps, &r.x_m);
    let sum: f64 = at.iter().zip(&r.v_mps).map(|(a, b)| (a - b).powi(2)).sum();
    (sum / at.len() as f64).sqrt()
}

struct Joint<'a> {
    model: &'a Lstmed,
    route: &'a Route,
    advisory: &'a Advisory,
    recorded: &'a Run,
    base: &'a EdmParams,
    opts: &'a SimOptions,
    cfg: &'a HybridConfig,
    objective: Objective,
    bounds: [(f64, f64); 5],
}

impl Joint<'_> {
    fn score(&self, p: &EdmParams) -> Result<f64> {
        let d = crate::drive(
            self.model,
            self.route,
            self.advisory,
            p,
            self.opts,
            self.cfg,
        )?;
        // A drive that stops short of the recording's end would be scored over the part it
        // covers only; the GA must not find that cheaper.
        let reached = d
            .run
            .channels()
            .x_m
            .last()
            .copied()
            .unwrap_or(f64::NEG_INFINITY);
        let needed = self.recorded.channels().x_m.last().copied().unwrap_or(0.0);
        if reached < needed.min(self.route.length_m()) {
            return Ok(f64::INFINITY);
        }
        Ok(self.objective.score(&d.run, self.recorded))
    }
}

impl Problem for Joint<'_> {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    fn cost(&self, genome: &[f64]) -> f64 {
        // A genome the backbone refuses, or a drive that fails, is the worst (`+∞`).
        EdmParams::from_genome(genome, self.base)
            .ok()
            .and_then(|p| self.score(&p).ok())
            .unwrap_or(f64::INFINITY)
    }
}

/// Fits the backbone's five genes (`edm::gene_bounds`) so that the hybrid's closed-loop drive
/// of `advisory` from `opts.initial` matches `recorded` under `joint`'s objective, starting
/// from `start` (its genes injected into generation 0; its other parameters kept). The GA is
/// `edm::default_ga()`'s operators with `joint`'s population, generations and seed, no stall
/// rule, the costs of a generation evaluated in parallel.
#[allow(clippy::too_many_arguments)]
pub fn fit_backbone(
    model: &Lstmed,
    route: &Route,
    advisory: &Advisory,
    recorded: &Run,
    start: &EdmParams,
    opts: &SimOptions,
    cfg: &HybridConfig,
    joint: &JointFit,
) -> Result<JointFitResult> {
    let j = joint.raw();
    let problem = Joint {
        model,
        route,
        advisory,
        recorded,
        base: start,
        opts,
        cfg,
        objective: j.objective,
        bounds: gene_bounds(),
    };
    // The start must drive and be scored: its error is the caller's to see, not a silent
    // `+∞` that every candidate would tie with.
    let start_cost = problem.score(start)?;
    if !start_cost.is_finite() {
        return Err(HybridError::StartNotScored { cost: start_cost });
    }
    let ga = GaConfigRaw {
        population: j.population,
        generations: j.generations,
        stall_generations: None,
        initial: vec![start.to_genome().to_vec()],
        parallel: true,
        ..edm::default_ga()
    }
    .check()?;
    let sol = calibrate::minimize(&problem, &ga, j.seed, &mut calibrate::Silent)?;
    let params = EdmParams::from_genome(&sol.genome, start)?;
    Ok(JointFitResult {
        params,
        cost: sol.cost,
        start_cost,
        evaluations: sol.evaluations,
    })
}
