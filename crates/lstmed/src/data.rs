//! Training windows checked against a configuration and cropped to its history.

use rand::{Rng, RngCore};
use traces::learn::{F_A, F_ERR, F_V, N_KNOWN, N_OUTPUTS, WindowSet, WindowSpec};

use crate::graph::Batch;
use crate::{LstmedConfig, LstmedError, Result};

/// `None` when windows of `data` feed a model of `model` the features it was trained on (the
/// same acceleration input, SPaT cap and distance cap); otherwise what differs, windows' side
/// first, for an error message.
pub(crate) fn feature_mismatch(data: &WindowSpec, model: &WindowSpec) -> Option<String> {
    let key = |s: &WindowSpec| {
        (
            s.accel,
            s.spat_cap_s.map(f64::to_bits),
            s.d_tl_cap_m.to_bits(),
        )
    };
    (key(data) != key(model)).then(|| {
        format!(
            "acceleration {} / {}, SPaT cap {:?} / {:?} s, distance cap {} / {} m",
            data.accel.name(),
            model.accel.name(),
            data.spat_cap_s,
            model.spat_cap_s,
            data.d_tl_cap_m,
            model.d_tl_cap_m
        )
    })
}

/// Windows in the layout the model needs: history cropped to the configuration's.
#[derive(Debug, Clone)]
pub(crate) struct Windows {
    pub n: usize,
    pub history: usize,
    pub horizon: usize,
    /// `[n, history, spec.n_inputs()]`.
    pub x: Vec<f32>,
    /// `[n, horizon, 2]`.
    pub y: Vec<f32>,
    /// `[n, horizon, 2]`.
    pub known: Vec<f32>,
    /// Run index of each window.
    pub runs: Vec<usize>,
    /// Geometry, with the cropped history.
    pub spec: WindowSpec,
}

impl Windows {
    /// Checks `set` against `cfg` (same horizon, history at least the configuration's,
    /// consistent array lengths, finite values) and keeps the newest `cfg.history` samples of
    /// each window's history, so the targets stay the same.
    pub fn from_set(set: &WindowSet, cfg: &LstmedConfig) -> Result<Self> {
        let n = set.len();
        let (h_set, hz) = (set.spec.history, set.spec.horizon);
        let ni = set.spec.n_inputs();
        if hz != cfg.horizon() {
            return Err(LstmedError::WindowMismatch {
                what: "horizon",
                expected: cfg.horizon(),
                found: hz,
            });
        }
        if h_set < cfg.history() {
            return Err(LstmedError::WindowMismatch {
                what: "history (at least)",
                expected: cfg.history(),
                found: h_set,
            });
        }
        for (what, len, per) in [
            ("x", set.x.len(), h_set * ni),
            ("y", set.y.len(), hz * N_OUTPUTS),
            ("known", set.known.len(), hz * N_KNOWN),
        ] {
            if len != n * per {
                return Err(LstmedError::Data(format!(
                    "window set has {n} windows but {len} values in `{what}` ({per} per window)"
                )));
            }
        }
        for (what, a) in [("x", &set.x), ("y", &set.y), ("known", &set.known)] {
            if let Some(i) = a.iter().position(|v| !v.is_finite()) {
                return Err(LstmedError::Data(format!("`{what}`[{i}] is not finite")));
            }
        }
        let skip = (h_set - cfg.history()) * ni;
        let x = if skip == 0 {
            set.x.clone()
        } else {
            set.x
                .chunks_exact(h_set * ni)
                .flat_map(|w| w[skip..].iter().copied())
                .collect()
        };
        Ok(Self {
            n,
            history: cfg.history(),
            horizon: hz,
            x,
            y: set.y.clone(),
            known: set.known.clone(),
            runs: set.origin.iter().map(|o| o.run).collect(),
            spec: WindowSpec {
                history: cfg.history(),
                ..set.spec
            },
        })
    }

    /// Input features per sample (the spec's: 6, or 7 with SPaT).
    pub fn n_inputs(&self) -> usize {
        self.spec.n_inputs()
    }

    /// No windows, with the geometry of `cfg` and the paper's inputs.
    pub fn empty(cfg: &LstmedConfig) -> Self {
        Self {
            n: 0,
            history: cfg.history(),
            horizon: cfg.horizon(),
            x: Vec::new(),
            y: Vec::new(),
            known: Vec::new(),
            runs: Vec::new(),
            spec: WindowSpec {
                history: cfg.history(),
                horizon: cfg.horizon(),
                ..WindowSpec::default()
            },
        }
    }

    /// The same geometry with no windows.
    pub fn clone_empty(&self) -> Self {
        Self {
            n: 0,
            history: self.history,
            horizon: self.horizon,
            x: Vec::new(),
            y: Vec::new(),
            known: Vec::new(),
            runs: Vec::new(),
            spec: self.spec,
        }
    }

    /// The windows at `idx` as a batch.
    pub fn batch(&self, idx: &[usize], use_known: bool) -> Result<Batch> {
        self.batch_with_noise(idx, use_known, 0.0, None)
    }

    /// [`Self::batch`] with Gaussian noise of standard deviation `sigma` added to the speed,
    /// acceleration and tracking-error inputs (scaled units), drawn from `rng`; with
    /// `sigma = 0` or no `rng` nothing is drawn and the batch is [`Self::batch`]'s.
    pub fn batch_with_noise(
        &self,
        idx: &[usize],
        use_known: bool,
        sigma: f64,
        rng: Option<&mut dyn RngCore>,
    ) -> Result<Batch> {
        let ni = self.n_inputs();
        let (xl, yl, kl) = (
            self.history * ni,
            self.horizon * N_OUTPUTS,
            self.horizon * N_KNOWN,
        );
        let mut x = Vec::with_capacity(idx.len() * xl);
        let mut y = Vec::with_capacity(idx.len() * yl);
        let mut known = Vec::with_capacity(if use_known { idx.len() * kl } else { 0 });
        for &i in idx {
            x.extend_from_slice(&self.x[i * xl..(i + 1) * xl]);
            y.extend_from_slice(&self.y[i * yl..(i + 1) * yl]);
            if use_known {
                known.extend_from_slice(&self.known[i * kl..(i + 1) * kl]);
            }
        }
        if let Some(rng) = rng
            && sigma > 0.0
        {
            // The channels the model itself drives in closed loop; distance, advisory and
            // phase come from the route and the display, so they stay exact.
            for row in x.chunks_exact_mut(ni) {
                for f in [F_V, F_A, F_ERR] {
                    row[f] += (sigma * gaussian(rng)) as f32;
                }
            }
        }
        Ok(Batch::new(
            x,
            &known,
            y,
            idx.len(),
            self.history,
            ni,
            use_known,
        )?)
    }

    /// A 64-bit FNV-1a digest of the windows, to recognise the same data on resume.
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv::new();
        h.write(&(self.n as u64).to_le_bytes());
        h.write(&(self.history as u64).to_le_bytes());
        for a in [&self.x, &self.y, &self.known] {
            for v in a.iter() {
                h.write(&v.to_le_bytes());
            }
        }
        for r in &self.runs {
            h.write(&(*r as u64).to_le_bytes());
        }
        h.finish()
    }
}

/// 64-bit FNV-1a: a cheap digest that catches corrupted or replaced bytes (not a security
/// hash).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fnv(u64);

impl Fnv {
    pub fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    pub fn finish(self) -> u64 {
        self.0
    }

    /// Digest of `bytes` as 16 hex digits.
    pub fn hex(bytes: &[u8]) -> String {
        let mut h = Self::new();
        h.write(bytes);
        format!("{:016x}", h.finish())
    }
}

/// A standard normal draw (Box–Muller; one of the pair).
fn gaussian(rng: &mut dyn RngCore) -> f64 {
    // u1 in (0, 1] so that the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
