//! SVG figures of the experiments (plotters): line charts with several
//! series, and four-panel joint charts (one panel per joint).

use std::path::Path;

use plotters::prelude::*;

use crane_motions::plot::PlotError;

use crate::error::SimError;

/// One line of a chart.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Dashed line.
    pub dashed: bool,
}

/// Colours used across the figures.
pub const RED: RGBColor = RGBColor(220, 40, 40);
/// Blue.
pub const BLUE: RGBColor = RGBColor(30, 90, 230);
/// Black.
pub const BLACK_: RGBColor = RGBColor(0, 0, 0);
/// Grey.
pub const GREY: RGBColor = RGBColor(150, 150, 150);

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for (a, b) in &s.points {
            if a.is_finite() && b.is_finite() {
                x = (x.0.min(*a), x.1.max(*a));
                y = (y.0.min(*b), y.1.max(*b));
            }
        }
    }
    if !x.0.is_finite() {
        x = (0.0, 1.0);
        y = (0.0, 1.0);
    }
    let pad = ((y.1 - y.0) * 0.08).max(1e-6);
    if x.1 <= x.0 {
        x.1 = x.0 + 1.0;
    }
    (x, (y.0 - pad, y.1 + pad))
}

fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    let (xr, yr) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(PlotError::from)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(PlotError::from)?;
    for s in series {
        let style = s.color.stroke_width(if s.dashed { 2 } else { 1 });
        let color = s.color;
        let drawn = if s.dashed {
            chart.draw_series(DashedLineSeries::new(s.points.iter().copied(), 6, 4, style))
        } else {
            chart.draw_series(LineSeries::new(s.points.iter().copied(), style))
        }
        .map_err(PlotError::from)?;
        if !s.label.is_empty() {
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(PlotError::from)?;
    Ok(())
}

fn save(path: &Path, svg: String) -> Result<(), SimError> {
    crane_motions::output::write_atomically(path, svg.as_bytes()).map_err(SimError::from)
}

/// A single chart.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), SimError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::from)?;
        draw_panel(&root, title, x_label, y_label, series)?;
        root.present().map_err(PlotError::from)?;
    }
    save(path, svg)
}

/// Four panels, one per joint: `series[j]` are the lines of joint j.
pub fn joint_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    series: [Vec<Series>; 4],
) -> Result<(), SimError> {
    let names = [
        "q1 slew [rad]",
        "q2 inner boom [rad]",
        "q3 outer boom [rad]",
        "q4 telescope [m]",
    ];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::from)?;
        let root = root
            .titled(title, ("sans-serif", 22))
            .map_err(PlotError::from)?;
        for ((area, s), name) in root
            .split_evenly((2, 2))
            .iter()
            .zip(series.iter())
            .zip(names)
        {
            draw_panel(area, name, x_label, name, s)?;
        }
        root.present().map_err(PlotError::from)?;
    }
    save(path, svg)
}
