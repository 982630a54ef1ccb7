//! Integration accuracy: the 10 Hz Heun scheme against a reference at dt/100, on a smooth
//! stretch (where it must show second order) and over the whole fixture route with stops and
//! lights (where mode switches at step boundaries add first-order event-timing errors).

use crate::common;

use common::{constant, road};
use edm::{
    EdmParams, SimOptions, Start, State, advisory_for_route, calibration, calibrations,
    simulate_from, simulate_run,
};
use traces::AdvisoryBasis;

/// Largest speed difference between a run at `dt` and the reference at `dt / m`, compared at
/// the coarse samples.
fn smooth_error(p: &EdmParams, dt: f64, m: usize) -> f64 {
    let route = road(5000.0, 25.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 20.0);
    let start = Start::from(State::default());
    let coarse = simulate_from(&route, &adv, p, &start, 40.0, dt).unwrap();
    let fine = simulate_from(&route, &adv, p, &start, 40.0, dt / m as f64).unwrap();
    (0..coarse.len())
        .map(|k| (coarse.v_mps[k] - fine.v_mps[(k + 1) * m - 1]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn smooth_acceleration_is_second_order() {
    let p = calibration("moderate").unwrap().params;
    let e10 = smooth_error(&p, 0.1, 100);
    let e20 = smooth_error(&p, 0.05, 200);
    // Measured: 3.1e-4 and 7.7e-5 m/s (order 2.01).
    assert!(e10 < 5e-4, "10 Hz error {e10}");
    let order = (e10 / e20).log2();
    assert!(
        (1.8..2.3).contains(&order),
        "observed order {order} ({e10} / {e20})"
    );
}

#[test]
fn whole_route_matches_the_fine_reference() {
    let route = common::fixture_route();
    for c in calibrations() {
        let adv = advisory_for_route(&route, &c.params, 0.1).unwrap();
        let sim = |dt| {
            simulate_run(
                &route,
                &adv,
                &c.params,
                &SimOptions {
                    dt_s: dt,
                    ..SimOptions::default()
                },
            )
            .unwrap()
        };
        let (coarse, fine) = (sim(0.1), sim(0.001));
        let (a, b) = (coarse.channels(), fine.channels());
        let n = coarse.len().min((fine.len() - 1) / 100 + 1);
        let (mut max, mut sq) = (0.0f64, 0.0);
        for k in 0..n {
            let e = (a.v_mps[k] - b.v_mps[100 * k]).abs();
            max = max.max(e);
            sq += e * e;
        }
        let rms = (sq / n as f64).sqrt();
        // Measured over the ten calibrations: rms ≤ 0.053 m/s, max ≤ 0.51 m/s, arrival within
        // 0.13 s.
        assert!(rms < 0.1, "{}: rms {rms}", c.name);
        assert!(max < 1.0, "{}: max {max}", c.name);
        let dur = (coarse.duration_s() - fine.duration_s()).abs();
        assert!(dur < 0.5, "{}: arrival differs by {dur} s", c.name);
    }
}
