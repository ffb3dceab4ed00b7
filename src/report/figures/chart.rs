//! What every figure shares: the chart types, rendering to an SVG file, the title's run name,
//! the solved line and the error-bar legend entry, and room for the legend.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::error::{Error, Result};

pub(super) type Chart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
pub(super) type Area<'b> = DrawingArea<SVGBackend<'b>, plotters::coord::Shift>;
pub(super) type DrawResult = std::result::Result<(), String>;

/// The legend's text for the "solved" line (tests look for it).
pub fn solved_label(threshold: f64) -> String {
    format!("solved: return {threshold} (eval.threshold)")
}

const THRESHOLD_GREY: RGBColor = RGBColor(70, 70, 70);

/// The "solved" threshold, dashed across the chart and named in its legend: every return
/// plot shows how far each line is from solving.
pub(super) fn solved_line<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    x: std::ops::Range<f64>,
    threshold: f64,
) -> DrawResult {
    chart
        .draw_series(DashedLineSeries::new(
            vec![(x.start, threshold), (x.end, threshold)],
            7,
            5,
            THRESHOLD_GREY.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label(solved_label(threshold))
        .legend(|(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (8, 0)], THRESHOLD_GREY.stroke_width(2))
                + PathElement::new(vec![(12, 0), (20, 0)], THRESHOLD_GREY.stroke_width(2))
        });
    Ok(())
}

/// What an error bar's half-length is; the figure names it in its legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorBars {
    /// One standard deviation of the returns over a single run's trials.
    StdOverTrials,
    /// The Student-t 95% confidence interval of the mean over seeds.
    Ci95OverSeeds { seeds: usize },
}

impl ErrorBars {
    pub fn label(self) -> String {
        match self {
            ErrorBars::StdOverTrials => {
                "error bars: ± 1 std over trials, clipped to the trials' range".into()
            }
            ErrorBars::Ci95OverSeeds { seeds } => {
                format!("error bars: 95% CI over seeds (n = {seeds}), clipped to 0..max return")
            }
        }
    }
}

/// A legend entry for the error bars: a series with no points, a vertical bar as its glyph.
pub(super) fn error_bar_key<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    errors: ErrorBars,
) -> DrawResult {
    chart
        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
        .map_err(|e| e.to_string())?
        .label(errors.label())
        .legend(|(x, y)| {
            PathElement::new(vec![(x + 6, y - 6), (x + 6, y + 6)], BLACK.stroke_width(2))
        });
    Ok(())
}

fn fig_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::io(
        path,
        std::io::Error::other(format!("cannot draw figure: {e}")),
    )
}

/// Render into memory, then write atomically like every other output.
pub(super) fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        DrawingArea<SVGBackend, plotters::coord::Shift>,
    ) -> std::result::Result<(), String>,
) -> Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fig_err(path, e))?;
        draw(root.clone()).map_err(|e| fig_err(path, e))?;
        root.present().map_err(|e| fig_err(path, e))?;
    }
    crate::fsio::write_atomic(path, svg.as_bytes())
}

/// The run a figure is of, for its title: the directory's name, and its parent's too for a
/// seed of a multi-seed run or a mode of a study (`lmh-10/seed-3`, `study-reversed/none`), whose
/// own names say nothing of the experiment.
pub(super) fn run_name(dir: &Path) -> String {
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    let Some(own) = name(dir) else {
        return dir.display().to_string();
    };
    let parent = dir.parent().filter(|p| {
        crate::fsio::names::parse_seed_dir(&own).is_some()
            || p.join(crate::fsio::names::STUDY_PLAN).is_file()
    });
    match parent.and_then(name) {
        Some(up) => format!("{up}/{own}"),
        None => own,
    }
}

/// `top` raised so that a legend of `lines` entries in the upper left of a plot `plot_px` high
/// sits above it: returns rise towards the threshold, and a legend over the top of the axis
/// hides where they reach it.
pub(super) fn with_legend_room(top: f64, lines: usize, plot_px: f64) -> f64 {
    // At most half the axis: a legend of more than ~12 entries overlaps the curves again.
    let legend = (lines as f64 * 16.0 + 16.0) / plot_px;
    top / (1.0 - legend.min(0.5))
}

/// The top of a return axis: room above the highest value and the threshold.
pub(super) fn return_top(values: impl Iterator<Item = f64>, threshold: f64) -> f64 {
    1.08 * values
        .filter(|v| v.is_finite())
        .fold(threshold.max(200.0), f64::max)
}
#[cfg(test)]
mod tests {
    use super::*;

    /// A seed's or a study mode's figure is titled with its parent too; a plain run by its own
    /// name.
    #[test]
    fn figure_titles_name_the_experiment() {
        let tmp = tempfile::tempdir().unwrap();
        let study = tmp.path().join("study-rev");
        std::fs::create_dir_all(study.join("none")).unwrap();
        std::fs::write(study.join(crate::fsio::names::STUDY_PLAN), "{}").unwrap();
        assert_eq!(run_name(&study.join("none")), "study-rev/none");
        assert_eq!(run_name(&tmp.path().join("lmh-10/seed-3")), "lmh-10/seed-3");
        assert_eq!(run_name(&tmp.path().join("lmh")), "lmh");
        assert_eq!(run_name(&tmp.path().join("lmh/eval")), "eval");
    }
}
