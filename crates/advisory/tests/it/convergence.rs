//! Grid convergence on the default study route: halving the stage spacing and the speed step
//! changes the eco plan's energy and time by less than the stated tolerances
//! (`docs/advisory.md`, "Convergence", has the measured numbers).

use crate::common;

use advisory::{AdvisoryParams, AdvisoryParamsRaw, eco, limit};
use common::*;

#[test]
fn halving_the_grid_changes_energy_and_time_little() {
    let route = default_route();
    let reference = limit(
        &route,
        &bolt(),
        &AdvisoryParamsRaw {
            limit_fraction: 0.9,
            ..Default::default()
        }
        .check()
        .unwrap(),
    )
    .unwrap();
    let budget = reference.time_s;
    let coarse = AdvisoryParams::default();
    let fine = AdvisoryParamsRaw {
        dx_m: 5.0,
        dv_mps: 0.25,
        ..Default::default()
    }
    .check()
    .unwrap();
    for (name, veh) in [("bolt", bolt()), ("fusion", fusion())] {
        let a = eco(&route, &veh, &coarse, budget).unwrap();
        let b = eco(&route, &veh, &fine, budget).unwrap();
        let de = (a.energy_j - b.energy_j) / b.energy_j;
        let dt = a.time_s - b.time_s;
        println!(
            "{name}: budget {budget:.1} s; 10 m / 0.5 m/s: {:.4} kWh, {:.1} s; 5 m / 0.25 m/s: {:.4} kWh, {:.1} s; ΔE {:+.2} %, Δt {dt:+.1} s",
            a.energy_kwh(),
            a.time_s,
            b.energy_kwh(),
            b.time_s,
            100.0 * de
        );
        // Tolerances: 2 % of the energy, 0.5 % of the budget.
        assert!(de.abs() < 0.02, "{name}: energy changes by {de:+.4}");
        assert!(
            dt.abs() < 0.005 * budget,
            "{name}: time changes by {dt:+.2} s"
        );
    }
}
