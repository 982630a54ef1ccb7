//! Figures of the study, rendered to bytes: PNG (for reading) and SVG (for print), never files.
//!
//! Every figure function takes plain slices (adapters build them from `traces` types), checks
//! them (no empty, unequal or non-finite series: [`MetricsError`]) and draws the same picture
//! twice, once per backend. Text uses the vendored DejaVu Sans ([`FONT_FAMILY`]), registered
//! with plotters on first use, so figures render identically on a machine with no fonts.

mod bands;
mod curves;
mod histograms;
mod horizon;
mod scatter;
mod series;
mod style;
mod timeseries;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;
use std::sync::OnceLock;

use crate::MetricsError;

pub use bands::{Band, band_figure};
pub use curves::{Curve, Panel, curves_figure, panels_figure, strip_figure};
pub use histograms::{histogram_comparison, parameter_distributions};
pub use horizon::horizon_rmse_figure;
pub use scatter::scatter_figure;
pub use series::{Parameter, RunSeries, Sample, Trajectory, Xy, speed_limit_steps};
pub use timeseries::{cohort_speed_figure, cohort_speed_figure_for, prediction_figure, run_figure};

/// Family name under which the vendored font is registered, and which every text uses (also
/// the `font-family` of the SVG's `<text>` elements).
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// DejaVu Sans 2.37, Bitstream Vera licence (`assets/LICENSE-DejaVu.txt`).
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// A rendered figure.
#[derive(Clone, PartialEq, Eq)]
pub struct Figure {
    /// PNG file contents (8-bit RGB).
    pub png: Vec<u8>,
    /// SVG document.
    pub svg: String,
}

impl std::fmt::Debug for Figure {
    // The bytes themselves are noise in a debug print.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Figure")
            .field("png_bytes", &self.png.len())
            .field("svg_chars", &self.svg.len())
            .finish()
    }
}

/// Pixel size of a figure (the SVG uses the same numbers as its user units).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FigureSize {
    width: u32,
    height: u32,
}

impl FigureSize {
    /// Smallest side accepted, px: below this the labels no longer fit.
    pub const MIN_SIDE: u32 = 320;
    /// Largest side accepted, px (bounds the RGB buffer at 4096² × 3 bytes = 48 MiB).
    pub const MAX_SIDE: u32 = 4096;
    /// 1200 × 700 px: readable on a screen and in a report.
    pub const DEFAULT: Self = Self {
        width: 1200,
        height: 700,
    };

    /// A size with both sides in `[MIN_SIDE, MAX_SIDE]`.
    pub fn new(width: u32, height: u32) -> Result<Self, MetricsError> {
        for (field, v) in [("width", width), ("height", height)] {
            if !(Self::MIN_SIDE..=Self::MAX_SIDE).contains(&v) {
                return Err(MetricsError::Invalid {
                    field,
                    value: v.to_string(),
                    reason: "must be within 320..=4096 px",
                });
            }
        }
        Ok(Self { width, height })
    }

    /// Width, px.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, px.
    pub fn height(&self) -> u32 {
        self.height
    }
}

impl Default for FigureSize {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Registers the vendored font once per process (plotters keeps a global font table).
pub(crate) fn ensure_font() -> Result<(), MetricsError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        // "sans-serif" too: plotters falls back to it for anything not given a font.
        [FONT_FAMILY, "sans-serif"]
            .iter()
            .all(|name| register_font(name, FontStyle::Normal, FONT_BYTES).is_ok())
    });
    if ok { Ok(()) } else { Err(MetricsError::Font) }
}

/// Result of drawing on backend `DB`.
pub(crate) type Drawn<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure's body: drawn below the title, once per backend.
pub(crate) trait Draw {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn<DB>;
}

fn draw_titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    body: &impl Draw,
) -> Drawn<DB> {
    root.fill(&WHITE)?;
    let area = root.titled(title, style::text(style::TITLE))?;
    body.draw(&area)?;
    root.present()
}

/// Draws `body` under `title` into a PNG and an SVG of `size`.
pub(crate) fn render(
    title: &str,
    size: FigureSize,
    body: &impl Draw,
) -> Result<Figure, MetricsError> {
    ensure_font()?;
    let (w, h) = (size.width, size.height);
    let err = |backend: &'static str, message: String| MetricsError::Render {
        backend,
        figure: title.to_owned(),
        message,
    };
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw_titled(&root, title, body).map_err(|e| err("PNG", e.to_string()))?;
    }
    let png = encode_png(&rgb, w, h).map_err(|message| MetricsError::Encode {
        figure: title.to_owned(),
        message,
    })?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        draw_titled(&root, title, body).map_err(|e| err("SVG", e.to_string()))?;
    }
    Ok(Figure { png, svg })
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::new();
    // Adaptive filtering suits flat-colour charts: most rows compress to almost nothing.
    PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Adaptive)
        .write_image(rgb, w, h, image::ColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}
