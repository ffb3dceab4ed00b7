//! The library's error type. Every variant says which file or field is at fault and what to do.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A config file that does not parse or does not validate.
    #[error("config {path}: {message}")]
    Config { path: PathBuf, message: String },

    /// A checkpoint (`model.json`) that cannot be used.
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: PathBuf, message: String },

    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Bad command-line input beyond what the argument parser checks.
    #[error("{0}")]
    Usage(String),

    /// Training produced a NaN or infinity.
    #[error(
        "training diverged: {0}; the last periodic checkpoint (if any) is kept. Lower \
         train.learning_rate or check the variant parameters"
    )]
    Diverged(String),

    /// A resume refused because the run diverged in its last session: training is
    /// deterministic, so it would diverge again (the message says how to retrain).
    #[error("{0}")]
    WouldDivergeAgain(String),

    /// Another process holds the run directory.
    #[error(
        "{dir} is being written by {holder}; wait for it to finish or use another --out. If no \
         such process runs, remove {lock}"
    )]
    Locked {
        dir: PathBuf,
        holder: String,
        lock: PathBuf,
    },

    /// A shard of a multi-seed run stopped by SIGINT or SIGTERM: its seeds are checkpointed,
    /// and the slice (not the whole run) continues with `--shard`.
    #[error(
        "interrupted; this shard's seeds are checkpointed. Continue the slice with `metarl train \
         --resume {} --shard {shard}`", dir.display()
    )]
    ShardInterrupted { dir: PathBuf, shard: String },

    /// A study stopped by SIGINT or SIGTERM: what it trained is checkpointed, and the same
    /// command continues it (a mode's own `train --resume` would skip the study's evaluations).
    #[error(
        "interrupted; the study is checkpointed. Run the same `metarl study` command again to \
         continue it"
    )]
    StudyInterrupted,

    /// A directory this command would write into is held by another process (a run in
    /// training): the message says what to do meanwhile. A failure, not bad input.
    #[error("{0}")]
    Busy(String),

    /// Stopped by SIGINT or SIGTERM: a training after writing its checkpoint (`resume`: the
    /// directory to resume), an evaluation at its trials' next step, before writing.
    #[error("{}", interrupted(resume.as_deref()))]
    Interrupted { resume: Option<PathBuf> },

    /// Standard output was closed by its reader (`metarl eval | head`): not a failure.
    #[error("standard output closed")]
    BrokenPipe,

    /// A state the program itself should never reach (a bug to report).
    #[error("internal error: {0}")]
    Internal(String),

    /// One seed of a multi-seed run failed.
    #[error("seed {seed}: {source}")]
    InSeed {
        seed: u64,
        #[source]
        source: Box<Error>,
    },
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Process exit code: 1 for a run that failed or could not start, 2 for bad input (ripgrep's
    /// convention), 130 for an interrupted run.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Diverged(_) | Error::WouldDivergeAgain(_) => 1,
            Error::Io { .. } => 1,
            Error::Locked { .. } | Error::Busy(_) => 1,
            Error::BrokenPipe => 0,
            Error::Internal(_) => 1,
            // The shell's convention for "ended by SIGINT".
            Error::Interrupted { .. }
            | Error::StudyInterrupted
            | Error::ShardInterrupted { .. } => 130,
            Error::InSeed { source, .. } => source.exit_code(),
            _ => 2,
        }
    }
}

/// Physical parameters that fail validation reach the user as bad input.
impl From<crate::env::ParamError> for Error {
    fn from(e: crate::env::ParamError) -> Error {
        Error::Usage(format!("variant parameters: {e}"))
    }
}

/// `metarl simulate`'s refused inputs are bad input.
impl From<crate::env::SimulateError> for Error {
    fn from(e: crate::env::SimulateError) -> Error {
        Error::Usage(e.to_string())
    }
}

fn interrupted(resume: Option<&std::path::Path>) -> String {
    match resume {
        Some(dir) => format!(
            "interrupted; the run is checkpointed. Continue it with `metarl train --resume {}`",
            dir.display()
        ),
        None => "interrupted; the evaluation stopped before writing its results".into(),
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
