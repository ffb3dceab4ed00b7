//! Checkpoints (`model.json`): format version, resolved config, seed, every network's
//! parameters by name, the trainer's state (for `--resume`) and, once finished, the summary.
//! The same config and seed give the same bytes; timings live in `run.json`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::config::{AlgorithmKind, Config, ContextKind, EncoderKind, Method};
use crate::error::{Error, Result};
use crate::fsio::{names, write_atomic};
use crate::nn::{Mlp, Params};
use crate::train::trainer::load_network;
use crate::train::{TrainSummary, Trainer, TrainerState};

/// Bumped whenever the checkpoint layout changes. Version 1 (metarl 0.1's first layout) is
/// read and migrated.
pub const FORMAT_VERSION: u32 = 2;
/// The checkpoint's file name inside a run directory.
pub const MODEL_FILE: &str = names::MODEL;

/// One network: its name, layer widths and flat parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkParams {
    pub name: String,
    pub sizes: Vec<usize>,
    pub params: Vec<f64>,
}

impl NetworkParams {
    fn of(name: &str, net: &Mlp) -> NetworkParams {
        NetworkParams {
            name: name.into(),
            sizes: net.sizes(),
            params: net.flat_params(),
        }
    }
}

/// The contents of `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    pub format_version: u32,
    /// `metarl <version>` that wrote it.
    pub written_by: String,
    pub seed: u64,
    /// Only the method's own fields ([`crate::config::method_fields::recorded`]).
    #[serde(serialize_with = "crate::config::method_fields::serialize_recorded")]
    pub config: Config,
    /// The agent's networks, then the training objectives' heads.
    pub networks: Vec<NetworkParams>,
    /// Present once training has finished.
    pub summary: Option<TrainSummary>,
    /// Optimizer, RNG and counters, for `metarl train --resume`.
    pub state: Option<TrainerState>,
}

impl Checkpoint {
    /// A checkpoint of a trainer: every network it learns, and its resumable state.
    pub fn of(trainer: &Trainer, summary: Option<TrainSummary>) -> Self {
        Checkpoint {
            format_version: FORMAT_VERSION,
            written_by: format!("metarl {}", env!("CARGO_PKG_VERSION")),
            seed: trainer.seed,
            config: trainer.config.clone(),
            networks: trainer
                .networks()
                .into_iter()
                .map(|(n, net)| NetworkParams::of(n, net))
                .collect(),
            summary,
            state: Some(trainer.state().clone()),
        }
    }

    /// `(name, sizes, params)` of every stored network.
    pub fn network_table(&self) -> Vec<(String, Vec<usize>, Vec<f64>)> {
        self.networks
            .iter()
            .map(|n| (n.name.clone(), n.sizes.clone(), n.params.clone()))
            .collect()
    }

    /// The agent, after checking the stored shapes against the stored config.
    pub fn agent(&self) -> std::result::Result<Agent, String> {
        // Shapes only: every parameter is overwritten below.
        let mut agent = Agent::new(&self.config, 0);
        let table = self.network_table();
        for (name, net) in agent.networks_mut() {
            load_network(name, net, &table)?;
        }
        if !agent.all_finite() {
            return Err("a parameter is NaN or infinite".into());
        }
        Ok(agent)
    }

    /// A trainer that continues this checkpoint's run.
    pub fn trainer(&self) -> std::result::Result<Trainer, String> {
        let state = self
            .state
            .clone()
            .ok_or("no training state to resume from")?;
        Trainer::resume(self.config.clone(), self.seed, &self.network_table(), state)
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
        // A current checkpoint reads in one plain pass (what every save's read-back and every
        // load costs: ~4 ms for a 1.6 MB model.json, where the careful path below takes ~7).
        // Anything else goes the careful way, for its migration or its message.
        let mut ck = match serde_json::from_str::<Checkpoint>(text) {
            Ok(ck) if ck.format_version == FORMAT_VERSION => ck,
            _ => Checkpoint::parse_carefully(text)?,
        };
        ck.read_unembedded_gru();
        ck.forget_unused_encoder();
        ck.forget_unused_objectives();
        ck.config
            .validate()
            .map_err(|e| format!("stored config: {e}"))?;
        ck.agent()?;
        if ck.state.is_some() && ck.config.train.algorithm != AlgorithmKind::Sac {
            // Everything a resume would check: networks, optimizers, best parameters (a SAC
            // run is not resumable: `trainer` says so).
            ck.trainer()?;
        }
        Ok(ck)
    }

    /// A GRU encoder once used only the last `encoder_hidden` width (the others were ignored);
    /// they are now an embedding before it. A checkpoint with several widths and no embedding
    /// network was written that way: its config now says so, and it loads as it ran.
    fn read_unembedded_gru(&mut self) {
        let names: Vec<&str> = self.networks.iter().map(|n| n.name.as_str()).collect();
        if unembedded_gru(&self.config, &names) {
            let a = &mut self.config.agent;
            a.encoder_hidden.drain(..a.encoder_hidden.len() - 1);
        }
        self.config.reset_inapplicable_weights();
    }

    /// A context-free run (`agent.context = "none"`, or MAML) once built, stored and optimised
    /// an encoder it never used (its gradients were 0), first in parameter order; it has none
    /// now. Its networks, its optimizers' moments and its best parameters lose those entries,
    /// and the run loads, evaluates and resumes as it ran (tested with files of that layout).
    fn forget_unused_encoder(&mut self) {
        let a = &self.config.agent;
        let free = match a.method {
            Method::Maml => true,
            Method::Context => a.context == ContextKind::None,
            Method::Rl2 | Method::Flap => false,
        };
        if !free {
            return;
        }
        let n = self.drop_networks(|net| net.name.starts_with("encoder"));
        if n == 0 {
            return;
        }
        if let Some(state) = &mut self.state {
            for adam in std::iter::once(&mut state.adam).chain(state.warmup_adam.as_mut()) {
                for moments in [&mut adam.m, &mut adam.v] {
                    moments.drain(..n.min(moments.len()));
                }
            }
            if let Some(best) = &mut state.best {
                best.agent.drain(..n.min(best.agent.len()));
            }
        }
    }

    /// A context-free run once built and stored the context objectives' heads (and a warm-up
    /// optimizer for them) though its `z` was 0; it builds none now. Its networks lose those
    /// heads, its optimizer their moments (the last entries: the heads follow the agent), and
    /// the warm-up optimizer goes: the run loads and evaluates as it ran (tested with files of
    /// that layout).
    fn forget_unused_objectives(&mut self) {
        let a = &self.config.agent;
        if !(a.method == Method::Context && a.context == ContextKind::None) {
            return;
        }
        let n =
            self.drop_networks(|net| crate::objectives::HEAD_NAMES.contains(&net.name.as_str()));
        if let Some(state) = &mut self.state {
            for moments in [&mut state.adam.m, &mut state.adam.v] {
                moments.truncate(moments.len().saturating_sub(n));
            }
            state.warmup_adam = None;
        }
    }

    /// Remove the stored networks `unused` picks; returns how many parameters they held.
    fn drop_networks(&mut self, unused: impl Fn(&NetworkParams) -> bool) -> usize {
        let n = self
            .networks
            .iter()
            .filter(|net| unused(net))
            .map(|net| net.params.len())
            .sum();
        self.networks.retain(|net| !unused(net));
        n
    }

    /// Parse with errors that name the field's path. The version is checked before the layout,
    /// so an old file gets the useful message: only the version is read first (everything else
    /// skipped), then the current layout straight into its types; an old one goes through a
    /// JSON value to be migrated.
    fn parse_carefully(text: &str) -> std::result::Result<Checkpoint, String> {
        #[derive(Deserialize)]
        struct Version {
            format_version: Option<serde_json::Value>,
        }
        let version: Version = serde_json::from_str(text).map_err(|e| {
            if e.is_eof() {
                format!("truncated JSON ({e})")
            } else {
                format!("not valid JSON ({e})")
            }
        })?;
        let path_err = |e: serde_path_to_error::Error<serde_json::Error>| {
            format!("{}: {}", e.path(), e.inner())
        };
        let ck: Checkpoint = match version.format_version.as_ref().and_then(|v| v.as_u64()) {
            Some(v) if v == FORMAT_VERSION as u64 => {
                let mut de = serde_json::Deserializer::from_str(text);
                serde_path_to_error::deserialize(&mut de).map_err(path_err)?
            }
            Some(1) => {
                let mut value: serde_json::Value =
                    serde_json::from_str(text).map_err(|e| format!("not valid JSON ({e})"))?;
                migrate_v1(&mut value);
                serde_path_to_error::deserialize(value).map_err(path_err)?
            }
            Some(v) => {
                return Err(format!(
                    "format version {v}, this metarl reads versions 1 to {FORMAT_VERSION}; \
                     retrain with `metarl train --config FILE`"
                ))
            }
            None => return Err("no `format_version`: not a metarl checkpoint".into()),
        };
        Ok(ck)
    }
}

/// Whether a config with these stored networks is a GRU encoder written when only the last
/// `encoder_hidden` width counted: the GRU's gates are stored (an oracle's flat encoder is not
/// a GRU), its embedding is not, and there are widths to drop.
pub fn unembedded_gru(config: &Config, networks: &[&str]) -> bool {
    config.agent.encoder == EncoderKind::Gru
        && config.agent.encoder_hidden.len() > 1
        && networks.contains(&"encoder-gru-z")
        && !networks.contains(&"encoder-gru-embed")
}

/// Version 1 stored the encoder and policy as two fields and the aux head inside the state,
/// kept wall-clock fields in the checkpoint, and wrote an absent best score as `null`. Move
/// the networks into the named list, drop the clocks (timings now live in `run.json`), and
/// join the best parameters into one vector.
fn migrate_v1(v: &mut serde_json::Value) {
    use serde_json::{json, Value};
    v["format_version"] = FORMAT_VERSION.into();
    let Some(obj) = v.as_object_mut() else {
        return;
    };
    let mut networks = Vec::new();
    for name in ["encoder", "policy"] {
        if let Some(Value::Object(mut net)) = obj.remove(name) {
            net.insert("name".into(), name.into());
            networks.push(Value::Object(net));
        }
    }
    let latent = obj
        .get("config")
        .and_then(|c| c.pointer("/agent/latent_dim"))
        .and_then(Value::as_u64)
        .unwrap_or(8) as usize;
    if let Some(summary) = obj.get_mut("summary").and_then(|s| s.as_object_mut()) {
        summary.remove("wall_s");
        summary.remove("eval_s");
    }
    if let Some(state) = obj.get_mut("state").and_then(|s| s.as_object_mut()) {
        state.remove("wall_s");
        state.remove("eval_seconds");
        if let Some(Value::Array(head)) = state.remove("aux_head") {
            let k = head.len() / (latent + 1);
            networks
                .push(json!({"name": "param-regression", "sizes": [latent, k], "params": head}));
        }
        if let Some(history) = state.get_mut("history").and_then(|h| h.as_array_mut()) {
            for record in history.iter_mut().filter_map(|r| r.as_object_mut()) {
                record.remove("wall_s");
            }
        }
        if let Some(best) = state.get_mut("best").and_then(|b| b.as_object_mut()) {
            let mut agent = Vec::new();
            for part in ["encoder", "policy"] {
                if let Some(Value::Array(p)) = best.remove(part) {
                    agent.extend(p);
                }
            }
            best.insert("agent".into(), Value::Array(agent));
        }
    }
    obj.insert("networks".into(), Value::Array(networks));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::trainer::tests::small_config;

    /// A GRU checkpoint written when only the last `encoder_hidden` width counted (no
    /// embedding network) loads as it ran: its config reads that one width, its networks load.
    #[test]
    fn an_unembedded_gru_checkpoint_loads_as_it_ran() {
        let mut config = small_config();
        config.agent.encoder = EncoderKind::Gru;
        config.agent.encoder_hidden = vec![12];
        let t = Trainer::new(config, 3);
        let mut old = serde_json::to_value(Checkpoint::of(&t, None)).unwrap();
        old["config"]["agent"]["encoder_hidden"] = serde_json::json!([40, 12]);
        let ck = Checkpoint::from_json(&old.to_string()).unwrap();
        assert_eq!(ck.config.agent.encoder_hidden, [12]);
        assert_eq!(ck.agent().unwrap().flat_params(), t.agent.flat_params());
        // With its embedding stored, the same widths are the current layout: nothing changes.
        let mut config = small_config();
        config.agent.encoder = EncoderKind::Gru;
        config.agent.encoder_hidden = vec![40, 12];
        let t = Trainer::new(config, 3);
        let ck = Checkpoint::from_json(&serde_json::to_string(&Checkpoint::of(&t, None)).unwrap());
        assert_eq!(ck.unwrap().config.agent.encoder_hidden, [40, 12]);
        // An oracle context stores a flat encoder whatever agent.encoder says: not a GRU's.
        let mut config = small_config();
        config.agent.encoder = EncoderKind::Gru;
        config.agent.encoder_hidden = vec![40, 12];
        config.agent.context = crate::config::ContextKind::Oracle;
        let t = Trainer::new(config, 3);
        let ck = Checkpoint::from_json(&serde_json::to_string(&Checkpoint::of(&t, None)).unwrap());
        assert_eq!(ck.unwrap().config.agent.encoder_hidden, [40, 12]);
    }

    /// A weight that had no effect (a KL weight without PEARL) was accepted before it was
    /// refused: a stored config reads it as its default, and the checkpoint loads.
    #[test]
    fn a_stored_inapplicable_weight_reads_as_its_default() {
        let t = Trainer::new(small_config(), 3);
        let mut old = serde_json::to_value(Checkpoint::of(&t, None)).unwrap();
        old["config"]["train"]["kl_weight"] = serde_json::json!(0.0);
        old["config"]["train"]["probe_entropy"] = serde_json::json!(0.5);
        let ck = Checkpoint::from_json(&old.to_string()).unwrap();
        assert_eq!(ck.config.train.kl_weight, 0.1);
        assert_eq!(ck.config.train.probe_entropy, 0.0);
    }
}
