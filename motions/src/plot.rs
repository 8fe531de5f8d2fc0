//! The phase-plane picture of the paper's Fig. 4, as SVG (plotters): the
//! forbidden region above the velocity envelope shaded, each joint's limit
//! curve, the envelope, the chosen profile, and the actual motion, whose
//! departures from the profile are the transitions from and to rest.
//! Periodic motions are drawn over one revolution, θ wrapped into the path
//! domain.

use std::path::Path as FsPath;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::crane::JOINT_NAMES;
use crate::envelope::{EnvelopePoint, ENVELOPE_CAP};
use crate::output::{write_atomically, OutputError};
use crate::plan::Plan;

const JOINT_COLORS: [RGBColor; 4] = [
    RGBColor(140, 140, 140),
    RGBColor(46, 139, 87),
    RGBColor(218, 165, 32),
    RGBColor(123, 104, 238),
];

/// Drawing the picture failed (plotters' SVG backend reports it).
#[derive(Debug, thiserror::Error)]
#[error("cannot draw the phase plane: {0}")]
pub struct PlotError(#[from] DrawingAreaErrorKind<std::io::Error>);

/// Renders the phase plane of `plan` as an SVG document.
pub fn phase_plane_svg(plan: &Plan) -> Result<String, PlotError> {
    let env = &plan.envelope;
    let (t0, t1) = plan.spec.path.domain();
    let y_top = y_axis_top(plan);
    let unit = plan.spec.path.theta_unit();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::from)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{}: phase plane (θ, θ̇)", plan.spec.name),
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(t0..t1, 0.0..y_top)
            .map_err(PlotError::from)?;
        chart
            .configure_mesh()
            .x_desc(format!("θ [{unit}]"))
            .y_desc(format!("θ̇ [{unit}/s]"))
            .draw()
            .map_err(PlotError::from)?;
        draw_envelope(&mut chart, env, y_top)?;
        chart
            .draw_series(LineSeries::new(
                plan.cruise
                    .theta
                    .iter()
                    .enumerate()
                    .map(|(i, &t)| (t, plan.cruise.speed(i))),
                BLACK.stroke_width(2),
            ))
            .map_err(PlotError::from)?
            .label("profile θ̇ = f(θ)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        let strokes = motion_strokes(plan, y_top);
        let blue = RGBColor(30, 90, 230);
        for (k, stroke) in strokes.into_iter().enumerate() {
            let series = chart
                .draw_series(DashedLineSeries::new(stroke, 6, 4, blue.stroke_width(2)))
                .map_err(PlotError::from)?;
            if k == 0 {
                series
                    .label("motion (transitions from/to rest)")
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2))
                    });
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(PlotError::from)?;
        root.present().map_err(PlotError::from)?;
    }
    Ok(svg)
}

/// The forbidden region above the velocity envelope (eq. 11), each
/// joint's limit curve that enters the picture, and the envelope itself,
/// every curve clipped at `y_top`.
fn draw_envelope(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    env: &[EnvelopePoint],
    y_top: f64,
) -> Result<(), PlotError> {
    let clip = |v: f64| v.min(y_top);
    chart
        .draw_series(AreaSeries::new(
            env.iter().map(|e| (e.theta, clip(e.value))),
            y_top,
            RGBColor(90, 90, 90).mix(0.35),
        ))
        .map_err(PlotError::from)?
        .label("forbidden: above the velocity envelope (eq. 11)")
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 5), (x + 20, y + 5)],
                RGBColor(90, 90, 90).mix(0.35).filled(),
            )
        });
    for (j, color) in JOINT_COLORS.iter().enumerate() {
        if env
            .iter()
            .all(|e| !e.per_joint[j].is_finite() || e.per_joint[j] > y_top)
        {
            continue;
        }
        chart
            .draw_series(LineSeries::new(
                env.iter().map(|e| (e.theta, clip(e.per_joint[j]))),
                color.stroke_width(1),
            ))
            .map_err(PlotError::from)?
            .label(format!("limit of {}", JOINT_NAMES[j]))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(1))
            });
    }
    chart
        .draw_series(LineSeries::new(
            env.iter().map(|e| (e.theta, clip(e.value))),
            RED.stroke_width(2),
        ))
        .map_err(PlotError::from)?
        .label("envelope (min over joints)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    Ok(())
}

/// The y axis's top [θ unit/s]: 1.6 × the largest of the profile's peak,
/// the motion's peak and the envelope's minimum, at most the envelope's
/// cap.
fn y_axis_top(plan: &Plan) -> f64 {
    let profile_peak = plan.cruise.x.iter().copied().fold(0.0, f64::max).sqrt();
    let traj_peak = plan
        .trajectory
        .theta_dot
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let env_min = plan
        .envelope
        .iter()
        .map(|e| e.value)
        .fold(f64::INFINITY, f64::min);
    (1.6 * profile_peak.max(traj_peak).max(env_min)).min(ENVELOPE_CAP)
}

/// The motion itself as polylines (θ, θ̇ clipped at `y_top`): θ wrapped
/// into one revolution for periodic paths, a new polyline at each wrap.
fn motion_strokes(plan: &Plan, y_top: f64) -> Vec<Vec<(f64, f64)>> {
    let (t0, t1) = plan.spec.path.domain();
    let span = t1 - t0;
    let periodic = plan.spec.path.is_periodic();
    let mut strokes: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    let mut last_rev = None;
    for (theta, v) in plan.trajectory.theta.iter().zip(&plan.trajectory.theta_dot) {
        let (rev, wrapped) = if periodic {
            let r = ((theta - t0) / span)
                .floor()
                .min(plan.spec.motion.revolutions as f64 - 1.0);
            (r as i64, theta - r * span)
        } else {
            (0, *theta)
        };
        if last_rev.is_some_and(|l| l != rev) {
            strokes.push(Vec::new());
        }
        last_rev = Some(rev);
        if let Some(s) = strokes.last_mut() {
            s.push((wrapped, v.min(y_top)));
        }
    }
    strokes
}

/// Writes the phase-plane SVG to `path`.
pub fn write_phase_plane(plan: &Plan, path: &FsPath) -> Result<(), OutputError> {
    let svg = phase_plane_svg(plan).map_err(|e| OutputError::Document {
        path: path.display().to_string(),
        source: Box::new(e),
    })?;
    write_atomically(path, svg.as_bytes())
}
