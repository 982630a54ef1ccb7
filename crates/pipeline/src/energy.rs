//! Stage 6, energy: what each run's drive costs one vehicle, what its advisory would have cost
//! driven exactly, the difference (the energy lost to imperfect following) per run and per
//! participant, and how far each closed-loop model's drive of a test run is from the recorded
//! drive's energy.
//!
//! The vehicle is a road-load preset of the `energy` crate (the plan's `vehicle`; by default
//! the 2020 Chevrolet Bolt EV, within 0.3 % of FASTSim on the study's drives, `docs/energy.md`).
//! Energy is the vehicle's store energy, [`energy::EnergyReport::total_kwh`]: battery for an
//! electric car, fuel for a conventional one, both for a hybrid.
//!
//! The advisory driven exactly: under a time advisory, the recorded run's advisory channel
//! (the advisory at the recorded times); under a position advisory, its profile from the run's
//! start to the end of the route, at constant acceleration between knots, resampled to the
//! run's step. A position profile passes its zeros without waiting (at a stop it is at rest
//! for an instant), so its drive has no standby time at red lights or stop signs; the
//! difference this makes is the vehicle's standby power times the recorded waits.

use std::collections::BTreeMap;

use energy::{EnergyModel, RoadLoadModel, SpeedTrace, per_100km};
use serde::{Deserialize, Serialize};
use traces::{Advisory, AdvisoryBasis, Route, Run};

use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::eval::protocol3::CaseDrives;
use crate::eval::{Evaluation, TestCase};
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// The vehicle of the energy stage unless the plan names another.
pub const DEFAULT_VEHICLE: &str = "2020-chevrolet-bolt-ev-thrml";

/// Speed a zero-to-zero stretch of a position advisory is crossed at, m/s (such a stretch
/// cannot be driven exactly; the advisories of this toolkit have none).
const CRAWL_MPS: f64 = 0.1;

/// One run's energy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEnergy {
    /// The run.
    pub run_id: String,
    /// Its driver.
    pub driver_id: String,
    /// Distance the recorded drive covers, m.
    pub distance_m: f64,
    /// The recorded drive, kWh.
    pub recorded_kwh: f64,
    /// The advisory driven exactly, kWh.
    pub advisory_kwh: f64,
    /// Distance of the advisory driven exactly, m.
    pub advisory_distance_m: f64,
    /// Recorded minus advisory, kWh (negative: the driver used less than the advisory).
    pub lost_kwh: f64,
    /// [`Self::lost_kwh`] in % of the advisory's energy.
    pub lost_pct: f64,
    /// The recorded drive per distance, kWh/100 km.
    pub recorded_kwh_per_100km: f64,
    /// The advisory driven exactly per distance, kWh/100 km.
    pub advisory_kwh_per_100km: f64,
    /// The EDM fitted to this run's advisory, driving it in closed loop from the recorded
    /// start (in sample: fitted to this very run), kWh.
    pub edm_kwh: f64,
    /// Whether the vehicle could follow the recorded drive (power or speed); a drive it could
    /// not follow is still scored, as demanded.
    pub recorded_followed: bool,
}

/// One participant's runs together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantEnergy {
    /// The participant.
    pub driver_id: String,
    /// Runs kept.
    pub runs: usize,
    /// Their recorded energy, kWh.
    pub recorded_kwh: f64,
    /// Their advisories driven exactly, kWh.
    pub advisory_kwh: f64,
    /// Recorded minus advisory, in % of the advisories' energy.
    pub lost_pct: f64,
}

/// One model's drive of one test run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelEnergy {
    /// The model's drive, kWh.
    pub kwh: f64,
    /// The recorded drive at the model's step, kWh.
    pub recorded_kwh: f64,
    /// `100 · (model − recorded) / recorded`, %.
    pub error_pct: f64,
    /// Whether the model reached the end of the route (an unfinished drive's energy covers
    /// only the distance it drove).
    pub finished: bool,
}

/// Every closed-loop model on one test run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunModelEnergy {
    /// The run.
    pub run_id: String,
    /// By model.
    pub models: BTreeMap<ModelId, ModelEnergy>,
}

/// One model's energy predictions over the test runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelEnergyError {
    /// Mean |error|, %.
    pub mean_abs_pct: f64,
    /// Mean error (bias), %.
    pub mean_pct: f64,
    /// Largest |error|, %.
    pub max_abs_pct: f64,
    /// Test runs the model did not finish.
    pub unfinished: usize,
}

/// The energy stage's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnergyResults {
    /// The vehicle.
    pub vehicle: String,
    /// The backend (`road-load`).
    pub backend: String,
    /// Every run, in data order.
    pub runs: Vec<RunEnergy>,
    /// Every participant, by id.
    pub participants: Vec<ParticipantEnergy>,
    /// Lost energy over all runs, in % of the advisories' energy.
    pub lost_pct: f64,
    /// Median of the runs' [`RunEnergy::lost_pct`].
    pub lost_pct_median: f64,
    /// The closed-loop models on the test runs, in split order.
    pub test_runs: Vec<RunModelEnergy>,
    /// By model, over the test runs.
    pub models: BTreeMap<ModelId, ModelEnergyError>,
}

/// A drive's cumulative energy over position, for the figure.
#[derive(Debug, Clone, PartialEq)]
pub struct EnergyCurve {
    /// `recorded`, `advisory driven exactly` or a model's name.
    pub name: String,
    /// Position, m.
    pub x_m: Vec<f64>,
    /// Energy used up to there, kWh.
    pub kwh: Vec<f64>,
}

/// The stage's output: the results and the first test run's curves.
#[derive(Debug, Clone)]
pub struct Energy {
    /// Every number.
    pub results: EnergyResults,
    /// The first test run's cumulative energy: recorded, advisory, then each model.
    pub curves: (String, Vec<EnergyCurve>),
}

/// The advisory driven exactly over `run`'s span, at `run`'s step: its speeds, and (for the
/// figure) its positions.
pub fn advisory_drive(advisory: &Advisory, run: &Run, route: &Route) -> (Vec<f64>, Vec<f64>) {
    let c = run.channels();
    let dt = run.dt_s();
    if advisory.basis() == AdvisoryBasis::Time {
        let v = c.v_ref_mps.clone();
        let mut x = Vec::with_capacity(v.len());
        let mut at = c.x_m[0];
        for k in 0..v.len() {
            if k > 0 {
                at += 0.5 * (v[k - 1] + v[k]) * dt;
            }
            x.push(at);
        }
        return (v, x);
    }
    // Position basis: (time, position, speed) at every knot from the start to the end.
    let (x0, x_end) = (c.x_m[0], route.length_m());
    let mut pts = vec![(0.0, x0, advisory.at(0.0, x0))];
    for (&k, &v) in advisory.knots().iter().zip(advisory.speeds()) {
        if k <= x0 {
            continue;
        }
        let k = k.min(x_end);
        let (t, x, v0) = pts[pts.len() - 1];
        let v1 = if k < x_end {
            v
        } else {
            advisory.at(0.0, x_end)
        };
        let mean = (0.5 * (v0 + v1)).max(CRAWL_MPS);
        pts.push((t + (k - x) / mean, k, v1));
        if k >= x_end {
            break;
        }
    }
    if pts.len() == 1 && x0 >= x_end {
        // Starts at the end: nothing to drive.
        return (vec![pts[0].2; 2], vec![x0; 2]);
    }
    if pts[pts.len() - 1].1 < x_end {
        let (t, x, v0) = pts[pts.len() - 1];
        let v1 = advisory.at(0.0, x_end);
        pts.push((
            t + (x_end - x) / (0.5 * (v0 + v1)).max(CRAWL_MPS),
            x_end,
            v1,
        ));
    }
    // Constant acceleration between knots: speed linear in time, position quadratic.
    let t_end = pts[pts.len() - 1].0;
    let n = (t_end / dt).floor() as usize + 1;
    let (mut v, mut x) = (Vec::with_capacity(n + 1), Vec::with_capacity(n + 1));
    let mut j = 0;
    for k in 0..n {
        let t = k as f64 * dt;
        while j + 2 < pts.len() && pts[j + 1].0 <= t {
            j += 1;
        }
        let ((ta, xa, va), (tb, _, vb)) = (pts[j], pts[j + 1]);
        let h = tb - ta;
        let (vt, s) = if h > 0.0 {
            let w = ((t - ta) / h).clamp(0.0, 1.0);
            let vt = va + (vb - va) * w;
            (vt, 0.5 * (va + vt) * (t - ta).clamp(0.0, h))
        } else {
            (vb, 0.0)
        };
        v.push(vt);
        x.push(xa + s);
    }
    // The last sample at the route's end, so that the whole distance is driven.
    if t_end - (n - 1) as f64 * dt > 1e-9 {
        let last = pts[pts.len() - 1];
        v.push(last.2);
        x.push(last.1);
    }
    (v, x)
}

/// Store energy of speeds `v` at step `dt`, kWh, and whether the vehicle followed them.
fn trace_kwh(model: &RoadLoadModel, dt: f64, v: &[f64]) -> Result<(f64, bool)> {
    let r = model.trace_energy(&SpeedTrace::new(dt, v)?)?;
    Ok((r.total_kwh(), r.followed()))
}

fn pct(part: f64, whole: f64) -> f64 {
    if whole.abs() > 0.0 {
        100.0 * part / whole
    } else {
        0.0
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Cumulative store energy over a drive, kWh, at every sample.
fn cumulative(model: &RoadLoadModel, dt: f64, v: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    model.params().cumulative_kwh(dt, v, &mut out);
    out
}

/// Scores every run, and the closed-loop models of the test runs, for `model`.
pub fn run(
    model: &RoadLoadModel,
    data: &StudyData,
    calibration: &Calibration,
    cases: &[TestCase<'_>],
    ev: &Evaluation,
) -> Result<Energy> {
    let route = &data.route;
    let in_run = |run_id: &str, e: PipelineError| PipelineError::Run {
        stage: Stage::Energy,
        run_id: run_id.to_owned(),
        source: Box::new(e),
    };
    let mut runs = Vec::with_capacity(data.runs.len());
    for sr in &data.runs {
        let id = sr.id();
        let score = || -> Result<RunEnergy> {
            let run = &sr.run;
            let dt = run.dt_s();
            let c = run.channels();
            let (recorded_kwh, followed) = trace_kwh(model, dt, &c.v_mps)?;
            let (v_adv, x_adv) = advisory_drive(&sr.advisory, run, route);
            let (advisory_kwh, _) = trace_kwh(model, dt, &v_adv)?;
            let fit = calibration
                .advisory
                .of(id)
                .ok_or_else(|| PipelineError::Missing {
                    stage: Stage::Energy,
                    run_id: id.to_owned(),
                    what: "calibration to the advisory",
                })?;
            let edm_run = closed_loop_edm(route, sr, &fit.params)?;
            let (edm_kwh, _) = trace_kwh(model, edm_run.dt_s(), &edm_run.channels().v_mps)?;
            let distance_m = c.x_m[c.x_m.len() - 1] - c.x_m[0];
            let advisory_distance_m = x_adv[x_adv.len() - 1] - x_adv[0];
            let lost_kwh = recorded_kwh - advisory_kwh;
            Ok(RunEnergy {
                run_id: id.to_owned(),
                driver_id: run.driver_id().to_owned(),
                distance_m,
                recorded_kwh,
                advisory_kwh,
                advisory_distance_m,
                lost_kwh,
                lost_pct: pct(lost_kwh, advisory_kwh),
                recorded_kwh_per_100km: per_100km(recorded_kwh, distance_m),
                advisory_kwh_per_100km: per_100km(advisory_kwh, advisory_distance_m),
                edm_kwh,
                recorded_followed: followed,
            })
        };
        runs.push(score().map_err(|e| in_run(id, e))?);
    }

    let mut by_driver: BTreeMap<&str, (usize, f64, f64)> = BTreeMap::new();
    for r in &runs {
        let e = by_driver.entry(&r.driver_id).or_default();
        e.0 += 1;
        e.1 += r.recorded_kwh;
        e.2 += r.advisory_kwh;
    }
    let participants = by_driver
        .into_iter()
        .map(|(id, (n, rec, adv))| ParticipantEnergy {
            driver_id: id.to_owned(),
            runs: n,
            recorded_kwh: rec,
            advisory_kwh: adv,
            lost_pct: pct(rec - adv, adv),
        })
        .collect();
    let (rec, adv) = runs.iter().fold((0.0, 0.0), |(r, a), x| {
        (r + x.recorded_kwh, a + x.advisory_kwh)
    });

    let mut test_runs = Vec::with_capacity(ev.drives.len());
    for (case, drives) in cases.iter().zip(&ev.drives) {
        test_runs.push(model_energy(model, route, case, drives).map_err(|e| in_run(case.id, e))?);
    }
    let mut models: BTreeMap<ModelId, Vec<ModelEnergy>> = BTreeMap::new();
    for t in &test_runs {
        for (&id, &m) in &t.models {
            models.entry(id).or_default().push(m);
        }
    }
    let models = models
        .into_iter()
        .map(|(id, v)| {
            let n = v.len() as f64;
            (
                id,
                ModelEnergyError {
                    mean_abs_pct: v.iter().map(|m| m.error_pct.abs()).sum::<f64>() / n,
                    mean_pct: v.iter().map(|m| m.error_pct).sum::<f64>() / n,
                    max_abs_pct: v.iter().map(|m| m.error_pct.abs()).fold(0.0, f64::max),
                    unfinished: v.iter().filter(|m| !m.finished).count(),
                },
            )
        })
        .collect();

    let curves = first_case_curves(model, route, cases, ev)?;
    Ok(Energy {
        results: EnergyResults {
            vehicle: model.vehicle().to_owned(),
            backend: model.backend().to_owned(),
            lost_pct: pct(rec - adv, adv),
            lost_pct_median: median(runs.iter().map(|r| r.lost_pct).collect()),
            runs,
            participants,
            test_runs,
            models,
        },
        curves,
    })
}

/// The EDM with `params` driving the run's advisory from its recorded start, at its step.
fn closed_loop_edm(
    route: &Route,
    sr: &crate::data::StudyRun,
    params: &edm::EdmParams,
) -> Result<Run> {
    crate::eval::protocol3::edm_drive(route, &sr.run, sr.id(), &sr.advisory, params)
}

/// Every model's drive of one test run against the recorded drive at the model's step.
fn model_energy(
    model: &RoadLoadModel,
    route: &Route,
    case: &TestCase<'_>,
    drives: &CaseDrives,
) -> Result<RunModelEnergy> {
    let recorded = SpeedTrace::from_run(case.run)?;
    let mut models = BTreeMap::new();
    for (&id, (sim, _)) in &drives.by_model {
        let dt = sim.dt_s();
        let (kwh, _) = trace_kwh(model, dt, &sim.channels().v_mps)?;
        let (recorded_kwh, _) = trace_kwh(model, dt, &recorded.resampled(dt))?;
        let x = &sim.channels().x_m;
        models.insert(
            id,
            ModelEnergy {
                kwh,
                recorded_kwh,
                error_pct: pct(kwh - recorded_kwh, recorded_kwh),
                finished: x[x.len() - 1] >= route.length_m(),
            },
        );
    }
    Ok(RunModelEnergy {
        run_id: case.id.to_owned(),
        models,
    })
}

/// The first test run's cumulative energy over position: recorded, advisory, models.
fn first_case_curves(
    model: &RoadLoadModel,
    route: &Route,
    cases: &[TestCase<'_>],
    ev: &Evaluation,
) -> Result<(String, Vec<EnergyCurve>)> {
    let (Some(case), Some(drives)) = (cases.first(), ev.drives.first()) else {
        return Err(PipelineError::Empty {
            stage: Stage::Energy,
            what: "no test run to draw".to_owned(),
        });
    };
    let c = case.run.channels();
    let dt = case.run.dt_s();
    let mut curves = vec![EnergyCurve {
        name: "recorded".to_owned(),
        x_m: c.x_m.clone(),
        kwh: cumulative(model, dt, &c.v_mps),
    }];
    let (v_adv, x_adv) = advisory_drive(case.advisory, case.run, route);
    curves.push(EnergyCurve {
        name: "advisory driven exactly".to_owned(),
        kwh: cumulative(model, dt, &v_adv),
        x_m: x_adv,
    });
    for (id, (sim, _)) in &drives.by_model {
        let sc = sim.channels();
        curves.push(EnergyCurve {
            name: id.to_string(),
            x_m: sc.x_m.clone(),
            kwh: cumulative(model, sim.dt_s(), &sc.v_mps),
        });
    }
    Ok((case.id.to_owned(), curves))
}

#[cfg(test)]
mod tests {
    use super::*;
    use traces::{Phase, RouteSpec, RunBuilder, RunRules, Sample, ZoneSpec};

    fn road(length_m: f64) -> Route {
        RouteSpec {
            name: "flat".into(),
            length_m,
            zones: vec![ZoneSpec {
                start_m: 0.0,
                end_m: length_m,
                limit_mps: Some(20.0),
                limit_mph: None,
            }],
            stop_signs: vec![],
            signals: vec![],
        }
        .check()
        .unwrap()
    }

    /// A recorded run at 0.1 s holding `v` m/s from `x0` for `n` samples, shown `v_ref(k)`.
    fn run(x0: f64, v: f64, n: usize, v_ref: impl Fn(usize) -> f64) -> Run {
        let rules = RunRules::DEFAULT.without_min_duration();
        let mut b = RunBuilder::with_capacity(n, &rules);
        for k in 0..n {
            b.push(Sample {
                t_s: k as f64 * 0.1,
                x_m: x0 + v * k as f64 * 0.1,
                v_mps: v,
                a_mps2: 0.0,
                v_ref_mps: v_ref(k),
                v_limit_mps: 20.0,
                d_tl_m: None,
                tl_phase: Phase::None,
                err_mps: v - v_ref(k),
            });
        }
        b.finish("r", "d").unwrap()
    }

    #[test]
    fn a_constant_position_advisory_is_driven_at_its_speed_to_the_end() {
        let route = road(1000.0);
        let adv =
            Advisory::new(AdvisoryBasis::Position, vec![0.0, 1000.0], vec![10.0, 10.0]).unwrap();
        let (v, x) = advisory_drive(&adv, &run(0.0, 10.0, 20, |_| 10.0), &route);
        // 1000 m at 10 m/s: 100 s, 1001 samples at 0.1 s.
        assert_eq!(v.len(), 1001);
        assert!(v.iter().all(|&s| (s - 10.0).abs() < 1e-12));
        assert!((x[500] - 500.0).abs() < 1e-9 && (x[1000] - 1000.0).abs() < 1e-9);
    }

    #[test]
    fn a_position_ramp_is_driven_at_constant_acceleration() {
        // 0 → 10 m/s over 100 m: a = v²/2s = 0.5 m/s², reached after 20 s; then 10 m/s.
        let route = road(200.0);
        let adv = Advisory::new(
            AdvisoryBasis::Position,
            vec![0.0, 100.0, 200.0],
            vec![0.0, 10.0, 10.0],
        )
        .unwrap();
        let (v, x) = advisory_drive(&adv, &run(0.0, 0.0, 20, |_| 0.0), &route);
        assert!((v[100] - 5.0).abs() < 1e-12, "{}", v[100]);
        assert!((x[100] - 25.0).abs() < 1e-9, "{}", x[100]);
        assert!((v[200] - 10.0).abs() < 1e-12 && (x[200] - 100.0).abs() < 1e-9);
        // 20 s up, 10 s at 10 m/s: 301 samples, ending at the route's end.
        assert_eq!(v.len(), 301);
        assert!((x[300] - 200.0).abs() < 1e-9);
    }

    #[test]
    fn a_run_starting_down_the_road_is_driven_from_its_start() {
        let route = road(1000.0);
        let adv =
            Advisory::new(AdvisoryBasis::Position, vec![0.0, 1000.0], vec![10.0, 10.0]).unwrap();
        let (v, x) = advisory_drive(&adv, &run(400.0, 10.0, 20, |_| 10.0), &route);
        assert_eq!(v.len(), 601);
        assert!((x[0] - 400.0).abs() < 1e-12 && (x[600] - 1000.0).abs() < 1e-9);
    }

    #[test]
    fn a_time_advisory_is_the_recorded_advisory_channel() {
        let route = road(1000.0);
        let adv = Advisory::new(AdvisoryBasis::Time, vec![0.0, 100.0], vec![5.0, 15.0]).unwrap();
        let r = run(0.0, 8.0, 50, |k| 5.0 + 0.01 * k as f64);
        let (v, x) = advisory_drive(&adv, &r, &route);
        assert_eq!(v, r.channels().v_ref_mps);
        // Positions integrate the speeds by the trapezoid rule.
        let want: f64 = (1..50).map(|k| 0.5 * (v[k - 1] + v[k]) * 0.1).sum();
        assert!((x[49] - want).abs() < 1e-12);
    }
}
