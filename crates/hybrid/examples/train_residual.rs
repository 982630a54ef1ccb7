//! Trains the hybrid's residual on two "recorded" drives of the study route and drives a third
//! advisory it never saw, printing how far the EDM backbone alone and the hybrid drive from
//! each recording (speed RMSE in position) and the residual's statistics.
//!
//! The recordings are a livelier EDM than the backbone (its maximum acceleration 1.3× the
//! `moderate` calibration's), driven at 10 Hz and resampled to the model rate of 1 Hz, so the
//! example needs no data file; with real drives, put their 1 Hz runs and advisories in the
//! `TrainRun`s instead.
//!
//! `cargo run -p hybrid --release --example train_residual`

use std::error::Error;

use edm::{EdmParams, SimOptions};
use hybrid::residual::{rmse_in_position, train};
use hybrid::{TrainConfigRaw, TrainRun, drive_trained};
use traces::sanity::{DriveRules, drive_violations};
use traces::{Advisory, Route, RouteSpec, Run, RunRules};

/// The residual's bound `R`, m/s² (the reproduction's default).
const BOUND_MPS2: f64 = 0.5;
/// The simulation step, s.
const DT_S: f64 = 0.1;

/// A drive of `route` under `advisory` by `driver`, at 10 Hz and resampled to 1 Hz.
fn recording(
    route: &Route,
    advisory: &Advisory,
    driver: &EdmParams,
) -> Result<Run, Box<dyn Error>> {
    let run = edm::simulate_run(route, advisory, driver, &SimOptions::default())?;
    let rules = RunRules::DEFAULT.without_min_duration();
    Ok(traces::derive::resample(&run, 1.0, &rules)?)
}

fn main() -> Result<(), Box<dyn Error>> {
    // The study route, parsed here with `toml` (a dev-dependency; `dataset` owns route files).
    let spec: RouteSpec = toml::from_str(include_str!("../../../fixtures/route.toml"))?;
    let route = spec.check()?;
    let backbone = edm::calibration("moderate")?.params;
    let mut lively = backbone.to_raw();
    lively.a *= 1.3;
    let driver = lively.check()?;

    // Two advisories to train on, a third held out.
    let names = ["moderate", "gentle", "brisk"];
    let advisories = names
        .iter()
        .map(|n| {
            Ok(edm::advisory_for_route(
                &route,
                &edm::calibration(n)?.params,
                DT_S,
            )?)
        })
        .collect::<Result<Vec<Advisory>, Box<dyn Error>>>()?;
    let recordings = advisories
        .iter()
        .map(|a| recording(&route, a, &driver))
        .collect::<Result<Vec<Run>, _>>()?;
    let opts = SimOptions::default();
    let runs: Vec<TrainRun<'_>> = recordings[..2]
        .iter()
        .zip(&advisories)
        .map(|(run_1hz, advisory)| TrainRun {
            run_1hz,
            advisory,
            params: backbone,
            opts: opts.clone(),
        })
        .collect();

    let cfg = TrainConfigRaw::default().check()?;
    let (net, log) = train(&route, &runs, BOUND_MPS2, DT_S, &cfg)?;
    println!(
        "trained on {} runs ({:?}): {} fits, kept fit {}, output scale {}",
        runs.len(),
        cfg.raw().scheme,
        log.train_rmse_position.len(),
        log.kept,
        log.alpha
    );

    println!("speed RMSE in position against the recording, m/s:");
    let rules = DriveRules::default();
    for ((name, advisory), rec) in names.iter().zip(&advisories).zip(&recordings) {
        let alone = edm::simulate_run(&route, advisory, &backbone, &opts)?;
        let hybrid = drive_trained(&net, &route, advisory, &backbone, &opts)?;
        let v = drive_violations(&hybrid.run, &route, &rules);
        let role = if *name == "brisk" {
            "held out"
        } else {
            "training"
        };
        println!(
            "  {name:<9} ({role}): EDM alone {:.3}, hybrid {:.3} (mean |r| {:.3} m/s², \
             {} red crossings, {} signs not served)",
            rmse_in_position(&alone, rec),
            rmse_in_position(&hybrid.run, rec),
            hybrid.stats.mean_abs_mps2(),
            v.red_crossings,
            v.signs_not_served
        );
    }
    Ok(())
}
