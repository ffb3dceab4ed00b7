//! The `metarl` binary: parse, run, print the error, exit (0 ok, 1 failed run, 2 bad input,
//! 130 interrupted). SIGINT/SIGTERM ask a running training to checkpoint and stop, an
//! evaluation to stop at its trials' next step; a second signal quits at once.

use clap::Parser;

fn main() {
    let _ = ctrlc::set_handler(|| {
        if metarl::cli::request_stop() {
            std::process::exit(130);
        }
    });
    let cli = metarl::cli::Cli::parse();
    if let Err(err) = metarl::cli::run(cli) {
        let code = err.exit_code();
        if code != 0 {
            eprintln!("metarl: error: {err}");
        }
        std::process::exit(code);
    }
}
