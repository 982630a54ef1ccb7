//! Adaptive conformal inference: radii and working levels traced by hand (the arithmetic in the
//! comments), the delay of the feedback, the restart per run, the limit γ → 0 against split
//! conformal, long-run coverage under a shift of the error scale (proptest over seeds and
//! shifts), and one test per refusal.

use metrics::MetricsError;
use metrics::probabilistic::{
    AdaptiveConfigRaw, ConformalMode, ConformalRadii, OnlineForecasts, adaptive_intervals,
    interval_scores,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Calibration scores 1, 2, 3, 4 of a one-step horizon.
const CAL: [f64; 4] = [1.0, 2.0, 3.0, 4.0];

/// Half-widths of the online intervals around centre 0 for outcomes `actual`, one window a
/// second, outcomes known `lead` s later, runs `runs`.
fn radii(alpha: f64, gamma: f64, actual: &[f64], lead: f64, runs: &[usize]) -> (Vec<f64>, f64) {
    let cfg = AdaptiveConfigRaw { alpha, gamma }.check().unwrap();
    let center = vec![0.0; actual.len()];
    let origin: Vec<f64> = (0..actual.len()).map(|i| i as f64).collect();
    let f = OnlineForecasts {
        center: &center,
        scale: None,
        actual,
        origin_s: &origin,
        lead_s: &[lead],
        runs,
    };
    let out = adaptive_intervals(&cfg, &CAL, &f).unwrap();
    (out.intervals.hi.clone(), out.saturated[0])
}

#[test]
fn working_level_traced_by_hand() {
    // n = 4, radius = the ⌈5(1 − a)⌉-th smallest score.
    // w0: a = .5, rank ⌈2.5⌉ = 3 → 3; outcome 5 misses.
    // w1: a = .5 + .25(.5 − 1) = .375, rank ⌈3.125⌉ = 4 → 4; 5 misses.
    // w2: a = .25, rank ⌈3.75⌉ = 4 → 4; 0 hits.
    // w3: a = .25 + .25·.5 = .375 → 4; 0 hits.   w4: a = .5 → 3.
    let actual = [5.0, 5.0, 0.0, 0.0, 0.0];
    let cfg = AdaptiveConfigRaw {
        alpha: 0.5,
        gamma: 0.25,
    }
    .check()
    .unwrap();
    let origin = [0.0, 1.0, 2.0, 3.0, 4.0];
    let f = OnlineForecasts {
        center: &[0.0; 5],
        scale: None,
        actual: &actual,
        origin_s: &origin,
        lead_s: &[1.0],
        runs: &[5],
    };
    let out = adaptive_intervals(&cfg, &CAL, &f).unwrap();
    assert_eq!(out.intervals.hi, vec![3.0, 4.0, 4.0, 4.0, 3.0]);
    assert_eq!(out.intervals.lo, vec![-3.0, -4.0, -4.0, -4.0, -3.0]);
    assert_eq!(out.saturated, vec![0.0]);
    // (.5 + .375 + .25 + .375 + .5) / 5.
    assert!((out.mean_alpha[0] - 0.4).abs() < 1e-15);
}

#[test]
fn a_level_at_or_below_zero_holds_the_largest_score_and_is_counted() {
    // γ = 1: w0 a = .5 → 3, miss; w1 a = 0 → saturated 4, miss; w2 a = −.5 → saturated 4, hit;
    // w3 a = 0 → saturated 4, hit; w4 a = .5 → 3.
    let (hi, sat) = radii(0.5, 1.0, &[5.0, 5.0, 0.0, 0.0, 0.0], 1.0, &[5]);
    assert_eq!(hi, vec![3.0, 4.0, 4.0, 4.0, 3.0]);
    assert!((sat - 0.6).abs() < 1e-15);
}

#[test]
fn a_level_at_or_above_one_gives_radius_zero() {
    // γ = 1, α = .5: hits raise a by .5 each: w0 .5 → 3, w1 1.0 → 0, w2 1.5 → 0.
    let (hi, _) = radii(0.5, 1.0, &[0.0, 0.0, 0.0], 1.0, &[3]);
    assert_eq!(hi, vec![3.0, 0.0, 0.0]);
}

#[test]
fn an_outcome_is_fed_back_only_once_known() {
    // Lead 2.5 s, a window a second, every outcome a miss: w0–w2 see no outcome (a = .5 → 3);
    // w3 sees w0's (a = .375 → 4), w4 w1's (.25 → 4), w5 w2's (.125: rank ⌈4.375⌉ = 5 > 4,
    // saturated → 4).
    let (hi, sat) = radii(0.5, 0.25, &[9.0; 6], 2.5, &[6]);
    assert_eq!(hi, vec![3.0, 3.0, 3.0, 4.0, 4.0, 4.0]);
    assert!((sat - 1.0 / 6.0).abs() < 1e-15);
}

#[test]
fn every_run_starts_again_at_the_target_level() {
    // Two runs of two windows, all misses: each run goes 3, 4.
    let (hi, _) = radii(0.5, 0.25, &[9.0; 4], 1.0, &[2, 2]);
    assert_eq!(hi, vec![3.0, 4.0, 3.0, 4.0]);
}

#[test]
fn with_a_vanishing_step_the_intervals_are_the_split_conformal_ones() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (h, n_cal, n) = (3, 203, 150); // 204 · 0.9 = 183.6: far from an integer rank.
    let cal: Vec<f64> = (0..n_cal * h).map(|_| rng.random::<f64>() * 2.0).collect();
    let center: Vec<f64> = (0..n * h).map(|_| rng.random::<f64>() * 30.0).collect();
    let scale: Vec<f64> = (0..n * h).map(|_| 0.1 + rng.random::<f64>()).collect();
    let actual: Vec<f64> = center
        .iter()
        .zip(&scale)
        .map(|(c, s)| c + s * (rng.random::<f64>() * 4.0 - 2.0))
        .collect();
    let origin: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let cfg = AdaptiveConfigRaw {
        alpha: 0.1,
        gamma: 1e-12,
    }
    .check()
    .unwrap();
    let f = OnlineForecasts {
        center: &center,
        scale: Some(&scale),
        actual: &actual,
        origin_s: &origin,
        lead_s: &[1.0, 2.0, 3.0],
        runs: &[100, 50],
    };
    let online = adaptive_intervals(&cfg, &cal, &f).unwrap();
    let split = ConformalRadii::calibrate(&cal, h, 0.1, ConformalMode::Marginal)
        .unwrap()
        .intervals_scaled(&center, &scale)
        .unwrap();
    assert_eq!(online.intervals, split);
    assert_eq!(online.saturated, vec![0.0; 3]);
}

/// Coverage of the split-conformal and the online 90 % intervals over one sequence of `t`
/// windows whose errors are `shift` times the calibration's (uniform on [0, 1]).
fn coverage_under_shift(seed: u64, shift: f64, alpha: f64, gamma: f64, t: usize) -> (f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cal: Vec<f64> = (0..2000).map(|_| rng.random::<f64>()).collect();
    let center = vec![0.0; t];
    let actual: Vec<f64> = (0..t)
        .map(|_| {
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            sign * shift * rng.random::<f64>()
        })
        .collect();
    let origin: Vec<f64> = (0..t).map(|i| i as f64).collect();
    let cfg = AdaptiveConfigRaw { alpha, gamma }.check().unwrap();
    let f = OnlineForecasts {
        center: &center,
        scale: None,
        actual: &actual,
        origin_s: &origin,
        lead_s: &[1.0],
        runs: &[t],
    };
    let online = adaptive_intervals(&cfg, &cal, &f).unwrap().intervals;
    let r = ConformalRadii::calibrate(&cal, 1, alpha, ConformalMode::Marginal)
        .unwrap()
        .radii[0];
    let lo: Vec<f64> = vec![-r; t];
    let hi: Vec<f64> = vec![r; t];
    let split = interval_scores(&lo, &hi, &actual).unwrap().coverage;
    let aci = interval_scores(&online.lo, &online.hi, &actual)
        .unwrap()
        .coverage;
    (split, aci)
}

#[test]
fn online_intervals_correct_a_shift_that_split_conformal_misses() {
    // Errors 0.6× the calibration's: the split 90 % interval covers every outcome (radius
    // ≈ 0.9 > 0.6), the online one comes back to about 90 %.
    let (split, aci) = coverage_under_shift(1, 0.6, 0.1, 0.02, 4000);
    assert_eq!(split, 1.0);
    assert!((aci - 0.9).abs() < 0.02, "online coverage {aci}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Over 4000 windows with γ = 0.02 the miss share is within about
    /// (max(α, 1 − α) + γ) / (γ·T) ≈ 0.012 of α when the level stays in range; 0.02 allows for
    /// the rare saturated step (errors at most 1.04× the largest calibration score).
    #[test]
    fn online_coverage_tracks_the_target(
        seed in 0u64..1_000_000,
        shift in 0.5f64..1.04,
        alpha in prop::sample::select(vec![0.1, 0.5]),
    ) {
        let (_, aci) = coverage_under_shift(seed, shift, alpha, 0.02, 4000);
        prop_assert!((aci - (1.0 - alpha)).abs() < 0.02, "coverage {aci} at α = {alpha}");
    }
}

/// `adaptive_intervals` on the inputs of [`radii`], some replaced.
fn call(
    cal: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    origin: &[f64],
    lead: &[f64],
    runs: &[usize],
) -> MetricsError {
    let cfg = AdaptiveConfigRaw {
        alpha: 0.1,
        gamma: 0.005,
    }
    .check()
    .unwrap();
    let f = OnlineForecasts {
        center,
        scale,
        actual,
        origin_s: origin,
        lead_s: lead,
        runs,
    };
    adaptive_intervals(&cfg, cal, &f).unwrap_err()
}

#[test]
fn refuses_levels_and_step_sizes_out_of_range() {
    for alpha in [0.0, 1.0, -0.1, f64::NAN] {
        let e = AdaptiveConfigRaw { alpha, gamma: 0.1 }.check().unwrap_err();
        assert!(matches!(e, MetricsError::Alpha { .. }), "{e}");
    }
    for gamma in [0.0, -0.01, 1.5, f64::NAN, f64::INFINITY] {
        let e = AdaptiveConfigRaw { alpha: 0.1, gamma }.check().unwrap_err();
        assert!(
            matches!(e, MetricsError::Invalid { field: "gamma", .. }),
            "{e}"
        );
    }
}

#[test]
fn refuses_bad_calibration_scores() {
    let ok = ([0.0], [0.0], [0.0], [1.0], [1usize]);
    let e = call(&[], &ok.0, None, &ok.1, &ok.2, &ok.3, &ok.4);
    assert!(matches!(e, MetricsError::Empty { .. }), "{e}");
    let e = call(&[1.0, -1.0], &ok.0, None, &ok.1, &ok.2, &ok.3, &ok.4);
    assert!(
        matches!(e, MetricsError::NegativeScore { index: 1, .. }),
        "{e}"
    );
    let e = call(&[1.0, f64::NAN], &ok.0, None, &ok.1, &ok.2, &ok.3, &ok.4);
    assert!(matches!(e, MetricsError::NotFinite { index: 1, .. }), "{e}");
    // Two steps of calibration scores need an even count.
    let e = call(
        &[1.0, 2.0, 3.0],
        &[0.0, 0.0],
        None,
        &[0.0, 0.0],
        &[0.0],
        &[1.0, 2.0],
        &[1],
    );
    assert!(matches!(e, MetricsError::Layout { .. }), "{e}");
}

#[test]
fn refuses_bad_forecasts() {
    let cal = [1.0, 2.0];
    let e = call(&cal, &[f64::NAN], None, &[0.0], &[0.0], &[1.0], &[1]);
    assert!(matches!(e, MetricsError::NotFinite { .. }), "{e}");
    let e = call(&cal, &[0.0], None, &[0.0, 1.0], &[0.0], &[1.0], &[1]);
    assert!(matches!(e, MetricsError::LengthMismatch { .. }), "{e}");
    let e = call(&cal, &[0.0], None, &[f64::INFINITY], &[0.0], &[1.0], &[1]);
    assert!(matches!(e, MetricsError::NotFinite { .. }), "{e}");
    let e = call(&cal, &[0.0], Some(&[0.0]), &[0.0], &[0.0], &[1.0], &[1]);
    assert!(matches!(e, MetricsError::Scale { .. }), "{e}");
    let e = call(
        &cal,
        &[0.0],
        Some(&[1.0, 1.0]),
        &[0.0],
        &[0.0],
        &[1.0],
        &[1],
    );
    assert!(matches!(e, MetricsError::LengthMismatch { .. }), "{e}");
}

#[test]
fn refuses_bad_times_and_runs() {
    let cal = [1.0, 2.0];
    let two = [0.0, 0.0];
    let e = call(&cal, &two, None, &two, &[0.0], &[1.0], &[2]);
    assert!(matches!(e, MetricsError::LengthMismatch { .. }), "{e}");
    let e = call(&cal, &two, None, &two, &[0.0, f64::NAN], &[1.0], &[2]);
    assert!(matches!(e, MetricsError::NotFinite { .. }), "{e}");
    let e = call(&cal, &two, None, &two, &[1.0, 0.0], &[1.0], &[2]);
    assert!(
        matches!(
            e,
            MetricsError::Invalid {
                field: "origin_s",
                ..
            }
        ),
        "{e}"
    );
    // A new run may start earlier than the last one ended.
    let cfg = AdaptiveConfigRaw {
        alpha: 0.5,
        gamma: 0.1,
    }
    .check()
    .unwrap();
    let f = OnlineForecasts {
        center: &two,
        scale: None,
        actual: &two,
        origin_s: &[1.0, 0.0],
        lead_s: &[1.0],
        runs: &[1, 1],
    };
    assert!(adaptive_intervals(&cfg, &cal, &f).is_ok());
    let e = call(&cal, &two, None, &two, &[0.0, 1.0], &[-1.0], &[2]);
    assert!(
        matches!(
            e,
            MetricsError::Invalid {
                field: "lead_s",
                ..
            }
        ),
        "{e}"
    );
    let e = call(&cal, &two, None, &two, &[0.0, 1.0], &[1.0], &[1]);
    assert!(matches!(e, MetricsError::LengthMismatch { .. }), "{e}");
}
