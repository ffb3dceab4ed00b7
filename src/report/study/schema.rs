//! `study.json`'s layout: what a study's report says, every number of it a field here.

use serde::{Deserialize, Serialize};

use crate::report::results::SeedsCell;
use crate::stats::{median, Difference, OverSeeds};

/// Bumped when `study.json`'s layout changes.
pub const STUDY_FORMAT: u32 = 1;

/// The confidence level of every interval, in percent.
pub const CI_PERCENT: u32 = 95;
/// The half-width (return points) under which a difference that covers 0 reads "as well":
/// 2.5% of CartPole's 200-step episode cap (a study scales it to its world's returns).
pub const EQUIVALENCE_MARGIN: f64 = 5.0;

fn cartpole_kind() -> String {
    crate::env::EnvKind::CartPole.name().into()
}

/// Everything a study's report says (`study.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Study {
    pub format_version: u32,
    pub config_name: String,
    pub config_path: String,
    /// The config's `env.kind` (a study.json written before the field: CartPole's).
    #[serde(default = "cartpole_kind")]
    pub env_kind: String,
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyVariant {
    pub name: String,
    pub split: String,
    pub params: Vec<ParamValue>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamValue {
    pub param: String,
    /// The nominal value (a ranged parameter's: see `range`).
    pub value: f64,
    /// `[a, b]` when the parameter is drawn afresh for every episode.
    pub range: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperValue {
    /// `learned`, `random` or `zero` (the paper's context and its ablations).
    pub context: String,
    /// Approximate mean return the paper reports on its light/medium/heavy variants.
    pub approx_return: f64,
    /// `true` for "this or more" (`195+`).
    pub at_least: bool,
}

/// One context mode's multi-seed run, evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The same grid at every other combination of the unswept hidden parameters a training
    /// variant has (`reversed.json`: the reversed motor), one sweep each.
    #[serde(default)]
    pub other_sweeps: Vec<SweepStats>,
    /// Figures, relative to the study directory.
    pub figures: Vec<Figure>,
}

/// A planned seed left out of an aggregated study, and why (`not_started`, `running`,
/// `interrupted`, `diverged`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissingSeed {
    pub seed: u64,
    pub state: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitMean {
    pub split: String,
    pub context: String,
    pub n_seeds: usize,
    pub mean: f64,
    pub ci95: Option<f64>,
}

/// Over the seeds that solved: how many, and episodes and seconds to solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingStats {
    pub n_seeds: usize,
    pub solved: usize,
    /// The worker threads of each session that trained the mode (`--threads`, else the
    /// host's cores), from its `run.json`; empty when unknown.
    #[serde(default)]
    pub threads: Vec<usize>,
    /// Whether it was trained in shards (several processes, possibly side by side).
    #[serde(default)]
    pub sharded: bool,
    pub episodes: Option<SolveStats>,
    pub seconds: Option<SolveStats>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    pub median: f64,
    pub mean: f64,
    pub ci95: Option<f64>,
    pub min: f64,
    pub max: f64,
}

impl SolveStats {
    pub(super) fn of(values: &[f64]) -> Option<SolveStats> {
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    pub(super) fn of(c: &SeedsCell) -> StudyCell {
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct R2Row {
    pub param: String,
    pub train_in_sample: Option<Stat>,
    pub unseen: Option<Stat>,
}

/// A mean over seeds with its CI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    pub n_seeds: usize,
    pub mean: f64,
    pub ci95: Option<f64>,
}

impl Stat {
    pub(super) fn of(o: &OverSeeds) -> Stat {
        Stat {
            n_seeds: o.n_seeds,
            mean: o.mean,
            ci95: o.ci95,
        }
    }
}

/// The pole-mass × half-length sweep of every seed, cell by cell over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The cells' `force_mag` (the config's `env`, or the slice's).
    pub force_mag: f64,
    /// The hidden parameters the grid does not sweep, at this sweep's values (`force_mag` −10
    /// for `reversed.json`'s reversed motor); empty when every hidden parameter is swept.
    #[serde(default)]
    pub fixed: Vec<ParamValue>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    pub label: String,
    pub path: String,
}

/// `a − b` over seeds, on one split's mean or one variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The t quantile's degrees of freedom (Welch's `ν` unrounded, or pairs − 1).
    #[serde(default)]
    pub df: Option<f64>,
    /// Whether the CI excludes 0; `None` without a CI (one seed).
    pub detectable: Option<bool>,
}

impl Comparison {
    /// The difference and its interval.
    pub fn difference(&self) -> Difference {
        Difference {
            difference: self.difference,
            ci95: self.ci95,
            df: self.df,
        }
    }
}

/// A mode and the context its policy got (its own or an ablation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    pub mode: String,
    pub context: String,
}

impl Arm {
    pub(super) fn label(&self) -> String {
        if self.mode == self.context {
            self.mode.clone()
        } else {
            format!("{} with {} context", self.mode, self.context)
        }
    }
}

impl Study {
    pub(super) fn mode(&self, mode: &str) -> Option<&ModeStudy> {
        self.modes.iter().find(|m| m.mode == mode)
    }
}
