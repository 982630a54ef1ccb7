//! The speed advisory shown to the driver: a piecewise-linear profile over time or position.

use crate::TraceError;

/// What an advisory profile is indexed by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdvisoryBasis {
    /// Speed over time since the run's start (`t_s`).
    Time,
    /// Speed over position along the route (`x_m`): the display shows what is advised *here*,
    /// whatever the driver's delay, which keeps advised stops at the stop lines.
    Position,
}

/// A piecewise-linear advisory: `v_ref` at strictly increasing knots, held constant beyond the
/// first and last knot.
#[derive(Debug, Clone, PartialEq)]
pub struct Advisory {
    basis: AdvisoryBasis,
    knots: Vec<f64>,
    v_ref_mps: Vec<f64>,
}

impl Advisory {
    /// Checks and builds a profile: at least one knot, equal lengths, finite values, knots
    /// strictly increasing, speeds ≥ 0.
    pub fn new(
        basis: AdvisoryBasis,
        knots: Vec<f64>,
        v_ref_mps: Vec<f64>,
    ) -> Result<Self, TraceError> {
        if knots.is_empty() {
            return Err(TraceError::Advisory {
                index: 0,
                reason: "no knots",
            });
        }
        if knots.len() != v_ref_mps.len() {
            return Err(TraceError::Advisory {
                index: knots.len().min(v_ref_mps.len()),
                reason: "knots and speeds differ in length",
            });
        }
        for (i, (&k, &v)) in knots.iter().zip(&v_ref_mps).enumerate() {
            if !k.is_finite() || !v.is_finite() {
                return Err(TraceError::Advisory {
                    index: i,
                    reason: "value is not finite",
                });
            }
            if v < 0.0 {
                return Err(TraceError::Advisory {
                    index: i,
                    reason: "negative speed",
                });
            }
            if i > 0 && k <= knots[i - 1] {
                return Err(TraceError::Advisory {
                    index: i,
                    reason: "knots must strictly increase",
                });
            }
        }
        Ok(Self {
            basis,
            knots,
            v_ref_mps,
        })
    }

    /// Time or position.
    pub fn basis(&self) -> AdvisoryBasis {
        self.basis
    }

    /// The knots (s or m).
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The advised speeds at the knots, m/s.
    pub fn speeds(&self) -> &[f64] {
        &self.v_ref_mps
    }

    /// Advised speed for a driver at position `x` at time `t`, m/s.
    #[inline]
    pub fn at(&self, t: f64, x: f64) -> f64 {
        let s = match self.basis {
            AdvisoryBasis::Time => t,
            AdvisoryBasis::Position => x,
        };
        self.interpolate(s)
    }

    /// Linear interpolation at `s` (time or position), held flat outside the knots.
    pub fn interpolate(&self, s: f64) -> f64 {
        let k = &self.knots;
        let n = k.len();
        if s <= k[0] {
            return self.v_ref_mps[0];
        }
        if s >= k[n - 1] {
            return self.v_ref_mps[n - 1];
        }
        let j = k.partition_point(|&kk| kk <= s);
        let (k0, k1) = (k[j - 1], k[j]);
        let (v0, v1) = (self.v_ref_mps[j - 1], self.v_ref_mps[j]);
        v0 + (v1 - v0) * (s - k0) / (k1 - k0)
    }
}
