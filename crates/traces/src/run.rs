//! One drive: identifiers, a fixed sample step and equal-length channels, validated on entry.

use crate::TraceError;

/// Column names of the trace format (`docs/trace-format.md`), shared by readers and writers.
pub mod columns {
    /// Run identifier (string).
    pub const RUN_ID: &str = "run_id";
    /// Driver (participant) identifier (string).
    pub const DRIVER_ID: &str = "driver_id";
    /// Time since the run's start, s.
    pub const T: &str = "t_s";
    /// Position along the route, m.
    pub const X: &str = "x_m";
    /// Speed, m/s.
    pub const V: &str = "v_mps";
    /// Acceleration, m/s².
    pub const A: &str = "a_mps2";
    /// Advisory speed shown to the driver, m/s.
    pub const V_REF: &str = "v_ref_mps";
    /// Posted speed limit, m/s.
    pub const V_LIMIT: &str = "v_limit_mps";
    /// Distance to the next signalized intersection's stop line, m (empty: none ahead).
    pub const D_TL: &str = "d_tl_m";
    /// Phase code of that light: 0 none, 1 green, 2 yellow, 3 red.
    pub const TL_PHASE: &str = "tl_phase";
    /// Tracking error `v − v_ref`, m/s.
    pub const ERR: &str = "err_mps";
    /// Every column, in the order writers emit them.
    pub const ALL: [&str; 11] = [
        RUN_ID, DRIVER_ID, T, X, V, A, V_REF, V_LIMIT, D_TL, TL_PHASE, ERR,
    ];
}

/// Phase of a traffic light as the driver sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub enum Phase {
    /// No signalized intersection ahead.
    #[default]
    None,
    /// Green.
    Green,
    /// Yellow (amber).
    Yellow,
    /// Red.
    Red,
}

impl Phase {
    /// The code stored in trace files.
    pub fn code(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Green => 1,
            Self::Yellow => 2,
            Self::Red => 3,
        }
    }

    /// The phase's name in lower case (`none`, `green`, `yellow`, `red`), for messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Green => "green",
            Self::Yellow => "yellow",
            Self::Red => "red",
        }
    }

    /// Parses a stored code.
    pub fn from_code(code: i64) -> Option<Self> {
        match code {
            0 => Some(Self::None),
            1 => Some(Self::Green),
            2 => Some(Self::Yellow),
            3 => Some(Self::Red),
            _ => None,
        }
    }
}

/// The sampled channels of a run, one entry per sample. Plain data: [`Run::new`] checks it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Channels {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Position along the route, m.
    pub x_m: Vec<f64>,
    /// Speed, m/s.
    pub v_mps: Vec<f64>,
    /// Acceleration, m/s².
    pub a_mps2: Vec<f64>,
    /// Advisory speed shown to the driver, m/s.
    pub v_ref_mps: Vec<f64>,
    /// Speed limit, m/s.
    pub v_limit_mps: Vec<f64>,
    /// Distance to the next signalized intersection, m; `None` when no light is ahead.
    pub d_tl_m: Vec<Option<f64>>,
    /// Phase of that light; [`Phase::None`] when no light is ahead.
    pub tl_phase: Vec<Phase>,
    /// Tracking error `v − v_ref`, m/s.
    pub err_mps: Vec<f64>,
}

impl Channels {
    /// Empty channels with room for `n` samples.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t_s: Vec::with_capacity(n),
            x_m: Vec::with_capacity(n),
            v_mps: Vec::with_capacity(n),
            a_mps2: Vec::with_capacity(n),
            v_ref_mps: Vec::with_capacity(n),
            v_limit_mps: Vec::with_capacity(n),
            d_tl_m: Vec::with_capacity(n),
            tl_phase: Vec::with_capacity(n),
            err_mps: Vec::with_capacity(n),
        }
    }

    /// Number of samples (length of the time channel).
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// One sample of every channel (a row of a trace file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Position along the route, m.
    pub x_m: f64,
    /// Speed, m/s.
    pub v_mps: f64,
    /// Acceleration, m/s².
    pub a_mps2: f64,
    /// Advisory speed, m/s.
    pub v_ref_mps: f64,
    /// Speed limit, m/s.
    pub v_limit_mps: f64,
    /// Distance to the next light, m (`None`: no light ahead).
    pub d_tl_m: Option<f64>,
    /// Phase of that light.
    pub tl_phase: Phase,
    /// Tracking error `v − v_ref`, m/s.
    pub err_mps: f64,
}

/// Builds a [`Run`] one sample at a time, checking each sample as it arrives.
///
/// Gives exactly what [`Run::new`] gives for the same samples (the same run, or the same
/// error), but a producer that writes samples in a loop, such as a simulator, pays for the
/// check in the same pass instead of a second one over the finished channels.
#[derive(Debug, Clone)]
pub struct RunBuilder {
    ch: Channels,
    rules: RunRules,
    /// The run's step (its first one) and the allowed deviation, once two samples are in.
    dt: f64,
    tol: f64,
    /// False once any sample breaks a rule; [`Self::finish`] then finds and names it.
    ok: bool,
}

impl RunBuilder {
    /// An empty run with room for `n` samples, to be checked against `rules`.
    pub fn with_capacity(n: usize, rules: &RunRules) -> Self {
        Self::reusing(Channels::with_capacity(n), n, rules)
    }

    /// An empty run that writes into `buffers` (for example [`Run::into_channels`] of a run no
    /// longer needed), keeping their allocations, with room for at least `n` samples.
    pub fn reusing(mut buffers: Channels, n: usize, rules: &RunRules) -> Self {
        let c = &mut buffers;
        macro_rules! reset {
            ($($v:ident),*) => {$( c.$v.clear(); c.$v.reserve(n); )*};
        }
        reset!(
            t_s,
            x_m,
            v_mps,
            a_mps2,
            v_ref_mps,
            v_limit_mps,
            d_tl_m,
            tl_phase,
            err_mps
        );
        Self {
            ch: buffers,
            rules: *rules,
            dt: 0.0,
            tol: 0.0,
            ok: true,
        }
    }

    /// Appends one sample.
    #[inline]
    pub fn push(&mut self, s: Sample) {
        let c = &mut self.ch;
        let prev = c.t_s.last().copied();
        if c.t_s.len() == 1 {
            self.dt = s.t_s - c.t_s[0];
            self.tol = self.rules.step_tolerance() * self.dt.abs();
        }
        self.ok &= sample_ok(&s, prev, self.dt, self.tol, self.rules.err_tolerance_mps());
        c.t_s.push(s.t_s);
        c.x_m.push(s.x_m);
        c.v_mps.push(s.v_mps);
        c.a_mps2.push(s.a_mps2);
        c.v_ref_mps.push(s.v_ref_mps);
        c.v_limit_mps.push(s.v_limit_mps);
        c.d_tl_m.push(s.d_tl_m);
        c.tl_phase.push(s.tl_phase);
        c.err_mps.push(s.err_mps);
    }

    /// Samples so far.
    pub fn len(&self) -> usize {
        self.ch.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.ch.is_empty()
    }

    /// The run, or the error [`Run::new`] would give for these samples.
    pub fn finish(
        self,
        run_id: impl Into<String>,
        driver_id: impl Into<String>,
    ) -> Result<Run, TraceError> {
        if !self.ok {
            return Run::new(run_id, driver_id, self.ch, &self.rules);
        }
        let (run_id, driver_id) = (run_id.into(), driver_id.into());
        check_ids(&run_id, &driver_id)?;
        // Every sample passed; the channels have equal lengths by construction.
        let dt_s = mean_step(&run_id, &self.ch.t_s, &self.rules)?;
        Ok(Run {
            run_id,
            driver_id,
            dt_s,
            ch: self.ch,
        })
    }
}

/// What [`Run::new`] accepts, as written (a file, a flag, a struct literal): check it into
/// [`RunRules`]. The defaults suit 10 Hz simulator or logger data.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunRulesRaw {
    /// Allowed deviation of any step from the run's first step, as a fraction of that step;
    /// finite, in [0, 1) (a whole step would accept a repeated time stamp).
    pub step_tolerance: f64,
    /// Shortest usable run, s; finite, ≥ 0 (default 60: longer than one 30 s + 5 s learning
    /// window).
    pub min_duration_s: f64,
    /// Allowed |err − (v − v_ref)|, m/s; finite, ≥ 0.
    pub err_tolerance_mps: f64,
}

impl Default for RunRulesRaw {
    fn default() -> Self {
        RunRules::DEFAULT.raw()
    }
}

impl RunRulesRaw {
    /// The rules, if every field is in its range. A NaN would turn a comparison-based check off
    /// and a negative tolerance would refuse every run, so both are refused here, by field.
    pub fn check(&self) -> Result<RunRules, TraceError> {
        let bad = |field: &'static str, value: f64, reason: &'static str| {
            Err(TraceError::RunRule {
                field,
                value,
                reason,
            })
        };
        let fields = [
            ("step_tolerance", self.step_tolerance),
            ("min_duration_s", self.min_duration_s),
            ("err_tolerance_mps", self.err_tolerance_mps),
        ];
        for (field, value) in fields {
            if !(value.is_finite() && value >= 0.0) {
                return bad(field, value, "must be finite and ≥ 0");
            }
        }
        if self.step_tolerance >= 1.0 {
            return bad("step_tolerance", self.step_tolerance, "must be < 1");
        }
        Ok(RunRules(*self))
    }
}

/// What [`Run::new`] accepts, checked ([`RunRulesRaw::check`]); [`RunRules::DEFAULT`] for the
/// defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunRules(RunRulesRaw);

impl RunRules {
    /// The defaults as a constant, for other constants to build on.
    pub const DEFAULT: Self = Self(RunRulesRaw {
        step_tolerance: 0.02,
        min_duration_s: 60.0,
        err_tolerance_mps: 0.01,
    });

    /// These rules with no minimum duration: for simulated drives and resampled pieces, whose
    /// length is the caller's choice (always valid, so no check is needed).
    pub const fn without_min_duration(self) -> Self {
        Self(RunRulesRaw {
            min_duration_s: 0.0,
            ..self.0
        })
    }

    /// The fields, to edit and check again.
    pub const fn raw(&self) -> RunRulesRaw {
        self.0
    }

    /// Allowed deviation of a step from the first, as a fraction of it.
    pub const fn step_tolerance(&self) -> f64 {
        self.0.step_tolerance
    }

    /// Shortest usable run, s.
    pub const fn min_duration_s(&self) -> f64 {
        self.0.min_duration_s
    }

    /// Allowed |err − (v − v_ref)|, m/s.
    pub const fn err_tolerance_mps(&self) -> f64 {
        self.0.err_tolerance_mps
    }
}

impl Default for RunRules {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// One drive: a run id, a driver id, a fixed sample step and validated channels.
///
/// Invariants (checked by [`Run::new`]): every channel has as many samples as time; every value
/// is finite; speeds, advisory, limit and distances are ≥ 0; time strictly increases with an even
/// step; distance and phase agree on whether a light is ahead; `err = v − v_ref`.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    run_id: String,
    driver_id: String,
    dt_s: f64,
    ch: Channels,
}

impl Run {
    /// Validates channels into a run.
    pub fn new(
        run_id: impl Into<String>,
        driver_id: impl Into<String>,
        channels: Channels,
        rules: &RunRules,
    ) -> Result<Self, TraceError> {
        let run_id = run_id.into();
        let driver_id = driver_id.into();
        check_ids(&run_id, &driver_id)?;
        let dt_s = validate(&run_id, &channels, rules)?;
        Ok(Self {
            run_id,
            driver_id,
            dt_s,
            ch: channels,
        })
    }

    /// Run identifier.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// Driver identifier.
    pub fn driver_id(&self) -> &str {
        &self.driver_id
    }

    /// Sample step, s: the mean step over the run.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The channels.
    pub fn channels(&self) -> &Channels {
        &self.ch
    }

    /// Gives the channels back, for example to edit and validate again.
    pub fn into_channels(self) -> Channels {
        self.ch
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.ch.len()
    }

    /// Always false: a valid run has at least two samples.
    pub fn is_empty(&self) -> bool {
        self.ch.is_empty()
    }

    /// Time from the first to the last sample, s.
    pub fn duration_s(&self) -> f64 {
        self.ch.t_s[self.len() - 1] - self.ch.t_s[0]
    }

    /// Distance from the first to the last sample, m.
    pub fn distance_m(&self) -> f64 {
        self.ch.x_m[self.len() - 1] - self.ch.x_m[0]
    }

    /// Lowest and highest speed, m/s.
    pub fn speed_range(&self) -> (f64, f64) {
        self.ch
            .v_mps
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// Root mean square of the tracking error over the run, m/s.
    pub fn tracking_rmse(&self) -> f64 {
        let s: f64 = self.ch.err_mps.iter().map(|e| e * e).sum();
        (s / self.len() as f64).sqrt()
    }
}

fn check_ids(run_id: &str, driver_id: &str) -> Result<(), TraceError> {
    if run_id.is_empty() {
        return Err(TraceError::EmptyId { what: "run" });
    }
    if driver_id.is_empty() {
        return Err(TraceError::EmptyId { what: "driver" });
    }
    Ok(())
}

fn validate(run: &str, c: &Channels, rules: &RunRules) -> Result<f64, TraceError> {
    let n = c.t_s.len();
    let lens: [(&'static str, usize); 8] = [
        (columns::X, c.x_m.len()),
        (columns::V, c.v_mps.len()),
        (columns::A, c.a_mps2.len()),
        (columns::V_REF, c.v_ref_mps.len()),
        (columns::V_LIMIT, c.v_limit_mps.len()),
        (columns::D_TL, c.d_tl_m.len()),
        (columns::TL_PHASE, c.tl_phase.len()),
        (columns::ERR, c.err_mps.len()),
    ];
    for (column, len) in lens {
        if len != n {
            return Err(TraceError::LengthMismatch {
                run: run.to_owned(),
                column,
                len,
                expected: n,
            });
        }
    }
    let dt = if n >= 2 { c.t_s[1] - c.t_s[0] } else { 0.0 };
    let tol = rules.step_tolerance() * dt.abs();
    // A cheap branch-free pass decides whether each block of rows is valid; only a failing
    // block is re-scanned row by row through the detailed check that builds the error (the
    // same conditions, so the same verdict and the same first failing row).
    let cols = Cols {
        t: &c.t_s[..n],
        x: &c.x_m[..n],
        v: &c.v_mps[..n],
        a: &c.a_mps2[..n],
        v_ref: &c.v_ref_mps[..n],
        v_lim: &c.v_limit_mps[..n],
        err: &c.err_mps[..n],
        d_tl: &c.d_tl_m[..n],
        phase: &c.tl_phase[..n],
        dt,
        tol,
        err_tol: rules.err_tolerance_mps(),
    };
    const BLOCK: usize = 64;
    for start in (0..n).step_by(BLOCK) {
        let end = (start + BLOCK).min(n);
        if !(start..end).fold(true, |ok, i| ok & cols.row_ok(i)) {
            for i in start..end {
                if !cols.row_ok(i) {
                    check_row(run, c, i, dt, tol, rules)?;
                }
            }
        }
    }
    mean_step(run, &c.t_s, rules)
}

/// The run's mean step, once the run is known to be long enough.
fn mean_step(run: &str, t: &[f64], rules: &RunRules) -> Result<f64, TraceError> {
    let n = t.len();
    let duration_s = if n >= 2 { t[n - 1] - t[0] } else { 0.0 };
    if n < 2 || duration_s < rules.min_duration_s() {
        return Err(TraceError::TooShort {
            run: run.to_owned(),
            samples: n,
            duration_s,
            min_duration_s: rules.min_duration_s(),
        });
    }
    Ok(duration_s / (n - 1) as f64)
}

/// The channels of a run of `n` samples, each sliced to `n`, with the step rules.
struct Cols<'a> {
    t: &'a [f64],
    x: &'a [f64],
    v: &'a [f64],
    a: &'a [f64],
    v_ref: &'a [f64],
    v_lim: &'a [f64],
    err: &'a [f64],
    d_tl: &'a [Option<f64>],
    phase: &'a [Phase],
    dt: f64,
    tol: f64,
    err_tol: f64,
}

impl Cols<'_> {
    /// Every rule of row `i` at once, without branches or errors.
    #[inline(always)]
    fn row_ok(&self, i: usize) -> bool {
        let prev = if i == 0 { None } else { Some(self.t[i - 1]) };
        let s = Sample {
            t_s: self.t[i],
            x_m: self.x[i],
            v_mps: self.v[i],
            a_mps2: self.a[i],
            v_ref_mps: self.v_ref[i],
            v_limit_mps: self.v_lim[i],
            d_tl_m: self.d_tl[i],
            tl_phase: self.phase[i],
            err_mps: self.err[i],
        };
        sample_ok(&s, prev, self.dt, self.tol, self.err_tol)
    }
}

/// `!(x > limit)`, as the detailed checks test it (so a NaN limit rejects nothing); written
/// with `!` because `partial_cmp` compiles to a branch here that costs a tenth of a simulation.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn not_above(x: f64, limit: f64) -> bool {
    !(x > limit)
}

/// Every rule of [`Run::new`] for one sample after `prev_t` (`None`: the first), with the run's
/// step `dt` and its tolerance `tol`, at once and without branches: the fast verdict that the
/// detailed checks (which name the failure) only follow when it is false.
#[inline(always)]
fn sample_ok(s: &Sample, prev_t: Option<f64>, dt: f64, tol: f64, err_tol: f64) -> bool {
    let (t, v, v_ref, v_lim, d) = (s.t_s, s.v_mps, s.v_ref_mps, s.v_limit_mps, s.d_tl_m);
    let finite = t.is_finite()
        & s.x_m.is_finite()
        & v.is_finite()
        & s.a_mps2.is_finite()
        & v_ref.is_finite()
        & v_lim.is_finite()
        & d.unwrap_or(0.0).is_finite()
        & s.err_mps.is_finite();
    let speeds = (v >= 0.0) & (v_ref >= 0.0) & (v_lim >= 0.0);
    let light = match (d, s.tl_phase) {
        (Some(d), Phase::Green | Phase::Yellow | Phase::Red) => d >= 0.0,
        (None, Phase::None) => true,
        _ => false,
    };
    let time = prev_t.is_none_or(|prev| (t > prev) & not_above((t - prev - dt).abs(), tol));
    let consistent = not_above((s.err_mps - (v - v_ref)).abs(), err_tol);
    finite & speeds & light & time & consistent
}

/// The checks of row `i` one by one, for the error that names the first one failing.
#[cold]
#[inline(never)]
fn check_row(
    run: &str,
    c: &Channels,
    i: usize,
    dt: f64,
    tol: f64,
    rules: &RunRules,
) -> Result<(), TraceError> {
    let row = i + 1;
    let finite = [
        (columns::T, c.t_s[i]),
        (columns::X, c.x_m[i]),
        (columns::V, c.v_mps[i]),
        (columns::A, c.a_mps2[i]),
        (columns::V_REF, c.v_ref_mps[i]),
        (columns::V_LIMIT, c.v_limit_mps[i]),
        (columns::D_TL, c.d_tl_m[i].unwrap_or(0.0)),
        (columns::ERR, c.err_mps[i]),
    ];
    for (column, value) in finite {
        if !value.is_finite() {
            return Err(TraceError::NotFinite {
                run: run.to_owned(),
                row,
                column,
                value,
            });
        }
    }
    for (column, value) in [
        (columns::V, c.v_mps[i]),
        (columns::V_REF, c.v_ref_mps[i]),
        (columns::V_LIMIT, c.v_limit_mps[i]),
    ] {
        if value < 0.0 {
            return Err(TraceError::NegativeSpeed {
                run: run.to_owned(),
                row,
                column,
                value,
            });
        }
    }
    match (c.d_tl_m[i], c.tl_phase[i]) {
        (Some(d), _) if d < 0.0 => {
            return Err(TraceError::Negative {
                run: run.to_owned(),
                row,
                column: columns::D_TL,
                value: d,
            });
        }
        (Some(_), Phase::None) | (None, Phase::Green | Phase::Yellow | Phase::Red) => {
            return Err(TraceError::LightMismatch {
                run: run.to_owned(),
                row,
                d: c.d_tl_m[i].map_or_else(|| "empty".to_owned(), |d| format!("{d} m")),
                phase: c.tl_phase[i].code(),
            });
        }
        _ => {}
    }
    if i > 0 {
        let (prev, t) = (c.t_s[i - 1], c.t_s[i]);
        if t == prev {
            return Err(TraceError::DuplicateSample {
                run: run.to_owned(),
                row,
                t,
            });
        }
        if t < prev {
            return Err(TraceError::TimeNotIncreasing {
                run: run.to_owned(),
                row,
                prev,
                t,
            });
        }
        let step = t - prev;
        if (step - dt).abs() > tol {
            return Err(TraceError::UnevenStep {
                run: run.to_owned(),
                row,
                step,
                dt,
                tolerance: tol,
            });
        }
    }
    let expected = c.v_mps[i] - c.v_ref_mps[i];
    if (c.err_mps[i] - expected).abs() > rules.err_tolerance_mps() {
        return Err(TraceError::ErrorInconsistent {
            run: run.to_owned(),
            row,
            value: c.err_mps[i],
            expected,
            tolerance: rules.err_tolerance_mps(),
        });
    }
    Ok(())
}
