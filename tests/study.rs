//! `metarl study` end to end: every number in REPORT.md is a field of study.json (at the
//! report's printed precision), the "does the context matter" statements agree with CIs
//! recomputed here from the seed means, and rerunning, changing the plan, bad --contexts and
//! --force behave.

mod common;

use std::path::{Path, PathBuf};

use common::{json, metarl, ok, stderr};

fn reversed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/reversed.json")
}

/// A fast study: reversed (where the context matters on some variants and not on others),
/// 3 seeds, few trials, a short episode cap.
fn study_args<'a>(out: &'a str, cfg: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "study",
        "--config",
        cfg,
        "--seeds",
        "0..3",
        "--out",
        out,
        "--trials",
        "8",
        "--set",
        "train.max_episodes=600",
        "--threads",
        "2",
        "-q",
    ];
    a.extend_from_slice(extra);
    a
}

/// Every number in `v`, recursively.
fn leaves(v: &serde_json::Value, out: &mut Vec<f64>) {
    match v {
        serde_json::Value::Number(n) => out.push(n.as_f64().unwrap()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| leaves(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| leaves(x, out)),
        _ => {}
    }
}

/// The report's text without names, paths and link targets (`code` spans and `](…)`), whose
/// digits are not numbers.
fn prose(report: &str) -> String {
    let mut out = String::new();
    let mut in_code = false;
    let mut chars = report.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '`' {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        if c == ']' && chars.peek() == Some(&'(') {
            for d in chars.by_ref() {
                if d == ')' {
                    break;
                }
            }
            out.push(' ');
            continue;
        }
        out.push(c);
    }
    out
}

/// The numbers in `text`: an optional sign (after a space or bracket), digits, optionally a
/// decimal part; digits glued to letters (`R²` has none) are not numbers.
fn numbers(text: &str) -> Vec<String> {
    let b: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts =
            b[i].is_ascii_digit() && (i == 0 || !(b[i - 1].is_alphanumeric() || b[i - 1] == '.'));
        if !starts {
            i += 1;
            continue;
        }
        let mut tok = String::new();
        if i > 0 && (b[i - 1] == '-' || b[i - 1] == '+') && (i < 2 || !b[i - 2].is_alphanumeric()) {
            tok.push(b[i - 1]);
        }
        let mut j = i;
        while j < b.len() && b[j].is_ascii_digit() {
            tok.push(b[j]);
            j += 1;
        }
        if j + 1 < b.len() && b[j] == '.' && b[j + 1].is_ascii_digit() {
            tok.push('.');
            j += 1;
            while j < b.len() && b[j].is_ascii_digit() {
                tok.push(b[j]);
                j += 1;
            }
        }
        assert!(
            j >= b.len() || !b[j].is_alphabetic(),
            "a number glued to a word at `{}`",
            b[i.saturating_sub(10)..(j + 10).min(b.len())]
                .iter()
                .collect::<String>()
        );
        out.push(tok);
        i = j;
    }
    out
}

/// Whether `token` is some value of `values` printed at the token's precision.
fn printed(token: &str, values: &[f64]) -> bool {
    let t = token.strip_prefix('+').unwrap_or(token);
    let digits = t.split_once('.').map_or(0, |(_, d)| d.len());
    values.iter().any(|v| format!("{v:.digits$}") == t)
}

fn t95(df: usize) -> f64 {
    const T: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    T[df - 1]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn var(v: &[f64]) -> f64 {
    let m = mean(v);
    v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
}

/// Per seed, the mean over the cells of `mode`'s `list` with `context` in `scope`.
fn seed_values(s: &serde_json::Value, c: &serde_json::Value, side: &str) -> Vec<f64> {
    let arm = &c[side];
    let mode = s["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["mode"] == arm["mode"])
        .unwrap();
    let list = if c["test"] == "paired" {
        "ablation"
    } else {
        "eval"
    };
    let cells: Vec<&serde_json::Value> = mode[list]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["context"] == arm["context"])
        .filter(|x| match c["scope"].as_str().unwrap() {
            "split" => x["split"] == c["name"],
            _ => x["variant"] == c["name"],
        })
        .collect();
    let n = cells[0]["seed_means"].as_array().unwrap().len();
    (0..n)
        .map(|i| {
            cells
                .iter()
                .map(|x| x["seed_means"][i].as_f64().unwrap())
                .sum::<f64>()
                / cells.len() as f64
        })
        .collect()
}

/// Each comparison's difference and CI, recomputed here from the seed means.
fn recompute(s: &serde_json::Value, c: &serde_json::Value) -> (f64, f64) {
    let (a, b) = (seed_values(s, c, "a"), seed_values(s, c, "b"));
    if c["test"] == "paired" {
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
        let ci = t95(d.len() - 1) * (var(&d) / d.len() as f64).sqrt();
        (mean(&d), ci)
    } else {
        let (va, vb) = (var(&a) / a.len() as f64, var(&b) / b.len() as f64);
        let se = (va + vb).sqrt();
        let df =
            (va + vb).powi(2) / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
        let ci = if se == 0.0 {
            0.0
        } else {
            t95((df.floor() as usize).max(1)) * se
        };
        (mean(&a) - mean(&b), ci)
    }
}

fn model_stamps(dir: &Path) -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
    let mut out = Vec::new();
    for mode in ["learned", "none", "oracle"] {
        for seed in 0..3 {
            let p = dir.join(format!("{mode}/seed-{seed}/model.json"));
            let bytes = std::fs::read(&p).unwrap();
            let mtime = std::fs::metadata(&p).unwrap().modified().unwrap();
            out.push((p, bytes, mtime));
        }
    }
    out
}

#[test]
fn study_report_numbers_come_from_study_json() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = reversed();
    let cfg = cfg.to_str().unwrap();
    ok(tmp.path(), &study_args("S", cfg, &[]));
    let dir = tmp.path().join("S");
    for f in ["study-plan.json", "study.json", "REPORT.md"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    for mode in ["learned", "none", "oracle"] {
        for f in [
            "seeds.json",
            "seeds.csv",
            "run.json",
            "eval-train-unseen.csv",
            "eval-train-unseen.svg",
            "sweep.csv",
            "sweep.svg",
            "seed-0/model.json",
            "seed-2/sweep.svg",
        ] {
            assert!(dir.join(mode).join(f).is_file(), "{mode}/{f} missing");
        }
    }
    assert!(dir.join("learned/ablation-train-unseen.csv").is_file());
    assert!(!dir.join("none/ablation-train-unseen.csv").exists());
    // Every figure the report links is there.
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    for link in report.split("](").skip(1) {
        let target = &link[..link.find(')').unwrap()];
        assert!(
            dir.join(target).is_file(),
            "REPORT.md links {target}, not written"
        );
    }
    let sweep = std::fs::read_to_string(dir.join("none/sweep.svg")).unwrap();
    assert!(
        sweep.contains("mean over 3 seeds"),
        "the over-seeds heatmap says so"
    );
    // The mode's run is what `train --seeds … --set agent.context=<mode>` plans.
    assert_eq!(
        json(&dir.join("oracle/seeds.json"))["config"]["agent"]["context"],
        "oracle"
    );

    let s = json(&dir.join("study.json"));
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    let mut values = Vec::new();
    leaves(&s, &mut values);

    // Report → study.json: every number printed is a field, at the printed precision.
    let tokens = numbers(&prose(&report));
    assert!(
        tokens.len() > 300,
        "only {} numbers in the report",
        tokens.len()
    );
    let missing: Vec<&String> = tokens.iter().filter(|t| !printed(t, &values)).collect();
    assert!(
        missing.is_empty(),
        "numbers in REPORT.md not in study.json: {missing:?}"
    );

    // study.json → report: every cell of every mode is printed as mean ± CI.
    let modes = s["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 3);
    // Episode counts print whole (`216–384`, not `216.0–384.0`).
    for m in modes {
        let e = &m["training"]["episodes"];
        if let (Some(lo), Some(hi)) = (e["min"].as_f64(), e["max"].as_f64()) {
            let range = format!("{lo}–{hi}");
            assert!(report.contains(&range), "{}: no `{range}`", m["mode"]);
        }
    }
    for m in modes {
        for list in ["eval", "ablation"] {
            for c in m[list].as_array().unwrap() {
                let text = format!(
                    "{:.1} ± {:.1}",
                    c["mean"].as_f64().unwrap(),
                    c["ci95"].as_f64().unwrap()
                );
                assert!(
                    report.contains(&text),
                    "{} {list} {}: {text} not in the report",
                    m["mode"],
                    c["variant"]
                );
            }
        }
    }

    // The comparisons: recomputed here, and the report's verdict agrees with the CI.
    let comparisons = s["comparisons"].as_array().unwrap();
    assert!(comparisons.len() >= 3 * 8, "{}", comparisons.len());
    let lines: Vec<&str> = report.lines().collect();
    for c in comparisons {
        let (d, ci) = recompute(&s, c);
        let (sd, sci) = (
            c["difference"].as_f64().unwrap(),
            c["ci95"].as_f64().unwrap(),
        );
        assert!(
            (d - sd).abs() < 1e-9 && (ci - sci).abs() < 1e-9,
            "{c}: recomputed {d} ± {ci}"
        );
        let covers = d.abs() <= ci;
        assert_eq!(c["detectable"].as_bool().unwrap(), !covers, "{c}");
        let label = |side: &str| {
            let (m, x) = (
                c[side]["mode"].as_str().unwrap(),
                c[side]["context"].as_str().unwrap(),
            );
            if m == x {
                m.to_string()
            } else {
                format!("{m} with {x} context")
            }
        };
        let name = c["name"].as_str().unwrap();
        let diff = format!("{sd:+.1} ± {sci:.1}");
        let line = match c["scope"].as_str().unwrap() {
            "split" => {
                let what = if name == "train" {
                    "training variants"
                } else {
                    "unseen variants"
                };
                let head = format!("- {what}: {} − {} = {diff}", label("a"), label("b"));
                lines
                    .iter()
                    .find(|l| l.starts_with(&head))
                    .unwrap_or_else(|| panic!("no line `{head}`"))
            }
            _ => {
                let cell = format!("{diff} (");
                let l = lines
                    .iter()
                    .find(|l| l.starts_with(&format!("| `{name}` |")) && l.contains(&cell))
                    .unwrap_or_else(|| panic!("no row for {name} with {cell}"));
                // The verdict printed right after this difference.
                let after = &l[l.find(&cell).unwrap() + cell.len()..];
                let verdict = &after[..after.find(')').unwrap()];
                assert_eq!(verdict == "no detectable difference", covers, "{name}: {l}");
                l
            }
        };
        assert_eq!(
            line.contains("no detectable difference"),
            covers || c["scope"] == "variant",
            "{line}"
        );
    }
    // The variant lists name exactly the variants without a detectable difference.
    for kind in ["learned vs none", "learned vs learned with zero context"] {
        let line = lines
            .iter()
            .find(|l| l.starts_with(&format!("- {kind}:")))
            .unwrap();
        let all_same = line.ends_with("no detectable difference on any variant.");
        let all_differ = line.ends_with("a detectable difference on every variant.");
        let (same, differ) = line.split_once("; a difference on ").unwrap_or(("", ""));
        assert!(all_same || all_differ || !differ.is_empty(), "{line}");
        for c in comparisons.iter().filter(|c| c["scope"] == "variant") {
            let l = format!(
                "{} vs {}",
                c["a"]["mode"].as_str().unwrap(),
                if c["b"]["mode"] == c["b"]["context"] {
                    c["b"]["mode"].as_str().unwrap().to_string()
                } else {
                    format!(
                        "{} with {} context",
                        c["b"]["mode"].as_str().unwrap(),
                        c["b"]["context"].as_str().unwrap()
                    )
                }
            );
            if l != kind {
                continue;
            }
            let tick = format!("`{}`", c["name"].as_str().unwrap());
            let detectable = c["detectable"].as_bool().unwrap();
            if all_same || all_differ {
                assert_eq!(all_differ, detectable, "{kind}: {tick}");
            } else {
                assert_eq!(differ.contains(&tick), detectable, "{kind}: {tick}");
                assert_eq!(same.contains(&tick), !detectable, "{kind}: {tick}");
            }
        }
    }
    // The paper's numbers are there, labelled as the paper's.
    assert!(report.contains("| learned | ≈ 195+ |") && report.contains("reference values only"));

    // Rerunning the same study trains nothing: every model.json keeps its bytes and mtime.
    let before = model_stamps(&dir);
    ok(tmp.path(), &study_args("S", cfg, &[]));
    for (p, bytes, mtime) in before {
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "{}", p.display());
        assert_eq!(
            std::fs::metadata(&p).unwrap().modified().unwrap(),
            mtime,
            "{}",
            p.display()
        );
    }
    assert_eq!(
        json(&dir.join("study.json")),
        s,
        "the same study gave other numbers"
    );

    // Another plan is refused, naming the field, and changes nothing.
    let mut other = study_args("S", cfg, &[]);
    other[8] = "6";
    let o = metarl(tmp.path(), &other);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`trials` differs"), "{}", stderr(&o));
    assert_eq!(json(&dir.join("study.json")), s);

    // --force replaces it with the new plan; a user's files stay.
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    std::fs::write(dir.join("none/notes.txt"), "mine").unwrap();
    let o = metarl(
        tmp.path(),
        &study_args("S", cfg, &["--contexts", "learned", "--force"]),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("notes.txt").is_file() && dir.join("none/notes.txt").is_file());
    assert!(!dir.join("none/seeds.json").exists() && !dir.join("oracle").exists());
    assert_eq!(
        json(&dir.join("study.json"))["modes"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
}

#[test]
fn bad_contexts_and_foreign_directories_are_refused_writing_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = reversed();
    let cfg = cfg.to_str().unwrap();
    let o = metarl(
        tmp.path(),
        &study_args("S", cfg, &["--contexts", "learned,orcale"]),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`orcale` is not a context mode") && stderr(&o).contains("oracle"),
        "{}",
        stderr(&o)
    );
    assert!(
        !tmp.path().join("S").exists(),
        "a refused study wrote its directory"
    );
    assert!(!tmp.path().join("runs").exists());

    // A directory with a REPORT.md of someone else's is not written over.
    std::fs::create_dir(tmp.path().join("S")).unwrap();
    std::fs::write(tmp.path().join("S/REPORT.md"), "mine").unwrap();
    let o = metarl(tmp.path(), &study_args("S", cfg, &[]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`REPORT.md`"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(tmp.path().join("S/REPORT.md")).unwrap(),
        "mine"
    );
    assert!(!tmp.path().join("S/study-plan.json").exists());
}

/// A study killed (SIGKILL) mid-training continues from its checkpoints when rerun, and each
/// mode's seed ends with the bytes `train --seeds … --set agent.context=<mode>` gives.
#[test]
fn a_killed_study_continues_to_the_bytes_train_writes() {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let tmp = tempfile::tempdir().unwrap();
    let cfg = reversed();
    let cfg = cfg.to_str().unwrap();
    // Early stopping gated off: training runs to the cap, checkpointing every 3 updates.
    let sets = [
        "--set",
        "train.max_episodes=1500",
        "--set",
        "train.checkpoint_every=3",
        "--set",
        "train.eval_gate=1e9",
    ];
    let mut train = vec![
        "train", "--config", cfg, "--seeds", "0..1", "--out", "R", "-q",
    ];
    train.extend(sets);
    train.extend(["--set", "agent.context=none"]);
    ok(tmp.path(), &train);

    let mut study = vec![
        "study",
        "--config",
        cfg,
        "--seeds",
        "0..1",
        "--out",
        "S",
        "--contexts",
        "none",
        "--trials",
        "2",
        "-q",
    ];
    study.extend(sets);
    let mut child = common::bin()
        .args(&study)
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let model = tmp.path().join("S/none/seed-0/model.json");
    let start = Instant::now();
    while !model.exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(40));
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(model.exists(), "no checkpoint was written before the kill");
    let ck = json(&model);
    assert!(
        status.code().is_none() && ck["summary"].is_null(),
        "killed after training finished (status {status:?}); the test needs a longer run"
    );

    ok(tmp.path(), &study);
    assert!(
        std::fs::read(&model).unwrap()
            == std::fs::read(tmp.path().join("R/seed-0/model.json")).unwrap(),
        "the resumed study's seed differs from train's"
    );
    let info = json(&tmp.path().join("S/none/seed-0/run.json"));
    assert!(info["sessions"].as_array().unwrap().len() >= 2, "{info}");
    assert!(tmp.path().join("S/REPORT.md").is_file());
}

/// `v` without what says how it was trained rather than what it gave: its wall-clock fields
/// (`seconds`), which differ between any two runs, and the sessions' `threads` and
/// `sharded`, which differ between a sharded study and an unsharded one.
fn without_seconds(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(m) => m
            .iter()
            .filter(|(k, _)| !matches!(k.as_str(), "seconds" | "threads" | "sharded"))
            .map(|(k, v)| (k.clone(), without_seconds(v)))
            .collect(),
        serde_json::Value::Array(a) => a.iter().map(without_seconds).collect(),
        other => other.clone(),
    }
}

#[test]
fn a_sharded_study_aggregates_to_the_unsharded_one_and_names_missing_seeds() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = reversed();
    let cfg = cfg.to_str().unwrap();
    let two = ["--contexts", "learned,none"];
    ok(tmp.path(), &study_args("whole", cfg, &two));
    // Shard 0 of 2 trains positions 0 and 2 of 0..3 in each mode: seed 1 is missing.
    ok(
        tmp.path(),
        &study_args("sharded", cfg, &[&two[..], &["--shard", "0/2"]].concat()),
    );
    let dir = tmp.path().join("sharded");
    assert!(
        !dir.join("study.json").exists(),
        "a shard evaluates nothing"
    );
    let agg = ["study", "--aggregate", "sharded", "-q"];
    ok(tmp.path(), &agg);
    let s = json(&dir.join("study.json"));
    for m in s["modes"].as_array().unwrap() {
        assert_eq!(m["n_planned_seeds"], 3);
        assert_eq!(m["training"]["n_seeds"], 2, "{}", m["mode"]);
        assert_eq!(
            m["missing_seeds"],
            serde_json::json!([{"seed": 1, "state": "not_started"}])
        );
    }
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(
        report.contains("aggregated over 2 of its 3 planned seeds")
            && report.contains("leaves out seed 1 (not_started)"),
        "{report}"
    );
    // The other shard, then the aggregate: the unsharded study's numbers, seconds aside.
    ok(
        tmp.path(),
        &study_args("sharded", cfg, &[&two[..], &["--shard", "1/2"]].concat()),
    );
    ok(tmp.path(), &agg);
    assert_eq!(
        without_seconds(&json(&dir.join("study.json"))),
        without_seconds(&json(&tmp.path().join("whole/study.json")))
    );
    // The report says how the seeds were trained: in shards here, two threads there.
    let sharded = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(sharded.contains("it was trained in shards"), "{sharded}");
    let whole = std::fs::read_to_string(tmp.path().join("whole/REPORT.md")).unwrap();
    assert!(
        whole.contains("up to 2 seeds trained at once (`--threads 2`)"),
        "{whole}"
    );
    for mode in ["learned", "none"] {
        for seed in 0..3 {
            let f = format!("{mode}/seed-{seed}/model.json");
            assert!(
                std::fs::read(dir.join(&f)).unwrap()
                    == std::fs::read(tmp.path().join("whole").join(&f)).unwrap(),
                "{f} differs from the unsharded study's"
            );
        }
    }
    // Not a study; a shard with --force: refused, nothing written.
    let o = metarl(tmp.path(), &["study", "--aggregate", "whole/learned"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not a study directory"),
        "{}",
        stderr(&o)
    );
    let o = metarl(
        tmp.path(),
        &study_args("new", cfg, &["--shard", "0/2", "--force"]),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!tmp.path().join("new").exists());
}

/// A study of another world than CartPole (Pendulum, whose returns are costs): every mode is
/// trained, evaluated and ablated as on CartPole; no pole-mass sweep and no paper's numbers
/// (both are CartPole's), the report saying why; every number it prints is study.json's; the
/// "does as well" margin is CartPole's 5 (costs are unbounded below).
#[test]
fn a_pendulum_study_has_no_cartpole_sweep_and_no_paper_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pendulum-wide.json");
    let a = [
        "study",
        "--config",
        cfg.to_str().unwrap(),
        "--seeds",
        "0..2",
        "--out",
        "S",
        "--trials",
        "3",
        "--set",
        "train.max_episodes=32",
        "--threads",
        "2",
        "-q",
    ];
    ok(tmp.path(), &a);
    let dir = tmp.path().join("S");
    for mode in ["learned", "none", "oracle"] {
        assert!(dir.join(mode).join("eval-train-unseen.csv").is_file());
        assert!(!dir.join(mode).join("sweep.csv").exists(), "{mode} swept");
    }
    assert!(dir.join("learned/ablation-train-unseen.csv").is_file());
    let s = json(&dir.join("study.json"));
    assert_eq!(s["env_kind"], "pendulum");
    assert_eq!(s["equivalence_margin"], 5.0);
    assert_eq!(s["paper_reference"].as_array().unwrap().len(), 0);
    for m in s["modes"].as_array().unwrap() {
        assert!(m["sweep"].is_null(), "{}", m["mode"]);
        // Costs: every mean return is negative.
        for c in m["eval"].as_array().unwrap() {
            assert!(c["mean"].as_f64().unwrap() < 0.0, "{c}");
        }
    }
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(report.contains("## Sweep") && report.contains("\"pendulum\""));
    assert!(!report.contains("Pole-mass"), "{report}");
    assert!(
        report.contains("None: the paper reports CartPole's"),
        "{report}"
    );
    assert!(!report.contains("≈ 195+"), "{report}");
    for link in report.split("](").skip(1) {
        let target = &link[..link.find(')').unwrap()];
        assert!(dir.join(target).is_file(), "REPORT.md links {target}");
    }
    let mut values = Vec::new();
    leaves(&s, &mut values);
    let missing: Vec<String> = numbers(&prose(&report))
        .into_iter()
        .filter(|t| !printed(t, &values))
        .collect();
    assert!(missing.is_empty(), "not in study.json: {missing:?}");
}
