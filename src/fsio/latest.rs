//! `runs/latest`: the latest run's directory, recorded for `eval` and `ablate` without `--run`.

use std::path::{Path, PathBuf};

use super::atomic::write_atomic;
use crate::error::{Error, Result};

/// Where the latest run's directory is recorded, under the working directory.
pub const LATEST_FILE: &str = "runs/latest";

/// Record `run` as the latest run. Failing to do so (a read-only working directory) does not
/// fail the run that just finished: the warning is returned for the caller to print.
pub fn record_latest(run: &Path) -> Option<String> {
    let latest = Path::new(LATEST_FILE);
    let result = (|| {
        if let Some(parent) = latest.parent() {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
        let abs = std::fs::canonicalize(run).unwrap_or_else(|_| run.to_path_buf());
        write_atomic(latest, abs.to_string_lossy().as_bytes())
    })();
    result.err().map(|e| {
        format!(
            "could not record the latest run ({e}); pass `--run {}` to eval and ablate",
            run.display()
        )
    })
}

/// `--run DIR` when given, else the latest run; a clear message when there is none. A study
/// (or a `study --vary`) directory is returned as it is: [`crate::run::study::mode_of`] picks
/// the mode to evaluate.
pub fn resolve_run(run: Option<&Path>) -> Result<PathBuf> {
    if let Some(r) = run {
        if !r.exists() {
            return Err(Error::Usage(format!(
                "--run {}: no such directory (`metarl runs` lists the runs under runs/)",
                r.display()
            )));
        }
        if r.is_file() {
            let parent = r.parent().filter(|p| !p.as_os_str().is_empty());
            return Err(Error::Usage(format!(
                "--run {}: a file; pass the run's directory{}",
                r.display(),
                parent.map_or_else(String::new, |p| format!(" (`{}`)", p.display()))
            )));
        }
        return Ok(r.to_path_buf());
    }
    match std::fs::read_to_string(LATEST_FILE) {
        Ok(s) if !s.trim().is_empty() => {
            let dir = PathBuf::from(s.trim());
            if dir.is_dir() {
                return Ok(dir);
            }
            Err(Error::Usage(format!(
                "the latest run, recorded in {LATEST_FILE}, was {}, which {}: pass `--run DIR`, \
                 or train again",
                dir.display(),
                if dir.exists() {
                    "is not a directory"
                } else {
                    "no longer exists"
                }
            )))
        }
        // runs/latest is a file the tool writes; anything else there is not "no run".
        Ok(_) => Err(Error::Usage(format!(
            "{LATEST_FILE} is empty: pass `--run DIR`, or train again"
        ))),
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::Usage(format!(
            "{LATEST_FILE}, where the latest run is recorded, cannot be read ({e}): pass \
             `--run DIR`"
        ))),
        Err(_) => Err(Error::Usage(
            "no run yet: train one first with `metarl train --config light-medium-heavy.json`, \
             or pass `--run DIR`"
                .into(),
        )),
    }
}
