//! `metarl study`: every context mode of one config trained over the same seeds (the
//! multi-seed run `train --seeds` writes, in `DIR/<mode>/`), then evaluated, ablated and swept
//! with the functions `eval` and `ablate` use, and summarised in `DIR/study.json` and
//! `DIR/REPORT.md`. Rerunning the same command continues the study.
//!
//! This is the command's pipeline; `study.json` and `REPORT.md` are written by
//! [`crate::report::study::save_study`].

use std::path::Path;

use super::evaluate::evaluate;
use super::shard::{aggregate_study, train_study_shard};
use super::{parse_contexts, StudyPlan, StudyRequest, STUDY_VERSION};
use crate::config::{Config, ContextKind};
use crate::error::{Error, Result};
use crate::fsio::{self, names, DirLock, OutDir};
use crate::report::study::{finished_study, save_study, Study};
use crate::run::observe::Observer;
use crate::run::seeds::{first_difference, SeedsPlan};

/// Run, continue, shard or aggregate a study (or a `--vary` of studies).
pub fn study(args: &StudyRequest, obs: &dyn Observer) -> Result<()> {
    if let Some(dir) = &args.aggregate {
        if crate::run::study::VaryPlan::load(dir)?.is_some() {
            return super::vary::aggregate(dir, args, obs);
        }
        return aggregate_study(dir, args, obs);
    }
    if let Some(vary) = &args.vary {
        return super::vary::vary(vary, args, obs);
    }
    // Everything is checked before --out is made.
    let shard = args
        .shard
        .as_deref()
        .map(crate::run::seeds::parse_shard)
        .transpose()?;
    let threads = crate::run::training::threads(args.threads, true)?;
    let (plan, mode_plans) = plan_study(args, None, obs)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(format!("study-{}", plan.config.name)));
    let quiet = args.quiet || args.json;
    if let Some(shard) = shard {
        return train_study_shard(&out, &plan, &mode_plans, shard, threads, quiet, obs);
    }

    let (dir, lock) = OutDir::prepare_locked(&out)?;
    let result = (|| {
        claim(&out, &plan, args.force, quiet, obs)?;
        plan.save(&out)?;
        // The study, not its last mode, is what a later `eval` finds (it names the mode it
        // then evaluates).
        record_latest(&out, obs);
        let study = run_study(&out, &plan, &mode_plans, threads, quiet, false, obs)?;
        print_study(&out, &study, args, obs)
    })();
    drop(lock);
    let result = result.map_err(as_study_interrupt);
    if result.is_err() && !out.join(names::STUDY_PLAN).exists() {
        dir.discard_if_created();
    }
    result
}

/// One instruction for an interrupted study, the study's (an interrupted mode's error names
/// its own `train --resume`).
pub(super) fn as_study_interrupt(e: Error) -> Error {
    if e.exit_code() == 130 {
        Error::StudyInterrupted
    } else {
        e
    }
}

/// runs/latest ← `dir`; failing to record it is a warning.
pub(super) fn record_latest(dir: &Path, obs: &dyn Observer) {
    if let Some(w) = fsio::record_latest(dir) {
        obs.warn(&w);
    }
}

/// The study `args` ask for, checked (contexts, seeds, config with its `--set`s and `extra`,
/// trials, probe budget), and each mode's multi-seed plan. Writes nothing.
pub(super) fn plan_study(
    args: &StudyRequest,
    extra: Option<&str>,
    obs: &dyn Observer,
) -> Result<(StudyPlan, Vec<SeedsPlan>)> {
    let (Some(config_arg), Some(seeds_arg)) = (&args.config, &args.seeds) else {
        return Err(Error::Usage(
            "study needs --config FILE and --seeds A..B (or --aggregate DIR)".into(),
        ));
    };
    let seeds = crate::run::seeds::parse_seeds(seeds_arg)?;
    let path = Config::resolve_path(config_arg);
    let mut overrides = args.overrides.clone();
    overrides.extend(extra.map(String::from));
    let config = Config::load_with(&path, &overrides)?;
    let has_context = crate::config::method_fields::owners("agent", "context")
        .is_some_and(|o| o.contains(&config.agent.method.as_str()));
    let contexts = match &args.contexts {
        Some(text) => parse_contexts(text)?,
        None if has_context => parse_contexts(super::DEFAULT_CONTEXTS)?,
        None => vec![ContextKind::Learned],
    };
    for w in config.warnings() {
        obs.warn(&format!("config {}: {w}", path.display()));
    }
    // The resolved number, so `--trials 20` and the default 20 are the same plan.
    let trials = args.trials.unwrap_or(config.eval.trials);
    let plan = StudyPlan {
        format_version: STUDY_VERSION,
        config_path: path.display().to_string(),
        config,
        seeds,
        contexts,
        overrides,
        trials,
    };
    let mode_plans = plan
        .contexts
        .iter()
        .map(|&m| plan.seeds_plan(m))
        .collect::<Result<Vec<_>>>()?;
    if trials == 0 || trials > crate::config::MAX_TRIALS {
        return Err(Error::Usage(format!(
            "--trials {trials}: must be between 1 and {}",
            crate::config::MAX_TRIALS
        )));
    }
    crate::run::evaluate::probe_budget(trials, 1, plan.config.agent.probe_steps)?;
    Ok((plan, mode_plans))
}

/// Train (or continue) every mode of the study in `out` (claimed, its plan saved), evaluate
/// them and write `study.json` and `REPORT.md`. With `reuse`, a study whose modes were all
/// finished already and whose `study.json` covers every planned seed is read back instead of
/// evaluated again (evaluation is deterministic: the same numbers).
pub(super) fn run_study(
    out: &Path,
    plan: &StudyPlan,
    mode_plans: &[SeedsPlan],
    threads: usize,
    quiet: bool,
    reuse: bool,
    obs: &dyn Observer,
) -> Result<Study> {
    let mut trained = false;
    for (&mode, sp) in plan.contexts.iter().zip(mode_plans) {
        trained |= train_mode(out, mode, sp, threads, quiet, obs)?;
    }
    if reuse && !trained {
        if let Some(study) = finished_study(out)? {
            return Ok(study);
        }
    }
    let study = evaluate(out, plan, plan.trials, quiet, false, obs)?;
    save_study(out, &study)?;
    Ok(study)
}

/// The report (or with `--json`, `study.json`) on stdout.
pub(super) fn print_study(
    out: &Path,
    study: &Study,
    args: &StudyRequest,
    obs: &dyn Observer,
) -> Result<()> {
    if args.json {
        let json = serde_json::to_string_pretty(study)
            .map_err(|e| Error::Internal(format!("study.json: {e}")))?;
        obs.print(&format!("{json}\n"))?;
    } else if !args.quiet {
        obs.print(&format!(
            "{}\nwrote {}, {}\n",
            crate::report::study::render(study),
            out.join(names::STUDY_REPORT).display(),
            out.join(names::STUDY_JSON).display()
        ))?;
    }
    Ok(())
}

/// Make `out` this plan's: a study with the same plan continues; one with another plan is
/// refused (naming the field) unless `force`, which clears it; a directory holding something
/// else named like a study's outputs is refused.
pub(super) fn claim(
    out: &Path,
    plan: &StudyPlan,
    force: bool,
    quiet: bool,
    obs: &dyn Observer,
) -> Result<()> {
    match StudyPlan::load(out)? {
        Some(old) => {
            let differs = old.first_difference(plan);
            if let (Some(field), false) = (&differs, force) {
                let (a, b) = (serde_json::to_value(&old), serde_json::to_value(plan));
                let what = match (a, b) {
                    (Ok(a), Ok(b)) => crate::run::seeds::difference_text(&a, &b, field),
                    _ => format!("`{field}` differs"),
                };
                return Err(Error::Usage(format!(
                    "{} holds a study with another plan ({what}); rerun it with the same \
                     arguments to continue it, pass --force to replace it, or use another --out",
                    out.display()
                )));
            }
            if force {
                let removed = fsio::clear_study(out)?;
                if !quiet {
                    obs.notice(&format!(
                        "--force: removed {} file(s) and directories of the earlier study in {}",
                        removed.len(),
                        out.display()
                    ));
                }
            }
            Ok(())
        }
        None => {
            let mut found: Vec<String> = names::STUDY_FILES
                .iter()
                .filter(|f| out.join(f).exists())
                .map(|f| format!("`{f}`"))
                .collect();
            found.extend(
                names::STUDY_MODES
                    .iter()
                    .filter(|m| out.join(m).exists())
                    .map(|m| format!("`{m}/`")),
            );
            if found.is_empty() {
                Ok(())
            } else {
                Err(Error::Usage(format!(
                    "{} has {} but no {} of metarl's; a study there would write over them. \
                     Move them or use another --out",
                    out.display(),
                    found.join(", "),
                    names::STUDY_PLAN
                )))
            }
        }
    }
}

/// Train (or continue) mode `mode`'s multi-seed run, exactly as `train --seeds` does; a
/// finished one is left as it is. Returns whether anything was trained.
fn train_mode(
    out: &Path,
    mode: ContextKind,
    plan: &SeedsPlan,
    threads: usize,
    quiet: bool,
    obs: &dyn Observer,
) -> Result<bool> {
    let dir = StudyPlan::mode_dir(out, mode);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let _lock = DirLock::acquire(&dir)?;
    fsio::check_no_foreign_outputs(&dir)?;
    match SeedsPlan::load(&dir)? {
        Some(existing) if existing == *plan => {}
        Some(existing) => {
            let field =
                first_difference(&existing.config, &plan.config).unwrap_or_else(|| "seeds".into());
            return Err(Error::Usage(format!(
                "{}: its multi-seed plan differs from this study's (`{field}`); pass --force \
                 to retrain the study",
                dir.display()
            )));
        }
        None if dir.join(names::MODEL).exists() => {
            return Err(Error::Usage(format!(
                "{} holds a single-seed run, not this study's multi-seed run; pass --force to \
                 retrain the study",
                dir.display()
            )));
        }
        None => plan.save(&dir)?,
    }
    if crate::run::training::already_finished(&dir)? {
        return Ok(false);
    }
    fsio::remove_stray_temps(&dir)?;
    if !quiet {
        obs.notice(&format!(
            "training agent.context={} over {} seeds",
            mode.as_str(),
            plan.seeds.len()
        ));
        // Each mode's training table under its own heading on stdout.
        obs.print(&format!(
            "\n== mode {} (agent.context={}): training {} seeds into {} ==\n",
            mode.as_str(),
            mode.as_str(),
            plan.seeds.len(),
            dir.display()
        ))?;
    }
    crate::run::training::run_seeds(plan, &dir, threads, quiet, false, obs)?;
    Ok(true)
}
