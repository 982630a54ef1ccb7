//! Typed validation errors for runs, routes, advisories and learning data.
//!
//! Rows are counted from 1. Inside this crate a row is the sample's position within its run;
//! a reader that knows where the run's samples sit in a file rewrites them with
//! [`TraceError::map_row`], so that the message names the file's own row.

use thiserror::Error;

/// Everything that can be wrong with a run, a route, an advisory or a learning set.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum TraceError {
    /// A channel has a different number of samples than the time channel.
    #[error("run {run}: column {column} has {len} samples, time has {expected}")]
    LengthMismatch {
        /// Run id.
        run: String,
        /// Column name as in the trace format.
        column: &'static str,
        /// Samples found.
        len: usize,
        /// Samples expected (length of `t_s`).
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("run {run}, row {row}, column {column}: value {value} is not finite")]
    NotFinite {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Column name.
        column: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A speed is below zero.
    #[error("run {run}, row {row}, column {column}: negative speed {value} m/s")]
    NegativeSpeed {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Column name.
        column: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A distance is below zero.
    #[error("run {run}, row {row}, column {column}: negative value {value} (must be ≥ 0)")]
    Negative {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Column name.
        column: &'static str,
        /// The offending value.
        value: f64,
    },
    /// Two consecutive samples carry the same time stamp.
    #[error(
        "run {run}, row {row}, column t_s: duplicate sample at t = {t} s (same time as the row before)"
    )]
    DuplicateSample {
        /// Run id.
        run: String,
        /// Row (from 1) of the second of the two samples.
        row: usize,
        /// The repeated time stamp.
        t: f64,
    },
    /// Time goes backwards.
    #[error(
        "run {run}, row {row}, column t_s: time {t} s is not after the previous sample's {prev} s"
    )]
    TimeNotIncreasing {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Previous time stamp.
        prev: f64,
        /// This time stamp.
        t: f64,
    },
    /// The step between two samples differs from the run's step by more than the tolerance.
    #[error(
        "run {run}, row {row}, column t_s: step {step} s differs from the run's step {dt} s by more than {tolerance} s"
    )]
    UnevenStep {
        /// Run id.
        run: String,
        /// Row (from 1) of the later sample.
        row: usize,
        /// The step found.
        step: f64,
        /// The run's step (the first step).
        dt: f64,
        /// Allowed absolute deviation.
        tolerance: f64,
    },
    /// The run is shorter than the rules allow.
    #[error(
        "run {run}: {samples} samples over {duration_s} s is too short to use (minimum {min_duration_s} s)"
    )]
    TooShort {
        /// Run id.
        run: String,
        /// Samples in the run.
        samples: usize,
        /// Duration of the run.
        duration_s: f64,
        /// Minimum duration of the rules.
        min_duration_s: f64,
    },
    /// The stored tracking error disagrees with `v − v_ref`.
    #[error(
        "run {run}, row {row}, column err_mps: {value} m/s but v_mps − v_ref_mps = {expected} m/s (tolerance {tolerance})"
    )]
    ErrorInconsistent {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Stored error.
        value: f64,
        /// `v − v_ref` at that row.
        expected: f64,
        /// Allowed absolute difference.
        tolerance: f64,
    },
    /// A traffic-light phase code is not one of the documented codes.
    #[error(
        "run {run}, row {row}, column tl_phase: unknown phase code {code} (0 none, 1 green, 2 yellow, 3 red)"
    )]
    BadPhase {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// The code found.
        code: i64,
    },
    /// Distance to the light and phase disagree on whether a light is ahead.
    #[error(
        "run {run}, row {row}: d_tl_m is {d} but tl_phase is {phase}; both say 'no light' or neither does"
    )]
    LightMismatch {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Distance found (empty when absent).
        d: String,
        /// Phase code found.
        phase: u8,
    },
    /// A drive-check rule is out of its range.
    #[error("drive rules: {field} = {value} is invalid: {reason}")]
    DriveRule {
        /// The field of `DriveRulesRaw`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A run-validation rule is out of its range.
    #[error("run rules: {field} = {value} is invalid: {reason}")]
    RunRule {
        /// The field of `RunRulesRaw`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A run id or driver id is empty.
    #[error("empty {what} id")]
    EmptyId {
        /// `run` or `driver`.
        what: &'static str,
    },
    /// A route value is out of its allowed range.
    #[error("route: {field} = {value} is invalid: {reason}")]
    RouteValue {
        /// Field path, e.g. `signals[2].green_s`.
        field: String,
        /// The value found.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// Two speed-limit zones overlap.
    #[error(
        "route: zones {first} ({first_start_m}–{first_end_m} m) and {second} (from {second_start_m} m) overlap"
    )]
    ZonesOverlap {
        /// Index of the earlier zone.
        first: usize,
        /// Its start.
        first_start_m: f64,
        /// Its end.
        first_end_m: f64,
        /// Index of the overlapping zone.
        second: usize,
        /// Its start.
        second_start_m: f64,
    },
    /// The zones leave part of the road without a speed limit.
    #[error("route: no speed-limit zone covers {from_m}–{to_m} m")]
    ZoneGap {
        /// Start of the uncovered stretch.
        from_m: f64,
        /// End of the uncovered stretch.
        to_m: f64,
    },
    /// A stop sign or light is not on the road.
    #[error("route: {what} at {x_m} m is off the road (0–{length_m} m, ends excluded)")]
    OffRoad {
        /// E.g. `signals[1]`.
        what: String,
        /// Its position.
        x_m: f64,
        /// The road's length.
        length_m: f64,
    },
    /// Two stops stand at the same place, or closer than the minimum spacing.
    #[error(
        "route: {first} at {first_x_m} m and {second} at {second_x_m} m are closer than {min_gap_m} m"
    )]
    StopsTooClose {
        /// The first stop.
        first: String,
        /// Its position.
        first_x_m: f64,
        /// The second stop.
        second: String,
        /// Its position.
        second_x_m: f64,
        /// Minimum spacing.
        min_gap_m: f64,
    },
    /// A signal program's cycle does not equal green + yellow + red.
    #[error(
        "route: signals[{index}]: cycle {cycle_s} s differs from green + yellow + red = {sum_s} s"
    )]
    CycleMismatch {
        /// Signal index.
        index: usize,
        /// Cycle given.
        cycle_s: f64,
        /// Sum of the phases.
        sum_s: f64,
    },
    /// A zone gives its limit both in m/s and in mph, or in neither.
    #[error("route: zones[{index}] needs exactly one of limit_mps and limit_mph")]
    ZoneLimitUnit {
        /// Zone index.
        index: usize,
    },
    /// An advisory profile is malformed.
    #[error("advisory: {reason} (at knot {index})")]
    Advisory {
        /// Knot index (from 0).
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// Learning data is malformed or inconsistent.
    #[error("learning data: {0}")]
    Learn(String),
    /// A window spec reads the SPaT input but was given no route to read it from.
    #[error(
        "run {run}: the window spec reads the SPaT input (spat_cap_s), which needs the route's signal programs; none was given"
    )]
    SpatNeedsRoute {
        /// Run id.
        run: String,
    },
    /// The route's lights do not match a run's recorded light channels, so the SPaT input
    /// computed from the route would describe other lights or another clock.
    #[error(
        "run {run}, row {row}, column tl_phase: the trace says {trace} at t = {t_s} s, x = {x_m} m, but the route's light ahead is {route}: the route or its clock is not this run's (SPaT input)"
    )]
    SpatMismatch {
        /// Run id.
        run: String,
        /// Row (from 1).
        row: usize,
        /// Time of the sample, s.
        t_s: f64,
        /// Position of the sample, m.
        x_m: f64,
        /// The trace's phase (`none` when no light is ahead).
        trace: &'static str,
        /// What the route gives there (`none` when no light is ahead).
        route: &'static str,
    },
}

/// Matches every variant that names a row, binding it (by reference) to `$row`: the one list
/// of such variants, for reading and for rewriting the row.
macro_rules! with_row {
    ($e:expr, $row:ident => $out:expr) => {
        match $e {
            Self::NotFinite { row: $row, .. }
            | Self::NegativeSpeed { row: $row, .. }
            | Self::Negative { row: $row, .. }
            | Self::DuplicateSample { row: $row, .. }
            | Self::TimeNotIncreasing { row: $row, .. }
            | Self::UnevenStep { row: $row, .. }
            | Self::ErrorInconsistent { row: $row, .. }
            | Self::BadPhase { row: $row, .. }
            | Self::LightMismatch { row: $row, .. }
            | Self::SpatMismatch { row: $row, .. } => Some($out),
            _ => None,
        }
    };
}

impl TraceError {
    /// Rewrites the row this error names, if any, for example from a run's sample row to the
    /// file row where that sample was read.
    #[must_use]
    pub fn map_row(mut self, f: impl FnOnce(usize) -> usize) -> Self {
        if let Some(r) = self.row_mut() {
            *r = f(*r);
        }
        self
    }

    /// The row this error names, if any (from 1).
    pub fn row(&self) -> Option<usize> {
        with_row!(self, row => *row)
    }

    /// The column this error names, if any.
    pub fn column(&self) -> Option<&'static str> {
        match self {
            Self::LengthMismatch { column, .. }
            | Self::NotFinite { column, .. }
            | Self::NegativeSpeed { column, .. }
            | Self::Negative { column, .. } => Some(column),
            Self::DuplicateSample { .. }
            | Self::TimeNotIncreasing { .. }
            | Self::UnevenStep { .. } => Some("t_s"),
            Self::ErrorInconsistent { .. } => Some("err_mps"),
            Self::BadPhase { .. } | Self::SpatMismatch { .. } => Some("tl_phase"),
            Self::LightMismatch { .. } => Some("d_tl_m"),
            _ => None,
        }
    }

    fn row_mut(&mut self) -> Option<&mut usize> {
        with_row!(self, row => row)
    }
}
