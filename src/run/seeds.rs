//! Multi-seed runs: `DIR/seeds.json` (the plan: config and seeds, written before any seed
//! trains), one run per seed in `DIR/seed-N/`, and `DIR/seeds.csv` once all have finished.
//! The same function starts and resumes one: each seed is finished, resumed from its
//! checkpoint or started, so an interrupted run continues where it stopped.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{
    check_no_foreign_outputs, clear_outputs, names, remove_stray_temps, write_atomic, DirLock,
};
use crate::run::single::{resume_in, run_state, train_in, RunState};
use crate::run::{Checkpoint, Control, Outcome, RunInfo};
use crate::train::Trainer;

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
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(Error::io(&path, e)),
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
    let next = AtomicUsize::new(0);
    // After a seed fails (not an interrupt) no new seed starts: its error is what to fix.
    let failed = AtomicBool::new(false);
    let results: Mutex<Vec<Option<Result<Outcome>>>> =
        Mutex::new((0..plan.seeds.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, plan.seeds.len().max(1)) {
            scope.spawn(|| loop {
                if stop.load(Ordering::SeqCst) || failed.load(Ordering::SeqCst) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(&seed) = plan.seeds.get(i) else {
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
    for (&seed, r) in plan.seeds.iter().zip(results) {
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
    if done.len() < plan.seeds.len() {
        interrupted = true;
    }
    if interrupted {
        return Err(Error::Interrupted {
            resume: dir.to_path_buf(),
        });
    }
    Ok(done)
}

/// Finish, resume or start one seed.
fn bring_to_end(plan: &SeedsPlan, dir: &Path, seed: u64, stop: &AtomicBool) -> Result<Outcome> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let _lock = DirLock::acquire(dir)?;
    let mut control = Control {
        stop,
        progress: &mut |_, _| {},
    };
    match run_state(dir)? {
        RunState::NotStarted => {
            check_no_foreign_outputs(dir)?;
            // Whatever a failed start of ours left goes.
            clear_outputs(dir)?;
            let trainer = Trainer::new(plan.config.clone(), seed);
            train_in(trainer, dir, RunInfo::default(), &mut control)
        }
        state => {
            check_matches_plan(plan, dir, seed)?;
            if state == RunState::Checkpointed {
                remove_stray_temps(dir)?;
            }
            resume_in(dir, &mut control)
        }
    }
}

/// A seed directory trained with another config or seed than the plan's is refused.
fn check_matches_plan(plan: &SeedsPlan, dir: &Path, seed: u64) -> Result<Checkpoint> {
    let ck = Checkpoint::load(dir)?;
    let path = dir.join(names::MODEL);
    if ck.seed != seed {
        return Err(Error::Checkpoint {
            path,
            message: format!("holds seed {}, the directory says {seed}", ck.seed),
        });
    }
    if let Some(field) = first_difference(&plan.config, &ck.config) {
        return Err(Error::Checkpoint {
            path,
            message: format!(
                "trained with a different config than this multi-seed run (`{field}` differs); \
                 retrain with --force"
            ),
        });
    }
    Ok(ck)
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
    if dir.join(names::MODEL).exists() {
        return Ok(None);
    }
    let plan = match SeedsPlan::load(dir)? {
        Some(p) => p,
        None if dir.join(names::SEEDS_CSV).exists() => legacy_plan(dir)?,
        None => return Ok(None),
    };
    let mut runs = Vec::new();
    let mut unfinished = Vec::new();
    let mut diverged = Vec::new();
    for &seed in &plan.seeds {
        let sdir = plan.seed_dir(dir, seed);
        match run_state(&sdir)? {
            RunState::Finished => {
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
            RunState::Diverged => diverged.push(seed.to_string()),
            _ => unfinished.push(seed.to_string()),
        }
    }
    if !diverged.is_empty() {
        return Err(Error::Usage(format!(
            "{}: seed(s) {} diverged (their run.json says how); retrain this run with other \
             settings (--force), or evaluate a finished seed alone with --run {}/seed-N",
            dir.display(),
            diverged.join(", "),
            dir.display()
        )));
    }
    if !unfinished.is_empty() {
        return Err(Error::Usage(format!(
            "{}: seed(s) {} of this multi-seed run have not finished; run `metarl train --resume {}`",
            dir.display(),
            unfinished.join(", "),
            dir.display()
        )));
    }
    Ok(Some((plan.config, runs)))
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
