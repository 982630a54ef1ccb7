//! The plain data the figures take, their checks, and adapters from `traces` types.

use traces::{Route, Run};

use crate::MetricsError;
use crate::error::check_sample;

/// Checks that `y` pairs with `x` and both are non-empty and finite.
pub(crate) fn check_xy(what: &str, x: &[f64], y: &[f64]) -> Result<(), MetricsError> {
    if x.len() != y.len() {
        return Err(MetricsError::lengths(
            format!("{what}: x vs y"),
            x.len(),
            y.len(),
        ));
    }
    check_sample(&format!("{what} (x)"), x)?;
    check_sample(&format!("{what} (y)"), y)
}

/// An unnamed curve `y(x)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xy<'a> {
    /// Abscissae.
    pub x: &'a [f64],
    /// Ordinates, one per abscissa.
    pub y: &'a [f64],
}

impl<'a> Xy<'a> {
    /// A curve from two slices.
    pub fn new(x: &'a [f64], y: &'a [f64]) -> Self {
        Self { x, y }
    }

    /// A run's speed (m/s) over its position (m).
    pub fn position_speed(run: &'a Run) -> Self {
        let c = run.channels();
        Self {
            x: &c.x_m,
            y: &c.v_mps,
        }
    }
}

/// A route's speed limit as a step curve over position: two points per zone, (start, limit)
/// and (end, limit), so a line through them draws the steps. Metres and m/s.
pub fn speed_limit_steps(route: &Route) -> (Vec<f64>, Vec<f64>) {
    route
        .zones()
        .iter()
        .flat_map(|z| [(z.start_m, z.limit_mps), (z.end_m, z.limit_mps)])
        .unzip()
}

/// One run as paper Fig. 3 shows it: speed, advisory and tracking error over time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSeries<'a> {
    /// Time, s.
    pub t_s: &'a [f64],
    /// Speed, m/s.
    pub v_mps: &'a [f64],
    /// Advisory speed, m/s.
    pub v_ref_mps: &'a [f64],
    /// Tracking error `v − v_ref`, m/s.
    pub err_mps: &'a [f64],
    /// Speed limit, m/s (drawn when given).
    pub v_limit_mps: Option<&'a [f64]>,
}

impl<'a> RunSeries<'a> {
    /// The channels of a run, with its speed limit.
    pub fn from_run(run: &'a Run) -> Self {
        let c = run.channels();
        Self {
            t_s: &c.t_s,
            v_mps: &c.v_mps,
            v_ref_mps: &c.v_ref_mps,
            err_mps: &c.err_mps,
            v_limit_mps: Some(&c.v_limit_mps),
        }
    }

    pub(crate) fn validate(&self) -> Result<(), MetricsError> {
        check_xy("speed", self.t_s, self.v_mps)?;
        check_xy("advisory", self.t_s, self.v_ref_mps)?;
        check_xy("tracking error", self.t_s, self.err_mps)?;
        if let Some(l) = self.v_limit_mps {
            check_xy("speed limit", self.t_s, l)?;
        }
        Ok(())
    }
}

/// A named speed and tracking-error trace over time: the data or one model's prediction.
///
/// Each trajectory has its own time axis, so a forecast that starts later (after its history
/// window) or at another rate plots beside the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory<'a> {
    /// Legend label (for example `"data"`, `"LSTM"`, `"EDM"`).
    pub name: &'a str,
    /// Time, s.
    pub t_s: &'a [f64],
    /// Speed, m/s.
    pub v_mps: &'a [f64],
    /// Tracking error `v − v_ref`, m/s.
    pub err_mps: &'a [f64],
}

impl<'a> Trajectory<'a> {
    /// The recorded speed and tracking error of a run, labelled `name`.
    pub fn from_run(name: &'a str, run: &'a Run) -> Self {
        let c = run.channels();
        Self {
            name,
            t_s: &c.t_s,
            v_mps: &c.v_mps,
            err_mps: &c.err_mps,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), MetricsError> {
        check_xy(&format!("speed of '{}'", self.name), self.t_s, self.v_mps)?;
        check_xy(
            &format!("tracking error of '{}'", self.name),
            self.t_s,
            self.err_mps,
        )
    }
}

/// A named sample of values (a histogram's input, or one model's per-step RMSE).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<'a> {
    /// Legend label.
    pub name: &'a str,
    /// The values.
    pub values: &'a [f64],
}

impl<'a> Sample<'a> {
    /// A named sample.
    pub fn new(name: &'a str, values: &'a [f64]) -> Self {
        Self { name, values }
    }

    pub(crate) fn validate(&self) -> Result<(), MetricsError> {
        check_sample(&format!("sample '{}'", self.name), self.values)
    }
}

/// The calibrated values of one model parameter across runs (paper Fig. 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameter<'a> {
    /// Symbol or name, as printed (for example `"δ"` or `"a_max"`).
    pub name: &'a str,
    /// Unit, as printed (for example `"m/s²"`; `"-"` for dimensionless).
    pub unit: &'a str,
    /// One value per run.
    pub values: &'a [f64],
}

impl Parameter<'_> {
    pub(crate) fn validate(&self) -> Result<(), MetricsError> {
        check_sample(&format!("parameter '{}'", self.name), self.values)
    }
}
