//! The PEARL encoder end to end: training samples `z` with noise drawn from each episode's own
//! generator, evaluation uses the posterior mean, and both stay bit-reproducible per seed,
//! across a checkpoint too.

use metarl::agent::{ActionMode, Agent};
use metarl::config::{Config, ProbePolicy};
use metarl::nn::Params;
use metarl::rng::{derive, Purpose};
use metarl::rollout::EpisodeBatch;
use metarl::run::Checkpoint;
use metarl::train::Trainer;

fn config() -> Config {
    let mut c = Config::from_json(
        r#"{"train_variants": [
            {"name": "light", "params": {"masspole": 0.05, "length": 0.4}},
            {"name": "heavy-rev", "params": {"masspole": 0.2, "length": 0.6, "force_mag": -10}}],
          "agent": {"encoder": "pearl", "probe_steps": 4, "latent_dim": 3,
                    "encoder_hidden": [8], "policy_hidden": [8], "z_squash": "tanh"},
          "train": {"episodes_per_update": 4, "eval_gate": 5, "kl_weight": 0.3,
                    "decoder_weight": 0.5, "decoder_hidden": [6],
                    "context_warmup_updates": 6, "context_warmup_steps": 2}}"#,
    )
    .unwrap();
    c.validate().unwrap();
    c.name = "pearl".into();
    c
}

fn bits(v: Vec<f64>) -> Vec<u64> {
    v.into_iter().map(f64::to_bits).collect()
}

/// A batch of `n` episodes of the light variant, probed, keyed by `seed`.
fn probed(agent: &Agent, n: usize, seed: u64) -> EpisodeBatch {
    let p = config().variants(true, false)[0].params;
    let mut b = EpisodeBatch::default();
    b.reset((0..n).map(|i| (p, derive(seed, Purpose::Train, 0, i as u64))))
        .unwrap();
    b.collect_probes(agent, ProbePolicy::Random, &mut agent.new_cache());
    b
}

#[test]
fn training_samples_z_per_episode_and_evaluation_uses_the_mean() {
    let agent = Agent::new(&config(), 0);
    let mut cache = agent.new_cache();
    let mut b = probed(&agent, 5, 1);
    b.encode(&agent, &mut cache);
    assert!(b.noise().is_none(), "evaluation draws no noise");
    let mean = b.z.clone();
    b.encode_sampled(&agent, &mut cache);
    let eps = b.noise().expect("training samples").clone();
    assert_eq!((eps.rows(), eps.cols()), (5, 3));
    assert_ne!(b.z, mean, "a sample is not the mean");
    // Each episode's ε comes from its own generator: the same in a batch of two.
    let mut two = probed(&agent, 2, 1);
    two.encode_sampled(&agent, &mut cache);
    assert_eq!(two.noise().unwrap().as_slice(), &eps.as_slice()[..6]);
    assert_eq!(two.z.as_slice(), &b.z.as_slice()[..6]);
    // The episodes then run on: the draw happens once, between probe and episode.
    b.run(&agent, &mut cache, ActionMode::Sample, true);
    two.run(&agent, &mut cache, ActionMode::Sample, true);
    assert_eq!(&b.returns[..2], &two.returns[..]);
}

#[test]
fn pearl_training_is_reproducible_and_resumes_bit_identically() {
    let cfg = config();
    let mut whole = Trainer::new(cfg.clone(), 3);
    for _ in 0..10 {
        whole.update().unwrap();
    }
    let mut again = Trainer::new(cfg.clone(), 3);
    for _ in 0..10 {
        again.update().unwrap();
    }
    assert_eq!(
        bits(whole.agent.flat_params()),
        bits(again.agent.flat_params())
    );
    let mut first = Trainer::new(cfg.clone(), 3);
    for _ in 0..4 {
        first.update().unwrap();
    }
    let json = serde_json::to_string(&Checkpoint::of(&first, None)).unwrap();
    let mut resumed = Checkpoint::from_json(&json).unwrap().trainer().unwrap();
    for _ in 0..6 {
        resumed.update().unwrap();
    }
    assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));
    let names: Vec<_> = whole.agent.networks().iter().map(|(n, _)| *n).collect();
    assert_eq!(names[0], "encoder-factors");
    let mut other = Trainer::new(cfg, 4);
    for _ in 0..10 {
        other.update().unwrap();
    }
    assert_ne!(whole.agent.flat_params(), other.agent.flat_params());
}
