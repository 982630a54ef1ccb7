//! Each operating mode and each singular case, through the public API: target at or below
//! zero, speed zero, fractional powers, s → 0, stop mode entry, dwell, red and yellow lights.

use crate::common;

use common::{constant, road};
use edm::{
    EdmParams, EdmParamsRaw, SimOptions, Start, State, Trajectory, calibration, simulate_from,
    simulate_run,
};
use traces::{Advisory, AdvisoryBasis, Phase, Route};

fn params(theta0: f64, delta: f64) -> EdmParams {
    EdmParamsRaw {
        a: 1.5,
        b: 2.0,
        delta,
        theta0,
        c1: 1.2,
        dwell_s: 2.0,
        stop_margin_m: 2.0,
        launch_mps: 2.0,
        ..EdmParamsRaw::default()
    }
    .check()
    .unwrap()
}

fn from(
    route: &Route,
    adv: &Advisory,
    p: &EdmParams,
    t: f64,
    x: f64,
    v: f64,
    horizon: f64,
) -> Trajectory {
    let start = Start::from(State {
        t_s: t,
        x_m: x,
        v_mps: v,
    });
    simulate_from(route, adv, p, &start, horizon, 0.1).unwrap()
}

fn all_finite(tr: &Trajectory) -> bool {
    tr.x_m
        .iter()
        .chain(&tr.v_mps)
        .chain(&tr.a_mps2)
        .all(|v| v.is_finite())
}

#[test]
fn target_below_zero_brakes_at_b_and_rests() {
    // v_r − θ0 = 1 − 2 < 0 under a time advisory: brake at exactly b, rest, stay at rest.
    let route = road(2000.0, 20.0, &[], &[]);
    let p = params(2.0, 4.0);
    let tr = from(
        &route,
        &constant(AdvisoryBasis::Time, 1.0),
        &p,
        0.0,
        0.0,
        10.0,
        20.0,
    );
    assert!(all_finite(&tr));
    for k in 0..tr.len() {
        assert!(tr.v_mps[k] >= 0.0);
        if tr.t_s[k] < 4.95 {
            assert!((tr.a_mps2[k] + 2.0).abs() < 1e-12, "t = {}", tr.t_s[k]);
            assert!((tr.v_mps[k] - (10.0 - 2.0 * tr.t_s[k])).abs() < 1e-9);
        }
        if tr.t_s[k] > 5.0 + 1e-9 {
            assert_eq!((tr.v_mps[k], tr.a_mps2[k]), (0.0, 0.0));
        }
    }
    // Stopping distance v²/(2b) = 25 m, resolved exactly inside the last step.
    assert!((tr.x_m[tr.len() - 1] - 25.0).abs() < 1e-9);
}

#[test]
fn position_advisory_at_zero_never_deadlocks() {
    // Same reference by position: at rest it can never change, so the driver pulls away at
    // the launch speed (2 m/s) instead of waiting forever.
    let route = road(2000.0, 20.0, &[], &[]);
    let p = params(2.0, 4.0);
    let tr = from(
        &route,
        &constant(AdvisoryBasis::Position, 1.0),
        &p,
        0.0,
        0.0,
        0.0,
        60.0,
    );
    let last = tr.len() - 1;
    assert!((tr.v_mps[last] - 2.0).abs() < 1e-6, "{}", tr.v_mps[last]);
    assert!(tr.x_m[last] > 100.0);
}

#[test]
fn zero_speed_starts_at_full_acceleration() {
    let route = road(3000.0, 20.0, &[], &[]);
    let p = params(0.5, 4.0);
    let run = simulate_run(
        &route,
        &constant(AdvisoryBasis::Time, 15.0),
        &p,
        &SimOptions::default(),
    )
    .unwrap();
    let c = run.channels();
    assert_eq!((c.v_mps[0], c.a_mps2[0]), (0.0, 1.5));
    // Free driving settles at v_r − θ0 = 14.5 m/s and never above it.
    assert!(c.v_mps.iter().all(|&v| v <= 14.5 + 1e-9));
    assert!((c.v_mps[run.len() - 1] - 14.5).abs() < 1e-3);
}

#[test]
fn negative_offset_settles_above_the_reference() {
    let route = road(3000.0, 20.0, &[], &[]);
    let p = params(-1.0, 3.3);
    let tr = from(
        &route,
        &constant(AdvisoryBasis::Time, 10.0),
        &p,
        0.0,
        0.0,
        0.0,
        120.0,
    );
    assert!(all_finite(&tr));
    assert!(tr.v_mps.iter().all(|&v| v <= 11.0 + 1e-9));
    assert!((tr.v_mps[tr.len() - 1] - 11.0).abs() < 1e-3);
}

#[test]
fn fractional_delta_with_dips_below_the_offset_stays_finite() {
    // δ = 3.7 and an advisory that dips below θ0 and to 0: no fractional power of a negative.
    let route = road(3000.0, 20.0, &[], &[]);
    let p = params(1.5, 3.7);
    let adv = Advisory::new(
        AdvisoryBasis::Position,
        vec![0.0, 300.0, 320.0, 340.0, 600.0, 610.0, 900.0],
        vec![12.0, 12.0, 0.0, 12.0, 12.0, 1.0, 12.0],
    )
    .unwrap();
    let tr = from(&route, &adv, &p, 0.0, 0.0, 0.0, 200.0);
    assert!(all_finite(&tr));
    assert!(tr.v_mps.iter().all(|&v| v >= 0.0));
    // It tracks v_r − θ0 up the slow ramp after 610 m and is back at 10.5 m/s by 1000 m.
    assert!(tr.x_m[tr.len() - 1] > 1100.0);
    assert!((tr.v_mps[tr.len() - 1] - 10.5).abs() < 1e-3);
}

#[test]
fn stop_mode_engages_at_s_brake_with_the_paper_law() {
    let route = road(1000.0, 15.0, &[600.0], &[]);
    let p = params(0.0, 4.0);
    let adv = constant(AdvisoryBasis::Position, 15.0);
    let tr = from(&route, &adv, &p, 0.0, 0.0, 15.0, 60.0);
    // At the equilibrium the free law gives exactly 0, so the first braking sample is stop
    // mode, entered once s (to the rest point, 598 m) falls below C1·v²/(2b).
    let k = (0..tr.len()).find(|&k| tr.a_mps2[k] < 0.0).unwrap();
    let (x, v) = (tr.x_m[k], tr.v_mps[k]);
    let s = 598.0 - x;
    let s_brake = p.s_brake(v);
    assert!(
        s < s_brake && s > s_brake - v * 0.1 - 1e-9,
        "s {s}, s_brake {s_brake}"
    );
    let d = v * v / (2.0 * s);
    assert!((tr.a_mps2[k] + d * d / 2.0).abs() < 1e-9);
    // Comes to rest 0–5 m before the line, near the rest point.
    let rest = (0..tr.len()).find(|&k| tr.v_mps[k] == 0.0).unwrap();
    assert!((600.0 - tr.x_m[rest] - 2.0).abs() < 0.1, "{}", tr.x_m[rest]);
}

#[test]
fn inside_the_margin_brakes_hard_and_stops_before_the_line() {
    // s < 0 (past the rest point, 1 m before the line) at 3 m/s: the safety net brakes at
    // v²/s_line = 9 m/s² (the hard cap), then ever less as the line nears, and rests short of
    // it.
    let route = road(1000.0, 15.0, &[100.0], &[]);
    let p = params(0.0, 4.0);
    let adv = constant(AdvisoryBasis::Position, 15.0);
    let run = simulate_run(
        &route,
        &adv,
        &p,
        &SimOptions {
            initial: State {
                t_s: 0.0,
                x_m: 99.0,
                v_mps: 3.0,
            },
            ..SimOptions::default()
        },
    )
    .unwrap();
    let c = run.channels();
    assert_eq!(c.a_mps2[0], -edm::HARD_DECEL_CAP_MPS2);
    let rest = (0..run.len()).find(|&k| c.v_mps[k] == 0.0).unwrap();
    assert!(c.x_m[rest] > 99.5 && c.x_m[rest] < 100.0, "{}", c.x_m[rest]);
    assert!(c.a_mps2[..rest].iter().all(|&a| a < -2.0 + 1e-12));
}

#[test]
fn stop_sign_dwell_counts_from_the_rest() {
    let route = road(1000.0, 15.0, &[100.0], &[]);
    let p = params(0.0, 4.0);
    let adv = constant(AdvisoryBasis::Position, 15.0);
    let leaves = |since: Option<f64>| {
        let start = Start {
            state: State {
                t_s: 10.0,
                x_m: 98.0,
                v_mps: 0.05,
            },
            rest_since_s: since,
        };
        let tr = simulate_from(&route, &adv, &p, &start, 10.0, 0.1).unwrap();
        let k = (0..tr.len()).find(|&k| tr.v_mps[k] > 0.0).unwrap();
        tr.t_s[k]
    };
    // A recorded 0.05 m/s in the stop zone is rest: dwell 2 s from the start …
    assert!((leaves(None) - 12.1).abs() < 1e-9);
    // … or from when the recording shows the rest began.
    assert!((leaves(Some(8.5)) - 10.6).abs() < 1e-9);
}

#[test]
fn waits_at_red_and_leaves_on_green() {
    // Red from 13 s to 33 s in every 33 s cycle offset 0: green 0–10, yellow 10–13.
    let route = road(1000.0, 15.0, &[], &[(100.0, 10.0, 3.0, 20.0, 0.0)]);
    let p = params(0.0, 4.0);
    let adv = constant(AdvisoryBasis::Position, 15.0);
    let tr = from(&route, &adv, &p, 15.0, 98.0, 0.0, 25.0);
    let k = (0..tr.len()).find(|&k| tr.v_mps[k] > 0.0).unwrap();
    // Released at 33 s, inside the step that ends at 33.1 s.
    assert!((tr.t_s[k] - 33.1).abs() < 1e-9);
    assert!(tr.x_m[..k].iter().all(|&x| x == 98.0));
    assert!((tr.v_mps[k] - 0.1 * 1.5).abs() < 0.02);
}

#[test]
fn yellow_goes_when_it_can_clear_and_stops_otherwise() {
    // Yellow 10–14 s, red 14–34 s.
    let route = road(1000.0, 20.0, &[], &[(200.0, 10.0, 4.0, 20.0, 0.0)]);
    let p = params(0.0, 4.0);
    let adv = constant(AdvisoryBasis::Position, 15.0);
    // 30 m out at 15 m/s: 15 · 0.9 · 4 = 54 m > 30 m, go; crosses well before red.
    let tr = from(&route, &adv, &p, 10.0, 170.0, 15.0, 10.0);
    let k = (0..tr.len()).find(|&k| tr.x_m[k] >= 200.0).unwrap();
    assert!(tr.t_s[k] < 14.0 - 0.3, "crossed at {}", tr.t_s[k]);
    // 80 m out: cannot clear, stops 0–5 m before the line and waits for green at 34 s.
    let tr = from(&route, &adv, &p, 10.0, 120.0, 15.0, 30.0);
    let rest = (0..tr.len()).find(|&k| tr.v_mps[k] == 0.0).unwrap();
    let d = 200.0 - tr.x_m[rest];
    assert!((0.0..=5.0).contains(&d), "rest {d} m before the line");
    let go = (rest..tr.len()).find(|&k| tr.v_mps[k] > 0.0).unwrap();
    assert!((tr.t_s[go] - 34.1).abs() < 1e-9);
    let cross = (0..tr.len()).find(|&k| tr.x_m[k] >= 200.0).unwrap();
    assert_eq!(route.signals()[0].phase_at(tr.t_s[cross]), Phase::Green);
}

#[test]
fn whole_fixture_run_is_complete_for_every_calibration() {
    let route = common::fixture_route();
    for name in ["gentle", "moderate", "aggressive"] {
        let p = calibration(name).unwrap().params;
        let adv = edm::advisory_for_route(&route, &p, 0.1).unwrap();
        let run = simulate_run(&route, &adv, &p, &SimOptions::default()).unwrap();
        let c = run.channels();
        assert!(c.x_m[run.len() - 1] >= route.length_m());
        assert!((run.dt_s() - 0.1).abs() < 1e-9);
        for i in 0..run.len() {
            assert!((c.err_mps[i] - (c.v_mps[i] - c.v_ref_mps[i])).abs() < 1e-12);
            assert!((c.v_ref_mps[i] - adv.at(c.t_s[i], c.x_m[i])).abs() < 1e-9);
            assert_eq!(c.v_limit_mps[i], route.speed_limit_at(c.x_m[i]));
            assert_eq!(
                (c.d_tl_m[i], c.tl_phase[i]),
                route.light_ahead(c.x_m[i], c.t_s[i])
            );
        }
        // Both stop signs are served.
        for sign in [500.0, 6300.0] {
            assert!(
                (0..run.len())
                    .any(|i| c.v_mps[i] == 0.0 && (0.0..=5.0).contains(&(sign - c.x_m[i])))
            );
        }
    }
}
