//! SVG figures (plotters, SVG backend only). Every title names the run and the seed.

use std::path::Path;

use plotters::prelude::*;

use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;

use crate::config::{ResolvedVariant, Split};
use crate::env::{CartPoleParams, ParamRef};
use crate::error::{Error, Result};
use crate::eval::{Sweep, VariantResult};
use crate::report::training::SeedsCurve;
use crate::train::UpdateRecord;

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type Area<'b> = DrawingArea<SVGBackend<'b>, plotters::coord::Shift>;
type DrawResult = std::result::Result<(), String>;

/// The legend's text for the "solved" line (tests look for it).
pub fn solved_label(threshold: f64) -> String {
    format!("solved: return {threshold} (eval.threshold)")
}

const THRESHOLD_GREY: RGBColor = RGBColor(70, 70, 70);

/// The "solved" threshold, dashed across the chart and named in its legend: every return
/// plot shows how far each line is from solving.
fn solved_line<'a, 'b: 'a>(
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
fn error_bar_key<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, errors: ErrorBars) -> DrawResult {
    chart
        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
        .map_err(|e| e.to_string())?
        .label(errors.label())
        .legend(|(x, y)| {
            PathElement::new(vec![(x + 6, y - 6), (x + 6, y + 6)], BLACK.stroke_width(2))
        });
    Ok(())
}

/// Viridis (five anchors, linear between them) for `t` in `[0, 1]`: ordered, readable in
/// grey and by most colour-blind readers.
fn viridis(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(
        mix(A[i].0, A[i + 1].0),
        mix(A[i].1, A[i + 1].1),
        mix(A[i].2, A[i + 1].2),
    )
}

/// A vertical colour bar for values in `lo..hi` with its axis named `desc`, and optionally a
/// dashed mark at one value (the solved threshold on a return scale).
fn colour_bar(
    area: &Area,
    lo: f64,
    hi: f64,
    desc: &str,
    colour: &dyn Fn(f64) -> RGBColor,
    label: &dyn Fn(f64) -> String,
    mark: Option<(f64, String)>,
) -> DrawResult {
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let mut cb = ChartBuilder::on(area)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(|e| e.to_string())?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_formatter(&|v| label(*v))
        .y_label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .y_desc(desc)
        .draw()
        .map_err(|e| e.to_string())?;
    let steps = 64;
    cb.draw_series((0..steps).map(|k| {
        let a = lo + (hi - lo) * k as f64 / steps as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], colour(0.5 * (a + b)).filled())
    }))
    .map_err(|e| e.to_string())?;
    if let Some((v, text)) = mark {
        cb.draw_series(DashedLineSeries::new(
            vec![(-0.15, v), (1.15, v)],
            5,
            3,
            BLACK.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?;
        cb.draw_series(std::iter::once(Text::new(
            text,
            (1.2, v),
            ("sans-serif", 12).into_font().color(&BLACK),
        )))
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Twelve distinguishable colours (Tableau 10, then two more): a family of up to 12 variants
/// gets one colour each.
const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(230, 171, 2),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn fig_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::io(
        path,
        std::io::Error::other(format!("cannot draw figure: {e}")),
    )
}

/// Render into memory, then write atomically like every other output.
fn render(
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
fn run_name(dir: &Path) -> String {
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
fn with_legend_room(top: f64, lines: usize, plot_px: f64) -> f64 {
    // At most half the axis: a legend of more than ~12 entries overlaps the curves again.
    let legend = (lines as f64 * 16.0 + 16.0) / plot_px;
    top / (1.0 - legend.min(0.5))
}

/// The top of a return axis: room above the highest value and the threshold.
fn return_top(values: impl Iterator<Item = f64>, threshold: f64) -> f64 {
    1.08 * values
        .filter(|v| v.is_finite())
        .fold(threshold.max(200.0), f64::max)
}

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
        let max_ret = return_top(
            history.iter().flat_map(|r| r.returns.iter().cloned()),
            threshold,
        );
        // Each panel's plot is ~350 px high; its legend: the variants and the threshold.
        let max_ret = with_legend_room(max_ret, names.len() + 1, 350.0);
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
                .build_cartesian_2d(0.0..xmax, 0.0..max_ret)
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
                chart
                    .draw_series(LineSeries::new(
                        history.iter().map(|r| (x_of(r), r.returns[v])),
                        c.stroke_width(2),
                    ))
                    .map_err(|e| e.to_string())?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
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
        let ymax = return_top(
            curve
                .points
                .iter()
                .flat_map(|p| p.per_variant.iter().map(|o| o.max)),
            threshold,
        );
        // The plot is ~440 px high; the legend: the variants, the threshold and the band.
        let ymax = with_legend_room(ymax, names.len() + 2, 440.0);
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
            .build_cartesian_2d(0.0..xmax, 0.0..ymax)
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
            chart
                .draw_series(LineSeries::new(
                    curve
                        .points
                        .iter()
                        .map(|p| (p.episodes as f64, p.per_variant[v].mean)),
                    c.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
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
    render(path, (width, 480), |root| {
        // Headroom above the bars for the legend (groups, threshold, error bars).
        let ymax = results
            .iter()
            .map(|r| r.error_bar().1)
            .filter(|v| v.is_finite())
            .fold(threshold.max(200.0), f64::max)
            * (1.25 + 0.05 * groups.len() as f64);
        let n = variants.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(60)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5..n - 0.5, 0.0..ymax)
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
                .map_err(|e| e.to_string())?
                .label(g.to_string())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
            chart
                .draw_series(rows.iter().filter(|r| r.err.is_finite()).map(|r| {
                    let xm = x_of(r) + 0.5 * w;
                    let (lo, hi) = r.error_bar();
                    PathElement::new(vec![(xm, lo), (xm, hi)], BLACK.stroke_width(2))
                }))
                .map_err(|e| e.to_string())?;
        }
        solved_line(&mut chart, -0.5..n - 0.5, threshold)?;
        error_bar_key(&mut chart, errors)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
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

/// The first two principal components of `rows` (centred), by nalgebra's SVD; the sign of each
/// axis is fixed so its largest loading is positive (deterministic output).
pub fn pca_2d(rows: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = rows.len();
    let d = rows.first().map_or(0, |r| r.len());
    if n == 0 || d == 0 {
        return Vec::new();
    }
    let mean: Vec<f64> = (0..d)
        .map(|k| rows.iter().map(|r| r[k]).sum::<f64>() / n as f64)
        .collect();
    let x = nalgebra::DMatrix::from_fn(n, d, |i, k| rows[i][k] - mean[k]);
    // Bounded iterations: an SVD of non-finite values never converges.
    let svd = x
        .iter()
        .all(|v| v.is_finite())
        .then(|| x.clone().try_svd(false, true, f64::EPSILON, 10_000));
    let Some(svd) = svd.flatten() else {
        return vec![(0.0, 0.0); n];
    };
    let Some(v_t) = svd.v_t else {
        return vec![(0.0, 0.0); n];
    };
    // Singular values are not guaranteed sorted: order the components by them.
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let axis = |c: usize| -> Vec<f64> {
        let Some(&row) = order.get(c) else {
            return vec![0.0; d];
        };
        let mut v: Vec<f64> = v_t.row(row).iter().cloned().collect();
        let big = v
            .iter()
            .cloned()
            .fold(0.0f64, |m, a| if a.abs() > m.abs() { a } else { m });
        if big < 0.0 {
            v.iter_mut().for_each(|a| *a = -*a);
        }
        v
    };
    let (a, b) = (axis(0), axis(1));
    (0..n)
        .map(|i| {
            let r = x.row(i);
            (
                r.iter().zip(&a).map(|(x, y)| x * y).sum(),
                r.iter().zip(&b).map(|(x, y)| x * y).sum(),
            )
        })
        .collect()
}

/// One PCA panel's axes.
fn pca_chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: String,
    xs: std::ops::Range<f64>,
    ys: std::ops::Range<f64>,
) -> std::result::Result<Chart<'a, 'b>, String> {
    let (xspan, yspan) = (xs.end - xs.start, ys.end - ys.start);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 15))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(xs, ys)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| linear_tick_label(*v, xspan))
        .y_label_formatter(&|v| linear_tick_label(*v, yspan))
        .x_desc("PC 1")
        .y_desc("PC 2")
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// plotters' own tick label, but a tick that is 0 up to rounding (−2.8e-17, from summing the
/// tick step) is labelled `0.0`, not `-0.0`.
fn linear_tick_label(v: f64, span: f64) -> String {
    let v = if v.abs() <= 1e-9 * span.abs() { 0.0 } else { v };
    RangedCoordf64::format(&v)
}

/// The hidden parameters whose value differs between `contexts`' probes: one PCA panel each.
pub fn varying_params(
    hidden: &[crate::env::ParamRef],
    contexts: &[crate::eval::Context],
) -> Vec<crate::env::ParamRef> {
    hidden
        .iter()
        .filter(|spec| {
            let first = contexts.first().map(|c| spec.get(&c.params));
            contexts.iter().any(|c| Some(spec.get(&c.params)) != first)
        })
        .copied()
        .collect()
}

/// A colour bar's axis name: the parameter and its unit.
pub fn param_desc(spec: ParamRef) -> String {
    if spec.unit().is_empty() {
        spec.name().to_string()
    } else {
        format!("{} ({})", spec.name(), spec.unit())
    }
}

/// PCA of context vectors from many probes (`pts`, one per context, from [`pca_2d`]): the
/// first panel coloured by variant (the paper's Figure 3), then one panel per hidden
/// parameter in `hidden`, coloured by the value the probe ran with, with a colour bar.
/// Training probes are circles, unseen ones triangles, in every panel.
pub fn context_embedding(
    path: &Path,
    run: &Path,
    seed: u64,
    variants: &[(String, Split)],
    contexts: &[crate::eval::Context],
    pts: &[(f64, f64)],
    hidden: &[ParamRef],
) -> Result<()> {
    let panels = 1 + hidden.len();
    let cols = if panels <= 3 { panels } else { 2 };
    let rows = panels.div_ceil(cols);
    let (pw, ph) = (640u32, 560u32);
    let span = |f: fn(&(f64, f64)) -> f64| {
        let lo = pts.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = pts.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
        let pad = ((hi - lo) * 0.08).max(1e-6);
        (lo - pad)..(hi + pad)
    };
    let (xs, ys) = (span(|p| p.0), span(|p| p.1));
    let unseen = |c: &crate::eval::Context| {
        variants
            .get(c.variant)
            .is_some_and(|(_, split)| *split != Split::Train)
    };
    render(path, (pw * cols as u32, ph * rows as u32 + 30), |root| {
        let root = root
            .titled(
                &format!(
                    "{}: context z, first two principal components (seed {seed}; ● training, ▲ unseen)",
                    run_name(run)
                ),
                ("sans-serif", 18),
            )
            .map_err(|e| e.to_string())?;
        let areas = root.split_evenly((rows, cols));
        // Panel 1: by variant, the legend beside the plot (never over the points).
        let (plot, legend) = areas[0].split_horizontally(pw - 190);
        let mut chart = pca_chart(&plot, "coloured by variant".into(), xs.clone(), ys.clone())?;
        for (vi, (name, split)) in variants.iter().enumerate() {
            let c = color(vi);
            let these = pts
                .iter()
                .zip(contexts)
                .filter(|(_, c)| c.variant == vi)
                .map(|(p, _)| *p);
            let y = 60 + 22 * vi as i32;
            let text = format!("{name} ({})", split.as_str());
            legend
                .draw(&Text::new(text, (28, y - 7), ("sans-serif", 13)))
                .map_err(|e| e.to_string())?;
            if *split == Split::Train {
                chart
                    .draw_series(these.map(|p| Circle::new(p, 4, c.filled())))
                    .map_err(|e| e.to_string())?;
                legend
                    .draw(&Circle::new((14, y), 4, c.filled()))
                    .map_err(|e| e.to_string())?;
            } else {
                chart
                    .draw_series(these.map(|p| TriangleMarker::new(p, 6, c.stroke_width(2))))
                    .map_err(|e| e.to_string())?;
                legend
                    .draw(&TriangleMarker::new((14, y), 6, c.stroke_width(2)))
                    .map_err(|e| e.to_string())?;
            }
        }
        // One panel per hidden parameter, coloured by its value.
        for (k, spec) in hidden.iter().enumerate() {
            let values: Vec<f64> = contexts.iter().map(|c| spec.get(&c.params)).collect();
            let lo = values.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let t = |v: f64| if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
            let (plot, bar) = areas[k + 1].split_horizontally(pw - 130);
            let mut chart = pca_chart(
                &plot,
                format!("coloured by {}", spec.name()),
                xs.clone(),
                ys.clone(),
            )?;
            for train in [true, false] {
                let these = pts
                    .iter()
                    .zip(contexts)
                    .zip(&values)
                    .filter(|((_, c), _)| unseen(c) != train);
                if train {
                    chart
                        .draw_series(
                            these.map(|((p, _), &v)| Circle::new(*p, 4, viridis(t(v)).filled())),
                        )
                        .map_err(|e| e.to_string())?;
                } else {
                    chart
                        .draw_series(these.map(|((p, _), &v)| {
                            // A black rim: the triangle is drawn over a larger black one.
                            EmptyElement::at(*p)
                                + TriangleMarker::new((0, 0), 9, BLACK.filled())
                                + TriangleMarker::new((0, -1), 6, viridis(t(v)).filled())
                        }))
                        .map_err(|e| e.to_string())?;
                }
            }
            // Enough decimals to tell the colour bar's ticks apart (0.05 steps need two).
            let digits = if hi > lo {
                (1.0 - (hi - lo).log10().floor()).max(0.0) as usize
            } else {
                3
            };
            colour_bar(
                &bar.margin(50, 50, 4, 30),
                lo,
                hi,
                &param_desc(*spec),
                &|v| viridis(t(v)),
                &|v| format!("{v:.digits$}"),
                None,
            )?;
        }
        Ok(())
    })
}

/// A return in `[0, max]` on viridis: ordered dark → bright, readable by colour-blind readers
/// and in grey (a red–green scale is neither).
fn heat(v: f64, max: f64) -> RGBColor {
    viridis(v / max)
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

/// Tick positions (log10 of the values) for a log axis spanning `range` (in log10): the
/// 1-2-5 sequence (0.01, 0.02, 0.05, 0.1, …), or 1…9 × 10^k where that gives more ticks, or
/// only (every k-th of) the powers of ten where 1-2-5 gives more than 10 (beyond ~3.3
/// decades); a range under a decade with fewer than four of those (0.08–0.12) gets evenly
/// spaced round values (0.08, 0.09, …, 0.12), as a linear axis would — never tick labels at
/// half-decades (3.16, 1.58), read as arbitrary.
fn log_ticks(range: std::ops::Range<f64>) -> Vec<f64> {
    let (lo, hi) = (range.start, range.end);
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Vec::new();
    }
    let within = |mantissas: &[f64]| -> Vec<f64> {
        let mut ticks = Vec::new();
        for k in (lo.floor() as i32 - 1)..=(hi.ceil() as i32) {
            for m in mantissas {
                let t = (m * 10f64.powi(k)).log10();
                if t >= lo - 1e-9 && t <= hi + 1e-9 {
                    ticks.push(t);
                }
            }
        }
        ticks
    };
    let sets: [&[f64]; 3] = [
        &[1.0],
        &[1.0, 2.0, 5.0],
        &[1., 2., 3., 4., 5., 6., 7., 8., 9.],
    ];
    // The densest set with at most 10 ticks: taken with 4 or more, or with 2 or 3 over a
    // decade or more (linear steps there would all sit in the top decade).
    let pick = sets.iter().rev().map(|m| within(m)).find(|t| t.len() <= 10);
    match pick {
        Some(t) if t.len() >= 4 || (t.len() >= 2 && hi - lo >= 1.0) => return t,
        // More than 10 decades: every k-th power of ten, at most 8.
        None => {
            let powers = within(&[1.0]);
            let k = powers.len().div_ceil(8);
            return powers.into_iter().step_by(k).collect();
        }
        Some(_) => {}
    }
    // Values between 10^lo and 10^hi at a round step (1, 2 or 5 × 10^k), at most 8.
    let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
    let raw = (b - a) / 5.0;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|s| (b - a) / s <= 7.0)
        .unwrap_or(10.0 * p);
    let first = (a / step).ceil() as i64;
    let last = (b / step).floor() as i64;
    (first..=last)
        .map(|i| (i as f64 * step).log10())
        .filter(|t| t.is_finite())
        .collect()
}

/// A log axis drawn as a linear axis of log10 of the values, ticked at [`log_ticks`] and
/// labelled by [`log_tick_label`].
#[derive(Clone)]
struct LogAxis {
    log10: RangedCoordf64,
    ticks: Vec<f64>,
    labels: Vec<String>,
}

impl LogAxis {
    fn new(range: std::ops::Range<f64>, ticks: Vec<f64>) -> LogAxis {
        LogAxis {
            log10: range.into(),
            labels: log_labels(&ticks),
            ticks,
        }
    }
}

impl LogAxis {
    /// The label of the tick at `value` (plotters passes the ticks back as given).
    fn label(&self, value: f64) -> String {
        match self.ticks.iter().position(|t| *t == value) {
            Some(i) => self.labels[i].clone(),
            None => log_tick_label(value),
        }
    }
}

impl Ranged for LogAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.log10.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, _hint: Hint) -> Vec<f64> {
        self.ticks.clone()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.log10.range()
    }
}

impl ValueFormatter<f64> for LogAxis {
    fn format_ext(&self, value: &f64) -> String {
        self.label(*value)
    }
}

/// A log axis's tick label: the value `10^v`, in as few digits as tell it (0.05, 0.2, 1, 20;
/// three significant digits for a grid value like 0.137).
fn log_tick_label(v: f64) -> String {
    significant_label(10f64.powf(v), 3)
}

/// `x` in `sig` significant digits, trailing zeros dropped; in scientific notation outside
/// 1e-4..1e6 (a 1e-12 kg pole would be a row of zeros).
fn significant_label(x: f64, sig: usize) -> String {
    if x != 0.0 && !(1e-4..1e6).contains(&x.abs()) {
        let s = format!("{:.*e}", sig - 1, x);
        return match s.split_once('e') {
            Some((m, e)) if m.contains('.') => {
                format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
            }
            _ => s,
        };
    }
    let digits = (sig as f64 - 1.0 - x.abs().log10().floor()).clamp(0.0, 12.0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The labels of a log axis's `ticks`: 3 significant digits, more where that leaves two
/// ticks with one label (0.0995 and 0.1 on a very narrow grid).
fn log_labels(ticks: &[f64]) -> Vec<String> {
    (3..=12)
        .map(|sig| {
            ticks
                .iter()
                .map(|&t| significant_label(10f64.powf(t), sig))
                .collect::<Vec<_>>()
        })
        .find(|l| l.windows(2).all(|w| w[0] != w[1]))
        .unwrap_or_else(|| ticks.iter().map(|&t| log_tick_label(t)).collect())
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
    render(path, (900, 700), |root| {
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
        let (main, side) = root.split_horizontally(700);
        let mut chart = ChartBuilder::on(&main)
            .caption(
                format!(
                    "{}: mean return over pole mass × half-length ({over}; {fixed})",
                    run_name(run)
                ),
                ("sans-serif", 15),
            )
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
                let c = heat(sweep.mean[i][j], max);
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
        let (bar, key) = side.split_vertically(520);
        colour_bar(
            &bar.margin(50, 10, 8, 70),
            0.0,
            max,
            "mean return (colour)",
            &|v| heat(v, max),
            &|v| format!("{v:.0}"),
            Some((threshold, format!("solved {threshold}"))),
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

    fn labels(ticks: &[f64]) -> Vec<String> {
        log_labels(ticks)
    }

    /// The sweep's log axes are labelled at 1-2-5 values, not at the half-decades the linear
    /// ticks of log10 gave (3.16, 0.32, 1.58); wide and narrow ranges get their own sets.
    #[test]
    fn log_axes_tick_at_round_values() {
        let l = |lo: f64, hi: f64| lo.log10()..hi.log10();
        assert_eq!(
            labels(&log_ticks(l(0.008, 3.5))),
            ["0.01", "0.02", "0.05", "0.1", "0.2", "0.5", "1", "2"]
        );
        assert_eq!(labels(&log_ticks(l(1e-4, 1e3))).len(), 8);
        assert_eq!(labels(&log_ticks(l(1e-4, 1e3)))[0], "0.0001");
        assert_eq!(
            labels(&log_ticks(l(0.25, 0.95))),
            ["0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9"]
        );
        // Narrow: evenly spaced round values over the whole axis.
        assert_eq!(
            labels(&log_ticks(l(0.075, 0.125))),
            ["0.08", "0.09", "0.1", "0.11", "0.12"]
        );
        assert_eq!(
            labels(&log_ticks(l(0.44, 0.56))),
            ["0.44", "0.46", "0.48", "0.5", "0.52", "0.54", "0.56"]
        );
        assert_eq!(
            labels(&log_ticks(l(0.0105, 0.0141))),
            ["0.011", "0.012", "0.013", "0.014"]
        );
        assert!(log_ticks(0.0..0.0).is_empty());
        // Three to four decades: the powers of ten, not linear steps in the top decade.
        assert_eq!(labels(&log_ticks(l(0.15, 600.0))), ["1", "10", "100"]);
        assert_eq!(labels(&log_ticks(l(0.015, 60.0))), ["0.1", "1", "10"]);
        // Twelve decades: every other power of ten, spread over the axis.
        let wide = log_ticks(l(5e-7, 2e6));
        assert!(wide.len() >= 4 && wide.len() <= 8, "{wide:?}");
        assert!(wide[0] < -5.0 && *wide.last().unwrap() > 4.0, "{wide:?}");
        // Labels stay apart on a very narrow grid, and tiny or huge values read as such.
        let narrow = labels(&log_ticks(l(0.0985, 0.1015)));
        assert!(narrow.windows(2).all(|w| w[0] != w[1]), "{narrow:?}");
        let tiny = labels(&log_ticks(l(0.8e-12, 1.25e-12)));
        assert!(
            tiny.iter()
                .all(|t| t.ends_with("e-13") || t.ends_with("e-12")),
            "{tiny:?}"
        );
        assert!(tiny.contains(&"1e-12".to_string()), "{tiny:?}");
        assert_eq!(log_tick_label(20f64.log10()), "20");
        assert_eq!(log_tick_label(0.137f64.log10()), "0.137");
    }

    #[test]
    fn a_tick_at_zero_is_not_negative() {
        assert_eq!(linear_tick_label(-2.8e-17, 0.8), "0.0");
        assert_eq!(linear_tick_label(-0.1, 0.8), "-0.1");
        // A tiny span (a constant context's PCA) keeps its small ticks.
        assert_eq!(
            linear_tick_label(-2e-7, 2e-6),
            RangedCoordf64::format(&-2e-7)
        );
    }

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
        };
        assert_eq!(bar(180.0, 40.0, (120.0, 200.0)).error_bar(), (140.0, 200.0));
        assert_eq!(bar(30.0, 50.0, (0.0, 200.0)).error_bar(), (0.0, 80.0));
        assert_eq!(
            bar(100.0, 5.0, (0.0, f64::INFINITY)).error_bar(),
            (95.0, 105.0)
        );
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

    #[test]
    fn pca_finds_the_dominant_direction_deterministically() {
        // Points along (1, 1, 0) with small noise in the third coordinate.
        let rows: Vec<Vec<f64>> = (0..20)
            .map(|i| {
                let t = i as f64 - 10.0;
                vec![t, t, 0.01 * (i % 3) as f64]
            })
            .collect();
        let p = pca_2d(&rows);
        let q = pca_2d(&rows);
        assert_eq!(p, q);
        // PC1 coordinate is ±sqrt(2)·(t − mean t), mean t = −0.5; PC2 is tiny.
        assert!((p[0].0.abs() - 9.5 * 2f64.sqrt()).abs() < 1e-3);
        assert!(p.iter().all(|(_, b)| b.abs() < 0.05));
    }
}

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
    lines: &[CurveLine],
    worst: &[CurveLine],
    threshold: f64,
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
    let ymax = return_top(
        lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1 + p.2.max(0.0))),
        threshold,
    );
    let title = format!(
        "{}: zero-shot return vs {x_desc} ({seeds} seed{})",
        run_name(run),
        if seeds == 1 { "" } else { "s" }
    );
    render(path, (900, 520), |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(42)
            .y_label_area_size(56)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..ymax)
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
        let mut draw =
            |line: &CurveLine, c: RGBColor, width: u32| -> std::result::Result<(), String> {
                chart
                    .draw_series(LineSeries::new(
                        line.points.iter().map(|p| (slot(p.0), p.1)),
                        c.stroke_width(width),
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
                            .map(|p| Circle::new((slot(p.0), p.1), 3, c.filled())),
                    )
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(line.points.iter().filter(|p| p.2.is_finite()).map(|p| {
                        let x = slot(p.0);
                        PathElement::new(vec![(x, p.1 - p.2), (x, p.1 + p.2)], c.stroke_width(1))
                    }))
                    .map_err(|e| e.to_string())?;
                Ok(())
            };
        for (i, l) in lines.iter().enumerate() {
            draw(l, color(i), 2)?;
        }
        for w in worst {
            let c = if w.name.ends_with("unseen") {
                BLACK
            } else {
                RGBColor(110, 110, 110)
            };
            draw(w, c, 3)?;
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
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}
