//! The diagnostic loss split: what the held-out drivers' loss under one advisory consists of,
//! by light stops and with parts of the study driver's behaviour switched off.

use advisory::human::{DriveScore, score, statistic};
use advisory::{DriverModel, PerfectFollower};
use dataset::study::DriverTraits;
use energy::{EnergyModel, RoadLoadModel};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use traces::{Advisory, Route, Run};

use super::{DT_S, StudyDriver, per_km};
use crate::Result;

/// A held-out study driver with parts of its behaviour switched off after the run's traits
/// are drawn (the same random stream as [`StudyDriver`] otherwise): what the loss would be
/// without them.
struct Ablated<'a> {
    driver: &'a StudyDriver,
    no_noise: bool,
    no_offset: bool,
}

impl DriverModel for Ablated<'_> {
    type Error = dataset::DatasetError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        let edit = |t: &mut DriverTraits| {
            if self.no_noise {
                t.attention_sd_mps = 0.0;
            }
            if self.no_offset {
                t.offset_mps = 0.0;
            }
        };
        self.driver.drive_edited(route, advisory, edit, "-ablated")
    }
}

/// What the held-out drivers' loss under one advisory consists of (a diagnostic of
/// [`StageOptions::loss_split`](super::StageOptions::loss_split), not part of the results):
/// the drives split by whether they stop at a light, and the same drives with the attention
/// noise, the offset or both switched off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LossSplit {
    /// The vehicle.
    pub vehicle: String,
    /// The advisory (`eco` or `human-aware`).
    pub advisory: String,
    /// Perfect following, kWh/100 km.
    pub perfect_kwh_per_100km: f64,
    /// Every held-out drive: count, mean kWh/100 km, mean s.
    pub all: SplitCell,
    /// The drives that stop at no light.
    pub no_light_stop: SplitCell,
    /// The drives that stop at one light or more.
    pub light_stop: SplitCell,
    /// The same drives without attention noise.
    pub no_noise: SplitCell,
    /// Without the offset over the advisory.
    pub no_offset: SplitCell,
    /// Without either.
    pub neither: SplitCell,
}

/// A group of drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SplitCell {
    /// Drives.
    pub drives: usize,
    /// Mean kWh/100 km (0 with no drive).
    pub kwh_per_100km: f64,
    /// Mean time, s.
    pub time_s: f64,
    /// Mean stops before a light's line per drive.
    pub light_stops: f64,
}

fn cell(s: &[DriveScore]) -> SplitCell {
    let e: Vec<f64> = s.iter().map(per_km).collect();
    let t: Vec<f64> = s.iter().map(|d| d.time_s).collect();
    let l: Vec<f64> = s.iter().map(|d| d.light_stops as f64).collect();
    SplitCell {
        drives: s.len(),
        kwh_per_100km: statistic(&e, None),
        time_s: statistic(&t, None),
        light_stops: statistic(&l, None),
    }
}

/// The [`LossSplit`] of `advisory` for the held-out study drivers `held` on `vehicle`.
pub fn loss_split(
    route: &Route,
    vehicle: &RoadLoadModel,
    name: &str,
    advisory: &Advisory,
    held: &[StudyDriver],
) -> Result<LossSplit> {
    let rl = vehicle.params();
    let perfect = score(
        &PerfectFollower { dt_s: DT_S }.drive(route, advisory)?,
        route,
        rl,
    );
    let drives = |no_noise: bool, no_offset: bool| -> Result<Vec<DriveScore>> {
        Ok(held
            .par_iter()
            .map(|d| {
                Ablated {
                    driver: d,
                    no_noise,
                    no_offset,
                }
                .drive(route, advisory)
                .map(|r| score(&r, route, rl))
            })
            .collect::<std::result::Result<Vec<_>, _>>()?)
    };
    let all = drives(false, false)?;
    let (stop, free): (Vec<DriveScore>, Vec<DriveScore>) =
        all.iter().partition(|d| d.light_stops > 0);
    Ok(LossSplit {
        vehicle: vehicle.vehicle().to_owned(),
        advisory: name.to_owned(),
        perfect_kwh_per_100km: per_km(&perfect),
        all: cell(&all),
        no_light_stop: cell(&free),
        light_stop: cell(&stop),
        no_noise: cell(&drives(true, false)?),
        no_offset: cell(&drives(false, true)?),
        neither: cell(&drives(true, true)?),
    })
}
