//! The two custom candle ops that carry the network: the encoder LSTM stack over a whole
//! history and the decoder LSTM stack with its head, unrolled over the horizon. Each has a
//! hand-written forward and backward pass through time over contiguous `f32` buffers, so a
//! training step's candle graph has only a handful of nodes.
//!
//! Buffers are time-major (`[step, batch, ·]`) so that every step's block is contiguous. The
//! forward pass keeps the activated gates, cell states and `tanh` of the cell states for the
//! backward pass in the op itself (the op lives in the graph as long as its output). Weight
//! gradients are one large gemm per tensor over all steps; only the recurrence `dh_{t-1} =
//! dA_t · W_hh` is a per-step product.

use std::sync::{Mutex, PoisonError};

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use crate::kernels::{
    Mat, activate_gates, add_assign, add_col_sums, add_rows, cell_backward, cell_forward, gemm,
};
use crate::params::StackLayout;

fn msg(s: impl Into<String>) -> candle_core::Error {
    candle_core::Error::Msg(s.into())
}

/// The contiguous `f32` elements of an op argument.
fn contiguous<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    let all = s.as_slice::<f32>()?;
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&all[a..b]),
        None => Err(msg("custom LSTM op needs contiguous arguments")),
    }
}

/// The contiguous `f32` elements of a CPU tensor, copied.
fn tensor_vec(t: &Tensor) -> candle_core::Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

/// Sum of the two bias vectors of a layer.
fn bias_sum(p: &[f32], b_ih: usize, b_hh: usize, g: usize) -> Vec<f32> {
    p[b_ih..b_ih + g]
        .iter()
        .zip(&p[b_hh..b_hh + g])
        .map(|(a, b)| a + b)
        .collect()
}

/// What one layer's forward pass keeps for the backward pass.
#[derive(Debug)]
struct LayerTrace {
    /// Hidden states `[(steps + 1)·B, H]`; block 0 is the initial state.
    h: Vec<f32>,
    /// Cell states `[(steps + 1)·B, H]`; block 0 is the initial state.
    c: Vec<f32>,
    /// Activated gates `[steps·B, 4H]`.
    gates: Vec<f32>,
    /// `tanh` of the new cell states `[steps·B, H]`.
    tc: Vec<f32>,
}

impl LayerTrace {
    fn new(steps: usize, b: usize, h: usize) -> Self {
        Self {
            h: vec![0.0; (steps + 1) * b * h],
            c: vec![0.0; (steps + 1) * b * h],
            gates: vec![0.0; steps * b * 4 * h],
            tc: vec![0.0; steps * b * h],
        }
    }

    /// Activates step `s`'s pre-activations (already in `gates`) and updates the cell.
    fn step(&mut self, s: usize, b: usize, h: usize) {
        let g = 4 * h;
        let gates = &mut self.gates[s * b * g..(s + 1) * b * g];
        activate_gates(gates, h);
        let (c_prev, c_next) = self.c.split_at_mut((s + 1) * b * h);
        cell_forward(
            gates,
            &c_prev[s * b * h..],
            &mut c_next[..b * h],
            &mut self.tc[s * b * h..(s + 1) * b * h],
            &mut self.h[(s + 1) * b * h..(s + 2) * b * h],
            h,
        );
    }

    /// Backward of step `s`: `dh` total hidden gradient, `dc` cell gradient (updated in
    /// place), result into `da`'s block `s`.
    fn step_back(&self, s: usize, b: usize, h: usize, dh: &[f32], dc: &mut [f32], da: &mut [f32]) {
        let g = 4 * h;
        cell_backward(
            dh,
            dc,
            &self.gates[s * b * g..(s + 1) * b * g],
            &self.c[s * b * h..(s + 1) * b * h],
            &self.tc[s * b * h..(s + 1) * b * h],
            &mut da[s * b * g..(s + 1) * b * g],
            h,
        );
    }
}

/// Writes the weight and bias gradients of one layer into `dp`: `dW_ih = dAᵀ·input` over
/// `rows` rows, `dW_hh = dAᵀ·h_prev` over the rows from `first` on (`h_prev` pairs with them),
/// `db = Σ dA` (the same for both biases).
#[allow(clippy::too_many_arguments)]
fn layer_weight_grads(
    dp: &mut [f32],
    lo: &crate::params::LayerOffsets,
    g: usize,
    hd: usize,
    da: &[f32],
    rows: usize,
    input: &[f32],
    h_prev: &[f32],
    first: usize,
) {
    gemm(
        0.0,
        &mut dp[lo.w_ih..lo.w_ih + g * lo.input],
        Mat::rows_t(da, g),
        Mat::rows(input, lo.input),
        g,
        rows,
        lo.input,
    );
    if rows > first {
        gemm(
            0.0,
            &mut dp[lo.w_hh..lo.w_hh + g * hd],
            Mat::rows_t(&da[first * g..], g),
            Mat::rows(h_prev, hd),
            g,
            rows - first,
            hd,
        );
    }
    let mut db = vec![0.0; g];
    add_col_sums(&mut db, &da[..rows * g]);
    dp[lo.b_ih..lo.b_ih + g].copy_from_slice(&db);
    dp[lo.b_hh..lo.b_hh + g].copy_from_slice(&db);
}

// ---------------------------------------------------------------------------------------------
// Encoder

#[derive(Debug)]
struct EncoderTrace {
    b: usize,
    t: usize,
    /// Inputs, time-major `[T·B, I]`.
    x: Vec<f32>,
    layers: Vec<LayerTrace>,
}

/// The encoder stack as a custom op: `(x [B, T, I], params [len]) → [L, 2, B, H]`, the final
/// hidden and cell state of every layer, from zero initial states. No gradient flows to `x`.
#[derive(Debug)]
struct EncoderOp {
    layout: StackLayout,
    cache: Mutex<Option<EncoderTrace>>,
}

fn encoder_forward(
    layout: &StackLayout,
    x: Vec<f32>,
    b: usize,
    t: usize,
    p: &[f32],
) -> EncoderTrace {
    let hd = layout.hidden;
    let g = 4 * hd;
    let mut layers: Vec<LayerTrace> = Vec::with_capacity(layout.layers.len());
    for lo in &layout.layers {
        let input = match layers.last() {
            None => &x[..],
            Some(prev) => &prev.h[b * hd..],
        };
        let mut tr = LayerTrace::new(t, b, hd);
        // One product for the input projection of every step.
        gemm(
            0.0,
            &mut tr.gates,
            Mat::rows(input, lo.input),
            Mat::rows_t(&p[lo.w_ih..], lo.input),
            t * b,
            lo.input,
            g,
        );
        add_rows(&mut tr.gates, &bias_sum(p, lo.b_ih, lo.b_hh, g));
        for s in 0..t {
            // h_0 = 0: the first step has no recurrent term.
            if s > 0 {
                gemm(
                    1.0,
                    &mut tr.gates[s * b * g..(s + 1) * b * g],
                    Mat::rows(&tr.h[s * b * hd..], hd),
                    Mat::rows_t(&p[lo.w_hh..], hd),
                    b,
                    hd,
                    g,
                );
            }
            tr.step(s, b, hd);
        }
        layers.push(tr);
    }
    EncoderTrace { b, t, x, layers }
}

fn encoder_backward(layout: &StackLayout, tr: &EncoderTrace, p: &[f32], grad: &[f32]) -> Vec<f32> {
    let (b, t, hd) = (tr.b, tr.t, layout.hidden);
    let g = 4 * hd;
    let bh = b * hd;
    let mut dp = vec![0.0; layout.len];
    let mut da = vec![0.0; t * b * g];
    // Gradient reaching a layer's hidden outputs `[T·B, H]` from the layer above.
    let mut from_above: Option<Vec<f32>> = None;
    for (l, lo) in layout.layers.iter().enumerate().rev() {
        let lt = &tr.layers[l];
        let mut dh_rec = grad[2 * l * bh..(2 * l + 1) * bh].to_vec();
        let mut dc = grad[(2 * l + 1) * bh..(2 * l + 2) * bh].to_vec();
        let mut dh = vec![0.0; bh];
        for s in (0..t).rev() {
            dh.copy_from_slice(&dh_rec);
            if let Some(up) = &from_above {
                add_assign(&mut dh, &up[s * bh..(s + 1) * bh]);
            }
            lt.step_back(s, b, hd, &dh, &mut dc, &mut da);
            if s > 0 {
                gemm(
                    0.0,
                    &mut dh_rec,
                    Mat::rows(&da[s * b * g..], g),
                    Mat::rows(&p[lo.w_hh..], hd),
                    b,
                    g,
                    hd,
                );
            }
        }
        let input = if l == 0 {
            &tr.x[..]
        } else {
            &tr.layers[l - 1].h[bh..]
        };
        // Steps 1.. pair with h_1..h_{T-1}; step 0's h_0 is zero.
        layer_weight_grads(&mut dp, lo, g, hd, &da, t * b, input, &lt.h[bh..], b);
        from_above = (l > 0).then(|| {
            let mut d = vec![0.0; t * bh];
            gemm(
                0.0,
                &mut d,
                Mat::rows(&da, g),
                Mat::rows(&p[lo.w_ih..], lo.input),
                t * b,
                g,
                lo.input,
            );
            d
        });
    }
    dp
}

impl CustomOp2 for EncoderOp {
    fn name(&self) -> &'static str {
        "lstmed-encoder"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous(s1, l1)?;
        let p = contiguous(s2, l2)?;
        let &[b, t, i] = l1.dims() else {
            return Err(msg("encoder input must be [batch, steps, features]"));
        };
        let hd = self.layout.hidden;
        // Time-major copy of the input.
        let mut x_tm = vec![0.0; t * b * i];
        for bb in 0..b {
            for s in 0..t {
                x_tm[(s * b + bb) * i..(s * b + bb + 1) * i]
                    .copy_from_slice(&x[(bb * t + s) * i..(bb * t + s + 1) * i]);
            }
        }
        let tr = encoder_forward(&self.layout, x_tm, b, t, p);
        let nl = tr.layers.len();
        let mut out = Vec::with_capacity(nl * 2 * b * hd);
        for lt in &tr.layers {
            out.extend_from_slice(&lt.h[t * b * hd..]);
            out.extend_from_slice(&lt.c[t * b * hd..]);
        }
        *self.cache.lock().unwrap_or_else(PoisonError::into_inner) = Some(tr);
        Ok((CpuStorage::F32(out), Shape::from((nl, 2, b, hd))))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = tensor_vec(grad_res)?;
        let p = tensor_vec(params)?;
        let guard = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(tr) = guard.as_ref() else {
            return Err(msg("encoder backward without a forward pass"));
        };
        let dp = encoder_backward(&self.layout, tr, &p, &grad);
        Ok((
            None,
            Some(Tensor::from_vec(dp, self.layout.len, params.device())?),
        ))
    }
}

/// Runs the encoder stack of `layout` over `x` `[B, T, I]` with the flat parameter vector
/// `params` `[layout.len]` (f32, CPU). Returns `[L, 2, B, H]`: the final hidden (index 0) and
/// cell (index 1) state of every layer. Differentiable in `params` only.
pub fn lstm_encoder(
    x: &Tensor,
    params: &Tensor,
    layout: &StackLayout,
) -> candle_core::Result<Tensor> {
    let (_, _, i) = x.dims3()?;
    if i != layout.input() || params.dims1()? != layout.len || layout.layers.is_empty() {
        return Err(msg(format!(
            "encoder: input has {i} features and params {:?}, layout needs {} and [{}]",
            params.dims(),
            layout.input(),
            layout.len
        )));
    }
    x.contiguous()?.apply_op2(
        &params.contiguous()?,
        EncoderOp {
            layout: layout.clone(),
            cache: Mutex::new(None),
        },
    )
}

// ---------------------------------------------------------------------------------------------
// Decoder

/// The data side of a decoder call (not differentiated).
#[derive(Debug, Clone, Copy)]
pub struct DecoderInputs<'a> {
    /// First decoder input `[B, 2]`: the last observed (speed, error).
    pub first: &'a [f32],
    /// Known channels of the horizon `[B, P, k]`, appended to each step's input; `None` when
    /// the decoder's input is only its previous prediction.
    pub known: Option<&'a [f32]>,
    /// Per horizon step: feed the recorded previous target instead of the previous prediction
    /// (teacher forcing). Empty for none; entry 0 is ignored.
    pub forced: &'a [bool],
    /// Recorded targets `[B, P, 2]`, needed when any step is forced.
    pub targets: Option<&'a [f32]>,
}

#[derive(Debug)]
struct DecoderTrace {
    /// Inputs of the bottom layer `[P·B, in]`.
    u: Vec<f32>,
    layers: Vec<LayerTrace>,
}

/// The decoder stack and head as a custom op: `(init [L, 2, B, N], params [len]) → [B, P, 2]`.
#[derive(Debug)]
struct DecoderOp {
    layout: StackLayout,
    b: usize,
    horizon: usize,
    /// `[B, n_out]`.
    first: Vec<f32>,
    /// Time-major `[P, B, k]`, empty when unused.
    known: Vec<f32>,
    n_known: usize,
    forced: Vec<bool>,
    /// Time-major `[P, B, n_out]`, empty when no step is forced.
    targets: Vec<f32>,
    cache: Mutex<Option<DecoderTrace>>,
}

impl DecoderOp {
    fn n_out(&self) -> usize {
        self.layout.head.map_or(0, |h| h.2)
    }

    fn forced(&self, k: usize) -> bool {
        k > 0 && self.forced.get(k).copied().unwrap_or(false)
    }

    /// Forward pass; returns the trace and the time-major predictions `[P·B, n_out]`.
    // Layers are indexed: each step splits the layer list to read the one below.
    #[allow(clippy::needless_range_loop)]
    fn forward(&self, init: &[f32], p: &[f32]) -> candle_core::Result<(DecoderTrace, Vec<f32>)> {
        let (b, hz, hd) = (self.b, self.horizon, self.layout.hidden);
        let g = 4 * hd;
        let bh = b * hd;
        let no = self.n_out();
        let nin = self.layout.input();
        let Some((hw, hb, _)) = self.layout.head else {
            return Err(msg("decoder layout has no head"));
        };
        let mut layers: Vec<LayerTrace> = (0..self.layout.layers.len())
            .map(|_| LayerTrace::new(hz, b, hd))
            .collect();
        for (l, lt) in layers.iter_mut().enumerate() {
            lt.h[..bh].copy_from_slice(&init[2 * l * bh..(2 * l + 1) * bh]);
            lt.c[..bh].copy_from_slice(&init[(2 * l + 1) * bh..(2 * l + 2) * bh]);
        }
        let biases: Vec<Vec<f32>> = self
            .layout
            .layers
            .iter()
            .map(|lo| bias_sum(p, lo.b_ih, lo.b_hh, g))
            .collect();
        let mut u = vec![0.0; hz * b * nin];
        let mut y = vec![0.0; hz * b * no];
        for k in 0..hz {
            let prev: &[f32] = if k == 0 {
                &self.first
            } else if self.forced(k) {
                &self.targets[(k - 1) * b * no..k * b * no]
            } else {
                &y[(k - 1) * b * no..k * b * no]
            };
            let uk = &mut u[k * b * nin..(k + 1) * b * nin];
            for (bb, row) in uk.chunks_exact_mut(nin).enumerate() {
                row[..no].copy_from_slice(&prev[bb * no..(bb + 1) * no]);
                if self.n_known > 0 {
                    row[no..].copy_from_slice(
                        &self.known[(k * b + bb) * self.n_known..][..self.n_known],
                    );
                }
            }
            for l in 0..layers.len() {
                let lo = &self.layout.layers[l];
                let (below, here) = layers.split_at_mut(l);
                let lt = &mut here[0];
                let input = match below.last() {
                    None => &u[k * b * nin..],
                    Some(prev) => &prev.h[(k + 1) * bh..],
                };
                let pre = &mut lt.gates[k * b * g..(k + 1) * b * g];
                gemm(
                    0.0,
                    pre,
                    Mat::rows(input, lo.input),
                    Mat::rows_t(&p[lo.w_ih..], lo.input),
                    b,
                    lo.input,
                    g,
                );
                gemm(
                    1.0,
                    pre,
                    Mat::rows(&lt.h[k * bh..], hd),
                    Mat::rows_t(&p[lo.w_hh..], hd),
                    b,
                    hd,
                    g,
                );
                add_rows(pre, &biases[l]);
                lt.step(k, b, hd);
            }
            // Head on the top layer's new hidden state.
            let top = layers
                .last()
                .map_or(&[][..], |lt| &lt.h[(k + 1) * bh..(k + 2) * bh]);
            let yk = &mut y[k * b * no..(k + 1) * b * no];
            for (hrow, yrow) in top.chunks_exact(hd).zip(yk.chunks_exact_mut(no)) {
                for (o, yo) in yrow.iter_mut().enumerate() {
                    let w = &p[hw + o * hd..hw + (o + 1) * hd];
                    *yo = p[hb + o] + w.iter().zip(hrow).map(|(a, b)| a * b).sum::<f32>();
                }
            }
        }
        Ok((DecoderTrace { u, layers }, y))
    }

    fn backward(
        &self,
        tr: &DecoderTrace,
        p: &[f32],
        grad: &[f32],
    ) -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
        let (b, hz, hd) = (self.b, self.horizon, self.layout.hidden);
        let g = 4 * hd;
        let bh = b * hd;
        let no = self.n_out();
        let nin = self.layout.input();
        let nl = self.layout.layers.len();
        let Some((hw, hb, _)) = self.layout.head else {
            return Err(msg("decoder layout has no head"));
        };
        let mut dp = vec![0.0; self.layout.len];
        let mut dh_rec = vec![vec![0.0; bh]; nl];
        let mut dc = vec![vec![0.0; bh]; nl];
        let mut da: Vec<Vec<f32>> = (0..nl).map(|_| vec![0.0; hz * b * g]).collect();
        let mut dh = vec![0.0; bh];
        let mut d_in = vec![0.0; bh];
        let mut d_u = vec![0.0; b * nin];
        // W_ih of the bottom layer transposed, so that `dA · W_ih` (few columns) is a row of
        // contiguous dot products.
        let lo0 = &self.layout.layers[0];
        let g0 = &p[lo0.w_ih..lo0.w_ih + g * nin];
        let wih0_t: Vec<f32> = (0..nin)
            .flat_map(|c| (0..g).map(move |r| g0[r * nin + c]))
            .collect();
        // Gradient reaching step k's prediction through step k+1's input.
        let mut feedback = vec![0.0; b * no];
        for k in (0..hz).rev() {
            // dy_k = dL/dy_k (batch-major grad) + feedback.
            let mut dy = feedback.clone();
            for bb in 0..b {
                for o in 0..no {
                    dy[bb * no + o] += grad[(bb * hz + k) * no + o];
                }
            }
            let top = &tr.layers[nl - 1].h[(k + 1) * bh..(k + 2) * bh];
            d_in.fill(0.0);
            for ((dyr, hr), dr) in dy
                .chunks_exact(no)
                .zip(top.chunks_exact(hd))
                .zip(d_in.chunks_exact_mut(hd))
            {
                for (o, &dyo) in dyr.iter().enumerate() {
                    let w = &p[hw + o * hd..hw + (o + 1) * hd];
                    let dw = &mut dp[hw + o * hd..hw + (o + 1) * hd];
                    for j in 0..hd {
                        dr[j] += dyo * w[j];
                        dw[j] += dyo * hr[j];
                    }
                    dp[hb + o] += dyo;
                }
            }
            for l in (0..nl).rev() {
                let lo = &self.layout.layers[l];
                dh.copy_from_slice(&dh_rec[l]);
                add_assign(&mut dh, &d_in);
                tr.layers[l].step_back(k, b, hd, &dh, &mut dc[l], &mut da[l]);
                let dak = &da[l][k * b * g..(k + 1) * b * g];
                gemm(
                    0.0,
                    &mut dh_rec[l],
                    Mat::rows(dak, g),
                    Mat::rows(&p[lo.w_hh..], hd),
                    b,
                    g,
                    hd,
                );
                if l > 0 {
                    gemm(
                        0.0,
                        &mut d_in,
                        Mat::rows(dak, g),
                        Mat::rows(&p[lo.w_ih..], hd),
                        b,
                        g,
                        hd,
                    );
                } else {
                    feedback.fill(0.0);
                    if k > 0 && !self.forced(k) {
                        gemm(
                            0.0,
                            &mut d_u,
                            Mat::rows(dak, g),
                            Mat::rows_t(&wih0_t, g),
                            b,
                            g,
                            nin,
                        );
                        for (fr, dr) in feedback.chunks_exact_mut(no).zip(d_u.chunks_exact(nin)) {
                            fr.copy_from_slice(&dr[..no]);
                        }
                    }
                }
            }
        }
        for (l, lo) in self.layout.layers.iter().enumerate() {
            let input = if l == 0 {
                &tr.u[..]
            } else {
                &tr.layers[l - 1].h[bh..]
            };
            layer_weight_grads(
                &mut dp,
                lo,
                g,
                hd,
                &da[l],
                hz * b,
                input,
                &tr.layers[l].h,
                0,
            );
        }
        let mut d_init = Vec::with_capacity(nl * 2 * bh);
        for l in 0..nl {
            d_init.extend_from_slice(&dh_rec[l]);
            d_init.extend_from_slice(&dc[l]);
        }
        Ok((d_init, dp))
    }
}

impl CustomOp2 for DecoderOp {
    fn name(&self) -> &'static str {
        "lstmed-decoder"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let init = contiguous(s1, l1)?;
        let p = contiguous(s2, l2)?;
        let (tr, y) = self.forward(init, p)?;
        let (b, hz, no) = (self.b, self.horizon, self.n_out());
        let mut out = vec![0.0; b * hz * no];
        for k in 0..hz {
            for bb in 0..b {
                out[(bb * hz + k) * no..(bb * hz + k + 1) * no]
                    .copy_from_slice(&y[(k * b + bb) * no..(k * b + bb + 1) * no]);
            }
        }
        *self.cache.lock().unwrap_or_else(PoisonError::into_inner) = Some(tr);
        Ok((CpuStorage::F32(out), Shape::from((b, hz, no))))
    }

    fn bwd(
        &self,
        init: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = tensor_vec(grad_res)?;
        let p = tensor_vec(params)?;
        let guard = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(tr) = guard.as_ref() else {
            return Err(msg("decoder backward without a forward pass"));
        };
        let (d_init, dp) = self.backward(tr, &p, &grad)?;
        Ok((
            Some(Tensor::from_vec(d_init, init.shape(), init.device())?),
            Some(Tensor::from_vec(dp, self.layout.len, params.device())?),
        ))
    }
}

/// Time-major copy `[P, B, k]` of a batch-major `[B, P, k]` array.
fn to_time_major(a: &[f32], b: usize, p: usize, k: usize) -> Vec<f32> {
    let mut out = vec![0.0; a.len()];
    for bb in 0..b {
        for s in 0..p {
            out[(s * b + bb) * k..(s * b + bb + 1) * k]
                .copy_from_slice(&a[(bb * p + s) * k..(bb * p + s + 1) * k]);
        }
    }
    out
}

/// Runs the decoder stack and head of `layout` (which must have a head) over `horizon` steps
/// from the initial states `init` `[L, 2, B, N]` with the flat parameters `params`. Step `k`'s
/// bottom-layer input is the previous prediction (step 0: `inputs.first`; a forced step: the
/// recorded previous target), followed by that step's known channels when given. Returns the
/// predictions `[B, horizon, outputs]`. Differentiable in `init` and `params`.
pub fn lstm_decoder(
    init: &Tensor,
    params: &Tensor,
    layout: &StackLayout,
    horizon: usize,
    inputs: &DecoderInputs<'_>,
) -> candle_core::Result<Tensor> {
    let (nl, two, b, hd) = init.dims4()?;
    let Some((_, _, no)) = layout.head else {
        return Err(msg("decoder layout has no head"));
    };
    let n_known = layout.input().saturating_sub(no);
    let bad = nl != layout.layers.len()
        || two != 2
        || hd != layout.hidden
        || params.dims1()? != layout.len
        || inputs.first.len() != b * no
        || inputs.known.map_or(0, <[f32]>::len) != b * horizon * n_known
        || (inputs.forced.iter().any(|&f| f)
            && inputs.targets.map_or(0, <[f32]>::len) != b * horizon * no);
    if bad || horizon == 0 {
        return Err(msg(format!(
            "decoder: inconsistent shapes (init {:?}, params {:?}, layout input {}, hidden {}, \
             {} layers, len {})",
            init.dims(),
            params.dims(),
            layout.input(),
            layout.hidden,
            layout.layers.len(),
            layout.len
        )));
    }
    let forced = inputs.forced.to_vec();
    let targets = match inputs.targets {
        Some(t) if forced.iter().any(|&f| f) => to_time_major(t, b, horizon, no),
        _ => Vec::new(),
    };
    let op = DecoderOp {
        layout: layout.clone(),
        b,
        horizon,
        first: inputs.first.to_vec(),
        known: inputs
            .known
            .map(|k| to_time_major(k, b, horizon, n_known))
            .unwrap_or_default(),
        n_known,
        forced,
        targets,
        cache: Mutex::new(None),
    };
    init.contiguous()?.apply_op2(&params.contiguous()?, op)
}
