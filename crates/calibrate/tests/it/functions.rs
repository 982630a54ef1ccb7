//! Convergence on standard functions within stated evaluation budgets, over several seeds.
//!
//! Every test runs seeds 0..20; each budget is about 1.3× the worst of those 20 runs (given in
//! each test), so a change that makes the GA markedly less efficient fails here.

use crate::common;

use calibrate::{BoundRepair, FnProblem, GaConfigRaw, Silent, StopReason, minimize};
use common::{rastrigin, rosenbrock, sphere};

/// Settings shared by the tests: sequential (the result is the same in parallel), no stall rule.
fn config(population: usize, max_evaluations: usize, target: f64) -> GaConfigRaw {
    GaConfigRaw {
        population,
        generations: usize::MAX,
        stall_generations: None,
        target_cost: Some(target),
        max_evaluations: Some(max_evaluations),
        parallel: false,
        ..GaConfigRaw::default()
    }
}

#[test]
fn sphere_5d_reaches_1e_6_within_15k_evaluations() {
    // Worst of the 20 seeds: 11 401 evaluations (median 6 852).
    let p = FnProblem::new(vec![(-5.0, 5.0); 5], sphere);
    let c = config(40, 15_000, 1e-6).check().unwrap();
    for seed in 0..20 {
        let s = minimize(&p, &c, seed, &mut Silent).unwrap();
        assert_eq!(
            s.stop,
            StopReason::Target,
            "seed {seed}: {} {:?}",
            s.cost,
            s.genome
        );
        assert!(s.cost <= 1e-6 && s.evaluations <= 15_000);
        assert!(
            s.genome.iter().all(|x| x.abs() < 1e-3),
            "seed {seed}: {:?}",
            s.genome
        );
    }
}

#[test]
fn rosenbrock_2d_reaches_1e_4_within_6500_evaluations() {
    // Worst of the 20 seeds: 4 911 evaluations (median 2 323).
    let p = FnProblem::new(vec![(-2.048, 2.048); 2], rosenbrock);
    let c = GaConfigRaw {
        mutation_scale: 0.02,
        ..config(40, 6_500, 1e-4)
    }
    .check()
    .unwrap();
    for seed in 0..20 {
        let s = minimize(&p, &c, seed, &mut Silent).unwrap();
        assert_eq!(
            s.stop,
            StopReason::Target,
            "seed {seed}: {} {:?}",
            s.cost,
            s.genome
        );
        // Cost ≤ 1e-4 bounds (1 − x)² by 1e-4 and keeps y on the valley floor y ≈ x².
        assert!(
            (s.genome[0] - 1.0).abs() < 0.011,
            "seed {seed}: {:?}",
            s.genome
        );
        assert!(
            (s.genome[1] - 1.0).abs() < 0.03,
            "seed {seed}: {:?}",
            s.genome
        );
    }
}

#[test]
fn rastrigin_5d_finds_the_global_basin_within_25k_evaluations() {
    // Worst of the 20 seeds: 19 708 evaluations (median 12 110).
    let p = FnProblem::new(vec![(-5.12, 5.12); 5], rastrigin);
    let c = config(60, 25_000, 1e-4).check().unwrap();
    for seed in 0..20 {
        let s = minimize(&p, &c, seed, &mut Silent).unwrap();
        // The nearest local minima cost ≈ 1, so 1e-4 means the global one.
        assert_eq!(
            s.stop,
            StopReason::Target,
            "seed {seed}: {} {:?}",
            s.cost,
            s.genome
        );
        assert!(
            s.genome.iter().all(|x| x.abs() < 1e-3),
            "seed {seed}: {:?}",
            s.genome
        );
    }
}

#[test]
fn optimum_on_the_bounds_is_reached() {
    // Unconstrained minimum at (7, −9, 0.5, 7): outside the box on three genes, so the box
    // optimum is (5, −5, 0.5, 5) with cost 4 + 16 + 0 + 4 = 24. Worst of the 20 seeds: 1 772
    // evaluations.
    let centre = [7.0, -9.0, 0.5, 7.0];
    let p = FnProblem::new(vec![(-5.0, 5.0); 4], move |x: &[f64]| {
        x.iter().zip(centre).map(|(v, c)| (v - c) * (v - c)).sum()
    });
    let c = config(40, 2_500, 24.0 + 1e-6).check().unwrap();
    for seed in 0..20 {
        let s = minimize(&p, &c, seed, &mut Silent).unwrap();
        assert_eq!(
            s.stop,
            StopReason::Target,
            "seed {seed}: {} {:?}",
            s.cost,
            s.genome
        );
        let expect = [5.0, -5.0, 0.5, 5.0];
        for (x, e) in s.genome.iter().zip(expect) {
            assert!((x - e).abs() < 1e-3, "seed {seed}: {:?}", s.genome);
            assert!((-5.0..=5.0).contains(x));
        }
    }
}

#[test]
fn shifted_sphere_with_asymmetric_bounds() {
    // Genes on very different scales: the operators work in units of each gene's width.
    // Worst of the 20 seeds: 5 762 evaluations.
    let bounds = vec![(0.0, 1e-3), (100.0, 300.0), (-1.0, 4.0)];
    let opt = [2.5e-4, 123.0, 3.0];
    let width = [1e-3, 200.0, 5.0];
    let p = FnProblem::new(bounds, move |x: &[f64]| {
        (0..3).map(|i| ((x[i] - opt[i]) / width[i]).powi(2)).sum()
    });
    let c = config(40, 7_500, 1e-8).check().unwrap();
    for seed in 0..20 {
        let s = minimize(&p, &c, seed, &mut Silent).unwrap();
        assert_eq!(
            s.stop,
            StopReason::Target,
            "seed {seed}: {} {:?}",
            s.cost,
            s.genome
        );
        for i in 0..3 {
            assert!(
                (s.genome[i] - opt[i]).abs() < 1e-4 * width[i],
                "seed {seed}: {:?}",
                s.genome
            );
        }
    }
}

#[test]
fn optimum_on_the_bounds_is_approached_with_reflection() {
    // Same box optimum as above; mirroring never lands exactly on a bound, so it gets close
    // rather than exact. Worst of the 20 seeds: 5 922 evaluations.
    let centre = [7.0, -9.0, 0.5, 7.0];
    let p = FnProblem::new(vec![(-5.0, 5.0); 4], move |x: &[f64]| {
        x.iter().zip(centre).map(|(v, c)| (v - c) * (v - c)).sum()
    });
    let c = GaConfigRaw {
        bound_repair: BoundRepair::Reflect,
        ..config(40, 8_000, 24.0 + 1e-2)
    }
    .check()
    .unwrap();
    for seed in 0..20 {
        let s = minimize(&p, &c, seed, &mut Silent).unwrap();
        assert_eq!(
            s.stop,
            StopReason::Target,
            "seed {seed}: {} {:?}",
            s.cost,
            s.genome
        );
        for (x, e) in s.genome.iter().zip([5.0, -5.0, 0.5, 5.0]) {
            assert!((x - e).abs() < 0.05, "seed {seed}: {:?}", s.genome);
        }
    }
}
