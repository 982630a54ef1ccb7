//! The shared data model of the toolkit: recorded or simulated drives ([`Run`]), the road they
//! were driven on ([`Route`]), the speed advisory shown to the driver ([`Advisory`]), and the
//! learning windows and scaler that the learned model consumes ([`learn`]).
//!
//! Producers that write a run sample by sample (a simulator) use [`RunBuilder`], which applies
//! [`Run::new`]'s rules in the same pass, and [`RouteCursor`] for the route's channels along
//! the way.
//!
//! Every quantity is SI (m, s, m/s, m/s²). Tracking error is `v − v_ref`: positive means the
//! driver is faster than advised.
//!
//! Invariant: this crate does no I/O and has no heavy dependencies. File formats live in
//! `dataset`; this crate validates values and reports typed errors ([`TraceError`]) that name
//! the run, the sample row and the column.

#![warn(missing_docs)]

mod advisory;
pub mod derive;
mod error;
pub mod learn;
mod route;
mod run;

pub use advisory::{Advisory, AdvisoryBasis};
pub use error::TraceError;
pub use route::{
    LightState, MPS_PER_MPH, Route, RouteCursor, RouteSpec, Signal, SignalSpec, Stop, StopKind,
    StopSignSpec, Zone, ZoneSpec,
};
pub use run::{Channels, Phase, Run, RunBuilder, RunRules, Sample, columns};
