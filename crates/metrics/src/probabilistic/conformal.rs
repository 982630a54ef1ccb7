//! Split-conformal prediction intervals for multi-step forecasts, one radius per horizon step,
//! marginal or joint over all steps.
//!
//! Split conformal prediction (Vovk et al. 2005; Lei et al. 2018) turns any point forecaster into
//! intervals with a finite-sample guarantee: score a held-out calibration set with a
//! nonconformity score (here `|y − ŷ|`, or `|y − ŷ| / s` with a predicted scale `s`), take the
//! `⌈(n + 1)(1 − α)⌉`-th smallest of the `n` scores as the radius `r`, and
//! `P(y_new ∈ ŷ_new ± r) ≥ 1 − α` for a new forecast exchangeable with the calibration ones.
//!
//! For a horizon of `H` steps each step gets its own radius from its own column of scores. CF-RNN
//! (Stankevičiūtė, Alaa and van der Schaar, NeurIPS 2021) calibrates each step at `α / H`
//! instead, so that by the Bonferroni (union) bound all `H` intervals hold *together* with
//! probability ≥ 1 − α: [`ConformalMode::Joint`]. [`ConformalMode::Marginal`] calibrates each
//! step at `α` and guarantees each step alone.
//!
//! When `n` is too small for the level (`⌈(n + 1)(1 − α)⌉ > n`, that is `n < 1/α − 1`), the
//! conformal radius is infinite. This module **refuses** that case with
//! [`MetricsError::TooFewCalibration`], naming the `n` needed, rather than returning `∞`: an
//! infinite radius would make every width and score infinite downstream, and does not survive a
//! JSON results file.

use serde::{Deserialize, Serialize};

use super::scores::{
    IntervalScores, PerStep, check_layout, check_len, interval_scores_per_step, joint_coverage,
};
use crate::MetricsError;
use crate::error::check_finite;

/// How the miscoverage `α` is spent over the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConformalMode {
    /// Each step at level `α`: each step's interval alone covers with probability ≥ 1 − α.
    Marginal,
    /// Each of the `H` steps at level `α / H` (Bonferroni, as in CF-RNN): all steps' intervals
    /// cover together with probability ≥ 1 − α.
    Joint,
}

/// A miscoverage level inside (0, 1).
pub(super) fn check_alpha(alpha: f64) -> Result<(), MetricsError> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(MetricsError::Alpha { value: alpha })
    }
}

/// `⌈(n + 1)(1 − a)⌉`, at least 1, robust to the representation error of `a`.
pub(super) fn rank_of(n: usize, a: f64) -> usize {
    let x = (n as f64 + 1.0) * (1.0 - a);
    // A level such as 0.1 is not exact in binary, so (n + 1)(1 − a) can land a few ulps above
    // the integer it stands for (20 · 0.9 → 18.000…004); without the slack its ceiling would be
    // one rank too high. The slack is far below any genuine fractional part.
    let slack = 16.0 * f64::EPSILON * x;
    ((x - slack).ceil() as usize).max(1)
}

/// The least `n` with `rank_of(n, a) ≤ n`, that is `⌈1/a − 1⌉` up to rounding.
fn needed(a: f64) -> usize {
    let estimate = (1.0 / a - 1.0).ceil();
    if estimate >= 1e15 {
        // The cast saturates; such a level needs more values than anyone has anyway.
        return estimate as usize;
    }
    let mut m = (estimate as usize).saturating_sub(2).max(1);
    while rank_of(m, a) > m {
        m += 1;
    }
    m
}

/// The rank `⌈(n + 1)(1 − α)⌉` of the split-conformal quantile among `n` calibration scores: the
/// empirical quantile at level `⌈(n + 1)(1 − α)⌉ / n`.
///
/// Refuses `α` outside (0, 1) ([`MetricsError::Alpha`]), `n = 0` ([`MetricsError::Empty`]) and a
/// rank above `n` ([`MetricsError::TooFewCalibration`], see the module documentation).
pub fn conformal_rank(n: usize, alpha: f64) -> Result<usize, MetricsError> {
    check_alpha(alpha)?;
    if n == 0 {
        return Err(MetricsError::empty("calibration scores"));
    }
    let rank = rank_of(n, alpha);
    if rank > n {
        return Err(MetricsError::TooFewCalibration {
            n,
            level: alpha,
            needed: needed(alpha),
        });
    }
    Ok(rank)
}

/// Refuses non-finite and negative scores.
pub(super) fn check_scores(scores: &[f64]) -> Result<(), MetricsError> {
    check_finite("scores", scores)?;
    match scores.iter().position(|&s| s < 0.0) {
        Some(index) => Err(MetricsError::NegativeScore {
            index,
            value: scores[index],
        }),
        None => Ok(()),
    }
}

/// The `rank`-th smallest (from 1) of `values`, reordering them.
fn kth_smallest(values: &mut [f64], rank: usize) -> f64 {
    let (_, v, _) = values.select_nth_unstable_by(rank - 1, f64::total_cmp);
    *v
}

/// The split-conformal radius of one sample of nonconformity scores at miscoverage `alpha`: the
/// [`conformal_rank`]-th smallest score, in the unit of the scores.
///
/// Refuses empty input, non-finite or negative scores, `α` outside (0, 1) and too few scores.
pub fn conformal_quantile(scores: &[f64], alpha: f64) -> Result<f64, MetricsError> {
    check_alpha(alpha)?;
    if scores.is_empty() {
        return Err(MetricsError::empty("calibration scores"));
    }
    check_scores(scores)?;
    let rank = conformal_rank(scores.len(), alpha)?;
    Ok(kth_smallest(&mut scores.to_vec(), rank))
}

/// Nonconformity scores `|y − ŷ|` of point forecasts `predicted` (ŷ) against outcomes `actual`
/// (y), element by element; any layout, typically `[n_cal, horizon]`.
pub fn abs_scores(predicted: &[f64], actual: &[f64]) -> Result<Vec<f64>, MetricsError> {
    check_len("actual vs predicted", actual, predicted.len())?;
    if predicted.is_empty() {
        return Err(MetricsError::empty("predicted and actual"));
    }
    check_finite("predicted", predicted)?;
    check_finite("actual", actual)?;
    finite_scores(predicted.iter().zip(actual).map(|(p, a)| (a - p).abs()))
}

/// Normalised nonconformity scores `|y − ŷ| / s` with a predicted scale `s > 0` per forecast
/// (for example a predicted σ or mean absolute error): the intervals then widen where the
/// forecaster expects to be less sure ([`ConformalRadii::intervals_scaled`]).
pub fn scaled_scores(
    predicted: &[f64],
    scale: &[f64],
    actual: &[f64],
) -> Result<Vec<f64>, MetricsError> {
    check_len("scale vs predicted", scale, predicted.len())?;
    check_positive_scale(scale)?;
    let abs = abs_scores(predicted, actual)?;
    finite_scores(abs.iter().zip(scale).map(|(d, s)| d / s))
}

/// Refuses a non-finite or non-positive scale.
pub(super) fn check_positive_scale(scale: &[f64]) -> Result<(), MetricsError> {
    check_finite("scale", scale)?;
    match scale.iter().position(|&s| s <= 0.0) {
        Some(index) => Err(MetricsError::Scale {
            what: "scale".into(),
            index,
            value: scale[index],
            requirement: "> 0",
        }),
        None => Ok(()),
    }
}

/// Collects scores, refusing an overflow (`|y − ŷ|` of huge finite values, or a tiny scale).
fn finite_scores(scores: impl Iterator<Item = f64>) -> Result<Vec<f64>, MetricsError> {
    let v: Vec<f64> = scores.collect();
    match v.iter().position(|s| !s.is_finite()) {
        Some(index) => Err(MetricsError::Invalid {
            field: "nonconformity score",
            value: format!("{} at index {index}", v[index]),
            reason: "overflows f64",
        }),
        None => Ok(v),
    }
}

/// Split-conformal radii, one per horizon step, and how they were obtained.
///
/// Made by [`ConformalRadii::calibrate`]; the fields are public so that a results file can carry
/// them, and [`ConformalRadii::intervals`] checks them again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConformalRadii {
    /// Target miscoverage `α` (marginal per step, or joint over all steps).
    pub alpha: f64,
    /// How `α` was spent over the steps.
    pub mode: ConformalMode,
    /// Miscoverage each step was calibrated at: `α` (marginal) or `α / H` (joint).
    pub step_alpha: f64,
    /// Calibration windows, `n`.
    pub n_cal: usize,
    /// Rank of the radius among each step's `n` sorted scores, `⌈(n + 1)(1 − step_alpha)⌉`.
    pub rank: usize,
    /// Radius per step (entry `k`: step `k + 1`), in the unit of the scores: of `y` for
    /// [`abs_scores`], of `y / s` for [`scaled_scores`].
    pub radii: Vec<f64>,
}

impl ConformalRadii {
    /// Calibrates radii on nonconformity `scores` laid out `[n_cal, horizon]` (window `w`, step
    /// `k` at `w·horizon + k`; from [`abs_scores`] or [`scaled_scores`] of held-out windows).
    ///
    /// Step `k`'s radius is the `⌈(n + 1)(1 − a)⌉`-th smallest of column `k`, with `a = α`
    /// ([`ConformalMode::Marginal`]) or `a = α / horizon` ([`ConformalMode::Joint`]). Refuses
    /// `α` outside (0, 1), horizon 0, a length not a multiple of the horizon, empty, non-finite
    /// or negative scores, and `n_cal` too small for `a` ([`MetricsError::TooFewCalibration`]).
    pub fn calibrate(
        scores: &[f64],
        horizon: usize,
        alpha: f64,
        mode: ConformalMode,
    ) -> Result<Self, MetricsError> {
        check_alpha(alpha)?;
        let n_cal = check_layout(scores.len(), horizon)?;
        check_scores(scores)?;
        let step_alpha = match mode {
            ConformalMode::Marginal => alpha,
            ConformalMode::Joint => alpha / horizon as f64,
        };
        let rank = conformal_rank(n_cal, step_alpha)?;
        let radii = (0..horizon)
            .map(|k| {
                let mut column: Vec<f64> =
                    scores.iter().skip(k).step_by(horizon).copied().collect();
                kth_smallest(&mut column, rank)
            })
            .collect();
        Ok(Self {
            alpha,
            mode,
            step_alpha,
            n_cal,
            rank,
            radii,
        })
    }

    /// Number of horizon steps.
    pub fn horizon(&self) -> usize {
        self.radii.len()
    }

    /// Refuses radii that are empty, non-finite or negative (possible after deserialising).
    fn validate(&self) -> Result<(), MetricsError> {
        if self.radii.is_empty() {
            return Err(MetricsError::empty("radii"));
        }
        check_finite("radii", &self.radii)?;
        match self.radii.iter().position(|&r| r < 0.0) {
            Some(index) => Err(MetricsError::NegativeScore {
                index,
                value: self.radii[index],
            }),
            None => Ok(()),
        }
    }

    /// Intervals `ŷ ± r_k` around point forecasts `point` laid out `[n_windows, horizon]`, for
    /// radii calibrated on [`abs_scores`].
    pub fn intervals(&self, point: &[f64]) -> Result<Intervals, MetricsError> {
        self.validate()?;
        let horizon = self.horizon();
        check_layout(point.len(), horizon)?;
        check_finite("point", point)?;
        let r = |i: usize| self.radii[i % horizon];
        Intervals::new(
            point.iter().enumerate().map(|(i, p)| p - r(i)).collect(),
            point.iter().enumerate().map(|(i, p)| p + r(i)).collect(),
            horizon,
        )
    }

    /// Intervals `ŷ ± r_k·s` around point forecasts `point` with predicted scales `scale > 0`,
    /// both `[n_windows, horizon]`, for radii calibrated on [`scaled_scores`].
    pub fn intervals_scaled(
        &self,
        point: &[f64],
        scale: &[f64],
    ) -> Result<Intervals, MetricsError> {
        self.validate()?;
        let horizon = self.horizon();
        check_layout(point.len(), horizon)?;
        check_len("scale vs point", scale, point.len())?;
        check_finite("point", point)?;
        check_positive_scale(scale)?;
        let half = |i: usize| self.radii[i % horizon] * scale[i];
        Intervals::new(
            point.iter().enumerate().map(|(i, p)| p - half(i)).collect(),
            point.iter().enumerate().map(|(i, p)| p + half(i)).collect(),
            horizon,
        )
    }
}

/// Prediction intervals `[lo, hi]` laid out `[n_windows, horizon]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Intervals {
    /// Lower ends.
    pub lo: Vec<f64>,
    /// Upper ends.
    pub hi: Vec<f64>,
    /// Steps per window.
    pub horizon: usize,
}

impl Intervals {
    /// Refuses ends that overflowed (a huge forecast plus its radius).
    pub(super) fn new(lo: Vec<f64>, hi: Vec<f64>, horizon: usize) -> Result<Self, MetricsError> {
        check_finite("lo", &lo)
            .and_then(|()| check_finite("hi", &hi))
            .map_err(|_| MetricsError::Invalid {
                field: "point ± radius",
                value: "±∞".into(),
                reason: "overflows f64",
            })?;
        Ok(Self { lo, hi, horizon })
    }

    /// Coverage and mean width per step and pooled against the outcomes `actual`
    /// (`[n_windows, horizon]`); see [`interval_scores_per_step`].
    pub fn scores(&self, actual: &[f64]) -> Result<PerStep<IntervalScores>, MetricsError> {
        interval_scores_per_step(&self.lo, &self.hi, actual, self.horizon)
    }

    /// Share of windows covered at every step; see [`joint_coverage`].
    pub fn joint_coverage(&self, actual: &[f64]) -> Result<f64, MetricsError> {
        joint_coverage(&self.lo, &self.hi, actual, self.horizon)
    }
}

#[cfg(test)]
mod tests {
    //! The rank arithmetic at the edges.

    use super::*;

    #[test]
    fn rank_is_exact_at_integers() {
        // (19 + 1)(1 − 0.1) = 18 exactly in decimal; f64 lands near it.
        assert_eq!(rank_of(19, 0.1), 18);
        assert_eq!(rank_of(19, 0.05), 19);
        assert_eq!(rank_of(29, 0.1 / 3.0), 29);
        // A genuine fraction still rounds up: 51 · 0.9 = 45.9 → 46.
        assert_eq!(rank_of(50, 0.1), 46);
    }

    #[test]
    fn needed_is_the_least_sufficient_n() {
        for &a in &[0.5, 0.3, 0.1, 0.05, 0.04, 0.1 / 3.0, 0.01, 0.001, 0.0123] {
            let m = needed(a);
            assert!(rank_of(m, a) <= m, "a = {a}, m = {m}");
            assert!(m == 1 || rank_of(m - 1, a) > m - 1, "a = {a}, m = {m}");
        }
        assert_eq!(needed(0.1), 9);
        assert_eq!(needed(0.04), 24);
    }
}
