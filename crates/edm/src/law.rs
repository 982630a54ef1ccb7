//! Longitudinal laws: the EDM's operating modes and the IDM baseline, each as free-road,
//! stop and car-following accelerations. The simulation engine combines them; every singular
//! case is resolved here, before any power or division is taken.

use crate::{EdmError, EdmParams};

/// Smallest distance used in a division, m: closer than this counts as "at the point".
pub(crate) const S_MIN_M: f64 = 0.05;

/// `r^δ` for `r ≥ 0`, with exact cheap forms for integer and half-integer δ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Pow {
    /// δ = n.
    Int(i32),
    /// δ = n + ½.
    Half(i32),
    /// Any other δ.
    Real(f64),
}

impl Pow {
    pub(crate) fn new(delta: f64) -> Self {
        let twice = 2.0 * delta;
        let r = twice.round();
        if (twice - r).abs() < 1e-12 && r.abs() <= 64.0 {
            // `r` is a small whole number, so the cast is exact.
            let n = r as i32;
            if n % 2 == 0 {
                Self::Int(n / 2)
            } else {
                Self::Half(n / 2)
            }
        } else {
            Self::Real(delta)
        }
    }

    /// `r^δ`; the caller guarantees `r ≥ 0` (never a fractional power of a negative number).
    #[inline(always)]
    pub(crate) fn of(self, r: f64) -> f64 {
        match self {
            Self::Int(n) => powi(r, n),
            Self::Half(n) => powi(r, n) * r.sqrt(),
            Self::Real(d) => r.powf(d),
        }
    }
}

/// `r^n` for `n ≥ 0`: unrolled for the usual exponents, repeated squaring otherwise (the
/// library `powi` is an out-of-line call with a runtime exponent).
#[inline(always)]
fn powi(r: f64, n: i32) -> f64 {
    let r2 = r * r;
    match n {
        0 => 1.0,
        1 => r,
        2 => r2,
        3 => r2 * r,
        4 => r2 * r2,
        5 => r2 * r2 * r,
        6 => r2 * r2 * r2,
        7 => r2 * r2 * r2 * r,
        8 => {
            let r4 = r2 * r2;
            r4 * r4
        }
        _ => {
            let (mut base, mut e, mut acc) = (r, n, 1.0);
            while e > 0 {
                if e & 1 == 1 {
                    acc *= base;
                }
                base *= base;
                e >>= 1;
            }
            acc
        }
    }
}

/// What the engine needs of a driver law. Accelerations are m/s²; the engine applies the hard
/// cap and the speed ≥ 0 rule on top.
pub(crate) trait Law {
    /// Free-road acceleration and the speed it settles at, for reference `v_r`. `departing`
    /// floors the target at the launch speed (pulling away under a position advisory).
    fn free(&self, v: f64, v_r: f64, departing: bool) -> (f64, f64);
    /// Acceleration while stopping: `s` to the rest point, `s_line` to the stop line.
    fn stop(&self, v: f64, v_r: f64, departing: bool, s: f64, s_line: f64) -> f64;
    /// Car-following acceleration behind a lead at `gap` (> 0) moving at `v_lead`.
    fn follow(&self, v: f64, v_r: f64, departing: bool, v_lead: f64, gap: f64) -> f64;
    /// Distance to the rest point below which stop mode engages.
    fn reach(&self, v: f64) -> f64;
    /// Rest point before the stop line, m.
    fn margin_m(&self) -> f64;
    /// Dwell at a stop sign, s.
    fn dwell_s(&self) -> f64;
    /// Lowest target speed when pulling away, m/s.
    fn launch_mps(&self) -> f64;
    /// The speed the free law settles at for reference `v_r` (may be ≤ 0).
    fn target(&self, v_r: f64) -> f64;
    /// A bound on the free law's magnitude: `|free(..).0| ≤ free_bound()` always, and the free
    /// law never brakes at rest.
    fn free_bound(&self) -> f64;
}

/// The EDM with per-run constants cached. `FAST` takes every power from
/// [`crate::fastmath::pow_ratio`] (the lockstep evaluator's law, see [`crate::lockstep`]); the default
/// takes exact integer and half-integer powers and `f64::powf` otherwise.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EdmLaw<const FAST: bool = false> {
    a: f64,
    b: f64,
    inv_b: f64,
    theta0: f64,
    delta: f64,
    pow: Pow,
    c1_over_2b: f64,
    s0: f64,
    t_gap: f64,
    two_sqrt_ab: f64,
    margin: f64,
    dwell: f64,
    launch: f64,
}

impl EdmLaw {
    pub(crate) fn new(p: &EdmParams) -> Self {
        EdmLaw::build(p)
    }
}

impl EdmLaw<true> {
    /// The law with every power from [`crate::fastmath::pow_ratio`].
    pub(crate) fn fast(p: &EdmParams) -> Self {
        EdmLaw::build(p)
    }
}

impl<const FAST: bool> EdmLaw<FAST> {
    fn build(p: &EdmParams) -> Self {
        Self {
            a: p.a(),
            b: p.b(),
            inv_b: 1.0 / p.b(),
            theta0: p.theta0(),
            delta: p.delta(),
            pow: Pow::new(p.delta()),
            c1_over_2b: p.c1() / (2.0 * p.b()),
            s0: p.min_gap_m(),
            t_gap: p.time_gap_s(),
            two_sqrt_ab: 2.0 * (p.a() * p.b()).sqrt(),
            margin: p.stop_margin_m(),
            dwell: p.dwell_s(),
            launch: p.launch_mps(),
        }
    }

    /// `(num/den)^δ` for `num, den > 0`.
    #[inline(always)]
    fn power(&self, num: f64, den: f64) -> f64 {
        if FAST {
            crate::fastmath::pow_ratio(num, den, self.delta)
        } else {
            self.pow.of(num / den)
        }
    }
}

impl<const FAST: bool> Law for EdmLaw<FAST> {
    #[inline(always)]
    fn free(&self, v: f64, v_r: f64, departing: bool) -> (f64, f64) {
        let v_r = if departing {
            v_r.max(self.launch + self.theta0)
        } else {
            v_r
        };
        let vt = v_r - self.theta0;
        if vt <= 0.0 {
            // v_r − θ0 ≤ 0: the driver wants to be at rest; the deceleration branch's limit
            // for a vanishing target is −b.
            return (if v > 0.0 { -self.b } else { 0.0 }, 0.0);
        }
        if v <= 0.0 {
            // v = 0 below a positive target: both branches tend to full acceleration.
            return (self.a, vt);
        }
        // Both ratios are > 0 here, so the power is always of a positive number.
        // Off-design corners (v between v_r − θ0 and v_r, or far below a raised target) would
        // otherwise exceed the driver's own limits. Each branch can leave them on one side
        // only (a power is ≥ 0, so a·(1 − p) ≤ a and −b·(1 − q) ≥ −b), so one bound each
        // gives the two-sided clamp's result with half its latency.
        let f = if v < v_r {
            (self.a * (1.0 - self.power(v, vt))).max(-self.b)
        } else {
            (-self.b * (1.0 - self.power(vt, v))).min(self.a)
        };
        (f, vt)
    }

    #[inline(always)]
    fn stop(&self, v: f64, _v_r: f64, _departing: bool, s: f64, s_line: f64) -> f64 {
        if v <= 0.0 {
            return 0.0;
        }
        if s > S_MIN_M {
            let d = v * v / (2.0 * s);
            -d * d * self.inv_b
        } else {
            // At or past the rest point (s → 0): brake at v²/s_line, twice what stopping at
            // the line takes, never gentler than b. Re-evaluated every step, this makes the
            // speed fall in proportion to the distance left, so the line is never reached.
            let need = if s_line > S_MIN_M {
                v * v / s_line
            } else {
                f64::INFINITY
            };
            -need.max(self.b)
        }
    }

    #[inline(always)]
    fn follow(&self, v: f64, v_r: f64, departing: bool, v_lead: f64, gap: f64) -> f64 {
        // IDM structure: the free law minus a gap term. In steady state it drives at the
        // lead's speed (the lead's speed becomes the reference) at the gap where both balance.
        let s_star = self.s0 + (v * self.t_gap + v * (v - v_lead) / self.two_sqrt_ab).max(0.0);
        let r = s_star / gap.max(S_MIN_M);
        self.free(v, v_r, departing).0 - self.a * r * r
    }

    #[inline(always)]
    fn reach(&self, v: f64) -> f64 {
        self.c1_over_2b * v * v
    }
    fn margin_m(&self) -> f64 {
        self.margin
    }
    fn dwell_s(&self) -> f64 {
        self.dwell
    }
    fn launch_mps(&self) -> f64 {
        self.launch
    }
    #[inline(always)]
    fn target(&self, v_r: f64) -> f64 {
        v_r - self.theta0
    }
    fn free_bound(&self) -> f64 {
        self.a.max(self.b)
    }
}

/// Intelligent Driver Model parameters (Treiber, Hennecke & Helbing 2000).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdmParams {
    a: f64,
    b: f64,
    time_gap_s: f64,
    min_gap_m: f64,
    delta: f64,
}

impl Default for IdmParams {
    /// [`IdmParams::treiber_2000`].
    fn default() -> Self {
        Self::treiber_2000()
    }
}

impl IdmParams {
    /// The published standard set (Treiber, Hennecke & Helbing 2000, Phys. Rev. E 62, 1805,
    /// Table I): a = 0.73 m/s², b = 1.67 m/s², T = 1.6 s, s0 = 2 m, δ = 4. The desired speed
    /// v0 is the advisory.
    pub fn treiber_2000() -> Self {
        Self {
            a: 0.73,
            b: 1.67,
            time_gap_s: 1.6,
            min_gap_m: 2.0,
            delta: 4.0,
        }
    }

    /// Custom parameters; each must be finite and > 0.
    pub fn new(
        a: f64,
        b: f64,
        time_gap_s: f64,
        min_gap_m: f64,
        delta: f64,
    ) -> Result<Self, EdmError> {
        for (name, value) in [
            ("a", a),
            ("b", b),
            ("time_gap_s", time_gap_s),
            ("min_gap_m", min_gap_m),
            ("delta", delta),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EdmError::IdmParam { name, value });
            }
        }
        Ok(Self {
            a,
            b,
            time_gap_s,
            min_gap_m,
            delta,
        })
    }

    /// Maximum acceleration a, m/s².
    pub fn a(&self) -> f64 {
        self.a
    }
    /// Comfortable deceleration b, m/s².
    pub fn b(&self) -> f64 {
        self.b
    }
    /// Time gap T, s.
    pub fn time_gap_s(&self) -> f64 {
        self.time_gap_s
    }
    /// Minimum gap s0, m.
    pub fn min_gap_m(&self) -> f64 {
        self.min_gap_m
    }
    /// Exponent δ.
    pub fn delta(&self) -> f64 {
        self.delta
    }
}

/// Dwell the IDM baseline takes at a stop sign, s (IDM itself has no stop signs).
pub const IDM_DWELL_S: f64 = 2.0;
/// Launch speed the IDM baseline uses when pulling away under a position advisory, m/s.
pub const IDM_LAUNCH_MPS: f64 = 2.0;

/// The IDM with cached constants.
#[derive(Debug, Clone, Copy)]
pub(crate) struct IdmLaw {
    p: IdmParams,
    pow: Pow,
    two_sqrt_ab: f64,
}

impl IdmLaw {
    pub(crate) fn new(p: &IdmParams) -> Self {
        Self {
            p: *p,
            pow: Pow::new(p.delta),
            two_sqrt_ab: 2.0 * (p.a * p.b).sqrt(),
        }
    }

    #[inline(always)]
    fn gap_term(&self, v: f64, dv: f64, gap: f64) -> f64 {
        let s_star =
            self.p.min_gap_m + (v * self.p.time_gap_s + v * dv / self.two_sqrt_ab).max(0.0);
        let r = s_star / gap.max(S_MIN_M);
        self.p.a * r * r
    }
}

impl Law for IdmLaw {
    #[inline(always)]
    fn free(&self, v: f64, v_r: f64, departing: bool) -> (f64, f64) {
        let v0 = if departing {
            v_r.max(IDM_LAUNCH_MPS)
        } else {
            v_r
        };
        if v0 <= 0.0 {
            return (if v > 0.0 { -self.p.b } else { 0.0 }, 0.0);
        }
        // (v/v0)^δ with v ≥ 0, v0 > 0. Limited to −b when v0 drops far below v, where the
        // plain formula would brake without bound.
        let f = self.p.a * (1.0 - self.pow.of(v.max(0.0) / v0));
        (f.max(-self.p.b), v0)
    }

    #[inline(always)]
    fn stop(&self, v: f64, v_r: f64, departing: bool, _s: f64, s_line: f64) -> f64 {
        // A red light or stop sign is a standing virtual vehicle at the stop line.
        self.free(v, v_r, departing).0 - self.gap_term(v, v, s_line)
    }

    #[inline(always)]
    fn follow(&self, v: f64, v_r: f64, departing: bool, v_lead: f64, gap: f64) -> f64 {
        self.free(v, v_r, departing).0 - self.gap_term(v, v - v_lead, gap)
    }

    fn reach(&self, _v: f64) -> f64 {
        // The IDM interaction term acts at any distance; it is negligible far away.
        f64::INFINITY
    }
    fn margin_m(&self) -> f64 {
        0.0
    }
    fn dwell_s(&self) -> f64 {
        IDM_DWELL_S
    }
    fn launch_mps(&self) -> f64 {
        IDM_LAUNCH_MPS
    }
    fn target(&self, v_r: f64) -> f64 {
        v_r
    }
    fn free_bound(&self) -> f64 {
        self.p.a.max(self.p.b)
    }
}

#[cfg(test)]
mod tests {
    //! Unit tests of the power helper and of each singular case of the EDM law.
    use super::*;
    use crate::EdmParamsRaw;

    fn law(theta0: f64, delta: f64) -> EdmLaw {
        let p = EdmParamsRaw {
            a: 1.5,
            b: 2.0,
            delta,
            theta0,
            c1: 1.0,
            ..EdmParamsRaw::default()
        }
        .check()
        .unwrap();
        EdmLaw::new(&p)
    }

    #[test]
    fn pow_forms_match_powf() {
        for (d, expect) in [
            (4.0, Pow::Int(4)),
            (2.5, Pow::Half(2)),
            (1.0, Pow::Int(1)),
            (3.3, Pow::Real(3.3)),
            (7.0, Pow::Int(7)),
            (9.0, Pow::Int(9)),
            (12.0, Pow::Int(12)),
        ] {
            let p = Pow::new(d);
            assert_eq!(p, expect);
            for r in [0.0, 0.3, 1.0, 1.7] {
                let want = f64::powf(r, d);
                assert!((p.of(r) - want).abs() <= 1e-12 * want.max(1.0), "{d} {r}");
            }
        }
    }

    #[test]
    fn free_modes_follow_the_paper() {
        let l = law(0.0, 4.0);
        // Acceleration mode: a[1 − (v/(v_r − θ0))^δ].
        let (f, vt) = l.free(5.0, 10.0, false);
        assert!((f - 1.5 * (1.0 - 0.5f64.powi(4))).abs() < 1e-12);
        assert_eq!(vt, 10.0);
        // Deceleration mode: −b[1 − ((v_r − θ0)/v)^δ].
        let (f, _) = l.free(20.0, 10.0, false);
        assert!((f + 2.0 * (1.0 - 0.5f64.powi(4))).abs() < 1e-12);
        // Equilibrium at the target.
        assert_eq!(l.free(10.0, 10.0, false).0, 0.0);
    }

    #[test]
    fn target_at_or_below_zero_means_rest() {
        let l = law(2.0, 4.0);
        // v_r − θ0 = 0 and < 0: brake at b while moving, stay at rest otherwise.
        assert_eq!(l.free(3.0, 2.0, false), (-2.0, 0.0));
        assert_eq!(l.free(3.0, 0.5, false), (-2.0, 0.0));
        assert_eq!(l.free(0.0, 0.5, false), (0.0, 0.0));
        // Departing raises the target to the launch speed (2 m/s).
        let (f, vt) = l.free(0.0, 0.5, true);
        assert_eq!((f, vt), (1.5, 2.0));
    }

    #[test]
    fn zero_speed_accelerates_at_a() {
        assert_eq!(law(0.0, 4.0).free(0.0, 10.0, false).0, 1.5);
        // v_r = 0 with a negative offset: target |θ0| > 0, deceleration branch at v = 0 would
        // divide by zero; resolved to +a.
        assert_eq!(law(-1.0, 4.0).free(0.0, 0.0, false).0, 1.5);
    }

    #[test]
    fn off_design_corners_are_clamped() {
        // θ0 > 0 and v between v_r − θ0 and v_r: acceleration branch with ratio ≫ 1.
        let l = law(2.9, 10.0);
        let (f, _) = l.free(2.9, 3.0, false);
        assert_eq!(f, -2.0);
        // θ0 < 0 and v just above a tiny v_r: deceleration branch with ratio ≫ 1.
        let l = law(-3.0, 10.0);
        assert_eq!(l.free(0.1, 0.05, false).0, 1.5);
        // Non-integer δ never sees a negative base.
        let l = law(0.5, 3.3);
        for v in [0.0, 0.01, 1.0, 30.0] {
            for vr in [0.0, 0.2, 0.5, 0.6, 10.0] {
                let (f, _) = l.free(v, vr, false);
                assert!(f.is_finite() && (-2.0..=1.5).contains(&f), "{v} {vr} {f}");
            }
        }
    }

    #[test]
    fn stop_mode_equation_and_s_to_zero() {
        let l = law(0.0, 4.0);
        // −(1/b)(v²/(2s))².
        let f = l.stop(10.0, 10.0, false, 25.0, 27.0);
        assert!((f + (100.0f64 / 50.0).powi(2) / 2.0).abs() < 1e-12);
        assert_eq!(l.stop(0.0, 10.0, false, 1.0, 3.0), 0.0);
        // s → 0 and s < 0: stop within half the remaining line distance, at least b.
        assert_eq!(l.stop(1.0, 10.0, false, 0.0, 2.0), -2.0);
        assert_eq!(l.stop(3.0, 10.0, false, -0.5, 1.5), -6.0);
        assert_eq!(l.stop(3.0, 10.0, false, -2.0, 0.0), f64::NEG_INFINITY);
    }

    #[test]
    fn follow_gap_to_zero_is_finite_and_braking() {
        let l = law(0.0, 4.0);
        let f = l.follow(10.0, 15.0, false, 0.0, 0.0);
        assert!(f.is_finite() && f < -1000.0);
        // Far away the gap term vanishes: s* = 2 + 15 m at 500 m.
        let far = l.follow(10.0, 15.0, false, 10.0, 500.0);
        let free = l.free(10.0, 15.0, false).0;
        assert!((free - far - 1.5 * (17.0f64 / 500.0).powi(2)).abs() < 1e-12);
    }

    #[test]
    fn idm_free_matches_formula() {
        let l = IdmLaw::new(&IdmParams::treiber_2000());
        let (f, _) = l.free(10.0, 20.0, false);
        assert!((f - 0.73 * (1.0 - 0.5f64.powi(4))).abs() < 1e-12);
        assert_eq!(l.free(10.0, 0.0, false).0, -1.67);
        assert_eq!(l.free(30.0, 5.0, false).0, -1.67);
    }
}
