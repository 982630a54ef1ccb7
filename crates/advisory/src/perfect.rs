//! The perfect follower: a [`DriverModel`] that drives an advisory exactly, the reference the
//! human-aware design and its evaluation measure the human loss against.
//!
//! A position advisory is driven as a [`crate::Plan`] is (constant acceleration between knots;
//! at a knot advising 0 within [`LIGHT_WINDOW_M`] before a light's line, a wait until green; a
//! zero-to-zero stretch at a crawl), a time advisory at its speed at every instant. The drive
//! runs from rest at `x = 0` to the first sample at or past the end of the route, on a regular
//! grid of step `dt_s`; a red light met while moving is crossed (the follower obeys the profile,
//! not the light), so a profile that runs a red shows up in [`traces::sanity`].

use traces::{Advisory, AdvisoryBasis, Channels, Phase, Route, Run, RunRules, StopKind, derive};

use crate::plan::green_departure;
use crate::{AdvisoryError, DriverModel};

/// A knot advising 0 at most this far before a light's line (or this little past it) is the
/// stop for that light, m.
pub const LIGHT_WINDOW_M: f64 = 15.0;
/// Speed of a stretch between two knots that both advise 0, m/s.
const CRAWL_MPS: f64 = 0.1;
/// Longest drive, s.
const MAX_DRIVE_S: f64 = 4.0 * 3600.0;

/// Drives any advisory exactly at step `dt_s` (in (0, 1] s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerfectFollower {
    /// Sample step, s.
    pub dt_s: f64,
}

impl Default for PerfectFollower {
    /// 10 Hz, the study's rate.
    fn default() -> Self {
        Self { dt_s: 0.1 }
    }
}

impl DriverModel for PerfectFollower {
    type Error = AdvisoryError;

    fn drive(&self, route: &Route, advisory: &Advisory) -> Result<Run, AdvisoryError> {
        follow(route, advisory, self.dt_s)
    }
}

/// The exact drive of `advisory` on `route` at step `dt_s`, from rest at `x = 0`.
pub fn follow(route: &Route, advisory: &Advisory, dt_s: f64) -> Result<Run, AdvisoryError> {
    if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= 1.0) {
        return Err(AdvisoryError::Param {
            field: "dt_s",
            value: dt_s,
            reason: "must lie in (0, 1] s",
        });
    }
    let (t, x, v) = match advisory.basis() {
        AdvisoryBasis::Position => position_drive(route, advisory, dt_s)?,
        AdvisoryBasis::Time => time_drive(route, advisory, dt_s)?,
    };
    let a = derive::acceleration_from_speed(&t, &v);
    let v_ref: Vec<f64> = t.iter().zip(&x).map(|(&t, &x)| advisory.at(t, x)).collect();
    let err = v.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
    let (v_limit, d_tl, phase) = derive::route_channels(route, &t, &x);
    let ch = Channels {
        t_s: t,
        x_m: x,
        v_mps: v,
        a_mps2: a,
        v_ref_mps: v_ref,
        v_limit_mps: v_limit,
        d_tl_m: d_tl,
        tl_phase: phase,
        err_mps: err,
    };
    let rules = RunRules::default().without_min_duration();
    Ok(Run::new("perfect", "perfect", ch, &rules)?)
}

/// Samples `k·dt` until the first at or past the route's end.
type Samples = (Vec<f64>, Vec<f64>, Vec<f64>);

fn time_drive(route: &Route, advisory: &Advisory, dt: f64) -> Result<Samples, AdvisoryError> {
    let length = route.length_m();
    let (mut t, mut x, mut v) = (vec![0.0], vec![0.0], vec![advisory.at(0.0, 0.0)]);
    while x[x.len() - 1] < length {
        let k = t.len();
        let tk = k as f64 * dt;
        if tk > MAX_DRIVE_S {
            return Err(AdvisoryError::Infeasible {
                what: "end".into(),
                x_m: x[x.len() - 1],
                reason: "a time advisory that does not reach the end of the route in 4 h",
            });
        }
        let vk = advisory.at(tk, 0.0).max(0.0);
        x.push(x[k - 1] + 0.5 * (v[k - 1] + vk) * dt);
        t.push(tk);
        v.push(vk);
    }
    Ok((t, x, v))
}

fn position_drive(route: &Route, advisory: &Advisory, dt: f64) -> Result<Samples, AdvisoryError> {
    let length = route.length_m();
    let lights: Vec<(f64, usize)> = route
        .stops()
        .iter()
        .filter_map(|s| match s.kind {
            StopKind::Signal(i) => Some((s.x_m, i)),
            StopKind::Sign => None,
        })
        .collect();
    // (time, position, speed) at every knot, waits as a second point at the same position.
    let mut pts = vec![(0.0, 0.0, advisory.at(0.0, 0.0))];
    let ends = advisory
        .knots()
        .iter()
        .zip(advisory.speeds())
        .filter(|&(&k, _)| k > 0.0 && k < length)
        .map(|(&k, &s)| (k, s))
        .chain(std::iter::once((length, advisory.at(0.0, length))));
    for (k, v1) in ends {
        let (t, x, v0) = pts[pts.len() - 1];
        let mean = (0.5 * (v0 + v1)).max(CRAWL_MPS);
        let arrive = t + (k - x) / mean;
        pts.push((arrive, k, v1));
        if v1 == 0.0
            && let Some(&(_, i)) = lights
                .iter()
                .find(|&&(line, _)| k <= line + 1.0 && line - k <= LIGHT_WINDOW_M)
        {
            let sig = &route.signals()[i];
            if sig.phase_at(arrive) != Phase::Green {
                pts.push((green_departure(sig, arrive), k, 0.0));
            }
        }
    }
    let (t_end, _, v_end) = pts[pts.len() - 1];
    if t_end > MAX_DRIVE_S {
        return Err(AdvisoryError::Infeasible {
            what: "end".into(),
            x_m: length,
            reason: "a position advisory that does not reach the end of the route in 4 h",
        });
    }
    // Constant acceleration between points: speed linear in time, position quadratic; past
    // the end, the final speed (one sample at most).
    let n = (t_end / dt).ceil() as usize + 1;
    let (mut ts, mut xs, mut vs) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let mut j = 0;
    for k in 0..n {
        let t = k as f64 * dt;
        if t >= t_end {
            ts.push(t);
            xs.push(length + v_end * (t - t_end));
            vs.push(v_end);
            break;
        }
        while j + 2 < pts.len() && pts[j + 1].0 <= t {
            j += 1;
        }
        let ((ta, xa, va), (tb, _, vb)) = (pts[j], pts[j + 1]);
        let h = tb - ta;
        let (vt, s) = if h > 0.0 {
            let w = ((t - ta) / h).clamp(0.0, 1.0);
            let vt = va + (vb - va) * w;
            (vt, 0.5 * (va + vt) * (t - ta).clamp(0.0, h))
        } else {
            (vb, 0.0)
        };
        ts.push(t);
        xs.push(xa + s);
        vs.push(vt);
    }
    if xs[xs.len() - 1] < length {
        // Ends at rest exactly on the end: one more sample there.
        let t = ts.len() as f64 * dt;
        ts.push(t);
        xs.push(length);
        vs.push(v_end);
    }
    Ok((ts, xs, vs))
}
