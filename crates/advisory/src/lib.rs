//! Advisory design: speed-advisory profiles for a route, a vehicle and a travel-time budget.
//!
//! - [`limit`]: the speed limit (scaled by `limit_fraction`), 0 at the start and at every stop
//!   sign, with speed-ups and slow-downs at the comfort acceleration and deceleration.
//! - [`eco`]: the energy-optimal profile assuming perfect following, by dynamic programming
//!   over distance (stages every `dx_m`, speeds on a `dv_mps` grid, several time-stamped labels
//!   per state), with the comfort bounds, the limits, a stop at every stop sign and the lights'
//!   green windows as constraints; cost the vehicle's road-load store energy plus a price λ on
//!   time, λ found by bisection so that the plan meets a travel-time budget. [`eco_at_price`]
//!   solves for a given λ.
//! - [`DriverModel`]: the interface a driver model offers (the pipeline implements it for the
//!   calibrated EDM, the learned model and the virtual study's stochastic driver);
//!   [`PerfectFollower`] implements it here by driving an advisory exactly.
//! - [`human_aware`]: the human-aware design, generic over [`DriverModel`]: the eco DP's time
//!   price, comfort bounds and green-window margin chosen so that the drives a set of driver
//!   models predict are cheapest (mean or a quantile) within a travel-time budget and without
//!   a red crossing ([`human`]); optionally timing rounds (the lights planned where the models
//!   are predicted to be, [`eco_at_price_timed`]) and a CMA-ES refinement of per-section speed
//!   scales ([`knots`]).
//!
//! Both makers return a [`Plan`]: a position-basis [`traces::Advisory`] with a knot at every
//! stage, and what perfect following predicts (time, store energy, the lights' crossings).
//! Perfect following means constant acceleration between knots, the dwell at a stop sign,
//! and at a light advised 0 a wait until green. Parameters: [`AdvisoryParamsRaw`] checked into
//! [`AdvisoryParams`]; errors: [`AdvisoryError`]. The method, its grid convergence and speed
//! are in `docs/advisory.md`.
//!
//! Invariants: deterministic (no randomness; ties go to the first candidate); no I/O; an eco
//! plan crosses every light on green, stands still at every stop sign's line, stays within
//! the limit and the comfort bounds between knots, and its `time_s` never exceeds the budget.
//!
//! # Example
//!
//! A 2 km road at 20 m/s with a light at 1 km, for the Bolt EV preset: the eco plan meets the
//! limit profile's time with less energy.
//!
//! ```
//! use advisory::{AdvisoryParamsRaw, eco, limit};
//! use energy::RoadLoadModel;
//! use traces::{Phase, RouteSpec, SignalSpec, ZoneSpec};
//!
//! let route = RouteSpec {
//!     name: "demo".into(),
//!     length_m: 2000.0,
//!     zones: vec![ZoneSpec { start_m: 0.0, end_m: 2000.0, limit_mps: Some(20.0), limit_mph: None }],
//!     stop_signs: vec![],
//!     signals: vec![SignalSpec {
//!         x_m: 1000.0, green_s: 30.0, yellow_s: 4.0, red_s: 26.0, cycle_s: None, offset_s: 0.0,
//!     }],
//! }
//! .check()?;
//! let bolt = RoadLoadModel::preset("2020-chevrolet-bolt-ev-thrml")?;
//! let params = AdvisoryParamsRaw { limit_fraction: 0.9, ..Default::default() }.check()?;
//! let reference = limit(&route, bolt.params(), &params)?;
//! let plan = eco(&route, bolt.params(), &params, reference.time_s)?;
//! assert!(plan.time_s <= reference.time_s);
//! assert!(plan.energy_j < reference.energy_j);
//! assert!(plan.crossings.iter().all(|c| c.phase == Phase::Green));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

mod driver;
mod eco;
mod error;
pub mod human;
pub mod knots;
mod limit;
mod params;
mod perfect;
mod plan;
mod stages;

pub use driver::DriverModel;
pub use eco::{MAX_GRID_LABELS, MAX_LIGHT_SHIFT_S, eco, eco_at_price, eco_at_price_timed};
pub use error::AdvisoryError;
pub use human::{
    Design, DesignRaw, HumanAware, Prediction, human_aware, human_aware_from, predict,
};
pub use limit::limit;
pub use params::{AdvisoryParams, AdvisoryParamsRaw, MAX_LABELS};
pub use perfect::{LIGHT_WINDOW_M, PerfectFollower, follow};
pub use plan::{Crossing, Plan};
