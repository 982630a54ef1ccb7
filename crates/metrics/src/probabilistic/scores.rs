//! Proper scores of probabilistic forecasts (CRPS, pinball loss) and interval coverage, for one
//! forecast and per horizon step.
//!
//! Every function takes the forecast first and the outcome `y` last (the crate's
//! `(predicted, actual)` order) and works in the unit of `y`, except coverage (a share). Per-step
//! functions take flat row-major arrays `[n_windows, horizon]` (window `w`, step `k` at
//! `w·horizon + k`), as [`crate::per_step_summary`] does, and quantile forecasts
//! `[n_windows, horizon, K]`.

use serde::{Deserialize, Serialize};

use super::normal::{FRAC_1_SQRT_PI, erf, normal_pdf};
use crate::MetricsError;
use crate::error::check_finite;

/// The mean of a score over `n` forecasts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanScore {
    /// Mean score, in the unit of the outcome.
    pub mean: f64,
    /// Number of forecasts averaged.
    pub n: usize,
}

/// Empirical coverage and mean width of prediction intervals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntervalScores {
    /// Share of outcomes inside their closed interval `[lo, hi]`, in [0, 1].
    pub coverage: f64,
    /// Mean of `hi − lo`, in the unit of the outcome.
    pub mean_width: f64,
    /// Number of intervals.
    pub n: usize,
}

/// A score per horizon step and over all steps together.
///
/// `steps[k]` covers step `k + 1` of every window (lead time `(k + 1)·Δt`); `pooled` covers every
/// window and step. Each step holds the same number of windows, so a pooled mean is the mean of
/// the step means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerStep<T> {
    /// One entry per horizon step.
    pub steps: Vec<T>,
    /// All steps pooled.
    pub pooled: T,
}

/// Refuses horizon 0 and a flat length that does not split into windows.
pub(crate) fn check_layout(len: usize, horizon: usize) -> Result<usize, MetricsError> {
    if horizon == 0 {
        return Err(MetricsError::Invalid {
            field: "horizon",
            value: "0".into(),
            reason: "must be ≥ 1",
        });
    }
    if len == 0 {
        return Err(MetricsError::empty("forecasts"));
    }
    if !len.is_multiple_of(horizon) {
        return Err(MetricsError::Layout { len, horizon });
    }
    Ok(len / horizon)
}

/// `values` is as long as `len`.
pub(crate) fn check_len(what: &str, values: &[f64], len: usize) -> Result<(), MetricsError> {
    if values.len() == len {
        Ok(())
    } else {
        Err(MetricsError::lengths(what, values.len(), len))
    }
}

/// Refuses a non-finite result of finite inputs (an overflow), rather than handing back ∞.
fn finite_result(field: &'static str, v: f64) -> Result<f64, MetricsError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(MetricsError::Invalid {
            field,
            value: format!("{v}"),
            reason: "overflows f64 (inputs too far apart)",
        })
    }
}

/// Mean of `values` per step and pooled, for a flat `[n, horizon]` array.
fn mean_per_step(
    field: &'static str,
    values: &[f64],
    horizon: usize,
) -> Result<PerStep<MeanScore>, MetricsError> {
    let windows = values.len() / horizon;
    let mut sums = vec![0.0; horizon];
    for row in values.chunks_exact(horizon) {
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
    let steps = sums
        .iter()
        .map(|s| {
            Ok(MeanScore {
                mean: finite_result(field, s / windows as f64)?,
                n: windows,
            })
        })
        .collect::<Result<Vec<_>, MetricsError>>()?;
    let pooled = MeanScore {
        mean: finite_result(field, sums.iter().sum::<f64>() / values.len() as f64)?,
        n: values.len(),
    };
    Ok(PerStep { steps, pooled })
}

/// A finite scalar, as an error naming `what` (index 0).
fn check_scalar(what: &str, v: f64) -> Result<(), MetricsError> {
    check_finite(what, &[v])
}

/// A quantile level inside (0, 1).
fn check_tau(tau: f64) -> Result<(), MetricsError> {
    if tau > 0.0 && tau < 1.0 {
        Ok(())
    } else {
        Err(MetricsError::QuantileLevel {
            index: 0,
            value: tau,
        })
    }
}

/// The Gaussian CRPS without checks; `sigma ≥ 0`.
fn crps_gaussian_unchecked(mu: f64, sigma: f64, y: f64) -> f64 {
    let d = y - mu;
    if sigma == 0.0 {
        return d.abs();
    }
    let z = d / sigma;
    // σ·z·(2Φ(z) − 1) = |y − μ|·erf(|z|/√2): the same term, but finite when z overflows (σ
    // tiny), which makes σ → 0 tend to |y − μ| in floating point too.
    d.abs() * erf(z.abs() * std::f64::consts::FRAC_1_SQRT_2)
        + sigma * (2.0 * normal_pdf(z) - FRAC_1_SQRT_PI)
}

/// CRPS of the Gaussian forecast `N(μ, σ²)` against the outcome `y`, in the unit of `y`.
///
/// `CRPS = σ·[z·(2Φ(z) − 1) + 2φ(z) − 1/√π]` with `z = (y − μ)/σ` (Gneiting et al. 2005). It is
/// `≥ σ·(√2 − 1)/√π` (its minimum, at `y = μ`) and tends to `|y − μ|` as `σ → 0`; `σ = 0`
/// (a point forecast) gives `|y − μ|` exactly. Refuses non-finite values and `σ < 0`.
pub fn crps_gaussian(mu: f64, sigma: f64, y: f64) -> Result<f64, MetricsError> {
    check_scalar("mu", mu)?;
    check_scalar("sigma", sigma)?;
    check_scalar("y", y)?;
    if sigma < 0.0 {
        return Err(MetricsError::Scale {
            what: "sigma".into(),
            index: 0,
            value: sigma,
            requirement: "≥ 0",
        });
    }
    finite_result("y − mu", crps_gaussian_unchecked(mu, sigma, y))
}

/// Mean Gaussian CRPS per horizon step and pooled, for flat `[n_windows, horizon]` arrays of
/// means `mu`, standard deviations `sigma` (each ≥ 0) and outcomes `y`.
pub fn crps_gaussian_per_step(
    mu: &[f64],
    sigma: &[f64],
    y: &[f64],
    horizon: usize,
) -> Result<PerStep<MeanScore>, MetricsError> {
    check_len("sigma vs mu", sigma, mu.len())?;
    check_len("y vs mu", y, mu.len())?;
    check_layout(mu.len(), horizon)?;
    check_finite("mu", mu)?;
    check_finite("sigma", sigma)?;
    check_finite("y", y)?;
    if let Some(index) = sigma.iter().position(|&s| s < 0.0) {
        return Err(MetricsError::Scale {
            what: "sigma".into(),
            index,
            value: sigma[index],
            requirement: "≥ 0",
        });
    }
    let crps: Vec<f64> = mu
        .iter()
        .zip(sigma)
        .zip(y)
        .map(|((&m, &s), &v)| crps_gaussian_unchecked(m, s, v))
        .collect();
    mean_per_step("CRPS", &crps, horizon)
}

/// Pinball loss `ρ_τ(y − q)` of the quantile forecast `q` at level `τ` against the outcome `y`,
/// in the unit of `y`: `τ·(y − q)` when `y ≥ q`, `(1 − τ)·(q − y)` when `y < q`.
///
/// Its expectation is minimised by the true `τ`-quantile. Refuses `τ` outside (0, 1)
/// ([`MetricsError::QuantileLevel`]) and non-finite values.
pub fn pinball_loss(tau: f64, q: f64, y: f64) -> Result<f64, MetricsError> {
    check_tau(tau)?;
    check_scalar("q", q)?;
    check_scalar("y", y)?;
    finite_result("y − q", pinball_unchecked(tau, q, y))
}

fn pinball_unchecked(tau: f64, q: f64, y: f64) -> f64 {
    let u = y - q;
    if u >= 0.0 { tau * u } else { (tau - 1.0) * u }
}

/// Mean pinball loss at level `tau` per horizon step and pooled, for flat `[n_windows, horizon]`
/// arrays of quantile forecasts `q` and outcomes `y`.
pub fn pinball_per_step(
    tau: f64,
    q: &[f64],
    y: &[f64],
    horizon: usize,
) -> Result<PerStep<MeanScore>, MetricsError> {
    check_tau(tau)?;
    check_len("y vs q", y, q.len())?;
    check_layout(q.len(), horizon)?;
    check_finite("q", q)?;
    check_finite("y", y)?;
    let loss: Vec<f64> = q
        .iter()
        .zip(y)
        .map(|(&q, &y)| pinball_unchecked(tau, q, y))
        .collect();
    mean_per_step("pinball loss", &loss, horizon)
}

/// Checked quantile levels `0 < τ₁ < … < τ_K < 1` (K ≥ 1).
///
/// Serialised as the plain list of levels; deserialising checks them again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<f64>", into = "Vec<f64>")]
pub struct QuantileLevels {
    levels: Vec<f64>,
}

impl QuantileLevels {
    /// Checks the levels: at least one, each inside (0, 1), strictly increasing.
    pub fn new(levels: &[f64]) -> Result<Self, MetricsError> {
        if levels.is_empty() {
            return Err(MetricsError::empty("quantile levels"));
        }
        for (index, &value) in levels.iter().enumerate() {
            let inside = value > 0.0 && value < 1.0;
            if !inside || (index > 0 && value <= levels[index - 1]) {
                return Err(MetricsError::QuantileLevel { index, value });
            }
        }
        Ok(Self {
            levels: levels.to_vec(),
        })
    }

    /// The `K` levels `k/(K + 1)`, `k = 1…K`: evenly spread, symmetric about ½.
    pub fn even(k: usize) -> Result<Self, MetricsError> {
        if k == 0 {
            return Err(MetricsError::empty("quantile levels"));
        }
        let levels: Vec<f64> = (1..=k).map(|i| i as f64 / (k + 1) as f64).collect();
        Self::new(&levels)
    }

    /// The levels.
    pub fn levels(&self) -> &[f64] {
        &self.levels
    }

    /// Number of levels, `K`.
    pub fn len(&self) -> usize {
        self.levels.len()
    }

    /// Always false: checked levels hold at least one.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Refuses `q` of the wrong length, non-finite or decreasing (crossing) quantiles.
    fn check_values(&self, what: &str, forecast: usize, q: &[f64]) -> Result<(), MetricsError> {
        check_len(what, q, self.len())?;
        check_finite(what, q)?;
        for index in 1..q.len() {
            if q[index] < q[index - 1] {
                return Err(MetricsError::CrossingQuantiles {
                    what: what.to_owned(),
                    forecast,
                    index,
                    value: q[index],
                    previous: q[index - 1],
                });
            }
        }
        Ok(())
    }
}

impl TryFrom<Vec<f64>> for QuantileLevels {
    type Error = MetricsError;

    fn try_from(levels: Vec<f64>) -> Result<Self, MetricsError> {
        Self::new(&levels)
    }
}

impl From<QuantileLevels> for Vec<f64> {
    fn from(levels: QuantileLevels) -> Self {
        levels.levels
    }
}

/// `∫ f(x)² dx` over an interval of length `len` on which `f` runs linearly from `u` to `v`.
fn sq_integral(u: f64, v: f64, len: f64) -> f64 {
    len * (u * u + u * v + v * v) / 3.0
}

/// Exact CRPS of the piecewise-linear distribution through `(q_k, τ_k)`; see [`crps_quantiles`].
fn crps_quantiles_unchecked(levels: &[f64], q: &[f64], y: f64) -> f64 {
    let k = q.len();
    let mut total = 0.0;
    // Outside [q₁, q_K] the CDF is 0 (below) or 1 (above), so (F − 1{x ≥ y})² is 1 between y
    // and the nearest end, when y lies outside.
    if y < q[0] {
        total += q[0] - y;
    }
    if y > q[k - 1] {
        total += y - q[k - 1];
    }
    for j in 0..k - 1 {
        let (a, b) = (q[j], q[j + 1]);
        let (u, v) = (levels[j], levels[j + 1]);
        if b <= a {
            continue; // tied quantiles: an atom, no width to integrate over
        }
        total += if y <= a {
            sq_integral(u - 1.0, v - 1.0, b - a)
        } else if y >= b {
            sq_integral(u, v, b - a)
        } else {
            let fy = u + (v - u) * (y - a) / (b - a);
            sq_integral(u, fy, y - a) + sq_integral(fy - 1.0, v - 1.0, b - y)
        };
    }
    total
}

/// CRPS of a quantile forecast (values `q` at `levels`) against the outcome `y`, in the unit of
/// `y`: the **exact** CRPS `∫ (F(x) − 1{x ≥ y})² dx` of the distribution `F` that interpolates
/// the quantiles linearly, `F(q_k) = τ_k`, and puts the tail masses `τ₁` and `1 − τ_K` as atoms
/// on `q₁` and `q_K`.
///
/// Any levels in (0, 1) work, evenly spread or not; tied quantiles are atoms. With one level the
/// forecast is a point mass and the CRPS is `|y − q₁|`. As the levels fill (0, 1) it tends to the
/// CRPS of the distribution the quantiles come from. It is not the common approximation
/// `2/K·Σ ρ_τk(y − q_k)`, which weighs each level equally whatever the gaps. Refuses `q` of
/// another length than `levels`, non-finite values and crossing quantiles (`q_{k+1} < q_k`).
pub fn crps_quantiles(levels: &QuantileLevels, q: &[f64], y: f64) -> Result<f64, MetricsError> {
    levels.check_values("q", 0, q)?;
    check_scalar("y", y)?;
    finite_result("CRPS", crps_quantiles_unchecked(levels.levels(), q, y))
}

/// Mean quantile CRPS ([`crps_quantiles`]) per horizon step and pooled. `q` is laid out
/// `[n_windows, horizon, K]` (the `K` quantiles of forecast `w·horizon + k` at
/// `(w·horizon + k)·K`), `y` is `[n_windows, horizon]`.
pub fn crps_quantiles_per_step(
    levels: &QuantileLevels,
    q: &[f64],
    y: &[f64],
    horizon: usize,
) -> Result<PerStep<MeanScore>, MetricsError> {
    let k = levels.len();
    check_len("q vs y · K", q, y.len() * k)?;
    check_layout(y.len(), horizon)?;
    check_finite("y", y)?;
    let crps = q
        .chunks_exact(k)
        .zip(y)
        .enumerate()
        .map(|(i, (qi, &yi))| {
            levels.check_values("q", i, qi)?;
            Ok(crps_quantiles_unchecked(levels.levels(), qi, yi))
        })
        .collect::<Result<Vec<f64>, MetricsError>>()?;
    mean_per_step("CRPS", &crps, horizon)
}

/// Refuses non-finite ends and `lo > hi`; lengths already checked.
fn check_intervals(lo: &[f64], hi: &[f64]) -> Result<(), MetricsError> {
    check_finite("lo", lo)?;
    check_finite("hi", hi)?;
    match lo.iter().zip(hi).position(|(l, h)| l > h) {
        Some(index) => Err(MetricsError::InvertedInterval {
            index,
            lo: lo[index],
            hi: hi[index],
        }),
        None => Ok(()),
    }
}

/// Coverage and mean width of the closed intervals `[lo_i, hi_i]` for the outcomes `y_i`.
///
/// Refuses empty or unequal slices, non-finite values and `lo_i > hi_i`.
pub fn interval_scores(lo: &[f64], hi: &[f64], y: &[f64]) -> Result<IntervalScores, MetricsError> {
    check_len("hi vs lo", hi, lo.len())?;
    check_len("y vs lo", y, lo.len())?;
    if lo.is_empty() {
        return Err(MetricsError::empty("intervals"));
    }
    Ok(interval_scores_per_step(lo, hi, y, 1)?.pooled)
}

/// [`IntervalScores`] per horizon step and pooled, for flat `[n_windows, horizon]` arrays of
/// lower ends, upper ends and outcomes.
pub fn interval_scores_per_step(
    lo: &[f64],
    hi: &[f64],
    y: &[f64],
    horizon: usize,
) -> Result<PerStep<IntervalScores>, MetricsError> {
    check_len("hi vs lo", hi, lo.len())?;
    check_len("y vs lo", y, lo.len())?;
    let windows = check_layout(lo.len(), horizon)?;
    check_intervals(lo, hi)?;
    check_finite("y", y)?;
    let mut hits = vec![0usize; horizon];
    let mut widths = vec![0.0; horizon];
    for (i, ((&l, &h), &v)) in lo.iter().zip(hi).zip(y).enumerate() {
        let k = i % horizon;
        hits[k] += usize::from(l <= v && v <= h);
        widths[k] += h - l;
    }
    let steps = hits
        .iter()
        .zip(&widths)
        .map(|(&c, &w)| {
            Ok(IntervalScores {
                coverage: c as f64 / windows as f64,
                mean_width: finite_result("hi − lo", w / windows as f64)?,
                n: windows,
            })
        })
        .collect::<Result<Vec<_>, MetricsError>>()?;
    let n = lo.len();
    let pooled = IntervalScores {
        coverage: hits.iter().sum::<usize>() as f64 / n as f64,
        mean_width: finite_result("hi − lo", widths.iter().sum::<f64>() / n as f64)?,
        n,
    };
    Ok(PerStep { steps, pooled })
}

/// Share of windows whose outcomes lie inside their intervals at **every** step (the joint
/// coverage that the Bonferroni-corrected conformal radii guarantee), for flat
/// `[n_windows, horizon]` arrays.
pub fn joint_coverage(
    lo: &[f64],
    hi: &[f64],
    y: &[f64],
    horizon: usize,
) -> Result<f64, MetricsError> {
    check_len("hi vs lo", hi, lo.len())?;
    check_len("y vs lo", y, lo.len())?;
    let windows = check_layout(lo.len(), horizon)?;
    check_intervals(lo, hi)?;
    check_finite("y", y)?;
    let covered = lo
        .chunks_exact(horizon)
        .zip(hi.chunks_exact(horizon))
        .zip(y.chunks_exact(horizon))
        .filter(|((l, h), v)| l.iter().zip(*h).zip(*v).all(|((l, h), v)| l <= v && v <= h))
        .count();
    Ok(covered as f64 / windows as f64)
}

#[cfg(test)]
mod tests {
    //! The private pieces; the public functions are tested in `tests/it/probabilistic.rs`.

    use super::*;

    #[test]
    fn linear_square_integral() {
        // f = 1 + x on [0, 2]: ∫ (1 + x)² = [(1 + x)³/3]₀² = (27 − 1)/3.
        assert!((sq_integral(1.0, 3.0, 2.0) - 26.0 / 3.0).abs() < 1e-14);
    }

    #[test]
    fn tied_quantiles_are_atoms() {
        // Three levels, all at 0: a point mass at 0.
        let l = [0.25, 0.5, 0.75];
        assert!((crps_quantiles_unchecked(&l, &[0.0; 3], 2.0) - 2.0).abs() < 1e-15);
    }
}
