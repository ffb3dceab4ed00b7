//! The two sides: a directory opened as a run or a study, a run evaluated afresh, a study's
//! numbers read from its `study.json`; then both compared ([`compare_dirs`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use super::*;
use crate::agent::ActionMode;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode, EvalSettings};
use crate::fsio::names;
use crate::report::study::Study;
use crate::run::seeds::load_seeds;
use crate::run::study::StudyPlan;
use crate::run::Checkpoint;
use crate::stats::rliable::Bootstrap;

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
