//! What the driver tracks: an advisory profile or the posted limits (both read through a
//! cursor, since time and position move forward), and an optional lead vehicle.

use traces::{Advisory, AdvisoryBasis, Run, Zone};

use crate::EdmError;

/// A speed reference the engine samples at `(t, x)`.
pub(crate) trait Reference {
    /// Reference speed, m/s.
    fn at(&mut self, t: f64, x: f64) -> f64;
    /// True when the reference is indexed by position (it cannot change while at rest).
    fn position_based(&self) -> bool;
}

/// Slope of each segment of an advisory, for long simulations (saves a division per query).
pub(crate) fn slopes(adv: &Advisory) -> Vec<f64> {
    let (k, v) = (adv.knots(), adv.speeds());
    (1..k.len())
        .map(|i| (v[i] - v[i - 1]) / (k[i] - k[i - 1]))
        .collect()
}

/// An advisory read with a moving cursor: amortised O(1) per query for monotone queries, and
/// still exact when a query steps back (the integrator's predictor may overshoot slightly).
#[derive(Debug, Clone)]
pub(crate) struct AdvisoryRef<'a> {
    knots: &'a [f64],
    speeds: &'a [f64],
    /// Precomputed segment slopes (from [`slopes`]), or empty to divide per query.
    slopes: &'a [f64],
    by_x: bool,
    j: usize,
}

impl<'a> AdvisoryRef<'a> {
    /// A cursor that divides per query (for short horizons).
    pub(crate) fn new(adv: &'a Advisory) -> Self {
        Self::with_slopes(adv, &[])
    }

    /// A cursor using `slopes`, which must be [`slopes`]`(adv)` or empty.
    pub(crate) fn with_slopes(adv: &'a Advisory, slopes: &'a [f64]) -> Self {
        Self {
            knots: adv.knots(),
            speeds: adv.speeds(),
            slopes,
            by_x: adv.basis() == AdvisoryBasis::Position,
            j: 0,
        }
    }
}

impl Reference for AdvisoryRef<'_> {
    #[inline(always)]
    fn at(&mut self, t: f64, x: f64) -> f64 {
        let s = if self.by_x { x } else { t };
        let k = self.knots;
        let n = k.len();
        if s <= k[0] {
            return self.speeds[0];
        }
        if s >= k[n - 1] {
            return self.speeds[n - 1];
        }
        // Here k[0] < s < k[n−1], so both loops stop inside the slice.
        let mut j = self.j.min(n - 2);
        while s >= k[j + 1] {
            j += 1;
        }
        while s < k[j] {
            j -= 1;
        }
        self.j = j;
        let v0 = self.speeds[j];
        match self.slopes.get(j) {
            Some(&m) => v0 + m * (s - k[j]),
            None => v0 + (self.speeds[j + 1] - v0) * (s - k[j]) / (k[j + 1] - k[j]),
        }
    }

    fn position_based(&self) -> bool {
        self.by_x
    }
}

/// The route's posted limits as the reference (piecewise constant over position).
#[derive(Debug, Clone)]
pub(crate) struct LimitRef<'a> {
    zones: &'a [Zone],
    j: usize,
}

impl<'a> LimitRef<'a> {
    pub(crate) fn new(zones: &'a [Zone]) -> Self {
        Self { zones, j: 0 }
    }
}

impl Reference for LimitRef<'_> {
    #[inline(always)]
    fn at(&mut self, _t: f64, x: f64) -> f64 {
        let z = self.zones;
        while self.j + 1 < z.len() && x >= z[self.j].end_m {
            self.j += 1;
        }
        while self.j > 0 && x < z[self.j].start_m {
            self.j -= 1;
        }
        z[self.j].limit_mps
    }

    fn position_based(&self) -> bool {
        true
    }
}

/// A lead vehicle's trajectory: time, position of its rear bumper and speed.
///
/// Between samples position and speed are interpolated linearly; before the first and after the
/// last sample the lead is extrapolated at constant speed.
#[derive(Debug, Clone, PartialEq)]
pub struct Lead {
    t_s: Vec<f64>,
    rear_x_m: Vec<f64>,
    v_mps: Vec<f64>,
}

impl Lead {
    /// Checks and builds a trajectory: at least one sample, equal lengths, finite values,
    /// strictly increasing time, speeds ≥ 0.
    pub fn new(t_s: Vec<f64>, rear_x_m: Vec<f64>, v_mps: Vec<f64>) -> Result<Self, EdmError> {
        if t_s.is_empty() {
            return Err(EdmError::Lead {
                index: 0,
                reason: "no samples",
            });
        }
        if rear_x_m.len() != t_s.len() || v_mps.len() != t_s.len() {
            return Err(EdmError::Lead {
                index: t_s.len().min(rear_x_m.len()).min(v_mps.len()),
                reason: "time, position and speed differ in length",
            });
        }
        for i in 0..t_s.len() {
            if !(t_s[i].is_finite() && rear_x_m[i].is_finite() && v_mps[i].is_finite()) {
                return Err(EdmError::Lead {
                    index: i,
                    reason: "value is not finite",
                });
            }
            if v_mps[i] < 0.0 {
                return Err(EdmError::Lead {
                    index: i,
                    reason: "negative speed",
                });
            }
            if i > 0 && t_s[i] <= t_s[i - 1] {
                return Err(EdmError::Lead {
                    index: i,
                    reason: "time must strictly increase",
                });
            }
        }
        Ok(Self {
            t_s,
            rear_x_m,
            v_mps,
        })
    }

    /// A lead that drives at constant speed `v_mps` with its rear at `rear_x_m` at time `t_s`.
    pub fn constant_speed(t_s: f64, rear_x_m: f64, v_mps: f64) -> Result<Self, EdmError> {
        Self::new(vec![t_s], vec![rear_x_m], vec![v_mps])
    }

    /// The lead as recorded or simulated in `run`, with a body `length_m` long (its rear is
    /// `x − length`).
    pub fn from_run(run: &Run, length_m: f64) -> Result<Self, EdmError> {
        if !(length_m.is_finite() && length_m >= 0.0) {
            return Err(EdmError::Lead {
                index: 0,
                reason: "vehicle length must be finite and ≥ 0",
            });
        }
        let c = run.channels();
        Self::new(
            c.t_s.clone(),
            c.x_m.iter().map(|x| x - length_m).collect(),
            c.v_mps.clone(),
        )
    }

    /// Sample times, s.
    pub fn t_s(&self) -> &[f64] {
        &self.t_s
    }
    /// Rear-bumper positions, m.
    pub fn rear_x_m(&self) -> &[f64] {
        &self.rear_x_m
    }
    /// Speeds, m/s.
    pub fn v_mps(&self) -> &[f64] {
        &self.v_mps
    }
}

/// Reads a [`Lead`] at increasing times.
#[derive(Debug, Clone)]
pub(crate) struct LeadCursor<'a> {
    lead: &'a Lead,
    j: usize,
}

impl<'a> LeadCursor<'a> {
    pub(crate) fn new(lead: &'a Lead) -> Self {
        Self { lead, j: 0 }
    }

    /// Rear position and speed at `t`.
    #[inline]
    pub(crate) fn at(&mut self, t: f64) -> (f64, f64) {
        let l = self.lead;
        let n = l.t_s.len();
        if t <= l.t_s[0] {
            return (l.rear_x_m[0] - l.v_mps[0] * (l.t_s[0] - t), l.v_mps[0]);
        }
        if t >= l.t_s[n - 1] {
            return (
                l.rear_x_m[n - 1] + l.v_mps[n - 1] * (t - l.t_s[n - 1]),
                l.v_mps[n - 1],
            );
        }
        let mut j = self.j.min(n - 2);
        while t >= l.t_s[j + 1] {
            j += 1;
        }
        while t < l.t_s[j] {
            j -= 1;
        }
        self.j = j;
        let w = (t - l.t_s[j]) / (l.t_s[j + 1] - l.t_s[j]);
        (
            l.rear_x_m[j] + (l.rear_x_m[j + 1] - l.rear_x_m[j]) * w,
            l.v_mps[j] + (l.v_mps[j + 1] - l.v_mps[j]) * w,
        )
    }
}

#[cfg(test)]
mod tests {
    //! The cursors agree with the data model's own interpolation.
    use super::*;

    #[test]
    fn advisory_cursor_matches_interpolate_forwards_and_back() {
        let adv = Advisory::new(
            AdvisoryBasis::Position,
            vec![0.0, 10.0, 25.0, 40.0],
            vec![0.0, 8.0, 12.0, 5.0],
        )
        .unwrap();
        let m = slopes(&adv);
        let mut c = AdvisoryRef::new(&adv);
        let mut cs = AdvisoryRef::with_slopes(&adv, &m);
        for x in [
            -1.0, 0.0, 3.0, 10.0, 24.9, 30.0, 12.0, 2.0, 39.0, 40.0, 55.0,
        ] {
            let want = adv.interpolate(x);
            assert!((c.at(0.0, x) - want).abs() < 1e-12, "x = {x}");
            assert!((cs.at(0.0, x) - want).abs() < 1e-12, "x = {x}");
        }
    }

    #[test]
    fn lead_extrapolates_at_constant_speed() {
        let lead = Lead::new(vec![0.0, 10.0], vec![100.0, 150.0], vec![5.0, 5.0]).unwrap();
        let mut c = LeadCursor::new(&lead);
        assert_eq!(c.at(-2.0), (90.0, 5.0));
        assert_eq!(c.at(5.0), (125.0, 5.0));
        assert_eq!(c.at(12.0), (160.0, 5.0));
        assert!(Lead::new(vec![0.0, 0.0], vec![0.0, 1.0], vec![1.0, 1.0]).is_err());
        assert!(Lead::new(vec![0.0], vec![0.0], vec![-1.0]).is_err());
    }
}
