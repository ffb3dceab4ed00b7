//! Experiment configuration: variants, agent shape, training and evaluation settings.
//!
//! A config is JSON. Every field but `train_variants` has a default; unknown fields are errors.
//! [`Config::load`] parses, then [`Config::validate`] checks every value, and both report the
//! file and the field path (`train_variants[1].params.masspole`) of the first problem.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::data::returns::Baseline;
use crate::env::{param_names, CartPoleParams, ParamKind, ParamSpec, PARAMS};
use crate::error::{Error, Result};
use crate::nn::Activation;

/// Overrides of Gymnasium's CartPole constants, keyed by the names in [`PARAMS`]; absent
/// fields keep the base value. In JSON an object such as `{"masspole": 0.2, "length": 0.6}`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ParamOverrides {
    /// One slot per row of [`PARAMS`].
    values: [Option<f64>; PARAMS.len()],
}

impl ParamOverrides {
    /// The override of `name`, if set.
    pub fn get(&self, name: &str) -> Option<f64> {
        PARAMS
            .iter()
            .position(|p| p.name == name)
            .and_then(|i| self.values[i])
    }

    /// Set the override of `name` (a name of [`PARAMS`]).
    pub fn set(&mut self, name: &str, value: f64) {
        let i = PARAMS
            .iter()
            .position(|p| p.name == name)
            .expect("a parameter name from PARAMS");
        self.values[i] = Some(value);
    }

    /// `base` with these overrides applied.
    pub fn apply(&self, base: &CartPoleParams) -> CartPoleParams {
        let mut p = *base;
        for (spec, v) in PARAMS.iter().zip(&self.values) {
            if let Some(v) = v {
                (spec.set)(&mut p, *v);
            }
        }
        p
    }

    /// Parse `masspole=0.15,length=0.55` (names of [`PARAMS`], each at most once).
    pub fn parse_assignments(text: &str) -> std::result::Result<ParamOverrides, String> {
        let mut o = ParamOverrides::default();
        if text.trim().is_empty() {
            return Err("empty; expected key=value pairs such as masspole=0.15,length=0.55".into());
        }
        for part in text.split(',').map(str::trim) {
            if part.is_empty() {
                return Err(format!("`{text}` has an empty item between commas"));
            }
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("`{part}` is not key=value"))?;
            let key = key.trim();
            let i = PARAMS.iter().position(|p| p.name == key).ok_or_else(|| {
                format!(
                    "unknown parameter `{key}`{}",
                    suggestion(key, &param_names())
                )
            })?;
            if o.values[i].is_some() {
                return Err(format!("{key} is given twice"));
            }
            o.values[i] = Some(PARAMS[i].parse(value).map_err(|e| format!("{key}: {e}"))?);
        }
        Ok(o)
    }
}

impl Serialize for ParamOverrides {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let set: Vec<(&ParamSpec, f64)> = PARAMS
            .iter()
            .zip(&self.values)
            .filter_map(|(spec, v)| v.map(|v| (spec, v)))
            .collect();
        let mut map = s.serialize_map(Some(set.len()))?;
        for (spec, v) in set {
            match spec.kind {
                ParamKind::Real => map.serialize_entry(spec.name, &v)?,
                ParamKind::Whole => map.serialize_entry(spec.name, &(v as u64))?,
                ParamKind::Choice(names) => map.serialize_entry(spec.name, names[v as usize])?,
            }
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for ParamOverrides {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = ParamOverrides;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object of CartPole parameters")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> std::result::Result<ParamOverrides, A::Error> {
                use serde::de::Error as _;
                const NAMES: [&str; PARAMS.len()] = {
                    let mut n = [""; PARAMS.len()];
                    let mut i = 0;
                    while i < PARAMS.len() {
                        n[i] = PARAMS[i].name;
                        i += 1;
                    }
                    n
                };
                let mut o = ParamOverrides::default();
                while let Some(key) = map.next_key::<String>()? {
                    // Errors are raised while reading the value, so the path names the field.
                    let Some(i) = PARAMS.iter().position(|p| p.name == key) else {
                        return map.next_value_seed(Fail(A::Error::unknown_field(&key, &NAMES)));
                    };
                    if o.values[i].is_some() {
                        let e = A::Error::duplicate_field(PARAMS[i].name);
                        return map.next_value_seed(Fail(e));
                    }
                    o.values[i] = Some(match PARAMS[i].kind {
                        ParamKind::Real => map.next_value::<f64>()?,
                        ParamKind::Whole => f64::from(map.next_value::<u32>()?),
                        ParamKind::Choice(names) => map.next_value_seed(Choice(names))?,
                    });
                }
                Ok(o)
            }
        }
        d.deserialize_map(Visit)
    }
}

/// Reads a value only to fail with the given error (inside the value's path).
struct Fail<E>(E);

impl<'de, E: serde::de::Error> serde::de::DeserializeSeed<'de> for Fail<E> {
    type Value = ParamOverrides;
    fn deserialize<D: serde::Deserializer<'de>>(
        self,
        d: D,
    ) -> std::result::Result<Self::Value, D::Error> {
        use serde::de::Error as _;
        let _ = serde::de::IgnoredAny::deserialize(d)?;
        Err(D::Error::custom(self.0))
    }
}

/// A choice's name, read as its index.
struct Choice(&'static [&'static str]);

impl<'de> serde::de::DeserializeSeed<'de> for Choice {
    type Value = f64;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<f64, D::Error> {
        use serde::de::Error as _;
        let v = String::deserialize(d)?;
        self.0
            .iter()
            .position(|n| *n == v)
            .map(|i| i as f64)
            .ok_or_else(|| D::Error::unknown_variant(&v, self.0))
    }
}

/// One CartPole variant: a name and its parameter overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub params: ParamOverrides,
}

/// How the 15 probe actions are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbePolicy {
    /// Uniformly random left/right.
    #[default]
    Random,
    /// The current policy, given an all-zero context.
    ZeroContext,
}

/// Whether the policy gets the encoder's context.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContextKind {
    /// `z = encoder(probe)`, trained jointly (the method).
    #[default]
    Learned,
    /// `z = 0` always: a context-free baseline trained the same way.
    None,
}

/// Shape of the encoder and policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// Transitions in the probe rollout that starts every episode.
    pub probe_steps: usize,
    /// Size of the context vector `z`.
    pub latent_dim: usize,
    /// Hidden widths of the context encoder.
    pub encoder_hidden: Vec<usize>,
    /// Hidden widths of the policy.
    pub policy_hidden: Vec<usize>,
    /// Hidden-layer nonlinearity of both networks.
    pub activation: Activation,
    /// How probe actions are chosen.
    pub probe_policy: ProbePolicy,
    /// Scale of the encoder's final-layer initial weights (small: `z` starts near 0 and carries
    /// only what training puts into it).
    pub encoder_head_init: f64,
    /// `"learned"` (the method) or `"none"` (a context-free baseline: `z` is always 0).
    pub context: ContextKind,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            probe_steps: 15,
            latent_dim: 8,
            encoder_hidden: vec![64, 64],
            policy_hidden: vec![64, 64],
            activation: Activation::Tanh,
            probe_policy: ProbePolicy::Random,
            encoder_head_init: 0.1,
            context: ContextKind::Learned,
        }
    }
}

/// REINFORCE settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Episodes per gradient update; a multiple of the number of training variants.
    pub episodes_per_update: usize,
    /// Adam step size.
    pub learning_rate: f64,
    /// Discount of the returns-to-go, in (0, 1].
    pub gamma: f64,
    /// Baseline subtracted from the returns-to-go.
    pub baseline: Baseline,
    /// Scale advantages to zero mean and unit variance over the batch.
    pub normalize_advantages: bool,
    /// Weight of the policy-entropy bonus (0 disables it).
    pub entropy_coef: f64,
    /// Largest global gradient norm before clipping.
    pub grad_clip: f64,
    /// Weight of the supervised hidden-parameter loss on `z` (0 = pure REINFORCE encoder).
    pub aux_weight: f64,
    /// Scale of the policy's final-layer initial weights (small: start near uniform).
    pub policy_head_init: f64,
    /// Stop after this many training episodes if not solved.
    pub max_episodes: usize,
    /// Updates between greedy early-stopping evaluations.
    pub eval_every: usize,
    /// Skip an early-stopping evaluation unless every variant's batch mean return is at least
    /// this (a cheap gate: greedy evaluations cost more than the training they check).
    pub eval_gate: f64,
    /// Consecutive passing early-stopping evaluations needed to stop.
    pub solve_streak: usize,
    /// Updates between periodic checkpoints (0 disables them).
    pub checkpoint_every: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            episodes_per_update: 6,
            learning_rate: 0.003,
            gamma: 0.99,
            baseline: Baseline::TimestepMean,
            normalize_advantages: true,
            entropy_coef: 0.0,
            grad_clip: 1.0,
            aux_weight: 0.0,
            policy_head_init: 0.01,
            max_episodes: 10_000,
            eval_every: 2,
            eval_gate: 100.0,
            solve_streak: 2,
            checkpoint_every: 50,
        }
    }
}

/// Greedy evaluation settings, also the training stop rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Episodes per variant in an evaluation.
    pub trials: usize,
    /// A variant is solved when its mean greedy return is above this.
    pub threshold: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            trials: 20,
            threshold: 195.0,
        }
    }
}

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

/// Largest network pair (encoder + policy parameters).
pub const MAX_PARAMS: usize = 20_000_000;
/// Largest `eval.trials` (and `--trials`).
pub const MAX_TRIALS: usize = 100_000;
/// Largest `max_steps`: a batch keeps every step of its episodes in memory.
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// Which list a variant comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Unseen,
    Custom,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Unseen => "unseen",
            Split::Custom => "custom",
        }
    }
}

/// A variant with its parameters resolved against the config's base.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedVariant {
    pub name: String,
    pub split: Split,
    pub params: CartPoleParams,
}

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
        let bad = |message: String| Error::Config {
            path: path.to_path_buf(),
            message,
        };
        if path.is_dir() {
            return Err(bad("is a directory, expected a JSON file".into()));
        }
        let bytes = std::fs::read(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => bad(
                "no such file (a bare name is also looked up in configs/, e.g. `light-medium-heavy.json`)"
                    .into(),
            ),
            _ => bad(format!("cannot read: {e}")),
        })?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| bad(format!("not UTF-8 text (byte {})", e.valid_up_to())))?;
        let mut config = Config::from_json(text).map_err(bad)?;
        if config.name.is_empty() {
            config.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into());
        }
        config.validate().map_err(bad)?;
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
        let config: Config = serde_path_to_error::deserialize(&mut de).map_err(describe_parse)?;
        de.end()
            .map_err(|e| format!("trailing characters after the JSON object: {e}"))?;
        Ok(config)
    }

    /// Every semantic check; `Err` is `"field.path: what is wrong"`.
    pub fn validate(&self) -> std::result::Result<(), String> {
        fn positive(path: &str, v: f64) -> std::result::Result<(), String> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!(
                    "{path}: {v} must be a finite number greater than 0"
                ))
            }
        }
        fn at_least_one(path: &str, v: usize) -> std::result::Result<(), String> {
            if v >= 1 {
                Ok(())
            } else {
                Err(format!("{path}: must be at least 1"))
            }
        }
        // Upper bounds keep a typo (an extra zero or six) from exhausting memory.
        fn at_most(path: &str, v: usize, max: usize) -> std::result::Result<(), String> {
            if v <= max {
                Ok(())
            } else {
                Err(format!(
                    "{path}: {v} is larger than the supported maximum {max}"
                ))
            }
        }
        let base = self.base_params();
        base.validate().map_err(|e| format!("env.{e}"))?;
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
                v.params
                    .apply(&base)
                    .validate()
                    .map_err(|e| format!("{list}[{i}].params.{e}"))?;
            }
        }
        let train = self.variants(true, false);
        for (i, u) in self.variants(false, true).iter().enumerate() {
            if let Some(t) = train.iter().find(|t| t.params == u.params) {
                return Err(format!(
                    "unseen_variants[{i}]: `{}` has the same parameters as training variant `{}`; \
                     an unseen variant must differ from every training variant",
                    u.name, t.name
                ));
            }
        }
        let a = &self.agent;
        at_least_one("agent.probe_steps", a.probe_steps)?;
        at_most("agent.probe_steps", a.probe_steps, 1000)?;
        at_least_one("agent.latent_dim", a.latent_dim)?;
        at_most("agent.latent_dim", a.latent_dim, 1024)?;
        positive("agent.encoder_head_init", a.encoder_head_init)?;
        for (path, widths) in [
            ("agent.encoder_hidden", &a.encoder_hidden),
            ("agent.policy_hidden", &a.policy_hidden),
        ] {
            at_most(&format!("{path} (number of layers)"), widths.len(), 16)?;
            for (i, &w) in widths.iter().enumerate() {
                at_least_one(&format!("{path}[{i}]"), w)?;
                at_most(&format!("{path}[{i}]"), w, 4096)?;
            }
        }
        let count = |sizes: Vec<usize>| sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum::<usize>();
        let enc = [
            vec![a.probe_steps * crate::data::FEATURES_PER_STEP],
            a.encoder_hidden.clone(),
            vec![a.latent_dim],
        ]
        .concat();
        let pol = [vec![4 + a.latent_dim], a.policy_hidden.clone(), vec![2]].concat();
        let params = count(enc) + count(pol);
        if params > MAX_PARAMS {
            return Err(format!(
                "agent: {params} parameters is more than the supported {MAX_PARAMS}; use smaller \
                 encoder_hidden / policy_hidden"
            ));
        }
        let t = &self.train;
        at_least_one("train.episodes_per_update", t.episodes_per_update)?;
        at_most("train.episodes_per_update", t.episodes_per_update, 10_000)?;
        let n = self.train_variants.len();
        if !t.episodes_per_update.is_multiple_of(n) {
            return Err(format!(
                "train.episodes_per_update: {} is not a multiple of the {n} training variants \
                 (batches are balanced across variants); try {}",
                t.episodes_per_update,
                t.episodes_per_update.div_ceil(n) * n
            ));
        }
        positive("train.learning_rate", t.learning_rate)?;
        if !(t.gamma > 0.0 && t.gamma <= 1.0) {
            return Err(format!("train.gamma: {} must be in (0, 1]", t.gamma));
        }
        if !(t.entropy_coef.is_finite() && t.entropy_coef >= 0.0) {
            return Err(format!(
                "train.entropy_coef: {} must be 0 or more",
                t.entropy_coef
            ));
        }
        positive("train.grad_clip", t.grad_clip)?;
        if !(t.aux_weight.is_finite() && t.aux_weight >= 0.0) {
            return Err(format!(
                "train.aux_weight: {} must be 0 or more",
                t.aux_weight
            ));
        }
        positive("train.policy_head_init", t.policy_head_init)?;
        at_least_one("train.max_episodes", t.max_episodes)?;
        at_least_one("train.eval_every", t.eval_every)?;
        at_least_one("train.solve_streak", t.solve_streak)?;
        if !t.eval_gate.is_finite() {
            return Err(format!(
                "train.eval_gate: {} must be a finite number",
                t.eval_gate
            ));
        }
        at_least_one("eval.trials", self.eval.trials)?;
        at_most("eval.trials", self.eval.trials, MAX_TRIALS)?;
        for v in self.variants(true, true) {
            let path = format!("variant `{}`: max_steps", v.name);
            at_most(&path, v.params.max_steps as usize, MAX_EPISODE_STEPS)?;
        }
        let th = self.eval.threshold;
        if !th.is_finite() {
            return Err(format!("eval.threshold: {th} must be a finite number"));
        }
        let shortest = self
            .variants(true, true)
            .iter()
            .map(|v| v.params.max_steps)
            .min()
            .unwrap_or(base.max_steps);
        if th > shortest as f64 {
            return Err(format!(
                "eval.threshold: {th} can never be reached: episodes end after {shortest} steps \
                 (env.max_steps)"
            ));
        }
        Ok(())
    }

    /// Gymnasium's constants with the config's `env` overrides.
    pub fn base_params(&self) -> CartPoleParams {
        self.env.apply(&CartPoleParams::default())
    }

    /// The run's *hidden parameters*: the fields of [`crate::env::PARAMS`] whose values differ
    /// across the training variants, in table order. They are what the context can carry.
    pub fn hidden_params(&self) -> Vec<&'static crate::env::ParamSpec> {
        let train = self.variants(true, false);
        crate::env::PARAMS
            .iter()
            .filter(|spec| {
                let first = train.first().map(|v| (spec.get)(&v.params));
                train.iter().any(|v| Some((spec.get)(&v.params)) != first)
            })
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
                }));
            }
        }
        out
    }
}

fn describe_parse(e: serde_path_to_error::Error<serde_json::Error>) -> String {
    let path = e.path().to_string();
    let inner = e.inner();
    let mut message = inner.to_string();
    // serde says "unknown field `lenght`, expected one of `a`, `b`": add the nearest one.
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some((unknown, expected)) = rest.split_once('`') {
            let keys: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
            let hint = suggestion(unknown, &keys);
            message = format!("{message}{hint}");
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

/// `"; did you mean `x`?"` for the closest key within edit distance 3, or nothing.
pub fn suggestion(unknown: &str, keys: &[&str]) -> String {
    keys.iter()
        .map(|k| (edit_distance(unknown, k), *k))
        .filter(|(d, _)| *d <= 3)
        .min()
        .map(|(_, k)| format!("; did you mean `{k}`?"))
        .unwrap_or_default()
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, &cb) in b.iter().enumerate() {
            let cost = usize::from(ca != cb);
            cur.push((prev[j] + cost).min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.2}}]}"#;

    #[test]
    fn minimal_config_gets_defaults() {
        let c = Config::from_json(MINIMAL).unwrap();
        c.validate().unwrap();
        assert_eq!(c.agent.probe_steps, 15);
        assert_eq!(c.eval.trials, 20);
        let v = &c.variants(true, true)[0];
        assert_eq!(v.params.masspole, 0.2);
        assert_eq!(v.params.length, 0.5);
    }

    #[test]
    fn typo_names_path_and_suggests() {
        let text = r#"{"train_variants": [{"name": "a", "params": {"lenght": 0.2}}]}"#;
        let err = Config::from_json(text).unwrap_err();
        assert!(err.contains("train_variants[0].params"), "{err}");
        assert!(err.contains("did you mean `length`"), "{err}");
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
        let names: Vec<&str> = c.hidden_params().iter().map(|p| p.name).collect();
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

    #[test]
    fn assignments_parse_and_reject() {
        let o = ParamOverrides::parse_assignments("masspole=0.15, length=0.55").unwrap();
        assert_eq!(
            (o.get("masspole"), o.get("length")),
            (Some(0.15), Some(0.55))
        );
        let err = ParamOverrides::parse_assignments("maspole=1").unwrap_err();
        assert!(err.contains("did you mean `masspole`"), "{err}");
        for (text, expect) in [
            ("length=abc", "not a number"),
            ("masspole=0.1,masspole=0.2", "masspole is given twice"),
            ("masspole=0.1,,length=0.5", "empty item"),
            ("masspole=0.1,", "empty item"),
            ("", "empty"),
            ("integrator=rk4", "not one of"),
        ] {
            let err = ParamOverrides::parse_assignments(text).unwrap_err();
            assert!(err.contains(expect), "{text}: {err}");
        }
        let o = ParamOverrides::parse_assignments("integrator=semi-implicit-euler,max_steps=500")
            .unwrap();
        let json = serde_json::to_string(&o).unwrap();
        assert_eq!(
            json,
            r#"{"integrator":"semi-implicit-euler","max_steps":500}"#
        );
        assert_eq!(serde_json::from_str::<ParamOverrides>(&json).unwrap(), o);
    }
}
