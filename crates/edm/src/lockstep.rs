//! The lockstep evaluator: the fit cost of up to [`LANES`] parameter sets on one run at once,
//! for the genetic algorithm's population.
//!
//! All lanes share the run's time grid, route, advisory and recorded speeds; each has its own
//! parameters, state and discrete driver state (a scalar [`Engine`]). A step is taken one of
//! three ways:
//! - **kernel steps**, nearly all of them: the engine certifies how many steps ahead are
//!   free-road steps (cruising, no stop line within reach, no yellow to decide,
//!   [`Engine::free_steps`]) or stop-mode steps (braking for the first stop ahead while it stays
//!   required, [`Engine::stop_steps`]), and those are taken for all lanes together as
//!   structure-of-arrays arithmetic with selects instead of branches, including the power in
//!   the free law ([`crate::fastmath`]) and the advisory lookups, which the compiler turns
//!   into SIMD (`free_step`);
//! - **held steps**, at rest at a stop sign whose dwell has started or at a red light
//!   ([`Engine::hold_steps`]): only the sample is taken;
//! - **engine steps** otherwise (a yellow to decide, coming to rest, pulling away, a step
//!   the kernel would end at rest), one lane at a time, by the scalar engine with the same law.
//!
//! The profile of where the lane-steps and the time go is the test `profile_shares`, run with
//! `--nocapture` (numbers in `docs/calibrate.md`).
//!
//! Every way performs the same floating-point operations in the same order, so a lane's cost
//! equals, bit for bit, the scalar engine's with the fast-power law ([`EdmLaw::fast`]), and
//! does not depend on which other genomes share the chunk. Against the default law (exact
//! integer powers, `f64::powf`) it differs by the power's rounding only (tested).
//!
//! That is [`Precision::F64`]. [`Precision::F32`] evaluates the kernel's laws in `f32` (twice
//! the lanes per vector, cheaper powers and divisions) and keeps the state, the Heun updates
//! and the lookups in `f64`; its costs are within the tolerances of the test
//! `lockstep_f32_is_near_the_f64_costs` of the `f64` ones, and still do not depend on the
//! chunk.

use traces::{Advisory, Route, Run};

use crate::engine::{Engine, REST_SPEED_MPS, Start};
use crate::fit::SqErr;
use crate::law::EdmLaw;
use crate::law::S_MIN_M;
use crate::reference::AdvisoryRef;
use crate::simulate::State;
use crate::{EdmParams, HARD_DECEL_CAP_MPS2, STOP_ZONE_M};

/// Most genomes evaluated together (a whole population, usually).
pub(crate) const LANES: usize = 64;

/// Most free steps certified at once: long enough to amortise the check, short enough that a
/// lane rejoins the check soon after its bound loosens.
const MAX_FREE_STEPS: usize = 200;

/// Time steps between two checks of the lanes' partial RMSE against an early-abort bound.
const ABORT_EVERY: usize = 16;

// The lanes count certified steps in u32.
const _: () = assert!(MAX_FREE_STEPS <= u32::MAX as usize);

/// One run to fit, as the evaluator needs it.
pub(crate) struct FitRun<'a> {
    pub(crate) route: &'a Route,
    pub(crate) advisory: &'a Advisory,
    pub(crate) slopes: &'a [f64],
    pub(crate) run: &'a Run,
}

/// The floating-point type of a lane's law: `f64` (the default, bit for bit the scalar
/// engine's) or `f32` ([`Precision::F32`]). The law's functions below are written once for
/// both, so the `f64` path performs exactly the operations it always did.
trait Real:
    Copy
    + PartialOrd
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    const TWO: Self;
    const INFINITY: Self;
    /// [`S_MIN_M`] and [`HARD_DECEL_CAP_MPS2`] in this type.
    const S_MIN: Self;
    const CAP: Self;
    fn max(self, other: Self) -> Self;
    fn min(self, other: Self) -> Self;
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const TWO: Self = 2.0;
    const INFINITY: Self = f64::INFINITY;
    const S_MIN: Self = S_MIN_M;
    const CAP: Self = HARD_DECEL_CAP_MPS2;
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const TWO: Self = 2.0;
    const INFINITY: Self = f32::INFINITY;
    const S_MIN: Self = S_MIN_M as f32;
    const CAP: Self = HARD_DECEL_CAP_MPS2 as f32;
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f32::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f32::min(self, other)
    }
}

/// The arithmetic of the kernel's lanes, chosen per evaluation.
///
/// `F64` is the default: every cost equals the scalar engine's with the fast power bit for bit.
/// `F32` evaluates the free and stop laws (the ratio, its power, the accelerations) in `f32`
/// while the state (position, speed, time), the Heun updates, the advisory lookups and the
/// squared errors stay in `f64`; its costs differ from the `f64` ones by the laws' `f32`
/// rounding and whatever that changes downstream (see `docs/calibrate.md`, "Measured, fourth
/// round").
///
/// `Default` is what an [`crate::EdmFit`] evaluates with; the calibration functions use
/// [`crate::CALIBRATION_PRECISION`] instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// Everything in `f64`.
    #[default]
    F64,
    /// The laws in `f32`, the state in `f64`.
    F32,
}

/// The free law's constants for every lane (padding lanes hold a copy of lane 0).
#[derive(Clone, Copy)]
struct LawLanes<T> {
    a: [T; LANES],
    b: [T; LANES],
    theta0: [T; LANES],
    delta: [T; LANES],
    launch: [T; LANES],
    /// `1/b` and the rest point's margin before the stop line, for the stop law.
    inv_b: [T; LANES],
    margin: [T; LANES],
}

impl LawLanes<f64> {
    /// The same constants rounded to `f32` (`1/b` from the rounded `b`'s `f64` inverse).
    fn rounded_to_f32(&self) -> LawLanes<f32> {
        let r = |a: &[f64; LANES]| std::array::from_fn(|i| a[i] as f32);
        LawLanes {
            a: r(&self.a),
            b: r(&self.b),
            theta0: r(&self.theta0),
            delta: r(&self.delta),
            launch: r(&self.launch),
            inv_b: r(&self.inv_b),
            margin: r(&self.margin),
        }
    }
}

/// The ratio whose power the free law of [`crate::law::EdmLaw`] takes at `(v, v_r)`, as its
/// numerator and denominator, and the raised reference: `(num, den, v_r')`, with `1/1` where
/// no power is taken.
#[inline(always)]
fn free_ratio<T: Real>(theta0: T, launch: T, v: T, v_r: T, departing: bool) -> (T, T, T) {
    let v_r = if departing {
        v_r.max(launch + theta0)
    } else {
        v_r
    };
    let vt = v_r - theta0;
    let usable = (vt > T::ZERO) & (v > T::ZERO);
    // `v / vt` or `vt / v`, selected: no branch in a lane loop.
    let below = v < v_r;
    let (num, den) = if below { (v, vt) } else { (vt, v) };
    if usable {
        (num, den, v_r)
    } else {
        (T::ONE, T::ONE, v_r)
    }
}

/// The free law of [`crate::law::EdmLaw`] (`free`) given the power `p` of [`free_ratio`]'s
/// ratio, with selects instead of branches; returns the acceleration and the speed it settles
/// at.
#[inline(always)]
fn free_accel<T: Real>(a: T, b: T, theta0: T, v: T, v_r: T, p: T) -> (T, T) {
    let vt = v_r - theta0;
    let f_acc = (a * (T::ONE - p)).max(-b);
    let f_dec = (-b * (T::ONE - p)).min(a);
    let f_moving = if v < v_r { f_acc } else { f_dec };
    let f_pos = if v <= T::ZERO { a } else { f_moving };
    let f_rest = if v > T::ZERO { -b } else { T::ZERO };
    if vt <= T::ZERO {
        (f_rest, T::ZERO)
    } else {
        (f_pos, vt)
    }
}

/// The acceleration of a step's evaluation as the engine's `accel` makes it for a lane braking
/// for the stop line `line` (`stopping`), or free (then it is the free law's `f` as it is: the
/// certified free law stays within the hard cap, and the speed is positive where it is used):
/// the stop law of [`crate::law::EdmLaw`] (`stop`) with selects instead of branches, the
/// smaller one binding, then the safety net. `s_line` is `line − x`. Returns it and whether
/// the free law decided it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn stop_accel<T: Real>(
    b: T,
    inv_b: T,
    margin: T,
    f: T,
    v: T,
    s_line: T,
    stopping: bool,
) -> (T, bool) {
    let s = s_line - margin;
    // One division: the far branch's `v²/2s` or the near one's `v²/s_line`, whichever is used.
    let far_mode = s > T::S_MIN;
    let q = v * v / if far_mode { T::TWO * s } else { s_line };
    let far = -q * q * inv_b;
    let need = if s_line > T::S_MIN { q } else { T::INFINITY };
    let near = -need.max(b);
    let g = if far_mode { far } else { near };
    let g = if v <= T::ZERO { T::ZERO } else { g };
    let binds = stopping & (g < f);
    let f = if binds { g } else { f };
    let f = if f < -T::CAP { -T::CAP } else { f };
    let f = if f > T::CAP { T::CAP } else { f };
    let f = if (v <= T::ZERO) & (f < T::ZERO) {
        T::ZERO
    } else {
        f
    };
    (f, !binds)
}

/// Fit RMSE (m/s, as [`crate::EdmFit::rmse`] defines it) of each parameter set on `fit`,
/// written to `out` (same length as `params`).
///
/// A lane whose RMSE is certain to exceed `bound` may stop early: its squared errors only
/// grow, so once the RMSE of those so far (computed as the final one) is above `bound` it is
/// a lower bound of the final one, and is its output. Every other output is the one
/// `bound = +∞` gives, bit for bit.
pub(crate) fn rmse_many(
    fit: &FitRun<'_>,
    params: &[EdmParams],
    precision: Precision,
    bound: f64,
    out: &mut [f64],
) {
    assert_eq!(params.len(), out.len(), "one output per parameter set");
    for (p, o) in params.chunks(LANES).zip(out.chunks_mut(LANES)) {
        // One compiled evaluator per precision, so that each keeps its own registers and
        // inlining (the other kernel is not in its body).
        match precision {
            Precision::F64 => rmse_chunk::<false>(fit, p, bound, o),
            Precision::F32 => rmse_chunk::<true>(fit, p, bound, o),
        }
    }
}

/// [`rmse_many`] for at most [`LANES`] parameter sets: compiled for AVX-512 and AVX2 as well as
/// the baseline and picked at run time (the `multiversion` crate), so that the kernel
/// ([`free_step`], inlined) and the per-lane bookkeeping around it vectorise alike.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma",))]
fn rmse_chunk<'a, const F32: bool>(
    fit: &FitRun<'a>,
    params: &[EdmParams],
    bound: f64,
    out: &mut [f64],
) {
    let n = params.len();
    debug_assert!(n <= LANES && n == out.len());
    if n == 0 {
        return;
    }
    let c = fit.run.channels();
    let rec = &c.v_mps[..];
    let len = rec.len();
    let dt = fit.run.dt_s();
    let start = Start::from(State {
        t_s: c.t_s[0],
        x_m: c.x_m[0],
        v_mps: c.v_mps[0],
    });
    let t0 = start.state.t_s;

    let reference = AdvisoryRef::with_slopes(fit.advisory, fit.slopes);
    let table = Table::new(fit.advisory, fit.slopes);
    let mut seg = [0u32; LANES];
    let mut engines = Vec::with_capacity(n);
    let mut io = FreeIo {
        active: [false; LANES],
        x: [0.0; LANES],
        v: [0.0; LANES],
        departing: [false; LANES],
        stopping: [false; LANES],
        line: [f64::INFINITY; LANES],
        x1: [0.0; LANES],
        v1: [0.0; LANES],
        departing1: [false; LANES],
        ok: [false; LANES],
    };
    for (i, p) in params.iter().enumerate() {
        let (eng, v0) = Engine::new(fit.route, EdmLaw::fast(p), reference.clone(), None, &start);
        engines.push(eng);
        (io.x[i], io.v[i]) = (start.state.x_m, v0);
    }
    let lane = |i: usize| &params[i.min(n - 1)];
    let law = LawLanes {
        a: std::array::from_fn(|i| lane(i).a()),
        b: std::array::from_fn(|i| lane(i).b()),
        theta0: std::array::from_fn(|i| lane(i).theta0()),
        delta: std::array::from_fn(|i| lane(i).delta()),
        launch: std::array::from_fn(|i| lane(i).launch_mps()),
        inv_b: std::array::from_fn(|i| 1.0 / lane(i).b()),
        margin: std::array::from_fn(|i| lane(i).stop_margin_m()),
    };
    let law32 = law.rounded_to_f32();

    let mut sum = [0.0f64; LANES];
    let mut free = [0u32; LANES];
    // Held steps certified ahead (at rest at a stop, see `Engine::hold_steps`).
    let mut hold = [0u32; LANES];
    let mut done = [false; LANES];
    let samples = len.saturating_sub(1).max(1) as f64;
    // The per-lane bookkeeping of a time step is mask arithmetic over all lanes; the lanes
    // that need their engine (a certification, an engine step, the end of a certified
    // stretch) are picked out as bits and visited one by one.
    for k in 0..len {
        let t = t0 + k as f64 * dt;
        let last = k + 1 == len;
        #[cfg(test)]
        let clock = std::time::Instant::now();
        let mut need = 0u64;
        for i in 0..n {
            need |= u64::from(!done[i] & (free[i] == 0) & (hold[i] == 0)) << i;
        }
        for i in Bits(need) {
            free[i] = engines[i].free_steps(t, io.x[i], io.v[i], dt, MAX_FREE_STEPS) as u32;
            (io.stopping[i], io.line[i]) = (false, f64::INFINITY);
            if free[i] == 0 && io.v[i] > 0.0 {
                let (m, line) = engines[i].stop_steps(t, io.x[i], io.v[i], dt, MAX_FREE_STEPS);
                if m > 0 {
                    (free[i], io.stopping[i], io.line[i]) = (m as u32, true, line);
                }
            }
            if free[i] > 0 {
                io.departing[i] = engines[i].departing();
                engines[i].clear_rest();
            } else if io.v[i] <= 0.0 {
                hold[i] = engines[i].hold_steps(t, io.x[i], dt, MAX_FREE_STEPS) as u32;
            }
        }
        let mut any_free = false;
        for i in 0..n {
            io.active[i] = !done[i] & (free[i] > 0);
            any_free |= io.active[i];
        }
        #[cfg(test)]
        let clock = profile::lap(clock, |c| &mut c.certify_ns);
        if any_free {
            if F32 {
                free_step_f32(&law32, &table, &mut seg, &mut io, t, dt, n);
            } else {
                free_step(&law, &table, &mut seg, &mut io, t, dt, n);
            }
        }
        // Kernel steps taken, handed back (the step would come to rest: the engine takes it
        // from the state before), held; the engine's lanes.
        let rec_k = rec[k];
        let sampled = k > 0;
        let mut engine = 0u64;
        let (mut tell, mut eng) = ([false; LANES], [false; LANES]);
        #[cfg(test)]
        let mut counts = [0u64; 4];
        for i in 0..n {
            let active = io.active[i];
            let took = active & (last | io.ok[i]);
            let back = active & !took;
            let held = !done[i] & !active & (hold[i] > 0);
            let e = io.v[i] - rec_k;
            sum[i] += if (took | held) & sampled { e * e } else { 0.0 };
            let moves = took & !last;
            io.x[i] = if moves { io.x1[i] } else { io.x[i] };
            io.v[i] = if moves {
                io.v1[i]
            } else if held {
                0.0
            } else {
                io.v[i]
            };
            io.departing[i] = if moves {
                io.departing1[i]
            } else {
                io.departing[i]
            };
            free[i] = if back { 0 } else { free[i] - u32::from(moves) };
            hold[i] -= u32::from(held);
            // A lane whose certified stretch ends (or is handed back) tells its engine the
            // departing flag; one not taken by the kernel nor held takes an engine step.
            tell[i] = (moves & (free[i] == 0)) | back;
            eng[i] = !done[i] & !took & !held;
            done[i] |= (took | held) & last;
            engine |= u64::from(tell[i] | eng[i]) << i;
            #[cfg(test)]
            {
                counts[0] += u64::from(took);
                counts[1] += u64::from(took & io.stopping[i]);
                counts[2] += u64::from(held);
                counts[3] += u64::from(back);
            }
        }
        #[cfg(test)]
        profile::add(|c| {
            c.free += counts[0];
            c.stop += counts[1];
            c.held += counts[2];
            c.handed_back += counts[3];
        });
        #[cfg(test)]
        let clock = profile::lap(clock, |c| &mut c.free_ns);
        for i in Bits(engine) {
            if tell[i] {
                engines[i].set_departing(io.departing[i]);
            }
            if !eng[i] {
                continue;
            }
            #[cfg(test)]
            profile::add(|c| c.engine[engines[i].engine_step_kind(t, io.v[i])] += 1);
            let mut sink = SqErr { rec, sum: sum[i] };
            match engines[i].step(k, t, io.x[i], io.v[i], dt, &mut sink) {
                Some(next) => (io.x[i], io.v[i]) = next,
                None => done[i] = true,
            }
            sum[i] = sink.sum;
        }
        #[cfg(test)]
        profile::lap(clock, |c| &mut c.engine_ns);
        if bound < f64::INFINITY && k % ABORT_EVERY == ABORT_EVERY - 1 {
            let mut all = true;
            for i in 0..n {
                done[i] |= (sum[i] / samples).sqrt() > bound;
                all &= done[i];
            }
            if all {
                break;
            }
        }
    }
    for (o, s) in out.iter_mut().zip(&sum) {
        *o = (s / samples).sqrt();
    }
}

/// The indices of the set bits of a mask, lowest first.
struct Bits(u64);

impl Iterator for Bits {
    type Item = usize;
    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let i = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(i)
    }
}

/// Where the lane-steps and the time of [`rmse_many`] go, on the calling thread (tests only:
/// the profile test prints it; the library build has none of it).
#[cfg(test)]
pub(crate) mod profile {
    use std::cell::RefCell;
    use std::time::Instant;

    #[derive(Debug, Default, Clone)]
    pub(crate) struct Counts {
        /// Lane-steps taken as free steps.
        pub(crate) free: u64,
        /// Of the free lane-steps, those braking for a stop line.
        pub(crate) stop: u64,
        /// Lane-steps taken as held steps (at rest at a stop).
        pub(crate) held: u64,
        /// Certified free steps handed back to the engine (they would come to rest).
        pub(crate) handed_back: u64,
        /// Engine lane-steps by [`crate::engine::Engine::engine_step_kind`]: rest/hold,
        /// braking for a stop, yellow, other.
        pub(crate) engine: [u64; 4],
        /// Time certifying free steps, taking them, and taking engine steps.
        pub(crate) certify_ns: u64,
        pub(crate) free_ns: u64,
        pub(crate) engine_ns: u64,
    }

    thread_local! {
        static COUNTS: RefCell<Counts> = RefCell::new(Counts::default());
    }

    pub(crate) fn add(f: impl FnOnce(&mut Counts)) {
        COUNTS.with(|c| f(&mut c.borrow_mut()));
    }

    /// Adds the time since `since` to the field `field` picks; returns now.
    pub(crate) fn lap(since: Instant, field: impl FnOnce(&mut Counts) -> &mut u64) -> Instant {
        let now = Instant::now();
        add(|c| *field(c) += (now - since).as_nanos() as u64);
        now
    }

    pub(crate) fn take() -> Counts {
        COUNTS.with(|c| std::mem::take(&mut *c.borrow_mut()))
    }
}

/// The advisory as the free steps read it: per segment `j` (between knots `j` and `j + 1`)
/// `[start, end, speed at the start, slope]` (the slopes of [`crate::reference::slopes`]),
/// and the `(knot, speed)` held before the first and after the last knot.
struct Table {
    /// The segments, padded with copies of the last one to a whole number of half pages
    /// plus a page, so that a page may start at any half page holding a segment.
    segs: Vec<[f64; 4]>,
    /// Real segments.
    count: usize,
    first: (f64, f64),
    last: (f64, f64),
    by_x: bool,
}

impl Table {
    fn new(adv: &Advisory, slopes: &[f64]) -> Self {
        let (k, sp) = (adv.knots(), adv.speeds());
        let n = k.len();
        assert!(
            n >= 2 && slopes.len() + 1 == n,
            "an advisory and its slopes"
        );
        // The lanes keep segment indices in u32; 2³² knots would be 128 GiB of table.
        assert!(
            n < u32::MAX as usize,
            "an advisory of fewer than 2³² − 1 knots"
        );
        let mut segs: Vec<[f64; 4]> = (0..n - 1)
            .map(|j| [k[j], k[j + 1], sp[j], slopes[j]])
            .collect();
        let padded = (n - 1).div_ceil(PAGE / 2) * (PAGE / 2) + PAGE;
        segs.resize(padded, segs[n - 2]);
        Self {
            segs,
            count: n - 1,
            first: (k[0], sp[0]),
            last: (k[n - 1], sp[n - 1]),
            by_x: adv.basis() == traces::AdvisoryBasis::Position,
        }
    }

    /// The segment holding `s` (`k[j] ≤ s < k[j+1]`) for `k[0] < s < k[n−1]`.
    #[inline(never)]
    fn segment(&self, s: f64) -> usize {
        let segs = &self.segs[..self.count];
        (segs.partition_point(|g| g[1] <= s)).min(self.count - 1)
    }
}

/// Segments in the window [`reference_lanes`] reads without bounds checks (a power of two).
const PAGE: usize = 4096;

/// The reference of every active lane at `s` (position or time), as [`AdvisoryRef`] computes
/// it: held before the first and after the last knot, else `v + m·(s − k[j])` on the segment
/// `j` holding `s`. Each lane keeps its segment like the cursor does, moved by up to two
/// segments forward or one back with selects only, read from a fixed-size page of the table
/// (indices masked, so no bounds check stands in the way of gathers) starting at the half page
/// of the rearmost active lane; a lane outside the page, or that moved farther, is looked up
/// again.
#[inline(always)]
fn reference_lanes(
    table: &Table,
    seg: &mut [u32; LANES],
    active: &[bool; LANES],
    s: &[f64; LANES],
    out: &mut [f64; LANES],
    n: usize,
) {
    // Segment indices are u32 (checked in `Table::new`): twice the lanes per vector of index
    // arithmetic, and gathers with 32-bit indices.
    let top = (table.count - 1) as u32;
    let mut rear = top;
    for i in 0..n {
        if active[i] {
            rear = rear.min(seg[i]);
        }
    }
    let half = (PAGE / 2) as u32;
    let base = rear / half * half;
    let page: &[[f64; 4]; PAGE] = table.segs[base as usize..base as usize + PAGE]
        .try_into()
        .expect("the table is padded");
    // Highest index inside the page that is a real segment.
    let top_w = (top - base).min(PAGE as u32 - 1);
    let mask = PAGE as u32 - 1;
    let mut miss = [false; LANES];
    let mut any_miss = false;
    for i in 0..n {
        let si = s[i];
        let j0 = seg[i].min(top);
        let in_page = j0.wrapping_sub(base) <= top_w;
        let w0 = j0.wrapping_sub(base) & mask;
        // The moves from one round of gathers (segment w0 and the next one's end), not a
        // chain of them; the segment reached is checked below.
        let [lo0, hi0, _, _] = page[w0 as usize];
        let hi1 = page[((w0 + 1) & mask) as usize][1];
        let (f1, f2) = (si >= hi0, si >= hi1);
        let w = (w0 + u32::from(f1) + u32::from(f1 & f2))
            .wrapping_sub(u32::from(si < lo0))
            .min(top_w);
        let [lo, hi, v, m] = page[(w & mask) as usize];
        let j = base + w;
        let inside = in_page & (lo <= si) & (si < hi);
        let before = si <= table.first.0;
        let after = si >= table.last.0;
        let r = v + m * (si - lo);
        let r = if after { table.last.1 } else { r };
        out[i] = if before { table.first.1 } else { r };
        // Only active lanes move their segment (an idle one keeps a place to start from).
        seg[i] = if active[i] { j } else { seg[i] };
        miss[i] = active[i] & !(before | after | inside);
        any_miss |= miss[i];
    }
    if any_miss {
        for i in 0..n {
            if miss[i] {
                if s[i].is_nan() {
                    out[i] = f64::NAN;
                    continue;
                }
                let j = table.segment(s[i]);
                seg[i] = j as u32;
                let [lo, _, v, m] = table.segs[j];
                out[i] = v + m * (s[i] - lo);
            }
        }
    }
}

/// One free step's inputs and results for every lane.
struct FreeIo {
    /// Lanes taking a free step (the others compute values nobody reads).
    active: [bool; LANES],
    x: [f64; LANES],
    v: [f64; LANES],
    departing: [bool; LANES],
    /// Lanes braking for a stop line, and the line (`+∞` for the others).
    stopping: [bool; LANES],
    line: [f64; LANES],
    /// End of the step, the departing flag over it, and whether it stayed clear of rest.
    x1: [f64; LANES],
    v1: [f64; LANES],
    departing1: [bool; LANES],
    ok: [bool; LANES],
}

/// A free Heun step from time `t` for the first `n` lanes: both evaluations of the free law
/// and both reference lookups, inlined into each target's [`rmse_chunk`], every loop simple
/// enough to vectorise. The bits are the same on every path (no fused operations, see
/// [`crate::fastmath`]).
#[inline(always)]
fn free_step(
    law: &LawLanes<f64>,
    table: &Table,
    seg: &mut [u32; LANES],
    io: &mut FreeIo,
    t: f64,
    h: f64,
    n: usize,
) {
    let n = n.min(LANES);
    let by_x = table.by_x;
    let (x, v) = (&io.x, &io.v);
    let mut s = [0.0; LANES];
    let mut vr = [0.0; LANES];
    for i in 0..n {
        s[i] = if by_x { x[i] } else { t };
    }
    reference_lanes(table, seg, &io.active, &s, &mut vr, n);
    let (mut num, mut den) = ([1.0; LANES], [1.0; LANES]);
    let (mut raised, mut p) = ([0.0; LANES], [1.0; LANES]);
    for i in 0..n {
        // The update's departing rule: released once the advisory asks for the launch speed.
        let d = io.departing[i] & !(by_x & (vr[i] - law.theta0[i] >= law.launch[i]));
        io.departing1[i] = d;
        (num[i], den[i], raised[i]) = free_ratio(law.theta0[i], law.launch[i], v[i], vr[i], d);
    }
    for i in 0..n {
        p[i] = crate::fastmath::pow_ratio(num[i], den[i], law.delta[i]);
    }
    let (mut f0, mut vp, mut xp) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
    let mut free0 = [true; LANES];
    for i in 0..n {
        let f = free_accel(law.a[i], law.b[i], law.theta0[i], v[i], raised[i], p[i]).0;
        (f0[i], free0[i]) = stop_accel(
            law.b[i],
            law.inv_b[i],
            law.margin[i],
            f,
            v[i],
            io.line[i] - x[i],
            io.stopping[i],
        );
        vp[i] = v[i] + h * f0[i];
        xp[i] = x[i] + 0.5 * h * (v[i] + vp[i]);
        s[i] = if by_x { xp[i] } else { t + h };
    }
    reference_lanes(table, seg, &io.active, &s, &mut vr, n);
    for i in 0..n {
        (num[i], den[i], raised[i]) =
            free_ratio(law.theta0[i], law.launch[i], vp[i], vr[i], io.departing1[i]);
    }
    for i in 0..n {
        p[i] = crate::fastmath::pow_ratio(num[i], den[i], law.delta[i]);
    }
    for i in 0..n {
        let (f, target) = free_accel(law.a[i], law.b[i], law.theta0[i], vp[i], raised[i], p[i]);
        let (f1, free1) = stop_accel(
            law.b[i],
            law.inv_b[i],
            law.margin[i],
            f,
            vp[i],
            io.line[i] - xp[i],
            io.stopping[i],
        );
        let am = 0.5 * (f0[i] + f1);
        let v1 = v[i] + h * am;
        // The free law never crosses its equilibrium within a step (see the engine's Heun).
        let crossed = free0[i] & free1 & ((v[i] - target) * (v1 - target) < 0.0);
        let v1c = if crossed { target } else { v1 };
        let x1 = x[i] + 0.5 * h * (v[i] + v1c);
        // Slowing through the rest speed towards a target below it, or near the line braked
        // for, ends in rest: the engine's step does that.
        let rests = (v1c < REST_SPEED_MPS)
            & (v1c < v[i])
            & ((target < REST_SPEED_MPS) | (io.line[i] - x1 <= STOP_ZONE_M));
        // A stop step starts short of its line (the update would pass it).
        let short = !io.stopping[i] | (x[i] < io.line[i]);
        io.ok[i] = (vp[i] > 0.0) & (v1 > 0.0) & !rests & short;
        io.v1[i] = v1c;
        io.x1[i] = x1;
    }
}

/// [`free_step`] with the laws in `f32` ([`Precision::F32`]): the lookups, the positions and
/// the Heun updates of the speed stay in `f64` (positions reach kilometres over thousands of
/// steps, and speeds integrate thousands of small increments); the speeds, references and
/// distances to the line enter the laws rounded to `f32`, and the accelerations come back
/// exact in `f64`. The `f32` loops hold no `f64` value, so they vectorise at twice the lanes.
#[inline(always)]
fn free_step_f32(
    law: &LawLanes<f32>,
    table: &Table,
    seg: &mut [u32; LANES],
    io: &mut FreeIo,
    t: f64,
    h: f64,
    n: usize,
) {
    let n = n.min(LANES);
    // The loops of f32 only run over whole vectors of 16 (the lanes past `n` compute values
    // nobody reads): a population of 40 would otherwise leave 8 lanes to the scalar remainder.
    let w = (n.div_ceil(16) * 16).min(LANES);
    let by_x = table.by_x;
    let (x, v) = (&io.x, &io.v);
    let mut s = [0.0; LANES];
    let mut vr = [0.0; LANES];
    for i in 0..n {
        s[i] = if by_x { x[i] } else { t };
    }
    reference_lanes(table, seg, &io.active, &s, &mut vr, n);
    // The laws' inputs in f32.
    let (mut v32, mut vr32, mut sl32) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
    for i in 0..n {
        v32[i] = v[i] as f32;
        vr32[i] = vr[i] as f32;
        sl32[i] = (io.line[i] - x[i]) as f32;
    }
    let (mut num, mut den) = ([1.0f32; LANES], [1.0f32; LANES]);
    let (mut raised, mut p) = ([0.0f32; LANES], [1.0f32; LANES]);
    for i in 0..w {
        // The update's departing rule: released once the advisory asks for the launch speed.
        let d = io.departing[i] & !(by_x & (vr32[i] - law.theta0[i] >= law.launch[i]));
        io.departing1[i] = d;
        (num[i], den[i], raised[i]) = free_ratio(law.theta0[i], law.launch[i], v32[i], vr32[i], d);
    }
    for i in 0..w {
        p[i] = crate::fastmath::pow_ratio_f32(num[i], den[i], law.delta[i]);
    }
    let mut f0 = [0.0f32; LANES];
    let mut free0 = [true; LANES];
    for i in 0..w {
        let f = free_accel(law.a[i], law.b[i], law.theta0[i], v32[i], raised[i], p[i]).0;
        (f0[i], free0[i]) = stop_accel(
            law.b[i],
            law.inv_b[i],
            law.margin[i],
            f,
            v32[i],
            sl32[i],
            io.stopping[i],
        );
    }
    let (mut vp, mut xp) = ([0.0; LANES], [0.0; LANES]);
    for i in 0..n {
        vp[i] = v[i] + h * f64::from(f0[i]);
        xp[i] = x[i] + 0.5 * h * (v[i] + vp[i]);
        s[i] = if by_x { xp[i] } else { t + h };
    }
    reference_lanes(table, seg, &io.active, &s, &mut vr, n);
    for i in 0..n {
        v32[i] = vp[i] as f32;
        vr32[i] = vr[i] as f32;
        sl32[i] = (io.line[i] - xp[i]) as f32;
    }
    for i in 0..w {
        (num[i], den[i], raised[i]) = free_ratio(
            law.theta0[i],
            law.launch[i],
            v32[i],
            vr32[i],
            io.departing1[i],
        );
    }
    for i in 0..w {
        p[i] = crate::fastmath::pow_ratio_f32(num[i], den[i], law.delta[i]);
    }
    let mut f1 = [0.0f32; LANES];
    let mut free1 = [true; LANES];
    let mut target = [0.0f32; LANES];
    for i in 0..w {
        let (f, tg) = free_accel(law.a[i], law.b[i], law.theta0[i], v32[i], raised[i], p[i]);
        (f1[i], free1[i]) = stop_accel(
            law.b[i],
            law.inv_b[i],
            law.margin[i],
            f,
            v32[i],
            sl32[i],
            io.stopping[i],
        );
        target[i] = tg;
    }
    for i in 0..n {
        let am = 0.5 * (f64::from(f0[i]) + f64::from(f1[i]));
        let v1 = v[i] + h * am;
        let target = f64::from(target[i]);
        // The free law never crosses its equilibrium within a step (see the engine's Heun).
        let crossed = free0[i] & free1[i] & ((v[i] - target) * (v1 - target) < 0.0);
        let v1c = if crossed { target } else { v1 };
        let x1 = x[i] + 0.5 * h * (v[i] + v1c);
        let rests = (v1c < REST_SPEED_MPS)
            & (v1c < v[i])
            & ((target < REST_SPEED_MPS) | (io.line[i] - x1 <= STOP_ZONE_M));
        let short = !io.stopping[i] | (x[i] < io.line[i]);
        io.ok[i] = (vp[i] > 0.0) & (v1 > 0.0) & !rests & short;
        io.v1[i] = v1c;
        io.x1[i] = x1;
    }
}

#[cfg(test)]
mod tests {
    //! The lockstep evaluator against the scalar engine, on random routes and parameters.
    use super::{FitRun, Precision, rmse_many};
    use crate::engine::{Engine, Sink, Start};
    use crate::law::EdmLaw;
    use crate::reference::{AdvisoryRef, slopes};
    use crate::simulate::State;
    use crate::{EdmFit, EdmParams, SimOptions, gene_bounds};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use traces::{
        Advisory, AdvisoryBasis, Route, RouteSpec, Run, SignalSpec, StopSignSpec, ZoneSpec,
    };

    struct Sq<'r>(&'r [f64], f64);
    impl Sink for Sq<'_> {
        fn sample(&mut self, k: usize, _t: f64, _x: f64, v: f64, _a: f64, _r: f64) -> bool {
            if k > 0 {
                let e = v - self.0[k];
                self.1 += e * e;
            }
            k + 1 < self.0.len()
        }
    }

    /// The scalar engine with the lockstep evaluator's law: the bit-exact reference.
    fn scalar_fast(route: &Route, adv: &Advisory, run: &Run, p: &EdmParams) -> f64 {
        let c = run.channels();
        let start = Start::from(State {
            t_s: c.t_s[0],
            x_m: c.x_m[0],
            v_mps: c.v_mps[0],
        });
        let sl = slopes(adv);
        let reference = AdvisoryRef::with_slopes(adv, &sl);
        let (mut eng, v0) = Engine::new(route, EdmLaw::fast(p), reference, None, &start);
        let mut sink = Sq(&c.v_mps, 0.0);
        eng.run(start.state.t_s, start.state.x_m, v0, run.dt_s(), &mut sink);
        (sink.1 / (c.v_mps.len() - 1) as f64).sqrt()
    }

    fn random_route(rng: &mut ChaCha8Rng) -> Route {
        let length_m = rng.random_range(1500.0..4000.0);
        let cut = rng.random_range(0.3..0.7) * length_m;
        let zones = vec![
            ZoneSpec {
                start_m: 0.0,
                end_m: cut,
                limit_mps: Some(rng.random_range(11.0..20.0)),
                limit_mph: None,
            },
            ZoneSpec {
                start_m: cut,
                end_m: length_m,
                limit_mps: Some(rng.random_range(11.0..25.0)),
                limit_mph: None,
            },
        ];
        // Stops at least 150 m apart, clear of both ends.
        let mut xs: Vec<f64> = Vec::new();
        for _ in 0..rng.random_range(1..6) {
            let x = rng.random_range(200.0..length_m - 100.0);
            if xs.iter().all(|&y| (y - x).abs() > 150.0) {
                xs.push(x);
            }
        }
        let (mut stop_signs, mut signals) = (Vec::new(), Vec::new());
        for x_m in xs {
            if rng.random::<f64>() < 0.35 {
                stop_signs.push(StopSignSpec { x_m });
            } else {
                signals.push(SignalSpec {
                    x_m,
                    green_s: rng.random_range(10.0..40.0),
                    yellow_s: rng.random_range(3.0..5.0),
                    red_s: rng.random_range(10.0..40.0),
                    cycle_s: None,
                    offset_s: rng.random_range(0.0..60.0),
                });
            }
        }
        RouteSpec {
            name: "random".into(),
            length_m,
            zones,
            stop_signs,
            signals,
        }
        .check()
        .expect("a valid random route")
    }

    /// Case `case` of the random comparisons: a random route, a run driven on it by a random
    /// driver with one of three calibrations' advisories, the advisory to fit against (half the
    /// cases the one rebuilt over time) and 13 random genomes.
    fn random_case(
        rng: &mut ChaCha8Rng,
        case: usize,
        base: &EdmParams,
    ) -> (Route, Advisory, Run, Vec<EdmParams>) {
        let route = random_route(rng);
        let advisory_cal = ["moderate", "brisk", "gentle"][case % 3];
        let cal = crate::calibration(advisory_cal).expect("known").params;
        let shown = crate::advisory_for_route(&route, &cal, 0.1).expect("advisory");
        let driver = random_params(rng, base);
        let run = crate::simulate_run(&route, &shown, &driver, &SimOptions::default())
            .expect("a recorded run");
        let adv = if case.is_multiple_of(2) {
            shown
        } else {
            crate::advisory_from_run(&run, AdvisoryBasis::Time).expect("time advisory")
        };
        let params = (0..13).map(|_| random_params(rng, base)).collect();
        (route, adv, run, params)
    }

    fn random_params(rng: &mut ChaCha8Rng, base: &EdmParams) -> EdmParams {
        let genome: Vec<f64> = gene_bounds()
            .iter()
            .map(|&(lo, hi)| {
                // A quarter of the genes on a bound or a whole/half number, as a GA makes them.
                match rng.random_range(0..8) {
                    0 => lo,
                    1 => hi,
                    2 => {
                        ((lo + rng.random::<f64>() * (hi - lo)) * 2.0)
                            .round()
                            .clamp(2.0 * lo, 2.0 * hi)
                            / 2.0
                    }
                    _ => lo + rng.random::<f64>() * (hi - lo),
                }
            })
            .collect();
        EdmParams::from_genome(&genome, base).expect("genome inside the bounds")
    }

    /// Runs of a trace CSV (the trace format's columns, in order), for the profile.
    fn runs_from_csv(path: &str) -> Vec<Run> {
        let text = std::fs::read_to_string(path).expect("readable trace CSV");
        let mut runs = Vec::new();
        let mut cur: Option<(String, String, traces::Channels)> = None;
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            if cur.as_ref().is_none_or(|c| c.0 != f[0]) {
                if let Some((id, d, ch)) = cur.take() {
                    runs.push(Run::new(id, d, ch, &traces::RunRules::default()).expect("run"));
                }
                cur = Some((
                    f[0].into(),
                    f[1].into(),
                    traces::Channels::with_capacity(8000),
                ));
            }
            let ch = &mut cur.as_mut().expect("set above").2;
            let num = |i: usize| f[i].parse::<f64>().expect("number");
            ch.t_s.push(num(2));
            ch.x_m.push(num(3));
            ch.v_mps.push(num(4));
            ch.a_mps2.push(num(5));
            ch.v_ref_mps.push(num(6));
            ch.v_limit_mps.push(num(7));
            ch.d_tl_m.push(f[8].parse().ok());
            ch.tl_phase
                .push(traces::Phase::from_code(f[9].parse().expect("code")).expect("phase"));
            ch.err_mps.push(num(10));
        }
        if let Some((id, d, ch)) = cur {
            runs.push(Run::new(id, d, ch, &traces::RunRules::default()).expect("run"));
        }
        runs
    }

    fn fixture_route() -> Route {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
        let spec: RouteSpec =
            toml::from_str(&std::fs::read_to_string(path).expect("route")).expect("parses");
        spec.check().expect("valid")
    }

    fn print_profile(what: &str, genomes: usize, reps: usize, wall_ns: u128) {
        let c = super::profile::take();
        let engine: u64 = c.engine.iter().sum();
        let all = (c.free + c.held + engine) as f64;
        let time = (c.certify_ns + c.free_ns + c.engine_ns) as f64;
        let pct = |x: u64, of: f64| 100.0 * x as f64 / of;
        println!(
            "{what}: {genomes} genomes × {reps}: {:.1} M genome-steps/s (profiled)\n  lane-steps: \
             free {:.1} % (of which stop mode {:.1}), held {:.1} %, engine {:.1} % (rest/hold {:.1}, braking {:.1}, yellow {:.1}, \
             other {:.1}); handed back {}\n  time: certify {:.1} %, free {:.1} %, engine \
             {:.1} %; per lane-step: free {:.1} ns, engine {:.1} ns",
            all / wall_ns as f64 * 1e3,
            pct(c.free, all),
            pct(c.stop, all),
            pct(c.held, all),
            pct(engine, all),
            pct(c.engine[0], all),
            pct(c.engine[1], all),
            pct(c.engine[2], all),
            pct(c.engine[3], all),
            c.handed_back,
            pct(c.certify_ns, time),
            pct(c.free_ns, time),
            pct(c.engine_ns, time),
            c.free_ns as f64 / c.free as f64,
            c.engine_ns as f64 / engine as f64,
        );
    }

    /// Where the lane-steps go on the bench's run (`benches/lockstep.rs`): at least 95 % of
    /// them in the kernel (free, stop-mode or held steps), so a change that sends steps back
    /// to the scalar engine fails here. With `--nocapture` it also prints the shares of time
    /// (a measurement, not asserted), and the same for the runs of a trace CSV given in
    /// `EDM_PROFILE_CSV` (driven on `fixtures/route.toml`, for example a few runs of
    /// `cargo xtask study generate --csv`):
    /// `cargo test -p edm --release --lib profile_shares -- --nocapture`.
    #[test]
    fn profile_shares() {
        let route = fixture_route();
        let shown = crate::calibration("moderate").expect("known").params;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let params: Vec<EdmParams> = (0..40)
            .map(|_| {
                let genome: Vec<f64> = gene_bounds()
                    .iter()
                    .map(|&(lo, hi)| lo + rng.random::<f64>() * (hi - lo))
                    .collect();
                EdmParams::from_genome(&genome, &shown).expect("inside the bounds")
            })
            .collect();
        let mut out = vec![0.0; params.len()];
        let measure = |what: &str, adv: &Advisory, run: &Run, out: &mut [f64]| {
            let sl = slopes(adv);
            let fit = FitRun {
                route: &route,
                advisory: adv,
                slopes: &sl,
                run,
            };
            rmse_many(&fit, &params, Precision::F64, f64::INFINITY, out);
            let c = super::profile::take();
            let engine: u64 = c.engine.iter().sum();
            let kernel = c.free + c.held;
            let share = kernel as f64 / (kernel + engine) as f64;
            assert!(
                share >= 0.95,
                "{what}: {:.1} % of lane-steps in the kernel",
                100.0 * share
            );
            let reps = 5;
            let t = std::time::Instant::now();
            for _ in 0..reps {
                rmse_many(&fit, &params, Precision::F64, f64::INFINITY, out);
            }
            print_profile(what, params.len(), reps, t.elapsed().as_nanos());
        };
        let adv = crate::advisory_for_route(&route, &shown, 0.1).expect("advisory");
        let driver = crate::calibration("brisk").expect("known").params;
        let run = crate::simulate_run(&route, &adv, &driver, &SimOptions::default()).expect("run");
        measure("bench run", &adv, &run, &mut out);
        if let Ok(path) = std::env::var("EDM_PROFILE_CSV") {
            for run in runs_from_csv(&path) {
                let adv = crate::advisory_from_run(&run, AdvisoryBasis::Position).expect("adv");
                measure(run.run_id(), &adv, &run, &mut out);
            }
        }
    }

    /// Calls `f(case, fit, genomes, base)` for each of 30 random routes with their advisories,
    /// runs and 13 random genomes around `moderate` (the same cases in every test).
    fn each_random_case(mut f: impl FnMut(usize, &FitRun<'_>, &[EdmParams], &EdmParams)) {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let base = crate::calibration("moderate").expect("known").params;
        for case in 0..30 {
            let (route, adv, run, params) = random_case(&mut rng, case, &base);
            let sl = slopes(&adv);
            let fit = FitRun {
                route: &route,
                advisory: &adv,
                slopes: &sl,
                run: &run,
            };
            f(case, &fit, &params, &base);
        }
    }

    #[test]
    fn lockstep_equals_the_scalar_engine_bit_for_bit() {
        let mut free_lane_steps = 0usize;
        each_random_case(|case, fit, params, base| {
            let mut got = vec![0.0; params.len()];
            rmse_many(fit, params, Precision::F64, f64::INFINITY, &mut got);
            let exact = EdmFit::new(fit.route, fit.advisory, fit.run, *base);
            for (p, &g) in params.iter().zip(&got) {
                let want = scalar_fast(fit.route, fit.advisory, fit.run, p);
                assert_eq!(
                    g.to_bits(),
                    want.to_bits(),
                    "case {case}: {g} vs {want}, {p:?}"
                );
                // Against the default law: the power's rounding only.
                let r = exact.rmse(p);
                assert!(
                    (g - r).abs() <= 1e-9 * r.max(1.0),
                    "case {case}: {g} vs {r}"
                );
                // Alone or among others: the same bits.
                let mut one = [0.0];
                rmse_many(
                    fit,
                    std::slice::from_ref(p),
                    Precision::F64,
                    f64::INFINITY,
                    &mut one,
                );
                assert_eq!(one[0].to_bits(), g.to_bits());
            }
            free_lane_steps += fit.run.len();
        });
        assert!(free_lane_steps > 10_000);
        // Every way of taking a step was exercised.
        let c = super::profile::take();
        assert!(
            c.free > c.stop && c.stop > 0 && c.held > 0 && c.engine.iter().all(|&e| e > 0),
            "{c:?}"
        );
    }

    /// Early abort's contract on the random cases, in both precisions: with the bound at each
    /// case's median cost, or at 0, a cost at or below it is the unbounded one bit for bit, and
    /// one above it is a lower bound above the bound; some lanes stop early.
    #[test]
    fn a_bound_keeps_the_costs_below_it_and_bounds_the_rest() {
        let mut cut = 0usize;
        each_random_case(|case, fit, params, _| {
            for precision in [Precision::F64, Precision::F32] {
                let mut full = vec![0.0; params.len()];
                rmse_many(fit, params, precision, f64::INFINITY, &mut full);
                let mut sorted = full.clone();
                sorted.sort_by(f64::total_cmp);
                // The median, and a bound every lane crosses (the whole chunk stops early).
                for bound in [sorted[sorted.len() / 2], 0.0] {
                    let mut got = vec![0.0; params.len()];
                    rmse_many(fit, params, precision, bound, &mut got);
                    for (&g, &f) in got.iter().zip(&full) {
                        if f <= bound {
                            assert_eq!(g.to_bits(), f.to_bits(), "case {case}: {g} vs {f}");
                        } else {
                            assert!(bound < g && g <= f, "case {case}: {bound} < {g} ≤ {f}");
                            cut += usize::from(g < f);
                        }
                    }
                }
            }
        });
        assert!(cut > 30, "{cut} lanes stopped early");
    }

    /// The `f32` laws against the `f64` evaluator (which equals the scalar engine bit for bit,
    /// above) on the same 30 random routes × 13 random genomes: tolerances on the costs'
    /// relative differences. A yellow caught or missed can change one cost by a large amount,
    /// so the bound on the worst differences is loose and the bound on the typical one tight.
    #[test]
    fn lockstep_f32_is_near_the_f64_costs() {
        let mut rel = Vec::new();
        each_random_case(|case, fit, params, _| {
            let (mut c64, mut c32) = (vec![0.0; params.len()], vec![0.0; params.len()]);
            rmse_many(fit, params, Precision::F64, f64::INFINITY, &mut c64);
            rmse_many(fit, params, Precision::F32, f64::INFINITY, &mut c32);
            for (p, (&a, &b)) in params.iter().zip(c64.iter().zip(&c32)) {
                assert!(b.is_finite(), "case {case}: f32 cost {b}, {p:?}");
                rel.push((b - a).abs() / a.max(0.1));
                // Alone or among others: the same bits in f32 too.
                let mut one = [0.0];
                rmse_many(
                    fit,
                    std::slice::from_ref(p),
                    Precision::F32,
                    f64::INFINITY,
                    &mut one,
                );
                assert_eq!(one[0].to_bits(), b.to_bits());
            }
        });
        rel.sort_by(f64::total_cmp);
        let q = |f: f64| rel[((rel.len() - 1) as f64 * f) as usize];
        println!(
            "f32 vs f64, relative cost difference: median {:.2e}, 90 % {:.2e}, 99 % {:.2e}, max {:.2e}",
            q(0.5),
            q(0.9),
            q(0.99),
            q(1.0)
        );
        assert!(q(0.5) <= 1e-6, "median {:e}", q(0.5));
        assert!(q(0.9) <= 1e-5, "90 % {:e}", q(0.9));
        assert!(q(1.0) <= 2e-2, "max {:e}", q(1.0));
    }
}
