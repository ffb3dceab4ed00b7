//! Run directories and checkpoints (`model.json`).
//!
//! A run is a directory holding `model.json` (format version, resolved config, seed, every
//! network's parameters, the training summary) and its CSV/SVG outputs. Every file is written
//! atomically: a temporary file in the same directory, fsync, rename.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{names, write_atomic};
use crate::nn::Params;
use crate::train::{TrainSummary, Trainer, TrainerState};

/// Bumped whenever the checkpoint layout changes. Version 1 (wall-clock fields inside) is
/// read and migrated.
pub const FORMAT_VERSION: u32 = 2;
/// The checkpoint's file name inside a run directory.
pub const MODEL_FILE: &str = names::MODEL;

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

    /// Write `model.json` into `dir` atomically, after checking that it reads back: a run
    /// never leaves a checkpoint that `eval` or `--resume` would reject.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let bad = |message: String| Error::Checkpoint {
            path: dir.join(MODEL_FILE),
            message,
        };
        let json =
            serde_json::to_string(self).map_err(|e| bad(format!("cannot serialise: {e}")))?;
        match Checkpoint::from_json(&json) {
            Ok(back) if back == *self => {}
            Ok(_) => {
                return Err(bad(
                    "internal error: the checkpoint does not read back equal".into(),
                ))
            }
            Err(e) => {
                return Err(bad(format!(
                    "internal error: the checkpoint would not read back: {e}"
                )))
            }
        }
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
        let mut value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            if e.is_eof() {
                format!("truncated JSON ({e})")
            } else {
                format!("not valid JSON ({e})")
            }
        })?;
        match value.get("format_version").and_then(|v| v.as_u64()) {
            Some(v) if v == FORMAT_VERSION as u64 => {}
            Some(1) => migrate_v1(&mut value),
            Some(v) => {
                return Err(format!(
                    "format version {v}, this metarl reads versions 1 to {FORMAT_VERSION}; \
                     retrain with `metarl train --config FILE`"
                ))
            }
            None => return Err("no `format_version`: not a metarl checkpoint".into()),
        }
        let ck: Checkpoint = serde_path_to_error::deserialize(value)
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

/// Version 1 kept wall-clock fields in the checkpoint and wrote an absent best score as `null`;
/// drop the former (timings now live in `run.json`) and read the latter as "none".
fn migrate_v1(v: &mut serde_json::Value) {
    v["format_version"] = FORMAT_VERSION.into();
    if let Some(summary) = v.get_mut("summary").and_then(|s| s.as_object_mut()) {
        summary.remove("wall_s");
        summary.remove("eval_s");
    }
    if let Some(state) = v.get_mut("state").and_then(|s| s.as_object_mut()) {
        state.remove("wall_s");
        state.remove("eval_seconds");
        if let Some(history) = state.get_mut("history").and_then(|h| h.as_array_mut()) {
            for record in history.iter_mut().filter_map(|r| r.as_object_mut()) {
                record.remove("wall_s");
            }
        }
    }
}
