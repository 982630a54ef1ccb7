//! Distributions as pictures: calibrated parameters (Fig. 6) and overlaid samples (Figs. 8–9).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::series::{Parameter, Sample};
use super::style::{
    CHART_FRAME_PX, Chart, DATA, Dash, PANEL, Stroke, colour, dash, headroom, legend, line, mesh,
    mesh_with, range, sig, text,
};
use super::{Draw, Drawn, Figure, FigureSize, render};
use crate::MetricsError;
use crate::distribution::{Bins, Histogram, Summary};
use crate::table::fmt_num;

/// The step outline of a histogram with bar heights `h` on `edges`, closed down to 0.
fn outline(edges: &[f64], h: &[f64]) -> Vec<(f64, f64)> {
    let mut p = Vec::with_capacity(2 * h.len() + 2);
    p.push((edges[0], 0.0));
    for (i, &v) in h.iter().enumerate() {
        p.push((edges[i], v));
        p.push((edges[i + 1], v));
    }
    p.push((edges[edges.len() - 1], 0.0));
    p
}

/// Bars of heights `h` on `edges`, filled with `fill`.
fn bars<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    edges: &[f64],
    h: &[f64],
    fill: RGBAColor,
) -> Drawn<DB> {
    chart.draw_series(
        edges
            .windows(2)
            .zip(h)
            .filter(|(_, v)| **v > 0.0)
            .map(|(w, &v)| Rectangle::new([(w[0], 0.0), (w[1], v)], fill.filled())),
    )?;
    Ok(())
}

/// An axis description: `name (unit)`, or the bare name for a dimensionless quantity.
fn with_unit(name: &str, unit: &str) -> String {
    match unit.trim() {
        "" | "-" | "–" | "—" => name.to_owned(),
        u => format!("{name} ({u})"),
    }
}

struct ParameterFigure<'a> {
    params: &'a [Parameter<'a>],
    bins: usize,
}

impl ParameterFigure<'_> {
    /// Columns × rows for `n` panels on an area of this width/height ratio: panels a little
    /// wider than tall.
    fn grid(&self, aspect: f64) -> (usize, usize) {
        let n = self.params.len();
        let cols = ((n as f64 * aspect / 1.3).sqrt().ceil() as usize).clamp(1, n);
        (cols, n.div_ceil(cols))
    }
}

impl Draw for ParameterFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let (w, h) = area.dim_in_pixel();
        let (cols, rows) = self.grid(f64::from(w) / f64::from(h.max(1)));
        let cells = area.split_evenly((rows, cols));
        for (p, cell) in self.params.iter().zip(&cells) {
            // Checked before drawing: a non-empty finite sample always has bins.
            let Ok(bins) = Bins::covering(&[p.values], self.bins) else {
                continue;
            };
            let hist = Histogram::new(p.values, &bins);
            let counts: Vec<f64> = hist.counts().iter().map(|&c| c as f64).collect();
            let top = counts.iter().copied().fold(0.0, f64::max);
            // The statistics go where an axis description would: under the axis, never
            // over the bars.
            let stats = match Summary::with_bins(p.values, &bins) {
                Ok(s) => format!("n = {}, mean {}, sd {}", s.n, sig(s.mean, 3), sig(s.std, 3)),
                Err(_) => String::new(),
            };
            let mut c = ChartBuilder::on(cell)
                .caption(with_unit(p.name, p.unit), text(PANEL))
                .margin(10)
                .margin_right(18)
                .x_label_area_size(48)
                .y_label_area_size(58)
                .build_cartesian_2d(
                    range(bins.edges().iter().copied(), false),
                    0.0..(top * 1.08).max(1.0),
                )?;
            mesh_with(&mut c, &stats, "runs", (5, 5), 14.0)?;
            bars(&mut c, bins.edges(), &counts, colour(0).mix(0.55))?;
            let edge = Stroke::new(colour(0), 2, Dash::Solid);
            line(&mut c, outline(bins.edges(), &counts), edge, None)?;
        }
        Ok(())
    }
}

/// Paper Fig. 6: a grid of histograms, one per named parameter (each over its own range, in
/// `bins` equal bins), y = number of runs; under each panel its n, mean and population sd.
pub fn parameter_distributions(
    title: &str,
    params: &[Parameter<'_>],
    bins: usize,
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    if params.is_empty() {
        return Err(MetricsError::empty("parameters"));
    }
    if bins == 0 {
        return Err(MetricsError::Invalid {
            field: "bins",
            value: "0".into(),
            reason: "must be ≥ 1",
        });
    }
    for p in params {
        p.validate()?;
    }
    render(title, size, &ParameterFigure { params, bins })
}

struct ComparisonFigure<'a> {
    x_desc: &'a str,
    samples: &'a [Sample<'a>],
    bins: &'a Bins,
}

impl Draw for ComparisonFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let edges = self.bins.edges();
        // Share of *all* the sample's values, so mass outside the bins shows as missing.
        let shares: Vec<Vec<f64>> = self
            .samples
            .iter()
            .map(|s| {
                let h = Histogram::new(s.values, self.bins);
                let n = s.values.len() as f64;
                h.counts().iter().map(|&c| 100.0 * c as f64 / n).collect()
            })
            .collect();
        let top = shares.iter().flatten().copied().fold(0.0, f64::max);
        let plot_px = area.dim_in_pixel().1.saturating_sub(CHART_FRAME_PX);
        let y = headroom(0.0..(top * 1.05).max(1.0), self.samples.len(), plot_px);
        let mut c = ChartBuilder::on(area)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(range(edges.iter().copied(), false), y)?;
        mesh(&mut c, self.x_desc, "share of samples per bin (%)")?;
        // Sample 0 is the reference (the data): near-black, solid, thickest; the others take
        // the series colours and line patterns of the prediction figure.
        let stroke = |i: usize| {
            if i == 0 {
                Stroke::new(DATA, 3, Dash::Solid)
            } else {
                Stroke::new(colour(i - 1), 2, dash(i - 1))
            }
        };
        for (i, h) in shares.iter().enumerate() {
            bars(&mut c, edges, h, stroke(i).colour.mix(0.10))?;
        }
        for (i, (s, h)) in self.samples.iter().zip(&shares).enumerate() {
            let mut label = s.name.to_owned();
            if let Ok(sum) = Summary::with_bins(s.values, self.bins) {
                label.push_str(&format!(
                    ": mean {}, sd {}, mode {}",
                    fmt_num(sum.mean, 2),
                    fmt_num(sum.std, 2),
                    fmt_num(sum.mode_from_histogram, 2)
                ));
            }
            let hist = Histogram::new(s.values, self.bins);
            let outside = hist.below() + hist.above();
            if outside > 0 {
                label.push_str(&format!(" ({outside} outside)"));
            }
            line(&mut c, outline(edges, h), stroke(i), Some(&label))?;
        }
        legend(&mut c, SeriesLabelPosition::UpperRight)
    }
}

/// Paper Figs. 8–9: overlaid histograms of several named samples over the same `bins` (step
/// outlines over translucent bars), y = share of each sample per bin in %. The first sample is
/// the reference (the data). Each legend entry gives the sample's mean, population sd and
/// histogram mode. Call once for speed and once for tracking error; `x_desc` names the axis
/// with its unit, e.g. `"speed (m/s)"`.
pub fn histogram_comparison(
    title: &str,
    x_desc: &str,
    samples: &[Sample<'_>],
    bins: &Bins,
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    if samples.is_empty() {
        return Err(MetricsError::empty("samples"));
    }
    for s in samples {
        s.validate()?;
    }
    render(
        title,
        size,
        &ComparisonFigure {
            x_desc,
            samples,
            bins,
        },
    )
}
