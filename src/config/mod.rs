//! Experiment configuration: variants, agent shape, training and evaluation settings.
//!
//! A config is JSON. Every field but `train_variants` has a default; unknown fields are errors.
//! [`Config::load`] parses, then [`Config::validate`] checks every value section by section
//! ([`variants`], [`agent`], [`train`], [`eval`]), and both report the file and the field path
//! (`train_variants[1].params.cartpole().masspole`) of the first problem. [`fields`] is the reference of
//! every field, generated from these structs (`metarl config fields`, `metarl config show`).

pub mod agent;
mod check;
pub mod eval;
pub mod fields;
pub mod sac;
pub mod train;
pub mod variants;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use agent::{AgentConfig, Conditioning, ContextKind, EncoderKind, Method, ProbePolicy, Squash};
pub use eval::EvalConfig;
pub use sac::SacConfig;
pub use train::{AlgorithmKind, Baseline, InnerLoop, TrainConfig};
pub use variants::{ParamOverrides, ResolvedVariant, Split, Variant};
// Where the config's "did you mean" comes from (env, run and cli use it too).
pub use crate::hint::suggestion;

use crate::env::{EnvKind, EnvParams, ParamRef};
use crate::error::{Error, Result};

/// A whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Experiment name; the run directory defaults to `runs/<name>`.
    #[serde(default)]
    pub name: String,
    /// Seed of every random draw (overridden by `--seed`).
    #[serde(default)]
    pub seed: u64,
    /// Base CartPole parameters shared by every variant (Gymnasium's when absent).
    #[serde(default)]
    pub env: ParamOverrides,
    /// Variants the agent trains on.
    pub train_variants: Vec<Variant>,
    /// Held-out variants for zero-shot evaluation.
    #[serde(default)]
    pub unseen_variants: Vec<Variant>,
    #[serde(default)]
    pub agent: AgentConfig,
    #[serde(default)]
    pub train: TrainConfig,
    #[serde(default)]
    pub eval: EvalConfig,
}

/// An unseen variant whose every parameter is within this relative distance of a training
/// variant's (`|u − t| / max(|u|, |t|)`) draws a warning: 1%. The shipped configs' nearest
/// pair differs by 30% (`medium-rev-7`'s force_mag −7 against `medium-rev`'s −10), and a 1%
/// change of a pole's mass or length is within what one trained policy balances anyway.
pub const NEAR_RELATIVE: f64 = 0.01;

/// The largest relative difference over every parameter, and in which.
fn relative_distance(a: &EnvParams, b: &EnvParams) -> (f64, &'static str) {
    a.kind()
        .params()
        .map(|spec| {
            let (x, y) = (spec.get(a), spec.get(b));
            let scale = x.abs().max(y.abs());
            let d = if scale == 0.0 {
                0.0
            } else {
                (x - y).abs() / scale
            };
            (d, spec.name())
        })
        .fold((0.0, "none"), |m, d| if d.0 > m.0 { d } else { m })
}

/// Largest network pair (encoder + policy parameters).
pub const MAX_PARAMS: usize = 20_000_000;
/// Largest `eval.trials` (and `--trials`).
pub const MAX_TRIALS: usize = 100_000;
/// Largest `max_steps`: a batch keeps every step of its episodes in memory.
pub const MAX_EPISODE_STEPS: usize = 100_000;

impl Config {
    /// Resolve a bare name to `configs/NAME` when no such file exists here; adds `.json`
    /// when the name has no extension and the file without one does not exist.
    pub fn resolve_path(name: &Path) -> PathBuf {
        let mut candidates = vec![name.to_path_buf()];
        if name.extension().is_none() {
            candidates.push(name.with_extension("json"));
        }
        if name.components().count() == 1 {
            candidates.push(Path::new("configs").join(name));
            if name.extension().is_none() {
                candidates.push(Path::new("configs").join(name).with_extension("json"));
            }
        }
        candidates
            .iter()
            .find(|p| p.is_file())
            .cloned()
            .unwrap_or_else(|| name.to_path_buf())
    }

    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Config> {
        Config::load_with(path, &[])
    }

    /// [`Config::load`] with `--set` overrides (`train.learning_rate=0.01`,
    /// `agent.conditioning=film`) applied to the file's JSON before it is parsed and validated,
    /// so an override is checked exactly like the file.
    pub fn load_with(path: &Path, overrides: &[String]) -> Result<Config> {
        let bad = |message: String| Error::Config {
            path: path.to_path_buf(),
            message,
        };
        if path.is_dir() {
            return Err(bad("is a directory, expected a JSON file".into()));
        }
        let bytes = std::fs::read(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => bad(format!(
                "no such file (a bare name like `light-medium-heavy.json` is also looked up in \
                 ./configs/, relative to the current directory){}",
                nearest_config(path)
            )),
            _ => bad(format!("cannot read: {e}")),
        })?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| bad(format!("not UTF-8 text (byte {})", e.valid_up_to())))?;
        let text = if overrides.is_empty() {
            text.to_string()
        } else {
            let mut value: serde_json::Value = serde_json::from_str(text)
                .map_err(|e| bad(format!("not valid JSON ({e}); --set needs a valid file")))?;
            for o in overrides {
                apply_override(&mut value, o)
                    .map_err(|e| Error::Usage(format!("--set {o}: {e}")))?;
            }
            value.to_string()
        };
        let mut config = Config::from_json(&text).map_err(|e| {
            if overrides.is_empty() {
                bad(e)
            } else {
                // Positions point into the rewritten JSON, not the file: drop them.
                let e = match e.rfind(" at line ") {
                    Some(i) => e[..i].to_string(),
                    None => e,
                };
                bad(format!("{e} (after --set {})", overrides.join(" --set ")))
            }
        })?;
        if config.name.is_empty() {
            config.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into());
        }
        config.validate().map_err(|e| {
            if overrides.is_empty() {
                bad(e)
            } else {
                bad(format!("{e} (after --set {})", overrides.join(" --set ")))
            }
        })?;
        Ok(config)
    }

    /// Parse JSON text; the message names the field path and suggests a near key on typos.
    pub fn from_json(text: &str) -> std::result::Result<Config, String> {
        if text.trim().is_empty() {
            return Err("the file is empty; expected a JSON object with `train_variants`".into());
        }
        // serde would read a top-level array positionally; say what is expected instead.
        let trimmed = text.trim_start();
        if !trimmed.starts_with('{') {
            return Err(format!(
                "expected a JSON object with `train_variants`, found `{}`",
                trimmed.chars().take(20).collect::<String>()
            ));
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let mut config: Config = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| describe_wrong_kind(text, &e).unwrap_or_else(|| describe_parse(e)))?;
        // CartPole written out is CartPole by default: one config, one value (model.json
        // leaves the default out).
        if config.env.kind == Some(crate::env::EnvKind::CartPole) {
            config.env.kind = None;
        }
        de.end()
            .map_err(|e| format!("trailing characters after the JSON object: {e}"))?;
        Ok(config)
    }

    /// Every semantic check, section by section; `Err` is `"field.path: what is wrong"`.
    pub fn validate(&self) -> std::result::Result<(), String> {
        // Empty is allowed here: `load` names a config after its file.
        let name = self.name.as_str();
        if name.starts_with('.')
            || name.contains(['/', '\\'])
            || name.chars().any(char::is_control)
            || (name.trim().is_empty() && !name.is_empty())
        {
            return Err(format!(
                "name: `{}` must be a plain directory name (runs/<name>): no `/`, `\\` or leading `.`",
                self.name
            ));
        }
        let kind = self.kind();
        if !kind.trainable() {
            return Err(format!(
                "env.kind: \"{}\" can be simulated (metarl simulate) but not trained yet; the \
                 environments training runs are \"cartpole\" and \"pendulum\"",
                kind.name()
            ));
        }
        self.env
            .check(&EnvParams::default_of(kind))
            .map_err(|e| format!("env.{e}"))?;
        // Only a variant's ranges are drawn: one in `env` would train at its centre.
        if let Some(&(i, r)) = self.env.ranges(kind).first() {
            return Err(format!(
                "env.{0}: {r}: a range is drawn per variant, not in `env` (which holds the \
                 values every variant starts from): put it in the `params` of each variant \
                 that should vary, e.g. train_variants[0].params.{0}",
                ParamRef { kind, row: i }.name()
            ));
        }
        let base = self.base_params();
        self.validate_variants(&base)?;
        self.agent.validate()?;
        if self.agent.context == ContextKind::Oracle && self.hidden_params().is_empty() {
            return Err(
                "agent.context: an oracle reads the hidden parameters, but the training \
                        variants do not differ in any parameter"
                    .into(),
            );
        }
        self.train.validate(self.train_variants.len())?;
        self.validate_applicable_weights()?;
        self.validate_continuous()?;
        self.validate_sac()?;
        let t = &self.train;
        if t.algorithm == AlgorithmKind::Ppo {
            let set = [
                ("baseline", t.baseline != TrainConfig::default().baseline),
                ("baseline_per_variant", t.baseline_per_variant),
                ("baseline_loo", t.baseline_loo),
            ];
            if let Some((name, _)) = set.iter().find(|(_, on)| *on) {
                return Err(format!(
                    "train.{name}: REINFORCE's baseline, and train.algorithm is \"ppo\", whose \
                     value head is the baseline; remove train.{name}"
                ));
            }
        }
        if self.train.algorithm == AlgorithmKind::Ppo
            && self.agent.probe_policy == ProbePolicy::Learned
        {
            return Err(
                "train.algorithm: \"ppo\" does not train a learned probe policy yet; use \
                 agent.probe_policy \"random\" or \"zero-context\", or train.algorithm \
                 \"reinforce\""
                    .into(),
            );
        }
        if self.agent.method == Method::Rl2 {
            if self.train.algorithm == AlgorithmKind::Ppo {
                return Err("train.algorithm: RL² (agent.method \"rl2\") trains with \
                            \"reinforce\" only; PPO's value head reads (s, z) and RL² has no z"
                    .into());
            }
            self.validate_rl2_train()?;
        }
        if self.agent.method == Method::Maml {
            if self.train.algorithm == AlgorithmKind::Ppo {
                return Err("train.algorithm: MAML (agent.method \"maml\") adapts and \
                            meta-trains with \"reinforce\" only"
                    .into());
            }
            self.train.validate_maml()?;
        } else if let Some(path) = self.train.maml_fields_set() {
            return Err(format!(
                "{path}: only agent.method \"maml\" has an inner loop; set agent.method = \"maml\" \
                 or remove {path}"
            ));
        }
        self.eval.validate(&self.variants(true, true), &base)
    }

    /// A config stored before [`Config::validate_applicable_weights`] may hold a weight that
    /// had no effect; it reads as its default (the same run, bit for bit).
    pub fn reset_inapplicable_weights(&mut self) {
        let d = TrainConfig::default();
        if self.agent.encoder != EncoderKind::Pearl {
            self.train.kl_weight = d.kl_weight;
        }
        if self.agent.probe_policy != ProbePolicy::Learned {
            self.train.probe_weight = d.probe_weight;
            self.train.probe_entropy = d.probe_entropy;
        }
    }

    /// A weight of a network the run does not have is refused, not ignored: the KL is a PEARL
    /// encoder's, the probe terms a learned probe's. (Their defaults stay accepted, so that
    /// `study --vary agent.encoder=…` runs every encoder from one config.)
    fn validate_applicable_weights(&self) -> std::result::Result<(), String> {
        let (t, d, a) = (&self.train, TrainConfig::default(), &self.agent);
        if t.kl_weight != d.kl_weight && a.encoder != EncoderKind::Pearl {
            return Err(format!(
                "train.kl_weight: {} weighs the KL of a \"pearl\" encoder's posterior, and \
                 agent.encoder is \"{}\"; remove train.kl_weight or set agent.encoder = \"pearl\"",
                t.kl_weight,
                spelling(a.encoder)
            ));
        }
        for (field, set) in [
            ("probe_weight", t.probe_weight != d.probe_weight),
            ("probe_entropy", t.probe_entropy != d.probe_entropy),
        ] {
            if set && a.probe_policy != ProbePolicy::Learned {
                return Err(format!(
                    "train.{field}: weighs a learned probe's term, and agent.probe_policy is \
                     \"{}\"; remove train.{field} or set agent.probe_policy = \"learned\"",
                    spelling(a.probe_policy)
                ));
            }
        }
        Ok(())
    }

    /// What cannot take continuous actions yet, refused for a continuous `env.kind` with its
    /// field named: RL² and MAML (discrete heads), the learned probe policy (a softmax over
    /// two pushes) and the dynamics decoder (CartPole's transition layout).
    fn validate_continuous(&self) -> std::result::Result<(), String> {
        let kind = self.kind();
        if !kind.continuous() {
            return Ok(());
        }
        let (a, t) = (&self.agent, &self.train);
        let refused = [
            ("agent.method", a.method == Method::Rl2, "\"rl2\""),
            ("agent.method", a.method == Method::Maml, "\"maml\""),
            (
                "agent.probe_policy",
                a.probe_policy == ProbePolicy::Learned,
                "\"learned\"",
            ),
            (
                "train.decoder_weight",
                t.decoder_weight != 0.0,
                "a dynamics decoder",
            ),
        ];
        match refused.iter().find(|(_, on, _)| *on) {
            Some((field, _, what)) => Err(format!(
                "{field}: {what} does not take continuous actions yet, and env.kind \"{}\" \
                 has them; remove {field} (or set it to its default)",
                kind.name()
            )),
            None => Ok(()),
        }
    }

    /// SAC's section only with SAC; and under SAC, what it does not train yet is refused
    /// (RL², MAML, a learned probe, PEARL's posterior, the context objectives and their
    /// warm-up) with the field named.
    fn validate_sac(&self) -> std::result::Result<(), String> {
        let (a, t) = (&self.agent, &self.train);
        if t.algorithm != AlgorithmKind::Sac {
            if !t.sac.is_default() {
                return Err(format!(
                    "train.sac: SAC's settings, and train.algorithm is \"{}\"; set \
                     train.algorithm = \"sac\" or remove train.sac",
                    match t.algorithm {
                        AlgorithmKind::Ppo => "ppo",
                        _ => "reinforce",
                    }
                ));
            }
            return Ok(());
        }
        let refused = [
            (
                "agent.method",
                a.method == Method::Rl2,
                "agent.method \"rl2\"",
            ),
            (
                "agent.method",
                a.method == Method::Maml,
                "agent.method \"maml\"",
            ),
            (
                "agent.probe_policy",
                a.probe_policy == ProbePolicy::Learned,
                "a learned probe",
            ),
            (
                "train.aux_weight",
                t.aux_weight != 0.0,
                "a context objective",
            ),
            (
                "train.decoder_weight",
                t.decoder_weight != 0.0,
                "a context objective",
            ),
            (
                "train.context_warmup_updates",
                t.context_warmup_updates != 0,
                "a context warm-up",
            ),
            (
                "train.policy_gradient_to_encoder",
                !t.policy_gradient_to_encoder,
                "stopping the gradient at z (SAC's encoder learns from the critics' loss)",
            ),
        ];
        if let Some((field, _, what)) = refused.iter().find(|(_, on, _)| *on) {
            return Err(format!(
                "{field}: train.algorithm \"sac\" does not train {what} yet; remove {field} \
                 (or set it to its default)"
            ));
        }
        // The on-policy algorithms' settings mean nothing to SAC: refused, not ignored.
        let d = TrainConfig::default();
        let unused = [
            ("baseline", t.baseline != d.baseline),
            ("baseline_per_variant", t.baseline_per_variant),
            ("baseline_loo", t.baseline_loo),
            (
                "normalize_advantages",
                t.normalize_advantages != d.normalize_advantages,
            ),
            ("normalize_per_variant", t.normalize_per_variant),
            ("equal_variant_weight", t.equal_variant_weight),
            ("entropy_coef", t.entropy_coef != d.entropy_coef),
            ("grad_clip", t.grad_clip != d.grad_clip),
            ("value_hidden", t.value_hidden != d.value_hidden),
            ("gae_lambda", t.gae_lambda != d.gae_lambda),
            ("ppo_epochs", t.ppo_epochs != d.ppo_epochs),
            ("minibatches", t.minibatches != d.minibatches),
            ("clip", t.clip != d.clip),
            ("value_coef", t.value_coef != d.value_coef),
            ("value_trains_encoder", t.value_trains_encoder),
        ];
        match unused.iter().find(|(_, on)| *on) {
            Some((name, _)) => Err(format!(
                "train.{name}: a setting of REINFORCE or PPO, and train.algorithm is \"sac\" \
                 (its entropy is tuned by α, it clips no gradient, its critics are \
                 train.sac.critic_hidden); remove train.{name}"
            )),
            None => Ok(()),
        }
    }

    /// RL² trains by the policy gradient alone: the context objectives, their warm-up and the
    /// stop at `z` act on an encoder it does not have, so they are refused. (`kl_weight`,
    /// `probe_weight` and `probe_entropy` follow [`Config::validate_applicable_weights`].)
    fn validate_rl2_train(&self) -> std::result::Result<(), String> {
        let t = &self.train;
        let unused = [
            ("aux_weight", t.aux_weight != 0.0),
            ("decoder_weight", t.decoder_weight != 0.0),
            ("context_warmup_updates", t.context_warmup_updates != 0),
            ("context_warmup_steps", t.context_warmup_steps != 0),
            ("policy_gradient_to_encoder", !t.policy_gradient_to_encoder),
        ];
        match unused.iter().find(|(_, set)| *set) {
            Some((field, _)) => Err(format!(
                "train.{field}: does not apply to agent.method = \"rl2\" (it has no encoder or \
                 z; RL² learns by the policy gradient alone); set it to its default \
                 (--set train.{field}={})",
                match *field {
                    "policy_gradient_to_encoder" => "true",
                    _ => "0",
                }
            )),
            None => Ok(()),
        }
    }

    /// Names unique and non-empty, parameters physical, unseen variants unlike training ones.
    fn validate_variants(&self, base: &EnvParams) -> std::result::Result<(), String> {
        if self.train_variants.is_empty() {
            return Err("train_variants: needs at least one variant".into());
        }
        let mut names = std::collections::BTreeSet::new();
        for (list, variants) in [
            ("train_variants", &self.train_variants),
            ("unseen_variants", &self.unseen_variants),
        ] {
            for (i, v) in variants.iter().enumerate() {
                if v.name.trim().is_empty() {
                    return Err(format!("{list}[{i}].name: must not be empty"));
                }
                if !names.insert(v.name.clone()) {
                    return Err(format!(
                        "{list}[{i}].name: `{}` is used by another variant; names must be unique",
                        v.name
                    ));
                }
                if v.params.kind.is_some() {
                    return Err(format!(
                        "{list}[{i}].params.kind: the environment is chosen once for every \
                         variant, in env.kind"
                    ));
                }
                v.params
                    .check(base)
                    .map_err(|e| format!("{list}[{i}].params.{e}"))?;
            }
        }
        let train = self.variants(true, false);
        for (i, v) in train.iter().enumerate() {
            if let Some(t) = train[..i]
                .iter()
                .find(|t| t.params == v.params && t.ranges == v.ranges)
            {
                return Err(format!(
                    "train_variants[{i}]: `{}` has the same parameters as `{}`; training variants \
                     must differ",
                    v.name, t.name
                ));
            }
        }
        for (i, u) in self.variants(false, true).iter().enumerate() {
            if let Some(t) = train
                .iter()
                .find(|t| t.params == u.params && t.ranges == u.ranges)
            {
                return Err(format!(
                    "unseen_variants[{i}]: `{}` has the same parameters as training variant `{}`; \
                     an unseen variant must differ from every training variant",
                    u.name, t.name
                ));
            }
        }
        Ok(())
    }

    /// What is accepted but likely a mistake, one sentence each: an unseen variant within
    /// [`NEAR_RELATIVE`] of a training variant in every parameter (it tests nothing unseen).
    pub fn warnings(&self) -> Vec<String> {
        let train = self.variants(true, false);
        let mut out = Vec::new();
        for (i, u) in self.variants(false, true).iter().enumerate() {
            let nearest = train
                .iter()
                .filter(|t| t.ranges == u.ranges)
                .map(|t| (t, relative_distance(&t.params, &u.params)))
                .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0));
            if let Some((t, (d, param))) = nearest {
                if d < NEAR_RELATIVE {
                    out.push(format!(
                        "unseen_variants[{i}]: `{}` is within {}% of training variant `{}` in \
                         every parameter (largest relative difference {d:.1e}, in `{param}`): \
                         it tests no unseen dynamics; move it further (or drop it)",
                        u.name,
                        NEAR_RELATIVE * 100.0,
                        t.name
                    ));
                }
            }
        }
        out
    }

    /// The environment the config trains and evaluates on (`env.kind`, CartPole when absent).
    pub fn kind(&self) -> EnvKind {
        self.env.kind.unwrap_or(EnvKind::CartPole)
    }

    /// Gymnasium's constants of `env.kind` with the config's `env` overrides.
    pub fn base_params(&self) -> EnvParams {
        self.env.apply(&EnvParams::default_of(self.kind()))
    }

    /// The run's *hidden parameters*: the fields of the environment's table whose values
    /// differ across the training variants, in table order. They are what the context can
    /// carry.
    pub fn hidden_params(&self) -> Vec<ParamRef> {
        let points = self.training_points();
        self.kind()
            .params()
            .filter(|spec| {
                let first = points.first().map(|p| spec.get(p));
                points.iter().any(|p| Some(spec.get(p)) != first)
            })
            .collect()
    }

    /// Parameters standing for the training variants in statistics over them (a ranged
    /// variant by both ends of its ranges): what hidden parameters are standardised over.
    pub fn training_points(&self) -> Vec<EnvParams> {
        self.variants(true, false)
            .iter()
            .flat_map(|v| v.representatives())
            .collect()
    }

    /// The training and/or unseen variants with parameters resolved.
    pub fn variants(&self, train: bool, unseen: bool) -> Vec<ResolvedVariant> {
        let base = self.base_params();
        let mut out = Vec::new();
        let lists = [
            (train, Split::Train, &self.train_variants),
            (unseen, Split::Unseen, &self.unseen_variants),
        ];
        for (wanted, split, list) in lists {
            if wanted {
                out.extend(list.iter().map(|v| ResolvedVariant {
                    name: v.name.clone(),
                    split,
                    params: v.params.apply(&base),
                    ranges: v.params.ranges(self.kind()),
                }));
            }
        }
        out
    }
}

/// Set `a.b.c=value` in a config's JSON: the value is read as JSON (numbers, `true`, `[64, 64]`)
/// or else taken as a string (`film`); missing objects on the way are created.
fn apply_override(root: &mut serde_json::Value, text: &str) -> std::result::Result<(), String> {
    let (path, raw) = text
        .split_once('=')
        .ok_or("expected PATH=VALUE, e.g. train.learning_rate=0.01")?;
    let value = serde_json::from_str(raw.trim())
        .unwrap_or_else(|_| serde_json::Value::String(raw.trim().to_string()));
    // `a[0].b`, as error messages write a path, is `a.0.b`.
    let mut dotted = String::new();
    let mut rest = path.trim();
    while let Some(open) = rest.find('[') {
        let (head, tail) = rest.split_at(open);
        let close = tail.find(']').unwrap_or(0);
        let index = &tail[1..close.max(1)];
        let after = &tail[close + 1..];
        if close == 0
            || index.is_empty()
            || !index.bytes().all(|b| b.is_ascii_digit())
            || (head.is_empty() && dotted.is_empty())
            || !(after.is_empty() || after.starts_with(['.', '[']))
        {
            return Err(format!("`{path}` is not a dotted field path"));
        }
        dotted.push_str(head);
        dotted.push('.');
        dotted.push_str(index);
        rest = after;
    }
    dotted.push_str(rest);
    let keys: Vec<&str> = dotted.split('.').collect();
    if keys.iter().any(|k| k.is_empty() || k.contains(']')) {
        return Err(format!("`{path}` is not a dotted field path"));
    }
    let mut at = root;
    for (i, key) in keys.iter().enumerate() {
        let here = if i == 0 {
            "the config".to_string()
        } else {
            keys[..i].join(".")
        };
        at = match at {
            serde_json::Value::Object(map) => map
                .entry(key.to_string())
                .or_insert_with(|| serde_json::Value::Object(Default::default())),
            serde_json::Value::Array(items) => {
                let index: usize = key
                    .parse()
                    .map_err(|_| format!("{here} is a list: `{key}` is not an index"))?;
                let len = items.len();
                items
                    .get_mut(index)
                    .ok_or_else(|| format!("{here} has {len} items, no [{index}]"))?
            }
            _ => return Err(format!("{here} is not an object")),
        };
    }
    *at = value;
    Ok(())
}

fn describe_parse(e: serde_path_to_error::Error<serde_json::Error>) -> String {
    let path = e.path().to_string();
    let inner = e.inner();
    let mut message = inner.to_string();
    // serde says "unknown field `lenght`, expected one of `a`, `b`": add the nearest one.
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some((unknown, expected)) = rest.split_once("`, expected ") {
            let keys: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
            let hint = suggestion(unknown, &keys);
            // With a likely key, the list of all ~40 would bury it.
            message = if hint.is_empty() {
                message
            } else {
                format!("unknown field `{unknown}`{hint}")
            };
        }
    }
    // … and "unknown variant `tanh_fma`, expected one of `tanh`, …": the nearest name first.
    if let Some(rest) = message.strip_prefix("unknown variant `") {
        if let Some((unknown, expected)) = rest.split_once("`, expected ") {
            let names: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
            let hint = suggestion(unknown, &names);
            // Before the position, which `--set` errors drop.
            let at = message.rfind(" at line ").unwrap_or(message.len());
            message.insert_str(at, &hint);
        }
    }
    // … and "expected usize": Rust's type names, said as a reader of the config would.
    for (rust, plain) in [
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected f64", "expected a number"),
    ] {
        if let Some(at) = message.find(rust) {
            // Only as a whole word (`expected usize` never runs on into another word).
            let end = at + rust.len();
            if !message[end..].starts_with(|c: char| c.is_alphanumeric()) {
                message.replace_range(at..end, plain);
            }
        }
    }
    if inner.is_eof() {
        message = format!("the JSON ends early (truncated file?): {message}");
    }
    if path.is_empty() || path == "." {
        message
    } else {
        format!("{path}: {message}")
    }
}

/// serde_json says only "expected value" when a name (`"tanh"`) is given as a number, list,
/// object or null. Say what was expected and what was found: the names come from deserialising
/// again with a name no field has in its place, whose error lists them.
fn describe_wrong_kind(
    text: &str,
    e: &serde_path_to_error::Error<serde_json::Error>,
) -> Option<String> {
    if !e.inner().to_string().starts_with("expected value") {
        return None;
    }
    let path = e.path().to_string();
    // A struct given as a list (`"agent": [1]`) is read by position: its `[0]` is no name.
    if path.ends_with(']') {
        return None;
    }
    let mut value: serde_json::Value = serde_json::from_str(text).ok()?;
    let slot = value_at(&mut value, &path)?;
    if slot.is_string() {
        // A key given twice: the last (a name) is not the one that failed.
        return None;
    }
    let mut found = slot.to_string();
    if found.chars().count() > 40 {
        found = found.chars().take(40).collect::<String>() + "…";
    }
    *slot = serde_json::Value::String("\u{1}".into());
    let again = serde_json::from_value::<Config>(value).err()?.to_string();
    // serde lists them as "expected `a`", "expected `a` or `b`" or "expected one of `a`, …".
    let names = again.split_once("`\u{1}`, expected ")?.1;
    let names = names.split(" at line ").next().unwrap_or(names);
    let names = names.strip_prefix("one of ").unwrap_or(names);
    Some(format!(
        "{path}: expected a name in quotes: {names}; found `{found}`"
    ))
}

/// The value at a serde_path_to_error path (`agent.activation`, `train_variants[0].name`).
fn value_at<'v>(v: &'v mut serde_json::Value, path: &str) -> Option<&'v mut serde_json::Value> {
    let mut cur = v;
    for part in path.split('.') {
        let (key, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            cur = cur.get_mut(key)?;
        }
        for index in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            cur = cur.get_mut(index.parse::<usize>().ok()?)?;
        }
    }
    Some(cur)
}

/// `"; did you mean `configs/reversed.json`?"` for a missing config file whose name is a typo
/// of a JSON file beside it or, for a bare name, in ./configs/.
fn nearest_config(path: &Path) -> String {
    let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
        return String::new();
    };
    // `--config reversd` is looked up as reversd.json too: compare that.
    let with_ext;
    let name = if path.extension().is_none() {
        with_ext = format!("{name}.json");
        with_ext.as_str()
    } else {
        name
    };
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    let mut dirs = vec![parent.unwrap_or(Path::new(".")).to_path_buf()];
    if parent.is_none() {
        dirs.push(PathBuf::from("configs"));
    }
    let files: Vec<String> = dirs
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json") && p.is_file())
        .filter_map(|p| {
            let p = p.strip_prefix(".").unwrap_or(&p).to_str()?.to_string();
            Some(p)
        })
        .collect();
    // Compare file names; suggest the path that finds it.
    let by_name: Vec<&str> = files
        .iter()
        .map(|f| {
            Path::new(f)
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or(f)
        })
        .collect();
    let hint = suggestion(name, &by_name);
    match by_name
        .iter()
        .position(|n| hint.contains(&format!("`{n}`")))
    {
        Some(i) => format!("; did you mean `{}`?", files[i]),
        None => String::new(),
    }
}

/// A unit enum's spelling in the config (its serde name).
fn spelling(value: impl Serialize) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(s)) => s,
        other => format!("{other:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.2}}]}"#;

    #[test]
    fn an_unseen_variant_next_to_a_training_one_is_warned_about() {
        let c = |unseen: &str| {
            Config::from_json(&format!(
                r#"{{"train_variants": [{{"name": "a", "params": {{"masspole": 0.1}}}},
                                       {{"name": "b", "params": {{"masspole": 0.2}}}}],
                    "unseen_variants": [{unseen}]}}"#
            ))
            .unwrap()
        };
        let w = c(r#"{"name": "u", "params": {"masspole": 0.1000001}}"#).warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("unseen_variants[0]: `u` is within 1% of training variant `a`")
                && w[0].contains("`masspole`"),
            "{w:?}"
        );
        // 0.5% away: still warned; 2% away: not.
        assert_eq!(
            c(r#"{"name": "u", "params": {"masspole": 0.2, "length": 0.5025}}"#)
                .warnings()
                .len(),
            1
        );
        assert!(c(r#"{"name": "u", "params": {"masspole": 0.102}}"#)
            .warnings()
            .is_empty());
        // The shipped configs draw none.
        for f in ["light-medium-heavy", "reversed", "wide", "randomized"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("configs")
                .join(format!("{f}.json"));
            assert!(Config::load(&path).unwrap().warnings().is_empty(), "{f}");
        }
    }

    #[test]
    fn wrong_kinds_are_said_without_rust_type_names() {
        for (field, value, want) in [
            ("max_episodes", "\"x\"", "expected a whole number ≥ 0"),
            ("max_episodes", "2.5", "expected a whole number ≥ 0"),
            ("learning_rate", "\"x\"", "expected a number"),
            ("seed", "\"x\"", "expected a whole number ≥ 0"),
        ] {
            let text = if field == "seed" {
                format!(r#"{{"train_variants": [{{"name": "a"}}], "seed": {value}}}"#)
            } else {
                format!(
                    r#"{{"train_variants": [{{"name": "a"}}], "train": {{"{field}": {value}}}}}"#
                )
            };
            let err = Config::from_json(&text).unwrap_err();
            assert!(
                err.contains(want) && !err.contains("size") && !err.contains("f64"),
                "{err}"
            );
        }
    }

    #[test]
    fn minimal_config_gets_defaults() {
        let c = Config::from_json(MINIMAL).unwrap();
        c.validate().unwrap();
        assert_eq!(c.agent.probe_steps, 15);
        assert_eq!(c.eval.trials, 20);
        let v = &c.variants(true, true)[0];
        assert_eq!(v.params.cartpole().masspole, 0.2);
        assert_eq!(v.params.cartpole().length, 0.5);
    }

    #[test]
    fn overrides_set_fields_and_are_validated_like_the_file() {
        let mut v: serde_json::Value = serde_json::from_str(MINIMAL).unwrap();
        apply_override(&mut v, "train.learning_rate=0.01").unwrap();
        apply_override(&mut v, "agent.conditioning=film").unwrap();
        apply_override(&mut v, "agent.policy_hidden=[8, 8]").unwrap();
        apply_override(&mut v, "train_variants.0.params.force_mag=-10").unwrap();
        // The path as an error message writes it.
        apply_override(&mut v, "train_variants[0].params.masspole=0.07").unwrap();
        let c = Config::from_json(&v.to_string()).unwrap();
        c.validate().unwrap();
        assert_eq!(c.train.learning_rate, 0.01);
        assert_eq!(c.agent.conditioning, Conditioning::Film);
        assert_eq!(c.agent.policy_hidden, [8, 8]);
        assert_eq!(
            c.variants(true, false)[0].params.cartpole().force_mag,
            -10.0
        );
        assert_eq!(c.variants(true, false)[0].params.cartpole().masspole, 0.07);
        for bad in [
            "train_variants[].name=x",
            "train_variants[0.name=x",
            "train_variants[0]].name=x",
            "agent[policy_hidden]=[8]",
            "train_variants[0]name=x",
            "[0].name=x",
        ] {
            assert!(apply_override(&mut v, bad).is_err(), "{bad}");
        }
        assert!(apply_override(&mut v, "nonsense").is_err());
        assert!(apply_override(&mut v, "train_variants.5.name=x").is_err());
        apply_override(&mut v, "train.lerning_rate=1").unwrap();
        let err = Config::from_json(&v.to_string()).unwrap_err();
        assert!(err.contains("did you mean `learning_rate`"), "{err}");
    }

    #[test]
    fn typo_names_path_and_suggests() {
        let text = r#"{"train_variants": [{"name": "a", "params": {"lenght": 0.2}}]}"#;
        let err = Config::from_json(text).unwrap_err();
        assert!(err.contains("train_variants[0].params"), "{err}");
        assert!(err.contains("did you mean `length`"), "{err}");
    }

    /// A name given as another kind of JSON says which names and what was found (serde_json
    /// alone says "expected value"); a misspelt name gets the nearest one.
    #[test]
    fn names_of_the_wrong_kind_or_misspelt_say_what_is_expected() {
        let with = |agent: &str| {
            let text = format!(
                r#"{{"train_variants": [{{"name": "a"}}], "agent": {agent}, "eval": {{}}}}"#
            );
            Config::from_json(&text).unwrap_err()
        };
        for (agent, found) in [
            (r#"{"activation": 1}"#, "`1`"),
            (r#"{"activation": ["tanh"]}"#, r#"`["tanh"]`"#),
            (r#"{"encoder_activation": 2.5}"#, "`2.5`"),
            (r#"{"activation": null}"#, "`null`"),
        ] {
            let err = with(agent);
            assert!(
                err.contains("in quotes: `tanh`, `relu`, `tanh-fma`;"),
                "{err}"
            );
            assert!(err.ends_with(&format!("found {found}")), "{err}");
        }
        let err = with(r#"{"conditioning": 2}"#);
        assert!(
            err.starts_with("agent.conditioning: expected a name"),
            "{err}"
        );
        // Two names are listed as "`a` or `b`".
        let text = r#"{"train_variants": [{"name": "a"}], "agent": {"z_squash": 5}}"#;
        let err = Config::from_json(text).unwrap_err();
        assert!(
            err.contains("in quotes: `none` or `tanh`; found `5`"),
            "{err}"
        );
        let text = r#"{"train_variants": [{"name": "a"}], "train": {"algorithm": 5}}"#;
        let err = Config::from_json(text).unwrap_err();
        assert!(
            err.contains("in quotes: `reinforce`, `ppo`, `sac`; found `5`"),
            "{err}"
        );
        for (typo, near) in [
            ("tanh_fma", "tanh-fma"),
            ("TANH-FMA", "tanh-fma"),
            ("Relu", "relu"),
        ] {
            let err = with(&format!(r#"{{"activation": "{typo}"}}"#));
            assert!(
                err.contains(&format!("did you mean `{near}`? at line")),
                "{err}"
            );
        }
        // No hint for what is no typo of a short name; a long value is cut.
        for far in ["x", "lstm", ""] {
            let text = format!(
                r#"{{"train_variants": [{{"name": "a"}}], "agent": {{"encoder": "{far}"}}}}"#
            );
            let err = Config::from_json(&text).unwrap_err();
            assert!(!err.contains("did you mean"), "{err}");
        }
        let err = with(&format!(
            r#"{{"activation": [{}]}}"#,
            vec!["1"; 100].join(",")
        ));
        assert!(
            err.ends_with("found `[1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1…`"),
            "{err}"
        );
        // A key given twice reports the first (failing) value's kind through serde's message.
        let err = with(r#"{"activation": 1, "activation": "tanh"}"#);
        assert!(!err.contains("found `\"tanh\"`"), "{err}");
        // A struct given as a list is read by position: no name is suggested for its `[0]`.
        let err = with("[1]");
        assert!(!err.contains("in quotes"), "{err}");
    }

    #[test]
    fn semantic_errors_name_the_field() {
        let text =
            r#"{"train_variants": [{"name": "a"}, {"name": "b", "params": {"masspole": -1}}]}"#;
        let err = Config::from_json(text).unwrap().validate().unwrap_err();
        assert!(
            err.starts_with("train_variants[1].params.masspole"),
            "{err}"
        );
    }

    #[test]
    fn hidden_parameters_are_the_fields_that_differ() {
        let c = Config::from_json(
            r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.2, "tau": 0.01}},
                                   {"name": "b", "params": {"masspole": 0.3, "tau": 0.01}}]}"#,
        )
        .unwrap();
        let names: Vec<&str> = c.hidden_params().iter().map(|p| p.name()).collect();
        assert_eq!(names, ["masspole"]);
    }

    #[test]
    fn an_unseen_copy_of_a_training_variant_is_refused() {
        let c = Config::from_json(
            r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.2}}],
                "unseen_variants": [{"name": "b", "params": {"masspole": 0.2}}]}"#,
        )
        .unwrap();
        let err = c.validate().unwrap_err();
        assert!(
            err.contains("unseen_variants[0]") && err.contains("`a`"),
            "{err}"
        );
    }
}
