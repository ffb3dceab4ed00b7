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
mod simulate;
mod study;
mod train;

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use args::{Cli, Command};

use crate::cli::args::RunArgs;
use crate::error::{Error, Result};
use crate::run::evaluate::EvalOptions;
use crate::run::observe::{Observer, Progress, Stoppable};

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

/// The terminal as a pipeline's [`Observer`]: results on stdout, warnings and notices on
/// stderr, progress bars on stderr (none with `--quiet` or when stderr is not a terminal).
struct Terminal {
    quiet: bool,
}

impl Terminal {
    fn new(quiet: bool) -> Terminal {
        Terminal { quiet }
    }
}

struct Bar(ProgressBar);

impl Progress for Bar {
    fn inc(&self) {
        self.0.inc(1);
    }
    fn set(&self, pos: u64, message: String) {
        self.0.set_position(pos);
        self.0.set_message(message);
    }
    fn message(&self, message: String) {
        self.0.set_message(message);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl Observer for Terminal {
    fn print(&self, text: &str) -> Result<()> {
        print(text)
    }
    fn warn(&self, text: &str) {
        warn(text);
    }
    fn notice(&self, text: &str) {
        eprintln!("metarl: {text}");
    }
    fn progress(&self, len: u64, message: &str) -> Box<dyn Progress + '_> {
        let bar = progress_bar(len, self.quiet);
        if !message.is_empty() {
            bar.set_message(message.to_string());
        }
        Box::new(Bar(bar))
    }
    fn stop(&self, what: Stoppable) -> &'static AtomicBool {
        match what {
            Stoppable::Training => stop_flag(),
            Stoppable::Evaluation => evaluation_stop_flag(),
        }
    }
}

/// The options every evaluation command shares, for the library.
fn eval_options(args: &RunArgs) -> EvalOptions {
    EvalOptions {
        run: args.run.clone(),
        trials: args.trials,
        seed: args.seed,
        sample: args.sample,
        shots: args.shots,
        reencode_every: args.reencode_every,
        json: args.json,
        out: args.out.clone(),
        no_write: args.no_write,
        quiet: args.quiet,
    }
}
