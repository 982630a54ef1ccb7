//! The virtual human driver: a stochastic, delayed, lagged pedal controller that follows an
//! advisory, stops for red lights (always) and for stop signs (often only nearly).
//!
//! It is structurally unlike the EDM on purpose (reaction delay, preview, a pedal/powertrain
//! lag that makes it a delayed second-order system, coloured attention noise, a stiff brake),
//! so that no EDM calibration can reproduce it exactly. The equations are in
//! `docs/virtual-study.md`.
//!
//! A drive is a state machine (`Driver`, here) advanced one step at a time. Each step runs
//! the same phases in the same order, each its own unit:
//!
//! 1. perception: the state `τ` ago (`Percept`, here);
//! 2. following: the aimed speed and the pedal demand it asks for (`follow_demand`, here);
//! 3. stop signs (`signs`: `Signs`, each in a `SignState`);
//! 4. lights as seen `τ` late (`lights`: `Lights`, each in a `LightPlan`);
//! 5. the pedals: stiff brake and powertrain lag (`pedal`: `Pedal`);
//! 6. the near field, judged by eye without the delay (`Lights::near_field`,
//!    `signs::sign_near_field`);
//! 7. integration and the red-light guard (`lights::red_light_guard`).
//!
//! The only random draws are the attention noise's (its initial state when the drive starts,
//! then one draw at the end of every step): a given seed gives the same drive bit for bit.

mod lights;
mod pedal;
mod signs;

use rand::Rng;
use traces::{Advisory, Channels, Route, Run, RunRules, derive};

use self::lights::{Lights, red_light_guard};
use self::pedal::Pedal;
use self::signs::{Signs, sign_near_field};
use super::attention::Attention;
use crate::DatasetError;

/// Number of continuous traits.
pub(crate) const N_TRAITS: usize = 18;

/// Names and physical ranges of the continuous traits, in [`DriverTraits::to_array`] order.
pub(crate) const TRAIT_DOMAINS: [(&str, (f64, f64)); N_TRAITS] = [
    ("reaction_s", (0.0, 5.0)),
    ("preview_s", (0.0, 20.0)),
    ("preview_min_m", (0.5, 100.0)),
    ("gain_accel_per_s", (1e-3, 10.0)),
    ("gain_brake_per_s", (1e-3, 10.0)),
    ("accel_max_mps2", (0.1, 4.0)),
    ("brake_max_mps2", (0.1, 8.0)),
    ("aggressiveness", (0.1, 3.0)),
    ("pedal_lag_s", (0.01, 10.0)),
    ("offset_mps", (-10.0, 10.0)),
    ("attention_sd_mps", (0.0, 10.0)),
    ("attention_tau_s", (0.1, 600.0)),
    ("attention_smooth_s", (0.0, 60.0)),
    ("brake_stiffness", (1.0, 4.0)),
    ("stop_decel_mps2", (0.1, 6.0)),
    ("rolling_speed_mps", (0.0, 8.0)),
    ("stop_gap_m", (0.0, 20.0)),
    ("dwell_s", (0.0, 30.0)),
];

/// Largest acceleration the vehicle can produce, m/s².
const VEHICLE_ACCEL_MPS2: f64 = 3.5;
/// Largest deceleration of full braking, m/s².
const VEHICLE_BRAKE_MPS2: f64 = 7.0;
/// A driver who is not held by a stop never aims below this, so nobody stalls, m/s.
const CREEP_FLOOR_MPS: f64 = 0.5;
/// Creeping up to a stop line: at most this speed, and a deceleration of this to the line.
const CREEP_SPEED_MPS: f64 = 1.5;
const CREEP_DECEL_MPS2: f64 = 0.5;
/// Speed below which the vehicle counts as stopped, m/s.
const STOPPED_MPS: f64 = 0.05;
/// Stops farther ahead than this are not yet considered, m.
const LOOKAHEAD_M: f64 = 300.0;
/// Near-field braking: when the light will be red on arrival and stopping before the line
/// needs this much deceleration, the driver (now looking at the line, no longer through the
/// reaction delay) brakes with exactly what is needed, m/s².
const NEAR_FIELD_DECEL_MPS2: f64 = 4.5;
/// Within this distance of the stop point at a red light (or, for a full stopper, a stop sign)
/// the driver judges the creep by eye (no delay), m.
const NEAR_CREEP_M: f64 = 3.0;
/// Within this distance of the stop point of a sign, or of a light they stop for, drivers
/// always follow the approach law (creeping up to the line), m.
const NEAR_ZONE_M: f64 = 10.0;
/// Advisory speed below which offset and attention noise fade out (nobody wanders at a stop),
/// m/s.
const NOISE_FADE_MPS: f64 = 8.0;
/// Floors that keep the stop and yellow formulas finite at the line or at rest (m, m/s, s).
const MIN_DIST_M: f64 = 0.1;
const MIN_SPEED_MPS: f64 = 0.1;

/// One virtual driver's traits for one run: plain data, as drawn; [`DriverTraits::check`]
/// turns them into the [`CheckedTraits`] the driver runs on.
///
/// The participant's habits are drawn once ([`super::Population::draw_participant`]); each run
/// perturbs them a little ([`super::Population::draw_run`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverTraits {
    /// Perception and reaction delay τ, s.
    pub reaction_s: f64,
    /// Preview time T_p, s.
    pub preview_s: f64,
    /// Preview distance at standstill d0, m.
    pub preview_min_m: f64,
    /// Accelerator gain K_a, 1/s.
    pub gain_accel_per_s: f64,
    /// Brake gain K_b, 1/s.
    pub gain_brake_per_s: f64,
    /// Acceleration limit while following (before ζ), m/s².
    pub accel_max_mps2: f64,
    /// Deceleration limit while following (before ζ), m/s².
    pub brake_max_mps2: f64,
    /// Aggressiveness ζ (scales the limits and the braking onset).
    pub aggressiveness: f64,
    /// Pedal/powertrain lag T_lag, s.
    pub pedal_lag_s: f64,
    /// Offset θ over the advisory, m/s.
    pub offset_mps: f64,
    /// Attention noise standard deviation σ_η, m/s.
    pub attention_sd_mps: f64,
    /// Attention noise correlation time T_η, s.
    pub attention_tau_s: f64,
    /// Attention noise smoothing time T_s, s.
    pub attention_smooth_s: f64,
    /// Brake over-response s_b (≥ 1).
    pub brake_stiffness: f64,
    /// Braking onset for stops b_on (before ζ), m/s².
    pub stop_decel_mps2: f64,
    /// Rolling speed through stop signs v_roll, m/s (unused by full stoppers).
    pub rolling_speed_mps: f64,
    /// Stop gap before the line g, m.
    pub stop_gap_m: f64,
    /// Dwell of a full stop at a sign, s.
    pub dwell_s: f64,
    /// Comes to a complete stop at stop signs.
    pub full_stop: bool,
}

impl DriverTraits {
    /// The continuous traits, in the order of `TRAIT_DOMAINS`.
    pub(crate) fn to_array(self) -> [f64; N_TRAITS] {
        [
            self.reaction_s,
            self.preview_s,
            self.preview_min_m,
            self.gain_accel_per_s,
            self.gain_brake_per_s,
            self.accel_max_mps2,
            self.brake_max_mps2,
            self.aggressiveness,
            self.pedal_lag_s,
            self.offset_mps,
            self.attention_sd_mps,
            self.attention_tau_s,
            self.attention_smooth_s,
            self.brake_stiffness,
            self.stop_decel_mps2,
            self.rolling_speed_mps,
            self.stop_gap_m,
            self.dwell_s,
        ]
    }

    /// Inverse of [`DriverTraits::to_array`].
    pub(crate) fn from_array(v: [f64; N_TRAITS], full_stop: bool) -> Self {
        Self {
            reaction_s: v[0],
            preview_s: v[1],
            preview_min_m: v[2],
            gain_accel_per_s: v[3],
            gain_brake_per_s: v[4],
            accel_max_mps2: v[5],
            brake_max_mps2: v[6],
            aggressiveness: v[7],
            pedal_lag_s: v[8],
            offset_mps: v[9],
            attention_sd_mps: v[10],
            attention_tau_s: v[11],
            attention_smooth_s: v[12],
            brake_stiffness: v[13],
            stop_decel_mps2: v[14],
            rolling_speed_mps: v[15],
            stop_gap_m: v[16],
            dwell_s: v[17],
            full_stop,
        }
    }

    /// Checks every trait against its physical range (`docs/virtual-study.md`, fixed in
    /// `TRAIT_DOMAINS`); the error names the first trait outside it.
    pub fn check(&self) -> Result<CheckedTraits, DatasetError> {
        for (v, (name, (lo, hi))) in self.to_array().into_iter().zip(TRAIT_DOMAINS) {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(DatasetError::Config {
                    field: format!("traits.{name}"),
                    value: v,
                    reason: "outside the physical range of this trait",
                });
            }
        }
        Ok(CheckedTraits(*self))
    }
}

/// Driver traits within their physical ranges: what the driver model runs on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedTraits(DriverTraits);

impl CheckedTraits {
    /// The traits.
    pub fn raw(&self) -> &DriverTraits {
        &self.0
    }
}

/// The fixed part of a drive: road, advisory, step and time limit.
#[derive(Debug, Clone, Copy)]
pub struct DriveSetup<'a> {
    /// The road.
    pub route: &'a Route,
    /// The advisory shown (position- or time-based).
    pub advisory: &'a Advisory,
    /// Simulation and recording step, s (in (0, 1]).
    pub dt_s: f64,
    /// The drive fails with [`DatasetError::DriveTimeout`] past this, s.
    pub max_duration_s: f64,
}

impl DriveSetup<'_> {
    /// The step, and the most steps a drive may take; errors name the bad field.
    pub(crate) fn steps(&self) -> Result<(f64, usize), DatasetError> {
        let dt = self.dt_s;
        if !(dt.is_finite() && dt > 0.0 && dt <= 1.0) {
            return Err(DatasetError::Config {
                field: "dt_s".into(),
                value: dt,
                reason: "must lie in (0, 1] s",
            });
        }
        if !(self.max_duration_s.is_finite() && self.max_duration_s >= 60.0) {
            return Err(DatasetError::Config {
                field: "max_duration_s".into(),
                value: self.max_duration_s,
                reason: "must be ≥ 60 s",
            });
        }
        Ok((dt, (self.max_duration_s / dt).ceil() as usize))
    }
}

/// The per-drive constants: the checked traits and what follows from them and the step.
#[derive(Debug, Clone, Copy)]
struct Habits {
    tr: DriverTraits,
    dt: f64,
    /// Reaction delay in steps.
    delay: usize,
    /// Acceleration limit while following, `min(ζ·a_max, 3.5)`, m/s².
    a_lim: f64,
    /// Deceleration limit while following, `min(ζ·b_max, 7)`, m/s².
    b_lim: f64,
    /// Braking onset for stops, `ζ·b_on`, m/s².
    b_onset: f64,
    /// Least aimed speed while not held by a stop, m/s.
    v_floor: f64,
    /// Speed aimed at through a stop sign: 0 for full stoppers, else `v_roll`, m/s.
    v_sign: f64,
}

impl Habits {
    fn new(traits: &CheckedTraits, dt: f64) -> Self {
        let tr = *traits.raw();
        let zeta = tr.aggressiveness;
        Self {
            tr,
            dt,
            delay: (tr.reaction_s / dt).round() as usize,
            a_lim: (tr.accel_max_mps2 * zeta).min(VEHICLE_ACCEL_MPS2),
            b_lim: (tr.brake_max_mps2 * zeta).min(VEHICLE_BRAKE_MPS2),
            b_onset: tr.stop_decel_mps2 * zeta,
            v_floor: if tr.full_stop {
                CREEP_FLOOR_MPS
            } else {
                tr.rolling_speed_mps.max(CREEP_FLOOR_MPS)
            },
            v_sign: if tr.full_stop {
                0.0
            } else {
                tr.rolling_speed_mps
            },
        }
    }
}

/// What one step acts on: the true state now (for the near field and integration) and the
/// state perceived, i.e. that of `τ` ago.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Percept {
    /// True time, position and speed.
    t: f64,
    x: f64,
    v: f64,
    /// Perceived time, position, speed and acceleration.
    tp: f64,
    xp: f64,
    vp: f64,
    ap: f64,
    /// The speed the driver expects once the pedal has caught up,
    /// `v_b = max(v_p + min(a_p, 0)·T_lag, 0)`: braking for a stop, they feel the
    /// deceleration and ease off ahead of the target.
    v_brake: f64,
}

impl Percept {
    /// The true state `(t, x, v)` and the perceived one `(tp, xp, vp, ap)`.
    fn new(now: (f64, f64, f64), seen: (f64, f64, f64, f64), lag_s: f64) -> Self {
        let (tp, xp, vp, ap) = seen;
        Self {
            t: now.0,
            x: now.1,
            v: now.2,
            tp,
            xp,
            vp,
            ap,
            v_brake: (vp + ap.min(0.0) * lag_s).max(0.0),
        }
    }
}

/// Following: the speed aimed at, the advisory read at the preview point plus habit and
/// attention (fading out at low advice), and the demand it asks of the pedals.
fn follow_demand(h: &Habits, p: &Percept, advisory: &Advisory, attention_mps: f64) -> f64 {
    let tr = &h.tr;
    let look = tr.preview_min_m + tr.preview_s * p.vp;
    let vr = advisory.at(p.tp + tr.preview_s, p.xp + look);
    let fade = (vr / NOISE_FADE_MPS).clamp(0.0, 1.0);
    let v_aim = (vr + fade * (tr.offset_mps + attention_mps)).max(h.v_floor);
    pedal_demand(h, v_aim - p.vp)
}

/// Asymmetric accelerator and brake gains with soft (tanh) limits on a speed error
/// `e = v_aim − v_p`, m/s → m/s².
fn pedal_demand(h: &Habits, e: f64) -> f64 {
    if e >= 0.0 {
        h.a_lim * (h.tr.gain_accel_per_s * e / h.a_lim).tanh()
    } else {
        -h.b_lim * (h.tr.gain_brake_per_s * -e / h.b_lim).tanh()
    }
}

/// Deceleration (or gentle creep) command that brings speed `v` to `v_target` at `s` metres
/// ahead; past the target point it holds the brake.
fn approach(v: f64, s: f64, v_target: f64, gain: f64, hold: f64) -> f64 {
    if s <= 0.0 {
        return if v > v_target + STOPPED_MPS {
            -hold
        } else {
            gain * (v_target - v)
        };
    }
    // Close to the line the driver allows only a crawl, fading to the target at the line.
    let v_allowed = (2.0 * CREEP_DECEL_MPS2 * s)
        .sqrt()
        .min(CREEP_SPEED_MPS)
        .max(v_target);
    if v > v_allowed {
        -(v * v - v_allowed * v_allowed) / (2.0 * s)
    } else {
        gain * (v_allowed - v)
    }
}

/// The recorded samples so far: time, position, speed, and the acceleration of each step
/// (one fewer than the others until [`Trace::into_run`]).
#[derive(Debug, Clone, PartialEq)]
struct Trace {
    t: Vec<f64>,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

impl Trace {
    /// At rest at `x = 0`, `t = 0`, with room for `cap` samples.
    fn at_rest(cap: usize) -> Self {
        let mut tr = Self {
            t: Vec::with_capacity(cap),
            x: Vec::with_capacity(cap),
            v: Vec::with_capacity(cap),
            a: Vec::with_capacity(cap),
        };
        tr.t.push(0.0);
        tr.x.push(0.0);
        tr.v.push(0.0);
        tr
    }

    /// The recorded run: the last sample repeats the last step's acceleration; the advisory,
    /// route channels and error are those at the true position and time.
    fn into_run(
        mut self,
        route: &Route,
        advisory: &Advisory,
        run_id: &str,
        driver_id: &str,
    ) -> Result<Run, DatasetError> {
        self.a.push(self.a.last().copied().unwrap_or(0.0));
        let v_ref: Vec<f64> = self
            .t
            .iter()
            .zip(&self.x)
            .map(|(&t, &x)| advisory.at(t, x))
            .collect();
        let (v_limit, d_tl, phase) = derive::route_channels(route, &self.t, &self.x);
        let err = self.v.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
        let ch = Channels {
            t_s: self.t,
            x_m: self.x,
            v_mps: self.v,
            a_mps2: self.a,
            v_ref_mps: v_ref,
            v_limit_mps: v_limit,
            d_tl_m: d_tl,
            tl_phase: phase,
            err_mps: err,
        };
        Ok(Run::new(run_id, driver_id, ch, &RunRules::default())?)
    }
}

/// One drive in progress: the driver's habits, their state with every stop, the pedal, the
/// attention noise, and what has been recorded.
#[derive(Debug)]
pub(crate) struct Driver<'a> {
    route: &'a Route,
    advisory: &'a Advisory,
    h: Habits,
    attention: Attention,
    signs: Signs,
    lights: Lights,
    pedal: Pedal,
    trace: Trace,
}

impl<'a> Driver<'a> {
    /// At rest at the start; draws the attention noise's initial state.
    pub(crate) fn new(
        setup: &DriveSetup<'a>,
        traits: &CheckedTraits,
        dt: f64,
        rng: &mut impl Rng,
    ) -> Self {
        let h = Habits::new(traits, dt);
        let tr = &h.tr;
        let attention = Attention::new(
            tr.attention_sd_mps,
            tr.attention_tau_s,
            tr.attention_smooth_s,
            dt,
            rng,
        );
        let cap = (setup.route.length_m() / 8.0 / dt) as usize + 16;
        Self {
            route: setup.route,
            advisory: setup.advisory,
            h,
            attention,
            signs: Signs::new(setup.route),
            lights: Lights::new(setup.route),
            pedal: Pedal::new(tr.pedal_lag_s, tr.brake_stiffness, dt),
            trace: Trace::at_rest(cap),
        }
    }

    /// Steps taken.
    pub(crate) fn steps(&self) -> usize {
        self.trace.t.len() - 1
    }

    /// True position, m.
    pub(crate) fn x(&self) -> f64 {
        self.trace.x[self.steps()]
    }

    /// True speed, m/s.
    pub(crate) fn v(&self) -> f64 {
        self.trace.v[self.steps()]
    }

    /// Everything a step changes apart from the recording, which only grows: enough to
    /// [`Driver::restore`] the drive to this point.
    pub(crate) fn snapshot(&self) -> Snapshot {
        Snapshot {
            h: self.h,
            attention: self.attention.clone(),
            signs: self.signs.clone(),
            lights: self.lights.clone(),
            pedal: self.pedal,
            steps: self.steps(),
        }
    }

    /// Back to the state of `snap`, taken from this drive at or before now.
    pub(crate) fn restore(&mut self, snap: &Snapshot) {
        self.h = snap.h;
        self.attention.clone_from(&snap.attention);
        self.signs.clone_from(&snap.signs);
        self.lights.clone_from(&snap.lights);
        self.pedal = snap.pedal;
        let tr = &mut self.trace;
        tr.t.truncate(snap.steps + 1);
        tr.x.truncate(snap.steps + 1);
        tr.v.truncate(snap.steps + 1);
        tr.a.truncate(snap.steps);
    }

    /// The true state now and the state perceived (that of `τ` ago; before any step, or
    /// without delay, the acceleration perceived is the pedal's).
    fn percept(&self) -> Percept {
        let k = self.steps();
        let kp = k.saturating_sub(self.h.delay);
        let tr = &self.trace;
        let ap = tr.a.get(kp).copied().unwrap_or(self.pedal.a);
        Percept::new(
            (tr.t[k], tr.x[k], tr.v[k]),
            (tr.t[kp], tr.x[kp], tr.v[kp], ap),
            self.h.tr.pedal_lag_s,
        )
    }

    /// The same drive from now on with other traits: the habits and the settings of the pedal
    /// and of the attention noise change; the recording, the pedal's acceleration, the
    /// attention noise's state and the plan at every stop are kept.
    pub(crate) fn retune(&mut self, traits: &CheckedTraits) {
        let dt = self.h.dt;
        self.h = Habits::new(traits, dt);
        let tr = &self.h.tr;
        let a = self.pedal.a;
        self.pedal = Pedal::new(tr.pedal_lag_s, tr.brake_stiffness, dt);
        self.pedal.a = a;
        self.attention = self.attention.retuned(
            tr.attention_sd_mps,
            tr.attention_tau_s,
            tr.attention_smooth_s,
            dt,
        );
    }

    /// One step: perceive, follow, stop for signs and lights, work the pedals, judge the near
    /// field by eye, integrate (with the red-light guard), record, and move the noise on.
    pub(crate) fn step(&mut self, rng: &mut impl Rng) {
        let h = self.h;
        let p = self.percept();
        let a_des = follow_demand(&h, &p, self.advisory, self.attention.value());
        let sign = self.signs.constrain(&h, &p, a_des);
        let a_des = self.lights.constrain(self.route, &h, &p, sign.a_des);
        self.pedal.step(a_des, p.v);
        self.pedal.cap(self.lights.near_field(self.route, &h, &p));
        self.pedal.cap(sign_near_field(&h, p.v, sign.near_m));

        let (x, v, dt) = (p.x, p.v, h.dt);
        let mut v_new = (v + self.pedal.a * dt).max(0.0);
        let mut x_new = x + 0.5 * (v + v_new) * dt;
        if let Some((_, sig)) = self.route.next_signal_after(x)
            && let Some(fixed) = red_light_guard(sig, p.t, dt, (x, v), (x_new, v_new))
        {
            (v_new, x_new) = fixed;
            self.pedal.a = (v_new - v) / dt;
        }
        let k = self.steps();
        let tr = &mut self.trace;
        tr.a.push((v_new - v) / dt);
        tr.t.push((k + 1) as f64 * dt);
        tr.x.push(x_new);
        tr.v.push(v_new);

        self.attention.step(rng);
    }
}

/// A drive's state apart from its recording ([`Driver::snapshot`]).
#[derive(Debug, Clone)]
pub(crate) struct Snapshot {
    h: Habits,
    attention: Attention,
    signs: Signs,
    lights: Lights,
    pedal: Pedal,
    steps: usize,
}

/// Follows the advisory along the route once and returns the recorded run.
///
/// Samples sit at `k · dt_s` from a standstill at `x = 0` until the first sample at or past the
/// end of the route. The run never crosses a stop line while its light is red. The traits are
/// checked first ([`DriverTraits::check`]), then the setup.
pub fn drive(
    setup: &DriveSetup<'_>,
    traits: &DriverTraits,
    run_id: &str,
    driver_id: &str,
    rng: &mut impl Rng,
) -> Result<Run, DatasetError> {
    let traits = traits.check()?;
    let (dt, max_steps) = setup.steps()?;
    let length = setup.route.length_m();
    let mut driver = Driver::new(setup, &traits, dt, rng);
    while driver.x() < length {
        if driver.steps() >= max_steps {
            return Err(DatasetError::DriveTimeout {
                run_id: run_id.to_owned(),
                limit_s: setup.max_duration_s,
                x_m: driver.x(),
            });
        }
        driver.step(rng);
    }
    driver
        .trace
        .into_run(setup.route, setup.advisory, run_id, driver_id)
}

#[cfg(test)]
mod fixtures;
#[cfg(test)]
mod tests;
