//! Traces over time or position: one run (Fig. 3), the cohort (Fig. 4), predictions (Fig. 7).

use plotters::coord::Shift;
use plotters::prelude::*;
use traces::{Route, Run};

use super::series::{RunSeries, Trajectory, Xy, check_xy, speed_limit_steps};
use super::style::{
    CHART_FRAME_PX, Chart, DATA, Dash, Entry, REFERENCE, Stroke, beside, colour, dash, decimate,
    headroom, legend, line, mesh, range, side_legend, span,
};
use super::{Draw, Drawn, Figure, FigureSize, render};
use crate::MetricsError;

/// Buckets for [`decimate`]: a few pixels each at the default width.
const BUCKETS: usize = 600;
/// Share of the height given to the upper (speed) panel of two-panel figures.
const UPPER_SHARE: f64 = 0.58;

const T_DESC: &str = "time (s)";
const V_DESC: &str = "speed (m/s)";
const E_DESC: &str = "tracking error v − v_ref (m/s)";

/// A chart in the house layout on `area`.
fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    ChartBuilder::on(area)
        .margin(8)
        .margin_right(28)
        .x_label_area_size(52)
        .y_label_area_size(78)
        .build_cartesian_2d(x, y)
}

/// Legend lines start this far below the top of their panel, px (level with the plot's top).
const LEGEND_TOP_PX: i32 = 8;

/// Upper and lower panel of `area`.
fn panels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let h = f64::from(area.dim_in_pixel().1);
    area.split_vertically((h * UPPER_SHARE).round() as i32)
}

/// A thin grey line at y = 0 across the chart.
fn zero_line<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, x: &std::ops::Range<f64>) -> Drawn<DB> {
    line(
        chart,
        vec![(x.start, 0.0), (x.end, 0.0)],
        Stroke::new(REFERENCE, 1, Dash::Solid),
        None,
    )
}

struct RunFigure<'a>(&'a RunSeries<'a>);

impl Draw for RunFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let d = self.0;
        let limit = Stroke::new(REFERENCE, 2, Dash::Short);
        let advisory = Stroke::new(colour(1), 2, Dash::Long);
        let speed = Stroke::new(DATA, 2, Dash::Solid);
        let error = Stroke::new(colour(0), 2, Dash::Solid);
        let mut upper_entries = vec![Entry::new("speed", speed), Entry::new("advisory", advisory)];
        if d.v_limit_mps.is_some() {
            upper_entries.push(Entry::new("speed limit", limit));
        }
        let lower_entries = [Entry::new("tracking error", error)];
        let all: Vec<Entry> = upper_entries
            .iter()
            .chain(&lower_entries)
            .cloned()
            .collect();
        let (main, side) = beside(area, &all);
        let (upper, lower) = panels(&main);

        let x = span(d.t_s.iter().copied());
        let speeds = d
            .v_mps
            .iter()
            .chain(d.v_ref_mps)
            .chain(d.v_limit_mps.unwrap_or_default());
        let mut c = chart(&upper, x.clone(), range(speeds.copied(), true))?;
        mesh(&mut c, T_DESC, V_DESC)?;
        if let Some(l) = d.v_limit_mps {
            line(&mut c, decimate(d.t_s, l, BUCKETS), limit, None)?;
        }
        line(
            &mut c,
            decimate(d.t_s, d.v_ref_mps, BUCKETS),
            advisory,
            None,
        )?;
        line(&mut c, decimate(d.t_s, d.v_mps, BUCKETS), speed, None)?;

        let mut c = chart(&lower, x.clone(), range(d.err_mps.iter().copied(), true))?;
        mesh(&mut c, T_DESC, E_DESC)?;
        zero_line(&mut c, &x)?;
        line(&mut c, decimate(d.t_s, d.err_mps, BUCKETS), error, None)?;

        side_legend(&side, LEGEND_TOP_PX, &upper_entries)?;
        let lower_top = upper.dim_in_pixel().1 as i32 + LEGEND_TOP_PX;
        side_legend(&side, lower_top, &lower_entries)
    }
}

/// Paper Fig. 3: one run's speed, advisory (and speed limit, when given) over time in the upper
/// panel; its tracking error `v − v_ref` over time in the lower panel.
pub fn run_figure(
    title: &str,
    run: &RunSeries<'_>,
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    run.validate()?;
    render(title, size, &RunFigure(run))
}

struct CohortFigure<'a> {
    runs: &'a [Xy<'a>],
    limit: Xy<'a>,
}

impl Draw for CohortFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let xs = self.runs.iter().flat_map(|r| r.x).chain(self.limit.x);
        let ys = self.runs.iter().flat_map(|r| r.y).chain(self.limit.y);
        let plot_px = area.dim_in_pixel().1.saturating_sub(CHART_FRAME_PX);
        let y = headroom(range(ys.copied(), true), 2, plot_px);
        let mut c = chart(area, span(xs.copied()), y)?;
        mesh(&mut c, "position (m)", V_DESC)?;
        // Many overlapping runs: faint enough that the density shows, never invisible.
        let alpha = (8.0 / self.runs.len() as f64).clamp(0.12, 0.6);
        let label = format!("runs (n = {})", self.runs.len());
        for (i, r) in self.runs.iter().enumerate() {
            let s = Stroke {
                alpha,
                ..Stroke::new(colour(0), 1, Dash::Solid)
            };
            let l = (i == 0).then_some(label.as_str());
            line(&mut c, decimate(r.x, r.y, BUCKETS / 2), s, l)?;
        }
        let s = Stroke::new(DATA, 3, Dash::Solid);
        line(
            &mut c,
            self.limit
                .x
                .iter()
                .copied()
                .zip(self.limit.y.iter().copied())
                .collect(),
            s,
            Some("speed limit"),
        )?;
        legend(&mut c, SeriesLabelPosition::UpperRight)
    }
}

/// Paper Fig. 4: every run's speed over position (thin, translucent) with the speed limit over
/// position (thick). `runs[i]` is `(x_m, v_mps)`; the limit is any curve, typically
/// [`speed_limit_steps`].
pub fn cohort_speed_figure(
    title: &str,
    runs: &[Xy<'_>],
    speed_limit: Xy<'_>,
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    if runs.is_empty() {
        return Err(MetricsError::empty("runs"));
    }
    for (i, r) in runs.iter().enumerate() {
        check_xy(&format!("run {i}"), r.x, r.y)?;
    }
    check_xy("speed limit", speed_limit.x, speed_limit.y)?;
    render(
        title,
        size,
        &CohortFigure {
            runs,
            limit: speed_limit,
        },
    )
}

/// [`cohort_speed_figure`] from runs and the route they were driven on.
pub fn cohort_speed_figure_for(
    title: &str,
    runs: &[Run],
    route: &Route,
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    let curves: Vec<Xy<'_>> = runs.iter().map(Xy::position_speed).collect();
    let (x, v) = speed_limit_steps(route);
    cohort_speed_figure(title, &curves, Xy::new(&x, &v), size)
}

struct PredictionFigure<'a> {
    data: &'a Trajectory<'a>,
    advisory: Option<Xy<'a>>,
    predictions: &'a [Trajectory<'a>],
}

impl PredictionFigure<'_> {
    fn all(&self) -> impl Iterator<Item = &Trajectory<'_>> {
        std::iter::once(self.data).chain(self.predictions)
    }
}

impl Draw for PredictionFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        let d = self.data;
        let adv_stroke = Stroke::new(REFERENCE, 2, Dash::Short);
        // The data thickest, so the predictions are read against it.
        let data_stroke = Stroke::new(DATA, 3, Dash::Solid);
        let strokes: Vec<Stroke> = (0..self.predictions.len())
            .map(|i| Stroke::new(colour(i), 2, dash(i)))
            .collect();
        let mut entries = vec![Entry::new(d.name, data_stroke)];
        entries.extend(
            self.predictions
                .iter()
                .zip(&strokes)
                .map(|(p, &s)| Entry::new(p.name, s)),
        );
        if self.advisory.is_some() {
            entries.push(Entry::new("advisory", adv_stroke));
        }
        let (main, side) = beside(area, &entries);
        let (upper, lower) = panels(&main);

        let x = span(self.all().flat_map(|t| t.t_s).copied());
        let adv = self.advisory.map(|a| a.y).unwrap_or_default();
        let speeds = self.all().flat_map(|t| t.v_mps).chain(adv);
        let mut c = chart(&upper, x.clone(), range(speeds.copied(), true))?;
        mesh(&mut c, T_DESC, V_DESC)?;
        if let Some(a) = self.advisory {
            line(&mut c, decimate(a.x, a.y, BUCKETS), adv_stroke, None)?;
        }
        line(&mut c, decimate(d.t_s, d.v_mps, BUCKETS), data_stroke, None)?;
        for (p, &s) in self.predictions.iter().zip(&strokes) {
            line(&mut c, decimate(p.t_s, p.v_mps, BUCKETS), s, None)?;
        }

        let errs = self.all().flat_map(|t| t.err_mps).copied();
        let mut c = chart(&lower, x.clone(), range(errs, true))?;
        mesh(&mut c, T_DESC, E_DESC)?;
        zero_line(&mut c, &x)?;
        line(
            &mut c,
            decimate(d.t_s, d.err_mps, BUCKETS),
            data_stroke,
            None,
        )?;
        for (p, &s) in self.predictions.iter().zip(&strokes) {
            line(&mut c, decimate(p.t_s, p.err_mps, BUCKETS), s, None)?;
        }
        // One legend for both panels: they share the strokes.
        side_legend(&side, LEGEND_TOP_PX, &entries)
    }
}

/// Paper Fig. 7: the data against several named predictions over time for one run; speed (with
/// the advisory, when given) in the upper panel, tracking error in the lower one. Each
/// trajectory keeps its own time axis. No prediction at all draws the data alone.
pub fn prediction_figure(
    title: &str,
    data: &Trajectory<'_>,
    advisory: Option<Xy<'_>>,
    predictions: &[Trajectory<'_>],
    size: FigureSize,
) -> Result<Figure, MetricsError> {
    data.validate()?;
    for p in predictions {
        p.validate()?;
    }
    if let Some(a) = advisory {
        check_xy("advisory", a.x, a.y)?;
    }
    render(
        title,
        size,
        &PredictionFigure {
            data,
            advisory,
            predictions,
        },
    )
}
