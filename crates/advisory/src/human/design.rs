//! The design's search space as written ([`DesignRaw`]), its check into [`Design`], the bounds
//! the check enforces, and the statistic (mean or quantile) taken over the driver models.

use serde::{Deserialize, Serialize};

use super::LAMBDA_MAX;
use crate::AdvisoryError;

/// Most values per design variable.
pub const MAX_CANDIDATES: usize = 16;
/// Most bisection steps on λ per shape.
pub const MAX_BISECTION: usize = 30;
/// Most timing rounds.
pub const MAX_TIMING_ROUNDS: usize = 10;
/// Most evaluations of the knot refinement.
pub const MAX_REFINE_EVALUATIONS: usize = 10_000;

/// The design's search space and statistic, as written. Unchecked; `Default` gives the
/// documented defaults (`docs/advisory.md`, "Human-aware design").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DesignRaw {
    /// Comfort accelerations the profile may plan with, m/s².
    pub accel_mps2: Vec<f64>,
    /// Comfort decelerations the profile may plan with, m/s² (magnitudes).
    pub decel_mps2: Vec<f64>,
    /// Margins on the lights' green windows, s.
    pub green_margin_s: Vec<f64>,
    /// The statistic over the driver models of energy and of travel time: `None` the mean,
    /// `Some(q)` the `q`-quantile (e.g. 0.8: a design for the costlier drivers).
    pub quantile: Option<f64>,
    /// Bisection steps on λ per shape, after the bracket is found.
    pub bisection_steps: usize,
    /// First time price of the bracket search, J/s (the eco plan's λ at a similar budget is a
    /// good start: the bracket is then found in a step or two).
    pub time_price_start_j_per_s: f64,
    /// Timing rounds after the grid: the models' mean delay behind the best plan at every
    /// light is measured, and the best shape is planned again with the green windows checked
    /// at the delayed time (0: the grid alone).
    pub timing_rounds: usize,
    /// Green-window margins tried in the timing rounds, s (around the delayed arrival).
    pub timed_margin_s: Vec<f64>,
    /// Evaluations of the knot refinement (CMA-ES over one speed scale per section between
    /// stop lines, from the best plan; 0: no refinement).
    pub refine_evaluations: usize,
    /// Largest relative change of a section's speeds in the refinement: scales lie in
    /// `[1 − r, 1 + r]`.
    pub refine_range: f64,
    /// Seed of the refinement's CMA-ES.
    pub refine_seed: u64,
}

impl Default for DesignRaw {
    fn default() -> Self {
        Self {
            accel_mps2: vec![0.8, 1.5],
            decel_mps2: vec![1.0, 2.0],
            green_margin_s: vec![0.0, 4.0],
            quantile: None,
            bisection_steps: 6,
            time_price_start_j_per_s: 2000.0,
            timing_rounds: 0,
            timed_margin_s: vec![4.0, 8.0],
            refine_evaluations: 0,
            refine_range: 0.15,
            refine_seed: 17,
        }
    }
}

impl DesignRaw {
    /// Checks every field; the error names the first bad one.
    pub fn check(&self) -> Result<Design, AdvisoryError> {
        let bad = |field, value, reason| {
            Err(AdvisoryError::Param {
                field,
                value,
                reason,
            })
        };
        for (field, list, lo, hi) in [
            ("design.accel_mps2", &self.accel_mps2, 0.05, 10.0),
            ("design.decel_mps2", &self.decel_mps2, 0.05, 10.0),
            ("design.green_margin_s", &self.green_margin_s, 0.0, 30.0),
            ("design.timed_margin_s", &self.timed_margin_s, 0.0, 30.0),
        ] {
            if list.is_empty() || list.len() > MAX_CANDIDATES {
                return bad(
                    field,
                    list.len() as f64,
                    "must list between 1 and 16 values",
                );
            }
            for &v in list {
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return bad(field, v, "a value outside the parameter's range");
                }
            }
        }
        if let Some(q) = self.quantile
            && !(q.is_finite() && (0.0..=1.0).contains(&q))
        {
            return bad("design.quantile", q, "must lie in [0, 1]");
        }
        let l = self.time_price_start_j_per_s;
        if !(l.is_finite() && l > 0.0 && l <= LAMBDA_MAX) {
            return bad(
                "design.time_price_start_j_per_s",
                l,
                "must lie in (0, 1e6] J/s",
            );
        }
        if self.refine_evaluations > MAX_REFINE_EVALUATIONS {
            return bad(
                "design.refine_evaluations",
                self.refine_evaluations as f64,
                "must be at most 10000",
            );
        }
        let r = self.refine_range;
        if !(r.is_finite() && r > 0.0 && r <= 0.5) {
            return bad("design.refine_range", r, "must lie in (0, 0.5]");
        }
        if self.timing_rounds > MAX_TIMING_ROUNDS {
            return bad(
                "design.timing_rounds",
                self.timing_rounds as f64,
                "must be at most 10",
            );
        }
        if self.bisection_steps > MAX_BISECTION {
            return bad(
                "design.bisection_steps",
                self.bisection_steps as f64,
                "must be at most 30",
            );
        }
        Ok(Design { raw: self.clone() })
    }
}

/// A checked [`DesignRaw`]: the only form [`human_aware`](super::human_aware) accepts. Its
/// default is the raw default, which passes the check (a unit test says so).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Design {
    raw: DesignRaw,
}

impl Design {
    /// The fields as given.
    pub fn raw(&self) -> &DesignRaw {
        &self.raw
    }

    /// The statistic of `values` (the mean, or the design's quantile, linear between ranks).
    pub fn statistic(&self, values: &[f64]) -> f64 {
        statistic(values, self.raw.quantile)
    }
}

/// The mean of `values`, or their `q`-quantile (linear between order statistics); 0 if empty.
pub fn statistic(values: &[f64], quantile: Option<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    match quantile {
        None => values.iter().sum::<f64>() / values.len() as f64,
        Some(q) => {
            let mut v = values.to_vec();
            v.sort_by(f64::total_cmp);
            let pos = q * (v.len() - 1) as f64;
            let (i, w) = (pos.floor() as usize, pos - pos.floor());
            let j = (i + 1).min(v.len() - 1);
            v[i] + (v[j] - v[i]) * w
        }
    }
}
