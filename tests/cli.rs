//! The `metarl` binary end to end, in a temporary working directory.

mod common;

use common::{default_config as config_path, json, metarl, ok, stderr};

#[test]
fn train_eval_ablate_write_parseable_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_path();
    let o = metarl(
        tmp.path(),
        &["train", "--config", cfg.to_str().unwrap(), "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let run = tmp.path().join("runs/light-medium-heavy");
    for f in ["model.json", "run.json", "train.csv", "training_curve.svg"] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(run.join("train.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("config,seed,update,episodes,env_steps,wall_s,return_light"));
    assert!(csv
        .lines()
        .nth(1)
        .unwrap()
        .starts_with("light-medium-heavy,0,1,6,"));
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["sessions"][0]["status"], "finished");
    assert!(info["timings"]["wall_s"].as_f64().unwrap() > 0.0);
    assert!(info["sessions"][0]["host"]["simd"].is_string());

    // A second train into the same directory is refused without --force.
    let o = metarl(
        tmp.path(),
        &["train", "--config", cfg.to_str().unwrap(), "--quiet"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));

    // eval finds the latest run without flags; --json prints and writes nothing.
    let o = metarl(tmp.path(), &["eval", "--unseen", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!run.join("eval-unseen.csv").exists(), "--json wrote a file");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["train_seed"], 0);
    assert_eq!(v["eval_seed"], 0);
    assert_eq!(v["trials"], 20);
    assert_eq!(v["actions"], "greedy");
    assert_eq!(v["reencode_every"], 0);
    assert!(v["run"].as_str().unwrap().ends_with("light-medium-heavy"));
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 3);
    for r in results {
        assert_eq!(r["split"], "unseen");
        assert_eq!(r["context"], "learned");
        for k in ["mean", "std_over_trials", "min", "max"] {
            assert!(r[k].is_number(), "{k}");
        }
        assert_eq!(r["returns"].as_array().unwrap().len(), 20);
        assert!(r["params"]["masspole"].is_number());
        assert!(r["variant"].is_string());
    }
    let q = &v["context_quality"];
    assert!(q["between_variant_share"].is_number());
    let fits: Vec<&str> = q["fits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["param"].as_str().unwrap())
        .collect();
    assert_eq!(
        fits,
        ["masspole", "length"],
        "the config's hidden parameters"
    );

    // Each evaluation kind writes its own files and records how it was made.
    let o = metarl(tmp.path(), &["eval", "--unseen"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let eval_csv = std::fs::read_to_string(run.join("eval-unseen.csv")).unwrap();
    assert!(eval_csv.starts_with(
        "run,train_seed,eval_seed,trials,shots,reencode_every,actions,variant,split,context,gravity,masscart,masspole,\
         length,force_mag,tau,integrator,x_threshold,theta_threshold,max_steps,mean,std_over_trials"
    ));
    for f in ["eval-unseen.svg", "context_pca.svg"] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let o = metarl(
        tmp.path(),
        &["eval", "--sample", "--seed", "9", "--trials", "3"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let sampled = std::fs::read_to_string(run.join("eval-train-unseen-sampled.csv")).unwrap();
    let row = sampled.lines().nth(1).unwrap();
    assert!(
        row.contains(",0,9,3,1,0,sampled,light,train,learned,"),
        "{row}"
    );
    assert_eq!(
        std::fs::read_to_string(run.join("eval-unseen.csv")).unwrap(),
        eval_csv,
        "another evaluation replaced eval-unseen.csv"
    );

    // An ad-hoc variant and a small sweep.
    let o = metarl(
        tmp.path(),
        &[
            "eval",
            "--variant",
            "masspole=0.15,length=0.55",
            "--trials",
            "3",
            "--sweep",
            "--sweep-masspole",
            "0.05:0.5:2",
            "--sweep-length",
            "0.2:1.0:3",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("masspole=0.15,length=0.55"), "{out}");
    assert!(run.join("eval-custom.csv").is_file());
    let sweep = std::fs::read_to_string(run.join("sweep.csv")).unwrap();
    assert_eq!(sweep.lines().count(), 1 + 6);
    assert!(sweep.starts_with("run,train_seed,eval_seed,trials,actions,gravity,masscart,masspole"));
    assert!(sweep.lines().next().unwrap().ends_with(",max_steps,mean"));
    assert!(run.join("sweep.svg").is_file());
    // A sampled sweep is another evaluation: it has its own files.
    let o = metarl(
        tmp.path(),
        &[
            "eval",
            "--sample",
            "--trials",
            "2",
            "--sweep",
            "--sweep-masspole",
            "0.05:0.5:2",
            "--sweep-length",
            "0.2:1.0:2",
            "-q",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let sampled = std::fs::read_to_string(run.join("sweep-sampled.csv")).unwrap();
    assert_eq!(sampled.lines().count(), 1 + 4);
    assert!(sampled.lines().nth(1).unwrap().contains(",sampled,"));
    assert!(run.join("sweep-sampled.svg").is_file());
    assert_eq!(
        std::fs::read_to_string(run.join("sweep.csv")).unwrap(),
        sweep,
        "the sampled sweep replaced the greedy one"
    );

    // ablate: four paired context modes per variant, training and unseen by default.
    let o = metarl(tmp.path(), &["ablate", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let modes: Vec<&str> = v["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["context"].as_str().unwrap())
        .collect();
    assert_eq!(modes.len(), 24);
    assert_eq!(&modes[..4], ["learned", "random", "zero", "mismatched"]);
    // --train means the training variants for ablate as for eval.
    let o = metarl(tmp.path(), &["ablate", "--train", "--trials", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ab = std::fs::read_to_string(run.join("ablation-train.csv")).unwrap();
    assert_eq!(ab.lines().count(), 1 + 3 * 4);
    assert!(ab.lines().skip(1).all(|l| l.contains(",train,")));
    assert!(run.join("ablation-train.svg").is_file());
    assert!(!stderr(&o).contains("agent.context is"), "{}", stderr(&o));

    // adapt: a shots curve, one row per (value, variant); the flat MLP has no probe-length one.
    let o = metarl(
        tmp.path(),
        &[
            "adapt", "shots", "--values", "1,3", "--unseen", "--trials", "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let curve = std::fs::read_to_string(run.join("adapt-shots-unseen.csv")).unwrap();
    assert!(curve.starts_with(
        "run,train_seed,eval_seed,trials,actions,axis,value,shots,reencode_every,posterior,variant,split,gravity"
    ));
    assert_eq!(curve.lines().count(), 1 + 2 * 3);
    assert!(curve
        .lines()
        .nth(4)
        .unwrap()
        .contains(",2,greedy,shots,3,3,0,"));
    assert!(run.join("adapt-shots-unseen.svg").is_file());
    let o = metarl(tmp.path(), &["adapt", "probe-steps", "--no-write"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("set, pearl or gru"), "{}", stderr(&o));
    // Values run left to right, each once; an evaluation too big for memory is refused.
    let o = metarl(
        tmp.path(),
        &[
            "adapt",
            "shots",
            "--values",
            "3,1,3",
            "--unseen",
            "--trials",
            "2",
            "--no-write",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let pts: Vec<u64> = v["per_seed"][0]["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["value"].as_u64().unwrap())
        .collect();
    assert_eq!(pts, [1, 3]);
    let o = metarl(
        tmp.path(),
        &["eval", "--shots", "64", "--trials", "100000", "--no-write"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("probe transitions"), "{}", stderr(&o));
    let o = metarl(tmp.path(), &["adapt", "shots", "--values", "1,65"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("65 is not between 1 and 64"),
        "{}",
        stderr(&o)
    );
    // adapt episodes: a row per (episode, variant); the first episode is eval's trial.
    let episodes = [
        "adapt", "episodes", "--values", "1,3", "--unseen", "--trials", "2",
    ];
    let o = metarl(tmp.path(), &episodes);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = metarl(tmp.path(), &[&episodes[..], &["--json"]].concat());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["axis"], "episodes");
    let curve = std::fs::read_to_string(run.join("adapt-episodes-unseen.csv")).unwrap();
    assert_eq!(curve.lines().count(), 1 + 2 * 3);
    assert!(curve
        .lines()
        .nth(4)
        .unwrap()
        .contains(",episodes,3,1,0,mean,"));
    assert!(run.join("adapt-episodes-unseen.svg").is_file());
    let first = &v["per_seed"][0]["points"][0]["results"][0];
    let o = metarl(
        tmp.path(),
        &["eval", "--unseen", "--trials", "2", "--json", "--no-write"],
    );
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(first["returns"], e["results"][0]["returns"]);
    for (values, want) in [("0,2", "0 is not between 1 and 32"), ("33", "33 is not")] {
        let o = metarl(tmp.path(), &["adapt", "episodes", "--values", values]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
    }
    let o = metarl(
        tmp.path(),
        &["adapt", "episodes", "--values", "32", "--trials", "1000"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("transitions to keep"), "{}", stderr(&o));
    let o = metarl(
        tmp.path(),
        &["adapt", "episodes", "--reencode-every", "5", "--no-write"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--reencode-every 0"), "{}", stderr(&o));
    // Posterior sampling needs a posterior, and earlier episodes to act on.
    for args in [
        &["adapt", "episodes", "--posterior", "sample", "--no-write"][..],
        &["adapt", "shots", "--posterior", "sample", "--no-write"][..],
    ] {
        let o = metarl(tmp.path(), args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let want = if args[1] == "episodes" {
            "needs a PEARL encoder's posterior"
        } else {
            "a shots curve scores one episode"
        };
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
    }
    // A context-free run's ablation is a check, and says so.
    let cfg = config_path();
    // Train a small context-free run with `sets`, ablate it, return ablate's stderr.
    let ablate_context_free = |name: &str, sets: &[&str]| {
        let out = tmp.path().join("runs").join(name);
        let mut args = vec!["train", "-c", cfg.to_str().unwrap(), "-q"];
        // (MAML has no `agent.context`: it is context-free by construction.)
        let context: &[&str] = if name == "maml" {
            &[]
        } else {
            &["agent.context=none"]
        };
        for s in sets.iter().chain(context).chain(&["train.max_episodes=12"]) {
            args.extend(["--set", s]);
        }
        args.extend(["--out", out.to_str().unwrap()]);
        ok(tmp.path(), &args);
        let o = metarl(
            tmp.path(),
            &["ablate", "--run", out.to_str().unwrap(), "--trials", "2"],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let err = ablate_context_free("none", &[]);
    assert!(err.contains("agent.context is \"none\""), "{err}");
    // MAML has no context either, but its ablation (adapted vs not) is real: no warning.
    let err = ablate_context_free("maml", &["agent.method=maml"]);
    assert!(!err.contains("agent.context is"), "{err}");
}

#[test]
fn eval_without_a_run_says_to_train_first() {
    let tmp = tempfile::tempdir().unwrap();
    for cmd in ["eval", "ablate"] {
        let o = metarl(tmp.path(), &[cmd]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains("metarl train"), "{}", stderr(&o));
    }
}

#[test]
fn bad_config_is_a_clear_error_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"train_variants": [{"name": "a", "params": {"masspole": -0.1}}]}"#,
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = metarl(
        tmp.path(),
        &[
            "train",
            "--config",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("bad.json") && err.contains("train_variants[0].params.masspole"),
        "{err}"
    );
    assert!(!out.exists());
    let o = metarl(tmp.path(), &["train", "--config", "does-not-exist.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no such file"), "{}", stderr(&o));
}

#[test]
fn bare_config_name_resolves_to_configs_dir() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::create_dir(tmp.path().join("configs")).unwrap();
    std::fs::copy(
        config_path(),
        tmp.path().join("configs/light-medium-heavy.json"),
    )
    .unwrap();
    let o = metarl(
        tmp.path(),
        &[
            "train",
            "--config",
            "light-medium-heavy.json",
            "--out",
            "r",
            "--quiet",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(tmp.path().join("r/model.json").is_file());
    // A typo of a config there is named, with the path that finds it.
    for typo in [
        "light-medium-heavi.json",
        "light-medium-heavi",
        "configs/ligth-medium-heavy.json",
    ] {
        let o = metarl(tmp.path(), &["train", "--config", typo]);
        assert_eq!(o.status.code(), Some(2));
        let err = stderr(&o);
        assert!(
            err.contains("did you mean `configs/light-medium-heavy.json`?"),
            "{err}"
        );
    }
    let o = metarl(tmp.path(), &["train", "--config", "zzz.json"]);
    assert!(!stderr(&o).contains("did you mean"), "{}", stderr(&o));
}

/// `agent.reencode_every` is evaluation only: training with it gives the same networks; eval
/// takes it from the run or from `--reencode-every`, names its outputs `-reencodeK` and records
/// K; a context-free run refuses it, naming the flag.
#[test]
fn reencode_every_is_evaluation_only() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_path();
    let cfg = cfg.to_str().unwrap();
    let train = |out: &str, set: &[&str]| {
        let mut args = vec!["train", "--config", cfg, "--out", out, "--quiet"];
        for s in set {
            args.extend(["--set", s]);
        }
        ok(tmp.path(), &args);
        json(&tmp.path().join(out).join("model.json"))
    };
    let plain = train("plain", &[]);
    let with = train("with", &["agent.reencode_every=7"]);
    assert_eq!(with["config"]["agent"]["reencode_every"], 7);
    assert!(plain["config"]["agent"].get("reencode_every").is_none());
    assert_eq!(plain["networks"], with["networks"], "training changed");

    let eval = |run: &str, extra: &[&str]| {
        let mut args = vec!["eval", "--run", run, "--unseen", "--trials", "3", "-q"];
        args.extend(extra);
        metarl(tmp.path(), &args)
    };
    let csv =
        |run: &str, name: &str| std::fs::read_to_string(tmp.path().join(run).join(name)).unwrap();
    assert!(eval("with", &[]).status.success());
    let row = csv("with", "eval-unseen-reencode7.csv");
    assert!(
        row.lines().nth(1).unwrap().contains(",3,1,7,greedy,"),
        "{row}"
    );
    assert!(eval("with", &["--reencode-every", "0"]).status.success());
    assert!(eval("plain", &[]).status.success());
    assert_eq!(
        csv("with", "eval-unseen.csv"),
        csv("plain", "eval-unseen.csv").replace("plain", "with"),
        "--reencode-every 0 is the run without it"
    );
    let o = eval("plain", &["--reencode-every", "2", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["reencode_every"], 2);

    ok(
        tmp.path(),
        &[
            "train",
            "--config",
            cfg,
            "--out",
            "none",
            "--quiet",
            "--set",
            "agent.context=none",
        ],
    );
    let o = eval("none", &["--reencode-every", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--reencode-every 5") && stderr(&o).contains("agent.context"),
        "{}",
        stderr(&o)
    );
}

/// A MAML run end to end on the command line: `eval` adapts and reports its budget; what
/// builds a context from probes (`--shots`, `--reencode-every`, `adapt`) and `--sweep` (which
/// would score the unadapted policy) are refused with exit 2 and write nothing.
#[test]
fn a_maml_run_evaluates_and_refuses_what_needs_a_context() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_path();
    let o = metarl(
        tmp.path(),
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--set",
            "agent.method=maml",
            "--set",
            "train.max_episodes=48",
            "--out",
            "m",
            "-q",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = metarl(
        tmp.path(),
        &["eval", "--run", "m", "--unseen", "--trials", "3"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("gradient steps"), "{out}");
    for args in [
        &["eval", "--run", "m", "--shots", "2", "--out", "x1"][..],
        &["eval", "--run", "m", "--reencode-every", "5", "--out", "x2"],
        &["eval", "--run", "m", "--sweep", "--out", "x3"],
        &["adapt", "shots", "--run", "m", "--out", "x4"],
        &["adapt", "probe-steps", "--run", "m", "--out", "x5"],
    ] {
        let o = metarl(tmp.path(), args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("MAML"), "{args:?}: {}", stderr(&o));
        assert!(
            !tmp.path().join(args[args.len() - 1]).exists(),
            "{args:?} wrote"
        );
    }
}

/// `adapt episodes --posterior sample` on a PEARL run: its own files, every row marked
/// `sample`, episode 1 other than the mean's (a sample is not the mean), the mean's files
/// untouched.
#[test]
fn adapt_episodes_samples_a_pearl_posterior() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_path();
    let o = metarl(
        tmp.path(),
        &[
            "train",
            "-c",
            cfg.to_str().unwrap(),
            "-q",
            "--set",
            "agent.encoder=pearl",
            "--set",
            "train.max_episodes=12",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let run = tmp.path().join("runs/light-medium-heavy");
    // `adapt episodes` at `posterior`, with `last` as its last argument (`--json` prints
    // and writes nothing; `-q` writes the files).
    let curve = |posterior: &str, last: &str| {
        let args = [
            "adapt",
            "episodes",
            "--values",
            "1,2",
            "--unseen",
            "--trials",
            "3",
            "--posterior",
            posterior,
            last,
        ];
        let o = metarl(tmp.path(), &args);
        assert!(o.status.success(), "{}", stderr(&o));
        o
    };
    let json = |posterior| {
        serde_json::from_slice::<serde_json::Value>(&curve(posterior, "--json").stdout).unwrap()
    };
    let (mean, sample) = (json("mean"), json("sample"));
    assert_eq!(
        (mean["posterior"].as_str(), sample["posterior"].as_str()),
        (Some("mean"), Some("sample"))
    );
    let first = |v: &serde_json::Value| v["per_seed"][0]["points"][0]["results"].clone();
    assert_ne!(first(&mean), first(&sample), "episode 1 acts with a sample");
    curve("mean", "-q");
    curve("sample", "-q");
    let csv =
        std::fs::read_to_string(run.join("adapt-episodes-posterior-sample-unseen.csv")).unwrap();
    assert!(csv
        .lines()
        .skip(1)
        .all(|l| l.contains(",episodes,") && l.contains(",sample,")));
    assert_eq!(csv.lines().count(), 1 + 2 * 3);
    assert!(run
        .join("adapt-episodes-posterior-sample-unseen.svg")
        .is_file());
    let csv = std::fs::read_to_string(run.join("adapt-episodes-unseen.csv")).unwrap();
    assert!(csv.lines().skip(1).all(|l| l.contains(",mean,")));
}
