//! Two directories compared: each opened, a run evaluated or a study read, then the two sides
//! compared.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use super::compute::compare;
use super::schema::Report;
use super::side::{evaluate_runs, open, study_side, Opened, Side};
use crate::error::{Error, Result};
use crate::stats::rliable::Bootstrap;

/// What `compare` is asked beyond the two directories.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Trials per variant and seed of a run's evaluation [default: a study's on the other side,
    /// else the run's `eval.trials`].
    pub trials: Option<usize>,
    pub bootstrap: Bootstrap,
    /// Checked during a run's evaluation (the CLI's signal flag).
    pub stop: Option<&'static AtomicBool>,
}

/// Evaluate (a run) or read (a study) both sides, then compare them.
pub fn compare_dirs(a: &Path, b: &Path, options: &Options) -> Result<Report> {
    let (oa, ob) = (open("A", a)?, open("B", b)?);
    let side = |o: &Opened, other: &Opened| -> Result<Side> {
        match o {
            Opened::Study { dir, plan, study } => study_side(dir, plan, study),
            Opened::Runs {
                dir,
                kind,
                config,
                seeds,
            } => {
                let trials = options
                    .trials
                    .or(other.study_trials())
                    .unwrap_or(config.eval.trials);
                if trials == 0 || trials > crate::config::MAX_TRIALS {
                    return Err(Error::Usage(format!(
                        "--trials {trials}: must be between 1 and {}",
                        crate::config::MAX_TRIALS
                    )));
                }
                evaluate_runs(dir, *kind, config, seeds, trials, options.stop)
            }
        }
    };
    // Both checked before either is evaluated.
    pair_modes(&oa, &ob)?;
    let (sa, sb) = (side(&oa, &ob)?, side(&ob, &oa)?);
    compare(&sa, &sb, options.bootstrap)
}

/// A study and a run: refused when the study has no mode of the run's `agent.context`.
fn pair_modes(a: &Opened, b: &Opened) -> Result<()> {
    let (study, run, which) = match (a, b) {
        (Opened::Study { study, .. }, Opened::Runs { config, .. }) => (study, config, "B"),
        (Opened::Runs { config, .. }, Opened::Study { study, .. }) => (study, config, "A"),
        _ => return Ok(()),
    };
    let mode = run.agent.context.as_str();
    if study.modes.iter().any(|m| m.mode == mode) {
        return Ok(());
    }
    let modes: Vec<&str> = study.modes.iter().map(|m| m.mode.as_str()).collect();
    Err(Error::Usage(format!(
        "{which} is a run of agent.context {mode}, and the study on the other side has no mode \
         {mode} (its modes: {}): a run is compared with the study's mode of its own context; \
         pass that mode's directory (STUDY/<mode>) to compare with another",
        modes.join(", ")
    )))
}
