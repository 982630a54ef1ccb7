//! The virtual human driver: a stochastic, delayed, lagged pedal controller that follows an
//! advisory, stops for red lights (always) and for stop signs (often only nearly).
//!
//! It is structurally unlike the EDM on purpose (reaction delay, preview, a pedal/powertrain
//! lag that makes it a delayed second-order system, coloured attention noise, a stiff brake),
//! so that no EDM calibration can reproduce it exactly. The equations are in
//! `docs/virtual-study.md`.

use rand::Rng;
use traces::{Advisory, Channels, Phase, Route, Run, RunRules, StopKind, derive};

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
/// Advisory speed below which offset and attention noise fade out (nobody wanders at a stop),
/// m/s.
const NOISE_FADE_MPS: f64 = 8.0;
/// Powertrain demand kept at standstill: brake pressure does not accumulate, m/s².
const STANDSTILL_FLOOR_MPS2: f64 = -0.3;

/// One virtual driver's traits for one run. Plain data; [`drive`] checks them.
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

    /// Checks every trait against its physical range.
    pub fn check(&self) -> Result<(), DatasetError> {
        for (v, (name, (lo, hi))) in self.to_array().into_iter().zip(TRAIT_DOMAINS) {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(DatasetError::Config {
                    field: format!("traits.{name}"),
                    value: v,
                    reason: "outside the physical range of this trait",
                });
            }
        }
        Ok(())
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

/// Follows the advisory along the route once and returns the recorded run.
///
/// Samples sit at `k · dt_s` from a standstill at `x = 0` until the first sample at or past the
/// end of the route. The run never crosses a stop line while its light is red.
pub fn drive(
    setup: &DriveSetup<'_>,
    traits: &DriverTraits,
    run_id: &str,
    driver_id: &str,
    rng: &mut impl Rng,
) -> Result<Run, DatasetError> {
    traits.check()?;
    let dt = setup.dt_s;
    if !(dt.is_finite() && dt > 0.0 && dt <= 1.0) {
        return Err(DatasetError::Config {
            field: "dt_s".into(),
            value: dt,
            reason: "must lie in (0, 1] s",
        });
    }
    if !(setup.max_duration_s.is_finite() && setup.max_duration_s >= 60.0) {
        return Err(DatasetError::Config {
            field: "max_duration_s".into(),
            value: setup.max_duration_s,
            reason: "must be ≥ 60 s",
        });
    }
    let route = setup.route;
    let adv = setup.advisory;
    let tr = traits;
    let length = route.length_m();
    let max_steps = (setup.max_duration_s / dt).ceil() as usize;

    let delay = (tr.reaction_s / dt).round() as usize;
    let zeta = tr.aggressiveness;
    let a_lim = (tr.accel_max_mps2 * zeta).min(VEHICLE_ACCEL_MPS2);
    let b_lim = (tr.brake_max_mps2 * zeta).min(VEHICLE_BRAKE_MPS2);
    let b_onset = tr.stop_decel_mps2 * zeta;
    let lag = 1.0 - (-dt / tr.pedal_lag_s).exp();
    let v_floor = if tr.full_stop {
        CREEP_FLOOR_MPS
    } else {
        tr.rolling_speed_mps.max(CREEP_FLOOR_MPS)
    };
    let v_sign = if tr.full_stop {
        0.0
    } else {
        tr.rolling_speed_mps
    };
    let mut attention = Attention::new(
        tr.attention_sd_mps,
        tr.attention_tau_s,
        tr.attention_smooth_s,
        dt,
        rng,
    );

    let signs: Vec<f64> = route
        .stops()
        .iter()
        .filter(|s| s.kind == StopKind::Sign)
        .map(|s| s.x_m)
        .collect();
    let mut sign_state = vec![SignState::Pending; signs.len()];
    let mut plans = vec![LightPlan::Free; route.signals().len()];

    let cap = (length / 8.0 / dt) as usize + 16;
    let mut ts = Vec::with_capacity(cap);
    let mut xs = Vec::with_capacity(cap);
    let mut vs = Vec::with_capacity(cap);
    let mut acc = Vec::with_capacity(cap);
    ts.push(0.0);
    xs.push(0.0);
    vs.push(0.0);
    let mut a_state = 0.0_f64;

    let mut k = 0usize;
    while xs[k] < length {
        if k >= max_steps {
            return Err(DatasetError::DriveTimeout {
                run_id: run_id.to_owned(),
                limit_s: setup.max_duration_s,
                x_m: xs[k],
            });
        }
        let (t, x, v) = (ts[k], xs[k], vs[k]);
        // What the driver perceives: the state τ ago.
        let kp = k.saturating_sub(delay);
        let (tp, xp, vp) = (ts[kp], xs[kp], vs[kp]);

        // Following: aim at the advisory read ahead, plus habit and attention.
        let look = tr.preview_min_m + tr.preview_s * vp;
        let vr = adv.at(tp + tr.preview_s, xp + look);
        let fade = (vr / NOISE_FADE_MPS).clamp(0.0, 1.0);
        let v_aim = (vr + fade * (tr.offset_mps + attention.value())).max(v_floor);
        let e = v_aim - vp;
        let mut a_des = if e >= 0.0 {
            a_lim * (tr.gain_accel_per_s * e / a_lim).tanh()
        } else {
            -b_lim * (tr.gain_brake_per_s * -e / b_lim).tanh()
        };

        // Braking for a stop, the driver feels the deceleration and eases off ahead of the
        // target, extrapolating the perceived speed over the pedal lag.
        let a_p = acc.get(kp).copied().unwrap_or(a_state);
        let v_brake = (vp + a_p.min(0.0) * tr.pedal_lag_s).max(0.0);

        // Stop signs: brake late to the rolling speed (or to a stop, then dwell).
        let mut near_sign = None;
        if let Some(i) =
            (0..signs.len()).find(|&i| sign_state[i] != SignState::Done && signs[i] > xp)
        {
            let s = signs[i] - tr.stop_gap_m - xp;
            if x > signs[i] {
                sign_state[i] = SignState::Done;
            } else if signs[i] - xp <= LOOKAHEAD_M {
                if sign_state[i] == SignState::Pending {
                    let need = (vp * vp - v_sign * v_sign) / (2.0 * s.max(0.1));
                    if s <= NEAR_ZONE_M || need >= b_onset {
                        sign_state[i] = SignState::Engaged { stopped_s: 0.0 };
                    }
                }
                if let SignState::Engaged { stopped_s } = sign_state[i] {
                    a_des = a_des.min(approach(v_brake, s, v_sign, tr.gain_brake_per_s, b_lim));
                    if tr.full_stop {
                        near_sign = Some(signs[i] - tr.stop_gap_m - x);
                    }
                    sign_state[i] = if tr.full_stop {
                        let stopped_s = if v < STOPPED_MPS {
                            stopped_s + dt
                        } else {
                            stopped_s
                        };
                        if stopped_s >= tr.dwell_s {
                            SignState::Done
                        } else {
                            SignState::Engaged { stopped_s }
                        }
                    } else if s <= 1.0 {
                        SignState::Done
                    } else {
                        SignState::Engaged { stopped_s }
                    };
                }
            }
        }
        // Mark every sign already driven past as done.
        for (i, &xs_i) in signs.iter().enumerate() {
            if x > xs_i {
                sign_state[i] = SignState::Done;
            }
        }

        // Lights, as seen τ ago: green goes, red stops, yellow is decided once.
        if let Some((j, sig)) = route.next_signal_after(xp)
            && sig.x_m - xp <= LOOKAHEAD_M
        {
            let seen = sig.state_at(tp);
            let d = sig.x_m - xp;
            plans[j] = match (seen.phase, plans[j]) {
                (Phase::Green, _) => LightPlan::Free,
                (Phase::Yellow, LightPlan::Free) => {
                    // Go when the line is reached comfortably before the red, or when it is
                    // still reached before the red and stopping would need a hard brake
                    // (judged from where the car will be once the driver acts).
                    // A car that is slowing keeps slowing for the dead time (delay + lag).
                    let a_p = a_p.min(0.0);
                    let v_go = (vp + a_p * (tr.reaction_s + tr.pedal_lag_s)).max(0.1);
                    let t_reach = d / v_go;
                    let s_act = d - tr.stop_gap_m - vp * tr.reaction_s;
                    let hard = s_act <= 0.0 || vp * vp / (2.0 * s_act) > YELLOW_HARD_DECEL_MPS2;
                    if t_reach <= seen.time_to_change_s - YELLOW_MARGIN_S
                        || (hard && t_reach <= seen.time_to_change_s)
                    {
                        LightPlan::Go
                    } else {
                        LightPlan::Stop { engaged: false }
                    }
                }
                (Phase::Red, LightPlan::Free | LightPlan::Go) => LightPlan::Stop { engaged: false },
                (_, plan) => plan,
            };
            if let LightPlan::Stop { engaged } = plans[j] {
                let s = d - tr.stop_gap_m;
                let engaged =
                    engaged || s <= NEAR_ZONE_M || vp * vp / (2.0 * s.max(0.1)) >= b_onset;
                plans[j] = LightPlan::Stop { engaged };
                if engaged {
                    a_des = a_des.min(approach(v_brake, s, 0.0, tr.gain_brake_per_s, b_lim));
                }
            }
            if plans[j] == LightPlan::Go {
                // Keep (or gain) the speed that reaches the line before the red, with margin.
                let t_left = seen.time_to_change_s - tr.reaction_s - GO_MARGIN_S;
                let v_need = (d - vp * tr.reaction_s) / t_left.max(0.1);
                let a_go = (tr.gain_accel_per_s * (v_need - vp)).max(GO_ACCEL_MPS2);
                a_des = a_des.max(a_go.min(a_lim));
            }
        }

        // Pedals: lifting the throttle gives the coasting deceleration; anything beyond needs
        // the stiff brake, which over-responds by s_b.
        let coast = COAST0_MPS2 + COAST2_PER_M * v * v;
        let a_cmd = if a_des >= -coast {
            a_des
        } else {
            -coast - tr.brake_stiffness * (-a_des - coast)
        }
        .clamp(-VEHICLE_BRAKE_MPS2, VEHICLE_ACCEL_MPS2);
        a_state += lag * (a_cmd - a_state);
        if v <= 0.0 {
            a_state = a_state.max(STANDSTILL_FLOOR_MPS2);
        }

        // Near field: a light that is red, or yellow and not clearable before red, or one the
        // driver is stopping for, with the stop line so close that stopping needs a hard
        // brake: brake with what is needed.
        if let Some((j, sig)) = route.next_signal_after(x) {
            let s = sig.x_m - GUARD_GAP_M - x;
            let now = sig.state_at(t);
            let must_stop = match now.phase {
                Phase::Red => true,
                Phase::Yellow => {
                    (sig.x_m - x) / v.max(0.1) > now.time_to_change_s
                        || matches!(plans[j], LightPlan::Stop { .. })
                }
                Phase::Green | Phase::None => false,
            };
            if must_stop && s > 0.0 {
                // Judged one step ahead, so that the trigger is not missed between samples.
                let s_next = s - v * dt;
                if s_next <= 0.0 || v * v / (2.0 * s_next) >= NEAR_FIELD_DECEL_MPS2 {
                    a_state = a_state.min(-v * v / (2.0 * s));
                } else if s <= NEAR_CREEP_M {
                    // Creeping up to the line, judged by eye rather than through the delay.
                    let a_near = approach(v, s, 0.0, tr.gain_brake_per_s, b_lim);
                    a_state = a_state.min(a_near);
                }
            }
        }

        // A full stopper judges the last metres to the sign by eye, like a red light.
        if let Some(s) = near_sign
            && s <= NEAR_CREEP_M
        {
            let a_near = approach(v, s, 0.0, tr.gain_brake_per_s, b_lim);
            // A sign is no hard constraint: the eye never asks for more than a firm brake.
            a_state = a_state.min(a_near.max(-NEAR_FIELD_DECEL_MPS2));
        }

        let mut v_new = (v + a_state * dt).max(0.0);
        let mut x_new = x + 0.5 * (v + v_new) * dt;
        // Last-resort guard: never cross a stop line while its light is red.
        if let Some((_, sig)) = route.next_signal_after(x)
            && x_new >= sig.x_m
            && (sig.phase_at(t) == Phase::Red || sig.phase_at(t + dt) == Phase::Red)
        {
            let x_stop = sig.x_m - GUARD_GAP_M;
            v_new = if x >= x_stop {
                0.0
            } else {
                v_new.min((2.0 * (x_stop - x) / dt - v).max(0.0))
            };
            x_new = (x + 0.5 * (v + v_new) * dt).min(x_stop.max(x));
            a_state = (v_new - v) / dt;
        }
        acc.push((v_new - v) / dt);
        ts.push((k + 1) as f64 * dt);
        xs.push(x_new);
        vs.push(v_new);

        attention.step(rng);
        k += 1;
    }
    // The last sample keeps the last step's acceleration.
    acc.push(acc.last().copied().unwrap_or(0.0));

    let v_ref: Vec<f64> = ts.iter().zip(&xs).map(|(&t, &x)| adv.at(t, x)).collect();
    let (v_limit, d_tl, phase) = derive::route_channels(route, &ts, &xs);
    let err = vs.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
    let ch = Channels {
        t_s: ts,
        x_m: xs,
        v_mps: vs,
        a_mps2: acc,
        v_ref_mps: v_ref,
        v_limit_mps: v_limit,
        d_tl_m: d_tl,
        tl_phase: phase,
        err_mps: err,
    };
    Ok(Run::new(run_id, driver_id, ch, &RunRules::default())?)
}
