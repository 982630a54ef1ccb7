//! The trained model: configuration, window geometry, scaler and weights, with forecasts in
//! raw units (scaling inside) through the plain-Rust path or the candle graph.

use candle_core::{Device, Tensor};
use traces::learn::{
    F_ERR, F_V, KNOWN_FEATURES, MAX_INPUTS, MinMaxScaler, N_INPUTS, N_KNOWN, N_OUTPUTS, WindowSet,
    WindowSpec,
};

use crate::graph::{Batch, forward};
use crate::params::{Architecture, Weights};
use crate::plain::PlainNet;
use crate::{LstmedConfig, LstmedError, Result};

/// Windows evaluated per candle call in batched inference.
const EVAL_CHUNK: usize = 1024;

/// The scaler's bounds must be finite with `min ≤ max`: a reversed range scales every value of
/// the feature the wrong way round, and nothing downstream would notice.
pub(crate) fn check_scaler(scaler: &MinMaxScaler) -> Result<()> {
    let n = scaler.min.len();
    if n != scaler.max.len() || !(N_INPUTS..=MAX_INPUTS).contains(&n) {
        return Err(LstmedError::Data(format!(
            "scaler has {n} minima and {} maxima, a model reads {N_INPUTS} or {MAX_INPUTS} inputs",
            scaler.max.len()
        )));
    }
    if scaler.min.iter().chain(&scaler.max).any(|v| !v.is_finite()) {
        return Err(LstmedError::Data("scaler holds a non-finite bound".into()));
    }
    if let Some(k) = (0..scaler.n_inputs()).find(|&k| scaler.min[k] > scaler.max[k]) {
        return Err(LstmedError::Data(format!(
            "scaler range of {}: min {} > max {}",
            traces::learn::INPUT_NAMES[k],
            scaler.min[k],
            scaler.max[k]
        )));
    }
    Ok(())
}

/// An LSTM encoder-decoder driver model ready for inference.
#[derive(Debug, Clone)]
pub struct Lstmed {
    cfg: LstmedConfig,
    arch: Architecture,
    spec: WindowSpec,
    scaler: MinMaxScaler,
    weights: Weights,
    plain: PlainNet,
    /// The probabilistic head, when the model has one (`crate::prob`).
    prob: Option<crate::prob::ProbHead>,
}

impl Lstmed {
    /// Assembles a model. `spec` is the window geometry of the training data; its history and
    /// horizon must equal the configuration's. The weight vectors must have the lengths the
    /// configuration implies and be finite; the scaler's bounds finite with `min ≤ max`.
    pub fn new(
        cfg: LstmedConfig,
        spec: WindowSpec,
        scaler: MinMaxScaler,
        weights: Weights,
    ) -> Result<Self> {
        spec.check()?;
        if spec.history != cfg.history() {
            return Err(LstmedError::WindowMismatch {
                what: "history",
                expected: cfg.history(),
                found: spec.history,
            });
        }
        if spec.horizon != cfg.horizon() {
            return Err(LstmedError::WindowMismatch {
                what: "horizon",
                expected: cfg.horizon(),
                found: spec.horizon,
            });
        }
        let arch = Architecture::with_inputs(&cfg, spec.n_inputs());
        let lens = [arch.encoder.len, arch.decoder.len, arch.bridge_len];
        for (name, (v, n)) in ["encoder", "decoder", "bridge"]
            .iter()
            .zip(weights.vectors().iter().zip(lens))
        {
            if v.len() != n {
                return Err(LstmedError::Data(format!(
                    "{name} weights have {} values, the configuration needs {n}",
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(LstmedError::Data(format!(
                    "{name} weight {i} is not finite"
                )));
            }
        }
        check_scaler(&scaler)?;
        if scaler.n_inputs() != spec.n_inputs() {
            return Err(LstmedError::Data(format!(
                "the scaler has ranges for {} inputs, the window spec reads {} ({:?})",
                scaler.n_inputs(),
                spec.n_inputs(),
                spec.input_names()
            )));
        }
        let plain = PlainNet::new(&arch, &weights);
        Ok(Self {
            cfg,
            arch,
            spec,
            scaler,
            weights,
            plain,
            prob: None,
        })
    }

    /// The model with a probabilistic head attached (checked against the architecture); the
    /// network's weights and point forecasts are untouched.
    pub fn with_prob_head(mut self, head: crate::prob::ProbHead) -> Result<Self> {
        crate::prob::check_head(&head, self.arch.n_d(), self.cfg.horizon())?;
        self.prob = Some(head);
        Ok(self)
    }

    /// The probabilistic head, if any.
    pub fn prob_head(&self) -> Option<&crate::prob::ProbHead> {
        self.prob.as_ref()
    }

    /// The model whose weights are `(1 − alpha)·self + alpha·other`, with `self`'s
    /// probabilistic head: weight-space interpolation between a model and one fine-tuned from
    /// it (WiSE-FT, Wortsman et al., CVPR 2022), which keeps part of a fine-tuning's gain and
    /// hedges against a gain the fine-tuning data does not share. `other` must have the same
    /// network geometry, sample step, decoder inputs, window geometry and scaler (a fine-tuned
    /// copy does; its training settings may differ, and `self`'s are kept); `alpha` lies in
    /// `[0, 1]` (0: `self`'s weights, 1: `other`'s, bit for bit).
    pub fn interpolate(&self, other: &Lstmed, alpha: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&alpha) {
            return Err(LstmedError::Config {
                field: "alpha",
                reason: format!("{alpha} is not in [0, 1]"),
            });
        }
        let same = self.arch == other.arch
            && self.cfg.sample_step_s() == other.cfg.sample_step_s()
            && self.cfg.decoder_known() == other.cfg.decoder_known()
            && self.spec == other.spec
            && self.scaler == other.scaler;
        if !same {
            return Err(LstmedError::Data(
                "interpolated models must share their network, windows and scaler".into(),
            ));
        }
        let mut weights = self.weights.clone();
        let a = alpha as f32;
        for (w, o) in weights
            .vectors_mut()
            .into_iter()
            .zip(other.weights.vectors())
        {
            for (x, y) in w.iter_mut().zip(o) {
                *x = (1.0 - a) * *x + a * y;
            }
        }
        let m = Self::new(self.cfg.clone(), self.spec, self.scaler.clone(), weights)?;
        match &self.prob {
            Some(head) => m.with_prob_head(head.clone()),
            None => Ok(m),
        }
    }

    /// The model without its probabilistic head.
    pub fn without_prob_head(mut self) -> Self {
        self.prob = None;
        self
    }

    /// Top decoder hidden states `[n, horizon, n_d]` and point forecasts `[n, horizon, 2]` of
    /// `n` scaled windows, by the plain path (the features of the probabilistic heads).
    pub(crate) fn hidden_and_point(
        &self,
        x: &[f32],
        known: &[f32],
        n: usize,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        self.check_batch(x, known, n)?;
        let (xl, kl, h) = (
            self.cfg.history() * self.spec.n_inputs(),
            self.known_len(),
            self.cfg.horizon(),
        );
        let (yl, zl) = (h * N_OUTPUTS, h * self.plain.n_d());
        let full_kl = h * N_KNOWN;
        let mut out = vec![0.0; n * yl];
        let mut z = vec![0.0; n * zl];
        for (i, (o, zi)) in out
            .chunks_exact_mut(yl)
            .zip(z.chunks_exact_mut(zl))
            .enumerate()
        {
            let xi = &x[i * xl..(i + 1) * xl];
            let ki = if kl > 0 {
                &known[i * full_kl..(i + 1) * full_kl]
            } else {
                &[][..]
            };
            let last = &xi[xl - self.spec.n_inputs()..];
            self.plain
                .forecast_into(xi, ki, [last[F_V], last[F_ERR]], o, Some(zi));
        }
        Ok((z, out))
    }

    /// The configuration.
    pub fn config(&self) -> &LstmedConfig {
        &self.cfg
    }

    /// The network geometry.
    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }

    /// Window geometry of the training data.
    pub fn spec(&self) -> &WindowSpec {
        &self.spec
    }

    /// The scaler fitted on the training runs.
    pub fn scaler(&self) -> &MinMaxScaler {
        &self.scaler
    }

    /// The weights.
    pub fn weights(&self) -> &Weights {
        &self.weights
    }

    /// Known values per window the decoder reads (`horizon·2`, or 0).
    fn known_len(&self) -> usize {
        if self.cfg.decoder_known() {
            self.cfg.horizon() * N_KNOWN
        } else {
            0
        }
    }

    /// Checks a batch of `n` windows: `x` `[n, history, inputs]`, `known` `[n, horizon, 2]` (may
    /// be empty when the decoder takes no known channels).
    fn check_batch(&self, x: &[f32], known: &[f32], n: usize) -> Result<()> {
        let xl = self.cfg.history() * self.spec.n_inputs();
        if x.len() != n * xl {
            return Err(LstmedError::Data(format!(
                "{} input values for {n} windows of [{}, {}]",
                x.len(),
                self.cfg.history(),
                self.spec.n_inputs()
            )));
        }
        let kl = self.cfg.horizon() * N_KNOWN;
        if !(known.len() == n * kl || (known.is_empty() && self.known_len() == 0)) {
            return Err(LstmedError::Data(format!(
                "{} known values for {n} windows of [{}, {N_KNOWN}]",
                known.len(),
                self.cfg.horizon()
            )));
        }
        if let Some(i) = x.iter().chain(known).position(|v| !v.is_finite()) {
            return Err(LstmedError::Data(format!("input value {i} is not finite")));
        }
        Ok(())
    }

    /// Forecast of one window in scaled units by the plain-Rust path: `x` `[history, inputs]`,
    /// `known` `[horizon, 2]` (may be empty without `decoder_known`). Returns `[horizon, 2]`.
    pub fn predict_scaled(&self, x: &[f32], known: &[f32]) -> Result<Vec<f32>> {
        self.predict_scaled_batch_plain(x, known, 1)
    }

    /// Forecasts of `n` windows in scaled units by the plain-Rust path.
    pub fn predict_scaled_batch_plain(
        &self,
        x: &[f32],
        known: &[f32],
        n: usize,
    ) -> Result<Vec<f32>> {
        self.check_batch(x, known, n)?;
        let (xl, kl, yl) = (
            self.cfg.history() * self.spec.n_inputs(),
            self.known_len(),
            self.cfg.horizon() * N_OUTPUTS,
        );
        let full_kl = self.cfg.horizon() * N_KNOWN;
        let mut out = vec![0.0; n * yl];
        for (i, o) in out.chunks_exact_mut(yl).enumerate() {
            let xi = &x[i * xl..(i + 1) * xl];
            let ki = if kl > 0 {
                &known[i * full_kl..(i + 1) * full_kl]
            } else {
                &[][..]
            };
            let last = &xi[xl - self.spec.n_inputs()..];
            self.plain.forecast(xi, ki, [last[F_V], last[F_ERR]], o);
        }
        Ok(out)
    }

    /// Forecasts of `n` windows in scaled units through the candle graph (the training
    /// forward pass without dropout), in chunks of 1024 windows.
    pub fn predict_scaled_batch(&self, x: &[f32], known: &[f32], n: usize) -> Result<Vec<f32>> {
        self.check_batch(x, known, n)?;
        let (xl, yl) = (
            self.cfg.history() * self.spec.n_inputs(),
            self.cfg.horizon() * N_OUTPUTS,
        );
        let kl = self.cfg.horizon() * N_KNOWN;
        let dev = Device::Cpu;
        let enc = Tensor::from_slice(&self.weights.encoder, self.weights.encoder.len(), &dev)?;
        let dec = Tensor::from_slice(&self.weights.decoder, self.weights.decoder.len(), &dev)?;
        let br = Tensor::from_slice(&self.weights.bridge, self.weights.bridge.len(), &dev)?;
        let mut out = Vec::with_capacity(n * yl);
        let mut start = 0;
        while start < n {
            let m = EVAL_CHUNK.min(n - start);
            let known_c = if known.is_empty() {
                &[][..]
            } else {
                &known[start * kl..(start + m) * kl]
            };
            let batch = Batch::new(
                x[start * xl..(start + m) * xl].to_vec(),
                known_c,
                Vec::new(),
                m,
                self.cfg.history(),
                self.spec.n_inputs(),
                self.cfg.decoder_known(),
            )?;
            let pred = forward(&self.arch, [&enc, &dec, &br], &batch, None)?;
            out.extend(pred.flatten_all()?.to_vec1::<f32>()?);
            start += m;
        }
        Ok(out)
    }

    /// Scales raw windows: `x` `[n, history, inputs]` and `known` `[n, horizon, 2]` in SI units.
    pub(crate) fn scale_inputs(&self, x: &[f32], known: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let ni = self.spec.n_inputs();
        let xs = x
            .chunks_exact(ni)
            .flat_map(|r| (0..ni).map(move |k| self.scaler.scale(k, f64::from(r[k])) as f32))
            .collect();
        let ks = known
            .chunks_exact(N_KNOWN)
            .flat_map(|r| {
                KNOWN_FEATURES
                    .iter()
                    .zip(r)
                    .map(|(&f, &v)| self.scaler.scale(f, f64::from(v)) as f32)
            })
            .collect();
        (xs, ks)
    }

    /// Forecast of one window in raw (SI) units: `history` `[history, inputs]` features in
    /// [`traces::learn::INPUT_NAMES`] order, `known` the advisory and phase code of each horizon
    /// step `[horizon, 2]` (may be empty without `decoder_known`). Returns (speed m/s, error
    /// m/s) per horizon step. Plain-Rust path.
    pub fn predict(&self, history: &[f32], known: &[f32]) -> Result<Vec<[f32; N_OUTPUTS]>> {
        let y = self.predict_batch_with(history, known, 1, false)?;
        Ok(y.chunks_exact(N_OUTPUTS).map(|r| [r[0], r[1]]).collect())
    }

    /// Forecasts of `n` raw windows (`[n, history, inputs]`, `[n, horizon, 2]`) in raw units,
    /// `[n, horizon, 2]`, through the candle graph.
    pub fn predict_batch(&self, x: &[f32], known: &[f32], n: usize) -> Result<Vec<f32>> {
        self.predict_batch_with(x, known, n, true)
    }

    /// Forecasts of every window of a raw (unscaled) window set, `[n, horizon, 2]` in raw
    /// units. The set's history may be longer than the model's: the oldest samples are
    /// dropped.
    pub fn predict_set(&self, set: &WindowSet) -> Result<Vec<f32>> {
        let w = crate::data::Windows::from_set(set, &self.cfg)?;
        self.predict_batch(&w.x, &w.known, w.n)
    }

    fn predict_batch_with(
        &self,
        x: &[f32],
        known: &[f32],
        n: usize,
        candle: bool,
    ) -> Result<Vec<f32>> {
        self.check_batch(x, known, n)?;
        let (xs, ks) = self.scale_inputs(x, known);
        let mut y = if candle {
            self.predict_scaled_batch(&xs, &ks, n)?
        } else {
            self.predict_scaled_batch_plain(&xs, &ks, n)?
        };
        self.scaler.unscale_outputs(&mut y);
        Ok(y)
    }
}
