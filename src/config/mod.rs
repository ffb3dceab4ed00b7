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
mod flap;
pub mod method_fields;
mod parse;
pub mod sac;
pub mod train;
mod validate;
pub mod variants;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use agent::{AgentConfig, Conditioning, ContextKind, EncoderKind, Method, ProbePolicy, Squash};
pub use eval::EvalConfig;
pub use sac::{SacConfig, SacContext};
pub use train::{AlgorithmKind, Baseline, InnerLoop, TrainConfig};
pub use variants::{ParamOverrides, ResolvedVariant, Split, Variant};
// Where the config's "did you mean" comes from (env, run and cli use it too).
pub use crate::hint::suggestion;
pub use validate::NEAR_RELATIVE;

use parse::{apply_override, describe_parse, describe_wrong_kind, nearest_config};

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
        // A field of another method first: serde would call it a type error or accept it.
        if let Ok(value) = serde_json::from_str::<serde_json::Value>(text) {
            method_fields::check(&value)?;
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
        let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        for e in std::fs::read_dir(shipped).unwrap() {
            let path = e.unwrap().path();
            let w = Config::load(&path).unwrap().warnings();
            assert!(w.is_empty(), "{}: {w:?}", path.display());
        }
    }

    /// A gate above every return the training variants can have is warned about (no
    /// early-stopping evaluation would run); MountainCar's 100 counts as out of reach.
    #[test]
    fn an_unreachable_eval_gate_is_warned_about() {
        let warned = |json: &str| {
            let w = Config::from_json(json).unwrap().warnings();
            w.iter().any(|w| w.starts_with("train.eval_gate: "))
        };
        let pendulum = |gate: &str| {
            format!(
                r#"{{"env": {{"kind": "pendulum"}}, "train_variants": [{{"name": "a"}}],
                     "train": {{{gate}}}, "eval": {{"threshold": -150}}}}"#
            )
        };
        assert!(warned(&pendulum("")), "the default gate, 100, on Pendulum");
        assert!(!warned(&pendulum(r#""eval_gate": -400"#)));
        assert!(!warned(&pendulum(r#""eval_gate": 0"#)), "0 is reachable");
        let car = |gate: f64| {
            format!(
                r#"{{"env": {{"kind": "mountain-car-continuous"}}, "train_variants": [{{"name": "a"}}],
                     "train": {{"eval_gate": {gate}}}, "eval": {{"threshold": 90}}}}"#
            )
        };
        assert!(warned(&car(100.0)));
        assert!(!warned(&car(99.0)));
        assert!(
            !warned(MINIMAL),
            "CartPole's 200 steps reach the default gate"
        );
        let short = r#"{"env": {"max_steps": 50}, "train_variants": [{"name": "a"}],
                        "eval": {"threshold": 45}}"#;
        assert!(warned(short), "50 steps never reach a gate of 100");
        // An evaluation needs every variant's batch to reach the gate: one short one is enough.
        let mixed = r#"{"train_variants": [{"name": "long"},
                                          {"name": "short", "params": {"max_steps": 50}}],
                        "eval": {"threshold": 45}}"#;
        let w = Config::from_json(mixed).unwrap().warnings();
        assert!(
            w.iter()
                .any(|w| w.contains("out of reach for training variant `short`")),
            "{w:?}"
        );
    }

    /// Recent contexts larger than the tasks' rings repeat transitions: warned, not refused.
    #[test]
    fn recent_contexts_larger_than_the_rings_are_warned_about() {
        let warned = |sac: &str| {
            let c = Config::from_json(&format!(
                r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"masspole": 0.2}}}}],
                    "agent": {{"encoder": "pearl"}}, "train": {{"algorithm": "sac", "sac": {{{sac}}}}}}}"#
            ))
            .unwrap();
            c.warnings()
                .iter()
                .any(|w| w.starts_with("train.sac.context_size: ") && w.contains("repeats"))
        };
        assert!(warned(
            r#""context": "recent", "context_size": 64, "context_buffer": 10"#
        ));
        assert!(
            warned(r#""context": "recent", "context_buffer": 10"#),
            "the probe's 15 > 10"
        );
        assert!(
            !warned(r#""context": "recent", "context_size": 64"#),
            "64 of 400"
        );
        assert!(!warned(r#""context": "recent", "context_buffer": 15"#));
    }

    #[test]
    fn wrong_kinds_are_said_without_rust_type_names() {
        for (field, value, want) in [
            ("max_episodes", "\"x\"", "expected a whole number ≥ 1"),
            ("max_episodes", "2.5", "expected a whole number ≥ 1"),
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
        // `null` removes a field: it reads as its default, and another method's field can go.
        apply_override(&mut v, "train.learning_rate=null").unwrap();
        apply_override(&mut v, "agent.method=rl2").unwrap();
        apply_override(&mut v, "agent.conditioning=null").unwrap();
        assert!(
            v["train"].get("learning_rate").is_none() && v["agent"].get("conditioning").is_none()
        );
        // A removal of no field is a typo, said with the nearest field.
        let err = apply_override(&mut v, "train.lerning_rate=null").unwrap_err();
        assert!(err.contains("did you mean `train.learning_rate`"), "{err}");
        let before = v.clone();
        apply_override(&mut v, "train.sac.tau=null").unwrap();
        assert_eq!(
            v, before,
            "an absent field stays absent: no `sac` object made"
        );
        let rl2 = Config::from_json(&v.to_string()).unwrap();
        assert_eq!(
            rl2.train.learning_rate,
            TrainConfig::default().learning_rate
        );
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
        // A field one section too high gets its full path (SAC's settings are in train.sac).
        let text = r#"{"train_variants": [{"name": "a"}], "train": {"batch_size": 64}}"#;
        let err = Config::from_json(text).unwrap_err();
        assert!(err.contains("did you mean `train.sac.batch_size`"), "{err}");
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
