//! The network as a candle graph: encoder op → dropout → bridge → decoder op. A training step
//! is these few nodes plus the loss.

use candle_core::{Device, Tensor};
use rand::Rng;
use traces::learn::{F_ERR, F_V};

use crate::ops::{DecoderInputs, lstm_decoder, lstm_encoder};
use crate::params::Architecture;

/// One batch in the layout the graph takes, in scaled units.
#[derive(Debug)]
pub(crate) struct Batch {
    /// Windows in the batch.
    pub n: usize,
    /// Inputs `[n, history, inputs]`.
    pub x: Tensor,
    /// Last observed (speed, error) `[n, 2]`.
    pub first: Vec<f32>,
    /// Known channels `[n, horizon, 2]`, when the decoder takes them.
    pub known: Option<Vec<f32>>,
    /// Targets `[n, horizon, 2]` (empty at inference).
    pub y: Vec<f32>,
}

impl Batch {
    /// Builds a batch from flat arrays: `x` `[n, history, inputs]`, `known` `[n, horizon, 2]`
    /// (ignored unless `use_known`), `y` `[n, horizon, 2]` or empty.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        x: Vec<f32>,
        known: &[f32],
        y: Vec<f32>,
        n: usize,
        history: usize,
        inputs: usize,
        use_known: bool,
    ) -> candle_core::Result<Self> {
        let first = x
            .chunks_exact(history * inputs)
            .flat_map(|w| {
                let last = &w[(history - 1) * inputs..];
                [last[F_V], last[F_ERR]]
            })
            .collect();
        Ok(Self {
            n,
            x: Tensor::from_vec(x, (n, history, inputs), &Device::Cpu)?,
            first,
            known: use_known.then(|| known.to_vec()),
            y,
        })
    }
}

/// What differs between training and inference.
#[derive(Debug, Default)]
pub(crate) struct TrainMode {
    /// Dropout probability on the encoder's final hidden states.
    pub dropout: f64,
    /// Per horizon step: teacher-forced or not.
    pub forced: Vec<bool>,
}

/// Inverted-dropout mask `[L, 2, B, N_E]`: hidden states kept with probability `1 − p` and
/// scaled by `1/(1 − p)`; cell states untouched.
fn dropout_mask(
    arch: &Architecture,
    b: usize,
    p: f64,
    rng: &mut dyn rand::RngCore,
) -> candle_core::Result<Tensor> {
    let ne = arch.n_e();
    let keep = 1.0 - p;
    let scale = (1.0 / keep) as f32;
    let mut m = Vec::with_capacity(arch.layers() * 2 * b * ne);
    for _ in 0..arch.layers() {
        m.extend((0..b * ne).map(|_| if rng.random_bool(keep) { scale } else { 0.0 }));
        m.extend(std::iter::repeat_n(1.0f32, b * ne));
    }
    Tensor::from_vec(m, (arch.layers(), 2, b, ne), &Device::Cpu)
}

/// The bridge: per layer `h0 = W_h h + b_h`, `c0 = W_c c + b_c` (`[L, 2, B, N_E]` →
/// `[L, 2, B, N_D]`).
fn bridge(arch: &Architecture, states: &Tensor, p: &Tensor) -> candle_core::Result<Tensor> {
    let (ne, nd) = (arch.n_e(), arch.n_d());
    let mut layers = Vec::with_capacity(arch.layers());
    for (l, bo) in arch.bridge.iter().enumerate() {
        let sl = states.get(l)?;
        let mut pair = Vec::with_capacity(2);
        for (which, w_off, b_off) in [(0, bo.w_h, bo.b_h), (1, bo.w_c, bo.b_c)] {
            let w = p.narrow(0, w_off, nd * ne)?.reshape((nd, ne))?;
            let bias = p.narrow(0, b_off, nd)?;
            pair.push(sl.get(which)?.matmul(&w.t()?)?.broadcast_add(&bias)?);
        }
        layers.push(Tensor::stack(&pair, 0)?);
    }
    Tensor::stack(&layers, 0)
}

/// Forward pass: predictions `[B, horizon, 2]` in scaled units. `params` are the encoder,
/// decoder and bridge vectors (the last unused when N_E = N_D). With `train`, dropout and
/// teacher forcing apply, drawing from `rng`.
pub(crate) fn forward(
    arch: &Architecture,
    params: [&Tensor; 3],
    batch: &Batch,
    train: Option<(&TrainMode, &mut dyn rand::RngCore)>,
) -> candle_core::Result<Tensor> {
    let [enc, dec, br] = params;
    let mut states = lstm_encoder(&batch.x, enc, &arch.encoder)?;
    let mut forced: &[bool] = &[];
    if let Some((mode, rng)) = train {
        if mode.dropout > 0.0 {
            states = states.mul(&dropout_mask(arch, batch.n, mode.dropout, rng)?)?;
        }
        forced = &mode.forced;
    }
    if !arch.bridge.is_empty() {
        states = bridge(arch, &states, br)?;
    }
    let inputs = DecoderInputs {
        first: &batch.first,
        known: batch.known.as_deref(),
        forced,
        targets: (!batch.y.is_empty()).then_some(&batch.y[..]),
    };
    lstm_decoder(&states, dec, &arch.decoder, arch.horizon, &inputs)
}

/// Mean squared error of `pred` against the batch's targets.
pub(crate) fn mse(pred: &Tensor, batch: &Batch) -> candle_core::Result<Tensor> {
    let y = Tensor::from_slice(&batch.y, pred.shape(), pred.device())?;
    pred.sub(&y)?.sqr()?.mean_all()
}
