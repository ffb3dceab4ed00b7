//! Multi-seed runs: `DIR/seeds.json` (the plan: config and seeds, written before any seed
//! trains), one run per seed in `DIR/seed-N/`, and `DIR/seeds.csv` once all have finished.
//! The same function starts and resumes one: each seed is finished, resumed from its
//! checkpoint or started, so an interrupted run continues where it stopped.
//!
//! A run can also be trained in [`Shard`]s — separate processes, on one machine or several
//! sharing a filesystem, each training its slice of the plan into the same directory
//! ([`join_shard`], [`train_some_seeds`], [`leave_shard`]): each seed is guarded by its own
//! lock (`seed-N/.lock`), the directory's lock is held only while its shared files (`seeds.json`,
//! `run.json`, `seeds.csv`) are updated. [`aggregate`] says which planned seeds are complete
//! and why the others are missing.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{
    check_no_foreign_outputs, clear_outputs, holds_run, hostname, names, process_alive,
    remove_stray_temps, write_atomic, DirLock, OutDir,
};
use crate::report::{write_seeds_csv, SeedRow};
use crate::run::info::utc_now;
use crate::run::single::{record_divergence, resume_in, run_state, train_in, RunState};
use crate::run::{Checkpoint, Control, Outcome, RunInfo, Status};
use crate::train::Trainer;

/// How long a shard waits for the directory's lock, which other shards hold only while they
/// update the shared files (an unsharded `train` holds it for its whole run).
pub const SHARED_FILES_WAIT: Duration = Duration::from_secs(60);

/// Bumped when the plan's layout changes.
pub const PLAN_VERSION: u32 = 1;

/// `seeds.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedsPlan {
    pub format_version: u32,
    pub config: Config,
    pub seeds: Vec<u64>,
}

impl SeedsPlan {
    pub fn new(config: Config, seeds: Vec<u64>) -> SeedsPlan {
        SeedsPlan {
            format_version: PLAN_VERSION,
            config,
            seeds,
        }
    }

    /// `DIR/seeds.json`, or `None` when `dir` is not a multi-seed run of this layout.
    pub fn load(dir: &Path) -> Result<Option<SeedsPlan>> {
        let path = dir.join(names::SEEDS_PLAN);
        let Some(text) = crate::fsio::read_if_present(&path)? else {
            return Ok(None);
        };
        let bad = |message: String| Error::Checkpoint {
            path: path.clone(),
            message,
        };
        let plan: SeedsPlan = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if plan.format_version != PLAN_VERSION {
            return Err(bad(format!(
                "format version {}, this metarl reads {PLAN_VERSION}",
                plan.format_version
            )));
        }
        plan.config
            .validate()
            .map_err(|e| bad(format!("stored config: {e}")))?;
        Ok(Some(plan))
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(names::SEEDS_PLAN);
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| Error::io(&path, std::io::Error::other(e.to_string())))?;
        write_atomic(&path, json.as_bytes())
    }

    pub fn seed_dir(&self, dir: &Path, seed: u64) -> PathBuf {
        dir.join(names::seed_dir(seed))
    }
}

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

/// `WHAT diverged WHEN (…/run.json says how); … resuming would repeat it: retrain …` — one
/// text for every place that names a multi-seed run's diverged seeds, whose retrain command
/// keeps the plan's seeds (without `--seeds`, `--force` would replace the run with one seed).
pub fn diverged_seeds_text(what: &str, when: &str, seeds: &[u64], run: &Path) -> String {
    let when = if when.is_empty() {
        String::new()
    } else {
        format!(" {when}")
    };
    format!(
        "{what} diverged{when} (its seed-N/run.json says how); training is deterministic, so \
         resuming would repeat it. Retrain the run with other settings: `metarl train --config \
         … --seeds {} --out {} --force`",
        seeds_text(seeds),
        run.display()
    )
}

/// A seed directory trained with another config or seed than the plan's is refused.
fn check_matches_plan(plan: &SeedsPlan, dir: &Path, seed: u64) -> Result<Checkpoint> {
    let ck = Checkpoint::load(dir)?;
    match seed_mismatch(plan, dir, seed, ck.seed, &ck.config) {
        Some(message) => Err(Error::Checkpoint {
            path: dir.join(names::MODEL),
            message,
        }),
        None => Ok(ck),
    }
}

/// How the checkpoint in the seed directory `sdir` (of planned seed `seed`), holding seed
/// `held` trained with `config`, departs from `plan`, with the commands that mend it; `None`
/// when it matches.
pub fn seed_mismatch(
    plan: &SeedsPlan,
    sdir: &Path,
    seed: u64,
    held: u64,
    config: &Config,
) -> Option<String> {
    let what = if held != seed {
        format!("holds seed {held}, the directory says {seed}")
    } else {
        let field = first_difference(&plan.config, config)?;
        format!("trained with a different config than this multi-seed run (`{field}` differs)")
    };
    let run = sdir.parent().unwrap_or(sdir);
    Some(format!(
        "{what}; to retrain seed {seed} with the run's config, move {} aside and run `metarl \
         train --resume {}`, or retrain the whole run: `metarl train --config … --seeds {} --out \
         {} --force`",
        sdir.display(),
        run.display(),
        seeds_text(&plan.seeds),
        run.display()
    ))
}

/// The first field path where two configs differ, or `None` when they are equal.
pub fn first_difference(a: &Config, b: &Config) -> Option<String> {
    let (a, b) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
    first_value_difference(&a, &b, "")
}

/// The first field path (below `path`) where two JSON values differ, or `None`.
pub fn first_value_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
) -> Option<String> {
    fn walk(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Option<String> {
        use serde_json::Value::{Array, Object};
        match (a, b) {
            (Object(x), Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                keys.into_iter().find_map(|k| {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(u, v, &p),
                        _ => Some(p),
                    }
                })
            }
            (Array(x), Array(y)) if x.len() == y.len() => x
                .iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (u, v))| walk(u, v, &format!("{path}[{i}]"))),
            _ if a == b => None,
            _ => Some(if path.is_empty() {
                ".".into()
            } else {
                path.into()
            }),
        }
    }
    walk(a, b, path)
}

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

/// The plan of a first-layout multi-seed run: seeds from `seeds.csv`, config from the first.
fn legacy_plan(dir: &Path) -> Result<SeedsPlan> {
    let path = dir.join(names::SEEDS_CSV);
    let bad = |message: String| Error::Checkpoint {
        path: path.clone(),
        message,
    };
    let mut reader = csv::Reader::from_path(&path).map_err(|e| bad(e.to_string()))?;
    let col = reader
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .position(|h| h == "seed")
        .ok_or_else(|| bad("no `seed` column".into()))?;
    let mut seeds = Vec::new();
    for rec in reader.records() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let seed = rec
            .get(col)
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| bad("a `seed` value is not a whole number".into()))?;
        seeds.push(seed);
    }
    let first = seeds.first().ok_or_else(|| bad("lists no seeds".into()))?;
    let ck = Checkpoint::load(&dir.join(names::seed_dir(*first)))?;
    Ok(SeedsPlan::new(ck.config, seeds))
}

/// `0..10` for a consecutive range (end excluded, as `--seeds` reads it), else a list with
/// the consecutive runs of three or more as ranges: `0..3,7,9`.
pub fn seeds_text(seeds: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i;
        while j + 1 < seeds.len() && seeds[j + 1] == seeds[j] + 1 {
            j += 1;
        }
        if j - i >= 2 {
            parts.push(format!("{}..{}", seeds[i], seeds[j] + 1));
        } else {
            parts.extend(seeds[i..=j].iter().map(u64::to_string));
        }
        i = j + 1;
    }
    parts.join(",")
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

    #[test]
    fn seed_lists_read_compactly() {
        assert_eq!(seeds_text(&[3]), "3");
        assert_eq!(seeds_text(&(0..10).collect::<Vec<_>>()), "0..10");
        assert_eq!(seeds_text(&[1, 5, 9]), "1,5,9");
        assert_eq!(seeds_text(&[0, 1, 2, 7, 8]), "0..3,7,8");
        assert_eq!(seeds_text(&[]), "");
    }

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
