//! `metarl train`: one seed, several seeds in parallel, or `--resume` of either.

use std::path::Path;

use super::{print, progress_bar, stop_flag, warn};
use crate::cli::args::TrainArgs;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{self, clear_outputs, holds_run, names, DirLock, OutDir};
use crate::report::{seeds_table, summary_table, write_seeds_csv, SeedRow};
use crate::run::info::RunInfo;
use crate::run::seeds::{train_seeds, SeedsPlan};
use crate::run::single::{resume_in, train_in};
use crate::run::{Control, Outcome};
use crate::train::{Trainer, UpdateRecord};

/// Most seeds one `--seeds` may train.
const MAX_SEEDS: usize = 10_000;

pub fn train(args: TrainArgs) -> Result<()> {
    if let Some(dir) = &args.resume {
        return resume(dir, args.threads, args.quiet);
    }
    let path = Config::resolve_path(args.config.as_deref().unwrap_or(Path::new("")));
    let config = Config::load_with(&path, &args.overrides)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&config.name));
    let seeds = args.seeds.as_deref().map(parse_seeds).transpose()?;
    let threads = threads(args.threads, seeds.is_some())?;
    // Claim the directory before looking at what it holds: two processes started together
    // cannot both decide it is free.
    let dir = OutDir::prepare(&out)?;
    let lock = match DirLock::acquire(&out) {
        Ok(l) => l,
        Err(e) => {
            dir.discard_if_created();
            return Err(e);
        }
    };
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
                eprintln!(
                    "metarl: --force: removed {} file(s) and seed directories of the earlier run in {}",
                    removed.len(),
                    out.display()
                );
            }
        }
        match seeds {
            Some(seeds) => {
                let plan = SeedsPlan::new(config, seeds);
                plan.save(&out)?;
                run_seeds(&plan, &out, threads, args.quiet)
            }
            None => {
                let seed = args.seed.unwrap_or(config.seed);
                train_one(
                    Trainer::new(config, seed),
                    &out,
                    RunInfo::default(),
                    args.quiet,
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

/// `--threads` only means something for several seeds.
pub(super) fn threads(requested: Option<usize>, multi: bool) -> Result<usize> {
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
fn train_one(trainer: Trainer, out: &Path, info: RunInfo, quiet: bool) -> Result<()> {
    let seed = trainer.seed;
    let bar = progress_bar(trainer.config.train.max_episodes as u64, quiet);
    let names: Vec<String> = trainer.variants().iter().map(|v| v.name.clone()).collect();
    let mut progress = |t: &Trainer, rec: &UpdateRecord| {
        bar.set_position(rec.episodes as u64);
        let rets: Vec<String> = names
            .iter()
            .zip(&rec.returns)
            .map(|(n, r)| format!("{n} {r:.0}"))
            .collect();
        bar.set_message(format!(
            "episodes | {:.2}M env steps/s | {}",
            rec.env_steps as f64 / t.wall_s().max(1e-9) / 1e6,
            rets.join("  ")
        ));
    };
    let mut control = Control {
        stop: stop_flag(),
        progress: &mut progress,
    };
    let outcome = train_in(trainer, out, info, &mut control);
    bar.finish_and_clear();
    finish_one(out, seed, &outcome?, quiet)
}

fn finish_one(out: &Path, seed: u64, o: &Outcome, quiet: bool) -> Result<()> {
    if let Some(w) = fsio::record_latest(out) {
        warn(&w);
    }
    if !quiet {
        print(&summary_table(out, seed, &o.summary, &o.timings))?;
    }
    Ok(())
}

/// Bring every seed of `plan` to the end, then write and print the summary.
pub(super) fn run_seeds(plan: &SeedsPlan, out: &Path, threads: usize, quiet: bool) -> Result<()> {
    let mut info = RunInfo::load(out).unwrap_or_default();
    info.close_lost_sessions();
    info.begin();
    info.save(out)?;
    let bar = progress_bar(plan.seeds.len() as u64, quiet);
    bar.set_message("seeds trained");
    let started = std::time::Instant::now();
    let result = train_seeds(plan, out, threads, stop_flag(), &|_| bar.inc(1));
    bar.finish_and_clear();
    info.timings.wall_s += started.elapsed().as_secs_f64();
    let outcomes = match result {
        Ok(o) => o,
        Err(e) => {
            let status = match e {
                Error::Interrupted { .. } => crate::run::Status::Interrupted,
                _ => crate::run::Status::Failed,
            };
            info.end(status, Some(e.to_string()));
            let _ = info.save(out);
            return Err(e);
        }
    };
    let rows: Vec<SeedRow> = outcomes
        .iter()
        .map(|(seed, o)| SeedRow {
            seed: *seed,
            summary: &o.summary,
            timings: &o.timings,
        })
        .collect();
    write_seeds_csv(out, &plan.config, &rows)?;
    info.end(crate::run::Status::Finished, None);
    info.save(out)?;
    if let Some(w) = fsio::record_latest(out) {
        warn(&w);
    }
    if !quiet {
        print(&format!(
            "{}{} threads, {:.2} s wall in this session\nruns: {}/seed-N, summary {}\n",
            seeds_table(&plan.config, &rows),
            threads.min(plan.seeds.len()),
            started.elapsed().as_secs_f64(),
            out.display(),
            out.join(names::SEEDS_CSV).display()
        ))?;
    }
    Ok(())
}

/// `--resume DIR`: a single run continues from its checkpoint; a multi-seed run finishes its
/// unfinished seeds. A finished run is reported (exit 0) and left as it is.
fn resume(dir: &Path, threads_arg: Option<usize>, quiet: bool) -> Result<()> {
    if !dir.is_dir() {
        return Err(Error::Usage(format!(
            "--resume {}: no such run directory",
            dir.display()
        )));
    }
    if already_finished(dir)? {
        eprintln!(
            "metarl: {} has already finished training; nothing to resume",
            dir.display()
        );
        return Ok(());
    }
    let _lock = DirLock::acquire(dir)?;
    if dir.join(names::MODEL).exists() {
        threads(threads_arg, false)?;
        let mut control = Control {
            stop: stop_flag(),
            progress: &mut |_, _| {},
        };
        let outcome = resume_in(dir, &mut control)?;
        let seed = crate::run::Checkpoint::load(dir)?.seed;
        return finish_one(dir, seed, &outcome, quiet);
    }
    if let Some(plan) = SeedsPlan::load(dir)? {
        fsio::remove_stray_temps(dir)?;
        return run_seeds(&plan, dir, threads(threads_arg, true)?, quiet);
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
pub(super) fn already_finished(dir: &Path) -> Result<bool> {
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

/// `0..10` (end excluded) or `1,5,9`.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad = |why: String| Error::Usage(format!("--seeds {text}: {why}"));
    let number = |s: &str| {
        s.trim().parse::<u64>().map_err(|_| {
            bad(format!(
                "`{}` is not a whole number; expected A..B (B excluded) or a list like 1,5,9",
                s.trim()
            ))
        })
    };
    let seeds: Vec<u64> = if let Some((a, b)) = text.split_once("..") {
        let (a, b) = (number(a)?, number(b)?);
        if b < a {
            return Err(bad(format!(
                "the end {b} is below the start {a}; A..B runs from A up to B, B excluded"
            )));
        }
        if a == b {
            return Err(bad(format!(
                "{a}..{b} is empty (B is excluded); for seed {a} alone use {a}..{}",
                a + 1
            )));
        }
        if b - a > MAX_SEEDS as u64 {
            return Err(bad(format!("at most {MAX_SEEDS} seeds")));
        }
        (a..b).collect()
    } else {
        let seeds = text.split(',').map(number).collect::<Result<Vec<u64>>>()?;
        let mut seen = std::collections::BTreeSet::new();
        for s in &seeds {
            if !seen.insert(*s) {
                return Err(bad(format!("seed {s} is listed twice")));
            }
        }
        if seeds.len() > MAX_SEEDS {
            return Err(bad(format!("at most {MAX_SEEDS} seeds")));
        }
        seeds
    };
    Ok(seeds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_parse_and_errors_name_the_problem() {
        assert_eq!(parse_seeds("0..3").unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_seeds("1, 5,9").unwrap(), vec![1, 5, 9]);
        for (text, expect) in [
            ("10..0", "below the start"),
            ("5..5", "is empty"),
            ("1,1,2", "seed 1 is listed twice"),
            ("a..3", "`a` is not a whole number"),
            ("", "`` is not a whole number"),
            ("0..20000", "at most 10000"),
        ] {
            let err = parse_seeds(text).unwrap_err().to_string();
            assert!(err.contains(expect), "{text}: {err}");
        }
    }
}
