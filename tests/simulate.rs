//! `metarl simulate` end to end: output shape, agreement with a recorded Gymnasium trajectory,
//! and bad input refused with the input named and exit code 2.

mod common;

use std::path::Path;

use common::{metarl, ok, stderr};

fn fixture(name: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/gym")
        .join(name);
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `--param NAME=VALUE` for every recorded parameter (numbers printed as JSON, which
/// round-trips them).
fn param_args(case: &serde_json::Value) -> Vec<String> {
    case["params"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(k, v)| ["--param".to_string(), format!("{k}={v}")])
        .collect()
}

/// One recorded case replayed through the binary prints Gymnasium's observations, rewards
/// and flags exactly.
fn replays(file: &str, case_index: usize) {
    let fx = fixture(file);
    let case = &fx["cases"][case_index];
    let env = match fx["env"].as_str().unwrap() {
        "Pendulum-v1" => "pendulum",
        "Acrobot-v1" => "acrobot",
        _ => "mountain-car-continuous",
    };
    let tmp = tempfile::tempdir().unwrap();
    let actions = tmp.path().join("actions.json");
    std::fs::write(&actions, case["actions"].to_string()).unwrap();
    let mut args: Vec<String> = vec!["simulate".into(), "--env".into(), env.into()];
    args.extend(param_args(case));
    args.extend([
        "--state".into(),
        case["start"].to_string(),
        "--actions".into(),
        format!("@{}", actions.display()),
    ]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = ok(tmp.path(), &args);
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let got = got["steps"].as_array().unwrap();
    let want = case["steps"].as_array().unwrap();
    assert_eq!(got.len(), want.len());
    for (t, (g, w)) in got.iter().zip(want).enumerate() {
        let as_f64 = |v: &serde_json::Value| -> Vec<u64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap().to_bits())
                .collect()
        };
        assert_eq!(as_f64(&g["obs"]), as_f64(&w["obs"]), "{file} step {t} obs");
        assert_eq!(
            g["reward"].as_f64().unwrap().to_bits(),
            w["reward"].as_f64().unwrap().to_bits(),
            "{file} step {t} reward"
        );
        assert_eq!(g["terminated"], w["terminated"], "{file} step {t}");
        assert_eq!(g["truncated"], w["truncated"], "{file} step {t}");
    }
}

#[test]
fn replays_recorded_gymnasium_cases() {
    // Changed parameters in each: m, l, dt (Pendulum); masses, length, com, moi (Acrobot);
    // min_position, power, goal (MountainCar, from a float32 state).
    replays("pendulum.json", 21);
    replays("acrobot.json", 25);
    replays("mountain_car_continuous.json", 25);
}

#[test]
fn prints_one_json_object_with_every_step() {
    let tmp = tempfile::tempdir().unwrap();
    let out = ok(
        tmp.path(),
        &[
            "simulate",
            "--env",
            "cartpole",
            "--param",
            "masspole=0.2",
            "--state",
            "[0, 0, 0.01, 0]",
            "--actions",
            "[1, 0, 1, 1]",
        ],
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 4);
    for s in steps {
        assert_eq!(s["obs"].as_array().unwrap().len(), 4);
        assert_eq!(s["reward"], 1.0);
        assert_eq!(s["terminated"], false);
        assert_eq!(s["truncated"], false);
    }
    assert!(text.ends_with('\n'));
}

/// The grid from the outside: VariBAD's moves from a given cell, its walls and its rewards.
#[test]
fn the_grid_walks_to_its_goal_and_pays_on_it() {
    let tmp = tempfile::tempdir().unwrap();
    let args = [
        "simulate",
        "--env",
        "grid-navi",
        "--param",
        "goal_x=2",
        "--param",
        "goal_y=1",
        "--state",
        "[1, 0]",
        "--actions",
        "[3, 2, 1, 0, 2]",
    ];
    let v: serde_json::Value = serde_json::from_slice(&ok(tmp.path(), &args).stdout).unwrap();
    let steps = v["steps"].as_array().unwrap();
    let obs: Vec<&serde_json::Value> = steps.iter().map(|s| &s["obs"]).collect();
    let want = [[1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 1.0], [3.0, 1.0]];
    for (o, w) in obs.iter().zip(want) {
        assert_eq!(**o, serde_json::json!(w));
    }
    let rewards: Vec<f64> = steps
        .iter()
        .map(|s| s["reward"].as_f64().unwrap())
        .collect();
    assert_eq!(rewards, [-0.1, -0.1, 1.0, 1.0, -0.1]);
}

#[test]
fn bad_input_is_named_with_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing.json");
    let missing = format!("@{}", missing.display());
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--env", "pendulm"], "did you mean `pendulum`"),
        (
            vec!["--env", "pendulum", "--param", "mass=2"],
            "no parameter `mass`",
        ),
        (
            vec!["--env", "pendulum", "--param", "masspole=0.2"],
            "a parameter of cartpole",
        ),
        (
            vec!["--env", "acrobot", "--param", "m=1"],
            "a parameter of pendulum",
        ),
        (vec!["--env", "pendulum", "--param", "m=-1"], "m = -1"),
        (vec!["--env", "pendulum", "--param", "dt=0"], "dt = 0"),
        (
            vec!["--env", "pendulum", "--param", "max_torque=0"],
            "max_torque = 0",
        ),
        (
            vec!["--env", "acrobot", "--param", "link_mass_1=-2"],
            "link_mass_1 = -2",
        ),
        (
            vec![
                "--env",
                "mountain-car-continuous",
                "--param",
                "min_position=0.7",
            ],
            "must be less than max_position",
        ),
        (
            vec!["--env", "pendulum", "--state", "[1, 2, 3]"],
            "got 3 numbers",
        ),
        (
            vec!["--env", "acrobot", "--actions", "[0, 1, 3]"],
            "[2] = 3",
        ),
        (
            vec!["--env", "cartpole", "--actions", "[0.5]"],
            "0 (push left) or 1",
        ),
        (
            vec!["--env", "pendulum", "--actions", "[\"left\"]"],
            "each a number",
        ),
        (
            vec!["--env", "pendulum", "--actions", &missing],
            "missing.json",
        ),
        (
            vec!["--env", "grid-navi", "--param", "goal_x=5"],
            "goal_x = 5",
        ),
        (
            vec!["--env", "grid-navi", "--state", "[1.5, 0]"],
            "x = 1.5: a cell is a whole number from 0 to 4",
        ),
        (vec!["--env", "grid-navi", "--actions", "[0, 5]"], "[1] = 5"),
    ];
    for (args, want) in cases {
        let mut full = vec!["simulate"];
        let has = |flag: &str| args.contains(&flag);
        full.extend(&args);
        if !has("--state") {
            let state = match args[1] {
                "acrobot" | "cartpole" => "[0, 0, 0, 0]",
                _ => "[0, 0]",
            };
            full.extend(["--state", state]);
        }
        if !has("--actions") {
            full.extend(["--actions", "[1]"]);
        }
        let o = metarl(tmp.path(), &full);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{full:?}: {err}");
        assert!(
            err.contains(want),
            "{full:?}: {err:?} should contain {want:?}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(o.stdout.is_empty());
    }
    assert_eq!(
        common::ls(tmp.path()),
        Vec::<String>::new(),
        "nothing written"
    );
}
