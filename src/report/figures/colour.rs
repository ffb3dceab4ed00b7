//! Colours: the categorical palette of variants and the ordered viridis scale with its bar.

use plotters::prelude::*;

use super::chart::{Area, DrawResult};

/// Viridis (five anchors, linear between them) for `t` in `[0, 1]`: ordered, readable in
/// grey and by most colour-blind readers.
pub(super) fn viridis(t: f64) -> RGBColor {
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
pub(super) fn colour_bar(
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
pub(super) const PALETTE: [RGBColor; 12] = [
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

pub(super) fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}
