//! `metarl config fields` and `metarl config show`: the reference lists what the parser
//! accepts, and `show` prints what `train` records in model.json.

mod common;

use std::path::Path;

use common::{json, ls, metarl, ok, stderr};
use metarl::config::fields::{accepted_paths, fields};
use metarl::config::Config;
use serde_json::Value;

/// A scratch directory holding a copy of the shipped configs (bare names are looked up there).
fn scratch() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    let configs = tmp.path().join("configs");
    std::fs::create_dir(&configs).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    for e in std::fs::read_dir(shipped).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), configs.join(e.file_name())).unwrap();
    }
    tmp
}

/// `show`'s JSON less the fields model.json leaves out at their defaults (each checked to hold
/// its default) is model.json's config byte for byte, and both read as the same config.
#[test]
fn config_show_is_what_train_records_in_model_json() {
    let tmp = scratch();
    let d = tmp.path();
    let cases: [(&str, &[&str]); 4] = [
        ("light-medium-heavy.json", &[]),
        (
            "reversed.json",
            &[
                "--set",
                "train.algorithm=ppo",
                "--set",
                "train.max_episodes=24",
            ],
        ),
        (
            "light-medium-heavy.json",
            &[
                "--set",
                "agent.method=maml",
                "--set",
                "train.max_episodes=18",
                "--set",
                "train.inner_lr=0.05",
            ],
        ),
        (
            "randomized.json",
            &[
                "--set",
                "agent.encoder=pearl",
                "--set",
                "train.max_episodes=24",
            ],
        ),
    ];
    let reference = fields();
    for (i, (file, sets)) in cases.iter().enumerate() {
        let mut show = vec!["config", "show", file];
        show.extend_from_slice(sets);
        let o = ok(d, &show);
        let shown: Value = serde_json::from_slice(&o.stdout).unwrap();
        let out = format!("run-{i}");
        let mut train = vec!["train", "--config", file, "--quiet", "--out", &out];
        train.extend_from_slice(sets);
        ok(d, &train);
        let recorded = json(&d.join(&out).join("model.json"))["config"].clone();

        let mut pruned = shown.clone();
        for f in reference.iter().filter(|f| f.omitted_at_default) {
            // `train.sac.tau`: the whole subsection `train.sac` is left out at its defaults.
            let parts: Vec<&str> = f.path.split('.').collect();
            let (section, key) = (parts[0], parts[1]);
            if !of_method(&shown, section, key) {
                // Another method's field: neither shown nor recorded.
                assert!(
                    shown[section].get(key).is_none(),
                    "{file} {sets:?}: {}",
                    f.path
                );
                assert!(
                    recorded[section].get(key).is_none(),
                    "{file} {sets:?}: {}",
                    f.path
                );
                continue;
            }
            if recorded[section].get(key).is_none() {
                let default: Value = serde_json::from_str(&f.default).unwrap();
                let value = parts[1..].iter().fold(&shown[section], |v, k| &v[*k]);
                assert_eq!(*value, default, "{file} {sets:?}: {}", f.path);
                pruned[section].as_object_mut().unwrap().shift_remove(key);
            }
        }
        assert_eq!(
            serde_json::to_string(&pruned).unwrap(),
            serde_json::to_string(&recorded).unwrap(),
            "{file} {sets:?}"
        );
        assert_eq!(
            Config::from_json(&shown.to_string()).unwrap(),
            Config::from_json(&recorded.to_string()).unwrap(),
            "{file} {sets:?}"
        );
        // Every setting of the sections is there, defaults included.
        for f in reference.iter().filter(|f| {
            ["agent.", "train.", "eval."]
                .iter()
                .any(|s| f.path.starts_with(s))
        }) {
            let mut parts = f.path.split('.');
            let section = parts.next().unwrap();
            let key = f.path.split('.').nth(1).unwrap();
            let value = parts.try_fold(&shown[section], |v, k| v.get(k));
            assert_eq!(
                value.is_some(),
                of_method(&shown, section, key),
                "{file} {sets:?}: {} shown for another method, or missing",
                f.path
            );
        }
    }
    // What `show` printed for a --set is the value set.
    let o = ok(
        d,
        &[
            "config",
            "show",
            "reversed.json",
            "--set",
            "train.learning_rate=0.02",
        ],
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["train"]["learning_rate"], 0.02);
    assert_eq!(v["name"], "reversed");
    assert_eq!(v["agent"]["method"], "context");
}

/// Bad input is named (the file, the field, the nearest name), exits 2 and writes nothing.
#[test]
fn config_show_refuses_bad_input_and_writes_nothing() {
    let tmp = scratch();
    let d = tmp.path();
    std::fs::write(
        d.join("typo.json"),
        r#"{"train_variants": [{"name": "a"}], "agent": {"encodr": "set"}}"#,
    )
    .unwrap();
    let before = ls(d);
    let cases: [(&[&str], &[&str]); 7] = [
        (&["nope.json"], &["nope.json", "no such file"]),
        (
            &["reversd.json"],
            &["reversd.json", "did you mean `configs/reversed.json`?"],
        ),
        (
            &["typo.json"],
            &["typo.json", "agent", "encodr", "did you mean `encoder`?"],
        ),
        (
            &["reversed.json", "--set", "nonsense"],
            &["--set nonsense", "expected PATH=VALUE"],
        ),
        (
            &["reversed.json", "--set", "train.lerning_rate=1"],
            &[
                "configs/reversed.json",
                "lerning_rate",
                "did you mean `learning_rate`?",
            ],
        ),
        (
            &["reversed.json", "--set", "train.gamma=2"],
            &["configs/reversed.json", "train.gamma"],
        ),
        (
            &["reversed.json", "--set", "agent.encoder=lstm"],
            &["configs/reversed.json", "agent.encoder", "lstm"],
        ),
    ];
    for (args, wanted) in cases {
        let mut all = vec!["config", "show"];
        all.extend_from_slice(args);
        let o = metarl(d, &all);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?} printed a config");
        for w in wanted {
            assert!(err.contains(w), "{args:?}: `{w}` not in: {err}");
        }
    }
    assert_eq!(metarl(d, &["config", "show"]).status.code(), Some(2));
    assert_eq!(metarl(d, &["config", "nope"]).status.code(), Some(2));
    // Accepted but likely a mistake: shown, with train's warning on stderr.
    let o = metarl(
        d,
        &[
            "config",
            "show",
            "pendulum-wide.json",
            "--set",
            "train.eval_gate=null",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("warning: config configs/pendulum-wide.json: train.eval_gate: 100"),
        "{}",
        stderr(&o)
    );
    assert_eq!(ls(d), before, "a refused `config show` wrote something");
}

/// `config fields` lists every path the parser accepts (`*`: every CartPole parameter), and its
/// three forms agree.
#[test]
fn config_fields_lists_every_accepted_field() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = ok(d, &["config", "fields", "--json"]);
    let listed: Vec<Value> = serde_json::from_slice(&o.stdout).unwrap();
    // (`kind` parses in a variant's params, where validation refuses it: it is env's.)
    let params: Vec<&str> = std::iter::once("kind")
        .chain(metarl::config::variants::param_slots().iter().copied())
        .collect();
    let mut paths = Vec::new();
    for f in &listed {
        let path = f["path"].as_str().unwrap();
        for k in ["type", "default", "meaning"] {
            assert!(!f[k].as_str().unwrap().is_empty(), "{path}: empty {k}");
        }
        match path.strip_suffix('*') {
            Some(prefix) => paths.extend(params.iter().map(|p| format!("{prefix}{p}"))),
            None => paths.push(path.to_string()),
        }
    }
    assert_eq!(paths, accepted_paths());
    let text = String::from_utf8(ok(d, &["config", "fields"]).stdout).unwrap();
    let markdown = String::from_utf8(ok(d, &["config", "fields", "--markdown"]).stdout).unwrap();
    assert_eq!(markdown, metarl::config::fields::markdown(&fields()));
    for f in &listed {
        let path = f["path"].as_str().unwrap();
        assert!(
            text.lines().any(|l| l.starts_with(&format!("{path} "))),
            "{path} not in the text listing"
        );
        assert!(markdown.contains(&format!("| `{path}` |")), "{path}");
    }
    assert!(ls(d).is_empty(), "config fields wrote something");
}

/// `config fields PATTERN` keeps the fields whose path or meaning holds it (any case), in
/// every form; a pattern no field holds is bad input.
#[test]
fn config_fields_filters_by_a_pattern() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let all: Vec<Value> =
        serde_json::from_slice(&ok(d, &["config", "fields", "--json"]).stdout).unwrap();
    let some: Vec<Value> =
        serde_json::from_slice(&ok(d, &["config", "fields", "RL²", "--json"]).stdout).unwrap();
    let want: Vec<&Value> = all
        .iter()
        .filter(|f| {
            let holds = |k: &str| f[k].as_str().unwrap().to_lowercase().contains("rl²");
            holds("path") || holds("meaning")
        })
        .collect();
    assert!(want.len() >= 2 && want.len() < all.len(), "{}", want.len());
    assert_eq!(some.iter().collect::<Vec<_>>(), want);
    let text = String::from_utf8(ok(d, &["config", "fields", "EPISODES_PER_TASK"]).stdout).unwrap();
    assert!(text.contains("train.episodes_per_task"), "{text}");
    assert!(!text.contains("train.learning_rate"), "{text}");
    let o = metarl(d, &["config", "fields", "no-such-thing"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no-such-thing") && err.contains("no field"),
        "{err}"
    );
    assert!(ls(d).is_empty(), "config fields wrote something");
}

/// Whether `section.key` is a field of the shown config's method.
fn of_method(shown: &Value, section: &str, key: &str) -> bool {
    let method = shown["agent"]["method"].as_str().unwrap();
    metarl::config::method_fields::owners(section, key).is_none_or(|o| o.contains(&method))
}
