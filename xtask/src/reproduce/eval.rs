//! The three comparison protocols of the reproduction, on the test runs.
//!
//! 1. Paper: the calibrated EDM simulated over the whole run against the displayed advisory,
//!    next to the LSTM forecasting 5 s ahead from recorded history.
//! 2. Like for like: every model forecasts the same windows from the same recorded state.
//! 3. Closed loop: the EDM and the LSTM each drive the whole run on their own.

use anyhow::Context as _;
use edm::{
    ConstantAcceleration, ConstantSpeed, EdmParams, EdmPredictor, IdmPredictor, PerfectFollower,
    PredictContext, Predictor, SimOptions, State,
};
use lstmed::{Lstmed, SeedHistory};
use serde::Serialize;
use traces::{Advisory, AdvisoryBasis, Route, Run};

/// Step at which physical models are integrated inside a forecast, s (the data's 10 Hz).
const FINE_DT_S: f64 = 0.1;

/// One test run with everything the protocols need.
pub struct TestRun<'a> {
    /// The recorded run at 10 Hz.
    pub run: &'a Run,
    /// The same run at the model rate.
    pub run_1hz: &'a Run,
    /// Its displayed advisory, rebuilt from the recording.
    pub advisory: Advisory,
    /// The EDM calibrated to this run.
    pub params: EdmParams,
}

impl<'a> TestRun<'a> {
    /// Prepares a test run.
    pub fn new(run: &'a Run, run_1hz: &'a Run, params: EdmParams) -> anyhow::Result<Self> {
        let advisory = edm::advisory_from_run(run, AdvisoryBasis::Position)
            .with_context(|| format!("advisory of {}", run.run_id()))?;
        Ok(Self {
            run,
            run_1hz,
            advisory,
            params,
        })
    }
}

/// Predicted and actual values of one channel over many forecasts, `[n, horizon]` flattened.
#[derive(Debug, Clone, Default)]
pub struct Paired {
    /// Predictions.
    pub pred: Vec<f64>,
    /// What happened.
    pub actual: Vec<f64>,
}

/// One model's forecasts of speed and tracking error over a set of windows.
#[derive(Debug, Clone, Default)]
pub struct Forecasts {
    /// Speed, m/s.
    pub v: Paired,
    /// Tracking error, m/s.
    pub err: Paired,
}

impl Forecasts {
    fn extend(&mut self, other: &Forecasts) {
        self.v.pred.extend_from_slice(&other.v.pred);
        self.v.actual.extend_from_slice(&other.v.actual);
        self.err.pred.extend_from_slice(&other.err.pred);
        self.err.actual.extend_from_slice(&other.err.actual);
    }
}

/// RMSE figures of one model.
#[derive(Debug, Clone, Serialize)]
pub struct Scores {
    /// Speed RMSE over every forecast step, m/s.
    pub v_rmse: f64,
    /// Tracking-error RMSE, m/s.
    pub err_rmse: f64,
    /// Speed bias (mean predicted − actual), m/s.
    pub v_bias: f64,
    /// Speed RMSE per horizon step (1 s, 2 s, …), m/s.
    pub v_rmse_per_step: Vec<f64>,
    /// Tracking-error RMSE per horizon step, m/s.
    pub err_rmse_per_step: Vec<f64>,
    /// Forecast points scored.
    pub n: usize,
}

/// Scores forecasts laid out `[n, horizon]`.
pub fn score(f: &Forecasts, horizon: usize) -> anyhow::Result<Scores> {
    Ok(Scores {
        v_rmse: metrics::rmse(&f.v.pred, &f.v.actual)?,
        err_rmse: metrics::rmse(&f.err.pred, &f.err.actual)?,
        v_bias: metrics::bias(&f.v.pred, &f.v.actual)?,
        v_rmse_per_step: metrics::rmse_per_step(&f.v.pred, &f.v.actual, horizon)?,
        err_rmse_per_step: metrics::rmse_per_step(&f.err.pred, &f.err.actual, horizon)?,
        n: f.v.pred.len(),
    })
}

/// The LSTM's rolling forecasts along a test run, with the recorded truth.
pub fn lstm_forecasts(model: &Lstmed, t: &TestRun<'_>) -> anyhow::Result<(Vec<usize>, Forecasts)> {
    let c = t.run_1hz.channels();
    let hist = model.spec().history;
    let mut out = Forecasts::default();
    let mut origins = Vec::new();
    for f in lstmed::rolling_forecast(model, t.run_1hz)? {
        origins.push(f.start + hist - 1);
        for (k, [v, e]) in f.steps.iter().enumerate() {
            let i = f.start + hist + k;
            out.v.pred.push(*v);
            out.v.actual.push(c.v_mps[i]);
            out.err.pred.push(*e);
            out.err.actual.push(c.err_mps[i]);
        }
    }
    Ok((origins, out))
}

/// The physical predictors compared like for like: the calibrated EDM and the baselines.
pub fn predictors(params: EdmParams) -> Vec<Box<dyn Predictor>> {
    vec![
        Box::new(EdmPredictor { params }),
        Box::new(IdmPredictor::default()),
        Box::new(ConstantSpeed),
        Box::new(ConstantAcceleration::default()),
        Box::new(PerfectFollower),
    ]
}

/// Forecasts of a physical predictor from the recorded state at each origin (a 1 Hz sample
/// index of the test run), `horizon` steps of the model rate ahead. Its tracking error is its
/// speed minus the advisory at the position its own speeds lead to.
pub fn predictor_forecasts(
    p: &dyn Predictor,
    route: &Route,
    t: &TestRun<'_>,
    origins: &[usize],
    horizon: usize,
) -> anyhow::Result<Forecasts> {
    let c1 = t.run_1hz.channels();
    let c = t.run.channels();
    let ctx = PredictContext {
        route,
        advisory: &t.advisory,
        lead: None,
    };
    let dt_model = t.run_1hz.dt_s();
    let per = (dt_model / FINE_DT_S).round() as usize;
    let mut out = Forecasts::default();
    for &o in origins {
        let start = State {
            t_s: c1.t_s[o],
            x_m: c1.x_m[o],
            v_mps: c1.v_mps[o],
        };
        // Up to 30 s of recorded 10 Hz history before the origin.
        let end = ((start.t_s - c.t_s[0]) / t.run.dt_s()).round() as usize;
        let begin = end.saturating_sub((30.0 / t.run.dt_s()) as usize);
        let history: Vec<State> = (begin..end.min(c.t_s.len()))
            .map(|i| State {
                t_s: c.t_s[i],
                x_m: c.x_m[i],
                v_mps: c.v_mps[i],
            })
            .collect();
        let v = p
            .predict(&ctx, &start, &history, horizon * per, FINE_DT_S)
            .with_context(|| {
                format!("{} on {} at t = {} s", p.name(), t.run.run_id(), start.t_s)
            })?;
        // Position by the trapezoid rule along the predicted speeds.
        let mut x = start.x_m;
        let mut prev = start.v_mps;
        for (j, &vj) in v.iter().enumerate() {
            x += 0.5 * (prev + vj) * FINE_DT_S;
            prev = vj;
            if (j + 1) % per == 0 {
                let k = (j + 1) / per;
                let i = o + k;
                let t_k = start.t_s + k as f64 * dt_model;
                out.v.pred.push(vj);
                out.v.actual.push(c1.v_mps[i]);
                out.err.pred.push(vj - t.advisory.at(t_k, x));
                out.err.actual.push(c1.err_mps[i]);
            }
        }
    }
    Ok(out)
}

/// A whole-run drive sampled on the recorded run's 1 Hz times, over the times both cover.
#[derive(Debug, Clone, Default)]
pub struct Drive {
    /// Times, s.
    pub t_s: Vec<f64>,
    /// The model's speed, m/s.
    pub v: Vec<f64>,
    /// The model's tracking error against the advisory at its own position, m/s.
    pub err: Vec<f64>,
    /// Recorded speed at the same times, m/s.
    pub v_rec: Vec<f64>,
    /// Recorded tracking error, m/s.
    pub err_rec: Vec<f64>,
    /// Time the model took to reach the end of the route, s.
    pub duration_s: f64,
}

fn align(model: &Run, rec: &Run) -> Drive {
    let (m, r) = (model.channels(), rec.channels());
    let mut d = Drive {
        duration_s: model.duration_s(),
        ..Drive::default()
    };
    let t_end = m.t_s[m.t_s.len() - 1];
    let mut j = 0;
    for i in 0..rec.len() {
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
        d.v_rec.push(r.v_mps[i]);
        d.err_rec.push(r.err_mps[i]);
    }
    d
}

/// The calibrated EDM driving the whole run from its recorded start, against its advisory.
pub fn edm_drive(route: &Route, t: &TestRun<'_>) -> anyhow::Result<(Run, Drive)> {
    let c = t.run.channels();
    let opts = SimOptions {
        dt_s: t.run.dt_s(),
        initial: State {
            t_s: c.t_s[0],
            x_m: c.x_m[0],
            v_mps: c.v_mps[0],
        },
        max_duration_s: 3.0 * t.run.duration_s(),
        run_id: format!("{}-edm", t.run.run_id()),
        driver_id: t.run.driver_id().to_owned(),
        ..SimOptions::default()
    };
    let sim = edm::simulate_run(route, &t.advisory, &t.params, &opts)
        .with_context(|| format!("EDM over {}", t.run.run_id()))?;
    let d = align(&sim, t.run_1hz);
    Ok((sim, d))
}

/// The LSTM driving the whole run in closed loop, seeded with the recorded first history.
pub fn lstm_drive(model: &Lstmed, route: &Route, t: &TestRun<'_>) -> anyhow::Result<(Run, Drive)> {
    let sim = lstmed::rollout(
        model,
        route,
        &t.advisory,
        SeedHistory::Recorded(t.run_1hz),
        t.run_1hz.dt_s(),
        3.0 * t.run.duration_s(),
    )
    .with_context(|| format!("LSTM rollout over {}", t.run.run_id()))?;
    let d = align(&sim, t.run_1hz);
    Ok((sim, d))
}

/// Distances between a model's and the data's distributions.
#[derive(Debug, Clone, Serialize)]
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
    /// Standard deviation of the tracking error of the model, m/s.
    pub err_std: f64,
}

/// Distribution distances of `(v, err)` samples from the data's.
pub fn distribution_scores(
    v: &[f64],
    err: &[f64],
    v_data: &[f64],
    err_data: &[f64],
) -> anyhow::Result<DistributionScores> {
    let dv = metrics::Distances::between(v, v_data)?;
    let de = metrics::Distances::between(err, err_data)?;
    let n = err.len().max(1) as f64;
    let err_mean = err.iter().sum::<f64>() / n;
    Ok(DistributionScores {
        v_w1: dv.wasserstein1,
        v_ks: dv.ks,
        err_w1: de.wasserstein1,
        err_ks: de.ks,
        v_mean: v.iter().sum::<f64>() / v.len().max(1) as f64,
        err_mean,
        err_std: (err.iter().map(|e| (e - err_mean).powi(2)).sum::<f64>() / n).sqrt(),
    })
}

/// Pools forecasts of several runs.
pub fn pool<'a>(parts: impl IntoIterator<Item = &'a Forecasts>) -> Forecasts {
    let mut all = Forecasts::default();
    for p in parts {
        all.extend(p);
    }
    all
}
