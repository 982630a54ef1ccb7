//! The predictors: each baseline's defining behaviour, and the EDM predictor agreeing with
//! the simulator it wraps.

use crate::common;

use common::{constant, road};
use edm::{
    ConstantAcceleration, ConstantSpeed, EdmPredictor, IdmParams, IdmPredictor, PerfectFollower,
    PredictContext, Predictor, Start, State, advisory_for_route, calibration, rest_since,
    simulate_from,
};
use traces::AdvisoryBasis;

fn st(t: f64, x: f64, v: f64) -> State {
    State {
        t_s: t,
        x_m: x,
        v_mps: v,
    }
}

#[test]
fn constant_speed_stays_constant() {
    let route = road(1000.0, 20.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 10.0);
    let ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let v = ConstantSpeed
        .predict(&ctx, &st(3.0, 50.0, 7.25), &[], 50, 0.1)
        .unwrap();
    assert_eq!(v, vec![7.25; 50]);
    assert_eq!(ConstantSpeed.name(), "constant speed");
}

#[test]
fn constant_acceleration_extrapolates_and_clamps_at_zero() {
    let route = road(1000.0, 20.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 10.0);
    let ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let p = ConstantAcceleration::default();
    // History within the last 1 s: from 6.0 m/s at t = 9.0 to 4.0 m/s at t = 10.0: −2 m/s².
    let hist = [st(8.5, 0.0, 6.5), st(9.0, 0.0, 6.0), st(9.5, 0.0, 5.0)];
    let start = st(10.0, 0.0, 4.0);
    assert!((p.acceleration(&start, &hist) + 2.0).abs() < 1e-12);
    let v = p.predict(&ctx, &start, &hist, 50, 0.1).unwrap();
    for (k, &vk) in v.iter().enumerate() {
        let want = (4.0 - 2.0 * 0.1 * (k + 1) as f64).max(0.0);
        assert!((vk - want).abs() < 1e-12, "k {k}");
    }
    assert_eq!(v[49], 0.0);
    // No history: zero acceleration.
    assert_eq!(p.predict(&ctx, &start, &[], 3, 0.1).unwrap(), vec![4.0; 3]);
}

#[test]
fn perfect_follower_has_zero_tracking_error() {
    let route = common::fixture_route();
    let adv = advisory_for_route(&route, &calibration("moderate").unwrap().params, 0.1).unwrap();
    let ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let start = st(100.0, 1200.0, 11.0);
    let (xs, vs) = PerfectFollower::trajectory(&ctx, &start, 50, 0.1).unwrap();
    for k in 0..50 {
        let t = 100.0 + 0.1 * (k + 1) as f64;
        assert!((vs[k] - adv.at(t, xs[k])).abs() < 1e-12);
    }
    assert_eq!(
        PerfectFollower.predict(&ctx, &start, &[], 50, 0.1).unwrap(),
        vs
    );
}

#[test]
fn idm_free_road_converges_to_the_advisory_and_stops_at_red() {
    let route = road(3000.0, 25.0, &[], &[(1000.0, 30.0, 3.0, 200.0, 0.0)]);
    let adv = constant(AdvisoryBasis::Position, 20.0);
    let ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let idm = IdmPredictor::default();
    assert_eq!(idm.params, IdmParams::treiber_2000());
    // Free road (the light is far): a[1 − (v/v0)^4] from 10 m/s, first step by Heun.
    let v = idm.predict(&ctx, &st(0.0, 0.0, 10.0), &[], 1, 0.1).unwrap();
    let f0 = 0.73 * (1.0 - 0.5f64.powi(4));
    assert!((v[0] - (10.0 + 0.1 * f0)).abs() < 2e-3);
    // Red from 33 s for 200 s: the IDM treats the line as a standing vehicle and rests near
    // s0 = 2 m before it.
    let v = idm
        .predict(&ctx, &st(40.0, 700.0, 20.0), &[], 600, 0.1)
        .unwrap();
    assert!(v.iter().all(|&v| v >= 0.0));
    assert_eq!(*v.last().unwrap(), 0.0);
    let dist: f64 = v.iter().map(|v| v * 0.1).sum();
    let rest = 700.0 + dist;
    assert!(rest < 1000.0 && rest > 995.0, "rests at {rest}");
}

#[test]
fn edm_predictor_is_simulate_from_with_inferred_rest() {
    let route = road(1000.0, 15.0, &[100.0], &[]);
    let adv = constant(AdvisoryBasis::Position, 15.0);
    let ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let p = calibration("moderate").unwrap().params;
    let pred = EdmPredictor { params: p };
    // At rest 2 m before the sign since t = 9.0 (history), dwell 2.1 s: leaves at 11.1 s.
    let hist = [st(8.5, 97.9, 0.4), st(9.0, 98.0, 0.0), st(9.5, 98.0, 0.0)];
    let start = st(10.0, 98.0, 0.0);
    assert_eq!(rest_since(&start, &hist), Some(9.0));
    assert_eq!(rest_since(&st(10.0, 98.0, 1.0), &hist), None);
    let v = pred.predict(&ctx, &start, &hist, 50, 0.1).unwrap();
    let sim = simulate_from(
        &route,
        &adv,
        &p,
        &Start {
            state: start,
            rest_since_s: Some(9.0),
        },
        5.0,
        0.1,
    )
    .unwrap();
    assert_eq!(v, sim.v_mps);
    let first = v.iter().position(|&v| v > 0.0).unwrap();
    assert!((10.0 + 0.1 * (first + 1) as f64 - 11.2).abs() < 1e-9);
}

#[test]
fn every_predictor_returns_steps_speeds_and_refuses_bad_steps() {
    let route = common::fixture_route();
    let adv = advisory_for_route(&route, &calibration("gentle").unwrap().params, 0.1).unwrap();
    let ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let preds: Vec<Box<dyn Predictor>> = vec![
        Box::new(EdmPredictor {
            params: calibration("brisk").unwrap().params,
        }),
        Box::new(IdmPredictor::default()),
        Box::new(ConstantSpeed),
        Box::new(ConstantAcceleration::default()),
        Box::new(PerfectFollower),
    ];
    let start = st(200.0, 2500.0, 18.0);
    let hist = [st(199.9, 2498.2, 17.9)];
    for p in &preds {
        let v = p.predict(&ctx, &start, &hist, 50, 0.1).unwrap();
        assert_eq!(v.len(), 50, "{}", p.name());
        assert!(v.iter().all(|v| v.is_finite() && *v >= 0.0), "{}", p.name());
        assert!(p.predict(&ctx, &start, &hist, 50, 0.0).is_err());
        assert!(
            p.predict(&ctx, &st(0.0, f64::NAN, 1.0), &hist, 5, 0.1)
                .is_err()
        );
    }
}

#[test]
fn constant_acceleration_extrapolates_the_recorded_acceleration_when_given() {
    let route = road(1000.0, 20.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 10.0);
    let start = st(10.0, 100.0, 10.0);
    // History says +1 m/s² over the last second; the recording says −0.5 m/s².
    let history = [st(9.0, 90.5, 9.0)];
    let mut ctx = PredictContext {
        route: &route,
        advisory: &adv,
        lead: None,
        start_a_mps2: None,
    };
    let p = ConstantAcceleration::default();
    let v = p.predict(&ctx, &start, &history, 4, 0.5).unwrap();
    assert_eq!(v, [10.5, 11.0, 11.5, 12.0]);
    ctx.start_a_mps2 = Some(-0.5);
    let v = p.predict(&ctx, &start, &history, 4, 0.5).unwrap();
    assert_eq!(v, [9.75, 9.5, 9.25, 9.0]);
    ctx.start_a_mps2 = Some(f64::NAN);
    assert!(p.predict(&ctx, &start, &history, 4, 0.5).is_err());
}
