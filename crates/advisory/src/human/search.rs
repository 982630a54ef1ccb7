//! The search over the eco DP's time price and shape terms: its records ([`Candidate`]) and
//! outcome ([`HumanAware`]), the entry point [`human_aware`] (grid, then the optional timing
//! rounds and knot refinement), and the per-shape bracketing and bisection on λ.

use energy::RoadLoad;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use traces::Route;

use super::refine::refine;
use super::{Design, DesignRaw, LAMBDA_MAX, Prediction, light_delays, predict};
use crate::{
    AdvisoryError, AdvisoryParams, AdvisoryParamsRaw, DriverModel, Plan, eco_at_price_timed,
};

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
    human_aware_from(route, vehicle, params, drivers, budget_s, design, &[])
}

/// As [`human_aware`], with `incumbents` (plans made with `params`, such as the [`crate::eco`]
/// profile at a budget) scored first, as round-0 candidates: the design is then never worse
/// for the models than the best admissible incumbent, and equal to it when no point of the
/// search beats it (ties go to the incumbent).
pub fn human_aware_from<D>(
    route: &Route,
    vehicle: &RoadLoad,
    params: &AdvisoryParams,
    drivers: &[D],
    budget_s: f64,
    design: &Design,
    incumbents: &[Plan],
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
    let mut search = Search::new(route, vehicle, drivers, budget_s, q);
    let zero = vec![0.0; route.signals().len()];
    for plan in incumbents {
        let lambda = plan.time_price_j_per_s.unwrap_or(0.0);
        search.offer(plan.clone(), params, &zero, 0, lambda)?;
    }
    let mut shapes = Vec::new();
    for &a in &d.accel_mps2 {
        for &b in &d.decel_mps2 {
            for &m in &d.green_margin_s {
                shapes.push(
                    AdvisoryParamsRaw {
                        accel_mps2: a,
                        decel_mps2: b,
                        green_margin_s: m,
                        ..*params.raw()
                    }
                    .check()?,
                );
            }
        }
    }
    // The shapes' λ searches are independent: each runs on its own record, in parallel, and
    // the records are merged in grid order, so the outcome is the sequential walk's (the
    // first error in grid order, the first best in search order).
    let searched: Vec<Result<Search<'_, D>, AdvisoryError>> = shapes
        .par_iter()
        .map(|p| {
            let mut own = search.fresh();
            own.shape(p, &zero, 0, d).map(|()| own)
        })
        .collect();
    for own in searched {
        search.merge(own?);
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
            let lambda = base.time_price_j_per_s.unwrap_or(0.0);
            if search.record(plan, &p, &shift, round, lambda, pred) {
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

impl<'a, D: DriverModel + Sync> Search<'a, D> {
    /// An empty record of a search with these models, budget and statistic.
    fn new(
        route: &'a Route,
        vehicle: &'a RoadLoad,
        drivers: &'a [D],
        budget_s: f64,
        quantile: Option<f64>,
    ) -> Self {
        Search {
            route,
            vehicle,
            drivers,
            budget_s,
            quantile,
            candidates: Vec::new(),
            best: None,
            fastest: f64::INFINITY,
        }
    }

    /// An empty record of the same search.
    fn fresh(&self) -> Search<'a, D> {
        Search::new(
            self.route,
            self.vehicle,
            self.drivers,
            self.budget_s,
            self.quantile,
        )
    }

    /// Appends a record made after this one: its candidates follow, and its best replaces
    /// this one's only if strictly cheaper (ties to the earlier point, as in one walk).
    fn merge(&mut self, later: Search<'a, D>) {
        self.candidates.extend(later.candidates);
        self.fastest = self.fastest.min(later.fastest);
        if let Some(b) = later.best
            && self.best.as_ref().is_none_or(|s| b.0 < s.0)
        {
            self.best = Some(b);
        }
    }

    /// Scores `plan` (made with `p`, `shift`, at `lambda`), records it and keeps it if it is
    /// the best admissible one so far; returns its predicted time statistic.
    fn offer(
        &mut self,
        plan: Plan,
        p: &AdvisoryParams,
        shift: &[f64],
        round: usize,
        lambda: f64,
    ) -> Result<f64, AdvisoryError> {
        let pred = predict(
            self.route,
            self.vehicle,
            &plan.advisory,
            self.drivers,
            self.quantile,
        )?;
        let t = pred.time_s;
        self.record(plan, p, shift, round, lambda, pred);
        Ok(t)
    }

    /// Records `plan` with its prediction `pred` and keeps it if it is the best admissible
    /// one so far (strictly cheaper: ties to the earlier point); returns whether it is.
    fn record(
        &mut self,
        plan: Plan,
        p: &AdvisoryParams,
        shift: &[f64],
        round: usize,
        lambda: f64,
        pred: Prediction,
    ) -> bool {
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
        let better = admissible && self.best.as_ref().is_none_or(|b| pred.energy_j < b.0);
        if better {
            self.best = Some((pred.energy_j, plan, *p, pred, shift.to_vec()));
        }
        better
    }

    /// The λ search for one shape `p` with light shifts `shift`.
    fn shape(
        &mut self,
        p: &AdvisoryParams,
        shift: &[f64],
        round: usize,
        d: &DesignRaw,
    ) -> Result<(), AdvisoryError> {
        let budget_s = self.budget_s;
        let mut try_at = |lambda: f64| -> Result<Option<f64>, AdvisoryError> {
            let plan = match eco_at_price_timed(self.route, self.vehicle, p, lambda, shift) {
                Ok(plan) => plan,
                // A shape that cannot serve the route (a margin no green window allows,
                // say) is skipped, not fatal.
                Err(AdvisoryError::Infeasible { .. }) => return Ok(None),
                Err(e) => return Err(e),
            };
            self.offer(plan, p, shift, round, lambda).map(Some)
        };
        search_lambda(
            &mut try_at,
            budget_s,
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
