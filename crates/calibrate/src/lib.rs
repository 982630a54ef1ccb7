//! A generic, seeded, deterministic real-coded genetic algorithm for box-bounded minimisation.
//!
//! Implement [`Problem`] (bounds and a cost), validate a [`GaConfigRaw`] into a [`GaConfig`],
//! and call [`minimize`] for one problem or [`minimize_many`] for a batch evaluated in parallel.
//! The algorithm (tournament selection, bounded SBX crossover, Gaussian mutation with
//! reflection at the bounds, elitism, stopping on budget, stall or target) is specified in
//! `docs/calibrate.md`. [`minimize_cmaes`] is CMA-ES on the same [`Problem`], the alternative
//! the GA is measured against.
//!
//! Invariant: nothing here knows about driving; the EDM fit lives with the EDM and implements
//! [`Problem`]. Same inputs and seed give a bit-identical [`Solution`], in parallel or not.
//!
//! ```
//! use calibrate::{FnProblem, GaConfigRaw, Silent, minimize};
//!
//! let sphere = FnProblem::new(vec![(-5.0, 5.0); 3], |x: &[f64]| x.iter().map(|v| v * v).sum());
//! let config = GaConfigRaw { target_cost: Some(1e-6), ..GaConfigRaw::default() }.check()?;
//! let best = minimize(&sphere, &config, 42, &mut Silent)?;
//! assert!(best.cost <= 1e-6);
//! # Ok::<(), calibrate::CalibrateError>(())
//! ```

#![warn(missing_docs)]

mod cmaes;
mod config;
mod error;
mod ga;
mod many;
mod observer;
mod problem;

pub use cmaes::{CmaesConfig, CmaesConfigRaw, minimize_cmaes};
pub use config::{BoundRepair, GaConfig, GaConfigRaw};
pub use error::CalibrateError;
pub use ga::{Solution, StopReason, minimize};
pub use many::{Optimizer, derive_seed, minimize_many, minimize_many_from, minimize_many_with};
pub use observer::{GenerationStats, ManyObserver, Observer, Silent};
pub use problem::{FnProblem, Problem};
