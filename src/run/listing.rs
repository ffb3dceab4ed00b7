//! What `metarl runs` lists: every run under a directory, one [`RunRow`] each — a single run
//! (`model.json`) or a multi-seed run (`seeds.json` with `seed-N/`, one row for all its seeds).
//! Read-only and fast: checkpoints are read without their parameters, nothing is evaluated,
//! no lock is taken. A run that cannot be read is a row naming its problem, never an error of
//! the whole listing.

use std::path::{Path, PathBuf};

use serde::de::IgnoredAny;
use serde::Deserialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::names;
use crate::run::info::{parse_rfc3339, RunInfo, Session, Status};
use crate::run::seeds::{seed_mismatch, SeedsPlan};

/// One run as listed.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    pub path: PathBuf,
    pub config: Option<String>,
    /// Planned seeds (one for a single run).
    pub seeds: Vec<u64>,
    /// `agent.context`, `agent.method`, `train.algorithm`.
    pub mode: Option<Mode>,
    /// Seeds that finished solved.
    pub solved: usize,
    /// Seeds that finished training.
    pub finished: usize,
    /// Median over solved seeds of the episodes to solve.
    pub episodes_to_solve: Option<f64>,
    /// Minimum over unseen variants of the run's own context's mean return (of the seed means,
    /// for a multi-seed run), from the run's latest greedy unseen evaluation.
    pub worst_unseen: Option<f64>,
    /// The evaluation file `worst_unseen` comes from.
    pub worst_unseen_file: Option<String>,
    pub status: String,
    /// When the first session started and the last one ended (RFC 3339 UTC).
    pub started: Option<String>,
    pub ended: Option<String>,
    /// Seconds since the last session ended (since it started, while it runs).
    pub age_s: Option<u64>,
    /// What could not be read, each naming its file.
    pub problems: Vec<String>,
}

/// How a run was trained.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    pub context: String,
    pub method: String,
    pub algorithm: String,
}

impl Mode {
    fn of(c: &Config) -> Mode {
        let algorithm = serde_json::to_value(c.train.algorithm)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default();
        Mode {
            context: c.agent.context.as_str().into(),
            method: c.agent.method.as_str().into(),
            algorithm,
        }
    }

    /// `learned/reinforce`, `oracle/ppo`, `rl2/reinforce`, `maml/reinforce`: the context for
    /// the context method, else the method (with its context when not the learned one).
    pub fn compact(&self) -> String {
        let head = match (self.method.as_str(), self.context.as_str()) {
            ("context", c) => c.to_string(),
            (m, "learned") => m.to_string(),
            (m, c) => format!("{m}:{c}"),
        };
        format!("{head}/{}", self.algorithm)
    }
}

/// Every run under `dir` (`dir` itself when it is one), sorted by path. A missing `dir` is an
/// error; anything unreadable below it is a row with a problem.
pub fn list_runs(dir: &Path, now: u64) -> Result<Vec<RunRow>> {
    let meta = std::fs::metadata(dir).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Error::Usage(format!(
            "{}: no such directory; runs are written to runs/ by `metarl train`",
            dir.display()
        )),
        _ => Error::io(dir, e),
    })?;
    if !meta.is_dir() {
        return Err(Error::Usage(format!(
            "{}: not a directory; pass the directory that holds the runs",
            dir.display()
        )));
    }
    let mut rows = Vec::new();
    walk(dir, now, &mut rows);
    rows.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(rows)
}

/// A run directory becomes a row; any other directory is searched (symbolic links are not
/// followed, so a loop cannot trap the walk).
fn walk(dir: &Path, now: u64, rows: &mut Vec<RunRow>) {
    if dir.join(names::MODEL).exists() {
        rows.push(single(dir, now));
        return;
    }
    if dir.join(names::SEEDS_PLAN).exists() || dir.join(names::SEEDS_CSV).exists() {
        rows.push(multi(dir, now));
        return;
    }
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => {
            let mut row = RunRow::empty(dir);
            row.status = "unreadable".into();
            row.problems
                .push(format!("{}: cannot read the directory: {e}", dir.display()));
            rows.push(row);
            return;
        }
    };
    let mut subdirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| e.path())
        .collect();
    subdirs.sort();
    // Seed directories without a plan: a multi-seed run whose seeds.json is missing.
    if subdirs.iter().any(|d| {
        d.file_name()
            .and_then(|n| names::parse_seed_dir(&n.to_string_lossy()))
            .is_some()
            && d.join(names::MODEL).exists()
    }) {
        rows.push(multi(dir, now));
        return;
    }
    for d in subdirs {
        walk(&d, now, rows);
    }
}

impl RunRow {
    fn empty(path: &Path) -> RunRow {
        RunRow {
            path: path.to_path_buf(),
            config: None,
            seeds: Vec::new(),
            mode: None,
            solved: 0,
            finished: 0,
            episodes_to_solve: None,
            worst_unseen: None,
            worst_unseen_file: None,
            status: String::new(),
            started: None,
            ended: None,
            age_s: None,
            problems: Vec::new(),
        }
    }

    /// Session times and age from `run.json`.
    fn set_times(&mut self, info: &RunInfo, now: u64) {
        self.started = info.sessions.first().map(|s| s.started.clone());
        if let Some(last) = info.sessions.last() {
            self.ended = last.ended.clone();
            let since = last.ended.as_deref().unwrap_or(&last.started);
            self.age_s = parse_rfc3339(since).map(|t| now.saturating_sub(t));
        }
    }
}

/// The parts of `model.json` a listing needs; the parameters are skipped unparsed.
#[derive(Deserialize)]
struct ModelHead {
    format_version: u32,
    seed: u64,
    config: Config,
    summary: Option<SummaryHead>,
    #[serde(default)]
    state: Option<IgnoredAny>,
}

#[derive(Deserialize)]
struct SummaryHead {
    solved: bool,
    episodes: usize,
}

/// `DIR/model.json` without its parameters.
fn read_head(dir: &Path) -> std::result::Result<ModelHead, String> {
    let path = dir.join(names::MODEL);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let head: ModelHead = serde_json::from_str(&text)
        .map_err(|e| format!("{}: not a readable checkpoint ({e})", path.display()))?;
    if head.format_version == 0 || head.format_version > crate::run::checkpoint::FORMAT_VERSION {
        return Err(format!(
            "{}: format version {}, this metarl reads 1 to {}",
            path.display(),
            head.format_version,
            crate::run::checkpoint::FORMAT_VERSION
        ));
    }
    Ok(head)
}

/// What one trained directory (a single run or one seed) says of itself.
struct SeedState {
    solved: bool,
    finished: bool,
    episodes: usize,
    status: Status,
}

/// Its status: finished when the checkpoint holds a summary, else the last session's (a
/// "running" session whose process is gone is "killed"), else "checkpointed".
fn seed_state(head: &ModelHead, info: Option<&RunInfo>) -> (SeedState, Option<&'static str>) {
    let last = info.and_then(|i| i.sessions.last());
    let (status, word) = match (&head.summary, last) {
        (Some(_), _) => (Status::Finished, None),
        (None, Some(s)) => (live(s), None),
        (None, None) if head.state.is_some() => (Status::Interrupted, Some("checkpointed")),
        (None, None) => (Status::Failed, Some("no training state")),
    };
    let state = SeedState {
        solved: head.summary.as_ref().is_some_and(|s| s.solved),
        finished: head.summary.is_some(),
        episodes: head.summary.as_ref().map_or(0, |s| s.episodes),
        status,
    };
    (state, word)
}

/// A session's status, with a "running" one whose process (on this host) is gone as killed.
fn live(s: &Session) -> Status {
    if s.status == Status::Running
        && s.host.hostname == crate::fsio::hostname()
        && Path::new("/proc/self").exists()
        && !Path::new(&format!("/proc/{}", s.pid)).exists()
    {
        return Status::Killed;
    }
    s.status
}

fn status_word(s: Status) -> &'static str {
    match s {
        Status::Running => "running",
        Status::Finished => "finished",
        Status::Interrupted => "interrupted",
        Status::Diverged => "diverged",
        Status::Failed => "failed",
        Status::Killed => "killed",
    }
}

fn single(dir: &Path, now: u64) -> RunRow {
    let mut row = RunRow::empty(dir);
    let info = RunInfo::load(dir);
    if let Some(i) = &info {
        row.set_times(i, now);
    } else if dir.join(names::RUN_INFO).exists() {
        row.problems.push(format!(
            "{}: unreadable",
            dir.join(names::RUN_INFO).display()
        ));
    }
    let head = match read_head(dir) {
        Ok(h) => h,
        Err(e) => {
            row.status = "broken".into();
            row.problems.push(e);
            return row;
        }
    };
    row.config = Some(head.config.name.clone());
    row.mode = Some(Mode::of(&head.config));
    row.seeds = vec![head.seed];
    let (s, word) = seed_state(&head, info.as_ref());
    row.solved = usize::from(s.solved);
    row.finished = usize::from(s.finished);
    row.episodes_to_solve = s.solved.then_some(s.episodes as f64);
    row.status = word.unwrap_or(status_word(s.status)).into();
    worst_unseen(dir, "mean", &mut row);
    row
}

fn multi(dir: &Path, now: u64) -> RunRow {
    let mut row = RunRow::empty(dir);
    let plan = match SeedsPlan::load(dir) {
        Ok(Some(p)) => Some(p),
        Ok(None) => None,
        Err(e) => {
            row.problems.push(e.to_string());
            None
        }
    };
    let seeds: Vec<u64> = match &plan {
        Some(p) => p.seeds.clone(),
        // No plan (an older layout, or a broken one): the seed directories present.
        None => {
            let mut s: Vec<u64> = std::fs::read_dir(dir)
                .map(|rd| {
                    rd.filter_map(|e| e.ok())
                        .filter_map(|e| names::parse_seed_dir(&e.file_name().to_string_lossy()))
                        .collect()
                })
                .unwrap_or_default();
            s.sort_unstable();
            if row.problems.is_empty() {
                row.problems.push(format!(
                    "{}: missing; seeds taken from the seed-N directories",
                    dir.join(names::SEEDS_PLAN).display()
                ));
            }
            s
        }
    };
    if let Some(p) = &plan {
        row.config = Some(p.config.name.clone());
        row.mode = Some(Mode::of(&p.config));
    }
    let mut episodes = Vec::new();
    let (mut diverged, mut running, mut seed_ends) = (false, false, Vec::new());
    for &seed in &seeds {
        let sdir = dir.join(names::seed_dir(seed));
        if !sdir.join(names::MODEL).exists() {
            // A seed that diverged before its first checkpoint keeps only its run.json.
            let info = RunInfo::load(&sdir);
            if info
                .as_ref()
                .and_then(|i| i.sessions.last())
                .map(|s| s.status)
                == Some(Status::Diverged)
            {
                diverged = true;
                row.problems.push(diverged_seed(
                    &sdir,
                    seed,
                    "before its first checkpoint",
                    &seeds,
                ));
            }
            continue;
        }
        let head = match read_head(&sdir) {
            Ok(h) => h,
            Err(e) => {
                row.problems.push(e);
                continue;
            }
        };
        if let Some(why) = plan
            .as_ref()
            .and_then(|p| seed_mismatch(p, &sdir, seed, head.seed, &head.config))
        {
            row.problems.push(format!("seed {seed}: {why}"));
        }
        if row.config.is_none() {
            row.config = Some(head.config.name.clone());
            row.mode = Some(Mode::of(&head.config));
        }
        let info = RunInfo::load(&sdir);
        if let Some(t) = info.as_ref().and_then(last_time) {
            seed_ends.push(t);
        }
        let (s, _) = seed_state(&head, info.as_ref());
        row.solved += usize::from(s.solved);
        row.finished += usize::from(s.finished);
        if s.solved {
            episodes.push(s.episodes as f64);
        }
        if s.status == Status::Diverged {
            diverged = true;
            row.problems
                .push(diverged_seed(&sdir, seed, "in its last session", &seeds));
        }
        running |= s.status == Status::Running;
    }
    row.seeds = seeds;
    row.episodes_to_solve = crate::stats::median(&episodes);
    let info = RunInfo::load(dir);
    let top = info.as_ref().and_then(|i| i.sessions.last()).map(live);
    row.status = if row.finished == row.seeds.len() && !row.seeds.is_empty() {
        "finished"
    } else if running || top == Some(Status::Running) {
        "running"
    } else if diverged {
        "diverged"
    } else if let Some(t) = top.filter(|t| *t != Status::Finished) {
        // Interrupted, failed or killed: how the last session over all seeds ended.
        status_word(t)
    } else {
        // Seeds missing or unfinished with no session to say why (deleted, sharded).
        "incomplete"
    }
    .into();
    match &info {
        Some(i) => row.set_times(i, now),
        // No session of its own (seeds trained apart): the latest of its seeds'.
        None => {
            row.age_s = seed_ends.iter().max().map(|&t| now.saturating_sub(t));
        }
    }
    worst_unseen(dir, "mean_of_seed_means", &mut row);
    row
}

/// A diverged seed, what resuming it would do and what to run instead.
fn diverged_seed(sdir: &Path, seed: u64, when: &str, seeds: &[u64]) -> String {
    let run = sdir.parent().unwrap_or(sdir);
    crate::run::seeds::diverged_seeds_text(&format!("seed {seed}"), when, seeds, run)
}

/// When the last session of `info` ended (or started, while it runs), in Unix seconds.
fn last_time(info: &RunInfo) -> Option<u64> {
    let s = info.sessions.last()?;
    parse_rfc3339(s.ended.as_deref().unwrap_or(&s.started))
}

/// From the most recently written greedy, one-shot evaluation that includes the unseen
/// variants (`eval-unseen.csv`, `eval-train-unseen.csv`, ...): the minimum of `column` over
/// its unseen rows of the run's own context (`learned`, or `none`/`oracle` for those
/// modes), never of an ablated one.
fn worst_unseen(dir: &Path, column: &str, row: &mut RunRow) {
    let mut candidates: Vec<(std::time::SystemTime, String)> = Vec::new();
    for mask in 0u8..4 {
        let mut splits = vec!["unseen"];
        if mask & 1 != 0 {
            splits.push("train");
        }
        if mask & 2 != 0 {
            splits.push("custom");
        }
        let name = names::evaluation("eval", &splits, false, names::Tag::PLAIN, "csv");
        if let Ok(m) = std::fs::metadata(dir.join(&name)).and_then(|m| m.modified()) {
            candidates.push((m, name));
        }
    }
    let Some((_, name)) = candidates.into_iter().max() else {
        return;
    };
    match min_unseen(&dir.join(&name), column) {
        Ok(v) => {
            row.worst_unseen = v;
            row.worst_unseen_file = Some(name);
        }
        Err(e) => row.problems.push(e),
    }
}

fn min_unseen(path: &Path, column: &str) -> std::result::Result<Option<f64>, String> {
    let bad = |m: String| format!("{}: {m}", path.display());
    let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let header = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(value), Some(split)) = (col(column), col("split")) else {
        return Err(bad(format!("no `{column}` or `split` column")));
    };
    let context = col("context");
    let mut worst: Option<f64> = None;
    for rec in reader.records() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        if rec.get(split) != Some("unseen")
            || context.is_some_and(|c| matches!(rec.get(c), Some("random" | "zero" | "mismatched")))
        {
            continue;
        }
        let v: f64 = rec
            .get(value)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad(format!("a `{column}` value is not a number")))?;
        worst = Some(worst.map_or(v, |w| w.min(v)));
    }
    Ok(worst)
}

/// `45s`, `12m`, `5h`, `3d`: the largest whole unit.
pub fn age_text(secs: u64) -> String {
    match secs {
        s if s < 60 => format!("{s}s"),
        s if s < 3600 => format!("{}m", s / 60),
        s if s < 86_400 => format!("{}h", s / 3600),
        s => format!("{}d", s / 86_400),
    }
}

/// How `metarl runs --sort` orders rows (ties by path).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SortKey {
    Path,
    /// Most recent first.
    Age,
    Config,
    /// Fewest episodes to solve first; unsolved last.
    Episodes,
    /// Highest worst-unseen mean first; never evaluated last.
    Worst,
}

pub fn sort_rows(rows: &mut [RunRow], key: SortKey) {
    use std::cmp::Ordering;
    // `None` after every value.
    fn some_first<T: PartialOrd>(a: Option<T>, b: Option<T>) -> Ordering {
        match (a, b) {
            (Some(x), Some(y)) => x.partial_cmp(&y).unwrap_or(Ordering::Equal),
            (Some(_), None) => Ordering::Less,
            (None, Some(_)) => Ordering::Greater,
            (None, None) => Ordering::Equal,
        }
    }
    rows.sort_by(|a, b| {
        let first = match key {
            SortKey::Path => Ordering::Equal,
            SortKey::Age => some_first(a.age_s, b.age_s),
            SortKey::Config => some_first(a.config.as_ref(), b.config.as_ref()),
            SortKey::Episodes => some_first(a.episodes_to_solve, b.episodes_to_solve),
            SortKey::Worst => some_first(a.worst_unseen.map(|v| -v), b.worst_unseen.map(|v| -v)),
        };
        first.then_with(|| a.path.cmp(&b.path))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ages_read_compactly() {
        assert_eq!(age_text(59), "59s");
        assert_eq!(age_text(60), "1m");
        assert_eq!(age_text(7200), "2h");
        assert_eq!(age_text(86_400 * 3 + 5), "3d");
    }

    fn row(path: &str, episodes: Option<f64>, worst: Option<f64>, age: Option<u64>) -> RunRow {
        let mut r = RunRow::empty(Path::new(path));
        r.episodes_to_solve = episodes;
        r.worst_unseen = worst;
        r.age_s = age;
        r
    }

    #[test]
    fn sorting_puts_the_best_first_and_unknowns_last() {
        let mut rows = vec![
            row("a", None, Some(150.0), Some(30)),
            row("b", Some(400.0), None, None),
            row("c", Some(200.0), Some(190.0), Some(10)),
        ];
        let order = |rows: &[RunRow]| -> Vec<String> {
            rows.iter().map(|r| r.path.display().to_string()).collect()
        };
        sort_rows(&mut rows, SortKey::Episodes);
        assert_eq!(order(&rows), ["c", "b", "a"]);
        sort_rows(&mut rows, SortKey::Worst);
        assert_eq!(order(&rows), ["c", "a", "b"]);
        sort_rows(&mut rows, SortKey::Age);
        assert_eq!(order(&rows), ["c", "a", "b"]);
        sort_rows(&mut rows, SortKey::Path);
        assert_eq!(order(&rows), ["a", "b", "c"]);
    }
}
