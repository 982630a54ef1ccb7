//! The knot refinement: CMA-ES over one speed scale per section between stop lines
//! ([`crate::knots::scale_sections`]) on the models' energy statistic, from the best plan.

use energy::RoadLoad;
use traces::Route;

use super::{DesignRaw, Prediction, predict};
use crate::{AdvisoryError, AdvisoryParams, DriverModel, Plan};

/// Cost of a refinement point that is not admissible, J, plus its violations (below): above
/// any drive's energy, so that every admissible point beats every inadmissible one.
const INFEASIBLE_J: f64 = 1e12;

/// The knot refinement: CMA-ES over one speed scale per section of `base`
/// ([`crate::knots::scale_sections`]) on the models' energy statistic, an inadmissible point
/// costing [`INFEASIBLE_J`] plus its violations (so the search is led back to admissible
/// points: red crossings and unfinished drives first, then seconds over the budget). Starts
/// at the identity (the base plan). Returns the best genome, its plan and prediction (`None`
/// when no point but the base was valid).
#[allow(clippy::too_many_arguments)]
pub(super) fn refine<D>(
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
