//! Protocol 3, closed loop: every EDM variant and the LSTM each drive the whole test run on
//! their own from its recorded start, against the run's advisory and the route's lights;
//! scored at the recorded 1 Hz times both cover and at the recorded positions both cover (a
//! model is not punished there for meeting one light at another time), by arrival time, by
//! the distances between the model's and the data's distributions, and by the physical checks
//! of `traces::sanity` (speeding, red crossings, signs not served, arrival), with the data's
//! own counts beside them.

use std::collections::BTreeMap;

use edm::{SimOptions, State};
use lstmed::{Lstmed, SeedHistory};
use serde::{Deserialize, Serialize};
use traces::sanity::{DriveRules, DriveViolations, drive_violations};
use traces::{Route, Run};

use super::TestCase;
use crate::{ModelId, Result};

/// A model's longest drive, in multiples of the recorded run's duration.
pub const MAX_DURATION_FACTOR: f64 = 3.0;

/// A whole-run drive sampled at the recorded run's model-rate times, over the span both cover.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Drive {
    /// Times, s.
    pub t_s: Vec<f64>,
    /// The model's speed, m/s.
    pub v: Vec<f64>,
    /// The model's tracking error against the advisory at its own position, m/s.
    pub err: Vec<f64>,
    /// The model's speed minus the advisory the recording shows at the same time, m/s (the
    /// paper's EDM error; its RMSE against the recorded error equals the speed RMSE).
    pub err_time: Vec<f64>,
    /// Recorded speed at the same times, m/s.
    pub v_rec: Vec<f64>,
    /// Recorded tracking error, m/s.
    pub err_rec: Vec<f64>,
    /// The model's acceleration at the same times, m/s².
    pub a: Vec<f64>,
    /// Recorded acceleration, m/s².
    pub a_rec: Vec<f64>,
    /// The model's speed where the recording was at each of its samples (over the positions
    /// both cover), m/s.
    pub v_pos: Vec<f64>,
    /// Recorded speed at those samples, m/s.
    pub v_rec_pos: Vec<f64>,
    /// Time the model took to reach the end of the route, s.
    pub duration_s: f64,
    /// Time the recorded driver took, s.
    pub recorded_duration_s: f64,
}

impl Drive {
    /// Samples `model` (a drive at any step) at the times of `recorded` up to the model's end:
    /// each recorded time takes the model's last sample at or before it.
    pub fn align(model: &Run, recorded: &Run, recorded_duration_s: f64) -> Self {
        let (m, r) = (model.channels(), recorded.channels());
        let mut d = Drive {
            duration_s: model.duration_s(),
            recorded_duration_s,
            ..Drive::default()
        };
        let t_end = m.t_s[m.t_s.len() - 1];
        let mut j = 0;
        for i in 0..recorded.len() {
            let t = r.t_s[i];
            if t > t_end + 1e-9 {
                break;
            }
            while j + 1 < m.t_s.len() && m.t_s[j + 1] <= t + 1e-9 {
                j += 1;
            }
            d.t_s.push(t);
            d.v.push(m.v_mps[j]);
            d.err.push(m.err_mps[j]);
            d.err_time.push(m.v_mps[j] - r.v_ref_mps[i]);
            d.v_rec.push(r.v_mps[i]);
            d.err_rec.push(r.err_mps[i]);
            d.a.push(m.a_mps2[j]);
            d.a_rec.push(r.a_mps2[i]);
        }
        // In position: the model's speed where it first reaches each recorded position,
        // linear in position between its samples.
        d.v_pos = traces::derive::speed_at_positions(&m.x_m, &m.v_mps, &r.x_m);
        d.v_rec_pos = r.v_mps[..d.v_pos.len()].to_vec();
        d
    }
}

/// Every closed-loop model's drive of one test run: the simulated run and its alignment.
#[derive(Debug, Clone)]
pub struct CaseDrives {
    /// The run.
    pub run_id: String,
    /// By model.
    pub by_model: BTreeMap<ModelId, (Run, Drive)>,
    /// By model, the physical checks of its drive (the LSTM's clamped outputs counted in).
    pub violations: BTreeMap<ModelId, DriveViolations>,
    /// The recorded drive's own checks.
    pub recorded_violations: DriveViolations,
}

/// Simulation options for a drive of `run` on its own from its recorded start, at the run's
/// step, for at most [`MAX_DURATION_FACTOR`] times its duration, named `{id}-edm`.
fn from_recorded_start(run: &Run, id: &str) -> SimOptions {
    recorded_start_named(run, format!("{id}-edm"))
}

/// [`from_recorded_start`]'s options with the drive named `run_id`.
pub(super) fn recorded_start_named(run: &Run, run_id: String) -> SimOptions {
    let c = run.channels();
    SimOptions {
        dt_s: run.dt_s(),
        initial: State {
            t_s: c.t_s[0],
            x_m: c.x_m[0],
            v_mps: c.v_mps[0],
        },
        max_duration_s: MAX_DURATION_FACTOR * run.duration_s(),
        run_id,
        driver_id: run.driver_id().to_owned(),
        ..SimOptions::default()
    }
}

/// The EDM with `params` driving `advisory` on its own from `run`'s recorded start, at the run's
/// step, for at most [`MAX_DURATION_FACTOR`] times its duration; the drive is `{id}-edm`.
pub fn edm_drive(
    route: &Route,
    run: &Run,
    id: &str,
    advisory: &traces::Advisory,
    params: &edm::EdmParams,
) -> Result<Run> {
    let opts = from_recorded_start(run, id);
    Ok(edm::simulate_run(route, advisory, params, &opts)?)
}

/// Every EDM variant the case has parameters for, and the LSTM, driving one test run; with
/// `hybrid_cfg` also each hybrid whose backbone the case has parameters for (`hybrid::drive`,
/// from the recorded start as the EDM).
pub fn drives(
    route: &Route,
    model: &Lstmed,
    case: &TestCase<'_>,
    hybrid_cfg: Option<&hybrid::HybridConfig>,
) -> Result<CaseDrives> {
    let max = MAX_DURATION_FACTOR * case.run.duration_s();
    let mut sims = Vec::new();
    for (&id, params) in &case.edm {
        sims.push((
            id,
            edm_drive(route, case.run, case.id, case.advisory, params)?,
        ));
        if let Some(cfg) = hybrid_cfg
            && let Some(&(h, _)) = ModelId::HYBRID.iter().find(|(_, b)| *b == id)
        {
            let opts = SimOptions {
                run_id: format!("{}-hybrid", case.id),
                ..from_recorded_start(case.run, case.id)
            };
            let d = hybrid::drive(model, route, case.advisory, params, &opts, cfg)?;
            sims.push((h, d.run));
        }
    }
    let lstm = lstmed::rollout_counted(
        model,
        route,
        case.advisory,
        SeedHistory::Recorded(case.run_1hz),
        case.run_1hz.dt_s(),
        max,
    )?;
    let recorded = case.run.duration_s();
    let rules = DriveRules::default();
    let mut by_model = BTreeMap::new();
    let mut violations = BTreeMap::new();
    let clamped = lstm.clamped_steps;
    sims.push((ModelId::LstmEd, lstm.run));
    for (id, sim) in sims {
        let mut v = drive_violations(&sim, route, &rules);
        if id == ModelId::LstmEd {
            v.clamped_steps = clamped;
        }
        violations.insert(id, v);
        let d = Drive::align(&sim, case.run_1hz, recorded);
        by_model.insert(id, (sim, d));
    }
    Ok(CaseDrives {
        run_id: case.id.to_owned(),
        by_model,
        violations,
        recorded_violations: drive_violations(case.run, route, &rules),
    })
}

/// Distances between a model's and the data's distributions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistributionScores {
    /// Wasserstein-1 distance of speeds, m/s.
    pub v_w1: f64,
    /// Kolmogorov–Smirnov statistic of speeds.
    pub v_ks: f64,
    /// Wasserstein-1 distance of tracking errors, m/s.
    pub err_w1: f64,
    /// Kolmogorov–Smirnov statistic of tracking errors.
    pub err_ks: f64,
    /// Mean speed of the model, m/s.
    pub v_mean: f64,
    /// Mean tracking error of the model, m/s.
    pub err_mean: f64,
    /// Standard deviation of the model's tracking error, m/s.
    pub err_std: f64,
    /// Wasserstein-1 distance of accelerations, m/s².
    pub a_w1: f64,
    /// Kolmogorov–Smirnov statistic of accelerations.
    pub a_ks: f64,
}

impl DistributionScores {
    /// Distances of the `(v, err, a)` samples from the data's `(v, err, a)`.
    pub fn between(model: [&[f64]; 3], data: [&[f64]; 3]) -> Result<Self> {
        let ([v, err, a], [v_data, err_data, a_data]) = (model, data);
        let dv = metrics::Distances::between(v, v_data)?;
        let de = metrics::Distances::between(err, err_data)?;
        let da = metrics::Distances::between(a, a_data)?;
        let n = err.len().max(1) as f64;
        let err_mean = err.iter().sum::<f64>() / n;
        Ok(Self {
            v_w1: dv.wasserstein1,
            v_ks: dv.ks,
            err_w1: de.wasserstein1,
            err_ks: de.ks,
            v_mean: v.iter().sum::<f64>() / v.len().max(1) as f64,
            err_mean,
            err_std: (err.iter().map(|e| (e - err_mean).powi(2)).sum::<f64>() / n).sqrt(),
            a_w1: da.wasserstein1,
            a_ks: da.ks,
        })
    }
}

/// One model's closed loop over the test runs, pooled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// Speed RMSE over the common time span, m/s.
    pub v_rmse: f64,
    /// Tracking-error RMSE over the common time span, m/s.
    pub err_rmse: f64,
    /// RMSE of the model's speed minus the recorded advisory at the same time, against the
    /// recorded tracking error, m/s.
    pub err_time_rmse: f64,
    /// Mean |arrival time − recorded|, s.
    pub arrival_abs_s: f64,
    /// Speed RMSE over the recorded positions both cover, m/s.
    pub v_rmse_position: f64,
    /// Distances of its speed, error and acceleration distributions to the data's.
    pub distributions: DistributionScores,
    /// Physical checks summed over the test runs.
    pub violations: DriveViolations,
}

/// One model's closed loop on one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopRun {
    /// Speed RMSE over the common time span, m/s.
    pub v_rmse: f64,
    /// Tracking-error RMSE over the common time span, m/s.
    pub err_rmse: f64,
    /// As [`ClosedLoop::err_time_rmse`], m/s.
    pub err_time_rmse: f64,
    /// Arrival time − recorded (positive: the model is slower), s.
    pub arrival_delta_s: f64,
    /// Speed RMSE over the recorded positions both cover, m/s.
    pub v_rmse_position: f64,
    /// Physical checks of the drive.
    pub violations: DriveViolations,
}

/// Every closed-loop model on one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunClosedLoop {
    /// The run.
    pub run_id: String,
    /// By model.
    pub models: BTreeMap<ModelId, ClosedLoopRun>,
}

/// Protocol 3's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Protocol3 {
    /// Pooled over the test runs, by model.
    pub pooled: BTreeMap<ModelId, ClosedLoop>,
    /// Per test run, in split order.
    pub per_run: Vec<RunClosedLoop>,
    /// The recorded test drives' own physical checks, summed (what the data do).
    pub recorded_violations: DriveViolations,
}

/// Scores the drives, pooled (all runs' aligned samples together) and per run.
pub fn score(cases: &[CaseDrives]) -> Result<Protocol3> {
    let mut pooled: BTreeMap<ModelId, Vec<&Drive>> = BTreeMap::new();
    let mut per_run = Vec::with_capacity(cases.len());
    let mut recorded_violations = DriveViolations::default();
    let mut violations: BTreeMap<ModelId, DriveViolations> = BTreeMap::new();
    for case in cases {
        recorded_violations.add(&case.recorded_violations);
        let mut models = BTreeMap::new();
        for (&id, (_, d)) in &case.by_model {
            let v = case.violations.get(&id).copied().unwrap_or_default();
            violations.entry(id).or_default().add(&v);
            models.insert(
                id,
                ClosedLoopRun {
                    v_rmse: metrics::rmse(&d.v, &d.v_rec)?,
                    err_rmse: metrics::rmse(&d.err, &d.err_rec)?,
                    err_time_rmse: metrics::rmse(&d.err_time, &d.err_rec)?,
                    arrival_delta_s: d.duration_s - d.recorded_duration_s,
                    v_rmse_position: metrics::rmse(&d.v_pos, &d.v_rec_pos)?,
                    violations: v,
                },
            );
            pooled.entry(id).or_default().push(d);
        }
        per_run.push(RunClosedLoop {
            run_id: case.run_id.clone(),
            models,
        });
    }
    let pooled = pooled
        .into_iter()
        .map(|(id, drives)| {
            let cat = |f: fn(&Drive) -> &Vec<f64>| -> Vec<f64> {
                drives.iter().flat_map(|d| f(d).iter().copied()).collect()
            };
            let (v, e, et, vr, er) = (
                cat(|d| &d.v),
                cat(|d| &d.err),
                cat(|d| &d.err_time),
                cat(|d| &d.v_rec),
                cat(|d| &d.err_rec),
            );
            let (a, ar, vp, vrp) = (
                cat(|d| &d.a),
                cat(|d| &d.a_rec),
                cat(|d| &d.v_pos),
                cat(|d| &d.v_rec_pos),
            );
            let arrival = drives
                .iter()
                .map(|d| (d.duration_s - d.recorded_duration_s).abs())
                .sum::<f64>()
                / drives.len().max(1) as f64;
            Ok((
                id,
                ClosedLoop {
                    v_rmse: metrics::rmse(&v, &vr)?,
                    err_rmse: metrics::rmse(&e, &er)?,
                    err_time_rmse: metrics::rmse(&et, &er)?,
                    arrival_abs_s: arrival,
                    v_rmse_position: metrics::rmse(&vp, &vrp)?,
                    distributions: DistributionScores::between([&v, &e, &a], [&vr, &er, &ar])?,
                    violations: violations.get(&id).copied().unwrap_or_default(),
                },
            ))
        })
        .collect::<Result<_>>()?;
    Ok(Protocol3 {
        pooled,
        per_run,
        recorded_violations,
    })
}

/// Adds the closed-loop drive of each trained-residual hybrid whose backbone the case has
/// parameters for (`hybrid::drive_trained`, from the recorded start as the EDM), with its
/// physical checks, to `d`.
pub fn add_trained(
    route: &Route,
    case: &TestCase<'_>,
    trained: &super::residual::TrainedResiduals,
    d: &mut CaseDrives,
) -> Result<()> {
    let rules = DriveRules::default();
    for (id, backbone) in ModelId::HYBRID_TRAINED {
        let (Some(params), Some((net, _))) = (case.edm.get(&backbone), trained.by_model.get(&id))
        else {
            continue;
        };
        let opts = SimOptions {
            run_id: format!("{}-hybrid-trained", case.id),
            ..from_recorded_start(case.run, case.id)
        };
        let sim = hybrid::drive_trained(net, route, case.advisory, params, &opts)?.run;
        d.violations
            .insert(id, drive_violations(&sim, route, &rules));
        let al = Drive::align(&sim, case.run_1hz, case.run.duration_s());
        d.by_model.insert(id, (sim, al));
    }
    Ok(())
}
