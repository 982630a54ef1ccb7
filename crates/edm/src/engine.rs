//! The fixed-step simulation engine shared by the EDM and the IDM baseline.
//!
//! Each step first updates the discrete driver state at the step's start (stops passed, the
//! yellow-light decision, which stop is being braked for, dwelling or waiting at rest, pulling
//! away), then integrates speed and position with Heun's method (explicit trapezoid, second
//! order) with that discrete state frozen. Coming to rest inside a step and being released
//! from a stop inside a step are resolved at their exact instant.

use traces::{Phase, Route, Signal, Stop, StopKind};

use crate::law::Law;
use crate::reference::{Lead, LeadCursor, Reference};
use crate::{HARD_DECEL_CAP_MPS2, STOP_ZONE_M};

/// Speed below which a vehicle within [`STOP_ZONE_M`] of a stop line it must stop at counts as
/// at rest there, m/s (for recorded start states, and for a simulated vehicle slowing through
/// it).
pub const REST_SPEED_MPS: f64 = 0.1;

/// Share of the remaining yellow within which a "go" must clear the line.
pub(crate) const YELLOW_SAFETY: f64 = 0.9;

/// Deceleration the yellow decision may count on to stop, m/s² (headroom below the cap).
pub(crate) const YELLOW_STOP_DECEL_MPS2: f64 = 0.8 * HARD_DECEL_CAP_MPS2;

/// Slack on time comparisons, s.
const TIME_EPS: f64 = 1e-9;

/// Where the simulation starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// Time, position and speed.
    pub state: crate::State,
    /// When the vehicle came to rest, if it is at rest and that is known (from recorded
    /// history): the dwell at a stop sign counts from there. `None`: from `state.t_s`.
    pub rest_since_s: Option<f64>,
}

impl From<crate::State> for Start {
    fn from(state: crate::State) -> Self {
        Self {
            state,
            rest_since_s: None,
        }
    }
}

/// A yellow-light decision, fixed for one yellow phase of the nearest light.
#[derive(Debug, Clone, Copy)]
struct Yellow {
    stop: usize,
    red_at: f64,
    /// Time by which a "go" means to be past the line: fixed when deciding, so that the
    /// target does not slide towards red as the yellow runs out.
    clear_by: f64,
    go: bool,
}

/// Discrete state frozen over one step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    /// Stop line being braked for.
    target_line: Option<f64>,
    /// At rest and held until this time (stop sign dwell end or next green).
    hold_until: Option<f64>,
    /// Committed to clear this light line by this time (yellow "go").
    clear: Option<(f64, f64)>,
    /// Pulling away under a position advisory.
    departing: bool,
}

/// Acceleration at one evaluation.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Accel {
    /// Acceleration, m/s².
    pub f: f64,
    /// Speed the free law settles at.
    target: f64,
    /// True when the free law (not a stop, lead or yellow floor) decided `f`.
    free_binding: bool,
}

/// Receives samples; returns false to stop the simulation.
pub(crate) trait Sink {
    fn sample(&mut self, k: usize, t: f64, x: f64, v: f64, a: f64, v_ref: f64) -> bool;
}

/// The simulation state of one driver on one route.
pub(crate) struct Engine<'a, L, R> {
    stops: &'a [Stop],
    signals: &'a [Signal],
    law: L,
    reference: R,
    lead: Option<LeadCursor<'a>>,
    position_based: bool,
    /// First stop strictly ahead.
    next: usize,
    /// Nearest light at or after `next`: (stop index, signal index).
    light: Option<(usize, usize)>,
    /// That light's phase and the interval of time it is known to hold over (saves a modulo
    /// per step).
    clock: (Phase, f64, f64),
    /// Stop being braked for (stop mode is latched until released).
    braking: Option<usize>,
    /// Stop sign already dwelt at.
    served: Option<usize>,
    /// Stop sign being dwelt at and when the dwell ends.
    dwell: Option<(usize, f64)>,
    /// When the vehicle came to rest.
    rest_at: Option<f64>,
    yellow: Option<Yellow>,
    departing: bool,
    /// The free law alone never needs the safety net (its bound is within the hard cap).
    free_in_cap: bool,
}

impl<'a, L: Law, R: Reference> Engine<'a, L, R> {
    /// A driver at `start`; returns the engine and the start speed to use (a recorded speed
    /// below [`REST_SPEED_MPS`] within [`STOP_ZONE_M`] of a stop line is taken as rest).
    pub(crate) fn new(
        route: &'a Route,
        law: L,
        reference: R,
        lead: Option<&'a Lead>,
        start: &Start,
    ) -> (Self, f64) {
        let position_based = reference.position_based();
        let mut e = Self {
            stops: route.stops(),
            signals: route.signals(),
            reference,
            lead: lead.map(LeadCursor::new),
            position_based,
            next: 0,
            light: None,
            clock: (Phase::None, 0.0, f64::NEG_INFINITY),
            braking: None,
            served: None,
            dwell: None,
            rest_at: None,
            yellow: None,
            departing: false,
            free_in_cap: law.free_bound() <= HARD_DECEL_CAP_MPS2,
            law,
        };
        let (t, x) = (start.state.t_s, start.state.x_m);
        e.next = e.stops.partition_point(|s| s.x_m <= x);
        e.find_light();
        let mut v = start.state.v_mps;
        let near_stop = e
            .stops
            .get(e.next)
            .is_some_and(|s| s.x_m - x <= STOP_ZONE_M);
        if v <= REST_SPEED_MPS && near_stop {
            v = 0.0;
        }
        if v <= 0.0 {
            e.rest_at = Some(start.rest_since_s.unwrap_or(t).min(t));
        }
        (e, v)
    }

    fn find_light(&mut self) {
        self.clock = (Phase::None, 0.0, f64::NEG_INFINITY);
        self.light = self.stops[self.next..]
            .iter()
            .enumerate()
            .find_map(|(k, s)| match s.kind {
                StopKind::Signal(i) => Some((self.next + k, i)),
                StopKind::Sign => None,
            });
    }

    /// Phase and time to change of the nearest light at `t`, from the cached clock.
    #[inline]
    fn light_state(&mut self, si: usize, t: f64) -> (Phase, f64) {
        if !(t >= self.clock.1 && t < self.clock.2) {
            let st = self.signals[si].state_at(t);
            self.clock = (st.phase, t, t + st.time_to_change_s);
        }
        (self.clock.0, self.clock.2 - t)
    }

    /// True when stop `j` requires stopping at time `t`; `near` is the nearest light's phase.
    #[inline]
    fn required(&self, j: usize, t: f64, near: Option<(usize, Phase)>) -> bool {
        match self.stops[j].kind {
            StopKind::Sign => self.served != Some(j),
            StopKind::Signal(i) => match near
                .filter(|n| n.0 == j)
                .map_or_else(|| self.signals[i].phase_at(t), |n| n.1)
            {
                Phase::Red => true,
                Phase::Yellow => match self.yellow {
                    Some(y) if y.stop == j => !y.go,
                    // A farther light that is yellow now will be red on arrival.
                    _ => true,
                },
                Phase::Green | Phase::None => false,
            },
        }
    }

    /// Moves past every stop line at or behind `x` and forgets what belonged to them.
    #[cold]
    fn pass_stops(&mut self, x: f64) {
        let n = self.stops.len();
        while self.next < n && self.stops[self.next].x_m <= x {
            self.next += 1;
        }
        self.find_light();
        let next = self.next;
        self.braking = self.braking.filter(|&j| j >= next);
        self.served = self.served.filter(|&j| j >= next);
        self.dwell = self.dwell.filter(|d| d.0 >= next);
        self.yellow = self.yellow.filter(|y| y.stop >= next);
    }

    /// Yellow at the nearest light `li`: decides once per yellow phase whether to go or stop;
    /// returns the line and the time by which to be past it when going.
    #[inline(never)]
    fn yellow_decision(
        &mut self,
        li: usize,
        t: f64,
        x: f64,
        v: f64,
        to_change: f64,
    ) -> Option<(f64, f64)> {
        let red_at = t + to_change;
        let fresh = !matches!(self.yellow,
            Some(y) if y.stop == li && (y.red_at - red_at).abs() < 1e-6);
        let line = self.stops[li].x_m;
        if fresh {
            let s_line = line - x;
            let braking_beyond = self.braking.is_some_and(|b| b > li);
            let can_clear = v * YELLOW_SAFETY * to_change > s_line && !braking_beyond;
            let cannot_stop = v * v > 2.0 * YELLOW_STOP_DECEL_MPS2 * s_line;
            self.yellow = Some(Yellow {
                stop: li,
                red_at,
                clear_by: t + YELLOW_SAFETY * to_change,
                go: can_clear || cannot_stop,
            });
        }
        self.yellow.filter(|y| y.go).map(|y| (line, y.clear_by))
    }

    /// At rest with stop `j` required: dwell (sign) or wait for green (light) inside the stop
    /// zone; returns the stop still braked for and the hold's end.
    #[inline(never)]
    fn at_rest(&mut self, j: usize, t: f64, x: f64) -> (Option<usize>, Option<f64>) {
        if self.stops[j].x_m - x > STOP_ZONE_M {
            // At rest short of the stop zone (e.g. the advisory said 0): not stopping for it
            // yet; stop mode re-engages when the driver moves on.
            self.braking = None;
            return (None, None);
        }
        match self.stops[j].kind {
            StopKind::Sign => {
                let until = match self.dwell {
                    Some((d, u)) if d == j => u,
                    _ => {
                        let u = self.rest_at.unwrap_or(t) + self.law.dwell_s();
                        self.dwell = Some((j, u));
                        u
                    }
                };
                if t + TIME_EPS >= until {
                    self.served = Some(j);
                    self.dwell = None;
                    self.braking = None;
                    (None, None)
                } else {
                    (Some(j), Some(until))
                }
            }
            StopKind::Signal(i) => (Some(j), Some(self.signals[i].next_green_at(t))),
        }
    }

    /// [`Self::update`] out of line, for the rare release inside a step.
    #[inline(never)]
    fn update_cold(&mut self, t: f64, x: f64, v: f64, v_r: f64) -> Frame {
        self.update(t, x, v, v_r)
    }

    /// Updates the discrete state at the start of a step.
    #[inline(always)]
    pub(crate) fn update(&mut self, t: f64, x: f64, v: f64, v_r: f64) -> Frame {
        let n = self.stops.len();
        if self.next < n && self.stops[self.next].x_m <= x {
            self.pass_stops(x);
        }
        if v > 0.0 {
            self.rest_at = None;
        }

        let mut clear = None;
        let mut near = None;
        if let Some((li, si)) = self.light {
            let (phase, to_change) = self.light_state(si, t);
            near = Some((li, phase));
            if phase == Phase::Yellow {
                clear = self.yellow_decision(li, t, x, v, to_change);
            }
        }

        // The first stop within reach that requires stopping is the one braked for.
        let reach = self.law.reach(v);
        let margin = self.law.margin_m();
        let mut target = None;
        for j in self.next..n {
            let line = self.stops[j].x_m;
            let s = line - margin - x;
            let latched = self.braking.is_some_and(|b| b >= j);
            let near_at_rest = v <= 0.0 && line - x <= STOP_ZONE_M;
            if !(s < reach || s <= 0.0 || latched || near_at_rest) {
                break;
            }
            if self.required(j, t, near) {
                target = Some(j);
                break;
            }
        }
        self.braking = target;

        let mut hold = None;
        if v <= 0.0
            && let Some(j) = target
        {
            (target, hold) = self.at_rest(j, t, x);
        }

        // Under a position advisory the reference cannot change while at rest, so a driver
        // released at rest pulls away with at least the launch target until the advisory
        // itself asks for more.
        if self.position_based {
            if hold.is_none() && v <= 0.0 {
                self.departing = true;
            }
            if self.departing && self.law.target(v_r) >= self.law.launch_mps() {
                self.departing = false;
            }
        }

        Frame {
            target_line: target.map(|j| self.stops[j].x_m),
            hold_until: hold,
            clear,
            departing: self.departing,
        }
    }

    /// Acceleration at `(t, x, v)` with the discrete state `fr`; `v_r` is the reference there.
    #[inline(always)]
    pub(crate) fn accel(&mut self, fr: &Frame, t: f64, x: f64, v: f64, v_r: f64) -> Accel {
        if fr.hold_until.is_some() {
            return Accel {
                f: 0.0,
                target: 0.0,
                free_binding: false,
            };
        }
        let (mut f, target) = self.law.free(v, v_r, fr.departing);
        if self.free_in_cap && fr.target_line.is_none() && fr.clear.is_none() && self.lead.is_none()
        {
            // Free road: the safety net below would leave `f` as it is, so skip its latency.
            return Accel {
                f,
                target,
                free_binding: true,
            };
        }
        let mut free_binding = true;
        if let Some(line) = fr.target_line {
            let s_line = line - x;
            let g = self
                .law
                .stop(v, v_r, fr.departing, s_line - self.law.margin_m(), s_line);
            if g < f {
                f = g;
                free_binding = false;
            }
        }
        if self.lead.is_some() || fr.clear.is_some() {
            (f, free_binding) = self.rare_terms(fr, t, x, v, v_r, f, free_binding);
        }
        // Safety net: no command beyond the physical limit, and no braking at rest.
        f = f.clamp(-HARD_DECEL_CAP_MPS2, HARD_DECEL_CAP_MPS2);
        if v <= 0.0 && f < 0.0 {
            f = 0.0;
        }
        Accel {
            f,
            target,
            free_binding,
        }
    }

    /// The car-following term and the yellow "go" floor, kept out of line: most steps have
    /// neither, and the hot path stays small.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn rare_terms(
        &mut self,
        fr: &Frame,
        t: f64,
        x: f64,
        v: f64,
        v_r: f64,
        mut f: f64,
        mut free_binding: bool,
    ) -> (f64, bool) {
        if let Some(lead) = &mut self.lead {
            let (rear, v_lead) = lead.at(t);
            let gap = rear - x;
            // A lead whose rear is not ahead of us is ignored (it is not in front).
            if gap > 0.0 {
                let g = self.law.follow(v, v_r, fr.departing, v_lead, gap);
                if g < f {
                    f = g;
                    free_binding = false;
                }
            }
        }
        if let Some((line, clear_by)) = fr.clear {
            let s = line - x;
            if s > 0.0 {
                // Committed to a yellow: decelerate no more than still reaches the line by the
                // committed time, 90 % into the yellow left at the decision (just-in-time
                // constant deceleration, or stopping exactly at the line when that comes first).
                let tau = clear_by - t;
                let floor = if tau > 0.0 {
                    (2.0 * (s - v * tau) / (tau * tau)).max(-v * v / (2.0 * s))
                } else {
                    HARD_DECEL_CAP_MPS2
                };
                if floor > f {
                    f = floor;
                    free_binding = false;
                }
            }
        }
        (f, free_binding)
    }

    /// Advances one step of length `dt` from the sample `(t, x, v)` whose frame and first
    /// acceleration were just computed.
    #[inline]
    pub(crate) fn advance(
        &mut self,
        fr: &Frame,
        a0: &Accel,
        t: f64,
        x: f64,
        v: f64,
        dt: f64,
    ) -> (f64, f64) {
        if let Some(until) = fr.hold_until {
            let t1 = t + dt;
            if until >= t1 {
                return (x, 0.0);
            }
            // Released inside the step: drive from rest for the rest of it.
            let te = until.max(t) + TIME_EPS;
            let v_r = self.reference.at(te, x);
            let fr2 = self.update_cold(te, x, 0.0, v_r);
            if fr2.hold_until.is_some() {
                return (x, 0.0);
            }
            let a = self.accel(&fr2, te, x, 0.0, v_r);
            return self.heun(&fr2, &a, te, x, 0.0, t1 - te);
        }
        self.heun(fr, a0, t, x, v, dt)
    }

    #[inline(always)]
    fn heun(&mut self, fr: &Frame, a0: &Accel, t: f64, x: f64, v: f64, h: f64) -> (f64, f64) {
        let f0 = a0.f;
        let vp = v + h * f0;
        if vp <= 0.0 {
            return self.rest(t, x, v, f0);
        }
        let xp = x + 0.5 * h * (v + vp);
        let v_rp = self.reference.at(t + h, xp);
        let a1 = self.accel(fr, t + h, xp, vp, v_rp);
        let am = 0.5 * (f0 + a1.f);
        let mut v1 = v + h * am;
        if v1 <= 0.0 {
            return self.rest(t, x, v, am);
        }
        // With a frozen reference the free law never crosses its equilibrium; a stiff step
        // (large a·δ over a small target) would, so it stops there instead.
        if a0.free_binding && a1.free_binding && (v - a1.target) * (v1 - a1.target) < 0.0 {
            v1 = a1.target;
        }
        let x1 = x + 0.5 * h * (v + v1);
        // Slowing through the rest speed counts as at rest near the stop line braked for (the
        // stop law creeps when it starts at low speed, the IDM only approaches rest), and
        // anywhere the free law itself settles below the rest speed (a position advisory that
        // the offset θ0 turns into a vanishing target would otherwise hold the car creeping
        // towards that point forever). The rest instant is interpolated inside the step so
        // that a dwell starts on time.
        if v1 < REST_SPEED_MPS
            && v1 < v
            && (a1.target < REST_SPEED_MPS || fr.target_line.is_some_and(|l| l - x1 <= STOP_ZONE_M))
        {
            let w = if v > REST_SPEED_MPS {
                (v - REST_SPEED_MPS) / (v - v1)
            } else {
                0.0
            };
            if v > 0.0 {
                self.rest_at = Some(t + w * h);
            }
            return (x1, 0.0);
        }
        (x1, v1)
    }

    /// Comes to rest inside the step under constant deceleration `a`.
    fn rest(&mut self, t: f64, x: f64, v: f64, a: f64) -> (f64, f64) {
        if v <= 0.0 || a >= 0.0 {
            return (x, 0.0);
        }
        let tau = v / -a;
        self.rest_at = Some(t + tau);
        (x + 0.5 * v * tau, 0.0)
    }

    /// Runs from `(t0, x0, v0)` at step `dt`, feeding every sample (the start is sample 0) to
    /// `sink` until it says stop.
    pub(crate) fn run<S: Sink>(&mut self, t0: f64, x0: f64, v0: f64, dt: f64, sink: &mut S) {
        let (mut x, mut v) = (x0, v0);
        let mut k = 0usize;
        // Times from the index, so that long runs do not accumulate rounding.
        while let Some(next) = self.step(k, t0 + k as f64 * dt, x, v, dt, sink) {
            (x, v) = next;
            k += 1;
        }
    }

    /// Sample `k` at `(t, x, v)`: updates the discrete state, feeds the sample to `sink`, and
    /// returns the state one step of `dt` later, or `None` when the sink says stop.
    #[inline(always)]
    pub(crate) fn step<S: Sink>(
        &mut self,
        k: usize,
        t: f64,
        x: f64,
        v: f64,
        dt: f64,
        sink: &mut S,
    ) -> Option<(f64, f64)> {
        let v_r = self.reference.at(t, x);
        let fr = self.update(t, x, v, v_r);
        let a = self.accel(&fr, t, x, v, v_r);
        if !sink.sample(k, t, x, v, a.f, v_r) {
            return None;
        }
        Some(self.advance(&fr, &a, t, x, v, dt))
    }

    /// The law, read by the corrected engine below.
    fn law_ref(&self) -> &L {
        &self.law
    }

    /// How many steps from `(t, x, v)` on (this one included, before its update) are certain
    /// to be free-road steps, at most `max`: steps whose update would find no stop within
    /// reach, pass no stop line, hold nothing and meet no yellow still to decide or decided
    /// "go", so that the step is the free law's Heun step with only the departing flag to keep
    /// (see [`crate::lockstep`]).
    ///
    /// The bound: under the free law the acceleration never exceeds `free_bound()`, so after
    /// `m` steps the speed is below `v_cap = v + m·dt·free_bound()` and the position below
    /// `x + m·dt·v_cap`. Every stop line the update would look at stays out of reach of
    /// `v_cap` over that distance, except the nearest light while it is green and not passed,
    /// and that light does not turn yellow before the last of the `m` step starts (a yellow
    /// already decided "stop" counts as red until the next yellow). When the
    /// steps are taken the caller must clear `rest_at` (as the update would, `v > 0`).
    pub(crate) fn free_steps(&mut self, t: f64, x: f64, v: f64, dt: f64, max: usize) -> usize {
        if v.is_nan()
            || v <= 0.0
            || self.lead.is_some()
            || !self.free_in_cap
            || self.braking.is_some()
        {
            return 0;
        }
        let mut m = max;
        // The nearest light matters to a free step only through its yellow (the decision is
        // taken at the first yellow step, however far the light is), and through its green
        // when it is within reach (a green stop is not required, the next one is looked at).
        let mut green_light = None;
        if let Some((li, si)) = self.light {
            let sig = &self.signals[si];
            let st = sig.state_at(t);
            let to_yellow = match st.phase {
                // The engine decides at the first yellow step. A decision to stop, once taken
                // for this yellow, makes the light a required stop like a red one (so it must
                // be out of reach) until the next yellow: the update finds nothing to do.
                Phase::Yellow => match self.yellow {
                    Some(y)
                        if y.stop == li
                            && !y.go
                            && (y.red_at - (t + st.time_to_change_s)).abs() < 1e-7 =>
                    {
                        st.time_to_change_s + sig.red_s + sig.green_s
                    }
                    _ => return 0,
                },
                Phase::Green => {
                    green_light = Some(li);
                    st.time_to_change_s
                }
                Phase::Red => st.time_to_change_s + sig.green_s,
                Phase::None => f64::INFINITY,
            };
            // Step starts t + j·dt, j < m, strictly before the yellow (with slack for the
            // rounding of t0 + k·dt).
            let span = (to_yellow - 1e-6) / dt;
            if span.is_nan() || span <= 0.0 {
                return 0;
            }
            if span < m as f64 {
                m = span.ceil() as usize;
            }
        }
        let amax = self.law.free_bound();
        let margin = self.law.margin_m();
        while m > 0 {
            let horizon = m as f64 * dt;
            let v_cap = v + horizon * amax;
            let x_cap = x + horizon * v_cap;
            let reach = self.law.reach(v_cap);
            // Every stop the update would look at must be out of reach, or the nearest light
            // while green (not passed: passing it changes the stops ahead).
            let mut clear = true;
            for (j, stop) in self.stops.iter().enumerate().skip(self.next) {
                if stop.x_m - margin - x_cap > reach {
                    break;
                }
                if green_light != Some(j) || x_cap >= stop.x_m {
                    clear = false;
                    break;
                }
            }
            if clear {
                return m;
            }
            m /= 2;
        }
        0
    }

    /// How many steps from `(t, x)` at rest on (this one included, before its update) are
    /// certain to be held steps, at most `max`: steps whose update finds the vehicle held at
    /// the first stop ahead and changes nothing, so that the step returns `(x, 0)` (see
    /// [`crate::lockstep`]).
    ///
    /// Held inside the stop zone, braking latched to that stop, not departing, either by a
    /// stop sign whose dwell has started or by a red light; every step ends at least 1 µs
    /// before the release (the dwell's end or the green, against the rounding of the light's
    /// clock), and, when the nearest light is another one, starts before its next yellow still
    /// to decide, as in [`Self::free_steps`].
    pub(crate) fn hold_steps(&mut self, t: f64, x: f64, dt: f64, max: usize) -> usize {
        let j = self.next;
        if self.lead.is_some() || self.departing || self.braking != Some(j) {
            return 0;
        }
        let line = self.stops[j].x_m;
        if !(line > x && line - x <= STOP_ZONE_M) {
            return 0;
        }
        let until = match self.stops[j].kind {
            StopKind::Sign => match self.dwell {
                Some((d, u)) if d == j && self.served != Some(j) => u,
                _ => return 0,
            },
            StopKind::Signal(i) => {
                let st = self.signals[i].state_at(t);
                if st.phase != Phase::Red {
                    return 0;
                }
                t + st.time_to_change_s
            }
        };
        // Steps t + k·dt with t + k·dt + dt + 1 µs ≤ until.
        let span = (until - t - dt - 1e-6) / dt;
        if span.is_nan() || span < 0.0 {
            return 0;
        }
        let mut m = if span + 1.0 < max as f64 {
            span.floor() as usize + 1
        } else {
            max
        };
        if let Some((li, si)) = self.light
            && li != j
        {
            let sig = &self.signals[si];
            let st = sig.state_at(t);
            let to_yellow = match st.phase {
                Phase::Yellow => match self.yellow {
                    Some(y)
                        if y.stop == li
                            && !y.go
                            && (y.red_at - (t + st.time_to_change_s)).abs() < 1e-7 =>
                    {
                        st.time_to_change_s + sig.red_s + sig.green_s
                    }
                    _ => return 0,
                },
                Phase::Green => st.time_to_change_s,
                Phase::Red => st.time_to_change_s + sig.green_s,
                Phase::None => f64::INFINITY,
            };
            let span = (to_yellow - 1e-6) / dt;
            if span.is_nan() || span <= 0.0 {
                return 0;
            }
            if span < m as f64 {
                m = span.ceil() as usize;
            }
        }
        m
    }

    /// How many steps from `(t, x, v)` on (this one included, before its update) are certain
    /// to be stop-mode steps for the first stop ahead, at most `max`, and that stop line:
    /// steps whose update finds that stop still required and braked for (latched), nothing
    /// held and no yellow to decide or decided "go", so that the step is Heun's with the free
    /// and stop laws only (see [`crate::lockstep`]), as long as the caller checks at each
    /// step that it starts short of the line and does not come to rest.
    ///
    /// Required throughout: a stop sign not yet served (served only after a dwell at rest),
    /// or a light whose red (or yellow decided "stop") lasts, with 1 µs to spare, until the
    /// last step starts; the nearest light, when another one, does not turn yellow undecided
    /// meanwhile, as in [`Self::free_steps`].
    pub(crate) fn stop_steps(
        &mut self,
        t: f64,
        x: f64,
        v: f64,
        dt: f64,
        max: usize,
    ) -> (usize, f64) {
        let j = self.next;
        if v.is_nan()
            || v <= 0.0
            || self.lead.is_some()
            || !self.free_in_cap
            || self.braking != Some(j)
        {
            return (0, 0.0);
        }
        let line = self.stops[j].x_m;
        if x.is_nan() || x >= line {
            return (0, 0.0);
        }
        // Time the stop stays required for.
        let required_for = match self.stops[j].kind {
            StopKind::Sign if self.served == Some(j) => return (0, 0.0),
            StopKind::Sign => f64::INFINITY,
            StopKind::Signal(i) => {
                let sig = &self.signals[i];
                let st = sig.state_at(t);
                match st.phase {
                    Phase::Red => st.time_to_change_s,
                    Phase::Yellow => match self.yellow {
                        Some(y)
                            if y.stop == j
                                && !y.go
                                && (y.red_at - (t + st.time_to_change_s)).abs() < 1e-7 =>
                        {
                            st.time_to_change_s + sig.red_s
                        }
                        _ => return (0, 0.0),
                    },
                    Phase::Green | Phase::None => return (0, 0.0),
                }
            }
        };
        let mut limit = required_for;
        if let Some((li, si)) = self.light
            && li != j
        {
            let sig = &self.signals[si];
            let st = sig.state_at(t);
            let to_yellow = match st.phase {
                Phase::Yellow => match self.yellow {
                    Some(y)
                        if y.stop == li
                            && !y.go
                            && (y.red_at - (t + st.time_to_change_s)).abs() < 1e-7 =>
                    {
                        st.time_to_change_s + sig.red_s + sig.green_s
                    }
                    _ => return (0, 0.0),
                },
                Phase::Green => st.time_to_change_s,
                Phase::Red => st.time_to_change_s + sig.green_s,
                Phase::None => f64::INFINITY,
            };
            limit = limit.min(to_yellow);
        }
        // Step starts t + k·dt, k < m, at least 1 µs before the limit.
        let span = (limit - 1e-6) / dt;
        if span.is_nan() || span <= 0.0 {
            return (0, 0.0);
        }
        let m = if span < max as f64 {
            span.ceil() as usize
        } else {
            max
        };
        (m, line)
    }

    /// Whether the driver is pulling away under a position advisory (read and written by the
    /// lockstep evaluator around the free steps it takes itself).
    pub(crate) fn departing(&self) -> bool {
        self.departing
    }

    /// See [`Self::departing`].
    pub(crate) fn set_departing(&mut self, departing: bool) {
        self.departing = departing;
    }

    /// Forgets the rest instant, as an update at a positive speed does.
    pub(crate) fn clear_rest(&mut self) {
        self.rest_at = None;
    }

    /// Why a step at `(t, v)` is not a free step, for the lockstep profile: 0 at rest or held,
    /// 1 braking for a stop (latched from the last update), 2 the nearest light is yellow,
    /// 3 otherwise (a stop within reach of the speed bound, not yet required).
    #[cfg(test)]
    pub(crate) fn engine_step_kind(&self, t: f64, v: f64) -> usize {
        if v <= 0.0 {
            0
        } else if self
            .light
            .is_some_and(|(_, si)| self.signals[si].phase_at(t) == Phase::Yellow)
        {
            2
        } else if self.braking.is_some() {
            1
        } else {
            3
        }
    }
}

impl<L: Law, R: Reference> Engine<'_, crate::corrected::Corrected<L>, R> {
    /// [`Self::step`] with a residual on the free-road law: the acceleration is first
    /// evaluated with none, `residual` sees that sample (`k, t, x, v, a`) and returns the
    /// residual of this step, and the acceleration is evaluated again with it when it is not
    /// 0. The residual stays set over the step's Heun stages (and a release inside the step).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step_corrected<S: Sink>(
        &mut self,
        k: usize,
        t: f64,
        x: f64,
        v: f64,
        dt: f64,
        sink: &mut S,
        residual: &mut impl FnMut(usize, f64, f64, f64, f64) -> f64,
    ) -> Option<(f64, f64)> {
        let v_r = self.reference.at(t, x);
        let fr = self.update(t, x, v, v_r);
        self.law_ref().set(0.0);
        let mut a = self.accel(&fr, t, x, v, v_r);
        let r = residual(k, t, x, v, a.f);
        if r != 0.0 {
            self.law_ref().set(r);
            a = self.accel(&fr, t, x, v, v_r);
        }
        if !sink.sample(k, t, x, v, a.f, v_r) {
            return None;
        }
        Some(self.advance(&fr, &a, t, x, v, dt))
    }
}
