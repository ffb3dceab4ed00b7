//! RL² (`agent.method = "rl2"`): it learns, resumes bit-identically, stores its networks by
//! name, is ablated on its post-probe state, and refuses what does not apply to it.

mod common;

use std::path::Path;

use common::{config_with, json, metarl, ok, stderr};
use metarl::agent::ActionMode;
use metarl::config::Config;
use metarl::eval::{evaluate, run_trials, ContextMode, EvalSettings, EvalWorkspace};
use metarl::nn::Params;
use metarl::run::checkpoint::Checkpoint;
use metarl::train::Trainer;

/// `configs/light-medium-heavy.json` as RL².
fn lmh_rl2() -> Config {
    let mut c = Config::load(Path::new("configs/light-medium-heavy.json")).unwrap();
    c.agent.method = metarl::config::Method::Rl2;
    c.validate().unwrap();
    c
}

fn settings(trials: usize) -> EvalSettings {
    EvalSettings {
        trials,
        seed: 2026,
        mode: ActionMode::Greedy,
        probe_policy: metarl::config::ProbePolicy::Random,
        shots: 1,
        reencode_every: 0,
        stop: None,
    }
}

fn bits(v: Vec<f64>) -> Vec<u64> {
    v.into_iter().map(f64::to_bits).collect()
}

/// Fast tier: from scratch with seed 0 and at most 600 episodes, RL² balances far above a
/// random policy (≈ 22 steps) on every training and unseen variant of the case study, on
/// fresh trials. (Measured: solved after 168 episodes, 200.0 everywhere.)
#[test]
fn rl2_learns_the_case_study() {
    let mut config = lmh_rl2();
    config.train.max_episodes = 600;
    let mut t = Trainer::new(config.clone(), 0);
    t.run(&mut |_, _| Ok(())).unwrap();
    let all = config.variants(true, true);
    let results = evaluate(&t.agent, &all, &all, &[ContextMode::Learned], &settings(20)).unwrap();
    for r in &results {
        eprintln!("rl2 {:>14}: {:.1}", r.variant, r.mean);
        assert!(r.mean > 150.0, "{}: {}", r.variant, r.mean);
    }
}

/// Ten updates straight, or four, a checkpoint through JSON and six more: the same bytes.
/// The checkpoint holds RL²'s four networks by name and nothing else.
#[test]
fn rl2_resumes_bit_identically_with_named_networks() {
    let mut cfg = lmh_rl2();
    cfg.agent.rl2_hidden = Some(8);
    cfg.agent.policy_hidden = vec![8];
    let mut whole = Trainer::new(cfg.clone(), 3);
    for _ in 0..10 {
        whole.update().unwrap();
    }
    let mut first = Trainer::new(cfg.clone(), 3);
    for _ in 0..4 {
        first.update().unwrap();
    }
    let json = serde_json::to_string(&Checkpoint::of(&first, None)).unwrap();
    assert!(json.contains(r#""method":"rl2""#));
    let mut resumed = Checkpoint::from_json(&json).unwrap().trainer().unwrap();
    for _ in 0..6 {
        resumed.update().unwrap();
    }
    assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));
    assert_eq!(
        bits(whole.agent.flat_params()),
        bits(resumed.agent.flat_params())
    );
    let names: Vec<_> = whole.agent.networks().iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["rl2-gru-z", "rl2-gru-r", "rl2-gru-n", "rl2-head"]);
    let ck = Checkpoint::of(&whole, None);
    assert_eq!(ck.networks[0].sizes, vec![8 + 8, 8]);
    assert_eq!(ck.networks[3].sizes, vec![8, 8, 2]);
    // The stored agent is the trained one.
    let back = Checkpoint::from_json(&serde_json::to_string(&ck).unwrap())
        .unwrap()
        .agent()
        .unwrap();
    assert_eq!(bits(back.flat_params()), bits(whole.agent.flat_params()));
    assert!(back.is_rl2());
}

/// The four context modes replace the GRU state after the probe: zero → h = 0, random →
/// N(0, I) per trial (seeded: the same twice), mismatched → another variant's post-probe
/// state; every mode runs the same trials.
#[test]
fn rl2_ablations_replace_the_post_probe_state() {
    let mut cfg = lmh_rl2();
    cfg.train.policy_head_init = 1.0; // a policy whose actions depend on h
    let agent = Trainer::new(cfg.clone(), 1).agent;
    let vs = cfg.variants(true, false);
    let modes = ContextMode::ALL;
    let a = evaluate(&agent, &vs[..1], &vs, &modes, &settings(8)).unwrap();
    let b = evaluate(&agent, &vs[..1], &vs, &modes, &settings(8)).unwrap();
    assert_eq!(a, b, "ablations are reproducible");
    let ctx: Vec<_> = a.iter().map(|r| r.context).collect();
    assert_eq!(ctx, ["learned", "random", "zero", "mismatched"]);
    assert_ne!(
        a[0].returns, a[1].returns,
        "a random state changes the episodes"
    );
    // The states the episodes start from: 0 for zero, the donor's own post-probe state for
    // mismatched.
    let s = settings(8);
    let key = |v: &metarl::config::ResolvedVariant| metarl::rng::name_key(&v.name);
    let mut ws = EvalWorkspace::new(&agent);
    run_trials(&agent, &s.spec(&vs[0]), ContextMode::Zero, None, &mut ws).unwrap();
    assert!(ws.contexts().as_slice().iter().all(|&h| h == 0.0));
    let donor = (&vs[2], key(&vs[2]));
    run_trials(
        &agent,
        &s.spec(&vs[0]),
        ContextMode::Mismatched,
        Some(donor),
        &mut ws,
    )
    .unwrap();
    let mismatched = ws.contexts().clone();
    run_trials(&agent, &s.spec(&vs[2]), ContextMode::Learned, None, &mut ws).unwrap();
    assert_eq!(&mismatched, ws.contexts());
    run_trials(&agent, &s.spec(&vs[0]), ContextMode::Learned, None, &mut ws).unwrap();
    assert_ne!(
        &mismatched,
        ws.contexts(),
        "another variant's probe gives another state"
    );
}

/// On the command line: eval and ablate work on an RL² run; re-encoding is refused, as are
/// settings of the context system.
#[test]
fn rl2_on_the_command_line() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = config_with(d, "rl2.json", |v| {
        v["agent"] = serde_json::json!({"method": "rl2", "rl2_hidden": 8, "policy_hidden": [8]});
        v["train"] = serde_json::json!({"max_episodes": 60});
    });
    let cfg = cfg.to_str().unwrap();
    ok(d, &["train", "--config", cfg, "--out", "r", "-q"]);
    let model = json(&d.join("r/model.json"));
    assert_eq!(model["config"]["agent"]["method"], "rl2");
    ok(d, &["eval", "--run", "r", "--unseen", "--trials", "5"]);
    ok(d, &["ablate", "--run", "r", "--trials", "5"]);
    let o = metarl(d, &["eval", "--run", "r", "--reencode-every", "3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("RL² has no encoder to re-encode"),
        "{}",
        stderr(&o)
    );
    let o = metarl(
        d,
        &[
            "train",
            "--config",
            cfg,
            "--out",
            "s",
            "--set",
            "agent.encoder=set",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("agent.encoder: unknown field for agent.method \"rl2\""),
        "{}",
        stderr(&o)
    );
    // The context system's model.json has no `method` (pinned bytes stay).
    let plain = config_with(d, "plain.json", |v| {
        v["train"] = serde_json::json!({"max_episodes": 12});
    });
    ok(
        d,
        &[
            "train",
            "--config",
            plain.to_str().unwrap(),
            "--out",
            "p",
            "-q",
        ],
    );
    let text = std::fs::read_to_string(d.join("p/model.json")).unwrap();
    assert!(!text.contains("\"method\"") && !text.contains("rl2_hidden"));
}
