//! A shard of a multi-seed run: join (or start) the plan, train this slice, close the
//! session, and show the slice with the state of the whole plan.

use std::path::Path;

use super::seeds::{seed_rows, thread_count, write_seeds_curve};
use crate::error::{Error, Result};
use crate::fsio::{self, names, DirLock, OutDir};
use crate::report::seeds_table;
use crate::run::observe::{Observer, Stoppable};
use crate::run::seeds::{
    join_shard, leave_shard, train_some_seeds, SeedState, SeedsPlan, Shard, ShardSession,
};

/// A fresh shard: join (or start) the plan in `out`, then train its slice.
/// `latest`: record `out` in runs/latest (a study's shard records the study instead).
pub fn train_shard(
    plan: SeedsPlan,
    out: &Path,
    shard: Shard,
    threads: usize,
    quiet: bool,
    latest: bool,
    obs: &dyn Observer,
) -> Result<()> {
    let mine = shard.pick(&plan.seeds);
    if mine.is_empty() {
        return no_seeds(&plan, shard, obs);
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
    run_shard(
        &plan, out, shard, &mine, &session, threads, quiet, latest, obs,
    )
}

/// More shards than seeds leaves some empty: said, and not an error.
pub(super) fn no_seeds(plan: &SeedsPlan, shard: Shard, obs: &dyn Observer) -> Result<()> {
    obs.notice(&format!(
        "shard {shard} has no seeds: the plan has {} seed(s), and shard K of N trains \
         the seeds at positions K, K+N, …; nothing to do",
        plan.seeds.len()
    ));
    Ok(())
}

#[allow(clippy::too_many_arguments)]
/// Train this shard's seeds, then close its session (and write `seeds.csv` if it is the last
/// to end) and print its table with the state of the whole plan.
pub(super) fn run_shard(
    plan: &SeedsPlan,
    out: &Path,
    shard: Shard,
    mine: &[u64],
    session: &ShardSession,
    threads: usize,
    quiet: bool,
    latest: bool,
    obs: &dyn Observer,
) -> Result<()> {
    let bar = obs.progress(
        mine.len() as u64,
        &format!("seeds of shard {shard} trained"),
    );
    let started = std::time::Instant::now();
    let result = train_some_seeds(
        plan,
        mine,
        out,
        threads,
        obs.stop(Stoppable::Training),
        &|_| bar.inc(),
    );
    bar.finish();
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
                obs.warn(&format!("this shard's session could not be closed: {le}"));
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
        obs.warn(&w);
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
    obs.print(&format!(
        "{}shard {shard}: {} seed(s), {}, {wall_s:.2} s wall in this session\n{plan_line}",
        seeds_table(&plan.config, &rows),
        mine.len(),
        thread_count(threads.min(mine.len())),
    ))
}
