//! Outlier runs: the detection rule that screens a set of runs, and the seeded faults the study
//! plants so that the rule has something to find.
//!
//! The rule (checked in this order; the first that fires names the reason):
//! 1. coverage: the run covers less than `min_coverage` of the route's length;
//! 2. frozen speed: the speed stays bit-for-bit constant above `frozen_min_speed_mps` for
//!    `frozen_s` or longer (a stuck sensor; real speeds always wiggle);
//! 3. speed–position mismatch: over some `window_s` window, the distance travelled differs
//!    from the integral of the speed by more than `position_tol_m + position_tol_rel · integral`;
//! 4. impossible acceleration: the recorded acceleration, or the speed's step-to-step
//!    difference quotient, exceeds `max_abs_accel_mps2` in magnitude.

use std::fmt;

use rand::Rng;
use serde::{Deserialize, Serialize};
use traces::{Channels, Run, RunRules};

use crate::DatasetError;

/// The outlier rule's thresholds. Raw (file) form.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutlierRulesRaw {
    /// Least fraction of the route a run must cover, in (0, 1].
    pub min_coverage: f64,
    /// Longest a speed above `frozen_min_speed_mps` may stay exactly constant, s.
    pub frozen_s: f64,
    /// Speeds at or below this may stay constant (a stopped car), m/s.
    pub frozen_min_speed_mps: f64,
    /// Window of the speed–position consistency check, s.
    pub window_s: f64,
    /// Absolute tolerance of that check, m.
    pub position_tol_m: f64,
    /// Relative tolerance of that check (fraction of the integrated distance).
    pub position_tol_rel: f64,
    /// Largest physically possible |acceleration|, m/s².
    pub max_abs_accel_mps2: f64,
}

impl Default for OutlierRulesRaw {
    fn default() -> Self {
        Self {
            min_coverage: 0.95,
            frozen_s: 5.0,
            frozen_min_speed_mps: 0.5,
            window_s: 5.0,
            position_tol_m: 5.0,
            position_tol_rel: 0.1,
            max_abs_accel_mps2: 8.0,
        }
    }
}

impl OutlierRulesRaw {
    /// Checks the thresholds.
    pub fn check(&self) -> Result<OutlierRules, DatasetError> {
        let rules: [(&str, f64, bool, &'static str); 7] = [
            (
                "min_coverage",
                self.min_coverage,
                self.min_coverage > 0.0 && self.min_coverage <= 1.0,
                "must lie in (0, 1]",
            ),
            (
                "frozen_s",
                self.frozen_s,
                self.frozen_s > 0.0,
                "must be > 0",
            ),
            (
                "frozen_min_speed_mps",
                self.frozen_min_speed_mps,
                self.frozen_min_speed_mps >= 0.0,
                "must be ≥ 0",
            ),
            (
                "window_s",
                self.window_s,
                self.window_s > 0.0,
                "must be > 0",
            ),
            (
                "position_tol_m",
                self.position_tol_m,
                self.position_tol_m >= 0.0,
                "must be ≥ 0",
            ),
            (
                "position_tol_rel",
                self.position_tol_rel,
                self.position_tol_rel >= 0.0,
                "must be ≥ 0",
            ),
            (
                "max_abs_accel_mps2",
                self.max_abs_accel_mps2,
                self.max_abs_accel_mps2 > 0.0,
                "must be > 0",
            ),
        ];
        for (name, value, ok, reason) in rules {
            if !(value.is_finite() && ok) {
                return Err(DatasetError::Config {
                    field: format!("outliers.{name}"),
                    value,
                    reason,
                });
            }
        }
        Ok(OutlierRules { raw: *self })
    }
}

/// Checked outlier thresholds (the default is the checked default raw form).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OutlierRules {
    raw: OutlierRulesRaw,
}

/// Why a run was removed.
#[derive(Debug, Clone, PartialEq)]
pub enum RemovalReason {
    /// The run stops short of the end of the route.
    IncompleteCoverage {
        /// Distance covered, m.
        covered_m: f64,
        /// Route length, m.
        route_m: f64,
        /// Required fraction.
        min_coverage: f64,
    },
    /// The speed is stuck at one value while the car moves.
    FrozenSpeed {
        /// Start of the frozen stretch, s.
        t_s: f64,
        /// Its length, s.
        duration_s: f64,
        /// The stuck value, m/s.
        v_mps: f64,
    },
    /// Position and speed disagree.
    SpeedPositionMismatch {
        /// Start of the window, s.
        t_s: f64,
        /// Window length, s.
        window_s: f64,
        /// Distance travelled according to the position, m.
        dx_m: f64,
        /// Distance according to the integrated speed, m.
        integral_m: f64,
    },
    /// An acceleration no car produces.
    ImpossibleAcceleration {
        /// When, s.
        t_s: f64,
        /// The value, m/s².
        a_mps2: f64,
        /// The limit, m/s².
        limit_mps2: f64,
    },
}

impl fmt::Display for RemovalReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::IncompleteCoverage {
                covered_m,
                route_m,
                min_coverage,
            } => write!(
                f,
                "incomplete route coverage: {covered_m:.0} m of {route_m:.0} m ({:.0} %, needs {:.0} %)",
                100.0 * covered_m / route_m,
                100.0 * min_coverage
            ),
            Self::FrozenSpeed {
                t_s,
                duration_s,
                v_mps,
            } => write!(
                f,
                "frozen speed channel: {v_mps:.2} m/s unchanged for {duration_s:.1} s from t = {t_s:.1} s"
            ),
            Self::SpeedPositionMismatch {
                t_s,
                window_s,
                dx_m,
                integral_m,
            } => write!(
                f,
                "speed and position disagree: over {window_s:.1} s from t = {t_s:.1} s the position advances {dx_m:.1} m, the speed integrates to {integral_m:.1} m"
            ),
            Self::ImpossibleAcceleration {
                t_s,
                a_mps2,
                limit_mps2,
            } => write!(
                f,
                "physically impossible acceleration {a_mps2:.1} m/s² at t = {t_s:.1} s (limit ±{limit_mps2:.1})"
            ),
        }
    }
}

/// A run taken out of a study, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Removed {
    /// Run id.
    pub run_id: String,
    /// The rule that fired.
    pub reason: RemovalReason,
}

impl fmt::Display for Removed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.run_id, self.reason)
    }
}

impl OutlierRules {
    /// The thresholds.
    pub fn raw(&self) -> &OutlierRulesRaw {
        &self.raw
    }

    /// Screens one run; `None` when it passes every check.
    pub fn screen(&self, run: &Run, route_length_m: f64) -> Option<RemovalReason> {
        let r = &self.raw;
        let c = run.channels();
        let n = run.len();
        let covered_m = run.distance_m();
        if covered_m < r.min_coverage * route_length_m {
            return Some(RemovalReason::IncompleteCoverage {
                covered_m,
                route_m: route_length_m,
                min_coverage: r.min_coverage,
            });
        }
        // Frozen speed: longest run of bit-identical speeds above the threshold.
        let mut i = 0;
        while i < n {
            let mut j = i;
            while j + 1 < n && c.v_mps[j + 1] == c.v_mps[i] {
                j += 1;
            }
            let duration_s = c.t_s[j] - c.t_s[i];
            if c.v_mps[i] > r.frozen_min_speed_mps && duration_s >= r.frozen_s {
                return Some(RemovalReason::FrozenSpeed {
                    t_s: c.t_s[i],
                    duration_s,
                    v_mps: c.v_mps[i],
                });
            }
            i = j + 1;
        }
        // Speed–position consistency over sliding windows (prefix sums of the trapezoids).
        let mut integral = Vec::with_capacity(n);
        let mut s = 0.0;
        integral.push(0.0);
        for k in 1..n {
            s += 0.5 * (c.v_mps[k] + c.v_mps[k - 1]) * (c.t_s[k] - c.t_s[k - 1]);
            integral.push(s);
        }
        let w = ((r.window_s / run.dt_s()).round() as usize).clamp(1, n - 1);
        for k in 0..n - w {
            let dx_m = c.x_m[k + w] - c.x_m[k];
            let integral_m = integral[k + w] - integral[k];
            if (dx_m - integral_m).abs() > r.position_tol_m + r.position_tol_rel * integral_m.abs()
            {
                return Some(RemovalReason::SpeedPositionMismatch {
                    t_s: c.t_s[k],
                    window_s: c.t_s[k + w] - c.t_s[k],
                    dx_m,
                    integral_m,
                });
            }
        }
        for k in 0..n {
            let dv = if k + 1 < n {
                (c.v_mps[k + 1] - c.v_mps[k]) / (c.t_s[k + 1] - c.t_s[k])
            } else {
                0.0
            };
            let a = if c.a_mps2[k].abs() >= dv.abs() {
                c.a_mps2[k]
            } else {
                dv
            };
            if a.abs() > r.max_abs_accel_mps2 {
                return Some(RemovalReason::ImpossibleAcceleration {
                    t_s: c.t_s[k],
                    a_mps2: a,
                    limit_mps2: r.max_abs_accel_mps2,
                });
            }
        }
        None
    }

    /// Splits runs into the kept ones and a log of the removed ones, order preserved.
    pub fn remove(&self, runs: Vec<Run>, route_length_m: f64) -> (Vec<Run>, Vec<Removed>) {
        let mut kept = Vec::with_capacity(runs.len());
        let mut removed = Vec::new();
        for run in runs {
            match self.screen(&run, route_length_m) {
                None => kept.push(run),
                Some(reason) => removed.push(Removed {
                    run_id: run.run_id().to_owned(),
                    reason,
                }),
            }
        }
        (kept, removed)
    }
}

/// A recording fault planted in a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The speed sensor reads 0 for a stretch while the position keeps advancing.
    SpeedDropout {
        /// Start, s.
        t_s: f64,
        /// Length, s.
        duration_s: f64,
    },
    /// The speed sensor sticks at its last value for a stretch.
    SpeedFrozen {
        /// Start, s.
        t_s: f64,
        /// Length, s.
        duration_s: f64,
    },
    /// The logger hangs: every channel keeps its value for a stretch, then jumps.
    LoggerHang {
        /// Start, s.
        t_s: f64,
        /// Length, s.
        duration_s: f64,
    },
    /// The participant gave up: the run ends at this fraction of the route.
    Abandoned {
        /// Fraction of the route driven.
        at_fraction: f64,
    },
}

/// A fault planted by the study, for the log and for checking the rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Planted {
    /// Run id.
    pub run_id: String,
    /// What was done to it.
    pub fault: Fault,
}

/// Spoils a clean run with a random fault. The faults are chosen so that the spoiled run is
/// still a valid [`Run`] (the trace model cannot tell) but is unmistakably bad data.
pub(crate) fn plant(run: Run, rng: &mut impl Rng) -> Result<(Run, Fault), DatasetError> {
    let run_id = run.run_id().to_owned();
    let driver_id = run.driver_id().to_owned();
    let dt = run.dt_s();
    let mut c = run.into_channels();
    let n = c.len();
    let mut kind = rng.random_range(0..4u8);
    let at_fraction = rng.random_range(0.3..0.7);
    // Abandoning must leave a valid run (≥ the trace model's minimum duration); on a route too
    // short for that the fault becomes a dropout.
    let x_end = at_fraction * c.x_m[n - 1];
    let keep = c.x_m.partition_point(|&x| x < x_end).max(2);
    if kind == 3 && c.t_s[keep - 1] - c.t_s[0] < RunRules::DEFAULT.min_duration_s() + 10.0 {
        kind = 0;
    }
    // A stretch of 8–20 s starting in the middle part of the run, at a moment of driving.
    let len = ((rng.random_range(8.0..20.0) / dt).round() as usize).clamp(1, n / 4);
    let mut start = rng.random_range(n / 5..(n * 3) / 5);
    while start + len + 1 < n && c.v_mps[start] < 5.0 {
        start += 1;
    }
    let start = start.min(n - len - 1);
    let (t_s, duration_s) = (c.t_s[start], len as f64 * dt);
    let fault = match kind {
        0 => {
            for k in start..start + len {
                c.v_mps[k] = 0.0;
            }
            recompute_accel(&mut c);
            Fault::SpeedDropout { t_s, duration_s }
        }
        1 => {
            let v0 = c.v_mps[start];
            for k in start..start + len {
                c.v_mps[k] = v0;
            }
            recompute_accel(&mut c);
            Fault::SpeedFrozen { t_s, duration_s }
        }
        2 => {
            for k in start + 1..start + len {
                c.x_m[k] = c.x_m[start];
                c.v_mps[k] = c.v_mps[start];
                c.a_mps2[k] = c.a_mps2[start];
                c.v_ref_mps[k] = c.v_ref_mps[start];
                c.v_limit_mps[k] = c.v_limit_mps[start];
                c.d_tl_m[k] = c.d_tl_m[start];
                c.tl_phase[k] = c.tl_phase[start];
            }
            Fault::LoggerHang { t_s, duration_s }
        }
        _ => {
            truncate(&mut c, keep);
            Fault::Abandoned { at_fraction }
        }
    };
    for k in 0..c.len() {
        c.err_mps[k] = c.v_mps[k] - c.v_ref_mps[k];
    }
    let rules = RunRules::default();
    Ok((Run::new(run_id, driver_id, c, &rules)?, fault))
}

/// Acceleration as a logger derives it from the recorded speed (forward differences).
fn recompute_accel(c: &mut Channels) {
    let n = c.len();
    for k in 0..n {
        c.a_mps2[k] = if k + 1 < n {
            (c.v_mps[k + 1] - c.v_mps[k]) / (c.t_s[k + 1] - c.t_s[k])
        } else {
            c.a_mps2[k - 1]
        };
    }
}

fn truncate(c: &mut Channels, n: usize) {
    c.t_s.truncate(n);
    c.x_m.truncate(n);
    c.v_mps.truncate(n);
    c.a_mps2.truncate(n);
    c.v_ref_mps.truncate(n);
    c.v_limit_mps.truncate(n);
    c.d_tl_m.truncate(n);
    c.tl_phase.truncate(n);
    c.err_mps.truncate(n);
}
