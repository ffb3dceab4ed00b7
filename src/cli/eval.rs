//! `metarl eval` and `metarl ablate`: the pipelines are [`crate::run::evaluate`]'s.

use super::{eval_options, Terminal};
use crate::cli::args::{AblateArgs, EvalArgs};
use crate::error::Result;
use crate::run::evaluate::{self, AblateRequest, EvalRequest};

pub fn eval(args: EvalArgs) -> Result<()> {
    let request = EvalRequest {
        run: eval_options(&args.run),
        train: args.train,
        unseen: args.unseen,
        variants: args.variants,
        sweep: args.sweep,
        sweep_masspole: args.sweep_masspole,
        sweep_length: args.sweep_length,
        sweep_fixed: args.sweep_fixed,
        aggregate: args.aggregate,
    };
    evaluate::eval(&request, &Terminal::new(args.run.quiet))
}

pub fn ablate(args: AblateArgs) -> Result<()> {
    let request = AblateRequest {
        run: eval_options(&args.run),
        train: args.train,
        unseen: args.unseen,
        aggregate: args.aggregate,
    };
    evaluate::ablate(&request, &Terminal::new(args.run.quiet))
}
