//! What a command's pipeline tells its caller while it runs: the results' text (stdout in the
//! binary), warnings and notices (stderr), progress, and the flag that asks it to stop. The
//! command line draws these (`metarl: warning: …`, progress bars); a library user passes
//! [`Silent`] or an observer of its own.

use std::sync::atomic::AtomicBool;

use crate::error::Result;

/// What is stopped by the observer's stop flag: a training checkpoints after its current
/// update, an evaluation stops at its trials' next step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stoppable {
    Training,
    Evaluation,
}

/// The receiver of a pipeline's output.
pub trait Observer: Sync {
    /// The results as the command shows them (a table, JSON, "wrote …"). An `Err` (a closed
    /// pipe, say) ends the pipeline with that error.
    fn print(&self, text: &str) -> Result<()>;
    /// Something accepted but worth a word (the binary writes `metarl: warning: TEXT`).
    fn warn(&self, text: &str);
    /// A notice about what is done (the binary writes `metarl: TEXT`).
    fn notice(&self, text: &str);
    /// A count of `len` steps labelled `message`, until [`Progress::finish`].
    fn progress(&self, len: u64, message: &str) -> Box<dyn Progress + '_>;
    /// The flag that asks `what` to stop (see [`Stoppable`]).
    fn stop(&self, what: Stoppable) -> &'static AtomicBool;
}

/// A progress count.
pub trait Progress: Sync {
    /// One more step done.
    fn inc(&self);
    /// At step `pos`, with a new label.
    fn set(&self, pos: u64, message: String);
    /// A new label.
    fn message(&self, message: String);
    /// Done (a bar is cleared).
    fn finish(&self);
}

/// Never stopped.
static NEVER: AtomicBool = AtomicBool::new(false);

/// An observer that shows nothing and is never stopped.
pub struct Silent;

struct NoProgress;

impl Progress for NoProgress {
    fn inc(&self) {}
    fn set(&self, _: u64, _: String) {}
    fn message(&self, _: String) {}
    fn finish(&self) {}
}

impl Observer for Silent {
    fn print(&self, _: &str) -> Result<()> {
        Ok(())
    }
    fn warn(&self, _: &str) {}
    fn notice(&self, _: &str) {}
    fn progress(&self, _: u64, _: &str) -> Box<dyn Progress + '_> {
        Box::new(NoProgress)
    }
    fn stop(&self, _: Stoppable) -> &'static AtomicBool {
        &NEVER
    }
}
