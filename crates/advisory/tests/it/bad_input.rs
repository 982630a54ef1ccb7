//! Every refused input: one parameter out of range at a time, bad arguments, a budget no plan
//! can meet, a light that cannot be passed within the horizon, a grid too large.

use crate::common;

use advisory::{AdvisoryError, AdvisoryParams, AdvisoryParamsRaw, eco, eco_at_price};
use common::*;

#[test]
fn each_bad_parameter_is_named() {
    let d = AdvisoryParamsRaw::default();
    let cases: Vec<(AdvisoryParamsRaw, &str)> = vec![
        (AdvisoryParamsRaw { dx_m: 0.0, ..d }, "dx_m"),
        (
            AdvisoryParamsRaw {
                dx_m: f64::NAN,
                ..d
            },
            "dx_m",
        ),
        (AdvisoryParamsRaw { dv_mps: 0.0, ..d }, "dv_mps"),
        (
            AdvisoryParamsRaw {
                dv_mps: f64::INFINITY,
                ..d
            },
            "dv_mps",
        ),
        (
            AdvisoryParamsRaw {
                accel_mps2: 0.0,
                ..d
            },
            "accel_mps2",
        ),
        (
            AdvisoryParamsRaw {
                decel_mps2: -2.0,
                ..d
            },
            "decel_mps2",
        ),
        (
            AdvisoryParamsRaw {
                stop_dwell_s: -1.0,
                ..d
            },
            "stop_dwell_s",
        ),
        (
            AdvisoryParamsRaw {
                limit_fraction: 1.2,
                ..d
            },
            "limit_fraction",
        ),
        (
            AdvisoryParamsRaw {
                limit_fraction: 0.0,
                ..d
            },
            "limit_fraction",
        ),
        (
            AdvisoryParamsRaw {
                horizon_s: 0.0,
                ..d
            },
            "horizon_s",
        ),
        (AdvisoryParamsRaw { labels: 0, ..d }, "labels"),
        (AdvisoryParamsRaw { labels: 65, ..d }, "labels"),
        (
            AdvisoryParamsRaw {
                label_gap_s: -1.0,
                ..d
            },
            "label_gap_s",
        ),
    ];
    for (raw, name) in cases {
        match raw.check() {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    assert!(d.check().is_ok());
}

#[test]
fn params_read_from_toml_with_defaults() {
    let raw: AdvisoryParamsRaw = toml::from_str("dx_m = 5.0\nlabels = 2").unwrap();
    assert_eq!(raw.dx_m, 5.0);
    assert_eq!(raw.labels, 2);
    assert_eq!(raw.dv_mps, AdvisoryParamsRaw::default().dv_mps);
    assert!(toml::from_str::<AdvisoryParamsRaw>("dx = 5.0").is_err());
}

#[test]
fn bad_budget_and_price_are_named() {
    let route = road(1000.0, 15.0, &[], vec![]);
    let p = AdvisoryParams::default();
    for budget in [0.0, -5.0, f64::NAN, f64::INFINITY] {
        match eco(&route, &bolt(), &p, budget) {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "budget_s"),
            other => panic!("{budget}: {other:?}"),
        }
    }
    for price in [-1.0, f64::NAN] {
        match eco_at_price(&route, &bolt(), &p, price) {
            Err(AdvisoryError::Param { field, .. }) => assert_eq!(field, "time_price_j_per_s"),
            other => panic!("{price}: {other:?}"),
        }
    }
}

#[test]
fn a_budget_below_the_fastest_plan_is_refused() {
    // 1 km at ≤ 15 m/s takes at least 1000/15 + 5 s.
    let route = road(1000.0, 15.0, &[], vec![]);
    match eco(&route, &bolt(), &AdvisoryParams::default(), 60.0) {
        Err(AdvisoryError::Budget {
            budget_s,
            min_time_s,
        }) => {
            assert_eq!(budget_s, 60.0);
            assert!(
                min_time_s > 1000.0 / 15.0 && min_time_s < 80.0,
                "{min_time_s}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_light_that_stays_red_past_the_horizon_is_infeasible() {
    // Green for the first 5 s only, then red for 10,000 s: nothing can reach the line in
    // time, and waiting ends after the 7,200 s horizon.
    let route = road(
        1000.0,
        15.0,
        &[],
        vec![light(500.0, 5.0, 1.0, 10_000.0, 0.0)],
    );
    match eco(&route, &bolt(), &AdvisoryParams::default(), 600.0) {
        Err(AdvisoryError::Infeasible { what, x_m, .. }) => {
            assert_eq!(what, "signals[0]");
            assert_eq!(x_m, 500.0);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_speed_step_no_launch_can_reach_is_infeasible() {
    // From rest, 1 m at 1.5 m/s² reaches 1.7 m/s: a 5 m/s grid has no speed to go to.
    let route = road(100.0, 15.0, &[], vec![]);
    let p = AdvisoryParamsRaw {
        dx_m: 1.0,
        dv_mps: 5.0,
        ..Default::default()
    }
    .check()
    .unwrap();
    match eco(&route, &bolt(), &p, 100.0) {
        Err(AdvisoryError::Infeasible { what, x_m, .. }) => {
            assert_eq!(what, "road");
            assert_eq!(x_m, 1.0);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_grid_too_large_is_refused_before_allocating() {
    let route = default_route();
    let p = AdvisoryParamsRaw {
        dx_m: 0.1,
        dv_mps: 0.01,
        labels: 64,
        ..Default::default()
    }
    .check()
    .unwrap();
    assert!(matches!(
        eco(&route, &bolt(), &p, 600.0),
        Err(AdvisoryError::GridTooLarge { .. })
    ));
}
