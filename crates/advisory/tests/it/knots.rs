//! The widened design: per-light delays in the DP (`eco_at_price_timed`), the timing rounds,
//! the knot refinement (`knots::scale_sections` searched by CMA-ES), the light passages, and
//! every bad input of them an error naming it.

use crate::common::*;
use advisory::human::{green_slack_s, light_delays, passages};
use advisory::knots::{scale_sections, section_ends};
use advisory::{
    AdvisoryError, AdvisoryParams, DesignRaw, PerfectFollower, eco, eco_at_price,
    eco_at_price_timed, follow, human_aware,
};
use traces::Phase;

/// A design that only refines: one shape, no bisection beyond the bracket, the refinement on.
fn refine_only(evaluations: usize, range: f64) -> advisory::Design {
    DesignRaw {
        accel_mps2: vec![1.5],
        decel_mps2: vec![2.0],
        green_margin_s: vec![0.0],
        bisection_steps: 0,
        refine_evaluations: evaluations,
        refine_range: range,
        ..DesignRaw::default()
    }
    .check()
    .unwrap()
}

#[test]
fn zero_shifts_are_the_eco_plan_bit_for_bit() {
    let route = default_route();
    let p = AdvisoryParams::default();
    let veh = bolt();
    let a = eco_at_price(&route, &veh, &p, 3000.0).unwrap();
    let b = eco_at_price_timed(&route, &veh, &p, 3000.0, &[0.0; 3]).unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_shift_puts_the_delayed_arrival_inside_green() {
    // Drivers 12 s behind the plan at every light: with a 3 s margin the timed plan crosses
    // each light moving only where the light is green at the plan's time and from 9 s to
    // 15 s after it; the perfect follower still crosses on green.
    let route = default_route();
    let p = advisory::AdvisoryParamsRaw {
        green_margin_s: 3.0,
        ..Default::default()
    }
    .check()
    .unwrap();
    let veh = bolt();
    let plan = eco_at_price_timed(&route, &veh, &p, 3000.0, &[12.0; 3]).unwrap();
    for c in &plan.crossings {
        assert_eq!(c.phase, Phase::Green);
        if c.v_mps > 0.0 {
            let sig = &route.signals()[c.signal];
            for k in 0..=12 {
                let t = c.t_s + 9.0 + 0.5 * k as f64;
                assert_eq!(sig.phase_at(t), Phase::Green, "light {} at {t}", c.signal);
            }
        }
    }
}

#[test]
fn passages_and_slack_of_a_perfect_follower_match_the_plan() {
    let route = default_route();
    let veh = bolt();
    let plan = eco(&route, &veh, &AdvisoryParams::default(), 600.0).unwrap();
    let run = follow(&route, &plan.advisory, 0.1).unwrap();
    let ps = passages(&run, &route);
    assert_eq!(ps.len(), 3);
    // Where neither the plan nor the follower stops (the follower waits at a 0 knot just
    // before a line, which a plan may advise and cross on the next green at once).
    let moving: Vec<_> = ps
        .iter()
        .zip(&plan.crossings)
        .filter(|(p, c)| c.v_mps > 0.0 && !p.stopped)
        .collect();
    // Up to the first such stop the follower is the plan: compare the first light.
    assert!(!moving.is_empty());
    for (p, c) in moving.into_iter().take(1) {
        let t = p.t_s.unwrap();
        // The follower's 0.1 s step: its crossing within a step of the plan's.
        assert!(
            (t - c.t_s).abs() < 0.15,
            "light {}: {t} vs {}",
            c.signal,
            c.t_s
        );
        assert!(p.slack_s >= 0.0);
    }
    // The delays of a perfect follower behind its own plan: within a step where it moves.
    let delays = light_delays(&route, &plan, &[PerfectFollower::default()], None).unwrap();
    assert!(delays[0].abs() < 0.15, "{delays:?}");
    // Slack: 30 s green from 0 in a 60 s cycle.
    let sig = route.signals()[0];
    assert_eq!(sig.offset_s, 0.0);
    assert!((green_slack_s(&sig, 10.0) - 10.0).abs() < 1e-9);
    assert!((green_slack_s(&sig, 25.0) - 5.0).abs() < 1e-9);
    assert!((green_slack_s(&sig, 32.0) + 2.0).abs() < 1e-9);
    assert!((green_slack_s(&sig, 58.0) + 2.0).abs() < 1e-9);
}

#[test]
fn identity_scales_are_the_base_plan() {
    let route = default_route();
    let p = AdvisoryParams::default();
    let veh = fusion();
    let base = eco(&route, &veh, &p, 600.0).unwrap();
    let n = section_ends(&route).len();
    // Two signs, three lights, the end.
    assert_eq!(n, 6);
    let same = scale_sections(&route, &veh, &p, &base, &vec![1.0; n]).unwrap();
    assert_eq!(same.advisory, base.advisory);
    assert!((same.energy_j - base.energy_j).abs() <= 1e-9 * base.energy_j);
    // Scaling up is capped at the limits and the comfort bounds still hold.
    let fast = scale_sections(&route, &veh, &p, &base, &vec![1.3; n]);
    if let Ok(plan) = fast {
        assert_bounds(&route, &plan, &p);
    }
}

#[test]
fn the_refinement_finds_the_known_optimum_cruise() {
    // One 25 m/s zone of 20 km, no stops: the base is the limit-speed eco plan (λ high), the
    // budget that of cruising at 22 m/s. Above the preferred speed energy rises with speed,
    // so the optimum under a binding budget is the slowest cruise meeting it: the refinement
    // (one section) must scale the base's 25 m/s down to the speed that just meets the budget.
    let length = 20_000.0;
    let route = road(length, 25.0, &[], vec![]);
    let p = AdvisoryParams::default();
    let veh = bolt();
    let base = eco_at_price(&route, &veh, &p, 1e6).unwrap();
    let budget = length / 22.0 + 22.0 / (2.0 * 1.5);
    // The design's grid alone (λ search) meets the budget with a DP cruise on the 0.5 m/s
    // grid; the refinement's scale is continuous. Compare against the follower of a plan
    // cruising at exactly the budget's speed.
    let ha = human_aware(
        &route,
        &veh,
        &p,
        &[PerfectFollower::default()],
        budget,
        &refine_only(200, 0.3),
    )
    .unwrap();
    assert!(ha.prediction.time_s <= budget, "{}", ha.prediction.time_s);
    // Within 0.2 % of the budget: the budget binds at the optimum.
    assert!(
        ha.prediction.time_s >= 0.998 * budget,
        "{} vs {budget}",
        ha.prediction.time_s
    );
    // The cruise the refinement settles at is the budget's 22 m/s (within 0.3 m/s: the
    // scaled launch is not exactly the 1.5 m/s² the budget assumes).
    let mid: Vec<f64> = ha
        .plan
        .advisory
        .knots()
        .iter()
        .zip(ha.plan.advisory.speeds())
        .filter(|(x, _)| **x > 0.3 * length && **x < 0.7 * length)
        .map(|(_, v)| *v)
        .collect();
    let cruise = mid.iter().sum::<f64>() / mid.len() as f64;
    assert!((cruise - 22.0).abs() < 0.3, "cruise {cruise}");
    // The refinement improved on the grid (λ search on the 0.5 m/s speed grid) and on the
    // base it could have started from.
    assert!(!ha.scales.is_empty());
    let grid_best = ha
        .candidates
        .iter()
        .filter(|c| c.admissible && c.round == 0)
        .map(|c| c.energy_j)
        .fold(f64::INFINITY, f64::min);
    assert!(ha.prediction.energy_j < grid_best);
    assert!(ha.prediction.energy_j < base.energy_j);
}

#[test]
fn bad_inputs_of_the_widened_design_name_the_field() {
    let route = default_route();
    let p = AdvisoryParams::default();
    let veh = bolt();
    for (shift, what) in [
        (vec![0.0; 2], "length"),
        (vec![0.0, f64::NAN, 0.0], "NaN"),
        (vec![0.0, 601.0, 0.0], "too large"),
    ] {
        match eco_at_price_timed(&route, &veh, &p, 1000.0, &shift) {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "shift_s", "{what}"),
            other => panic!("{what}: {other:?}"),
        }
    }
    match eco_at_price_timed(&route, &veh, &p, -1.0, &[0.0; 3]) {
        Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "time_price_j_per_s"),
        other => panic!("{other:?}"),
    }
    let base = eco_at_price(&route, &veh, &p, 3000.0).unwrap();
    for (scales, what) in [
        (vec![1.0; 5], "length"),
        (vec![1.0, 1.0, 0.0, 1.0, 1.0, 1.0], "zero"),
        (vec![1.0, 1.0, f64::INFINITY, 1.0, 1.0, 1.0], "infinite"),
    ] {
        match scale_sections(&route, &veh, &p, &base, &scales) {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "scales", "{what}"),
            other => panic!("{what}: {other:?}"),
        }
    }
    // A base made on another grid.
    let coarse = advisory::AdvisoryParamsRaw {
        dx_m: 20.0,
        ..Default::default()
    }
    .check()
    .unwrap();
    match scale_sections(&route, &veh, &coarse, &base, &[1.0; 6]) {
        Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "base"),
        other => panic!("{other:?}"),
    }
}
