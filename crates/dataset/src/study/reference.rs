//! Reference advisories that need no driver model: the speed limit, scaled down a little,
//! with speed-ups that fade out near the target, constant-deceleration slow-downs, and a stop
//! at every stop sign and light. Useful for demos and tests, and as a stand-in where the EDM's advisories are not
//! wanted; the study itself takes whatever advisories it is given.

use traces::{Advisory, AdvisoryBasis, Route};

use crate::DatasetError;

/// Knot spacing of the profiles, m.
const STEP_M: f64 = 5.0;

/// The shape of one reference profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceShape {
    /// Fraction of the speed limit cruised at, in (0, 1.5].
    pub limit_fraction: f64,
    /// Acceleration of speed-ups, m/s² (> 0).
    pub accel_mps2: f64,
    /// Deceleration of slow-downs and stops, m/s² (> 0).
    pub decel_mps2: f64,
}

impl ReferenceShape {
    /// Level `i` of `n` from gentle (0) to brisk (n − 1): 90–100 % of the limit, 0.7–1.7 m/s²
    /// up, 0.8–2.0 m/s² down.
    pub fn level(i: usize, n: usize) -> Self {
        let u = if n > 1 {
            i.min(n - 1) as f64 / (n - 1) as f64
        } else {
            0.5
        };
        Self {
            limit_fraction: 0.9 + 0.1 * u,
            accel_mps2: 0.7 + 1.0 * u,
            decel_mps2: 0.8 + 1.2 * u,
        }
    }
}

/// A position-based reference advisory of the given shape: from a standstill at `x = 0`, to 0
/// at every stop line, cruising at the scaled limit in between.
pub fn reference_advisory(route: &Route, shape: &ReferenceShape) -> Result<Advisory, DatasetError> {
    for (field, value, ok) in [
        (
            "limit_fraction",
            shape.limit_fraction,
            shape.limit_fraction > 0.0 && shape.limit_fraction <= 1.5,
        ),
        ("accel_mps2", shape.accel_mps2, shape.accel_mps2 > 0.0),
        ("decel_mps2", shape.decel_mps2, shape.decel_mps2 > 0.0),
    ] {
        if !(value.is_finite() && ok) {
            return Err(DatasetError::Config {
                field: format!("reference.{field}"),
                value,
                reason: "out of range",
            });
        }
    }
    let length = route.length_m();
    let mut xs: Vec<f64> = (0..)
        .map(|i| i as f64 * STEP_M)
        .take_while(|&x| x < length)
        .collect();
    xs.push(length);
    let stops: Vec<f64> = route.stops().iter().map(|s| s.x_m).collect();
    xs.extend(&stops);
    xs.sort_by(f64::total_cmp);
    xs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let is_stop = |x: f64| x == 0.0 || stops.iter().any(|&s| (s - x).abs() < 1e-9);
    let cap: Vec<f64> = xs
        .iter()
        .map(|&x| {
            if is_stop(x) {
                0.0
            } else {
                shape.limit_fraction * route.speed_limit_at(x)
            }
        })
        .collect();
    let mut v = cap.clone();
    // Speed-ups fade out near the target, `d(v²)/dx = 2a(1 − (v/v_cap)⁴)`, as a driver's do.
    for i in 1..v.len() {
        let target = cap[i].max(1e-9);
        let fade = (1.0 - (v[i - 1] / target).powi(4)).max(0.0);
        let reach = (v[i - 1].powi(2) + 2.0 * shape.accel_mps2 * fade * (xs[i] - xs[i - 1])).sqrt();
        v[i] = v[i].min(reach);
    }
    for i in (0..v.len() - 1).rev() {
        let reach = (v[i + 1].powi(2) + 2.0 * shape.decel_mps2 * (xs[i + 1] - xs[i])).sqrt();
        v[i] = v[i].min(reach);
    }
    Ok(Advisory::new(AdvisoryBasis::Position, xs, v)?)
}

/// `n` reference advisories from gentle to brisk ([`ReferenceShape::level`]).
pub fn reference_advisories(route: &Route, n: usize) -> Result<Vec<Advisory>, DatasetError> {
    (0..n)
        .map(|i| reference_advisory(route, &ReferenceShape::level(i, n)))
        .collect()
}
