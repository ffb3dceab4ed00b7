//! The command line: [`args`] defines it, one module per command runs it, and `main.rs` only
//! calls [`run`] and turns its error into an exit code. Everything a command computes comes
//! from the library; this layer parses, prints and draws progress.

mod adapt;
pub mod args;
mod compare;
mod completions;
mod config;
mod eval;
mod runs;
mod seeds;
mod simulate;
mod study;
mod train;
mod vary;

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use args::{Cli, Command};

use crate::agent::ActionMode;
use crate::cli::args::RunArgs;
use crate::config::ContextKind;
use crate::error::{Error, Result};
use crate::eval::EvalSettings;
use crate::fsio::{DirLock, OutDir};
use crate::run::Checkpoint;

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    // A bad METARL_SIMD is bad input before any work (the kernels would run the best level).
    crate::nn::simd::init().map_err(Error::Usage)?;
    match cli.command {
        Command::Train(a) => train::train(a),
        Command::Eval(a) => eval::eval(a),
        Command::Ablate(a) => eval::ablate(a),
        Command::Adapt(a) => adapt::adapt(a),
        Command::Runs(a) => runs::runs(a),
        Command::Completions(a) => completions::completions(a),
        Command::Man(a) => completions::man(a),
        Command::Study(a) => study::study(a),
        Command::Compare(a) => compare::compare(a),
        Command::Simulate(a) => simulate::simulate(a),
        Command::Config(a) => config::config(a),
    }
}

/// Write to stdout; a closed pipe (`metarl eval | head`) ends the command quietly (the binary
/// exits 0 on [`Error::BrokenPipe`]), with destructors run (locks released).
fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(Error::BrokenPipe),
        Err(e) => Err(Error::io("<stdout>", e)),
    }
}

/// The run `--run DIR` (or runs/latest) names: a study or `study --vary` directory stands for
/// one of its modes, which a notice on stderr names.
fn resolve_run(run: Option<&Path>) -> Result<PathBuf> {
    let dir = crate::fsio::resolve_run(run)?;
    match crate::run::study::mode_of(&dir)? {
        Some((mode, notice)) => {
            eprintln!("metarl: {notice}");
            Ok(mode)
        }
        None => Ok(dir),
    }
}

/// A warning on stderr; never fails the command.
fn warn(text: &str) {
    eprintln!("metarl: warning: {text}");
}

fn progress_bar(len: u64, quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar
}

/// Set (by the binary's SIGINT/SIGTERM handler) to make training checkpoint after its current
/// update and stop, or an evaluation stop at its trials' next step.
pub static STOP: AtomicBool = AtomicBool::new(false);

/// Whether what runs now is a training, whose first signal is answered at once by a notice
/// (its update may take a while); an evaluation stops within a batch of trials and its error
/// says so.
static TRAINING: AtomicBool = AtomicBool::new(false);

/// The stop flag for training.
fn stop_flag() -> &'static AtomicBool {
    TRAINING.store(true, Ordering::SeqCst);
    &STOP
}

/// The stop flag for an evaluation (see [`EvalSettings::stop`]).
fn evaluation_stop_flag() -> &'static AtomicBool {
    TRAINING.store(false, Ordering::SeqCst);
    &STOP
}

/// For the binary's signal handler: the first signal asks a training or an evaluation to stop
/// cleanly (returns `false`), a second one asks to quit at once (returns `true`; the next
/// `--resume` removes any half-written temporary file).
pub fn request_stop() -> bool {
    let again = STOP.swap(true, Ordering::SeqCst);
    if !again && TRAINING.load(Ordering::SeqCst) {
        eprintln!(
            "\nmetarl: stopping after the current update (interrupt again, e.g. Ctrl-C, to quit at once)"
        );
    }
    again
}

/// [`Error::Interrupted`] if a stop was asked for: checked once more before an evaluation
/// prints and writes its results, so that a stop after its last batch writes nothing either.
fn check_stop() -> Result<()> {
    if STOP.load(Ordering::SeqCst) {
        return Err(Error::Interrupted { resume: None });
    }
    Ok(())
}

/// Trials, seed, action mode, probe policy, shots and re-encoding of one evaluation of `ck`.
fn settings(args: &RunArgs, ck: &Checkpoint) -> Result<EvalSettings> {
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
    if reencode_every > 0 && ck.config.agent.method == crate::config::Method::Rl2 {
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
    if ck.config.agent.method == crate::config::Method::Maml
        && (args.shots > 1 || reencode_every > 0)
    {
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
        stop: Some(evaluation_stop_flag()),
    })
}

/// Most probe transitions one variant's trials may hold at once (trials × shots × probe
/// steps): the joined probes and the encoder's per-transition caches grow with it (≈ 1.3 kB a
/// transition for a set encoder of width 64), so the cap keeps an evaluation within ~1.5 GB.
pub(super) const MAX_PROBE_TRANSITIONS: usize = 1_000_000;

/// Refuse an evaluation whose probes would not fit in memory.
pub(super) fn probe_budget(trials: usize, shots: usize, probe_steps: usize) -> Result<()> {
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
fn tag(s: &EvalSettings) -> crate::fsio::names::Tag {
    crate::fsio::names::Tag {
        shots: s.shots,
        reencode_every: s.reencode_every,
    }
}

/// The splits `variants` come from, for output names: what was evaluated, not what was asked.
fn splits_of(variants: &[crate::config::ResolvedVariant]) -> Vec<&'static str> {
    crate::fsio::names::SPLITS
        .iter()
        .copied()
        .filter(|s| variants.iter().any(|v| v.split.as_str() == *s))
        .collect()
}

/// `--train`/`--unseen` select; with neither, both.
fn splits(train: bool, unseen: bool) -> (bool, bool) {
    if train || unseen {
        (train, unseen)
    } else {
        (true, true)
    }
}

/// Where outputs go: `--out DIR`, else the run directory; nowhere with `--no-write`, or with
/// `--json` and no `--out`.
fn destination(args: &RunArgs, run_dir: &Path) -> Result<Option<Destination>> {
    destination_within(args, run_dir, std::time::Duration::ZERO)
}

/// [`destination`], waiting up to `wait` for the directory's lock (shards hold it briefly).
fn destination_within(
    args: &RunArgs,
    run_dir: &Path,
    wait: std::time::Duration,
) -> Result<Option<Destination>> {
    if args.no_write {
        return Ok(None);
    }
    let (dir, out) = match &args.out {
        Some(out) => {
            refuse_another_run(out, run_dir)?;
            (out.clone(), Some(OutDir::prepare(out)?))
        }
        None if args.json => return Ok(None),
        None => (run_dir.to_path_buf(), None),
    };
    // Not while another process writes there (a run still training, say).
    let lock = DirLock::acquire_within(&dir, wait).map_err(|e| {
        if let Some(out) = &out {
            out.discard_if_created();
        }
        match e {
            Error::Locked { dir, holder, .. } => Error::Busy(format!(
                "{} is being written by {holder}; evaluate it meanwhile with --out DIR or \
                 --no-write",
                dir.display()
            )),
            e => e,
        }
    })?;
    Ok(Some(Destination {
        dir,
        lock: Some(lock),
        out,
    }))
}

/// `--out` into another run's directory would replace that run's own evaluations with this
/// one's, and `metarl runs` would then report them as that run's.
fn refuse_another_run(out: &Path, run_dir: &Path) -> Result<()> {
    use crate::fsio::names;
    let Some(marker) = [names::MODEL, names::SEEDS_PLAN, names::STUDY_PLAN]
        .into_iter()
        .find(|m| out.join(m).is_file())
    else {
        return Ok(());
    };
    let same = match (out.canonicalize(), run_dir.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Ok(());
    }
    Err(Error::Usage(format!(
        "--out {}: holds another run ({marker}); this evaluation of {} would replace that run's \
         own files, and `metarl runs` would list them as its results: choose another directory",
        out.display(),
        run_dir.display()
    )))
}

/// Where an evaluation writes, held for the writing. Let go without anything written (an
/// interrupt, an error), an `--out` directory this process created is removed again.
struct Destination {
    dir: PathBuf,
    lock: Option<DirLock>,
    out: Option<OutDir>,
}

impl Drop for Destination {
    fn drop(&mut self) {
        // The lock file first: the directory is removed only if nothing else is in it.
        drop(self.lock.take());
        if let Some(out) = &self.out {
            out.discard_if_created();
        }
    }
}

impl std::ops::Deref for Destination {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.dir
    }
}

/// A failed write names the way out: another directory or none.
fn write_failed(e: Error) -> Error {
    match e {
        Error::Io { path, source } => Error::Io {
            path,
            source: std::io::Error::new(
                source.kind(),
                format!("{source} (the results above are complete; pass --out DIR to write them elsewhere or --no-write)"),
            ),
        },
        e => e,
    }
}

fn report_written(paths: &[PathBuf], quiet: bool) -> Result<()> {
    if quiet {
        return Ok(());
    }
    let list: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    print(&format!("\nwrote {}\n", list.join(", ")))
}
