//! Files the tool writes: atomic writes, run directories (created, locked, cleared), and the
//! latest-run pointer.
//!
//! Two rules hold everywhere: a reader sees an old file or a new one, never a partial one
//! ([`write_atomic`]); and the tool deletes only what it wrote itself — the file names in
//! [`names`], inside directories it recognises as runs ([`clear_outputs`]).
//!
//! [`names`] lists those names; `atomic` writes and reads files; `lock` claims a run
//! directory; `out_dir` creates one; `ownership` says what may be cleared; `latest` is
//! `runs/latest`.

mod atomic;
mod latest;
mod lock;
pub mod names;
mod out_dir;
mod ownership;

pub use atomic::{read_if_present, remove_stray_temps, write_atomic};
pub use latest::{record_latest, resolve_run, LATEST_FILE};
pub use lock::{hostname, process_alive, DirLock};
pub use out_dir::OutDir;
pub use ownership::{
    check_no_foreign_outputs, clear_outputs, clear_study, clear_vary, foreign_outputs, holds_run,
    holds_study,
};

#[cfg(test)]
mod tests;
