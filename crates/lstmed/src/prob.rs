//! Probabilistic heads on a trained (frozen) encoder-decoder: a Gaussian head (log-scale per
//! horizon step and output, fitted by the Gaussian negative log-likelihood) or a quantile head
//! (offsets from the point forecast per level, step and output, fitted by the pinball loss).
//!
//! Both heads read the top decoder layer's hidden state `z_k` at each horizon step `k`, the
//! same features the point head reads, and leave every weight of the network as it was: the
//! point forecast of a probabilistic model is the point model's, bit for bit. A head value is
//! `v[g, k, o] = b[g, k, o] + a[g, o] · z_k` for channel `g` (one for the Gaussian, one per
//! level for the quantile head), step `k` and output `o` (speed, tracking error):
//!
//! - Gaussian: `log σ = v`, mean the point forecast `μ`; loss `mean(log σ + (y − μ)²/(2σ²))`
//!   (the NLL without its constant `½ log 2π`).
//! - Quantile: `q_τ = μ + v`; loss `mean over levels of ρ_τ(y − q_τ)`,
//!   `ρ_τ(u) = u (τ − 1{u < 0})`. Crossed quantiles are sorted at prediction time.
//!
//! Both work in the scaler's units (outputs in [0, 1] over the training range). Training is
//! full-batch Adam from an initialisation at the training residuals' per-step statistics (the
//! log standard deviation, or the empirical quantiles, with `a = 0`). `docs/lstmed.md`,
//! "Probabilistic forecasts", has the measurements behind the defaults.

use serde::{Deserialize, Serialize};
use traces::learn::{F_ERR, F_V, N_OUTPUTS, WindowSet};

use crate::model::Lstmed;
use crate::{LstmedError, Result};

/// Bounds of a Gaussian head's log-scale (scaled units), so that `exp` stays finite.
const LOG_SCALE_RANGE: (f64, f64) = (-16.0, 4.0);
/// `Φ⁻¹(0.75) − Φ⁻¹(0.25)`: the interquartile range of a unit Gaussian.
const IQR_UNIT: f64 = 1.348_979_500_392_163_5;

/// Which distribution a head predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadKind {
    /// Mean (the point forecast) and log-scale; Gaussian NLL.
    Gaussian,
    /// Quantiles at fixed levels; pinball loss.
    Quantile,
}

impl HeadKind {
    /// Both kinds, Gaussian first.
    pub const ALL: [HeadKind; 2] = [HeadKind::Gaussian, HeadKind::Quantile];

    /// `gaussian` or `quantile`.
    pub fn name(self) -> &'static str {
        match self {
            HeadKind::Gaussian => "gaussian",
            HeadKind::Quantile => "quantile",
        }
    }
}

impl std::str::FromStr for HeadKind {
    type Err = LstmedError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "gaussian" => Ok(HeadKind::Gaussian),
            "quantile" => Ok(HeadKind::Quantile),
            _ => Err(LstmedError::Config {
                field: "prob.kind",
                reason: format!("{s:?}: expected gaussian or quantile"),
            }),
        }
    }
}

/// Settings of a probabilistic head, unchecked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbConfigRaw {
    /// Which head (default quantile: the lower CRPS and the closer coverage in the quick
    /// reproduction, `docs/lstmed.md`, "Probabilistic forecasts").
    pub kind: HeadKind,
    /// Quantile levels of the quantile head, strictly increasing in (0, 1), 0.5 among them;
    /// ignored by the Gaussian head.
    pub levels: Vec<f64>,
    /// Full-batch Adam iterations (1–100 000).
    pub iterations: usize,
    /// Adam step size (0 < lr ≤ 1).
    pub lr: f64,
    /// Training windows used at most, a seeded sample when there are more (1–10⁷).
    pub max_windows: usize,
    /// Seed of that sample.
    pub seed: u64,
}

impl Default for ProbConfigRaw {
    fn default() -> Self {
        Self {
            kind: HeadKind::Quantile,
            levels: vec![0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95],
            iterations: 150,
            lr: 0.02,
            max_windows: 8000,
            seed: 0,
        }
    }
}

/// Checked [`ProbConfigRaw`].
#[derive(Debug, Clone, PartialEq)]
pub struct ProbConfig(ProbConfigRaw);

impl ProbConfigRaw {
    /// Checks every field's range.
    pub fn check(&self) -> Result<ProbConfig> {
        let bad = |field: &'static str, reason: String| LstmedError::Config { field, reason };
        if !(1..=100_000).contains(&self.iterations) {
            return Err(bad(
                "prob.iterations",
                format!("{} not in 1..=100000", self.iterations),
            ));
        }
        if !(self.lr > 0.0 && self.lr <= 1.0) {
            return Err(bad("prob.lr", format!("{} not in (0, 1]", self.lr)));
        }
        if !(1..=10_000_000).contains(&self.max_windows) {
            return Err(bad(
                "prob.max_windows",
                format!("{} not in 1..=10000000", self.max_windows),
            ));
        }
        check_levels(&self.levels)?;
        Ok(ProbConfig(self.clone()))
    }
}

impl ProbConfig {
    /// The raw settings.
    pub fn raw(&self) -> &ProbConfigRaw {
        &self.0
    }
}

/// Levels strictly increasing inside (0, 1), with the median among them.
fn check_levels(levels: &[f64]) -> Result<()> {
    let bad = |reason: String| LstmedError::Config {
        field: "prob.levels",
        reason,
    };
    if levels.is_empty() {
        return Err(bad("empty".into()));
    }
    if let Some(l) = levels.iter().find(|l| !(**l > 0.0 && **l < 1.0)) {
        return Err(bad(format!("{l} not in (0, 1)")));
    }
    if levels.windows(2).any(|w| w[0] >= w[1]) {
        return Err(bad(format!("{levels:?} not strictly increasing")));
    }
    if !levels.contains(&0.5) {
        return Err(bad(format!("{levels:?} lacks 0.5")));
    }
    Ok(())
}

/// Conformal radii of one interval level, in units of the head's scale ([`Dist::scale`]): the
/// interval of step `k` is `center ± radius[k] · scale`. Computed by the caller on held-out
/// windows (`metrics::ConformalRadii` on `|y − center| / scale`) and stored with the head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Radii {
    /// Nominal coverage, e.g. 0.9.
    pub coverage: f64,
    /// Per horizon step, speed (`f32`, exact in a file).
    pub v: Vec<f32>,
    /// Per horizon step, tracking error.
    pub err: Vec<f32>,
}

/// A fitted head: its kind, levels and parameters, and the conformal radii when calibrated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbHead {
    /// The distribution.
    pub kind: HeadKind,
    /// Quantile levels (the quantile head; empty for the Gaussian).
    pub levels: Vec<f64>,
    /// Width of the features (the decoder's hidden size).
    pub n_d: usize,
    /// Horizon steps.
    pub horizon: usize,
    /// `[channels][N_OUTPUTS][n_d]` slopes then `[channels][horizon][N_OUTPUTS]` offsets
    /// (`f32`, so that a model file round-trips them exactly).
    pub params: Vec<f32>,
    /// Calibrated intervals (empty until calibrated).
    #[serde(default)]
    pub radii: Vec<Radii>,
}

/// Forecast distributions of `n` windows in raw units (m/s), every array `[n, horizon, 2]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dist {
    /// The point forecast (the point model's).
    pub point: Vec<f64>,
    /// Centre of the intervals: the mean (Gaussian) or the median (quantile).
    pub center: Vec<f64>,
    /// Spread: σ (Gaussian) or the interquartile range / 1.349 (quantile), > 0.
    pub scale: Vec<f64>,
    /// Quantiles `[n, horizon, 2, levels]` (the quantile head; empty for the Gaussian).
    pub quantiles: Vec<f64>,
    /// The levels of `quantiles`.
    pub levels: Vec<f64>,
    /// Steps per window.
    pub horizon: usize,
}

/// Features, point forecasts and targets of a set of windows in scaled units.
#[derive(Debug, Clone)]
pub struct Features {
    /// `[n, horizon, n_d]`.
    pub z: Vec<f32>,
    /// Point forecast `[n, horizon, 2]`.
    pub mu: Vec<f64>,
    /// Outcome `[n, horizon, 2]` (empty when unknown).
    pub y: Vec<f64>,
    /// Windows.
    pub n: usize,
    /// Steps per window.
    pub horizon: usize,
    /// Feature width.
    pub n_d: usize,
}

/// Features of scaled windows `x` `[n, history, inputs]`, `known` `[n, horizon, 2]` (may be empty
/// without known channels), through the model's plain path.
pub fn features(model: &Lstmed, x: &[f32], known: &[f32], n: usize) -> Result<Features> {
    let (z, mu) = model.hidden_and_point(x, known, n)?;
    Ok(Features {
        z,
        mu: mu.into_iter().map(f64::from).collect(),
        y: Vec::new(),
        n,
        horizon: model.config().horizon(),
        n_d: model.architecture().n_d(),
    })
}

/// Features and targets of every window of a scaled set (at most `max` of them, a seeded
/// sample in time order when there are more).
pub fn set_features(model: &Lstmed, set: &WindowSet, max: usize, seed: u64) -> Result<Features> {
    let n_all = set.len();
    let idx: Vec<usize> = if n_all <= max {
        (0..n_all).collect()
    } else {
        use rand::seq::index::sample;
        let mut v = sample(&mut crate::train::stream_rng(seed, 7), n_all, max).into_vec();
        v.sort_unstable();
        v
    };
    let mut x = Vec::with_capacity(idx.len() * set.x_of(0).len());
    let mut known = Vec::new();
    let mut y = Vec::with_capacity(idx.len() * set.y_of(0).len());
    let use_known = model.config().decoder_known();
    for &i in &idx {
        x.extend_from_slice(set.x_of(i));
        if use_known {
            known.extend_from_slice(set.known_of(i));
        }
        y.extend(set.y_of(i).iter().map(|&v| f64::from(v)));
    }
    let mut f = features(model, &x, &known, idx.len())?;
    f.y = y;
    Ok(f)
}

impl ProbHead {
    /// Channels `g`: 1 (Gaussian) or one per level.
    fn channels(&self) -> usize {
        match self.kind {
            HeadKind::Gaussian => 1,
            HeadKind::Quantile => self.levels.len(),
        }
    }

    /// Number of parameters of a head of `channels` on `n_d` features over `horizon` steps.
    fn n_params(channels: usize, n_d: usize, horizon: usize) -> usize {
        channels * N_OUTPUTS * (n_d + horizon)
    }

    /// A head with zero slopes and the given offsets `[channels][horizon][2]`.
    fn with_offsets(kind: HeadKind, levels: Vec<f64>, n_d: usize, b: &[f64]) -> Self {
        let g = b.len() / N_OUTPUTS;
        let channels = match kind {
            HeadKind::Gaussian => 1,
            HeadKind::Quantile => levels.len(),
        };
        let horizon = g / channels;
        let mut params = vec![0.0; channels * N_OUTPUTS * n_d];
        params.extend(b.iter().map(|&v| v as f32));
        Self {
            kind,
            levels,
            n_d,
            horizon,
            params,
            radii: Vec::new(),
        }
    }

    /// Head values `v[n, channels, horizon, 2]` of `f`.
    fn values(&self, f: &Features) -> Vec<f64> {
        head_values(self, &self.params_f64(), f)
    }

    /// The parameters in `f64`, the unit of [`ProbHead::loss_grad`].
    pub fn params_f64(&self) -> Vec<f64> {
        self.params.iter().map(|&v| f64::from(v)).collect()
    }

    /// Fits a head of `cfg` to the training features `f` (targets required).
    pub fn fit(cfg: &ProbConfig, f: &Features) -> Result<Self> {
        let c = cfg.raw();
        let (n, h) = (f.n, f.horizon);
        if n == 0 || f.y.len() != f.mu.len() {
            return Err(LstmedError::Data(
                "probabilistic head: no training window with an outcome".into(),
            ));
        }
        let levels = match c.kind {
            HeadKind::Gaussian => Vec::new(),
            HeadKind::Quantile => c.levels.clone(),
        };
        // Initialisation at the residuals' per-step statistics.
        let mut b = Vec::new();
        let column = |k: usize, o: usize| -> Vec<f64> {
            (0..n)
                .map(|w| {
                    let i = (w * h + k) * N_OUTPUTS + o;
                    f.y[i] - f.mu[i]
                })
                .collect()
        };
        match c.kind {
            HeadKind::Gaussian => {
                for k in 0..h {
                    for o in 0..N_OUTPUTS {
                        let r = column(k, o);
                        let ms = r.iter().map(|v| v * v).sum::<f64>() / n as f64;
                        b.push((0.5 * ms.max(1e-12).ln()).clamp(LOG_SCALE_RANGE.0, 0.0));
                    }
                }
            }
            HeadKind::Quantile => {
                let mut cols: Vec<Vec<f64>> = Vec::with_capacity(h * N_OUTPUTS);
                for k in 0..h {
                    for o in 0..N_OUTPUTS {
                        let mut r = column(k, o);
                        r.sort_by(f64::total_cmp);
                        cols.push(r);
                    }
                }
                for &tau in &levels {
                    for col in &cols {
                        let i = ((tau * n as f64).floor() as usize).min(n - 1);
                        b.push(col[i]);
                    }
                }
            }
        }
        let mut head = Self::with_offsets(c.kind, levels, f.n_d, &b);
        let mut p = head.params_f64();
        let mut adam = Adam::new(p.len());
        for _ in 0..c.iterations {
            let (_, g) = head.loss_grad(&p, f);
            adam.step(&mut p, &g, c.lr);
        }
        head.params = p.iter().map(|&v| v as f32).collect();
        Ok(head)
    }

    /// The mean loss of `params` on `f` (scaled units) and its gradient: Gaussian NLL without
    /// its constant, or the pinball loss averaged over levels.
    pub fn loss_grad(&self, params: &[f64], f: &Features) -> (f64, Vec<f64>) {
        let (h, nd, ch) = (f.horizon, f.n_d, self.channels());
        let v = head_values(self, params, f);
        let m = (f.n * h * N_OUTPUTS * ch) as f64;
        let mut loss = 0.0;
        let mut grad = vec![0.0; params.len()];
        let b_off = ch * N_OUTPUTS * nd;
        for w in 0..f.n {
            for g in 0..ch {
                for k in 0..h {
                    let z = &f.z[(w * h + k) * nd..(w * h + k + 1) * nd];
                    for o in 0..N_OUTPUTS {
                        let i = (w * h + k) * N_OUTPUTS + o;
                        let vi = v[((w * ch + g) * h + k) * N_OUTPUTS + o];
                        let r = f.y[i] - f.mu[i];
                        let (l, dv) = match self.kind {
                            HeadKind::Gaussian => {
                                let s = vi.clamp(LOG_SCALE_RANGE.0, LOG_SCALE_RANGE.1);
                                let e = (-2.0 * s).exp();
                                let inside = vi > LOG_SCALE_RANGE.0 && vi < LOG_SCALE_RANGE.1;
                                let dv = if inside { 1.0 - r * r * e } else { 0.0 };
                                (s + 0.5 * r * r * e, dv)
                            }
                            HeadKind::Quantile => {
                                let tau = self.levels[g];
                                let u = r - vi;
                                let below = if u < 0.0 { 1.0 } else { 0.0 };
                                (u * (tau - below), below - tau)
                            }
                        };
                        loss += l;
                        let dv = dv / m;
                        grad[b_off + (g * h + k) * N_OUTPUTS + o] += dv;
                        let a = &mut grad[(g * N_OUTPUTS + o) * nd..(g * N_OUTPUTS + o + 1) * nd];
                        for (aj, &zj) in a.iter_mut().zip(z) {
                            *aj += dv * f64::from(zj);
                        }
                    }
                }
            }
        }
        (loss / m, grad)
    }

    /// The mean loss of the head on `f`.
    pub fn loss(&self, f: &Features) -> f64 {
        self.loss_grad(&self.params_f64(), f).0
    }

    /// Distributions of the windows of `f` in raw units, through `model`'s scaler.
    pub fn dist(&self, model: &Lstmed, f: &Features) -> Result<Dist> {
        if f.horizon != self.horizon || f.n_d != self.n_d {
            return Err(LstmedError::Data(format!(
                "probabilistic head for {} steps of {} features, features have {} of {}",
                self.horizon, self.n_d, f.horizon, f.n_d
            )));
        }
        let s = model.scaler();
        let range = [s.max[F_V] - s.min[F_V], s.max[F_ERR] - s.min[F_ERR]];
        let lo = [s.min[F_V], s.min[F_ERR]];
        let (h, ch) = (f.horizon, self.channels());
        let v = self.values(f);
        let len = f.n * h * N_OUTPUTS;
        let mut d = Dist {
            point: Vec::with_capacity(len),
            center: Vec::with_capacity(len),
            scale: Vec::with_capacity(len),
            quantiles: Vec::new(),
            levels: self.levels.clone(),
            horizon: h,
        };
        let mut q = vec![0.0; ch];
        for w in 0..f.n {
            for k in 0..h {
                for o in 0..N_OUTPUTS {
                    let i = (w * h + k) * N_OUTPUTS + o;
                    let mu = lo[o] + f.mu[i] * range[o];
                    d.point.push(mu);
                    let val = |g: usize| v[((w * ch + g) * h + k) * N_OUTPUTS + o];
                    match self.kind {
                        HeadKind::Gaussian => {
                            let ls = val(0).clamp(LOG_SCALE_RANGE.0, LOG_SCALE_RANGE.1);
                            d.center.push(mu);
                            d.scale.push((ls.exp() * range[o]).max(f64::MIN_POSITIVE));
                        }
                        HeadKind::Quantile => {
                            for (g, qg) in q.iter_mut().enumerate() {
                                *qg = mu + val(g) * range[o];
                            }
                            q.sort_by(f64::total_cmp);
                            let at = |tau: f64| interp(&self.levels, &q, tau);
                            d.center.push(at(0.5));
                            let iqr = at(0.75) - at(0.25);
                            d.scale
                                .push((iqr / IQR_UNIT).max(1e-6 * range[o].max(1e-12)));
                            d.quantiles.extend_from_slice(&q);
                        }
                    }
                }
            }
        }
        Ok(d)
    }
}

/// `v[n, channels, horizon, 2]` of `params` on `f`.
fn head_values(head: &ProbHead, params: &[f64], f: &Features) -> Vec<f64> {
    let (h, nd, ch) = (f.horizon, f.n_d, head.channels());
    let b_off = ch * N_OUTPUTS * nd;
    let mut v = Vec::with_capacity(f.n * ch * h * N_OUTPUTS);
    for w in 0..f.n {
        for g in 0..ch {
            for k in 0..h {
                let z = &f.z[(w * h + k) * nd..(w * h + k + 1) * nd];
                for o in 0..N_OUTPUTS {
                    let a = &params[(g * N_OUTPUTS + o) * nd..(g * N_OUTPUTS + o + 1) * nd];
                    let dot: f64 = a.iter().zip(z).map(|(x, &y)| x * f64::from(y)).sum();
                    v.push(params[b_off + (g * h + k) * N_OUTPUTS + o] + dot);
                }
            }
        }
    }
    v
}

/// Linear interpolation of sorted quantiles `q` at `levels`, flat beyond the ends.
fn interp(levels: &[f64], q: &[f64], tau: f64) -> f64 {
    match levels.iter().position(|&l| l >= tau) {
        None => q[q.len() - 1],
        Some(0) => q[0],
        Some(j) => {
            let (l0, l1) = (levels[j - 1], levels[j]);
            q[j - 1] + (q[j] - q[j - 1]) * (tau - l0) / (l1 - l0)
        }
    }
}

/// Plain Adam (β = 0.9, 0.999) for the head's few parameters.
struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    fn new(n: usize) -> Self {
        Self {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    fn step(&mut self, p: &mut [f64], g: &[f64], lr: f64) {
        let (b1, b2) = (0.9f64, 0.999f64);
        self.t += 1;
        let (c1, c2) = (1.0 - b1.powi(self.t), 1.0 - b2.powi(self.t));
        for i in 0..p.len() {
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g[i];
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g[i] * g[i];
            p[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + 1e-8);
        }
    }
}

/// Checks a stored head against the model it is attached to.
pub(crate) fn check_head(head: &ProbHead, n_d: usize, horizon: usize) -> Result<()> {
    let bad = |what: String| LstmedError::Data(format!("probabilistic head: {what}"));
    if head.n_d != n_d || head.horizon != horizon {
        return Err(bad(format!(
            "built for {} features over {} steps, the model has {n_d} over {horizon}",
            head.n_d, head.horizon
        )));
    }
    if head.kind == HeadKind::Quantile {
        check_levels(&head.levels)?;
    }
    let want = ProbHead::n_params(head.channels(), n_d, horizon);
    if head.params.len() != want {
        return Err(bad(format!(
            "{} parameters, {want} expected",
            head.params.len()
        )));
    }
    if let Some(i) = head.params.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("parameter {i} is not finite")));
    }
    for r in &head.radii {
        let ok = r.coverage > 0.0
            && r.coverage < 1.0
            && r.v.len() == horizon
            && r.err.len() == horizon
            && r.v.iter().chain(&r.err).all(|x| x.is_finite() && *x >= 0.0);
        if !ok {
            return Err(bad(format!(
                "radii of coverage {} are not {horizon} finite non-negative values per output",
                r.coverage
            )));
        }
    }
    Ok(())
}

/// One forecast's calibrated intervals: per horizon step, `[lo, hi]` of speed then of tracking
/// error for each of the head's radii in order (`Radii::coverage`), m/s.
pub type StepIntervals = Vec<Vec<[f64; 2]>>;

/// Calibrated intervals of the forecasts [`crate::rolling_forecast`] makes along `run` (same
/// windows, same order; `route`, the run's, is read only by a model with the SPaT input): one
/// [`StepIntervals`] per forecast. Refuses a model without a head or with an uncalibrated one.
pub fn rolling_intervals(
    model: &Lstmed,
    run: &traces::Run,
    route: Option<&traces::Route>,
) -> Result<Vec<StepIntervals>> {
    let head = model
        .prob_head()
        .ok_or_else(|| LstmedError::Data("the model has no probabilistic head".into()))?;
    if head.radii.is_empty() {
        return Err(LstmedError::Data(
            "the probabilistic head is not calibrated (no radii)".into(),
        ));
    }
    let set = crate::forecast::every_window(model, run, route)?;
    if set.is_empty() {
        return Ok(Vec::new());
    }
    let (n, p) = (set.len(), set.spec.horizon);
    let (xs, ks) = model.scale_inputs(&set.x, &set.known);
    let ks: &[f32] = if model.config().decoder_known() {
        &ks
    } else {
        &[]
    };
    let feats = features(model, &xs, ks, n)?;
    let d = head.dist(model, &feats)?;
    Ok((0..n)
        .map(|w| {
            (0..p)
                .map(|k| {
                    let mut out = Vec::with_capacity(2 * head.radii.len());
                    for o in 0..N_OUTPUTS {
                        let i = (w * p + k) * N_OUTPUTS + o;
                        for r in &head.radii {
                            let radius = f64::from(if o == 0 { r.v[k] } else { r.err[k] });
                            let half = radius * d.scale[i];
                            out.push([d.center[i] - half, d.center[i] + half]);
                        }
                    }
                    out
                })
                .collect()
        })
        .collect())
}
