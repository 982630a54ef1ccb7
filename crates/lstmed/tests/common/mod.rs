//! Shared fixtures: a synthetic driver (a damped response to step advisories), tiny models,
//! scaled window sets, and editors of saved model directories.

#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;

use lstmed::internals::stream_rng;
use lstmed::io::{CONFIG_FILE, WEIGHTS_FILE};
use lstmed::params::{Architecture, Weights};
use lstmed::{Lstmed, LstmedConfig, LstmedConfigRaw, LstmedError};
use rand::Rng;
use safetensors::SafeTensors;
use safetensors::tensor::{Dtype, TensorView};
use traces::learn::{AccelInput, MinMaxScaler, WindowSet, WindowSpec};
use traces::{Channels, Phase, Run, RunRules};

/// History and horizon of the fixtures.
pub const HISTORY: usize = 10;
/// Horizon of the fixtures.
pub const HORIZON: usize = 3;

/// A 1 Hz run of `n` samples: the advisory steps between levels every 20 s and the driver
/// closes a fraction `gain` of the gap to `v_ref + offset` each second.
pub fn synthetic_run(id: usize, n: usize, gain: f64, offset: f64, seed: u64) -> Run {
    let mut rng = stream_rng(seed, id as u64);
    let mut c = Channels::with_capacity(n);
    let mut v: f64 = rng.random_range(0.0..4.0);
    let mut x = 0.0;
    let mut level: f64 = rng.random_range(6.0..14.0);
    for i in 0..n {
        if i % 20 == 0 && i > 0 {
            level = rng.random_range(4.0..16.0);
        }
        let t = i as f64;
        let v_next = (v + gain * (level + offset - v)).max(0.0);
        c.t_s.push(t);
        c.x_m.push(x);
        c.v_mps.push(v);
        c.a_mps2.push(v_next - v);
        c.v_ref_mps.push(level);
        c.v_limit_mps.push(20.0);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(v - level);
        x += 0.5 * (v + v_next);
        v = v_next;
    }
    let rules = RunRules::DEFAULT.without_min_duration();
    Run::new(format!("r{id}"), format!("d{}", id % 3), c, &rules).unwrap()
}

/// `n` synthetic runs of 80 s.
pub fn synthetic_runs(n: usize, seed: u64) -> Vec<Run> {
    (0..n)
        .map(|i| synthetic_run(i, 80, 0.3, 0.5 * (i % 3) as f64 - 0.5, seed))
        .collect()
}

/// Fixture window geometry.
pub fn spec() -> WindowSpec {
    WindowSpec {
        history: HISTORY,
        horizon: HORIZON,
        stride: 1,
        d_tl_cap_m: 500.0,
        accel: AccelInput::Recorded,
        spat_cap_s: None,
    }
}

/// Windows of `runs` scaled by a scaler fitted on them.
pub fn scaled_set(runs: &[Run]) -> (WindowSet, MinMaxScaler) {
    let refs: Vec<&Run> = runs.iter().collect();
    let scaler = MinMaxScaler::fit(&refs, 500.0).unwrap();
    let mut set = WindowSet::build(&refs, None, spec()).unwrap();
    scaler.scale_set(&mut set);
    (set, scaler)
}

/// Windows of `runs` with acceleration input `accel`, scaled by a scaler fitted on the same
/// features.
pub fn scaled_set_with(runs: &[Run], accel: AccelInput) -> (WindowSet, MinMaxScaler) {
    let refs: Vec<&Run> = runs.iter().collect();
    let spec = spec().with_accel(accel);
    let scaler = MinMaxScaler::fit_for(&refs, None, &spec).unwrap();
    let mut set = WindowSet::build(&refs, None, spec).unwrap();
    scaler.scale_set(&mut set);
    (set, scaler)
}

/// A model of the tiny configuration trained for `epochs` on scaled windows `set`.
pub fn train_tiny(set: &WindowSet, scaler: &MinMaxScaler, epochs: usize) -> Lstmed {
    let cfg = LstmedConfigRaw {
        epochs,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    lstmed::train(
        &cfg,
        scaler,
        set,
        &lstmed::TrainOptions::default(),
        &mut |_: &lstmed::EpochStats| std::ops::ControlFlow::Continue(()),
    )
    .unwrap()
    .model
}

/// A small configuration for the fixtures.
pub fn tiny_raw() -> LstmedConfigRaw {
    LstmedConfigRaw {
        n_e: 8,
        n_d: 8,
        history: HISTORY,
        horizon: HORIZON,
        epochs: 20,
        batch: 32,
        lr: 1e-2,
        lr_schedule: lstmed::LrSchedule::Constant,
        patience: 0,
        val_fraction: 0.25,
        ..LstmedConfigRaw::default()
    }
}

/// A randomly initialised model of `cfg` with a fixture scaler.
pub fn random_model(cfg: &LstmedConfig, seed: u64) -> Lstmed {
    let arch = Architecture::new(cfg);
    let w = Weights::init(&arch, &mut stream_rng(seed, 0));
    let spec = WindowSpec {
        history: cfg.history(),
        horizon: cfg.horizon(),
        ..spec()
    };
    let scaler = MinMaxScaler {
        min: vec![0.0, -3.0, 0.0, 0.0, 0.0, -10.0],
        max: vec![20.0, 3.0, 500.0, 20.0, 3.0, 10.0],
    };
    Lstmed::new(cfg.clone(), spec, scaler, w).unwrap()
}

/// Random raw windows for `cfg`: (`x` `[n, history, 6]`, `known` `[n, horizon, 2]`).
pub fn raw_windows(cfg: &LstmedConfig, n: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rng = stream_rng(seed, 7);
    let lo = [0.0f32, -3.0, 0.0, 0.0, 0.0, -10.0];
    let hi = [20.0f32, 3.0, 500.0, 20.0, 3.0, 10.0];
    let x = (0..n * cfg.history() * 6)
        .map(|i| rng.random_range(lo[i % 6]..hi[i % 6]))
        .collect();
    let known = (0..n * cfg.horizon() * 2)
        .map(|i| {
            if i % 2 == 0 {
                rng.random_range(0.0..20.0)
            } else {
                f32::from(rng.random_range(0u8..4))
            }
        })
        .collect();
    (x, known)
}

/// Saves a random model of `raw` into `dir` and returns it.
pub fn saved(dir: &Path, raw: LstmedConfigRaw, seed: u64) -> Lstmed {
    let cfg = raw.check().unwrap();
    let m = random_model(&cfg, seed);
    m.save(dir, &[]).unwrap();
    m
}

/// A tensor of a weights file: name, dtype, shape, little-endian bytes.
pub type RawTensor = (String, Dtype, Vec<usize>, Vec<u8>);

/// Rewrites the weights file with `edit` applied to its tensors (the header metadata kept),
/// and the digest to match.
pub fn rewrite_weights(dir: &Path, edit: impl FnOnce(&mut Vec<RawTensor>)) {
    rewrite_weights_and_metadata(dir, |_| {}, edit);
}

/// Rewrites the weights file with `meta` applied to its header metadata and `edit` to its
/// tensors, and the digest in `config.json` to match, so that only the edit is wrong.
pub fn rewrite_weights_and_metadata(
    dir: &Path,
    meta: impl FnOnce(&mut HashMap<String, String>),
    edit: impl FnOnce(&mut Vec<RawTensor>),
) {
    let path = dir.join(WEIGHTS_FILE);
    let bytes = std::fs::read(&path).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut m = header.metadata().clone().unwrap_or_default();
    meta(&mut m);
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let mut ts: Vec<RawTensor> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    edit(&mut ts);
    let views: Vec<(String, TensorView<'_>)> = ts
        .iter()
        .map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    let out = safetensors::serialize(views, (!m.is_empty()).then_some(m)).unwrap();
    std::fs::write(&path, &out).unwrap();
    edit_config(dir, |v| {
        v["weights_fnv1a64"] = serde_json::Value::String(fnv(&out))
    });
}

/// FNV-1a 64 of `bytes`, as the model format records it.
pub fn fnv(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Applies `f` to the JSON of `config.json` in `dir`.
pub fn edit_config(dir: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join(CONFIG_FILE);
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
}

/// The error of loading `dir`, which must fail.
pub fn load_err(dir: &Path) -> LstmedError {
    Lstmed::load(dir).expect_err("loading must fail")
}
