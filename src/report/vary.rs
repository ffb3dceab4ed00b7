//! `study --vary PATH=V1,V2,…`'s report: one study per value of a config field, each compared
//! with the first value by [`super::compare::compare`] ([`VaryReport`], written as `vary.json`,
//! rendered as the top `REPORT.md` by [`render`]).

use serde::Serialize;

use super::compare::{compare, Report, Side, NORMALISATION};
use super::study::{verdict_sentence, CI_PERCENT};
use crate::error::Result;
use crate::stats::rliable::{Bootstrap, Interval};
use crate::stats::Difference;

/// Bumped when `vary.json`'s layout changes.
pub const VARY_FORMAT: u32 = 1;

/// Everything the `--vary` report says (`vary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct VaryReport {
    pub format_version: u32,
    pub config_name: String,
    pub config_path: String,
    /// The field varied and its values, as given; the first is the reference.
    pub path: String,
    pub values: Vec<String>,
    /// Each value's study directory, relative to this one.
    pub dirs: Vec<String>,
    /// `--set` overrides every value's study shares (its own `PATH=VALUE` comes last in each).
    pub overrides: Vec<String>,
    pub seeds: Vec<u64>,
    pub contexts: Vec<String>,
    pub trials: usize,
    pub ci_percent: u32,
    pub equivalence_margin: f64,
    pub normalisation: String,
    /// Per value, mode and split: the mean over seeds and the IQM (from the comparisons).
    pub summary: Vec<SummaryRow>,
    /// Value `i` (A) against the first value (B), for `i` from the second on: `metarl compare
    /// DIR/PATH=Vi DIR/PATH=V1` exactly.
    pub comparisons: Vec<Report>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SummaryRow {
    pub value: String,
    pub mode: String,
    pub split: String,
    pub n_seeds: usize,
    /// Over seeds of each seed's mean return over the split's variants.
    pub mean: f64,
    pub ci95: Option<f64>,
    /// Of the normalised scores of every seed on every variant of the split.
    pub iqm: Interval,
}

/// What every value's study shares, for the report's opening.
pub struct VaryHeader<'a> {
    pub config_name: &'a str,
    pub config_path: &'a str,
    pub path: &'a str,
    pub values: &'a [String],
    pub dirs: Vec<String>,
    pub overrides: &'a [String],
    pub seeds: &'a [u64],
    pub contexts: Vec<String>,
    pub trials: usize,
}

impl VaryReport {
    /// `sides[i]` is value `i`'s study.
    pub fn build(h: VaryHeader, sides: &[Side], bootstrap: Bootstrap) -> Result<VaryReport> {
        let comparisons = sides[1..]
            .iter()
            .map(|s| compare(s, &sides[0], bootstrap))
            .collect::<Result<Vec<_>>>()?;
        let mut summary = Vec::new();
        for (i, value) in h.values.iter().enumerate() {
            // The first value is every comparison's B; the others are their own's A.
            let (report, a_side) = match i {
                0 => (&comparisons[0], false),
                _ => (&comparisons[i - 1], true),
            };
            for row in report.rows.iter().filter(|r| r.scope == "split") {
                let iqm = report
                    .aggregates
                    .iter()
                    .find(|g| g.mode_a == row.mode_a && g.split == row.split)
                    .map(|g| {
                        if a_side {
                            g.aggregates.iqm_a
                        } else {
                            g.aggregates.iqm_b
                        }
                    });
                let Some(iqm) = iqm else { continue };
                summary.push(SummaryRow {
                    value: value.clone(),
                    mode: row.mode_a.clone(),
                    split: row.split.clone(),
                    n_seeds: if a_side { row.n_a } else { row.n_b },
                    mean: if a_side { row.a_mean } else { row.b_mean },
                    ci95: if a_side { row.a_ci95 } else { row.b_ci95 },
                    iqm,
                });
            }
        }
        // The first value's rows come from the first comparison: the modes it shares with
        // the second value. Keep the report's order: mode, split, then value.
        Ok(VaryReport {
            format_version: VARY_FORMAT,
            config_name: h.config_name.into(),
            config_path: h.config_path.into(),
            path: h.path.into(),
            values: h.values.to_vec(),
            dirs: h.dirs,
            overrides: h.overrides.to_vec(),
            seeds: h.seeds.to_vec(),
            contexts: h.contexts,
            trials: h.trials,
            ci_percent: CI_PERCENT,
            // Every comparison's margin is the study config's world's (the same world).
            equivalence_margin: comparisons[0].equivalence_margin,
            normalisation: NORMALISATION.into(),
            summary,
            comparisons,
        })
    }
}

fn code(s: &str) -> String {
    format!("`{s}`")
}

fn row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn header(cells: &[String]) -> String {
    let mut s = row(cells);
    s.push_str(&row(&cells
        .iter()
        .map(|_| "---".to_string())
        .collect::<Vec<_>>()));
    s
}

fn split_name(split: &str) -> &str {
    match split {
        "train" => "training",
        other => other,
    }
}

fn interval(i: &Interval) -> String {
    format!("{:.3} [{:.3}, {:.3}]", i.estimate, i.low, i.high)
}

/// The top `REPORT.md`: what was varied and where each study is, per value the mean and IQM
/// per mode and split, then each value against the first, with how each number is computed.
pub fn render(r: &VaryReport) -> String {
    let mut out = String::new();
    let values: Vec<String> = r.values.iter().map(|v| code(v)).collect();
    out.push_str(&format!(
        "# {} varied: {} (study of {})\n\n",
        code(&r.path),
        values.join(", "),
        code(&r.config_name)
    ));
    let links: Vec<String> = r
        .values
        .iter()
        .zip(&r.dirs)
        .map(|(v, d)| format!("[{}]({d}/REPORT.md)", code(v)))
        .collect();
    let shared: String = r.overrides.iter().map(|o| format!(" --set {o}")).collect();
    let seeds: Vec<String> = r.seeds.iter().map(u64::to_string).collect();
    out.push_str(&format!(
        "Each value is the study `metarl study --config {} --seeds {}{shared} --set {}=VALUE` in \
         its own directory, with its own report: {}. Every value trains the same {} seeds ({}) \
         in the modes {}, and every evaluation runs {} trials per variant and seed. Every \
         number here is a field of {}.\n\n",
        r.config_path,
        crate::run::seeds::seeds_text(&r.seeds),
        r.path,
        links.join(", "),
        r.seeds.len(),
        seeds.join(", "),
        r.contexts.join(", "),
        r.trials,
        code("vary.json"),
    ));
    let modes: Vec<String> = {
        let mut m: Vec<String> = Vec::new();
        for s in &r.summary {
            if !m.contains(&s.mode) {
                m.push(s.mode.clone());
            }
        }
        m
    };
    let mut h = vec!["mode".to_string(), "split".to_string()];
    h.extend(values.iter().cloned());
    let cell = |mode: &str, split: &str, value: &str| {
        r.summary
            .iter()
            .find(|s| s.mode == mode && s.split == split && s.value == value)
    };
    out.push_str(&format!(
        "## Return per value (mean ± {}% CI over seeds of each seed's mean over the split's \
         variants)\n\n",
        r.ci_percent
    ));
    out.push_str(&header(&h));
    for mode in &modes {
        for split in ["train", "unseen"] {
            let cells: Vec<String> = r
                .values
                .iter()
                .map(|v| {
                    cell(mode, split, v).map_or_else(
                        || "–".into(),
                        |s| match s.ci95 {
                            Some(c) => format!("{:.1} ± {c:.1}", s.mean),
                            None => format!("{:.1} (no CI: 1 seed)", s.mean),
                        },
                    )
                })
                .collect();
            if cells.iter().all(|c| c == "–") {
                continue;
            }
            let mut line = vec![mode.clone(), split_name(split).to_string()];
            line.extend(cells);
            out.push_str(&row(&line));
        }
    }
    out.push('\n');
    out.push_str(&format!(
        "## IQM of normalised scores ({}% stratified-bootstrap CI)\n\n",
        r.ci_percent
    ));
    out.push_str(&header(&h));
    for mode in &modes {
        for split in ["train", "unseen"] {
            let cells: Vec<String> = r
                .values
                .iter()
                .map(|v| cell(mode, split, v).map_or_else(|| "–".into(), |s| interval(&s.iqm)))
                .collect();
            if cells.iter().all(|c| c == "–") {
                continue;
            }
            let mut line = vec![mode.clone(), split_name(split).to_string()];
            line.extend(cells);
            out.push_str(&row(&line));
        }
    }
    out.push('\n');
    let reference = &r.values[0];
    out.push_str(&format!(
        "## Each value against the first, {}\n\n",
        code(reference)
    ));
    for (value, c) in r.values[1..].iter().zip(&r.comparisons) {
        let dir_a = &r.dirs[r.values.iter().position(|v| v == value).unwrap_or(0)];
        out.push_str(&format!(
            "{} − {} (every variant: `metarl compare {dir_a} {}`, run in this directory):\n\n",
            code(value),
            code(reference),
            r.dirs[0]
        ));
        for x in c.rows.iter().filter(|x| x.scope == "split") {
            let d = Difference {
                difference: x.difference,
                ci95: x.ci95,
                df: x.df,
            };
            let diff = match x.ci95 {
                Some(ci) => format!("{:+.1} ± {ci:.1}", x.difference),
                None => format!("{:+.1}", x.difference),
            };
            let test = match x.test.as_str() {
                "paired" => format!("paired, {} seeds", x.n_a),
                t => format!("{t}, {} vs {} seeds", x.n_a, x.n_b),
            };
            let g = c
                .aggregates
                .iter()
                .find(|g| g.mode_a == x.mode_a && g.split == x.split);
            let agg = g.map_or_else(String::new, |g| {
                format!(
                    "; IQM difference {}, P({} > {}) {}",
                    interval(&g.aggregates.iqm_difference),
                    code(value),
                    code(reference),
                    interval(&g.aggregates.probability_of_improvement)
                )
            });
            out.push_str(&format!(
                "- {}, {} variants: {diff} ({test}; {:.1} vs {:.1}): {}{agg}.\n",
                x.mode_a,
                split_name(&x.split),
                x.a_mean,
                x.b_mean,
                verdict_sentence(
                    &d,
                    &code(value),
                    &code(reference),
                    None,
                    r.equivalence_margin
                ),
            ));
        }
        out.push('\n');
    }
    let first = &r.comparisons[0];
    out.push_str(&format!(
        "Means are over seeds of each seed's mean return over its trials, ± the half-width of a \
         {}% Student-t CI. A difference is paired (t on the per-seed differences: every value \
         trains the same seeds and evaluates the same trials) unless the seeds that finished \
         differ, then Welch's. A CI that covers 0 is \"no detectable difference\", \
         inconclusive when wider than ±{}; the intervals are not corrected for the many \
         comparisons. Across variants (rliable, Agarwal et al. 2021): the interquartile mean \
         (IQM) of the normalised scores of every seed on every variant of the split, and P(A > \
         B), the chance that a seed of one value beats a seed of the other on a variant (ties \
         ½), averaged over the variants. Normalised score: {}. Intervals: a stratified \
         bootstrap, {} resamples with seed {}, seeds drawn with replacement within each \
         variant, each value independently; the 2.5th–97.5th percentile of the resampled \
         statistic.\n",
        r.ci_percent,
        r.equivalence_margin,
        r.normalisation,
        first.bootstrap.resamples,
        first.bootstrap.seed
    ));
    out
}
