//! Training curves: one run's return vs episodes and env steps, a multi-seed run's mean with
//! its confidence band.

use std::path::Path;

use plotters::prelude::*;

use super::chart::{render, return_axis, run_name, solved_line, with_legend_room};
use super::colour::{color, PALETTE};
use crate::error::Result;
use crate::report::training::SeedsCurve;
use crate::train::UpdateRecord;

/// Mean sampled return per training variant vs episodes (left) and vs env steps (right),
/// with the solved threshold. Its data is `train.csv`, beside it.
pub fn training_curve(
    path: &Path,
    config: &str,
    seed: u64,
    names: &[String],
    history: &[UpdateRecord],
    threshold: f64,
) -> Result<()> {
    render(path, (1100, 450), |root| {
        let panels = root.split_evenly((1, 2));
        let axis = return_axis(
            history.iter().flat_map(|r| r.returns.iter().cloned()),
            threshold,
        );
        // Each panel's plot is ~350 px high; its legend: the variants and the threshold.
        let (bottom, top) = with_legend_room(axis, named(names.len()) + 1, 350.0);
        for (p, panel) in panels.iter().enumerate() {
            let x_of = |r: &UpdateRecord| {
                if p == 0 {
                    r.episodes as f64
                } else {
                    r.env_steps as f64
                }
            };
            let xmax = history.last().map_or(1.0, x_of).max(1.0);
            let title = format!(
                "{config} (seed {seed}): training return vs {}",
                if p == 0 { "episodes" } else { "env steps" }
            );
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..xmax, bottom..top)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0}"))
                .x_desc(if p == 0 {
                    "training episodes"
                } else {
                    "environment steps (probes included)"
                })
                .y_desc("mean sampled return per batch")
                .draw()
                .map_err(|e| e.to_string())?;
            for (v, name) in names.iter().enumerate() {
                let c = color(v);
                let series = chart
                    .draw_series(LineSeries::new(
                        history.iter().map(|r| (x_of(r), r.returns[v])),
                        c.stroke_width(2),
                    ))
                    .map_err(|e| e.to_string())?;
                if let Some(label) = legend_label(names, v, name) {
                    series
                        .label(label)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                }
            }
            solved_line(&mut chart, 0.0..xmax, threshold)?;
            chart
                .configure_series_labels()
                // Above the data (the axis has room for it): never over a curve.
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// A multi-seed run's training curves: per variant the mean over seeds of the sampled return
/// vs episodes, in a 95% CI band where at least two seeds count; `training_curve.csv` holds
/// every point drawn.
pub fn seeds_training_curve(
    path: &Path,
    run: &Path,
    names: &[String],
    curve: &SeedsCurve,
    threshold: f64,
) -> Result<()> {
    render(path, (1000, 540), |root| {
        let xmax = curve
            .points
            .last()
            .map_or(1.0, |p| p.episodes as f64)
            .max(1.0);
        let axis = return_axis(
            curve
                .points
                .iter()
                .flat_map(|p| p.per_variant.iter().flat_map(|o| [o.min, o.max])),
            threshold,
        );
        // The plot is ~440 px high; the legend: the variants, the threshold and the band.
        let (bottom, top) = with_legend_room(axis, named(names.len()) + 2, 440.0);
        let title = format!(
            "{}: training return, mean over {} seeds with 95% CI band",
            run_name(run),
            curve.seeds
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(14)
            .x_label_area_size(42)
            .y_label_area_size(54)
            .build_cartesian_2d(0.0..xmax, bottom..top)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .x_desc("training episodes")
            .y_desc("mean sampled return per batch, over seeds")
            .draw()
            .map_err(|e| e.to_string())?;
        for (v, name) in names.iter().enumerate() {
            let c = color(v);
            // The band only where a CI exists (two or more seeds), one polygon per stretch.
            let mut stretch: Vec<(f64, f64, f64)> = Vec::new();
            let mut stretches = Vec::new();
            for p in &curve.points {
                let o = &p.per_variant[v];
                match o.ci95 {
                    // Clipped to the seeds' own range: a t-interval over few, bimodal seeds
                    // reaches returns no seed can have (the CSV keeps the unclipped CI).
                    Some(h) => stretch.push((
                        p.episodes as f64,
                        (o.mean - h).max(o.min),
                        (o.mean + h).min(o.max),
                    )),
                    None if !stretch.is_empty() => stretches.push(std::mem::take(&mut stretch)),
                    None => {}
                }
            }
            stretches.push(stretch);
            for s in stretches.iter().filter(|s| s.len() > 1) {
                let outline: Vec<(f64, f64)> = s
                    .iter()
                    .map(|p| (p.0, p.2))
                    .chain(s.iter().rev().map(|p| (p.0, p.1)))
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(outline, c.mix(0.18).filled())))
                    .map_err(|e| e.to_string())?;
            }
            let series = chart
                .draw_series(LineSeries::new(
                    curve
                        .points
                        .iter()
                        .map(|p| (p.episodes as f64, p.per_variant[v].mean)),
                    c.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?;
            if let Some(label) = legend_label(names, v, name) {
                series.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
        solved_line(&mut chart, 0.0..xmax, threshold)?;
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(|e| e.to_string())?
            .label(format!(
                "band: 95% CI over seeds (n = {}), clipped to the seeds' range; a seed that stopped keeps its last value",
                curve.seeds
            ))
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], PALETTE[0].mix(0.25).filled())
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// Variants named in a training curve's legend: all up to 12; past that the first 11 and one
/// entry for the rest (80 names would cover the plot; train.csv has every one).
const LEGEND_MAX: usize = 12;

/// Legend entries for `n` variants.
fn named(n: usize) -> usize {
    n.min(LEGEND_MAX)
}

/// Variant `v`'s legend text: its name, or for the last shown entry of a long list how many
/// are left unnamed; `None` past it (drawn, not named).
fn legend_label(names: &[String], v: usize, name: &str) -> Option<String> {
    match v {
        _ if names.len() <= LEGEND_MAX || v + 1 < LEGEND_MAX => Some(name.to_string()),
        _ if v + 1 == LEGEND_MAX => Some(format!(
            "{name}, and {} more variants (not named; every one in the CSV)",
            names.len() - v - 1
        )),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Twelve names or fewer are all named; 80 name the first 11, the 12th with the count of
    /// the 68 left unnamed, and none after it.
    #[test]
    fn a_long_legend_names_twelve_entries() {
        let few: Vec<String> = (0..12).map(|i| format!("v{i}")).collect();
        assert!((0..12).all(|v| legend_label(&few, v, &few[v]).as_deref() == Some(&few[v][..])));
        let many: Vec<String> = (0..80).map(|i| format!("v{i}")).collect();
        let labels: Vec<Option<String>> =
            (0..80).map(|v| legend_label(&many, v, &many[v])).collect();
        assert_eq!(labels.iter().flatten().count(), 12);
        assert_eq!(labels[10].as_deref(), Some("v10"));
        assert!(labels[11].as_deref().unwrap().contains("68 more variants"));
        assert_eq!((named(80), named(5)), (12, 5));
    }
}
