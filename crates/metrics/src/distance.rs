//! Distances between the distributions of two samples, exact for any two sizes.
//!
//! Both work on the empirical distribution functions `F₁`, `F₂` (the share of the sample at or
//! below `x`), by one merge of the sorted samples: no binning, no interpolation. The samples may
//! differ in size; they must be non-empty and finite (a NaN has no place on the axis, so it is
//! refused rather than dropped).

use crate::MetricsError;
use crate::error::check_sample;

/// Sorted copies of both samples, after the checks.
fn sorted_pair(a: &[f64], b: &[f64]) -> Result<(Vec<f64>, Vec<f64>), MetricsError> {
    check_sample("first sample", a)?;
    check_sample("second sample", b)?;
    let mut a = a.to_vec();
    let mut b = b.to_vec();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    Ok((a, b))
}

/// Walks the merged support of two sorted samples. At every distinct value `x` (ascending) calls
/// `f(x, n·m·|F₁(x) − F₂(x)|)` with `F` just after the jump at `x`; integer counts keep the
/// differences exact.
fn sweep(a: &[f64], b: &[f64], mut f: impl FnMut(f64, u128)) {
    let (n, m) = (a.len() as u128, b.len() as u128);
    let (mut i, mut j) = (0usize, 0usize);
    while i < a.len() || j < b.len() {
        let x = match (a.get(i), b.get(j)) {
            (Some(&p), Some(&q)) => p.min(q),
            (Some(&p), None) => p,
            (None, Some(&q)) => q,
            (None, None) => break,
        };
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        f(x, (i as u128 * m).abs_diff(j as u128 * n));
    }
}

/// Wasserstein-1 (earth mover's) distance `∫ |F₁(x) − F₂(x)| dx`, in the unit of the samples.
///
/// Equal to `∫₀¹ |F₁⁻¹(u) − F₂⁻¹(u)| du`, the mean distance mass has to travel to turn one
/// sample into the other. Computed exactly as a sum over the gaps between consecutive distinct
/// values of both samples.
pub fn wasserstein1(a: &[f64], b: &[f64]) -> Result<f64, MetricsError> {
    let (a, b) = sorted_pair(a, b)?;
    let nm = (a.len() as u128 * b.len() as u128) as f64;
    let mut total = 0.0;
    let mut prev: Option<(f64, u128)> = None;
    sweep(&a, &b, |x, d| {
        // |F₁ − F₂| is constant from the previous distinct value up to x.
        if let Some((px, pd)) = prev {
            total += pd as f64 * (x - px);
        }
        prev = Some((x, d));
    });
    Ok(total / nm)
}

/// Two-sample Kolmogorov–Smirnov statistic `sup_x |F₁(x) − F₂(x)|`, in `[0, 1]`.
///
/// The supremum is reached just after a jump of one of the functions, so checking every
/// distinct value of the merged samples gives it exactly (ties across the samples handled).
pub fn ks_statistic(a: &[f64], b: &[f64]) -> Result<f64, MetricsError> {
    let (a, b) = sorted_pair(a, b)?;
    let nm = a.len() as u128 * b.len() as u128;
    let mut best = 0u128;
    sweep(&a, &b, |_, d| best = best.max(d));
    Ok(best as f64 / nm as f64)
}

/// Both distances between two samples, for reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distances {
    /// [`wasserstein1`], unit of the samples.
    pub wasserstein1: f64,
    /// [`ks_statistic`], dimensionless.
    pub ks: f64,
}

impl Distances {
    /// Both distances between `a` and `b`.
    pub fn between(a: &[f64], b: &[f64]) -> Result<Self, MetricsError> {
        Ok(Self {
            wasserstein1: wasserstein1(a, b)?,
            ks: ks_statistic(a, b)?,
        })
    }
}

#[cfg(test)]
mod tests {
    //! Small cases computed by hand.

    use super::*;

    const TOL: f64 = 1e-12;

    #[test]
    fn w1_by_hand() {
        // Point masses: the distance is the gap.
        assert!((wasserstein1(&[0.0], &[3.0]).unwrap() - 3.0).abs() < TOL);
        // {0, 1} vs {0.5}: F₁ − F₂ = ½ on [0, 0.5), −½ on [0.5, 1) → ½·½ + ½·½ = ½.
        assert!((wasserstein1(&[0.0, 1.0], &[0.5]).unwrap() - 0.5).abs() < TOL);
        // {0, 2, 4} vs {1, 3}: |F₁ − F₂| = ⅓, ⅙, ⅙, ⅓ on unit gaps → 1.
        assert!((wasserstein1(&[4.0, 0.0, 2.0], &[3.0, 1.0]).unwrap() - 1.0).abs() < TOL);
        // Order does not matter, duplicates weigh double: {0, 0, 3} vs {0}: ⅓·3 = 1.
        assert!((wasserstein1(&[0.0, 3.0, 0.0], &[0.0]).unwrap() - 1.0).abs() < TOL);
    }

    #[test]
    fn ks_by_hand() {
        assert_eq!(ks_statistic(&[0.0], &[1.0]).unwrap(), 1.0);
        // {1, 2, 3, 4} vs {3, 4, 5}: at x = 2, F₁ = ½, F₂ = 0; at x = 3, ¾ vs ⅓.
        let d = ks_statistic(&[1.0, 2.0, 3.0, 4.0], &[3.0, 4.0, 5.0]).unwrap();
        assert!((d - 0.5).abs() < TOL);
        // Ties across samples: {1, 2} vs {1, 2} is 0, not ½.
        assert_eq!(ks_statistic(&[1.0, 2.0], &[2.0, 1.0]).unwrap(), 0.0);
        // {1, 1, 2} vs {1, 2, 2}: after 1, ⅔ vs ⅓.
        let t = ks_statistic(&[1.0, 1.0, 2.0], &[1.0, 2.0, 2.0]).unwrap();
        assert!((t - 1.0 / 3.0).abs() < TOL);
    }

    #[test]
    fn refuses_empty_and_nan() {
        assert!(matches!(
            wasserstein1(&[], &[1.0]),
            Err(MetricsError::Empty { .. })
        ));
        assert!(matches!(
            ks_statistic(&[1.0], &[2.0, f64::NAN]),
            Err(MetricsError::NotFinite { index: 1, .. })
        ));
        let d = Distances::between(&[0.0, 1.0], &[0.5]).unwrap();
        assert!((d.wasserstein1 - 0.5).abs() < TOL && (d.ks - 0.5).abs() < TOL);
    }
}
