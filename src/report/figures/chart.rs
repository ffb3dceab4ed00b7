//! What every figure shares: the chart types, rendering to an SVG file, the title's run name
//! (and a title that wraps to its figure), the solved line and the error-bar legend entry, room
//! for a legend inside a plot and a legend in a strip outside it.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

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
                format!(
                    "error bars: 95% CI over seeds (n = {seeds}), clipped to the possible returns"
                )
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
pub(super) fn with_legend_room(
    (bottom, top): (f64, f64),
    lines: usize,
    plot_px: f64,
) -> (f64, f64) {
    // At most half the axis: a legend of more than ~12 entries overlaps the curves again.
    let legend = (lines as f64 * 16.0 + 16.0) / plot_px;
    (bottom, bottom + (top - bottom) / (1.0 - legend.min(0.5)))
}

/// An estimate of `text`'s width in pixels at plotters font size `size`: the SVG backend writes
/// `size / 1.24` px, and a sans-serif character averages under 0.6 em. No font is loaded (the
/// SVG backend has none), so this errs wide.
fn text_width(text: &str, size: f64) -> f64 {
    text.chars().count() as f64 * 0.6 * size / 1.24
}

/// A title broken into lines no wider than `width`: one line if it fits; else before its
/// parenthesis (`run: what` / `(seeds; fixed)`) if both halves fit; else at spaces.
pub(super) fn title_lines(title: &str, size: f64, width: f64) -> Vec<String> {
    let fits = |s: &str| text_width(s, size) <= width;
    if fits(title) {
        return vec![title.to_string()];
    }
    if let Some(i) = title.find(" (") {
        let (head, tail) = (&title[..i], &title[i + 1..]);
        if fits(head) && fits(tail) {
            return vec![head.to_string(), tail.to_string()];
        }
    }
    let mut lines: Vec<String> = Vec::new();
    for word in title.split(' ') {
        match lines.last_mut() {
            Some(line) if fits(&format!("{line} {word}")) => {
                line.push(' ');
                line.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// The height [`draw_title`] takes for `lines` lines at `size`.
pub(super) fn title_height(lines: usize, size: f64) -> u32 {
    (12.0 + lines as f64 * (size * 1.1).ceil() + 4.0) as u32
}

/// `lines` centred across the top of `area`, whatever the plot below it: a title centred over
/// the plot alone ran off the figure's left edge when it was wider than the plot. Returns the
/// area below it.
pub(super) fn draw_title<'b>(
    area: &Area<'b>,
    lines: &[String],
    size: f64,
) -> Result<Area<'b>, String> {
    let (w, _) = area.dim_in_pixel();
    let style =
        TextStyle::from(("sans-serif", size).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    for (i, line) in lines.iter().enumerate() {
        let y = 12 + i as i32 * (size * 1.1).ceil() as i32;
        area.draw(&Text::new(line.clone(), (w as i32 / 2, y), style.clone()))
            .map_err(|e| e.to_string())?;
    }
    Ok(area.split_vertically(title_height(lines.len(), size)).1)
}

/// A legend entry's glyph.
#[derive(Debug, Clone, Copy)]
pub(super) enum Key {
    /// A filled square of a bar's colour.
    Fill(RGBColor),
    /// A seed's dot: white ringed in black.
    Dot,
    /// The dashed "solved" line.
    Solved,
    /// An error bar: a short vertical black line.
    ErrorBar,
}

const LEGEND_FONT: f64 = 13.0;
const LEGEND_ROW: i32 = 18;

/// Where each legend entry goes, in rows from `x0` across a strip `width` wide: (row, x).
fn legend_layout(entries: &[(Key, String)], x0: f64, width: f64) -> Vec<(i32, i32)> {
    let mut at = Vec::new();
    let (mut row, mut x) = (0, x0);
    for (_, label) in entries {
        let w = 26.0 + text_width(label, LEGEND_FONT) + 18.0;
        if x > x0 && x + w > width {
            row += 1;
            x = x0;
        }
        at.push((row, x as i32));
        x += w;
    }
    at
}

/// The height of the strip [`draw_legend`] fills.
pub(super) fn legend_height(entries: &[(Key, String)], x0: f64, width: f64) -> u32 {
    let rows = legend_layout(entries, x0, width)
        .last()
        .map_or(0, |(row, _)| row + 1);
    (rows * LEGEND_ROW + 8) as u32
}

/// A legend in rows across `area`, from `x0` (the plot's left edge): outside the plot, so it
/// hides no bar, however high the bars reach.
pub(super) fn draw_legend(area: &Area, entries: &[(Key, String)], x0: f64) -> DrawResult {
    let (w, _) = area.dim_in_pixel();
    let style = TextStyle::from(("sans-serif", LEGEND_FONT).into_font())
        .pos(Pos::new(HPos::Left, VPos::Center));
    for ((key, label), (row, x)) in entries.iter().zip(legend_layout(entries, x0, w as f64)) {
        let y = 4 + LEGEND_ROW / 2 + row * LEGEND_ROW;
        let glyph = match *key {
            Key::Fill(c) => area.draw(&Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled())),
            Key::Dot => area.draw(
                &(EmptyElement::at((x + 6, y))
                    + Circle::new((0, 0), 3, BLACK.filled())
                    + Circle::new((0, 0), 2, WHITE.filled())),
            ),
            Key::Solved => area.draw(
                &(EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (8, 0)], THRESHOLD_GREY.stroke_width(2))
                    + PathElement::new(vec![(12, 0), (20, 0)], THRESHOLD_GREY.stroke_width(2))),
            ),
            Key::ErrorBar => area.draw(&PathElement::new(
                vec![(x + 6, y - 6), (x + 6, y + 6)],
                BLACK.stroke_width(2),
            )),
        };
        glyph.map_err(|e| e.to_string())?;
        area.draw(&Text::new(label.clone(), (x + 26, y), style.clone()))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// A return axis `(bottom, top)`: from 0 to room above the highest value and the threshold
/// (CartPole's returns, at least up to 200; the grid's, whose best is below 15) — or, where a
/// value or the threshold is negative (Pendulum's, Acrobot's costs), from below the lowest to
/// above the highest and 0.
pub(super) fn return_axis(values: impl Iterator<Item = f64>, threshold: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((threshold, threshold), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo >= 0.0 {
        // CartPole's axis reaches its cap of 200 whatever the threshold: a run's plots align.
        let floor = if threshold >= 100.0 { 200.0 } else { 0.0 };
        return (0.0, 1.08 * hi.max(floor));
    }
    let hi = hi.max(0.0);
    let pad = 0.08 * (hi - lo);
    (lo - pad, hi + pad)
}
#[cfg(test)]
mod tests {
    use super::*;

    /// CartPole's axis starts at 0 with room above 200; costs (Pendulum's) get an axis that
    /// holds the lowest value and 0.
    #[test]
    fn a_return_axis_holds_every_value_and_the_threshold() {
        assert_eq!(
            return_axis([150.0, 190.0].into_iter(), 195.0),
            (0.0, 1.08 * 200.0)
        );
        let (lo, hi) = return_axis([-1500.0, -300.0, f64::NAN].into_iter(), -400.0);
        assert!(lo < -1500.0 && (0.0..200.0).contains(&hi), "{lo}..{hi}");
        let (lo, _) = return_axis([-10.0].into_iter(), -400.0);
        assert!(lo < -400.0, "the threshold is on the axis: {lo}");
    }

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

    /// A title fits its figure: whole if it can, else broken before its parenthesis, else at
    /// spaces; no line wider than the figure (a line centred over the map alone lost its start).
    #[test]
    fn titles_wrap_to_their_figure() {
        let short =
            "lmh/seed-0: mean return over pole mass × half-length (eval seed 0; force_mag 10)";
        assert_eq!(title_lines(short, 15.0, 876.0), vec![short.to_string()]);
        let long = "study-reversed-probe-comparison-long-name/learned: mean return over pole mass \
                    × half-length (mean over 2 seeds; force_mag -10, reversed)";
        let lines = title_lines(long, 15.0, 876.0);
        assert_eq!(
            lines,
            [
                "study-reversed-probe-comparison-long-name/learned: mean return over pole mass × half-length",
                "(mean over 2 seeds; force_mag -10, reversed)"
            ]
        );
        let words = "a b c d e f g h i j k l m n o p q r s t u v w x y z ".repeat(8);
        let lines = title_lines(words.trim(), 16.0, 300.0);
        assert!(lines.len() > 2, "{lines:?}");
        assert!(
            lines.iter().all(|l| text_width(l, 16.0) <= 300.0),
            "{lines:?}"
        );
        assert_eq!(lines.join(" "), words.trim());
        assert_eq!(title_height(2, 15.0) - title_height(1, 15.0), 17);
    }

    /// Legend entries fill rows from the plot's left edge and start a new row rather than
    /// run past the strip's right end.
    #[test]
    fn the_legend_wraps_into_rows() {
        let entries: Vec<(Key, String)> = ["train", "unseen", &solved_label(195.0)]
            .into_iter()
            .map(|l| (Key::ErrorBar, l.to_string()))
            .chain([(Key::Dot, ErrorBars::StdOverTrials.label())])
            .collect();
        let wide = legend_layout(&entries, 62.0, 1388.0);
        assert!(wide.iter().all(|(row, _)| *row == 0), "{wide:?}");
        assert_eq!(wide[0].1, 62);
        assert_eq!(legend_height(&entries, 62.0, 1388.0), 26);
        let narrow = legend_layout(&entries, 62.0, 588.0);
        assert_eq!(narrow.last().unwrap().0, 1, "{narrow:?}");
        assert_eq!(narrow.last().unwrap().1, 62);
        for ((_, label), (_, x)) in entries.iter().zip(&narrow) {
            assert!(
                f64::from(*x) + 26.0 + text_width(label, LEGEND_FONT) <= 588.0,
                "{label}"
            );
        }
        assert_eq!(legend_height(&entries, 62.0, 588.0), 44);
    }
}
