//! Locks on run directories, and the processes and hosts that hold them.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::names;
use crate::error::{Error, Result};

/// Whether process `pid` runs on this machine; without `/proc`, unknown, taken as gone.
pub fn process_alive(pid: u32) -> bool {
    Path::new("/proc/self").exists() && Path::new(&format!("/proc/{pid}")).exists()
}

/// An exclusive claim on a run directory: an OS advisory lock (`flock`) on `DIR/.lock`, held
/// for the process's life and released by the kernel if it dies, so a crashed run never blocks
/// the next one. The file's text (pid, host, command) only serves the message another process
/// gets.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
    file: std::fs::File,
}

impl DirLock {
    /// Claim `dir` (which must exist) for this process, or say who holds it.
    pub fn acquire(dir: &Path) -> Result<DirLock> {
        let path = dir.join(names::LOCK);
        for _ in 0..100 {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| Error::io(&path, e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(Error::Locked {
                        dir: dir.to_path_buf(),
                        holder: LockHolder::read(&path).describe(),
                        lock: path,
                    })
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&path, e)),
            }
            // The holder before us may have removed the file between our open and our lock:
            // then we hold a lock on a file nobody else will ever open again. Try anew.
            if !same_file(&file, &path) {
                continue;
            }
            let info = format!(
                "pid {}\nhost {}\ncommand {}\n",
                std::process::id(),
                hostname(),
                std::env::args().collect::<Vec<_>>().join(" ")
            );
            (|| {
                file.set_len(0)?;
                (&file).write_all(info.as_bytes())
            })()
            .map_err(|e| Error::io(&path, e))?;
            return Ok(DirLock { path, file });
        }
        Err(Error::Locked {
            dir: dir.to_path_buf(),
            holder: "another process (the lock file keeps changing)".into(),
            lock: path,
        })
    }
}

impl DirLock {
    /// [`DirLock::acquire`], retrying for up to `wait` while another process holds the lock:
    /// for locks held only briefly (a shard updating a shared run's metadata, a seed being
    /// looked at).
    pub fn acquire_within(dir: &Path, wait: std::time::Duration) -> Result<DirLock> {
        let start = std::time::Instant::now();
        loop {
            match DirLock::acquire(dir) {
                Err(Error::Locked { .. }) if start.elapsed() < wait => {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                r => return r,
            }
        }
    }

    /// Who holds `dir`'s lock, or `None` when nobody does. Only looks: opens the lock file
    /// read-only (creating nothing, so a read-only run can be asked) and takes a shared lock
    /// for an instant, which a writer's [`DirLock::acquire_within`] waits out.
    pub fn holder(dir: &Path) -> Result<Option<String>> {
        let path = dir.join(names::LOCK);
        let file = match std::fs::File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(Error::io(&path, e)),
        };
        match file.try_lock_shared() {
            Ok(()) => {
                let _ = file.unlock();
                Ok(None)
            }
            Err(std::fs::TryLockError::WouldBlock) => Ok(Some(LockHolder::read(&path).describe())),
            Err(std::fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
        }
    }
}

/// Whether `file` is still the file at `path`.
fn same_file(file: &std::fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), std::fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        path.exists()
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Remove the file while still holding the lock (see `acquire`), then release it.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// What a lock file says about the process holding it.
struct LockHolder {
    pid: Option<u32>,
    host: String,
    command: String,
}

impl LockHolder {
    /// The holder writes its text just after it takes the lock: wait a moment for it.
    fn read(path: &Path) -> LockHolder {
        for _ in 0..20 {
            let text = std::fs::read_to_string(path).unwrap_or_default();
            if text.contains("command ") {
                return LockHolder::parse(&text);
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        LockHolder::parse("")
    }

    fn parse(text: &str) -> LockHolder {
        let field = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(key).map(|v| v.trim().to_string()))
                .unwrap_or_default()
        };
        LockHolder {
            pid: field("pid ").parse().ok(),
            host: field("host "),
            command: field("command "),
        }
    }

    fn describe(&self) -> String {
        match self.pid {
            Some(pid) => format!(
                "metarl process {pid} on {} (`{}`)",
                if self.host.is_empty() {
                    "an unknown host"
                } else {
                    &self.host
                },
                self.command
            ),
            None => "another process".into(),
        }
    }
}

/// This machine's host name, or `unknown`.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}
