//! DtACI: a case traced by hand, one expert against ACI bit for bit (proptest), the weighted
//! levels against a direct transcription of the authors' algorithm, coverage under a shift of
//! the error scale, the restart per run, and one test per refused setting.

use metrics::MetricsError;
use metrics::probabilistic::{
    AdaptiveConfigRaw, DtAciConfigRaw, OnlineForecasts, adaptive_intervals, dtaci_intervals,
    interval_scores,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Calibration scores 1, 2, 3, 4 of a one-step horizon.
const CAL: [f64; 4] = [1.0, 2.0, 3.0, 4.0];

/// One-step forecasts centred at 0, a window a second, outcomes known a second later.
fn forecasts<'a>(actual: &'a [f64], origin: &'a [f64], runs: &'a [usize]) -> OnlineForecasts<'a> {
    OnlineForecasts {
        center: &ZEROS[..actual.len()],
        scale: None,
        actual,
        origin_s: origin,
        lead_s: &[1.0],
        runs,
    }
}

static ZEROS: [f64; 64] = [0.0; 64];

#[test]
fn two_experts_traced_by_hand() {
    // α = .5, γ = (.25, .5), η = 1, σ = 0; radius = the ⌈5(1 − a)⌉-th smallest of 1…4.
    // w0: levels (.5, .5), weights (.5, .5): a = .5 → rank 3 → 3. Outcome 5 beats every score:
    //     β = 0, both losses .5(0 − .5) + .5 = .25, weights stay equal; both miss:
    //     levels (.375, .25).
    // w1: a = .3125 → rank ⌈3.44⌉ = 4 → 4. Outcome 0: β = 1, losses .5·.625 = .3125 and
    //     .5·.75 = .375, so p₁ = 1 / (1 + e^−.0625); both intervals (radius 4) cover:
    //     levels (.5, .5).
    // w2: a = .5 → 3.
    let cfg = DtAciConfigRaw {
        alpha: 0.5,
        gammas: vec![0.25, 0.5],
        eta: 1.0,
        sigma: 0.0,
    }
    .check()
    .unwrap();
    let out = dtaci_intervals(
        &cfg,
        &CAL,
        &forecasts(&[5.0, 0.0, 0.0], &[0.0, 1.0, 2.0], &[3]),
    )
    .unwrap();
    assert_eq!(out.online.intervals.hi, vec![3.0, 4.0, 3.0]);
    assert_eq!(out.online.saturated, vec![0.0]);
    assert!((out.online.mean_alpha[0] - (0.5 + 0.3125 + 0.5) / 3.0).abs() < 1e-15);
    let p1 = 1.0 / (1.0 + (-0.0625f64).exp());
    let g2 = p1 * 0.25 + (1.0 - p1) * 0.5;
    assert!((out.mean_gamma[0] - (0.375 + 0.375 + g2) / 3.0).abs() < 1e-15);
}

#[test]
fn every_run_starts_again_with_uniform_weights() {
    let cfg = DtAciConfigRaw::with_alpha(0.5).check().unwrap();
    let actual = [9.0, 0.5, 3.5, 9.0, 0.5, 3.5];
    let out = dtaci_intervals(
        &cfg,
        &CAL,
        &forecasts(&actual, &[0.0, 1.0, 2.0, 0.0, 1.0, 2.0], &[3, 3]),
    )
    .unwrap();
    let hi = &out.online.intervals.hi;
    assert_eq!(hi[..3], hi[3..]);
}

/// Random one-step scores within the calibration range (no ties, no saturation), `t` windows.
fn random_case(seed: u64, t: usize, shift: f64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cal: Vec<f64> = (0..200).map(|_| 0.01 + rng.random::<f64>()).collect();
    let actual = (0..t)
        .map(|_| shift * (0.011 + 0.98 * rng.random::<f64>()))
        .collect();
    (cal, actual)
}

/// The authors' algorithm transcribed directly, on the levels `β_t` of the outcomes (the
/// reference implementation's `betas`): the issued levels.
fn reference_levels(alpha: f64, gammas: &[f64], eta: f64, sigma: f64, betas: &[f64]) -> Vec<f64> {
    let k = gammas.len();
    let mut levels = vec![alpha; k];
    let mut w = vec![1.0; k];
    let mut out = Vec::new();
    for &b in betas {
        let total: f64 = w.iter().sum();
        let p: Vec<f64> = w.iter().map(|x| x / total).collect();
        out.push(p.iter().zip(&levels).map(|(p, l)| p * l).sum::<f64>());
        let loss: Vec<f64> = levels
            .iter()
            .map(|l| alpha * (b - l) - (b - l).min(0.0))
            .collect();
        for i in 0..k {
            levels[i] += gammas[i] * (alpha - f64::from(u8::from(levels[i] > b)));
        }
        let bar: Vec<f64> = p
            .iter()
            .zip(&loss)
            .map(|(p, l)| p * (-eta * l).exp())
            .collect();
        let sum: f64 = bar.iter().sum();
        w = bar
            .iter()
            .map(|x| (1.0 - sigma) * x / sum + sigma / k as f64)
            .collect();
    }
    out
}

#[test]
fn the_issued_levels_are_the_reference_algorithms() {
    let (cal, actual) = random_case(3, 400, 0.7);
    let mut sorted = cal.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len() as f64;
    let betas: Vec<f64> = actual
        .iter()
        .map(|s| 1.0 - sorted.partition_point(|c| c < s) as f64 / (n + 1.0))
        .collect();
    let cfg = DtAciConfigRaw::with_alpha(0.1).check().unwrap();
    let reference = reference_levels(0.1, cfg.gammas(), 2.72, 0.001, &betas);
    let origin: Vec<f64> = (0..actual.len()).map(|i| i as f64).collect();
    let center = vec![0.0; actual.len()];
    let f = OnlineForecasts {
        center: &center,
        scale: None,
        actual: &actual,
        origin_s: &origin,
        lead_s: &[1.0],
        runs: &[actual.len()],
    };
    let out = dtaci_intervals(&cfg, &cal, &f).unwrap();
    let mean = reference.iter().sum::<f64>() / reference.len() as f64;
    assert!((out.online.mean_alpha[0] - mean).abs() < 1e-12);
    for (t, (a, hi)) in reference.iter().zip(&out.online.intervals.hi).enumerate() {
        let rank = ((n + 1.0) * (1.0 - a)).ceil() as usize;
        assert_eq!(
            *hi,
            sorted[rank.clamp(1, sorted.len()) - 1],
            "window {t}, level {a}"
        );
    }
}

/// Online 90 % or 50 % coverage of DtACI over `t` windows whose errors are `shift` times the
/// calibration's, and the mean weighted step size.
fn coverage_under_shift(seed: u64, shift: f64, alpha: f64, t: usize) -> (f64, f64) {
    let (cal, actual) = random_case(seed, t, shift);
    let origin: Vec<f64> = (0..t).map(|i| i as f64).collect();
    let center = vec![0.0; t];
    let f = OnlineForecasts {
        center: &center,
        scale: None,
        actual: &actual,
        origin_s: &origin,
        lead_s: &[1.0],
        runs: &[t],
    };
    let cfg = DtAciConfigRaw::with_alpha(alpha).check().unwrap();
    let out = dtaci_intervals(&cfg, &cal, &f).unwrap();
    let iv = &out.online.intervals;
    let c = interval_scores(&iv.lo, &iv.hi, &actual).unwrap().coverage;
    (c, out.mean_gamma[0])
}

#[test]
fn a_shift_moves_the_weight_to_larger_steps() {
    // Errors 0.6× the calibration's: split conformal would cover 100 % at 90 %. The weights
    // leave the smallest steps, which cannot correct that within the run.
    let (c, g) = coverage_under_shift(1, 0.6, 0.1, 2000);
    assert!((c - 0.9).abs() < 0.02, "coverage {c}");
    assert!(g > 0.008, "mean γ {g}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Over 3000 windows the share of misses stays within 2 points of the target at both
    /// levels, whatever the scale of the errors within the calibration range.
    #[test]
    fn online_coverage_tracks_the_target(
        seed in 0u64..1_000_000,
        shift in 0.5f64..1.0,
        alpha in prop::sample::select(vec![0.1, 0.5]),
    ) {
        let (c, _) = coverage_under_shift(seed, shift, alpha, 3000);
        prop_assert!((c - (1.0 - alpha)).abs() < 0.02, "coverage {c} at α = {alpha}");
    }

    /// One expert (σ = 0, so its weight stays exactly 1) is ACI at its step size, bit for
    /// bit, delays and runs included.
    #[test]
    fn one_expert_is_aci(
        seed in 0u64..1_000_000,
        gamma in 0.001f64..0.5,
        alpha in prop::sample::select(vec![0.1, 0.5]),
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h = 2;
        let cal: Vec<f64> = (0..50 * h).map(|_| rng.random::<f64>()).collect();
        let n = 120;
        let center: Vec<f64> = (0..n * h).map(|_| rng.random::<f64>() * 10.0).collect();
        let scale: Vec<f64> = (0..n * h).map(|_| 0.5 + rng.random::<f64>()).collect();
        let actual: Vec<f64> = center
            .iter()
            .map(|c| c + 2.0 * rng.random::<f64>() - 1.0)
            .collect();
        let origin: Vec<f64> = (0..n).map(|i| (i % 60) as f64 * 0.5).collect();
        let f = OnlineForecasts {
            center: &center,
            scale: Some(&scale),
            actual: &actual,
            origin_s: &origin,
            lead_s: &[1.0, 2.0],
            runs: &[60, 60],
        };
        let aci = adaptive_intervals(&AdaptiveConfigRaw { alpha, gamma }.check().unwrap(), &cal, &f)
            .unwrap();
        let dt = DtAciConfigRaw { alpha, gammas: vec![gamma], eta: 2.72, sigma: 0.0 }
            .check()
            .unwrap();
        let out = dtaci_intervals(&dt, &cal, &f).unwrap();
        prop_assert_eq!(&out.online, &aci);
        // A mean of n equal terms, up to the rounding of the sum.
        for g in out.mean_gamma {
            prop_assert!((g - gamma).abs() <= 1e-12 * gamma, "mean γ {g} against {gamma}");
        }
    }
}

#[test]
fn refuses_settings_out_of_range() {
    let ok = DtAciConfigRaw::with_alpha(0.1);
    for alpha in [0.0, 1.0, f64::NAN] {
        let e = DtAciConfigRaw {
            alpha,
            ..ok.clone()
        }
        .check()
        .unwrap_err();
        assert!(matches!(e, MetricsError::Alpha { .. }), "{e}");
    }
    for gammas in [vec![], vec![0.01, 0.0], vec![1.5], vec![f64::NAN]] {
        let e = DtAciConfigRaw {
            gammas,
            ..ok.clone()
        }
        .check()
        .unwrap_err();
        assert!(
            matches!(
                e,
                MetricsError::Invalid {
                    field: "gammas",
                    ..
                }
            ),
            "{e}"
        );
    }
    for eta in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        let e = DtAciConfigRaw { eta, ..ok.clone() }.check().unwrap_err();
        assert!(
            matches!(e, MetricsError::Invalid { field: "eta", .. }),
            "{e}"
        );
    }
    for sigma in [-0.1, 1.0, f64::NAN] {
        let e = DtAciConfigRaw {
            sigma,
            ..ok.clone()
        }
        .check()
        .unwrap_err();
        assert!(
            matches!(e, MetricsError::Invalid { field: "sigma", .. }),
            "{e}"
        );
    }
}

#[test]
fn refuses_the_inputs_aci_refuses() {
    let cfg = DtAciConfigRaw::with_alpha(0.1).check().unwrap();
    let e = dtaci_intervals(&cfg, &[], &forecasts(&[0.0], &[0.0], &[1])).unwrap_err();
    assert!(matches!(e, MetricsError::Empty { .. }), "{e}");
    let e = dtaci_intervals(&cfg, &CAL, &forecasts(&[0.0, 0.0], &[1.0, 0.0], &[2])).unwrap_err();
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
    let e = dtaci_intervals(&cfg, &CAL, &forecasts(&[0.0, 0.0], &[0.0, 1.0], &[1])).unwrap_err();
    assert!(matches!(e, MetricsError::LengthMismatch { .. }), "{e}");
}
