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
        // Tolerances: 2 % of the energy (the objective), 1 % of the budget for the time (a
        // constraint both plans meet; a finer grid may meet it with seconds to spare).
        assert!(de.abs() < 0.02, "{name}: energy changes by {de:+.4}");
        assert!(
            dt.abs() < 0.01 * budget,
            "{name}: time changes by {dt:+.2} s"
        );
    }
}

#[test]
fn a_finer_grid_and_more_labels_change_energy_little() {
    let route = default_route();
    let lp = AdvisoryParamsRaw {
        limit_fraction: 0.9,
        ..Default::default()
    }
    .check()
    .unwrap();
    let budget = limit(&route, &bolt(), &lp).unwrap().time_s;
    let with = |dx_m: f64, dv_mps: f64, labels: usize| {
        AdvisoryParamsRaw {
            dx_m,
            dv_mps,
            labels,
            ..Default::default()
        }
        .check()
        .unwrap()
    };
    for (name, veh) in [("bolt", bolt()), ("fusion", fusion())] {
        let base = eco(&route, &veh, &AdvisoryParams::default(), budget).unwrap();
        for (what, p) in [
            ("2.5 m / 0.125 m/s", with(2.5, 0.125, 8)),
            ("1 label", with(10.0, 0.5, 1)),
            ("2 labels", with(10.0, 0.5, 2)),
            ("4 labels", with(10.0, 0.5, 4)),
            ("16 labels", with(10.0, 0.5, 16)),
        ] {
            let plan = eco(&route, &veh, &p, budget).unwrap();
            let de = (plan.energy_j - base.energy_j) / base.energy_j;
            println!(
                "{name}: {what}: {:.4} kWh, {:.1} s (default grid and labels: {:.4} kWh, {:.1} s; ΔE {:+.2} %)",
                plan.energy_kwh(),
                plan.time_s,
                base.energy_kwh(),
                base.time_s,
                100.0 * de
            );
            assert!(plan.time_s <= budget, "{name}, {what}");
            // Within the 2 % the halving test allows; fewer labels may lose a green.
            let tol = if p.labels() < 8 { 0.03 } else { 0.02 };
            assert!(de.abs() < tol, "{name}, {what}: {de:+.4}");
        }
        // A tighter budget, the paper advisory's perfect-following time (`edm:moderate`,
        // 561.9 s), where the lights leave plans of very different times: labels matter more.
        let mid = 561.9;
        let at = |labels| eco(&route, &veh, &with(10.0, 0.5, labels), mid).unwrap();
        let (four, eight, sixteen) = (at(4), at(8), at(16));
        for (what, plan) in [("4", &four), ("8", &eight), ("16", &sixteen)] {
            println!(
                "{name}: budget {mid} s, {what} labels: {:.4} kWh, {:.1} s",
                plan.energy_kwh(),
                plan.time_s
            );
            assert!(plan.time_s <= mid, "{name}, {what} labels");
        }
        assert!(eight.energy_j < four.energy_j, "{name}");
        let de = (sixteen.energy_j - eight.energy_j) / eight.energy_j;
        assert!(de.abs() < 0.02, "{name}: 16 labels {de:+.4}");
    }
}
