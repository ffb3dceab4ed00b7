//! `run.json`: what a run directory records beyond its reproducible results — the program and
//! host that produced it, each session (command line, start, end, how it ended) and the
//! wall-clock timings. Nothing here feeds back into training.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::fsio::{hostname, names, write_atomic};
use crate::train::Timings;

/// How a session of a run ended (or that it is still going).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Running,
    Finished,
    /// Stopped by SIGINT/SIGTERM after a checkpoint; `train --resume` continues it.
    Interrupted,
    /// A NaN or infinity stopped training.
    Diverged,
    Failed,
    /// Ended without a word (SIGKILL, a crash, a second Ctrl-C): found still "running" by the
    /// next session.
    Killed,
}

/// The machine a session ran on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Host {
    pub hostname: String,
    pub cpu: String,
    pub cores: usize,
    /// The SIMD level the kernels ran at: `avx512`, `avx2` or `portable`, the best the CPU
    /// has unless `METARL_SIMD` capped it (older runs may say `fma-avx2` or `avx`, the kernel
    /// matrixmultiply picked). A level is a speed: every level gives the same bits.
    pub simd: String,
    pub os: String,
}

impl Host {
    pub fn this() -> Host {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        Host {
            hostname: hostname(),
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            simd: crate::nn::simd_level().into(),
            os: format!("{}-{}", std::env::consts::OS, std::env::consts::ARCH),
        }
    }
}

/// One process's work on a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// `metarl <version>` of this session (a resume may run a newer binary). Absent in
    /// `run.json` files of older metarl versions, as are `commit` and `dirty`.
    #[serde(default)]
    pub version: Option<String>,
    /// The git commit the binary was built from; `None` when unknown (built without git).
    #[serde(default)]
    pub commit: Option<String>,
    /// Whether src/, Cargo.toml or Cargo.lock differed from `commit` at build time.
    #[serde(default)]
    pub dirty: Option<bool>,
    pub command: Vec<String>,
    pub pid: u32,
    pub host: Host,
    /// UTC, RFC 3339.
    pub started: String,
    pub ended: Option<String>,
    pub status: Status,
    /// Why it ended, when not finished.
    pub message: Option<String>,
}

/// The contents of `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// `metarl <version>`.
    pub written_by: String,
    pub sessions: Vec<Session>,
    /// Training timings over every session.
    pub timings: Timings,
}

impl Default for RunInfo {
    fn default() -> Self {
        RunInfo {
            written_by: format!("metarl {}", env!("CARGO_PKG_VERSION")),
            sessions: Vec::new(),
            timings: Timings::default(),
        }
    }
}

impl RunInfo {
    /// `DIR/run.json`, or `None` when absent or unreadable (timings are not results: a run
    /// without them is still a run).
    pub fn load(dir: &Path) -> Option<RunInfo> {
        let text = std::fs::read_to_string(dir.join(names::RUN_INFO)).ok()?;
        serde_json::from_str(&text).ok()
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(names::RUN_INFO);
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| Error::io(&path, std::io::Error::other(e.to_string())))?;
        write_atomic(&path, json.as_bytes())
    }

    /// The worker threads each session trained with, from its command line: `--threads N`,
    /// else the default, the host's cores. A session run as a shard (`--shard`) counts too;
    /// other shards may have run beside it.
    pub fn session_threads(&self) -> Vec<usize> {
        self.sessions
            .iter()
            .map(|s| {
                let c = &s.command;
                c.iter()
                    .enumerate()
                    .find_map(|(i, a)| match a.as_str() {
                        "--threads" => c.get(i + 1).map(String::as_str),
                        _ => a.strip_prefix("--threads="),
                    })
                    .and_then(|v| v.trim().parse().ok())
                    .unwrap_or(s.host.cores)
            })
            .collect()
    }

    /// Whether any session trained as one shard of several (`--shard K/N` with N above 1).
    pub fn sharded(&self) -> bool {
        self.sessions.iter().any(|s| {
            let c = &s.command;
            c.iter().enumerate().any(|(i, a)| {
                let v = match a.as_str() {
                    "--shard" => c.get(i + 1).map(String::as_str),
                    _ => a.strip_prefix("--shard="),
                };
                v.and_then(|v| v.split_once('/'))
                    .is_some_and(|(_, n)| n.trim().parse::<usize>().is_ok_and(|n| n > 1))
            })
        })
    }

    /// Open a session for this process.
    pub fn begin(&mut self) {
        self.sessions.push(Session {
            version: Some(format!("metarl {}", env!("CARGO_PKG_VERSION"))),
            commit: build_commit().map(String::from),
            dirty: build_dirty(),
            command: std::env::args().collect(),
            pid: std::process::id(),
            host: Host::this(),
            started: utc_now(),
            ended: None,
            status: Status::Running,
            message: None,
        });
    }

    /// Mark sessions that never closed — their process is gone, as this one resumes — killed.
    pub fn close_lost_sessions(&mut self) {
        for s in &mut self.sessions {
            if s.status == Status::Running {
                s.status = Status::Killed;
            }
        }
    }

    /// Close this process's session.
    pub fn end(&mut self, status: Status, message: Option<String>) {
        if let Some(s) = self.sessions.last_mut() {
            s.ended = Some(utc_now());
            s.status = status;
            s.message = message;
        }
    }
}

/// The git commit this binary was built from (set by `src/build.rs`), when known.
pub fn build_commit() -> Option<&'static str> {
    option_env!("METARL_GIT_COMMIT").filter(|c| !c.is_empty())
}

/// Whether the build's sources differed from [`build_commit`], when known.
pub fn build_dirty() -> Option<bool> {
    match option_env!("METARL_GIT_DIRTY") {
        Some("true") => Some(true),
        Some("false") => Some(false),
        _ => None,
    }
}

/// `0.1.0 (abc1234)`, `0.1.0 (abc1234-dirty)`, or `0.1.0` when the commit is unknown.
pub const LONG_VERSION: &str = match option_env!("METARL_LONG_VERSION") {
    Some(v) => v,
    None => env!("CARGO_PKG_VERSION"),
};

/// The current time, UTC, as `2026-12-14T03:04:05Z`.
pub fn utc_now() -> String {
    rfc3339(unix_now())
}

/// Seconds since the Unix epoch as RFC 3339 UTC (Howard Hinnant's days-to-civil algorithm).
fn rfc3339(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// `2026-12-14T03:04:05Z` (as [`utc_now`] writes it) → seconds since the Unix epoch; `None`
/// for any other form.
pub fn parse_rfc3339(text: &str) -> Option<u64> {
    let b = text.as_bytes();
    if b.len() != 20 || [b[4], b[7], b[10], b[13], b[16], b[19]] != *b"--T::Z" {
        return None;
    }
    let n = |r: std::ops::Range<usize>| -> Option<i64> {
        let s = text.get(r)?;
        s.bytes()
            .all(|c| c.is_ascii_digit())
            .then(|| s.parse().ok())?
    };
    let (y, m, d) = (n(0..4)?, n(5..7)?, n(8..10)?);
    let (hh, mm, ss) = (n(11..13)?, n(14..16)?, n(17..19)?);
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) || hh > 23 || mm > 59 || ss > 60 {
        return None;
    }
    // Days from civil (the inverse of `rfc3339`'s algorithm).
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    u64::try_from(days * 86_400 + hh * 3600 + mm * 60 + ss).ok()
}

/// Seconds since the Unix epoch, now.
pub fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_rfc3339_utc() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_797_217_445), "2026-12-14T03:04:05Z");
    }

    #[test]
    fn timestamps_parse_back() {
        for secs in [0, 951_782_400, 1_797_217_445, 4_102_444_799, 68_169_600] {
            assert_eq!(parse_rfc3339(&rfc3339(secs)), Some(secs), "{secs}");
        }
        for bad in [
            "",
            "2026-12-14 03:04:05Z",
            "2026-13-14T03:04:05Z",
            "2026-12-14T03:04:05",
        ] {
            assert_eq!(parse_rfc3339(bad), None, "{bad}");
        }
    }
}
