//! Plain-Rust inference: the same network and weights as the candle graph, one window at a
//! time, with no graph and no allocation per step beyond a few small vectors.
//!
//! Each layer's `[W_ih | W_hh]` is stored transposed in panels of [`PANEL`] gate columns, so a
//! step is one pass over contiguous memory with [`PANEL`] accumulators that stay in registers.

use crate::kernels::{activate_gates, cell_forward};
use crate::params::{Architecture, StackLayout, Weights};

/// Gate columns per panel.
const PANEL: usize = 16;

/// One LSTM layer rearranged for matrix–vector products.
#[derive(Debug, Clone)]
struct Layer {
    input: usize,
    hidden: usize,
    /// `[panels][input + hidden][PANEL]`, zero-padded past 4H columns.
    panels: Vec<f32>,
    /// `b_ih + b_hh`, zero-padded to whole panels.
    bias: Vec<f32>,
}

impl Layer {
    fn stack(layout: &StackLayout, p: &[f32]) -> Vec<Self> {
        let h = layout.hidden;
        let g = 4 * h;
        let n_panels = g.div_ceil(PANEL);
        layout
            .layers
            .iter()
            .map(|lo| {
                let k = lo.input + h;
                let mut panels = vec![0.0; n_panels * k * PANEL];
                let mut bias = vec![0.0; n_panels * PANEL];
                for j in 0..g {
                    let (pn, i) = (j / PANEL, j % PANEL);
                    for c in 0..lo.input {
                        panels[(pn * k + c) * PANEL + i] = p[lo.w_ih + j * lo.input + c];
                    }
                    for c in 0..h {
                        panels[(pn * k + lo.input + c) * PANEL + i] = p[lo.w_hh + j * h + c];
                    }
                    bias[j] = p[lo.b_ih + j] + p[lo.b_hh + j];
                }
                Self {
                    input: lo.input,
                    hidden: h,
                    panels,
                    bias,
                }
            })
            .collect()
    }

    /// One step: `v = [input, h_prev]` in, pre-activations into `pre` (padded length).
    fn gates(&self, v: &[f32], pre: &mut [f32]) {
        panel_gates(&self.panels, &self.bias, self.input + self.hidden, v, pre);
    }
}

/// [`Layer::gates`] on the layer's `panels` and `bias` (`k` inputs a step), compiled per target
/// like [`crate::kernels`] (plain `*` and `+`: the same operations on every path).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
fn panel_gates(panels: &[f32], bias: &[f32], k: usize, v: &[f32], pre: &mut [f32]) {
    for ((panel, out), b) in panels
        .chunks_exact(k * PANEL)
        .zip(pre.chunks_exact_mut(PANEL))
        .zip(bias.chunks_exact(PANEL))
    {
        let mut acc = [0.0f32; PANEL];
        acc.copy_from_slice(b);
        for (&vk, w) in v.iter().zip(panel.chunks_exact(PANEL)) {
            for i in 0..PANEL {
                acc[i] += vk * w[i];
            }
        }
        out.copy_from_slice(&acc);
    }
}

/// Per-layer running state and scratch.
#[derive(Debug)]
struct State {
    /// `[input, h]` of the next step.
    v: Vec<f32>,
    c: Vec<f32>,
    pre: Vec<f32>,
    c_new: Vec<f32>,
    tc: Vec<f32>,
    h_new: Vec<f32>,
}

impl State {
    fn new(l: &Layer) -> Self {
        let h = l.hidden;
        Self {
            v: vec![0.0; l.input + h],
            c: vec![0.0; h],
            pre: vec![0.0; l.bias.len()],
            c_new: vec![0.0; h],
            tc: vec![0.0; h],
            h_new: vec![0.0; h],
        }
    }

    /// Runs one step of `l` on the input already in `v[..input]`; the new hidden state is in
    /// `h_new` and in `v[input..]`.
    fn step(&mut self, l: &Layer) {
        let h = l.hidden;
        l.gates(&self.v, &mut self.pre);
        let g = &mut self.pre[..4 * h];
        activate_gates(g, h);
        cell_forward(
            g,
            &self.c,
            &mut self.c_new,
            &mut self.tc,
            &mut self.h_new,
            h,
        );
        std::mem::swap(&mut self.c, &mut self.c_new);
        self.v[l.input..].copy_from_slice(&self.h_new);
    }
}

/// The network rearranged for plain-Rust inference.
#[derive(Debug, Clone)]
pub(crate) struct PlainNet {
    enc: Vec<Layer>,
    dec: Vec<Layer>,
    /// Per layer `(W_h, b_h, W_c, b_c)`.
    bridge: Vec<[Vec<f32>; 4]>,
    head_w: Vec<f32>,
    head_b: Vec<f32>,
    history: usize,
    horizon: usize,
    n_e: usize,
    n_d: usize,
}

impl PlainNet {
    pub(crate) fn new(arch: &Architecture, w: &Weights) -> Self {
        let (ne, nd) = (arch.n_e(), arch.n_d());
        let (hw, hb, no) = arch.decoder.head.unwrap_or((0, 0, 0));
        let bridge = arch
            .bridge
            .iter()
            .map(|b| {
                let p = &w.bridge;
                [
                    p[b.w_h..b.w_h + nd * ne].to_vec(),
                    p[b.b_h..b.b_h + nd].to_vec(),
                    p[b.w_c..b.w_c + nd * ne].to_vec(),
                    p[b.b_c..b.b_c + nd].to_vec(),
                ]
            })
            .collect();
        Self {
            enc: Layer::stack(&arch.encoder, &w.encoder),
            dec: Layer::stack(&arch.decoder, &w.decoder),
            bridge,
            head_w: w.decoder[hw..hw + no * nd].to_vec(),
            head_b: w.decoder[hb..hb + no].to_vec(),
            history: arch.history,
            horizon: arch.horizon,
            n_e: ne,
            n_d: nd,
        }
    }

    /// Forecast of one window in scaled units: `x` `[history, inputs]`, `known` `[horizon, k]`
    /// (empty when the decoder takes none), `first` the last observed (speed, error); writes
    /// `[horizon, 2]` into `out`.
    #[inline]
    pub(crate) fn forecast(&self, x: &[f32], known: &[f32], first: [f32; 2], out: &mut [f32]) {
        self.forecast_into(x, known, first, out, None);
    }

    /// Top decoder layer's hidden state width.
    pub(crate) fn n_d(&self) -> usize {
        self.n_d
    }

    /// [`PlainNet::forecast`], also writing the top decoder layer's hidden state of every
    /// horizon step into `hidden` (`[horizon, n_d]`) when given: the features of the
    /// probabilistic heads (`crate::prob`).
    #[inline(always)]
    pub(crate) fn forecast_into(
        &self,
        x: &[f32],
        known: &[f32],
        first: [f32; 2],
        out: &mut [f32],
        mut hidden: Option<&mut [f32]>,
    ) {
        let mut enc: Vec<State> = self.enc.iter().map(State::new).collect();
        for xt in x.chunks_exact(x.len() / self.history.max(1)) {
            for l in 0..self.enc.len() {
                let (below, here) = enc.split_at_mut(l);
                let st = &mut here[0];
                let layer = &self.enc[l];
                match below.last() {
                    None => st.v[..layer.input].copy_from_slice(xt),
                    Some(prev) => st.v[..layer.input].copy_from_slice(&prev.h_new),
                }
                st.step(layer);
            }
        }
        let mut dec: Vec<State> = self.dec.iter().map(State::new).collect();
        for (l, (st, es)) in dec.iter_mut().zip(&enc).enumerate() {
            let input = self.dec[l].input;
            let (h_e, c_e) = (&es.v[self.enc[l].input..], &es.c);
            match self.bridge.get(l) {
                None => {
                    st.v[input..].copy_from_slice(h_e);
                    st.c.copy_from_slice(c_e);
                }
                Some([wh, bh, wc, bc]) => {
                    for j in 0..self.n_d {
                        let row = j * self.n_e..(j + 1) * self.n_e;
                        st.v[input + j] = bh[j]
                            + wh[row.clone()]
                                .iter()
                                .zip(h_e)
                                .map(|(a, b)| a * b)
                                .sum::<f32>();
                        st.c[j] = bc[j] + wc[row].iter().zip(c_e).map(|(a, b)| a * b).sum::<f32>();
                    }
                }
            }
        }
        let no = self.head_b.len();
        let n_known = self.dec.first().map_or(0, |l| l.input) - no;
        let mut prev = first;
        for k in 0..self.horizon {
            for l in 0..self.dec.len() {
                let (below, here) = dec.split_at_mut(l);
                let st = &mut here[0];
                let layer = &self.dec[l];
                match below.last() {
                    None => {
                        st.v[..no].copy_from_slice(&prev[..no]);
                        st.v[no..layer.input]
                            .copy_from_slice(&known[k * n_known..(k + 1) * n_known]);
                    }
                    Some(p) => st.v[..layer.input].copy_from_slice(&p.h_new),
                }
                st.step(layer);
            }
            let top = dec.last().map_or(&[][..], |s| &s.h_new[..]);
            if let Some(hd) = hidden.as_deref_mut() {
                hd[k * self.n_d..(k + 1) * self.n_d].copy_from_slice(top);
            }
            let yk = &mut out[k * no..(k + 1) * no];
            for (o, y) in yk.iter_mut().enumerate() {
                let w = &self.head_w[o * self.n_d..(o + 1) * self.n_d];
                *y = self.head_b[o] + w.iter().zip(top).map(|(a, b)| a * b).sum::<f32>();
            }
            prev = [yk[0], yk[1]];
        }
    }
}
