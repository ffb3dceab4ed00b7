//! `metarl train` as a pipeline: one seed, several seeds in parallel ([`seeds`]), one shard
//! of several ([`shard`]), or `--resume` of any; the summary is shown when it ends.

mod seeds;
mod shard;

use std::path::{Path, PathBuf};

pub use seeds::run_seeds;
pub use shard::train_shard;

use self::shard::{no_seeds, run_shard};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{self, clear_outputs, holds_run, names, DirLock, OutDir};
use crate::report::summary_table;
use crate::run::info::RunInfo;
use crate::run::observe::{Observer, Stoppable};
use crate::run::seeds::{join_shard, parse_seeds, parse_shard, SeedsPlan, Shard};
use crate::run::single::{resume_in, train_in};
use crate::run::{Control, Outcome};
use crate::train::{Trainer, UpdateRecord};

/// `metarl train`: what to train and where (or what to resume), as the flags say it.
#[derive(Debug, Clone, Default)]
pub struct TrainRequest {
    /// Config file (a bare name is looked up in configs/).
    pub config: Option<PathBuf>,
    /// `--set PATH=VALUE` overrides.
    pub overrides: Vec<String>,
    /// The seed of a single run (default: the config's).
    pub seed: Option<u64>,
    /// `--seeds A..B|LIST`: a multi-seed run.
    pub seeds: Option<String>,
    /// `--shard K/N`: this process's slice of the seeds.
    pub shard: Option<String>,
    /// Worker threads of a multi-seed run (default: the number of cores).
    pub threads: Option<usize>,
    /// Run directory (default: runs/<config name>).
    pub out: Option<PathBuf>,
    /// Replace the run already in `out`.
    pub force: bool,
    /// Continue the run in this directory instead.
    pub resume: Option<PathBuf>,
    /// No tables.
    pub quiet: bool,
}

/// Train (or resume) a run: one seed, several in parallel, or one shard of several.
pub fn train(args: &TrainRequest, obs: &dyn Observer) -> Result<()> {
    let shard = shard_arg(args)?;
    if let Some(dir) = &args.resume {
        return resume(dir, args.threads, args.quiet, shard, obs);
    }
    let path = Config::resolve_path(args.config.as_deref().unwrap_or(Path::new("")));
    let config = Config::load_with(&path, &args.overrides)?;
    for w in config.warnings() {
        obs.warn(&format!("config {}: {w}", path.display()));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&config.name));
    let seeds = args.seeds.as_deref().map(parse_seeds).transpose()?;
    let threads = threads(args.threads, seeds.is_some())?;
    let seeds = match (shard, seeds) {
        // `shard_arg` made sure a shard has seeds.
        (Some(shard), Some(seeds)) => {
            let plan = SeedsPlan::new(config, seeds);
            return train_shard(plan, &out, shard, threads, args.quiet, true, obs);
        }
        (_, seeds) => seeds,
    };
    // Claim the directory before looking at what it holds: two processes started together
    // cannot both decide it is free.
    let (dir, lock) = OutDir::prepare_locked(&out)?;
    let result = (|| {
        fsio::check_no_foreign_outputs(&out)?;
        if holds_run(&out) {
            if !args.force {
                return Err(Error::Usage(format!(
                    "{} already holds a run; pass --force to replace it or --out DIR for a new one",
                    out.display()
                )));
            }
            let removed = clear_outputs(&out)?;
            if !args.quiet {
                obs.notice(&format!(
                    "--force: removed {} file(s) and seed directories of the earlier run in {}",
                    removed.len(),
                    out.display()
                ));
            }
        }
        match seeds {
            Some(seeds) => {
                let plan = SeedsPlan::new(config, seeds);
                plan.save(&out)?;
                run_seeds(&plan, &out, threads, args.quiet, true, obs)
            }
            None => {
                let seed = args.seed.unwrap_or(config.seed);
                train_one(
                    Trainer::new(config, seed),
                    &out,
                    RunInfo::default(),
                    args.quiet,
                    obs,
                )
            }
        }
    })();
    drop(lock);
    if result.is_err() && !out.join(names::MODEL).exists() && !out.join(names::SEEDS_PLAN).exists()
    {
        dir.discard_if_created();
    }
    result
}

/// `--shard K/N`, checked against the other flags before anything is written.
fn shard_arg(args: &TrainRequest) -> Result<Option<Shard>> {
    let Some(text) = args.shard.as_deref() else {
        return Ok(None);
    };
    let shard = parse_shard(text)?;
    if args.resume.is_none() && args.seeds.is_none() {
        return Err(Error::Usage(if args.seed.is_some() {
            format!(
                "--shard {text} slices a list of seeds, and --seed is a single one: pass \
                 --seeds A..B instead (e.g. --seeds 0..100 --shard {text})"
            )
        } else {
            format!(
                "--shard {text} slices the seeds of --seeds A..B (e.g. --seeds 0..100 --shard \
                 {text}) or of a multi-seed run's --resume DIR; there is no seed list to slice"
            )
        }));
    }
    if args.force {
        return Err(Error::Usage(
            "--force cannot be combined with --shard: each shard would remove the others' \
             work. Remove the old run's directory (or pick a new --out) before starting the \
             shards"
                .into(),
        ));
    }
    Ok(Some(shard))
}

/// `--threads` only means something for several seeds.
pub fn threads(requested: Option<usize>, multi: bool) -> Result<usize> {
    match requested {
        Some(_) if !multi => Err(Error::Usage(
            "--threads applies to --seeds (or --resume of a multi-seed run); a single seed \
             trains on one thread"
                .into(),
        )),
        Some(0) => Err(Error::Usage("--threads: must be at least 1".into())),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// Train one seed into `out` with a progress bar, then print its summary.
fn train_one(
    trainer: Trainer,
    out: &Path,
    info: RunInfo,
    quiet: bool,
    obs: &dyn Observer,
) -> Result<()> {
    let seed = trainer.seed;
    let bar = obs.progress(trainer.config.train.max_episodes as u64, "");
    let names: Vec<String> = trainer.variants().iter().map(|v| v.name.clone()).collect();
    let mut progress = |t: &Trainer, rec: &UpdateRecord| {
        let rets: Vec<String> = names
            .iter()
            .zip(&rec.returns)
            .map(|(n, r)| format!("{n} {r:.0}"))
            .collect();
        bar.set(
            rec.episodes as u64,
            format!(
                "episodes | {:.2}M env steps/s | {}",
                rec.env_steps as f64 / t.wall_s().max(1e-9) / 1e6,
                rets.join("  ")
            ),
        );
    };
    let mut control = Control {
        stop: obs.stop(Stoppable::Training),
        progress: &mut progress,
    };
    let outcome = train_in(trainer, out, info, &mut control);
    bar.finish();
    finish_one(out, seed, &outcome?, quiet, obs)
}

fn finish_one(out: &Path, seed: u64, o: &Outcome, quiet: bool, obs: &dyn Observer) -> Result<()> {
    if let Some(w) = fsio::record_latest(out) {
        obs.warn(&w);
    }
    if !quiet {
        obs.print(&summary_table(out, seed, &o.summary, &o.timings))?;
    }
    Ok(())
}

/// `--resume DIR`: a single run continues from its checkpoint; a multi-seed run finishes its
/// unfinished seeds. A finished run is reported (exit 0) and left as it is.
fn resume(
    dir: &Path,
    threads_arg: Option<usize>,
    quiet: bool,
    shard: Option<Shard>,
    obs: &dyn Observer,
) -> Result<()> {
    if !dir.is_dir() {
        return Err(Error::Usage(format!(
            "--resume {}: no such run directory",
            dir.display()
        )));
    }
    // A shard of a single run is bad input, finished or not.
    let plan = match shard {
        Some(shard) => match SeedsPlan::load(dir)? {
            Some(p) if !dir.join(names::MODEL).exists() => Some((shard, p)),
            _ => {
                return Err(Error::Usage(format!(
                    "--resume {} --shard {shard}: not a multi-seed run (no {}); --shard \
                     resumes a slice of one",
                    dir.display(),
                    names::SEEDS_PLAN
                )))
            }
        },
        None => None,
    };
    if already_finished(dir)? {
        obs.notice(&format!(
            "{} has already finished training; nothing to resume",
            dir.display()
        ));
        return Ok(());
    }
    if let Some((shard, plan)) = plan {
        let threads = threads(threads_arg, true)?;
        let mine = shard.pick(&plan.seeds);
        if mine.is_empty() {
            return no_seeds(&plan, shard, obs);
        }
        let session = join_shard(&plan, dir, shard)?;
        return run_shard(
            &plan, dir, shard, &mine, &session, threads, quiet, true, obs,
        );
    }
    let _lock = DirLock::acquire(dir)?;
    if dir.join(names::MODEL).exists() {
        threads(threads_arg, false)?;
        let mut control = Control {
            stop: obs.stop(Stoppable::Training),
            progress: &mut |_, _| {},
        };
        let outcome = resume_in(dir, &mut control)?;
        let seed = crate::run::Checkpoint::load(dir)?.seed;
        return finish_one(dir, seed, &outcome, quiet, obs);
    }
    if let Some(plan) = SeedsPlan::load(dir)? {
        fsio::remove_stray_temps(dir)?;
        return run_seeds(&plan, dir, threads(threads_arg, true)?, quiet, true, obs);
    }
    let legacy = dir.join(names::SEEDS_CSV).exists()
        || std::fs::read_dir(dir).is_ok_and(|mut entries| {
            entries.any(|e| {
                e.is_ok_and(|e| names::parse_seed_dir(&e.file_name().to_string_lossy()).is_some())
            })
        });
    Err(Error::Usage(if legacy {
        format!(
            "{}: a multi-seed run without {} (written by an older metarl) cannot be resumed; \
             train it again with --force",
            dir.display(),
            names::SEEDS_PLAN
        )
    } else {
        format!(
            "{}: neither a run ({}) nor a multi-seed run ({}); nothing to resume",
            dir.display(),
            names::MODEL,
            names::SEEDS_PLAN
        )
    }))
}

/// A finished single run, or a multi-seed run whose seeds all finished and whose `seeds.csv`
/// was written: `--resume` leaves these as they are (and needs no write access to say so).
pub fn already_finished(dir: &Path) -> Result<bool> {
    use crate::run::single::{run_state, RunState};
    if dir.join(names::MODEL).exists() {
        return Ok(run_state(dir)? == RunState::Finished);
    }
    match SeedsPlan::load(dir)? {
        Some(plan) if dir.join(names::SEEDS_CSV).exists() => {
            for &seed in &plan.seeds {
                if run_state(&plan.seed_dir(dir, seed))? != RunState::Finished {
                    return Ok(false);
                }
            }
            Ok(true)
        }
        _ => Ok(false),
    }
}
