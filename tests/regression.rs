//! Trains from scratch with the default config and a fixed seed — no committed weights — and
//! checks the mission's targets on fresh trials the training never saw.

use std::path::Path;

use metarl::agent::ActionMode;
use metarl::config::Config;
use metarl::eval::{evaluate, ContextMode, EvalSettings};
use metarl::train::Trainer;

const SEED: u64 = 0;
const EVAL_SEED: u64 = 2026;

fn trained() -> (Config, Trainer) {
    let config = Config::load(Path::new("configs/light-medium-heavy.json")).unwrap();
    let mut trainer = Trainer::new(config.clone(), SEED);
    let summary = trainer.run(&mut |_, _| Ok(())).unwrap();
    assert!(summary.solved, "not solved: {summary:?}");
    (config, trainer)
}

#[test]
fn solves_training_and_unseen_variants_and_random_context_hurts() {
    let (config, trainer) = trained();
    assert_eq!(config.eval.trials, 20);
    let settings = EvalSettings {
        trials: 20,
        seed: EVAL_SEED,
        mode: ActionMode::Greedy,
        probe_policy: config.agent.probe_policy,
    };
    let all = config.variants(true, true);
    let results = evaluate(
        &trainer.agent,
        &all,
        &all,
        &[ContextMode::Learned, ContextMode::Random],
        &settings,
    )
    .unwrap();
    let mut learned_total = 0.0;
    let mut random_total = 0.0;
    for r in &results {
        eprintln!(
            "{:>13} {:>6} {:>8}: {:.2}",
            r.variant, r.split, r.context, r.mean
        );
        assert_eq!(r.returns.len(), 20);
        if r.context == "learned" {
            assert!(
                r.mean > 195.0,
                "{} ({}) mean {}",
                r.variant,
                r.split,
                r.mean
            );
            learned_total += r.mean;
        } else {
            random_total += r.mean;
        }
    }
    // Same trials (paired seeds): replacing z by N(0, I) noise must cost return.
    assert!(
        random_total < learned_total,
        "random context {random_total} vs learned {learned_total}"
    );
}
