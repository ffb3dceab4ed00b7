//! The two sides: a directory opened as a run or a study, a run evaluated afresh, a study's
//! numbers read from its `study.json`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use super::schema::Kind;
use crate::agent::ActionMode;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode, EvalSettings};
use crate::fsio::names;
use crate::report::study::Study;
use crate::run::seeds::load_seeds;
use crate::run::study::StudyPlan;
use crate::run::Checkpoint;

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
    pub(super) fn study_trials(&self) -> Option<usize> {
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
        if study.format_version != crate::report::study::STUDY_FORMAT {
            return Err(Error::Checkpoint {
                path,
                message: format!(
                    "format version {}, this metarl reads {}: rerun the study to rewrite it",
                    study.format_version,
                    crate::report::study::STUDY_FORMAT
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
pub(super) fn evaluate_runs(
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
