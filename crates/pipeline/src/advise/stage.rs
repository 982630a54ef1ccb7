//! The stage itself: the designers and the evaluators chosen, every advisory designed and
//! driven for both vehicles, and the LSTM's closed loop on the plan vehicle's profiles.

use std::collections::BTreeSet;

use advisory::human::score;
use advisory::{
    AdvisoryParams, Design, DesignRaw, DriverModel, PerfectFollower, human_aware_from, predict,
};
use energy::{EnergyModel, RoadLoadModel, per_100km};
use rayon::prelude::*;
use traces::{Advisory, Route, Run};

use super::tables::{light_rows, mean_sd, prediction_check, row, summary};
use super::{
    Advise, AdviseResults, CONVENTIONAL_VEHICLE, DT_S, Designers, ELECTRIC_VEHICLE, EdmDriver,
    HYBRID_PREFIX, LstmCheck, LstmDriver, ORACLE_PREFIX, PAPER_ADVISORY, SEEDS, StageOptions,
    StudyDriver, VehicleAdvice, drive_seed, evaluators_of, loss_split, oracle_designers_of, per_km,
    residual_noise,
};
use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::learning::Learning;
use crate::plan::Source;
use crate::progress::Stage;
use crate::{PipelineError, Plan, Result};

/// A designer of the stage: a (noisy) EDM, or an oracle's study driver.
#[derive(Debug, Clone)]
enum DesignDriver<'m> {
    Edm(EdmDriver),
    /// The designer's EDM as the backbone of the hybrid with the LSTM's residual.
    Hybrid(EdmDriver, &'m lstmed::Lstmed, &'m hybrid::HybridConfig),
    // Boxed: a study driver carries its population (about 1 KB).
    Oracle(Box<StudyDriver>),
}

impl DesignDriver<'_> {
    fn id(&self) -> String {
        match self {
            DesignDriver::Edm(d) => d.id.clone(),
            DesignDriver::Hybrid(d, _, _) => format!("{HYBRID_PREFIX}{}", d.id),
            DesignDriver::Oracle(d) => format!("{ORACLE_PREFIX}{}", d.driver_id),
        }
    }
}

impl DriverModel for DesignDriver<'_> {
    type Error = PipelineError;
    fn drive(&self, route: &Route, advisory: &Advisory) -> std::result::Result<Run, Self::Error> {
        Ok(match self {
            DesignDriver::Edm(d) => d.drive(route, advisory)?,
            DesignDriver::Hybrid(d, model, cfg) => {
                let opts = edm::SimOptions {
                    dt_s: DT_S,
                    max_duration_s: super::MAX_DRIVE_S,
                    run_id: format!("{}-advise", d.id),
                    driver_id: d.id.clone(),
                    ..edm::SimOptions::default()
                };
                hybrid::drive(model, route, advisory, &d.params, &opts, cfg)?.run
            }
            DesignDriver::Oracle(d) => d.drive(route, advisory)?,
        })
    }
}

/// Held-out evaluators: virtual participants, or the test runs' EDMs.
enum Evaluators {
    Study(Vec<StudyDriver>),
    Edm(Vec<EdmDriver>),
}

impl Evaluators {
    fn ids(&self) -> Vec<String> {
        match self {
            Evaluators::Study(d) => d.iter().map(|d| d.driver_id.clone()).collect(),
            Evaluators::Edm(d) => d.iter().map(|d| d.id.clone()).collect(),
        }
    }
}

fn empty(what: impl Into<String>) -> PipelineError {
    PipelineError::Empty {
        stage: Stage::Advise,
        what: what.into(),
    }
}

/// Runs the stage (module documentation) with the default [`StageOptions`]: the EDM
/// designers with [`DESIGN_NOISE_SEEDS`](super::DESIGN_NOISE_SEEDS) noise draws each, never
/// the oracle, no loss split.
pub fn run(
    plan: &Plan,
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    lstm: Option<&lstmed::Lstmed>,
    design: &Design,
) -> Result<Advise> {
    let opts = StageOptions::default();
    run_opts(plan, data, learning, calibration, lstm, design, &opts)
}

/// As [`run`], with `noise_seeds` draws of every designer's residual noise
/// ([`residual_noise`]) instead of the deterministic EDMs (0: the EDMs as fitted).
pub fn run_with(
    plan: &Plan,
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    lstm: Option<&lstmed::Lstmed>,
    design: &Design,
    noise_seeds: u64,
) -> Result<Advise> {
    let opts = StageOptions {
        designers: Designers::Edm { noise_seeds },
        loss_split: false,
    };
    run_opts(plan, data, learning, calibration, lstm, design, &opts)
}

/// As [`run`], with the designers and diagnostics of `opts` ([`StageOptions::default`] is
/// [`run`]).
pub fn run_opts(
    plan: &Plan,
    data: &StudyData,
    learning: &Learning,
    calibration: &Calibration,
    lstm: Option<&lstmed::Lstmed>,
    design: &Design,
    opts: &StageOptions,
) -> Result<Advise> {
    let route = &data.route;
    let test: BTreeSet<&str> = learning.test_ids().into_iter().collect();
    let held: BTreeSet<String> = data
        .runs
        .iter()
        .filter(|r| test.contains(r.id()))
        .map(|r| r.run.driver_id().to_owned())
        .collect();
    // One run per training participant (the first kept): every participant counts once, and
    // the design's cost is halved.
    let mut seen_drivers = BTreeSet::new();
    let edm_designers = data
        .runs
        .iter()
        .filter(|r| !held.contains(r.run.driver_id()))
        .filter(|r| seen_drivers.insert(r.run.driver_id().to_owned()))
        .map(|r| {
            let fit = calibration
                .advisory
                .of(r.id())
                .ok_or_else(|| PipelineError::Missing {
                    stage: Stage::Advise,
                    run_id: r.id().to_owned(),
                    what: "calibration to the advisory",
                })?;
            Ok((r, fit.params))
        })
        .collect::<Result<Vec<_>>>()?;
    let noise_seeds = match opts.designers {
        Designers::Edm { noise_seeds } => noise_seeds,
        Designers::Oracle { .. } | Designers::TrainingTruth { .. } | Designers::Hybrid { .. } => 0,
    };
    let edm_designers: Vec<EdmDriver> = edm_designers
        .into_iter()
        .enumerate()
        .map(|(i, (r, params))| {
            if noise_seeds == 0 {
                return Ok(vec![EdmDriver {
                    id: r.id().to_owned(),
                    params,
                    noise: None,
                }]);
            }
            let noise = residual_noise(route, &r.run, &r.advisory, &params)?;
            Ok((0..noise_seeds)
                .map(|s| EdmDriver {
                    id: r.id().to_owned(),
                    params,
                    noise: Some((noise, drive_seed(plan.seed() ^ 0x5EED, i, s))),
                })
                .collect())
        })
        .collect::<Result<Vec<Vec<_>>>>()?
        .into_iter()
        .flatten()
        .collect();
    let study = match (plan.source(), data.participants.is_empty()) {
        (Source::VirtualStudy(cfg), false) => Some(cfg.population()),
        _ => None,
    };
    let hybrid_cfg = match opts.designers {
        Designers::Hybrid { bound_mps2 } => Some(
            hybrid::HybridConfigRaw {
                bound_mps2,
                horizon_bound_mps2: None,
                residual: None,
                joint: None,
            }
            .check()?,
        ),
        _ => None,
    };
    let designers: Vec<DesignDriver<'_>> = match opts.designers {
        Designers::Edm { .. } => edm_designers.into_iter().map(DesignDriver::Edm).collect(),
        Designers::Hybrid { .. } => {
            let (Some(model), Some(cfg)) = (lstm, hybrid_cfg.as_ref()) else {
                return Err(empty("the hybrid designers need the trained LSTM"));
            };
            edm_designers
                .into_iter()
                .map(|d| DesignDriver::Hybrid(d, model, cfg))
                .collect()
        }
        Designers::Oracle { seeds } => {
            let Some(population) = study else {
                return Err(empty(
                    "the oracle designers need the virtual study's participants",
                ));
            };
            oracle_designers_of(&data.participants, &held, population, plan.seed(), seeds)?
                .into_iter()
                .map(|d| DesignDriver::Oracle(Box::new(d)))
                .collect()
        }
        Designers::TrainingTruth { seeds } => {
            let Some(population) = study else {
                return Err(empty(
                    "the training participants' own drivers need the virtual study's participants",
                ));
            };
            let training: BTreeSet<String> = seen_drivers.iter().cloned().collect();
            oracle_designers_of(
                &data.participants,
                &training,
                population,
                plan.seed(),
                seeds,
            )?
            .into_iter()
            .map(|d| DesignDriver::Oracle(Box::new(d)))
            .collect()
        }
    };
    if designers.is_empty() {
        return Err(empty("every participant is held out: no designer"));
    }
    let evaluators = match study {
        Some(population) => Evaluators::Study(evaluators_of(
            &data.participants,
            &held,
            population,
            plan.seed(),
        )),
        _ => Evaluators::Edm(
            data.runs
                .iter()
                .filter(|r| test.contains(r.id()))
                .filter_map(|r| {
                    calibration.advisory.of(r.id()).map(|f| EdmDriver {
                        id: r.id().to_owned(),
                        params: f.params,
                        noise: None,
                    })
                })
                .collect(),
        ),
    };
    if evaluators.ids().is_empty() {
        return Err(empty("no held-out driver"));
    }

    let params = AdvisoryParams::default();
    let other = if plan.vehicle().vehicle() == CONVENTIONAL_VEHICLE {
        ELECTRIC_VEHICLE
    } else {
        CONVENTIONAL_VEHICLE
    };
    let vehicles = [plan.vehicle().clone(), RoadLoadModel::preset(other)?];
    let paper = crate::data::study_advisories(route)?;
    let Some((_, paper_adv)) = paper.iter().find(|(n, _)| *n == PAPER_ADVISORY) else {
        return Err(empty(format!("no paper advisory {PAPER_ADVISORY}")));
    };
    let perfect = PerfectFollower { dt_s: DT_S };
    let limit_plan = advisory::limit(route, vehicles[0].params(), &params)?;
    // Shared advisories: driven once, scored per vehicle.
    let mut shared: Vec<(String, Advisory)> = vec![("limit".into(), limit_plan.advisory)];
    shared.extend(paper.iter().map(|(n, a)| (format!("edm:{n}"), a.clone())));
    let drive_all = |a: &Advisory| -> Result<(Run, Vec<Run>, Vec<Run>)> {
        let p = perfect.drive(route, a)?;
        let d = designers
            .par_iter()
            .map(|d| d.drive(route, a))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let h = match &evaluators {
            Evaluators::Study(v) => v
                .par_iter()
                .map(|d| d.drive(route, a))
                .collect::<std::result::Result<Vec<_>, _>>()?,
            Evaluators::Edm(v) => v
                .par_iter()
                .map(|d| d.drive(route, a))
                .collect::<std::result::Result<Vec<_>, _>>()?,
        };
        Ok((p, d, h))
    };
    let shared_runs = shared
        .iter()
        .map(|(_, a)| drive_all(a))
        .collect::<Result<Vec<_>>>()?;
    let ids = evaluators.ids();
    let mut out = Vec::new();
    let mut profiles = Vec::new();
    let mut loss_splits = Vec::new();
    for veh in &vehicles {
        let rl = veh.params();
        let paper_perfect = score(&perfect.drive(route, paper_adv)?, route, rl);
        let eco = advisory::eco(route, rl, &params, paper_perfect.time_s)?;
        let designers_paper = predict(route, rl, paper_adv, &designers, None)?;
        let designers_eco = predict(route, rl, &eco.advisory, &designers, None)?;
        // The bracket on λ starts at the eco plan's price: a step or two finds it.
        let hinted = DesignRaw {
            time_price_start_j_per_s: eco.time_price_j_per_s.unwrap_or(0.0).clamp(1.0, 1e6),
            ..design.raw().clone()
        }
        .check()?;
        // The eco plan is a candidate of both designs: a design is never worse for its
        // designers than the profile it is measured against.
        let incumbents = std::slice::from_ref(&eco);
        let ha = human_aware_from(
            route,
            rl,
            &params,
            &designers,
            designers_eco.time_s,
            &hinted,
            incumbents,
        )?;
        let ha_paper = human_aware_from(
            route,
            rl,
            &params,
            &designers,
            designers_paper.time_s,
            &hinted,
            incumbents,
        )?;
        let mut rows = Vec::new();
        let mut points = Vec::new();
        for ((name, _), runs) in shared.iter().zip(&shared_runs) {
            rows.push(row(name, runs, route, rl, &ids, &mut points));
        }
        let mut lights = Vec::new();
        // Held-out kWh/100 km per drive of eco and human-aware, for the paired error.
        let mut per_drive: Vec<Vec<f64>> = Vec::new();
        for (name, a) in [
            ("eco", &eco.advisory),
            ("human-aware", &ha.plan.advisory),
            ("human-aware:paper", &ha_paper.plan.advisory),
        ] {
            let runs = drive_all(a)?;
            rows.push(row(name, &runs, route, rl, &ids, &mut points));
            if name != "human-aware:paper" {
                lights.extend(light_rows(name, &runs, route));
                per_drive.push(
                    runs.2
                        .iter()
                        .map(|r| per_km(&score(r, route, rl)))
                        .collect(),
                );
            }
        }
        let get = |n: &str| rows.iter().find(|r| r.advisory == n);
        let recovered_pct = match (get("eco"), get("human-aware")) {
            (Some(e), Some(h)) => {
                let loss = e.held_out_kwh_per_100km - e.perfect_kwh_per_100km;
                if loss.abs() > 0.0 {
                    100.0 * (e.held_out_kwh_per_100km - h.held_out_kwh_per_100km) / loss
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        // Standard error of the recovered share: the held-out drives are paired (the same
        // participant and seed drive both advisories).
        let recovered_se_pct = match (get("eco"), per_drive.as_slice()) {
            (Some(e), [a, b]) if a.len() > 1 => {
                let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
                let (_, sd) = mean_sd(&d);
                let loss = e.held_out_kwh_per_100km - e.perfect_kwh_per_100km;
                let se =
                    sd * (d.len() as f64 / (d.len() - 1) as f64).sqrt() / (d.len() as f64).sqrt();
                if loss.abs() > 0.0 {
                    100.0 * se / loss.abs()
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let prediction = prediction_check(&rows);
        out.push(VehicleAdvice {
            vehicle: veh.vehicle().to_owned(),
            eco_budget_s: paper_perfect.time_s,
            design: summary(&ha, designers_eco.time_s),
            design_paper: summary(&ha_paper, designers_paper.time_s),
            rows,
            recovered_pct,
            recovered_se_pct,
            points,
            lights,
            prediction,
        });
        if opts.loss_split
            && let Evaluators::Study(v) = &evaluators
        {
            loss_splits.push(loss_split(route, veh, "eco", &eco.advisory, v)?);
            loss_splits.push(loss_split(route, veh, "human-aware", &ha.plan.advisory, v)?);
        }
        profiles.push(vec![
            ("limit".to_owned(), shared[0].1.clone()),
            (format!("edm:{PAPER_ADVISORY}"), paper_adv.clone()),
            ("eco".to_owned(), eco.advisory),
            ("human-aware".to_owned(), ha.plan.advisory),
            ("human-aware:paper".to_owned(), ha_paper.plan.advisory),
        ]);
    }
    // The learned model from rest on the plan's vehicle's paper, eco and human-aware profiles.
    let rl0 = vehicles[0].params();
    let mut lstm_checks = Vec::new();
    let lstm_profiles = if lstm.is_some() {
        &profiles[0][1..]
    } else {
        &[]
    };
    for (name, a) in lstm_profiles {
        let Some(model) = lstm else { break };
        let lstm_driver = LstmDriver { model };
        let run = lstm_driver.drive(route, a)?;
        let s = score(&run, route, rl0);
        lstm_checks.push(LstmCheck {
            advisory: name.clone(),
            finished: s.finished,
            distance_m: s.distance_m,
            time_s: s.time_s,
            kwh_per_100km: per_100km(s.energy_j / energy::J_PER_KWH, s.distance_m),
            red_crossings: s.red_crossings,
        });
    }
    let mut held_out: Vec<String> = ids;
    held_out.dedup();
    Ok(Advise {
        results: AdviseResults {
            held_out,
            designers: {
                let mut ids: Vec<String> = designers.iter().map(DesignDriver::id).collect();
                ids.dedup();
                ids
            },
            seeds: match evaluators {
                Evaluators::Study(_) => SEEDS,
                Evaluators::Edm(_) => 1,
            },
            vehicles: out,
            lstm: lstm_checks,
        },
        profiles,
        loss_split: loss_splits,
    })
}
