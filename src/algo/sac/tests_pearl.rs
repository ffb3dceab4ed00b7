//! SAC with PEARL's encoder: the whole encoder loss (critics through the sampled `z`, plus
//! the KL) against central differences, per transition and with a meta-batch, and the
//! gradient step's `z` a sample of the posterior.

use super::loss::{critic_loss_and_backward, soft_targets, LossWorkspace};
use super::tests::{config, flat, normals, sac, step_inputs, transitions};
use super::*;
use crate::agent::posterior::kl_to_standard_normal;
use crate::algo::Algorithm;
use crate::config::EncoderKind;
use crate::data::replay::ReplayBatch;
use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
use crate::train::Trainer;
use rand::SeedableRng;

/// PEARL under SAC: the critics' loss through `z = μ + σ ε` (`ε` fixed) plus `kl_weight` ×
/// the KL averaged over the transitions, against central differences w.r.t. every parameter
/// of the factor network.
#[test]
fn the_pearl_posterior_learns_from_the_critics_and_the_kl() {
    let w = 0.3;
    for continuous in [true, false] {
        let c = config(continuous, |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.train.kl_weight = w;
        });
        let (mut t, b, _) = step_inputs(c);
        let s = sac(&mut t).clone();
        let (m, l) = (b.obs.rows(), t.agent.latent_dim());
        let noise = Mat::from_rows(m, l, normals(m * l, 5));
        let sampled = |agent: &Agent, cache: &mut EncoderCache| {
            agent.encode(&b.features, Some(&noise), cache).clone()
        };
        let z = sampled(&t.agent, &mut EncoderCache::default());
        let mut y = Vec::new();
        let eps = normals(m, 1);
        let mut ws = LossWorkspace::default();
        let tr = transitions(&b, &z);
        soft_targets(
            &t.agent.policy,
            &s.targets,
            &tr,
            s.input,
            0.7,
            0.9,
            &eps,
            &mut ws,
            &mut y,
        );
        let loss_at = |agent: &Agent| {
            let mut cache = EncoderCache::default();
            let z = sampled(agent, &mut cache);
            let (mu, sigma) = agent.encoder.posterior(&cache).unwrap();
            let (mut a, mut b2) = (Mat::zeros(m, l), Mat::zeros(m, l));
            let kl = kl_to_standard_normal(mu, sigma, w / m as f64, &mut a, &mut b2);
            let critic = critic_loss_and_backward(
                &mut s.critics.clone(),
                &transitions(&b, &z),
                s.input,
                &y,
                &mut LossWorkspace::default(),
                &mut Mat::default(),
            );
            critic + kl
        };
        let mut agent = t.agent.clone();
        agent.zero_grad();
        let mut cache = EncoderCache::default();
        let z = sampled(&agent, &mut cache);
        let mut dz = Mat::default();
        let critic = critic_loss_and_backward(
            &mut s.critics.clone(),
            &transitions(&b, &z),
            s.input,
            &y,
            &mut LossWorkspace::default(),
            &mut dz,
        );
        let scratch = (&mut Mat::default(), &mut Mat::default());
        let kl = context_backward(&mut agent, &b.features, &mut cache, &dz, Some(w), scratch);
        assert!(kl > 0.0, "a posterior other than the prior has a KL: {kl}");
        assert!((critic + kl - loss_at(&t.agent)).abs() < 1e-12);
        let analytic = agent.encoder.flat_grads();
        let mut x = flat(&agent.encoder);
        let numeric = numeric_grad(&mut x, 1e-6, |p| {
            let mut a = t.agent.clone();
            a.encoder.set_flat_params(p).unwrap();
            loss_at(&a)
        });
        assert_grad_close("pearl factors", &analytic, &numeric, 1e-4);
    }
}

/// PEARL's meta-batch: 4 episodes × 4 transitions, one posterior sample per episode spread
/// over its transitions; the whole encoder loss (critics + KL over the 4 contexts) against
/// central differences through `spread` and its backward `gather`.
#[test]
fn a_meta_batch_shares_one_sample_per_episode_and_sums_its_gradient() {
    let w = 0.2;
    let c = config(false, |c| {
        c.agent.encoder = EncoderKind::Pearl;
        c.train.kl_weight = w;
        c.train.sac.meta_batch = Some(4);
    });
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    let s = sac(&mut t).clone();
    let mut b = ReplayBatch::default();
    s.replay
        .sample_episodes(4, 4, &mut Rng::seed_from_u64(9), &mut b);
    let l = t.agent.latent_dim();
    let noise = Mat::from_rows(4, l, normals(4 * l, 6));
    let sampled = |agent: &Agent, cache: &mut EncoderCache| {
        let mut z = Mat::default();
        spread(agent.encode(&b.features, Some(&noise), cache), 4, &mut z);
        z
    };
    let z = sampled(&t.agent, &mut EncoderCache::default());
    for r in 0..16 {
        assert_eq!(z.row(r), z.row(4 * (r / 4)), "one z per episode");
    }
    let mut y = Vec::new();
    let tr = transitions(&b, &z);
    let mut ws = LossWorkspace::default();
    soft_targets(
        &t.agent.policy,
        &s.targets,
        &tr,
        s.input,
        0.7,
        0.9,
        &[],
        &mut ws,
        &mut y,
    );
    let loss_at = |agent: &Agent| {
        let mut cache = EncoderCache::default();
        let z = sampled(agent, &mut cache);
        let (mu, sigma) = agent.encoder.posterior(&cache).unwrap();
        let (mut a, mut b2) = (Mat::zeros(4, l), Mat::zeros(4, l));
        let kl = kl_to_standard_normal(mu, sigma, w / 4.0, &mut a, &mut b2);
        let tr = transitions(&b, &z);
        let mut dz = Mat::default();
        let mut critics = s.critics.clone();
        critic_loss_and_backward(
            &mut critics,
            &tr,
            s.input,
            &y,
            &mut LossWorkspace::default(),
            &mut dz,
        ) + kl
    };
    let mut agent = t.agent.clone();
    agent.zero_grad();
    let mut cache = EncoderCache::default();
    let z = sampled(&agent, &mut cache);
    let mut dz = Mat::default();
    let mut critics = s.critics.clone();
    let tr = transitions(&b, &z);
    critic_loss_and_backward(
        &mut critics,
        &tr,
        s.input,
        &y,
        &mut LossWorkspace::default(),
        &mut dz,
    );
    let mut dzc = Mat::default();
    gather(&dz, 4, &mut dzc);
    let scratch = (&mut Mat::default(), &mut Mat::default());
    context_backward(&mut agent, &b.features, &mut cache, &dzc, Some(w), scratch);
    let analytic = agent.encoder.flat_grads();
    let mut x = flat(&agent.encoder);
    let numeric = numeric_grad(&mut x, 1e-6, |p| {
        let mut a = t.agent.clone();
        a.encoder.set_flat_params(p).unwrap();
        loss_at(&a)
    });
    assert_grad_close("pearl factors, meta-batch", &analytic, &numeric, 1e-4);
}

/// A PEARL encoder's gradient step uses a sample of each transition's posterior, `μ + σ ε`
/// with `ε ≠ 0`, not its mean; a deterministic encoder's z is its output.
#[test]
fn a_pearl_step_samples_the_posterior() {
    let c = config(true, |c| c.agent.encoder = EncoderKind::Pearl);
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    let Algorithm::Sac(s) = &t.algorithm else {
        panic!("a SAC run")
    };
    let ws = &s.ws;
    assert!(ws.z.rows() > 0, "a gradient step ran");
    let (mu, sigma) = t.agent.encoder.posterior(&ws.encoder).unwrap();
    let mut off = 0;
    for i in 0..ws.z.rows() {
        for j in 0..ws.z.cols() {
            let e = ws.noise.get(i, j);
            assert_eq!(ws.z.get(i, j), mu.get(i, j) + sigma.get(i, j) * e);
            off += usize::from(e != 0.0);
        }
    }
    assert_eq!(off, ws.z.rows() * ws.z.cols(), "every ε drawn");
}

/// The gradient step itself: a meta-batch of k = 2 episodes × 8 transitions (k ≠ batch / k,
/// so a swap shows), one context per episode, and PEARL's KL of the step's two posteriors in
/// its loss (loss − critics − actor).
#[test]
fn a_pearl_gradient_step_encodes_k_episodes_and_adds_their_kl() {
    let w = 0.4;
    let c = config(false, |c| {
        c.agent.encoder = EncoderKind::Pearl;
        c.train.kl_weight = w;
        c.train.sac.meta_batch = Some(2);
    });
    assert_eq!(c.train.sac.batch_size, 16);
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    let mut agent = t.agent.clone();
    let s = sac(&mut t);
    let stats = s
        .gradient_step(&mut agent, &mut Rng::seed_from_u64(4), 7)
        .unwrap();
    let ws = &s.ws;
    assert_eq!(
        (ws.batch.features.rows(), ws.batch.per, ws.z.rows()),
        (2, 8, 16)
    );
    let (mu, sigma) = agent.encoder.posterior(&ws.encoder).unwrap();
    assert_eq!(mu.rows(), 2, "one posterior per episode");
    let (mut a, mut b) = (Mat::zeros(2, mu.cols()), Mat::zeros(2, mu.cols()));
    let kl = kl_to_standard_normal(mu, sigma, w / 2.0, &mut a, &mut b);
    assert!(kl > 0.0);
    let l = &stats.loss;
    let rest = l.loss - l.value_loss - l.policy_loss;
    assert!(
        (rest - kl).abs() < 1e-9 * (1.0 + kl),
        "{rest} against the KL {kl}"
    );
}
