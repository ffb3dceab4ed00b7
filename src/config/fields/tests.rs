use super::*;

/// The reference lists exactly the paths the parser accepts, in their order; `*` stands for
/// every CartPole parameter.
#[test]
fn the_reference_lists_every_accepted_field_in_order() {
    let mut listed = Vec::new();
    for f in fields() {
        match f.path.strip_suffix('*') {
            Some(prefix) => {
                // (`kind` parses there, and validation refuses it: it is env's.)
                listed.push(format!("{prefix}kind"));
                listed.extend(
                    crate::config::variants::param_slots()
                        .iter()
                        .map(|p| format!("{prefix}{p}")),
                )
            }
            None => listed.push(f.path),
        }
    }
    let mut accepted = accepted_paths();
    // `fields` puts the sections' settings after the variants; the structs put `name` and
    // `seed` first and the sections last, which is the same order.
    assert!(accepted.len() > 80, "{accepted:?}");
    assert_eq!(listed, accepted);
    accepted.sort();
    accepted.dedup();
    assert_eq!(accepted.len(), listed.len(), "a path is listed twice");
}

#[test]
fn kinds_come_from_serde() {
    let kind = |path: &str| fields().into_iter().find(|f| f.path == path).unwrap().kind;
    assert_eq!(kind("train.learning_rate"), "number");
    assert_eq!(kind("train.checkpoint_every"), "integer ≥ 0");
    // A row's minimum where validation refuses 0 (held to it by the test below).
    assert_eq!(kind("train.max_episodes"), "integer ≥ 1");
    assert_eq!(kind("train.baseline_loo"), "true | false");
    assert_eq!(
        kind("agent.encoder"),
        "\"flat\" | \"set\" | \"pearl\" | \"gru\""
    );
    assert_eq!(kind("agent.policy_hidden"), "list of integers ≥ 1");
    assert_eq!(kind("agent.probe_hidden"), "list of integers ≥ 1 | null");
    assert_eq!(kind("agent.rl2_hidden"), "integer ≥ 1 | null");
    assert_eq!(
        kind("agent.encoder_activation"),
        "\"tanh\" | \"relu\" | \"tanh-fma\" | null"
    );
    assert_eq!(kind("name"), "text");
    assert_eq!(
        kind("env.integrator"),
        "\"euler\" | \"semi-implicit-euler\""
    );
}

#[test]
fn omitted_fields_are_those_model_json_leaves_out() {
    let omitted: Vec<String> = fields()
        .into_iter()
        .filter(|f| f.omitted_at_default)
        .map(|f| f.path)
        .collect();
    for p in [
        "agent.method",
        "agent.reencode_every",
        "train.algorithm",
        "train.inner_lr",
    ] {
        assert!(omitted.iter().any(|o| o == p), "{p}: {omitted:?}");
    }
    assert!(!omitted.iter().any(|o| o == "train.learning_rate"));
}

/// The effective JSON reads back as the same config, and only adds what model.json leaves
/// out at its default.
#[test]
fn effective_json_is_the_config_with_defaults_filled_in() {
    let text = r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.2}},
                                      {"name": "b"}],
                  "env": {"max_steps": 150}, "eval": {"threshold": 140},
                  "train": {"algorithm": "ppo", "clip": 0.3}}"#;
    let c = Config::from_json(text).unwrap();
    let full = effective_json(&c);
    assert_eq!(Config::from_json(&full.to_string()).unwrap(), c);
    assert_eq!(full["agent"]["method"], "context");
    assert_eq!(full["train"]["clip"], 0.3);
    // Only the method's fields: MAML's inner loop is not the context method's.
    assert!(full["train"].get("inner_steps").is_none(), "{full}");
    assert!(full["agent"].get("rl2_hidden").is_none(), "{full}");
    let maml =
        Config::from_json(r#"{"train_variants": [{"name": "a"}], "agent": {"method": "maml"}}"#)
            .unwrap();
    let maml_full = effective_json(&maml);
    assert_eq!(maml_full["train"]["inner_steps"], 1);
    assert!(maml_full["agent"].get("encoder").is_none(), "{maml_full}");
    assert!(
        maml_full["train"].get("aux_weight").is_none(),
        "{maml_full}"
    );
    assert_eq!(Config::from_json(&maml_full.to_string()).unwrap(), maml);
    assert_eq!(full["env"], json!({"kind": "cartpole", "max_steps": 150}));
    let recorded = recorded(&c);
    let omitted: Vec<String> = fields()
        .into_iter()
        .filter(|f| f.omitted_at_default)
        .map(|f| f.path)
        .collect();
    let mut pruned = full.clone();
    for p in &omitted {
        // `train.sac.tau` is left out with its whole subsection, `train.sac`.
        let mut parts = p.split('.');
        let (section, key) = (parts.next().unwrap(), parts.next().unwrap());
        if recorded[section].get(key).is_none() {
            pruned[section].as_object_mut().unwrap().shift_remove(key);
        }
    }
    assert_eq!(pruned.to_string(), recorded.to_string());
}

/// Every whole-number field says the least value validation accepts: set to 0 (a list of widths
/// to `[0]`), a field typed `≥ 1` is refused with its path named, one typed `≥ 0` is not (in a
/// config where the field applies: SAC's under SAC, MAML's under MAML, RL²'s under RL²).
#[test]
fn whole_number_minimums_are_those_validation_enforces() {
    let mut checked = 0;
    for f in fields() {
        let list = f.kind.starts_with("list of integers");
        if !(list || f.kind.starts_with("integer")) || f.path.contains('[') {
            continue;
        }
        let mut settings = vec![format!("{}={}", f.path, if list { "[0]" } else { "0" })];
        let context = match f.path.as_str() {
            p if p.starts_with("train.sac.") => Some("train.algorithm=sac"),
            "train.inner_steps" | "train.inner_episodes" => Some("agent.method=maml"),
            "agent.rl2_hidden" | "train.episodes_per_task" => Some("agent.method=rl2"),
            "agent.probe_hidden" => Some("agent.probe_policy=learned"),
            _ => None,
        };
        settings.extend(context.map(str::to_string));
        let mut value = if ["env.num_cells", "env.goal_x", "env.goal_y"].contains(&f.path.as_str())
        {
            // The grid's own fields, in a grid config (goals of the variants on every grid).
            serde_json::json!({"env": {"kind": "grid-navi"}, "train_variants": [
                {"name": "a", "params": {"goal_x": 1, "num_cells": 3}},
                {"name": "b", "params": {"goal_x": 2, "num_cells": 3}}
            ], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 5}})
        } else {
            serde_json::json!({"train_variants": [
                {"name": "a", "params": {"masspole": 0.1}},
                {"name": "b", "params": {"masspole": 0.2}}
            ]})
        };
        for s in &settings {
            crate::config::parse::apply_override(&mut value, s).unwrap();
        }
        let result = Config::from_json(&value.to_string()).and_then(|c| c.validate());
        let refused = matches!(&result, Err(e) if e.starts_with(f.path.as_str()));
        assert_eq!(
            refused,
            f.kind.contains("≥ 1") || f.kind.contains("≥ 2"),
            "{} ({}), {settings:?}: {result:?}",
            f.path,
            f.kind
        );
        checked += 1;
    }
    assert!(checked >= 25, "{checked}");
}
