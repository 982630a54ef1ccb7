//! Dynamically-tuned adaptive conformal inference (DtACI; Gibbs and Candès, JMLR 2024): online
//! intervals like [`super::adaptive`], without choosing the step size `γ` beforehand.
//!
//! ACI's `γ` trades two failures: a small one adapts too slowly to a driver whose errors differ
//! from the calibration drivers' (coverage drifts for hundreds of windows), a large one makes the
//! level swing and the intervals wide. DtACI runs one ACI *expert* per `γ` of a grid, each with
//! its own working level `α_i`, and issues the weighted mean level `Σ p_i·α_i`. When an outcome
//! becomes known each expert's weight is multiplied by `exp(−η·ℓ(β, α_i))`, where `β` is the
//! largest level whose interval would still have covered the outcome and `ℓ` the pinball loss
//! `ℓ(β, θ) = α(β − θ) − min(0, β − θ)` at the target `α`; the weights are then mixed with the
//! uniform ones by `σ` (so that an expert that did badly once can come back), and every expert's
//! level takes its own ACI step on its own interval. The defaults are those of the authors'
//! reference implementation: the grid 0.001·2^j, j = 0…7, `η` = 2.72, `σ` = 0.001.
//!
//! The delayed feedback, the restart per run and the saturated edge are as in
//! [`super::adaptive`]: the outcome of step `k` of a forecast made at `t` is fed back at
//! `t + lead_k`, every run starts from the target level with uniform weights, and a level ≤ 0
//! holds the radius at the largest calibration score (counted as saturated).

use serde::{Deserialize, Serialize};

use super::adaptive::{
    OnlineForecasts, OnlineIntervals, check_online, issue, radius, sorted_columns,
};
use super::conformal::{Intervals, check_alpha};
use crate::MetricsError;

/// The settings of DtACI as given; [`DtAciConfigRaw::check`] validates them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DtAciConfigRaw {
    /// Target miscoverage `α` per step, in (0, 1).
    pub alpha: f64,
    /// The experts' step sizes, each in (0, 1]; at least one.
    pub gammas: Vec<f64>,
    /// Learning rate `η` of the weights, > 0.
    pub eta: f64,
    /// Share `σ` of uniform weight mixed in after every update, in [0, 1).
    pub sigma: f64,
}

impl DtAciConfigRaw {
    /// The reference implementation's grid of step sizes.
    pub const DEFAULT_GAMMAS: [f64; 8] = [0.001, 0.002, 0.004, 0.008, 0.016, 0.032, 0.064, 0.128];
    /// The reference implementation's `η`.
    pub const DEFAULT_ETA: f64 = 2.72;
    /// The reference implementation's `σ`.
    pub const DEFAULT_SIGMA: f64 = 0.001;

    /// The default settings at target miscoverage `alpha`.
    pub fn with_alpha(alpha: f64) -> Self {
        Self {
            alpha,
            gammas: Self::DEFAULT_GAMMAS.to_vec(),
            eta: Self::DEFAULT_ETA,
            sigma: Self::DEFAULT_SIGMA,
        }
    }

    /// Refuses `α` outside (0, 1) ([`MetricsError::Alpha`]), an empty grid or a `γ` outside
    /// (0, 1], `η` ≤ 0 or not finite, and `σ` outside [0, 1) ([`MetricsError::Invalid`] naming
    /// the field).
    pub fn check(self) -> Result<DtAciConfig, MetricsError> {
        check_alpha(self.alpha)?;
        if self.gammas.is_empty() {
            return Err(MetricsError::Invalid {
                field: "gammas",
                value: "[]".to_owned(),
                reason: "needs at least one step size",
            });
        }
        if let Some(g) = self.gammas.iter().find(|g| !(**g > 0.0 && **g <= 1.0)) {
            return Err(MetricsError::Invalid {
                field: "gammas",
                value: g.to_string(),
                reason: "every step size must lie in (0, 1]",
            });
        }
        if !(self.eta > 0.0 && self.eta.is_finite()) {
            return Err(MetricsError::Invalid {
                field: "eta",
                value: self.eta.to_string(),
                reason: "must be finite and > 0",
            });
        }
        if !(self.sigma >= 0.0 && self.sigma < 1.0) {
            return Err(MetricsError::Invalid {
                field: "sigma",
                value: self.sigma.to_string(),
                reason: "must lie in [0, 1)",
            });
        }
        Ok(DtAciConfig { raw: self })
    }
}

/// Validated DtACI settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DtAciConfig {
    raw: DtAciConfigRaw,
}

impl DtAciConfig {
    /// Target miscoverage `α`.
    pub fn alpha(&self) -> f64 {
        self.raw.alpha
    }

    /// The experts' step sizes.
    pub fn gammas(&self) -> &[f64] {
        &self.raw.gammas
    }

    /// The settings as given.
    pub fn raw(&self) -> &DtAciConfigRaw {
        &self.raw
    }
}

/// DtACI's intervals, what the issued levels did, and the weight-averaged step size per step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DtAciIntervals {
    /// Intervals, saturation and mean issued level, as [`super::adaptive_intervals`] gives them.
    pub online: OnlineIntervals,
    /// Per step, the mean over the windows of `Σ p_i·γ_i`: which step sizes the weights
    /// favoured.
    pub mean_gamma: Vec<f64>,
}

/// The pinball loss `α(β − θ) − min(0, β − θ)` of level `theta` when the outcome was covered up
/// to level `beta`.
fn pinball(alpha: f64, beta: f64, theta: f64) -> f64 {
    let u = beta - theta;
    alpha * u - u.min(0.0)
}

/// The largest level whose interval covers a score `s` among the `sorted` calibration scores:
/// `1 − m/(n + 1)` with `m` the scores below `s` (the level below which the radius is at least
/// `s`), 0 when `s` exceeds them all (only the whole line would cover).
fn covered_level(sorted: &[f64], s: f64) -> f64 {
    let n = sorted.len();
    let m = sorted.partition_point(|&c| c < s);
    if m == n {
        0.0
    } else {
        1.0 - m as f64 / (n as f64 + 1.0)
    }
}

/// Online intervals for `f` from nonconformity `calibration` scores laid out
/// `[n_cal, horizon]`, one DtACI state (experts, weights) per step and sequence.
///
/// With a single expert and `σ = 0` it is [`super::adaptive_intervals`] at that `γ`, bit for
/// bit. Refuses what [`super::adaptive_intervals`] refuses.
pub fn dtaci_intervals(
    cfg: &DtAciConfig,
    calibration: &[f64],
    f: &OnlineForecasts<'_>,
) -> Result<DtAciIntervals, MetricsError> {
    let horizon = f.lead_s.len();
    let n = check_online(calibration, f)?;
    let sorted = sorted_columns(calibration, horizon);
    let (target, gammas) = (cfg.alpha(), cfg.gammas());
    let (eta, sigma) = (cfg.raw.eta, cfg.raw.sigma);
    let experts = gammas.len();
    let scale = |i: usize| f.scale.map_or(1.0, |s| s[i]);
    let mut lo = vec![0.0; f.center.len()];
    let mut hi = vec![0.0; f.center.len()];
    let mut saturated = vec![0usize; horizon];
    let mut alpha_sum = vec![0.0f64; horizon];
    let mut gamma_sum = vec![0.0f64; horizon];
    let mut start = 0;
    for &len in f.runs {
        // The experts' levels when each window of the run was issued, `[len, experts]`.
        let mut issued = vec![0.0f64; len * experts];
        for (k, column) in sorted.iter().enumerate() {
            let mut level = vec![target; experts];
            let mut weight = vec![1.0 / experts as f64; experts];
            let mut next = start;
            for w in start..start + len {
                while next < w && f.origin_s[next] + f.lead_s[k] <= f.origin_s[w] {
                    let i = next * horizon + k;
                    let s = (f.actual[i] - f.center[i]).abs() / scale(i);
                    let beta = covered_level(column, s);
                    let then = &issued[(next - start) * experts..(next - start + 1) * experts];
                    let mut total = 0.0;
                    for e in 0..experts {
                        weight[e] *= (-eta * pinball(target, beta, then[e])).exp();
                        total += weight[e];
                    }
                    for (e, wt) in weight.iter_mut().enumerate() {
                        *wt = (1.0 - sigma) * *wt / total + sigma / experts as f64;
                        // The expert's own interval, formed as the issued ones are.
                        let half = radius(column, then[e]).0 * scale(i);
                        let y = f.actual[i];
                        let miss = y < f.center[i] - half || y > f.center[i] + half;
                        level[e] += gammas[e] * (target - f64::from(u8::from(miss)));
                    }
                    next += 1;
                }
                let a: f64 = weight.iter().zip(&level).map(|(p, l)| p * l).sum();
                let g: f64 = weight.iter().zip(gammas).map(|(p, g)| p * g).sum();
                issued[(w - start) * experts..(w - start + 1) * experts].copy_from_slice(&level);
                let sat = issue(column, a, f, w * horizon + k, (&mut lo, &mut hi));
                saturated[k] += usize::from(sat);
                alpha_sum[k] += a;
                gamma_sum[k] += g;
            }
        }
        start += len;
    }
    let mean = |s: f64| s / n as f64;
    Ok(DtAciIntervals {
        online: OnlineIntervals {
            intervals: Intervals::new(lo, hi, horizon)?,
            saturated: saturated.into_iter().map(|c| mean(c as f64)).collect(),
            mean_alpha: alpha_sum.into_iter().map(mean).collect(),
        },
        mean_gamma: gamma_sum.into_iter().map(mean).collect(),
    })
}
