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
//! The profile of where the lane-steps and the time go is the ignored test `profile_shares`
//! (numbers in `docs/calibrate.md`).
//!
//! Every way performs the same floating-point operations in the same order, so a lane's cost
//! equals, bit for bit, the scalar engine's with the fast-power law ([`EdmLaw::fast`]), and
//! does not depend on which other genomes share the chunk. Against the default law (exact
//! integer powers, `f64::powf`) it differs by the power's rounding only (tested).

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

/// One run to fit, as the evaluator needs it.
pub(crate) struct FitRun<'a> {
    pub(crate) route: &'a Route,
    pub(crate) advisory: &'a Advisory,
    pub(crate) slopes: &'a [f64],
    pub(crate) run: &'a Run,
}

/// Lanes per block of the kernel: one AVX-512 vector of `f64`. Every per-lane loop of a time
/// step runs over one block at a time with a fixed trip count, so the compiler keeps a block's
/// values in registers from the first evaluation of the law to the bookkeeping, and a chunk of
/// `n` genomes costs `⌈n/W⌉` blocks (no scalar remainder loop).
const W: usize = 8;
/// Blocks in a chunk of [`LANES`].
const NB: usize = LANES / W;

/// A value per lane of a block.
type F = [f64; W];
/// A flag per lane of a block.
type B = [bool; W];

/// The free law's constants for the lanes of a block (padding lanes hold a copy of the last
/// genome).
#[derive(Clone, Copy)]
struct LawBlock {
    a: F,
    b: F,
    theta0: F,
    delta: F,
    launch: F,
    /// `1/b` and the rest point's margin before the stop line, for the stop law.
    inv_b: F,
    margin: F,
}

/// The state of the lanes of a block between time steps.
#[derive(Clone, Copy)]
struct LaneBlock {
    x: F,
    v: F,
    departing: B,
    /// Lanes braking for a stop line, and the line (`+∞` for the others).
    stopping: B,
    line: F,
    /// Kernel steps certified ahead, and held steps (at rest at a stop, see
    /// `Engine::hold_steps`).
    free: [usize; W],
    hold: [usize; W],
    /// Lanes past their last sample (padding lanes from the start).
    done: B,
    /// Sum of squared errors so far.
    sum: F,
    /// The advisory segment each lane looked up last, and a copy of it (see
    /// [`reference_block`]).
    seg: Cursor,
}

/// Each lane's advisory segment: its index and a copy of its `[start, end, speed, slope]`,
/// so that a lookup that stays in it reads no table.
#[derive(Clone, Copy)]
struct Cursor {
    j: [usize; W],
    lo: F,
    hi: F,
    v: F,
    m: F,
}

/// The lanes of a flag, as the bits of a mask.
#[inline(always)]
fn bits(m: &B) -> u64 {
    let mut r = 0u64;
    for (j, &b) in m.iter().enumerate() {
        r |= u64::from(b) << j;
    }
    r
}

/// The ratio whose power the free law of [`crate::law::EdmLaw`] takes at `(v, v_r)`, as its
/// numerator and denominator, and the raised reference: `(num, den, v_r')`, with `1/1` where
/// no power is taken.
#[inline(always)]
fn free_ratio(theta0: f64, launch: f64, v: f64, v_r: f64, departing: bool) -> (f64, f64, f64) {
    let v_r = if departing {
        v_r.max(launch + theta0)
    } else {
        v_r
    };
    let vt = v_r - theta0;
    let usable = (vt > 0.0) & (v > 0.0);
    // `v / vt` or `vt / v`, selected: no branch in a lane loop.
    let below = v < v_r;
    let (num, den) = if below { (v, vt) } else { (vt, v) };
    if usable {
        (num, den, v_r)
    } else {
        (1.0, 1.0, v_r)
    }
}

/// The free law of [`crate::law::EdmLaw`] (`free`) given the power `p` of [`free_ratio`]'s
/// ratio, with selects instead of branches; returns the acceleration and the speed it settles
/// at.
#[inline(always)]
fn free_accel(a: f64, b: f64, theta0: f64, v: f64, v_r: f64, p: f64) -> (f64, f64) {
    let vt = v_r - theta0;
    let f_acc = (a * (1.0 - p)).max(-b);
    let f_dec = (-b * (1.0 - p)).min(a);
    let f_moving = if v < v_r { f_acc } else { f_dec };
    let f_pos = if v <= 0.0 { a } else { f_moving };
    let f_rest = if v > 0.0 { -b } else { 0.0 };
    if vt <= 0.0 {
        (f_rest, 0.0)
    } else {
        (f_pos, vt)
    }
}

/// The acceleration of a step's evaluation as the engine's `accel` makes it for a lane braking
/// for the stop line `line` (`stopping`), or free (then it is the free law's `f` as it is: the
/// certified free law stays within the hard cap, and the speed is positive where it is used):
/// the stop law of [`crate::law::EdmLaw`] (`stop`) with selects instead of branches, the
/// smaller one binding, then the safety net. Returns it and whether the free law decided it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn stop_accel(
    b: f64,
    inv_b: f64,
    margin: f64,
    f: f64,
    v: f64,
    x: f64,
    line: f64,
    stopping: bool,
) -> (f64, bool) {
    let s_line = line - x;
    let s = s_line - margin;
    // One division: the far branch's `v²/2s` or the near one's `v²/s_line`, whichever is used.
    let far_mode = s > S_MIN_M;
    let q = v * v / if far_mode { 2.0 * s } else { s_line };
    let far = -q * q * inv_b;
    let need = if s_line > S_MIN_M { q } else { f64::INFINITY };
    let near = -need.max(b);
    let g = if far_mode { far } else { near };
    let g = if v <= 0.0 { 0.0 } else { g };
    let binds = stopping & (g < f);
    let f = if binds { g } else { f };
    let f = if f < -HARD_DECEL_CAP_MPS2 {
        -HARD_DECEL_CAP_MPS2
    } else {
        f
    };
    let f = if f > HARD_DECEL_CAP_MPS2 {
        HARD_DECEL_CAP_MPS2
    } else {
        f
    };
    let f = if (v <= 0.0) & (f < 0.0) { 0.0 } else { f };
    (f, !binds)
}

/// Fit RMSE (m/s, as [`crate::EdmFit::rmse`] defines it) of each parameter set on `fit`,
/// written to `out` (same length as `params`).
pub(crate) fn rmse_many(fit: &FitRun<'_>, params: &[EdmParams], out: &mut [f64]) {
    assert_eq!(params.len(), out.len(), "one output per parameter set");
    for (p, o) in params.chunks(LANES).zip(out.chunks_mut(LANES)) {
        rmse_chunk(fit, p, o);
    }
}

/// [`rmse_many`] for at most [`LANES`] parameter sets: compiled for AVX-512 and AVX2 as well as
/// the baseline and picked at run time (the `multiversion` crate), so that the kernel
/// ([`heun_block`], inlined) and the per-lane bookkeeping around it vectorise alike.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma",))]
fn rmse_chunk<'a>(fit: &FitRun<'a>, params: &[EdmParams], out: &mut [f64]) {
    let n = params.len();
    debug_assert!(n <= LANES && n == out.len());
    if n == 0 {
        return;
    }
    let nb = n.div_ceil(W);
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
    let mut engines = Vec::with_capacity(n);
    let mut st = [LaneBlock {
        x: [start.state.x_m; W],
        v: [0.0; W],
        departing: [false; W],
        stopping: [false; W],
        line: [f64::INFINITY; W],
        free: [0; W],
        hold: [0; W],
        done: [true; W],
        sum: [0.0; W],
        seg: Cursor {
            j: [0; W],
            lo: [f64::NAN; W],
            hi: [f64::NAN; W],
            v: [0.0; W],
            m: [0.0; W],
        },
    }; NB];
    for (i, p) in params.iter().enumerate() {
        let (eng, v0) = Engine::new(fit.route, EdmLaw::fast(p), reference.clone(), None, &start);
        engines.push(eng);
        let (b, j) = (i / W, i % W);
        (st[b].v[j], st[b].done[j]) = (v0, false);
    }
    // Padding lanes drive like the last genome but are done from the start.
    for i in n..nb * W {
        st[i / W].v[i % W] = st[(n - 1) / W].v[(n - 1) % W];
    }
    let lane = |b: usize, j: usize| &params[(b * W + j).min(n - 1)];
    let law: [LawBlock; NB] = std::array::from_fn(|b| LawBlock {
        a: std::array::from_fn(|j| lane(b, j).a()),
        b: std::array::from_fn(|j| lane(b, j).b()),
        theta0: std::array::from_fn(|j| lane(b, j).theta0()),
        delta: std::array::from_fn(|j| lane(b, j).delta()),
        launch: std::array::from_fn(|j| lane(b, j).launch_mps()),
        inv_b: std::array::from_fn(|j| 1.0 / lane(b, j).b()),
        margin: std::array::from_fn(|j| lane(b, j).stop_margin_m()),
    });
    // An advisory over time is the same for every lane: looked up once a step.
    let mut time_cursor = [0usize; 2];
    let mut step = StepOut {
        x1: [[0.0; W]; NB],
        v1: [[0.0; W]; NB],
        departing1: [[false; W]; NB],
        ok: [[false; W]; NB],
    };

    // The lanes that need their engine (a certification, an engine step, the end of a
    // certified stretch) are picked out as bits and visited one by one; everything else of a
    // time step is one pass over the blocks.
    let mut need: u64 = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    for k in 0..len {
        let t = t0 + k as f64 * dt;
        let last = k + 1 == len;
        #[cfg(test)]
        let clock = std::time::Instant::now();
        for i in Bits(need) {
            let (b, j) = (i / W, i % W);
            let s = &mut st[b];
            let eng = &mut engines[i];
            s.free[j] = eng.free_steps(t, s.x[j], s.v[j], dt, MAX_FREE_STEPS);
            (s.stopping[j], s.line[j]) = (false, f64::INFINITY);
            if s.free[j] == 0 && s.v[j] > 0.0 {
                let (m, line) = eng.stop_steps(t, s.x[j], s.v[j], dt, MAX_FREE_STEPS);
                if m > 0 {
                    (s.free[j], s.stopping[j], s.line[j]) = (m, true, line);
                }
            }
            if s.free[j] > 0 {
                s.departing[j] = eng.departing();
                eng.clear_rest();
            } else if s.v[j] <= 0.0 {
                s.hold[j] = eng.hold_steps(t, s.x[j], dt, MAX_FREE_STEPS);
            }
        }
        #[cfg(test)]
        let clock = profile::lap(clock, |c| &mut c.certify_ns);
        let by_time = (!table.by_x).then(|| {
            (
                table.at(t, &mut time_cursor[0]),
                table.at(t + dt, &mut time_cursor[1]),
            )
        });
        // Kernel steps taken, handed back (the step would come to rest: the engine takes it
        // from the state before), held; the engine's lanes.
        let rec_k = rec[k];
        let sampled = k > 0;
        let (mut tell_bits, mut eng_bits) = (0u64, 0u64);
        need = 0;
        #[cfg(test)]
        let mut counts = [0u64; 4];
        let mut active = [[false; W]; NB];
        let mut any_active = 0u64;
        for (a, s) in active[..nb].iter_mut().zip(&st) {
            for j in 0..W {
                a[j] = !s.done[j] & (s.free[j] > 0);
            }
            any_active |= bits(a);
        }
        if any_active != 0 {
            heun_blocks(&law, &table, &mut st, &active, nb, dt, by_time, &mut step);
        } else {
            step.ok = [[false; W]; NB];
        }
        for (b, s) in st[..nb].iter_mut().enumerate() {
            let (active, x1, v1) = (&active[b], &step.x1[b], &step.v1[b]);
            let (departing1, ok) = (&step.departing1[b], &step.ok[b]);
            let m = settle(s, active, (x1, v1, departing1, ok), last, sampled, rec_k);
            #[cfg(test)]
            {
                let c = |f: &B| u64::from(bits(f).count_ones());
                let stop: B = std::array::from_fn(|j| m.took[j] & s.stopping[j]);
                counts[0] += c(&m.took);
                counts[1] += c(&stop);
                counts[2] += c(&m.held);
                counts[3] += c(&m.back);
            }
            let (tell, eng, needs) = (m.tell, m.eng, m.needs);
            tell_bits |= bits(&tell) << (b * W);
            eng_bits |= bits(&eng) << (b * W);
            need |= bits(&needs) << (b * W);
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
        for i in Bits(tell_bits | eng_bits) {
            let (b, j) = (i / W, i % W);
            let s = &mut st[b];
            if tell_bits >> i & 1 == 1 {
                engines[i].set_departing(s.departing[j]);
            }
            if eng_bits >> i & 1 == 0 {
                continue;
            }
            #[cfg(test)]
            profile::add(|c| c.engine[engines[i].engine_step_kind(t, s.v[j])] += 1);
            let mut sink = SqErr { rec, sum: s.sum[j] };
            match engines[i].step(k, t, s.x[j], s.v[j], dt, &mut sink) {
                Some(next) => (s.x[j], s.v[j]) = next,
                None => {
                    s.done[j] = true;
                    need &= !(1u64 << i);
                }
            }
            s.sum[j] = sink.sum;
        }
        #[cfg(test)]
        profile::lap(clock, |c| &mut c.engine_ns);
    }
    let samples = len.saturating_sub(1).max(1) as f64;
    for (i, o) in out.iter_mut().enumerate() {
        *o = (st[i / W].sum[i % W] / samples).sqrt();
    }
}

/// What a time step's bookkeeping decided for the lanes of a block.
struct Settled {
    /// Lanes whose certified stretch ends (or is handed back): their engine is told the
    /// departing flag.
    tell: B,
    /// Lanes that take an engine step.
    eng: B,
    /// Lanes that need a certification at the next step.
    needs: B,
    /// Kernel steps taken, held steps, kernel steps handed back (the profile's counts).
    took: B,
    held: B,
    back: B,
}

/// The bookkeeping of a time step for a block, after its kernel step `(x1, v1, departing1,
/// ok)`: kernel steps taken, handed back (the step would come to rest: the engine takes it
/// from the state before) or held; the squared error of the sample at the step's start; the
/// lanes for their engines. Mask arithmetic only, on a copy, so that it vectorises.
#[inline(always)]
fn settle(
    s: &mut LaneBlock,
    active: &B,
    (x1, v1, departing1, ok): (&F, &F, &B, &B),
    last: bool,
    sampled: bool,
    rec_k: f64,
) -> Settled {
    let (x, v, departing, free, hold, done, sum) =
        (s.x, s.v, s.departing, s.free, s.hold, s.done, s.sum);
    let (mut nx, mut nv, mut nd, mut nfree) = ([0.0; W], [0.0; W], [false; W], [0usize; W]);
    let (mut nhold, mut ndone, mut nsum) = ([0usize; W], [false; W], [0.0; W]);
    let mut m = Settled {
        tell: [false; W],
        eng: [false; W],
        needs: [false; W],
        took: [false; W],
        held: [false; W],
        back: [false; W],
    };
    for j in 0..W {
        let took = active[j] & (last | ok[j]);
        let back = active[j] & !took;
        let held = !done[j] & !active[j] & (hold[j] > 0);
        let e = v[j] - rec_k;
        nsum[j] = sum[j] + if (took | held) & sampled { e * e } else { 0.0 };
        let moves = took & !last;
        nx[j] = if moves { x1[j] } else { x[j] };
        nv[j] = if moves {
            v1[j]
        } else if held {
            0.0
        } else {
            v[j]
        };
        nd[j] = if moves { departing1[j] } else { departing[j] };
        nfree[j] = if back {
            0
        } else {
            free[j] - usize::from(moves)
        };
        nhold[j] = hold[j] - usize::from(held);
        // A lane whose certified stretch ends (or is handed back) tells its engine the
        // departing flag; one not taken by the kernel nor held takes an engine step.
        m.tell[j] = (moves & (nfree[j] == 0)) | back;
        m.eng[j] = !done[j] & !took & !held;
        ndone[j] = done[j] | ((took | held) & last);
        m.needs[j] = !ndone[j] & (nfree[j] == 0) & (nhold[j] == 0);
        (m.took[j], m.held[j], m.back[j]) = (took, held, back);
    }
    (s.x, s.v, s.departing, s.free) = (nx, nv, nd, nfree);
    (s.hold, s.done, s.sum) = (nhold, ndone, nsum);
    m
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

    /// The reference at `s` as [`reference_block`] computes it for a lane, from a cursor kept
    /// between calls (for an advisory over time, where every lane reads the same `s`).
    #[inline(always)]
    fn at(&self, s: f64, cursor: &mut usize) -> f64 {
        if s <= self.first.0 {
            return self.first.1;
        }
        if s >= self.last.0 {
            return self.last.1;
        }
        let mut j = (*cursor).min(self.count - 1);
        for _ in 0..2 {
            j = if s >= self.segs[j][1] {
                (j + 1).min(self.count - 1)
            } else {
                j
            };
        }
        if !(self.segs[j][0] <= s && s < self.segs[j][1]) {
            j = self.segment(s);
        }
        *cursor = j;
        let [lo, _, v, m] = self.segs[j];
        v + m * (s - lo)
    }
}

/// Segments in the window [`reference_block`] reads without bounds checks (a power of two).
const PAGE: usize = 4096;

/// The reference of every active lane of a block at `s` (position), as [`AdvisoryRef`]
/// computes it: held before the first and after the last knot, else `v + m·(s − k[j])` on the
/// segment `j` holding `s`. A lane still inside the segment of its cursor reads it from the
/// cursor's copy, so a block whose lanes all stay (the usual case for the first evaluation of
/// a step: its position is that of the previous step's second) reads no table. Otherwise each
/// lane moves its segment like the scalar cursor does, by up to two segments forward or one
/// back with selects only, read from a fixed-size page of the table (indices masked, so no
/// bounds check stands in the way of gathers) starting at the half page of the block's
/// rearmost active lane; a lane outside the page, or that moved farther, is looked up again.
#[inline(always)]
fn reference_block(table: &Table, cur: &mut Cursor, active: &B, s: &F) -> F {
    let mut out = [0.0; W];
    let mut stays = [false; W];
    for j in 0..W {
        let si = s[j];
        let before = si <= table.first.0;
        let after = si >= table.last.0;
        let r = cur.v[j] + cur.m[j] * (si - cur.lo[j]);
        let r = if after { table.last.1 } else { r };
        out[j] = if before { table.first.1 } else { r };
        let inside = (cur.lo[j] <= si) & (si < cur.hi[j]);
        stays[j] = !active[j] | before | after | inside;
    }
    if bits(&stays) == (1u64 << W) - 1 {
        return out;
    }
    let top = table.count - 1;
    let mut rear = top;
    for j in 0..W {
        rear = if active[j] { rear.min(cur.j[j]) } else { rear };
    }
    let base = rear / (PAGE / 2) * (PAGE / 2);
    let page: &[[f64; 4]; PAGE] = table.segs[base..base + PAGE]
        .try_into()
        .expect("the table is padded");
    // Highest index inside the page that is a real segment.
    let top_w = (top - base).min(PAGE - 1);
    let mut miss = [false; W];
    for j in 0..W {
        let si = s[j];
        let j0 = cur.j[j].min(top);
        let in_page = j0.wrapping_sub(base) <= top_w;
        let w0 = j0.wrapping_sub(base) & (PAGE - 1);
        // The moves from one round of gathers (segment w0 and the next one's end), not a
        // chain of them; the segment reached is checked below.
        let [lo0, hi0, _, _] = page[w0];
        let hi1 = page[(w0 + 1) & (PAGE - 1)][1];
        let (f1, f2) = (si >= hi0, si >= hi1);
        let w = (w0 + usize::from(f1) + usize::from(f1 & f2))
            .wrapping_sub(usize::from(si < lo0))
            .min(top_w);
        let [lo, hi, v, m] = page[w & (PAGE - 1)];
        let inside = in_page & (lo <= si) & (si < hi);
        let r = v + m * (si - lo);
        // Lanes that stayed keep their value and cursor; only active lanes move (an idle one
        // keeps a place to start from).
        let moved = !stays[j] & inside;
        out[j] = if moved { r } else { out[j] };
        cur.j[j] = if moved { base + w } else { cur.j[j] };
        cur.lo[j] = if moved { lo } else { cur.lo[j] };
        cur.hi[j] = if moved { hi } else { cur.hi[j] };
        cur.v[j] = if moved { v } else { cur.v[j] };
        cur.m[j] = if moved { m } else { cur.m[j] };
        miss[j] = !stays[j] & !inside;
    }
    if bits(&miss) != 0 {
        for j in 0..W {
            if miss[j] {
                if s[j].is_nan() {
                    out[j] = f64::NAN;
                    continue;
                }
                let i = table.segment(s[j]);
                let [lo, hi, v, m] = table.segs[i];
                (cur.j[j], cur.lo[j], cur.hi[j], cur.v[j], cur.m[j]) = (i, lo, hi, v, m);
                out[j] = v + m * (s[j] - lo);
            }
        }
    }
    out
}

/// The end of a kernel step for every lane: `(x1, v1)`, the departing flag over it, and
/// whether it stayed clear of rest.
struct StepOut {
    x1: [F; NB],
    v1: [F; NB],
    departing1: [B; NB],
    ok: [B; NB],
}

/// A kernel Heun step of length `h` for the first `nb` blocks (the inactive lanes compute
/// values nobody reads): both evaluations of the free law, or the stop law for a lane braking
/// for its line, and both reference lookups (given as `(at t, at t + h)` for an advisory over
/// time), inlined into each target's [`rmse_chunk`]. Each stage is one loop over the blocks
/// with a fixed-width loop over a block's lanes inside, which vectorises, and whose blocks are
/// independent of each other, so the processor overlaps their long chains (the power's
/// polynomials, the divisions) instead of waiting on one block's. The bits are the same on
/// every path (no fused operations, see [`crate::fastmath`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn heun_blocks(
    law: &[LawBlock; NB],
    table: &Table,
    st: &mut [LaneBlock; NB],
    active: &[B; NB],
    nb: usize,
    h: f64,
    by_time: Option<(f64, f64)>,
    out: &mut StepOut,
) {
    let nb = nb.min(NB);
    let by_x = table.by_x;
    let mut vr = [[0.0; W]; NB];
    for b in 0..nb {
        vr[b] = match by_time {
            Some((r, _)) => [r; W],
            None => reference_block(table, &mut st[b].seg, &active[b], &st[b].x),
        };
    }
    // The power in a loop of its own: its long chain of dependent operations overlaps across
    // the blocks only when nothing else lengthens the loop's body.
    let (mut num, mut den, mut raised) = ([[1.0; W]; NB], [[1.0; W]; NB], [[0.0; W]; NB]);
    let mut p = [[1.0; W]; NB];
    for b in 0..nb {
        let d = departing_over(&law[b], &st[b].departing, &vr[b], by_x);
        out.departing1[b] = d;
        (num[b], den[b], raised[b]) = ratios(&law[b], &st[b].v, &vr[b], &d);
    }
    for b in 0..nb {
        p[b] = powers(&law[b], &num[b], &den[b]);
    }
    let (mut f0, mut vp, mut xp) = ([[0.0; W]; NB], [[0.0; W]; NB], [[0.0; W]; NB]);
    let mut free0 = [[true; W]; NB];
    for b in 0..nb {
        (f0[b], free0[b], vp[b], xp[b]) = predictor(&law[b], &st[b], &raised[b], &p[b], h);
    }
    for b in 0..nb {
        vr[b] = match by_time {
            Some((_, r)) => [r; W],
            None => reference_block(table, &mut st[b].seg, &active[b], &xp[b]),
        };
    }
    for b in 0..nb {
        (num[b], den[b], raised[b]) = ratios(&law[b], &vp[b], &vr[b], &out.departing1[b]);
    }
    for b in 0..nb {
        p[b] = powers(&law[b], &num[b], &den[b]);
    }
    for b in 0..nb {
        let pred = (&f0[b], &free0[b], &vp[b], &xp[b]);
        (out.x1[b], out.v1[b], out.ok[b]) =
            corrector(&law[b], &st[b], (&raised[b], &p[b]), pred, h);
    }
}

/// The update's departing rule for a block: released once the advisory asks for the launch
/// speed.
#[inline(always)]
fn departing_over(law: &LawBlock, departing: &B, vr: &F, by_x: bool) -> B {
    std::array::from_fn(|j| departing[j] & !(by_x & (vr[j] - law.theta0[j] >= law.launch[j])))
}

/// [`free_ratio`] for the lanes of a block at speeds `v` and references `vr`.
#[inline(always)]
fn ratios(law: &LawBlock, v: &F, vr: &F, departing: &B) -> (F, F, F) {
    let (mut num, mut den, mut raised) = ([1.0; W], [1.0; W], [0.0; W]);
    for j in 0..W {
        (num[j], den[j], raised[j]) =
            free_ratio(law.theta0[j], law.launch[j], v[j], vr[j], departing[j]);
    }
    (num, den, raised)
}

/// The powers `(num/den)^δ` of a block ([`crate::fastmath::pow_ratio`]).
#[inline(always)]
fn powers(law: &LawBlock, num: &F, den: &F) -> F {
    let mut p = [1.0; W];
    for j in 0..W {
        p[j] = crate::fastmath::pow_ratio(num[j], den[j], law.delta[j]);
    }
    p
}

/// The first evaluation of Heun's method for a block, given its powers: the acceleration,
/// whether the free law decided it, and the predicted speed and position.
#[inline(always)]
fn predictor(law: &LawBlock, s: &LaneBlock, raised: &F, p: &F, h: f64) -> (F, B, F, F) {
    let (x, v) = (&s.x, &s.v);
    let (mut f0, mut vp, mut xp) = ([0.0; W], [0.0; W], [0.0; W]);
    let mut free0 = [true; W];
    for j in 0..W {
        let f = free_accel(law.a[j], law.b[j], law.theta0[j], v[j], raised[j], p[j]).0;
        (f0[j], free0[j]) = stop_accel(
            law.b[j],
            law.inv_b[j],
            law.margin[j],
            f,
            v[j],
            x[j],
            s.line[j],
            s.stopping[j],
        );
        vp[j] = v[j] + h * f0[j];
        xp[j] = x[j] + 0.5 * h * (v[j] + vp[j]);
    }
    (f0, free0, vp, xp)
}

/// The second evaluation of Heun's method for a block, given its powers at the predicted
/// state, and the step's end: `(x1, v1, ok)`.
#[inline(always)]
fn corrector(
    law: &LawBlock,
    s: &LaneBlock,
    (raised, p): (&F, &F),
    (f0, free0, vp, xp): (&F, &B, &F, &F),
    h: f64,
) -> (F, F, B) {
    let (x, v) = (&s.x, &s.v);
    let (mut x1, mut v1, mut ok) = ([0.0; W], [0.0; W], [false; W]);
    for j in 0..W {
        let (f, target) = free_accel(law.a[j], law.b[j], law.theta0[j], vp[j], raised[j], p[j]);
        let (f1, free1) = stop_accel(
            law.b[j],
            law.inv_b[j],
            law.margin[j],
            f,
            vp[j],
            xp[j],
            s.line[j],
            s.stopping[j],
        );
        let am = 0.5 * (f0[j] + f1);
        let v_end = v[j] + h * am;
        // The free law never crosses its equilibrium within a step (see the engine's Heun).
        let crossed = free0[j] & free1 & ((v[j] - target) * (v_end - target) < 0.0);
        let v1c = if crossed { target } else { v_end };
        let x_end = x[j] + 0.5 * h * (v[j] + v1c);
        // Slowing through the rest speed towards a target below it, or near the line braked
        // for, ends in rest: the engine's step does that.
        let rests = (v1c < REST_SPEED_MPS)
            & (v1c < v[j])
            & ((target < REST_SPEED_MPS) | (s.line[j] - x_end <= STOP_ZONE_M));
        // A stop step starts short of its line (the update would pass it).
        let short = !s.stopping[j] | (x[j] < s.line[j]);
        ok[j] = (vp[j] > 0.0) & (v_end > 0.0) & !rests & short;
        v1[j] = v1c;
        x1[j] = x_end;
    }
    (x1, v1, ok)
}

#[cfg(test)]
mod tests {
    //! The lockstep evaluator against the scalar engine, on random routes and parameters.
    use super::{FitRun, rmse_many};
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
            rmse_many(&fit, &params, out);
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
                rmse_many(&fit, &params, out);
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

    #[test]
    fn lockstep_equals_the_scalar_engine_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let base = crate::calibration("moderate").expect("known").params;
        let mut free_lane_steps = 0usize;
        for case in 0..30 {
            let route = random_route(&mut rng);
            let advisory_cal = ["moderate", "brisk", "gentle"][case % 3];
            let cal = crate::calibration(advisory_cal).expect("known").params;
            let shown = crate::advisory_for_route(&route, &cal, 0.1).expect("advisory");
            let driver = random_params(&mut rng, &base);
            let run = crate::simulate_run(&route, &shown, &driver, &SimOptions::default())
                .expect("a recorded run");
            // Half the cases fit against the advisory rebuilt over time.
            let adv = if case % 2 == 0 {
                shown.clone()
            } else {
                crate::advisory_from_run(&run, AdvisoryBasis::Time).expect("time advisory")
            };
            let params: Vec<EdmParams> = (0..13).map(|_| random_params(&mut rng, &base)).collect();
            let sl = slopes(&adv);
            let fit = FitRun {
                route: &route,
                advisory: &adv,
                slopes: &sl,
                run: &run,
            };
            let mut got = vec![0.0; params.len()];
            rmse_many(&fit, &params, &mut got);
            let exact = EdmFit::new(&route, &adv, &run, base);
            for (p, &g) in params.iter().zip(&got) {
                let want = scalar_fast(&route, &adv, &run, p);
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
                rmse_many(&fit, std::slice::from_ref(p), &mut one);
                assert_eq!(one[0].to_bits(), g.to_bits());
            }
            free_lane_steps += run.len();
        }
        assert!(free_lane_steps > 10_000);
        // Every way of taking a step was exercised.
        let c = super::profile::take();
        assert!(
            c.free > c.stop && c.stop > 0 && c.held > 0 && c.engine.iter().all(|&e| e > 0),
            "{c:?}"
        );
    }
}
