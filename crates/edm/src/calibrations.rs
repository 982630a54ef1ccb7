//! The ten named calibrations, mild to aggressive, and advisory profiles made by running the
//! EDM against a route's speed limits.

use traces::{Advisory, AdvisoryBasis, Route};

use crate::law::EdmLaw;
use crate::reference::LimitRef;
use crate::simulate::{check_dt, run_path};
use crate::{EdmError, EdmParams, EdmParamsRaw};

/// A calibration with a name, for the advisory profiles and the command line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NamedCalibration {
    /// Short name (lower case, no spaces).
    pub name: &'static str,
    /// One line on how it drives.
    pub description: &'static str,
    /// The parameters.
    pub params: EdmParams,
}

/// `[a, b, delta, theta0, c1, dwell_s, time_gap_s, min_gap_m, stop_margin_m, launch_mps]`.
const fn cal(name: &'static str, description: &'static str, v: [f64; 10]) -> NamedCalibration {
    NamedCalibration {
        name,
        description,
        params: EdmParams::from_trusted(EdmParamsRaw::from_values(v)),
    }
}

// Roughly linear from mild to aggressive in every parameter: more acceleration and braking,
// higher δ, smaller offset below the limit, shorter braking distance (lower C1), shorter dwell
// and gaps. Integer δ keeps the power cheap and exact.
static CALIBRATIONS: [NamedCalibration; 10] = [
    cal(
        "gentle",
        "softest starts and longest, earliest braking; 2 m/s under the limit",
        [0.9, 1.2, 2.0, 2.0, 1.8, 3.0, 2.0, 3.0, 3.0, 1.5],
    ),
    cal(
        "relaxed",
        "soft starts, early braking",
        [1.1, 1.45, 2.0, 1.8, 1.7, 2.8, 1.9, 2.85, 2.8, 1.65],
    ),
    cal(
        "calm",
        "unhurried, clearly under the limit",
        [1.3, 1.7, 3.0, 1.55, 1.6, 2.55, 1.8, 2.65, 2.55, 1.85],
    ),
    cal(
        "smooth",
        "mild acceleration, progressive braking",
        [1.5, 1.9, 3.0, 1.35, 1.5, 2.35, 1.65, 2.5, 2.35, 2.0],
    ),
    cal(
        "moderate",
        "middle of the range in every parameter",
        [1.7, 2.15, 4.0, 1.1, 1.4, 2.1, 1.55, 2.35, 2.1, 2.15],
    ),
    cal(
        "steady",
        "a little firmer than moderate",
        [1.9, 2.4, 4.0, 0.9, 1.3, 1.9, 1.45, 2.15, 1.9, 2.35],
    ),
    cal(
        "brisk",
        "quick starts, later braking",
        [2.1, 2.6, 5.0, 0.65, 1.2, 1.65, 1.35, 2.0, 1.65, 2.5],
    ),
    cal(
        "assertive",
        "strong acceleration, short braking distance",
        [2.3, 2.85, 5.0, 0.45, 1.1, 1.45, 1.2, 1.85, 1.45, 2.65],
    ),
    cal(
        "sporty",
        "near the limit, firm late braking",
        [2.5, 3.05, 6.0, 0.2, 0.95, 1.2, 1.1, 1.65, 1.2, 2.85],
    ),
    cal(
        "aggressive",
        "hardest starts and latest braking; at the limit",
        [2.7, 3.3, 6.0, 0.0, 0.85, 1.0, 1.0, 1.5, 1.0, 3.0],
    ),
];

/// The ten named calibrations, from mild (`gentle`) to aggressive (`aggressive`).
pub fn calibrations() -> &'static [NamedCalibration] {
    &CALIBRATIONS
}

/// The calibration called `name`.
pub fn calibration(name: &str) -> Result<&'static NamedCalibration, EdmError> {
    CALIBRATIONS
        .iter()
        .find(|c| c.name == name)
        .ok_or_else(|| EdmError::UnknownCalibration {
            name: name.to_owned(),
            known: CALIBRATIONS
                .iter()
                .map(|c| c.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Time budget for an advisory run, s.
const ADVISORY_MAX_S: f64 = 4.0 * 3600.0;

/// The advisory profile a calibration produces on a route: the EDM with `calibration` drives
/// the route from rest at x = 0, t = 0 against the posted limits, stopping at every stop sign
/// and at lights that are red for it, at step `dt_s`; its speed over position is the profile.
///
/// The profile is position-based: a display shows the speed advised for where the driver is,
/// so its stops stay at the stop lines whatever the driver's delay (a time-based profile would
/// advise stopping wherever the delayed driver happens to be). Samples at rest (repeated
/// positions) are dropped, so each stop appears as one knot with speed 0.
pub fn advisory_for_route(
    route: &Route,
    calibration: &EdmParams,
    dt_s: f64,
) -> Result<Advisory, EdmError> {
    check_dt(dt_s)?;
    let path = run_path(
        route,
        EdmLaw::new(calibration),
        LimitRef::new(route.zones()),
        dt_s,
        ADVISORY_MAX_S,
    );
    let n = path.x_m.len();
    let x_end = path.x_m[n - 1];
    if x_end < route.length_m() {
        return Err(EdmError::DidNotFinish {
            t_s: path.t_end_s,
            x_m: x_end,
            length_m: route.length_m(),
        });
    }
    let mut knots = Vec::with_capacity(n);
    let mut speeds = Vec::with_capacity(n);
    for (&x, &v) in path.x_m.iter().zip(&path.v_mps) {
        if knots.last().is_none_or(|&last| x > last) {
            knots.push(x);
            speeds.push(v);
        }
    }
    Ok(Advisory::new(AdvisoryBasis::Position, knots, speeds)?)
}
