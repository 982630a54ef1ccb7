//! Error against lead time: grouped bars of RMSE per horizon step for several models.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::series::Sample;
use super::style::{CHART_FRAME_PX, TICKS, colour, headroom, legend, text, tick};
use super::{Draw, Drawn, Figure, FigureSize, render};
use crate::MetricsError;
use crate::table::fmt_num;

/// Bars are labelled with their values up to this many bars in all.
const MAX_LABELLED_BARS: usize = 40;

struct HorizonFigure<'a> {
    y_desc: &'a str,
    step_s: f64,
    models: &'a [Sample<'a>],
}

impl Draw for HorizonFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let steps = self.models[0].values.len();
        let m = self.models.len();
        let top = self
            .models
            .iter()
            .flat_map(|s| s.values)
            .copied()
            .fold(0.0, f64::max);
        // Step k (1-based) sits at x = k; its group of bars fills 80 % of the unit.
        let x = 0.5..steps as f64 + 0.5;
        let plot_px = area.dim_in_pixel().1.saturating_sub(CHART_FRAME_PX);
        // Room for the value labels (about 6 %) and the legend.
        let y = headroom(0.0..(top * 1.06).max(f64::MIN_POSITIVE), m, plot_px);
        let mut c = ChartBuilder::on(area)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(x, y)?;
        let step_s = self.step_s;
        let lead = move |v: &f64| {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 1.0 && k <= steps as f64 {
                tick(k * step_s)
            } else {
                String::new()
            }
        };
        c.configure_mesh()
            .x_desc("lead time (s)")
            .y_desc(self.y_desc)
            .axis_desc_style(text(TICKS + 4.0))
            .label_style(text(TICKS))
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(240, 240, 240))
            .axis_style(RGBColor(80, 80, 80))
            .max_light_lines(1)
            .disable_x_mesh()
            .x_labels(steps.min(20) + 1)
            .y_labels(7)
            .x_label_formatter(&lead)
            .y_label_formatter(&|v| tick(*v))
            .draw()?;
        let w = 0.8 / m as f64;
        let labelled = steps * m <= MAX_LABELLED_BARS;
        for (j, model) in self.models.iter().enumerate() {
            let fill = colour(j);
            let rects = model.values.iter().enumerate().map(move |(k, &v)| {
                let x0 = (k + 1) as f64 - 0.4 + j as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w, v)], fill.filled())
            });
            c.draw_series(rects)?
                .label(model.name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 7), (x + 28, y + 7)], fill.filled()));
            if labelled {
                let texts = model.values.iter().enumerate().map(move |(k, &v)| {
                    let xc = (k + 1) as f64 - 0.4 + (j as f64 + 0.5) * w;
                    let style = text(14.0).pos(Pos::new(HPos::Center, VPos::Bottom));
                    Text::new(fmt_num(v, 2), (xc, v), style)
                });
                c.draw_series(texts)?;
            }
        }
        legend(&mut c, SeriesLabelPosition::UpperLeft)
    }
}

/// Grouped bars of an error per horizon step (for example [`crate::rmse_per_step`]) for
/// several models: `models[j].values[k]` is model `j`'s error at lead time `(k + 1) · step_s`.
/// Every model needs the same number of steps; values must be finite and ≥ 0.
pub fn horizon_rmse_figure(
    title: &str,
    y_desc: &str,
    step_s: f64,
    models: &[Sample<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    let Some(first) = models.first() else {
        return Err(MetricsError::empty("models"));
    };
    if !(step_s.is_finite() && step_s > 0.0) {
        return Err(MetricsError::Invalid {
            field: "step_s",
            value: step_s.to_string(),
            reason: "must be finite and > 0",
        });
    }
    for s in models {
        s.validate()?;
        if s.values.len() != first.values.len() {
            return Err(MetricsError::lengths(
                format!("steps of '{}' vs '{}'", s.name, first.name),
                s.values.len(),
                first.values.len(),
            ));
        }
        if let Some(index) = s.values.iter().position(|&v| v < 0.0) {
            return Err(MetricsError::Invalid {
                field: "per-step error",
                value: format!(
                    "{} (model '{}', step {})",
                    s.values[index],
                    s.name,
                    index + 1
                ),
                reason: "an error magnitude must be ≥ 0",
            });
        }
    }
    render(
        title,
        size,
        &HorizonFigure {
            y_desc,
            step_s,
            models,
        },
    )
}
