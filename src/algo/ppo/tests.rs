use super::*;
use crate::agent::OBS_DIM;
use crate::algo::{loss_and_backward, Algorithm, LossWorkspace, PgBatch};
use crate::config::{AlgorithmKind, Config};
use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
use crate::nn::{log_softmax, Params};
use crate::train::trainer::tests::small_config;
use crate::train::Trainer;

fn ppo_config() -> Config {
    let mut c = small_config();
    c.train.algorithm = AlgorithmKind::Ppo;
    c.train.value_hidden = vec![5];
    c.train.minibatches = 2;
    c.validate().unwrap();
    c
}

/// A named, validated config from `json`.
fn config_from(json: &str) -> Config {
    let mut config = Config::from_json(json).unwrap();
    config.name = "test".into();
    config.validate().unwrap();
    config
}

/// A small Pendulum config under PPO: the Gaussian head.
fn pendulum_ppo_config() -> Config {
    config_from(
        r#"{"env": {"kind": "pendulum", "max_steps": 12},
            "train_variants": [
              {"name": "light", "params": {"m": 0.4, "l": 0.5}},
              {"name": "heavy", "params": {"m": {"uniform": [1.0, 1.5]}, "l": 1.2}}],
            "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                      "policy_hidden": [6, 4], "encoder_head_init": 1.0},
            "train": {"episodes_per_update": 4, "policy_head_init": 1.0,
                      "algorithm": "ppo", "value_hidden": [5], "minibatches": 2},
            "eval": {"threshold": -100}}"#,
    )
}

/// A real batch with old log-probs moved off the current policy's so the ratios
/// `ρ = exp(offset)` are 1, e^{±0.1} (inside the clip of 0.2) or e^{±0.5} (outside, on
/// either side): far from the kinks at 1 ± ε, where the loss has no derivative.
fn batch_off_policy(t: &mut Trainer) -> (Buffer, Vec<f64>, Vec<f64>) {
    batch_with_ratios(t, &[0.0, 0.1, -0.1, 0.5, -0.5])
}

/// A real batch whose old log-probs are the current policy's minus `offsets` (cycled over
/// the rows), so row `r`'s ratio is `exp(offsets[r % len])`; with made-up advantages and
/// value targets.
fn batch_with_ratios(t: &mut Trainer, offsets: &[f64]) -> (Buffer, Vec<f64>, Vec<f64>) {
    t.update().unwrap();
    let mut buffer = t.batch.buffer.clone();
    let n = buffer.len();
    assert!(n > 10);
    // The current encoder's z (the update changed it since the rollout), as in the loss.
    let mut cache = t.agent.new_cache();
    let z = t
        .agent
        .encode(&t.batch.features, t.batch.noise(), &mut cache.encoder);
    let d = t.agent.kind().obs_dim();
    for r in 0..n {
        buffer.inputs.row_mut(r)[d..].copy_from_slice(z.row(buffer.episode[r]));
    }
    let logits = t
        .agent
        .policy()
        .forward(buffer.inputs.view(), &mut cache.policy);
    let mut lp = Mat::default();
    log_softmax(logits, &mut lp);
    for r in 0..n {
        let current = match t.agent.policy().log_std() {
            None => lp.get(r, buffer.actions[r]),
            Some(s) => crate::nn::gaussian_log_prob(logits.get(r, 0), s[0], buffer.values[r]),
        };
        buffer.log_probs[r] = current - offsets[r % offsets.len()];
    }
    let advantages = (0..n)
        .map(|i| ((i * 7919) % 13) as f64 / 6.5 - 1.0)
        .collect();
    let targets = (0..n).map(|i| ((i * 104729) % 17) as f64 / 3.0).collect();
    (buffer, advantages, targets)
}

/// PPO's whole loss — clipped surrogate on both sides of the clip, value loss, entropy,
/// every context objective — against central differences, w.r.t. every parameter of the
/// agent (encoder included), the value head and the objectives.
fn check_ppo_loss(config: Config) {
    let mut t = Trainer::new(config.clone(), 3);
    let (buffer, advantages, targets) = batch_off_policy(&mut t);
    let info = t.episode_info();
    let features = t.batch.features.clone();
    let probes = t.batch.probe_features.clone();
    let batch = PpoBatch {
        features: &features,
        probes: &probes,
        noise: t.batch.noise(),
        advantages: &advantages,
        targets: &targets,
        clip: 0.2,
        entropy_coef: 0.05,
        value_coef: 0.7,
        pg_to_encoder: true,
        value_to_encoder: config.train.value_trains_encoder,
        episodes: &info,
    };
    let loss_of = |agent: &mut Agent, value: &mut Mlp, objectives: &mut [_]| {
        let mut ws = PpoWorkspace::default();
        ppo_loss_and_backward(
            agent,
            value,
            &mut buffer.clone(),
            &batch,
            objectives,
            &mut ws,
        )
    };
    let mut agent = t.agent.clone();
    let mut value = t.value.clone().unwrap();
    let mut objectives: Vec<Box<dyn ContextObjective>> = t.objectives().to_vec();
    agent.zero_grad();
    value.zero_grad();
    objectives.iter_mut().for_each(|o| o.zero_grad());
    let stats = loss_of(&mut agent, &mut value, &mut objectives);
    assert!(stats.value_loss > 0.0 && stats.entropy > 0.0, "{stats:?}");
    // Gradients compared on a per-row scale (divided by the mean episode length): the
    // central differences' round-off grows with the loss, which sums over each episode's
    // steps, while the relative error's 1e-3 floor does not.
    let steps = buffer.len() as f64 / features.rows() as f64;
    let per_row = |g: &[f64]| g.iter().map(|x| x / steps).collect::<Vec<f64>>();

    // With the value head detached from z, the agent's gradient is that of the loss
    // without the value term (which still reads z, so it would differ numerically).
    let detached = PpoBatch {
        value_coef: 0.0,
        ..batch
    };
    let reference = if batch.value_to_encoder {
        &batch
    } else {
        &detached
    };
    let (mut a2, mut v2, mut o2) = (agent.clone(), value.clone(), objectives.clone());
    let num = numeric_grad(&mut agent.flat_params(), 1e-5, |p| {
        a2.set_flat_params(p).unwrap();
        let mut ws = PpoWorkspace::default();
        let mut b = buffer.clone();
        ppo_loss_and_backward(&mut a2, &mut v2, &mut b, reference, &mut o2, &mut ws).loss
    });
    assert_grad_close(
        "agent params",
        &per_row(&agent.flat_grads()),
        &per_row(&num),
        1e-6,
    );
    let encoder = agent.encoder().unwrap().num_params();
    assert!(agent.flat_grads()[..encoder].iter().any(|g| g.abs() > 1e-8));

    let (mut a2, mut v2, mut o2) = (agent.clone(), value.clone(), objectives.clone());
    let num = numeric_grad(&mut value.flat_params(), 1e-5, |p| {
        v2.set_flat_params(p).unwrap();
        loss_of(&mut a2, &mut v2, &mut o2).loss
    });
    assert_grad_close(
        "value params",
        &per_row(&value.flat_grads()),
        &per_row(&num),
        1e-6,
    );

    for i in 0..objectives.len() {
        let (mut a2, mut v2, mut o2) = (agent.clone(), value.clone(), objectives.clone());
        let num = numeric_grad(&mut objectives[i].flat_params(), 1e-5, |p| {
            o2[i].set_flat_params(p).unwrap();
            loss_of(&mut a2, &mut v2, &mut o2).loss
        });
        let name = objectives[i].name();
        let analytic = per_row(&objectives[i].flat_grads());
        assert_grad_close(name, &analytic, &per_row(&num), 1e-6);
    }
}

/// Into the encoder through the surrogate only, and through the value loss too.
#[test]
fn ppo_loss_gradcheck_through_policy_and_value_into_encoder() {
    for value_trains_encoder in [false, true] {
        let mut config = ppo_config();
        config.train.value_trains_encoder = value_trains_encoder;
        eprintln!("value_trains_encoder {value_trains_encoder}");
        check_ppo_loss(config);
    }
}

/// The same through the other encoders, conditionings and context objectives.
#[test]
fn ppo_loss_gradcheck_every_encoder_conditioning_and_objective() {
    use crate::config::{Conditioning, ContextKind, EncoderKind, Squash};
    use crate::data::ProbeLayout;
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 5] = [
        (
            "reversed's settings: set, tanh, signed, film-output 7, decoder, regression",
            |c| {
                c.agent.encoder = EncoderKind::Set;
                c.agent.z_squash = Squash::Tanh;
                c.agent.probe_features = ProbeLayout::Signed;
                c.agent.conditioning = Conditioning::FilmOutput;
                c.agent.film_gain = 7.0;
                c.train.decoder_weight = 0.5;
                c.train.aux_weight = 0.3;
                c.train.value_trains_encoder = true;
            },
        ),
        ("film", |c| c.agent.conditioning = Conditioning::Film),
        ("gru", |c| {
            c.agent.encoder = EncoderKind::Gru;
            c.train.value_trains_encoder = true;
        }),
        ("pearl (sampled z, KL), value into the encoder", |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.train.kl_weight = 0.5;
            c.train.value_trains_encoder = true;
        }),
        ("oracle", |c| c.agent.context = ContextKind::Oracle),
    ];
    for (name, edit) in cases {
        let mut config = ppo_config();
        edit(&mut config);
        config.validate().unwrap();
        eprintln!("case: {name}");
        check_ppo_loss(config);
    }
}

/// PPO with the Gaussian head (Pendulum): the surrogate's gradients into the means and
/// the log-std, through every encoder into the encoder, the value loss beside it.
#[test]
fn ppo_loss_gradcheck_gaussian_head_into_every_encoder() {
    use crate::config::{Conditioning, EncoderKind};
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 4] = [
        ("flat, value into the encoder", |c| {
            c.train.value_trains_encoder = true
        }),
        ("set", |c| c.agent.encoder = EncoderKind::Set),
        ("gru, film", |c| {
            c.agent.encoder = EncoderKind::Gru;
            c.agent.conditioning = Conditioning::Film;
        }),
        ("pearl", |c| c.agent.encoder = EncoderKind::Pearl),
    ];
    for (name, edit) in cases {
        let mut config = pendulum_ppo_config();
        edit(&mut config);
        config.validate().unwrap();
        eprintln!("case: {name}");
        check_ppo_loss(config);
    }
}

/// PPO's whole loss with the two-dimensional Gaussian head (the point robot), into the set
/// encoder on the reward layout.
#[test]
fn ppo_loss_gradcheck_two_dimensional_gaussian_head() {
    check_ppo_loss(config_from(
        r#"{"env": {"kind": "point-robot", "max_steps": 12},
            "train_variants": [
              {"name": "east", "params": {"goal_angle": 0.3}},
              {"name": "north", "params": {"goal_angle": 1.6}}],
            "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                      "policy_hidden": [6, 4], "encoder_head_init": 1.0, "encoder": "set",
                      "probe_features": "plain-reward"},
            "train": {"episodes_per_update": 4, "policy_head_init": 1.0,
                      "algorithm": "ppo", "value_hidden": [5], "minibatches": 2},
            "eval": {"threshold": 1}}"#,
    ));
}

/// PPO's whole loss with a three-logit softmax (Acrobot's torques), into the set encoder.
#[test]
fn ppo_loss_gradcheck_three_action_head() {
    check_ppo_loss(config_from(
        r#"{"env": {"kind": "acrobot", "max_steps": 12},
            "train_variants": [
              {"name": "light", "params": {"link_mass_2": 0.5}},
              {"name": "heavy", "params": {"link_mass_2": 1.7, "link_length_1": 1.3}}],
            "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                      "policy_hidden": [6, 4], "encoder_head_init": 1.0, "encoder": "set"},
            "train": {"episodes_per_update": 4, "policy_head_init": 1.0, "entropy_coef": 0.05,
                      "algorithm": "ppo", "value_hidden": [5], "minibatches": 2},
            "eval": {"threshold": -10}}"#,
    ));
}

/// PPO's whole loss on MountainCar (the Gaussian head on a force bounded by 1, the car's
/// scales), into the set encoder on signed features, as `configs/mountain-car-power.json`.
#[test]
fn ppo_loss_gradcheck_mountain_car() {
    check_ppo_loss(config_from(
        r#"{"env": {"kind": "mountain-car-continuous", "max_steps": 12},
            "train_variants": [
              {"name": "weak", "params": {"power": 0.001}},
              {"name": "strong", "params": {"power": {"uniform": [0.003, 0.004]}}}],
            "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                      "policy_hidden": [6, 4], "encoder_head_init": 1.0, "encoder": "set",
                      "probe_features": "signed"},
            "train": {"episodes_per_update": 4, "policy_head_init": 1.0,
                      "algorithm": "ppo", "value_hidden": [5], "minibatches": 2},
            "eval": {"threshold": 90}}"#,
    ));
}

/// PPO's terms are sums over each episode's steps averaged over the minibatch's `B`
/// episodes (REINFORCE's scale, module docs step 3), not means over its `n` rows. At ratio 1
/// (the first epoch's first minibatch: nothing clipped) the surrogate's gradient is
/// REINFORCE's with weights `A_t / B`, the entropy bonus's is REINFORCE's with the same β,
/// and the losses are `−Σ A_t / B − β Σ H_t / B` and `c_v · ½ Σ (V_t − R_t)² / B`, the value
/// head's gradient that of the latter by central differences. A per-row mean (`1/n`)
/// scales every term by `B/n`; a mean of per-episode means differs on CartPole's episodes
/// of different lengths.
#[test]
fn ppo_terms_are_summed_over_steps_and_averaged_over_episodes() {
    for (head, config) in [
        ("softmax", ppo_config()),
        ("gaussian", pendulum_ppo_config()),
    ] {
        let mut t = Trainer::new(config, 6);
        let (buffer, advantages, targets) = batch_with_ratios(&mut t, &[0.0]);
        let info = t.episode_info();
        let (b, n) = (t.batch.len() as f64, buffer.len());
        let lengths: Vec<usize> = (0..t.batch.len())
            .map(|e| buffer.episode.iter().filter(|&&x| x == e).count())
            .collect();
        assert!(lengths.iter().all(|&l| l > 1), "{head}: {lengths:?}");
        if head == "softmax" {
            let (lo, hi) = (lengths.iter().min(), lengths.iter().max());
            assert!(lo < hi, "episodes of different lengths: {lengths:?}");
        }
        // One term at a time, so that neither hides behind the other's magnitude.
        for (term, adv_scale, beta) in [("surrogate", 1.0, 0.0), ("entropy", 0.0, 0.5)] {
            let adv: Vec<f64> = advantages.iter().map(|a| a * adv_scale).collect();
            let ppo = PpoBatch {
                features: &t.batch.features,
                probes: &t.batch.probe_features,
                noise: t.batch.noise(),
                advantages: &adv,
                targets: &targets,
                clip: 0.2,
                entropy_coef: beta,
                value_coef: 0.0,
                pg_to_encoder: true,
                value_to_encoder: false,
                episodes: &info,
            };
            let (mut agent, mut value) = (t.agent.clone(), t.value.clone().unwrap());
            agent.zero_grad();
            value.zero_grad();
            let mut ws = PpoWorkspace::default();
            let stats = ppo_loss_and_backward(
                &mut agent,
                &mut value,
                &mut buffer.clone(),
                &ppo,
                &mut [],
                &mut ws,
            );
            let weights: Vec<f64> = adv.iter().map(|a| a / b).collect();
            let pg = PgBatch {
                features: &t.batch.features,
                probes: &t.batch.probe_features,
                noise: t.batch.noise(),
                weights: &weights,
                entropy_coef: beta,
                pg_to_encoder: true,
                probe_weight: 0.0,
                probe_entropy: 0.0,
                episodes: &info,
            };
            let mut reinforce = t.agent.clone();
            reinforce.zero_grad();
            let mut ws = LossWorkspace::default();
            loss_and_backward(&mut reinforce, &mut buffer.clone(), &pg, &mut [], &mut ws);
            let want = reinforce.flat_grads();
            assert!(
                want.iter().any(|g| g.abs() > 1e-3),
                "{head} {term}: a gradient"
            );
            let what = format!("{head} {term}: PPO's gradient at ratio 1 vs REINFORCE's");
            assert_grad_close(&what, &agent.flat_grads(), &want, 1e-9);
            let sum_h = stats.entropy * n as f64;
            let expect = -(adv.iter().sum::<f64>() + beta * sum_h) / b;
            assert!(
                (stats.policy_loss - expect).abs() <= 1e-9 * expect.abs(),
                "{head} {term}: policy loss {} vs −(Σ A + β Σ H) / B = {expect}",
                stats.policy_loss
            );
        }
        // The value loss, recomputed from the value head on the rows' inputs (z included).
        let c_v = 0.7;
        let ppo = PpoBatch {
            features: &t.batch.features,
            probes: &t.batch.probe_features,
            noise: t.batch.noise(),
            advantages: &advantages,
            targets: &targets,
            clip: 0.2,
            entropy_coef: 0.0,
            value_coef: c_v,
            pg_to_encoder: true,
            value_to_encoder: false,
            episodes: &info,
        };
        let (mut agent, mut value) = (t.agent.clone(), t.value.clone().unwrap());
        value.zero_grad();
        let mut rows = buffer.clone();
        let mut ws = PpoWorkspace::default();
        let stats =
            ppo_loss_and_backward(&mut agent, &mut value, &mut rows, &ppo, &mut [], &mut ws);
        let v2 = t.value.clone().unwrap();
        let mut cache = MlpCache::default();
        let mut value_loss = |v: &Mlp| {
            let out = v.forward(rows.inputs.view(), &mut cache);
            let sq: f64 = (0..n).map(|r| (out.get(r, 0) - targets[r]).powi(2)).sum();
            c_v * 0.5 * sq / b
        };
        let expect = value_loss(&v2);
        assert!(
            (stats.value_loss - expect).abs() <= 1e-12 * expect,
            "{head}: value loss {} vs c_v · ½ Σ (V − R)² / B = {expect}",
            stats.value_loss
        );
        let num = numeric_grad(&mut v2.flat_params(), 1e-5, |p| {
            let mut v = t.value.clone().unwrap();
            v.set_flat_params(p).unwrap();
            value_loss(&v)
        });
        let what = format!("{head}: the value head's gradient");
        assert_grad_close(&what, &value.flat_grads(), &num, 1e-6);
    }
}

/// An episode cut by the time limit is worth `V(s_T)` at its last next-state: PPO hands
/// GAE the value head's output there (as the head stood before the update, on the
/// episode's `z`), so the last row's target is `r + γ·V(s_T)`. With the bootstrap set to 0
/// (truncation treated as termination) the targets of every truncated episode's last row
/// are off by `γ·V(s_T)`.
#[test]
fn a_truncated_episode_bootstraps_from_the_value_of_its_last_next_state() {
    let mut config = ppo_config();
    // A random policy lasts longer: most episodes are truncated.
    config.env.set("max_steps", 8.0);
    let mut t = Trainer::new(config, 2);
    let critic = t.value.clone().unwrap();
    let record = t.update().unwrap();
    // train.csv's grad_norm: the mean of the minibatch steps' norms, so positive.
    assert!(
        record.grad_norm > 0.0 && record.grad_norm.is_finite(),
        "{}",
        record.grad_norm
    );
    let Algorithm::Ppo(ppo) = &t.algorithm else {
        panic!("a PPO trainer");
    };
    let (buf, gamma) = (&t.batch.buffer, t.config.train.gamma);
    let mut input = vec![0.0; OBS_DIM + t.agent.latent_dim()];
    let mut cache = MlpCache::default();
    let mut truncated = 0;
    for e in 0..t.batch.len() {
        let last = (0..buf.len()).rfind(|&r| buf.episode[r] == e).unwrap();
        if !buf.truncated[last] || buf.terminated[last] {
            continue;
        }
        truncated += 1;
        let (obs, z) = (&t.batch.final_obs()[e], t.batch.z.row(e));
        t.agent.policy().write_input(obs, z, &mut input);
        let x = Mat::from_rows(1, input.len(), input.clone());
        let v_t = critic.forward(x.view(), &mut cache).get(0, 0);
        assert!(v_t.abs() > 1e-3, "a value far enough from 0 to tell: {v_t}");
        assert_eq!(
            ppo.bootstrap[e].to_bits(),
            v_t.to_bits(),
            "episode {e}: V(s_T)"
        );
        let want = buf.rewards[last] + gamma * v_t;
        assert!(
            (ppo.targets[last] - want).abs() < 1e-12,
            "episode {e}: target {} vs r + γ·V(s_T) = {want}",
            ppo.targets[last]
        );
    }
    assert!(truncated >= 2, "truncated episodes: {truncated}");
}

/// Without `value_trains_encoder` the encoder's gradient is that of a zero-weight value
/// loss (z is a constant input of the value head); with it, the value loss reaches it.
#[test]
fn the_value_loss_reaches_the_encoder_only_when_asked() {
    let mut t = Trainer::new(ppo_config(), 4);
    let (buffer, advantages, targets) = batch_off_policy(&mut t);
    let info = t.episode_info();
    let grads = |value_coef: f64, value_to_encoder: bool| {
        let batch = PpoBatch {
            features: &t.batch.features,
            probes: &t.batch.probe_features,
            noise: t.batch.noise(),
            advantages: &advantages,
            targets: &targets,
            clip: 0.2,
            entropy_coef: 0.0,
            value_coef,
            pg_to_encoder: true,
            value_to_encoder,
            episodes: &info,
        };
        let (mut agent, mut value) = (t.agent.clone(), t.value.clone().unwrap());
        agent.zero_grad();
        value.zero_grad();
        let mut ws = PpoWorkspace::default();
        let mut b = buffer.clone();
        ppo_loss_and_backward(&mut agent, &mut value, &mut b, &batch, &mut [], &mut ws);
        (agent.encoder().unwrap().flat_grads(), value.flat_grads())
    };
    let (detached, value_grad) = grads(0.5, false);
    let (no_value, _) = grads(0.0, false);
    let (joint, value_grad_joint) = grads(0.5, true);
    assert_eq!(detached, no_value);
    assert_ne!(
        detached, joint,
        "the value loss must reach the encoder when asked"
    );
    assert_eq!(value_grad, value_grad_joint);
    assert!(value_grad.iter().any(|g| *g != 0.0));
}

/// PPO trains, checkpoints its value head and that head's Adam, and a resumed run ends
/// bit-identical to an uninterrupted one (minibatch shuffles come from the training stream).
#[test]
fn ppo_resumes_bit_identically_with_its_value_head() {
    use crate::run::Checkpoint;
    let mut config = ppo_config();
    config.train.eval_gate = 5.0;
    let mut whole = Trainer::new(config.clone(), 9);
    for _ in 0..8 {
        whole.update().unwrap();
    }
    let mut first = Trainer::new(config, 9);
    for _ in 0..3 {
        first.update().unwrap();
    }
    let ck = Checkpoint::of(&first, None);
    assert!(ck.networks.iter().any(|n| n.name == "value"));
    let json = serde_json::to_string(&ck).unwrap();
    let mut resumed = Checkpoint::from_json(&json).unwrap().trainer().unwrap();
    for _ in 0..5 {
        resumed.update().unwrap();
    }
    let adam = whole.state().value_adam.as_ref().unwrap();
    assert_eq!(adam.t, 8 * 4 * 2, "one value step per minibatch");
    assert_eq!(Checkpoint::of(&whole, None), Checkpoint::of(&resumed, None));
}

/// An epoch's minibatches partition the shuffled episodes: every episode once, in order,
/// sizes within one of each other (b = 10 in 4: 2, 3, 2, 3).
#[test]
fn an_epochs_minibatches_are_every_episode_once() {
    let order: Vec<usize> = vec![7, 2, 9, 0, 4, 1, 8, 3, 6, 5];
    for m in 1..=order.len() {
        let chunks: Vec<&[usize]> = (0..m).map(|k| minibatch(&order, k, m)).collect();
        assert_eq!(chunks.concat(), order, "m = {m}");
        let sizes: Vec<usize> = chunks.iter().map(|c| c.len()).collect();
        let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        assert!(hi - lo <= 1 && *lo >= 1, "m = {m}: {sizes:?}");
    }
    let sizes: Vec<usize> = (0..4).map(|k| minibatch(&order, k, 4).len()).collect();
    assert_eq!(sizes, [2, 3, 2, 3]);
}

/// train.csv's PPO loss is the mean over the update's minibatch steps, not their sum: with a
/// learning rate of 0 every epoch's step sees the same loss, so two epochs report what one
/// does (a sum would report twice as much).
#[test]
fn the_reported_loss_is_the_mean_over_the_minibatch_steps() {
    let loss = |epochs: usize| {
        let mut c = ppo_config();
        c.train.minibatches = 1;
        c.train.ppo_epochs = epochs;
        c.train.learning_rate = 0.0;
        let mut t = Trainer::new(c, 3);
        t.update().unwrap().loss
    };
    let (one, two) = (loss(1), loss(2));
    assert!(one.abs() > 1e-3, "a loss far enough from 0 to tell: {one}");
    assert!((two - one).abs() < 1e-9 * one.abs(), "{two} vs {one}");
}
