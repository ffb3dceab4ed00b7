//! `compare --json`'s layout: everything the comparison prints.

use serde::Serialize;

use crate::stats::rliable::Aggregates;

/// Bumped when `compare --json`'s layout changes.
pub const COMPARE_FORMAT: u32 = 1;

/// How scores are normalised for the aggregates across variants, in words (printed and in the
/// JSON).
pub const NORMALISATION: &str = "each seed's mean return on a variant divided by that \
    variant's largest possible return, its episode cap (max_steps; CartPole pays 1 a step), so \
    1 is every trial balanced to the cap and 0 is nothing: the same fixed scale for every run \
    and study, whatever else either holds";

/// What a side is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// One seed (`model.json`).
    Run,
    /// `train --seeds` (`seeds.json` and `seed-N/`).
    MultiSeedRun,
    /// `metarl study` (`study-plan.json`, one multi-seed run per context mode).
    Study,
}

impl Kind {
    pub(super) fn as_str(self) -> &'static str {
        match self {
            Kind::Run => "single run",
            Kind::MultiSeedRun => "multi-seed run",
            Kind::Study => "study",
        }
    }
}

/// `compare --json`: everything printed.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub format_version: u32,
    pub a: SideInfo,
    pub b: SideInfo,
    /// What is compared with what (`A's mode learned with B's mode learned`, …).
    pub pairing: String,
    /// Every config field in which A and B differ, by path, in the order of the config.
    pub differing_settings: Vec<SettingDifference>,
    pub ci_percent: u32,
    /// REPORT.md's: a CI that covers 0 reads "does as well" only when narrower than this.
    pub equivalence_margin: f64,
    pub normalisation: String,
    pub bootstrap: BootstrapInfo,
    pub modes_only_in_a: Vec<String>,
    pub modes_only_in_b: Vec<String>,
    /// One per compared mode: how its rows were tested.
    pub modes: Vec<ModeInfo>,
    /// Per mode, every variant then every split: `A − B`.
    pub rows: Vec<Row>,
    /// Per mode and split: the rliable aggregates.
    pub aggregates: Vec<AggregateRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SideInfo {
    pub path: String,
    pub kind: Kind,
    pub config_name: String,
    pub modes: Vec<String>,
    pub seeds: Vec<u64>,
    pub trials: usize,
    pub source: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct SettingDifference {
    /// The config field's path (`agent.encoder`, `train_variants[2].params.masspole`), or
    /// `seeds` / `trials` / `modes`.
    pub field: String,
    /// A's value and B's (JSON; `null` where a side has no such field).
    pub a: serde_json::Value,
    pub b: serde_json::Value,
}

#[derive(Debug, Clone, Serialize)]
pub struct BootstrapInfo {
    pub resamples: usize,
    pub seed: u64,
    /// What each resample draws within: `variant` (seeds with replacement within each
    /// variant, for A and B independently).
    pub strata: String,
    pub interval: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct ModeInfo {
    pub mode_a: String,
    pub mode_b: String,
    /// `paired` or `welch`.
    pub test: String,
    /// Why: `the same 5 seeds, eval seeds and 20 trials`, or what differs.
    pub why: String,
    pub variants_only_in_a: Vec<String>,
    pub variants_only_in_b: Vec<String>,
}

/// `A − B` on one variant or one split's per-seed means, for one mode.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub mode_a: String,
    pub mode_b: String,
    /// `variant` or `split`.
    pub scope: String,
    /// The variant, or the split (`train`, `unseen`).
    pub name: String,
    pub split: String,
    /// `paired` or `welch`.
    pub test: String,
    pub n_a: usize,
    pub n_b: usize,
    /// Mean over seeds (of each seed's mean return) and the half-width of its 95% CI.
    pub a_mean: f64,
    pub a_ci95: Option<f64>,
    pub b_mean: f64,
    pub b_ci95: Option<f64>,
    pub difference: f64,
    pub ci95: Option<f64>,
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
    pub df: Option<f64>,
    pub detectable: Option<bool>,
    /// REPORT.md's word: `no detectable difference`, `higher`, `lower` (A than B),
    /// `no CI (1 seed)`.
    pub verdict: String,
    /// REPORT.md's sentence (inconclusive when the CI is wider than the margin).
    pub statement: String,
    /// The per-seed values compared (each seed's mean return; for a split, its mean over the
    /// split's variants), A's in its seed order and B's aligned to it when paired.
    pub a_seed_means: Vec<f64>,
    pub b_seed_means: Vec<f64>,
}

/// rliable's aggregates over one split's variants, for one mode.
#[derive(Debug, Clone, Serialize)]
pub struct AggregateRow {
    pub mode_a: String,
    pub mode_b: String,
    pub split: String,
    pub n_variants: usize,
    /// Normalised scores pooled (seeds × variants) on each side.
    pub n_scores_a: usize,
    pub n_scores_b: usize,
    #[serde(flatten)]
    pub aggregates: Aggregates,
}
