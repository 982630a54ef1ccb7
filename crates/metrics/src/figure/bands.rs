//! A forecast with its prediction bands over time: the outcome, the forecast centre, and
//! shaded intervals (for example 90 % under 50 %), one chart with a legend beside it.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::series::check_xy;
use super::style::{
    DATA, Dash, Entry, Stroke, colour, line, mesh, range, side_legend, side_legend_width, span,
};
use super::{Draw, Drawn, Figure, FigureSize, render};
use crate::MetricsError;

/// One shaded band of a [`band_figure`]: lower and upper ends at the figure's times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band<'a> {
    /// Legend label.
    pub name: &'a str,
    /// Lower ends.
    pub lo: &'a [f64],
    /// Upper ends.
    pub hi: &'a [f64],
}

struct BandFigure<'a> {
    x_desc: &'a str,
    y_desc: &'a str,
    t: &'a [f64],
    actual: &'a [f64],
    center: &'a [f64],
    bands: &'a [Band<'a>],
}

/// Opacity of a band's fill; bands drawn later lie on top and look darker.
const FILL_ALPHA: f64 = 0.25;

impl Draw for BandFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let data = Stroke::new(DATA, 3, Dash::Solid);
        let fc = Stroke::new(colour(0), 2, Dash::Long);
        let mut entries = vec![Entry::new("recorded", data), Entry::new("forecast", fc)];
        for (i, b) in self.bands.iter().enumerate() {
            entries.push(Entry::new(
                b.name,
                Stroke::new(colour(1 + i), 8, Dash::Solid),
            ));
        }
        let w = area.dim_in_pixel().0;
        let legend_w = side_legend_width(area, &entries).min(w / 3);
        let (main, side) = area.split_horizontally(w - legend_w);
        let x = span(self.t.iter().copied());
        let y = range(
            self.bands
                .iter()
                .flat_map(|b| b.lo.iter().chain(b.hi))
                .chain(self.actual)
                .copied(),
            true,
        );
        let mut c = ChartBuilder::on(&main)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(x, y)?;
        mesh(&mut c, self.x_desc, self.y_desc)?;
        for (i, b) in self.bands.iter().enumerate() {
            let mut pts: Vec<(f64, f64)> =
                self.t.iter().copied().zip(b.hi.iter().copied()).collect();
            pts.extend(self.t.iter().copied().zip(b.lo.iter().copied()).rev());
            c.draw_series(std::iter::once(Polygon::new(
                pts,
                colour(1 + i).mix(FILL_ALPHA).filled(),
            )))?;
        }
        let xy = |y: &[f64]| self.t.iter().copied().zip(y.iter().copied()).collect();
        line(&mut c, xy(self.center), fc, None)?;
        line(&mut c, xy(self.actual), data, None)?;
        side_legend(&side, 8, &entries)
    }
}

/// A forecast `center(t)` with shaded `bands` and the outcome `actual(t)`, all at times `t`,
/// with axis descriptions `[x, y]`; every series non-empty, finite and as long as `t`, every
/// band's `lo ≤ hi`.
pub fn band_figure(
    title: &str,
    [x_desc, y_desc]: [&str; 2],
    t: &[f64],
    actual: &[f64],
    center: &[f64],
    bands: &[Band<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    check_xy("actual", t, actual)?;
    check_xy("forecast", t, center)?;
    for b in bands {
        check_xy(&format!("band '{}' (lo)", b.name), t, b.lo)?;
        check_xy(&format!("band '{}' (hi)", b.name), t, b.hi)?;
        if let Some(i) = b.lo.iter().zip(b.hi).position(|(l, h)| l > h) {
            return Err(MetricsError::Invalid {
                field: "band",
                value: format!("'{}' at index {i}: lo {} > hi {}", b.name, b.lo[i], b.hi[i]),
                reason: "lower end above upper end",
            });
        }
    }
    render(
        title,
        size,
        &BandFigure {
            x_desc,
            y_desc,
            t,
            actual,
            center,
            bands,
        },
    )
}
