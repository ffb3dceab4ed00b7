//! Property tests: no input makes the config or checkpoint loaders panic.

use metarl::config::Config;
use metarl::run::Checkpoint;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use serde_json::Value;

fn arb_json() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        any::<f64>()
            .prop_filter("finite", |f| f.is_finite())
            .prop_map(Value::from),
        prop_oneof![Just(-1.0), Just(0.0), Just(1e308), Just(1e-320)].prop_map(Value::from),
        "[a-z_]{0,12}".prop_map(Value::String),
    ];
    leaf.prop_recursive(4, 32, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::btree_map("[a-z_]{1,16}", inner, 0..6)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

fn default_config() -> Value {
    serde_json::from_str(include_str!("../configs/light-medium-heavy.json")).unwrap()
}

/// Every path (object keys and array indices) inside `v`.
fn paths(v: &Value, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => m.iter().for_each(|(k, c)| {
            let mut p = prefix.clone();
            p.push(k.clone());
            paths(c, p, out)
        }),
        Value::Array(a) => a.iter().enumerate().for_each(|(i, c)| {
            let mut p = prefix.clone();
            p.push(i.to_string());
            paths(c, p, out)
        }),
        _ => {}
    }
}

fn replace(v: &mut Value, path: &[String], new: Value) {
    match path.split_first() {
        None => *v = new,
        Some((k, rest)) => match v {
            Value::Object(m) => {
                if let Some(c) = m.get_mut(k) {
                    replace(c, rest, new)
                }
            }
            Value::Array(a) => {
                if let Some(c) = k.parse::<usize>().ok().and_then(|i| a.get_mut(i)) {
                    replace(c, rest, new)
                }
            }
            _ => {}
        },
    }
}

fn load_config(text: &str) {
    if let Ok(c) = Config::from_json(text) {
        let _ = c.validate();
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        load_config(&text);
        let _ = Checkpoint::from_json(&text);
    }

    #[test]
    fn arbitrary_json_never_panics(v in arb_json()) {
        let text = v.to_string();
        load_config(&text);
        let _ = Checkpoint::from_json(&text);
    }

    /// The real config with one value anywhere in it replaced by an arbitrary one.
    #[test]
    fn mutated_config_never_panics(pick in any::<prop::sample::Index>(), new in arb_json()) {
        let mut v = default_config();
        let mut all = Vec::new();
        paths(&v, Vec::new(), &mut all);
        let path = pick.get(&all).clone();
        replace(&mut v, &path, new);
        load_config(&v.to_string());
    }
}

/// A real (untrained) checkpoint with one value replaced: loads or errors, never panics.
#[test]
fn mutated_checkpoints_never_panic() {
    let mut config = Config::from_json(
        r#"{"train_variants": [{"name": "a"}], "agent": {"encoder_hidden": [4], "policy_hidden": [4], "probe_steps": 2}}"#,
    )
    .unwrap();
    config.name = "t".into();
    let trainer = metarl::train::Trainer::new(config, 0);
    let base = serde_json::to_value(Checkpoint::of(&trainer, None)).unwrap();
    assert!(Checkpoint::from_json(&base.to_string()).is_ok());
    let mut all = Vec::new();
    paths(&base, Vec::new(), &mut all);
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = (any::<prop::sample::Index>(), arb_json());
    let mut errors = 0;
    for _ in 0..2000 {
        let (pick, new) = strategy.new_tree(&mut runner).unwrap().current();
        let mut v = base.clone();
        let path: &Vec<String> = pick.get(&all);
        replace(&mut v, path, new);
        if Checkpoint::from_json(&v.to_string()).is_err() {
            errors += 1;
        }
    }
    assert!(
        errors > 100,
        "mutations should mostly be rejected, {errors} were"
    );
}
