//! Point-wise error metrics between a prediction and the data it predicts.
//!
//! Every function takes `(predicted, actual)` in that order, refuses empty input, unequal lengths
//! and non-finite values with a [`MetricsError`] (a NaN never leaks out as a result), and works
//! in the unit of its input.

use crate::MetricsError;
use crate::error::check_finite;

/// Checks a pair of slices and returns their common length (≥ 1).
fn check_pair(predicted: &[f64], actual: &[f64]) -> Result<usize, MetricsError> {
    if predicted.len() != actual.len() {
        return Err(MetricsError::lengths(
            "predicted vs actual",
            predicted.len(),
            actual.len(),
        ));
    }
    if predicted.is_empty() {
        return Err(MetricsError::empty("predicted and actual"));
    }
    check_finite("predicted", predicted)?;
    check_finite("actual", actual)?;
    Ok(predicted.len())
}

/// Root mean square error `√(Σ (pᵢ − aᵢ)² / n)` (the paper's eq. for RMSE).
pub fn rmse(predicted: &[f64], actual: &[f64]) -> Result<f64, MetricsError> {
    Ok(ErrorSummary::of(predicted, actual)?.rmse)
}

/// Mean absolute error `Σ |pᵢ − aᵢ| / n`.
pub fn mae(predicted: &[f64], actual: &[f64]) -> Result<f64, MetricsError> {
    Ok(ErrorSummary::of(predicted, actual)?.mae)
}

/// Mean signed error `Σ (pᵢ − aᵢ) / n`: positive when the prediction is too high on average.
pub fn bias(predicted: &[f64], actual: &[f64]) -> Result<f64, MetricsError> {
    Ok(ErrorSummary::of(predicted, actual)?.bias)
}

/// RMSE, MAE and bias of one prediction, with the number of pairs they cover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSummary {
    /// Root mean square error.
    pub rmse: f64,
    /// Mean absolute error.
    pub mae: f64,
    /// Mean of `predicted − actual`.
    pub bias: f64,
    /// Number of pairs.
    pub n: usize,
}

impl ErrorSummary {
    /// All three metrics in one pass.
    pub fn of(predicted: &[f64], actual: &[f64]) -> Result<Self, MetricsError> {
        let n = check_pair(predicted, actual)?;
        let (mut sq, mut abs, mut sum) = (0.0, 0.0, 0.0);
        for (p, a) in predicted.iter().zip(actual) {
            let e = p - a;
            sq += e * e;
            abs += e.abs();
            sum += e;
        }
        let nf = n as f64;
        let s = Self {
            rmse: (sq / nf).sqrt(),
            mae: abs / nf,
            bias: sum / nf,
            n,
        };
        // Finite inputs can still overflow (|e| > ~1e154 squares to ∞): refuse rather than
        // hand back ∞ or NaN.
        if !s.rmse.is_finite() || !s.mae.is_finite() || !s.bias.is_finite() {
            return Err(MetricsError::Invalid {
                field: "predicted − actual",
                value: format!("{sq:e}"),
                reason: "the squared errors overflow f64",
            });
        }
        Ok(s)
    }
}

/// One [`ErrorSummary`] per horizon step of forecasts laid out `[n_windows, horizon]`
/// (row-major: window `w`, step `k` at index `w·horizon + k`).
///
/// Entry `k` covers step `k + 1` of every window: the error at that lead time.
pub fn per_step_summary(
    predicted: &[f64],
    actual: &[f64],
    horizon: usize,
) -> Result<Vec<ErrorSummary>, MetricsError> {
    if horizon == 0 {
        return Err(MetricsError::Invalid {
            field: "horizon",
            value: "0".into(),
            reason: "must be ≥ 1",
        });
    }
    let len = check_pair(predicted, actual)?;
    if !len.is_multiple_of(horizon) {
        return Err(MetricsError::Layout { len, horizon });
    }
    (0..horizon)
        .map(|k| {
            let p: Vec<f64> = predicted.iter().skip(k).step_by(horizon).copied().collect();
            let a: Vec<f64> = actual.iter().skip(k).step_by(horizon).copied().collect();
            ErrorSummary::of(&p, &a)
        })
        .collect()
}

/// RMSE per horizon step of forecasts laid out `[n_windows, horizon]`; see [`per_step_summary`].
pub fn rmse_per_step(
    predicted: &[f64],
    actual: &[f64],
    horizon: usize,
) -> Result<Vec<f64>, MetricsError> {
    Ok(per_step_summary(predicted, actual, horizon)?
        .into_iter()
        .map(|s| s.rmse)
        .collect())
}

/// Channel `channel` of a flat, interleaved array `[.., channels]` as `f64`.
///
/// For example the speed (`channel = 0`) of `traces::learn::WindowSet::y`, laid out
/// `[n, horizon, 2]`, which gives the `[n, horizon]` layout [`rmse_per_step`] expects.
pub fn channel_of(flat: &[f32], channels: usize, channel: usize) -> Result<Vec<f64>, MetricsError> {
    if channel >= channels {
        return Err(MetricsError::Invalid {
            field: "channel",
            value: channel.to_string(),
            reason: "must be below the number of channels",
        });
    }
    if !flat.len().is_multiple_of(channels) {
        return Err(MetricsError::Layout {
            len: flat.len(),
            horizon: channels,
        });
    }
    Ok(flat
        .chunks_exact(channels)
        .map(|row| f64::from(row[channel]))
        .collect())
}

#[cfg(test)]
mod tests {
    //! Hand-computed cases and the refusals.

    use super::*;

    const TOL: f64 = 1e-12;

    #[test]
    fn hand_computed_pair() {
        // errors: +1, −2, +3, 0  → squares 1, 4, 9, 0
        let p = [2.0, 0.0, 6.0, 4.0];
        let a = [1.0, 2.0, 3.0, 4.0];
        let s = ErrorSummary::of(&p, &a).unwrap();
        assert!((s.rmse - (14.0f64 / 4.0).sqrt()).abs() < TOL);
        assert!((s.mae - 6.0 / 4.0).abs() < TOL);
        assert!((s.bias - 2.0 / 4.0).abs() < TOL);
        assert_eq!(s.n, 4);
        assert!((rmse(&p, &a).unwrap() - s.rmse).abs() < TOL);
        assert!((mae(&p, &a).unwrap() - s.mae).abs() < TOL);
        // bias is predicted − actual: swapping flips its sign only.
        assert!((bias(&a, &p).unwrap() + s.bias).abs() < TOL);
    }

    #[test]
    fn refuses_bad_input() {
        assert_eq!(
            rmse(&[1.0], &[1.0, 2.0]),
            Err(MetricsError::lengths("predicted vs actual", 1, 2))
        );
        assert!(matches!(mae(&[], &[]), Err(MetricsError::Empty { .. })));
        assert!(matches!(
            bias(&[1.0, f64::NAN], &[1.0, 2.0]),
            Err(MetricsError::NotFinite { index: 1, ref what, .. }) if what == "predicted"
        ));
        assert!(matches!(
            rmse(&[1.0], &[f64::INFINITY]),
            Err(MetricsError::NotFinite { index: 0, ref what, .. }) if what == "actual"
        ));
        assert!(matches!(
            rmse(&[1e200], &[-1e200]),
            Err(MetricsError::Invalid { .. })
        ));
    }

    #[test]
    fn per_step_splits_by_lead_time() {
        // Two windows of horizon 3; errors per step: [1, 0, 2] and [−1, 0, 4].
        let a = [0.0; 6];
        let p = [1.0, 0.0, 2.0, -1.0, 0.0, 4.0];
        let r = rmse_per_step(&p, &a, 3).unwrap();
        assert_eq!(r.len(), 3);
        assert!((r[0] - 1.0).abs() < TOL);
        assert!(r[1].abs() < TOL);
        assert!((r[2] - 10.0f64.sqrt()).abs() < TOL);
        let s = per_step_summary(&p, &a, 3).unwrap();
        assert!(s[0].bias.abs() < TOL);
        assert!((s[2].bias - 3.0).abs() < TOL);
        assert!(s.iter().all(|x| x.n == 2));
        assert_eq!(
            rmse_per_step(&p, &a, 4),
            Err(MetricsError::Layout { len: 6, horizon: 4 })
        );
        assert!(matches!(
            rmse_per_step(&p, &a, 0),
            Err(MetricsError::Invalid {
                field: "horizon",
                ..
            })
        ));
    }

    #[test]
    fn channel_extraction() {
        let flat = [1.0f32, 10.0, 2.0, 20.0, 3.0, 30.0];
        assert_eq!(channel_of(&flat, 2, 1).unwrap(), vec![10.0, 20.0, 30.0]);
        assert_eq!(channel_of(&flat, 3, 0).unwrap(), vec![1.0, 20.0]);
        assert!(channel_of(&flat, 2, 2).is_err());
        assert!(channel_of(&flat, 4, 0).is_err());
    }
}
