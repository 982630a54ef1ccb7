//! The optimiser: AdamW with PyTorch's update formula, and global gradient-norm clipping.

use crate::params::{Architecture, Weights};

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

/// AdamW with decoupled weight decay, PyTorch's formula: `θ ← θ(1 − lr·λ)`, then the Adam
/// step with bias-corrected moments. Its state (step and moments) is what a checkpoint saves.
#[derive(Debug, Clone)]
pub(crate) struct AdamW {
    pub step: u64,
    pub m: Weights,
    pub v: Weights,
    pub weight_decay: f64,
}

impl AdamW {
    pub fn new(arch: &Architecture, weight_decay: f64) -> Self {
        Self {
            step: 0,
            m: Weights::zeros(arch),
            v: Weights::zeros(arch),
            weight_decay,
        }
    }

    pub fn update(&mut self, w: &mut Weights, g: &Weights, lr: f64) {
        self.step += 1;
        let t = i32::try_from(self.step).unwrap_or(i32::MAX);
        let bc1 = 1.0 - BETA1.powi(t);
        let bc2 = 1.0 - BETA2.powi(t);
        let decay = (1.0 - lr * self.weight_decay) as f32;
        let step = (lr / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        let (b1, b2, eps) = (BETA1 as f32, BETA2 as f32, EPS as f32);
        for (((p, g), m), v) in w
            .vectors_mut()
            .into_iter()
            .zip(g.vectors())
            .zip(self.m.vectors_mut())
            .zip(self.v.vectors_mut())
        {
            for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p = *p * decay - step * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
            }
        }
    }
}

/// Scales `g` so that its global L2 norm is at most `max` (PyTorch's `clip_grad_norm_`).
/// Returns the norm before clipping.
pub(crate) fn clip(g: &mut Weights, max: Option<f64>) -> f64 {
    let norm = g
        .vectors()
        .iter()
        .flat_map(|v| v.iter())
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt();
    if let Some(max) = max
        && norm > max
    {
        let s = (max / (norm + 1e-6)) as f32;
        for v in g.vectors_mut() {
            v.iter_mut().for_each(|x| *x *= s);
        }
    }
    norm
}
