//! Forecasts 5 s ahead along a test run: the LSTM's from the learning stage's own windows, the
//! physical predictors' from the recorded state at the same origins, each paired with what
//! happened.

use std::collections::BTreeMap;

use edm::{PredictContext, Predictor, State};
use lstmed::Lstmed;
use traces::Route;
use traces::learn::{N_KNOWN, N_OUTPUTS};

use super::TestCase;
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// Step at which physical models are integrated inside a forecast, s (the data's 10 Hz).
pub const FINE_DT_S: f64 = 0.1;
/// Recorded history handed to a physical predictor (for its acceleration estimate and for a
/// dwell already under way at a stop sign), s.
pub const PREDICTOR_HISTORY_S: f64 = 30.0;

/// Predicted and actual values of one channel over many forecasts, `[origins, horizon]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Paired {
    /// Predictions.
    pub pred: Vec<f64>,
    /// What happened.
    pub actual: Vec<f64>,
}

impl Paired {
    fn push(&mut self, pred: f64, actual: f64) {
        self.pred.push(pred);
        self.actual.push(actual);
    }

    /// Appends another set.
    pub fn extend(&mut self, other: &Paired) {
        self.pred.extend_from_slice(&other.pred);
        self.actual.extend_from_slice(&other.actual);
    }
}

/// Where a forecast is issued: the last history sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    /// Sample index in the run at the model rate.
    pub index: usize,
    /// Its time, s.
    pub t_s: f64,
}

/// One model's forecasts along one run: speed and tracking error, `horizon` steps from each
/// origin, laid out `[origin][step]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunForecasts {
    /// The run.
    pub run_id: String,
    /// Steps per forecast.
    pub horizon: usize,
    /// The origins, in time order.
    pub origins: Vec<Origin>,
    /// Speed, m/s.
    pub v: Paired,
    /// Tracking error `v − v_ref`, m/s.
    pub err: Paired,
}

impl RunForecasts {
    fn new(run_id: &str, horizon: usize) -> Self {
        Self {
            run_id: run_id.to_owned(),
            horizon,
            origins: Vec::new(),
            v: Paired::default(),
            err: Paired::default(),
        }
    }

    /// Step `k` (0-based) of every forecast: `(time predicted, speed, error)`.
    pub fn step(&self, k: usize, dt_s: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let h = self.horizon;
        let t = self
            .origins
            .iter()
            .map(|o| o.t_s + (k + 1) as f64 * dt_s)
            .collect();
        let n = self.origins.len();
        let v = (0..n).map(|i| self.v.pred[i * h + k]).collect();
        let e = (0..n).map(|i| self.err.pred[i * h + k]).collect();
        (t, v, e)
    }
}

/// Every model's forecasts along one test run, from the same origins.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseForecasts {
    /// The run.
    pub run_id: String,
    /// By model.
    pub by_model: BTreeMap<ModelId, RunForecasts>,
}

/// The LSTM's forecasts from every window the learning stage cut from the run (already scaled
/// with the model's scaler), with the recorded truth at the model rate.
pub fn lstm(model: &Lstmed, case: &TestCase<'_>) -> Result<RunForecasts> {
    let set = case.set;
    let spec = model.spec();
    let (h, p) = (spec.history, spec.horizon);
    if set.spec.history != h
        || set.spec.horizon != p
        || set.spec.accel != spec.accel
        || set.spec.spat_cap_s != spec.spat_cap_s
    {
        return Err(PipelineError::Empty {
            stage: Stage::Evaluation,
            what: format!(
                "the model reads {h} steps ({} acceleration, SPaT cap {:?} s) and predicts {p}; \
                 the windows hold {} ({}, SPaT cap {:?} s) and {}",
                spec.accel.name(),
                spec.spat_cap_s,
                set.spec.history,
                set.spec.accel.name(),
                set.spec.spat_cap_s,
                set.spec.horizon
            ),
        });
    }
    let n = case.windows.len();
    let mut x = Vec::with_capacity(n * h * spec.n_inputs());
    let mut known = Vec::with_capacity(n * p * N_KNOWN);
    for &w in &case.windows {
        x.extend_from_slice(set.x_of(w));
        known.extend_from_slice(set.known_of(w));
    }
    let mut out = RunForecasts::new(case.id, p);
    if n == 0 {
        return Ok(out);
    }
    let mut y = model.predict_scaled_batch(&x, &known, n)?;
    model.scaler().unscale_outputs(&mut y);
    let c = case.run_1hz.channels();
    for (&w, pred) in case.windows.iter().zip(y.chunks_exact(p * N_OUTPUTS)) {
        let start = set.origin[w].start;
        out.origins.push(Origin {
            index: start + h - 1,
            t_s: c.t_s[start + h - 1],
        });
        for (k, s) in pred.chunks_exact(N_OUTPUTS).enumerate() {
            let i = start + h + k;
            out.v.push(f64::from(s[0]), c.v_mps[i]);
            out.err.push(f64::from(s[1]), c.err_mps[i]);
        }
    }
    Ok(out)
}

/// A physical predictor's forecasts from the recorded state at each origin, `horizon` steps of
/// the model rate ahead, integrated at [`FINE_DT_S`]. Its tracking error is its speed minus
/// the advisory at the position its own speeds reach (trapezoid rule). A predictor that
/// extrapolates an acceleration is given the LSTM's acceleration input at the origin.
pub fn physical(
    model: ModelId,
    p: &dyn Predictor,
    route: &Route,
    case: &TestCase<'_>,
    origins: &[Origin],
    horizon: usize,
) -> Result<RunForecasts> {
    let c1 = case.run_1hz.channels();
    let mut ctx = PredictContext {
        route,
        advisory: case.advisory,
        lead: None,
        start_a_mps2: None,
    };
    let dt_model = case.run_1hz.dt_s();
    let per = (dt_model / FINE_DT_S).round() as usize;
    let mut out = RunForecasts::new(case.id, horizon);
    for &o in origins {
        // The acceleration the LSTM reads at the same origin, by the same definition.
        let prev = o.index.checked_sub(1).map(|p| (c1.t_s[p], c1.v_mps[p]));
        ctx.start_a_mps2 =
            Some(
                case.accel
                    .value(prev, c1.t_s[o.index], c1.v_mps[o.index], c1.a_mps2[o.index]),
            );
        let (start, history) = origin_state(case, o);
        let v = p
            .predict(&ctx, &start, &history, horizon * per, FINE_DT_S)
            .map_err(|source| PipelineError::Forecast {
                model,
                run_id: case.id.to_owned(),
                t_s: start.t_s,
                source,
            })?;
        push_fine(&mut out, case, o, &start, &v, dt_model);
    }
    Ok(out)
}

/// The recorded state at origin `o` (from the model-rate run) and the recorded states of the
/// [`PREDICTOR_HISTORY_S`] before it (at the recorded rate), which the physical predictors
/// and the hybrid restart from.
fn origin_state(case: &TestCase<'_>, o: Origin) -> (State, Vec<State>) {
    let (c1, c) = (case.run_1hz.channels(), case.run.channels());
    let start = State {
        t_s: c1.t_s[o.index],
        x_m: c1.x_m[o.index],
        v_mps: c1.v_mps[o.index],
    };
    let end = ((start.t_s - c.t_s[0]) / case.run.dt_s()).round() as usize;
    let begin = end.saturating_sub((PREDICTOR_HISTORY_S / case.run.dt_s()) as usize);
    let history = (begin..end.min(c.t_s.len()))
        .map(|i| State {
            t_s: c.t_s[i],
            x_m: c.x_m[i],
            v_mps: c.v_mps[i],
        })
        .collect();
    (start, history)
}

/// Adds one forecast from origin `o` to `out`: the speeds `v` of a drive from `start` at
/// [`FINE_DT_S`], sampled at every model step `dt_model` against the 1-Hz recording, the
/// tracking error against the advisory where the drive (integrated by the trapezoidal rule)
/// has got to.
fn push_fine(
    out: &mut RunForecasts,
    case: &TestCase<'_>,
    o: Origin,
    start: &State,
    v: &[f64],
    dt_model: f64,
) {
    let c1 = case.run_1hz.channels();
    let per = (dt_model / FINE_DT_S).round() as usize;
    out.origins.push(o);
    let mut x = start.x_m;
    let mut prev = start.v_mps;
    for (j, &vj) in v.iter().enumerate() {
        x += 0.5 * (prev + vj) * FINE_DT_S;
        prev = vj;
        if (j + 1) % per == 0 {
            let k = (j + 1) / per;
            let i = o.index + k;
            let t_k = start.t_s + k as f64 * dt_model;
            out.v.push(vj, c1.v_mps[i]);
            out.err.push(vj - case.advisory.at(t_k, x), c1.err_mps[i]);
        }
    }
}

/// A hybrid's forecasts (`hybrid::forecast`) from the LSTM's origins: the backbone with
/// `params` restarted from the recorded state at each origin (at rest since when the recorded
/// history says, as the EDM's forecasts), integrated at [`FINE_DT_S`], its residual pulling
/// towards the LSTM's forecast from the same origin; scored as [`physical`] scores.
pub fn hybrid(
    params: &edm::EdmParams,
    route: &Route,
    case: &TestCase<'_>,
    lstm: &RunForecasts,
    cfg: &hybrid::HybridConfig,
) -> Result<RunForecasts> {
    let dt_model = case.run_1hz.dt_s();
    let horizon = lstm.horizon;
    let mut out = RunForecasts::new(case.id, horizon);
    for (i, &o) in lstm.origins.iter().enumerate() {
        let (start, history) = origin_state(case, o);
        let st = edm::Start {
            state: start,
            rest_since_s: edm::rest_since(&start, &history),
        };
        let learned = &lstm.v.pred[i * horizon..(i + 1) * horizon];
        let (tr, _) = hybrid::forecast(
            route,
            case.advisory,
            params,
            &st,
            learned,
            dt_model,
            FINE_DT_S,
            cfg,
        )?;
        push_fine(&mut out, case, o, &start, &tr.v_mps, dt_model);
    }
    Ok(out)
}

/// Every model's forecasts along one test run: the LSTM's first, then each physical model's
/// from the LSTM's origins (an EDM variant without parameters for the run is left out), and
/// with `hybrid_cfg` each hybrid whose backbone the run has parameters for.
pub fn all_models(
    route: &Route,
    model: &Lstmed,
    case: &TestCase<'_>,
    hybrid_cfg: Option<&hybrid::HybridConfig>,
) -> Result<CaseForecasts> {
    let lstm = lstm(model, case)?;
    let horizon = lstm.horizon;
    let mut by_model = BTreeMap::new();
    for id in ModelId::EDM.into_iter().chain(ModelId::BASELINES) {
        if let Some(p) = id.predictor(case.edm.get(&id).copied()) {
            let f = physical(id, p.as_ref(), route, case, &lstm.origins, horizon)?;
            by_model.insert(id, f);
        }
    }
    if let Some(cfg) = hybrid_cfg {
        for (id, backbone) in ModelId::HYBRID {
            if let Some(p) = case.edm.get(&backbone) {
                by_model.insert(id, hybrid(p, route, case, &lstm, cfg)?);
            }
        }
    }
    by_model.insert(ModelId::LstmEd, lstm);
    Ok(CaseForecasts {
        run_id: case.id.to_owned(),
        by_model,
    })
}

/// Adds the forecasts of each trained-residual hybrid (`hybrid::residual::forecast_trained`)
/// whose backbone the run has parameters for, from the LSTM's origins in `f`: the backbone
/// restarted from the recorded state as in [`hybrid()`], the moving mean of the tracking error
/// starting from the recording's before the origin.
pub fn add_trained(
    route: &Route,
    case: &TestCase<'_>,
    trained: &super::residual::TrainedResiduals,
    f: &mut CaseForecasts,
) -> Result<()> {
    let Some(lstm) = f.by_model.get(&ModelId::LstmEd) else {
        return Ok(());
    };
    let (origins, horizon) = (lstm.origins.clone(), lstm.horizon);
    let c1 = case.run_1hz.channels();
    let dt_model = case.run_1hz.dt_s();
    for (id, backbone) in ModelId::HYBRID_TRAINED {
        let (Some(params), Some((net, _))) = (case.edm.get(&backbone), trained.by_model.get(&id))
        else {
            continue;
        };
        let mut out = RunForecasts::new(case.id, horizon);
        for &o in &origins {
            let (start, history) = origin_state(case, o);
            let st = edm::Start {
                state: start,
                rest_since_s: edm::rest_since(&start, &history),
            };
            let from = o.index.saturating_sub(30);
            let err_mean =
                hybrid::residual::Features::mean_of(&c1.err_mps[from..=o.index], dt_model);
            let (tr, _) = hybrid::residual::forecast_trained(
                net,
                route,
                case.advisory,
                params,
                &st,
                horizon as f64 * dt_model,
                FINE_DT_S,
                err_mean,
            )?;
            push_fine(&mut out, case, o, &start, &tr.v_mps, dt_model);
        }
        f.by_model.insert(id, out);
    }
    Ok(())
}
