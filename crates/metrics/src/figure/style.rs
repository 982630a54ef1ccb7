//! The shared look: fonts, colours, line styles, axis ranges, and line drawing with a legend.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Drawn, FONT_FAMILY};

/// Font sizes, px (at the default 1200 × 700).
pub(crate) const TITLE: f64 = 30.0;
pub(crate) const TICKS: f64 = 17.0;
pub(crate) const LEGEND: f64 = 18.0;
pub(crate) const PANEL: f64 = 20.0;

/// Text in the vendored font.
pub(crate) fn text(size: f64) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_font().color(&BLACK)
}

/// The measured data: near-black, drawn thickest.
pub(crate) const DATA: RGBColor = RGBColor(20, 20, 20);
/// Reference lines (advisory, limit, zero): mid grey.
pub(crate) const REFERENCE: RGBColor = RGBColor(110, 110, 110);
/// Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), in order of
/// use: blue, vermillion, bluish green, orange, reddish purple, sky blue.
pub(crate) const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(230, 159, 0),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
];

/// The `i`-th series colour (cycling).
pub(crate) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Dash {
    Solid,
    /// Long dashes: 14 px on, 7 off.
    Long,
    /// Short dashes: 5 px on, 5 off.
    Short,
}

/// Line patterns for the `i`-th series (cycling), so that series differ without colour too.
pub(crate) fn dash(i: usize) -> Dash {
    [Dash::Solid, Dash::Long, Dash::Short][i % 3]
}

/// A stroke: colour, opacity, width and pattern.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stroke {
    pub colour: RGBColor,
    pub alpha: f64,
    pub width: u32,
    pub dash: Dash,
}

impl Stroke {
    pub(crate) fn new(colour: RGBColor, width: u32, dash: Dash) -> Self {
        Self {
            colour,
            alpha: 1.0,
            width,
            dash,
        }
    }

    fn shape(&self) -> ShapeStyle {
        self.colour.mix(self.alpha).stroke_width(self.width)
    }
}

/// A Cartesian chart over `f64 × f64`.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws a polyline; with a label, adds it to the legend with its own stroke.
pub(crate) fn line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: Vec<(f64, f64)>,
    stroke: Stroke,
    label: Option<&str>,
) -> Drawn<DB> {
    let shape = stroke.shape();
    // The legend swatch is drawn opaque and at least 2 px so a faint line still reads there.
    let swatch = stroke.colour.stroke_width(stroke.width.max(2));
    let (on, off) = match stroke.dash {
        Dash::Solid => (0, 0),
        Dash::Long => (14, 7),
        Dash::Short => (5, 5),
    };
    let anno = if stroke.dash == Dash::Solid {
        chart.draw_series(LineSeries::new(points, shape))?
    } else {
        chart.draw_series(DashedLineSeries::new(points, on, off, shape))?
    };
    if let Some(label) = label {
        let label = label.to_owned();
        if stroke.dash == Dash::Solid {
            anno.label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 36, y)], swatch));
        } else {
            anno.label(label).legend(move |(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + 36, y)], on, off, swatch)
            });
        }
    }
    Ok(())
}

/// One line of a legend drawn beside the charts.
#[derive(Debug, Clone)]
pub(crate) struct Entry {
    pub label: String,
    pub stroke: Stroke,
}

impl Entry {
    pub(crate) fn new(label: &str, stroke: Stroke) -> Self {
        Self {
            label: label.to_owned(),
            stroke,
        }
    }
}

/// Length of a legend swatch, px.
const SWATCH_PX: i32 = 40;
/// Height of a legend line, px.
const ENTRY_PX: i32 = 28;

/// The charts' area and, to its right, a column wide enough for a legend of `entries`.
pub(crate) fn beside<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let w = area.dim_in_pixel().0;
    // Never more than a third of the width, whatever the labels.
    let legend_w = side_legend_width(area, entries).min(w / 3);
    area.split_horizontally(w - legend_w)
}

/// Width a [`side_legend`] of `entries` needs, px.
pub(crate) fn side_legend_width<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> u32 {
    let font = text(LEGEND);
    let widest = entries
        .iter()
        .map(|e| {
            area.estimate_text_size(&e.label, &font)
                .map_or(0, |(w, _)| w)
        })
        .max()
        .unwrap_or(0);
    widest + SWATCH_PX as u32 + 36
}

/// A legend drawn on its own column `area`, starting `top` px below its top: used where the
/// data fill the whole width of a chart, so no corner is free.
pub(crate) fn side_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    top: i32,
    entries: &[Entry],
) -> Drawn<DB> {
    let font = text(LEGEND).pos(Pos::new(HPos::Left, VPos::Center));
    for (i, e) in entries.iter().enumerate() {
        let y = top + ENTRY_PX / 2 + i as i32 * ENTRY_PX;
        let (x0, x1) = (8, 8 + SWATCH_PX);
        let st = e.stroke.colour.stroke_width(e.stroke.width.max(2));
        match e.stroke.dash {
            Dash::Solid => area.draw(&PathElement::new(vec![(x0, y), (x1, y)], st))?,
            Dash::Long => area.draw(&DashedPathElement::new(vec![(x0, y), (x1, y)], 14, 7, st))?,
            Dash::Short => area.draw(&DashedPathElement::new(vec![(x0, y), (x1, y)], 5, 5, st))?,
        }
        area.draw(&Text::new(e.label.clone(), (x1 + 10, y), font.clone()))?;
    }
    Ok(())
}

/// Grid and axes in the house style, with axis descriptions.
pub(crate) fn mesh<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x_desc: &str,
    y_desc: &str,
) -> Drawn<DB> {
    mesh_with(chart, x_desc, y_desc, (10, 7), TICKS)
}

/// [`mesh`] with a number of tick labels per axis and a tick font size, for small panels.
pub(crate) fn mesh_with<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x_desc: &str,
    y_desc: &str,
    (x_labels, y_labels): (usize, usize),
    ticks: f64,
) -> Drawn<DB> {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style(text(ticks + 4.0))
        .label_style(text(ticks))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .axis_style(RGBColor(80, 80, 80))
        .max_light_lines(1)
        .x_labels(x_labels)
        .y_labels(y_labels)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
}

/// The legend box, top right unless told otherwise.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Drawn<DB> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(text(LEGEND))
        .background_style(WHITE.mix(0.88))
        .border_style(RGBColor(150, 150, 150))
        .margin(12)
        .legend_area_size(44)
        .draw()
}

/// A tick label without trailing noise: `12`, `0.5`, `-1.25`, `1e-5`.
pub(crate) fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

/// `[min, max]` of `values` padded by 5 % of the span on each side; with `include_zero`, the
/// range also reaches 0 (speeds, counts). A degenerate span widens to ±0.5 (or [0, 1] at 0).
pub(crate) fn range(values: impl IntoIterator<Item = f64>, include_zero: bool) -> Range<f64> {
    let (mut lo, mut hi) = values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        (lo, hi) = (0.0, 1.0);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1.0) {
        return if lo == 0.0 {
            0.0..1.0
        } else {
            lo - 0.5..hi + 0.5
        };
    }
    let pad = 0.05 * (hi - lo);
    // Do not pad a zero bound below (or above) zero: speeds and counts start at the axis.
    let lo_p = if include_zero && lo == 0.0 {
        0.0
    } else {
        lo - pad
    };
    let hi_p = if include_zero && hi == 0.0 {
        0.0
    } else {
        hi + pad
    };
    lo_p..hi_p
}

/// Space the chart builders of this module leave below and around the plotting area, px.
pub(crate) const CHART_FRAME_PX: u32 = 52 + 16;

/// Raises the top of `y` so that a top-corner legend of `entries` lines fits above the data on
/// a plotting area `plot_px` high (the share is capped at 45 %).
pub(crate) fn headroom(y: Range<f64>, entries: usize, plot_px: u32) -> Range<f64> {
    let legend_px = entries as f64 * (LEGEND + 6.0) + 40.0;
    let share = (legend_px / f64::from(plot_px.max(1))).min(0.45);
    y.start..y.start + (y.end - y.start) / (1.0 - share)
}

/// `v` to `digits` significant digits (at most 6 decimals), for statistics of any scale.
pub(crate) fn sig(v: f64, digits: i32) -> String {
    if v == 0.0 || !v.is_finite() {
        return crate::table::fmt_num(v, 0);
    }
    let decimals = (digits - 1 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    crate::table::fmt_num(v, decimals)
}

/// `[min, max]` of `values` without padding (time and position axes start where the data do);
/// a degenerate span widens to ±0.5.
pub(crate) fn span(values: impl IntoIterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        0.0..1.0
    } else if hi > lo {
        lo..hi
    } else {
        lo - 0.5..hi + 0.5
    }
}

/// Keeps at most about `4 · buckets` points: per run of consecutive points, the first, the
/// lowest, the highest and the last, in their order. At a bucket of a few pixels the drawn line
/// looks the same, and the SVG stays small.
pub(crate) fn decimate(x: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    if buckets == 0 || n <= 4 * buckets {
        return x.iter().copied().zip(y.iter().copied()).collect();
    }
    let mut out = Vec::with_capacity(4 * buckets);
    for b in 0..buckets {
        let (s, e) = (b * n / buckets, (b + 1) * n / buckets);
        if s >= e {
            continue;
        }
        let (mut lo, mut hi) = (s, s);
        for i in s..e {
            if y[i] < y[lo] {
                lo = i;
            }
            if y[i] > y[hi] {
                hi = i;
            }
        }
        let mut keep = [s, lo, hi, e - 1];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for i in keep {
            if i != last {
                out.push((x[i], y[i]));
                last = i;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    //! Range padding, tick text and decimation.

    use super::*;

    #[test]
    fn ranges_pad_and_include_zero() {
        let r = range([2.0, 12.0], true);
        assert_eq!(r.start, 0.0);
        assert!((r.end - 12.6).abs() < 1e-12);
        let r = range([-2.0, 2.0], false);
        assert!((r.start + 2.2).abs() < 1e-12 && (r.end - 2.2).abs() < 1e-12);
        assert_eq!(range([3.0, 3.0], false), 2.5..3.5);
        assert_eq!(range([0.0], true), 0.0..1.0);
        let r = range([], false);
        assert!((r.start + 0.05).abs() < 1e-12 && (r.end - 1.05).abs() < 1e-12);
    }

    #[test]
    fn headroom_and_significant_digits() {
        // 3 entries: 3·24 + 40 = 112 px of 400 → 28 %; 0..10 becomes 0..10/0.72.
        let r = headroom(0.0..10.0, 3, 400);
        assert!(r.start == 0.0 && (r.end - 10.0 / 0.72).abs() < 1e-9);
        assert!((headroom(0.0..1.0, 20, 100).end - 1.0 / 0.55).abs() < 1e-12);
        assert_eq!(sig(6.5234, 3), "6.52");
        assert_eq!(sig(0.001234, 3), "0.00123");
        assert_eq!(sig(1234.7, 3), "1235");
        assert_eq!(sig(0.0, 3), "0");
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(10.0), "10");
        assert_eq!(tick(0.5), "0.5");
        assert_eq!(tick(-1.25), "-1.25");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(2e-5), "2.0e-5");
    }

    #[test]
    fn decimation_keeps_extremes_in_order() {
        let x: Vec<f64> = (0..1000).map(f64::from).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|&v| if v == 437.0 { 99.0 } else { v % 7.0 })
            .collect();
        let d = decimate(&x, &y, 10);
        assert!(d.len() <= 40);
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(d.contains(&(437.0, 99.0)));
        assert_eq!(d.first(), Some(&(0.0, 0.0)));
        assert_eq!(d.last(), Some(&(999.0, 999.0 % 7.0)));
        assert_eq!(decimate(&x[..5], &y[..5], 10).len(), 5);
    }
}
