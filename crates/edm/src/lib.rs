//! The Enhanced Driver Model (EDM): a deterministic model of how a driver tracks a speed
//! reference (section 3.1 of the paper), with every operating mode — acceleration,
//! deceleration, stop (stop signs and traffic lights) and car following — plus the baselines
//! any learned model must beat, advisory profiles made from named calibrations, and the
//! calibration problem the genetic algorithm solves.
//!
//! - Parameters: [`EdmParamsRaw`] (file form) → [`EdmParamsRaw::check`] → [`EdmParams`], the
//!   only form the simulator accepts; ranges in [`PARAM_TABLE`].
//! - Simulation: [`simulate_run`] (whole route → [`traces::Run`]), [`simulate_from`] (a short
//!   horizon from any recorded state), [`advisory_from_run`]; [`simulate_run_corrected`] and
//!   [`simulate_from_corrected`] add a [`Corrector`]'s bounded residual to the free-road law
//!   (the backbone of a hybrid model; stop mode stays the physics').
//! - Advisories: [`calibrations`], [`advisory_for_route`].
//! - Baselines: [`Predictor`] with [`EdmPredictor`], [`IdmPredictor`], [`ConstantSpeed`],
//!   [`ConstantAcceleration`], [`PerfectFollower`].
//! - Fitting: [`EdmFit`] implements `calibrate::Problem`; [`cost_profile`] slices its cost along
//!   one gene; [`advisory_from_speed_limit`] is the posted limits as a reference to fit against.
//!
//! The equations as implemented, and every choice the paper leaves open, are in `docs/edm.md`.
//!
//! Invariants: no I/O; SI units throughout; speed never negative; results depend only on the
//! inputs (no randomness).
//!
//! # Example
//!
//! The `moderate` calibration's advisory on a 1.5 km road with a stop sign and a light; a
//! driver with checked parameters drives the whole road against it, and an [`EdmPredictor`]
//! forecasts 5 s ahead from a state of that run. `examples/drive_route.rs` compares two
//! calibrations on one road.
//!
//! ```
//! use edm::{EdmParamsRaw, EdmPredictor, PredictContext, Predictor, SimOptions, State};
//! use traces::{RouteSpec, SignalSpec, StopSignSpec, ZoneSpec};
//!
//! let route = RouteSpec {
//!     name: "demo".into(),
//!     length_m: 1500.0,
//!     zones: vec![ZoneSpec {
//!         start_m: 0.0,
//!         end_m: 1500.0,
//!         limit_mps: None,
//!         limit_mph: Some(35.0),
//!     }],
//!     stop_signs: vec![StopSignSpec { x_m: 500.0 }],
//!     signals: vec![SignalSpec {
//!         x_m: 1100.0,
//!         green_s: 30.0,
//!         yellow_s: 4.0,
//!         red_s: 26.0,
//!         cycle_s: None,
//!         offset_s: 0.0,
//!     }],
//! }
//! .check()?;
//!
//! // The advisory: what the `moderate` calibration drives against the posted limits.
//! let moderate = edm::calibration("moderate")?;
//! let advisory = edm::advisory_for_route(&route, &moderate.params, 0.1)?;
//!
//! // A driver of our own: a little softer than moderate; the rest keeps typical values.
//! let params = EdmParamsRaw {
//!     a: 1.5,
//!     b: 2.0,
//!     delta: 4.0,
//!     theta0: 1.0,
//!     c1: 1.5,
//!     ..EdmParamsRaw::default()
//! }
//! .check()?;
//! let run = edm::simulate_run(&route, &advisory, &params, &SimOptions::default())?;
//! let c = run.channels();
//! assert!(c.x_m[run.len() - 1] >= route.length_m());
//! assert!(c.v_mps.iter().all(|&v| v >= 0.0));
//! // It stopped at the stop sign on the way.
//! assert!(c.x_m.iter().zip(&c.v_mps).any(|(&x, &v)| x > 490.0 && x < 500.0 && v < 0.1));
//!
//! // Forecast 5 s (50 steps of 0.1 s) from the state 40 s into the run.
//! let k = 400;
//! let start = State { t_s: c.t_s[k], x_m: c.x_m[k], v_mps: c.v_mps[k] };
//! let ctx = PredictContext {
//!     route: &route,
//!     advisory: &advisory,
//!     lead: None,
//!     start_a_mps2: Some(c.a_mps2[k]),
//! };
//! let forecast = EdmPredictor { params }.predict(&ctx, &start, &[], 50, 0.1)?;
//! assert_eq!(forecast.len(), 50);
//! assert!(forecast.iter().all(|&v| v >= 0.0));
//! // The model is deterministic: restarted from its own state it retraces its run.
//! assert!((forecast[49] - c.v_mps[k + 50]).abs() < 1e-6);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

mod baselines;
mod calibrations;
mod corrected;
mod engine;
mod error;
mod fastmath;
mod fit;
mod law;
mod lockstep;
mod params;
mod reference;
mod simulate;

pub use baselines::{
    ConstantAcceleration, ConstantSpeed, EdmPredictor, IdmPredictor, PerfectFollower,
    PredictContext, Predictor, rest_since,
};
pub use calibrations::{NamedCalibration, advisory_for_route, calibration, calibrations};
pub use corrected::{Corrector, simulate_from_corrected, simulate_run_corrected};
pub use engine::{REST_SPEED_MPS, Start};
pub use error::EdmError;
pub use fit::{
    CALIBRATION_PRECISION, EdmFit, EdmFitByPosition, LIMIT_STEP_RAMP_M, ProfilePoint, RunFit,
    advisory_from_speed_limit, calibrate_pairs, calibrate_pairs_from, calibrate_pairs_with,
    calibrate_runs, cost_profile, default_ga, gene_grid, position_cost_profile, position_rmse,
    reference_ga,
};
pub use law::{IDM_DWELL_S, IDM_LAUNCH_MPS, IdmParams};
pub use lockstep::Precision;
pub use params::{EdmParams, EdmParamsRaw, GENES, N_PARAMS, PARAM_TABLE, ParamInfo, gene_bounds};
pub use reference::Lead;
pub use simulate::{
    MAX_STEPS, SimOptions, State, Trajectory, advisory_from_run, simulate_from,
    simulate_from_following, simulate_run, simulate_run_reusing,
};

/// Hard physical limit on any commanded deceleration (and acceleration), m/s² (about 0.9 g).
/// A safety net only: the parameter ranges keep stop mode below it in normal operation.
pub const HARD_DECEL_CAP_MPS2: f64 = 9.0;

/// Distance before a stop line within which a vehicle at rest counts as stopped at it, m. The
/// EDM aims to rest `stop_margin_m` (≤ 4 m) before the line.
pub const STOP_ZONE_M: f64 = 5.0;
