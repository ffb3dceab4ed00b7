//! `metarl train`: the pipeline is [`crate::run::training`]'s.

use super::Terminal;
use crate::cli::args::TrainArgs;
use crate::error::Result;
use crate::run::training::{self, TrainRequest};

pub fn train(args: TrainArgs) -> Result<()> {
    let request = TrainRequest {
        config: args.config,
        overrides: args.overrides,
        seed: args.seed,
        seeds: args.seeds,
        shard: args.shard,
        threads: args.threads,
        out: args.out,
        force: args.force,
        resume: args.resume,
        quiet: args.quiet,
    };
    training::train(&request, &Terminal::new(request.quiet))
}
