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
//!
//! # Example
//!
//! A 1 km road (a 10 m/s zone, then 50 mph, a stop sign and a light), and a one-minute drive
//! on it at 10 Hz. [`Run::new`] accepts the drive and refuses it once one speed is negative,
//! naming the row and the column. `examples/validate_run.rs` does the same and prints a
//! summary.
//!
//! ```
//! use traces::{Channels, Run, RunRules, RouteSpec, SignalSpec, StopSignSpec, ZoneSpec};
//!
//! let zone = |start_m, end_m, limit_mps, limit_mph| ZoneSpec {
//!     start_m,
//!     end_m,
//!     limit_mps,
//!     limit_mph,
//! };
//! let route = RouteSpec {
//!     name: "demo".into(),
//!     length_m: 1000.0,
//!     zones: vec![
//!         zone(0.0, 400.0, Some(10.0), None),
//!         zone(400.0, 1000.0, None, Some(50.0)),
//!     ],
//!     stop_signs: vec![StopSignSpec { x_m: 300.0 }],
//!     signals: vec![SignalSpec {
//!         x_m: 700.0,
//!         green_s: 30.0,
//!         yellow_s: 4.0,
//!         red_s: 26.0,
//!         cycle_s: None,
//!         offset_s: 0.0,
//!     }],
//! }
//! .check()?;
//! assert_eq!(route.stops().len(), 2);
//! assert_eq!(route.speed_limit_at(100.0), 10.0);
//!
//! // 60 s at 10 Hz, driving exactly the advised 9 m/s.
//! let n = 601;
//! let mut ch = Channels::with_capacity(n);
//! for i in 0..n {
//!     let (t, v, v_ref) = (i as f64 * 0.1, 9.0, 9.0);
//!     let x = v * t;
//!     let (d_tl, phase) = route.light_ahead(x, t);
//!     ch.t_s.push(t);
//!     ch.x_m.push(x);
//!     ch.v_mps.push(v);
//!     ch.a_mps2.push(0.0);
//!     ch.v_ref_mps.push(v_ref);
//!     ch.v_limit_mps.push(route.speed_limit_at(x));
//!     ch.d_tl_m.push(d_tl);
//!     ch.tl_phase.push(phase);
//!     ch.err_mps.push(v - v_ref);
//! }
//! let run = Run::new("run-1", "driver-1", ch.clone(), &RunRules::default())?;
//! assert_eq!(run.len(), n);
//! assert!((run.duration_s() - 60.0).abs() < 1e-9);
//! assert!((run.distance_m() - 540.0).abs() < 1e-9);
//! assert_eq!(run.tracking_rmse(), 0.0);
//!
//! // A negative speed in the 11th sample (row 11): refused, naming row and column.
//! ch.v_mps[10] = -1.0;
//! ch.err_mps[10] = -10.0;
//! let err = Run::new("run-1", "driver-1", ch, &RunRules::default()).unwrap_err();
//! let msg = err.to_string();
//! assert!(msg.contains("row 11") && msg.contains("v_mps"), "{msg}");
//! # Ok::<(), traces::TraceError>(())
//! ```

#![warn(missing_docs)]

mod advisory;
pub mod derive;
mod error;
pub mod learn;
mod route;
mod run;
pub mod sanity;

pub use advisory::{Advisory, AdvisoryBasis};
pub use error::TraceError;
pub use route::{
    LightState, MPS_PER_MPH, Route, RouteCursor, RouteSpec, Signal, SignalSpec, Stop, StopKind,
    StopSignSpec, Zone, ZoneSpec,
};
pub use run::{Channels, Phase, Run, RunBuilder, RunRules, RunRulesRaw, Sample, columns};
