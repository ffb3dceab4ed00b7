//! A log axis for plotters: ticks at round values (1-2-5, or evenly spaced on a narrow range)
//! and labels in as few digits as tell them apart.

use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Tick positions (log10 of the values) for a log axis spanning `range` (in log10): the
/// 1-2-5 sequence (0.01, 0.02, 0.05, 0.1, …), or 1…9 × 10^k where that gives more ticks, or
/// only (every k-th of) the powers of ten where 1-2-5 gives more than 10 (beyond ~3.3
/// decades); a range under a decade with fewer than four of those (0.08–0.12) gets evenly
/// spaced round values (0.08, 0.09, …, 0.12), as a linear axis would — never tick labels at
/// half-decades (3.16, 1.58), read as arbitrary.
pub(super) fn log_ticks(range: std::ops::Range<f64>) -> Vec<f64> {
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
pub(super) struct LogAxis {
    log10: RangedCoordf64,
    ticks: Vec<f64>,
    labels: Vec<String>,
}

impl LogAxis {
    pub(super) fn new(range: std::ops::Range<f64>, ticks: Vec<f64>) -> LogAxis {
        LogAxis {
            log10: range.into(),
            labels: log_labels(&ticks),
            ticks,
        }
    }
}

impl LogAxis {
    /// The label of the tick at `value` (plotters passes the ticks back as given).
    pub(super) fn label(&self, value: f64) -> String {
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
}
