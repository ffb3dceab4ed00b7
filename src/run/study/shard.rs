//! `study --shard K/N` (train a slice of the seeds in every mode) and `study --aggregate DIR`
//! (evaluate the seeds finished so far and write the report).

use std::path::Path;

use super::command::{as_study_interrupt, claim, print_study, record_latest};
use super::evaluate::evaluate;
use super::{StudyPlan, StudyRequest};
use crate::error::{Error, Result};
use crate::fsio::{names, DirLock, OutDir};
use crate::report::study::{save_study, Study};
use crate::run::observe::Observer;
use crate::run::seeds::{SeedsPlan, Shard, SHARED_FILES_WAIT};

/// `study --shard K/N`: this shard's slice of the seeds in every mode, through the same
/// shard path as `train --shard` (per-seed locks, the plan written once); no evaluation.
pub(super) fn train_study_shard(
    out: &Path,
    plan: &StudyPlan,
    mode_plans: &[SeedsPlan],
    shard: Shard,
    threads: usize,
    quiet: bool,
    obs: &dyn Observer,
) -> Result<()> {
    let dir = OutDir::prepare(out)?;
    let claimed = (|| {
        let _lock = DirLock::acquire_within(out, SHARED_FILES_WAIT)?;
        claim(out, plan, false, quiet, obs)?;
        if StudyPlan::load(out)?.is_none() {
            plan.save(out)?;
        }
        Ok(())
    })();
    if let Err(e) = claimed {
        if !out.join(names::STUDY_PLAN).exists() {
            dir.discard_if_created();
        }
        return Err(e);
    }
    for (&mode, sp) in plan.contexts.iter().zip(mode_plans) {
        if !quiet {
            obs.notice(&format!("shard {shard}: agent.context={}", mode.as_str()));
        }
        // The study's instruction, not the mode's slice's.
        crate::run::training::train_shard(
            sp.clone(),
            &StudyPlan::mode_dir(out, mode),
            shard,
            threads,
            quiet,
            false,
            obs,
        )
        .map_err(as_study_interrupt)?;
    }
    record_latest(out, obs);
    if !quiet {
        obs.notice(&format!(
            "shard {shard} trained its seeds of every mode; `metarl study --aggregate {}` \
             evaluates the seeds finished so far and writes the report",
            out.display()
        ));
    }
    Ok(())
}

/// `study --aggregate DIR`: evaluate every mode over the seeds that have finished (shards may
/// still be training the others) and write the report, naming the missing seeds.
pub(super) fn aggregate_study(dir: &Path, args: &StudyRequest, obs: &dyn Observer) -> Result<()> {
    let plan = StudyPlan::load(dir)?.ok_or_else(|| {
        Error::Usage(format!(
            "--aggregate {}: not a study directory (no {})",
            dir.display(),
            names::STUDY_PLAN
        ))
    })?;
    let study = aggregate_evaluation(dir, &plan, args, obs)?;
    print_study(dir, &study, args, obs)
}

/// `study --aggregate`'s work on the study in `dir` (of `plan`): every mode over its finished
/// seeds, `study.json` and `REPORT.md` written; the missing seeds warned about.
pub(super) fn aggregate_evaluation(
    dir: &Path,
    plan: &StudyPlan,
    args: &StudyRequest,
    obs: &dyn Observer,
) -> Result<Study> {
    if !dir.is_dir() {
        return Err(Error::Usage(format!(
            "--aggregate {}: no such directory",
            dir.display()
        )));
    }
    if args.trials.is_some_and(|t| t != plan.trials) {
        return Err(Error::Usage(format!(
            "--trials: the study in {} plans {} trials; --aggregate evaluates with the plan's \
             (drop --trials)",
            dir.display(),
            plan.trials
        )));
    }
    let quiet = args.quiet || args.json;
    // No lock while evaluating (a shard starting meanwhile takes the study's lock to join);
    // the study's lock only to write its report.
    let study = evaluate(dir, plan, plan.trials, quiet, true, obs)?;
    let _lock = DirLock::acquire_within(dir, SHARED_FILES_WAIT)?;
    for m in study.modes.iter().filter(|m| !m.missing_seeds.is_empty()) {
        obs.warn(&format!(
            "{}: mode {} aggregated over {} of its {} planned seeds (REPORT.md says which)",
            dir.display(),
            m.mode,
            m.training.n_seeds,
            m.n_planned_seeds
        ));
    }
    save_study(dir, &study)?;
    Ok(study)
}
