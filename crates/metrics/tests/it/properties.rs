//! Invariants of the metrics, distances and histograms, checked on random samples (proptest),
//! with cross-checks against slower textbook formulas.

use metrics::{
    Bins, ErrorSummary, Histogram, Summary, ks_statistic, per_step_summary, rmse, wasserstein1,
};
use proptest::prelude::*;

/// Samples of moderate size and range, where the tolerances below hold.
fn sample() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-100.0f64..100.0, 1..60)
}

/// Samples with many ties: small integers.
fn tied() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec((-5i32..5).prop_map(f64::from), 1..40)
}

/// Absolute tolerance for sums of up to a few hundred terms of magnitude ≤ ~200.
const TOL: f64 = 1e-9;

/// The empirical distribution function of `s` at `x`.
fn ecdf(s: &[f64], x: f64) -> f64 {
    s.iter().filter(|&&v| v <= x).count() as f64 / s.len() as f64
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn w1_of_a_sample_with_itself_is_zero(a in sample()) {
        prop_assert_eq!(wasserstein1(&a, &a).unwrap(), 0.0);
    }

    #[test]
    fn w1_is_symmetric_and_non_negative(a in sample(), b in sample()) {
        let ab = wasserstein1(&a, &b).unwrap();
        let ba = wasserstein1(&b, &a).unwrap();
        prop_assert!(ab >= 0.0);
        prop_assert!((ab - ba).abs() <= TOL, "{ab} vs {ba}");
    }

    #[test]
    fn w1_of_a_shift_is_the_shift(a in sample(), c in -50.0f64..50.0) {
        let b: Vec<f64> = a.iter().map(|v| v + c).collect();
        let d = wasserstein1(&a, &b).unwrap();
        prop_assert!((d - c.abs()).abs() <= TOL, "W1 = {d}, shift {c}");
    }

    #[test]
    fn w1_equals_the_sorted_pairing_for_equal_sizes(
        (a, b) in (1usize..50).prop_flat_map(|n| (
            prop::collection::vec(-100.0f64..100.0, n),
            prop::collection::vec(-100.0f64..100.0, n),
        ))
    ) {
        // Equal sizes: W1 = mean |a₍ᵢ₎ − b₍ᵢ₎| over the order statistics.
        let (mut sa, mut sb) = (a.clone(), b.clone());
        sa.sort_by(f64::total_cmp);
        sb.sort_by(f64::total_cmp);
        let direct = sa.iter().zip(&sb).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64;
        let d = wasserstein1(&a, &b).unwrap();
        prop_assert!((d - direct).abs() <= TOL, "{d} vs {direct}");
    }

    #[test]
    fn w1_matches_replication_for_unequal_sizes(a in sample(), b in sample()) {
        // Repeating a sample k times leaves its distribution unchanged: replicate both to the
        // common size n·m and compare with the equal-size pairing.
        let (n, m) = (a.len(), b.len());
        let mut ra: Vec<f64> = a.iter().flat_map(|&v| std::iter::repeat_n(v, m)).collect();
        let mut rb: Vec<f64> = b.iter().flat_map(|&v| std::iter::repeat_n(v, n)).collect();
        ra.sort_by(f64::total_cmp);
        rb.sort_by(f64::total_cmp);
        let direct = ra.iter().zip(&rb).map(|(x, y)| (x - y).abs()).sum::<f64>() / (n * m) as f64;
        let d = wasserstein1(&a, &b).unwrap();
        prop_assert!((d - direct).abs() <= 1e-8, "{d} vs {direct}");
    }

    #[test]
    fn ks_is_in_unit_interval_symmetric_and_zero_on_itself(a in tied(), b in sample()) {
        let d = ks_statistic(&a, &b).unwrap();
        prop_assert!((0.0..=1.0).contains(&d));
        prop_assert_eq!(d, ks_statistic(&b, &a).unwrap());
        prop_assert_eq!(ks_statistic(&a, &a).unwrap(), 0.0);
        prop_assert_eq!(ks_statistic(&b, &b).unwrap(), 0.0);
    }

    #[test]
    fn ks_equals_brute_force_sup(a in tied(), b in tied()) {
        // The sup is attained at a sample point: check every one.
        let brute = a
            .iter()
            .chain(&b)
            .map(|&x| (ecdf(&a, x) - ecdf(&b, x)).abs())
            .fold(0.0, f64::max);
        let d = ks_statistic(&a, &b).unwrap();
        prop_assert!((d - brute).abs() <= 1e-12, "{d} vs {brute}");
    }

    #[test]
    fn error_metrics_order_and_identity(p in sample(), noise in sample()) {
        let n = p.len().min(noise.len());
        let a: Vec<f64> = p[..n].iter().zip(&noise[..n]).map(|(x, e)| x + e / 10.0).collect();
        let s = ErrorSummary::of(&p[..n], &a).unwrap();
        // RMSE ≥ MAE ≥ |bias| (power-mean and triangle inequalities).
        prop_assert!(s.rmse + TOL >= s.mae && s.mae + TOL >= s.bias.abs());
        prop_assert_eq!(rmse(&a, &a).unwrap(), 0.0);
    }

    #[test]
    fn per_step_rmse_recombines_to_overall(
        (p, a, h) in (1usize..6, 1usize..10).prop_flat_map(|(h, w)| (
            prop::collection::vec(-10.0f64..10.0, h * w),
            prop::collection::vec(-10.0f64..10.0, h * w),
            Just(h),
        ))
    ) {
        // Every step has the same number of windows: overall MSE is the mean of step MSEs.
        let steps = per_step_summary(&p, &a, h).unwrap();
        let mse = steps.iter().map(|s| s.rmse * s.rmse).sum::<f64>() / h as f64;
        let overall = rmse(&p, &a).unwrap();
        prop_assert!((mse.sqrt() - overall).abs() <= TOL);
    }

    #[test]
    fn histogram_accounts_for_every_value(
        v in prop::collection::vec(prop_oneof![
            8 => -20.0f64..20.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
        ], 0..80),
        bins in 1usize..20,
    ) {
        let h = Histogram::uniform(&v, -10.0, 10.0, bins).unwrap();
        prop_assert_eq!(h.in_range() + h.below() + h.above() + h.non_finite(), v.len());
        let expected_nan = v.iter().filter(|x| !x.is_finite()).count();
        prop_assert_eq!(h.non_finite(), expected_nan);
        if h.in_range() > 0 {
            let integral: f64 = h
                .densities()
                .iter()
                .zip(h.edges().windows(2))
                .map(|(d, w)| d * (w[1] - w[0]))
                .sum();
            prop_assert!((integral - 1.0).abs() <= 1e-12);
        }
    }

    #[test]
    fn summary_is_ordered(v in sample(), bins in 1usize..30) {
        let s = Summary::of(&v, bins).unwrap();
        prop_assert!(s.min <= s.median && s.median <= s.max);
        prop_assert!(s.min - TOL <= s.mean && s.mean <= s.max + TOL);
        prop_assert!(s.std >= 0.0);
        let b = Bins::covering(&[&v], bins).unwrap();
        prop_assert!(b.lo() <= s.mode_from_histogram && s.mode_from_histogram <= b.hi());
    }
}
