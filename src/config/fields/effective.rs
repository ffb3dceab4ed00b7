//! `metarl config show`: a config's effective JSON, every default filled in from the
//! reference's rows.

use serde_json::{Map, Value};

use super::{rows, Row};
use crate::config::method_fields::{of_another, recorded};
use crate::config::Config;

/// The effective config as JSON: what `model.json` records for it (the sections in the order
/// of the structs; `env` and the variants' `params` as overrides), with every setting that
/// `model.json` leaves out at its default filled in. Read back, it gives the same [`Config`].
pub fn effective_json(config: &Config) -> Value {
    let mut out = recorded(config);
    let rows = rows();
    let Value::Object(top) = &mut out else {
        unreachable!("a config serialises as an object")
    };
    for (key, value) in top.iter_mut() {
        let section: Vec<&Row> = rows
            .iter()
            .filter(|r| r.path.len() >= 2 && r.path[0] == key)
            .collect();
        if section.is_empty() {
            continue;
        }
        let mut map = Map::new();
        let method = config.agent.method.as_str();
        for r in section {
            // Only the method's own fields: another method's are unknown fields for it.
            if of_another(r.path[0], r.path[1], method) {
                continue;
            }
            if r.path.len() == 2 {
                map.insert(r.path[1].to_string(), (r.value)(config));
            } else {
                // A subsection (`train.sac`): its fields in one object.
                let sub = map
                    .entry(r.path[1].to_string())
                    .or_insert_with(|| Value::Object(Map::new()));
                sub[r.path[2]] = (r.value)(config);
            }
        }
        // A field the table lacks (a test fails on it) is still shown, as recorded.
        if let Value::Object(recorded) = value {
            for (k, v) in recorded.iter() {
                if !map.contains_key(k) && !of_another(key, k, method) {
                    map.insert(k.clone(), v.clone());
                }
            }
        }
        *value = Value::Object(map);
    }
    // `env.kind`, which model.json leaves out for CartPole, first in `env`.
    if let Some(Value::Object(env)) = top.get_mut("env") {
        if !env.contains_key("kind") {
            let mut with = Map::new();
            with.insert("kind".into(), Value::String(config.kind().name().into()));
            with.extend(std::mem::take(env));
            *env = with;
        }
    }
    out
}

/// The effective config of the config file `file` (a bare name is also looked up in
/// `configs/`) with `--set` overrides applied, as [`effective_json`]: checked exactly as
/// `metarl train` checks it, so a bad file, override or field is the same error.
pub fn effective_config(file: &std::path::Path, overrides: &[String]) -> crate::Result<Value> {
    let path = Config::resolve_path(file);
    let config = Config::load_with(&path, overrides)?;
    Ok(effective_json(&config))
}
