//! Shards: separate processes, on one machine or several sharing a filesystem, each training
//! its slice of the plan into the same directory. Each seed is guarded by its own lock; the
//! directory's lock is held only while the shared files are updated.

use std::path::Path;
use std::time::Duration;

use super::plan::{first_difference, SeedsPlan};
use super::status::{seed_statuses, SeedState, SeedStatus};
use super::train::finished_outcome;
use crate::error::{Error, Result};
use crate::fsio::{
    check_no_foreign_outputs, holds_run, hostname, names, process_alive, remove_stray_temps,
    DirLock,
};
use crate::report::{write_seeds_csv, SeedRow};
use crate::run::info::utc_now;
use crate::run::{RunInfo, Status};

/// How long a shard waits for the directory's lock, which other shards hold only while they
/// update the shared files (an unsharded `train` holds it for its whole run).
pub const SHARED_FILES_WAIT: Duration = Duration::from_secs(60);

/// The K-th of N slices of a plan's seeds, K from 0 (as Slurm's `$SLURM_ARRAY_TASK_ID` under
/// `--array=0-(N-1)`). Round-robin over the plan's order: shard K trains the seeds at
/// positions K, K+N, K+2N, … Slices are disjoint, together are the plan, and differ in size by
/// at most one; a shard's slice does not depend on which other shards run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 {
            return Err(Error::Usage(
                "--shard K/0: N, the number of shards, must be at least 1".into(),
            ));
        }
        if index >= count {
            return Err(Error::Usage(format!(
                "--shard {index}/{count}: K is 0-based, from 0 to {} for {count} shards (Slurm: \
                 `--array=0-{}` with `--shard $SLURM_ARRAY_TASK_ID/{count}`)",
                count - 1,
                count - 1
            )));
        }
        Ok(Shard { index, count })
    }

    /// This shard's seeds of `seeds`, in their order.
    pub fn pick(&self, seeds: &[u64]) -> Vec<u64> {
        seeds
            .iter()
            .enumerate()
            .filter(|(i, _)| i % self.count == self.index)
            .map(|(_, &s)| s)
            .collect()
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A shard's session in its run's `run.json`, found again by process, host and start.
#[derive(Debug, Clone)]
pub struct ShardSession {
    pid: u32,
    host: String,
    started: String,
}

/// Start or join the sharded multi-seed run `plan` in `dir` (which exists). Under the
/// directory's lock, held for this alone: the plan is written if there is none (the first
/// shard wins), otherwise it must equal `plan` (the error names the difference); stray
/// temporary files of dead processes go; and this process's session opens in `run.json`
/// (earlier ones of this shard, and this host's whose process is gone, are closed as killed).
pub fn join_shard(plan: &SeedsPlan, dir: &Path, shard: Shard) -> Result<ShardSession> {
    let _lock = DirLock::acquire_within(dir, SHARED_FILES_WAIT)?;
    check_no_foreign_outputs(dir)?;
    match SeedsPlan::load(dir)? {
        Some(existing) => {
            if let Some(why) = plan_difference(&existing, plan) {
                return Err(Error::Usage(format!(
                    "{}: its plan ({}) {why}; every shard of a run must be given the same \
                     config, --set and --seeds (or use another --out)",
                    dir.display(),
                    names::SEEDS_PLAN
                )));
            }
        }
        None if holds_run(dir) => {
            return Err(Error::Usage(format!(
                "{} already holds a run that is not a multi-seed plan; shards join only a \
                 multi-seed run of the same plan. Use another --out",
                dir.display()
            )))
        }
        None => plan.save(dir)?,
    }
    remove_stray_temps(dir)?;
    let mut info = RunInfo::load(dir).unwrap_or_default();
    let me = hostname();
    for s in &mut info.sessions {
        let gone = s.host.hostname == me && !process_alive(s.pid);
        // The same shard elsewhere (a requeued job) is taken to be over; on this host only a
        // process that is gone is, never a live one.
        let requeued = s.host.hostname != me && shard_of(&s.command) == Some(shard);
        if s.status == Status::Running && (gone || requeued) {
            s.status = Status::Killed;
        }
    }
    info.begin();
    let started = info
        .sessions
        .last()
        .map(|s| s.started.clone())
        .unwrap_or_default();
    info.save(dir)?;
    Ok(ShardSession {
        pid: std::process::id(),
        host: me,
        started,
    })
}

/// The `--shard K/N` of a recorded command line.
fn shard_of(command: &[String]) -> Option<Shard> {
    let value = command
        .iter()
        .enumerate()
        .find_map(|(i, a)| match a.as_str() {
            "--shard" => command.get(i + 1).map(String::as_str),
            _ => a.strip_prefix("--shard="),
        })?;
    let (k, n) = value.split_once('/')?;
    Shard::new(k.trim().parse().ok()?, n.trim().parse().ok()?).ok()
}

/// How `ours` differs from the plan `existing` already in the directory, or `None`.
fn plan_difference(existing: &SeedsPlan, ours: &SeedsPlan) -> Option<String> {
    if let Some(field) = first_difference(&existing.config, &ours.config) {
        return Some(format!("has another config: `{field}` differs"));
    }
    if existing.seeds != ours.seeds {
        return Some(format!(
            "lists seeds {}, this command {}",
            describe_seeds(&existing.seeds),
            describe_seeds(&ours.seeds)
        ));
    }
    None
}

/// `0..10` for a run of consecutive seeds, else the list (long ones shortened).
fn describe_seeds(seeds: &[u64]) -> String {
    let consecutive = seeds.windows(2).all(|w| w[1] == w[0] + 1);
    match (seeds.first(), seeds.last()) {
        (Some(a), Some(b)) if consecutive && seeds.len() > 1 => format!("{a}..{}", b + 1),
        _ if seeds.len() <= 12 => {
            let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
            list.join(",")
        }
        _ => {
            let head: Vec<String> = seeds[..10].iter().map(u64::to_string).collect();
            format!("{},… ({} seeds)", head.join(","), seeds.len())
        }
    }
}

/// After a shard's seeds: close its session in `run.json` (`status`, `message`, and its wall
/// time added to the run's), and once every planned seed has finished write `seeds.csv`.
/// Each shard looks after its own seeds are done, so the last to end sees them all finished
/// (two that end together both write the same bytes). The directory's lock is held only for
/// each write. Returns every planned seed's state.
pub fn leave_shard(
    session: &ShardSession,
    plan: &SeedsPlan,
    dir: &Path,
    status: Status,
    message: Option<String>,
    wall_s: f64,
) -> Result<Vec<SeedStatus>> {
    {
        let _lock = DirLock::acquire_within(dir, SHARED_FILES_WAIT)?;
        let mut info = RunInfo::load(dir).unwrap_or_default();
        let mine = info.sessions.iter_mut().rev().find(|s| {
            s.pid == session.pid && s.host.hostname == session.host && s.started == session.started
        });
        if let Some(s) = mine {
            s.ended = Some(utc_now());
            s.status = status;
            s.message = message;
        }
        info.timings.wall_s += wall_s;
        info.save(dir)?;
    }
    let statuses = seed_statuses(plan, dir)?;
    if statuses.iter().all(|s| s.state == SeedState::Finished) {
        // A finished seed no longer changes: read without the lock, write with it.
        let outcomes = plan
            .seeds
            .iter()
            .map(|&seed| finished_outcome(plan, dir, seed))
            .collect::<Result<Vec<_>>>()?;
        let rows: Vec<SeedRow> = plan
            .seeds
            .iter()
            .zip(&outcomes)
            .map(|(&seed, o)| SeedRow {
                seed,
                summary: &o.summary,
                timings: &o.timings,
            })
            .collect();
        let _lock = DirLock::acquire_within(dir, SHARED_FILES_WAIT)?;
        write_seeds_csv(dir, &plan.config, &rows)?;
    }
    Ok(statuses)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_are_disjoint_cover_the_plan_and_balance() {
        let seeds: Vec<u64> = vec![7, 3, 11, 0, 5, 9, 2];
        for count in 1..=9 {
            let slices: Vec<Vec<u64>> = (0..count)
                .map(|k| Shard::new(k, count).unwrap().pick(&seeds))
                .collect();
            let mut all: Vec<u64> = slices.concat();
            all.sort_unstable();
            let mut want = seeds.clone();
            want.sort_unstable();
            assert_eq!(all, want, "{count} shards: each seed exactly once");
            let sizes: Vec<usize> = slices.iter().map(Vec::len).collect();
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            assert!(hi - lo <= 1, "{count} shards: sizes {sizes:?}");
        }
        // Round-robin over the plan's order.
        assert_eq!(Shard::new(1, 3).unwrap().pick(&seeds), vec![3, 5]);
        assert!(Shard::new(3, 3).is_err() && Shard::new(0, 0).is_err());
    }

    #[test]
    fn recorded_shards_and_seed_lists_read_back() {
        let cmd = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let two_of_five = Some(Shard { index: 2, count: 5 });
        assert_eq!(
            shard_of(&cmd(&["metarl", "train", "--shard", "2/5"])),
            two_of_five
        );
        assert_eq!(shard_of(&cmd(&["metarl", "--shard=2/5"])), two_of_five);
        assert_eq!(
            shard_of(&cmd(&["metarl", "train", "--seeds", "0..5"])),
            None
        );
        assert_eq!(describe_seeds(&[0, 1, 2]), "0..3");
        assert_eq!(describe_seeds(&[4]), "4");
        assert_eq!(describe_seeds(&[1, 5, 9]), "1,5,9");
        let long: Vec<u64> = (0..40).map(|i| i * 2).collect();
        assert_eq!(
            describe_seeds(&long),
            "0,2,4,6,8,10,12,14,16,18,… (40 seeds)"
        );
    }
}
