//! Where an evaluation writes: `--out DIR` (never another run's directory), else the run
//! directory, held under its lock for the writing; nowhere with `--no-write`, or with `--json`
//! and no `--out`.

use std::path::{Path, PathBuf};

use super::EvalOptions;
use crate::error::{Error, Result};
use crate::fsio::{DirLock, OutDir};

/// Where outputs go: `--out DIR`, else the run directory; nowhere with `--no-write`, or with
/// `--json` and no `--out`.
pub fn destination(args: &EvalOptions, run_dir: &Path) -> Result<Option<Destination>> {
    destination_within(args, run_dir, std::time::Duration::ZERO)
}

/// [`destination`], waiting up to `wait` for the directory's lock (shards hold it briefly).
pub fn destination_within(
    args: &EvalOptions,
    run_dir: &Path,
    wait: std::time::Duration,
) -> Result<Option<Destination>> {
    if args.no_write {
        return Ok(None);
    }
    let (dir, out) = match &args.out {
        Some(out) => {
            refuse_another_run(out, run_dir)?;
            (out.clone(), Some(OutDir::prepare(out)?))
        }
        None if args.json => return Ok(None),
        None => (run_dir.to_path_buf(), None),
    };
    // Not while another process writes there (a run still training, say).
    let lock = DirLock::acquire_within(&dir, wait).map_err(|e| {
        if let Some(out) = &out {
            out.discard_if_created();
        }
        match e {
            Error::Locked { dir, holder, .. } => Error::Busy(format!(
                "{} is being written by {holder}; evaluate it meanwhile with --out DIR or \
                 --no-write",
                dir.display()
            )),
            e => e,
        }
    })?;
    Ok(Some(Destination {
        dir,
        lock: Some(lock),
        out,
    }))
}

/// `--out` into another run's directory would replace that run's own evaluations with this
/// one's, and `metarl runs` would then report them as that run's.
pub fn refuse_another_run(out: &Path, run_dir: &Path) -> Result<()> {
    use crate::fsio::names;
    let Some(marker) = [names::MODEL, names::SEEDS_PLAN, names::STUDY_PLAN]
        .into_iter()
        .find(|m| out.join(m).is_file())
    else {
        return Ok(());
    };
    let same = match (out.canonicalize(), run_dir.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Ok(());
    }
    Err(Error::Usage(format!(
        "--out {}: holds another run ({marker}); this evaluation of {} would replace that run's \
         own files, and `metarl runs` would list them as its results: choose another directory",
        out.display(),
        run_dir.display()
    )))
}

/// Where an evaluation writes, held for the writing. Let go without anything written (an
/// interrupt, an error), an `--out` directory this process created is removed again.
pub struct Destination {
    dir: PathBuf,
    lock: Option<DirLock>,
    out: Option<OutDir>,
}

impl Drop for Destination {
    fn drop(&mut self) {
        // The lock file first: the directory is removed only if nothing else is in it.
        drop(self.lock.take());
        if let Some(out) = &self.out {
            out.discard_if_created();
        }
    }
}

impl std::ops::Deref for Destination {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.dir
    }
}

/// A failed write names the way out: another directory or none.
pub fn write_failed(e: Error) -> Error {
    match e {
        Error::Io { path, source } => Error::Io {
            path,
            source: std::io::Error::new(
                source.kind(),
                format!("{source} (the results above are complete; pass --out DIR to write them elsewhere or --no-write)"),
            ),
        },
        e => e,
    }
}
