//! A scatter chart: named groups of points `(x, y)` on one chart, a colour and a marker shape
//! per group, with a legend beside it (for example energy against travel time per driver and
//! advisory).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::series::check_xy;
use super::style::{Dash, Entry, Stroke, colour, mesh, range, side_legend, side_legend_width};
use super::{Curve, Draw, Drawn, Figure, FigureSize, render};
use crate::MetricsError;

/// Marker radius, px.
const RADIUS: i32 = 6;

struct ScatterFigure<'a> {
    x_desc: &'a str,
    y_desc: &'a str,
    groups: &'a [Curve<'a>],
}

impl Draw for ScatterFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let entries: Vec<Entry> = self
            .groups
            .iter()
            .enumerate()
            .map(|(i, g)| Entry::new(g.name, Stroke::new(colour(i), 6, Dash::Solid)))
            .collect();
        let w = area.dim_in_pixel().0;
        let legend_w = side_legend_width(area, &entries).min(w / 3);
        let (main, side) = area.split_horizontally(w - legend_w);
        let x = range(
            self.groups.iter().flat_map(|g| g.xy.x.iter().copied()),
            false,
        );
        let y = range(
            self.groups.iter().flat_map(|g| g.xy.y.iter().copied()),
            false,
        );
        let mut c = ChartBuilder::on(&main)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(x, y)?;
        mesh(&mut c, self.x_desc, self.y_desc)?;
        for (i, g) in self.groups.iter().enumerate() {
            let col = colour(i);
            let pts = g.xy.x.iter().copied().zip(g.xy.y.iter().copied());
            // Shapes alternate so that groups differ without colour too.
            match i % 3 {
                0 => {
                    c.draw_series(pts.map(|p| Circle::new(p, RADIUS, col.mix(0.8).filled())))?;
                }
                1 => {
                    c.draw_series(
                        pts.map(|p| TriangleMarker::new(p, RADIUS + 1, col.mix(0.8).filled())),
                    )?;
                }
                _ => {
                    c.draw_series(pts.map(|p| Cross::new(p, RADIUS, col.stroke_width(3))))?;
                }
            }
        }
        side_legend(&side, 8, &entries)
    }
}

/// Named groups of points on one chart with a legend beside it, each group its own colour and
/// marker. At least one group; each non-empty, finite, its `x` and `y` of equal length.
pub fn scatter_figure(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    groups: &[Curve<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    if groups.is_empty() {
        return Err(MetricsError::empty("scatter groups"));
    }
    for g in groups {
        check_xy(&format!("group '{}'", g.name), g.xy.x, g.xy.y)?;
    }
    render(
        title,
        size,
        &ScatterFigure {
            x_desc,
            y_desc,
            groups,
        },
    )
}
