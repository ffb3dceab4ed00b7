//! The trainer's best parameters: which stop evaluation they come from, and that an unsolved
//! run ends with them.

use super::tests::small_config;
use super::*;

/// [`small_config`] with an ungated early-stopping evaluation of 2 trials after every update
/// and a threshold never reached (every update evaluates, nothing solves).
fn evaluating_every_update() -> Config {
    let mut c = small_config();
    c.train.eval_every = 1;
    c.train.eval_gate = f64::NEG_INFINITY;
    c.eval.trials = 2;
    c.eval.threshold = 1e9;
    c
}

/// The best parameters are those of the best early-stopping score so far (the minimum over
/// variants of the greedy means), not the latest or the worst.
#[test]
fn the_best_parameters_follow_the_highest_evaluation_score() {
    let mut t = Trainer::new(evaluating_every_update(), 3);
    let mut scores = Vec::new();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for _ in 0..8 {
        let record = t.update().unwrap();
        let means = record.eval.expect("an evaluation every update");
        let score = means.iter().cloned().fold(f64::INFINITY, f64::min);
        if best.as_ref().is_none_or(|(s, _)| score > *s) {
            best = Some((score, t.agent.flat_params()));
        }
        scores.push(score);
    }
    // The scores must differ for the test to tell the best from the latest or the worst.
    let (lo, hi) = scores
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &s| {
            (a.min(s), b.max(s))
        });
    assert!(lo < hi, "scores {scores:?}");
    let (score, params) = best.unwrap();
    let stored = t.state.best.as_ref().unwrap();
    assert_eq!(stored.score, hi, "scores {scores:?}");
    assert_eq!((stored.score, &stored.agent), (score, &params));
}

/// Where every evaluation's worst variant scores the same, the best parameters are the
/// evaluation's with the highest mean over the variants (not the first one's): a grid whose
/// far goal cannot be reached in its three steps (−0.3 always) beside a near one.
#[test]
fn tied_scores_keep_the_best_mean() {
    let mut c = Config::from_json(
        r#"{"env": {"kind": "grid-navi"},
            "train_variants": [{"name": "near", "params": {"goal_x": 1, "goal_y": 0, "max_steps": 3}},
                               {"name": "far", "params": {"goal_x": 4, "goal_y": 4, "max_steps": 3}}],
            "agent": {"context": "none", "encoder_hidden": [8], "policy_hidden": [8]},
            "train": {"episodes_per_update": 8, "learning_rate": 0.05},
            "eval": {"threshold": 5}}"#,
    )
    .unwrap();
    c.train.eval_every = 1;
    c.train.eval_gate = f64::NEG_INFINITY;
    c.eval.trials = 4;
    let mut t = Trainer::new(c, 1);
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut means = Vec::new();
    for _ in 0..12 {
        let record = t.update().unwrap();
        let m = record.eval.expect("an evaluation every update");
        assert_eq!(m[1], -0.30000000000000004, "the far goal is out of reach");
        let mean = (m[0] + m[1]) / 2.0;
        if best.as_ref().is_none_or(|(b, _)| mean > *b) {
            best = Some((mean, t.agent.flat_params()));
        }
        means.push(mean);
    }
    assert!(
        means[0] < means.iter().cloned().fold(f64::MIN, f64::max),
        "the first evaluation is not the best here: the test would see nothing ({means:?})"
    );
    let stored = t.state.best.as_ref().unwrap();
    let (mean, params) = best.unwrap();
    assert_eq!((stored.mean, &stored.agent), (Some(mean), &params));
}

/// A run that never solves ends with its best parameters (the best stop-evaluation score's),
/// not its last; each evaluation is counted.
#[test]
fn an_unsolved_run_ends_with_its_best_parameters() {
    let mut c = evaluating_every_update();
    c.train.max_episodes = 24;
    let mut t = Trainer::new(c, 3);
    let mut last = Vec::new();
    t.run(&mut |t, _| {
        last = t.agent.flat_params();
        Ok(())
    })
    .unwrap();
    assert!(!t.state.solved);
    assert_eq!(t.state.evals, 6, "one evaluation per update");
    let best = &t.state.best.as_ref().unwrap().agent;
    assert_ne!(
        *best, last,
        "the best is not the last here: the test would see nothing"
    );
    assert_eq!(t.agent.flat_params(), *best);
}
