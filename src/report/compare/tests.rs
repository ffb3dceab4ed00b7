//! Tests of `compare`.

use super::*;
use crate::config::Config;
use crate::stats::rliable::Bootstrap;
use crate::stats::welch_difference;

fn config() -> Config {
    Config::from_json(
        r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.1}},
                               {"name": "b", "params": {"masspole": 0.2}}],
            "unseen_variants": [{"name": "u", "params": {"masspole": 0.15}}]}"#,
    )
    .unwrap()
}

fn arm(seeds: &[u64], trials: usize, means: [&[f64]; 3]) -> Arm {
    let names = [("a", "train"), ("b", "train"), ("u", "unseen")];
    Arm {
        mode: "learned".into(),
        config: config(),
        seeds: seeds.to_vec(),
        eval_seeds: seeds.to_vec(),
        trials,
        variants: names
            .iter()
            .zip(means)
            .map(|(&(n, s), m)| VariantScores {
                name: n.into(),
                split: s.into(),
                max_return: 200.0,
                seed_means: m.to_vec(),
            })
            .collect(),
    }
}

fn side(arms: Vec<Arm>) -> Side {
    Side {
        dir: "x".into(),
        kind: Kind::MultiSeedRun,
        config_name: "c".into(),
        source: "test".into(),
        arms,
    }
}

#[test]
fn the_same_seeds_and_trials_pair_and_others_use_welch() {
    let boot = Bootstrap {
        resamples: 200,
        seed: 0,
    };
    let a = arm(
        &[0, 1, 2],
        8,
        [
            &[200.0, 190.0, 180.0],
            &[100.0, 110.0, 120.0],
            &[50.0, 60.0, 70.0],
        ],
    );
    // B holds the same seeds in another order: rows are aligned by seed.
    let b = arm(
        &[2, 0, 1],
        8,
        [
            &[170.0, 190.0, 180.0],
            &[100.0, 100.0, 100.0],
            &[40.0, 40.0, 40.0],
        ],
    );
    let r = compare(&side(vec![a.clone()]), &side(vec![b.clone()]), boot).unwrap();
    assert_eq!(r.modes[0].test, "paired", "{}", r.modes[0].why);
    let row = |r: &Report, name: &str| r.rows.iter().find(|x| x.name == name).unwrap().clone();
    // Variant a: A 200, 190, 180 against B's seeds 0, 1, 2 = 190, 180, 170: d = 10 each.
    let ra = row(&r, "a");
    assert_eq!(
        (ra.difference, ra.ci95, ra.df),
        (10.0, Some(0.0), Some(2.0))
    );
    assert_eq!((ra.verdict.as_str(), ra.detectable), ("higher", Some(true)));
    // The training split: per seed the mean of a and b: A 150, 150, 150; B 145, 140, 135.
    let rt = row(&r, "train");
    assert_eq!(rt.scope, "split");
    assert!((rt.difference - 10.0).abs() < 1e-12);
    assert!((rt.ci95.unwrap() - 4.303 * (25.0f64 / 3.0).sqrt()).abs() < 1e-9);
    // Other trials: Welch, on the same numbers.
    let r = compare(
        &side(vec![a.clone()]),
        &side(vec![Arm {
            trials: 9,
            ..b.clone()
        }]),
        boot,
    )
    .unwrap();
    assert_eq!(r.modes[0].test, "welch");
    assert!(r.modes[0].why.contains("trials"), "{}", r.modes[0].why);
    let w = welch_difference(&[200.0, 190.0, 180.0], &[170.0, 190.0, 180.0]).unwrap();
    assert_eq!(row(&r, "a").ci95, w.ci95);
    assert!(r
        .differing_settings
        .iter()
        .any(|d| d.field == "trials" && d.a == 8 && d.b == 9));
    // Aggregates per split, normalised by the cap.
    let g = &r.aggregates[0];
    assert_eq!(
        (g.split.as_str(), g.n_variants, g.n_scores_a),
        ("train", 2, 6)
    );
    let iqm_a = crate::stats::rliable::iqm(&[vec![1.0, 0.95, 0.9], vec![0.5, 0.55, 0.6]]);
    assert!((g.aggregates.iqm_a.estimate - iqm_a).abs() < 1e-12);
    let u = &r.aggregates[1];
    // Every A seed beats every B seed on the one unseen variant.
    assert_eq!(u.aggregates.probability_of_improvement.estimate, 1.0);
}

#[test]
fn every_differing_field_is_named_by_path() {
    let a = serde_json::json!({"agent": {"encoder": "set", "hidden": [64, 64]}, "x": 1});
    let b = serde_json::json!({"agent": {"encoder": "flat", "hidden": [64, 32]}, "y": 2});
    let mut out = Vec::new();
    value_differences(&a, &b, "", &mut out);
    let fields: Vec<&str> = out.iter().map(|d| d.field.as_str()).collect();
    assert_eq!(fields, ["agent.encoder", "agent.hidden[1]", "x", "y"]);
    assert_eq!(out[0].a, "set");
    assert_eq!(out[3].a, serde_json::Value::Null);
}

/// Costs (Pendulum's largest return is 0) have no fixed scale: the variants are compared, the
/// normalised aggregates left out, and the text says why — not −inf and NaN.
#[test]
fn returns_without_a_positive_cap_get_no_normalised_aggregate() {
    let boot = Bootstrap {
        resamples: 50,
        seed: 0,
    };
    let costs = |m: &[f64]| {
        let mut a = arm(&[0, 1], 4, [m, m, m]);
        for v in &mut a.variants {
            v.max_return = 0.0;
        }
        a
    };
    let (a, b) = (costs(&[-300.0, -350.0]), costs(&[-400.0, -420.0]));
    let r = compare(&side(vec![a]), &side(vec![b]), boot).unwrap();
    assert!(r.aggregates.is_empty());
    assert!(r.rows.iter().all(|x| x.difference.is_finite()));
    let text = super::text::render(&r);
    assert!(text.contains("Across variants: not computed"), "{text}");
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
}

/// The "does as well" margin is the study's for the worlds compared: 2.5% of the grid's span of
/// returns (16.5 over 15 steps: 0.4125), not CartPole's 5; the wider of two worlds' when the
/// sides differ; and it reaches the report's text.
#[test]
fn the_equivalence_margin_is_the_worlds() {
    let boot = Bootstrap {
        resamples: 50,
        seed: 0,
    };
    let grid = Config::from_json(
        r#"{"env": {"kind": "grid-navi"},
            "train_variants": [{"name": "a", "params": {"goal_x": 2, "goal_y": 2}},
                               {"name": "b", "params": {"goal_x": 3, "goal_y": 1}}],
            "unseen_variants": [{"name": "u", "params": {"goal_x": 4, "goal_y": 4}}],
            "eval": {"threshold": 8}}"#,
    )
    .unwrap();
    let on = |config: &Config, m: &[f64]| Arm {
        config: config.clone(),
        ..arm(&[0, 1, 2], 8, [m, m, m])
    };
    let (a, b) = (on(&grid, &[5.0, 6.0, 7.0]), on(&grid, &[5.1, 5.9, 7.2]));
    let r = compare(&side(vec![a.clone()]), &side(vec![b]), boot).unwrap();
    assert!(
        (r.equivalence_margin - 16.5 / 40.0).abs() < 1e-12,
        "{}",
        r.equivalence_margin
    );
    assert!(
        super::text::render(&r).contains("0.41"),
        "{}",
        super::text::render(&r)
    );
    let cartpole = on(&config(), &[150.0, 160.0, 170.0]);
    let r = compare(&side(vec![a]), &side(vec![cartpole]), boot).unwrap();
    assert_eq!(
        r.equivalence_margin, 5.0,
        "the wider margin of the two worlds"
    );
}

/// A setting model.json leaves out at its default reads as that default on its side, not as
/// null: `train.sac.context: "recent" → "probe"`.
#[test]
fn a_default_left_out_of_model_json_is_shown_as_its_value() {
    let sac = |context: &str| {
        Config::from_json(&format!(
            r#"{{"train_variants": [{{"name": "a", "params": {{"masspole": 0.1}}}},
                                   {{"name": "b", "params": {{"masspole": 0.2}}}}],
                "unseen_variants": [{{"name": "u", "params": {{"masspole": 0.15}}}}],
                "agent": {{"encoder": "pearl"}},
                "train": {{"algorithm": "sac", "sac": {{"context": "{context}"}}}}}}"#
        ))
        .unwrap()
    };
    let m: &[f64] = &[190.0, 195.0];
    let on = |config: Config| Arm {
        config,
        ..arm(&[0, 1], 8, [m, m, m])
    };
    let boot = Bootstrap {
        resamples: 20,
        seed: 0,
    };
    let r = compare(
        &side(vec![on(sac("recent"))]),
        &side(vec![on(sac("probe"))]),
        boot,
    )
    .unwrap();
    let d: Vec<_> = r
        .differing_settings
        .iter()
        .map(|d| (d.field.as_str(), d.a.to_string(), d.b.to_string()))
        .collect();
    assert_eq!(
        d,
        vec![(
            "train.sac.context",
            "\"recent\"".to_string(),
            "\"probe\"".to_string()
        )]
    );
}

/// Two studies whose first mode is `none`: the settings come from the learned pair (a study's
/// bounds train SAC's recent-context settings at their defaults), so the studies' difference
/// in `train.sac.context` is listed.
#[test]
fn two_studies_differ_by_their_learned_modes_settings() {
    let boot = Bootstrap {
        resamples: 20,
        seed: 0,
    };
    let m: &[f64] = &[190.0, 195.0];
    let arm_of = |mode: &str, context: &str| {
        let mut config = Config::from_json(&format!(
            r#"{{"train_variants": [{{"name": "a", "params": {{"masspole": 0.1}}}},
                                   {{"name": "b", "params": {{"masspole": 0.2}}}}],
                "unseen_variants": [{{"name": "u", "params": {{"masspole": 0.15}}}}],
                "agent": {{"encoder": "pearl"}},
                "train": {{"algorithm": "sac", "sac": {{"context": "{context}"}}}}}}"#
        ))
        .unwrap();
        if mode == "none" {
            config.agent.context = crate::config::ContextKind::None;
            config.train.sac.context = crate::config::SacContext::Probe;
        }
        Arm {
            mode: mode.into(),
            config,
            ..arm(&[0, 1], 8, [m, m, m])
        }
    };
    let study = |context: &str| Side {
        kind: Kind::Study,
        ..side(vec![arm_of("none", context), arm_of("learned", context)])
    };
    let r = compare(&study("recent"), &study("probe"), boot).unwrap();
    let fields: Vec<&str> = r
        .differing_settings
        .iter()
        .map(|d| d.field.as_str())
        .collect();
    assert_eq!(fields, vec!["train.sac.context"]);
}
