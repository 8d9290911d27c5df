//! Small figure API over plotters (pure Rust backends, vendored DejaVu Sans font): PNG and
//! SVG.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::AnalysisError;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The vendored font is valid; ignore the (impossible) error rather than panic.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

/// A line series.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Dashed line.
    pub dashed: bool,
    /// Draw circles at the points instead of a line.
    pub markers: bool,
    /// Colour index into the palette (default: the series' position).
    pub color: Option<usize>,
    /// Symmetric vertical error bars, one per point (empty: none; NaN: none for that point).
    pub y_errors: Vec<f64>,
}

impl Series {
    /// The error of point `k` if it has a finite, positive one.
    fn error(&self, k: usize) -> Option<f64> {
        self.y_errors
            .get(k)
            .copied()
            .filter(|e| e.is_finite() && *e > 0.0)
    }
}

/// A shaded band (x, low, high), e.g. an error band.
#[derive(Debug, Clone, Default)]
pub struct Band {
    /// Legend label.
    pub label: String,
    /// (x, low, high).
    pub points: Vec<(f64, f64, f64)>,
}

/// One chart.
#[derive(Debug, Clone, Default)]
pub struct Figure {
    /// Caption.
    pub title: String,
    /// x-axis label (with units).
    pub x_label: String,
    /// y-axis label (with units).
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Lines.
    pub series: Vec<Series>,
    /// Bands, drawn below the lines.
    pub bands: Vec<Band>,
}

/// Compact tick label: at most 4 significant digits, scientific outside [1e-3, 1e4).
fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e4).contains(&a) {
        return format!("{v:.1e}");
    }
    let digits = (3 - a.log10().floor() as i32).max(0) as usize;
    let t = format!("{v:.digits$}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    }
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn plot_err<E: std::fmt::Display>(e: E) -> AnalysisError {
    AnalysisError::Plot(e.to_string())
}

impl Figure {
    fn ranges(&self) -> Option<((f64, f64), (f64, f64))> {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
        let mut add = |x: f64, y: f64| {
            if x.is_finite()
                && y.is_finite()
                && (!self.log_x || x > 0.0)
                && (!self.log_y || y > 0.0)
            {
                xs = (xs.0.min(x), xs.1.max(x));
                ys = (ys.0.min(y), ys.1.max(y));
            }
        };
        for s in &self.series {
            for (k, &(x, y)) in s.points.iter().enumerate() {
                add(x, y);
                if let Some(e) = s.error(k) {
                    add(x, y + e);
                    add(x, y - e);
                }
            }
        }
        for b in &self.bands {
            for &(x, lo, hi) in &b.points {
                add(x, lo);
                add(x, hi);
            }
        }
        if !xs.0.is_finite() {
            return None;
        }
        let pad = |(a, b): (f64, f64), log: bool| {
            if log {
                let (la, lb) = (a.ln(), b.ln());
                let p = ((lb - la) * 0.05).max(0.05);
                ((la - p).exp(), (lb + p).exp())
            } else {
                let p = ((b - a) * 0.05).max(1e-12 * a.abs().max(1.0));
                (a - p, b + p)
            }
        };
        Some((pad(xs, self.log_x), pad(ys, self.log_y)))
    }

    /// Draws into a drawing area.
    pub fn draw_on<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), AnalysisError> {
        register_font();
        let Some(((x0, x1), (y0, y1))) = self.ranges() else {
            return Err(AnalysisError::Plot(format!(
                "figure '{}' has no finite data",
                self.title
            )));
        };
        match (self.log_x, self.log_y) {
            (false, false) => self.draw_with(area, x0..x1, y0..y1),
            (true, false) => self.draw_with(area, (x0..x1).log_scale(), y0..y1),
            (false, true) => self.draw_with(area, x0..x1, (y0..y1).log_scale()),
            (true, true) => self.draw_with(area, (x0..x1).log_scale(), (y0..y1).log_scale()),
        }
    }

    fn draw_with<DB, X, Y>(
        &self,
        area: &DrawingArea<DB, Shift>,
        x: X,
        y: Y,
    ) -> Result<(), AnalysisError>
    where
        DB: DrawingBackend,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(70)
            .build_cartesian_2d(x, y)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(plot_err)?;
        let mut any_label = false;
        for (k, b) in self.bands.iter().enumerate() {
            let c = COLORS[k % COLORS.len()];
            let mut poly: Vec<(f64, f64)> = b.points.iter().map(|p| (p.0, p.2)).collect();
            poly.extend(b.points.iter().rev().map(|p| (p.0, p.1)));
            let fill = c.mix(0.25).filled();
            let elem = chart
                .draw_series(std::iter::once(Polygon::new(poly, fill)))
                .map_err(plot_err)?;
            if !b.label.is_empty() {
                any_label = true;
                elem.label(&b.label).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 18, y + 5)], c.mix(0.25).filled())
                });
            }
        }
        for (k, s) in self.series.iter().enumerate() {
            let c = COLORS[s.color.unwrap_or(k) % COLORS.len()];
            let style = c.stroke_width(2);
            if !s.y_errors.is_empty() {
                let log_y = self.log_y;
                chart
                    .draw_series(s.points.iter().enumerate().filter_map(|(k, &(x, y))| {
                        let e = s.error(k)?;
                        // on a log axis a bar reaching below zero is cut at y/10
                        let lo = if log_y && y - e <= 0.0 {
                            y / 10.0
                        } else {
                            y - e
                        };
                        Some(PathElement::new(
                            vec![(x, lo), (x, y + e)],
                            c.stroke_width(1),
                        ))
                    }))
                    .map_err(plot_err)?;
            }
            let elem = if s.markers {
                chart
                    .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(plot_err)?
            } else if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(s.points.iter().copied(), 8, 5, style))
                    .map_err(plot_err)?
            } else {
                chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), style))
                    .map_err(plot_err)?
            };
            if !s.label.is_empty() {
                any_label = true;
                elem.label(&s.label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            }
        }
        if any_label {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        Ok(())
    }

    /// Saves one chart as PNG.
    pub fn save_png(&self, path: &Path, size: (u32, u32)) -> Result<(), AnalysisError> {
        save_panels_png(std::slice::from_ref(self), 1, path, size)
    }

    /// Saves one chart as SVG.
    pub fn save_svg(&self, path: &Path, size: (u32, u32)) -> Result<(), AnalysisError> {
        save_panels_svg(std::slice::from_ref(self), 1, path, size)
    }
}

/// Saves several charts in a grid with `columns` columns as one SVG (size per panel).
pub fn save_panels_svg(
    figures: &[Figure],
    columns: usize,
    path: &Path,
    panel: (u32, u32),
) -> Result<(), AnalysisError> {
    let columns = columns.max(1);
    let rows = figures.len().div_ceil(columns);
    let root = SVGBackend::new(path, (panel.0 * columns as u32, panel.1 * rows as u32))
        .into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let areas = root.split_evenly((rows, columns));
    for (f, a) in figures.iter().zip(areas.iter()) {
        f.draw_on(a)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Saves several charts in a grid with `columns` columns as one PNG (size per panel).
/// The image is rendered into a temporary file beside `path` and renamed over it once
/// complete (a reader, or a run killed while drawing, never leaves a truncated PNG).
pub fn save_panels_png(
    figures: &[Figure],
    columns: usize,
    path: &Path,
    panel: (u32, u32),
) -> Result<(), AnalysisError> {
    // refuse figures without data before touching the file system
    for f in figures {
        if f.ranges().is_none() {
            return Err(AnalysisError::Plot(format!(
                "figure '{}' has no finite data",
                f.title
            )));
        }
    }
    let columns = columns.max(1);
    let rows = figures.len().div_ceil(columns);
    let size = (panel.0 * columns as u32, panel.1 * rows as u32);
    let mut failure = None;
    let written = saltus_units::fs::replace_with(path, |tmp| {
        // create the file first: an unwritable place gives the OS message, not an encoder's
        if let Err(e) = std::fs::File::create(tmp) {
            return Err(e.to_string());
        }
        let r = draw_panels(figures, columns, rows, tmp, size);
        r.map_err(|e| {
            let text = e.to_string();
            failure = Some(e);
            text
        })
    });
    match (written, failure) {
        (Ok(()), _) => Ok(()),
        (Err(_), Some(e @ AnalysisError::Plot(_))) => Err(e),
        (Err(e), _) => Err(e.into()),
    }
}

fn draw_panels(
    figures: &[Figure],
    columns: usize,
    rows: usize,
    file: &Path,
    size: (u32, u32),
) -> Result<(), AnalysisError> {
    let root = BitMapBackend::new(file, size).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let areas = root.split_evenly((rows, columns));
    for (f, a) in figures.iter().zip(areas.iter()) {
        f.draw_on(a)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}
