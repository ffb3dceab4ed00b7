//! Run directories and checkpoints (`model.json`).
//!
//! A run is a directory holding `model.json` (format version, resolved config, seed, every
//! network's parameters, the training summary) and its CSV/SVG outputs. Every file is written
//! atomically: a temporary file in the same directory, fsync, rename.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::nn::Params;
use crate::train::{TrainSummary, Trainer, TrainerState};

/// Bumped whenever the checkpoint layout changes.
pub const FORMAT_VERSION: u32 = 1;
/// The checkpoint's file name inside a run directory.
pub const MODEL_FILE: &str = "model.json";
/// Where the latest run's directory is recorded.
pub const LATEST_FILE: &str = "runs/latest";

/// Layer widths and flat parameters of one network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkParams {
    pub sizes: Vec<usize>,
    pub params: Vec<f64>,
}

/// The contents of `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    pub format_version: u32,
    /// `metarl <version>` that wrote it.
    pub written_by: String,
    pub seed: u64,
    pub config: Config,
    pub encoder: NetworkParams,
    pub policy: NetworkParams,
    /// Present once training has finished.
    pub summary: Option<TrainSummary>,
    /// Optimizer, RNG and counters, for `metarl train --resume`.
    pub state: Option<TrainerState>,
}

impl Checkpoint {
    /// A checkpoint of a trainer: its agent, and its resumable state.
    pub fn of(trainer: &Trainer, summary: Option<TrainSummary>) -> Self {
        let mut ck = Checkpoint::new(&trainer.config, trainer.seed, &trainer.agent, summary);
        ck.state = Some(trainer.state());
        ck
    }

    pub fn new(config: &Config, seed: u64, agent: &Agent, summary: Option<TrainSummary>) -> Self {
        Checkpoint {
            format_version: FORMAT_VERSION,
            written_by: format!("metarl {}", env!("CARGO_PKG_VERSION")),
            seed,
            config: config.clone(),
            encoder: NetworkParams {
                sizes: agent.encoder.sizes(),
                params: agent.encoder.flat_params(),
            },
            policy: NetworkParams {
                sizes: agent.policy.sizes(),
                params: agent.policy.flat_params(),
            },
            summary,
            state: None,
        }
    }

    /// The agent, after checking the stored shapes against the stored config.
    pub fn agent(&self) -> std::result::Result<Agent, String> {
        let agent = Agent::from_flat(
            &self.config.agent,
            &self.encoder.params,
            &self.policy.params,
        )?;
        if agent.encoder.sizes() != self.encoder.sizes {
            return Err(format!(
                "encoder sizes {:?} do not match its config ({:?})",
                self.encoder.sizes,
                agent.encoder.sizes()
            ));
        }
        if agent.policy.sizes() != self.policy.sizes {
            return Err(format!(
                "policy sizes {:?} do not match its config ({:?})",
                self.policy.sizes,
                agent.policy.sizes()
            ));
        }
        if !agent.all_finite() {
            return Err("a parameter is NaN or infinite".into());
        }
        Ok(agent)
    }

    /// Write `model.json` into `dir` atomically.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let json = serde_json::to_string(self).map_err(|e| Error::Checkpoint {
            path: dir.join(MODEL_FILE),
            message: format!("cannot serialise: {e}"),
        })?;
        write_atomic(&dir.join(MODEL_FILE), json.as_bytes())
    }

    /// Read and check `DIR/model.json` (or the file itself when given one).
    pub fn load(run: &Path) -> Result<Checkpoint> {
        let path = if run.is_dir() {
            run.join(MODEL_FILE)
        } else {
            run.to_path_buf()
        };
        let bad = |message: String| Error::Checkpoint {
            path: path.clone(),
            message,
        };
        let bytes = std::fs::read(&path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => {
                bad("not found; train a model first with `metarl train --config FILE`".into())
            }
            _ => bad(format!("cannot read: {e}")),
        })?;
        let text = std::str::from_utf8(&bytes).map_err(|_| bad("not UTF-8 text".into()))?;
        Checkpoint::from_json(text).map_err(bad)
    }

    /// Parse and check a checkpoint's text: version, layout, stored config, shapes.
    pub fn from_json(text: &str) -> std::result::Result<Checkpoint, String> {
        if text.trim().is_empty() {
            return Err("empty file".into());
        }
        // Check the version before the layout, so an old file gets the useful message.
        let probe: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            if e.is_eof() {
                format!("truncated JSON ({e})")
            } else {
                format!("not valid JSON ({e})")
            }
        })?;
        match probe.get("format_version").and_then(|v| v.as_u64()) {
            Some(v) if v == FORMAT_VERSION as u64 => {}
            Some(v) => {
                return Err(format!(
                    "format version {v}, this metarl reads version {FORMAT_VERSION}; retrain"
                ))
            }
            None => return Err("no `format_version`: not a metarl checkpoint".into()),
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let ck: Checkpoint = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| format!("{}: {}", e.path(), e.inner()))?;
        ck.config
            .validate()
            .map_err(|e| format!("stored config: {e}"))?;
        ck.agent()?;
        if let Some(state) = &ck.state {
            let n = ck.encoder.params.len()
                + ck.policy.params.len()
                + state.aux_head.as_ref().map_or(0, Vec::len);
            if state.adam.m.len() != n || state.adam.v.len() != n {
                return Err(format!(
                    "state.adam: {} moment entries for {n} parameters",
                    state.adam.m.len()
                ));
            }
        }
        Ok(ck)
    }
}

/// Write `bytes` to `path` via a temporary file in the same directory, fsync, rename: readers
/// see the old file or the new one, never a partial one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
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

/// Record `run` as the latest run (in `runs/latest` under the working directory).
pub fn record_latest(run: &Path) -> Result<()> {
    let latest = Path::new(LATEST_FILE);
    if let Some(parent) = latest.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    let abs = std::fs::canonicalize(run).unwrap_or_else(|_| run.to_path_buf());
    write_atomic(latest, abs.to_string_lossy().as_bytes())
}

/// `--run DIR` when given, else the latest run; a clear message when there is none.
pub fn resolve_run(run: Option<&Path>) -> Result<PathBuf> {
    if let Some(r) = run {
        return Ok(r.to_path_buf());
    }
    match std::fs::read_to_string(LATEST_FILE) {
        Ok(s) if !s.trim().is_empty() => Ok(PathBuf::from(s.trim())),
        _ => Err(Error::Usage(
            "no run yet: train one first with `metarl train --config light-medium-heavy.json`, \
             or pass `--run DIR`"
                .into(),
        )),
    }
}
