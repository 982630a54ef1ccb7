//! The human-aware design: with a perfect follower it reduces to the eco profile (the
//! closed-form cruise), it never picks a profile a model drives through a red light, it is
//! deterministic, and every bad input is an error naming what is wrong.

use crate::common::*;
use advisory::{
    AdvisoryError, AdvisoryParams, DesignRaw, DriverModel, PerfectFollower, eco, eco_at_price,
    follow, human_aware, human_aware_from, predict,
};
use traces::{Advisory, Route, Run};

/// Median knot speed over the middle of the road, `[0.3 L, 0.7 L]`.
fn cruise(a: &Advisory, length: f64) -> f64 {
    let mut v: Vec<f64> = a
        .knots()
        .iter()
        .zip(a.speeds())
        .filter(|(x, _)| **x >= 0.3 * length && **x <= 0.7 * length)
        .map(|(_, v)| *v)
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The cruise speed minimising `F(v)/η + P_standby/v` per metre (as in `tests/eco.rs`).
fn preferred_speed(rl: &energy::RoadLoad) -> f64 {
    let (f0, f1, f2) = (rl.force_n(0.0), rl.force_n(1.0), rl.force_n(2.0));
    let c = 0.5 * (f2 - 2.0 * f1 + f0);
    let b = f1 - f0 - c;
    let rhs = rl.raw().drivetrain_eff * rl.raw().standby_w;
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

/// A driver who follows the profile exactly but starts `delay_s` late (stands still first)
/// and does not look at the lights: late at every light by the same delay.
struct Late {
    delay_s: f64,
}

impl DriverModel for Late {
    type Error = AdvisoryError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> Result<Run, AdvisoryError> {
        let run = follow(route, advisory, 0.1)?;
        let c = run.channels();
        let pad = (self.delay_s / 0.1).round() as usize;
        let mut t = Vec::with_capacity(run.len() + pad);
        let mut x = Vec::with_capacity(run.len() + pad);
        let mut v = Vec::with_capacity(run.len() + pad);
        for k in 0..run.len() + pad {
            t.push(k as f64 * 0.1);
            let i = k.saturating_sub(pad);
            x.push(if k < pad { 0.0 } else { c.x_m[i] });
            v.push(if k < pad { 0.0 } else { c.v_mps[i] });
        }
        let a = traces::derive::acceleration_from_speed(&t, &v);
        let v_ref: Vec<f64> = x.iter().map(|&x| advisory.at(0.0, x)).collect();
        let err = v.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
        let (v_limit, d_tl, phase) = traces::derive::route_channels(route, &t, &x);
        let ch = traces::Channels {
            t_s: t,
            x_m: x,
            v_mps: v,
            a_mps2: a,
            v_ref_mps: v_ref,
            v_limit_mps: v_limit,
            d_tl_m: d_tl,
            tl_phase: phase,
            err_mps: err,
        };
        let rules = traces::RunRules::default().without_min_duration();
        Ok(Run::new("late", "late", ch, &rules)?)
    }
}

/// A model that cannot drive.
struct Broken;

impl DriverModel for Broken {
    type Error = AdvisoryError;
    fn drive(&self, _: &Route, _: &Advisory) -> Result<Run, AdvisoryError> {
        Err(AdvisoryError::NoDrivers)
    }
}

/// The eco DP's own shape: the design can only choose the time price.
fn eco_shape() -> advisory::Design {
    DesignRaw {
        accel_mps2: vec![1.5],
        decel_mps2: vec![2.0],
        green_margin_s: vec![0.0],
        quantile: None,
        bisection_steps: 12,
        time_price_start_j_per_s: 2000.0,
        ..DesignRaw::default()
    }
    .check()
    .unwrap()
}

#[test]
fn one_zone_loose_budget_cruises_at_the_preferred_speed() {
    // One 25 m/s zone, 20 km, no stops, a budget no plan needs: a perfect follower's energy is
    // the plan's, so the design is the unpriced eco optimum, cruising at the speed the road
    // load prefers (closed form, within one grid step) whatever shape it picks.
    let length = 20_000.0;
    let route = road(length, 25.0, &[], vec![]);
    let p = AdvisoryParams::default();
    let veh = bolt();
    let ha = human_aware(
        &route,
        &veh,
        &p,
        &[PerfectFollower::default()],
        1e5,
        &advisory::Design::default(),
    )
    .unwrap();
    let want = preferred_speed(&veh);
    let got = cruise(&ha.plan.advisory, length);
    assert!(
        (got - want).abs() <= p.dv_mps(),
        "cruise {got}, closed form {want}"
    );
    assert_eq!(ha.plan.time_price_j_per_s, Some(0.0));
    // Perfect following of the design is what the follower drove: energies within 0.5 %.
    let rel = (ha.prediction.energy_j - ha.plan.energy_j).abs() / ha.plan.energy_j;
    assert!(rel < 5e-3, "follower vs plan: {rel}");
    // Every shape was tried once (λ = 0 met the budget): 2 × 2 × 2.
    assert_eq!(ha.candidates.len(), 8);
}

#[test]
fn one_zone_binding_budget_is_the_eco_plan_at_that_budget() {
    // 4 km, budget of 15 m/s plus a launch: the budget binds. With the eco shape and a
    // perfect follower, the design's λ search finds eco's cruise (15 m/s within a grid step)
    // and meets the budget. `eco` also picks among the DP's final labels the cheapest within
    // the budget (here it coasts to a stop at the end in the seconds the design's
    // bisections leave unused), so the search alone is within 1 % of it; with the eco plan
    // as an incumbent the design is that plan.
    let (length, v_budget) = (4000.0, 15.0);
    let budget = length / v_budget + v_budget / (2.0 * 1.5);
    let route = road(length, 25.0, &[], vec![]);
    let p = AdvisoryParams::default();
    let veh = bolt();
    let follower = [PerfectFollower::default()];
    let ha = human_aware(&route, &veh, &p, &follower, budget, &eco_shape()).unwrap();
    let e = eco(&route, &veh, &p, budget).unwrap();
    let e_follow = predict(&route, &veh, &e.advisory, &follower, None).unwrap();
    assert!(ha.prediction.time_s <= budget);
    assert!((cruise(&ha.plan.advisory, length) - v_budget).abs() <= 0.5);
    let rel = (ha.prediction.energy_j - e_follow.energy_j) / e_follow.energy_j;
    assert!(
        (0.0..1e-2).contains(&rel),
        "design {} J, eco {} J",
        ha.prediction.energy_j,
        e_follow.energy_j
    );
    let with = human_aware_from(
        &route,
        &veh,
        &p,
        &follower,
        budget,
        &eco_shape(),
        std::slice::from_ref(&e),
    )
    .unwrap();
    assert_eq!(with.plan, e);
    assert_eq!(with.prediction, e_follow);
    assert_eq!(with.candidates[0].round, 0);
    assert_eq!(with.candidates.len(), ha.candidates.len() + 1);
    assert_eq!(&with.candidates[1..], &ha.candidates[..]);
}

#[test]
fn an_incumbent_is_kept_only_while_nothing_beats_it() {
    // The limit profile as the incumbent of a loose budget on the same road: admissible, but
    // the search's cheaper plans replace it; an incumbent over the budget is recorded and
    // never chosen.
    let route = road(4000.0, 25.0, &[], vec![]);
    let p = AdvisoryParams::default();
    let veh = bolt();
    let follower = [PerfectFollower::default()];
    let fast = advisory::limit(&route, &veh, &p).unwrap();
    let loose = 2.0 * fast.time_s;
    let plain = human_aware(&route, &veh, &p, &follower, loose, &eco_shape()).unwrap();
    let with = human_aware_from(
        &route,
        &veh,
        &p,
        &follower,
        loose,
        &eco_shape(),
        std::slice::from_ref(&fast),
    )
    .unwrap();
    assert!(with.candidates[0].admissible);
    assert!(with.candidates[0].energy_j > plain.prediction.energy_j);
    assert_eq!(with.plan, plain.plan);
    let tight = 1.25 * fast.time_s;
    let slow = eco(&route, &veh, &p, loose).unwrap();
    assert!(slow.time_s > tight);
    let with = human_aware_from(&route, &veh, &p, &follower, tight, &eco_shape(), &[slow]);
    let with = with.unwrap();
    assert!(!with.candidates[0].admissible);
    assert!(with.prediction.time_s <= tight);
}

#[test]
fn a_late_driver_never_runs_a_red_with_the_design() {
    // A light at 1 km, green 20 s of a 53 s cycle. The eco plan for a perfect follower at a
    // binding budget times the light to the second; a driver 4 s late runs it on red.
    // The design, with that driver in the loop, never does (it keeps a margin or stops).
    let route = road(
        2000.0,
        20.0,
        &[],
        vec![light(1000.0, 20.0, 3.0, 30.0, 40.0)],
    );
    let p = AdvisoryParams::default();
    let veh = bolt();
    let late = [Late { delay_s: 4.0 }];
    let mut found = None;
    for budget in (120..=240).step_by(5).map(f64::from) {
        let e = match eco(&route, &veh, &p, budget) {
            Ok(e) => e,
            Err(_) => continue,
        };
        let pred = predict(&route, &veh, &e.advisory, &late, None).unwrap();
        if pred.red_crossings > 0 {
            // Room for the design's softer launches.
            found = Some(budget + late[0].delay_s + 30.0);
            break;
        }
    }
    let budget = found.expect("some eco plan that the late driver drives through red");
    let ha = human_aware(
        &route,
        &veh,
        &p,
        &late,
        budget,
        &DesignRaw {
            accel_mps2: vec![0.5, 0.8, 1.2],
            decel_mps2: vec![0.8, 1.5],
            green_margin_s: vec![0.0, 4.0],
            quantile: None,
            bisection_steps: 6,
            time_price_start_j_per_s: 500.0,
            ..DesignRaw::default()
        }
        .check()
        .unwrap(),
    )
    .unwrap();
    assert_eq!(ha.prediction.red_crossings, 0);
    assert!(ha.prediction.time_s <= budget);
    // Driving the chosen profile again gives the same verdict.
    let again = predict(&route, &veh, &ha.plan.advisory, &late, None).unwrap();
    assert_eq!(again, ha.prediction);
    assert!(
        ha.candidates
            .iter()
            .any(|c| c.red_crossings > 0 && !c.admissible)
    );
}

#[test]
fn deterministic_whatever_the_thread_count() {
    let route = default_route();
    let p = AdvisoryParams::default();
    let veh = fusion();
    let drivers = [
        Late { delay_s: 0.0 },
        Late { delay_s: 2.0 },
        Late { delay_s: 5.0 },
    ];
    let design = DesignRaw {
        accel_mps2: vec![0.8, 1.5],
        decel_mps2: vec![1.5],
        green_margin_s: vec![0.0, 3.0],
        quantile: Some(0.8),
        bisection_steps: 4,
        time_price_start_j_per_s: 2000.0,
        timing_rounds: 1,
        timed_margin_s: vec![3.0],
        refine_evaluations: 24,
        refine_range: 0.1,
        refine_seed: 5,
    }
    .check()
    .unwrap();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| human_aware(&route, &veh, &p, &drivers, 640.0, &design).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a, b);
    assert_eq!(a.prediction.red_crossings, 0);
    // The 0.8-quantile of three drives' times is within the budget.
    assert!(a.prediction.time_s <= 640.0);
}

#[test]
fn the_quantile_is_linear_between_order_statistics() {
    let v = [4.0, 1.0, 3.0, 2.0];
    assert_eq!(advisory::human::statistic(&v, None), 2.5);
    assert_eq!(advisory::human::statistic(&v, Some(0.0)), 1.0);
    assert_eq!(advisory::human::statistic(&v, Some(1.0)), 4.0);
    assert!((advisory::human::statistic(&v, Some(0.5)) - 2.5).abs() < 1e-12);
    assert!((advisory::human::statistic(&v, Some(0.8)) - 3.4).abs() < 1e-12);
}

#[test]
fn bad_inputs_are_errors_naming_the_field() {
    let route = road(2000.0, 20.0, &[], vec![]);
    let p = AdvisoryParams::default();
    let veh = bolt();
    let d = advisory::Design::default();
    let one = [PerfectFollower::default()];
    let none: [PerfectFollower; 0] = [];
    assert_eq!(
        human_aware(&route, &veh, &p, &none, 300.0, &d).unwrap_err(),
        AdvisoryError::NoDrivers
    );
    for budget in [0.0, -1.0, f64::NAN] {
        match human_aware(&route, &veh, &p, &one, budget, &d) {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "budget_s"),
            other => panic!("{other:?}"),
        }
    }
    match human_aware(&route, &veh, &p, &one, 10.0, &d) {
        Err(AdvisoryError::NoDesign {
            budget_s,
            fastest_s,
        }) => {
            assert_eq!(budget_s, 10.0);
            assert!(fastest_s > 100.0, "{fastest_s}");
        }
        other => panic!("{other:?}"),
    }
    match human_aware(&route, &veh, &p, &[Broken], 300.0, &d) {
        Err(AdvisoryError::Driver { index, message }) => {
            assert_eq!(index, 0);
            assert!(message.contains("no driver models"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    let cases: [(DesignRaw, &str); 12] = [
        (
            DesignRaw {
                timing_rounds: 11,
                ..DesignRaw::default()
            },
            "design.timing_rounds",
        ),
        (
            DesignRaw {
                timed_margin_s: vec![f64::NAN],
                ..DesignRaw::default()
            },
            "design.timed_margin_s",
        ),
        (
            DesignRaw {
                refine_evaluations: 10_001,
                ..DesignRaw::default()
            },
            "design.refine_evaluations",
        ),
        (
            DesignRaw {
                refine_range: 0.0,
                ..DesignRaw::default()
            },
            "design.refine_range",
        ),
        (
            DesignRaw {
                refine_range: 0.6,
                ..DesignRaw::default()
            },
            "design.refine_range",
        ),
        (
            DesignRaw {
                time_price_start_j_per_s: 0.0,
                ..DesignRaw::default()
            },
            "design.time_price_start_j_per_s",
        ),
        (
            DesignRaw {
                accel_mps2: vec![],
                ..DesignRaw::default()
            },
            "design.accel_mps2",
        ),
        (
            DesignRaw {
                decel_mps2: vec![0.0],
                ..DesignRaw::default()
            },
            "design.decel_mps2",
        ),
        (
            DesignRaw {
                green_margin_s: vec![31.0],
                ..DesignRaw::default()
            },
            "design.green_margin_s",
        ),
        (
            DesignRaw {
                accel_mps2: vec![1.0; 17],
                ..DesignRaw::default()
            },
            "design.accel_mps2",
        ),
        (
            DesignRaw {
                quantile: Some(1.5),
                ..DesignRaw::default()
            },
            "design.quantile",
        ),
        (
            DesignRaw {
                bisection_steps: 31,
                ..DesignRaw::default()
            },
            "design.bisection_steps",
        ),
    ];
    for (raw, want) in cases {
        match raw.check() {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, want),
            other => panic!("{want}: {other:?}"),
        }
    }
    match (advisory::AdvisoryParamsRaw {
        green_margin_s: -1.0,
        ..Default::default()
    })
    .check()
    {
        Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "green_margin_s"),
        other => panic!("{other:?}"),
    }
    match follow(
        &route,
        &eco_at_price(&route, &veh, &p, 0.0).unwrap().advisory,
        0.0,
    ) {
        Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "dt_s"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_default_design_is_the_checked_raw_default() {
    let checked = DesignRaw::default().check().unwrap();
    assert_eq!(checked, advisory::Design::default());
}
