//! The custom LSTM ops against finite differences and against the same network composed
//! from candle-nn's `LSTM` and plain candle ops: outputs and every gradient.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarBuilder;
use candle_nn::rnn::{LSTM, LSTMConfig, LSTMState, RNN};
use lstmed::internals::ops::{DecoderInputs, lstm_decoder, lstm_encoder};
use lstmed::params::StackLayout;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

fn rand_vec(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// `Σ w ⊙ out` in f64, the scalar the gradients are taken of.
fn weighted_sum(out: &Tensor, w: &[f32]) -> f64 {
    let o = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    o.iter()
        .zip(w)
        .map(|(a, b)| f64::from(*a) * f64::from(*b))
        .sum()
}

fn loss_tensor(out: &Tensor, w: &[f32]) -> Tensor {
    let wt = Tensor::from_slice(w, out.shape(), out.device()).unwrap();
    (out * wt).unwrap().sum_all().unwrap()
}

/// Central finite difference of `f` at every element of `p`.
fn finite_diff(p: &[f32], eps: f32, f: impl Fn(&[f32]) -> f64) -> Vec<f64> {
    let mut q = p.to_vec();
    (0..p.len())
        .map(|i| {
            q[i] = p[i] + eps;
            let up = f(&q);
            q[i] = p[i] - eps;
            let dn = f(&q);
            q[i] = p[i];
            (up - dn) / (2.0 * f64::from(eps))
        })
        .collect()
}

/// Asserts |a − b| ≤ abs + rel·|b| element-wise.
fn assert_close(what: &str, a: &[f32], b: &[f64], abs: f64, rel: f64) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let mut worst = 0.0f64;
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        let d = (f64::from(x) - y).abs();
        assert!(
            d <= abs + rel * y.abs(),
            "{what}[{i}]: {x} vs {y} (diff {d})"
        );
        worst = worst.max(d);
    }
    assert!(worst.is_finite());
}

fn grad_of(loss: &Tensor, v: &Var) -> Vec<f32> {
    let g = loss.backward().unwrap();
    g.get(v.as_tensor())
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
}

/// candle-nn reference of the encoder stack: final (h, c) per layer as `[L, 2, B, H]`.
fn reference_encoder(x: &Tensor, p: &Tensor, layout: &StackLayout) -> Tensor {
    let g = 4 * layout.hidden;
    let mut input = x.clone();
    let mut finals = Vec::new();
    for (k, lo) in layout.layers.iter().enumerate() {
        let lstm = reference_layer(p, layout, k, lo, g);
        let states = lstm.seq(&input).unwrap();
        let last = states.last().unwrap();
        finals.push(Tensor::stack(&[last.h(), last.c()], 0).unwrap());
        input = lstm.states_to_tensor(&states).unwrap();
    }
    Tensor::stack(&finals, 0).unwrap()
}

fn reference_layer(
    p: &Tensor,
    layout: &StackLayout,
    k: usize,
    lo: &lstmed::params::LayerOffsets,
    g: usize,
) -> LSTM {
    let h = layout.hidden;
    let mut m = HashMap::new();
    let piece = |off: usize, shape: &[usize]| {
        let n: usize = shape.iter().product();
        p.narrow(0, off, n).unwrap().reshape(shape).unwrap()
    };
    m.insert(format!("weight_ih_l{k}"), piece(lo.w_ih, &[g, lo.input]));
    m.insert(format!("weight_hh_l{k}"), piece(lo.w_hh, &[g, h]));
    m.insert(format!("bias_ih_l{k}"), piece(lo.b_ih, &[g]));
    m.insert(format!("bias_hh_l{k}"), piece(lo.b_hh, &[g]));
    let vb = VarBuilder::from_tensors(m, DType::F32, &Device::Cpu);
    let cfg = LSTMConfig {
        layer_idx: k,
        ..LSTMConfig::default()
    };
    LSTM::new(lo.input, h, cfg, vb).unwrap()
}

/// candle-nn reference of the decoder: iterative unroll with the head, `[B, P, 2]`.
#[allow(clippy::too_many_arguments)]
fn reference_decoder(
    init: &Tensor,
    p: &Tensor,
    layout: &StackLayout,
    horizon: usize,
    first: &Tensor,
    known: Option<&Tensor>,
    forced: &[bool],
    targets: Option<&Tensor>,
) -> Tensor {
    let g = 4 * layout.hidden;
    let h = layout.hidden;
    let (hw, hb, no) = layout.head.unwrap();
    let w_head = p.narrow(0, hw, no * h).unwrap().reshape((no, h)).unwrap();
    let b_head = p.narrow(0, hb, no).unwrap();
    let lstms: Vec<LSTM> = layout
        .layers
        .iter()
        .enumerate()
        .map(|(k, lo)| reference_layer(p, layout, k, lo, g))
        .collect();
    let mut states: Vec<LSTMState> = (0..lstms.len())
        .map(|l| {
            LSTMState::new(
                init.get(l).unwrap().get(0).unwrap(),
                init.get(l).unwrap().get(1).unwrap(),
            )
        })
        .collect();
    let mut prev = first.clone();
    let mut outs = Vec::new();
    for k in 0..horizon {
        if k > 0 && forced.get(k).copied().unwrap_or(false) {
            prev = targets
                .unwrap()
                .narrow(1, k - 1, 1)
                .unwrap()
                .squeeze(1)
                .unwrap();
        }
        let mut u = match known {
            Some(kn) => Tensor::cat(
                &[&prev, &kn.narrow(1, k, 1).unwrap().squeeze(1).unwrap()],
                1,
            )
            .unwrap(),
            None => prev.clone(),
        };
        for (l, lstm) in lstms.iter().enumerate() {
            states[l] = lstm.step(&u, &states[l]).unwrap();
            u = states[l].h().clone();
        }
        let y = u
            .matmul(&w_head.t().unwrap())
            .unwrap()
            .broadcast_add(&b_head)
            .unwrap();
        outs.push(y.clone());
        prev = y;
    }
    Tensor::stack(&outs, 1).unwrap()
}

struct EncCase {
    layout: StackLayout,
    x: Tensor,
    p: Vec<f32>,
    w: Vec<f32>,
}

fn enc_case(seed: u64, b: usize, t: usize, h: usize, layers: usize) -> EncCase {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let layout = StackLayout::new(6, h, layers, None);
    let x = rand_vec(&mut rng, b * t * 6, 1.0);
    let p = rand_vec(&mut rng, layout.len, 0.6);
    let w = rand_vec(&mut rng, layers * 2 * b * h, 1.0);
    let x = Tensor::from_vec(x, (b, t, 6), &Device::Cpu).unwrap();
    EncCase { layout, x, p, w }
}

#[test]
fn encoder_gradient_matches_finite_differences() {
    for layers in [1, 2] {
        let c = enc_case(1 + layers as u64, 3, 5, 4, layers);
        let var = Var::from_slice(&c.p, c.layout.len, &Device::Cpu).unwrap();
        let out = lstm_encoder(&c.x, var.as_tensor(), &c.layout).unwrap();
        let grad = grad_of(&loss_tensor(&out, &c.w), &var);
        let fd = finite_diff(&c.p, 4e-3, |q| {
            let pt = Tensor::from_slice(q, q.len(), &Device::Cpu).unwrap();
            weighted_sum(&lstm_encoder(&c.x, &pt, &c.layout).unwrap(), &c.w)
        });
        assert_close(
            "encoder dparams vs finite differences",
            &grad,
            &fd,
            2e-3,
            1e-2,
        );
    }
}

#[test]
fn encoder_matches_candle_nn_lstm() {
    // Small sizes take the plain-loop product, sizes above 5 the blocked one.
    for (layers, b, h) in [(1, 4, 5), (2, 4, 5), (3, 4, 5), (1, 7, 8), (2, 9, 16)] {
        let c = enc_case(10 + layers as u64, b, 7, h, layers);
        let var = Var::from_slice(&c.p, c.layout.len, &Device::Cpu).unwrap();
        let out = lstm_encoder(&c.x, var.as_tensor(), &c.layout).unwrap();
        let reference = reference_encoder(&c.x, var.as_tensor(), &c.layout);
        assert_eq!(out.dims(), reference.dims());
        let ov = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let rv: Vec<f64> = reference
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        assert_close("encoder output vs candle-nn", &ov, &rv, 2e-6, 1e-5);
        let g_op = grad_of(&loss_tensor(&out, &c.w), &var);
        let g_ref: Vec<f64> = grad_of(&loss_tensor(&reference, &c.w), &var)
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        assert_close("encoder dparams vs candle-nn", &g_op, &g_ref, 1e-5, 1e-4);
    }
}

struct DecCase {
    layout: StackLayout,
    b: usize,
    horizon: usize,
    init: Vec<f32>,
    p: Vec<f32>,
    first: Vec<f32>,
    known: Option<Vec<f32>>,
    targets: Vec<f32>,
    w: Vec<f32>,
}

fn dec_case(seed: u64, known: bool, layers: usize) -> DecCase {
    dec_case_sized(seed, known, layers, 3, 5)
}

fn dec_case_sized(seed: u64, known: bool, layers: usize, b: usize, h: usize) -> DecCase {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let horizon = 4;
    let nin = if known { 4 } else { 2 };
    let layout = StackLayout::new(nin, h, layers, Some(2));
    DecCase {
        init: rand_vec(&mut rng, layers * 2 * b * h, 0.8),
        p: rand_vec(&mut rng, layout.len, 0.5),
        first: rand_vec(&mut rng, b * 2, 1.0),
        known: known.then(|| rand_vec(&mut rng, b * horizon * 2, 1.0)),
        targets: rand_vec(&mut rng, b * horizon * 2, 1.0),
        w: rand_vec(&mut rng, b * horizon * 2, 1.0),
        layout,
        b,
        horizon,
    }
}

fn run_decoder(c: &DecCase, init: &Tensor, p: &Tensor, forced: &[bool]) -> Tensor {
    let inputs = DecoderInputs {
        first: &c.first,
        known: c.known.as_deref(),
        forced,
        targets: Some(&c.targets),
    };
    lstm_decoder(init, p, &c.layout, c.horizon, &inputs).unwrap()
}

const FORCINGS: [&[bool]; 2] = [&[], &[false, true, false, true]];

#[test]
fn decoder_gradient_matches_finite_differences() {
    for (known, layers) in [(false, 1), (true, 1), (true, 2)] {
        for forced in FORCINGS {
            let c = dec_case(20 + layers as u64, known, layers);
            let dev = Device::Cpu;
            let ishape = (layers, 2, c.b, c.layout.hidden);
            let vi = Var::from_slice(&c.init, ishape, &dev).unwrap();
            let vp = Var::from_slice(&c.p, c.layout.len, &dev).unwrap();
            let out = run_decoder(&c, vi.as_tensor(), vp.as_tensor(), forced);
            let grads = loss_tensor(&out, &c.w).backward().unwrap();
            let flat = |v: &Var| {
                grads
                    .get(v.as_tensor())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap()
            };
            let it = Tensor::from_slice(&c.init, ishape, &dev).unwrap();
            let fd_p = finite_diff(&c.p, 4e-3, |q| {
                let pt = Tensor::from_slice(q, q.len(), &dev).unwrap();
                weighted_sum(&run_decoder(&c, &it, &pt, forced), &c.w)
            });
            assert_close(
                "decoder dparams vs finite differences",
                &flat(&vp),
                &fd_p,
                2e-3,
                1e-2,
            );
            let pt = Tensor::from_slice(&c.p, c.p.len(), &dev).unwrap();
            let fd_i = finite_diff(&c.init, 4e-3, |q| {
                let i2 = Tensor::from_slice(q, ishape, &dev).unwrap();
                weighted_sum(&run_decoder(&c, &i2, &pt, forced), &c.w)
            });
            assert_close(
                "decoder dinit vs finite differences",
                &flat(&vi),
                &fd_i,
                2e-3,
                1e-2,
            );
        }
    }
}

#[test]
fn decoder_matches_candle_nn_composition() {
    for (known, layers, b, h) in [
        (false, 1, 3, 5),
        (true, 1, 3, 5),
        (false, 2, 3, 5),
        (true, 3, 3, 5),
        (true, 1, 7, 8),
        (false, 2, 9, 12),
    ] {
        for forced in FORCINGS {
            let c = dec_case_sized(40 + layers as u64, known, layers, b, h);
            let dev = Device::Cpu;
            let ishape = (layers, 2, c.b, c.layout.hidden);
            let vi = Var::from_slice(&c.init, ishape, &dev).unwrap();
            let vp = Var::from_slice(&c.p, c.layout.len, &dev).unwrap();
            let out = run_decoder(&c, vi.as_tensor(), vp.as_tensor(), forced);
            let first = Tensor::from_slice(&c.first, (c.b, 2), &dev).unwrap();
            let known_t = c
                .known
                .as_ref()
                .map(|k| Tensor::from_slice(k, (c.b, c.horizon, 2), &dev).unwrap());
            let targets = Tensor::from_slice(&c.targets, (c.b, c.horizon, 2), &dev).unwrap();
            let reference = reference_decoder(
                vi.as_tensor(),
                vp.as_tensor(),
                &c.layout,
                c.horizon,
                &first,
                known_t.as_ref(),
                forced,
                Some(&targets),
            );
            assert_eq!(out.dims(), reference.dims());
            let to64 = |t: &Tensor| -> Vec<f64> {
                t.flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap()
                    .iter()
                    .map(|&v| f64::from(v))
                    .collect()
            };
            let ov = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            assert_close(
                "decoder output vs candle-nn",
                &ov,
                &to64(&reference),
                2e-6,
                1e-5,
            );
            let g_op = loss_tensor(&out, &c.w).backward().unwrap();
            let g_ref = loss_tensor(&reference, &c.w).backward().unwrap();
            for v in [&vi, &vp] {
                let a = g_op
                    .get(v.as_tensor())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap();
                let r = to64(g_ref.get(v.as_tensor()).unwrap());
                assert_close("decoder gradient vs candle-nn", &a, &r, 1e-5, 1e-4);
            }
        }
    }
}

#[test]
fn fast_tanh_and_sigmoid_are_accurate() {
    let mut worst_t = 0.0f64;
    let mut worst_s = 0.0f64;
    for i in -200_000..=200_000 {
        let x = i as f32 * 1e-4;
        let t = f64::from(lstmed::internals::kernels::tanh(x));
        let s = f64::from(lstmed::internals::kernels::sigmoid(x));
        worst_t = worst_t.max((t - f64::from(x).tanh()).abs());
        worst_s = worst_s.max((s - 1.0 / (1.0 + (-f64::from(x)).exp())).abs());
    }
    assert!(worst_t < 1e-6, "tanh error {worst_t}");
    assert!(worst_s < 1e-6, "sigmoid error {worst_s}");
    // Saturation far out, and odd symmetry.
    assert!((f64::from(lstmed::internals::kernels::tanh(50.0)) - 1.0).abs() < 1e-6);
    assert_eq!(
        lstmed::internals::kernels::tanh(-0.3),
        -lstmed::internals::kernels::tanh(0.3)
    );
}

#[test]
fn gemm_matches_naive_product_for_every_layout() {
    use lstmed::internals::kernels::{Mat, gemm};
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    for (m, k, n) in [
        (1, 3, 2),
        (7, 6, 9),
        (64, 64, 256),
        (13, 2, 40),
        (40, 300, 4),
    ] {
        let a = rand_vec(&mut rng, m * k, 1.0);
        let b = rand_vec(&mut rng, k * n, 1.0);
        let c0 = rand_vec(&mut rng, m * n, 1.0);
        for (at, bt) in [(false, false), (true, false), (false, true), (true, true)] {
            // `at`: A stored transposed ([k, m] row-major), likewise B.
            let am = if at {
                Mat::rows_t(&a, m)
            } else {
                Mat::rows(&a, k)
            };
            let bm = if bt {
                Mat::rows_t(&b, k)
            } else {
                Mat::rows(&b, n)
            };
            for beta in [0.0f32, 1.0] {
                let mut c = c0.clone();
                gemm(beta, &mut c, am, bm, m, k, n);
                for i in 0..m {
                    for j in 0..n {
                        let want: f64 = f64::from(beta * c0[i * n + j])
                            + (0..k)
                                .map(|p| {
                                    let av = if at { a[p * m + i] } else { a[i * k + p] };
                                    let bv = if bt { b[j * k + p] } else { b[p * n + j] };
                                    f64::from(av) * f64::from(bv)
                                })
                                .sum::<f64>();
                        let got = f64::from(c[i * n + j]);
                        assert!(
                            (got - want).abs() < 1e-4 * (1.0 + want.abs()),
                            "{m}x{k}x{n} {at} {bt} {beta}"
                        );
                    }
                }
            }
        }
    }
}
