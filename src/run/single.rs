//! Train one run into its directory: periodic checkpoints, a checkpoint on SIGINT/SIGTERM,
//! every output at the end; and resume one from its checkpoint.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::config::AlgorithmKind;
use crate::error::{Error, Result};
use crate::fsio::{names, remove_stray_temps};
use crate::report::write_train_csv;
use crate::run::{Checkpoint, RunInfo, Status};
use crate::train::{Timings, TrainSummary, Trainer, UpdateRecord};

/// How a caller steers a run in progress.
pub struct Control<'a> {
    /// Set (by a signal handler) to checkpoint after the current update and stop.
    pub stop: &'a AtomicBool,
    /// Called after every update, e.g. to draw progress.
    pub progress: &'a mut dyn FnMut(&Trainer, &UpdateRecord),
}

/// A run that has finished training.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub summary: TrainSummary,
    /// `NaN`s where `run.json` was missing (timings are not results).
    pub timings: Timings,
    /// True when the run had already finished before this call.
    pub already_finished: bool,
    /// One record per update (what `train.csv` holds), for summaries over seeds.
    pub history: Vec<UpdateRecord>,
}

/// Train `trainer` to the end in `dir` (prepared and locked by the caller). Checkpoints every
/// `train.checkpoint_every` updates and when `control.stop` is set (then it returns
/// [`Error::Interrupted`]); at the end writes `model.json` with the summary, `train.csv`,
/// the training curve and `run.json`. A run that fails before its first checkpoint leaves
/// nothing in `dir`.
pub fn train_in(
    mut trainer: Trainer,
    dir: &Path,
    mut info: RunInfo,
    control: &mut Control,
) -> Result<Outcome> {
    info.begin();
    info.timings = trainer.timings();
    info.save(dir)?;
    let every = trainer.config.train.checkpoint_every;
    let result = trainer.run(&mut |t: &Trainer, rec: &UpdateRecord| {
        (control.progress)(t, rec);
        let stop = control.stop.load(Ordering::SeqCst);
        if stop || (every > 0 && rec.update.is_multiple_of(every)) {
            // A crash loses at most `checkpoint_every` updates; a signal loses none.
            save(t, dir, &mut info, None)?;
        }
        if stop {
            return Err(Error::Interrupted {
                resume: Some(dir.to_path_buf()),
            });
        }
        Ok(())
    });
    match result {
        Ok(summary) => {
            save(&trainer, dir, &mut info, Some(summary.clone()))?;
            crate::report::figures::training_curve(
                &dir.join(names::TRAINING_CURVE),
                &trainer.config.name,
                trainer.seed,
                &variant_names(&trainer),
                trainer.history(),
                trainer.config.eval.threshold,
            )?;
            info.end(Status::Finished, None);
            info.save(dir)?;
            Ok(Outcome {
                summary,
                timings: info.timings,
                already_finished: false,
                history: trainer.history().to_vec(),
            })
        }
        Err(e) => {
            if dir.join(names::MODEL).exists() {
                let status = match e {
                    Error::Interrupted { .. } => Status::Interrupted,
                    Error::Diverged(_) => Status::Diverged,
                    _ => Status::Failed,
                };
                info.end(status, Some(e.to_string()));
                let _ = info.save(dir);
            } else {
                let _ = std::fs::remove_file(dir.join(names::RUN_INFO));
            }
            Err(e)
        }
    }
}

fn variant_names(t: &Trainer) -> Vec<String> {
    t.variants().iter().map(|v| v.name.clone()).collect()
}

/// Checkpoint, `train.csv` and `run.json`, consistent with each other.
/// `run.json` goes first: if the process dies between the writes, its timings cover at least
/// the checkpoint's updates (a resume truncates any surplus), so no wall time goes missing.
fn save(t: &Trainer, dir: &Path, info: &mut RunInfo, summary: Option<TrainSummary>) -> Result<()> {
    info.timings = t.timings();
    info.save(dir)?;
    Checkpoint::of(t, summary).save(dir)?;
    write_train_csv(
        dir,
        &t.config,
        t.seed,
        &variant_names(t),
        t.history(),
        &info.timings.update_wall_s,
    )
}

/// Continue the run in `dir` (locked by the caller) from its last checkpoint; a finished run
/// is returned as it is. Stray temporary files of an interrupted write are removed first.
pub fn resume_in(dir: &Path, control: &mut Control) -> Result<Outcome> {
    remove_stray_temps(dir)?;
    let ck = Checkpoint::load(dir)?;
    let mut info = RunInfo::load(dir).unwrap_or_default();
    info.close_lost_sessions();
    if ck.summary.is_none() && diverged(&info) {
        // Training is deterministic: resuming would diverge again at the same update.
        return Err(Error::WouldDivergeAgain(format!(
            "{} diverged in its last session; training is deterministic, so resuming would \
             repeat it. Retrain it with other settings (`metarl train --config … --seed {} --out \
             {} --force`)",
            dir.display(),
            ck.seed,
            dir.display()
        )));
    }
    if let Some(summary) = ck.summary {
        return Ok(Outcome {
            summary,
            timings: info.timings,
            already_finished: true,
            history: ck.state.map(|s| s.history).unwrap_or_default(),
        });
    }
    if ck.config.train.algorithm == AlgorithmKind::Sac {
        // SAC's replay buffer, critics and temperature are not checkpointed. Training is
        // deterministic, so the seed starts again from the beginning and ends with the bits an
        // uninterrupted run gives; only the time is spent again.
        let trainer = Trainer::new(ck.config.clone(), ck.seed);
        return train_in(trainer, dir, info, control);
    }
    let mut trainer = ck.trainer().map_err(|message| Error::Checkpoint {
        path: dir.join(names::MODEL),
        message,
    })?;
    trainer.continue_timings(info.timings.clone());
    train_in(trainer, dir, info, control)
}

/// Keep, in `dir`'s `run.json`, that the run started at `started` diverged (`error`) before its
/// first checkpoint: [`train_in`] removes its `run.json` then, and without this record a seed
/// of a multi-seed run would look not started, and `--resume` would repeat the divergence.
pub fn record_divergence(dir: &Path, started: String, error: &Error) -> Result<()> {
    let mut info = RunInfo::default();
    info.begin();
    if let Some(s) = info.sessions.last_mut() {
        s.started = started;
    }
    info.end(Status::Diverged, Some(error.to_string()));
    info.save(dir)
}

/// Whether the last session recorded in `run.json` ended in divergence.
fn diverged(info: &RunInfo) -> bool {
    info.sessions
        .last()
        .is_some_and(|s| s.status == Status::Diverged)
}

/// What a seed's directory holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    Finished,
    /// A periodic or interrupt checkpoint: resumable.
    Checkpointed,
    /// Its last session diverged after a checkpoint: resuming would repeat that.
    Diverged,
    /// Diverged before its first checkpoint: no `model.json`, only the `run.json` that says
    /// so (a seed of a multi-seed run keeps it, [`record_divergence`]); starting it again
    /// would repeat that.
    DivergedBeforeCheckpoint,
    NotStarted,
}

/// The state of the run in `dir`; a checkpoint that exists but cannot be read is an error,
/// never silently restarted.
pub fn run_state(dir: &Path) -> Result<RunState> {
    let info = RunInfo::load(dir).unwrap_or_default();
    if !dir.join(names::MODEL).exists() {
        return Ok(if diverged(&info) {
            RunState::DivergedBeforeCheckpoint
        } else {
            RunState::NotStarted
        });
    }
    let ck = Checkpoint::load(dir)?;
    Ok(if ck.summary.is_some() {
        RunState::Finished
    } else if diverged(&info) {
        RunState::Diverged
    } else if ck.state.is_some() {
        RunState::Checkpointed
    } else {
        RunState::NotStarted
    })
}
