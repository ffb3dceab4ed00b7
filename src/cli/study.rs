//! `metarl study`: the pipeline is [`crate::run::study::study`].

use super::Terminal;
use crate::cli::args::StudyArgs;
use crate::error::Result;
use crate::run::study::{self, StudyRequest};

pub fn study(args: StudyArgs) -> Result<()> {
    let request = StudyRequest {
        config: args.config,
        seeds: args.seeds,
        shard: args.shard,
        aggregate: args.aggregate,
        out: args.out,
        contexts: args.contexts,
        threads: args.threads,
        trials: args.trials,
        overrides: args.overrides,
        force: args.force,
        quiet: args.quiet,
        json: args.json,
        vary: args.vary,
    };
    // Progress, tables and notices follow --quiet, and --json's stdout is the JSON alone.
    let quiet = request.quiet || request.json;
    study::study(&request, &Terminal::new(quiet))
}
