//! `metarl study --vary PATH=V1,V2,…`: the study once per value of a config field, each in
//! `DIR/PATH=VALUE/` exactly as `study … --set PATH=VALUE --out DIR/PATH=VALUE` writes it, then
//! one report comparing them (`DIR/REPORT.md`, `DIR/vary.json`; [`crate::report::vary`]).
//! Every value is checked before anything is written; rerunning the same command continues it
//! (finished values are read back, not evaluated again).

use std::path::Path;

use super::command::{as_study_interrupt, claim, plan_study, record_latest, run_study};
use super::shard::{aggregate_evaluation, train_study_shard};
use super::{parse_vary, StudyPlan, StudyRequest, VaryPlan, STUDY_VERSION};
use crate::error::{Error, Result};
use crate::fsio::{self, names, write_atomic, DirLock, OutDir};
use crate::report::compare::study_side;
use crate::report::vary::{render, VaryHeader, VaryReport};
use crate::run::observe::Observer;
use crate::run::seeds::SeedsPlan;
use crate::stats::rliable::Bootstrap;

pub(super) fn vary(text: &str, args: &StudyRequest, obs: &dyn Observer) -> Result<()> {
    let (path, values) = parse_vary(text)?;
    if let Some(o) = args
        .overrides
        .iter()
        .find(|o| o.split_once('=').map(|(p, _)| p.trim()) == Some(path.as_str()))
    {
        return Err(Error::Usage(format!(
            "--vary {text} and --set {o} both set `{path}`: drop the --set"
        )));
    }
    let shard = args
        .shard
        .as_deref()
        .map(crate::run::seeds::parse_shard)
        .transpose()?;
    let threads = crate::run::training::threads(args.threads, true)?;
    // Every value's study is planned (its config loaded and validated) before --out is made.
    let mut studies: Vec<StudyPlan> = Vec::new();
    let mut mode_plans: Vec<Vec<SeedsPlan>> = Vec::new();
    for v in &values {
        let (plan, modes) = plan_study(args, Some(&format!("{path}={v}")), obs).map_err(|e| {
            if e.exit_code() == 2 {
                Error::Usage(format!("--vary {text}: value `{v}` of `{path}`: {e}"))
            } else {
                e
            }
        })?;
        if let Some((j, _)) = studies
            .iter()
            .enumerate()
            .find(|(_, s)| s.config == plan.config)
        {
            return Err(Error::Usage(format!(
                "--vary {text}: values `{}` and `{v}` give the same config (is `{path}` a field \
                 these values change?)",
                values[j]
            )));
        }
        studies.push(plan);
        mode_plans.push(modes);
    }
    let plan = VaryPlan {
        format_version: STUDY_VERSION,
        path: path.clone(),
        values: values.clone(),
        studies,
    };
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new("runs").join(format!(
            "study-{}-{}",
            plan.studies[0].config.name,
            path.replace(['.', '[', ']'], "-")
        ))
    });
    let quiet = args.quiet || args.json;
    if let Some(shard) = shard {
        let dir = OutDir::prepare(&out)?;
        let claimed = (|| {
            let _lock = DirLock::acquire_within(&out, crate::run::seeds::SHARED_FILES_WAIT)?;
            claim_vary(&out, &plan, false, quiet, obs)?;
            if VaryPlan::load(&out)?.is_none() {
                plan.save(&out)?;
            }
            Ok(())
        })();
        if let Err(e) = claimed {
            if !out.join(names::VARY_PLAN).exists() {
                dir.discard_if_created();
            }
            return Err(e);
        }
        for (i, d) in plan.dirs().iter().enumerate() {
            if !quiet {
                obs.notice(&format!("shard {shard}: {d}"));
            }
            train_study_shard(
                &out.join(d),
                &plan.studies[i],
                &mode_plans[i],
                shard,
                threads,
                quiet,
                obs,
            )?;
        }
        record_latest(&out, obs);
        return Ok(());
    }

    let (dir, lock) = OutDir::prepare_locked(&out)?;
    let result = (|| {
        claim_vary(&out, &plan, args.force, quiet, obs)?;
        plan.save(&out)?;
        record_latest(&out, obs);
        let mut sides = Vec::new();
        for (i, d) in plan.dirs().iter().enumerate() {
            let sub = out.join(d);
            let study_plan = &plan.studies[i];
            let (_sub_dir, _sub_lock) = OutDir::prepare_locked(&sub)?;
            claim(&sub, study_plan, false, quiet, obs)?;
            study_plan.save(&sub)?;
            if !quiet {
                obs.print(&format!("\n=== {d}: the study in {} ===\n", sub.display()))?;
            }
            let study = run_study(&sub, study_plan, &mode_plans[i], threads, quiet, true, obs)?;
            sides.push(study_side(&sub, study_plan, &study)?);
        }
        write_vary(&out, &plan, &sides, args, obs)
    })();
    drop(lock);
    let result = result.map_err(as_study_interrupt);
    if result.is_err() && !out.join(names::VARY_PLAN).exists() {
        dir.discard_if_created();
    }
    result
}

/// `study --aggregate DIR` of a vary directory: every value's study over the seeds finished
/// so far (as `study --aggregate` does each), then the comparison.
pub(super) fn aggregate(dir: &Path, args: &StudyRequest, obs: &dyn Observer) -> Result<()> {
    let plan = VaryPlan::load(dir)?
        .ok_or_else(|| Error::Internal(format!("{} has no {}", dir.display(), names::VARY_PLAN)))?;
    let mut sides = Vec::new();
    for (i, d) in plan.dirs().iter().enumerate() {
        let sub = dir.join(d);
        let study = aggregate_evaluation(&sub, &plan.studies[i], args, obs)?;
        sides.push(study_side(&sub, &plan.studies[i], &study)?);
    }
    let _lock = DirLock::acquire_within(dir, crate::run::seeds::SHARED_FILES_WAIT)?;
    write_vary(dir, &plan, &sides, args, obs)
}

/// `vary.json` and `REPORT.md` in `out`, and one of them on stdout.
fn write_vary(
    out: &Path,
    plan: &VaryPlan,
    sides: &[crate::report::compare::Side],
    args: &StudyRequest,
    obs: &dyn Observer,
) -> Result<()> {
    let first = &plan.studies[0];
    // The overrides every value shares: each study's own list less its PATH=VALUE.
    let shared: Vec<String> = first.overrides[..first.overrides.len() - 1].to_vec();
    let report = VaryReport::build(
        VaryHeader {
            config_name: &first.config.name,
            config_path: &first.config_path,
            path: &plan.path,
            values: &plan.values,
            dirs: plan.dirs(),
            overrides: &shared,
            seeds: &first.seeds,
            contexts: first
                .contexts
                .iter()
                .map(|c| c.as_str().to_string())
                .collect(),
            trials: first.trials,
        },
        sides,
        Bootstrap::default(),
    )?;
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| Error::Internal(format!("vary.json: {e}")))?;
    let text = render(&report);
    write_atomic(&out.join(names::VARY_JSON), json.as_bytes())?;
    write_atomic(&out.join(names::STUDY_REPORT), text.as_bytes())?;
    if args.json {
        obs.print(&format!("{json}\n"))
    } else if !args.quiet {
        obs.print(&format!(
            "\n{text}\nwrote {}, {}\n",
            out.join(names::STUDY_REPORT).display(),
            out.join(names::VARY_JSON).display()
        ))
    } else {
        Ok(())
    }
}

/// Make `out` this vary plan's: the same plan continues; another is refused naming the field
/// unless `force`, which clears the old one (its values' studies too); a directory holding a
/// study, or files named like ours without a vary plan, is refused.
fn claim_vary(
    out: &Path,
    plan: &VaryPlan,
    force: bool,
    quiet: bool,
    obs: &dyn Observer,
) -> Result<()> {
    match VaryPlan::load(out)? {
        Some(old) => {
            let differs = old.first_difference(plan);
            if let (Some(field), false) = (&differs, force) {
                return Err(Error::Usage(format!(
                    "{} holds a `study --vary` with another plan (`{field}` differs); rerun it \
                     with the same arguments to continue it, pass --force to replace it, or use \
                     another --out",
                    out.display()
                )));
            }
            if force {
                let removed = fsio::clear_vary(out, &old.dirs())?;
                if !quiet {
                    obs.notice(&format!(
                        "--force: removed {} file(s) and directories of the earlier \
                         `study --vary` in {}",
                        removed.len(),
                        out.display()
                    ));
                }
            }
            Ok(())
        }
        None => {
            let mut found: Vec<String> = names::VARY_FILES
                .iter()
                .chain(&[names::STUDY_PLAN, names::STUDY_JSON])
                .filter(|f| out.join(f).exists())
                .map(|f| format!("`{f}`"))
                .collect();
            found.extend(
                plan.dirs()
                    .iter()
                    .filter(|d| out.join(d).exists())
                    .map(|d| format!("`{d}/`")),
            );
            if found.is_empty() {
                Ok(())
            } else {
                Err(Error::Usage(format!(
                    "{} has {} but no {}; a `study --vary` there would write over them. Move \
                     them or use another --out",
                    out.display(),
                    found.join(", "),
                    names::VARY_PLAN
                )))
            }
        }
    }
}
