//! Three general figures: named curves over one axis (for example cumulative energy against
//! position), a grid of such panels sharing one legend (for example every test run's drives in
//! time and in position), and a strip chart of one value per member of several groups with
//! each group's mean (for example each participant's runs).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::series::{Sample, Xy, check_xy};
use super::style::{
    DATA, Dash, Entry, PANEL, REFERENCE, Stroke, TICKS, beside, colour, dash, decimate, line, mesh,
    range, side_legend, span, text, tick,
};
use super::{Draw, Drawn, Figure, FigureSize, render};
use crate::MetricsError;

/// Buckets for [`decimate`]: a few pixels each at the default width.
const BUCKETS: usize = 600;

/// One named curve of a [`curves_figure`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curve<'a> {
    /// Legend label.
    pub name: &'a str,
    /// The points.
    pub xy: Xy<'a>,
}

impl<'a> Curve<'a> {
    /// A named curve.
    pub fn new(name: &'a str, xy: Xy<'a>) -> Self {
        Self { name, xy }
    }
}

/// The strokes and legend entries of curves whose first is the data: near-black, solid and
/// `data_width` px wide; the others take the palette and a dash pattern each, so that they
/// differ without colour too.
fn data_first(curves: &[Curve<'_>], data_width: u32) -> (Vec<Stroke>, Vec<Entry>) {
    let strokes: Vec<Stroke> = (0..curves.len())
        .map(|i| {
            if i == 0 {
                Stroke::new(DATA, data_width, Dash::Solid)
            } else {
                Stroke::new(colour(i - 1), 2, dash(i))
            }
        })
        .collect();
    let entries = curves
        .iter()
        .zip(&strokes)
        .map(|(c, &s)| Entry::new(c.name, s))
        .collect();
    (strokes, entries)
}

struct CurvesFigure<'a> {
    x_desc: &'a str,
    y_desc: &'a str,
    curves: &'a [Curve<'a>],
}

impl Draw for CurvesFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let (strokes, entries) = data_first(self.curves, 3);
        let (main, side) = beside(area, &entries);
        let x = span(self.curves.iter().flat_map(|c| c.xy.x.iter().copied()));
        let y = range(
            self.curves.iter().flat_map(|c| c.xy.y.iter().copied()),
            true,
        );
        let mut c = ChartBuilder::on(&main)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(x, y)?;
        mesh(&mut c, self.x_desc, self.y_desc)?;
        // Drawn last to first so that the data lie on top.
        for (curve, &stroke) in self.curves.iter().zip(&strokes).rev() {
            line(
                &mut c,
                decimate(curve.xy.x, curve.xy.y, BUCKETS),
                stroke,
                None,
            )?;
        }
        side_legend(&side, 8, &entries)
    }
}

/// Named curves `y(x)` on one chart with a legend beside it; the first curve is drawn as the
/// data (black, thickest), the others in distinct colours and dash patterns. At least one curve;
/// each non-empty, finite, its `x` and `y` of equal length.
pub fn curves_figure(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    curves: &[Curve<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    if curves.is_empty() {
        return Err(MetricsError::empty("curves"));
    }
    for c in curves {
        check_xy(&format!("curve '{}'", c.name), c.xy.x, c.xy.y)?;
    }
    render(
        title,
        size,
        &CurvesFigure {
            x_desc,
            y_desc,
            curves,
        },
    )
}

/// One panel of a [`panels_figure`]: its caption, axis descriptions and curves (the same
/// names, in the same order, in every panel: they share the legend).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Panel<'a> {
    /// Caption above the panel.
    pub caption: &'a str,
    /// Description of the x axis.
    pub x_desc: &'a str,
    /// Description of the y axis.
    pub y_desc: &'a str,
    /// The curves; the first is the data.
    pub curves: &'a [Curve<'a>],
}

struct PanelsFigure<'a> {
    columns: usize,
    panels: &'a [Panel<'a>],
}

impl Draw for PanelsFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let (strokes, entries) = data_first(self.panels[0].curves, 2);
        let (main, side) = beside(area, &entries);
        let rows = self.panels.len().div_ceil(self.columns);
        let cells = main.split_evenly((rows, self.columns));
        let buckets = BUCKETS / self.columns;
        for (panel, cell) in self.panels.iter().zip(&cells) {
            let x = span(panel.curves.iter().flat_map(|c| c.xy.x.iter().copied()));
            let y = range(
                panel.curves.iter().flat_map(|c| c.xy.y.iter().copied()),
                true,
            );
            let mut c = ChartBuilder::on(cell)
                .caption(panel.caption, text(PANEL))
                .margin(6)
                .margin_right(18)
                .x_label_area_size(44)
                .y_label_area_size(64)
                .build_cartesian_2d(x, y)?;
            mesh(&mut c, panel.x_desc, panel.y_desc)?;
            for (curve, &stroke) in panel.curves.iter().zip(&strokes).rev() {
                line(
                    &mut c,
                    decimate(curve.xy.x, curve.xy.y, buckets),
                    stroke,
                    None,
                )?;
            }
        }
        side_legend(&side, 8, &entries)
    }
}

/// Panels of named curves in a grid of `columns` columns (filled row by row), with one legend
/// beside them: every panel has the same curve names in the same order, the first drawn as the
/// data. At least one panel and one curve; each curve non-empty, finite, its `x` and `y` of
/// equal length; `columns` from 1 to the number of panels.
pub fn panels_figure(
    title: &str,
    columns: usize,
    panels: &[Panel<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    let Some(first) = panels.first() else {
        return Err(MetricsError::empty("panels"));
    };
    if first.curves.is_empty() {
        return Err(MetricsError::empty("curves"));
    }
    if columns == 0 || columns > panels.len() {
        return Err(MetricsError::Invalid {
            field: "columns",
            value: columns.to_string(),
            reason: "a grid needs 1 to as many columns as it has panels",
        });
    }
    for p in panels {
        let names = p.curves.iter().map(|c| c.name);
        if p.curves.len() != first.curves.len() || !names.eq(first.curves.iter().map(|c| c.name)) {
            return Err(MetricsError::Invalid {
                field: "panels",
                value: format!("{}: {} curves", p.caption, p.curves.len()),
                reason: "every panel needs the first panel's curve names, in its order",
            });
        }
        for c in p.curves {
            check_xy(
                &format!("{}: curve '{}'", p.caption, c.name),
                c.xy.x,
                c.xy.y,
            )?;
        }
    }
    render(title, size, &PanelsFigure { columns, panels })
}

struct StripFigure<'a> {
    y_desc: &'a str,
    groups: &'a [Sample<'a>],
}

/// Half the width of a group's mean bar, in group units.
const MEAN_HALF_WIDTH: f64 = 0.32;
/// Largest spread of a group's points about its centre, in group units.
const JITTER: f64 = 0.18;

impl Draw for StripFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let n = self.groups.len();
        let x = -0.5..n as f64 - 0.5;
        let y = range(
            self.groups.iter().flat_map(|g| g.values.iter().copied()),
            true,
        );
        // Group labels are set at an angle when many groups share the axis.
        let rotate = n > 12;
        let mut c = ChartBuilder::on(area)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(if rotate { 90 } else { 52 })
            .y_label_area_size(78)
            .build_cartesian_2d(x.clone(), y)?;
        let names: Vec<&str> = self.groups.iter().map(|g| g.name).collect();
        let label = move |v: &f64| {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < names.len() {
                names[k as usize].to_owned()
            } else {
                String::new()
            }
        };
        let tick_style = if rotate {
            text(TICKS - 3.0).transform(FontTransform::Rotate270)
        } else {
            text(TICKS)
        };
        c.configure_mesh()
            .y_desc(self.y_desc)
            .axis_desc_style(text(TICKS + 4.0))
            .label_style(text(TICKS))
            .x_label_style(tick_style)
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(240, 240, 240))
            .axis_style(RGBColor(80, 80, 80))
            .max_light_lines(1)
            .disable_x_mesh()
            .x_labels(n + 1)
            .y_labels(7)
            .x_label_formatter(&label)
            .y_label_formatter(&|v| tick(*v))
            .draw()?;
        line(
            &mut c,
            vec![(x.start, 0.0), (x.end, 0.0)],
            Stroke::new(REFERENCE, 1, Dash::Solid),
            None,
        )?;
        let point = colour(0);
        let mean = colour(1);
        for (k, g) in self.groups.iter().enumerate() {
            let m = g.values.len();
            // Points spread evenly across the group's slot, in the order given: deterministic,
            // and no two points of a group on top of each other.
            let dots = g.values.iter().enumerate().map(move |(i, &v)| {
                let off = if m > 1 {
                    JITTER * (2.0 * i as f64 / (m - 1) as f64 - 1.0)
                } else {
                    0.0
                };
                Circle::new((k as f64 + off, v), 5, point.mix(0.85).filled())
            });
            c.draw_series(dots)?;
            let avg = g.values.iter().sum::<f64>() / m as f64;
            let xc = k as f64;
            c.draw_series(std::iter::once(PathElement::new(
                vec![(xc - MEAN_HALF_WIDTH, avg), (xc + MEAN_HALF_WIDTH, avg)],
                mean.stroke_width(3),
            )))?;
        }
        // A key in the top left corner: what a dot and a bar are.
        let font = text(TICKS).pos(Pos::new(HPos::Left, VPos::Center));
        let (px, py) = (96, 24);
        area.draw(&Circle::new((px, py), 5, point.filled()))?;
        area.draw(&Text::new("one run", (px + 14, py), font.clone()))?;
        area.draw(&PathElement::new(
            vec![(px + 110, py), (px + 140, py)],
            mean.stroke_width(3),
        ))?;
        area.draw(&Text::new("mean", (px + 150, py), font))
    }
}

/// A strip chart: group `k` (named on the x axis) shows one dot per value and a bar at the
/// group's mean, with a line at 0. At least one group; every group non-empty and finite.
pub fn strip_figure(
    title: &str,
    y_desc: &str,
    groups: &[Sample<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    if groups.is_empty() {
        return Err(MetricsError::empty("groups"));
    }
    for g in groups {
        g.validate()?;
    }
    render(title, size, &StripFigure { y_desc, groups })
}
