use super::*;
use crate::config::Config;
use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
use crate::nn::Params;
use crate::train::trainer::tests::small_config;
use crate::train::Trainer;

/// The loss of `agent` and `objectives` on a fixed batch, gradients discarded.
fn loss_of(
    agent: &mut Agent,
    objectives: &mut [Box<dyn ContextObjective>],
    buffer: &Buffer,
    batch: &PgBatch,
) -> f64 {
    let mut ws = LossWorkspace::default();
    loss_and_backward(agent, &mut buffer.clone(), batch, objectives, &mut ws).loss
}

/// The full loss of `config` — policy term, entropy bonus, every context objective —
/// against central differences, w.r.t. every parameter of the agent and the objectives.
fn check_full_loss(config: Config, entropy_coef: f64) {
    let mut t = Trainer::new(config, 3);
    t.update().unwrap(); // a real batch
    let features = t.batch.features.clone();
    let buffer = t.batch.buffer.clone();
    let n = buffer.len();
    assert!(n > 10);
    let weights: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.5)
        .collect();
    let info = t.episode_info();
    let probes = t.batch.probe_features.clone();
    assert_eq!(
        t.batch.noise().is_some(),
        t.agent.is_probabilistic(),
        "a sampled z exactly for a probabilistic encoder"
    );
    let batch = PgBatch {
        features: &features,
        probes: &probes,
        noise: t.batch.noise(),
        weights: &weights,
        entropy_coef,
        pg_to_encoder: true,
        probe_weight: 0.8,
        probe_entropy: 0.1,
        episodes: &info,
    };
    let mut agent = t.agent.clone();
    let mut objectives: Vec<Box<dyn ContextObjective>> = t.objectives().to_vec();
    if agent.is_probabilistic() {
        assert!(objectives.iter().any(|o| o.name() == "posterior-kl"));
    }
    agent.zero_grad();
    objectives.iter_mut().for_each(|o| o.zero_grad());
    let mut ws = LossWorkspace::default();
    loss_and_backward(
        &mut agent,
        &mut buffer.clone(),
        &batch,
        &mut objectives,
        &mut ws,
    );
    let enc_grad = agent.encoder().unwrap().flat_grads();
    if let Some(flap) = agent.flap() {
        // FLAP: the policy gradient trains the variants' layers; the adapter has its own loss.
        assert!(
            enc_grad.iter().all(|&g| g == 0.0),
            "the adapter got a policy gradient"
        );
        let heads = flap.heads.flat_grads();
        for v in 0..flap.variants() {
            let w = flap.width();
            assert!(
                heads[v * w..(v + 1) * w].iter().any(|g| g.abs() > 1e-6),
                "no gradient reached variant {v}'s layer"
            );
        }
    } else {
        assert!(
            enc_grad.iter().any(|g| g.abs() > 1e-6),
            "no gradient reached the encoder"
        );
    }
    if let Some(probe) = agent.probe_net() {
        assert!(
            probe.flat_grads().iter().any(|g| g.abs() > 1e-6),
            "no gradient reached the probe network"
        );
    }
    let mut p = agent.flat_params();
    let (mut a2, mut o2) = (agent.clone(), objectives.clone());
    let num = numeric_grad(&mut p, 1e-5, |p| {
        a2.set_flat_params(p).unwrap();
        loss_of(&mut a2, &mut o2, &buffer, &batch)
    });
    assert_grad_close("agent params", &agent.flat_grads(), &num, 1e-6);
    for i in 0..objectives.len() {
        let mut p = objectives[i].flat_params();
        let (mut a2, mut o2) = (agent.clone(), objectives.clone());
        let num = numeric_grad(&mut p, 1e-5, |p| {
            o2[i].set_flat_params(p).unwrap();
            loss_of(&mut a2, &mut o2, &buffer, &batch)
        });
        let name = objectives[i].name();
        assert_grad_close(name, &objectives[i].flat_grads(), &num, 1e-6);
    }
}

/// The policy gradient reaches the encoder, with the entropy bonus and the hidden-parameter
/// regression head in the loss.
#[test]
fn full_loss_gradcheck_through_policy_into_encoder() {
    let mut config = small_config();
    config.train.aux_weight = 0.7;
    check_full_loss(config, 0.05);
}

/// The same through every encoder, squash, probe layout, conditioning and context
/// objective (and the oracle's encoder): FiLM's generator, the decoder's and the
/// regression head's gradients included; PEARL with the rollout's ε and its KL.
#[test]
fn full_loss_gradcheck_every_encoder_conditioning_and_objective() {
    use crate::config::{Conditioning, ContextKind, EncoderKind, Squash};
    use crate::data::ProbeLayout;
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 13] = [
        ("flap: the body and each variant's layer", |c| {
            c.agent.method = crate::config::Method::Flap;
            c.agent.conditioning = Conditioning::Head;
            c.agent.latent_dim = 10;
            c.agent.encoder = EncoderKind::Set;
        }),
        (
            "head (z is the output layer: (4 + 1) x 2), set encoder",
            |c| {
                c.agent.conditioning = Conditioning::Head;
                c.agent.latent_dim = 10;
                c.agent.encoder = EncoderKind::Set;
            },
        ),
        (
            "learned probe policy (its REINFORCE term and entropy)",
            |c| {
                c.agent.probe_policy = crate::config::ProbePolicy::Learned;
                c.agent.probe_hidden = Some(vec![4, 3]);
            },
        ),
        (
            "learned probe policy, set encoder, film-output, decoder",
            |c| {
                c.agent.probe_policy = crate::config::ProbePolicy::Learned;
                c.agent.encoder = EncoderKind::Set;
                c.agent.conditioning = Conditioning::FilmOutput;
                c.train.decoder_weight = 0.5;
            },
        ),
        ("film", |c| c.agent.conditioning = Conditioning::Film),
        ("film-output, gain 7", |c| {
            c.agent.conditioning = Conditioning::FilmOutput;
            c.agent.film_gain = 7.0;
        }),
        ("set encoder, tanh z, signed probe", |c| {
            c.agent.encoder = EncoderKind::Set;
            c.agent.z_squash = Squash::Tanh;
            c.agent.probe_features = ProbeLayout::Signed;
        }),
        ("gru encoder, tanh z, signed probe, film-output", |c| {
            c.agent.encoder = EncoderKind::Gru;
            c.agent.z_squash = Squash::Tanh;
            c.agent.probe_features = ProbeLayout::Signed;
            c.agent.conditioning = Conditioning::FilmOutput;
            c.train.decoder_weight = 0.5;
        }),
        ("decoders and regression", |c| {
            c.train.decoder_weight = 0.8;
            c.train.reward_decoder_weight = 0.6;
            c.train.aux_weight = 0.3;
            c.train.decoder_hidden = vec![5];
        }),
        ("oracle, film", |c| {
            c.agent.context = ContextKind::Oracle;
            c.agent.conditioning = Conditioning::Film;
        }),
        ("pearl encoder (sampled z, KL), tanh z", |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.agent.z_squash = Squash::Tanh;
            c.train.kl_weight = 0.5;
        }),
        ("pearl with film-output, decoder and regression", |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.agent.probe_features = ProbeLayout::Signed;
            c.agent.conditioning = Conditioning::FilmOutput;
            c.agent.film_gain = 3.0;
            c.train.decoder_weight = 0.5;
            c.train.aux_weight = 0.5;
            c.train.kl_weight = 0.2;
        }),
        ("everything", |c| {
            c.agent.encoder = EncoderKind::Set;
            c.agent.z_squash = Squash::Tanh;
            c.agent.probe_features = ProbeLayout::Signed;
            c.agent.conditioning = Conditioning::FilmOutput;
            c.agent.film_gain = 3.0;
            c.train.decoder_weight = 0.5;
            c.train.aux_weight = 0.5;
        }),
    ];
    for (name, edit) in cases {
        let mut config = small_config();
        edit(&mut config);
        config.validate().unwrap();
        eprintln!("case: {name}");
        check_full_loss(config, 0.05);
    }
}

/// The Gaussian head (Pendulum's torque) through the whole loss into the encoder: the
/// means' and the log-std's gradients, the entropy bonus, every encoder, both FiLMs, the
/// oracle and the regression head.
#[test]
fn full_loss_gradcheck_gaussian_head_into_every_encoder() {
    use crate::config::{Conditioning, ContextKind, EncoderKind, Squash};
    use crate::data::ProbeLayout;
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 8] = [
        ("flat, regression", |c| c.train.aux_weight = 0.5),
        ("head (z is the mean's layer: 4 + 1)", |c| {
            c.agent.conditioning = Conditioning::Head;
            c.agent.latent_dim = 5;
        }),
        ("set encoder, tanh z, signed probe", |c| {
            c.agent.encoder = EncoderKind::Set;
            c.agent.z_squash = Squash::Tanh;
            c.agent.probe_features = ProbeLayout::Signed;
        }),
        ("gru encoder", |c| c.agent.encoder = EncoderKind::Gru),
        ("pearl encoder (sampled z, KL)", |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.train.kl_weight = 0.5;
        }),
        ("film", |c| c.agent.conditioning = Conditioning::Film),
        ("film-output, gain 3", |c| {
            c.agent.conditioning = Conditioning::FilmOutput;
            c.agent.film_gain = 3.0;
        }),
        ("oracle", |c| c.agent.context = ContextKind::Oracle),
    ];
    let pendulum = r#"{"env": {"kind": "pendulum", "max_steps": 12},
                    "train_variants": [
                      {"name": "light", "params": {"m": 0.4, "l": 0.5}},
                      {"name": "heavy", "params": {"m": {"uniform": [1.0, 1.5]}, "l": 1.2}}],
                    "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                              "policy_hidden": [6, 4], "encoder_head_init": 1.0},
                    "train": {"episodes_per_update": 4, "policy_head_init": 1.0},
                    "eval": {"threshold": -100}}"#;
    check_full_loss_cases(pendulum, &cases, |t| {
        assert!(t.agent.policy().log_std().is_some(), "a Gaussian head")
    });
}

/// The two-dimensional Gaussian head (the point robot's move) through the whole loss into
/// the set and PEARL encoders on the reward layout, the log-stds apart, and the reward decoder.
#[test]
fn full_loss_gradcheck_two_dimensional_gaussian_head() {
    use crate::config::EncoderKind;
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 4] = [
        ("flat, regression", |c| c.train.aux_weight = 0.5),
        ("set", |c| c.agent.encoder = EncoderKind::Set),
        ("pearl", |c| c.agent.encoder = EncoderKind::Pearl),
        ("set, reward decoder", |c| {
            c.agent.encoder = EncoderKind::Set;
            c.train.reward_decoder_weight = 0.7;
            c.train.decoder_hidden = vec![5];
        }),
    ];
    let robot = r#"{"env": {"kind": "point-robot", "reward": "dense", "max_steps": 12},
                    "train_variants": [
                      {"name": "east", "params": {"goal_angle": 0.3}},
                      {"name": "north", "params": {"goal_angle": 1.6}}],
                    "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                              "policy_hidden": [6, 4], "encoder_head_init": 1.0,
                              "probe_features": "plain-reward"},
                    "train": {"episodes_per_update": 4, "policy_head_init": 1.0},
                    "eval": {"threshold": -1}}"#;
    check_full_loss_cases(robot, &cases, |t| {
        assert_eq!(t.agent.policy().log_std().map(<[f64]>::len), Some(2))
    });
}

/// A named edit of a test config.
type Case = (&'static str, fn(&mut Config));

/// [`check_full_loss`] on the config `json` changed by each case's edit; `head` checks the
/// trainer's policy head is the one meant.
fn check_full_loss_cases(json: &str, cases: &[Case], head: fn(&Trainer)) {
    for (name, edit) in cases {
        let mut config = Config::from_json(json).unwrap();
        config.name = "test".into();
        edit(&mut config);
        config.validate().unwrap();
        eprintln!("case: {name}");
        head(&Trainer::new(config.clone(), 3));
        check_full_loss(config, 0.05);
    }
}

/// With the policy gradient stopped at z, the encoder learns from the context objectives
/// alone — its gradient is the one a zero-weight policy term gives — and the policy's
/// gradient is what it is without the stop.
#[test]
fn a_stopped_policy_gradient_leaves_the_encoder_to_the_objectives() {
    let mut config = small_config();
    config.train.decoder_weight = 0.8;
    let mut t = Trainer::new(config, 3);
    t.update().unwrap();
    let n = t.batch.buffer.len();
    let weights: Vec<f64> = (0..n).map(|i| (i % 5) as f64 / 5.0 - 0.4).collect();
    let zeros = vec![0.0; n];
    let info = t.episode_info();
    let grads = |w: &[f64], pg_to_encoder: bool| {
        let batch = PgBatch {
            features: &t.batch.features,
            probes: &t.batch.probe_features,
            noise: t.batch.noise(),
            weights: w,
            entropy_coef: 0.0,
            pg_to_encoder,
            probe_weight: 1.0,
            probe_entropy: 0.0,
            episodes: &info,
        };
        let mut agent = t.agent.clone();
        let mut objectives: Vec<Box<dyn ContextObjective>> = t.objectives().to_vec();
        agent.zero_grad();
        objectives.iter_mut().for_each(|o| o.zero_grad());
        let mut ws = LossWorkspace::default();
        let mut buffer = t.batch.buffer.clone();
        loss_and_backward(&mut agent, &mut buffer, &batch, &mut objectives, &mut ws);
        (
            agent.encoder().unwrap().flat_grads(),
            agent.policy().flat_grads(),
        )
    };
    let (enc_stopped, pol_stopped) = grads(&weights, false);
    let (enc_objectives_only, _) = grads(&zeros, true);
    let (enc_joint, pol_joint) = grads(&weights, true);
    assert_eq!(enc_stopped, enc_objectives_only);
    assert_ne!(
        enc_stopped, enc_joint,
        "the policy term must matter when not stopped"
    );
    assert_eq!(pol_stopped, pol_joint);
    assert!(enc_stopped.iter().any(|g| *g != 0.0));
}

/// With clipping off, an update's gradient is exactly that of
/// `−(1/B) Σ_t A_t log π(a_t|s_t, z)`, the advantages recomputed here from the batch by a
/// plain reference (returns-to-go, per-timestep mean baseline, batch normalisation).
/// Dropping the 1/B, the baseline or the normalisation changes it.
#[test]
fn update_gradient_is_the_batch_mean_policy_gradient() {
    let mut config = small_config();
    config.train.grad_clip = 1e300;
    let (b, gamma) = (config.train.episodes_per_update, config.train.gamma);
    let mut t = Trainer::new(config, 8);
    t.update().unwrap();
    let before = t.agent.clone();
    t.update().unwrap();
    let grads = t.agent.flat_grads();
    let steps = t.batch.buffer.clone();
    let n = steps.len();
    let rtg: Vec<f64> = (0..n)
        .map(|r| {
            let (e, ts) = (steps.episode[r], steps.timestep[r]);
            (r..n)
                .filter(|&k| steps.episode[k] == e)
                .map(|k| gamma.powi((steps.timestep[k] - ts) as i32) * steps.rewards[k])
                .sum()
        })
        .collect();
    let mut adv: Vec<f64> = (0..n)
        .map(|r| {
            let same: Vec<f64> = (0..n)
                .filter(|&k| steps.timestep[k] == steps.timestep[r])
                .map(|k| rtg[k])
                .collect();
            rtg[r] - same.iter().sum::<f64>() / same.len() as f64
        })
        .collect();
    let mean = adv.iter().sum::<f64>() / n as f64;
    let sd = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    adv.iter_mut()
        .for_each(|a| *a = (*a - mean) / (sd + 1e-8) / b as f64);
    let info = t.episode_info();
    let batch = PgBatch {
        features: &t.batch.features,
        probes: &t.batch.probe_features,
        noise: t.batch.noise(),
        weights: &adv,
        entropy_coef: 0.0,
        pg_to_encoder: true,
        probe_weight: 0.8,
        probe_entropy: 0.1,
        episodes: &info,
    };
    let mut agent = before;
    agent.zero_grad();
    let mut ws = LossWorkspace::default();
    loss_and_backward(&mut agent, &mut steps.clone(), &batch, &mut [], &mut ws);
    assert_grad_close("update gradient", &grads, &agent.flat_grads(), 1e-9);
    assert!(grads.iter().map(|g| g * g).sum::<f64>() > 1e-12);
}

/// The probe network's gradient in the full loss is exactly that of its own REINFORCE
/// loss with each episode weighted by `probe_weight ×` the weight of the episode's first
/// step (`A_{e,0}/B`): the weights of later steps do not reach it, and the sign is kept.
#[test]
fn the_probe_term_weights_each_episode_by_its_first_steps_advantage() {
    use crate::agent::ProbeCache;
    let mut config = small_config();
    config.agent.probe_policy = crate::config::ProbePolicy::Learned;
    let mut t = Trainer::new(config, 6);
    t.update().unwrap();
    let (buffer, b) = (t.batch.buffer.clone(), t.batch.len());
    let weights: Vec<f64> = (0..buffer.len())
        .map(|r| match buffer.timestep[r] {
            0 => (buffer.episode[r] as f64 - 1.5) * 0.4,
            _ => 9.0, // must not matter
        })
        .collect();
    let first: Vec<f64> = (0..b).map(|e| 0.7 * (e as f64 - 1.5) * 0.4).collect();
    let info = t.episode_info();
    let batch = PgBatch {
        features: &t.batch.features,
        probes: &t.batch.probe_features,
        noise: t.batch.noise(),
        weights: &weights,
        entropy_coef: 0.0,
        pg_to_encoder: true,
        probe_weight: 0.7,
        probe_entropy: 0.2,
        episodes: &info,
    };
    let mut agent = t.agent.clone();
    agent.zero_grad();
    let mut ws = LossWorkspace::default();
    loss_and_backward(&mut agent, &mut buffer.clone(), &batch, &mut [], &mut ws);
    let got = agent.probe_net().unwrap().flat_grads();
    let mut reference = t.agent.probe_net().unwrap().clone();
    reference.zero_grad();
    let probes = &t.batch.probe_features;
    reference.loss_and_backward(probes, &first, 0.2, &mut ProbeCache::default());
    assert_grad_close("probe-policy gradient", &got, &reference.flat_grads(), 1e-9);
    assert!(got.iter().any(|g| g.abs() > 1e-6));
}

/// A three-logit softmax (Acrobot's torques) through the whole loss into the encoder: the
/// concatenated and FiLM policies, `z` as the 3-wide output layer, the set encoder and the
/// oracle, with the entropy bonus and the regression head.
#[test]
fn full_loss_gradcheck_three_action_head_into_the_encoder() {
    use crate::config::{Conditioning, ContextKind, EncoderKind};
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 6] = [
        ("flat, regression, entropy", |c| {
            c.train.aux_weight = 0.5;
            c.train.entropy_coef = 0.05;
        }),
        ("set encoder", |c| c.agent.encoder = EncoderKind::Set),
        (
            "learned probe policy (three torques) and its entropy",
            |c| {
                c.agent.probe_policy = crate::config::ProbePolicy::Learned;
                c.agent.probe_hidden = Some(vec![4]);
                c.train.probe_entropy = 0.1;
            },
        ),
        ("film", |c| c.agent.conditioning = Conditioning::Film),
        ("head (z is the logits' layer: (4 + 1) × 3)", |c| {
            c.agent.conditioning = Conditioning::Head;
            c.agent.latent_dim = 15;
        }),
        ("oracle", |c| c.agent.context = ContextKind::Oracle),
    ];
    let acrobot = r#"{"env": {"kind": "acrobot", "max_steps": 12},
                    "train_variants": [
                      {"name": "light", "params": {"link_mass_2": 0.5}},
                      {"name": "heavy", "params": {"link_mass_2": {"uniform": [1.5, 2.0]},
                                                   "link_length_1": 1.3}}],
                    "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                              "policy_hidden": [6, 4], "encoder_head_init": 1.0},
                    "train": {"episodes_per_update": 4, "policy_head_init": 1.0},
                    "eval": {"threshold": -10}}"#;
    check_full_loss_cases(acrobot, &cases, |t| {
        assert_eq!(t.agent.policy().outputs(), 3, "three logits")
    });
}

/// The grid's five moves through the whole loss: a learned probe (its five-way softmax and
/// REINFORCE term) feeding the set encoder on the reward layout, and the concatenated policy.
#[test]
fn full_loss_gradcheck_grid_with_a_learned_probe() {
    use crate::config::EncoderKind;
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 2] = [
        ("learned probe, flat encoder", |_| {}),
        ("learned probe, set encoder, entropy", |c| {
            c.agent.encoder = EncoderKind::Set;
            c.train.probe_entropy = 0.2;
            c.train.entropy_coef = 0.05;
        }),
    ];
    let grid = r#"{"env": {"kind": "grid-navi", "max_steps": 6},
                 "train_variants": [
                   {"name": "a", "params": {"goal_x": 1, "goal_y": 0}},
                   {"name": "b", "params": {"goal_x": 0, "goal_y": 1}}],
                 "agent": {"probe_steps": 4, "latent_dim": 3, "encoder_hidden": [5],
                           "policy_hidden": [6, 4], "encoder_head_init": 1.0,
                           "probe_policy": "learned", "probe_hidden": [5],
                           "probe_features": "plain-reward"},
                 "train": {"episodes_per_update": 4, "policy_head_init": 1.0},
                 "eval": {"threshold": 1}}"#;
    check_full_loss_cases(grid, &cases, |t| {
        assert_eq!(t.agent.policy().outputs(), 5, "five logits");
        assert_eq!(
            t.agent.probe_net().unwrap().net.outputs(),
            5,
            "five probe logits"
        );
    });
}
