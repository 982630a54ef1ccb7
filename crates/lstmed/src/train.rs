//! Training: mini-batch AdamW on the MSE in scaled units, a validation split by run, early
//! stopping with the best weights restored, a learning-rate schedule, gradient-norm clipping,
//! optional teacher forcing, a per-epoch observer and resumable checkpoints. The optimiser is
//! in `optim`, the checkpoint files in `checkpoint`, the log type in `train_log`.
//!
//! Randomness comes from ChaCha8 streams of the configured seed: stream 0 initialises, stream
//! 1 splits, stream `16 + e` shuffles and draws input noise, the shards' dropout seeds and
//! teacher forcing in epoch `e`. So the same seed and thread count give bit-identical weights
//! on the same machine, and a resumed run continues exactly as an uninterrupted one. Another
//! thread count splits batches into other shards, whose dropout streams differ: a different
//! (equally valid) run (`docs/lstmed.md`, "Determinism").

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use traces::learn::{MinMaxScaler, WindowSet};

use crate::checkpoint::{self, Best, Progress, RunId};
use crate::config::LstmedConfig;
use crate::data::{Fnv, Windows};
use crate::graph::{Batch, TrainMode, forward, mse};
use crate::model::{Lstmed, check_scaler};
use crate::optim::{AdamW, clip};
use crate::params::{Architecture, Weights};
use crate::{LstmedError, Result};

pub use crate::train_log::EpochStats;

const STREAM_INIT: u64 = 0;
const STREAM_SPLIT: u64 = 1;
const STREAM_EPOCH: u64 = 16;
/// Windows per candle call when computing the validation loss.
const EVAL_CHUNK: usize = 1024;

/// The seeded random stream `stream` of `seed`.
pub fn stream_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// All configured epochs ran.
    Completed,
    /// The validation loss did not improve for `patience` epochs.
    EarlyStopping,
    /// The observer asked to stop.
    Observer,
}

/// A trained model with its log.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The model, with the best validation weights restored (the last weights without a
    /// validation set).
    pub model: Lstmed,
    /// One entry per epoch run (including epochs before a resume).
    pub log: Vec<EpochStats>,
    /// Epoch whose weights the model holds, when chosen by validation.
    pub best_epoch: Option<usize>,
    /// Why training ended.
    pub stop: StopReason,
}

impl Trained {
    /// Saves the model directory with its training log.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.model.save(dir, &self.log)
    }
}

/// Options that are not part of the model.
#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// Write a checkpoint here after every epoch (atomically), to resume with [`resume`].
    pub checkpoint_dir: Option<PathBuf>,
}

/// Called after every epoch; return `ControlFlow::Break(())` to stop training (the model so
/// far is returned and the checkpoint is consistent).
pub type Observer<'a> = &'a mut dyn FnMut(&EpochStats) -> ControlFlow<()>;

/// Mean squared error of the model with `weights` over `w` (scaled units).
fn eval_mse(arch: &Architecture, weights: &Weights, w: &Windows, use_known: bool) -> Result<f64> {
    let dev = Device::Cpu;
    let t: Vec<Tensor> = weights
        .vectors()
        .iter()
        .map(|v| Tensor::from_slice(v, v.len(), &dev))
        .collect::<candle_core::Result<_>>()?;
    let mut sse = 0.0;
    let mut count = 0usize;
    let idx: Vec<usize> = (0..w.n).collect();
    for chunk in idx.chunks(EVAL_CHUNK) {
        let batch = w.batch(chunk, use_known)?;
        let pred = forward(arch, [&t[0], &t[1], &t[2]], &batch, None)?;
        let p = pred.flatten_all()?.to_vec1::<f32>()?;
        sse += p
            .iter()
            .zip(&batch.y)
            .map(|(a, b)| f64::from(a - b).powi(2))
            .sum::<f64>();
        count += p.len();
    }
    Ok(sse / count.max(1) as f64)
}

/// Splits windows into training and validation by run: `round(fraction · runs)` whole runs
/// (at least one, never all) go to validation. Returns (train indices, val indices, val runs).
pub fn split_by_run(
    runs: &[usize],
    fraction: f64,
    seed: u64,
) -> Result<(Vec<usize>, Vec<usize>, Vec<usize>)> {
    let all: Vec<usize> = (0..runs.len()).collect();
    if fraction == 0.0 {
        return Ok((all, Vec::new(), Vec::new()));
    }
    let mut distinct: Vec<usize> = runs.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len() < 2 {
        return Err(LstmedError::Data(format!(
            "a validation split by run needs at least 2 runs, the windows come from {}; \
             set val_fraction = 0 or give a validation set",
            distinct.len()
        )));
    }
    let n_val = ((fraction * distinct.len() as f64).round() as usize).clamp(1, distinct.len() - 1);
    distinct.shuffle(&mut stream_rng(seed, STREAM_SPLIT));
    let mut val_runs = distinct[..n_val].to_vec();
    val_runs.sort_unstable();
    let (val, train): (Vec<usize>, Vec<usize>) = all
        .into_iter()
        .partition(|&i| val_runs.binary_search(&runs[i]).is_ok());
    Ok((train, val, val_runs))
}

fn subset(w: &Windows, idx: &[usize]) -> Windows {
    let (xl, yl) = (
        w.history * w.n_inputs(),
        w.horizon * traces::learn::N_OUTPUTS,
    );
    let kl = w.horizon * traces::learn::N_KNOWN;
    let mut out = Windows {
        n: idx.len(),
        x: Vec::with_capacity(idx.len() * xl),
        y: Vec::with_capacity(idx.len() * yl),
        known: Vec::with_capacity(idx.len() * kl),
        runs: Vec::with_capacity(idx.len()),
        ..w.clone_empty()
    };
    for &i in idx {
        out.x.extend_from_slice(&w.x[i * xl..(i + 1) * xl]);
        out.y.extend_from_slice(&w.y[i * yl..(i + 1) * yl]);
        out.known.extend_from_slice(&w.known[i * kl..(i + 1) * kl]);
        out.runs.push(w.runs[i]);
    }
    out
}

/// Loss and gradient of the weights on one batch (forward, backward through the custom ops).
fn shard_grads(
    arch: &Architecture,
    weights: &Weights,
    batch: &Batch,
    mode: &TrainMode,
    rng: &mut ChaCha8Rng,
) -> Result<(f64, Weights)> {
    let dev = Device::Cpu;
    let vars: Vec<Var> = weights
        .vectors()
        .iter()
        .map(|v| Var::from_slice(v, v.len(), &dev))
        .collect::<candle_core::Result<_>>()?;
    let pred = forward(
        arch,
        [
            vars[0].as_tensor(),
            vars[1].as_tensor(),
            vars[2].as_tensor(),
        ],
        batch,
        Some((mode, rng as &mut dyn rand::RngCore)),
    )?;
    let loss = mse(&pred, batch)?;
    let grads = loss.backward()?;
    let mut g = Weights::zeros(arch);
    for (gv, var) in g.vectors_mut().into_iter().zip(&vars) {
        if let Some(t) = grads.get(var.as_tensor()) {
            *gv = t.to_vec1::<f32>()?;
        }
    }
    Ok((f64::from(loss.to_scalar::<f32>()?), g))
}

/// A run's starting point: weights initialised from the seed, a fresh optimiser.
fn fresh_progress(arch: &Architecture, seed: u64, weight_decay: f64) -> Progress {
    Progress {
        weights: Weights::init(arch, &mut stream_rng(seed, STREAM_INIT)),
        adam: AdamW::new(arch, weight_decay),
        best: None,
        epochs_done: 0,
        since_best: 0,
        log: Vec::new(),
    }
}

/// Everything a training run carries between epochs.
#[derive(Debug)]
struct Session {
    cfg: LstmedConfig,
    arch: Architecture,
    scaler: MinMaxScaler,
    train: Windows,
    val: Option<Windows>,
    val_runs: Vec<usize>,
    fingerprint: String,
    state: Progress,
}

impl Session {
    /// Checks the data and prepares a fresh run (weights initialised from the seed).
    fn new(
        cfg: &LstmedConfig,
        scaler: &MinMaxScaler,
        data: &WindowSet,
        val: Option<&WindowSet>,
    ) -> Result<Self> {
        // Refused here rather than by `Lstmed::new` after the whole training.
        check_scaler(scaler)?;
        let c = cfg.raw();
        let all = Windows::from_set(data, cfg)?;
        let mut digest = Fnv::new();
        digest.write(&all.fingerprint().to_le_bytes());
        let (train, val, val_runs) = match val {
            Some(v) => {
                // Validating on other features than training would select the wrong epoch.
                if v.spec.accel != data.spec.accel {
                    return Err(LstmedError::Data(format!(
                        "the validation windows' acceleration input is `{}`, the training \
                         windows' `{}`",
                        v.spec.accel.name(),
                        data.spec.accel.name()
                    )));
                }
                if v.spec.spat_cap_s != data.spec.spat_cap_s {
                    return Err(LstmedError::Data(format!(
                        "the validation windows' SPaT cap is {:?} s, the training windows' {:?} s",
                        v.spec.spat_cap_s, data.spec.spat_cap_s
                    )));
                }
                let vw = Windows::from_set(v, cfg)?;
                digest.write(&vw.fingerprint().to_le_bytes());
                (all, (vw.n > 0).then_some(vw), Vec::new())
            }
            None => {
                let (ti, vi, vr) = split_by_run(&all.runs, c.val_fraction, c.seed)?;
                let val = (!vi.is_empty()).then(|| subset(&all, &vi));
                (subset(&all, &ti), val, vr)
            }
        };
        if train.n == 0 {
            return Err(LstmedError::Data("no training windows".into()));
        }
        if scaler.n_inputs() != train.n_inputs() {
            return Err(LstmedError::Data(format!(
                "the scaler has ranges for {} inputs, the windows have {}",
                scaler.n_inputs(),
                train.n_inputs()
            )));
        }
        let arch = Architecture::with_inputs(cfg, train.n_inputs());
        let state = fresh_progress(&arch, c.seed, c.weight_decay);
        Ok(Self {
            cfg: cfg.clone(),
            arch,
            scaler: scaler.clone(),
            train,
            val,
            val_runs,
            fingerprint: format!("{:016x}", digest.finish()),
            state,
        })
    }

    /// One optimiser step on a batch split into `shards` (one per thread, run in the current
    /// rayon pool; their gradients are averaged with weights by size, so the step is the
    /// whole batch's), with dropout drawn from one seeded stream per shard. Returns the loss.
    fn step(&mut self, shards: &[Batch], mode: &TrainMode, seeds: &[u64], lr: f64) -> Result<f64> {
        use rayon::prelude::*;
        let run = |(b, &seed): (&Batch, &u64)| {
            shard_grads(
                &self.arch,
                &self.state.weights,
                b,
                mode,
                &mut ChaCha8Rng::seed_from_u64(seed),
            )
        };
        let parts: Vec<Result<(f64, Weights)>> = if shards.len() == 1 {
            shards.iter().zip(seeds).map(run).collect()
        } else {
            shards.par_iter().zip(seeds.par_iter()).map(run).collect()
        };
        let total: usize = shards.iter().map(|b| b.n).sum();
        let mut g = Weights::zeros(&self.arch);
        let mut loss = 0.0;
        for (part, b) in parts.into_iter().zip(shards) {
            let (l, gs) = part?;
            let w = b.n as f64 / total.max(1) as f64;
            loss += w * l;
            for (dst, src) in g.vectors_mut().into_iter().zip(gs.vectors()) {
                if shards.len() == 1 {
                    dst.copy_from_slice(src);
                } else {
                    let wf = w as f32;
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += wf * s);
                }
            }
        }
        clip(&mut g, self.cfg.raw().clip_norm);
        self.state.adam.update(&mut self.state.weights, &g, lr);
        Ok(loss)
    }

    /// The windows at `idx` as `threads` shards of (nearly) equal size, with a dropout seed
    /// for each drawn from `rng`.
    fn shards(&self, idx: &[usize], rng: &mut ChaCha8Rng) -> Result<(Vec<Batch>, Vec<u64>)> {
        let c = self.cfg.raw();
        let k = c.threads.min(idx.len()).max(1);
        let size = idx.len().div_ceil(k);
        let sigma = c.input_noise;
        let mut batches = Vec::with_capacity(k);
        for chunk in idx.chunks(size) {
            // No draw at all without noise, so that the epoch's random stream is unchanged.
            let noise = (sigma > 0.0).then_some(&mut *rng as &mut dyn rand::RngCore);
            batches.push(
                self.train
                    .batch_with_noise(chunk, c.decoder_known, sigma, noise)?,
            );
        }
        let seeds = batches.iter().map(|_| rng.random::<u64>()).collect();
        Ok((batches, seeds))
    }

    /// Runs epoch `e`; returns (train loss, validation loss, learning rate).
    fn epoch(&mut self, e: usize) -> Result<(f64, Option<f64>, f64)> {
        let cfg = self.cfg.raw().clone();
        let lr = cfg.lr_schedule.rate(cfg.lr, e, cfg.epochs);
        let mut rng = stream_rng(cfg.seed, STREAM_EPOCH + e as u64);
        let mut order: Vec<usize> = (0..self.train.n).collect();
        order.shuffle(&mut rng);
        let p_tf = cfg.teacher_forcing.probability(e).clamp(0.0, 1.0);
        let mut mode = TrainMode {
            dropout: cfg.dropout,
            forced: Vec::new(),
        };
        let (mut sum, mut count) = (0.0, 0usize);
        for chunk in order.chunks(cfg.batch) {
            let (shards, seeds) = self.shards(chunk, &mut rng)?;
            mode.forced.clear();
            if p_tf > 0.0 {
                mode.forced
                    .extend((0..cfg.horizon).map(|k| k > 0 && rng.random_bool(p_tf)));
            }
            let loss = self.step(&shards, &mode, &seeds, lr)?;
            sum += loss * chunk.len() as f64;
            count += chunk.len();
        }
        let val = match &self.val {
            Some(v) => Some(eval_mse(
                &self.arch,
                &self.state.weights,
                v,
                cfg.decoder_known,
            )?),
            None => None,
        };
        Ok((sum / count.max(1) as f64, val, lr))
    }

    fn run(mut self, opts: &TrainOptions, observer: Observer<'_>) -> Result<Trained> {
        let (threads, epochs, patience) = {
            let c = self.cfg.raw();
            (c.threads, c.epochs, c.patience)
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let mut stop = StopReason::Completed;
        if patience > 0 && self.val.is_some() && self.state.since_best >= patience {
            stop = StopReason::EarlyStopping;
        }
        while stop == StopReason::Completed && self.state.epochs_done < epochs {
            let e = self.state.epochs_done;
            let t0 = Instant::now();
            let (train_loss, val_loss, lr) = pool.install(|| self.epoch(e))?;
            if !(train_loss.is_finite() && val_loss.is_none_or(f64::is_finite)) {
                return Err(LstmedError::Data(format!(
                    "training diverged in epoch {e} (train loss {train_loss}, validation \
                     loss {val_loss:?}); lower lr or enable clip_norm"
                )));
            }
            let st = &mut self.state;
            if let Some(v) = val_loss {
                if st.best.as_ref().is_none_or(|b| v < b.val) {
                    st.best = Some(Best {
                        val: v,
                        epoch: e,
                        weights: st.weights.clone(),
                    });
                    st.since_best = 0;
                } else {
                    st.since_best += 1;
                }
            }
            let stats = EpochStats {
                epoch: e,
                train_loss,
                val_loss,
                seconds: t0.elapsed().as_secs_f64(),
                lr,
            };
            st.log.push(stats.clone());
            st.epochs_done = e + 1;
            if let Some(dir) = &opts.checkpoint_dir {
                checkpoint::write(dir, &self.run_id(), &self.arch, &self.state)?;
            }
            if observer(&stats).is_break() {
                stop = StopReason::Observer;
            } else if patience > 0 && val_loss.is_some() && self.state.since_best >= patience {
                stop = StopReason::EarlyStopping;
            }
        }
        let (weights, best_epoch) = match self.state.best {
            Some(b) => (b.weights, Some(b.epoch)),
            None => (self.state.weights, None),
        };
        let spec = self.train.spec;
        Ok(Trained {
            model: Lstmed::new(self.cfg, spec, self.scaler, weights)?,
            log: self.state.log,
            best_epoch,
            stop,
        })
    }

    /// What the checkpoint records to recognise this run's data on resume.
    fn run_id(&self) -> RunId {
        RunId {
            cfg: self.cfg.clone(),
            window: self.train.spec,
            scaler: self.scaler.clone(),
            data_fnv1a64: self.fingerprint.clone(),
            val_runs: self.val_runs.clone(),
        }
    }

    /// The run checkpointed in `dir`, with the data it was trained on (checked by digest).
    fn restore(dir: &Path, data: &WindowSet, val: Option<&WindowSet>) -> Result<Self> {
        let (run, state) = checkpoint::read_dir(dir)?;
        let differ = || LstmedError::Checkpoint {
            path: dir.to_path_buf(),
            reason: "the training data differ from those the checkpoint was trained on".into(),
        };
        // Before the session is built: windows of another width would be refused there by a
        // scaler error that does not say the checkpoint is the other side.
        if data.spec.spat_cap_s != run.window.spat_cap_s {
            return Err(differ());
        }
        let mut s = Self::new(&run.cfg, &run.scaler, data, val)?;
        // The digest covers the values, the acceleration input says what one of them means.
        if s.fingerprint != run.data_fnv1a64
            || s.val_runs != run.val_runs
            || s.train.spec.accel != run.window.accel
            || s.train.spec.spat_cap_s != run.window.spat_cap_s
        {
            return Err(LstmedError::Checkpoint {
                path: dir.to_path_buf(),
                reason: "the training data differ from those the checkpoint was trained on".into(),
            });
        }
        s.state = state;
        Ok(s)
    }
}

/// Trains on `data` (windows already scaled by `scaler`, which the model stores), holding out
/// `val_fraction` of its runs for validation and early stopping.
pub fn train(
    cfg: &LstmedConfig,
    scaler: &MinMaxScaler,
    data: &WindowSet,
    opts: &TrainOptions,
    observer: Observer<'_>,
) -> Result<Trained> {
    Session::new(cfg, scaler, data, None)?.run(opts, observer)
}

/// Trains on all of `train` and validates on `val` (both scaled by `scaler`), ignoring
/// `val_fraction`.
pub fn train_with_validation(
    cfg: &LstmedConfig,
    scaler: &MinMaxScaler,
    train: &WindowSet,
    val: &WindowSet,
    opts: &TrainOptions,
    observer: Observer<'_>,
) -> Result<Trained> {
    Session::new(cfg, scaler, train, Some(val))?.run(opts, observer)
}

/// Continues training `model` from its weights (with a fresh optimiser and `cfg`'s schedule
/// from epoch 0) on `train`, validating on `val`, both scaled by the model's scaler; `cfg` must
/// describe the model's architecture (units, layers, history, horizon, known channels). What
/// [`crate::dad_windows`] feeds: the recorded windows with the model's own drives beside them.
pub fn fine_tune(
    model: &Lstmed,
    cfg: &LstmedConfig,
    train: &WindowSet,
    val: &WindowSet,
    opts: &TrainOptions,
    observer: Observer<'_>,
) -> Result<Trained> {
    let (a, b) = (model.config().raw(), cfg.raw());
    let same = (
        a.n_e,
        a.n_d,
        a.layers,
        a.history,
        a.horizon,
        a.decoder_known,
    ) == (
        b.n_e,
        b.n_d,
        b.layers,
        b.history,
        b.horizon,
        b.decoder_known,
    );
    if !same {
        return Err(LstmedError::Data(
            "fine_tune: the configuration's architecture is not the model's".into(),
        ));
    }
    if let Some(what) = crate::data::feature_mismatch(&train.spec, model.spec()) {
        return Err(LstmedError::Data(format!(
            "fine_tune: the windows read other features than the model ({what})"
        )));
    }
    let mut session = Session::new(cfg, model.scaler(), train, Some(val))?;
    session.state.weights = model.weights().clone();
    session.run(opts, observer)
}

/// Resumes the run checkpointed in `dir` with the same data it was started with (`val` as
/// given to [`train_with_validation`], or `None` for [`train`]); checkpoints keep going to
/// `opts.checkpoint_dir`, or to `dir` when that is `None`. The result equals an uninterrupted
/// run's.
pub fn resume(
    dir: &Path,
    data: &WindowSet,
    val: Option<&WindowSet>,
    opts: &TrainOptions,
    observer: Observer<'_>,
) -> Result<Trained> {
    let s = Session::restore(dir, data, val)?;
    let opts = TrainOptions {
        checkpoint_dir: opts
            .checkpoint_dir
            .clone()
            .or_else(|| Some(dir.to_path_buf())),
    };
    s.run(&opts, observer)
}

/// One training step at the configuration's shapes (batch `cfg.batch`, split over
/// `cfg.threads` threads) on synthetic data, for benchmarks: the returned closure runs a full
/// forward pass, backward pass and AdamW update per call.
pub fn bench_step(cfg: &LstmedConfig, seed: u64) -> Result<impl FnMut() -> Result<f64> + use<>> {
    let c = cfg.raw();
    let arch = Architecture::new(cfg);
    let mut rng = stream_rng(seed, 99);
    let n = c.batch;
    let mut w = Windows::empty(cfg);
    w.n = n;
    w.x = (0..n * c.history * 6)
        .map(|_| rng.random_range(0.0..1.0))
        .collect();
    w.y = (0..n * c.horizon * 2)
        .map(|_| rng.random_range(0.0..1.0))
        .collect();
    w.known = (0..n * c.horizon * 2)
        .map(|_| rng.random_range(0.0..1.0))
        .collect();
    w.runs = vec![0; n];
    let mut s = Session {
        cfg: cfg.clone(),
        state: fresh_progress(&arch, seed, c.weight_decay),
        arch,
        scaler: MinMaxScaler {
            min: vec![0.0; 6],
            max: vec![1.0; 6],
        },
        train: w,
        val: None,
        val_runs: Vec::new(),
        fingerprint: String::new(),
    };
    let idx: Vec<usize> = (0..n).collect();
    let (shards, seeds) = s.shards(&idx, &mut rng)?;
    let mode = TrainMode {
        dropout: c.dropout,
        forced: Vec::new(),
    };
    let lr = c.lr;
    let pool = if c.threads > 1 {
        Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(c.threads)
                .build()?,
        )
    } else {
        None
    };
    Ok(move || match &pool {
        Some(p) => p.install(|| s.step(&shards, &mode, &seeds, lr)),
        None => s.step(&shards, &mode, &seeds, lr),
    })
}
