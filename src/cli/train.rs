//! `metarl train`: one seed, several seeds in parallel, one shard of several seeds, or
//! `--resume` of any.

use std::path::Path;

use super::{print, progress_bar, stop_flag, warn};
use crate::cli::args::TrainArgs;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{self, clear_outputs, holds_run, names, DirLock, OutDir};
use crate::report::{
    seeds_curve, seeds_table, summary_table, write_seeds_csv, write_seeds_curve_csv, SeedRow,
};
use crate::run::info::RunInfo;
use crate::run::seeds::{
    join_shard, leave_shard, train_seeds, train_some_seeds, SeedState, SeedsPlan, Shard,
    ShardSession,
};
use crate::run::single::{resume_in, train_in};
use crate::run::{Control, Outcome};
use crate::train::{Trainer, UpdateRecord};

/// Most seeds one `--seeds` may train.
const MAX_SEEDS: usize = 10_000;

pub fn train(args: TrainArgs) -> Result<()> {
    let shard = shard_arg(&args)?;
    if let Some(dir) = &args.resume {
        return resume(dir, args.threads, args.quiet, shard);
    }
    let path = Config::resolve_path(args.config.as_deref().unwrap_or(Path::new("")));
    let config = Config::load_with(&path, &args.overrides)?;
    for w in config.warnings() {
        super::warn(&format!("config {}: {w}", path.display()));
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
            return train_shard(plan, &out, shard, threads, args.quiet, true);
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
                run_seeds(&plan, &out, threads, args.quiet, true)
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

/// `--shard K/N`, checked against the other flags before anything is written.
fn shard_arg(args: &TrainArgs) -> Result<Option<Shard>> {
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

/// `K/N`, `K` from 0.
pub fn parse_shard(text: &str) -> Result<Shard> {
    let parsed = text
        .split_once('/')
        .and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
    let Some((k, n)) = parsed else {
        return Err(Error::Usage(format!(
            "--shard {text}: expected K/N, shard K of N with K from 0 to N-1 (e.g. 0/10 … \
             9/10; Slurm: --shard $SLURM_ARRAY_TASK_ID/N)"
        )));
    };
    Shard::new(k, n)
}

/// A fresh shard: join (or start) the plan in `out`, then train its slice.
/// `latest`: record `out` in runs/latest (a study's shard records the study instead).
pub(super) fn train_shard(
    plan: SeedsPlan,
    out: &Path,
    shard: Shard,
    threads: usize,
    quiet: bool,
    latest: bool,
) -> Result<()> {
    let mine = shard.pick(&plan.seeds);
    if mine.is_empty() {
        return no_seeds(&plan, shard);
    }
    let dir = OutDir::prepare(out)?;
    let session = match join_shard(&plan, out, shard) {
        Ok(s) => s,
        Err(e) => {
            if !out.join(names::SEEDS_PLAN).exists() {
                dir.discard_if_created();
            }
            return Err(e);
        }
    };
    run_shard(&plan, out, shard, &mine, &session, threads, quiet, latest)
}

/// More shards than seeds leaves some empty: said, and not an error.
fn no_seeds(plan: &SeedsPlan, shard: Shard) -> Result<()> {
    eprintln!(
        "metarl: shard {shard} has no seeds: the plan has {} seed(s), and shard K of N trains \
         the seeds at positions K, K+N, …; nothing to do",
        plan.seeds.len()
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
/// Train this shard's seeds, then close its session (and write `seeds.csv` if it is the last
/// to end) and print its table with the state of the whole plan.
fn run_shard(
    plan: &SeedsPlan,
    out: &Path,
    shard: Shard,
    mine: &[u64],
    session: &ShardSession,
    threads: usize,
    quiet: bool,
    latest: bool,
) -> Result<()> {
    let bar = progress_bar(mine.len() as u64, quiet);
    bar.set_message(format!("seeds of shard {shard} trained"));
    let started = std::time::Instant::now();
    let result = train_some_seeds(plan, mine, out, threads, stop_flag(), &|_| bar.inc(1));
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let (status, message) = match &result {
        Ok(_) => (crate::run::Status::Finished, None),
        Err(e @ Error::Interrupted { .. }) => {
            (crate::run::Status::Interrupted, Some(e.to_string()))
        }
        Err(e @ Error::InSeed { source, .. })
            if matches!(**source, Error::Diverged(_) | Error::WouldDivergeAgain(_)) =>
        {
            (crate::run::Status::Diverged, Some(e.to_string()))
        }
        Err(e) => (crate::run::Status::Failed, Some(e.to_string())),
    };
    let left = leave_shard(session, plan, out, status, message, wall_s);
    let outcomes = match result {
        Ok(o) => o,
        Err(e) => {
            if let Err(le) = left {
                warn(&format!("this shard's session could not be closed: {le}"));
            }
            // One instruction: the slice's (the plain resume would train every seed).
            if e.exit_code() == 130 {
                return Err(Error::ShardInterrupted {
                    dir: out.to_path_buf(),
                    shard: shard.to_string(),
                });
            }
            return Err(e);
        }
    };
    let statuses = left?;
    if statuses.iter().all(|s| s.state == SeedState::Finished) {
        // Like seeds.csv, the curve over seeds is drawn by the shard that ends last.
        let _lock = DirLock::acquire_within(out, crate::run::seeds::SHARED_FILES_WAIT)?;
        write_seeds_curve(plan, out)?;
    }
    if let Some(w) = latest.then(|| fsio::record_latest(out)).flatten() {
        warn(&w);
    }
    if quiet {
        return Ok(());
    }
    let rows = seed_rows(&outcomes);
    let missing: Vec<crate::run::seeds::SeedStatus> = statuses
        .iter()
        .filter(|s| s.state != SeedState::Finished)
        .cloned()
        .collect();
    let plan_line = if missing.is_empty() {
        format!(
            "the plan: all {} seeds finished; summary {}\n",
            plan.seeds.len(),
            out.join(names::SEEDS_CSV).display()
        )
    } else {
        format!(
            "the plan: {} of {} seeds finished; missing {}\n  when every shard has ended: \
             `metarl eval --run {}`; meanwhile `--aggregate` evaluates the finished seeds\n",
            plan.seeds.len() - missing.len(),
            plan.seeds.len(),
            crate::run::seeds::describe_statuses(&missing),
            out.display()
        )
    };
    print(&format!(
        "{}shard {shard}: {} seed(s), {}, {wall_s:.2} s wall in this session\n{plan_line}",
        seeds_table(&plan.config, &rows),
        mine.len(),
        thread_count(threads.min(mine.len())),
    ))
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
/// `latest`: record `out` in runs/latest (a study records itself instead).
pub(super) fn run_seeds(
    plan: &SeedsPlan,
    out: &Path,
    threads: usize,
    quiet: bool,
    latest: bool,
) -> Result<()> {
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
                Error::InSeed { ref source, .. }
                    if matches!(**source, Error::Diverged(_) | Error::WouldDivergeAgain(_)) =>
                {
                    crate::run::Status::Diverged
                }
                _ => crate::run::Status::Failed,
            };
            info.end(status, Some(e.to_string()));
            let _ = info.save(out);
            return Err(e);
        }
    };
    let rows = seed_rows(&outcomes);
    write_seeds_csv(out, &plan.config, &rows)?;
    // From the histories in hand: reloading every seed's checkpoint would be a serial tail.
    let histories: Vec<&[UpdateRecord]> = outcomes.iter().map(|(_, o)| &o.history[..]).collect();
    draw_seeds_curve(plan, out, &histories)?;
    info.end(crate::run::Status::Finished, None);
    info.save(out)?;
    if let Some(w) = latest.then(|| fsio::record_latest(out)).flatten() {
        warn(&w);
    }
    if !quiet {
        print(&format!(
            "{}{}, {:.2} s wall in this session\nruns: {}/seed-N, summary {}\n",
            seeds_table(&plan.config, &rows),
            thread_count(threads.min(plan.seeds.len())),
            started.elapsed().as_secs_f64(),
            out.display(),
            out.join(names::SEEDS_CSV).display()
        ))?;
    }
    Ok(())
}

/// `DIR/training_curve.csv` and `.svg`: the seeds' training curves summarised over seeds,
/// from each seed's history in its checkpoint (what its `train.csv` holds).
fn write_seeds_curve(plan: &SeedsPlan, out: &Path) -> Result<()> {
    let cks = plan
        .seeds
        .iter()
        .map(|&s| crate::run::Checkpoint::load(&plan.seed_dir(out, s)))
        .collect::<Result<Vec<_>>>()?;
    let histories: Vec<&[UpdateRecord]> = cks
        .iter()
        .map(|c| c.state.as_ref().map_or(&[][..], |s| &s.history[..]))
        .collect();
    draw_seeds_curve(plan, out, &histories)
}

/// The curve over seeds of `histories` (one per seed of `plan`, in its order).
fn draw_seeds_curve(plan: &SeedsPlan, out: &Path, histories: &[&[UpdateRecord]]) -> Result<()> {
    let curve = seeds_curve(histories);
    let variants: Vec<String> = plan
        .config
        .variants(true, false)
        .into_iter()
        .map(|v| v.name)
        .collect();
    let csv = out.join(names::TRAINING_CURVE_CSV);
    write_seeds_curve_csv(&csv, &plan.config, &variants, &curve)?;
    crate::report::figures::seeds_training_curve(
        &out.join(names::TRAINING_CURVE),
        out,
        &variants,
        &curve,
        plan.config.eval.threshold,
    )
}

/// `--resume DIR`: a single run continues from its checkpoint; a multi-seed run finishes its
/// unfinished seeds. A finished run is reported (exit 0) and left as it is.
fn resume(dir: &Path, threads_arg: Option<usize>, quiet: bool, shard: Option<Shard>) -> Result<()> {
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
        eprintln!(
            "metarl: {} has already finished training; nothing to resume",
            dir.display()
        );
        return Ok(());
    }
    if let Some((shard, plan)) = plan {
        let threads = threads(threads_arg, true)?;
        let mine = shard.pick(&plan.seeds);
        if mine.is_empty() {
            return no_seeds(&plan, shard);
        }
        let session = join_shard(&plan, dir, shard)?;
        return run_shard(&plan, dir, shard, &mine, &session, threads, quiet, true);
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
        return run_seeds(&plan, dir, threads(threads_arg, true)?, quiet, true);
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
                "`{}` is not a whole number; expected A..B (B excluded), a list like 1,5,9, or both (0..3,7)",
                s.trim()
            ))
        })
    };
    // A comma list of seeds and ranges, the form `metarl runs` prints (`0..3,7`).
    let mut seeds = Vec::new();
    for item in text.split(',') {
        if let Some((a, b)) = item.split_once("..") {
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
            seeds.extend(a..b);
        } else {
            seeds.push(number(item)?);
        }
        if seeds.len() > MAX_SEEDS {
            return Err(bad(format!("at most {MAX_SEEDS} seeds")));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for s in &seeds {
        if !seen.insert(*s) {
            return Err(bad(format!("seed {s} is listed twice")));
        }
    }
    Ok(seeds)
}

/// `seeds.csv`'s rows of the finished seeds `outcomes`.
fn seed_rows(outcomes: &[(u64, Outcome)]) -> Vec<SeedRow<'_>> {
    outcomes
        .iter()
        .map(|(seed, o)| SeedRow {
            seed: *seed,
            summary: &o.summary,
            timings: &o.timings,
        })
        .collect()
}

/// "1 thread", "2 threads".
fn thread_count(n: usize) -> String {
    format!("{n} thread{}", if n == 1 { "" } else { "s" })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_parse_and_errors_name_the_problem() {
        assert_eq!(parse_seeds("0..3").unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_seeds("1, 5,9").unwrap(), vec![1, 5, 9]);
        // The form `metarl runs` prints.
        assert_eq!(parse_seeds("0..3,7").unwrap(), vec![0, 1, 2, 7]);
        assert_eq!(parse_seeds("9,0..2,4..6").unwrap(), vec![9, 0, 1, 4, 5]);
        for (text, expect) in [
            ("0..3,2", "seed 2 is listed twice"),
            ("0..3,x", "`x` is not a whole number"),
            ("0..5000,5000..10001", "at most 10000"),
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
