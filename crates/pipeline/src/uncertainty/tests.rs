//! The choice of ACI's step size on the calibration folds, the adaptation guard's test, and
//! the oracle's outcomes.

use super::adapt::{oracle_outcome, significant_gain};
use super::intervals::{CalFolds, choose_gamma};
use super::*;

#[test]
fn a_run_that_does_not_replay_has_no_oracle_and_other_errors_stop_the_stage() {
    let mismatch = || {
        Err(dataset::DatasetError::ReplayMismatch {
            run_id: "p01-r2".into(),
            step: 7,
            what: "spoiled".into(),
        })
    };
    let row = oracle_outcome("p01-r2", Ok(Some(0.1)), Ok(Some(0.2)), Ok(Some(0.3))).unwrap();
    assert_eq!(
        row,
        Some(OracleRow {
            run: 0.1,
            participant: 0.2,
            population: 0.3
        })
    );
    assert_eq!(
        oracle_outcome("p01-r2", mismatch(), mismatch(), mismatch()).unwrap(),
        None
    );
    let config = || {
        Err(dataset::DatasetError::Config {
            field: "oracle.paths".into(),
            value: 1.0,
            reason: "must lie in 2..=4096",
        })
    };
    let e = oracle_outcome("p01-r2", Ok(Some(0.1)), config(), Ok(Some(0.3))).unwrap_err();
    assert!(
        e.to_string().contains("p01-r2") && e.to_string().contains("oracle.paths"),
        "{e}"
    );
    let e = oracle_outcome("p01-r2", Ok(None), Ok(Some(0.2)), Ok(Some(0.3))).unwrap_err();
    assert!(e.to_string().contains("no oracle windows"), "{e}");
}

/// Two runs of `n` one-step windows, one per driver (fold 0 then fold 1), centre 0, whose
/// absolute errors are the golden-ratio sequence `frac(0.5 + i·0.618…)` (evenly spread over
/// [0, 1) in any stretch, all distinct) times the run's scale.
fn two_runs(n: usize, scales: [f64; 2]) -> (Vec<f64>, Vec<f64>, CalFolds) {
    let mut actual = Vec::new();
    for s in scales {
        actual.extend((0..n).map(|i| s * (0.5 + i as f64 * 0.618_033_988_749_895).fract()));
    }
    let folds = CalFolds {
        origin_s: (0..2 * n).map(|i| (i % n) as f64).collect(),
        runs: vec![n, n],
        fold: vec![0, 1],
    };
    (vec![0.0; 2 * n], actual, folds)
}

#[test]
fn a_drift_between_drivers_asks_for_a_larger_step() {
    // Errors 1.5 times larger in one fold: split intervals from the other fold cover far
    // too little or too much, and only a fast-moving level corrects it within 400 windows,
    // at either level.
    let (center, actual, folds) = two_runs(400, [1.0, 1.5]);
    let g = choose_gamma(&actual, &center, None, &actual, &folds, &[1.0]).unwrap();
    assert!(g.iter().all(|&g| g >= 0.01), "γ = {g:?}");
    // The same errors in both folds: every γ covers alike, and ties go to the smallest.
    let (center, actual, folds) = two_runs(400, [1.0, 1.0]);
    let g = choose_gamma(&actual, &center, None, &actual, &folds, &[1.0]).unwrap();
    assert!(g.iter().all(|&g| g <= ACI_GAMMA), "γ = {g:?}");
}

#[test]
fn the_guard_accepts_a_steady_gain_and_refuses_noise() {
    // 40 windows, 4 blocks. A gain of 0.1 (m/s)² in every window, with the block means
    // 0.1 ± 0.01: t ≈ 17.
    let pop: Vec<f64> = (0..40).map(|i| 1.0 + 0.01 * f64::from(i % 3)).collect();
    let steady: Vec<f64> = pop
        .iter()
        .enumerate()
        .map(|(i, p)| p - 0.1 + if i < 10 { 0.01 } else { 0.0 })
        .collect();
    assert!(significant_gain(&pop, &steady));
    // Block means +0.5, −0.4, +0.5, −0.4: mean 0.05 against a standard error of 0.26.
    let noisy: Vec<f64> = pop
        .iter()
        .enumerate()
        .map(|(i, p)| p - if (i / 10) % 2 == 0 { 0.5 } else { -0.4 })
        .collect();
    assert!(!significant_gain(&pop, &noisy));
    // A steady loss, and fewer than two whole blocks, are never accepted.
    let worse: Vec<f64> = steady.iter().map(|a| a + 0.2).collect();
    assert!(!significant_gain(&pop, &worse));
    assert!(!significant_gain(&pop[..19], &steady[..19]));
}

#[test]
fn one_driver_cannot_choose_and_gets_the_default() {
    let (center, actual, mut folds) = two_runs(50, [1.0, 3.0]);
    folds.fold = vec![0, 0];
    let g = choose_gamma(&actual, &center, None, &actual, &folds, &[1.0]).unwrap();
    assert_eq!(g, [ACI_GAMMA; 2]);
}
