//! Shared by the unit tests of the driver's parts: the step, a calm driver, its habits, a percept
//! without delay and a road with one light.

use traces::{RouteSpec, SignalSpec, ZoneSpec};

use super::*;

/// The step of the unit tests, s.
pub(super) const DT: f64 = 0.1;

/// A calm driver with central traits (as in `tests/it/study_driver.rs`).
pub(super) fn quiet() -> DriverTraits {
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

pub(super) fn habits(t: DriverTraits) -> Habits {
    Habits::new(&t.check().unwrap(), DT)
}

/// Perfect perception (no delay, no pedal lag felt) at `(t, x, v)`.
pub(super) fn seen_now(t: f64, x: f64, v: f64) -> Percept {
    Percept::new((t, x, v), (t, x, v, 0.0), 0.5)
}

/// 200 m with a light at 100 m: green 0–30 s, yellow 30–33 s, red 33–60 s.
pub(super) fn light_road() -> Route {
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
