//! Bar charts of returns per variant: one run's (± std over trials), its context ablation,
//! and a multi-seed run's (95% CI over seeds, each seed a point).

use std::path::Path;

use plotters::prelude::*;

use super::chart::{
    draw_legend, draw_title, legend_height, render, return_axis, run_name, solved_label,
    solved_line, title_height, title_lines, ErrorBars, Key,
};
use super::colour::color;
use crate::error::Result;
use crate::eval::VariantResult;

/// One bar: a mean and the half-length of its error bar (what that is, the y label says).
#[derive(Debug, Clone, Copy)]
pub struct Bar<'a> {
    pub variant: &'a str,
    pub split: &'a str,
    pub context: &'a str,
    pub mean: f64,
    pub err: f64,
    /// Where the error bar is clipped: the trials' range for ± std over trials, 0..the largest
    /// possible return for a CI over seeds (mean ± err of capped returns reached 257 of 200).
    pub range: (f64, f64),
    /// Each seed's mean, drawn as a point on the bar (a multi-seed run's; empty for one
    /// run's bars over trials): a mean of 142 ± 66 may be seeds at ≈ 200 and ≈ 9.
    pub points: &'a [f64],
}

impl<'a> Bar<'a> {
    /// A result's mean ± its standard deviation over trials.
    pub fn over_trials(r: &'a VariantResult) -> Bar<'a> {
        Bar {
            variant: &r.variant,
            split: r.split,
            context: r.context,
            mean: r.mean,
            err: r.std_over_trials,
            range: (r.min, r.max),
            points: &[],
        }
    }

    /// Where the error bar is drawn: mean ± err within `range`.
    fn error_bar(&self) -> (f64, f64) {
        let (lo, hi) = self.range;
        (
            (self.mean - self.err).max(lo),
            (self.mean + self.err).min(hi),
        )
    }
}

/// One bar per row, grouped by variant and coloured by the context mode (ablation) or by split
/// (evaluation). Long because it is one chart drawn top to bottom through plotters' builder
/// chain; pieces of it would not mean anything alone.
fn bars(
    path: &Path,
    title: String,
    results: &[Bar],
    colour_by_context: bool,
    errors: ErrorBars,
    threshold: f64,
) -> Result<()> {
    let mut variants: Vec<&str> = Vec::new();
    let mut groups: Vec<&str> = Vec::new();
    for r in results {
        if !variants.contains(&r.variant) {
            variants.push(r.variant);
        }
        let g = if colour_by_context {
            r.context
        } else {
            r.split
        };
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let per = if colour_by_context { groups.len() } else { 1 };
    let width = (160 + 90 * variants.len() * per).clamp(600, 1400) as u32;
    // The legend: a strip between the title and the plot, in rows from the plot's left edge
    // (margin + y label area). Inside the plot it covered the bars that reach the cap.
    let mut entries: Vec<(Key, String)> = groups
        .iter()
        .enumerate()
        .map(|(gi, g)| (Key::Fill(color(gi)), g.to_string()))
        .collect();
    if results.iter().any(|r| !r.points.is_empty()) {
        entries.push((Key::Dot, "each seed's mean (dots)".to_string()));
    }
    entries.push((Key::Solved, solved_label(threshold)));
    entries.push((Key::ErrorBar, errors.label()));
    let plot_left = 12.0 + 50.0;
    let legend_h = legend_height(&entries, plot_left, f64::from(width) - 12.0);
    let title = title_lines(&title, 16.0, f64::from(width) - 24.0);
    let height = 440 + title_height(title.len(), 16.0) + legend_h;
    render(path, (width, height), |root| {
        let below = draw_title(&root, &title, 16.0)?;
        let (legend, plot) = below.split_vertically(legend_h);
        draw_legend(&legend, &entries, plot_left)?;
        // Room above the highest bar, error bar or dot and the threshold; none for a legend.
        let (bottom, top) = return_axis(
            results.iter().flat_map(|r| {
                let (low, high) = r.error_bar();
                [r.mean, low, high]
                    .into_iter()
                    .chain(r.points.iter().copied())
            }),
            threshold,
        );
        let n = variants.len() as f64;
        let mut chart = ChartBuilder::on(&plot)
            .margin(12)
            .x_label_area_size(60)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5..n - 0.5, bottom..top)
            .map_err(|e| e.to_string())?;
        let labels = variants.clone();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(variants.len().max(2) * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                    labels[i as usize].to_string()
                } else {
                    String::new()
                }
            })
            .x_desc("variant")
            .y_desc(match errors {
                ErrorBars::StdOverTrials => "mean return ± 1 std over trials",
                ErrorBars::Ci95OverSeeds { .. } => "mean of per-seed means ± 95% CI over seeds",
            })
            .y_label_formatter(&|y| format!("{y:.0}"))
            .draw()
            .map_err(|e| e.to_string())?;
        let w = 0.8 / per as f64;
        for (gi, g) in groups.iter().enumerate() {
            let c = color(gi);
            let rows: Vec<&Bar> = results
                .iter()
                .filter(|r| {
                    (if colour_by_context {
                        r.context
                    } else {
                        r.split
                    }) == *g
                })
                .collect();
            let x_of = |r: &Bar| {
                let vi = variants.iter().position(|v| *v == r.variant).unwrap_or(0) as f64;
                let slot = if colour_by_context { gi as f64 } else { 0.0 };
                vi - 0.4 + w * slot
            };
            chart
                .draw_series(rows.iter().map(|r| {
                    let x0 = x_of(r);
                    Rectangle::new([(x0 + 0.05 * w, 0.0), (x0 + 0.95 * w, r.mean)], c.filled())
                }))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(rows.iter().filter(|r| r.err.is_finite()).map(|r| {
                    let xm = x_of(r) + 0.5 * w;
                    let (lo, hi) = r.error_bar();
                    PathElement::new(vec![(xm, lo), (xm, hi)], BLACK.stroke_width(2))
                }))
                .map_err(|e| e.to_string())?;
            // Each seed's mean: white dots ringed in black, spread across the bar so that
            // equal values stay countable.
            chart
                .draw_series(rows.iter().flat_map(|r| {
                    let k = r.points.len();
                    let x0 = x_of(r);
                    r.points.iter().enumerate().map(move |(i, &y)| {
                        let f = if k > 1 {
                            i as f64 / (k - 1) as f64
                        } else {
                            0.5
                        };
                        let x = x0 + w * (0.25 + 0.5 * f);
                        EmptyElement::at((x, y))
                            + Circle::new((0, 0), 3, BLACK.filled())
                            + Circle::new((0, 0), 2, WHITE.filled())
                    })
                }))
                .map_err(|e| e.to_string())?;
        }
        solved_line(&mut chart, -0.5..n - 0.5, threshold)?;
        Ok(())
    })
}

/// Returns per variant, seen and unseen (the paper's Figure 4).
pub fn returns_per_variant(
    path: &Path,
    run: &Path,
    seed: u64,
    results: &[VariantResult],
    threshold: f64,
) -> Result<()> {
    let trials = results.first().map_or(0, |r| r.returns.len());
    let title = format!(
        "{}: zero-shot return per variant (eval seed {seed}, {trials} trials)",
        run_name(run)
    );
    let bars_: Vec<Bar> = results.iter().map(Bar::over_trials).collect();
    bars(
        path,
        title,
        &bars_,
        false,
        ErrorBars::StdOverTrials,
        threshold,
    )
}

/// Ablation: return per context mode for each variant (the paper's Figure 5).
pub fn ablation_bars(
    path: &Path,
    run: &Path,
    seed: u64,
    results: &[VariantResult],
    threshold: f64,
) -> Result<()> {
    let trials = results.first().map_or(0, |r| r.returns.len());
    let title = format!(
        "{}: context ablation (eval seed {seed}, {trials} paired trials)",
        run_name(run)
    );
    let bars_: Vec<Bar> = results.iter().map(Bar::over_trials).collect();
    bars(
        path,
        title,
        &bars_,
        true,
        ErrorBars::StdOverTrials,
        threshold,
    )
}

/// Mean over seeds of each seed's mean return; `err` of each bar is the 95% CI half-width.
pub fn seeds_bars(
    path: &Path,
    run: &Path,
    seeds: usize,
    results: &[Bar],
    by_context: bool,
    what: &str,
    threshold: f64,
) -> Result<()> {
    let plural = if seeds == 1 { "" } else { "s" };
    let title = format!(
        "{}: {what}, mean return over {seeds} seed{plural}",
        run_name(run)
    );
    bars(
        path,
        title,
        results,
        by_context,
        ErrorBars::Ci95OverSeeds { seeds },
        threshold,
    )
}
#[cfg(test)]
mod tests {
    use super::*;

    /// Error bars stop at the values' range: 180 ± 40 of returns capped at 200 is drawn to 200
    /// (it was drawn to 220), and never below the range's floor.
    #[test]
    fn error_bars_are_clipped_to_the_range() {
        let bar = |mean, err, range| Bar {
            variant: "v",
            split: "train",
            context: "learned",
            mean,
            err,
            range,
            points: &[],
        };
        assert_eq!(bar(180.0, 40.0, (120.0, 200.0)).error_bar(), (140.0, 200.0));
        assert_eq!(bar(30.0, 50.0, (0.0, 200.0)).error_bar(), (0.0, 80.0));
        assert_eq!(
            bar(100.0, 5.0, (0.0, f64::INFINITY)).error_bar(),
            (95.0, 105.0)
        );
    }

    /// The legend is above the plot, not in it: every legend text sits above the top of the
    /// y axis, even with every bar at the cap (it covered the bars near 200 on the right).
    #[test]
    fn the_legend_is_outside_the_plot() {
        let points = [200.0, 200.0, 200.0];
        let rows: Vec<Bar> = ["light", "medium", "heavy"]
            .into_iter()
            .flat_map(|variant| {
                ["learned", "random", "zero", "mismatched"].map(|context| Bar {
                    variant,
                    split: "train",
                    context,
                    mean: 200.0,
                    err: 0.0,
                    range: (0.0, 200.0),
                    points: &points,
                })
            })
            .collect();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("bars.svg");
        let errors = ErrorBars::Ci95OverSeeds { seeds: 3 };
        bars(&path, "t".into(), &rows, true, errors, 195.0).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let attr = |el: &str, name: &str| -> f64 {
            let at = el.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
            el[at..at + el[at..].find('"').unwrap()].parse().unwrap()
        };
        // The y axis: the longest vertical line.
        let plot_top = svg
            .split("<polyline")
            .skip(1)
            .filter_map(|el| {
                let at = el.find("points=\"")? + 8;
                let pts: Vec<(i32, i32)> = el[at..at + el[at..].find('"')?]
                    .split_whitespace()
                    .filter_map(|p| p.split_once(','))
                    .map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap()))
                    .collect();
                (pts.len() == 2 && pts[0].0 == pts[1].0)
                    .then(|| ((pts[0].1 - pts[1].1).abs(), pts[0].1.min(pts[1].1)))
            })
            .max()
            .map(|(_, top)| f64::from(top))
            .unwrap();
        for label in [
            "learned",
            "mismatched",
            "each seed&apos;s mean (dots)",
            "solved: return 195 (eval.threshold)",
        ] {
            let el = svg
                .split("<text")
                .find(|el| el.split_once('>').unwrap().1.trim().starts_with(label))
                .unwrap_or_else(|| panic!("no legend text `{label}`"));
            assert!(
                attr(el, "y") < plot_top,
                "`{label}` at y {} in the plot (top {plot_top})",
                attr(el, "y")
            );
        }
    }
}
