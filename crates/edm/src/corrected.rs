//! The EDM with a correction on its free-road acceleration: the backbone of a hybrid driver
//! model whose learned part adds a bounded residual.
//!
//! Each step the engine updates its discrete state (stops, lights, dwell) as usual, evaluates
//! its acceleration with no residual, hands that sample to a [`Corrector`], and then adds the
//! returned residual `r` to the free-road law only. Stop mode, the yellow "go" floor, holding
//! at rest and the safety net are untouched: the command is `min(free + r, stop)` (then the
//! yellow floor), so a residual can make braking for a required stop stronger but never
//! weaker, and cannot move a vehicle held at a red light or a stop sign. With `r = 0` at every
//! step the drive is [`crate::simulate_run`]'s, bit for bit.

use std::cell::Cell;

use traces::{Advisory, Route, Run, RunBuilder};

use crate::engine::{Engine, Start};
use crate::law::{EdmLaw, Law};
use crate::reference::{AdvisoryRef, slopes};
use crate::simulate::{RunSink, TrajSink, capacity, check_dt, check_state, steps_for};
use crate::{EdmError, EdmParams, HARD_DECEL_CAP_MPS2, SimOptions, Trajectory};

/// Chooses the residual of each step.
pub trait Corrector {
    /// The residual acceleration for step `k` (0 is the start sample) at time `t_s`,
    /// position `x_m` and speed `v_mps`, where the backbone alone commands `a_backbone_mps2`
    /// (every mode applied), m/s². Must be finite and within the bound the simulation was
    /// given.
    fn residual(&mut self, k: usize, t_s: f64, x_m: f64, v_mps: f64, a_backbone_mps2: f64) -> f64;
}

impl<F: FnMut(usize, f64, f64, f64, f64) -> f64> Corrector for F {
    fn residual(&mut self, k: usize, t: f64, x: f64, v: f64, a: f64) -> f64 {
        self(k, t, x, v, a)
    }
}

/// A law whose free-road acceleration carries the residual of the current step.
pub(crate) struct Corrected<L> {
    inner: L,
    r: Cell<f64>,
    bound: f64,
}

impl<L> Corrected<L> {
    pub(crate) fn new(inner: L, bound: f64) -> Self {
        Self {
            inner,
            r: Cell::new(0.0),
            bound,
        }
    }

    pub(crate) fn set(&self, r: f64) {
        self.r.set(r);
    }
}

impl<L: Law> Law for Corrected<L> {
    #[inline(always)]
    fn free(&self, v: f64, v_r: f64, departing: bool) -> (f64, f64) {
        let (f, target) = self.inner.free(v, v_r, departing);
        let r = self.r.get();
        if r == 0.0 {
            return (f, target);
        }
        // The free law never brakes at rest, with the residual neither.
        let f = if v <= 0.0 { (f + r).max(0.0) } else { f + r };
        (f, target)
    }
    fn stop(&self, v: f64, v_r: f64, departing: bool, s: f64, s_line: f64) -> f64 {
        self.inner.stop(v, v_r, departing, s, s_line)
    }
    fn follow(&self, v: f64, v_r: f64, departing: bool, v_lead: f64, gap: f64) -> f64 {
        self.inner.follow(v, v_r, departing, v_lead, gap)
    }
    fn reach(&self, v: f64) -> f64 {
        self.inner.reach(v)
    }
    fn margin_m(&self) -> f64 {
        self.inner.margin_m()
    }
    fn dwell_s(&self) -> f64 {
        self.inner.dwell_s()
    }
    fn launch_mps(&self) -> f64 {
        self.inner.launch_mps()
    }
    fn target(&self, v_r: f64) -> f64 {
        self.inner.target(v_r)
    }
    fn free_bound(&self) -> f64 {
        self.inner.free_bound() + self.bound
    }
}

fn check_bound(bound_mps2: f64) -> Result<(), EdmError> {
    if bound_mps2.is_finite() && (0.0..=HARD_DECEL_CAP_MPS2).contains(&bound_mps2) {
        Ok(())
    } else {
        Err(EdmError::Option {
            field: "residual_bound_mps2",
            value: bound_mps2,
            reason: "must be finite and in [0, 9] m/s²",
        })
    }
}

/// Wraps a corrector: a residual that is not finite or exceeds the bound is recorded (the
/// first one) and replaced by 0, and the simulation returns the error at its end.
struct Guard<'c, C> {
    inner: &'c mut C,
    bound: f64,
    bad: Option<f64>,
}

impl<C: Corrector> Guard<'_, C> {
    fn residual(&mut self, k: usize, t: f64, x: f64, v: f64, a: f64) -> f64 {
        let r = self.inner.residual(k, t, x, v, a);
        if r.is_finite() && r.abs() <= self.bound {
            r
        } else {
            self.bad.get_or_insert(r);
            0.0
        }
    }

    fn finish(&self) -> Result<(), EdmError> {
        match self.bad {
            None => Ok(()),
            Some(value) => Err(EdmError::Option {
                field: "residual",
                value,
                reason: "a corrector's residual must be finite and within its bound",
            }),
        }
    }
}

/// [`crate::simulate_run`] with `corrector`'s residual (|r| ≤ `bound_mps2`, at most 9 m/s²)
/// added to the free-road law at every step (see the module's documentation). The run's
/// acceleration channel is the corrected command.
pub fn simulate_run_corrected<C: Corrector>(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    opts: &SimOptions,
    bound_mps2: f64,
    corrector: &mut C,
) -> Result<Run, EdmError> {
    check_bound(bound_mps2)?;
    check_dt(opts.dt_s)?;
    check_state(&opts.initial)?;
    if !(opts.max_duration_s.is_finite() && opts.max_duration_s > 0.0)
        || opts.max_duration_s / opts.dt_s > crate::MAX_STEPS as f64
    {
        return Err(EdmError::Option {
            field: "max_duration_s",
            value: opts.max_duration_s,
            reason: "must be finite, > 0 and within the step limit",
        });
    }
    let slopes = slopes(advisory);
    let (mut eng, v0) = Engine::new(
        route,
        Corrected::new(EdmLaw::new(params), bound_mps2),
        AdvisoryRef::with_slopes(advisory, &slopes),
        opts.lead.as_ref(),
        &opts.initial.into(),
    );
    let mut sink = RunSink {
        run: RunBuilder::reusing(
            traces::Channels::default(),
            capacity(route, opts.dt_s, opts.max_duration_s),
            &opts.rules,
        ),
        route: route.cursor(),
        t0: opts.initial.t_s,
        end_x: route.length_m(),
        max_duration_s: opts.max_duration_s,
    };
    let mut guard = Guard {
        inner: corrector,
        bound: bound_mps2,
        bad: None,
    };
    let (t0, mut x, mut v) = (opts.initial.t_s, opts.initial.x_m, v0);
    let mut k = 0usize;
    while let Some(next) = eng.step_corrected(
        k,
        t0 + k as f64 * opts.dt_s,
        x,
        v,
        opts.dt_s,
        &mut sink,
        &mut |k, t, x, v, a| guard.residual(k, t, x, v, a),
    ) {
        (x, v) = next;
        k += 1;
    }
    guard.finish()?;
    Ok(sink
        .run
        .finish(opts.run_id.clone(), opts.driver_id.clone())?)
}

/// [`crate::simulate_from`] with `corrector`'s residual added to the free-road law at every
/// step: `round(horizon_s / dt_s)` samples after `start` (not included).
#[allow(clippy::too_many_arguments)]
pub fn simulate_from_corrected<C: Corrector>(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    start: &Start,
    horizon_s: f64,
    dt_s: f64,
    bound_mps2: f64,
    corrector: &mut C,
) -> Result<Trajectory, EdmError> {
    check_bound(bound_mps2)?;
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
    let (mut eng, v0) = Engine::new(
        route,
        Corrected::new(EdmLaw::new(params), bound_mps2),
        AdvisoryRef::new(advisory),
        None,
        start,
    );
    let mut sink = TrajSink::new(steps);
    let mut guard = Guard {
        inner: corrector,
        bound: bound_mps2,
        bad: None,
    };
    let (t0, mut x, mut v) = (start.state.t_s, start.state.x_m, v0);
    let mut k = 0usize;
    while let Some(next) = eng.step_corrected(
        k,
        t0 + k as f64 * dt_s,
        x,
        v,
        dt_s,
        &mut sink,
        &mut |k, t, x, v, a| guard.residual(k, t, x, v, a),
    ) {
        (x, v) = next;
        k += 1;
    }
    guard.finish()?;
    Ok(sink.traj)
}
