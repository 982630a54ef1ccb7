//! Where every weight lives: the flat parameter vectors of the encoder, the decoder (with the
//! output head) and the bridge, their PyTorch tensor names, shapes and initialisation.
//!
//! Each module keeps its tensors in one flat `f32` vector so that a custom op sees all of a
//! module's weights as one argument; the tensor names and layouts are PyTorch's `nn.LSTM` and
//! `nn.Linear` ones (gates stacked i, f, g, o), so saving is a matter of slicing.

use rand::Rng;
use traces::learn::{N_INPUTS, N_OUTPUTS};

use crate::LstmedConfig;

/// Offsets of one LSTM layer's tensors inside a module's flat vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerOffsets {
    /// Input size of this layer.
    pub input: usize,
    /// `weight_ih_l{k}`, `[4H, input]`.
    pub w_ih: usize,
    /// `weight_hh_l{k}`, `[4H, H]`.
    pub w_hh: usize,
    /// `bias_ih_l{k}`, `[4H]`.
    pub b_ih: usize,
    /// `bias_hh_l{k}`, `[4H]`.
    pub b_hh: usize,
}

/// A stack of LSTM layers (PyTorch `nn.LSTM(input, hidden, num_layers)`), optionally followed
/// by a linear head `[outputs, hidden]` in the same flat vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StackLayout {
    /// Hidden units H.
    pub hidden: usize,
    /// Per-layer offsets, bottom first.
    pub layers: Vec<LayerOffsets>,
    /// `(weight offset, bias offset, outputs)` of the head, if any.
    pub head: Option<(usize, usize, usize)>,
    /// Length of the flat vector.
    pub len: usize,
}

impl StackLayout {
    /// Lays out `layers` layers of `hidden` units over `input` features, plus an optional head.
    pub fn new(input: usize, hidden: usize, layers: usize, head_outputs: Option<usize>) -> Self {
        let g = 4 * hidden;
        let mut off = 0;
        let mut out = Vec::with_capacity(layers);
        for l in 0..layers {
            let inp = if l == 0 { input } else { hidden };
            let w_ih = off;
            let w_hh = w_ih + g * inp;
            let b_ih = w_hh + g * hidden;
            let b_hh = b_ih + g;
            off = b_hh + g;
            out.push(LayerOffsets {
                input: inp,
                w_ih,
                w_hh,
                b_ih,
                b_hh,
            });
        }
        let head = head_outputs.map(|o| {
            let w = off;
            let b = w + o * hidden;
            off = b + o;
            (w, b, o)
        });
        Self {
            hidden,
            layers: out,
            head,
            len: off,
        }
    }

    /// Input size of the bottom layer.
    pub fn input(&self) -> usize {
        self.layers.first().map_or(0, |l| l.input)
    }
}

/// Which flat vector a tensor lives in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Module {
    /// The encoder LSTM.
    Encoder,
    /// The decoder LSTM and the head.
    Decoder,
    /// The linear maps from encoder to decoder state (only when N_E ≠ N_D).
    Bridge,
}

/// One named tensor: where it is and how it is initialised.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSlot {
    /// PyTorch state-dict name.
    pub name: String,
    /// Module vector it lives in.
    pub module: Module,
    /// Offset in that vector.
    pub offset: usize,
    /// Shape (row-major).
    pub shape: Vec<usize>,
    /// Half-width of the uniform initialisation (PyTorch's defaults).
    pub init_bound: f32,
}

impl TensorSlot {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True for a zero-sized tensor (never produced by this crate).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Offsets of the bridge of one layer inside the bridge vector: `h0 = W_h h + b_h`,
/// `c0 = W_c c + b_c`, each `[N_D, N_E]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BridgeOffsets {
    /// `bridge_h.{k}.weight`.
    pub w_h: usize,
    /// `bridge_h.{k}.bias`.
    pub b_h: usize,
    /// `bridge_c.{k}.weight`.
    pub w_c: usize,
    /// `bridge_c.{k}.bias`.
    pub b_c: usize,
}

/// The whole network's geometry, derived from a configuration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Architecture {
    /// Encoder stack over the input features (6, or 7 with the SPaT input).
    pub encoder: StackLayout,
    /// Decoder stack over 2 or 4 inputs, with the 2-output head.
    pub decoder: StackLayout,
    /// Per-layer bridge offsets; empty when N_E = N_D.
    pub bridge: Vec<BridgeOffsets>,
    /// Length of the bridge vector.
    pub bridge_len: usize,
    /// History samples.
    pub history: usize,
    /// Horizon samples.
    pub horizon: usize,
}

impl Architecture {
    /// The geometry of `cfg` over the paper's six inputs ([`N_INPUTS`]).
    pub fn new(cfg: &LstmedConfig) -> Self {
        Self::with_inputs(cfg, N_INPUTS)
    }

    /// The geometry of `cfg` over `inputs` input features: a window spec's
    /// `WindowSpec::n_inputs` (6, or 7 with SPaT).
    pub fn with_inputs(cfg: &LstmedConfig, inputs: usize) -> Self {
        let encoder = StackLayout::new(inputs, cfg.n_e(), cfg.layers(), None);
        let decoder = StackLayout::new(
            cfg.decoder_inputs(),
            cfg.n_d(),
            cfg.layers(),
            Some(N_OUTPUTS),
        );
        let mut bridge = Vec::new();
        let mut off = 0;
        if cfg.n_e() != cfg.n_d() {
            let w = cfg.n_d() * cfg.n_e();
            for _ in 0..cfg.layers() {
                let b = BridgeOffsets {
                    w_h: off,
                    b_h: off + w,
                    w_c: off + w + cfg.n_d(),
                    b_c: off + 2 * w + cfg.n_d(),
                };
                off = b.b_c + cfg.n_d();
                bridge.push(b);
            }
        }
        Self {
            encoder,
            decoder,
            bridge,
            bridge_len: off,
            history: cfg.history(),
            horizon: cfg.horizon(),
        }
    }

    /// Input features of the encoder.
    pub fn inputs(&self) -> usize {
        self.encoder.layers[0].input
    }

    /// Encoder units.
    pub fn n_e(&self) -> usize {
        self.encoder.hidden
    }

    /// Decoder units.
    pub fn n_d(&self) -> usize {
        self.decoder.hidden
    }

    /// Stacked layers.
    pub fn layers(&self) -> usize {
        self.encoder.layers.len()
    }

    /// Every named tensor, in a fixed order (encoder, bridge, decoder, head).
    pub fn slots(&self) -> Vec<TensorSlot> {
        let mut out = Vec::new();
        let lstm = |out: &mut Vec<TensorSlot>, prefix: &str, m: Module, s: &StackLayout| {
            let g = 4 * s.hidden;
            let bound = 1.0 / (s.hidden as f32).sqrt();
            for (k, l) in s.layers.iter().enumerate() {
                for (name, offset, shape) in [
                    ("weight_ih", l.w_ih, vec![g, l.input]),
                    ("weight_hh", l.w_hh, vec![g, s.hidden]),
                    ("bias_ih", l.b_ih, vec![g]),
                    ("bias_hh", l.b_hh, vec![g]),
                ] {
                    out.push(TensorSlot {
                        name: format!("{prefix}.{name}_l{k}"),
                        module: m,
                        offset,
                        shape,
                        init_bound: bound,
                    });
                }
            }
        };
        lstm(&mut out, "encoder", Module::Encoder, &self.encoder);
        let (ne, nd) = (self.n_e(), self.n_d());
        let lin_bound = 1.0 / (ne as f32).sqrt();
        for (k, b) in self.bridge.iter().enumerate() {
            for (name, offset, shape) in [
                (format!("bridge_h.{k}.weight"), b.w_h, vec![nd, ne]),
                (format!("bridge_h.{k}.bias"), b.b_h, vec![nd]),
                (format!("bridge_c.{k}.weight"), b.w_c, vec![nd, ne]),
                (format!("bridge_c.{k}.bias"), b.b_c, vec![nd]),
            ] {
                out.push(TensorSlot {
                    name,
                    module: Module::Bridge,
                    offset,
                    shape,
                    init_bound: lin_bound,
                });
            }
        }
        lstm(&mut out, "decoder", Module::Decoder, &self.decoder);
        if let Some((w, b, o)) = self.decoder.head {
            let bound = 1.0 / (nd as f32).sqrt();
            out.push(TensorSlot {
                name: "head.weight".into(),
                module: Module::Decoder,
                offset: w,
                shape: vec![o, nd],
                init_bound: bound,
            });
            out.push(TensorSlot {
                name: "head.bias".into(),
                module: Module::Decoder,
                offset: b,
                shape: vec![o],
                init_bound: bound,
            });
        }
        out
    }

    /// Length of a module's vector.
    pub fn module_len(&self, m: Module) -> usize {
        match m {
            Module::Encoder => self.encoder.len,
            Module::Decoder => self.decoder.len,
            Module::Bridge => self.bridge_len,
        }
    }
}

/// The network's weights: one flat vector per module, laid out by an [`Architecture`].
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Encoder vector.
    pub encoder: Vec<f32>,
    /// Decoder and head vector.
    pub decoder: Vec<f32>,
    /// Bridge vector (empty when N_E = N_D).
    pub bridge: Vec<f32>,
}

impl Weights {
    /// PyTorch's default initialisation: every LSTM tensor uniform in ±1/√H, every linear
    /// tensor uniform in ±1/√fan_in; tensors drawn in [`Architecture::slots`] order.
    pub fn init(arch: &Architecture, rng: &mut impl Rng) -> Self {
        let mut w = Self::zeros(arch);
        for slot in arch.slots() {
            let b = slot.init_bound;
            let dst = w.module_mut(slot.module);
            for v in &mut dst[slot.offset..slot.offset + slot.len()] {
                *v = rng.random_range(-b..b);
            }
        }
        w
    }

    /// All zeros.
    pub fn zeros(arch: &Architecture) -> Self {
        Self {
            encoder: vec![0.0; arch.encoder.len],
            decoder: vec![0.0; arch.decoder.len],
            bridge: vec![0.0; arch.bridge_len],
        }
    }

    /// A module's vector.
    pub fn module(&self, m: Module) -> &[f32] {
        match m {
            Module::Encoder => &self.encoder,
            Module::Decoder => &self.decoder,
            Module::Bridge => &self.bridge,
        }
    }

    /// A module's vector, mutable.
    pub fn module_mut(&mut self, m: Module) -> &mut [f32] {
        match m {
            Module::Encoder => &mut self.encoder,
            Module::Decoder => &mut self.decoder,
            Module::Bridge => &mut self.bridge,
        }
    }

    /// The elements of one named tensor.
    pub fn slot(&self, slot: &TensorSlot) -> &[f32] {
        &self.module(slot.module)[slot.offset..slot.offset + slot.len()]
    }

    /// The three vectors in a fixed order (encoder, decoder, bridge).
    pub fn vectors(&self) -> [&[f32]; 3] {
        [&self.encoder, &self.decoder, &self.bridge]
    }

    /// The three vectors, mutable, in the order of [`Weights::vectors`].
    pub fn vectors_mut(&mut self) -> [&mut Vec<f32>; 3] {
        [&mut self.encoder, &mut self.decoder, &mut self.bridge]
    }
}
