//! LSTM encoder-decoder driver model (paper section 3.2) on candle, CPU.
//!
//! Train a tiny model on synthetic windows, save it, load it back, forecast one window and
//! roll out a drive (`examples/forecast_and_rollout.rs` is the same as a program):
//!
//! ```
//! use std::ops::ControlFlow;
//!
//! use lstmed::{EpochStats, Lstmed, LstmedConfigRaw, SeedHistory, TrainOptions, rollout, train};
//! use traces::learn::{AccelInput, MinMaxScaler, WindowSet, WindowSpec};
//! use traces::{Advisory, AdvisoryBasis, Channels, Phase, RouteSpec, Run, RunRules, ZoneSpec};
//!
//! // Synthetic 1 Hz runs: the driver closes 30 % of the gap to a stepping advisory each second.
//! let rules = RunRules::DEFAULT.without_min_duration();
//! let runs: Vec<Run> = (0..4)
//!     .map(|id| {
//!         let mut c = Channels::with_capacity(60);
//!         let (mut x, mut v) = (0.0, 0.0);
//!         for i in 0..60 {
//!             let level = 6.0 + 2.0 * ((i / 20 + id) % 4) as f64;
//!             let v_next = v + 0.3 * (level - v);
//!             c.t_s.push(i as f64);
//!             c.x_m.push(x);
//!             c.v_mps.push(v);
//!             c.a_mps2.push(v_next - v);
//!             c.v_ref_mps.push(level);
//!             c.v_limit_mps.push(20.0);
//!             c.d_tl_m.push(None);
//!             c.tl_phase.push(Phase::None);
//!             c.err_mps.push(v - level);
//!             x += 0.5 * (v + v_next);
//!             v = v_next;
//!         }
//!         Run::new(format!("r{id}"), "d0", c, &rules).unwrap()
//!     })
//!     .collect();
//! let refs: Vec<&Run> = runs.iter().collect();
//!
//! // Windows of 10 s history and 3 s horizon, scaled to [0, 1] by a scaler fitted on them.
//! let (history, horizon) = (10, 3);
//! let spec = WindowSpec {
//!     history,
//!     horizon,
//!     stride: 1,
//!     d_tl_cap_m: 500.0,
//!     accel: AccelInput::Recorded,
//!     spat_cap_s: None,
//! };
//! let scaler = MinMaxScaler::fit_for(&refs, None, &spec).unwrap();
//! let raw = WindowSet::build(&refs, None, spec).unwrap();
//! let mut scaled = raw.clone();
//! scaler.scale_set(&mut scaled);
//!
//! // A tiny model, one epoch.
//! let cfg = LstmedConfigRaw {
//!     n_e: 4,
//!     n_d: 4,
//!     history,
//!     horizon,
//!     epochs: 1,
//!     ..LstmedConfigRaw::default()
//! }
//! .check()
//! .unwrap();
//! let mut go = |_: &EpochStats| ControlFlow::Continue(());
//! let trained = train(&cfg, &scaler, &scaled, &TrainOptions::default(), &mut go).unwrap();
//! assert_eq!(trained.log.len(), 1);
//!
//! // Save, load back.
//! let dir = std::env::temp_dir().join(format!("lstmed-doc-{}", std::process::id()));
//! trained.save(&dir).unwrap();
//! let loaded = Lstmed::load(&dir).unwrap();
//!
//! // Forecast one raw (unscaled) window: (speed, error) in m/s per horizon step. Without
//! // `decoder_known` the known channels of the horizon may be left empty.
//! let forecast = loaded.predict(raw.x_of(0), &[]).unwrap();
//! assert_eq!(forecast.len(), horizon);
//! assert!(forecast.iter().flatten().all(|v| v.is_finite()));
//! assert_eq!(forecast, trained.model.predict(raw.x_of(0), &[]).unwrap());
//!
//! // Closed loop: drive 20 s from standstill on a 1 km road under a 10 m/s advisory.
//! let route = RouteSpec {
//!     name: "doc".into(),
//!     length_m: 1000.0,
//!     zones: vec![ZoneSpec {
//!         start_m: 0.0,
//!         end_m: 1000.0,
//!         limit_mps: Some(20.0),
//!         limit_mph: None,
//!     }],
//!     stop_signs: vec![],
//!     signals: vec![],
//! }
//! .check()
//! .unwrap();
//! let advisory =
//!     Advisory::new(AdvisoryBasis::Position, vec![0.0, 1000.0], vec![10.0, 10.0]).unwrap();
//! let run = rollout(&loaded, &route, &advisory, SeedHistory::Standstill, 1.0, 20.0).unwrap();
//! assert_eq!(run.len(), history + 20);
//! assert!(run.channels().v_mps.iter().all(|v| v.is_finite() && *v >= 0.0));
//!
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```
//!
//! An encoder LSTM reads a history window of the six input features; its final state, after
//! dropout during training, initialises a decoder LSTM that is unrolled over the horizon, each
//! step fed its own previous prediction of (speed, tracking error) and optionally the advisory
//! and light phase known for that step. Both LSTM stacks are custom candle ops with a
//! hand-written backward pass through time (`docs/lstmed.md`, "Custom ops: design").
//!
//! * Configure: [`LstmedConfigRaw`] (serde) → [`LstmedConfigRaw::check`] → [`LstmedConfig`].
//! * Train: [`train()`], [`train_with_validation`], [`resume`] on scaled
//!   [`traces::learn::WindowSet`]s, with an epoch [`Observer`]; [`sweep()`] over a [`grid`].
//! * Use: [`Lstmed::predict`] / [`Lstmed::predict_batch`] in raw units,
//!   [`rolling_forecast`] along a run, [`rollout`] to drive a route closed-loop.
//! * Files: [`Lstmed::save`] / [`Lstmed::load`], layout in `docs/model-format.md`; the file
//!   names in [`io`]. A model can also be assembled from [`params::Weights`] ([`Lstmed::new`]).
//!
//! Design, configuration table, verification and speed: `docs/lstmed.md`.

#![warn(missing_docs)]

mod adapt;
mod atomic;
mod checkpoint;
mod config;
mod dad;
mod data;
mod error;
mod forecast;
mod graph;
pub mod io;
mod kernels;
mod model;
mod model_file;
mod ops;
mod optim;
pub mod params;
mod plain;
mod prob;
mod safetensors_io;
mod sweep;
mod train;
mod train_log;

pub use adapt::{
    AdaptConfig, AdaptConfigRaw, Adapted, adapt, adapt_in_sample, scaled_mse, split_run,
};
pub use config::{LrSchedule, LstmedConfig, LstmedConfigRaw, TeacherForcing};
pub use dad::{DAD_MAX_STEPS, DadConfig, DadConfigRaw, DadRun, dad_windows};
pub use error::{LstmedError, Result};
pub use forecast::{
    Forecast, Rollout, RolloutJob, SeedHistory, rolling_forecast, rollout, rollout_counted,
    rollout_many,
};
pub use model::Lstmed;
pub use prob::{
    Dist, Features, HeadKind, ProbConfig, ProbConfigRaw, ProbHead, Radii, StepIntervals, features,
    rolling_intervals, set_features,
};
pub use sweep::{SweepObserver, SweepOptions, SweepResult, grid, sweep};
pub use train::{
    EpochStats, Observer, StopReason, TrainOptions, Trained, fine_tune, resume, train,
    train_with_validation,
};

/// Not part of the API: no stability promise, hidden from the documentation. The crate's own
/// integration tests (`tests/it/ops_grad.rs`, `tests/it/train.rs`, `tests/common`) and benchmarks
/// (`benches/lstm.rs`) reach the custom ops, the cell kernels, the seeded streams, the split by
/// run and one bare training step here, because they are separate crates.
///
/// A `#[doc(hidden)]` module rather than a cargo feature (`bench-internals`, enabled by a
/// dev-dependency of the crate on itself): the feature would give `lstmed` two builds, one for
/// tests and benches and one for `cargo xtask`, and with it every crate above `lstmed`, while
/// CI builds the world once (ARCHITECTURE.md, "Cross-cutting rules").
#[doc(hidden)]
pub mod internals {
    pub use crate::train::{bench_step, split_by_run, stream_rng};

    /// The encoder and decoder custom ops (`docs/lstmed.md`, "Custom ops: design").
    pub mod ops {
        pub use crate::ops::*;
    }

    /// Cell kernels and matrix products.
    pub mod kernels {
        pub use crate::kernels::*;
    }
}
