//! `metarl simulate`: read the actions (inline or `@FILE`), step the environment in the
//! library ([`crate::env::simulate`]), print every step as one JSON object.

use super::print;
use crate::cli::args::SimulateArgs;
use crate::error::{Error, Result};

pub fn simulate(args: SimulateArgs) -> Result<()> {
    let actions = match args.actions.strip_prefix('@') {
        Some(path) => std::fs::read_to_string(path)
            .map_err(|e| Error::Usage(format!("--actions @{path}: cannot read it: {e}")))?,
        None => args.actions,
    };
    let simulation = crate::env::simulate(&args.env, &args.params, &args.state, &actions)?;
    let text = serde_json::to_string(&simulation)
        .map_err(|e| Error::Internal(format!("simulation to JSON: {e}")))?;
    print(&format!("{text}\n"))
}
