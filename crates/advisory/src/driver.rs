//! The interface a driver model offers to advisory design: drive a route under an advisory.

use traces::{Advisory, Route, Run};

/// A driver model as advisory design sees it: given a route and the advisory shown, the drive
/// it predicts.
///
/// The interface through which [`crate::human_aware`] designs an advisory for how people
/// actually follow one rather than for perfect following ([`crate::eco`]). This crate depends
/// on `traces` and `energy` only and implements it for [`crate::PerfectFollower`]; the
/// pipeline implements it for the calibrated EDM, the learned model (closed loop from rest)
/// and the virtual study's stochastic driver (`pipeline::advise`). An implementation must be
/// deterministic (the same route and advisory give the same run; a stochastic model carries
/// its seed) and start at rest at `x = 0`, as the plans here do.
pub trait DriverModel {
    /// What can go wrong driving (the model crate's own error type).
    type Error: std::error::Error;

    /// The drive the model predicts on `route` under `advisory`, from rest at `x = 0` to the
    /// end of the route (or as far as it gets).
    fn drive(&self, route: &Route, advisory: &Advisory) -> Result<Run, Self::Error>;
}
