//! SIGINT/SIGTERM during an evaluation (`eval`, `ablate`, `adapt`, single and multi-seed):
//! exit 130 with one line that says so, nothing written, the lock gone, an `--out` directory
//! removed only if this invocation created it.

mod common;

use std::path::Path;
use std::process::{Child, Stdio};

use common::{bin, default_config, ls, ok};

/// A run of the default config with `unseen` extra unseen variants (more batches of trials for
/// `ablate` and `adapt` than can finish before the signal), trained in `dir/name`.
fn trained(dir: &Path, name: &str, unseen: usize, seeds: Option<&str>) -> String {
    let cfg = common::config_with(dir, &format!("{name}.json"), |v| {
        let extra: Vec<serde_json::Value> = (0..unseen)
            .map(|i| {
                serde_json::json!({"name": format!("u{i}"), "params": {
                    "masspole": 0.0113 + (i % 50) as f64 * 0.0317,
                    "length": 0.1071 + (i / 50) as f64 * 0.0293}})
            })
            .collect();
        v["unseen_variants"].as_array_mut().unwrap().extend(extra);
    });
    let cfg = cfg.to_string_lossy().into_owned();
    let mut args = vec!["train", "--config", &cfg, "--out", name, "-q"];
    if let Some(s) = seeds {
        args.extend(["--seeds", s]);
    }
    ok(dir, &args);
    name.to_string()
}

/// Start `metarl ARGS` in `dir`; once `lock` exists (the evaluation holds its destination and
/// works), send `signal`; the exit code and stderr.
fn interrupted(dir: &Path, args: &[&str], lock: &Path, signal: &str) -> (Option<i32>, String) {
    let mut child: Child = bin()
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while !lock.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            panic!(
                "metarl {args:?} ended ({status}) before taking its lock: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let sent = std::process::Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Exit 130 and one line on stderr that names an interrupted evaluation (not a training's
/// "after the current update").
fn assert_interrupted((code, err): (Option<i32>, String), what: &str) {
    assert_eq!(code, Some(130), "{what}: {err}");
    assert_eq!(
        err.trim_end(),
        "metarl: error: interrupted; the evaluation stopped before writing its results",
        "{what}"
    );
}

/// A sweep far too big to finish: SIGINT stops it; the --out directory it made is gone, the
/// run directory holds what training wrote, and a directory that existed keeps its file.
#[test]
fn an_interrupted_sweep_writes_nothing_and_removes_only_what_it_made() {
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
    let trained = ls(&d.join("r"));
    let sweep = |out: &'static str| {
        let mut a = vec![
            "eval",
            "--run",
            "r",
            "--sweep",
            "--sweep-masspole",
            "0.01:3:200",
            "--sweep-length",
            "0.05:3:200",
            "-q",
        ];
        if !out.is_empty() {
            a.extend(["--out", out]);
        }
        a
    };

    // --out made by this invocation (and its parent): removed, parent kept.
    std::fs::create_dir(d.join("x")).unwrap();
    let r = interrupted(d, &sweep("x/new"), &d.join("x/new/.lock"), "-INT");
    assert_interrupted(r, "eval --out new");
    assert!(ls(&d.join("x")).is_empty(), "{:?}", ls(&d.join("x")));

    // An --out that existed, with a user's file: kept as it was (no lock, no output).
    std::fs::create_dir(d.join("mine")).unwrap();
    std::fs::write(d.join("mine/notes.txt"), "mine").unwrap();
    let r = interrupted(d, &sweep("mine"), &d.join("mine/.lock"), "-TERM");
    assert_interrupted(r, "eval --out mine");
    assert_eq!(ls(&d.join("mine")), ["notes.txt"]);
    assert_eq!(
        std::fs::read_to_string(d.join("mine/notes.txt")).unwrap(),
        "mine"
    );

    // An empty --out that existed: kept.
    std::fs::create_dir(d.join("empty")).unwrap();
    let r = interrupted(d, &sweep("empty"), &d.join("empty/.lock"), "-INT");
    assert_interrupted(r, "eval --out empty");
    assert!(ls(&d.join("empty")).is_empty());

    // No --out: the run directory, as training left it.
    let r = interrupted(d, &sweep(""), &d.join("r/.lock"), "-INT");
    assert_interrupted(r, "eval into the run");
    assert_eq!(ls(&d.join("r")), trained);
}

/// `ablate` and `adapt` of a single run and `eval`/`ablate` of a multi-seed run stop within
/// their variants' batches of trials: exit 130, no outputs, no lock, no --out directory.
#[test]
fn interrupted_ablate_adapt_and_multi_seed_evaluations_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let single = trained(d, "one", 600, None);
    let multi = trained(d, "multi", 600, Some("0..2"));
    let trained_single = ls(&d.join(&single));
    let trained_multi = ls(&d.join(&multi));
    // (`eval --aggregate` lets its lock go while it evaluates: nothing to wait for here.)
    let cases: [(&str, &[&str]); 4] = [
        (&single, &["ablate", "--trials", "50"]),
        (&single, &["adapt", "shots", "--trials", "50"]),
        (&multi, &["eval", "--trials", "50"]),
        (&multi, &["ablate", "--trials", "50"]),
    ];
    for (run, what) in cases {
        let mut args: Vec<&str> = what.to_vec();
        args.extend(["--run", run, "--out", "out", "-q"]);
        let r = interrupted(d, &args, &d.join("out/.lock"), "-INT");
        assert_interrupted(r, &format!("{what:?} of {run}"));
        assert!(!d.join("out").exists(), "{what:?} of {run}: out/ left");
    }
    // Into the run directories themselves: nothing added, no lock left.
    for (run, what, before) in [
        (&single, "ablate", &trained_single),
        (&multi, "ablate", &trained_multi),
    ] {
        let args = [what, "--run", run, "--trials", "50", "-q"];
        let r = interrupted(d, &args, &d.join(run).join(".lock"), "-INT");
        assert_interrupted(r, &format!("{what} into {run}"));
        assert_eq!(&ls(&d.join(run)), before, "{what} into {run}");
    }
}

/// An interrupted study names one way on: its own command again (a mode's `train --resume`
/// would skip the study's evaluations).
#[test]
fn an_interrupted_study_says_to_run_the_study_again() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let args = [
        "study",
        "--config",
        cfg.to_str().unwrap(),
        "--seeds",
        "0..2",
        "--contexts",
        "learned,none",
        "--out",
        "S",
        "-q",
    ];
    let (code, err) = interrupted(d, &args, &d.join("S/.lock"), "-INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(
        err.trim_end().ends_with(
            "interrupted; the study is checkpointed. Run the same `metarl study` command again \
             to continue it"
        ),
        "{err}"
    );
    assert!(!err.contains("--resume"), "{err}");
    assert!(d.join("S/study-plan.json").is_file());
}

/// An interrupted shard names the slice's resume (`--shard K/N`), once; a study's shard names
/// the study's command.
#[test]
fn an_interrupted_shard_names_its_slice() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/reversed.json");
    let cfg = cfg.to_str().unwrap();
    let train = [
        "train", "--config", cfg, "--seeds", "0..8", "--shard", "1/2", "--out", "T", "-q",
    ];
    let (code, err) = interrupted(d, &train, &d.join("T/seeds.json"), "-INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(
        err.trim_end()
            .ends_with("Continue the slice with `metarl train --resume T --shard 1/2`"),
        "{err}"
    );
    assert_eq!(err.matches("--resume").count(), 1, "{err}");
    let study = [
        "study",
        "--config",
        cfg,
        "--seeds",
        "0..8",
        "--contexts",
        "learned,none",
        "--shard",
        "1/2",
        "--out",
        "S",
        "-q",
    ];
    let (code, err) = interrupted(d, &study, &d.join("S/study-plan.json"), "-INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(
        err.contains("Run the same `metarl study` command again"),
        "{err}"
    );
    assert!(!err.contains("--resume"), "{err}");
}
