//! Training a multi-seed run: each planned seed finished, resumed from its checkpoint or
//! started, `threads` at a time, so an interrupted run continues where it stopped.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use super::plan::{check_matches_plan, SeedsPlan};
use super::text::diverged_seeds_text;
use crate::error::{Error, Result};
use crate::fsio::{
    check_no_foreign_outputs, clear_outputs, names, remove_stray_temps, DirLock, OutDir,
};
use crate::run::info::utc_now;
use crate::run::single::{record_divergence, resume_in, run_state, train_in, RunState};
use crate::run::{Control, Outcome, RunInfo};
use crate::train::Trainer;

/// Bring every seed of `plan` in `dir` (locked by the caller) to the end, `threads` at a time:
/// finished seeds are kept, checkpointed ones resumed, the others started. `on_seed` runs when
/// a seed is done. On a stop request every running seed checkpoints and no new one starts;
/// the result is then [`Error::Interrupted`].
pub fn train_seeds(
    plan: &SeedsPlan,
    dir: &Path,
    threads: usize,
    stop: &AtomicBool,
    on_seed: &(dyn Fn(u64) + Sync),
) -> Result<Vec<(u64, Outcome)>> {
    train_some_seeds(plan, &plan.seeds, dir, threads, stop, on_seed)
}

/// [`train_seeds`] for `seeds`, some of `plan`'s (a [`Shard`]'s slice); each seed's own lock
/// keeps two processes off one seed, so `dir` itself need not be locked.
pub fn train_some_seeds(
    plan: &SeedsPlan,
    seeds: &[u64],
    dir: &Path,
    threads: usize,
    stop: &AtomicBool,
    on_seed: &(dyn Fn(u64) + Sync),
) -> Result<Vec<(u64, Outcome)>> {
    // A seed that diverged diverges again (training is deterministic): say so before any
    // other seed starts.
    for &seed in seeds {
        let sdir = plan.seed_dir(dir, seed);
        if let Ok(state @ (RunState::Diverged | RunState::DivergedBeforeCheckpoint)) =
            run_state(&sdir)
        {
            return Err(Error::InSeed {
                seed,
                source: Box::new(repeat_divergence(plan, &sdir, state)),
            });
        }
    }
    let next = AtomicUsize::new(0);
    // After a seed fails (not an interrupt) no new seed starts: its error is what to fix.
    let failed = AtomicBool::new(false);
    let results: Mutex<Vec<Option<Result<Outcome>>>> =
        Mutex::new((0..seeds.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, seeds.len().max(1)) {
            scope.spawn(|| loop {
                if stop.load(Ordering::SeqCst) || failed.load(Ordering::SeqCst) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(&seed) = seeds.get(i) else {
                    break;
                };
                let r = bring_to_end(plan, &plan.seed_dir(dir, seed), seed, stop);
                if matches!(&r, Err(e) if !matches!(e, Error::Interrupted { .. })) {
                    failed.store(true, Ordering::SeqCst);
                }
                if let Ok(mut all) = results.lock() {
                    all[i] = Some(r);
                }
                on_seed(seed);
            });
        }
    });
    // A panicking seed re-panics out of the scope above, so the lock cannot be poisoned here.
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let mut done = Vec::new();
    let mut interrupted = false;
    let mut first_error = None;
    for (&seed, r) in seeds.iter().zip(results) {
        match r {
            Some(Ok(o)) => done.push((seed, o)),
            Some(Err(Error::Interrupted { .. })) => interrupted = true,
            None => {}
            Some(Err(e)) => {
                first_error.get_or_insert(Error::InSeed {
                    seed,
                    source: Box::new(e),
                });
            }
        }
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    if done.len() < seeds.len() {
        interrupted = true;
    }
    if interrupted {
        return Err(Error::Interrupted {
            resume: Some(dir.to_path_buf()),
        });
    }
    Ok(done)
}

/// Finish, resume or start one seed. A seed that fails before its first checkpoint leaves no
/// directory of ours behind: one this call created goes again once empty (its lock is gone by
/// then; a divergence's record in `run.json` keeps it).
fn bring_to_end(plan: &SeedsPlan, dir: &Path, seed: u64, stop: &AtomicBool) -> Result<Outcome> {
    let created = OutDir::prepare(dir)?;
    let r = bring_to_end_locked(plan, dir, seed, stop);
    if r.is_err() {
        created.discard_if_created();
    }
    r
}

fn bring_to_end_locked(
    plan: &SeedsPlan,
    dir: &Path,
    seed: u64,
    stop: &AtomicBool,
) -> Result<Outcome> {
    // A moment's wait: an `aggregate` may be looking at the seed; a process training it holds
    // the lock far longer and is reported.
    let _lock = DirLock::acquire_within(dir, Duration::from_secs(2))?;
    let mut control = Control {
        stop,
        progress: &mut |_, _| {},
    };
    match run_state(dir)? {
        RunState::NotStarted => {
            // A start killed before its first checkpoint (SIGKILL, a node lost) leaves only
            // its run.json: ours, in our seed directory, and it would block the seed forever.
            let run_json = dir.join(names::RUN_INFO);
            if RunInfo::load(dir).is_some_and(|i| i.written_by.starts_with("metarl")) {
                std::fs::remove_file(&run_json).map_err(|e| Error::io(&run_json, e))?;
            }
            check_no_foreign_outputs(dir)?;
            // Whatever a failed start of ours left goes.
            clear_outputs(dir)?;
            let trainer = Trainer::new(plan.config.clone(), seed);
            let started = utc_now();
            let r = train_in(trainer, dir, RunInfo::default(), &mut control);
            if let Err(e @ Error::Diverged(_)) = &r {
                if !dir.join(names::MODEL).exists() {
                    record_divergence(dir, started, e)?;
                }
            }
            r
        }
        state @ RunState::DivergedBeforeCheckpoint => Err(repeat_divergence(plan, dir, state)),
        state => {
            check_matches_plan(plan, dir, seed)?;
            if state == RunState::Checkpointed {
                remove_stray_temps(dir)?;
            }
            resume_in(dir, &mut control)
        }
    }
}

/// Why the seed in `dir`, which diverged (`state`), is not trained again.
fn repeat_divergence(plan: &SeedsPlan, dir: &Path, state: RunState) -> Error {
    let when = match state {
        RunState::DivergedBeforeCheckpoint => "before its first checkpoint",
        _ => "in its last session",
    };
    let run = dir.parent().unwrap_or(dir);
    let what = dir.display().to_string();
    Error::WouldDivergeAgain(diverged_seeds_text(&what, when, &plan.seeds, run))
}

/// A finished seed as [`train_seeds`] reports it: its summary and its `run.json` timings.
pub fn finished_outcome(plan: &SeedsPlan, dir: &Path, seed: u64) -> Result<Outcome> {
    let sdir = plan.seed_dir(dir, seed);
    let ck = check_matches_plan(plan, &sdir, seed)?;
    let summary = ck.summary.ok_or_else(|| Error::Checkpoint {
        path: sdir.join(names::MODEL),
        message: "has not finished training".into(),
    })?;
    Ok(Outcome {
        summary,
        timings: RunInfo::load(&sdir).unwrap_or_default().timings,
        already_finished: true,
        history: ck.state.map(|s| s.history).unwrap_or_default(),
    })
}
