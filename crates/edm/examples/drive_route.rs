//! Drives the project's study route (`fixtures/route.toml`) with two named calibrations against
//! one advisory, and prints each driver's travel time, tracking RMSE and a 5-s forecast check.
//!
//! Run with `cargo run -p edm --release --example drive_route [ADVISED DRIVER_A DRIVER_B]`;
//! the defaults are the `moderate` advisory and the `gentle` and `aggressive` drivers.

use std::error::Error;

use edm::{EdmPredictor, PredictContext, Predictor, SimOptions, State};
use traces::RouteSpec;

/// Sample step, s (10 Hz, as the simulator and the loggers record).
const DT_S: f64 = 0.1;

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = |i: usize, default: &'static str| args.get(i).map_or(default, String::as_str);
    let (advised, drivers) = (
        name(0, "moderate"),
        [name(1, "gentle"), name(2, "aggressive")],
    );

    // The study route, parsed here with `toml` (a dev-dependency; `dataset` owns route files).
    let spec: RouteSpec = toml::from_str(include_str!("../../../fixtures/route.toml"))?;
    let route = spec.check()?;
    println!(
        "route {:?}: {:.0} m, {} zones, {} stops",
        route.name(),
        route.length_m(),
        route.zones().len(),
        route.stops().len()
    );

    let advisory = edm::advisory_for_route(&route, &edm::calibration(advised)?.params, DT_S)?;
    println!(
        "advisory: the `{advised}` calibration, {} knots",
        advisory.knots().len()
    );

    for driver in drivers {
        let cal = edm::calibration(driver)?;
        let opts = SimOptions {
            dt_s: DT_S,
            run_id: format!("{driver}-on-{advised}"),
            driver_id: driver.to_owned(),
            ..SimOptions::default()
        };
        let run = edm::simulate_run(&route, &advisory, &cal.params, &opts)?;
        let c = run.channels();
        let n = run.len();
        let (_, v_max) = run.speed_range();

        // A 5-s forecast from the run's midpoint, compared with what the run then did.
        let k = n / 2;
        let start = State {
            t_s: c.t_s[k],
            x_m: c.x_m[k],
            v_mps: c.v_mps[k],
        };
        let ctx = PredictContext {
            route: &route,
            advisory: &advisory,
            lead: None,
            start_a_mps2: Some(c.a_mps2[k]),
        };
        let steps = (5.0 / DT_S).round() as usize;
        let forecast =
            EdmPredictor { params: cal.params }.predict(&ctx, &start, &[], steps, DT_S)?;
        let gap = (forecast[steps - 1] - c.v_mps[(k + steps).min(n - 1)]).abs();

        println!(
            "{driver:>10} ({}): travel time {:.1} s over {:.0} m, top speed {:.1} m/s, \
             tracking RMSE {:.3} m/s, 5-s forecast off by {:.3} m/s",
            cal.description,
            c.t_s[n - 1] - opts.initial.t_s,
            c.x_m[n - 1],
            v_max,
            run.tracking_rmse(),
            gap
        );
    }
    Ok(())
}
