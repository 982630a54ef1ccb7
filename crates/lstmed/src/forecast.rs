//! Using the model along runs: rolling forecasts from a recorded history, and closed-loop
//! rollouts in which the model drives a route on its own predictions.

use traces::learn::{KNOWN_FEATURES, N_INPUTS, N_KNOWN, N_OUTPUTS, feature_row, features};
use traces::{Advisory, Channels, Phase, Route, Run, RunRules};

use crate::{Lstmed, LstmedError, Result};

/// Relative tolerance between a run's step and the model's.
const STEP_TOLERANCE: f64 = 0.01;
/// Longest rollout, in steps (about 116 days at 1 Hz).
const MAX_ROLLOUT_STEPS: usize = 10_000_000;

/// One forecast of a rolling evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Forecast {
    /// Sample index of the first history sample (as `WindowOrigin::start`); horizon step `k`
    /// predicts sample `start + history + k`.
    pub start: usize,
    /// Time of the last history sample, when the forecast is issued, s.
    pub t_s: f64,
    /// Predicted (speed m/s, tracking error m/s) per horizon step.
    pub steps: Vec<[f64; N_OUTPUTS]>,
}

fn check_step(model: &Lstmed, dt_s: f64) -> Result<()> {
    let m = model.config().sample_step_s();
    if (dt_s - m).abs() > STEP_TOLERANCE * m {
        return Err(LstmedError::StepMismatch {
            expected_s: m,
            found_s: dt_s,
        });
    }
    Ok(())
}

/// Forecasts at every sample of `run` (already at the model's rate) whose history and horizon
/// both lie inside the run, from the recorded history and the recorded advisory and phase of
/// the horizon — the windows `WindowSet::build` would cut with stride 1. A run shorter than one
/// window gives none.
pub fn rolling_forecast(model: &Lstmed, run: &Run) -> Result<Vec<Forecast>> {
    check_step(model, run.dt_s())?;
    let spec = model.spec();
    let (h, p) = (spec.history, spec.horizon);
    let f = features(run, spec.d_tl_cap_m);
    if f.len() < h + p {
        return Ok(Vec::new());
    }
    let n = f.len() - (h + p) + 1;
    let mut x = Vec::with_capacity(n * h * N_INPUTS);
    let mut known = Vec::with_capacity(n * p * N_KNOWN);
    for s in 0..n {
        x.extend(f[s..s + h].iter().flat_map(|r| r.iter().map(|&v| v as f32)));
        known.extend(
            f[s + h..s + h + p]
                .iter()
                .flat_map(|r| KNOWN_FEATURES.iter().map(|&k| r[k] as f32)),
        );
    }
    let y = model.predict_batch(&x, &known, n)?;
    let t = &run.channels().t_s;
    Ok(y.chunks_exact(p * N_OUTPUTS)
        .enumerate()
        .map(|(s, w)| Forecast {
            start: s,
            t_s: t[s + h - 1],
            steps: w
                .chunks_exact(N_OUTPUTS)
                .map(|r| [f64::from(r[0]), f64::from(r[1])])
                .collect(),
        })
        .collect())
}

/// The history a rollout starts from.
#[derive(Debug, Clone, Copy)]
pub enum SeedHistory<'a> {
    /// The first `history` samples of a recorded run (time, position, speed, acceleration);
    /// advisory, limit, light and error are recomputed from the rollout's route and advisory.
    Recorded(&'a Run),
    /// Standing at `x = 0` for `history` samples from `t = 0`.
    Standstill,
}

/// Accumulates samples and their features.
struct Trace {
    ch: Channels,
    feats: Vec<[f64; N_INPUTS]>,
    d_cap: f64,
}

impl Trace {
    fn push(&mut self, route: &Route, advisory: &Advisory, t: f64, x: f64, v: f64, a: f64) {
        let v_ref = advisory.at(t, x);
        let (d, phase) = route.light_ahead(x, t);
        let err = v - v_ref;
        self.ch.t_s.push(t);
        self.ch.x_m.push(x);
        self.ch.v_mps.push(v);
        self.ch.a_mps2.push(a);
        self.ch.v_ref_mps.push(v_ref);
        self.ch.v_limit_mps.push(route.speed_limit_at(x));
        self.ch.d_tl_m.push(d);
        self.ch.tl_phase.push(phase);
        self.ch.err_mps.push(err);
        self.feats
            .push(feature_row(v, a, d, v_ref, phase, err, self.d_cap));
    }
}

/// Closed-loop rollout: the model drives `route` under `advisory`, starting from `seed`, one
/// step of `dt_s` (the model's sample step) at a time, for at most `max_duration_s` after the
/// seed or until it reaches the route's end (the last sample is then placed at the end).
///
/// Each step forecasts the horizon from the last `history` samples and keeps only the first
/// predicted speed, clamped at 0. Position integrates speed (trapezoidal), acceleration is the
/// backward difference of speed, the light and limit come from the route at the new position
/// and time, the advisory from `advisory`, and the error is `v − v_ref` — computed, not taken
/// from the model's error head, so the run satisfies the trace invariant exactly. The known
/// channels of the horizon, when the model reads them, are taken at the times ahead and at
/// positions extrapolated with the current speed.
pub fn rollout(
    model: &Lstmed,
    route: &Route,
    advisory: &Advisory,
    seed: SeedHistory<'_>,
    dt_s: f64,
    max_duration_s: f64,
) -> Result<Run> {
    check_step(model, dt_s)?;
    if !(max_duration_s.is_finite() && max_duration_s > 0.0) {
        return Err(LstmedError::Data(format!(
            "max_duration_s {max_duration_s} must be finite and > 0"
        )));
    }
    if max_duration_s / dt_s > MAX_ROLLOUT_STEPS as f64 {
        return Err(LstmedError::Data(format!(
            "max_duration_s {max_duration_s} is more than {MAX_ROLLOUT_STEPS} steps of {dt_s} s"
        )));
    }
    let spec = model.spec();
    let (h, p) = (spec.history, spec.horizon);
    let steps = (max_duration_s / dt_s + 1e-9).floor() as usize;
    let mut tr = Trace {
        ch: Channels::with_capacity(h + steps),
        feats: Vec::with_capacity(h + steps),
        d_cap: spec.d_tl_cap_m,
    };
    let (run_id, t0) = match seed {
        SeedHistory::Recorded(run) => {
            check_step(model, run.dt_s())?;
            if run.len() < h {
                return Err(LstmedError::Data(format!(
                    "seed run {} has {} samples, the model's history is {h}",
                    run.run_id(),
                    run.len()
                )));
            }
            let c = run.channels();
            for i in 0..h {
                let t = c.t_s[0] + i as f64 * dt_s;
                tr.push(route, advisory, t, c.x_m[i], c.v_mps[i], c.a_mps2[i]);
            }
            (format!("rollout-{}", run.run_id()), c.t_s[0])
        }
        SeedHistory::Standstill => {
            for i in 0..h {
                tr.push(route, advisory, i as f64 * dt_s, 0.0, 0.0, 0.0);
            }
            ("rollout-standstill".to_owned(), 0.0)
        }
    };
    let length = route.length_m();
    let mut window = vec![0.0f32; h * N_INPUTS];
    let mut known = vec![
        0.0f32;
        if model.config().decoder_known() {
            p * N_KNOWN
        } else {
            0
        }
    ];
    for step in 0..steps {
        let n = tr.feats.len();
        let (t, x, v) = (tr.ch.t_s[n - 1], tr.ch.x_m[n - 1], tr.ch.v_mps[n - 1]);
        if x >= length {
            break;
        }
        for (dst, src) in window.chunks_exact_mut(N_INPUTS).zip(&tr.feats[n - h..]) {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = *s as f32;
            }
        }
        for (k, kn) in known.chunks_exact_mut(N_KNOWN).enumerate() {
            let tk = t + (k + 1) as f64 * dt_s;
            let xk = x + v * (k + 1) as f64 * dt_s;
            let (_, phase): (_, Phase) = route.light_ahead(xk, tk);
            // In `KNOWN_FEATURES` order: advisory, phase code.
            kn[0] = advisory.at(tk, xk) as f32;
            kn[1] = f32::from(phase.code());
        }
        let pred = model.predict(&window, &known)?;
        let v_new = f64::from(pred[0][0]).max(0.0);
        let t_new = t0 + (h + step) as f64 * dt_s;
        let mut x_new = x + 0.5 * (v + v_new) * dt_s;
        if x_new >= length {
            x_new = length;
        }
        tr.push(route, advisory, t_new, x_new, v_new, (v_new - v) / dt_s);
    }
    let rules = RunRules {
        min_duration_s: 0.0,
        ..RunRules::default()
    };
    Ok(Run::new(run_id, "lstmed", tr.ch, &rules)?)
}
