//! LSTM encoder-decoder driver model (paper section 3.2) on candle, CPU.
//!
//! An encoder LSTM reads a history window of the six input features; its final state, after
//! dropout during training, initialises a decoder LSTM that is unrolled over the horizon, each
//! step fed its own previous prediction of (speed, tracking error) and optionally the advisory
//! and light phase known for that step. Both LSTM stacks are custom candle ops with a
//! hand-written backward pass through time ([`ops`]).
//!
//! * Configure: [`LstmedConfigRaw`] (serde) → [`LstmedConfigRaw::check`] → [`LstmedConfig`].
//! * Train: [`train()`], [`train_with_validation`], [`resume`] on scaled
//!   [`traces::learn::WindowSet`]s, with an epoch [`Observer`]; [`sweep()`] over a [`grid`].
//! * Use: [`Lstmed::predict`] / [`Lstmed::predict_batch`] in raw units,
//!   [`rolling_forecast`] along a run, [`rollout`] to drive a route closed-loop.
//! * Files: [`Lstmed::save`] / [`Lstmed::load`], layout in `docs/model-format.md`.
//!
//! Design, configuration table, verification and speed: `docs/lstmed.md`.

#![warn(missing_docs)]

mod atomic;
mod checkpoint;
mod config;
mod data;
mod error;
pub mod forecast;
mod graph;
pub mod io;
pub mod kernels;
mod model;
mod model_file;
pub mod ops;
mod optim;
pub mod params;
mod plain;
mod safetensors_io;
pub mod sweep;
pub mod train;
mod train_log;

pub use config::{LrSchedule, LstmedConfig, LstmedConfigRaw, TeacherForcing};
pub use error::{LstmedError, Result};
pub use forecast::{Forecast, SeedHistory, rolling_forecast, rollout};
pub use model::Lstmed;
pub use sweep::{SweepObserver, SweepOptions, SweepResult, grid, sweep};
pub use train::{
    EpochStats, Observer, StopReason, TrainOptions, Trained, resume, train, train_with_validation,
};
