//! Stop signs: where the driver stands with each sign (pending, engaged with a dwell clock,
//! done), the late, firm braking for the first sign ahead, and a full stopper's last metres
//! judged by eye.

use traces::{Route, StopKind};

use super::{
    Habits, LOOKAHEAD_M, MIN_DIST_M, NEAR_CREEP_M, NEAR_FIELD_DECEL_MPS2, NEAR_ZONE_M, Percept,
    STOPPED_MPS, approach,
};

/// A rolling stopper counts a sign as done within this distance of its stop point, m.
const ROLL_DONE_M: f64 = 1.0;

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
pub(super) struct SignDemand {
    /// The pedal demand after the sign's approach law.
    pub(super) a_des: f64,
    /// For a full stopper braking for a sign: the true distance to the stop point, m (for the
    /// near field).
    pub(super) near_m: Option<f64>,
}

/// The route's stop signs, in order, and where the driver stands with each.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Signs {
    x_m: Vec<f64>,
    state: Vec<SignState>,
}

impl Signs {
    pub(super) fn new(route: &Route) -> Self {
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
    pub(super) fn constrain(&mut self, h: &Habits, p: &Percept, a_des: f64) -> SignDemand {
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
pub(super) fn sign_near_field(h: &Habits, v: f64, near_m: Option<f64>) -> Option<f64> {
    let s = near_m.filter(|&s| s <= NEAR_CREEP_M)?;
    let a_near = approach(v, s, 0.0, h.tr.gain_brake_per_s, h.b_lim);
    // A sign is no hard constraint: the eye never asks for more than a firm brake.
    Some(a_near.max(-NEAR_FIELD_DECEL_MPS2))
}

#[cfg(test)]
mod tests {
    use traces::{RouteSpec, StopSignSpec, ZoneSpec};

    use super::super::fixtures::*;
    use super::super::{DriverTraits, STOPPED_MPS};
    use super::*;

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
}
