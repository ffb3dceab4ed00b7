//! Context objectives: losses on the contexts `z` of a batch beyond the policy gradient, each
//! with its own head. One trait; [`build`] is the one place they are registered from the
//! config. Each adds `weight · L(z)` to the loss, accumulates `dL/dz` (which then flows into
//! the encoder) and its own parameter gradients. A loss on a probabilistic encoder's posterior
//! itself (its KL to the prior) reads `μ, σ` and accumulates `dL/dμ, dL/dσ` instead.

pub mod dynamics_decoder;
pub mod param_regression;
pub mod posterior_kl;
pub mod reward_decoder;

use crate::config::{Config, ContextKind, EncoderKind};
use crate::nn::{Mat, Mlp, Params};
use crate::rng::init_stream;

/// The names of the objectives' heads in a checkpoint (the KL has none).
pub const HEAD_NAMES: [&str; 3] = ["param-regression", "dynamics-decoder", "reward-decoder"];

/// What an objective sees of a batch.
#[derive(Debug, Clone, Copy)]
pub struct ContextBatch<'a> {
    /// `(B, latent_dim)`: one context per episode.
    pub z: &'a Mat,
    /// Training-variant index of each episode.
    pub variant: &'a [usize],
    /// The standardised hidden parameters of each episode, `(B, k)`.
    pub hidden: &'a Mat,
    /// The probes in [`crate::data::RECORD_LAYOUT`], `(B, probe_steps · (2d + m + 1))`: per
    /// transition `[state, action, next − state, reward]` over the kind's scales (CartPole's
    /// 10 numbers: `[state / OBS_SCALE, action ±1, (next − state) / DELTA_SCALE, 1]`).
    pub probes: &'a Mat,
    /// A probabilistic encoder's posterior (`None` for a deterministic one).
    pub posterior: Option<Posterior<'a>>,
}

/// The Gaussian posterior `N(μ, diag σ²)` over each episode's `z` (before any squash).
#[derive(Debug, Clone, Copy)]
pub struct Posterior<'a> {
    /// `(B, latent_dim)`.
    pub mu: &'a Mat,
    /// `(B, latent_dim)`, positive.
    pub sigma: &'a Mat,
}

/// Where the objectives' gradients w.r.t. their inputs accumulate: `dL/dz`, and `dL/dμ`,
/// `dL/dσ` when the batch has a posterior (otherwise those stay empty).
#[derive(Debug, Clone, Default)]
pub struct ContextGrad {
    /// `(B, latent_dim)`.
    pub dz: Mat,
    pub dmu: Mat,
    pub dsigma: Mat,
}

impl ContextGrad {
    /// Zero `dL/dμ` and `dL/dσ` for `batch`'s posterior (`(B, latent)`), or empty them.
    pub fn clear_posterior(&mut self, batch: &ContextBatch) {
        let (b, l) = (batch.z.rows(), batch.z.cols());
        let rows = if batch.posterior.is_some() { b } else { 0 };
        for m in [&mut self.dmu, &mut self.dsigma] {
            m.set_shape(rows, l);
            m.fill(0.0);
        }
    }

    /// `(dL/dμ, dL/dσ)` for the encoder's backward pass, when there is a posterior.
    pub fn posterior(&self) -> Option<(&Mat, &Mat)> {
        (self.dmu.rows() > 0).then_some((&self.dmu, &self.dsigma))
    }
}

/// A loss on the contexts with its own learnable head.
pub trait ContextObjective: Params + std::fmt::Debug + Send + Sync {
    /// The name it is logged and checkpointed under.
    fn name(&self) -> &'static str;

    /// `weight · L` over the batch; accumulates the head's gradients and adds `dL/dz` (and for
    /// a loss on the posterior `dL/dμ`, `dL/dσ`) into `grad`.
    fn loss_and_backward(&mut self, batch: &ContextBatch, grad: &mut ContextGrad) -> f64;

    /// Its networks, by name (stored in checkpoints, restored on resume).
    fn networks(&self) -> Vec<(&'static str, &Mlp)>;
    fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)>;

    fn clone_box(&self) -> Box<dyn ContextObjective>;
}

impl Clone for Box<dyn ContextObjective> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The objectives a config asks for, in a fixed order, each head from its own initialisation
/// stream of `seed` (keyed by the objective's name); none for a context-free run.
pub fn build(config: &Config, hidden_params: usize, seed: u64) -> Vec<Box<dyn ContextObjective>> {
    let mut out: Vec<Box<dyn ContextObjective>> = Vec::new();
    // A context-free run's z is 0: an objective would train a head on nothing, and its
    // gradient would share the agent's clip, moving the baseline with a setting it does not use.
    if config.agent.context == ContextKind::None {
        return out;
    }
    let t = &config.train;
    if t.aux_weight > 0.0 {
        out.push(Box::new(param_regression::ParamRegression::new(
            config.agent.latent_dim,
            hidden_params,
            t.aux_weight,
            &mut init_stream(seed, "param-regression"),
        )));
    }
    if t.decoder_weight > 0.0 {
        out.push(Box::new(dynamics_decoder::DynamicsDecoder::new(
            config.agent.latent_dim,
            &t.decoder_hidden,
            config.agent.activation,
            t.decoder_weight,
            &mut init_stream(seed, "dynamics-decoder"),
        )));
    }
    if t.reward_decoder_weight > 0.0 {
        out.push(Box::new(reward_decoder::RewardDecoder::new(
            config.kind(),
            config.agent.latent_dim,
            &t.decoder_hidden,
            config.agent.activation,
            t.reward_decoder_weight,
            &mut init_stream(seed, "reward-decoder"),
        )));
    }
    // The KL to the prior: only a learned PEARL encoder has a posterior (the oracle's encoder is
    // flat, the context-free baseline's z is 0).
    let pearl = config.agent.encoder == EncoderKind::Pearl;
    if t.kl_weight > 0.0 && pearl && config.agent.context == ContextKind::Learned {
        out.push(Box::new(posterior_kl::PosteriorKl::new(t.kl_weight)));
    }
    out
}

/// A boxed objective is its parameters.
impl Params for Box<dyn ContextObjective> {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.as_mut().visit_mut(f)
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.as_ref().visit(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `HEAD_NAMES` (what a context-free checkpoint's migration drops) are exactly the heads'
    /// network names, every objective built.
    #[test]
    fn the_head_names_are_every_objectives_networks() {
        let mut c = Config::from_json(
            r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.1}},
                                   {"name": "b", "params": {"masspole": 0.2}}],
                "train": {"aux_weight": 1, "decoder_weight": 1, "reward_decoder_weight": 1}}"#,
        )
        .unwrap();
        c.agent.encoder = EncoderKind::Pearl;
        c.validate().unwrap();
        let objectives = build(&c, 1, 0);
        assert_eq!(objectives.len(), 4, "every objective, the KL included");
        let mut names: Vec<&str> = objectives
            .iter()
            .flat_map(|o| o.networks().into_iter().map(|(n, _)| n))
            .collect();
        names.sort_unstable();
        let mut heads = HEAD_NAMES.to_vec();
        heads.sort_unstable();
        assert_eq!(names, heads);
    }

    /// The reward decoder is built when its weight is above 0, with that weight and its own
    /// stream: its loss on a batch is the weight times that of the weight-1 decoder (the
    /// weight read from another field → a case fails).
    #[test]
    fn the_reward_decoder_is_built_with_its_own_weight() {
        let config = |w: f64| {
            let mut c = Config::from_json(
                r#"{"env": {"kind": "grid-navi"},
                    "train_variants": [{"name": "a", "params": {"goal_x": 2, "goal_y": 1}}],
                    "agent": {"probe_features": "plain-reward", "probe_steps": 2,
                              "latent_dim": 2},
                    "train": {"decoder_weight": 0.0, "aux_weight": 0.3},
                    "eval": {"threshold": 1}}"#,
            )
            .unwrap();
            c.train.reward_decoder_weight = w;
            c.validate().unwrap();
            c
        };
        let decoder = |w: f64| {
            build(&config(w), 2, 5)
                .into_iter()
                .find(|o| o.name() == "reward-decoder")
        };
        assert!(decoder(0.0).is_none());
        let probes = Mat::from_rows(
            1,
            12,
            vec![0.5, 0.0, 1.0, 0.5, 0.0, -0.1, 1.0, 0.5, 2.0, 0.0, 0.5, 1.0],
        );
        let (z, hidden) = (Mat::from_rows(1, 2, vec![0.3, -0.7]), Mat::zeros(1, 2));
        let batch = ContextBatch {
            z: &z,
            variant: &[0],
            hidden: &hidden,
            probes: &probes,
            posterior: None,
        };
        let loss = |w: f64| {
            let mut grad = ContextGrad {
                dz: Mat::zeros(1, 2),
                ..Default::default()
            };
            decoder(w).unwrap().loss_and_backward(&batch, &mut grad)
        };
        let one = loss(1.0);
        assert!(one > 0.0);
        assert!((loss(0.7) - 0.7 * one).abs() < 1e-12 * one);
    }

    /// The KL to the prior is built for a learned PEARL encoder only: not for another encoder
    /// (whose `z` has no posterior), not for PEARL's oracle or context-free bounds, not at
    /// weight 0 (each condition's `&&` turned into `||` once: a case fails).
    #[test]
    fn the_kl_is_built_for_a_learned_pearl_posterior_only() {
        let config = |encoder: EncoderKind, context: ContextKind, kl: f64| {
            let mut c = Config::from_json(
                r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.1}},
                                       {"name": "b", "params": {"masspole": 0.2}}]}"#,
            )
            .unwrap();
            c.agent.encoder = encoder;
            c.agent.context = context;
            c.train.kl_weight = kl;
            c
        };
        let has_kl = |c: &Config| build(c, 1, 0).iter().any(|o| o.name() == "posterior-kl");
        assert!(has_kl(&config(
            EncoderKind::Pearl,
            ContextKind::Learned,
            0.1
        )));
        for (encoder, context, kl) in [
            (EncoderKind::Set, ContextKind::Learned, 0.1),
            (EncoderKind::Pearl, ContextKind::Oracle, 0.1),
            (EncoderKind::Pearl, ContextKind::None, 0.1),
            (EncoderKind::Pearl, ContextKind::Learned, 0.0),
        ] {
            let c = config(encoder, context, kl);
            assert!(!has_kl(&c), "{encoder:?} {context:?} {kl}");
        }
    }
}
