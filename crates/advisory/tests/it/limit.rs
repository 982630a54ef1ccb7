//! The limit profile: the scaled limit, stops at signs and at the lights it reaches on red,
//! comfort bounds between knots.

use crate::common;

use advisory::{AdvisoryParamsRaw, limit};
use common::*;
use traces::Phase;

#[test]
fn limit_profile_shape_on_the_default_route() {
    let route = default_route();
    let p = AdvisoryParamsRaw {
        limit_fraction: 0.9,
        ..Default::default()
    }
    .check()
    .unwrap();
    let plan = limit(&route, &bolt(), &p).unwrap();
    assert_bounds(&route, &plan, &p);
    let (x, v) = (plan.advisory.knots(), plan.advisory.speeds());
    assert_eq!(v[0], 0.0);
    assert_eq!(*x.last().unwrap(), route.length_m());
    // Cruise at 90 % of 50 mph in the middle of the highway zone.
    let k = x.iter().position(|&xx| xx >= 3000.0).unwrap();
    assert!((v[k] - 0.9 * 50.0 * traces::MPS_PER_MPH).abs() < 1e-9);
    for c in &plan.crossings {
        // Every light left on green; the ones reached on red were stopped at.
        assert_eq!(c.phase, Phase::Green, "{c:?}");
        assert!(c.waited_s == 0.0 || c.v_mps == 0.0, "{c:?}");
    }
    // At 90 % the first and last lights are red on arrival (measured: waits 16 s and 24 s).
    let waits: Vec<f64> = plan.crossings.iter().map(|c| c.waited_s.round()).collect();
    assert_eq!(waits, vec![16.0, 0.0, 24.0]);
    for s in route
        .stops()
        .iter()
        .filter(|s| s.kind == traces::StopKind::Sign)
    {
        let k = x.iter().position(|&xx| xx == s.x_m).unwrap();
        assert_eq!(v[k], 0.0);
    }
}
