//! The energy-optimal profile for perfect following: dynamic programming over distance.
//!
//! Stages are the knots of `Stages`; the state at a stage is a speed on the grid `j·dv_mps`
//! (0 ≤ j·dv ≤ the highest limit) plus every segment's limit; each state keeps up to `labels` labels
//! (cost `J = E + λ·t`, store energy `E`, elapsed time `t`, parent), each at a different arrival
//! time (labels closer than `label_gap_s` share a slot, the cheaper one staying). Without
//! lights the problem is time-invariant and one label per state is exact on the grid; the
//! lights make the future depend on the arrival time, and the extra labels keep later, cheaper
//! arrivals alive so that the DP can slow down early to meet a green instead of stopping
//! (`docs/advisory.md`, "Why several labels").
//!
//! A transition from `v` at stage `k` to `v'` at stage `k + 1` is a segment at constant
//! acceleration `(v'² − v²) / (2Δx)` within `[−decel, accel]`, with both speeds within the
//! segment's limit; it costs the road-load store energy of that step and `λ·Δt`. A stop
//! sign's stage admits only `v' = 0` (then the dwell); a light's stage admits `v' > 0` only
//! when the light is green at the arrival time, and `v' = 0` as a stop that waits until the
//! next green (standby energy and `λ` on the wait). Two consecutive zeros are not a segment,
//! and a plain stage (grid knot, zone boundary) admits no rest. A budget `T` is met by
//! bisection on `λ`, keeping the cheapest final label within `T` of every solve ([`eco`]).

use energy::RoadLoad;
use traces::{Phase, Route};

use crate::plan::{Vehicle, evaluate, green_departure};
use crate::stages::{StageKind, Stages};
use crate::{AdvisoryError, AdvisoryParams, Plan};

/// Most labels (stages × speeds × labels per state) one solve may hold: 16 Mi, 64 MiB of
/// parent links.
pub const MAX_GRID_LABELS: usize = 1 << 24;

/// First time price tried when the unpriced optimum is too slow, J/s.
const LAMBDA_START: f64 = 1000.0;
/// Highest time price searched, J/s: far above any vehicle's energy per second of driving.
const LAMBDA_MAX: f64 = 1e7;
/// The bisection stops when the bracket on λ is this narrow relative to its top…
const LAMBDA_REL_TOL: f64 = 1e-3;
/// …or when the feasible plan's time is within this fraction below the budget.
const TIME_REL_TOL: f64 = 1e-3;
/// Most bisection steps.
const MAX_BISECT: usize = 40;

/// The energy-optimal profile whose perfect-following time is at most `budget_s`: the DP at
/// time price 0 when that already meets the budget, else at the smallest time price the
/// bisection finds that does (the returned plan's `time_s ≤ budget_s` always).
pub fn eco(
    route: &Route,
    vehicle: &RoadLoad,
    params: &AdvisoryParams,
    budget_s: f64,
) -> Result<Plan, AdvisoryError> {
    if !(budget_s.is_finite() && budget_s > 0.0) {
        return Err(AdvisoryError::Param {
            field: "budget_s",
            value: budget_s,
            reason: "must be finite and > 0",
        });
    }
    let mut dp = Dp::new(route, vehicle, params)?;
    let free = dp.solve(0.0)?;
    if free.t <= budget_s {
        return dp.plan(free, 0.0);
    }
    // Every solve also offers the cheapest of its final labels that meets the budget: with
    // discrete choices (which green to meet) no time price may single out the cheapest plan
    // within the budget (a duality gap), but the labels at other arrival times can hold it.
    let mut within: Option<(Solution, f64)> = None;
    let mut offer = |dp: &Dp<'_>, lambda: f64| {
        if let Some(s) = dp.cheapest_within(budget_s)
            && within.as_ref().is_none_or(|(w, _)| s.e < w.e)
        {
            within = Some((s, lambda));
        }
    };
    offer(&dp, 0.0);
    let (mut lo, mut hi) = (0.0, LAMBDA_START);
    let mut best = loop {
        let s = dp.solve(hi)?;
        offer(&dp, hi);
        if s.t <= budget_s {
            break s;
        }
        if hi >= LAMBDA_MAX {
            return Err(AdvisoryError::Budget {
                budget_s,
                min_time_s: s.t,
            });
        }
        lo = hi;
        hi = (hi * 4.0).min(LAMBDA_MAX);
    };
    let (mut best_lambda, mut hi_t) = (hi, best.t);
    for _ in 0..MAX_BISECT {
        if hi - lo <= LAMBDA_REL_TOL * hi || budget_s - hi_t <= TIME_REL_TOL * budget_s {
            break;
        }
        let mid = 0.5 * (lo + hi);
        let s = dp.solve(mid)?;
        offer(&dp, mid);
        if s.t <= budget_s {
            hi = mid;
            hi_t = s.t;
            // With discrete choices (which green to meet) a smaller λ can give a dearer plan
            // that still meets the budget: keep the cheapest feasible one seen.
            if s.e <= best.e {
                best = s;
                best_lambda = mid;
            }
        } else {
            lo = mid;
        }
    }
    match within {
        Some((w, lambda)) if w.e < best.e => dp.plan(w, lambda),
        _ => dp.plan(best, best_lambda),
    }
}

/// The profile minimising `E + λ·t` for a fixed time price `λ = time_price_j_per_s` (J/s,
/// ≥ 0): one DP solve, no budget.
pub fn eco_at_price(
    route: &Route,
    vehicle: &RoadLoad,
    params: &AdvisoryParams,
    time_price_j_per_s: f64,
) -> Result<Plan, AdvisoryError> {
    if !(time_price_j_per_s.is_finite() && time_price_j_per_s >= 0.0) {
        return Err(AdvisoryError::Param {
            field: "time_price_j_per_s",
            value: time_price_j_per_s,
            reason: "must be finite and ≥ 0",
        });
    }
    let mut dp = Dp::new(route, vehicle, params)?;
    let s = dp.solve(time_price_j_per_s)?;
    dp.plan(s, time_price_j_per_s)
}

/// Most predicted delay at a light, s (either sign): beyond a few cycles the window is moot.
pub const MAX_LIGHT_SHIFT_S: f64 = 600.0;

/// As [`eco_at_price`], with the green windows checked where the *drivers* are predicted to
/// be: a light is crossed moving only if it is green at the planned arrival `t` (perfect
/// following never crosses on red) and throughout `[t + shift − m, t + shift + m]`, where
/// `shift = shift_s[i]` is the predicted delay of the drivers at light `i` behind the plan
/// and `m` the margin `green_margin_s`. With every shift 0 it is [`eco_at_price`].
/// `shift_s` has one entry per light, each finite within ±[`MAX_LIGHT_SHIFT_S`].
pub fn eco_at_price_timed(
    route: &Route,
    vehicle: &RoadLoad,
    params: &AdvisoryParams,
    time_price_j_per_s: f64,
    shift_s: &[f64],
) -> Result<Plan, AdvisoryError> {
    if !(time_price_j_per_s.is_finite() && time_price_j_per_s >= 0.0) {
        return Err(AdvisoryError::Param {
            field: "time_price_j_per_s",
            value: time_price_j_per_s,
            reason: "must be finite and ≥ 0",
        });
    }
    if shift_s.len() != route.signals().len() {
        return Err(AdvisoryError::Param {
            field: "shift_s",
            value: shift_s.len() as f64,
            reason: "must hold one delay per light of the route",
        });
    }
    if let Some(&bad) = shift_s
        .iter()
        .find(|v| !(v.is_finite() && v.abs() <= MAX_LIGHT_SHIFT_S))
    {
        return Err(AdvisoryError::Param {
            field: "shift_s",
            value: bad,
            reason: "each delay must be finite, within ±600 s",
        });
    }
    let mut dp = Dp::new(route, vehicle, params)?;
    dp.shift = shift_s.to_vec();
    let s = dp.solve(time_price_j_per_s)?;
    dp.plan(s, time_price_j_per_s)
}

/// One solve's optimum.
struct Solution {
    /// Knot speeds, m/s.
    v: Vec<f64>,
    /// Time, s.
    t: f64,
    /// Store energy, J.
    e: f64,
}

/// Labels of one stage, `[speed * labels + slot]`.
struct Layer {
    cost: Vec<f64>,
    e: Vec<f64>,
    t: Vec<f64>,
    count: Vec<u8>,
}

impl Layer {
    fn new(ns: usize, kl: usize) -> Self {
        Self {
            cost: vec![0.0; ns * kl],
            e: vec![0.0; ns * kl],
            t: vec![0.0; ns * kl],
            count: vec![0; ns],
        }
    }
}

/// The solver: stages, grid and buffers, reused across time prices.
struct Dp<'a> {
    route: &'a Route,
    st: Stages,
    veh: Vehicle,
    p: AdvisoryParams,
    /// The speed grid, m/s, increasing from 0.
    speeds: Vec<f64>,
    /// Speeds on the grid.
    ns: usize,
    /// Labels per state.
    kl: usize,
    /// Parent of every label: index `speed * kl + slot` in the stage before.
    parent: Vec<u32>,
    cur: Layer,
    nxt: Layer,
    /// Predicted drivers' delay at each light behind the plan, s (0: the plan's own time).
    shift: Vec<f64>,
}

impl<'a> Dp<'a> {
    fn new(
        route: &'a Route,
        vehicle: &RoadLoad,
        p: &AdvisoryParams,
    ) -> Result<Self, AdvisoryError> {
        let st = Stages::build(route, p)?;
        let vmax = st.cap.iter().copied().fold(0.0, f64::max);
        let steps = (vmax / p.dv_mps() + 1e-9).floor();
        if steps * p.labels() as f64 > MAX_GRID_LABELS as f64 {
            return Err(AdvisoryError::GridTooLarge {
                stages: st.len(),
                speeds: steps as usize + 1,
                labels: p.labels(),
                max: MAX_GRID_LABELS,
            });
        }
        // The uniform grid plus every segment limit, so that a plan can drive at the limit
        // itself (quantising 50 mph down to the grid costs seconds, and a light's green).
        let mut speeds: Vec<f64> = (0..=steps as usize)
            .map(|j| j as f64 * p.dv_mps())
            .chain(st.cap.iter().copied())
            .collect();
        speeds.sort_by(f64::total_cmp);
        speeds.dedup_by(|a, b| *a - *b <= 1e-9);
        let ns = speeds.len();
        let kl = p.labels();
        let total = st.len().saturating_mul(ns).saturating_mul(kl);
        if total > MAX_GRID_LABELS || ns * kl > u32::MAX as usize {
            return Err(AdvisoryError::GridTooLarge {
                stages: st.len(),
                speeds: ns,
                labels: kl,
                max: MAX_GRID_LABELS,
            });
        }
        Ok(Self {
            route,
            veh: Vehicle::new(vehicle),
            p: *p,
            speeds,
            ns,
            kl,
            parent: vec![u32::MAX; total],
            cur: Layer::new(ns, kl),
            nxt: Layer::new(ns, kl),
            shift: vec![0.0; route.signals().len()],
            st,
        })
    }

    /// The optimum at time price `lambda`.
    fn solve(&mut self, lambda: f64) -> Result<Solution, AdvisoryError> {
        let (ns, kl) = (self.ns, self.kl);
        let speeds = &self.speeds;
        let (a, b) = (self.p.accel_mps2(), self.p.decel_mps2());
        let (horizon, dwell, gap) = (
            self.p.horizon_s(),
            self.p.stop_dwell_s(),
            self.p.label_gap_s(),
        );
        let standby = self.veh.standby_w;
        let margin = self.p.green_margin_s();
        self.cur.count.fill(0);
        self.cur.count[0] = 1;
        self.cur.cost[0] = 0.0;
        self.cur.e[0] = 0.0;
        self.cur.t[0] = 0.0;
        let n = self.st.len();
        for k in 0..n - 1 {
            self.nxt.count.fill(0);
            let dx = self.st.x[k + 1] - self.st.x[k];
            let cap = self.st.cap[k] + 1e-9;
            let jcap = speeds.partition_point(|&v| v <= cap).saturating_sub(1);
            let next = self.st.kind[k + 1];
            let (signal, shift) = match next {
                StageKind::Signal(i) => (Some(self.route.signals()[i]), self.shift[i]),
                _ => (None, 0.0),
            };
            let base = (k + 1) * ns * kl;
            for j in 0..=jcap {
                let cnt = self.cur.count[j] as usize;
                if cnt == 0 {
                    continue;
                }
                let v = speeds[j];
                let top = (v * v + 2.0 * a * dx).sqrt() + 1e-9;
                let hi = speeds.partition_point(|&u| u <= top).saturating_sub(1);
                let lo2 = v * v - 2.0 * b * dx;
                let lo = if lo2 <= 0.0 {
                    0
                } else {
                    let bottom = lo2.sqrt() - 1e-9;
                    speeds.partition_point(|&u| u < bottom)
                };
                let hi = hi.min(jcap);
                let (lo, hi) = match next {
                    StageKind::Sign => {
                        if lo > 0 {
                            continue;
                        }
                        (0, 0)
                    }
                    // No stop where the road has none: a plan at rest short of a light's
                    // line would be read as waiting there for green (docs/advisory.md,
                    // "Transitions"), and anywhere else it advises a needless stop.
                    StageKind::Road => (lo.max(1), hi),
                    _ => (lo, hi),
                };
                for l in 0..cnt {
                    let from = j * kl + l;
                    let (e0, t0) = (self.cur.e[from], self.cur.t[from]);
                    for (j1, &v1) in speeds.iter().enumerate().take(hi + 1).skip(lo) {
                        if j == 0 && j1 == 0 {
                            continue;
                        }
                        let (dt, de) = self.veh.segment(v, v1, dx);
                        let mut t1 = t0 + dt;
                        let mut e1 = e0 + de;
                        if next == StageKind::Sign {
                            t1 += dwell;
                            e1 += standby * dwell;
                        } else if let Some(sig) = &signal {
                            if j1 > 0 {
                                if !green_with_margin(sig, t1, shift, margin) {
                                    continue;
                                }
                            } else {
                                let dep = green_departure(sig, t1);
                                e1 += standby * (dep - t1);
                                t1 = dep;
                            }
                        }
                        if t1 > horizon {
                            continue;
                        }
                        let c1 = e1 + lambda * t1;
                        insert(
                            &mut self.nxt,
                            &mut self.parent,
                            base,
                            kl,
                            j1,
                            gap,
                            c1,
                            e1,
                            t1,
                            from,
                        );
                    }
                }
            }
            if self.nxt.count.iter().all(|&c| c == 0) {
                return Err(AdvisoryError::Infeasible {
                    what: self.st.describe(k + 1),
                    x_m: self.st.x[k + 1],
                    reason: if signal.is_some() {
                        "neither a green arrival nor a stop and wait for green within horizon_s"
                    } else {
                        "no grid speed reaches it within the comfort bounds, the limits and horizon_s"
                    },
                });
            }
            std::mem::swap(&mut self.cur, &mut self.nxt);
        }
        // The cheapest label at the end; ties go to the first (determinism).
        let best = self
            .final_labels()
            .min_by(|&a, &b| self.cur.cost[a].total_cmp(&self.cur.cost[b]))
            .expect("the last layer holds a label (checked above)");
        Ok(self.trace(best))
    }

    /// Indices of the last solve's final labels, in grid order.
    fn final_labels(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.ns)
            .flat_map(move |j| (0..self.cur.count[j] as usize).map(move |l| j * self.kl + l))
    }

    /// The final label of the last solve with the least store energy among those arriving
    /// within `budget_s` (ties: the first in grid order), if any.
    fn cheapest_within(&self, budget_s: f64) -> Option<Solution> {
        self.final_labels()
            .filter(|&i| self.cur.t[i] <= budget_s)
            .min_by(|&a, &b| self.cur.e[a].total_cmp(&self.cur.e[b]))
            .map(|i| self.trace(i))
    }

    /// The plan ending at final label `idx` of the last solve, by its parents.
    fn trace(&self, idx: usize) -> Solution {
        let (ns, kl, n) = (self.ns, self.kl, self.st.len());
        let (t, e) = (self.cur.t[idx], self.cur.e[idx]);
        let mut v = vec![0.0; n];
        let mut idx = idx;
        for k in (1..n).rev() {
            v[k] = self.speeds[idx / kl];
            idx = self.parent[k * ns * kl + idx] as usize;
        }
        Solution { v, t, e }
    }

    /// The solution as a plan, evaluated by the shared evaluator (same numbers as the DP's).
    fn plan(&self, s: Solution, lambda: f64) -> Result<Plan, AdvisoryError> {
        evaluate(self.route, &self.st, &self.veh, &self.p, s.v, Some(lambda))
    }
}

/// Step at which a margin window is sampled, s (no light has a phase this short).
const MARGIN_STEP_S: f64 = 0.5;

/// Whether `sig` is green at `t` and throughout `[t + shift − margin, t + shift + margin]`
/// (sampled every [`MARGIN_STEP_S`] and at both ends).
#[inline]
fn green_with_margin(sig: &traces::Signal, t: f64, shift: f64, margin: f64) -> bool {
    if sig.phase_at(t) != Phase::Green {
        return false;
    }
    let c = t + shift;
    if margin <= 0.0 {
        return shift == 0.0 || sig.phase_at(c.max(0.0)) == Phase::Green;
    }
    let steps = (2.0 * margin / MARGIN_STEP_S).ceil() as usize;
    (0..=steps).all(|i| {
        let s = (c - margin + i as f64 * (2.0 * margin / steps as f64)).max(0.0);
        sig.phase_at(s) == Phase::Green
    })
}

/// Offers a label to state `j1` of the next layer: it replaces a label within `gap` seconds
/// of it if cheaper, else takes a free slot, else replaces the dearest label if cheaper.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn insert(
    layer: &mut Layer,
    parent: &mut [u32],
    base: usize,
    kl: usize,
    j1: usize,
    gap: f64,
    cost: f64,
    e: f64,
    t: f64,
    from: usize,
) {
    let o = j1 * kl;
    let n = layer.count[j1] as usize;
    let mut write = |slot: usize, layer: &mut Layer| {
        layer.cost[o + slot] = cost;
        layer.e[o + slot] = e;
        layer.t[o + slot] = t;
        parent[base + o + slot] = from as u32;
    };
    for s in 0..n {
        if (layer.t[o + s] - t).abs() < gap {
            if cost < layer.cost[o + s] {
                write(s, layer);
            }
            return;
        }
    }
    if n < kl {
        write(n, layer);
        layer.count[j1] += 1;
        return;
    }
    let mut worst = 0;
    for s in 1..n {
        if layer.cost[o + s] > layer.cost[o + worst] {
            worst = s;
        }
    }
    if cost < layer.cost[o + worst] {
        write(worst, layer);
    }
}
