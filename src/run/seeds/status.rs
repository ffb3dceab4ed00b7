//! Where a multi-seed run stands: each planned seed's state, read without taking a lock, and
//! the finished seeds loaded for evaluation ([`aggregate`], [`load_seeds`]).

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::plan::{check_matches_plan, legacy_plan, SeedsPlan};
use super::text::{diverged_seeds_text, seeds_text};
use crate::agent::Agent;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{names, DirLock};
use crate::run::single::{run_state, RunState};
use crate::run::Checkpoint;

/// One finished seed of a multi-seed run, loaded for evaluation.
pub struct SeedRun {
    pub seed: u64,
    pub dir: PathBuf,
    pub ck: Checkpoint,
    pub agent: Agent,
}

/// The multi-seed run in `dir`, or `None` for a single run. Every planned seed must have
/// finished with the plan's config; otherwise the error names the seeds and what to run.
/// Runs of metarl's first layout (a `seeds.csv` and no plan) are read from `seeds.csv`.
pub fn load_seeds(dir: &Path) -> Result<Option<(Config, Vec<SeedRun>)>> {
    let Some(agg) = aggregate(dir)? else {
        return Ok(None);
    };
    let list = |pick: &dyn Fn(SeedState) -> bool| {
        let seeds: Vec<String> = agg
            .missing
            .iter()
            .filter(|m| pick(m.state))
            .map(|m| m.seed.to_string())
            .collect();
        seeds.join(", ")
    };
    let diverged = list(&|s| s == SeedState::Diverged);
    if !diverged.is_empty() {
        let what = format!("{}: seed(s) {diverged}", dir.display());
        let finished = if agg.runs.is_empty() {
            String::new()
        } else {
            format!(
                "; meanwhile evaluate the finished seeds with --aggregate, or one alone with \
                 --run {}/seed-N",
                dir.display()
            )
        };
        // A failed run (exit 1), as `train --resume` on it says in the same words.
        return Err(Error::WouldDivergeAgain(format!(
            "{}{finished}",
            diverged_seeds_text(&what, "", &agg.planned, dir)
        )));
    }
    if !agg.missing.is_empty() {
        let running = list(&|s| s == SeedState::Running);
        let what = if running.is_empty() {
            format!("run `metarl train --resume {}`", dir.display())
        } else {
            format!(
                "seed(s) {running} are training now; the others continue with `metarl train \
                 --resume {}`",
                dir.display()
            )
        };
        return Err(Error::Usage(format!(
            "{}: seed(s) {} of this multi-seed run have not finished; {what}. --aggregate \
             evaluates the finished ones and names the others",
            dir.display(),
            list(&|_| true),
        )));
    }
    Ok(Some((agg.config, agg.runs)))
}

/// Where one planned seed of a multi-seed run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedState {
    Finished,
    /// No checkpoint, and no process on it.
    NotStarted,
    /// A process holds the seed's lock (`seed-N/.lock`).
    Running,
    /// A checkpoint and no process on it: stopped by a signal, killed or failed;
    /// `train --resume` continues it.
    Interrupted,
    /// Its last session diverged: resuming would repeat it.
    Diverged,
}

impl SeedState {
    pub fn as_str(self) -> &'static str {
        match self {
            SeedState::Finished => "finished",
            SeedState::NotStarted => "not_started",
            SeedState::Running => "running",
            SeedState::Interrupted => "interrupted",
            SeedState::Diverged => "diverged",
        }
    }
}

/// One planned seed's state, with what tells it apart.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SeedStatus {
    pub seed: u64,
    pub state: SeedState,
    /// Updates in its checkpoint, when it has one and has not finished.
    pub updates: Option<usize>,
    /// Who trains it, when running (pid, host, command).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub holder: Option<String>,
}

impl SeedStatus {
    /// `seed 3 (interrupted after update 12)`, `seed 4 (running: metarl process …)`.
    pub fn describe(&self) -> String {
        format!("seed {} ({})", self.seed, self.detail())
    }

    /// What [`SeedStatus::describe`] says in brackets: `not started`, `interrupted after
    /// update 12`, …
    pub fn detail(&self) -> String {
        match (self.state, &self.holder, self.updates) {
            // The holder's command line is in its lock file; the process and host suffice.
            (SeedState::Running, Some(h), _) => {
                format!("running: {}", h.split(" (`").next().unwrap_or(h))
            }
            (SeedState::NotStarted, ..) => "not started".into(),
            (SeedState::Diverged, _, None) => "diverged before its first checkpoint".into(),
            (state, _, Some(u)) => format!("{} after update {u}", state.as_str()),
            (state, ..) => state.as_str().into(),
        }
    }
}

/// Seeds in the same state named once, as `seeds 10..100 (not started)` (a list of 90 was
/// unreadable), in the order their states first appear.
pub fn describe_statuses(statuses: &[SeedStatus]) -> String {
    let mut groups: Vec<(String, Vec<u64>)> = Vec::new();
    for s in statuses {
        let detail = s.detail();
        match groups.iter_mut().find(|g| g.0 == detail) {
            Some(g) => g.1.push(s.seed),
            None => groups.push((detail, vec![s.seed])),
        }
    }
    groups
        .iter()
        .map(|(detail, seeds)| match seeds.as_slice() {
            [one] => format!("seed {one} ({detail})"),
            _ => format!("seeds {} ({detail})", seeds_text(seeds)),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The state of every seed of `plan` in `dir`, in the plan's order. Reads only (a seed's lock
/// is looked at, never taken), so it works on a read-only run and beside running shards.
pub fn seed_statuses(plan: &SeedsPlan, dir: &Path) -> Result<Vec<SeedStatus>> {
    plan.seeds
        .iter()
        .map(|&seed| seed_status(&plan.seed_dir(dir, seed), seed))
        .collect()
}

fn seed_status(dir: &Path, seed: u64) -> Result<SeedStatus> {
    let run = run_state(dir)?;
    let holder = match run {
        RunState::Finished => None,
        _ => DirLock::holder(dir)?,
    };
    let updates = match run {
        RunState::Checkpointed | RunState::Diverged => {
            Checkpoint::load(dir)?.state.map(|s| s.updates)
        }
        _ => None,
    };
    let state = match (run, &holder) {
        (RunState::Finished, _) => SeedState::Finished,
        (_, Some(_)) => SeedState::Running,
        (RunState::Diverged | RunState::DivergedBeforeCheckpoint, None) => SeedState::Diverged,
        (RunState::Checkpointed, None) => SeedState::Interrupted,
        (RunState::NotStarted, None) => SeedState::NotStarted,
    };
    Ok(SeedStatus {
        seed,
        state,
        updates,
        holder,
    })
}

/// What a multi-seed run holds now: its finished seeds, loaded, and the others with why.
pub struct Aggregate {
    pub config: Config,
    /// Every seed of the plan, in its order.
    pub planned: Vec<u64>,
    /// The finished seeds, in the plan's order.
    pub runs: Vec<SeedRun>,
    /// The seeds that have not finished, in the plan's order.
    pub missing: Vec<SeedStatus>,
}

/// The multi-seed run in `dir` as it stands — which planned seeds are complete (loaded for
/// evaluation, each checked against the plan) and which are missing and why — or `None` when
/// `dir` is a single run or no run. Works while shards still train.
pub fn aggregate(dir: &Path) -> Result<Option<Aggregate>> {
    if dir.join(names::MODEL).exists() {
        return Ok(None);
    }
    let plan = match SeedsPlan::load(dir)? {
        Some(p) => p,
        None if dir.join(names::SEEDS_CSV).exists() => legacy_plan(dir)?,
        None => return Ok(None),
    };
    let mut runs = Vec::new();
    let mut missing = Vec::new();
    for status in seed_statuses(&plan, dir)? {
        if status.state != SeedState::Finished {
            missing.push(status);
            continue;
        }
        let seed = status.seed;
        let sdir = plan.seed_dir(dir, seed);
        let ck = check_matches_plan(&plan, &sdir, seed)?;
        let agent = ck.agent().map_err(|message| Error::Checkpoint {
            path: sdir.join(names::MODEL),
            message,
        })?;
        runs.push(SeedRun {
            seed,
            dir: sdir,
            ck,
            agent,
        });
    }
    Ok(Some(Aggregate {
        config: plan.config,
        planned: plan.seeds,
        runs,
        missing,
    }))
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_in_the_same_state_are_named_once() {
        let st = |seed, state| SeedStatus {
            seed,
            state,
            updates: None,
            holder: None,
        };
        let mut all: Vec<SeedStatus> = (10..100).map(|s| st(s, SeedState::NotStarted)).collect();
        all.insert(0, st(3, SeedState::Diverged));
        all.push(st(100, SeedState::Diverged));
        assert_eq!(
            describe_statuses(&all),
            "seeds 3,100 (diverged before its first checkpoint), seeds 10..100 (not started)"
        );
        assert_eq!(
            describe_statuses(&all[..2]),
            "seed 3 (diverged before its first checkpoint), seed 10 (not started)"
        );
    }
}
