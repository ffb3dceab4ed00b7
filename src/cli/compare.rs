//! `metarl compare A B`: parse, compare in the library ([`crate::report::compare`]), print.

use super::args::CompareArgs;
use super::{check_stop, evaluation_stop_flag, print};
use crate::error::{Error, Result};
use crate::report::compare::{compare_dirs, render, Options};
use crate::stats::rliable::Bootstrap;

pub fn compare(args: CompareArgs) -> Result<()> {
    let options = Options {
        trials: args.trials,
        bootstrap: Bootstrap::default(),
        stop: Some(evaluation_stop_flag()),
    };
    let report = compare_dirs(&args.a, &args.b, &options)?;
    check_stop()?;
    if args.json {
        let json = serde_json::to_string_pretty(&report)
            .map_err(|e| Error::Internal(format!("compare --json: {e}")))?;
        print(&format!("{json}\n"))
    } else {
        print(&render(&report))
    }
}
