//! A multi-seed run brought to the end by one process: every seed trained (or resumed) in
//! parallel, then `seeds.csv` and the training curve over seeds written and the table shown.

use std::path::Path;

use crate::error::{Error, Result};
use crate::fsio::{self, names};
use crate::report::{seeds_curve, seeds_table, write_seeds_csv, write_seeds_curve_csv, SeedRow};
use crate::run::info::RunInfo;
use crate::run::observe::{Observer, Stoppable};
use crate::run::seeds::{train_seeds, SeedsPlan};
use crate::run::Outcome;
use crate::train::UpdateRecord;

/// Bring every seed of `plan` to the end, then write and print the summary.
/// `latest`: record `out` in runs/latest (a study records itself instead).
pub fn run_seeds(
    plan: &SeedsPlan,
    out: &Path,
    threads: usize,
    quiet: bool,
    latest: bool,
    obs: &dyn Observer,
) -> Result<()> {
    let mut info = RunInfo::load(out).unwrap_or_default();
    info.close_lost_sessions();
    info.begin();
    info.save(out)?;
    let bar = obs.progress(plan.seeds.len() as u64, "seeds trained");
    let started = std::time::Instant::now();
    let result = train_seeds(plan, out, threads, obs.stop(Stoppable::Training), &|_| {
        bar.inc()
    });
    bar.finish();
    info.timings.wall_s += started.elapsed().as_secs_f64();
    let outcomes = match result {
        Ok(o) => o,
        Err(e) => {
            let status = match e {
                Error::Interrupted { .. } => crate::run::Status::Interrupted,
                Error::InSeed { ref source, .. }
                    if matches!(**source, Error::Diverged(_) | Error::WouldDivergeAgain(_)) =>
                {
                    crate::run::Status::Diverged
                }
                _ => crate::run::Status::Failed,
            };
            info.end(status, Some(e.to_string()));
            let _ = info.save(out);
            return Err(e);
        }
    };
    let rows = seed_rows(&outcomes);
    write_seeds_csv(out, &plan.config, &rows)?;
    // From the histories in hand: reloading every seed's checkpoint would be a serial tail.
    let histories: Vec<&[UpdateRecord]> = outcomes.iter().map(|(_, o)| &o.history[..]).collect();
    draw_seeds_curve(plan, out, &histories)?;
    info.end(crate::run::Status::Finished, None);
    info.save(out)?;
    if let Some(w) = latest.then(|| fsio::record_latest(out)).flatten() {
        obs.warn(&w);
    }
    if !quiet {
        obs.print(&format!(
            "{}{}, {:.2} s wall in this session\nruns: {}/seed-N, summary {}\n",
            seeds_table(&plan.config, &rows),
            thread_count(threads.min(plan.seeds.len())),
            started.elapsed().as_secs_f64(),
            out.display(),
            out.join(names::SEEDS_CSV).display()
        ))?;
    }
    Ok(())
}

/// `DIR/training_curve.csv` and `.svg`: the seeds' training curves summarised over seeds,
/// from each seed's history in its checkpoint (what its `train.csv` holds).
pub(super) fn write_seeds_curve(plan: &SeedsPlan, out: &Path) -> Result<()> {
    let cks = plan
        .seeds
        .iter()
        .map(|&s| crate::run::Checkpoint::load(&plan.seed_dir(out, s)))
        .collect::<Result<Vec<_>>>()?;
    let histories: Vec<&[UpdateRecord]> = cks
        .iter()
        .map(|c| c.state.as_ref().map_or(&[][..], |s| &s.history[..]))
        .collect();
    draw_seeds_curve(plan, out, &histories)
}

/// The curve over seeds of `histories` (one per seed of `plan`, in its order).
fn draw_seeds_curve(plan: &SeedsPlan, out: &Path, histories: &[&[UpdateRecord]]) -> Result<()> {
    let curve = seeds_curve(histories);
    let variants: Vec<String> = plan
        .config
        .variants(true, false)
        .into_iter()
        .map(|v| v.name)
        .collect();
    let csv = out.join(names::TRAINING_CURVE_CSV);
    write_seeds_curve_csv(&csv, &plan.config, &variants, &curve)?;
    crate::report::figures::seeds_training_curve(
        &out.join(names::TRAINING_CURVE),
        out,
        &variants,
        &curve,
        plan.config.eval.threshold,
    )
}

/// `seeds.csv`'s rows of the finished seeds `outcomes`.
pub(super) fn seed_rows(outcomes: &[(u64, Outcome)]) -> Vec<SeedRow<'_>> {
    outcomes
        .iter()
        .map(|(seed, o)| SeedRow {
            seed: *seed,
            summary: &o.summary,
            timings: &o.timings,
        })
        .collect()
}

/// "1 thread", "2 threads".
pub(super) fn thread_count(n: usize) -> String {
    format!("{n} thread{}", if n == 1 { "" } else { "s" })
}
