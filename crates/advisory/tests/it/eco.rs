//! The eco profile: the closed-form cruise on a plain road, stops, lights, bounds, the budget,
//! and the comparison with the limit profile on the default study route.

use crate::common;

use advisory::{AdvisoryParams, AdvisoryParamsRaw, eco, eco_at_price, limit};
use common::*;
use traces::{AdvisoryBasis, Phase};

/// Median knot speed over the middle of the road, `[0.3 L, 0.7 L]`.
fn cruise(plan: &advisory::Plan, length: f64) -> f64 {
    let mut v: Vec<f64> = plan
        .advisory
        .knots()
        .iter()
        .zip(plan.advisory.speeds())
        .filter(|(x, _)| **x >= 0.3 * length && **x <= 0.7 * length)
        .map(|(_, v)| *v)
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The speed minimising the cost per metre `F(v)/η + (P_standby + λ)/v` of a steady cruise:
/// `2C·v³ + B·v² = η·(P_standby + λ)`, solved by bisection. `F(v) = A + B·v + C·v²` is read
/// back from the model's force at 0, 1 and 2 m/s.
fn preferred_speed(rl: &energy::RoadLoad, lambda: f64) -> f64 {
    let (f0, f1, f2) = (rl.force_n(0.0), rl.force_n(1.0), rl.force_n(2.0));
    let c = 0.5 * (f2 - 2.0 * f1 + f0);
    let b = f1 - f0 - c;
    let rhs = rl.raw().drivetrain_eff * (rl.raw().standby_w + lambda);
    let (mut lo, mut hi) = (0.0, 100.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if 2.0 * c * m * m * m + b * m * m < rhs {
            lo = m
        } else {
            hi = m
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn plain_road_cruises_at_the_preferred_speed() {
    // One 25 m/s zone, 20 km, no stops: after the launch the plan cruises at the speed the
    // road load and the time price prefer, within one speed-grid step (0.5 m/s). The road is
    // long because the launch and the run-out pull the optimum of a short road lower: on 4 km
    // the Bolt at λ = 3000 J/s cruises at 14.5 m/s, not at the grid's 15.0 nearest the
    // closed-form 15.11 (0.5 J/m saved over 3.7 km does not pay the 23 % round-trip loss on
    // the extra kinetic energy).
    let length = 20_000.0;
    let route = road(length, 25.0, &[], vec![]);
    let p = AdvisoryParams::default();
    for (veh, lambda) in [(bolt(), 3000.0), (bolt(), 8000.0), (fusion(), 2000.0)] {
        let plan = eco_at_price(&route, &veh, &p, lambda).unwrap();
        let want = preferred_speed(&veh, lambda);
        let got = cruise(&plan, length);
        assert!(
            (got - want).abs() <= p.dv_mps(),
            "λ = {lambda}: cruise {got} m/s, closed form {want} m/s"
        );
        assert_eq!(plan.advisory.basis(), AdvisoryBasis::Position);
        assert_eq!(plan.advisory.speeds()[0], 0.0);
    }
}

#[test]
fn plain_road_meets_a_binding_budget_at_the_budget_speed() {
    // Budget: 15 m/s over the road plus the 5 s a launch at 1.5 m/s² costs. The Bolt prefers
    // 6–7 m/s unpriced, so the budget binds: the cruise is L/T's speed, within 0.5 m/s.
    let (length, v_budget) = (4000.0, 15.0);
    let budget = length / v_budget + v_budget / (2.0 * 1.5);
    let route = road(length, 25.0, &[], vec![]);
    let p = AdvisoryParams::default();
    let plan = eco(&route, &bolt(), &p, budget).unwrap();
    assert!(plan.time_s <= budget, "{} > {budget}", plan.time_s);
    // The grid's times jump with its speeds (15.0 or 15.5 m/s): the budget is met from
    // below within 2 %.
    assert!(
        plan.time_s >= 0.98 * budget,
        "budget not used: {}",
        plan.time_s
    );
    assert!(plan.time_price_j_per_s.unwrap() > 0.0);
    let got = cruise(&plan, length);
    assert!((got - v_budget).abs() <= 0.5, "cruise {got} m/s");
    // Unpriced, the plan is slower than the budget and cheaper.
    let free = eco_at_price(&route, &bolt(), &p, 0.0).unwrap();
    assert!(free.time_s > budget && free.energy_j < plan.energy_j);
}

/// 2 km at 15 m/s with a stop sign at 800 m and a 3 s dwell there.
fn stop_sign_road() -> (traces::Route, AdvisoryParams) {
    let route = road(2000.0, 15.0, &[800.0], vec![]);
    let p = AdvisoryParamsRaw {
        stop_dwell_s: 3.0,
        ..Default::default()
    }
    .check()
    .unwrap();
    (route, p)
}

#[test]
fn stops_at_a_stop_sign_with_its_dwell() {
    let (route, p) = stop_sign_road();
    let plan = eco(&route, &bolt(), &p, 200.0).unwrap();
    let k = plan
        .advisory
        .knots()
        .iter()
        .position(|&x| x == 800.0)
        .unwrap();
    assert_eq!(plan.advisory.speeds()[k], 0.0);
    assert!((plan.depart_s[k] - plan.arrive_s[k] - 3.0).abs() < 1e-12);
    // At rest only at the start, the sign and (when the budget leaves time to coast to a
    // stop there) the end.
    let knots = plan.advisory.knots();
    for (&x, &v) in knots.iter().zip(plan.advisory.speeds()) {
        assert!(
            v > 0.0 || x == 0.0 || x == 800.0 || x == 2000.0,
            "at rest at {x} m"
        );
    }
    assert_bounds(&route, &plan, &p);
}

#[test]
fn crosses_a_light_on_green_without_stopping() {
    // Green 20 s, yellow 3 s, red 40 s; at the limit the car would reach the line (≈ 70 s)
    // on red (green from 30 s to 50 s, then from 93 s): the plan slows early and crosses the next green moving.
    let route = road(
        1500.0,
        15.0,
        &[],
        vec![light(1000.0, 20.0, 3.0, 40.0, 30.0)],
    );
    let sig = route.signals()[0];
    let p = AdvisoryParams::default();
    let fast = limit(&route, &bolt(), &p).unwrap();
    assert!(
        fast.crossings[0].waited_s > 0.0,
        "the limit profile must stop here"
    );
    let plan = eco(&route, &bolt(), &p, fast.time_s).unwrap();
    let c = plan.crossings[0];
    assert_eq!(sig.phase_at(c.t_s), Phase::Green, "{c:?}");
    assert!(c.v_mps > 0.0 && c.waited_s == 0.0, "{c:?}");
    assert!(plan.time_s <= fast.time_s && plan.energy_j < fast.energy_j);
    assert_bounds(&route, &plan, &p);
}

#[test]
fn default_route_plans_keep_every_constraint() {
    let route = default_route();
    let p = AdvisoryParams::default();
    let plan = eco(&route, &bolt(), &p, 620.0).unwrap();
    assert_bounds(&route, &plan, &p);
    assert!(plan.time_s <= 620.0);
    assert_eq!(plan.crossings.len(), 3);
    for c in &plan.crossings {
        assert_eq!(
            route.signals()[c.signal].phase_at(c.t_s),
            Phase::Green,
            "{c:?}"
        );
    }
    for s in route.stops() {
        let k = plan
            .advisory
            .knots()
            .iter()
            .position(|&x| x == s.x_m)
            .unwrap();
        if s.kind == traces::StopKind::Sign {
            assert_eq!(plan.advisory.speeds()[k], 0.0, "stop sign at {}", s.x_m);
        }
    }
    // Knots at the DP stages: every 10 m (a few moved onto lines and zone boundaries).
    let n = plan.advisory.knots().len();
    assert!((800..=815).contains(&n), "{n} knots");
}

#[test]
fn plan_energy_is_the_road_load_energy_of_its_trace() {
    // The plan's numbers are those of perfect following: its 10 Hz trace scored by
    // `RoadLoad::store_energy_j` agrees within 0.5 % (the trace splits each segment's power
    // into 0.1 s steps), and the trace's distance is the route's.
    let route = default_route();
    let p = AdvisoryParams::default();
    for veh in [bolt(), fusion()] {
        let plan = eco(&route, &veh, &p, 620.0).unwrap();
        let (dt, v) = trace(&plan, 0.1);
        let e = veh.store_energy_j(dt, &v);
        let rel = (e - plan.energy_j) / plan.energy_j;
        assert!(
            rel.abs() < 5e-3,
            "trace {e} J, plan {} J ({rel:+.4})",
            plan.energy_j
        );
        let dist: f64 = v.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dt).sum();
        assert!((dist - route.length_m()).abs() < 2.0, "distance {dist} m");
    }
}

#[test]
fn eco_beats_the_limit_profile_on_the_default_route() {
    // The limit profile at 90 % of the limit (the fastest limit profile, at 100 %, happens to
    // meet all three greens, in a time the DP's grid can come within 1 % of but not reach).
    let route = default_route();
    let p = AdvisoryParams::default();
    let lp = AdvisoryParamsRaw {
        limit_fraction: 0.9,
        ..Default::default()
    }
    .check()
    .unwrap();
    for (name, veh, saving) in [
        ("2020-chevrolet-bolt-ev-thrml", bolt(), 0.12),
        ("2012-ford-fusion", fusion(), 0.12),
    ] {
        let reference = limit(&route, &veh, &lp).unwrap();
        let plan = eco(&route, &veh, &p, reference.time_s).unwrap();
        assert!(plan.time_s <= reference.time_s, "{name}");
        let gain = 1.0 - plan.energy_j / reference.energy_j;
        assert!(
            gain >= saving,
            "{name}: eco {:.4} kWh in {:.1} s, limit {:.4} kWh in {:.1} s ({gain:+.3})",
            plan.energy_kwh(),
            plan.time_s,
            reference.energy_kwh(),
            reference.time_s
        );
        assert!(plan.crossings.iter().all(|c| c.phase == Phase::Green));
        assert!(
            plan.crossings.iter().all(|c| c.waited_s == 0.0),
            "{name}: no wait at a light"
        );
    }
}

#[test]
fn deterministic() {
    let route = default_route();
    let p = AdvisoryParams::default();
    let a = eco(&route, &fusion(), &p, 610.0).unwrap();
    let b = eco(&route, &fusion(), &p, 610.0).unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_budget_is_met_by_the_cheapest_final_label_within_it() {
    // 2 km with a stop sign, 200 s. No time price singles out the cheapest plan within the
    // budget here: the priced optimum at the chosen plan's own price ends moving; the
    // cheapest final label within the budget coasts to rest at the end and costs less.
    let (route, p) = stop_sign_road();
    let plan = eco(&route, &bolt(), &p, 200.0).unwrap();
    let lambda = plan.time_price_j_per_s.expect("a priced plan");
    let priced = eco_at_price(&route, &bolt(), &p, lambda).unwrap();
    assert!(plan.time_s <= 200.0);
    assert_eq!(plan.advisory.speeds().last(), Some(&0.0));
    assert!(*priced.advisory.speeds().last().unwrap() > 0.0);
    assert!(
        plan.energy_j < priced.energy_j,
        "{} J against the priced optimum's {} J in {} s",
        plan.energy_j,
        priced.energy_j,
        priced.time_s
    );
}

#[test]
fn a_perfect_follower_drives_an_eco_plan_in_its_time_and_energy() {
    // The plan's numbers are the follower's: no rest short of a light's line, which the
    // follower would read as the wait for green (the DP advises a stop only at a stop sign, a
    // light's line or the end). Budgets from the fastest paper advisory's time to a loose one.
    let route = default_route();
    let p = AdvisoryParams::default();
    let stops: Vec<f64> = route.stops().iter().map(|s| s.x_m).collect();
    for (name, veh) in [("bolt", bolt()), ("fusion", fusion())] {
        for budget in [520.0, 545.0, 556.0, 562.0, 578.0, 620.0] {
            let plan = eco(&route, &veh, &p, budget).unwrap();
            let run = advisory::follow(&route, &plan.advisory, 0.1).unwrap();
            let t = *run.channels().t_s.last().unwrap();
            assert!(
                (t - plan.time_s).abs() <= 0.1 + 1e-9,
                "{name} at {budget} s: plan {} s, followed in {t} s",
                plan.time_s
            );
            let knots = plan.advisory.knots();
            for (&x, &v) in knots.iter().zip(plan.advisory.speeds()) {
                let at_stop = x == 0.0 || x == route.length_m() || stops.contains(&x);
                assert!(v > 0.0 || at_stop, "{name} at {budget} s: at rest at {x} m");
            }
        }
    }
}
