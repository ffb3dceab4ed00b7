//! What the tool may delete: only the file names in [`names`](super::names), inside
//! directories it recognises as its runs, studies and `--vary` studies.

use std::path::{Path, PathBuf};

use super::lock::DirLock;
use super::names;
use crate::error::{Error, Result};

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
