//! The adaptation curve: return vs shots or probe length, a line per variant and the worst of
//! each split.

use std::path::Path;

use plotters::prelude::*;

use super::chart::{error_bar_key, render, return_axis, run_name, solved_line, ErrorBars};
use super::colour::color;
use crate::error::Result;

/// One line of an adaptation curve: `(x, mean, 95% CI half-width or NaN)` per point.
#[derive(Debug, Clone)]
pub struct CurveLine {
    pub name: String,
    pub points: Vec<(f64, f64, f64)>,
}

/// Return vs shots or probe length, one line per variant and each split's worst variant in
/// black (unseen) or grey (train, custom); the
/// values evenly spaced in their order (1, 2, 4, 8 as on a log scale), each labelled; error bars
/// are 95% CIs over seeds.
pub fn adaptation_curve(
    path: &Path,
    run: &Path,
    seeds: usize,
    x_desc: &str,
    (lines, worst): (&[CurveLine], &[CurveLine]),
    threshold: f64,
    (floor, cap): (f64, f64),
) -> Result<()> {
    let mut values: Vec<f64> = lines
        .iter()
        .chain(worst)
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    let slot = |x: f64| values.iter().position(|&v| v == x).unwrap_or(0) as f64;
    let n = values.len();
    let (bottom, top) = return_axis(
        lines.iter().flat_map(|l| {
            l.points.iter().flat_map(|p| {
                [
                    (p.1 - p.2.max(0.0)).max(floor),
                    (p.1 + p.2.max(0.0)).min(cap),
                ]
            })
        }),
        threshold,
    );
    let title = format!(
        "{}: return vs {x_desc}, no gradient step ({seeds} seed{})",
        run_name(run),
        if seeds == 1 { "" } else { "s" }
    );
    // Many lines (a grid's 21 goals) make a legend taller than the data leave free: the canvas
    // widens and the x axis runs on past the last value, so the legend sits beside the lines.
    let k = lines.len() + worst.len();
    let (width, beside) = if k > 8 {
        (1300, 0.75 * n as f64)
    } else {
        (900, 0.0)
    };
    render(path, (width, 520), |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(42)
            .y_label_area_size(56)
            .build_cartesian_2d(-0.5..n as f64 - 0.5 + beside, bottom..top)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(if seeds > 1 {
                "mean return over seeds ± 95% CI"
            } else {
                "mean return over trials"
            })
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                    format!("{}", values[i as usize])
                } else {
                    String::new()
                }
            })
            .x_labels(2 * n + 1)
            .y_label_formatter(&|y| format!("{y:.0}"))
            .disable_x_mesh()
            .light_line_style(WHITE)
            .draw()
            .map_err(|e| e.to_string())?;
        // Lines on the same values (every variant at 200) would hide one another, markers and
        // error bars too: each line is shifted sideways by its own small offset (dodged).
        let dodge = |i: usize| -> f64 {
            if k > 1 {
                0.3 * (i as f64 / (k - 1) as f64 - 0.5)
            } else {
                0.0
            }
        };
        let mut draw =
            |line: &CurveLine, c: ShapeStyle, dx: f64| -> std::result::Result<(), String> {
                let width = c.stroke_width;
                chart
                    .draw_series(LineSeries::new(
                        line.points.iter().map(|p| (slot(p.0) + dx, p.1)),
                        c,
                    ))
                    .map_err(|e| e.to_string())?
                    .label(line.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(width))
                    });
                chart
                    .draw_series(
                        line.points
                            .iter()
                            .map(|p| Circle::new((slot(p.0) + dx, p.1), 3, c.filled())),
                    )
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(line.points.iter().filter(|p| p.2.is_finite()).map(|p| {
                        let x = slot(p.0) + dx;
                        let lo = (p.1 - p.2).max(bottom).max(floor);
                        let (lo, hi) = (lo, (p.1 + p.2).min(cap));
                        PathElement::new(vec![(x, lo), (x, hi)], c.stroke_width(1))
                    }))
                    .map_err(|e| e.to_string())?;
                Ok(())
            };
        // The worst lines first, wide and pale, so the variants' lines stay visible on them.
        for (i, w) in worst.iter().enumerate() {
            let c = if w.name.ends_with("unseen") {
                BLACK
            } else {
                RGBColor(110, 110, 110)
            };
            draw(w, c.mix(0.35).stroke_width(7), dodge(lines.len() + i))?;
        }
        for (i, l) in lines.iter().enumerate() {
            draw(l, color(i).stroke_width(2), dodge(i))?;
        }
        solved_line(&mut chart, -0.5..n as f64 - 0.5, threshold)?;
        // One seed has no CI: no error bars, and the legend says so.
        if seeds > 1 {
            error_bar_key(&mut chart, ErrorBars::Ci95OverSeeds { seeds })?;
        } else {
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(|e| e.to_string())?
                .label("no error bars: one seed has no CI over seeds")
                .legend(|(x, y)| EmptyElement::at((x, y)));
        }
        chart
            .configure_series_labels()
            .position(if beside > 0.0 {
                SeriesLabelPosition::UpperRight
            } else {
                SeriesLabelPosition::LowerRight
            })
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}
