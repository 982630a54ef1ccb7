//! Adaptive conformal inference (ACI; Gibbs and Candès, NeurIPS 2021) for sequences of
//! multi-step forecasts: intervals that recalibrate themselves on the run they forecast.
//!
//! Split conformal ([`super::conformal`]) covers at level `1 − α` when the test forecasts are
//! exchangeable with the calibration ones. A new driver is not: their errors may be larger or
//! smaller than the calibration drivers'. ACI keeps, per horizon step `k`, a working level `α_t`
//! and uses the calibration scores' conformal quantile at `α_t` as the radius. Whenever the
//! outcome of an earlier forecast becomes known it updates
//!
//! ```text
//! α ← α + γ·(α_target − miss),    miss = 1 if the outcome fell outside its interval, else 0,
//! ```
//!
//! so a run of misses widens the intervals and a run of hits narrows them. Over a sequence of
//! `T` forecasts whose working level stays within `[−γ, 1 + γ]` the share of misses is within
//! `(max(α₁, 1 − α₁) + γ) / (γ·T)` of `α_target` whatever the data (their Proposition 4.1).
//!
//! Here the outcome of step `k` of a forecast made at `t` becomes known at `t + lead_k`, so an
//! update only uses forecasts whose outcome is known by the time the next interval is formed (no
//! look-ahead), and the state restarts at `α_target` at the start of every sequence (a run).
//!
//! Two edges, both counted in [`OnlineIntervals`]: a working level `α_t ≤ 0` asks for a quantile
//! beyond the largest calibration score (the paper's interval is then the whole line); the radius
//! is held at the largest score instead, so widths stay finite, and the step is counted as
//! **saturated** (the guarantee above assumes the whole line, so saturated steps are where it can
//! fail). A working level `α_t ≥ 1` gives radius 0.

use serde::{Deserialize, Serialize};

use super::conformal::{Intervals, check_alpha, check_positive_scale, check_scores, rank_of};
use super::scores::{check_layout, check_len};
use crate::MetricsError;
use crate::error::check_finite;

/// The settings of ACI as given; [`AdaptiveConfigRaw::check`] validates them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveConfigRaw {
    /// Target miscoverage `α` per step, in (0, 1).
    pub alpha: f64,
    /// Step size `γ` of the level's update, in (0, 1].
    pub gamma: f64,
}

impl AdaptiveConfigRaw {
    /// Gibbs and Candès' step size, used throughout their experiments.
    pub const DEFAULT_GAMMA: f64 = 0.005;

    /// Refuses `α` outside (0, 1) ([`MetricsError::Alpha`]) and `γ` outside (0, 1]
    /// ([`MetricsError::Invalid`], field `gamma`).
    pub fn check(self) -> Result<AdaptiveConfig, MetricsError> {
        check_alpha(self.alpha)?;
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(MetricsError::Invalid {
                field: "gamma",
                value: self.gamma.to_string(),
                reason: "must lie in (0, 1]",
            });
        }
        Ok(AdaptiveConfig { raw: self })
    }
}

/// Validated ACI settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveConfig {
    raw: AdaptiveConfigRaw,
}

impl AdaptiveConfig {
    /// Target miscoverage `α`.
    pub fn alpha(&self) -> f64 {
        self.raw.alpha
    }

    /// Step size `γ`.
    pub fn gamma(&self) -> f64 {
        self.raw.gamma
    }

    /// The settings as given.
    pub fn raw(&self) -> AdaptiveConfigRaw {
        self.raw
    }
}

/// A set of forecast sequences to make online intervals for, all arrays `[n_windows, horizon]`
/// (window `w`, step `k` at `w·horizon + k`) unless said otherwise.
#[derive(Debug, Clone, Copy)]
pub struct OnlineForecasts<'a> {
    /// Interval centres (point forecasts, medians).
    pub center: &'a [f64],
    /// Scales `> 0` for scores `|y − centre| / scale`, or `None` for `|y − centre|`.
    pub scale: Option<&'a [f64]>,
    /// Outcomes.
    pub actual: &'a [f64],
    /// Time each forecast is made, s, `[n_windows]`; non-decreasing within a sequence.
    pub origin_s: &'a [f64],
    /// Lead time of each step, s, `[horizon]`, ≥ 0: the outcome of step `k` of a forecast made
    /// at `t` is known from `t + lead_s[k]` on.
    pub lead_s: &'a [f64],
    /// Lengths of the consecutive sequences (runs) the windows fall into, in order; they sum to
    /// `n_windows`.
    pub runs: &'a [usize],
}

/// ACI's intervals and what the working levels did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineIntervals {
    /// The intervals, `[n_windows, horizon]`.
    pub intervals: Intervals,
    /// Per step, the share of windows whose radius was held at the largest calibration score
    /// (working level ≤ 0).
    pub saturated: Vec<f64>,
    /// Per step, the mean working level `α_t` over the windows.
    pub mean_alpha: Vec<f64>,
}

/// The radius of working level `a` among one step's `sorted` calibration scores, and whether it
/// saturated.
pub(super) fn radius(sorted: &[f64], a: f64) -> (f64, bool) {
    if a >= 1.0 {
        return (0.0, false);
    }
    let n = sorted.len();
    let rank = rank_of(n, a);
    if a <= 0.0 || rank > n {
        (sorted[n - 1], true)
    } else {
        (sorted[rank - 1], false)
    }
}

/// Online intervals for `f` from nonconformity `calibration` scores laid out
/// `[n_cal, horizon]` (as [`super::ConformalRadii::calibrate`] takes them), one ACI state per
/// step and sequence.
///
/// With `γ → 0` the working level stays at `α` and the intervals are the split-conformal ones.
/// Refuses empty, non-finite or negative calibration scores, mismatched lengths, non-finite
/// forecasts, outcomes or times, scales ≤ 0, negative leads, sequence lengths that do not sum to
/// the windows, and origin times that decrease within a sequence.
pub fn adaptive_intervals(
    cfg: &AdaptiveConfig,
    calibration: &[f64],
    f: &OnlineForecasts<'_>,
) -> Result<OnlineIntervals, MetricsError> {
    let horizon = f.lead_s.len();
    let n = check_online(calibration, f)?;
    let sorted = sorted_columns(calibration, horizon);
    let (target, gamma) = (cfg.alpha(), cfg.gamma());
    let mut lo = vec![0.0; f.center.len()];
    let mut hi = vec![0.0; f.center.len()];
    let mut saturated = vec![0usize; horizon];
    let mut alpha_sum = vec![0.0f64; horizon];
    let mut start = 0;
    for &len in f.runs {
        for (k, column) in sorted.iter().enumerate() {
            let mut a = target;
            // The next window of this run whose step-k outcome has not been fed back yet.
            let mut next = start;
            for w in start..start + len {
                while next < w && f.origin_s[next] + f.lead_s[k] <= f.origin_s[w] {
                    let i = next * horizon + k;
                    let miss = f.actual[i] < lo[i] || f.actual[i] > hi[i];
                    a += gamma * (target - f64::from(u8::from(miss)));
                    next += 1;
                }
                let sat = issue(column, a, f, w * horizon + k, (&mut lo, &mut hi));
                saturated[k] += usize::from(sat);
                alpha_sum[k] += a;
            }
        }
        start += len;
    }
    let share = |c: usize| c as f64 / n as f64;
    Ok(OnlineIntervals {
        intervals: Intervals::new(lo, hi, horizon)?,
        saturated: saturated.into_iter().map(share).collect(),
        mean_alpha: alpha_sum.into_iter().map(|s| s / n as f64).collect(),
    })
}

/// Writes element `i`'s interval at working level `a` among one step's `sorted` calibration
/// scores into `lo`, `hi`; returns whether it saturated.
pub(super) fn issue(
    sorted: &[f64],
    a: f64,
    f: &OnlineForecasts<'_>,
    i: usize,
    (lo, hi): (&mut [f64], &mut [f64]),
) -> bool {
    let (r, sat) = radius(sorted, a);
    let half = r * f.scale.map_or(1.0, |s| s[i]);
    lo[i] = f.center[i] - half;
    hi[i] = f.center[i] + half;
    sat
}

/// Checks `f` and its `calibration` scores as [`adaptive_intervals`] documents; returns the
/// number of windows.
pub(super) fn check_online(
    calibration: &[f64],
    f: &OnlineForecasts<'_>,
) -> Result<usize, MetricsError> {
    let horizon = f.lead_s.len();
    if calibration.is_empty() {
        return Err(MetricsError::empty("calibration scores"));
    }
    check_layout(calibration.len(), horizon)?;
    check_scores(calibration)?;
    let n = check_layout(f.center.len(), horizon)?;
    check_finite("center", f.center)?;
    check_len("actual vs center", f.actual, f.center.len())?;
    check_finite("actual", f.actual)?;
    if let Some(s) = f.scale {
        check_len("scale vs center", s, f.center.len())?;
        check_positive_scale(s)?;
    }
    check_len("origin_s vs windows", f.origin_s, n)?;
    check_finite("origin_s", f.origin_s)?;
    check_finite("lead_s", f.lead_s)?;
    if let Some(k) = f.lead_s.iter().position(|&l| l < 0.0) {
        return Err(MetricsError::Invalid {
            field: "lead_s",
            value: format!("{} at step {}", f.lead_s[k], k + 1),
            reason: "must be ≥ 0",
        });
    }
    let total: usize = f.runs.iter().sum();
    if total != n {
        return Err(MetricsError::lengths("sum of runs vs windows", total, n));
    }
    let mut start = 0;
    for &len in f.runs {
        let o = &f.origin_s[start..start + len];
        if let Some(i) = o.windows(2).position(|p| p[1] < p[0]) {
            return Err(MetricsError::Invalid {
                field: "origin_s",
                value: format!("{} after {} at window {}", o[i + 1], o[i], start + i + 1),
                reason: "must not decrease within a run",
            });
        }
        start += len;
    }
    Ok(n)
}

/// Each step's calibration scores, sorted ascending.
pub(super) fn sorted_columns(calibration: &[f64], horizon: usize) -> Vec<Vec<f64>> {
    (0..horizon)
        .map(|k| {
            let mut c: Vec<f64> = calibration
                .iter()
                .skip(k)
                .step_by(horizon)
                .copied()
                .collect();
            c.sort_by(f64::total_cmp);
            c
        })
        .collect()
}
