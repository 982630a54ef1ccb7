//! A residual trained as a residual: a small MLP over the backbone's state that outputs the
//! correction `r = R·tanh(f/R)` to the EDM's free-road acceleration, trained on training runs
//! so that backbone plus residual reproduces their recordings.
//!
//! Two sources of training samples ([`Scheme`]):
//!
//! - teacher forcing ([`teacher_samples`]): at every recorded state of a training run, the
//!   target is the recorded next-second acceleration minus the backbone's command at that
//!   state;
//! - DAgger-style aggregation ([`dagger_samples`]): the hybrid drives the training run on its
//!   own, and at each state it visits the target is the correction that steers it back to the
//!   recording *in position* (the recorded acceleration at the same position plus the speed
//!   gap to the recorded speed there over `tau_s`), minus the backbone's command.
//!
//! The network is evaluated at every engine step (0.1 s) from features the hybrid knows
//! ([`Features`]): its speed, the advisory here and 5 s ahead, the backbone's command, a
//! 5-s moving mean of its tracking error, the light and stop sign ahead and the speed limit.
//! Deterministic: the initial weights and the mini-batch order come from `seed`.

use edm::{EdmParams, SimOptions, Start, State};
use serde::{Deserialize, Serialize};
use traces::{Advisory, Phase, Route, Run, StopKind};

use crate::{HybridDrive, HybridError, ResidualStats, Result, squash};

/// Number of input features.
pub const N_FEATURES: usize = 15;
/// Time constant of the tracking error's moving mean, s.
pub const ERR_TAU_S: f64 = 5.0;
/// Look-ahead of the advisory feature, s.
pub const AHEAD_S: f64 = 5.0;

/// The hybrid's view of its state at one step, and the moving mean it carries.
#[derive(Debug, Clone, Copy, Default)]
pub struct Features {
    err_mean: f64,
    started: bool,
    genes: [f64; 5],
}

impl Features {
    /// Features whose moving mean of the tracking error starts at `err_mean_mps` (a forecast
    /// from a recorded state: the recording's mean before it).
    pub fn with_mean(params: &EdmParams, err_mean_mps: f64) -> Self {
        Self {
            err_mean: err_mean_mps,
            started: true,
            genes: genes_of(params),
        }
    }

    /// Features of a drive with the backbone `params`, the moving mean starting at the first
    /// tracking error.
    pub fn new(params: &EdmParams) -> Self {
        Self {
            err_mean: 0.0,
            started: false,
            genes: genes_of(params),
        }
    }

    /// Advances a moving mean over recorded tracking errors `errs` sampled every `dt` s.
    pub fn mean_of(errs: &[f64], dt: f64) -> f64 {
        let mut f = Self::default();
        for &e in errs {
            if f.started {
                f.err_mean += (dt / ERR_TAU_S).min(1.0) * (e - f.err_mean);
            } else {
                f.err_mean = e;
                f.started = true;
            }
        }
        f.err_mean
    }

    /// Features at `(t, x, v)` with the backbone commanding `a_edm`, after `dt` since the
    /// previous call (the moving mean of the tracking error advances by `dt`).
    #[allow(clippy::too_many_arguments)]
    pub fn at(
        &mut self,
        route: &Route,
        advisory: &Advisory,
        t: f64,
        x: f64,
        v: f64,
        a_edm: f64,
        dt: f64,
    ) -> [f64; N_FEATURES] {
        let v_ref = advisory.at(t, x);
        let err = v - v_ref;
        if self.started {
            self.err_mean += (dt / ERR_TAU_S).min(1.0) * (err - self.err_mean);
        } else {
            self.err_mean = err;
            self.started = true;
        }
        let ahead = advisory.at(t + AHEAD_S, x + v * AHEAD_S);
        let (d, phase) = route.light_ahead(x, t);
        let light = d.map_or(1.0, |d| (d / 200.0).clamp(0.0, 1.0));
        let red = match phase {
            Phase::Red => 1.0,
            Phase::Yellow => 0.5,
            _ => 0.0,
        };
        let sign = route
            .stops()
            .iter()
            .find(|s| s.x_m >= x && matches!(s.kind, StopKind::Sign))
            .map_or(1.0, |s| ((s.x_m - x) / 200.0).clamp(0.0, 1.0));
        let limit = route.speed_limit_at(x);
        [
            v / 20.0,
            v_ref / 20.0,
            err / 5.0,
            a_edm / 2.0,
            (ahead - v_ref) / 5.0,
            self.err_mean / 5.0,
            light,
            red,
            sign,
            (limit - v) / 10.0,
            self.genes[0],
            self.genes[1],
            self.genes[2],
            self.genes[3],
            self.genes[4],
        ]
    }
}

/// The backbone's calibrated genes, each mapped from its range onto [−1, 1].
fn genes_of(params: &EdmParams) -> [f64; 5] {
    let g = params.to_genome();
    let b = edm::gene_bounds();
    std::array::from_fn(|i| 2.0 * (g[i] - b[i].0) / (b[i].1 - b[i].0) - 1.0)
}

/// One training sample: features, target residual (m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Features.
    pub x: [f64; N_FEATURES],
    /// Target residual, m/s² (before the bound).
    pub target: f64,
}

/// Where the training samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Teacher forcing only: recorded states, recorded acceleration minus the backbone's.
    TeacherForcing,
    /// Teacher forcing, then `rounds` of DAgger-style aggregation (the hybrid's own states,
    /// targets steering back to the recording in position), retraining on the union.
    Dagger,
    /// DAgger only: the first round rolls out the backbone alone.
    DaggerOnly,
}

/// Training settings, unchecked (docs/hybrid.md has the table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfigRaw {
    /// The sample source.
    pub scheme: Scheme,
    /// Hidden tanh units.
    pub hidden: usize,
    /// Passes over the samples per fit.
    pub epochs: usize,
    /// Mini-batch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub l2: f64,
    /// DAgger rounds (ignored by teacher forcing).
    pub rounds: usize,
    /// Time over which a DAgger target closes the speed gap to the recording, s.
    pub tau_s: f64,
    /// Seed of the initial weights and the batch order.
    pub seed: u64,
}

impl Default for TrainConfigRaw {
    fn default() -> Self {
        Self {
            scheme: Scheme::DaggerOnly,
            hidden: 16,
            epochs: 12,
            batch: 128,
            lr: 3e-3,
            l2: 1e-4,
            rounds: 2,
            tau_s: 3.0,
            seed: 14,
        }
    }
}

impl TrainConfigRaw {
    /// Checks every field.
    pub fn check(&self) -> Result<TrainConfig> {
        let bad = |field, value: f64, reason| {
            Err(HybridError::Config {
                field,
                value,
                reason,
            })
        };
        if !(1..=256).contains(&self.hidden) {
            return bad("residual.hidden", self.hidden as f64, "must be in 1..=256");
        }
        if !(1..=1000).contains(&self.epochs) {
            return bad("residual.epochs", self.epochs as f64, "must be in 1..=1000");
        }
        if !(1..=65536).contains(&self.batch) {
            return bad("residual.batch", self.batch as f64, "must be in 1..=65536");
        }
        if !(self.lr.is_finite() && self.lr > 0.0 && self.lr <= 1.0) {
            return bad("residual.lr", self.lr, "must be in (0, 1]");
        }
        if !(self.l2.is_finite() && (0.0..=1.0).contains(&self.l2)) {
            return bad("residual.l2", self.l2, "must be in [0, 1]");
        }
        if self.rounds > 10 {
            return bad("residual.rounds", self.rounds as f64, "must be at most 10");
        }
        if !(self.tau_s.is_finite() && (0.1..=60.0).contains(&self.tau_s)) {
            return bad("residual.tau_s", self.tau_s, "must be in [0.1, 60] s");
        }
        Ok(TrainConfig(*self))
    }
}

/// Checked [`TrainConfigRaw`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig(TrainConfigRaw);

impl TrainConfig {
    /// The fields.
    pub fn raw(&self) -> &TrainConfigRaw {
        &self.0
    }
}

/// The residual network: `N_FEATURES` → `hidden` tanh → 1, read as `R·tanh(f/R)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualNet {
    hidden: usize,
    /// `hidden × N_FEATURES`, row-major.
    w1: Vec<f64>,
    b1: Vec<f64>,
    w2: Vec<f64>,
    b2: f64,
    bound: f64,
}

impl ResidualNet {
    /// A network with every output weight 0 (the residual is 0 everywhere).
    pub fn zero(hidden: usize, bound: f64, seed: u64) -> Self {
        let mut rng = SplitMix(seed);
        let s = 1.0 / (N_FEATURES as f64).sqrt();
        Self {
            hidden,
            w1: (0..hidden * N_FEATURES).map(|_| s * rng.normal()).collect(),
            b1: vec![0.0; hidden],
            w2: vec![0.0; hidden],
            b2: 0.0,
            bound,
        }
    }

    /// A network with every weight drawn at random (output weights with standard deviation
    /// `out_sd`): for tests and benches, where a residual must act.
    pub fn random(hidden: usize, bound: f64, out_sd: f64, seed: u64) -> Self {
        let mut net = Self::zero(hidden, bound, seed);
        let mut rng = SplitMix(seed ^ 0xABCD);
        for w in &mut net.w2 {
            *w = out_sd * rng.normal();
        }
        net
    }

    /// The same network with its output `f` multiplied by `alpha`.
    pub fn scaled(&self, alpha: f64) -> Self {
        let mut n = self.clone();
        n.w2.iter_mut().for_each(|w| *w *= alpha);
        n.b2 *= alpha;
        n
    }

    /// The bound `R`, m/s².
    pub fn bound_mps2(&self) -> f64 {
        self.bound
    }

    /// The unbounded output `f`, m/s².
    pub fn raw(&self, x: &[f64; N_FEATURES]) -> f64 {
        let mut y = self.b2;
        for h in 0..self.hidden {
            let row = &self.w1[h * N_FEATURES..(h + 1) * N_FEATURES];
            let z = self.b1[h] + row.iter().zip(x).map(|(w, xi)| w * xi).sum::<f64>();
            y += self.w2[h] * z.tanh();
        }
        y
    }

    /// The residual `R·tanh(f/R)`, m/s².
    pub fn residual(&self, x: &[f64; N_FEATURES]) -> f64 {
        squash(self.raw(x), self.bound)
    }

    fn n_params(&self) -> usize {
        self.w1.len() + self.b1.len() + self.w2.len() + 1
    }

    fn params_mut(&mut self) -> impl Iterator<Item = &mut f64> {
        self.w1
            .iter_mut()
            .chain(self.b1.iter_mut())
            .chain(self.w2.iter_mut())
            .chain(std::iter::once(&mut self.b2))
    }

    /// Adds the gradient of `(R·tanh(f/R) − target)²` at `s` into `g` (same order as
    /// `params_mut`); returns the squared error.
    fn grad(&self, s: &Sample, g: &mut [f64], zs: &mut [f64]) -> f64 {
        let (nh, nf) = (self.hidden, N_FEATURES);
        let mut f = self.b2;
        for (h, z_out) in zs.iter_mut().enumerate().take(nh) {
            let row = &self.w1[h * nf..(h + 1) * nf];
            let z = self.b1[h] + row.iter().zip(&s.x).map(|(w, xi)| w * xi).sum::<f64>();
            *z_out = z.tanh();
            f += self.w2[h] * *z_out;
        }
        let th = (f / self.bound).tanh();
        let r = self.bound * th;
        let target = s.target.clamp(-self.bound, self.bound);
        let e = r - target;
        // d r / d f = 1 − tanh².
        let df = 2.0 * e * (1.0 - th * th);
        let (gw1, rest) = g.split_at_mut(nh * nf);
        let (gb1, rest) = rest.split_at_mut(nh);
        let (gw2, gb2) = rest.split_at_mut(nh);
        gb2[0] += df;
        for h in 0..nh {
            let a = zs[h];
            gw2[h] += df * a;
            let dz = df * self.w2[h] * (1.0 - a * a);
            gb1[h] += dz;
            for (gw, xi) in gw1[h * nf..(h + 1) * nf].iter_mut().zip(&s.x) {
                *gw += dz * xi;
            }
        }
        e * e
    }
}

/// SplitMix64: the seeded source of initial weights and batch order.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, w) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * w).cos()
    }
}

/// Fits `net` to `samples` with mini-batch Adam (from its current weights); returns the
/// final epoch's mean squared error, (m/s²)².
pub fn fit(net: &mut ResidualNet, samples: &[Sample], cfg: &TrainConfig) -> f64 {
    let c = cfg.raw();
    if samples.is_empty() {
        return 0.0;
    }
    let n = net.n_params();
    let (mut m, mut v, mut g) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut zs = vec![0.0; net.hidden];
    let mut order: Vec<usize> = (0..samples.len()).collect();
    let mut rng = SplitMix(c.seed ^ 0x5EED);
    let (b1, b2, eps): (f64, f64, f64) = (0.9, 0.999, 1e-8);
    let mut step = 0i32;
    let mut last = 0.0;
    for _ in 0..c.epochs {
        for i in (1..order.len()).rev() {
            let j = (rng.next() % (i as u64 + 1)) as usize;
            order.swap(i, j);
        }
        let mut sse = 0.0;
        for batch in order.chunks(c.batch) {
            g.iter_mut().for_each(|x| *x = 0.0);
            for &i in batch {
                sse += net.grad(&samples[i], &mut g, &mut zs);
            }
            step = step.saturating_add(1);
            let k = 1.0 / batch.len() as f64;
            let (c1, c2) = (1.0 - b1.powi(step), 1.0 - b2.powi(step));
            for (((p, gi), mi), vi) in net.params_mut().zip(&g).zip(&mut m).zip(&mut v) {
                let gi = gi * k + c.l2 * *p;
                *mi = b1 * *mi + (1.0 - b1) * gi;
                *vi = b2 * *vi + (1.0 - b2) * gi * gi;
                *p -= c.lr * (*mi / c1) / ((*vi / c2).sqrt() + eps);
            }
        }
        last = sse / samples.len() as f64;
    }
    last
}

/// The backbone's command at a recorded state (one engine step from `start`, no residual).
fn backbone_command(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    start: &Start,
    dt_s: f64,
) -> Result<f64> {
    let mut a0 = 0.0;
    let mut c = |k: usize, _t: f64, _x: f64, _v: f64, a: f64| {
        if k == 0 {
            a0 = a;
        }
        0.0
    };
    edm::simulate_from_corrected(route, advisory, params, start, dt_s, dt_s, 0.0, &mut c)?;
    Ok(a0)
}

/// Teacher-forcing samples of one training run at its model rate (`run_1hz`): at each
/// recorded state, the recorded acceleration over the next sample minus the backbone's
/// command there (from rest since when the recording says).
pub fn teacher_samples(
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    run_1hz: &Run,
    fine_dt_s: f64,
) -> Result<Vec<Sample>> {
    let c = run_1hz.channels();
    let dt = run_1hz.dt_s();
    let mut feats = Features::new(params);
    let mut out = Vec::with_capacity(c.t_s.len());
    let mut rest_since: Option<f64> = None;
    for i in 0..c.t_s.len().saturating_sub(1) {
        let state = State {
            t_s: c.t_s[i],
            x_m: c.x_m[i],
            v_mps: c.v_mps[i],
        };
        if state.v_mps <= 0.0 {
            rest_since.get_or_insert(state.t_s);
        } else {
            rest_since = None;
        }
        let start = Start {
            state,
            rest_since_s: rest_since,
        };
        let a_edm = backbone_command(route, advisory, params, &start, fine_dt_s)?;
        let x = feats.at(
            route,
            advisory,
            state.t_s,
            state.x_m,
            state.v_mps,
            a_edm,
            dt,
        );
        let a_rec = (c.v_mps[i + 1] - c.v_mps[i]) / dt;
        out.push(Sample {
            x,
            target: a_rec - a_edm,
        });
    }
    Ok(out)
}

/// The recorded speed and next-sample acceleration where the recording first reaches `x`.
fn recorded_at_position(run_1hz: &Run, x: f64) -> Option<(f64, f64)> {
    let c = run_1hz.channels();
    let n = c.x_m.len();
    let i = c.x_m.partition_point(|&xi| xi < x);
    if i == 0 || i >= n - 1 {
        return None;
    }
    let (x0, x1) = (c.x_m[i - 1], c.x_m[i]);
    let w = if x1 > x0 { (x - x0) / (x1 - x0) } else { 1.0 };
    let v = c.v_mps[i - 1] + w * (c.v_mps[i] - c.v_mps[i - 1]);
    let dt = run_1hz.dt_s();
    let a = (c.v_mps[i + 1] - c.v_mps[i]) / dt;
    Some((v, a))
}

/// A closed-loop drive with the trained residual, evaluated every engine step; `on_sample` is
/// called every `sample_every` steps with the step's features and the backbone's state.
fn drive_with<F: FnMut(&[f64; N_FEATURES], f64, f64, f64)>(
    net: &ResidualNet,
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    opts: &SimOptions,
    sample_every: usize,
    mut on_sample: F,
) -> Result<HybridDrive> {
    let bound = net.bound_mps2();
    let mut feats = Features::new(params);
    let mut stats = ResidualStats::default();
    let dt = opts.dt_s;
    let mut c = |k: usize, _t: f64, x: f64, v: f64, a: f64| {
        let t = _t;
        let f = feats.at(route, advisory, t, x, v, a, dt);
        if k.is_multiple_of(sample_every) {
            on_sample(&f, x, v, a);
        }
        let raw = net.raw(&f);
        let r = squash(raw, bound);
        stats.note(raw, r, bound);
        r
    };
    let run = edm::simulate_run_corrected(route, advisory, params, opts, bound, &mut c)?;
    Ok(HybridDrive { run, stats })
}

/// The hybrid with a trained residual drives `route` under `advisory` from `opts.initial`,
/// the residual evaluated at every engine step from the hybrid's own state.
pub fn drive_trained(
    net: &ResidualNet,
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    opts: &SimOptions,
) -> Result<HybridDrive> {
    drive_with(
        net,
        route,
        advisory,
        params,
        opts,
        usize::MAX,
        |_, _, _, _| {},
    )
}

/// DAgger samples of one training run: the hybrid with `net` drives it from its recorded start
/// (`opts`), and every `sample_every` engine steps the target is the correction towards the
/// recording at the same position, `a_rec(x) + (v_rec(x) − v)/tau_s − a_EDM`.
#[allow(clippy::too_many_arguments)]
pub fn dagger_samples(
    net: &ResidualNet,
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    run_1hz: &Run,
    opts: &SimOptions,
    sample_every: usize,
    tau_s: f64,
) -> Result<(Vec<Sample>, Run)> {
    let mut out = Vec::new();
    let d = drive_with(
        net,
        route,
        advisory,
        params,
        opts,
        sample_every.max(1),
        |f, x, v, a| {
            if let Some((v_rec, a_rec)) = recorded_at_position(run_1hz, x) {
                out.push(Sample {
                    x: *f,
                    target: a_rec + (v_rec - v) / tau_s - a,
                });
            }
        },
    )?;
    Ok((out, d.run))
}

/// A training run for [`train`]: the run at its model rate, its advisory, the backbone's
/// parameters for it and the simulation options of a drive from its recorded start.
#[derive(Debug, Clone)]
pub struct TrainRun<'a> {
    /// The run at the model rate.
    pub run_1hz: &'a Run,
    /// Its advisory.
    pub advisory: &'a Advisory,
    /// The backbone's parameters for it.
    pub params: EdmParams,
    /// A drive from its recorded start.
    pub opts: SimOptions,
}

/// What training did, per fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    /// Samples after each fit.
    pub samples: Vec<usize>,
    /// Final mean squared error of each fit, (m/s²)².
    pub mse: Vec<f64>,
    /// Closed-loop speed RMSE in position over the training runs after each fit, m/s.
    pub train_rmse_position: Vec<f64>,
    /// The fit kept (lowest training closed-loop RMSE in position).
    pub kept: usize,
    /// `[factor, score]` of the best trained fit with its output scaled by each of
    /// [`SHRINK`].
    pub shrink: Vec<[f64; 2]>,
    /// The factor of the network kept (1: as fitted).
    pub alpha: f64,
}

/// Speed RMSE in position of `drive` against `recorded` over the positions both cover.
pub fn rmse_in_position(drive: &Run, recorded: &Run) -> f64 {
    let (m, r) = (drive.channels(), recorded.channels());
    let v = traces::derive::speed_at_positions(&m.x_m, &m.v_mps, &r.x_m);
    let s: f64 = v.iter().zip(&r.v_mps).map(|(a, b)| (a - b).powi(2)).sum();
    if v.is_empty() {
        0.0
    } else {
        (s / v.len() as f64).sqrt()
    }
}

/// Trains a residual with bound `bound` on `runs` by `cfg`'s scheme, and keeps the fit whose
/// closed loop over the training runs is closest to their recordings in position.
pub fn train(
    route: &Route,
    runs: &[TrainRun<'_>],
    bound: f64,
    fine_dt_s: f64,
    cfg: &TrainConfig,
) -> Result<(ResidualNet, TrainLog)> {
    let c = cfg.raw();
    let mut net = ResidualNet::zero(c.hidden, bound, c.seed);
    let mut samples = Vec::new();
    let mut log = TrainLog {
        samples: Vec::new(),
        mse: Vec::new(),
        train_rmse_position: Vec::new(),
        kept: 0,
        shrink: Vec::new(),
        alpha: 1.0,
    };
    let sample_every = ((1.0 / fine_dt_s).round() as usize).max(1);
    let score = |net: &ResidualNet| -> Result<f64> {
        let (mut s, mut n) = (0.0, 0usize);
        for r in runs {
            let d = drive_trained(net, route, r.advisory, &r.params, &r.opts)?;
            let e = rmse_in_position(&d.run, r.run_1hz);
            s += e * e * r.run_1hz.len() as f64;
            n += r.run_1hz.len();
        }
        Ok(if n == 0 { 0.0 } else { (s / n as f64).sqrt() })
    };
    let dagger = |net: &ResidualNet, samples: &mut Vec<Sample>| -> Result<()> {
        for r in runs {
            let (s, _) = dagger_samples(
                net,
                route,
                r.advisory,
                &r.params,
                r.run_1hz,
                &r.opts,
                sample_every,
                c.tau_s,
            )?;
            samples.extend(s);
        }
        Ok(())
    };
    // Fit 0 is the zero residual (the backbone): a scheme is kept only if it beats it.
    let mut fits = vec![net.clone()];
    log.samples.push(0);
    log.mse.push(0.0);
    log.train_rmse_position.push(score(&net)?);
    let mut record = |net: &ResidualNet, n: usize, mse: f64, log: &mut TrainLog| {
        log.samples.push(n);
        log.mse.push(mse);
        log.train_rmse_position.push(score(net)?);
        fits.push(net.clone());
        Ok::<_, HybridError>(())
    };
    match c.scheme {
        Scheme::TeacherForcing | Scheme::Dagger => {
            for r in runs {
                samples.extend(teacher_samples(
                    route, r.advisory, &r.params, r.run_1hz, fine_dt_s,
                )?);
            }
        }
        Scheme::DaggerOnly => dagger(&net, &mut samples)?,
    }
    let mse = fit(&mut net, &samples, cfg);
    record(&net, samples.len(), mse, &mut log)?;
    if c.scheme != Scheme::TeacherForcing {
        for _ in 0..c.rounds {
            dagger(&net, &mut samples)?;
            let mse = fit(&mut net, &samples, cfg);
            record(&net, samples.len(), mse, &mut log)?;
        }
    }
    // The best trained fit, then the same network with its output scaled by each shrink
    // factor (a smaller correction in the same direction), each scored on the training runs;
    // the lowest score of all, the backbone alone included, is kept.
    let scores = log.train_rmse_position.clone();
    let best_fit = (1..scores.len())
        .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(0);
    let (mut kept, mut kept_score, mut alpha) = (0, scores[0], 1.0);
    for (i, &s) in scores.iter().enumerate() {
        if s < kept_score {
            (kept, kept_score) = (i, s);
        }
    }
    for &a in &SHRINK {
        let s = score(&fits[best_fit].scaled(a))?;
        log.shrink.push([a, s]);
        if s < kept_score {
            (kept, kept_score, alpha) = (best_fit, s, a);
        }
    }
    log.kept = kept;
    log.alpha = alpha;
    let out = fits[kept].scaled(alpha);
    Ok((out, log))
}

/// The shrink factors tried on the best trained fit.
pub const SHRINK: [f64; 3] = [0.25, 0.5, 0.75];

/// A 5-s-style forecast of the hybrid with a trained residual from a recorded `start`:
/// `horizon_s / dt_s` engine steps, the moving mean of the tracking error starting at
/// `err_mean_mps`. Returns the trajectory and the residual's statistics.
#[allow(clippy::too_many_arguments)]
pub fn forecast_trained(
    net: &ResidualNet,
    route: &Route,
    advisory: &Advisory,
    params: &EdmParams,
    start: &Start,
    horizon_s: f64,
    dt_s: f64,
    err_mean_mps: f64,
) -> Result<(edm::Trajectory, ResidualStats)> {
    let bound = net.bound_mps2();
    let mut feats = Features::with_mean(params, err_mean_mps);
    let mut stats = ResidualStats::default();
    let mut c = |_k: usize, t: f64, x: f64, v: f64, a: f64| {
        let f = feats.at(route, advisory, t, x, v, a, dt_s);
        let raw = net.raw(&f);
        let r = squash(raw, bound);
        stats.note(raw, r, bound);
        r
    };
    let tr = edm::simulate_from_corrected(
        route, advisory, params, start, horizon_s, dt_s, bound, &mut c,
    )?;
    Ok((tr, stats))
}

/// One drive of a batch for [`drive_trained_many`]: an advisory, the backbone's parameters
/// and the simulation options.
#[derive(Debug, Clone)]
pub struct DriveJob<'a> {
    /// The advisory.
    pub advisory: &'a Advisory,
    /// The backbone's parameters (one driver).
    pub params: EdmParams,
    /// Start, step and limits of the drive.
    pub opts: SimOptions,
}

/// [`drive_trained`] for many advisories or drivers at once, in parallel on rayon's pool;
/// the drives are independent, so the result is the same as one call per job, in job order.
pub fn drive_trained_many(
    net: &ResidualNet,
    route: &Route,
    jobs: &[DriveJob<'_>],
) -> Vec<Result<HybridDrive>> {
    use rayon::prelude::*;
    jobs.par_iter()
        .map(|j| drive_trained(net, route, j.advisory, &j.params, &j.opts))
        .collect()
}
