//! What the timing rounds measure: every light's passage by a drive ([`Passage`],
//! [`passages`], [`green_slack_s`]) and the models' delay behind a plan at every light
//! ([`light_delays`]), which the rounds plan the lights at.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use traces::{Route, Run};

use super::{REST_MPS, statistic};
use crate::{AdvisoryError, DriverModel, MAX_LIGHT_SHIFT_S, Plan};

/// The models' delay behind `plan` at every light: the statistic (mean or quantile) of their
/// crossing times minus the plan's, s, clamped to ±[`MAX_LIGHT_SHIFT_S`]; 0 at a light no
/// model reaches.
pub fn light_delays<D>(
    route: &Route,
    plan: &Plan,
    drivers: &[D],
    quantile: Option<f64>,
) -> Result<Vec<f64>, AdvisoryError>
where
    D: DriverModel + Sync,
{
    if drivers.is_empty() {
        return Err(AdvisoryError::NoDrivers);
    }
    let all = drivers
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            d.drive(route, &plan.advisory)
                .map(|run| passages(&run, route))
                .map_err(|e| AdvisoryError::Driver {
                    index: i,
                    message: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(plan
        .crossings
        .iter()
        .map(|c| {
            let t: Vec<f64> = all.iter().filter_map(|p| p[c.signal].t_s).collect();
            if t.is_empty() {
                0.0
            } else {
                (statistic(&t, quantile) - c.t_s).clamp(-MAX_LIGHT_SHIFT_S, MAX_LIGHT_SHIFT_S)
            }
        })
        .collect())
}
/// Window before a light's line in which coming to rest counts as a stop at it, m (as
/// `traces::sanity`'s default sign window).
pub const LIGHT_STOP_WINDOW_M: f64 = 15.0;

/// How one drive passed one light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Passage {
    /// Index of the light in `Route::signals`.
    pub signal: usize,
    /// Time the line is crossed (interpolated within the step), s; `None` if never reached.
    pub t_s: Option<f64>,
    /// Whether the drive came to rest within [`LIGHT_STOP_WINDOW_M`] before the line.
    pub stopped: bool,
    /// Seconds inside the green window at the crossing: the time since green began or until
    /// it ends, whichever is less; negative outside green (how far from the nearest green), s;
    /// −∞ when the line is never reached.
    pub slack_s: f64,
}

/// Seconds inside the green window of `sig` at `t` (negative: outside, by how much).
pub fn green_slack_s(sig: &traces::Signal, t: f64) -> f64 {
    let c = sig.cycle_s();
    let tau = (t - sig.offset_s).rem_euclid(c);
    if tau < sig.green_s {
        tau.min(sig.green_s - tau)
    } else {
        -(tau - sig.green_s).min(c - tau)
    }
}

/// Every light's passage by `run` on `route`, in the order of `Route::signals`.
pub fn passages(run: &Run, route: &Route) -> Vec<Passage> {
    let c = run.channels();
    let n = run.len();
    route
        .signals()
        .iter()
        .enumerate()
        .map(|(signal, sig)| {
            let line = sig.x_m;
            let i = c.x_m.iter().position(|&x| x >= line);
            let t_s = match i {
                None => None,
                Some(0) => Some(c.t_s[0]),
                Some(i) => {
                    let (x0, x1) = (c.x_m[i - 1], c.x_m[i]);
                    let w = if x1 > x0 {
                        (line - x0) / (x1 - x0)
                    } else {
                        1.0
                    };
                    Some(c.t_s[i - 1] + w * (c.t_s[i] - c.t_s[i - 1]))
                }
            };
            let end = i.unwrap_or(n);
            let stopped = (0..end)
                .any(|j| line - c.x_m[j] <= LIGHT_STOP_WINDOW_M && c.v_mps[j] <= REST_MPS && j > 0);
            let slack_s = t_s.map_or(f64::NEG_INFINITY, |t| green_slack_s(sig, t - c.t_s[0]));
            Passage {
                signal,
                t_s: t_s.map(|t| t - c.t_s[0]),
                stopped,
                slack_s,
            }
        })
        .collect()
}
