//! A study's results ([`Study`], written as `study.json`) and its report ([`render`], written
//! as `REPORT.md`). The report is rendered from the [`Study`] alone: every number in it is a
//! field of `study.json`, and every statement about where the context matters is computed
//! from those numbers.

use serde::Serialize;

use super::results::{R2OverSeeds, SeedsCell};
use crate::config::Config;
use crate::stats::{median, paired_difference, welch_difference, Difference, OverSeeds};

/// Bumped when `study.json`'s layout changes.
pub const STUDY_FORMAT: u32 = 1;

/// The confidence level of every interval, in percent.
pub const CI_PERCENT: u32 = 95;
/// The half-width (return points) under which a difference that covers 0 reads "as well":
/// 2.5% of the 200-step episode cap.
pub const EQUIVALENCE_MARGIN: f64 = 5.0;

/// Everything a study's report says (`study.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Study {
    pub format_version: u32,
    pub config_name: String,
    pub config_path: String,
    pub overrides: Vec<String>,
    pub seeds: Vec<u64>,
    pub n_seeds: usize,
    /// Trials per variant and seed in every evaluation.
    pub trials: usize,
    /// `eval.threshold`: solved means a greedy mean return above it on every training variant.
    pub threshold: f64,
    pub ci_percent: u32,
    /// A difference whose CI covers 0 is called "as well" only when the CI's half-width is
    /// at most this (return points); a wider one is inconclusive.
    pub equivalence_margin: f64,
    /// The fields that differ across the training variants.
    pub hidden_params: Vec<String>,
    pub variants: Vec<StudyVariant>,
    /// The paper's reported returns, on its own variants: reference values, not results.
    pub paper_reference: Vec<PaperValue>,
    pub modes: Vec<ModeStudy>,
    /// Where the context matters: learned vs none, learned vs its zero-context ablation, …
    pub comparisons: Vec<Comparison>,
}

/// A variant and the parameters that vary across the study's variants.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyVariant {
    pub name: String,
    pub split: String,
    pub params: Vec<ParamValue>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamValue {
    pub param: String,
    /// The nominal value (a ranged parameter's: see `range`).
    pub value: f64,
    /// `[a, b]` when the parameter is drawn afresh for every episode.
    pub range: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperValue {
    /// `learned`, `random` or `zero` (the paper's context and its ablations).
    pub context: String,
    /// Approximate mean return the paper reports on its light/medium/heavy variants.
    pub approx_return: f64,
    /// `true` for "this or more" (`195+`).
    pub at_least: bool,
}

/// One context mode's multi-seed run, evaluated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeStudy {
    /// `learned`, `none` or `oracle` (`agent.context`).
    pub mode: String,
    /// The multi-seed run, relative to the study directory.
    pub dir: String,
    pub training: TrainingStats,
    /// The seeds the study planned for this mode; with `study --aggregate` some may be
    /// missing (`missing_seeds`), and every number of the mode is over the others.
    pub planned_seeds: Vec<u64>,
    pub n_planned_seeds: usize,
    pub missing_seeds: Vec<MissingSeed>,
    /// `eval`: every variant with the mode's own context.
    pub eval: Vec<StudyCell>,
    /// `ablate`: own, random, zero and mismatched contexts on the same trials (empty for
    /// `none`, whose z is 0 by construction).
    pub ablation: Vec<StudyCell>,
    /// Per split and context, over seeds of each seed's mean over the split's variants
    /// (from `ablation`, or `eval` for a mode without one).
    pub split_means: Vec<SplitMean>,
    /// R² of a linear probe z → hidden parameter (empty for `none`).
    pub context_r2: Vec<R2Row>,
    pub sweep: Option<SweepStats>,
    /// Figures, relative to the study directory.
    pub figures: Vec<Figure>,
}

/// A planned seed left out of an aggregated study, and why (`not_started`, `running`,
/// `interrupted`, `diverged`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissingSeed {
    pub seed: u64,
    pub state: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SplitMean {
    pub split: String,
    pub context: String,
    pub n_seeds: usize,
    pub mean: f64,
    pub ci95: Option<f64>,
}

/// Over the seeds that solved: how many, and episodes and seconds to solve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainingStats {
    pub n_seeds: usize,
    pub solved: usize,
    pub episodes: Option<SolveStats>,
    pub seconds: Option<SolveStats>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolveStats {
    pub median: f64,
    pub mean: f64,
    pub ci95: Option<f64>,
    pub min: f64,
    pub max: f64,
}

impl SolveStats {
    fn of(values: &[f64]) -> Option<SolveStats> {
        let o = OverSeeds::of(values)?;
        Some(SolveStats {
            median: median(values)?,
            mean: o.mean,
            ci95: o.ci95,
            min: o.min,
            max: o.max,
        })
    }
}

/// One (variant, context) cell over seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyCell {
    pub variant: String,
    pub split: String,
    /// The context the policy got: the mode's own (`learned`, `none`, `oracle`) or an
    /// ablation (`random`, `zero`, `mismatched`).
    pub context: String,
    pub n_seeds: usize,
    /// Mean over seeds of each seed's mean return over the trials.
    pub mean: f64,
    pub ci95: Option<f64>,
    pub seed_means: Vec<f64>,
}

impl StudyCell {
    fn of(c: &SeedsCell) -> StudyCell {
        StudyCell {
            variant: c.variant.clone(),
            split: c.split.into(),
            context: c.context.into(),
            n_seeds: c.over_seeds.n_seeds,
            mean: c.over_seeds.mean,
            ci95: c.over_seeds.ci95,
            seed_means: c.per_seed.iter().map(|p| p.2).collect(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct R2Row {
    pub param: String,
    pub train_in_sample: Option<Stat>,
    pub unseen: Option<Stat>,
}

/// A mean over seeds with its CI.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stat {
    pub n_seeds: usize,
    pub mean: f64,
    pub ci95: Option<f64>,
}

impl Stat {
    fn of(o: &OverSeeds) -> Stat {
        Stat {
            n_seeds: o.n_seeds,
            mean: o.mean,
            ci95: o.ci95,
        }
    }
}

/// The pole-mass × half-length sweep of every seed, cell by cell over seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepStats {
    /// The training seeds swept.
    pub seeds: Vec<u64>,
    pub masspoles: Vec<f64>,
    pub lengths: Vec<f64>,
    /// The grid's size: `n_masspoles × n_lengths = cells`.
    pub n_masspoles: usize,
    pub n_lengths: usize,
    pub cells: usize,
    /// Cells whose mean over seeds is above the threshold.
    pub cells_above_threshold: usize,
    /// Over seeds of each seed's count of cells above the threshold.
    pub seed_cells_above_threshold: Stat,
    /// Mean over the cells of the mean over seeds.
    pub mean_over_cells: f64,
    /// The cells' `force_mag` (the config's `env`).
    pub force_mag: f64,
}

impl SweepStats {
    /// From one sweep per seed (same grid); `None` for no sweep.
    pub fn of(
        seeds: Vec<u64>,
        sweeps: &[crate::eval::Sweep],
        threshold: f64,
        force_mag: f64,
    ) -> Option<SweepStats> {
        let first = sweeps.first()?;
        let mean = crate::eval::Sweep::mean_over(sweeps)?.mean;
        let all: Vec<f64> = mean.iter().flatten().copied().collect();
        let per_seed: Vec<f64> = sweeps
            .iter()
            .map(|s| s.mean.iter().flatten().filter(|&&m| m > threshold).count() as f64)
            .collect();
        Some(SweepStats {
            seeds,
            masspoles: first.masspoles.clone(),
            lengths: first.lengths.clone(),
            n_masspoles: first.masspoles.len(),
            n_lengths: first.lengths.len(),
            cells: all.len(),
            cells_above_threshold: all.iter().filter(|&&m| m > threshold).count(),
            seed_cells_above_threshold: Stat::of(&OverSeeds::of(&per_seed)?),
            mean_over_cells: all.iter().sum::<f64>() / all.len().max(1) as f64,
            force_mag,
        })
    }
}

/// A study mode's `sweep.csv`: one row per grid cell, every parameter of the cell (the grid's
/// two, the rest from `base`), the mean over seeds of each seed's mean return, its CI and the
/// seed means. `seeds` are `(training seed, eval seed)` in the order of `sweeps`.
pub fn write_sweep_over_seeds_csv(
    path: &std::path::Path,
    run: &std::path::Path,
    seeds: &[(u64, u64)],
    trials: usize,
    sweeps: &[crate::eval::Sweep],
    base: &crate::env::CartPoleParams,
) -> crate::error::Result<()> {
    use super::table::{num, opt, param_cells, param_header, strings, write_csv};
    let mut header = strings(&[
        "run",
        "n_seeds",
        "train_seeds",
        "eval_seeds",
        "trials",
        "actions",
    ]);
    header.extend(param_header(None));
    header.extend(strings(&[
        "mean_of_seed_means",
        "ci95_half_width",
        "seed_means",
    ]));
    let joined = |v: Vec<String>| v.join(";");
    let mut rows = Vec::new();
    let Some(first) = sweeps.first() else {
        return write_csv(path, &header, &rows);
    };
    for (i, &m) in first.masspoles.iter().enumerate() {
        for (j, &l) in first.lengths.iter().enumerate() {
            let cell = crate::env::CartPoleParams {
                masspole: m,
                length: l,
                ..*base
            };
            let means: Vec<f64> = sweeps.iter().map(|s| s.mean[i][j]).collect();
            let o = OverSeeds::of(&means).expect("one sweep at least");
            let mut row = vec![
                run.display().to_string(),
                seeds.len().to_string(),
                joined(seeds.iter().map(|s| s.0.to_string()).collect()),
                joined(seeds.iter().map(|s| s.1.to_string()).collect()),
                trials.to_string(),
                "greedy".to_string(),
            ];
            row.extend(param_cells(&cell.into()));
            row.extend([
                num(o.mean),
                opt(o.ci95),
                joined(means.iter().map(|&v| num(v)).collect()),
            ]);
            rows.push(row);
        }
    }
    write_csv(path, &header, &rows)
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figure {
    pub label: String,
    pub path: String,
}

/// `a − b` over seeds, on one split's mean or one variant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// `split` (the mean over a split's variants, per seed) or `variant`.
    pub scope: String,
    /// The split (`train`, `unseen`) or the variant.
    pub name: String,
    pub a: Arm,
    pub b: Arm,
    /// `welch` (two separately trained sets of seeds) or `paired` (the same seeds and trials).
    pub test: String,
    pub a_mean: f64,
    pub b_mean: f64,
    pub n_a: usize,
    pub n_b: usize,
    pub difference: f64,
    pub ci95: Option<f64>,
    /// Whether the CI excludes 0; `None` without a CI (one seed).
    pub detectable: Option<bool>,
}

/// A mode and the context its policy got (its own or an ablation).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Arm {
    pub mode: String,
    pub context: String,
}

impl Arm {
    fn label(&self) -> String {
        if self.mode == self.context {
            self.mode.clone()
        } else {
            format!("{} with {} context", self.mode, self.context)
        }
    }
}

/// One mode's inputs to [`Study::build`].
pub struct ModeInput<'a> {
    pub mode: &'static str,
    pub dir: String,
    /// `(seed, solved, episodes, wall seconds)` per seed.
    pub training: Vec<(u64, bool, usize, f64)>,
    pub planned_seeds: Vec<u64>,
    pub missing_seeds: Vec<MissingSeed>,
    pub eval: &'a [SeedsCell],
    pub ablation: &'a [SeedsCell],
    pub context_r2: &'a [R2OverSeeds],
    pub sweep: Option<SweepStats>,
    pub figures: Vec<Figure>,
}

/// What the study was asked.
pub struct StudyHeader<'a> {
    pub config: &'a Config,
    pub config_path: String,
    pub overrides: Vec<String>,
    pub seeds: Vec<u64>,
    pub trials: usize,
}

impl Study {
    pub fn build(h: StudyHeader, modes: Vec<ModeInput>) -> Study {
        let config = h.config;
        let variants = config.variants(true, true);
        // The parameters that vary across all the variants (the hidden ones and any an unseen
        // variant changes), in the table's order.
        let kind = config.kind();
        let shown: Vec<usize> = kind
            .params()
            .filter(|spec| {
                let first = variants.first().map(|v| spec.get(&v.params));
                variants.iter().any(|v| {
                    Some(spec.get(&v.params)) != first || v.ranges.iter().any(|r| r.0 == spec.row)
                })
            })
            .map(|spec| spec.row)
            .collect();
        let variants = variants
            .iter()
            .map(|v| StudyVariant {
                name: v.name.clone(),
                split: v.split.as_str().into(),
                params: shown
                    .iter()
                    .map(|&i| ParamValue {
                        param: v.param(i).name().into(),
                        value: v.param(i).get(&v.params),
                        range: v.ranges.iter().find(|r| r.0 == i).map(|r| r.1.bounds()),
                    })
                    .collect(),
            })
            .collect();
        let modes: Vec<ModeStudy> = modes.into_iter().map(mode_study).collect();
        let comparisons = comparisons(&modes);
        Study {
            format_version: STUDY_FORMAT,
            config_name: config.name.clone(),
            config_path: h.config_path,
            overrides: h.overrides,
            n_seeds: h.seeds.len(),
            seeds: h.seeds,
            trials: h.trials,
            threshold: config.eval.threshold,
            ci_percent: CI_PERCENT,
            equivalence_margin: EQUIVALENCE_MARGIN,
            hidden_params: config
                .hidden_params()
                .iter()
                .map(|p| p.name().into())
                .collect(),
            variants,
            paper_reference: vec![
                PaperValue {
                    context: "learned".into(),
                    approx_return: 195.0,
                    at_least: true,
                },
                PaperValue {
                    context: "random".into(),
                    approx_return: 115.0,
                    at_least: false,
                },
                PaperValue {
                    context: "zero".into(),
                    approx_return: 190.0,
                    at_least: false,
                },
            ],
            modes,
            comparisons,
        }
    }

    fn mode(&self, mode: &str) -> Option<&ModeStudy> {
        self.modes.iter().find(|m| m.mode == mode)
    }
}

fn mode_study(m: ModeInput) -> ModeStudy {
    let solved: Vec<&(u64, bool, usize, f64)> = m.training.iter().filter(|t| t.1).collect();
    let episodes: Vec<f64> = solved.iter().map(|t| t.2 as f64).collect();
    let seconds: Vec<f64> = solved.iter().map(|t| t.3).collect();
    let eval: Vec<StudyCell> = m.eval.iter().map(StudyCell::of).collect();
    let ablation: Vec<StudyCell> = m.ablation.iter().map(StudyCell::of).collect();
    let source = if ablation.is_empty() {
        &eval
    } else {
        &ablation
    };
    let mut split_means = Vec::new();
    for split in ["train", "unseen"] {
        let mut contexts: Vec<&str> = Vec::new();
        for c in source.iter().filter(|c| c.split == split) {
            if !contexts.contains(&c.context.as_str()) {
                contexts.push(&c.context);
            }
        }
        for context in contexts {
            let v = seed_values(
                source
                    .iter()
                    .filter(|c| c.split == split && c.context == context),
            );
            if let Some(o) = OverSeeds::of(&v) {
                split_means.push(SplitMean {
                    split: split.into(),
                    context: context.into(),
                    n_seeds: o.n_seeds,
                    mean: o.mean,
                    ci95: o.ci95,
                });
            }
        }
    }
    ModeStudy {
        mode: m.mode.into(),
        dir: m.dir,
        training: TrainingStats {
            n_seeds: m.training.len(),
            solved: solved.len(),
            episodes: SolveStats::of(&episodes),
            seconds: SolveStats::of(&seconds),
        },
        n_planned_seeds: m.planned_seeds.len(),
        planned_seeds: m.planned_seeds,
        missing_seeds: m.missing_seeds,
        eval,
        ablation,
        split_means,
        context_r2: m
            .context_r2
            .iter()
            .map(|r| R2Row {
                param: r.param.into(),
                train_in_sample: r.train_in_sample.as_ref().map(Stat::of),
                unseen: r.unseen.as_ref().map(Stat::of),
            })
            .collect(),
        sweep: m.sweep,
        figures: m.figures,
    }
}

/// Per seed, the mean over `cells` of the same split (or the one variant) of each seed's mean.
fn seed_values<'a>(cells: impl Iterator<Item = &'a StudyCell>) -> Vec<f64> {
    let cells: Vec<&StudyCell> = cells.collect();
    let Some(first) = cells.first() else {
        return Vec::new();
    };
    (0..first.seed_means.len())
        .map(|i| cells.iter().map(|c| c.seed_means[i]).sum::<f64>() / cells.len() as f64)
        .collect()
}

/// One side of a comparison: a mode, the context its policy got, and whether its cells are
/// the ablation's (the same trials as the other contexts) or the evaluation's.
type ArmRef<'a> = (&'a ModeStudy, &'a str, bool);

/// learned vs none (Welch), learned vs its zero-context ablation (paired), oracle vs learned
/// (Welch): per split, then per variant.
fn comparisons(modes: &[ModeStudy]) -> Vec<Comparison> {
    let find = |mode: &str| modes.iter().find(|m| m.mode == mode);
    // (a, b, paired).
    let mut pairs: Vec<(ArmRef, ArmRef, bool)> = Vec::new();
    if let Some(l) = find("learned") {
        if let Some(n) = find("none") {
            pairs.push(((l, "learned", false), (n, "none", false), false));
        }
        if !l.ablation.is_empty() {
            pairs.push(((l, "learned", true), (l, "zero", true), true));
        }
        if let Some(o) = find("oracle") {
            pairs.push(((o, "oracle", false), (l, "learned", false), false));
        }
    }
    let cells = |(m, context, ablation): ArmRef| -> Vec<StudyCell> {
        let list = if ablation { &m.ablation } else { &m.eval };
        list.iter()
            .filter(|c| c.context == context)
            .cloned()
            .collect()
    };
    let mut scopes: Vec<(&str, String)> = Vec::new();
    if let Some(first) = modes.first() {
        for split in ["train", "unseen"] {
            if first.eval.iter().any(|c| c.split == split) {
                scopes.push(("split", split.into()));
            }
        }
        scopes.extend(first.eval.iter().map(|c| ("variant", c.variant.clone())));
    }
    let mut out = Vec::new();
    for (scope, name) in &scopes {
        for &(a, b, paired) in &pairs {
            let pick = |arm: ArmRef| {
                let all = cells(arm);
                seed_values(all.iter().filter(|c| match *scope {
                    "split" => &c.split == name,
                    _ => &c.variant == name,
                }))
            };
            let (va, vb) = (pick(a), pick(b));
            let d = if paired {
                paired_difference(&va, &vb)
            } else {
                welch_difference(&va, &vb)
            };
            let Some(Difference { difference, ci95 }) = d.clone() else {
                continue;
            };
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            out.push(Comparison {
                scope: scope.to_string(),
                name: name.clone(),
                a: Arm {
                    mode: a.0.mode.clone(),
                    context: a.1.into(),
                },
                b: Arm {
                    mode: b.0.mode.clone(),
                    context: b.1.into(),
                },
                test: if paired { "paired" } else { "welch" }.into(),
                a_mean: mean(&va),
                b_mean: mean(&vb),
                n_a: va.len(),
                n_b: vb.len(),
                difference,
                ci95,
                detectable: d.and_then(|d| d.detectable()),
            });
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// REPORT.md. Numbers are printed at fixed precisions: returns and differences 1 decimal, R²
// 3, seconds 3, episodes whole (1 decimal for a mean or a median between two); parameters
// as stored. Names and paths go in backticks.

fn ci(mean: f64, ci95: Option<f64>, digits: usize) -> String {
    match ci95 {
        Some(c) => format!("{mean:.digits$} ± {c:.digits$}"),
        None => format!("{mean:.digits$} (no CI: 1 seed)"),
    }
}

fn cell_text(c: Option<&StudyCell>) -> String {
    c.map_or_else(|| "–".into(), |c| ci(c.mean, c.ci95, 1))
}

fn signed(v: f64, digits: usize) -> String {
    format!("{v:+.digits$}")
}

fn verdict(c: &Comparison) -> &'static str {
    match c.detectable {
        Some(false) => "no detectable difference",
        Some(true) if c.difference > 0.0 => "higher",
        Some(true) => "lower",
        None => "no CI (1 seed)",
    }
}

fn difference_text(c: &Comparison) -> String {
    match c.ci95 {
        Some(ci) => format!("{} ± {ci:.1}", signed(c.difference, 1)),
        None => signed(c.difference, 1),
    }
}

fn row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn header(cells: &[&str]) -> String {
    let mut s = row(&cells.iter().map(|c| c.to_string()).collect::<Vec<_>>());
    s.push_str(&row(&cells
        .iter()
        .map(|_| "---".to_string())
        .collect::<Vec<_>>()));
    s
}

fn code(s: &str) -> String {
    format!("`{s}`")
}

/// `REPORT.md` from a study's data.
pub fn render(s: &Study) -> String {
    let mut out = String::new();
    let pct = s.ci_percent;
    out.push_str(&format!("# Study of {}\n\n", code(&s.config_name)));
    let overrides = if s.overrides.is_empty() {
        "no overrides".to_string()
    } else {
        let o: Vec<String> = s
            .overrides
            .iter()
            .map(|o| code(&format!("--set {o}")))
            .collect();
        format!("overrides {}", o.join(", "))
    };
    let seeds: Vec<String> = s.seeds.iter().map(|v| v.to_string()).collect();
    out.push_str(&format!(
        "Config {} from {}, {overrides}. Training seeds: {} ({}). Every evaluation: {} trials \
         per variant and seed, greedy actions. A seed *solved* when its greedy mean return was \
         above {} on every training variant. Every value is a mean over seeds of each seed's \
         mean return over its trials, ± the half-width of a {pct}% Student-t confidence \
         interval over seeds. Every number here is a field of {}; the statements are computed \
         from them.\n\n",
        code(&s.config_name),
        code(&s.config_path),
        s.n_seeds,
        seeds.join(", "),
        s.trials,
        s.threshold,
        code("study.json"),
    ));
    // Said before any number: an aggregate of unfinished shards leaves seeds out.
    for m in s.modes.iter().filter(|m| !m.missing_seeds.is_empty()) {
        let missing: Vec<String> = m
            .missing_seeds
            .iter()
            .map(|x| format!("{} ({})", x.seed, x.state))
            .collect();
        out.push_str(&format!(
            "**Incomplete:** mode {} is aggregated over {} of its {} planned seeds; every number \
             of it here leaves out seed {}.\n\n",
            code(&m.mode),
            m.training.n_seeds,
            m.n_planned_seeds,
            missing.join(", ")
        ));
    }
    variants_section(s, &mut out);
    returns_section(s, &mut out);
    ablations_section(s, &mut out);
    paper_section(s, &mut out);
    matters_section(s, &mut out);
    training_section(s, &mut out);
    quality_section(s, &mut out);
    sweep_section(s, &mut out);
    figures_section(s, &mut out);
    out
}

/// The hidden parameters and every variant with the parameters that vary.
fn variants_section(s: &Study, out: &mut String) {
    out.push_str("## Hidden parameters and variants\n\n");
    let hidden: Vec<String> = s.hidden_params.iter().map(|p| code(p)).collect();
    out.push_str(&format!(
        "Hidden parameters (they differ across the training variants): {}.\n\n",
        if hidden.is_empty() {
            "none".into()
        } else {
            hidden.join(", ")
        }
    ));
    if let Some(first) = s.variants.first() {
        let mut h = vec!["variant".to_string(), "split".to_string()];
        h.extend(first.params.iter().map(|p| code(&p.param)));
        let h: Vec<&str> = h.iter().map(String::as_str).collect();
        out.push_str(&header(&h));
        for v in &s.variants {
            let mut cells = vec![code(&v.name), v.split.clone()];
            cells.extend(v.params.iter().map(|p| match p.range {
                Some([a, b]) => format!("{a}–{b} (per episode)"),
                None => format!("{}", p.value),
            }));
            out.push_str(&row(&cells));
        }
        out.push('\n');
    }
}

/// The key table: every variant under each mode with its own context.
fn returns_section(s: &Study, out: &mut String) {
    let pct = s.ci_percent;
    out.push_str(&format!(
        "## Return by context mode (mean ± {pct}% CI over seeds)\n\n"
    ));
    let mut h = vec!["variant".to_string(), "split".to_string()];
    h.extend(s.modes.iter().map(|m| m.mode.clone()));
    let h: Vec<&str> = h.iter().map(String::as_str).collect();
    out.push_str(&header(&h));
    for v in &s.variants {
        let mut cells = vec![code(&v.name), v.split.clone()];
        for m in &s.modes {
            cells.push(cell_text(m.eval.iter().find(|c| c.variant == v.name)));
        }
        out.push_str(&row(&cells));
    }
    out.push('\n');
    let n: Vec<String> = s
        .modes
        .iter()
        .map(|m| {
            let n = m.eval.first().map_or(0, |c| c.n_seeds);
            format!("{} over {n} seeds", m.mode)
        })
        .collect();
    out.push_str(&format!("Seeds per column: {}.\n\n", n.join(", ")));
}

/// Per mode with a context to ablate, its ablations on the same trials.
fn ablations_section(s: &Study, out: &mut String) {
    for m in s.modes.iter().filter(|m| !m.ablation.is_empty()) {
        out.push_str(&format!(
            "## Ablations of the {} context (same agents, same trials)\n\n",
            m.mode
        ));
        let contexts: Vec<String> = {
            let mut c: Vec<String> = Vec::new();
            for cell in &m.ablation {
                if !c.contains(&cell.context) {
                    c.push(cell.context.clone());
                }
            }
            c
        };
        let mut h = vec!["variant".to_string(), "split".to_string()];
        h.extend(contexts.iter().cloned());
        let h: Vec<&str> = h.iter().map(String::as_str).collect();
        out.push_str(&header(&h));
        for v in &s.variants {
            let mut cells = vec![code(&v.name), v.split.clone()];
            for c in &contexts {
                cells.push(cell_text(
                    m.ablation
                        .iter()
                        .find(|x| x.variant == v.name && &x.context == c),
                ));
            }
            out.push_str(&row(&cells));
        }
        out.push('\n');
    }
}

/// The paper's reported numbers, as labelled reference values beside ours.
fn paper_section(s: &Study, out: &mut String) {
    out.push_str("## The paper's reported numbers (reference values only)\n\n");
    out.push_str(
        "The paper reports these on *its* light/medium/heavy variants, not on this config's; \
         they are shown for orientation, not as results of this study. Ours: the mean over \
         seeds of each seed's mean over the split's variants, from the ablation of the learned \
         context.\n\n",
    );
    out.push_str(&header(&[
        "context",
        "paper (its variants; reference)",
        "ours, training variants",
        "ours, unseen variants",
    ]));
    let learned = s.mode("learned");
    for p in &s.paper_reference {
        let ours = |split: &str| -> String {
            learned
                .and_then(|m| {
                    m.split_means
                        .iter()
                        .find(|x| x.split == split && x.context == p.context)
                })
                .map_or_else(|| "–".into(), |x| ci(x.mean, x.ci95, 1))
        };
        out.push_str(&row(&[
            p.context.clone(),
            format!("≈ {}{}", p.approx_return, if p.at_least { "+" } else { "" }),
            ours("train"),
            ours("unseen"),
        ]));
    }
    out.push('\n');
}

/// Where the context matters: the comparisons, per split and per variant.
fn matters_section(s: &Study, out: &mut String) {
    let pct = s.ci_percent;
    out.push_str("## Where the context matters\n\n");
    if s.comparisons.is_empty() {
        out.push_str(
            "Nothing to compare: a comparison needs the learned mode with `none` or `oracle` \
             beside it (`--contexts learned,none,oracle`), or a learned context to ablate.\n\n",
        );
        return;
    }
    out.push_str(&format!(
        "Differences of means over seeds, ± the half-width of their {pct}% CI: Welch's for two \
         separately trained sets of seeds, paired for one agent under two contexts on the same \
         trials. A CI that covers 0 is reported as *no detectable difference*; it is read as \
         \"does as well\" only when the CI is narrower than ±{} return points, and as \
         inconclusive otherwise. Each interval is a 95% one on its own, with no correction for the \
         many comparisons below: among a few dozen with no real effect, one or two would read \
         as a difference by chance.\n\n",
        s.equivalence_margin
    ));
    for c in s.comparisons.iter().filter(|c| c.scope == "split") {
        let what = match c.name.as_str() {
            "train" => "training variants",
            "unseen" => "unseen variants",
            other => other,
        };
        out.push_str(&format!(
            "- {what}: {} − {} = {} ({}; {:.1} vs {:.1}): {}.\n",
            c.a.label(),
            c.b.label(),
            difference_text(c),
            match c.test.as_str() {
                "paired" => format!("paired, {} seeds", c.n_a),
                t => format!("{t}, {} vs {} seeds", c.n_a, c.n_b),
            },
            c.a_mean,
            c.b_mean,
            plain(c, s.equivalence_margin)
        ));
    }
    out.push('\n');
    let kinds: Vec<(Arm, Arm)> = {
        let mut k: Vec<(Arm, Arm)> = Vec::new();
        for c in s.comparisons.iter().filter(|c| c.scope == "variant") {
            if !k.iter().any(|(a, b)| *a == c.a && *b == c.b) {
                k.push((c.a.clone(), c.b.clone()));
            }
        }
        k
    };
    if !kinds.is_empty() {
        let mut h = vec!["variant".to_string()];
        h.extend(
            kinds
                .iter()
                .map(|(a, b)| format!("{} − {}", a.label(), b.label())),
        );
        let h: Vec<&str> = h.iter().map(String::as_str).collect();
        out.push_str(&header(&h));
        for v in &s.variants {
            let mut cells = vec![code(&v.name)];
            for (a, b) in &kinds {
                cells.push(
                    s.comparisons
                        .iter()
                        .find(|c| {
                            c.scope == "variant" && c.name == v.name && c.a == *a && c.b == *b
                        })
                        .map_or_else(
                            || "–".into(),
                            |c| format!("{} ({})", difference_text(c), verdict(c)),
                        ),
                );
            }
            out.push_str(&row(&cells));
        }
        out.push('\n');
        for (a, b) in &kinds {
            let of = |want: Option<bool>| -> Vec<String> {
                s.comparisons
                    .iter()
                    .filter(|c| {
                        c.scope == "variant" && c.a == *a && c.b == *b && c.detectable == want
                    })
                    .map(|c| code(&c.name))
                    .collect()
            };
            let (same, differ) = (of(Some(false)), of(Some(true)));
            let verdict = match (same.is_empty(), differ.is_empty()) {
                (_, true) => "no detectable difference on any variant".to_string(),
                (true, false) => "a detectable difference on every variant".to_string(),
                (false, false) => format!(
                    "no detectable difference on {}; a difference on {}",
                    same.join(", "),
                    differ.join(", ")
                ),
            };
            out.push_str(&format!("- {} vs {}: {verdict}.\n", a.label(), b.label()));
        }
        out.push('\n');
    }
}

/// Episodes and seconds to solve per mode.
fn training_section(s: &Study, out: &mut String) {
    out.push_str("## Training: episodes and seconds to solve (over the seeds that solved)\n\n");
    out.push_str(&header(&[
        "mode",
        "solved",
        "episodes: median",
        "mean ± CI",
        "range",
        "seconds: median",
        "mean ± CI",
        "range",
    ]));
    for m in &s.modes {
        let t = &m.training;
        // `whole`: episode counts, printed without decimals where they are whole (a median
        // of an even count may end in .5; a mean is a mean).
        let stats = |st: &Option<SolveStats>, d: usize, whole: bool| -> [String; 3] {
            let v = |x: f64| {
                if whole && x.fract() == 0.0 {
                    format!("{x:.0}")
                } else {
                    format!("{x:.d$}")
                }
            };
            match st {
                Some(st) => [
                    v(st.median),
                    ci(st.mean, st.ci95, d),
                    format!("{}–{}", v(st.min), v(st.max)),
                ],
                None => ["–".into(), "–".into(), "–".into()],
            }
        };
        let mut cells = vec![m.mode.clone(), format!("{}/{}", t.solved, t.n_seeds)];
        cells.extend(stats(&t.episodes, 1, true));
        cells.extend(stats(&t.seconds, 3, false));
        out.push_str(&row(&cells));
    }
    out.push_str(
        "\nSeconds are wall-clock training time of each seed (seeds train in parallel, so they \
         depend on the machine's load).\n\n",
    );
}

/// R² of the linear probe z → hidden parameter per mode.
fn quality_section(s: &Study, out: &mut String) {
    out.push_str("## Context quality (R² of a linear probe z → hidden parameter)\n\n");
    out.push_str(
        "Fitted on the training variants' probes (in-sample, so optimistic) and applied to the \
         unseen variants' (out of sample); mean ± CI over seeds.\n\n",
    );
    out.push_str(&header(&[
        "mode",
        "parameter",
        "in-sample (training)",
        "unseen",
    ]));
    for m in &s.modes {
        if m.context_r2.is_empty() {
            out.push_str(&row(&[
                m.mode.clone(),
                "–".into(),
                "z is 0 by construction".into(),
                "–".into(),
            ]));
        }
        for r in &m.context_r2 {
            let st = |v: &Option<Stat>| {
                v.as_ref().map_or_else(
                    || "n/a".to_string(),
                    |v| format!("{} ({} seeds)", ci(v.mean, v.ci95, 3), v.n_seeds),
                )
            };
            out.push_str(&row(&[
                m.mode.clone(),
                code(&r.param),
                st(&r.train_in_sample),
                st(&r.unseen),
            ]));
        }
    }
    out.push('\n');
}

/// The sweep per mode.
fn sweep_section(s: &Study, out: &mut String) {
    out.push_str("## Pole-mass × half-length sweep\n\n");
    for m in &s.modes {
        match &m.sweep {
            Some(w) => {
                let (m0, m1) = (w.masspoles.first(), w.masspoles.last());
                let (l0, l1) = (w.lengths.first(), w.lengths.last());
                let c = &w.seed_cells_above_threshold;
                out.push_str(&format!(
                    "- {}: {} × {} cells (pole mass {:.2}–{:.2} kg, half-length {:.2}–{:.2} m, \
                     log-spaced; force_mag {}), {} trials per cell and seed, every seed swept \
                     ({} seeds). Cell by cell over seeds: {} of {} cells above {}, mean over \
                     cells {:.1}. Cells above {} per seed: {:.1}.\n",
                    m.mode,
                    w.n_masspoles,
                    w.n_lengths,
                    m0.copied().unwrap_or(f64::NAN),
                    m1.copied().unwrap_or(f64::NAN),
                    l0.copied().unwrap_or(f64::NAN),
                    l1.copied().unwrap_or(f64::NAN),
                    w.force_mag,
                    s.trials,
                    w.seeds.len(),
                    w.cells_above_threshold,
                    w.cells,
                    s.threshold,
                    w.mean_over_cells,
                    s.threshold,
                    c.mean
                ));
                if let Some(ci95) = c.ci95 {
                    out.pop();
                    out.pop();
                    out.push_str(&format!(" ± {ci95:.1}.\n"));
                }
            }
            None => out.push_str(&format!("- {}: not swept.\n", m.mode)),
        }
    }
    out.push('\n');
}

/// Links to the figures.
fn figures_section(s: &Study, out: &mut String) {
    out.push_str("## Figures\n\n");
    for m in &s.modes {
        let links: Vec<String> = m
            .figures
            .iter()
            .map(|f| format!("[{}]({})", f.label, f.path))
            .collect();
        out.push_str(&format!("- {}: {}\n", m.mode, links.join(" · ")));
    }
}

/// The verdict of a split comparison, in words: what no detectable difference means depends
/// on what is compared.
fn plain(c: &Comparison, margin: f64) -> String {
    if c.detectable == Some(false) && c.ci95.is_some_and(|ci| ci > margin) {
        return format!(
            "no detectable difference, but inconclusive: the CI is wider than ±{margin}, so \
             neither \"the same\" nor \"different\" is shown; more seeds would tell"
        );
    }
    let same = match (c.a.context.as_str(), c.b.context.as_str()) {
        ("learned", "none") => {
            "no detectable difference: the context does not matter here (a \
                                policy trained without one does as well)"
        }
        ("learned", "zero") => {
            "no detectable difference: the context does not matter here (the \
                                trained policy does as well with z = 0)"
        }
        ("oracle", "learned") => {
            "no detectable difference: the learned context does as well as \
                                  the true parameters"
        }
        _ => "no detectable difference",
    };
    match c.detectable {
        Some(false) => same.into(),
        Some(true) if c.difference > 0.0 => format!("{} is higher", c.a.label()),
        Some(true) => format!("{} is higher", c.b.label()),
        None => "one seed, no CI".into(),
    }
}
