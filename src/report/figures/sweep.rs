//! The sweep heatmap: mean return over a grid of two hidden parameters on log axes, with the
//! variants marked on it.

use std::path::Path;

use plotters::prelude::*;

use super::chart::{draw_title, render, run_name, title_height, title_lines};
use super::colour::{colour_bar, viridis};
use super::log_axis::{log_ticks, LogAxis};
use crate::config::{ResolvedVariant, Split};
use crate::env::CartPoleParams;
use crate::error::Result;
use crate::eval::Sweep;

/// A return in `[lo, max]` on viridis: ordered dark → bright, readable by colour-blind readers
/// and in grey (a red–green scale is neither).
fn heat(v: f64, lo: f64, max: f64) -> RGBColor {
    viridis(((v - lo) / (max - lo)).clamp(0.0, 1.0))
}

/// Where a sweep's colour scale starts: the lowest cell rounded down to a multiple of 5
/// (at least 5 below the cap), so the colours span the returns there are — 187–200 was one
/// yellow on a 0–200 scale; from 185 every 1 point is a visible step. The colour bar's
/// numbers say where it starts.
fn heat_floor(cells: &[Vec<f64>], max: f64) -> f64 {
    let lowest = cells
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !lowest.is_finite() {
        return 0.0;
    }
    ((lowest / 5.0).floor() * 5.0).clamp(0.0, (max - 5.0).max(0.0))
}

/// Where a label's copies go, in what colour: eight white ones around a black one, a halo that
/// keeps black text readable on the dark and the bright end of the map.
fn halo(at: (i32, i32)) -> impl Iterator<Item = (RGBColor, (i32, i32))> {
    let around = [
        (-1, 0),
        (1, 0),
        (0, -1),
        (0, 1),
        (-1, -1),
        (1, 1),
        (-1, 1),
        (1, -1),
    ];
    around
        .into_iter()
        .map(move |(dx, dy)| (WHITE, (at.0 + dx, at.1 + dy)))
        .chain(std::iter::once((BLACK, at)))
}

/// A variant's mark on the sweep: its name, and any hidden parameter in which it differs
/// from the sweep's fixed ones (`force_mag -10`: its return is not the cell's).
fn mark_label(v: &ResolvedVariant, base: &CartPoleParams) -> String {
    let differs: Vec<String> = crate::env::PARAMS
        .iter()
        .filter(|spec| !matches!(spec.name, "masspole" | "length"))
        .filter(|spec| (spec.get)(v.params.cartpole()) != (spec.get)(base))
        .map(|spec| format!("{} {}", spec.name, spec.format(v.params.cartpole())))
        .collect();
    if differs.is_empty() {
        v.name.clone()
    } else {
        format!("{} ({})", v.name, differs.join(", "))
    }
}
/// Mean return over a pole-mass × half-length grid (log axes), the training variants (black
/// circles) and unseen ones (white triangles) marked and named, a colour bar of the return
/// with the solved threshold on it. One chart drawn top to bottom, hence its length.
#[allow(clippy::too_many_arguments)]
pub fn sweep_heatmap(
    path: &Path,
    run: &Path,
    over: &str,
    sweep: &Sweep,
    marks: &[ResolvedVariant],
    base: &CartPoleParams,
    fixed: &str,
    threshold: f64,
) -> Result<()> {
    let max = marks.first().map_or(200.0, |v| v.params.max_steps() as f64);
    let lo = heat_floor(&sweep.mean, max);
    // The title spans the whole figure, the colour bar's side too, and wraps rather than run
    // off it: centred over the map alone, a long run name pushed it past the left edge.
    let title = title_lines(
        &format!(
            "{}: mean return over pole mass × half-length ({over}; {fixed})",
            run_name(run)
        ),
        15.0,
        900.0 - 24.0,
    );
    let title_h = title_height(title.len(), 15.0);
    render(path, (900, 678 + title_h), |root| {
        let below = draw_title(&root, &title, 15.0)?;
        let edges = |vals: &[f64]| -> Vec<f64> {
            let logs: Vec<f64> = vals.iter().map(|v| v.log10()).collect();
            let step = if logs.len() > 1 {
                logs[1] - logs[0]
            } else {
                0.2
            };
            let mut e: Vec<f64> = logs.iter().map(|l| l - step / 2.0).collect();
            e.push(logs.last().copied().unwrap_or(0.0) + step / 2.0);
            e
        };
        let (xe, ye) = (edges(&sweep.lengths), edges(&sweep.masspoles));
        let (xr, yr) = (xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1]);
        let (xt, yt) = (log_ticks(xr.clone()), log_ticks(yr.clone()));
        let (xaxis, yaxis) = (LogAxis::new(xr.clone(), xt), LogAxis::new(yr.clone(), yt));
        let (main, side) = below.split_horizontally(700);
        let mut chart = ChartBuilder::on(&main)
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(xaxis.clone(), yaxis.clone())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_label_formatter(&|v| xaxis.label(*v))
            .y_label_formatter(&|v| yaxis.label(*v))
            .x_desc("pole half-length, length (m, log scale)")
            .y_desc("pole mass, masspole (kg, log scale)")
            .draw()
            .map_err(|e| e.to_string())?;
        let mut cells = Vec::new();
        for i in 0..sweep.masspoles.len() {
            for j in 0..sweep.lengths.len() {
                let c = heat(sweep.mean[i][j], lo, max);
                cells.push(Rectangle::new(
                    [(xe[j], ye[i]), (xe[j + 1], ye[i + 1])],
                    c.filled(),
                ));
            }
        }
        chart.draw_series(cells).map_err(|e| e.to_string())?;
        let at = |v: &ResolvedVariant| {
            let p = v.params.cartpole();
            (p.length.log10(), p.masspole.log10())
        };
        // Variants at one point of the map (`heavy` and `heavy-rev`) share one mark and label.
        let mut groups: Vec<((f64, f64), bool, Vec<String>)> = Vec::new();
        // A variant off the grid is named beside it, not drawn on its edge as if it were there.
        let mut off_grid = Vec::new();
        for v in marks {
            let (p, train) = (at(v), v.split == Split::Train);
            if !((xr.start..=xr.end).contains(&p.0) && (yr.start..=yr.end).contains(&p.1)) {
                off_grid.push(v.name.clone());
                continue;
            }
            let label = mark_label(v, base);
            match groups.iter_mut().find(|g| g.0 == p && g.1 == train) {
                Some(g) => g.2.push(label),
                None => groups.push((p, train, vec![label])),
            }
        }
        // Marks ringed in white and labels on a white halo, visible on every colour of the map.
        chart
            .draw_series(groups.iter().filter(|g| g.1).map(|(p, _, _)| {
                EmptyElement::at(*p)
                    + Circle::new((0, 0), 7, WHITE.filled())
                    + Circle::new((0, 0), 5, BLACK.filled())
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(groups.iter().filter(|g| !g.1).map(|(p, _, _)| {
                EmptyElement::at(*p)
                    + TriangleMarker::new((0, 0), 12, WHITE.filled())
                    + TriangleMarker::new((0, 0), 9, BLACK.filled())
                    + TriangleMarker::new((0, -1), 5, WHITE.filled())
            }))
            .map_err(|e| e.to_string())?;
        for (p, train, labels) in &groups {
            let label = labels.join(", ");
            let offset = if *train { (9, -14) } else { (9, 2) };
            chart
                .draw_series(halo(offset).map(|(colour, at)| {
                    let font = ("sans-serif", 12).into_font().color(&colour);
                    EmptyElement::at(*p) + Text::new(label.clone(), at, font)
                }))
                .map_err(|e| e.to_string())?;
        }
        // Beside the map: the colour bar (return, solved threshold marked), then the marks' key.
        // Where they were under a one-line caption: the bar from y = 50 to 512, the key below.
        let (bar, key) = side.split_vertically(520 - title_h as i32);
        colour_bar(
            &bar.margin((50 - title_h as i32).max(8), 10, 8, 70),
            lo,
            max,
            &if lo > 0.0 {
                format!("mean return (colour; from {lo:.0}, the lowest cell's)")
            } else {
                "mean return (colour)".to_string()
            },
            &|v| heat(v, lo, max),
            &|v| format!("{v:.0}"),
            (lo..=max)
                .contains(&threshold)
                .then(|| (threshold, format!("solved {threshold}"))),
        )?;
        key.draw(
            &(EmptyElement::at((20, 30))
                + Circle::new((0, 0), 7, WHITE.filled())
                + Circle::new((0, 0), 5, BLACK.filled())),
        )
        .map_err(|e| e.to_string())?;
        key.draw(&Text::new("training variant", (34, 24), ("sans-serif", 12)))
            .map_err(|e| e.to_string())?;
        key.draw(
            &(EmptyElement::at((20, 56))
                + TriangleMarker::new((0, 0), 12, WHITE.filled())
                + TriangleMarker::new((0, 0), 9, BLACK.filled())
                + TriangleMarker::new((0, -1), 5, WHITE.filled())),
        )
        .map_err(|e| e.to_string())?;
        key.draw(&Text::new("unseen variant", (34, 50), ("sans-serif", 12)))
            .map_err(|e| e.to_string())?;
        if !off_grid.is_empty() {
            key.draw(&Text::new("off this grid:", (14, 84), ("sans-serif", 12)))
                .map_err(|e| e.to_string())?;
            // Room for five lines below the key.
            let mut lines = off_grid.clone();
            if lines.len() > 5 {
                let more = lines.len() - 4;
                lines.truncate(4);
                lines.push(format!("and {more} more"));
            }
            for (i, name) in lines.iter().enumerate() {
                let y = 102 + 16 * i as i32;
                key.draw(&Text::new(name.as_str(), (20, y), ("sans-serif", 12)))
                    .map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sweep's colour scale starts near its lowest cell: returns 187–200 span the map
    /// (they were one yellow on 0–200), and a map with failures keeps the full scale.
    #[test]
    fn the_sweep_colours_span_the_returns_there_are() {
        let cells = vec![vec![187.0, 200.0], vec![193.5, 199.0]];
        let lo = heat_floor(&cells, 200.0);
        assert_eq!(lo, 185.0);
        assert_ne!(heat(187.0, lo, 200.0), heat(200.0, lo, 200.0));
        assert_ne!(heat(193.0, lo, 200.0), heat(199.0, lo, 200.0));
        assert_eq!(heat_floor(&[vec![3.0, 200.0]], 200.0), 0.0);
        // Every cell at the cap: a scale 5 points wide, not a zero-width one.
        assert_eq!(heat_floor(&[vec![200.0]], 200.0), 195.0);
    }
}
