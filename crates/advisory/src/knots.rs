//! Knot-level design variables: a plan's knot speeds scaled section by section (a section is
//! the road between two consecutive stop lines — the start, stop signs, lights, the end), the
//! limits and the comfort bounds then enforced again, and the result evaluated as a plan.
//!
//! The human-aware design's refinement ([`crate::human_aware`], `refine_evaluations`)
//! searches these scales with CMA-ES (`calibrate`) and the driver models in the loop.

use energy::RoadLoad;
use traces::{Phase, Route};

use crate::plan::{Vehicle, evaluate};
use crate::stages::Stages;
use crate::{AdvisoryError, AdvisoryParams, Plan};

/// The sections' ends: every stop line (signs and lights) in order, then the route's end, m.
/// Section `j` is `(ends[j − 1], ends[j]]` (the first starts at 0).
pub fn section_ends(route: &Route) -> Vec<f64> {
    let mut ends: Vec<f64> = route.stops().iter().map(|s| s.x_m).collect();
    ends.push(route.length_m());
    ends.sort_by(f64::total_cmp);
    ends.dedup();
    ends
}

/// `base`'s knot speeds multiplied by `scales[j]` in section `j` ([`section_ends`]; a knot on
/// a line takes the scale of the section it ends), capped at the limits of the segments on
/// either side, then the comfort bounds of `params` enforced by a forward pass (acceleration)
/// and a backward pass (deceleration) that only lower speeds. Zeros (the start, stops) stay
/// zero. The plan is evaluated by the makers' evaluator (perfect following); a plan that
/// would make a perfect follower cross a light on yellow or red is refused
/// ([`AdvisoryError::Infeasible`] naming the light). `base` must have been made on `route`
/// with `params`' grid (`dx_m`), as every plan of this crate is.
pub fn scale_sections(
    route: &Route,
    vehicle: &RoadLoad,
    params: &AdvisoryParams,
    base: &Plan,
    scales: &[f64],
) -> Result<Plan, AdvisoryError> {
    let ends = section_ends(route);
    if scales.len() != ends.len() {
        return Err(AdvisoryError::Param {
            field: "scales",
            value: scales.len() as f64,
            reason: "must hold one scale per section (stop lines + 1)",
        });
    }
    if let Some(&bad) = scales
        .iter()
        .find(|s| !(s.is_finite() && **s > 0.0 && **s <= 4.0))
    {
        return Err(AdvisoryError::Param {
            field: "scales",
            value: bad,
            reason: "each scale must be finite, in (0, 4]",
        });
    }
    let st = Stages::build(route, params)?;
    let x = base.advisory.knots();
    let v0 = base.advisory.speeds();
    if st.x.len() != x.len() || st.x.iter().zip(x).any(|(a, b)| (a - b).abs() > 1e-9) {
        return Err(AdvisoryError::Param {
            field: "base",
            value: x.len() as f64,
            reason: "the base plan's knots are not the stages of this route and dx_m",
        });
    }
    let n = x.len();
    let mut v: Vec<f64> = (0..n)
        .map(|k| {
            if v0[k] <= 0.0 {
                return 0.0;
            }
            let j = ends
                .partition_point(|&e| e < x[k] - 1e-9)
                .min(ends.len() - 1);
            let left = if k > 0 { st.cap[k - 1] } else { f64::INFINITY };
            let right = if k + 1 < n { st.cap[k] } else { f64::INFINITY };
            (v0[k] * scales[j]).min(left).min(right)
        })
        .collect();
    let (a, b) = (params.accel_mps2(), params.decel_mps2());
    for k in 1..n {
        let dx = x[k] - x[k - 1];
        v[k] = v[k].min((v[k - 1] * v[k - 1] + 2.0 * a * dx).sqrt());
    }
    for k in (0..n - 1).rev() {
        let dx = x[k + 1] - x[k];
        v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * b * dx).sqrt());
    }
    // Lowering a speed next to a zero could leave two zeros in a row only where the base had
    // a zero: the passes never lower a positive speed to 0 (the bounds are > 0 for dx > 0).
    let plan = evaluate(
        route,
        &st,
        &Vehicle::new(vehicle),
        params,
        v,
        base.time_price_j_per_s,
    )?;
    if let Some(c) = plan.crossings.iter().find(|c| c.phase != Phase::Green) {
        return Err(AdvisoryError::Infeasible {
            what: format!("signals[{}]", c.signal),
            x_m: c.x_m,
            reason: "the scaled profile reaches the light on yellow or red",
        });
    }
    Ok(plan)
}
