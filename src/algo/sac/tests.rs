use super::loss::{
    actor_loss_and_backward, critic_loss_and_backward, soft_targets, temperature_grad, ActionInput,
    LossWorkspace, Transitions,
};
use super::*;
use crate::algo::Algorithm;
use crate::config::{Config, EncoderKind};
use crate::data::replay::ReplayBatch;
use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
use crate::nn::MlpCache;
use crate::train::Trainer;
use rand::SeedableRng;

/// A small SAC run's config on the point robot (two-dimensional continuous actions; its
/// probe's features hold the reward, as validation asks of a reward task).
pub(super) fn robot(edit: impl FnOnce(&mut Config)) -> Config {
    let env = r#""env": {"kind": "point-robot", "reward": "dense", "max_steps": 12},
           "train_variants": [
             {"name": "east", "params": {"goal_angle": 0.3}},
             {"name": "north", "params": {"goal_angle": 1.6}}],
           "eval": {"threshold": -1},"#;
    config_with(env, |c| {
        c.agent.probe_features = crate::data::probe::ProbeLayout::PlainReward;
        edit(c)
    })
}

/// A small SAC run's config: Pendulum (continuous) or CartPole (discrete), the gradient
/// steps starting with the first batch.
pub(super) fn config(continuous: bool, edit: impl FnOnce(&mut Config)) -> Config {
    let env = if continuous {
        r#""env": {"kind": "pendulum", "max_steps": 12},
           "train_variants": [
             {"name": "light", "params": {"m": 0.4, "l": 0.5}},
             {"name": "heavy", "params": {"m": {"uniform": [1.0, 1.5]}, "l": 1.2}}],
           "eval": {"threshold": -100},"#
    } else {
        r#""train_variants": [
             {"name": "light", "params": {"masspole": 0.05, "length": 0.4}},
             {"name": "heavy", "params": {"masspole": 0.2, "length": 0.6}}],"#
    };
    config_with(env, edit)
}

fn config_with(env: &str, edit: impl FnOnce(&mut Config)) -> Config {
    let mut c = Config::from_json(&format!(
        r#"{{{env}
            "agent": {{"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                      "policy_hidden": [6, 4], "encoder_head_init": 1.0}},
            "train": {{"episodes_per_update": 2, "policy_head_init": 1.0, "algorithm": "sac",
                      "sac": {{"critic_hidden": [5, 4], "batch_size": 16, "learning_starts": 1,
                              "updates_per_step": 0.1}}}}}}"#
    ))
    .unwrap();
    c.name = "test".into();
    edit(&mut c);
    c.validate().unwrap();
    c
}

pub(super) fn sac(t: &mut Trainer) -> &mut Sac {
    match &mut t.algorithm {
        Algorithm::Sac(s) => s,
        _ => panic!("a SAC run"),
    }
}

/// A trainer after one update (its replay buffer filled, a few gradient steps taken), and one
/// gradient step's transitions with the current encoder's contexts.
pub(super) fn step_inputs(config: Config) -> (Trainer, ReplayBatch, Mat) {
    let mut t = Trainer::new(config, 3);
    t.update().unwrap();
    let mut batch = ReplayBatch::default();
    let s = sac(&mut t);
    s.replay.sample(16, &mut Rng::seed_from_u64(9), &mut batch);
    let mut cache = EncoderCache::default();
    let z = t.agent.encode(&batch.features, None, &mut cache).clone();
    (t, batch, z)
}

pub(super) fn transitions<'a>(b: &'a ReplayBatch, z: &'a Mat) -> Transitions<'a> {
    Transitions {
        obs: &b.obs,
        next_obs: &b.next_obs,
        actions: &b.actions,
        rewards: &b.rewards,
        terminated: &b.terminated,
        z,
    }
}

pub(super) fn normals(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}

/// Noise numbers per transition: a continuous action's dimensions (none drawn for discrete).
fn dims(input: ActionInput) -> usize {
    match input {
        ActionInput::Continuous { dim, .. } => dim,
        ActionInput::Discrete => 1,
    }
}

pub(super) fn flat(m: &impl Params) -> Vec<f64> {
    m.flat_params()
}

/// The critics' loss (targets held fixed) against central differences w.r.t. every critic
/// parameter, `z`, and — through `z = encoder(input)` — every encoder parameter.
fn check_critic_loss(config: Config) {
    let (mut t, b, z) = step_inputs(config);
    let s = sac(&mut t).clone();
    let input = s.input;
    let mut ws = LossWorkspace::default();
    let mut y = Vec::new();
    let eps = normals(16 * dims(input), 1);
    soft_targets(
        t.agent.policy(),
        &s.targets,
        &transitions(&b, &z),
        input,
        0.7,
        0.9,
        &eps,
        &mut ws,
        &mut y,
    );
    let loss_at = |critics: &mut [Mlp; 2], z: &Mat| {
        let mut dz = Mat::default();
        critic_loss_and_backward(
            critics,
            &transitions(&b, z),
            input,
            &y,
            &mut LossWorkspace::default(),
            &mut dz,
        )
    };
    let mut critics = s.critics.clone();
    critics.iter_mut().for_each(|c| c.zero_grad());
    let mut dz = Mat::default();
    critic_loss_and_backward(
        &mut critics,
        &transitions(&b, &z),
        input,
        &y,
        &mut ws,
        &mut dz,
    );
    for k in 0..2 {
        let analytic = critics[k].flat_grads();
        let mut x = flat(&critics[k]);
        let numeric = numeric_grad(&mut x, 1e-6, |p| {
            let mut c = s.critics.clone();
            c[k].set_flat_params(p).unwrap();
            loss_at(&mut c, &z)
        });
        assert_grad_close(&format!("critic {k}"), &analytic, &numeric, 1e-5);
    }
    let mut zx = z.as_slice().to_vec();
    let numeric = numeric_grad(&mut zx, 1e-6, |p| {
        let z = Mat::from_rows(z.rows(), z.cols(), p.to_vec());
        loss_at(&mut s.critics.clone(), &z)
    });
    assert_grad_close("z", dz.as_slice(), &numeric, 1e-5);

    // Into the encoder.
    let mut agent = t.agent.clone();
    agent.zero_grad();
    let mut cache = EncoderCache::default();
    agent.encode(&b.features, None, &mut cache);
    agent
        .encoder_mut()
        .unwrap()
        .backward(&b.features, &mut cache, &dz, None);
    let analytic = agent.encoder().unwrap().flat_grads();
    let mut x = flat(agent.encoder().unwrap());
    let numeric = numeric_grad(&mut x, 1e-6, |p| {
        let mut a = t.agent.clone();
        a.encoder_mut().unwrap().set_flat_params(p).unwrap();
        let z = a
            .encode(&b.features, None, &mut EncoderCache::default())
            .clone();
        loss_at(&mut s.critics.clone(), &z)
    });
    assert_grad_close("encoder", &analytic, &numeric, 1e-4);
}

#[test]
fn the_critics_loss_gradient_matches_central_differences_into_the_encoder() {
    check_critic_loss(config(true, |_| {}));
    check_critic_loss(config(false, |_| {}));
    check_critic_loss(config(true, |c| c.agent.encoder = EncoderKind::Set));
    check_critic_loss(config(false, |c| c.agent.encoder = EncoderKind::Gru));
    check_critic_loss(robot(|_| {}));
}

/// The actor's loss (`ε`, `z` and the critics fixed) against central differences w.r.t.
/// every policy parameter, the Gaussian head's log-std included.
fn check_actor_loss(config: Config) {
    check_actor_loss_of(step_inputs(config).0);
}

fn check_actor_loss_of(mut t: Trainer) {
    let mut b = ReplayBatch::default();
    sac(&mut t)
        .replay
        .sample(16, &mut Rng::seed_from_u64(9), &mut b);
    let z = t
        .agent
        .encode(&b.features, None, &mut EncoderCache::default())
        .clone();
    let s = sac(&mut t).clone();
    let eps = normals(16 * dims(s.input), 2);
    let loss_at = |policy: &mut crate::agent::Policy| {
        actor_loss_and_backward(
            policy,
            &mut s.critics.clone(),
            &transitions(&b, &z),
            s.input,
            0.3,
            &eps,
            &mut LossWorkspace::default(),
        )
        .loss
    };
    let mut policy = t.agent.policy().clone();
    policy.zero_grad();
    actor_loss_and_backward(
        &mut policy,
        &mut s.critics.clone(),
        &transitions(&b, &z),
        s.input,
        0.3,
        &eps,
        &mut LossWorkspace::default(),
    );
    let analytic = policy.flat_grads();
    let mut x = flat(&policy);
    let numeric = numeric_grad(&mut x, 1e-6, |p| {
        let mut pol = t.agent.policy().clone();
        pol.set_flat_params(p).unwrap();
        loss_at(&mut pol)
    });
    assert_grad_close("policy", &analytic, &numeric, 1e-5);
}

#[test]
fn the_actors_loss_gradient_matches_central_differences() {
    check_actor_loss(config(true, |_| {}));
    check_actor_loss(config(false, |_| {}));
    check_actor_loss(config(true, |c| {
        c.agent.conditioning = crate::config::Conditioning::Film
    }));
    // Two action dimensions with log-stds apart, so a gradient sent to the other dimension shows.
    let (mut t, ..) = step_inputs(robot(|_| {}));
    t.agent.policy_mut().log_std.as_mut().unwrap().layers[0].b[1] += 0.7;
    check_actor_loss_of(t);
}

/// Termination masks the future and nothing else does: a transition cut by the time limit
/// (stored as not terminated) bootstraps from its next state.
#[test]
fn only_termination_masks_the_target() {
    for continuous in [true, false] {
        let (mut t, mut b, z) = step_inputs(config(continuous, |_| {}));
        let s = sac(&mut t).clone();
        let eps = normals(16, 3);
        let targets = |b: &ReplayBatch| {
            let mut y = Vec::new();
            soft_targets(
                t.agent.policy(),
                &s.targets,
                &transitions(b, &z),
                s.input,
                0.5,
                0.9,
                &eps,
                &mut LossWorkspace::default(),
                &mut y,
            );
            y
        };
        b.terminated.iter_mut().for_each(|x| *x = false);
        let open = targets(&b);
        b.terminated.iter_mut().for_each(|x| *x = true);
        let closed = targets(&b);
        for i in 0..16 {
            assert_eq!(closed[i], b.rewards[i], "a terminal target is the reward");
            assert!(
                (open[i] - b.rewards[i]).abs() > 1e-9,
                "a non-terminal target bootstraps"
            );
        }
    }
}

/// The episodes' last steps reach the replay buffer with the flag the environment gave: on
/// Pendulum every episode is truncated (never terminated), so no stored transition is
/// terminal; on CartPole the pole falls early in the first batches, and those are terminal.
#[test]
fn truncation_is_stored_as_a_future_and_termination_as_none() {
    let mut t = Trainer::new(config(true, |_| {}), 4);
    t.update().unwrap();
    let mut b = ReplayBatch::default();
    sac(&mut t)
        .replay
        .sample(500, &mut Rng::seed_from_u64(1), &mut b);
    assert!(b.terminated.iter().all(|x| !x));
    let mut t = Trainer::new(config(false, |_| {}), 4);
    t.update().unwrap();
    let terminal = t.batch.buffer.terminated.iter().filter(|x| **x).count();
    assert!(terminal > 0);
    let replay = &sac(&mut t).replay;
    assert_eq!(replay.len(), t.batch.buffer.len());
}

/// After a gradient step each target critic is exactly `τ θ + (1 − τ) θ̄` of the critic after
/// its step and the target before.
#[test]
fn the_targets_follow_the_critics_by_tau() {
    let mut t = Trainer::new(config(true, |c| c.train.sac.tau = 0.25), 5);
    t.update().unwrap();
    let mut agent = t.agent.clone();
    let s = sac(&mut t);
    let before = s.targets.clone();
    s.gradient_step(&mut agent, &mut Rng::seed_from_u64(3), 1)
        .unwrap();
    for (k, old) in before.iter().enumerate() {
        // θ̄ ← τ θ + (1 − τ) θ̄, by hand (not through soft_update, which this tests).
        let want: Vec<f64> = flat(old)
            .iter()
            .zip(flat(&s.critics[k]))
            .map(|(&target, online)| 0.25 * online + (1.0 - 0.25) * target)
            .collect();
        assert_eq!(want, flat(&s.targets[k]));
        assert_ne!(flat(old), flat(&s.targets[k]), "the target moved");
    }
}

/// α grows when the policy's entropy is below the target and shrinks above it.
#[test]
fn the_temperature_moves_towards_the_target_entropy() {
    // E[log π] = −H: entropy 0.2 below a target of 1.0 → dJ/dlog α < 0 → α grows.
    assert!(temperature_grad(-0.2, 1.0) < 0.0);
    assert!(temperature_grad(-2.0, 1.0) > 0.0);
    let mut t = Trainer::new(config(true, |c| c.train.sac.target_entropy = Some(50.0)), 6);
    t.update().unwrap();
    assert!(
        sac(&mut t).log_alpha.alpha() > 1.0,
        "an unreachable entropy: α grows"
    );
    let mut t = Trainer::new(
        config(true, |c| c.train.sac.target_entropy = Some(-50.0)),
        6,
    );
    t.update().unwrap();
    assert!(
        sac(&mut t).log_alpha.alpha() < 1.0,
        "an entropy far above the target: α shrinks"
    );
}

/// The learned context's encoder moves; the context-free baseline has none (its z is 0).
#[test]
fn the_critics_loss_trains_the_encoder_and_only_a_used_one() {
    for (context, moves) in [
        (crate::config::ContextKind::Learned, true),
        (crate::config::ContextKind::None, false),
    ] {
        let c = config(true, |c| c.agent.context = context);
        let mut t = Trainer::new(c, 7);
        let before = t.agent.encoder().map(flat);
        t.update().unwrap();
        t.update().unwrap();
        assert_eq!(before.is_some(), moves, "{context:?}");
        if let Some(before) = before {
            assert_ne!(flat(t.agent.encoder().unwrap()), before, "{context:?}");
        }
    }
}

/// Two runs of one seed give the same bits; the updates draw only from the training stream.
#[test]
fn a_sac_run_is_reproducible() {
    let run = || {
        let mut t = Trainer::new(config(false, |_| {}), 8);
        for _ in 0..3 {
            t.update().unwrap();
        }
        (flat(&t.agent), flat(&sac(&mut t).critics[0]))
    };
    assert_eq!(run(), run());
}

#[test]
fn continuous_critics_read_the_action() {
    let c = config(true, |_| {});
    let mut t = Trainer::new(c, 1);
    let s = sac(&mut t);
    assert!(matches!(s.input, ActionInput::Continuous { .. }));
    assert_eq!(s.critics[0].inputs(), 3 + 3 + 1);
    assert_eq!(s.target_entropy, -1.0);
    // The point robot's two numbers, and SAC's target entropy −2.
    let mut t = Trainer::new(robot(|_| {}), 1);
    let s = sac(&mut t);
    assert_eq!(s.input, ActionInput::Continuous { scale: 0.1, dim: 2 });
    assert_eq!((s.critics[0].inputs(), s.target_entropy), (2 + 3 + 2, -2.0));
    let c = config(false, |_| {});
    let mut t = Trainer::new(c, 1);
    let s = sac(&mut t);
    assert_eq!((s.critics[0].inputs(), s.critics[0].outputs()), (4 + 3, 2));
}

/// Every stored transition is its episode's row as the rollout recorded it: the next
/// observation is the next row of the same episode (the scaled final observation for the last),
/// the flag is the environment's termination, the action as sampled, the input its episode's.
#[test]
fn the_replay_buffer_holds_each_episodes_steps_in_order() {
    for c in [config(true, |_| {}), config(false, |_| {}), robot(|_| {})] {
        let (continuous, m) = (c.kind().continuous(), c.kind().action_dim());
        let mut t = Trainer::new(c, 11);
        t.update().unwrap();
        let batch = t.batch.clone();
        let policy = t.agent.policy().clone();
        let d = policy.obs_dim();
        let replay = &sac(&mut t).replay;
        let buf = &batch.buffer;
        assert_eq!(replay.len(), buf.len());
        let mut i = 0;
        let mut final_row = vec![0.0; buf.inputs.cols()];
        for e in 0..batch.len() {
            let rows = buf.episode_rows(e);
            policy.write_input(&batch.final_obs()[e], batch.z.row(e), &mut final_row);
            for (k, &r) in rows.iter().enumerate() {
                let (obs, action, reward, next, terminated, features) = replay.get(i);
                assert_eq!(obs, &buf.inputs.row(r)[..d]);
                let want_next = match rows.get(k + 1) {
                    Some(&n) => &buf.inputs.row(n)[..d],
                    None => &final_row[..d],
                };
                assert_eq!(next, want_next, "episode {e}, step {k}");
                assert_eq!(terminated, buf.terminated[r]);
                assert_eq!(reward, buf.rewards[r]);
                let a = if continuous {
                    buf.values[r * m..(r + 1) * m].to_vec()
                } else {
                    vec![buf.actions[r] as f64]
                };
                assert_eq!(action, a, "episode {e}, step {k}");
                assert_eq!(features, batch.features.row(e));
                i += 1;
            }
            assert_ne!(rows.len(), 0);
        }
        if !continuous {
            assert!(
                buf.terminated.iter().any(|x| *x),
                "CartPole's poles fall early"
            );
        }
    }
}

/// The soft targets' values, recomputed here from the networks' forward passes:
/// `y = r + γ (1 − terminated) V̄(s′)` with the min of the two target critics and the entropy
/// term's sign; and the actor's `mean_log_prob` is `E[log π]`.
#[test]
fn the_targets_and_the_entropy_have_the_published_values() {
    use crate::nn::{gaussian_log_prob, log_softmax};
    for c in [config(true, |_| {}), config(false, |_| {}), robot(|_| {})] {
        let continuous = c.kind().continuous();
        let (mut t, b, z) = step_inputs(c);
        // The robot's two log-stds apart: a dimension read for the other shows.
        if let Some(head) = &mut t.agent.policy_mut().log_std {
            head.layers[0].b[0] -= 0.4;
        }
        let s = sac(&mut t).clone();
        let k = dims(s.input);
        let eps = normals(16 * k, 4);
        let (alpha, gamma) = (0.4, 0.9);
        let mut y = Vec::new();
        let tr = transitions(&b, &z);
        soft_targets(
            t.agent.policy(),
            &s.targets,
            &tr,
            s.input,
            alpha,
            gamma,
            &eps,
            &mut LossWorkspace::default(),
            &mut y,
        );
        let d = b.obs.cols();
        let l = z.cols();
        let mut cache = crate::agent::PolicyCache::default();
        for i in 0..16 {
            let mut row = b.next_obs.row(i).to_vec();
            row.extend_from_slice(z.row(i));
            let x = Mat::from_rows(1, d + l, row.clone());
            let out = t
                .agent
                .policy()
                .forward(x.view(), &mut cache)
                .row(0)
                .to_vec();
            let q = |net: &Mlp, input: Vec<f64>| {
                let n = input.len();
                let m = Mat::from_rows(1, n, input);
                net.forward(m.view(), &mut MlpCache::default())
                    .row(0)
                    .to_vec()
            };
            let v = if continuous {
                let log_std = t.agent.policy().log_std().unwrap();
                let mut input = row.clone();
                let mut log_pi = 0.0;
                for j in 0..k {
                    let a = out[j] + log_std[j].exp() * eps[i * k + j];
                    input.push(a / Scales::of(t.config.kind()).action);
                    log_pi += gaussian_log_prob(out[j], log_std[j], a);
                }
                let q0 = q(&s.targets[0], input.clone())[0];
                let q1 = q(&s.targets[1], input)[0];
                q0.min(q1) - alpha * log_pi
            } else {
                let mut lp = Mat::default();
                log_softmax(&Mat::from_rows(1, out.len(), out.clone()), &mut lp);
                let q0 = q(&s.targets[0], row.clone());
                let q1 = q(&s.targets[1], row.clone());
                (0..out.len())
                    .map(|a| lp.get(0, a).exp() * (q0[a].min(q1[a]) - alpha * lp.get(0, a)))
                    .sum()
            };
            let want = b.rewards[i] + if b.terminated[i] { 0.0 } else { gamma * v };
            assert!((y[i] - want).abs() < 1e-12, "row {i}: {} vs {want}", y[i]);
        }
        if !continuous {
            // E[log π] over the batch, exactly.
            let stats = actor_loss_and_backward(
                &mut t.agent.policy().clone(),
                &mut s.critics.clone(),
                &tr,
                s.input,
                alpha,
                &[],
                &mut LossWorkspace::default(),
            );
            let mut want = 0.0;
            for i in 0..16 {
                let mut row = b.obs.row(i).to_vec();
                row.extend_from_slice(z.row(i));
                let x = Mat::from_rows(1, d + l, row);
                let out = t.agent.policy().forward(x.view(), &mut cache).clone();
                let mut lp = Mat::default();
                log_softmax(&out, &mut lp);
                want += lp.row(0).iter().map(|v| v.exp() * v).sum::<f64>() / 16.0;
            }
            assert!((stats.mean_log_prob - want).abs() < 1e-12);
        }
    }
}
