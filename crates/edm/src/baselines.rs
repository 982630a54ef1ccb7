//! Predictors behind one trait: the EDM and the baselines every learned model must beat (IDM,
//! constant speed, constant acceleration, perfect follower). Each predicts the speeds of the
//! `steps` samples after a start state, like the EDM's own short-horizon simulation.

use traces::{Advisory, Route};

use crate::engine::{REST_SPEED_MPS, Start};
use crate::law::{EdmLaw, IdmLaw, IdmParams, Law};
use crate::reference::{AdvisoryRef, Lead, Reference};
use crate::simulate::{State, check_state, steps_for, trajectory};
use crate::{EdmError, EdmParams};

/// What a predictor may know about the road ahead.
#[derive(Debug, Clone, Copy)]
pub struct PredictContext<'a> {
    /// The route (limits, stops, light programs).
    pub route: &'a Route,
    /// The advisory shown to the driver.
    pub advisory: &'a Advisory,
    /// A lead vehicle, if any.
    pub lead: Option<&'a Lead>,
    /// The acceleration recorded at the start, m/s², as a learned model reads it: predictors
    /// that extrapolate an acceleration use it when given instead of estimating one from the
    /// history.
    pub start_a_mps2: Option<f64>,
}

/// A speed predictor.
pub trait Predictor: Send + Sync {
    /// Short name for tables and plots.
    fn name(&self) -> &str;

    /// Speeds at `start.t_s + k·dt_s`, `k = 1..=steps` (the start is not included), m/s.
    /// `history` holds recorded states before `start`, oldest first (may be empty).
    fn predict(
        &self,
        ctx: &PredictContext<'_>,
        start: &State,
        history: &[State],
        steps: usize,
        dt_s: f64,
    ) -> Result<Vec<f64>, EdmError>;
}

fn validate_request(start: &State, steps: usize, dt_s: f64) -> Result<(), EdmError> {
    check_state(start)?;
    steps_for(steps as f64 * dt_s, dt_s)?;
    Ok(())
}

/// When the vehicle came to rest: the earliest of the trailing history samples (and the start)
/// below [`REST_SPEED_MPS`]; `None` when the start itself is moving.
pub fn rest_since(start: &State, history: &[State]) -> Option<f64> {
    if start.v_mps > REST_SPEED_MPS {
        return None;
    }
    let mut since = start.t_s;
    for s in history.iter().rev() {
        if s.v_mps > REST_SPEED_MPS {
            break;
        }
        since = s.t_s;
    }
    Some(since)
}

/// Speeds of a driving law restarted from `start` (with the rest time read from `history`).
fn law_speeds<L: Law>(
    law: L,
    ctx: &PredictContext<'_>,
    start: &State,
    history: &[State],
    steps: usize,
    dt_s: f64,
) -> Result<Vec<f64>, EdmError> {
    validate_request(start, steps, dt_s)?;
    let st = Start {
        state: *start,
        rest_since_s: rest_since(start, history),
    };
    let tr = trajectory(
        ctx.route,
        law,
        ctx.advisory,
        ctx.lead,
        &st,
        steps as f64 * dt_s,
        dt_s,
    )?;
    Ok(tr.v_mps)
}

/// The EDM, restarted from the state (see [`crate::simulate_from`]); history only tells how
/// long the vehicle has been at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdmPredictor {
    /// The driver's parameters.
    pub params: EdmParams,
}

impl Predictor for EdmPredictor {
    fn name(&self) -> &str {
        "EDM"
    }

    fn predict(
        &self,
        ctx: &PredictContext<'_>,
        start: &State,
        history: &[State],
        steps: usize,
        dt_s: f64,
    ) -> Result<Vec<f64>, EdmError> {
        law_speeds(EdmLaw::new(&self.params), ctx, start, history, steps, dt_s)
    }
}

/// The Intelligent Driver Model with desired speed v0 = the advisory; red lights and stop
/// signs are standing virtual vehicles at the stop line (stop signs: dwell 2 s, then go).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IdmPredictor {
    /// IDM parameters (default: Treiber et al. 2000).
    pub params: IdmParams,
}

impl Predictor for IdmPredictor {
    fn name(&self) -> &str {
        "IDM"
    }

    fn predict(
        &self,
        ctx: &PredictContext<'_>,
        start: &State,
        history: &[State],
        steps: usize,
        dt_s: f64,
    ) -> Result<Vec<f64>, EdmError> {
        law_speeds(IdmLaw::new(&self.params), ctx, start, history, steps, dt_s)
    }
}

/// Keeps the start speed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConstantSpeed;

impl Predictor for ConstantSpeed {
    fn name(&self) -> &str {
        "constant speed"
    }

    fn predict(
        &self,
        _ctx: &PredictContext<'_>,
        start: &State,
        _history: &[State],
        steps: usize,
        dt_s: f64,
    ) -> Result<Vec<f64>, EdmError> {
        validate_request(start, steps, dt_s)?;
        Ok(vec![start.v_mps; steps])
    }
}

/// Keeps the acceleration at the start: the recorded one when the context gives it
/// ([`PredictContext::start_a_mps2`]), else the difference quotient from the oldest history
/// sample within `window_s` before the start to the start (0 without history); the speed is
/// clamped at 0 and stays there once reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantAcceleration {
    /// How far back the acceleration is measured, s (default 1 s).
    pub window_s: f64,
}

impl Default for ConstantAcceleration {
    fn default() -> Self {
        Self { window_s: 1.0 }
    }
}

impl ConstantAcceleration {
    /// The acceleration this predictor extrapolates, m/s².
    pub fn acceleration(&self, start: &State, history: &[State]) -> f64 {
        let from = history
            .iter()
            .filter(|s| s.t_s < start.t_s && start.t_s - s.t_s <= self.window_s + 1e-9)
            .find(|s| s.t_s.is_finite() && s.v_mps.is_finite());
        match from {
            Some(s) => (start.v_mps - s.v_mps) / (start.t_s - s.t_s),
            None => 0.0,
        }
    }
}

impl Predictor for ConstantAcceleration {
    fn name(&self) -> &str {
        "constant acceleration"
    }

    fn predict(
        &self,
        ctx: &PredictContext<'_>,
        start: &State,
        history: &[State],
        steps: usize,
        dt_s: f64,
    ) -> Result<Vec<f64>, EdmError> {
        validate_request(start, steps, dt_s)?;
        let a = match ctx.start_a_mps2 {
            Some(a) if a.is_finite() => a,
            Some(a) => {
                return Err(EdmError::Option {
                    field: "start_a_mps2",
                    value: a,
                    reason: "start acceleration must be finite",
                });
            }
            None => self.acceleration(start, history),
        };
        Ok((1..=steps)
            .map(|k| (start.v_mps + a * k as f64 * dt_s).max(0.0))
            .collect())
    }
}

/// Drives exactly at the advisory: `x_{k+1} = x_k + dt·v_k` (starting from the recorded speed)
/// and `v_{k+1} = v_ref(t_{k+1}, x_{k+1})`, so its tracking error is zero at every predicted
/// sample. Under a position advisory it stays put wherever the advisory is 0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PerfectFollower;

impl PerfectFollower {
    /// Predicted positions and speeds (`steps` samples after the start).
    pub fn trajectory(
        ctx: &PredictContext<'_>,
        start: &State,
        steps: usize,
        dt_s: f64,
    ) -> Result<(Vec<f64>, Vec<f64>), EdmError> {
        validate_request(start, steps, dt_s)?;
        let mut r = AdvisoryRef::new(ctx.advisory);
        let (mut x, mut v) = (start.x_m, start.v_mps);
        let mut xs = Vec::with_capacity(steps);
        let mut vs = Vec::with_capacity(steps);
        for k in 1..=steps {
            x += dt_s * v;
            v = r.at(start.t_s + k as f64 * dt_s, x);
            xs.push(x);
            vs.push(v);
        }
        Ok((xs, vs))
    }
}

impl Predictor for PerfectFollower {
    fn name(&self) -> &str {
        "perfect follower"
    }

    fn predict(
        &self,
        ctx: &PredictContext<'_>,
        start: &State,
        _history: &[State],
        steps: usize,
        dt_s: f64,
    ) -> Result<Vec<f64>, EdmError> {
        Ok(Self::trajectory(ctx, start, steps, dt_s)?.1)
    }
}
