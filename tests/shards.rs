//! Sharded multi-seed runs (`train --shard K/N`): shards started together into one directory
//! add up to the unsharded run bit for bit; `--aggregate` evaluates what has finished and names
//! what has not; bad shard arguments write nothing.

mod common;

use std::path::Path;
use std::process::{Output, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use common::{bin, default_config, json, ls, metarl, ok, stderr};

/// `seeds.csv` without its wall-clock columns.
fn seeds_csv_without_clock(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !["wall_s", "eval_s"].contains(&header[i]))
        .collect();
    assert_eq!(keep.len(), header.len() - 2, "{header:?}");
    std::iter::once(header.join(","))
        .chain(lines.map(String::from))
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| cells[i].to_string()).collect()
        })
        .collect()
}

fn stdout_json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Three shard processes spawned at once into one directory: every seed's `model.json` is
/// byte-identical to the unsharded run's, `seeds.csv` too (wall clock aside), `eval --aggregate`
/// gives the unsharded `eval`'s results, and `run.json` holds one finished session per shard.
#[test]
fn three_shards_at_once_equal_the_unsharded_run() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    ok(
        d,
        &[
            "train", "--config", cfg, "--seeds", "0..6", "--out", "whole", "-q",
        ],
    );
    let shards: Vec<_> = (0..3)
        .map(|k| {
            bin()
                .args([
                    "train", "--config", cfg, "--seeds", "0..6", "--out", "sharded",
                ])
                .args(["--shard", &format!("{k}/3"), "--threads", "1", "-q"])
                .current_dir(d)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (k, child) in shards.into_iter().enumerate() {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "shard {k}/3: {}", stderr(&o));
    }
    for s in 0..6 {
        let a = std::fs::read(d.join(format!("whole/seed-{s}/model.json"))).unwrap();
        let b = std::fs::read(d.join(format!("sharded/seed-{s}/model.json")));
        assert!(b.is_ok(), "seed {s} was not trained by any shard");
        assert!(
            a == b.unwrap(),
            "seed {s}: model.json differs from the unsharded run"
        );
    }
    assert_eq!(ls(&d.join("whole")), ls(&d.join("sharded")));
    assert_eq!(
        std::fs::read(d.join("whole/seeds.json")).unwrap(),
        std::fs::read(d.join("sharded/seeds.json")).unwrap()
    );
    assert_eq!(
        seeds_csv_without_clock(&d.join("whole/seeds.csv")),
        seeds_csv_without_clock(&d.join("sharded/seeds.csv"))
    );

    let info = json(&d.join("sharded/run.json"));
    let sessions = info["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 3, "one session per shard: {info}");
    let mut shards_seen: Vec<String> = sessions
        .iter()
        .map(|s| {
            assert_eq!(s["status"], "finished", "{s}");
            let cmd: Vec<&str> = s["command"]
                .as_array()
                .unwrap()
                .iter()
                .map(|a| a.as_str().unwrap())
                .collect();
            let at = cmd.iter().position(|a| *a == "--shard").unwrap();
            cmd[at + 1].to_string()
        })
        .collect();
    shards_seen.sort();
    assert_eq!(shards_seen, ["0/3", "1/3", "2/3"]);

    let whole = stdout_json(&ok(d, &["eval", "--run", "whole", "--json"]));
    let agg = stdout_json(&ok(
        d,
        &["eval", "--run", "sharded", "--aggregate", "--json"],
    ));
    let plain = stdout_json(&ok(d, &["eval", "--run", "sharded", "--json"]));
    for key in ["train_seeds", "trials", "actions", "results", "over_seeds"] {
        assert_eq!(whole[key], agg[key], "eval --aggregate differs in `{key}`");
        assert_eq!(whole[key], plain[key], "eval differs in `{key}`");
    }
    assert_eq!(
        agg["aggregate"],
        serde_json::json!({
            "planned_seeds": [0, 1, 2, 3, 4, 5],
            "complete_seeds": [0, 1, 2, 3, 4, 5],
            "missing_seeds": [],
        })
    );
    assert!(
        whole.get("aggregate").is_none(),
        "no --aggregate, no new key"
    );

    // Every shard has finished: resuming one says so and changes nothing.
    let o = ok(d, &["train", "--resume", "sharded", "--shard", "1/3", "-q"]);
    assert!(stderr(&o).contains("already finished"), "{}", stderr(&o));
}

/// Seed 2 of `plan` in `dir` trained for one update and stopped, as Ctrl-C leaves it.
fn interrupted_seed(dir: &Path, seed: u64) {
    use metarl::run::single::train_in;
    let plan = metarl::run::seeds::SeedsPlan::load(dir).unwrap().unwrap();
    let sdir = plan.seed_dir(dir, seed);
    std::fs::create_dir_all(&sdir).unwrap();
    let stop = AtomicBool::new(true);
    let mut control = metarl::run::Control {
        stop: &stop,
        progress: &mut |_, _| {},
    };
    let trainer = metarl::train::Trainer::new(plan.config.clone(), seed);
    let r = train_in(
        trainer,
        &sdir,
        metarl::run::RunInfo::default(),
        &mut control,
    );
    assert!(matches!(r, Err(metarl::Error::Interrupted { .. })), "{r:?}");
}

/// A partly trained sharded run: `--aggregate` evaluates the finished seeds and names each
/// missing one with why (running, interrupted, not started, diverged) in the table, `--json`
/// and the CSV; without it, `eval` refuses. A seed another process holds is not trained by a
/// shard, and a shard waits while another process updates the shared files.
#[test]
fn aggregate_names_the_missing_seeds_and_locks_are_respected() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    let shard = |k: &str| -> Vec<String> {
        [
            "train", "--config", cfg, "--seeds", "0..6", "--out", "part", "--shard", k,
        ]
        .iter()
        .map(|s| s.to_string())
        .chain(["--threads".into(), "1".into(), "-q".into()])
        .collect()
    };
    let args = shard("0/3");
    ok(d, &args.iter().map(String::as_str).collect::<Vec<_>>());
    let part = d.join("part");
    std::fs::create_dir_all(part.join("seed-1")).unwrap();
    let held = metarl::fsio::DirLock::acquire(&part.join("seed-1")).unwrap();
    // Seed 4: a start killed before its first checkpoint leaves only its run.json.
    std::fs::create_dir_all(part.join("seed-4")).unwrap();
    std::fs::copy(part.join("seed-0/run.json"), part.join("seed-4/run.json")).unwrap();
    interrupted_seed(&part, 2);
    interrupted_seed(&part, 5);
    let mut info = metarl::run::RunInfo::load(&part.join("seed-5")).unwrap();
    info.sessions.last_mut().unwrap().status = metarl::run::Status::Diverged;
    info.save(&part.join("seed-5")).unwrap();

    let o = metarl(d, &["eval", "--run", "part", "--trials", "2"]);
    assert_eq!(o.status.code(), Some(1), "a failed run: {}", stderr(&o));
    assert!(stderr(&o).contains("--aggregate"), "{}", stderr(&o));

    let o = ok(
        d,
        &[
            "eval",
            "--run",
            "part",
            "--aggregate",
            "--trials",
            "2",
            "--json",
        ],
    );
    let v = stdout_json(&o);
    assert_eq!(v["train_seeds"], serde_json::json!([0, 3]));
    assert_eq!(
        v["aggregate"]["planned_seeds"],
        serde_json::json!([0, 1, 2, 3, 4, 5])
    );
    let missing: Vec<(u64, String, Option<u64>)> = v["aggregate"]["missing_seeds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["seed"].as_u64().unwrap(),
                m["state"].as_str().unwrap().to_string(),
                m["updates"].as_u64(),
            )
        })
        .collect();
    assert_eq!(
        missing,
        [
            (1, "running".into(), None),
            (2, "interrupted".into(), Some(1)),
            (4, "not_started".into(), None),
            (5, "diverged".into(), Some(1)),
        ]
    );
    assert!(
        stderr(&o).contains("aggregating 2 of 6 planned seeds"),
        "{}",
        stderr(&o)
    );

    let o = ok(
        d,
        &["eval", "--run", "part", "--aggregate", "--trials", "2"],
    );
    let text = String::from_utf8_lossy(&o.stdout);
    for expect in [
        "aggregate: 2 of 6 planned seeds; missing seed 1 (running: metarl process",
        "seed 2 (interrupted after update 1), seed 4 (not started), seed 5 (diverged after update 1)",
    ] {
        assert!(text.contains(expect), "`{expect}` not in\n{text}");
    }

    ok(
        d,
        &[
            "ablate",
            "--run",
            "part",
            "--aggregate",
            "--trials",
            "2",
            "-q",
        ],
    );
    let csv = std::fs::read_to_string(part.join("ablation-train-unseen.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!(col("train_seeds"), "0;3");
    assert_eq!(col("planned_seeds"), "0;1;2;3;4;5");
    assert_eq!(
        col("missing_seeds"),
        "1:running;2:interrupted;4:not_started;5:diverged"
    );

    // Shard 1/3 (seeds 1, 4) does not train seed 1 while another process holds it.
    let o = metarl(
        d,
        &[
            "train",
            "--resume",
            "part",
            "--shard",
            "1/3",
            "--threads",
            "1",
            "-q",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("seed 1: ") && stderr(&o).contains("is being written by"),
        "{}",
        stderr(&o)
    );
    assert!(
        !part.join("seed-1/model.json").exists(),
        "trained a held seed"
    );
    drop(held);

    // While another process holds the directory (an unsharded writer, say), a shard waits
    // rather than writing the shared files; once released, it goes on.
    let sessions = |d: &Path| {
        json(&d.join("run.json"))["sessions"]
            .as_array()
            .unwrap()
            .len()
    };
    let before = sessions(&part);
    let top = metarl::fsio::DirLock::acquire(&part).unwrap();
    let mut child = bin()
        .args([
            "train",
            "--resume",
            "part",
            "--shard",
            "1/3",
            "--threads",
            "1",
            "-q",
        ])
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the shard did not wait"
    );
    assert_eq!(
        sessions(&part),
        before,
        "run.json written under another's lock"
    );
    assert!(!part.join("seed-4/model.json").exists());
    drop(top);
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(sessions(&part), before + 1);
    let v = stdout_json(&ok(
        d,
        &[
            "eval",
            "--run",
            "part",
            "--aggregate",
            "--trials",
            "2",
            "--json",
        ],
    ));
    assert_eq!(v["train_seeds"], serde_json::json!([0, 1, 3, 4]));
    assert!(
        !part.join("seeds.csv").exists(),
        "seeds.csv before every seed finished"
    );
}

/// Bad shard arguments are named, exit 2 and write nothing; a shard without seeds says so
/// and succeeds; a shard of another plan is refused naming the difference.
#[test]
fn shard_mistakes_are_named_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    let train = |extra: &[&str]| -> Vec<String> {
        ["train", "--config", cfg, "--out", "new", "-q"]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    for (extra, expect) in [
        (&["--shard", "0/3"][..], "there is no seed list to slice"),
        (&["--shard", "0/3", "--seed", "4"], "--seed is a single one"),
        (
            &["--seeds", "0..6", "--shard", "3/3"],
            "K is 0-based, from 0 to 2",
        ),
        (&["--seeds", "0..6", "--shard", "1/0"], "must be at least 1"),
        (&["--seeds", "0..6", "--shard", "a/b"], "expected K/N"),
        (&["--seeds", "0..6", "--shard", "3"], "expected K/N"),
        (&["--seeds", "0..6", "--shard", "1/2/3"], "expected K/N"),
        (&["--seeds", "0..6", "--shard=-1/3"], "expected K/N"),
        (
            &["--seeds", "0..6", "--shard", "0/2", "--force"],
            "--force cannot be combined",
        ),
    ] {
        let args = train(extra);
        let o = metarl(d, &args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{extra:?}: {}", stderr(&o));
        assert!(!d.join("new").exists(), "{extra:?} wrote something");
    }
    let o = ok(
        d,
        &train(&["--seeds", "0..2", "--shard", "2/3"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(
        stderr(&o).contains("shard 2/3 has no seeds"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("new").exists(), "an empty shard wrote something");

    ok(
        d,
        &train(&["--seeds", "0..2", "--shard", "0/2"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    let before = ls(&d.join("new"));
    for (extra, expect) in [
        (
            &["--seeds", "0..3", "--shard", "1/2"][..],
            "lists seeds 0..2, this command 0..3",
        ),
        (
            &[
                "--seeds",
                "0..2",
                "--shard",
                "1/2",
                "--set",
                "train.learning_rate=0.02",
            ],
            "`train.learning_rate` differs",
        ),
    ] {
        let args = train(extra);
        let o = metarl(d, &args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{extra:?}: {}", stderr(&o));
        assert_eq!(ls(&d.join("new")), before, "{extra:?} wrote something");
    }

    ok(d, &["train", "--config", cfg, "--out", "single", "-q"]);
    for args in [
        &["train", "--resume", "single", "--shard", "0/2"][..],
        &["eval", "--run", "single", "--aggregate"],
    ] {
        let o = metarl(d, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("not a multi-seed run"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}
