//! Shared fixtures: a synthetic driver (a damped response to step advisories), tiny models and
//! scaled window sets.

#![allow(dead_code)]

use lstmed::params::{Architecture, Weights};
use lstmed::train::stream_rng;
use lstmed::{Lstmed, LstmedConfig, LstmedConfigRaw};
use rand::Rng;
use traces::learn::{MinMaxScaler, WindowSet, WindowSpec};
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
    let rules = RunRules {
        min_duration_s: 0.0,
        ..RunRules::default()
    };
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
    }
}

/// Windows of `runs` scaled by a scaler fitted on them.
pub fn scaled_set(runs: &[Run]) -> (WindowSet, MinMaxScaler) {
    let refs: Vec<&Run> = runs.iter().collect();
    let scaler = MinMaxScaler::fit(&refs, 500.0).unwrap();
    let mut set = WindowSet::build(&refs, spec()).unwrap();
    scaler.scale_set(&mut set);
    (set, scaler)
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
        min: [0.0, -3.0, 0.0, 0.0, 0.0, -10.0],
        max: [20.0, 3.0, 500.0, 20.0, 3.0, 10.0],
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
