//! Parameters of the advisory makers: [`AdvisoryParamsRaw`] as written, checked by
//! [`AdvisoryParamsRaw::check`] into the [`AdvisoryParams`] the makers accept.

use serde::{Deserialize, Serialize};

use crate::AdvisoryError;

/// Parameters as written by a user. Unchecked; `Default` gives the documented defaults
/// (`docs/advisory.md`, "Parameters").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdvisoryParamsRaw {
    /// Stage spacing of the DP along the route (and knot spacing of both profiles), m.
    pub dx_m: f64,
    /// Speed-grid step of the DP, m/s.
    pub dv_mps: f64,
    /// Comfort acceleration: largest speed-up between two knots, m/s².
    pub accel_mps2: f64,
    /// Comfort deceleration: largest slow-down between two knots, m/s² (> 0).
    pub decel_mps2: f64,
    /// Standstill at every stop sign's line, s (0: a stop at an instant).
    pub stop_dwell_s: f64,
    /// Fraction of the speed limit the `limit` profile cruises at (the eco profile is bounded
    /// by the limit itself).
    pub limit_fraction: f64,
    /// Longest plan, s: a label later than this is dropped.
    pub horizon_s: f64,
    /// Labels the DP keeps per (stage, speed) state, each at a different arrival time (1: the
    /// classic one label per state).
    pub labels: usize,
    /// Arrival times closer than this share one label slot (the cheaper one stays), s.
    pub label_gap_s: f64,
    /// Margin on a light's green window, s: the eco DP crosses a line moving only when the
    /// light is green from this long before the planned arrival to this long after it (room
    /// for a driver who is early or late; 0: green at the instant of arrival).
    pub green_margin_s: f64,
}

impl Default for AdvisoryParamsRaw {
    fn default() -> Self {
        Self {
            dx_m: 10.0,
            dv_mps: 0.5,
            accel_mps2: 1.5,
            decel_mps2: 2.0,
            stop_dwell_s: 0.0,
            limit_fraction: 1.0,
            horizon_s: 7200.0,
            labels: 8,
            label_gap_s: 2.0,
            green_margin_s: 0.0,
        }
    }
}

/// Most labels per state.
pub const MAX_LABELS: usize = 64;

impl AdvisoryParamsRaw {
    /// Checks every field; the error names the first bad one.
    pub fn check(&self) -> Result<AdvisoryParams, AdvisoryError> {
        let bad = |field, value, reason| {
            Err(AdvisoryError::Param {
                field,
                value,
                reason,
            })
        };
        for (field, v, lo, hi) in [
            ("dx_m", self.dx_m, 0.1, 1000.0),
            ("dv_mps", self.dv_mps, 0.01, 10.0),
            ("accel_mps2", self.accel_mps2, 0.05, 10.0),
            ("decel_mps2", self.decel_mps2, 0.05, 10.0),
            ("horizon_s", self.horizon_s, 1.0, 1e6),
            ("label_gap_s", self.label_gap_s, 0.0, 1e4),
            ("green_margin_s", self.green_margin_s, 0.0, 30.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return bad(field, v, range_reason(field));
            }
        }
        if !(self.stop_dwell_s.is_finite() && (0.0..=600.0).contains(&self.stop_dwell_s)) {
            return bad(
                "stop_dwell_s",
                self.stop_dwell_s,
                "must be finite, in [0, 600] s",
            );
        }
        if !(self.limit_fraction.is_finite()
            && self.limit_fraction > 0.0
            && self.limit_fraction <= 1.0)
        {
            return bad(
                "limit_fraction",
                self.limit_fraction,
                "must be in (0, 1]: the profile stays within the limit",
            );
        }
        if self.labels == 0 || self.labels > MAX_LABELS {
            return bad(
                "labels",
                self.labels as f64,
                "must be an integer in [1, 64]",
            );
        }
        Ok(AdvisoryParams { raw: *self })
    }
}

fn range_reason(field: &str) -> &'static str {
    match field {
        "dx_m" => "must be finite, in [0.1, 1000] m",
        "dv_mps" => "must be finite, in [0.01, 10] m/s",
        "accel_mps2" => "must be finite, in [0.05, 10] m/s²",
        "decel_mps2" => "must be finite, in [0.05, 10] m/s² (a magnitude)",
        "horizon_s" => "must be finite, in [1, 1e6] s",
        "green_margin_s" => "must be finite, in [0, 30] s",
        _ => "must be finite, in [0, 1e4] s",
    }
}

/// Validated parameters: every field finite and inside its documented range. The only form
/// [`crate::limit`] and [`crate::eco`] accept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdvisoryParams {
    raw: AdvisoryParamsRaw,
}

impl Default for AdvisoryParams {
    /// Every parameter at its default.
    fn default() -> Self {
        Self {
            raw: AdvisoryParamsRaw::default(),
        }
    }
}

impl AdvisoryParams {
    /// The parameters as given.
    pub fn raw(&self) -> &AdvisoryParamsRaw {
        &self.raw
    }
    /// Stage spacing, m.
    pub fn dx_m(&self) -> f64 {
        self.raw.dx_m
    }
    /// Speed-grid step, m/s.
    pub fn dv_mps(&self) -> f64 {
        self.raw.dv_mps
    }
    /// Comfort acceleration, m/s².
    pub fn accel_mps2(&self) -> f64 {
        self.raw.accel_mps2
    }
    /// Comfort deceleration (a magnitude), m/s².
    pub fn decel_mps2(&self) -> f64 {
        self.raw.decel_mps2
    }
    /// Dwell at a stop sign, s.
    pub fn stop_dwell_s(&self) -> f64 {
        self.raw.stop_dwell_s
    }
    /// Fraction of the limit the `limit` profile cruises at.
    pub fn limit_fraction(&self) -> f64 {
        self.raw.limit_fraction
    }
    /// Longest plan, s.
    pub fn horizon_s(&self) -> f64 {
        self.raw.horizon_s
    }
    /// Labels per state.
    pub fn labels(&self) -> usize {
        self.raw.labels
    }
    /// Arrival-time gap between labels of one state, s.
    pub fn label_gap_s(&self) -> f64 {
        self.raw.label_gap_s
    }
    /// Margin on a light's green window, s.
    pub fn green_margin_s(&self) -> f64 {
        self.raw.green_margin_s
    }
}
