//! The integration tests of `hybrid`, one module per concern, linked into one test binary.

mod drive;
mod joint;
mod residual;

use traces::{Advisory, Route, RouteSpec};

/// The study's route (`fixtures/route.toml`).
fn fixture_route() -> Route {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).expect("fixtures/route.toml");
    toml::from_str::<RouteSpec>(&text)
        .expect("route parses")
        .check()
        .expect("valid")
}

/// The route, the `moderate` calibration's advisory on it, and that calibration's parameters.
fn scene() -> (Route, Advisory, edm::EdmParams) {
    let route = fixture_route();
    let p = edm::calibration("moderate").expect("named").params;
    let adv = edm::advisory_for_route(&route, &p, 0.1).expect("advisory");
    (route, adv, p)
}
