//! Tests of `trainer.rs` (a child module: they see its private state).

use super::*;
use crate::run::Checkpoint;

/// Two variants, tiny networks, probes of 3 steps.
pub(crate) fn small_config() -> Config {
    let mut c = Config::from_json(
        r#"{"train_variants": [
            {"name": "light", "params": {"masspole": 0.05, "length": 0.4}},
            {"name": "heavy", "params": {"masspole": 0.2, "length": 0.6}}],
          "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                    "policy_hidden": [6, 4], "encoder_head_init": 1.0},
          "train": {"episodes_per_update": 4, "policy_head_init": 1.0}}"#,
    )
    .unwrap();
    c.validate().unwrap();
    c.name = "test".into();
    c
}

#[test]
fn batches_are_balanced_and_z_is_constant_within_an_episode() {
    let mut t = Trainer::new(small_config(), 5);
    for _ in 0..3 {
        t.update().unwrap();
        let light = t
            .batch
            .envs
            .iter()
            .filter(|e| e.params().cartpole().masspole == 0.05)
            .count();
        assert_eq!((light, t.batch.len() - light), (2, 2));
        let s = &t.batch.buffer;
        for r in 0..s.len() {
            let z_row = &s.inputs.row(r)[crate::agent::OBS_DIM..];
            assert_eq!(z_row, t.batch.z.row(s.episode[r]), "row {r}");
        }
        // Every episode's timesteps run 0, 1, 2, ... in order, and only its last row ends it.
        for e in 0..t.batch.len() {
            let rows = s.episode_rows(e);
            let ts: Vec<usize> = rows.iter().map(|&r| s.timestep[r]).collect();
            assert_eq!(ts, (0..t.batch.lengths[e]).collect::<Vec<_>>());
            let (last, rest) = rows.split_last().unwrap();
            assert!(s.terminated[*last] || s.truncated[*last]);
            assert!(rest.iter().all(|&r| !s.terminated[r] && !s.truncated[r]));
            assert!(rows.iter().all(|&r| s.log_probs[r] < 0.0));
        }
    }
    // Env steps count probes: 3 probe steps per episode.
    let probe_steps = t.episodes() * 3;
    let rollout_steps: usize = t.env_steps() - probe_steps;
    assert!(rollout_steps >= t.episodes());
}

/// The agent's only view of a variant is the probe features: the same features give the
/// same context whatever variant the episode runs in.
#[test]
fn context_depends_only_on_probe_features() {
    let config = small_config();
    let t = Trainer::new(config.clone(), 1);
    let vs = config.variants(true, false);
    let mut cache = t.agent.new_cache();
    let mut a = EpisodeBatch::default();
    let mut b = EpisodeBatch::default();
    a.reset([(vs[0].params, rng::derive(1, Purpose::Eval, 0, 0))])
        .unwrap();
    b.reset([(vs[1].params, rng::derive(1, Purpose::Eval, 0, 0))])
        .unwrap();
    a.collect_probes(&t.agent, config.agent.probe_policy, &mut cache);
    b.collect_probes(&t.agent, config.agent.probe_policy, &mut cache);
    a.encode(&t.agent, &mut cache);
    b.encode(&t.agent, &mut cache);
    assert_ne!(a.z, b.z, "different dynamics, different probes");
    b.features = a.features.clone();
    b.encode(&t.agent, &mut cache);
    assert_eq!(a.z, b.z);
}

/// A run checkpointed after 5 updates (through JSON: networks, RNG and Adam state) and
/// resumed ends bit-identical to an uninterrupted one.
#[test]
fn resumed_run_is_bit_identical_to_uninterrupted() {
    let mut config = small_config();
    config.train.eval_gate = 5.0; // let early-stopping evaluations run too
    config.train.aux_weight = 0.5;
    let mut whole = Trainer::new(config.clone(), 21);
    for _ in 0..12 {
        whole.update().unwrap();
    }
    let mut first = Trainer::new(config.clone(), 21);
    for _ in 0..5 {
        first.update().unwrap();
    }
    let json = serde_json::to_string(&Checkpoint::of(&first, None)).unwrap();
    drop(first);
    let ck = Checkpoint::from_json(&json).unwrap();
    let mut resumed = ck.trainer().unwrap();
    for _ in 0..7 {
        resumed.update().unwrap();
    }
    let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect::<Vec<_>>();
    assert_eq!(
        bits(whole.agent.flat_params()),
        bits(resumed.agent.flat_params())
    );
    assert_eq!(
        Checkpoint::of(&whole, None),
        Checkpoint::of(&resumed, None),
        "networks (aux head included) and state"
    );
    assert!(
        whole.state().evals > 0,
        "the test should cover early-stopping evaluations"
    );
}

/// A small FLAP config: two variants, each with its own output layer of (4 + 1) x 2.
fn flap_config() -> Config {
    use crate::config::{Conditioning, EncoderKind, Method};
    let mut config = small_config();
    config.agent.method = Method::Flap;
    config.agent.conditioning = Conditioning::Head;
    config.agent.latent_dim = 10;
    config.agent.encoder = EncoderKind::Set;
    config.validate().unwrap();
    config
}

/// FLAP's adapter step: its loss is ½‖adapter(probe_e) − heads[variant of e]‖² averaged over
/// the batch (recomputed here from each variant's own layer), its gradient against central
/// differences in every adapter parameter; a run's episodes act with their variant's layer.
#[test]
fn flap_adapter_regresses_each_episodes_own_variants_layer() {
    let mut t = Trainer::new(flap_config(), 3);
    let start = t.agent.flap().unwrap().clone();
    t.update().unwrap();
    for (e, &v) in t.episode_variant.iter().enumerate() {
        assert_eq!(
            t.batch.z.row(e),
            start.head(v),
            "episode {e} acts with its variant's layer"
        );
    }
    let flap = t.agent.flap().unwrap().clone();
    for v in 0..2 {
        assert_ne!(
            flap.head(v),
            start.head(v),
            "variant {v}'s layer is trained"
        );
    }
    let features = t.batch.features.clone();
    let variant = t.episode_variant.clone();
    let value = |f: &crate::agent::FlapNets| {
        let mut cache = crate::agent::EncoderCache::default();
        let z = f.adapter.forward(&features, None, &mut cache).clone();
        let mut loss = 0.0;
        for (e, &v) in variant.iter().enumerate() {
            for (p, h) in z.row(e).iter().zip(f.head(v)) {
                loss += 0.5 * (p - h) * (p - h) / variant.len() as f64;
            }
        }
        loss
    };
    let mut f = flap.clone();
    f.adapter.zero_grad();
    let (mut cache, mut dz) = (Default::default(), Mat::default());
    let loss = f.adapter_loss_and_backward(&features, &variant, &mut cache, &mut dz);
    assert!(
        (loss - value(&flap)).abs() < 1e-12,
        "{loss} vs {}",
        value(&flap)
    );
    let mut x = f.adapter.flat_params();
    let num = crate::nn::gradcheck::numeric_grad(&mut x, 1e-6, |p| {
        let mut g = flap.clone();
        g.adapter.set_flat_params(p).unwrap();
        value(&g)
    });
    crate::nn::gradcheck::assert_grad_close("adapter", &f.adapter.flat_grads(), &num, 1e-6);
    // Every update steps the adapter with its own optimizer.
    t.update().unwrap();
    let after = t.agent.flap().unwrap();
    assert_ne!(after.adapter.flat_params(), flap.adapter.flat_params());
    assert_eq!(t.state.adapter_adam.as_ref().unwrap().t, 2);
}

/// FLAP resumes bit-identically: the adapter's optimizer and the variants' layers span the
/// checkpoint.
#[test]
fn flap_resumes_bit_identically() {
    let mut config = flap_config();
    config.train.eval_gate = 5.0;
    let (whole, resumed) = whole_and_resumed(config, 9);
    assert!(whole.state().adapter_adam.is_some());
    let names: Vec<&str> = whole.networks().iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        ["encoder-phi", "encoder-rho", "policy", "flap-heads"]
    );
    assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));
}

/// `config` trained for 12 updates in one go, and for 5, checkpointed, reloaded, then 7 more.
fn whole_and_resumed(config: Config, seed: u64) -> (Trainer, Trainer) {
    let mut whole = Trainer::new(config.clone(), seed);
    for _ in 0..12 {
        whole.update().unwrap();
    }
    let mut first = Trainer::new(config, seed);
    for _ in 0..5 {
        first.update().unwrap();
    }
    let json = serde_json::to_string(&Checkpoint::of(&first, None)).unwrap();
    let mut resumed = Checkpoint::from_json(&json).unwrap().trainer().unwrap();
    for _ in 0..7 {
        resumed.update().unwrap();
    }
    (whole, resumed)
}

/// The same with everything `reversed.json` uses: set encoder, signed probe, tanh z, FiLM of
/// the output, per-variant advantages, decoder, regression, and the context warm-up (its
/// own Adam) spanning the checkpoint; and with the GRU encoder instead.
#[test]
fn resume_is_bit_identical_with_the_reversed_settings() {
    use crate::config::EncoderKind;
    for encoder in [EncoderKind::Set, EncoderKind::Gru] {
        resume_with_the_reversed_settings(encoder);
    }
}

fn resume_with_the_reversed_settings(encoder: crate::config::EncoderKind) {
    use crate::config::{Conditioning, Squash};
    let mut config = small_config();
    config.train.eval_gate = 5.0;
    config.agent.encoder = encoder;
    config.agent.probe_features = crate::data::ProbeLayout::Signed;
    config.agent.z_squash = Squash::Tanh;
    config.agent.conditioning = Conditioning::FilmOutput;
    config.agent.film_gain = 7.0;
    config.train.normalize_per_variant = true;
    config.train.equal_variant_weight = true;
    config.train.decoder_weight = 1.0;
    config.train.aux_weight = 0.3;
    config.train.context_warmup_updates = 8;
    config.train.context_warmup_steps = 3;
    config.validate().unwrap();
    let (whole, resumed) = whole_and_resumed(config, 9);
    assert!(whole.state().warmup_adam.is_some());
    assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));
}

/// Domain randomisation: every episode of a ranged variant draws its own parameters, and
/// the hidden-parameter targets are the drawn values, standardised.
#[test]
fn ranged_variants_draw_per_episode_and_targets_follow() {
    let mut config = Config::from_json(
        r#"{"train_variants": [
            {"name": "n", "params": {"masspole": {"log_uniform": [0.05, 0.3]}}},
            {"name": "r", "params": {"masspole": {"log_uniform": [0.05, 0.3]},
                                     "force_mag": {"uniform": [-12, -8]}}}],
          "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                    "policy_hidden": [6]},
          "train": {"episodes_per_update": 4, "aux_weight": 0.5}}"#,
    )
    .unwrap();
    config.validate().unwrap();
    config.name = "ranged".into();
    let mut t = Trainer::new(config, 6);
    t.update().unwrap();
    let masses: Vec<f64> = t
        .batch
        .envs
        .iter()
        .map(|e| e.params().cartpole().masspole)
        .collect();
    assert!(masses.iter().all(|m| (0.05..=0.3).contains(m)));
    assert_ne!(
        masses[0], masses[2],
        "two episodes of one variant draw apart"
    );
    assert!(t.batch.envs[1].params().cartpole().force_mag < 0.0);
    let specs = t
        .hidden_params
        .specs
        .iter()
        .map(|s| s.name())
        .collect::<Vec<_>>();
    assert_eq!(specs, ["masspole", "force_mag"]);
    for (e, env) in t.batch.envs.iter().enumerate() {
        let mut want = vec![0.0; 2];
        t.hidden_params.write(&env.params(), &mut want);
        assert_eq!(t.hidden.row(e), &want[..], "episode {e}");
    }
    t.update().unwrap();
    assert_ne!(
        t.batch.envs[0].params().cartpole().masspole,
        masses[0],
        "fresh draws each batch"
    );
}

/// The context-free baseline has no encoder: z is 0 in every episode, its checkpoint holds the
/// policy alone, and the policy still learns from the states.
#[test]
fn context_free_baseline_has_zero_context_and_no_encoder() {
    let mut config = small_config();
    config.agent.context = crate::config::ContextKind::None;
    let mut t = Trainer::new(config, 4);
    assert!(t.agent.encoder().is_none());
    let names: Vec<&str> = t.networks().iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["policy"]);
    let policy_before = t.agent.policy().flat_params();
    for _ in 0..3 {
        t.update().unwrap();
        assert!(t.batch.z.as_slice().iter().all(|&z| z == 0.0));
    }
    assert_ne!(t.agent.policy().flat_params(), policy_before);
    assert!(t.batch.buffer.inputs.as_slice().iter().any(|&x| x != 0.0));
}

#[test]
fn a_nan_parameter_stops_training_naming_the_update() {
    let mut t = Trainer::new(small_config(), 2);
    for _ in 0..3 {
        t.update().unwrap();
    }
    t.agent.policy_mut().net.layers[0].w.as_mut_slice()[0] = f64::NAN;
    let err = t.update().unwrap_err().to_string();
    assert!(
        err.contains("diverged") && err.contains("update 4"),
        "{err}"
    );
}

#[test]
fn same_seed_same_parameters_different_seed_different() {
    let run = |seed| {
        let mut t = Trainer::new(small_config(), seed);
        for _ in 0..4 {
            t.update().unwrap();
        }
        t.agent.flat_params()
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11), run(12));
}

/// A learned probe policy: its network is trained (its parameters move under the probe's
/// REINFORCE term and stay put with `probe_weight` 0), it is a named network of the
/// checkpoint, and a resumed run ends bit-identical to an uninterrupted one (its Adam moments
/// are in the optimizer's state).
#[test]
fn learned_probe_policy_trains_checkpoints_and_resumes_bit_identically() {
    use crate::config::ProbePolicy;
    let mut config = small_config();
    config.train.eval_gate = 5.0;
    config.agent.probe_policy = ProbePolicy::Learned;
    config.agent.probe_hidden = Some(vec![4]);
    config.train.probe_entropy = 0.01;
    config.validate().unwrap();
    let probe_params = |t: &Trainer| t.agent.probe_net().unwrap().flat_params();
    let start = probe_params(&Trainer::new(config.clone(), 4));
    let (whole, resumed) = whole_and_resumed(config.clone(), 4);
    assert_ne!(
        probe_params(&whole),
        start,
        "the probe network did not learn"
    );
    assert!(whole.networks().iter().any(|(n, _)| *n == "probe-policy"));
    assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));

    // With no weight on its term (and no entropy bonus) the probe network gets no gradient.
    config.train.probe_weight = 0.0;
    config.train.probe_entropy = 0.0;
    let mut frozen = Trainer::new(config, 4);
    for _ in 0..5 {
        frozen.update().unwrap();
    }
    assert_eq!(probe_params(&frozen), start);
}

/// A checkpoint of a learned probe policy without its `probe-policy` network is refused,
/// naming it; other probe policies have no such network (their checkpoints are unchanged).
#[test]
fn a_learned_probe_checkpoint_needs_its_network() {
    use crate::config::ProbePolicy;
    let mut config = small_config();
    let plain = Trainer::new(config.clone(), 2);
    assert!(plain.networks().iter().all(|(n, _)| *n != "probe-policy"));
    assert!(plain.agent.probe_net().is_none());
    config.agent.probe_policy = ProbePolicy::Learned;
    let t = Trainer::new(config, 2);
    let mut ck = Checkpoint::of(&t, None);
    ck.networks.retain(|n| n.name != "probe-policy");
    ck.state = None;
    let err = Checkpoint::from_json(&serde_json::to_string(&ck).unwrap()).unwrap_err();
    assert!(err.contains("probe-policy"), "{err}");
}

/// Each network starts from a stream of its own: a context-free run's policy — at
/// initialisation and after training — is the same bits whatever the encoder settings say
/// (an encoder it never uses), and a learned run's policy starts from the same draws too.
#[test]
fn a_context_free_policy_does_not_depend_on_the_encoder_settings() {
    use crate::config::{ContextKind, EncoderKind};
    let policies = |context: ContextKind, updates: usize| {
        let mut out = Vec::new();
        for (encoder, hidden) in [
            (EncoderKind::Flat, vec![5]),
            (EncoderKind::Set, vec![7, 3]),
            (EncoderKind::Gru, vec![4]),
            (EncoderKind::Pearl, vec![6]),
        ] {
            let mut c = small_config();
            c.agent.context = context;
            c.agent.encoder = encoder;
            c.agent.encoder_hidden = hidden;
            c.validate().unwrap();
            let mut t = Trainer::new(c, 3);
            for _ in 0..updates {
                t.update().unwrap();
            }
            out.push(t.agent.policy().flat_params());
        }
        out
    };
    let trained = policies(ContextKind::None, 4);
    let same: Vec<bool> = trained.iter().map(|p| *p == trained[0]).collect();
    assert!(
        same.iter().all(|&s| s),
        "none, trained: the same as flat's {same:?}"
    );
    let init = policies(ContextKind::Learned, 0);
    assert!(init.windows(2).all(|w| w[0] == w[1]), "learned, at init");
    assert_ne!(trained[0], init[0], "training moved the policy");
}

/// The context warm-up takes its extra objective-only steps: with it, the encoder ends the
/// first update elsewhere than without it, and the policy exactly where it would (the warm-up
/// neither steps the policy nor draws from the training stream).
#[test]
fn the_warm_up_moves_the_encoder_and_not_the_policy() {
    let run = |steps: usize| {
        let mut c = small_config();
        c.train.aux_weight = 1.0;
        c.train.context_warmup_updates = 1;
        c.train.context_warmup_steps = steps;
        let mut t = Trainer::new(c, 4);
        t.update().unwrap();
        let encoder = t.agent.encoder().unwrap().flat_params();
        (encoder, t.agent.policy().flat_params(), t.state.rng.clone())
    };
    let (enc_off, policy_off, rng_off) = run(0);
    let (enc_on, policy_on, rng_on) = run(3);
    assert_ne!(enc_on, enc_off, "the warm-up moved the encoder");
    assert_eq!(policy_on, policy_off);
    assert_eq!(rng_on, rng_off);
}

/// What train.csv reports per update, for every algorithm: the policy's mean entropy per step
/// (in (0, ln 2] for CartPole's two actions), the mean gradient norm (> 0) and a finite loss
/// — means over the update's steps (SAC's gradient steps, PPO's minibatches, MAML's tasks),
/// not sums or differences of them.
#[test]
fn every_algorithm_reports_a_mean_entropy_and_gradient_norm() {
    for (name, set) in [
        ("reinforce", r#"{}"#),
        ("ppo", r#"{"algorithm": "ppo"}"#),
        (
            "sac",
            r#"{"algorithm": "sac", "sac": {"learning_starts": 20, "batch_size": 8, "replay_size": 1000}}"#,
        ),
        ("maml", r#"{"inner_steps": 1, "inner_episodes": 2}"#),
    ] {
        let agent = if name == "maml" {
            r#"{"method": "maml", "policy_hidden": [6]}"#
        } else {
            r#"{"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5], "policy_hidden": [6]}"#
        };
        let c = Config::from_json(&format!(
            r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"masspole": 0.3}}}}],
                "agent": {agent}, "train": {set}}}"#
        ))
        .unwrap();
        c.validate().unwrap();
        let mut t = Trainer::new(c, 1);
        for _ in 0..4 {
            let r = t.update().unwrap();
            if name == "sac" && r.grad_norm == 0.0 {
                continue; // before learning_starts: no gradient step yet
            }
            let ln2 = std::f64::consts::LN_2;
            assert!(r.entropy > 0.0 && r.entropy <= ln2 + 1e-12, "{name}: {r:?}");
            assert!(
                r.grad_norm > 0.0 && r.grad_norm.is_finite(),
                "{name}: {r:?}"
            );
            assert!(r.loss.is_finite(), "{name}: {r:?}");
        }
        assert!(
            t.state.history.iter().any(|r| r.grad_norm > 0.0),
            "{name}: stepped"
        );
    }
}

/// A checkpoint's optimiser moments fit only with one `m` and one `v` entry per parameter,
/// either of them short refused, and one side absent is named (each side's check removed by
/// hand once: its case fails).
#[test]
fn resumed_moments_must_fit_the_parameters() {
    let adam = |m: usize, v: usize| {
        let mut a = Adam::new(1e-3, 4);
        a.m.truncate(m);
        a.v.truncate(v);
        a
    };
    let want = adam(4, 4);
    assert!(moments_fit("state.x", Some(&want), Some(&adam(4, 4)), "x").is_ok());
    assert!(moments_fit("state.x", None, None, "x").is_ok());
    for (have, says) in [
        (adam(3, 4), "3 and 4 moment entries for 4 parameters"),
        (adam(4, 3), "4 and 3 moment entries for 4 parameters"),
    ] {
        let err = moments_fit("state.x", Some(&want), Some(&have), "x").unwrap_err();
        assert_eq!(err, format!("state.x: {says}"));
    }
    let err = moments_fit("state.v", Some(&want), None, "PPO value head").unwrap_err();
    assert_eq!(err, "state.v: missing, but the config has a PPO value head");
    let err = moments_fit("state.v", None, Some(&want), "PPO value head").unwrap_err();
    assert_eq!(
        err,
        "state.v: present, but the config has no PPO value head"
    );
}

/// A context-free run trains the same bytes whatever its context objectives' settings: its
/// `z` is 0, so they are not built (built, their gradients shared the agent's clip and moved
/// the baseline). Under REINFORCE and PPO, every objective and the warm-up on.
#[test]
fn a_context_free_run_does_not_move_with_the_context_objectives() {
    for algorithm in [AlgorithmKind::Reinforce, AlgorithmKind::Ppo] {
        let run = |objectives: bool| {
            let mut c = small_config();
            c.agent.context = crate::config::ContextKind::None;
            c.train.algorithm = algorithm;
            c.train.grad_clip = 0.05; // every update clipped: a shared norm would show
            if objectives {
                c.train.aux_weight = 2.0;
                c.train.decoder_weight = 3.0;
                c.train.reward_decoder_weight = 4.0;
                c.train.context_warmup_updates = 2;
                c.train.context_warmup_steps = 3;
            }
            c.validate().unwrap();
            let mut t = Trainer::new(c, 7);
            for _ in 0..3 {
                t.update().unwrap();
            }
            assert!(t.state().warmup_adam.is_none(), "no warm-up state to store");
            t.agent.flat_params()
        };
        assert_eq!(run(false), run(true), "{algorithm:?}");
    }
}
