//! `metarl compare A B`: two runs (single or multi-seed) or two studies, variant by variant,
//! split by split, and across variants.
//!
//! - Per variant and per split (each seed's mean over the split's variants): `A − B` with a
//!   95% t interval — paired on the per-seed differences when both sides hold the same
//!   training seeds evaluated with the same eval seeds and number of trials (the same trials),
//!   Welch's otherwise — and REPORT.md's verdict words ([`super::study::verdict`]).
//! - Across the variants of a split, rliable's aggregates ([`crate::stats::rliable`]): the
//!   interquartile mean of normalised scores of each side and their difference, and P(A > B),
//!   each with a seeded stratified-bootstrap 95% interval.
//! - The settings in which A and B differ: every config field that differs, by path.
//!
//! A run is evaluated afresh (greedy, one probe, its training seed as eval seed, as `eval`
//! does by default); a study's numbers are read from its `study.json` (which its REPORT.md
//! prints). Two studies are compared mode by mode; a run and a study compare the run with the
//! study's mode of the run's `agent.context`. [`open`] reads a side, [`compare`] compares two.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use super::study::{verdict, verdict_sentence, Study, EQUIVALENCE_MARGIN};
use crate::agent::ActionMode;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode, EvalSettings};
use crate::fsio::names;
use crate::run::seeds::{load_seeds, seeds_text};
use crate::run::study::StudyPlan;
use crate::run::Checkpoint;
use crate::stats::rliable::{Aggregates, Bootstrap};
use crate::stats::{paired_difference, welch_difference, Difference, OverSeeds};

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
    fn as_str(self) -> &'static str {
        match self {
            Kind::Run => "single run",
            Kind::MultiSeedRun => "multi-seed run",
            Kind::Study => "study",
        }
    }
}

/// A side as found on disk, before any evaluation.
pub enum Opened {
    /// A single or multi-seed run: its config and finished seeds.
    Runs {
        dir: PathBuf,
        kind: Kind,
        config: Box<Config>,
        /// `(training seed, checkpoint, agent)` per seed, in the plan's order.
        seeds: Vec<(u64, Checkpoint, crate::agent::Agent)>,
    },
    /// A study's plan and results.
    Study {
        dir: PathBuf,
        plan: Box<StudyPlan>,
        study: Box<Study>,
    },
}

impl Opened {
    /// A study's trials per evaluation, `None` for a run.
    fn study_trials(&self) -> Option<usize> {
        match self {
            Opened::Study { study, .. } => Some(study.trials),
            Opened::Runs { .. } => None,
        }
    }
}

/// Read the side in `dir` (`which`: `A` or `B`, for messages): a study, a multi-seed run or a
/// single run, finished. Bad input (no such directory, not a run, unfinished) is a usage error
/// that names the side and the directory.
pub fn open(which: &str, dir: &Path) -> Result<Opened> {
    let named = |what: String| Error::Usage(format!("{which} ({}): {what}", dir.display()));
    if !dir.is_dir() {
        return Err(named(if dir.exists() {
            "not a directory; pass a run's or a study's directory".into()
        } else {
            "no such directory (`metarl runs` lists the runs under runs/)".into()
        }));
    }
    if let Some(plan) = StudyPlan::load(dir)? {
        let path = dir.join(names::STUDY_JSON);
        let text = crate::fsio::read_if_present(&path)?.ok_or_else(|| {
            named(format!(
                "a study without {} yet (still training, or stopped): run its `metarl study` \
                 command again to finish it, or `metarl study --aggregate {}`",
                names::STUDY_JSON,
                dir.display()
            ))
        })?;
        let study: Study = serde_json::from_str(&text).map_err(|e| Error::Checkpoint {
            path: path.clone(),
            message: format!("not a study.json this metarl reads: {e}"),
        })?;
        if study.format_version != super::study::STUDY_FORMAT {
            return Err(Error::Checkpoint {
                path,
                message: format!(
                    "format version {}, this metarl reads {}: rerun the study to rewrite it",
                    study.format_version,
                    super::study::STUDY_FORMAT
                ),
            });
        }
        return Ok(Opened::Study {
            dir: dir.to_path_buf(),
            plan: Box::new(plan),
            study: Box::new(study),
        });
    }
    if let Some(vary) = crate::run::study::VaryPlan::load(dir)? {
        return Err(named(format!(
            "a `study --vary {}` directory, whose REPORT.md compares its values already; pass \
             one value's study (e.g. {}) to compare it with another",
            vary.path,
            dir.join(&vary.dirs()[0]).display()
        )));
    }
    if let Some((config, runs)) = load_seeds(dir)? {
        let seeds = runs.into_iter().map(|r| (r.seed, r.ck, r.agent)).collect();
        return Ok(Opened::Runs {
            dir: dir.to_path_buf(),
            kind: Kind::MultiSeedRun,
            config: Box::new(config),
            seeds,
        });
    }
    if !dir.join(names::MODEL).is_file() {
        return Err(named(format!(
            "not a run or a study (no {}, {} or {})",
            names::MODEL,
            names::SEEDS_PLAN,
            names::STUDY_PLAN
        )));
    }
    let ck = Checkpoint::load(dir)?;
    if ck.summary.is_none() {
        return Err(named(format!(
            "has not finished training; `metarl train --resume {}` finishes it",
            dir.display()
        )));
    }
    let agent = ck.agent().map_err(|message| Error::Checkpoint {
        path: dir.join(names::MODEL),
        message,
    })?;
    Ok(Opened::Runs {
        dir: dir.to_path_buf(),
        kind: Kind::Run,
        config: Box::new(ck.config.clone()),
        seeds: vec![(ck.seed, ck, agent)],
    })
}

/// One side's scores under one mode: per variant, per seed.
#[derive(Debug, Clone)]
pub struct Arm {
    /// `agent.context` (`learned`, `none`, `oracle`).
    pub mode: String,
    pub config: Config,
    /// Training seeds, in order; `seed_means` follow it.
    pub seeds: Vec<u64>,
    /// The eval seed of each training seed's trials.
    pub eval_seeds: Vec<u64>,
    /// Trials per variant and seed.
    pub trials: usize,
    pub variants: Vec<VariantScores>,
}

#[derive(Debug, Clone)]
pub struct VariantScores {
    pub name: String,
    pub split: String,
    /// The largest return an episode can have (its cap): the normalisation.
    pub max_return: f64,
    /// Each seed's mean return over its trials.
    pub seed_means: Vec<f64>,
}

/// A side, evaluated: one arm per mode.
#[derive(Debug, Clone)]
pub struct Side {
    pub dir: PathBuf,
    pub kind: Kind,
    pub config_name: String,
    /// Where its numbers come from: evaluated now, or a study's `study.json`.
    pub source: String,
    pub arms: Vec<Arm>,
}

/// The arms of a study (from its `study.json`; each mode over its finished seeds).
pub fn study_side(dir: &Path, plan: &StudyPlan, study: &Study) -> Result<Side> {
    let mut arms = Vec::new();
    for m in &study.modes {
        let mode = plan
            .contexts
            .iter()
            .copied()
            .find(|c| c.as_str() == m.mode)
            .ok_or_else(|| Error::Checkpoint {
                path: dir.join(names::STUDY_JSON),
                message: format!("mode `{}` is not in {}", m.mode, names::STUDY_PLAN),
            })?;
        let config = plan.mode_config(mode)?;
        let resolved = config.variants(true, true);
        let seeds: Vec<u64> = m
            .planned_seeds
            .iter()
            .copied()
            .filter(|s| !m.missing_seeds.iter().any(|x| x.seed == *s))
            .collect();
        let variants = m
            .eval
            .iter()
            .map(|c| {
                let v = resolved
                    .iter()
                    .find(|v| v.name == c.variant)
                    .ok_or_else(|| Error::Checkpoint {
                        path: dir.join(names::STUDY_JSON),
                        message: format!("variant `{}` is not in the study's config", c.variant),
                    })?;
                if c.seed_means.len() != seeds.len() {
                    return Err(Error::Checkpoint {
                        path: dir.join(names::STUDY_JSON),
                        message: format!(
                            "mode {} variant `{}`: {} seed means for {} seeds",
                            m.mode,
                            c.variant,
                            c.seed_means.len(),
                            seeds.len()
                        ),
                    });
                }
                Ok(VariantScores {
                    name: c.variant.clone(),
                    split: c.split.clone(),
                    max_return: v.max_return(),
                    seed_means: c.seed_means.clone(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        arms.push(Arm {
            mode: m.mode.clone(),
            config,
            eval_seeds: seeds.clone(),
            seeds,
            trials: study.trials,
            variants,
        });
    }
    Ok(Side {
        dir: dir.to_path_buf(),
        kind: Kind::Study,
        config_name: study.config_name.clone(),
        source: format!(
            "its {} ({} trials per variant and seed)",
            names::STUDY_JSON,
            study.trials
        ),
        arms,
    })
}

/// Evaluate a run's seeds as `eval` does by default: every training and unseen variant,
/// greedy, one probe, `trials` trials, each seed's training seed as its eval seed.
fn evaluate_runs(
    dir: &Path,
    kind: Kind,
    config: &Config,
    seeds: &[(u64, Checkpoint, crate::agent::Agent)],
    trials: usize,
    stop: Option<&'static AtomicBool>,
) -> Result<Side> {
    let variants = config.variants(true, true);
    let mut per_seed = Vec::new();
    for (seed, ck, agent) in seeds {
        let s = EvalSettings {
            trials,
            seed: *seed,
            mode: ActionMode::Greedy,
            probe_policy: ck.config.agent.probe_policy,
            shots: 1,
            reencode_every: ck.config.agent.reencode_every,
            stop,
        };
        per_seed.push(eval::evaluate(
            agent,
            &variants,
            &[],
            &[ContextMode::Learned],
            &s,
        )?);
    }
    let scores = variants
        .iter()
        .map(|v| VariantScores {
            name: v.name.clone(),
            split: v.split.as_str().into(),
            max_return: v.max_return(),
            seed_means: per_seed
                .iter()
                .map(|results| {
                    results
                        .iter()
                        .find(|r| r.variant == v.name)
                        .map_or(f64::NAN, |r| r.mean)
                })
                .collect(),
        })
        .collect();
    let seed_list: Vec<u64> = seeds.iter().map(|s| s.0).collect();
    Ok(Side {
        dir: dir.to_path_buf(),
        kind,
        config_name: config.name.clone(),
        source: format!(
            "evaluated now: greedy, one probe, {trials} trials per variant and seed, eval seed = \
             training seed (nothing written)"
        ),
        arms: vec![Arm {
            mode: config.agent.context.as_str().into(),
            config: config.clone(),
            eval_seeds: seed_list.clone(),
            seeds: seed_list,
            trials,
            variants: scores,
        }],
    })
}

/// What `compare` is asked beyond the two directories.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Trials per variant and seed of a run's evaluation [default: a study's on the other side,
    /// else the run's `eval.trials`].
    pub trials: Option<usize>,
    pub bootstrap: Bootstrap,
    /// Checked during a run's evaluation (the CLI's signal flag).
    pub stop: Option<&'static AtomicBool>,
}

/// Evaluate (a run) or read (a study) both sides, then compare them.
pub fn compare_dirs(a: &Path, b: &Path, options: &Options) -> Result<Report> {
    let (oa, ob) = (open("A", a)?, open("B", b)?);
    let side = |o: &Opened, other: &Opened| -> Result<Side> {
        match o {
            Opened::Study { dir, plan, study } => study_side(dir, plan, study),
            Opened::Runs {
                dir,
                kind,
                config,
                seeds,
            } => {
                let trials = options
                    .trials
                    .or(other.study_trials())
                    .unwrap_or(config.eval.trials);
                if trials == 0 || trials > crate::config::MAX_TRIALS {
                    return Err(Error::Usage(format!(
                        "--trials {trials}: must be between 1 and {}",
                        crate::config::MAX_TRIALS
                    )));
                }
                evaluate_runs(dir, *kind, config, seeds, trials, options.stop)
            }
        }
    };
    // Both checked before either is evaluated.
    pair_modes(&oa, &ob)?;
    let (sa, sb) = (side(&oa, &ob)?, side(&ob, &oa)?);
    compare(&sa, &sb, options.bootstrap)
}

/// A study and a run: refused when the study has no mode of the run's `agent.context`.
fn pair_modes(a: &Opened, b: &Opened) -> Result<()> {
    let (study, run, which) = match (a, b) {
        (Opened::Study { study, .. }, Opened::Runs { config, .. }) => (study, config, "B"),
        (Opened::Runs { config, .. }, Opened::Study { study, .. }) => (study, config, "A"),
        _ => return Ok(()),
    };
    let mode = run.agent.context.as_str();
    if study.modes.iter().any(|m| m.mode == mode) {
        return Ok(());
    }
    let modes: Vec<&str> = study.modes.iter().map(|m| m.mode.as_str()).collect();
    Err(Error::Usage(format!(
        "{which} is a run of agent.context {mode}, and the study on the other side has no mode \
         {mode} (its modes: {}): a run is compared with the study's mode of its own context; \
         pass that mode's directory (STUDY/<mode>) to compare with another",
        modes.join(", ")
    )))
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

/// Two evaluated sides compared: arms paired by mode (two studies), or a run's one arm with
/// the other side's (a study's: its mode of the run's context).
pub fn compare(a: &Side, b: &Side, bootstrap: Bootstrap) -> Result<Report> {
    let pairs: Vec<(&Arm, &Arm)> = match (a.kind, b.kind) {
        (Kind::Study, Kind::Study) => a
            .arms
            .iter()
            .filter_map(|x| b.arms.iter().find(|y| y.mode == x.mode).map(|y| (x, y)))
            .collect(),
        (Kind::Study, _) => b
            .arms
            .iter()
            .filter_map(|y| a.arms.iter().find(|x| x.mode == y.mode).map(|x| (x, y)))
            .collect(),
        (_, Kind::Study) => a
            .arms
            .iter()
            .filter_map(|x| b.arms.iter().find(|y| y.mode == x.mode).map(|y| (x, y)))
            .collect(),
        _ => a.arms.iter().zip(&b.arms).collect(),
    };
    if pairs.is_empty() {
        return Err(Error::Usage(format!(
            "A ({}) and B ({}) have no context mode in common (A: {}; B: {})",
            a.dir.display(),
            b.dir.display(),
            modes_of(a).join(", "),
            modes_of(b).join(", ")
        )));
    }
    // A study's modes that no pair uses (a run compares with one of them).
    let only = |x: &Side, pick: &dyn Fn(&(&Arm, &Arm)) -> *const Arm| -> Vec<String> {
        x.arms
            .iter()
            .filter(|m| !pairs.iter().any(|p| std::ptr::eq(pick(p), *m)))
            .map(|m| m.mode.clone())
            .collect()
    };
    let (only_a, only_b) = (only(a, &|p| p.0), only(b, &|p| p.1));
    let pairing = match (a.kind, b.kind) {
        (Kind::Study, Kind::Study) => format!(
            "two studies, mode by mode: {}",
            pairs
                .iter()
                .map(|p| p.0.mode.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        (Kind::Study, _) => format!(
            "B, a run of agent.context {m}, with A's mode {m}",
            m = pairs[0].1.mode
        ),
        (_, Kind::Study) => format!(
            "A, a run of agent.context {m}, with B's mode {m}",
            m = pairs[0].0.mode
        ),
        _ => format!(
            "A ({}) with B ({})",
            run_label(pairs[0].0),
            run_label(pairs[0].1)
        ),
    };
    let mut modes = Vec::new();
    let mut rows = Vec::new();
    let mut aggregates = Vec::new();
    for (x, y) in &pairs {
        let (info, r, g) = compare_arms(x, y, bootstrap);
        modes.push(info);
        rows.extend(r);
        aggregates.extend(g);
    }
    Ok(Report {
        format_version: COMPARE_FORMAT,
        a: side_info(a),
        b: side_info(b),
        pairing,
        differing_settings: settings_differences(pairs[0].0, pairs[0].1, a, b),
        ci_percent: super::study::CI_PERCENT,
        equivalence_margin: EQUIVALENCE_MARGIN,
        normalisation: NORMALISATION.into(),
        bootstrap: BootstrapInfo {
            resamples: bootstrap.resamples,
            seed: bootstrap.seed,
            strata: "variant".into(),
            interval: "percentile (2.5th–97.5th)".into(),
        },
        modes_only_in_a: only_a,
        modes_only_in_b: only_b,
        modes,
        rows,
        aggregates,
    })
}

fn run_label(arm: &Arm) -> String {
    format!("agent.context {}", arm.mode)
}

fn modes_of(s: &Side) -> Vec<String> {
    s.arms.iter().map(|m| m.mode.clone()).collect()
}

fn side_info(s: &Side) -> SideInfo {
    let first = &s.arms[0];
    SideInfo {
        path: s.dir.display().to_string(),
        kind: s.kind,
        config_name: s.config_name.clone(),
        modes: modes_of(s),
        seeds: first.seeds.clone(),
        trials: first.trials,
        source: s.source.clone(),
    }
}

/// Whether two arms hold the same trials (paired), and why or why not.
fn pairing(a: &Arm, b: &Arm) -> (bool, String) {
    let mut sa = a.seeds.clone();
    let mut sb = b.seeds.clone();
    sa.sort_unstable();
    sb.sort_unstable();
    if sa != sb {
        return (
            false,
            format!(
                "different seeds (A {}, B {})",
                seeds_text(&a.seeds),
                seeds_text(&b.seeds)
            ),
        );
    }
    if a.trials != b.trials {
        return (
            false,
            format!("different trials ({} vs {})", a.trials, b.trials),
        );
    }
    let eval_seed = |arm: &Arm, seed: u64| {
        arm.seeds
            .iter()
            .position(|&s| s == seed)
            .map(|i| arm.eval_seeds[i])
    };
    if a.seeds.iter().any(|&s| eval_seed(a, s) != eval_seed(b, s)) {
        return (false, "different eval seeds".into());
    }
    if a.seeds.len() < 2 {
        return (true, "the same seed and trials; one seed, no CI".into());
    }
    (
        true,
        format!(
            "the same {} seeds, eval seeds and {} trials: per-seed differences",
            a.seeds.len(),
            a.trials
        ),
    )
}

/// B's seed means in A's seed order (paired), or as they are.
fn aligned(a: &Arm, b: &Arm, values: &[f64], paired: bool) -> Vec<f64> {
    if !paired {
        return values.to_vec();
    }
    a.seeds
        .iter()
        .map(|s| {
            let i = b.seeds.iter().position(|x| x == s).expect("paired seeds");
            values[i]
        })
        .collect()
}

fn compare_arms(a: &Arm, b: &Arm, bootstrap: Bootstrap) -> (ModeInfo, Vec<Row>, Vec<AggregateRow>) {
    let (paired, why) = pairing(a, b);
    let test = if paired { "paired" } else { "welch" };
    let matched: Vec<(&VariantScores, &VariantScores)> = a
        .variants
        .iter()
        .filter_map(|x| {
            b.variants
                .iter()
                .find(|y| y.name == x.name && y.split == x.split)
                .map(|y| (x, y))
        })
        .collect();
    let unmatched = |x: &Arm, y: &Arm| -> Vec<String> {
        x.variants
            .iter()
            .filter(|v| {
                !y.variants
                    .iter()
                    .any(|w| w.name == v.name && w.split == v.split)
            })
            .map(|v| format!("{} ({})", v.name, v.split))
            .collect()
    };
    let info = ModeInfo {
        mode_a: a.mode.clone(),
        mode_b: b.mode.clone(),
        test: test.into(),
        why,
        variants_only_in_a: unmatched(a, b),
        variants_only_in_b: unmatched(b, a),
    };
    let row = |scope: &str, name: &str, split: &str, va: &[f64], vb: &[f64]| -> Option<Row> {
        let vb = aligned(a, b, vb, paired);
        let d = if paired {
            paired_difference(va, &vb)
        } else {
            welch_difference(va, &vb)
        }?;
        let (oa, ob) = (OverSeeds::of(va)?, OverSeeds::of(&vb)?);
        let mut r = row_of(a, b, scope, name, split, test, &oa, &ob, d);
        r.a_seed_means = va.to_vec();
        r.b_seed_means = vb;
        Some(r)
    };
    let mut rows = Vec::new();
    for (x, y) in &matched {
        rows.extend(row(
            "variant",
            &x.name,
            &x.split,
            &x.seed_means,
            &y.seed_means,
        ));
    }
    let mut aggregates = Vec::new();
    for split in ["train", "unseen"] {
        let in_split: Vec<&(&VariantScores, &VariantScores)> =
            matched.iter().filter(|(x, _)| x.split == split).collect();
        if in_split.is_empty() {
            continue;
        }
        let xs: Vec<&VariantScores> = in_split.iter().map(|p| p.0).collect();
        let ys: Vec<&VariantScores> = in_split.iter().map(|p| p.1).collect();
        let (va, vb) = (split_means(&xs), split_means(&ys));
        rows.extend(row("split", split, split, &va, &vb));
        let (xa, xb) = (normalised(&xs), normalised(&ys));
        aggregates.push(AggregateRow {
            mode_a: a.mode.clone(),
            mode_b: b.mode.clone(),
            split: split.into(),
            n_variants: in_split.len(),
            n_scores_a: xa.iter().map(Vec::len).sum(),
            n_scores_b: xb.iter().map(Vec::len).sum(),
            aggregates: bootstrap.aggregates(&xa, &xb),
        });
    }
    (info, rows, aggregates)
}

/// Per seed, the mean over `variants` of its mean return.
fn split_means(variants: &[&VariantScores]) -> Vec<f64> {
    let n = variants.first().map_or(0, |v| v.seed_means.len());
    (0..n)
        .map(|i| variants.iter().map(|v| v.seed_means[i]).sum::<f64>() / variants.len() as f64)
        .collect()
}

/// Per variant, each seed's mean return over the variant's cap.
fn normalised(variants: &[&VariantScores]) -> Vec<Vec<f64>> {
    variants
        .iter()
        .map(|v| v.seed_means.iter().map(|m| m / v.max_return).collect())
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn row_of(
    a: &Arm,
    b: &Arm,
    scope: &str,
    name: &str,
    split: &str,
    test: &str,
    oa: &OverSeeds,
    ob: &OverSeeds,
    d: Difference,
) -> Row {
    Row {
        mode_a: a.mode.clone(),
        mode_b: b.mode.clone(),
        scope: scope.into(),
        name: name.into(),
        split: split.into(),
        test: test.into(),
        n_a: oa.n_seeds,
        n_b: ob.n_seeds,
        a_mean: oa.mean,
        a_ci95: oa.ci95,
        b_mean: ob.mean,
        b_ci95: ob.ci95,
        difference: d.difference,
        ci95: d.ci95,
        ci_low: d.ci95.map(|c| d.difference - c),
        ci_high: d.ci95.map(|c| d.difference + c),
        df: d.df,
        detectable: d.detectable(),
        verdict: verdict(&d).into(),
        statement: verdict_sentence(&d, "A", "B", None, EQUIVALENCE_MARGIN),
        a_seed_means: Vec::new(),
        b_seed_means: Vec::new(),
    }
}

/// Every config field in which the two arms differ (by path), then the seeds and trials.
fn settings_differences(x: &Arm, y: &Arm, a: &Side, b: &Side) -> Vec<SettingDifference> {
    let mut out = Vec::new();
    // A study's arms differ in agent.context by construction: its modes are listed instead.
    let (mut ca, mut cb) = (x.config.clone(), y.config.clone());
    if a.kind == Kind::Study && b.kind == Kind::Study {
        cb.agent.context = ca.agent.context;
    }
    ca.seed = 0;
    cb.seed = 0;
    if let (Ok(va), Ok(vb)) = (serde_json::to_value(&ca), serde_json::to_value(&cb)) {
        value_differences(&va, &vb, "", &mut out);
    }
    let json = |v: &[u64]| serde_json::json!(v);
    if x.seeds != y.seeds {
        out.push(SettingDifference {
            field: "seeds".into(),
            a: json(&x.seeds),
            b: json(&y.seeds),
        });
    }
    if x.trials != y.trials {
        out.push(SettingDifference {
            field: "trials".into(),
            a: x.trials.into(),
            b: y.trials.into(),
        });
    }
    let (ma, mb) = (modes_of(a), modes_of(b));
    if a.kind == Kind::Study && b.kind == Kind::Study && ma != mb {
        out.push(SettingDifference {
            field: "modes".into(),
            a: serde_json::json!(ma),
            b: serde_json::json!(mb),
        });
    }
    out
}

/// Every leaf where `a` and `b` differ, by path, in key order; arrays of different lengths
/// differ as a whole.
pub fn value_differences(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
    out: &mut Vec<SettingDifference>,
) {
    use serde_json::Value::{Array, Null, Object};
    let child = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Object(x), Object(y)) => {
            let mut keys: Vec<&String> = x.keys().collect();
            keys.extend(y.keys().filter(|k| !x.contains_key(*k)));
            for k in keys {
                let (u, v) = (x.get(k).unwrap_or(&Null), y.get(k).unwrap_or(&Null));
                value_differences(u, v, &child(k), out);
            }
        }
        (Array(x), Array(y)) if x.len() == y.len() => {
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                value_differences(u, v, &format!("{path}[{i}]"), out);
            }
        }
        _ if a == b => {}
        _ => out.push(SettingDifference {
            field: if path.is_empty() {
                ".".into()
            } else {
                path.into()
            },
            a: a.clone(),
            b: b.clone(),
        }),
    }
}

// ---------------------------------------------------------------------------------------
// The printed comparison. Returns and differences 1 decimal, normalised scores and
// probabilities 3.

fn mean_ci(mean: f64, ci: Option<f64>) -> String {
    match ci {
        Some(c) => format!("{mean:.1} ± {c:.1}"),
        None => format!("{mean:.1}"),
    }
}

fn diff_text(r: &Row) -> String {
    match r.ci95 {
        Some(c) => format!("{:+.1} ± {c:.1}", r.difference),
        None => format!("{:+.1}", r.difference),
    }
}

fn interval(i: &crate::stats::rliable::Interval) -> String {
    format!("{:.3} [{:.3}, {:.3}]", i.estimate, i.low, i.high)
}

fn short(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 60 {
        format!("{}…", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}

/// The comparison as text: what is compared, the settings that differ, per mode a table of
/// variants, the split lines and the aggregates, and how every number was computed.
pub fn render(r: &Report) -> String {
    use super::table::Table;
    let mut out = String::new();
    for (which, s) in [("A", &r.a), ("B", &r.b)] {
        out.push_str(&format!(
            "{which}: {} — {}, config `{}`, seeds {}, modes {}\n   {}\n",
            s.path,
            kind_name(s.kind),
            s.config_name,
            seeds_text(&s.seeds),
            s.modes.join(", "),
            s.source
        ));
    }
    out.push_str(&format!("Compared: {}.\n", r.pairing));
    if r.differing_settings.is_empty() {
        out.push_str("Settings that differ: none (the same config, seeds and trials).\n");
    } else {
        const SHOWN: usize = 12;
        let n = r.differing_settings.len();
        out.push_str(&format!("Settings that differ (A → B), {n}:\n"));
        for d in r.differing_settings.iter().take(SHOWN) {
            out.push_str(&format!(
                "  {}: {} → {}\n",
                d.field,
                short(&d.a),
                short(&d.b)
            ));
        }
        if n > SHOWN {
            out.push_str(&format!(
                "  … and {} more (--json lists every one)\n",
                n - SHOWN
            ));
        }
    }
    if !r.modes_only_in_a.is_empty() || !r.modes_only_in_b.is_empty() {
        out.push_str(&format!(
            "Not compared: modes only in A: {}; only in B: {}.\n",
            list_or_none(&r.modes_only_in_a),
            list_or_none(&r.modes_only_in_b)
        ));
    }
    for m in &r.modes {
        let title = if m.mode_a == m.mode_b {
            format!("mode {}", m.mode_a)
        } else {
            format!("A {} vs B {}", m.mode_a, m.mode_b)
        };
        out.push_str(&format!("\n== {title}: {} ({}) ==\n\n", m.test, m.why));
        let mut t = Table::new(&[
            "variant",
            "split",
            "A mean ± CI",
            "B mean ± CI",
            "A − B ± CI",
            "verdict",
        ]);
        let mine = |x: &&Row| x.mode_a == m.mode_a && x.mode_b == m.mode_b;
        for x in r.rows.iter().filter(mine).filter(|x| x.scope == "variant") {
            t.row(vec![
                x.name.clone(),
                x.split.clone(),
                mean_ci(x.a_mean, x.a_ci95),
                mean_ci(x.b_mean, x.b_ci95),
                diff_text(x),
                x.verdict.clone(),
            ]);
        }
        out.push_str(&t.render());
        out.push('\n');
        for x in r.rows.iter().filter(mine).filter(|x| x.scope == "split") {
            let what = if x.name == "train" {
                "training variants"
            } else {
                "unseen variants"
            };
            let df = x.df.map_or_else(String::new, |d| format!(", ν = {d:.1}"));
            let n = if x.test == "paired" {
                format!("{} seeds", x.n_a)
            } else {
                format!("{} vs {} seeds", x.n_a, x.n_b)
            };
            let line = format!(
                "- {what}: A − B = {} ({}, {n}{df}; {:.1} vs {:.1}): {}.",
                diff_text(x),
                x.test,
                x.a_mean,
                x.b_mean,
                x.statement
            );
            out.push_str(wrap(&line, 100).replace('\n', "\n  ").trim_end());
            out.push('\n');
        }
        for (side, list) in [("A", &m.variants_only_in_a), ("B", &m.variants_only_in_b)] {
            if !list.is_empty() {
                out.push_str(&format!(
                    "- not compared, only in {side}: {}\n",
                    list.join(", ")
                ));
            }
        }
        let mut t = Table::new(&[
            "split",
            "variants",
            "IQM A",
            "IQM B",
            "IQM A − B",
            "P(A > B)",
        ]);
        for g in r
            .aggregates
            .iter()
            .filter(|g| g.mode_a == m.mode_a && g.mode_b == m.mode_b)
        {
            t.row(vec![
                g.split.clone(),
                g.n_variants.to_string(),
                interval(&g.aggregates.iqm_a),
                interval(&g.aggregates.iqm_b),
                interval(&g.aggregates.iqm_difference),
                interval(&g.aggregates.probability_of_improvement),
            ]);
        }
        out.push_str("\nAcross variants (normalised scores; estimate [95% bootstrap CI]):\n");
        out.push_str(&t.render());
    }
    out.push('\n');
    out.push_str(&wrap(
        &format!(
            "Means are over seeds of each seed's mean return over its trials, ± the half-width of \
         a {pct}% Student-t CI; A − B is paired (t on the per-seed differences) when both sides \
         hold the same seeds, eval seeds and trials, else Welch's (ν its Welch–Satterthwaite \
         degrees of freedom, read at ⌊ν⌋). A CI that covers 0 is \"no detectable difference\", \
         inconclusive when wider than ±{margin}. Across variants (rliable, Agarwal et al. \
         2021): the interquartile mean of the normalised scores of every seed on every variant \
         of the split, and P(A > B), the chance that a seed of A beats a seed of B on a \
         variant (ties ½), averaged over the variants. Normalised score: {norm}. Intervals: a \
         stratified bootstrap, {res} resamples with seed {seed}, seeds drawn with replacement \
         within each variant, A and B independently; the {int} of the resampled statistic.\n",
            pct = r.ci_percent,
            margin = r.equivalence_margin,
            norm = r.normalisation,
            res = r.bootstrap.resamples,
            seed = r.bootstrap.seed,
            int = r.bootstrap.interval,
        ),
        100,
    ));
    out
}

/// `text` broken at spaces into lines of at most `width` characters (a longer word stands
/// alone).
fn wrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            out.push_str(&line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        out.push_str(&line);
        out.push('\n');
    }
    out
}

fn kind_name(k: Kind) -> &'static str {
    k.as_str()
}

fn list_or_none(v: &[String]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> Config {
        Config::from_json(
            r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.1}},
                                   {"name": "b", "params": {"masspole": 0.2}}],
                "unseen_variants": [{"name": "u", "params": {"masspole": 0.15}}]}"#,
        )
        .unwrap()
    }

    fn arm(seeds: &[u64], trials: usize, means: [&[f64]; 3]) -> Arm {
        let names = [("a", "train"), ("b", "train"), ("u", "unseen")];
        Arm {
            mode: "learned".into(),
            config: config(),
            seeds: seeds.to_vec(),
            eval_seeds: seeds.to_vec(),
            trials,
            variants: names
                .iter()
                .zip(means)
                .map(|(&(n, s), m)| VariantScores {
                    name: n.into(),
                    split: s.into(),
                    max_return: 200.0,
                    seed_means: m.to_vec(),
                })
                .collect(),
        }
    }

    fn side(arms: Vec<Arm>) -> Side {
        Side {
            dir: "x".into(),
            kind: Kind::MultiSeedRun,
            config_name: "c".into(),
            source: "test".into(),
            arms,
        }
    }

    #[test]
    fn the_same_seeds_and_trials_pair_and_others_use_welch() {
        let boot = Bootstrap {
            resamples: 200,
            seed: 0,
        };
        let a = arm(
            &[0, 1, 2],
            8,
            [
                &[200.0, 190.0, 180.0],
                &[100.0, 110.0, 120.0],
                &[50.0, 60.0, 70.0],
            ],
        );
        // B holds the same seeds in another order: rows are aligned by seed.
        let b = arm(
            &[2, 0, 1],
            8,
            [
                &[170.0, 190.0, 180.0],
                &[100.0, 100.0, 100.0],
                &[40.0, 40.0, 40.0],
            ],
        );
        let r = compare(&side(vec![a.clone()]), &side(vec![b.clone()]), boot).unwrap();
        assert_eq!(r.modes[0].test, "paired", "{}", r.modes[0].why);
        let row = |r: &Report, name: &str| r.rows.iter().find(|x| x.name == name).unwrap().clone();
        // Variant a: A 200, 190, 180 against B's seeds 0, 1, 2 = 190, 180, 170: d = 10 each.
        let ra = row(&r, "a");
        assert_eq!(
            (ra.difference, ra.ci95, ra.df),
            (10.0, Some(0.0), Some(2.0))
        );
        assert_eq!((ra.verdict.as_str(), ra.detectable), ("higher", Some(true)));
        // The training split: per seed the mean of a and b: A 150, 150, 150; B 145, 140, 135.
        let rt = row(&r, "train");
        assert_eq!(rt.scope, "split");
        assert!((rt.difference - 10.0).abs() < 1e-12);
        assert!((rt.ci95.unwrap() - 4.303 * (25.0f64 / 3.0).sqrt()).abs() < 1e-9);
        // Other trials: Welch, on the same numbers.
        let r = compare(
            &side(vec![a.clone()]),
            &side(vec![Arm {
                trials: 9,
                ..b.clone()
            }]),
            boot,
        )
        .unwrap();
        assert_eq!(r.modes[0].test, "welch");
        assert!(r.modes[0].why.contains("trials"), "{}", r.modes[0].why);
        let w = welch_difference(&[200.0, 190.0, 180.0], &[170.0, 190.0, 180.0]).unwrap();
        assert_eq!(row(&r, "a").ci95, w.ci95);
        assert!(r
            .differing_settings
            .iter()
            .any(|d| d.field == "trials" && d.a == 8 && d.b == 9));
        // Aggregates per split, normalised by the cap.
        let g = &r.aggregates[0];
        assert_eq!(
            (g.split.as_str(), g.n_variants, g.n_scores_a),
            ("train", 2, 6)
        );
        let iqm_a = crate::stats::rliable::iqm(&[vec![1.0, 0.95, 0.9], vec![0.5, 0.55, 0.6]]);
        assert!((g.aggregates.iqm_a.estimate - iqm_a).abs() < 1e-12);
        let u = &r.aggregates[1];
        // Every A seed beats every B seed on the one unseen variant.
        assert_eq!(u.aggregates.probability_of_improvement.estimate, 1.0);
    }

    #[test]
    fn every_differing_field_is_named_by_path() {
        let a = serde_json::json!({"agent": {"encoder": "set", "hidden": [64, 64]}, "x": 1});
        let b = serde_json::json!({"agent": {"encoder": "flat", "hidden": [64, 32]}, "y": 2});
        let mut out = Vec::new();
        value_differences(&a, &b, "", &mut out);
        let fields: Vec<&str> = out.iter().map(|d| d.field.as_str()).collect();
        assert_eq!(fields, ["agent.encoder", "agent.hidden[1]", "x", "y"]);
        assert_eq!(out[0].a, "set");
        assert_eq!(out[3].a, serde_json::Value::Null);
    }
}
