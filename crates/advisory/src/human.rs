//! The human-aware design: the eco DP's time price and shape terms chosen so that the drive
//! *driver models* predict for the advisory is cheapest, rather than its perfect following.
//!
//! The advisory is an eco profile ([`crate::eco_at_price`]) with three design variables: the
//! comfort acceleration and deceleration it plans with (a lagging driver overshoots a steep
//! profile and burns energy catching up) and the margin on the lights' green windows (a driver
//! who is late by a few seconds should still meet green), plus the time price λ. For every
//! shape on the grid of [`DesignRaw`] the search finds, by bracketing and bisection, the
//! smallest λ whose predicted human travel time meets the budget; each λ tried is scored by
//! driving every model (in parallel over the current rayon pool) and scoring the drives with
//! the vehicle's road-load energy and [`traces::sanity`]. A design is admissible when every
//! model finishes, no model crosses a line on red, and the time statistic is within the budget;
//! the admissible design with the lowest energy statistic wins (ties to the first). The
//! statistic is the mean over the models or, for a robust advisory, a chosen quantile.
//!
//! Two optional searches follow the grid (both off by default; `docs/advisory.md`, "Widened
//! design variables"): *timing rounds*, which measure the models' delay behind the best plan
//! at every light ([`light_delays`]) and plan the best shape again with the lights' green
//! windows checked at the delayed time ([`crate::eco_at_price_timed`]); and a *knot
//! refinement*, CMA-ES over one speed scale per section between stop lines
//! ([`crate::knots::scale_sections`]) on the same statistic, inadmissible points penalised.
//!
//! Deterministic when the models are: the grid is walked in a fixed order, the drives are
//! collected in the order of the models and the refinement's CMA-ES is seeded, whatever the
//! thread count.

use energy::RoadLoad;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use traces::sanity::{DriveRules, drive_violations};
use traces::{Advisory, Route, Run};

use crate::{
    AdvisoryError, AdvisoryParams, AdvisoryParamsRaw, DriverModel, MAX_LIGHT_SHIFT_S, Plan,
    eco_at_price_timed,
};

/// Most values per design variable.
pub const MAX_CANDIDATES: usize = 16;
/// Most bisection steps on λ per shape.
pub const MAX_BISECTION: usize = 30;
/// Most timing rounds.
pub const MAX_TIMING_ROUNDS: usize = 10;
/// Most evaluations of the knot refinement.
pub const MAX_REFINE_EVALUATIONS: usize = 10_000;
/// Cost of a refinement point that is not admissible, J, plus its violations (below): above
/// any drive's energy, so that every admissible point beats every inadmissible one.
const INFEASIBLE_J: f64 = 1e12;
/// Highest time price tried, J/s.
const LAMBDA_MAX: f64 = 1e6;

/// The design's search space and statistic, as written. Unchecked; `Default` gives the
/// documented defaults (`docs/advisory.md`, "Human-aware design").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DesignRaw {
    /// Comfort accelerations the profile may plan with, m/s².
    pub accel_mps2: Vec<f64>,
    /// Comfort decelerations the profile may plan with, m/s² (magnitudes).
    pub decel_mps2: Vec<f64>,
    /// Margins on the lights' green windows, s.
    pub green_margin_s: Vec<f64>,
    /// The statistic over the driver models of energy and of travel time: `None` the mean,
    /// `Some(q)` the `q`-quantile (e.g. 0.8: a design for the costlier drivers).
    pub quantile: Option<f64>,
    /// Bisection steps on λ per shape, after the bracket is found.
    pub bisection_steps: usize,
    /// First time price of the bracket search, J/s (the eco plan's λ at a similar budget is a
    /// good start: the bracket is then found in a step or two).
    pub time_price_start_j_per_s: f64,
    /// Timing rounds after the grid: the models' mean delay behind the best plan at every
    /// light is measured, and the best shape is planned again with the green windows checked
    /// at the delayed time (0: the grid alone).
    pub timing_rounds: usize,
    /// Green-window margins tried in the timing rounds, s (around the delayed arrival).
    pub timed_margin_s: Vec<f64>,
    /// Evaluations of the knot refinement (CMA-ES over one speed scale per section between
    /// stop lines, from the best plan; 0: no refinement).
    pub refine_evaluations: usize,
    /// Largest relative change of a section's speeds in the refinement: scales lie in
    /// `[1 − r, 1 + r]`.
    pub refine_range: f64,
    /// Seed of the refinement's CMA-ES.
    pub refine_seed: u64,
}

impl Default for DesignRaw {
    fn default() -> Self {
        Self {
            accel_mps2: vec![0.8, 1.5],
            decel_mps2: vec![1.0, 2.0],
            green_margin_s: vec![0.0, 4.0],
            quantile: None,
            bisection_steps: 3,
            time_price_start_j_per_s: 2000.0,
            timing_rounds: 0,
            timed_margin_s: vec![4.0, 8.0],
            refine_evaluations: 0,
            refine_range: 0.15,
            refine_seed: 17,
        }
    }
}

impl DesignRaw {
    /// Checks every field; the error names the first bad one.
    pub fn check(&self) -> Result<Design, AdvisoryError> {
        let bad = |field, value, reason| {
            Err(AdvisoryError::Param {
                field,
                value,
                reason,
            })
        };
        for (field, list, lo, hi) in [
            ("design.accel_mps2", &self.accel_mps2, 0.05, 10.0),
            ("design.decel_mps2", &self.decel_mps2, 0.05, 10.0),
            ("design.green_margin_s", &self.green_margin_s, 0.0, 30.0),
            ("design.timed_margin_s", &self.timed_margin_s, 0.0, 30.0),
        ] {
            if list.is_empty() || list.len() > MAX_CANDIDATES {
                return bad(
                    field,
                    list.len() as f64,
                    "must list between 1 and 16 values",
                );
            }
            for &v in list {
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return bad(field, v, "a value outside the parameter's range");
                }
            }
        }
        if let Some(q) = self.quantile
            && !(q.is_finite() && (0.0..=1.0).contains(&q))
        {
            return bad("design.quantile", q, "must lie in [0, 1]");
        }
        let l = self.time_price_start_j_per_s;
        if !(l.is_finite() && l > 0.0 && l <= LAMBDA_MAX) {
            return bad(
                "design.time_price_start_j_per_s",
                l,
                "must lie in (0, 1e6] J/s",
            );
        }
        if self.refine_evaluations > MAX_REFINE_EVALUATIONS {
            return bad(
                "design.refine_evaluations",
                self.refine_evaluations as f64,
                "must be at most 10000",
            );
        }
        let r = self.refine_range;
        if !(r.is_finite() && r > 0.0 && r <= 0.5) {
            return bad("design.refine_range", r, "must lie in (0, 0.5]");
        }
        if self.timing_rounds > MAX_TIMING_ROUNDS {
            return bad(
                "design.timing_rounds",
                self.timing_rounds as f64,
                "must be at most 10",
            );
        }
        if self.bisection_steps > MAX_BISECTION {
            return bad(
                "design.bisection_steps",
                self.bisection_steps as f64,
                "must be at most 30",
            );
        }
        Ok(Design { raw: self.clone() })
    }
}

/// A checked [`DesignRaw`]: the only form [`human_aware`] accepts. Its default is the raw
/// default, which passes the check (a unit test says so).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Design {
    raw: DesignRaw,
}

impl Design {
    /// The fields as given.
    pub fn raw(&self) -> &DesignRaw {
        &self.raw
    }

    /// The statistic of `values` (the mean, or the design's quantile, linear between ranks).
    pub fn statistic(&self, values: &[f64]) -> f64 {
        statistic(values, self.raw.quantile)
    }
}

/// The mean of `values`, or their `q`-quantile (linear between order statistics); 0 if empty.
pub fn statistic(values: &[f64], quantile: Option<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    match quantile {
        None => values.iter().sum::<f64>() / values.len() as f64,
        Some(q) => {
            let mut v = values.to_vec();
            v.sort_by(f64::total_cmp);
            let pos = q * (v.len() - 1) as f64;
            let (i, w) = (pos.floor() as usize, pos - pos.floor());
            let j = (i + 1).min(v.len() - 1);
            v[i] + (v[j] - v[i]) * w
        }
    }
}

/// What one drive of an advisory cost and how it went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveScore {
    /// Store energy of the whole drive, J.
    pub energy_j: f64,
    /// Time the drive reaches the end of the route (interpolated within the step), s; the
    /// drive's last time if it does not.
    pub time_s: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Stop lines of lights crossed on red ([`traces::sanity`]).
    pub red_crossings: usize,
    /// Stops (coming to rest from moving) anywhere.
    pub stops: usize,
    /// Stops before a light's line ([`traces::sanity`]).
    pub light_stops: usize,
    /// Root mean square of the tracking error `v − v_ref` over the drive, m/s.
    pub err_rms_mps: f64,
    /// Whether the drive reached the end of the route.
    pub finished: bool,
}

/// Speed at or below which a drive counts as at rest (as `traces::sanity`), m/s.
const REST_MPS: f64 = 0.1;

/// Scores one drive on `route` for `vehicle`.
pub fn score(run: &Run, route: &Route, vehicle: &RoadLoad) -> DriveScore {
    let c = run.channels();
    let n = run.len();
    let length = route.length_m();
    let end = c.x_m.iter().position(|&x| x >= length);
    let time_s = match end {
        Some(0) | None => c.t_s[n - 1] - c.t_s[0],
        Some(i) => {
            let (x0, x1) = (c.x_m[i - 1], c.x_m[i]);
            let w = if x1 > x0 {
                (length - x0) / (x1 - x0)
            } else {
                1.0
            };
            c.t_s[i - 1] + w * (c.t_s[i] - c.t_s[i - 1]) - c.t_s[0]
        }
    };
    let mut stops = 0;
    for k in 1..n {
        if c.v_mps[k] <= REST_MPS && c.v_mps[k - 1] > REST_MPS {
            stops += 1;
        }
    }
    let v = drive_violations(run, route, &DriveRules::default());
    let err_rms_mps = (c.err_mps.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    DriveScore {
        energy_j: vehicle.store_energy_j(run.dt_s(), &c.v_mps),
        time_s,
        distance_m: c.x_m[n - 1] - c.x_m[0],
        red_crossings: v.red_crossings,
        stops,
        light_stops: v.light_stops,
        err_rms_mps,
        finished: end.is_some(),
    }
}

/// Every model's drive of one advisory, scored, and the statistics over them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// One per model, in the order of the models.
    pub drives: Vec<DriveScore>,
    /// The statistic of the drives' energies, J.
    pub energy_j: f64,
    /// The statistic of the drives' travel times, s.
    pub time_s: f64,
    /// Red crossings over all drives.
    pub red_crossings: usize,
    /// Drives that did not reach the end.
    pub unfinished: usize,
}

/// Drives `advisory` with every model (in parallel, collected in order) and scores the drives.
/// An error names the first model (by index) that failed.
pub fn predict<D>(
    route: &Route,
    vehicle: &RoadLoad,
    advisory: &Advisory,
    drivers: &[D],
    quantile: Option<f64>,
) -> Result<Prediction, AdvisoryError>
where
    D: DriverModel + Sync,
{
    if drivers.is_empty() {
        return Err(AdvisoryError::NoDrivers);
    }
    let drives = drivers
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            d.drive(route, advisory)
                .map(|run| score(&run, route, vehicle))
                .map_err(|e| AdvisoryError::Driver {
                    index: i,
                    message: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let e: Vec<f64> = drives.iter().map(|d| d.energy_j).collect();
    let t: Vec<f64> = drives.iter().map(|d| d.time_s).collect();
    Ok(Prediction {
        energy_j: statistic(&e, quantile),
        time_s: statistic(&t, quantile),
        red_crossings: drives.iter().map(|d| d.red_crossings).sum(),
        unfinished: drives.iter().filter(|d| !d.finished).count(),
        drives,
    })
}

/// One point of the design search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Comfort acceleration planned with, m/s².
    pub accel_mps2: f64,
    /// Comfort deceleration planned with, m/s².
    pub decel_mps2: f64,
    /// Green-window margin planned with, s.
    pub green_margin_s: f64,
    /// Time price, J/s.
    pub time_price_j_per_s: f64,
    /// The plan's perfect-following time, s.
    pub plan_time_s: f64,
    /// Predicted energy statistic, J.
    pub energy_j: f64,
    /// Predicted time statistic, s.
    pub time_s: f64,
    /// Red crossings over all the models' drives.
    pub red_crossings: usize,
    /// Whether it is admissible (finished, no red, within the budget).
    pub admissible: bool,
    /// Search round: 0 the grid, `r ≥ 1` the `r`-th timing round.
    pub round: usize,
}

/// The human-aware design's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanAware {
    /// The chosen profile (what perfect following of it predicts is in the plan).
    pub plan: Plan,
    /// The parameters it was planned with (shape terms set by the design).
    pub params: AdvisoryParams,
    /// The models' predicted drives of it.
    pub prediction: Prediction,
    /// Every point tried, in search order.
    pub candidates: Vec<Candidate>,
    /// The predicted delays at the lights the chosen plan was planned with, s (all 0 when
    /// it comes from the grid).
    pub shift_s: Vec<f64>,
    /// The sections' speed scales of the refinement when it improved the plan (empty
    /// otherwise; [`crate::knots::section_ends`]).
    pub scales: Vec<f64>,
}

/// The models' delay behind `plan` at every light: the statistic (mean or quantile) of their
/// crossing times minus the plan's, s, clamped to ±[`MAX_LIGHT_SHIFT_S`]; 0 at a light no
/// model reaches.
pub fn light_delays<D>(
    route: &Route,
    plan: &Plan,
    drivers: &[D],
    quantile: Option<f64>,
) -> Result<Vec<f64>, AdvisoryError>
where
    D: DriverModel + Sync,
{
    if drivers.is_empty() {
        return Err(AdvisoryError::NoDrivers);
    }
    let all = drivers
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            d.drive(route, &plan.advisory)
                .map(|run| passages(&run, route))
                .map_err(|e| AdvisoryError::Driver {
                    index: i,
                    message: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(plan
        .crossings
        .iter()
        .map(|c| {
            let t: Vec<f64> = all.iter().filter_map(|p| p[c.signal].t_s).collect();
            if t.is_empty() {
                0.0
            } else {
                (statistic(&t, quantile) - c.t_s).clamp(-MAX_LIGHT_SHIFT_S, MAX_LIGHT_SHIFT_S)
            }
        })
        .collect())
}

/// The advisory whose predicted drives by `drivers` have the lowest energy statistic, with a
/// time statistic at most `budget_s`, every drive finished and no red crossing (module
/// documentation). `params` gives every DP setting but the shape terms the design sets.
pub fn human_aware<D>(
    route: &Route,
    vehicle: &RoadLoad,
    params: &AdvisoryParams,
    drivers: &[D],
    budget_s: f64,
    design: &Design,
) -> Result<HumanAware, AdvisoryError>
where
    D: DriverModel + Sync,
{
    if !(budget_s.is_finite() && budget_s > 0.0) {
        return Err(AdvisoryError::Param {
            field: "budget_s",
            value: budget_s,
            reason: "must be finite and > 0",
        });
    }
    if drivers.is_empty() {
        return Err(AdvisoryError::NoDrivers);
    }
    let d = design.raw();
    let q = d.quantile;
    let mut search = Search {
        route,
        vehicle,
        drivers,
        budget_s,
        quantile: q,
        candidates: Vec::new(),
        best: None,
        fastest: f64::INFINITY,
    };
    let zero = vec![0.0; route.signals().len()];
    for &a in &d.accel_mps2 {
        for &b in &d.decel_mps2 {
            for &m in &d.green_margin_s {
                let p = AdvisoryParamsRaw {
                    accel_mps2: a,
                    decel_mps2: b,
                    green_margin_s: m,
                    ..*params.raw()
                }
                .check()?;
                search.shape(&p, &zero, 0, d)?;
            }
        }
    }
    // Timing rounds: plan the best shape again with the lights' windows where the models
    // are predicted to be (their delay measured on the best plan so far).
    for round in 1..=d.timing_rounds {
        let Some(best) = &search.best else { break };
        let (plan, p) = (best.1.clone(), best.2);
        let shift = light_delays(route, &plan, drivers, q)?;
        for &m in &d.timed_margin_s {
            let p = AdvisoryParamsRaw {
                green_margin_s: m,
                ..*p.raw()
            }
            .check()?;
            search.shape(&p, &shift, round, d)?;
        }
    }
    let mut scales = Vec::new();
    if d.refine_evaluations > 0
        && let Some(best) = &search.best
    {
        let (base, p, shift) = (best.1.clone(), best.2, best.4.clone());
        let round = d.timing_rounds + 1;
        if let Some((genome, plan, pred)) =
            refine(route, vehicle, &p, &base, drivers, budget_s, q, d)?
        {
            let admissible =
                pred.unfinished == 0 && pred.red_crossings == 0 && pred.time_s <= budget_s;
            search.candidates.push(Candidate {
                accel_mps2: p.accel_mps2(),
                decel_mps2: p.decel_mps2(),
                green_margin_s: p.green_margin_s(),
                time_price_j_per_s: base.time_price_j_per_s.unwrap_or(0.0),
                plan_time_s: plan.time_s,
                energy_j: pred.energy_j,
                time_s: pred.time_s,
                red_crossings: pred.red_crossings,
                admissible,
                round,
            });
            if admissible && search.best.as_ref().is_none_or(|b| pred.energy_j < b.0) {
                search.best = Some((pred.energy_j, plan, p, pred, shift));
                scales = genome;
            }
        }
    }
    let Some((_, plan, params, prediction, shift_s)) = search.best else {
        return Err(AdvisoryError::NoDesign {
            budget_s,
            fastest_s: search.fastest,
        });
    };
    Ok(HumanAware {
        plan,
        params,
        prediction,
        candidates: search.candidates,
        shift_s,
        scales,
    })
}

/// The knot refinement: CMA-ES over one speed scale per section of `base`
/// ([`crate::knots::scale_sections`]) on the models' energy statistic, an inadmissible point
/// costing [`INFEASIBLE_J`] plus its violations (so the search is led back to admissible
/// points: red crossings and unfinished drives first, then seconds over the budget). Starts
/// at the identity (the base plan). Returns the best genome, its plan and prediction (`None`
/// when no point but the base was valid).
#[allow(clippy::too_many_arguments)]
fn refine<D>(
    route: &Route,
    vehicle: &RoadLoad,
    p: &AdvisoryParams,
    base: &Plan,
    drivers: &[D],
    budget_s: f64,
    q: Option<f64>,
    d: &DesignRaw,
) -> Result<Option<(Vec<f64>, Plan, Prediction)>, AdvisoryError>
where
    D: DriverModel + Sync,
{
    let n = crate::knots::section_ends(route).len();
    let r = d.refine_range;
    let failure: std::sync::Mutex<Option<AdvisoryError>> = std::sync::Mutex::new(None);
    let cost = |g: &[f64]| -> f64 {
        let plan = match crate::knots::scale_sections(route, vehicle, p, base, g) {
            Ok(plan) => plan,
            Err(AdvisoryError::Infeasible { .. }) => return f64::INFINITY,
            Err(e) => {
                if let Ok(mut f) = failure.lock() {
                    f.get_or_insert(e);
                }
                return f64::INFINITY;
            }
        };
        match predict(route, vehicle, &plan.advisory, drivers, q) {
            Ok(pred) => refine_cost(&pred, budget_s),
            Err(e) => {
                if let Ok(mut f) = failure.lock() {
                    f.get_or_insert(e);
                }
                f64::INFINITY
            }
        }
    };
    let problem = calibrate::FnProblem::new(vec![(1.0 - r, 1.0 + r); n], cost);
    let config = calibrate::CmaesConfigRaw {
        sigma0: 0.3,
        max_evaluations: d.refine_evaluations,
        initial: vec![vec![1.0; n]],
        ..calibrate::CmaesConfigRaw::default()
    }
    .check()
    .map_err(|e| AdvisoryError::Optimizer(e.to_string()))?;
    let sol = calibrate::minimize_cmaes(&problem, &config, d.refine_seed, &mut calibrate::Silent)
        .map_err(|e| AdvisoryError::Optimizer(e.to_string()))?;
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    if !sol.cost.is_finite() {
        return Ok(None);
    }
    let plan = crate::knots::scale_sections(route, vehicle, p, base, &sol.genome)?;
    let pred = predict(route, vehicle, &plan.advisory, drivers, q)?;
    Ok(Some((sol.genome, plan, pred)))
}

/// The refinement's cost of a prediction: the energy statistic when admissible, else
/// [`INFEASIBLE_J`] plus 10⁹ J per red crossing or unfinished drive and 10⁶ J per second over
/// the budget.
fn refine_cost(pred: &Prediction, budget_s: f64) -> f64 {
    let bad = (pred.red_crossings + pred.unfinished) as f64;
    let over = (pred.time_s - budget_s).max(0.0);
    if bad == 0.0 && over == 0.0 {
        pred.energy_j
    } else {
        INFEASIBLE_J + 1e9 * bad + 1e6 * over + pred.energy_j
    }
}

/// The state of one design search: every point tried and the best admissible one.
struct Search<'a, D> {
    route: &'a Route,
    vehicle: &'a RoadLoad,
    drivers: &'a [D],
    budget_s: f64,
    quantile: Option<f64>,
    candidates: Vec<Candidate>,
    /// Energy statistic, plan, parameters, prediction, light shifts.
    best: Option<(f64, Plan, AdvisoryParams, Prediction, Vec<f64>)>,
    fastest: f64,
}

impl<D: DriverModel + Sync> Search<'_, D> {
    /// The λ search for one shape `p` with light shifts `shift`.
    fn shape(
        &mut self,
        p: &AdvisoryParams,
        shift: &[f64],
        round: usize,
        d: &DesignRaw,
    ) -> Result<(), AdvisoryError> {
        let mut try_at = |lambda: f64| -> Result<Option<f64>, AdvisoryError> {
            let plan = match eco_at_price_timed(self.route, self.vehicle, p, lambda, shift) {
                Ok(plan) => plan,
                // A shape that cannot serve the route (a margin no green window allows,
                // say) is skipped, not fatal.
                Err(AdvisoryError::Infeasible { .. }) => return Ok(None),
                Err(e) => return Err(e),
            };
            let pred = predict(
                self.route,
                self.vehicle,
                &plan.advisory,
                self.drivers,
                self.quantile,
            )?;
            self.fastest = self.fastest.min(pred.time_s);
            let admissible =
                pred.unfinished == 0 && pred.red_crossings == 0 && pred.time_s <= self.budget_s;
            self.candidates.push(Candidate {
                accel_mps2: p.accel_mps2(),
                decel_mps2: p.decel_mps2(),
                green_margin_s: p.green_margin_s(),
                time_price_j_per_s: lambda,
                plan_time_s: plan.time_s,
                energy_j: pred.energy_j,
                time_s: pred.time_s,
                red_crossings: pred.red_crossings,
                admissible,
                round,
            });
            let t = pred.time_s;
            if admissible && self.best.as_ref().is_none_or(|b| pred.energy_j < b.0) {
                self.best = Some((pred.energy_j, plan, *p, pred, shift.to_vec()));
            }
            Ok(Some(t))
        };
        search_lambda(
            &mut try_at,
            self.budget_s,
            d.time_price_start_j_per_s,
            d.bisection_steps,
        )
    }
}

/// λ = 0; if too slow, a bracket from `start` (×4 up while too slow, ÷4 down while fast
/// enough, down to 0), then `steps` bisections between the too-slow and the fast-enough price.
/// `try_at` returns the predicted time at a price (`None`: no plan at that price).
fn search_lambda(
    try_at: &mut impl FnMut(f64) -> Result<Option<f64>, AdvisoryError>,
    budget_s: f64,
    start: f64,
    steps: usize,
) -> Result<(), AdvisoryError> {
    let Some(t0) = try_at(0.0)? else {
        return Ok(());
    };
    if t0 <= budget_s {
        return Ok(());
    }
    let Some(t) = try_at(start)? else {
        return Ok(());
    };
    let (mut lo, mut hi) = if t <= budget_s {
        // Fast enough: down until too slow (λ = 0 is).
        let mut hi = start;
        loop {
            let down = hi / 4.0;
            if down < 1.0 {
                break (0.0, hi);
            }
            match try_at(down)? {
                Some(t) if t <= budget_s => hi = down,
                Some(_) => break (down, hi),
                None => return Ok(()),
            }
        }
    } else {
        let mut lo = start;
        loop {
            let up = lo * 4.0;
            if up > LAMBDA_MAX {
                return Ok(());
            }
            match try_at(up)? {
                Some(t) if t <= budget_s => break (lo, up),
                Some(_) => lo = up,
                None => return Ok(()),
            }
        }
    };
    for _ in 0..steps {
        let mid = 0.5 * (lo + hi);
        match try_at(mid)? {
            Some(t) if t <= budget_s => hi = mid,
            Some(_) => lo = mid,
            None => return Ok(()),
        }
    }
    Ok(())
}

/// Window before a light's line in which coming to rest counts as a stop at it, m (as
/// `traces::sanity`'s default sign window).
pub const LIGHT_STOP_WINDOW_M: f64 = 15.0;

/// How one drive passed one light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Passage {
    /// Index of the light in `Route::signals`.
    pub signal: usize,
    /// Time the line is crossed (interpolated within the step), s; `None` if never reached.
    pub t_s: Option<f64>,
    /// Whether the drive came to rest within [`LIGHT_STOP_WINDOW_M`] before the line.
    pub stopped: bool,
    /// Seconds inside the green window at the crossing: the time since green began or until
    /// it ends, whichever is less; negative outside green (how far from the nearest green), s;
    /// −∞ when the line is never reached.
    pub slack_s: f64,
}

/// Seconds inside the green window of `sig` at `t` (negative: outside, by how much).
pub fn green_slack_s(sig: &traces::Signal, t: f64) -> f64 {
    let c = sig.cycle_s();
    let tau = (t - sig.offset_s).rem_euclid(c);
    if tau < sig.green_s {
        tau.min(sig.green_s - tau)
    } else {
        -(tau - sig.green_s).min(c - tau)
    }
}

/// Every light's passage by `run` on `route`, in the order of `Route::signals`.
pub fn passages(run: &Run, route: &Route) -> Vec<Passage> {
    let c = run.channels();
    let n = run.len();
    route
        .signals()
        .iter()
        .enumerate()
        .map(|(signal, sig)| {
            let line = sig.x_m;
            let i = c.x_m.iter().position(|&x| x >= line);
            let t_s = match i {
                None => None,
                Some(0) => Some(c.t_s[0]),
                Some(i) => {
                    let (x0, x1) = (c.x_m[i - 1], c.x_m[i]);
                    let w = if x1 > x0 {
                        (line - x0) / (x1 - x0)
                    } else {
                        1.0
                    };
                    Some(c.t_s[i - 1] + w * (c.t_s[i] - c.t_s[i - 1]))
                }
            };
            let end = i.unwrap_or(n);
            let stopped = (0..end)
                .any(|j| line - c.x_m[j] <= LIGHT_STOP_WINDOW_M && c.v_mps[j] <= REST_MPS && j > 0);
            let slack_s = t_s.map_or(f64::NEG_INFINITY, |t| green_slack_s(sig, t - c.t_s[0]));
            Passage {
                signal,
                t_s: t_s.map(|t| t - c.t_s[0]),
                stopped,
                slack_s,
            }
        })
        .collect()
}
