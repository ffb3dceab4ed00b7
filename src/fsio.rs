//! Files the tool writes: atomic writes, run directories (created, locked, cleared), and the
//! latest-run pointer.
//!
//! Two rules hold everywhere: a reader sees an old file or a new one, never a partial one
//! ([`write_atomic`]); and the tool deletes only what it wrote itself — the file names in
//! [`names`], inside directories it recognises as runs ([`clear_outputs`]).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Every file name the tool writes into a run directory, in one place.
pub mod names {
    /// The checkpoint: byte-reproducible for a given config and seed.
    pub const MODEL: &str = "model.json";
    /// Provenance and timings of a run (everything in a run that is not reproducible).
    pub const RUN_INFO: &str = "run.json";
    pub const TRAIN_CSV: &str = "train.csv";
    pub const TRAINING_CURVE: &str = "training_curve.svg";
    /// A multi-seed run's training curve data (a single run's is `train.csv`).
    pub const TRAINING_CURVE_CSV: &str = "training_curve.csv";
    /// The plan of a multi-seed run: config and seeds, written before any seed trains.
    pub const SEEDS_PLAN: &str = "seeds.json";
    /// The summary of a finished multi-seed run.
    pub const SEEDS_CSV: &str = "seeds.csv";
    pub const CONTEXT_PCA: &str = "context_pca.svg";
    /// The PCA figure's data: one row per probe.
    pub const CONTEXT_PCA_CSV: &str = "context_pca.csv";
    pub const SWEEP_CSV: &str = "sweep.csv";
    pub const SWEEP_SVG: &str = "sweep.svg";
    /// Held while a process writes the directory.
    pub const LOCK: &str = ".lock";
    /// A study (`metarl study`): its plan, written before any training.
    pub const STUDY_PLAN: &str = "study-plan.json";
    /// Every number of a study's report.
    pub const STUDY_JSON: &str = "study.json";
    /// A study's report, rendered from `study.json`'s data.
    pub const STUDY_REPORT: &str = "REPORT.md";
    /// The files a study writes at its top level (each context mode's multi-seed run goes in
    /// a directory named after the mode, [`STUDY_MODES`]).
    pub const STUDY_FILES: [&str; 3] = [STUDY_PLAN, STUDY_JSON, STUDY_REPORT];
    /// `study --vary PATH=V1,V2,…`: its plan (the field, the values, the study's arguments),
    /// written before any training; each value's study goes in `PATH=VALUE/`.
    pub const VARY_PLAN: &str = "vary-plan.json";
    /// Every number of the `--vary` comparison's report (`REPORT.md` beside it).
    pub const VARY_JSON: &str = "vary.json";
    /// The files `study --vary` writes at its top level.
    pub const VARY_FILES: [&str; 3] = [VARY_PLAN, VARY_JSON, STUDY_REPORT];
    /// The directories of a study's context modes (`agent.context` values).
    pub const STUDY_MODES: [&str; 3] = ["learned", "none", "oracle"];
    /// Names written by metarl 0.1's first layout, still cleared by `--force`.
    pub const LEGACY: [&str; 5] = [
        "eval.csv",
        "returns.svg",
        "ablation.csv",
        "ablation.svg",
        "eval.svg",
    ];

    /// The directory of seed `seed` inside a multi-seed run.
    pub fn seed_dir(seed: u64) -> String {
        format!("seed-{seed}")
    }

    /// `seed-N` → `N`.
    pub fn parse_seed_dir(name: &str) -> Option<u64> {
        let digits = name.strip_prefix("seed-")?;
        (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
            .then(|| digits.parse().ok())
            .flatten()
    }

    /// Which evaluation an output belongs to: `eval`, `ablation`, or an adaptation curve
    /// (`metarl adapt shots|probe-steps`).
    pub const KINDS: [&str; 4] = ["eval", "ablation", "adapt-shots", "adapt-probe-steps"];
    /// Variant selections, in the order they appear in a name.
    pub const SPLITS: [&str; 3] = ["train", "unseen", "custom"];

    /// What makes an evaluation of the same variants and action mode another evaluation, named
    /// apart: N-shot contexts and online re-encoding.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Tag {
        /// Probes per trial; above 1, `-shotsN`.
        pub shots: usize,
        /// Steps between re-encodings; above 0, `-reencodeK`.
        pub reencode_every: usize,
    }

    impl Tag {
        /// One probe, no re-encoding: the names without a suffix.
        pub const PLAIN: Tag = Tag {
            shots: 1,
            reencode_every: 0,
        };

        fn suffix(self) -> String {
            let mut s = String::new();
            if self.shots > 1 {
                s.push_str(&format!("-shots{}", self.shots));
            }
            if self.reencode_every > 0 {
                s.push_str(&format!("-reencode{}", self.reencode_every));
            }
            s
        }
    }

    /// `eval-train-unseen.csv`, `ablation-unseen-sampled.svg`, …: one file per evaluation kind,
    /// variant selection and action mode, so one evaluation never replaces another.
    /// `tag`'s suffix follows (`-shotsN`, `-reencodeK`: another evaluation).
    pub fn evaluation(kind: &str, splits: &[&str], sampled: bool, tag: Tag, ext: &str) -> String {
        let mut name = kind.to_string();
        for s in SPLITS.iter().filter(|s| splits.contains(s)) {
            name.push('-');
            name.push_str(s);
        }
        if sampled {
            name.push_str("-sampled");
        }
        format!("{name}{}.{ext}", tag.suffix())
    }

    /// `sweep.csv`, `sweep-sampled-shots2.svg`, …: a sweep's files, named apart by action
    /// mode as evaluations are (a sampled sweep never replaces the greedy one), then `tag`.
    pub fn sweep(sampled: bool, tag: Tag, ext: &str) -> String {
        let stem = if sampled { "sweep-sampled" } else { "sweep" };
        format!("{stem}{}.{ext}", tag.suffix())
    }

    /// A study's sweep at other fixed parameters than its base's: `sweep-force_mag=-10.csv`
    /// (`fixed` empty: `sweep.csv`).
    pub fn sweep_slice(fixed: &[(&str, f64)], ext: &str) -> String {
        if fixed.is_empty() {
            return format!("sweep.{ext}");
        }
        let pairs: Vec<String> = fixed.iter().map(|(n, v)| format!("{n}={v}")).collect();
        format!("sweep-{}.{ext}", pairs.join(","))
    }

    /// Whether `name` is a [`sweep_slice`] name: `sweep-` then `PARAM=NUMBER` pairs.
    fn is_sweep_slice(name: &str) -> bool {
        let Some((stem, ext)) = name.rsplit_once('.') else {
            return false;
        };
        let Some(pairs) = stem.strip_prefix("sweep-") else {
            return false;
        };
        ["csv", "svg"].contains(&ext)
            && pairs.split(',').all(|p| {
                p.split_once('=').is_some_and(|(n, v)| {
                    crate::env::PARAMS.iter().any(|s| s.name == n) && v.parse::<f64>().is_ok()
                })
            })
    }

    /// `name` (a fixed output name) with `tag`'s suffix before its extension.
    pub fn tagged(name: &str, tag: Tag) -> String {
        match name.rsplit_once('.') {
            Some((stem, ext)) => format!("{stem}{}.{ext}", tag.suffix()),
            None => name.to_string(),
        }
    }

    /// `name` without a tag's suffix (`-shotsN`, then `-reencodeK`) before its extension.
    fn untagged(name: &str) -> std::borrow::Cow<'_, str> {
        let Some((stem, ext)) = name.rsplit_once('.') else {
            return name.into();
        };
        let strip = |stem: &'_ str, marker: &str| -> Option<usize> {
            let (base, n) = stem.rsplit_once(marker)?;
            (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())).then_some(base.len())
        };
        let mut base = stem;
        if let Some(len) = strip(base, "-reencode") {
            base = &base[..len];
        }
        if let Some(len) = strip(base, "-shots") {
            base = &base[..len];
        }
        if base.len() == stem.len() {
            name.into()
        } else {
            format!("{base}.{ext}").into()
        }
    }

    /// Whether `name` is a file this tool writes into a run directory.
    pub fn is_output(name: &str) -> bool {
        let fixed = [
            MODEL,
            RUN_INFO,
            TRAIN_CSV,
            TRAINING_CURVE,
            TRAINING_CURVE_CSV,
            SEEDS_PLAN,
            SEEDS_CSV,
        ];
        if fixed.contains(&name) || LEGACY.contains(&name) || is_temp(name) || is_sweep_slice(name)
        {
            return true;
        }
        // Only evaluation outputs carry a tag (`-shotsN`, `-reencodeK`): a user's
        // `train-shots2.csv` is not ours.
        let name: &str = &untagged(name);
        let sweeps = [false, true].map(|s| ["csv", "svg"].map(|e| sweep(s, Tag::PLAIN, e)));
        if [CONTEXT_PCA, CONTEXT_PCA_CSV].contains(&name)
            || sweeps.iter().flatten().any(|n| n == name)
        {
            return true;
        }
        // Every evaluation name: 4 kinds × 7 non-empty selections × 2 modes × 2 extensions.
        (1u8..8).any(|mask| {
            let splits: Vec<&str> = (0..3)
                .filter(|b| mask & (1 << b) != 0)
                .map(|b| SPLITS[b])
                .collect();
            KINDS.iter().any(|k| {
                [false, true].iter().any(|&s| {
                    ["csv", "svg"]
                        .iter()
                        .any(|e| evaluation(k, &splits, s, Tag::PLAIN, e) == name)
                })
            })
        })
    }

    /// A temporary file of [`super::write_atomic`]: `.NAME.tmp-PID`.
    pub fn is_temp(name: &str) -> bool {
        name.starts_with('.')
            && name
                .rsplit_once(".tmp-")
                .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
    }
}

/// Write `bytes` to `path` via a temporary file in the same directory, fsync, rename: readers
/// see the old file or the new one, never a partial one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = parent_dir(path);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Remove the temporary files an interrupted [`write_atomic`] left in `dir` — those of processes
/// that are gone (a live one may be mid-write: an `eval` writing into the run, say); returns how
/// many.
pub fn remove_stray_temps(dir: &Path) -> Result<usize> {
    let mut removed = 0;
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let pid = name
            .rsplit_once(".tmp-")
            .and_then(|(_, p)| p.parse::<u32>().ok());
        let alive = pid.is_some_and(|p| p != std::process::id() && process_alive(p));
        if names::is_temp(&name) && entry.path().is_file() && !alive {
            std::fs::remove_file(entry.path()).map_err(|e| Error::io(entry.path(), e))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Whether process `pid` runs on this machine; without `/proc`, unknown, taken as gone.
pub fn process_alive(pid: u32) -> bool {
    Path::new("/proc/self").exists() && Path::new(&format!("/proc/{pid}")).exists()
}

/// Whether `dir` holds a run (single- or multi-seed) written by this tool: a `model.json` that
/// says metarl wrote it, a multi-seed plan, or a first-layout `seeds.csv`.
pub fn holds_run(dir: &Path) -> bool {
    #[derive(serde::Deserialize)]
    struct Stamp {
        format_version: u32,
        written_by: Option<String>,
        seeds: Option<Vec<u64>>,
    }
    let stamp = |name: &str| -> Option<Stamp> {
        let text = std::fs::read_to_string(dir.join(name)).ok()?;
        serde_json::from_str(&text).ok()
    };
    let model = stamp(names::MODEL).is_some_and(|s| {
        s.format_version > 0 && s.written_by.is_some_and(|w| w.starts_with("metarl"))
    });
    let plan = stamp(names::SEEDS_PLAN).is_some_and(|s| s.format_version > 0 && s.seeds.is_some());
    let legacy = std::fs::read_to_string(dir.join(names::SEEDS_CSV))
        .is_ok_and(|t| t.starts_with("config,seed,solved"));
    model || plan || legacy
}

/// Files in `dir` named like this tool's outputs although `dir` holds no run of its own (a
/// user's `train.csv`, say): writing a run there would replace them, so callers refuse.
pub fn foreign_outputs(dir: &Path) -> Vec<String> {
    if holds_run(dir) {
        return Vec::new();
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| names::is_output(n) && !names::is_temp(n))
        .collect();
    found.sort();
    found
}

/// Refuse to write a run into `dir` when that would replace files metarl did not write.
pub fn check_no_foreign_outputs(dir: &Path) -> Result<()> {
    let foreign = foreign_outputs(dir);
    if foreign.is_empty() {
        return Ok(());
    }
    let list: Vec<String> = foreign.iter().map(|f| format!("`{f}`")).collect();
    Err(Error::Usage(format!(
        "{} has {} named like metarl's outputs but holds no metarl run; a run there would \
         replace them. Move them or use another --out",
        dir.display(),
        list.join(", ")
    )))
}

/// Delete every output this tool wrote in `dir`: the files named in [`names`] and, in
/// `seed-N/` subdirectories, theirs (a seed directory goes too once nothing else is left in
/// it) — only in directories that hold a metarl run ([`holds_run`]). Anything else — a user's
/// notes, an unknown file, a `model.json` metarl did not write — stays. Returns what was
/// removed.
pub fn clear_outputs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    if !holds_run(dir) {
        return Ok(removed);
    }
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e
            .collect::<std::io::Result<Vec<_>>>()
            .map_err(|e| Error::io(dir, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(removed),
        Err(e) => return Err(Error::io(dir, e)),
    };
    // A shard trains its seeds holding only their own locks: a seed in training refuses the
    // whole clearing, before anything is removed.
    for entry in &entries {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if names::parse_seed_dir(&name).is_some() && path.is_dir() {
            if let Some(holder) = DirLock::holder(&path)? {
                return Err(Error::Locked {
                    lock: path.join(names::LOCK),
                    dir: path,
                    holder,
                });
            }
        }
    }
    for entry in entries {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        let kind = entry.file_type().map_err(|e| Error::io(&path, e))?;
        if kind.is_dir() && names::parse_seed_dir(&name).is_some() {
            removed.extend(clear_outputs(&path)?);
            removed.extend(remove_lone_run_info(&path)?);
            if std::fs::remove_dir(&path).is_ok() {
                removed.push(path);
            }
        } else if kind.is_file() && names::is_output(&name) {
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
            removed.push(path);
        }
    }
    Ok(removed)
}

/// A seed that diverged before its first checkpoint keeps only the `run.json` that says so:
/// metarl's (it says who wrote it) when there is no `model.json` beside it.
fn remove_lone_run_info(seed_dir: &Path) -> Result<Option<PathBuf>> {
    #[derive(serde::Deserialize)]
    struct Stamp {
        written_by: String,
    }
    let path = seed_dir.join(names::RUN_INFO);
    let ours = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<Stamp>(&t).ok())
        .is_some_and(|s| s.written_by.starts_with("metarl"));
    if !ours || seed_dir.join(names::MODEL).exists() {
        return Ok(None);
    }
    std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
    Ok(Some(path))
}

/// The text of `path`, or `None` when there is no such file.
pub fn read_if_present(path: &Path) -> Result<Option<String>> {
    match std::fs::read_to_string(path) {
        Ok(t) => Ok(Some(t)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// Whether `dir` holds a study written by this tool (a `study-plan.json` of ours).
pub fn holds_study(dir: &Path) -> bool {
    #[derive(serde::Deserialize)]
    struct Stamp {
        format_version: u32,
        seeds: Vec<u64>,
        contexts: Vec<String>,
    }
    std::fs::read_to_string(dir.join(names::STUDY_PLAN))
        .ok()
        .and_then(|t| serde_json::from_str::<Stamp>(&t).ok())
        .is_some_and(|s| s.format_version > 0 && !s.seeds.is_empty() && !s.contexts.is_empty())
}

/// Delete every output `study --vary` wrote in `dir`: each value's study (`dirs`, relative;
/// [`clear_study`], the directory going once empty), then its top-level files
/// ([`names::VARY_FILES`], the plan last). Nothing when `dir` holds no vary plan.
pub fn clear_vary(dir: &Path, dirs: &[String]) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    let plan = dir.join(names::VARY_PLAN);
    if !plan.is_file() {
        return Ok(removed);
    }
    for d in dirs {
        let sub = dir.join(d);
        if sub.is_dir() && !sub.is_symlink() && holds_study(&sub) {
            removed.extend(clear_study(&sub)?);
            if std::fs::remove_dir(&sub).is_ok() {
                removed.push(sub);
            }
        }
    }
    for name in [names::VARY_JSON, names::STUDY_REPORT, names::VARY_PLAN] {
        let path = dir.join(name);
        if path.is_file() {
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
            removed.push(path);
        }
    }
    Ok(removed)
}

/// Delete every output a study wrote in `dir` — its top-level files ([`names::STUDY_FILES`],
/// temporaries) and, in each mode directory ([`names::STUDY_MODES`]) that holds a metarl run,
/// that run's outputs ([`clear_outputs`]; the directory goes once empty) — only when `dir`
/// holds a study ([`holds_study`]). Anything else stays. Returns what was removed.
pub fn clear_study(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    if !holds_study(dir) {
        return Ok(removed);
    }
    for mode in names::STUDY_MODES {
        let sub = dir.join(mode);
        if sub.is_dir() && !sub.is_symlink() {
            removed.extend(clear_outputs(&sub)?);
            if std::fs::remove_dir(&sub).is_ok() {
                removed.push(sub);
            }
        }
    }
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        let is_file = entry
            .file_type()
            .map_err(|e| Error::io(&path, e))?
            .is_file();
        // The plan goes last: until then the directory is still recognised as a study.
        if is_file
            && name != names::STUDY_PLAN
            && (names::STUDY_FILES.contains(&name.as_str()) || names::is_temp(&name))
        {
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
            removed.push(path);
        }
    }
    let plan = dir.join(names::STUDY_PLAN);
    std::fs::remove_file(&plan).map_err(|e| Error::io(&plan, e))?;
    removed.push(plan);
    Ok(removed)
}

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

#[cfg(test)]
#[path = "fsio_tests.rs"]
mod tests;
