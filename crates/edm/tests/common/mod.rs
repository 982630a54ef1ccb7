//! Shared test helpers: the fixture route and small route and advisory builders.
#![allow(dead_code)]

use traces::{Advisory, AdvisoryBasis, Route, RouteSpec, SignalSpec, StopSignSpec, ZoneSpec};

/// The study route of `fixtures/route.toml`.
pub fn fixture_route() -> Route {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).expect("fixtures/route.toml");
    let spec: RouteSpec = toml::from_str(&text).expect("route parses");
    spec.check().expect("route is valid")
}

/// A straight road with one speed limit, stop signs at `signs` and lights
/// `(x, green, yellow, red, offset)`.
pub fn road(
    length_m: f64,
    limit_mps: f64,
    signs: &[f64],
    lights: &[(f64, f64, f64, f64, f64)],
) -> Route {
    RouteSpec {
        name: "test".into(),
        length_m,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: length_m,
            limit_mps: Some(limit_mps),
            limit_mph: None,
        }],
        stop_signs: signs.iter().map(|&x_m| StopSignSpec { x_m }).collect(),
        signals: lights
            .iter()
            .map(|&(x_m, green_s, yellow_s, red_s, offset_s)| SignalSpec {
                x_m,
                green_s,
                yellow_s,
                red_s,
                cycle_s: None,
                offset_s,
            })
            .collect(),
    }
    .check()
    .expect("valid test route")
}

/// A constant advisory on the given basis.
pub fn constant(basis: AdvisoryBasis, v: f64) -> Advisory {
    Advisory::new(basis, vec![0.0], vec![v]).expect("valid advisory")
}

/// The posted limits as a position advisory (1 m ramps at zone changes).
pub fn limit_advisory(route: &Route) -> Advisory {
    let (mut k, mut v) = (Vec::new(), Vec::new());
    for z in route.zones() {
        k.push(z.start_m);
        v.push(z.limit_mps);
        k.push(z.end_m - 1.0);
        v.push(z.limit_mps);
    }
    Advisory::new(AdvisoryBasis::Position, k, v).expect("valid advisory")
}
