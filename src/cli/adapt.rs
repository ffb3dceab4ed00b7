//! `metarl adapt shots|probe-steps|episodes`: the pipeline is [`crate::run::evaluate::adapt`]'s.

use super::{eval_options, Terminal};
use crate::cli::args::{AdaptArgs, AdaptAxis, PosteriorArg};
use crate::error::Result;
use crate::eval::{CurveAxis, Posterior};
use crate::run::evaluate::adapt::{self, AdaptRequest};

pub fn adapt(args: AdaptArgs) -> Result<()> {
    let request = AdaptRequest {
        axis: match args.axis {
            AdaptAxis::Shots => CurveAxis::Shots,
            AdaptAxis::ProbeSteps => CurveAxis::ProbeSteps,
            AdaptAxis::Episodes => CurveAxis::Episodes,
        },
        values: args.values,
        run: eval_options(&args.run),
        train: args.train,
        unseen: args.unseen,
        posterior: match args.posterior {
            PosteriorArg::Mean => Posterior::Mean,
            PosteriorArg::Sample => Posterior::Sample,
        },
    };
    adapt::adapt(&request, &Terminal::new(args.run.quiet))
}
