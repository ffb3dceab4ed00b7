//! The command line: [`args`] defines it, one module per command runs it, and `main.rs` only
//! calls [`run`] and turns its error into an exit code. Everything a command computes comes
//! from the library; this layer parses, prints and draws progress.

pub mod args;
mod eval;
mod seeds;
mod train;

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use args::{Cli, Command};

use crate::error::{Error, Result};

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train(a) => train::train(a),
        Command::Eval(a) => eval::eval(a),
        Command::Ablate(a) => eval::ablate(a),
    }
}

/// Write to stdout; a closed pipe (`metarl eval | head`) ends quietly.
fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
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

/// Set by SIGINT/SIGTERM: training checkpoints after its current update and stops.
static STOP: AtomicBool = AtomicBool::new(false);

/// Install the handler once: the first signal asks training to stop cleanly, a second one
/// exits at once (the next `--resume` removes any half-written temporary file).
fn stop_flag() -> &'static AtomicBool {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        let _ = ctrlc::set_handler(|| {
            if STOP.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nmetarl: stopping after the current update (again to quit at once)");
        });
    });
    &STOP
}
