//! The Enhanced Driver Model (EDM): a deterministic model of how a driver tracks a speed
//! reference (section 3.1 of the paper), with every operating mode — acceleration,
//! deceleration, stop (stop signs and traffic lights) and car following — plus the baselines
//! any learned model must beat, advisory profiles made from named calibrations, and the
//! calibration problem the genetic algorithm solves.
//!
//! - Parameters: [`EdmParamsRaw`] (file form) → [`EdmParamsRaw::check`] → [`EdmParams`], the
//!   only form the simulator accepts; ranges in [`PARAM_TABLE`].
//! - Simulation: [`simulate_run`] (whole route → [`traces::Run`]), [`simulate_from`] (a short
//!   horizon from any recorded state), [`advisory_from_run`].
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

#![warn(missing_docs)]

mod baselines;
mod calibrations;
mod engine;
mod error;
mod fit;
mod law;
mod params;
mod reference;
mod simulate;

pub use baselines::{
    ConstantAcceleration, ConstantSpeed, EdmPredictor, IdmPredictor, PerfectFollower,
    PredictContext, Predictor, rest_since,
};
pub use calibrations::{NamedCalibration, advisory_for_route, calibration, calibrations};
pub use engine::{REST_SPEED_MPS, Start};
pub use error::EdmError;
pub use fit::{
    EdmFit, EdmFitByPosition, LIMIT_STEP_RAMP_M, ProfilePoint, RunFit, advisory_from_speed_limit,
    calibrate_pairs, calibrate_runs, cost_profile, default_ga, gene_grid, position_cost_profile,
    position_rmse,
};
pub use law::{IDM_DWELL_S, IDM_LAUNCH_MPS, IdmParams};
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
