//! A physics-informed driver model: the EDM drives, and the LSTM encoder-decoder adds a
//! bounded residual to its free-road acceleration.
//!
//! At every model step (1 s for the default LSTM) the learned model forecasts the next speed
//! `v̂` — in closed loop from the hybrid's own last `history` seconds ([`drive`]), in a 5-s
//! forecast from its forecast of that step ([`forecast`]) — and the residual of the following
//! second is
//!
//! ```text
//! r = R · tanh(((v̂ − v) / Δt − a_EDM) / R)
//! ```
//!
//! where `a_EDM` is the backbone's command at that instant (every mode applied) and `R` the
//! bound ([`HybridConfigRaw::bound_mps2`]). `r` is added to the EDM's free-road law only
//! (`edm::simulate_run_corrected`): the command is `min(free + r, stop)`, so braking for a
//! red light or a stop sign stays the physics' (a residual may only make it stronger), a
//! vehicle held at a stop stays held, and the speed never goes negative. No clamp acts: the
//! bound is the smooth `tanh`, and [`ResidualStats`] counts how often the learned model asked
//! for more than `R`. Until the hybrid has driven `history` seconds of its own the residual
//! is 0 (the backbone alone). With `R = 0` the hybrid is the EDM bit for bit.
//!
//! Invariants: deterministic (no randomness at all); no I/O; every residual lies in `[−R, R]`.

#![warn(missing_docs)]

pub mod joint;
pub mod residual;

pub use joint::{
    JointFit, JointFitRaw, JointFitResult, Objective, fit_backbone, speed_rmse_in_position,
    speed_rmse_in_time,
};
pub use residual::{
    DriveJob, ResidualNet, Scheme, TrainConfig, TrainConfigRaw, TrainLog, TrainRun, drive_trained,
    drive_trained_many,
};

use edm::{EdmParams, SimOptions, Start, Trajectory};
use lstmed::Lstmed;
use serde::{Deserialize, Serialize};
use thiserror::Error;
use traces::learn::{FeatureRow, N_KNOWN, WindowSpec};
use traces::{Advisory, Phase, Route, Run};

/// Everything that can go wrong in a hybrid drive or forecast.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum HybridError {
    /// A configuration field is out of range.
    #[error("hybrid setting {field} = {value} is invalid: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// The value found.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// The simulation step does not divide the learned model's step.
    #[error("the model steps {model_s} s, the simulation {sim_s} s: must be a whole multiple")]
    Step {
        /// The learned model's step, s.
        model_s: f64,
        /// The simulation step, s.
        sim_s: f64,
    },
    /// A forecast was given no learned speeds.
    #[error("a hybrid forecast needs the learned model's forecast speeds; none given")]
    NoForecast,
    /// The backbone refused.
    #[error(transparent)]
    Edm(#[from] edm::EdmError),
    /// The learned model refused.
    #[error(transparent)]
    Lstmed(#[from] lstmed::LstmedError),
    /// The joint calibration's start drives short of the recording's end, or shares no
    /// sample with it, so it has no finite objective to improve on.
    #[error("the joint calibration's start has no finite objective against the recording ({cost})")]
    StartNotScored {
        /// Its objective, m/s (`+∞` or NaN).
        cost: f64,
    },
    /// The joint calibration's optimiser refused its settings.
    #[error(transparent)]
    Calibrate(#[from] calibrate::CalibrateError),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, HybridError>;

/// The hybrid's settings, unchecked (see docs/hybrid.md for the table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HybridConfigRaw {
    /// Bound `R` of the residual on the backbone's acceleration, m/s² (0–3; 0 is the EDM):
    /// of every step of a drive, and of the first step of a forecast.
    pub bound_mps2: f64,
    /// Bound of the residual on the steps of a forecast after its first, m/s² (0–3;
    /// `None`: `bound_mps2`). A drive never uses it: it takes one model step at a time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_bound_mps2: Option<f64>,
    /// Training of the residual trained as a residual ([`residual`]; `None`: the defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual: Option<TrainConfigRaw>,
    /// The backbone calibrated with the residual in the loop ([`joint`]; `None`: that variant
    /// is not made).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointFitRaw>,
}

impl Default for HybridConfigRaw {
    fn default() -> Self {
        Self {
            bound_mps2: DEFAULT_BOUND_MPS2,
            horizon_bound_mps2: None,
            residual: None,
            joint: None,
        }
    }
}

/// Default residual bound, m/s².
pub const DEFAULT_BOUND_MPS2: f64 = 0.5;
/// Largest residual bound accepted, m/s².
pub const MAX_BOUND_MPS2: f64 = 3.0;

impl HybridConfigRaw {
    /// Checks every field.
    pub fn check(&self) -> Result<HybridConfig> {
        let fields = [
            ("bound_mps2", Some(self.bound_mps2)),
            ("horizon_bound_mps2", self.horizon_bound_mps2),
        ];
        for (field, b) in fields {
            if let Some(b) = b
                && !(b.is_finite() && (0.0..=MAX_BOUND_MPS2).contains(&b))
            {
                return Err(HybridError::Config {
                    field,
                    value: b,
                    reason: "must be finite and in [0, 3] m/s²",
                });
            }
        }
        let residual = self.residual.unwrap_or_default().check()?;
        let joint = self.joint.map(|j| j.check()).transpose()?;
        Ok(HybridConfig(*self, residual, joint))
    }
}

/// Checked [`HybridConfigRaw`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridConfig(HybridConfigRaw, TrainConfig, Option<JointFit>);

impl HybridConfig {
    /// The fields.
    pub fn raw(&self) -> &HybridConfigRaw {
        &self.0
    }

    /// The residual bound `R`, m/s²: of a drive's every step and a forecast's first.
    pub fn bound_mps2(&self) -> f64 {
        self.0.bound_mps2
    }

    /// The bound of a forecast's steps after its first, m/s² (`R` unless set).
    pub fn horizon_bound_mps2(&self) -> f64 {
        self.0.horizon_bound_mps2.unwrap_or(self.0.bound_mps2)
    }

    /// The trained residual's training settings.
    pub fn residual(&self) -> &TrainConfig {
        &self.1
    }

    /// The joint calibration's settings, if that variant is asked for.
    pub fn joint(&self) -> Option<&JointFit> {
        self.2.as_ref()
    }
}

/// `R · tanh(raw / R)`: the residual for a wished correction `raw`, m/s² (0 when `R = 0`).
pub fn squash(raw: f64, bound: f64) -> f64 {
    if bound <= 0.0 {
        0.0
    } else {
        bound * (raw / bound).tanh()
    }
}

/// How the residual behaved over a drive or forecasts.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ResidualStats {
    /// Model steps at which a residual was chosen.
    pub updates: usize,
    /// Of those, the steps at which the learned model wished for more than the bound
    /// (`|raw|` above the step's bound, `R` or the horizon bound; the residual then saturates
    /// towards it).
    pub saturated: usize,
    /// Sum of `|r|` over the updates, m/s² (mean: divide by `updates`).
    pub abs_sum_mps2: f64,
}

impl ResidualStats {
    fn note(&mut self, raw: f64, r: f64, bound: f64) {
        self.updates += 1;
        if raw.abs() > bound {
            self.saturated += 1;
        }
        self.abs_sum_mps2 += r.abs();
    }

    /// Adds another's counts.
    pub fn add(&mut self, o: &ResidualStats) {
        self.updates += o.updates;
        self.saturated += o.saturated;
        self.abs_sum_mps2 += o.abs_sum_mps2;
    }

    /// Mean `|r|` over the updates, m/s² (0 without updates).
    pub fn mean_abs_mps2(&self) -> f64 {
        if self.updates == 0 {
            0.0
        } else {
            self.abs_sum_mps2 / self.updates as f64
        }
    }
}

/// A hybrid closed-loop drive.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridDrive {
    /// The drive (acceleration channel: the corrected command).
    pub run: Run,
    /// The residual's statistics.
    pub stats: ResidualStats,
}

/// Steps of `sim_s` per model step of `model_s`.
fn ratio(model_s: f64, sim_s: f64) -> Result<usize> {
    let q = model_s / sim_s;
    let n = q.round();
    if !(q.is_finite() && n >= 1.0 && (q - n).abs() < 1e-6 * n) {
        return Err(HybridError::Step { model_s, sim_s });
    }
    // A whole, positive, finite number: the cast is exact.
    Ok(n as usize)
}

/// The closed-loop corrector: records the drive at the model's rate, and at every model step
/// with a full history asks the learned model for the next speed.
struct Closed<'a> {
    model: &'a Lstmed,
    route: &'a Route,
    advisory: &'a Advisory,
    per: usize,
    dt: f64,
    bound: f64,
    spec: WindowSpec,
    feats: Vec<FeatureRow>,
    prev: Option<(f64, f64)>,
    window: Vec<f32>,
    known: Vec<f32>,
    r: f64,
    stats: ResidualStats,
    error: Option<lstmed::LstmedError>,
}

impl Closed<'_> {
    fn at(&mut self, k: usize, t: f64, x: f64, v: f64, a_edm: f64) -> f64 {
        if !k.is_multiple_of(self.per) {
            return self.r;
        }
        // The acceleration channel: the backbone's instantaneous command, as a recording's
        // channel is the vehicle's acceleration at the sample (`AccelInput::Recorded`); a
        // model reading the backward difference computes it from the speeds.
        let a_in = self.spec.accel.value(self.prev, t, v, a_edm);
        self.prev = Some((t, v));
        let v_ref = self.advisory.at(t, x);
        let light = self.route.light_state_ahead(x, t);
        let (d, phase) = (light.map(|l| l.0), light.map_or(Phase::None, |l| l.1.phase));
        self.feats.push(
            self.spec
                .row(v, a_in, d, v_ref, phase, v - v_ref, light.map(|l| l.1)),
        );
        let h = self.model.spec().history;
        let n = self.feats.len();
        if n < h || self.error.is_some() {
            self.r = 0.0;
            return 0.0;
        }
        for (dst, src) in self
            .window
            .chunks_exact_mut(self.spec.n_inputs())
            .zip(&self.feats[n - h..])
        {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = *s as f32;
            }
        }
        for (j, kn) in self.known.chunks_exact_mut(N_KNOWN).enumerate() {
            let tk = t + (j + 1) as f64 * self.dt;
            let xk = x + v * (j + 1) as f64 * self.dt;
            let (_, ph) = self.route.light_ahead(xk, tk);
            kn[0] = self.advisory.at(tk, xk) as f32;
            kn[1] = f32::from(ph.code());
        }
        match self.model.predict(&self.window, &self.known) {
            Ok(y) => {
                let raw = (f64::from(y[0][0]) - v) / self.dt - a_edm;
                self.r = squash(raw, self.bound);
                self.stats.note(raw, self.r, self.bound);
            }
            Err(e) => {
                self.error = Some(e);
                self.r = 0.0;
            }
        }
        self.r
    }
}

/// The hybrid drives `route` under `advisory` from `opts.initial` at step `opts.dt_s` (a whole
/// fraction of the model's step) until the route's end or `opts.max_duration_s`, the backbone
/// with `params`, the residual from `model` driving on the hybrid's own history.
pub fn drive(
    model: &Lstmed,
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    opts: &SimOptions,
    cfg: &HybridConfig,
) -> Result<HybridDrive> {
    let dt = model.config().sample_step_s();
    let per = ratio(dt, opts.dt_s)?;
    let spec = model.spec();
    let known = if model.config().decoder_known() {
        spec.horizon * N_KNOWN
    } else {
        0
    };
    let mut c = Closed {
        model,
        route,
        advisory,
        per,
        dt,
        bound: cfg.bound_mps2(),
        spec: *spec,
        feats: Vec::new(),
        prev: None,
        window: vec![0.0; spec.history * spec.n_inputs()],
        known: vec![0.0; known],
        r: 0.0,
        stats: ResidualStats::default(),
        error: None,
    };
    let mut corrector = |k: usize, t: f64, x: f64, v: f64, a: f64| c.at(k, t, x, v, a);
    let run = edm::simulate_run_corrected(
        route,
        advisory,
        params,
        opts,
        cfg.bound_mps2(),
        &mut corrector,
    )?;
    if let Some(e) = c.error {
        return Err(e.into());
    }
    Ok(HybridDrive {
        run,
        stats: c.stats,
    })
}

/// [`drive`] for many advisories or drivers at once (the [`DriveJob`]s of
/// [`drive_trained_many`]), in parallel on rayon's pool; the drives are independent, so the
/// result is the same as one call per job, in job order.
pub fn drive_many(
    model: &Lstmed,
    route: &Route,
    jobs: &[DriveJob<'_>],
    cfg: &HybridConfig,
) -> Vec<Result<HybridDrive>> {
    use rayon::prelude::*;
    jobs.par_iter()
        .map(|j| drive(model, route, j.advisory, &j.params, &j.opts, cfg))
        .collect()
}

/// A hybrid forecast from `start`: `learned.len()` model steps of `model_dt_s` integrated at
/// `dt_s`, the residual of model step `j` pulling towards the learned model's forecast speed
/// `learned[j]` for its end (from the same origin), bounded by `R` at the first step and by
/// the horizon bound after it. Returns the trajectory (every `dt_s` sample after the start)
/// and the residual's statistics.
#[allow(clippy::too_many_arguments)]
pub fn forecast(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    start: &Start,
    learned: &[f64],
    model_dt_s: f64,
    dt_s: f64,
    cfg: &HybridConfig,
) -> Result<(Trajectory, ResidualStats)> {
    if learned.is_empty() {
        return Err(HybridError::NoForecast);
    }
    let per = ratio(model_dt_s, dt_s)?;
    let (first, later) = (cfg.bound_mps2(), cfg.horizon_bound_mps2());
    let mut stats = ResidualStats::default();
    let mut r = 0.0;
    let mut corrector = |k: usize, _t: f64, _x: f64, v: f64, a: f64| {
        if k.is_multiple_of(per)
            && let Some(&target) = learned.get(k / per)
        {
            let raw = (target - v) / model_dt_s - a;
            let bound = if k < per { first } else { later };
            r = squash(raw, bound);
            stats.note(raw, r, bound);
        }
        r
    };
    let horizon = learned.len() as f64 * model_dt_s;
    let tr = edm::simulate_from_corrected(
        route,
        advisory,
        params,
        start,
        horizon,
        dt_s,
        first.max(later),
        &mut corrector,
    )?;
    Ok((tr, stats))
}
