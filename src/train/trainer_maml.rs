//! Training `agent.method = "maml"` end to end: the meta-update itself is
//! [`crate::algo::maml::Maml::meta_update`], called through [`crate::algo::Algorithm::update`]
//! like every algorithm's.

#[cfg(test)]
mod tests {
    use crate::agent::ActionMode;
    use crate::config::{Config, ProbePolicy};
    use crate::eval::{evaluate, ContextMode, EvalSettings};
    use crate::nn::Params;
    use crate::run::Checkpoint;
    use crate::train::Trainer;

    /// The case study's variants, MAML with a small policy and a strong inner loop.
    fn maml_config(max_episodes: usize) -> Config {
        Config::load_with(
            std::path::Path::new("configs/light-medium-heavy.json"),
            &[
                "agent.method=maml".into(),
                "agent.policy_hidden=[16]".into(),
                "train.inner_steps=3".into(),
                "train.inner_lr=0.3".into(),
                format!("train.max_episodes={max_episodes}"),
            ],
        )
        .unwrap()
    }

    fn settings() -> EvalSettings {
        EvalSettings {
            trials: 20,
            seed: 0,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
            shots: 1,
            reencode_every: 0,
            stop: None,
        }
    }

    /// A meta-update counts what it collected: per task `K·E` inner episodes and the outer
    /// batch's `B / n`, each an episode of at least one step after its probe and at most
    /// `max_steps` (every count summed, not multiplied or subtracted).
    #[test]
    fn a_meta_update_counts_its_episodes_and_steps() {
        let mut c = maml_config(10_000);
        c.train.inner_episodes = 2;
        c.validate().unwrap();
        let (nv, k, e) = (c.train_variants.len(), c.train.inner_steps, 2);
        let outer = c.train.episodes_per_update / nv;
        let mut t = Trainer::new(c.clone(), 0);
        let record = t.update().unwrap();
        let episodes = nv * (k * e + outer);
        assert_eq!(record.episodes, episodes);
        let probe = c.agent.probe_steps;
        let (least, most) = (episodes * (probe + 1), episodes * (probe + 200));
        assert!(
            (least..=most).contains(&record.env_steps),
            "{} env steps for {episodes} episodes",
            record.env_steps
        );
    }

    /// The outer step is applied to θ, not to the last task's adapted θ′: with a zero outer
    /// learning rate a meta-update leaves the meta-parameters exactly as they were, although
    /// every task's inner loop moved them.
    #[test]
    fn the_meta_step_starts_from_the_meta_parameters() {
        let mut config = maml_config(10_000);
        config.train.learning_rate = 0.0;
        let mut t = Trainer::new(config, 1);
        let before = t.agent.flat_params();
        t.update().unwrap();
        assert_eq!(t.agent.flat_params(), before);
        assert!(t.episodes() > 0);
    }

    /// Meta-parameters, Adam and the training stream checkpoint and resume bit-identically
    /// (early-stopping evaluations, which adapt copies, included).
    #[test]
    fn maml_resumes_bit_identically() {
        let mut config = maml_config(10_000);
        config.train.eval_gate = 5.0; // let early-stopping evaluations (with adaptation) run
        let mut whole = Trainer::new(config.clone(), 3);
        for _ in 0..6 {
            whole.update().unwrap();
        }
        let mut first = Trainer::new(config, 3);
        for _ in 0..2 {
            first.update().unwrap();
        }
        let json = serde_json::to_string(&Checkpoint::of(&first, None)).unwrap();
        let mut resumed = Checkpoint::from_json(&json).unwrap().trainer().unwrap();
        for _ in 0..4 {
            resumed.update().unwrap();
        }
        assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));
        assert!(whole.state().evals > 0, "early-stopping evaluations ran");
        // Per update: 3 tasks × (3 inner steps × 4 episodes + 2 outer episodes).
        assert_eq!(whole.episodes(), 6 * 3 * (3 * 4 + 2));
    }

    /// End to end with a fixed seed: 36 episodes of meta-training, then on every training
    /// variant the adapted policy (3 SGD steps on 4 episodes each) is evaluated beside the
    /// same meta-parameters unadapted (K = 0), on the same trials: the adaptation changes the
    /// returns, evaluating leaves the meta-parameters as they were and gives the same numbers
    /// twice. Whether adapting *helps* after so little meta-training is not a property of the
    /// code: over seeds 0–7 × 3 variants it did not (mean 60.8 adapted vs 81.0 unadapted; with
    /// the earlier shared init stream 63.0 vs 53.5). The inner step's sign is checked on a
    /// fixed batch in `algo::maml` (`one_inner_step_is_sgd_on_the_reinforce_gradient`).
    #[test]
    fn adaptation_changes_the_returns_and_does_not_leak() {
        let mut t = Trainer::new(maml_config(36), 0);
        t.run(&mut |_, _| Ok(())).unwrap();
        let before = t.agent.flat_params();
        let vs = t.variants().to_vec();
        let modes = [ContextMode::Learned, ContextMode::Zero];
        let results = evaluate(&t.agent, &vs, &[], &modes, &settings()).unwrap();
        assert_eq!(t.agent.flat_params(), before, "evaluation leaves θ alone");
        let again = evaluate(&t.agent, &vs, &[], &modes, &settings()).unwrap();
        assert_eq!(results, again, "no adaptation carries over");
        for pair in results.chunks(2) {
            let (adapted, unadapted) = (&pair[0], &pair[1]);
            assert_eq!(adapted.context, "adapted");
            assert_eq!(unadapted.context, crate::eval::NO_ADAPTATION);
            let b = adapted.adaptation.unwrap();
            assert_eq!((b.episodes, b.gradient_steps), (12, 3));
            assert!(
                adapted.mean != unadapted.mean,
                "{}: adapted {} vs unadapted {}",
                adapted.variant,
                adapted.mean,
                unadapted.mean
            );
        }
    }
}
