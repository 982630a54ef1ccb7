//! Cost profiles along one gene, the position-based objective and the speed-limit advisory:
//! the profile passes through the calibrated cost at the calibrated value and through zero at
//! the generating parameters of noise-free EDM data; the limit advisory is the posted limit
//! away from its 1 cm steps.

use crate::common;

use calibrate::Problem;
use edm::{
    EdmFit, EdmFitByPosition, EdmParams, EdmParamsRaw, LIMIT_STEP_RAMP_M, SimOptions,
    advisory_from_speed_limit, calibration, cost_profile, default_ga, gene_bounds, gene_grid,
    position_cost_profile, position_rmse, simulate_run,
};
use traces::AdvisoryBasis;

fn truth() -> EdmParams {
    EdmParamsRaw {
        a: 1.9,
        b: 2.6,
        delta: 5.0,
        theta0: 0.8,
        c1: 1.15,
        ..calibration("moderate").unwrap().params.to_raw()
    }
    .check()
    .unwrap()
}

const DELTA: usize = 2;
const C1: usize = 4;

#[test]
fn speed_limit_advisory_is_the_limit_away_from_the_steps() {
    let route = common::fixture_route();
    let adv = advisory_from_speed_limit(&route).unwrap();
    assert_eq!(adv.basis(), AdvisoryBasis::Position);
    let zones = route.zones();
    assert!(zones.len() > 1, "the fixture has several zones");
    // Two knots per zone: its start and just before its end (the route's end for the last).
    assert_eq!(adv.knots().len(), 2 * zones.len());
    for z in zones {
        let mid = 0.5 * (z.start_m + z.end_m);
        assert_eq!(adv.at(0.0, mid), z.limit_mps);
        assert_eq!(adv.at(1e6, z.start_m), z.limit_mps);
        assert_eq!(adv.at(0.0, z.end_m - LIMIT_STEP_RAMP_M), z.limit_mps);
    }
    // Everywhere but inside the ramps it equals the route's own limit lookup.
    let mut x = 0.0;
    while x < route.length_m() + 50.0 {
        let near_step = zones
            .iter()
            .any(|z| x > z.end_m - LIMIT_STEP_RAMP_M && x < z.end_m);
        if !near_step {
            assert_eq!(adv.at(0.0, x), route.speed_limit_at(x), "x = {x}");
        }
        x += 0.37;
    }
    let last = zones.last().unwrap();
    assert_eq!(*adv.knots().last().unwrap(), route.length_m());
    assert_eq!(*adv.speeds().last().unwrap(), last.limit_mps);
}

#[test]
fn gene_grid_spans_the_bounds() {
    assert_eq!(
        gene_grid((1.0, 10.0), 10),
        (1..=10).map(f64::from).collect::<Vec<_>>()
    );
    let g = gene_grid(gene_bounds()[C1], 25);
    assert_eq!(g.len(), 25);
    assert_eq!(g[0], 0.5);
    assert_eq!(g[24], 3.0);
    assert!((g[1] - g[0] - 2.5 / 24.0).abs() < 1e-12);
    assert_eq!(gene_grid((0.5, 3.0), 1), vec![0.5]);
    assert!(gene_grid((0.5, 3.0), 0).is_empty());
}

#[test]
fn profile_is_zero_at_the_generating_parameters() {
    let route = common::fixture_route();
    let adv = advisory_from_speed_limit(&route).unwrap();
    let p = truth();
    let run = simulate_run(&route, &adv, &p, &SimOptions::default()).unwrap();
    let fit = EdmFit::new(&route, &adv, &run, p);
    // δ = 1, 2, …, 10: the true δ = 5 is on the grid.
    let prof = cost_profile(&fit, &p, DELTA, &gene_grid(gene_bounds()[DELTA], 10)).unwrap();
    assert_eq!(prof.len(), 10);
    for (i, pt) in prof.iter().enumerate() {
        assert_eq!(pt.value, (i + 1) as f64);
        if i == 4 {
            assert!(pt.rmse_mps < 1e-9, "δ = 5: {}", pt.rmse_mps);
        } else {
            assert!(pt.rmse_mps > 1e-3, "δ = {}: {}", pt.value, pt.rmse_mps);
        }
    }
    // The position objective agrees at the truth (the same trajectory, compared by place).
    let pos = position_cost_profile(&fit, &p, DELTA, &[5.0, 1.0]).unwrap();
    assert!(pos[0].rmse_mps < 1e-9, "{}", pos[0].rmse_mps);
    assert!(pos[1].rmse_mps > 1e-3, "{}", pos[1].rmse_mps);
    assert!(position_rmse(&fit, &p) < 1e-9);
    // And a wrong C1 costs more than the right one.
    let c1 = cost_profile(&fit, &p, C1, &[1.15, 0.5, 3.0]).unwrap();
    assert!(c1[0].rmse_mps < 1e-9);
    assert!(c1[1].rmse_mps > 1e-3 && c1[2].rmse_mps > 1e-3, "{c1:?}");
}

#[test]
fn profile_passes_through_the_calibrated_cost() {
    let route = common::fixture_route();
    let adv = advisory_from_speed_limit(&route).unwrap();
    // Data from another parameter set than the base, so the GA has something to find.
    let run = simulate_run(&route, &adv, &truth(), &SimOptions::default()).unwrap();
    let base = calibration("moderate").unwrap().params;
    let fit = EdmFit::new(&route, &adv, &run, base);
    let mut ga = default_ga();
    ga.generations = 5;
    let sol = calibrate::minimize(&fit, &ga.check().unwrap(), 3, &mut calibrate::Silent).unwrap();
    let at = fit.params(&sol.genome).unwrap();
    for gene in [DELTA, C1] {
        let prof = cost_profile(&fit, &at, gene, &[sol.genome[gene]]).unwrap();
        assert_eq!(prof[0].value, sol.genome[gene]);
        // The profile scores with `EdmFit::rmse` (exact integer powers, `powf`), the GA with the
        // lockstep evaluator's `exp(δ·ln r)`: equal up to the power's rounding, within
        // `1e-9·max(r, 1)`, the tolerance `lockstep_equals_the_scalar_engine_bit_for_bit` asserts.
        let diff = (prof[0].rmse_mps - sol.cost).abs();
        assert!(
            diff <= 1e-9 * sol.cost.max(1.0),
            "gene {gene}: {} against {}",
            prof[0].rmse_mps,
            sol.cost
        );
    }
    // Outside the parameter table the profile costs +∞, like the GA's objective.
    let out = cost_profile(&fit, &at, DELTA, &[0.5, 11.0]).unwrap();
    assert!(out.iter().all(|pt| pt.rmse_mps == f64::INFINITY));
    // No sixth gene.
    assert!(cost_profile(&fit, &at, 5, &[1.0]).is_err());
}

#[test]
fn position_problem_matches_position_rmse() {
    let route = common::fixture_route();
    let adv = advisory_from_speed_limit(&route).unwrap();
    let run = simulate_run(&route, &adv, &truth(), &SimOptions::default()).unwrap();
    let base = calibration("moderate").unwrap().params;
    let fit = EdmFit::new(&route, &adv, &run, base);
    let by_x = EdmFitByPosition(fit.clone());
    assert_eq!(by_x.bounds(), fit.bounds());
    let g = [2.2, 1.8, 3.0, 0.3, 1.4];
    let p = fit.params(&g).unwrap();
    assert_eq!(by_x.cost(&g), position_rmse(&fit, &p));
    assert!(by_x.cost(&g) > 0.01);
    assert_eq!(by_x.cost(&[2.2, 1.8, 3.0, 0.3]), f64::INFINITY);
    assert_eq!(by_x.cost(&[2.2, 1.8, 30.0, 0.3, 1.4]), f64::INFINITY);
    assert!(by_x.cost(&truth().to_genome()) < 1e-9);
}
