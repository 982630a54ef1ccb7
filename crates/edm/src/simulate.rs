//! The simulation API: a whole run into the `traces` types, a short trajectory from any state,
//! and rebuilding a run's displayed advisory.

use traces::{
    Advisory, AdvisoryBasis, Channels, Route, RouteCursor, Run, RunBuilder, RunRules, Sample,
};

use crate::engine::{Engine, Sink, Start};
use crate::law::{EdmLaw, Law};
use crate::reference::{AdvisoryRef, Lead, Reference, slopes};
use crate::{EdmError, EdmParams};

/// Most steps one simulation may take (guards against a horizon/step that would exhaust
/// memory).
pub const MAX_STEPS: usize = 100_000_000;

/// A vehicle's longitudinal state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Time, s.
    pub t_s: f64,
    /// Position along the route, m.
    pub x_m: f64,
    /// Speed, m/s.
    pub v_mps: f64,
}

/// Options of [`simulate_run`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Step, s (the run's sample step; default 0.1 s = 10 Hz).
    pub dt_s: f64,
    /// Start state (default at rest at x = 0, t = 0).
    pub initial: State,
    /// The run ends at the route's end or after this long, s (default 3600).
    pub max_duration_s: f64,
    /// Run id written into the run (default `edm`).
    pub run_id: String,
    /// Driver id written into the run (default `edm`).
    pub driver_id: String,
    /// What the produced run must satisfy (default [`SimOptions::SIM_RULES`]: the
    /// [`RunRules::default`] checks without its 60 s minimum, which is a rule for learning
    /// windows and not for drives; a short route is a valid drive).
    pub rules: RunRules,
    /// A lead vehicle to follow, if any.
    pub lead: Option<Lead>,
}

impl SimOptions {
    /// The rules a simulated run is checked against by default.
    pub const SIM_RULES: RunRules = RunRules::DEFAULT.without_min_duration();
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            dt_s: 0.1,
            initial: State::default(),
            max_duration_s: 3600.0,
            run_id: "edm".to_owned(),
            driver_id: "edm".to_owned(),
            rules: Self::SIM_RULES,
            lead: None,
        }
    }
}

/// A simulated trajectory: one entry per step after the start state (which is not included),
/// at `t_start + k·dt`, `k = 1..=steps`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Position, m.
    pub x_m: Vec<f64>,
    /// Speed, m/s.
    pub v_mps: Vec<f64>,
    /// Model acceleration at each sample, m/s².
    pub a_mps2: Vec<f64>,
}

impl Trajectory {
    fn with_capacity(n: usize) -> Self {
        Self {
            t_s: Vec::with_capacity(n),
            x_m: Vec::with_capacity(n),
            v_mps: Vec::with_capacity(n),
            a_mps2: Vec::with_capacity(n),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

pub(crate) fn check_dt(dt_s: f64) -> Result<(), EdmError> {
    if dt_s.is_finite() && dt_s > 0.0 && dt_s <= 10.0 {
        Ok(())
    } else {
        Err(EdmError::Option {
            field: "dt_s",
            value: dt_s,
            reason: "must be finite, > 0 and ≤ 10 s",
        })
    }
}

pub(crate) fn check_state(s: &State) -> Result<(), EdmError> {
    for (field, value) in [("t_s", s.t_s), ("x_m", s.x_m), ("v_mps", s.v_mps)] {
        if !value.is_finite() {
            return Err(EdmError::Option {
                field,
                value,
                reason: "start state must be finite",
            });
        }
    }
    if s.v_mps < 0.0 {
        return Err(EdmError::Option {
            field: "v_mps",
            value: s.v_mps,
            reason: "start speed must be ≥ 0",
        });
    }
    Ok(())
}

pub(crate) fn steps_for(horizon_s: f64, dt_s: f64) -> Result<usize, EdmError> {
    check_dt(dt_s)?;
    if !(horizon_s.is_finite() && horizon_s >= 0.0) {
        return Err(EdmError::Option {
            field: "horizon_s",
            value: horizon_s,
            reason: "must be finite and ≥ 0",
        });
    }
    let steps = (horizon_s / dt_s).round();
    if steps > MAX_STEPS as f64 {
        return Err(EdmError::Option {
            field: "horizon_s",
            value: horizon_s,
            reason: "horizon / dt exceeds the step limit",
        });
    }
    // Finite, ≥ 0 and ≤ MAX_STEPS, so the cast is exact.
    Ok(steps as usize)
}

/// Builds a whole run until the route's end or the time budget: every channel, the route's
/// and the validation in the same pass as the integration (whose latency-bound arithmetic
/// leaves room for them).
pub(crate) struct RunSink<'a> {
    pub(crate) run: RunBuilder,
    pub(crate) route: RouteCursor<'a>,
    pub(crate) t0: f64,
    pub(crate) end_x: f64,
    pub(crate) max_duration_s: f64,
}

impl Sink for RunSink<'_> {
    #[inline(always)]
    fn sample(&mut self, _k: usize, t: f64, x: f64, v: f64, a: f64, v_ref: f64) -> bool {
        let (d_tl_m, tl_phase) = self.route.light_ahead(x, t);
        self.run.push(Sample {
            t_s: t,
            x_m: x,
            v_mps: v,
            a_mps2: a,
            v_ref_mps: v_ref,
            v_limit_mps: self.route.speed_limit_at(x),
            d_tl_m,
            tl_phase,
            err_mps: v - v_ref,
        });
        x < self.end_x && t - self.t0 < self.max_duration_s
    }
}

/// Collects the `(x, v)` of a whole run until the route's end or the time budget.
pub(crate) struct PathSink {
    /// Positions, m.
    pub x_m: Vec<f64>,
    /// Speeds, m/s.
    pub v_mps: Vec<f64>,
    /// Time of the last sample, s.
    pub t_end_s: f64,
    end_x: f64,
    max_duration_s: f64,
}

impl Sink for PathSink {
    #[inline(always)]
    fn sample(&mut self, _k: usize, t: f64, x: f64, v: f64, _a: f64, _v_ref: f64) -> bool {
        self.x_m.push(x);
        self.v_mps.push(v);
        self.t_end_s = t;
        x < self.end_x && t < self.max_duration_s
    }
}

/// Room to reserve up front: the samples a whole run at an average of 8 m/s would take, capped
/// by the time budget and at a million (about 80 MB of channels; longer runs grow as needed, so
/// a long route at a tiny step does not reserve gigabytes before the first step).
pub(crate) fn capacity(route: &Route, dt_s: f64, max_duration_s: f64) -> usize {
    let guess = (route.length_m() / 8.0 / dt_s).min(max_duration_s / dt_s) as usize + 2;
    guess.min(1_000_000)
}

/// Collects `steps` samples after the start.
pub(crate) struct TrajSink {
    pub(crate) traj: Trajectory,
    steps: usize,
}

impl TrajSink {
    pub(crate) fn new(steps: usize) -> Self {
        Self {
            traj: Trajectory::with_capacity(steps.min(1_000_000)),
            steps,
        }
    }
}

impl Sink for TrajSink {
    fn sample(&mut self, k: usize, t: f64, x: f64, v: f64, a: f64, _v_ref: f64) -> bool {
        if k > 0 {
            self.traj.t_s.push(t);
            self.traj.x_m.push(x);
            self.traj.v_mps.push(v);
            self.traj.a_mps2.push(a);
        }
        k < self.steps
    }
}

/// Runs any law/reference pair from rest at x = 0, t = 0 over a whole route, collecting its
/// positions and speeds.
pub(crate) fn run_path<L: Law, R: Reference>(
    route: &Route,
    law: L,
    reference: R,
    dt_s: f64,
    max_duration_s: f64,
) -> PathSink {
    let (mut eng, v0) = Engine::new(route, law, reference, None, &State::default().into());
    let n = capacity(route, dt_s, max_duration_s);
    let mut sink = PathSink {
        x_m: Vec::with_capacity(n),
        v_mps: Vec::with_capacity(n),
        t_end_s: 0.0,
        end_x: route.length_m(),
        max_duration_s,
    };
    eng.run(0.0, 0.0, v0, dt_s, &mut sink);
    sink
}

/// Simulates a whole run: from `opts.initial` (default at rest at x = 0) at step `opts.dt_s`
/// until the vehicle reaches the route's end (the first sample at or past it is the last) or
/// `opts.max_duration_s` has passed. Every channel is filled: acceleration is the model's
/// command at each sample, `v_ref` the advisory at each sample's `(t, x)`, the limit and the
/// light channels come from the route, and `err = v − v_ref`.
pub fn simulate_run(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    opts: &SimOptions,
) -> Result<Run, EdmError> {
    simulate_run_reusing(route, advisory, params, opts, Channels::default())
}

/// [`simulate_run`] writing into `buffers`, the channels of a run no longer needed
/// ([`Run::into_channels`]): the same run, without allocating (and first touching) fresh memory
/// for it. When many whole runs are simulated one after another and the allocator returns freed
/// memory to the kernel, this saves up to a quarter of the time (`docs/edm.md`, Performance).
pub fn simulate_run_reusing(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    opts: &SimOptions,
    buffers: Channels,
) -> Result<Run, EdmError> {
    check_dt(opts.dt_s)?;
    check_state(&opts.initial)?;
    if !(opts.max_duration_s.is_finite() && opts.max_duration_s > 0.0) {
        return Err(EdmError::Option {
            field: "max_duration_s",
            value: opts.max_duration_s,
            reason: "must be finite and > 0",
        });
    }
    if opts.max_duration_s / opts.dt_s > MAX_STEPS as f64 {
        return Err(EdmError::Option {
            field: "max_duration_s",
            value: opts.max_duration_s,
            reason: "max_duration / dt exceeds the step limit",
        });
    }
    let slopes = slopes(advisory);
    let (mut eng, v0) = Engine::new(
        route,
        EdmLaw::new(params),
        AdvisoryRef::with_slopes(advisory, &slopes),
        opts.lead.as_ref(),
        &opts.initial.into(),
    );
    let mut sink = RunSink {
        run: RunBuilder::reusing(
            buffers,
            capacity(route, opts.dt_s, opts.max_duration_s),
            &opts.rules,
        ),
        route: route.cursor(),
        t0: opts.initial.t_s,
        end_x: route.length_m(),
        max_duration_s: opts.max_duration_s,
    };
    let (t0, x0) = (opts.initial.t_s, opts.initial.x_m);
    eng.run(t0, x0, v0, opts.dt_s, &mut sink);
    Ok(sink
        .run
        .finish(opts.run_id.clone(), opts.driver_id.clone())?)
}

/// Simulates `horizon_s` ahead of `start` at step `dt_s` (`round(horizon/dt)` steps), for
/// example the 5-s-ahead comparison restarted from a recorded state. The start state itself is
/// not in the result.
///
/// The discrete state is inferred from the start: the next stop is the first line strictly
/// ahead; a speed ≤ [`crate::REST_SPEED_MPS`] within [`crate::STOP_ZONE_M`] of a stop line
/// counts as at rest there (so at a stop sign the driver is already dwelling, since
/// `start.rest_since_s` or else since `start.state.t_s`; at a red light it is waiting).
pub fn simulate_from(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    start: &Start,
    horizon_s: f64,
    dt_s: f64,
) -> Result<Trajectory, EdmError> {
    trajectory(
        route,
        EdmLaw::new(params),
        advisory,
        None,
        start,
        horizon_s,
        dt_s,
    )
}

/// [`simulate_from`] behind a lead vehicle (car-following mode).
pub fn simulate_from_following(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    start: &Start,
    horizon_s: f64,
    dt_s: f64,
    lead: &Lead,
) -> Result<Trajectory, EdmError> {
    trajectory(
        route,
        EdmLaw::new(params),
        advisory,
        Some(lead),
        start,
        horizon_s,
        dt_s,
    )
}

pub(crate) fn trajectory<L: Law>(
    route: &Route,
    law: L,
    advisory: &Advisory,
    lead: Option<&Lead>,
    start: &Start,
    horizon_s: f64,
    dt_s: f64,
) -> Result<Trajectory, EdmError> {
    let steps = steps_for(horizon_s, dt_s)?;
    check_state(&start.state)?;
    if let Some(r) = start.rest_since_s
        && !r.is_finite()
    {
        return Err(EdmError::Option {
            field: "rest_since_s",
            value: r,
            reason: "must be finite",
        });
    }
    let (mut eng, v0) = Engine::new(route, law, AdvisoryRef::new(advisory), lead, start);
    let mut sink = TrajSink {
        traj: Trajectory::with_capacity(steps.min(1_000_000)),
        steps,
    };
    eng.run(start.state.t_s, start.state.x_m, v0, dt_s, &mut sink);
    Ok(sink.traj)
}

/// Rebuilds the advisory a run displayed from its `(t, v_ref)` or `(x, v_ref)` channels.
/// Knots that do not strictly increase (positions while stopped) are dropped, keeping the
/// first sample at each knot.
pub fn advisory_from_run(run: &Run, basis: AdvisoryBasis) -> Result<Advisory, EdmError> {
    let c = run.channels();
    let src = match basis {
        AdvisoryBasis::Time => &c.t_s,
        AdvisoryBasis::Position => &c.x_m,
    };
    let mut knots = Vec::with_capacity(src.len());
    let mut speeds = Vec::with_capacity(src.len());
    for (&k, &v) in src.iter().zip(&c.v_ref_mps) {
        if knots.last().is_none_or(|&last| k > last) {
            knots.push(k);
            speeds.push(v);
        }
    }
    Ok(Advisory::new(basis, knots, speeds)?)
}
