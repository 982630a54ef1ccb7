//! Probabilistic forecasts: proper scores, interval coverage and split-conformal intervals.
//!
//! Model-free machinery, so that the LSTM and the baselines are scored like for like whatever
//! uncertainty they produce:
//!
//! - scores ([`scores`]): the CRPS of a Gaussian forecast in closed form, the exact CRPS of a set
//!   of quantiles, the pinball loss, and the coverage and mean width of intervals, for one
//!   forecast, per horizon step and pooled ([`PerStep`]);
//! - split-conformal calibration ([`conformal`]): one radius per horizon step from held-out
//!   nonconformity scores, per step ([`ConformalMode::Marginal`]) or jointly over all steps with
//!   the Bonferroni correction of CF-RNN ([`ConformalMode::Joint`]), and the intervals they give;
//! - adaptive conformal inference ([`adaptive`]): intervals that recalibrate online on the run
//!   they forecast, as outcomes become known (Gibbs and Candès 2021), and its version that
//!   weighs several step sizes online ([`dtaci`], Gibbs and Candès 2024);
//! - the error function and the standard normal distribution ([`normal`]), after W. J. Cody.
//!
//! Formulas and the procedure are in `docs/metrics.md`, section "Probabilistic forecasts".
//!
//! ```
//! use metrics::probabilistic::{ConformalMode, ConformalRadii, abs_scores, crps_gaussian};
//!
//! // CRPS of N(0, 1) at its mean: 2φ(0) − 1/√π.
//! assert!((crps_gaussian(0.0, 1.0, 0.0)? - 0.233_694_977_255_109_07).abs() < 1e-15);
//!
//! // 19 calibration windows of one step, residuals 1…19: at α = 0.1 the radius is the
//! // ⌈20 · 0.9⌉ = 18th smallest.
//! let actual: Vec<f64> = (1..=19).map(f64::from).collect();
//! let scores = abs_scores(&vec![0.0; 19], &actual)?;
//! let radii = ConformalRadii::calibrate(&scores, 1, 0.1, ConformalMode::Marginal)?;
//! assert_eq!(radii.radii, vec![18.0]);
//! let iv = radii.intervals(&[5.0])?;
//! assert_eq!((iv.lo[0], iv.hi[0]), (-13.0, 23.0));
//! # Ok::<(), metrics::MetricsError>(())
//! ```

pub mod adaptive;
pub mod conformal;
pub mod dtaci;
pub mod normal;
pub mod scores;

pub use adaptive::{
    AdaptiveConfig, AdaptiveConfigRaw, OnlineForecasts, OnlineIntervals, adaptive_intervals,
};
pub use conformal::{
    ConformalMode, ConformalRadii, Intervals, abs_scores, conformal_quantile, conformal_rank,
    scaled_scores,
};
pub use dtaci::{DtAciConfig, DtAciConfigRaw, DtAciIntervals, dtaci_intervals};
pub use normal::{erf, erfc, normal_cdf, normal_pdf};
pub use scores::{
    IntervalScores, MeanScore, PerStep, QuantileLevels, crps_gaussian, crps_gaussian_per_step,
    crps_quantiles, crps_quantiles_per_step, interval_scores, interval_scores_per_step,
    joint_coverage, pinball_loss, pinball_per_step,
};
