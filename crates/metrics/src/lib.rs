//! Metrics for comparing driver models with data, and the report's tables and figures.
//!
//! - [`accuracy`]: point-wise errors (RMSE, MAE, bias), overall and per forecast horizon step;
//! - [`distribution`]: bins, histograms and summaries (mean, sd, median, histogram mode);
//! - [`distance`]: exact Wasserstein-1 and Kolmogorov–Smirnov distances between two samples;
//! - [`probabilistic`]: CRPS (Gaussian and quantile forecasts), pinball loss, interval coverage,
//!   split-conformal intervals per horizon step, marginal or joint (CF-RNN), and adaptive
//!   conformal intervals that recalibrate online on the run they forecast (ACI);
//! - [`table`]: Markdown tables, including the analogue of the paper's Table 1 and the
//!   published values;
//! - [`figure`]: the paper's figures (3, 4, 6, 7, 8–9) and RMSE per lead time, rendered to PNG
//!   bytes and SVG text with a vendored font.
//!
//! Invariant: pure functions on plain data plus rendering to memory. No file system access
//! (the caller writes the bytes), and this is the only crate that knows plotters. Definitions
//! are in `docs/metrics.md`.
//!
//! ```
//! use metrics::{ErrorSummary, ks_statistic, wasserstein1};
//!
//! let data = [10.0, 12.0, 11.0, 9.0];
//! let model = [10.5, 11.0, 11.0, 10.0];
//! let e = ErrorSummary::of(&model, &data)?; // (predicted, actual)
//! assert!((e.bias - 0.125).abs() < 1e-12);
//! assert!((wasserstein1(&data, &model)? - 0.625).abs() < 1e-12);
//! assert!((ks_statistic(&data, &model)? - 0.25).abs() < 1e-12);
//! # Ok::<(), metrics::MetricsError>(())
//! ```

#![warn(missing_docs)]

pub mod accuracy;
pub mod distance;
pub mod distribution;
mod error;
pub mod figure;
pub mod probabilistic;
pub mod table;

pub use accuracy::{ErrorSummary, bias, channel_of, mae, per_step_summary, rmse, rmse_per_step};
pub use distance::{Distances, ks_statistic, wasserstein1};
pub use distribution::{BinSpec, Bins, Histogram, Summary};
pub use error::MetricsError;
pub use figure::{Figure, FigureSize};
pub use probabilistic::{
    AdaptiveConfig, AdaptiveConfigRaw, ConformalMode, ConformalRadii, DtAciConfig, DtAciConfigRaw,
    IntervalScores, PerStep, QuantileLevels, crps_gaussian, crps_quantiles, interval_scores,
    pinball_loss,
};
pub use table::{
    Align, MarkdownTable, PAPER_TABLE1, PaperTable1Row, Table1Row, fmt_num, paper_table1_markdown,
    table1_markdown,
};
