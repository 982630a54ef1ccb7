//! The virtual human driver: a stochastic, delayed, lagged pedal controller that follows an
//! advisory, stops for red lights (always) and for stop signs (often only nearly).
//!
//! It is structurally unlike the EDM on purpose (reaction delay, preview, a pedal/powertrain
//! lag that makes it a delayed second-order system, coloured attention noise, a stiff brake),
//! so that no EDM calibration can reproduce it exactly. The equations are in
//! `docs/virtual-study.md`.
//!
//! A drive is a state machine (`Driver`) advanced one step at a time. Each step runs the
//! same phases in the same order, each its own unit:
//!
//! 1. perception: the state `τ` ago (`Percept`);
//! 2. following: the aimed speed and the pedal demand it asks for (`follow_demand`);
//! 3. stop signs (`Signs`, each in a `SignState`);
//! 4. lights as seen `τ` late (`Lights`, each in a `LightPlan`);
//! 5. the pedals: stiff brake and powertrain lag (`Pedal`);
//! 6. the near field, judged by eye without the delay (`Lights::near_field`,
//!    `sign_near_field`);
//! 7. integration and the red-light guard (`red_light_guard`).
//!
//! The only random draws are the attention noise's (its initial state when the drive starts,
//! then one draw at the end of every step): a given seed gives the same drive bit for bit.

use rand::Rng;
use traces::{
    Advisory, Channels, LightState, Phase, Route, Run, RunRules, Signal, StopKind, derive,
};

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
/// Deceleration with both pedals released: rolling resistance and engine braking (constant)
/// plus aerodynamic drag (∝ v²).
const COAST0_MPS2: f64 = 0.12;
const COAST2_PER_M: f64 = 0.0005;
/// A driver who is not held by a stop never aims below this, so nobody stalls, m/s.
const CREEP_FLOOR_MPS: f64 = 0.5;
/// Creeping up to a stop line: at most this speed, and a deceleration of this to the line.
const CREEP_SPEED_MPS: f64 = 1.5;
const CREEP_DECEL_MPS2: f64 = 0.5;
/// Speed below which the vehicle counts as stopped, m/s.
const STOPPED_MPS: f64 = 0.05;
/// Stops farther ahead than this are not yet considered, m.
const LOOKAHEAD_M: f64 = 300.0;
/// On yellow the driver goes on only if, at constant speed, they reach the line this long
/// before the red, s.
const YELLOW_MARGIN_S: f64 = 1.0;
/// On yellow, a stop needing more than this counts as hard: the driver goes on if they can
/// still reach the line before the red, m/s².
const YELLOW_HARD_DECEL_MPS2: f64 = 3.5;
/// Time margin before the red a driver crossing on yellow keeps, s.
const GO_MARGIN_S: f64 = 0.5;
/// Acceleration held at least while crossing on yellow, m/s².
const GO_ACCEL_MPS2: f64 = 0.3;
/// Where the last-resort guard stops a vehicle before a red light's stop line, m.
const GUARD_GAP_M: f64 = 0.3;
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
/// A rolling stopper counts a sign as done within this distance of its stop point, m.
const ROLL_DONE_M: f64 = 1.0;
/// Advisory speed below which offset and attention noise fade out (nobody wanders at a stop),
/// m/s.
const NOISE_FADE_MPS: f64 = 8.0;
/// Powertrain demand kept at standstill: brake pressure does not accumulate, m/s².
const STANDSTILL_FLOOR_MPS2: f64 = -0.3;
/// Floors that keep the stop and yellow formulas finite at the line or at rest (m, m/s, s).
const MIN_DIST_M: f64 = 0.1;
const MIN_SPEED_MPS: f64 = 0.1;
const MIN_TIME_S: f64 = 0.1;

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
    fn steps(&self) -> Result<(f64, usize), DatasetError> {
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

/// Where the driver stands with a stop sign.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SignState {
    /// Ahead, not yet braking for it.
    Pending,
    /// Braking for it; `stopped_s` counts the dwell of a full stop.
    Engaged { stopped_s: f64 },
    /// Dealt with (stopped or rolled through): no longer constrains the driver.
    Done,
}

impl SignState {
    /// A pending sign is engaged once the constant deceleration to `v_sign` at the stop point
    /// `s` metres ahead reaches the braking onset, or within the near zone.
    fn engage(self, h: &Habits, s: f64, vp: f64) -> Self {
        if self != Self::Pending {
            return self;
        }
        let need = (vp * vp - h.v_sign * h.v_sign) / (2.0 * s.max(MIN_DIST_M));
        if s <= NEAR_ZONE_M || need >= h.b_onset {
            Self::Engaged { stopped_s: 0.0 }
        } else {
            self
        }
    }

    /// After a step spent engaged at perceived distance `s` and true speed `v`: a full stopper
    /// counts the time stopped and is done after the dwell; a rolling stopper is done within
    /// [`ROLL_DONE_M`] of the stop point.
    fn after_engaged(stopped_s: f64, h: &Habits, s: f64, v: f64) -> Self {
        if h.tr.full_stop {
            let stopped_s = if v < STOPPED_MPS {
                stopped_s + h.dt
            } else {
                stopped_s
            };
            if stopped_s >= h.tr.dwell_s {
                Self::Done
            } else {
                Self::Engaged { stopped_s }
            }
        } else if s <= ROLL_DONE_M {
            Self::Done
        } else {
            Self::Engaged { stopped_s }
        }
    }
}

/// What the stop signs ask of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SignDemand {
    /// The pedal demand after the sign's approach law.
    a_des: f64,
    /// For a full stopper braking for a sign: the true distance to the stop point, m (for the
    /// near field).
    near_m: Option<f64>,
}

/// The route's stop signs, in order, and where the driver stands with each.
#[derive(Debug, Clone, PartialEq)]
struct Signs {
    x_m: Vec<f64>,
    state: Vec<SignState>,
}

impl Signs {
    fn new(route: &Route) -> Self {
        let x_m: Vec<f64> = route
            .stops()
            .iter()
            .filter(|s| s.kind == StopKind::Sign)
            .map(|s| s.x_m)
            .collect();
        let state = vec![SignState::Pending; x_m.len()];
        Self { x_m, state }
    }

    /// The first sign not yet done that the driver perceives ahead constrains the demand:
    /// brake late to the rolling speed (or to a stop, then dwell). Signs the car has passed
    /// are done.
    fn constrain(&mut self, h: &Habits, p: &Percept, a_des: f64) -> SignDemand {
        let mut out = SignDemand {
            a_des,
            near_m: None,
        };
        if let Some(i) =
            (0..self.x_m.len()).find(|&i| self.state[i] != SignState::Done && self.x_m[i] > p.xp)
        {
            let x_sign = self.x_m[i];
            let s = x_sign - h.tr.stop_gap_m - p.xp;
            if p.x > x_sign {
                self.state[i] = SignState::Done;
            } else if x_sign - p.xp <= LOOKAHEAD_M {
                self.state[i] = self.state[i].engage(h, s, p.vp);
                if let SignState::Engaged { stopped_s } = self.state[i] {
                    out.a_des = out.a_des.min(approach(
                        p.v_brake,
                        s,
                        h.v_sign,
                        h.tr.gain_brake_per_s,
                        h.b_lim,
                    ));
                    if h.tr.full_stop {
                        out.near_m = Some(x_sign - h.tr.stop_gap_m - p.x);
                    }
                    self.state[i] = SignState::after_engaged(stopped_s, h, s, p.v);
                }
            }
        }
        for (state, &x_sign) in self.state.iter_mut().zip(&self.x_m) {
            if p.x > x_sign {
                *state = SignState::Done;
            }
        }
        out
    }
}

/// A full stopper judges the last metres to a sign's stop point (`near_m` ahead, true
/// position) by eye, like a red light: the approach law, never more than a firm brake. Caps
/// the pedal state.
fn sign_near_field(h: &Habits, v: f64, near_m: Option<f64>) -> Option<f64> {
    let s = near_m.filter(|&s| s <= NEAR_CREEP_M)?;
    let a_near = approach(v, s, 0.0, h.tr.gain_brake_per_s, h.b_lim);
    // A sign is no hard constraint: the eye never asks for more than a firm brake.
    Some(a_near.max(-NEAR_FIELD_DECEL_MPS2))
}

/// What the driver has decided about a light.
#[derive(Debug, Clone, Copy, PartialEq)]
enum LightPlan {
    /// Green as far as the driver knows.
    Free,
    /// Crossing on yellow.
    Go,
    /// Stopping (red, or a yellow too late to clear); `engaged` once braking started.
    Stop { engaged: bool },
}

impl LightPlan {
    /// The plan after seeing the light in state `seen`, `d` metres ahead: green goes, red
    /// stops, yellow is decided once ([`yellow_decision`]).
    fn next(self, h: &Habits, p: &Percept, d: f64, seen: LightState) -> Self {
        match (seen.phase, self) {
            (Phase::Green, _) => Self::Free,
            (Phase::Yellow, Self::Free) => yellow_decision(h, p, d, seen.time_to_change_s),
            (Phase::Red, Self::Free | Self::Go) => Self::Stop { engaged: false },
            (_, plan) => plan,
        }
    }
}

/// Yellow, `d` metres ahead, red in `to_red_s`: go when the line is reached comfortably before
/// the red, or when it is still reached before the red and stopping would need a hard brake
/// (judged from where the car will be once the driver acts); else stop.
fn yellow_decision(h: &Habits, p: &Percept, d: f64, to_red_s: f64) -> LightPlan {
    let tr = &h.tr;
    // A car that is slowing keeps slowing for the dead time (delay + lag).
    let a_p = p.ap.min(0.0);
    let v_go = (p.vp + a_p * (tr.reaction_s + tr.pedal_lag_s)).max(MIN_SPEED_MPS);
    let t_reach = d / v_go;
    let s_act = d - tr.stop_gap_m - p.vp * tr.reaction_s;
    let hard = s_act <= 0.0 || p.vp * p.vp / (2.0 * s_act) > YELLOW_HARD_DECEL_MPS2;
    if t_reach <= to_red_s - YELLOW_MARGIN_S || (hard && t_reach <= to_red_s) {
        LightPlan::Go
    } else {
        LightPlan::Stop { engaged: false }
    }
}

/// Crossing on yellow, `d` metres ahead, red in `to_red_s`: keep (or gain) the speed that
/// reaches the line [`GO_MARGIN_S`] before the red, at least [`GO_ACCEL_MPS2`].
fn go_demand(h: &Habits, p: &Percept, d: f64, to_red_s: f64) -> f64 {
    let tr = &h.tr;
    let t_left = to_red_s - tr.reaction_s - GO_MARGIN_S;
    let v_need = (d - p.vp * tr.reaction_s) / t_left.max(MIN_TIME_S);
    (tr.gain_accel_per_s * (v_need - p.vp)).max(GO_ACCEL_MPS2)
}

/// The driver's plan for every light of the route.
#[derive(Debug, Clone, PartialEq)]
struct Lights {
    plans: Vec<LightPlan>,
}

impl Lights {
    fn new(route: &Route) -> Self {
        Self {
            plans: vec![LightPlan::Free; route.signals().len()],
        }
    }

    /// The next light, as seen `τ` late within the look-ahead, updates its plan and
    /// constrains the demand: stopping follows the approach law once engaged, going keeps the
    /// speed that clears the line.
    fn constrain(&mut self, route: &Route, h: &Habits, p: &Percept, a_des: f64) -> f64 {
        let Some((j, sig)) = route.next_signal_after(p.xp) else {
            return a_des;
        };
        if sig.x_m - p.xp > LOOKAHEAD_M {
            return a_des;
        }
        let seen = sig.state_at(p.tp);
        let d = sig.x_m - p.xp;
        let mut a_des = a_des;
        self.plans[j] = self.plans[j].next(h, p, d, seen);
        if let LightPlan::Stop { engaged } = self.plans[j] {
            let s = d - h.tr.stop_gap_m;
            let engaged =
                engaged || s <= NEAR_ZONE_M || p.vp * p.vp / (2.0 * s.max(MIN_DIST_M)) >= h.b_onset;
            self.plans[j] = LightPlan::Stop { engaged };
            if engaged {
                a_des = a_des.min(approach(p.v_brake, s, 0.0, h.tr.gain_brake_per_s, h.b_lim));
            }
        }
        if self.plans[j] == LightPlan::Go {
            a_des = a_des.max(go_demand(h, p, d, seen.time_to_change_s).min(h.a_lim));
        }
        a_des
    }

    /// Near field, without the delay: before a light that is red, or yellow and not clearable
    /// at the current speed, or yellow and being stopped for, brake with exactly `v²/(2s)` if
    /// stopping [`GUARD_GAP_M`] before the line needs [`NEAR_FIELD_DECEL_MPS2`] by the next
    /// step; within [`NEAR_CREEP_M`], the approach law on the true position. Caps the pedal
    /// state.
    fn near_field(&self, route: &Route, h: &Habits, p: &Percept) -> Option<f64> {
        let (j, sig) = route.next_signal_after(p.x)?;
        let (x, v) = (p.x, p.v);
        let s = sig.x_m - GUARD_GAP_M - x;
        let now = sig.state_at(p.t);
        let must_stop = match now.phase {
            Phase::Red => true,
            Phase::Yellow => {
                (sig.x_m - x) / v.max(MIN_SPEED_MPS) > now.time_to_change_s
                    || matches!(self.plans[j], LightPlan::Stop { .. })
            }
            Phase::Green | Phase::None => false,
        };
        if !(must_stop && s > 0.0) {
            return None;
        }
        // Judged one step ahead, so that the trigger is not missed between samples.
        let s_next = s - v * h.dt;
        if s_next <= 0.0 || v * v / (2.0 * s_next) >= NEAR_FIELD_DECEL_MPS2 {
            Some(-v * v / (2.0 * s))
        } else if s <= NEAR_CREEP_M {
            // Creeping up to the line, judged by eye rather than through the delay.
            Some(approach(v, s, 0.0, h.tr.gain_brake_per_s, h.b_lim))
        } else {
            None
        }
    }
}

/// Pedals and powertrain: the stiff brake turns the demand into a command, and a first-order
/// lag (exact discretization) turns the command into the acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pedal {
    /// The acceleration the powertrain delivers, m/s².
    a: f64,
    /// Lag step `1 − exp(−dt/T_lag)`.
    lag: f64,
    /// Brake over-response s_b.
    stiffness: f64,
}

impl Pedal {
    /// At rest, with lag `lag_s` and brake stiffness `stiffness` at step `dt`.
    fn new(lag_s: f64, stiffness: f64, dt: f64) -> Self {
        Self {
            a: 0.0,
            lag: 1.0 - (-dt / lag_s).exp(),
            stiffness,
        }
    }

    /// Coasting deceleration at speed `v` with both pedals released, m/s² (positive).
    fn coast(v: f64) -> f64 {
        COAST0_MPS2 + COAST2_PER_M * v * v
    }

    /// The command for demand `a_des` at speed `v`: lifting the throttle gives the coasting
    /// deceleration; anything beyond needs the stiff brake, which over-responds by s_b;
    /// clamped to what the vehicle can do.
    fn command(&self, a_des: f64, v: f64) -> f64 {
        let coast = Self::coast(v);
        if a_des >= -coast {
            a_des
        } else {
            -coast - self.stiffness * (-a_des - coast)
        }
        .clamp(-VEHICLE_BRAKE_MPS2, VEHICLE_ACCEL_MPS2)
    }

    /// One step towards the command for `a_des` at speed `v`; at standstill brake pressure
    /// does not accumulate below [`STANDSTILL_FLOOR_MPS2`].
    fn step(&mut self, a_des: f64, v: f64) {
        let a_cmd = self.command(a_des, v);
        self.a += self.lag * (a_cmd - self.a);
        if v <= 0.0 {
            self.a = self.a.max(STANDSTILL_FLOOR_MPS2);
        }
    }

    /// The near field overrides the lag: at most `cap`.
    fn cap(&mut self, cap: Option<f64>) {
        if let Some(c) = cap {
            self.a = self.a.min(c);
        }
    }
}

/// Last-resort guard: if the step from `(x, v)` to `(x_new, v_new)` would put the car at or
/// past the stop line of `sig` while it is red at either end of the step, the step is
/// shortened so the car stops [`GUARD_GAP_M`] before the line. Returns the corrected
/// `(v_new, x_new)`, or `None` when the step is fine.
fn red_light_guard(
    sig: &Signal,
    t: f64,
    dt: f64,
    (x, v): (f64, f64),
    (x_new, v_new): (f64, f64),
) -> Option<(f64, f64)> {
    let red = sig.phase_at(t) == Phase::Red || sig.phase_at(t + dt) == Phase::Red;
    if !(x_new >= sig.x_m && red) {
        return None;
    }
    let x_stop = sig.x_m - GUARD_GAP_M;
    let v_new = if x >= x_stop {
        0.0
    } else {
        v_new.min((2.0 * (x_stop - x) / dt - v).max(0.0))
    };
    let x_new = (x + 0.5 * (v + v_new) * dt).min(x_stop.max(x));
    Some((v_new, x_new))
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
struct Driver<'a> {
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
    fn new(setup: &DriveSetup<'a>, traits: &CheckedTraits, dt: f64, rng: &mut impl Rng) -> Self {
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
    fn steps(&self) -> usize {
        self.trace.t.len() - 1
    }

    /// True position, m.
    fn x(&self) -> f64 {
        self.trace.x[self.steps()]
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

    /// One step: perceive, follow, stop for signs and lights, work the pedals, judge the near
    /// field by eye, integrate (with the red-light guard), record, and move the noise on.
    fn step(&mut self, rng: &mut impl Rng) {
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
mod tests {
    use traces::{RouteSpec, SignalSpec, StopSignSpec, ZoneSpec};

    use super::*;

    const DT: f64 = 0.1;

    /// A calm driver with central traits (as in `tests/study_driver.rs`).
    fn quiet() -> DriverTraits {
        DriverTraits {
            reaction_s: 1.0,
            preview_s: 2.0,
            preview_min_m: 5.0,
            gain_accel_per_s: 0.45,
            gain_brake_per_s: 0.55,
            accel_max_mps2: 2.0,
            brake_max_mps2: 2.5,
            aggressiveness: 1.0,
            pedal_lag_s: 0.5,
            offset_mps: 0.0,
            attention_sd_mps: 0.0,
            attention_tau_s: 6.0,
            attention_smooth_s: 5.0,
            brake_stiffness: 1.3,
            stop_decel_mps2: 2.0,
            rolling_speed_mps: 1.5,
            stop_gap_m: 2.0,
            dwell_s: 1.0,
            full_stop: false,
        }
    }

    fn habits(t: DriverTraits) -> Habits {
        Habits::new(&t.check().unwrap(), DT)
    }

    /// Perfect perception (no delay, no pedal lag felt) at `(t, x, v)`.
    fn seen_now(t: f64, x: f64, v: f64) -> Percept {
        Percept::new((t, x, v), (t, x, v, 0.0), 0.5)
    }

    /// 600 m at 20 m/s with a stop sign at 300 m.
    fn sign_road() -> Route {
        RouteSpec {
            name: "sign".into(),
            length_m: 600.0,
            zones: vec![ZoneSpec {
                start_m: 0.0,
                end_m: 600.0,
                limit_mps: Some(20.0),
                limit_mph: None,
            }],
            stop_signs: vec![StopSignSpec { x_m: 300.0 }],
            signals: vec![],
        }
        .check()
        .unwrap()
    }

    /// 200 m with a light at 100 m: green 0–30 s, yellow 30–33 s, red 33–60 s.
    fn light_road() -> Route {
        RouteSpec {
            name: "light".into(),
            length_m: 200.0,
            zones: vec![ZoneSpec {
                start_m: 0.0,
                end_m: 200.0,
                limit_mps: Some(20.0),
                limit_mph: None,
            }],
            stop_signs: vec![],
            signals: vec![SignalSpec {
                x_m: 100.0,
                green_s: 30.0,
                yellow_s: 3.0,
                red_s: 27.0,
                cycle_s: None,
                offset_s: 0.0,
            }],
        }
        .check()
        .unwrap()
    }

    /// One step of an ideal car through the sign part alone: no delay and no lag, the demand
    /// (cruise at 10 m/s, then the sign's law and near field) is the acceleration.
    #[derive(Debug, Clone, Copy)]
    struct SignStep {
        x: f64,
        v: f64,
        state: SignState,
    }

    fn through_sign(traits: DriverTraits) -> Vec<SignStep> {
        let h = habits(traits);
        let mut signs = Signs::new(&sign_road());
        let (mut t, mut x, mut v) = (0.0, 200.0, 10.0);
        let mut out = Vec::new();
        while x < 400.0 && t < 120.0 {
            let d = signs.constrain(&h, &seen_now(t, x, v), h.tr.gain_accel_per_s * (10.0 - v));
            let a = sign_near_field(&h, v, d.near_m).map_or(d.a_des, |c| d.a_des.min(c));
            let v_new = (v + a * DT).max(0.0);
            x += 0.5 * (v + v_new) * DT;
            v = v_new;
            t += DT;
            out.push(SignStep {
                x,
                v,
                state: signs.state[0],
            });
        }
        out
    }

    #[test]
    fn check_returns_the_traits_or_names_the_bad_one() {
        assert_eq!(quiet().check().unwrap().raw(), &quiet());
        let bad = DriverTraits {
            brake_stiffness: 0.9,
            ..quiet()
        };
        match bad.check() {
            Err(DatasetError::Config { field, value, .. }) => {
                assert_eq!(field, "traits.brake_stiffness");
                assert_eq!(value, 0.9);
            }
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn habits_scale_and_cap_the_limits() {
        let h = habits(DriverTraits {
            aggressiveness: 1.25,
            accel_max_mps2: 3.0,
            brake_max_mps2: 2.0,
            ..quiet()
        });
        assert_eq!(h.delay, 10);
        assert_eq!(h.a_lim, VEHICLE_ACCEL_MPS2); // 3.75 capped
        assert_eq!(h.b_lim, 2.5);
        assert_eq!(h.b_onset, 2.5);
        assert_eq!(h.v_floor, 1.5); // a rolling stopper's floor is their rolling speed
        assert_eq!(h.v_sign, 1.5);
        let full = habits(DriverTraits {
            full_stop: true,
            ..quiet()
        });
        assert_eq!((full.v_floor, full.v_sign), (CREEP_FLOOR_MPS, 0.0));
    }

    #[test]
    fn pedal_demand_is_soft_limited() {
        let h = habits(quiet());
        // 2·tanh(0.45·2/2) and −2.5·tanh(0.55·4/2.5).
        assert!((pedal_demand(&h, 2.0) - 0.843_798_010_500_015_8).abs() < 1e-15);
        assert!((pedal_demand(&h, -4.0) + 1.766_048_300_993_088_3).abs() < 1e-15);
        assert!((pedal_demand(&h, 1e3) - 2.0).abs() < 1e-12);
        assert!((pedal_demand(&h, -1e3) + 2.5).abs() < 1e-12);
    }

    #[test]
    fn follow_demand_reads_the_advisory_at_the_preview_point() {
        let h = habits(DriverTraits {
            offset_mps: 1.0,
            ..quiet()
        });
        // 10 m/s up to 40 m, 20 m/s from 41 m; at 10 m/s the preview point is 5 + 2·10 = 25 m
        // ahead, so a driver at 10 m reads 10 m/s and one at 20 m reads 20 m/s.
        let adv = Advisory::new(
            traces::AdvisoryBasis::Position,
            vec![0.0, 40.0, 41.0],
            vec![10.0, 10.0, 20.0],
        )
        .unwrap();
        // Aim 10 + 1 (offset, full weight above 8 m/s): error 1 m/s.
        let at10 = follow_demand(&h, &seen_now(0.0, 10.0, 10.0), &adv, 0.0);
        assert!((at10 - pedal_demand(&h, 1.0)).abs() < 1e-15);
        let at20 = follow_demand(&h, &seen_now(0.0, 20.0, 10.0), &adv, 0.5);
        assert!((at20 - pedal_demand(&h, 11.5)).abs() < 1e-15);
    }

    #[test]
    fn approach_law_values() {
        // Faster than the crawl allows at 8 m: constant deceleration to 1.5 m/s there.
        assert_eq!(approach(4.0, 8.0, 0.0, 0.55, 2.5), -(16.0 - 2.25) / 16.0);
        // Slower: creep up at the brake gain.
        assert!((approach(1.0, 8.0, 0.0, 0.55, 2.5) - 0.275).abs() < 1e-15);
        // At 0.5 m the crawl allows sqrt(2·0.5·0.5) m/s.
        let allowed = 0.5_f64.sqrt();
        let a = approach(1.0, 0.5, 0.0, 0.55, 2.5);
        assert!((a + (1.0 - allowed * allowed) / 1.0).abs() < 1e-15);
        // Past the point: hold the brake, or settle on the target.
        assert_eq!(approach(1.0, -0.1, 0.0, 0.55, 2.5), -2.5);
        assert!((approach(0.02, -0.1, 0.0, 0.55, 2.5) + 0.011).abs() < 1e-15);
    }

    #[test]
    fn pedal_lag_step_response_is_first_order() {
        let mut p = Pedal::new(0.5, 1.3, DT);
        p.step(1.0, 10.0);
        assert!((p.a - (1.0 - (-0.2_f64).exp())).abs() < 1e-15);
        assert!((p.a - 0.181_269_246_922_018_18).abs() < 1e-15);
        for _ in 1..10 {
            p.step(1.0, 10.0);
        }
        // After 10 steps of 0.1 s with T_lag = 0.5 s: 1 − e^−2.
        assert!((p.a - 0.864_664_716_763_387_3).abs() < 1e-12, "{}", p.a);
    }

    #[test]
    fn stiff_brake_over_responds_beyond_coasting() {
        let p = Pedal::new(0.5, 1.3, DT);
        // Coasting at 10 m/s: 0.12 + 0.0005·100 = 0.17 m/s².
        assert!((Pedal::coast(10.0) - 0.17).abs() < 1e-15);
        assert_eq!(p.command(-0.1, 10.0), -0.1);
        assert!((p.command(-2.0, 10.0) + (0.17 + 1.3 * 1.83)).abs() < 1e-12);
        assert_eq!(p.command(-10.0, 10.0), -VEHICLE_BRAKE_MPS2);
        assert_eq!(p.command(5.0, 0.0), VEHICLE_ACCEL_MPS2);
    }

    #[test]
    fn standstill_floor_and_near_field_cap() {
        let mut p = Pedal::new(0.5, 1.3, DT);
        p.step(-5.0, 0.0);
        assert_eq!(p.a, STANDSTILL_FLOOR_MPS2);
        p.cap(Some(-1.0));
        assert_eq!(p.a, -1.0);
        p.cap(None);
        p.cap(Some(0.0));
        assert_eq!(p.a, -1.0);
    }

    #[test]
    fn full_stopper_stops_at_the_stop_point_dwells_and_goes() {
        let traits = DriverTraits {
            full_stop: true,
            ..quiet()
        };
        let steps = through_sign(traits);
        // Engaged where stopping from 10 m/s needs the onset 2 m/s²: 25 m before the stop point.
        let engaged = steps
            .iter()
            .position(|s| matches!(s.state, SignState::Engaged { .. }))
            .unwrap();
        let x_engaged = steps[engaged - 1].x;
        assert!(
            (272.0..=273.0).contains(&x_engaged),
            "engaged at {x_engaged} m"
        );
        // Comes to rest within 1 m of the stop point (298 m), never past the line.
        let stop = steps.iter().position(|s| s.v < STOPPED_MPS).unwrap();
        let x_stop = steps[stop].x;
        assert!((x_stop - 298.0).abs() <= 1.0, "stopped at {x_stop} m");
        assert!(steps[..stop].iter().all(|s| s.x < 300.0));
        // Done after the dwell, then drives on. The dwell clock adds dt per stopped step: ten
        // steps of 0.1 s sum to 0.999… s, so the 1 s dwell ends after the eleventh.
        let done = steps
            .iter()
            .position(|s| s.state == SignState::Done)
            .unwrap();
        assert_eq!(done - stop, 11);
        assert!(steps[stop..done].iter().all(|s| s.v < STOPPED_MPS));
        assert!(steps.last().unwrap().x >= 400.0);
    }

    #[test]
    fn rolling_stopper_rolls_through_at_the_rolling_speed() {
        let steps = through_sign(quiet());
        let near: Vec<&SignStep> = steps
            .iter()
            .filter(|s| (290.0..300.0).contains(&s.x))
            .collect();
        let v_min = near.iter().map(|s| s.v).fold(f64::INFINITY, f64::min);
        // Engaged at the 2 m/s² onset, the law brakes at about 2 m/s² towards 1.5 m/s at the
        // stop point, and the sign is done 1 m before it: sqrt(1.5² + 2·2·1) = 2.5 m/s there.
        assert!((1.5..=2.5).contains(&v_min), "slowest {v_min} m/s");
        // Done within 1 m of the stop point (298 m).
        let done = steps
            .iter()
            .position(|s| s.state == SignState::Done)
            .unwrap();
        let x_done = steps[done - 1].x;
        assert!((297.0..=298.0).contains(&x_done), "done at {x_done} m");
    }

    #[test]
    fn yellow_is_decided_by_reach_time_and_braking_need() {
        let h = habits(quiet());
        let p = seen_now(0.0, 0.0, 15.0);
        // 20 m at 15 m/s: 1.33 s ≤ 3 − 1 s: go.
        assert_eq!(yellow_decision(&h, &p, 20.0, 3.0), LightPlan::Go);
        // 100 m: 6.7 s, and stopping from 83 m needs only 1.36 m/s²: stop.
        assert_eq!(
            yellow_decision(&h, &p, 100.0, 3.0),
            LightPlan::Stop { engaged: false }
        );
        // 40 m, red in 2.8 s: 2.67 s misses the margin, but stopping from 23 m would need
        // 4.9 m/s² > 3.5: go.
        assert_eq!(yellow_decision(&h, &p, 40.0, 2.8), LightPlan::Go);
        // The same when the red comes before the line is reached: stop.
        assert_eq!(
            yellow_decision(&h, &p, 40.0, 2.5),
            LightPlan::Stop { engaged: false }
        );
    }

    #[test]
    fn light_plans_follow_the_phase() {
        let h = habits(quiet());
        let p = seen_now(0.0, 0.0, 15.0);
        let green = LightState {
            phase: Phase::Green,
            time_to_change_s: 5.0,
        };
        let yellow = LightState {
            phase: Phase::Yellow,
            time_to_change_s: 3.0,
        };
        let red = LightState {
            phase: Phase::Red,
            time_to_change_s: 20.0,
        };
        let stop = LightPlan::Stop { engaged: true };
        assert_eq!(stop.next(&h, &p, 20.0, green), LightPlan::Free);
        assert_eq!(LightPlan::Free.next(&h, &p, 20.0, yellow), LightPlan::Go);
        // Decided once: a yellow seen again keeps the plan.
        assert_eq!(stop.next(&h, &p, 20.0, yellow), stop);
        assert_eq!(
            LightPlan::Go.next(&h, &p, 20.0, red),
            LightPlan::Stop { engaged: false }
        );
        assert_eq!(stop.next(&h, &p, 20.0, red), stop);
        // Crossing: (20 − 15·1)/(3 − 1 − 0.5) = 3.33 m/s needed; 0.45·(3.33 − 15) < 0.3.
        assert_eq!(go_demand(&h, &p, 20.0, 3.0), GO_ACCEL_MPS2);
        let slow = seen_now(0.0, 0.0, 5.0);
        let need = (40.0 - 5.0) / 1.5;
        assert!((go_demand(&h, &slow, 40.0, 3.0) - 0.45 * (need - 5.0)).abs() < 1e-12);
    }

    #[test]
    fn lights_engage_a_stop_at_the_onset() {
        let route = light_road();
        let h = habits(quiet());
        let mut lights = Lights::new(&route);
        // Red at 40 s; 60 m ahead at 10 m/s: 100/(2·58) < 2 m/s², not yet braking.
        let far = seen_now(40.0, 40.0, 10.0);
        assert_eq!(lights.constrain(&route, &h, &far, 0.3), 0.3);
        assert_eq!(lights.plans[0], LightPlan::Stop { engaged: false });
        // 20 m ahead: engaged, the approach law from 18 m.
        let near = seen_now(40.0, 80.0, 10.0);
        let a = lights.constrain(&route, &h, &near, 0.3);
        assert_eq!(a, -(100.0 - 2.25) / 36.0);
        assert_eq!(lights.plans[0], LightPlan::Stop { engaged: true });
        // Green, or beyond the look-ahead: no constraint.
        let mut fresh = Lights::new(&route);
        assert_eq!(
            fresh.constrain(&route, &h, &seen_now(0.0, 80.0, 10.0), 0.3),
            0.3
        );
        assert_eq!(fresh.plans[0], LightPlan::Free);
    }

    #[test]
    fn near_field_brakes_exactly_for_a_close_red() {
        let route = light_road();
        let h = habits(quiet());
        let lights = Lights::new(&route);
        // Red, 5 m before the line at 10 m/s: v²/(2·4.7 m).
        let a = lights
            .near_field(&route, &h, &seen_now(40.0, 95.0, 10.0))
            .unwrap();
        assert!((a + 10.638_297_872_340_425).abs() < 1e-12);
        // Creeping within 3 m: the approach law on the true position.
        let creep = lights
            .near_field(&route, &h, &seen_now(40.0, 98.0, 0.5))
            .unwrap();
        assert_eq!(
            creep,
            approach(0.5, 100.0 - GUARD_GAP_M - 98.0, 0.0, 0.55, 2.5)
        );
        // Green: nothing.
        assert_eq!(
            lights.near_field(&route, &h, &seen_now(0.0, 95.0, 10.0)),
            None
        );
    }

    #[test]
    fn guard_stops_the_car_before_a_red_line() {
        let route = light_road();
        let sig = &route.signals()[0];
        // Red at 40 s: a step from 99 m at 10 m/s would reach 100 m.
        let (v, x) = red_light_guard(sig, 40.0, DT, (99.0, 10.0), (100.0, 10.0)).unwrap();
        assert!((v - 4.0).abs() < 1e-9, "{v}");
        assert!(x <= 99.7 && (x - 99.7).abs() < 1e-9, "{x}");
        // Already at the guard point: stopped on the spot.
        assert_eq!(
            red_light_guard(sig, 40.0, DT, (99.8, 1.0), (100.0, 1.0)),
            Some((0.0, 99.8))
        );
        // Green, or not reaching the line: untouched.
        assert_eq!(
            red_light_guard(sig, 0.0, DT, (99.0, 10.0), (100.0, 10.0)),
            None
        );
        assert_eq!(
            red_light_guard(sig, 40.0, DT, (98.0, 10.0), (99.0, 10.0)),
            None
        );
    }

    #[test]
    fn setup_steps_are_checked() {
        let route = light_road();
        let adv = Advisory::new(traces::AdvisoryBasis::Position, vec![0.0], vec![5.0]).unwrap();
        let setup = DriveSetup {
            route: &route,
            advisory: &adv,
            dt_s: 0.1,
            max_duration_s: 60.0,
        };
        assert_eq!(setup.steps().unwrap(), (0.1, 600));
        for (dt, max, field) in [(1.5, 60.0, "dt_s"), (0.1, 59.0, "max_duration_s")] {
            let bad = DriveSetup {
                dt_s: dt,
                max_duration_s: max,
                ..setup
            };
            match bad.steps() {
                Err(DatasetError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("expected a config error, got {other:?}"),
            }
        }
    }
}
