//! Never lose a run; same seed, same bytes.

mod common;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{bin, default_config, metarl};

/// The checkpoint's bytes: the same config and seed must give the same bytes.
fn model_bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

/// `train.csv` without its `wall_s` column.
fn csv_without_wall(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let wall = header.iter().position(|h| h == "wall_s").unwrap();
    let mut rows = vec![header];
    for rec in r.records() {
        rows.push(rec.unwrap().iter().map(String::from).collect());
    }
    rows.iter_mut().for_each(|row| {
        row.remove(wall);
    });
    rows
}

#[test]
fn same_seed_same_bytes_across_runs_and_thread_counts() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    for (out, seed) in [("a", "3"), ("b", "3"), ("c", "4")] {
        let o = metarl(
            tmp.path(),
            &[
                "train", "--config", cfg, "--seed", seed, "--out", out, "--quiet",
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let model = |d: &str| model_bytes(&tmp.path().join(d).join("model.json"));
    let csv = |d: &str| csv_without_wall(&tmp.path().join(d).join("train.csv"));
    assert_eq!(model("a"), model("b"));
    assert_eq!(csv("a"), csv("b"));
    assert_ne!(model("a"), model("c"));
    // Parallel seeds: each equals training it alone, whatever the thread count.
    for (out, threads) in [("p1", "1"), ("p2", "2")] {
        let o = metarl(
            tmp.path(),
            &[
                "train",
                "--config",
                cfg,
                "--seeds",
                "2..5",
                "--threads",
                threads,
                "--out",
                out,
                "--quiet",
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(model("p1/seed-3"), model("a"));
    assert_eq!(model("p2/seed-3"), model("a"));
    assert_eq!(csv("p2/seed-3"), csv("a"));
    assert_eq!(model("p1/seed-2"), model("p2/seed-2"));
    assert_eq!(model("p1/seed-4"), model("c"));
    let seeds = std::fs::read_to_string(tmp.path().join("p2/seeds.csv")).unwrap();
    assert!(seeds.starts_with("config,seed,solved,episodes,env_steps,wall_s"));
    assert_eq!(seeds.lines().count(), 4);
    // A multi-seed run evaluates as one: mean ± 95% CI over seeds.
    let o = metarl(tmp.path(), &["eval", "--run", "p2", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["results"][0]["ci95_half_width"].is_number());
    assert!(v["results"][0]["mean_of_seed_means"].is_number());
    assert_eq!(v["train_seeds"], serde_json::json!([2, 3, 4]));
}

/// A config that keeps training for a while: early stopping is gated off.
fn long_config(dir: &Path) -> PathBuf {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(default_config()).unwrap()).unwrap();
    v["train"] = serde_json::json!({"eval_gate": 1e9, "max_episodes": 1500, "checkpoint_every": 3});
    let p = dir.join("long.json");
    std::fs::write(&p, v.to_string()).unwrap();
    p
}

#[test]
fn sigkill_leaves_a_loadable_checkpoint_and_resume_is_bit_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = long_config(tmp.path());
    let cfg = cfg.to_str().unwrap();
    let o = metarl(
        tmp.path(),
        &["train", "--config", cfg, "--out", "whole", "--quiet"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut child = bin()
        .args(["train", "--config", cfg, "--out", "killed", "--quiet"])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let model = tmp.path().join("killed/model.json");
    let start = Instant::now();
    while !model.exists() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(40));
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(model.exists(), "no checkpoint was written before the kill");
    let ck: serde_json::Value = serde_json::from_slice(&model_bytes(&model)).unwrap();
    eprintln!(
        "killed at update {} (finished: {})",
        ck["state"]["updates"],
        !ck["summary"].is_null()
    );
    assert!(
        status.code().is_none() || ck["summary"].is_null(),
        "killed after it finished?"
    );

    // What the kill left is a valid checkpoint: eval loads it.
    let o = metarl(tmp.path(), &["eval", "--run", "killed", "--trials", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    if ck["summary"].is_null() {
        let o = metarl(tmp.path(), &["train", "--resume", "killed", "--quiet"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let whole = model_bytes(&tmp.path().join("whole/model.json"));
    let resumed = model_bytes(&model);
    assert!(
        whole == resumed,
        "resumed model.json differs from the uninterrupted one"
    );
    assert_eq!(
        csv_without_wall(&tmp.path().join("whole/train.csv")),
        csv_without_wall(&tmp.path().join("killed/train.csv"))
    );
    // A finished run is not resumed again (said, exit 0), and not overwritten without --force.
    let o = metarl(tmp.path(), &["train", "--resume", "killed"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already finished"));
    assert!(model_bytes(&model) == resumed);
    let o = metarl(tmp.path(), &["train", "--config", cfg, "--out", "killed"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
}

#[test]
fn divergence_stops_with_exit_1_and_a_message() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("div.json");
    std::fs::write(
        &cfg,
        r#"{"train_variants": [{"name": "a", "params": {"masspole": 1e308}}]}"#,
    )
    .unwrap();
    let o = metarl(
        tmp.path(),
        &["train", "--config", cfg.to_str().unwrap(), "--out", "d"],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("diverged") && err.contains("update 1"),
        "{err}"
    );
    assert!(
        !tmp.path().join("d").exists(),
        "a failed run leaves nothing behind"
    );
}

/// Checkpoints of metarl 0.1's first layout (format 1, written by the binary of commit
/// dbae652) still load; an unfinished one resumes to exactly the bytes the run would have had
/// uninterrupted (`v1_unfinished.json` is that run after 10 updates, its cap raised to 40
/// episodes; `v1_resumed.json` is the whole run, written by `metarl train --config
/// tests/data/v1_tiny_config.json` at commit 56cb095, the last whose fresh runs drew every
/// network from one initialisation stream — a fresh run of today's code starts elsewhere).
#[test]
fn first_layout_checkpoints_load_and_resume_bit_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for (dir, file) in [("old", "v1_unfinished.json"), ("done", "v1_finished.json")] {
        std::fs::create_dir(d.join(dir)).unwrap();
        std::fs::copy(data.join(file), d.join(dir).join("model.json")).unwrap();
    }
    let o = metarl(d, &["eval", "--run", "done", "--trials", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = metarl(d, &["train", "--resume", "old", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resumed = model_bytes(&d.join("old/model.json"));
    let whole = model_bytes(&data.join("v1_resumed.json"));
    assert!(
        resumed == whole,
        "a resumed first-layout run differs from the uninterrupted one"
    );
}

/// Context-free runs written while they still stored an unused encoder (`agent.context =
/// "none"` and MAML, format 2, by the binary of commit c2c76bb: `metarl train --config
/// tests/data/v2_{none,maml}_config.json` with its cap at 20 episodes, then the cap raised to
/// 40 and the summary cleared) load, evaluate, and resume to exactly the bytes of a fresh run
/// of today's code, which has no encoder: their policies never depended on it. `none_rich` has
/// what the migration trims besides the networks: best parameters (early-stopping evaluations
/// ran), a context warm-up's optimizer, a regression head (no longer built for a context-free
/// run: its moments and the warm-up's optimizer go too) and a learned probe network; it loads,
/// evaluates and resumes, to other bytes than a fresh run (its head's gradient shared the
/// policy's clip in its first 20 episodes).
#[test]
fn context_free_checkpoints_with_an_unused_encoder_resume_bit_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for kind in ["none", "maml", "none_rich"] {
        let old = format!("old-{kind}");
        std::fs::create_dir(d.join(&old)).unwrap();
        let file = data.join(format!("v2_{kind}_unfinished.json"));
        std::fs::copy(&file, d.join(&old).join("model.json")).unwrap();
        let stored = String::from_utf8(model_bytes(&file)).unwrap();
        assert!(
            stored.contains("\"name\": \"encoder\""),
            "the fixture has the old layout"
        );
        // What is trimmed is the encoder's share, the leading entries: the rest is kept as is.
        let stored_json: serde_json::Value = serde_json::from_str(&stored).unwrap();
        let n: usize = stored_json["networks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|net| net["name"].as_str().unwrap().starts_with("encoder"))
            .map(|net| net["params"].as_array().unwrap().len())
            .sum();
        let tail = |v: &serde_json::Value| -> Vec<f64> {
            let all = v.as_array().unwrap();
            all[n..].iter().map(|x| x.as_f64().unwrap()).collect()
        };
        // The context objectives' heads, which a context-free run no longer builds, follow the
        // agent in the optimizer: their moments are the last entries, trimmed too.
        let heads: usize = stored_json["networks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|net| metarl::objectives::HEAD_NAMES.contains(&net["name"].as_str().unwrap()))
            .map(|net| net["params"].as_array().unwrap().len())
            .sum();
        let moments = |v: &serde_json::Value| -> Vec<f64> {
            let t = tail(v);
            t[..t.len() - heads].to_vec()
        };
        let ck = metarl::run::Checkpoint::load(&file).unwrap();
        let state = ck.state.as_ref().unwrap();
        assert_eq!(
            state.adam.m,
            moments(&stored_json["state"]["adam"]["m"]),
            "{kind}: adam.m"
        );
        assert_eq!(
            state.adam.v,
            moments(&stored_json["state"]["adam"]["v"]),
            "{kind}: adam.v"
        );
        if let Some(best) = &state.best {
            assert_eq!(
                best.agent,
                tail(&stored_json["state"]["best"]["agent"]),
                "{kind}: best"
            );
        }
        // The warm-up trained nothing but the heads: its optimizer goes with them.
        assert!(state.warmup_adam.is_none(), "{kind}: a warm-up optimizer");
        assert!(
            !ck.networks
                .iter()
                .any(|n| metarl::objectives::HEAD_NAMES.contains(&n.name.as_str())),
            "{kind}: a context objective's head"
        );
        if kind == "none_rich" {
            assert!(
                state.best.is_some()
                    && heads > 0
                    && stored_json["state"]["warmup_adam"].is_object(),
                "the rich fixture"
            );
        }
        let o = metarl(d, &["eval", "--run", &old, "--trials", "2"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        // A second copy resumed too: the migrated run continues to the same bytes each time.
        let twin = format!("twin-{kind}");
        std::fs::create_dir(d.join(&twin)).unwrap();
        std::fs::copy(&file, d.join(&twin).join("model.json")).unwrap();
        for dir in [&old, &twin] {
            let o = metarl(d, &["train", "--resume", dir, "-q"]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        assert!(
            model_bytes(&d.join(&old).join("model.json"))
                == model_bytes(&d.join(&twin).join("model.json")),
            "{kind}: two resumes of one file differ"
        );
        let config = data.join(format!("v2_{kind}_config.json"));
        let fresh = format!("fresh-{kind}");
        let mut args = vec![
            "train",
            "--config",
            config.to_str().unwrap(),
            "--out",
            &fresh,
            "-q",
        ];
        if kind == "maml" {
            // Written when MAML accepted (and ignored) an encoder's widths: no field of it now.
            args.extend(["--set", "agent.encoder_hidden=null"]);
        }
        let o = metarl(d, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let resumed = model_bytes(&d.join(&old).join("model.json"));
        // `none_rich`'s first 20 episodes ran with a regression head whose gradient shared
        // the policy's clip (what moved such baselines): its continuation is its own.
        assert_eq!(
            resumed == model_bytes(&d.join(&fresh).join("model.json")),
            kind != "none_rich",
            "{kind}: the resumed old-layout run against a fresh one"
        );
        let resumed = String::from_utf8(resumed).unwrap();
        assert!(
            resumed.contains("\"name\":\"policy\""),
            "{kind}: the policy is stored"
        );
        assert!(
            !resumed.contains("\"name\":\"encoder"),
            "{kind}: no encoder is stored"
        );
    }
}

/// A FLAP run written while its config still recorded the context method's own fields
/// (`agent.z_squash`, `agent.context`, `train.aux_weight`, … at their defaults; format 2, by
/// the binary of commit f00d0b3: `metarl train --config tests/data/v3_flap_config.json` with
/// its cap at 20 episodes, then the cap raised to 40 and the summary cleared) loads,
/// evaluates, and resumes to exactly the bytes of a fresh run of today's code, whose
/// model.json records FLAP's own fields only.
#[test]
fn flap_checkpoints_with_the_context_methods_fields_resume_bit_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let file = data.join("v3_flap_unfinished.json");
    let stored = String::from_utf8(model_bytes(&file)).unwrap();
    assert!(
        stored.contains("\"z_squash\"") && stored.contains("\"aux_weight\""),
        "the fixture has the old layout"
    );
    std::fs::create_dir(d.join("old")).unwrap();
    std::fs::copy(&file, d.join("old/model.json")).unwrap();
    let o = metarl(d, &["eval", "--run", "old", "--trials", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = metarl(d, &["train", "--resume", "old", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let config = data.join("v3_flap_config.json");
    let args = [
        "train",
        "--config",
        config.to_str().unwrap(),
        "--out",
        "fresh",
        "-q",
    ];
    let o = metarl(d, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resumed = String::from_utf8(model_bytes(&d.join("old/model.json"))).unwrap();
    assert!(
        resumed.as_bytes() == model_bytes(&d.join("fresh/model.json")),
        "the resumed old-layout FLAP run differs from a fresh one"
    );
    for field in [
        "z_squash",
        "film_gain",
        "\"context\"",
        "aux_weight",
        "kl_weight",
    ] {
        assert!(!resumed.contains(field), "{field} is no field of FLAP's");
    }
}
