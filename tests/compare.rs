//! `metarl compare` and `study --vary` end to end, on tiny real runs and studies: the printed
//! and JSON numbers agree with each other and with `eval`'s, each difference and CI is
//! recomputed here from the per-seed means, the same inputs print the same intervals, and bad
//! input is refused (exit 2, naming the side or the field, nothing written).

mod common;

use std::path::{Path, PathBuf};

use common::{json, metarl, ok, stderr};

fn reversed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/reversed.json")
}

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A 3-seed multi-seed run of reversed.json, short, with `extra` overrides.
fn train(dir: &Path, out: &str, extra: &[&str]) {
    let cfg = reversed();
    let mut a = vec![
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--seeds",
        "0..3",
        "--out",
        out,
        "--set",
        "train.max_episodes=600",
        "--threads",
        "2",
        "-q",
    ];
    for e in extra {
        a.extend(["--set", e]);
    }
    ok(dir, &a);
}

fn t95(df: usize) -> f64 {
    [12.706, 4.303, 3.182, 2.776, 2.571, 2.447][df - 1]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn var(v: &[f64]) -> f64 {
    let m = mean(v);
    v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn two_runs_compare_variant_by_variant_with_recomputable_intervals() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    train(dir, "set", &[]);
    train(dir, "flat", &["agent.encoder=flat"]);
    let o = ok(dir, &["compare", "set", "flat"]);
    let text = stdout(&o);
    assert!(
        text.contains("Settings that differ (A → B), 1:")
            && text.contains("agent.encoder: \"set\" → \"flat\""),
        "{text}"
    );
    assert!(text.contains("== mode learned: paired"), "{text}");
    assert!(text.contains("10000 resamples with seed 0"), "{text}");
    // The same inputs, the same output (the bootstrap is seeded).
    assert_eq!(stdout(&ok(dir, &["compare", "set", "flat"])), text);
    // Nothing written.
    assert!(!dir.join("set/eval-train-unseen.csv").exists());

    let j: serde_json::Value =
        serde_json::from_str(&stdout(&ok(dir, &["compare", "set", "flat", "--json"]))).unwrap();
    assert_eq!(j["differing_settings"][0]["field"], "agent.encoder");
    let rows = j["rows"].as_array().unwrap();
    // 11 variants and 2 splits.
    assert_eq!(rows.len(), 13);
    // A's seed means are what `eval` reports for the same run.
    let eval: serde_json::Value =
        serde_json::from_str(&stdout(&ok(dir, &["eval", "--run", "set", "--json"]))).unwrap();
    for r in rows.iter().filter(|r| r["scope"] == "variant") {
        let e = eval["results"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["variant"] == r["name"])
            .unwrap();
        assert_eq!(
            floats(&r["a_seed_means"]),
            floats(&e["seed_means"]),
            "{}",
            r["name"]
        );
    }
    for r in rows {
        let (a, b) = (floats(&r["a_seed_means"]), floats(&r["b_seed_means"]));
        assert_eq!(r["test"], "paired");
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
        let ci = t95(d.len() - 1) * (var(&d) / d.len() as f64).sqrt();
        let (rd, rci) = (
            r["difference"].as_f64().unwrap(),
            r["ci95"].as_f64().unwrap(),
        );
        assert!(
            (rd - mean(&d)).abs() < 1e-9 && (rci - ci).abs() < 1e-9,
            "{r}"
        );
        let verdict = match (rd.abs() > rci, rd > 0.0) {
            (false, _) => "no detectable difference",
            (true, true) => "higher",
            (true, false) => "lower",
        };
        assert_eq!(r["verdict"], verdict, "{r}");
        // The printed row carries the same numbers.
        if r["scope"] == "variant" {
            let cells = format!("{rd:+.1} ± {rci:.1}  {verdict}");
            assert!(
                text.lines()
                    .any(|l| l.starts_with(r["name"].as_str().unwrap()) && l.contains(&cells)),
                "no printed row for {} with {cells}",
                r["name"]
            );
        }
    }
    // Aggregates per split, each estimate inside its interval.
    let aggs = j["aggregates"].as_array().unwrap();
    assert_eq!(aggs.len(), 2);
    for g in aggs {
        for k in [
            "iqm_a",
            "iqm_b",
            "iqm_difference",
            "probability_of_improvement",
        ] {
            let (lo, est, hi) = (
                g[k]["low"].as_f64().unwrap(),
                g[k]["estimate"].as_f64().unwrap(),
                g[k]["high"].as_f64().unwrap(),
            );
            assert!(lo <= est && est <= hi, "{k}: {g}");
        }
    }

    // Other seeds: Welch, and the seeds are named as a difference.
    ok(
        dir,
        &[
            "train",
            "--config",
            reversed().to_str().unwrap(),
            "--seeds",
            "3..5",
            "--out",
            "other",
            "--set",
            "train.max_episodes=600",
            "-q",
        ],
    );
    let j: serde_json::Value =
        serde_json::from_str(&stdout(&ok(dir, &["compare", "set", "other", "--json"]))).unwrap();
    assert_eq!(j["modes"][0]["test"], "welch");
    let r = &j["rows"][0];
    let (a, b) = (floats(&r["a_seed_means"]), floats(&r["b_seed_means"]));
    let (va, vb) = (var(&a) / a.len() as f64, var(&b) / b.len() as f64);
    if va + vb > 0.0 {
        let nu =
            (va + vb).powi(2) / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
        assert!((r["df"].as_f64().unwrap() - nu).abs() < 1e-9, "{r}");
        let ci = t95(nu.floor() as usize) * (va + vb).sqrt();
        assert!((r["ci95"].as_f64().unwrap() - ci).abs() < 1e-9, "{r}");
    }
    assert!(j["differing_settings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|d| d["field"] == "seeds"));

    // Bad input: the side named, exit 2.
    for (args, want) in [
        (
            vec!["compare", "set", "nowhere"],
            "B (nowhere): no such directory",
        ),
        (
            vec!["compare", "set/seeds.json", "flat"],
            "A (set/seeds.json): not a directory",
        ),
        (vec!["compare", ".", "flat"], "not a run or a study"),
        (
            vec!["compare", "set", "flat", "--trials", "0"],
            "--trials 0",
        ),
    ] {
        let o = metarl(dir, &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty());
    }
}

fn study(dir: &Path, extra: &[&str]) -> std::process::Output {
    study_of(dir, "learned,none", extra)
}

fn study_of(dir: &Path, contexts: &str, extra: &[&str]) -> std::process::Output {
    let cfg = reversed();
    let mut a = vec![
        "study",
        "--config",
        cfg.to_str().unwrap(),
        "--seeds",
        "0..2",
        "--trials",
        "4",
        "--contexts",
        contexts,
        "--set",
        "train.max_episodes=400",
        "--threads",
        "1",
    ];
    a.extend_from_slice(extra);
    metarl(dir, &a)
}

#[test]
fn studies_compare_mode_by_mode_and_vary_writes_one_report() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // A study's stdout heads each mode's training table; it leaves runs/latest on itself.
    let o = study(dir, &["--out", "S"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for mode in ["learned", "none"] {
        assert!(
            out.contains(&format!(
                "== mode {mode} (agent.context={mode}): training 2 seeds"
            )),
            "{out}"
        );
    }
    let latest = std::fs::read_to_string(dir.join("runs/latest")).unwrap();
    assert_eq!(
        Path::new(latest.trim()),
        dir.join("S").canonicalize().unwrap()
    );
    let o = ok(dir, &["eval", "--unseen", "--no-write"]);
    assert!(
        stderr(&o).contains("is a study; evaluating its mode learned"),
        "{}",
        stderr(&o)
    );
    let report = std::fs::read_to_string(dir.join("S/REPORT.md")).unwrap();
    assert!(
        report.contains("the seeds trained one at a time (`--threads 1`)")
            && !report.contains("seeds train in parallel"),
        "{report}"
    );
    // Per-seed dots on the multi-seed ablation bars: 11 variants × 4 contexts × 2 seeds, two
    // circles each, and the legend's.
    let svg = std::fs::read_to_string(dir.join("S/learned/ablation-train-unseen.svg")).unwrap();
    assert_eq!(svg.matches("<circle").count(), 2 * 11 * 4 * 2 + 2);
    assert!(svg.contains("each seed&apos;s mean") || svg.contains("each seed's mean"));
    // Both motor signs swept (reversed.json's unswept hidden parameter).
    for mode in ["learned", "none"] {
        assert!(dir
            .join(format!("S/{mode}/sweep-force_mag=-10.svg"))
            .is_file());
        assert!(dir
            .join(format!("S/{mode}/seed-1/sweep-force_mag=-10.csv"))
            .is_file());
    }
    let s = json(&dir.join("S/study.json"));
    assert_eq!(s["modes"][0]["other_sweeps"][0]["fixed"][0]["value"], -10.0);
    assert!(
        report.contains("- learned, force_mag -10: 12 × 12 cells"),
        "{report}"
    );

    // --vary: bad values are refused before anything is written.
    for (vary, want) in [
        ("agent.encoderr=set,flat", "agent.encoderr: unknown field"),
        ("agent.encoder=set,flt", "value `flt` of `agent.encoder`"),
        ("agent.encoder=set", "one value"),
    ] {
        let o = study(dir, &["--out", "V", "--vary", vary]);
        assert_eq!(o.status.code(), Some(2), "{vary}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{vary}: {}", stderr(&o));
        assert!(!dir.join("V").exists(), "{vary} wrote its directory");
    }
    let o = study(
        dir,
        &["--out", "V", "--vary", "agent.encoder=set,flat", "-q"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "vary-plan.json",
        "vary.json",
        "REPORT.md",
        "agent.encoder=set/study.json",
        "agent.encoder=flat/learned/seed-1/model.json",
    ] {
        assert!(dir.join("V").join(f).is_file(), "{f} missing");
    }
    // The first value's study is the plain study's (the encoder is set already): the same
    // models, the same numbers but for wall-clock seconds.
    for f in ["learned/seed-0/model.json", "none/seed-1/model.json"] {
        assert!(
            std::fs::read(dir.join("S").join(f)).unwrap()
                == std::fs::read(dir.join("V/agent.encoder=set").join(f)).unwrap(),
            "{f}"
        );
    }
    let v = json(&dir.join("V/vary.json"));
    assert_eq!(v["values"], serde_json::json!(["set", "flat"]));
    let c = &v["comparisons"][0];
    assert_eq!(c["pairing"], "two studies, mode by mode: learned, none");
    // The vary report's comparison is `compare` on the two studies, number for number.
    let j: serde_json::Value = serde_json::from_str(&stdout(&ok(
        &dir.join("V"),
        &[
            "compare",
            "agent.encoder=flat",
            "agent.encoder=set",
            "--json",
        ],
    )))
    .unwrap();
    assert_eq!(j["rows"], c["rows"]);
    assert_eq!(j["aggregates"], c["aggregates"]);
    let top = std::fs::read_to_string(dir.join("V/REPORT.md")).unwrap();
    let split = c["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["scope"] == "split" && r["mode_a"] == "learned" && r["name"] == "train")
        .unwrap();
    let line = format!(
        "- learned, training variants: {:+.1} ± {:.1}",
        split["difference"].as_f64().unwrap(),
        split["ci95"].as_f64().unwrap()
    );
    assert!(top.contains(&line), "{line} not in\n{top}");
    assert!(
        top.contains("[`flat`](agent.encoder=flat/REPORT.md)"),
        "{top}"
    );

    // Rerunning trains and evaluates nothing: the same vary.json, models untouched.
    let model = dir.join("V/agent.encoder=flat/learned/seed-0/model.json");
    let mtime = std::fs::metadata(&model).unwrap().modified().unwrap();
    let o = study(
        dir,
        &["--out", "V", "--vary", "agent.encoder=set,flat", "-q"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&dir.join("V/vary.json")), v);
    assert_eq!(
        std::fs::metadata(&model).unwrap().modified().unwrap(),
        mtime
    );
    // Another plan in V is refused naming the field.
    let o = study(
        dir,
        &["--out", "V", "--vary", "agent.encoder=set,gru", "-q"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`values` differs"), "{}", stderr(&o));

    // In shards, then aggregated: the unsharded comparison, number for number.
    let vary = ["--out", "VS", "--vary", "agent.encoder=set,flat", "-q"];
    for shard in ["0/2", "1/2"] {
        let o = study(dir, &[&vary[..], &["--shard", shard]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(
        !dir.join("VS/vary.json").exists(),
        "a shard evaluates nothing"
    );
    ok(dir, &["study", "--aggregate", "VS", "-q"]);
    let vs = json(&dir.join("VS/vary.json"));
    assert_eq!(vs["comparisons"][0]["rows"], c["rows"]);
    assert_eq!(vs["comparisons"][0]["aggregates"], c["aggregates"]);
    // --force replaces another plan: the old values' studies go, the new ones are trained.
    let o = study(
        dir,
        &[
            "--out",
            "VS",
            "--vary",
            "agent.encoder=set,gru",
            "--force",
            "-q",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dir.join("VS/agent.encoder=flat").exists());
    assert_eq!(
        json(&dir.join("VS/vary.json"))["values"],
        serde_json::json!(["set", "gru"])
    );

    // A study and a run: the run's mode; a mode the study lacks is refused.
    let o = ok(dir, &["compare", "S", "S/none"]);
    assert!(
        stdout(&o).contains("Compared: B, a run of agent.context none, with A's mode none."),
        "{}",
        stdout(&o)
    );
    let o = study_of(dir, "learned", &["--out", "L", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = metarl(dir, &["compare", "L", "S/none"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("has no mode none"), "{}", stderr(&o));
}

#[test]
fn ablating_a_context_free_run_prints_one_row_per_variant() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = reversed();
    ok(
        dir,
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "N",
            "--set",
            "agent.context=none",
            "--set",
            "train.max_episodes=120",
            "-q",
        ],
    );
    let o = ok(dir, &["ablate", "--run", "N", "--no-write"]);
    let rows = stdout(&o)
        .lines()
        .filter(|l| l.contains(" train ") || l.contains(" unseen "))
        .count();
    assert_eq!(rows, 11, "{}", stdout(&o));
    assert!(stderr(&o).contains("one row per variant"), "{}", stderr(&o));
}

#[test]
fn an_unseen_variant_next_to_a_training_one_is_warned_about() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = common::config_with(tmp.path(), "near.json", |v| {
        v["unseen_variants"] = serde_json::json!([
            {"name": "almost-medium", "params": {"masspole": 0.1000001, "length": 0.5}}
        ]);
        v["train"]["max_episodes"] = serde_json::json!(24);
    });
    let o = ok(
        tmp.path(),
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "R",
            "-q",
        ],
    );
    assert!(
        stderr(&o).contains("`almost-medium` is within 1% of training variant `medium`"),
        "{}",
        stderr(&o)
    );
}
