//! Using the model along runs: rolling forecasts from a recorded history, and closed-loop
//! rollouts in which the model drives a route on its own predictions.
//!
//! Both compute the model's features as its window spec says (`WindowSpec::features`,
//! `AccelInput::value`), so the acceleration input is the definition the model was trained
//! with — exactly so in a rollout for `AccelInput::BackwardDifference`, only approximately for
//! `AccelInput::Recorded` (see [`rollout`]).

use traces::learn::{FeatureRow, N_KNOWN, N_OUTPUTS, WindowSet, WindowSpec};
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
    check_step_s(model.config().sample_step_s(), dt_s)
}

fn check_step_s(m: f64, dt_s: f64) -> Result<()> {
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
/// the horizon — the windows `WindowSet::build` would cut with stride 1, with the features of
/// the model's spec (`WindowSpec::features`: its distance cap, acceleration input and, for a
/// model with the SPaT input, the countdown of the lights of `route`, the run's route; other
/// models read no route). A run shorter than one window gives none.
pub fn rolling_forecast(model: &Lstmed, run: &Run, route: Option<&Route>) -> Result<Vec<Forecast>> {
    check_step(model, run.dt_s())?;
    let (h, p) = (model.spec().history, model.spec().horizon);
    let set = every_window(model, run, route)?;
    if set.is_empty() {
        return Ok(Vec::new());
    }
    let y = model.predict_batch(&set.x, &set.known, set.len())?;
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

/// Every window of `run` the model's spec cuts with stride 1, raw (unscaled), in start order:
/// what [`rolling_forecast`] and `rolling_intervals` forecast.
pub(crate) fn every_window(model: &Lstmed, run: &Run, route: Option<&Route>) -> Result<WindowSet> {
    let spec = WindowSpec {
        stride: 1,
        ..*model.spec()
    };
    Ok(WindowSet::build(&[run], route, spec)?)
}

/// The history a rollout starts from.
#[derive(Debug, Clone, Copy)]
pub enum SeedHistory<'a> {
    /// The first `history` samples of a recorded run (time, position, speed, acceleration);
    /// advisory, limit, light and error are recomputed from the rollout's route and advisory.
    /// The acceleration input follows the model's spec: the recorded channel for
    /// `AccelInput::Recorded`, the backward difference of the recorded speeds (0 at the first
    /// sample) for `AccelInput::BackwardDifference` — what training computed from that run.
    Recorded(&'a Run),
    /// Standing at `x = 0` for `history` samples from `t = 0`.
    Standstill,
}

/// Accumulates samples and their features.
struct Trace {
    ch: Channels,
    feats: Vec<FeatureRow>,
    spec: WindowSpec,
}

impl Trace {
    /// Appends a sample with acceleration channel `a`. Its acceleration input is the spec's
    /// ([`AccelInput::value`]) of this sample and the previous one pushed, as
    /// `WindowSpec::features` would compute it on the finished run; with
    /// `AccelInput::Recorded` that is `a` itself.
    fn push(&mut self, route: &Route, advisory: &Advisory, t: f64, x: f64, v: f64, a: f64) {
        let v_ref = advisory.at(t, x);
        let light = route.light_state_ahead(x, t);
        let (d, phase) = (light.map(|l| l.0), light.map_or(Phase::None, |l| l.1.phase));
        let err = v - v_ref;
        let prev = self
            .ch
            .t_s
            .last()
            .copied()
            .zip(self.ch.v_mps.last().copied());
        let a_in = self.spec.accel.value(prev, t, v, a);
        self.ch.t_s.push(t);
        self.ch.x_m.push(x);
        self.ch.v_mps.push(v);
        self.ch.a_mps2.push(a);
        self.ch.v_ref_mps.push(v_ref);
        self.ch.v_limit_mps.push(route.speed_limit_at(x));
        self.ch.d_tl_m.push(d);
        self.ch.tl_phase.push(phase);
        self.ch.err_mps.push(err);
        self.feats.push(
            self.spec
                .row(v, a_in, d, v_ref, phase, err, light.map(|l| l.1)),
        );
    }
}

/// Closed-loop rollout: the model drives `route` under `advisory`, starting from `seed`, one
/// step of `dt_s` (the model's sample step) at a time, for at most `max_duration_s` after the
/// seed or until it reaches the route's end (the last sample is then placed at the end).
///
/// Each step forecasts the horizon from the last `history` samples and keeps only the first
/// predicted speed, clamped at 0. Position integrates speed (trapezoidal), the acceleration
/// channel of the run is the backward difference of speed over `dt_s`, the light and limit
/// come from the route at the new position and time, the advisory from `advisory`, and the
/// error is `v − v_ref` — computed, not taken from the model's error head, so the run
/// satisfies the trace invariant exactly. The known channels of the horizon, when the model
/// reads them, are taken at the times ahead and at positions extrapolated with the current
/// speed.
///
/// The acceleration *input* follows the model's spec (`WindowSpec::accel`):
///
/// * `AccelInput::BackwardDifference`: `(v[i] − v[i−1]) / (t[i] − t[i−1])` of the rollout's
///   own samples, 0 at the first seed sample — the seed's from its recorded speeds, every
///   rolled step's from the model's speeds. The model reads exactly what training computed
///   for the same speeds: the features of every window it is fed equal `spec.features` of the
///   returned run.
/// * `AccelInput::Recorded`: the seed's recorded acceleration, then the acceleration channel
///   above. The model was trained on the recorded channel (with the vehicle's pedal lag),
///   which predicted speeds cannot reproduce, so this is only an approximation: in closed loop
///   the model reads another definition of its acceleration input than in training.
pub fn rollout(
    model: &Lstmed,
    route: &Route,
    advisory: &Advisory,
    seed: SeedHistory<'_>,
    dt_s: f64,
    max_duration_s: f64,
) -> Result<Run> {
    Ok(rollout_counted(model, route, advisory, seed, dt_s, max_duration_s)?.run)
}

/// A rollout and how often the model's own output had to be clamped.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// The drive.
    pub run: Run,
    /// Steps whose predicted speed was negative and set to 0.
    pub clamped_steps: usize,
}

/// [`rollout`], also counting the steps at which the predicted speed was clamped at 0 (a
/// physical check counts them as violations: the clamp hides what the model said).
pub fn rollout_counted(
    model: &Lstmed,
    route: &Route,
    advisory: &Advisory,
    seed: SeedHistory<'_>,
    dt_s: f64,
    max_duration_s: f64,
) -> Result<Rollout> {
    drive(
        model.spec(),
        model.config().sample_step_s(),
        model.config().decoder_known(),
        Scene {
            route,
            advisory,
            seed,
        },
        dt_s,
        max_duration_s,
        |window, known| Ok(f64::from(model.predict(window, known)?[0][0])),
    )
}

/// One drive of a batch for [`rollout_many`]: an advisory and where the drive starts.
#[derive(Debug, Clone, Copy)]
pub struct RolloutJob<'a> {
    /// The advisory shown.
    pub advisory: &'a Advisory,
    /// The seed history.
    pub seed: SeedHistory<'a>,
}

/// Many closed-loop rollouts of one model on one route, in parallel over the current rayon
/// pool (each as [`rollout_counted`]; results in the order of `jobs`, each drive's own error
/// in its place). The driver simulator of an advisory search: many advisories, or many
/// starts, in one call.
pub fn rollout_many(
    model: &Lstmed,
    route: &Route,
    jobs: &[RolloutJob<'_>],
    dt_s: f64,
    max_duration_s: f64,
) -> Vec<Result<Rollout>> {
    use rayon::prelude::*;
    jobs.par_iter()
        .map(|j| rollout_counted(model, route, j.advisory, j.seed, dt_s, max_duration_s))
        .collect()
}

/// Where a rollout drives: the route, the advisory and the seed history.
struct Scene<'a> {
    route: &'a Route,
    advisory: &'a Advisory,
    seed: SeedHistory<'a>,
}

/// The rollout's loop for any predictor of the next speed from a raw window `[history, inputs]` (the spec's `n_inputs`)
/// and the horizon's known channels (empty unless `decoder_known`): [`rollout`] passes the
/// model; a test passes a stub that replays a recorded run, to compare the features the loop
/// computes with those training computes.
fn drive(
    spec: &WindowSpec,
    model_step_s: f64,
    decoder_known: bool,
    scene: Scene<'_>,
    dt_s: f64,
    max_duration_s: f64,
    mut predict: impl FnMut(&[f32], &[f32]) -> Result<f64>,
) -> Result<Rollout> {
    let Scene {
        route,
        advisory,
        seed,
    } = scene;
    check_step_s(model_step_s, dt_s)?;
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
    let (h, p) = (spec.history, spec.horizon);
    let steps = (max_duration_s / dt_s + 1e-9).floor() as usize;
    let mut tr = Trace {
        ch: Channels::with_capacity(h + steps),
        feats: Vec::with_capacity(h + steps),
        spec: *spec,
    };
    let (run_id, t0) = match seed {
        SeedHistory::Recorded(run) => {
            check_step_s(model_step_s, run.dt_s())?;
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
    let mut clamped_steps = 0;
    let ni = spec.n_inputs();
    let mut window = vec![0.0f32; h * ni];
    let mut known = vec![0.0f32; if decoder_known { p * N_KNOWN } else { 0 }];
    for step in 0..steps {
        let n = tr.feats.len();
        let (t, x, v) = (tr.ch.t_s[n - 1], tr.ch.x_m[n - 1], tr.ch.v_mps[n - 1]);
        if x >= length {
            break;
        }
        for (dst, src) in window.chunks_exact_mut(ni).zip(&tr.feats[n - h..]) {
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
        let said = predict(&window, &known)?;
        if said < 0.0 {
            clamped_steps += 1;
        }
        let v_new = said.max(0.0);
        let t_new = t0 + (h + step) as f64 * dt_s;
        let mut x_new = x + 0.5 * (v + v_new) * dt_s;
        if x_new >= length {
            x_new = length;
        }
        tr.push(route, advisory, t_new, x_new, v_new, (v_new - v) / dt_s);
    }
    let rules = RunRules::DEFAULT.without_min_duration();
    Ok(Rollout {
        run: Run::new(run_id, "lstmed", tr.ch, &rules)?,
        clamped_steps,
    })
}

#[cfg(test)]
mod tests {
    //! The rollout's loop fed by a "perfect" predictor that replays a recorded run: the
    //! features the loop computes must be what training computes from that run.

    use traces::learn::{F_A, F_V, WindowSpec};
    use traces::{AdvisoryBasis, RouteSpec, ZoneSpec};

    use super::*;
    use traces::learn::AccelInput;

    const H: usize = 4;

    /// 1 Hz from t = 0, speeds rising and falling; the recorded acceleration lags the speed
    /// by one sample (the forward difference), as a pedal would, so it is not the backward
    /// difference.
    fn recorded_run() -> Run {
        let v = [0.0, 1.0, 2.5, 4.0, 5.0, 5.5, 5.0, 3.5, 2.0, 1.5, 1.5, 2.0];
        let n = v.len();
        let mut c = Channels::with_capacity(n);
        let mut x = 0.0;
        for i in 0..n {
            let next = v[(i + 1).min(n - 1)];
            c.t_s.push(i as f64);
            c.x_m.push(x);
            c.v_mps.push(v[i]);
            c.a_mps2.push(next - v[i]);
            c.v_ref_mps.push(4.0);
            c.v_limit_mps.push(20.0);
            c.d_tl_m.push(None);
            c.tl_phase.push(Phase::None);
            c.err_mps.push(v[i] - 4.0);
            x += 0.5 * (v[i] + next);
        }
        let rules = RunRules::DEFAULT.without_min_duration();
        Run::new("rec", "d", c, &rules).unwrap()
    }

    /// Replays `run` through the rollout's loop: every step "predicts" the recorded next
    /// speed. Returns the rolled run and every window the loop fed its predictor.
    /// 10 km at 20 m/s, no stops, and a 4 m/s time advisory.
    fn open_road() -> (Route, Advisory) {
        let route = RouteSpec {
            name: "open".into(),
            length_m: 10_000.0,
            zones: vec![ZoneSpec {
                start_m: 0.0,
                end_m: 10_000.0,
                limit_mps: Some(20.0),
                limit_mph: None,
            }],
            stop_signs: vec![],
            signals: vec![],
        }
        .check()
        .unwrap();
        let advisory =
            Advisory::new(AdvisoryBasis::Time, vec![0.0, 100.0], vec![4.0, 4.0]).unwrap();
        (route, advisory)
    }

    fn replay(run: &Run, spec: &WindowSpec) -> (Run, Vec<Vec<f32>>) {
        let (route, advisory) = open_road();
        let v = run.channels().v_mps.clone();
        let mut windows = Vec::new();
        let rolled = drive(
            spec,
            1.0,
            false,
            Scene {
                route: &route,
                advisory: &advisory,
                seed: SeedHistory::Recorded(run),
            },
            1.0,
            (run.len() - H) as f64,
            |w, _| {
                windows.push(w.to_vec());
                Ok(v[H + windows.len() - 1])
            },
        )
        .unwrap()
        .run;
        (rolled, windows)
    }

    fn column(w: &[f32], k: usize) -> Vec<f32> {
        w.chunks_exact(traces::learn::N_INPUTS)
            .map(|r| r[k])
            .collect()
    }

    #[test]
    fn negative_predictions_are_clamped_and_counted() {
        let run = recorded_run();
        let spec = WindowSpec::new(H, 2, 1, 500.0).unwrap();
        let (route, advisory) = open_road();
        // Three steps: −1 (clamped), 2, −0.5 (clamped).
        let said = [-1.0, 2.0, -0.5];
        let mut k = 0;
        let out = drive(
            &spec,
            1.0,
            false,
            Scene {
                route: &route,
                advisory: &advisory,
                seed: SeedHistory::Recorded(&run),
            },
            1.0,
            3.0,
            |_, _| {
                k += 1;
                Ok(said[k - 1])
            },
        )
        .unwrap();
        assert_eq!(out.clamped_steps, 2);
        assert_eq!(&out.run.channels().v_mps[H..], [0.0, 2.0, 0.0]);
    }

    #[test]
    fn backward_difference_rollout_feeds_exactly_the_training_features() {
        let run = recorded_run();
        let spec = WindowSpec::new(H, 2, 1, 500.0)
            .unwrap()
            .with_accel(AccelInput::BackwardDifference);
        let (rolled, windows) = replay(&run, &spec);
        assert_eq!(rolled.channels().v_mps, run.channels().v_mps);
        assert_eq!(windows.len(), run.len() - H);
        let trained = spec.features(&run, None).unwrap();
        let own = spec.features(&rolled, None).unwrap();
        for (s, w) in windows.iter().enumerate() {
            let rows = &trained[s..s + H];
            for k in [F_V, F_A] {
                let want: Vec<f32> = rows.iter().map(|r| r[k] as f32).collect();
                assert_eq!(column(w, k), want, "window {s}, feature {k}");
            }
            // Every feature of the window is the rolled run's own, as training would cut it.
            let want: Vec<f32> = own[s..s + H]
                .iter()
                .flat_map(|r| &r[..traces::learn::N_INPUTS])
                .map(|&v| v as f32)
                .collect();
            assert_eq!(w, &want, "window {s}");
        }
        // By hand: the seed starts at rest with 0, then (v[i] − v[i−1]) / 1 s.
        assert_eq!(column(&windows[0], F_A), [0.0, 1.0, 1.5, 1.5]);
        assert_eq!(column(&windows[4], F_A), [1.0, 0.5, -0.5, -1.5]);
    }

    #[test]
    fn recorded_rollout_keeps_the_seed_and_then_reads_another_definition() {
        let run = recorded_run();
        let spec = WindowSpec::new(H, 2, 1, 500.0).unwrap();
        assert_eq!(spec.accel, AccelInput::Recorded);
        let (rolled, windows) = replay(&run, &spec);
        let rec = &run.channels().a_mps2;
        // The seed reads the recorded channel, as training did.
        let seed: Vec<f32> = rec[..H].iter().map(|&a| a as f32).collect();
        assert_eq!(column(&windows[0], F_A), seed);
        // Rolled samples read the backward difference, not the recorded (lagging) channel:
        // with the same speeds, the input differs from training's. This is the inconsistency
        // `AccelInput::BackwardDifference` removes.
        let last = windows.last().unwrap();
        let a = column(last, F_A);
        let n = run.len() - 1;
        let trained: Vec<f32> = rec[n - H..n].iter().map(|&a| a as f32).collect();
        assert_eq!(a, [-1.5, -1.5, -0.5, 0.0]);
        assert_eq!(trained, [-1.5, -0.5, 0.0, 0.5]);
        // The rolled run's channel is what was fed, so its own features still match.
        let own = spec.features(&rolled, None).unwrap();
        let want: Vec<f32> = own[n - H..n]
            .iter()
            .flat_map(|r| &r[..traces::learn::N_INPUTS])
            .map(|&v| v as f32)
            .collect();
        assert_eq!(last, &want);
    }
}
