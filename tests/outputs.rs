//! Every run the tool writes can be read back; no aggregate mixes runs; no run is lost.

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{bin, config_with, default_config, json, ls, metarl, ok, stderr};

/// A config that never reaches an early-stopping evaluation: it ends unsolved at the cap.
fn capped(dir: &Path, episodes: u64) -> String {
    config_with(dir, &format!("capped-{episodes}.json"), |v| {
        v["train"] = serde_json::json!({"max_episodes": episodes, "checkpoint_every": 2});
    })
    .to_string_lossy()
    .into_owned()
}

fn eval_works(dir: &Path, run: &str) -> String {
    let o = ok(dir, &["eval", "--run", run, "--trials", "2", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        v["results"].as_array().is_some_and(|r| !r.is_empty()),
        "{v}"
    );
    stderr(&o)
}

/// Solved, unsolved at the cap (single and multi-seed), resumed then unsolved, and diverged
/// after a checkpoint: `eval --run` works on each, or says exactly why.
#[test]
fn every_way_a_run_ends_can_be_read_back() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    ok(
        d,
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "solved",
            "-q",
        ],
    );
    eval_works(d, "solved");

    let cap = capped(d, 30);
    ok(d, &["train", "--config", &cap, "--out", "capped", "-q"]);
    let ck = json(&d.join("capped/model.json"));
    assert_eq!(ck["summary"]["solved"], false);
    assert!(ck["summary"]["best_score"].is_null(), "no evaluation ran");
    eval_works(d, "capped");
    ok(d, &["ablate", "--run", "capped", "--trials", "2", "-q"]);

    ok(
        d,
        &[
            "train",
            "--config",
            &cap,
            "--seeds",
            "0..2",
            "--out",
            "capped-seeds",
            "-q",
        ],
    );
    eval_works(d, "capped-seeds");

    // Resumed mid-run (a 30-episode run whose cap is then raised to 60, as a checkpoint after
    // update 5 of a 60-episode run would be), then ending unsolved at the cap.
    ok(d, &["train", "--config", &cap, "--out", "resumed", "-q"]);
    let mut ck = json(&d.join("resumed/model.json"));
    ck["summary"] = serde_json::Value::Null;
    ck["config"]["train"]["max_episodes"] = 60.into();
    std::fs::write(d.join("resumed/model.json"), ck.to_string()).unwrap();
    ok(d, &["train", "--resume", "resumed", "-q"]);
    let done = json(&d.join("resumed/model.json"));
    assert_eq!(done["summary"]["solved"], false);
    assert_eq!(
        done["summary"]["episodes"], 60,
        "the resumed run trained on"
    );
    eval_works(d, "resumed");

    // Diverged at update 2, after the checkpoint of update 1.
    let div = config_with(d, "div.json", |v| {
        v["train"] = serde_json::json!({"learning_rate": 1.7e308, "checkpoint_every": 1});
    });
    let o = metarl(
        d,
        &["train", "--config", div.to_str().unwrap(), "--out", "div"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("update 2"), "{}", stderr(&o));
    assert_eq!(
        json(&d.join("div/run.json"))["sessions"][0]["status"],
        "diverged"
    );
    let warning = eval_works(d, "div");
    assert!(
        warning.contains("has not finished training (last session: diverged)")
            && warning.contains("after update 1"),
        "{warning}"
    );
}

/// `--force` clears every output of the run it replaces, and an aggregate never mixes seeds
/// of different configs or pairs rows by position.
#[test]
fn force_leaves_no_stale_seed_and_aggregates_refuse_mixtures() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    ok(
        d,
        &[
            "train", "--config", cfg, "--seeds", "0..4", "--out", "D", "-q",
        ],
    );
    ok(d, &["eval", "--run", "D", "--trials", "2", "-q"]);
    std::fs::write(d.join("D/notes.txt"), "mine").unwrap();
    // Another config (the variants in another order) into the same directory.
    let other = config_with(d, "other.json", |v| {
        let tv = v["train_variants"].as_array_mut().unwrap();
        tv.reverse();
        v["train"] = serde_json::json!({"episodes_per_update": 6});
    });
    ok(
        d,
        &[
            "train",
            "--config",
            other.to_str().unwrap(),
            "--seeds",
            "0..2",
            "--out",
            "D",
            "--force",
            "-q",
        ],
    );
    assert_eq!(
        ls(&d.join("D")),
        [
            "notes.txt",
            "run.json",
            "seed-0",
            "seed-1",
            "seeds.csv",
            "seeds.json",
            "training_curve.csv",
            "training_curve.svg"
        ],
        "stale seeds or outputs left behind"
    );
    let o = ok(d, &["eval", "--run", "D", "--trials", "2", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["train_seeds"], serde_json::json!([0, 1]));
    assert_eq!(
        v["results"][0]["variant"], "heavy",
        "rows follow the run's own config"
    );

    // A seed directory from another config is refused, by name.
    let _ = std::fs::remove_dir_all(d.join("D/seed-1"));
    ok(
        d,
        &[
            "train", "--config", cfg, "--seed", "1", "--out", "D/seed-1", "-q",
        ],
    );
    let o = metarl(d, &["eval", "--run", "D", "--trials", "2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("seed-1") && stderr(&o).contains("different config"),
        "{}",
        stderr(&o)
    );

    // Single-seed --force into a multi-seed directory, then the reverse: no mixture.
    ok(
        d,
        &["train", "--config", cfg, "--out", "D", "--force", "-q"],
    );
    assert_eq!(
        ls(&d.join("D")),
        [
            "model.json",
            "notes.txt",
            "run.json",
            "train.csv",
            "training_curve.svg"
        ]
    );
    ok(
        d,
        &[
            "train", "--config", cfg, "--seeds", "3..5", "--out", "D", "--force", "-q",
        ],
    );
    assert_eq!(
        ls(&d.join("D")),
        [
            "notes.txt",
            "run.json",
            "seed-3",
            "seed-4",
            "seeds.csv",
            "seeds.json",
            "training_curve.csv",
            "training_curve.svg"
        ]
    );
    assert_eq!(
        std::fs::read_to_string(d.join("D/notes.txt")).unwrap(),
        "mine"
    );
}

/// A config that trains for a while (early stopping gated off), checkpointing often.
fn long(dir: &Path) -> String {
    config_with(dir, "long.json", |v| {
        v["train"] =
            serde_json::json!({"eval_gate": 1e9, "max_episodes": 600, "checkpoint_every": 5});
    })
    .to_string_lossy()
    .into_owned()
}

fn interrupt(pid: u32) {
    let status = std::process::Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// SIGINT mid-way through a multi-seed run: exit 130 with the resume command; `--resume`
/// finishes the missing seeds (stray temporary files removed) and the result is bit-identical
/// to an uninterrupted run.
#[test]
fn an_interrupted_multi_seed_run_resumes_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = long(d);
    ok(
        d,
        &[
            "train",
            "--config",
            &cfg,
            "--seeds",
            "0..6",
            "--threads",
            "2",
            "--out",
            "whole",
            "-q",
        ],
    );

    let child = bin()
        .args([
            "train",
            "--config",
            &cfg,
            "--seeds",
            "0..6",
            "--threads",
            "2",
            "--out",
            "cut",
            "-q",
        ])
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let first = d.join("cut/seed-0/model.json");
    let start = Instant::now();
    while !first.exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(2));
    }
    interrupt(child.id());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("metarl train --resume cut"), "{err}");
    assert!(!d.join("cut/seeds.csv").exists());
    assert!(
        !d.join("cut/seed-5/model.json").exists(),
        "interrupted too late to test"
    );
    assert!(
        !d.join("cut/.lock").exists(),
        "the lock outlived the process"
    );
    let stray = d.join("cut/seed-0/.model.json.tmp-999999");
    std::fs::write(&stray, "half").unwrap();

    let o = ok(d, &["train", "--resume", "cut", "-q"]);
    assert!(o.stdout.is_empty());
    assert!(!stray.exists(), "stray temporary file not removed");
    for s in 0..6 {
        let a = std::fs::read(d.join(format!("whole/seed-{s}/model.json"))).unwrap();
        let b = std::fs::read(d.join(format!("cut/seed-{s}/model.json"))).unwrap();
        assert!(a == b, "seed {s} differs after resume");
    }
    assert_eq!(
        std::fs::read_to_string(d.join("cut/seeds.csv"))
            .unwrap()
            .lines()
            .count(),
        7
    );
    // Resuming what has finished says so and succeeds.
    ok(d, &["train", "--resume", "cut", "-q"]);
}

/// Two processes started together into one directory: one trains, the other is refused with
/// a message; the directory holds one complete run.
#[test]
fn one_writer_per_run_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = long(d);
    for round in 0..3 {
        let out = format!("same-{round}");
        let spawn = || {
            bin()
                .args(["train", "--config", &cfg, "--out", &out, "-q"])
                .current_dir(d)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn(), spawn());
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let wins = [&a, &b].iter().filter(|o| o.status.success()).count();
        assert_eq!(wins, 1, "round {round}: exactly one writer may succeed");
        let loser = if a.status.success() { &b } else { &a };
        let msg = String::from_utf8_lossy(&loser.stderr);
        assert!(
            msg.contains("is being written by metarl process")
                || msg.contains("already holds a run"),
            "{msg}"
        );
        assert_eq!(
            json(&d.join(&out).join("model.json"))["summary"]["solved"],
            false
        );
    }
}

/// An existing directory is never removed by a failed run, and a pointer that cannot be
/// recorded is a warning.
#[test]
fn never_delete_what_the_tool_did_not_create() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let bad = config_with(d, "nan.json", |v| {
        v["train_variants"][0]["params"]["masspole"] = 1e308.into();
    });
    std::fs::create_dir(d.join("mine")).unwrap();
    let o = metarl(
        d,
        &["train", "--config", bad.to_str().unwrap(), "--out", "mine"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        d.join("mine").is_dir(),
        "removed a directory it did not create"
    );
    assert!(ls(&d.join("mine")).is_empty());
    // `runs` is a file here, so runs/latest cannot be written: a warning, exit 0.
    std::fs::write(d.join("runs"), "not a directory").unwrap();
    let cfg = default_config();
    let o = ok(
        d,
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "elsewhere",
            "-q",
        ],
    );
    assert!(
        stderr(&o).contains("could not record the latest run"),
        "{}",
        stderr(&o)
    );
    assert!(d.join("elsewhere/model.json").is_file());
}

/// A latest-run pointer to a directory that is gone says so (it read "model.json not found;
/// train a model first" when a bench's temporary run had been recorded).
#[test]
fn a_dangling_latest_run_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::create_dir(d.join("runs")).unwrap();
    std::fs::write(d.join("runs/latest"), d.join("gone").to_str().unwrap()).unwrap();
    for cmd in ["eval", "ablate"] {
        let o = metarl(d, &[cmd]);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("runs/latest") && err.contains("gone") && err.contains("no longer exists"),
            "{cmd}: {err}"
        );
    }
    // A --run that does not exist says so (not "train a model first").
    let o = metarl(d, &["eval", "--run", "nowhere"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--run nowhere: no such directory"),
        "{}",
        stderr(&o)
    );
    // runs/latest that is not the tool's file is not "no run yet".
    std::fs::remove_file(d.join("runs/latest")).unwrap();
    std::fs::create_dir(d.join("runs/latest")).unwrap();
    let o = metarl(d, &["eval"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("runs/latest") && stderr(&o).contains("cannot be read"),
        "{}",
        stderr(&o)
    );
}

/// Read-only use of a run: --no-write writes nothing, --out writes elsewhere.
#[test]
fn evaluation_can_write_elsewhere_or_nowhere() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    ok(
        d,
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "r",
            "-q",
        ],
    );
    let before = ls(&d.join("r"));
    ok(d, &["eval", "--run", "r", "--no-write", "--trials", "2"]);
    ok(d, &["ablate", "--run", "r", "--no-write", "--trials", "2"]);
    assert_eq!(ls(&d.join("r")), before);
    ok(
        d,
        &[
            "eval",
            "--run",
            "r",
            "--out",
            "elsewhere",
            "--trials",
            "2",
            "-q",
        ],
    );
    assert_eq!(ls(&d.join("r")), before);
    assert!(d.join("elsewhere/eval-train-unseen.csv").is_file());
    // Not into another run: its own evaluations would be replaced and read as its results.
    ok(
        d,
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--seed",
            "1",
            "--out",
            "r1",
            "-q",
        ],
    );
    let theirs = ls(&d.join("r1"));
    for cmd in ["eval", "ablate"] {
        let o = metarl(
            d,
            &[cmd, "--run", "r", "--out", "r1", "--trials", "2", "-q"],
        );
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        assert!(stderr(&o).contains("holds another run"), "{}", stderr(&o));
        assert_eq!(ls(&d.join("r1")), theirs, "{cmd} wrote into another run");
    }
    // The run's own directory, however spelt, is its own.
    ok(
        d,
        &["eval", "--run", "r", "--out", "./r/", "--trials", "2", "-q"],
    );
}

/// Statistics that need more samples are withheld and say why; a mismatched context with no
/// donor is an error; no median of nothing.
#[test]
fn statistics_are_named_and_withheld_when_unsupported() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    ok(
        d,
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "r",
            "-q",
        ],
    );
    let o = ok(d, &["eval", "--run", "r", "--trials", "1", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let q = &v["context_quality"];
    assert!(q["fits"][0]["r2_train_in_sample"].is_null(), "{q}");
    assert!(
        q["notes"][0].as_str().unwrap().contains("raise --trials"),
        "{q}"
    );
    let o = ok(d, &["eval", "--run", "r", "--trials", "1"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("n/a"));

    let single = config_with(d, "single.json", |v| {
        v["train_variants"] = serde_json::json!([{"name": "only"}]);
        v["unseen_variants"] = serde_json::json!([]);
        v["train"] = serde_json::json!({"max_episodes": 12});
    });
    // Two seeds of `single` into `out`, with `extra` flags; the table printed.
    let train = |out: &str, extra: &[&str]| -> String {
        let cfg = single.to_str().unwrap();
        let mut args = vec!["train", "--config", cfg, "--seeds", "0..2", "--out", out];
        args.extend_from_slice(extra);
        String::from_utf8_lossy(&ok(d, &args).stdout).into_owned()
    };
    train("one", &["-q"]);
    let table = train("one", &["--force"]);
    assert!(
        table.contains("no seed solved") && !table.contains("NaN"),
        "{table}"
    );
    // No column can be above a threshold of 200 (the cap): no note.
    let table = train("top", &["--set", "eval.threshold=200"]);
    assert!(!table.contains("solve_streak"), "{table}");
    // Unsolved (the default gate, 100, is never reached in 12 episodes) yet above a threshold
    // of 5: the table says why.
    let table = train("low", &["--set", "eval.threshold=5"]);
    assert!(
        table.contains("no seed solved") && table.contains("train.solve_streak = 2 times"),
        "{table}"
    );
    // An ad-hoc variant of a multi-seed run: each seed's mean is its own run's, on its trials.
    let json = |args: &[&str]| -> serde_json::Value {
        serde_json::from_slice(&ok(d, args).stdout).unwrap()
    };
    let v = "masspole=0.3,length=0.7";
    let all = json(&[
        "eval",
        "--run",
        "one",
        "--variant",
        v,
        "--trials",
        "3",
        "--json",
    ]);
    let row = &all["results"][0];
    assert_eq!(
        (row["variant"].as_str(), row["split"].as_str()),
        (Some(v), Some("custom"))
    );
    assert_eq!(
        all["results"].as_array().unwrap().len(),
        1,
        "the ad-hoc variant alone"
    );
    for (i, seed) in ["one/seed-0", "one/seed-1"].into_iter().enumerate() {
        let own = json(&[
            "eval",
            "--run",
            seed,
            "--variant",
            v,
            "--trials",
            "3",
            "--json",
        ]);
        assert_eq!(row["seed_means"][i], own["results"][0]["mean"], "{seed}");
    }
    let o = metarl(d, &["ablate", "--run", "one/seed-0", "--trials", "2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("needs another variant"),
        "{}",
        stderr(&o)
    );
}

/// Flags that make no sense in a mode are errors that say so; every command takes -q.
#[test]
fn command_line_mistakes_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    for (args, expect) in [
        (
            vec!["train", "--config", cfg, "--seeds", "10..0"],
            "below the start",
        ),
        (
            vec!["train", "--config", cfg, "--seeds", "5..5"],
            "is empty",
        ),
        (
            vec!["train", "--config", cfg, "--seeds", "1,1,2"],
            "listed twice",
        ),
        (
            vec!["train", "--config", cfg, "--threads", "2"],
            "--threads applies to --seeds",
        ),
        (vec!["eval", "--sweep-masspole", "0.1:1:3"], "--sweep"),
        (
            vec![
                "eval",
                "--run",
                "x",
                "--variant",
                "masspole=0.1,masspole=0.2",
            ],
            "given twice",
        ),
    ] {
        let o = metarl(d, &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{args:?}: {}", stderr(&o));
    }
    assert!(
        !d.join("runs").exists(),
        "a refused command wrote something"
    );
    for cmd in ["train", "eval", "ablate"] {
        let o = ok(d, &[cmd, "--help"]);
        let help = String::from_utf8_lossy(&o.stdout);
        assert!(help.contains("--quiet"), "{cmd}");
        assert!(help.contains("default"), "{cmd} help states defaults");
    }
}

/// A seed that diverged after a checkpoint is reported as diverged — `--resume` does not
/// repeat the divergence forever and `eval` does not send the user back to `--resume`.
#[test]
fn a_diverged_seed_is_reported_not_resumed_forever() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    let div = [
        "train",
        "--config",
        cfg,
        "--seeds",
        "0..2",
        "--out",
        "ds",
        "-q",
        "--set",
        "train.learning_rate=1.7e308",
        "--set",
        "train.checkpoint_every=1",
    ];
    let o = metarl(d, &div);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("diverged"), "{}", stderr(&o));
    let o = metarl(d, &["train", "--resume", "ds", "-q"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("resuming would repeat it"),
        "{}",
        stderr(&o)
    );
    let o = metarl(d, &["eval", "--run", "ds", "--trials", "2"]);
    assert_eq!(o.status.code(), Some(1), "a failed run: {}", stderr(&o));
    assert!(
        stderr(&o).contains("diverged") && !stderr(&o).contains("--resume"),
        "{}",
        stderr(&o)
    );
}

/// A seed that diverges before its first checkpoint leaves no empty directory; its run.json
/// records the divergence, so `runs` and `eval` name the seed and say that resuming would
/// repeat it, `--resume` refuses before training anything, and `--force` clears the record.
#[test]
fn a_seed_diverged_before_its_first_checkpoint_is_named_not_resumed() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    // One thread: seed 0 diverges and the run stops before seeds 1 and 2 start.
    let div = [
        "train",
        "--config",
        cfg,
        "--set",
        "train.entropy_coef=1e308",
        "--seeds",
        "0..3",
        "--threads",
        "1",
        "--out",
        "dvm",
        "-q",
    ];
    let seed_dirs = || -> Vec<String> {
        ls(&d.join("dvm"))
            .into_iter()
            .filter(|n| n.starts_with("seed-"))
            .collect()
    };
    let o = metarl(d, &div);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("seed 0: training diverged"),
        "{}",
        stderr(&o)
    );
    assert_eq!(seed_dirs(), ["seed-0"], "no empty seed directories");
    let sdir = d.join("dvm/seed-0");
    assert_eq!(ls(&sdir), ["run.json"], "only the record of its divergence");
    let info = json(&sdir.join("run.json"));
    assert_eq!(info["sessions"].as_array().unwrap().len(), 1, "{info}");
    assert_eq!(info["sessions"][0]["status"], "diverged", "{info}");
    assert_eq!(
        json(&d.join("dvm/run.json"))["sessions"][0]["status"],
        "diverged"
    );
    let o = ok(d, &["runs", "dvm", "--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rows[0]["status"], "diverged", "{rows}");
    let problems = rows[0]["problems"].to_string();
    // The retrain command keeps the plan's seeds: without them --force makes a single run.
    assert!(
        problems.contains("seed 0 diverged before its first checkpoint")
            && problems.contains("resuming would repeat it")
            && problems.contains("--seeds 0..3 --out")
            && problems.contains("--force"),
        "{problems}"
    );
    let o = metarl(d, &["eval", "--run", "dvm", "--trials", "2"]);
    assert_eq!(o.status.code(), Some(1), "a failed run: {}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("seed(s) 0") && err.contains("resuming would repeat it"),
        "{err}"
    );
    assert!(
        !err.contains("--resume") && !err.contains("--aggregate"),
        "{err}"
    );
    // --resume refuses before any seed trains, on two threads too.
    let o = metarl(d, &["train", "--resume", "dvm", "--threads", "2", "-q"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("seed 0") && err.contains("resuming would repeat it"),
        "{err}"
    );
    assert!(!err.contains("Lower train.learning_rate"), "{err}");
    assert_eq!(seed_dirs(), ["seed-0"], "no other seed started");
    let sessions = json(&d.join("dvm/run.json"))["sessions"].clone();
    assert_eq!(
        sessions.as_array().unwrap().last().unwrap()["status"],
        "diverged",
        "{sessions}"
    );
    // --force with other settings clears the records and retrains every seed.
    let mut retrain: Vec<&str> = div
        .iter()
        .copied()
        .filter(|a| !a.contains("entropy"))
        .collect();
    retrain.retain(|a| *a != "--set");
    retrain.push("--force");
    ok(d, &retrain);
    for s in ["seed-0", "seed-1", "seed-2"] {
        assert!(d.join("dvm").join(s).join("model.json").is_file(), "{s}");
    }
}

/// A seed directory retrained with another config is a problem `runs` names (the seed and the
/// first differing field), and `eval`'s refusal names the commands that mend it.
#[test]
fn runs_flags_a_seed_trained_with_another_config() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = capped(d, 8);
    let other = config_with(d, "other.json", |v| {
        v["name"] = "other".into();
        v["train"] = serde_json::json!({"max_episodes": 8, "checkpoint_every": 2});
    });
    ok(
        d,
        &[
            "train", "--config", &cfg, "--seeds", "0..2", "--out", "ms", "-q",
        ],
    );
    let listed = |d: &Path| -> serde_json::Value {
        let o = ok(d, &["runs", "ms", "--json"]);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()[0].clone()
    };
    assert_eq!(listed(d)["problems"], serde_json::json!([]));
    let (other, sdir) = (other.to_str().unwrap(), "ms/seed-1");
    ok(
        d,
        &[
            "train", "--config", other, "--seed", "1", "--out", sdir, "--force", "-q",
        ],
    );
    let row = listed(d);
    let problems: Vec<String> = serde_json::from_value(row["problems"].clone()).unwrap();
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].starts_with("seed 1: trained with a different config")
            && problems[0].contains("`name` differs")
            && problems[0].contains("`metarl train --resume ms`"),
        "{problems:?}"
    );
    let o = metarl(d, &["eval", "--run", "ms", "--trials", "2"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`name` differs")
            && stderr(&o).contains("`metarl train --config … --seeds 0,1 --out ms --force`"),
        "{}",
        stderr(&o)
    );
    // The mend it names works: moved aside, the seed is retrained with the run's config.
    std::fs::rename(d.join(sdir), d.join("aside")).unwrap();
    ok(d, &["train", "--resume", "ms", "-q"]);
    assert_eq!(listed(d)["problems"], serde_json::json!([]));
    eval_works(d, "ms");
}

/// A directory of the user's: files named like outputs are never replaced, a `model.json`
/// metarl did not write is never deleted, `--run FILE` is bad input, an `eval` does not write
/// into a directory another process holds, and an oracle's context is labelled as such.
#[test]
fn the_users_files_and_other_writers_are_respected() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    std::fs::create_dir(d.join("mine")).unwrap();
    std::fs::write(d.join("mine/train.csv"), "my data").unwrap();
    for force in [false, true] {
        let mut args = vec!["train", "--config", cfg, "--out", "mine", "-q"];
        if force {
            args.push("--force");
        }
        let o = metarl(d, &args);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("`train.csv`"), "{}", stderr(&o));
    }
    assert_eq!(
        std::fs::read_to_string(d.join("mine/train.csv")).unwrap(),
        "my data"
    );
    std::fs::create_dir(d.join("weights")).unwrap();
    std::fs::write(d.join("weights/model.json"), r#"{"my": "weights"}"#).unwrap();
    let o = metarl(
        d,
        &[
            "train", "--config", cfg, "--out", "weights", "--force", "-q",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        d.join("weights/model.json").is_file(),
        "deleted a model.json metarl did not write"
    );

    let oracle = [
        "train",
        "--config",
        cfg,
        "--out",
        "o",
        "-q",
        "--set",
        "agent.context=oracle",
    ];
    ok(d, &oracle);
    let o = ok(d, &["eval", "--run", "o", "--trials", "2", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["results"][0]["context"], "oracle");
    let o = metarl(d, &["eval", "--run", "o/model.json"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("pass the run's directory"),
        "{}",
        stderr(&o)
    );
    let held = metarl::fsio::DirLock::acquire(&d.join("o")).unwrap();
    let o = metarl(d, &["eval", "--run", "o", "--trials", "2"]);
    // A lock held by a live process: exit 1, as for `train` into it (README: exit codes).
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("--no-write"), "{}", stderr(&o));
    ok(d, &["eval", "--run", "o", "--trials", "2", "--no-write"]);
    drop(held);
}
