//! The point robot's paths: the goals' half circle, each drawn variant's goal with its reward
//! radius, its trial's probe (dashed) and its episode (solid), one colour per variant.

use std::path::Path;

use plotters::prelude::*;

use super::chart::{render, run_name};
use super::colour::color;
use super::embedding::linear_tick_label;
use crate::error::Result;
use crate::eval::TrialPath;

/// Points on the circle of `radius` around `c`.
fn circle(c: [f64; 2], radius: f64, from: f64, to: f64) -> Vec<(f64, f64)> {
    (0..=128)
        .map(|k| from + (to - from) * k as f64 / 128.0)
        .map(|a| (c[0] + radius * a.cos(), c[1] + radius * a.sin()))
        .collect()
}

/// `paths` on the plane (at most 12 drawn: the figure's legend names each with its return).
pub fn point_robot_paths(path: &Path, run: &Path, seed: u64, paths: &[TrialPath]) -> Result<()> {
    let shown = &paths[..paths.len().min(12)];
    let title = format!(
        "{} (seed {seed}): probe (dashed) and greedy episode (solid) per goal{}",
        run_name(run),
        if shown.len() < paths.len() {
            format!(", the first {} of {}", shown.len(), paths.len())
        } else {
            String::new()
        }
    );
    // Below y = −0.55 nothing is drawn but the legend: no goal or path is hidden by it. The
    // axes' spans are in the figure's proportions, so the circles stay round.
    render(path, (900, 800), |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(-1.4f64..1.4f64, -1.15f64..1.35f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_label_formatter(&|v| linear_tick_label(*v, 2.8))
            .y_label_formatter(&|v| linear_tick_label(*v, 2.5))
            .x_desc("x")
            .y_desc("y")
            .draw()
            .map_err(|e| e.to_string())?;
        let grey = RGBColor(170, 170, 170);
        chart
            .draw_series(LineSeries::new(
                circle([0.0, 0.0], 1.0, 0.0, std::f64::consts::PI),
                grey.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label("goals: the unit half circle")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        for (i, p) in shown.iter().enumerate() {
            let c = color(i);
            let pts = |v: &[[f64; 2]]| v.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>();
            chart
                .draw_series(LineSeries::new(
                    circle(p.goal, p.goal_radius, 0.0, std::f64::consts::TAU),
                    c.mix(0.5).stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(DashedLineSeries::new(
                    pts(&p.probe),
                    4,
                    3,
                    c.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(LineSeries::new(pts(&p.episode), c.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(format!(
                    "{} ({}): return {:.1}",
                    p.variant,
                    p.split.as_str(),
                    p.ret
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(std::iter::once(Circle::new(
                    (p.goal[0], p.goal[1]),
                    4,
                    c.filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .draw()
            .map_err(|e| e.to_string())
    })
}
