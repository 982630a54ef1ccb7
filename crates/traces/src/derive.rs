//! Channels derived from others: what a reader fills in when a trace file leaves a column out,
//! and resampling to another step.

use crate::{Channels, Phase, Route, Run, RunRules, TraceError};

/// Acceleration from speed: central differences inside, one-sided at the ends, m/s².
pub fn acceleration_from_speed(t: &[f64], v: &[f64]) -> Vec<f64> {
    let n = t.len().min(v.len());
    if n < 2 {
        return vec![0.0; n];
    }
    (0..n)
        .map(|i| {
            let (a, b) = match i {
                0 => (0, 1),
                i if i == n - 1 => (n - 2, n - 1),
                i => (i - 1, i + 1),
            };
            (v[b] - v[a]) / (t[b] - t[a])
        })
        .collect()
}

/// The speeds of a drive (positions `x`, non-decreasing, and speeds `v`) where it first
/// reaches each position of `at` (non-decreasing), linear in position between its samples; at a
/// standstill (equal positions) the later sample's speed. Stops at the first position beyond
/// the drive's last one, so the result may be shorter than `at`.
pub fn speed_at_positions(x: &[f64], v: &[f64], at: &[f64]) -> Vec<f64> {
    let n = x.len().min(v.len());
    let mut out = Vec::with_capacity(at.len());
    let Some(&x_end) = x[..n].last() else {
        return out;
    };
    let mut j = 0;
    for &p in at {
        if p > x_end {
            break;
        }
        while j < n && x[j] < p {
            j += 1;
        }
        out.push(if j == 0 || x[j] <= x[j - 1] {
            v[j.min(n - 1)]
        } else {
            let w = (p - x[j - 1]) / (x[j] - x[j - 1]);
            v[j - 1] + w * (v[j] - v[j - 1])
        });
    }
    out
}

/// Position from speed by the trapezoidal rule, starting at `x0`, m.
pub fn position_from_speed(t: &[f64], v: &[f64], x0: f64) -> Vec<f64> {
    let n = t.len().min(v.len());
    let mut x = Vec::with_capacity(n);
    let mut acc = x0;
    for i in 0..n {
        if i > 0 {
            acc += 0.5 * (v[i] + v[i - 1]) * (t[i] - t[i - 1]);
        }
        x.push(acc);
    }
    x
}

/// Speed limit, distance to the next light and its phase at every sample, from the route.
pub fn route_channels(
    route: &Route,
    t: &[f64],
    x: &[f64],
) -> (Vec<f64>, Vec<Option<f64>>, Vec<Phase>) {
    let n = t.len().min(x.len());
    let (t, x) = (&t[..n], &x[..n]);
    let mut cursor = route.cursor();
    let limit = x.iter().map(|&x| cursor.speed_limit_at(x)).collect();
    let (d, phase) = t
        .iter()
        .zip(x)
        .map(|(&t, &x)| cursor.light_ahead(x, t))
        .unzip();
    (limit, d, phase)
}

/// Resamples a run to step `dt_s` (for example 10 Hz to the 1 Hz model rate).
///
/// New samples sit at `t0 + k·dt_s` up to the last original time. Continuous channels are
/// interpolated linearly (when `dt_s` is a multiple of the run's step this picks samples
/// exactly); the phase and the distance to the light take the latest original sample at or
/// before the new time, so a light is never blended with the next one; the error is recomputed
/// as `v − v_ref`.
pub fn resample(run: &Run, dt_s: f64, rules: &RunRules) -> Result<Run, TraceError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(TraceError::Learn(format!(
            "resampling step {dt_s} s must be > 0"
        )));
    }
    let c = run.channels();
    let t0 = c.t_s[0];
    let t_end = c.t_s[run.len() - 1];
    // Tolerate rounding so that 0.1 s steps land exactly on whole seconds.
    let steps = ((t_end - t0) / dt_s + 1e-9).floor() as usize;
    let mut out = Channels::with_capacity(steps + 1);
    let mut j = 0;
    for k in 0..=steps {
        let t = t0 + k as f64 * dt_s;
        while j + 1 < run.len() && c.t_s[j + 1] <= t + 1e-9 * dt_s {
            j += 1;
        }
        let (w, j1) = if j + 1 < run.len() {
            let w = ((t - c.t_s[j]) / (c.t_s[j + 1] - c.t_s[j])).clamp(0.0, 1.0);
            (w, j + 1)
        } else {
            (0.0, j)
        };
        let lerp = |a: &[f64]| a[j] + (a[j1] - a[j]) * w;
        let v = lerp(&c.v_mps);
        let v_ref = lerp(&c.v_ref_mps);
        out.t_s.push(t);
        out.x_m.push(lerp(&c.x_m));
        out.v_mps.push(v);
        out.a_mps2.push(lerp(&c.a_mps2));
        out.v_ref_mps.push(v_ref);
        out.v_limit_mps.push(lerp(&c.v_limit_mps));
        out.d_tl_m.push(c.d_tl_m[j]);
        out.tl_phase.push(c.tl_phase[j]);
        out.err_mps.push(v - v_ref);
    }
    Run::new(run.run_id(), run.driver_id(), out, rules)
}
