//! Provenance (the commit in `run.json` and `--version`), `metarl runs`, and the completions
//! and man pages generated from the clap definitions.

mod common;

use std::path::Path;
use std::process::Command;

use clap::CommandFactory;
use common::{config_with, default_config, json, metarl, ok, stderr};

/// `git ARGS` in the source tree, or `None` when git is missing or this is no repository.
fn git(args: &[&str]) -> Option<String> {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new("git")
        .args(args)
        .current_dir(root)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The commit the source tree is at, when it is a git repository of its own (as the build
/// script requires).
fn source_commit() -> Option<String> {
    let top = git(&["rev-parse", "--show-toplevel"])?;
    let same = Path::new(&top).canonicalize().ok()?
        == Path::new(env!("CARGO_MANIFEST_DIR")).canonicalize().ok()?;
    same.then(|| git(&["rev-parse", "HEAD"])).flatten()
}

/// Every session in `run.json` at `path` records version, commit and dirty flag, and the
/// commit is the source tree's when git can tell.
fn check_provenance(path: &Path, commit: &Option<String>, dirty: Option<bool>) {
    let info = json(path);
    let sessions = info["sessions"].as_array().unwrap();
    assert!(!sessions.is_empty(), "{}", path.display());
    for s in sessions {
        assert_eq!(
            s["version"],
            format!("metarl {}", env!("CARGO_PKG_VERSION"))
        );
        let obj = s.as_object().unwrap();
        assert!(
            obj.contains_key("commit") && obj.contains_key("dirty"),
            "{s}"
        );
        if let Some(c) = commit {
            assert_eq!(s["commit"].as_str(), Some(c.as_str()), "{}", path.display());
            assert_eq!(s["dirty"].as_bool(), dirty, "{}", path.display());
        }
    }
}

#[test]
fn run_json_and_version_name_the_commit_built_from() {
    let commit = source_commit();
    // What the build script compares: src/, Cargo.toml and Cargo.lock against HEAD.
    let dirty = commit.as_ref().and_then(|_| {
        git(&[
            "status",
            "--porcelain",
            "--",
            "src",
            "Cargo.toml",
            "Cargo.lock",
        ])
        .map(|s| !s.is_empty())
    });
    if commit.is_none() {
        println!("note: no git repository at the source tree; the commit comparison is skipped");
    }
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    ok(d, &["train", "--config", cfg, "--out", "one", "-q"]);
    check_provenance(&d.join("one/run.json"), &commit, dirty);
    let capped = config_with(d, "capped.json", |v| {
        v["train"] = serde_json::json!({"max_episodes": 12});
    });
    ok(
        d,
        &[
            "train",
            "--config",
            capped.to_str().unwrap(),
            "--seeds",
            "0..2",
            "--out",
            "multi",
            "-q",
        ],
    );
    // The multi-seed run's own run.json and each seed's.
    for f in [
        "multi/run.json",
        "multi/seed-0/run.json",
        "multi/seed-1/run.json",
    ] {
        check_provenance(&d.join(f), &commit, dirty);
    }
    let o = ok(d, &["--version"]);
    let version = String::from_utf8_lossy(&o.stdout).trim().to_string();
    match &commit {
        Some(c) => {
            let suffix = if dirty == Some(true) { "-dirty" } else { "" };
            assert_eq!(
                version,
                format!("metarl {} ({}{suffix})", env!("CARGO_PKG_VERSION"), &c[..7])
            );
        }
        None => assert_eq!(version, format!("metarl {}", env!("CARGO_PKG_VERSION"))),
    }
}

/// The minimum over unseen rows of the learned context of `column` in the CSV at `path`.
fn worst_in_csv(path: &Path, column: &str) -> f64 {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (v, split, ctx) = (col(column), col("split"), col("context"));
    r.records()
        .map(|rec| rec.unwrap())
        .filter(|rec| &rec[split] == "unseen" && &rec[ctx] == "learned")
        .map(|rec| rec[v].parse::<f64>().unwrap())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn runs_lists_single_multi_nested_broken_and_killed_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    let capped = config_with(d, "capped.json", |v| {
        v["train"] = serde_json::json!({"max_episodes": 12});
    });
    let capped = capped.to_str().unwrap();
    ok(d, &["train", "--config", cfg, "--out", "R/solved", "-q"]);
    ok(
        d,
        &[
            "eval", "--run", "R/solved", "--unseen", "--trials", "3", "-q",
        ],
    );
    ok(
        d,
        &[
            "train", "--config", capped, "--seeds", "0..3", "--out", "R/multi", "-q",
        ],
    );
    ok(d, &["eval", "--run", "R/multi", "--trials", "2", "-q"]);
    // A study-like nesting; a seed gone missing; a broken checkpoint; a session whose
    // process died without a word.
    ok(
        d,
        &[
            "train",
            "--config",
            capped,
            "--seed",
            "7",
            "--out",
            "R/study/a/cell",
            "-q",
        ],
    );
    ok(
        d,
        &[
            "train",
            "--config",
            capped,
            "--seeds",
            "0..3",
            "--out",
            "R/partial",
            "-q",
        ],
    );
    std::fs::remove_dir_all(d.join("R/partial/seed-2")).unwrap();
    std::fs::create_dir_all(d.join("R/broken")).unwrap();
    std::fs::write(
        d.join("R/broken/model.json"),
        "{\"format_version\": 2, \"seed\"",
    )
    .unwrap();
    ok(d, &["train", "--config", capped, "--out", "R/killed", "-q"]);
    let ck_path = d.join("R/killed/model.json");
    let mut ck = json(&ck_path);
    ck["summary"] = serde_json::Value::Null;
    std::fs::write(&ck_path, ck.to_string()).unwrap();
    let info_path = d.join("R/killed/run.json");
    let mut info = json(&info_path);
    let dead_pid = (4_000_000u32..)
        .find(|p| !Path::new(&format!("/proc/{p}")).exists())
        .unwrap();
    info["sessions"][0]["status"] = "running".into();
    info["sessions"][0]["ended"] = serde_json::Value::Null;
    info["sessions"][0]["pid"] = dead_pid.into();
    std::fs::write(&info_path, info.to_string()).unwrap();

    let o = ok(d, &["runs", "R", "--json"]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    let paths: Vec<&str> = rows.iter().map(|r| r["path"].as_str().unwrap()).collect();
    assert_eq!(
        paths,
        [
            "R/broken",
            "R/killed",
            "R/multi",
            "R/partial",
            "R/solved",
            "R/study/a/cell"
        ],
        "seed-N directories are not rows of their own"
    );
    let row = |p: &str| rows.iter().find(|r| r["path"] == p).unwrap();

    let solved = row("R/solved");
    let ck = json(&d.join("R/solved/model.json"));
    assert_eq!(solved["config"], "light-medium-heavy");
    assert_eq!(solved["seeds"], serde_json::json!([0]));
    assert_eq!(solved["seeds_solved"], 1);
    assert_eq!(
        solved["episodes_to_solve"].as_f64(),
        ck["summary"]["episodes"].as_f64()
    );
    assert_eq!(
        solved["worst_unseen_mean"].as_f64().unwrap(),
        worst_in_csv(&d.join("R/solved/eval-unseen.csv"), "mean")
    );
    assert_eq!(solved["status"], "finished");
    assert_eq!(
        (
            solved["context"].as_str(),
            solved["method"].as_str(),
            solved["algorithm"].as_str()
        ),
        (Some("learned"), Some("context"), Some("reinforce"))
    );
    let ended = solved["ended"].as_str().unwrap();
    assert_eq!(
        ended,
        json(&d.join("R/solved/run.json"))["sessions"][0]["ended"]
    );
    assert!(solved["age_s"].as_u64().unwrap() < 3600);

    let multi = row("R/multi");
    assert_eq!(multi["seeds"], serde_json::json!([0, 1, 2]));
    assert_eq!(multi["seeds_finished"], 3);
    assert_eq!(multi["seeds_solved"], 0, "12 episodes solve nothing");
    assert!(multi["episodes_to_solve"].is_null());
    assert_eq!(
        multi["worst_unseen_mean"].as_f64().unwrap(),
        worst_in_csv(
            &d.join("R/multi/eval-train-unseen.csv"),
            "mean_of_seed_means"
        )
    );
    assert_eq!(multi["worst_unseen_file"], "eval-train-unseen.csv");
    assert_eq!(multi["status"], "finished");

    let partial = row("R/partial");
    assert_eq!(partial["seeds_finished"], 2);
    assert_eq!(partial["status"], "incomplete");
    assert!(partial["worst_unseen_mean"].is_null(), "never evaluated");
    assert_eq!(row("R/study/a/cell")["seeds"], serde_json::json!([7]));
    assert_eq!(row("R/killed")["status"], "killed");
    let broken = row("R/broken");
    assert_eq!(broken["status"], "broken");
    assert!(broken["problems"][0]
        .as_str()
        .unwrap()
        .contains("R/broken/model.json"));
    assert!(stderr(&o).contains("R/broken/model.json"), "{}", stderr(&o));

    // The table: one row per run, seeds and solved compact, "–" where unknown.
    let o = ok(d, &["runs", "R"]);
    let table = String::from_utf8_lossy(&o.stdout);
    let line = |p: &str| {
        table
            .lines()
            .find(|l| l.starts_with(&format!("{p} ")))
            .unwrap_or_else(|| panic!("no row {p}:\n{table}"))
            .split_whitespace()
            .collect::<Vec<_>>()
    };
    assert_eq!(
        &line("R/multi")[1..5],
        ["light-medium-heavy", "0..3", "learned/reinforce", "0/3"]
    );
    assert!(
        line("R/partial")
            .join(" ")
            .contains("incomplete (2/3 trained)"),
        "{table}"
    );
    assert_eq!(line("R/broken")[1], "–");

    // Sorting: fewest episodes first (the one solved run), unknowns after, ties by path.
    let o = ok(d, &["runs", "R", "--json", "--sort", "episodes"]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rows[0]["path"], "R/solved");
    assert_eq!(rows[1]["path"], "R/broken");
    let o = ok(d, &["runs", "R", "--json", "--sort", "worst"]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    let worst: Vec<Option<f64>> = rows
        .iter()
        .map(|r| r["worst_unseen_mean"].as_f64())
        .collect();
    assert!(
        worst[0] >= worst[1] && worst[1].is_some() && worst[2].is_none(),
        "{worst:?}"
    );

    // A run directory itself is one row; a missing DIR is bad input.
    let o = ok(d, &["runs", "R/multi", "--json"]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rows.len(), 1);
    let o = metarl(d, &["runs", "nowhere"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("nowhere: no such directory"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn completions_cover_every_command_and_the_man_pages_every_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cli = metarl::cli::Cli::command();
    let o = ok(d, &["completions", "bash"]);
    let bash = String::from_utf8_lossy(&o.stdout);
    assert!(
        bash.contains("complete -F _metarl"),
        "not a bash completion script"
    );
    let subcommands: Vec<&str> = cli.get_subcommands().map(|s| s.get_name()).collect();
    for name in [
        "train",
        "eval",
        "ablate",
        "adapt",
        "runs",
        "completions",
        "man",
    ] {
        assert!(subcommands.contains(&name), "{name}");
    }
    for name in &subcommands {
        assert!(
            bash.contains(&format!("metarl,{name})")),
            "bash script lacks `{name}`"
        );
    }
    assert!(bash.contains("--sort"), "bash script lacks runs' flags");
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let o = ok(d, &["completions", shell]);
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("metarl"),
            "{shell}"
        );
    }
    assert_eq!(metarl(d, &["completions", "tcsh"]).status.code(), Some(2));

    let o = ok(d, &["man"]);
    let page = String::from_utf8_lossy(&o.stdout);
    assert!(page.contains(".TH metarl 1"), "{page}");
    ok(d, &["man", "--out", "man"]);
    let train = std::fs::read_to_string(d.join("man/metarl-train.1")).unwrap();
    assert!(train.contains(".TH metarl-train 1"), "{train}");
    let flags: Vec<String> = cli
        .find_subcommand("train")
        .unwrap()
        .get_arguments()
        .filter_map(|a| a.get_long())
        .map(|l| format!("\\-\\-{}", l.replace('-', "\\-")))
        .collect();
    assert!(flags.len() >= 8, "{flags:?}");
    for f in &flags {
        assert!(train.contains(f.as_str()), "metarl-train.1 lacks {f}");
    }
    for name in &subcommands {
        let p = d.join(format!("man/metarl-{name}.1"));
        assert!(p.is_file(), "{} missing", p.display());
    }
    assert!(d.join("man/metarl.1").is_file());
}
