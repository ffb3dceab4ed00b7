//! The `metarl` binary: parse, run, print the error, exit (0 ok, 1 failed run, 2 bad input).

use clap::Parser;

fn main() {
    let cli = metarl::cli::Cli::parse();
    if let Err(err) = metarl::cli::run(cli) {
        eprintln!("metarl: error: {err}");
        std::process::exit(err.exit_code());
    }
}
