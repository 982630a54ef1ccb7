//! Learning data: per-sample features, sliding history/horizon windows and a min–max scaler.
//!
//! Features, in this order (the paper's `x_t`): speed, acceleration, distance to the next light
//! (capped; the cap also stands for "no light ahead"), advisory speed, light phase code, tracking
//! error; and, only when the spec asks for it ([`WindowSpec::spat_cap_s`]), the time until the
//! light ahead changes phase (SPaT), read from the route's signal programs. Targets (`y_t`):
//! speed and tracking error. The "known" channels are what a connected vehicle knows of the
//! horizon in advance: the advisory and the phase.
//!
//! Arrays are flat `f32`, row-major: inputs `[n, history, n_inputs]` (`n_inputs` is
//! [`WindowSpec::n_inputs`]: 6, or 7 with SPaT), targets `[n, horizon, 2]`, known
//! `[n, horizon, 2]`. Window `i` covers samples `start .. start + history` of its run as history
//! and `start + history .. start + history + horizon` as horizon: the first target sample
//! directly follows the last history sample.
//!
//! The acceleration input is a choice of the spec ([`AccelInput`]): the run's recorded channel
//! (the default, what every model trained so far read) or the backward difference of speed,
//! the one definition a closed-loop rollout can reproduce from the model's own speeds.

use serde::{Deserialize, Serialize};

use crate::{LightState, Phase, Route, Run, TraceError};

/// Number of input features of the paper's configuration (no SPaT input).
pub const N_INPUTS: usize = 6;
/// Most input features a spec can read: the paper's six and the SPaT input.
pub const MAX_INPUTS: usize = 7;
/// One sample's features; a spec reads the first [`WindowSpec::n_inputs`] of them (the SPaT
/// slot is 0 when the spec does not read it).
pub type FeatureRow = [f64; MAX_INPUTS];
/// Number of predicted features.
pub const N_OUTPUTS: usize = 2;
/// Number of channels known over the horizon in advance.
pub const N_KNOWN: usize = 2;
/// Input feature names, in order (a spec without SPaT reads the first six).
pub const INPUT_NAMES: [&str; MAX_INPUTS] = [
    "v_mps",
    "a_mps2",
    "d_tl_m",
    "v_ref_mps",
    "tl_phase",
    "err_mps",
    "t_tl_change_s",
];
/// Index of speed among the inputs.
pub const F_V: usize = 0;
/// Index of acceleration among the inputs.
pub const F_A: usize = 1;
/// Index of distance to the light among the inputs.
pub const F_DTL: usize = 2;
/// Index of the advisory among the inputs.
pub const F_VREF: usize = 3;
/// Index of the phase code among the inputs.
pub const F_PHASE: usize = 4;
/// Index of the tracking error among the inputs.
pub const F_ERR: usize = 5;
/// Index of the SPaT input (time until the light ahead changes phase, s), when read.
pub const F_SPAT: usize = 6;
/// The SPaT cap the command line uses when none is given, s: a minute, beyond which a light's
/// next change does not bear on how a driver approaches it (longer than the reds and greens
/// of common fixed-time programs, which the cap then leaves exact).
pub const DEFAULT_SPAT_CAP_S: f64 = 60.0;
/// Largest SPaT cap a spec accepts, s (an hour: far beyond any signal cycle).
pub const MAX_SPAT_CAP_S: f64 = 3600.0;
/// Which input feature each output is (speed, error).
pub const OUTPUT_FEATURES: [usize; N_OUTPUTS] = [F_V, F_ERR];
/// Which input feature each known channel is (advisory, phase).
pub const KNOWN_FEATURES: [usize; N_KNOWN] = [F_VREF, F_PHASE];

/// Which acceleration the acceleration input (`a_mps2`, index [`F_A`]) is.
///
/// Serialised as `"recorded"` / `"backward_difference"` (the field `accel` of a
/// [`WindowSpec`]); a spec stored without the field (every model file written before the
/// choice existed) reads as [`AccelInput::Recorded`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AccelInput {
    /// The run's recorded acceleration channel `a_mps2`, as is. For recorded and simulated
    /// drives it carries the pedal lag of the vehicle, which a closed-loop rollout cannot
    /// reproduce from predicted speeds: it feeds the backward difference instead, so the model
    /// reads in closed loop a different definition than it was trained on. The default, so
    /// that nothing changes unless asked.
    #[default]
    Recorded,
    /// The backward difference of speed over the run's step between the two samples,
    /// `(v[i] − v[i−1]) / (t[i] − t[i−1])`, and exactly 0 at the first sample of a run (there
    /// is no earlier speed; a rollout's seed history then starts the same way). A function of
    /// the speeds and times alone, so a rollout computes it identically from its own speeds.
    BackwardDifference,
}

impl AccelInput {
    /// Both choices, in declaration order.
    pub const ALL: [AccelInput; 2] = [AccelInput::Recorded, AccelInput::BackwardDifference];

    /// The name serde reads and writes (`"recorded"`, `"backward_difference"`).
    pub fn name(self) -> &'static str {
        match self {
            AccelInput::Recorded => "recorded",
            AccelInput::BackwardDifference => "backward_difference",
        }
    }

    /// The choice named `name` ([`AccelInput::name`]), if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }

    /// The acceleration input of a sample at time `t_s` with speed `v_mps` and recorded
    /// acceleration `a_mps2`, given the previous sample's `(t_s, v_mps)` (`None` at the first
    /// sample of a run). The one place the definition lives: [`WindowSpec::features`] and a
    /// closed-loop rollout both call it.
    #[inline]
    pub fn value(self, prev: Option<(f64, f64)>, t_s: f64, v_mps: f64, a_mps2: f64) -> f64 {
        match (self, prev) {
            (AccelInput::Recorded, _) => a_mps2,
            (AccelInput::BackwardDifference, None) => 0.0,
            (AccelInput::BackwardDifference, Some((t0, v0))) => (v_mps - v0) / (t_s - t0),
        }
    }
}

/// What a stored [`WindowSpec`] without `accel` was trained with: the recorded channel, the
/// only definition before the choice existed. Deliberately not `AccelInput::default()`, so
/// that changing the default for new specs cannot reinterpret old model files.
fn accel_of_specs_without_it() -> AccelInput {
    AccelInput::Recorded
}

/// Window geometry, in samples of the (already resampled) runs.
///
/// | field | meaning | unit | default | range |
/// | --- | --- | --- | --- | --- |
/// | `history` | samples fed to the encoder | samples | 30 (30 s at 1 Hz) | ≥ 1 |
/// | `horizon` | samples predicted | samples | 5 (5 s at 1 Hz) | ≥ 1 |
/// | `stride` | samples between consecutive window starts | samples | 1 | ≥ 1 |
/// | `d_tl_cap_m` | distances to a light beyond this (and "no light ahead") read as this | m | 500 | finite, > 0 |
/// | `accel` | what the acceleration input is ([`AccelInput`]) | — | `recorded` | `recorded`, `backward_difference` |
/// | `spat_cap_s` | the SPaT input: time until the light ahead changes phase, capped at this (the cap also stands for "no light ahead"); absent: no SPaT input (the paper's) | s | absent | finite, > 0, ≤ 3600 |
///
/// The fields are public for compatibility (model files and callers build the struct
/// directly); [`WindowSpec::new`] and [`WindowSpec::check`] return a checked spec, and every
/// consumer in this crate checks the spec it is given. [`WindowSpec::new`] takes the recorded
/// acceleration; [`WindowSpec::with_accel`] picks the other.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowSpec {
    /// History samples fed to the encoder (paper: 30 s at 1 Hz = 30).
    pub history: usize,
    /// Horizon samples predicted (paper: 5 s at 1 Hz = 5).
    pub horizon: usize,
    /// Samples between consecutive window starts.
    pub stride: usize,
    /// Distances to a light beyond this (and "no light ahead") read as this, m.
    pub d_tl_cap_m: f64,
    /// What the acceleration input is; `recorded` when a stored spec lacks the field.
    #[serde(default = "accel_of_specs_without_it")]
    pub accel: AccelInput,
    /// The SPaT input's cap, s: when present, a seventh input is the time until the light
    /// ahead changes phase, at most this (and this when no light is ahead), computed from the
    /// route's fixed-time programs. Absent (the paper's configuration, and every model file
    /// written before the input existed): six inputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spat_cap_s: Option<f64>,
}

impl Default for WindowSpec {
    fn default() -> Self {
        Self {
            history: 30,
            horizon: 5,
            stride: 1,
            d_tl_cap_m: 500.0,
            accel: AccelInput::Recorded,
            spat_cap_s: None,
        }
    }
}

impl WindowSpec {
    /// A checked spec from its parts ([`WindowSpec::check`]), with the recorded acceleration
    /// ([`AccelInput::Recorded`]).
    pub fn new(
        history: usize,
        horizon: usize,
        stride: usize,
        d_tl_cap_m: f64,
    ) -> Result<Self, TraceError> {
        Self {
            history,
            horizon,
            stride,
            d_tl_cap_m,
            accel: AccelInput::Recorded,
            spat_cap_s: None,
        }
        .check()
    }

    /// The same spec with acceleration input `accel` (every choice is valid, so a checked
    /// spec stays checked).
    pub fn with_accel(self, accel: AccelInput) -> Self {
        Self { accel, ..self }
    }

    /// The same spec with the SPaT input capped at `cap_s` (`None`: without it), checked.
    pub fn with_spat(self, cap_s: Option<f64>) -> Result<Self, TraceError> {
        Self {
            spat_cap_s: cap_s,
            ..self
        }
        .check()
    }

    /// Checks the geometry and returns the spec, validated: history, horizon and stride
    /// ≥ 1, the distance cap finite and > 0, the SPaT cap (if any) finite, > 0 and ≤
    /// [`MAX_SPAT_CAP_S`].
    pub fn check(&self) -> Result<Self, TraceError> {
        if self.history == 0 || self.horizon == 0 || self.stride == 0 {
            return Err(TraceError::Learn(
                "history, horizon and stride must be ≥ 1".into(),
            ));
        }
        check_cap(self.d_tl_cap_m)?;
        if let Some(c) = self.spat_cap_s
            && !(c.is_finite() && c > 0.0 && c <= MAX_SPAT_CAP_S)
        {
            return Err(TraceError::Learn(format!(
                "spat_cap_s must be finite with 0 < spat_cap_s ≤ {MAX_SPAT_CAP_S}, got {c}"
            )));
        }
        Ok(*self)
    }

    /// Number of input features this spec reads: [`N_INPUTS`], plus one with SPaT.
    #[inline]
    pub fn n_inputs(&self) -> usize {
        N_INPUTS + usize::from(self.spat_cap_s.is_some())
    }

    /// The names of the inputs this spec reads, in order.
    pub fn input_names(&self) -> &'static [&'static str] {
        &INPUT_NAMES[..self.n_inputs()]
    }

    /// The feature row of one sample under this spec: `a_mps2` is the acceleration input
    /// already chosen ([`AccelInput::value`]), `light` the state of the light ahead (needed
    /// only for the SPaT input; `None`, or a spec without SPaT, leaves the SPaT slot at the
    /// cap or 0). Windows and closed-loop rollouts both go through it.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn row(
        &self,
        v_mps: f64,
        a_mps2: f64,
        d_tl_m: Option<f64>,
        v_ref_mps: f64,
        phase: Phase,
        err_mps: f64,
        light: Option<LightState>,
    ) -> FeatureRow {
        let mut r = feature_row(
            v_mps,
            a_mps2,
            d_tl_m,
            v_ref_mps,
            phase,
            err_mps,
            self.d_tl_cap_m,
        );
        if let Some(cap) = self.spat_cap_s {
            r[F_SPAT] = light.map_or(cap, |l| l.time_to_change_s.min(cap));
        }
        r
    }

    /// Samples a window spans.
    pub fn span(&self) -> usize {
        self.history + self.horizon
    }

    /// The feature vector of every sample of `run` under this spec: distances capped at
    /// `d_tl_cap_m`, the acceleration input as `accel` says, and with `spat_cap_s` the time
    /// until the light ahead changes phase from `route`'s programs. What [`WindowSet::build`]
    /// and [`MinMaxScaler::fit_for`] read, and what a model trained on them must be fed.
    ///
    /// `route` is read only by a spec with SPaT, which needs it
    /// ([`TraceError::SpatNeedsRoute`]) and checks it against the run's own light channels
    /// ([`check_spat_sample`]): a route of other lights, or a clock off by a step or more, is
    /// refused ([`TraceError::SpatMismatch`]).
    pub fn features(
        &self,
        run: &Run,
        route: Option<&Route>,
    ) -> Result<Vec<FeatureRow>, TraceError> {
        let route = match (self.spat_cap_s, route) {
            (None, _) => None,
            (Some(_), Some(r)) => Some(r),
            (Some(_), None) => {
                return Err(TraceError::SpatNeedsRoute {
                    run: run.run_id().to_string(),
                });
            }
        };
        let c = run.channels();
        (0..run.len())
            .map(|i| {
                let prev = i.checked_sub(1).map(|j| (c.t_s[j], c.v_mps[j]));
                let light = match route {
                    Some(r) => check_spat_sample(run, i, r)?,
                    None => None,
                };
                Ok(self.row(
                    c.v_mps[i],
                    self.accel.value(prev, c.t_s[i], c.v_mps[i], c.a_mps2[i]),
                    c.d_tl_m[i],
                    c.v_ref_mps[i],
                    c.tl_phase[i],
                    c.err_mps[i],
                    light,
                ))
            })
            .collect()
    }
}

/// The state of the light ahead at sample `i` of `run` by `route`'s programs, checked against
/// the run's recorded light channels.
///
/// A sample agrees with the route when its light channels (`d_tl_m` present or not,
/// `tl_phase`) equal the route's at this sample's `(x, t)`, or at a corner of the step before
/// it (the previous sample's `(x, t)`, or one of the two positions paired with the other
/// sample's time): a run resampled to a step at least as long as its recording's takes the
/// light channels of the latest original sample at or before each new time, which lies in
/// that step. The countdown returned is that of the first state that agrees. Anything else
/// means the route or its clock is not the run's. What it cannot see: a clock shifted by less
/// than one step (the countdown is then off by that shift), and a run resampled to a step
/// finer than its recording's, whose light channels can be older than the step before and so
/// are refused near a phase change.
pub fn check_spat_sample(
    run: &Run,
    i: usize,
    route: &Route,
) -> Result<Option<LightState>, TraceError> {
    let c = run.channels();
    let state = |j: usize, k: usize| route.light_state_ahead(c.x_m[j], c.t_s[k]);
    let phase = |s: Option<(f64, LightState)>| s.map_or(Phase::None, |(_, l)| l.phase);
    let trace = c.tl_phase[i];
    let here = state(i, i);
    // This sample first, then the corners of the step before it (its position and time, each
    // paired with this sample's): where a resampled sample's light channels were read.
    let corners = std::iter::once(here).chain(
        i.checked_sub(1)
            .into_iter()
            .flat_map(|j| [state(j, j), state(j, i), state(i, j)]),
    );
    for s in corners {
        if phase(s) == trace {
            // The countdown of the light state the trace's channels describe.
            return Ok(s.map(|(_, l)| l));
        }
    }
    Err(TraceError::SpatMismatch {
        run: run.run_id().to_string(),
        row: i + 1,
        t_s: c.t_s[i],
        x_m: c.x_m[i],
        trace: trace.name(),
        route: phase(here).name(),
    })
}

/// The distance cap must be a positive distance: a NaN or negative cap would turn every
/// distance feature into garbage silently.
fn check_cap(d_tl_cap_m: f64) -> Result<(), TraceError> {
    if d_tl_cap_m.is_finite() && d_tl_cap_m > 0.0 {
        Ok(())
    } else {
        Err(TraceError::Learn(format!(
            "d_tl_cap_m must be finite and > 0, got {d_tl_cap_m}"
        )))
    }
}

/// The paper's six features of one sample, in [`INPUT_NAMES`] order, the SPaT slot left at 0:
/// the one place that maps channels to them. [`WindowSpec::row`], which windows and anything
/// that builds features sample by sample (a closed-loop rollout) call, adds the SPaT input
/// when its spec reads it. `a_mps2` is the acceleration input already chosen by the spec
/// ([`AccelInput::value`]).
#[inline]
pub fn feature_row(
    v_mps: f64,
    a_mps2: f64,
    d_tl_m: Option<f64>,
    v_ref_mps: f64,
    phase: Phase,
    err_mps: f64,
    d_tl_cap_m: f64,
) -> FeatureRow {
    [
        v_mps,
        a_mps2,
        d_tl_m.map_or(d_tl_cap_m, |d| d.min(d_tl_cap_m)),
        v_ref_mps,
        f64::from(phase.code()),
        err_mps,
        0.0,
    ]
}

/// The feature vector of every sample of a run with the recorded acceleration
/// ([`AccelInput::Recorded`]), distances capped at `d_tl_cap_m` and no SPaT input. For a
/// spec's own choice use [`WindowSpec::features`]; this form stays for callers that only have
/// a cap.
pub fn features(run: &Run, d_tl_cap_m: f64) -> Vec<FeatureRow> {
    WindowSpec {
        d_tl_cap_m,
        accel: AccelInput::Recorded,
        ..WindowSpec::default()
    }
    .features(run, None)
    .expect("a spec without SPaT reads no route")
}

/// Where a window comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowOrigin {
    /// Index of the run in the slice given to [`WindowSet::build`].
    pub run: usize,
    /// Sample index of the first history sample.
    pub start: usize,
}

/// A set of windows ready for a sequence model (raw units until scaled).
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSet {
    /// Geometry.
    pub spec: WindowSpec,
    /// Inputs `[n, history, spec.n_inputs()]`.
    pub x: Vec<f32>,
    /// Targets `[n, horizon, N_OUTPUTS]`.
    pub y: Vec<f32>,
    /// Known horizon channels `[n, horizon, N_KNOWN]`.
    pub known: Vec<f32>,
    /// Origin of each window.
    pub origin: Vec<WindowOrigin>,
}

impl WindowSet {
    /// Cuts every run into windows of `spec` (features by [`WindowSpec::features`], so the
    /// acceleration input follows `spec.accel`, and a spec with SPaT reads it from `route`,
    /// the runs' route); runs shorter than one window give none.
    pub fn build(
        runs: &[&Run],
        route: Option<&Route>,
        spec: WindowSpec,
    ) -> Result<Self, TraceError> {
        let spec = spec.check()?;
        let mut set = Self {
            spec,
            x: Vec::new(),
            y: Vec::new(),
            known: Vec::new(),
            origin: Vec::new(),
        };
        let ni = spec.n_inputs();
        for (r, run) in runs.iter().enumerate() {
            let f = spec.features(run, route)?;
            if f.len() < spec.span() {
                continue;
            }
            for start in (0..=f.len() - spec.span()).step_by(spec.stride) {
                let hist = &f[start..start + spec.history];
                let hor = &f[start + spec.history..start + spec.span()];
                set.x
                    .extend(hist.iter().flat_map(|s| s[..ni].iter().map(|&v| v as f32)));
                set.y.extend(
                    hor.iter()
                        .flat_map(|s| OUTPUT_FEATURES.iter().map(|&k| s[k] as f32)),
                );
                set.known.extend(
                    hor.iter()
                        .flat_map(|s| KNOWN_FEATURES.iter().map(|&k| s[k] as f32)),
                );
                set.origin.push(WindowOrigin { run: r, start });
            }
        }
        Ok(set)
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.origin.len()
    }

    /// True when there are no windows.
    pub fn is_empty(&self) -> bool {
        self.origin.is_empty()
    }

    /// Inputs of window `i`, `[history, spec.n_inputs()]`.
    pub fn x_of(&self, i: usize) -> &[f32] {
        let n = self.spec.history * self.spec.n_inputs();
        &self.x[i * n..(i + 1) * n]
    }

    /// Targets of window `i`, `[horizon, N_OUTPUTS]`.
    pub fn y_of(&self, i: usize) -> &[f32] {
        let n = self.spec.horizon * N_OUTPUTS;
        &self.y[i * n..(i + 1) * n]
    }

    /// Known channels of window `i`, `[horizon, N_KNOWN]`.
    pub fn known_of(&self, i: usize) -> &[f32] {
        let n = self.spec.horizon * N_KNOWN;
        &self.known[i * n..(i + 1) * n]
    }

    /// The windows at `idx`, in that order.
    pub fn select(&self, idx: &[usize]) -> Self {
        let mut out = Self {
            spec: self.spec,
            x: Vec::with_capacity(idx.len() * self.spec.history * self.spec.n_inputs()),
            y: Vec::with_capacity(idx.len() * self.spec.horizon * N_OUTPUTS),
            known: Vec::with_capacity(idx.len() * self.spec.horizon * N_KNOWN),
            origin: Vec::with_capacity(idx.len()),
        };
        for &i in idx {
            out.x.extend_from_slice(self.x_of(i));
            out.y.extend_from_slice(self.y_of(i));
            out.known.extend_from_slice(self.known_of(i));
            out.origin.push(self.origin[i]);
        }
        out
    }
}

/// Per-feature min–max scaling to `[0, 1]`, fit on training data only.
///
/// One range per input feature of the spec it was fit for (6, or 7 with SPaT). Outputs and
/// known channels are scaled with the input feature they are ([`OUTPUT_FEATURES`],
/// [`KNOWN_FEATURES`]). A feature that is constant in the training data (to rounding) gets a
/// unit range, so it maps to 0 instead of dividing by zero.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MinMaxScaler {
    /// Minimum of each input feature in the training data.
    pub min: Vec<f64>,
    /// Maximum of each input feature in the training data.
    pub max: Vec<f64>,
}

impl MinMaxScaler {
    /// A scaler from stored ranges (a model file): [`N_INPUTS`] or [`MAX_INPUTS`] bounds on
    /// each side, every bound finite and `min ≤ max`.
    pub fn new(min: Vec<f64>, max: Vec<f64>) -> Result<Self, TraceError> {
        if min.len() != max.len() || !(N_INPUTS..=MAX_INPUTS).contains(&min.len()) {
            return Err(TraceError::Learn(format!(
                "scaler ranges must have {N_INPUTS} or {MAX_INPUTS} bounds on each side, got {} and {}",
                min.len(),
                max.len()
            )));
        }
        for k in 0..min.len() {
            if !(min[k].is_finite() && max[k].is_finite() && min[k] <= max[k]) {
                return Err(TraceError::Learn(format!(
                    "scaler range of {} must be finite with min ≤ max, got [{}, {}]",
                    INPUT_NAMES[k], min[k], max[k]
                )));
            }
        }
        Ok(Self { min, max })
    }

    /// Fits on the samples of `runs`, with the recorded acceleration ([`features`]) and
    /// distances to a light capped at `d_tl_cap_m` (finite, > 0). A model whose spec reads
    /// another acceleration needs [`MinMaxScaler::fit_for`].
    pub fn fit(runs: &[&Run], d_tl_cap_m: f64) -> Result<Self, TraceError> {
        let spec = WindowSpec {
            d_tl_cap_m,
            accel: AccelInput::Recorded,
            ..WindowSpec::default()
        };
        Self::fit_for(runs, None, &spec)
    }

    /// Fits on the samples of `runs` as `spec` computes their features
    /// ([`WindowSpec::features`]): the cap (finite, > 0) and the acceleration input of the
    /// windows the scaler will scale, and with SPaT the runs' `route`. The spec is checked
    /// whole; its geometry (history, horizon, stride) is not used.
    pub fn fit_for(
        runs: &[&Run],
        route: Option<&Route>,
        spec: &WindowSpec,
    ) -> Result<Self, TraceError> {
        if runs.is_empty() {
            return Err(TraceError::Learn("cannot fit a scaler on no runs".into()));
        }
        let spec = spec.check()?;
        let ni = spec.n_inputs();
        let mut min = vec![f64::INFINITY; ni];
        let mut max = vec![f64::NEG_INFINITY; ni];
        for run in runs {
            for s in spec.features(run, route)? {
                for k in 0..ni {
                    min[k] = min[k].min(s[k]);
                    max[k] = max[k].max(s[k]);
                }
            }
        }
        Ok(Self { min, max })
    }

    fn range(&self, k: usize) -> f64 {
        let r = self.max[k] - self.min[k];
        // A range at rounding level is a constant feature: scaling by it would blow f32 noise up.
        let tiny = 1e-9 * self.max[k].abs().max(self.min[k].abs()).max(1.0);
        if r > tiny { r } else { 1.0 }
    }

    /// Scales a value of input feature `k`.
    #[inline]
    pub fn scale(&self, k: usize, v: f64) -> f64 {
        (v - self.min[k]) / self.range(k)
    }

    /// Undoes [`MinMaxScaler::scale`].
    #[inline]
    pub fn unscale(&self, k: usize, s: f64) -> f64 {
        s * self.range(k) + self.min[k]
    }

    /// Number of input features this scaler has ranges for.
    pub fn n_inputs(&self) -> usize {
        self.min.len()
    }

    /// Scales a whole window set in place. The set's spec must read as many inputs as this
    /// scaler has ranges ([`MinMaxScaler::n_inputs`]).
    pub fn scale_set(&self, set: &mut WindowSet) {
        assert_eq!(
            set.spec.n_inputs(),
            self.n_inputs(),
            "a scaler scales windows of the spec it was fit for"
        );
        let all: [usize; MAX_INPUTS] = std::array::from_fn(|k| k);
        scale_rows(&mut set.x, &all[..self.n_inputs()], |k, v| self.scale(k, v));
        scale_rows(&mut set.y, &OUTPUT_FEATURES, |k, v| self.scale(k, v));
        scale_rows(&mut set.known, &KNOWN_FEATURES, |k, v| self.scale(k, v));
    }

    /// Unscales a flat `[.., N_OUTPUTS]` array of predictions in place.
    pub fn unscale_outputs(&self, y: &mut [f32]) {
        scale_rows(y, &OUTPUT_FEATURES, |k, v| self.unscale(k, v));
    }
}

fn scale_rows(a: &mut [f32], features: &[usize], f: impl Fn(usize, f64) -> f64) {
    for row in a.chunks_exact_mut(features.len()) {
        for (v, &k) in row.iter_mut().zip(features) {
            *v = f(k, f64::from(*v)) as f32;
        }
    }
}
