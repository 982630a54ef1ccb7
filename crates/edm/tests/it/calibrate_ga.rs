//! Calibration with the real genetic algorithm: noisy EDM runs with known parameters are
//! calibrated back to them, in parallel, deterministically.

use crate::common;

use edm::{
    EdmParams, EdmParamsRaw, SimOptions, calibrate_runs, calibration, default_ga, simulate_run,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use traces::{AdvisoryBasis, Run, RunRules};

fn truths() -> Vec<EdmParams> {
    let base = calibration("moderate").unwrap().params.to_raw();
    [
        (1.9, 2.6, 5.0, 0.8, 1.15),
        (1.2, 3.2, 3.0, -0.5, 0.9),
        (2.5, 2.0, 6.0, 1.5, 1.4),
    ]
    .iter()
    .map(|&(a, b, delta, theta0, c1)| {
        EdmParamsRaw {
            a,
            b,
            delta,
            theta0,
            c1,
            ..base
        }
        .check()
        .unwrap()
    })
    .collect()
}

/// EDM runs over the fixture route against its posted limits, speed noise σ = 0.1 m/s.
fn noisy_runs() -> Vec<Run> {
    let route = common::fixture_route();
    let adv = common::limit_advisory(&route);
    let noise = Normal::new(0.0, 0.1).unwrap();
    truths()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let clean = simulate_run(&route, &adv, p, &SimOptions::default()).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(100 + i as u64);
            let mut ch = clean.into_channels();
            for k in 0..ch.len() {
                ch.v_mps[k] = (ch.v_mps[k] + noise.sample(&mut rng)).max(0.0);
                ch.err_mps[k] = ch.v_mps[k] - ch.v_ref_mps[k];
            }
            Run::new(format!("r{i}"), "d", ch, &RunRules::default()).unwrap()
        })
        .collect()
}

#[test]
fn ga_recovers_known_parameters() {
    let route = common::fixture_route();
    let runs = noisy_runs();
    // A larger budget than the default and the reference (`reference_ga`, 40 × 80): recovery
    // to within the tolerances below is the claim tested, and smaller budgets sometimes settle
    // in a neighbouring basin.
    let ga = calibrate::GaConfigRaw {
        population: 60,
        generations: 120,
        stall_generations: Some(30),
        ..default_ga()
    }
    .check()
    .unwrap();
    let base = truths()[0];
    let fits = calibrate_runs(
        &route,
        &runs,
        AdvisoryBasis::Position,
        &base,
        &ga,
        2024,
        &mut calibrate::Silent,
    );
    // Tolerances: a, b, delta, theta0, c1. b and c1 only show while braking for the five
    // stops, so they are looser than a and theta0.
    let tol = [0.15, 0.3, 1.0, 0.1, 0.15];
    for (fit, truth) in fits.iter().zip(truths()) {
        let fit = fit.as_ref().unwrap();
        // The residual is the noise (σ = 0.1 m/s) plus a little model mismatch.
        assert!(fit.rmse_mps < 0.2, "{}: rmse {}", fit.run_id, fit.rmse_mps);
        let (got, want) = (fit.params.to_genome(), truth.to_genome());
        for g in 0..5 {
            assert!(
                (got[g] - want[g]).abs() <= tol[g],
                "{}: {} = {} (true {})",
                fit.run_id,
                edm::GENES[g],
                got[g],
                want[g]
            );
        }
        assert!(fit.generations <= 120 && fit.evaluations > 0);
    }
    // Same seed, same result on another thread count.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let again = pool.install(|| {
        calibrate_runs(
            &route,
            &runs,
            AdvisoryBasis::Position,
            &base,
            &ga,
            2024,
            &mut calibrate::Silent,
        )
    });
    for (a, b) in fits.iter().zip(&again) {
        assert_eq!(a.as_ref().unwrap(), b.as_ref().unwrap());
    }
}

#[test]
fn the_default_calibration_costs_in_f32_lanes_and_reports_f64_scores() {
    use calibrate::Problem;
    let route = common::fixture_route();
    let runs = noisy_runs();
    let adv = common::limit_advisory(&route);
    let pairs: Vec<(&Run, &traces::Advisory)> = runs.iter().map(|r| (r, &adv)).collect();
    let ga = calibrate::GaConfigRaw {
        population: 16,
        generations: 4,
        ..default_ga()
    }
    .check()
    .unwrap();
    let base = calibration("moderate").unwrap().params;
    let optimizer = calibrate::Optimizer::Ga(ga.clone());
    // Each generation's mean cost per pair: the costs the GA saw, in the lanes it used (the
    // fits themselves can coincide, the best genomes being re-scored in f64).
    type Seen = Vec<(usize, u64)>;
    let with = |precision| {
        let mut seen: Seen = Vec::new();
        let mut obs =
            |i: usize, s: &calibrate::GenerationStats| seen.push((i, s.mean_cost.to_bits()));
        let fits =
            edm::calibrate_pairs_from(&route, &pairs, &base, &optimizer, 7, 0, precision, &mut obs);
        seen.sort_unstable();
        (fits, seen)
    };
    let mut seen: Seen = Vec::new();
    let mut obs = |i: usize, s: &calibrate::GenerationStats| seen.push((i, s.mean_cost.to_bits()));
    let by_default = edm::calibrate_pairs(&route, &pairs, &base, &ga, 7, &mut obs);
    seen.sort_unstable();
    assert_eq!(edm::CALIBRATION_PRECISION, edm::Precision::F32);
    let ((f32, seen32), (f64, seen64)) = (with(edm::Precision::F32), with(edm::Precision::F64));
    // The default is the f32 calibration, bit for bit, in what the GA saw and in the fits.
    assert_eq!(seen, seen32);
    assert_ne!(
        seen32, seen64,
        "the f32 and f64 lanes gave the GA the same costs"
    );
    for ((d, a), (b, run)) in by_default.iter().zip(&f32).zip(f64.iter().zip(&runs)) {
        let (d, a, b) = (
            d.as_ref().unwrap(),
            a.as_ref().unwrap(),
            b.as_ref().unwrap(),
        );
        assert_eq!(d, a);
        // Either way the reported RMSE is the f64 cost of the reported parameters, exactly.
        let fit = edm::EdmFit::new(&route, &adv, run, base);
        for f in [a, b] {
            assert_eq!(f.rmse_mps, fit.cost(&f.params.to_genome()), "{}", f.run_id);
        }
    }
}

/// The GA's early abort through the lockstep evaluator's bound: with the default budget, in
/// both lane precisions and at offsets from the worst to a fifth of the population, the fits
/// are those without it (all but the abort counters); some evaluations are cut short.
#[test]
fn early_abort_gives_the_same_fits() {
    let route = common::fixture_route();
    let runs = noisy_runs();
    let adv = common::limit_advisory(&route);
    let pairs: Vec<(&Run, &traces::Advisory)> = runs.iter().map(|r| (r, &adv)).collect();
    let base = calibration("moderate").unwrap().params;
    let fits = |early_abort, precision| {
        let ga = calibrate::GaConfigRaw {
            generations: 12,
            early_abort,
            ..default_ga()
        }
        .check()
        .unwrap();
        let optimizer = calibrate::Optimizer::Ga(ga);
        edm::calibrate_pairs_from(
            &route,
            &pairs,
            &base,
            &optimizer,
            5,
            0,
            precision,
            &mut calibrate::Silent,
        )
        .into_iter()
        .map(Result::unwrap)
        .collect::<Vec<_>>()
    };
    for precision in [edm::Precision::F32, edm::Precision::F64] {
        let full = fits(None, precision);
        let mut cut = 0;
        for a in [0, 3, 10] {
            for (f, l) in full.iter().zip(fits(Some(a), precision)) {
                assert_eq!((f.aborted, f.reevaluated), (0, 0));
                cut += l.aborted + l.reevaluated;
                let counters_cleared = edm::RunFit {
                    aborted: 0,
                    reevaluated: 0,
                    ..l
                };
                assert_eq!(f, &counters_cleared, "offset {a}, {precision:?}");
            }
        }
        assert!(cut > 0, "{precision:?}: nothing was cut short");
    }
}
