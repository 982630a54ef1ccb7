//! One drive scored ([`DriveScore`], [`score`]) and an advisory driven by every model and
//! scored ([`Prediction`], [`predict`]): what every point of the design search is judged by.

use energy::RoadLoad;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use traces::sanity::{DriveRules, drive_violations};
use traces::{Advisory, Route, Run};

use super::{REST_MPS, statistic};
use crate::{AdvisoryError, DriverModel};

/// What one drive of an advisory cost and how it went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveScore {
    /// Store energy of the whole drive, J.
    pub energy_j: f64,
    /// Time the drive reaches the end of the route (interpolated within the step), s; the
    /// drive's last time if it does not.
    pub time_s: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Stop lines of lights crossed on red ([`traces::sanity`]).
    pub red_crossings: usize,
    /// Stops (coming to rest from moving) anywhere.
    pub stops: usize,
    /// Stops before a light's line ([`traces::sanity`]).
    pub light_stops: usize,
    /// Root mean square of the tracking error `v − v_ref` over the drive, m/s.
    pub err_rms_mps: f64,
    /// Whether the drive reached the end of the route.
    pub finished: bool,
}

/// Scores one drive on `route` for `vehicle`.
pub fn score(run: &Run, route: &Route, vehicle: &RoadLoad) -> DriveScore {
    let c = run.channels();
    let n = run.len();
    let length = route.length_m();
    let end = c.x_m.iter().position(|&x| x >= length);
    let time_s = match end {
        Some(0) | None => c.t_s[n - 1] - c.t_s[0],
        Some(i) => {
            let (x0, x1) = (c.x_m[i - 1], c.x_m[i]);
            let w = if x1 > x0 {
                (length - x0) / (x1 - x0)
            } else {
                1.0
            };
            c.t_s[i - 1] + w * (c.t_s[i] - c.t_s[i - 1]) - c.t_s[0]
        }
    };
    let mut stops = 0;
    for k in 1..n {
        if c.v_mps[k] <= REST_MPS && c.v_mps[k - 1] > REST_MPS {
            stops += 1;
        }
    }
    let v = drive_violations(run, route, &DriveRules::default());
    let err_rms_mps = (c.err_mps.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    DriveScore {
        energy_j: vehicle.store_energy_j(run.dt_s(), &c.v_mps),
        time_s,
        distance_m: c.x_m[n - 1] - c.x_m[0],
        red_crossings: v.red_crossings,
        stops,
        light_stops: v.light_stops,
        err_rms_mps,
        finished: end.is_some(),
    }
}

/// Every model's drive of one advisory, scored, and the statistics over them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// One per model, in the order of the models.
    pub drives: Vec<DriveScore>,
    /// The statistic of the drives' energies, J.
    pub energy_j: f64,
    /// The statistic of the drives' travel times, s.
    pub time_s: f64,
    /// Red crossings over all drives.
    pub red_crossings: usize,
    /// Drives that did not reach the end.
    pub unfinished: usize,
}

/// Drives `advisory` with every model (in parallel, collected in order) and scores the drives.
/// An error names the first model (by index) that failed.
pub fn predict<D>(
    route: &Route,
    vehicle: &RoadLoad,
    advisory: &Advisory,
    drivers: &[D],
    quantile: Option<f64>,
) -> Result<Prediction, AdvisoryError>
where
    D: DriverModel + Sync,
{
    if drivers.is_empty() {
        return Err(AdvisoryError::NoDrivers);
    }
    let drives = drivers
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            d.drive(route, advisory)
                .map(|run| score(&run, route, vehicle))
                .map_err(|e| AdvisoryError::Driver {
                    index: i,
                    message: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let e: Vec<f64> = drives.iter().map(|d| d.energy_j).collect();
    let t: Vec<f64> = drives.iter().map(|d| d.time_s).collect();
    Ok(Prediction {
        energy_j: statistic(&e, quantile),
        time_s: statistic(&t, quantile),
        red_crossings: drives.iter().map(|d| d.red_crossings).sum(),
        unfinished: drives.iter().filter(|d| !d.finished).count(),
        drives,
    })
}
