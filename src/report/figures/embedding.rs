//! The context embedding: PCA of context vectors, one panel coloured by variant and one per
//! varying hidden parameter.

use std::path::Path;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::chart::{render, run_name, Area, Chart};
use super::colour::{color, colour_bar, viridis};
use crate::config::Split;
use crate::env::ParamRef;
use crate::error::Result;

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
pub(super) fn linear_tick_label(v: f64, span: f64) -> String {
    let v = if v.abs() <= 1e-9 * span.abs() { 0.0 } else { v };
    RangedCoordf64::format(&v)
}

/// The hidden parameters whose value differs between `contexts`' probes: one PCA panel each.
pub fn varying_params(hidden: &[ParamRef], contexts: &[crate::eval::Context]) -> Vec<ParamRef> {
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
#[cfg(test)]
mod tests {
    use super::*;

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
