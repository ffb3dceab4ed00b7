//! A directory that receives a run, removed again if this process created it and the run
//! fails before writing anything.

use std::path::{Path, PathBuf};

use super::lock::DirLock;
use crate::error::{Error, Result};

/// A directory that receives a run. Remembers whether this process created it, so a run that
/// fails before writing anything can remove the directory — and never one that existed.
#[derive(Debug)]
pub struct OutDir {
    pub path: PathBuf,
    created: bool,
}

impl OutDir {
    /// Create `path` (and missing parents) unless it exists; an existing non-directory is an
    /// error.
    pub fn prepare(path: &Path) -> Result<OutDir> {
        if path.exists() {
            if !path.is_dir() {
                return Err(Error::Usage(format!(
                    "--out {}: exists and is not a directory",
                    path.display()
                )));
            }
            return Ok(OutDir {
                path: path.to_path_buf(),
                created: false,
            });
        }
        std::fs::create_dir_all(path).map_err(|e| Error::io(path, e))?;
        Ok(OutDir {
            path: path.to_path_buf(),
            created: true,
        })
    }

    /// [`OutDir::prepare`], then the directory's lock; a directory this process created is
    /// removed again when the lock cannot be had.
    pub fn prepare_locked(path: &Path) -> Result<(OutDir, DirLock)> {
        let dir = OutDir::prepare(path)?;
        match DirLock::acquire(path) {
            Ok(lock) => Ok((dir, lock)),
            Err(e) => {
                dir.discard_if_created();
                Err(e)
            }
        }
    }

    /// After a failed run that wrote nothing worth keeping: remove the directory if this
    /// process created it and it is empty.
    pub fn discard_if_created(&self) {
        if self.created {
            let _ = std::fs::remove_dir(&self.path);
        }
    }
}
