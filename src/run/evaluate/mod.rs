//! `eval`, `ablate` and `adapt` of a run directory, as pipelines: load the run (single or multi-seed,
//! or `--aggregate` of one still training), evaluate, show the results, write them. [`single`]
//! is a single run's, [`seeds`] a multi-seed run's (every seed evaluated the same way, then
//! summarised over seeds), [`adapt`] its adaptation curves; [`destination`] is where outputs go. The settings of an evaluation
//! come from [`EvalOptions`] (the flags every evaluation command shares) and the checkpoint.
//!
//! Results are shown first, then written: each evaluation kind to its own files
//! (`eval-train-unseen.csv`, `ablation-unseen.svg`, `sweep.csv`, …) in the run directory, in
//! `--out DIR`, or nowhere (`--no-write`, or `--json` without `--out`).

pub mod adapt;
pub mod destination;
pub mod seeds;
pub mod single;

use std::path::{Path, PathBuf};

pub use destination::{destination, destination_within, write_failed, Destination};
pub use single::{
    ablate, eval, parse_range, sweep_figure, write_sweep, AblateRequest, EvalRequest,
};

use super::observe::{Observer, Stoppable};
use super::Checkpoint;
use crate::agent::{ActionMode, Agent};
use crate::config::{ContextKind, Method};
use crate::error::{Error, Result};
use crate::eval::EvalSettings;
use crate::fsio::names;
use crate::run::info::RunInfo;

/// The options every evaluation of a run shares (`metarl eval`, `ablate`, `adapt`).
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    /// The run (default: runs/latest).
    pub run: Option<PathBuf>,
    /// Trials per variant (default: the run's `eval.trials`).
    pub trials: Option<usize>,
    /// Eval seed (default: the training seed).
    pub seed: Option<u64>,
    /// Sampled actions instead of greedy ones.
    pub sample: bool,
    /// Probes the context is built from (1: one).
    pub shots: usize,
    /// Re-encode every K steps (default: the run's `agent.reencode_every`).
    pub reencode_every: Option<usize>,
    /// Show JSON instead of tables (and write nothing without `out`).
    pub json: bool,
    /// Write into this directory instead of the run's.
    pub out: Option<PathBuf>,
    /// Write nothing.
    pub no_write: bool,
    /// Show no tables (JSON is still shown).
    pub quiet: bool,
}

/// Trials, seed, action mode, probe policy, shots and re-encoding of one evaluation of `ck`.
pub fn settings(args: &EvalOptions, ck: &Checkpoint, obs: &dyn Observer) -> Result<EvalSettings> {
    let trials = args.trials.unwrap_or(ck.config.eval.trials);
    if trials == 0 || trials > crate::config::MAX_TRIALS {
        return Err(Error::Usage(format!(
            "--trials {trials}: must be between 1 and {}",
            crate::config::MAX_TRIALS
        )));
    }
    if !(1..=64).contains(&args.shots) {
        return Err(Error::Usage(format!(
            "--shots {}: must be between 1 and 64",
            args.shots
        )));
    }
    let reencode_every = args
        .reencode_every
        .unwrap_or(ck.config.agent.reencode_every);
    let context = ck.config.agent.context;
    if reencode_every > 0 && ck.config.agent.method == Method::Rl2 {
        return Err(Error::Usage(format!(
            "--reencode-every {reencode_every}: RL² has no encoder to re-encode with (its GRU \
             state already reads every step); pass --reencode-every 0"
        )));
    }
    if reencode_every > 0 && context != ContextKind::Learned {
        return Err(Error::Usage(format!(
            "--reencode-every {reencode_every}: only a learned context is re-encoded, and the \
             run's agent.context is \"{}\"; pass --reencode-every 0",
            context.as_str()
        )));
    }
    if ck.config.agent.method == Method::Maml && (args.shots > 1 || reencode_every > 0) {
        return Err(Error::Usage(
            "--shots and --reencode-every build a context from probes, and a MAML run \
             (agent.method \"maml\") has neither: it adapts by gradient steps"
                .into(),
        ));
    }
    probe_budget(trials, args.shots, ck.config.agent.probe_steps)?;
    Ok(EvalSettings {
        shots: args.shots,
        reencode_every,
        trials,
        seed: args.seed.unwrap_or(ck.seed),
        mode: if args.sample {
            ActionMode::Sample
        } else {
            ActionMode::Greedy
        },
        probe_policy: ck.config.agent.probe_policy,
        stop: Some(obs.stop(Stoppable::Evaluation)),
    })
}

/// Most probe transitions one variant's trials may hold at once (trials × shots × probe
/// steps): the joined probes and the encoder's per-transition caches grow with it (≈ 1.3 kB a
/// transition for a set encoder of width 64), so the cap keeps an evaluation within ~1.5 GB.
pub const MAX_PROBE_TRANSITIONS: usize = 1_000_000;

/// Refuse an evaluation whose probes would not fit in memory.
pub fn probe_budget(trials: usize, shots: usize, probe_steps: usize) -> Result<()> {
    let n = trials.saturating_mul(shots).saturating_mul(probe_steps);
    if n > MAX_PROBE_TRANSITIONS {
        return Err(Error::Usage(format!(
            "{trials} trials × {shots} shots × {probe_steps} probe steps = {n} probe transitions \
             per variant, more than {MAX_PROBE_TRANSITIONS}: lower --trials or the number of shots"
        )));
    }
    Ok(())
}

/// How an evaluation's output names tell it apart: its shots and re-encoding.
pub fn tag(s: &EvalSettings) -> names::Tag {
    names::Tag {
        shots: s.shots,
        reencode_every: s.reencode_every,
    }
}

/// The splits `variants` come from, for output names: what was evaluated, not what was asked.
pub fn splits_of(variants: &[crate::config::ResolvedVariant]) -> Vec<&'static str> {
    names::SPLITS
        .iter()
        .copied()
        .filter(|s| variants.iter().any(|v| v.split.as_str() == *s))
        .collect()
}

/// `--train`/`--unseen` select; with neither, both.
pub fn splits(train: bool, unseen: bool) -> (bool, bool) {
    if train || unseen {
        (train, unseen)
    } else {
        (true, true)
    }
}

/// [`Error::Interrupted`] if a stop was asked for: checked once more before an evaluation
/// shows and writes its results, so that a stop after its last batch writes nothing either.
pub fn check_stop(obs: &dyn Observer) -> Result<()> {
    if obs
        .stop(Stoppable::Evaluation)
        .load(std::sync::atomic::Ordering::SeqCst)
    {
        return Err(Error::Interrupted { resume: None });
    }
    Ok(())
}

/// The run `--run DIR` (or runs/latest) names: a study or `study --vary` directory stands for
/// one of its modes, which a notice names.
pub fn resolve_run(run: Option<&Path>, obs: &dyn Observer) -> Result<PathBuf> {
    let dir = crate::fsio::resolve_run(run)?;
    match crate::run::study::mode_of(&dir)? {
        Some((mode, notice)) => {
            obs.notice(&notice);
            Ok(mode)
        }
        None => Ok(dir),
    }
}

/// A loaded single run.
pub struct LoadedRun {
    pub ck: Checkpoint,
    pub agent: Agent,
}

/// Load the run in `dir`; one that has not finished training is evaluated with a warning.
pub fn load_run(dir: &Path, obs: &dyn Observer) -> Result<LoadedRun> {
    let ck = Checkpoint::load(dir)?;
    let agent = ck.agent().map_err(|message| Error::Checkpoint {
        path: dir.join(names::MODEL),
        message,
    })?;
    if ck.summary.is_none() {
        let updates = ck.state.as_ref().map_or(0, |s| s.updates);
        let how = RunInfo::load(dir)
            .and_then(|i| {
                i.sessions
                    .last()
                    .map(|s| format!("{:?}", s.status).to_lowercase())
            })
            .unwrap_or_else(|| "unknown".into());
        // A run being trained right now needs no resume, and says who trains it.
        let next = match crate::fsio::DirLock::holder(dir) {
            Ok(Some(holder)) => format!("It is in use now by {holder}"),
            _ => format!("`metarl train --resume {}` continues it", dir.display()),
        };
        obs.warn(&format!(
            "{} has not finished training (last session: {how}); evaluating its checkpoint \
             after update {updates}. {next}",
            dir.display(),
        ));
    }
    Ok(LoadedRun { ck, agent })
}

/// "wrote A, B" after the results, unless `quiet`.
pub fn report_written(paths: &[PathBuf], quiet: bool, obs: &dyn Observer) -> Result<()> {
    if quiet {
        return Ok(());
    }
    let list: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    obs.print(&format!("\nwrote {}\n", list.join(", ")))
}
