//! Pedals and powertrain: the stiff brake that turns a demand into a command, the first-order
//! lag that turns the command into the acceleration, and the near field's override.

use super::{VEHICLE_ACCEL_MPS2, VEHICLE_BRAKE_MPS2};

/// Deceleration with both pedals released: rolling resistance and engine braking (constant)
/// plus aerodynamic drag (∝ v²).
const COAST0_MPS2: f64 = 0.12;
const COAST2_PER_M: f64 = 0.0005;
/// Powertrain demand kept at standstill: brake pressure does not accumulate, m/s².
const STANDSTILL_FLOOR_MPS2: f64 = -0.3;

/// Pedals and powertrain: the stiff brake turns the demand into a command, and a first-order
/// lag (exact discretization) turns the command into the acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pedal {
    /// The acceleration the powertrain delivers, m/s².
    pub(super) a: f64,
    /// Lag step `1 − exp(−dt/T_lag)`.
    lag: f64,
    /// Brake over-response s_b.
    stiffness: f64,
}

impl Pedal {
    /// At rest, with lag `lag_s` and brake stiffness `stiffness` at step `dt`.
    pub(super) fn new(lag_s: f64, stiffness: f64, dt: f64) -> Self {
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
    pub(super) fn step(&mut self, a_des: f64, v: f64) {
        let a_cmd = self.command(a_des, v);
        self.a += self.lag * (a_cmd - self.a);
        if v <= 0.0 {
            self.a = self.a.max(STANDSTILL_FLOOR_MPS2);
        }
    }

    /// The near field overrides the lag: at most `cap`.
    pub(super) fn cap(&mut self, cap: Option<f64>) {
        if let Some(c) = cap {
            self.a = self.a.min(c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::DT;
    use super::*;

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
}
