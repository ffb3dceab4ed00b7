//! Which `agent` and `train` fields each `agent.method` has. A field of another method is an
//! *unknown field* for this one (refused while the config is parsed, naming the methods that
//! have it), so no rule has to say "this field must keep its default here".
//!
//! RL² is a GRU over the probe and the episode with a head on its state: no encoder, `z`,
//! conditioning or probe network, and it learns by the policy gradient alone. MAML adapts a
//! context-free policy by gradient steps: no encoder or probe network either; its policy still
//! reads a `latent_dim`-wide `z ≡ 0`, so that it is the context-free bound's network exactly.
//! FLAP's adapter is a set encoder whose `z` is a variant's output layer: it has the encoder's
//! fields and none of the context's own (squash, FiLM, mode, probe policy, objectives).
//! The probe's length applies to every method (every evaluation episode starts with one).

/// `agent` fields of the context method and FLAP only: the encoder (FLAP's adapter is one),
/// `z`'s conditioning and the probe's features.
const AGENT_ENCODER: &[&str] = &[
    "encoder",
    "encoder_hidden",
    "encoder_activation",
    "encoder_head_init",
    "conditioning",
    "probe_features",
    "reencode_every",
];

/// `agent` fields of the context method only: FLAP's context is always its adapter's
/// prediction of an unbounded output layer, after a random probe.
const AGENT_CONTEXT: &[&str] = &[
    "z_squash",
    "film_gain",
    "context",
    "probe_policy",
    "probe_hidden",
];

/// `train` fields that train a context (its objectives, their warm-up, the gradient into the
/// encoder, a learned probe's terms): the context method's only (FLAP's adapter regresses the
/// variants' layers, and nothing else trains it).
const TRAIN_CONTEXT: &[&str] = &[
    "aux_weight",
    "decoder_weight",
    "decoder_hidden",
    "reward_decoder_weight",
    "kl_weight",
    "context_warmup_updates",
    "context_warmup_steps",
    "policy_gradient_to_encoder",
    "value_trains_encoder",
    "probe_weight",
    "probe_entropy",
];

/// MAML's inner loop.
const TRAIN_MAML: &[&str] = &["inner_steps", "inner_lr", "inner_episodes"];

/// The methods that have field `key` of `section`; `None` for a field every method has (or
/// one no method has: serde names those, with its "did you mean").
pub fn owners(section: &str, key: &str) -> Option<&'static [&'static str]> {
    match (section, key) {
        ("agent", "rl2_hidden") => Some(&["rl2"]),
        ("train", "episodes_per_task") => Some(&["rl2"]),
        ("agent", "latent_dim") => Some(&["context", "maml", "flap"]),
        ("agent", k) if AGENT_ENCODER.contains(&k) => Some(&["context", "flap"]),
        ("agent", k) if AGENT_CONTEXT.contains(&k) => Some(&["context"]),
        ("train", k) if TRAIN_CONTEXT.contains(&k) => Some(&["context"]),
        ("train", k) if TRAIN_MAML.contains(&k) => Some(&["maml"]),
        _ => None,
    }
}

/// Whether `section.key` is a field of another method than `method` (an unknown field for it).
pub fn of_another(section: &str, key: &str, method: &str) -> bool {
    owners(section, key).is_some_and(|o| !o.contains(&method))
}

/// Every key of `agent` and `train` in a config's JSON `root` that its `agent.method` does not
/// have, in one error: `"agent.encoder: unknown field for agent.method \"rl2\" …"`, the others
/// listed after it. A config whose method is not a known name is left to the parser (which
/// names it).
pub fn check(root: &serde_json::Value) -> std::result::Result<(), String> {
    let method = match root.pointer("/agent/method") {
        None => super::Method::Context,
        Some(m) => match serde_json::from_value::<super::Method>(m.clone()) {
            Ok(m) => m,
            Err(_) => return Ok(()),
        },
    }
    .as_str();
    let mut theirs = Vec::new();
    for section in ["agent", "train"] {
        let Some(fields) = root.get(section).and_then(|s| s.as_object()) else {
            continue;
        };
        theirs.extend(
            fields
                .keys()
                .filter(|k| of_another(section, k, method))
                .map(|k| (section, k.as_str())),
        );
    }
    let Some(&(section, key)) = theirs.first() else {
        return Ok(());
    };
    let owners = owners(section, key).expect("another method's field has owners");
    let quoted: Vec<String> = owners.iter().map(|m| format!("\"{m}\"")).collect();
    let owners = match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
        None => unreachable!("owners are never empty"),
    };
    let others = match &theirs[1..] {
        [] => String::new(),
        rest => {
            let paths: Vec<String> = rest.iter().map(|(s, k)| format!("{s}.{k}")).collect();
            format!("; so are {}", paths.join(", "))
        }
    };
    // Starting `agent` afresh keeps nothing else of it; `train` holds fields every method
    // has (its learning rate, its batch), so its fields are removed one by one.
    let in_agent = theirs.iter().any(|&(s, _)| s == "agent");
    let in_train = theirs.iter().any(|&(s, _)| s == "train");
    let afresh = match (in_agent, in_train) {
        (true, false) => format!(
            ", or start `agent` afresh with its method's fields only \
             (`--set 'agent={{\"method\": \"{method}\"}}'`)"
        ),
        (true, true) => format!(
            "; or start `agent` afresh with its method's fields only \
             (`--set 'agent={{\"method\": \"{method}\"}}'`) and remove the train ones"
        ),
        _ => String::new(),
    };
    Err(format!(
        "{section}.{key}: unknown field for agent.method \"{method}\" (a field of {owners}){others}; \
         remove each (`--set {section}.{key}=null`){afresh}"
    ))
}

/// The first field of another method than `config`'s whose value is not its default, as
/// `"agent.encoder: …"`: a config built or changed in code (not parsed) that would train
/// with a setting its method ignores. (`model.json` records only the method's fields, so
/// such a value would also not read back.)
pub fn validate(config: &super::Config) -> std::result::Result<(), String> {
    let method = config.agent.method.as_str();
    let pairs = [
        (
            "agent",
            serde_json::to_value(&config.agent),
            serde_json::to_value(super::AgentConfig::default()),
        ),
        (
            "train",
            serde_json::to_value(&config.train),
            serde_json::to_value(super::TrainConfig::default()),
        ),
    ];
    for (section, value, default) in pairs {
        let (Ok(value), Ok(default)) = (value, default) else {
            continue;
        };
        let Some(fields) = value.as_object() else {
            continue;
        };
        for (key, v) in fields {
            if of_another(section, key, method) && default.get(key) != Some(v) {
                return Err(format!(
                    "{section}.{key}: {v} is set, and it is no field of agent.method \"{method}\" \
                     (which would ignore it); leave it at its default"
                ));
            }
        }
    }
    Ok(())
}

/// `config` as `model.json` records it: its serialisation without the fields of other
/// methods (an RL² or MAML run records no encoder; a context run is unchanged, since the
/// other methods' fields are left out at their defaults anyway).
pub fn recorded(config: &super::Config) -> serde_json::Value {
    let mut v = serde_json::to_value(config).expect("a config serialises");
    let method = config.agent.method.as_str();
    for section in ["agent", "train"] {
        if let Some(fields) = v.get_mut(section).and_then(|s| s.as_object_mut()) {
            fields.retain(|k, _| !of_another(section, k, method));
        }
    }
    v
}

/// `#[serde(serialize_with)]` of a checkpoint's config: [`recorded`].
pub fn serialize_recorded<S: serde::Serializer>(
    config: &super::Config,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&recorded(config), s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn every_agent_and_train_field_is_classified_by_name() {
        // A typo in the tables would leave a field to every method silently.
        let agent = serde_json::to_value(crate::config::AgentConfig {
            rl2_hidden: Some(1),
            probe_hidden: Some(vec![1]),
            encoder_activation: Some(crate::nn::Activation::Tanh),
            reencode_every: 1,
            ..Default::default()
        })
        .unwrap();
        let keys: Vec<&String> = agent.as_object().unwrap().keys().collect();
        for k in AGENT_ENCODER
            .iter()
            .chain(AGENT_CONTEXT)
            .chain(&["rl2_hidden", "latent_dim"])
        {
            assert!(keys.iter().any(|x| x == k), "agent.{k} is no field");
        }
        let train = serde_json::to_value(crate::config::TrainConfig {
            inner_steps: 2,
            inner_lr: 0.5,
            inner_episodes: 3,
            value_trains_encoder: true,
            probe_weight: 0.5,
            probe_entropy: 0.5,
            reward_decoder_weight: 0.5,
            ..Default::default()
        })
        .unwrap();
        let keys: Vec<&String> = train.as_object().unwrap().keys().collect();
        for k in TRAIN_CONTEXT.iter().chain(TRAIN_MAML) {
            assert!(keys.iter().any(|x| x == k), "train.{k} is no field");
        }
    }

    /// Every field every method has, by name: a new field must be put here or in a table
    /// above (else it would silently be every method's).
    const SHARED_AGENT: &[&str] = &["method", "probe_steps", "policy_hidden", "activation"];
    const SHARED_TRAIN: &[&str] = &[
        "algorithm",
        "value_hidden",
        "gae_lambda",
        "ppo_epochs",
        "minibatches",
        "clip",
        "value_coef",
        "sac",
        "episodes_per_update",
        "learning_rate",
        "gamma",
        "baseline",
        "baseline_per_variant",
        "baseline_loo",
        "normalize_advantages",
        "normalize_per_variant",
        "equal_variant_weight",
        "entropy_coef",
        "grad_clip",
        "policy_head_init",
        "max_episodes",
        "eval_every",
        "eval_gate",
        "solve_streak",
        "checkpoint_every",
    ];

    #[test]
    fn every_field_is_shared_or_in_a_methods_table() {
        let fields = |section: &str| -> Vec<String> {
            crate::config::fields::fields()
                .into_iter()
                .filter_map(|f| {
                    let rest = f.path.strip_prefix(&format!("{section}."))?;
                    Some(rest.split('.').next().unwrap().to_string())
                })
                .collect()
        };
        for (section, shared) in [("agent", SHARED_AGENT), ("train", SHARED_TRAIN)] {
            for key in fields(section) {
                let listed = shared.contains(&key.as_str());
                assert_ne!(listed, owners(section, &key).is_some(), "{section}.{key}");
            }
        }
    }

    #[test]
    fn a_config_changed_in_code_with_another_methods_field_is_refused() {
        let mut c = crate::config::Config::from_json(
            r#"{"train_variants": [{"name": "a"}, {"name": "b", "params": {"masspole": 0.3}}],
                "agent": {"method": "rl2"}}"#,
        )
        .unwrap();
        c.validate().unwrap();
        c.agent.encoder = crate::config::EncoderKind::Gru;
        let err = c.validate().unwrap_err();
        assert!(err.starts_with("agent.encoder: \"gru\" is set"), "{err}");
        c.agent.encoder = Default::default();
        c.train.aux_weight = 1.0;
        assert!(c.validate().unwrap_err().starts_with("train.aux_weight"));
        // What an old checkpoint held is reset as it is read.
        c.reset_inapplicable_weights();
        c.validate().unwrap();
    }

    #[test]
    fn a_field_of_another_method_is_unknown_and_its_owner_named() {
        let err = check(&json!({"agent": {"method": "rl2", "encoder": "set"}})).unwrap_err();
        assert!(err.starts_with("agent.encoder: unknown field for agent.method \"rl2\""));
        assert!(err.contains("\"context\" and \"flap\""), "{err}");
        assert!(err.ends_with("start `agent` afresh with its method's fields only (`--set 'agent={\"method\": \"rl2\"}'`)"), "{err}");
        let err =
            check(&json!({"agent": {"method": "maml"}, "train": {"aux_weight": 0}})).unwrap_err();
        assert!(err.starts_with("train.aux_weight: unknown field for agent.method \"maml\""));
        // Starting `agent` afresh would not remove a train field: not offered.
        assert!(err.ends_with("(`--set train.aux_weight=null`)"), "{err}");
        let err = check(&json!({"agent": {"method": "rl2", "encoder": "set"},
                                "train": {"aux_weight": 0}}))
        .unwrap_err();
        assert!(err.ends_with("and remove the train ones"), "{err}");
        let err = check(&json!({"train": {"inner_lr": 0.1}})).unwrap_err();
        assert!(err.contains("agent.method \"context\""), "{err}");
        assert!(err.contains("(a field of \"maml\")"), "{err}");
        let err = check(&json!({"agent": {"rl2_hidden": 8}})).unwrap_err();
        assert!(err.contains("(a field of \"rl2\")"), "{err}");
        assert!(check(&json!({"agent": {"method": "maml"}, "train": {"kl_weight": 1}})).is_err());
        assert!(check(&json!({"agent": {"method": "rl2", "latent_dim": 4}})).is_err());
    }

    #[test]
    fn a_methods_own_and_shared_fields_pass() {
        for ok in [
            json!({"agent": {"method": "rl2", "rl2_hidden": 8, "policy_hidden": [8],
                   "activation": "relu", "probe_steps": 5}, "train": {"learning_rate": 0.1}}),
            json!({"agent": {"method": "maml", "latent_dim": 4},
                   "train": {"inner_steps": 2, "entropy_coef": 0.01}}),
            json!({"agent": {"encoder": "set", "latent_dim": 4},
                   "train": {"aux_weight": 1.0, "kl_weight": 0.1}}),
            json!({"agent": {"method": "flap", "conditioning": "head"}}),
            // An unknown method is the parser's to name.
            json!({"agent": {"method": "reptile", "encoder": "set"}}),
            json!({"agent": 5}),
        ] {
            check(&ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
        }
    }
}
